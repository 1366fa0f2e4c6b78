"""How the eq. 16 weights were found: both terms of the same magnitude (the paper's rule).

    python benchmarks/calibrate_weights.py [--n 2000] [--seed 2026]

Samples gain sets log-uniformly in the Table I box, simulates the nominal task (0.1 m leg step,
1 s, no gravity compensation) and prints the medians of the normalised IAE and of the settling
time over the settled responses; w1 = 1 / median IAE and w2 = 1 / median settling time.
"""

import argparse
import json

import numpy as np

from stewart_env import StewartModel, missions, simulate_batch


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=2000)
    ap.add_argument("--seed", type=int, default=2026)
    a = ap.parse_args()
    model = StewartModel.table1()
    rng = np.random.default_rng(a.seed)
    K, D = 10 ** rng.uniform(4, 6, (a.n, 6)), 10 ** rng.uniform(3, 5, (a.n, 6))
    res = simulate_batch(model, K, D, missions.leg_step(model, 0.1), t_end=1.0)
    s = [r.metrics for r in res if r.metrics["settled"]]
    iae = float(np.median([m["iae"] for m in s]))
    ts = float(np.median([m["settling_time"] for m in s]))
    out = {"n": a.n, "seed": a.seed, "settled": len(s), "median_iae": iae, "median_settling_time": ts, "w1": 1 / iae, "w2": 1 / ts}
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
