"""Training scripts: ``python -m agents <agent> --budget N --seed S --out DIR [--machine M] [--resume] [--config FILE]``.

``python -m agents tune MACHINE ...`` is the engineer's command ``stewart-tune`` (:mod:`agents.tune`).

Writes ``DIR/result.json`` (atomically), ``DIR/history.jsonl`` (one line per generation or
update) and ``DIR/checkpoint.pkl`` after every iteration; ``--resume`` continues from the
checkpoint, also with a larger ``--budget``, to exactly the numbers of an uninterrupted run.
PPO agents also write ``DIR/policy.zip``.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

from stewart_env.io import LockedError, atomic_json, atomic_write, dir_lock, json_safe, seed_arg

from .base import TunerError

def __getattr__(name: str):
    if name == "AGENTS":  # every registered tuner, third-party entry points included
        from . import registry

        return tuple(registry.names())
    raise AttributeError(name)


def make_tuner(agent: str, config: dict | None = None):
    """The tuner called ``agent`` (any name of :mod:`agents.registry`) with options ``config``."""
    from . import registry

    return registry.make(agent, config)


def _load_config(path: str | None, agent: str) -> dict:
    """Tuner options from a YAML, TOML or JSON file (for PPO: the path of an RL Zoo YAML).
    Every error names the file."""
    if path is None:
        return {}
    if not os.path.isfile(path):
        raise FileNotFoundError(f"config file {path!r} does not exist")
    from . import registry

    if registry.get(agent).zoo_config:
        return {"config_file": path}  # RL Zoo YAML, read (and checked) by the SB3 tuner
    with open(path) as f:
        text = f.read()
    try:
        if path.endswith((".yml", ".yaml")):
            import yaml

            try:
                data = yaml.safe_load(text)
            except yaml.YAMLError as e:
                raise ValueError(f"not valid YAML: {e}") from None
        elif path.endswith(".toml"):
            try:
                import tomllib
            except ModuleNotFoundError:  # pragma: no cover - Python 3.10
                import tomli as tomllib
            try:
                data = tomllib.loads(text)
            except tomllib.TOMLDecodeError as e:
                raise ValueError(f"not valid TOML: {e}") from None
        else:
            try:
                data = json.loads(text)
            except json.JSONDecodeError as e:
                raise ValueError(f"not valid JSON (use .yml/.yaml or .toml for those formats): {e}") from None
    except ValueError as e:
        raise ValueError(f"config {path}: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"config {path}: must be a mapping of option names to values, got {type(data).__name__}")
    return data.get(agent, data)


#: the exit status of a run whose best episode failed (result and gains are written, with the failure)
EXIT_FAILED_RUN = 5

RUN_FILES = ("result.json", "checkpoint.pkl", "history.jsonl", "policy.zip")


def run_agent(
    agent: str,
    budget: int,
    seed: int,
    out: str,
    *,
    resume: bool | None = False,
    overwrite: bool = False,
    config: dict | None = None,
    env_kwargs: dict | None = None,
    backend: str = "local",
    address: str | None = None,
    progress: bool = True,
    stop_after: int | None = None,
    tasks: list[dict] | None = None,
    penalty=None,
) -> dict:
    """Run one (agent, seed) and write its files under ``out``; returns the result dict.

    ``resume=True`` continues ``out/checkpoint.pkl`` (which must exist and match this run's
    agent, seed, options and environment); ``False`` starts afresh and refuses a directory that
    already holds a run unless ``overwrite``; ``None`` resumes when a checkpoint is there and
    starts afresh otherwise (the harness). The directory is locked while the run writes to it.
    ``progress`` shows a bar on a terminal and prints one line per iteration otherwise; ``tasks``
    tunes on a set of tasks at once (:class:`~agents.evaluator.Evaluator`).
    """
    if os.path.exists(out) and not os.path.isdir(out):
        raise NotADirectoryError(f"output {out!r} is a file, not a directory")
    tuner = make_tuner(agent, config)
    ckpt = os.path.join(out, "checkpoint.pkl")
    with dir_lock(out, "agent run"):
        if resume is None:
            resume = os.path.exists(ckpt)
        elif not resume:
            present = [f for f in RUN_FILES if os.path.exists(os.path.join(out, f))]
            if present and not overwrite:
                raise FileExistsError(f"{out} already holds a run ({', '.join(present)}); pass --resume to continue it or --overwrite to start again")
            for f in present:
                os.remove(os.path.join(out, f))
        return _run_locked(tuner, agent, budget, seed, out, ckpt, resume, env_kwargs, backend, address, progress, stop_after, tasks, penalty)


def _run_locked(tuner, agent, budget, seed, out, ckpt, resume, env_kwargs, backend, address, progress, stop_after, tasks=None, penalty=None) -> dict:
    hist_path = os.path.join(out, "history.jsonl")
    bar = None
    if progress and sys.stderr.isatty():
        from tqdm import tqdm

        bar = tqdm(total=budget, desc=f"{agent} seed {seed}", unit="ep")

    def on_iteration(state) -> None:
        lines = "".join(json.dumps(json_safe(h), allow_nan=False) + "\n" for h in state.history)
        atomic_write(hist_path, lines.encode())
        if bar is not None:
            bar.n = min(state.episodes, budget)
            bar.set_postfix(best=f"{state.best_cost:.4f}")
            bar.refresh()
        elif progress:  # no terminal: one line per generation / update
            print(f"{agent} seed {seed}: {state.episodes}/{budget} episodes, best cost {state.best_cost:.6g}", file=sys.stderr, flush=True)

    try:
        res = tuner.run(
            budget, seed, env_kwargs=env_kwargs, backend=backend, address=address, checkpoint=ckpt,
            resume=resume, on_iteration=on_iteration, stop_after=stop_after, tasks=tasks, penalty=penalty,
        )  # fmt: skip
    except SystemExit as e:  # a tuner (or a library it calls) exiting is its failure, never a quiet exit 0
        raise TunerError(f"{agent}: the tuner raised SystemExit({e.code!r}) during its run; no result was written") from None
    finally:
        if bar is not None:
            bar.close()
    data = res.to_json()
    data["backend"] = backend
    # why the delivered answer's best episode failed (None when it did not): a run must never hand
    # out gains whose every rollout failed without saying so
    data["failure"] = (data.get("extra", {}).get("best_info") or {}).get("failure")
    # the history file ends as the result's history (a final step may add to it after the last iteration)
    atomic_write(hist_path, "".join(json.dumps(json_safe(h), allow_nan=False) + "\n" for h in res.history).encode())
    if stop_after is None:
        atomic_json(os.path.join(out, "result.json"), data)
        policy = getattr(tuner, "policy", None)
        if policy is not None:  # SB3 appends .zip to a name without it
            tmp = os.path.join(out, f"policy.tmp.{os.getpid()}.zip")
            policy.save(tmp)
            os.replace(tmp, os.path.join(out, "policy.zip"))
    return data


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="python -m agents", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    from . import registry

    ap.add_argument("agent", metavar="AGENT", help="a registered tuner: " + ", ".join(registry.names()))
    ap.add_argument("--budget", type=int, required=True, help="episodes (closed-loop simulations)")
    ap.add_argument("--seed", type=seed_arg, default=0, help="the run's seed, an integer in [0, 2**32 - 1]")
    ap.add_argument("--out", required=True, help="output directory")
    ap.add_argument("--resume", action="store_true", help="continue from DIR/checkpoint.pkl (same agent, seed, options, environment)")
    ap.add_argument("--overwrite", action="store_true", help="start again in a DIR that already holds a run")
    ap.add_argument("--config", help="tuner options (YAML/TOML/JSON; RL Zoo YAML for PPO)")
    ap.add_argument("--env-kwargs", default="{}", help="JSON of environment arguments, e.g. '{\"payload\": 100}'")
    ap.add_argument("--machine", help="a shipped machine name or a machine file (the environment's machine=)")
    ap.add_argument("--backend", choices=("local", "ray"), default="local")
    ap.add_argument("--address", help="Ray cluster address (with --backend ray)")
    ap.add_argument("--no-progress", action="store_true")
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["tune"]:
        from .tune import main as tune_main

        return tune_main(argv[1:])
    a = ap.parse_args(argv)
    if a.agent not in registry.names():
        ap.error(f"unknown agent {a.agent!r}; registered: {', '.join(registry.names())}")
    try:
        env_kwargs: Any = json.loads(a.env_kwargs)
    except json.JSONDecodeError as e:
        ap.error(f"--env-kwargs is not valid JSON: {e}")
    if not isinstance(env_kwargs, dict):
        ap.error("--env-kwargs must be a JSON object")
    if a.budget < 1:
        ap.error(f"--budget must be >= 1, got {a.budget}")
    if a.resume and a.overwrite:
        ap.error("--resume and --overwrite exclude each other")
    if a.machine is not None:
        if "machine" in env_kwargs and env_kwargs["machine"] != a.machine:
            ap.error(f"--machine {a.machine!r} and --env-kwargs machine {env_kwargs['machine']!r} differ")
        env_kwargs["machine"] = os.path.abspath(a.machine) if os.path.isfile(a.machine) else a.machine
    try:
        data = run_agent(
            a.agent, a.budget, a.seed, a.out, resume=a.resume, overwrite=a.overwrite, config=_load_config(a.config, a.agent),
            env_kwargs=env_kwargs, backend=a.backend, address=a.address, progress=not a.no_progress,
        )  # fmt: skip
    except (ValueError, TypeError, OSError, LockedError, TunerError) as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    except ImportError as e:
        print(f"error: {e}", file=sys.stderr)
        return 3
    except KeyboardInterrupt:
        print(f"interrupted: {a.agent} seed {a.seed} stopped; {os.path.join(a.out, 'checkpoint.pkl')} holds its last iteration (--resume continues it)", file=sys.stderr)
        return 130
    print(f"{a.agent} seed {a.seed}: cost {data['cost']:.6f} after {data['episodes_used']} episodes "
          f"({data['wall_time_s']:.1f} s) -> {os.path.join(a.out, 'result.json')}")
    if data.get("failure"):
        print(f"error: the best episode of {a.agent} seed {a.seed} failed ({data['failure']}); its result.json records the failure", file=sys.stderr)
        return EXIT_FAILED_RUN
    return 0
