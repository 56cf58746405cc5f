"""Agent dynamics: the 2-DOF planar arm (eq. 2, Properties 1-3) and the double integrator (Remark 3).

Every function is vectorised over a leading batch axis (agents of all scenarios, flattened), so the
integrator calls each once per stage for the whole batch. The arm uses the minimal parameter
vector of :mod:`simulation.arm` (``a`` has 4 entries, or 6 with gravity):

    M(q) = [[a1 + 2 A, a2 + A], [a2 + A, a2]],   A = a3 cos q2 + a4 sin q2,
    C(q, q̇) = [[-E q̇2, -E (q̇1 + q̇2)], [E q̇1, 0]],   E = a3 sin q2 - a4 cos q2,
    g(q) = [a5 cos q1 + a6 cos(q1 + q2), a6 cos(q1 + q2)]   (angles from the horizontal).

With this C, Ṁ - 2C is skew-symmetric (Property 2), and M ζ̇ + C ζ + g = Y(q, q̇, ζ, ζ̇) a
(Property 3, eq. 3). The gravity part assumes the centre of mass of link 2 lies on the link
(delta = 0); the inertia part holds for any delta.
"""
from __future__ import annotations

import numpy as np

__all__ = ["ArmBatch", "arm_coriolis", "arm_forward_dynamics", "arm_gravity", "arm_inertia", "arm_regressor",
           "double_integrator_forward_dynamics"]


def _params(a: np.ndarray, batch: int) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return np.broadcast_to(a, (batch, a.shape[-1]))


def arm_inertia(q, a) -> np.ndarray:
    """M(q) of eq. (2) for the planar arm.

    Parameters
    ----------
    q : (N, 2) array, joint angles (rad).
    a : (N, 4|6) or (4|6,) array, minimal parameters.

    Returns
    -------
    (N, 2, 2) array, kg m^2.
    """
    q = np.asarray(q, dtype=float)
    a = _params(a, q.shape[0])
    big_a = a[:, 2] * np.cos(q[:, 1]) + a[:, 3] * np.sin(q[:, 1])
    m = np.empty((q.shape[0], 2, 2))
    m[:, 0, 0] = a[:, 0] + 2.0 * big_a
    m[:, 0, 1] = m[:, 1, 0] = a[:, 1] + big_a
    m[:, 1, 1] = a[:, 1]
    return m


def arm_coriolis(q, qdot, a) -> np.ndarray:
    """C(q, q̇) of eq. (2), the factorisation with Ṁ - 2C skew-symmetric (Property 2).

    Returns
    -------
    (N, 2, 2) array.
    """
    q, qdot = np.asarray(q, dtype=float), np.asarray(qdot, dtype=float)
    a = _params(a, q.shape[0])
    e = a[:, 2] * np.sin(q[:, 1]) - a[:, 3] * np.cos(q[:, 1])
    c = np.zeros((q.shape[0], 2, 2))
    c[:, 0, 0] = -e * qdot[:, 1]
    c[:, 0, 1] = -e * (qdot[:, 0] + qdot[:, 1])
    c[:, 1, 0] = e * qdot[:, 0]
    return c


def arm_gravity(q, a) -> np.ndarray:
    """g(q) of eq. (2): zero for a 4-entry ``a``; (N, 2) array, N m."""
    q = np.asarray(q, dtype=float)
    a = _params(a, q.shape[0])
    out = np.zeros((q.shape[0], 2))
    if a.shape[1] == 6:
        c12 = a[:, 5] * np.cos(q[:, 0] + q[:, 1])
        out[:, 0] = a[:, 4] * np.cos(q[:, 0]) + c12
        out[:, 1] = c12
    return out


def arm_regressor(q, qdot, zeta, zeta_dot, *, p: int = 4, out: np.ndarray | None = None) -> np.ndarray:
    """The regressor Y(q, q̇, ζ, ζ̇) of eq. (3): M(q) ζ̇ + C(q, q̇) ζ + g(q) = Y a.

    Parameters
    ----------
    q, qdot, zeta, zeta_dot : (N, 2) arrays.
    p : 4 or 6
        Number of parameters (6 adds the gravity columns).
    out : (N, 2, p) array, optional
        Written in place (the integrator reuses one buffer).

    Returns
    -------
    (N, 2, p) array.
    """
    n = q.shape[0]
    y = np.zeros((n, 2, p)) if out is None else out
    z = np.exp(1j * q[:, 1])  # cos q2 + i sin q2 in one call
    zd1, zd2 = zeta_dot[:, 0], zeta_dot[:, 1]
    # row 1, a3/a4 columns: (2 ζ̇1 + ζ̇2 + i r) e^{i q2}, r = q̇2 ζ1 + (q̇1 + q̇2) ζ2
    r = qdot[:, 1] * zeta[:, 0] + (qdot[:, 0] + qdot[:, 1]) * zeta[:, 1]
    w1 = (2.0 * zd1 + zd2 + 1j * r) * z
    # row 2, a3/a4 columns: (ζ̇1 - i q̇1 ζ1) e^{i q2}
    w2 = (zd1 - 1j * (qdot[:, 0] * zeta[:, 0])) * z
    y[:, 0, 0] = zd1
    y[:, 0, 1] = zd2
    y[:, 0, 2] = w1.real
    y[:, 0, 3] = w1.imag
    y[:, 1, 0] = 0.0
    y[:, 1, 1] = zd1 + zd2
    y[:, 1, 2] = w2.real
    y[:, 1, 3] = w2.imag
    if p == 6:
        c1 = np.cos(q[:, 0])
        c12 = np.cos(q[:, 0] + q[:, 1])
        y[:, 0, 4] = c1
        y[:, 0, 5] = c12
        y[:, 1, 4] = 0.0
        y[:, 1, 5] = c12
    return y


def arm_forward_dynamics(q, qdot, tau, a) -> np.ndarray:
    """q̈ = M(q)^-1 (τ - C(q, q̇) q̇ - g(q)) of eq. (2), by the closed-form 2 x 2 inverse.

    Parameters
    ----------
    q, qdot, tau : (N, 2) arrays (rad, rad/s, N m).
    a : (N, 4|6) array.

    Returns
    -------
    (N, 2) array, rad/s^2.
    """
    a = _params(a, q.shape[0])
    z = (a[:, 2] - 1j * a[:, 3]) * np.exp(1j * q[:, 1])
    big_a, e = z.real, z.imag  # A = a3 c + a4 s,  E = a3 s - a4 c
    qd1, qd2 = qdot[:, 0], qdot[:, 1]
    r1 = tau[:, 0] + e * (2.0 * qd1 + qd2) * qd2
    r2 = tau[:, 1] - e * qd1 * qd1
    if a.shape[1] == 6:
        c12 = a[:, 5] * np.cos(q[:, 0] + q[:, 1])
        r1 = r1 - a[:, 4] * np.cos(q[:, 0]) - c12
        r2 = r2 - c12
    m11 = a[:, 0] + 2.0 * big_a
    m12 = a[:, 1] + big_a
    a2 = a[:, 1]
    det = m11 * a2 - m12 * m12
    out = np.empty_like(q)
    out[:, 0] = (a2 * r1 - m12 * r2) / det
    out[:, 1] = (m11 * r2 - m12 * r1) / det
    return out


def double_integrator_forward_dynamics(tau) -> np.ndarray:
    """q̈ = τ (Remark 3: M = I, C = 0, g = 0)."""
    return np.asarray(tau, dtype=float)


class ArmBatch:
    """Precomputed constants of N arms for the integrator's inner loop (same model as above).

    :meth:`plant_rate` evaluates (q̇, q̈) for the packed state y = [q1, q2, q̇1, q̇2] with few
    array operations, since numpy's per-call overhead dominates for small networks.

    Parameters
    ----------
    a : (N, 4|6) array of minimal parameters (rows with zero a5, a6 have no gravity).
    """

    def __init__(self, a):
        a = np.asarray(a, dtype=float)
        self.a1, self.a2 = a[:, 0].copy(), a[:, 1].copy()
        self.a34 = a[:, 2] - 1j * a[:, 3]
        self.det0 = self.a1 * self.a2 - self.a2 * self.a2  # det M = det0 - A^2
        self.gravity = a.shape[1] == 6 and bool(np.any(a[:, 4:] != 0.0))
        if self.gravity:
            self.a5, self.a6 = a[:, 4].copy(), a[:, 5].copy()

    def plant_rate(self, y: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """(N, 4) time derivative [q̇1, q̇2, q̈1, q̈2] of y = [q1, q2, q̇1, q̇2] under torque τ (N, 2)."""
        z = self.a34 * np.exp(1j * y[:, 1])
        big_a, e = z.real, z.imag
        qd1, qd2 = y[:, 2], y[:, 3]
        r1 = tau[:, 0] + e * (qd1 + qd1 + qd2) * qd2
        r2 = tau[:, 1] - e * qd1 * qd1
        if self.gravity:
            g12 = self.a6 * np.cos(y[:, 0] + y[:, 1])
            r1 = r1 - self.a5 * np.cos(y[:, 0]) - g12
            r2 = r2 - g12
        m12 = self.a2 + big_a
        inv = 1.0 / (self.det0 - big_a * big_a)
        out = np.empty_like(y)
        out[:, :2] = y[:, 2:]
        out[:, 2] = (self.a2 * r1 - m12 * r2) * inv
        out[:, 3] = ((self.a1 + 2.0 * big_a) * r2 - m12 * r1) * inv
        return out
