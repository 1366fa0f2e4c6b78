"""Running a profile's jobs: the local process pool or Ray, worker supervision (a worker dies with
its parent; every failure is a named :class:`JobFailed`), and the resumable, locked board run."""

from __future__ import annotations

import json
import os
import sys
import time


from stewart_env.io import atomic_json, dir_lock

from .board import build_leaderboard
from .profile import Profile, is_fixed, spec_of
from .report import write_outputs
from .scoring import _rescore_if_needed, run_job, stale_reason


def _exit_with_parent(parent: int) -> None:
    """Make this worker process die when ``parent`` (the process that started it) dies, even by
    SIGKILL: Linux's PR_SET_PDEATHSIG, and a watchdog thread everywhere."""
    import signal
    import threading

    try:
        import ctypes

        ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # pragma: no cover - not Linux
        pass
    if os.getppid() != parent:  # the parent died before the hook was in place
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def _worker_init(parent: int) -> None:
    _exit_with_parent(parent)
    import numba

    numba.set_num_threads(1)
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:  # pragma: no cover
        pass


def _job_in_process(args) -> dict:
    """A job in a worker: its result, or the failure with the agent, seed and traceback (so the
    parent can stop the others and name it)."""
    try:
        return run_job(*args)
    except BaseException as e:  # noqa: BLE001 - reported to the parent, which raises it
        # every BaseException: a tuner's SystemExit or KeyboardInterrupt would otherwise end the
        # worker without a result, and the pool would wait for it for ever
        import traceback

        return {"agent": args[0], "seed": args[1], "error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc()}


class JobFailed(RuntimeError):
    """A leaderboard job failed; the message names the agent and seed."""






def run_profile(
    profile: Profile,
    out: str = "results",
    *,
    backend: str = "local",
    address: str | None = None,
    workers: int | None = None,
    progress: bool = True,
    max_jobs: int | None = None,
    figures: bool = True,
    rerun_stale: bool = False,
    overwrite: bool = False,
) -> dict:
    """Run every pending job of ``profile``, then write the leaderboard under ``out``.

    An ``out`` that holds the board of another profile (another name) is refused, naming both,
    unless ``overwrite``: one board never silently replaces another.

    A finished run is reused only when its recorded budget, options and training task are the
    profile's; otherwise the call refuses, naming the difference, or (``rerun_stale``) runs it
    again. An interrupted job resumes from its checkpoint. The first failing job stops the
    others and raises :class:`JobFailed` naming its agent and seed. ``out`` is locked while the
    leaderboard writes to it. ``max_jobs`` stops after that many new jobs (to test an
    interruption); the leaderboard is then not written.
    """
    if os.path.exists(out) and not os.path.isdir(out):
        raise ValueError(f"--out {out!r} is a file, not a directory")
    workers = profile.workers if workers is None else int(workers)
    if workers < 1:
        raise ValueError(f"workers must be >= 1, got {workers}")
    if backend == "ray":
        from agents.evaluator import require_ray

        require_ray()
    elif backend != "local":
        raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
    with dir_lock(out, "leaderboard"):
        if not overwrite:
            other = board_profile_name(out)
            if other is not None and other != profile.name:
                raise ValueError(
                    f"{out} holds the leaderboard of profile {other!r}; this is profile {profile.name!r}: use another --out, "
                    f"or pass --overwrite to replace that board (its runs under {os.path.join(out, 'runs', other)} are kept)"
                )
        return _run_profile_locked(profile, out, backend, address, workers, progress, max_jobs, figures, rerun_stale)




def board_profile_name(out: str) -> str | None:
    """The profile name of the leaderboard written in ``out`` (None when there is none); an
    unreadable ``leaderboard.json`` raises ValueError naming it."""
    path = os.path.join(out, "leaderboard.json")
    if not os.path.exists(path):
        return None
    try:
        with open(path) as f:
            name = json.load(f)["profile"]["name"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise ValueError(f"{path} is not a readable leaderboard ({type(e).__name__}: {e}); move it away or pass --overwrite") from None
    return str(name)




def _run_profile_locked(profile, out, backend, address, workers, progress, max_jobs, figures, rerun_stale) -> dict:
    runs_root = os.path.join(out, "runs", profile.name)
    todo = []
    for agent, seed in profile.jobs():
        d = os.path.join(runs_root, agent, f"seed-{seed}")
        cfg = profile.config_of(agent)
        if os.path.exists(os.path.join(d, "scores.json")):
            why = stale_reason(d, agent, profile.budget_of(agent), cfg, dict(profile.train_env))
            if why is None:
                _rescore_if_needed(d, profile.suite)
                continue  # finished with this configuration: reused
            if not rerun_stale:
                raise ValueError(f"{d} holds a finished run of another configuration: {why}; use another --out, delete it, or pass --rerun-stale")
            for f in ("scores.json", "result.json", "checkpoint.pkl", "history.jsonl", "policy.zip"):
                if os.path.exists(os.path.join(d, f)):
                    os.remove(os.path.join(d, f))
        todo.append((agent, seed, profile.budget_of(agent), cfg, dict(profile.train_env), d, profile.suite))
    # the longest jobs first, so that the last jobs to finish are short and the ETA means something
    todo.sort(key=lambda j: -(spec_of(j[0]).weight * (1 if is_fixed(j[0]) else j[2])))
    if max_jobs is not None:
        todo = todo[:max_jobs]
    bar = None
    if progress and sys.stderr.isatty() and todo:
        from tqdm import tqdm

        bar = tqdm(total=len(todo), desc=f"leaderboard {profile.name}", unit="run")
    elif todo:
        print(f"leaderboard {profile.name}: {len(todo)} job(s) to run on {workers} worker(s)", flush=True)
    t0 = time.perf_counter()
    n_done = 0

    def store(rec: dict) -> None:
        nonlocal n_done
        if "error" in rec:
            raise JobFailed(f"job {rec['agent']} seed {rec['seed']} failed: {rec['error']}\n{rec.get('traceback', '')}")
        d = os.path.join(runs_root, rec["agent"], f"seed-{rec['seed']}")
        atomic_json(os.path.join(d, "result.json"), rec["result"])
        atomic_json(os.path.join(d, "scores.json"), {"scores": rec["scores"], "anytime": rec.get("anytime", {}), "job_wall_time_s": rec["job_wall_time_s"],
                                                     "compile_s": rec.get("compile_s"), **({"certificate": rec["certificate"]} if "certificate" in rec else {})})  # fmt: skip
        n_done += 1
        if bar is not None:
            bar.update(1)
            bar.set_postfix_str(f"{rec['agent']} s{rec['seed']}")
        else:
            print(f"[{n_done}/{len(todo)}] {rec['agent']} seed {rec['seed']}: cost {rec['result']['cost']:.4f} "
                  f"({rec['job_wall_time_s']:.1f} s; {time.perf_counter() - t0:.0f} s elapsed)", flush=True)  # fmt: skip

    try:
        if backend == "ray":
            import ray

            if not ray.is_initialized():
                ray.init(address=address, ignore_reinit_error=True, log_to_driver=False, **({} if address else {"num_cpus": workers, "include_dashboard": False}))
            remote = ray.remote(num_cpus=1)(_job_in_process)
            pending = [remote.remote(job) for job in todo]
            try:
                while pending:
                    done, pending = ray.wait(pending, num_returns=1)
                    store(ray.get(done[0]))
            except BaseException:
                for ref in pending:
                    ray.cancel(ref, force=True)
                raise
        elif workers <= 1 or len(todo) <= 1:
            for job in todo:
                store(_job_in_process(job))
        else:
            import multiprocessing as mp

            pool = mp.get_context("spawn").Pool(workers, initializer=_worker_init, initargs=(os.getpid(),))
            try:
                for rec in pool.imap_unordered(_job_in_process, todo):
                    store(rec)
                pool.close()
            except BaseException:
                pool.terminate()  # a failed job stops the others at once
                raise
            finally:
                pool.join()
    finally:
        if bar is not None:
            bar.close()
    if max_jobs is not None and any(
        not os.path.exists(os.path.join(runs_root, a, f"seed-{s}", "scores.json")) for a, s in profile.jobs()
    ):
        return {}
    print(f"leaderboard {profile.name}: building the tables" + (" and figures" if figures else ""), flush=True)
    board = build_leaderboard(profile, runs_root)
    write_outputs(board, out, figures=figures, runs_root=runs_root)
    return board
