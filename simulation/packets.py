"""Packet delay lines: links that deliver samples with their own delays, losses and a receiver.

In sampled mode every agent transmits its signals z_j(t_k) (q, q̇, v) at the sample instants
t_k = k h. On a packet link (:mod:`simulation.channels`) the sample sent at t_k travels with
its delay d_k, is lost with probability p, and becomes *usable* by the receiver at

* the first sample instant at or after t_k + d_k (``latest`` receiver), or
* the first sample instant at or after t_k + D (``buffer`` of virtual delay D), if d_k <= D;
  otherwise never (a late sample counts as lost).

At each sample instant the receiver uses the newest usable sample (the largest send time) and
holds it until a newer one becomes usable; before the first one it delivers the link's history
(zero, or the sender's value at t = 0). Taking the newest by send time means a sample that
arrives after a newer one was used is discarded: what a receiver uses never moves backwards.
A buffer whose D is a whole number of samples and that receives every sample on time is
therefore exactly a constant delay D (the paper's link, read on the grid).

Implementation, with no Python loop over links in a step: the delays and losses of the
samples are drawn for blocks of up to :data:`BLOCK` sample instants at once (per scenario, two
generators seeded from its seed: one for delays, one for losses, each drawing a (samples,
links) array, so a link's k-th sample gets the same numbers whatever the block size). Each
sample sent is written into a ring of "arrivals" indexed by the instant it becomes usable,
keeping the largest send index per (instant, link); at each instant the ring's row is merged
into each link's newest index with one ``np.maximum``-like comparison, and only the links whose
newest sample changed gather its values from the ring of transmitted samples. The link sums are
then a few matrix products, as for constant delays. Links of the batch that are the paper's
(constant delay, nothing lost, no buffer) stay in a :class:`ConstantDelayLines`.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
import scipy.sparse as sp

from .channels import DELAY_PROCESSES, ON_TIME_TOL, Channel, LinkChannels
from .links import DENSE_LIMIT, HISTORIES, WHOLE_STEP_TOL, ConstantDelayLines, DelayLines, LinkSet, SumSpec
from .results import LinkStatistics

__all__ = ["BLOCK", "BLOCK_ELEMENTS", "PacketDelayLines", "link_statistics", "make_delay_lines"]

#: At most this many sample instants have their delays and losses drawn at once.
BLOCK = 256
#: ... and fewer on large networks, so that a block's (instants, links) arrays stay in cache.
BLOCK_ELEMENTS = 1 << 17


def _lags(delay: np.ndarray, step: float) -> np.ndarray:
    """The whole number of steps after which a delay (s) has passed: ceil(d / h), with d / h
    within the grid tolerance (relative, and absolute below one step) of a whole number counted
    as that number (arrived on the instant)."""
    ratio = np.multiply(delay, (1.0 - WHOLE_STEP_TOL) / step)
    ratio -= WHOLE_STEP_TOL
    return np.ceil(ratio, out=ratio).astype(np.int64)


@dataclass
class _SumGroup:
    """Consecutive link sums read from one source with one weight: one matrix product."""

    source: str                # "sender" or "receiver"
    weight: str                # "w" or "b"
    rows: np.ndarray | slice   # transmitted rows read
    out: slice                 # rows of the sums array written
    matrix: object             # (N, P) receiver x packet link, weights folded in (dense or CSR)


class PacketDelayLines(DelayLines):
    """Delay lines of a sampled batch with packet links (module docstring).

    Parameters
    ----------
    links : LinkSet
        The batch's links (the disjoint union of its networks).
    sums : sequence of SumSpec
        The protocol's link sums.
    step : float
        The sample period h (s).
    steps : int
        The run's last sample instant (samples k = 0 .. steps are sent).
    history : "zero" or "constant", or (N,) of them
        What a link delivers before its first usable sample.
    initial : (c, N) array
        The transmitted signals at t = 0.
    packet, leader_packet : (E,), (E0,) bool arrays
        Which links are packet links (the others are the paper's).
    channels : sequence of Channel
        The packet links' channels: follower packet links in union order, then leader ones.
    columns : (P,) int array
        Each packet link's column in the batch's row of draws (see ``generators``).
    generators : sequence of (numpy Generator, numpy Generator, int)
        Per scenario with packet links, in column order: its delay and loss generators and how
        many columns (its links) it draws.
    """

    interpolation = "held samples"

    def __init__(self, links: LinkSet, sums: Sequence[SumSpec], step: float, steps: int, *, history, initial,
                 packet: np.ndarray, leader_packet: np.ndarray, channels: Sequence[Channel], columns: np.ndarray,
                 generators: Sequence):
        kinds = np.broadcast_to(np.asarray(history, dtype=object), (links.n,))
        bad = [h for h in set(kinds.tolist()) if h not in HISTORIES]
        if bad:
            raise ValueError(f"history must be one of {HISTORIES}, got {bad[0]!r}")
        constant = kinds == "constant"
        self.links, self.n, self.step, self.steps = links, links.n, float(step), int(steps)
        init = np.asarray(initial, dtype=float)
        self.ncols = init.shape[0]
        self.specs = tuple(sums)
        self.m = self.specs[0].signal_rows.stop - self.specs[0].signal_rows.start if self.specs else 0
        self.width = self.m * len(self.specs)
        packet, leader_packet = np.asarray(packet, dtype=bool), np.asarray(leader_packet, dtype=bool)

        # the paper's links of the batch, read as constant delays
        self.ideal = None
        if (~packet).any() or (~leader_packet).any():
            sub = links.select(~packet, ~leader_packet)
            sub_specs = [replace(s, leader_c0=s.leader_c0[:, ~leader_packet], leader_c1=s.leader_c1[:, ~leader_packet])
                         for s in self.specs]
            self.ideal = ConstantDelayLines(sub, sub_specs, step, interpolation="linear", history=history,
                                            initial=init, horizon=self.steps)
        self.interpolation = ("held samples" if self.ideal is None
                              else f"{self.ideal.interpolation} (the paper's links); held samples (packet links)")
        pe, p0 = np.flatnonzero(packet), np.flatnonzero(leader_packet)
        self.packet_edges, self.packet_leader = pe, p0
        self.P, self.P0 = pe.size, p0.size
        total = self.P + self.P0
        self.channels = tuple(channels)
        if len(self.channels) != total:
            raise ValueError(f"need one channel per packet link ({total}), got {len(self.channels)}")
        self.columns = np.asarray(columns, dtype=np.int64)
        self.generators = list(generators)

        # per packet link: loss, receiver, and when its samples can become usable
        ch = self.channels
        self.loss = np.array([c.loss for c in ch], dtype=float)
        self.buffered = np.array([c.buffered for c in ch], dtype=bool)
        self.virtual = np.array([c.receiver.delay if c.buffered else np.nan for c in ch], dtype=float)
        self.buffer_lag = np.where(self.buffered, _lags(np.nan_to_num(self.virtual), self.step), 0)
        highest = np.array([c.process.bounds[1] for c in ch], dtype=float)
        longest = np.where(self.buffered, self.buffer_lag, _lags(highest, self.step))
        self.slots = int(longest.max(initial=0)) + 2
        self.samplers = []
        for kind, cls in DELAY_PROCESSES.items():
            idx = np.array([i for i, c in enumerate(ch) if c.process.kind == kind], dtype=np.int64)
            if idx.size:
                self.samplers.append((idx, cls.sampler([ch[i].process for i in idx], self.step)))

        # rings: transmitted samples (agent-major, like ConstantDelayLines) and arrivals: row s of
        # `best` holds, per link, the newest send index usable at the instants k = s (mod slots);
        # one more row takes the samples that never become usable (lost, or late for a buffer)
        self.values = np.tile(init.T, (self.slots, 1))
        self.best = np.full((self.slots + 1, total), -1, dtype=np.int64)
        self._best_flat = self.best.reshape(-1)
        self._link = np.arange(total, dtype=np.int64)
        self.newest = np.full(total, -1, dtype=np.int64)
        self._block_start, self._block_target = 0, np.zeros((0, total), dtype=np.int64)
        self._next = 0
        self._read = 0
        self.block = min(BLOCK, max(16, BLOCK_ELEMENTS // max(total, 1)))
        # one scenario whose every link is a packet link draws exactly the columns it uses
        self._identity_columns = (sum(g[2] for g in self.generators) == total
                                  and np.array_equal(self.columns, self._link))

        # what each packet follower link delivers: the sender's (or receiver's) sample in use
        agents = {"sender": links.frm[pe], "receiver": links.to[pe]}
        sources = sorted({s.source for s in self.specs}, key=["sender", "receiver"].index)
        self.agents = {src: agents[src] for src in sources}
        self.held = {src: np.where(constant[a][:, None], init[:, a].T, 0.0) for src, a in self.agents.items()}
        self.groups: list[_SumGroup] = []
        to = links.to[pe]
        for k, s in enumerate(self.specs):
            rows = np.arange(s.signal_rows.start, s.signal_rows.stop)
            last = self.groups[-1] if self.groups else None
            if last is not None and last.source == s.source and last.weight == s.weight:
                last.rows = np.concatenate([last.rows, rows])
                last.out = slice(last.out.start, (k + 1) * self.m)
            else:
                self.groups.append(_SumGroup(source=s.source, weight=s.weight, rows=rows,
                                             out=slice(k * self.m, (k + 1) * self.m), matrix=None))
        for grp in self.groups:
            # contiguous rows (the paper's q, q̇ then v) as a slice: a view, not a fancy-indexed copy
            if np.array_equal(grp.rows, np.arange(grp.rows[0], grp.rows[-1] + 1)):
                grp.rows = slice(int(grp.rows[0]), int(grp.rows[-1]) + 1)
            wts = links.weights(grp.weight)[pe]
            if self.n * max(self.P, 1) <= DENSE_LIMIT:
                mat = np.zeros((self.n, self.P))
                mat[to, np.arange(self.P)] = wts
            else:
                mat = sp.csr_matrix((wts, (to, np.arange(self.P))), shape=(self.n, self.P))
            grp.matrix = mat

        # packet leader links: the leader's sample k is c0 + c1 t_k (exact, nothing stored)
        self.leader_to = links.leader_to[p0]
        if self.P0:
            if any(s.source != "sender" for s in self.specs):
                raise NotImplementedError("sums of the receiver's own delayed signal over leader links")
            e0 = self.P0
            self.lead0, self.lead1, self.lead_before = (np.zeros((self.width, e0)) for _ in range(3))
            hist = constant[self.leader_to][None, :]
            for k, s in enumerate(self.specs):
                r = slice(k * self.m, (k + 1) * self.m)
                wts = links.weights(s.weight, leader=True)[p0][None, :]
                self.lead0[r] = wts * s.leader_c0[:, p0]
                self.lead1[r] = wts * s.leader_c1[:, p0]
                self.lead_before[r] = np.where(hist, wts * s.leader_c0[:, p0], 0.0)

        # what the links delivered
        self.sent = np.zeros(total, dtype=np.int64)
        self.lost = np.zeros(total, dtype=np.int64)
        self.late = np.zeros(total, dtype=np.int64)
        self.arrived = np.zeros(total, dtype=np.int64)            # usable by the end of the run
        self.adopted = np.zeros(total, dtype=np.int64)            # became the sample in use
        self.delay_sum = np.zeros(total)
        self.delay_count = np.zeros(total, dtype=np.int64)
        self.delay_min = np.full(total, np.inf)
        self.delay_max = np.full(total, -np.inf)
        # ages of the sample in use: instants with one in use, the sum of the send indices in use
        # (-1 before the first), and the largest age
        self.in_use = np.zeros(total, dtype=np.int64)
        self.newest_sum = np.zeros(total, dtype=np.int64)
        self.age_max = np.full(total, -1, dtype=np.int64)

    # ------------------------------------------------------------------ the interface
    @property
    def shortest_delay(self) -> float:
        lows = [c.receiver.delay if c.buffered else c.process.bounds[0] for c in self.channels]
        if self.ideal is not None:
            lows.append(self.ideal.shortest_delay)
        return float(min(lows)) if lows else math.inf

    def breakpoints(self, max_order, horizon):
        raise NotImplementedError("packet links are read at the sample instants only (sampled mode)")

    def sums_at(self, agents, tau, *, side):
        raise NotImplementedError("packet links are read at the sample instants only (sampled mode)")

    def record(self, k, z, dz_right=None, dz_left=None):
        if k != self._next:
            raise ValueError(f"packet links record the sample instants in order: expected {self._next}, got {k}")
        self._next = k + 1
        if self.ideal is not None:
            self.ideal.record(k, z)
        slot = k % self.slots
        self.values[slot * self.n:(slot + 1) * self.n] = z.T
        # the samples sent now: each goes into the arrival ring at the instant it becomes usable;
        # k is the newest sample sent so far, so it supersedes any earlier one usable then
        row = k - self._block_start
        if row >= self._block_target.shape[0]:
            self._draw_block(k)
            row = 0
        self._best_flat[self._block_target[row]] = k

    def _uniforms(self, count: int, which: int) -> np.ndarray:
        """(count, P) uniform numbers of the packet links: delay (which = 0) or loss (1) draws."""
        parts = [gens[which].random((count, gens[2])) for gens in self.generators]
        draws = parts[0] if len(parts) == 1 else np.hstack(parts)
        return draws if self._identity_columns else draws[:, self.columns]

    def _draw_block(self, first: int) -> None:
        """Draw the delays and losses of the samples first .. first + BLOCK - 1 (up to the run's end)
        and file each sample under the ring row of the instant it becomes usable."""
        count = max(1, min(self.block, self.steps + 1 - first))
        total = self.P + self.P0
        u_delay = self._uniforms(count, 0) if self.generators else np.zeros((count, total))
        delay = np.empty((count, total))
        for idx, sampler in self.samplers:
            delay[:, idx] = sampler(first, count, u_delay[:, idx])
        kept = (self._uniforms(count, 1) >= self.loss) if self.generators else np.ones((count, total), dtype=bool)
        lag = _lags(delay, self.step)
        usable = kept
        if self.buffered.any():
            on_time = delay <= self.virtual * (1.0 + ON_TIME_TOL)      # NaN (no buffer) compares False
            late = self.buffered & ~on_time & kept
            self.late += late.sum(axis=0)
            lag = np.where(self.buffered, self.buffer_lag, lag)
            usable = kept & ~late
        due = np.arange(first, first + count)[:, None] + lag
        self.arrived += (usable & (due <= self.steps)).sum(axis=0)    # later arrivals are never seen
        target = np.where(usable, (due % self.slots) * total, self.slots * total)
        target += self._link
        self._block_start, self._block_target = first, target
        # what the samples saw: the transport delays of those not lost (late ones arrived, too late)
        n_kept = kept.sum(axis=0)
        seen = delay * kept                    # delays are >= 0, so the zeros of lost samples never win a max
        self.sent += count
        self.lost += count - n_kept
        self.delay_sum += seen.sum(axis=0)
        self.delay_count += n_kept
        np.maximum(self.delay_max, seen.max(axis=0), out=self.delay_max)
        np.minimum(self.delay_min, np.where(kept, delay, np.inf).min(axis=0), out=self.delay_min)

    def sums(self, k, c, *, side="right"):
        if c != 0.0:
            raise NotImplementedError("packet links are read at the sample instants only (sampled mode)")
        self._read += 1
        slot = k % self.slots
        candidate = self.best[slot]
        fresh = candidate > self.newest
        if fresh.any():
            self.adopted += fresh
            changed = np.flatnonzero(fresh[:self.P])
            np.maximum(self.newest, candidate, out=self.newest)
            if changed.size:
                base = (self.newest[changed] % self.slots) * self.n
                for src, agents in self.agents.items():
                    self.held[src][changed] = self.values[base + agents[changed]]
        candidate.fill(-1)
        # ages: count the instants with a sample in use and sum its send index (-1 before the first)
        self.newest_sum += self.newest
        in_use = self.newest >= 0
        self.in_use += in_use
        np.maximum(self.age_max, np.where(in_use, k - self.newest, -1), out=self.age_max)

        out = self.ideal.sums(k, 0.0) if self.ideal is not None else np.zeros((self.width, self.n))
        for grp in self.groups:
            held = self.held[grp.source][:, grp.rows]
            out[grp.out] += (grp.matrix @ held).T
        if self.P0:
            newest = self.newest[self.P:]
            terms = np.where(newest >= 0, self.lead0 + self.lead1 * (newest * self.step), self.lead_before)
            out[:, self.leader_to] += terms
        return out

    # ------------------------------------------------------------------ what the links delivered
    def statistics(self, edges: np.ndarray, leader: np.ndarray, *, receivers: np.ndarray, senders: np.ndarray,
                   entries: Sequence[str], channels: Sequence[Channel]) -> LinkStatistics:
        """:class:`LinkStatistics` of the union's follower links ``edges`` and leader links
        ``leader`` (index arrays, one scenario's links in its order); ``receivers``, ``senders``
        (labels), ``entries`` and ``channels`` describe them in the same order."""
        h = self.step
        pos_e = np.full(self.links.to.size, -1, dtype=np.int64)
        pos_e[self.packet_edges] = np.arange(self.P)
        pos_0 = np.full(self.links.leader_to.size, -1, dtype=np.int64)
        pos_0[self.packet_leader] = self.P + np.arange(self.P0)
        pos = np.concatenate([pos_e[edges], pos_0[leader]])
        nominal = np.array([c.nominal_delay for c in channels], dtype=float)
        is_packet = pos >= 0
        p = np.where(is_packet, pos, 0)

        def pick(values, ideal_value, dtype=float):
            return np.where(is_packet, values[p] if values.size else ideal_value, ideal_value).astype(dtype)

        # a sample, once in use, stays in use: the instants read = first use .. the last one read
        reads, used = self._read, self.in_use
        first_step = reads - used
        instants = (first_step + reads - 1) * used / 2.0               # sum of the instants with one in use
        indices = self.newest_sum + (reads - used)                      # the -1 before the first use removed
        with np.errstate(invalid="ignore", divide="ignore"):
            mean = np.where(self.delay_count > 0, self.delay_sum / np.maximum(self.delay_count, 1), np.nan)
            age_mean = np.where(used > 0, (instants - indices) / np.maximum(used, 1), np.nan) * h
        dmin = np.where(self.delay_count > 0, self.delay_min, np.nan)
        dmax = np.where(self.delay_count > 0, self.delay_max, np.nan)
        age_max = np.where(self.age_max >= 0, self.age_max * h, np.nan)
        first = np.where(used > 0, first_step * h, np.nan)
        samples = self.steps + 1
        return LinkStatistics(
            receiver=np.asarray(receivers), sender=np.asarray(senders), entry=tuple(entries),
            policy=tuple(("ideal" if c.ideal else c.receiver.policy) for c in channels),
            virtual_delay=np.array([c.receiver.delay if c.buffered else np.nan for c in channels], dtype=float),
            assumed_delay=np.array([c.assumed_delay for c in channels], dtype=float),
            sent=pick(self.sent, samples, np.int64), lost=pick(self.lost, 0, np.int64),
            late=pick(self.late, 0, np.int64), discarded=pick(self.arrived - self.adopted, 0, np.int64),
            delay_min=pick(dmin, nominal), delay_mean=pick(mean, nominal), delay_max=pick(dmax, nominal),
            age_mean=pick(age_mean, nominal), age_max=pick(age_max, nominal), first_use=pick(first, nominal))


def _scenario_links(scenario) -> LinkChannels:
    return scenario.channels if scenario.channels is not None else LinkChannels.ideal_links(scenario.network)


def make_delay_lines(loop, scenarios: Sequence, step: float, steps: int, *, packets: bool, interpolation: str,
                     history, seed: int | None = None) -> DelayLines:
    """The delay lines of a batch: :class:`ConstantDelayLines` when every link delivers a
    constant delay, :class:`PacketDelayLines` when some scenario has packet links.

    Parameters
    ----------
    loop : ClosedLoop
    scenarios : sequence of Scenario
        In the batch's order.
    step : float
        h (s).
    steps : int
        The run's number of steps.
    packets : bool
        The stepper reads links only at the sample instants (sampled mode), so links can deliver
        samples. Without it (continuous mode) only links that deliver a constant delay run: the
        paper's links, and buffers that no delay of the process exceeds, without losses
        (Remark 1: exactly the constant virtual delay); anything else is refused.
    interpolation : str
        What the constant delay lines interpolate with.
    history : (N,) array
        Each agent's history kind, in state-column order.
    seed : int, optional
        Overrides every scenario's seed.

    Raises
    ------
    ValueError
        A link continuous mode cannot integrate, or a trace too short for the run (naming the entry).
    """
    initial = loop.x0[loop.transmitted]
    specs = loop.sum_specs()
    if all(sc.ideal_links for sc in scenarios):
        return ConstantDelayLines(loop.links, specs, step, interpolation=interpolation, history=history,
                                  initial=initial, horizon=steps)
    if not packets:
        for sc in scenarios:
            for c in _scenario_links(sc).channels:
                if not c.constant_equivalent:
                    raise ValueError(
                        f"scenario {sc.name!r}: {c.where} ({c.describe()}) does not deliver a constant delay, and "
                        "continuous mode integrates constant delays only; run it in sampled mode (links deliver "
                        "samples) or give it a buffer at least as long as its largest delay, without losses")
        return ConstantDelayLines(loop.links, specs, step, interpolation=interpolation, history=history,
                                  initial=initial, horizon=steps)
    packet, leader_packet, channels, columns, generators = [], [], [], [], []
    lead_channels, lead_columns = [], []
    width = 0
    for sc in scenarios:
        chans = _scenario_links(sc)
        chans.check_run(steps + 1)
        edge_packet = np.array([not c.ideal for c in chans.edges], dtype=bool)
        lead_packet = np.array([not c.ideal for c in chans.leader], dtype=bool)
        packet.append(edge_packet)
        leader_packet.append(lead_packet)
        if edge_packet.any() or lead_packet.any():
            # one column per link of the scenario (packet or not), so its draws depend on the seed
            # and the link only, not on which of its links are packets
            cols = len(chans.edges) + len(chans.leader)
            sequence = np.random.SeedSequence(chans.seed if seed is None else int(seed))
            delay_seq, loss_seq = sequence.spawn(2)
            generators.append((np.random.Generator(np.random.PCG64(delay_seq)),
                               np.random.Generator(np.random.PCG64(loss_seq)), cols))
            idx = np.flatnonzero(edge_packet)
            channels.extend(chans.edges[i] for i in idx)
            columns.extend(width + idx)
            idx0 = np.flatnonzero(lead_packet)
            lead_channels.extend(chans.leader[i] for i in idx0)
            lead_columns.extend(width + len(chans.edges) + idx0)
            width += cols
    cat = lambda parts: np.concatenate(parts) if parts else np.zeros(0, dtype=bool)  # noqa: E731
    return PacketDelayLines(loop.links, specs, step, steps, history=history, initial=initial, packet=cat(packet),
                            leader_packet=cat(leader_packet), channels=channels + lead_channels,
                            columns=np.array(columns + lead_columns, dtype=np.int64), generators=generators)


def link_statistics(lines: DelayLines, loop, scenarios: Sequence, s: int) -> LinkStatistics | None:
    """What scenario s's links delivered in a run with packet links (None otherwise)."""
    if not isinstance(lines, PacketDelayLines) or scenarios[s].ideal_links:
        return None
    e_off = np.concatenate([[0], np.cumsum([sc.network.num_edges for sc in scenarios])])
    l_off = np.concatenate([[0], np.cumsum([0 if sc.network.leader is None else sc.network.leader.to.size
                                            for sc in scenarios])])
    sc = scenarios[s]
    net, chans = sc.network, _scenario_links(sc)
    lead = net.leader
    receivers = np.concatenate([net.to + 1, [] if lead is None else lead.to + 1]).astype(np.int64)
    senders = np.concatenate([net.frm + 1, np.zeros(0 if lead is None else lead.to.size)]).astype(np.int64)
    return lines.statistics(np.arange(e_off[s], e_off[s + 1]), np.arange(l_off[s], l_off[s + 1]),
                            receivers=receivers, senders=senders, entries=[c.where for c in chans.channels],
                            channels=chans.channels)
