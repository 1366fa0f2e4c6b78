"""What searching subject to the margin requirements costs and buys: each gain search run with
``constraint=True`` and without, side by side on Table I's realistic task (the same seed and
budget), its wall time and what it delivers (the cost, whether the gains meet the machine's
default requirements, their disk margin).

    python benchmarks/constrained_search.py [--agents cmaes,...] [--budget N] [--seeds 0 1] [--out FILE]

Writes ``benchmarks/constrained_search.json``. The machines here are shared and noisy: the wall
time ratio is measured pair by pair (constrained, then unconstrained, per seed) and only it is
meant to carry over.
"""

from __future__ import annotations

import argparse
import time
import warnings

import numpy as np

from agents import make_tuner
from stewart_env.envs.task import TaskConfig
from stewart_env.io import atomic_json

from _machine import machine as machine_info  # benchmarks/_machine.py

CONFIGS = {"cmaes": {}, "ga": {}, "random": {}, "scipy-de": {}, "optuna-tpe": {}, "optuna-cmaes": {}, "nevergrad": {}}


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--agents", default=",".join(CONFIGS))
    ap.add_argument("--budget", type=int, default=600)
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1])
    ap.add_argument("--out", default="benchmarks/constrained_search.json")
    args = ap.parse_args(argv)
    env = {"preset": "realistic"}
    task = TaskConfig.build(**env)
    check = task.margin_constraint()
    make_tuner("cmaes").run(11, seed=99, env_kwargs=env)  # compile the kernels first
    out = {"machine": machine_info(), "task": env, "budget": args.budget, "seeds": args.seeds, "requirements": task.requirements.limits, "agents": {}}
    for agent in args.agents.split(","):
        rows = []
        for seed in args.seeds:
            row = {"seed": seed}
            for label, cfg in (("constrained", {**CONFIGS.get(agent, {}), "constraint": True}), ("unconstrained", dict(CONFIGS.get(agent, {})))):
                t = time.perf_counter()
                with warnings.catch_warnings():
                    warnings.simplefilter("ignore")
                    r = make_tuner(agent, cfg).run(args.budget, seed=seed, env_kwargs=env)
                wall = time.perf_counter() - t
                c = check.evaluate(r.kp, r.kd)
                row[label] = {"wall_s": wall, "cost": float(r.cost), "episodes": int(r.episodes_used), "feasible": bool(c["feasible"]),
                              "violation": float(c["constraint_violation"]), "disk_margin": float(c["margins"].get("disk_margin", np.nan)),
                              "phase_margin_min_deg": float(c["margins"]["phase_margin_min_deg"])}  # fmt: skip
            row["wall_ratio"] = row["constrained"]["wall_s"] / row["unconstrained"]["wall_s"]
            rows.append(row)
            print(f"{agent} seed {seed}: constrained cost {row['constrained']['cost']:.4f} (feasible {row['constrained']['feasible']}, "
                  f"disk {row['constrained']['disk_margin']:.3f}) in {row['constrained']['wall_s']:.1f} s; unconstrained {row['unconstrained']['cost']:.4f} "
                  f"(feasible {row['unconstrained']['feasible']}, disk {row['unconstrained']['disk_margin']:.3f}) in {row['unconstrained']['wall_s']:.1f} s; "
                  f"time x{row['wall_ratio']:.2f}", flush=True)  # fmt: skip
        out["agents"][agent] = {"runs": rows, "median_wall_ratio": float(np.median([r["wall_ratio"] for r in rows])),
                                "feasible_constrained": sum(r["constrained"]["feasible"] for r in rows),
                                "feasible_unconstrained": sum(r["unconstrained"]["feasible"] for r in rows)}  # fmt: skip
        atomic_json(args.out, out)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
