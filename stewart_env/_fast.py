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
    """Caller-owned buffers of the right-hand side: ``M`` (6, 6), ``h`` (6,), ``work`` (2, 3, 3)."""

    M: np.ndarray
    h: np.ndarray
    work: np.ndarray


@njit(cache=True)
def new_scratch() -> Scratch:
    """Fresh scratch buffers."""
    return Scratch(np.empty((6, 6)), np.empty(6), np.empty((2, 3, 3)))


@njit(cache=True)
def closed_loop_rhs(x, Lr, dLr, Fff, kp, kd, Fhold, use_hold, machine, act, scratch, xdot, out):
    """``xdot = f(x)`` for state ``x = [q, qd]`` (or ``[q, qd, F]`` with an actuator lag) under
    the PD law (eq. 15) plus feed-forward, through the actuator.

    ``machine`` is a :class:`~stewart_env.model.KernelParams`; ``act`` an
    :class:`ActuatorParams` or ``None`` for the ideal actuator (``F = u``: numba compiles that
    specialisation without the actuator code); ``scratch`` a :class:`Scratch`; ``out`` a
    :class:`Legs` that receives the leg lengths, rates, applied forces and commands. The commanded
    force is ``u = Kp (Lr - L) + Kd (dLr - dL) + Fff`` (``Fhold`` if ``use_hold``). A real
    actuator saturates it at ``+-act.flim`` (``inf``: no limit); with ``act.tau > 0`` the applied
    force is the lagged state ``x[12:18]``, ``tau dF/dt = clip(u) - F``, otherwise
    ``F = clip(u)``. Returns a status code (``OK`` or ``FAIL_SINGULAR``).
    """
    B, P, legp, mp, Ip, g = machine.B, machine.P, machine.legp, machine.mp, machine.Ip, machine.g
    M, h, work = scratch.M, scratch.h, scratch.work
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
    # platform inertia in base axes: R Ip R^T
    Rm = ((R00, R01, R02), (R10, R11, R12), (R20, R21, R22))
    for a in range(3):
        for b in range(3):
            s = 0.0
            for c in range(3):
                for d in range(3):
                    s += Rm[a][c] * Ip[c, d] * Rm[b][d]
            M[3 + a, 3 + b] = s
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
    for i in range(6):
        Px, Py, Pz = P[i, 0], P[i, 1], P[i, 2]
        rx = R00 * Px + R01 * Py + R02 * Pz
        ry = R10 * Px + R11 * Py + R12 * Pz
        rz = R20 * Px + R21 * Py + R22 * Pz
        lx = x[0] + rx - B[i, 0]
        ly = x[1] + ry - B[i, 1]
        lz = x[2] + rz - B[i, 2]
        # velocity of the platform joint, and its acceleration at v_dot = 0 (kappa = w x (w x r))
        ldx = x[6] + wy * rz - wz * ry
        ldy = x[7] + wz * rx - wx * rz
        ldz = x[8] + wx * ry - wy * rx
        kx = wy * (ldz - x[8]) - wz * (ldy - x[7])
        ky = wz * (ldx - x[6]) - wx * (ldz - x[8])
        kz = wx * (ldy - x[7]) - wy * (ldx - x[6])
        rho2 = lx * lx + ly * ly
        rho = np.sqrt(rho2)
        L2 = rho2 + lz * lz
        Li = np.sqrt(L2)
        if not (rho > 1e-9 * Li):
            return FAIL_SINGULAR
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
        row = legp[i]
        ml, dl, mu, du = row[0], row[1], row[5], row[6]
        Ia = row[2] + row[7]
        Iy = row[3] + row[8]
        Iz = row[4] + row[9]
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
        # leg mass matrix in l_dot: cperp P_perp + m_u u u^T + Izz g g^T + Iy e e^T
        uu = (ux, uy, uz)
        gg = (gGx, gGy, 0.0)
        ee = (eEx, eEy, eEz)
        X = work[0]
        for a in range(3):
            for b in range(3):
                X[a, b] = (
                    (cperp if a == b else 0.0)
                    + (mu - cperp) * uu[a] * uu[b]
                    + Izz * gg[a] * gg[b]
                    + Iy * ee[a] * ee[b]
                )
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
        L[i] = Li
        dL[i] = Ld
        if use_hold:
            ui = Fhold[i]
        else:
            ui = kp[i] * (Lr[i] - Li) + kd[i] * (dLr[i] - Ld) + Fff[i]
        U[i] = ui
        if act is None:  # the ideal actuator: compiled without the actuator code (numba prunes the branch)
            Fi = ui
        else:
            flim, tau = act.flim, act.tau
            uc = min(max(ui, -flim), flim)
            if tau > 0.0:
                Fs = x[12 + i]
                xdot[12 + i] = (uc - Fs) / tau
                Fi = min(max(Fs, -flim), flim)
            else:
                Fi = uc
        F[i] = Fi
        # f = F u - c: the force the leg applies to the platform at its joint (c, evaluated at
        # l_ddot = kappa, already holds X kappa)
        fx = Fi * ux - cx
        fy = Fi * uy - cy
        fz = Fi * uz - cz
        h[0] -= fx
        h[1] -= fy
        h[2] -= fz
        h[3] -= ry * fz - rz * fy
        h[4] -= rz * fx - rx * fz
        h[5] -= rx * fy - ry * fx
        # M += S^T X S, S = [I, -[r]x]
        rr = (rx, ry, rz)
        # Y = X [r]x, where ([r]x)[b, c] = -eps_{bcd} r_d
        Y = work[1]
        for a in range(3):
            Y[a, 0] = X[a, 1] * rz - X[a, 2] * ry
            Y[a, 1] = X[a, 2] * rx - X[a, 0] * rz
            Y[a, 2] = X[a, 0] * ry - X[a, 1] * rx
        for a in range(3):
            for b in range(3):
                M[a, b] += X[a, b]
                M[a, 3 + b] -= Y[a, b]
                M[3 + b, a] -= Y[a, b]
        # -[r]x Y : row a of [r]x Y is r x (column entries)
        for b in range(3):
            c0, c1, c2 = Y[0, b], Y[1, b], Y[2, b]
            M[3, 3 + b] -= rr[1] * c2 - rr[2] * c1
            M[4, 3 + b] -= rr[2] * c0 - rr[0] * c2
            M[5, 3 + b] -= rr[0] * c1 - rr[1] * c0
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
