"""Bad input from a user gets a clear error naming the value: output paths, budgets, requirement
units, resumes of changed inputs and reset options (what a fault injector found)."""

from __future__ import annotations

import re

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

    assert MAX_BUDGET == 10_000_000  # docs: 10 million episodes (checked first: a larger bound would run the 1e9 below)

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
    fast = ["--no-progress", "--no-figures", "--no-certificate"]
    assert tune_main([str(m), "--budget", "11", "--out", str(out), *fast]) == 0
    m.write_text(text.replace("platform_mass = 194.71", "platform_mass = 250.0"))
    assert tune_main([str(m), "--budget", "22", "--out", str(out), *fast, "--resume"]) == 2
    err = capsys.readouterr().err
    assert f"machine file {m} changed since the checkpoint" in err
    m.write_text(text)  # put back: the run continues
    assert tune_main([str(m), "--budget", "22", "--out", str(out), *fast, "--resume"]) == 0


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


@pytest.mark.parametrize("table, msg", [
    ({"overshoot_max": 10}, r"overshoot_max must be a fraction in \(0, 1\].*a percentage\? give the fraction \(0.1 for 10 %\)"),
    ({"overshoot_max": 1.5}, r"overshoot_max must be a fraction in \(0, 1\] \(0.1 for 10 %\), got 1.5: a percentage"),
    ({"peak_force_fraction_max": 80}, r"a percentage\? give the fraction \(0.8 for 80 %\)"),
    ({"peak_force_fraction_max": 1.01}, r"peak_force_fraction_max must be a fraction in \(0, 1\]"),
    ({"phase_margin_min_deg": 0.5}, r"radians\? give degrees \(28.65 deg for 0.5 rad\)"),
    ({"phase_margin_min_deg": 3.1}, r"must be in \(3.142, 180\) deg"),
    ({"disk_margin_min": 2.5}, r"disk_margin_min must be in \(0, 2\]"),
    ({"settling_time_max": 200.0}, r"settling_time_max = 200 s is at or above the step's horizon 1 s.*milliseconds\? give seconds \(0.2 s\)"),
    ({"settling_time_max": 1.0}, r"settling_time_max = 1 s is at or above the step's horizon 1 s, where every leg counts as settled: it would pass trivially$"),
    ({"steady_state_error_max": 5.0}, r"steady_state_error_max = 5 m is at or above the legs' stroke span 0.95 m; millimetres\? give metres \(0.005 m\)"),
    ({"tracking_error_max": 0.95}, r"tracking_error_max = 0.95 m is at or above the legs' stroke span"),
    ({"overshoot_max": 0.1, "payloads": [0.0, 600.0]}, r"payloads holds 600 kg, above the machine's max_payload 500 kg"),
    ({"overshoot_max": 0.1, "poses": [[0.0, 0.0, 1000.0, 0.0, 0.0, 0.0]]}, r"poses\[0\] = .* outside the stroke 0.95 to 1.9 m .*millimetres\? poses are in m and rad"),
    ({"overshoot_max": 0.1, "poses": [[0.0, 0.0, 1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 3.0, 0.0, 0.0, 0.0]]}, r"poses\[1\] = .*not in the workspace$"),
    ({}, r"sets no requirement \(an empty table"),
    ({"payloads": [0.0]}, r"sets no requirement"),
])
def test_requirements_in_the_wrong_unit_or_out_of_the_machine_are_named(tmp_path, capsys, table, msg):
    """A machine file's [requirements] and a --requirements file alike: refused before any
    tuning, naming the file, the key and the likely mistake."""
    from stewart_env.files import dumps_toml
    from stewart_env.machine import Machine, load_machine

    from agents.tune import main as tune_main

    req = tmp_path / "req.toml"
    req.write_text(dumps_toml({"requirements": table}) if table else "[requirements]\n")
    assert tune_main(["table1", "--budget", "11", "--out", str(tmp_path / "o"), "--no-progress", "--requirements", str(req)]) == 2
    err = capsys.readouterr().err
    assert f"requirements file {req} [requirements]" in err and re.search(msg, err.strip().splitlines()[-1].removeprefix("error: ")), err
    assert not (tmp_path / "o").exists()  # refused before the tune started
    d = load_machine("table1").to_dict()
    d["requirements"] = table
    with pytest.raises(ValueError, match=msg):
        Machine.from_dict(d, where="machine file lab.toml")


def test_requirements_files_name_themselves_and_an_override_says_what_it_replaces(tmp_path, capsys):
    from agents.tune import main as tune_main

    bom = tmp_path / "bom.toml"
    bom.write_bytes(b"\xef\xbb\xbf[requirements]\novershoot_max = 0.1\n")
    assert tune_main(["table1", "--budget", "11", "--out", str(tmp_path / "o"), "--no-progress", "--requirements", str(bom)]) == 2
    assert f"requirements file {bom}: starts with a UTF-8 byte-order mark" in capsys.readouterr().err
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    assert tune_main(["table1", "--budget", "11", "--out", str(tmp_path / "o"), "--no-progress", "--requirements", str(empty)]) == 2
    assert f"requirements file {empty} sets no requirement" in capsys.readouterr().err
    # a machine file with requirements of its own: a --requirements file replaces them and says so
    from importlib import resources

    own = tmp_path / "lab.toml"
    shipped = resources.files("stewart_env").joinpath("machines", "table1.toml").read_text()
    own.write_text(shipped.split("\n[requirements]")[0] + "\n[requirements]\novershoot_max = 0.05\n")  # its own table instead of the defaults
    own = str(own)
    ok = tmp_path / "ok.toml"
    ok.write_text("[requirements]\novershoot_max = 0.9\n")
    tune_main([own, "--budget", "11", "--out", str(tmp_path / "p"), "--no-progress", "--no-figures", "--no-certificate", "--requirements", str(ok)])
    assert f"note: requirements file {ok} [requirements] replaces the machine file's own [requirements] (overshoot_max = 0.05)" in capsys.readouterr().err


def test_machine_draws_and_poses_the_simulator_cannot_take_are_refused_by_name():
    import gymnasium as gym

    import stewart_env  # noqa: F401
    from stewart_env.machine import Machine, load_machine

    with pytest.raises(ValueError, match=r"randomise\['force_limit'\] = \(1e-09, 1e-09\) draws force limits below the static leg load at home, 880.43 N"):
        gym.make("StewartPD-v1", randomise={"force_limit": (1e-9, 1e-9)})
    # the heaviest machine the ranges draw counts: 1000 N holds the nominal platform, not one 25 % heavier with 100 kg
    gym.make("StewartPD-v1", randomise={"force_limit": (1000.0, 5000.0)})
    with pytest.raises(ValueError, match=r"payload 100 kg, the heaviest masses"):
        gym.make("StewartPD-v1", randomise={"force_limit": (1000.0, 5000.0), "platform_mass_scale": (0.8, 1.25)}, payload_range=(0.0, 100.0))
    d = load_machine("table1").to_dict()
    d["machine"]["home"] = [0.0, 0.0, -1.0, 0.0, 0.0, 0.0]
    with pytest.raises(ValueError, match=r"machine file lab.toml \[machine\]: home pose z = -1 m is not above the base joints"):
        Machine.from_dict(d, where="machine file lab.toml")


def test_stewart_tune_names_its_machines_every_file_it_wrote_and_why_a_margin_is_missing(tmp_path, capsys, monkeypatch):
    import stewart_env.margins as margins_module
    from agents.tune import main as tune_main
    from stewart_env.machine import machine_names

    with pytest.raises(SystemExit):
        tune_main(["--help"])
    helptext = capsys.readouterr().out
    assert all(n in helptext for n in machine_names())

    real = margins_module.margins

    def no_disk(pr, kp, kd, **k):  # the certificate's refined disk margin fails; the other margins are measured
        if k.get("accurate"):
            raise RuntimeError("the disk margin's solve did not converge")
        return real(pr, kp, kd, **k)

    monkeypatch.setattr(margins_module, "margins", no_disk)
    out = tmp_path / "t"
    # the machine's default requirements include a disk margin that cannot be measured: not met (6)
    assert tune_main(["table1", "--budget", "11", "--out", str(out), "--no-progress"]) == 6
    cap = capsys.readouterr()
    assert "disk_margin_min against 0.3 (not measured" in cap.err
    said = cap.out.splitlines()[0]
    for f in ("gains.json", "gains.toml", "gains.yaml", "gains.m", "report.md", "certificate.json", "figures/step_response.png", "run/ ("):
        assert f in said, (f, said)
    n_files = sum(1 for p in out.rglob("*") if p.is_file() and "run" not in p.relative_to(out).parts)
    assert said.count(", ") + 1 >= n_files  # every file named
    rep = (out / "report.md").read_text()
    assert 'Disk margin "-": it could not be computed (RuntimeError: the disk margin\'s solve did not converge)' in rep


def test_requirements_inside_their_ranges_are_accepted():
    """The other side of each range: a value just inside it is taken as it is."""
    from stewart_env.machine import load_machine
    from stewart_env.requirements import Requirements

    r = Requirements(overshoot_max=1.0, peak_force_fraction_max=1.0, disk_margin_min=1.9, phase_margin_min_deg=170.0, gain_margin_min_db=99.0,
                     settling_time_max=0.99, steady_state_error_max=0.9, payloads=(0.0, 500.0), poses=((0.0, 0.0, 1.0, 0.0, 0.0, 0.0),))  # fmt: skip
    assert r.disk_margin_min == 1.9 and r.phase_margin_min_deg == 170.0
    assert r.check_for(load_machine("table1")) is r
    assert Requirements(phase_margin_min_deg=3.2).phase_margin_min_deg == 3.2  # just above pi: degrees
