"""How long building a leaderboard from finished runs takes, in this checkout and in another.

    python benchmarks/board_build.py --compare-tree DIR [--boards results results/realistic ...]
        [--out benchmarks/board_build.json]

For each committed board (a folder of ``results/`` with a ``leaderboard.json`` and its ``runs/``),
builds the board from the committed runs with this checkout's code and with ``--compare-tree``'s
(e.g. the code before a change), each in its own process, one after the other, and writes the
time of ``build_leaderboard`` (the scores, aggregates, bootstrap intervals, curves, probability of
improvement and fixed-target tables; no jobs run, no figures) and whether the two boards are
byte-identical as JSON (``versions`` included: both run in this environment).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from stewart_env.io import atomic_json  # noqa: E402

# run in a fresh process with PYTHONPATH set to the tree: builds one board, prints its build time
BUILD = """
import json, os, sys, time
from evaluation.board import build_leaderboard
from evaluation.profile import load_profile
from stewart_env.io import atomic_json
board_dir, out = sys.argv[1], sys.argv[2]
prof = load_profile(json.load(open(os.path.join(board_dir, "leaderboard.json")))["profile"]["name"])
runs = os.path.join(board_dir, "runs", prof.name)
t = time.perf_counter()
b = build_leaderboard(prof, runs if os.path.isdir(runs) else os.path.join(board_dir, "runs"))
print(time.perf_counter() - t)
atomic_json(out, b.to_dict())
"""


def build(tree: Path, board_dir: Path, out: Path) -> tuple[float, str]:
    env = dict(os.environ, PYTHONPATH=str(tree))
    p = subprocess.run([sys.executable, "-c", BUILD, str(board_dir), str(out)], cwd=tree, env=env, check=True, capture_output=True, text=True)
    return float(p.stdout.strip().splitlines()[-1]), hashlib.sha256(out.read_bytes()).hexdigest()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--compare-tree", required=True, help="another checkout (e.g. the code before a change)")
    ap.add_argument("--boards", nargs="+", default=["results", "results/realistic", "results/realistic-multi"])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "board_build.json"))
    args = ap.parse_args()
    other = Path(args.compare_tree).resolve()
    if not (other / "evaluation").is_dir():
        raise SystemExit(f"--compare-tree {args.compare_tree!r} is not a checkout of this project")
    rows = {}
    with tempfile.TemporaryDirectory() as tmp:
        for board in args.boards:
            d = (ROOT / board).resolve()
            if not (d / "leaderboard.json").is_file():
                raise SystemExit(f"{board}: no leaderboard.json")
            key = board.replace("/", "_")
            (t_this, h_this), (t_other, h_other) = build(ROOT, d, Path(tmp) / f"{key}-this.json"), build(other, d, Path(tmp) / f"{key}-other.json")
            board_json = json.loads((d / "leaderboard.json").read_text())
            rows[board] = {
                "entries": len(board_json["entries"]), "runs": len(board_json["runs"]), "bootstrap_reps": board_json["profile"]["bootstrap_reps"],
                "build_s": {"this": t_this, "compare": t_other}, "speedup": t_other / t_this, "identical_json": h_this == h_other,
            }  # fmt: skip
            print(f"{board:26s} {t_this:7.1f} s here, {t_other:7.1f} s in {other.name} (x{t_other / t_this:.1f}); identical JSON: {h_this == h_other}", flush=True)
    atomic_json(args.out, {"compare_tree": str(other), "boards": rows, "cpu_count": os.cpu_count()})


if __name__ == "__main__":
    main()
