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
from delaycons.analysis.summary import AnalysisSummary, Claim, analyze_network
from delaycons.analysis.symbolic import SymbolicModel, symbolic_model
from delaycons.simulation import AgentModel, Scenario, SimulationResult, SimulationSettings, simulate

__all__ = ["Check", "Expectations", "DEFAULT_EXPECTATIONS", "ObserverSweep", "Verification",
           "read_header", "verify"]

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
        The scenario as given (``decay_rate_predicted`` filled from the analysis).
    remark3 : SimulationResult
        The same network and initial state with double integrators (Remark 3's controller,
        gain ``controller.k``), continuous mode, the scenario's step and duration.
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
        models=tuple(AgentModel("double_integrator") for _ in range(n)),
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
    sim = dataclasses.replace(sim, decay_rate_predicted=summary.decay_rate_predicted)
    _say(progress, f"{name}: Remark 3 run (double integrators, continuous mode)")
    r3 = simulate(_remark3_scenario(scenario), progress=progress)
    r3 = dataclasses.replace(r3, decay_rate_predicted=summary.decay_rate_predicted)

    checks: list[Check] = []
    for c in summary.claims:
        checks.append(Check(c.statement, c.claim, c.path, c.method, c.detail, c.requirement, bool(c.passed)))

    t_end = float(sim.t[-1])
    if expected is not None:
        vel_tol, pos_tol, obs_tol = ex.velocity_tolerance, ex.position_tolerance, ex.observer_tolerance
        for run, group_v, group_q, label in ((sim, "Corollary 1" if leader else "Lemma 2",
                                               "Corollary 2" if leader else "Theorem 1", "the scenario's agents"),
                                              (r3, "Remark 3", "Remark 3", "double integrators, Remark 3")):
            v_err = float(np.abs(run.v[-1] - expected[None, :]).max())
            qd_err = float(np.abs(run.final_velocity - expected[None, :]).max())
            where = f"{run.mode} run, {label}, t_end = {float(run.t[-1]):g} s"
            target = "q̇_L" if leader else "v̄"
            checks.append(Check(group_v, f"observer v_i -> {target}", "simulation", where,
                                f"max |v_i(t_end) - {target}| = {v_err:.2e} ({expected_what} {_vec(expected)})",
                                f"<= {obs_tol:g}", v_err <= obs_tol))
            checks.append(Check(group_q, f"q̇_i -> {target}", "simulation", where,
                                f"max |q̇_i(t_end) - {target}| = {qd_err:.2e}", f"<= {vel_tol:g}", qd_err <= vel_tol))
            if leader:
                q_err = run.leader_tracking_error
                checks.append(Check(group_q, "q_i - q_L -> 0", "simulation", where,
                                    f"max |q_i(t_end) - q_L(t_end)| = {q_err:.2e}", f"<= {pos_tol:g}",
                                    q_err <= pos_tol))
            else:
                spread = run.position_spread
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
        "The predicted decay rate is the larger spectral abscissa of the two linear subsystems (eq. 15 "
        "and eq. 4). With the adaptive controller the tail of q̇_i - v̄ is governed also by the adaptation "
        "transient of the parameter estimates (eq. 11), which is not a linear mode, so the simulated rate "
        "need not match it; for double integrators (Remark 3) the loop is linear.",
        "Remark 3's run keeps the network and the initial state, replaces every agent by a double "
        "integrator with Remark 3's controller (gain k = "
        f"{scenario.controller.k:g}) and integrates the delay equation in continuous mode (RK4, "
        f"step {scenario.simulation.sample_period:g} s).",
    ]
    notes.extend(summary.notes)
    return Verification(scenario=scenario, header=header, analysis=summary, symbolic=MappingProxyType(sym),
                        observer_sweep=sweep, simulation=sim, remark3=r3,
                        predicted_velocity=expected, expectations=ex, checks=tuple(checks), notes=tuple(notes))
