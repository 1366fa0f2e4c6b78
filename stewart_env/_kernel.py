"""The compiled closed-loop rollout: RK4 over :func:`stewart_env._fast.closed_loop_rhs`, with the
step metrics accumulated on the way, for one rollout or a batch in parallel threads.

The kernels take named records (plain ``NamedTuple`` s of arrays and scalars, which numba passes
as structs): the machine (:class:`~stewart_env.model.KernelParams`), the mission's
:class:`Reference`, the timing :class:`Plan`, the actuator (:class:`~stewart_env._fast.ActuatorParams`,
or ``None`` for an ideal one: a compile-time specialisation), the sensor :class:`Noise`, the
rollout's :class:`State`, the :class:`~stewart_env._fast.Legs` of its last evaluated state and its
:class:`Recording`. A batch passes the same records with a leading rollout axis on the fields that
differ per rollout (row ``n``, or row 0 where one row is shared); ``_row`` picks a rollout's.

The running metrics of a rollout are a float vector whose slots (``_A_*``), and those of a
finished rollout's metrics vector (``_M_*``), are private to this module: the simulator reads them
through :func:`acc_status`, :func:`acc_time`, :func:`acc_iae`, :func:`metrics_dict` and
:func:`metrics_failure`.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np
from numba import njit, prange, types
from numba.experimental import structref
from numba.extending import overload

from ._fast import OK, ActuatorParams, KernelParams, Legs, closed_loop_rhs, new_scratch
from .cost import SETTLED_BEFORE
from .gains import _map_action

STATUS_OK, STATUS_SINGULAR, STATUS_STROKE, STATUS_DIVERGED, STATUS_NO_HOLD = 0, 1, 2, 3, 4


class Reference(NamedTuple):
    """A mission as the kernel takes it: leg lengths ``L``, rates ``dL`` and poses ``pose`` at
    every half step ((2 n + 1, 6); one row when ``const``), the step size ``A`` that normalises the
    leg errors and the normalised step direction ``dnorm`` (6,; zeros for tracking)."""

    L: np.ndarray
    dL: np.ndarray
    pose: np.ndarray
    const: bool
    A: float
    dnorm: np.ndarray


class Plan(NamedTuple):
    """How a rollout is stepped: step ``dt``; ``n_steps`` steps; a sample recorded every
    ``sample_every`` steps; a sampled controller every ``hold_every`` steps (0: continuous); the
    first ``n_fine`` steps split into ``n_sub`` sub-steps; a sensor ``delay`` in steps; whether to
    ``record``; the settling ``band`` (a fraction of ``A``)."""

    dt: float
    n_steps: int
    sample_every: int
    hold_every: int
    n_fine: int
    n_sub: int
    delay: int
    record: bool
    band: float


class Noise(NamedTuple):
    """Sensor noise per controller sample, ``L`` and ``dL`` of shape (S, 6) (S = 0: none)."""

    L: np.ndarray
    dL: np.ndarray


class State(NamedTuple):
    """What carries a rollout between intervals: the state ``x`` ([q, qd] or [q, qd, F], length
    18), the running metrics ``acc``, the held command ``Fhold``, and per coarse step the leg
    lengths ``Lh``, rates ``dLh`` and cumulative normalised IAE ``Ch``."""

    x: np.ndarray
    acc: np.ndarray
    Fhold: np.ndarray
    Lh: np.ndarray
    dLh: np.ndarray
    Ch: np.ndarray


class Recording(NamedTuple):
    """The recorded samples: state ``x`` (n, 12), legs ``L``, ``dL``, applied and commanded forces
    ``F``, ``U``, the reference ``L_ref``, ``dL_ref`` and ``pose`` (n, 6 each)."""

    x: np.ndarray
    L: np.ndarray
    dL: np.ndarray
    F: np.ndarray
    U: np.ndarray
    L_ref: np.ndarray
    dL_ref: np.ndarray
    pose: np.ndarray


class ObsSpec(NamedTuple):
    """The gain-schedule observation's scales: leg errors over ``scale``, rate errors times
    ``rate_time / scale``, both clipped to ``+-clip``; the elapsed time over ``t_end``."""

    scale: float
    rate_time: float
    clip: float
    t_end: float


@structref.register
class _RolloutKernelType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class RolloutKernel(structref.StructRefProxy):
    """One rollout's kernel data in one object (a numba ``structref``), so that an interval costs
    one short call: its :class:`State`, :class:`~stewart_env._fast.Legs`, feed-forward ``Fff``,
    :class:`Reference`, machine, :class:`Plan`, actuator, :class:`Noise`, :class:`Recording`, and
    for the gain-schedule step the gain map ``c0``, ``span`` and the :class:`ObsSpec` ``spec``."""


_RK_FIELDS = ("state", "legs", "Fff", "ref", "machine", "plan", "act", "noise", "rec", "c0", "span", "spec")
structref.define_proxy(RolloutKernel, _RolloutKernelType, list(_RK_FIELDS))


@structref.register
class _BatchKernelType(types.StructRef):
    def preprocess_fields(self, fields):
        return tuple((name, types.unliteral(typ)) for name, typ in fields)


class BatchKernel(structref.StructRefProxy):
    """A :class:`~stewart_env.simulator.RolloutBatch`'s kernel data in one object (a numba
    ``structref``), so that an interval of every row is one short call (a call's arguments are
    checked and unpacked one array at a time: the batch's three dozen arrays cost 20 us a call):
    the rows' :class:`State` s, :class:`~stewart_env._fast.Legs`, coarse steps ``k``, interval ends
    ``K1``, continuation and start flags, the loaded rows, the last gains ``kp_last``, the
    feed-forward ``Fff``, the shared :class:`Reference`, the machines, the :class:`Plan`, the
    actuators (arrays), the :class:`Noise`; for the gain-schedule step the gains ``kp``, ``kd``
    the actions map to, their ``flags``, the gain map ``c0``, ``span`` and the :class:`ObsSpec`; and
    ``runs``, the count of intervals run in SIMD blocks (``runs[0]``) and a rollout per thread
    (``runs[1]``)."""


_BK_FIELDS = (
    "states", "legs", "k", "K1", "cont", "started", "loaded", "kp_last", "Fff", "ref", "machines", "plan", "acts", "noises",
    "kp", "kd", "flags", "c0", "span", "spec", "runs",
)  # fmt: skip
structref.define_proxy(BatchKernel, _BatchKernelType, list(_BK_FIELDS))


# indices of the running-metrics vector ``acc`` that carries a rollout between intervals
_A_T, _A_IAE, _A_SPREV, _A_MK, _A_OVER, _A_T10, _A_T90, _A_PEAK = 0, 1, 2, 3, 4, 5, 6, 7
_A_TMAX, _A_TSUM, _A_OMAX, _A_NEV, _A_NREC, _A_FLEG, _A_FVAL, _A_STATUS, _A_HPREV = 8, 9, 10, 11, 12, 13, 14, 15, 16
_A_PEAKALL = 17  # largest applied |F| over every RK4 stage
N_ACC = 18

# slots of a finished rollout's metrics vector (``_finalize`` writes them, ``metrics_dict`` names them)
_M_STATUS, _M_T, _M_IAE_TS, _M_TS, _M_IAE, _M_OVER, _M_T10, _M_T90, _M_MK, _M_PEAK = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
_M_TMAX, _M_TRMS, _M_OMAX, _M_NEV, _M_FLEG, _M_FVAL, _M_FINAL, _M_TS_C, _M_IAE_C, _M_PEAKALL = 10, 11, 12, 13, 14, 15, 16, 17, 18, 19
N_METRICS = 20


# ---------------------------------------------------------------------------- slots, read and set
def acc_status(acc: np.ndarray) -> np.ndarray | int:
    """The status of running metrics ``acc`` (one vector, or (N, N_ACC) rows: an int array)."""
    return acc[..., _A_STATUS].astype(np.int64) if acc.ndim > 1 else int(acc[_A_STATUS])


def acc_failed(acc: np.ndarray) -> bool:
    """Whether the rollout of running metrics ``acc`` (one vector) has ended in a failure."""
    return acc[_A_STATUS] != STATUS_OK


def acc_time(acc: np.ndarray):
    """The time of the last scored state (s)."""
    return acc[..., _A_T] if acc.ndim > 1 else float(acc[_A_T])


def acc_iae(acc: np.ndarray):
    """The normalised IAE accumulated so far."""
    return acc[..., _A_IAE] if acc.ndim > 1 else float(acc[_A_IAE])


def set_status(acc: np.ndarray, status: int, rows: Any = None) -> None:
    """Set the status of running metrics ``acc`` (one vector, or (N, N_ACC) rows: all, or ``rows``)."""
    if rows is None:
        acc[..., _A_STATUS] = status
    else:
        acc[rows, _A_STATUS] = status


def mark_no_hold(metrics: np.ndarray, rows) -> None:
    """Metrics rows ``rows`` of a rollout that had no rest equilibrium to start from."""
    metrics[rows, _M_STATUS] = STATUS_NO_HOLD
    metrics[rows, _M_T] = 0.0


def metrics_time(m: np.ndarray) -> float:
    """The time of the last valid state of a finished rollout's metrics vector (s)."""
    return float(m[_M_T])


@njit(cache=True)
def new_accumulator() -> np.ndarray:
    """The running metrics of a rollout that has not started."""
    acc = np.zeros(N_ACC)
    acc[_A_T10] = acc[_A_T90] = -1.0
    acc[_A_FLEG] = -1.0
    return acc


# ---------------------------------------------------------------------------- one rollout's rows of a batch
def _row(rec, n):
    pass


@overload(_row)
def _row_impl(rec, n):
    """Rollout ``n``'s record of a batch's record: row ``n`` of each per-rollout field (row 0
    where one row is shared); ``None`` stays ``None`` (the ideal actuator)."""
    if isinstance(rec, types.NoneType):
        return lambda rec, n: None
    if isinstance(rec, types.NamedUniTuple) or isinstance(rec, types.NamedTuple):
        cls = rec.instance_class
        if cls is ActuatorParams:
            return lambda rec, n: ActuatorParams(rec.flim[n * np.int64(rec.flim.shape[0] > 1)], rec.tau[n * np.int64(rec.tau.shape[0] > 1)])
        if cls is KernelParams:
            return lambda rec, n: KernelParams(
                rec.B, rec.P, rec.legp[n * np.int64(rec.legp.shape[0] > 1)], rec.mp[n * np.int64(rec.mp.shape[0] > 1)],
                rec.Ip[n * np.int64(rec.Ip.shape[0] > 1)], rec.g, rec.lo, rec.hi,
            )  # fmt: skip
        if cls is Noise:
            return lambda rec, n: Noise(rec.L[n * np.int64(rec.L.shape[0] > 1)], rec.dL[n * np.int64(rec.dL.shape[0] > 1)])
        if cls is State:
            return lambda rec, n: State(rec.x[n], rec.acc[n], rec.Fhold[n], rec.Lh[n], rec.dLh[n], rec.Ch[n])
        if cls is Legs:
            return lambda rec, n: Legs(rec.L[n], rec.dL[n], rec.F[n], rec.U[n])
        if cls is Recording:
            return lambda rec, n: Recording(rec.x[n], rec.L[n], rec.dL[n], rec.F[n], rec.U[n], rec.L_ref[n], rec.dL_ref[n], rec.pose[n])
    if isinstance(rec, types.Array):
        return lambda rec, n: rec[n * np.int64(rec.shape[0] > 1)]
    return None


@njit(cache=True, inline="always")
def _ref_index(const: bool, j: int) -> int:
    return 0 if const else j


# ---------------------------------------------------------------------------- the rollout
@njit(cache=True)
def _advance(state, legs, k_start, k_stop, continuation, kp, kd, Fff, ref, machine, plan, act, noise, rec):
    """Advance a closed-loop RK4 rollout from coarse step ``k_start`` to ``k_stop``, in place.

    ``state`` (:class:`State`) carries the rollout between calls, so a rollout split into
    intervals gives exactly the numbers of a single call; with ``continuation`` the state at
    ``k_start`` was already scored by the previous call. On return ``legs`` holds the legs,
    applied and commanded forces of the last evaluated state. ``Fff`` is the feed-forward force at
    every half step (rows as ``ref.L``). The first ``plan.n_fine`` steps are split into
    ``plan.n_sub`` sub-steps (constant references only): the fast transient after a step
    discontinuity is resolved, and the rest runs at ``dt``.

    With a sampled controller (``plan.hold_every > 0``) the command is computed every
    ``hold_every`` steps from the legs measured ``plan.delay`` steps earlier plus the noise rows
    ``noise.L[s]``, ``noise.dL[s]`` of sample ``s``, and held in between.
    """
    x, acc, Fhold, Lh, dLh, Ch = state.x, state.acc, state.Fhold, state.Lh, state.dLh, state.Ch
    L, dL, F, U = legs.L, legs.dL, legs.F, legs.U
    refL, refdL, refpose, const, A, dnorm = ref.L, ref.dL, ref.pose, ref.const, ref.A, ref.dnorm
    dt, sample_every, hold_every, n_fine, n_sub, delay, record = plan.dt, plan.sample_every, plan.hold_every, plan.n_fine, plan.n_sub, plan.delay, plan.record
    noiseL, noisedL = noise.L, noise.dL
    lo, hi = machine.lo, machine.hi
    status = int(acc[_A_STATUS])
    if status != STATUS_OK:
        return
    nx = 12 if act is None else (18 if act.tau > 0.0 else 12)  # act None: the ideal actuator, nx a constant
    xs = np.empty(18)
    k1 = np.empty(18)
    k2 = np.empty(18)
    k3 = np.empty(18)
    k4 = np.empty(18)
    scratch = new_scratch(machine)
    stage = Legs(np.empty(6), np.empty(6), np.empty(6), np.empty(6))
    Fx = stage.F
    t_last = acc[_A_T]
    iae = acc[_A_IAE]
    S_prev = acc[_A_SPREV]
    mk = acc[_A_MK]
    overshoot = acc[_A_OVER]
    t10 = acc[_A_T10]
    t90 = acc[_A_T90]
    peak = acc[_A_PEAK]
    peak_all = acc[_A_PEAKALL]
    tmax = acc[_A_TMAX]
    tsum = acc[_A_TSUM]
    omax = acc[_A_OMAX]
    nev = int(acc[_A_NEV])
    n_rec = int(acc[_A_NREC])
    fail_leg = int(acc[_A_FLEG])
    fail_val = acc[_A_FVAL]
    hprev = acc[_A_HPREV]
    use_hold = hold_every > 0
    sensing = use_hold and (delay > 0 or noiseL.shape[0] > 0)
    k = k_start
    t = k * dt
    sub = 0
    n_inner = n_sub if k < n_fine else 1
    hstep = dt / n_inner
    skip = continuation
    while True:
        # ---- evaluate the state at time t (k coarse steps plus sub sub-steps)
        j0 = _ref_index(const, 2 * k)
        at_coarse = sub == 0
        if use_hold and at_coarse and k % hold_every == 0:
            # a controller sample: the command from the (measured) legs, held until the next one
            # (use_hold is True here: the calls pass it, or its negation, and never a literal
            # True or False, since numba compiles a callee once more for each literal argument)
            if sensing:
                jm = max(k - delay, 0)  # before t = 0 the machine was at rest at its start
                # the legs now, when they are what is measured (a delayed sample reads the history;
                # the call with the held command below writes all that this one would)
                st = closed_loop_rhs(x, refL, refdL, Fff, j0, kp, kd, Fhold, not use_hold, machine, act, scratch, k1, legs) if jm == k else OK
                s_i = k // hold_every
                for i in range(6):
                    Lm = L[i] if jm == k else Lh[jm, i]
                    dLm = dL[i] if jm == k else dLh[jm, i]
                    if noiseL.shape[0] > 0:
                        Lm += noiseL[s_i, i]
                        dLm += noisedL[s_i, i]
                    Fhold[i] = kp[i] * (refL[j0, i] - Lm) + kd[i] * (refdL[j0, i] - dLm) + Fff[j0, i]
                st |= closed_loop_rhs(x, refL, refdL, Fff, j0, kp, kd, Fhold, use_hold, machine, act, scratch, k1, legs)
            else:
                st = closed_loop_rhs(x, refL, refdL, Fff, j0, kp, kd, Fhold, not use_hold, machine, act, scratch, k1, legs)
                for i in range(6):
                    Fhold[i] = U[i]
        else:
            st = closed_loop_rhs(x, refL, refdL, Fff, j0, kp, kd, Fhold, use_hold, machine, act, scratch, k1, legs)
        if st != OK:
            status = STATUS_SINGULAR
            break
        for i in range(6):
            if abs(F[i]) > peak_all:
                peak_all = abs(F[i])
        for i in range(6):
            if not (L[i] >= lo and L[i] <= hi):
                status = STATUS_STROKE
                fail_leg = i
                fail_val = L[i]
                break
        if status != STATUS_OK:
            break
        if skip:  # scored at the end of the previous interval
            skip = False
        else:
            t_last = t
            S = 0.0
            mk = 0.0
            ymin = 1e300
            for i in range(6):
                e = (refL[j0, i] - L[i]) / A
                ae = abs(e)
                S += ae
                if ae > mk:
                    mk = ae
                if dnorm[i] != 0.0:
                    y = 1.0 - e / dnorm[i]
                    if y - 1.0 > overshoot:
                        overshoot = y - 1.0
                    if y < ymin:
                        ymin = y
                if abs(F[i]) > peak:
                    peak = abs(F[i])
            if nev > 0:
                iae += 0.5 * hprev * (S + S_prev)
            if t10 < 0.0 and ymin >= 0.1:
                t10 = t
            if t90 < 0.0 and ymin >= 0.9:
                t90 = t
            pe = 0.0
            for c in range(3):
                pe += (refpose[j0, c] - x[c]) ** 2
            oe = max(abs(refpose[j0, 3] - x[3]), abs(refpose[j0, 4] - x[4]), abs(refpose[j0, 5] - x[5]))
            if pe > tmax * tmax:
                tmax = math.sqrt(pe)
            omax = max(omax, oe)
            nev += 1
            S_prev = S
            if at_coarse:
                tsum += pe
                n_rec += 1
                for i in range(6):
                    Lh[k, i] = L[i]
                    dLh[k, i] = dL[i]
                Ch[k] = iae
                if record and k % sample_every == 0:
                    n = k // sample_every
                    for c in range(12):
                        rec.x[n, c] = x[c]
                    for i in range(6):
                        rec.L[n, i] = L[i]
                        rec.dL[n, i] = dL[i]
                        rec.F[n, i] = F[i]
                        rec.U[n, i] = U[i]
                        rec.L_ref[n, i] = refL[j0, i]
                        rec.dL_ref[n, i] = refdL[j0, i]
                        rec.pose[n, i] = refpose[j0, i]
        if k == k_stop and at_coarse:
            break
        # ---- one RK4 (sub-)step, the PD law and the actuator evaluated at every stage
        j1 = _ref_index(const, 2 * k + 1)
        j2 = _ref_index(const, 2 * k + 2)
        for c in range(nx):
            xs[c] = x[c] + 0.5 * hstep * k1[c]
        st = closed_loop_rhs(xs, refL, refdL, Fff, j1, kp, kd, Fhold, use_hold, machine, act, scratch, k2, stage)
        for i in range(6):
            if abs(Fx[i]) > peak_all:
                peak_all = abs(Fx[i])
        for c in range(nx):
            xs[c] = x[c] + 0.5 * hstep * k2[c]
        st |= closed_loop_rhs(xs, refL, refdL, Fff, j1, kp, kd, Fhold, use_hold, machine, act, scratch, k3, stage)
        for i in range(6):
            if abs(Fx[i]) > peak:
                peak = abs(Fx[i])
            if abs(Fx[i]) > peak_all:
                peak_all = abs(Fx[i])
        for c in range(nx):
            xs[c] = x[c] + hstep * k3[c]
        st |= closed_loop_rhs(xs, refL, refdL, Fff, j2, kp, kd, Fhold, use_hold, machine, act, scratch, k4, stage)
        for i in range(6):
            if abs(Fx[i]) > peak_all:
                peak_all = abs(Fx[i])
        if st != OK:
            status = STATUS_SINGULAR
            break
        bad = False
        for c in range(nx):
            x[c] += hstep / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c])
            if not np.isfinite(x[c]):
                bad = True
        if bad or abs(x[4]) > 1.4 or abs(x[3]) > 1.4:
            status = STATUS_DIVERGED
            break
        hprev = hstep
        sub += 1
        if sub >= n_inner:
            sub = 0
            k += 1
            n_inner = n_sub if k < n_fine else 1
            hstep = dt / n_inner
            t = k * dt
        else:
            t = k * dt + sub * hstep
    acc[_A_T] = t_last
    acc[_A_IAE] = iae
    acc[_A_SPREV] = S_prev
    acc[_A_MK] = mk
    acc[_A_OVER] = overshoot
    acc[_A_T10] = t10
    acc[_A_T90] = t90
    acc[_A_PEAK] = peak
    acc[_A_PEAKALL] = peak_all
    acc[_A_TMAX] = tmax
    acc[_A_TSUM] = tsum
    acc[_A_OMAX] = omax
    acc[_A_NEV] = nev
    acc[_A_NREC] = n_rec
    acc[_A_FLEG] = fail_leg
    acc[_A_FVAL] = fail_val
    acc[_A_STATUS] = status
    acc[_A_HPREV] = hprev


@njit(cache=True)
def no_recording() -> Recording:
    """A :class:`Recording` of one-row buffers, for rollouts that do not record."""
    z = np.zeros((1, 6))
    return Recording(np.zeros((1, 12)), z, z, z, z, z, z, z)


@njit(cache=True)
def _steps_reached(acc, k_stop, dt):
    """The coarse step a rollout reached: ``k_stop``, or for a failed one the step of its last
    scored state."""
    return k_stop if int(acc[_A_STATUS]) == STATUS_OK else int(np.rint(acc[_A_T] / dt))


@njit(cache=True)
def observe_rows(refL, refdL, j, L, dL, n, tfrac, spec, obs, m):
    """The gain-schedule observation's first 13 entries, into ``obs[m, :13]``: leg errors
    ``(Lr - L) / scale`` and rate errors ``(dLr - dL) rate_time / scale``, clipped to ``+-clip``
    (:class:`ObsSpec`), of the reference row ``j`` of ``refL``, ``refdL`` and the legs' row ``n``
    of ``L``, ``dL``; and the elapsed fraction ``tfrac`` of the horizon. The one definition of that
    observation (rows and indices, not row views: a batch observes every row without a reference
    count per view)."""
    for i in range(6):
        obs[m, i] = min(max((refL[j, i] - L[n, i]) / spec.scale, -spec.clip), spec.clip)
        obs[m, 6 + i] = min(max((refdL[j, i] - dL[n, i]) * spec.rate_time / spec.scale, -spec.clip), spec.clip)
    obs[m, 12] = tfrac


@njit(cache=True)
def observe_legs(Lr, dLr, L, dL, tfrac, spec, obs):
    """:func:`observe_rows` of one reference ``Lr``, ``dLr`` and legs ``L``, ``dL`` (each (6,))
    into ``obs[:13]``."""
    observe_rows(Lr[None], dLr[None], 0, L[None], dL[None], 0, tfrac, spec, obs[None], 0)


@njit(cache=True, inline="always")
def _elapsed(k, dt, spec):
    """The observation's elapsed fraction of the horizon at coarse step ``k``."""
    return min(1.0, k * dt / spec.t_end)


@njit(cache=True)
def _observe(L, dL, k, ref, dt, spec, obs):
    """:func:`observe_legs` at coarse step ``k`` of a rollout."""
    observe_rows(ref.L, ref.dL, _ref_index(ref.const, 2 * k), L[None], dL[None], 0, _elapsed(k, dt, spec), spec, obs[None], 0)


@njit(cache=True)
def _advance_observe(action, c0, span, kp, kd, k_start, k_stop, continuation, state, legs, Fff, ref, machine, plan, act, noise):
    """A gain-schedule step in one call: the 12 actions mapped into ``kp``, ``kd``
    (:func:`stewart_env.gains._map_action`: checked, clipped, log scale) and :func:`_advance` to
    ``k_stop`` (not recording). Returns ``(k, flags)``: the coarse step reached and the action's
    flags (2: not finite, and nothing was done)."""
    flags = _map_action(action, c0, span, kp, kd)
    if flags == 2:
        return k_start, flags
    _advance(state, legs, k_start, k_stop, continuation, kp, kd, Fff, ref, machine, plan, act, noise, no_recording())
    return _steps_reached(state.acc, k_stop, plan.dt), flags


@njit(cache=True)
def advance_rollout(rk, k_start, k_stop, continuation, kp, kd):
    """:func:`_advance` on a :class:`RolloutKernel`; returns the coarse step reached."""
    _advance(rk.state, rk.legs, k_start, k_stop, continuation, kp, kd, rk.Fff, rk.ref, rk.machine, rk.plan, rk.act, rk.noise, rk.rec)
    return _steps_reached(rk.state.acc, k_stop, rk.plan.dt)


@njit(cache=True)
def step_rollout(rk, action, kp, kd, k_start, k_stop, continuation, obs):
    """:func:`_advance_observe` on a :class:`RolloutKernel`, then (unless the action was not
    finite) the observation after the interval into ``obs[:13]`` when ``obs`` has room for it.
    Returns ``(k, flags)``."""
    k, flags = _advance_observe(
        action, rk.c0, rk.span, kp, kd, k_start, k_stop, continuation, rk.state, rk.legs, rk.Fff, rk.ref, rk.machine, rk.plan, rk.act, rk.noise,
    )  # fmt: skip
    if flags != 2 and obs.shape[0] >= 13:
        _observe(rk.legs.L, rk.legs.dL, k, rk.ref, rk.plan.dt, rk.spec, obs)
    return k, flags


@njit(cache=True)
def exit_step(Lh, n_steps, A, band, centre):
    """``(k, frac)``: the legs' last exit from the band of +-band*A around ``centre`` (one value
    per column of ``Lh``, rows the coarse steps 0..n_steps), between steps ``k`` and ``k + 1`` at
    the fraction ``frac`` (linear interpolation); ``k = n_steps``: still outside at the horizon;
    ``k = -1``: never outside. The one settling-time definition (the paper's 2 % criterion,
    eq. 16): the kernel's metrics and ``stewart-tune``'s per-leg report both use it."""
    d_next = 0.0
    for kk in range(n_steps, -1, -1):
        d = 0.0
        for i in range(Lh.shape[1]):
            d = max(d, abs(Lh[kk, i] - centre[i]) / A)
        if d > band:
            if kk == n_steps:
                return n_steps, 0.0
            return kk, (d - band) / (d - d_next)
        d_next = d
    return -1, 0.0


@njit(cache=True)
def _last_exit(Lh, Ch, n_steps, dt, A, band, centre):
    """``(ts, iae_ts)``: the settling time (:func:`exit_step`) and the IAE accumulated up to it."""
    kk, frac = exit_step(Lh, n_steps, A, band, centre)
    if kk < 0:
        return 0.0, 0.0
    if kk == n_steps:
        return n_steps * dt, Ch[n_steps]  # still outside the band at the horizon
    return (kk + frac) * dt, Ch[kk] + frac * (Ch[kk + 1] - Ch[kk])


@njit(cache=True)
def _finalize(acc, Lh, Ch, n_steps, dt, A, band, centre, metrics):
    """Metrics vector of a finished rollout (slots ``_M_*``). The settling time is the last exit
    from the band of +-band*A around the final leg lengths (and the IAE is integrated up to it);
    where ``centre`` is finite, a second settling time is measured around those leg lengths."""
    status = int(acc[_A_STATUS])
    ts = -1.0
    iae_ts = 0.0
    tc = -1.0
    iae_c = 0.0
    if status == STATUS_OK:
        ts, iae_ts = _last_exit(Lh, Ch, n_steps, dt, A, band, Lh[n_steps])
        if np.isfinite(centre[0]):
            tc, iae_c = _last_exit(Lh, Ch, n_steps, dt, A, band, centre)
    metrics[_M_STATUS] = status
    metrics[_M_T] = acc[_A_T]
    metrics[_M_IAE_TS] = iae_ts
    metrics[_M_TS] = ts
    metrics[_M_IAE] = acc[_A_IAE]
    metrics[_M_OVER] = acc[_A_OVER]
    metrics[_M_T10] = acc[_A_T10]
    metrics[_M_T90] = acc[_A_T90]
    metrics[_M_MK] = acc[_A_MK]
    metrics[_M_PEAK] = acc[_A_PEAK]
    metrics[_M_TMAX] = acc[_A_TMAX]
    metrics[_M_TRMS] = math.sqrt(acc[_A_TSUM] / max(acc[_A_NREC], 1.0))
    metrics[_M_OMAX] = acc[_A_OMAX]
    metrics[_M_NEV] = acc[_A_NEV]
    metrics[_M_FLEG] = acc[_A_FLEG]
    metrics[_M_FVAL] = acc[_A_FVAL]
    metrics[_M_FINAL] = acc[_A_SPREV]
    metrics[_M_TS_C] = tc
    metrics[_M_IAE_C] = iae_c
    metrics[_M_PEAKALL] = acc[_A_PEAKALL]


@njit(cache=True)
def batch_progress(acc, started, k, n_steps, dt):
    """Where every row of a batch stands, in one call: ``(failed, done, t, iae)`` (N,) — the
    arrays that :attr:`~stewart_env.simulator.RolloutBatch.failed`, ``done``, ``t`` and ``iae``
    give one at a time, with the same numbers."""
    N = k.shape[0]
    failed = np.empty(N, np.bool_)
    done = np.empty(N, np.bool_)
    t = np.empty(N)
    iae = np.empty(N)
    for n in range(N):
        failed[n] = np.int64(acc[n, _A_STATUS]) != STATUS_OK
        done[n] = failed[n] or (started[n] and k[n] >= n_steps)
        t[n] = k[n] * dt
        iae[n] = acc[n, _A_IAE]
    return failed, done, t, iae


@njit(cache=True, parallel=True)
def finalize_rows(rows, acc, Lh, Ch, k, dt, A, band, centres, metrics):
    """:func:`_finalize` of the batch rows ``rows`` (row ``n`` at its step ``k[n]``, step size
    ``A[j]`` and band centre ``centres[j]``) into ``metrics[j]``, in parallel."""
    for j in prange(rows.shape[0]):
        n = rows[j]
        _finalize(acc[n], Lh[n], Ch[n], k[n], dt, A[j], band, centres[j], metrics[j])


@njit(cache=True, parallel=True)
def _rollout_batch(x0, FffN, kp, kd, ref, machines, plan, acts, noises, centres, recs, metrics):
    """Whole rollouts, one per row of ``kp``, ``kd`` (N, 6), in parallel: rollout ``n`` starts at
    row ``n`` of ``x0`` and uses row ``n`` of the feed-forward ``FffN`` (R, n_ref, 6), the batch
    records ``machines``, ``acts`` and ``noises``, and the band centres ``centres`` (row 0 where
    one row is shared); it records into row ``n`` of ``recs`` (when ``plan.record``) and writes its
    metrics vector into ``metrics[n]``."""
    n_steps = plan.n_steps
    for n in prange(kp.shape[0]):
        x = _row(x0, n).copy()
        state = State(x, new_accumulator(), np.zeros(6), np.empty((n_steps + 1, 6)), np.empty((n_steps + 1, 6)), np.empty(n_steps + 1))
        legs = Legs(np.empty(6), np.empty(6), np.empty(6), np.empty(6))
        rec = _row(recs, n * np.int64(plan.record))
        # (np.int64(0), np.bool_(False): not literals, which would compile _advance once more)
        _advance(state, legs, np.int64(0), n_steps, np.bool_(False), kp[n], kd[n], _row(FffN, n), ref, _row(machines, n), plan, _row(acts, n), _row(noises, n), rec)
        _finalize(state.acc, state.Lh, state.Ch, n_steps, plan.dt, ref.A, plan.band, _row(centres, n), metrics[n])


@njit(cache=True, parallel=True)
def _advance_many(active, states, legs, K0, K1, CONT, KP, KD, FffN, ref, machines, plan, acts, noises):
    """:func:`_advance` for the rollouts ``active`` of a batch at once (one interval each, from
    ``K0[n]`` to ``K1[n]``, not recording), in parallel; row ``n`` of ``states``, ``legs`` and the
    other batch records is rollout ``n``. The same arithmetic as one rollout per row."""
    for j in prange(active.shape[0]):
        n = active[j]
        _advance(
            _row(states, n), _row(legs, n), K0[n], K1[n], CONT[n], KP[n], KD[n], _row(FffN, n), ref, _row(machines, n), plan,
            _row(acts, n), _row(noises, n), no_recording(),
        )  # fmt: skip


@njit(cache=True)
def prepare_interval(rows, loaded, acc, started, k, n_steps, steps, K1):
    """Before a batch interval of ``steps`` steps: ``K1[n] = min(k[n] + steps, n_steps)`` for every
    row, and the rows of ``rows`` that run (loaded, not failed, not started at the horizon).
    Returns ``(live, ok)``; ``ok`` is False when a row of ``rows`` holds no rollout."""
    for n in range(k.shape[0]):
        K1[n] = min(k[n] + steps, n_steps)
    live = np.empty(rows.shape[0], np.int64)
    m = 0
    for j in range(rows.shape[0]):
        n = rows[j]
        if not loaded[n]:
            return live[:0], False
        if acc[n, _A_STATUS] == STATUS_OK and not (started[n] and k[n] >= n_steps):
            live[m] = n
            m += 1
    return live[:m], True


@njit(cache=True)
def finish_interval(live, acc, k, K1, cont, started, kp_last, kp, dt):
    """After a batch interval: each row of ``live`` stands at ``K1[n]`` (or, failed, at the step of
    its last scored state), continues from there and remembers its gains."""
    for j in range(live.shape[0]):
        n = live[j]
        k[n] = K1[n] if acc[n, _A_STATUS] == STATUS_OK else np.int64(np.rint(acc[n, _A_T] / dt))
        cont[n] = True
        started[n] = True
        for i in range(6):
            kp_last[n, i] = kp[n, i]


@njit(cache=True)
def _observe_many(rows, L, dL, K, ref, dt, spec, obs):
    """:func:`_observe` for rows ``rows`` of a batch (``L``, ``dL`` (N, 6), steps ``K`` (N,)) into ``obs[n, :13]``."""
    refL, refdL, const = ref.L, ref.dL, ref.const  # taken once (an attribute read costs a reference count)
    for m in range(rows.shape[0]):
        n = rows[m]
        observe_rows(refL, refdL, _ref_index(const, 2 * K[n]), L, dL, n, _elapsed(K[n], dt, spec), spec, obs, n)


# ---------------------------------------------------------------------------- metrics, named
_FAIL = {STATUS_SINGULAR: "singular", STATUS_STROKE: "stroke", STATUS_DIVERGED: "diverged"}


def metrics_dict(m: np.ndarray, A: float, t_end: float) -> dict[str, float]:
    """A finished rollout's metrics vector by name (``Trajectory.metrics``)."""
    m = m.tolist()  # Python floats, the same values (each read below is then a list index)
    ok = m[_M_STATUS] == STATUS_OK
    settled = ok and m[_M_TS] <= SETTLED_BEFORE * t_end
    has_c = ok and m[_M_TS_C] >= 0
    return {
        "t_end": float(m[_M_T]),
        "iae": float(m[_M_IAE_TS]),  # normalised sum_i int |e_i| / A dt up to the settling time
        "settling_time_raw": float(m[_M_TS]) if ok else math.nan,
        "iae_total": float(m[_M_IAE]),
        "settling_time": float(m[_M_TS]) if settled else math.nan,
        "settled": bool(settled),
        "overshoot": float(m[_M_OVER]),
        "rise_time": float(m[_M_T90] - m[_M_T10]) if m[_M_T10] >= 0 and m[_M_T90] >= 0 else math.nan,
        "steady_state_error": float(m[_M_MK] * A),  # m, max over legs at the last time
        "peak_force": float(m[_M_PEAK]),  # applied, at the coarse steps and the midpoint stage
        "peak_force_stages": float(m[_M_PEAKALL]),  # applied, over every RK4 stage
        "task_error_max": float(m[_M_TMAX]),
        "task_error_rms": float(m[_M_TRMS]),
        "orientation_error_max": float(m[_M_OMAX]),
        "step_size": float(A),
        "horizon": float(t_end),
        "final_error": float(m[_M_FINAL]),  # normalised sum_i |e_i(T)| / A at the last time
        "settling_time_equilibrium": float(m[_M_TS_C]) if has_c else math.nan,
        "iae_equilibrium": float(m[_M_IAE_C]) if has_c else math.nan,
    }


def metrics_failure(m: np.ndarray) -> str | None:
    """Why a finished rollout ended early (``Trajectory.failure``), or None."""
    s = int(m[_M_STATUS])
    if s == STATUS_OK:
        return None
    if s == STATUS_STROKE:
        return f"stroke: leg {int(m[_M_FLEG]) + 1} length {m[_M_FVAL]:.4f} m outside the stroke at t = {m[_M_T]:.4f} s"
    if s == STATUS_SINGULAR:
        return f"singular: the pose became singular after t = {m[_M_T]:.4f} s"
    if s == STATUS_NO_HOLD:
        return "no hold: the PD law has no rest equilibrium at the start pose with these gains (the sag leaves the workspace, or the holding force exceeds the actuator's limit)"
    return f"diverged: non-finite or runaway state after t = {m[_M_T]:.4f} s"
