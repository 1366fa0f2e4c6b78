"""The closed-loop right-hand side, written once: pure functions over scalars, inlined into both
compiled kernels.

The scalar kernel (:func:`stewart_env._fast.closed_loop_rhs`) evaluates one rollout with its six
legs side by side in SIMD lanes; the block kernel (:func:`stewart_env._block.rhs_block`) evaluates
a block of rollouts side by side, a leg at a time. Both call the functions here inside their lane
loops and differ only in where they load and store the values. The functions are compiled with
``inline="always"`` (numba inlines their IR into the caller, so LLVM sees one loop body and
vectorises it as before) and take and return plain tuples of floats. Every operation is in one
order, so both kernels give the same numbers to the bit.

The equations are those of :func:`stewart_env.dynamics.mass_matrix_bias` (the Newton-Euler model
of the plate and the six two-body legs, eqs. 1-14), with two exact simplifications:
``m_l Jl^T Jl + m_u Ju^T Ju = c P_perp + m_u u u^T`` and, because the second joint axis ``a`` is a
principal axis of the leg, ``W^T I W = I_zz g g^T + I_y e e^T``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

_INLINE = dict(cache=True, inline="always", error_model="numpy")


@njit(**_INLINE)
def platform_frame(ph, th, ps, phd, thd, psd):
    """The rotation ``R`` (9 entries, row-major) of ZYX Euler angles ``(ph, th, ps)``, the angular
    velocity ``w = E qd_ang`` (base frame) and ``(cos th, sin th, cos ps, sin ps)``."""
    cph, sph = np.cos(ph), np.sin(ph)
    cth, sth = np.cos(th), np.sin(th)
    cps, sps = np.cos(ps), np.sin(ps)
    R = (
        cth * cps, sph * sth * cps - cph * sps, cph * sth * cps + sph * sps,
        cth * sps, sph * sth * sps + cph * cps, cph * sth * sps - sph * cps,
        -sth, sph * cth, cph * cth,
    )  # fmt: skip
    w = (cth * cps * phd - sps * thd, cth * sps * phd + cps * thd, -sth * phd + psd)
    return R, w, (cth, sth, cps, sps)


@njit(**_INLINE)
def _inertia_entry(Ra, I, Rb):
    # (R I R^T)[a, b] of rows Ra, Rb of R: the products R[a, c] I[c, d] R[b, d] summed in the order (c, d)
    s = 0.0
    s += Ra[0] * I[0] * Rb[0]
    s += Ra[0] * I[1] * Rb[1]
    s += Ra[0] * I[2] * Rb[2]
    s += Ra[1] * I[3] * Rb[0]
    s += Ra[1] * I[4] * Rb[1]
    s += Ra[1] * I[5] * Rb[2]
    s += Ra[2] * I[6] * Rb[0]
    s += Ra[2] * I[7] * Rb[1]
    s += Ra[2] * I[8] * Rb[2]
    return s


@njit(**_INLINE)
def platform_inertia(R, I):
    """``R I R^T``, the plate's inertia in base axes (9 entries, row-major), of ``R`` and the body
    inertia ``I`` (9 entries each)."""
    R0, R1, R2 = (R[0], R[1], R[2]), (R[3], R[4], R[5]), (R[6], R[7], R[8])
    return (
        _inertia_entry(R0, I, R0), _inertia_entry(R0, I, R1), _inertia_entry(R0, I, R2),
        _inertia_entry(R1, I, R0), _inertia_entry(R1, I, R1), _inertia_entry(R1, I, R2),
        _inertia_entry(R2, I, R0), _inertia_entry(R2, I, R1), _inertia_entry(R2, I, R2),
    )  # fmt: skip


@njit(**_INLINE)
def platform_bias(mp, g, Iw, w):
    """The plate's bias ``h = [-mp g, w x (I w)]`` (6 entries) for its inertia in base axes ``Iw``
    (9 entries) and angular velocity ``w``."""
    wx, wy, wz = w
    Iwx = Iw[0] * wx + Iw[1] * wy + Iw[2] * wz
    Iwy = Iw[3] * wx + Iw[4] * wy + Iw[5] * wz
    Iwz = Iw[6] * wx + Iw[7] * wy + Iw[8] * wz
    return (-mp * g[0], -mp * g[1], -mp * g[2], wy * Iwz - wz * Iwy, wz * Iwx - wx * Iwz, wx * Iwy - wy * Iwx)


@njit(**_INLINE)
def leg_terms(q, v, R, w, P, B, body, g):
    """One leg at the plate state: position ``q = (x, y, z)``, velocity ``v``, rotation ``R`` and
    angular velocity ``w``; platform joint ``P`` (plate frame) and base joint ``B``; the leg's
    bodies ``body = (m_l, d_l, m_u, d_u, I_a, I_y, I_z)`` (the two bodies' inertias summed); gravity
    ``g``.

    Returns ``(singular, L, dL, u, c, r, X)``: whether the leg is singular (vertical, or a NaN),
    its length and rate, its unit vector ``u``, the force ``c`` (3) it needs at ``l_ddot = kappa``
    (its inertia and gravity), the arm ``r = R P`` and ``X`` (9, row-major), its mass matrix in the
    joint's acceleration. The leg applies ``f = F u - c`` to the plate at ``r``."""
    x0, x1, x2 = q
    x6, x7, x8 = v
    wx, wy, wz = w
    Px, Py, Pz = P
    ml, dl, mu, du, Ia, Iy, Iz = body
    gx, gy, gz = g
    rx = R[0] * Px + R[1] * Py + R[2] * Pz
    ry = R[3] * Px + R[4] * Py + R[5] * Pz
    rz = R[6] * Px + R[7] * Py + R[8] * Pz
    lx = x0 + rx - B[0]
    ly = x1 + ry - B[1]
    lz = x2 + rz - B[2]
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
    singular = not (rho > 1e-9 * Li)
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
    X = (
        cperp + mc * ux * ux + Izz * gGx * gGx + Iy * eEx * eEx,
        0.0 + mc * ux * uy + Izz * gGx * gGy + Iy * eEx * eEy,
        0.0 + mc * ux * uz + Izz * gGx * 0.0 + Iy * eEx * eEz,
        0.0 + mc * uy * ux + Izz * gGy * gGx + Iy * eEy * eEx,
        cperp + mc * uy * uy + Izz * gGy * gGy + Iy * eEy * eEy,
        0.0 + mc * uy * uz + Izz * gGy * 0.0 + Iy * eEy * eEz,
        0.0 + mc * uz * ux + Izz * 0.0 * gGx + Iy * eEz * eEx,
        0.0 + mc * uz * uy + Izz * 0.0 * gGy + Iy * eEz * eEy,
        cperp + mc * uz * uz + Izz * 0.0 * 0.0 + Iy * eEz * eEz,
    )  # fmt: skip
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
    tA = sG * tx - cG * ty  # a . t
    cx += gGx * tz + eEx * tA
    cy += gGy * tz + eEy * tA
    cz += eEz * tA
    return singular, Li, Ld, (ux, uy, uz), (cx, cy, cz), (rx, ry, rz), X


@njit(**_INLINE)
def pd_command(hold, F_hold, kp, kd, L_ref, dL_ref, F_ff, L, dL):
    """The commanded force of one leg: the PD law (eq. 15) plus feed-forward, or the held
    command ``F_hold`` of a sampled controller (``hold``)."""
    if hold:
        return F_hold
    return kp * (L_ref - L) + kd * (dL_ref - dL) + F_ff


@njit(**_INLINE)
def actuator_force(u, F_state, flim, tau, saturate, lagged):
    """``(F, dF/dt)``: the force an actuator applies for command ``u``. ``saturate``: clipped at
    ``+-flim`` (``inf``: no limit); ``lagged``: the force is the lag state ``F_state``, clipped at
    ``+-flim`` too (a guard: with ``tau >= dt`` and a command held over the step RK4 keeps the state
    inside the limits), ``tau dF/dt = clip(u) - F`` (its rate is 0.0 otherwise, and meaningless
    where ``tau`` is 0)."""
    uc = min(max(u, -flim), flim) if saturate else u
    F = uc
    rate = 0.0
    if lagged:
        rate = (uc - F_state) / tau
        if tau > 0.0:
            F = min(max(F_state, -flim), flim)
    return F, rate


@njit(**_INLINE)
def leg_wrench(F, u, c, r):
    """What one leg subtracts from the plate's bias: ``[f, r x f]`` with ``f = F u - c`` (6 entries)."""
    fx = F * u[0] - c[0]
    fy = F * u[1] - c[1]
    fz = F * u[2] - c[2]
    rx, ry, rz = r
    return (fx, fy, fz, ry * fz - rz * fy, rz * fx - rx * fz, rx * fy - ry * fx)


@njit(**_INLINE)
def leg_mass_terms(X, r):
    """What one leg subtracts from the plate's mass matrix, ``-(S^T X S)`` with ``S = [I, -[r]x]``:
    its lower triangle (all that the Cholesky factorisation reads), row by row (21 entries)."""
    X00, X01, X02, X10, X11, X12, X20, X21, X22 = X
    rx, ry, rz = r
    # Y = X [r]x, where ([r]x)[b, c] = -eps_{bcd} r_d; -[r]x Y, row a of [r]x Y being r x (column entries)
    Y00, Y01, Y02 = X01 * rz - X02 * ry, X02 * rx - X00 * rz, X00 * ry - X01 * rx
    Y10, Y11, Y12 = X11 * rz - X12 * ry, X12 * rx - X10 * rz, X10 * ry - X11 * rx
    Y20, Y21, Y22 = X21 * rz - X22 * ry, X22 * rx - X20 * rz, X20 * ry - X21 * rx
    return (
        -X00,
        -X10, -X11,
        -X20, -X21, -X22,
        Y00, Y10, Y20, ry * Y20 - rz * Y10,
        Y01, Y11, Y21, rz * Y00 - rx * Y20, rz * Y01 - rx * Y21,
        Y02, Y12, Y22, rx * Y10 - ry * Y00, rx * Y11 - ry * Y01, rx * Y12 - ry * Y02,
    )  # fmt: skip


@njit(**_INLINE)
def platform_mass(mp, Iw):
    """The plate's own mass matrix in ``v_dot = [a, alpha]``: ``diag(mp, mp, mp)`` and its inertia
    in base axes ``Iw`` (9 entries); the lower triangle, row by row (21 entries)."""
    return (
        mp,
        0.0, mp,
        0.0, 0.0, mp,
        0.0, 0.0, 0.0, Iw[0],
        0.0, 0.0, 0.0, Iw[3], Iw[4],
        0.0, 0.0, 0.0, Iw[6], Iw[7], Iw[8],
    )  # fmt: skip


@njit(**_INLINE)
def store6(buf, base, stride, t):
    """``buf[base + stride * e] = t[e]`` for the 6 entries of ``t`` (written out: a tuple indexed
    in a loop would be a stack array in the caller's lane loop, which LLVM then cannot vectorise)."""
    buf[base] = t[0]
    buf[base + stride] = t[1]
    buf[base + 2 * stride] = t[2]
    buf[base + 3 * stride] = t[3]
    buf[base + 4 * stride] = t[4]
    buf[base + 5 * stride] = t[5]


@njit(**_INLINE)
def subtract6(buf, base, stride, t):
    """``buf[base + stride * e] -= t[e]`` for the 6 entries of ``t``."""
    buf[base] -= t[0]
    buf[base + stride] -= t[1]
    buf[base + 2 * stride] -= t[2]
    buf[base + 3 * stride] -= t[3]
    buf[base + 4 * stride] -= t[4]
    buf[base + 5 * stride] -= t[5]


@njit(**_INLINE)
def store_tri(buf, base, stride, t):
    """:func:`store6` for a lower triangle's 21 entries."""
    store6(buf, base, stride, (t[0], t[1], t[2], t[3], t[4], t[5]))
    store6(buf, base + 6 * stride, stride, (t[6], t[7], t[8], t[9], t[10], t[11]))
    store6(buf, base + 12 * stride, stride, (t[12], t[13], t[14], t[15], t[16], t[17]))
    buf[base + 18 * stride] = t[18]
    buf[base + 19 * stride] = t[19]
    buf[base + 20 * stride] = t[20]


@njit(**_INLINE)
def subtract_tri(buf, base, stride, t):
    """:func:`subtract6` for a lower triangle's 21 entries."""
    subtract6(buf, base, stride, (t[0], t[1], t[2], t[3], t[4], t[5]))
    subtract6(buf, base + 6 * stride, stride, (t[6], t[7], t[8], t[9], t[10], t[11]))
    subtract6(buf, base + 12 * stride, stride, (t[12], t[13], t[14], t[15], t[16], t[17]))
    buf[base + 18 * stride] -= t[18]
    buf[base + 19 * stride] -= t[19]
    buf[base + 20 * stride] -= t[20]


@njit(**_INLINE)
def load_tri(buf, base, stride):
    """The 21 entries of a lower triangle stored at ``buf[base + stride * e]``, as a tuple."""
    return (
        buf[base], buf[base + stride], buf[base + 2 * stride], buf[base + 3 * stride], buf[base + 4 * stride],
        buf[base + 5 * stride], buf[base + 6 * stride], buf[base + 7 * stride], buf[base + 8 * stride],
        buf[base + 9 * stride], buf[base + 10 * stride], buf[base + 11 * stride], buf[base + 12 * stride],
        buf[base + 13 * stride], buf[base + 14 * stride], buf[base + 15 * stride], buf[base + 16 * stride],
        buf[base + 17 * stride], buf[base + 18 * stride], buf[base + 19 * stride], buf[base + 20 * stride],
    )  # fmt: skip


@njit(**_INLINE)
def solve_accelerations(M, h):
    """``v_dot = M^-1 (-h)`` for the plate's mass matrix ``M`` (its lower triangle, 21 entries row
    by row) and bias ``h`` (6), by Cholesky. Returns ``(ok, v_dot)``; ``ok`` is False when ``M``
    is not positive definite (``v_dot`` is then meaningless)."""
    ok = True
    # the factor, column by column (each pivot's sum in the order k = 0 .. j - 1)
    s = M[0]
    ok &= s > 0.0
    L00 = np.sqrt(s)
    L10, L20, L30, L40, L50 = M[1] / L00, M[3] / L00, M[6] / L00, M[10] / L00, M[15] / L00
    s = M[2] - L10 * L10
    ok &= s > 0.0
    L11 = np.sqrt(s)
    L21 = (M[4] - L20 * L10) / L11
    L31 = (M[7] - L30 * L10) / L11
    L41 = (M[11] - L40 * L10) / L11
    L51 = (M[16] - L50 * L10) / L11
    s = M[5] - L20 * L20 - L21 * L21
    ok &= s > 0.0
    L22 = np.sqrt(s)
    L32 = (M[8] - L30 * L20 - L31 * L21) / L22
    L42 = (M[12] - L40 * L20 - L41 * L21) / L22
    L52 = (M[17] - L50 * L20 - L51 * L21) / L22
    s = M[9] - L30 * L30 - L31 * L31 - L32 * L32
    ok &= s > 0.0
    L33 = np.sqrt(s)
    L43 = (M[13] - L40 * L30 - L41 * L31 - L42 * L32) / L33
    L53 = (M[18] - L50 * L30 - L51 * L31 - L52 * L32) / L33
    s = M[14] - L40 * L40 - L41 * L41 - L42 * L42 - L43 * L43
    ok &= s > 0.0
    L44 = np.sqrt(s)
    L54 = (M[19] - L50 * L40 - L51 * L41 - L52 * L42 - L53 * L43) / L44
    s = M[20] - L50 * L50 - L51 * L51 - L52 * L52 - L53 * L53 - L54 * L54
    ok &= s > 0.0
    L55 = np.sqrt(s)
    # forward: L y = -h
    y0 = -h[0] / L00
    y1 = (-h[1] - L10 * y0) / L11
    y2 = (-h[2] - L20 * y0 - L21 * y1) / L22
    y3 = (-h[3] - L30 * y0 - L31 * y1 - L32 * y2) / L33
    y4 = (-h[4] - L40 * y0 - L41 * y1 - L42 * y2 - L43 * y3) / L44
    y5 = (-h[5] - L50 * y0 - L51 * y1 - L52 * y2 - L53 * y3 - L54 * y4) / L55
    # backward: L^T v = y
    v5 = y5 / L55
    v4 = (y4 - L54 * v5) / L44
    v3 = (y3 - L43 * v4 - L53 * v5) / L33
    v2 = (y2 - L32 * v3 - L42 * v4 - L52 * v5) / L22
    v1 = (y1 - L21 * v2 - L31 * v3 - L41 * v4 - L51 * v5) / L11
    v0 = (y0 - L10 * v1 - L20 * v2 - L30 * v3 - L40 * v4 - L50 * v5) / L00
    return ok, (v0, v1, v2, v3, v4, v5)


@njit(**_INLINE)
def euler_accelerations(alpha, trig, rates):
    """``qdd_ang = E^-1 (alpha - Edot qd_ang)``: the Euler-angle accelerations of the plate's
    angular acceleration ``alpha`` (base frame), with ``trig = (cos th, sin th, cos ps, sin ps)``
    and the Euler rates ``rates``. Returns ``(ok, qdd_ang)``; ``ok`` is False at ``cos th = 0``."""
    cth, sth, cps, sps = trig
    phd, thd, psd = rates
    b0 = alpha[0] - (phd * (-sth * thd * cps - cth * sps * psd) - thd * cps * psd)
    b1 = alpha[1] - (phd * (-sth * thd * sps + cth * cps * psd) - thd * sps * psd)
    b2 = alpha[2] - (-phd * cth * thd)
    ok = abs(cth) > 1e-9
    phdd = (cps * b0 + sps * b1) / cth
    return ok, (phdd, -sps * b0 + cps * b1, b2 + sth * phdd)


# ---------------------------------------------------------------------------- the integrator (RK4)
@njit(**_INLINE)
def rk4_stage(xs, xsb, x, xb, k, kb, st, nx, a):
    """An RK4 stage's state ``xs = x + a k`` (the first ``nx`` entries; each vector strided by
    ``st`` from its base index)."""
    for c in range(nx):
        xs[xsb + st * c] = x[xb + st * c] + a * k[kb + st * c]


@njit(**_INLINE)
def rk4_update(x, xb, ks, kb, kgap, st, nx, h):
    """``x += h / 6 (k1 + 2 k2 + 2 k3 + k4)`` (the first ``nx`` entries), slope ``j`` at
    ``ks[kb + kgap * j + st * c]``. Returns False when the new state is not finite or the plate
    has tipped past 1.4 rad in roll or pitch (a diverged rollout)."""
    bad = False
    for c in range(nx):
        r = xb + st * c
        q = kb + st * c
        x[r] += h / 6.0 * (ks[q] + 2.0 * ks[q + kgap] + 2.0 * ks[q + 2 * kgap] + ks[q + 3 * kgap])
        if not np.isfinite(x[r]):
            bad = True
    return not (bad or abs(x[xb + st * 4]) > 1.4 or abs(x[xb + st * 3]) > 1.4)
