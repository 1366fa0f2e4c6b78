"""The engineer's command: tune the PD gains of a machine and hand back gains and a report.

    stewart-tune MACHINE --agent cmaes --budget N --seed S --out DIR [--robust] [--resume]
                 [--preset realistic] [--requirements FILE] [--control-period S] [--no-certificate]
    python -m agents tune MACHINE ...          (the same)

``MACHINE`` is a shipped machine name (``stewart_env.machine.machine_names()``) or the path of a
machine file. The tuner runs on the machine's nominal task (the leg step of its ``[task]``
table), or with ``--robust`` on a set of missions and payloads at once (the nominal step, the
circle, both also at half the machine's payload range: the mean cost of the four). It writes

* ``DIR/gains.json``: Kp and Kd per leg with units, the cost and how they were found;
* ``DIR/gains.toml``: a snippet of one table per leg, ready to paste into a controller file;
* ``DIR/gains.yaml``: a ros2_control ``pid_controller`` parameter file; ``DIR/gains.m``: a
  MATLAB script with the gains, the machine and the actuator (:mod:`agents.export`);
* ``DIR/certificate.json``: the margins and requirement checks over the workspace grid
  (:mod:`agents.certificate`; ``--requirements FILE`` or the machine file's ``[requirements]``);
* ``DIR/report.md`` with PNG figures (``DIR/figures/``): the machine's parameters, each leg's
  step response with the 2 % band, overshoot, settling time, steady-state error and peak force
  against the actuator limit, the circle's tracking error, the static leg loads and a workspace
  check;
* ``DIR/run/``: the tuner's run (``result.json``, ``history.jsonl``, ``checkpoint.pkl``), which
  ``--resume`` continues, also with a larger budget.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import numpy as np

from stewart_env.files import toml_string
from stewart_env.io import atomic_json, atomic_savefig, atomic_write, markdown_text, plot_text, seed_arg


__all__ = ["tune", "robust_tasks", "write_report", "main"]

def gain_tuners() -> list[str]:
    """The registered learners that return gains (what an engineer can paste into a controller)."""
    from . import registry

    return [n for n, s in registry.specs().items() if s.kind == "learner" and s.returns == "gains"]


def robust_tasks(machine) -> list[dict]:
    """The ``--robust`` task set: the nominal step and the circle, each without payload and at
    half the machine's payload range."""
    p = 0.5 * machine.task.max_payload
    return [{}, {"payload": p}, {"mission": "circle"}, {"mission": "circle", "payload": p}]


def _machine_arg(spec: str) -> str:
    """A shipped name as given; a file as its absolute path (runs resume from any directory)."""
    return os.path.abspath(spec) if os.path.isfile(spec) else spec


def tune(
    machine: str,
    *,
    agent: str = "cmaes",
    budget: int = 1000,
    seed: int = 0,
    out: str = "tuned",
    robust: bool = False,
    resume: bool = False,
    overwrite: bool = False,
    config: dict | None = None,
    progress: bool = True,
    figures: bool = True,
    control_period: float | None = None,
    requirements=None,
    certificate: bool = True,
    preset: str | None = None,
    penalise: bool = True,
) -> dict:
    """Tune ``machine`` with ``agent`` and write the gains and the report under ``out``; returns
    the contents of ``gains.json``. ``control_period`` (s) samples the controller (default: the
    machine file's ``[controller]`` table; a continuous PD without one). ``requirements`` (a
    :class:`~stewart_env.requirements.Requirements`; default the machine file's
    ``[requirements]``) are checked over the workspace certificate (``certificate``), whose
    summary goes into ``gains.json`` and the report and whose every point into
    ``certificate.json``; ``preset`` runs the machine under an environment preset
    (``"realistic"``). With requirements the cost is tuned subject to them (``penalise``: the
    penalty of :class:`~agents.certificate.RequirementPenalty`; ``False`` only checks them)."""
    from stewart_env.machine import load_machine

    from .run import run_agent

    if agent not in gain_tuners():
        raise ValueError(f"stewart-tune: agent must be a tuner that returns gains, one of {gain_tuners()}; got {agent!r}")
    spec = _machine_arg(machine)
    mach = load_machine(spec)
    env_kwargs: dict = {"machine": spec}
    if preset is not None:
        env_kwargs["preset"] = preset
    if control_period is not None:
        env_kwargs["control_period"] = float(control_period)
    req = requirements if requirements is not None else mach.requirements
    if requirements is not None:  # the machine file's own were checked when it was read
        requirements.check_for(mach, where=getattr(requirements, "where", "the requirements"))
    tasks = robust_tasks(mach) if robust else None
    run_dir = os.path.join(out, "run")
    penalty = None
    if penalise and req is not None and not req.empty:  # tune subject to the requirements (agents.certificate.RequirementPenalty)
        from .certificate import RequirementPenalty

        penalty = RequirementPenalty(spec, env_kwargs, req)
    res = run_agent(agent, budget, seed, run_dir, resume=resume, overwrite=overwrite, config=config, env_kwargs=env_kwargs, progress=progress, tasks=tasks,
                    penalty=penalty)  # fmt: skip
    gains = {
        "machine": mach.name,
        "machine_file": mach.path,
        "agent": agent,
        "seed": int(seed),
        "budget": int(budget),
        "episodes_used": int(res["episodes_used"]),
        "objective": ("mean cost of the robust task set" if robust else "cost of the nominal step (StewartPD-v1)")
        + (" + requirement penalty (10 x relative violations: the step; the margins at every pose x payload of the certificate grid)" if penalty is not None else ""),
        "tasks": tasks or [{}],
        "cost": float(res["cost"]),
        "kp": [float(v) for v in res["kp"]],
        "kd": [float(v) for v in res["kd"]],
        "units": {"kp": "N/m", "kd": "N s/m"},
        "gain_box": mach.gains.to_dict(),
        # why the best rollout failed (None when it did not): such gains are not fit for a controller
        "failure": res.get("failure"),
        # the sampled controller's period (s) the gains were tuned for; None: a continuous PD
        "control_period": _task(spec, env_kwargs).control_period,
    }
    gains["env_kwargs"] = {k: v for k, v in env_kwargs.items() if k != "machine"}
    cert = None
    if certificate:
        from .certificate import certify

        cert = certify(mach, gains["kp"], gains["kd"], req, env_kwargs=gains["env_kwargs"])
        atomic_json(os.path.join(out, "certificate.json"), cert)
        gains["requirements"] = cert["checks"]
        gains["requirements_passed"] = cert["passed"] if req is not None and not req.empty else None
        gains["verdict"] = None if gains["requirements_passed"] is None else "PASSED" if cert["passed"] else "FAILED"
        gains["worst_requirement"] = worst_requirement(cert["checks"])
        gains["margins"] = {"gain_margin_min_db": min((p["gain_margin_min_db"] for p in cert["points"] if "gain_margin_min_db" in p), default=None),
                            "phase_margin_min_deg": min((p["phase_margin_min_deg"] for p in cert["points"] if "phase_margin_min_deg" in p), default=None),
                            "disk_margin_min": min((p["disk_margin"] for p in cert["points"] if p.get("disk_margin") is not None), default=None),
                            "stable_everywhere": all(p.get("stable") for p in cert["points"]), "worst_loop": cert["worst_loop"]}  # fmt: skip
    atomic_json(os.path.join(out, "gains.json"), gains)
    atomic_write(os.path.join(out, "gains.toml"), gains_toml(gains).encode())
    from .export import matlab_script, ros2_pid_yaml

    task = _task(spec, gains["env_kwargs"])
    atomic_write(os.path.join(out, "gains.yaml"), ros2_pid_yaml(gains, list(mach.joint_names) if mach.joint_names else None).encode())
    atomic_write(os.path.join(out, "gains.m"), matlab_script(gains, mach, task.actuator, task.sensor).encode())
    write_report(mach, spec, gains, out, figures=figures, certificate=cert)
    return gains


def worst_requirement(checks: list[dict]) -> dict | None:
    """The failed requirement missed by the largest fraction of its limit (``{"key", "worst",
    "limit", "shortfall", "text"}``; a requirement failed for an unstable loop or a failed step
    counts as missed by all of it), or None when none failed."""
    worst = None
    for c in checks:
        if c.get("pass") is not False:
            continue
        lim, v = c.get("limit"), c.get("worst")
        frac = 1.0 if (v is None or c.get("note") or not lim) else abs(v - lim) / abs(lim)
        if worst is None or frac > worst["shortfall"]:
            where = "" if c.get("pose_index") is None else f" at pose {c['pose_index']}, {c['payload']:g} kg"
            text = (f"{c['key']} {v:.6g} against {lim:g}{where}" if v is not None else f"{c['key']} against {lim:g}") + (f" ({c['note']})" if c.get("note") else "")
            worst = {"key": c["key"], "worst": v, "limit": lim, "shortfall": float(frac), "text": text}
    return worst


def _comment(v: str) -> str:
    """``v`` fit for a one-line TOML comment: control characters (a newline would end the comment
    and leave the rest as TOML) written as escapes."""
    return "".join(c if c.isprintable() else c.encode("unicode_escape").decode() for c in str(v))


def _task(spec: str, env_kwargs: dict):
    from stewart_env.envs.task import TaskConfig

    return TaskConfig.build(**{**env_kwargs, "machine": spec})


def gains_toml(g: dict) -> str:
    """``gains.toml``: the machine, the agent and the cost as keys, then one ``[[leg]]`` table per
    leg; it parses back to the same numbers (floats written with ``repr``)."""
    lines = [
        f"# PD gains of {_comment(g['machine'])} from stewart-tune ({_comment(g['agent'])}, seed {g['seed']}, {g['episodes_used']} episodes;",
        f"# {g['objective']}: {g['cost']:.6g}). Kp in N/m, Kd in N s/m; leg i runs from base joint i to platform joint i.",
    ]
    if g.get("failure"):
        lines.append(f"# FAILED: the best rollout failed ({_comment(g['failure'])}); do not use these gains on a machine.")
    from .export import verdict_lines

    lines += [f"# {_comment(line)}" for line in verdict_lines(g)]
    lines += [f"machine = {toml_string(g['machine'])}", f"agent = {toml_string(g['agent'])}", f"cost = {float(g['cost'])!r}"]
    if g.get("verdict"):
        lines.append(f"requirements = {toml_string(g['verdict'])}")
        if g.get("worst_requirement"):
            lines.append(f"worst_requirement = {toml_string(g['worst_requirement']['key'])}")
    if g.get("failure"):
        lines.append(f"failure = {toml_string(g['failure'])}")
    for i, (kp, kd) in enumerate(zip(g["kp"], g["kd"]), start=1):
        lines += ["", "[[leg]]", f"index = {i}", f"kp = {float(kp)!r}", f"kd = {float(kd)!r}"]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------- the report


def _fmt_len(v: float, scale: float) -> str:
    """A length in the unit that suits the machine: mm below 1 m strokes, m otherwise."""
    return f"{v * 1e3:.4g} mm" if scale < 1.0 else f"{v:.4g} m"


def write_report(machine, spec: str, gains: dict, out: str, *, figures: bool = True, certificate: dict | None = None) -> str:
    """``out/report.md`` (and ``out/figures/*.png``) for ``gains`` on ``machine``, with the
    requirement table and the workspace margins of ``certificate``."""
    import gymnasium as gym

    import stewart_env  # noqa: F401
    from stewart_env import simulate
    from stewart_env.simulator import SETTLING_BAND
    from stewart_env.workspace import workspace

    kp, kd = np.asarray(gains["kp"]), np.asarray(gains["kd"])
    fig_dir = os.path.join(out, "figures")
    model = machine.model
    S = model.stroke[1] - model.stroke[0]
    action = machine.gains.to_action(kp, kd)

    def episode(**kw):
        extra = dict(gains.get("env_kwargs") or {})  # the task the gains were tuned on
        env = gym.make("StewartPD-v1", machine=spec, **extra, **kw)
        env.reset(seed=0)
        info = env.step(action)[4]
        u = env.unwrapped
        traj = simulate(u.model, kp, kd, u.mission, **u.task.sim_kwargs(u.episode), record=True)
        return u, info, traj

    step_env, step_info, step = episode()
    circ_env, circ_info, circ = episode(mission="circle")
    A = step_env.task.scale
    from .certificate import leg_step_metrics

    legs = leg_step_metrics(step, A, SETTLING_BAND)
    act = step_env.task.actuator
    limit = act.force_limit
    # static loads at home, no payload and the largest payload
    F0 = model.static_forces()
    Fmax = model.replace(payload=machine.task.max_payload).static_forces()
    # workspace: a grid around home scaled to the machine
    R = float(np.linalg.norm(model.base_joints[:, :2], axis=1).max())
    h = model.home
    ws = workspace(model, h[3:], x=h[0] + np.linspace(-1.2, 1.2, 97) * R, y=h[1] + np.linspace(-1.2, 1.2, 97) * R, z=h[2] + np.linspace(-1.0, 1.0, 21) * S)
    path = circ.pose_ref[:, :3]
    target = step_env.mission.target_pose(model)
    checks = {
        "home inside the stroke": bool(model.in_stroke(model.home)),
        "step target inside the stroke": bool(model.in_stroke(target)),
        "circle path inside the stroke": bool(np.all(model.in_stroke(circ.pose_ref))),
        "circle path in the well-conditioned workspace (cond < 1e3)": bool(all(ws.contains(p) for p in path[:: max(1, len(path) // 50)])),
    }
    Lmargin = float(min(np.min(step.L - model.stroke[0]), np.min(model.stroke[1] - step.L)))

    if figures:
        import matplotlib

        matplotlib.use("Agg", force=False)
        import matplotlib.pyplot as plt

        os.makedirs(fig_dir, exist_ok=True)
        unit, k = ("mm", 1e3) if S < 1.0 else ("m", 1.0)
        fig, axes = plt.subplots(2, 3, figsize=(12, 6.5), sharex=True)
        for i, ax in enumerate(axes.ravel()):
            L0 = step.L[0, i]
            ax.plot(step.t, k * (step.L[:, i] - L0), label="leg")
            ax.plot(step.t, k * (step.L_ref[:, i] - L0), "k--", lw=1, label="reference")
            fin = step.L[-1, i] - L0
            ax.axhspan(k * (fin - SETTLING_BAND * A), k * (fin + SETTLING_BAND * A), color="g", alpha=0.15, label="2 % band")
            ts = legs[i]["settling_time"]
            ax.axvline(ts, color="g", lw=0.8)
            ax.set_title(f"leg {i + 1}: Kp {kp[i]:.3g}, Kd {kd[i]:.3g}", fontsize=9)
            ax.set_ylabel(f"L - L0 ({unit})")
            if i >= 3:
                ax.set_xlabel("t (s)")
        axes[0, 0].legend(fontsize=8)
        fig.suptitle(f"{plot_text(machine.name)}: step response of every leg (cost {step_info['cost']:.4f})")
        fig.tight_layout()
        atomic_savefig(fig, os.path.join(fig_dir, "step_response.png"), dpi=110)
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(8, 3.6))
        for i in range(6):
            ax.plot(step.t, np.abs(step.F[:, i]), lw=1, label=f"leg {i + 1}")
        if limit is not None:
            ax.axhline(limit, color="r", ls="--", label="actuator limit")
        ax.set(xlabel="t (s)", ylabel="|F| (N)", title="actuator forces during the step")
        ax.legend(fontsize=7, ncol=4)
        fig.tight_layout()
        atomic_savefig(fig, os.path.join(fig_dir, "step_forces.png"), dpi=110)
        plt.close(fig)

        fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4))
        a1.plot(circ.t, k * circ.position_error)
        a1.set(xlabel="t (s)", ylabel=f"|position error| ({unit})", title=f"circle tracking error (cost {circ_info['cost']:.4f})")
        a2.plot(k * (circ.pose_ref[:, 0] - h[0]), k * (circ.pose_ref[:, 1] - h[1]), "k--", lw=1, label="reference")
        a2.plot(k * (circ.q[:, 0] - h[0]), k * (circ.q[:, 1] - h[1]), lw=1, label="platform centre")
        a2.set_aspect("equal")
        a2.set(xlabel=f"x - x_home ({unit})", ylabel=f"y - y_home ({unit})", title="path")
        a2.legend(fontsize=8)
        fig.tight_layout()
        atomic_savefig(fig, os.path.join(fig_dir, "circle.png"), dpi=110)
        plt.close(fig)

        fig, ax = plt.subplots(figsize=(7, 3.4))
        x = np.arange(1, 7)
        ax.bar(x - 0.2, F0, 0.4, label="no payload")
        ax.bar(x + 0.2, Fmax, 0.4, label=f"{machine.task.max_payload:.4g} kg payload")
        if limit is not None:
            ax.axhline(limit, color="r", ls="--", label="actuator limit")
        ax.set(xlabel="leg", ylabel="static force at home (N)", title="static leg loads")
        ax.legend(fontsize=8)
        fig.tight_layout()
        atomic_savefig(fig, os.path.join(fig_dir, "static_loads.png"), dpi=110)
        plt.close(fig)

        from stewart_env.workspace import plot_workspace

        plot_workspace(ws, os.path.join(fig_dir, "workspace.png"), mark=path)
        plt.close("all")

    lim = "ideal (no limit)" if limit is None else f"{limit:.6g} N"
    L = [f"# Gains for {markdown_text(machine.name)}", ""]
    fail = gains.get("failure") or step_info.get("failure")
    if fail:  # the report leads with it: these gains are not fit for a controller
        L += [f"> **FAILED: the best rollout of the tuning failed ({markdown_text(fail)}).** The gains below did not complete the task; "
              "the cost is the failure penalty, not a measure of the response. Do not put them on a machine: widen the gain box, "
              "check the machine file (masses, force limit, time scale) or raise the budget.", ""]  # fmt: skip
    if machine.description:
        L += [markdown_text(machine.description) + ".", ""]
    L += [f"Tuned by `{gains['agent']}` (seed {gains['seed']}, {gains['episodes_used']} episodes of {gains['budget']}) on "
          f"{'the robust task set (nominal step and circle, without payload and at half the payload range)' if len(gains['tasks']) > 1 else 'the nominal step'}; "
          f"{gains['objective']}: **{gains['cost']:.6g}**."
          + (f" Task arguments: `{json.dumps(gains['env_kwargs'])}`." if gains.get("env_kwargs") else ""), ""]  # fmt: skip
    L += ["## The machine", "", "| parameter | value |", "| --- | --- |"]
    L += [f"| {k} | {markdown_text(v)} |" for k, v in machine.summary() if k not in ("actuator", "sensor", "control period (s)")]
    # what the tuning and this report ran: the machine file's tables, a preset's, or arguments
    tk = step_env.task
    src = tk.sources
    from stewart_env.machine import fields_text

    frm = lambda k: "" if src[k] in ("ideal", "continuous") else f"; from {src[k]}"  # noqa: E731
    L += [f"| actuator (the task's{frm('actuator')}) | {'ideal' if tk.actuator.ideal else fields_text(tk.actuator.to_dict())} |",
          f"| sensor (the task's{frm('sensor')}) | {'ideal' if tk.sensor.ideal else fields_text(tk.sensor.to_dict())} |",
          f"| control period (s{frm('control_period')}) | {'continuous' if tk.control_period is None else f'{tk.control_period:g}'} |"]  # fmt: skip
    if machine.path:
        L += [f"| file | {markdown_text(machine.path)} |"]
    if machine.source:
        L += ["", f"Source: {markdown_text(machine.source)}"]
    L += ["", "## Gains", "", "| leg | Kp (N/m) | Kd (N s/m) |", "| --- | --- | --- |"]
    L += [f"| {i + 1} | {kp[i]:.6g} | {kd[i]:.6g} |" for i in range(6)]
    L += ["", "The same gains as a controller snippet: `gains.toml`; as a ros2_control `pid_controller` parameter file: `gains.yaml`; "
          "as a MATLAB script with the machine and the actuator: `gains.m`; with units and provenance: `gains.json`. Sign convention: "
          "force = Kp (L_ref - L) + Kd (dL_ref - dL), in N, lengths in m.", ""]  # fmt: skip
    if certificate is not None:
        L += _certificate_sections(certificate, machine, fig_dir if figures else None, S)
    L += ["## Step response", "",
          f"Every leg stepped by {_fmt_len(A, S)} from home over {step_env.task.t_end:g} s; the band is +-2 % of the step around the final value "
          f"(the settling criterion of the cost). Cost {step_info['cost']:.6g}: the terms of eq. 16 are the weighted error integral "
          f"{step_info['iae_term']:.4g}, the weighted time term {step_info['time_term']:.4g} and the failure penalty {step_info['penalty']:.4g} "
          f"(terms of the cost, not a settling time: each leg's settling time is in the table)."
          + (f" **Failure: {step_info['failure']}.**" if step_info.get("failure") else ""),
          "", "| leg | overshoot | settling time (s) | steady-state error | peak force (N) | limit |", "| --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for m in legs:
        sse = f"{_fmt_len(m['steady_state_error'], S)} ({100 * m['steady_state_error'] / A:.2f} % of the step)"
        L.append(f"| {m['leg']} | {100 * m['overshoot']:.2f} % | {m['settling_time']:.4g} | {sse} | {m['peak_force']:.5g} | {lim} |")
    if limit is not None:
        L += ["", f"Largest force {max(m['peak_force'] for m in legs):.5g} N: {100 * max(m['peak_force'] for m in legs) / limit:.1f} % of the actuator limit."]
    L += ["", "![step response](figures/step_response.png)", "", "![forces](figures/step_forces.png)", ""]
    L += ["## Circle", "",
          f"The circle of eq. 17 (radius {_fmt_len(circ_env.task.circle_radius, S)}, {circ_env.task.circle_period:g} s) from the hold at home: "
          f"cost {circ_info['cost']:.6g}, largest position error {_fmt_len(circ_info['task_error_max'], S)}, rms {_fmt_len(circ_info['task_error_rms'], S)}, "
          f"peak force {circ_info['peak_force']:.5g} N." + (f" Failure: {circ_info['failure']}." if circ_info["failure"] else ""),
          "", "![circle](figures/circle.png)", ""]  # fmt: skip
    L += ["## Static leg loads", "", f"At home, at rest (N; actuator limit {lim}).", "", "| leg | no payload | " + f"{machine.task.max_payload:.4g} kg |", "| --- | --- | --- |"]
    L += [f"| {i + 1} | {F0[i]:.5g} | {Fmax[i]:.5g} |" for i in range(6)]
    L += ["", "![static loads](figures/static_loads.png)", ""]
    L += ["## Workspace check", "", f"Reachable volume at the home orientation (legs in the stroke, leg Jacobian condition < 1e3): {ws.volume:.4g} m^3. "
          f"Home leg-Jacobian condition number {model.home_condition_number:.3g}; the smallest leg margin to the stroke during the step is {_fmt_len(Lmargin, S)}.", "",
          "| check | result |", "| --- | --- |"]  # fmt: skip
    L += [f"| {k} | {'yes' if v else '**no**'} |" for k, v in checks.items()]
    L += ["", "![workspace](figures/workspace.png)", ""]
    path_md = os.path.join(out, "report.md")
    atomic_write(path_md, "\n".join(L).encode())
    return path_md


def _fmt_req(key: str, v, S: float) -> str:
    if v is None:
        return "-"
    if key in ("steady_state_error_max", "tracking_error_max"):
        return _fmt_len(v, S)
    if key in ("overshoot_max", "peak_force_fraction_max"):
        return f"{100 * v:.2f} %"
    if key == "settling_time_max":
        return f"{v:.4g} s"
    if key in ("gain_margin_min_db", "uniform_gain_margin_min_db"):
        return f"{v:.2f} dB"
    if key == "phase_margin_min_deg":
        return f"{v:.1f} deg"
    return f"{v:.3f}"


def _pose_str(q) -> str:
    return "[" + ", ".join(f"{x:.4g}" for x in q) + "]"


def _certificate_sections(cert: dict, machine, fig_dir: str | None, S: float) -> list[str]:
    """The report's requirement table, workspace margins, map and Bode plot of the worst loop."""
    L = ["## Requirements over the workspace", ""]
    req_set = [c for c in cert["checks"] if c["limit"] is not None]
    L += [f"Checked at {len(cert['poses'])} poses x {len(cert['payloads'])} payloads ({', '.join(f'{p:g}' for p in cert['payloads'])} kg) on the "
          f"machine's task (actuator, sensor and controller from: {', '.join(f'{k} {v}' for k, v in cert['task']['sources'].items())}); "
          "each requirement per leg, its worst value and where it occurs (pose index as in the margin table below).", ""]  # fmt: skip
    L += ["| requirement | limit | worst measured | where (pose, payload, leg) | result |", "| --- | --- | --- | --- | --- |"]
    for c in cert["checks"]:
        where = "-" if c.get("pose") is None else f"pose {c['pose_index']}, {c['payload']:g} kg" + (f", leg {c['leg']}" if c.get("leg") else "")
        res = "-" if c["pass"] is None else ("PASS" if c["pass"] else
                                             f"**FAIL** ({'by ' + _fmt_req(c['key'], abs(c['by']), S) if c.get('by') is not None else c.get('note') or 'not measured'})")
        L.append(f"| {c['what']} ({c['key']}) | {_fmt_req(c['key'], c['limit'], S)} | {_fmt_req(c['key'], c['worst'], S)} | {where} | {res} |")
    if req_set:
        failed = [c for c in req_set if c["pass"] is False]
        w = worst_requirement(cert["checks"])
        L += ["", "**Verdict: PASSED** over the grid." if not failed else f"**Verdict: FAILED**; worst: {markdown_text(w['text'])}."]
        L += ["", ("All requirements are met everywhere on the grid." if not failed else
                   "Not met: " + "; ".join(f"{c['what']} ({_fmt_req(c['key'], c['worst'], S)} against {_fmt_req(c['key'], c['limit'], S)})" for c in failed) + ".")]  # fmt: skip
    else:
        L += ["", "No `[requirements]` were given: the table shows the measured values (give limits in the machine file's `[requirements]` or with `--requirements FILE`)."]
    L += ["", "## Stability margins over the workspace", "",
          "Each leg's loop broken at its actuator with the other five closed (python-control's `stability_margins` on the linearised loop: "
          "the mass matrix and gravity's stiffness at the rest pose, the actuator lag, the sensor delay and the zero-order-hold controller); "
          "the disk margin is the multi-loop one (all six loops at once).", "",
          "| pose | payload (kg) | stable | smallest gain margin (dB, leg) | smallest phase margin (deg) | all-legs gain margin (dB) | disk margin |",
          "| --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for p in cert["points"]:
        if "legs" not in p:
            L.append(f"| {p['pose_index']} {_pose_str(p['pose'])} | {p['payload']:g} | no linear model: {p.get('linear_error', '')} | - | - | - | - |")
            continue
        dm = "-" if p.get("disk_margin") is None else f"{p['disk_margin']:.3f}"
        um = "-" if p.get("uniform_gain_margin_db") is None else f"{p['uniform_gain_margin_db']:.2f}"
        L.append(f"| {p['pose_index']} {_pose_str(p['pose'])} | {p['payload']:g} | {'yes' if p['stable'] else '**no**'} | "
                 f"{p['gain_margin_min_db']:.2f} (leg {p['worst_leg']}) | {p['phase_margin_min_deg']:.1f} | {um} | {dm} |")
    why = next((p["disk_margin_error"] for p in cert["points"] if p.get("disk_margin_error")), None)
    if why is not None:  # a "-" says why
        L += ["", f"Disk margin \"-\": it could not be computed ({markdown_text(why)})."]
    if cert["worst_loop"] is not None:
        w = cert["worst_loop"]
        a = worst_loop_analysis(cert, machine)
        L += ["", f"The smallest gain margin is at pose {w['pose_index']} {_pose_str(w['pose'])} with {w['payload']:g} kg, leg {w['leg']}.", "",
              "## The worst loop", "",
              f"There the sensitivity peak of all six loops together is Ms = {a['ms']:.3f} (the largest singular value of S = (I + L)^-1 over "
              f"frequency, at {a['ms_frequency']:.4g} rad/s) and leg {w['leg']}'s own is {a['ms_leg']:.3f} (Astrom and Hagglund's robust range: "
              "Ms 1.4 to 2.0). Its least damped closed-loop poles (a sampled loop's poles mapped by s = ln(z) / T; the delay line's poles at "
              "z = 0 left out):", "",
              "| frequency (rad/s) | frequency (Hz) | damping ratio |", "| --- | --- | --- |"]  # fmt: skip
        L += [f"| {f:.4g} | {f / (2 * np.pi):.4g} | {z:.3f} |" for f, z in a["poles"]]
        if fig_dir is not None:
            _certificate_figures(cert, machine, fig_dir)
            L += ["", "![gain margin over the workspace](figures/margin_map.png)", "", "![Bode plot of the worst loop](figures/bode_worst_loop.png)", "",
                  "![Nyquist plot of the worst loop](figures/nyquist_worst_loop.png)"]  # fmt: skip
    return L + [""]


def _worst_closed_loop(cert: dict, machine):
    from stewart_env.linear import closed_loop
    from stewart_env.simulator import hold_equilibrium

    w, t, g = cert["worst_loop"], cert["task"], cert["gains"]
    model = machine.model.replace(payload=w["payload"])
    q_eq = hold_equilibrium(model, g["kp"], w["pose"])
    return closed_loop(model, g["kp"], g["kd"], q_eq, actuator=t["actuator"], sensor=t["sensor"], control_period=t["control_period"])


def worst_loop_analysis(cert: dict, machine, n_poles: int = 6, points: int = 4000) -> dict:
    """At the certificate's worst loop: the multi-loop sensitivity peak ``Ms`` (the largest
    singular value of ``(I + L)^-1`` on ``points`` log-spaced frequencies up to the Nyquist
    frequency), the worst leg's own ``1 / min |1 + L_i|``, and the ``n_poles`` least damped
    closed-loop poles as (frequency rad/s, damping ratio), one per conjugate pair."""
    import warnings

    cl = _worst_closed_loop(cert, machine)
    T = cl.period
    om = np.logspace(-1, np.log10(0.9999 * np.pi / T if T else 1e5), points)
    z = np.exp(1j * om * T) if T else 1j * om
    n = cl.Ap.shape[0]
    KC = cl.K @ cl.Cm
    peaks = np.empty(om.size)
    for k, zk in enumerate(z):
        Lw = KC @ np.linalg.solve(zk * np.eye(n) - cl.Ap, cl.Bp)  # the loop broken at the six actuators
        peaks[k] = np.linalg.svd(np.linalg.inv(np.eye(6) + Lw), compute_uv=False)[0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        Hl = np.asarray(cl.leg_loop(cert["worst_loop"]["leg"] - 1).frequency_response(om).fresp).ravel()
    s = cl.poles()
    s = s[s.imag >= 0]
    wn = np.abs(s)
    zeta = np.where(wn > 0, -s.real / np.where(wn > 0, wn, 1.0), 1.0)
    order = np.argsort(zeta)[:n_poles]
    return {"ms": float(peaks.max()), "ms_frequency": float(om[int(np.argmax(peaks))]), "ms_leg": float(1.0 / np.abs(1.0 + Hl).min()),
            "poles": [(float(wn[i]), float(zeta[i])) for i in order]}  # fmt: skip


def _certificate_figures(cert: dict, machine, fig_dir: str) -> None:
    import warnings

    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    from stewart_env.linear import frequency_grid

    os.makedirs(fig_dir, exist_ok=True)
    P, W = cert["poses"], cert["payloads"]
    Z = np.full((len(P), len(W)), np.nan)
    for p in cert["points"]:
        if "gain_margin_min_db" in p:
            Z[p["pose_index"], W.index(p["payload"])] = p["gain_margin_min_db"]
    fig, ax = plt.subplots(figsize=(6.5, 0.5 * len(P) + 1.6))
    im = ax.imshow(Z, aspect="auto", cmap="viridis")
    for i in range(len(P)):
        for j in range(len(W)):
            if np.isfinite(Z[i, j]):
                ax.text(j, i, f"{Z[i, j]:.1f}", ha="center", va="center", color="w", fontsize=8)
    ax.set_xticks(range(len(W)), [f"{w:g} kg" for w in W])
    ax.set_yticks(range(len(P)), [f"{i}: {_pose_str(q)}" for i, q in enumerate(P)], fontsize=7)
    fig.colorbar(im, ax=ax, label="smallest leg gain margin (dB)")
    ax.set_title("gain margin over the workspace (poses x payloads)")
    fig.tight_layout()
    atomic_savefig(fig, os.path.join(fig_dir, "margin_map.png"), dpi=110)
    plt.close(fig)
    w = cert["worst_loop"]
    cl = _worst_closed_loop(cert, machine)
    om = frequency_grid(cl)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        H = np.asarray(cl.leg_loop(w["leg"] - 1).frequency_response(om).fresp).ravel()
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7.5, 5.5), sharex=True)
    a1.semilogx(om, 20 * np.log10(np.abs(H)))
    a1.axhline(0, color="k", lw=0.7)
    a1.set_ylabel("|L| (dB)")
    a2.semilogx(om, np.degrees(np.unwrap(np.angle(H))))
    a2.axhline(-180, color="k", lw=0.7)
    a2.set(xlabel="frequency (rad/s)", ylabel="phase (deg)")
    a1.set_title(f"leg {w['leg']}'s loop (the others closed) at pose {w['pose_index']}, {w['payload']:g} kg")
    fig.tight_layout()
    atomic_savefig(fig, os.path.join(fig_dir, "bode_worst_loop.png"), dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(H.real, H.imag, lw=1.2, label="L(jw), w > 0")
    ax.plot(H.real, -H.imag, lw=0.8, ls="--", color="C0", alpha=0.6, label="w < 0")
    ax.plot([-1], [0], "rx", ms=9, label="-1")
    ph = np.linspace(0, 2 * np.pi, 200)
    ax.plot(np.cos(ph), np.sin(ph), color="k", lw=0.5, alpha=0.5)  # the unit circle: gain crossovers
    r = max(2.5, 1.2 / max(1e-9, float(np.abs(1.0 + H).min())))
    ax.set(xlim=(-r, r), ylim=(-r, r), xlabel="Re L", ylabel="Im L", aspect="equal")
    ax.axhline(0, color="k", lw=0.5)
    ax.axvline(0, color="k", lw=0.5)
    ax.legend(loc="upper right", fontsize=8)
    ax.set_title(f"Nyquist: leg {w['leg']}'s loop at pose {w['pose_index']}, {w['payload']:g} kg")
    fig.tight_layout()
    atomic_savefig(fig, os.path.join(fig_dir, "nyquist_worst_loop.png"), dpi=110)
    plt.close(fig)


# ---------------------------------------------------------------------------- command line


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="stewart-tune", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    from stewart_env.machine import machine_names

    ap.add_argument("machine", help=f"a shipped machine ({', '.join(machine_names())}) or the path of a machine file (docs/machines.md)")
    ap.add_argument("--agent", default="cmaes", help="a registered tuner that returns gains: " + ", ".join(gain_tuners()))
    ap.add_argument("--budget", type=int, default=1000, help="episodes (gain sets evaluated; with --robust each on the whole set)")
    ap.add_argument("--seed", type=seed_arg, default=0, help="the run's seed, an integer in [0, 2**32 - 1]")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--robust", action="store_true", help="tune on the step and the circle, without payload and at half the payload range, at once")
    ap.add_argument("--resume", action="store_true", help="continue DIR/run (also with a larger --budget)")
    ap.add_argument("--overwrite", action="store_true", help="start again in a DIR that holds a run")
    ap.add_argument("--config", help="tuner options (YAML/TOML/JSON)")
    ap.add_argument("--control-period", type=float, metavar="SECONDS",
                    help="sample the PD controller at this period (default: the machine file's [controller] control_period; needed by a noisy or delayed [sensor])")
    ap.add_argument("--preset", help="an environment preset for the machine's task (realistic: the scaled actuator, sensor and controller)")
    ap.add_argument("--requirements", metavar="FILE", help="a TOML file with a [requirements] table (default: the machine file's own)")
    ap.add_argument("--no-certificate", action="store_true", help="skip the margins and requirement checks over the workspace")
    ap.add_argument("--check-only", action="store_true", help="check the requirements without tuning subject to them (default: tune with their penalty)")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--no-figures", action="store_true", help="write report.md without the PNG figures")
    a = ap.parse_args(argv)
    from .run import EXIT_FAILED_RUN, check_run_args, cli_call, load_config

    check_run_args(ap, a.budget, a.out)
    if a.resume and a.overwrite:
        ap.error("--resume and --overwrite exclude each other")

    def work():
        req = _load_requirements(a.requirements) if a.requirements else None
        if req is not None:
            from stewart_env.machine import load_machine

            own = load_machine(_machine_arg(a.machine)).requirements
            if own is not None:  # an override says what it replaces
                print(f"note: {req.where} replaces the machine file's own [requirements] ({', '.join(f'{k} = {v:g}' for k, v in own.limits.items())})", file=sys.stderr)
        return tune(
            a.machine, agent=a.agent, budget=a.budget, seed=a.seed, out=a.out, robust=a.robust, resume=a.resume,
            overwrite=a.overwrite, config=load_config(a.config, a.agent), progress=not a.no_progress, figures=not a.no_figures,
            control_period=a.control_period, requirements=req, certificate=not a.no_certificate, preset=a.preset,
            penalise=not a.check_only,
        )  # fmt: skip

    status, g = cli_call(work, interrupted=f"{os.path.join(a.out, 'run')} holds the last iteration (--resume continues it)")
    if status:
        return status
    if g.get("failure"):
        print(f"error: {g['machine']}: the best rollout of {g['episodes_used']} episodes failed ({g['failure']}); "
              f"{os.path.join(a.out, 'gains.json')} and report.md record the failure; these gains are not fit for a controller", file=sys.stderr)
        return EXIT_FAILED_RUN
    print(f"{g['machine']}: cost {g['cost']:.6g} after {g['episodes_used']} episodes -> {a.out}: " + ", ".join(written_files(a.out)))
    print(json.dumps({"kp": g["kp"], "kd": g["kd"]}))
    if g.get("requirements_passed") is False:
        bad = [c for c in g["requirements"] if c["pass"] is False]
        print("error: requirements not met over the workspace: " + "; ".join(
            (f"{c['key']} worst {c['worst']:.6g} against {c['limit']:g} at pose {c['pose_index']}, {c['payload']:g} kg" if c.get("worst") is not None
             else f"{c['key']} against {c['limit']:g}")
            + (f" (by {abs(c['by']):.3g})" if c.get("by") is not None else f" ({c.get('note')})") for c in bad)
            + f"; see {os.path.join(a.out, 'report.md')}", file=sys.stderr)  # fmt: skip
        return EXIT_REQUIREMENTS_FAILED
    return 0


def written_files(out: str) -> list[str]:
    """Every file a tune left in ``out`` (relative paths; the run's own folder as ``run/``)."""
    files = []
    for root, dirs, names in os.walk(out):
        rel = os.path.relpath(root, out)
        if rel == "run":
            files.append("run/ (" + ", ".join(sorted(n for n in names if ".tmp." not in n)) + ")")
            dirs[:] = []
            continue
        files += [os.path.normpath(os.path.join(rel, n)) for n in sorted(names) if ".tmp." not in n and n != ".lock"]
        dirs.sort()
    return sorted(files, key=lambda f: (f.startswith("run/"), "/" in f, f))


#: the exit status of a tune whose gains miss a requirement somewhere on the workspace grid
EXIT_REQUIREMENTS_FAILED = 6


def _load_requirements(path: str):
    """A :class:`~stewart_env.requirements.Requirements` from a TOML file: its ``[requirements]``
    table, or its top-level keys; every error names the file."""
    from stewart_env.files import loads_toml
    from stewart_env.requirements import Requirements

    if not os.path.isfile(path):
        raise FileNotFoundError(f"requirements file {path!r} does not exist")
    with open(path, "rb") as f:
        d = loads_toml(f.read(), path, kind="requirements file")
    t = d.get("requirements", d)
    return Requirements.from_table(t, where=f"requirements file {path}" + (" [requirements]" if "requirements" in d else ""))


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
