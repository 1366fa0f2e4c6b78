"""Reference missions: what the legs are asked to do.

A mission gives, on any time grid, the reference pose and pose rate, and from them, analytically,
the leg references ``L_ref = IK(pose)`` (eq. 8) and ``dL_ref = J(pose) @ pose_rate``. Step missions
also carry the step size used to normalise errors (so the cost is that of a unit step).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from .model import ForwardKinematicsError, StewartModel

__all__ = ["Mission", "hold", "step", "leg_step", "circle", "trajectory", "sampled", "circle_pose"]


@dataclass(frozen=True)
class Mission:
    """A reference for the six legs.

    ``kind`` is ``"step"`` (constant reference after t = 0, scored by the step cost) or
    ``"track"`` (time-varying, scored by the task-space error).
    """

    name: str
    kind: str
    pose_fn: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]] | None = None
    leg_target: np.ndarray | None = None  # leg-space step: fixed L_ref (pose found by FK)
    start: np.ndarray | None = None  # start pose (default: the model's home)
    params: dict = field(default_factory=dict)
    _poses: dict = field(default_factory=dict, compare=False, repr=False)  # leg target -> pose, per geometry

    def __post_init__(self) -> None:
        # the arrays are the mission's own and read-only, as the frozen fields are: what is
        # derived from them (the target pose here, a simulation's set-up) stays valid
        for name in ("leg_target", "start"):
            value = getattr(self, name)
            if value is not None:
                arr = np.array(value, float)
                arr.setflags(write=False)
                object.__setattr__(self, name, arr)

    @property
    def constant(self) -> bool:
        return self.kind == "step"

    def start_pose(self, model: StewartModel) -> np.ndarray:
        return model.home.copy() if self.start is None else np.asarray(self.start, float).copy()

    def reference(self, model: StewartModel, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(L_ref, dL_ref, pose_ref)`` at times ``t`` (shape (n,)), each (n, 6)."""
        t = np.atleast_1d(np.asarray(t, float))
        if self.leg_target is not None:
            L = np.broadcast_to(self.leg_target, (t.size, 6)).copy()
            pose = np.broadcast_to(self.target_pose(model), (t.size, 6)).copy()
            return L, np.zeros_like(L), pose
        if self.pose_fn is None:  # hold the start pose
            p0 = self.start_pose(model)
            pose, rate = np.broadcast_to(p0, (t.size, 6)), np.zeros((t.size, 6))
        else:
            pose, rate = self.pose_fn(t)
        pose = np.asarray(pose, float).reshape(t.size, 6)
        rate = np.asarray(rate, float).reshape(t.size, 6)
        L = model.inverse_kinematics(pose)
        dL = np.einsum("nij,nj->ni", model.leg_jacobian(pose), rate)
        return L, dL, pose

    def target_pose(self, model: StewartModel) -> np.ndarray:
        """The pose of a leg-space step's target lengths (forward kinematics, solved once per
        geometry). Raises :class:`~stewart_env.model.ForwardKinematicsError` if there is none."""
        key = (model.base_joints.tobytes(), model.platform_joints.tobytes(), self.start_pose(model).tobytes())
        if key not in self._poses:
            self._poses[key] = _leg_target_pose(model, self.leg_target, self.start_pose(model))
        return self._poses[key].copy()

    def step_size(self, model: StewartModel) -> tuple[float, np.ndarray]:
        """Normalising amplitude ``A = max_i |dL_i|`` and the per-leg step ``dL`` of a step mission."""
        L0 = model.inverse_kinematics(self.start_pose(model))
        L1 = self.reference(model, np.zeros(1))[0][0]
        d = L1 - L0
        return float(np.abs(d).max()), d


def _check_pose(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value, float)
    if arr.shape != (6,) or not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be a finite pose [x, y, z, phi, theta, psi], got {value!r}")
    return arr


def hold(pose: Any = None) -> Mission:
    """Hold a pose (default: the model's home) from rest there: the PD's static response to gravity."""
    p = None if pose is None else _check_pose("pose", pose)
    return Mission("hold", "track", pose_fn=None, start=p, params={"pose": None if p is None else p.tolist()})


def step(target: Any, start: Any = None) -> Mission:
    """A step of the reference pose from ``start`` (default: home) to ``target`` at t = 0."""
    tgt = _check_pose("target", target)
    s = None if start is None else _check_pose("start", start)
    fn = lambda t: (np.broadcast_to(tgt, (np.size(t), 6)), np.zeros((np.size(t), 6)))  # noqa: E731
    return Mission("step", "step", pose_fn=fn, start=s, params={"target": tgt.tolist()})


def _leg_target_pose(model: StewartModel, L1: np.ndarray, q0: np.ndarray, n_path: int = 40) -> np.ndarray:
    """Forward kinematics of ``L1`` from ``q0``: Newton-Raphson, then (if that fails) continuation
    along the straight leg-length path from ``q0``'s lengths, which follows the assembly branch
    the machine starts on."""
    try:
        return model.forward_kinematics(L1, q0)
    except ForwardKinematicsError as direct:
        L0 = model.inverse_kinematics(q0)
        q = np.asarray(q0, float)
        try:
            for s in np.linspace(0.0, 1.0, n_path + 1)[1:]:
                q = model.forward_kinematics(L0 + s * (L1 - L0), q)
        except ForwardKinematicsError:
            raise direct from None
        return q


def _is_real(v: Any) -> bool:
    """Whether ``v`` is a real number (a bool, a string, an array or a model is not)."""
    return isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, (bool, np.bool_))


def leg_step(model: StewartModel, amplitude: float = 0.1, direction: Any = None, start: Any = None) -> Mission:
    """All six leg references stepped by ``amplitude * direction`` (m) from the start lengths.

    ``direction`` defaults to ones (a heave step) and is scaled to max-abs 1, so ``amplitude`` is
    the largest leg step and the normalising size of the cost.
    """
    if not _is_real(amplitude) or not np.isfinite(amplitude) or amplitude == 0:
        raise ValueError(f"amplitude must be a finite non-zero length (m), got {amplitude!r}")
    d = np.ones(6) if direction is None else np.asarray(direction, float)
    if d.shape != (6,) or not np.all(np.isfinite(d)) or not np.any(d):
        raise ValueError(f"direction must be 6 finite numbers, not all zero, got {direction!r}")
    d = d / np.abs(d).max()
    s = None if start is None else _check_pose("start", start)
    L0 = model.inverse_kinematics(model.home if s is None else s)
    target = L0 + amplitude * d
    lo, hi = model.stroke
    if np.any(target < lo) or np.any(target > hi):
        raise ValueError(f"leg_step target lengths {np.round(target, 4).tolist()} leave the stroke {model.stroke}")
    mission = Mission("leg_step", "step", leg_target=target, start=s, params={"amplitude": float(amplitude), "direction": d.tolist()})
    try:
        mission.target_pose(model)
    except ForwardKinematicsError as e:
        raise ValueError(
            f"leg_step target lengths {np.round(target, 4).tolist()} (amplitude {amplitude}, direction {d.tolist()}) "
            f"are not reachable on machine {model.name!r}: no pose has these leg lengths on the branch the platform "
            f"starts on ({e})"
        ) from None
    return mission


def circle_pose(t: np.ndarray, period: float = 4.0, radius: float = 0.01, height: float = 1.0, center: Any = None):
    """Eq. 17: the horizontal circle with the smoothed phase zeta, its pose and pose rate. It
    starts at ``(0, 0, height)`` level, or at the pose ``center`` (a machine's home) if given."""
    t = np.asarray(t, float)
    w = 2 * np.pi / period
    tc = np.clip(t, 0.0, period)
    zeta = w * (tc - np.sin(w * tc) / w)
    zdot = np.where((t >= 0) & (t <= period), w * (1 - np.cos(w * tc)), 0.0)
    pose = np.zeros(t.shape + (6,))
    rate = np.zeros(t.shape + (6,))
    pose[..., 0] = radius * np.sin(zeta)
    pose[..., 1] = radius * (1 - np.cos(zeta))
    pose[..., 2] = height
    if center is not None:
        pose += np.asarray(center, float)
        pose[..., 2] -= height
    rate[..., 0] = radius * np.cos(zeta) * zdot
    rate[..., 1] = radius * np.sin(zeta) * zdot
    return pose, rate


def circle(period: float = 4.0, radius: float = 0.01, height: float = 1.0, center: Any = None) -> Mission:
    """The paper's circular mission (eq. 17): radius 0.01 m at z = 1 m over ``period`` s. With
    ``center`` (a pose, e.g. a machine's home) the circle starts there instead, in the same
    horizontal plane and orientation."""
    for k, v in (("period", period), ("radius", radius), ("height", height)):
        if not _is_real(v) or not np.isfinite(v) or (k != "radius" and v <= 0):
            raise ValueError(f"{k} must be a finite positive number, got {v!r}")
    if center is not None:
        c = _check_pose("center", center)
        fn = lambda t: circle_pose(t, period, radius, height, c)  # noqa: E731
        return Mission("circle", "track", pose_fn=fn, start=c.copy(), params={"period": period, "radius": radius, "center": c.tolist()})
    fn = lambda t: circle_pose(t, period, radius, height)  # noqa: E731
    start = np.array([0.0, 0.0, height, 0.0, 0.0, 0.0])
    return Mission("circle", "track", pose_fn=fn, start=start, params={"period": period, "radius": radius, "height": height})


def trajectory(pose: Callable[[np.ndarray], Any], rate: Callable[[np.ndarray], Any], start: Any = None, name: str = "trajectory") -> Mission:
    """A user mission from vectorised callables ``pose(t) -> (n, 6)`` and ``rate(t) -> (n, 6)``."""
    s = None if start is None else _check_pose("start", start)
    return Mission(name, "track", pose_fn=lambda t: (pose(t), rate(t)), start=s)


def sampled(t: Any, poses: Any, start: Any = None, name: str = "sampled") -> Mission:
    """A user mission from sampled poses, through a C2 cubic spline (its derivative is exact)."""
    from scipy.interpolate import CubicSpline

    t = np.asarray(t, float)
    poses = np.asarray(poses, float)
    if t.ndim != 1 or poses.shape != (t.size, 6) or t.size < 2 or np.any(np.diff(t) <= 0):
        raise ValueError(f"sampled needs increasing times (n,) and poses (n, 6), got {t.shape} and {poses.shape}")
    if not np.all(np.isfinite(poses)):
        raise ValueError("sampled poses must be finite")
    cs = CubicSpline(t, poses, axis=0, bc_type="clamped")
    d = cs.derivative()

    def fn(tt):
        tc = np.clip(tt, t[0], t[-1])
        r = d(tc)
        r[(tt < t[0]) | (tt > t[-1])] = 0.0
        return cs(tc), r

    return Mission(name, "track", pose_fn=fn, start=poses[0] if start is None else _check_pose("start", start))
