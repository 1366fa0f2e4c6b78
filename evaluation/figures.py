"""Figures of the leaderboard: sample efficiency, per-mission scores, the paper's Figs. 8-11."""

from __future__ import annotations

import os

import numpy as np

from stewart_env.io import atomic_savefig, plot_text

__all__ = ["leaderboard_figures", "circle_figures", "best_learner_gains", "pareto_figure"]


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def best_learner_gains(board: dict) -> tuple[str, int, np.ndarray, np.ndarray] | None:
    """(entry, seed, kp, kd) of the best fixed-gain learner run on the held-out missions."""
    learners = [e["entry"] for e in board["entries"] if e["kind"] == "learner" and e.get("returns", "gains") == "gains"]
    if not learners:
        return None
    top = learners[0]
    rows = [r for r in board["runs"] if r["entry"] == top and "training" not in r["mission"]]
    by_seed: dict[int, list[float]] = {}
    for r in rows:
        by_seed.setdefault(r["seed"], []).append(r["normalised_cost"])
    seed = min(by_seed, key=lambda s: (np.mean(by_seed[s]), s))
    r = next(r for r in board["runs"] if r["entry"] == top and r["seed"] == seed)
    return top, seed, np.array(r["kp"]), np.array(r["kd"])


def circle_figures(
    entries: list[tuple[str, np.ndarray, np.ndarray]], out: str, *, payload: float = 0.0, gravity_compensation: bool = False, tag: str = "",
    machine=None,
) -> dict:  # fmt: skip
    """Figs. 8-10 of the paper on the circle (eq. 17) for each (label, kp, kd), started at the PD's hold
    equilibrium as in the v1 envs, on ``machine`` (default Table I; its circle, times and sizes);
    returns the max errors (Euclidean norms of the position error)."""
    from stewart_env import simulate
    from stewart_env.envs.task import TaskConfig

    plt = _plt()
    task = TaskConfig.build(machine=machine, mission="circle", payload=payload, gravity_compensation=gravity_compensation)
    model, mis = task.make_model(payload), task.make_mission(task.make_model(payload))
    kw = task.sim_kwargs()
    sample = (task.dt or 1e-3) * max(1, round(0.005 * task.time_scale / (task.dt or 1e-3)))
    trs = {lab: simulate(model, kp, kd, mis, **kw, sample_dt=sample) for lab, kp, kd in entries}
    os.makedirs(out, exist_ok=True)
    n = len(entries)
    fig, ax = plt.subplots(1, n, figsize=(5.5 * n, 4), squeeze=False)
    for k, (lab, tr) in enumerate(trs.items()):
        ax[0, k].plot(tr.t, tr.L_ref, "k--", lw=0.8)
        lines = ax[0, k].plot(tr.t, tr.L, lw=1)
        ax[0, k].set(title=f"Fig. 8: leg lengths, {plot_text(lab)}", xlabel="t (s)", ylabel="L (m)")
        ax[0, k].legend(lines + ax[0, k].lines[:1], [f"leg {i + 1}" for i in range(len(lines))] + ["reference"], fontsize=7, ncol=2)
    fig.tight_layout()
    atomic_savefig(fig, os.path.join(out, f"fig8_leg_lengths{tag}.png"), dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(1, n, figsize=(5.5 * n, 4), squeeze=False)
    for k, (lab, tr) in enumerate(trs.items()):
        lines = ax[0, k].plot(tr.t, tr.F / 1e3, lw=1)
        ax[0, k].set(title=f"Fig. 9: actuator forces, {plot_text(lab)}", xlabel="t (s)", ylabel="F (kN)")
        ax[0, k].legend(lines, [f"leg {i + 1}" for i in range(len(lines))], fontsize=7, ncol=2)
    fig.tight_layout()
    atomic_savefig(fig, os.path.join(out, f"fig9_forces{tag}.png"), dpi=110)
    plt.close(fig)
    fig, ax = plt.subplots(1, n, figsize=(5.5 * n, 4), squeeze=False)
    errs = {}
    for k, (lab, tr) in enumerate(trs.items()):
        e = tr.task_error[:, :3]
        for c, name in enumerate("xyz"):
            ax[0, k].plot(tr.t, 1e3 * e[:, c], lw=1, label=name)
        ax[0, k].set(title=f"Fig. 10: task-space error, {plot_text(lab)}", xlabel="t (s)", ylabel="error (mm)")
        ax[0, k].legend()
        errs[lab] = {"max_position_error_m": float(tr.position_error.max()), "max_xy_error_m": float(np.linalg.norm(e[:, :2], axis=1).max())}
    fig.tight_layout()
    atomic_savefig(fig, os.path.join(out, f"fig10_track_error{tag}.png"), dpi=110)
    plt.close(fig)
    return errs


def _style(board: dict, entry: str) -> dict:
    """A learner's colour and line style, distinct for up to 40 learners and the same in every
    figure of a board (tab20's ten dark shades, then its ten light ones, then dashed)."""
    plt = _plt()
    learners = sorted(e["entry"] for e in board["entries"] if e["kind"] != "fixed")
    k = learners.index(entry) if entry in learners else 0
    return {"color": plt.get_cmap("tab20")((2 * k) % 20 + (k // 10) % 2), "ls": "-" if k < 20 else "--", "lw": 1.4}


def leaderboard_figures(board: dict, out: str) -> None:
    plt = _plt()
    os.makedirs(out, exist_ok=True)
    # sample efficiency
    fig, ax = plt.subplots(figsize=(8, 5))
    for e in board["entries"]:
        c = e.get("curve")
        if not c or not c["episodes"]:
            continue
        x = np.array(c["episodes"])
        st = _style(board, e["entry"])
        ax.plot(x, c["iqm"], label=plot_text(e["entry"]), **st)
        ax.fill_between(x, c["ci_low"], c["ci_high"], alpha=0.15, color=st["color"])
    for e in board["entries"]:
        if e["kind"] == "fixed":
            ax.axhline(e["training_cost"]["iqm"]["value"], ls=":", lw=1, color="0.4")
            ax.text(ax.get_xlim()[1] if ax.lines else 1, e["training_cost"]["iqm"]["value"], f" {plot_text(e['entry'])}", fontsize=7, va="center")
    noisy = any(e.get("training_distribution_cost") for e in board["entries"])
    ylabel = ("cost of what it would deliver (inference value; IQM over seeds, 95 % CI)" if noisy
              else "best cost so far (IQM over seeds, 95 % CI)")  # fmt: skip
    ax.set(xlabel="episodes", ylabel=ylabel, title="Sample efficiency on the training task", yscale="log")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    atomic_savefig(fig, os.path.join(out, "sample_efficiency.png"), dpi=110)
    plt.close(fig)
    # the runtime ECDF of the fixed-target ladder (COCO / IOHprofiler style)
    ft = board.get("fixed_target") or {}
    if ft:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        x = np.array(ft["ecdf_episodes"])
        for e in board["entries"]:
            d = ft["entries"].get(e["entry"])
            if d is not None:
                ax.step(x, d["ecdf"], where="post", label=plot_text(e["entry"]), **_style(board, e["entry"]))
        ax.set(xscale="log", xlabel="episodes", ylabel="fraction of (run, target) pairs reached", ylim=(0, 1.02),
               title=f"Runtime ECDF, {len(ft['targets'])} targets from {ft['random_median']:.3f} to {ft['best_found']:.3f}")
        ax.legend(fontsize=7)
        fig.tight_layout()
        atomic_savefig(fig, os.path.join(out, "ecdf.png"), dpi=110)
        plt.close(fig)
    # per-mission normalised scores
    names = [m["name"] for m in board["missions"]]
    fig, ax = plt.subplots(figsize=(9, 0.38 * len(names) + 1.5))
    y = np.arange(len(names))
    for k, e in enumerate(board["entries"]):
        vals = [e["per_mission"][n]["normalised_cost"] for n in names]
        ax.scatter(vals, y + 0.08 * (k - len(board["entries"]) / 2), s=18, label=plot_text(e["entry"]), color=plt.get_cmap("tab20")((2 * k) % 20 + (k // 10) % 2),
                   marker="o" if k < 20 else "s")  # fmt: skip
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    ax.set_yticks(y, names, fontsize=8)
    ax.invert_yaxis()
    ax.set(xscale="log", xlabel=f"median cost / cost of the {board['profile']['reference']} gains (lower is better)", title="Per-mission comparison")
    ax.legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    atomic_savefig(fig, os.path.join(out, "missions.png"), dpi=110)
    plt.close(fig)
    if board.get("pareto"):
        pareto_figure(board, os.path.join(out, "pareto.png"))
    # the paper's figures for the best entries
    from agents.fixed import paper_gains
    from stewart_env.machine import load_machine

    machine = (board["profile"].get("train_env") or {}).get("machine")
    mach = load_machine(machine)
    entries = [("paper gains", *paper_gains(mach.gains))]
    best = best_learner_gains(board)
    if best is not None:
        entries.append((f"{best[0]} seed {best[1]}", best[2], best[3]))
    circle_figures(entries, out, machine=machine)
    # Fig. 11: tracking accuracy against payload (the suite's circles without gravity compensation)
    pay = [(m["name"], float(m["env_kwargs"].get("payload", 0.0))) for m in board["missions"]
           if m["group"] == "circle" and not m["env_kwargs"].get("gravity_compensation")]  # fmt: skip
    fig, ax = plt.subplots(figsize=(6, 4))
    for e in board["entries"]:
        ax.plot([p for _, p in pay], [1e3 * e["per_mission"][n]["task_error_max"] for n, _ in pay], "o-", label=plot_text(e["entry"]))
    ax.set(xlabel="payload (kg)", ylabel="max task-space error on the circle (mm)", title="Fig. 11: tracking accuracy vs payload")
    ax.legend(fontsize=7)
    fig.tight_layout()
    atomic_savefig(fig, os.path.join(out, "fig11_payload.png"), dpi=110)
    plt.close(fig)
    # a rendered picture of the platform at the end of the best entry's step
    from PIL import Image

    from stewart_env import missions, simulate
    from stewart_env.rendering import StewartRenderer

    m = mach.model
    lab, kp, kd = entries[-1]
    tilt = [mm["env_kwargs"]["step_target"] for mm in board["missions"] if "step_target" in mm["env_kwargs"] and "heave" in mm["name"]]
    target = tilt[0] if tilt else (m.home + np.r_[0.0, 0.0, 0.05, 0.05, 0.0, 0.0]).tolist()
    ts = mach.task.time_scale
    tr = simulate(m, kp, kd, missions.step(target), t_end=0.5 * ts, dt=1e-3 * ts, sample_dt=0.01 * ts)
    Image.fromarray(StewartRenderer(m, force_limit=None if mach.actuator is None else mach.actuator.force_limit).frame(tr.q[-1], tr.F[-1], f"{lab}: roll + heave step, t = {tr.t[-1]:.3g} s")).save(os.path.join(out, "platform.png"))


def pareto_figure(board: dict, path: str) -> None:
    """Held-out score against the certified disk margin: every run of every entry (learners in
    their board colours, fixed entries as black stars; hollow where the run fails the
    requirements), the multi-objective front's two halves as lines, and the disk-margin
    requirement. Runs above the plotted range (failures, unstable schedules) sit on its top edge
    as triangles, counted in the title."""
    plt = _plt()
    pv = board["pareto"]
    fig, ax = plt.subplots(figsize=(10, 5.6))
    kinds = {e["entry"]: e["kind"] for e in board["entries"]}
    front_y = [p["heldout"] for p in pv["front"]] + [p["heldout"] for p in pv["runs"] if kinds.get(p["entry"]) == "fixed"]
    top = 1.5 * max(front_y) if front_y else 10.0
    above = 0
    for e in board["entries"]:
        pts = [p for p in pv["runs"] if p["entry"] == e["entry"]]
        if not pts:
            continue
        fixed = kinds[e["entry"]] == "fixed"
        col = "k" if fixed else _style(board, e["entry"])["color"]
        x, y = np.array([p["disk_margin"] for p in pts]), np.array([p["heldout"] for p in pts])
        ok, hi = np.array([p["passes"] for p in pts]), y > top
        above += int(hi.sum())
        y = np.minimum(y, top)
        size = 70 if fixed else 24
        for sel, filled in ((ok, True), (~ok, False)):
            for clip, mk in ((~hi, "*" if fixed else "o"), (hi, "^")):
                m = sel & clip
                if not m.any():
                    continue
                kw = dict(color=col) if filled else dict(facecolors="none", edgecolors=col)
                ax.scatter(x[m], y[m], s=size, marker=mk, zorder=3, clip_on=False, **kw)
        ax.scatter([], [], s=size, marker="*" if fixed else "o", color=col, label=plot_text(e["entry"]))  # one legend entry per entry
        if fixed:
            for xi, yi in zip(x, y):
                ax.annotate(plot_text(e["entry"]), (xi, yi), fontsize=7, xytext=(4, 3), textcoords="offset points")
    for method, style, label in (("nsga2", dict(color="0.25", marker="D"), f"NSGA-II front ({pv['search']['budget']} episodes)"),
                                 ("epsilon", dict(color="tab:purple", marker="s"), f"CMA-ES s.t. disk margin >= eps ({pv['search'].get('epsilon_episodes')} episodes)")):
        fr = sorted((p for p in pv["front"] if p.get("method", "nsga2") == method), key=lambda p: p["disk_margin"])
        if fr:
            ax.plot([p["disk_margin"] for p in fr], [p["heldout"] for p in fr], "-", lw=1.4, ms=5, zorder=4, label=plot_text(label), **style)
    lim = ((board.get("protocol") or {}).get("constraint") or {}).get("requirements", {}).get("disk_margin_min")
    ax.set_ylim(top=top)
    if lim is not None:
        ax.axvline(lim, color="tab:red", ls="--", lw=1)
        ax.text(lim, top, f" disk margin >= {lim:g}", color="tab:red", fontsize=7, va="top")
    ax.set(xlabel="certified disk margin (alpha; larger is more robust)", ylabel="held-out score, every run as it scored (lower is better)",
           title="Cost against robustness: every run (hollow: fails the requirements) and the front"
           + (f"\n{above} runs score above {top:.3g}: triangles on the top edge" if above else ""), yscale="log")  # fmt: skip
    ax.legend(fontsize=6, ncol=1, loc="upper left", bbox_to_anchor=(1.01, 1.0), frameon=False)
    fig.tight_layout()
    atomic_savefig(fig, path, dpi=110)
    plt.close(fig)
