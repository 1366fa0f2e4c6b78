"""Closed-loop simulation of the joint-space PD controller (eq. 15) on the manipulator.

The integrator is the classical 4th-order Runge-Kutta method at a fixed step with the PD law
evaluated at every stage (a continuous controller); a zero-order hold at a control period is an
option. The right-hand side is the allocation-free kernel of :mod:`stewart_env._fast`, and the
whole rollout, including the step metrics, runs compiled. ``simulate_batch`` runs rollouts in
parallel threads and gives exactly the numbers of separate ``simulate`` calls.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numba import njit, prange

from ._fast import OK, closed_loop_rhs
from .actuators import Actuator, Sensor
from .cost import SETTLED_BEFORE
from .gains import _map_action
from .missions import Mission
from .model import StewartModel

__all__ = ["Trajectory", "SimOptions", "ClosedLoopRollout", "simulate", "simulate_batch", "hold_equilibrium", "DEFAULT_DT", "SETTLING_BAND", "MAX_STEPS"]

#: Default integration step (s). With the start-up refinement below, RK4 at 1 ms keeps leg
#: lengths and platform position within 1e-7 m of a run at 1/8 of the step at the upper gain
#: bounds (tests/test_simulator.py); the stiffest closed-loop pole there (Kd = 1e5 N s/m) is
#: about 1300 1/s, so dt * lambda = 1.3 sits inside RK4's stability interval (2.78).
DEFAULT_DT = 1e-3
#: The longest rollout accepted, in steps of dt (its buffers take about 0.3 GB for a tracking
#: mission at this size): a larger request is refused up front instead of failing in allocation.
MAX_STEPS = 1_000_000
#: A step reference jumps at t = 0 and excites the fast damped pole; the first STARTUP_SPAN
#: seconds of a step mission run at dt / STARTUP_SUBSTEPS (that pole decays by e^-26 in 20 ms).
STARTUP_SPAN = 0.02
STARTUP_SUBSTEPS = 8
#: The 2 % settling criterion of the paper, as a fraction of the step size, around the final value.
SETTLING_BAND = 0.02

STATUS_OK, STATUS_SINGULAR, STATUS_STROKE, STATUS_DIVERGED, STATUS_NO_HOLD = 0, 1, 2, 3, 4


@njit(cache=True, inline="always")
def _ref_index(const: bool, j: int) -> int:
    return 0 if const else j


# indices of the running-metrics vector ``acc`` that carries a rollout between intervals
_A_T, _A_IAE, _A_SPREV, _A_MK, _A_OVER, _A_T10, _A_T90, _A_PEAK = 0, 1, 2, 3, 4, 5, 6, 7
_A_TMAX, _A_TSUM, _A_OMAX, _A_NEV, _A_NREC, _A_FLEG, _A_FVAL, _A_STATUS, _A_HPREV = 8, 9, 10, 11, 12, 13, 14, 15, 16
_A_PEAKALL = 17  # largest applied |F| over every RK4 stage
_N_ACC = 18


@njit(cache=True)
def new_accumulator() -> np.ndarray:
    """The running metrics of a rollout that has not started."""
    acc = np.zeros(_N_ACC)
    acc[_A_T10] = acc[_A_T90] = -1.0
    acc[_A_FLEG] = -1.0
    return acc


@njit(cache=True)
def _advance(
    x, acc, Fhold, Lh, dLh, Ch, k_start, k_stop, continuation,
    refL, refdL, refF, refpose, const, kp, kd, dt, sample_every, hold_every, n_fine, n_sub,
    B, P, legp, mp, Ip, g, lo, hi, A, dnorm, flim, tau, delay, noiseL, noisedL, record,
    rec_x, rec_L, rec_dL, rec_F, rec_U, rec_Lr, rec_dLr, rec_pose, L, dL, F, U,
):  # fmt: skip
    """Advance a closed-loop RK4 rollout from coarse step ``k_start`` to ``k_stop``, in place.

    ``x`` (state ``[q, qd]``, or ``[q, qd, F]`` when the actuator lags, ``tau > 0``), ``acc``
    (running metrics, indices ``_A_*``), ``Fhold`` (the held command) and ``Lh`` / ``dLh`` /
    ``Ch`` (leg lengths, rates and cumulative normalised IAE per step) carry the rollout between
    calls, so a rollout split into intervals gives exactly the numbers of a single call; with
    ``continuation`` the state at ``k_start`` was already scored by the previous call. On return
    ``L``, ``dL``, ``F``, ``U`` hold the legs, applied and commanded forces of the last evaluated
    state. The first ``n_fine`` steps are split into ``n_sub`` sub-steps (constant references
    only): the fast transient after a step discontinuity is resolved, and the rest runs at ``dt``.

    With a sampled controller (``hold_every > 0``) the command is computed every ``hold_every``
    steps from the legs measured ``delay`` steps earlier plus the noise rows ``noiseL[s]``,
    ``noisedL[s]`` of sample ``s`` (arrays of zero rows: no noise), and held in between.
    """
    status = int(acc[_A_STATUS])
    if status != STATUS_OK:
        return
    nx = 12 if flim is None else (18 if tau > 0.0 else 12)  # flim None: the ideal actuator, nx a constant
    xs = np.empty(18)
    k1 = np.empty(18)
    k2 = np.empty(18)
    k3 = np.empty(18)
    k4 = np.empty(18)
    M = np.empty((6, 6))
    h = np.empty(6)
    work = np.empty((2, 3, 3))
    Lx = np.empty(6)
    dLx = np.empty(6)
    Fx = np.empty(6)
    Ux = np.empty(6)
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
            st = closed_loop_rhs(x, refL[j0], refdL[j0], refF[j0], kp, kd, Fhold, False, B, P, legp, mp, Ip, g, M, h, work, k1, L, dL, F, flim, tau, U)
            if sensing:
                jm = max(k - delay, 0)  # before t = 0 the machine was at rest at its start
                s_i = k // hold_every
                for i in range(6):
                    Lm = L[i] if jm == k else Lh[jm, i]
                    dLm = dL[i] if jm == k else dLh[jm, i]
                    if noiseL.shape[0] > 0:
                        Lm += noiseL[s_i, i]
                        dLm += noisedL[s_i, i]
                    Fhold[i] = kp[i] * (refL[j0, i] - Lm) + kd[i] * (refdL[j0, i] - dLm) + refF[j0, i]
                st |= closed_loop_rhs(x, refL[j0], refdL[j0], refF[j0], kp, kd, Fhold, True, B, P, legp, mp, Ip, g, M, h, work, k1, L, dL, F, flim, tau, U)
            else:
                for i in range(6):
                    Fhold[i] = U[i]
        else:
            st = closed_loop_rhs(x, refL[j0], refdL[j0], refF[j0], kp, kd, Fhold, use_hold, B, P, legp, mp, Ip, g, M, h, work, k1, L, dL, F, flim, tau, U)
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
                        rec_x[n, c] = x[c]
                    for i in range(6):
                        rec_L[n, i] = L[i]
                        rec_dL[n, i] = dL[i]
                        rec_F[n, i] = F[i]
                        rec_U[n, i] = U[i]
                        rec_Lr[n, i] = refL[j0, i]
                        rec_dLr[n, i] = refdL[j0, i]
                        rec_pose[n, i] = refpose[j0, i]
        if k == k_stop and at_coarse:
            break
        # ---- one RK4 (sub-)step, the PD law and the actuator evaluated at every stage
        j1 = _ref_index(const, 2 * k + 1)
        j2 = _ref_index(const, 2 * k + 2)
        for c in range(nx):
            xs[c] = x[c] + 0.5 * hstep * k1[c]
        st = closed_loop_rhs(xs, refL[j1], refdL[j1], refF[j1], kp, kd, Fhold, use_hold, B, P, legp, mp, Ip, g, M, h, work, k2, Lx, dLx, Fx, flim, tau, Ux)
        for i in range(6):
            if abs(Fx[i]) > peak_all:
                peak_all = abs(Fx[i])
        for c in range(nx):
            xs[c] = x[c] + 0.5 * hstep * k2[c]
        st |= closed_loop_rhs(xs, refL[j1], refdL[j1], refF[j1], kp, kd, Fhold, use_hold, B, P, legp, mp, Ip, g, M, h, work, k3, Lx, dLx, Fx, flim, tau, Ux)
        for i in range(6):
            if abs(Fx[i]) > peak:
                peak = abs(Fx[i])
            if abs(Fx[i]) > peak_all:
                peak_all = abs(Fx[i])
        for c in range(nx):
            xs[c] = x[c] + hstep * k3[c]
        st |= closed_loop_rhs(xs, refL[j2], refdL[j2], refF[j2], kp, kd, Fhold, use_hold, B, P, legp, mp, Ip, g, M, h, work, k4, Lx, dLx, Fx, flim, tau, Ux)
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
def _advance_observe(
    action, kp, kd, k_start, k_stop, continuation, c0, span, obs, fl, it,
    x, acc, Fhold, Lh, dLh, Ch, refL, refdL, refF, refpose, B, P, legp, Ip, g, dnorm, flim, noiseL, noisedL, rec, L, dL, F, U,
):  # fmt: skip
    """The gain-schedule environment's step in one call: the 12 actions mapped into ``kp``,
    ``kd`` (:func:`stewart_env.gains._map_action`: checked, clipped, log scale), :func:`_advance`
    to ``k_stop`` (not recording), and the leg errors, rate errors and elapsed time written into
    ``obs[:13]`` (the arithmetic of ``StewartGainScheduleEnv._write_obs``). The scalars come
    packed, to keep the call short: ``fl`` = ``[obs_scale, rate_time, obs_clip, t_end, dt, mp, lo,
    hi, A, tau]``, ``it`` = ``[const, sample_every, hold_every, n_fine, n_sub, delay]``; ``rec``
    stands for the eight recording arrays. Returns ``(k, flags)``: the coarse step reached and
    the action's flags (2: not finite, and nothing was done)."""
    flags = _map_action(action, c0, span, kp, kd)
    if flags == 2:
        return k_start, flags
    obs_scale, rate_time, obs_clip, t_end, dt = fl[0], fl[1], fl[2], fl[3], fl[4]
    const = it[0] != 0
    _advance(
        x, acc, Fhold, Lh, dLh, Ch, k_start, k_stop, continuation, refL, refdL, refF, refpose, const, kp, kd, dt, it[1],
        it[2], it[3], it[4], B, P, legp, fl[5], Ip, g, fl[6], fl[7], fl[8], dnorm, flim, fl[9], it[5], noiseL, noisedL, False,
        rec, rec, rec, rec, rec, rec, rec, rec, L, dL, F, U,
    )  # fmt: skip
    k = k_stop if int(acc[_A_STATUS]) == STATUS_OK else int(np.rint(acc[_A_T] / dt))
    j = _ref_index(const, 2 * k)
    for i in range(6):
        obs[i] = min(max((refL[j, i] - L[i]) / obs_scale, -obs_clip), obs_clip)
        obs[6 + i] = min(max((refdL[j, i] - dL[i]) * rate_time / obs_scale, -obs_clip), obs_clip)
    obs[12] = min(1.0, k * dt / t_end)
    return k, flags


@njit(cache=True)
def _last_exit(Lh, Ch, n_steps, dt, A, band, centre):
    """``(ts, iae_ts)``: the last exit of the legs from the band of +-band*A around ``centre``
    (6 leg lengths), linearly interpolated between steps, and the IAE accumulated up to it."""
    d_next = 0.0
    for kk in range(n_steps, -1, -1):
        d = 0.0
        for i in range(6):
            d = max(d, abs(Lh[kk, i] - centre[i]) / A)
        if d > band:
            if kk == n_steps:
                return n_steps * dt, Ch[n_steps]  # still outside the band at the horizon
            frac = (d - band) / (d - d_next)
            return (kk + frac) * dt, Ch[kk] + frac * (Ch[kk + 1] - Ch[kk])
        d_next = d
    return 0.0, 0.0


# slots of a finished rollout's metrics vector (``_finalize`` writes them, ``_metrics_dict`` names them)
_M_STATUS, _M_T, _M_IAE_TS, _M_TS, _M_IAE, _M_OVER, _M_T10, _M_T90, _M_MK, _M_PEAK = 0, 1, 2, 3, 4, 5, 6, 7, 8, 9
_M_TMAX, _M_TRMS, _M_OMAX, _M_NEV, _M_FLEG, _M_FVAL, _M_FINAL, _M_TS_C, _M_IAE_C, _M_PEAKALL = 10, 11, 12, 13, 14, 15, 16, 17, 18, 19
_N_METRICS = 20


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


@njit(cache=True, parallel=True)
def _rollout_batch(
    x0, refL, refdL, refF, refpose, const, kp, kd, dt, n_steps, sample_every, hold_every, n_fine, n_sub,
    B, P, legpN, mpN, IpN, g, lo, hi, A, dnorm, flimN, tauN, delay, noiseL, noisedL, band, centre, record,
    rec_x, rec_L, rec_dL, rec_F, rec_U, rec_Lr, rec_dLr, rec_pose, metrics,
):  # fmt: skip
    """Rollout ``n`` uses gains ``kp[n]``, ``kd[n]``, platform mass ``mpN[n]``, and row ``n`` (or
    row 0 where one row is shared) of the start states ``x0``, feed-forward ``refF``, leg
    parameters ``legpN``, platform inertias ``IpN``, force limits ``flimN``, time constants
    ``tauN``, sensor noise ``noiseL`` / ``noisedL`` and band centres ``centre``."""
    for n in prange(kp.shape[0]):
        r = n * np.int64(record)
        rf = n * np.int64(refF.shape[0] > 1)
        x = x0[n * np.int64(x0.shape[0] > 1)].copy()
        acc = new_accumulator()
        Fhold = np.zeros(6)
        Lh = np.empty((n_steps + 1, 6))
        dLh = np.empty((n_steps + 1, 6))
        Ch = np.empty(n_steps + 1)
        L = np.empty(6)
        dL = np.empty(6)
        F = np.empty(6)
        U = np.empty(6)
        rn = n * np.int64(noiseL.shape[0] > 1)
        legp = legpN[n * np.int64(legpN.shape[0] > 1)]
        Ip = IpN[n * np.int64(IpN.shape[0] > 1)]
        if flimN is None:  # every rollout ideal: the specialisation without actuator code
            _advance(
                x, acc, Fhold, Lh, dLh, Ch, 0, n_steps, False,
                refL, refdL, refF[rf], refpose, const, kp[n], kd[n], dt, sample_every, hold_every, n_fine, n_sub,
                B, P, legp, mpN[n], Ip, g, lo, hi, A, dnorm, None, 0.0, delay, noiseL[rn], noisedL[rn], record,
                rec_x[r], rec_L[r], rec_dL[r], rec_F[r], rec_U[r], rec_Lr[r], rec_dLr[r], rec_pose[r], L, dL, F, U,
            )  # fmt: skip
        else:
            _advance(
                x, acc, Fhold, Lh, dLh, Ch, 0, n_steps, False,
                refL, refdL, refF[rf], refpose, const, kp[n], kd[n], dt, sample_every, hold_every, n_fine, n_sub,
                B, P, legp, mpN[n], Ip, g, lo, hi, A, dnorm,
                flimN[n * np.int64(flimN.shape[0] > 1)], tauN[n * np.int64(tauN.shape[0] > 1)], delay, noiseL[rn], noisedL[rn], record,
                rec_x[r], rec_L[r], rec_dL[r], rec_F[r], rec_U[r], rec_Lr[r], rec_dLr[r], rec_pose[r], L, dL, F, U,
            )  # fmt: skip
        _finalize(acc, Lh, Ch, n_steps, dt, A, band, centre[n * np.int64(centre.shape[0] > 1)], metrics[n])


@njit(cache=True, parallel=True)
def _advance_many(
    active, X, ACC, FHOLD, LH, DLH, CH, K0, K1, CONT,
    refL, refdL, refF, refpose, const, KP, KD, dt, sample_every, hold_every, n_fine, n_sub,
    B, P, legpN, mpN, IpN, g, lo, hi, A, dnorm, flimN, tauN, delay, noiseL, noisedL, Lb, dLb, Fb, Ub,
):  # fmt: skip
    """:func:`_advance` for the rollouts ``active`` of a batch at once (one interval each, from
    ``K0[n]`` to ``K1[n]``), in parallel; row ``n`` of every array is rollout ``n`` (row 0 where
    one row is shared). The same arithmetic as one :class:`ClosedLoopRollout` per row."""
    rec12 = np.zeros((1, 12))
    rec6 = np.zeros((1, 6))
    for j in prange(active.shape[0]):
        n = active[j]
        legp = legpN[n * np.int64(legpN.shape[0] > 1)]
        Ip = IpN[n * np.int64(IpN.shape[0] > 1)]
        rf = refF[n * np.int64(refF.shape[0] > 1)]
        nL = noiseL[n * np.int64(noiseL.shape[0] > 1)]
        ndL = noisedL[n * np.int64(noisedL.shape[0] > 1)]
        if flimN is None:  # every rollout ideal
            _advance(
                X[n], ACC[n], FHOLD[n], LH[n], DLH[n], CH[n], K0[n], K1[n], CONT[n],
                refL, refdL, rf, refpose, const, KP[n], KD[n], dt, sample_every, hold_every, n_fine, n_sub,
                B, P, legp, mpN[n], Ip, g, lo, hi, A, dnorm, None, 0.0, delay, nL, ndL, False,
                rec12, rec6, rec6, rec6, rec6, rec6, rec6, rec6, Lb[n], dLb[n], Fb[n], Ub[n],
            )  # fmt: skip
        else:
            _advance(
                X[n], ACC[n], FHOLD[n], LH[n], DLH[n], CH[n], K0[n], K1[n], CONT[n],
                refL, refdL, rf, refpose, const, KP[n], KD[n], dt, sample_every, hold_every, n_fine, n_sub,
                B, P, legp, mpN[n], Ip, g, lo, hi, A, dnorm, flimN[n], tauN[n], delay, nL, ndL, False,
                rec12, rec6, rec6, rec6, rec6, rec6, rec6, rec6, Lb[n], dLb[n], Fb[n], Ub[n],
            )  # fmt: skip


@dataclass
class Trajectory:
    """A closed-loop rollout sampled every ``sample_dt``.

    Arrays (n samples): ``t``; ``q``, ``qd`` (pose and rate); ``L``, ``dL`` (legs), ``L_ref``,
    ``dL_ref`` (reference), ``F`` (applied actuator forces, N), ``F_cmd`` (commanded forces, N:
    equal to ``F`` for an ideal actuator); ``pose_ref`` and ``task_error`` =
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
    F_cmd: np.ndarray | None = None  # the commanded force u of eq. 15 (+ feed-forward), before the actuator

    @property
    def task_error(self) -> np.ndarray:
        return self.pose_ref - self.q

    @property
    def position_error(self) -> np.ndarray:
        """Euclidean norm of the platform-centre position error per sample (m): the one definition
        of "task-space error" (``metrics["task_error_max"]`` is its maximum over every step)."""
        return np.linalg.norm(self.task_error[:, :3], axis=1)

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


@dataclass(frozen=True)
class SimOptions:
    """How a rollout is simulated; shared by :func:`simulate`, :func:`simulate_batch` and
    :class:`ClosedLoopRollout` (each also takes these fields as keyword arguments).

    ``t_end`` (s, a multiple of ``dt``); ``dt`` (default :data:`DEFAULT_DT`); ``sample_dt`` (the
    recording, a multiple of ``dt``); ``gravity_compensation`` (the static forces of the reference
    pose as feed-forward); ``start`` (None: the mission's start pose at rest; a pose; or
    ``"hold"``: at rest at the PD's hold equilibrium of each rollout's gains); ``control_period``
    (a multiple of ``dt``: a sampled controller that holds its command; None: continuous);
    ``band_centre`` (``"equilibrium"`` also measures the settling time around the PD's rest
    equilibrium at a step target); ``actuator`` (an :class:`~stewart_env.actuators.Actuator`, a
    dict of its fields, or for :func:`simulate_batch` a list of N); ``sensor`` (a
    :class:`~stewart_env.actuators.Sensor` or a dict; needs ``control_period`` for noise and
    delay); ``noise_seed`` (the sensor noise generator's seed: an int, or N ints for a batch).
    """

    t_end: float
    dt: float | None = None
    sample_dt: float | None = None
    gravity_compensation: bool = False
    start: Any = None
    control_period: float | None = None
    band_centre: str = "final"
    actuator: Any = None
    sensor: Any = None
    noise_seed: Any = 0

    def replace(self, **changes: Any) -> "SimOptions":
        return dataclasses.replace(self, **changes)


def _options(options: SimOptions | None, kw: dict) -> SimOptions:
    if options is None:
        if "t_end" not in kw:
            raise TypeError("give t_end (s), or options=SimOptions(t_end=...)")
        return SimOptions(**kw)
    if not isinstance(options, SimOptions):
        raise TypeError(f"options must be a SimOptions, got {type(options).__name__}")
    return options.replace(**kw) if kw else options


def _actuators(value: Any, N: int | None) -> list[Actuator]:
    """One Actuator (a list of one), or N of them for a batch."""
    if isinstance(value, (list, tuple)):
        acts = [Actuator.make(a) for a in value]
        if N is not None and len(acts) != N:
            raise ValueError(f"actuator must be one Actuator or a list of N = {N}, got a list of {len(acts)}")
        return acts
    return [Actuator.make(value)]


def _setup(model: StewartModel, mission: Mission, opts: SimOptions) -> dict:
    if not isinstance(model, StewartModel):
        raise TypeError(f"model must be a StewartModel, got {type(model).__name__}")
    if not isinstance(mission, Mission):
        raise TypeError(f"mission must be a Mission (see stewart_env.missions), got {type(mission).__name__}")
    dt = DEFAULT_DT if opts.dt is None else float(opts.dt)
    if not (math.isfinite(dt) and dt > 0):
        raise ValueError(f"dt must be a positive time step (s), got {dt!r}")
    t_end = float(opts.t_end)
    if not (math.isfinite(t_end) and t_end > 0):
        raise ValueError(f"t_end must be a positive duration (s), got {t_end!r}")
    n_steps = int(round(t_end / dt))
    if abs(n_steps * dt - t_end) > 1e-9 * t_end or n_steps < 1:
        raise ValueError(f"t_end ({t_end}) must be a multiple of dt ({dt})")
    if n_steps > MAX_STEPS:
        raise ValueError(f"t_end / dt = {n_steps:,} steps is above the limit of {MAX_STEPS:,} steps per rollout (memory)")

    def multiple(name, value, allow_zero=False):
        if value is None:
            return 0
        m = float(value) / dt
        if not (math.isfinite(m) and m >= (0 if allow_zero else 1 - 1e-9) and abs(m - round(m)) < 1e-6):
            raise ValueError(f"{name} ({value!r}) must be a {'' if allow_zero else 'positive '}multiple of dt ({dt})")
        return int(round(m))

    sample_every = multiple("sample_dt", opts.sample_dt) or 1
    hold_every = multiple("control_period", opts.control_period)
    sensor = Sensor.make(opts.sensor)
    delay = multiple("sensor.delay", sensor.delay, allow_zero=True)
    if not sensor.ideal and hold_every == 0:
        raise ValueError(f"sensor noise and delay ({sensor}) need a sampled controller: pass control_period (s, a multiple of dt)")
    actuators = _actuators(opts.actuator, None)
    for act in actuators:
        if act.time_constant and act.time_constant < dt * (1 - 1e-9):
            raise ValueError(f"actuator time_constant ({act.time_constant} s) must be 0 or >= dt ({dt} s); use a smaller dt for a faster actuator")
    start = opts.start
    const = mission.constant
    times = np.zeros(1) if const else np.arange(2 * n_steps + 1) * (0.5 * dt)
    Lr, dLr, pose = mission.reference(model, times)
    hold = isinstance(start, str)
    if hold and start != "hold":
        raise ValueError(f"start must be None, a pose or 'hold', got {start!r}")
    q0 = mission.start_pose(model) if start is None or hold else np.asarray(start, float)
    if q0.shape != (6,) or not np.all(np.isfinite(q0)):
        raise ValueError(f"start must be a finite pose of shape (6,), got {start!r}")
    if not model.in_stroke(q0):
        raise ValueError(f"start pose {q0.tolist()} puts a leg outside the stroke {model.stroke}")
    if opts.band_centre not in ("final", "equilibrium"):
        raise ValueError(f"band_centre must be 'final' or 'equilibrium', got {opts.band_centre!r}")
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
        x0=x0, Lr=np.ascontiguousarray(Lr), dLr=np.ascontiguousarray(dLr), gravity_compensation=bool(opts.gravity_compensation),
        pose=np.ascontiguousarray(pose), const=const, dt=dt, n_steps=n_steps, sample_every=sample_every,
        hold_every=hold_every, A=float(A), dnorm=dnorm, hold_start=hold, equilibrium_band=opts.band_centre == "equilibrium" and const,
        n_fine=int(math.ceil(STARTUP_SPAN / dt - 1e-9)) if const and hold_every == 0 else 0, n_sub=STARTUP_SUBSTEPS,
        actuator=opts.actuator, sensor=sensor, delay=delay, noise_seed=opts.noise_seed,
    )  # fmt: skip


_FAIL = {STATUS_SINGULAR: "singular", STATUS_STROKE: "stroke", STATUS_DIVERGED: "diverged"}


def _metrics_dict(m: np.ndarray, A: float, t_end: float) -> dict[str, float]:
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


def _failure(m: np.ndarray) -> str | None:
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


def _hold_equilibrium(model, kp, L_ref, F_ff, payloads, q0, tol=1e-12, max_iter=60):
    """Fixed-point solve of ``Kp (L_ref - L(q)) + F_ff = static_forces(q)`` per row: the pose at
    which the PD law (eq. 15) holds the platform at rest. Returns ``(q (N, 6), ok (N,))``."""
    N = kp.shape[0]
    L_ref = np.broadcast_to(L_ref, (N, 6))
    F_ff = np.broadcast_to(F_ff, (N, 6))
    q = np.array(np.broadcast_to(q0, (N, 6)), float)
    ok = np.ones(N, bool)
    uniq, inv = np.unique(payloads, return_inverse=True)
    models = [model.replace(payload=float(p)) for p in uniq]
    inv = inv.ravel()
    for _ in range(max_iter):
        Fs = np.empty((N, 6))
        for j, mj in enumerate(models):
            rows = np.flatnonzero((inv == j) & ok)
            if rows.size:
                try:
                    Fs[rows] = mj.static_forces(q[rows])
                except RuntimeError:  # a singular pose on the way: no holding equilibrium there
                    for r in rows:
                        try:
                            Fs[r] = mj.static_forces(q[r])
                        except RuntimeError:
                            ok[r] = False
        L_new = L_ref + (F_ff - Fs) / kp
        rows = np.flatnonzero(ok)
        if not rows.size:
            break
        q_new = q.copy()
        try:
            q_new[rows] = model.forward_kinematics(L_new[rows], q[rows])
        except (RuntimeError, ValueError):  # find the rows without a solution
            for r in rows:
                try:
                    q_new[r] = model.forward_kinematics(L_new[r], q[r])
                except (RuntimeError, ValueError):
                    ok[r] = False
        done = np.all(np.abs(model.inverse_kinematics(q_new[ok]) - model.inverse_kinematics(q[ok])) <= tol) if ok.any() else True
        q = q_new
        if done:
            break
    return q, ok


def hold_equilibrium(model: StewartModel, kp: Any, pose: Any = None, *, gravity_compensation: bool = False) -> np.ndarray:
    """The pose at which the PD law (eq. 15) with stiffness ``kp`` holds the platform at rest
    when its reference is ``pose`` (default: home): ``Kp (L_ref - L(q)) + F_ff = F_static(q)``,
    with ``F_ff`` the static forces of ``pose`` under gravity compensation, else zero.

    ``kp`` is 6 gains (or a scalar); the result is a pose (6,). Without gravity compensation the
    legs sag by about load / Kp (0.9-88 mm on Table I); with it the equilibrium is ``pose``.
    Raises ``ValueError`` when no equilibrium exists (the sag leaves the workspace).
    """
    kp6 = _gains("kp", kp)
    if np.any(kp6 <= 0):
        raise ValueError(f"kp must be > 0 to hold a pose, got {kp6.tolist()}")
    p = model.home if pose is None else np.asarray(pose, float)
    if p.shape != (6,) or not np.all(np.isfinite(p)):
        raise ValueError(f"pose must be a finite pose of shape (6,), got {pose!r}")
    Fff = model.static_forces(p) if gravity_compensation else np.zeros(6)
    q, ok = _hold_equilibrium(model, kp6[None], model.inverse_kinematics(p), Fff, np.array([model.payload]), p)
    if not ok[0]:
        raise ValueError(f"no rest equilibrium of the PD law with kp = {kp6.tolist()} near pose {p.tolist()}")
    return q[0]


def _actuator_arrays(actuators: list[Actuator]) -> tuple[np.ndarray, np.ndarray, bool]:
    """``(force limits (1 or N,), time constants (1 or N,), any lag)``; no limit is ``inf``."""
    flim = np.array([np.inf if a.force_limit is None else a.force_limit for a in actuators])
    tau = np.array([a.time_constant for a in actuators])
    return np.ascontiguousarray(flim), np.ascontiguousarray(tau), bool(np.any(tau > 0))


def _kernel_actuators(actuators: list[Actuator], flim: np.ndarray, tau: np.ndarray):
    """What the kernels take: ``(None, None)`` when every actuator is ideal (their compiled
    specialisation without actuator code, the speed of the simulator before actuators), else the
    arrays."""
    if all(a.ideal for a in actuators):
        return None, None
    return flim, tau


def _start_states(model, kp, setup, payloads, Fff, flim, lag):
    """Start states (1 or N, 12, or N, 18 with an actuator lag): the mission's start at rest, or
    (``start="hold"``) each rollout's hold equilibrium of its gains at the start reference. With a
    lag the actuator force starts at ``clip(F_ff)`` (at a hold start, the force that holds it). A
    rollout without an equilibrium (or whose holding force exceeds the actuator's limit) keeps the
    nominal start; it is marked in the returned mask and reported failed."""
    N = kp.shape[0]
    fl = np.broadcast_to(flim[:, None], (N, 6))
    Fff0 = np.broadcast_to(Fff[:, 0], (N, 6))
    if not setup["hold_start"]:
        ok = np.ones(N, bool)
        if not lag:
            return np.ascontiguousarray(setup["x0"][None]), ok
        x0 = np.concatenate([np.broadcast_to(setup["x0"], (N, 12)), np.clip(Fff0, -fl, fl)], axis=1)
        return np.ascontiguousarray(x0), ok
    q, ok = _hold_equilibrium(model, kp, setup["Lr"][0], Fff0, payloads, setup["x0"][:6])
    q[~ok] = setup["x0"][:6]
    F_hold = kp * (setup["Lr"][0] - model.inverse_kinematics(q)) + Fff0  # = the static forces there
    ok = ok & np.all(np.abs(F_hold) <= fl, axis=1)
    x0 = np.concatenate([q, np.zeros_like(q)] + ([np.clip(F_hold, -fl, fl)] if lag else []), axis=1)
    return np.ascontiguousarray(x0), ok


def _band_centres(model, kp, setup, payloads, Fff):
    """Band centres (1 or N, 6) for the second settling time: the PD's rest equilibrium at the
    step target (the sag accounted for), or NaN (not measured)."""
    if not setup["equilibrium_band"]:
        return np.full((1, 6), np.nan)
    target_pose = setup["pose"][0]
    q, ok = _hold_equilibrium(model, kp, setup["Lr"][0], Fff[:, 0], payloads, target_pose)
    L = model.inverse_kinematics(q)
    L[~ok] = setup["Lr"][0]
    return np.ascontiguousarray(L)


def _noise(setup: dict, N: int) -> tuple[np.ndarray, np.ndarray]:
    """Sensor noise rows per controller sample, ``(noiseL, noisedL)`` of shape (1 or N, S, 6)
    (S = 0: none). Rollout ``n`` draws from ``default_rng([noise_seed, n])`` (or
    ``[noise_seed[n], 0]`` for a list of seeds), so a batch equals separate calls."""
    sensor = setup["sensor"]
    if not sensor.noisy:
        z = np.zeros((1, 0, 6))
        return z, z
    S = setup["n_steps"] // setup["hold_every"] + 1
    seeds = setup["noise_seed"]
    if isinstance(seeds, (list, tuple, np.ndarray)):
        if len(seeds) != N:
            raise ValueError(f"noise_seed must be an int or N = {N} ints, got {len(seeds)}")
        keys = [[int(sd), 0] for sd in seeds]
    else:
        keys = [[int(seeds), n] for n in range(N)]
    nL = np.empty((N, S, 6))
    ndL = np.empty((N, S, 6))
    for n, key in enumerate(keys):
        rng = np.random.default_rng(key)
        nL[n] = rng.normal(0.0, 1.0, (S, 6)) * sensor.length_noise
        ndL[n] = rng.normal(0.0, 1.0, (S, 6)) * sensor.rate_noise
    return nL, ndL


def _run(model, kp, kd, setup, record, payloads=None, actuators=None):
    N = kp.shape[0]
    s = setup
    payloads = _payloads(model, payloads, N)
    acts = actuators if actuators is not None else _actuators(s["actuator"], N)
    flim, tau, lag = _actuator_arrays(acts)
    Fff = _feedforward(model, setup, payloads)
    Fff_rows = np.broadcast_to(Fff, (N,) + Fff.shape[1:])
    x0, start_ok = _start_states(model, kp, s, payloads, Fff_rows, flim, lag)
    centre = _band_centres(model, kp, s, payloads, Fff_rows)
    noiseL, noisedL = _noise(s, N)
    n_rec = s["n_steps"] // s["sample_every"] + 1 if record else 1
    R = N if record else 1
    rec = [np.zeros((R, n_rec, w)) for w in (12, 6, 6, 6, 6, 6, 6, 6)]
    metrics = np.zeros((N, _N_METRICS))
    lo, hi = model.stroke
    kpar = model.kernel_params()
    mpN = model.platform_mass + payloads
    _rollout_batch(
        x0, s["Lr"], s["dLr"], Fff, s["pose"], s["const"], kp, kd, s["dt"], s["n_steps"],
        s["sample_every"], s["hold_every"], s["n_fine"], s["n_sub"], kpar.B, kpar.P, kpar.legp[None], mpN, kpar.Ip[None], kpar.g,
        lo, hi, s["A"], s["dnorm"], *_kernel_actuators(acts, flim, tau), s["delay"], noiseL, noisedL, SETTLING_BAND, centre, record, *rec, metrics,
    )  # fmt: skip
    if not start_ok.all():
        bad = np.broadcast_to(~start_ok, (N,))
        metrics[bad, _M_STATUS] = STATUS_NO_HOLD
        metrics[bad, _M_T] = 0.0
    return rec, metrics, n_rec


def _trajectory(rec, metrics, n, setup, record) -> Trajectory:
    m = metrics[n]
    dt, every = setup["dt"], setup["sample_every"]
    if record:
        n_valid = int(round(m[_M_T] / dt)) // every + 1
        x, L, dL, F, U, Lr, dLr, pose = (r[n, :n_valid] for r in rec)
        t = np.arange(n_valid) * dt * every
    else:
        x = np.zeros((0, 12))
        L = dL = F = U = Lr = dLr = pose = np.zeros((0, 6))
        t = np.zeros(0)
    return Trajectory(
        t=t, q=x[:, :6], qd=x[:, 6:], L=L, dL=dL, L_ref=Lr, dL_ref=dLr, F=F, pose_ref=pose,
        failure=_failure(m), metrics=_metrics_dict(m, setup["A"], setup["n_steps"] * setup["dt"]), F_cmd=U,
    )  # fmt: skip


def simulate(model: StewartModel, kp: Any, kd: Any, mission: Mission, options: SimOptions | None = None, *, record: bool = True, **kw: Any) -> Trajectory:
    """One closed-loop rollout of the PD controller (eq. 15) on ``mission``.

    ``kp`` (N/m) and ``kd`` (N s/m) are six gains each (a scalar is broadcast). How it is
    simulated is a :class:`SimOptions` (``options``) or its fields as keywords (``t_end=1.0,
    dt=..., actuator={"force_limit": 4400.0}, ...``); ``record=False`` keeps only the metrics.
    """
    opts = _options(options, kw)
    kp6, kd6 = _gains("kp", kp), _gains("kd", kd)
    setup = _setup(model, mission, opts)
    if len(_actuators(opts.actuator, None)) != 1:
        raise ValueError("simulate takes one actuator; per-rollout actuators go to simulate_batch")
    rec, metrics, _ = _run(model, kp6[None], kd6[None], setup, record)
    return _trajectory(rec, metrics, 0, setup, record)


def simulate_batch(
    model: StewartModel, kp: Any, kd: Any, mission: Mission, options: SimOptions | None = None, *,
    record: bool = False, payload: Any = None, **kw: Any,
) -> list[Trajectory]:  # fmt: skip
    """``N`` rollouts for gains of shape (N, 6), in parallel threads, equal to ``N`` ``simulate`` calls.

    With ``record=False`` (the default) only the metrics are kept, which is what tuners need.
    ``payload`` (None, a mass or N masses, kg) overrides the model's payload per rollout, exactly as
    ``simulate(model.replace(payload=p), ...)`` would; ``actuator`` may be a list of N actuators
    and ``noise_seed`` a list of N seeds.
    """
    opts = _options(options, kw)
    kpN, kdN = _batch_gains("kp", kp), _batch_gains("kd", kd)
    if kpN.shape != kdN.shape:
        raise ValueError(f"kp and kd must have the same shape, got {kpN.shape} and {kdN.shape}")
    setup = _setup(model, mission, opts)
    acts = _actuators(opts.actuator, kpN.shape[0])
    rec, metrics, _ = _run(model, kpN, kdN, setup, record, payload, acts)
    return [_trajectory(rec, metrics, n, setup, record) for n in range(kpN.shape[0])]


def _cached_setup(model: StewartModel, mission: Mission, opts: SimOptions, cache: dict | None) -> tuple[dict, np.ndarray]:
    """``(setup, feed-forward)`` of a rollout, from ``cache`` when it holds this very model and
    mission with the same options (the sensor's noise seed aside, which is put in)."""
    key = None
    if cache is not None:
        try:
            key = (id(model), id(mission), opts.replace(noise_seed=0))
            hash(key)
        except TypeError:  # options with unhashable values (a start pose array) are not cached
            key = None
    hit = cache.get(key) if key is not None else None
    if hit is not None and hit[0] is model and hit[1] is mission:
        return dict(hit[2], noise_seed=opts.noise_seed), hit[3]
    s = _setup(model, mission, opts)
    Fff = _feedforward(model, s, np.array([model.payload]))[0]
    if key is not None:
        if len(cache) >= 64:  # random draws give a new machine every episode
            cache.clear()
        cache[key] = (model, mission, s, Fff)  # the objects too: their ids stay theirs while cached
    return s, Fff


class ClosedLoopRollout:
    """A rollout advanced interval by interval, with gains that may change between intervals.

    The numbers equal those of :func:`simulate` when the gains stay constant: the same kernel runs
    the same steps, and the state, the held command and the running metrics carry over between
    intervals. Options as for :func:`simulate`; ``start="hold"`` needs ``hold_gains`` (the Kp that
    holds the start).

    >>> r = ClosedLoopRollout(model, missions.leg_step(model, 0.1), t_end=1.0)
    >>> while not r.done:
    ...     r.advance(kp, kd, 10)          # 10 steps of dt
    >>> traj = r.result()
    """

    def __init__(
        self, model: StewartModel, mission: Mission, options: SimOptions | None = None, *, record: bool = False, hold_gains: Any = None,
        setup_cache: dict | None = None, **kw: Any,
    ):  # fmt: skip
        self.model = model
        self.options = opts = _options(options, kw)
        s, self._Fff = _cached_setup(model, mission, opts, setup_cache)
        self.setup = s
        self.record = bool(record)
        n = s["n_steps"]
        n_rec = n // s["sample_every"] + 1 if record else 1
        self._rec = [np.zeros((n_rec, w)) for w in (12, 6, 6, 6, 6, 6, 6, 6)]
        self._acc = new_accumulator()
        self._last_kp: np.ndarray | None = None
        acts = _actuators(opts.actuator, None)
        if len(acts) != 1:
            raise ValueError("ClosedLoopRollout takes one actuator")
        self._flim, self._tau, lag = _actuator_arrays(acts)
        self._ideal = acts[0].ideal
        kp0 = None
        if s["hold_start"]:
            if hold_gains is None:
                raise ValueError("start='hold' needs hold_gains=kp (the stiffness that holds the start pose)")
            kp0 = _gains("hold_gains", hold_gains)[None]
        else:
            kp0 = np.zeros((1, 6))
        x0, ok = _start_states(model, kp0, s, np.array([model.payload]), self._Fff[None], self._flim, lag)
        self.x = x0[0].copy()
        if not ok[0]:
            self._acc[_A_STATUS] = STATUS_NO_HOLD
        self._noiseL, self._noisedL = _noise(s, 1)
        self._Fhold = np.zeros(6)
        self._Lh = np.empty((n + 1, 6))
        self._dLh = np.empty((n + 1, 6))
        self._Ch = np.empty(n + 1)
        self.L = np.empty(6)
        self.dL = np.empty(6)
        self.F = np.empty(6)
        self.F_cmd = np.empty(6)
        self.k = 0  # coarse steps done
        self._started = False
        self._kargs_obs: tuple | None = None
        # the kernel's arguments that do not change during the rollout, packed once
        kpar = model.kernel_params()
        lo, hi = model.stroke
        self._kargs_mission = (s["Lr"], s["dLr"], self._Fff, s["pose"], s["const"])
        self._kargs_machine = (
            s["dt"], s["sample_every"], s["hold_every"], s["n_fine"], s["n_sub"], kpar.B, kpar.P, kpar.legp, kpar.mp, kpar.Ip, kpar.g,
            lo, hi, s["A"], s["dnorm"], None if self._ideal else self._flim[0], self._tau[0], s["delay"], self._noiseL[0], self._noisedL[0],
            self.record, *self._rec, self.L, self.dL, self.F, self.F_cmd,
        )  # fmt: skip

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
        self._advance_checked(kp6, kd6, steps)

    def _advance_checked(self, kp6: np.ndarray, kd6: np.ndarray, steps: int) -> None:
        """:meth:`advance` for gains already checked (6 finite gains >= 0 each, ``steps >= 1``,
        the rollout not done): the environments' hot path."""
        s = self.setup
        k_stop = min(self.k + steps, s["n_steps"])
        _advance(
            self.x, self._acc, self._Fhold, self._Lh, self._dLh, self._Ch, self.k, k_stop, self._started,
            *self._kargs_mission, kp6, kd6, *self._kargs_machine,
        )  # fmt: skip
        self._started = True
        self._last_kp = kp6
        self.k = k_stop if int(self._acc[_A_STATUS]) == STATUS_OK else int(round(self._acc[_A_T] / s["dt"]))

    def _advance_observe(self, action: np.ndarray, steps: int, env_args: tuple) -> tuple[int, np.ndarray, np.ndarray]:
        """The gain-schedule environment's step (:func:`_advance_observe`) on this rollout (not
        done, ``steps >= 1``; ``env_args`` = ``(c0, span, obs, obs_scale, rate_time, obs_clip,
        t_end)``, the same tuple every call): returns the action's flags (0; 1: clipped; 2: not
        finite, nothing done) and the gains."""
        if self._kargs_obs is None or self._kargs_obs[0] is not env_args:  # the fixed arguments, packed once
            if self.record:
                raise ValueError("_advance_observe does not record; use advance() on a recording rollout")
            c0, span, obs, obs_scale, rate_time, obs_clip, t_end = env_args
            refL, refdL, refF, refpose, const = self._kargs_mission
            (dt, sample_every, hold_every, n_fine, n_sub, B, P, legp, mp, Ip, g, lo, hi, A, dnorm, flim, tau, delay, noiseL, noisedL,
             _, rec, *_, L, dL, F, U) = self._kargs_machine  # fmt: skip
            fl = np.array([obs_scale, rate_time, obs_clip, t_end, dt, mp, lo, hi, A, tau], dtype=np.float64)
            it = np.array([const, sample_every, hold_every, n_fine, n_sub, delay], dtype=np.int64)
            self._kargs_obs = (env_args, (c0, span, obs, fl, it, self.x, self._acc, self._Fhold, self._Lh, self._dLh, self._Ch,
                                          refL, refdL, refF, refpose, B, P, legp, Ip, g, dnorm, flim, noiseL, noisedL, rec, L, dL, F, U))  # fmt: skip
        kp, kd = np.empty(6), np.empty(6)
        k_stop = min(self.k + steps, self.setup["n_steps"])
        k, flags = _advance_observe(action, kp, kd, self.k, k_stop, self._started, *self._kargs_obs[1])
        if flags != 2:
            self.k = k
            self._started = True
            self._last_kp = kp
        return flags, kp, kd

    def result(self) -> Trajectory:
        """The :class:`Trajectory` of the rollout so far (metrics final once ``done``)."""
        metrics = np.zeros((1, _N_METRICS))
        if int(self._acc[_A_STATUS]) == STATUS_NO_HOLD:
            metrics[0, _M_STATUS] = STATUS_NO_HOLD
            return _trajectory([r[None] for r in self._rec], metrics, 0, self.setup, False)
        centre = np.full((1, 6), np.nan)
        if self.setup["equilibrium_band"] and self._last_kp is not None:  # the gains that hold the end
            centre = _band_centres(self.model, self._last_kp[None], self.setup, np.array([self.model.payload]), self._Fff[None])
        _finalize(self._acc, self._Lh, self._Ch, self.k, self.dt, self.setup["A"], SETTLING_BAND, centre[0], metrics[0])
        rec = [r[None] for r in self._rec]
        return _trajectory(rec, metrics, 0, self.setup, self.record)
