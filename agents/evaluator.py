"""Episode evaluation for the tuners: batches of actions through the vectorised environment.

Every batch is evaluated by ``StewartPDVectorEnv`` (one ``simulate_batch`` call on both cores),
locally or in Ray tasks. Episode ``n`` of a run always resets its environment with seed
``seed_base + n``, so the numbers depend only on the run's seed and the order of episodes, not
on the backend, the batch split or the number of workers.
"""

from __future__ import annotations

import contextlib
import math
import time
from typing import Any, Iterator, Sequence

import numpy as np

__all__ = ["Evaluator", "episode_seed_base"]

# cache of vector environments per (worker process, config, size)
_VENVS: dict[tuple, Any] = {}


def episode_seed_base(seed: int) -> int:
    """The reset seed of a run's first episode (episode n uses base + n)."""
    return int(np.random.SeedSequence([int(seed), 0x5EED]).generate_state(1)[0])


def _venv(env_id: str, env_kwargs: tuple, n: int):
    import gymnasium as gym
    from gymnasium.vector import AutoresetMode

    import stewart_env  # noqa: F401  (registers the environments)

    key = (env_id, env_kwargs, n)
    if key not in _VENVS:
        # the realistic track's per-episode margin constraint (info["constraint_violation"]) is off
        # here unless the task asks for it: no tuner reads it yet and it costs several episodes' time
        # (benchmarks/constraint_cost.py); stewart-tune's requirement penalty computes its own
        kw = {"requirements": False, **thaw(env_kwargs)}
        _VENVS[key] = gym.make_vec(env_id, num_envs=n, vectorization_mode="vector_entry_point", autoreset_mode=AutoresetMode.SAME_STEP, **kw)
    return _VENVS[key]


def evaluate_chunk(env_id: str, env_kwargs: tuple, actions: np.ndarray, first_seed: int | Sequence[int]) -> tuple[np.ndarray, list[dict]]:
    """Costs and per-episode infos of ``actions`` (n, 12); episode i resets with ``first_seed + i``
    (or with ``first_seed[i]``, a list of n seeds)."""
    n = actions.shape[0]
    venv = _venv(env_id, env_kwargs, n)
    venv.reset(seed=int(first_seed) if np.isscalar(first_seed) else [int(s) for s in first_seed])
    _, rewards, _, _, infos = venv.step(actions.astype(np.float32))
    fin = infos["final_info"]
    keys = [k for k in fin if not k.startswith("_")]
    per = [{k: _py(fin[k][i]) for k in keys} for i in range(n)]
    return -np.asarray(rewards, dtype=float), per


def _actions(actions: Any) -> np.ndarray:
    actions = np.asarray(actions, dtype=float)
    if actions.ndim != 2 or actions.shape[1] != 12:
        raise ValueError(f"actions must have shape (n, 12), got {actions.shape}")
    return actions


def seed_dependent(task: Any) -> bool:
    """Whether an episode of ``task`` (a :class:`~stewart_env.envs.task.TaskConfig`) depends on
    its reset seed: a training ``distribution``, ``randomise`` draws, a ``payload_range`` or a
    noisy sensor."""
    return bool(task.distribution is not None or task.randomise or task.payload_range is not None or task.sensor.noisy)


def _py(v):
    if isinstance(v, np.ndarray):
        return v.tolist()
    if isinstance(v, np.generic):
        return v.item()
    return v


_DICT = "__dict__"


def freeze(d: dict | None) -> tuple:
    """``d`` as a hashable tuple (a cache key that also travels to Ray workers); nested dicts are
    tagged so that :func:`thaw` gives them back as dicts (lists come back as tuples)."""

    def f(v):
        if isinstance(v, (list, tuple, np.ndarray)):
            return tuple(f(x) for x in v)
        if isinstance(v, dict):
            return (_DICT, *sorted((k, f(x)) for k, x in v.items()))
        return v

    return tuple(sorted((k, f(v)) for k, v in (d or {}).items()))


def thaw(frozen: tuple) -> dict:
    """The keyword arguments of a :func:`freeze` key."""

    def f(v):
        if isinstance(v, tuple):
            if v[:1] == (_DICT,):
                return {k: f(x) for k, x in v[1:]}
            return tuple(f(x) for x in v)
        return v

    return {k: f(v) for k, v in frozen}


def require_ray() -> None:
    """Raise ImportError with the install hint when Ray is not installed."""
    import importlib.util

    if importlib.util.find_spec("ray") is None:
        raise ImportError("backend 'ray' needs Ray, which is not installed: pip install 'stewart-gym[distributed]'")


class Evaluator:
    """Evaluates batches of StewartPD-v1 actions and counts the episodes used.

    ``backend="local"`` runs in this process (both cores through numba threads);
    ``backend="ray"`` splits each batch over ``num_workers`` Ray tasks (``address`` of a running
    cluster, or a local instance started on demand).

    ``tasks`` (a list of argument dicts, each applied over ``env_kwargs``) scores every action on
    each of those tasks and returns the mean cost: one evaluation of a gain set on the whole set
    counts as one episode of the budget. Its info is the first task's, with ``task_costs``,
    ``task_failures`` (each task's failure or None) and ``failure`` (the first task that failed).
    """

    def __init__(
        self,
        env_id: str = "StewartPD-v1",
        env_kwargs: dict | None = None,
        *,
        seed: int = 0,
        backend: str = "local",
        address: str | None = None,
        num_workers: int | None = None,
        tasks: Sequence[dict] | None = None,
        penalty=None,
    ):
        if backend not in ("local", "ray"):
            raise ValueError(f"backend must be 'local' or 'ray', got {backend!r}")
        if backend == "ray":
            require_ray()
        self.env_id = env_id
        self.env_kwargs = dict(env_kwargs or {})
        self._frozen = freeze(self.env_kwargs)
        if tasks is not None:
            if not len(tasks) or not all(isinstance(t, dict) for t in tasks):
                raise ValueError(f"tasks must be a non-empty list of environment-argument dicts, got {tasks!r}")
            self.tasks: list[dict] | None = [dict(t) for t in tasks]
            self._frozen_tasks = [freeze({**self.env_kwargs, **t}) for t in self.tasks]
        else:
            self.tasks = None
            self._frozen_tasks = [self._frozen]
        #: a callable ``penalty(actions, infos) -> (n,) costs`` added to every cost (tuning subject
        #: to requirements, :class:`agents.certificate.RequirementPenalty`); its ``spec`` is part
        #: of the run's identity
        self.penalty = penalty
        #: a constrained search's :class:`agents.constraint.TunerConstraint` (set by the tuner loop), or None
        self.constraint = None
        self.seed = int(seed)
        self.seed_base = episode_seed_base(seed)
        self.backend = backend
        self.address = address
        self.num_workers = num_workers
        self.episodes = 0
        #: wall time spent in evaluate() (simulating), s
        self.sim_time_s = 0.0
        self._remote = None
        # validate the configuration once, here, with a clear error
        import gymnasium as gym

        import stewart_env  # noqa: F401

        env = gym.make(env_id, **self.env_kwargs)
        #: the machine's gain box: where the actions map to
        self.gain_box = env.unwrapped.gain_box
        noisy = [seed_dependent(env.unwrapped.task)]
        env.close()
        for t in self.tasks or []:
            e = gym.make(env_id, **{**self.env_kwargs, **t})
            if e.unwrapped.gain_box != self.gain_box:
                raise ValueError(f"task {t!r} has another gain box ({e.unwrapped.gain_box}) than {self.env_kwargs!r} ({self.gain_box}): tasks must share the machine")
            noisy.append(seed_dependent(e.unwrapped.task))
            e.close()
        #: whether an episode's cost depends on its reset seed (a training distribution, machine
        #: or payload draws, sensor noise): the training cost is then noisy
        self.noisy = any(noisy)

    def _ray(self):
        if self._remote is None:
            try:
                import ray
            except ImportError as e:  # pragma: no cover - depends on the extra
                raise ImportError("backend='ray' needs the 'distributed' extra: pip install 'stewart-gym[distributed]'") from e
            if not ray.is_initialized():
                if self.address:
                    ray.init(address=self.address, ignore_reinit_error=True, log_to_driver=False)
                else:
                    ray.init(num_cpus=self.num_workers or 2, ignore_reinit_error=True, log_to_driver=False, include_dashboard=False)
            self._remote = ray.remote(evaluate_chunk)
        return self._remote

    # ---- the run's episode and simulation-time counters: only the evaluator changes them
    @contextlib.contextmanager
    def own_episodes(self, n: int) -> Iterator[int]:
        """Count ``n`` episodes that a tuner runs itself (a policy's rollouts, an env it drives):
        yields the reset seed of the first (the run's next episode seed); the wall time inside
        counts as simulation time."""
        t = time.perf_counter()
        yield int(self.seed_base + self.episodes)
        self.sim_time_s += time.perf_counter() - t
        self.episodes += int(n)

    def add_sim_time(self, seconds: float) -> None:
        """Simulation time spent outside :meth:`evaluate` (a learner's own environment steps)."""
        self.sim_time_s += float(seconds)

    def set_counters(self, episodes: int, sim_time_s: float | None = None) -> None:
        """Put the counters where a run stands (a resumed checkpoint, a learner that counts its
        episodes as it collects them, another evaluator of the same run)."""
        self.episodes = int(episodes)
        if sim_time_s is not None:
            self.sim_time_s = float(sim_time_s)

    def evaluate(self, actions: Sequence[Sequence[float]] | np.ndarray) -> tuple[np.ndarray, list[dict]]:
        """Costs (n,) and infos of a batch of actions (n, 12), as episodes ``episodes..episodes+n-1``."""
        actions = _actions(actions)
        out = self._scored(actions, self.seed_base + self.episodes)
        self.episodes += actions.shape[0]
        return out

    def evaluate_at(self, actions: Sequence[Sequence[float]] | np.ndarray, seeds: Sequence[int], *, simulation_time: bool = True) -> tuple[np.ndarray, list[dict]]:
        """Costs (n,) and infos of actions (n, 12), episode i reset with ``seeds[i]``: the same
        draws for several gain sets (common random numbers). The run's episode counter, and so
        the seeds of its later episodes, does not move: the caller counts these episodes. With
        ``simulation_time=False`` the wall time is not counted either (a measurement of the
        harness's, not the run's)."""
        actions = _actions(actions)
        seeds = [int(s) for s in seeds]
        if len(seeds) != actions.shape[0]:
            raise ValueError(f"evaluate_at needs one seed per action: {actions.shape[0]} actions, {len(seeds)} seeds")
        sim0 = self.sim_time_s
        out = self._scored(actions, seeds)
        if not simulation_time:
            self.sim_time_s = sim0
        return out

    def _scored(self, actions: np.ndarray, first: int | list[int]) -> tuple[np.ndarray, list[dict]]:
        n = actions.shape[0]
        t = time.perf_counter()
        per_task = [self._evaluate_one(frozen, actions, first) for frozen in self._frozen_tasks]
        self.sim_time_s += time.perf_counter() - t
        if self.penalty is not None:
            per_task = [self._penalised(actions, c, i) for c, i in per_task]
        if self.tasks is None:
            return per_task[0]
        C = np.array([c for c, _ in per_task])  # (tasks, n)
        infos = []
        for i in range(n):
            fails = [per_task[j][1][i].get("failure") for j in range(len(per_task))]
            why = next((f"task {j} {self.tasks[j]!r}: {f}" for j, f in enumerate(fails) if f), None)
            infos.append(dict(per_task[0][1][i], task_costs=C[:, i].tolist(), task_failures=fails, failure=why))
        return C.mean(axis=0), infos

    def _penalised(self, actions: np.ndarray, costs: np.ndarray, infos: list[dict]) -> tuple[np.ndarray, list[dict]]:
        pen = np.asarray(self.penalty(actions, infos), float)
        infos = [dict(info, unpenalised_cost=float(c), requirement_penalty=float(p)) for info, c, p in zip(infos, costs, pen)]
        return np.asarray(costs, float) + pen, infos

    def _evaluate_one(self, frozen: tuple, actions: np.ndarray, first: int | list[int]) -> tuple[np.ndarray, list[dict]]:
        n = actions.shape[0]
        if self.backend == "local":
            return evaluate_chunk(self.env_id, frozen, actions, first)
        import ray

        remote = self._ray()
        w = max(1, min(n, self.num_workers or int(ray.available_resources().get("CPU", 2))))
        size = math.ceil(n / w)
        part = (lambda s: first + s) if isinstance(first, int) else (lambda s: first[s : s + size])
        refs = [remote.remote(self.env_id, frozen, actions[s : s + size], part(s)) for s in range(0, n, size)]
        parts = ray.get(refs)
        return np.concatenate([p[0] for p in parts]), [i for p in parts for i in p[1]]

    def __getstate__(self):  # the Ray handle does not travel with checkpoints
        d = dict(self.__dict__)
        d["_remote"] = None
        return d
