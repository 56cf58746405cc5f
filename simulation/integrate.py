"""``simulate``: every agent of every scenario of a batch in one vectorised run.

A batch of scenarios runs as the disjoint union of their networks (:class:`ClosedLoop`), so a
time step is a fixed, small number of numpy operations whatever the number of agents, links
or scenarios. The mode picks the stepper (:data:`steppers.STEPPERS`); the delay lines read the
links (:class:`links.ConstantDelayLines`, or :class:`packets.PacketDelayLines` for links that
deliver samples); this module drives the step loop, watches for divergence and records the
trajectories.
"""
from __future__ import annotations

import dataclasses
import sys
import time
from collections.abc import Sequence

import numpy as np

from delaycons.analysis.network import Network
from delaycons.limits import memory_budget
from delaycons.threads import single_blas_thread

from .closed_loop import ClosedLoop
from .links import HISTORIES
from .models import DoubleIntegrator
from .packets import link_statistics, make_delay_lines
from .protocol import BASELINES, PROTOCOLS, Protocol
from .results import RunSettings, RunStatistics, SimulationResult
from .scenario import Scenario
from .steppers import STEPPERS

__all__ = ["DEFAULT_RECORDS", "DIVERGENCE_FACTOR", "MAX_STEPS", "SimulationDiverged", "SimulationTooLarge",
           "check_buffers", "default_divergence_bound", "simulate"]

#: A run diverges when |state| or |τ| exceeds this multiple of its own scale (see divergence_bound).
DIVERGENCE_FACTOR = 1e8
#: Default recording: at most about this many time points per run.
DEFAULT_RECORDS = 2000


class SimulationDiverged(ArithmeticError):
    """A state or torque became non-finite or exceeded the run's divergence bound.

    Attributes
    ----------
    agent : int
        Label (1..n) of the first agent found beyond the bound.
    t : float
        Time (s) at which it was found.
    quantity : str
        "q", "qdot", "v", "ahat" or "tau".
    scenario : str
    value : float
    step : float
        The run's step h (s).
    stable_step : float
        The largest step the stepper's update is stable with on the undelayed part of the
        loop (:meth:`steppers.Stepper.stable_step`); a step above it explains the divergence.
    hint : str
        That comparison in words.
    """

    def __init__(self, *, agent: int, t: float, quantity: str, scenario: str = "", value: float = float("nan"),
                 step: float = float("nan"), stable_step: float = float("nan"), hint: str = ""):
        self.agent, self.t, self.quantity, self.scenario, self.value = agent, t, quantity, scenario, value
        self.step, self.stable_step, self.hint = step, stable_step, hint
        where = f" in scenario {scenario!r}" if scenario else ""
        super().__init__(f"simulation diverged{where}: agent {agent}, {quantity} = {value:.6g} at t = {t:.6g} s"
                         + (f"; {hint}" if hint else ""))


#: Most time steps one run may take (a 5 ms run of 14 hours; beyond, a user meant something else).
MAX_STEPS = 1e7


class SimulationTooLarge(ValueError):
    """The run would take too many steps or more memory than allowed; the message gives the number."""


def _check_memory(scenarios: Sequence[Scenario], step: float, *, hermite: bool = False,
                  breakpoint_order: int = 0, steps: int | None = None) -> None:
    """Refuse, with the number, a run whose delay buffers would not fit the memory budget.

    Each link's sender keeps its transmitted signals (q, q̇, v: 3 m numbers, counted with two
    derivatives) for ceil(T / h) + 3 steps; read with cubic Hermite (continuous mode) they are
    kept twice, in the window of grid points that makes a stage's reads one product (sampled
    reads at whole lags keep their values alone twice there, within the count), and every
    breakpoint off the grid is one more stored point (values, two derivatives and its place;
    ``breakpoint_order`` the highest order split at): at most one per walk of up to
    ``breakpoint_order`` + 1 links into an agent (one fewer with the constant history), since
    the breakpoints are the sums of the delays along such walks. With the run's ``steps``, the
    paper's links keep no more than the run (a longer delay only ever delivers its history).
    """
    need = 0.0
    worst = (0.0, "")
    for sc in scenarios:
        net = sc.network
        longest, which = _longest_link(sc)
        worst = max(worst, (longest, which))
        if not sc.ideal_links:
            # packet links keep samples up to their longest possible delay, and one arrival slot per link
            need += (longest / step + 3.0) * len(sc.channels.channels) * 8.0
        kept = min(longest / step, steps + 2.0) if steps is not None and sc.ideal_links else longest / step
        need += (kept + 3.0) * net.n * 3 * net.dof * 3 * 8.0 * (2.0 if hermite else 1.0)
        if hermite:
            levels = breakpoint_order + (1 if sc.simulation.history == "zero" else 0)
            need += _walks_into_agents(net, levels) * (9 * net.dof + 3) * 8.0
    budget = memory_budget()
    if need > budget:
        longest, which = worst
        raise SimulationTooLarge(f"the delay buffers need {need / 2**30:.3g} GiB (the longest delay, {longest:g} s on "
                                 f"{which}, over a {step:g} s step), more than the {budget / 2**30:.3g} GiB allowed "
                                 "(set DELAYCONS_MEMORY_LIMIT to change it)")


def check_buffers(scenario: Scenario, *, mode: str | None = None, sample_period: float | None = None,
                  duration: float | str | None = None) -> None:
    """Raise :class:`SimulationTooLarge` now if :func:`simulate` would refuse this run's delay
    buffers, for callers that do costly work before the run (the command line's predictions).
    ``duration`` (s) defaults to the scenario's; one still "auto" counts every delay in full.
    Options that are not valid are left to :func:`simulate` to name."""
    mode = scenario.simulation.mode if mode is None else mode
    step = float(scenario.simulation.sample_period if sample_period is None else sample_period)
    duration = scenario.simulation.duration if duration is None else duration
    if mode not in STEPPERS or not (np.isfinite(step) and step > 0):
        return
    steps = None
    if isinstance(duration, (int, float)) and not isinstance(duration, bool) and np.isfinite(duration) and duration > 0:
        steps = max(1, int(round(duration / step)))
    stepper = STEPPERS[mode]
    _check_memory([scenario], step, hermite=stepper.interpolation == "hermite",
                  breakpoint_order=getattr(stepper, "breakpoint_order", None) or 0, steps=steps)


def _longest_link(sc: Scenario) -> tuple[float, str]:
    """The longest delay a scenario's buffers keep (s), and the link it is on ("link j -> i",
    agents from 1, "leader link 0 -> i"); packet links count their longest possible delay."""
    net = sc.network
    lead = net.leader
    delays = np.concatenate([net.delay, lead.delay if lead is not None else np.zeros(0)]).astype(float)
    if not sc.ideal_links:
        # the channels are in the same order: follower links, then leader links
        delays = np.maximum(delays, [c.longest_wait for c in sc.channels.channels])
    if delays.size == 0:
        return 0.0, "no link"
    e = int(np.argmax(delays))
    return float(delays[e]), net.link_label(e)


def _walks_into_agents(net, levels: int) -> float:
    """Walks of 1 to ``levels`` links ending at an agent, leader links included as first links."""
    if levels <= 0 or net.num_edges + (0 if net.leader is None else net.leader.to.size) == 0:
        return 0.0
    first = np.bincount(net.to, minlength=net.n).astype(float)          # walks of one link
    if net.leader is not None:
        first += np.bincount(net.leader.to, minlength=net.n)
    total, count = 0.0, first
    for level in range(levels):
        total += float(count.sum())
        if level + 1 < levels:
            count = np.bincount(net.to, weights=count[net.frm], minlength=net.n)   # one link more
    return total


def default_divergence_bound(scenarios: Sequence[Scenario], duration: float) -> float:
    """The default bound: :data:`DIVERGENCE_FACTOR` times the run's own scale.

    The state scale is the largest of 1, the initial states, the distance the agents can travel
    at their initial speeds (max |q̇_i(0)| x duration: q grows like v̄ t and |v̄| <= max |q̇_i(0)|)
    and the leader's |q_L(0)| + |q̇_L| x duration. Torques and estimates scale with it times the
    largest gain or model parameter (τ = Y â - K s), so the bound is the product: large but valid
    states, heavy robots or stiff gains never count as divergence, while a divergence (growing
    exponentially) still crosses it within a few time constants.
    """
    scale, gains = 1.0, 1.0
    for sc in scenarios:
        q0, qd0 = np.abs(sc.q0), np.abs(sc.qdot0)
        scale = max(scale, float(q0.max(initial=0.0)), float(qd0.max(initial=0.0)) * max(1.0, duration),
                    abs(sc.controller.ahat0))
        lead = sc.network.leader
        if lead is not None:
            scale = max(scale, float(np.abs(lead.position).max() + np.abs(lead.velocity).max() * max(1.0, duration)))
        params = max((float(np.abs(mod.parameters).max()) for mod in set(sc.models)), default=1.0)
        gains = max(gains, abs(sc.controller.K), abs(sc.controller.k), params)
    return DIVERGENCE_FACTOR * scale * gains


def _positive_whole(name: str, value) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < 1:
        raise ValueError(f"{name} must be a whole number >= 1, got {value!r}")
    return int(value)


def _leader_as_agent(sc: Scenario) -> Scenario:
    """``sc`` with its leader as agent n + 1: a double integrator that hears nobody, so that the
    baseline laws (u = 0 without links) keep it at q_L(0) + q̇_L t exactly, and whose links to
    the agents are ordinary links. The laws' sums of an agent's own delayed signal then include
    its leader link, u_i = ... + a_i0 [(q_L - q_i) + beta (q̇_L - q̇_i)](t - T_i0), with the same
    history before T_i0 as the leader's links have (zero, or the value at t = 0)."""
    net, lead = sc.network, sc.network.leader
    n = net.n
    grown = Network.from_arrays(
        n + 1, np.concatenate([net.to, lead.to]) + 1, np.concatenate([net.frm, np.full(lead.to.size, n)]) + 1,
        np.concatenate([net.w, lead.w]), np.concatenate([net.b, lead.b]), np.concatenate([net.delay, lead.delay]),
        dof=net.dof, name=net.name)
    return dataclasses.replace(sc, network=grown, models=(*sc.models, DoubleIntegrator()),
                               q0=np.vstack([sc.q0, lead.position[None, :]]),
                               qdot0=np.vstack([sc.qdot0, lead.velocity[None, :]]))


def _followers(run: SimulationResult, sc: Scenario) -> SimulationResult:
    """The run of :func:`_leader_as_agent` as a run of ``sc``: its agents, and the leader's q."""
    n = sc.network.n
    keep = (lambda a: None if a is None else a[:, :n])   # noqa: E731
    return dataclasses.replace(run, scenario_name=sc.name, q=keep(run.q), qdot=keep(run.qdot), v=keep(run.v),
                               tau=keep(run.tau), ahat=keep(run.ahat), leader_q=run.q[:, n])


# one BLAS thread throughout: the step's products are small or one long vector at a time (the
# divergence test's dot of 40,000 entries took 8 ms with the default threads, 13 us with one, on
# a busy 2-core machine)
@single_blas_thread()
def simulate(scenario_or_sequence, *, mode: str | None = None, sample_period: float | None = None,
             duration: float | None = None, record_every: int | None = None, progress: bool = False,
             substeps: int = 1, divergence_bound: float | None = None, protocol: str | type = "paper",
             seed: int | None = None, breakpoint_order: int | None = None):
    """Simulate the networked closed loop: the paper's protocol (eqs. 4, 6; 21, 23 with a leader)
    and each agent's tracking controller (eqs. 10-11, or Remark 3 for double integrators).

    Parameters
    ----------
    scenario_or_sequence : Scenario or sequence of Scenario
        A sequence runs as ONE vectorised integration (disjoint union of the networks) and
        returns one result per scenario, in order. Scenarios of a batch must share dof, mode,
        step and duration (after the overrides below).
    mode : "sampled" or "continuous", optional
        The stepper (:data:`steppers.STEPPERS`). Default: the scenario's ``simulation.mode``.
    sample_period : float, optional
        h (s): the sample period (sampled) or the RK4 step (continuous, must be <= the smallest
        delay). Default: the scenario's ``simulation.sample_period``.
    duration : float, optional
        Simulated time (s), rounded to a whole number of steps (at least one: a duration shorter
        than the step is refused). Default: the scenario's.
    record_every : int, optional
        Record every this many steps (and the last). Default: ceil(steps / 2000).
    progress : bool
        A tqdm bar on stderr.
    substeps : int
        RK4 steps of the plant per sample (sampled mode).
    divergence_bound : float, optional
        |state| or |τ| beyond it (or non-finite) raises :class:`SimulationDiverged`. Default:
        relative to the run's own scale (:func:`default_divergence_bound`).
    protocol : str or Protocol subclass
        The consensus protocol: a key of :data:`protocol.PROTOCOLS` (default ``"paper"``, eqs.
        4, 6) or a :class:`protocol.Protocol` subclass.
    seed : int, optional
        Seeds the links' random draws (delays, losses) of every scenario of the batch instead of
        each scenario's own seed (:attr:`channels.LinkChannels.seed`, default 0).
    breakpoint_order : 0, 1 or 2, optional
        Continuous mode: the highest order of input breakpoints a step is split at (see
        :class:`steppers.ContinuousStepper`). The default, 2, keeps the scheme fourth order for
        any delays. 1 leaves the kinks in second derivatives of the inputs inside steps: each
        adds an error O(h^3), so the run is third order, but the first few delays of a large
        network, where most steps are split, take about half the time (10,000 double
        integrators with the constant history, h = 0.1: 6.6 s instead of 13 s, the same
        error within 4 % at h = 0.1 to 0.04).

    Links. A scenario's :attr:`Scenario.channels` say what each link does
    (:mod:`simulation.channels`). The paper's links (constant delays) run as before; in sampled
    mode, links with time-varying delays, losses or receiver buffers deliver samples
    (:mod:`simulation.packets`) and the result records what they delivered
    (:attr:`SimulationResult.links`). Continuous mode integrates constant delays only: it runs
    the paper's links and buffers that cover their delays without losses (exactly the constant
    virtual delay, Remark 1), and refuses other links. The compensation term of eq. (6)/(23)
    always uses the links' assumed delays.

    Returns
    -------
    SimulationResult, or a list of them for a sequence.

    Raises
    ------
    SimulationDiverged
        Naming the agent, quantity, time and the step that would be stable.
    ValueError
        Options that cannot be used (e.g. a continuous step above the smallest delay).
    """
    single = isinstance(scenario_or_sequence, Scenario)
    scenarios = [scenario_or_sequence] if single else list(scenario_or_sequence)
    if not scenarios or not all(isinstance(sc, Scenario) for sc in scenarios):
        raise TypeError("simulate takes a Scenario or a non-empty sequence of Scenario")

    def common(name, override, get):
        if override is not None:
            return override
        values = {get(sc) for sc in scenarios}
        if len(values) != 1:
            raise ValueError(f"the scenarios of a batch have different {name} {sorted(values)}; pass {name}=")
        return values.pop()

    mode = common("mode", mode, lambda sc: sc.simulation.mode)
    if mode not in STEPPERS:
        raise ValueError(f"mode must be one of {tuple(STEPPERS)}, got {mode!r}")
    split_order = getattr(STEPPERS[mode], "breakpoint_order", None)
    if breakpoint_order is not None:
        if split_order is None:
            raise ValueError(f"breakpoint_order applies to continuous mode only (this run is {mode!r})")
        if isinstance(breakpoint_order, bool) or breakpoint_order not in (0, 1, 2):
            raise ValueError(f"breakpoint_order must be 0, 1 or 2, got {breakpoint_order!r}")
        split_order = int(breakpoint_order)
    step = float(common("sample_period", sample_period, lambda sc: sc.simulation.sample_period))
    duration = common("duration", duration, lambda sc: sc.simulation.duration)
    if duration is None:
        raise ValueError("the duration is 'auto': choose one from the predicted rates first "
                         "(delaycons.reports.verify.resolve_duration) or pass duration=")
    duration = float(duration)
    if not (np.isfinite(step) and step > 0):
        raise ValueError(f"sample_period must be a finite number > 0, got {step}")
    if not (np.isfinite(duration) and duration > 0):
        raise ValueError(f"duration must be a finite number > 0, got {duration}")
    if step > duration * (1.0 + 1e-12):
        # rounding to whole steps would make it one step: a run longer than asked
        raise ValueError(f"duration = {duration:g} s is shorter than one step (sample_period = {step:g} s)")
    substeps = _positive_whole("substeps", substeps)
    if duration / step > MAX_STEPS:
        raise SimulationTooLarge(f"{duration:g} s at a step of {step:g} s is {duration / step:.3g} steps, more than "
                                 f"the {MAX_STEPS:.0e} a run may take; use a larger sample period or a shorter duration")
    steps = max(1, int(round(duration / step)))
    _check_memory(scenarios, step, hermite=STEPPERS[mode].interpolation == "hermite",
                  breakpoint_order=split_order or 0, steps=steps)
    record_every = _positive_whole("record_every", max(1, -(-steps // DEFAULT_RECORDS)) if record_every is None
                                   else record_every)
    for sc in scenarios:
        if sc.simulation.history not in HISTORIES:
            raise ValueError(f"scenario {sc.name!r}: history must be one of {HISTORIES}, got {sc.simulation.history!r}")
    if seed is not None and (isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0):
        raise ValueError(f"seed must be a whole number >= 0, got {seed!r}")
    if divergence_bound is None:
        bound = default_divergence_bound(scenarios, steps * step)
    else:
        bound = float(divergence_bound)
        if not (np.isfinite(bound) and bound > 0):
            raise ValueError(f"divergence_bound must be a finite number > 0, got {divergence_bound!r}")

    if isinstance(protocol, str):
        if protocol not in PROTOCOLS:
            raise ValueError(f"protocol must be one of {tuple(PROTOCOLS)} or a Protocol subclass, got {protocol!r}")
        protocol = PROTOCOLS[protocol]
    elif not (isinstance(protocol, type) and issubclass(protocol, Protocol)):
        raise TypeError(f"protocol must be a name or a Protocol subclass, got {protocol!r}")
    if protocol.name in BASELINES:
        for sc in scenarios:
            kinds = sorted({m.kind for m in sc.models if m.kind != "double_integrator"})
            if kinds:
                raise ValueError(f"scenario {sc.name!r}: the {protocol.name} law drives double integrators; "
                                 f"its agents include {kinds[0]} (model: {{kind: double_integrator}})")
            if sc.network.leader is not None and sc.channels is not None:
                raise ValueError(f"scenario {sc.name!r}: the {protocol.name} law with a leader runs on the paper's "
                                 "constant links only (the file gives link keys)")
        if any(sc.network.leader is not None for sc in scenarios):
            # the baseline laws read each agent's own signal delayed over its leader link: run the
            # leader as an explicit agent, then hand back the followers and the leader's trajectory
            explicit = [_leader_as_agent(sc) for sc in scenarios]
            runs = simulate(explicit, mode=mode, sample_period=step, duration=duration, record_every=record_every,
                            progress=progress, substeps=substeps, divergence_bound=divergence_bound,
                            protocol=protocol, seed=seed, breakpoint_order=breakpoint_order)
            results = [_followers(run, sc) for run, sc in zip(runs, scenarios)]
            return results[0] if single else results

    started = time.perf_counter()
    loop = ClosedLoop(scenarios, protocol=protocol)
    stepper_cls = STEPPERS[mode]
    histories = np.repeat([sc.simulation.history for sc in scenarios], [sc.network.n for sc in scenarios])
    lines = make_delay_lines(loop, scenarios, step, steps, packets=stepper_cls.packets,
                             interpolation=stepper_cls.interpolation, history=histories[loop.order], seed=seed)
    split = {} if split_order is None else {"breakpoint_order": split_order}
    stepper = stepper_cls(loop, lines, step, steps, substeps=substeps, **split)

    rec_k = np.unique(np.concatenate([np.arange(0, steps + 1, record_every), [steps]]))
    rec_x = np.empty((rec_k.size, loop.layout.width, loop.n))
    rec_tau = np.empty((rec_k.size, loop.m, loop.n))
    x = loop.x0.copy()
    bar = None
    if progress:
        from tqdm import tqdm
        bar = tqdm(total=steps, file=sys.stderr, unit="step", desc="simulate")
    tick = max(1, steps // 100)
    nxt = 0
    # the divergence test: sum x^2 + sum tau^2 < bound^2 implies every |entry| < bound, and is
    # false for any non-finite entry (NaN compares false, an overflow gives inf); only when it
    # fails are the entries compared one by one, so the test is exact in one product per array.
    # It names every overflow of a step at the next test (SimulationDiverged), so numpy's own
    # floating-point warnings would only repeat it on stderr beside that one line: off in the loop.
    flat_x = x.reshape(-1)
    record_at = rec_k.tolist()            # Python ints: compared at every step
    squared = bound * bound
    try:
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            for k in range(steps + 1):
                tau = stepper.evaluate(k, x)
                flat_tau = tau.reshape(-1)
                if not (flat_x.dot(flat_x) + flat_tau.dot(flat_tau) < squared) and not (
                        np.abs(x).max() < bound and np.abs(tau).max() < bound):
                    raise _diverged(loop, stepper, scenarios, x, tau, k * step, bound)
                if k == record_at[nxt]:
                    rec_x[nxt] = x
                    rec_tau[nxt] = tau
                    nxt += 1
                if k == steps:
                    break
                stepper.advance(k, x)
                if bar is not None and k % tick == 0:
                    bar.update(min(tick, steps - bar.n))
            if bar is not None:
                bar.update(steps - bar.n)
    finally:
        if bar is not None:
            bar.close()
    wall = time.perf_counter() - started
    stats = RunStatistics(steps=steps, wall_time=wall, rhs_evaluations=int(stepper.statistics["rhs_evaluations"]),
                          split_steps=int(stepper.statistics.get("split_steps", 0)))
    t = rec_k * step
    results = []
    for s, sc in enumerate(scenarios):
        stats_links = link_statistics(lines, loop, scenarios, s)
        drew = stats_links is not None and sc.channels.random
        settings = RunSettings(mode=mode, step=step, substeps=substeps if mode == "sampled" else 1,
                               duration=steps * step, history=sc.simulation.history,
                               interpolation=lines.interpolation, record_every=record_every,
                               divergence_bound=bound, protocol=loop.protocol.name,
                               seed=(sc.channels.seed if seed is None else int(seed)) if drew else None,
                               breakpoint_order=split_order)
        results.append(_result(loop, s, sc, t, rec_x, rec_tau, settings, stats, stats_links))
    return results[0] if single else results


def _columns_of(loop: ClosedLoop, s: int) -> np.ndarray:
    """State columns of scenario s's agents, in label order."""
    col_of = np.empty(loop.n, dtype=np.int64)
    col_of[loop.order] = np.arange(loop.n)
    return col_of[loop.offsets[s]:loop.offsets[s + 1]]


def _result(loop, s, sc, t, rec_x, rec_tau, settings, stats, links=None) -> SimulationResult:
    cols = _columns_of(loop, s)
    lay = loop.layout
    xs = np.transpose(rec_x[:, :, cols], (0, 2, 1))       # (T, n, width): agent-major for users
    ahat = None
    member = np.zeros(loop.n, dtype=bool)
    member[cols] = True
    widths = [grp.state.stop - grp.state.start for grp in loop.groups
              if grp.state is not None and member[grp.cols].any()]
    if widths and "ahat" in lay:
        block = lay["ahat"]
        ahat = xs[:, :, block.start:block.start + max(widths)]
    leader_q = None
    lead = sc.network.leader
    if lead is not None:
        leader_q = np.asarray(lead.position)[None, :] + t[:, None] * np.asarray(lead.velocity)[None, :]
    return SimulationResult(scenario_name=sc.name, t=t.copy(), q=xs[:, :, lay.q], qdot=xs[:, :, lay.qdot],
                            v=xs[:, :, lay["v"]] if "v" in lay else None, tau=np.transpose(rec_tau[:, :, cols], (0, 2, 1)), ahat=ahat,
                            leader_q=leader_q, settings=settings, statistics=stats, links=links)


def _diverged(loop, stepper, scenarios, x, tau, t, bound) -> SimulationDiverged:
    """The named failure: the first agent and quantity beyond the bound, and the stable step."""
    lay = loop.layout
    blocks = [(name, x[lay[name]]) for name in lay.names] + [("tau", tau)]
    col, name, value = 0, "q", float("nan")
    for name, arr in blocks:
        bad = ~(np.abs(arr) < bound)
        hit = np.flatnonzero(bad.any(axis=0))
        if hit.size:
            col = int(hit[0])
            value = float(arr[:, col][bad[:, col]][0])
            break
    pos = int(loop.order[col])
    s = int(np.searchsorted(loop.offsets, pos, side="right") - 1)
    agent = pos - int(loop.offsets[s]) + 1
    def label_of(column: int) -> int:
        p = int(loop.order[column])
        return p - int(loop.offsets[int(np.searchsorted(loop.offsets, p, side="right") - 1)]) + 1

    h_max, at_col, label, rate = stepper.stable_step()
    values, labels = loop.local_rates()
    if values.min() < 0:
        which, bad = np.unravel_index(int(np.argmin(values)), values.shape)
        hint = (f"agent {label_of(int(bad))} has the negative rate {labels[which, bad]} = {values[which, bad]:.4g} "
                "1/s: its loop is unstable for any step")
    elif stepper.h > h_max:
        hint = (f"the {stepper.name} step h = {stepper.h:g} s is above its stability limit on the undelayed loop, "
                f"h < {stepper.stability:.4g} / max_i({label}) = {h_max:.3g} s ({stepper.method}; agent "
                f"{label_of(at_col)}: {label} = {rate:.4g} 1/s); a step below {h_max:.3g} s would be stable")
    else:
        # that limit counts the undelayed linear rates only: the delayed couplings and the
        # adaptive law (its rate grows with Gamma |Y|^2) can still need a smaller step
        hint = (f"the {stepper.name} step h = {stepper.h:g} s is within its stability limit {h_max:.3g} s on the "
                "undelayed linear loop, which leaves out the delayed couplings and the adaptation (eq. 11): "
                "try a smaller step, and check the gains and the model parameters")
    return SimulationDiverged(agent=agent, t=t, quantity=name, scenario=scenarios[s].name, value=value,
                              step=stepper.h, stable_step=h_max, hint=hint)
