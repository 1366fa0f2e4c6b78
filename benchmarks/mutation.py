"""The mutation drive: one-line mutants of the engineer's tool, the harness and the site, each run
against the tests that should catch it.

    python benchmarks/mutation.py [--only ID ...] [--json benchmarks/mutation.json]

Each mutant replaces one exact line fragment in one file (it must occur exactly once), runs its
tests (``python -m pytest -x -q`` on the named test files or node ids), and puts the file back
whatever happens. A mutant is *caught* when the tests fail, *survived* when they pass. The list is
the drive of the fault-injection issue (48 mutants of the newest modules; its 35 survivors listed
there), written out with the tests that now pin each rule. Run it on a clean checkout: it edits
the working tree in place (and restores it), so nothing else may run from it meanwhile.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

P = "tests/test_rules_pinned.py"
LIN = "tests/test_linear.py::test_the_margins_are_their_textbook_definitions"
UE = "tests/test_user_errors.py"
HN = "tests/test_hostile_names.py"

#: (id, file, the fragment, its mutation, the tests)
MUTANTS: list[tuple[str, str, str, str, list[str]]] = [
    # stewart_env/linear.py
    ("linear-gm-db-10log", "stewart_env/linear.py", "float(20 * np.log10(g))", "float(10 * np.log10(g))", [LIN]),
    ("linear-pm-largest", "stewart_env/linear.py", "k = int(np.argmin(np.abs(pm)))", "k = int(np.argmax(np.abs(pm)))", [LIN]),
    ("linear-grid-half-nyquist", "stewart_env/linear.py", "top = 0.9999 * np.pi / cl.period", "top = 0.5 * np.pi / cl.period", [LIN]),
    ("linear-reduction-farthest", "stewart_env/linear.py", '"gain_reduction_margin": float(down.max())', '"gain_reduction_margin": float(down.min())',
     ["tests/test_linear.py::test_a_conditionally_stable_loop_has_the_nearest_critical_factors_as_its_margins"]),
    ("linear-poles-times-T", "stewart_env/linear.py", "return np.log(ev.astype(complex)) / self.period", "return np.log(ev.astype(complex)) * self.period", [LIN]),
    ("linear-disk-skew-1", "stewart_env/linear.py", "skew=0.0)", "skew=1.0)", [LIN]),
    ("linear-gm-above-one", "stewart_env/linear.py", "up = gm[gm > 1.0]", "up = gm[gm > 0.0]", ["tests/test_linear.py"]),
    # agents/certificate.py
    ("cert-worst-is-best", "agents/certificate.py", 'pick = max if kind == "max" else min', 'pick = min if kind == "max" else max', [P]),
    ("cert-failure-ignored", "agents/certificate.py", "ok = None if limit_v is None else (met and not failed)", "ok = None if limit_v is None else met", [P]),
    ("cert-poses-30pc", "agents/certificate.py", "d, a = 0.2 * S, 0.2 * S / rp", "d, a = 0.3 * S, 0.3 * S / rp", [P]),
    ("cert-payloads-0.4", "agents/certificate.py", "return [0.0, 0.5 * machine.task.max_payload, machine.task.max_payload]",
     "return [0.0, 0.4 * machine.task.max_payload, machine.task.max_payload]", [P]),
    ("cert-overshoot-102", "agents/certificate.py", '"overshoot": float(max(0.0, y.max() - 1.0))', '"overshoot": float(max(0.0, y.max() - 1.02))', [P]),
    # stewart_env/requirements.py
    ("req-disk-bound-1", "stewart_env/requirements.py", 'if k == "disk_margin_min" and not 0 < v <= 2:', 'if k == "disk_margin_min" and not 0 < v <= 1:', [UE, "tests/test_engineer.py"]),
    ("req-pm-90", "stewart_env/requirements.py", "not PHASE_MARGIN_RAD_LIMIT < v < 180:", "not PHASE_MARGIN_RAD_LIMIT < v < 90:", [UE, "tests/test_engineer.py"]),
    ("req-fraction-10", "stewart_env/requirements.py", 'if k in ("overshoot_max", "peak_force_fraction_max") and not 0 < v <= 1:',
     'if k in ("overshoot_max", "peak_force_fraction_max") and not 0 < v <= 10:', [UE]),
    ("req-disk-never-checked", "agents/certificate.py", '"disk_margin_min": lambda pt: (pt.get("disk_margin"), None),', '"disk_margin_min": lambda pt: (None, None),', [P]),
    # agents/export.py
    ("export-ideal-force-0", "agents/export.py", "f\"force_limit = {'Inf' if flim is None", "f\"force_limit = {'0' if flim is None", [P]),
    ("export-delay-from-noise", "agents/export.py", "f\"sensor_delay = {float(getattr(sensor, 'delay', 0.0))!r};", "f\"sensor_delay = {float(getattr(sensor, 'length_noise', 0.0))!r};", [P]),
    ("export-matlab-quote", "agents/export.py", 'run.append("\'\'" if c == "\'" else c)', "run.append(c)", [HN]),
    # evaluation/stats.py, board.py, suite.py
    ("stats-weights-per-column", "evaluation/stats.py", "return {n: 1.0 / len(names) for n in names}", "return {n: 1.0 / len(groups) for n in names}", [P]),
    ("stats-median-of-groups", "evaluation/stats.py", "fn = lambda x, f=f: float(np.mean([f(x[:, c]) for c in cols]))", "fn = lambda x, f=f: float(np.median([f(x[:, c]) for c in cols]))", [P]),
    ("board-groups-shifted", "evaluation/board.py", "groups = [g for _, g, _ in suite_for(profile.suite, profile.machine)][1:]",
     "groups = [g for _, g, _ in suite_for(profile.suite, profile.machine)][:-1]", [P]),
    ("suite-realistic-per-mission", "evaluation/suite.py", 'SUITE_AGGREGATE = {"paper": "missions", "realistic": "groups"}',
     'SUITE_AGGREGATE = {"paper": "missions", "realistic": "missions"}', [P]),
    # evaluation/site.py
    ("site-tune-title", "evaluation/site.py", "return f'<h1 id=\"title\">Tune report: {html.escape(t[\"slug\"])}</h1>", "return f'<h1 id=\"title\">Tune report: {t[\"slug\"]}</h1>", [HN]),
    ("site-track-order", "evaluation/site.py", '"order": (0 if str(rel) == "." else 1 if track == "realistic" else 2, slug)', '"order": (0 if str(rel) == "." else 2 if track == "realistic" else 1, slug)', [P]),
    ("site-track-and", "evaluation/site.py", 'track = "realistic" if prof.get("suite") == "realistic" or train.get("preset") == "realistic" else "paper"',
     'track = "realistic" if prof.get("suite") == "realistic" and train.get("preset") == "realistic" else "paper"', [P]),
    ("site-run-folders", "evaluation/site.py", 'if "runs" in rel.parts or "site" in rel.parts[:1]:', 'if "site" in rel.parts[:1]:', [P]),
    ("site-raw-html", "evaluation/site.py", '    md.inlinePatterns.deregister("html")\n', "", [HN]),
    # stewart_env/envs/task.py: the train distribution
    ("task-mix-0.6", "stewart_env/envs/task.py", "        if u >= 0.4:\n", "        if u >= 0.6:\n", [P]),
    ("task-gravity-0.5", "stewart_env/envs/task.py", 'out["gravity_compensation"] = bool(rng.random() < 0.25)', 'out["gravity_compensation"] = bool(rng.random() < 0.5)', [P]),
    ("task-subset-6", "stewart_env/envs/task.py", "k = int(rng.integers(1, 6))", "k = int(rng.integers(1, 7))", [P]),
    # stewart_env/machine.py and model.py: plausibility rules
    ("machine-damping-1e-4", "stewart_env/machine.py", "MIN_DAMPING_RATIO = 1e-3", "MIN_DAMPING_RATIO = 1e-4", [P]),
    ("machine-rk4-1.5", "stewart_env/machine.py", "if not np.all(R <= 1.0 + 1e-12):", "if not np.all(R <= 1.5):", [P]),
    ("machine-sag-halved", "stewart_env/machine.py", "if kp_hi * A < F:", "if kp_hi * A < 0.5 * F:", [P]),
    ("machine-period-x10", "stewart_env/machine.py", "MAX_PERIOD_HORIZONS = 100.0", "MAX_PERIOD_HORIZONS = 1000.0", [P]),
    ("machine-amplitude-2", "stewart_env/machine.py", "AMPLITUDE_FRACTIONS = (1e-4, 1.0)", "AMPLITUDE_FRACTIONS = (1e-4, 2.0)", [P]),
    ("machine-timescale-100", "stewart_env/machine.py", "TIME_SCALE_FACTOR = 10.0", "TIME_SCALE_FACTOR = 100.0", [P]),
    ("model-radius-100", "stewart_env/model.py", "JOINT_RADIUS_RANGE = (2e-3, 10.0)", "JOINT_RADIUS_RANGE = (2e-3, 100.0)", [P]),
    ("model-density-1e6", "stewart_env/model.py", "DENSITY_RANGE = (0.1, 1e5)", "DENSITY_RANGE = (0.1, 1e6)", [P]),
    # this drive's own additions: the soundness fixes
    ("selection-argmax", "agents/selection.py", "return int(np.argmin(np.asarray(costs, float).mean(axis=1)))", "return int(np.argmax(np.asarray(costs, float).mean(axis=1)))", ["tests/test_selection.py"]),
    ("selection-no-crn", "agents/base.py", "np.repeat(np.stack(cands), m, axis=0), seeds * k)", "np.repeat(np.stack(cands), m, axis=0), list(range(seeds[0], seeds[0] + k * m)))", ["tests/test_selection.py"]),
    ("vector-group-masses-only", "stewart_env/envs/vector.py", "groups.setdefault((env.task.draw_key, masses), []).append(i)", "groups.setdefault(masses, []).append(i)", ["tests/test_envs.py::test_vector_env_groups_slots_by_their_whole_setup"]),
    ("checkpoint-digest-pickle-only", "agents/checkpoint.py", 'return hashlib.sha256(json.dumps(rest, allow_nan=False, separators=(",", ":")).encode() + b"\\n" + blob).hexdigest()',
     "return hashlib.sha256(blob).hexdigest()", ["tests/test_fault_injection.py::test_a_crafted_checkpoint_runs_no_code_before_its_identity_and_digest_are_checked"]),
    ("toml-del-unescaped", "stewart_env/files.py", "if ord(c) < 0x20 or ord(c) == 0x7F else c)", "if ord(c) < 0x20 else c)", [HN]),
    ("sb3-env-seed", "agents/ppo.py", "        model.get_env().seed(env_seed)\n", "", ["tests/test_protocols.py::test_learners_train_on_reset_seeds_apart_from_the_held_out_ones"]),
    ("profile-name-path", "evaluation/profile.py", 'PROFILE_NAME = r"[A-Za-z0-9][A-Za-z0-9._-]*"', 'PROFILE_NAME = r".*"', [UE]),
    ("reset-options-ignored", "stewart_env/envs/base.py", "        if \"payload\" in opts:\n            episode = self.task.episode(opts[\"payload\"], episode.domain)\n", "", [UE]),
    ("budget-unbounded", "agents/base.py", "MAX_BUDGET = 10_000_000", "MAX_BUDGET = 10**40", [UE]),
]


def run_mutant(mid: str, path: str, old: str, new: str, tests: list[str], timeout: float) -> dict:
    f = ROOT / path
    text = f.read_text()
    n = text.count(old)
    if n != 1:
        return {"id": mid, "file": path, "status": "not applied", "why": f"the fragment occurs {n} times"}
    t = time.perf_counter()
    try:
        f.write_text(text.replace(old, new, 1))
        env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
        try:
            r = subprocess.run([sys.executable, "-m", "pytest", "-x", "-q", "-p", "no:cacheprovider", *tests], cwd=ROOT, env=env,
                               capture_output=True, text=True, timeout=timeout)  # fmt: skip
            status = "survived" if r.returncode == 0 else "caught"
            tail = (r.stdout + r.stderr).strip().splitlines()[-1:] or [""]
        except subprocess.TimeoutExpired:
            status, tail = "caught (timeout)", [f"no result in {timeout:g} s"]
    finally:
        f.write_text(text)
    return {"id": mid, "file": path, "status": status, "tests": tests, "seconds": round(time.perf_counter() - t, 1), "last_line": tail[0]}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", nargs="+", metavar="ID", help="run these mutants only")
    ap.add_argument("--json", default=str(ROOT / "benchmarks" / "mutation.json"), help="where to write the results")
    ap.add_argument("--timeout", type=float, default=600.0, help="seconds per mutant's tests")
    a = ap.parse_args(argv)
    known = {m[0] for m in MUTANTS}
    if a.only and set(a.only) - known:
        ap.error(f"unknown mutant(s) {sorted(set(a.only) - known)}; known: {sorted(known)}")
    dirty = subprocess.run(["git", "status", "--porcelain", "--", *{m[1] for m in MUTANTS}], cwd=ROOT, capture_output=True, text=True).stdout.strip()
    if dirty:
        ap.error(f"the files the drive mutates have uncommitted changes; commit or stash them first:\n{dirty}")
    out = []
    for m in MUTANTS:
        if a.only and m[0] not in a.only:
            continue
        r = run_mutant(*m, timeout=a.timeout)
        out.append(r)
        print(f"{r['status']:>16}  {r['id']:<32} {r.get('seconds', '')} s  {r.get('last_line', r.get('why', ''))}", flush=True)
    caught = sum(r["status"].startswith("caught") for r in out)
    print(f"{caught} of {len(out)} mutants caught")
    from stewart_env.io import atomic_json

    atomic_json(a.json, {"caught": caught, "mutants": len(out), "results": out})
    return 0


if __name__ == "__main__":
    sys.exit(main())
