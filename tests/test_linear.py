"""The linearised closed loop is the machine's: it matches the nonlinear simulator, and its
margins predict the simulator's stability."""

from __future__ import annotations

import numpy as np
import pytest

from stewart_env import StewartModel, missions, simulate

control = pytest.importorskip("control")
from stewart_env.linear import closed_loop, disk_margin, loop_margins, uniform_gain_margin  # noqa: E402

M = StewartModel.table1()
ACT = {"force_limit": 4400.0, "time_constant": 0.0064}  # the realistic preset's actuator
SEN = {"delay": 0.001}  # its delay, without noise: the responses are deterministic
T = 0.001
KP, KD = np.full(6, 3e5), np.full(6, 2e4)
POSES = [M.home, M.home + np.array([0.2, 0.0, 0.05, 0.0, 0.0, 0.0]), M.home + np.array([0.0, 0.1, -0.05, 0.05, 0.02, 0.1])]


@pytest.mark.parametrize("q0", POSES, ids=["home", "x+0.2", "tilted"])
def test_a_1_mm_step_of_the_linear_loop_matches_simulate(q0):
    """Every leg stepped 1 mm from rest at q0, with gravity feed-forward, the realistic lag,
    delay and 1 kHz sampled PD: the linear loop's leg lengths equal simulate's within 1e-3 of the
    step (1 um) over 0.5 s. What is left is the nonlinearity of a 1 mm motion on a 1 m machine,
    second order in the motion (measured: 1.8e-4 to 2.6e-4 of the step); the discretisation is
    exact on both sides (ZOH against RK4 at the control period, agreeing to O(dt^5))."""
    A = 1e-3
    cl = closed_loop(M, KP, KD, q0, actuator=ACT, sensor=SEN, control_period=T)
    mis = missions.leg_step(M, A, start=q0)
    tr = simulate(M, KP, KD, mis, t_end=0.5, dt=T, control_period=T, actuator=ACT, sensor=SEN, gravity_compensation=True, record=True)
    ff = M.static_forces(mis.target_pose(M)) - M.static_forces(q0)  # the feed-forward's step
    lin = cl.step(np.full(6, A), ff, len(tr.t) - 1)
    err = np.abs((tr.L - M.inverse_kinematics(q0)) - lin).max()
    assert err <= 1e-3 * A, err
    assert np.abs(lin[-1] - (tr.L[-1] - M.inverse_kinematics(q0))).max() <= 1e-3 * A
    assert np.abs(lin).max() > 0.5 * A  # it did move


def test_the_margins_agree_with_the_closed_loop_poles():
    """python-control's stability_margins on each leg's loop gives the factor at which the
    closed-loop poles leave the unit circle (found by bisection on the poles) to 1e-3; by the
    machine's 3-fold symmetry every leg has the same margins at home."""
    for q0 in POSES[:2]:
        cl = closed_loop(M, KP, KD, q0, actuator=ACT, sensor=SEN, control_period=T)
        mg = loop_margins(cl)
        for i, m in enumerate(mg):
            assert m["gain_margin"] == pytest.approx(uniform_gain_margin(cl, i), rel=1e-3)
            assert 0 < m["phase_margin_deg"] < 90 and m["gain_crossover"] < m["phase_crossover"]
        if q0 is M.home:
            assert np.ptp([m["gain_margin"] for m in mg]) < 1e-3 * mg[0]["gain_margin"]
        # the multi-loop disk margin is no larger than any single loop's (all six perturbed at once)
        dm = disk_margin(cl)  # its gain margin in dB (python-control's), the loops' as factors
        assert 1.0 < 10 ** (dm["disk_gain_margin"] / 20) <= min(m["gain_margin"] for m in mg) * (1 + 1e-6)
        assert cl.stable() and np.all(cl.poles().real < 0)


@pytest.mark.parametrize("q0", POSES[:2], ids=["home", "x+0.2"])
def test_the_gain_margin_predicts_the_nonlinear_simulation(q0):
    """With the realistic actuator (force limit and lag), delay and sampled controller, both
    gains of the leg with the smallest margin multiplied by 0.9 x its gain margin give a decaying
    oscillation in simulate, and by 1.1 x a growing one (measured: the rms leg-rate over the last
    0.2 s against 0.05-0.25 s, 0.013 and 55-57). From a 10 um step, far inside the force limit."""
    cl = closed_loop(M, KP, KD, q0, actuator=ACT, sensor=SEN, control_period=T)
    mg = loop_margins(cl)
    i = int(np.argmin([m["gain_margin"] for m in mg]))
    gm = mg[i]["gain_margin"]
    assert 1.5 < gm < 10
    mis = missions.leg_step(M, 1e-5, start=q0)
    ratios = {}
    for f in (0.9, 1.1):
        kp, kd = KP.copy(), KD.copy()
        kp[i] *= f * gm
        kd[i] *= f * gm
        tr = simulate(M, kp, kd, mis, t_end=1.0, dt=T, control_period=T, actuator=ACT, sensor=SEN, gravity_compensation=True, record=True)
        assert tr.failure is None
        d = np.diff(tr.L[:, i])
        rms = lambda a, b: float(np.sqrt(np.mean(d[int(a / T) : int(b / T)] ** 2)))  # noqa: E731
        ratios[f] = rms(0.8, 1.0) / rms(0.05, 0.25)
    assert ratios[0.9] < 0.1 and ratios[1.1] > 10, ratios


def test_a_continuous_loop_without_lag_and_bad_delays():
    cl = closed_loop(M, KP, KD)  # ideal actuator, continuous PD
    assert cl.period is None and cl.stable()
    # the poles of an ideal PD on the leg-space mass: every leg mode is stable and damped
    p = cl.poles()
    assert np.all(p.real < 0) and p.size == 12
    with pytest.raises(ValueError, match="needs a sampled controller"):
        closed_loop(M, KP, KD, sensor=SEN)
    with pytest.raises(ValueError, match="whole number of control periods"):
        closed_loop(M, KP, KD, sensor={"delay": 0.0015}, control_period=T)


def _crossovers(cl, i: int, n: int = 40000):
    """Leg i's loop L(e^{jwT}) = C (zI - A)^-1 B on a dense grid, written apart from python-control:
    the phase margins (deg, wrapped to (-180, 180]) at every gain crossover |L| = 1."""
    K, others = cl.K, [j for j in range(6) if j != i]
    A = cl.Ap - cl.Bp[:, others] @ K[others] @ cl.Cm
    B, C = cl.Bp[:, i], K[i] @ cl.Cm
    w = np.logspace(-2, np.log10(0.9999 * np.pi / cl.period), n)
    z = np.exp(1j * w * cl.period)
    L = np.array([C @ np.linalg.solve(zk * np.eye(A.shape[0]) - A, B) for zk in z])
    mag = np.abs(L)
    k = np.flatnonzero(np.diff(np.sign(mag - 1.0)))
    return [float((np.degrees(np.angle(L[j])) + 180.0 + 180.0) % 360.0 - 180.0) for j in k]


def test_the_margins_are_their_textbook_definitions():
    """Each number as a control engineer defines it, checked apart from the code that computes
    it: the gain margin in dB is 20 log10 of the factor; the phase margin is the one of smallest
    magnitude over the gain crossovers (a loop with three crossovers tells it from the largest);
    the frequency grid reaches the Nyquist frequency; the discrete poles map back to the
    eigenvalues by z = exp(s T); the disk margin is the balanced one (skew 0)."""
    cl = closed_loop(M, KP, KD, actuator=ACT, sensor=SEN, control_period=T)
    for m in loop_margins(cl):
        assert m["gain_margin_db"] == pytest.approx(20 * np.log10(m["gain_margin"]), rel=1e-12)
    # three gain crossovers on this (unstable) loop: -21.5, -25.0 and -29.9 deg
    weak = closed_loop(M, np.full(6, 1e4), np.full(6, 1e5), actuator=ACT, sensor=SEN, control_period=T)
    pms = _crossovers(weak, 0)
    assert len(pms) >= 3 and np.ptp(np.abs(pms)) > 5.0
    # to 0.2 deg: the code reads the crossover off its 1000-point grid (0.06 deg from the dense one here)
    assert loop_margins(weak)[0]["phase_margin_deg"] == pytest.approx(min(pms, key=abs), abs=0.2)
    from stewart_env.linear import frequency_grid

    g = frequency_grid(cl)
    assert g[0] == pytest.approx(1e-2) and g[-1] == pytest.approx(0.9999 * np.pi / T, rel=1e-12)
    assert frequency_grid(closed_loop(M, KP, KD))[-1] == pytest.approx(1e5)
    ev = np.linalg.eigvals(cl.A_closed)
    ev = np.sort_complex(ev[np.abs(ev) > 1e-300])
    np.testing.assert_allclose(np.sort_complex(np.exp(cl.poles() * T)), ev, atol=1e-9)
    dm = disk_margin(cl)
    a = dm["disk_margin"]
    assert dm["disk_gain_margin"] == pytest.approx(20 * np.log10((1 + a / 2) / (1 - a / 2)), rel=1e-9)
    assert dm["disk_phase_margin_deg"] == pytest.approx(np.degrees(2 * np.arctan(a / 2)), rel=1e-9)


def test_a_conditionally_stable_loop_has_the_nearest_critical_factors_as_its_margins():
    """A loop whose Nyquist curve crosses the negative real axis three times (plant
    (s/10 + 1)^2 / ((s + 1)^3 (s/1000 + 1)^3) on leg 1, the other legs open, gain 300): stable
    at the nominal gain, unstable between the factors 0.079 and 0.595 and above 284. The gain
    margin is the nearest factor above 1 and the gain-reduction margin the nearest below 1,
    each checked by the closed-loop poles on both sides of it."""
    from stewart_env.linear import ClosedLoop

    Tf = control.TransferFunction
    G = control.ss(Tf([0.1, 1], [1]) ** 2 * Tf([1], [1, 1]) ** 3 * Tf([1], [1e-3, 1]) ** 3)
    A0, B0, C0 = np.asarray(G.A), np.asarray(G.B), np.asarray(G.C)
    n0 = A0.shape[0]
    Ap = np.zeros((n0 + 5, n0 + 5))
    Ap[:n0, :n0], Ap[n0:, n0:] = A0, -np.eye(5)
    Bp = np.zeros((n0 + 5, 6))
    Bp[:n0, 0], Bp[n0:, 1:] = B0[:, 0], np.eye(5)
    Cm = np.zeros((12, n0 + 5))
    Cm[0, :n0] = C0[0]

    def loop(k):
        return ClosedLoop(Ap, Bp, Cm, Cm[:6].copy(), np.r_[300.0 * k, np.full(5, 300.0)], np.zeros(6), None)

    m = loop_margins(loop(1.0), np.logspace(-3, 5, 8000))[0]
    assert loop(1.0).stable()
    g, r = m["gain_margin"], m["gain_reduction_margin"]
    assert loop(0.99 * g).stable() and not loop(1.01 * g).stable()
    assert 0.5 < r < 1 and loop(1.01 * r).stable() and not loop(0.99 * r).stable()
    assert not loop(0.5 * r).stable()  # the farther factor below (0.079) is not the margin
