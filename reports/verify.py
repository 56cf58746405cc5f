"""One scenario's verification: every claim of the paper checked by the symbolic, frequency-domain
and time-domain paths, computed once into a frozen :class:`Verification` that figures and
renderers only read.

The checks, grouped by the paper's statement they test:

- **Lemma 1** (graph conditions of L_w and L_b) and, with a leader, the spanning tree of G*
  rooted at vertex 0 (Corollaries 1-2).
- **Lemma 2** (the observer, eq. 4): the B subsystem's certificate, zero root, argument count,
  rightmost roots and limit; v̄ of eq. (5) by the final value theorem; the simulated observer
  state v_i(t_end) against v̄.
- **Theorem 1** (eq. 15): the same analysis for W; the simulated q̇_i(t_end) against v̄ and
  q_i - q_j at t_end.
- **Remark 3**: the same network with double integrators and Remark 3's controller, run in
  continuous mode (RK4 on the delay equation), against the same v̄ (or q̇_L).
- **Corollaries 1 and 2** (leader): grounded analysis, v_i -> q̇_L, q_i - q_L -> 0, q̇_i -> q̇_L.
- **Paper**: a scenario named in :attr:`Expectations.paper_vbar` (the built-in
  ``paper-leaderless``) is also checked against the paper's printed v̄ = [0.4286, -0.2857].

Wrong expectations can be injected for testing through :class:`Expectations`, e.g.
``Expectations(paper_vbar={"small": (9.0, 9.0)})`` turns the paper-v̄ check of a scenario named
``small`` to FAIL.
"""
from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType

import numpy as np

from delaycons.analysis.frequency import frequency_response
from delaycons.analysis.graph import GraphCheck
from delaycons.analysis.summary import AnalysisSummary, Claim, analyze_network
from delaycons.analysis.symbolic import SymbolicModel, symbolic_model
from delaycons.simulation import (MODELS, DoubleIntegrator, Scenario, SimulationResult, SimulationSettings,
                                  simulate)

__all__ = ["Check", "Comparison", "Expectations", "DEFAULT_EXPECTATIONS", "ObserverSweep", "Verification",
           "compare", "consensus_error", "fit_decay_rate", "predicted_velocity", "read_header", "verify"]

#: Agents up to this many get the symbolic G(p) (above: only M(p) and det M(p) in LaTeX).
SYMBOLIC_G_LIMIT = 6
#: Agents up to this many get any symbolic model at all.
SYMBOLIC_LIMIT = 12


@dataclass(frozen=True)
class Expectations:
    """What the time-domain checks expect; the defaults are issue 4's targets and the paper.

    Attributes
    ----------
    velocity_tolerance : float
        max_i,k |q̇_i,k(t_end) - v̄_k| allowed (issue 4's target, 1e-3).
    position_tolerance : float
        max_k (max_i q_i,k - min_i q_i,k) at t_end allowed, or max |q_i - q_L| with a leader
        (issue 4's target, 1e-2).
    observer_tolerance : float
        max |v_i(t_end) - v̄| allowed (1e-5: the observer is linear and its slowest mode, the
        B subsystem's spectral abscissa, has decayed far below this in the paper's 40 s run).
    paper_vbar : mapping scenario name -> (m,) tuple
        The paper's printed v̄ for the scenarios it applies to (Section V: [0.4286, -0.2857]).
    paper_decimals : int
        The decimals the paper prints: the printed v̄ is matched within half a unit of the last.
    consensus_velocity : mapping scenario name -> (m,) tuple
        Overrides the predicted consensus velocity (eq. 5, or q̇_L) in the simulated checks of
        that scenario; empty by default (use the prediction). For injecting a wrong value.
    """

    velocity_tolerance: float = 1e-3
    position_tolerance: float = 1e-2
    observer_tolerance: float = 1e-5
    paper_vbar: Mapping[str, tuple[float, ...]] = field(
        default_factory=lambda: MappingProxyType({"paper-leaderless": (0.4286, -0.2857)}))
    paper_decimals: int = 4
    consensus_velocity: Mapping[str, tuple[float, ...]] = field(default_factory=lambda: MappingProxyType({}))


DEFAULT_EXPECTATIONS = Expectations()


@dataclass(frozen=True)
class Check:
    """One row of the checks table.

    ``group`` is the paper's statement ("Lemma 1", "Lemma 2", "Theorem 1", "Remark 3",
    "Corollary 1", "Corollary 2", "Paper"), ``path`` the independent path that produced it
    ("graph", "spectrum", "frequency", "symbolic", "simulation").
    """

    group: str
    claim: str
    path: str
    method: str
    measured: str
    tolerance: str
    passed: bool

    def as_dict(self) -> dict:
        return dataclasses.asdict(self)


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
class Verification:
    """Everything the report shows about one scenario, computed once.

    Attributes
    ----------
    scenario : Scenario
    header : str
        The comment block at the top of the scenario file (what was reconstructed).
    analysis : AnalysisSummary
        analysis.summary.analyze_network on the network (grounded with a leader).
    symbolic : dict "w"/"b" -> SymbolicModel, or empty above :data:`SYMBOLIC_LIMIT` agents.
    observer_sweep : ObserverSweep or None (None without a predicted velocity).
    simulation : SimulationResult
        The scenario as given.
    remark3 : SimulationResult
        The same network and initial state with double integrators (Remark 3's controller,
        gain ``controller.k``), continuous mode, the scenario's step and duration.
    simulation_comparison, remark3_comparison : Comparison
        Each run against the predictions (:func:`compare`).
    predicted_velocity : (m,) array or None
        The consensus velocity the simulated checks compare with (eq. 5 with gamma_b, q̇_L with
        a leader, or the expectation's override).
    expectations : Expectations
    checks : tuple of Check
    notes : tuple of str
        Ambiguities and caveats the report states.
    """

    scenario: Scenario
    header: str
    analysis: AnalysisSummary
    symbolic: Mapping[str, SymbolicModel]
    observer_sweep: ObserverSweep | None
    simulation: SimulationResult
    remark3: SimulationResult
    simulation_comparison: Comparison
    remark3_comparison: Comparison
    predicted_velocity: np.ndarray | None
    expectations: Expectations
    checks: tuple[Check, ...]
    notes: tuple[str, ...]

    @property
    def name(self) -> str:
        return self.scenario.name

    @property
    def leader(self) -> bool:
        return self.scenario.network.leader is not None

    @property
    def passed(self) -> bool:
        return all(c.passed for c in self.checks)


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
    (alpha, (t_start, t_stop), floor) : alpha in 1/s (negative when converging, the sign
    convention of a spectral abscissa); (None, None, floor) with fewer than MIN_FIT_POINTS points.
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


def predicted_velocity(scenario: Scenario, check: GraphCheck) -> tuple[np.ndarray | None, str]:
    """The consensus velocity the run should reach, and what it is.

    Eq. (5) with gamma of L_b (``check.vbar``); with ``history="constant"`` the observer's
    conserved quantity sum_i gamma_i v_i + sum_ij gamma_i b_ij int_{t-T_ij}^t v_j starts with the
    history's integral T_ij v_j(0), so v̄ = sigma_v (sum_i gamma_i q̇_i(0) + sum_ij gamma_i b_ij
    T_ij q̇_j(0)); the leader's velocity with a leader (Corollary 1); None without a spanning tree.
    """
    net = scenario.network
    if net.leader is not None:
        ok = check.leader is not None and check.leader.spanning_tree
        return (np.asarray(net.leader.velocity, dtype=float) if ok else None), "leader velocity (Corollary 1)"
    if check.gamma_b is None:
        return None, "none (no spanning tree)"
    qd0 = np.asarray(scenario.qdot0, dtype=float)
    if scenario.simulation.history == "zero":
        return np.asarray(check.vbar, dtype=float), "eq. (5), gamma of L_b (zero history)"
    g = check.gamma_b
    start = g @ qd0 + np.sum((g[net.to] * net.b * net.delay)[:, None] * qd0[net.frm], axis=0)
    return check.sigma_v * start, "eq. (5) conserved quantity with constant history"


@dataclass(frozen=True)
class Comparison:
    """One simulation against the predictions for its scenario: where the two paths meet.

    Attributes
    ----------
    final_velocity : (n, m) q̇_i(t_end).
    vbar_predicted : (m,) or None
        :func:`predicted_velocity`.
    velocity_reference : str
        What ``vbar_predicted`` is.
    velocity_error, observer_error : float or None
        max_i,k |q̇_i,k(t_end) - v̄_k| and max_i,k |v_i,k(t_end) - v̄_k|.
    position_spread : float
        max_k (max_i q_i,k - min_i q_i,k) at t_end.
    leader_tracking_error : float or None
        max_i,k |q_i,k(t_end) - q_L,k(t_end)| with a leader.
    decay_rate_simulated : float or None
        :func:`fit_decay_rate` of e(t) = max_i,k |q̇_i,k(t) - v̄_k| (1/s, negative when converging).
    decay_fit_window : (t_start, t_stop) or None
    decay_floor : float
        The run's floor the fit stayed clearly above.
    decay_rate_predicted : float or None
        The slowest simulated linear mode: the larger spectral abscissa of the W and B systems
        and, with Remark 3's controller, the sliding loop ṡ = -k s (rate -k); None without roots.
    decay_modes : dict
        Each of those rates by name.
    decay_note : str
        What the prediction leaves out (the adaptation transient of eq. (11) with arms).
    """

    final_velocity: np.ndarray
    vbar_predicted: np.ndarray | None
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
                "velocity_reference": self.velocity_reference,
                "velocity_error": self.velocity_error, "observer_error": self.observer_error,
                "position_spread": self.position_spread, "leader_tracking_error": self.leader_tracking_error,
                "decay_rate_simulated": self.decay_rate_simulated,
                "decay_fit_window": None if self.decay_fit_window is None else list(self.decay_fit_window),
                "decay_floor": self.decay_floor,
                "decay_rate_predicted": self.decay_rate_predicted, "decay_modes": dict(self.decay_modes),
                "decay_note": self.decay_note}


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
    vbar, reference = predicted_velocity(scenario, check)
    qd, t = result.qdot, result.t
    final = np.array(result.final_velocity)
    vel_err = obs_err = None
    rate, window, floor = None, None, float("nan")
    if vbar is not None:
        vel_err = float(np.abs(final - vbar[None, :]).max())
        obs_err = float(np.abs(result.v[-1] - vbar[None, :]).max())
        floor = FLOOR_EPS_MULTIPLE * np.finfo(float).eps * max(1.0, float(np.abs(qd).max()))
        rate, window, floor = fit_decay_rate(t, consensus_error(qd, vbar), floor)
    spread = float((result.q[-1].max(axis=0) - result.q[-1].min(axis=0)).max())
    lead_err = None
    if result.leader_q is not None:
        lead_err = float(np.abs(result.q[-1] - result.leader_q[-1][None, :]).max())
    controllers = {MODELS[m.kind].controller for m in scenario.models}
    modes: dict[str, float] = {}
    if roots is not None:
        for which, label in (("w", "spectral abscissa, positions (W)"), ("b", "spectral abscissa, observer (B)")):
            r = roots.get(which)
            if r is not None and np.isfinite(r.spectral_abscissa):
                modes[label] = float(r.spectral_abscissa)
        if modes and "remark3" in controllers:
            modes["sliding loop of Remark 3, s' = -k s"] = -float(scenario.controller.k)
    predicted = max(modes.values()) if modes else None
    note = ""
    if "slotine-li" in controllers:
        note = ("the adaptation transient of the parameter estimates (eq. 11) is not a linear mode and is not "
                "predicted; the simulated rate of an adaptive run can differ from the linear modes")
    return Comparison(final_velocity=final, vbar_predicted=vbar, velocity_reference=reference,
                      velocity_error=vel_err, observer_error=obs_err, position_spread=spread,
                      leader_tracking_error=lead_err, decay_rate_simulated=rate, decay_fit_window=window,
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


def _remark3_scenario(scenario: Scenario) -> Scenario:
    n = scenario.network.n
    sim = scenario.simulation
    return dataclasses.replace(
        scenario, name=scenario.name + " (Remark 3)",
        models=tuple(DoubleIntegrator() for _ in range(n)),
        simulation=SimulationSettings(duration=sim.duration, sample_period=sim.sample_period,
                                      mode="continuous", history=sim.history))


def _say(progress: bool, text: str) -> None:
    if progress:
        print(f"[delaycons report] {text}", file=sys.stderr, flush=True)


def verify(scenario: Scenario, *, header: str = "", expectations: Expectations | None = None,
           k: int = 10, progress: bool = False) -> Verification:
    """Run the analysis, the simulation and the Remark 3 run once; build the checks table.

    Parameters
    ----------
    scenario : Scenario
        From :func:`reports.load.load_scenario`.
    header : str
        The file's comment block (:func:`read_header`), shown as "what was reconstructed".
    expectations : Expectations, optional
        Tolerances and expected values of the time-domain checks (default
        :data:`DEFAULT_EXPECTATIONS`).
    k : int
        Rightmost roots per subsystem.
    progress : bool
        Step lines and tqdm bars on stderr.

    Raises
    ------
    Whatever the analysis or the simulation raises (e.g. ``SimulationDiverged``,
    ``SpectrumIncompleteError``): a report is not written from a partial computation.
    """
    ex = DEFAULT_EXPECTATIONS if expectations is None else expectations
    net = scenario.network
    leader = net.leader is not None
    name = scenario.name

    _say(progress, f"{name}: analysis (graph, roots, argument counts, sweeps, exact limit)")
    summary = analyze_network(net, scenario.qdot0, k=k)
    sym: dict[str, SymbolicModel] = {}
    if net.n <= SYMBOLIC_LIMIT:
        _say(progress, f"{name}: symbolic G(p) and det M(p)")
        for which in ("w", "b"):
            sym[which] = symbolic_model(net, which=which, leader=leader, max_full_inverse=SYMBOLIC_G_LIMIT)

    predicted = summary.check.predicted_velocity
    if name in ex.consensus_velocity:
        expected = np.asarray(ex.consensus_velocity[name], dtype=float)
        expected_what = "expectation override"
    elif predicted is not None:
        expected = np.asarray(predicted, dtype=float)
        expected_what = "q̇_L (Corollary 1)" if leader else "v̄ of eq. (5), gamma of L_b"
    else:
        expected, expected_what = None, ""
    sweep = _observer_sweep(scenario, np.asarray(predicted, dtype=float)) if predicted is not None else None

    _say(progress, f"{name}: simulating {scenario.simulation.duration:g} s ({scenario.simulation.mode})")
    sim = simulate(scenario, progress=progress)
    _say(progress, f"{name}: Remark 3 run (double integrators, continuous mode)")
    r3_scenario = _remark3_scenario(scenario)
    r3 = simulate(r3_scenario, progress=progress)
    sim_cmp = compare(sim, scenario, summary.check, summary.roots)
    r3_cmp = compare(r3, r3_scenario, summary.check, summary.roots)

    checks: list[Check] = []
    for c in summary.claims:
        checks.append(Check(c.statement, c.claim, c.path, c.method, c.detail, c.requirement, bool(c.passed)))

    t_end = float(sim.t[-1])
    if expected is not None:
        vel_tol, pos_tol, obs_tol = ex.velocity_tolerance, ex.position_tolerance, ex.observer_tolerance
        for run, cmp, group_v, group_q, label in (
                (sim, sim_cmp, "Corollary 1" if leader else "Lemma 2", "Corollary 2" if leader else "Theorem 1",
                 "the scenario's agents"),
                (r3, r3_cmp, "Remark 3", "Remark 3", "double integrators, Remark 3")):
            v_err = float(np.abs(run.v[-1] - expected[None, :]).max())
            qd_err = float(np.abs(run.final_velocity - expected[None, :]).max())
            where = f"{run.settings.mode} run, {label}, t_end = {float(run.t[-1]):g} s"
            target = "q̇_L" if leader else "v̄"
            checks.append(Check(group_v, f"observer v_i -> {target}", "simulation", where,
                                f"max |v_i(t_end) - {target}| = {v_err:.2e} ({expected_what} {_vec(expected)})",
                                f"<= {obs_tol:g}", v_err <= obs_tol))
            checks.append(Check(group_q, f"q̇_i -> {target}", "simulation", where,
                                f"max |q̇_i(t_end) - {target}| = {qd_err:.2e}", f"<= {vel_tol:g}", qd_err <= vel_tol))
            if leader:
                q_err = cmp.leader_tracking_error
                checks.append(Check(group_q, "q_i - q_L -> 0", "simulation", where,
                                    f"max |q_i(t_end) - q_L(t_end)| = {q_err:.2e}", f"<= {pos_tol:g}",
                                    q_err <= pos_tol))
            else:
                spread = cmp.position_spread
                checks.append(Check(group_q, "q_i - q_j -> 0", "simulation", where,
                                    f"max_k (max_i q_i,k - min_i q_i,k) = {spread:.2e}", f"<= {pos_tol:g}",
                                    spread <= pos_tol))

    if name in ex.paper_vbar:
        paper = np.asarray(ex.paper_vbar[name], dtype=float)
        half = 0.5 * 10.0 ** (-ex.paper_decimals)
        fmt = f"{{:.{ex.paper_decimals}f}}"
        shown = "[" + ", ".join(fmt.format(x) for x in paper) + "]"
        v_mean = sim.v[-1].mean(axis=0)
        v_dev = float(np.abs(sim.v[-1] - paper[None, :]).max()) if paper.shape == v_mean.shape else np.inf
        qd_dev = float(np.abs(sim.final_velocity - paper[None, :]).max()) if paper.shape == v_mean.shape else np.inf
        rounded = "[" + ", ".join(fmt.format(x) for x in v_mean) + "]"
        checks.append(Check("Paper", f"simulated v̄ = {shown} (Section V)", "simulation",
                            f"observer v_i(t_end) and q̇_i(t_end), t_end = {t_end:g} s, "
                            f"printed to {ex.paper_decimals} decimals",
                            f"v̄ = {rounded}; max |v_i - paper| = {v_dev:.1e}, max |q̇_i - paper| = {qd_dev:.1e}",
                            f"v: <= {half:g} (half a unit of the last printed decimal); "
                            f"q̇: <= {half:g} + {ex.velocity_tolerance:g}",
                            bool(v_dev <= half and qd_dev <= half + ex.velocity_tolerance)))
        if predicted is not None and not leader:
            f_dev = float(np.abs(np.asarray(predicted) - paper).max()) if paper.shape == v_mean.shape else np.inf
            checks.append(Check("Paper", f"eq. (5) gives the printed v̄ = {shown}", "graph",
                                "eq. (5) with gamma of L_b (analysis.graph)",
                                f"v̄ = {_vec(predicted)}; difference {f_dev:.1e}", f"<= {half:g}", f_dev <= half))

    notes = [
        "Eq. (5) is evaluated with gamma of L_b (the observer's Laplacian): the observer conserves "
        "sum_i gamma_b,i v_i + sum_ij gamma_b,i b_ij int_{t-T_ij}^t v_j, so its limit needs the left null "
        "vector of L_b. The paper's text names gamma of L_w; the two differ when W and B are not "
        "proportional. sigma_S (Theorem 1's proof) uses gamma of L_w and w_ij; sigma_v uses gamma of L_b and b_ij.",
        "The predicted decay rate is the slowest linear mode of the simulated loop: the larger spectral "
        "abscissa of the two linear subsystems (eq. 15 and eq. 4) and, with Remark 3's controller, the "
        "sliding loop s' = -k s (rate -k). With the adaptive controller the tail of q̇_i - v̄ is governed also "
        "by the adaptation transient of the parameter estimates (eq. 11), which is not a linear mode and is "
        "not predicted, so the simulated rate need not match; for double integrators (Remark 3) the loop is "
        "linear.",
        "Remark 3's run keeps the network and the initial state, replaces every agent by a double "
        "integrator with Remark 3's controller (gain k = "
        f"{scenario.controller.k:g}) and integrates the delay equation in continuous mode (RK4, "
        f"step {scenario.simulation.sample_period:g} s).",
    ]
    notes.extend(summary.notes)
    return Verification(scenario=scenario, header=header, analysis=summary, symbolic=MappingProxyType(sym),
                        observer_sweep=sweep, simulation=sim, remark3=r3, simulation_comparison=sim_cmp,
                        remark3_comparison=r3_cmp,
                        predicted_velocity=expected, expectations=ex, checks=tuple(checks), notes=tuple(notes))
