"""Parameters of the 2-DOF planar arm (eq. 2) and the positive-definiteness test of Property 1.

The minimal parameter vector (Slotine & Li's parameterisation, with an optional gravity part):

    a1 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2)
    a2 = I2 + m2 lc2^2
    a3 = m2 l1 lc2 cos(delta)      a4 = m2 l1 lc2 sin(delta)
    a5 = (m1 lc1 + m2 l1) g        a6 = m2 lc2 g              (only with gravity)

so that M11 = a1 + 2 a3 cos q2 + 2 a4 sin q2, M12 = a2 + a3 cos q2 + a4 sin q2, M22 = a2.
M(q) is positive definite for every q iff a2 > 0 and a1 a2 - a2^2 > a3^2 + a4^2
(det M = a1 a2 - a2^2 - (a3 cos q2 + a4 sin q2)^2, whose minimum over q2 is that difference).
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["LINK_KEYS", "check_minimal_parameters", "minimal_parameters"]

#: Keys of a physical link description; ``delta`` (the offset angle of link 2's centre of mass) defaults to 0.
LINK_KEYS = ("m1", "m2", "l1", "lc1", "lc2", "I1", "I2")


def minimal_parameters(*, m1: float, m2: float, l1: float, lc1: float, lc2: float, I1: float,
                       I2: float, delta: float = 0.0, gravity: float = 0.0) -> np.ndarray:
    """The minimal vector a (4 entries, or 6 with ``gravity`` != 0) from physical link data.

    Masses in kg, lengths in m, inertias about the centres of mass in kg m^2, g in m/s^2.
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
