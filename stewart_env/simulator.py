"""Closed-loop simulation of the joint-space PD controller (eq. 15) on the manipulator.

The integrator is the classical 4th-order Runge-Kutta method at a fixed step with the PD law
evaluated at every stage (a continuous controller); a zero-order hold at a control period is an
option. The right-hand side is the allocation-free kernel of :mod:`stewart_env._fast`, and the
whole rollout, including the step metrics, runs compiled. ``simulate_batch`` runs rollouts in
parallel threads and gives exactly the numbers of separate ``simulate`` calls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit, prange

from ._fast import OK, closed_loop_rhs
from .missions import Mission
from .model import StewartModel

__all__ = ["Trajectory", "ClosedLoopRollout", "simulate", "simulate_batch", "DEFAULT_DT", "SETTLING_BAND"]

#: Default integration step (s). With the start-up refinement below, RK4 at 1 ms keeps leg
#: lengths and platform position within 1e-7 m of a run at 1/8 of the step at the upper gain
#: bounds (tests/test_simulator.py); the stiffest closed-loop pole there (Kd = 1e5 N s/m) is
#: about 1300 1/s, so dt * lambda = 1.3 sits inside RK4's stability interval (2.78).
DEFAULT_DT = 1e-3
#: A step reference jumps at t = 0 and excites the fast damped pole; the first STARTUP_SPAN
#: seconds of a step mission run at dt / STARTUP_SUBSTEPS (that pole decays by e^-26 in 20 ms).
STARTUP_SPAN = 0.02
STARTUP_SUBSTEPS = 8
#: The 2 % settling criterion of the paper, as a fraction of the step size, around the final value.
SETTLING_BAND = 0.02
#: A response whose last exit from the band comes after this fraction of the horizon has not
#: shown that it settled: it is reported as unsettled (and the cost penalises it).
SETTLED_BEFORE = 0.8

STATUS_OK, STATUS_SINGULAR, STATUS_STROKE, STATUS_DIVERGED = 0, 1, 2, 3
_N_METRICS = 16


@njit(cache=True, inline="always")
def _ref_index(const: bool, j: int) -> int:
    return 0 if const else j


# indices of the running-metrics vector ``acc`` that carries a rollout between intervals
_A_T, _A_IAE, _A_SPREV, _A_MK, _A_OVER, _A_T10, _A_T90, _A_PEAK = 0, 1, 2, 3, 4, 5, 6, 7
_A_TMAX, _A_TSUM, _A_OMAX, _A_NEV, _A_NREC, _A_FLEG, _A_FVAL, _A_STATUS, _A_HPREV = 8, 9, 10, 11, 12, 13, 14, 15, 16
_N_ACC = 17


@njit(cache=True)
def new_accumulator() -> np.ndarray:
    """The running metrics of a rollout that has not started."""
    acc = np.zeros(_N_ACC)
    acc[_A_T10] = acc[_A_T90] = -1.0
    acc[_A_FLEG] = -1.0
    return acc


@njit(cache=True)
def _advance(
    x, acc, Fhold, Lh, Ch, k_start, k_stop, continuation,
    refL, refdL, refF, refpose, const, kp, kd, dt, sample_every, hold_every, n_fine, n_sub,
    B, P, legp, mp, Ip, g, lo, hi, A, dnorm, record,
    rec_x, rec_L, rec_dL, rec_F, rec_Lr, rec_dLr, rec_pose, L, dL, F,
):  # fmt: skip
    """Advance a closed-loop RK4 rollout from coarse step ``k_start`` to ``k_stop``, in place.

    ``x`` (state), ``acc`` (running metrics, indices ``_A_*``), ``Fhold`` and ``Lh`` / ``Ch``
    (leg lengths and cumulative normalised IAE per step) carry the rollout between calls, so a
    rollout split into intervals gives exactly the numbers of a single call; with
    ``continuation`` the state at ``k_start`` was already scored by the previous call. On return
    ``L``, ``dL``, ``F`` hold the legs and forces of the last evaluated state. The first
    ``n_fine`` steps are split into ``n_sub`` sub-steps (constant references only): the fast
    transient after a step discontinuity is resolved, and the rest runs at ``dt``.
    """
    status = int(acc[_A_STATUS])
    if status != STATUS_OK:
        return
    xs = np.empty(12)
    k1 = np.empty(12)
    k2 = np.empty(12)
    k3 = np.empty(12)
    k4 = np.empty(12)
    M = np.empty((6, 6))
    h = np.empty(6)
    work = np.empty((2, 3, 3))
    Lx = np.empty(6)
    dLx = np.empty(6)
    Fx = np.empty(6)
    t_last = acc[_A_T]
    iae = acc[_A_IAE]
    S_prev = acc[_A_SPREV]
    mk = acc[_A_MK]
    overshoot = acc[_A_OVER]
    t10 = acc[_A_T10]
    t90 = acc[_A_T90]
    peak = acc[_A_PEAK]
    tmax = acc[_A_TMAX]
    tsum = acc[_A_TSUM]
    omax = acc[_A_OMAX]
    nev = int(acc[_A_NEV])
    n_rec = int(acc[_A_NREC])
    fail_leg = int(acc[_A_FLEG])
    fail_val = acc[_A_FVAL]
    hprev = acc[_A_HPREV]
    use_hold = hold_every > 0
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
            st = closed_loop_rhs(x, refL[j0], refdL[j0], refF[j0], kp, kd, Fhold, False, B, P, legp, mp, Ip, g, M, h, work, k1, L, dL, F)
            for i in range(6):
                Fhold[i] = F[i]
        else:
            st = closed_loop_rhs(x, refL[j0], refdL[j0], refF[j0], kp, kd, Fhold, use_hold, B, P, legp, mp, Ip, g, M, h, work, k1, L, dL, F)
        if st != OK:
            status = STATUS_SINGULAR
            break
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
                Ch[k] = iae
                if record and k % sample_every == 0:
                    n = k // sample_every
                    for c in range(12):
                        rec_x[n, c] = x[c]
                    for i in range(6):
                        rec_L[n, i] = L[i]
                        rec_dL[n, i] = dL[i]
                        rec_F[n, i] = F[i]
                        rec_Lr[n, i] = refL[j0, i]
                        rec_dLr[n, i] = refdL[j0, i]
                        rec_pose[n, i] = refpose[j0, i]
        if k == k_stop and at_coarse:
            break
        # ---- one RK4 (sub-)step, the PD law evaluated at every stage
        j1 = _ref_index(const, 2 * k + 1)
        j2 = _ref_index(const, 2 * k + 2)
        for c in range(12):
            xs[c] = x[c] + 0.5 * hstep * k1[c]
        st = closed_loop_rhs(xs, refL[j1], refdL[j1], refF[j1], kp, kd, Fhold, use_hold, B, P, legp, mp, Ip, g, M, h, work, k2, Lx, dLx, Fx)
        for c in range(12):
            xs[c] = x[c] + 0.5 * hstep * k2[c]
        st |= closed_loop_rhs(xs, refL[j1], refdL[j1], refF[j1], kp, kd, Fhold, use_hold, B, P, legp, mp, Ip, g, M, h, work, k3, Lx, dLx, Fx)
        for i in range(6):
            if abs(Fx[i]) > peak:
                peak = abs(Fx[i])
        for c in range(12):
            xs[c] = x[c] + hstep * k3[c]
        st |= closed_loop_rhs(xs, refL[j2], refdL[j2], refF[j2], kp, kd, Fhold, use_hold, B, P, legp, mp, Ip, g, M, h, work, k4, Lx, dLx, Fx)
        if st != OK:
            status = STATUS_SINGULAR
            break
        bad = False
        for c in range(12):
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
def _finalize(acc, Lh, Ch, n_steps, dt, A, band, metrics):
    """Metrics vector of a finished rollout; the settling time is the last exit from the band of
    +-band*A around the final leg lengths, and the IAE is integrated up to it."""
    status = int(acc[_A_STATUS])
    ts = -1.0
    iae_ts = 0.0
    if status == STATUS_OK:
        d_next = 0.0
        ts = 0.0
        for kk in range(n_steps, -1, -1):
            d = 0.0
            for i in range(6):
                d = max(d, abs(Lh[kk, i] - Lh[n_steps, i]) / A)
            if d > band:
                frac = (d - band) / (d - d_next) if kk < n_steps else 0.0
                ts = (kk + frac) * dt
                iae_ts = Ch[kk] + frac * (Ch[min(kk + 1, n_steps)] - Ch[kk])
                break
            d_next = d
    metrics[0] = status
    metrics[1] = acc[_A_T]
    metrics[2] = iae_ts
    metrics[3] = ts
    metrics[4] = acc[_A_IAE]
    metrics[5] = acc[_A_OVER]
    metrics[6] = acc[_A_T10]
    metrics[7] = acc[_A_T90]
    metrics[8] = acc[_A_MK]
    metrics[9] = acc[_A_PEAK]
    metrics[10] = acc[_A_TMAX]
    metrics[11] = math.sqrt(acc[_A_TSUM] / max(acc[_A_NREC], 1.0))
    metrics[12] = acc[_A_OMAX]
    metrics[13] = acc[_A_NEV]
    metrics[14] = acc[_A_FLEG]
    metrics[15] = acc[_A_FVAL]


@njit(cache=True, parallel=True)
def _rollout_batch(
    x0, refL, refdL, refF, refpose, const, kp, kd, dt, n_steps, sample_every, hold_every, n_fine, n_sub,
    B, P, legp, mpN, Ip, g, lo, hi, A, dnorm, band, record,
    rec_x, rec_L, rec_dL, rec_F, rec_Lr, rec_dLr, rec_pose, metrics,
):  # fmt: skip
    """Rollout ``n`` uses gains ``kp[n]``, ``kd[n]``, platform mass ``mpN[n]`` and feed-forward
    ``refF[n]`` (or ``refF[0]`` when one is shared)."""
    for n in prange(kp.shape[0]):
        r = n * np.int64(record)
        rf = n * np.int64(refF.shape[0] > 1)
        x = x0.copy()
        acc = new_accumulator()
        Fhold = np.zeros(6)
        Lh = np.empty((n_steps + 1, 6))
        Ch = np.empty(n_steps + 1)
        L = np.empty(6)
        dL = np.empty(6)
        F = np.empty(6)
        _advance(
            x, acc, Fhold, Lh, Ch, 0, n_steps, False,
            refL, refdL, refF[rf], refpose, const, kp[n], kd[n], dt, sample_every, hold_every, n_fine, n_sub,
            B, P, legp, mpN[n], Ip, g, lo, hi, A, dnorm, record,
            rec_x[r], rec_L[r], rec_dL[r], rec_F[r], rec_Lr[r], rec_dLr[r], rec_pose[r], L, dL, F,
        )  # fmt: skip
        _finalize(acc, Lh, Ch, n_steps, dt, A, band, metrics[n])


@dataclass
class Trajectory:
    """A closed-loop rollout sampled every ``sample_dt``.

    Arrays (n samples): ``t``; ``q``, ``qd`` (pose and rate); ``L``, ``dL`` (legs), ``L_ref``,
    ``dL_ref`` (reference), ``F`` (actuator forces, N); ``pose_ref`` and ``task_error`` =
    ``pose_ref - q``. ``metrics`` holds the step and tracking measures; ``failure`` is None or why
    the rollout ended early (``t[-1]`` then is the last valid state).
    """

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    L: np.ndarray
    dL: np.ndarray
    L_ref: np.ndarray
    dL_ref: np.ndarray
    F: np.ndarray
    pose_ref: np.ndarray
    failure: str | None
    metrics: dict[str, float] = field(default_factory=dict)

    @property
    def task_error(self) -> np.ndarray:
        return self.pose_ref - self.q

    @property
    def leg_error(self) -> np.ndarray:
        return self.L_ref - self.L


def _gains(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value, float)
    if arr.ndim == 0:
        arr = np.full(6, float(arr))
    if arr.shape != (6,):
        raise ValueError(f"{name} must be a scalar or 6 gains, got shape {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"{name} must be finite and >= 0, got {arr.tolist()}")
    return arr


def _batch_gains(name: str, value: Any) -> np.ndarray:
    arr = np.asarray(value, float)
    if arr.ndim == 1:
        arr = np.repeat(arr[:, None], 6, axis=1)
    if arr.ndim != 2 or arr.shape[1] != 6:
        raise ValueError(f"{name} must have shape (N, 6) (or (N,) to broadcast), got {arr.shape}")
    if not np.all(np.isfinite(arr)) or np.any(arr < 0):
        bad = np.argwhere(~np.isfinite(arr) | (arr < 0))[0]
        raise ValueError(f"{name} must be finite and >= 0; {name}[{bad[0]}, {bad[1]}] = {arr[tuple(bad)]}")
    return np.ascontiguousarray(arr)


def _setup(model, mission, t_end, dt, sample_dt, gravity_compensation, start, control_period):
    if not isinstance(model, StewartModel):
        raise TypeError(f"model must be a StewartModel, got {type(model).__name__}")
    if not isinstance(mission, Mission):
        raise TypeError(f"mission must be a Mission (see stewart_env.missions), got {type(mission).__name__}")
    dt = DEFAULT_DT if dt is None else float(dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive time step (s), got {dt!r}")
    t_end = float(t_end)
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be a positive duration (s), got {t_end!r}")
    n_steps = int(round(t_end / dt))
    if abs(n_steps * dt - t_end) > 1e-9 * t_end or n_steps < 1:
        raise ValueError(f"t_end ({t_end}) must be a multiple of dt ({dt})")

    def multiple(name, value):
        if value is None:
            return 0
        m = float(value) / dt
        if not (math.isfinite(m) and m >= 1 - 1e-9 and abs(m - round(m)) < 1e-6):
            raise ValueError(f"{name} ({value!r}) must be a positive multiple of dt ({dt})")
        return int(round(m))

    sample_every = multiple("sample_dt", sample_dt) or 1
    hold_every = multiple("control_period", control_period)
    const = mission.constant
    times = np.zeros(1) if const else np.arange(2 * n_steps + 1) * (0.5 * dt)
    Lr, dLr, pose = mission.reference(model, times)
    q0 = mission.start_pose(model) if start is None else np.asarray(start, float)
    if q0.shape != (6,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"start must be a finite pose of shape (6,), got {start!r}")
    if not model.in_stroke(q0):
        raise ValueError(f"start pose {q0.tolist()} puts a leg outside the stroke {model.stroke}")
    x0 = np.concatenate([q0, np.zeros(6)])
    if const:
        A, d = mission.step_size(model)
        if A < 1e-12:
            A, dnorm = 1.0, np.zeros(6)
        else:
            dnorm = np.where(np.abs(d) >= 1e-3 * A, d / A, 0.0)
    else:
        A, dnorm = 1.0, np.zeros(6)
    return dict(
        x0=x0, Lr=np.ascontiguousarray(Lr), dLr=np.ascontiguousarray(dLr), gravity_compensation=bool(gravity_compensation),
        pose=np.ascontiguousarray(pose), const=const, dt=dt, n_steps=n_steps, sample_every=sample_every,
        hold_every=hold_every, A=float(A), dnorm=dnorm,
        n_fine=int(math.ceil(STARTUP_SPAN / dt - 1e-9)) if const and hold_every == 0 else 0, n_sub=STARTUP_SUBSTEPS,
    )  # fmt: skip


_FAIL = {STATUS_SINGULAR: "singular", STATUS_STROKE: "stroke", STATUS_DIVERGED: "diverged"}


def _metrics_dict(m: np.ndarray, A: float, t_end: float) -> dict[str, float]:
    settled = m[0] == STATUS_OK and m[3] <= SETTLED_BEFORE * t_end
    return {
        "t_end": float(m[1]),
        "iae": float(m[2]),  # normalised sum_i int |e_i| / A dt up to the settling time
        "settling_time_raw": float(m[3]) if m[0] == STATUS_OK else math.nan,
        "iae_total": float(m[4]),
        "settling_time": float(m[3]) if settled else math.nan,
        "settled": bool(settled),
        "overshoot": float(m[5]),
        "rise_time": float(m[7] - m[6]) if m[6] >= 0 and m[7] >= 0 else math.nan,
        "steady_state_error": float(m[8] * A),  # m, max over legs at the last time
        "peak_force": float(m[9]),
        "task_error_max": float(m[10]),
        "task_error_rms": float(m[11]),
        "orientation_error_max": float(m[12]),
        "step_size": float(A),
        "horizon": float(t_end),
    }


def _failure(m: np.ndarray) -> str | None:
    s = int(m[0])
    if s == STATUS_OK:
        return None
    if s == STATUS_STROKE:
        return f"stroke: leg {int(m[14]) + 1} length {m[15]:.4f} m outside the stroke at t = {m[1]:.4f} s"
    if s == STATUS_SINGULAR:
        return f"singular: the pose became singular after t = {m[1]:.4f} s"
    return f"diverged: non-finite or runaway state after t = {m[1]:.4f} s"


def _payloads(model: StewartModel, payload: Any, N: int) -> np.ndarray:
    if payload is None:
        return np.full(N, model.payload)
    arr = np.asarray(payload, float)
    if arr.ndim == 0:
        arr = np.full(N, float(arr))
    if arr.shape != (N,) or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise ValueError(f"payload must be None, a mass >= 0 or N = {N} masses >= 0 (kg), got {payload!r}")
    return arr


def _feedforward(model: StewartModel, setup: dict, payloads: np.ndarray) -> np.ndarray:
    """Gravity-compensation forces of the reference poses, (1 or N, n_ref, 6)."""
    pose = setup["pose"]
    if not setup["gravity_compensation"]:
        return np.zeros((1,) + pose.shape)
    uniq, inv = np.unique(payloads, return_inverse=True)
    per = [model.replace(payload=float(p)).static_forces(pose) for p in uniq]
    if len(uniq) == 1:
        return np.ascontiguousarray(per[0][None])
    return np.ascontiguousarray(np.stack([per[i] for i in inv.ravel()]))


def _run(model, kp, kd, setup, record, payloads=None):
    N = kp.shape[0]
    s = setup
    payloads = _payloads(model, payloads, N)
    Fff = _feedforward(model, setup, payloads)
    n_rec = s["n_steps"] // s["sample_every"] + 1 if record else 1
    R = N if record else 1
    rec = [np.zeros((R, n_rec, w)) for w in (12, 6, 6, 6, 6, 6, 6)]
    metrics = np.zeros((N, _N_METRICS))
    lo, hi = model.stroke
    B, P, legp, _, Ip, g = model._dyn()
    mpN = model.platform_mass + payloads
    _rollout_batch(
        s["x0"], s["Lr"], s["dLr"], Fff, s["pose"], s["const"], kp, kd, s["dt"], s["n_steps"],
        s["sample_every"], s["hold_every"], s["n_fine"], s["n_sub"], B, P, legp, mpN, Ip, g, lo, hi, s["A"], s["dnorm"],
        SETTLING_BAND, record, *rec, metrics,
    )  # fmt: skip
    return rec, metrics, n_rec


def _trajectory(rec, metrics, n, setup, record) -> Trajectory:
    m = metrics[n]
    dt, every = setup["dt"], setup["sample_every"]
    if record:
        n_valid = int(round(m[1] / dt)) // every + 1
        x, L, dL, F, Lr, dLr, pose = (r[n, :n_valid] for r in rec)
        t = np.arange(n_valid) * dt * every
    else:
        x = np.zeros((0, 12))
        L = dL = F = Lr = dLr = pose = np.zeros((0, 6))
        t = np.zeros(0)
    return Trajectory(
        t=t, q=x[:, :6], qd=x[:, 6:], L=L, dL=dL, L_ref=Lr, dL_ref=dLr, F=F, pose_ref=pose,
        failure=_failure(m), metrics=_metrics_dict(m, setup["A"], setup["n_steps"] * setup["dt"]),
    )  # fmt: skip


def simulate(
    model: StewartModel,
    kp: Any,
    kd: Any,
    mission: Mission,
    *,
    t_end: float,
    dt: float | None = None,
    sample_dt: float | None = None,
    gravity_compensation: bool = False,
    start: Any = None,
    control_period: float | None = None,
    record: bool = True,
) -> Trajectory:
    """One closed-loop rollout of the PD controller (eq. 15) on ``mission``.

    ``kp`` (N/m) and ``kd`` (N s/m) are six gains each (a scalar is broadcast). The rollout starts
    at rest at ``start`` (default: the mission's start pose, home for most). ``dt`` defaults to
    :data:`DEFAULT_DT`; ``sample_dt`` (a multiple of ``dt``, default ``dt``) sets the recording;
    ``control_period`` (a multiple of ``dt``) makes the controller a zero-order hold.
    ``gravity_compensation`` adds the static forces of the reference pose as feed-forward.
    """
    kp6, kd6 = _gains("kp", kp), _gains("kd", kd)
    setup = _setup(model, mission, t_end, dt, sample_dt, gravity_compensation, start, control_period)
    rec, metrics, _ = _run(model, kp6[None], kd6[None], setup, record)
    return _trajectory(rec, metrics, 0, setup, record)


def simulate_batch(
    model: StewartModel,
    kp: Any,
    kd: Any,
    mission: Mission,
    *,
    t_end: float,
    dt: float | None = None,
    sample_dt: float | None = None,
    gravity_compensation: bool = False,
    start: Any = None,
    control_period: float | None = None,
    record: bool = False,
    payload: Any = None,
) -> list[Trajectory]:
    """``N`` rollouts for gains of shape (N, 6), in parallel threads, equal to ``N`` ``simulate`` calls.

    With ``record=False`` (the default) only the metrics are kept, which is what tuners need.
    ``payload`` (None, a mass or N masses, kg) overrides the model's payload per rollout, exactly as
    ``simulate(model.replace(payload=p), ...)`` would.
    """
    kpN, kdN = _batch_gains("kp", kp), _batch_gains("kd", kd)
    if kpN.shape != kdN.shape:
        raise ValueError(f"kp and kd must have the same shape, got {kpN.shape} and {kdN.shape}")
    setup = _setup(model, mission, t_end, dt, sample_dt, gravity_compensation, start, control_period)
    rec, metrics, _ = _run(model, kpN, kdN, setup, record, payload)
    return [_trajectory(rec, metrics, n, setup, record) for n in range(kpN.shape[0])]


class ClosedLoopRollout:
    """A rollout advanced interval by interval, with gains that may change between intervals.

    The numbers equal those of :func:`simulate` when the gains stay constant: the same kernel runs
    the same steps, and the state and running metrics carry over between intervals.

    >>> r = ClosedLoopRollout(model, missions.leg_step(model, 0.1), t_end=1.0)
    >>> while not r.done:
    ...     r.advance(kp, kd, 10)          # 10 steps of dt
    >>> traj = r.result()
    """

    def __init__(
        self,
        model: StewartModel,
        mission: Mission,
        *,
        t_end: float,
        dt: float | None = None,
        sample_dt: float | None = None,
        gravity_compensation: bool = False,
        start: Any = None,
        control_period: float | None = None,
        record: bool = False,
    ):
        self.model = model
        self.setup = s = _setup(model, mission, t_end, dt, sample_dt, gravity_compensation, start, control_period)
        self.record = bool(record)
        n = s["n_steps"]
        n_rec = n // s["sample_every"] + 1 if record else 1
        self._rec = [np.zeros((n_rec, w)) for w in (12, 6, 6, 6, 6, 6, 6)]
        self._Fff = _feedforward(model, s, np.array([model.payload]))[0]
        self.x = s["x0"].copy()
        self._acc = new_accumulator()
        self._Fhold = np.zeros(6)
        self._Lh = np.empty((n + 1, 6))
        self._Ch = np.empty(n + 1)
        self.L = np.empty(6)
        self.dL = np.empty(6)
        self.F = np.empty(6)
        self.k = 0  # coarse steps done
        self._started = False

    @property
    def n_steps(self) -> int:
        return self.setup["n_steps"]

    @property
    def dt(self) -> float:
        return self.setup["dt"]

    @property
    def t(self) -> float:
        return self.k * self.dt

    @property
    def failed(self) -> bool:
        return int(self._acc[_A_STATUS]) != STATUS_OK

    @property
    def done(self) -> bool:
        return self.failed or (self._started and self.k >= self.n_steps)

    @property
    def iae(self) -> float:
        """Normalised IAE accumulated so far (sum over legs of int |e_i| / A dt)."""
        return float(self._acc[_A_IAE])

    @property
    def step_size(self) -> float:
        return self.setup["A"]

    @property
    def leg_reference(self) -> tuple[np.ndarray, np.ndarray]:
        """``(L_ref, dL_ref)`` at the current time."""
        j = 0 if self.setup["const"] else 2 * self.k
        return self.setup["Lr"][j], self.setup["dLr"][j]

    def advance(self, kp: Any, kd: Any, steps: int) -> None:
        """Run ``steps`` steps of ``dt`` (fewer at the horizon) with gains ``kp``, ``kd``."""
        if self.done:
            raise RuntimeError("the rollout is finished (horizon reached or failed)")
        kp6, kd6 = _gains("kp", kp), _gains("kd", kd)
        steps = int(steps)
        if steps < 1:
            raise ValueError(f"steps must be >= 1, got {steps}")
        s = self.setup
        B, P, legp, mp, Ip, g = self.model._dyn()
        lo, hi = self.model.stroke
        k_stop = min(self.k + steps, s["n_steps"])
        _advance(
            self.x, self._acc, self._Fhold, self._Lh, self._Ch, self.k, k_stop, self._started,
            s["Lr"], s["dLr"], self._Fff, s["pose"], s["const"], kp6, kd6, s["dt"], s["sample_every"],
            s["hold_every"], s["n_fine"], s["n_sub"], B, P, legp, mp, Ip, g, lo, hi, s["A"], s["dnorm"],
            self.record, *self._rec, self.L, self.dL, self.F,
        )  # fmt: skip
        self._started = True
        self.k = k_stop if not self.failed else int(round(self._acc[_A_T] / s["dt"]))

    def result(self) -> Trajectory:
        """The :class:`Trajectory` of the rollout so far (metrics final once ``done``)."""
        metrics = np.zeros((1, _N_METRICS))
        _finalize(self._acc, self._Lh, self._Ch, self.k, self.dt, self.setup["A"], SETTLING_BAND, metrics[0])
        rec = [r[None] for r in self._rec]
        return _trajectory(rec, metrics, 0, self.setup, self.record)
