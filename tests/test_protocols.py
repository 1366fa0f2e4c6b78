"""The two training protocols of the realistic track: ``single`` (one training step) and ``multi``
(a training distribution of missions, payloads and machines, drawn per episode)."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import stewart_env  # noqa: F401
from agents.evaluator import episode_seed_base
from evaluation.harness import load_profile
from evaluation.suite import RANDOMISED_MACHINE, REALISTIC_SUITE

KW = {"preset": "realistic", "distribution": "train", "randomise": {"platform_mass_scale": (0.8, 1.25), "force_limit": (3300.0, 5500.0)}}


def _episode(env, seed, action=np.zeros(12, np.float32)):
    env.reset(seed=seed)
    total, done = 0.0, False
    while not done:
        _, r, term, trunc, info = env.step(action)
        total += r
        done = term or trunc
    return total, info, env.unwrapped.task


def test_each_episode_draws_its_own_task_the_same_for_the_same_seed():
    env = gym.make("StewartPD-v1", **KW)
    tasks = [_episode(env, s)[2] for s in range(40)]
    kinds = {(t.mission, t.step_direction is not None, t.gravity_compensation) for t in tasks}
    assert {("step", False, False), ("step", True, False), ("pose_step", False, False)} <= kinds and any(t.gravity_compensation for t in tasks)
    amps = [abs(t.step_amplitude) for t in tasks if t.mission == "step"]
    assert 0.03 <= min(amps) and max(amps) <= 0.1 and len(set(amps)) == len(amps)
    assert any(t.step_amplitude < 0 for t in tasks if t.mission == "step")
    assert all(t.payload_range is None or 0 <= t.payload_range[1] <= 0.4 * 500.0 for t in tasks)
    again = [_episode(env, s)[2] for s in range(5)]
    assert [(t.mission, t.step_amplitude, t.step_target) for t in again] == [(t.mission, t.step_amplitude, t.step_target) for t in tasks[:5]]


def test_both_envs_and_the_vector_forms_give_the_same_numbers_under_the_distribution():
    """A constant action: the gain-schedule episode's rewards add up to minus the StewartPD
    cost of the same drawn task; the vector entry points (a sync fallback for distributions)
    equal the single envs."""
    pd, gs = gym.make("StewartPD-v1", **KW), gym.make("StewartGainSchedule-v1", **KW)
    a = np.full(12, 0.3, np.float32)
    for s in range(8):
        r_pd, info, t = _episode(pd, s, a)
        r_gs, info_gs, t2 = _episode(gs, s, a)
        assert (t.mission, t.step_amplitude, t.step_target) == (t2.mission, t2.step_amplitude, t2.step_target)
        assert r_gs == pytest.approx(r_pd, rel=1e-9) and info_gs["cost"] == pytest.approx(info["cost"], rel=1e-9)
    for env_id in ("StewartPD-v1", "StewartGainSchedule-v1"):
        v = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", **KW)
        v.reset(seed=10)
        _, r, *_ = v.step(np.tile(a, (3, 1)))
        single = gym.make(env_id, **KW)
        for i in range(3):
            single.reset(seed=10 + i)
            assert single.step(a)[1] == pytest.approx(r[i], rel=1e-12)


def test_a_distribution_refuses_the_arguments_it_draws():
    with pytest.raises(ValueError, match=r"do not also give \['mission'\]"):
        gym.make("StewartPD-v1", distribution="train", mission="circle")
    with pytest.raises(ValueError, match=r"do not also give \['step_amplitude'\]"):
        gym.make("StewartPD-v1", distribution="train", step_amplitude=0.05)
    with pytest.raises(ValueError, match="distribution must be one of"):
        gym.make("StewartPD-v1", distribution="everything")


def test_training_draws_are_seeded_apart_from_the_held_out_ones():
    """Held-out mission j resets with seed j (0..19); no training episode of the board's seeds
    resets with one of those seeds, so no randomised machine or payload is scored on a draw a
    run trained on. The multi profile's machine variation is the suite's."""
    held = set(range(len(REALISTIC_SUITE)))
    for seed in range(10):
        base = episode_seed_base(seed)
        assert not (set(range(base, base + 3000)) & held)
    prof = load_profile("realistic-multi")
    assert prof.train_env["distribution"] == "train" and prof.budget == 3000 and len(prof.seeds) == 10
    assert {k: tuple(v) for k, v in prof.train_env["randomise"].items()} == RANDOMISED_MACHINE
    assert set(prof.agents) == set(load_profile("realistic").agents)


@pytest.mark.parametrize("agent, cfg, kw", [
    ("ppo", {"overrides": {"n_envs": 2, "n_steps": 4, "batch_size": 8, "n_epochs": 1}}, {}),
    ("ppo-schedule", {"overrides": {"n_envs": 2, "n_steps": 20, "batch_size": 20, "n_epochs": 1}}, {"horizon": 0.1}),
    ("sac", {"overrides": {"n_envs": 2, "learning_starts": 10, "batch_size": 16, "buffer_size": 1000}, "episodes_per_iteration": 2}, {"horizon": 0.1}),
    ("ars", {}, {}), ("cmaes-schedule", {}, {"horizon": 0.1}), ("cmaes", {}, {}),
])
def test_learners_train_on_reset_seeds_apart_from_the_held_out_ones(monkeypatch, agent, cfg, kw):
    """The seeds every training episode actually resets with (recorded in the environments
    themselves, whoever drives them: the evaluator, SB3's vector env, a learner's own env) avoid
    the held-out missions' seeds 0 to 19, for the board's run seeds 0 to 9."""
    from agents import make_tuner
    from stewart_env.envs.base import StewartTaskEnv

    seen: list = []
    orig = StewartTaskEnv._reset_task

    def record(self, seed, *rest):
        seen.append(seed)
        return orig(self, seed, *rest)

    monkeypatch.setattr(StewartTaskEnv, "_reset_task", record)
    held = set(range(len(REALISTIC_SUITE)))
    for seed in (0, 9):
        seen.clear()
        make_tuner(agent, cfg).run(12, seed=seed, env_kwargs=kw)
        seeded = [s for s in seen if s is not None]
        assert seeded, "no seeded reset was seen"
        assert not set(seeded) & held, sorted(set(seeded) & held)


def test_a_draw_the_machine_cannot_do_is_drawn_again():
    """On table1-literal (home near a singularity) some leg-subset steps have no forward-kinematics
    solution; the episode draws again (the fuzzer found the reset raising): every reset works."""
    env = gym.make("StewartGainSchedule-v1", geometry="table1-literal", preset="realistic", distribution="train")
    for s in range(60):
        env.reset(seed=s)
        assert np.isfinite(env.step(np.zeros(12, np.float32))[1])
