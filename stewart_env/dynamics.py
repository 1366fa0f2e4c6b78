"""Rigid-body dynamics of the Stewart manipulator: pure, compiled functions over plain arrays.

Bodies: the platform (mass ``m_p`` with payload, inertia ``I_p`` about its centre) and, per leg,
a lower body (cylinder) and an upper body (piston) that share the leg's angular velocity. The
universal joint turns about base Z and then about the horizontal axis ``a`` perpendicular to the
leg (eq. 9-11); the piston slides along the unit leg vector ``u``.

Two formulations live here and are checked against each other and against independent ones in
the tests:

* :func:`inverse_dynamics_ne` -- the paper's Newton-Euler algorithm (steps 1-14): per leg the
  moment balance about the universal joint (eq. 12) gives the transverse reaction ``f_perp`` at
  the spherical joint, and also the universal joint's reaction torque, which the paper omits;
  the platform's six equations (eq. 14) give the axial reactions ``f_x``; the piston's axial
  equation (eq. 13) gives the actuator force ``F``.
* :func:`mass_matrix_bias` -- the same machine as ``M_v(q) v_dot + h_v(q, qd) = J_v^T F`` in the
  platform twist ``v = [p_dot, omega]``, from the principle of virtual power with each leg
  parameterised by its leg vector ``l`` (three coordinates for universal + prismatic joints).

Leg parameter rows (``legp``, shape (6, 10)) hold
``[m_l, d_l, Il_ax, Il_y, Il_z, m_u, d_u, Iu_ax, Iu_y, Iu_z]``: lower mass, distance of its centre
of mass from the universal joint, its principal inertias in leg axes (axial, along ``-a``, the
third axis), then the same for the upper body with ``d_u`` measured from the spherical joint
towards the base.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ._linalg import cholesky_solve, lu_solve
from .kinematics import (
    _euler_rate_bias,
    euler_rate_matrix,
    leg_accelerations,
    leg_rates,
    leg_vectors,
    rotation,
)

__all__ = [
    "inverse_dynamics_ne",
    "mass_matrix_bias",
    "forward_dynamics_kernel",
    "energy_kernel",
]


@njit(cache=True)
def _leg_frame(l: np.ndarray) -> tuple[float, np.ndarray, np.ndarray, np.ndarray, float, float]:
    """``L``, leg axes ``u`` (axial), ``y = -a`` (second joint axis), ``z = u x y``, cos/sin Gamma."""
    rho = np.sqrt(l[0] ** 2 + l[1] ** 2)
    L = np.sqrt(rho * rho + l[2] ** 2)
    cG, sG = l[0] / rho, l[1] / rho
    u = l / L
    y = np.array([-sG, cG, 0.0])
    z = np.cross(u, y)
    return L, u, y, z, cG, sG


@njit(cache=True)
def _leg_inertia_world(u: np.ndarray, y: np.ndarray, z: np.ndarray, row: np.ndarray) -> np.ndarray:
    """Sum of both leg bodies' inertias about their centres, in base axes."""
    Ia = row[2] + row[7]
    Iy = row[3] + row[8]
    Iz = row[4] + row[9]
    I = np.empty((3, 3))
    for m in range(3):
        for n in range(3):
            I[m, n] = Ia * u[m] * u[n] + Iy * y[m] * y[n] + Iz * z[m] * z[n]
    return I


@njit(cache=True)
def _platform_inertia_world(R: np.ndarray, Ip: np.ndarray) -> np.ndarray:
    return R @ Ip @ R.T


@njit(cache=True)
def inverse_dynamics_ne(
    q: np.ndarray,
    qd: np.ndarray,
    qdd: np.ndarray,
    B: np.ndarray,
    P: np.ndarray,
    legp: np.ndarray,
    mp: float,
    Ip: np.ndarray,
    g: np.ndarray,
) -> tuple[np.ndarray, bool]:
    """Actuator forces by Newton-Euler (paper steps 1-14, misprints corrected).

    Returns ``(F, ok)``; ``ok`` is False at a singular pose (leg Jacobian not invertible).
    """
    # steps 1-5: platform pose, twist and acceleration (analytic, not numerical differences)
    R = rotation(q[3], q[4], q[5])
    E = euler_rate_matrix(q[3], q[4], q[5])
    w = E @ qd[3:]
    al = E @ qdd[3:] + _euler_rate_bias(q, qd)
    a = qdd[:3]
    # step 6: joint positions (eqs. 2, 6); r_i runs from the platform centre to J_ui (eq. 14)
    l, r = leg_vectors(q, B, P)
    A = np.empty((6, 6))  # columns [u_i; r_i x u_i] = J_v^T
    rhs = np.empty(6)
    Ipw = _platform_inertia_world(R, Ip)
    # eq. 14 right-hand sides, to be reduced by the transverse leg reactions
    for k in range(3):
        rhs[k] = mp * (a[k] - g[k])
    rhs[3:] = Ipw @ al + np.cross(w, Ipw @ w)
    Fax = np.empty(6)  # piston terms of eq. 13: m_u (a_u - g) . u
    for i in range(6):
        ri = r[i]
        ld = qd[:3] + np.cross(w, ri)
        ldd = a + np.cross(al, ri) + np.cross(w, np.cross(w, ri))
        # steps 7-11: leg angles, rates and accelerations (eqs. 9-11, analytic)
        L, u, Ld, ud, wl, Gd, ed, rho, rhod = leg_rates(l[i], ld)
        Ldd, udd, all_ = leg_accelerations(l[i], ld, ldd, L, u, Ld, ud, Gd, ed, rho, rhod)
        row = legp[i]
        ml, dl, mu, du = row[0], row[1], row[5], row[6]
        _, _, y, z, cG, sG = _leg_frame(l[i])
        Iw = _leg_inertia_world(u, y, z, row)
        a_l = dl * udd
        a_u = Ldd * u + 2.0 * Ld * ud + (L - du) * udd
        # step 12, eq. 12: moments about the universal joint of both leg bodies
        N = (
            ml * dl * np.cross(u, a_l - g)
            + mu * (L - du) * np.cross(u, a_u - g)
            + Iw @ all_
            + np.cross(wl, Iw @ wl)
        )
        # N = -L u x f + tau_c h: the axial part fixes the joint torque tau_c (h . u = cos eps)
        h = np.array([cG, sG, 0.0])
        cos_eps = rho / L
        tau_c = (N[0] * u[0] + N[1] * u[1] + N[2] * u[2]) / cos_eps
        Np = N - tau_c * h
        f_perp = np.cross(u, Np) / L
        for k in range(3):
            rhs[k] -= f_perp[k]
        rhs[3:] -= np.cross(ri, f_perp)
        A[:3, i] = u
        A[3:, i] = np.cross(ri, u)
        Fax[i] = mu * ((a_u[0] - g[0]) * u[0] + (a_u[1] - g[1]) * u[1] + (a_u[2] - g[2]) * u[2])
    # step 13, eq. 14: six linear equations in the axial reactions f_x
    fx, ok = lu_solve(A, rhs, 1e-13)
    # step 14, eq. 13: F = f_x + m_u (a_u - g) . u
    return fx + Fax, ok


@njit(cache=True)
def mass_matrix_bias(
    q: np.ndarray,
    qd: np.ndarray,
    B: np.ndarray,
    P: np.ndarray,
    legp: np.ndarray,
    mp: float,
    Ip: np.ndarray,
    g: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(M_v, h_v, J_v)`` with ``M_v v_dot + h_v = J_v^T F`` in the twist ``v = [p_dot, omega]``.

    ``h_v`` holds gravity and the velocity-product (Coriolis, centripetal) terms.
    """
    R = rotation(q[3], q[4], q[5])
    E = euler_rate_matrix(q[3], q[4], q[5])
    w = E @ qd[3:]
    l, r = leg_vectors(q, B, P)
    Ipw = _platform_inertia_world(R, Ip)
    M = np.zeros((6, 6))
    h = np.zeros(6)
    J = np.empty((6, 6))
    for k in range(3):
        M[k, k] = mp
        h[k] = -mp * g[k]
    M[3:, 3:] = Ipw
    h[3:] = np.cross(w, Ipw @ w)
    S = np.zeros((3, 6))
    for i in range(6):
        ri = r[i]
        ld = qd[:3] + np.cross(w, ri)
        kappa = np.cross(w, np.cross(w, ri))  # l_ddot at v_dot = 0
        L, u, Ld, ud, wl, Gd, ed, rho, rhod = leg_rates(l[i], ld)
        _, _, y, z, cG, sG = _leg_frame(l[i])
        row = legp[i]
        ml, dl, mu, du = row[0], row[1], row[5], row[6]
        Iw = _leg_inertia_world(u, y, z, row)
        # Jacobians from l_dot: v_l = Jl l_dot, v_u = Ju l_dot, omega_leg = W l_dot
        cl = dl / L
        cu = (L - du) / L
        Jl = np.empty((3, 3))
        Ju = np.empty((3, 3))
        for m in range(3):
            for n in range(3):
                uu = u[m] * u[n]
                Pp = (1.0 if m == n else 0.0) - uu
                Jl[m, n] = cl * Pp
                Ju[m, n] = uu + cu * Pp
        rho2 = rho * rho
        gG = np.array([-l[i, 1] / rho2, l[i, 0] / rho2, 0.0])
        eE = np.array([-l[i, 2] * l[i, 0] / (rho * L * L), -l[i, 2] * l[i, 1] / (rho * L * L), rho / (L * L)])
        aa = np.array([sG, -cG, 0.0])
        W = np.empty((3, 3))
        for m in range(3):
            for n in range(3):
                W[m, n] = (1.0 if m == 2 else 0.0) * gG[n] + aa[m] * eE[n]
        Mleg = ml * (Jl.T @ Jl) + mu * (Ju.T @ Ju) + W.T @ Iw @ W
        # velocity-product accelerations of the leg for l_ddot = kappa (v_dot = 0)
        Ldd0, udd0, al0 = leg_accelerations(l[i], ld, kappa, L, u, Ld, ud, Gd, ed, rho, rhod)
        a_l0 = dl * udd0
        a_u0 = Ldd0 * u + 2.0 * Ld * ud + (L - du) * udd0
        cleg = ml * (Jl.T @ (a_l0 - g)) + mu * (Ju.T @ (a_u0 - g)) + W.T @ (Iw @ al0 + np.cross(wl, Iw @ wl))
        # S_i = [I, -[r_i]x] maps v to the velocity of the platform joint
        S[:, :] = 0.0
        S[0, 0] = S[1, 1] = S[2, 2] = 1.0
        S[0, 4] = ri[2]
        S[0, 5] = -ri[1]
        S[1, 3] = -ri[2]
        S[1, 5] = ri[0]
        S[2, 3] = ri[1]
        S[2, 4] = -ri[0]
        M += S.T @ Mleg @ S
        h += S.T @ cleg
        J[i, :3] = u
        J[i, 3:] = np.cross(ri, u)
    return M, h, J


@njit(cache=True)
def forward_dynamics_kernel(
    q: np.ndarray,
    qd: np.ndarray,
    F: np.ndarray,
    B: np.ndarray,
    P: np.ndarray,
    legp: np.ndarray,
    mp: float,
    Ip: np.ndarray,
    g: np.ndarray,
) -> tuple[np.ndarray, bool]:
    """Pose accelerations ``qdd`` from actuator forces; ``ok`` False if ``M`` is not SPD."""
    M, h, J = mass_matrix_bias(q, qd, B, P, legp, mp, Ip, g)
    vd, ok = cholesky_solve(M, J.T @ F - h)
    E = euler_rate_matrix(q[3], q[4], q[5])
    qdd = np.empty(6)
    qdd[:3] = vd[:3]
    rhs = vd[3:] - _euler_rate_bias(q, qd)
    ang, ok2 = lu_solve(E, rhs, 1e-12)
    qdd[3:] = ang
    return qdd, ok and ok2


@njit(cache=True)
def energy_kernel(
    q: np.ndarray,
    qd: np.ndarray,
    B: np.ndarray,
    P: np.ndarray,
    legp: np.ndarray,
    mp: float,
    Ip: np.ndarray,
    g: np.ndarray,
) -> tuple[float, float]:
    """Kinetic and gravitational potential energy, summed body by body."""
    R = rotation(q[3], q[4], q[5])
    E = euler_rate_matrix(q[3], q[4], q[5])
    w = E @ qd[3:]
    l, r = leg_vectors(q, B, P)
    Ipw = _platform_inertia_world(R, Ip)
    T = 0.5 * mp * (qd[0] ** 2 + qd[1] ** 2 + qd[2] ** 2) + 0.5 * (w @ (Ipw @ w))
    V = -mp * (g[0] * q[0] + g[1] * q[1] + g[2] * q[2])
    for i in range(6):
        ld = qd[:3] + np.cross(w, r[i])
        L, u, Ld, ud, wl, Gd, ed, rho, rhod = leg_rates(l[i], ld)
        _, _, y, z, cG, sG = _leg_frame(l[i])
        row = legp[i]
        ml, dl, mu, du = row[0], row[1], row[5], row[6]
        Iw = _leg_inertia_world(u, y, z, row)
        v_l = dl * ud
        v_u = Ld * u + (L - du) * ud
        T += 0.5 * ml * (v_l @ v_l) + 0.5 * mu * (v_u @ v_u) + 0.5 * (wl @ (Iw @ wl))
        c_l = B[i] + dl * u
        c_u = B[i] + (L - du) * u
        V -= ml * (g @ c_l) + mu * (g @ c_u)
    return T, V
