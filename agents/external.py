"""The tuners users would pick instead, each through its own library with its documented defaults.

Every entry is an ask/tell factory (:mod:`agents.asktell`) over the 12 actions in [-1, 1]
(log-scale gains, the same space as every other entry), run by the same loop with the same
episode budget:

* ``scipy-de``: ``scipy.optimize.differential_evolution`` (vectorised: one call per generation
  of ``popsize * 12`` candidates, ``updating="deferred"``), its defaults (``best1bin``,
  ``popsize=15``, ``mutation=(0.5, 1)``, ``recombination=0.7``, ``tol=0.01``, Latin hypercube
  initialisation) with ``maxiter`` set by the budget and ``polish=False`` (the L-BFGS-B polish
  would spend finite-difference episodes outside the population);
* ``optuna-tpe``, ``optuna-cmaes``, ``optuna-gp``: Optuna's ``TPESampler``, ``CmaEsSampler`` and
  ``GPSampler`` with their defaults, seeded, through ``study.ask()`` / ``study.tell()``; ``batch``
  trials are asked before they are told (TPE with ``constant_liar=True``, its documented option
  for that case; CMA-ES with its population as the batch);
* ``nevergrad``: ``NGOpt`` given the budget, the dimension (an ``Array(12)`` bounded to [-1, 1])
  and ``num_workers = batch`` = 10, the batch the evaluator runs in parallel (NGOpt then picks
  bounded CMA-ES at the paper budget). Two patches, applied when the entry is used: the threads
  in which nevergrad runs its scipy-backed optimisers are made daemon threads (otherwise a run
  that stops before its optimiser keeps the process alive), and the metamodel of
  ``ParametrizedMetaModel`` (NGOpt's choice at small budgets), whose prediction passes a size-1
  array to ``float`` (a TypeError under numpy >= 2.4 with nevergrad 1.0.12), fails the way
  nevergrad already handles (``MetaModelFailure``: that ask comes from its CMA-ES instead).

Install them with ``pip install 'stewart-gym[tuners]'``.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from .asktell import CallbackAskTell

__all__ = ["ScipyDE", "scipy_de", "OptunaAskTell", "optuna_tpe", "optuna_cmaes", "optuna_gp", "NevergradAskTell", "nevergrad_ngopt"]

DIM = 12


class ScipyDE(CallbackAskTell):
    """``scipy.optimize.differential_evolution`` as an ask/tell object (the optimiser runs in a
    thread; a checkpoint replays the told generations)."""

    def __init__(self, seed: int, budget: int, constraint=None, **options: Any):
        self.seed = int(seed)
        self.options = dict(options)
        #: the run's TunerConstraint: scipy's own NonlinearConstraint (an infeasible trial is not simulated)
        self.constraint = constraint
        pop = int(self.options.get("popsize", 15)) * DIM
        # generations that fit the budget: the initial population plus maxiter of them; under the
        # constraint an infeasible trial costs no episode, so 4x as many (the budget still stops the run)
        gens = max(1, math.ceil(int(budget) / pop) - 1)
        self.options.setdefault("maxiter", gens if constraint is None else 4 * gens)
        super().__init__()

    #: the tuner loop tells the plain costs: scipy applies the constraint itself
    constrained_by_itself = True

    def run(self, objective):
        from scipy.optimize import NonlinearConstraint, differential_evolution

        def f(x):
            X = np.atleast_2d(x.T)
            return np.zeros(0) if X.shape[0] == 0 else objective(X)  # a generation with no feasible trial asks nothing

        kw = {}
        if self.constraint is not None:
            con = self.constraint

            def g(x):  # (N,) -> (M,); vectorised (N, S) -> (M, S)
                x = np.asarray(x, float)
                return con.values(x[None])[0] if x.ndim == 1 else con.values(x.T).T

            kw["constraints"] = NonlinearConstraint(g, -np.inf, 0.0)
        return differential_evolution(
            f, [(-1.0, 1.0)] * DIM, vectorized=True, updating="deferred", polish=False, rng=np.random.default_rng(self.seed), **kw, **self.options,
        )  # fmt: skip


def scipy_de(seed: int, budget: int, popsize: int = 15, strategy: str = "best1bin", mutation: Any = (0.5, 1.0), recombination: float = 0.7,
             tol: float = 0.01, init: str = "latinhypercube", constraint=None) -> ScipyDE:  # fmt: skip
    """The ``scipy-de`` entry (scipy's defaults; ``maxiter`` from the budget, no polish; with the
    ``constraint`` option scipy's ``constraints=``)."""
    return ScipyDE(seed, budget, constraint=constraint, popsize=popsize, strategy=strategy,
                   mutation=tuple(mutation) if isinstance(mutation, list) else mutation, recombination=recombination, tol=tol, init=init)  # fmt: skip


class OptunaAskTell:
    """An Optuna study as an ask/tell object: ``batch`` trials per ask, told together."""

    def __init__(self, sampler, batch: int, constraint_names: list[str] | None = None):
        import optuna

        optuna.logging.set_verbosity(optuna.logging.WARNING)
        if int(batch) < 1:
            raise ValueError(f"batch must be >= 1, got {batch!r}")
        self.batch = int(batch)
        #: the requirements' names, for a sampler that reads constraints (``Trial.set_constraint``); None:
        #: a sampler that does not (CmaEsSampler), told the Deb keys under a constraint
        self.constraint_names = None if constraint_names is None else [str(k) for k in constraint_names]
        self.study = optuna.create_study(direction="minimize", sampler=sampler)
        self._trials: list = []

    def ask(self) -> np.ndarray:
        import optuna

        dist = optuna.distributions.FloatDistribution(-1.0, 1.0)
        self._trials = [self.study.ask({f"a{i}": dist for i in range(DIM)}) for _ in range(self.batch)]
        return np.array([[t.params[f"a{i}"] for i in range(DIM)] for t in self._trials])

    def tell(self, actions: np.ndarray, costs: np.ndarray) -> None:
        if len(costs) != len(self._trials):
            raise ValueError(f"tell() got {len(costs)} costs for {len(self._trials)} asked trials")
        for t, c in zip(self._trials, costs):
            self.study.tell(t, float(c))
        self._trials = []

    def tell_constrained(self, actions: np.ndarray, costs: np.ndarray, values: np.ndarray) -> None:
        """A constrained batch: each trial's signed constraint values through
        ``Trial.set_constraint`` (Optuna 5's interface, which TPESampler and GPSampler read; the
        trial is feasible when every value is <= 0), or, for a sampler that reads none
        (CmaEsSampler), the Deb keys as the values."""
        if self.constraint_names is None:
            from .constraint import deb_keys

            return self.tell(actions, deb_keys(costs, np.maximum(values, 0.0).sum(axis=1)))
        for t, G in zip(self._trials, values):
            for k, g in zip(self.constraint_names, G):
                t.set_constraint(k, float(g))
        return self.tell(actions, costs)


def optuna_tpe(seed: int, batch: int = 10, n_startup_trials: int = 10, multivariate: bool = False, constant_liar: bool = True,
               constraint=None) -> OptunaAskTell:  # fmt: skip
    """The ``optuna-tpe`` entry: ``TPESampler`` (Optuna's defaults; ``constant_liar`` for batches;
    with the ``constraint`` option the trials' ``set_constraint``)."""
    import optuna

    s = optuna.samplers.TPESampler(seed=int(seed), n_startup_trials=int(n_startup_trials), multivariate=bool(multivariate), constant_liar=bool(constant_liar))
    return OptunaAskTell(s, batch, None if constraint is None else constraint.keys)


def optuna_cmaes(seed: int, batch: int | None = None, sigma0: float | None = None, restart_strategy: str | None = None) -> OptunaAskTell:
    """The ``optuna-cmaes`` entry: ``CmaEsSampler`` (its defaults), one generation per batch
    (default its population size, 4 + floor(3 ln 12) = 11)."""
    import optuna

    kw: dict[str, Any] = {"seed": int(seed), "sigma0": sigma0}
    if restart_strategy is not None:
        kw["restart_strategy"] = restart_strategy
    s = optuna.samplers.CmaEsSampler(**kw)
    return OptunaAskTell(s, 4 + int(3 * math.log(DIM)) if batch is None else batch)


def optuna_gp(seed: int, batch: int = 10, n_startup_trials: int = 10, constraint=None) -> OptunaAskTell:
    """The ``optuna-gp`` entry: ``GPSampler`` (Gaussian-process Bayesian optimisation; needs torch;
    with the ``constraint`` option the trials' ``set_constraint``)."""
    import optuna

    s = optuna.samplers.GPSampler(seed=int(seed), n_startup_trials=int(n_startup_trials))
    return OptunaAskTell(s, batch, None if constraint is None else constraint.keys)


class NevergradAskTell:
    """A Nevergrad optimiser as an ask/tell object (its candidates kept until told).

    Some of the optimisers NGOpt picks run scipy in a thread and cannot be pickled, so a
    checkpoint keeps the options and the told batches, and unpickling builds the optimiser again
    from its seed and replays them (checked: the replay must ask the same candidates)."""

    def __init__(self, name: str, seed: int, budget: int, batch: int, noisy: bool = False):
        if int(batch) < 1:
            raise ValueError(f"batch must be >= 1, got {batch!r}")
        self.args = (str(name), int(seed), int(budget), int(batch))
        #: a noisy cost: the parametrization is marked non-deterministic, which Nevergrad's
        #: optimiser choice and ``recommend()`` (a pessimistic bound favouring re-evaluated points) read
        self.noisy = bool(noisy)
        self._log: list[tuple[np.ndarray, np.ndarray]] = []
        self._build()

    def _build(self) -> None:
        import nevergrad as ng

        _daemon_messaging_threads()

        name, seed, budget, batch = self.args
        param = ng.p.Array(shape=(DIM,), lower=-1.0, upper=1.0)
        param.random_state = np.random.RandomState(seed % 2**32)
        param.function.deterministic = not self.noisy
        self.opt = ng.optimizers.registry[name](parametrization=param, budget=budget, num_workers=batch)
        self._cands: list = []
        for X, c, *G in self._log:
            got = self._ask()
            if not np.array_equal(got, X):
                raise RuntimeError("nevergrad: replaying the checkpoint gave other candidates (the optimiser is not deterministic)")
            self._tell(c, *G)

    def _ask(self) -> np.ndarray:
        self._cands = [self.opt.ask() for _ in range(self.args[3])]
        return np.array([c.value for c in self._cands], dtype=float)

    def _tell(self, costs: np.ndarray, values: np.ndarray | None = None) -> None:
        for j, (c, v) in enumerate(zip(self._cands, costs)):
            if values is None:
                self.opt.tell(c, float(v))
            else:  # nevergrad's own constraint handling: the violations told with the loss (> 0 violated)
                self.opt.tell(c, float(v), constraint_violation=[float(g) for g in values[j]])
        self._cands = []

    def ask(self) -> np.ndarray:
        X = self._ask()
        self._asked = X
        return X

    def tell(self, actions: np.ndarray, costs: np.ndarray) -> None:
        if len(costs) != len(self._cands):
            raise ValueError(f"tell() got {len(costs)} costs for {len(self._cands)} asked candidates")
        c = np.asarray(costs, float).copy()
        self._log.append((self._asked, c))
        self._tell(c)

    def tell_constrained(self, actions: np.ndarray, costs: np.ndarray, values: np.ndarray) -> None:
        """A constrained batch: ``tell(candidate, loss, constraint_violation=...)``, the signed
        values (nevergrad counts the positive ones as violated)."""
        if len(costs) != len(self._cands):
            raise ValueError(f"tell() got {len(costs)} costs for {len(self._cands)} asked candidates")
        c, G = np.asarray(costs, float).copy(), np.asarray(values, float).copy()
        self._log.append((self._asked, c, G))
        self._tell(c, G)

    def recommend(self) -> np.ndarray:
        """Nevergrad's ``recommend()``: under a noisy cost (non-deterministic parametrization) a
        pessimistic estimate that favours re-evaluated points, else the best seen."""
        return np.asarray(self.opt.recommend().value, dtype=float)

    def close(self) -> None:
        """Stop the threads of optimisers that run scipy inside (they would keep a process alive)."""
        _stop_messaging_threads(self.opt, set())

    def __getstate__(self) -> dict:
        return {"args": self.args, "noisy": self.noisy, "_log": self._log, "_rewait": bool(self._cands)}

    def __setstate__(self, d: dict) -> None:
        self.args, self._log = d["args"], d["_log"]
        self.noisy = bool(d.get("noisy", False))
        self._build()
        if d.get("_rewait"):  # a batch asked but not told: asked again (the same, by determinism)
            self.ask()


def _daemon_messaging_threads() -> None:
    """Nevergrad runs its scipy-backed optimisers in non-daemon threads, which keep a process
    alive when a run stops before its optimiser (a checkpointed interruption, an error); they are
    made daemon threads (set before they start)."""
    from nevergrad.optimization import recaster

    cls = recaster._MessagingThread
    if getattr(cls, "_stewart_gym_daemon", False):
        return
    init = cls.__init__

    def __init__(self, *a, **kw):
        init(self, *a, **kw)
        self.daemon = True

    cls.__init__ = __init__
    cls._stewart_gym_daemon = True
    # nevergrad 1.0.12's metamodel passes a size-1 array to float(), a TypeError under numpy >= 2.4;
    # turned into the MetaModelFailure that NGOpt already handles (it then asks its CMA-ES instead)
    from nevergrad.optimization import metamodel, optimizerlib

    learn = optimizerlib.learn_on_k_best

    def learn_on_k_best(*a, **kw):
        try:
            return learn(*a, **kw)
        except TypeError as e:
            raise metamodel.MetaModelFailure(f"metamodel prediction failed: {e}") from None

    optimizerlib.learn_on_k_best = learn_on_k_best


def _stop_messaging_threads(obj: Any, seen: set) -> None:
    if id(obj) in seen or not hasattr(obj, "__dict__"):
        return
    seen.add(id(obj))
    for v in list(vars(obj).values()):
        if type(v).__name__ == "MessagingThread" and hasattr(v, "stop"):
            v.stop()
        elif hasattr(v, "ask") and hasattr(v, "tell"):  # a wrapped optimiser
            _stop_messaging_threads(v, seen)
        elif isinstance(v, (list, tuple)):
            for x in v:
                if hasattr(x, "ask") and hasattr(x, "tell"):
                    _stop_messaging_threads(x, seen)


def nevergrad_ngopt(seed: int, budget: int, batch: int = 10, optimizer: str = "NGOpt", noisy: bool = False) -> NevergradAskTell:
    """The ``nevergrad`` entry: ``NGOpt`` (or another registered ``optimizer``) with the budget,
    the dimension and ``num_workers = batch``; ``noisy`` (set by the tuner loop from the training
    task) marks the parametrization non-deterministic."""
    return NevergradAskTell(optimizer, seed, budget, batch, noisy)
