"""Allocation-free closed-loop right-hand side for the simulator's inner loop.

The same equations as :func:`stewart_env.dynamics.mass_matrix_bias` (tested equal to rounding),
written with scalars and caller-owned buffers so that one evaluation costs about a microsecond.
Simplifications used (exact): ``m_l Jl^T Jl + m_u Ju^T Ju = c P_perp + m_u u u^T`` and, because
the second joint axis ``a`` is a principal axis of the leg, ``W^T I W = I_zz g g^T + I_y e e^T``.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from numba import njit

OK = 0
FAIL_SINGULAR = 1


class KernelParams(NamedTuple):
    """A :class:`StewartModel` as the compiled kernels take it (see :meth:`StewartModel.kernel_params`)."""

    B: np.ndarray
    P: np.ndarray
    legp: np.ndarray
    mp: float
    Ip: np.ndarray
    g: np.ndarray
    lo: float  # the stroke: leg lengths outside [lo, hi] end a rollout
    hi: float


class ActuatorParams(NamedTuple):
    """A real actuator as the kernels take it: force limit ``flim`` (N, ``inf``: none) and force
    lag ``tau`` (s, 0: none). An ideal actuator is ``None`` (its own compiled specialisation).
    With arrays of N values it is a batch's actuators (row ``n``, or row 0 where one is shared)."""

    flim: float
    tau: float


class Legs(NamedTuple):
    """The legs at an evaluated state: lengths ``L``, rates ``dL``, applied forces ``F`` and
    commanded forces ``U`` (each (6,), or (N, 6) for a batch)."""

    L: np.ndarray
    dL: np.ndarray
    F: np.ndarray
    U: np.ndarray


class Scratch(NamedTuple):
    """Caller-owned buffers of the right-hand side: ``M`` (6, 6; its lower triangle ends as the
    Cholesky factor of the mass matrix), ``h`` (6,) and ``lanes``, the
    legs' quantities in rows of :data:`LANES` doubles (the leg innermost)."""

    M: np.ndarray
    h: np.ndarray
    lanes: np.ndarray


#: The six legs are evaluated side by side in SIMD lanes, padded to a whole number of vectors;
#: lanes 6 and 7 repeat leg 0 and what they compute is not used. The rows of ``Scratch.lanes``:
LANES = 8
_PX, _PY, _PZ, _BX, _BY, _BZ = 0, 1, 2, 3, 4, 5  # the joints
_ML, _DL, _MU, _DU, _IA, _IY, _IZ = 6, 7, 8, 9, 10, 11, 12  # the leg bodies
_KP, _KD, _LR, _DLR, _FF, _FH, _FS = 13, 14, 15, 16, 17, 18, 19  # the controller, the lag state
_OL, _ODL, _OU, _OF, _OLAG, _OSING = 20, 21, 22, 23, 24, 25  # per-leg outputs, a singular flag
_DH = 26  # 6 rows: what each leg subtracts from the bias h
_DM = 32  # 36 rows: what each leg subtracts from M (row-major)
_N_ROWS = 68


@njit(cache=True)
def new_scratch(machine) -> Scratch:
    """Fresh scratch buffers for the right-hand side of ``machine`` (a :class:`KernelParams`),
    whose joints and leg bodies they hold in lanes."""
    W = np.zeros(_N_ROWS * LANES)
    B, P, legp = machine.B, machine.P, machine.legp
    for j in range(LANES):
        i = j if j < 6 else 0
        W[_PX * LANES + j], W[_PY * LANES + j], W[_PZ * LANES + j] = P[i, 0], P[i, 1], P[i, 2]
        W[_BX * LANES + j], W[_BY * LANES + j], W[_BZ * LANES + j] = B[i, 0], B[i, 1], B[i, 2]
        row = legp[i]
        W[_ML * LANES + j], W[_DL * LANES + j], W[_MU * LANES + j], W[_DU * LANES + j] = row[0], row[1], row[5], row[6]
        W[_IA * LANES + j], W[_IY * LANES + j], W[_IZ * LANES + j] = row[2] + row[7], row[3] + row[8], row[4] + row[9]
    return Scratch(np.empty((6, 6)), np.empty(6), W)


# ``_nrt=False``: compiled without reference counting. The function allocates nothing and its
# callers hold every array it is given, so the counts taken and dropped per call (an atomic
# update per array argument, about a sixth of an evaluation) buy nothing.
@njit(cache=True, error_model="numpy", _nrt=False)
def closed_loop_rhs(x, refL, refdL, Fff, row, kp, kd, Fhold, use_hold, machine, act, scratch, xdot, out):
    """``xdot = f(x)`` for state ``x = [q, qd]`` (or ``[q, qd, F]`` with an actuator lag) under
    the PD law (eq. 15) plus feed-forward, through the actuator.

    ``machine`` is a :class:`~stewart_env.model.KernelParams`; ``act`` an
    :class:`ActuatorParams` or ``None`` for the ideal actuator (``F = u``: numba compiles that
    specialisation without the actuator code); ``scratch`` a :class:`Scratch` from
    ``new_scratch(machine)`` of the same machine; ``out`` a
    :class:`Legs` that receives the leg lengths, rates, applied forces and commands. The commanded
    force is ``u = Kp (Lr - L) + Kd (dLr - dL) + Fff`` (``Fhold`` if ``use_hold``), with the
    references ``Lr``, ``dLr`` and the feed-forward ``Fff`` read from row ``row`` of the tables
    ``refL``, ``refdL`` and ``Fff`` (a row index rather than the row itself: a row view would cost
    a reference count taken and dropped per table and evaluation: 4 % of a rollout). A real
    actuator saturates it at ``+-act.flim`` (``inf``: no limit); with ``act.tau > 0`` the applied
    force is the lagged state ``x[12:18]``, ``tau dF/dt = clip(u) - F``, otherwise
    ``F = clip(u)``. Returns a status code (``OK`` or ``FAIL_SINGULAR``).
    """
    mp, Ip, g = machine.mp, machine.Ip, machine.g
    M, h, W = scratch.M, scratch.h, scratch.lanes  # W: the joints and leg bodies already in lanes
    L, dL, F, U = out.L, out.dL, out.F, out.U
    ph, th, ps = x[3], x[4], x[5]
    cph, sph = np.cos(ph), np.sin(ph)
    cth, sth = np.cos(th), np.sin(th)
    cps, sps = np.cos(ps), np.sin(ps)
    R00 = cth * cps
    R01 = sph * sth * cps - cph * sps
    R02 = cph * sth * cps + sph * sps
    R10 = cth * sps
    R11 = sph * sth * sps + cph * cps
    R12 = cph * sth * sps - sph * cps
    R20 = -sth
    R21 = sph * cth
    R22 = cph * cth
    phd, thd, psd = x[9], x[10], x[11]
    # omega = E qd_ang (base frame)
    wx = cth * cps * phd - sps * thd
    wy = cth * sps * phd + cps * thd
    wz = -sth * phd + psd
    # platform inertia in base axes: R Ip R^T, entry (a, b) the sum over (c, d) of (R[a, c] Ip[c, d]) R[b, d]
    # (each product R[a, c] Ip[c, d] made once for the three entries of row a)
    Rm = ((R00, R01, R02), (R10, R11, R12), (R20, R21, R22))
    for a in range(3):
        s0 = 0.0
        s1 = 0.0
        s2 = 0.0
        for c in range(3):
            for d in range(3):
                p = Rm[a][c] * Ip[c, d]
                s0 += p * Rm[0][d]
                s1 += p * Rm[1][d]
                s2 += p * Rm[2][d]
        M[3 + a, 3] = s0
        M[3 + a, 4] = s1
        M[3 + a, 5] = s2
    for a in range(3):
        for b in range(6):
            M[a, b] = 0.0
            M[b, a] = 0.0
        M[a, a] = mp
    Iwx = M[3, 3] * wx + M[3, 4] * wy + M[3, 5] * wz
    Iwy = M[4, 3] * wx + M[4, 4] * wy + M[4, 5] * wz
    Iwz = M[5, 3] * wx + M[5, 4] * wy + M[5, 5] * wz
    h[0] = -mp * g[0]
    h[1] = -mp * g[1]
    h[2] = -mp * g[2]
    h[3] = wy * Iwz - wz * Iwy
    h[4] = wz * Iwx - wx * Iwz
    h[5] = wx * Iwy - wy * Iwx
    gx, gy, gz = g[0], g[1], g[2]
    x0, x1, x2, x6, x7, x8 = x[0], x[1], x[2], x[6], x[7], x[8]
    lagged = False
    if act is not None:
        lagged = act.tau > 0.0
    # the controller's inputs in lanes (lanes 6 and 7 repeat leg 0; what they compute is not used)
    for j in range(LANES):
        i = j if j < 6 else 0
        W[_KP * LANES + j], W[_KD * LANES + j], W[_FF * LANES + j], W[_FH * LANES + j] = kp[i], kd[i], Fff[row, i], Fhold[i]
        W[_LR * LANES + j], W[_DLR * LANES + j] = refL[row, i], refdL[row, i]
        W[_FS * LANES + j] = x[12 + i] if lagged else 0.0
    # every leg at once (a loop over the lanes that LLVM turns into vector instructions)
    for j in range(LANES):
        Px, Py, Pz = W[_PX * LANES + j], W[_PY * LANES + j], W[_PZ * LANES + j]
        rx = R00 * Px + R01 * Py + R02 * Pz
        ry = R10 * Px + R11 * Py + R12 * Pz
        rz = R20 * Px + R21 * Py + R22 * Pz
        lx = x0 + rx - W[_BX * LANES + j]
        ly = x1 + ry - W[_BY * LANES + j]
        lz = x2 + rz - W[_BZ * LANES + j]
        # velocity of the platform joint, and its acceleration at v_dot = 0 (kappa = w x (w x r))
        ldx = x6 + wy * rz - wz * ry
        ldy = x7 + wz * rx - wx * rz
        ldz = x8 + wx * ry - wy * rx
        kx = wy * (ldz - x8) - wz * (ldy - x7)
        ky = wz * (ldx - x6) - wx * (ldz - x8)
        kz = wx * (ldy - x7) - wy * (ldx - x6)
        rho2 = lx * lx + ly * ly
        rho = np.sqrt(rho2)
        L2 = rho2 + lz * lz
        Li = np.sqrt(L2)
        W[_OSING * LANES + j] = 0.0 if rho > 1e-9 * Li else 1.0  # a singular leg (or a NaN) fails the call
        ux, uy, uz = lx / Li, ly / Li, lz / Li
        Ld = ux * ldx + uy * ldy + uz * ldz
        udx, udy, udz = (ldx - Ld * ux) / Li, (ldy - Ld * uy) / Li, (ldz - Ld * uz) / Li
        rhod = (lx * ldx + ly * ldy) / rho
        Gd = (lx * ldy - ly * ldx) / rho2
        ed = (rho * ldz - lz * rhod) / L2
        cG, sG = lx / rho, ly / rho
        # leg angular velocity (eq. 11) and the velocity-product angular acceleration
        wlx, wly, wlz = ed * sG, -ed * cG, Gd
        Ldd0 = ux * kx + uy * ky + uz * kz + (ldx * ldx + ldy * ldy + ldz * ldz - Ld * Ld) / Li
        uddx = (kx - Ldd0 * ux - 2.0 * Ld * udx) / Li
        uddy = (ky - Ldd0 * uy - 2.0 * Ld * udy) / Li
        uddz = (kz - Ldd0 * uz - 2.0 * Ld * udz) / Li
        rhodd = (ldx * ldx + ldy * ldy + lx * kx + ly * ky) / rho - rhod * rhod / rho
        Gdd = (lx * ky - ly * kx) / rho2 - 2.0 * Gd * rhod / rho
        edd = (rho * kz - lz * rhodd) / L2 - 2.0 * ed * Ld / Li
        a0x = edd * sG + ed * Gd * cG
        a0y = -edd * cG + ed * Gd * sG
        a0z = Gdd
        ml, dl, mu, du = W[_ML * LANES + j], W[_DL * LANES + j], W[_MU * LANES + j], W[_DU * LANES + j]
        Ia, Iy, Iz = W[_IA * LANES + j], W[_IY * LANES + j], W[_IZ * LANES + j]
        # leg axes: u, y = [-sG, cG, 0], z = u x y
        yx, yy = -sG, cG
        zx, zy, zz = -uz * cG, -uz * sG, ux * cG + uy * sG
        cl = dl / Li
        cu = (Li - du) / Li
        cperp = ml * cl * cl + mu * cu * cu
        # W = e_z g^T + a e^T with g = grad Gamma, e = grad eps (a = -y)
        gGx, gGy = -ly / rho2, lx / rho2
        eEx, eEy, eEz = -lz * lx / (rho * L2), -lz * ly / (rho * L2), rho / L2
        Izz = Ia * uz * uz + Iz * zz * zz
        # leg mass matrix in l_dot: X = cperp P_perp + m_u u u^T + Izz g g^T + Iy e e^T
        mc = mu - cperp
        X00 = cperp + mc * ux * ux + Izz * gGx * gGx + Iy * eEx * eEx
        X01 = 0.0 + mc * ux * uy + Izz * gGx * gGy + Iy * eEx * eEy
        X02 = 0.0 + mc * ux * uz + Izz * gGx * 0.0 + Iy * eEx * eEz
        X10 = 0.0 + mc * uy * ux + Izz * gGy * gGx + Iy * eEy * eEx
        X11 = cperp + mc * uy * uy + Izz * gGy * gGy + Iy * eEy * eEy
        X12 = 0.0 + mc * uy * uz + Izz * gGy * 0.0 + Iy * eEy * eEz
        X20 = 0.0 + mc * uz * ux + Izz * 0.0 * gGx + Iy * eEz * eEx
        X21 = 0.0 + mc * uz * uy + Izz * 0.0 * gGy + Iy * eEz * eEy
        X22 = cperp + mc * uz * uz + Izz * 0.0 * 0.0 + Iy * eEz * eEz
        # bias: ml Jl^T (a_l0 - g) + mu Ju^T (a_u0 - g) + W^T (I a0 + wl x I wl)
        alx, aly, alz = dl * uddx - gx, dl * uddy - gy, dl * uddz - gz
        aux = Ldd0 * ux + 2.0 * Ld * udx + (Li - du) * uddx - gx
        auy = Ldd0 * uy + 2.0 * Ld * udy + (Li - du) * uddy - gy
        auz = Ldd0 * uz + 2.0 * Ld * udz + (Li - du) * uddz - gz
        ual = ux * alx + uy * aly + uz * alz
        uau = ux * aux + uy * auy + uz * auz
        cx = ml * cl * (alx - ual * ux) + mu * (uau * ux + cu * (aux - uau * ux))
        cy = ml * cl * (aly - ual * uy) + mu * (uau * uy + cu * (auy - uau * uy))
        cz = ml * cl * (alz - ual * uz) + mu * (uau * uz + cu * (auz - uau * uz))
        # leg inertia (both bodies) in base axes applied to vectors
        uw = ux * wlx + uy * wly + uz * wlz
        yw = yx * wlx + yy * wly
        zw = zx * wlx + zy * wly + zz * wlz
        Ilx = Ia * uw * ux + Iy * yw * yx + Iz * zw * zx
        Ily = Ia * uw * uy + Iy * yw * yy + Iz * zw * zy
        Ilz = Ia * uw * uz + Iz * zw * zz
        ua0 = ux * a0x + uy * a0y + uz * a0z
        ya0 = yx * a0x + yy * a0y
        za0 = zx * a0x + zy * a0y + zz * a0z
        tx = Ia * ua0 * ux + Iy * ya0 * yx + Iz * za0 * zx + (wly * Ilz - wlz * Ily)
        ty = Ia * ua0 * uy + Iy * ya0 * yy + Iz * za0 * zy + (wlz * Ilx - wlx * Ilz)
        tz = Ia * ua0 * uz + Iz * za0 * zz + (wlx * Ily - wly * Ilx)
        tZ = tz  # e_z . t
        tA = sG * tx - cG * ty  # a . t
        cx += gGx * tZ + eEx * tA
        cy += gGy * tZ + eEy * tA
        cz += eEz * tA
        # actuator force: PD (eq. 15) + feed-forward, or the held command, through the actuator
        if use_hold:
            ui = W[_FH * LANES + j]
        else:
            ui = W[_KP * LANES + j] * (W[_LR * LANES + j] - Li) + W[_KD * LANES + j] * (W[_DLR * LANES + j] - Ld) + W[_FF * LANES + j]
        if act is None:  # the ideal actuator: compiled without the actuator code (numba prunes the branch)
            Fi = ui
        else:
            flim, tau = act.flim, act.tau
            uc = min(max(ui, -flim), flim)
            Fs = W[_FS * LANES + j]
            W[_OLAG * LANES + j] = (uc - Fs) / tau  # read only with a lag (tau > 0)
            Fi = min(max(Fs, -flim), flim) if lagged else uc
        W[_OL * LANES + j] = Li
        W[_ODL * LANES + j] = Ld
        W[_OU * LANES + j] = ui
        W[_OF * LANES + j] = Fi
        # f = F u - c: the force the leg applies to the platform at its joint (c, evaluated at
        # l_ddot = kappa, already holds X kappa); h -= [f, r x f]
        fx = Fi * ux - cx
        fy = Fi * uy - cy
        fz = Fi * uz - cz
        W[(_DH + 0) * LANES + j] = fx
        W[(_DH + 1) * LANES + j] = fy
        W[(_DH + 2) * LANES + j] = fz
        W[(_DH + 3) * LANES + j] = ry * fz - rz * fy
        W[(_DH + 4) * LANES + j] = rz * fx - rx * fz
        W[(_DH + 5) * LANES + j] = rx * fy - ry * fx
        # M += S^T X S, S = [I, -[r]x], as the entries to subtract (the lower triangle: all that
        # the Cholesky factorisation reads): Y = X [r]x, where ([r]x)[b, c] = -eps_{bcd} r_d;
        # -[r]x Y, row a of [r]x Y being r x (column entries)
        Y00, Y01, Y02 = X01 * rz - X02 * ry, X02 * rx - X00 * rz, X00 * ry - X01 * rx
        Y10, Y11, Y12 = X11 * rz - X12 * ry, X12 * rx - X10 * rz, X10 * ry - X11 * rx
        Y20, Y21, Y22 = X21 * rz - X22 * ry, X22 * rx - X20 * rz, X20 * ry - X21 * rx
        W[(_DM + 0) * LANES + j] = -X00
        W[(_DM + 6) * LANES + j], W[(_DM + 7) * LANES + j] = -X10, -X11
        W[(_DM + 12) * LANES + j], W[(_DM + 13) * LANES + j], W[(_DM + 14) * LANES + j] = -X20, -X21, -X22
        W[(_DM + 18) * LANES + j], W[(_DM + 24) * LANES + j], W[(_DM + 30) * LANES + j] = Y00, Y01, Y02
        W[(_DM + 19) * LANES + j], W[(_DM + 25) * LANES + j], W[(_DM + 31) * LANES + j] = Y10, Y11, Y12
        W[(_DM + 20) * LANES + j], W[(_DM + 26) * LANES + j], W[(_DM + 32) * LANES + j] = Y20, Y21, Y22
        W[(_DM + 21) * LANES + j] = ry * Y20 - rz * Y10
        W[(_DM + 27) * LANES + j] = rz * Y00 - rx * Y20
        W[(_DM + 28) * LANES + j] = rz * Y01 - rx * Y21
        W[(_DM + 33) * LANES + j] = rx * Y10 - ry * Y00
        W[(_DM + 34) * LANES + j] = rx * Y11 - ry * Y01
        W[(_DM + 35) * LANES + j] = rx * Y12 - ry * Y02
    # the legs' outputs, up to the first singular one (what a leg-by-leg loop would have written)
    n_ok = 6
    for i in range(6):
        if W[_OSING * LANES + i] != 0.0:
            n_ok = i
            break
    for i in range(n_ok):
        L[i] = W[_OL * LANES + i]
        dL[i] = W[_ODL * LANES + i]
        U[i] = W[_OU * LANES + i]
        F[i] = W[_OF * LANES + i]
        if lagged:
            xdot[12 + i] = W[_OLAG * LANES + i]
    if n_ok < 6:
        return FAIL_SINGULAR
    # the legs' sums: each entry's subtractions in leg order, as a leg-by-leg loop makes them
    for r in range(6):
        a = h[r]
        for i in range(6):
            a -= W[(_DH + r) * LANES + i]
        h[r] = a
    for r in range(6):
        for c in range(r + 1):
            a = M[r, c]
            for i in range(6):
                a -= W[(_DM + 6 * r + c) * LANES + i]
            M[r, c] = a
    # solve M v_dot = -h (h now holds bias minus leg forces) by Cholesky, in place in M
    for j in range(6):
        s = M[j, j]
        for k in range(j):
            s -= M[j, k] * M[j, k]
        if not (s > 0.0):
            return FAIL_SINGULAR
        d = np.sqrt(s)
        M[j, j] = d
        for i2 in range(j + 1, 6):
            t = M[i2, j]
            for k in range(j):
                t -= M[i2, k] * M[j, k]
            M[i2, j] = t / d
    for i2 in range(6):
        s = -h[i2]
        for k in range(i2):
            s -= M[i2, k] * h[k]
        h[i2] = s / M[i2, i2]
    for i2 in range(5, -1, -1):
        s = h[i2]
        for k in range(i2 + 1, 6):
            s -= M[k, i2] * h[k]
        h[i2] = s / M[i2, i2]
    # pose accelerations: qdd_ang = E^-1 (alpha - Edot qd_ang)
    b0 = h[3] - (phd * (-sth * thd * cps - cth * sps * psd) - thd * cps * psd)
    b1 = h[4] - (phd * (-sth * thd * sps + cth * cps * psd) - thd * sps * psd)
    b2 = h[5] - (-phd * cth * thd)
    if not (abs(cth) > 1e-9):
        return FAIL_SINGULAR
    phdd = (cps * b0 + sps * b1) / cth
    for k in range(6):
        xdot[k] = x[6 + k]
    xdot[6] = h[0]
    xdot[7] = h[1]
    xdot[8] = h[2]
    xdot[9] = phdd
    xdot[10] = -sps * b0 + cps * b1
    xdot[11] = b2 + sth * phdd
    return OK
