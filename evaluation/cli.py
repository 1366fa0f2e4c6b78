"""``python -m evaluation [run] --profile quick|paper|FILE``, ``python -m evaluation paper-figures`` and ``python -m evaluation site``."""

from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    from stewart_env.io import seed_arg

    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "paper-figures":
        from .reproduction import main as repro

        return repro(argv[1:])
    if argv and argv[0] == "site":
        from .site import main as site

        return site(argv[1:])
    if argv and argv[0] == "run":
        argv = argv[1:]
    ap = argparse.ArgumentParser(prog="python -m evaluation", description="Run a leaderboard profile and write results/leaderboard.{md,json,csv} and figures.")
    ap.add_argument("--profile", default="quick", help="profile name (quick, paper) or a TOML file")
    ap.add_argument("--out", help="output directory (default: results/ for the paper profile, results/<profile>/ otherwise)")
    ap.add_argument("--backend", choices=("local", "ray"), default="local")
    ap.add_argument("--address", help="Ray cluster address (with --backend ray)")
    ap.add_argument("--workers", type=int, help="local processes or Ray CPUs (default: the profile's)")
    ap.add_argument("--budget", type=int, help="override the profile's budget")
    ap.add_argument("--seeds", type=seed_arg, nargs="+", help="override the profile's seeds (integers in [0, 2**32 - 1])")
    ap.add_argument("--no-progress", action="store_true")
    ap.add_argument("--no-figures", action="store_true")
    ap.add_argument("--overwrite", action="store_true", help="replace the board of another profile in --out (default: refuse)")
    ap.add_argument("--rerun-stale", action="store_true", help="rerun finished runs whose budget, options or task differ from the profile's (default: refuse)")
    a = ap.parse_args(argv)
    if a.workers is not None and a.workers < 1:
        ap.error(f"--workers must be >= 1, got {a.workers}")
    from agents.run import check_run_args

    check_run_args(ap, a.budget, a.out)
    from agents.run import cli_call

    from .harness import JobFailed, load_profile, run_profile

    def work():
        prof = load_profile(a.profile)
        if a.budget is not None:
            prof.budget = a.budget
            prof.name = f"{prof.name}-b{a.budget}"
        if a.seeds is not None:
            prof.seeds = a.seeds
        if a.out is None:
            import os

            a.out = "results" if prof.name == "paper" else os.path.join("results", prof.name)
        return run_profile(
            prof, a.out, backend=a.backend, address=a.address, workers=a.workers, progress=not a.no_progress,
            figures=not a.no_figures, rerun_stale=a.rerun_stale, overwrite=a.overwrite,
        )  # fmt: skip

    status, board = cli_call(work, exits={JobFailed: 4})
    if status:
        return status
    from .harness import leaderboard_markdown

    print(leaderboard_markdown(board).split("\n## ")[0])
    print(f"wrote {a.out}/leaderboard.md, leaderboard.json, leaderboard.csv" + ("" if a.no_figures else f" and {a.out}/figures/"))
    return 0
