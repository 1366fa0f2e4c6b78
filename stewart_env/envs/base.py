"""What both environments share: the task, payload draws, action checks and rendering."""

from __future__ import annotations

import math
from typing import Any

import gymnasium as gym
import numpy as np

from ..gains import check_action as _check_action
from .task import TaskConfig

__all__ = ["StewartTaskEnv", "check_action"]


def check_action(action: Any, shape: tuple[int, ...] = (12,)) -> tuple[np.ndarray, bool]:
    """Validate an action (:func:`stewart_env.gains.check_action`): NaN/inf raise naming the
    component, wrong shapes raise, values outside [-1, 1] are clipped (returned flag True)."""
    return _check_action(action, shape)


class StewartTaskEnv(gym.Env):
    """Base class: subclasses set the spaces and implement ``step`` and :meth:`_frame_state`."""

    metadata = {"render_modes": ["human", "rgb_array"], "render_fps": 30}

    def _setup_task(self, render_mode: str | None, task: dict) -> None:
        self.task = self._base_task = TaskConfig.build(**task)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.render_mode = render_mode
        self._set_episode(self.task.episode(self.task.payload))
        self._noise_seed = 0
        self._renderer = None
        self._needs_reset = True

    def _set_episode(self, episode) -> None:
        self.episode = episode
        self._payload = episode.payload
        self.model = episode.model
        self.mission = episode.mission

    def _reset_task(self, seed: int | None) -> None:
        """Seed, draw the task (with a training ``distribution``), the payload (with
        ``payload_range``), the randomised machine and actuator (with ``randomise``) and the
        sensor noise seed, and take that episode's task."""
        gym.Env.reset(self, seed=seed)
        if self._base_task.distribution is not None:  # the multi protocol: this episode's mission
            self.task = self._base_task.draw(self.np_random)
        episode, self._noise_seed = self.task.sample_episode(self.np_random)
        self._set_episode(episode)
        self._needs_reset = False

    @property
    def gain_box(self):
        """The machine's gain box (:class:`~stewart_env.gains.GainBox`): ``gain_box.to_gains(a)``
        maps an action to ``(kp, kd)``, ``gain_box.to_action(kp, kd)`` back."""
        return self.task.gain_box

    @property
    def machine(self):
        """The machine of the task (:class:`~stewart_env.machine.Machine`)."""
        return self.task.machine_spec

    def _sim_kwargs(self) -> dict[str, Any]:
        return self.task.sim_kwargs(self.episode, self._noise_seed)

    def _episode_info(self, kp: np.ndarray, kd: np.ndarray, traj, clipped: bool) -> dict[str, Any]:
        """The final ``info`` of an episode: gains, cost and its terms, metrics, failure. Every
        number is finite: a settling or rise time that did not happen reads as the horizon."""
        terms = self.task.cost(traj.metrics, traj.failure, self.model)
        m = traj.metrics
        T = self.task.t_end

        def fin(v: float, default: float) -> float:
            v = float(v)
            return v if math.isfinite(v) else float(default)

        return {
            "kp": np.asarray(kp, float).copy(),
            "kd": np.asarray(kd, float).copy(),
            **{k: float(v) for k, v in terms.items()},
            "objective": self.task.objective,
            "settling_time": fin(m["settling_time_raw"], T),
            "settled": bool(m["settled"]),
            "overshoot": fin(m["overshoot"], 0.0),
            "rise_time": fin(m["rise_time"], T),
            "steady_state_error": fin(m["steady_state_error"], 0.0),
            "final_error": fin(m["final_error"], 0.0),
            "peak_force": fin(m["peak_force"], 0.0),
            "task_error_max": fin(m["task_error_max"], 0.0),
            "task_error_rms": fin(m["task_error_rms"], 0.0),
            "peak_force_stages": fin(m["peak_force_stages"], 0.0),
            "payload": float(self._payload),
            **{k: float(v) for k, v in self.episode.domain.items()},
            "failure": traj.failure,
            "action_clipped": bool(clipped),
        }

    def _frame_state(self) -> dict[str, Any]:
        """What to draw now: ``q`` (pose), ``F`` (leg forces or None), ``title``, and optionally
        ``path`` (platform-centre positions) and ``lines`` (text)."""
        raise NotImplementedError

    def _info_lines(self, info: dict | None) -> list[str]:
        """Text for the picture: payload, mission, and (after an episode) its cost and failure."""
        lines = [f"{self.task.mission}, payload {self._payload:g} kg" + (", gravity comp." if self.task.gravity_compensation else "")]
        if info and "cost" in info:
            lines.append(f"cost {info['cost']:.4f} ({self.task.objective})")
            if info.get("failure"):
                lines.append(f"FAILED: {info['failure']}"[:70])
        return lines

    def render(self):
        if self.render_mode is None:
            gym.logger.warn("render() called without a render_mode; pass render_mode='rgb_array' or 'human'")
            return None
        if self._renderer is None:
            from ..rendering import StewartRenderer

            self._renderer = StewartRenderer(self.model)
        img = self._renderer.frame(**self._frame_state())
        if self.render_mode == "human":
            self._renderer.show(img)
            return None
        return img

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
