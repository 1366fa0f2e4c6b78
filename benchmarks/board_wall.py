"""A leaderboard's wall time in this checkout and in another, run one after the other.

    python benchmarks/board_wall.py --compare-tree DIR [--profile paper] [--seeds 0]
        [--exclude sac optuna-tpe optuna-gp] [--out benchmarks/board_wall.json]

Runs ``python -m evaluation --profile PROFILE --seeds ...`` (figures off) from this checkout and
from ``--compare-tree`` (e.g. the code before a kernel change), each into a fresh temporary
directory, in turn, and writes the whole board's wall time and every job's (the runs'
``wall_time_s``), with a check that both trees gave the same cost for every run. ``--exclude``
drops tuners from the profile's list (by default the three whose time is their own computation,
not simulation: SAC's and TPE's and the GP sampler's); the profile file is read from this
checkout's ``evaluation/profiles`` (or is a path) and given to both trees unchanged otherwise.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from stewart_env.io import atomic_json  # noqa: E402


def profile_text(profile: str, exclude: list[str], seeds: list[int]) -> str:
    """The profile's TOML with ``agents`` less ``exclude`` and ``seeds`` replaced."""
    path = Path(profile) if profile.endswith(".toml") else ROOT / "evaluation" / "profiles" / f"{profile}.toml"
    text = path.read_text()
    m = re.search(r"^agents\s*=\s*\[(.*?)\]", text, re.S | re.M)
    if m is None:
        raise SystemExit(f"{path}: no agents = [...] list")
    agents = [a for a in re.findall(r'"([\w-]+)"', m.group(1)) if a not in exclude]
    text = text[: m.start()] + "agents = [" + ", ".join(f'"{a}"' for a in agents) + "]" + text[m.end() :]
    text, n = re.subn(r"^seeds\s*=\s*\[.*?\]", "seeds = [" + ", ".join(str(s) for s in seeds) + "]", text, flags=re.M | re.S)
    if n != 1:
        raise SystemExit(f"{path}: no seeds = [...] list")
    return text


def run_board(tree: Path, toml: Path, out: Path) -> dict:
    env = dict(os.environ, PYTHONPATH=str(tree))
    t = time.perf_counter()
    subprocess.run([sys.executable, "-m", "evaluation", "--profile", str(toml), "--out", str(out), "--no-progress", "--no-figures"],
                   cwd=tree, env=env, check=True, capture_output=True, text=True)  # fmt: skip
    wall = time.perf_counter() - t
    jobs = {}
    for r in sorted(out.glob("runs/*/*/seed-*/result.json")):
        d = json.loads(r.read_text())
        jobs[f"{d['agent']} seed {d['seed']}"] = {"wall_s": float(d["wall_time_s"]), "cost": float(d["cost"])}
    return {"board_wall_s": wall, "jobs": jobs}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--compare-tree", required=True, help="another checkout (e.g. the code before a change)")
    ap.add_argument("--profile", default="paper")
    ap.add_argument("--seeds", type=int, nargs="+", default=[0])
    ap.add_argument("--exclude", nargs="*", default=["sac", "optuna-tpe", "optuna-gp"])
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "board_wall.json"))
    args = ap.parse_args()
    other = Path(args.compare_tree).resolve()
    if not (other / "evaluation").is_dir():
        raise SystemExit(f"--compare-tree {args.compare_tree!r} is not a checkout of this project")
    with tempfile.TemporaryDirectory() as tmp:
        toml = Path(tmp) / f"{Path(args.profile).stem}-wall.toml"
        toml.write_text(profile_text(args.profile, args.exclude, args.seeds))
        res = {}
        for name, tree in (("this", ROOT), ("compare", other)):
            res[name] = run_board(tree, toml, Path(tmp) / f"out-{name}")
            print(f"{name:8s} {tree}: board {res[name]['board_wall_s']:.1f} s")
    a, b = res["this"]["jobs"], res["compare"]["jobs"]
    same = sorted(a) == sorted(b) and all(a[k]["cost"] == b[k]["cost"] for k in a)
    rows = {k: {"this_s": a[k]["wall_s"], "compare_s": b[k]["wall_s"], "ratio": b[k]["wall_s"] / a[k]["wall_s"] if a[k]["wall_s"] > 0 else None} for k in sorted(a) if k in b}
    for k, r in rows.items():
        print(f"  {k:28s} {r['this_s']:7.1f} s  {r['compare_s']:7.1f} s")
    out = {
        "profile": args.profile, "seeds": args.seeds, "excluded": args.exclude, "compare_tree": str(other),
        "board_wall_s": {"this": res["this"]["board_wall_s"], "compare": res["compare"]["board_wall_s"]},
        "speedup_board": res["compare"]["board_wall_s"] / res["this"]["board_wall_s"],
        "same_costs": same, "jobs": rows, "cpu_count": os.cpu_count(),
    }  # fmt: skip
    print(f"board: {out['board_wall_s']['this']:.1f} s here, {out['board_wall_s']['compare']:.1f} s in {other} (x{out['speedup_board']:.2f}); same costs: {same}")
    atomic_json(args.out, out)


if __name__ == "__main__":
    main()
