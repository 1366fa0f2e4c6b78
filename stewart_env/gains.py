"""The PD-gain action space: a log-scale map from [-1, 1]^12 to a machine's gain box.

The box is Table I's (Kp in [1e4, 1e6] N/m, Kd in [1e3, 1e5] N s/m) unless a machine file gives
its own (:class:`GainBox`, ``[gains]`` of a machine file, see :mod:`stewart_env.machine`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit

__all__ = ["KP_BOUNDS", "KD_BOUNDS", "GainBox", "TABLE1_BOX", "action_to_gains", "gains_to_action", "PAPER_GAINS"]

#: Table I: Kp in [1e4, 1e6] N/m, Kd in [1e3, 1e5] N s/m.
KP_BOUNDS = (1e4, 1e6)
KD_BOUNDS = (1e3, 1e5)
#: The paper's converged GA gains (Section V), N/m and N s/m.
PAPER_GAINS = (
    np.array([9.623, 8.055, 7.939, 6.487, 7.755, 3.323]) * 1e5,
    np.array([1.745, 2.461, 5.006, 3.452, 3.264, 1.203]) * 1e4,
)


def log_map(a: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """Actions ``a`` in [-1, 1] to values in ``[lo, hi]``, log-uniformly (the action map of a gain)."""
    return 10.0 ** (np.log10(lo) + (a + 1.0) * 0.5 * (np.log10(hi) - np.log10(lo)))


def log_unmap(v: np.ndarray, lo: float, hi: float) -> np.ndarray:
    """The inverse of :func:`log_map`: values in ``[lo, hi]`` to actions in [-1, 1]."""
    return 2.0 * (np.log10(v) - np.log10(lo)) / (np.log10(hi) - np.log10(lo)) - 1.0


def _bounds(name: str, value: Any) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be [low, high], got {value!r}") from None
    if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo < hi):
        raise ValueError(f"{name} must be [low, high] with 0 < low < high, got {value!r}")
    return lo, hi


@dataclass(frozen=True)
class GainBox:
    """The gain box an action in [-1, 1]^12 maps into, log-uniformly: ``kp_bounds`` (N/m) and
    ``kd_bounds`` (N s/m), each ``(low, high)``."""

    kp_bounds: tuple[float, float] = KP_BOUNDS
    kd_bounds: tuple[float, float] = KD_BOUNDS

    def __post_init__(self) -> None:
        object.__setattr__(self, "kp_bounds", _bounds("kp_bounds", self.kp_bounds))
        object.__setattr__(self, "kd_bounds", _bounds("kd_bounds", self.kd_bounds))

    def to_gains(self, action: Any) -> tuple[np.ndarray, np.ndarray]:
        """:func:`action_to_gains` in this box."""
        return action_to_gains(action, self)

    def to_action(self, kp: Any, kd: Any) -> np.ndarray:
        """:func:`gains_to_action` in this box."""
        return gains_to_action(kp, kd, self)

    def to_dict(self) -> dict[str, list[float]]:
        return {"kp_bounds": list(self.kp_bounds), "kd_bounds": list(self.kd_bounds)}

    def _log_terms(self) -> tuple[np.ndarray, np.ndarray]:
        """``log10(lo)`` and ``log10(hi) - log10(lo)`` of the 12 actions (cached)."""
        t = self.__dict__.get("_terms")
        if t is None:
            lo = np.log10(np.array([self.kp_bounds[0]] * 6 + [self.kd_bounds[0]] * 6))
            hi = np.log10(np.array([self.kp_bounds[1]] * 6 + [self.kd_bounds[1]] * 6))
            t = (lo, hi - lo)
            object.__setattr__(self, "_terms", t)
        return t

    @property
    def centre(self) -> tuple[float, float]:
        """The geometric centre ``(kp, kd)`` of the box (the action 0)."""
        return math.sqrt(self.kp_bounds[0] * self.kp_bounds[1]), math.sqrt(self.kd_bounds[0] * self.kd_bounds[1])


#: Table I's box.
TABLE1_BOX = GainBox()


def check_action(action: Any, shape: tuple = (12,), *, clip: bool = True, name: str = "action") -> tuple[np.ndarray, Any]:
    """The one action validator: ``action`` as float64 of ``shape`` (``(..., 12)``: any batch of
    12-vectors), refusing what is not real numbers, the wrong shape or not finite with an error
    that names the component. Values outside [-1, 1] are clipped (``clip=True``; the second value
    says which rows were: a bool for one action, an array for a batch) or refused. Every entry
    point that takes actions (the envs, their vector forms, :func:`action_to_gains`) uses it."""
    if type(action) is np.ndarray and action.shape == shape and action.dtype.kind == "f":
        a = action.astype(np.float64)
        if -1.0 <= a.min() and a.max() <= 1.0:  # the common case: in range (NaN fails both tests)
            return a, (False if a.ndim == 1 else np.zeros(a.shape[:-1], bool))
    raw = np.asarray(action)
    if raw.dtype.kind not in "iuf":
        raise ValueError(f"{name} must be real numbers, got dtype {raw.dtype} ({raw.ravel()[:3].tolist()}...)")
    a = raw.astype(np.float64)
    if shape[:1] == (Ellipsis,):
        if a.shape[-len(shape) + 1 :] != shape[1:] or a.ndim < len(shape) - 1:
            raise ValueError(f"{name} must have shape (..., {', '.join(map(str, shape[1:]))}), got {a.shape}")
    elif a.shape != shape:
        raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if not np.all(np.isfinite(a)):
        i = np.argwhere(~np.isfinite(a))[0]
        raise ValueError(f"{name} must be finite; {name}[{', '.join(map(str, i))}] = {a[tuple(i)]}")
    out = np.abs(a) > 1.0
    if not clip:
        if np.any(out):
            i = np.argwhere(out)[0]
            raise ValueError(f"{name} must lie in [-1, 1]; {name}[{', '.join(map(str, i))}] = {a[tuple(i)]}")
        return a, (False if a.ndim == 1 else np.zeros(a.shape[:-1], bool))
    rows = np.any(out, axis=-1)
    return np.clip(a, -1.0, 1.0), (bool(rows) if a.ndim == 1 else rows)


def action_to_gains(action: Any, box: GainBox | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(kp, kd)`` for an action in [-1, 1]^12 (``[kp_1..6, kd_1..6]``), log-uniform in the box
    (default: Table I's; an environment's is ``env.unwrapped.gain_box``).

    Works on batches (..., 12). Values outside [-1, 1] raise; clip first if that is intended.
    """
    a, _ = check_action(action, (..., 12), clip=False)
    return _gains_of_valid_action(a, box)


@njit(cache=True)
def _map_action(a, c0, span, kp, kd) -> int:
    """One action (12, float32 or float64) into ``kp``, ``kd``: ``10 ** (c0 + (a + 1) / 2 span)``
    after clipping to [-1, 1]. Returns 0, 1 when a component was clipped, or 2 (writing
    nothing) when one is not finite. Every path from actions to gains runs this arithmetic, so
    that the environments, their vector versions and the tuners agree to the last bit."""
    for i in range(12):
        if not np.isfinite(a[i]):
            return 2
    flags = 0
    for i in range(12):
        v = np.float64(a[i])
        if v > 1.0:
            v = 1.0
            flags = 1
        elif v < -1.0:
            v = -1.0
            flags = 1
        g = 10.0 ** (c0[i] + (v + 1.0) * 0.5 * span[i])
        if i < 6:
            kp[i] = g
        else:
            kd[i - 6] = g
    return flags


@njit(cache=True)
def _map_actions(a, c0, span, kp, kd) -> None:
    """:func:`_map_action` for each row of ``a`` (n, 12) into ``kp``, ``kd`` (n, 6)."""
    for r in range(a.shape[0]):
        _map_action(a[r], c0, span, kp[r], kd[r])


def _gains_of_valid_action(a: np.ndarray, box: GainBox | None = None) -> tuple[np.ndarray, np.ndarray]:
    """:func:`action_to_gains` for an action already checked (finite, in [-1, 1], float64):
    the same arithmetic without the checks, for the environments' hot paths."""
    b = TABLE1_BOX if box is None else box
    c0, span = b._log_terms()
    if a.shape == (12,):
        if a.dtype != np.float64:  # widened exactly, as _map_action does: one compiled variant
            a = a.astype(np.float64)
        kp, kd = np.empty(6), np.empty(6)
        _map_action(a, c0, span, kp, kd)
        return kp, kd
    rows = np.ascontiguousarray(a, dtype=np.float64).reshape(-1, 12)
    kp, kd = np.empty((len(rows), 6)), np.empty((len(rows), 6))
    _map_actions(rows, c0, span, kp, kd)
    return kp.reshape(a.shape[:-1] + (6,)), kd.reshape(a.shape[:-1] + (6,))


def gains_to_action(kp: Any, kd: Any, box: GainBox | None = None) -> np.ndarray:
    """Inverse of :func:`action_to_gains` (float32), for gains inside the box (default Table I's)."""
    b = TABLE1_BOX if box is None else box
    kp = np.asarray(kp, dtype=float)
    kd = np.asarray(kd, dtype=float)
    for name, v, (lo, hi) in (("kp", kp, b.kp_bounds), ("kd", kd, b.kd_bounds)):
        if v.shape[-1:] != (6,) or not np.all(np.isfinite(v)):
            raise ValueError(f"{name} must be finite with shape (..., 6), got {v!r}")
        if np.any(v < lo * (1 - 1e-12)) or np.any(v > hi * (1 + 1e-12)):
            raise ValueError(f"{name} must lie in [{lo:g}, {hi:g}], got {v.tolist()}")
    a = np.concatenate([log_unmap(kp, *b.kp_bounds), log_unmap(kd, *b.kd_bounds)], axis=-1)
    return np.clip(a, -1.0, 1.0).astype(np.float32)
