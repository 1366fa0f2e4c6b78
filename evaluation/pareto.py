"""The cost-margin trade-off of a board: how much held-out cost each step of robustness buys.

Every run of every entry is a point (its certified disk margin, its held-out score), beside the
front of a two-objective search at the board's budget: Optuna's ``NSGAIISampler`` (NSGA-II, Deb
et al. 2002) minimising the training episode's cost and maximising the disk margin of the gains
(the nominal machine at home at each requirement payload, :meth:`MarginConstraint.measure
<stewart_env.constraint.MarginConstraint.measure>`), one episode per trial, ``population``
trials a generation. The search's non-dominated trials are its front on the training task; up to
:data:`FRONT_POINTS` of them, spread over the disk margin, are then scored as a run is (the
held-out suite, :func:`evaluation.scoring.score_entry`; the certificate,
:func:`evaluation.certification.certify_gains`), so the front and the runs share both axes. Under
a noisy training task the front's training costs are single draws (the best seen of a noisy
search); its held-out scores are not.

NSGA-II at a board's budget (60 generations of 50) stays well behind the single-objective
searches on cost, so the front has a second half, found by the epsilon-constraint method (Haimes
et al. 1971): CMA-ES (pycma, the board's ``cmaes`` options) subject to ``disk_margin >= eps``
alone (``constraint=True``, pycma's augmented Lagrangian, :mod:`agents.constraint`) at each level
of :data:`EPSILON_LEVELS`, the budget split evenly between the levels, so this half costs the
same episodes as the other. Each level's delivered gains are one more point, scored the same way.

The front is computed once per configuration (budget, seed, population, levels, training task,
suite) and kept in ``<runs>/pareto/front.json`` (written atomically), so a board rebuilt from its
runs reuses it.
"""

from __future__ import annotations

import os
from typing import Any

import numpy as np

from stewart_env.io import atomic_json, json_safe

__all__ = ["FRONT_POINTS", "POPULATION", "EPSILON_LEVELS", "front_config", "search_front", "search_epsilon_front", "non_dominated", "load_or_search_front",
           "pareto_view"]

#: the front's points scored on the held-out suite and certified
FRONT_POINTS = 12
#: NSGA-II's population (Optuna's default)
POPULATION = 50
#: the search's seed
SEED = 0
#: the epsilon-constraint half of the front: CMA-ES subject to disk_margin >= each level
EPSILON_LEVELS = (0.15, 0.3, 0.45, 0.6, 0.75)


def front_config(train_env: dict, budget: int, suite: str, *, seed: int = SEED, population: int = POPULATION, cmaes_config: dict | None = None) -> dict:
    """What identifies a front: a stored one is reused only when every item is the same."""
    import cma
    import optuna

    return json_safe({"sampler": "optuna.samplers.NSGAIISampler", "optuna": optuna.__version__, "budget": int(budget), "seed": int(seed),
                      "population": int(population), "points": FRONT_POINTS, "epsilon_levels": list(EPSILON_LEVELS),
                      "epsilon_search": "cmaes", "cmaes_config": dict(cmaes_config or {}), "cma": cma.__version__,
                      "train_env": dict(train_env or {}), "suite": suite})  # fmt: skip


def non_dominated(costs: Any, margins: Any) -> np.ndarray:
    """Indices of the points no other point dominates (cost lower or equal and margin higher or
    equal, one of them strictly), by increasing cost; of equal points the first."""
    c, m = np.asarray(costs, float), np.asarray(margins, float)
    order = np.lexsort((-m, c))  # by cost, then by margin, largest first
    keep, best = [], -np.inf
    for i in order:
        if m[i] > best:
            keep.append(int(i))
            best = m[i]
    return np.array(keep, int)


def search_front(train_env: dict, budget: int, *, seed: int = SEED, population: int = POPULATION) -> dict:
    """The NSGA-II search: every trial's action, training cost and disk margin, and the indices of
    its non-dominated trials. Needs a training task with a disk-margin requirement (its payloads)."""
    import optuna

    from agents.base import check_budget
    from agents.evaluator import Evaluator
    from stewart_env.constraint import INFO_CAPS
    from stewart_env.gains import action_to_gains

    from .certification import certification_task

    check_budget(budget)
    task = certification_task(train_env)
    if task is None or "disk_margin_min" not in task.requirements.limits:
        raise ValueError(f"the Pareto view needs a training task with a disk-margin requirement (disk_margin_min), got {train_env!r}")
    con = task.margin_constraint()
    # the cost alone from the episodes (the environments' own constraint would be computed twice)
    ev = Evaluator("StewartPD-v1", {**train_env, "requirements": False}, seed=seed)
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    study = optuna.create_study(directions=["minimize", "maximize"], sampler=optuna.samplers.NSGAIISampler(population_size=int(population), seed=int(seed)))
    dist = optuna.distributions.FloatDistribution(-1.0, 1.0)
    actions, costs, disks = [], [], []
    cap = INFO_CAPS["disk_margin"]
    while ev.episodes < budget:
        trials = [study.ask({f"a{i}": dist for i in range(12)}) for _ in range(min(int(population), budget - ev.episodes))]
        A = np.array([[t.params[f"a{i}"] for i in range(12)] for t in trials])
        c, _ = ev.evaluate(A)
        for t, a, ci in zip(trials, A, c):
            kp, kd = action_to_gains(a, ev.gain_box)
            d = min(min(m["disk_margin"] for m in con.measure(kp, kd, uniform=False, disk=True)), cap)
            study.tell(t, [float(ci), float(d)])
            actions.append(a.tolist())
            costs.append(float(ci))
            disks.append(float(d))
    return {"actions": actions, "training_cost": costs, "disk_margin": disks, "front": non_dominated(costs, disks).tolist(),
            "episodes": int(ev.episodes), "gain_box": ev.gain_box}  # fmt: skip


def search_epsilon_front(train_env: dict, budget: int, *, seed: int = SEED, cmaes_config: dict | None = None) -> list[dict]:
    """The epsilon-constraint half: per level of :data:`EPSILON_LEVELS`, what CMA-ES delivers
    subject to ``disk_margin >= level`` (at the task's requirement payloads) with ``budget //
    len(EPSILON_LEVELS)`` episodes: its action, gains, reported cost and level."""
    from agents import make_tuner
    from stewart_env.gains import gains_to_action

    from .certification import certification_task

    task = certification_task(train_env)
    pay = {"payloads": list(task.requirements.payloads)} if task is not None and task.requirements.payloads else {}
    each = int(budget) // len(EPSILON_LEVELS)
    out = []
    for eps in EPSILON_LEVELS:
        env = {**train_env, "requirements": {"disk_margin_min": float(eps), **pay}}
        r = make_tuner("cmaes", {**(cmaes_config or {}), "constraint": True}).run(each, seed=seed, env_kwargs=env)
        kp, kd = np.asarray(r.kp, float), np.asarray(r.kd, float)
        out.append({"level": float(eps), "action": gains_to_action(kp, kd, task.gain_box).astype(float), "kp": kp, "kd": kd, "training_cost": float(r.cost),
                    "episodes": int(r.episodes_used)})  # fmt: skip
    return out


def _scored(train_env: dict, suite: str, a: np.ndarray, kp: np.ndarray, kd: np.ndarray) -> tuple[dict, dict]:
    from agents.policy import Gains

    from .certification import certify_gains
    from .scoring import score_entry

    return score_entry({"env_kwargs": dict(train_env)}, None, suite, policy=Gains(a, tuple(kp), tuple(kd))), certify_gains(train_env, kp, kd)


def _scored_front(train_env: dict, suite: str, search: dict) -> list[dict]:
    """Up to :data:`FRONT_POINTS` front trials, spread over the disk margin, each scored on the
    held-out suite and certified as a run is."""
    from stewart_env.gains import action_to_gains

    front = sorted(search["front"], key=lambda i: search["disk_margin"][i])
    if len(front) > FRONT_POINTS:
        front = [front[j] for j in np.unique(np.linspace(0, len(front) - 1, FRONT_POINTS).round().astype(int))]
    out = []
    for i in front:
        a = np.asarray(search["actions"][i], float)
        kp, kd = action_to_gains(a, search["gain_box"])
        scores, cert = _scored(train_env, suite, a, kp, kd)
        out.append({"method": "nsga2", "trial": int(i), "action": a.tolist(), "kp": kp.tolist(), "kd": kd.tolist(), "training_cost": search["training_cost"][i],
                    "search_disk_margin": search["disk_margin"][i], "scores": scores, "certificate": cert})  # fmt: skip
    return out


def load_or_search_front(runs_root: str, train_env: dict, budget: int, suite: str, *, progress: bool = False, cmaes_config: dict | None = None) -> dict:
    """The front of this configuration from ``<runs_root>/pareto/front.json``, or searched,
    scored and stored there. ``cmaes_config``: the board's ``cmaes`` options, for the
    epsilon-constraint half."""
    from .scoring import read_run_json

    cfg = front_config(train_env, budget, suite, cmaes_config=cmaes_config)
    path = os.path.join(runs_root, "pareto", "front.json")
    if os.path.exists(path):
        stored = read_run_json(path)
        if stored.get("config") == cfg:
            return stored
    if progress:
        print(f"pareto: NSGA-II over {budget} episodes, then {FRONT_POINTS} front points scored and certified", flush=True)
    search = search_front(train_env, budget)
    points = _scored_front(train_env, suite, search)
    eps = search_epsilon_front(train_env, budget, cmaes_config=cmaes_config)
    for e in eps:
        scores, cert = _scored(train_env, suite, e["action"], e["kp"], e["kd"])
        points.append({"method": "epsilon", "level": e["level"], "action": e["action"].tolist(), "kp": e["kp"].tolist(), "kd": e["kd"].tolist(),
                       "training_cost": e["training_cost"], "episodes": e["episodes"], "scores": scores, "certificate": cert})  # fmt: skip
    data = {"config": cfg, "episodes": search["episodes"], "epsilon_episodes": int(sum(e["episodes"] for e in eps)), "front_size": len(search["front"]), "points": points,
            # every trial, for a figure of the search itself
            "trials": {"training_cost": search["training_cost"], "disk_margin": search["disk_margin"]}}  # fmt: skip
    atomic_json(path, json_safe(data))
    return data


def pareto_view(front: dict, runs: dict[str, list[dict]], names: list[str], ref: np.ndarray, score_of) -> dict:
    """The board's ``pareto`` record: per run its certified disk margin and held-out score (every
    run as it scored), the scored front the same way, and the held-out cost the front pays per 0.1
    of disk margin between its ends. ``score_of(row)`` is the board's held-out aggregate of one
    run's normalised held-out scores."""
    pts = []
    for agent, rs in runs.items():
        for r in rs:
            c = r.get("certificate")
            if c is None or "disk_margin" not in c["margins"]:
                continue
            row = np.array([r["scores"][n]["cost"] for n in names[1:]]) / ref[1:]
            pts.append({"entry": agent, "seed": r["seed"], "disk_margin": c["margins"]["disk_margin"], "heldout": float(score_of(row)), "passes": bool(c["pass"])})
    fr = []
    for p in front["points"]:
        row = np.array([p["scores"][n]["cost"] for n in names[1:]]) / ref[1:]
        fr.append({"method": p.get("method", "nsga2"), **({"level": p["level"]} if "level" in p else {}),
                   "disk_margin": p["certificate"]["margins"]["disk_margin"], "heldout": float(score_of(row)), "passes": bool(p["certificate"]["pass"]),
                   "training_cost": p["training_cost"], "kp": p["kp"], "kd": p["kd"]})  # fmt: skip
    fr.sort(key=lambda p: (p["method"], p["disk_margin"]))
    # the trade-off on the held-out suite: the front's points non-dominated there, end to end
    keep = non_dominated([p["heldout"] for p in fr], [p["disk_margin"] for p in fr])
    ends = sorted((fr[i] for i in keep), key=lambda p: p["disk_margin"])
    for i in keep:
        fr[i]["non_dominated"] = True
    slope = None
    if len(ends) >= 2 and ends[-1]["disk_margin"] > ends[0]["disk_margin"]:
        slope = 0.1 * (ends[-1]["heldout"] - ends[0]["heldout"]) / (ends[-1]["disk_margin"] - ends[0]["disk_margin"])
    cfg = front["config"]
    return {"runs": pts, "front": fr, "cost_per_0.1_disk_margin": slope,
            "search": {**{k: cfg[k] for k in ("sampler", "budget", "seed", "population")}, "epsilon_levels": cfg.get("epsilon_levels"),
                       "epsilon_search": cfg.get("epsilon_search"), "epsilon_episodes": front.get("epsilon_episodes")},
            "front_size": front["front_size"], "episodes": front["episodes"],
            "definition": "x: the certified disk margin (alpha; the board's certificate at home at each requirement payload, held equilibrium); "
                          "y: the run's held-out score, every run as it scored (the board's aggregate of its normalised held-out missions). "
                          "front: NSGA-II (training cost, disk margin) at the board's budget, up to 12 of its non-dominated trials (method nsga2), "
                          "and CMA-ES subject to disk_margin >= each epsilon level, the budget split between the levels (method epsilon), each "
                          "scored the same way; non_dominated: the points of the front no other front point beats on both axes here; "
                          "cost_per_0.1_disk_margin: the change of held-out score per 0.1 of disk margin between the ends of those"}  # fmt: skip
