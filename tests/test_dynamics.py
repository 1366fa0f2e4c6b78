"""Dynamics: Newton-Euler vs mass matrix, vs Lagrange, static balance, energy and power."""

import numpy as np
import pytest
from conftest import random_geometry, random_poses
from scipy.integrate import solve_ivp

import reference as ref
from stewart_env import StewartModel


def _states(model, rng, n):
    q = random_poses(model, rng, n)
    qd = rng.normal(0, 0.5, (n, 6))
    qdd = rng.normal(0, 3.0, (n, 6))
    return q, qd, qdd


@pytest.mark.parametrize("geometry", ["table1", "payload", "random"])
def test_inverse_forward_round_trip(geometry, rng):
    model = {"table1": StewartModel.table1(), "payload": StewartModel.table1(payload=200.0)}.get(geometry) or random_geometry(rng)
    q, qd, qdd = _states(model, rng, 200)
    F = model.inverse_dynamics(q, qd, qdd)
    qdd2 = model.forward_dynamics(q, qd, F)
    # both are direct solves of well-conditioned 6x6 systems: rounding only (~1e-15)
    err = np.linalg.norm(qdd2 - qdd, axis=1) / np.linalg.norm(qdd, axis=1)
    assert err.max() <= 1e-9


@pytest.mark.parametrize("geometry", ["table1", "random"])
def test_newton_euler_matches_lagrange(geometry, rng):
    model = StewartModel.table1(payload=50.0) if geometry == "table1" else random_geometry(rng)
    q, qd, qdd = _states(model, rng, 12)
    for i in range(len(q)):
        Q_ne = model.leg_jacobian(q[i]).T @ model.inverse_dynamics(q[i], qd[i], qdd[i])
        Q_lag = ref.lagrange_generalized_forces(model, q[i], qd[i], qdd[i])
        # the reference differentiates M by a 4th-order stencil (h = 1e-3): error ~1e-13 relative
        assert np.linalg.norm(Q_ne - Q_lag) <= 1e-9 * np.linalg.norm(Q_lag)


def test_mass_matrix_matches_energy_and_is_spd(table1, rng):
    q, qd, _ = _states(table1, rng, 10)
    M, h = table1.mass_matrix(q, qd)
    for i in range(len(q)):
        np.testing.assert_allclose(M[i], M[i].T, rtol=0, atol=1e-12 * np.abs(M[i]).max())
        assert np.linalg.eigvalsh(M[i]).min() > 0
        np.testing.assert_allclose(M[i], ref.mass_matrix(table1, q[i]), rtol=0, atol=1e-12 * np.abs(M[i]).max())
        T, V = table1.energy(q[i], qd[i])
        assert T == pytest.approx(0.5 * qd[i] @ M[i] @ qd[i], rel=1e-13)
        assert V == pytest.approx(ref.potential(table1, q[i]).real, rel=1e-13)
    # M qdd + h = J^T F for the Newton-Euler forces
    qdd = rng.normal(0, 3, (10, 6))
    F = table1.inverse_dynamics(q, qd, qdd)
    J = table1.leg_jacobian(q)
    lhs = np.einsum("nij,nj->ni", M, qdd) + h
    np.testing.assert_allclose(lhs, np.einsum("nji,nj->ni", J, F), rtol=0, atol=1e-9 * np.abs(lhs).max())


@pytest.mark.parametrize("geometry", ["table1", "payload", "random"])
def test_static_balance_minimum_potential_energy(geometry, rng):
    """At rest J^T F = dV/dq (virtual work); V and J from the independent geometry."""
    model = {"table1": StewartModel.table1(), "payload": StewartModel.table1(payload=100.0)}.get(geometry) or random_geometry(rng)
    for q in random_poses(model, rng, 10):
        F = model.static_forces(q)
        dV = ref.cs_jacobian(lambda x: np.array([ref.potential(model, x)]), q).ravel()
        F_static = np.linalg.solve(ref.leg_jacobian(model, q).T, dV)
        np.testing.assert_allclose(F, F_static, rtol=1e-10, atol=1e-10 * np.abs(F_static).max())


def test_static_balance_free_body_vertical(table1):
    """At home, by symmetry, the legs carry the platform weight plus the axial share of their own."""
    F = table1.static_forces()
    uz = table1.unit_vectors(table1.home)[:, 2]
    m_plat = StewartModel.table1(lower_mass=1e-12, upper_mass=1e-12)
    # platform alone: six equal axial forces hold its weight (free body of the plate)
    np.testing.assert_allclose(m_plat.static_forces(), 194.71 * 9.81 / (6 * uz), rtol=1e-9)
    assert np.all(F > m_plat.static_forces())  # the legs' own weight adds to the actuator load


def _rhs(model, F_of_t):
    def f(t, x):
        q, qd = x[:6], x[6:]
        return np.concatenate([qd, model.forward_dynamics(q, qd, F_of_t(t, q))])

    return f


def test_energy_conserved_free_motion(rng):
    """Zero actuator force and no gravity: T is conserved over 1 s of free motion."""
    model = StewartModel.table1(gravity=0.0)
    x0 = np.concatenate([model.home, rng.normal(0, 0.05, 6)])
    sol = solve_ivp(_rhs(model, lambda t, q: np.zeros(6)), (0, 1.0), x0, method="DOP853", rtol=1e-12, atol=1e-13, dense_output=False, t_eval=np.linspace(0, 1, 11))
    assert sol.success
    T, V = model.energy(sol.y[:6].T, sol.y[6:].T)
    E = T + V
    assert np.abs(E - E[0]).max() <= 1e-8 * abs(E[0])
    assert np.abs(sol.y[:6] - model.home[:, None]).max() > 1e-3  # it really moved


def test_energy_conserved_with_gravity_and_constant_forces(table1, rng):
    """Constant leg forces are conservative (potential -F.L): T + V - F.L is conserved."""
    F0 = table1.static_forces()
    x0 = np.concatenate([table1.home, rng.normal(0, 0.05, 6)])
    sol = solve_ivp(_rhs(table1, lambda t, q: F0), (0, 1.0), x0, method="DOP853", rtol=1e-12, atol=1e-13, t_eval=np.linspace(0, 1, 11))
    assert sol.success
    q, qd = sol.y[:6].T, sol.y[6:].T
    T, V = table1.energy(q, qd)
    E = T + V - table1.inverse_kinematics(q) @ F0
    scale = np.abs(T).max() + np.abs(V - V[0]).max()
    assert np.abs(E - E[0]).max() <= 1e-8 * max(abs(E[0]), scale)


def test_actuator_power_equals_energy_rate(table1, rng):
    q, qd, _ = _states(table1, rng, 20)
    F = rng.normal(800, 3000, (20, 6))
    for i in range(20):
        qdd = table1.forward_dynamics(q[i], qd[i], F[i])
        h = 1e-6
        Ep = sum(table1.energy(q[i] + h * qd[i] + 0.5 * h * h * qdd, qd[i] + h * qdd))
        Em = sum(table1.energy(q[i] - h * qd[i] + 0.5 * h * h * qdd, qd[i] - h * qdd))
        dE = (Ep - Em) / (2 * h)
        power = F[i] @ table1.leg_velocities(q[i], qd[i])
        # central difference along the flow: O(h^2) truncation, eps*E/h ~ 1e-7 W rounding
        assert dE == pytest.approx(power, rel=1e-6, abs=1e-5)
