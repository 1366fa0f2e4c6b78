"""Real actuators and sensors: force limits, actuator lag, measurement noise and delay.

Per leg, the controller commands ``u = Kp (L_ref - L) + Kd (dL_ref - dL) + F_ff`` (eq. 15 plus
the feed-forward, zero without gravity compensation). An :class:`Actuator` applies

    time_constant * dF/dt = clip(u, -force_limit, force_limit) - F

(``time_constant = 0``: ``F = clip(u, ...)``; ``force_limit = None``: no limit), starting from
``F(0) = clip(F_ff(0))``, the feed-forward of the reference at t = 0 (the static forces of the
start pose for a hold or a circle, of the target for a step; zero without gravity compensation;
at a hold start, the force that holds it). A
:class:`Sensor` adds white Gaussian noise to each measured leg length and rate and delays the
measurement; both need a sampled controller (``control_period``), which computes ``u`` every
period from the measurement and holds it in between. The defaults are the ideal actuator and
sensor, with exactly the numbers of a simulation without them.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any, Mapping

__all__ = ["Actuator", "Sensor", "IDEAL_ACTUATOR", "IDEAL_SENSOR", "PRESETS", "preset"]


def _number(cls: str, name: str, v: Any, *, allow_none: bool = False, positive: bool = False) -> float | None:
    if v is None and allow_none:
        return None
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(float(v)) or float(v) < 0 or (positive and float(v) == 0):
        what = "a finite number > 0" if positive else "a finite number >= 0"
        raise ValueError(f"{cls}.{name} must be {what}{' or None' if allow_none else ''}, got {v!r}")
    return float(v)


@dataclass(frozen=True)
class Actuator:
    """A leg actuator: ``force_limit`` (N, symmetric; None: unlimited) and ``time_constant`` (s,
    first-order force lag; 0: none). The simulator needs ``time_constant`` = 0 or >= dt."""

    force_limit: float | None = None
    time_constant: float = 0.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "force_limit", _number("Actuator", "force_limit", self.force_limit, allow_none=True, positive=True))
        object.__setattr__(self, "time_constant", _number("Actuator", "time_constant", self.time_constant))

    @property
    def ideal(self) -> bool:
        return self.force_limit is None and self.time_constant == 0.0

    @classmethod
    def make(cls, value: "Actuator | Mapping[str, Any] | None") -> "Actuator":
        """An Actuator from itself, a dict of its fields (unknown keys refused) or None (ideal)."""
        return _make(cls, value)

    def to_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class Sensor:
    """Leg sensing: white Gaussian noise on each measured length (``length_noise``, m) and rate
    (``rate_noise``, m/s), standard deviations, and a measurement ``delay`` (s, a multiple of dt).
    Noise and delay need a sampled controller (``control_period``)."""

    length_noise: float = 0.0
    rate_noise: float = 0.0
    delay: float = 0.0

    def __post_init__(self) -> None:
        for k in ("length_noise", "rate_noise", "delay"):
            object.__setattr__(self, k, _number("Sensor", k, getattr(self, k)))

    @property
    def ideal(self) -> bool:
        return self.length_noise == 0.0 and self.rate_noise == 0.0 and self.delay == 0.0

    @property
    def noisy(self) -> bool:
        return self.length_noise > 0.0 or self.rate_noise > 0.0

    @classmethod
    def make(cls, value: "Sensor | Mapping[str, Any] | None") -> "Sensor":
        """A Sensor from itself, a dict of its fields (unknown keys refused) or None (ideal)."""
        return _make(cls, value)

    def to_dict(self) -> dict:
        return asdict(self)


def _make(cls, value):
    if value is None:
        return cls()
    if isinstance(value, cls):
        return value
    if isinstance(value, Mapping):
        names = list(cls.__dataclass_fields__)
        unknown = sorted(set(value) - set(names))
        if unknown:
            raise ValueError(f"{cls.__name__}: unknown field(s) {unknown}; valid: {names}")
        return cls(**value)
    raise ValueError(f"expected a {cls.__name__}, a dict of its fields or None, got {value!r}")


IDEAL_ACTUATOR = Actuator()
IDEAL_SENSOR = Sensor()

#: Named presets: environment arguments (``gym.make("StewartPD-v1", preset="realistic")``).
#: ``realistic`` is an electromechanical (roller-screw servo) hexapod of Table I's size; the
#: numbers and their sources are in docs/model.md ("Actuators and sensors"). On another machine
#: :func:`preset` scales them by its size rules; a machine file's own ``[actuator]``,
#: ``[sensor]`` and ``[controller]`` win over the preset.
PRESETS: dict[str, dict[str, Any]] = {
    "ideal": {},
    "realistic": {
        # rated force 5 x the 880 N static leg load (roller-screw servo actuators of this class
        # are rated 0.46-15.3 kN); a 25 Hz force bandwidth: tau = 1 / (2 pi 25 Hz)
        "actuator": {"force_limit": 4400.0, "time_constant": 0.0064},
        # an 8192-count encoder on a 10 mm-lead screw: 1.2 um counts, 1 um length noise (1 sigma);
        # the rate differentiated at 1 kHz: sqrt(2) * 1 um / 1 ms; one sample of delay
        "sensor": {"length_noise": 1e-6, "rate_noise": 1.4e-3, "delay": 0.001},
        # a 1 kHz servo loop
        "control_period": 0.001,
    },
}


def preset(name: str, machine: Any = None) -> dict[str, Any]:
    """The environment arguments of preset ``name`` (a copy), for ``machine`` (a
    :class:`~stewart_env.machine.Machine`; None: Table I, for which the preset is written).

    On another machine the realistic preset follows the size rules of docs/machines.md, as the
    gain box does: with ``F`` the machine's largest static leg load at home (no payload), ``S``
    its stroke span and ``ts`` its time scale, and ``_I`` Table I's values (880.4 N, 0.95 m, 1):

    * ``force_limit`` x ``F / F_I`` (5 x the static leg load, as on Table I);
    * ``time_constant`` x ``ts``; ``control_period`` = the machine's integration step
      (1 ms x ``ts``, a whole multiple of its dt) and the sensor ``delay`` one period;
    * ``length_noise`` x ``S / S_I`` (the encoder's resolution relative to the stroke) and
      ``rate_noise`` x ``(S / S_I) / ts`` (the length noise differentiated at the loop rate).

    On Table I every factor is exactly 1, so the numbers are the written ones."""
    if name not in PRESETS:
        raise ValueError(f"preset must be one of {sorted(PRESETS)}, got {name!r}")
    import copy

    p = copy.deepcopy(PRESETS[name])
    if machine is None or not p:
        return p
    f, s, ts = preset_factors(machine)
    a, sen = p.get("actuator"), p.get("sensor")
    if a is not None:
        a["force_limit"] = a["force_limit"] * f
        a["time_constant"] = a["time_constant"] * ts
    if "control_period" in p:
        p["control_period"] = 1e-3 * ts  # = the machine's dt (DEFAULT_DT x time_scale), computed the same way
    if sen is not None:
        sen["length_noise"] = sen["length_noise"] * s
        sen["rate_noise"] = sen["rate_noise"] * s / ts
        if sen.get("delay"):
            sen["delay"] = p.get("control_period", sen["delay"])
    return p


_F_TABLE1: list[float] = []


def preset_factors(machine: Any) -> tuple[float, float, float]:
    """``(F / F_I, S / S_I, ts)`` of :func:`preset`: force, stroke span and time factors from
    Table I to ``machine``."""
    from .model import StewartModel

    t1 = StewartModel.table1()
    if not _F_TABLE1:
        _F_TABLE1.append(float(abs(t1.static_forces()).max()))
    m = machine.model if machine.model.payload == 0 else machine.model.replace(payload=0.0)
    f = float(abs(m.static_forces()).max()) / _F_TABLE1[0]
    s = (m.stroke[1] - m.stroke[0]) / (t1.stroke[1] - t1.stroke[0])
    return f, s, float(machine.task.time_scale)
