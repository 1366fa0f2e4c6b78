"""Compiled loops that apply the one-pose kernels over a batch of shape (N, 6)."""

from __future__ import annotations

import numpy as np
from numba import njit

from .dynamics import energy_kernel, forward_dynamics_kernel, inverse_dynamics_ne, mass_matrix_bias
from .kinematics import (
    euler_rate_matrix,
    _euler_rate_bias,
    forward_kinematics_newton,
    leg_jacobian,
    leg_lengths,
    leg_rates,
    leg_vectors,
    twist_jacobian,
    universal_joint_angles,
)


@njit(cache=True)
def ik_batch(q, B, P):
    out = np.empty((q.shape[0], 6))
    for n in range(q.shape[0]):
        out[n] = leg_lengths(q[n], B, P)
    return out


@njit(cache=True)
def unit_vectors_batch(q, B, P):
    out = np.empty((q.shape[0], 6, 3))
    for n in range(q.shape[0]):
        l, _ = leg_vectors(q[n], B, P)
        for i in range(6):
            out[n, i] = l[i] / np.sqrt(l[i, 0] ** 2 + l[i, 1] ** 2 + l[i, 2] ** 2)
    return out


@njit(cache=True)
def jacobian_batch(q, B, P, twist):
    out = np.empty((q.shape[0], 6, 6))
    for n in range(q.shape[0]):
        out[n] = twist_jacobian(q[n], B, P) if twist else leg_jacobian(q[n], B, P)
    return out


@njit(cache=True)
def joint_angles_batch(q, qd, B, P):
    """Gamma, epsilon and their rates for every leg."""
    N = q.shape[0]
    G = np.empty((N, 6))
    e = np.empty((N, 6))
    Gd = np.empty((N, 6))
    ed = np.empty((N, 6))
    for n in range(N):
        l, r = leg_vectors(q[n], B, P)
        E = euler_rate_matrix(q[n, 3], q[n, 4], q[n, 5])
        w = E @ qd[n, 3:]
        for i in range(6):
            G[n, i], e[n, i] = universal_joint_angles(l[i])
            ld = qd[n, :3] + np.cross(w, r[i])
            out = leg_rates(l[i], ld)
            Gd[n, i] = out[5]
            ed[n, i] = out[6]
    return G, e, Gd, ed


@njit(cache=True)
def fk_batch(L, q0, B, P, tol, max_iter):
    N = L.shape[0]
    q = np.empty((N, 6))
    status = np.empty(N, dtype=np.int64)
    res = np.empty(N)
    iters = np.empty(N, dtype=np.int64)
    for n in range(N):
        q[n], status[n], res[n], iters[n] = forward_kinematics_newton(L[n], q0[n], B, P, tol, max_iter)
    return q, status, res, iters


@njit(cache=True)
def id_batch(q, qd, qdd, B, P, legp, mp, Ip, g):
    N = q.shape[0]
    F = np.empty((N, 6))
    ok = np.empty(N, dtype=np.bool_)
    for n in range(N):
        F[n], ok[n] = inverse_dynamics_ne(q[n], qd[n], qdd[n], B, P, legp, mp, Ip, g)
    return F, ok


@njit(cache=True)
def fd_batch(q, qd, F, B, P, legp, mp, Ip, g):
    N = q.shape[0]
    qdd = np.empty((N, 6))
    ok = np.empty(N, dtype=np.bool_)
    for n in range(N):
        qdd[n], ok[n] = forward_dynamics_kernel(q[n], qd[n], F[n], B, P, legp, mp, Ip, g)
    return qdd, ok


@njit(cache=True)
def mass_bias_batch(q, qd, B, P, legp, mp, Ip, g):
    """Generalized mass matrix and bias in pose coordinates: ``M_q qdd + h_q = J_q^T F``."""
    N = q.shape[0]
    Mq = np.empty((N, 6, 6))
    hq = np.empty((N, 6))
    for n in range(N):
        M, h, _ = mass_matrix_bias(q[n], qd[n], B, P, legp, mp, Ip, g)
        E = euler_rate_matrix(q[n, 3], q[n, 4], q[n, 5])
        T = np.eye(6)
        T[3:, 3:] = E
        Td = np.zeros(6)  # dT/dt qd: the velocity-product part of v_dot
        Td[3:] = _euler_rate_bias(q[n], qd[n])
        Mq[n] = T.T @ M @ T
        hq[n] = T.T @ (h + M @ Td)
    return Mq, hq


@njit(cache=True)
def energy_batch(q, qd, B, P, legp, mp, Ip, g):
    N = q.shape[0]
    T = np.empty(N)
    V = np.empty(N)
    for n in range(N):
        T[n], V[n] = energy_kernel(q[n], qd[n], B, P, legp, mp, Ip, g)
    return T, V
