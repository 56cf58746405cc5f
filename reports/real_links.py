"""Real links in the reports: what delay mismatch, time-varying delays, losses and Remark 1's
time-stamped buffers do to a scenario.

Three outputs, one owner each:

* ``check`` / ``analyze``: :func:`check_entries` and :func:`check_lines` give the closed-form
  mismatch prediction (:mod:`analysis.mismatch`) whenever a file gives an ``assumed_delay``;
  :func:`link_warnings` what a reader must know about the links (buffers shorter than their
  delays, with the fraction of late samples).
* ``simulate``: :func:`run_entries` and :func:`run_lines` give what each link delivered
  (delays seen, losses, late and out-of-order samples, the age of the data in use) and the
  run's bias against the constant-delay prediction.
* the report's section "Real links": :func:`study` computes a frozen :class:`RealLinksStudy`
  (the scenario's run, and the same scenario buffered at delays covering every delay and/or
  unbuffered, on the same draws); :func:`section_blocks` and :func:`draw_figures` only read it.

The constant-delay prediction of a run is what the paper's analysis gives for its links'
nominal delays: eq. (5)'s v̄ (gamma of L_b), or q̇_L with a leader; when eq. (6) compensates
with other (assumed) delays, the mismatch closed form's consensus velocity c and steady offsets
delta. Unbuffered time-varying delays and losses have no closed form: the study measures their
velocity bias, position disagreement and convergence against the buffered run.
"""
from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from delaycons.analysis.claims import Claim
from delaycons.analysis.graph import GraphCheck, check_network, constant_history_vbar
from delaycons.analysis.network import Network, NetworkError
from delaycons.simulation.scenario import Scenario
from delaycons.simulation.channels import LinkChannels

# check and analyze read a file's links without loading the simulator or the mismatch closed form
if TYPE_CHECKING:
    from delaycons.analysis.mismatch import MismatchPrediction
    from delaycons.simulation.results import SimulationResult

__all__ = ["FIGURES", "LinkRun", "RealLinksStudy", "TAIL", "applies",
           "check_entries", "check_lines", "constant_prediction", "draw_figures", "link_warnings", "mismatch_of",
           "remark3_channels", "run_entries", "run_lines", "sample_step", "section_blocks", "study"]

#: The final fraction of a run over which steady velocities are averaged.
TAIL = 0.2
#: A run has settled when its velocity disagreement stays below this fraction of its largest.
SETTLED = 1e-2

#: figure name -> caption
FIGURES = {
    "real_links-velocities": "Real links: q̇_i,1(t) of every agent in each run, the constant-delay prediction dashed.",
    "real_links-disagreement": "Real links: position disagreement (max_k of max_i q_i,k - min_i q_i,k, or max |q_i - q_L| "
                               "with a leader) and velocity disagreement over time, per run.",
    "real_links-delays": "Real links: the transport delays each link's samples saw (bar: min..max, dot: mean) and the "
                         "mean age of the sample in use per run (markers); buffers as horizontal ticks.",
    "real_links-offsets": "Delay mismatch: steady offsets delta_i,1 of the closed form against the simulation.",
}


def applies(scenario: Scenario) -> bool:
    """The scenario has any link key beyond the paper's constant delays."""
    return scenario.channels is not None


def link_warnings(scenario: Scenario, step: float | None = None) -> list[str]:
    """The links' warnings (:meth:`LinkChannels.warnings`), each naming its file entry."""
    return [] if scenario.channels is None else scenario.channels.warnings(step)


def sample_step(result: SimulationResult) -> float | None:
    """The run's sample period when its links delivered samples (sampled mode), else None."""
    from delaycons.simulation.steppers import STEPPERS

    return result.settings.step if STEPPERS[result.settings.mode].packets else None


def _vec(x, digits: int = 6) -> str:
    return "—" if x is None else "[" + ", ".join(f"{v:.{digits}g}" for v in np.asarray(x, dtype=float).ravel()) + "]"


def _plain_list(x):
    return None if x is None else np.asarray(x, dtype=float).tolist()


# ---------------------------------------------------------------------- mismatch (check, analyze)
def mismatch_of(scenario: Scenario, observer_velocity=None) -> tuple[MismatchPrediction | None, str]:
    """The mismatch closed form of a scenario whose file gives assumed delays: (prediction, "")
    or (None, why not); (None, "") when no assumed delay is given.

    Leaderless, c and the offsets are built on what the observer reaches: ``observer_velocity``
    when given (a run's own limit, such as a sampled run's), else that of the file's history
    (eq. (5)'s v̄ with zero history, :func:`constant_history_vbar` with a constant one)."""
    ch = scenario.channels
    if ch is None or not ch.has_assumed:
        return None, ""
    net = scenario.network
    if net.leader is None and not scenario.has_initial_qdot:
        return None, "needs the initial velocities (initial.qdot) for v̄"
    from delaycons.analysis.mismatch import mismatch_prediction

    if net.leader is None and observer_velocity is None and scenario.simulation.history == "constant":
        observer_velocity = constant_history_vbar(net, net.gamma("b"), scenario.qdot0)
    try:
        return mismatch_prediction(net, ch.assumed_delay, scenario.qdot0,
                                   assumed_leader_delay=ch.leader_assumed_delay if net.leader is not None else None,
                                   observer_velocity=observer_velocity if net.leader is None else None), ""
    except NetworkError as exc:
        return None, str(exc)


def _mismatch_json(scenario: Scenario, pred: MismatchPrediction | None, note: str) -> dict:
    ch, net = scenario.channels, scenario.network
    lead = net.leader
    links = [{"entry": c.where, "to": int(i) + 1, "from": int(j) + 1, "delay": float(d), "assumed_delay": c.assumed_delay}
             for c, i, j, d in zip(ch.edges, net.to, net.frm, net.delay)]
    if lead is not None:
        links += [{"entry": c.where, "to": int(i) + 1, "from": 0, "delay": float(d), "assumed_delay": c.assumed_delay}
                  for c, i, d in zip(ch.leader, lead.to, lead.delay)]
    out = {"links": links, "note": note,
           "observer_velocity": None, "consensus_velocity": None, "velocity_bias": None,
           "position_disagreement": None, "position_consensus": None, "offsets": None,
           "offsets_reference": "q_i - q_L at steady state" if lead is not None else
           "q_i - c t, up to a common shift fixed by sum_i gamma_w,i delta_i = 0",
           "uses": "c = v̄ (1 + sum gamma_w,i w_ij T̂_ij) / (1 + sum gamma_w,i w_ij T_ij); L_w delta = (1 + sum_j w_ij "
                   "T̂_ij) v̄ - c (1 + sum_j w_ij T_ij); with a leader (L_w + diag w_i0) delta = q̇_L sum (T̂ - T) w"}
    if pred is not None:
        out.update({"observer_velocity": pred.observer_velocity.tolist(),
                    "consensus_velocity": pred.consensus_velocity.tolist(), "velocity_bias": pred.velocity_bias,
                    "position_disagreement": pred.position_disagreement,
                    "position_consensus": pred.position_consensus, "offsets": pred.offsets.tolist()})
    return out


def check_entries(scenario: Scenario) -> dict:
    """Extra keys of ``check --json`` / ``analyze --json``: ``mismatch`` (when the file gives an
    assumed delay) and ``link_warnings`` (when it has link keys)."""
    out = {}
    if scenario.channels is None:
        return out
    pred, note = mismatch_of(scenario)
    if scenario.channels.has_assumed:
        out["mismatch"] = _mismatch_json(scenario, pred, note)
    out["link_warnings"] = link_warnings(scenario, scenario.simulation.sample_period)
    return out


def check_lines(scenario: Scenario) -> list[str]:
    """The mismatch prediction as lines of ``check`` / ``analyze``'s text output."""
    if scenario.channels is None or not scenario.channels.has_assumed:
        return []
    pred, note = mismatch_of(scenario)
    if pred is None:
        return [f"mismatch (assumed delays in eq. 6): {note}"]
    lead = scenario.network.leader is not None
    lines = [f"mismatch (assumed delays in eq. 6): consensus velocity c = {_vec(pred.consensus_velocity, 5)}"
             + ("" if lead else f" (observer v̄ = {_vec(pred.observer_velocity, 5)}, bias {pred.velocity_bias:.3g})")]
    what = "steady tracking error max |q_i - q_L|" if lead else "steady position disagreement"
    lines.append(f"  {what} = {pred.position_disagreement:.4g} "
                 f"({'kept' if pred.position_consensus else 'consensus lost'}; closed form of analysis.mismatch)")
    return lines


# ---------------------------------------------------------------------- one run (simulate)
def constant_prediction(scenario: Scenario, check: GraphCheck | None = None) -> tuple[np.ndarray | None, str]:
    """The consensus velocity the paper's analysis predicts for the scenario's nominal constant
    delays, and what it is (module docstring)."""
    net = scenario.network
    check = check_network(net, scenario.qdot0) if check is None else check
    if net.leader is not None:
        v = check.consensus_velocity
        return (None if v is None else np.asarray(v, dtype=float)), "q̇_L (Corollary 1)"
    if scenario.channels is not None and scenario.channels.mismatched:
        pred, _ = mismatch_of(scenario)
        if pred is not None:
            return pred.consensus_velocity, "c of the mismatch closed form (eq. 6 with the assumed delays)"
    v = check.consensus_velocity
    buffered = scenario.channels is not None and all(c.buffered for c in scenario.channels.channels)
    what = "the buffers' virtual delays" if buffered else "the nominal delays"
    return (None if v is None else np.asarray(v, dtype=float)), f"v̄ of eq. (5) with {what}"


def _disagreement(result: SimulationResult) -> tuple[np.ndarray, np.ndarray]:
    """(T,) velocity and position disagreement: max_k (max_i - min_i), positions against q_L with a leader."""
    vel = (result.qdot.max(axis=1) - result.qdot.min(axis=1)).max(axis=1)
    if result.leader_q is not None:
        pos = np.abs(result.q - result.leader_q[:, None, :]).max(axis=(1, 2))
    else:
        pos = (result.q.max(axis=1) - result.q.min(axis=1)).max(axis=1)
    return vel, pos


@dataclass(frozen=True, eq=False)
class LinkRun:
    """One run of the study and what it reached.

    Attributes
    ----------
    label : str
        "as given", "buffered (covering every delay)" or "unbuffered (latest sample)".
    scenario : Scenario
    result : SimulationResult
    prediction : (m,) array or None
        :func:`constant_prediction` for its links.
    prediction_source : str
    tail_velocity : (m,) array
        Mean of q̇_i over the agents and the last :data:`TAIL` of the run.
    velocity_error : float or None
        max_i,k |q̇_i,k(t_end) - prediction_k|.
    velocity_bias : (m,) array or None
        tail_velocity - prediction.
    velocity_fluctuation : float
        max over the tail of |q̇_i,k - tail_velocity_k|.
    observer_final : (m,) array or None
        Mean over the agents of the observer state v_i(t_end) (eq. 4): where the observer's own
        consensus settled (with time-varying delays its conserved quantity is lost).
    velocity_disagreement, position_disagreement : (T,) arrays
        :func:`_disagreement` along the run.
    settling_time : float or None
        The first time after which the velocity disagreement stays below :data:`SETTLED` times
        its largest value (None: not within the run).
    age_observer, age_velocity : (m,) arrays or None
        A heuristic, not a prediction: eq. (5)'s v̄ and the mismatch closed form's c evaluated as
        if every link delayed by the mean age of the samples its receiver used (leaderless runs
        with packet links only).
    """

    label: str
    scenario: Scenario
    result: SimulationResult
    prediction: np.ndarray | None
    prediction_source: str
    tail_velocity: np.ndarray
    velocity_error: float | None
    velocity_bias: np.ndarray | None
    velocity_fluctuation: float
    observer_final: np.ndarray | None
    velocity_disagreement: np.ndarray
    position_disagreement: np.ndarray
    settling_time: float | None
    age_observer: np.ndarray | None = None
    age_velocity: np.ndarray | None = None

    @classmethod
    def measure(cls, label: str, scenario: Scenario, result: SimulationResult, check: GraphCheck | None = None
                ) -> "LinkRun":
        pred, source = constant_prediction(scenario, check)
        t = result.t
        tail = t >= t[-1] - TAIL * (t[-1] - t[0])
        tail_v = result.qdot[tail].mean(axis=(0, 1))
        vel, pos = _disagreement(result)
        above = np.flatnonzero(vel > SETTLED * vel.max()) if vel.max() > 0 else np.zeros(0, dtype=int)
        settle = float(t[0]) if above.size == 0 else (float(t[above[-1] + 1]) if above[-1] + 1 < t.size else None)
        err = None if pred is None else float(np.abs(result.final_velocity - pred[None, :]).max())
        age_v = age_c = None
        links, net = result.links, scenario.network
        if links is not None and net.leader is None and net.spanning_tree.holds:
            ages = links.age_mean[:net.num_edges]
            if np.all(np.isfinite(ages) & (ages > 0)):
                seen = Network(n=net.n, dof=net.dof, to=net.to, frm=net.frm, w=net.w, b=net.b, delay=ages)
                from delaycons.analysis.mismatch import mismatch_prediction

                at_ages = mismatch_prediction(seen, scenario.channels.assumed_delay, scenario.qdot0)
                age_v, age_c = at_ages.observer_velocity, at_ages.consensus_velocity
        return cls(label=label, scenario=scenario, result=result, prediction=pred, prediction_source=source,
                   tail_velocity=tail_v, velocity_error=err, velocity_bias=None if pred is None else tail_v - pred,
                   velocity_fluctuation=float(np.abs(result.qdot[tail] - tail_v).max()),
                   observer_final=None if result.v is None else result.v[-1].mean(axis=0),
                   velocity_disagreement=vel, position_disagreement=pos, settling_time=settle,
                   age_observer=age_v, age_velocity=age_c)

    def as_json(self) -> dict:
        links = self.result.links
        return {"label": self.label, "prediction": _plain_list(self.prediction),
                "prediction_source": self.prediction_source, "tail_velocity": self.tail_velocity.tolist(),
                "velocity_bias": _plain_list(self.velocity_bias),
                "velocity_bias_max": None if self.velocity_bias is None else float(np.abs(self.velocity_bias).max()),
                "velocity_error": self.velocity_error, "velocity_fluctuation": self.velocity_fluctuation,
                "observer_final": _plain_list(self.observer_final),
                "velocity_disagreement_end": float(self.velocity_disagreement[-1]),
                "position_disagreement_end": float(self.position_disagreement[-1]),
                "settling_time": self.settling_time, "seed": self.result.settings.seed,
                "heuristic_at_mean_ages": None if self.age_velocity is None else {
                    "observer_velocity": self.age_observer.tolist(), "consensus_velocity": self.age_velocity.tolist()},
                "links": None if links is None else links.to_list()}


def run_entries(result: SimulationResult, scenario: Scenario, check: GraphCheck | None = None) -> dict:
    """Extra keys of ``simulate --json`` for a scenario with link keys: ``links`` (what each
    link delivered, or None when every link was the paper's), ``link_bias`` (the run against
    the constant-delay prediction), ``link_warnings`` and, with assumed delays, ``mismatch``."""
    if not applies(scenario):
        return {}
    run = LinkRun.measure("as given", scenario, result, check)
    doc = run.as_json()
    out = {"links": doc.pop("links"), "link_bias": doc,
           "link_warnings": link_warnings(scenario, sample_step(result))}
    if scenario.channels.has_assumed:
        pred, note = mismatch_of(scenario)
        out["mismatch"] = _mismatch_json(scenario, pred, note)
    return out


def run_lines(result: SimulationResult, scenario: Scenario, check: GraphCheck | None = None) -> list[str]:
    """``simulate``'s text lines about the links: per link what it delivered, and the bias."""
    if not applies(scenario):
        return []
    run = LinkRun.measure("as given", scenario, result, check)
    lines = []
    links = result.links
    if links is not None:
        lines.append("links (delays seen: min/mean/max s; samples sent, lost, late, discarded out of order; "
                     "mean age of the sample in use):")
        for e in range(links.receiver.size):
            lines.append(f"  {links.entry[e]} {links.sender[e]}->{links.receiver[e]} {links.policy[e]}: "
                         f"{links.delay_min[e]:.4g}/{links.delay_mean[e]:.4g}/{links.delay_max[e]:.4g}; "
                         f"{links.sent[e]} sent, {links.lost[e]} lost, {links.late[e]} late, "
                         f"{links.discarded[e]} discarded; age {links.age_mean[e]:.4g} s")
    if run.prediction is not None:
        lines.append(f"constant-delay prediction {_vec(run.prediction, 5)} ({run.prediction_source}); mean velocity "
                     f"over the last {TAIL:.0%} {_vec(run.tail_velocity, 5)}, bias {_vec(run.velocity_bias, 3)}")
    lines.append(f"position disagreement at t_end {run.position_disagreement[-1]:.3e}; velocity disagreement "
                 f"{run.velocity_disagreement[-1]:.3e}")
    return lines


# ---------------------------------------------------------------------- the report's section
@dataclass(frozen=True, eq=False)
class RealLinksStudy:
    """The section "Real links" of one scenario, computed once.

    Attributes
    ----------
    scenario : Scenario
    mismatch : MismatchPrediction or None
        The closed form, when the file gives assumed delays.
    mismatch_note : str
        Why there is none although assumed delays are given.
    offsets_measured : (n, m) array or None
        The run's steady offsets in the closed form's normalisation (q_i - sum_j gamma_w,j q_j,
        or q_i - q_L), when the closed form applies to the run.
    runs : tuple of LinkRun
        The scenario as given first, then its buffered and/or unbuffered variants (same draws).
    claims : tuple of Claim
        Statement "Remark 1", path "simulation".
    conclusion : str
        One line.
    warnings : tuple of str
    notes : tuple of str
    """

    scenario: Scenario
    mismatch: MismatchPrediction | None
    mismatch_note: str
    offsets_measured: np.ndarray | None
    runs: tuple[LinkRun, ...]
    claims: tuple[Claim, ...]
    conclusion: str
    warnings: tuple[str, ...]
    notes: tuple[str, ...]

    def run(self, label: str) -> LinkRun | None:
        return next((r for r in self.runs if r.label == label), None)

    def as_json(self) -> dict:
        m = self.mismatch
        return {"conclusion": self.conclusion, "warnings": list(self.warnings), "notes": list(self.notes),
                "mismatch": None if m is None else {
                    "consensus_velocity": m.consensus_velocity.tolist(),
                    "observer_velocity": m.observer_velocity.tolist(),
                    "position_disagreement": m.position_disagreement, "offsets": m.offsets.tolist(),
                    "offsets_measured": _plain_list(self.offsets_measured)},
                "runs": [r.as_json() for r in self.runs], "claims": [c.as_dict() for c in self.claims]}


AS_GIVEN, BUFFERED, UNBUFFERED = "as given", "buffered (covering every delay)", "unbuffered (latest sample)"
REFERENCE = "constant delays T̄, nothing lost (reference)"


def remark3_channels(scenario: Scenario) -> LinkChannels | None:
    """The channels a continuous-mode companion run (e.g. Remark 3's) can integrate: the paper's
    links at the nominal delays, with the same assumed delays (None for the paper's links)."""
    return None if scenario.channels is None else scenario.channels.nominal()


def _runnable(channels: LinkChannels, mode_packets: bool) -> bool:
    return mode_packets or all(c.constant_equivalent for c in channels.channels)


def _measured_offsets(scenario: Scenario, result: SimulationResult) -> np.ndarray:
    q = np.asarray(result.q[-1])
    if result.leader_q is not None:
        return q - result.leader_q[-1][None, :]
    return q - scenario.network.gamma("w") @ q


def study(scenario: Scenario, result: SimulationResult, check: GraphCheck | None = None, *,
          progress: bool = False) -> RealLinksStudy | None:
    """The section "Real links" of a scenario with link keys (None without any).

    Parameters
    ----------
    scenario : Scenario
    result : SimulationResult
        ``simulate(scenario)``: the scenario as given.
    check : GraphCheck, optional
        ``check_network(scenario.network, scenario.qdot0)``.
    progress : bool
        Progress bars of the extra runs on stderr.

    The extra runs, on the same draws (the seed and the links fix them), when some link is not
    the paper's: the scenario with every link buffered at the smallest whole number of samples
    covering its largest delay and compensated with it (Remark 1); with every link unbuffered
    (latest sample); and, as the reference of what buffering can reach, the paper's links at
    those virtual delays T̄ without losses. Each is run when it differs from the scenario as
    given and its mode can run it.
    """
    if not applies(scenario):
        return None
    ch = scenario.channels
    from delaycons.simulation.integrate import simulate   # the simulator only where a run is made
    from delaycons.simulation.steppers import STEPPERS

    from .judge import judge_convergence, numerical_floor
    check = check_network(scenario.network, scenario.qdot0) if check is None else check
    mode_packets = STEPPERS[result.settings.mode].packets
    step = result.settings.step
    runs = [LinkRun.measure(AS_GIVEN, scenario, result, check)]
    notes = []
    if not ch.ideal:
        covering = ch.covering_buffers(step)
        for label, variant in ((BUFFERED, covering), (UNBUFFERED, ch.unbuffered()), (REFERENCE, covering.nominal())):
            if variant == ch:
                continue
            if not _runnable(variant, mode_packets):
                notes.append(f"The {label} run needs sampled mode (its links deliver samples); not run.")
                continue
            sc = scenario.with_channels(variant, name=f"{scenario.name} ({label})")
            runs.append(LinkRun.measure(label, sc, simulate(sc, progress=progress, mode=result.settings.mode,
                                                            sample_period=step, duration=result.settings.duration)))
    for r in runs:
        links = r.result.links
        if links is None:
            continue
        latest = np.array([p == "latest" for p in links.policy]) & (links.sent > links.lost)
        if latest.any():
            notes.append(
                f"{r.label}: a receiver that uses the newest sample sees that sample's age, not the mean transport "
                f"delay: over its {int(latest.sum())} unbuffered links the mean age in use was "
                f"{float(links.age_mean[latest].mean()):.3g} s, the samples' mean delay "
                f"{float(links.delay_mean[latest].mean()):.3g} s and the compensation assumed "
                f"{float(links.assumed_delay[latest].mean()):.3g} s.")
    pred, note = mismatch_of(scenario)
    closed_form_applies = pred is not None and all(c.constant_equivalent for c in ch.channels)
    offsets = _measured_offsets(scenario, result) if closed_form_applies else None
    if pred is not None and not closed_form_applies:
        notes.append("The mismatch closed form assumes constant delays; some links of this scenario vary or lose "
                     "samples, so it is shown as the constant-delay reference only.")
    claims = []
    given = runs[0]
    # the mismatch closed form on the scenario's own run is judged with the paper's claims
    # (reports.verify judges q̇_i -> c and the offsets -> delta when every delay is constant)
    buffered = next((r for r in runs if r.scenario.channels is not None
                     and _covers(r.scenario.channels, step if mode_packets else None)), None)
    if buffered is not None and buffered.prediction is not None and not buffered.scenario.channels.mismatched:
        res = buffered.result
        lossy = any(c.loss > 0 for c in buffered.scenario.channels.channels)
        where = (f"{res.settings.mode} run with every link buffered at its largest delay"
                 + (" (losses held through)" if lossy else "") + f", t_end = {float(res.t[-1]):g} s")
        steps = int(round(float(res.t[-1]) / res.settings.step))
        quarter = int(np.searchsorted(res.t, 0.75 * res.t[-1]))
        e_v = np.abs(res.qdot - buffered.prediction[None, None, :]).max(axis=(1, 2))
        floor_v = numerical_floor(float(np.abs(res.qdot[-1]).max()), steps, mode=res.settings.mode,
                                  step=res.settings.step, fastest=None, initial=float(e_v[0]))
        conv = judge_convergence(res.t, e_v, floor=floor_v,
                                 settled_scale=float(np.abs(res.qdot[-1] - res.qdot[quarter]).max()))
        claims.append(Claim("Remark 1", "buffered links reach eq. (5)'s v̄ with the virtual delays", "simulation",
                            where, conv.error_end, "<=", conv.level, conv.verdict,
                            detail=f"{conv.reason}; v̄(T̄) = {_vec(buffered.prediction)}", decide=conv.decide))
        e_p = buffered.position_disagreement
        floor_p = numerical_floor(float(np.abs(res.q[-1]).max()), steps, mode=res.settings.mode,
                                  step=res.settings.step, fastest=None, initial=float(e_p[0]))
        conv = judge_convergence(res.t, e_p, floor=floor_p)
        claims.append(Claim("Remark 1", "buffered links keep position consensus" if res.leader_q is None else
                            "buffered links track the leader", "simulation", where, conv.error_end, "<=", conv.level,
                            conv.verdict, detail=conv.reason, decide=conv.decide))
        if res.links is not None:
            late = int(res.links.late.sum())
            claims.append(Claim.judged("Remark 1", "every sample reached its buffer on time", "simulation", where,
                                       late, "<=", 0, f"{late} late samples of {int(res.links.sent.sum())} sent"))
    return RealLinksStudy(scenario=scenario, mismatch=pred, mismatch_note=note, offsets_measured=offsets,
                          runs=tuple(runs), claims=tuple(claims),
                          conclusion=_conclusion(runs, pred, offsets, given),
                          warnings=tuple(link_warnings(scenario, step if mode_packets else None)), notes=tuple(notes))


def _spread(offsets: np.ndarray, leader: bool) -> float:
    """max |delta| with a leader (tracking error), else max_k (max_i delta - min_i delta)."""
    return float(np.abs(offsets).max()) if leader else float((offsets.max(axis=0) - offsets.min(axis=0)).max())


def _covers(channels: LinkChannels, step: float | None = None) -> bool:
    """Every link is buffered and no delay of its process exceeds the buffer; in a sampled run
    with period ``step`` (s), every buffer is also a whole number of samples (one off the grid
    plays later than its virtual delay, which eq. (6) compensates: a mismatch, not Remark 1's
    known delay)."""
    if step is not None and channels.as_sampled(step) != channels:
        return False
    return all(c.buffered and c.late_fraction == 0.0 for c in channels.channels)


def _conclusion(runs: Sequence[LinkRun], pred: MismatchPrediction | None, offsets, given: LinkRun) -> str:
    parts = []
    if pred is not None:
        lead = given.result.leader_q is not None
        if offsets is not None:
            measured = _spread(offsets, lead)
            if lead:
                effect = "keeps q̇_L and leaves a steady tracking error"
            else:
                effect = (f"moves the consensus velocity from v̄ = {_vec(pred.observer_velocity, 4)} to c = "
                          f"{_vec(pred.consensus_velocity, 4)} (simulated {_vec(given.tail_velocity, 4)}) and leaves "
                          "steady position offsets")
            parts.append(f"compensating with the assumed delays {effect} of {pred.position_disagreement:.3g} "
                         f"(simulated {measured:.3g})")
        else:
            parts.append(f"with constant delays the assumed delays would give c = {_vec(pred.consensus_velocity, 4)} "
                         f"and offsets of {pred.position_disagreement:.3g}")
    buffered = next((r for r in runs if r.label == BUFFERED or (r.label == AS_GIVEN and r.scenario.channels is not None
                                                               and _covers(r.scenario.channels,
                                                                           sample_step(r.result)))), None)
    unbuffered = next((r for r in runs if r.label == UNBUFFERED or (r.label == AS_GIVEN and r is not buffered
                                                                   and r.scenario.channels is not None
                                                                   and not r.scenario.channels.ideal)), None)
    if buffered is not None and buffered.velocity_error is not None:
        reference = next((r for r in runs if r.label == REFERENCE), None)
        against = ("" if reference is None or reference.velocity_error is None else
                   f" (the paper's links at T̄: {reference.velocity_error:.1e} and {reference.position_disagreement[-1]:.1e})")
        parts.append(f"buffering every link at its largest delay (Remark 1) reaches v̄(T̄) = "
                     f"{_vec(buffered.prediction, 4)} within {buffered.velocity_error:.1e} with position disagreement "
                     f"{buffered.position_disagreement[-1]:.1e}{against}")
    if unbuffered is not None and unbuffered is not buffered and unbuffered.velocity_bias is not None:
        parts.append(f"{'the unbuffered links' if unbuffered.label == UNBUFFERED else 'the links as given'} settle at "
                     f"{_vec(unbuffered.tail_velocity, 4)} (bias {float(np.abs(unbuffered.velocity_bias).max()):.2g} "
                     f"against {_vec(unbuffered.prediction, 4)}, {unbuffered.prediction_source}) with position "
                     f"disagreement {unbuffered.position_disagreement[-1]:.2g}")
    if not parts:
        return "The links behave as the paper's constant delays."
    text = "; ".join(parts)
    return text[0].upper() + text[1:] + "."


def section_blocks(s: RealLinksStudy, *, heading: Callable, paragraph: Callable, table: Callable,
                   figure: Callable) -> list:
    """The section's blocks, built with the renderer's constructors: ``heading(level, text)``,
    ``paragraph(text)``, ``table(header, rows, verdict_column)`` and ``figure(name, caption)``
    (a figure of :func:`draw_figures` by name)."""
    out = [heading(3, "Real links"), paragraph(s.conclusion)]
    for w in s.warnings:
        out.append(paragraph(f"Warning: {w}"))
    rows = []
    for c in s.scenario.channels.channels:
        rows.append((c.where, c.process.describe(), f"{c.loss:g}", c.receiver.describe(), f"{c.assumed_delay:g}",
                     f"{c.nominal_delay:g}"))
    out.append(table(("link", "delay", "loss", "receiver", "assumed delay (s)", "nominal delay (s)"), tuple(rows), None))
    if s.mismatch is not None:
        m = s.mismatch
        lead = s.scenario.network.leader is not None
        rows = [("consensus velocity", _vec(m.consensus_velocity), _vec(s.runs[0].tail_velocity)),
                ("position disagreement" if not lead else "steady tracking error",
                 f"{m.position_disagreement:.4g}",
                 "—" if s.offsets_measured is None else f"{_spread(s.offsets_measured, lead):.4g}")]
        if not lead:
            rows.insert(0, ("observer velocity v̄ (eq. 5)", _vec(m.observer_velocity),
                            _vec(s.runs[0].result.v[-1].mean(axis=0))))
        out.append(paragraph("Delay mismatch: eq. (6) compensates with the assumed delays T̂ while the links delay by T. "
                             "Closed form (analysis.mismatch): c = v̄ (1 + sum gamma_w,i w_ij T̂_ij) / (1 + sum gamma_w,i "
                             "w_ij T_ij), L_w delta = (1 + sum_j w_ij T̂_ij) v̄ - c (1 + sum_j w_ij T_ij)."))
        out.append(table(("quantity", "closed form", "simulated"), tuple(rows), None))
        if s.offsets_measured is not None:
            out.append(figure("real_links-offsets", FIGURES["real_links-offsets"]))
    rows = []
    for r in s.runs:
        links = r.result.links
        rows.append((r.label, _vec(r.prediction, 5), r.prediction_source, _vec(r.observer_final, 5),
                     _vec(r.tail_velocity, 5),
                     "—" if r.velocity_bias is None else f"{float(np.abs(r.velocity_bias).max()):.2e}",
                     f"{r.velocity_fluctuation:.2e}", f"{r.position_disagreement[-1]:.2e}",
                     "not within the run" if r.settling_time is None else f"{r.settling_time:.3g}",
                     "—" if links is None else f"{int(links.lost.sum())} / {int(links.late.sum())} / "
                                               f"{int(links.discarded.sum())}"))
    out.append(table(("run", "constant-delay prediction", "source", "observer v_i(t_end), mean",
                      f"mean q̇ over the last {TAIL:.0%}",
                      "max |bias|", "fluctuation", "position disagreement at t_end", "settling time (s)",
                      "lost / late / out of order"), tuple(rows), None))
    rows = [(r.label, _vec(r.age_observer, 5), _vec(r.observer_final, 5), _vec(r.age_velocity, 5),
             _vec(r.tail_velocity, 5)) for r in s.runs if r.age_velocity is not None and r.result.links is not None
            and any(p == "latest" for p in r.result.links.policy)]
    if rows:
        out.append(paragraph("Unbuffered links have no closed form. A heuristic that explains much of their bias: "
                             "the constant-delay formulas (eq. 5 for the observer, the mismatch closed form for the "
                             "velocities, with the assumed delays of eq. 6) evaluated at the mean age of the samples "
                             "each receiver used, which the run measured."))
        out.append(table(("run", "v̄ at the mean ages", "observer v_i(t_end), mean", "c at the mean ages",
                          f"mean q̇ over the last {TAIL:.0%}"), tuple(rows), None))
    out.append(figure("real_links-velocities", FIGURES["real_links-velocities"]))
    out.append(figure("real_links-disagreement", FIGURES["real_links-disagreement"]))
    if any(r.result.links is not None for r in s.runs):
        out.append(figure("real_links-delays", FIGURES["real_links-delays"]))
    if s.claims:
        out.append(table(("claim", "statement", "method", "measured", "tolerance", "result"),
                         tuple((c.statement, c.claim, c.method, c.detail, c.requirement, c.verdict.value)
                               for c in s.claims), 5))
    for note in s.notes:
        out.append(paragraph(note))
    return out


def draw_figures(s: RealLinksStudy) -> dict:
    """name -> matplotlib Figure of the section (:data:`FIGURES`); the caller encodes and closes them."""
    from .figures import RC  # noqa: I001 - first: it selects the Agg backend

    import matplotlib.pyplot as plt

    figs = {}
    with plt.rc_context(RC):
        fig, axes = plt.subplots(len(s.runs), 1, figsize=(7.0, 2.3 * len(s.runs) + 0.6), sharex=True, squeeze=False)
        for ax, r in zip(axes[:, 0], s.runs):
            res = r.result
            ax.plot(res.t, res.qdot[:, :, 0], lw=0.8)
            if r.prediction is not None:
                ax.axhline(r.prediction[0], color="k", ls="--", lw=1.0, label=f"prediction {r.prediction[0]:.4g}")
                ax.legend(loc="upper right")
            ax.set_ylabel("q̇_i,1 (rad/s)")
            ax.set_title(r.label)
        axes[-1, 0].set_xlabel("t (s)")
        fig.tight_layout()
        figs["real_links-velocities"] = fig

        fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(9.0, 3.4))
        for r in s.runs:
            t = r.result.t
            ax1.semilogy(t, np.maximum(r.position_disagreement, 1e-16), lw=1.0, label=r.label)
            ax2.semilogy(t, np.maximum(r.velocity_disagreement, 1e-16), lw=1.0, label=r.label)
        if s.mismatch is not None:
            ax1.axhline(s.mismatch.position_disagreement, color="k", ls=":", lw=1.0, label="mismatch closed form")
        ax1.set_title("position disagreement")
        ax2.set_title("velocity disagreement")
        for ax in (ax1, ax2):
            ax.set_xlabel("t (s)")
            ax.legend()
        fig.tight_layout()
        figs["real_links-disagreement"] = fig

        with_links = [r for r in s.runs if r.result.links is not None]
        if with_links:
            ref = with_links[0].result.links
            x = np.arange(ref.receiver.size)
            fig, ax = plt.subplots(figsize=(max(5.0, 0.5 * x.size + 2.0), 3.4))
            ax.vlines(x, ref.delay_min, ref.delay_max, color="#888888", lw=4, alpha=0.6, label="delays seen (min..max)")
            ax.plot(x, ref.delay_mean, "o", color="#444444", ms=4, label="mean delay")
            markers = ("s", "^", "v", "D")
            for k, r in enumerate(with_links):
                links = r.result.links
                ax.plot(x + 0.12 * (k + 1), links.age_mean, markers[k % len(markers)], ms=5,
                        label=f"mean age in use: {r.label}")
                ax.plot(x + 0.12 * (k + 1), links.virtual_delay, "_", ms=14, mew=2, color=f"C{k}")
            ax.set_xticks(x, [f"{j}->{i}" for i, j in zip(ref.receiver, ref.sender)], rotation=60, fontsize=7)
            ax.set_ylabel("delay (s)")
            ax.legend(fontsize=6)
            fig.tight_layout()
            figs["real_links-delays"] = fig

        if s.mismatch is not None and s.offsets_measured is not None:
            n = s.scenario.network.n
            fig, ax = plt.subplots(figsize=(max(4.0, 0.4 * n + 2.0), 3.0))
            idx = np.arange(1, n + 1)
            ax.bar(idx - 0.2, s.mismatch.offsets[:, 0], width=0.4, label="closed form")
            ax.bar(idx + 0.2, s.offsets_measured[:, 0], width=0.4, label="simulated (t_end)")
            ax.set_xlabel("agent")
            ax.set_ylabel("delta_i,1")
            ax.legend()
            fig.tight_layout()
            figs["real_links-offsets"] = fig
    return figs
