"""An engineer's requirements on a tuned controller: the ``[requirements]`` table of a machine file.

Every key is optional; each requirement is checked per leg, at every pose and payload of the
certificate (``agents.certificate``):

| key | meaning | unit |
| --- | --- | --- |
| ``overshoot_max`` | overshoot of a leg's step response, as a fraction of its step | 1 |
| ``settling_time_max`` | the 2 % settling time of the step (the simulator's definition) | s |
| ``steady_state_error_max`` | a leg's error at the end of the step's horizon | m |
| ``tracking_error_max`` | the platform centre's largest error on the circle (eq. 17) | m |
| ``peak_force_fraction_max`` | a leg's peak force over the step, as a fraction of the actuator limit | 1 |
| ``gain_margin_min_db`` | each leg's loop gain margin (broken at its actuator, the others closed) | dB |
| ``phase_margin_min_deg`` | each leg's loop phase margin | deg |
| ``disk_margin_min`` | the multi-loop disk margin (all six loops at once) | 1 |
| ``payloads`` | the payloads (kg) where they must hold; default: 0, half and all of ``max_payload`` | kg |
| ``poses`` | the poses ``[x, y, z, phi, theta, psi]`` where they must hold; default: a grid over the workspace | m, rad |
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

__all__ = ["Requirements", "REQUIREMENT_LIMITS", "REQUIREMENT_KEYS"]

#: the limits: key -> (kind, what it bounds, unit); "max" keys bound a measured value from above
REQUIREMENT_LIMITS = {
    "overshoot_max": ("max", "overshoot", "fraction of the step"),
    "settling_time_max": ("max", "settling time", "s"),
    "steady_state_error_max": ("max", "steady-state error", "m"),
    "tracking_error_max": ("max", "circle tracking error", "m"),
    "peak_force_fraction_max": ("max", "peak force", "fraction of the force limit"),
    "gain_margin_min_db": ("min", "gain margin", "dB"),
    "phase_margin_min_deg": ("min", "phase margin", "deg"),
    "disk_margin_min": ("min", "disk margin", "1"),
}
REQUIREMENT_KEYS = (*REQUIREMENT_LIMITS, "payloads", "poses")


@dataclass(frozen=True)
class Requirements:
    """The requirements of a ``[requirements]`` table (see the module docstring); None: not required."""

    overshoot_max: float | None = None
    settling_time_max: float | None = None
    steady_state_error_max: float | None = None
    tracking_error_max: float | None = None
    peak_force_fraction_max: float | None = None
    gain_margin_min_db: float | None = None
    phase_margin_min_deg: float | None = None
    disk_margin_min: float | None = None
    payloads: tuple[float, ...] | None = None
    poses: tuple[tuple[float, ...], ...] | None = None

    def __post_init__(self) -> None:
        for k in REQUIREMENT_LIMITS:
            v = getattr(self, k)
            if v is None:
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ValueError(f"requirements.{k} must be a finite number, got {v!r}")
            if k in ("overshoot_max", "peak_force_fraction_max", "disk_margin_min") and not 0 < v <= (2.0 if k == "disk_margin_min" else 10.0):
                raise ValueError(f"requirements.{k} must be in (0, {2 if k == 'disk_margin_min' else 10}], got {v!r}")
            if k in ("settling_time_max", "steady_state_error_max", "tracking_error_max") and not v > 0:
                raise ValueError(f"requirements.{k} must be > 0, got {v!r}")
            if k == "phase_margin_min_deg" and not 0 < v < 180:
                raise ValueError(f"requirements.{k} must be in (0, 180) deg, got {v!r}")
            if k == "gain_margin_min_db" and not 0 < v < 100:
                raise ValueError(f"requirements.{k} must be in (0, 100) dB, got {v!r}")
            object.__setattr__(self, k, float(v))
        if self.payloads is not None:
            p = self.payloads
            if isinstance(p, (str, bytes)) or not hasattr(p, "__len__") or not len(p) or any(
                isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x) or x < 0 for x in p
            ):
                raise ValueError(f"requirements.payloads must be a non-empty list of masses >= 0 (kg), got {p!r}")
            object.__setattr__(self, "payloads", tuple(float(x) for x in p))
        if self.poses is not None:
            q = self.poses
            ok = hasattr(q, "__len__") and len(q) and all(
                hasattr(r, "__len__") and len(r) == 6 and all(not isinstance(x, bool) and isinstance(x, (int, float)) and math.isfinite(x) for x in r) for r in q
            )  # fmt: skip
            if not ok:
                raise ValueError(f"requirements.poses must be a non-empty list of poses [x, y, z, phi, theta, psi], got {q!r}")
            object.__setattr__(self, "poses", tuple(tuple(float(x) for x in r) for r in q))

    @classmethod
    def from_table(cls, t: Mapping[str, Any], where: str = "[requirements]") -> "Requirements":
        if not isinstance(t, Mapping):
            raise ValueError(f"{where} must be a table, got {t!r}")
        unknown = sorted(set(t) - set(REQUIREMENT_KEYS))
        if unknown:
            raise ValueError(f"{where}: unknown key(s) {unknown}; valid keys: {list(REQUIREMENT_KEYS)}")
        return cls(**dict(t))

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for f in fields(self):
            v = getattr(self, f.name)
            if v is not None:
                out[f.name] = [list(r) for r in v] if f.name == "poses" else (list(v) if f.name == "payloads" else v)
        return out

    @property
    def limits(self) -> dict[str, float]:
        """The requirements that are set: key -> limit."""
        return {k: getattr(self, k) for k in REQUIREMENT_LIMITS if getattr(self, k) is not None}

    @property
    def empty(self) -> bool:
        return not self.limits
