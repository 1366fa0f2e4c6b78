"""A native vector form of StewartGainSchedule-v1: one compiled call advances every sub-env.

``gym.make_vec("StewartGainSchedule-v1", num_envs=64, vectorization_mode="vector_entry_point")``
builds it. It keeps one :class:`StewartGainScheduleEnv` per slot for what happens once per episode
(seeding, payload and machine draws, the hold start, the final info) and holds every slot's
rollout state in shared arrays, which one parallel kernel call (``simulator._advance_many``)
advances by one control interval; actions, observations and the running rewards are computed for
all slots at once. It returns exactly what ``SyncVectorEnv`` over the same envs returns.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from .. import simulator as sim
from ..gains import _gains_of_valid_action
from .gain_schedule import OBS_CLIP, StewartGainScheduleEnv
from .vector import merge_infos, seed_list

__all__ = ["StewartGainScheduleVectorEnv"]


class StewartGainScheduleVectorEnv(VectorEnv):
    """``num_envs`` copies of StewartGainSchedule-v1 stepped together (see the module docstring).

    Arguments: ``num_envs``, ``autoreset_mode`` (``NEXT_STEP`` as in ``SyncVectorEnv`` by
    default, or ``SAME_STEP``), and the keyword arguments of StewartGainSchedule-v1.
    """

    metadata = {**StewartGainScheduleEnv.metadata, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(self, num_envs: int = 1, autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, max_episode_steps: int | None = None, **kwargs: Any):
        if int(num_envs) < 1:
            raise ValueError(f"num_envs must be >= 1, got {num_envs!r}")
        self.num_envs = N = int(num_envs)
        self.autoreset_mode = AutoresetMode(autoreset_mode)
        if self.autoreset_mode not in (AutoresetMode.NEXT_STEP, AutoresetMode.SAME_STEP):
            raise ValueError(f"autoreset_mode must be NEXT_STEP or SAME_STEP, got {autoreset_mode!r}")
        self.metadata = {**StewartGainScheduleEnv.metadata, "autoreset_mode": self.autoreset_mode}
        self.envs = [StewartGainScheduleEnv(**kwargs) for _ in range(N)]
        e0 = self.envs[0]
        self.render_mode = e0.render_mode
        self.single_action_space = e0.action_space
        self.single_observation_space = e0.observation_space
        self.action_space = batch_space(self.single_action_space, N)
        self.observation_space = batch_space(self.single_observation_space, N)
        self.task = e0.task
        # the shared mission: references, horizon, scale (every slot has the same task)
        self._rate_time = e0._rate_time
        probe = e0._start_rollout(np.full(6, e0.gain_box.centre[0]))
        s = probe.setup
        self._s = s
        self._n = n = s["n_steps"]
        self._steps = e0._steps_per_action
        self.X = np.zeros((N, 18))
        self.ACC = np.zeros((N, probe._acc.shape[0]))
        self.FHOLD = np.zeros((N, 6))
        self.LH = np.zeros((N, n + 1, 6))
        self.DLH = np.zeros((N, n + 1, 6))
        self.CH = np.zeros((N, n + 1))
        self.Lb, self.dLb, self.Fb, self.Ub = (np.zeros((N, 6)) for _ in range(4))
        self.K = np.zeros(N, np.int64)
        self.CONT = np.zeros(N, bool)
        self.STARTED = np.zeros(N, bool)
        self.MP = np.zeros(N)
        self.LEGP = np.zeros((N, 6, 10))
        self.IP = np.zeros((N, 3, 3))
        self.FLIM = np.full(N, np.inf)
        self.TAU = np.zeros(N)
        self.FFF = np.zeros((N,) + probe._Fff.shape)
        S = probe._noiseL.shape[1]
        self.NL = np.zeros((N, S, 6))
        self.NDL = np.zeros((N, S, 6))
        self._rollouts: list = [None] * N
        self._features = np.zeros((N, self.task.n_features), np.float32)
        self._cost_so_far = np.zeros(N)
        self._obs = np.zeros((N,) + self.single_observation_space.shape, np.float32)
        self._autoreset = np.zeros(N, dtype=bool)

    # ------------------------------------------------------------------ per-episode work, per slot
    def _reset_slot(self, i: int, seed: int | None, options: dict | None):
        obs, info = self.envs[i].reset(seed=seed, options=options)
        self._rollouts[i] = None
        self.STARTED[i] = False
        self.ACC[i, sim._A_STATUS] = sim.STATUS_OK
        self._cost_so_far[i] = 0.0
        self._features[i] = self.envs[i].episode.features
        return obs, info

    def _start_slot(self, i: int, kp: np.ndarray) -> None:
        """Build slot i's rollout (a hold start needs the first gains) and move its state into
        the shared arrays, leaving the rollout object looking at its rows."""
        env = self.envs[i]
        r = env._start_rollout(kp)
        env._rollout = r
        nx = r.x.shape[0]
        self.X[i, :nx] = r.x
        self.ACC[i] = r._acc
        self.FHOLD[i] = r._Fhold
        r.x, r._acc, r._Fhold = self.X[i, :nx], self.ACC[i], self.FHOLD[i]
        r._Lh, r._dLh, r._Ch = self.LH[i], self.DLH[i], self.CH[i]
        r.L, r.dL, r.F, r.F_cmd = self.Lb[i], self.dLb[i], self.Fb[i], self.Ub[i]
        kpar = r.model.kernel_params()
        self.MP[i], self.LEGP[i], self.IP[i] = kpar.mp, kpar.legp, kpar.Ip
        self.FLIM[i], self.TAU[i] = r._flim[0], r._tau[0]
        self.FFF[i] = r._Fff
        if self.NL.shape[1]:
            self.NL[i], self.NDL[i] = r._noiseL[0], r._noisedL[0]
        self.K[i] = 0
        self.CONT[i] = False
        self.STARTED[i] = False
        self._rollouts[i] = r

    # ------------------------------------------------------------------ gymnasium API
    def reset(self, *, seed: int | list[int | None] | None = None, options: dict | None = None):
        infos: dict = {}
        for i, s in enumerate(seed_list(seed, self.num_envs)):
            self._obs[i], info = self._reset_slot(i, s, options)
            infos = self._add_info(infos, info, i)
        self._autoreset[:] = False
        return self._obs.copy(), infos

    def _decode(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        raw = np.asarray(actions)
        shape = (self.num_envs,) + self.single_action_space.shape
        if raw.shape != shape:
            raise ValueError(f"actions must have shape {shape}, got {raw.shape}")
        if raw.dtype.kind not in "iuf":
            raise ValueError(f"actions must be real numbers, got dtype {raw.dtype}")
        a = raw.astype(np.float64)
        bad = ~np.isfinite(a)
        if bad.any():
            i, c = np.argwhere(bad)[0]
            raise ValueError(f"actions must be finite; actions[{i}, {c}] = {a[i, c]}")
        clipped = np.any(np.abs(a) > 1.0, axis=1)
        kp, kd = _gains_of_valid_action(np.clip(a, -1.0, 1.0), self.task.gain_box)  # checked above
        return kp, kd, clipped

    def step(self, actions: Any):
        N = self.num_envs
        kp, kd, clipped = self._decode(actions)
        rewards = np.zeros(N)
        terminated = np.zeros(N, dtype=bool)
        truncated = np.zeros(N, dtype=bool)
        env_infos: list = [None] * N
        if self.autoreset_mode == AutoresetMode.NEXT_STEP:
            stepping = np.flatnonzero(~self._autoreset)
            for i in np.flatnonzero(self._autoreset).tolist():
                self._obs[i], env_infos[i] = self._reset_slot(i, None, None)
        else:
            stepping = np.arange(N)
        for i in stepping.tolist():
            if self.envs[i]._needs_reset:
                raise RuntimeError("call reset() before step()")
            if self._rollouts[i] is None:
                self._start_slot(i, kp[i])
        st = stepping
        # the slots still running (a rollout's ``done``, for all of them at once)
        was_done = (self.ACC[st, sim._A_STATUS] != sim.STATUS_OK) | (self.STARTED[st] & (self.K[st] >= self._n))
        live = st[~was_done]
        K1 = np.minimum(self.K + self._steps, self._n)
        if live.size:
            s = self._s
            kpar = self.envs[0].model.kernel_params()
            lo, hi = self.envs[0].model.stroke
            sim._advance_many(
                live, self.X, self.ACC, self.FHOLD, self.LH, self.DLH, self.CH, self.K, K1, self.CONT,
                s["Lr"], s["dLr"], self.FFF, s["pose"], s["const"], kp, kd, s["dt"], s["sample_every"], s["hold_every"],
                s["n_fine"], s["n_sub"], kpar.B, kpar.P, self.LEGP, self.MP, self.IP, kpar.g, lo, hi, s["A"], s["dnorm"],
                None if self._all_ideal() else self.FLIM, self.TAU, s["delay"], self.NL, self.NDL, self.Lb, self.dLb, self.Fb, self.Ub,
            )  # fmt: skip
        failed = self.ACC[:, sim._A_STATUS] != sim.STATUS_OK
        dt = self._s["dt"]
        if live.size:  # the rollouts' step counters (a failed one stops at its failure), as arrays
            self.K[live] = np.where(failed[live], np.rint(self.ACC[live, sim._A_T] / dt).astype(np.int64), K1[live])
            self.CONT[live] = True
            self.STARTED[live] = True
            self._observe(live)
        live_mask = np.zeros(N, bool)
        live_mask[live] = True
        for i in stepping[~live_mask[stepping]].tolist():  # done before this step (a hold start without an equilibrium)
            self._obs[i] = self.envs[i]._obs()
        # running costs for every slot at once: the same operations as task.running_cost
        w = self.task.time_weights.w1
        iae = self.ACC[:, sim._A_IAE]
        total = w * iae / (1.0 if self.task.is_step else self.task.scale)
        done = failed | (self.STARTED & (self.K >= self._n))
        step_mask = np.zeros(N, bool)
        step_mask[st] = True
        ending = np.flatnonzero(step_mask & done)
        t = self.K * dt
        finals: dict[int, dict] = {}
        for i in ending.tolist():
            r, env = self._rollouts[i], self.envs[i]
            self._sync(i)
            if live_mask[i]:
                r._last_kp = kp[i]
            info = {"kp": kp[i].copy(), "kd": kd[i].copy(), "t": r.t, "action_clipped": bool(clipped[i]), "failure": None}
            info.update(env._episode_info(kp[i], kd[i], r.result(), bool(clipped[i])))
            env._last_info = info
            env._needs_reset = True
            total[i] = info["cost"]
            finals[i] = info
        rewards[st] = -(total[st] - self._cost_so_far[st])
        self._cost_so_far[st] = total[st]
        terminated[st] = failed[st]
        truncated[st] = done[st] & ~failed[st]
        if not finals and len(stepping) == N:  # the common step: every slot mid-episode
            infos = {
                "kp": kp.copy(), "_kp": np.ones(N, bool), "kd": kd.copy(), "_kd": np.ones(N, bool),
                "t": t.astype(float), "_t": np.ones(N, bool), "action_clipped": clipped.copy(), "_action_clipped": np.ones(N, bool),
                "failure": np.full(N, None, dtype=object), "_failure": np.ones(N, bool),
            }  # fmt: skip
            self._autoreset = terminated | truncated
            return self._obs.copy(), rewards, terminated, truncated, infos
        for i in stepping.tolist():
            info = finals.get(i) or {"kp": kp[i].copy(), "kd": kd[i].copy(), "t": float(t[i]), "action_clipped": bool(clipped[i]), "failure": None}
            if self.autoreset_mode == AutoresetMode.SAME_STEP and (terminated[i] or truncated[i]):
                final = {"final_obs": self._obs[i].copy(), "final_info": info}
                self._obs[i], reset_info = self._reset_slot(i, None, None)
                env_infos[i] = (final, reset_info)
            else:
                env_infos[i] = info
        infos = merge_infos(self, env_infos)
        self._autoreset = terminated | truncated
        return self._obs.copy(), rewards, terminated, truncated, infos

    def _sync(self, i: int) -> None:
        """Slot ``i``'s rollout object told its step counter (the step keeps them in arrays)."""
        r = self._rollouts[i]
        if r is not None:
            r.k, r._started = int(self.K[i]), bool(self.STARTED[i])

    def _all_ideal(self) -> bool:
        """Every slot's actuator is ideal (the kernels then run their specialisation without actuator code)."""
        return bool(np.all(np.isinf(self.FLIM)) and np.all(self.TAU == 0.0))

    def _observe(self, idx: np.ndarray) -> None:
        """The observations of slots ``idx`` after a step, for all of them at once (the
        arithmetic of :meth:`StewartGainScheduleEnv._obs`)."""
        s = self._s
        A = self.task.scale
        if s["const"]:
            Lr, dLr = s["Lr"][0], s["dLr"][0]
        else:
            j = 2 * self.K[idx]
            Lr, dLr = s["Lr"][j], s["dLr"][j]
        e = np.clip((Lr - self.Lb[idx]) / A, -OBS_CLIP, OBS_CLIP)
        ed = np.clip((dLr - self.dLb[idx]) * self._rate_time / A, -OBS_CLIP, OBS_CLIP)
        tt = np.minimum(1.0, self.K[idx] * s["dt"] / self.task.t_end)
        self._obs[idx] = np.concatenate([e, ed, tt[:, None], self._features[idx]], axis=1).astype(np.float32)

    def render(self):
        for i in range(self.num_envs):
            self._sync(i)
        return tuple(env.render() for env in self.envs)

    def close_extras(self, **kwargs: Any) -> None:
        for env in self.envs:
            env.close()
