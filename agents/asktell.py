"""The ask/tell protocol: any optimiser of 12 numbers in [-1, 1] becomes a tuner.

An ask/tell object has two methods::

    ask() -> np.ndarray          # (n, 12) actions in [-1, 1]; an empty (0, 12) batch ends the run
    tell(actions, costs) -> None # the same (n, 12) actions and their (n,) costs

:class:`AskTellTuner` runs one under the base loop of :class:`~agents.base.Tuner`, which owns
everything else: the evaluation (the vectorised StewartPD-v1 on both cores, or Ray), the budget
(a tuner never gets more episodes than its budget: a batch the budget cuts short is evaluated in
part and told only when a resume with a larger budget has finished it, so that the resumed run
equals an uninterrupted one), the history, checkpoints after every batch (the object is pickled)
and exact resume. A factory makes the object: ``factory(**options, seed=seed)`` and, when the
factory takes a ``budget`` keyword, also ``budget=`` (the episodes the tuner gets: the run's,
less a selection step's), and when it takes ``noisy``, whether the training cost is noisy.
An object may also have ``recommend()``, returning the action(s) it would deliver (its own
noise-aware estimate, such as pycma's distribution mean): the first candidates of the selection
step that ends a run under a noisy training task (:mod:`agents.selection`).

:class:`CallbackAskTell` turns an optimiser that calls an objective itself (``scipy.optimize``'s
style) into an ask/tell object: the optimiser runs in a thread whose objective hands each batch
to :meth:`ask` and waits for :meth:`tell`. Pickled, it keeps its options and every told batch;
unpickled, it runs the optimiser again from its seed and replays the told costs, which puts it
in exactly the state it was in.
"""

from __future__ import annotations

import inspect
import queue
import threading
from typing import Any, Callable

import numpy as np

from .base import RunState, Tuner, TunerError
from .constraint import ranked

__all__ = ["AskTellTuner", "CallbackAskTell", "check_actions"]


def check_actions(name: str, X: Any, dim: int = 12, call: str = "ask()") -> np.ndarray:
    """A tuner's batch as a float (n, dim) array in [-1, 1] (excursions of 1e-9 from rounding are
    clipped); anything else raises ValueError naming the tuner, the call that returned it and the
    bad entry."""
    try:
        A = np.asarray(X, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{name}: {call} must return an (n, {dim}) array of numbers, got {type(X).__name__}") from None
    if A.ndim == 1 and A.size == dim:
        A = A[None]
    if A.ndim != 2 or (A.shape[0] and A.shape[1] != dim):
        raise ValueError(f"{name}: {call} must return an (n, {dim}) array, got shape {A.shape}")
    if A.shape[0] == 0:
        return A.reshape(0, dim)
    bad = ~np.isfinite(A)
    if bad.any():
        i, j = np.argwhere(bad)[0]
        raise ValueError(f"{name}: {call} returned a non-finite action: actions[{i}, {j}] = {A[i, j]}")
    out = np.abs(A) > 1.0 + 1e-9
    if out.any():
        i, j = np.argwhere(out)[0]
        raise ValueError(f"{name}: {call} returned an action outside [-1, 1]: actions[{i}, {j}] = {A[i, j]}")
    return np.clip(A, -1.0, 1.0)


class AskTellTuner(Tuner):
    """A tuner from an ask/tell factory (see the module docstring). ``options`` go to the factory
    as keywords with ``seed`` (and ``budget`` where the factory takes it), except
    ``reevaluations``, the tuner loop's own option: each candidate is evaluated that many times
    (episodes with their own seeds: under a training distribution, each its own draw) and told,
    recorded and ranked by the mean cost, the plain way to meet a noisy cost (default 1). The
    budget counts every episode; a last remainder of fewer than ``reevaluations`` episodes is left
    unused."""

    protocol = "ask-tell"
    selects = True

    def __init__(self, name: str, factory: Callable[..., Any], env_id: str = "StewartPD-v1", dim: int = 12, **options: Any):
        self.name = name
        self.env_id = env_id
        self.factory = factory
        self.dim = int(dim)
        # every ask/tell search of fixed gains: natively where its object has tell_constrained, else by Deb keys
        self.takes_constraint = self.dim == 12 and env_id == "StewartPD-v1"
        constrained = self._constraint_option(options)
        r = options.pop("reevaluations", 1)
        if isinstance(r, bool) or not isinstance(r, (int, np.integer)) or r < 1:
            raise ValueError(f"{name}: reevaluations must be an integer >= 1 (episodes per candidate), got {r!r}")
        self.reevaluations = int(r)
        try:
            params = dict(inspect.signature(factory).parameters)
        except (TypeError, ValueError):  # pragma: no cover - builtins without a signature
            params = {}
        var_kw = any(p.kind is p.VAR_KEYWORD for p in params.values())
        self._takes_budget = "budget" in params or var_kw
        #: a factory with a ``noisy`` keyword is told whether the training cost is noisy
        self._takes_noisy = "noisy" in params
        #: a factory with a ``constraint`` keyword gets the run's TunerConstraint (or None)
        self._takes_constraint = "constraint" in params
        known = {k: p for k, p in params.items() if k not in ("seed", "budget", "noisy", "constraint") and p.kind in (p.POSITIONAL_OR_KEYWORD, p.KEYWORD_ONLY)}
        unknown = sorted(set(options) - set(known))
        if unknown and not var_kw:
            raise ValueError(f"{name}: unknown options {unknown}; valid: {sorted(known)}")
        # the options with the factory's defaults filled in (recorded with the run, checked on resume)
        self.config = {**{k: p.default for k, p in known.items() if p.default is not p.empty}, **options}
        if self.reevaluations > 1:  # (absent at 1: the config of every run before the option is unchanged)
            self.config["reevaluations"] = self.reevaluations
        if constrained:
            self.config["constraint"] = True

    def init_state(self, seed: int, budget: int) -> Any:
        kw = {k: v for k, v in self.config.items() if k not in ("reevaluations", "constraint")}
        kw["seed"] = int(seed)
        if self._takes_constraint:
            kw["constraint"] = getattr(self, "_constraint", None)
        if self._takes_budget:
            kw["budget"] = int(budget)
        if self._takes_noisy:
            kw["noisy"] = bool(self.noisy_task)
        fname = getattr(self.factory, "__qualname__", None) or getattr(self.factory, "value", None) or repr(self.factory)
        try:
            obj = self.factory(**kw)
        except TypeError as e:
            raise ValueError(f"{self.name}: the factory {fname!r} refused options {sorted(kw)}: {e}") from None
        except ValueError as e:  # a bad option value, named by the factory
            msg = str(e)
            raise ValueError(msg if msg.startswith(f"{self.name}:") else f"{self.name}: {msg}") from None
        except Exception as e:  # noqa: BLE001 - a plugin's own failure, named
            raise TunerError(f"{self.name}: its factory {fname!r} raised {type(e).__name__}: {e}") from e
        for m in ("ask", "tell"):
            if not callable(getattr(obj, m, None)):
                raise TypeError(f"{self.name}: the factory returned {type(obj).__name__}, which has no {m}() method")
        return obj

    def recommend(self, state: RunState) -> list[np.ndarray]:
        """The ask/tell object's own recommendation(s): its optional ``recommend()`` method,
        returning one action (12,) or several (m, 12) (pycma's distribution mean, Nevergrad's
        ``recommend()``); none when it has no such method."""
        f = getattr(state.algo, "recommend", None)
        if state.algo is None or not callable(f):
            return []
        R = check_actions(self.name, self._call("recommend()", f), self.dim, call="recommend()").reshape(-1, self.dim)
        return list(R)

    def _call(self, what: str, f: Callable[..., Any], *args: Any) -> Any:
        """``f(*args)``, a call into the ask/tell object; its exception is named (tuner and call)."""
        try:
            return f(*args)
        except Exception as e:  # noqa: BLE001 - a plugin's own failure, named
            raise TunerError(f"{self.name}: {what} raised {type(e).__name__}: {e}") from e

    def finalize(self, state: RunState, evaluator, budget: int) -> None:
        close = getattr(state.algo, "close", None)  # threads of callback optimisers end with the run
        if callable(close):
            close()

    def score(self, actions: np.ndarray, evaluator) -> tuple[np.ndarray, list[dict]]:
        """Costs and infos of a batch (the evaluator's episodes); subclasses score other spaces."""
        return evaluator.evaluate(actions)

    def iterate(self, state: RunState, evaluator, budget: int) -> None:
        obj = state.algo
        if state.pending is not None:  # finish the batch a smaller budget cut short
            raw, done = state.pending
        else:
            raw = self._call("ask()", obj.ask)
            if np.size(raw) == 0:  # the optimiser has finished
                if state.episodes == 0:
                    raise TunerError(f"{self.name}: its first ask() returned an empty batch, so no episode was evaluated")
                state.done = True
                return
            done = []
        X = check_actions(self.name, raw, self.dim)  # clipped only by rounding; raw is what is told
        k = len(done)
        r = self.reevaluations
        n = min(len(X) - k, (budget - state.episodes) // r)
        if n == 0:  # fewer than r episodes left: no candidate can be scored in full
            state.pending = (raw, done)  # a resume with a larger budget goes on with this batch
            state.done = True
            return
        A = X[k : k + n]
        if r == 1:
            costs, infos = self.score(A, evaluator)
        else:  # each candidate r times in a row: the mean cost, the first episode's info
            c, inf = self.score(np.repeat(A, r, axis=0), evaluator)
            costs, infos = np.asarray(c, dtype=float).reshape(n, r).mean(axis=1), inf[::r]
        con = evaluator.constraint  # the margin requirements: the harness ranks by Deb's rules, the library takes the values its way
        infos, keys = ranked(evaluator, A, costs, infos)
        state.record(costs, A, infos, state.wall_time_s, per=r, keys=keys)
        done = done + [float(c) for c in costs]
        if len(done) == len(X):
            if con is not None and callable(getattr(obj, "tell_constrained", None)):
                self._call("tell()", obj.tell_constrained, raw, np.asarray(done, dtype=float), con.values(X))
            elif con is not None and not getattr(obj, "constrained_by_itself", False):
                from .constraint import deb_keys

                self._call("tell()", obj.tell, raw, deb_keys(done, con.violations(X)))
            else:
                self._call("tell()", obj.tell, raw, np.asarray(done, dtype=float))
            state.pending = None
        else:  # the budget ends inside the batch: its costs are kept, told on a resume
            state.pending = (raw, done)
            state.done = True


class CallbackAskTell:
    """Ask/tell over an optimiser that calls ``objective(X) -> costs`` itself, ``X`` (n, 12).

    ``run(objective)`` must call the optimiser with that objective and return when it finishes
    (its return value is kept in :attr:`result`). Subclasses implement ``run`` and keep their
    options picklable; the thread and the queues are rebuilt on unpickling, and the told batches
    replayed (the optimiser must be deterministic given its options and the costs)."""

    class _Stop(Exception):
        pass

    def __init__(self) -> None:
        self._log: list[tuple[np.ndarray, np.ndarray]] = []
        self._start()

    # -- to implement
    def run(self, objective: Callable[[np.ndarray], np.ndarray]) -> Any:
        raise NotImplementedError

    # -- the protocol
    def _start(self) -> None:
        self._asks: queue.Queue = queue.Queue(maxsize=1)
        self._tells: queue.Queue = queue.Queue(maxsize=1)
        self.result = None
        self._finished = False
        self._error: BaseException | None = None
        self._waiting: np.ndarray | None = None

        def objective(X: np.ndarray) -> np.ndarray:
            self._asks.put(np.array(X, dtype=float, copy=True))
            costs = self._tells.get()
            if costs is None:
                raise CallbackAskTell._Stop
            return costs

        def target() -> None:
            try:
                self.result = self.run(objective)
            except CallbackAskTell._Stop:
                pass
            except BaseException as e:  # noqa: BLE001 - re-raised in ask()
                self._error = e
            finally:
                self._finished = True
                self._asks.put(None)

        self._thread = threading.Thread(target=target, daemon=True, name=f"{type(self).__name__}-optimiser")
        self._thread.start()
        for X, c in self._log:  # replay what was told before a checkpoint
            got = self._next()
            if got is None or got.shape != X.shape or not np.array_equal(got, X):
                raise RuntimeError(f"{type(self).__name__}: replaying the checkpoint gave other candidates (the optimiser is not deterministic)")
            self._tells.put(c)

    def _next(self) -> np.ndarray | None:
        X = self._asks.get()
        if X is None and self._error is not None:
            raise self._error
        return X

    def ask(self) -> np.ndarray:
        if self._waiting is None:
            X = None if self._finished and self._asks.empty() else self._next()
            self._waiting = np.zeros((0, 12)) if X is None else X
        return self._waiting.copy()

    def tell(self, actions: np.ndarray, costs: np.ndarray) -> None:
        if self._waiting is None or self._waiting.shape[0] == 0:
            raise RuntimeError("tell() without a pending ask()")
        if np.shape(actions) != self._waiting.shape:
            raise ValueError(f"tell() got actions of shape {np.shape(actions)} for an ask of {self._waiting.shape}")
        c = np.asarray(costs, dtype=float).copy()
        self._log.append((self._waiting, c))
        self._waiting = None
        self._tells.put(c)

    def close(self) -> None:
        """Stop the optimiser's thread (it raises out of its objective)."""
        if not self._finished:
            try:
                self._tells.put_nowait(None)
            except queue.Full:  # pragma: no cover
                pass

    def __getstate__(self) -> dict:
        d = {k: v for k, v in self.__dict__.items() if k not in ("_asks", "_tells", "_thread", "_error", "_finished", "result", "_waiting")}
        d["_rewait"] = self._waiting is not None and self._waiting.shape[0] > 0
        return d

    def __setstate__(self, d: dict) -> None:
        rewait = d.pop("_rewait", False)
        self.__dict__.update(d)
        self._start()
        if rewait:  # the batch asked but not yet told: asked again (the same, by determinism)
            self.ask()
