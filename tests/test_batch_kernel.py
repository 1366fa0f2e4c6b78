"""The batch kernel (``stewart_env._block``): blocks of rollouts in SIMD lanes give, bit for bit,
the numbers of the scalar kernel that runs one rollout.

Bitwise, not to a tolerance: the block kernel performs each rollout's operations in the scalar
kernel's order, without fast-math and without fused multiply-adds, and IEEE arithmetic is the same
in a vector lane as in a scalar register. Any difference is a bug in the translation, so every
test here asserts equality. The cases cover every branch of the kernel: ideal, saturated, lagged
and mixed actuators; a sampled controller with noise and delay; constant and moving references;
the start-up sub-steps; per-rollout payloads; each failure (stroke, divergence, no hold); partial
blocks; and intervals that start at different steps in different lanes.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import pytest
from numba import njit, prange

from stewart_env import PAPER_GAINS, Rollout, RolloutBatch, missions, simulate, simulate_batch
from stewart_env._block import WB, _take_next
from stewart_env.actuators import Actuator
from same import assert_same


def _same(a, b, what: str) -> None:
    for k in ("t", "q", "qd", "L", "dL", "F", "F_cmd", "L_ref", "pose_ref"):
        np.testing.assert_array_equal(getattr(a, k), getattr(b, k), err_msg=f"{what}: {k}")
    assert a.failure == b.failure, what
    for k, v in a.metrics.items():
        w = b.metrics[k]
        assert v == w or (math.isnan(v) and math.isnan(w)), f"{what}: metric {k}: {v!r} != {w!r}"


def _gains(rng, n):
    return 10 ** rng.uniform(4.3, 6.2, (n, 6)), 10 ** rng.uniform(2.8, 4.8, (n, 6))


SENSOR = {"length_noise": 1e-6, "rate_noise": 1.4e-3, "delay": 1e-3}
CASES = {
    "ideal step": dict(mission="step", kw={}),
    "saturated and lagged": dict(mission="step", kw={"actuator": {"force_limit": 4400.0, "time_constant": 0.0064}}),
    "sampled, noisy, delayed": dict(mission="step", kw={"actuator": {"force_limit": 4400.0, "time_constant": 0.0064}, "control_period": 2e-3, "sensor": SENSOR}),
    "sampled, no sensor": dict(mission="step", kw={"control_period": 3e-3}),
    "pose step, gravity compensated": dict(mission="pose", kw={"gravity_compensation": True, "actuator": {"force_limit": 3000.0}}),
    "circle from a hold": dict(mission="circle", kw={"start": "hold", "actuator": {"force_limit": 5000.0, "time_constant": 0.004}}),
}


def _mission(model, name):
    if name == "step":
        return missions.leg_step(model, 0.1)
    if name == "pose":
        return missions.step(model.home + np.array([0.02, -0.01, 0.03, 0.02, 0.0, -0.03]))
    return missions.circle(period=1.0)


@pytest.mark.parametrize("case", list(CASES))
def test_batch_equals_single_rollouts_bitwise(table1, case):
    """``WB + 3`` rollouts (a full block and a partial one), gains spread over the box's decades
    so that some rollouts fail (stroke, divergence) and others settle: each equals ``simulate``."""
    c = CASES[case]
    mis = _mission(table1, c["mission"])
    kp, kd = _gains(np.random.default_rng(7), WB + 3)
    seeds = list(range(kp.shape[0]))  # rollout n of the batch draws the noise of simulate(noise_seed=n)
    batch = simulate_batch(table1, kp, kd, mis, t_end=0.4, record=True, sample_dt=0.002, noise_seed=seeds, **c["kw"])
    failures = set()
    for n in range(kp.shape[0]):
        one = simulate(table1, kp[n], kd[n], mis, t_end=0.4, sample_dt=0.002, noise_seed=n, **c["kw"])
        _same(one, batch[n], f"{case}, rollout {n}")
        failures.add((one.failure or "none").split(":")[0])
    assert "none" in failures  # the case ran rollouts to the horizon, not only failures


def test_failures_of_every_kind_agree(table1):
    """Gains chosen to fail in each way the kernel knows, all in one block, beside good ones."""
    mis = missions.leg_step(table1, 0.1)
    kp0, kd0 = PAPER_GAINS
    # as found on Table I from a hold start: settles, no hold, stroke (twice), diverges (twice)
    kp = np.array([kp0, kp0 * 1e-3, kp0 * 0.01, kp0 * 10.0, kp0 * 0.1, kp0 * 3.0])
    kd = np.array([kd0, kd0, kd0 * 20.0, kd0 * 20.0, kd0 * 20.0, kd0 * 20.0])
    kw = {"t_end": 0.6, "start": "hold"}
    batch = simulate_batch(table1, kp, kd, mis, record=True, **kw)
    kinds = set()
    for n in range(kp.shape[0]):
        one = simulate(table1, kp[n], kd[n], mis, **kw)
        _same(one, batch[n], f"rollout {n}")
        kinds.add((one.failure or "none").split(":")[0])
    assert kinds == {"none", "no hold", "stroke", "diverged"}, kinds


def test_per_rollout_payloads_actuators_and_seeds(table1):
    """Rows that differ in the platform mass, the actuator (ideal beside saturated and lagged ones)
    and the sensor noise seed: each row equals its own ``simulate``."""
    n = WB + 1
    rng = np.random.default_rng(3)
    kp, kd = np.tile(PAPER_GAINS[0], (n, 1)) * rng.uniform(0.5, 1.5, (n, 6)), np.tile(PAPER_GAINS[1], (n, 1))
    payload = rng.uniform(0.0, 200.0, n)
    acts = [Actuator() if i % 3 == 0 else Actuator(rng.uniform(2500, 6000), rng.choice([0.0, 0.005])) for i in range(n)]
    seeds = [int(s) for s in rng.integers(0, 1000, n)]
    mis = missions.leg_step(table1, -0.08)
    kw = {"t_end": 0.3, "control_period": 1e-3, "sensor": SENSOR}
    batch = simulate_batch(table1, kp, kd, mis, payload=payload, actuator=acts, noise_seed=seeds, record=True, **kw)
    for i in range(n):
        one = simulate(table1.replace(payload=payload[i]), kp[i], kd[i], mis, actuator=acts[i], noise_seed=seeds[i], **kw)
        _same(one, batch[i], f"rollout {i}")


@pytest.mark.parametrize("n", [2, WB - 1, WB, 2 * WB + 5])
def test_any_batch_size(table1, n):
    kp, kd = _gains(np.random.default_rng(n), n)
    mis = missions.leg_step(table1, 0.05)
    batch = simulate_batch(table1, kp, kd, mis, t_end=0.2)
    for i in (0, n // 2, n - 1):
        _same(simulate(table1, kp[i], kd[i], mis, t_end=0.2, record=False), batch[i], f"n={n}, rollout {i}")


@njit(parallel=True)
def _take_all(taken, hits):
    """Every thread takes indices with ``_block._take_next`` until ``hits.shape[0]``; each index
    taken counts one hit, after a little work (50 square roots), so that the threads overlap."""
    n = hits.shape[0]
    for _ in prange(n):
        b = _take_next(taken)
        while b < n:
            s = 0.0
            for i in range(50):
                s += np.sqrt(b + i)
            hits[b] += 1 + np.int64(s < 0.0)
            b = _take_next(taken)


def test_each_block_is_taken_by_one_thread():
    """The batch kernels hand out their blocks with an atomic counter (``_block._take_next``): over
    100,000 takes by every thread, each index is taken exactly once (in trials under TBB a plain
    read-add-write counted 99,129 and then all 100,000 twice, in four runs out of four). Which
    threads take part is the threading layer's affair: under numba's workqueue the calling thread
    may take them all."""
    n = 100_000
    taken, hits = np.zeros(1, np.int64), np.zeros(n, np.int64)
    _take_all(taken, hits)
    assert hits.min() == 1 and hits.max() == 1, f"indices taken twice: {np.flatnonzero(hits != 1)[:10]}"
    assert taken[0] >= n


def test_the_batch_does_not_depend_on_the_threads(table1):
    """A block's numbers are its own whichever thread takes it: ``simulate_batch`` and a
    ``RolloutBatch`` give the same bits on one thread as on all of them."""
    n = 3 * WB + 3
    kp, kd = _gains(np.random.default_rng(11), n)
    mis = missions.leg_step(table1, 0.05)
    old = numba.get_num_threads()
    out = []
    try:
        for th in (1, old):
            numba.set_num_threads(th)
            runs = simulate_batch(table1, kp, kd, mis, t_end=0.15)
            b = RolloutBatch(n, Rollout(table1, mis, t_end=0.15))
            for i in range(n):
                b.load(i, Rollout(table1, mis, t_end=0.15))
            for _ in range(5):
                b.advance(10, kp, kd)
            out.append((runs, b.legs.L.copy(), b.progress()[3]))
    finally:
        numba.set_num_threads(old)
    (r1, L1, iae1), (r2, L2, iae2) = out
    for i in range(n):
        _same(r1[i], r2[i], f"rollout {i}")
    assert np.array_equal(L1, L2) and np.array_equal(iae1, iae2)


@pytest.mark.parametrize("kw", [{}, {"actuator": {"force_limit": 4400.0, "time_constant": 0.0064}, "control_period": 1e-3, "sensor": SENSOR}])
def test_rollout_batch_lanes_at_different_steps(table1, kw):
    """A :class:`RolloutBatch` whose rows were loaded at different times (so that one block holds
    lanes in the start-up sub-steps beside lanes past them, and lanes that reach the horizon
    early), with gains that change every interval: every row equals its own :class:`Rollout`."""
    mis = missions.leg_step(table1, 0.1)
    n = WB + 2
    rng = np.random.default_rng(11)
    opts = dict(t_end=0.25, **kw)
    template = Rollout(table1, mis, noise_seed=0, **opts)
    batch = RolloutBatch(n, template)
    alone = [None] * n
    # 60 intervals of 1 to 11 steps (6 on average): every row loaded in the first five reaches the
    # 250-step horizon well before the end (336 steps on average, 250 is 3.6 standard deviations
    # below), whatever WB and hence the random draws are (40 intervals left WB = 8 with none)
    finished = set()  # rows seen at their horizon (or failed) and checked there
    for interval in range(60):
        for i in range(n):
            if interval == (i % 5) or (alone[i] is not None and alone[i].done and rng.uniform() < 0.5):
                r = Rollout(table1, mis, noise_seed=100 * interval + i, **opts)
                batch.load(i, r)
                alone[i] = Rollout(table1, mis, noise_seed=100 * interval + i, **opts)
        kp, kd = _gains(rng, n)
        kp, kd = kp * 0.3 + PAPER_GAINS[0], kd * 0.3 + PAPER_GAINS[1]
        rows = np.array([i for i in range(n) if alone[i] is not None])
        if rows.size == 0:
            continue
        steps = int(rng.integers(1, 12))
        ran = batch.advance(steps, kp, kd, rows)
        for i in ran.tolist():
            alone[i].advance(steps, kp[i], kd[i])
        for i in rows.tolist():
            a = alone[i]
            assert batch.k[i] == a.k and batch.status[i] == a.status, (interval, i)
            np.testing.assert_array_equal(batch.legs.L[i], a.legs.L)
            np.testing.assert_array_equal(batch.legs.F[i], a.legs.F)
            assert batch.iae[i] == a.iae
            if a.done:
                finished.add(i)
    assert len(finished) > n // 2  # most rows ran to the horizon (or failed) and were checked there


def test_the_block_width_comes_from_the_cpu_or_the_environment(monkeypatch):
    from stewart_env._jit import block_width, cache_dir

    assert WB == block_width()  # the kernels' width is the one this process chose at import
    monkeypatch.delenv("STEWART_GYM_BLOCK_WIDTH", raising=False)
    assert block_width() in (4, 8, 16)  # two vectors of doubles: SSE, AVX2, AVX-512
    monkeypatch.setenv("STEWART_GYM_BLOCK_WIDTH", "24")
    assert block_width() == 24 and cache_dir().endswith("-w24")  # a width compiles into its own cache
    for bad in ("0", "eight", "1000"):
        monkeypatch.setenv("STEWART_GYM_BLOCK_WIDTH", bad)
        with pytest.raises(ValueError, match=repr(bad)):
            block_width()


RANDOM_MACHINES = {"randomise": {"platform_mass_scale": (0.8, 1.2), "force_limit": (3000.0, 6000.0)}}


@pytest.mark.parametrize("env_id, extra", [("StewartGainSchedule-v1", RANDOM_MACHINES), ("StewartPD-v1", {})])
def test_vector_envs_of_more_than_a_block_equal_sync(env_id, extra, monkeypatch):
    """The native vector envs with ``WB + 2`` slots, so that their rollouts run in blocks (the
    gain-schedule env with a machine drawn per slot; StewartPD-v1 batches the slots of one
    machine), with per-slot payloads and the realistic actuator and sensor: SyncVectorEnv's
    numbers and infos to the last digit, over episodes and resets."""
    import gymnasium as gym

    import stewart_env  # noqa: F401
    from stewart_env import _block

    calls = []
    kernel = _block.rollout_blocks  # whole rollouts (StewartPD-v1's batches), called from Python
    monkeypatch.setattr(_block, "rollout_blocks", lambda *a: (calls.append("rollout_blocks"), kernel(*a))[1])
    n = WB + 2
    kw = dict(preset="realistic", horizon=0.1, payload_range=(0.0, 100.0), **extra)
    vec = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", **kw)
    sync = gym.make_vec(env_id, num_envs=n, vectorization_mode="sync", **kw)
    assert "Sync" not in type(vec.unwrapped).__name__
    rng = np.random.default_rng(1)
    np.testing.assert_array_equal(vec.reset(seed=9)[0], sync.reset(seed=9)[0])
    for _ in range(25):
        act = rng.uniform(-1.0, 1.0, (n, 12)).astype(np.float32)
        assert_same(vec.step(act), sync.step(act))  # observations, rewards, ends and infos
    if env_id == "StewartGainSchedule-v1":  # its intervals, advanced by one compiled call each
        calls += ["advance_blocks"] * vec.unwrapped._batch.kernel_runs["blocks"]
    assert calls  # the blocks ran
