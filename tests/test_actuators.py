"""Actuators and sensors: force limits, lag, measurement noise and delay, presets, randomisation."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest
from scipy.integrate import solve_ivp

import stewart_env  # noqa: F401
from stewart_env import PAPER_GAINS, StewartGainScheduleEnv, StewartModel, StewartPDEnv, gains_to_action, missions, simulate, simulate_batch
from stewart_env.actuators import PRESETS, Actuator, Sensor

PAPER_ACTION = gains_to_action(*PAPER_GAINS)
LAG = {"force_limit": 4400.0, "time_constant": 0.0064}


def _same(a, b) -> None:
    for k in ("t", "q", "qd", "L", "dL", "F", "F_cmd"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=k)
    assert a.metrics == b.metrics or all(a.metrics[k] == b.metrics[k] or (np.isnan(a.metrics[k]) and np.isnan(b.metrics[k])) for k in a.metrics)


@pytest.mark.parametrize("mission", ["step", "circle"])
def test_ideal_actuator_and_sensor_are_bit_identical(table1, mission):
    mis = missions.leg_step(table1, 0.1) if mission == "step" else missions.circle(period=1.0)
    for extra in ({}, {"control_period": 0.002}):
        plain = simulate(table1, *PAPER_GAINS, mis, t_end=1.0, **extra)
        ideal = simulate(table1, *PAPER_GAINS, mis, t_end=1.0, actuator=Actuator(), sensor=Sensor(), noise_seed=5, **extra)
        _same(plain, ideal)
        np.testing.assert_array_equal(plain.F, plain.F_cmd)


@pytest.mark.parametrize("lag", [0.0, 0.005])
def test_applied_force_never_exceeds_the_limit(table1, lag):
    mis = missions.leg_step(table1, 0.1)
    for kp, kd in ((1e6, 1e5), (1e6, 1e3), PAPER_GAINS, (1e5, 1e4)):
        tr = simulate(table1, kp, kd, mis, t_end=0.5, actuator={"force_limit": 2000.0, "time_constant": lag})
        assert tr.metrics["peak_force_stages"] <= 2000.0 * (1 + 1e-12)  # every RK4 stage
        assert np.abs(tr.F).max() <= 2000.0 * (1 + 1e-12)
        assert np.abs(tr.F_cmd).max() > 2000.0  # the command did ask for more


def test_lagged_force_follows_the_first_order_response():
    """A platform too heavy to move (and no gravity): the saturated command is the constant limit,
    so F(t) = F_max (1 - exp(-t / tau)) exactly. RK4's error on the exponential at
    h / tau = 0.01 is about (h / tau)^4 / 120 ~ 1e-10, so 1e-9 relative is a real bound."""
    m = StewartModel.table1(platform_mass=1e9, gravity=0.0)
    tau, fmax = 0.01, 3000.0
    tr = simulate(m, 1e6, 1e4, missions.leg_step(m, 0.1), t_end=0.1, dt=1e-4, actuator={"force_limit": fmax, "time_constant": tau})
    exact = fmax * (1 - np.exp(-tr.t / tau))
    np.testing.assert_allclose(tr.F, np.repeat(exact[:, None], 6, axis=1), rtol=1e-9, atol=1e-9 * fmax)
    assert np.all(tr.F_cmd > fmax)


def _reference(model, kp, kd, mission, t_end, flim, tau, x0, gc=False):
    """The same closed loop integrated independently: scipy's DOP853 on [q, qd, F] with
    StewartModel.forward_dynamics, tight tolerances."""
    def rhs(t, x):
        q, qd, F = x[:6], x[6:12], x[12:]
        Lr, dLr, pose = mission.reference(model, np.array([t]))
        Fff = model.static_forces(pose[0]) if gc else 0.0
        u = kp * (Lr[0] - model.inverse_kinematics(q)) + kd * (dLr[0] - model.leg_velocities(q, qd)) + Fff
        qdd = model.forward_dynamics(q, qd, np.clip(F, -flim, flim))
        return np.concatenate([qd, qdd, (np.clip(u, -flim, flim) - F) / tau])

    return solve_ivp(rhs, (0.0, t_end), x0, method="DOP853", rtol=1e-11, atol=1e-12, dense_output=True)


@pytest.mark.parametrize("mission", ["step", "circle"])
def test_simulator_agrees_with_an_independent_integration(table1, mission):
    """With saturation and lag both active, simulate's platform position stays within 1e-7 m of
    scipy's DOP853 integration of the augmented state (dt = 0.25 ms: RK4 meets the kinks of the
    saturation switches, where its order drops)."""
    flim, tau = (3000.0, 0.005) if mission == "step" else (900.0, 0.005)
    mis = missions.leg_step(table1, 0.05) if mission == "step" else missions.circle(period=1.0, radius=0.02)
    kp, kd = PAPER_GAINS
    kw = {} if mission == "step" else {"start": "hold"}
    tr = simulate(table1, kp, kd, mis, t_end=0.3, dt=2.5e-4, sample_dt=2.5e-3, actuator={"force_limit": flim, "time_constant": tau}, **kw)
    assert tr.failure is None and np.abs(tr.F_cmd).max() > flim  # saturation is active
    x0 = np.concatenate([tr.q[0], tr.qd[0], tr.F[0]])
    ref = _reference(table1, kp, kd, mis, 0.3, flim, tau, x0)
    assert ref.success
    q_ref = ref.sol(tr.t)[:6].T
    assert np.abs(tr.q[:, :3] - q_ref[:, :3]).max() <= 1e-7
    np.testing.assert_allclose(tr.F, ref.sol(tr.t)[12:].T, atol=1e-4 * flim)


def test_measurement_delay_shifts_the_measurement(table1):
    """With a delay of k steps the command at every sample is the PD law of the legs measured
    k steps earlier (at rest at the start before t = 0)."""
    kp, kd = PAPER_GAINS
    mis = missions.leg_step(table1, 0.1)
    runs = {}
    for k in (1, 3):
        runs[k] = tr = simulate(table1, kp, kd, mis, t_end=0.2, control_period=1e-3, sensor={"delay": k * 1e-3})
        L = np.vstack([np.repeat(tr.L[:1], k, axis=0), tr.L[:-k]])
        dL = np.vstack([np.repeat(tr.dL[:1], k, axis=0), tr.dL[:-k]])
        u = kp * (tr.L_ref - L) + kd * (tr.dL_ref - dL)
        np.testing.assert_allclose(tr.F_cmd, u, rtol=1e-12, atol=1e-9)
    no_delay = simulate(table1, kp, kd, mis, t_end=0.2, control_period=1e-3)
    assert np.abs(no_delay.q - runs[1].q).max() > 1e-6  # the delay changes the response
    assert no_delay.failure is None and runs[3].failure is not None  # 3 ms of delay destabilise the paper's gains


def test_noise_statistics_and_seeding(table1):
    kp = np.full(6, 1e5)
    mis = missions.hold()
    s = {"length_noise": 2e-5, "rate_noise": 3e-3}
    tr = simulate(table1, kp, 0.0, mis, t_end=1.0, control_period=1e-3, sensor={"length_noise": 2e-5}, noise_seed=1, gravity_compensation=True)
    n_L = -(tr.F_cmd - kp * (tr.L_ref - tr.L) - tr.F_cmd.mean(0) + (kp * (tr.L_ref - tr.L)).mean(0)) / kp
    # 6006 draws: the sample standard deviation is within 2 % of sigma with > 99.9 % probability
    assert np.std(n_L) == pytest.approx(2e-5, rel=0.03)
    kd = np.full(6, 2e3)
    tr2 = simulate(table1, kp, kd, mis, t_end=1.0, control_period=1e-3, sensor=s, noise_seed=1, gravity_compensation=True)
    resid = tr2.F_cmd - (kp * (tr2.L_ref - tr2.L) + kd * (tr2.dL_ref - tr2.dL) + table1.static_forces())
    assert np.std(resid) == pytest.approx(np.hypot(1e5 * 2e-5, 2e3 * 3e-3), rel=0.03)
    assert abs(np.mean(resid)) < 4 * np.std(resid) / np.sqrt(resid.size)
    again = simulate(table1, kp, kd, mis, t_end=1.0, control_period=1e-3, sensor=s, noise_seed=1, gravity_compensation=True)
    other = simulate(table1, kp, kd, mis, t_end=1.0, control_period=1e-3, sensor=s, noise_seed=2, gravity_compensation=True)
    np.testing.assert_array_equal(tr2.q, again.q)
    assert np.abs(tr2.q - other.q).max() > 0
    # a batch equals separate calls: rollout n of seed s draws from (s, n); a list gives each its own
    kpN, kdN = np.tile(kp, (3, 1)), np.tile(kd, (3, 1))
    batch = simulate_batch(table1, kpN, kdN, mis, t_end=1.0, control_period=1e-3, sensor=s, noise_seed=[1, 2, 1], gravity_compensation=True, record=True)
    np.testing.assert_array_equal(batch[0].q, tr2.q)
    np.testing.assert_array_equal(batch[1].q, other.q)


def test_batch_with_per_rollout_actuators_equals_separate_calls(table1):
    acts = [Actuator(), Actuator(3000.0), Actuator(2000.0, 0.004), Actuator(None, 0.01)]
    mis = missions.leg_step(table1, 0.1)
    kp, kd = np.tile(PAPER_GAINS[0], (4, 1)), np.tile(PAPER_GAINS[1], (4, 1))
    batch = simulate_batch(table1, kp, kd, mis, t_end=0.5, actuator=acts, record=True)
    for a, b in zip(acts, batch):
        _same(simulate(table1, PAPER_GAINS[0], PAPER_GAINS[1], mis, t_end=0.5, actuator=a), b)


def test_hold_start_respects_the_force_limit(table1):
    mis = missions.circle()
    tr = simulate(table1, *PAPER_GAINS, mis, t_end=0.2, start="hold", actuator={"force_limit": 500.0})  # < 880 N static
    assert tr.failure.startswith("no hold")
    tr = simulate(table1, *PAPER_GAINS, mis, t_end=0.2, start="hold", actuator={"force_limit": 1000.0, "time_constant": 0.005})
    assert tr.failure is None
    np.testing.assert_allclose(tr.F[0], table1.static_forces(tr.q[0]), rtol=1e-9)  # it starts holding


def test_bad_actuator_and_sensor_arguments(table1):
    mis = missions.leg_step(table1, 0.1)
    with pytest.raises(ValueError, match="force_limit must be a finite number > 0"):
        Actuator(force_limit=-5.0)
    with pytest.raises(ValueError, match="unknown field"):
        Actuator.make({"force_limt": 10.0})
    with pytest.raises(ValueError, match="need a sampled controller"):
        simulate(table1, 1e5, 1e4, mis, t_end=0.1, sensor={"length_noise": 1e-6})
    with pytest.raises(ValueError, match="time_constant"):
        simulate(table1, 1e5, 1e4, mis, t_end=0.1, actuator={"time_constant": 1e-4})
    with pytest.raises(ValueError, match="delay"):
        simulate(table1, 1e5, 1e4, mis, t_end=0.1, control_period=1e-3, sensor={"delay": 1.5e-3})
    with pytest.raises(ValueError, match="sampled controller"):
        StewartPDEnv(sensor={"delay": 0.001})
    with pytest.raises(ValueError, match="randomise"):
        StewartPDEnv(randomise={"payload_scale": (0.5, 1.5)})
    with pytest.raises(ValueError, match="preset must be one of"):
        StewartPDEnv(preset="hydraulic")


def test_realistic_preset_in_both_envs():
    assert set(PRESETS["realistic"]) == {"actuator", "sensor", "control_period"}
    env = gym.make("StewartPD-v1", preset="realistic")
    env.reset(seed=0)
    _, r, _, _, info = env.step(PAPER_ACTION)
    assert info["peak_force_stages"] <= PRESETS["realistic"]["actuator"]["force_limit"] * (1 + 1e-12)
    ideal = gym.make("StewartPD-v1")
    ideal.reset(seed=0)
    assert r < ideal.step(PAPER_ACTION)[1]  # saturation and lag cost the paper's gains
    # the preset's arguments can be overridden one by one
    env2 = gym.make("StewartPD-v1", preset="realistic", actuator={"force_limit": 1e5})
    assert env2.unwrapped.task.actuator.force_limit == 1e5 and env2.unwrapped.task.control_period == 1e-3
    # the schedule env's rewards still add up to minus the one-decision cost
    sched = StewartGainScheduleEnv(preset="realistic")
    sched.reset(seed=0)
    total = 0.0
    while True:
        _, rr, term, trunc, _ = sched.step(PAPER_ACTION)
        total += rr
        if term or trunc:
            break
    assert total == pytest.approx(r, rel=1e-9)


RANDOM = {"platform_mass_scale": (0.8, 1.2), "platform_inertia_scale": (0.5, 2.0), "leg_mass_scale": (0.9, 1.1), "force_limit": (3000.0, 6000.0), "time_constant": (0.002, 0.01)}


def test_domain_randomisation_is_seeded_reported_and_observable():
    env = StewartPDEnv(preset="realistic", randomise=RANDOM, payload_range=(0.0, 100.0), observe_randomisation=True)
    assert env.observation_space.shape == (15,)
    obs, _ = env.reset(seed=3)
    _, _, _, _, info = env.step(PAPER_ACTION)
    for k, (lo, hi) in RANDOM.items():
        assert lo <= info[k] <= hi
        j = list(RANDOM).index(k)
        assert obs[10 + j] == pytest.approx(2 * (info[k] - lo) / (hi - lo) - 1, abs=1e-6)
    assert env.unwrapped.model.platform_mass == pytest.approx(194.71 * info["platform_mass_scale"])
    assert info["peak_force_stages"] <= info["force_limit"] * (1 + 1e-12)
    obs2, _ = env.reset(seed=3)
    assert np.array_equal(obs, obs2) and env.step(PAPER_ACTION)[-1]["force_limit"] == info["force_limit"]
    hidden = StewartPDEnv(preset="realistic", randomise=RANDOM)
    assert hidden.observation_space.shape == (10,)
    # the vector env equals SyncVectorEnv with a different machine in every slot
    kw = dict(preset="realistic", randomise=RANDOM, payload_range=(0.0, 100.0))
    vec = gym.make_vec("StewartPD-v1", num_envs=4, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec("StewartPD-v1", num_envs=4, vectorization_mode="sync", **kw)
    for v in (vec, sync):
        v.reset(seed=11)
    a = np.tile(PAPER_ACTION, (4, 1))
    rv, rs = vec.step(a)[1], sync.step(a)[1]
    np.testing.assert_array_equal(rv, rs)
    assert len(set(rv.tolist())) == 4


def test_actuator_force_clips_the_command_and_the_lag_state():
    """The actuator law alone (the function both kernels inline): the command clipped when
    saturating; with a lag the applied force is the lag state, clipped at the limit too, and its
    rate drives the state toward the clipped command."""
    from stewart_env._physics import actuator_force

    flim, tau = 100.0, 0.01
    assert actuator_force(250.0, 0.0, flim, 0.0, True, False) == (100.0, 0.0)
    assert actuator_force(-250.0, 0.0, flim, 0.0, True, False) == (-100.0, 0.0)
    assert actuator_force(250.0, 0.0, np.inf, 0.0, False, False) == (250.0, 0.0)
    F, rate = actuator_force(250.0, 40.0, flim, tau, True, True)
    assert F == 40.0 and rate == pytest.approx((100.0 - 40.0) / tau, rel=1e-15)
    F, rate = actuator_force(-250.0, 180.0, flim, tau, True, True)  # a state beyond the limit is applied at the limit
    assert F == 100.0 and rate == pytest.approx((-100.0 - 180.0) / tau, rel=1e-15)
    assert actuator_force(0.0, -130.0, flim, tau, True, True)[0] == -100.0
