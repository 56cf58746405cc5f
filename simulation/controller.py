"""The scheme of Sections III-IV for all agents at once, written on link-aggregated inputs.

The network enters only through sums over received links, which :mod:`simulation.links`
forms from the delay buffers (one sparse or dense product per stage, no loop over agents):

    Sv_i  = sum_j b_ij v_j(t - T_ij)       Sq_i = sum_j w_ij q_j(t - T_ij)
    Sqd_i = sum_j w_ij q̇_j(t - T_ij)

With a leader, ``d_b``, ``d_w`` and ``D_T`` include b_i0, w_i0 and w_i0 T_i0, and the leader
terms ``b_i0 q̇_L(t - T_i0)``, ``w_i0 q_L(t - T_i0)``, ``w_i0 q̇_L(t - T_i0)`` are added to Sv,
Sq and Sqd by the caller (eqs. 21, 23).
"""
from __future__ import annotations

import numpy as np

__all__ = ["adaptation_rate", "double_integrator_torque", "observer_rate", "reference_acceleration",
           "reference_velocity", "slotine_li_torque"]


def observer_rate(v, sum_b_vdel, d_b) -> np.ndarray:
    """v̇_i = -sum_j b_ij (v_i - v_j(t - T_ij)) (eq. 4; eq. 21 with the leader terms folded in).

    Parameters
    ----------
    v : (N, m) observer states.
    sum_b_vdel : (N, m) sum_j b_ij v_j(t - T_ij) (+ b_i0 q̇_L(t - T_i0)).
    d_b : (N, 1) sum_j b_ij (+ b_i0).
    """
    return sum_b_vdel - d_b * v


def reference_velocity(q, v, sum_w_qdel, d_w, d_t) -> np.ndarray:
    """q̇_r,i = D_T,i v_i - sum_j w_ij (q_i - q_j(t - T_ij)) (eq. 6; eq. 23 with the leader).

    ``d_t`` : (N, 1) 1 + sum_j w_ij T_ij (+ w_i0 T_i0); ``d_w`` : (N, 1) sum_j w_ij (+ w_i0).
    """
    return d_t * v - d_w * q + sum_w_qdel


def reference_acceleration(qdot, vdot, sum_w_qdotdel, d_w, d_t) -> np.ndarray:
    """q̈_r,i = D_T,i v̇_i - sum_j w_ij (q̇_i - q̇_j(t - T_ij)), the time derivative of eq. (6)/(23)."""
    return d_t * vdot - d_w * qdot + sum_w_qdotdel


def slotine_li_torque(regressor, ahat, s, gain) -> np.ndarray:
    """τ = Y(q, q̇, q̇_r, q̈_r) â - K s (eq. 10) with K = gain I.

    ``regressor`` (N, m, p), ``ahat`` (N, p), ``s`` (N, m) = q̇ - q̇_r (eq. 7), ``gain`` scalar or (N, 1).
    """
    return np.matmul(regressor, ahat[:, :, None])[:, :, 0] - gain * s


def adaptation_rate(regressor, s, gamma) -> np.ndarray:
    """â̇ = -Γ Y^T s (eq. 11) with Γ = gamma I; returns (N, p)."""
    return -gamma * np.matmul(s[:, None, :], regressor)[:, 0, :]


def double_integrator_torque(qddot_r, s, k) -> np.ndarray:
    """Remark 3: τ = q̈_r - k s, the Slotine-Li law with M = I, C = 0 and known parameters.

    With q̇_r and q̈_r of eqs. (6)-(7) this is exactly Remark 3's closed loop
    q̈_i = -sum w_ij (q̇_i - q̇_j(t-T_ij)) - k sum w_ij (q_i - q_j(t-T_ij)) + D_T,i (v̇_i + k v_i) - k q̇_i.
    """
    return qddot_r - k * s
