"""The realistic board certifies every run's delivered gains (evaluation.certification): margins,
PASS/FAIL, the feasible share, the constrained headline beside the unconstrained one."""

import csv
import json
import os

import numpy as np
import pytest

from evaluation.certification import FAILURE_NAME, certify_run, constrained_cost
from evaluation.jobs import run_profile
from evaluation.profile import Profile
from evaluation.scoring import _rescore_if_needed


@pytest.fixture(scope="module")
def cert_board(tmp_path_factory):
    out = tmp_path_factory.mktemp("cert")
    prof = Profile(name="cert", budget=10, seeds=[0], agents=["random"], fixed=["paper", "model"], reference="model", suite="realistic",
                   train_env={"preset": "realistic"}, workers=1, bootstrap_reps=100, agent_config={"random": {"batch": 10}})  # fmt: skip
    return run_profile(prof, str(out), progress=False, figures=False), out


def _entry(board, name):
    return next(e for e in board["entries"] if e["entry"] == name)


def test_every_run_is_certified_and_the_headline_is_constrained(cert_board):
    board, out = cert_board
    con = board["protocol"]["constraint"]
    assert set(con["requirements"]) == {"gain_margin_min_db", "phase_margin_min_deg", "uniform_gain_margin_min_db", "disk_margin_min"}
    paper, model = _entry(board, "paper"), _entry(board, "model")
    # the paper's gains (PM about 6 deg) fail; the loop-shaping reference passes by construction
    assert paper["feasible_share"] == 0.0 and model["feasible_share"] == 1.0
    # a passing run scores as it is: its two columns are the same numbers
    assert model["heldout_normalised"] == model["heldout_normalised_unconstrained"]
    # a failing run scores, on every mission, the failure cost at t = 0 divided by the reference's cost
    ref = {m["name"]: m["reference_cost"] for m in board["missions"]}
    kws = {m["name"]: m["env_kwargs"] for m in board["missions"]}
    rows = [r for r in board["runs"] if r["entry"] == "paper"]
    for r in rows:
        assert r["passes"] is False and r["worst_requirement"] in con["requirements"]
        want = constrained_cost({"preset": "realistic"}, kws[r["mission"]]) / ref[r["mission"]]
        assert r["constrained_normalised_cost"] == pytest.approx(want, rel=1e-12)
        assert r["constrained_normalised_cost"] > r["normalised_cost"]
    assert paper["heldout_normalised"]["iqm"]["value"] > paper["heldout_normalised_unconstrained"]["iqm"]["value"]
    # the ranking is by the constrained headline
    vals = [e["heldout_normalised"]["iqm"]["value"] for e in board["entries"]]
    assert vals == sorted(vals)


def test_board_margins_agree_with_the_linear_module(cert_board):
    """The certified margins of the paper's gains against stewart_env.linear (python-control's
    margins of the closed loop; the worst over the requirement payloads) within 1 %."""
    from stewart_env.envs.task import TaskConfig
    from stewart_env.linear import closed_loop, loop_margins
    from stewart_env.simulator import hold_equilibrium

    board, _ = cert_board
    row = next(r for r in board["runs"] if r["entry"] == "paper")
    task = TaskConfig.build(preset="realistic")
    m0 = task.machine_spec.model
    kp, kd = np.array(row["kp"]), np.array(row["kd"])
    gm, pm = [], []
    for p in (0.0, 0.5 * task.machine_spec.task.max_payload, task.machine_spec.task.max_payload):
        model = m0.replace(payload=p)
        q = hold_equilibrium(model, kp, model.home)
        lm = loop_margins(closed_loop(model, kp, kd, q, actuator=task.actuator, sensor=task.sensor, control_period=task.control_period))
        gm.append(min(m["gain_margin_db"] for m in lm))
        pm.append(min(m["phase_margin_deg"] for m in lm))
    assert row["gain_margin_min_db"] == pytest.approx(min(gm), rel=0.01)
    assert row["phase_margin_min_deg"] == pytest.approx(min(pm), rel=0.01)


def test_outputs_carry_the_certificate(cert_board):
    board, out = cert_board
    md = (out / "leaderboard.md").read_text()
    assert "held-out IQM (constrained) | feasible | held-out IQM (unconstrained)" in md
    assert "## Certification: the delivered gains' margins" in md
    rows = list(csv.DictReader((out / "leaderboard.csv").open()))
    assert {"passes", "gain_margin_min_db", "disk_margin", "saturation_share", "constrained_normalised_cost"} <= set(rows[0])
    js = json.loads((out / "leaderboard.json").read_text())
    assert all(e["feasible_share"] is not None and e["certified"]["disk_margin"] is not None for e in js["entries"])
    # the saturation share: the paper's gains (Kp up to 4.4e5 N/m on a 0.1 m step) saturate the 4.4 kN actuator
    sat = next(r for r in js["runs"] if r["entry"] == "paper")["saturation_share"]
    assert 0.0 < sat < 1.0


def test_an_old_run_is_certified_when_reused(cert_board):
    board, out = cert_board
    d = os.path.join(out, "runs", "cert", "paper", "seed-0")
    path = os.path.join(d, "scores.json")
    with open(path) as f:
        sc = json.load(f)
    want = sc.pop("certificate")
    with open(path, "w") as f:
        json.dump(sc, f)
    _rescore_if_needed(d, "realistic")
    with open(path) as f:
        got = json.load(f)["certificate"]
    assert got == json.loads(json.dumps(want))
    with open(os.path.join(d, "result.json")) as f:
        assert certify_run(json.load(f), d)["pass"] is False


def test_a_board_without_requirements_has_no_certificate(tmp_path):
    from evaluation.certification import certification_task

    assert certification_task({}) is None  # the paper track
    assert certification_task({"preset": "realistic", "requirements": False}) is None
    assert FAILURE_NAME
