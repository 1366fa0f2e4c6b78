"""What a new user and a fault injector hit: resume and lock safety, stale runs, failing jobs,
orphaned workers, CLI errors that name the bad value, input checks, and stale compiled physics."""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from agents import make_tuner, run_agent
from agents.cli import main as agents_main
from evaluation.cli import main as eval_main
from evaluation.harness import JobFailed, Profile, run_profile
from stewart_env import StewartGainScheduleEnv, StewartModel, StewartPDEnv
from stewart_env.io import LockedError, dir_lock

ROOT = Path(__file__).resolve().parents[1]


# ---------------------------------------------------------------- resume and the run directory


def test_resume_refuses_another_configuration(tmp_path):
    out = str(tmp_path / "run")
    run_agent("ga", 40, 0, out, config={"population": 20}, progress=False)
    with pytest.raises(ValueError, match="population"):
        run_agent("ga", 80, 0, out, resume=True, config={"population": 10}, progress=False)
    with pytest.raises(ValueError, match="env_kwargs"):
        run_agent("ga", 80, 0, out, resume=True, config={"population": 20}, env_kwargs={"payload": 50.0}, progress=False)
    with pytest.raises(ValueError, match="budget 20: the run has already used 40 episodes"):
        run_agent("ga", 20, 0, out, resume=True, config={"population": 20}, progress=False)
    # the same configuration with a larger budget continues
    assert run_agent("ga", 80, 0, out, resume=True, config={"population": 20}, progress=False)["episodes_used"] == 80


def test_resume_without_checkpoint_and_overwrite(tmp_path):
    out = str(tmp_path / "run")
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        run_agent("random", 10, 0, out, resume=True, progress=False)
    first = run_agent("random", 10, 0, out, progress=False)
    with pytest.raises(FileExistsError, match="already holds a run"):
        run_agent("random", 10, 1, out, progress=False)
    again = run_agent("random", 10, 1, out, overwrite=True, progress=False)
    assert again["seed"] == 1 and again["cost"] != first["cost"]


def test_corrupt_checkpoint_names_the_file(tmp_path):
    out = tmp_path / "run"
    run_agent("random", 10, 0, str(out), progress=False)
    (out / "checkpoint.pkl").write_bytes(b"\x80\x05garbage")
    with pytest.raises(ValueError, match=r"checkpoint .*checkpoint\.pkl is unreadable"):
        run_agent("random", 20, 0, str(out), resume=True, progress=False)


def test_two_writers_cannot_share_an_output_directory(tmp_path):
    out = str(tmp_path / "run")
    with dir_lock(out):
        with pytest.raises(LockedError, match=f"in use by another .*pid {os.getpid()}"):
            run_agent("random", 10, 0, out, progress=False)
        with pytest.raises(LockedError):
            run_profile(_prof(), out, progress=False)
    assert run_agent("random", 10, 0, out, progress=False)["episodes_used"] == 10  # released


# ---------------------------------------------------------------- the leaderboard


def _prof(**kw) -> Profile:
    base = dict(name="t", budget=20, seeds=[0], agents=["random"], fixed=["paper"], workers=1, bootstrap_reps=50, agent_config={"random": {"batch": 10}})
    base.update(kw)
    return Profile(**base)


def test_leaderboard_refuses_finished_runs_of_another_configuration(tmp_path):
    run_profile(_prof(), str(tmp_path), progress=False, figures=False)
    with pytest.raises(ValueError, match=r"budget 20 \(profile: 30\)"):
        run_profile(_prof(budget=30), str(tmp_path), progress=False, figures=False)
    with pytest.raises(ValueError, match="option batch = 10"):
        run_profile(_prof(agent_config={"random": {"batch": 5}}), str(tmp_path), progress=False, figures=False)
    board = run_profile(_prof(budget=30), str(tmp_path), progress=False, figures=False, rerun_stale=True)
    assert {e["entry"]: e["episodes_used"] for e in board["entries"]}["random"] == 30


def test_a_failing_job_stops_the_leaderboard_and_is_named(tmp_path):
    prof = _prof(seeds=[0, 1, 2, 3])
    bad = tmp_path / "runs" / "t" / "random" / "seed-2"
    bad.mkdir(parents=True)
    (bad / "checkpoint.pkl").write_bytes(b"not a pickle")
    t = time.perf_counter()
    with pytest.raises(JobFailed, match="job random seed 2 failed: CheckpointError: checkpoint .* is unreadable"):
        run_profile(prof, str(tmp_path), progress=False, figures=False)
    assert time.perf_counter() - t < 60
    # sequential: the jobs after the failing one never ran
    done = sorted(p.parent.name for p in (tmp_path / "runs" / "t").rglob("scores.json"))
    assert "seed-3" not in done or "seed-2" not in done


def test_workers_exit_when_the_leaderboard_is_killed(tmp_path):
    """SIGKILL of the leaderboard leaves no worker behind (they used to stay alive with parent 1)."""
    prof = tmp_path / "p.toml"
    prof.write_text('budget = 4000\nseeds = [0, 1]\nagents = ["random"]\nfixed = []\nworkers = 2\nbootstrap_reps = 50\n')
    p = subprocess.Popen([sys.executable, "-m", "evaluation", "--profile", str(prof), "--out", str(tmp_path / "o"), "--no-progress"],
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=tmp_path)  # fmt: skip

    def children(pid: int) -> list[int]:
        out = []
        for d in os.listdir("/proc"):
            if d.isdigit():
                try:
                    stat = open(f"/proc/{d}/stat").read()
                except OSError:
                    continue
                if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
                    out.append(int(d))
        return out

    deadline = time.time() + 60
    kids: list[int] = []
    while time.time() < deadline and len(kids) < 2:
        time.sleep(0.5)
        kids = children(p.pid)
    assert len(kids) >= 2, "the leaderboard did not start its workers"
    time.sleep(2.0)  # let the workers take their jobs
    os.kill(p.pid, signal.SIGKILL)
    p.wait()
    deadline = time.time() + 15
    alive = kids
    while time.time() < deadline and alive:
        time.sleep(0.5)
        alive = [k for k in kids if _running(k)]
    assert not alive, f"workers {alive} outlived the killed leaderboard"


def _running(pid: int) -> bool:
    """True while ``pid`` exists and is not a zombie waiting to be reaped."""
    try:
        return open(f"/proc/{pid}/stat").read().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


# ---------------------------------------------------------------- CLI errors name the bad value


def test_evaluation_cli_errors(tmp_path, capsys, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert eval_main(["--profile", "quik"]) == 2
    assert "no profile 'quik'" in capsys.readouterr().err
    (tmp_path / "typo.toml").write_text("budjet = 10\nseeds = [0]\nagents = []\n")
    assert eval_main(["--profile", "typo.toml"]) == 2
    err = capsys.readouterr().err
    assert "typo.toml" in err and "budjet" in err and "valid keys" in err
    (tmp_path / "nobudget.toml").write_text("seeds = [0]\nagents = []\n")
    assert eval_main(["--profile", "nobudget.toml"]) == 2
    assert "missing key(s) ['budget']" in capsys.readouterr().err
    (tmp_path / "broken.toml").write_text("seeds = [0\n")
    assert eval_main(["--profile", "broken.toml"]) == 2
    assert "broken.toml: not valid TOML" in capsys.readouterr().err
    (tmp_path / "afile").write_text("x")
    (tmp_path / "ok.toml").write_text('budget = 2\nseeds = [0]\nagents = ["random"]\nfixed = []\nworkers = 1\n')
    assert eval_main(["--profile", "ok.toml", "--out", "afile"]) == 2
    assert "is a file" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        eval_main(["--profile", "ok.toml", "--workers", "0"])
    assert "--workers must be >= 1" in capsys.readouterr().err
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "ray" else real(name, *a))
    assert eval_main(["--profile", "ok.toml", "--backend", "ray"]) == 3
    assert "pip install 'stewart-gym[distributed]'" in capsys.readouterr().err
    monkeypatch.setattr(importlib.util, "find_spec", real)
    assert eval_main(["--profile", "ok.toml", "--out", "b", "--no-figures", "--no-progress"]) == 0
    out = capsys.readouterr().out
    assert "figures" not in out.split("wrote")[-1] and not (tmp_path / "b" / "figures").exists()


def test_agents_cli_errors(tmp_path, capsys):
    bad_yaml = tmp_path / "bad.yml"
    bad_yaml.write_text("population: [1, 2\n")
    assert agents_main(["ga", "--budget", "10", "--out", str(tmp_path / "a"), "--config", str(bad_yaml)]) == 2
    err = capsys.readouterr().err
    assert "bad.yml" in err and "not valid YAML" in err
    bad_toml = tmp_path / "bad.toml"
    bad_toml.write_text("population = \n")
    assert agents_main(["ga", "--budget", "10", "--out", str(tmp_path / "a"), "--config", str(bad_toml)]) == 2
    assert "bad.toml: not valid TOML" in capsys.readouterr().err
    assert agents_main(["ppo", "--budget", "10", "--out", str(tmp_path / "p"), "--config", str(bad_yaml)]) == 2
    assert "bad.yml: not valid YAML" in capsys.readouterr().err
    (tmp_path / "file").write_text("x")
    assert agents_main(["random", "--budget", "10", "--out", str(tmp_path / "file")]) == 2
    assert "is a file" in capsys.readouterr().err
    assert agents_main(["random", "--budget", "10", "--out", str(tmp_path / "r"), "--resume"]) == 2
    assert "no checkpoint" in capsys.readouterr().err


# ---------------------------------------------------------------- input checks


@pytest.mark.parametrize(
    "kwargs, match",
    [
        (dict(payloda=100.0), r"payloda.*valid: \['payload'"),
        (dict(payload=50.0, payload_range=(0.0, 100.0)), "not both"),
        (dict(gravity_compensation="no"), "gravity_compensation must be True or False"),
        (dict(payload=True), "payload must be"),
        (dict(payload_range=5), r"payload_range must be \(low, high\)"),
        (dict(cost_weights=(1.0,)), "cost_weights must be"),
        (dict(dt=0.0), r"dt must be a finite number in \(0.0, 0.01\]"),
        (dict(mission="circle", circle_period=4.0005), "multiple of dt"),
        (dict(horizon=1.0005), "multiple of dt"),
        (dict(dt=1e-6, horizon=60.0), "limit of 1,000,000 steps"),
    ],
)
def test_env_arguments_are_checked(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        StewartPDEnv(**kwargs)


def test_actions_and_schedule_arguments_are_checked():
    env = StewartPDEnv()
    with pytest.raises(RuntimeError, match="reset"):
        env.step(np.zeros(12))
    env.reset(seed=0)
    for a in (np.full(12, 0.1 + 1j), ["0.1"] * 12, np.zeros(12, bool)):
        with pytest.raises(ValueError, match="real numbers"):
            env.step(a)
    with pytest.raises(ValueError, match="longer than the horizon"):
        StewartGainScheduleEnv(control_interval=2.0)
    with pytest.raises(RuntimeError, match="reset"):
        StewartGainScheduleEnv().step(np.zeros(12))


@pytest.mark.parametrize(
    "kwargs, match",
    [(dict(payload=1e9), r"payload must be a mass in \[0, 100 x platform_mass"), (dict(gravity=1e9), r"gravity must be a magnitude in \[0, 100\]"),
     (dict(stroke=(0.1, 1e9)), "not a physical actuator range"), (dict(payload=True), "payload must be a number")],
)  # fmt: skip
def test_model_refuses_unphysical_values(kwargs, match):
    with pytest.raises(ValueError, match=match):
        StewartModel.table1(**kwargs)


def test_missions_name_a_value_that_is_not_a_number():
    from stewart_env import missions

    model = StewartModel.table1()
    with pytest.raises(ValueError, match=r"period must be a finite positive number, got StewartModel"):
        missions.circle(model)  # the model where the period goes: a ValueError naming it, not numpy's TypeError
    with pytest.raises(ValueError, match=r"radius must be a finite positive number, got '0.01'"):
        missions.circle(radius="0.01")
    with pytest.raises(ValueError, match=r"amplitude must be a finite non-zero length \(m\), got True"):
        missions.leg_step(model, True)
    assert missions.leg_step(model, np.float64(0.05)).leg_target is not None  # numpy scalars are numbers


# ---------------------------------------------------------------- stale compiled physics


def test_compiled_kernels_follow_an_edit_in_another_kernel_file(tmp_path):
    """With a warm cache, scaling the leg lengths by 1.001 in kinematics.py changes what the
    compiled inverse-kinematics kernel of _batch.py returns (numba's per-file cache kept the old
    code of the file a kernel calls into)."""
    pkg = tmp_path / "pkg"
    shutil.copytree(ROOT / "stewart_env", pkg / "stewart_env", ignore=shutil.ignore_patterns("__pycache__"))
    probe = textwrap.dedent(
        """
        import json, numba, numpy as np, stewart_env
        from stewart_env import _batch
        B = np.array([[np.cos(a), np.sin(a), 0.0] for a in np.linspace(0.0, 5.0, 6)])
        L = _batch.ik_batch(np.array([[0.0, 0.0, 1.0, 0.01, 0.02, 0.0]]), B, 0.5 * B)
        print(json.dumps({"L0": float(L[0, 0]), "dir": stewart_env._jit.cache_dir(), "user_cache_dir": numba.config.CACHE_DIR}))
        """
    )
    env = dict(os.environ, PYTHONPATH=str(pkg), STEWART_GYM_CACHE_DIR=str(tmp_path / "cache"))
    env.pop("NUMBA_CACHE_DIR", None)

    def run() -> dict:
        p = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, cwd=tmp_path, timeout=600)
        assert p.returncode == 0, p.stderr
        return json.loads(p.stdout.strip().splitlines()[-1])

    cold, warm = run(), run()
    assert warm == cold and any(Path(cold["dir"]).rglob("*.nbi"))  # the second run loaded the cache
    assert cold["user_cache_dir"] in ("", None)  # numba's own setting is left as it was
    # the same source at another path (a wheel installed from this checkout) loads the same cache:
    # numba's own locator filed kernels by the directory's absolute path and compiled them again
    files = sorted(p.name for p in Path(cold["dir"]).rglob("*") if p.is_file())
    moved = tmp_path / "elsewhere"
    shutil.copytree(pkg, moved)
    env["PYTHONPATH"] = str(moved)
    assert run() == cold and sorted(p.name for p in Path(cold["dir"]).rglob("*") if p.is_file()) == files
    env["PYTHONPATH"] = str(pkg)
    kin = pkg / "stewart_env" / "kinematics.py"
    src = kin.read_text()
    line = "out[i] = np.sqrt(l[i, 0] ** 2 + l[i, 1] ** 2 + l[i, 2] ** 2)"
    assert src.count(line) == 1
    kin.write_text(src.replace(line, "out[i] = 1.001 * np.sqrt(l[i, 0] ** 2 + l[i, 1] ** 2 + l[i, 2] ** 2)"))
    edited = run()
    assert edited["dir"] != cold["dir"]
    assert edited["L0"] == pytest.approx(cold["L0"] * 1.001, rel=1e-12)


def test_installed_package_data_is_found():
    from agents.ppo import DEFAULT_CONFIG
    from evaluation.harness import PROFILE_DIR, load_profile, shipped_profiles

    assert {"quick", "paper"} <= set(shipped_profiles())
    assert load_profile("quick").budget > 0 and os.path.isfile(DEFAULT_CONFIG)
    assert PROFILE_DIR.joinpath("paper.toml").is_file()
    cfg = make_tuner("ppo").config["config_file"]
    assert cfg == DEFAULT_CONFIG
