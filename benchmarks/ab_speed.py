"""A/B speed of two checkouts of this project, side by side in one run (for a refactor that must
lose no speed).

    python benchmarks/ab_speed.py --base DIR [--new DIR] [--rounds N] [--seconds S] [--out FILE]

Two worker processes import the package from ``--base`` and ``--new`` (default: this checkout)
and time the same items in turn, item by item, for ``--rounds`` rounds: the simulator
(``simulate`` ideal and under the realistic preset, ``simulate_batch`` of 64 and of 256 rollouts
with spread gains, a gain-changing ``Rollout`` in 10 ms intervals) and the envs (one StewartGainSchedule-v1 step, a step of its native
vector env with 64 envs, a StewartPD-v1 episode). The machines here are shared and drift, so each
ratio new/base is taken within a round and the figures reported are the medians over the rounds.
Rates are calls per wall second.

``--busy-cpu C --busy MS,MS`` runs the comparison beside a neighbour: a process pinned to CPU
``C`` that spins for the first figure's milliseconds of every period of both figures' sum, as a
shared machine's other tenants take a core from time to time (Linux: ``os.sched_setaffinity``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

from stewart_env.io import atomic_json

from _machine import machine  # benchmarks/_machine.py (this script's folder is on sys.path)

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
K256 = np.tile(kp, (256, 1)) * np.exp(np.random.default_rng(0).normal(0, 0.2, (256, 6))); D256 = np.tile(kd, (256, 1))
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
    "simulate_batch_256": lambda: simulate_batch(m, K256, D256, mis, t_end=1.0),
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

_NEIGHBOUR = r"""
import os, sys, time
os.sched_setaffinity(0, {int(sys.argv[1])})
busy, period = float(sys.argv[2]) / 1e3, (float(sys.argv[2]) + float(sys.argv[3])) / 1e3
while True:
    t0 = time.perf_counter()
    while time.perf_counter() - t0 < busy:
        pass
    time.sleep(max(0.0, period - (time.perf_counter() - t0)))
"""


def _neighbour(cpu: int, busy: str) -> subprocess.Popen:
    """The busy neighbour of ``--busy-cpu`` / ``--busy`` (killed by the caller)."""
    try:
        on, off = (float(x) for x in busy.split(","))
    except ValueError:
        raise SystemExit(f"--busy must be two numbers of milliseconds, busy,idle (e.g. 2,8), got {busy!r}") from None
    if on <= 0 or off < 0:
        raise SystemExit(f"--busy needs busy > 0 and idle >= 0 ms, got {busy!r}")
    if not hasattr(os, "sched_setaffinity") or cpu not in os.sched_getaffinity(0):
        raise SystemExit(f"--busy-cpu {cpu}: not a CPU this process may run on (Linux only)")
    return subprocess.Popen([sys.executable, "-c", _NEIGHBOUR, str(cpu), str(on), str(off)])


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
    ap.add_argument("--busy-cpu", type=int, help="run beside a busy neighbour pinned to this CPU (its duty cycle: --busy)")
    ap.add_argument("--busy", help="with --busy-cpu: the neighbour's milliseconds busy,idle of each period (default 2,8)")
    args = ap.parse_args()
    if args.rounds < 1 or args.seconds <= 0:
        raise SystemExit(f"--rounds must be >= 1 and --seconds > 0, got {args.rounds} and {args.seconds}")
    if args.busy is not None and args.busy_cpu is None:
        raise SystemExit("--busy needs --busy-cpu (the CPU the neighbour runs on)")
    if args.busy_cpu is not None and args.busy is None:
        args.busy = "2,8"
    neighbour = _neighbour(args.busy_cpu, args.busy) if args.busy_cpu is not None else None
    try:
        rounds = _compare(args)
    finally:
        if neighbour is not None:
            neighbour.kill()
            neighbour.wait()
    _report(args, rounds)


def _compare(args: argparse.Namespace) -> list[dict]:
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
    return rounds


def _report(args: argparse.Namespace, rounds: list[dict]) -> None:
    names = list(rounds[0])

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
        "machine": machine(),
        "busy_neighbour": None if args.busy_cpu is None else {"cpu": args.busy_cpu, "busy_idle_ms": args.busy},
        "date": time.strftime("%Y-%m-%d %H:%M:%S"), "summary": summary, "per_round": rounds,
    }  # fmt: skip
    atomic_json(args.out, out)


if __name__ == "__main__":
    main()
