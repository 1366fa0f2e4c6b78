"""Every objective of the benchmark: the paper's cost (eq. 16) for steps, the tracking cost of the
circle, and the running cost behind the gain-schedule env's per-interval reward.

The paper's eq. 16 for a step response is

    cost = w1 * sum_i int_0^ts |e_i(t)| / A dt + w2 * ts

with ``e_i = L_ref_i - L_i``, ``A`` the step size (the largest leg step, so the cost is that of a
unit step: the paper's 1 m step leaves the stroke, docs/model.md) and ``ts`` the 2 % settling
time. The paper leaves two things open: what the 2 % band is centred on, and what happens to the
error after ``ts``. Our step is 0.1 m, so the static sag of a PD loop under gravity (about
880 N / Kp = 0.9-88 mm) is 1-88 % of the step, and the literal reading (band around the final
value, integral up to ``ts``) rewards a platform that hardly moves: a response that moves less
than 2 % of the step "settles" at t = 0 and costs 0. The objectives (``objective=`` of the envs):

``"horizon"`` (the default, ``-v1`` envs)
    ``w1 * sum_i int_0^T |e_i| / A dt + w2 * ts``: the error integral over the whole horizon
    ``T`` and the settling time (last exit from +-2 % of ``A`` around the final value) as the
    time term. The sag is paid for as long as it lasts; ``ts`` is continuous in the gains
    except where a peak of the response crosses the band.
``"literal"`` (``-v0`` envs)
    The reading of the first release: band around the final value, integral up to ``ts``, and a
    response whose ``ts`` exceeds 80 % of the horizon costs ``w1 * IAE(T) + 2 w2 T``. Its global
    minimum is the do-nothing corner (cost 0 at Kp = 1e4, Kd >= 6e4) and it jumps by 60 % at
    the 80 % rule; kept for comparison with results of v0.
``"equilibrium"``
    ``w1 * sum_i int_0^ts |e_i| / A dt + w2 * ts`` with the band centred on the PD's rest
    equilibrium at the target (the sag accounted for, :func:`~stewart_env.simulator.hold_equilibrium`).
    No cliff, but the sag itself costs nothing.
``"final-error"``
    The literal integral and time terms without the 80 % rule, plus ``w3 * sum_i |e_i(T)| / A``.

Weights by the paper's rule that both terms have the same magnitude: over 2000 log-uniform
random gain sets in the Table I box on the nominal task (seed 2026), the settled responses had
median normalised IAE 1.053 s and median settling time 0.695 s; ``w1 = 1/1.053 = 0.95`` and
``w2 = 1/0.695 = 1.44`` (``benchmarks/calibrate_weights.py``); ``w3 = w1 * 1 s``. Under
``"horizon"`` the same 2000 sets give median terms ``w1 * IAE(T) = 1.90`` and ``w2 * ts = 1.32``:
still of the same magnitude, so the weights stay those of v0.

Tracking missions (the circle, eq. 17) cost ``w1 * sum_i int_0^T |e_i| / r dt`` (``r`` the
radius) under every objective. A failed rollout (stroke, singular, diverged, no hold) costs
:func:`failure_cost`, larger than any successful cost can be, and larger the earlier it failed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Mapping

__all__ = [
    "CostWeights",
    "PAPER_WEIGHTS",
    "OBJECTIVES",
    "DEFAULT_OBJECTIVE",
    "episode_cost",
    "running_cost",
    "step_cost",
    "failure_cost",
    "cost_terms",
    "check_objective",
]

#: objective name -> one line for error messages and docs
OBJECTIVES: dict[str, str] = {
    "horizon": "error integral over the whole horizon + 2 % settling time around the final value",
    "literal": "eq. 16 read literally: integral up to the settling time around the final value, 80 % rule (v0)",
    "equilibrium": "integral up to the settling time around the PD's rest equilibrium (sag accounted for)",
    "final-error": "integral up to the settling time + w3 * final leg error",
}
DEFAULT_OBJECTIVE = "horizon"
#: literal objective: a settling time after this fraction of the horizon counts as unsettled
SETTLED_BEFORE = 0.8
TERMS = ("cost", "iae_term", "time_term", "error_term", "penalty")


@dataclass(frozen=True)
class CostWeights:
    """``w1`` (per normalised error-second), ``w2`` (per second of settling time) and ``w3``
    (per unit of normalised final error, ``final-error`` objective only)."""

    w1: float = 0.95
    w2: float = 1.44
    w3: float = 0.95

    def __post_init__(self) -> None:
        for k in ("w1", "w2", "w3"):
            v = getattr(self, k)
            if isinstance(v, bool) or not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
                raise ValueError(f"{k} must be a finite weight >= 0, got {v!r}")


PAPER_WEIGHTS = CostWeights()


def check_objective(objective: str) -> str:
    if objective not in OBJECTIVES:
        raise ValueError(f"objective must be one of {sorted(OBJECTIVES)}, got {objective!r}")
    return objective


def failure_cost(t_end: float, t_fail: float, stroke_span: float, scale: float, w: CostWeights = PAPER_WEIGHTS) -> float:
    """Finite penalty of a failed rollout: an upper bound of any successful cost, plus lost time.

    The normalised error of a leg is at most ``stroke_span / scale``, so six legs over the
    horizon bound the integral term, and six legs bound the final-error term.
    """
    e_max = 6.0 * stroke_span / scale
    return w.w1 * e_max * t_end + w.w3 * e_max + 2.0 * w.w2 * t_end + w.w2 * max(0.0, t_end - t_fail) + 1.0


def episode_cost(
    metrics: Mapping[str, float],
    failure: str | None,
    *,
    tracking: bool,
    t_end: float,
    stroke_span: float,
    scale: float,
    objective: str = DEFAULT_OBJECTIVE,
    w: CostWeights = PAPER_WEIGHTS,
) -> dict[str, float]:
    """The cost of one episode and its terms (all finite): ``cost = iae_term + time_term +
    error_term + penalty``.

    ``metrics`` are a :class:`~stewart_env.simulator.Trajectory`'s; ``tracking`` selects the
    tracking cost (circle) instead of a step objective; ``scale`` normalises tracking errors (the
    radius; step metrics are already normalised by the step size). A failed rollout's cost is all
    ``penalty``.
    """
    check_objective(objective)
    out = dict.fromkeys(TERMS, 0.0)
    if failure is not None:
        out["cost"] = out["penalty"] = failure_cost(t_end, metrics["t_end"], stroke_span, scale, w)
        return out
    if tracking:
        out["cost"] = out["iae_term"] = w.w1 * metrics["iae_total"] / scale
        return out
    ts = metrics["settling_time_raw"]
    if objective == "horizon":
        out["iae_term"], out["time_term"] = w.w1 * metrics["iae_total"], w.w2 * ts
    elif objective == "literal":
        if ts <= SETTLED_BEFORE * t_end:
            out["iae_term"], out["time_term"] = w.w1 * metrics["iae"], w.w2 * ts
        else:
            out["iae_term"], out["time_term"] = w.w1 * metrics["iae_total"], w.w2 * t_end
            out["penalty"] = w.w2 * t_end
    elif objective == "equilibrium":
        out["iae_term"] = w.w1 * metrics["iae_equilibrium"]
        out["time_term"] = w.w2 * metrics["settling_time_equilibrium"]
    else:  # final-error
        out["iae_term"], out["time_term"] = w.w1 * metrics["iae"], w.w2 * ts
        out["error_term"] = w.w3 * metrics["final_error"]
    out["cost"] = out["iae_term"] + out["time_term"] + out["error_term"] + out["penalty"]
    return out


@dataclass(frozen=True)
class RunningCost:
    """The cost accumulated so far by an unfinished episode as a function of its normalised IAE:
    ``w1 * IAE(t) / divisor`` (``divisor`` the tracking scale, 1 for a step). The one definition:
    :func:`running_cost`, the rollouts' ``cost_so_far`` and the gain-schedule envs use it, for a
    number or an array of them."""

    w1: float
    divisor: float = 1.0

    @classmethod
    def of(cls, *, tracking: bool, scale: float, w: CostWeights = PAPER_WEIGHTS) -> "RunningCost":
        return cls(w.w1, scale if tracking else 1.0)

    def __call__(self, iae):
        return self.w1 * iae / self.divisor


def running_cost(iae: float, *, tracking: bool, scale: float, w: CostWeights = PAPER_WEIGHTS) -> float:
    """The cost accumulated so far by an unfinished episode, ``w1 * IAE(t)`` (normalised): the
    gain-schedule env pays it interval by interval, and its last reward adds
    ``episode_cost - running_cost`` so that the rewards sum to minus the episode cost."""
    return RunningCost.of(tracking=tracking, scale=scale, w=w)(iae)


def cost_terms(metrics: Mapping[str, float], failure: str | None, t_end: float, stroke_span: float, w: CostWeights = PAPER_WEIGHTS, objective: str = DEFAULT_OBJECTIVE) -> dict[str, float]:
    """The terms of a step mission's cost (:func:`episode_cost` with ``tracking=False``)."""
    return episode_cost(metrics, failure, tracking=False, t_end=t_end, stroke_span=stroke_span, scale=metrics["step_size"], objective=objective, w=w)


def step_cost(trajectory, model, w: CostWeights = PAPER_WEIGHTS, objective: str = DEFAULT_OBJECTIVE) -> float:
    """The cost of a simulated step response (a :class:`~stewart_env.simulator.Trajectory`).

    ``objective="equilibrium"`` needs the trajectory simulated with ``band_centre="equilibrium"``.
    """
    m = trajectory.metrics
    return cost_terms(m, trajectory.failure, m["horizon"], model.stroke[1] - model.stroke[0], w, objective)["cost"]
