"""Robust aggregate statistics for few-run benchmarks (the methods of rliable, Agarwal et al. 2021).

Scores are costs (lower is better) in a matrix ``(runs, tasks)``. Aggregates: IQM (the 25 %
trimmed mean over all run x task scores), median, mean; 95 % confidence intervals by the
stratified percentile bootstrap (runs resampled with replacement independently in each task);
the probability of improvement ``P(X < Y)`` averaged over tasks (Mann-Whitney).
"""

from __future__ import annotations

from typing import Callable

import numpy as np
from scipy import stats as sps

__all__ = ["iqm", "aggregate", "stratified_bootstrap_ci", "probability_of_improvement", "interval_estimates", "grouped_interval_estimates", "group_weights", "curve_iqm"]


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50 % of all scores (25 % trimmed each side)."""
    x = np.asarray(x, dtype=float).ravel()
    return float(sps.trim_mean(x, 0.25))


AGGREGATES: dict[str, Callable[[np.ndarray], float]] = {
    "iqm": iqm,
    "median": lambda x: float(np.median(np.asarray(x, float))),
    "mean": lambda x: float(np.mean(np.asarray(x, float))),
}


def aggregate(scores: np.ndarray) -> dict[str, float]:
    return {k: f(scores) for k, f in AGGREGATES.items()}


def stratified_bootstrap_ci(
    scores: np.ndarray, fn: Callable[[np.ndarray], float], *, reps: int = 2000, alpha: float = 0.05, seed: int = 0
) -> tuple[float, float]:
    """Percentile CI of ``fn(scores)``, resampling the runs of each task (column) independently."""
    s = np.asarray(scores, dtype=float)
    if s.ndim == 1:
        s = s[:, None]
    n, m = s.shape
    if n == 1:
        v = fn(s)
        return v, v
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, (reps, n, m))
    boot = np.array([fn(np.take_along_axis(s, idx[r], axis=0)) for r in range(reps)])
    lo, hi = np.quantile(boot, [alpha / 2, 1 - alpha / 2])
    return float(lo), float(hi)


def interval_estimates(scores: np.ndarray, *, reps: int = 2000, seed: int = 0) -> dict[str, dict[str, float]]:
    """``{aggregate: {"value", "ci_low", "ci_high"}}`` for IQM, median and mean."""
    out = {}
    for k, f in AGGREGATES.items():
        lo, hi = stratified_bootstrap_ci(scores, f, reps=reps, seed=seed)
        out[k] = {"value": f(scores), "ci_low": lo, "ci_high": hi}
    return out


def grouped_interval_estimates(scores: np.ndarray, groups: list[str], *, reps: int = 2000, seed: int = 0) -> dict[str, dict[str, float]]:
    """:func:`interval_estimates` of an aggregate in which every group of tasks (columns) weighs
    the same: the mean over the groups of each group's IQM, median or mean. ``groups`` names
    the group of each column; the bootstrap resamples the runs of each column as before."""
    s = np.asarray(scores, dtype=float)
    names = list(dict.fromkeys(groups))
    cols = [np.array([j for j, g in enumerate(groups) if g == n]) for n in names]
    out = {}
    for k, f in AGGREGATES.items():
        fn = lambda x, f=f: float(np.mean([f(x[:, c]) for c in cols]))  # noqa: E731
        lo, hi = stratified_bootstrap_ci(s, fn, reps=reps, seed=seed)
        out[k] = {"value": fn(s), "ci_low": lo, "ci_high": hi}
    return out


def group_weights(groups: list[str], aggregate: str) -> dict[str, float]:
    """Each group's share of the headline aggregate: its share of the columns (``"missions"``)
    or an equal share (``"groups"``)."""
    names = list(dict.fromkeys(groups))
    if aggregate == "groups":
        return {n: 1.0 / len(names) for n in names}
    return {n: groups.count(n) / len(groups) for n in names}


def _poi(x: np.ndarray, y: np.ndarray) -> float:
    """Mean over tasks of P(x < y) + 0.5 P(x == y) for columns of x (n, m) and y (k, m)."""
    vals = []
    for j in range(x.shape[1]):
        a, b = x[:, j][:, None], y[:, j][None, :]
        vals.append(np.mean((a < b) + 0.5 * (a == b)))
    return float(np.mean(vals))


def probability_of_improvement(x: np.ndarray, y: np.ndarray, *, reps: int = 2000, seed: int = 0) -> dict[str, float]:
    """P(a run of X has a lower cost than a run of Y on a task), with a stratified bootstrap CI."""
    x = np.atleast_2d(np.asarray(x, float))
    y = np.atleast_2d(np.asarray(y, float))
    if x.shape[1] != y.shape[1]:
        raise ValueError(f"x and y must have the same tasks, got {x.shape} and {y.shape}")
    p = _poi(x, y)
    if x.shape[0] == 1 and y.shape[0] == 1:
        return {"value": p, "ci_low": p, "ci_high": p}
    rng = np.random.default_rng(seed)
    boot = []
    for _ in range(reps):
        xi = np.take_along_axis(x, rng.integers(0, x.shape[0], x.shape), axis=0)
        yi = np.take_along_axis(y, rng.integers(0, y.shape[0], y.shape), axis=0)
        boot.append(_poi(xi, yi))
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return {"value": p, "ci_low": float(lo), "ci_high": float(hi)}


def curve_iqm(curves: np.ndarray, *, reps: int = 1000, seed: int = 0) -> dict[str, list[float]]:
    """IQM across runs at each point of sample-efficiency curves (runs, points), with CI bands."""
    c = np.asarray(curves, dtype=float)
    v, lo, hi = [], [], []
    for j in range(c.shape[1]):
        col = c[:, j]
        v.append(iqm(col))
        a, b = stratified_bootstrap_ci(col[:, None], iqm, reps=reps, seed=seed)
        lo.append(a)
        hi.append(b)
    return {"iqm": v, "ci_low": lo, "ci_high": hi}


# ---------------------------------------------------------------------------- fixed-target running times


def target_ladder(high: float, low: float, n: int = 15) -> np.ndarray:
    """``n`` target costs log-spaced from ``high`` (easy) down to ``low`` (the hardest)."""
    if not (high > low > 0):
        raise ValueError(f"target ladder needs high > low > 0, got {high!r}, {low!r}")
    return np.geomspace(high, low, n)


def hitting_episodes(history: list[dict], target: float) -> float:
    """Episodes used when the best cost so far first reached ``target`` (the end of that batch),
    or inf if the run never did."""
    for h in history:
        if h["best_cost"] <= target:
            return float(h["episodes"])
    return float("inf")


def ert(hits: np.ndarray, used: np.ndarray) -> float:
    """COCO's expected running time: the episodes of all runs (an unsuccessful run counted with
    all it used) over the number of successful runs; inf when none succeeded."""
    hits, used = np.asarray(hits, float), np.asarray(used, float)
    ok = np.isfinite(hits)
    if not ok.any():
        return float("inf")
    return float((np.where(ok, hits, used)).sum() / ok.sum())


def runtime_ecdf(hits: np.ndarray, grid: np.ndarray) -> np.ndarray:
    """Fraction of the (run, target) pairs ``hits`` (any shape, inf = never) reached within each
    budget of ``grid``."""
    h = np.asarray(hits, float).ravel()
    return np.array([(h <= g).mean() for g in np.asarray(grid, float)])
