"""How the tuners meet the multi protocol's noisy training cost, measured.

    python benchmarks/noise_handling.py [--work DIR] [--out benchmarks/noise_handling.json]

Under ``--profile realistic-multi`` every training episode draws its own mission, payload and
machine variation, so the cost of a gain set is a random variable. This runs small leaderboards
on that training distribution (600 episodes, seeds 0-2, the held-out suite ``realistic``, the
paper's gains as the reference) that differ only in how a tuner meets the noise: CMA-ES's
population size, and re-evaluation (``reevaluations = r``, an option of every ask/tell tuner:
each candidate scored on r draws and told their mean) for CMA-ES, scipy's differential evolution
and Optuna's TPE. Each board is a directory under ``--work``; a board already there resumes (its
finished runs are kept), so a rerun only summarises. The summary is the group-weighted held-out
IQM with its 95 % bootstrap interval, per configuration.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

from stewart_env.io import atomic_json

HEADER = """description = "noise study: {agent} {desc}, multi protocol, 600 episodes"
budget = 600
seeds = [0, 1, 2]
agents = ["{agent}"]
fixed = ["paper"]
reference = "paper"
workers = 1
bootstrap_reps = 1000
suite = "realistic"

[train_env]
preset = "realistic"
distribution = "train"

[train_env.randomise]
platform_mass_scale = [0.8, 1.25]
platform_inertia_scale = [0.5, 2.0]
leg_mass_scale = [0.8, 1.25]
force_limit = [3300.0, 5500.0]
time_constant = [0.004, 0.012]

[agent_config.{agent}]
{options}
"""

# name: (agent, options)
CONFIGS = {
    "pop44_r1": ("cmaes", {"popsize": 44}),  # reevaluations 1, the default (left out: a run's options omit it)
    "pop44_r2": ("cmaes", {"popsize": 44, "reevaluations": 2}),
    "pop44_r4": ("cmaes", {"popsize": 44, "reevaluations": 4}),
    "pop11_r4": ("cmaes", {"popsize": 11, "reevaluations": 4}),
    "de_r1": ("scipy-de", {}),
    "de_r2": ("scipy-de", {"reevaluations": 2}),
    "tpe_r1": ("optuna-tpe", {}),
    "tpe_r2": ("optuna-tpe", {"reevaluations": 2}),
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--work", default="noise-study", help="where the boards go (one directory each)")
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "noise_handling.json"))
    args = ap.parse_args()
    os.makedirs(args.work, exist_ok=True)
    res: dict = {"budget": 600, "seeds": [0, 1, 2], "protocol": "multi (the realistic-multi training distribution)", "configs": {}}
    for name, (agent, opts) in CONFIGS.items():
        prof = os.path.join(args.work, f"{name}.toml")
        with open(prof, "w") as f:
            f.write(HEADER.format(agent=agent, desc=", ".join(f"{k} {v}" for k, v in opts.items()) or "defaults", options="\n".join(f"{k} = {v}" for k, v in opts.items())))
        out = os.path.join(args.work, f"out_{name}")
        subprocess.run([sys.executable, "-m", "evaluation", "--profile", prof, "--out", out, "--no-progress"], check=True)
        board = json.load(open(os.path.join(out, "leaderboard.json")))
        row = next(e for e in board["entries"] if e["entry"] == agent)
        iqm = row["heldout_normalised"]["iqm"]
        res["configs"][name] = {"agent": agent, "options": opts, "held_out_iqm": iqm["value"], "held_out_iqm_ci": [iqm["ci_low"], iqm["ci_high"]]}
        print(f"{name:10s} {agent:11s} {json.dumps(opts):40s} held-out IQM {iqm['value']:.3f} [{iqm['ci_low']:.3f}, {iqm['ci_high']:.3f}]")
    atomic_json(args.out, res)


if __name__ == "__main__":
    main()
