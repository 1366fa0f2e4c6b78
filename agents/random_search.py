"""Random search: uniform samples of the action box (log-uniform gains), in batches. The floor."""

from __future__ import annotations

import numpy as np

from .base import RunState, Tuner
from .constraint import ranked

__all__ = ["RandomSearch"]


class RandomSearch(Tuner):
    name = "random"
    defaults = dict(batch=100)
    selects = True

    def init_state(self, seed: int, budget: int):
        return np.random.default_rng(np.random.SeedSequence([seed, 3]))

    takes_constraint = True

    def iterate(self, state: RunState, evaluator, budget: int) -> None:
        n = min(int(self.config["batch"]), budget - state.episodes)
        A = state.algo.uniform(-1.0, 1.0, (n, 12))
        costs, infos = evaluator.evaluate(A)
        infos, keys = ranked(evaluator, A, costs, infos)  # Deb's rules for the best so far, under the constraint
        state.record(costs, A, infos, state.wall_time_s, keys=keys)
