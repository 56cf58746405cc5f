"""The `delaycons` command line.

Exit status (DESIGN.md): 0 when every condition/check holds, 1 when one fails, 2 for bad input or
usage. Bad input is reported as one line naming the offending entry, never a traceback.
"""
from __future__ import annotations

import argparse
import dataclasses
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

from delaycons import __version__
from delaycons.analysis.graph import GraphCheck, check_network
from delaycons.analysis.network import NetworkError
from delaycons.files import OutputFolderError
from delaycons.threads import single_blas_thread
from delaycons.simulation.scenario import MODES

from .documents import DocumentError
from .jsonout import dumps, plain
from . import real_links
from .load import BUILTIN_SCENARIOS, ScenarioError, builtin_path, load_protocol, load_scenario

__all__ = ["main"]

EXIT_OK, EXIT_FAIL, EXIT_USAGE = 0, 1, 2
#: Most rightmost roots `analyze --roots K` asks of each subsystem. Measured on a busy 2-core
#: machine: the paper's network (blocks with closed-form roots) gives 1,000 in 3.8 s, 10,000 in
#: 4.9 s and 50,000 in 14 s; a 10-agent network with 26 distinct delays certifies 100 in 3 s and
#: ends in a named SpectrumIncompleteError from about 200 whatever the limit. 10^6 met the closed
#: form's own root cap as a numerical failure; a count that large is a typing slip, not a request.
MAX_ROOTS = 10_000
#: Stopped by Ctrl-C (SIGINT): 128 + the signal's number, the shells' convention, not bad input's 2.
EXIT_INTERRUPTED = 130
# every named numerical failure of the toolkit (SimulationDiverged, SpectrumIncompleteError,
# RootRefinementError, ArgumentCountError, ExtrapolationFailed) is an ArithmeticError; catching the
# base keeps `check` from importing sympy and python-control just to name them
NUMERICAL_ERRORS = (ArithmeticError, np.linalg.LinAlgError)


class UsageError(Exception):
    """A bad command line (unknown command or option, a missing or invalid argument)."""


class _Parser(argparse.ArgumentParser):
    """argparse whose errors are one line, as every other bad input is (its default prints the
    usage block first); ``--help`` still prints the usage. Sub-commands' parsers are of this class
    too (add_subparsers takes the parent's class)."""

    def error(self, message):
        command = self.prog.partition(" ")[2]
        raise UsageError(f"{command + ': ' if command else ''}{message} (see {self.prog} --help)")


def _vec(x) -> list | None:
    return None if x is None else plain(np.asarray(x, dtype=float))


# ---------------------------------------------------------------------- check
def check_json(result: GraphCheck) -> dict:
    """The JSON object of `delaycons check --json`: :meth:`GraphCheck.to_dict` (its keys are the
    result's attribute names; agents are labels 1..n)."""
    return result.to_dict()


def _fmt_vec(x) -> str:
    if x is None:
        return "none"
    return "[" + ", ".join(f"{v:.4f}" for v in np.asarray(x, dtype=float).ravel()) + "]"


def check_text(result: GraphCheck) -> str:
    net = result.network
    ok = lambda b: "yes" if b else "NO"  # noqa: E731
    lines = [f"{net.name}: {net.n} agents, {net.num_edges} links, dof {net.dof}"]
    lines.append(f"spanning tree: {ok(result.tree.holds)} - {result.tree.explanation()}")
    for lem, lap in ((result.lemma1_w, "L_w"), (result.lemma1_b, "L_b")):
        items = ", ".join(f"{k.replace('_', ' ')} {ok(v)}" for k, v in lem.as_dict().items())
        lines.append(f"Lemma 1 ({lap}): {items}")
    if result.tree.holds:
        lines.append(f"root agents: {list(result.root_agents)}")
    if net.n <= 20:
        if result.gamma_w is not None:
            lines.append(f"gamma_w = {_fmt_vec(result.gamma_w)}")
            lines.append(f"gamma_b = {_fmt_vec(result.gamma_b)}")
    if result.sigma_S is not None:
        lines.append(f"sigma_S = {result.sigma_S:.6g}   (gamma of L_w, w_ij T_ij; Theorem 1)")
        lines.append(f"sigma_v = {result.sigma_v:.6g}   (gamma of L_b, b_ij T_ij; eq. 5)")
    if result.vbar is not None:
        lines.append(f"vbar    = {_fmt_vec(result.vbar)}   (eq. 5 with gamma of L_b and the file's initial velocities)")
    elif result.tree.holds and result.leader is None:
        lines.append("vbar: needs initial velocities (initial.qdot)")
    if result.leader is not None:
        lines.append(f"leader: spanning tree rooted at vertex 0: {ok(result.leader.spanning_tree)} - "
                     f"{result.leader.explanation()}")
        if result.leader.spanning_tree:
            lines.append(f"predicted consensus velocity = leader velocity {_fmt_vec(result.leader.velocity)} (Corollary 1)")
    lines.append(f"conditions hold: {ok(result.conditions_hold)}")
    return "\n".join(lines)


def _warn_links(sc, step=None) -> None:
    """The links' warnings on stderr, one line each."""
    for text in real_links.link_warnings(sc, step):
        print(f"delaycons: warning: {text}", file=sys.stderr)


def history_velocity(sc, result) -> tuple[np.ndarray, str] | None:
    """What the agents agree on when the file's history is constant (leaderless, with initial
    velocities): eq. (5)'s conserved quantity then starts with the history's integral, so v̄ of
    eq. (5) (``vbar``, the paper's zero history) is not what the runs reach. None otherwise."""
    if sc.simulation.history != "constant" or sc.network.leader is not None or result.vbar is None:
        return None
    from delaycons.analysis.graph import history_consensus_velocity

    return (history_consensus_velocity(result, sc.qdot0, sc.simulation.history),
            "the file's constant history: sigma_v (sum_i gamma_i q̇_i(0) + sum_ij gamma_i b_ij T_ij q̇_j(0)), "
            "gamma of L_b (eq. 5's conserved quantity with the history's integral)")


def cmd_check(args) -> int:
    sc = load_scenario(args.file)
    result = check_network(sc.network, sc.qdot0 if sc.has_initial_qdot else None)
    _warn_links(sc, sc.simulation.sample_period)
    history = history_velocity(sc, result)
    if args.json:
        out = {**check_json(result), **real_links.check_entries(sc)}
        if history is not None:
            out["consensus_velocity"], out["consensus_velocity_uses"] = history[0].tolist(), history[1]
        print(dumps(out))
    else:
        lines = [check_text(result)]
        if history is not None:
            lines.append(f"consensus velocity with the file's constant history = {_fmt_vec(history[0])}   "
                         "(eq. 5's conserved quantity starts with sum_ij gamma_i b_ij T_ij q̇_j(0))")
        print("\n".join(lines + real_links.check_lines(sc)))
    return EXIT_OK if result.conditions_hold else EXIT_FAIL


# ---------------------------------------------------------------------- analyze
def analyze_json(summary) -> dict:
    """The JSON object of `delaycons analyze --json`: :meth:`AnalysisSummary.to_dict`."""
    return summary.to_dict()


def analyze_text(summary) -> str:
    lines = [f"{summary.network.name}: {summary.network.n} agents, {summary.network.num_edges} links"
             + (" (leader-grounded system, Corollary 1)" if summary.leader else "")]
    for which, name in (("w", "G(p) positions"), ("b", "observer")):
        r = summary.roots[which]
        shown = ", ".join(_fmt_root(z) for z in r.roots[:6])
        lines.append(f"rightmost roots, {name}: {shown}{' ...' if r.roots.size > 6 else ''}")
    width = max(len(c.claim) for c in summary.claims)
    lines.append("")
    for c in summary.claims:
        lines.append(f"{c.verdict.value:<4}  {c.claim:<{width}}  {c.detail}  ({c.method}; want {c.requirement})")
    lines.extend(f"note: {n}" for n in summary.notes)
    pc = summary.pade
    if pc is not None:
        lines.append(f"Padé cross-check (W, python-control): orders {pc.orders.tolist()}, root errors "
                     + ", ".join(f"{e:.1e}" for e in pc.errors) + f"; best order {pc.best_order}")
    lines.append(f"every claim checks: {'yes' if summary.all_pass else 'NO'}")
    return "\n".join(lines)


def cmd_analyze(args) -> int:
    from delaycons.analysis.summary import analyze_network
    sc = load_scenario(args.file)
    summary = analyze_network(sc.network, sc.qdot0 if sc.has_initial_qdot else None, k=args.roots,
                              pade=args.pade, progress=not args.json, verdicts_only=True)
    _warn_links(sc, sc.simulation.sample_period)
    if args.json:
        print(dumps({**analyze_json(summary), **real_links.check_entries(sc)}))
    else:
        print("\n".join([analyze_text(summary)] + real_links.check_lines(sc)))
    return EXIT_OK if summary.all_pass else EXIT_FAIL


# ---------------------------------------------------------------------- simulate
def _fmt_root(z: complex) -> str:
    """A root to four decimals, or to three significant digits where four decimals would show a
    nonzero part as 0.0000 (roots next to the axis on long delays)."""
    def part(x, sign=""):
        return f"{x:{sign}.3g}" if 0.0 < abs(x) < 5e-5 else f"{x:{sign}.4f}"
    return f"{part(z.real)}{part(z.imag, '+')}j"


def simulate_json(result, check: GraphCheck, comparison) -> dict:
    """The JSON object of `delaycons simulate --json`: the run's settings and statistics, and the
    comparison with the predictions (``reports.verify.compare``)."""
    st = result.settings
    out = {"scenario": check.network.name, "mode": st.mode, "step": st.step, "duration": float(result.t[-1]),
           "interpolation": st.interpolation, "history": st.history}
    out.update(comparison.as_json())
    out["conditions_hold"] = check.conditions_hold
    out["settings"] = dataclasses.asdict(st)
    out["statistics"] = dataclasses.asdict(result.statistics)
    return out


class _RatesOnly:
    """What :func:`reports.verify.resolve_duration` reads of an analysis: the rightmost roots."""

    def __init__(self, roots):
        self.roots = roots


def _rate(x) -> str:
    return "n/a" if x is None else f"{x:.4g}"


def _check_duration(args, sc) -> None:
    """Refuse, naming where each came from, a duration shorter than one step (the file's own
    values are refused when it is read, and an override must not run a whole step instead) or
    longer than a run may take at that step."""
    duration = args.duration if args.duration is not None else sc.simulation.duration
    if duration in (None, "auto"):
        return
    step = args.sample_period if args.sample_period is not None else sc.simulation.sample_period
    d_where = "--duration" if args.duration is not None else "simulation.duration"
    h_where = "--sample-period" if args.sample_period is not None else "simulation.sample_period"
    if step > float(duration) * (1.0 + 1e-12):
        raise ScenarioError(f"{args.file}: {d_where} = {float(duration):g} s is shorter than one step "
                            f"({h_where} = {step:g} s)")
    from delaycons.simulation.integrate import MAX_STEPS
    if float(duration) / step > MAX_STEPS:
        raise ScenarioError(f"{args.file}: {d_where} = {float(duration):g} s at {h_where} = {step:g} s is "
                            f"{float(duration) / step:.3g} steps, more than the {MAX_STEPS:.0e} a run may take")


def _simulate_baseline(args, sc, protocol, out) -> int:
    """`simulate --protocol first-order|second-order`: the baseline law on double integrators,
    with the closed loop's rightmost roots as the prediction (consensus or not, and how fast)."""
    from delaycons.analysis.spectrum import rightmost_roots
    from delaycons.simulation import SimulationDiverged, protocol_class, simulate
    loop = protocol.closed_loop(sc.network)
    roots = rightmost_roots(loop.system, k=6)
    abscissa = float(roots.spectral_abscissa)
    consensus = bool(loop.structure_allows_consensus and abscissa < 0)
    kwargs = {k: v for k, v in (("mode", args.mode), ("sample_period", args.sample_period)) if v is not None}
    warnings = []
    step = float(kwargs.get("sample_period", sc.simulation.sample_period))
    if kwargs.get("mode", sc.simulation.mode) == "sampled" and sc.network.num_edges:
        # the held control and the latest-sample reads add about h/2 to h of delay to every link;
        # near the margin that can change the verdict the continuous model gives
        for extra in (0.5 * step, step):
            net = sc.network
            lead = net.leader
            if lead is not None:
                lead = dataclasses.replace(lead, delay=lead.delay + extra)
            later = dataclasses.replace(net, delay=net.delay + extra, leader=lead)
            loop_h = protocol.closed_loop(later)
            abscissa_h = float(rightmost_roots(loop_h.system, k=6).spectral_abscissa)
            if bool(loop_h.structure_allows_consensus and abscissa_h < 0) != consensus:
                warnings.append(f"every delay {extra:g} s longer (what the sample period {step:g} s adds, about half "
                                f"a step to a step) gives the closed loop's spectral abscissa {abscissa_h:.3g}, "
                                f"{'consensus' if abscissa_h < 0 else 'no consensus'}: the sampled run may disagree "
                                "with the prediction; a smaller --sample-period or --mode continuous follows the model")
                break
    for text in warnings:
        print(f"delaycons: warning: {text}", file=sys.stderr)
    duration = args.duration if args.duration is not None else sc.simulation.duration
    if duration in (None, "auto"):
        longest = float(sc.network.delay.max()) if sc.network.num_edges else 0.0
        duration = 40.0 if not consensus else float(min(2000.0, 10.0 * np.ceil(
            (2.0 * longest + 1.2 * np.log(1e4) / -abscissa) / 10.0)))
        if not args.quiet:
            print(f"delaycons: duration {duration:g} s (auto, from the closed loop's rate {-abscissa:.3g}/s)",
                  file=sys.stderr)
    params = {k: v for k, v in protocol.parameters().items() if k == "beta"}
    try:
        result = simulate(sc, protocol=protocol_class(protocol.kind, **params), duration=float(duration),
                          progress=not (args.quiet or args.json), **kwargs)
    except SimulationDiverged as exc:
        if abscissa <= 0:
            raise
        # the closed loop's own roots explain it: the step and the gains are not the cause
        raise SimulationDiverged(agent=exc.agent, t=exc.t, quantity=exc.quantity, scenario=exc.scenario,
                                 value=exc.value, step=exc.step, stable_step=exc.stable_step,
                                 hint=f"as predicted: the {protocol.kind} law's closed loop has the spectral abscissa "
                                      f"{abscissa:.4g} > 0 at these delays (no consensus)") from None
    qd, q = result.final_velocity, result.q[-1]
    summary = {"scenario": sc.name, "protocol": protocol.kind, "parameters": dict(protocol.parameters()),
               "mode": result.settings.mode, "step": result.settings.step, "duration": float(result.t[-1]),
               "final_velocity": qd.tolist(),
               "velocity_spread": float((qd.max(axis=0) - qd.min(axis=0)).max()),
               "position_spread": float((q.max(axis=0) - q.min(axis=0)).max()),
               "leader_tracking_error": None if result.leader_q is None
               else float(np.abs(q - result.leader_q[-1][None, :]).max()),
               "spectral_abscissa": abscissa, "consensus_predicted": consensus,
               "decay_rate_predicted": -abscissa if consensus else None,
               "settings": dataclasses.asdict(result.settings), "statistics": dataclasses.asdict(result.statistics)}
    if warnings:
        summary["warnings"] = warnings
    written = result.save(out, force=args.force, summary=summary) if out is not None else []
    if args.json:
        print(dumps(summary))
    else:
        print(f"{sc.name}: the {protocol.kind} law on double integrators, {result.settings.mode} mode, "
              f"step {result.settings.step} s, {result.t[-1]:.6g} s simulated")
        print(f"closed loop: spectral abscissa {abscissa:.4g} (consensus {'predicted' if consensus else 'NOT predicted'})")
        print(f"velocity spread max_k (max_i q̇_i,k - min_i q̇_i,k) at t_end = {summary['velocity_spread']:.3e}")
        print(f"position spread at t_end = {summary['position_spread']:.3e}")
        if summary["leader_tracking_error"] is not None:
            print(f"leader tracking error max|q_i - q_L| at t_end = {summary['leader_tracking_error']:.3e}")
        for path in written:
            print(f"wrote {path}")
    # the run is written either way; the status says whether the prediction it is judged by holds
    return EXIT_OK if consensus else EXIT_FAIL


def cmd_simulate(args) -> int:
    from delaycons.analysis.spectrum import rightmost_roots
    from delaycons.simulation import simulate
    from delaycons.simulation.integrate import check_buffers
    from delaycons.simulation.results import check_run_folder

    from .verify import compare_delivered
    sc, file_protocol = load_protocol(args.file)
    protocol = _protocol(args, file_protocol, sc.controller)
    out = None if args.out is None else Path(args.out)
    if out is not None:
        check_run_folder(out, force=args.force)    # refused before the work, and again by save
    _check_duration(args, sc)
    # the predictions below can take long on long delays: a run that cannot be stored is refused first
    check_buffers(sc, mode=args.mode, sample_period=args.sample_period, duration=args.duration)
    if protocol.kind != "paper":
        return _simulate_baseline(args, sc, protocol, out)
    kwargs = {}
    if args.mode is not None:
        kwargs["mode"] = args.mode
    if args.duration is not None:
        kwargs["duration"] = args.duration
    if args.sample_period is not None:
        kwargs["sample_period"] = args.sample_period
    roots, warning = None, ""
    step = kwargs.get("sample_period", sc.simulation.sample_period)
    shortest = float(sc.network.delay.min()) if sc.network.num_edges else np.inf
    if kwargs.get("mode", sc.simulation.mode) == "continuous":
        # the continuous stepper's own rule (h <= the smallest delay, leader links included),
        # refused before any warning so that bad input is one line naming the file's entries
        net, lead = sc.network, sc.network.leader
        links = [(float(t), f"link {j + 1} -> {i + 1}") for i, j, t in zip(net.to, net.frm, net.delay)]
        if lead is not None:
            links += [(float(t), f"leader link 0 -> {i + 1}") for i, t in zip(lead.to, lead.delay)]
        least, which = min(links, default=(np.inf, ""))
        if step > least * (1.0 + 1e-12):
            where = "--sample-period" if args.sample_period is not None else "simulation.sample_period"
            raise ScenarioError(f"{args.file}: {where} = {step:g} s exceeds the shortest delay {least:g} s ({which}); "
                                "continuous mode steps at most the smallest delay")
    check = check_network(sc.network, sc.qdot0)
    if not check.conditions_hold:
        print(f"delaycons: {sc.name}: the graph conditions do not hold "
              f"({check.tree.explanation() if check.leader is None else check.leader.explanation()}); "
              "simulating anyway", file=sys.stderr)
    if kwargs.get("mode", sc.simulation.mode) == "sampled" and step > shortest:
        print(f"delaycons: warning: the sample period {step:g} s exceeds the shortest delay {shortest:g} s: "
              "the links are read from samples up to a period older than the delay, and the compensated "
              "reference (eq. 6) no longer matches them", file=sys.stderr)
    if check.conditions_hold:
        try:
            leader = sc.network.leader is not None
            roots = {w: rightmost_roots(sc.network, which=w, leader=leader, k=4) for w in ("w", "b")}
        except ArithmeticError as exc:   # an optional prediction must not sink the run
            warning = f"no decay rate predicted ({type(exc).__name__}: {exc})"
    if kwargs.get("duration", sc.simulation.duration) in (None, "auto"):
        from .verify import resolve_duration
        if roots is None:
            kwargs["duration"] = 40.0
            reason = "auto: no decay rate is predicted, so 40 s"
        else:
            kwargs["duration"], reason = resolve_duration(sc, _RatesOnly(roots), override="auto")
        if not args.quiet:
            print(f"delaycons: duration {kwargs['duration']:g} s ({reason})", file=sys.stderr)
    result = simulate(sc, progress=not (args.quiet or args.json), **kwargs)
    ran = dataclasses.replace(sc, simulation=dataclasses.replace(
        sc.simulation, mode=args.mode or sc.simulation.mode, duration=float(result.t[-1])))
    # judged on the links as the run delivered them: a buffer off the sample grid plays later
    # than the virtual delay eq. (6) compensates, a mismatch whose closed form the run reaches
    comparison, _, _ = compare_delivered(result, ran, check, roots)
    summary = simulate_json(result, check, comparison)
    summary.update(real_links.run_entries(result, ran, check))
    _warn_links(ran, real_links.sample_step(result))
    if warning:
        summary["warnings"] = [warning]
        print(f"delaycons: warning: {warning}", file=sys.stderr)
    written = []
    if out is not None:
        written = result.save(out, force=args.force, summary=summary)
    if args.json:
        print(dumps(summary))
    else:
        st = result.settings
        print(f"{sc.name}: {st.mode} mode, step {st.step} s, {result.t[-1]:.6g} s simulated")
        target = comparison.velocity_predicted
        shown = comparison.velocity_reference if target is None else _fmt_vec(target)
        if target is not None and not np.array_equal(target, comparison.vbar_predicted):
            shown += f" ({comparison.velocity_reference})"
        print("predicted consensus velocity: " + shown)
        print(f"final velocities:\n{np.array2string(result.final_velocity, precision=5)}")
        if comparison.velocity_error is not None:
            symbol = "vbar" if np.array_equal(comparison.velocity_predicted, comparison.vbar_predicted) else "c"
            print(f"velocity error max|qdot_i(t_end) - {symbol}| = {comparison.velocity_error:.3e}")
        print(f"position spread max|q_i - q_j| at t_end = {comparison.position_spread:.3e}")
        if comparison.leader_tracking_error is not None:
            print(f"leader tracking error max|q_i - q_L| at t_end = {comparison.leader_tracking_error:.3e}")
        print(f"decay rate: simulated {_rate(comparison.decay_rate_simulated)} /s, predicted (slowest linear mode) "
              f"{_rate(comparison.decay_rate_predicted)} /s")
        if comparison.decay_note:
            print(f"note: {comparison.decay_note}")
        for line in real_links.run_lines(result, ran, check):
            print(line)
        for path in written:
            print(f"wrote {path}")
    # simulated anyway (and written), but the conditions the paper's claims rest on fail
    return EXIT_OK if check.conditions_hold else EXIT_FAIL


# ---------------------------------------------------------------------- margin, chart
def _protocol(args, file_protocol, controller):
    """The file's protocol, with --protocol KIND and --beta B applied (validated)."""
    from delaycons.analysis.protocols import make_protocol
    kind = args.protocol or file_protocol.kind
    params = {}
    if kind == file_protocol.kind:
        params = dict(file_protocol.parameters())
    elif kind == "paper":
        params = {"k": controller.k}
    if args.beta is not None:
        if kind != "second-order":
            raise ScenarioError(f"--beta applies to the second-order protocol, not to {kind}")
        params["beta"] = args.beta
    return make_protocol(kind, **params)


def margin_json(result, scenario) -> dict:
    """The JSON object of `delaycons margin --json`: :meth:`DelayMargin.to_dict` and the scenario."""
    return {"scenario": scenario.name, **result.to_dict()}


def _fmt_intervals(intervals) -> str:
    return ", ".join(f"[{lo:.6g}, {hi:.6g})" for lo, hi in intervals) or "none"


def margin_text(result, scenario, protocol) -> str:
    ok = lambda b: "yes" if b else "NO"  # noqa: E731
    lines = [f"{scenario.name}: {protocol.title} ({protocol.reference})"]
    lines.append(f"delay-independent: {ok(result.delay_independent)}"
                 + (f" - {result.proof}" if result.delay_independent else ""))
    lines.append(f"consensus without delays (s = 0): {ok(result.stable_at_zero)}")
    if result.delay_scale_margin is not None:
        line = f"delay-scale margin s* = {result.delay_scale_margin:.10g} (every delay multiplied by s*)"
        if result.margin_seconds is not None:
            line += f"; margin {result.margin_seconds:.10g} s (every delay equal)"
        lines.append(line)
        lines.append(f"crossing frequency at s*: {result.crossing_frequency:.10g} rad/s")
    elif result.margin_beyond:
        lines.append(f"no loss of consensus for delay scales up to {result.max_scale:g} (no proof beyond)")
    lines.append(f"stable intervals of the delay scale (up to {result.max_scale:g}): {_fmt_intervals(result.stable_intervals)}")
    lines.append(f"consensus at the file's delays (s = 1): {ok(result.consensus_at_nominal)}")
    lines.append(f"method: {result.method}")
    return "\n".join(lines)


def cmd_margin(args) -> int:
    from delaycons.analysis.margins import delay_margin
    sc, file_protocol = load_protocol(args.file)
    protocol = _protocol(args, file_protocol, sc.controller)
    loop = protocol.closed_loop(sc.network)
    result = delay_margin(loop, max_scale=args.max_scale, verify=not args.no_verify)
    print(dumps(margin_json(result, sc)) if args.json else margin_text(result, sc, protocol))
    return EXIT_OK if result.consensus_at_nominal else EXIT_FAIL


def cmd_chart(args) -> int:
    from delaycons.analysis.charts import Axis, stability_chart
    from .chart_figures import chart_folder, write_chart
    sc, file_protocol = load_protocol(args.file)
    protocol = _protocol(args, file_protocol, sc.controller)
    x, y = Axis.parse(args.x), Axis.parse(args.y)
    folder = chart_folder(args.out)               # refused before any work
    chart = stability_chart(sc.network, protocol, x, y, checks=args.checks, workers=args.workers)
    written = write_chart(chart, args.out, folder=folder)
    if args.json:
        print(dumps({"scenario": sc.name, "protocol": protocol.kind, "out": str(args.out),
                     "files": [str(p) for p in written], "seconds": chart.seconds,
                     "delay_independent": chart.delay_independent,
                     "stable_points": int(chart.stable.sum()), "points": int(chart.stable.size),
                     "checks": [{"x": float(chart.x.values[c.col]), "y": float(chart.y.values[c.row]),
                                 "relative_error": c.error, "passed": c.passed} for c in chart.checks],
                     "operating_margin": None if chart.operating_margin is None
                     else chart.operating_margin.delay_scale_margin}))
    else:
        print(f"{sc.name}: {protocol.title}; chart over {x} x {y} in {chart.seconds:.1f} s "
              f"({int(chart.stable.sum())} of {chart.stable.size} points keep consensus)")
        for c in chart.checks:
            print(f"  checked against {c.method} at ({chart.x.values[c.col]:.4g}, {chart.y.values[c.row]:.4g}): "
                  f"relative error {c.error:.1e}")
        for path in written:
            print(f"wrote {path}")
    return EXIT_OK


# ---------------------------------------------------------------------- report, scenarios
def cmd_report(args) -> int:
    from .report import run_report
    return run_report(args.files, Path(args.out), progress=not args.quiet, duration=args.duration)


def cmd_scenarios(args) -> int:
    if args.name is None:
        if args.out is not None:
            raise ScenarioError("--out needs a scenario NAME to export")
        for name in BUILTIN_SCENARIOS:
            sc = load_scenario(builtin_path(name))
            print(f"{name:<18} {sc.description}  [{builtin_path(name)}]")
        print("export one with: delaycons scenarios NAME --out FILE")
        return EXIT_OK
    text = builtin_path(args.name).read_text(encoding="utf-8")
    if args.out is None:
        sys.stdout.write(text)
        return EXIT_OK
    dest = Path(args.out)
    _write_text_file(dest, text, force=args.force)
    print(f"wrote {dest}")
    return EXIT_OK


# ---------------------------------------------------------------------- study
def study_text(run) -> str:
    """A few lines on the finished study: tasks, failures, where the tables are."""
    data = run.to_dict()
    lines = [f"{data['study']}: {data['tasks']} tasks, {data['failed']} failed "
             f"({data['computed_this_run']} computed now, {data['resumed']} from an earlier run) "
             f"in {data['wall_time']:.1f} s on {data['engine'].get('engine', '?')} "
             f"with {data['engine'].get('workers', '?')} workers"]
    for item in data["errors"]["first"][:3]:
        lines.append(f"task {item['task']}: {item['error']}")
    for q, st in list(data["quantities"].items())[:8]:
        lines.append(f"{q:<24} median {st['median']:.4g}  [{st['q25']:.4g}, {st['q75']:.4g}]  ({st['count']} tasks)")
    lines.extend(f"wrote {p}" for p in run.files)
    return "\n".join(lines)


def cmd_study(args) -> int:
    from .study import EngineError, StudyError, open_executor, read_study, run_study
    if args.scheduler and args.workers:
        raise StudyError("--workers sizes the local process pool; a Dask cluster (--scheduler) has its own workers")
    spec = read_study(args.file)
    engine = ("dask", {"scheduler": args.scheduler}) if args.scheduler else ("local", {"workers": args.workers})
    try:
        with open_executor(engine[0], **engine[1]) as (executor, description):
            run = run_study(spec, Path(args.out), executor=executor, engine=description,
                            progress=not (args.quiet or args.json))
    except EngineError as exc:
        raise StudyError(str(exc)) from None
    print(dumps(run.to_dict()) if args.json else study_text(run))
    return EXIT_FAIL if run.failed else EXIT_OK


def _write_text_file(dest: Path, text: str, *, force: bool) -> None:
    """Write ``text`` to ``dest`` atomically (temporary file + rename); never through a symlink."""
    if dest.is_symlink():
        raise ScenarioError(f"{dest} is a symbolic link; name a real file (links are never followed)")
    if dest.is_dir():
        raise ScenarioError(f"{dest} is a folder; name a file")
    if dest.exists() and not force:
        raise ScenarioError(f"{dest} exists; pass --force to replace it")
    parent = dest.absolute().parent
    if not parent.is_dir():
        raise ScenarioError(f"{parent} does not exist; create it first")
    fd, tmp = tempfile.mkstemp(dir=parent, prefix=f".{dest.name}.")
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as fh:
            fh.write(text)
        mask = os.umask(0)
        os.umask(mask)
        os.chmod(tmp, 0o666 & ~mask)
        os.replace(tmp, dest)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(prog="delaycons", description="Second-order consensus of networked mechanical systems "
                     "with communication delays: check, analyse, simulate and report (Wang & Cheng).")
    parser.add_argument("--version", action="version", version=f"delaycons {__version__}")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    p = sub.add_parser("check", help="graph conditions (Lemma 1), gamma, sigma, vbar prediction")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=cmd_check)
    p = sub.add_parser("analyze", help="symbolic G(p), characteristic roots, certificates, sweeps")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--roots", type=_roots, default=10, metavar="K",
                   help=f"rightmost roots per subsystem (default 10, at most {MAX_ROOTS:,})")
    p.add_argument("--pade", action="store_true",
                   help="also compare Padé-rational models (python-control) with the roots; the report always does")
    p.set_defaults(run=cmd_analyze)
    p = sub.add_parser("simulate", help="time-domain run, trajectory files, predicted vs simulated")
    p.add_argument("file", metavar="FILE")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--out", type=_folder, metavar="DIR", help="write trajectories.npz, trajectories.csv, summary.json here")
    p.add_argument("--force", action="store_true", help="replace an earlier run in --out DIR")
    p.add_argument("--mode", choices=MODES, help="override simulation.mode")
    p.add_argument("--duration", type=_duration, metavar="S|auto",
                   help="override simulation.duration (s), or auto: long enough for the predicted rates to decide")
    p.add_argument("--sample-period", type=_positive_float, metavar="S", help="override simulation.sample_period (s)")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    _protocol_options(p, "the paper's scheme or a baseline law (double integrators)")
    p.set_defaults(run=cmd_simulate)
    p = sub.add_parser("study", help="sweeps and Monte-Carlo runs over many networks (local processes or Dask)")
    p.add_argument("file", metavar="STUDY", help="the study file (YAML or JSON)")
    p.add_argument("--out", type=_folder, required=True, metavar="DIR", help="the study folder (rerun to resume)")
    p.add_argument("--workers", type=_positive_int, metavar="N", help="local worker processes (default: the cores)")
    p.add_argument("--scheduler", metavar="ADDRESS", help="run on the Dask cluster at ADDRESS (tcp://host:port)")
    p.add_argument("--json", action="store_true", help="print the summary (study.json) on stdout")
    p.add_argument("--quiet", action="store_true", help="no progress bar on stderr")
    p.set_defaults(run=cmd_study)
    p = sub.add_parser("margin", help="delay-scale margin of a consensus protocol on the file's graph")
    p.add_argument("file", metavar="FILE")
    _protocol_options(p)
    p.add_argument("--max-scale", type=_positive_float, default=10.0, metavar="S",
                   help="largest delay scale searched (default 10)")
    p.add_argument("--no-verify", action="store_true", help="skip the rightmost-roots checks of the crossings")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=cmd_margin)
    p = sub.add_parser("chart", help="stability chart over two parameters (PNG, SVG, CSV, JSON)")
    p.add_argument("file", metavar="FILE")
    _protocol_options(p)
    p.add_argument("--x", required=True, metavar="NAME:LO:HI:COUNT", help="x axis, e.g. delay-scale:0:3:61")
    p.add_argument("--y", required=True, metavar="NAME:LO:HI:COUNT", help="y axis, e.g. beta:0.1:5:50")
    p.add_argument("--out", type=_folder, required=True, metavar="DIR", help="folder for chart.png, .svg, .csv, .json")
    p.add_argument("--checks", type=_positive_int, default=6, metavar="N",
                   help="grid points recomputed by rightmost_roots (default 6)")
    p.add_argument("--workers", type=_positive_int, metavar="W", help="processes (default: all cores)")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.set_defaults(run=cmd_chart)
    p = sub.add_parser("report", help="the verification report; no FILE = the paper's scenarios")
    p.add_argument("files", nargs="*", metavar="FILE")
    p.add_argument("--out", type=_folder, default="delaycons-report", metavar="DIR", help="output folder (default delaycons-report)")
    p.add_argument("--duration", type=_duration, metavar="S|auto",
                   help="simulate every scenario this long (s), or auto (the default when a file gives none)")
    p.add_argument("--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(run=cmd_report)
    p = sub.add_parser("scenarios", help="list / export the built-in scenarios as templates")
    p.add_argument("name", nargs="?", metavar="NAME", choices=list(BUILTIN_SCENARIOS))
    p.add_argument("--out", metavar="FILE", help="write the scenario file here instead of stdout")
    p.add_argument("--force", action="store_true", help="replace an existing --out file")
    p.set_defaults(run=cmd_scenarios)
    return parser


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be >= 1, got {value}")
    return value


def _folder(text: str) -> str:
    """An output folder's path; an empty one would be the working folder (Path("") is ".")."""
    if not text.strip():
        raise argparse.ArgumentTypeError(f"must name a folder, got {text!r}")
    return text


def _roots(text: str) -> int:
    """``--roots K``: a whole number 1..MAX_ROOTS."""
    value = _positive_int(text)
    if value > MAX_ROOTS:
        raise argparse.ArgumentTypeError(f"must be at most {MAX_ROOTS:,}, got {value}")
    return value


def _duration(text: str):
    """A duration in seconds, or "auto"."""
    if text.strip().lower() == "auto":
        return "auto"
    value = _positive_float(text)
    if value > 1e7:
        raise argparse.ArgumentTypeError(f"must be at most 1e7 s (about four months), got {text}")
    return value


def _protocol_options(p: argparse.ArgumentParser, what: str = "") -> None:
    """``--protocol KIND`` and ``--beta B``: the protocol of :mod:`analysis.protocols` that
    overrides the file's, and the second-order law's velocity gain."""
    from delaycons.analysis.protocols import PROTOCOLS
    p.add_argument("--protocol", choices=list(PROTOCOLS), metavar="KIND",
                   help=f"override the file's protocol ({', '.join(PROTOCOLS)}){': ' + what if what else ''}")
    p.add_argument("--beta", type=_positive_float, metavar="B", help="the second-order protocol's velocity gain")


def _positive_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number, got {text!r}") from None
    if not np.isfinite(value) or value <= 0:
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split())
    return text if len(text) <= 600 else text[:597] + "..."


def _fail(code: int, kind: str, exc: BaseException, as_json: bool) -> int:
    """One line on stderr and, under --json, one JSON object on stdout, then the exit status."""
    message = _one_line(exc) or type(exc).__name__
    print(f"delaycons: {kind}: {message}", file=sys.stderr)
    if as_json:
        try:
            print(dumps({"error": {"type": type(exc).__name__, "kind": kind, "message": message}}))
            sys.stdout.flush()
        except OSError:
            _silence_stdout()
    return code


def _silence_stdout() -> None:
    """Point stdout at /dev/null, so the interpreter's last flush of a dead pipe or a full disk
    cannot print a second error after ours."""
    try:
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
    except (OSError, ValueError):
        pass


def main(argv=None) -> int:
    """Run one command; return the exit status (0 holds, 1 fails, 2 bad input or usage, 130
    interrupted)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        return _fail(EXIT_USAGE, "error", exc, "--json" in (sys.argv[1:] if argv is None else list(argv)))
    as_json = bool(getattr(args, "json", False))
    try:
        # one BLAS thread for the whole command: its dense work is small or one long vector at a
        # time, where OpenBLAS's threads cost more than they give, on a busy 2-core machine by
        # far (a dense 200 x 200 eigenproblem of check: 1.1 s against 0.04 s; delaycons.threads)
        with single_blas_thread():
            code = args.run(args)
        sys.stdout.flush()
        return code
    except (ScenarioError, NetworkError, OutputFolderError, DocumentError) as exc:
        return _fail(EXIT_USAGE, "error", exc, as_json)
    except NUMERICAL_ERRORS as exc:
        return _fail(EXIT_FAIL, f"numerical failure ({type(exc).__name__})", exc, as_json)
    except ValueError as exc:
        # options that the simulator or analysis refuse (e.g. a step above the smallest delay)
        return _fail(EXIT_USAGE, "error", exc, as_json)
    except BrokenPipeError:
        _silence_stdout()           # the reader went away (e.g. `| head`): not an error of ours
        return EXIT_OK
    except OSError as exc:
        if exc.filename is None:    # writing stdout failed (a full disk, /dev/full)
            _silence_stdout()
        where = f"{exc.filename}: " if exc.filename else ""
        return _fail(EXIT_USAGE, "error", OSError(f"{where}{exc.strerror or exc}"), as_json)
    except MemoryError:
        return _fail(EXIT_USAGE, "error", MemoryError("out of memory; try a smaller network, a shorter run or a "
                                                      "larger sample period"), as_json)
    except KeyboardInterrupt as exc:
        # a study says what it keeps and how to resume (StudyInterrupted); a bare Ctrl-C says nothing
        detail = str(exc)
        print(f"delaycons: interrupted{': ' + detail if detail else ''}", file=sys.stderr)
        return EXIT_INTERRUPTED
    except Exception as exc:            # a defect of the toolkit: one line, and the trace on request
        if os.environ.get("DELAYCONS_DEBUG"):
            raise
        return _fail(EXIT_FAIL, f"internal error ({type(exc).__name__}; set DELAYCONS_DEBUG=1 for the trace, "
                                "and please report it)", exc, as_json)


if __name__ == "__main__":
    sys.exit(main())
