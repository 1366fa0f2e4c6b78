"""Gymnasium environments: registration, API checks, determinism, fuzzing, vector = sync, PPO."""

import os
import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import stewart_env
from stewart_env import PAPER_GAINS, StewartGainScheduleEnv, StewartPDEnv, action_to_gains, gains_to_action
from same import assert_same

PAPER_ACTION = gains_to_action(*PAPER_GAINS)


def test_action_mapping_round_trip_and_bounds():
    rng = np.random.default_rng(0)
    a = rng.uniform(-1, 1, (50, 12))
    kp, kd = action_to_gains(a)
    assert kp.min() >= 1e4 and kp.max() <= 1e6 and kd.min() >= 1e3 and kd.max() <= 1e5
    np.testing.assert_allclose(action_to_gains(-np.ones(12))[0], 1e4)
    np.testing.assert_allclose(action_to_gains(np.ones(12))[1], 1e5)
    np.testing.assert_allclose(gains_to_action(kp, kd), a, atol=1e-6)
    with pytest.raises(ValueError, match=r"action\[3\]"):
        action_to_gains(np.where(np.arange(12) == 3, np.nan, 0.0))


@pytest.mark.parametrize("env_id", ["StewartPD-v0", "stewart_env:StewartPD-v0", "StewartGainSchedule-v0"])
def test_registered_and_passes_gymnasium_check(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        check_env(env.unwrapped, skip_render_check=True)
    env.close()


@pytest.mark.parametrize("cls", [StewartPDEnv, StewartGainScheduleEnv])
def test_sb3_check_env_without_warnings(cls):
    from stable_baselines3.common.env_checker import check_env as sb3_check

    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check(cls(payload_range=(0.0, 100.0)), warn=True)


def test_registration_inside_spawned_subprocesses():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = gym.vector.AsyncVectorEnv([lambda: gym.make("stewart_env:StewartPD-v0")] * 2, context="spawn")
    obs, _ = venv.reset(seed=0)
    _, rew, term, _, _ = venv.step(np.stack([PAPER_ACTION] * 2))
    venv.close()
    assert obs.shape == (2, 10) and np.all(term) and np.all(np.isfinite(rew))
    sb = make_vec_env("stewart_env:StewartGainSchedule-v0", n_envs=2, vec_env_cls=SubprocVecEnv, vec_env_kwargs={"start_method": "spawn"})
    sb.reset()
    _, rew, _, _ = sb.step(np.stack([PAPER_ACTION] * 2))
    sb.close()
    assert np.all(np.isfinite(rew))


def test_pd_step_reward_is_minus_cost_and_info():
    env = StewartPDEnv()
    obs, info = env.reset(seed=1)
    assert obs.dtype == np.float32 and env.observation_space.contains(obs)
    obs, reward, terminated, truncated, info = env.step(PAPER_ACTION)
    assert isinstance(reward, float) and terminated and not truncated
    assert reward == pytest.approx(-info["cost"]) and info["cost"] == pytest.approx(info["iae_term"] + info["time_term"])
    assert info["failure"] is None and info["settled"] and 0.1 < info["settling_time"] < 0.5
    np.testing.assert_allclose(info["kp"], PAPER_GAINS[0], rtol=1e-5)
    for k in ("overshoot", "rise_time", "steady_state_error", "peak_force", "task_error_max", "task_error_rms"):
        assert np.isfinite(info[k])


def test_determinism_and_pickling():
    a = StewartPDEnv(payload_range=(0.0, 200.0))
    b = StewartPDEnv(payload_range=(0.0, 200.0))
    oa, ia = a.reset(seed=42)
    ob, ib = b.reset(seed=42)
    np.testing.assert_array_equal(oa, ob)
    assert ia["payload"] == ib["payload"]
    act = np.linspace(-0.5, 0.9, 12).astype(np.float32)
    ra = a.step(act)
    c = pickle.loads(pickle.dumps(b))
    rb, rc = b.step(act), c.step(act)
    assert ra[1] == rb[1] == rc[1]
    s1, s2 = StewartGainScheduleEnv(), StewartGainScheduleEnv()
    s1.reset(seed=5)
    s2.reset(seed=5)
    s1.step(act)
    s3 = pickle.loads(pickle.dumps(s1))
    s2.step(act)
    assert s1.step(act)[1] == s2.step(act)[1] == s3.step(act)[1]


@pytest.mark.parametrize("mission", ["step", "pose_step", "circle"])
def test_constant_schedule_reproduces_pd_cost(mission):
    kw = {
        "step": dict(mission="step", payload=50.0),
        "pose_step": dict(mission="pose_step", step_target=[0.0, 0.0, 1.02, 0.0, 0.05, 0.0]),
        "circle": dict(mission="circle", circle_period=1.0),
    }[mission]
    pd = StewartPDEnv(**kw)
    pd.reset(seed=0)
    r_pd = pd.step(PAPER_ACTION)[1]
    env = StewartGainScheduleEnv(**kw)
    obs, _ = env.reset(seed=0)
    total, n = 0.0, 0
    while True:
        obs, r, term, trunc, info = env.step(PAPER_ACTION)
        assert env.observation_space.contains(obs)
        total += r
        n += 1
        if term or trunc:
            break
    assert trunc and not term and n == round(env.task.t_end / 0.01)
    assert total == pytest.approx(r_pd, rel=1e-9)
    assert info["cost"] == pytest.approx(-r_pd, rel=1e-12)


def test_schedule_changes_the_outcome():
    env = StewartGainScheduleEnv()
    env.reset(seed=0)
    hi, lo = np.ones(12, np.float32), PAPER_ACTION
    total = 0.0
    for k in range(100):
        total += env.step(hi if k < 10 else lo)[1]
    env2 = StewartGainScheduleEnv()
    env2.reset(seed=0)
    total2 = sum(env2.step(lo)[1] for _ in range(100))
    assert total != total2


def test_bad_actions():
    env = StewartPDEnv()
    env.reset(seed=0)
    bad = np.zeros(12)
    bad[7] = np.inf
    with pytest.raises(ValueError, match=r"action\[7\]"):
        env.step(bad)
    with pytest.raises(ValueError, match="shape"):
        env.step(np.zeros(11))
    _, r, _, _, info = env.step(np.full(12, 3.0))
    assert info["action_clipped"] and np.isfinite(r)
    np.testing.assert_allclose(info["kp"], 1e6)


def test_failed_episode_ends_with_finite_penalty():
    # heaviest payload, lowest gains, a downward step close to the lower stroke: a leg bottoms out
    env = StewartPDEnv(payload=500.0, step_amplitude=-0.3)
    env.reset(seed=0)
    obs, r, term, trunc, info = env.step(-np.ones(12, np.float32))
    assert term and info["failure"].startswith("stroke") and np.isfinite(r) and np.all(np.isfinite(obs))
    env.reset(seed=0)
    ok, ok_info = env.step(np.ones(12, np.float32))[1::3]  # the stiffest gains hold the step
    assert ok_info["failure"] is None and r < ok
    sched = StewartGainScheduleEnv(payload=500.0, step_amplitude=-0.3)
    sched.reset(seed=0)
    for _ in range(100):
        obs, r, term, trunc, info = sched.step(-np.ones(12, np.float32))
        assert np.isfinite(r) and np.all(np.isfinite(obs))
        if term or trunc:
            break
    assert term and info["failure"].startswith("stroke")


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(payload=-1.0), "payload"),
        (dict(payload_range=(100.0, 50.0)), "payload_range"),
        (dict(mission="square"), "mission"),
        (dict(step_amplitude=0.9), "step_amplitude"),
        (dict(step_amplitude=-0.4), "stroke"),
        (dict(dt=0.0), "dt"),
        (dict(geometry="hexagon"), "geometry"),
        (dict(mission="pose_step"), "step_target"),
        (dict(mission="pose_step", step_target=[0, 0, 2.0, 0, 0, 0]), "stroke"),
        (dict(cost_weights=(-1.0, 1.0)), "w1"),
        (dict(render_mode="ascii"), "render_mode"),
    ],
)
def test_bad_constructor_arguments(kwargs, match):
    with pytest.raises(ValueError, match=match):
        StewartPDEnv(**kwargs)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    action=st.lists(st.floats(-2.0, 2.0), min_size=12, max_size=12),
    payload=st.floats(0.0, 500.0),
    amplitude=st.floats(-0.3, 0.3).filter(lambda a: abs(a) > 1e-3),
    direction=st.lists(st.floats(-1.0, 1.0), min_size=6, max_size=6).filter(lambda d: max(map(abs, d)) > 1e-2),
    gc=st.booleans(),
    circle=st.booleans(),
)
def test_fuzz_observations_and_rewards_are_finite(action, payload, amplitude, direction, gc, circle):
    kw = dict(payload=payload, gravity_compensation=gc)
    kw.update(dict(mission="circle", circle_period=0.5) if circle else dict(step_amplitude=amplitude, step_direction=direction, horizon=0.3))
    try:
        env = StewartPDEnv(**kw)
    except ValueError as e:  # a step target outside the stroke is refused up front
        assert "stroke" in str(e)
        return
    obs, _ = env.reset(seed=0)
    obs, r, term, trunc, info = env.step(np.array(action, np.float32))
    assert np.all(np.isfinite(obs)) and np.isfinite(r) and env.observation_space.contains(obs)
    sched = StewartGainScheduleEnv(**kw, control_interval=0.05)
    obs, _ = sched.reset(seed=0)
    for _ in range(3):
        obs, r, term, trunc, info = sched.step(np.array(action, np.float32))
        assert np.all(np.isfinite(obs)) and np.isfinite(r) and sched.observation_space.contains(obs)
        if term or trunc:
            break


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
def test_vector_entry_point_equals_sync(mode):
    n = 8
    kw = dict(payload_range=(0.0, 200.0), gravity_compensation=True, horizon=0.5)
    vec = gym.make_vec("StewartPD-v0", num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kw)
    sync = gym.make_vec("StewartPD-v0", num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kw)
    assert isinstance(vec.unwrapped, stewart_env.StewartPDVectorEnv)
    ov, iv = vec.reset(seed=11)
    os_, is_ = sync.reset(seed=11)
    np.testing.assert_array_equal(ov, os_)
    assert_same(iv, is_)
    rng = np.random.default_rng(2)
    for _ in range(3):
        act = rng.uniform(-1.1, 1.1, (n, 12)).astype(np.float32)
        out_v, out_s = vec.step(act), sync.step(act)
        for x, y in zip(out_v[:4], out_s[:4]):
            np.testing.assert_array_equal(x, y)
        assert_same(out_v[4], out_s[4])
    vec.close()
    sync.close()


@pytest.mark.parametrize("kw", [
    dict(distribution="train"),  # every slot its own mission, no machine draw: the case that grouped by masses only
    dict(distribution="train", randomise={"force_limit": (3000.0, 4400.0)}),
    dict(distribution="train", randomise={"platform_mass_scale": (0.8, 1.2)}),
    dict(randomise={"leg_mass_scale": (0.9, 1.1)}, payload_range=(0.0, 100.0)),
    dict(payload_range=(0.0, 100.0)),
], ids=["train", "train-force", "train-mass", "mass", "payload"])
def test_vector_env_groups_slots_by_their_whole_setup(kw):
    """A slot's drawn mission and gravity compensation, its payload and its machine draw all
    decide its rollout: the vector env returns exactly what SyncVectorEnv does, slot by slot."""
    n = 6
    kw = dict(preset="realistic", horizon=0.3, **kw)
    vec = stewart_env.StewartPDVectorEnv(num_envs=n, **kw)  # the class itself (gym.make_vec falls back to sync with a distribution)
    sync = gym.make_vec("StewartPD-v1", num_envs=n, vectorization_mode="sync", **kw)
    ov, iv = vec.reset(seed=5)
    os_, is_ = sync.reset(seed=5)
    np.testing.assert_array_equal(ov, os_)
    act = np.tile(PAPER_ACTION, (n, 1))
    out_v, out_s = vec.step(act), sync.step(act)
    for x, y in zip(out_v[:4], out_s[:4]):
        np.testing.assert_array_equal(x, y)
    assert_same(out_v[4], out_s[4])
    if "distribution" in kw:  # the slots drew different tasks, so the check above had something to tell apart
        assert len({tuple(o) for o in ov}) > 1
    vec.close()
    sync.close()


def test_rendering_and_animation(tmp_path):
    env = gym.make("StewartPD-v1", render_mode="rgb_array")
    assert env.metadata["render_fps"] > 0
    env.reset(seed=0)
    img0 = env.render()
    env.step(PAPER_ACTION)
    img1 = env.render()
    assert img0.dtype == np.uint8 and img0.ndim == 3 and img0.shape[2] == 3
    assert img0.shape == img1.shape and not np.array_equal(img0, img1)
    # weak gains with 200 kg no longer look like the paper's gains: the cost and payload are shown
    weak = StewartPDEnv(render_mode="rgb_array", payload=200.0)
    weak.reset(seed=0)
    weak.step(np.r_[-0.8 * np.ones(6), np.zeros(6)].astype(np.float32))
    lines = weak.unwrapped._frame_state()["lines"]
    assert any("payload 200 kg" in x for x in lines) and any(x.startswith("cost ") for x in lines)
    assert not np.array_equal(weak.render(), img1)
    from stewart_env.rendering import StewartRenderer, save_animation

    m = stewart_env.StewartModel.table1()
    r = StewartRenderer(m, force_limit=2000.0)
    push, pull = r.frame(m.home, np.full(6, 1500.0)), r.frame(m.home, np.full(6, -1500.0))
    red, blue = (push[..., 0].astype(int) - push[..., 2]).clip(0).sum(), (pull[..., 2].astype(int) - pull[..., 0]).clip(0).sum()
    assert red > (push[..., 2].astype(int) - push[..., 0]).clip(0).sum() and blue > (pull[..., 0].astype(int) - pull[..., 2]).clip(0).sum()
    tr = stewart_env.simulate(m, *PAPER_GAINS, stewart_env.missions.leg_step(m, 0.1), t_end=0.2, sample_dt=0.02)
    path = save_animation(m, tr, str(tmp_path / "step.gif"), max_frames=5, lines=["paper gains"])
    from PIL import Image

    with Image.open(path) as im:
        assert im.n_frames == 5
    assert not [f for f in os.listdir(tmp_path) if ".tmp." in f]
    sched = StewartGainScheduleEnv(render_mode="rgb_array")
    sched.reset(seed=0)
    sched.step(PAPER_ACTION)
    assert sched.render().shape == img0.shape


@pytest.mark.parametrize("cls", [StewartPDEnv, StewartGainScheduleEnv])
def test_ppo_runs_a_few_hundred_steps(cls):
    """SB3's PPO trains on the env: every reward it sees is a finite cost (<= 0), and the training
    moves the policy (its deterministic action for the task changes)."""
    from stable_baselines3 import PPO

    class Record(gym.Wrapper):
        rewards: list = []

        def step(self, action):
            out = self.env.step(action)
            Record.rewards.append(out[1])
            return out

    env = Record(cls() if cls is StewartPDEnv else cls(control_interval=0.05))
    model = PPO("MlpPolicy", env, n_steps=64, batch_size=32, n_epochs=2, seed=0, device="cpu", verbose=0)
    obs = env.reset(seed=0)[0]
    before, _ = model.predict(obs, deterministic=True)
    model.learn(total_timesteps=256)
    after, _ = model.predict(obs, deterministic=True)
    assert len(Record.rewards) >= 256 and np.all(np.isfinite(Record.rewards)) and max(Record.rewards) <= 0.0
    assert np.abs(after - before).max() > 1e-4


def test_async_vector_env_forks_after_a_rollout_in_the_parent():
    """GNU OpenMP cannot be used again in a forked child: with numba's default layer a fork after
    a parallel rollout in the parent killed the workers. The package selects the forksafe layer."""
    import subprocess
    import sys

    code = (
        "import numpy as np, gymnasium as gym, numba, stewart_env\n"
        "from stewart_env import StewartModel, missions, simulate_batch, PAPER_GAINS\n"
        "m = StewartModel.table1()\n"
        "simulate_batch(m, np.tile(PAPER_GAINS[0], (4, 1)), np.tile(PAPER_GAINS[1], (4, 1)), missions.leg_step(m, 0.1), t_end=0.05)\n"
        "for eid in ('StewartPD-v1', 'StewartGainSchedule-v1'):\n"
        "    v = gym.vector.AsyncVectorEnv([lambda: gym.make(eid)] * 2, context='fork')\n"
        "    v.reset(seed=0)\n"
        "    r = v.step(np.zeros((2, 12), np.float32))[1]\n"
        "    assert np.all(np.isfinite(r)), r\n"
        "    v.close()\n"
        "print('ok', numba.threading_layer())\n"
    )
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_THREADING_LAYER"}
    p = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300, env=env)
    assert p.returncode == 0 and "ok" in p.stdout, p.stderr[-2000:]


@pytest.mark.parametrize("mode", [AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP])
@pytest.mark.parametrize(
    "kw",
    [dict(horizon=0.3), dict(mission="circle", horizon=0.3, payload_range=(0.0, 100.0)),
     dict(preset="realistic", horizon=0.2, randomise={"platform_mass_scale": (0.8, 1.2), "force_limit": (3000.0, 6000.0)})],
)  # fmt: skip
def test_schedule_vector_entry_point_equals_sync(mode, kw):
    """One compiled call for every slot gives SyncVectorEnv's numbers to the last digit, over
    several episodes (resets included), with per-slot payloads, machines and sensor noise."""
    n = 3
    vec = gym.make_vec("StewartGainSchedule-v1", num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=mode, **kw)
    sync = gym.make_vec("StewartGainSchedule-v1", num_envs=n, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode}, **kw)
    assert type(vec.unwrapped).__name__ == "StewartGainScheduleVectorEnv"
    rng = np.random.default_rng(0)
    a0, b0 = vec.reset(seed=5), sync.reset(seed=5)
    np.testing.assert_array_equal(a0[0], b0[0])
    costs = 0
    for _ in range(75):
        act = rng.uniform(-1.1, 1.1, (n, 12)).astype(np.float32)
        rv, rs = vec.step(act), sync.step(act)
        for k in range(4):
            np.testing.assert_array_equal(rv[k], rs[k])
        assert_same(rv[4], rs[4])  # every info: keys in order, masks, dtypes, values, the final observations
        src = rs[4].get("final_info", rs[4])
        costs += int(src["_cost"].sum()) if "cost" in src else 0
    assert costs >= n  # every slot finished at least one episode


def test_schedule_vector_env_pickles_mid_episode():
    """The native schedule vector env pickled mid-episode (its batch's compiled view is rebuilt,
    and each slot's rollout looks at its batch row again) steps on exactly as the original, through
    the episode's end and the resets."""
    vec = gym.make_vec("StewartGainSchedule-v1", num_envs=3, vectorization_mode="vector_entry_point", horizon=0.1, autoreset_mode=AutoresetMode.SAME_STEP)
    venv = vec.unwrapped
    venv.reset(seed=2)
    rng = np.random.default_rng(3)
    for _ in range(4):
        venv.step(rng.uniform(-1, 1, (3, 12)).astype(np.float32))
    copy = pickle.loads(pickle.dumps(venv))
    for _ in range(12):  # the episode ends at step 10
        act = rng.uniform(-1, 1, (3, 12)).astype(np.float32)
        a, b = venv.step(act), copy.step(act)
        for k in range(4):
            np.testing.assert_array_equal(a[k], b[k])
        if "final_info" in a[4]:
            np.testing.assert_array_equal(a[4]["final_info"]["cost"], b[4]["final_info"]["cost"])
    assert copy._batch.rollout(0)._state.x.base is not None  # a view of the batch's row, not a copy
    vec.close()


def test_merge_infos_builds_what_gymnasium_builds():
    """The native vector envs' ``merge_infos`` (key by key) against gymnasium's own
    ``VectorEnv._add_info`` (slot by slot) on episode-end infos and resets as the envs make them,
    with keys some slots lack, ints then floats, None and strings, arrays, nested dicts,
    ``final_obs`` and a key that is a dict in one slot only: the same keys in the same order, the
    same masks, dtypes and values."""
    from stewart_env.envs.vector import merge_infos

    vec = gym.make_vec("StewartGainSchedule-v1", num_envs=4, vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.SAME_STEP)
    venv = vec.unwrapped

    def gym_merge(env_infos):
        out: dict = {}
        for i, info in enumerate(env_infos):
            for part in info if isinstance(info, tuple) else (info,):
                out = venv._add_info(out, part, i)
        return out

    def same(a, b):
        assert list(a) == list(b)
        for k in a:
            if isinstance(a[k], dict):
                same(a[k], b[k])
            else:
                assert a[k].dtype == b[k].dtype and a[k].shape == b[k].shape, k
                assert all(x is y or np.array_equal(x, y) for x, y in zip(a[k].ravel() if a[k].dtype != object else a[k], b[k].ravel() if b[k].dtype != object else b[k])), k

    end = {"kp": np.ones(6), "t": 0.5, "cost": 2, "failure": None, "objective": "horizon", "settled": True, "sources": {"a": 1.0}}
    infos = [
        ({"final_obs": np.zeros(3, np.float32), "final_info": end}, {"payload": 0.0, "sources": {"a": "x"}}),
        {"kp": np.full(6, 2.0), "t": 1, "action_clipped": False, "failure": None},
        ({"final_obs": np.ones(3, np.float32), "final_info": dict(end, cost=2.5, failure="stroke", extra=np.int64(3))}, {"payload": 7.5, "sources": {}}),
        {"kp": np.full(6, 3.0), "t": 0.25, "action_clipped": True, "failure": None, "note": "late"},
    ]
    same(merge_infos(venv, infos), gym_merge(infos))
    # every slot's info with the same keys (the infos of a step where all episodes end, zipped at
    # once): in the same order, in another order, with an int among floats and nested dicts
    uniform = [{"t": 0.5 * i, "cost": float(i), "failure": None if i else "stroke", "sources": {"a": i, "b": "x"}} for i in range(4)]
    uniform[2]["cost"] = 2
    reordered = [dict(reversed(list(u.items()))) if i == 1 else u for i, u in enumerate(uniform)]
    floats = [{"t": 0.5 * i, "cost": float(i)} if i != 1 else {"cost": 1.0, "t": 0.5} for i in range(4)]
    for case in (uniform, reordered, floats, [({"final_obs": np.zeros(2), "final_info": u}, {"payload": 0.0}) for u in uniform]):
        same(merge_infos(venv, case), gym_merge(case))
    mixed = [{"a": {"b": 1}}, {"a": 2.0}, {}, {}]  # gymnasium's own way for a key that is a dict in one slot only
    assert repr(merge_infos(venv, mixed)) == repr(gym_merge(mixed))
    vec.close()


def test_sb3_trains_on_the_native_schedule_vector_env():
    from stable_baselines3 import PPO

    from stewart_env.envs.sb3 import make_sb3_vec_env

    venv = make_sb3_vec_env("StewartGainSchedule-v1", n_envs=4, seed=0, control_interval=0.05)
    model = PPO("MlpPolicy", venv, n_steps=20, batch_size=40, n_epochs=1, seed=0, device="cpu", verbose=0)
    model.learn(total_timesteps=160)
    assert model.num_timesteps >= 160
    obs = venv.reset()
    ended = []
    for _ in range(25):  # episodes of 20 decisions end and restart inside
        obs, rew, done, infos = venv.step(np.zeros((4, 12), np.float32))
        assert np.all(np.isfinite(rew))
        ended += [info for d, info in zip(done, infos) if d]
    assert len(ended) == 4 and all("terminal_observation" in i and np.isfinite(i["cost"]) for i in ended)
    assert not any(i["TimeLimit.truncated"] is False for i in ended)  # the horizon, not a failure


@pytest.mark.parametrize(
    "kw", [dict(horizon=0.3), dict(payload_range=(0.0, 100.0), horizon=0.3), dict(distribution="train", horizon=0.3), dict(mission="circle", horizon=0.3)]
)
def test_schedule_env_reset_observation_equals_a_fresh_envs(kw):
    """An env keeps its start observation, task scales and start rollout from the last episode
    of the same set-up: over episodes whose payload or task is drawn anew, or whose first gains
    differ (a circle's hold start rests on them), each reset's observation and first step equal
    those of a new env reset with the same seed."""
    reused = StewartGainScheduleEnv(**kw)
    acts = [gains_to_action(*PAPER_GAINS), gains_to_action(PAPER_GAINS[0] * 0.5, PAPER_GAINS[1])]
    for j, seed in enumerate((3, 3, 3, 4, 5, 6, 6, 7)):
        act = acts[j % 2]
        fresh = StewartGainScheduleEnv(**kw)
        o1, i1 = reused.reset(seed=seed)
        o2, i2 = fresh.reset(seed=seed)
        np.testing.assert_array_equal(o1, o2)
        assert i1 == i2
        s1, s2 = reused.step(act), fresh.step(act)
        np.testing.assert_array_equal(s1[0], s2[0])
        assert s1[1] == s2[1]
