"""A residual gain schedule around tuned fixed gains (``ars-residual``).

Fixed gains tuned by CMA-ES are a strong start: on the paper's step every Kp sits at its bound
and the Kd are tuned to a fraction of a per cent. What is left is in *when* the gains act, and a
feedback policy can reach it: the entry learns a linear residual policy around the fixed gains,

    a = clip(a_fixed + W (x - mu) / sigma, -1, 1),

with ``x`` the observation of StewartGainSchedule-v1 (leg errors and rates, elapsed time, task
features) and ``W`` starting at zero, so the policy starts exactly at the fixed gains.

It runs in two stages within one budget:

1. ``base_fraction`` of the budget (default a third): the ``cmaes`` tuner's pycma search of the
   12 fixed gains on StewartPD-v1 with the same task (whole generations, as ``cmaes`` runs them,
   on the run's episode seeds). A run given ``base_action`` (12 actions, e.g. the ``best_action``
   of an earlier ``cmaes`` run) skips this stage.
2. The rest: ARS V2-t (:class:`agents.ars.ARS`) on ``W``, the bias column held at ``a_fixed`` in
   the perturbations' mean. The residual starts at zero, so ARS explores around the fixed gains
   with a small ``noise`` (default 0.001; the fixed-gain optimum is narrow: a perturbation of
   0.03 of every action, ARS's default, costs 25 %) and ``step_size`` (0.001).

The final residual policy and the fixed gains alone are scored on the same episode (the two
episodes the last iteration leaves); the better is the result, so the entry never returns
worse than its own fixed gains on the training task (``extra["residual_kept"]`` says which).
The split is fixed by the budget of the run's first start: a resume with a larger budget gives
the ARS stage the extra episodes. Checkpoints hold both stages: a resumed run equals an
uninterrupted one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .ars import ARS, LinearPolicy, _ARSState, _Stats
from .base import RunState
from .cmaes import CMAAskTell, cma_ask_tell
from .evaluator import Evaluator

__all__ = ["ResidualARS"]


@dataclass
class _ResidualState(_ARSState):
    #: the fixed-gain stage's pycma object (None once the stage is over, or with base_action)
    cma: CMAAskTell | None = None
    #: episodes of the fixed-gain stage
    base_budget: int = 0
    #: the fixed gains (actions) the residual is added to, and their cost
    base_action: np.ndarray | None = None
    base_cost: float = float("nan")


class ResidualARS(ARS):
    """The ``ars-residual`` tuner: CMA-ES fixed gains, then ARS on a linear residual policy."""

    name = "ars-residual"
    defaults = dict(n_directions=8, top_directions=4, step_size=0.001, noise=0.001, base_fraction=1 / 3, base_action=None, sigma0=0.5)
    final_episodes = 2  # the residual policy and the fixed gains, on one episode

    def __init__(self, **config: Any):
        super().__init__(**config)
        c = self.config
        f = c["base_fraction"]
        if isinstance(f, bool) or not isinstance(f, (int, float)) or not 0.0 < float(f) < 1.0:
            raise ValueError(f"ars-residual: base_fraction must be a number in (0, 1), got {f!r}")
        if c["base_action"] is not None:
            a = np.asarray(c["base_action"], dtype=float)
            if a.shape != (12,) or not np.all(np.isfinite(a)) or np.any(np.abs(a) > 1.0):
                raise ValueError(f"ars-residual: base_action must be 12 finite actions in [-1, 1], got {c['base_action']!r}")
            self.config["base_action"] = [float(v) for v in a]
        if not (isinstance(c["sigma0"], (int, float)) and float(c["sigma0"]) > 0):
            raise ValueError(f"ars-residual: sigma0 must be > 0, got {c['sigma0']!r}")

    def init_state(self, seed: int, budget: int) -> _ResidualState:
        st = _ResidualState(M=np.zeros((0, 0)), stats=_Stats(), rng=np.random.default_rng(np.random.SeedSequence([seed, 5])))
        if self.config["base_action"] is not None:
            st.base_action = np.asarray(self.config["base_action"], float)
        else:
            st.base_budget = max(1, int(round(float(self.config["base_fraction"]) * budget)))
            st.cma = cma_ask_tell(seed, sigma0=float(self.config["sigma0"]))  # the cmaes entry's pycma run
        return st

    # --- stage 1: the fixed gains
    def _pd_evaluator(self, evaluator) -> Evaluator:
        """A StewartPD-v1 evaluator of the same task that shares the run's episode counter."""
        kw = {k: v for k, v in evaluator.env_kwargs.items() if k != "control_interval"}
        if getattr(self, "_pd_cache", (None,))[0] != evaluator.seed:
            self._pd_cache = (evaluator.seed, Evaluator("StewartPD-v1", kw, seed=evaluator.seed))
        pd = self._pd_cache[1]
        pd.episodes, pd.sim_time_s = evaluator.episodes, evaluator.sim_time_s
        return pd

    def _base_generation(self, state: RunState, evaluator, budget: int) -> None:
        st: _ResidualState = state.algo
        X = st.cma.ask()
        n = min(len(X), budget - state.episodes - self.final_episodes)
        if len(X) == 0 or n < len(X):  # converged, or no room for a whole generation
            self._end_base(state)
            return
        pd = self._pd_evaluator(evaluator)
        costs, infos = pd.evaluate(np.clip(X, -1.0, 1.0))
        evaluator.episodes, evaluator.sim_time_s = pd.episodes, pd.sim_time_s
        state.record(costs, np.clip(X, -1.0, 1.0), infos, state.wall_time_s)
        st.cma.tell(X, costs)
        if state.episodes >= st.base_budget:
            self._end_base(state)

    def _end_base(self, state: RunState) -> None:
        st: _ResidualState = state.algo
        if state.best_action is None:
            raise RuntimeError(f"ars-residual: the budget left no episode for the fixed-gain stage ({st.base_budget} planned)")
        st.base_action = np.asarray(state.best_action, float).copy()
        st.base_cost = float(state.best_cost)
        st.cma = None

    # --- stage 2: the residual
    def iterate(self, state: RunState, evaluator, budget: int) -> None:
        st: _ResidualState = state.algo
        if st.base_action is None:
            self._base_generation(state, evaluator, budget)
            return
        if st.M.size == 0:
            st.M = np.zeros((12, self._obs_dim(evaluator) + 1))
            st.M[:, -1] = st.base_action
        super().iterate(state, evaluator, budget)  # the history's best cost: the best policy episode so far, as for ars

    def snapshot(self, state: RunState, evaluator) -> dict | None:
        st: _ResidualState = state.algo
        if st.M.size:
            return super().snapshot(state, evaluator)
        if state.best_action is None:
            return None
        dim = self._obs_dim(evaluator)  # still in the fixed-gain stage: the best fixed gains as a policy
        M = np.zeros((12, dim + 1))
        M[:, -1] = state.best_action
        return {"linear_policy": LinearPolicy(M, np.zeros(dim), np.ones(dim)).to_dict()}

    def finalize(self, state: RunState, evaluator, budget: int) -> None:
        st: _ResidualState = state.algo
        if st.base_action is None:
            self._end_base(state)
        if st.M.size == 0:
            st.M = np.zeros((12, self._obs_dim(evaluator) + 1))
            st.M[:, -1] = st.base_action
        learned = self._policy(st, st.M)
        base_M = np.zeros_like(st.M)
        base_M[:, -1] = st.base_action
        base = self._policy(st, base_M)
        n_final = min(2, budget - state.episodes)
        if n_final < 1:
            raise RuntimeError(f"ars-residual: no episode left to score the final policy (budget {budget})")
        pols = [learned, base][:n_final]
        ret, infos, _ = self._rollouts(pols, evaluator, same_episode=True)
        keep = 0 if len(ret) == 1 or ret[0] >= ret[1] else 1
        state.episodes = evaluator.episodes
        state.best_cost, state.best_info = float(-ret[keep]), infos[keep]
        kp, kd = np.asarray(infos[keep]["kp"], float), np.asarray(infos[keep]["kd"], float)
        state.best_action = np.concatenate([kp, kd])  # replaced by the policy's mean gains in result()
        state.history.append({"episodes": state.episodes, "best_cost": state.best_cost, "wall_time_s": state.wall_time_s})
        self.final_policy = pols[keep]
        self._residual_kept = keep == 0

    def _current_policy(self, state: RunState, evaluator) -> LinearPolicy:
        snap = self.snapshot(state, evaluator)
        if snap is None:
            raise RuntimeError("ars-residual: no episode was evaluated")
        return LinearPolicy(**snap["linear_policy"])

    def result(self, state: RunState, seed: int, budget: int, evaluator):
        res = super().result(state, seed, budget, evaluator)
        st: _ResidualState = state.algo
        res.extra.update(
            base_action=None if st.base_action is None else st.base_action.tolist(),
            base_cost=st.base_cost, base_episodes=st.base_budget, residual_kept=bool(getattr(self, "_residual_kept", True)),
        )
        return res

    def __getstate__(self):  # the env caches do not travel with checkpoints
        d = super().__getstate__()
        d.pop("_pd_cache", None)
        return d
