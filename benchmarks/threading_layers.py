"""What one parallel kernel call costs under each of numba's threading layers, in subprocesses.

    python benchmarks/threading_layers.py [--out benchmarks/threading_layers.json] [--rounds N]
        [--quick]

The gain-schedule vector env makes one parallel call per control interval, about a hundred an
episode, with some Python between them; ``simulate_batch`` makes one per batch. What a call costs
beyond its work therefore matters to the first and not to the second. This measures it for each
threading layer that loads here (``tbb``, which the project's default ``forksafe`` choice takes
when the ``tbb`` wheel is installed; ``omp``; ``workqueue``), each in its own process (a layer is
chosen once per process), the layers alternating round by round:

- **synthetic calls**: 8 blocks of arithmetic of about 8 us (a batch interval of 0 steps) or
  85 us each (an interval of 10 steps) on one and on two threads, after a Python pause of 0, 30
  or 300 us (what the vector env's Python between two steps takes, and more). The overhead of a
  two-thread call is its time less half the one-thread time.
- **the batch kernel**: ``RolloutBatch.step_actions`` of the 64 rows of StewartGainSchedule-v1's
  vector env, 0 steps (the call's fixed cost: the actions mapped, the interval's first evaluation,
  the gather and write-back) and 10 steps (one control interval), one and two threads.
- **the other CPU busy**: ``simulate_batch`` of 16 rollouts on one thread pinned to CPU 0, with
  CPU 1 idle and with CPU 1 running a numpy arithmetic loop in another process, in turn (Linux,
  two CPUs or more). If the two CPUs were independent cores the second would not slow the first;
  on a VM whose two vCPUs the host places on one core's two hyperthreads it does, and the
  two-thread speedup of vectorised arithmetic is then well under 2.

Figures are the median over the calls of a run, then the median over the rounds. numba's TBB layer
builds a ``tbb::task_arena`` and a scheduler observer for every parallel call
(``numba/np/ufunc/tbbpool.cpp``, ``parallel_for``); GNU OpenMP keeps its team between calls, but a
process forked after a parallel kernel ran cannot use it again (``docs/simulator.md``).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import numba
import numpy as np

from stewart_env.io import atomic_json

from _machine import machine  # benchmarks/_machine.py (this script's folder is on sys.path)

LAYERS = ("tbb", "omp", "workqueue")
BLOCK_US = (8.0, 85.0)
GAPS_US = (0.0, 30.0, 300.0)

CHILD = r"""
import json, sys, time
import numpy as np, numba
from numba import njit, prange

calls = int(sys.argv[1])


@njit
def work(seed, n):
    s = seed
    for i in range(n):
        s = s * 1.0000001 + 1e-9 * i
    return s


@njit(parallel=True)
def blocks(out, n):
    for b in prange(out.shape[0]):
        out[b] = work(float(b), n)


def pause(us):
    t0 = time.perf_counter()
    while (time.perf_counter() - t0) * 1e6 < us:
        pass


def median_call(fn, gap_us, n_calls):
    ts = np.empty(n_calls)
    for c in range(n_calls):
        pause(gap_us)
        t0 = time.perf_counter()
        fn()
        ts[c] = time.perf_counter() - t0
    return float(np.median(ts) * 1e6)


out = np.zeros(8)
blocks(out, 1000)
numba.set_num_threads(1)
t0 = time.perf_counter()
blocks(out, 200000)
per_iter = (time.perf_counter() - t0) / 8 / 200000
res = {"layer": numba.threading_layer(), "synthetic": {}, "batch": {}}
for block_us in json.loads(sys.argv[2]):
    n = max(1, int(block_us * 1e-6 / per_iter))
    for gap in json.loads(sys.argv[3]):
        row = {}
        for th in (1, 2):
            numba.set_num_threads(th)
            row[f"{th}_thread"] = median_call(lambda: blocks(out, n), gap, calls)
        row["overhead_2_threads"] = row["2_thread"] - row["1_thread"] / 2
        res["synthetic"][f"block_{block_us:g}us_gap_{gap:g}us"] = row

import gymnasium as gym
from gymnasium.vector import AutoresetMode
import stewart_env
from stewart_env import PAPER_GAINS, gains_to_action

venv = gym.make_vec("StewartGainSchedule-v1", num_envs=64, vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.SAME_STEP)
A = np.tile(gains_to_action(*PAPER_GAINS), (64, 1))
batch, obs = venv.unwrapped._batch, venv.unwrapped._obs
for steps in (0, 10):
    ts = {1: [], 2: []}
    while len(ts[2]) < calls:  # one and two threads in turn, 90 calls at a time (the machine's speed drifts)
        for th in (1, 2):
            numba.set_num_threads(th)
            venv.reset(seed=0)
            venv.step(A)  # the start-up intervals run; the rows are mid-episode
            venv.step(A)
            for _ in range(90):
                t0 = time.perf_counter()
                batch.step_actions(A, steps, obs)
                ts[th].append(time.perf_counter() - t0)
    row = {f"{th}_thread": float(np.median(ts[th]) * 1e6) for th in (1, 2)}
    row["speedup_2_threads"] = row["1_thread"] / row["2_thread"]
    res["batch"][f"step_actions_64_rows_{steps}_steps"] = row
print("RESULT " + json.dumps(res))
"""


def run_layer(layer: str, calls: int) -> dict | None:
    env = {**os.environ, "NUMBA_THREADING_LAYER": layer, "NUMBA_NUM_THREADS": "2"}
    p = subprocess.run([sys.executable, "-c", CHILD, str(calls), json.dumps(BLOCK_US), json.dumps(GAPS_US)], env=env, capture_output=True, text=True)
    line = next((s for s in p.stdout.splitlines() if s.startswith("RESULT ")), None)
    if p.returncode != 0 or line is None:
        print(f"  {layer}: not available here ({(p.stderr.strip().splitlines() or ['no output'])[-1][:160]})")
        return None
    return json.loads(line[len("RESULT "):])


BUSY = """
import numpy as np
a = np.random.default_rng(0).random(256)
while True:
    for _ in range(100000):
        a = a * 0.9999 + 1e-7
"""
ONE_CPU = r"""
import json, sys, time
import numba, numpy as np
from stewart_env import PAPER_GAINS, StewartModel, missions, simulate_batch
numba.set_num_threads(1)
m = StewartModel.table1(); mis = missions.leg_step(m, 0.1)
K, D = (np.tile(g, (16, 1)) for g in PAPER_GAINS)
simulate_batch(m, K, D, mis, t_end=1.0)
ts = []
for _ in range(int(sys.argv[1])):
    t0 = time.perf_counter(); simulate_batch(m, K, D, mis, t_end=1.0); ts.append(time.perf_counter() - t0)
print("RESULT " + json.dumps(float(np.median(ts) * 1e3)))
"""


def other_cpu_busy(rounds: int, reps: int) -> dict | None:
    """Median ms of ``simulate_batch`` of 16 on one thread pinned to CPU 0, with CPU 1 idle and busy."""
    if not hasattr(os, "sched_setaffinity") or (os.cpu_count() or 1) < 2:
        print("  the other CPU busy: needs Linux and two CPUs, skipped")
        return None
    pin = lambda cpu: (lambda: os.sched_setaffinity(0, {cpu}))  # noqa: E731
    times: dict[str, list[float]] = {"idle": [], "busy": []}
    for _ in range(rounds):
        for case in ("idle", "busy"):
            hog = subprocess.Popen([sys.executable, "-c", BUSY], preexec_fn=pin(1)) if case == "busy" else None
            try:
                p = subprocess.run([sys.executable, "-c", ONE_CPU, str(reps)], preexec_fn=pin(0), capture_output=True, text=True, env={**os.environ, "NUMBA_NUM_THREADS": "1"})
            finally:
                if hog is not None:
                    hog.kill()
                    hog.wait()
            line = next((x for x in p.stdout.splitlines() if x.startswith("RESULT ")), None)
            if line is None:
                raise RuntimeError(f"the one-CPU probe failed: {p.stderr.strip()[-300:]}")
            times[case].append(json.loads(line[len("RESULT "):]))
    idle, busy = float(np.median(times["idle"])), float(np.median(times["busy"]))
    return {"simulate_batch_16_1_thread_ms_other_cpu_idle": idle, "simulate_batch_16_1_thread_ms_other_cpu_busy": busy,
            "slowdown": busy / idle, "per_round_ms": times}  # fmt: skip


def median_of(rounds: list[dict]) -> dict:
    out: dict = {}
    for part in ("synthetic", "batch"):
        out[part] = {case: {k: float(np.median([r[part][case][k] for r in rounds])) for k in rounds[0][part][case]} for case in rounds[0][part]}
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "threading_layers.json"))
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--quick", action="store_true", help="fewer calls a case (200 instead of 1000)")
    args = ap.parse_args()
    calls = 200 if args.quick else 1000
    per_layer: dict[str, list[dict]] = {}
    for r in range(args.rounds):
        print(f"round {r + 1} of {args.rounds}")
        for layer in LAYERS if r % 2 == 0 else LAYERS[::-1]:
            res = run_layer(layer, calls)
            if res is not None:
                per_layer.setdefault(layer, []).append(res)
    print("the other CPU busy")
    busy = other_cpu_busy(args.rounds * 2, 6 if args.quick else 15)
    result = {
        "machine": machine(numba=numba.__version__, numba_threads=2),
        "rounds": args.rounds,
        "calls_per_case": calls,
        "units": "us per call: the median over a run's calls, then the median over the rounds",
        "layers": {layer: median_of(rs) for layer, rs in per_layer.items()},
        "other_cpu_busy": busy,
    }
    atomic_json(args.out, result)
    for layer, m in result["layers"].items():
        print(f"\n{layer}")
        for case, row in m["synthetic"].items():
            print(f"  {case:28s} 1 thread {row['1_thread']:7.1f}   2 threads {row['2_thread']:7.1f}   overhead {row['overhead_2_threads']:6.1f}")
        for case, row in m["batch"].items():
            print(f"  {case:34s} 1 thread {row['1_thread']:7.1f}   2 threads {row['2_thread']:7.1f}   x{row['speedup_2_threads']:.2f}")
    if busy is not None:
        print(f"\nsimulate_batch of 16 on one thread pinned to CPU 0: {busy['simulate_batch_16_1_thread_ms_other_cpu_idle']:.1f} ms with CPU 1 idle, "
              f"{busy['simulate_batch_16_1_thread_ms_other_cpu_busy']:.1f} ms with CPU 1 busy (x{busy['slowdown']:.2f})")
    print(f"\nwrote {args.out}")


if __name__ == "__main__":
    main()
