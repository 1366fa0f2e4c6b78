"""Bad input from a user gets a clear error naming the value: output paths, budgets, requirement
units, resumes of changed inputs and reset options (what a fault injector found)."""

from __future__ import annotations

import pytest

from agents import make_tuner
from agents.base import MAX_BUDGET


def test_a_profile_name_is_a_name_not_a_path(tmp_path):
    from evaluation.harness import load_profile
    from evaluation.profile import Profile

    for bad in ("../../escaped-board", "a/b", "", ".hidden", "x\\y"):
        with pytest.raises(ValueError, match="profile name must be a name"):
            Profile(name=bad, budget=10, seeds=[0], agents=["random"])
    p = tmp_path / "p.toml"
    p.write_text('name = "../../escaped-board"\nbudget = 10\nseeds = [0]\nagents = ["random"]\n')
    with pytest.raises(ValueError, match=r"got '\.\./\.\./escaped-board'"):
        load_profile(str(p))
    assert not (tmp_path.parent / "escaped-board").exists()


@pytest.mark.parametrize("cli", ["agents", "tune", "evaluation"])
def test_an_empty_out_and_an_absurd_budget_are_refused(cli, capsys):
    from agents.cli import main as agents_main
    from agents.tune import main as tune_main
    from evaluation.cli import main as eval_main

    run = {"agents": lambda extra: agents_main(["random", "--seed", "0", *extra]),
           "tune": lambda extra: tune_main(["table1", *extra]),
           "evaluation": lambda extra: eval_main(["--profile", "quick", *extra])}[cli]  # fmt: skip
    for extra, msg in ((["--out", "", "--budget", "10"], "--out must name a directory"),
                       (["--out", "x", "--budget", str(10 * MAX_BUDGET)], "--budget must be a whole number of episodes from 1 to 10,000,000"),
                       (["--out", "x", "--budget", "0"], "--budget must be a whole number")):  # fmt: skip
        with pytest.raises(SystemExit) as e:
            run(extra)
        assert e.value.code == 2 and msg in capsys.readouterr().err


def test_tuner_and_profile_budgets_have_a_documented_bound():
    from evaluation.profile import Profile

    for bad in (10**9, 1e30, 0, 3000.0, True):
        with pytest.raises(ValueError, match="budget must be a whole number of episodes from 1 to 10,000,000"):
            make_tuner("random").run(bad, seed=0)
        with pytest.raises(ValueError, match="budget must be a whole number"):
            Profile(name="x", budget=bad, seeds=[0], agents=["random"])
    with pytest.raises(ValueError, match=r"agent_config\.random\.budget"):
        Profile(name="x", budget=10, seeds=[0], agents=["random"], agent_config={"random": {"budget": 10**9}}).budget_of("random")


def test_resume_after_the_machine_file_was_edited_is_refused_naming_it(tmp_path, capsys):
    from importlib import resources

    from agents.tune import main as tune_main

    m = tmp_path / "lab.toml"
    text = resources.files("stewart_env").joinpath("machines", "table1.toml").read_text().replace('name = "table1"', 'name = "lab"')
    m.write_text(text)
    out = tmp_path / "out"
    assert tune_main([str(m), "--budget", "11", "--out", str(out), "--no-progress", "--no-figures"]) == 0
    m.write_text(text.replace("platform_mass = 194.71", "platform_mass = 250.0"))
    assert tune_main([str(m), "--budget", "22", "--out", str(out), "--no-progress", "--no-figures", "--resume"]) == 2
    err = capsys.readouterr().err
    assert f"machine file {m} changed since the checkpoint" in err
    m.write_text(text)  # put back: the run continues
    assert tune_main([str(m), "--budget", "22", "--out", str(out), "--no-progress", "--no-figures", "--resume"]) == 0


def test_reset_options_are_honoured_or_refused_by_name():
    import gymnasium as gym
    import numpy as np

    import stewart_env  # noqa: F401
    from stewart_env import PAPER_GAINS, gains_to_action

    a = gains_to_action(*PAPER_GAINS).astype(np.float32)
    for env_id in ("StewartPD-v1", "StewartGainSchedule-v1"):
        for bad, msg in (({"payload": -5}, "from 0 to the machine's max_payload 500, got -5"), ({"payload": "nan"}, "finite mass in kg, got 'nan'"),
                         ({"payload": float("nan")}, "finite mass"), ({"payload": 1e9}, "got 1000000000.0"), ({"payload": True}, "finite mass"),
                         ({"foo": 1}, r"unknown reset option\(s\) \['foo'\]"), ({"mission": "square"}, "mission must be"), ("x", "must be a dict")):  # fmt: skip
            with pytest.raises((ValueError, TypeError), match=msg):
                gym.make(env_id).reset(seed=0, options=bad)
    # honoured: the episode is the one an env built with that payload or mission gives, to the bit
    for opt, kw in (({"payload": 120.0}, {"payload": 120.0}), ({"mission": "circle"}, {"mission": "circle"})):
        env, ref = gym.make("StewartPD-v1"), gym.make("StewartPD-v1", **kw)
        o1, i1 = env.reset(seed=3, options=opt)
        o2, i2 = ref.reset(seed=3)
        np.testing.assert_array_equal(o1, o2)
        assert env.step(a)[4]["cost"] == ref.step(a)[4]["cost"]
        o3, _ = env.reset(seed=3)  # the next reset without options is the env's own task again
        np.testing.assert_array_equal(o3, gym.make("StewartPD-v1").reset(seed=3)[0])
    with pytest.raises(ValueError, match="draws its mission from distribution='train'"):
        gym.make("StewartPD-v1", distribution="train").reset(seed=0, options={"mission": "circle"})
    # the vector env passes them to every slot
    v = gym.make_vec("StewartPD-v1", num_envs=2, vectorization_mode="vector_entry_point")
    obs, info = v.reset(seed=0, options={"payload": 250.0})
    assert np.all(obs[:, 0] == np.float32(0.5)) and np.all(info["payload"] == 250.0)
