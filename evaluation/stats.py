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

__all__ = ["iqm", "AGGREGATES", "ROW_AGGREGATES", "aggregate", "stratified_bootstrap_ci", "probability_of_improvement", "interval_estimates", "grouped_interval_estimates", "group_weights", "curve_iqm"]


def iqm(x: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50 % of all scores (25 % trimmed each side)."""
    x = np.asarray(x, dtype=float).ravel()
    return float(sps.trim_mean(x, 0.25))


AGGREGATES: dict[str, Callable[[np.ndarray], float]] = {
    "iqm": iqm,
    "median": lambda x: float(np.median(np.asarray(x, float))),
    "mean": lambda x: float(np.mean(np.asarray(x, float))),
}

#: Each aggregate of :data:`AGGREGATES` over the rows of a ``(reps, k)`` array at once: row ``r``
#: gives exactly the aggregate of row ``r`` alone (the same partition and the same summation over
#: each row, so every bootstrap replicate keeps its value to the last bit; tested), in one call
#: instead of one per replicate.
ROW_AGGREGATES: dict[str, Callable[[np.ndarray], np.ndarray]] = {
    "iqm": lambda X: np.asarray(sps.trim_mean(X, 0.25, axis=1), float),
    "median": lambda X: np.median(X, axis=1),
    "mean": lambda X: np.mean(X, axis=1),
}


def aggregate(scores: np.ndarray) -> dict[str, float]:
    return {k: f(scores) for k, f in AGGREGATES.items()}


def stratified_bootstrap_ci(
    scores: np.ndarray, fn: Callable[[np.ndarray], float], *, reps: int = 2000, alpha: float = 0.05, seed: int = 0,
    batched: Callable[[np.ndarray], np.ndarray] | None = None,
) -> tuple[float, float]:  # fmt: skip
    """Percentile CI of ``fn(scores)``, resampling the runs of each task (column) independently.

    ``batched``, if given, computes ``fn`` of every replicate at once: it takes the resampled
    matrices stacked ``(reps, runs, tasks)`` and returns the ``reps`` values, each equal to ``fn``
    of its matrix (as :data:`ROW_AGGREGATES` does for the standard aggregates); the replicates,
    and so the interval, are the same either way."""
    s = np.asarray(scores, dtype=float)
    if s.ndim == 1:
        s = s[:, None]
    n, m = s.shape
    if n == 1:
        v = fn(s)
        return v, v
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, n, (reps, n, m))
    if batched is not None:
        boot = np.asarray(batched(s[idx, np.arange(m)]), float)  # [r, i, j] = s[idx[r, i, j], j]
    else:
        boot = np.array([fn(np.take_along_axis(s, idx[r], axis=0)) for r in range(reps)])
    lo, hi = np.quantile(boot, [alpha / 2, 1 - alpha / 2])
    return float(lo), float(hi)


def _over_all(k: str) -> Callable[[np.ndarray], np.ndarray]:
    """Aggregate ``k`` of each replicate ``(runs, tasks)`` over all its scores, for ``reps`` at once."""
    return lambda S: ROW_AGGREGATES[k](S.reshape(S.shape[0], -1))


def interval_estimates(scores: np.ndarray, *, reps: int = 2000, seed: int = 0) -> dict[str, dict[str, float]]:
    """``{aggregate: {"value", "ci_low", "ci_high"}}`` for IQM, median and mean."""
    out = {}
    for k, f in AGGREGATES.items():
        lo, hi = stratified_bootstrap_ci(scores, f, reps=reps, seed=seed, batched=_over_all(k))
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
        lo, hi = stratified_bootstrap_ci(s, fn, reps=reps, seed=seed, batched=lambda S, k=k: _grouped_rows(S, cols, k))
        out[k] = {"value": fn(s), "ci_low": lo, "ci_high": hi}
    return out


def _grouped_rows(S: np.ndarray, cols: list[np.ndarray], k: str) -> np.ndarray:
    """:func:`grouped_interval_estimates`' aggregate ``k`` of every replicate of ``S``
    ``(reps, runs, tasks)`` at once: each group's aggregate, then their mean, row by row. Each
    row holds its group's scores in the order ``AGGREGATES[k](x[:, c])`` reads them, so the values
    are the same to the last bit: the IQM ravels ``x[:, c]`` (row by row), while the mean sums it
    in memory order, which for that indexed copy is column by column."""
    reps = S.shape[0]
    per = []
    for c in cols:
        X = S[:, :, c]  # (reps, runs, group's tasks)
        X = X.transpose(0, 2, 1) if k == "mean" else X
        per.append(ROW_AGGREGATES[k](X.reshape(reps, -1)))
    return np.mean(np.stack(per, axis=1), axis=1)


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


def _poi_rows(X: np.ndarray, Y: np.ndarray) -> np.ndarray:
    """:func:`_poi` of every replicate at once, ``X`` (reps, n, m) against ``Y`` (reps, k, m). The
    same values: each task's share is a sum of halves, exact in any order, over ``n k``; their mean
    over the tasks is taken row by row as :func:`_poi` takes it."""
    a, b = X[:, :, None, :], Y[:, None, :, :]
    per_task = ((a < b) + 0.5 * (a == b)).sum(axis=(1, 2)) / (X.shape[1] * Y.shape[1])
    return np.mean(per_task, axis=1)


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
    ix, iy = np.empty((reps,) + x.shape, np.int64), np.empty((reps,) + y.shape, np.int64)
    for r in range(reps):  # (the draws in the order one replicate at a time takes them)
        ix[r] = rng.integers(0, x.shape[0], x.shape)
        iy[r] = rng.integers(0, y.shape[0], y.shape)
    m = np.arange(x.shape[1])
    step = max(1, (1 << 22) // (x.size * y.shape[0]))  # replicates per call: at most 4M comparisons at once
    boot = np.concatenate([_poi_rows(x[ix[r : r + step], m], y[iy[r : r + step], m]) for r in range(0, reps, step)])
    lo, hi = np.quantile(boot, [0.025, 0.975])
    return {"value": p, "ci_low": float(lo), "ci_high": float(hi)}


def curve_iqm(curves: np.ndarray, *, reps: int = 1000, seed: int = 0) -> dict[str, list[float]]:
    """IQM across runs at each point of sample-efficiency curves (runs, points), with CI bands."""
    c = np.asarray(curves, dtype=float)
    v, lo, hi = [], [], []
    for j in range(c.shape[1]):
        col = c[:, j]
        v.append(iqm(col))
        a, b = stratified_bootstrap_ci(col[:, None], iqm, reps=reps, seed=seed, batched=_over_all("iqm"))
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
