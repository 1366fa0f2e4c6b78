"""Controller exports of ``stewart-tune``: a ros2_control parameter file and a MATLAB script.

* :func:`ros2_pid_yaml`: the parameters of ros2_controllers' ``pid_controller`` (the schema of
  ``pid_controller/src/pid_controller.yaml`` in ros-controls/ros2_controllers at commit
  ``d7fa79acc37789c6da240f62c325dfe2891252f2``): ``dof_names``, ``command_interface``
  (``effort``: the actuator force), ``reference_and_state_interfaces`` (``position`` and
  ``velocity``: the leg length and its rate, the second the derivative of the first, so that the
  controller's derivative term acts on the rate error) and ``gains.<dof>.p / i / d`` (and the
  schema's other gain fields, at the values that make it a PD: no integral, no feed-forward).
  The controller computes ``u = p e + d de/dt`` with ``e = reference - state``: eq. 15.
* :func:`matlab_script`: Kp, Kd, the machine's parameters, the actuator and the sensor as
  MATLAB variables, for Simulink or Control System Toolbox.

Both say the units and the sign convention: ``force = Kp (L_ref - L) + Kd (dL_ref - dL)``, in N,
with lengths in m (leg i from base joint i to platform joint i, positive when it extends).
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["ROS2_PID_SCHEMA_COMMIT", "ros2_pid_parameters", "ros2_pid_yaml", "matlab_script", "matlab_string", "SIGN_CONVENTION", "verdict_lines"]

ROS2_PID_SCHEMA_COMMIT = "d7fa79acc37789c6da240f62c325dfe2891252f2"
SIGN_CONVENTION = "force = Kp (L_ref - L) + Kd (dL_ref - dL): force in N (positive extends the leg), L the length of leg i (m) from base joint i to platform joint i"


def ros2_pid_parameters(gains: dict, joints: list[str] | None = None, node: str = "pid_controller") -> dict:
    """The ``{node: {"ros__parameters": {...}}}`` mapping of a ``pid_controller`` for ``gains``
    (a ``gains.json`` dict), joints ``leg1`` ... ``leg6`` unless ``joints`` names them."""
    joints = list(joints or [f"leg{i}" for i in range(1, 7)])
    if len(joints) != 6 or len(set(joints)) != 6 or not all(isinstance(j, str) and j for j in joints):
        raise ValueError(f"joints must be 6 distinct non-empty names, got {joints!r}")
    g = {j: {"p": float(kp), "i": 0.0, "d": float(kd), "antiwindup": False, "i_clamp_max": 0.0, "i_clamp_min": 0.0, "feedforward_gain": 0.0,
             "angle_wraparound": False, "save_i_term": True} for j, kp, kd in zip(joints, gains["kp"], gains["kd"])}  # fmt: skip
    return {node: {"ros__parameters": {"dof_names": joints, "command_interface": "effort", "reference_and_state_interfaces": ["position", "velocity"],
                                       "use_external_measured_states": False, "enable_feedforward": False, "gains": g}}}  # fmt: skip


def ros2_pid_yaml(gains: dict, joints: list[str] | None = None, node: str = "pid_controller") -> str:
    """``gains.yaml``: :func:`ros2_pid_parameters` as YAML with a header of units and sign."""
    import yaml

    head = [
        f"# PD gains of {_one_line(gains['machine'])} from stewart-tune ({_one_line(gains['agent'])}, seed {gains['seed']}): a ros2_control",
        "# pid_controller parameter file (ros2_controllers pid_controller, the schema of pid_controller/src/pid_controller.yaml at",
        f"# commit {ROS2_PID_SCHEMA_COMMIT}). Units: p in N/m, d in N s/m; state: leg length (m) and rate (m/s); command: effort (N).",
        f"# Sign: {SIGN_CONVENTION}.",
    ]
    if gains.get("control_period"):
        head.append(f"# Tuned for a controller sampled every {gains['control_period']:g} s: run the controller manager at {1 / gains['control_period']:g} Hz.")
    if gains.get("failure"):
        head.append(f"# FAILED: the best rollout failed ({_one_line(gains['failure'])}); do not use these gains.")
    head += [f"# {line}" for line in verdict_lines(gains)]
    body = yaml.safe_dump(ros2_pid_parameters(gains, joints, node), sort_keys=False, default_flow_style=False)
    return "\n".join(head) + "\n" + body


def verdict_lines(gains: dict) -> list[str]:
    """The requirements' verdict of a ``gains.json`` dict as comment lines (none without
    requirements): PASSED over the workspace grid, or FAILED with the worst requirement."""
    v = gains.get("verdict")
    if v is None:
        return []
    if v == "PASSED":
        return ["Requirements: PASSED at every pose x payload of the certificate's workspace grid (certificate.json)."]
    w = gains.get("worst_requirement") or {}
    return [f"Requirements: FAILED over the certificate's workspace grid; worst: {_one_line(w.get('text', w.get('key', '?')))}. "
            "Do not use these gains where the requirements matter (certificate.json, report.md)."]


def _one_line(s: Any) -> str:
    return "".join(c if c.isprintable() else " " for c in str(s))


def matlab_string(s: Any) -> str:
    """``s`` as a MATLAB/Octave char-array expression: printable runs in single quotes (a quote
    doubled), every other character as ``char(N)``, concatenated in brackets when there is more
    than one piece (``['it''s' char(10) 'ok']``); UTF-8 text stays as it is."""
    pieces, run = [], []
    for c in str(s):
        if c.isprintable():
            run.append("''" if c == "'" else c)
            continue
        if run:
            pieces.append("'" + "".join(run) + "'")
            run = []
        pieces.append(f"char({ord(c)})")
    if run or not pieces:
        pieces.append("'" + "".join(run) + "'")
    return pieces[0] if len(pieces) == 1 else "[" + " ".join(pieces) + "]"


def _m(v: Any) -> str:
    a = np.asarray(v, float)
    if a.ndim == 0:
        return repr(float(a))
    if a.ndim == 1:
        return "[" + " ".join(repr(float(x)) for x in a) + "]"
    return "[" + "; ".join(" ".join(repr(float(x)) for x in row) for row in a) + "]"


def matlab_script(gains: dict, machine, actuator=None, sensor=None) -> str:
    """``gains.m``: the gains, the machine's parameters (SI units), the actuator and sensor, and
    the sampled controller's period, as MATLAB variables; floats with ``repr`` (exact)."""
    mo = machine.model
    L = [f"% PD gains of {_one_line(gains['machine'])} from stewart-tune ({_one_line(gains['agent'])}, seed {gains['seed']}, {gains['episodes_used']} episodes).",
         f"% Sign convention: {SIGN_CONVENTION}.", "% Units: SI (m, kg, s, N); Kp in N/m, Kd in N s/m; poses [x y z phi theta psi] (m, rad).",
         "% Generated: edit the tuning, not this file.", ""]  # fmt: skip
    if gains.get("failure"):
        L += [f"% FAILED: the best rollout failed ({_one_line(gains['failure'])}); do not use these gains.", ""]
    if verdict_lines(gains):
        L += [f"% {line}" for line in verdict_lines(gains)] + [""]
    L += [f"Kp = {_m(gains['kp'])};  % N/m, legs 1..6", f"Kd = {_m(gains['kd'])};  % N s/m", ""]
    if gains.get("verdict"):
        L += [f"requirements_verdict = {matlab_string(gains['verdict'])};  % PASSED or FAILED over the certificate's workspace grid", ""]
    L += ["% the machine (stewart-gym machine file fields)", f"machine_name = {matlab_string(mo.name)};"]
    for k in ("base_joints", "platform_joints", "lower_mass", "lower_com", "lower_inertia", "upper_mass", "upper_com", "upper_inertia",
              "platform_mass", "platform_inertia", "payload", "stroke", "gravity", "home"):  # fmt: skip
        L.append(f"{k} = {_m(getattr(mo, k))};")
    flim = getattr(actuator, "force_limit", None)
    tau = getattr(actuator, "time_constant", 0.0) or 0.0
    L += ["", "% the actuator: tau dF/dt = clip(u, -force_limit, force_limit) - F (force_limit = Inf: none)",
          f"force_limit = {'Inf' if flim is None else repr(float(flim))};  % N", f"time_constant = {float(tau)!r};  % s",
          "% the sensor (white noise, 1 sigma) and the sampled controller (zero-order hold)",
          f"length_noise = {float(getattr(sensor, 'length_noise', 0.0))!r};  % m", f"rate_noise = {float(getattr(sensor, 'rate_noise', 0.0))!r};  % m/s",
          f"sensor_delay = {float(getattr(sensor, 'delay', 0.0))!r};  % s",
          f"control_period = {repr(float(gains['control_period'])) if gains.get('control_period') else '0'};  % s (0: continuous)", ""]  # fmt: skip
    L += ["% e.g. with Control System Toolbox, leg i's controller: C_i = pid(Kp(i), 0, Kd(i)), sampled: c2d(C_i, control_period)", ""]
    return "\n".join(L)
