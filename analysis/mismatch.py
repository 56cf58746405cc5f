"""What constant delay mismatch does to the paper's scheme: the consensus velocity and the steady
position offsets when the reference velocity (6) compensates with assumed delays T̂_ij while the
links delay by T_ij.

Derivation (leaderless). The observer (4) runs on the true delays, so v -> v̄ of eq. (5). At a
steady state q̇_i = c and q_i = c t + delta_i for every agent, s_i = 0, and eq. (6) gives

    c = (1 + sum_j w_ij T̂_ij) v̄ - sum_j w_ij (q_i - q_j(t - T_ij))
      = (1 + sum_j w_ij T̂_ij) v̄ - c sum_j w_ij T_ij - (L_w delta)_i,

that is c (1 + sum_j w_ij T_ij) + (L_w delta)_i = (1 + sum_j w_ij T̂_ij) v̄ for every i.
Multiplying by gamma_w,i and summing (gamma_w^T L_w = 0, sum gamma = 1):

    c = v̄ (1 + sum_ij gamma_i w_ij T̂_ij) / (1 + sum_ij gamma_i w_ij T_ij),

and the offsets solve L_w delta = r with r_i = (1 + sum_j w_ij T̂_ij) v̄ - c (1 + sum_j w_ij T_ij)
(gamma_w^T r = 0 by the choice of c, so a solution exists; it is unique up to a common shift
because a spanning tree makes the null space of L_w span{1}). Position consensus survives
exactly when r = 0, e.g. when T̂ = T.

With a leader (eq. 23) the agents reach q̇_L and, writing delta_i for q_i - q_L at steady state,
the same steps give (L_w + diag w_i0) delta = q̇_L (sum_j w_ij (T̂_ij - T_ij) + w_i0 (T̂_i0 - T_i0)):
a constant tracking offset unless the mismatch vanishes.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .graph import vbar as eq5_vbar
from .network import Network, NetworkError

__all__ = ["MismatchPrediction", "mismatch_prediction"]


@dataclass(frozen=True)
class MismatchPrediction:
    """The steady state of the scheme with assumed delays T̂ in eq. (6) / (23).

    Attributes
    ----------
    network : Network
        With the true delays T_ij (and T_i0).
    assumed_delay : (E,) array
        T̂_ij, in the network's link order.
    assumed_leader_delay : (E0,) array or None
        T̂_i0 of the leader links.
    observer_velocity : (m,) array
        v̄ of eq. (5) with the true delays (the observer does not use T̂), or q̇_L.
    consensus_velocity : (m,) array
        c: what every q̇_i converges to.
    offsets : (n, m) array
        delta: leaderless, q_i - c t - (common shift), normalised so sum_i gamma_w,i delta_i = 0;
        with a leader, q_i - q_L at steady state.
    position_disagreement : float
        max over coordinates of max_i delta_i - min_i delta_i (leaderless), or max |delta| (the
        steady tracking error) with a leader.
    velocity_bias : float
        max |c - v̄|.
    """

    network: Network
    assumed_delay: np.ndarray
    assumed_leader_delay: np.ndarray | None
    observer_velocity: np.ndarray
    consensus_velocity: np.ndarray
    offsets: np.ndarray
    position_disagreement: float
    velocity_bias: float

    @property
    def position_consensus(self) -> bool:
        """Positions still agree (leaderless) or track the leader exactly (with a leader)."""
        scale = max(1.0, float(np.max(np.abs(self.offsets))) if self.offsets.size else 1.0)
        return self.position_disagreement <= 1e-12 * scale


def _assumed(name: str, values, size: int) -> np.ndarray:
    arr = np.asarray(values, dtype=float).reshape(-1)
    if arr.shape != (size,):
        raise NetworkError(f"{name} must have one entry per link ({size}), got {arr.size}")
    bad = np.flatnonzero(~np.isfinite(arr) | (arr < 0))
    if bad.size:
        raise NetworkError(f"{name}[{bad[0]}] must be a finite number >= 0, got {arr[bad[0]]}")
    return arr


def _grounded_solve(lap: sp.csr_matrix, rhs: np.ndarray, fixed: int | None) -> np.ndarray:
    """Solve lap x = rhs; with ``fixed`` (a root), x_fixed = 0 and that row is dropped (the rest
    of a spanning-tree Laplacian is then nonsingular)."""
    n = lap.shape[0]
    if fixed is None:
        return spla.spsolve(lap.tocsc(), rhs).reshape(rhs.shape)
    keep = np.flatnonzero(np.arange(n) != fixed)
    out = np.zeros_like(rhs)
    if keep.size:
        sub = lap[keep][:, keep].tocsc()
        out[keep] = spla.spsolve(sub, rhs[keep]).reshape(out[keep].shape)
    return out


def mismatch_prediction(network: Network, assumed_delay, qdot0=None, *,
                        assumed_leader_delay=None, observer_velocity=None) -> MismatchPrediction:
    """Consensus velocity and steady offsets with assumed delays T̂ (module docstring).

    Parameters
    ----------
    network : Network
        True delays T_ij; needs a spanning tree (leaderless) or a leader that reaches everyone.
    assumed_delay : (E,) array
        T̂_ij of each link, in the order of ``network.to`` / ``network.frm``.
    qdot0 : (n, m) array
        Initial velocities, for v̄ of eq. (5) (leaderless only).
    assumed_leader_delay : (E0,) array, optional
        T̂_i0 of each leader link (default: the true T_i0).
    observer_velocity : (m,) array, optional
        Leaderless: the observer's limit to build c and the offsets on, instead of eq. (5)'s
        v̄ from ``qdot0`` (zero history). Both are linear in it, and a run may reach another
        one: eq. (5)'s conserved quantity with a constant history, or a sampled run's own limit
        (:func:`delaycons.reports.verify.predicted_velocity`).
    """
    T_hat = _assumed("assumed_delay", assumed_delay, network.num_edges)
    n, w = network.n, network.w
    comp_true = 1.0 + np.bincount(network.to, weights=w * network.delay, minlength=n)
    comp_assumed = 1.0 + np.bincount(network.to, weights=w * T_hat, minlength=n)
    lap = network.laplacian("w", sparse=True)
    leader = network.leader
    if leader is not None:
        reach = network.system("w", leader=True).zero_root
        if reach.present:
            raise NetworkError("the leader does not reach every agent: no steady tracking state")
        T0_hat = (leader.delay.copy() if assumed_leader_delay is None
                  else _assumed("assumed_leader_delay", assumed_leader_delay, leader.to.size))
        qL = np.asarray(leader.velocity, dtype=float)
        mism = np.bincount(network.to, weights=w * (T_hat - network.delay), minlength=n)
        mism[leader.to] += leader.w * (T0_hat - leader.delay)
        grounded = (lap + sp.diags(np.bincount(leader.to, weights=leader.w, minlength=n))).tocsr()
        delta = _grounded_solve(grounded, np.outer(mism, qL), None)
        disagreement = float(np.max(np.abs(delta))) if delta.size else 0.0
        return MismatchPrediction(network=network, assumed_delay=T_hat, assumed_leader_delay=T0_hat,
                                  observer_velocity=qL, consensus_velocity=qL.copy(), offsets=delta,
                                  position_disagreement=disagreement, velocity_bias=0.0)
    if qdot0 is None and observer_velocity is None:
        raise NetworkError("the mismatch prediction needs the initial velocities (initial.qdot) for v̄")
    tree = network.spanning_tree
    if not tree.holds:
        raise NetworkError("no consensus without a spanning tree: " + tree.explanation())
    gamma_w = network.gamma("w")
    if observer_velocity is None:
        vbar = np.asarray(eq5_vbar(network, network.gamma("b"), np.asarray(qdot0, dtype=float)), dtype=float)
    else:
        vbar = np.asarray(observer_velocity, dtype=float)
    vbar = vbar.reshape(-1)
    c = vbar * float(gamma_w @ comp_assumed) / float(gamma_w @ comp_true)
    r = np.outer(comp_assumed, vbar) - np.outer(comp_true, c)          # (n, m)
    delta = _grounded_solve(lap, r, int(tree.roots[0]))
    delta = delta - gamma_w @ delta                                    # the gamma-weighted mean to 0
    disagreement = float(np.max(delta.max(axis=0) - delta.min(axis=0))) if delta.size else 0.0
    return MismatchPrediction(network=network, assumed_delay=T_hat, assumed_leader_delay=None,
                              observer_velocity=vbar, consensus_velocity=c, offsets=delta,
                              position_disagreement=disagreement, velocity_bias=float(np.max(np.abs(c - vbar))))
