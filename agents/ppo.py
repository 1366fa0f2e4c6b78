"""PPO (stable-baselines3) on StewartPD-v1 and on StewartGainSchedule-v1.

Hyperparameters come from a YAML file in RL Baselines3 Zoo's format (``agents/configs/ppo.yml``,
one section per environment id; ``n_envs`` and ``policy`` are read, ``n_timesteps`` is replaced
by the episode budget, ``policy_kwargs`` is a Python expression as in the zoo).

* ``ppo``: the budget counts episodes, which are single decisions, so timesteps = episodes. One
  episode is kept back to score the final gains, which are the deterministic policy's action
  for the task's observation (not the best sampled action; that one is in ``extra``).
* ``ppo-schedule``: the budget counts episodes of the gain-schedule environment (100 decisions
  each at the default 10 ms interval). The result is a policy; its cost is that of one
  deterministic episode, and ``kp`` / ``kd`` report the geometric mean of the gains it chose.

One iteration is one PPO update (``n_steps * n_envs`` timesteps). Checkpoints hold how the model
was trained (:class:`SB3Run`: seed, hyperparameters, the ``learn`` calls), and a resume trains it
again the same way, so a resumed run repeats an uninterrupted one exactly with no use of SB3's
private attributes.
"""

from __future__ import annotations

import importlib.resources
from typing import Any

import numpy as np

from stewart_env.gains import action_to_gains

from .base import RunState, Tuner

__all__ = ["PPOTuner", "PPOScheduleTuner", "SB3Run", "load_zoo_config", "DEFAULT_CONFIG"]

#: the shipped RL Zoo YAML (package data, so it is there in a non-editable install too)
DEFAULT_CONFIG = str(importlib.resources.files("agents").joinpath("configs", "ppo.yml"))
_ZOO_IGNORED = {"n_timesteps", "normalize", "env_wrapper", "frame_stack", "callback", "vec_env_wrapper"}


def load_zoo_config(path: str, env_id: str) -> dict:
    """The hyperparameters of ``env_id`` from an RL Zoo YAML file, ready for ``PPO(**kw)``."""
    import yaml

    try:
        with open(path) as f:
            data = yaml.safe_load(f)
    except FileNotFoundError:
        raise FileNotFoundError(f"PPO config file {path!r} does not exist") from None
    except yaml.YAMLError as e:
        raise ValueError(f"PPO config {path}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise ValueError(f"PPO config {path}: expected sections named by env id (RL Zoo format), got {type(data).__name__}")
    if env_id not in data:
        raise ValueError(f"{path} has no section for {env_id!r} (sections: {sorted(data)})")
    hp = dict(data[env_id])
    pk = hp.get("policy_kwargs")
    if isinstance(pk, str):
        import torch.nn as nn

        hp["policy_kwargs"] = eval(pk, {"__builtins__": {}}, {"dict": dict, "nn": nn})  # the zoo's convention
    return {k: v for k, v in hp.items() if k not in _ZOO_IGNORED}


def _timed_vec_env_class():
    from stable_baselines3.common.vec_env import VecEnvWrapper

    class TimedVecEnv(VecEnvWrapper):
        """Counts the wall time spent in the environments' steps (simulating)."""

        def __init__(self, venv):
            super().__init__(venv)
            self.sim_time_s = 0.0

        def reset(self):
            return self.venv.reset()

        def step_wait(self):
            import time

            t = time.perf_counter()
            out = self.venv.step_wait()
            self.sim_time_s += time.perf_counter() - t
            return out

    return TimedVecEnv


def _TimedVecEnv(venv):
    return _timed_vec_env_class()(venv)


class SB3Run:
    """A live SB3 model and the record of how it was trained, for exact checkpoints.

    It pickles to what rebuilds it: the algorithm, the environment id and arguments, the seed,
    the hyperparameters and the list of ``learn`` calls made (timesteps each). Unpickling builds
    the model from the seed and makes the same calls again: SB3 on the CPU with one torch thread
    is deterministic given its seed, and consecutive ``learn(..., reset_num_timesteps=False)``
    calls continue one another, so the rebuilt model is the one that was saved, without reading
    or writing any of SB3's private attributes. A resume costs the training time up to the
    checkpoint again."""

    def __init__(self, algo: str, env_id: str, env_kwargs: dict, seed: int, hp: dict, n_envs: int, penalty: float | None = None):
        # penalty: the weight of the margin requirements' reward penalty (stewart_env.wrappers.ConstraintPenalty), or None
        self.spec = (algo, env_id, dict(env_kwargs), int(seed), dict(hp), int(n_envs), None if penalty is None else float(penalty))
        self.chunks: list[int] = []
        self.best_sampled: tuple[float, Any] = (float("inf"), None)
        self.model = self._build()

    def _build(self):
        import torch
        from stable_baselines3.common.env_util import make_vec_env

        import stewart_env  # noqa: F401
        import stable_baselines3

        algo, env_id, env_kwargs, seed, hp, n_envs, penalty = self.spec
        torch.set_num_threads(1)
        hp = dict(hp)
        from .evaluator import episode_seed_base

        env_seed = episode_seed_base(seed)  # env i's first reset: + i, far from the held-out seeds 0 to 19
        wrap = {}
        if penalty is not None:
            from stewart_env.wrappers import ConstraintPenalty

            wrap = {"wrapper_class": ConstraintPenalty, "wrapper_kwargs": {"weight": penalty}}
        venv = _TimedVecEnv(make_vec_env(env_id, n_envs=n_envs, seed=env_seed, env_kwargs=env_kwargs, **wrap))
        policy = hp.pop("policy", "MlpPolicy")
        model = getattr(stable_baselines3, algo)(policy, venv, seed=seed, device="cpu", verbose=0, **hp)
        # SB3 seeds its environments with the model's seed (env i: seed + i, the held-out suite's
        # range for seeds 0-19): the first reset takes the run's training seeds instead
        model.get_env().seed(env_seed)
        return model

    @property
    def updates(self) -> int:
        return len(self.chunks)

    @property
    def sim_time_s(self) -> float:
        return self.model.get_env().sim_time_s

    def learn(self, timesteps: int, callback=None, max_episodes: int | None = None) -> None:
        """``model.learn`` for ``timesteps`` more, stopped (SB3's callback protocol) at the vector
        step in which the ``max_episodes``-th episode of this call ends, if that comes first: no
        update follows that step, so what the call learnt used no later episode."""
        from stable_baselines3.common.callbacks import CallbackList

        cb = callback
        if max_episodes is not None:
            stop = _stop_at_episodes_class()(int(max_episodes), self.model.num_timesteps + int(timesteps))
            cb = stop if callback is None else CallbackList([callback, stop])
        self.model.learn(total_timesteps=int(timesteps), reset_num_timesteps=not self.chunks, callback=cb, progress_bar=False)
        self.chunks.append((int(timesteps), None if max_episodes is None else int(max_episodes)))

    def __getstate__(self):
        return {"spec": self.spec, "chunks": list(self.chunks), "best_sampled": self.best_sampled}

    def __setstate__(self, d):
        self.spec, self.best_sampled = tuple(d["spec"]) + (None,) * (7 - len(d["spec"])), d["best_sampled"]  # a checkpoint from before the penalty
        self.chunks = []
        self.model = self._build()
        for chunk in d["chunks"]:  # the same calls again: the same model
            n, cap = (chunk, None) if isinstance(chunk, int) else chunk
            self.learn(n, max_episodes=cap)


def episode_ended(info: dict) -> bool:
    """Whether an environment's step ``info`` ends an episode (its final info holds the cost)."""
    return "cost" in info


def _stop_at_episodes_class():
    from stable_baselines3.common.callbacks import BaseCallback

    class StopAtEpisodes(BaseCallback):
        """Stops ``learn`` at the step in which the ``n``-th episode since it started ends; when
        that is the call's last step (``last_timestep``) and it ends exactly the ``n``-th, the
        call finishes as usual (PPO's update of a whole rollout)."""

        def __init__(self, n: int, last_timestep: int):
            super().__init__()
            self.n, self.last, self.ended = n, last_timestep, 0

        def _on_step(self) -> bool:
            self.ended += sum(episode_ended(info) for info in self.locals["infos"])
            return self.ended < self.n or (self.ended == self.n and self.model.num_timesteps >= self.last)

    return StopAtEpisodes


class PPOTuner(Tuner):
    name = "ppo"
    env_id = "StewartPD-v1"
    supports_tasks = False
    defaults = dict(config_file=DEFAULT_CONFIG, overrides=None)
    #: constraint=True: the task's margin requirements as a fixed-weight reward penalty in the
    #: training environments (stewart_env.wrappers.ConstraintPenalty; ``constraint_weight``,
    #: default DEFAULT_CONSTRAINT_WEIGHT, cost per unit of violation)
    takes_constraint = True
    constraint_by_penalty = True

    def __init__(self, **config: Any):
        from stewart_env.wrappers import check_constraint_weight

        w = config.pop("constraint_weight", None)
        super().__init__(**config)
        if w is not None:
            if not self.constrained:
                raise ValueError(f"{self.name}: constraint_weight is the weight of the penalty of constraint=True; set constraint=True too")
            self.config["constraint_weight"] = check_constraint_weight(self.name, w)  # recorded only when given: runs without it keep their identity

    def _penalty_weight(self) -> float | None:
        from stewart_env.wrappers import DEFAULT_CONSTRAINT_WEIGHT

        return float(self.config.get("constraint_weight", DEFAULT_CONSTRAINT_WEIGHT)) if self.constrained else None

    def _hyper(self) -> tuple[dict, int]:
        hp = load_zoo_config(self.config["config_file"], self.env_id)
        hp.update(self.config["overrides"] or {})
        n_envs = int(hp.pop("n_envs", 1))
        return hp, n_envs

    def _episode_timesteps(self, env_kwargs: dict) -> int:
        return 1

    def init_state(self, seed: int, budget: int):
        return None  # built lazily in iterate(), once the evaluator's env_kwargs are known

    algo = "PPO"

    def _build(self, seed: int, env_kwargs: dict) -> SB3Run:
        hp, n_envs = self._hyper()
        return SB3Run(self.algo, self.env_id, env_kwargs, seed, hp, n_envs, self._penalty_weight())

    def _reserve(self) -> int:
        return 1  # episodes kept for the final score

    def _per_update(self, model, episode_timesteps: int) -> int:
        """Timesteps of one iteration: one PPO update."""
        return model.n_steps * model.n_envs

    def iterate(self, state: RunState, evaluator, budget: int) -> None:
        from stable_baselines3.common.callbacks import BaseCallback

        if state.algo is None:
            state.algo = self._build(evaluator.seed, evaluator.env_kwargs)
        ps: SB3Run = state.algo
        model = ps.model
        ept = self._episode_timesteps(evaluator.env_kwargs)
        per_update = self._per_update(model, ept)
        # the episodes the budget has left: an update of episodes cut short by failures (the
        # gain-schedule env) would otherwise end more episodes than its timesteps assume
        left = budget - self._reserve() - state.episodes
        if left <= 0 and ps.updates:  # the budget's episodes are used
            state.done = True
            return
        if model.num_timesteps + per_update > (budget - self._reserve()) * ept:  # no room for one more update
            if ps.updates == 0:
                raise ValueError(
                    f"{self.name}: a budget of {budget} episodes ({(budget - self._reserve()) * ept} timesteps) is "
                    f"smaller than one {self.algo} update ({per_update} timesteps); raise --budget or "
                    "lower n_steps / n_envs (episodes_per_iteration for SAC) in the config"
                )
            state.done = True
            return
        costs, actions, infos = [], [], []

        class Collect(BaseCallback):
            def _on_step(self) -> bool:
                for i, info in enumerate(self.locals["infos"]):
                    if episode_ended(info) and len(costs) < left:  # an episode ended (those the stop's step ends past the budget are not counted: nothing learns from them)
                        costs.append(info["cost"])
                        acts = self.locals.get("clipped_actions", self.locals.get("actions"))
                        actions.append(np.asarray(acts[i], float))
                        infos.append({k: v for k, v in info.items() if k not in ("terminal_observation", "episode")})
                return True

        sim0 = ps.sim_time_s
        ps.learn(per_update, Collect(), max_episodes=left)
        evaluator.add_sim_time(ps.sim_time_s - sim0)
        if len(costs) >= left:  # the budget's last episode ended in this update
            state.done = True
        if costs:
            c = np.asarray(costs)
            i = int(np.argmin(c))
            if c[i] < ps.best_sampled[0]:
                ps.best_sampled = (float(c[i]), actions[i].tolist())
            state.record(c, np.asarray(actions), infos, state.wall_time_s)
        evaluator.set_counters(state.episodes)

    def snapshot(self, state: RunState, evaluator) -> dict | None:
        """The deterministic policy's action for the task (what ``finalize`` would return now)."""
        if state.algo is None:
            return None
        action, _ = state.algo.model.predict(self._task_obs(evaluator.env_kwargs), deterministic=True)
        return {"action": np.clip(np.asarray(action, float), -1, 1).tolist()}

    def _task_obs(self, env_kwargs: dict) -> np.ndarray:
        from stewart_env.envs.task import TaskConfig, task_features

        task = TaskConfig.build(**env_kwargs)
        pay = task.payload if task.payload_range is None else 0.5 * sum(task.payload_range)
        return task_features(task, pay)

    def finalize(self, state: RunState, evaluator, budget: int) -> None:
        if state.algo is None:
            raise RuntimeError(f"budget {budget} is smaller than one {self.algo} update")
        model = state.algo.model
        action, _ = model.predict(self._task_obs(evaluator.env_kwargs), deterministic=True)
        A = np.clip(np.asarray(action, float), -1, 1)[None]
        costs, infos = evaluator.evaluate(A)
        state.episodes = evaluator.episodes
        state.best_cost, state.best_action, state.best_info = float(costs[0]), A[0], infos[0]
        state.history.append({"episodes": state.episodes, "best_cost": min(state.history[-1]["best_cost"], float(costs[0])) if state.history else float(costs[0]), "wall_time_s": state.wall_time_s})
        self.policy = model

    def result(self, state, seed, budget, evaluator):
        res = super().result(state, seed, budget, evaluator)
        res.extra["best_sampled_cost"] = state.algo.best_sampled[0] if state.algo else None
        res.extra["best_sampled_action"] = state.algo.best_sampled[1] if state.algo else None
        res.extra["hyperparameters"] = {k: repr(v) for k, v in self._hyper()[0].items()}
        res.extra["sb3_algo"] = self.algo  # the class that loads policy.zip
        return res


class PPOScheduleTuner(PPOTuner):
    """PPO on StewartGainSchedule-v1: learns a gain-scheduling policy."""

    name = "ppo-schedule"
    env_id = "StewartGainSchedule-v1"
    delivers_gains = False  # its final policy
    def _episode_timesteps(self, env_kwargs: dict) -> int:
        from stewart_env.envs.task import TaskConfig

        kw = dict(env_kwargs)
        interval = kw.pop("control_interval", None)
        kw.pop("render_mode", None)
        task = TaskConfig.build(**kw)
        interval = 0.01 * task.time_scale if interval is None else float(interval)
        return int(np.ceil(task.t_end / interval - 1e-9))

    def _reserve(self) -> int:
        return 0

    def snapshot(self, state: RunState, evaluator) -> dict | None:
        """The policy's weights now (``policy.state_dict()``, base64 of ``torch.save``)."""
        import base64
        import io

        import torch

        if state.algo is None:
            return None
        buf = io.BytesIO()
        torch.save(state.algo.model.policy.state_dict(), buf)
        return {"policy_state": base64.b64encode(buf.getvalue()).decode()}

    def finalize(self, state: RunState, evaluator, budget: int) -> None:
        import gymnasium as gym

        if state.algo is None:
            raise RuntimeError(f"budget {budget} is smaller than one {self.algo} update")
        model = state.algo.model
        env = gym.make(self.env_id, **evaluator.env_kwargs)
        obs, _ = env.reset(seed=evaluator.seed_base)
        total, gains = 0.0, []
        while True:
            action, _ = model.predict(obs, deterministic=True)
            obs, r, term, trunc, info = env.step(action)
            kp, kd = action_to_gains(np.clip(action, -1, 1), evaluator.gain_box)
            gains.append(np.concatenate([kp, kd]))
            total += r
            if term or trunc:
                break
        g = np.exp(np.mean(np.log(gains), axis=0))
        from stewart_env.gains import gains_to_action

        state.best_cost, state.best_action, state.best_info = -total, gains_to_action(g[:6], g[6:], evaluator.gain_box).astype(float), info
        self.policy = model
