"""A native vector form of StewartPD-v0: one ``simulate_batch`` call per step for all sub-envs.

``gym.make_vec("StewartPD-v0", num_envs=64, vectorization_mode="vector_entry_point")`` builds it.
It keeps one :class:`StewartPDEnv` per slot for the bookkeeping (seeding, payload draws,
observations, infos) and runs the rollouts of every slot that steps in one batch on both cores,
so it returns exactly what ``SyncVectorEnv`` over the same envs returns.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..simulator import simulate_batch
from .stewart_pd import StewartPDEnv

__all__ = ["StewartPDVectorEnv", "seed_list", "merge_infos"]


def seed_list(seed: int | list[int | None] | None, num_envs: int) -> list[int | None]:
    """Per-slot reset seeds as ``SyncVectorEnv`` takes them: None, ``seed + i``, or a list."""
    if seed is None:
        return [None] * num_envs
    if isinstance(seed, int):
        return [seed + i for i in range(num_envs)]
    seeds = list(seed)
    if len(seeds) != num_envs:
        raise ValueError(f"seed list must have length num_envs={num_envs}, got {len(seeds)}")
    return seeds


def merge_infos(venv: VectorEnv, env_infos: list) -> dict:
    """The batched infos of per-slot infos; a ``(final, reset)`` pair (SAME_STEP) adds the
    ``final_obs`` / ``final_info`` first, then the reset's info, as ``SyncVectorEnv`` does.

    The result is exactly what ``VectorEnv._add_info`` builds slot by slot (the same keys in the
    same order, masks, dtypes and values), built key by key instead: a batch of 64 episode ends
    costs a sixth of the time."""
    items: list = []
    for i, info in enumerate(env_infos):
        if isinstance(info, tuple):
            items += [(i, info[0]), (i, info[1])]
        else:
            items.append((i, info))
    return _merge(venv, items)


def _merge(venv: VectorEnv, items: list) -> dict:
    N = venv.num_envs
    # the columns, key -> (slots, values), in the order gymnasium meets the keys
    if items and _same_keys(items):  # every info has the same keys in the same order (episode ends): zipped at once
        idx = [i for i, _ in items]
        unique = len(set(idx)) == len(idx)
        columns = {key: (idx, vals, unique) for key, vals in zip(items[0][1], zip(*(info.values() for _, info in items)))}
    else:
        cols: dict = {}
        for i, info in items:
            for key, value in info.items():
                c = cols.get(key)
                if c is None:
                    cols[key] = c = ([], [])
                c[0].append(i)
                c[1].append(value)
        columns = {key: (idx, vals, len(set(idx)) == len(idx)) for key, (idx, vals) in cols.items()}
    out: dict = {}
    for key, (idx, vals, unique) in columns.items():
        nested = [isinstance(v, dict) for v in vals]
        if any(nested) and not all(nested):  # a key that is a dict in some slots only: gymnasium's own way
            infos: dict = {}
            for i, info in items:
                infos = venv._add_info(infos, info, i)
            return infos
        if key == "final_obs":
            array = np.full(N, None, dtype=object)
            for i, v in zip(idx, vals):
                array[i] = v
        elif nested[0]:
            array = _merge(venv, list(zip(idx, vals)))
        else:
            v0 = vals[0]
            t0 = type(v0)
            if t0 in (int, float, bool) or issubclass(t0, np.number):
                array = np.zeros(N, dtype=t0)
            elif isinstance(v0, np.ndarray):
                array = np.zeros((N, *v0.shape), dtype=v0.dtype)
            else:
                array = np.full(N, None, dtype=object)
            if array.dtype != object and unique and all(type(v) is t0 for v in vals) and (
                t0 is not np.ndarray or all(v.shape == v0.shape and v.dtype == v0.dtype for v in vals)
            ):  # one type (and shape): the values at once, exactly what slot-by-slot assignment writes
                array[idx] = np.array(vals, dtype=array.dtype)
            else:
                for i, v in zip(idx, vals):
                    array[i] = v
        mask = np.zeros(N, dtype=np.bool_)
        mask[idx] = True
        out[key], out[f"_{key}"] = array, mask
    return out


def _same_keys(items: list) -> bool:
    """Whether every info of ``items`` has the keys of the first, in the same order."""
    k0 = tuple(items[0][1])
    return all(type(info) is dict and tuple(info) == k0 for _, info in items)


class StewartPDVectorEnv(VectorEnv):
    """``num_envs`` copies of StewartPD-v0 evaluated together (see the module docstring).

    Arguments: ``num_envs``, ``autoreset_mode`` (``AutoresetMode.NEXT_STEP`` as in
    ``SyncVectorEnv`` by default, or ``SAME_STEP``), and the keyword arguments of StewartPD-v0.
    """

    metadata = {**StewartPDEnv.metadata, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, max_episode_steps: int | None = None, **kwargs: Any):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs!r}")
        self.num_envs = int(num_envs)
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {autoreset_mode!r}")
        self.metadata = {**StewartPDEnv.metadata, "autoreset_mode": self.autoreset_mode}
        self.envs = [StewartPDEnv(**kwargs) for _ in range(self.num_envs)]
        self.render_mode = self.envs[0].render_mode
        self.single_action_space = self.envs[0].action_space
        self.single_observation_space = self.envs[0].observation_space
        self.action_space = batch_space(self.single_action_space, self.num_envs)
        self.observation_space = batch_space(self.single_observation_space, self.num_envs)
        self._obs = np.zeros((self.num_envs,) + self.single_observation_space.shape, np.float32)
        self._autoreset = np.zeros(self.num_envs, dtype=bool)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        seeds = seed_list(seed, self.num_envs)
        infos: dict = {}
        for i, (env, s) in enumerate(zip(self.envs, seeds)):
            self._obs[i], info = env.reset(seed=s, options=options)
            infos = self._add_info(infos, info, i)
        self._autoreset[:] = False
        return self._obs.copy(), infos

    def step(self, actions: Any):
        actions = np.asarray(actions)
        if actions.shape != (self.num_envs,) + self.single_action_space.shape:
            raise ValueError(f"actions must have shape {(self.num_envs,) + self.single_action_space.shape}, got {actions.shape}")
        rewards = np.zeros(self.num_envs)
        terminated = np.zeros(self.num_envs, dtype=bool)
        truncated = np.zeros(self.num_envs, dtype=bool)
        env_infos: list[dict | None] = [None] * self.num_envs
        stepping = [i for i in range(self.num_envs) if not (self.autoreset_mode == AutoresetMode.NEXT_STEP and self._autoreset[i])]
        for i in range(self.num_envs):
            if i not in stepping:
                self._obs[i], env_infos[i] = self.envs[i].reset()
        if stepping:
            decoded = {i: self.envs[i].decode(actions[i]) for i in stepping}
            for i in stepping:
                if self.envs[i]._needs_reset:
                    raise RuntimeError("call reset() before step()")
            trajs = self._simulate(stepping, decoded)
            for i in stepping:
                (kp, kd, clipped), traj = decoded[i], trajs[i]
                self._obs[i], rewards[i], terminated[i], truncated[i], info = self.envs[i].outcome(kp, kd, clipped, traj)
                if self.autoreset_mode == AutoresetMode.SAME_STEP:
                    info = {"final_obs": self._obs[i].copy(), "final_info": info}
                    self._obs[i], reset_info = self.envs[i].reset()
                    env_infos[i] = (info, reset_info)
                else:
                    env_infos[i] = info
        infos = merge_infos(self, env_infos)
        self._autoreset = terminated | truncated
        return self._obs.copy(), rewards, terminated, truncated, infos

    def _simulate(self, stepping: list[int], decoded: dict) -> dict:
        """Every stepping slot's rollout: one ``simulate_batch`` per set-up. Slots that differ only
        in payload, actuator or noise seed share one; a slot's drawn task (mission, gravity
        compensation, with ``distribution``) and its randomised masses are part of its set-up."""
        groups: dict = {}
        for i in stepping:
            env = self.envs[i]
            d = env.episode.domain
            masses = tuple((k, d[k]) for k in ("platform_mass_scale", "platform_inertia_scale", "leg_mass_scale") if k in d)
            groups.setdefault((env.task.draw_key, masses), []).append(i)
        out = {}
        for idx in groups.values():
            e0 = self.envs[idx[0]]
            kw = e0._sim_kwargs()
            if "actuator" in kw:
                kw["actuator"] = [self.envs[i].episode.actuator for i in idx]
            if "noise_seed" in kw:
                kw["noise_seed"] = [self.envs[i]._noise_seed for i in idx]
            trajs = simulate_batch(
                e0.model, np.stack([decoded[i][0] for i in idx]), np.stack([decoded[i][1] for i in idx]), e0.mission,
                **kw, payload=[self.envs[i].model.payload for i in idx],
                record=self.render_mode is not None, sample_dt=e0._sample_dt() if self.render_mode is not None else None,
            )  # fmt: skip
            out.update(zip(idx, trajs))
        return out

    def render(self):
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
