"""Environment speed, side by side in one run: the gain-schedule env (single and native vector)
against the kernel it drives (``simulate`` / ``simulate_batch``), the one-decision env's vector
path, and Gymnasium's Pendulum-v1 and Hopper-v5 for scale.

    python benchmarks/env_speed.py [--out benchmarks/env_speed.json] [--quick] [--rounds N]

The kernel rates are simulated seconds per wall second of the nominal 0.1 m step with the paper's
gains. An env step of StewartGainSchedule-v1 simulates one control interval (10 ms), so its rate
is steps/s x 0.01 s. Targets (issue: a fast learning loop): the single env at >= 70 % of
``simulate``'s rate, the vector env with 64 envs at >= 70 % of ``simulate_batch``'s.

These machines are shared and their speed drifts by several per cent within a minute, so every
item is timed once per round, in turn, for ``--rounds`` rounds (default 5; 1 s per item, 0.3 s
with ``--quick``). Each ratio is taken within a round, and the headline figures are the medians
over the rounds; the JSON keeps every round's figures too.
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode

import stewart_env  # noqa: F401
from stewart_env import PAPER_GAINS, StewartModel, gains_to_action, missions, simulate, simulate_batch
from stewart_env.io import atomic_json

from _machine import machine  # benchmarks/_machine.py (this script's folder is on sys.path)


def rate(fn, seconds: float) -> tuple[float, int]:
    """Calls of ``fn`` per wall second over about ``seconds``, after one warm-up call."""
    fn()
    n, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        fn()
        n += 1
    return n / (time.perf_counter() - t0), n


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "env_speed.json"))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--envs", type=int, default=64)
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    dur = 0.3 if args.quick else 1.0
    m = StewartModel.table1()
    mis = missions.leg_step(m, 0.1)
    kp, kd = PAPER_GAINS
    act = gains_to_action(kp, kd)
    N = args.envs
    K, D = np.tile(kp, (N, 1)), np.tile(kd, (N, 1))
    A = np.tile(act, (N, 1))

    def episode_stepper(env):
        env.reset(seed=0)

        def one_step():
            _, _, term, trunc, _ = env.step(act)
            if term or trunc:
                env.reset()

        return one_step

    venv = gym.make_vec("StewartGainSchedule-v1", num_envs=N, vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.SAME_STEP)
    venv.reset(seed=0)
    # the one-decision env's vector path (one episode = 1 s); SAME_STEP: every call simulates
    # (with NEXT_STEP every other call would only reset the one-step episodes)
    pd = gym.make_vec("StewartPD-v1", num_envs=N, vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.SAME_STEP)
    pd.reset(seed=0)
    # item: (callable, simulated seconds per call)
    items = {
        "simulate": (lambda: simulate(m, kp, kd, mis, t_end=1.0, record=False), 1.0),
        "simulate_batch": (lambda: simulate_batch(m, K, D, mis, t_end=1.0), 1.0 * N),
        "schedule_env": (episode_stepper(gym.make("StewartGainSchedule-v1")), 0.01),  # gym.make, with Gymnasium's wrappers
        "schedule_env_unwrapped": (episode_stepper(gym.make("StewartGainSchedule-v1").unwrapped), 0.01),
        "schedule_vector_env": (lambda: venv.step(A), 0.01 * N),
        "pd_vector_env": (lambda: pd.step(A), 1.0 * N),
    }
    rounds = []
    for _ in range(args.rounds):
        rates = {name: rate(fn, dur)[0] * sim_s for name, (fn, sim_s) in items.items()}  # simulated s per wall s
        rates["schedule_env_fraction_of_simulate"] = rates["schedule_env"] / rates["simulate"]
        rates["schedule_env_unwrapped_fraction_of_simulate"] = rates["schedule_env_unwrapped"] / rates["simulate"]
        rates["schedule_vector_env_fraction_of_simulate_batch"] = rates["schedule_vector_env"] / rates["simulate_batch"]
        rates["pd_vector_env_fraction_of_simulate_batch"] = rates["pd_vector_env"] / rates["simulate_batch"]
        rounds.append(rates)
    med = {k: float(np.median([r[k] for r in rounds])) for k in rounds[0]}
    res: dict = {"machine": machine(), "num_envs": N, "rounds": args.rounds, "seconds_per_item": dur}
    res["simulate_sim_s_per_wall_s"] = med["simulate"]
    res["simulate_batch_sim_s_per_wall_s"] = med["simulate_batch"]
    for name in ("schedule_env", "schedule_env_unwrapped"):
        res[f"{name}_steps_per_s"] = med[name] / 0.01
        res[f"{name}_sim_s_per_wall_s"] = med[name]
        res[f"{name}_fraction_of_simulate"] = med[f"{name}_fraction_of_simulate"]
    res["schedule_vector_env_steps_per_s"] = med["schedule_vector_env"] / 0.01
    res["schedule_vector_env_sim_s_per_wall_s"] = med["schedule_vector_env"]
    res["schedule_vector_env_fraction_of_simulate_batch"] = med["schedule_vector_env_fraction_of_simulate_batch"]
    res["pd_vector_env_sim_s_per_wall_s"] = med["pd_vector_env"]
    res["pd_vector_env_fraction_of_simulate_batch"] = med["pd_vector_env_fraction_of_simulate_batch"]

    # Gymnasium's classics, for scale
    for gid in ("Pendulum-v1", "Hopper-v5"):
        try:
            e = gym.make(gid)
        except Exception as exc:  # noqa: BLE001 - Hopper needs mujoco (the bench extra)
            res[f"{gid}_steps_per_s"] = None
            res[f"{gid}_error"] = f"{type(exc).__name__}: {exc}"
            continue
        e.reset(seed=0)
        a = e.action_space.sample()

        def gstep(e=e, a=a):
            _, _, term, trunc, _ = e.step(a)
            if term or trunc:
                e.reset()

        res[f"{gid}_steps_per_s"], _ = rate(gstep, dur)
    res["per_round"] = rounds

    print(f"medians over {args.rounds} rounds")
    print(f"{'':44s}{'rate':>14s}")
    print(f"{'simulate (sim-s / wall-s)':44s}{res['simulate_sim_s_per_wall_s']:14.1f}")
    print(f"{'simulate_batch, ' + str(N) + ' rollouts (sim-s / wall-s)':44s}{res['simulate_batch_sim_s_per_wall_s']:14.1f}")
    for name in ("schedule_env", "schedule_env_unwrapped"):
        print(f"{name + ' (steps / s)':44s}{res[name + '_steps_per_s']:14.0f}   {100 * res[name + '_fraction_of_simulate']:.0f} % of simulate")
    print(f"{'schedule vector env, ' + str(N) + ' envs (steps / s)':44s}{res['schedule_vector_env_steps_per_s']:14.0f}   {100 * res['schedule_vector_env_fraction_of_simulate_batch']:.0f} % of simulate_batch")
    print(f"{'StewartPD vector env (sim-s / wall-s)':44s}{res['pd_vector_env_sim_s_per_wall_s']:14.1f}   {100 * res['pd_vector_env_fraction_of_simulate_batch']:.0f} % of simulate_batch")
    for gid in ("Pendulum-v1", "Hopper-v5"):
        v = res[f"{gid}_steps_per_s"]
        print(f"{gid + ' (steps / s)':44s}{v:14.0f}" if v else f"{gid}: {res.get(gid + '_error')}")
    atomic_json(args.out, res)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
