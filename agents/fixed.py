"""Fixed entries and the model-based tuner: gains chosen without any search.

* ``paper``: the seed paper's published GA gains (Section V).
* ``midrange``: the geometric centre of the Table I box (Kp = 1e5 N/m, Kd = 1e4 N s/m).
* ``model``: gains from the model itself, no simulation. Each leg is treated as a mass-spring-
  damper: its effective mass is the diagonal of the leg-space mass matrix at home,
  ``M_L = J^-T M J^-1`` (the platform, payload and legs as seen by that actuator). The
  stiffness is set by a bandwidth ``omega`` (default: the largest the Kp bound allows for the
  heaviest leg), ``Kp = m omega^2``, and the damping by a target ratio ``zeta`` (0.8: the
  second-order response with the shortest 2 % settling time has zeta ~ 0.78),
  ``Kd = 2 zeta sqrt(Kp m)``; both are clipped into the box.

Each is scored once (one episode), so ``episodes_used`` is 1.
"""

from __future__ import annotations

import numpy as np

from stewart_env.gains import KD_BOUNDS, KP_BOUNDS, PAPER_GAINS, gains_to_action

from .base import RunState, Tuner

__all__ = ["PaperGains", "MidrangeGains", "ModelBasedTuner", "model_based_gains"]


def model_based_gains(model, zeta: float = 0.8, omega: float | None = None) -> tuple[np.ndarray, np.ndarray]:
    """``(kp, kd)`` from the leg-space mass at home, a damping ratio and a bandwidth (rad/s)."""
    if not (zeta > 0):
        raise ValueError(f"zeta must be > 0, got {zeta!r}")
    M, _ = model.mass_matrix(model.home)
    Jinv = np.linalg.inv(model.leg_jacobian(model.home))
    m = np.diag(Jinv.T @ M @ Jinv)
    if omega is None:
        omega = float(np.sqrt(KP_BOUNDS[1] / m.max()))
    elif not (omega > 0):
        raise ValueError(f"omega must be > 0 rad/s, got {omega!r}")
    kp = np.clip(m * omega**2, *KP_BOUNDS)
    kd = np.clip(2 * zeta * np.sqrt(kp * m), *KD_BOUNDS)
    return kp, kd


class _Fixed(Tuner):
    defaults: dict = {}

    def gains(self, evaluator) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def init_state(self, seed: int, budget: int):
        return None

    def iterate(self, state: RunState, evaluator, budget: int) -> None:
        kp, kd = self.gains(evaluator)
        A = gains_to_action(kp, kd).astype(float)[None]
        costs, infos = evaluator.evaluate(A)
        state.record(costs, A, infos, state.wall_time_s)
        state.done = True


class PaperGains(_Fixed):
    name = "paper"

    def gains(self, evaluator):
        return PAPER_GAINS


class MidrangeGains(_Fixed):
    name = "midrange"

    def gains(self, evaluator):
        return np.full(6, 1e5), np.full(6, 1e4)


class ModelBasedTuner(_Fixed):
    name = "model"
    defaults = dict(zeta=0.8, omega=None)

    def gains(self, evaluator):
        from stewart_env.envs.task import TaskConfig

        task = TaskConfig.build(**evaluator.env_kwargs)
        return model_based_gains(task.make_model(task.payload), self.config["zeta"], self.config["omega"])
