"""The paper-size GA run (population 100, 30 generations = 3000 episodes): wall time, and the
converged gains and cost beside the paper's published gains scored by the same model and cost.

    python benchmarks/ga_paper.py [--seeds 3] [--out benchmarks/ga_paper.json]
"""

from __future__ import annotations

import argparse
import json
import os
import time

import numpy as np

from agents import make_tuner
from stewart_env import PAPER_GAINS


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "ga_paper.json"))
    a = ap.parse_args()
    paper = make_tuner("paper").run(1, seed=0)
    runs = []
    for s in range(a.seeds):
        t = time.perf_counter()
        r = make_tuner("ga").run(3000, seed=s)
        runs.append({"seed": s, "wall_time_s": time.perf_counter() - t, "cost": r.cost, "kp": r.kp, "kd": r.kd,
                     "best_by_generation": [h["best_cost"] for h in r.history]})
    print(f"{'':10s}{'cost':>9s}  {'wall s':>7s}  Kp (1e5 N/m)                          Kd (1e4 N s/m)")
    print(f"{'paper':10s}{paper.cost:9.4f}  {'':>7s}  {np.round(np.array(PAPER_GAINS[0]) / 1e5, 3)}  {np.round(np.array(PAPER_GAINS[1]) / 1e4, 3)}")
    for r in runs:
        print(f"{'GA s' + str(r['seed']):10s}{r['cost']:9.4f}  {r['wall_time_s']:7.2f}  {np.round(np.array(r['kp']) / 1e5, 3)}  {np.round(np.array(r['kd']) / 1e4, 3)}")
    out = {"paper_gains_cost": paper.cost, "runs": runs}
    tmp = a.out + ".tmp"
    with open(tmp, "w") as f:
        json.dump(out, f, indent=2)
    os.replace(tmp, a.out)


if __name__ == "__main__":
    main()
