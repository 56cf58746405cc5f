"""One scenario's verification: every claim of the paper checked by the symbolic, frequency-domain
and time-domain paths, computed once into a frozen :class:`Verification` that figures and
renderers only read. This is the one place where predictions meet simulations.

The checks, grouped by the paper's statement they test:

- **Lemma 1** (graph conditions of L_w and L_b) and, with a leader, the spanning tree of G*
  rooted at vertex 0 (Corollaries 1-2).
- **Lemma 2** (the observer, eq. 4): the B subsystem's certificate, zero root, argument count,
  rightmost roots and limit; v̄ of eq. (5) by the final value theorem; the simulated observer.
- **Theorem 1** (eq. 15): the same analysis for W; the simulated q̇_i -> v̄ and q_i - q_j -> 0.
- **Remark 3**: the same network with double integrators and Remark 3's controller, run in
  continuous mode (RK4 on the delay equation), against the same v̄ (or q̇_L).
- **Corollaries 1 and 2** (leader): grounded analysis, v_i -> q̇_L, q_i - q_L -> 0, q̇_i -> q̇_L.
- **Paper**: a scenario named in :attr:`Expectations.paper_vbar` (the built-in
  ``paper-leaderless``) is also checked against the paper's printed v̄ = [0.4286, -0.2857].

Every simulated claim is judged by :mod:`reports.judge` (PASS, FAIL only on a contradiction,
INCONCLUSIVE with the duration that would decide), with the predicted rates of the analysis and
the run's own numerical floor. The simulated time is the file's, an override, or ``auto``
(:func:`resolve_duration`). Wrong expectations can be injected for testing through
:class:`Expectations`, e.g. ``Expectations(consensus_velocity={"small": (9.0, 9.0)})``.
"""
from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np

from delaycons.analysis.claims import Claim, Verdict, judge
from delaycons.analysis.frequency import frequency_response
from delaycons.analysis.graph import GraphCheck, check_network, constant_history_vbar
from delaycons.analysis.summary import AnalysisSummary, analyze_network
from delaycons.analysis.symbolic import SymbolicModel, expansion_terms, symbolic_model
from delaycons.simulation import (MODELS, DoubleIntegrator, Scenario, SimulationDiverged, SimulationResult,
                                  SimulationSettings, simulate)
from delaycons.simulation.links import snapped_lags

from . import real_links
from . import robustness as robustness_mod
from .judge import RELATIVE_LEVEL, Convergence, judge_convergence, numerical_floor

__all__ = ["Comparison", "DEFAULT_EXPECTATIONS", "Expectations", "FrequencyData", "ObserverSweep", "Run",
           "Verification", "as_delivered", "compare", "compare_delivered", "consensus_error", "fit_decay_rate",
           "predicted_velocity", "read_header", "resolve_duration", "symbolic_models", "verify"]

#: Agents up to this many get the symbolic G(p) (above: only M(p) and det M(p) in LaTeX).
SYMBOLIC_G_LIMIT = 6
#: Agents up to this many get any symbolic model at all ...
SYMBOLIC_LIMIT = 12
#: ... and only while det M(p)'s Leibniz expansion has at most this many terms
#: (analysis.symbolic.expansion_terms): Berkowitz on exponentials, the adjugate and the factoring
#: grow steeply with it (measured, for one system: 10 terms 1.3 s, 17 terms 2.7 s, 35 terms 22 s,
#: 53 and 120 terms over a minute; the paper's networks have 2).
SYMBOLIC_TERMS_LIMIT = 20
#: G(p) = adj M(p) / det M(p) is formed (up to SYMBOLIC_G_LIMIT agents) only up to this many
#: terms: each of its n^2 entries is factored over p and the delay factors (4 agents: 5 terms
#: 2.7 s, 8 terms 6.3 s for the 16 entries).
SYMBOLIC_G_TERMS_LIMIT = 6


@dataclass(frozen=True)
class Expectations:
    """What the time-domain checks expect beyond the predictions; the defaults are the paper's.

    Attributes
    ----------
    relative_level : float
        The decision level of a convergence claim relative to the initial error
        (:data:`reports.judge.RELATIVE_LEVEL`, three orders of magnitude).
    paper_vbar : mapping scenario name -> (m,) tuple
        The paper's printed v̄ for the scenarios it applies to (Section V: [0.4286, -0.2857]).
    paper_decimals : int
        The decimals the paper prints: the printed v̄ is matched within half a unit of the last.
    consensus_velocity : mapping scenario name -> (m,) tuple
        Overrides the predicted consensus velocity (eq. 5, or q̇_L) in the simulated checks of
        that scenario; empty by default (use the prediction). For injecting a wrong value.
    """

    relative_level: float = RELATIVE_LEVEL
    paper_vbar: Mapping[str, tuple[float, ...]] = field(
        default_factory=lambda: MappingProxyType({"paper-leaderless": (0.4286, -0.2857)}))
    paper_decimals: int = 4
    consensus_velocity: Mapping[str, tuple[float, ...]] = field(default_factory=lambda: MappingProxyType({}))


DEFAULT_EXPECTATIONS = Expectations()


@dataclass(frozen=True)
class ObserverSweep:
    """max_i,k |jw V_i,k(jw) - v̄_k| along w: the observer's v̄ recovered in frequency (eq. 4).

    V(p) = G_b(p) v(0) (zero history); with the leader V(p) = G_g(p) [v(0) + b_0 q̇_L^T e^{-T_0 p}/p].
    omega : (N,) rad/s; error : (N,); reference : (m,) v̄ or q̇_L.
    """

    omega: np.ndarray
    error: np.ndarray
    reference: np.ndarray


@dataclass(frozen=True)
class Run:
    """One simulation of a verification and what it showed.

    Attributes
    ----------
    label : str
        "scenario" (the file's agents) or "Remark 3" (double integrators, continuous mode).
    scenario : Scenario
        What was simulated (with the resolved duration).
    result : SimulationResult or None
        None when the run diverged.
    comparison : Comparison or None
    diverged : str
        The divergence message (which step or gain would be stable), empty otherwise.
    convergence : mapping claim key -> Convergence
        The judged error signals ("observer", "velocity", "position").
    errors : mapping claim key -> (T,) array
        The error signals themselves, for the figures.
    links : str
        What its links were for the paper's claims: "paper", "mismatch" or "real"
        (:func:`_link_regime`).
    """

    label: str
    scenario: Scenario
    result: SimulationResult | None
    comparison: Comparison | None
    diverged: str
    convergence: Mapping[str, Convergence]
    errors: Mapping[str, np.ndarray]
    links: str = "paper"


@dataclass(frozen=True)
class FrequencyData:
    """G(jω) of the position system with the exact delays, for the Bode figure.

    omega : (N,) rad/s; entries : mapping "G_ij" -> (N,) complex; sigma_max : (N,) largest
    singular value of G(jω) (None above :data:`BODE_SVD_LIMIT` agents).
    """

    omega: np.ndarray
    entries: Mapping[str, np.ndarray]
    sigma_max: np.ndarray | None


@dataclass(frozen=True)
class Verification:
    """Everything the report shows about one scenario, computed once.

    Attributes
    ----------
    scenario : Scenario
        As loaded (its duration may be ``None``: auto).
    header : str
        The comment block at the top of the scenario file.
    analysis : AnalysisSummary
        analysis.summary.analyze_network on the network (grounded with a leader).
    symbolic : dict "w"/"b" -> SymbolicModel, without the systems over :data:`SYMBOLIC_LIMIT`
        agents or :data:`SYMBOLIC_TERMS_LIMIT` terms (``symbolic_note`` says which and why).
    observer_sweep : ObserverSweep or None (None without a predicted velocity).
    frequency : FrequencyData or None
    duration, duration_reason : float, str
        The simulated time and why it was chosen (the file's, an override, or auto).
    runs : tuple of Run
        The scenario's run and the Remark 3 run.
    predicted_velocity : (m,) array or None
        The consensus velocity the simulated checks compare with (eq. 5 with gamma_b, q̇_L with
        a leader, or the expectation's override).
    expectations : Expectations
    checks : tuple of Claim
        Every claim with its verdict (PASS / FAIL / INCONCLUSIVE).
    notes : tuple of str
        Ambiguities and caveats the report states.
    """

    scenario: Scenario
    header: str
    analysis: AnalysisSummary
    symbolic: Mapping[str, SymbolicModel]
    observer_sweep: ObserverSweep | None
    frequency: FrequencyData | None
    duration: float
    duration_reason: str
    runs: tuple[Run, ...]
    predicted_velocity: np.ndarray | None
    expectations: Expectations
    checks: tuple[Claim, ...]
    notes: tuple[str, ...]
    real_links: real_links.RealLinksStudy | None = None
    robustness: "robustness_mod.Robustness | None" = None
    symbolic_note: str = ""

    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def leader(self) -> bool:
        return self.scenario.network.leader is not None

    @property
    def passed(self) -> bool:
        return all(c.verdict is Verdict.PASS for c in self.checks)

    @property
    def counts(self) -> dict[str, int]:
        """Number of checks of each verdict."""
        return {v.value: sum(c.verdict is v for c in self.checks) for v in Verdict}

    @property
    def simulation(self) -> SimulationResult | None:
        return self.runs[0].result

    @property
    def remark3(self) -> SimulationResult | None:
        return self.runs[1].result

    @property
    def simulation_comparison(self) -> Comparison | None:
        return self.runs[0].comparison

    @property
    def remark3_comparison(self) -> Comparison | None:
        return self.runs[1].comparison

    @property
    def reconstructed(self) -> bool:
        """The scenario file says something in it was reconstructed (its header)."""
        return "reconstruct" in self.header.lower()


def read_header(path) -> str:
    """The leading ``#`` comment block of a YAML scenario file, without the ``#`` marks ("" for JSON)."""
    lines = []
    try:
        text = Path(path).read_text(encoding="utf-8")
    except OSError:
        return ""
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        lines.append(line[1:].strip())
    return "\n".join(lines).strip()


def _vec(x) -> str:
    return "[" + ", ".join(f"{v:.6g}" for v in np.asarray(x, dtype=float).ravel()) + "]"


# ---------------------------------------------------------------------- predictions meet simulations
#: The decay fit ignores errors below this multiple of eps * max(1, max |q̇|) (roundoff floor).
FLOOR_EPS_MULTIPLE = 1e4
#: "Clearly above the floor": the fit uses errors above this multiple of the run's floor.
FLOOR_MARGIN = 10.0
#: A decay fit needs at least this many recorded points.
MIN_FIT_POINTS = 8
#: A final segment of the log-error is flat when its slope is within this fraction of the decay's,
PLATEAU_SLOPE_RATIO = 0.1
#: ... e changes along it by less than this factor,
PLATEAU_CHANGE = 2.0
#: ... it covers at least this fraction of the run,
PLATEAU_SPAN = 0.1
#: ... and e fell by at least this factor before it (a floor is reached after a long decay).
PLATEAU_DROP = 1e3


def consensus_error(qdot: np.ndarray, reference: np.ndarray) -> np.ndarray:
    """e(t) = max_i,k |q̇_i,k(t) - v̄_k| for (T, n, m) velocities and (m,) v̄; returns (T,)."""
    return np.abs(qdot - np.asarray(reference)[None, None, :]).max(axis=(1, 2))


def _plateau(t: np.ndarray, log_err: np.ndarray) -> float | None:
    """Start time of a final flat segment of log e(t), or None.

    A continuous two-slope line (decay slope a1 until t_b, slope a2 after) is fitted by least
    squares for every candidate t_b. The best fit has a plateau when the error first decays
    (a1 < 0) by at least PLATEAU_DROP, then stays flat: |a2| <= PLATEAU_SLOPE_RATIO |a1|, e
    changes by less than PLATEAU_CHANGE along the flat part, which covers at least PLATEAU_SPAN
    of the run. A slow mode after a fast one still decays along the run and is not a floor.
    """
    count = t.size
    if count < 2 * MIN_FIT_POINTS:
        return None
    candidates = np.unique(np.linspace(MIN_FIT_POINTS, count - MIN_FIT_POINTS, min(200, count)).astype(int))
    best, best_sse = None, np.inf
    for b in candidates:
        tb = t[b]
        basis = np.stack([np.ones(count), np.minimum(t - tb, 0.0), np.maximum(t - tb, 0.0)], axis=1)
        coef, *_ = np.linalg.lstsq(basis, log_err, rcond=None)
        sse = float(np.sum((basis @ coef - log_err) ** 2))
        if sse < best_sse:
            best, best_sse = (tb, coef[1], coef[2]), sse
    tb, a1, a2 = best
    flat = abs(a2) <= PLATEAU_SLOPE_RATIO * abs(a1) and abs(a2) * (t[-1] - tb) <= np.log(PLATEAU_CHANGE)
    long_decay = a1 < 0 and -a1 * (tb - t[0]) >= np.log(PLATEAU_DROP)
    if flat and long_decay and (t[-1] - tb) >= PLATEAU_SPAN * (t[-1] - t[0]):
        return float(tb)
    return None


def fit_decay_rate(t: np.ndarray, err: np.ndarray, floor: float) -> tuple[float | None, tuple | None, float]:
    """The exponential rate alpha of e ~ C exp(alpha t), fitted only where e is clearly above
    the run's floor.

    The run's floor is the larger of ``floor`` (roundoff) and the level of a final plateau of
    e (:func:`_plateau`: where a discretisation or roundoff floor stops the decay). With t_stop
    the first time e falls to FLOOR_MARGIN times that floor (or the end of the run), the fit is a
    least-squares line through log e over [t_stop / 2, t_stop]: the later half of the decay,
    past the initial transient.

    Returns
    -------
    (alpha, (t_start, t_stop), floor) : the slope alpha of log e (1/s; negative when converging,
    the rate is -alpha); (None, None, floor) with fewer than MIN_FIT_POINTS points.
    """
    t, err = np.asarray(t, dtype=float), np.asarray(err, dtype=float)
    above = np.flatnonzero(err <= floor)
    usable = above[0] if above.size else err.size            # the decay before the roundoff floor
    run_floor = floor
    if usable >= 2 * MIN_FIT_POINTS:
        start = _plateau(t[:usable], np.log(err[:usable]))
        if start is not None:
            run_floor = max(floor, float(np.median(err[:usable][t[:usable] >= start])))
    low = np.flatnonzero(err <= FLOOR_MARGIN * run_floor)
    stop = low[0] if low.size else err.size
    t_stop = t[stop - 1] if stop > 0 else t[0]
    sel = np.flatnonzero((t[:stop] >= 0.5 * t_stop) & (err[:stop] > FLOOR_MARGIN * run_floor))
    if sel.size < MIN_FIT_POINTS:
        return None, None, run_floor
    slope = np.polyfit(t[sel], np.log(err[sel]), 1)[0]
    return float(slope), (float(t[sel[0]]), float(t[sel[-1]])), run_floor


#: What the time-domain claims aim at without a leader or an override.
VBAR_EQ5 = "v̄ of eq. (5) with gamma of L_b"


def predicted_velocity(scenario: Scenario, check: GraphCheck, settings=None) -> tuple[np.ndarray | None, str]:
    """The consensus velocity the run should reach, and what it is.

    Eq. (5) with gamma of L_b (``check.vbar``); with ``history="constant"`` the observer's
    conserved quantity sum_i gamma_i v_i + sum_ij gamma_i b_ij int_{t-T_ij}^t v_j starts with the
    history's integral T_ij v_j(0), so v̄ = sigma_v (sum_i gamma_i q̇_i(0) + sum_ij gamma_i b_ij
    T_ij q̇_j(0)); the leader's velocity with a leader (Corollary 1); None without a spanning tree.

    With the run's ``settings`` (:class:`~delaycons.simulation.results.RunSettings`), a sampled
    run with zero history on the paper's links gets the limit of its own scheme
    (:func:`sampled_zero_history_shift`), which differs from eq. (5) by up to h b q̇.
    """
    net = scenario.network
    if net.leader is not None:
        ok = check.leader is not None and check.leader.spanning_tree
        return (np.asarray(net.leader.velocity, dtype=float) if ok else None), "leader velocity (Corollary 1)"
    if check.gamma_b is None:
        return None, "none (no spanning tree)"
    qd0 = np.asarray(scenario.qdot0, dtype=float)
    if scenario.simulation.history == "zero":
        vbar, what = np.asarray(check.vbar, dtype=float), "eq. (5), gamma of L_b (zero history)"
        if (settings is not None and settings.mode == "sampled" and settings.interpolation == "linear"
                and settings.history == "zero" and scenario.ideal_links):
            shift = sampled_zero_history_shift(net, check, qd0, settings.step)
            if np.any(shift != 0.0):
                vbar = vbar + shift
                what += (f", plus the sampled scheme's shift {_vec(shift)}: a link whose delay is not a whole number "
                         "of steps reads the zero history at its last step before T, where linear reads on the grid "
                         "would give (1 - f) q̇_j(0)")
        return vbar, what
    return constant_history_vbar(net, check.gamma_b, qd0), "eq. (5) conserved quantity with constant history"


@dataclass(frozen=True)
class Comparison:
    """One simulation against the predictions for its scenario: where the two paths meet.

    Attributes
    ----------
    final_velocity : (n, m) q̇_i(t_end).
    vbar_predicted : (m,) or None
        :func:`predicted_velocity`: what the observer reaches.
    velocity_predicted : (m,) or None
        What the agents' velocities reach: ``vbar_predicted``, except on constant links that
        eq. (6) compensates with other assumed delays, where it is c of the mismatch closed form
        (:func:`reports.real_links.mismatch_of`).
    velocity_reference : str
        What ``velocity_predicted`` is.
    velocity_error, observer_error : float or None
        max_i,k |q̇_i,k(t_end) - c_k| with c = ``velocity_predicted`` and max_i,k |v_i,k(t_end) - v̄_k|.
    position_spread : float
        max_k (max_i q_i,k - min_i q_i,k) at t_end.
    leader_tracking_error : float or None
        max_i,k |q_i,k(t_end) - q_L,k(t_end)| with a leader.
    decay_rate_simulated : float or None
        The rate r of e(t) ~ C e^{-r t} fitted to e(t) = max_i,k |q̇_i,k(t) - c_k| by
        :func:`fit_decay_rate` (1/s, positive when converging).
    decay_fit_window : (t_start, t_stop) or None
    decay_floor : float
        The run's floor the fit stayed clearly above.
    decay_rate_predicted : float or None
        The rate of the slowest simulated linear mode (error ~ e^{-r t}, r > 0 when converging):
        minus the larger spectral abscissa of the W and B systems and, with Remark 3's
        controller, the sliding loop ṡ = -k s (rate k); None without roots.
    decay_modes : dict
        Each of those rates (1/s, positive) by name.
    decay_note : str
        What the prediction leaves out (the adaptation transient of eq. (11) with arms).
    """

    final_velocity: np.ndarray
    vbar_predicted: np.ndarray | None
    velocity_predicted: np.ndarray | None
    velocity_reference: str
    velocity_error: float | None
    observer_error: float | None
    position_spread: float
    leader_tracking_error: float | None
    decay_rate_simulated: float | None
    decay_fit_window: tuple[float, float] | None
    decay_floor: float
    decay_rate_predicted: float | None
    decay_modes: Mapping[str, float]
    decay_note: str

    def as_json(self) -> dict:
        """The keys `delaycons simulate --json` prints (plain values)."""
        return {"final_velocity": self.final_velocity.tolist(),
                "vbar_predicted": None if self.vbar_predicted is None else self.vbar_predicted.tolist(),
                "velocity_predicted": None if self.velocity_predicted is None else self.velocity_predicted.tolist(),
                "velocity_reference": self.velocity_reference,
                "velocity_error": self.velocity_error, "observer_error": self.observer_error,
                "position_spread": self.position_spread, "leader_tracking_error": self.leader_tracking_error,
                "decay_rate_simulated": self.decay_rate_simulated,
                "decay_fit_window": None if self.decay_fit_window is None else list(self.decay_fit_window),
                "decay_floor": self.decay_floor,
                "decay_rate_predicted": self.decay_rate_predicted, "decay_modes": dict(self.decay_modes),
                "decay_note": self.decay_note}


def sampled_zero_history_shift(network, check: GraphCheck, qdot0: np.ndarray, step: float) -> np.ndarray:
    """How far the sampled scheme's consensus velocity lies from eq. (5) with zero history.

    The observer's forward-Euler step with linear reads between samples conserves the weighted
    sum of eq. (5) exactly but for one read per link: with T_ij / h = n_ij + f_ij (0 < f_ij < 1,
    lags snapped to whole steps as the delay lines snap them), the read at step n_ij falls at
    -f_ij h, before the link delivers, and the zero history gives 0 where linear interpolation
    between the grid's zero at -h and q̇_j(0) would give (1 - f_ij) q̇_j(0). So the limit is
    v̄ - sigma_v h sum_ij gamma_i b_ij (1 - f_ij) q̇_j(0): a shift of at most h b q̇, which does not
    shrink steadily with h (it is sigma_v sum gamma_i b_ij (ceil(T_ij / h) h - T_ij) q̇_j(0)).
    """
    lag = snapped_lags(network.delay, step)
    frac = lag - np.floor(lag)
    missing = np.where(frac > 0.0, 1.0 - frac, 0.0)
    g = check.gamma_b
    total = np.sum((g[network.to] * network.b * missing)[:, None] * qdot0[network.frm], axis=0)
    return -check.sigma_v * float(step) * total


def compare(result: SimulationResult, scenario: Scenario, check: GraphCheck, roots: Mapping | None = None
            ) -> Comparison:
    """Compare a run with the predictions for its scenario.

    Parameters
    ----------
    result : SimulationResult
        ``simulate(scenario)`` (or a run of the same network and initial state).
    scenario : Scenario
        What was simulated: its network, initial velocities, history and agents' controllers.
    check : GraphCheck
        ``analysis.graph.check_network(scenario.network, scenario.qdot0)``: gamma, sigma, v̄.
    roots : mapping "w"/"b" -> RootsResult, optional
        Rightmost roots of the positions and observer systems (grounded with a leader); without
        them no decay rate is predicted.
    """
    vbar, reference = predicted_velocity(scenario, check, result.settings)
    target = vbar
    if vbar is not None and _link_regime(scenario)[0] == "mismatch":
        # the observer still reaches v̄, the velocities the mismatch closed form's c built on it
        pred, _ = real_links.mismatch_of(scenario, observer_velocity=vbar)
        if pred is not None:
            target = np.asarray(pred.consensus_velocity, dtype=float)
            reference = (f"c of the mismatch closed form (eq. 6 with the assumed delays); the observer's "
                         f"{'q̇_L' if scenario.network.leader is not None else 'v̄'} = {_vec(vbar)}")
    qd, t = result.qdot, result.t
    final = np.array(result.final_velocity)
    vel_err = obs_err = None
    rate, window, floor = None, None, float("nan")
    if vbar is not None:
        vel_err = float(np.abs(final - target[None, :]).max())
        obs_err = float(np.abs(result.v[-1] - vbar[None, :]).max())
        floor = FLOOR_EPS_MULTIPLE * np.finfo(float).eps * max(1.0, float(np.abs(qd).max()))
        rate, window, floor = fit_decay_rate(t, consensus_error(qd, target), floor)
    spread = float((result.q[-1].max(axis=0) - result.q[-1].min(axis=0)).max())
    lead_err = None
    if result.leader_q is not None:
        lead_err = float(np.abs(result.q[-1] - result.leader_q[-1][None, :]).max())
    controllers = {MODELS[m.kind].controller for m in scenario.models}
    modes: dict[str, float] = {}
    if roots is not None:
        for which, label in (("w", "positions (W), -spectral abscissa"), ("b", "observer (B), -spectral abscissa")):
            r = roots.get(which)
            if r is not None and np.isfinite(r.spectral_abscissa):
                modes[label] = -float(r.spectral_abscissa)
        if modes and "remark3" in controllers:
            modes["sliding loop of Remark 3, s' = -k s"] = float(scenario.controller.k)
    predicted = min(modes.values()) if modes else None
    note = ""
    if "slotine-li" in controllers:
        note = ("the adaptation transient of the parameter estimates (eq. 11) is not a linear mode and is not "
                "predicted; the simulated rate of an adaptive run can differ from the linear modes")
    return Comparison(final_velocity=final, vbar_predicted=vbar, velocity_predicted=target,
                      velocity_reference=reference,
                      velocity_error=vel_err, observer_error=obs_err, position_spread=spread,
                      leader_tracking_error=lead_err, decay_rate_simulated=None if rate is None else -rate,
                      decay_fit_window=window,
                      decay_floor=floor, decay_rate_predicted=predicted, decay_modes=MappingProxyType(modes),
                      decay_note=note)


def _observer_sweep(scenario: Scenario, reference: np.ndarray) -> ObserverSweep:
    net = scenario.network
    leader = net.leader is not None
    omega = np.logspace(-4, 2, 121)
    G = frequency_response(net, which="b", leader=leader, omega=omega).frdata   # (n, n, N)
    s = 1j * omega
    rhs = np.broadcast_to(scenario.qdot0.astype(complex), (omega.size,) + scenario.qdot0.shape) * s[:, None, None]
    if leader:
        _, b0, t0 = net.leader.dense(net.n)
        lead = (b0[None, :] * np.exp(-np.outer(s, t0)))[:, :, None] * np.asarray(net.leader.velocity)[None, None, :]
        rhs = rhs + lead
    V = np.einsum("ijk,kjm->kim", G, rhs)          # jw V(jw): (N, n, m)
    err = np.abs(V - reference[None, None, :]).max(axis=(1, 2))
    return ObserverSweep(omega=omega, error=err, reference=reference)


def _remark3_scenario(scenario: Scenario, duration: float) -> Scenario:
    """The scenario's network as double integrators in continuous mode, stepped at the file's
    sample period or, where a link is shorter, at its delay (RK4 on the delay equation steps at
    most the shortest delay: links of 1 ms stopped the report with the default 5 ms step)."""
    n = scenario.network.n
    sim = scenario.simulation
    step = min(sim.sample_period, scenario.network.shortest_delay)
    return dataclasses.replace(
        scenario, name=scenario.name + " (Remark 3)",
        models=tuple(DoubleIntegrator() for _ in range(n)),
        simulation=SimulationSettings(duration=duration, sample_period=step,
                                      mode="continuous", history=sim.history),
        channels=real_links.remark3_channels(scenario))      # continuous mode: the nominal constant delays


def _say(progress: bool, text: str) -> None:
    if progress:
        print(f"[delaycons] {text}", file=sys.stderr, flush=True)


# ---------------------------------------------------------------------- rates and durations
#: Shortest and longest automatic duration (s).
AUTO_DURATION_RANGE = (10.0, 2000.0)
#: Extra decades the automatic duration allows for the initial growth of errors while the
#: delayed links fill, on top of the decision level.
AUTO_TRANSIENT_DECADES = 1.0
#: The adaptive loop's transient is not predicted; the automatic duration allows this much more.
AUTO_ADAPTIVE_FACTOR = 1.5
#: Agents up to this many get sigma_max(G(jw)) in the Bode figure.
BODE_SVD_LIMIT = 200


def _rates(summary: AnalysisSummary) -> dict[str, float]:
    """Decay rates r = -spectral abscissa (1/s) of the W and B systems that the analysis found."""
    out = {}
    for which in ("w", "b"):
        r = summary.roots.get(which)
        if r is not None and np.isfinite(r.spectral_abscissa):
            out[which] = -float(r.spectral_abscissa)
    return out


def _multiplicity(summary: AnalysisSummary, which: str) -> int:
    r = summary.roots[which]
    nonzero = r.roots != 0
    if not np.any(nonzero):
        return 1
    i = int(np.flatnonzero(nonzero)[np.argmax(r.roots[nonzero].real)])
    return int(r.multiplicities[i])


def resolve_duration(scenario: Scenario, summary: AnalysisSummary, *, override: float | str | None = None,
                     relative_level: float = RELATIVE_LEVEL) -> tuple[float, str]:
    """The simulated time for a scenario, and why.

    A number given as ``override`` or in the file wins. ``auto`` (the default) takes the slowest
    rate the linear analysis predicts for what the checks look at, r = min(-spectral abscissa of
    W and B, and k of Remark 3's controller), and asks for the time in which e^{-r t} falls by
    the decision level plus one decade for the initial transient, after twice the longest delay
    (the links' start-up), with 20 % margin: t = 2 T_max + 1.2 (ln(1 / level) + ln 10) / r.
    With adaptive arms it is 1.5 times longer (their transient is not predicted). Rounded up to
    10 s, within :data:`AUTO_DURATION_RANGE`.
    """
    value = override if override is not None else scenario.simulation.duration
    if value is not None and value != "auto":
        return float(value), ("from the command line" if override is not None else "from the scenario file")
    rates = _rates(summary)
    rates = {k: v for k, v in rates.items() if v > 0}
    net = scenario.network
    longest = float(net.delay.max()) if net.num_edges else 0.0
    if net.leader is not None:
        longest = max(longest, float(net.leader.delay.max()))
    if not rates:
        return 40.0, "auto: no decay rate is predicted (no stable linear mode found), so 40 s"
    controllers = {MODELS[m.kind].controller for m in scenario.models}
    # Remark 3's sliding loop s' = -k s is a mode only of agents driven by that controller (as in
    # compare); the arms' Slotine-Li loop has no k
    k = float(scenario.controller.k) if "remark3" in controllers else np.inf
    slowest = min(min(rates.values()), k)
    which = "the sliding loop k" if k <= min(rates.values()) else ("positions (W)" if rates.get("w", np.inf) <= rates.get("b", np.inf) else "the observer (B)")
    decades = np.log(1.0 / relative_level) + AUTO_TRANSIENT_DECADES * np.log(10.0)
    t = 2.0 * longest + 1.2 * decades / slowest
    adaptive = "slotine-li" in controllers
    if adaptive:
        t *= AUTO_ADAPTIVE_FACTOR
    wanted = 10.0 * np.ceil(t / 10.0)
    t = float(np.clip(wanted, *AUTO_DURATION_RANGE))
    reason = (f"auto: the slowest predicted rate is {slowest:.3g}/s ({which}); errors fall by "
              f"{1 / relative_level:.0e} plus a decade of start-up in about {wanted:g} s"
              + (" (x1.5 for the arms' adaptation transient)" if adaptive else ""))
    if wanted > t:
        # the run is cut to the cap: it cannot show that fall, and the reason must not say it does
        reason += f", cut to the longest auto duration, {t:g} s"
    return t, reason


# ---------------------------------------------------------------------- time-domain claims
def _fastest(summary: AnalysisSummary, which: str) -> float:
    r = summary.roots[which].roots
    return float(np.max(np.abs(r))) if r.size else 0.0


def _run_target(expected: np.ndarray, cmp, *, own: str) -> np.ndarray:
    """What one run's observer should reach: v̄ of eq. (5) (``expected``), or the run's own
    scheme's limit (``compare``'s, which a sampled run with zero history shifts by up to h b q̇)
    when ``expected`` is eq. (5)'s and that limit differs. An override or q̇_L stays as given."""
    if cmp is None or cmp.vbar_predicted is None or own != VBAR_EQ5:
        return expected
    ours = np.asarray(cmp.vbar_predicted, dtype=float)
    return ours if ours.shape == expected.shape and np.any(ours != expected) else expected


def _judge_run(run: SimulationResult, scenario: Scenario, summary: AnalysisSummary, target: np.ndarray,
               *, linear: bool, relative_level: float, velocity_target: np.ndarray | None = None,
               offsets: np.ndarray | None = None) -> tuple[dict, dict]:
    """Convergence of the observer (to ``target``), the velocities (to ``velocity_target``,
    default ``target``) and the positions (to agreement, or to the steady ``offsets`` of a
    delay mismatch) of one run."""
    velocity_target = target if velocity_target is None else velocity_target
    rates = _rates(summary)
    k = float(scenario.controller.k)
    settings = run.settings
    steps = int(round(float(run.t[-1]) / settings.step))
    t = run.t
    quarter = int(np.searchsorted(t, 0.75 * t[-1]))

    def floor_of(signal, which, initial):
        return numerical_floor(float(np.abs(signal[-1]).max()), steps, mode=settings.mode, step=settings.step,
                               fastest=_fastest(summary, which), initial=initial)

    errors, conv = {}, {}
    # observer (eq. 4 / 21): linear, rate of B
    e_v = np.abs(run.v - target[None, None, :]).max(axis=(1, 2))
    settled_v = float(np.abs(run.v[-1] - run.v[quarter]).max())
    conv["observer"] = judge_convergence(t, e_v, floor=floor_of(run.v, "b", e_v[0]), rate=rates.get("b"),
                                         multiplicity=_multiplicity(summary, "b"), settled_scale=settled_v,
                                         relative_level=relative_level)
    errors["observer"] = e_v
    # velocities: linear loop (Remark 3) at the slowest of W, B and k; the adaptive loop has no rate
    loop_rate = min([rates[w] for w in ("w", "b") if w in rates] + [k]) if (linear and rates) else None
    which = "w" if rates.get("w", np.inf) <= rates.get("b", np.inf) else "b"
    e_q = np.abs(run.qdot - velocity_target[None, None, :]).max(axis=(1, 2))
    settled_q = float(np.abs(run.qdot[-1] - run.qdot[quarter]).max())
    conv["velocity"] = judge_convergence(t, e_q, floor=floor_of(run.qdot, "w", e_q[0]), rate=loop_rate,
                                         multiplicity=_multiplicity(summary, which), settled_scale=settled_q,
                                         relative_level=relative_level)
    errors["velocity"] = e_q
    # positions: the disagreement max_k (max_i q_i,k - min_i q_i,k), or |q_i - q_L| with a leader
    shift = np.zeros((1,) + run.q.shape[1:]) if offsets is None else np.asarray(offsets, dtype=float)[None]
    if run.leader_q is not None:
        rel = run.q - run.leader_q[:, None, :] - shift
        e_p = np.abs(rel).max(axis=(1, 2))
        moved = rel[-1] - rel[quarter]
    else:
        q = run.q - shift
        e_p = (q.max(axis=1) - q.min(axis=1)).max(axis=1)
        centred = q - q.mean(axis=1, keepdims=True)
        moved = centred[-1] - centred[quarter]
    conv["position"] = judge_convergence(t, e_p, floor=floor_of(run.q, "w", e_p[0]), rate=loop_rate,
                                         multiplicity=_multiplicity(summary, which),
                                         settled_scale=float(np.abs(moved).max()), relative_level=relative_level)
    errors["position"] = e_p
    return conv, errors


def _link_regime(scenario: Scenario) -> tuple[str, str]:
    """What the paper's time-domain claims mean on a run's links.

    "paper": every link delivers a constant, exactly compensated delay (the paper's links, or
    Remark 1's lossless covering buffers); "mismatch": constant delays compensated with other
    assumed delays (the claims hold for the mismatch closed form); "real": time-varying, lossy
    or late links the theorem does not cover (judged in the report's Real links section).
    """
    ch = scenario.channels
    if ch is None:
        return "paper", ""
    if all(c.constant_equivalent for c in ch.channels):
        if ch.mismatched:
            return "mismatch", "constant delays compensated with assumed ones: judged against the mismatch closed form"
        return "paper", ""
    return "real", ("its links have time-varying delays, losses or late samples, which the theorem does not cover; "
                    "the Real links section judges them (Remark 1)")


def as_delivered(scenario: Scenario, result: SimulationResult) -> tuple[Scenario, str]:
    """The scenario on the links its run delivered, and a note when they differ from the file's.

    A sampled run plays a covering buffer whose virtual delay D is not a whole number of samples
    ceil(D / h) h after sending, while eq. (6)/(23) compensates with D
    (:meth:`~delaycons.simulation.channels.LinkChannels.as_sampled`): the run is then that
    constant delay mismatch, and its claims are judged against the mismatch closed form."""
    from delaycons.simulation.steppers import STEPPERS
    ch = scenario.channels
    if ch is None or not STEPPERS[result.settings.mode].packets:
        return scenario, ""
    delivered = ch.as_sampled(result.settings.step)
    if delivered == ch:
        return scenario, ""
    return scenario.with_channels(delivered), (
        f"buffers whose virtual delay is not a whole number of sample periods ({result.settings.step:g} s) play each "
        "sample at the next sample instant, so this run is judged on those delays compensated with the virtual ones")


def compare_delivered(result: SimulationResult, scenario: Scenario, check: GraphCheck, roots: Mapping | None = None
                      ) -> tuple[Comparison, Scenario, str]:
    """:func:`compare` on the links the run delivered (:func:`as_delivered`), with ``check`` (the
    scenario's) replaced by the delivered network's where they differ; also returns the
    delivered scenario and its note."""
    judged, note = as_delivered(scenario, result)
    if judged is not scenario:
        check = check_network(judged.network, judged.qdot0)
    return compare(result, judged, check, roots), judged, note


def _convergence_claim(statement: str, claim: str, method: str, c: Convergence) -> Claim:
    return Claim(statement, claim, "simulation", method, c.error_end, "<=", c.level, c.verdict,
                 detail=c.reason, decide=c.decide)


def _frequency_data(net, leader: bool) -> FrequencyData:
    """G(jω) of the position system on a log grid with the exact delays (python-control FRD)."""
    omega = np.logspace(-3, 2, 1000)      # fine enough to unwrap the phase of delays up to ~10 s
    frd = frequency_response(net.system("w", leader=leader), omega=omega)
    G = np.asarray(frd.frdata)                      # (n, n, N)
    n = G.shape[0]
    picks = [(0, 0), (n - 1, 0)] if n > 1 else [(0, 0)]
    if net.leader is not None and n > 1:
        picks = [(int(net.leader.to[0]), int(net.leader.to[0])), (n - 1, int(net.leader.to[0]))]
    entries = {f"G_{i + 1}{j + 1}": G[i, j, :].copy() for i, j in dict.fromkeys(picks)}
    sigma = None
    if n <= BODE_SVD_LIMIT:
        sigma = np.linalg.svd(np.transpose(G, (2, 0, 1)), compute_uv=False)[:, 0]
    return FrequencyData(omega=omega, entries=MappingProxyType(entries), sigma_max=sigma)


def symbolic_models(net) -> tuple[dict[str, SymbolicModel], str]:
    """The report's symbolic models of the positions ("w") and the observer ("b"), each formed
    only where it is affordable (:data:`SYMBOLIC_LIMIT` agents, :data:`SYMBOLIC_TERMS_LIMIT` terms
    of det M(p), G(p) up to :data:`SYMBOLIC_G_TERMS_LIMIT`), and a note naming what was not."""
    leader = net.leader is not None
    sym: dict[str, SymbolicModel] = {}
    if net.n > SYMBOLIC_LIMIT:
        return sym, f"Not formed: {net.n} agents, more than the symbolic model's {SYMBOLIC_LIMIT}."
    skipped = []
    for which in ("w", "b"):
        terms = expansion_terms(net, which=which, leader=leader)
        if terms > SYMBOLIC_TERMS_LIMIT:
            skipped.append(f"{'positions' if which == 'w' else 'observer'}: det M(p) would expand into "
                           f"{terms} terms (> {SYMBOLIC_TERMS_LIMIT})")
            continue
        full = terms <= SYMBOLIC_G_TERMS_LIMIT
        model = symbolic_model(net, which=which, leader=leader, max_full_inverse=SYMBOLIC_G_LIMIT if full else 0)
        if not full and net.n <= SYMBOLIC_G_LIMIT:
            model = dataclasses.replace(model, G_note=(
                f"G(p) not formed: det M(p) has {terms} terms in its expansion (> {SYMBOLIC_G_TERMS_LIMIT}); "
                "M(p) and det M(p) are given instead"))
        sym[which] = model
    return sym, (f"Not formed for {'; '.join(skipped)}." if skipped else "")


def verify(scenario: Scenario, *, header: str = "", expectations: Expectations | None = None,
           k: int = 10, progress: bool = False, duration: float | str | None = None,
           robustness_section: bool = True) -> Verification:
    """Run the analysis, the simulation and the Remark 3 run once; judge every claim.

    Parameters
    ----------
    scenario : Scenario
        From :func:`reports.load.load_scenario`.
    header : str
        The file's comment block (:func:`read_header`); "what was reconstructed" is shown when it
        says something was.
    expectations : Expectations, optional
        Decision level and expected values of the time-domain checks (default
        :data:`DEFAULT_EXPECTATIONS`).
    k : int
        Rightmost roots per subsystem.
    progress : bool
        Step lines and tqdm bars on stderr.
    duration : float or "auto", optional
        Overrides the scenario's duration (:func:`resolve_duration`).
    robustness_section : bool
        Also compute the "Delay robustness" section (:mod:`reports.robustness`: the baseline
        laws' margins, a chart and the time-domain cross-check of the second-order margin).

    A run that diverges is not an exception here: its claims FAIL with the divergence message.
    Analysis failures (e.g. ``SpectrumIncompleteError``) propagate: a report is not written
    from a partial analysis.
    """
    ex = DEFAULT_EXPECTATIONS if expectations is None else expectations
    net = scenario.network
    leader = net.leader is not None
    name = scenario.name

    _say(progress, f"{name}: analysis (graph, roots, argument counts, sweeps, exact limit)")
    summary = analyze_network(net, scenario.qdot0, k=k)
    if net.n <= SYMBOLIC_LIMIT:
        _say(progress, f"{name}: symbolic G(p) and det M(p)")
    sym, symbolic_note = symbolic_models(net)

    predicted = summary.check.consensus_velocity
    if name in ex.consensus_velocity:
        expected = np.asarray(ex.consensus_velocity[name], dtype=float)
        expected_what = "expectation override"
    elif predicted is not None:
        expected = np.asarray(predicted, dtype=float)
        expected_what = "q̇_L (Corollary 1)" if leader else VBAR_EQ5
    else:
        expected, expected_what = None, ""
    sweep = _observer_sweep(scenario, np.asarray(predicted, dtype=float)) if predicted is not None else None
    freq = _frequency_data(net, leader) if (summary.check.conditions_hold or leader) and net.n <= 2000 else None

    t_run, why = resolve_duration(scenario, summary, override=duration, relative_level=ex.relative_level)
    ran = dataclasses.replace(scenario, simulation=dataclasses.replace(scenario.simulation, duration=t_run))
    r3_scenario = _remark3_scenario(scenario, t_run)
    runs = []
    link_notes: list[str] = []
    for label, sc_run, linear in (("scenario", ran, not any(MODELS[m.kind].controller == "slotine-li"
                                                             for m in scenario.models)),
                                  ("Remark 3", r3_scenario, True)):
        _say(progress, f"{name}: simulating {t_run:g} s ({sc_run.simulation.mode}, {label}); {why}")
        try:
            result = simulate(sc_run, progress=progress)
        except SimulationDiverged as exc:
            runs.append(Run(label, sc_run, None, None, str(exc), MappingProxyType({}), MappingProxyType({})))
            continue
        # judged on the links as the run delivered them (buffers off the sample grid)
        cmp, judged, judged_note = compare_delivered(result, sc_run, summary.check, summary.roots)
        regime, regime_note = _link_regime(judged)
        if judged_note:
            regime_note = judged_note + (f"; {regime_note}" if regime_note else "")
        conv, errs = {}, {}
        if expected is not None and regime == "paper":
            conv, errs = _judge_run(result, judged, summary, _run_target(expected, cmp, own=expected_what),
                                    linear=linear, relative_level=ex.relative_level)
        elif expected is not None and regime == "mismatch":
            aim = _run_target(expected, cmp, own=expected_what)
            pred, why_not = real_links.mismatch_of(judged, observer_velocity=None if leader else aim)
            if pred is not None:
                conv, errs = _judge_run(result, judged, summary, aim, linear=linear,
                                        relative_level=ex.relative_level,
                                        velocity_target=np.asarray(pred.consensus_velocity, dtype=float),
                                        offsets=pred.offsets)
            else:
                regime, regime_note = "real", f"the mismatch closed form is not available ({why_not})"
        if regime_note and f"{label} run: {regime_note}" not in link_notes:
            link_notes.append(f"{label} run: {regime_note}.")
        runs.append(Run(label, sc_run, result, cmp, "", MappingProxyType(conv), MappingProxyType(errs), regime))

    links_study = None
    if runs[0].result is not None:
        _say(progress, f"{name}: real links (the same draws buffered and unbuffered)")
        links_study = real_links.study(ran, runs[0].result, summary.check, progress=progress)
    checks: list[Claim] = list(summary.claims)
    if expected is not None:
        target = "q̇_L" if leader else "v̄"
        for run in runs:
            own = run.label == "scenario"
            group_v = ("Corollary 1" if leader else "Lemma 2") if own else "Remark 3"
            group_q = ("Corollary 2" if leader else "Theorem 1") if own else "Remark 3"
            who = "the scenario's agents" if own else "double integrators, Remark 3"
            where = f"{run.scenario.simulation.mode} run, {who}, {t_run:g} s"
            position = "q_i - q_L -> 0" if leader else "q_i - q_j -> 0"
            velocity = f"q̇_i -> {target}"
            if run.links == "mismatch":
                position = "q_i - q_L -> delta_i (mismatch)" if leader else "q_i - q_j -> delta_i - delta_j (mismatch)"
                velocity = "q̇_i -> c (mismatch closed form)"
            aimed = _run_target(expected, run.comparison, own=expected_what)
            aimed_what = (run.comparison.velocity_reference if aimed is not expected else expected_what)
            items = (("observer", group_v, f"observer v_i -> {target}",
                      f"{where}: max |v_i - {target}| ({aimed_what} = {_vec(aimed)})"),
                     ("velocity", group_q, velocity, f"{where}: max |q̇_i - target|"),
                     ("position", group_q, position,
                      f"{where}: " + ("max |q_i - q_L|" if leader else "max_k (max_i q_i,k - min_i q_i,k)")))
            if run.result is not None and not run.convergence:
                continue                  # the links are not the theorem's (a note says why)
            for key, statement, claim, method in items:
                if run.result is None:
                    checks.append(Claim(statement, claim, "simulation", method, None, "<=", None, Verdict.FAIL,
                                        detail=f"the run diverged: {run.diverged}"))
                else:
                    checks.append(_convergence_claim(statement, claim, method, run.convergence[key]))

    sim = runs[0].result
    if name in ex.paper_vbar and sim is not None:
        paper = np.asarray(ex.paper_vbar[name], dtype=float)
        half = 0.5 * 10.0 ** (-ex.paper_decimals)
        fmt = f"{{:.{ex.paper_decimals}f}}"
        shown = "[" + ", ".join(fmt.format(x) for x in paper) + "]"
        same = paper.shape == (net.dof,)
        v_mean = sim.v[-1].mean(axis=0)
        v_dev = float(np.abs(sim.v[-1] - paper[None, :]).max()) if same else np.inf
        rounded = "[" + ", ".join(fmt.format(x) for x in v_mean) + "]"
        observer = runs[0].convergence.get("observer")
        verdict = judge(v_dev, "<=", half)
        decide = ""
        if verdict is Verdict.FAIL and observer is not None and observer.verdict is Verdict.INCONCLUSIVE:
            verdict, decide = Verdict.INCONCLUSIVE, observer.decide
        checks.append(Claim("Paper", f"simulated v̄ = {shown} (Section V)", "simulation",
                            f"observer v_i({t_run:g} s), printed to {ex.paper_decimals} decimals", v_dev, "<=", half,
                            verdict, detail=f"v̄ = {rounded}; max |v_i - paper| = {v_dev:.1e} "
                                            "(half a unit of the last printed decimal allowed)", decide=decide))
        if predicted is not None and not leader:
            f_dev = float(np.abs(np.asarray(predicted) - paper).max()) if same else np.inf
            checks.append(Claim.judged("Paper", f"eq. (5) gives the printed v̄ = {shown}", "graph",
                                       "eq. (5) with gamma of L_b (analysis.graph)", f_dev, "<=", half,
                                       detail=f"v̄ = {_vec(predicted)}; difference {f_dev:.1e}"))

    notes = [
        "Eq. (5) is evaluated with gamma of L_b (the observer's Laplacian): the observer conserves "
        "sum_i gamma_b,i v_i + sum_ij gamma_b,i b_ij int_{t-T_ij}^t v_j, so its limit needs the left null "
        "vector of L_b. The paper's text names gamma of L_w; the two differ when W and B are not "
        "proportional. sigma_S (Theorem 1's proof) uses gamma of L_w and w_ij; sigma_v uses gamma of L_b and b_ij.",
        "Decay rates are positive: an error decaying like e^{-r t} has rate r (1/s). The predicted rate of a "
        "linear loop is the slowest of its modes: minus the spectral abscissa of the W and B systems and, with "
        "Remark 3's controller, the sliding loop s' = -k s (rate k). With the adaptive controller the tail of "
        "q̇_i - v̄ is governed also by the adaptation transient of the parameter estimates (eq. 11), which is "
        "not a linear mode and is not predicted.",
        "Verdicts of the simulated claims: PASS when the error has fallen below its decision level "
        f"(max(10 x the run's numerical floor, {ex.relative_level:g} x its initial size)); FAIL only when the run "
        "contradicts the claim (it diverged, the error grew, the signals settled away from the prediction, or "
        "a linear loop decayed slower than its predicted rate allows); INCONCLUSIVE when the error still "
        "decays but has not reached the level, with the duration that would decide.",
        f"Simulated duration: {t_run:g} s ({why}).",
        "Remark 3's run keeps the network and the initial state, replaces every agent by a double "
        "integrator with Remark 3's controller (gain k = "
        f"{scenario.controller.k:g}) and integrates the delay equation in continuous mode (RK4, "
        f"step {scenario.simulation.sample_period:g} s).",
    ]
    notes.extend(link_notes)
    notes.extend(summary.notes)
    if links_study is not None:
        checks.extend(links_study.claims)
    robust = None
    if robustness_section and summary.check.conditions_hold:
        _say(progress, f"{name}: delay robustness (margins of the paper's scheme and the baseline laws)")
        robust = robustness_mod.robustness(scenario)
        checks.extend(robust.claims)
        notes.extend(robust.notes)
    return Verification(scenario=scenario, header=header, analysis=summary, symbolic=MappingProxyType(sym),
                        observer_sweep=sweep, frequency=freq, duration=t_run, duration_reason=why,
                        runs=tuple(runs), predicted_velocity=expected, expectations=ex, checks=tuple(checks),
                        notes=tuple(notes), real_links=links_study, robustness=robust,
                        symbolic_note=symbolic_note)
