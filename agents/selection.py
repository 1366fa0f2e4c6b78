"""What a gain tuner delivers under a noisy training cost: a selection step on common random
numbers, and the inference value of what it delivers.

Under a noisy training task (an episode's cost depends on its reset seed:
:attr:`agents.evaluator.Evaluator.noisy`) the best cost a tuner has seen is the luckiest draw of
its best candidates, not what its gains cost. Two rules, the same for every gain tuner:

* **Selection, charged to the budget.** The last :data:`SELECTION_SHARE` of the budget re-scores a
  small candidate set: the tuner's own recommendation (:meth:`agents.base.Tuner.recommend`, e.g.
  pycma's distribution mean ``xfavorite``) and the best distinct gain sets it has seen, up to
  :data:`SELECTION_CANDIDATES` in all. Every candidate is scored on the same
  ``draws`` training episodes (common random numbers: the same reset seeds, from a stream of
  the run's own, apart from its training episodes and from the held-out missions' seeds), and
  the lowest mean is delivered. A budget too small for :data:`SELECTION_MIN_DRAWS` draws per
  candidate skips the step (and keeps its episodes for the tuning). With a deterministic
  training task the step is skipped: a re-scored candidate costs what it cost.
* **The inference value, not charged.** What the run reports as its cost is the delivered
  gains' mean cost on :data:`INFERENCE_DRAWS` fixed training draws (reset seeds
  :data:`INFERENCE_FIRST_SEED` + j, the same for every run and tuner, apart from every run's
  training seeds and the held-out ones): the value of the point chosen from observable data
  only, which is what Ax calls the inference trace. The best cost seen stays in the result as a
  diagnostic, labelled as such.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "SELECTION_SHARE", "SELECTION_CANDIDATES", "SELECTION_MIN_DRAWS", "INFERENCE_DRAWS", "INFERENCE_FIRST_SEED",
    "SelectionPlan", "selection_plan", "selection_seeds", "inference_seeds", "distinct", "choose",
]  # fmt: skip

#: the share of a run's budget spent on the selection step under a noisy training task
SELECTION_SHARE = 0.10
#: candidates re-scored: the tuner's recommendation(s) first, then the best distinct gain sets seen
SELECTION_CANDIDATES = 6
#: fewer draws per candidate than this and the step is skipped (a budget below 180 episodes)
SELECTION_MIN_DRAWS = 3
#: training draws of the inference value (not charged to the budget)
INFERENCE_DRAWS = 100
#: reset seed of the first inference draw: above every run's training seeds (a 32-bit base plus
#: the budget) and the held-out missions' seeds 0 to 19
INFERENCE_FIRST_SEED = 2**33


@dataclass(frozen=True)
class SelectionPlan:
    """How a run of ``budget`` episodes splits: ``tuning`` episodes for the tuner, then up to
    ``candidates`` x ``draws`` for the selection."""

    budget: int
    tuning: int
    candidates: int
    draws: int

    @property
    def episodes(self) -> int:
        return self.candidates * self.draws


def selection_plan(budget: int, noisy: bool) -> SelectionPlan | None:
    """The selection step of a run of ``budget`` episodes, or None when there is none (a
    deterministic task, or too small a budget)."""
    if not noisy:
        return None
    draws = int(SELECTION_SHARE * budget) // SELECTION_CANDIDATES
    if draws < SELECTION_MIN_DRAWS:
        return None
    return SelectionPlan(budget, budget - SELECTION_CANDIDATES * draws, SELECTION_CANDIDATES, draws)


def selection_seeds(seed: int, draws: int) -> list[int]:
    """The reset seeds of the selection's draws for a run's ``seed``: a stream of its own (a
    32-bit base, far from the held-out seeds 0 to 19), the same for every candidate."""
    base = int(np.random.SeedSequence([int(seed), 0x5E1EC7]).generate_state(1)[0])
    return [base + j for j in range(int(draws))]


def inference_seeds(draws: int = INFERENCE_DRAWS) -> list[int]:
    """The fixed reset seeds of the inference value (the same for every run)."""
    return [INFERENCE_FIRST_SEED + j for j in range(int(draws))]


def distinct(actions: list[np.ndarray], limit: int) -> list[np.ndarray]:
    """The first ``limit`` actions of ``actions`` that differ from every earlier one."""
    out: list[np.ndarray] = []
    for a in actions:
        a = np.asarray(a, float)
        if not any(np.array_equal(a, b) for b in out):
            out.append(a)
        if len(out) == limit:
            break
    return out


def choose(costs: np.ndarray) -> int:
    """The candidate delivered: the lowest mean over the common draws (``costs``: candidates x
    draws); ties go to the earlier candidate (the tuner's recommendation first)."""
    return int(np.argmin(np.asarray(costs, float).mean(axis=1)))
