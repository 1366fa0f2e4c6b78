"""Closed-loop simulator: exactness of the fast kernel, batch = single, accuracy, failures, errors."""

import numpy as np
import pytest
from conftest import random_poses

from stewart_env import missions, simulate, simulate_batch, step_cost
from stewart_env._fast import ActuatorParams, Legs, closed_loop_rhs, new_scratch
from stewart_env.cost import failure_cost

PAPER_KP = np.array([9.623, 8.055, 7.939, 6.487, 7.755, 3.323]) * 1e5
PAPER_KD = np.array([1.745, 2.461, 5.006, 3.452, 3.264, 1.203]) * 1e4


def test_fast_kernel_equals_model_forward_dynamics(table1, rng):
    machine = table1.kernel_params()
    xd, L, dL, F, U = np.empty(12), np.empty(6), np.empty(6), np.empty(6), np.empty(6)
    out = Legs(L, dL, F, U)
    kp, kd = rng.uniform(1e4, 1e6, 6), rng.uniform(1e3, 1e5, 6)
    for q in random_poses(table1, rng, 30):
        qd = rng.normal(0, 0.5, 6)
        Lr, dLr, Fff = table1.home_leg_lengths + rng.normal(0, 0.02, 6), rng.normal(0, 0.1, 6), rng.normal(0, 300, 6)
        st = closed_loop_rhs(np.concatenate([q, qd]), Lr[None], dLr[None], Fff[None], 0, kp, kd, F, False, machine, ActuatorParams(np.inf, 0.0), new_scratch(machine), xd, out)
        assert st == 0
        F_ref = kp * (Lr - table1.inverse_kinematics(q)) + kd * (dLr - table1.leg_velocities(q, qd)) + Fff
        np.testing.assert_allclose(F, F_ref, rtol=1e-12)
        np.testing.assert_array_equal(U, F)  # the ideal actuator applies the command
        qdd = table1.forward_dynamics(q, qd, F_ref)
        assert np.abs(xd[6:] - qdd).max() <= 1e-12 * np.abs(qdd).max()
        np.testing.assert_array_equal(xd[:6], qd)


def test_batch_equals_single_calls_exactly(table1, rng):
    mis = missions.leg_step(table1, 0.05)
    kp, kd = 10 ** rng.uniform(4, 6, (5, 6)), 10 ** rng.uniform(3, 5, (5, 6))
    batch = simulate_batch(table1, kp, kd, mis, t_end=0.3, record=True, sample_dt=0.01)
    for n in range(5):
        one = simulate(table1, kp[n], kd[n], mis, t_end=0.3, sample_dt=0.01)
        np.testing.assert_array_equal(batch[n].q, one.q)
        np.testing.assert_array_equal(batch[n].F, one.F)
        assert batch[n].metrics == pytest.approx(one.metrics, nan_ok=True, rel=0, abs=0)


def test_same_inputs_same_numbers(table1):
    mis = missions.circle(period=1.0)
    a = simulate(table1, PAPER_KP, PAPER_KD, mis, t_end=1.0)
    b = simulate(table1, PAPER_KP, PAPER_KD, mis, t_end=1.0)
    np.testing.assert_array_equal(a.q, b.q)


@pytest.mark.parametrize("name", ["step", "circle"])
def test_default_step_accuracy_at_upper_gain_bounds(table1, name):
    """Leg lengths and platform position within 1e-7 m of a run at dt/8 (the accuracy docs/simulator.md states)."""
    mis, T = (missions.leg_step(table1, 0.1), 0.4) if name == "step" else (missions.circle(period=2.0), 2.0)
    coarse = simulate(table1, 1e6, 1e5, mis, t_end=T, sample_dt=0.01)
    fine = simulate(table1, 1e6, 1e5, mis, t_end=T, dt=coarse.t[1] / 80, sample_dt=0.01)
    assert np.abs(coarse.L - fine.L).max() <= 1e-7
    assert np.abs(coarse.q[:, :3] - fine.q[:, :3]).max() <= 1e-7


def test_convergence_order_is_four(table1):
    mis = missions.circle(period=1.0)
    ref = simulate(table1, 5e5, 2e4, mis, t_end=1.0, dt=1.25e-4, sample_dt=4e-3)
    errs = []
    for dt in (4e-3, 2e-3):
        tr = simulate(table1, 5e5, 2e4, mis, t_end=1.0, dt=dt, sample_dt=4e-3)
        errs.append(np.abs(tr.q[:, :3] - ref.q[:, :3]).max())
    order = np.log2(errs[0] / errs[1])
    assert 3.5 < order < 4.6, order


def test_hold_settles_to_static_solution(table1):
    """PD hold at home: the platform sags to J^T Kp (L0 - L(q)) = gravity load, within 1e-9 m."""
    kp, kd = 1e6, 5e4
    L0 = table1.home_leg_lengths

    def residual(q):
        return table1.static_forces(q) - kp * (L0 - table1.inverse_kinematics(q))

    q_star = table1.home.copy()
    for _ in range(8):  # Newton with a central-difference Jacobian of the residual
        Jr = np.stack([(residual(q_star + 1e-7 * e) - residual(q_star - 1e-7 * e)) / 2e-7 for e in np.eye(6)], 1)
        q_star = q_star - np.linalg.solve(Jr, residual(q_star))
    assert np.abs(residual(q_star)).max() < 1e-6  # N
    tr = simulate(table1, kp, kd, missions.hold(), t_end=2.5, sample_dt=0.5)
    assert tr.failure is None
    assert np.abs(tr.q[-1] - q_star).max() <= 1e-9
    sag = table1.home[2] - q_star[2]
    assert 5e-4 < sag < 2e-3  # about (leg load)/Kp through the Jacobian (~0.88 kN / 1e6 / 0.78)


def test_failure_ends_cleanly_with_finite_penalty(table1):
    mis = missions.leg_step(table1, 0.1)
    tr = simulate(table1, 0.0, 0.0, mis, t_end=1.0)
    assert tr.failure is not None and tr.failure.startswith("stroke")
    assert np.all(np.isfinite(tr.q)) and tr.t[-1] < 1.0
    c_fail = step_cost(tr, table1)
    ok = simulate(table1, 1e6, 1e3, mis, t_end=1.0)  # lightly damped but valid
    assert ok.failure is None
    unsettled = simulate(table1, 1e6, 1e3, mis, t_end=0.3)
    assert unsettled.failure is None and not unsettled.metrics["settled"]
    # literal objective (v0): a settling time beyond 80 % of the horizon is penalised
    assert step_cost(unsettled, table1, objective="literal") > 0.95 * unsettled.metrics["iae_total"] + 2 * 1.44 * 0.3 - 1e-12
    # default objective: the integral over the horizon plus the settling time, no penalty
    m = unsettled.metrics
    assert step_cost(unsettled, table1) == pytest.approx(0.95 * m["iae_total"] + 1.44 * m["settling_time_raw"], rel=1e-12)
    assert np.isfinite(c_fail) and c_fail > step_cost(ok, table1)
    assert c_fail >= failure_cost(1.0, 1.0, 0.95, 0.1)


def test_paper_gains_step_metrics(table1):
    tr = simulate(table1, PAPER_KP, PAPER_KD, missions.leg_step(table1, 0.1), t_end=1.0)
    m = tr.metrics
    assert tr.failure is None and m["settled"]
    assert 0.1 < m["settling_time"] < 0.5
    # without gravity compensation the legs sag: steady-state error ~ load / Kp ~ mm
    assert 5e-4 < m["steady_state_error"] < 5e-3
    gc = simulate(table1, PAPER_KP, PAPER_KD, missions.leg_step(table1, 0.1), t_end=1.0, gravity_compensation=True)
    assert gc.metrics["steady_state_error"] < 1e-6
    assert step_cost(tr, table1, objective="literal") == pytest.approx(0.95 * m["iae"] + 1.44 * m["settling_time"])
    # the default objective pays the sag for the whole horizon: IAE(T) > IAE(ts)
    assert m["iae_total"] > m["iae"] + 0.5 * 6 * m["steady_state_error"] / 0.1 * (1.0 - m["settling_time"])
    assert step_cost(tr, table1) == pytest.approx(0.95 * m["iae_total"] + 1.44 * m["settling_time"])


def test_zero_order_hold_is_close_to_continuous(table1):
    mis = missions.circle(period=1.0)
    cont = simulate(table1, PAPER_KP, PAPER_KD, mis, t_end=1.0, sample_dt=0.01)
    zoh = simulate(table1, PAPER_KP, PAPER_KD, mis, t_end=1.0, sample_dt=0.01, control_period=0.002)
    d = np.abs(cont.q[:, :3] - zoh.q[:, :3]).max()
    assert 0 < d < 1e-4


def test_missions_give_analytic_rates(table1):
    for mis in (missions.circle(), missions.step([0.02, 0, 1.0, 0.0, 0.05, 0]), missions.sampled(np.linspace(0, 1, 11), np.tile(table1.home, (11, 1)) + np.linspace(0, 0.01, 11)[:, None] * [1, 0, 1, 0, 0, 0])):
        t = np.linspace(0.1, 0.9, 9)
        L, dL, _ = mis.reference(table1, t)
        h = 1e-6
        Lp, _, _ = mis.reference(table1, t + h)
        Lm, _, _ = mis.reference(table1, t - h)
        np.testing.assert_allclose(dL, (Lp - Lm) / (2 * h), atol=1e-7)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(kp=np.nan), "kp"),
        (dict(kd=-1.0), "kd"),
        (dict(kp=np.ones(5)), "kp"),
        (dict(dt=0.0), "dt"),
        (dict(t_end=-1.0), "t_end"),
        (dict(sample_dt=0.0015), "sample_dt"),
        (dict(control_period=0.0005), "control_period"),
    ],
)
def test_bad_arguments_are_named(table1, kwargs, match):
    args = dict(kp=1e5, kd=1e4, t_end=0.1)
    args.update(kwargs)
    with pytest.raises(ValueError, match=match):
        simulate(table1, args.pop("kp"), args.pop("kd"), missions.hold(), **args)


def test_leg_step_rejects_out_of_stroke(table1):
    with pytest.raises(ValueError, match="stroke"):
        missions.leg_step(table1, 1.0)


def test_batch_payloads_equal_single_models(table1):
    mis = missions.leg_step(table1, 0.1)
    payloads = np.array([0.0, 50.0, 100.0, 200.0])
    for gc in (False, True):
        batch = simulate_batch(table1, np.full((4, 6), 8e5), np.full((4, 6), 3e4), mis, t_end=0.5, payload=payloads, gravity_compensation=gc)
        for b, p in zip(batch, payloads):
            one = simulate(table1.replace(payload=p), 8e5, 3e4, mis, t_end=0.5, gravity_compensation=gc)
            assert b.metrics == one.metrics
    with pytest.raises(ValueError, match="payload"):
        simulate_batch(table1, np.full((2, 6), 8e5), np.full((2, 6), 3e4), mis, t_end=0.1, payload=[1.0, -2.0])


@pytest.mark.parametrize("case", ["step", "circle+gc", "zoh"])
def test_interval_rollout_equals_simulate(table1, case):
    from stewart_env.simulator import Rollout

    mis, gc, cp = {
        "step": (missions.leg_step(table1, 0.1), False, None),
        "circle+gc": (missions.circle(period=1.0), True, None),
        "zoh": (missions.leg_step(table1, 0.05), False, 0.002),
    }[case]
    one = simulate(table1, PAPER_KP, PAPER_KD, mis, t_end=0.6, gravity_compensation=gc, control_period=cp, sample_dt=0.01)
    r = Rollout(table1, mis, t_end=0.6, gravity_compensation=gc, control_period=cp, sample_dt=0.01, record=True)
    while not r.done:
        r.advance(10, PAPER_KP, PAPER_KD)
    split = r.result()
    assert split.metrics == one.metrics
    np.testing.assert_array_equal(split.q, one.q)
    with pytest.raises(RuntimeError, match="finished"):
        r.advance(10, PAPER_KP, PAPER_KD)


def test_setup_cache_is_keyed_by_value(table1):
    """simulate keeps the set-ups of recent calls (model, mission, options): options equal by
    value share one, options that differ in any field (here the actuator's limit, given as a
    dict) do not, and every call equals a call that found the cache empty."""
    from stewart_env import sim_setup

    mis = missions.leg_step(table1, 0.1)
    kp, kd = np.full(6, 5e5), np.full(6, 2e4)
    runs = {}
    for limit in (4400.0, 3000.0, 4400.0):
        sim_setup._SETUPS.clear()
        cold = simulate(table1, kp, kd, mis, t_end=0.3, actuator={"force_limit": limit}, record=False)
        warm = simulate(table1, kp, kd, mis, t_end=0.3, actuator={"force_limit": limit}, record=False)
        assert warm.metrics == cold.metrics
        runs.setdefault(limit, []).append(warm.metrics)
    assert runs[4400.0][0] == runs[4400.0][1]
    assert runs[3000.0][0]["peak_force"] <= 3000.0 < runs[4400.0][0]["peak_force"]  # the limit was not taken from a cached set-up


def test_mission_arrays_are_read_only(table1):
    """A mission is immutable (what is derived from it, such as a simulation's set-up, stays valid)."""
    mis = missions.leg_step(table1, 0.1)
    for arr in (mis.leg_target, mis.start):
        if arr is not None:
            with pytest.raises(ValueError, match="read-only"):
                arr[0] = 1.0
    target = np.array(mis.leg_target)
    copy = missions.Mission("copy", "step", leg_target=target)
    target[0] += 0.05  # the caller's array is copied, not held
    assert copy.leg_target[0] != target[0]


def test_setup_cache_does_not_keep_long_missions(table1):
    """A long tracking mission's references (here 4 s of a circle at 1 ms, 1.15 MB) are made anew
    on each call instead of kept, so the module's cache stays small; a short one is kept."""
    from stewart_env import sim_setup

    sim_setup._SETUPS.clear()
    kp, kd = np.full(6, 5e5), np.full(6, 2e4)
    short, long = missions.circle(period=1.0), missions.circle(period=4.0)
    simulate(table1, kp, kd, short, t_end=1.0, record=False)
    simulate(table1, kp, kd, long, t_end=4.0, record=False)
    kept = [entry[1] for entry in sim_setup._SETUPS.values()]
    assert any(m is short for m in kept) and not any(m is long for m in kept)


def test_noise_draws_are_kept_by_their_seeds(table1):
    """The sensor noise of a seed is drawn once and then served from the module's cache: a warm
    call equals a cold one to the last bit (the draws are a function of the seeds alone), another
    seed draws its own noise, and a batch's noise is keyed by all of its seeds."""
    from stewart_env import sim_setup

    kw = dict(t_end=0.2, record=False, control_period=1e-3, sensor={"length_noise": 1e-6, "rate_noise": 1.4e-3, "delay": 1e-3})
    kp, kd = np.full(6, 5e5), np.full(6, 2e4)
    mis = missions.leg_step(table1, 0.1)
    sim_setup._NOISES.clear()
    cold = simulate(table1, kp, kd, mis, noise_seed=3, **kw)
    assert len(sim_setup._NOISES) == 1
    warm = simulate(table1, kp, kd, mis, noise_seed=3, **kw)
    assert warm.metrics == pytest.approx(cold.metrics, nan_ok=True, rel=0, abs=0)
    other = simulate(table1, kp, kd, mis, noise_seed=4, **kw)
    assert len(sim_setup._NOISES) == 2 and other.metrics["iae"] != cold.metrics["iae"]
    K, D = np.tile(kp, (3, 1)), np.tile(kd, (3, 1))
    batch = simulate_batch(table1, K, D, mis, noise_seed=[3, 4, 5], **kw)
    assert batch[0].metrics == pytest.approx(cold.metrics, nan_ok=True, rel=0, abs=0)
    assert batch[1].metrics == pytest.approx(other.metrics, nan_ok=True, rel=0, abs=0)
    again = simulate_batch(table1, K, D, mis, noise_seed=[3, 4, 5], **kw)
    assert [t.metrics["iae"] for t in again] == [t.metrics["iae"] for t in batch]
    nL, ndL = next(iter(sim_setup._NOISES.values()))
    fresh = np.random.default_rng([3, 0])
    np.testing.assert_array_equal(nL[0], fresh.normal(0.0, 1.0, nL[0].shape) * 1e-6)
    np.testing.assert_array_equal(ndL[0], fresh.normal(0.0, 1.0, ndL[0].shape) * 1.4e-3)


def test_the_kernels_get_one_array_type_whatever_the_caller_gave(table1):
    """Read-only and strided gains, a machine unpickled (its arrays writable) or whose joints came
    in Fortran order, and missions with frozen tables all reach the compiled kernels as the same
    numba types as plain arrays (private C-ordered writable copies): numba compiles a kernel once
    more for each new type (read-only, another layout), seconds each in every fresh process. Fails
    when a copy is dropped (np.ascontiguousarray keeps a C-ordered read-only array read-only)."""
    import pickle

    import numba

    from stewart_env.sim_options import SimOptions, check_batch_gains, check_gains
    from stewart_env.sim_setup import build_setup

    fortran = table1.replace(base_joints=np.asfortranarray(table1.base_joints), platform_joints=np.asfortranarray(table1.platform_joints))
    for other in (pickle.loads(pickle.dumps(table1)), fortran, table1.replace(payload=50.0)):  # unpickled: writable arrays
        assert numba.typeof(other.kernel_params()) == numba.typeof(table1.kernel_params())
    kp = np.full(6, 5e5)
    ro = kp.copy()
    ro.setflags(write=False)
    strided = np.repeat(kp, 2)[::2]
    for g in (ro, strided, list(kp), 5e5):
        assert numba.typeof(check_gains("kp", g)) == numba.typeof(check_gains("kp", kp))
        assert numba.typeof(check_batch_gains("kp", np.broadcast_to(np.asarray(g, float), (3, 6)))) == numba.typeof(check_batch_gains("kp", np.tile(kp, (3, 1))))
    np.testing.assert_array_equal(check_gains("kp", strided), kp)  # the values are kept
    from stewart_env.model_util import _batch_arg

    # a frozen pose (the model's home is read-only) reaches the batch kernels as a writable copy
    assert not table1.home.flags.writeable
    assert numba.typeof(_batch_arg("q", table1.home)[0]) == numba.typeof(_batch_arg("q", np.array(table1.home))[0])
    opts = SimOptions(t_end=0.05)
    ref = numba.typeof(build_setup(table1, missions.leg_step(table1, 0.1), opts).ref)
    for mis in (missions.step(table1.home + np.array([0.01, 0, 0.02, 0, 0, 0])), missions.hold(), missions.circle()):
        assert numba.typeof(build_setup(table1, mis, opts).ref) == ref, mis.name


def test_actions_reach_the_schedule_kernels_as_float64_whatever_their_dtype():
    """A float32 action (an SB3 policy's) is widened before the compiled call, exactly as the
    mapping widened it inside: the same observations, rewards and gains as its float64 value, and
    the schedule kernels and the SIMD block kernel see float64 actions only (a float32 action
    once compiled a second copy of each, tens of seconds in every fresh process)."""
    from stewart_env import StewartGainScheduleEnv, _block, _kernel
    from stewart_env.envs import StewartGainScheduleVectorEnv

    a32 = np.random.default_rng(0).uniform(-1, 1, (3, 12)).astype(np.float32)
    out = {}
    for dt in (np.float32, np.float64):
        env = StewartGainScheduleEnv()
        env.reset(seed=1)
        out[dt] = [env.step(a.astype(dt))[:2] for a in a32]
        venv = StewartGainScheduleVectorEnv(num_envs=8)
        venv.reset(seed=1)
        out[dt, "v"] = [venv.step(np.tile(a.astype(dt), (8, 1)))[:2] for a in a32]
        venv.close()
    for key in ((np.float32, np.float64), ((np.float32, "v"), (np.float64, "v"))):
        for (o1, r1), (o2, r2) in zip(out[key[0]], out[key[1]]):
            np.testing.assert_array_equal(o1, o2)
            np.testing.assert_array_equal(r1, r2)
    import numba

    f64 = numba.typeof(np.zeros(12))
    assert {sig[1] for sig in _kernel.step_rollout.signatures} == {f64}
    from stewart_env import gains

    assert {sig[0] for sig in gains._map_action.signatures} == {f64}
    assert {sig[2] for sig in _block.step_batch.signatures} == {numba.typeof(np.zeros((8, 12)))}
