"""The paper's cost (eq. 16) for a step response, with its weights and penalties.

    cost = w1 * sum_i int_0^ts |e_i(t)| / A dt + w2 * ts

* ``e_i = L_ref_i - L_i`` (eq. 16), normalised by the step size ``A`` (the largest leg step), so
  the cost is that of a unit step (the paper's "unit step" is outside the stroke, mechanism.md).
* ``ts`` is the 2 % settling time: the last exit from a band of +-0.02 A around the final leg
  lengths, and also the span of the integral (as in the paper).
* Weights by the paper's rule that both terms have the same magnitude: over 2000 log-uniform
  random gain sets in the Table I box on the nominal task (seed 2026), the settled responses had
  median normalised IAE 1.053 s and median settling time 0.695 s; ``w1 = 1/1.053 = 0.95`` and
  ``w2 = 1/0.695 = 1.44`` make both terms 1 at those medians (``benchmarks/calibrate_weights.py``).
* A response that has not settled by 80 % of the horizon costs ``w1 * IAE(horizon) +
  2 * w2 * horizon``: at least the time term of a response settling at the very end, doubled.
* A failed rollout (stroke, singular, diverged) costs :func:`failure_cost`, larger than any
  successful cost can be (the IAE is bounded by the stroke), and larger the earlier it failed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

__all__ = ["CostWeights", "PAPER_WEIGHTS", "step_cost", "failure_cost", "cost_terms"]


@dataclass(frozen=True)
class CostWeights:
    w1: float = 0.95
    w2: float = 1.44

    def __post_init__(self) -> None:
        for k in ("w1", "w2"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{k} must be a finite weight >= 0, got {v!r}")


PAPER_WEIGHTS = CostWeights()


def failure_cost(t_end: float, t_fail: float, stroke_span: float, step_size: float, w: CostWeights = PAPER_WEIGHTS) -> float:
    """Finite penalty of a failed rollout: an upper bound of any successful cost, plus lost time."""
    iae_bound = 6.0 * stroke_span / step_size * t_end
    return w.w1 * iae_bound + 2.0 * w.w2 * t_end + w.w2 * max(0.0, t_end - t_fail) + 1.0


def cost_terms(metrics: Mapping[str, float], failure: str | None, t_end: float, stroke_span: float, w: CostWeights = PAPER_WEIGHTS) -> dict[str, float]:
    """The two terms of eq. 16 and the total, with the penalties applied."""
    if failure is not None:
        c = failure_cost(t_end, metrics["t_end"], stroke_span, metrics["step_size"], w)
        return {"cost": c, "iae_term": math.nan, "time_term": math.nan, "penalty": c}
    if metrics["settled"]:
        a, b = w.w1 * metrics["iae"], w.w2 * metrics["settling_time"]
        return {"cost": a + b, "iae_term": a, "time_term": b, "penalty": 0.0}
    a, b = w.w1 * metrics["iae_total"], w.w2 * t_end
    return {"cost": a + 2 * b, "iae_term": a, "time_term": b, "penalty": b}


def step_cost(trajectory, model, w: CostWeights = PAPER_WEIGHTS) -> float:
    """Eq. 16 for a simulated step response (a :class:`~stewart_env.simulator.Trajectory`)."""
    horizon = trajectory.metrics["horizon"]
    return cost_terms(trajectory.metrics, trajectory.failure, horizon, model.stroke[1] - model.stroke[0], w)["cost"]
