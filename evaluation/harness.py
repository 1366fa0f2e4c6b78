"""The evaluation harness: agents x seeds x budget on the training task, scored on a held-out suite.

Protocol (``docs/harness.md``): every (agent, seed) tunes with the same budget of episodes on the
training task (StewartPD-v1's nominal step). Its best gains (or, for an entry that returns a policy, its
policy) are then scored once on every mission of :data:`evaluation.suite.SUITE`. Fixed entries
(the paper's gains, the model-based tuner, mid-range gains) are scored the same way. Each finished
(agent, seed) is stored atomically under ``OUT/runs/<profile>/<agent>/seed-<s>/``, so an
interrupted leaderboard resumes where it stopped, and the same profile gives the same numbers.
"""

from __future__ import annotations

import importlib.resources
import json
import os
import platform
import sys
import time
from dataclasses import MISSING, asdict, dataclass, field, fields

import numpy as np

from stewart_env.io import atomic_json, atomic_write, dir_lock, json_safe

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

from . import stats
from .suite import METRICS, SHARED_TASK_KEYS, SUITE_AGGREGATE, SUITES, suite_for

__all__ = ["Profile", "load_profile", "run_profile", "score_entry", "build_leaderboard", "PROFILE_DIR", "JobFailed", "stale_reason"]

#: the shipped profiles (package data, read through importlib.resources)
PROFILE_DIR = importlib.resources.files("evaluation").joinpath("profiles")
def _spec(name: str):
    from agents import registry

    return registry.get(name)


def _is_fixed(name: str) -> bool:
    return _spec(name).kind == "fixed"


def _fixed_names() -> list[str]:
    from agents import registry

    return registry.names("fixed")


def __getattr__(name: str):  # LEARNERS and FIXED: read from the tuner registry
    from agents import registry

    if name == "LEARNERS":
        return tuple(registry.names("learner"))
    if name == "FIXED":
        return tuple(registry.names("fixed"))
    raise AttributeError(name)


@dataclass
class Profile:
    """A leaderboard configuration (a TOML file; see ``evaluation/profiles/``)."""

    name: str
    budget: int
    seeds: list[int]
    agents: list[str]
    fixed: list[str] = field(default_factory=_fixed_names)
    reference: str = "paper"
    agent_config: dict = field(default_factory=dict)
    train_env: dict = field(default_factory=dict)
    workers: int = 2
    bootstrap_reps: int = 2000
    description: str = ""
    suite: str = "paper"
    machine: str | None = None

    def __post_init__(self) -> None:
        if int(self.budget) < 1:
            raise ValueError(f"profile {self.name}: budget must be >= 1, got {self.budget}")
        if not self.seeds:
            raise ValueError(f"profile {self.name}: give at least one seed")
        from agents import registry

        learners, fixed = registry.names("learner"), registry.names("fixed")
        for a in self.agents:
            if a not in learners:
                raise ValueError(f"profile {self.name}: unknown agent {a!r}; learners are {learners}")
        for f in self.fixed:
            if f not in fixed:
                raise ValueError(f"profile {self.name}: unknown fixed entry {f!r}; fixed entries are {fixed}")
        if self.suite not in SUITES:
            raise ValueError(f"profile {self.name}: suite must be one of {sorted(SUITES)}, got {self.suite!r}")
        if self.reference not in fixed:
            raise ValueError(f"profile {self.name}: reference must be a fixed entry, got {self.reference!r}")
        if self.machine is not None:
            from stewart_env.machine import load_machine

            try:
                load_machine(self.machine)
            except ValueError as e:
                raise ValueError(f"profile {self.name}: machine: {e}") from None
            have = self.train_env.get("machine")
            if have is not None and have != self.machine:
                raise ValueError(f"profile {self.name}: machine {self.machine!r} and train_env machine {have!r} differ")
            # the machine is part of the training task (recorded with every run)
            self.train_env = {**self.train_env, "machine": self.machine}
        self.budget = int(self.budget)
        self.seeds = [int(s) for s in self.seeds]

    def budget_of(self, agent: str) -> int:
        """An entry's budget: the profile's, or its own ``budget`` in ``agent_config`` (for a tuner
        whose cost per episode grows with the episodes, such as Gaussian-process BO)."""
        b = (self.agent_config.get(agent) or {}).get("budget", self.budget)
        if isinstance(b, bool) or not isinstance(b, int) or b < 1:
            raise ValueError(f"profile {self.name}: agent_config.{agent}.budget must be an integer >= 1, got {b!r}")
        return min(b, self.budget)  # never above the profile's (a smaller --budget caps it too)

    def config_of(self, agent: str) -> dict:
        """The tuner options of ``agent`` (its ``agent_config`` without ``budget``)."""
        return {k: v for k, v in (self.agent_config.get(agent) or {}).items() if k != "budget"}

    def jobs(self) -> list[tuple[str, int]]:
        fixed = list(dict.fromkeys(self.fixed + [self.reference]))
        return [(a, s) for a in self.agents for s in self.seeds] + [(f, 0) for f in fixed]


def shipped_profiles() -> list[str]:
    return sorted(p.name[:-5] for p in PROFILE_DIR.iterdir() if p.name.endswith(".toml"))


def load_profile(name_or_path: str) -> Profile:
    """A profile by name (``quick``, ``paper``) or from a TOML path; every error names the file."""
    if os.path.isfile(name_or_path):
        path, text = name_or_path, open(name_or_path, "rb").read()
    else:
        res = PROFILE_DIR.joinpath(f"{name_or_path}.toml")
        if name_or_path.endswith(".toml") or not res.is_file():
            raise ValueError(f"no profile {name_or_path!r}: give a TOML file or one of {shipped_profiles()}")
        path, text = f"{name_or_path} (shipped profile)", res.read_bytes()
    try:
        data = tomllib.loads(text.decode())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as e:
        raise ValueError(f"profile {path}: not valid TOML: {e}") from None
    data.setdefault("name", os.path.splitext(os.path.basename(name_or_path))[0])
    m = data.get("machine")
    if isinstance(m, str) and os.path.isfile(name_or_path):  # a machine file next to the profile
        beside = os.path.join(os.path.dirname(os.path.abspath(name_or_path)), m)
        if not os.path.isabs(m) and os.path.isfile(beside):
            data["machine"] = beside
        elif os.path.isfile(m):
            data["machine"] = os.path.abspath(m)
    names = [f.name for f in fields(Profile)]
    unknown = sorted(set(data) - set(names))
    if unknown:
        raise ValueError(f"profile {path}: unknown key(s) {unknown}; valid keys: {names}")
    missing = [f.name for f in fields(Profile) if f.default is MISSING and f.default_factory is MISSING and f.name not in data]
    if missing:
        raise ValueError(f"profile {path}: missing key(s) {missing}")
    return Profile(**data)


# ---------------------------------------------------------------------------- one job


def score_entry(result: dict, run_dir: str, suite: str = "paper", policy=None) -> dict[str, dict]:
    """Score a tuned entry on every mission of ``suite``: ``{mission: {metric: value, "failure": ...}}``.

    What the entry delivered is its artifact (:func:`agents.policy.artifact_of`): fixed gains,
    scored by StewartPD-v1, or a policy, run on StewartGainSchedule-v1. Mission ``j`` resets with
    seed ``j`` (its payload, randomised machine and sensor noise are then the same for every
    entry). ``policy`` (an artifact's :class:`~agents.policy.Gains` or policy, or anything with
    SB3's ``predict``) overrides what the result delivers."""
    from agents.policy import Gains, artifact_of, load_artifact
    from stewart_env import StewartGainScheduleEnv, StewartPDEnv

    out: dict[str, dict] = {}
    # the training task's objective (and circle start) apply to every mission of the suite
    common = {k: v for k, v in (result.get("env_kwargs") or {}).items() if k in SHARED_TASK_KEYS}
    missions = suite_for(suite, (result.get("env_kwargs") or {}).get("machine"))
    delivered = load_artifact(artifact_of(result, run_dir), run_dir) if policy is None else policy
    if not isinstance(delivered, Gains):
        ci = (result.get("env_kwargs") or {}).get("control_interval")
        for j, (name, _, kw) in enumerate(missions):
            env = StewartGainScheduleEnv(control_interval=ci, **common, **kw)
            obs, _ = env.reset(seed=j)
            while True:
                a, _ = delivered.predict(obs, deterministic=True)
                obs, _, term, trunc, info = env.step(a)
                if term or trunc:
                    break
            out[name] = {m: float(info[m]) for m in METRICS} | {"failure": info["failure"]}
        return out
    for j, (name, _, kw) in enumerate(missions):
        env = StewartPDEnv(**common, **kw)
        env.reset(seed=j)
        _, _, _, _, info = env.step(delivered.action)
        out[name] = {m: float(info[m]) for m in METRICS} | {"failure": info["failure"]}
    return out


def anytime_scores(result: dict, run_dir: str, suite: str = "paper") -> dict[str, dict]:
    """Scores on ``suite`` of what the run would have delivered at each budget of the board's
    anytime budgets below its own (``{budget: {mission: metrics}}``, :func:`agents.policy.anytime_artifacts`)."""
    from agents.policy import anytime_artifacts, load_artifact

    return {mark: score_entry(result, run_dir, suite, policy=load_artifact(art, run_dir)) for mark, art in anytime_artifacts(result, run_dir).items()}


def _exit_with_parent(parent: int) -> None:
    """Make this worker process die when ``parent`` (the process that started it) dies, even by
    SIGKILL: Linux's PR_SET_PDEATHSIG, and a watchdog thread everywhere."""
    import signal
    import threading

    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
    if os.getppid() != parent:  # the parent died before the hook was in place
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def _worker_init(parent: int) -> None:
    _exit_with_parent(parent)
    import numba

    numba.set_num_threads(1)
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


def run_job(agent: str, seed: int, budget: int, config: dict, train_env: dict, run_dir: str, suite: str = "paper") -> dict:
    """Tune (resuming a checkpoint if one is there) and score one (agent, seed) on ``suite``."""
    from agents import run_agent

    t = time.perf_counter()
    b = 1 if _is_fixed(agent) else budget
    result = run_agent(agent, b, seed, run_dir, resume=None, config=config, env_kwargs=train_env, progress=False)
    scores = score_entry(result, run_dir, suite)
    anytime = anytime_scores(result, run_dir, suite)
    return {"agent": agent, "seed": seed, "result": result, "scores": scores, "anytime": anytime, "job_wall_time_s": time.perf_counter() - t}


def _job_in_process(args) -> dict:
    """A job in a worker: its result, or the failure with the agent, seed and traceback (so the
    parent can stop the others and name it)."""
    try:
        return run_job(*args)
    except BaseException as e:  # noqa: BLE001 - reported to the parent, which raises it
        # every BaseException: a tuner's SystemExit or KeyboardInterrupt would otherwise end the
        # worker without a result, and the pool would wait for it for ever
        import traceback

        return {"agent": args[0], "seed": args[1], "error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc()}


class JobFailed(RuntimeError):
    """A leaderboard job failed; the message names the agent and seed."""




def stale_reason(d: str, agent: str, budget: int, config: dict, train_env: dict) -> str | None:
    """Why the finished run in ``d`` does not belong to this profile's job (None if it does):
    its recorded budget, options and training task are compared with the job's."""
    try:
        with open(os.path.join(d, "result.json")) as f:
            res = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        return f"its result.json is unreadable ({e})"
    diffs = []
    b = 1 if _is_fixed(agent) else budget
    if res.get("budget") != b:
        diffs.append(f"budget {res.get('budget')} (profile: {b})")
    have = res.get("config") or {}
    for k, v in config.items():
        if json_safe(have.get(k)) != json_safe(v):
            diffs.append(f"option {k} = {have.get(k)!r} (profile: {v!r})")
    if json_safe(res.get("env_kwargs") or {}) != json_safe(train_env):
        diffs.append(f"training task {res.get('env_kwargs')!r} (profile: {train_env!r})")
    return "; ".join(diffs) or None


# ---------------------------------------------------------------------------- the profile


def run_profile(
    profile: Profile,
    out: str = "results",
    *,
    backend: str = "local",
    address: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    max_jobs: int | None = None,
    figures: bool = True,
    rerun_stale: bool = False,
    overwrite: bool = False,
) -> dict:
    """Run every pending job of ``profile``, then write the leaderboard under ``out``.

    An ``out`` that holds the board of another profile (another name) is refused, naming both,
    unless ``overwrite``: one board never silently replaces another.

    A finished run is reused only when its recorded budget, options and training task are the
    profile's; otherwise the call refuses, naming the difference, or (``rerun_stale``) runs it
    again. An interrupted job resumes from its checkpoint. The first failing job stops the
    others and raises :class:`JobFailed` naming its agent and seed. ``out`` is locked while the
    leaderboard writes to it. ``max_jobs`` stops after that many new jobs (to test an
    interruption); the leaderboard is then not written.
    """
    if os.path.exists(out) and not os.path.isdir(out):
        raise ValueError(f"--out {out!r} is a file, not a directory")
    workers = profile.workers if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if backend == "ray":
        from agents.evaluator import require_ray

        require_ray()
    elif backend != "local":
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    with dir_lock(out, "leaderboard"):
        if not overwrite:
            other = board_profile_name(out)
            if other is not None and other != profile.name:
                raise ValueError(
                    f"{out} holds the leaderboard of profile {other!r}; this is profile {profile.name!r}: use another --out, "
                    f"or pass --overwrite to replace that board (its runs under {os.path.join(out, 'runs', other)} are kept)"
                )
        return _run_profile_locked(profile, out, backend, address, workers, progress, max_jobs, figures, rerun_stale)


def board_profile_name(out: str) -> str | None:
    """The profile name of the leaderboard written in ``out`` (None when there is none); an
    unreadable ``leaderboard.json`` raises ValueError naming it."""
    path = os.path.join(out, "leaderboard.json")
    if not os.path.exists(path):
        return None
    try:
        with open(path) as f:
            name = json.load(f)["profile"]["name"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path} is not a readable leaderboard ({type(e).__name__}: {e}); move it away or pass --overwrite") from None
    return str(name)


def read_run_json(path: str) -> dict:
    """A run's ``result.json`` or ``scores.json``; a missing, unreadable or corrupt file raises
    ValueError naming it and what to do (a run's files are written atomically, so a corrupt one
    was damaged afterwards)."""
    try:
        with open(path) as f:
            data = json.load(f)
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise ValueError(f"{path} is unreadable or corrupt ({type(e).__name__}: {e}); delete it (or its run directory) to run that job again") from None
    if not isinstance(data, dict):
        raise ValueError(f"{path} is corrupt: expected a JSON object, got {type(data).__name__}; delete it to run that job again")
    return data


def _rescore_if_needed(d: str, suite: str) -> None:
    """A reused run whose scores lack a metric or a mission of the current suite (recorded by an
    older version) is scored again from its result: the tuning is not repeated."""
    sc = read_run_json(os.path.join(d, "scores.json"))
    result = read_run_json(os.path.join(d, "result.json"))
    machine = (result.get("env_kwargs") or {}).get("machine")
    names = [n for n, _, _ in suite_for(suite, machine)]
    if not isinstance(sc.get("scores"), dict):
        raise ValueError(f"{os.path.join(d, 'scores.json')} is corrupt: it has no scores table; delete it to score that run again")
    if all(n in sc["scores"] and all(m in sc["scores"][n] for m in METRICS) for n in names):
        return
    t = time.perf_counter()
    sc["scores"] = score_entry(result, d, suite)
    sc["rescored_s"] = time.perf_counter() - t
    atomic_json(os.path.join(d, "scores.json"), sc)
    print(f"rescored {d} (its scores lacked metrics of this version)", flush=True)


def _run_profile_locked(profile, out, backend, address, workers, progress, max_jobs, figures, rerun_stale) -> dict:
    runs_root = os.path.join(out, "runs", profile.name)
    todo = []
    for agent, seed in profile.jobs():
        d = os.path.join(runs_root, agent, f"seed-{seed}")
        cfg = profile.config_of(agent)
        if os.path.exists(os.path.join(d, "scores.json")):
            why = stale_reason(d, agent, profile.budget_of(agent), cfg, dict(profile.train_env))
            if why is None:
                _rescore_if_needed(d, profile.suite)
                continue  # finished with this configuration: reused
            if not rerun_stale:
                raise ValueError(f"{d} holds a finished run of another configuration: {why}; use another --out, delete it, or pass --rerun-stale")
            for f in ("scores.json", "result.json", "checkpoint.pkl", "history.jsonl", "policy.zip"):
                if os.path.exists(os.path.join(d, f)):
                    os.remove(os.path.join(d, f))
        todo.append((agent, seed, profile.budget_of(agent), cfg, dict(profile.train_env), d, profile.suite))
    # the longest jobs first, so that the last jobs to finish are short and the ETA means something
    todo.sort(key=lambda j: -(_spec(j[0]).weight * (1 if _is_fixed(j[0]) else j[2])))
    if max_jobs is not None:
        todo = todo[:max_jobs]
    bar = None
    if progress and sys.stderr.isatty() and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=f"leaderboard {profile.name}", unit="run")
    elif todo:
        print(f"leaderboard {profile.name}: {len(todo)} job(s) to run on {workers} worker(s)", flush=True)
    t0 = time.perf_counter()
    n_done = 0

    def store(rec: dict) -> None:
        nonlocal n_done
        if "error" in rec:
            raise JobFailed(f"job {rec['agent']} seed {rec['seed']} failed: {rec['error']}\n{rec.get('traceback', '')}")
        d = os.path.join(runs_root, rec["agent"], f"seed-{rec['seed']}")
        atomic_json(os.path.join(d, "result.json"), rec["result"])
        atomic_json(os.path.join(d, "scores.json"), {"scores": rec["scores"], "anytime": rec.get("anytime", {}), "job_wall_time_s": rec["job_wall_time_s"]})
        n_done += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{rec['agent']} s{rec['seed']}")
        else:
            print(f"[{n_done}/{len(todo)}] {rec['agent']} seed {rec['seed']}: cost {rec['result']['cost']:.4f} "
                  f"({rec['job_wall_time_s']:.1f} s; {time.perf_counter() - t0:.0f} s elapsed)", flush=True)  # fmt: skip

    try:
        if backend == "ray":
            import ray

            if not ray.is_initialized():
                ray.init(address=address, ignore_reinit_error=True, log_to_driver=False, **({} if address else {"num_cpus": workers, "include_dashboard": False}))
            remote = ray.remote(num_cpus=1)(_job_in_process)
            pending = [remote.remote(job) for job in todo]
            try:
                while pending:
                    done, pending = ray.wait(pending, num_returns=1)
                    store(ray.get(done[0]))
            except BaseException:
                for ref in pending:
                    ray.cancel(ref, force=True)
                raise
        elif workers <= 1 or len(todo) <= 1:
            for job in todo:
                store(_job_in_process(job))
        else:
            import multiprocessing as mp

            pool = mp.get_context("spawn").Pool(workers, initializer=_worker_init, initargs=(os.getpid(),))
            try:
                for rec in pool.imap_unordered(_job_in_process, todo):
                    store(rec)
                pool.close()
            except BaseException:
                pool.terminate()  # a failed job stops the others at once
                raise
            finally:
                pool.join()
    finally:
        if bar is not None:
            bar.close()
    if max_jobs is not None and any(
        not os.path.exists(os.path.join(runs_root, a, f"seed-{s}", "scores.json")) for a, s in profile.jobs()
    ):
        return {}
    print(f"leaderboard {profile.name}: building the tables" + (" and figures" if figures else ""), flush=True)
    board = build_leaderboard(profile, runs_root)
    write_outputs(board, out, figures=figures, runs_root=runs_root)
    return board


# ---------------------------------------------------------------------------- aggregation


def _versions() -> dict:
    import importlib.metadata as md

    v = {"python": platform.python_version(), "platform": platform.platform()}
    for p in ("stewart-gym", "numpy", "scipy", "numba", "gymnasium", "stable-baselines3", "torch", "cma", "mujoco", "ray"):
        try:
            v[p] = md.version(p)
        except md.PackageNotFoundError:
            v[p] = None
    return v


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
    venv = gym.make_vec("StewartPD-v1", num_envs=n, vectorization_mode="vector_entry_point", **train_env)
    venv.reset(seed=seed)
    _, r, _, _, _ = venv.step(A)
    venv.close()
    return float(np.median(-r))


def _fixed_target(profile: Profile, runs: dict[str, list[dict]]) -> dict:
    """COCO-style fixed-target results on the training task: a ladder of target costs from the
    random-action median down to the best cost any run found, log-spaced; per entry and target the
    expected running time (ERT, episodes), and the runtime ECDF over (run, target) pairs."""
    learners = {a: rs for a, rs in runs.items() if not _is_fixed(a)}
    if not learners:
        return {}
    best = min(min(h["best_cost"] for h in r["result"]["history"]) for rs in learners.values() for r in rs)
    high = random_median_cost(dict(profile.train_env))
    if not high > best:
        return {}
    targets = stats.target_ladder(high, best, 15)
    top = max(profile.budget_of(a) for a in learners)
    grid = np.unique(np.geomspace(1, top, 60).round())
    per = {}
    for a, rs in learners.items():
        hits = np.array([[stats.hitting_episodes(r["result"]["history"], t) for t in targets] for r in rs])
        used = np.array([r["result"]["episodes_used"] for r in rs], float)
        wall = np.array([r["result"]["wall_time_s"] for r in rs], float)
        per[a] = {
            "ert": [stats.ert(hits[:, k], used) for k in range(len(targets))],
            "successes": [int(np.isfinite(hits[:, k]).sum()) for k in range(len(targets))],
            "runs": len(rs),
            "wall_per_episode_s": float((wall / np.maximum(used, 1)).mean()),
            "ecdf": stats.runtime_ecdf(hits, grid).tolist(),
        }
    return {"targets": targets.tolist(), "random_median": high, "best_found": best, "ecdf_episodes": grid.tolist(), "entries": per,
            "definition": "ERT = episodes of all runs (unsuccessful ones with all they used) / successful runs; a run reaches a target "
                          "when its best cost so far (best sampled episode, for policy learners) is at or below it"}  # fmt: skip


def build_leaderboard(profile: Profile, runs_root: str) -> dict:
    """Everything the outputs show: per-run scores, aggregates with CIs, curves, the profile."""
    suite = suite_for(profile.suite, profile.machine)
    names = [n for n, _, _ in suite]
    groups = {n: g for n, g, _ in suite}
    runs: dict[str, list[dict]] = {}
    for agent, seed in profile.jobs():
        d = os.path.join(runs_root, agent, f"seed-{seed}")
        res = read_run_json(os.path.join(d, "result.json"))
        sc = read_run_json(os.path.join(d, "scores.json"))
        runs.setdefault(agent, []).append({"seed": seed, "result": res, "scores": sc["scores"], "anytime": sc.get("anytime") or {}})
    ref = np.array([runs[profile.reference][0]["scores"][n]["cost"] for n in names])
    from stewart_env.envs.task import TaskConfig

    t_train = TaskConfig.build(**profile.train_env).t_end  # simulated seconds per training episode
    from stewart_env.machine import load_machine

    mach = load_machine(profile.machine)
    entries = []
    mats = {}
    for agent, rs in runs.items():
        cost = np.array([[r["scores"][n]["cost"] for n in names] for r in rs])
        norm = cost / ref
        mats[agent] = norm
        reps = profile.bootstrap_reps
        e = {
            "entry": agent,
            "kind": _spec(agent).kind,
            "returns": _spec(agent).returns,
            "n_runs": len(rs),
            "training_cost": stats.interval_estimates(cost[:, :1], reps=reps),
            "heldout_normalised": heldout_estimates(profile, norm[:, 1:], reps=reps),
            # each mission group's own IQM (held-out missions), with CIs
            "groups": {g: stats.interval_estimates(norm[:, [j for j, n in enumerate(names) if j and groups[n] == g]], reps=reps)["iqm"]
                       for g in dict.fromkeys(groups[n] for n in names[1:])},
            # the stiffness the gains give: the static sag at home as a fraction of the nominal step (median over runs)
            "static_sag": (None if _spec(agent).returns != "gains" else float(np.median([static_sag(r["result"], mach) for r in rs]))),
            "all_normalised": stats.interval_estimates(norm, reps=reps),
            "failures": int(sum(r["scores"][n]["failure"] is not None for r in rs for n in names)),
            "budget": profile.budget_of(agent) if not _is_fixed(agent) else 1,
            "episodes_used": float(np.mean([r["result"]["episodes_used"] for r in rs])),
            "wall_time_s": float(np.mean([r["result"]["wall_time_s"] for r in rs])),
            # the time not spent simulating: the tuner's own overhead (and the run's bookkeeping)
            "sim_time_s": float(np.mean([r["result"].get("sim_time_s", 0.0) for r in rs])),
            "overhead_s": float(np.mean([r["result"]["wall_time_s"] - r["result"].get("sim_time_s", 0.0) for r in rs])),
            "simulated_s": float(np.mean([r["result"]["episodes_used"] for r in rs]) * t_train),
            "per_mission": {
                n: {m: float(np.median([r["scores"][n][m] for r in rs])) for m in METRICS} | {"normalised_cost": float(np.median(norm[:, j]))}
                for j, n in enumerate(names)
            },
        }
        if not _is_fixed(agent):
            e["anytime"] = _anytime_entry(profile, agent, rs, names, ref, reps)
            grid = np.unique(np.linspace(0, profile.budget_of(agent), 21)[1:].round())
            curves = np.array([_curve(r["result"]["history"], grid) for r in rs])
            ok = ~np.isnan(curves).any(axis=0)
            e["curve"] = {"episodes": grid[ok].tolist(), **stats.curve_iqm(curves[:, ok], reps=min(reps, 1000))}
        entries.append(e)
    entries.sort(key=lambda e: (e["heldout_normalised"]["iqm"]["value"], e["entry"]))
    for rank, e in enumerate(entries, 1):
        e["rank"] = rank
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
         "kp": r["result"]["kp"], "kd": r["result"]["kd"]}
        for a, rs in runs.items() for r in rs for j, n in enumerate(names)
    ]  # fmt: skip
    fixed_target = _fixed_target(profile, runs)
    weights = stats.group_weights([groups[n] for n in names[1:]], SUITE_AGGREGATE.get(profile.suite, "missions"))
    return {
        "fixed_target": fixed_target,
        "profile": asdict(profile),
        "machine": {"name": mach.name, "file": mach.path, "parameters": dict(mach.summary())},
        "versions": _versions(),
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
        },
    }


# ---------------------------------------------------------------------------- outputs


def _fmt(ie: dict, digits: int = 3) -> str:
    return f"{ie['value']:.{digits}f} [{ie['ci_low']:.{digits}f}, {ie['ci_high']:.{digits}f}]"


def leaderboard_markdown(board: dict) -> str:
    p = board["profile"]
    lines = [
        f"# Leaderboard: profile `{p['name']}`, machine `{(board.get('machine') or {}).get('name', 'table1')}`",
        "",
        f"Budget {p['budget']} episodes per run on the training task ({board['protocol']['training_task']}), seeds {p['seeds']}; "
        f"every entry scored on {len(board['missions']) - 1} held-out missions (suite `{p.get('suite', 'paper')}`). "
        f"Score: eq. 16 cost divided by the `{p['reference']}` entry's cost on "
        "the same mission (lower is better; 1 = the paper's gains). Ranked by the "
        + ("group-weighted IQM of the held-out scores (below the table); " if "mission groups" in board["protocol"]["ranking"] else "IQM of the held-out scores; ")
        + "brackets are 95 % stratified-bootstrap confidence intervals.",
        "",
        "| rank | entry | kind | runs | held-out IQM | held-out median | held-out mean | training-task cost (IQM) | failures | episodes | simulated (s) | wall (s) | overhead (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for e in board["entries"]:
        h = e["heldout_normalised"]
        lines.append(
            f"| {e['rank']} | {e['entry']} | {e['kind']} | {e['n_runs']} | {_fmt(h['iqm'])} | {_fmt(h['median'])} | {_fmt(h['mean'])} | "
            f"{_fmt(e['training_cost']['iqm'], 4)} | {e['failures']} | {e['episodes_used']:.0f} | {e.get('simulated_s', 0.0):.0f} | "
            f"{e['wall_time_s']:.1f} | {e.get('overhead_s', 0.0):.1f} |"
        )
    pr = board["protocol"]
    if pr.get("group_weights"):
        lines += ["", f"Ranking: {pr['ranking']}; each group's share of it: "
                  + ", ".join(f"{g} {100 * w:.0f} %" for g, w in pr["group_weights"].items()) + "."]
    if pr.get("sources"):
        lines += ["", "Actuator, sensor and controller of the training task from: "
                  + ", ".join(f"{k} {v}" for k, v in pr["sources"].items()) + " (a machine file's own tables win over a preset)."]
    gnames = list(dict.fromkeys(g for e in board["entries"] for g in (e.get("groups") or {})))
    if gnames:
        lines += ["", "## Mission groups: held-out IQM per group", "",
                  "Normalised as above; static sag: the sag of the gains under the static leg load at home, as a fraction of the nominal step "
                  "(median over runs; a stiffness metric, not in the ranking; - for policies).", "",
                  "| entry | " + " | ".join(gnames) + " | static sag |", "| --- |" + " --- |" * (len(gnames) + 1)]  # fmt: skip
        for e in board["entries"]:
            g = e.get("groups") or {}
            sag = e.get("static_sag")
            lines.append(f"| {e['entry']} | " + " | ".join(_fmt(g[n]) if n in g else "-" for n in gnames) + f" | {'-' if sag is None else f'{sag:.4f}'} |")
    own = [e for e in board["entries"] if e["kind"] == "learner" and e.get("budget", p["budget"]) != p["budget"]]
    if own:
        lines += ["", "Entries run at their own budget (`agent_config.<entry>.budget`), compare them at that budget in the anytime table: "
                  + ", ".join(f"`{e['entry']}` {e['budget']} episodes" for e in own) + "."]
    lines += ["", "Overhead: wall time not spent simulating (the tuner's own computation and the run's bookkeeping); "
              "simulated: episodes x the training task's horizon."]
    top = board["probability_of_improvement"]["top"]
    lines += ["", f"## Probability that `{top}` beats each entry on a held-out mission", "", "| vs | P(improvement) |", "| --- | --- |"]
    for k, v in board["probability_of_improvement"]["vs"].items():
        lines.append(f"| {k} | {_fmt(v, 2)} |")
    marks = sorted({int(k) for e in board["entries"] for k in (e.get("anytime") or {})})
    if marks:
        lines += ["", "## Anytime: held-out IQM after 100, 300, 1000 and 3000 episodes", "",
                  "What each learner would deliver at that budget (its best gains or schedule so far, or its policy then), scored on the held-out suite.", "",
                  "| entry | " + " | ".join(f"{m} episodes" for m in marks) + " |", "| --- |" + " --- |" * len(marks)]  # fmt: skip
        for e in board["entries"]:
            if e["kind"] != "learner":
                continue
            a = e.get("anytime") or {}
            lines.append(f"| {e['entry']} | " + " | ".join(_fmt(a[str(m)]) if str(m) in a else "-" for m in marks) + " |")
    ft = board.get("fixed_target") or {}
    if ft:
        T = ft["targets"]
        pick = sorted({0, len(T) // 4, len(T) // 2, (3 * len(T)) // 4, len(T) - 1})
        lines += ["", "## Fixed target: expected running time to reach a training-task cost", "",
                  f"Targets log-spaced from the median cost of random gains ({ft['random_median']:.4f}) to the best cost any run found "
                  f"({ft['best_found']:.4f}); {len(T)} in `leaderboard.json`, {len(pick)} here. ERT in episodes (COCO: unsuccessful runs count "
                  "with all the episodes they used; inf when no run reached it), successful runs in brackets. The runtime ECDF over all "
                  "(run, target) pairs is `figures/ecdf.png`.", "",
                  "| entry | " + " | ".join(f"cost <= {T[k]:.4f}" for k in pick) + " |", "| --- |" + " --- |" * len(pick)]  # fmt: skip
        order = [e["entry"] for e in board["entries"] if e["entry"] in ft["entries"]]
        for a in order:
            d = ft["entries"][a]
            lines.append(f"| {a} | " + " | ".join(("inf" if not np.isfinite(d['ert'][k]) else f"{d['ert'][k]:.0f}") + f" ({d['successes'][k]}/{d['runs']})" for k in pick) + " |")
    names = [m["name"] for m in board["missions"]]
    lines += ["", "## Median cost per mission", "", "| entry | " + " | ".join(names) + " |", "| --- |" + " --- |" * len(names)]
    for e in board["entries"]:
        lines.append(f"| {e['entry']} | " + " | ".join(f"{e['per_mission'][n]['cost']:.4f}" for n in names) + " |")
    lines += ["", "## Median step metrics on the training task", "", "| entry | settling time (s) | overshoot (%) | steady-state error (mm) | peak force (kN) |", "| --- | --- | --- | --- | --- |"]
    for e in board["entries"]:
        m = e["per_mission"][names[0]]
        lines.append(f"| {e['entry']} | {m['settling_time']:.4f} | {100 * m['overshoot']:.2f} | {1e3 * m['steady_state_error']:.3f} | {m['peak_force'] / 1e3:.1f} |")
    circ = [n for n in names if n.startswith("circle")]
    lines += ["", "## Circle (eq. 17): median task-space error", "", "| entry | " + " | ".join(f"{n} max (mm)" for n in circ) + " |", "| --- |" + " --- |" * len(circ)]
    for e in board["entries"]:
        lines.append(f"| {e['entry']} | " + " | ".join(f"{1e3 * e['per_mission'][n]['task_error_max']:.4f}" for n in circ) + " |")
    v = board["versions"]
    lines += ["", "Figures: `figures/`. Everything (per-seed scores, the profile, package versions): `leaderboard.json`, `leaderboard.csv`.",
              "", "Versions: " + ", ".join(f"{k} {val}" for k, val in v.items() if val) + "."]
    return "\n".join(lines) + "\n"


CSV_FIELDS = ("entry", "seed", "mission", "group", *METRICS, "normalised_cost", "failure", "episodes_used", "wall_time_s", "machine")


def leaderboard_csv(board: dict) -> str:
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(CSV_FIELDS)
    machine = (board.get("machine") or {}).get("name", "table1")
    for r in board["runs"]:
        r = {**r, "machine": machine}
        w.writerow([("" if r[k] is None else repr(r[k]) if isinstance(r[k], float) else r[k]) for k in CSV_FIELDS])
    return buf.getvalue()


def write_outputs(board: dict, out: str, *, figures: bool = True, runs_root: str | None = None) -> None:
    os.makedirs(out, exist_ok=True)
    atomic_write(os.path.join(out, "leaderboard.md"), leaderboard_markdown(board).encode())
    atomic_json(os.path.join(out, "leaderboard.json"), board)
    atomic_write(os.path.join(out, "leaderboard.csv"), leaderboard_csv(board).encode())
    if figures:
        from .figures import leaderboard_figures

        leaderboard_figures(board, os.path.join(out, "figures"))


