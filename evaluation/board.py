"""The leaderboard as data: every run's scores aggregated into per-entry estimates with bootstrap
intervals (IQM, probability of improvement, per mission group), anytime curves and the
fixed-target ERT."""

from __future__ import annotations

import json
import os
import platform
from collections.abc import Mapping
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np

from agents.versions import version_differences
from stewart_env.io import json_safe

from . import stats
from .suite import METRICS, SUITE_AGGREGATE, suite_for
from .profile import Profile, is_fixed, spec_of
from .certification import FAILURE_NAME, certification_task, certify_run, constrained_cost
from .scoring import read_run_json

#: the certificate's numbers in each row of ``runs`` (None on a board without requirements)
CERTIFICATE_COLUMNS = ("passes", "worst_requirement", "gain_margin_min_db", "phase_margin_min_deg", "uniform_gain_margin_db", "disk_margin",
                       "saturation_share", "constrained_normalised_cost")  # fmt: skip


def _certificate_columns(cert: dict | None, constrained_norm: float | None) -> dict:
    if cert is None:
        return {}
    m = cert["margins"]
    return {"passes": bool(cert["pass"]), "worst_requirement": cert["worst_requirement"],
            **{k: m.get(k) for k in ("gain_margin_min_db", "phase_margin_min_deg", "uniform_gain_margin_db", "disk_margin")},
            "saturation_share": cert["saturation_share"], "constrained_normalised_cost": constrained_norm}  # fmt: skip


def _certified_medians(certs: list[dict]) -> dict:
    """An entry's certified numbers: the median over its runs of each margin and of the saturation
    share, and how often each requirement is the worst one missed."""
    out: dict[str, Any] = {}
    for k in ("gain_margin_min_db", "phase_margin_min_deg", "uniform_gain_margin_db", "disk_margin"):
        vals = [c["margins"][k] for c in certs if k in c["margins"]]
        out[k] = float(np.median(vals)) if vals else None
    sat = [c["saturation_share"] for c in certs if c.get("saturation_share") is not None]
    out["saturation_share"] = float(np.median(sat)) if sat else None
    out["stable_share"] = float(np.mean([bool(c["margins"]["stable"]) for c in certs]))
    missed: dict[str, int] = {}
    for c in certs:
        if c["worst_requirement"]:
            missed[c["worst_requirement"]] = missed.get(c["worst_requirement"], 0) + 1
    out["worst_requirement_counts"] = missed
    return out


class _Record(Mapping):
    """A typed record that also reads as the JSON mapping it is written as (``record["key"]``,
    ``record.get``), so code and files written against the JSON keep working."""

    _optional: tuple[str, ...] = ()

    def _keys(self) -> list[str]:
        return [f.name for f in fields(self) if not (f.name in self._optional and getattr(self, f.name) is None)]

    def __getitem__(self, key: str) -> Any:
        if key not in self._keys():
            raise KeyError(key)
        return getattr(self, key)

    def __iter__(self):
        return iter(self._keys())

    def __len__(self) -> int:
        return len(self._keys())

    def to_dict(self) -> dict:
        """The plain JSON data, keys in the order of the fields (the order of ``leaderboard.json``)."""
        return {k: (v.to_dict() if isinstance(v, _Record) else [x.to_dict() for x in v] if k == "entries" else v) for k, v in ((k, getattr(self, k)) for k in self._keys())}


@dataclass(frozen=True, eq=False)
class BoardEntry(_Record):
    """One entry of the board: how it was made (``kind``, ``returns``, ``budget``), its training
    and held-out estimates with CIs (``{"iqm" | "median" | "mean": {"value", "ci_low", "ci_high"}}``),
    the per-group IQMs, static sag, failures, costs in episodes and time, per-mission medians,
    and for a learner its anytime scores and sample-efficiency curve; ``rank`` on the board."""

    entry: str
    kind: str
    returns: str
    n_runs: int
    training_cost: dict
    #: under a noisy training task, the runs' reported costs (inference values); None otherwise
    training_distribution_cost: dict | None
    heldout_normalised: dict
    groups: dict
    static_sag: float | None
    all_normalised: dict
    failures: int
    budget: int
    episodes_used: float
    wall_time_s: float
    sim_time_s: float
    overhead_s: float
    simulated_s: float
    compile_s: float | None
    per_mission: dict
    anytime: dict | None = None
    curve: dict | None = None
    #: on a board whose training task has margin requirements (evaluation.certification): the
    #: held-out estimates with every run scored as it is, whether or not its gains pass (the
    #: headline ``heldout_normalised`` scores a failing run like a stroke failure), the share of
    #: runs whose gains pass, and the medians over runs of the certified margins
    heldout_normalised_unconstrained: dict | None = None
    feasible_share: float | None = None
    certified: dict | None = None
    rank: int = 0
    _optional = ("anytime", "curve", "training_distribution_cost", "compile_s", "heldout_normalised_unconstrained", "feasible_share", "certified")


@dataclass(frozen=True, eq=False)
class Board(_Record):
    """The leaderboard as one typed result (``leaderboard.json`` is its :meth:`to_dict`): the
    fixed-target ERT, the profile, the machine, the package versions (and how the versions its
    runs recorded differ from them), the held-out missions with their reference costs, the ranked
    :class:`BoardEntry` s, the probability of improvement of the top entry over each other, every
    (run, mission) score and the protocol."""

    fixed_target: dict
    profile: dict
    machine: dict
    versions: dict
    run_versions: dict
    missions: list
    entries: list
    probability_of_improvement: dict
    runs: list
    protocol: dict
    #: a profile with ``pareto = true``: every run's held-out score against its certified disk
    #: margin and the multi-objective front (:func:`evaluation.pareto.pareto_view`)
    pareto: dict | None = None
    _optional = ("pareto",)


def _versions() -> dict:
    """The versions the board is built with: :func:`agents.versions.library_versions`, the
    platform, MuJoCo and Ray."""
    import importlib.metadata as md

    from agents.versions import library_versions

    v = {**library_versions(), "platform": platform.platform()}
    for p in ("mujoco", "ray"):
        try:
            v[p] = md.version(p)
        except md.PackageNotFoundError:
            v[p] = None
    return v


def cost_trace(result: dict) -> list[dict]:
    """A run's cost against episodes for the curves and the ERT: under a noisy training task the
    inference value of what it would deliver at each budget (``extra.inference_trace``), else its
    best cost so far (the history)."""
    return (result.get("extra") or {}).get("inference_trace") or result["history"]


def _curve(history: list[dict], grid: np.ndarray) -> np.ndarray:
    eps = np.array([h["episodes"] for h in history], float)
    best = np.array([h["best_cost"] for h in history], float)
    out = np.full(grid.size, np.nan)
    for j, e in enumerate(grid):
        k = np.searchsorted(eps, e, side="right") - 1
        if k >= 0:
            out[j] = best[k]
    return out


def _anytime_entry(profile: Profile, agent: str, rs: list[dict], names: list[str], ref: np.ndarray, reps: int) -> dict:
    """Held-out IQM (normalised) at each anytime budget the entry's runs passed."""
    from agents.base import ANYTIME_BUDGETS

    out = {}
    own = profile.budget_of(agent)
    for mark in ANYTIME_BUDGETS:
        if mark > own:
            break
        sc = [r["scores"] if mark == own else r["anytime"].get(str(mark)) for r in rs]
        if any(s is None for s in sc):
            continue  # runs recorded before the anytime scores
        norm = np.array([[s[n]["cost"] for n in names] for s in sc]) / ref
        out[str(mark)] = heldout_estimates(profile, norm[:, 1:], reps=min(reps, 1000))["iqm"]
    return out


def heldout_estimates(profile: Profile, heldout: np.ndarray, *, reps: int) -> dict[str, dict[str, float]]:
    """The headline aggregates (IQM, median, mean with CIs) of the normalised held-out scores
    ``(runs, missions but the training task)``: over every run x mission, or with every mission
    group weighing the same (:data:`evaluation.suite.SUITE_AGGREGATE`)."""
    if SUITE_AGGREGATE.get(profile.suite, "missions") == "groups":
        groups = [g for _, g, _ in suite_for(profile.suite, profile.machine)][1:]
        return stats.grouped_interval_estimates(heldout, groups, reps=reps)
    return stats.interval_estimates(heldout, reps=reps)


def static_sag(result: dict, machine) -> float | None:
    """The static sag of a run's gains at home without payload, as a fraction of the machine's
    nominal step: ``max_i F_static,i / Kp_i / A`` (None for entries that return a policy)."""
    kp = result.get("kp")
    if not kp:
        return None
    F = np.abs(machine.model.static_forces())
    return float(np.max(F / np.asarray(kp, float)) / machine.task.step_amplitude)


def random_median_cost(train_env: dict, n: int = 1000, seed: int = 0) -> float:
    """The median training-task cost of ``n`` uniformly random actions (the easiest target)."""
    import gymnasium as gym

    import stewart_env  # noqa: F401

    A = np.random.default_rng(np.random.SeedSequence([seed, 0x7A6])).uniform(-1, 1, (n, 12)).astype(np.float32)
    kw = {"requirements": False, **train_env}  # the cost alone (the margin constraint would cost several episodes each)
    venv = gym.make_vec("StewartPD-v1", num_envs=n, vectorization_mode="vector_entry_point", **kw)
    venv.reset(seed=seed)
    _, r, _, _, _ = venv.step(A)
    venv.close()
    return float(np.median(-r))


def _fixed_target(profile: Profile, runs: dict[str, list[dict]]) -> dict:
    """COCO-style fixed-target results on the training task: a ladder of target costs from the
    random-action median down to the best cost any run found, log-spaced; per entry and target the
    expected running time (ERT, episodes), and the runtime ECDF over (run, target) pairs."""
    learners = {a: rs for a, rs in runs.items() if not is_fixed(a)}
    if not learners:
        return {}
    best = min(min(h["best_cost"] for h in cost_trace(r["result"])) for rs in learners.values() for r in rs)
    high = random_median_cost(dict(profile.train_env))
    if not high > best:
        return {}
    targets = stats.target_ladder(high, best, 15)
    top = max(profile.budget_of(a) for a in learners)
    grid = np.unique(np.geomspace(1, top, 60).round())
    per = {}
    for a, rs in learners.items():
        hits = np.array([[stats.hitting_episodes(cost_trace(r["result"]), t) for t in targets] for r in rs])
        used = np.array([r["result"]["episodes_used"] for r in rs], float)
        wall = np.array([r["result"]["wall_time_s"] for r in rs], float)
        per[a] = {
            "ert": [stats.ert(hits[:, k], used) for k in range(len(targets))],
            "successes": [int(np.isfinite(hits[:, k]).sum()) for k in range(len(targets))],
            "runs": len(rs),
            "wall_per_episode_s": float((wall / np.maximum(used, 1)).mean()),
            "ecdf": stats.runtime_ecdf(hits, grid).tolist(),
            # what the runs' costs against episodes are: the inference value of what each would deliver, or the best seen
            "trace": "inference" if all((r["result"].get("extra") or {}).get("inference_trace") for r in rs) else "best seen",
        }
    return {"targets": targets.tolist(), "random_median": high, "best_found": best, "ecdf_episodes": grid.tolist(), "entries": per,
            "definition": "ERT = episodes of all runs (unsuccessful ones with all they used) / successful runs; a run reaches a target "
                          "when its cost is at or below it: under a noisy training task the inference value of what it would deliver "
                          "at that budget (an entry's trace 'inference'), else its best cost so far (best sampled episode, for policy "
                          "learners; trace 'best seen')"}  # fmt: skip


def build_leaderboard(profile: Profile, runs_root: str) -> Board:
    """Everything the outputs show (a :class:`Board`): per-run scores, aggregates with CIs, curves, the profile."""
    suite = suite_for(profile.suite, profile.machine)
    names = [n for n, _, _ in suite]
    groups = {n: g for n, g, _ in suite}
    runs: dict[str, list[dict]] = {}
    for agent, seed in profile.jobs():
        d = os.path.join(runs_root, agent, f"seed-{seed}")
        res = read_run_json(os.path.join(d, "result.json"))
        sc = read_run_json(os.path.join(d, "scores.json"))
        runs.setdefault(agent, []).append({"seed": seed, "result": res, "scores": sc["scores"], "anytime": sc.get("anytime") or {}, "compile_s": sc.get("compile_s"),
                                           "certificate": sc.get("certificate"), "dir": d})  # fmt: skip
    ref = np.array([runs[profile.reference][0]["scores"][n]["cost"] for n in names])
    # the margin requirements of the training task: every run certified, a failing one scored as a failure
    constrained = certification_task(profile.train_env) is not None
    if constrained:
        penalty = np.array([constrained_cost(profile.train_env, kw) for _, _, kw in suite])
        for rs in runs.values():
            for r in rs:
                if r["certificate"] is None:  # a run stored before the board certified (not rescored): certified here, not stored
                    r["certificate"] = certify_run(r["result"], r["dir"])
    from stewart_env.envs.task import TaskConfig

    t_train = TaskConfig.build(**profile.train_env).t_end  # simulated seconds per training episode
    from stewart_env.machine import load_machine

    mach = load_machine(profile.machine)
    entries = []
    mats = {}
    for agent, rs in runs.items():
        cost = np.array([[r["scores"][n]["cost"] for n in names] for r in rs])
        raw_norm = cost / ref
        if constrained:  # a run whose gains fail the requirements: every mission scored as a failure at t = 0
            ok = np.array([bool(r["certificate"]["pass"]) for r in rs])
            norm = np.where(ok[:, None], cost, penalty[None, :]) / ref
        else:
            norm = raw_norm
        mats[agent] = norm
        reps = profile.bootstrap_reps
        e = {
            "entry": agent,
            "kind": spec_of(agent).kind,
            "returns": spec_of(agent).returns,
            "n_runs": len(rs),
            "training_cost": stats.interval_estimates(cost[:, :1], reps=reps),
            # under a noisy training task: the runs' reported costs, each the inference value of what it delivers
            "training_distribution_cost": (stats.interval_estimates(np.array([[r["result"]["cost"]] for r in rs]), reps=reps)
                                           if all((r["result"].get("extra") or {}).get("inference") for r in rs) else None),
            "heldout_normalised": heldout_estimates(profile, norm[:, 1:], reps=reps),
            # each mission group's own IQM (held-out missions), with CIs
            "groups": {g: stats.interval_estimates(norm[:, [j for j, n in enumerate(names) if j and groups[n] == g]], reps=reps)["iqm"]
                       for g in dict.fromkeys(groups[n] for n in names[1:])},
            # the stiffness the gains give: the static sag at home as a fraction of the nominal step (median over runs)
            "static_sag": (None if spec_of(agent).returns != "gains" else float(np.median([static_sag(r["result"], mach) for r in rs]))),
            "all_normalised": stats.interval_estimates(norm, reps=reps),
            "failures": int(sum(r["scores"][n]["failure"] is not None for r in rs for n in names)),
            "budget": profile.budget_of(agent) if not is_fixed(agent) else 1,
            "episodes_used": float(np.mean([r["result"]["episodes_used"] for r in rs])),
            "wall_time_s": float(np.mean([r["result"]["wall_time_s"] for r in rs])),
            # the time not spent simulating: the tuner's own overhead (and the run's bookkeeping)
            "sim_time_s": float(np.mean([r["result"].get("sim_time_s", 0.0) for r in rs])),
            "overhead_s": float(np.mean([r["result"]["wall_time_s"] - r["result"].get("sim_time_s", 0.0) for r in rs])),
            # the kernels' first compile (or cache load) before each run, not in its wall time; None for runs that did not time it
            "compile_s": (float(np.mean([r["compile_s"] for r in rs])) if all(r.get("compile_s") is not None for r in rs) else None),
            "simulated_s": float(np.mean([r["result"]["episodes_used"] for r in rs]) * t_train),
            "per_mission": {
                n: {m: float(np.median([r["scores"][n][m] for r in rs])) for m in METRICS} | {"normalised_cost": float(np.median(norm[:, j]))}
                for j, n in enumerate(names)
            },
        }
        if constrained:
            e["heldout_normalised_unconstrained"] = heldout_estimates(profile, raw_norm[:, 1:], reps=reps)
            e["feasible_share"] = float(np.mean(ok))
            e["certified"] = _certified_medians([r["certificate"] for r in rs])
        if not is_fixed(agent):
            e["anytime"] = _anytime_entry(profile, agent, rs, names, ref, reps)
            grid = np.unique(np.linspace(0, profile.budget_of(agent), 21)[1:].round())
            curves = np.array([_curve(cost_trace(r["result"]), grid) for r in rs])
            ok = ~np.isnan(curves).any(axis=0)
            e["curve"] = {"episodes": grid[ok].tolist(), **stats.curve_iqm(curves[:, ok], reps=min(reps, 1000))}
        entries.append(e)
    entries.sort(key=lambda e: (e["heldout_normalised"]["iqm"]["value"], e["entry"]))
    entries = [BoardEntry(**e, rank=rank) for rank, e in enumerate(entries, 1)]
    top = entries[0]["entry"]
    poi = {
        e["entry"]: stats.probability_of_improvement(mats[top][:, 1:], mats[e["entry"]][:, 1:], reps=profile.bootstrap_reps)
        for e in entries
        if e["entry"] != top
    }
    per_run = [
        {"entry": a, "seed": r["seed"], "mission": n, "group": groups[n], **{m: r["scores"][n][m] for m in METRICS},
         "normalised_cost": float(r["scores"][n]["cost"] / ref[j]), "failure": r["scores"][n]["failure"],
         "episodes_used": r["result"]["episodes_used"], "wall_time_s": r["result"]["wall_time_s"],
         "kp": r["result"]["kp"], "kd": r["result"]["kd"], **_certificate_columns(r["certificate"], float(mats[a][i, j]) if constrained else None)}
        for a, rs in runs.items() for i, r in enumerate(rs) for j, n in enumerate(names)
    ]  # fmt: skip
    fixed_target = _fixed_target(profile, runs)
    pareto = None
    if profile.pareto:
        from .pareto import load_or_search_front, pareto_view

        front = load_or_search_front(runs_root, profile.train_env, profile.budget, profile.suite, progress=True, cmaes_config=profile.config_of("cmaes"))
        pareto = pareto_view(front, runs, names, ref, lambda row: heldout_estimates(profile, row[None, :], reps=1)["iqm"]["value"])
    weights = stats.group_weights([groups[n] for n in names[1:]], SUITE_AGGREGATE.get(profile.suite, "missions"))
    return Board(**{
        "fixed_target": fixed_target,
        "profile": asdict(profile),
        "machine": {"name": mach.name, "file": mach.path, "parameters": dict(mach.summary())},
        "versions": (now := _versions()),
        # the runs were made with these versions, or say which were not
        "run_versions": version_differences(now, {f"{a}/seed-{r['seed']}": r["result"].get("versions") for a, rs in runs.items() for r in rs}),
        "missions": [{"name": n, "group": g, "env_kwargs": kw, "reference_cost": float(ref[j])} for j, (n, g, kw) in enumerate(suite)],
        "entries": entries,
        "probability_of_improvement": {"top": top, "vs": poi},
        "runs": per_run,
        "protocol": {
            "training_task": ("StewartPD-v1 defaults: 0.1 m step of all legs, 1 s, no payload, no gravity compensation" if profile.machine is None
                              else f"StewartPD-v1 on machine {mach.name}: its nominal step of all legs ({mach.task.step_amplitude:g} m, {mach.task.time_scale:g} s), no payload")
            + (f", with {json.dumps(json_safe(profile.train_env))}" if profile.train_env else ""),
            "suite": profile.suite,
            "score": "eq. 16 cost per mission (circle: w1 * sum_i int |e_i| / radius dt), normalised by the reference entry's cost on that mission; lower is better",
            "ranking": ("mean over the mission groups of each group's IQM of the normalised held-out scores (every group weighs the same)"
                        if SUITE_AGGREGATE.get(profile.suite, "missions") == "groups"
                        else "IQM of the normalised held-out scores (all missions but the training task) over runs x missions"),
            "group_weights": weights,
            # single: the paper's one training task; multi: a training distribution drawn per episode
            "protocol": "multi" if (profile.train_env or {}).get("distribution") else "single",
            "sources": TaskConfig.build(**profile.train_env).sources,
            "ci": "95 % stratified percentile bootstrap over runs",
            **({"constraint": {
                "requirements": certification_task(profile.train_env).requirements.limits,
                "where": "each run's delivered gains on the nominal training machine at home, at each requirement payload, loops linearised at the "
                         "equilibrium the gains hold (agents.certificate.certify_margins); a schedule's frozen gain sets, the worst",
                "headline": "heldout_normalised: a run whose gains fail any requirement scores, on every mission, the cost of a stroke failure at "
                            "t = 0 there; heldout_normalised_unconstrained: every run as it scored",
                "failure": FAILURE_NAME}} if constrained else {}),
        },
        "pareto": pareto,
    })
