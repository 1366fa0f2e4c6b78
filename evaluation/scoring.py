"""Scoring one run: what it delivered (gains or a policy, :mod:`agents.policy`) on every mission of a
held-out suite, and at each anytime budget; one job (tune, then score); whether a stored run is stale."""

from __future__ import annotations

import json
import os
import time


from stewart_env.io import atomic_json, json_safe

from .certification import certification_task, certify_run
from .profile import is_fixed, spec_of
from .suite import METRICS, SHARED_TASK_KEYS, suite_for


def score_entry(result: dict, run_dir: str, suite: str = "paper", policy=None) -> dict[str, dict]:
    """Score a tuned entry on every mission of ``suite``: ``{mission: {metric: value, "failure": ...}}``.

    What the entry delivered is its artifact (:func:`agents.policy.artifact_of`): fixed gains,
    scored by StewartPD-v1, or a policy, run on StewartGainSchedule-v1. Mission ``j`` resets with
    seed ``j`` (its payload, randomised machine and sensor noise are then the same for every
    entry). ``policy`` (an artifact's :class:`~agents.policy.Gains` or policy, or anything with
    SB3's ``predict``) overrides what the result delivers."""
    from agents import registry
    from agents.policy import Gains, artifact_of, load_artifact
    from stewart_env import StewartGainScheduleEnv, StewartPDEnv

    out: dict[str, dict] = {}
    # the training task's objective (and circle start) apply to every mission of the suite
    common = {k: v for k, v in (result.get("env_kwargs") or {}).items() if k in SHARED_TASK_KEYS}
    missions = suite_for(suite, (result.get("env_kwargs") or {}).get("machine"))
    if policy is not None:
        delivered = policy
    elif result.get("agent") in registry.names():  # the tuner's spec loads what it delivers
        delivered = registry.get(result["agent"]).load_artifact(result, run_dir)
    else:  # a run of a tuner no longer installed: its artifact is plain data
        delivered = load_artifact(artifact_of(result, run_dir), run_dir)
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




def warm_up(agent: str, train_env: dict) -> float:
    """Run one episode of the agent's environment, single and vectorised, before its run, so
    that compiling the kernels (or loading them from numba's cache) is not counted in the run's
    wall time; returns the seconds it took."""
    import gymnasium as gym
    import numpy as np

    from agents.evaluator import freeze, evaluate_chunk

    t = time.perf_counter()
    env_id = spec_of(agent).env_id
    env = gym.make(env_id, **train_env)
    env.reset(seed=0)
    while True:
        _, _, term, trunc, _ = env.step(np.zeros(12, np.float32))
        if term or trunc:
            break
    env.close()
    if env_id.startswith("StewartPD"):
        evaluate_chunk(env_id, freeze(train_env), np.zeros((1, 12)), 0)
    else:
        v = gym.make_vec(env_id, num_envs=1, vectorization_mode="vector_entry_point", **train_env)
        v.reset(seed=0)
        for _ in range(2):
            v.step(np.zeros((1, 12), np.float32))
        v.close()
    return time.perf_counter() - t


def run_job(agent: str, seed: int, budget: int, config: dict, train_env: dict, run_dir: str, suite: str = "paper") -> dict:
    """Tune (resuming a checkpoint if one is there) and score one (agent, seed) on ``suite``; the
    kernels' first compile (:func:`warm_up`) is timed apart (``compile_s``)."""
    from agents import run_agent

    compile_s = warm_up(agent, train_env)
    t = time.perf_counter()
    b = 1 if is_fixed(agent) else budget
    result = run_agent(agent, b, seed, run_dir, resume=None, config=config, env_kwargs=train_env, progress=False)
    scores = score_entry(result, run_dir, suite)
    anytime = anytime_scores(result, run_dir, suite)
    rec = {"agent": agent, "seed": seed, "result": result, "scores": scores, "anytime": anytime, "job_wall_time_s": time.perf_counter() - t, "compile_s": compile_s}
    cert = certify_run(result, run_dir, train_env)  # not in the run's wall time: the board's check, not the tuner's work
    if cert is not None:
        rec["certificate"] = cert
    return rec




def stale_reason(d: str, agent: str, budget: int, config: dict, train_env: dict) -> str | None:
    """Why the finished run in ``d`` does not belong to this profile's job (None if it does):
    its recorded budget, options and training task are compared with the job's."""
    try:
        with open(os.path.join(d, "result.json")) as f:
            res = json.load(f)
    except (OSError, json.JSONDecodeError) as e:
        return f"its result.json is unreadable ({e})"
    diffs = []
    b = 1 if is_fixed(agent) else budget
    if res.get("budget") != b:
        diffs.append(f"budget {res.get('budget')} (profile: {b})")
    have = res.get("config") or {}
    for k, v in config.items():
        if json_safe(have.get(k)) != json_safe(v):
            diffs.append(f"option {k} = {have.get(k)!r} (profile: {v!r})")
    if json_safe(res.get("env_kwargs") or {}) != json_safe(train_env):
        diffs.append(f"training task {res.get('env_kwargs')!r} (profile: {train_env!r})")
    return "; ".join(diffs) or None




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
    complete = all(n in sc["scores"] and all(m in sc["scores"][n] for m in METRICS) for n in names)
    # a run of a task with margin requirements recorded before the board certified its gains
    uncertified = "certificate" not in sc and certification_task(result.get("env_kwargs") or {}) is not None
    if complete and not uncertified:
        return
    t = time.perf_counter()
    if not complete:
        sc["scores"] = score_entry(result, d, suite)
        sc["rescored_s"] = time.perf_counter() - t
    if uncertified:
        sc["certificate"] = certify_run(result, d)
    atomic_json(os.path.join(d, "scores.json"), sc)
    print(f"rescored {d} (its scores lacked " + " and ".join(w for w, x in (("metrics of this version", not complete), ("a certificate", uncertified)) if x) + ")",
          flush=True)  # fmt: skip
