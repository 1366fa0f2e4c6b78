"""Independent reference formulations used only by the tests.

* Lagrange's equations from the kinetic and potential energy of the 13 bodies, with body
  positions and orientations written directly from the geometry (rotation as the product
  Rz @ Ry @ Rx, leg frames built from the leg vector), their Jacobians by complex-step
  differentiation (exact to rounding) and the derivatives of the mass matrix by a 4th-order
  central difference. Nothing here calls the package's kinematics or dynamics kernels.
"""

from __future__ import annotations

import numpy as np

H_CS = 1e-30  # complex-step size: no subtractive cancellation, so any tiny h is exact


def _rot(phi, theta, psi):
    c, s = np.cos, np.sin
    Rx = np.array([[1, 0, 0], [0, c(phi), -s(phi)], [0, s(phi), c(phi)]], dtype=complex)
    Ry = np.array([[c(theta), 0, s(theta)], [0, 1, 0], [-s(theta), 0, c(theta)]], dtype=complex)
    Rz = np.array([[c(psi), -s(psi), 0], [s(psi), c(psi), 0], [0, 0, 1]], dtype=complex)
    return Rz @ Ry @ Rx


def _cross(a, b):
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def bodies(model, q):
    """Centres of mass (list of 3-vectors), orientations (list of 3x3) for complex or real q."""
    q = np.asarray(q, dtype=complex)
    R = _rot(q[3], q[4], q[5])
    p = q[:3]
    com, rot = [p], [R]
    for i in range(6):
        l = p + R @ model.platform_joints[i] - model.base_joints[i]
        L = np.sqrt(l @ l)
        u = l / L
        rho = np.sqrt(l[0] ** 2 + l[1] ** 2)
        y = np.array([-l[1] / rho, l[0] / rho, 0.0])
        z = _cross(u, y)
        Rl = np.stack([u, y, z], axis=1)
        com.append(model.base_joints[i] + model.lower_com[i] * u)
        rot.append(Rl)
        com.append(model.base_joints[i] + (L - model.upper_com[i]) * u)
        rot.append(Rl)
    return com, rot


def masses_inertias(model):
    ms, Is = [model.total_platform_mass], [np.asarray(model.platform_inertia)]
    for i in range(6):
        ms += [model.lower_mass[i], model.upper_mass[i]]
        Is += [np.diag(model.lower_inertia[i]), np.diag(model.upper_inertia[i])]
    return ms, Is


def leg_lengths(model, q):
    q = np.asarray(q, dtype=complex)
    R = _rot(q[3], q[4], q[5])
    out = []
    for i in range(6):
        l = q[:3] + R @ model.platform_joints[i] - model.base_joints[i]
        out.append(np.sqrt(l @ l))
    return np.array(out)


def cs_jacobian(f, q):
    """Jacobian of a real-analytic vector function by complex steps, exact to rounding."""
    q = np.asarray(q, dtype=float)
    cols = []
    for k in range(q.size):
        dq = np.zeros(q.size, dtype=complex)
        dq[k] = 1j * H_CS
        cols.append(np.imag(np.asarray(f(q + dq))).ravel() / H_CS)
    return np.stack(cols, axis=-1)


def body_jacobians(model, q):
    """Per body: linear Jacobian (3x6) of the centre of mass and angular Jacobian (3x6)."""
    q = np.asarray(q, dtype=float)
    com0, rot0 = bodies(model, q)
    nb = len(com0)
    Jv = [np.zeros((3, 6)) for _ in range(nb)]
    Jw = [np.zeros((3, 6)) for _ in range(nb)]
    for k in range(6):
        dq = np.zeros(6, dtype=complex)
        dq[k] = 1j * H_CS
        com, rot = bodies(model, q + dq)
        for b in range(nb):
            Jv[b][:, k] = np.imag(com[b]) / H_CS
            dR = np.imag(rot[b]) / H_CS
            W = dR @ np.real(rot0[b]).T  # skew(omega) for a unit rate of q_k
            Jw[b][:, k] = [W[2, 1], W[0, 2], W[1, 0]]
    return Jv, Jw, [np.real(r) for r in rot0]


def mass_matrix(model, q):
    ms, Is = masses_inertias(model)
    Jv, Jw, rots = body_jacobians(model, q)
    M = np.zeros((6, 6))
    for m, I, A, W, R in zip(ms, Is, Jv, Jw, rots):
        M += m * A.T @ A + W.T @ (R @ I @ R.T) @ W
    return M


def potential(model, q):
    ms, _ = masses_inertias(model)
    com, _ = bodies(model, q)
    return sum(m * model.gravity * c[2] for m, c in zip(ms, com))


def kinetic(model, q, qd):
    return 0.5 * qd @ mass_matrix(model, q) @ qd


def _dM(model, q, direction, h=1e-3):
    """Directional derivative of M along ``direction``, 4th-order central difference."""
    f = lambda s: mass_matrix(model, q + s * direction)  # noqa: E731
    return (8 * (f(h) - f(-h)) - (f(2 * h) - f(-2 * h))) / (12 * h)


def lagrange_generalized_forces(model, q, qd, qdd):
    """``M qdd + Mdot qd - dT/dq + dV/dq``: the generalized forces that produce ``qdd``."""
    q, qd, qdd = (np.asarray(a, dtype=float) for a in (q, qd, qdd))
    M = mass_matrix(model, q)
    Mdot = _dM(model, q, qd)
    dTdq = np.array([0.5 * qd @ _dM(model, q, np.eye(6)[k]) @ qd for k in range(6)])
    dVdq = cs_jacobian(lambda x: np.array([potential(model, x)]), q).ravel()
    return M @ qdd + Mdot @ qd - dTdq + dVdq


def leg_jacobian(model, q):
    return cs_jacobian(lambda x: leg_lengths(model, x), q)
