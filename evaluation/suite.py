"""The held-out evaluation suite: missions no agent trained on, plus the training task.

Each entry is a name and the StewartPD-v1 arguments that define it. The training task is the
environment's default (the 0.1 m step of all six legs, 1 s, no payload, no gravity
compensation). The suites are written for Table I; :func:`suite_for` carries them to another
machine (a profile's ``machine``) by the machine's own sizes.
"""

from __future__ import annotations

import re
from typing import Any

import numpy as np

TRAIN_TASK: dict = {}

#: (name, group, env kwargs)
SUITE: list[tuple[str, str, dict]] = [
    ("step 0.10 m (training task)", "step", {}),
    ("step 0.05 m", "step", {"step_amplitude": 0.05}),
    ("step -0.10 m", "step", {"step_amplitude": -0.10}),
    ("step 0.10 m, legs 1-3 only", "step", {"step_direction": [1, 1, 1, 0, 0, 0]}),
    ("pitch step 0.05 rad", "tilt", {"mission": "pose_step", "step_target": [0.0, 0.0, 1.0, 0.0, 0.05, 0.0]}),
    ("roll 0.05 rad + heave 0.05 m", "tilt", {"mission": "pose_step", "step_target": [0.0, 0.0, 1.05, 0.05, 0.0, 0.0]}),
    ("yaw step 0.05 rad", "tilt", {"mission": "pose_step", "step_target": [0.0, 0.0, 1.0, 0.0, 0.0, 0.05]}),
    ("step 0.10 m, +50 kg", "payload", {"payload": 50.0}),
    ("step 0.10 m, +100 kg", "payload", {"payload": 100.0}),
    ("step 0.10 m, +200 kg", "payload", {"payload": 200.0}),
    ("step 0.10 m, gravity compensated", "gravity-comp", {"gravity_compensation": True}),
    ("circle (eq. 17)", "circle", {"mission": "circle"}),
    ("circle, +50 kg", "circle", {"mission": "circle", "payload": 50.0}),
    ("circle, +100 kg", "circle", {"mission": "circle", "payload": 100.0}),
    ("circle, +200 kg", "circle", {"mission": "circle", "payload": 200.0}),
    ("circle, gravity compensated", "gravity-comp", {"mission": "circle", "gravity_compensation": True}),
]

#: machines drawn per episode for the realistic track: the platform's mass and inertia, the legs'
#: masses and the actuator's force limit and lag vary around the preset (each mission is scored
#: with its own reset seed, so every entry meets the same draws)
RANDOMISED_MACHINE = {
    "platform_mass_scale": (0.8, 1.25),
    "platform_inertia_scale": (0.5, 2.0),
    "leg_mass_scale": (0.8, 1.25),
    "force_limit": (3300.0, 5500.0),
    "time_constant": (0.004, 0.012),
}

#: the realistic track (used with ``train_env = {preset = "realistic"}``), the benchmark: five
#: groups of missions that measure tuning, each with equal weight in the headline aggregate
#: (:data:`SUITE_AGGREGATE`). Tracking missions run with gravity feed-forward, as real motion
#: controllers run them: without it a circle's cost is the PD's static sag (on the first
#: realistic board its ranking followed sum 1/Kp with Spearman rho = 1.000 on all four
#: uncompensated circles, and those 8 of 20 missions ranked entries by stiffness alone; docs/harness.md).
#: The sag is reported as its own stiffness metric instead (the board's ``static_sag``).
GC = {"gravity_compensation": True}
REALISTIC_SUITE: list[tuple[str, str, dict]] = [
    ("step 0.10 m (training task)", "step", {}),
    ("step 0.05 m", "step", {"step_amplitude": 0.05}),
    ("step -0.10 m", "step", {"step_amplitude": -0.10}),
    ("step 0.10 m, legs 1-3 only", "step", {"step_direction": [1, 1, 1, 0, 0, 0]}),
    ("step 0.10 m, gravity compensated", "step", dict(GC)),
    ("pitch step 0.05 rad", "pose-step", {"mission": "pose_step", "step_target": [0.0, 0.0, 1.0, 0.0, 0.05, 0.0]}),
    ("roll 0.05 rad + heave 0.05 m", "pose-step", {"mission": "pose_step", "step_target": [0.0, 0.0, 1.05, 0.05, 0.0, 0.0]}),
    ("yaw step 0.05 rad", "pose-step", {"mission": "pose_step", "step_target": [0.0, 0.0, 1.0, 0.0, 0.0, 0.05]}),
    ("step 0.10 m, +50 kg", "payload", {"payload": 50.0}),
    ("step 0.10 m, +100 kg", "payload", {"payload": 100.0}),
    ("step 0.10 m, +200 kg", "payload", {"payload": 200.0}),
    ("circle (eq. 17), feed-forward", "tracking", {"mission": "circle", **GC}),
    ("circle, +50 kg, feed-forward", "tracking", {"mission": "circle", "payload": 50.0, **GC}),
    ("circle, +100 kg, feed-forward", "tracking", {"mission": "circle", "payload": 100.0, **GC}),
    ("circle, +200 kg, feed-forward", "tracking", {"mission": "circle", "payload": 200.0, **GC}),
] + [
    (f"step 0.10 m, randomised machine {c}", "randomised", {"randomise": RANDOMISED_MACHINE, "payload_range": (0.0, 100.0)}) for c in "ABC"
] + [
    (f"circle, randomised machine {c}, feed-forward", "randomised", {"mission": "circle", "randomise": RANDOMISED_MACHINE, "payload_range": (0.0, 100.0), **GC})
    for c in "AB"
]  # fmt: skip

SUITES = {"paper": SUITE, "realistic": REALISTIC_SUITE}
#: how a suite's held-out scores make the headline aggregate: ``"missions"``, the IQM over every
#: run x mission (the paper track, as published); ``"groups"``, the mean over the mission groups
#: of each group's IQM, so that every group weighs the same (five groups: 20 % each)
SUITE_AGGREGATE = {"paper": "missions", "realistic": "groups"}

#: the training task's arguments that apply to every mission of the suite as well (the
#: machine, the objective, the actuator, sensing and control of the machine)
SHARED_TASK_KEYS = ("machine", "geometry", "objective", "circle_start", "cost_weights", "preset", "actuator", "sensor", "control_period")


def _factors(machine: Any) -> tuple[float, float, float, float, np.ndarray] | None:
    """(length, angle, payload, force, time) factors from Table I to ``machine``, with its home;
    None for Table I itself."""
    from stewart_env.machine import load_machine

    t1, m = load_machine("table1"), load_machine(machine)
    rp = lambda mm: float(np.linalg.norm(mm.model.platform_joints[:, :2], axis=1).max())  # noqa: E731
    a = m.task.step_amplitude / t1.task.step_amplitude
    ang = a * rp(t1) / rp(m)  # the same leg motion relative to the step
    p = m.task.max_payload / t1.task.max_payload
    f = float(np.abs(m.model.static_forces()).max() / np.abs(t1.model.static_forces()).max())
    ts = m.task.time_scale
    if (a, ang, p, ts) == (1.0, 1.0, 1.0, 1.0) and np.array_equal(m.model.home, t1.model.home):
        return None
    return a, ang, p, f, ts, m.model.home


def _fmt_len(v: float) -> str:
    return f"{v * 1e3:.3g} mm" if abs(v) < 0.01 else f"{v:.3g} m"


def suite_for(name: str, machine: Any = None) -> list[tuple[str, str, dict]]:
    """The suite ``name`` on ``machine`` (a shipped name or a machine file; None or Table I: the
    suite as written). Lengths scale with the machine's nominal step, angles so that the legs move
    alike relative to the step (the step ratio times the ratio of platform-joint radii), payloads
    with ``max_payload``, force limits with the largest static leg force, time constants with the
    time scale; pose targets are offsets from the machine's home. Names show the new values."""
    base = SUITES[name]
    fac = None if machine is None else _factors(machine)
    if fac is None:
        return base
    a, ang, p, f, ts, home = fac
    t1_home = np.array([0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    out = []
    for n, g, kw in base:
        kw = dict(kw)
        if "step_amplitude" in kw:
            kw["step_amplitude"] = kw["step_amplitude"] * a
        if "step_target" in kw:
            d = np.asarray(kw["step_target"], float) - t1_home
            kw["step_target"] = (home + d * np.r_[[a] * 3, [ang] * 3]).tolist()
        if "payload" in kw:
            kw["payload"] = kw["payload"] * p
        if "payload_range" in kw:
            kw["payload_range"] = tuple(v * p for v in kw["payload_range"])
        if "randomise" in kw:
            r = dict(kw["randomise"])
            if "force_limit" in r:
                r["force_limit"] = tuple(v * f for v in r["force_limit"])
            if "time_constant" in r:
                r["time_constant"] = tuple(v * ts for v in r["time_constant"])
            kw["randomise"] = r
        n = re.sub(r"(-?\d+\.\d+) m\b", lambda mt: _fmt_len(float(mt.group(1)) * a), n)
        n = re.sub(r"(\d+\.\d+) rad", lambda mt: f"{float(mt.group(1)) * ang:.3g} rad", n)
        n = re.sub(r"\+(\d+) kg", lambda mt: f"+{float(mt.group(1)) * p:.3g} kg", n)
        out.append((n, g, kw))
    return out

#: metrics reported per entry and mission (keys of the environments' info)
METRICS = ("cost", "settling_time", "overshoot", "steady_state_error", "task_error_max", "task_error_rms", "peak_force", "peak_force_stages")
