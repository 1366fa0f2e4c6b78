"""The stability-margin requirements as a per-episode constraint: what the environments report in
``info["constraint_violation"]`` and ``info["margins"]``.

A gain set is checked against the margin requirements of a
:class:`~stewart_env.requirements.Requirements` table (``gain_margin_min_db``,
``phase_margin_min_deg``, ``uniform_gain_margin_min_db``, ``disk_margin_min``; the
step-response requirements need the certificate's simulations, :mod:`agents.certificate`) on the
nominal machine at home, at each of the requirement's payloads (default 0, half and all of
``max_payload``), under the task's actuator, sensor and controller. The plants are linearised once,
when the constraint is built, at the commanded pose: the equilibrium a PD without gravity
compensation holds sags below it by about load / Kp (about 1 mm at Kp = 1e6 N/m on Table I),
which moves the margins by under 1 % in the gain box (tests/test_constraint.py); the certificate
linearises at the sagged equilibrium itself.

The violation is dimensionless, 0 when every requirement holds: the sum over the requirements of
the largest relative shortfall over the payloads, ``max(0, (limit - value) / limit)``. An
unstable closed loop has every margin 0, so each requirement adds 1: the violation is finite and
at most the number of requirements.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .margins import DEFAULT_POINTS, margins, plant_response

__all__ = ["MarginConstraint", "MARGIN_REQUIREMENTS", "INFO_KEYS", "INFO_CAPS", "violation", "signed_values", "constraint_result"]

#: requirement key -> the key of :func:`stewart_env.margins.margins` it bounds from below
MARGIN_REQUIREMENTS = {
    "gain_margin_min_db": "gain_margin_min_db",
    "phase_margin_min_deg": "phase_margin_min_deg",
    "uniform_gain_margin_min_db": "uniform_gain_margin_db",
    "disk_margin_min": "disk_margin",
}


#: the margins in ``info``, each capped (a loop with no crossing has an infinite margin; info's
#: numbers are finite): dB, deg, dB, alpha
INFO_CAPS = {"gain_margin_min_db": 100.0, "phase_margin_min_deg": 180.0, "uniform_gain_margin_db": 40.0, "disk_margin": 2.0}
#: the keys :meth:`MarginConstraint.info` adds (the margins only where a requirement names them)
INFO_KEYS = ("constraint_violation", "feasible", "closed_loop_stable", *INFO_CAPS)


def violation(limits: dict[str, float], measured: list[dict]) -> tuple[float, dict[str, float]]:
    """``(total, per requirement)``: each requirement's largest relative shortfall over the
    ``measured`` margins (dicts of :func:`stewart_env.margins.margins`), and their sum."""
    per = {k: max(0.0, g) for k, g in signed_values(limits, measured).items()}
    return float(sum(per.values())), per


def signed_values(limits: dict[str, float], measured: list[dict]) -> dict[str, float]:
    """Each requirement's signed value, ``(limit - value) / limit`` at its worst point, clipped to
    [-1, 1]: <= 0 where it holds (a constraint ``g <= 0``, as pycma, Optuna, Nevergrad and scipy
    take one), its positive part the relative shortfall."""
    out = {}
    for key, lim in limits.items():
        worst = -1.0
        for m in measured:
            v = m[MARGIN_REQUIREMENTS[key]]
            worst = max(worst, (lim - v) / lim if np.isfinite(v) else -1.0)
        out[key] = float(min(max(worst, -1.0), 1.0))
    return out


def constraint_result(limits: dict[str, float], measured: list[dict], where: list[tuple[int, float]], *, with_pose: bool = True) -> dict[str, Any]:
    """What :meth:`MarginConstraint.evaluate` returns, from the margins ``measured`` at the points
    ``where`` (``(pose index, payload)`` each): the violation, feasibility, each requirement's
    shortfall and signed value, and the worst of each margin with its payload (and pose index)."""
    total, per = violation(limits, measured)
    worst: dict[str, Any] = {"stable": all(m["stable"] for m in measured)}
    for key in MARGIN_REQUIREMENTS.values():
        vals = [m.get(key) for m in measured]
        if any(v is None for v in vals):
            continue
        i = int(np.argmin(vals))
        worst[key], worst[f"{key}_payload"] = float(vals[i]), where[i][1]
        if with_pose:
            worst[f"{key}_pose"] = where[i][0]
    return {"constraint_violation": total, "feasible": total == 0.0, "margins": worst, "constraint_shortfall": per,
            "constraint_values": signed_values(limits, measured)}  # fmt: skip


class MarginConstraint:
    """The margin requirements of ``requirements`` on ``machine`` (see the module docstring).

    ``actuator``, ``sensor``, ``control_period``: the task's loop. ``evaluate(kp, kd)`` returns
    ``{"constraint_violation", "feasible", "margins", "constraint_shortfall", "constraint_values"}``,
    ``margins`` holding the worst value of each margin over the payloads, the payload where each is
    worst, and ``stable``; ``constraint_shortfall`` each requirement's share of the violation and
    ``constraint_values`` its signed value (:func:`signed_values`, <= 0 where it holds). ``poses``
    (6-vectors; default home only) checks every pose x payload (the certificate's grid), each
    plant linearised at its commanded pose; then ``margins`` also names the worst pose's index.
    Results are cached per gain set."""

    def __init__(self, machine, requirements, *, actuator=None, sensor=None, control_period: float | None = None, points: int = DEFAULT_POINTS,
                 poses: Any = None):  # fmt: skip
        self.limits = {k: v for k, v in requirements.limits.items() if k in MARGIN_REQUIREMENTS}
        if not self.limits:
            raise ValueError(f"the requirements set no margin requirement (of {list(MARGIN_REQUIREMENTS)}): {requirements.to_dict()}")
        hi = machine.task.max_payload
        self.payloads = tuple(float(p) for p in (requirements.payloads or (0.0, 0.5 * hi, hi)))
        # the poses (default home only: the per-episode constraint); the certificate's grid with poses=
        home = np.asarray(machine.model.home, float)
        self.poses = (home,) if poses is None else tuple(np.asarray(q, float) for q in poses)
        if not self.poses or any(q.shape != (6,) or not np.all(np.isfinite(q)) for q in self.poses):
            raise ValueError(f"poses must be finite 6-vectors (x, y, z, roll, pitch, yaw), got {poses!r}")
        self.requirements = requirements
        self._points = [(i, p) for i in range(len(self.poses)) for p in self.payloads]  # (pose index, payload)
        self._plants = [plant_response(machine.model.replace(payload=p), self.poses[i], actuator=actuator, sensor=sensor, control_period=control_period,
                                       points=points) for i, p in self._points]  # fmt: skip
        self._uniform = "uniform_gain_margin_min_db" in self.limits
        self._disk = "disk_margin_min" in self.limits

    def measure(self, kp: Any, kd: Any, *, uniform: bool | None = None, disk: bool | None = None) -> list[dict]:
        """:func:`stewart_env.margins.margins` at each pose x payload point (in the order of
        ``poses`` then ``payloads``); ``uniform``, ``disk`` default to what the requirements name."""
        u = self._uniform if uniform is None else bool(uniform)
        d = self._disk if disk is None else bool(disk)
        return [margins(pr, kp, kd, uniform=u, disk=d) for pr in self._plants]

    def evaluate(self, kp: Any, kd: Any) -> dict[str, Any]:
        return constraint_result(self.limits, self.measure(kp, kd), self._points, with_pose=len(self.poses) > 1)

    def info(self, kp: Any, kd: Any) -> dict[str, Any]:
        """The environments' ``info`` entries (flat, every number finite; see :data:`INFO_KEYS`)."""
        r = self.evaluate(kp, kd)
        m = r["margins"]
        out: dict[str, Any] = {"constraint_violation": r["constraint_violation"], "feasible": bool(r["feasible"]), "closed_loop_stable": bool(m["stable"])}
        for key, cap in INFO_CAPS.items():
            if key in m:
                out[key] = float(min(m[key], cap))
        return out
