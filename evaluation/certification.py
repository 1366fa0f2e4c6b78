"""Certifying a board run: whether the gains it delivered meet the training task's requirements.

A realistic board ranks what an engineer could ship. For every run, :func:`certify_run` checks
what it delivered against the margin requirements of its training task (the machine's
``[requirements]`` on the realistic track, docs/machines.md), on the nominal machine (no
training distribution, no randomised machine) at home at each requirement payload, each loop
linearised at the equilibrium the gains hold (:func:`agents.certificate.certify_margins`, the
certificate's own margins), and measures the saturation share: the fraction of the training
step's samples at which some leg's command is at the actuator's force limit (fixed gains only).

A gain schedule or a policy is certified at every distinct gain set it commands on the training
step (frozen-gain margins, the worst of them): time-varying gains have no margin of their own,
and the frozen check is the one an engineer would make.

:func:`constrained_cost` is the score of a mission for a run that fails: the cost of a stroke
failure at the start (:func:`stewart_env.cost.failure_cost`), larger than any successful cost.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["certify_run", "certify_gains", "certification_task", "constrained_cost", "FAILURE_NAME"]

#: the ``failure`` a run's mission scores carry on the constrained board when its gains fail
FAILURE_NAME = "requirements not met"
#: at most this many distinct gain sets of a schedule are certified (evenly spaced in the order
#: they are first commanded, the first and the last included)
MAX_SCHEDULE_GAINS = 16


def certification_task(train_env: dict):
    """The task the delivered gains are certified on: the training task's nominal step (its
    machine, preset, actuator, sensor, controller and requirements; no training distribution
    and no machine randomisation), or None when it has no margin requirement."""
    from stewart_env.constraint import MARGIN_REQUIREMENTS
    from stewart_env.envs.task import TaskConfig

    task = TaskConfig.build(**{k: v for k, v in (train_env or {}).items() if k not in ("distribution", "randomise")})
    req = task.requirements
    if req is None or not set(req.limits) & set(MARGIN_REQUIREMENTS):
        return None
    return task


def _delivered_gains(result: dict, run_dir: str, task) -> list[tuple[np.ndarray, np.ndarray]]:
    """The gain sets a run delivers: one for fixed gains; a schedule's distinct ones on the task."""
    from agents import registry
    from agents.policy import Gains, artifact_of, load_artifact
    from stewart_env import StewartGainScheduleEnv

    if result.get("agent") in registry.names():
        delivered = registry.get(result["agent"]).load_artifact(result, run_dir)
    else:
        delivered = load_artifact(artifact_of(result, run_dir), run_dir)
    if isinstance(delivered, Gains):
        return [(np.asarray(delivered.kp, float), np.asarray(delivered.kd, float))]
    ci = (result.get("env_kwargs") or {}).get("control_interval")
    env = StewartGainScheduleEnv(control_interval=ci, **task._args)
    obs, _ = env.reset(seed=0)
    sets: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}
    while True:
        a, _ = delivered.predict(obs, deterministic=True)
        obs, _, term, trunc, info = env.step(a)
        kp, kd = np.asarray(info["kp"], float), np.asarray(info["kd"], float)
        sets.setdefault(np.concatenate([kp, kd]).tobytes(), (kp, kd))
        if term or trunc:
            break
    env.close()
    out = list(sets.values())
    if len(out) > MAX_SCHEDULE_GAINS:
        out = [out[i] for i in np.unique(np.linspace(0, len(out) - 1, MAX_SCHEDULE_GAINS).round().astype(int))]
    return out


def saturation_share(task, kp: np.ndarray, kd: np.ndarray) -> float | None:
    """The fraction of the training step's samples at which some leg's command is at or beyond the
    force limit (None without a limit)."""
    from stewart_env import simulate

    flim = task.actuator.force_limit
    if flim is None:
        return None
    model = task.make_model(task.payload)
    tr = simulate(model, kp, kd, task.make_mission(model), **task.sim_kwargs(), record=True)
    F = tr.F_cmd if tr.F_cmd is not None else tr.F
    return float(np.mean(np.any(np.abs(F) >= flim, axis=1)))


def certify_run(result: dict, run_dir: str, train_env: dict | None = None) -> dict | None:
    """The run's certificate (None when its training task has no margin requirement):
    ``{"pass", "constraint_violation", "shortfall", "worst_requirement", "margins", "saturation_share",
    "gain_sets", "requirements", "where"}``; ``margins`` are the worst over the payloads (and over a
    schedule's gain sets), each capped as in the environments' ``info``."""
    env = result.get("env_kwargs") if train_env is None else train_env
    task = certification_task(env or {})
    if task is None:
        return None
    return _certificate(task, _delivered_gains(result, run_dir, task))


def certify_gains(train_env: dict, kp: Any, kd: Any) -> dict | None:
    """:func:`certify_run` of one fixed gain set ``kp``, ``kd`` on the training task ``train_env``."""
    task = certification_task(train_env or {})
    return None if task is None else _certificate(task, [(np.asarray(kp, float), np.asarray(kd, float))])


def _certificate(task, gains: list[tuple[np.ndarray, np.ndarray]]) -> dict:
    from agents.certificate import certify_margins
    from stewart_env.constraint import INFO_CAPS

    model = task.machine_spec.model
    worst: dict[str, Any] | None = None
    m: dict[str, Any] = {"stable": True}
    sat = None
    for kp, kd in gains:
        r = certify_margins(task, kp, kd, poses=[model.home])
        if worst is None or r["constraint_violation"] > worst["constraint_violation"]:
            worst = r
        m["stable"] = m["stable"] and r["margins"]["stable"]
        for key in INFO_CAPS:  # the worst of each margin over the gain sets
            if key in r["margins"]:
                m[key] = min(m.get(key, np.inf), r["margins"][key])
    if len(gains) == 1:  # a schedule's frozen gains would not say how long the schedule itself saturates
        sat = saturation_share(task, *gains[0])
    short = worst["constraint_shortfall"]
    return {
        "pass": bool(worst["feasible"]),
        "constraint_violation": float(worst["constraint_violation"]),
        "shortfall": {k: float(v) for k, v in short.items()},
        "worst_requirement": None if worst["feasible"] else max(short, key=short.get),
        "margins": {"stable": bool(m["stable"]), **{k: float(min(m[k], cap)) for k, cap in INFO_CAPS.items() if k in m}},
        "saturation_share": sat,
        "gain_sets": len(gains),
        "requirements": {k: v for k, v in task.requirements.limits.items()},
        "where": f"home of {task.machine_spec.name}, payloads {list(task.requirements.payloads or ()) or 'default (0, half and all of max_payload)'}; "
                 "loops at the held equilibrium (agents.certificate.certify_margins)",
    }  # fmt: skip


def constrained_cost(train_env: dict, mission_kwargs: dict) -> float:
    """A failing run's score on a mission: the eq. 16 cost of a stroke failure at t = 0 there."""
    from stewart_env.envs.task import TaskConfig

    from .suite import SHARED_TASK_KEYS

    common = {k: v for k, v in (train_env or {}).items() if k in SHARED_TASK_KEYS}
    task = TaskConfig.build(**{**common, **mission_kwargs})
    model = task.make_model(task.payload if task.payload is not None else 0.0)
    return float(task.cost({"t_end": 0.0}, FAILURE_NAME, model)["cost"])
