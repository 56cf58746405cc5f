"""The 2-DOF planar arm of eq. (2): minimal parameters, Properties 1-3, regressor and dynamics.

The minimal parameter vector (Slotine & Li's parameterisation, with an optional gravity part):

    a1 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2)
    a2 = I2 + m2 lc2^2
    a3 = m2 l1 lc2 cos(delta)      a4 = m2 l1 lc2 sin(delta)
    a5 = (m1 lc1 + m2 l1) g        a6 = m2 lc2 g              (only with gravity)

so that, with A = a3 cos q2 + a4 sin q2 and E = a3 sin q2 - a4 cos q2,

    M(q) = [[a1 + 2 A, a2 + A], [a2 + A, a2]],
    C(q, q̇) = [[-E q̇2, -E (q̇1 + q̇2)], [E q̇1, 0]],
    g(q) = [a5 cos q1 + a6 cos(q1 + q2), a6 cos(q1 + q2)]   (angles from the horizontal).

M(q) is positive definite for every q iff a2 > 0 and a1 a2 - a2^2 > a3^2 + a4^2
(det M = a1 a2 - a2^2 - A^2, and A^2 <= a3^2 + a4^2 with equality for some q2): Property 1.
With this C, Ṁ - 2C is skew-symmetric (Property 2), and M ζ̇ + C ζ + g = Y(q, q̇, ζ, ζ̇) a
(Property 3, eq. 3). The gravity part assumes the centre of mass of link 2 lies on the link
(delta = 0); the inertia part holds for any delta.

Every array function is vectorised over a leading axis of N arms; ``a`` is (N, 4|6) or one
(4|6,) vector shared by all.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["LINK_KEYS", "check_minimal_parameters", "coriolis", "forward_dynamics", "gravity", "inertia",
           "minimal_parameters", "regressor", "smallest_inertia_eigenvalue"]

#: Keys of a physical link description; ``delta`` (the offset angle of link 2's centre of mass) defaults to 0.
LINK_KEYS = ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2")


def minimal_parameters(*, m1: float, m2: float, l1: float, lc1: float, lc2: float, I1: float,
                       I2: float, delta: float = 0.0, gravity: float = 0.0) -> np.ndarray:
    """The minimal vector a (4 entries, or 6 with ``gravity`` != 0) from physical link data.

    Masses in kg, lengths in m, inertias about the centres of mass in kg m^2, g in m/s^2.
    Raises ``ValueError`` naming the offending entry.
    """
    values = dict(m1=m1, m2=m2, l1=l1, lc1=lc1, lc2=lc2, I1=I1, I2=I2)
    for key, val in values.items():
        if not math.isfinite(val) or val <= 0:
            raise ValueError(f"{key} must be a finite number > 0, got {val}")
    for key, val in (("delta", delta), ("gravity", gravity)):
        if not math.isfinite(val):
            raise ValueError(f"{key} must be finite, got {val}")
    if gravity and delta:
        # g2 = m2 lc2 g cos(q1 + q2 - delta) needs two more parameters than a5, a6 carry
        raise ValueError(f"gravity with a centre-of-mass offset delta = {delta} is not supported; use delta = 0")
    a = [I1 + m1 * lc1**2 + I2 + m2 * (l1**2 + lc2**2), I2 + m2 * lc2**2,
         m2 * l1 * lc2 * math.cos(delta), m2 * l1 * lc2 * math.sin(delta)]
    if gravity:
        a += [(m1 * lc1 + m2 * l1) * gravity, m2 * lc2 * gravity]
    return np.asarray(a, dtype=float)


def check_minimal_parameters(a) -> np.ndarray:
    """Return a as a float array, or raise ValueError naming the violated inequality of Property 1."""
    a = np.asarray(a, dtype=float)
    if a.shape not in ((4,), (6,)):
        raise ValueError(f"the minimal parameter vector a must have 4 entries (6 with gravity), got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"the minimal parameter vector a must be finite, got {a.tolist()}")
    a1, a2, a3, a4 = a[:4]
    if a2 <= 0:
        raise ValueError(f"inertia parameters make M(q) indefinite (a2 = {a2:.6g} <= 0)")
    lhs, rhs = a1 * a2 - a2**2, a3**2 + a4**2
    if lhs <= rhs:
        raise ValueError("inertia parameters make M(q) indefinite "
                         f"(a1*a2 - a2^2 = {lhs:.6g} <= a3^2 + a4^2 = {rhs:.6g})")
    return a


def _params(a, batch: int) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    return np.broadcast_to(a, (batch, a.shape[-1]))


def inertia(q, a) -> np.ndarray:
    """M(q) of eq. (2).

    Parameters
    ----------
    q : (N, 2) array
        Joint angles (rad).
    a : (N, 4|6) or (4|6,) array
        Minimal parameters.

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


def coriolis(q, qdot, a) -> np.ndarray:
    """C(q, q̇) of eq. (2), the factorisation with Ṁ - 2C skew-symmetric (Property 2); (N, 2, 2)."""
    q, qdot = np.asarray(q, dtype=float), np.asarray(qdot, dtype=float)
    a = _params(a, q.shape[0])
    e = a[:, 2] * np.sin(q[:, 1]) - a[:, 3] * np.cos(q[:, 1])
    c = np.zeros((q.shape[0], 2, 2))
    c[:, 0, 0] = -e * qdot[:, 1]
    c[:, 0, 1] = -e * (qdot[:, 0] + qdot[:, 1])
    c[:, 1, 0] = e * qdot[:, 0]
    return c


def gravity(q, a) -> np.ndarray:
    """g(q) of eq. (2): zero for a 4-entry ``a``; (N, 2) array, N m."""
    q = np.asarray(q, dtype=float)
    a = _params(a, q.shape[0])
    out = np.zeros((q.shape[0], 2))
    if a.shape[1] == 6:
        c12 = a[:, 5] * np.cos(q[:, 0] + q[:, 1])
        out[:, 0] = a[:, 4] * np.cos(q[:, 0]) + c12
        out[:, 1] = c12
    return out


def regressor(q, qdot, zeta, zeta_dot, *, p: int = 4, out: np.ndarray | None = None) -> np.ndarray:
    """The regressor Y(q, q̇, ζ, ζ̇) of eq. (3): M(q) ζ̇ + C(q, q̇) ζ + g(q) = Y a.

    Parameters
    ----------
    q, qdot, zeta, zeta_dot : (N, 2) arrays
    p : 4 or 6
        Number of parameters (6 adds the gravity columns).
    out : (N, 2, p) array, optional
        Written in place (the simulator reuses one buffer).

    Returns
    -------
    (N, 2, p) array.
    """
    n = q.shape[0]
    y = np.empty((n, 2, p)) if out is None else out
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
        c12 = np.cos(q[:, 0] + q[:, 1])
        y[:, 0, 4] = np.cos(q[:, 0])
        y[:, 0, 5] = c12
        y[:, 1, 4] = 0.0
        y[:, 1, 5] = c12
    return y


def forward_dynamics(q, qdot, tau, a) -> np.ndarray:
    """q̈ = M(q)^-1 (τ - C(q, q̇) q̇ - g(q)) of eq. (2), by the closed-form 2 x 2 inverse.

    Parameters
    ----------
    q, qdot, tau : (N, 2) arrays (rad, rad/s, N m)
    a : (N, 4|6) or (4|6,) array

    Returns
    -------
    (N, 2) array, rad/s^2.
    """
    q = np.asarray(q, dtype=float)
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


def smallest_inertia_eigenvalue(a) -> np.ndarray:
    """min over q of λ_min(M(q)) (kg m^2), for (N, 4|6) or (4|6,) parameters; returns (N,) or a scalar.

    M depends on q only through A = a3 cos q2 + a4 sin q2, which sweeps [-ρ, ρ] with
    ρ = sqrt(a3^2 + a4^2); M is affine in A and λ_min is concave in the matrix, so the minimum
    over the interval is at one of its ends: λ_min = (tr - sqrt(tr^2 - 4 det)) / 2 with
    tr = a1 + a2 + 2A and det = a1 a2 - a2^2 - A^2 at A = ±ρ.
    """
    a = np.asarray(a, dtype=float)
    a1, a2 = a[..., 0], a[..., 1]
    rho = np.hypot(a[..., 2], a[..., 3])
    det = a1 * a2 - a2 * a2 - rho * rho
    out = None
    for big_a in (rho, -rho):
        tr = a1 + a2 + 2.0 * big_a
        lam = 0.5 * (tr - np.sqrt(np.maximum(tr * tr - 4.0 * det, 0.0)))
        out = lam if out is None else np.minimum(out, lam)
    return out
