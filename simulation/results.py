"""The frozen result of a simulation run and the summary figures computed from it."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SimulationResult", "consensus_error", "fit_decay_rate"]

#: The decay fit ignores errors below this multiple of eps * max(1, max |q̇|) (roundoff floor).
FLOOR_EPS_MULTIPLE = 1e4
#: A decay fit needs at least this many recorded points above the floor.
MIN_FIT_POINTS = 8


@dataclass(frozen=True)
class SimulationResult:
    """One scenario's trajectories, the settings that produced them, and the summary.

    Trajectories (recorded every ``record_every`` steps and at ``t[-1]``):

    t : (T,) times (s).
    q, qdot, v : (T, n, m) positions, velocities, observer states (eq. 4/21).
    tau : (T, n, m) control torques (eq. 10 / Remark 3); in sampled mode the value held on
        [t, t + h).
    ahat : (T, n, p) parameter estimates (eq. 11), or None when no agent is an arm (rows of
        double-integrator agents are zero).

    Settings: ``mode`` ("sampled" | "continuous"), ``step`` (s), ``substeps`` (RK4 substeps of
    the plant per sample, sampled mode), ``interpolation`` of delayed signals ("exact",
    "linear", "cubic Hermite"), ``history`` ("zero" | "constant"), ``duration`` (s),
    ``record_every``, ``divergence_bound``.

    Summary (at t_end = t[-1]):

    final_velocity : (n, m) q̇_i(t_end).
    vbar_predicted : (m,) eq. (5) with gamma of L_b (analysis.graph.check_network); with
        ``history="constant"`` the same conserved quantity with the history's integral added;
        the leader's velocity with a leader (Corollary 1); None without a spanning tree.
    velocity_reference : what ``vbar_predicted`` is.
    velocity_error : max_i,k |q̇_i,k(t_end) - v̄_k| (None without v̄).
    position_spread : max_k (max_i q_i,k - min_i q_i,k) at t_end.
    leader_tracking_error : max_i,k |q_i,k(t_end) - q_L,k(t_end)|, None without a leader.
    decay_rate_simulated : slope alpha (1/s) of a least-squares fit of log e(t) over the tail
        window, e(t) = max_i,k |q̇_i,k(t) - v̄_k|, so e ~ C exp(alpha t) (negative when
        converging, the sign convention of a spectral abscissa). The window is the second half
        of the run cut where e falls to the roundoff floor; None when fewer than 8 points remain.
    decay_fit_window : (t_start, t_stop) of that fit, or None.
    decay_rate_predicted : left None for the analysis layer to fill (spectral abscissa).
    """

    scenario_name: str
    t: np.ndarray
    q: np.ndarray
    qdot: np.ndarray
    v: np.ndarray
    tau: np.ndarray
    ahat: np.ndarray | None
    mode: str
    step: float
    substeps: int
    interpolation: str
    history: str
    duration: float
    record_every: int
    divergence_bound: float
    final_velocity: np.ndarray
    vbar_predicted: np.ndarray | None
    velocity_reference: str
    velocity_error: float | None
    position_spread: float
    leader_tracking_error: float | None
    decay_rate_simulated: float | None
    decay_fit_window: tuple[float, float] | None
    decay_rate_predicted: float | None = None

    @property
    def n(self) -> int:
        return int(self.q.shape[1])

    @property
    def dof(self) -> int:
        return int(self.q.shape[2])


def consensus_error(qdot: np.ndarray, vbar: np.ndarray) -> np.ndarray:
    """e(t) = max_i,k |q̇_i,k(t) - v̄_k| for (T, n, m) velocities; returns (T,)."""
    return np.abs(qdot - vbar[None, None, :]).max(axis=(1, 2))


def fit_decay_rate(t: np.ndarray, err: np.ndarray, floor: float) -> tuple[float | None, tuple | None]:
    """Least-squares slope of log err over the second half of the run, above ``floor``.

    Returns (alpha, (t_start, t_stop)) or (None, None) when too few points qualify.
    """
    half = t >= 0.5 * t[-1]
    above = err > floor
    idx = np.flatnonzero(half)
    if idx.size == 0:
        return None, None
    # stop at the first point of the tail that reached the floor: below it only roundoff is left
    below = np.flatnonzero(~above[idx])
    stop = idx[below[0]] if below.size else idx[-1] + 1
    sel = np.arange(idx[0], stop)
    if sel.size < MIN_FIT_POINTS:
        return None, None
    slope = np.polyfit(t[sel], np.log(err[sel]), 1)[0]
    return float(slope), (float(t[sel[0]]), float(t[sel[-1]]))
