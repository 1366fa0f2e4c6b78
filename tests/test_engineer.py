"""stewart-tune as an engineer's tool: [requirements], the workspace certificate, the exports."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

import stewart_env  # noqa: F401
from agents.tune import main as tune_main
from stewart_env.machine import Machine, MachineFileError

pytest.importorskip("control")
DATA = Path(__file__).parent / "data"
LAB = (DATA / "lab-hexapod.toml").read_text()

#: the parameters of ros2_controllers' pid_controller (pid_controller/src/pid_controller.yaml at
#: ros-controls/ros2_controllers commit d7fa79acc37789c6da240f62c325dfe2891252f2): name -> type
PID_TOP = {"dof_names": list, "reference_and_state_dof_names": list, "command_interface": str, "reference_and_state_interfaces": list,
           "use_external_measured_states": bool, "enable_feedforward": bool, "gains": dict}  # fmt: skip
PID_GAINS = {"p": float, "i": float, "d": float, "antiwindup": bool, "i_clamp_max": float, "i_clamp_min": float, "feedforward_gain": float,
             "angle_wraparound": bool, "save_i_term": bool}  # fmt: skip


def _lab(tmp_path, requirements: str, extra: str = "") -> str:
    p = tmp_path / "lab.toml"
    p.write_text(LAB + "\n[requirements]\n" + requirements + extra)
    return str(p)


def test_requirements_tables_are_validated_and_round_trip(tmp_path):
    m = Machine.from_file(_lab(tmp_path, "overshoot_max = 0.1\nphase_margin_min_deg = 45.0\npayloads = [0.0, 10.0]\n"))
    assert m.requirements.overshoot_max == 0.1 and m.requirements.payloads == (0.0, 10.0)
    m.to_file(tmp_path / "back.toml")
    assert Machine.from_file(tmp_path / "back.toml").requirements == m.requirements
    for bad, msg in [("overshot_max = 0.1\n", r"unknown key\(s\) \['overshot_max'\]"), ("phase_margin_min_deg = 200.0\n", r"phase_margin_min_deg must be in \(3.142, 180\) deg"),
                     ("payloads = [-1.0]\n", "payloads must be a non-empty list of masses"), ("poses = [[0.0, 0.0]]\n", "poses must be a non-empty list of poses")]:  # fmt: skip
        (tmp_path / "bad.toml").write_text(LAB + "\n[requirements]\n" + bad)
        with pytest.raises(MachineFileError, match=msg):
            Machine.from_file(tmp_path / "bad.toml")


def test_a_hand_written_machine_with_requirements_goes_through_stewart_tune_to_pass_fail(tmp_path, capsys):
    """The report has PASS or FAIL per requirement with the worst value and where it occurs over
    the poses and payloads, the margin table, the map and the Bode plot; a failed requirement
    exits 6 and says which and by how much; the exports load back with the same gains."""
    reqs = ("overshoot_max = 0.5\nphase_margin_min_deg = 89.0\npeak_force_fraction_max = 1.0\ngain_margin_min_db = 1.0\n"
            "payloads = [0.0, 20.0]\nposes = [[0.0, 0.0, 0.4, 0.0, 0.0, 0.0], [0.01, 0.0, 0.4, 0.0, 0.0, 0.0]]\n")  # fmt: skip
    path = _lab(tmp_path, reqs, '\n[controller]\njoint_names = ["a1", "a2", "a3", "a4", "a5", "a6"]\ncontrol_period = 0.00041\n')
    out = tmp_path / "out"
    code = tune_main([path, "--budget", "24", "--seed", "1", "--out", str(out), "--no-progress"])
    g = json.loads((out / "gains.json").read_text())
    checks = {c["key"]: c for c in g["requirements"]}
    assert checks["phase_margin_min_deg"]["pass"] is False  # 89 deg: no PD here has it
    assert code == 6 and "phase_margin_min_deg worst" in capsys.readouterr().err
    assert g["requirements_passed"] is False
    for c in checks.values():
        if c["limit"] is not None:
            assert c["pose_index"] in (0, 1) and c["payload"] in (0.0, 20.0)
    assert checks["phase_margin_min_deg"]["by"] == pytest.approx(checks["phase_margin_min_deg"]["worst"] - 89.0)
    cert = json.loads((out / "certificate.json").read_text())
    assert len(cert["points"]) == 4 and all(p["stable"] for p in cert["points"])
    report = (out / "report.md").read_text()
    assert "## Requirements over the workspace" in report and "**FAIL**" in report and "| PASS |" in report
    assert "## Stability margins over the workspace" in report and "figures/margin_map.png" in report and "figures/bode_worst_loop.png" in report
    assert (out / "figures" / "margin_map.png").stat().st_size > 5000 and (out / "figures" / "bode_worst_loop.png").stat().st_size > 5000
    assert "terms of the cost, not a settling time" in report
    # gains.yaml: a pid_controller parameter file of the documented schema, with the same gains
    y = yaml.safe_load((out / "gains.yaml").read_text())
    params = y["pid_controller"]["ros__parameters"]
    assert set(params) <= set(PID_TOP) and all(isinstance(params[k], PID_TOP[k]) for k in params)
    assert params["dof_names"] == ["a1", "a2", "a3", "a4", "a5", "a6"] and params["command_interface"] == "effort"
    assert params["reference_and_state_interfaces"] == ["position", "velocity"]
    assert set(params["gains"]) == set(params["dof_names"])
    for j, kp, kd in zip(params["dof_names"], g["kp"], g["kd"]):
        gj = params["gains"][j]
        assert set(gj) <= set(PID_GAINS) and all(isinstance(gj[k], PID_GAINS[k]) for k in gj)
        assert gj["p"] == kp and gj["d"] == kd and gj["i"] == 0.0
    text = (out / "gains.yaml").read_text()
    assert "force = Kp (L_ref - L) + Kd (dL_ref - dL)" in text and "N/m" in text and "2439.02" in text  # 1 / 0.00041 s
    # gains.m: the same numbers (repr), the machine and the actuator
    m = (out / "gains.m").read_text()
    kp_m = [float(x) for x in re.search(r"^Kp = \[([^\]]*)\];", m, re.M).group(1).split()]
    kd_m = [float(x) for x in re.search(r"^Kd = \[([^\]]*)\];", m, re.M).group(1).split()]
    assert kp_m == g["kp"] and kd_m == g["kd"]
    assert "force_limit = 900.0;" in m and "time_constant = 0.002;" in m and "control_period = 0.00041;" in m and "platform_mass = " in m
    # every exported file says the gains FAILED and names the worst requirement
    assert g["verdict"] == "FAILED" and g["worst_requirement"]["key"] == "phase_margin_min_deg"
    toml_text = (out / "gains.toml").read_text()
    assert 'requirements = "FAILED"' in toml_text and 'worst_requirement = "phase_margin_min_deg"' in toml_text
    for text_of in (toml_text, text, m):
        assert "Requirements: FAILED over the certificate's workspace grid; worst: phase_margin_min_deg" in text_of
    assert "requirements_verdict = 'FAILED';" in m
    assert "**Verdict: FAILED**; worst: phase\\_margin\\_min\\_deg" in report  # markdown-escaped
    # the worst loop: Ms, the least damped poles and the Nyquist plot
    ms = float(re.search(r"Ms = ([0-9.]+)", report).group(1))
    assert ms >= 1.0  # |S| -> 1 at high frequency, so its peak is at least 1
    assert "| frequency (rad/s) | frequency (Hz) | damping ratio |" in report and "all-legs gain margin (dB)" in report
    assert (out / "figures" / "nyquist_worst_loop.png").stat().st_size > 5000


def test_lenient_requirements_pass_and_exit_0(tmp_path):
    path = _lab(tmp_path, "overshoot_max = 1.0\ngain_margin_min_db = 0.5\npayloads = [0.0]\nposes = [[0.0, 0.0, 0.4, 0.0, 0.0, 0.0]]\n")
    out = tmp_path / "ok"
    assert tune_main([path, "--budget", "24", "--seed", "1", "--out", str(out), "--no-progress", "--no-figures"]) == 0
    g = json.loads((out / "gains.json").read_text())
    assert g["requirements_passed"] is True and {c["key"] for c in g["requirements"] if c["pass"]} == {"overshoot_max", "gain_margin_min_db"}
    assert np.isfinite(g["margins"]["gain_margin_min_db"]) and g["margins"]["stable_everywhere"] is True
    assert g["verdict"] == "PASSED" and g["worst_requirement"] is None
    assert 'requirements = "PASSED"' in (out / "gains.toml").read_text() and "Requirements: PASSED" in (out / "gains.yaml").read_text()


def test_a_requirements_file_on_the_command_line(tmp_path, capsys):
    (tmp_path / "req.toml").write_text("[requirements]\nsettling_time_max = 1e-6\npayloads = [0.0]\nposes = [[0.0, 0.0, 1.0, 0.0, 0.0, 0.0]]\n")
    out = tmp_path / "t"
    assert tune_main(["table1", "--budget", "11", "--out", str(out), "--no-progress", "--no-figures", "--requirements", str(tmp_path / "req.toml")]) == 6
    assert "settling_time_max worst" in capsys.readouterr().err
    (tmp_path / "bad.toml").write_text("[requirements]\nsettle = 1.0\n")
    assert tune_main(["table1", "--budget", "11", "--out", str(tmp_path / "u"), "--no-progress", "--requirements", str(tmp_path / "bad.toml")]) == 2
    assert re.search(r"requirements file .*bad\.toml \[requirements\]: unknown key\(s\) \['settle'\]", capsys.readouterr().err)


def test_tuning_subject_to_requirements_adds_their_penalty_and_resumes_only_with_them(tmp_path):
    """The penalised cost is the cost plus 10 x the relative violations at home (the episode's
    info keeps both); a checkpoint of a penalised run refuses a resume without the requirements."""
    from agents import run_agent
    from agents.certificate import RequirementPenalty
    from stewart_env.requirements import Requirements

    req = Requirements(overshoot_max=0.01, phase_margin_min_deg=60.0)
    pen = RequirementPenalty("table1", {"preset": "realistic"}, req)
    res = run_agent("cmaes", 22, 0, str(tmp_path / "r"), env_kwargs={"machine": "table1", "preset": "realistic"}, penalty=pen, progress=False)
    info = res["extra"]["best_info"]
    assert res["extra"]["best_seen_cost"] == pytest.approx(info["unpenalised_cost"] + info["requirement_penalty"], rel=1e-12)
    assert info["requirement_penalty"] >= 0 and info["cost"] == info["unpenalised_cost"]
    # the penalty itself: a heavily overshooting gain set is charged 10 x its relative excess
    v = pen(np.zeros((1, 12)), [{"overshoot": 0.03, "settling_time": 0.1, "steady_state_error": 0.0, "peak_force": 10.0, "kp": [1e5] * 6, "kd": [1e4] * 6}])
    assert v[0] >= 10 * (0.03 - 0.01) / 0.01
    with pytest.raises(ValueError, match="requirements: checkpoint"):
        run_agent("cmaes", 44, 0, str(tmp_path / "r"), resume=True, env_kwargs={"machine": "table1", "preset": "realistic"}, progress=False)
