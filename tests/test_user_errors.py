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
