"""Cross-check against an independent multibody engine: MuJoCo on the same mechanism.

MuJoCo's equality constraints are soft. At impedance d its constraint forces carry a relative
regularisation r = (1 - d) / d (1e-4 at d = 0.9999, the stiffest it allows), so its accelerations
differ from the exact closed-chain ones by O(r). The error is smooth in r, so Richardson
extrapolation from d = 0.999 and d = 0.9999 to r = 0 removes the first-order term and leaves
O(r^2) ~ 1e-8. Tolerances: 5e-4 relative for the raw d = 0.9999 model (5 r), 1e-6 after
extrapolation (100 r^2, room for the second-order coefficient).
"""

import numpy as np
import pytest
from conftest import random_geometry, random_poses
from scipy.integrate import solve_ivp

try:
    import mujoco  # noqa: F401

    from stewart_env.mujoco_model import MujocoStewart
except ImportError as exc:  # pragma: no cover - only where the wheel is unavailable
    pytest.skip(f"mujoco cannot be imported ({exc}); install the 'test' extra", allow_module_level=True)

from stewart_env import StewartModel

D1, D2 = 0.999, 0.9999
R1, R2 = (1 - D1) / D1, (1 - D2) / D2


def _extrapolate(a1, a2):
    return a2 - R2 * (a2 - a1) / (R2 - R1)


@pytest.mark.parametrize("geometry", ["table1", "payload", "random"])
def test_mujoco_accelerations_agree(geometry):
    rng = np.random.default_rng(7)
    model = {"table1": StewartModel.table1(), "payload": StewartModel.table1(payload=100.0)}.get(geometry) or random_geometry(rng)
    m1, m2 = MujocoStewart(model, impedance=D1), MujocoStewart(model, impedance=D2)
    for q in random_poses(model, rng, 15):
        qd = rng.normal(0, 0.4, 6)
        F = model.static_forces(q) + rng.normal(0, 800, 6)
        ours = model.forward_dynamics(q, qd, F)
        a1, a2 = m1.accelerations(q, qd, F), m2.accelerations(q, qd, F)
        scale = np.abs(ours).max()
        assert np.abs(a2 - ours).max() <= 5e-4 * scale
        assert np.abs(_extrapolate(a1, a2) - ours).max() <= 1e-6 * scale


def test_mujoco_state_conversion_round_trip(table1):
    rng = np.random.default_rng(3)
    mj = MujocoStewart(table1)
    for q in random_poses(table1, rng, 10):
        qd = rng.normal(0, 0.4, 6)
        qpos, qvel = mj.state_from_pose(q, qd)
        q2, qd2 = mj.pose_from_state(qpos, qvel)
        np.testing.assert_allclose(q2, q, atol=1e-13)
        np.testing.assert_allclose(qd2, qd, atol=1e-13)
        # the closed chain is assembled: every connect constraint is satisfied at the state
        mj.data.qpos[:], mj.data.qvel[:] = qpos, qvel
        mujoco.mj_forward(mj.mj, mj.data)
        assert np.abs(mj.data.efc_pos[: 18]).max() < 1e-12


def test_mujoco_trajectory_agrees(table1):
    """0.3 s under time-varying forces from a moving start: same platform path."""
    rng = np.random.default_rng(11)
    F0 = table1.static_forces()
    amp = rng.normal(0, 600, 6)
    force = lambda t: F0 + amp * np.sin(2 * np.pi * 3 * t)  # noqa: E731
    q0, qd0 = table1.home, rng.normal(0, 0.1, 6)
    t_end, dt = 0.3, 2e-4
    n = int(round(t_end / dt))

    def rhs(t, x):
        return np.concatenate([x[6:], table1.forward_dynamics(x[:6], x[6:], force(t))])

    ref = solve_ivp(rhs, (0, t_end), np.concatenate([q0, qd0]), method="DOP853", rtol=1e-12, atol=1e-13).y[:6, -1]
    finals = []
    for d in (D1, D2):
        mj = MujocoStewart(table1, timestep=dt, integrator="RK4", impedance=d)
        data = mj.data
        data.qpos[:], data.qvel[:] = mj.state_from_pose(q0, qd0)
        for k in range(n):
            # RK4 holds ctrl over the step: evaluate the force at the step midpoint (O(dt^2) error ~1e-8 N s)
            data.ctrl[:] = force((k + 0.5) * dt)
            mujoco.mj_step(mj.mj, data)
        finals.append(mj.pose_from_state(data.qpos.copy(), data.qvel.copy())[0])
    moved = np.abs(ref - q0).max()
    assert moved > 1e-3
    # raw soft model: O(r) = 1e-4 of the motion; extrapolated: limited by the force hold, ~1e-6 of it
    assert np.abs(finals[1] - ref).max() <= 5e-4 * moved
    assert np.abs(_extrapolate(finals[0], finals[1]) - ref).max() <= 1e-5 * moved


@pytest.mark.parametrize("kp, kd, amp, gc", [(3e5, 2e4, 0.02, True), (1e6, 3e4, 0.1, False), (8e5, 1e4, 0.05, True)])
def test_the_mujoco_twin_with_the_realistic_actuator_agrees(table1, kp, kd, amp, gc):
    """The realistic preset's actuator (4.4 kN limit, 6.4 ms lag) as MuJoCo's filter actuator with
    ctrlrange and forcerange, the 1 kHz sampled PD on one-step-old measurements, against
    stewart_env's simulate with the same preset (no noise): the leg lengths agree within 2e-5 of
    the step over 0.5 s, saturating or not (measured 7.5e-7 to 8.2e-6: MuJoCo's soft constraints
    carry a relative regularisation of about 1e-4 of the constraint forces, and the applied
    forces differ by at most 2.6 N of 4.4 kN), and MuJoCo's forces never pass the limit."""
    from stewart_env import missions, simulate

    act, T = {"force_limit": 4400.0, "time_constant": 0.0064}, 1e-3
    mis = missions.leg_step(table1, amp)
    tr = simulate(table1, np.full(6, kp), np.full(6, kd), mis, t_end=0.5, dt=T, control_period=T, actuator=act, sensor={"delay": T},
                  gravity_compensation=gc, record=True)  # fmt: skip
    mj = MujocoStewart(table1, timestep=T, actuator=act)
    mj.data.qpos[:], mj.data.qvel[:] = mj.state_from_pose(table1.home, np.zeros(6))
    # the simulator starts the lagged force at the feed-forward of the reference at t = 0 (the target's static forces)
    ff = table1.static_forces(mis.target_pose(table1)) if gc else None
    t, L, F = mj.sampled_pd(kp, kd, table1.inverse_kinematics(table1.home) + amp, 0.5, delay_steps=1, feedforward=ff, F0=ff)
    assert len(t) == len(tr.t) and np.allclose(t, tr.t, atol=1e-12)
    assert np.abs(L - tr.L).max() <= 2e-5 * amp
    assert np.abs(F).max() <= 4400.0 * (1 + 1e-12) and np.abs(F - tr.F).max() <= 5.0
    assert np.abs(L - L[0]).max() > 0.5 * amp  # it moved
