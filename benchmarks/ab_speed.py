"""A/B speed of two checkouts of this project, side by side in one run (for a refactor that must
lose no speed).

    python benchmarks/ab_speed.py --base DIR [--new DIR] [--rounds N] [--seconds S] [--out FILE]

Two worker processes import the package from ``--base`` and ``--new`` (default: this checkout)
and time the same items in turn, item by item, for ``--rounds`` rounds: the simulator
(``simulate`` ideal and under the realistic preset, ``simulate_batch`` of 64, a gain-changing
``Rollout`` in 10 ms intervals) and the envs (one StewartGainSchedule-v1 step, a step of its native
vector env with 64 envs, a StewartPD-v1 episode). The machines here are shared and drift, so each
ratio new/base is taken within a round and the figures reported are the medians over the rounds.
Rates are calls per wall second.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import subprocess
import sys
import time

from stewart_env.io import atomic_json

_WORKER = r"""
import sys, time, json
sys.path.insert(0, sys.argv[1])
import numpy as np, gymnasium as gym
from gymnasium.vector import AutoresetMode
import stewart_env
from stewart_env import PAPER_GAINS, StewartModel, gains_to_action, missions, simulate, simulate_batch, simulator
assert stewart_env.__file__.startswith(sys.argv[1]), stewart_env.__file__
m = StewartModel.table1(); mis = missions.leg_step(m, 0.1); kp, kd = PAPER_GAINS
real = dict(actuator={"force_limit": 4400.0, "time_constant": 0.0064}, control_period=0.001,
            sensor={"length_noise": 1e-6, "rate_noise": 1e-4, "delay": 0.001})
K, D = np.tile(kp, (64, 1)), np.tile(kd, (64, 1))
act = gains_to_action(kp, kd)
Roll = getattr(simulator, "Rollout", None)
def rollout():
    if Roll is not None and hasattr(Roll, "set_gains"):
        r = Roll(m, mis, t_end=1.0)
        while not r.done:
            r.advance(10, kp, kd)
    else:
        r = simulator.ClosedLoopRollout(m, mis, t_end=1.0)
        while not r.done:
            r.advance(kp, kd, 10)
def stepper(env, a):
    env.reset(seed=0)
    def one():
        _, _, te, tr, _ = env.step(a)
        if np.any(te) or np.any(tr):
            pass
    return one
env = gym.make("StewartGainSchedule-v1")
venv = gym.make_vec("StewartGainSchedule-v1", num_envs=64, vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.SAME_STEP)
pd = gym.make("StewartPD-v1")
items = {
    "simulate": lambda: simulate(m, kp, kd, mis, t_end=1.0, record=False),
    "simulate_realistic": lambda: simulate(m, kp, kd, mis, t_end=1.0, record=False, **real),
    "simulate_batch_64": lambda: simulate_batch(m, K, D, mis, t_end=1.0),
    "rollout_10ms": rollout,
    "schedule_env_step": None,
    "schedule_vector_step_64": None,
    "pd_episode": None,
}
env.reset(seed=0)
def sched():
    _, _, te, tr, _ = env.step(act)
    if te or tr:
        env.reset()
items["schedule_env_step"] = sched
venv.reset(seed=0)
A = np.tile(act, (64, 1))
items["schedule_vector_step_64"] = lambda: venv.step(A)
pd.reset(seed=0)
def pde():
    pd.step(act); pd.reset()
items["pd_episode"] = pde
for f in items.values():
    f(); f()
print(json.dumps(list(items)), flush=True)
for line in sys.stdin:
    name, secs = line.split()
    f, secs = items[name], float(secs)
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < secs:
        f(); n += 1
    print(json.dumps(n / (time.perf_counter() - t0)), flush=True)
"""


def _start(tree: str) -> tuple[subprocess.Popen, list[str]]:
    env = dict(os.environ, PYTHONPATH=tree)
    p = subprocess.Popen([sys.executable, "-c", _WORKER, os.path.abspath(tree)], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=env, cwd=tree)
    return p, json.loads(p.stdout.readline())


def _rate(p: subprocess.Popen, name: str, secs: float) -> float:
    p.stdin.write(f"{name} {secs}\n")
    p.stdin.flush()
    return float(json.loads(p.stdout.readline()))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="the checkout to compare against (e.g. a worktree of the previous commit)")
    ap.add_argument("--new", default=os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--seconds", type=float, default=1.0)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(os.path.abspath(__file__)), "ab_speed.json"))
    args = ap.parse_args()
    base, names = _start(args.base)
    new, names_new = _start(args.new)
    if names != names_new:
        raise SystemExit(f"the two workers time different items: {names} and {names_new}")
    rounds = []
    for r in range(args.rounds):
        row = {}
        for name in names:
            order = (base, new) if r % 2 == 0 else (new, base)  # alternate who goes first
            rates = {id(p): _rate(p, name, args.seconds) for p in order}
            row[name] = {"base": rates[id(base)], "new": rates[id(new)], "ratio": rates[id(new)] / rates[id(base)]}
        rounds.append(row)
        print(f"round {r + 1}: " + ", ".join(f"{k} {v['ratio']:.3f}" for k, v in row.items()), flush=True)
    for p in (base, new):
        p.stdin.close()
        p.wait()

    def median(xs):
        xs = sorted(xs)
        return xs[len(xs) // 2] if len(xs) % 2 else 0.5 * (xs[len(xs) // 2 - 1] + xs[len(xs) // 2])

    summary = {
        name: {k: median([row[name][k] for row in rounds]) for k in ("base", "new", "ratio")} for name in names
    }
    print(f"{'item':26s} {'base /s':>12s} {'new /s':>12s} {'new/base':>9s}")
    for name, v in summary.items():
        print(f"{name:26s} {v['base']:12.1f} {v['new']:12.1f} {v['ratio']:9.3f}")
    out = {
        "base": os.path.abspath(args.base), "new": os.path.abspath(args.new), "rounds": args.rounds, "seconds": args.seconds,
        "machine": {"cpu_count": os.cpu_count(), "platform": platform.platform(), "python": platform.python_version()},
        "date": time.strftime("%Y-%m-%d %H:%M:%S"), "summary": summary, "per_round": rounds,
    }  # fmt: skip
    atomic_json(args.out, out)


if __name__ == "__main__":
    main()
