"""``n`` rollouts of one mission advanced together in shared arrays: :class:`RolloutBatch`."""

from __future__ import annotations

from typing import Any

import numpy as np

from . import _block
from . import _kernel as K
from ._fast import ActuatorParams, Legs
from ._kernel import STATUS_NO_HOLD, STATUS_OK, Noise, ObsSpec, State
from .cost import RunningCost
from .gains import GainBox
from .rollout import Rollout
from .sim_options import SETTLING_BAND
from .trajectory import Trajectory, trajectory_of


class RolloutBatch:
    """``n`` rollouts of one mission and plan held in shared arrays and advanced together, one
    parallel kernel call per interval, with the same numbers as each :class:`Rollout` alone.

    Each row runs a :class:`Rollout` built as usual (its own machine, payload, actuator, noise and
    start: per-episode work) and handed to :meth:`load`, after which the rollout object looks at its
    row (its :meth:`Rollout.result` stays valid). Every loaded rollout must share the template's
    mission and plan (the kernel's :class:`~stewart_env._kernel.Reference` and ``Plan``).

    Each of these is one compiled call over the rows: :meth:`advance` (gains given),
    :meth:`step_actions` (actions mapped through ``gain_box``, advanced and observed: the
    gain-schedule step), :meth:`progress` (status, end, time and IAE of every row) and
    :meth:`results` (the metrics of finished rows, in parallel). ``running_cost`` gives
    :attr:`cost_so_far`, ``observe`` :meth:`observation`.
    """

    def __init__(
        self, n: int, template: Rollout, *, running_cost: RunningCost | None = None, observe: ObsSpec | None = None, gain_box: GainBox | None = None,
    ):  # fmt: skip
        if int(n) < 1:
            raise ValueError(f"n must be >= 1, got {n!r}")
        if template.record:
            raise ValueError("a RolloutBatch does not record: build its rollouts with record=False")
        self.n = N = int(n)
        s = template._s
        self._ref, self._plan = s.ref, template._plan
        self.n_steps, self.dt = s.n_steps, s.dt
        self._machine0 = template._machine
        n1 = self.n_steps + 1
        self._states = State(np.zeros((N, 18)), np.zeros((N, K.N_ACC)), np.zeros((N, 6)), np.zeros((N, n1, 6)), np.zeros((N, n1, 6)), np.zeros((N, n1)))
        self._legs = Legs(*(np.zeros((N, 6)) for _ in range(4)))
        self.k = np.zeros(N, np.int64)
        self._cont = np.zeros(N, bool)
        self.started = np.zeros(N, bool)
        m = template._machine
        self._machines = m._replace(legp=np.zeros((N,) + m.legp.shape), mp=np.zeros(N), Ip=np.zeros((N, 3, 3)))
        self._flim = np.full(N, np.inf)
        self._tau = np.zeros(N)
        self._Fff = np.zeros((N,) + template._Fff.shape)
        self._Fff_of: list = [None] * N  # the table each row's feed-forward was copied from (kept: its id stays its own)
        S = template._noise.L.shape[0]
        self._noises = Noise(np.zeros((N, S, 6)), np.zeros((N, S, 6)))
        self._rollouts: list[Rollout | None] = [None] * N
        self._views: list[tuple | None] = [None] * N  # row n's (State, Legs) of views, made once (the arrays stay the batch's)
        self._copied_from: list[Rollout | None] = [None] * N  # the rollout as built whose copy load_copy last put in row n
        self._loaded = np.zeros(N, bool)
        self._refs_seen: dict = {}  # id -> a reference found equal to the template's (kept)
        self._kp_last = np.zeros((N, 6))
        self.all_rows = np.arange(N)
        self._K1 = np.zeros(N, np.int64)
        self._acts = ActuatorParams(self._flim, self._tau)  # views: load() writes the rows in place
        self._running_cost = running_cost
        self._obs_spec = observe
        self._box_terms = gain_box._log_terms() if gain_box is not None else None
        self._kp, self._kd = np.zeros((N, 6)), np.zeros((N, 6))  # the gains step_actions maps to
        self._flags = np.zeros(N, np.int64)
        self._runs = np.zeros(2, np.int64)  # intervals run in blocks, and a rollout per thread
        self._bk = self._kernel_data()

    def _kernel_data(self) -> K.BatchKernel:
        """One object holding every array of the batch (the same arrays): an interval is one short call."""
        c0, span = self._box_terms if self._box_terms is not None else (np.zeros(12), np.zeros(12))
        spec = self._obs_spec if self._obs_spec is not None else ObsSpec(1.0, 1.0, 1.0, 1.0)
        return K.BatchKernel(
            self._states, self._legs, self.k, self._K1, self._cont, self.started, self._loaded, self._kp_last, self._Fff, self._ref, self._machines,
            self._plan, self._acts, self._noises, self._kp, self._kd, self._flags, np.ascontiguousarray(c0, float), np.ascontiguousarray(span, float),
            ObsSpec(*(float(v) for v in spec)), self._runs,
        )  # fmt: skip

    def __getstate__(self) -> dict:
        d = self.__dict__.copy()
        del d["_bk"]  # the compiled view of the same arrays, rebuilt on unpickling
        d["_views"] = [None] * self.n  # views of these arrays, made again on the copies
        d["_copied_from"] = [None] * self.n  # (the next load_copy of a row then loads it in full)
        return d

    def __setstate__(self, d: dict) -> None:
        d.setdefault("_views", [None] * d["n"])  # (a batch pickled by an older version)
        d.setdefault("_copied_from", [None] * d["n"])
        self.__dict__.update(d)
        self._acts = ActuatorParams(self._flim, self._tau)
        for i, r in enumerate(self._rollouts):  # each loaded rollout looks at its row again (pickle copies views)
            if r is not None:
                self._link(i, r)
        self._bk = self._kernel_data()

    def _link(self, i: int, rollout: Rollout) -> None:
        """``rollout``'s state and legs become views of row ``i``."""
        v = self._views[i]
        if v is None:
            st, lg = self._states, self._legs
            v = self._views[i] = (State(st.x[i], st.acc[i], st.Fhold[i], st.Lh[i], st.dLh[i], st.Ch[i]), Legs(lg.L[i], lg.dL[i], lg.F[i], lg.U[i]))
        rollout._state, rollout._legs = v
        rollout._rk_view = None  # rebuilt on the row's arrays when next needed

    # ------------------------------------------------------------------ rows
    def load(self, i: int, rollout: Rollout) -> None:
        """Row ``i`` runs ``rollout`` (not started) from now on; its arrays become views of the row."""
        if rollout.started:
            raise ValueError("load a rollout that has not started")
        ref = rollout._s.ref
        same = ref is self._ref or id(ref) in self._refs_seen or (
            ref.const == self._ref.const and ref.A == self._ref.A and np.array_equal(ref.dnorm, self._ref.dnorm)
            and np.array_equal(ref.L, self._ref.L) and np.array_equal(ref.dL, self._ref.dL) and np.array_equal(ref.pose, self._ref.pose)
        )  # fmt: skip
        if not same or rollout._plan != self._plan:
            raise ValueError("every rollout of a RolloutBatch must share its template's mission and plan")
        self._start_row(i, rollout, rollout._state)
        m = rollout._machine
        self._machines.legp[i], self._machines.mp[i], self._machines.Ip[i] = m.legp, m.mp, m.Ip
        act = rollout._act
        self._flim[i], self._tau[i] = (np.inf, 0.0) if act is None else (act.flim, act.tau)
        if self._Fff_of[i] is not rollout._Fff:  # (a set-up's feed-forward table is only read: the same object, the same rows)
            self._Fff[i] = rollout._Fff
            self._Fff_of[i] = rollout._Fff
        if self._noises.L.shape[1]:
            self._noises.L[i], self._noises.dL[i] = rollout._noise.L, rollout._noise.dL
        if ref is not self._ref and id(ref) not in self._refs_seen:
            # a reference found equal (each env's setup cache holds its own): the next load of it is
            # an identity test (the objects are kept, so their ids stay theirs)
            if len(self._refs_seen) >= 2 * self.n:
                self._refs_seen.clear()
            self._refs_seen[id(ref)] = ref
        self._copied_from[i] = None

    def _start_row(self, i: int, rollout: Rollout, start: State) -> None:
        """Row ``i`` holds ``rollout`` at the start state ``start``, not started; the rollout's
        state and legs become views of the row."""
        st = self._states
        st.x[i] = start.x
        st.acc[i] = start.acc
        st.Fhold[i] = start.Fhold
        self._link(i, rollout)
        self.k[i] = 0
        self._cont[i] = False
        self.started[i] = False
        self._rollouts[i] = rollout
        self._loaded[i] = True

    def load_copy(self, i: int, template: Rollout) -> Rollout:
        """Row ``i`` runs a fresh copy of ``template`` (a rollout as built, not started: what
        :meth:`Rollout._fresh_copy` makes of it), which is returned; as :meth:`load` of that copy.
        When the row's last rollout was a copy of the same template, the row already holds its
        machine, actuator, feed-forward and noise, and only the start state is put back (an
        episode that repeats its set-up: a third of the time of a copy and a load)."""
        if self._copied_from[i] is not template:
            r = template._fresh_copy()
            self.load(i, r)
            self._copied_from[i] = template
            return r
        r = template._setup_copy()
        self._start_row(i, r, template._state)
        return r

    def clear(self, i: int | np.ndarray) -> None:
        """Row ``i`` (or the rows ``i``, an array of indices) holds no rollout (until the next :meth:`load`)."""
        if isinstance(i, (int, np.integer)):
            self._rollouts[i] = None
            self._loaded[i] = False
            self.started[i] = False
            K.set_status(self._states.acc[i], STATUS_OK)
            return
        rows = self._rows(i)
        for n in rows.tolist():
            self._rollouts[n] = None
        self._loaded[rows] = False
        self.started[rows] = False
        K.set_status(self._states.acc, STATUS_OK, rows)

    def rollout(self, i: int) -> Rollout | None:
        """Row ``i``'s :class:`Rollout`, told where the batch has taken it."""
        r = self._rollouts[i]
        if r is not None:
            r.k, r._started = int(self.k[i]), bool(self.started[i])
            if r._started:
                r._last_kp = self._kp_last[i].copy()
        return r

    def results(self, rows: Any) -> list[Trajectory]:
        """:meth:`Rollout.result` of the rows ``rows`` (each holding a rollout), their metrics
        finished in one parallel call (a rollout that found no start, or whose band centre is its
        equilibrium, by its own :meth:`Rollout.result`)."""
        rows = self._rows(rows)
        out: list = [None] * rows.size
        fast: list[int] = []
        status = K.acc_status(self._states.acc)  # (every row's, read once)
        for j, i in enumerate(rows.tolist()):
            r = self.rollout(i)
            if r is None:
                raise ValueError(f"row {i} holds no rollout")
            if status[i] == STATUS_NO_HOLD or (r._s.equilibrium_band and r._last_kp is not None):
                out[j] = r.result()
            else:
                fast.append(j)
        if fast:
            sel = rows[fast]
            metrics = np.zeros((len(fast), K.N_METRICS))
            A = np.array([self._rollouts[i]._s.A for i in sel.tolist()], float)
            st = self._states
            K.finalize_rows(sel, st.acc, st.Lh, st.Ch, self.k, self.dt, A, SETTLING_BAND, np.full((len(fast), 6), np.nan), metrics)
            for m, j in enumerate(fast):
                out[j] = trajectory_of(None, metrics, m, self._rollouts[int(rows[j])]._s, False)
        return out

    # ------------------------------------------------------------------ where they stand (arrays over rows)
    @property
    def status(self) -> np.ndarray:
        return K.acc_status(self._states.acc)

    @property
    def failed(self) -> np.ndarray:
        return self.progress()[0]

    @property
    def done(self) -> np.ndarray:
        return self.progress()[1]

    @property
    def t(self) -> np.ndarray:
        return self.progress()[2]

    @property
    def iae(self) -> np.ndarray:
        return K.acc_iae(self._states.acc)

    @property
    def cost_so_far(self) -> np.ndarray:
        if self._running_cost is None:
            raise ValueError("cost_so_far needs running_cost= (a stewart_env.cost.RunningCost) at construction")
        return self._running_cost(K.acc_iae(self._states.acc))

    def progress(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(failed, done, t, iae)`` of every row in one compiled call (new arrays; the one
        definition that :attr:`failed`, :attr:`done` and :attr:`t` read)."""
        return K.batch_progress(self._states.acc, self.started, self.k, self.n_steps, self.dt)

    @property
    def legs(self) -> Legs:
        """Every row's legs at its last evaluated state ((N, 6) arrays)."""
        return self._legs

    # ------------------------------------------------------------------ running them
    def advance(self, k: int, kp: np.ndarray, kd: np.ndarray, rows: np.ndarray | None = None) -> np.ndarray:
        """Run ``k`` steps (fewer at the horizon) on the loaded rows ``rows`` (default all) that are
        not done, with gains ``kp[n]``, ``kd[n]`` (N, 6; checked by the caller: finite, >= 0).
        Returns the rows that ran."""
        rows = self._rows(rows)
        live, ok = _block.advance_batch(self._bk, rows, int(k), kp, kd)
        if not ok:
            raise ValueError(f"rows {rows[~self._loaded[rows]].tolist()} hold no rollout (load one first)")
        return live

    def step_actions(self, actions: np.ndarray, k: int, out: np.ndarray, rows: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`Rollout.step_action` for the rows ``rows`` (default all) in one compiled call:
        each row's action ``actions[n]`` (``actions`` (N, 12), float32 or float64) mapped into the
        gains of ``gain_box`` (clipped to [-1, 1]; then :attr:`gains`), ``k`` steps on those rows
        that are not done (:meth:`advance`) and their :meth:`observation` into ``out[n, :13]``.
        Returns ``(live, flags)``: the rows that ran, and per row 0, 1 when its action was clipped,
        or 2 when a component is not finite; with any 2 nothing was run (``live`` is empty). Rows
        not in ``rows`` keep their flags and gains of before. ``flags`` and :attr:`gains` are the
        batch's own arrays, written again by the next call: copy what is kept."""
        N = self.n
        if self._box_terms is None or self._obs_spec is None:
            raise ValueError("step_actions needs gain_box= and observe= at construction")
        if not (isinstance(actions, np.ndarray) and actions.shape == (N, 12) and actions.dtype.char in "fd"):
            raise ValueError(f"actions must be a float32 or float64 array of shape ({N}, 12), got {getattr(actions, 'shape', type(actions))}")
        if not (isinstance(out, np.ndarray) and out.ndim == 2 and out.shape[0] == N and out.shape[1] >= 13 and out.dtype.char in "fd"):
            raise ValueError(f"out must be a float array of shape ({N}, >= 13), got {getattr(out, 'shape', type(out))}")
        rows = self._rows(rows)
        if actions.dtype != np.float64 or not actions.flags.c_contiguous:  # widened exactly, as the mapping did
            actions = np.ascontiguousarray(actions, dtype=np.float64)  # one compiled variant of the kernels
        live, status = _block.step_batch(self._bk, rows, actions, int(k), out)
        if status == 1:
            raise ValueError(f"rows {rows[~self._loaded[rows]].tolist()} hold no rollout (load one first)")
        return live, self._flags

    @property
    def kernel_runs(self) -> dict[str, int]:
        """How the intervals so far ran: ``{"blocks": n, "scalar": m}``, the calls that advanced
        their rows in SIMD blocks (at least a block's width of rows) and those that ran a rollout
        per thread."""
        runs = self._runs
        return {"blocks": int(runs[0]), "scalar": int(runs[1])}

    @property
    def gains(self) -> tuple[np.ndarray, np.ndarray]:
        """``(kp, kd)`` (N, 6) that the last :meth:`step_actions` mapped its actions to (rows it stepped)."""
        return self._kp, self._kd

    def _rows(self, rows: Any) -> np.ndarray:
        if rows is None:
            return self.all_rows
        r = np.asarray(rows, np.int64)
        if r.ndim != 1 or (r.size and (r.min() < 0 or r.max() >= self.n)):
            raise ValueError(f"rows must be a 1-d array of row indices in [0, {self.n}), got {np.asarray(rows).tolist()}")
        return r

    def observation(self, out: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """:meth:`Rollout.observation` of rows ``rows`` (started) into ``out[n, :13]``."""
        if self._obs_spec is None:
            raise ValueError("observation needs observe= (an ObsSpec) at construction")
        K._observe_many(np.asarray(rows, np.int64), self._legs.L, self._legs.dL, self.k, self._ref, self.dt, self._obs_spec, out)
        return out
