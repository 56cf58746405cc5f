"""The report's section "Delay robustness": the paper's scheme against the classical delayed laws
on the scenario's own graph.

For the scenario's network (double integrators, the file's weights a_ij = w_ij) it computes the
delay-scale margin of the paper's scheme (delay-independent, with the Gershgorin proof of its
blocks), of the first-order law and of the second-order law (beta = :data:`BETA`, or the file's),
a stability chart of the second-order law over delay scale x beta, and the time-domain cross-check
of the second-order margin: double integrators under that law just below and just above s*, which
must reach consensus and lose it. Everything is computed here, once; the renderer only reads it.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from delaycons.analysis.charts import Axis, StabilityChart, stability_chart
from delaycons.analysis.claims import Claim, Verdict
from delaycons.analysis.margins import (DelayMargin, MarginError, ScaleRangeTooLarge, delay_margin,
                                       imaginary_axis_crossings)
from delaycons.analysis.protocols import closed_loop, make_protocol
from delaycons.analysis.spectrum import rightmost_roots
from delaycons.simulation import (DoubleIntegrator, Scenario, SimulationDiverged, SimulationSettings,
                                  protocol_class, simulate)

from .judge import judge_convergence, numerical_floor

__all__ = ["BETA", "CAPTIONS", "CROSS_CHECK", "Robustness", "cross_check_figure", "draw_figures", "margin_rows",
           "robustness"]

#: figure name -> caption
CAPTIONS = {
    "robustness-chart": "Stability chart of the second-order law over delay scale x beta: colour the spectral "
                        "abscissa without the structural zeros, the boundary, the margin curve and the file's "
                        "point; the paper's scheme keeps consensus everywhere on it.",
    "robustness-crosscheck": "The second-order law in time either side of its margin: consensus just below, "
                             "growth just above.",
}

#: The second-order law's velocity gain when the scenario does not choose one.
BETA = 1.0
#: The cross-check runs at s* (1 - CROSS_CHECK) and s* (1 + CROSS_CHECK).
CROSS_CHECK = 0.1
#: Chart grid: delay scale 0..3 by 21, beta 0.1..5 by 11 (a quick chart; `delaycons chart` draws finer).
#: Graphs with repeated roots (the paper's) are charted point by point by rightmost_roots, about
#: 0.4 s a point here, so the grid stays coarse.
CHART_X, CHART_Y = "delay-scale:0:3:21", "beta:0.1:5:11"
#: Agents up to this many get the chart and the cross-check (the margins are cheap at any size).
CHART_LIMIT = 60
#: The chart is drawn only while its end lines (beta 0.1 and 5) have at most this many imaginary-axis
#: crossings up to its largest scale: it carries each crossing root back along its line, which
#: long delays make slow (a 4-agent digraph on delays 0.2-20 s has 23 and 134 there, and its chart
#: ran for over five minutes; a 10-agent one on 0.02-2 s has 7 and 24, and its whole report takes 35 s).
CHART_CROSSINGS_LIMIT = 40


def _chart_crossings(net, leader: bool, protocol_at) -> int:
    """The most imaginary-axis crossings of the chart's end lines (what its cost grows with)."""
    x, y = Axis.parse(CHART_X), Axis.parse(CHART_Y)
    most = 0
    for beta in (y.lo, y.hi):
        loop = closed_loop(net, protocol_at(float(beta)), leader=leader)
        search = imaginary_axis_crossings(loop.system, max_scale=float(x.hi),
                                          zero_multiplicity=loop.structural_zeros)
        most = max(most, len(search.crossings))
    return most


@dataclass(frozen=True)
class CrossCheck:
    """One run of the second-order law at scale ``scale`` (s): its velocity disagreement over time
    (with a leader: every agent's velocity error from the leader's)."""

    scale: float
    rate: float                 # spectral abscissa of the closed loop at that scale
    t: np.ndarray | None
    spread: np.ndarray | None
    diverged: str
    leader: bool = False
    perturbed: bool = False     # started from the file's state moved off consensus (see _start)

    @property
    def quantity(self) -> str:
        return "velocity error from the leader" if self.leader else "velocity disagreement"

    @property
    def formula(self) -> str:
        return "max_i,k |q̇_i,k − q̇_L,k|" if self.leader else "max_k (max_i q̇_i,k − min_i q̇_i,k)"


@dataclass(frozen=True)
class Robustness:
    """The section's content for one scenario.

    margins : mapping kind -> DelayMargin or a failure message; chart : StabilityChart or None;
    cross_checks : tuple of CrossCheck; claims : tuple of Claim; notes : tuple of str; beta : float.
    """

    margins: dict
    chart: StabilityChart | None
    cross_checks: tuple[CrossCheck, ...]
    claims: tuple[Claim, ...]
    notes: tuple[str, ...]
    beta: float


#: Seed of the offset that moves a start at consensus off it (see :func:`_start`).
PERTURBATION_SEED = 0
PERTURBED = ("from the file's initial positions moved by a fixed random offset in [-1, 1]: the file starts at "
             "consensus, which no linear law leaves")


def _start(scenario: Scenario, leader: bool) -> tuple[np.ndarray, np.ndarray, bool]:
    """Initial (q, q̇) of the cross-check runs, and whether they were moved.

    The runs test the second-order law, not the file's initial state: a state at consensus (all
    agents at one position and velocity, with a leader the leader's) is an equilibrium of the
    linear loop either side of the margin, and "no consensus just above it" could never show (a
    spread of 0 grew 0-fold, a FAIL). Such a start is moved by a fixed random offset.
    """
    q0, qd0 = np.asarray(scenario.q0, dtype=float), np.asarray(scenario.qdot0, dtype=float)
    lead = scenario.network.leader
    if leader and lead is not None:
        at_rest = np.all(q0 == lead.position[None, :]) and np.all(qd0 == lead.velocity[None, :])
    else:
        at_rest = np.all(q0 == q0[:1]) and np.all(qd0 == qd0[:1])
    if not at_rest:
        return q0, qd0, False
    offset = np.random.default_rng(PERTURBATION_SEED).uniform(-1.0, 1.0, size=q0.shape)
    return q0 + offset, qd0, True


def _cross_check(scenario: Scenario, beta: float, scale: float, leader: bool) -> CrossCheck:
    protocol = make_protocol("second-order", beta=beta)
    net = scenario.network.scaled(delay_scale=scale)
    rate = float(rightmost_roots(closed_loop(net, protocol, leader=leader).system, k=4).spectral_abscissa)
    step = min(0.01, net.shortest_delay)          # continuous mode: at most the shortest delay, the leader's too
    duration = float(np.clip(12.0 / max(abs(rate), 1e-3), 20.0, 600.0))
    n = net.n
    q0, qdot0, perturbed = _start(scenario, leader)
    sc = Scenario(network=net, models=(DoubleIntegrator(),) * n, q0=q0, qdot0=qdot0,
                  simulation=SimulationSettings(duration=duration, sample_period=step, mode="continuous"),
                  name=f"{scenario.name} (second-order, s = {scale:.4g})")
    try:
        run = simulate(sc, protocol=protocol_class("second-order", beta=beta))
    except SimulationDiverged as exc:
        return CrossCheck(scale, rate, None, None, str(exc), leader, perturbed)
    if leader:
        # grounded: every agent's velocity error from the leader's
        spread = np.abs(run.qdot - net.leader.velocity[None, None, :]).max(axis=(1, 2))
    else:
        spread = (run.qdot.max(axis=1) - run.qdot.min(axis=1)).max(axis=1)
    return CrossCheck(scale, rate, run.t, spread, "", leader, perturbed)


def _judge(c: CrossCheck, below: bool) -> Claim:
    where = f"double integrators under the second-order law, every delay x {c.scale:.4g}"
    if below:
        claim = f"consensus just below the second-order margin (s = {c.scale:.4g})"
        if c.spread is None:
            return Claim("Baselines", claim, "simulation", where, None, "<=", None, Verdict.FAIL,
                         detail=f"the run diverged: {c.diverged}")
        steps = int(round(float(c.t[-1]) / 0.01))
        floor = numerical_floor(1.0, steps, mode="continuous", step=0.01, fastest=None, initial=float(c.spread[0]))
        conv = judge_convergence(c.t, c.spread, floor=floor, rate=-c.rate if c.rate < 0 else None)
        return Claim("Baselines", claim, "simulation", where, conv.error_end, "<=", conv.level, conv.verdict,
                     detail=f"{c.quantity}: {conv.reason}" + (" " + PERTURBED if c.perturbed else ""),
                     decide=conv.decide)
    claim = f"no consensus just above the second-order margin (s = {c.scale:.4g})"
    if c.spread is None:
        return Claim("Baselines", claim, "simulation", where, math.inf, ">", 10.0, Verdict.PASS,
                     detail=f"the run diverged: {c.diverged}")
    # growth from the largest spread of the run's first tenth, as judge_convergence's e0: equal
    # initial velocities make spread[0] = 0, and growth from it passed whatever followed
    early = c.t <= max(0.1 * float(c.t[-1]), float(c.t[1]))
    start = float(np.max(c.spread[early]))
    start_text = " " + PERTURBED if c.perturbed else ""
    if start == 0.0:
        return Claim("Baselines", claim, "simulation", where, None, ">", 10.0, Verdict.INCONCLUSIVE,
                     detail=f"the {c.quantity} stayed 0 over the run's first tenth{start_text}",
                     decide="start the file off consensus")
    growth = float(c.spread[-1] / start)
    t_end = float(c.t[-1])
    # a spread that shrank contradicts the margin only where the predicted rate would have grown
    # the unstable mode tenfold over the run; slower (5e-4 /s over 600 s: 1.36-fold) the decaying
    # modes' transient can still hide it, and only a longer run tells
    slow = 0.0 < c.rate * t_end < math.log(10.0)
    verdict = Verdict.PASS if growth > 10.0 else (Verdict.FAIL if growth < 1.0 and not slow else Verdict.INCONCLUSIVE)
    decide = ""
    if verdict is Verdict.INCONCLUSIVE:
        decide = (f"run about {1.2 * math.log(10.0) / c.rate:.3g} s (tenfold at the predicted rate)" if slow
                  else f"run longer than {t_end:g} s")
    return Claim("Baselines", claim, "simulation", where, growth, ">", 10.0, verdict,
                 detail=f"the {c.quantity} grew {growth:.3g}-fold over {t_end:g} s "
                        f"(predicted growth rate {c.rate:.3g}/s){start_text}",
                 decide=decide)


def robustness(scenario: Scenario, *, beta: float | None = None, progress=None) -> Robustness:
    """The "Delay robustness" section of one scenario (module docstring)."""
    net = scenario.network
    leader = net.leader is not None
    beta = BETA if beta is None else float(beta)
    notes: list[str] = []
    margins: dict = {}
    protocols = {"paper": make_protocol("paper", k=scenario.controller.k), "first-order": make_protocol("first-order"),
                 "second-order": make_protocol("second-order", beta=beta)}
    for kind, protocol in protocols.items():
        try:
            margins[kind] = delay_margin(closed_loop(net, protocol, leader=leader))
        except (MarginError, ArithmeticError, ScaleRangeTooLarge) as exc:
            # the report's scale range is its own, not the user's: a range too large is a note here
            margins[kind] = f"{type(exc).__name__}: {exc}"
    claims: list[Claim] = []
    paper = margins["paper"]
    if isinstance(paper, DelayMargin):
        claims.append(Claim.judged("Theorem 1" if not leader else "Corollary 2",
                                   "the paper's scheme keeps consensus for any delays (Remark 3's loop)",
                                   "spectrum", "delay margin: Gershgorin certificates of the W, B and sliding blocks",
                                   float(paper.delay_independent), "==", 1.0,
                                   detail=paper.proof or "no proof of delay independence"))
    chart, checks = None, []
    second = margins["second-order"]
    if net.n <= CHART_LIMIT:
        try:
            crossings = _chart_crossings(net, leader, lambda b: make_protocol("second-order", beta=b))
            if crossings > CHART_CROSSINGS_LIMIT:
                notes.append(f"No stability chart: one of its lines has {crossings} imaginary-axis crossings up to "
                             f"delay scale {Axis.parse(CHART_X).hi:g} (more than {CHART_CROSSINGS_LIMIT}; "
                             "long delays), each carried back along it; `delaycons chart` draws it with the "
                             "grid you choose.")
            else:
                chart = stability_chart(net, protocols["second-order"], Axis.parse(CHART_X), Axis.parse(CHART_Y),
                                        checks=2)
        except (ArithmeticError, ValueError) as exc:
            notes.append(f"The stability chart could not be drawn ({type(exc).__name__}: {exc}).")
        if isinstance(second, DelayMargin) and second.delay_scale_margin is not None:
            s_star = second.delay_scale_margin
            checks = [_cross_check(scenario, beta, s_star * (1 - CROSS_CHECK), leader),
                      _cross_check(scenario, beta, s_star * (1 + CROSS_CHECK), leader)]
            claims.append(_judge(checks[0], below=True))
            claims.append(_judge(checks[1], below=False))
    else:
        notes.append(f"More than {CHART_LIMIT} agents: no chart or time-domain cross-check here "
                     "(use delaycons chart and delaycons simulate --protocol).")
    return Robustness(margins=margins, chart=chart, cross_checks=tuple(checks), claims=tuple(claims),
                      notes=tuple(notes), beta=beta)


def cross_check_figure(r: Robustness):
    """The second-order law's velocity disagreement just below and just above its margin."""
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(6.4, 3.6))
    for c, color, label in zip(r.cross_checks, ("#2ca02c", "#d62728"), ("below", "above")):
        if c.spread is None:
            ax.plot([], [], color=color, label=f"s = {c.scale:.4g} ({label} the margin): diverged")
            continue
        ax.semilogy(c.t, np.maximum(c.spread, 1e-300), color=color,
                    label=f"s = {c.scale:.4g} ({label} the margin), rightmost root {c.rate:.3g}/s")
    ax.set_xlabel("t (s)")
    ax.set_ylabel(r.cross_checks[0].formula if r.cross_checks else "")
    ax.set_title(f"second-order law (beta = {r.beta:g}) either side of its delay margin")
    ax.legend(loc="best")
    return fig


def draw_figures(r: Robustness) -> dict:
    """name -> matplotlib Figure of the section (the caller encodes and closes them)."""
    from .chart_figures import chart_figure
    out = {}
    if r.chart is not None:
        fig = chart_figure(r.chart)
        paper = r.margins.get("paper")
        if isinstance(paper, DelayMargin) and paper.delay_independent:
            fig.axes[0].text(0.02, 0.02, "paper's scheme: delay-independent (consensus at every point)",
                             transform=fig.axes[0].transAxes, fontsize=7,
                             bbox=dict(boxstyle="round", fc="white", ec="#2ca02c"))
        out["robustness-chart"] = fig
    if r.cross_checks:
        out["robustness-crosscheck"] = cross_check_figure(r)
    return out


def margin_rows(r: Robustness) -> list[tuple[str, ...]]:
    """The table of the three protocols' margins."""
    rows = []
    for kind, m in r.margins.items():
        label = kind + (f" (beta = {r.beta:g})" if kind == "second-order" else "")
        if not isinstance(m, DelayMargin):
            rows.append((label, "—", "—", "—", "—", "—", m))
            continue
        rows.append((label, "yes" if m.delay_independent else "no",
                     "—" if m.delay_scale_margin is None else f"{m.delay_scale_margin:.6g}",
                     "—" if m.margin_seconds is None else f"{m.margin_seconds:.6g}",
                     "—" if m.crossing_frequency is None else f"{m.crossing_frequency:.6g}",
                     ", ".join(f"[{lo:.4g}, {hi:.4g})" for lo, hi in m.stable_intervals) or "none",
                     "yes" if m.consensus_at_nominal else "NO"))
    return rows
