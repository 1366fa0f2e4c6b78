"""The same mechanism as an independent MuJoCo multibody model (cross-check and benchmark yardstick).

Each leg is a cylinder body on a universal joint made of two hinges (base Z, then the horizontal
axis perpendicular to the leg, as in eq. 9) carrying a piston body on a slide joint; the platform
is a free body closed onto the six pistons by ``connect`` equality constraints. MuJoCo's
constraints are soft: with the stiffest impedance it allows (``solimp`` d = 0.9999) the constraint
forces carry a relative regularisation of about ``(1 - d) / d = 1e-4``, which bounds how closely
its accelerations can match the exact model.

``mujoco`` is an optional dependency (extra ``test``); importing this module requires it.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from .kinematics import _euler_rate_bias, euler_rate_matrix, rotation
from .model import StewartModel

__all__ = ["mjcf", "MujocoStewart", "euler_from_matrix"]


def _leg_axes(l: np.ndarray) -> np.ndarray:
    """Leg frame [u, y, z] (columns) for a leg vector: axial, second joint axis (-a), third."""
    u = l / np.linalg.norm(l)
    rho = math.hypot(l[0], l[1])
    y = np.array([-l[1] / rho, l[0] / rho, 0.0])
    return np.stack([u, y, np.cross(u, y)], axis=1)


def _fullinertia(I: np.ndarray) -> str:
    return " ".join(f"{v:.17g}" for v in (I[0, 0], I[1, 1], I[2, 2], I[0, 1], I[0, 2], I[1, 2]))


def _vec(v) -> str:
    return " ".join(f"{x:.17g}" for x in v)


def mjcf(
    model: StewartModel,
    *,
    timestep: float = 1e-3,
    integrator: str = "RK4",
    impedance: float = 0.9999,
    visual: bool = True,
    pd_gains: tuple | None = None,
    actuator=None,
) -> str:
    """MJCF text of ``model`` at its home pose (qpos = 0 of every leg joint is the home pose).

    ``actuator`` (an :class:`~stewart_env.actuators.Actuator` or a dict of its fields) makes each
    force actuator the realistic one: MuJoCo's first-order ``filter`` dynamics with the
    actuator's time constant (``act_dot = (ctrl - act) / tau``, ``force = act``) and the force
    limit as ``ctrlrange`` (the command is clipped before the lag, as in
    ``stewart_env.actuators``) and as ``forcerange``; ``ctrl`` is then the commanded force."""
    from .actuators import Actuator

    act = Actuator.make(actuator)
    q0 = model.home
    B, P = model.base_joints, model.platform_joints
    R0 = rotation(q0[3], q0[4], q0[5])
    l0 = q0[:3] + P @ R0.T - B
    L0 = np.linalg.norm(l0, axis=1)
    if not 0.0 < impedance <= 0.9999:
        raise ValueError(f"impedance must be in (0, 0.9999] (MuJoCo's limit), got {impedance!r}")
    imp = f'solref="0.0002 1" solimp="{impedance:.17g} {impedance:.17g} 0.001 0.5 2"'
    geom = lambda s: s if visual else ""  # noqa: E731
    parts = [
        '<mujoco model="stewart">',
        '  <compiler angle="radian" inertiafromgeom="false" autolimits="true"/>',
        f'  <option timestep="{timestep:.17g}" integrator="{integrator}" gravity="0 0 {-model.gravity:.17g}" '
        'solver="Newton" iterations="100" tolerance="1e-14">',
        '    <flag contact="disable" energy="enable"/>',
        "  </option>",
        "  <default><geom contype=\"0\" conaffinity=\"0\" rgba=\"0.6 0.6 0.7 1\"/></default>",
        "  <worldbody>",
        geom('    <light pos="0 -4 4" dir="0 1 -1"/>'),
        geom('    <geom type="cylinder" size="1.15 0.02" pos="0 0 -0.02" rgba="0.3 0.3 0.35 1"/>'),
        f'    <body name="platform" pos="{_vec(q0[:3])}" quat="{_vec(_quat(R0))}">',
        "      <freejoint/>",
        f'      <inertial pos="0 0 0" mass="{model.total_platform_mass:.17g}" fullinertia="{_fullinertia(model.platform_inertia)}"/>',
        geom('      <geom type="cylinder" size="1.05 0.02" rgba="0.2 0.5 0.8 0.8"/>'),
        "    </body>",
    ]
    for i in range(6):
        A0 = _leg_axes(l0[i])
        u0 = A0[:, 0]
        a0 = -A0[:, 1]
        Il = A0 @ np.diag(model.lower_inertia[i]) @ A0.T
        Iu = A0 @ np.diag(model.upper_inertia[i]) @ A0.T
        parts += [
            f'    <body name="cylinder{i}" pos="{_vec(B[i])}">',
            f'      <joint name="gamma{i}" type="hinge" axis="0 0 1"/>',
            f'      <joint name="epsilon{i}" type="hinge" axis="{_vec(a0)}"/>',
            f'      <inertial pos="{_vec(model.lower_com[i] * u0)}" mass="{model.lower_mass[i]:.17g}" fullinertia="{_fullinertia(Il)}"/>',
            geom(f'      <geom type="capsule" fromto="0 0 0 {_vec(0.95 * u0)}" size="0.04"/>'),
            f'      <body name="piston{i}">',
            f'        <joint name="slide{i}" type="slide" axis="{_vec(u0)}"/>',
            f'        <inertial pos="{_vec((L0[i] - model.upper_com[i]) * u0)}" mass="{model.upper_mass[i]:.17g}" fullinertia="{_fullinertia(Iu)}"/>',
            geom(f'        <geom type="capsule" fromto="{_vec((L0[i] - 0.95) * u0)} {_vec(L0[i] * u0)}" size="0.025" rgba="0.8 0.8 0.8 1"/>'),
            "      </body>",
            "    </body>",
        ]
    parts.append("  </worldbody>")
    parts.append("  <equality>")
    for i in range(6):
        A0 = _leg_axes(l0[i])
        parts.append(f'    <connect body1="piston{i}" body2="platform" anchor="{_vec(L0[i] * A0[:, 0])}" {imp}/>')
    parts.append("  </equality>")
    parts.append("  <actuator>")
    for i in range(6):
        if pd_gains is None and not act.ideal:  # the realistic actuator: ctrl = the commanded force (N)
            lim = "" if act.force_limit is None else f' ctrlrange="{-act.force_limit:.17g} {act.force_limit:.17g}" forcerange="{-act.force_limit:.17g} {act.force_limit:.17g}"'
            dyn = f'dyntype="filter" dynprm="{act.time_constant:.17g}"' if act.time_constant > 0 else 'dyntype="none"'
            parts.append(f'    <general name="F{i}" joint="slide{i}" {dyn} gaintype="fixed" gainprm="1" biastype="none"{lim}/>')
        elif pd_gains is None:  # force actuators: ctrl = F_i (N)
            parts.append(f'    <motor name="F{i}" joint="slide{i}" gear="1"/>')
        else:  # the PD law of eq. 15 for a constant reference: ctrl = L_ref_i - L_home_i
            kp, kd = (float(np.broadcast_to(v, 6)[i]) for v in pd_gains)
            parts.append(
                f'    <general name="PD{i}" joint="slide{i}" gaintype="fixed" gainprm="{kp:.17g}" '
                f'biastype="affine" biasprm="0 {-kp:.17g} {-kd:.17g}"/>'
            )
    parts.append("  </actuator>")
    parts.append("</mujoco>")
    return "\n".join(p for p in parts if p)


def _quat(R: np.ndarray) -> np.ndarray:
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(R).ravel())
    return q


def euler_from_matrix(R: np.ndarray) -> np.ndarray:
    """``[phi, theta, psi]`` of ``R = Rz(psi) Ry(theta) Rx(phi)`` (|theta| < pi/2)."""
    return np.array([math.atan2(R[2, 1], R[2, 2]), -math.asin(max(-1.0, min(1.0, R[2, 0]))), math.atan2(R[1, 0], R[0, 0])])


class MujocoStewart:
    """A MuJoCo model of a :class:`StewartModel`, with state conversion in both directions."""

    def __init__(
        self, model: StewartModel, *, timestep: float = 1e-3, integrator: str = "RK4", impedance: float = 0.9999, actuator=None
    ):
        self.model = model
        self.impedance = impedance
        self.xml = mjcf(model, timestep=timestep, integrator=integrator, impedance=impedance, actuator=actuator)
        self.mj = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.mj)
        q0 = model.home
        Gam0, eps0 = model.joint_angles(q0)
        self._G0, self._e0, self._L0 = Gam0, eps0, model.inverse_kinematics(q0)

    def state_from_pose(self, q: np.ndarray, qd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """MuJoCo ``(qpos, qvel)`` that place the mechanism at pose ``q`` with rate ``qd``."""
        m = self.model
        R = rotation(q[3], q[4], q[5])
        w = euler_rate_matrix(q[3], q[4], q[5]) @ qd[3:]
        G, e, Gd, ed = m.joint_angles(q, qd)
        L = m.inverse_kinematics(q)
        Ld = m.leg_velocities(q, qd)
        qpos = np.empty(self.mj.nq)
        qvel = np.empty(self.mj.nv)
        qpos[:3] = q[:3]
        qpos[3:7] = _quat(R)
        qvel[:3] = qd[:3]
        qvel[3:6] = R.T @ w  # free-joint angular velocity is in the body frame
        dG = np.angle(np.exp(1j * (G - self._G0)))
        qpos[7:] = np.column_stack([dG, e - self._e0, L - self._L0]).ravel()
        qvel[6:] = np.column_stack([Gd, ed, Ld]).ravel()
        return qpos, qvel

    def pose_from_state(self, qpos: np.ndarray, qvel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Platform pose ``q`` and rate ``qd`` from MuJoCo's state."""
        R = np.empty(9)
        mujoco.mju_quat2Mat(R, qpos[3:7] / np.linalg.norm(qpos[3:7]))
        R = R.reshape(3, 3)
        q = np.concatenate([qpos[:3], euler_from_matrix(R)])
        w = R @ qvel[3:6]
        qd = np.concatenate([qvel[:3], np.linalg.solve(euler_rate_matrix(q[3], q[4], q[5]), w)])
        return q, qd

    def accelerations(self, q: np.ndarray, qd: np.ndarray, F: np.ndarray) -> np.ndarray:
        """Pose accelerations ``qdd`` that MuJoCo computes for state ``(q, qd)`` and forces ``F``."""
        d = self.data
        d.qpos[:], d.qvel[:] = self.state_from_pose(np.asarray(q, float), np.asarray(qd, float))
        d.ctrl[:] = F
        mujoco.mj_forward(self.mj, d)
        R = rotation(q[3], q[4], q[5])
        alpha = R @ d.qacc[3:6]
        E = euler_rate_matrix(q[3], q[4], q[5])
        return np.concatenate([d.qacc[:3], np.linalg.solve(E, alpha - _euler_rate_bias(q, qd))])

    def leg_state(self) -> tuple[np.ndarray, np.ndarray]:
        """Leg lengths and rates from the slide joints (m, m/s)."""
        d = self.data
        return self._L0 + d.qpos[7:].reshape(6, 3)[:, 2], d.qvel[6:].reshape(6, 3)[:, 2].copy()

    def sampled_pd(self, kp, kd, L_ref, t_end: float, *, delay_steps: int = 0, feedforward=None, F0=None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The sampled PD of eq. 15 with one control period per MuJoCo step: every step the command
        ``Kp (L_ref - L_m) - Kd dL_m + feedforward`` from the measurement ``delay_steps`` steps
        old, held over the step (as ``stewart_env.simulator`` with ``control_period`` = dt), from
        the current state; ``F0`` sets the actuators' initial filtered force. Returns the times,
        leg lengths and applied forces at every step."""
        m, d = self.mj, self.data
        kp, kd = np.broadcast_to(np.asarray(kp, float), (6,)), np.broadcast_to(np.asarray(kd, float), (6,))
        ff = np.zeros(6) if feedforward is None else np.asarray(feedforward, float)
        if F0 is not None and m.na:
            d.act[:] = F0
        mujoco.mj_forward(m, d)
        n = int(round(t_end / m.opt.timestep))
        hist = [self.leg_state()] * (delay_steps + 1)
        T, L, F = np.empty(n + 1), np.empty((n + 1, 6)), np.empty((n + 1, 6))
        for k in range(n + 1):
            Lk, _ = self.leg_state()
            T[k], L[k], F[k] = d.time, Lk, d.actuator_force
            if k == n:
                break
            Lm, dLm = hist[0]
            d.ctrl[:] = kp * (L_ref - Lm) - kd * dLm + ff
            mujoco.mj_step(m, d)
            hist = hist[1:] + [self.leg_state()]
        return T, L, F
