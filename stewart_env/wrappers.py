"""Gymnasium wrappers of the environments.

:class:`ConstraintPenalty` is how the reinforcement learners see the margin requirements: a
fixed-weight penalty on the reward (the exterior penalty method; safe-RL's Lagrangian methods
learn the weight, this one keeps it fixed so a run's objective is known in advance).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

__all__ = ["ConstraintPenalty", "DEFAULT_CONSTRAINT_WEIGHT", "check_constraint_weight"]

#: the penalty per unit of constraint violation, in eq. 16 cost units: a requirement missed by
#: 10 % costs 1.0, about the realistic training step's cost of the loop-shaping design; an unstable
#: loop (violation 4 with the default four requirements) costs 40, far below a stroke failure
DEFAULT_CONSTRAINT_WEIGHT = 10.0


def check_constraint_weight(name: str, value: Any) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)) or not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name}: constraint_weight must be a finite positive number (cost per unit of violation), got {value!r}")
    return float(value)


class ConstraintPenalty(gym.Wrapper):
    """The reward less ``weight`` x the episode's constraint violation, taken at its last step.

    The violation is the task's (:mod:`stewart_env.constraint`: the relative shortfalls of the
    margin requirements, summed, 0 when they hold) of the gains the episode commanded: on
    StewartPD-v1 its one gain set (``info["constraint_violation"]``, which the environment reports);
    on StewartGainSchedule-v1 the worst over up to ``checks`` of the distinct gain sets it
    commanded, evenly spaced in the order they came, the last included (frozen-gain margins, as the
    board certifies a schedule; each check costs a few milliseconds). The last step's ``info``
    gets ``constraint_violation`` (that worst) and ``constraint_penalty`` (what was subtracted);
    ``info["cost"]`` is left as the environment computed it. A task without margin requirements is
    refused."""

    def __init__(self, env: gym.Env, weight: float = DEFAULT_CONSTRAINT_WEIGHT, checks: int = 4):
        super().__init__(env)
        self.weight = check_constraint_weight("ConstraintPenalty", weight)
        if isinstance(checks, bool) or not isinstance(checks, (int, np.integer)) or checks < 1:
            raise ValueError(f"ConstraintPenalty: checks must be an integer >= 1, got {checks!r}")
        self.checks = int(checks)
        self._constraint = env.unwrapped.task.margin_constraint()
        if self._constraint is None:
            raise ValueError(f"ConstraintPenalty: the task of {env.unwrapped.spec.id if env.unwrapped.spec else type(env.unwrapped).__name__} "
                             "has no margin requirement (use preset='realistic' or requirements= with a margin key)")  # fmt: skip
        self._gains: dict[bytes, tuple[np.ndarray, np.ndarray]] = {}

    def reset(self, **kwargs):
        self._gains = {}
        return self.env.reset(**kwargs)

    def step(self, action):
        obs, reward, terminated, truncated, info = self.env.step(action)
        kp, kd = info.get("kp"), info.get("kd")
        if kp is not None:
            g = (np.asarray(kp, float).copy(), np.asarray(kd, float).copy())
            self._gains.setdefault(np.concatenate(g).tobytes(), g)
        if terminated or truncated:
            v = self._violation(info)
            info = dict(info, constraint_violation=v, constraint_penalty=self.weight * v)
            reward = float(reward) - self.weight * v
            self._gains = {}
        return obs, reward, terminated, truncated, info

    def _violation(self, info: dict) -> float:
        sets = list(self._gains.values())
        if len(sets) == 1 and "constraint_violation" in info:
            return float(info["constraint_violation"])  # the environment's own number for its gains
        if not sets:
            return 0.0
        if len(sets) > self.checks:
            sets = [sets[i] for i in np.unique(np.linspace(0, len(sets) - 1, self.checks).round().astype(int))]
        return float(max(self._constraint.evaluate(kp, kd)["constraint_violation"] for kp, kd in sets))
