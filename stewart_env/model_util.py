"""The model's small parts: its error types, the joint circle of eqs. 1-2, and the checks and
array forms of its arguments (shared by :mod:`stewart_env.model` and the simulator)."""

from __future__ import annotations

from typing import Any

import numpy as np


class ForwardKinematicsError(RuntimeError):
    """Newton-Raphson forward kinematics failed; ``residual`` is the max leg-length error (m)."""

    def __init__(self, message: str, residual: float, index: tuple[int, ...] | None = None):
        super().__init__(message)
        self.residual = residual
        self.index = index


class SingularPoseError(RuntimeError):
    """A dynamics computation met a pose whose leg Jacobian or mass matrix is singular."""


def circle_joints(radius: float, angles_deg: Any) -> np.ndarray:
    """Joint points ``radius * [cos a, sin a, 0]`` (eqs. 1-2) as a (6, 3) array."""
    a = np.radians(np.asarray(angles_deg, dtype=float))
    return np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros_like(a)], axis=1)


def _disc_inertia(mass: float, radius: float) -> np.ndarray:
    return np.diag([mass * radius**2 / 4.0, mass * radius**2 / 4.0, mass * radius**2 / 2.0])


def _as_leg_array(name: str, value: Any, width: int | None) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    shape = (6,) if width is None else (6, width)
    try:
        arr = np.broadcast_to(arr, shape).copy()
    except ValueError:
        raise ValueError(f"{name} must broadcast to shape {shape}, got shape {arr.shape}") from None
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def _kernel_array(a: Any) -> np.ndarray:
    """``a`` as the compiled kernels take every array: a private float copy, C-ordered and
    writable (no kernel writes it). numba compiles a kernel once more for each new argument type,
    and a read-only or non-contiguous array is one: ``np.ascontiguousarray`` of a frozen field, a
    caller's read-only or strided gains or a mission's frozen table compiled every kernel again."""
    return np.array(a, dtype=float, order="C")


def _check_triangle(name: str, principal: np.ndarray) -> None:
    """Principal inertias of a real body satisfy A + B >= C for every ordering."""
    for row in np.atleast_2d(principal):
        a, b, c = (float(x) for x in np.sort(row))  # Python floats: a sum past 1e308 is inf, not a warning
        if a + b < c * (1 - 1e-12):
            raise ValueError(f"{name}: principal inertias {row.tolist()} violate the triangle inequality A + B >= C")


def _batch_arg(name: str, value: Any, like_shape: tuple[int, ...] | None = None) -> tuple[np.ndarray, tuple[int, ...]]:
    """Validate an (..., 6) float array and flatten it to (N, 6)."""
    arr = np.asarray(value, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != 6:
        raise ValueError(f"{name} must have shape (..., 6), got {arr.shape}")
    if like_shape is not None and arr.shape != tuple(like_shape):
        raise ValueError(f"{name} must have the shape of q, {tuple(like_shape)}, got {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = np.argwhere(~np.isfinite(arr))[0]
        raise ValueError(f"{name} must be finite; {name}[{', '.join(map(str, bad))}] = {arr[tuple(bad)]}")
    shape = arr.shape[:-1]
    return _kernel_array(arr.reshape(-1, 6)), shape  # a private writable copy: a frozen pose (the model's home) once compiled every batch kernel twice


def _check_ok(ok: np.ndarray, shape: tuple[int, ...], what: str, matrix: str) -> None:
    if not np.all(ok):
        n = int(np.flatnonzero(~ok)[0])
        idx = np.unravel_index(n, shape) if shape else ()
        raise SingularPoseError(f"{what}: singular {matrix} at batch index {tuple(int(v) for v in idx)}")
