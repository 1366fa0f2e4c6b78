"""What every tuner shares: the result record, the run state, checkpoints and the history log."""

from __future__ import annotations

import os
import pickle
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Callable

import numpy as np

from stewart_env.gains import action_to_gains
from stewart_env.io import atomic_json, atomic_write, json_safe

from .evaluator import Evaluator
from .selection import SELECTION_CANDIDATES, choose, distinct, inference_seeds, selection_plan, selection_seeds
from .versions import library_versions

__all__ = ["TuneResult", "RunState", "Tuner", "TunerError", "ANYTIME_BUDGETS", "atomic_write", "atomic_json"]


class TunerError(RuntimeError):
    """A tuner's own code failed (a plugin's factory, ask() or tell() raised, it asked nothing, it
    exited, or its state cannot be saved); the message names the tuner, the call and the cause."""

#: budgets (episodes) at which a run keeps what it would deliver then, for the anytime scores
ANYTIME_BUDGETS = (100, 300, 1000, 3000)
#: the largest budget a run takes: 10 million episodes, about 13 hours of simulation for the
#: fastest tuner on two cores (the paper's protocol is 3000); a larger one is a typo (1e30)
MAX_BUDGET = 10_000_000


def check_budget(budget: object, what: str = "budget") -> int:
    """``budget`` as an int in 1..MAX_BUDGET, else ValueError naming ``what`` and the value."""
    if isinstance(budget, bool) or not isinstance(budget, (int, np.integer)) or not 1 <= budget <= MAX_BUDGET:
        raise ValueError(f"{what} must be a whole number of episodes from 1 to {MAX_BUDGET:,}, got {budget!r}")
    return int(budget)


@dataclass
class TuneResult:
    """A tuner's answer: its best gains, their cost, and how it got there."""

    agent: str
    seed: int
    budget: int
    episodes_used: int
    kp: list[float]
    kd: list[float]
    cost: float
    wall_time_s: float
    history: list[dict]
    env_id: str = "StewartPD-v1"
    env_kwargs: dict = field(default_factory=dict)
    config: dict = field(default_factory=dict)
    extra: dict = field(default_factory=dict)
    #: wall time spent simulating; ``wall_time_s - sim_time_s`` is the tuner's overhead
    sim_time_s: float = 0.0
    #: what the run delivers, as plain data: fixed gains or a policy (:mod:`agents.policy`);
    #: None: derived from the fields above by :func:`agents.policy.artifact_of`
    artifact: dict | None = None
    #: the versions of the libraries its numbers depend on (:func:`agents.versions.library_versions`)
    versions: dict = field(default_factory=library_versions)

    def to_json(self) -> dict:
        from .policy import artifact_of

        d = asdict(self)
        d["artifact"] = artifact_of(d)
        return d


@dataclass
class RunState:
    """The part of a run that a checkpoint must restore for an exact resume."""

    episodes: int = 0
    best_cost: float = float("inf")
    best_action: np.ndarray | None = None
    best_info: dict | None = None
    history: list[dict] = field(default_factory=list)
    wall_time_s: float = 0.0
    algo: Any = None  # the algorithm's own state (population, RNG, CMA object, ...)
    done: bool = False
    #: a generation the budget cut short: (its candidates, the costs of those evaluated), so that
    #: a resume with a larger budget finishes it and continues exactly as an uninterrupted run
    pending: Any = None
    #: wall time spent simulating (the evaluator's calls, or the env steps of a tuner that drives
    #: an environment itself); ``wall_time_s - sim_time_s`` is the tuner's overhead
    sim_time_s: float = 0.0
    #: {budget: {"cost": best cost, "action": best action}} at each of ANYTIME_BUDGETS the run
    #: passed, to the episode (policy tuners keep {"policy": ...} at the end of the iteration)
    anytime: dict = field(default_factory=dict)
    #: the best distinct candidates seen, ``[[cost, action], ...]`` from the lowest cost (at most
    #: SELECTION_CANDIDATES): the selection step's candidates after the tuner's recommendation
    top: list = field(default_factory=list)
    #: the selection step's record (agents.selection), None before it or without one
    selection: dict | None = None
    #: episodes the selection step used (charged to the budget, apart from the tuning's)
    selection_episodes: int = 0
    #: the inference value of the delivered gains under a noisy training task (not charged)
    inference: dict | None = None
    #: a constrained search's Deb key of the best (None: the best cost ranks)
    best_key: float | None = None

    def record(self, costs: np.ndarray, actions: np.ndarray, infos: list[dict], wall: float, per: int = 1, keys: np.ndarray | None = None) -> None:
        """A batch evaluated in order: ``costs[j]`` of ``actions[j]``, each the mean of ``per``
        episodes (re-evaluation; candidate ``j`` is known after ``(j + 1) * per`` of them).
        ``keys`` (a constrained search: :func:`agents.constraint.deb_keys`) rank the candidates
        instead of the costs (the best, the anytime bests, the selection's candidates)."""
        costs = np.asarray(costs, dtype=float)
        rank = costs if keys is None else np.asarray(keys, dtype=float)
        best_key = getattr(self, "best_key", None)
        best_key = self.best_cost if best_key is None else best_key
        for mark in ANYTIME_BUDGETS:  # the best so far after exactly `mark` episodes
            k = (mark - self.episodes) // per
            if 0 < k <= len(costs) and mark not in getattr(self, "anytime", {}):
                j = int(np.argmin(rank[:k]))
                best, act = (float(costs[j]), actions[j]) if rank[j] < best_key else (self.best_cost, self.best_action)
                if act is not None:
                    seen = _merged_top(getattr(self, "top", None) or [], rank[:k], actions[:k])
                    self.anytime = {**getattr(self, "anytime", {}), mark: {"cost": best, "action": np.asarray(act, float).tolist(), "seen": seen}}
        i = int(np.argmin(rank))
        if rank[i] < best_key:
            self.best_cost = float(costs[i])
            self.best_action = np.asarray(actions[i], dtype=float).copy()
            self.best_info = infos[i]
            if keys is not None:
                self.best_key = float(rank[i])
        self.episodes += len(costs) * per
        self._keep_top(rank, actions)
        self.history.append(
            {"episodes": self.episodes, "best_cost": self.best_cost, "batch_mean_cost": float(np.mean(costs)), "wall_time_s": wall}
        )

    def _keep_top(self, costs: np.ndarray, actions: np.ndarray) -> None:
        self.top = _merged_top(getattr(self, "top", None) or [], costs, actions)


def _merged_top(top: list, costs: np.ndarray, actions: np.ndarray) -> list:
    """``top`` (``[[cost, action], ...]``) with a batch merged in: the SELECTION_CANDIDATES lowest
    costs of distinct actions, lowest first (an action seen again keeps its first cost; ties keep
    the earlier candidate)."""
    kept = list(top)
    order = np.argsort(costs, kind="stable")[:SELECTION_CANDIDATES]
    for j in order.tolist():
        a = np.asarray(actions[j], float).tolist()
        if any(a == b for _, b in kept):
            continue
        kept.append([float(costs[j]), a])
    kept.sort(key=lambda t: t[0])  # stable: the earlier of equal costs first
    return kept[:SELECTION_CANDIDATES]


def inference_value(evaluator: Evaluator, action: np.ndarray) -> dict:
    """The inference value of a gain set: its mean cost on the fixed training draws of
    :func:`agents.selection.inference_seeds`, with its standard error, failures and wall time
    (a measurement of the harness's: not charged to the budget, nor counted as the run's
    simulation time)."""
    seeds = inference_seeds()
    t = time.perf_counter()
    costs, infos = evaluator.evaluate_at(np.repeat(np.asarray(action, float)[None], len(seeds), axis=0), seeds, simulation_time=False)
    c = np.asarray(costs, float)
    return {"draws": len(seeds), "first_seed": seeds[0], "mean": float(c.mean()), "sem": float(c.std(ddof=1) / np.sqrt(c.size)),
            "failures": int(sum(i.get("failure") is not None for i in infos)), "wall_time_s": time.perf_counter() - t}  # fmt: skip


def input_files(env_kwargs: dict, tasks: list[dict] | None = None) -> dict[str, str]:
    """``{absolute path: SHA-256}`` of the machine files a run reads (``machine`` given as a path
    in its environment arguments or tasks), so that a resume after one was edited is refused."""
    import hashlib

    out: dict[str, str] = {}
    for kw in [env_kwargs or {}, *(tasks or [])]:
        p = kw.get("machine") if isinstance(kw, dict) else None
        if isinstance(p, (str, os.PathLike)) and os.path.isfile(p):
            with open(p, "rb") as f:
                out[os.path.abspath(p)] = hashlib.sha256(f.read()).hexdigest()
    return out


def reported_cost(state: RunState) -> float:
    """A run's cost: the inference value of what it delivers under a noisy training task (its
    mean on the fixed draws), else the delivered gains' cost (a deterministic task)."""
    return float(state.inference["mean"] if state.inference else state.best_cost)


def noise_record(state: RunState) -> dict:
    """The result's ``extra`` entries of a noisy run: the inference value, the selection step and
    the best cost seen (a diagnostic: the luckiest draw of the best candidates)."""
    out: dict = {}
    if state.inference:
        out["inference"] = dict(state.inference)
        # the inference value of what the run would have delivered at each budget, then at its own
        trace = [{"episodes": int(m), "best_cost": s["inference"]} for m, s in sorted(state.anytime.items()) if "inference" in s]
        out["inference_trace"] = trace + [{"episodes": state.episodes + state.selection_episodes, "best_cost": reported_cost(state)}]
    if state.selection:
        out["selection"] = {k: v for k, v in state.selection.items() if k != "best_seen"}
        out["best_seen_cost"] = state.selection["best_seen"]["cost"]
    elif state.inference:
        out["best_seen_cost"] = float(state.best_cost)
    return out


def _anytime(state: RunState) -> dict:
    return {str(k): v for k, v in sorted(getattr(state, "anytime", {}).items())}


def load_checkpoint(path: str) -> dict:
    """The saved run at ``path`` as ``{"agent", "seed", "env_kwargs", "tasks", "config", "state"}``
    (see :mod:`agents.checkpoint`); an unreadable file raises ``ValueError`` naming it. The state
    is unpickled only after its digest is checked: callers that must check the run's identity
    first use :func:`agents.checkpoint.read_header`."""
    from . import checkpoint as ck

    header = ck.read_header(path)
    return {**header["identity"], "state": ck.load_state(path, RunState)}


class Tuner:
    """Base class. Subclasses implement :meth:`init_state` and :meth:`iterate` (one generation or
    update), each pure in ``state.algo`` and the evaluator, so that a run is a loop that can stop
    after any iteration, checkpoint, and resume to exactly the same numbers."""

    name = "tuner"
    env_id = "StewartPD-v1"
    defaults: dict = {}
    #: whether the tuner scores gain sets through the evaluator only (and so can tune on a set of
    #: tasks at once, ``tasks=``); tuners that drive an environment themselves cannot
    supports_tasks = True
    #: whether the run ends, under a noisy training task, with the selection step of
    #: :mod:`agents.selection` (gain searches: the GA, random search, every ask/tell tuner)
    selects = False
    #: whether the run delivers one fixed gain set (its inference value is then measured under
    #: a noisy training task); policy learners deliver their final policy
    delivers_gains = True
    #: whether the current run's training cost is noisy (set by :meth:`run` before
    #: :meth:`init_state`, for factories that take a ``noisy`` keyword)
    noisy_task = False

    def __init__(self, **config: Any):
        constrained = self._constraint_option(config)
        unknown = set(config) - set(self.defaults)
        if unknown:
            raise ValueError(f"{self.name}: unknown options {sorted(unknown)}; valid: {sorted(self.defaults)}")
        self.config = {**self.defaults, **config}
        if constrained:
            self.config["constraint"] = True

    #: whether the tuner takes the ``constraint`` option (search subject to the task's margin
    #: requirements, :mod:`agents.constraint`)
    takes_constraint = False
    #: whether it takes the requirements as a reward penalty in its own environments
    #: (:class:`stewart_env.wrappers.ConstraintPenalty`: the SB3 learners) rather than as
    #: constraint values on each candidate (the gain searches)
    constraint_by_penalty = False

    def _constraint_option(self, config: dict) -> bool:
        """Pops ``constraint`` from ``config``: True searches subject to the task's margin
        requirements (recorded in the config only then, so runs without it keep their identity)."""
        if "constraint" not in config:
            return False
        from .constraint import check_constraint_option

        on = check_constraint_option(self.name, config.pop("constraint"))
        if on and not self.takes_constraint:
            raise ValueError(f"{self.name}: constraint=True is not supported: it is taken by the gain searches (agents.constraint) and the SB3 learners (a reward penalty)")
        return on

    @property
    def constrained(self) -> bool:
        return bool(self.config.get("constraint", False))

    # --- to implement
    def init_state(self, seed: int, budget: int) -> Any:
        raise NotImplementedError

    def iterate(self, state: RunState, evaluator: Evaluator, budget: int) -> None:
        """Spend some episodes (at most ``budget - state.episodes``) and update ``state``."""
        raise NotImplementedError

    def finalize(self, state: RunState, evaluator: Evaluator, budget: int) -> None:
        """Optional last step (e.g. scoring a final policy); default nothing."""

    def recommend(self, state: RunState) -> list[np.ndarray]:
        """The tuner's own recommendation(s) of what to deliver, the selection step's first
        candidates (a noise-aware estimate such as pycma's distribution mean); default none."""
        return []

    def snapshot(self, state: RunState, evaluator: Evaluator) -> dict | None:
        """What the tuner would deliver now, for the anytime scores, when that is not the best
        action so far (policy learners: their current policy); None keeps the best action."""
        return None

    def _policy_anytime(self, state: RunState, evaluator: Evaluator) -> None:
        for mark in ANYTIME_BUDGETS:
            have = getattr(state, "anytime", {}).get(mark)
            if state.episodes >= mark and (have is None or "episodes" not in have):
                snap = self.snapshot(state, evaluator)
                if snap is None:
                    continue
                state.anytime = {**getattr(state, "anytime", {}), mark: {**snap, "episodes": state.episodes}}

    # --- the loop
    def run(
        self,
        budget: int,
        seed: int,
        *,
        env_kwargs: dict | None = None,
        backend: str = "local",
        address: str | None = None,
        checkpoint: str | None = None,
        resume: bool = False,
        on_iteration: Callable[[RunState], None] | None = None,
        stop_after: int | None = None,
        tasks: list[dict] | None = None,
        penalty=None,
    ) -> TuneResult:
        """Tune within ``budget`` episodes. With ``checkpoint`` a state file is written after every
        iteration; ``resume`` continues from it (a larger budget continues the same run) and
        refuses a checkpoint of another agent, seed, environment or options, a smaller budget than
        the episodes already used, a missing checkpoint, and an unreadable one, naming the file.
        ``stop_after`` (iterations) interrupts the run on purpose, for tests. ``tasks`` tunes on
        a set of tasks at once (:class:`~agents.evaluator.Evaluator`)."""
        budget = check_budget(budget)
        if tasks is not None and not self.supports_tasks:
            raise ValueError(f"{self.name} drives its environment itself and cannot tune on a set of tasks; use ga, cmaes or random")
        if penalty is not None and not self.supports_tasks:
            raise ValueError(f"{self.name} drives its environment itself and cannot tune subject to requirements; use a tuner that scores gain sets (cmaes, ga, ...)")
        evaluator = Evaluator(self.env_id, env_kwargs, seed=seed, backend=backend, address=address, tasks=tasks, penalty=penalty)
        if self.constrained and not self.constraint_by_penalty:  # the task's margin requirements, as this tuner's library takes them (agents.constraint)
            from .constraint import TunerConstraint

            evaluator.constraint = TunerConstraint(evaluator.env_kwargs, evaluator.gain_box)
        self._constraint = evaluator.constraint
        state = None
        if resume:
            if not checkpoint or not os.path.exists(checkpoint):
                raise FileNotFoundError(f"cannot resume: no checkpoint at {checkpoint!r}; run without resume to start afresh")
            from . import checkpoint as ck

            saved = ck.read_header(checkpoint)["identity"]  # data only: nothing is unpickled before the identity matches
            diffs = [
                f"{key}: checkpoint {json_safe(was)!r}, now {json_safe(now)!r}"
                for key, was, now in (("agent", saved.get("agent"), self.name), ("seed", saved.get("seed"), seed),
                                      ("env_kwargs", saved.get("env_kwargs"), evaluator.env_kwargs),
                                      ("tasks", saved.get("tasks"), evaluator.tasks),
                                      ("requirements", saved.get("requirements"), getattr(penalty, "spec", None)),
                                      ("options", saved.get("config"), self.config))  # fmt: skip
                if json_safe(was) != json_safe(now)
            ]
            was_files, now_files = saved.get("input_files") or {}, input_files(evaluator.env_kwargs, evaluator.tasks)
            diffs += [f"machine file {p} changed since the checkpoint (SHA-256 {was_files[p][:12]}... then, {now_files[p][:12] + '...' if p in now_files else 'missing'} now)"
                      for p in was_files if was_files[p] != now_files.get(p)]  # fmt: skip
            if diffs:
                raise ValueError(f"checkpoint {checkpoint} belongs to another run configuration; " + "; ".join(diffs))
            state = ck.load_state(checkpoint, RunState)
            if budget < state.episodes:
                raise ValueError(f"cannot resume {checkpoint} with budget {budget}: the run has already used {state.episodes} episodes")
            evaluator.set_counters(state.episodes, state.sim_time_s)
            state.done = False
            if state.selection is not None:  # a finished run continued: tuning goes on from the best seen
                seen = state.selection["best_seen"]
                state.best_cost, state.best_action, state.best_info = seen["cost"], np.asarray(seen["action"], float), seen["info"]
                state.selection, state.selection_episodes, state.inference = None, 0, None
                state.history = [h for h in state.history if "selected_cost" not in h]
        plan = selection_plan(budget, evaluator.noisy) if self.selects else None
        tuning = budget if plan is None else plan.tuning  # the episodes the tuner itself gets
        self.noisy_task = evaluator.noisy
        if state is None:
            state = RunState(algo=self.init_state(seed, tuning))
        t0 = time.perf_counter() - state.wall_time_s
        n_iter = 0
        while state.episodes < tuning and not state.done:
            self.iterate(state, evaluator, tuning)
            if plan is not None:  # the recommendation at each anytime budget passed (after the iteration that passed it)
                for mark, snap in state.anytime.items():
                    if "recommended" not in snap and "seen" in snap:
                        snap["recommended"] = [np.asarray(a, float).tolist() for a in self.recommend(state)]
            state.wall_time_s = time.perf_counter() - t0
            state.sim_time_s = evaluator.sim_time_s
            self._policy_anytime(state, evaluator)
            if state.history:
                state.history[-1]["wall_time_s"] = state.wall_time_s
            if checkpoint:
                self.save(checkpoint, state, seed, evaluator)
            if on_iteration:
                on_iteration(state)
            n_iter += 1
            if stop_after is not None and n_iter >= stop_after:
                break
        if state.episodes >= tuning or state.done:
            self.finalize(state, evaluator, tuning)
            if plan is not None and state.best_action is not None:
                self._select(state, evaluator, plan, seed)
            state.sim_time_s = evaluator.sim_time_s
            if evaluator.noisy and self.delivers_gains and state.best_action is not None:
                self._infer(state, evaluator)
                if self.selects:
                    self._anytime_deliveries(state, evaluator, seed, budget)
            state.wall_time_s = time.perf_counter() - t0
        return self.result(state, seed, budget, evaluator)

    def _select(self, state: RunState, evaluator: Evaluator, plan, seed: int) -> None:
        """The selection step (:mod:`agents.selection`): the tuner's recommendation(s) and the
        best distinct gain sets seen, each on the same draws; the lowest mean is delivered."""
        recs = [np.clip(np.asarray(a, float).reshape(12), -1, 1) for a in self.recommend(state)]
        seen = [np.asarray(a, float) for _, a in state.top] or [np.asarray(state.best_action, float)]
        cands = distinct(recs + seen, plan.candidates)
        source = ["recommendation" if any(np.array_equal(c, r) for r in recs) else "seen" for c in cands]
        k, m = len(cands), plan.draws
        seeds = selection_seeds(seed, m)
        costs, infos = evaluator.evaluate_at(np.repeat(np.stack(cands), m, axis=0), seeds * k)
        C = np.asarray(costs, float).reshape(k, m)
        if evaluator.constraint is not None:  # Deb's rules: a feasible candidate first
            from .constraint import deb_keys

            i = int(np.argmin(deb_keys(C.mean(axis=1), evaluator.constraint.violations(np.stack(cands)))))
        else:
            i = choose(C)
        state.selection = {
            "budget": plan.budget, "tuning_episodes": plan.tuning, "draws": m, "first_seed": seeds[0], "chosen": i,
            "candidates": [{"source": src, "action": c.tolist(), "mean": float(C[j].mean()), "sem": float(C[j].std(ddof=1) / np.sqrt(m)),
                            "failures": int(sum(infos[j * m + d].get("failure") is not None for d in range(m)))} for j, (src, c) in enumerate(zip(source, cands))],
            "best_seen": {"cost": float(state.best_cost), "action": np.asarray(state.best_action, float).tolist(), "info": state.best_info},
        }  # fmt: skip
        state.selection_episodes = k * m
        state.best_action, state.best_cost = cands[i].copy(), float(C[i].mean())
        # its info: a draw it completed (the run says it failed only when it failed on every draw,
        # as a best episode that failed meant every episode had; its failures are counted above)
        mine = infos[i * m : (i + 1) * m]
        state.best_info = {**next((x for x in mine if x.get("failure") is None), mine[0]), "selection_mean_cost": float(C[i].mean())}
        last = state.history[-1]["best_cost"] if state.history else state.selection["best_seen"]["cost"]
        state.history.append({"episodes": state.episodes + state.selection_episodes, "best_cost": last, "selected_cost": float(C[i].mean()), "wall_time_s": state.wall_time_s})

    def _infer(self, state: RunState, evaluator: Evaluator) -> None:
        """The inference value of the delivered gains (:func:`inference_value`)."""
        state.inference = inference_value(evaluator, state.best_action)

    def _anytime_deliveries(self, state: RunState, evaluator: Evaluator, seed: int, budget: int) -> None:
        """What the run would have delivered at each anytime budget below its own, and its
        inference value: the selection a run of that budget makes (on its own draws; below the
        selection's smallest budget, the recommendation, else the best seen), over the candidates
        the run had then. A measurement of the harness's: not charged to the budget."""
        for mark, snap in sorted(state.anytime.items()):
            if int(mark) >= budget or "seen" not in snap or "inference" in snap:
                continue
            recs = [np.asarray(a, float) for a in snap.get("recommended", [])]
            plan = selection_plan(int(mark), True)
            cands = distinct(recs + [np.asarray(a, float) for _, a in snap["seen"]], SELECTION_CANDIDATES if plan else 1)
            if plan is not None and len(cands) > 1:
                seeds = selection_seeds(seed, plan.draws)
                costs, _ = evaluator.evaluate_at(np.repeat(np.stack(cands), plan.draws, axis=0), seeds * len(cands), simulation_time=False)
                C = np.asarray(costs, float).reshape(len(cands), plan.draws)
                if evaluator.constraint is not None:  # Deb's rules, as the selection step
                    from .constraint import deb_keys

                    pick = cands[int(np.argmin(deb_keys(C.mean(axis=1), evaluator.constraint.violations(np.stack(cands)))))]
                else:
                    pick = cands[choose(C)]
            else:
                pick = cands[0]
            snap["best_seen_action"] = snap["action"]
            snap["action"] = pick.tolist()
            snap["inference"] = inference_value(evaluator, pick)["mean"]

    def save(self, path: str, state: RunState, seed: int, evaluator: Evaluator) -> None:
        from . import checkpoint as ck

        identity = {"agent": self.name, "seed": seed, "env_kwargs": json_safe(evaluator.env_kwargs), "tasks": json_safe(evaluator.tasks), "config": json_safe(self.config),
                    "requirements": json_safe(getattr(evaluator.penalty, "spec", None)), "input_files": input_files(evaluator.env_kwargs, evaluator.tasks)}  # fmt: skip
        try:
            ck.save(path, identity, state)
        except (TypeError, AttributeError, pickle.PicklingError) as e:
            raise TunerError(
                f"{self.name}: its state cannot be saved in a checkpoint ({type(e).__name__}: {e}); a tuner's state must be picklable "
                "(no threads, locks or open files: see agents.asktell.CallbackAskTell for optimisers that run in a thread)"
            ) from None

    def result(self, state: RunState, seed: int, budget: int, evaluator: Evaluator) -> TuneResult:
        if state.best_action is None:
            raise TunerError(f"{self.name}: no episode was evaluated (its first ask() returned an empty batch, or its run ended before any episode)")
        kp, kd = action_to_gains(np.clip(state.best_action, -1, 1), evaluator.gain_box)
        return TuneResult(
            agent=self.name, seed=int(seed), budget=budget, episodes_used=state.episodes + state.selection_episodes,
            kp=[float(v) for v in kp], kd=[float(v) for v in kd], cost=reported_cost(state),
            wall_time_s=float(state.wall_time_s), sim_time_s=float(state.sim_time_s), history=list(state.history), env_id=self.env_id,
            env_kwargs=evaluator.env_kwargs, config=dict(self.config),
            extra={"best_info": state.best_info, "best_action": state.best_action.tolist(), "anytime": _anytime(state),
                   **({"tasks": evaluator.tasks} if evaluator.tasks else {}), **noise_record(state)},
        )  # fmt: skip
