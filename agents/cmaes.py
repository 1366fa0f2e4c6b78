"""CMA-ES through pycma, in the normalised action space [-1, 1]^12 with pycma's bound handling.

Options (pycma's own names where they exist): ``sigma0`` = 0.5 (a quarter of the box width, as
pycma's docs recommend), ``x0`` = the centre of the box, ``popsize`` = None (pycma's default
4 + floor(3 ln 12) = 11), ``bounds`` = [-1, 1] through pycma's ``BoundTransform``. The pycma
seed is derived from the run's seed (pycma reads 0 as "seed from the clock", so it never gets 0).
Each generation's ``popsize`` candidates are evaluated as one batch.
"""

from __future__ import annotations

import contextlib

import numpy as np

from .asktell import AskTellTuner

__all__ = ["CMAES", "CMAAskTell", "cma_ask_tell", "cma_options"]


def cma_options(seed: int, salt: int, tolfun: float, popsize: int | None) -> dict:
    """pycma options of a run: the [-1, 1] box, a seed derived from the run's (pycma reads 0 as
    "seed from the clock", so it never gets 0), silence, ``tolfun`` and ``popsize``."""
    opts = {
        "bounds": [-1.0, 1.0],
        "seed": int(np.random.SeedSequence([seed, salt]).generate_state(1)[0] % (2**31 - 2)) + 1,
        "verbose": -9,
        "tolfun": tolfun,
    }
    if popsize is not None:
        if isinstance(popsize, bool) or not isinstance(popsize, (int, np.integer)) or popsize < 2:
            raise ValueError(f"popsize must be an integer >= 2 (candidates per generation), got {popsize!r}")
        opts["popsize"] = int(popsize)
    for k, v in (("tolfun", tolfun),):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v) or v < 0:
            raise ValueError(f"{k} must be a finite number >= 0, got {v!r}")
    return opts


class CMAAskTell:
    """pycma's ``CMAEvolutionStrategy`` as an ask/tell object over [-1, 1]^dim (a finished
    strategy, ``es.stop()``, asks an empty batch)."""

    def __init__(self, x0: np.ndarray, sigma0: float, opts: dict):
        import cma

        self.dim = len(x0)
        self.es = cma.CMAEvolutionStrategy(x0, float(sigma0), opts)

    def ask(self) -> np.ndarray:
        if self.es.stop():
            return np.zeros((0, self.dim))
        return np.asarray(self.es.ask())

    def tell(self, actions: np.ndarray, costs: np.ndarray) -> None:
        self.es.tell(list(actions), list(costs))

    def tell_constrained(self, actions: np.ndarray, costs: np.ndarray, values: np.ndarray) -> None:
        """A constrained generation (:mod:`agents.constraint`): pycma's
        ``cma.ConstrainedFitnessAL`` (its augmented Lagrangian of the cost and the signed
        constraint values, ``find_feasible_first=True``) ranks the batch, then ``update(es)``."""
        import warnings

        import cma

        if getattr(self, "al", None) is None:
            with warnings.catch_warnings():  # pycma's optional convergence tracking (moarchiving) is not used here
                warnings.filterwarnings("ignore", message=".*moarchiving.*", category=UserWarning)
                self.al = cma.ConstrainedFitnessAL(self._al_cost, self._al_values, find_feasible_first=True, logging=0)
        self._batch = {np.asarray(x, float).tobytes(): (float(c), [float(g) for g in G]) for x, c, G in zip(actions, costs, values)}
        with _no_pycma_logs():
            F = [self.al(np.asarray(x, float)) for x in actions]
            self.es.tell(list(actions), F)
            self.al.update(self.es)
        self._batch = {}

    def _al_cost(self, x) -> float:  # the batch's own numbers: ConstrainedFitnessAL calls these per solution
        return self._batch[np.asarray(x, float).tobytes()][0]

    def _al_values(self, x) -> list[float]:
        return self._batch[np.asarray(x, float).tobytes()][1]

    def recommend(self) -> np.ndarray:
        """pycma's best estimate under noise: the distribution mean in the box
        (``es.result.xfavorite``, the phenotype of the mean)."""
        return np.clip(np.asarray(self.es.result.xfavorite, float), -1.0, 1.0)


@contextlib.contextmanager
def _no_pycma_logs():
    """pycma's augmented Lagrangian builds its loggers, which make ``outcmaes/`` in the working
    directory, before it reads ``logging=0``: its logger class is swapped for pycma's
    ``LoggerDummy`` meanwhile (the switch its source names for turning the logging off)."""
    import cma.constraints_handler as ch
    from cma.logger import LoggerDummy

    old = ch._Logger
    ch._Logger = LoggerDummy
    try:
        yield
    finally:
        ch._Logger = old


def cma_ask_tell(seed: int, sigma0: float = 0.5, x0=None, popsize: int | None = None, tolfun: float = 1e-11) -> CMAAskTell:
    """The ``cmaes`` entry: pycma from the centre of the box (or ``x0``) with ``sigma0``."""
    x = np.zeros(12) if x0 is None else np.asarray(x0, float)
    if isinstance(sigma0, bool) or not isinstance(sigma0, (int, float)) or not 0 < sigma0 <= 2:
        raise ValueError(f"cmaes: sigma0 must be a number in (0, 2] (the box is [-1, 1]), got {sigma0!r}")
    if x.shape != (12,) or not np.all(np.abs(x) <= 1):
        raise ValueError(f"cmaes: x0 must be 12 numbers in [-1, 1], got {x0!r}")
    try:
        opts = cma_options(seed, 2, tolfun, popsize)
    except ValueError as e:
        raise ValueError(f"cmaes: {e}") from None
    return CMAAskTell(x, sigma0, opts)


class CMAES(AskTellTuner):
    """The ``cmaes`` tuner (:func:`cma_ask_tell` under the ask/tell loop)."""

    def __init__(self, **options):
        super().__init__("cmaes", cma_ask_tell, **options)
