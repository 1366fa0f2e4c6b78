"""The leaderboard's outputs: Markdown, CSV, JSON and the figures, written atomically."""

from __future__ import annotations

import os

import numpy as np

from stewart_env.io import atomic_json, atomic_write
from stewart_env.io import markdown_text as _t

from .suite import METRICS


def _fmt(ie: dict, digits: int = 3) -> str:
    return f"{ie['value']:.{digits}f} [{ie['ci_low']:.{digits}f}, {ie['ci_high']:.{digits}f}]"


def leaderboard_markdown(board: dict) -> str:
    p = board["profile"]
    lines = [
        f"# Leaderboard: profile {_t(p['name'])}, machine {_t((board.get('machine') or {}).get('name', 'table1'))}",
        "",
        f"Budget {p['budget']} episodes per run on the training task ({board['protocol']['training_task']}), seeds {p['seeds']}; "
        f"every entry scored on {len(board['missions']) - 1} held-out missions (suite `{p.get('suite', 'paper')}`). "
        f"Score: eq. 16 cost divided by the `{p['reference']}` entry's cost on "
        "the same mission (lower is better; 1 = "
        + {"paper": "the paper's gains", "model": "the `model` entry's loop-shaping design, which meets the margin requirements by construction"}.get(
            p["reference"], f"the `{_t(p['reference'])}` entry") + "). Ranked by the "
        + ("group-weighted IQM of the held-out scores (below the table); " if "mission groups" in board["protocol"]["ranking"] else "IQM of the held-out scores; ")
        + "brackets are 95 % stratified-bootstrap confidence intervals.",
        "",
        "| rank | entry | kind | runs | held-out IQM | held-out median | held-out mean | training-task cost (IQM) | failures | episodes | simulated (s) | wall (s) | overhead (s) | compile (s) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    con = (board["protocol"] or {}).get("constraint")
    if con:
        lines[-2] = lines[-2].replace("| held-out IQM |", "| held-out IQM (constrained) | feasible | held-out IQM (unconstrained) |")
        lines[-1] += " --- | --- |"
        lines.insert(-3, "")
        lines.insert(-3, "The headline is the **constrained** score: a run whose delivered gains miss any stability-margin requirement of the training task "
                     f"({_requirements_text(con['requirements'])}; {con['where']}) scores, on every mission, the cost of a stroke failure at t = 0 there. "
                     "`feasible`: the share of the entry's runs whose gains meet every requirement; the unconstrained IQM scores every run as it is. "
                     "Median, mean and the rest are constrained as well.")  # fmt: skip
    for e in board["entries"]:
        h = e["heldout_normalised"]
        comp = "-" if e.get("compile_s") is None else f"{e['compile_s']:.1f}"
        extra = f" {100 * e['feasible_share']:.0f} % | {_fmt(e['heldout_normalised_unconstrained']['iqm'])} |" if con else ""
        lines.append(
            f"| {e['rank']} | {_t(e['entry'])} | {e['kind']} | {e['n_runs']} | {_fmt(h['iqm'])} |{extra} {_fmt(h['median'])} | {_fmt(h['mean'])} | "
            f"{_fmt(e['training_cost']['iqm'], 4)} | {e['failures']} | {e['episodes_used']:.0f} | {e.get('simulated_s', 0.0):.0f} | "
            f"{e['wall_time_s']:.1f} | {e.get('overhead_s', 0.0):.1f} | {comp} |"
        )
    if con:
        lines += ["", "## Certification: the delivered gains' margins", "",
                  "Medians over each entry's runs of its gains' smallest per-leg gain margin (dB) and phase margin (deg), the gain margin of all "
                  "six legs scaled together (dB), the disk margin, and the saturation share (the fraction of the training step's samples at which "
                  "a leg's command is at the force limit; fixed gains only, - for schedules). Every run's numbers are in `leaderboard.json` "
                  "(`runs`) and `leaderboard.csv`.", "",
                  "| entry | feasible | gain margin (dB) | phase margin (deg) | all-legs gain margin (dB) | disk margin | saturation share | worst requirement missed (runs) |",
                  "| --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
        for e in board["entries"]:
            c = e["certified"]
            f = lambda v, d=2: "-" if v is None else f"{v:.{d}f}"  # noqa: E731
            missed = ", ".join(f"{_t(k)} {n}" for k, n in sorted(c["worst_requirement_counts"].items())) or "-"
            lines.append(f"| {_t(e['entry'])} | {100 * e['feasible_share']:.0f} % | {f(c['gain_margin_min_db'])} | {f(c['phase_margin_min_deg'], 1)} | "
                         f"{f(c['uniform_gain_margin_db'])} | {f(c['disk_margin'], 3)} | {f(c['saturation_share'], 3)} | {missed} |")  # fmt: skip
    pv = board.get("pareto")
    if pv:
        lines += _pareto_lines(board, pv)
    noisy = [e for e in board["entries"] if e.get("training_distribution_cost")]
    if noisy:
        lines += ["", "## The training distribution: what the delivered gains cost", "",
                  "The training cost is noisy here: each run's reported cost is the inference value of what it delivers (its mean on "
                  "100 fixed training draws; a gain search delivers the winner of a selection step on common draws, docs/harness.md), "
                  "not its luckiest draw. The training-task column above is the nominal training step alone.", "",
                  "| entry | training-distribution cost (IQM over runs) |", "| --- | --- |"]  # fmt: skip
        lines += [f"| {_t(e['entry'])} | {_fmt(e['training_distribution_cost']['iqm'], 4)} |" for e in noisy]
    pr = board["protocol"]
    if pr.get("group_weights"):
        lines += ["", f"Ranking: {pr['ranking']}; each group's share of it: "
                  + ", ".join(f"{g} {100 * w:.0f} %" for g, w in pr["group_weights"].items()) + "."]
    if pr.get("sources"):
        lines += ["", "Actuator, sensor and controller of the training task from: "
                  + ", ".join(f"{k} {v}" for k, v in pr["sources"].items()) + " (a machine file's own tables win over a preset)."]
    gnames = list(dict.fromkeys(g for e in board["entries"] for g in (e.get("groups") or {})))
    if gnames:
        lines += ["", "## Mission groups: held-out IQM per group", "",
                  "Normalised as above; static sag: the sag of the gains under the static leg load at home, as a fraction of the nominal step "
                  "(median over runs; a stiffness metric, not in the ranking; - for policies).", "",
                  "| entry | " + " | ".join(gnames) + " | static sag |", "| --- |" + " --- |" * (len(gnames) + 1)]  # fmt: skip
        for e in board["entries"]:
            g = e.get("groups") or {}
            sag = e.get("static_sag")
            lines.append(f"| {_t(e['entry'])} | " + " | ".join(_fmt(g[n]) if n in g else "-" for n in gnames) + f" | {'-' if sag is None else f'{sag:.4f}'} |")
    own = [e for e in board["entries"] if e["kind"] == "learner" and e.get("budget", p["budget"]) != p["budget"]]
    if own:
        lines += ["", "Entries run at their own budget (`agent_config.<entry>.budget`), compare them at that budget in the anytime table: "
                  + ", ".join(f"{_t(e['entry'])} {e['budget']} episodes" for e in own) + "."]
    lines += ["", "Overhead: wall time not spent simulating (the tuner's own computation and the run's bookkeeping); "
              "simulated: episodes x the training task's horizon."]
    top = board["probability_of_improvement"]["top"]
    lines += ["", f"## Probability that {_t(top)} beats each entry on a held-out mission", "", "| vs | P(improvement) |", "| --- | --- |"]
    for k, v in board["probability_of_improvement"]["vs"].items():
        lines.append(f"| {_t(k)} | {_fmt(v, 2)} |")
    marks = sorted({int(k) for e in board["entries"] for k in (e.get("anytime") or {})})
    if marks:
        heading = ", ".join(str(m) for m in marks[:-1]) + (" and " if len(marks) > 1 else "") + str(marks[-1])
        lines += ["", f"## Anytime: held-out IQM after {heading} episodes", "",
                  "What each learner would deliver at that budget (its best gains or schedule so far, or its policy then; under a noisy "
                  "training task, the selection a run of that budget makes), scored on the held-out suite.", "",
                  "| entry | " + " | ".join(f"{m} episodes" for m in marks) + " |", "| --- |" + " --- |" * len(marks)]  # fmt: skip
        for e in board["entries"]:
            if e["kind"] != "learner":
                continue
            a = e.get("anytime") or {}
            lines.append(f"| {_t(e['entry'])} | " + " | ".join(_fmt(a[str(m)]) if str(m) in a else "-" for m in marks) + " |")
    ft = board.get("fixed_target") or {}
    if ft:
        T = ft["targets"]
        pick = sorted({0, len(T) // 4, len(T) // 2, (3 * len(T)) // 4, len(T) - 1})
        lines += ["", "## Fixed target: expected running time to reach a training-task cost", "",
                  f"Targets log-spaced from the median cost of random gains ({ft['random_median']:.4f}) to the best cost any run found "
                  f"({ft['best_found']:.4f}); {len(T)} in `leaderboard.json`, {len(pick)} here. ERT in episodes (COCO: unsuccessful runs count "
                  "with all the episodes they used; inf when no run reached it), successful runs in brackets. The runtime ECDF over all "
                  "(run, target) pairs is `figures/ecdf.png`."
                  + (" A run's cost here is, under this noisy training task, the inference value of what it would deliver at that budget "
                     "(trace: inference), or, for the policy learners, its best sampled episode (trace: best seen, optimistic)."
                     if any(d.get("trace") == "inference" for d in ft["entries"].values()) else ""), "",
                  "| entry | trace | " + " | ".join(f"cost <= {T[k]:.4f}" for k in pick) + " |", "| --- | --- |" + " --- |" * len(pick)]  # fmt: skip
        order = [e["entry"] for e in board["entries"] if e["entry"] in ft["entries"]]
        for a in order:
            d = ft["entries"][a]
            lines.append(f"| {_t(a)} | {d.get('trace', 'best seen')} | " + " | ".join(("inf" if not np.isfinite(d['ert'][k]) else f"{d['ert'][k]:.0f}") + f" ({d['successes'][k]}/{d['runs']})" for k in pick) + " |")
    names = [m["name"] for m in board["missions"]]
    lines += ["", "## Median cost per mission", "", "| entry | " + " | ".join(names) + " |", "| --- |" + " --- |" * len(names)]
    for e in board["entries"]:
        lines.append(f"| {_t(e['entry'])} | " + " | ".join(f"{e['per_mission'][n]['cost']:.4f}" for n in names) + " |")
    lines += ["", "## Median step metrics on the training task", "", "| entry | settling time (s) | overshoot (%) | steady-state error (mm) | peak force (kN) |", "| --- | --- | --- | --- | --- |"]
    for e in board["entries"]:
        m = e["per_mission"][names[0]]
        lines.append(f"| {_t(e['entry'])} | {m['settling_time']:.4f} | {100 * m['overshoot']:.2f} | {1e3 * m['steady_state_error']:.3f} | {m['peak_force'] / 1e3:.1f} |")
    circ = [n for n in names if n.startswith("circle")]
    lines += ["", "## Circle (eq. 17): median task-space error", "", "| entry | " + " | ".join(f"{n} max (mm)" for n in circ) + " |", "| --- |" + " --- |" * len(circ)]
    for e in board["entries"]:
        lines.append(f"| {_t(e['entry'])} | " + " | ".join(f"{1e3 * e['per_mission'][n]['task_error_max']:.4f}" for n in circ) + " |")
    v = board["versions"]
    lines += ["", "Figures: `figures/`. Everything (per-seed scores, the profile, package versions): `leaderboard.json`, `leaderboard.csv`.",
              "", "Versions: " + ", ".join(f"{k} {val}" for k, val in v.items() if val) + "."]
    lines += run_versions_lines(board.get("run_versions"))
    return "\n".join(lines) + "\n"


def _pareto_lines(board: dict, pv: dict) -> list[str]:
    """The cost-margin section: the front's points, and the best run of each entry beside them."""
    s = pv["search"]
    slope = pv.get("cost_per_0.1_disk_margin")
    out = ["", "## Cost against robustness: the front", "",
           f"Every run's held-out score (every run as it scored) against its certified disk margin is `figures/pareto.png` (and the site's chart). "
           f"The front: {s['sampler'].rsplit('.', 1)[-1]} (population {s['population']}, seed {s['seed']}) minimising the training cost and "
           f"maximising the disk margin over {pv['episodes']} episodes; {pv['front_size']} non-dominated trials, "
           f"{sum(p.get('method', 'nsga2') == 'nsga2' for p in pv['front'])} of them scored on the held-out suite and certified as a run is; "
           f"and CMA-ES subject to disk margin >= eps alone (the epsilon-constraint method) at eps = "
           f"{', '.join(f'{e:g}' for e in s.get('epsilon_levels') or [])}, {s.get('epsilon_episodes')} episodes in all, each delivered gain set "
           "scored the same way. "
           + ("" if slope is None else f"Along the front's points that no other beats on both axes (marked), each 0.1 of disk margin costs "
                                       f"{slope:+.3f} in held-out score. ")
           + "Under a noisy training task NSGA-II's training costs are single draws.", "",
           "| method | disk margin | held-out score | training cost | passes the requirements | non-dominated |", "| --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    def method(p: dict) -> str:
        return "NSGA-II" if p.get("method", "nsga2") == "nsga2" else f"CMA-ES, eps {p.get('level'):g}"

    out += [f"| {method(p)} | {p['disk_margin']:.3f} | {p['heldout']:.3f} | {p['training_cost']:.4f} | {'yes' if p['passes'] else 'no'} | "
            f"{'yes' if p.get('non_dominated') else ''} |" for p in pv["front"]]  # fmt: skip
    best: dict[str, dict] = {}
    for p in pv["runs"]:
        if p["entry"] not in best or p["heldout"] < best[p["entry"]]["heldout"]:
            best[p["entry"]] = p
    out += ["", "Each entry's run with the best held-out score, for comparison:", "",
            "| entry | seed | disk margin | held-out score | passes |", "| --- | --- | --- | --- | --- |"]  # fmt: skip
    out += [f"| {_t(a)} | {p['seed']} | {p['disk_margin']:.3f} | {p['heldout']:.3f} | {'yes' if p['passes'] else 'no'} |"
            for a, p in sorted(best.items(), key=lambda kv: kv[1]["heldout"])]  # fmt: skip
    return out


def _requirements_text(limits: dict) -> str:
    from stewart_env.requirements import REQUIREMENT_LIMITS

    out = []
    for k, v in limits.items():
        kind, what, unit = REQUIREMENT_LIMITS[k]
        out.append(f"{what} {'>=' if kind == 'min' else '<='} {v:g}{(' ' + unit) if unit and unit != '1' else ''}")
    return ", ".join(out)


def run_versions_lines(rv: dict | None) -> list[str]:
    """What the report says of runs made with other library versions than the board's (none
    when every run recorded the board's versions)."""
    if not rv:
        return []
    out = []
    for lib, d in rv.get("differ", {}).items():
        runs = "; ".join(f"{ver} in {len(names)} run(s) ({', '.join(names[:3])}{', ...' if len(names) > 3 else ''})" for ver, names in d["runs"].items())
        out.append(f"**Runs made with another {lib}** than this board's {d['now']}: {runs}; their numbers may not reproduce here.")
    if rv.get("not_recorded"):
        n = rv["not_recorded"]
        out.append(f"{len(n)} run(s) recorded no library versions (made before runs recorded them): {', '.join(n[:3])}{', ...' if len(n) > 3 else ''}.")
    return ["", *out] if out else []


CSV_FIELDS = ("entry", "seed", "mission", "group", *METRICS, "normalised_cost", "failure", "episodes_used", "wall_time_s", "machine")


def leaderboard_csv(board: dict) -> str:
    import csv
    import io

    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    from .board import CERTIFICATE_COLUMNS

    fields = CSV_FIELDS + (CERTIFICATE_COLUMNS if (board.get("protocol") or {}).get("constraint") else ())
    w.writerow(fields)
    machine = (board.get("machine") or {}).get("name", "table1")
    for r in board["runs"]:
        r = {**r, "machine": machine}
        w.writerow([("" if r[k] is None else repr(r[k]) if isinstance(r[k], float) else r[k]) for k in fields])
    return buf.getvalue()


def write_outputs(board: dict, out: str, *, figures: bool = True, runs_root: str | None = None) -> None:
    os.makedirs(out, exist_ok=True)
    atomic_write(os.path.join(out, "leaderboard.md"), leaderboard_markdown(board).encode())
    atomic_json(os.path.join(out, "leaderboard.json"), board.to_dict() if hasattr(board, "to_dict") else board)
    atomic_write(os.path.join(out, "leaderboard.csv"), leaderboard_csv(board).encode())
    if figures:
        from .figures import leaderboard_figures

        leaderboard_figures(board, os.path.join(out, "figures"))
