"""Delay lines: the delayed signals s_j(t - T_ij) every receiver sums over its links.

A protocol declares the signals an agent transmits (e.g. q, q̇, v) and the link sums it needs
(e.g. sum_j w_ij q_j(t - T_ij)); a :class:`DelayLines` object stores what was transmitted and
returns those sums at the times a stepper asks for. :class:`DelayLines` is the interface;
:class:`ConstantDelayLines` implements the paper's links: constant, exactly known delays
T_ij > 0, and a known history before t = T_ij. Links that deliver samples with their own
delays, losses and receiver buffers are :class:`simulation.packets.PacketDelayLines`.

Conventions kept exactly, for any delays (multiples of the step or not):

* **History.** A link delivers its history for t - T_ij < 0: ``"zero"`` (the paper's
  convention, Section III-A) or ``"constant"`` (the sender's value at t = 0). At t = T_ij the
  delivered signal jumps; a stepper asks for the value on one side of that instant
  (``side="left"``: the limit from below, ``"right"``: from above), so no stage mixes the two.
* **Interpolation between stored points is one-sided**: a delayed value is interpolated only
  from points of the sender's trajectory at or after t = 0, on the piece of that trajectory
  that contains it. ``"linear"`` (sampled mode) interpolates between samples; ``"hermite"``
  (continuous mode) uses cubic Hermite interpolation from values and one-sided derivatives
  (local error O(h^4), matching RK4).
* **Breakpoints.** The closed loop's solution is not smooth where an input jumps (t = T_ij)
  and where such a jump arrives again through further links (t = T_ij + T_jk, ...). A
  continuous stepper asks for these instants (:meth:`DelayLines.breakpoints`), ends its steps
  there and stores the trajectory there as extra points (:meth:`ConstantDelayLines.plan_nodes`),
  so interpolation never runs across a kink.

The network enters only through sums over received links: all links are read with a few
``np.take`` calls and summed into their receivers with one (dense or sparse) matrix product,
so no Python loop over agents or links runs inside a time step. On large networks read with
cubic Hermite, once past the histories and the extra points, a stage's sums are one sparse
product of a constant matrix with a window of the stored grid points.
"""
from __future__ import annotations

import itertools
import math
from abc import ABC, abstractmethod
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .names import HISTORIES
from .sparse import product

__all__ = ["DelayLines", "ConstantDelayLines", "HISTORIES", "INTERPOLATIONS", "LinkSet", "SumSpec",
           "hermite_weights", "snapped_lags"]

#: How delayed values between stored points are read.
INTERPOLATIONS = ("linear", "hermite")
#: Relative tolerance for calling T / h a whole number (and two breakpoints equal).
WHOLE_STEP_TOL = 1e-9
#: Receivers x links products up to this size use a dense matrix (faster for small networks).
DENSE_LIMIT = 65536


def snapped_lags(delay, step: float) -> np.ndarray:
    """T / h for each delay, snapped to the nearest whole number when within WHOLE_STEP_TOL of it
    (relative to max(1, T / h)): the lags, in steps, that the delay lines read at."""
    ratio = np.asarray(delay, dtype=float) / float(step)
    near = np.rint(ratio)
    return np.where(np.abs(ratio - near) <= WHOLE_STEP_TOL * np.maximum(1.0, ratio), near, ratio)


def hermite_weights(s):
    """Cubic Hermite basis h00, h10, h01, h11 at local coordinate s in [0, 1]."""
    s2 = s * s
    s3 = s2 * s
    return 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2


@dataclass(frozen=True, eq=False)
class LinkSet:
    """The links of a (flattened) network: follower links and leader links.

    Attributes
    ----------
    n : int
        Number of agents.
    to, frm : (E,) int arrays
        0-based receiver and sender of each link.
    w, b, delay : (E,) arrays
        w_ij, b_ij and T_ij (s).
    leader_to : (E0,) int array
        Receivers of leader links (at most one per agent).
    leader_w, leader_b, leader_delay : (E0,) arrays
        w_i0, b_i0, T_i0 (s).
    leader_position, leader_velocity : (E0, m) arrays
        q_L(0) and q̇_L of the leader each leader link comes from.
    assumed_delay, leader_assumed_delay : (E,), (E0,) arrays or None
        T̂_ij and T̂_i0 (s): the delays eq. (6)/(23)'s compensation term uses (None: the links'
        own delays, the paper's case).
    """

    n: int
    to: np.ndarray
    frm: np.ndarray
    w: np.ndarray
    b: np.ndarray
    delay: np.ndarray
    leader_to: np.ndarray
    leader_w: np.ndarray
    leader_b: np.ndarray
    leader_delay: np.ndarray
    leader_position: np.ndarray
    leader_velocity: np.ndarray
    assumed_delay: np.ndarray | None = None
    leader_assumed_delay: np.ndarray | None = None

    @classmethod
    def union(cls, networks: Sequence, positions: Sequence[np.ndarray], assumed: Sequence | None = None) -> "LinkSet":
        """The disjoint union of ``networks``; ``positions[s][i]`` is where agent i (0-based)
        of network s sits in the union. ``assumed[s]``, when given, is network s's pair
        (T̂ (E_s,), T̂_0 (E0_s,)) of assumed delays, or None for its own delays."""
        m = networks[0].dof
        n = int(sum(net.n for net in networks))
        parts = {k: [] for k in ("to", "frm", "w", "b", "delay", "lto", "lw", "lb", "ld", "lp", "lv", "ad", "lad")}
        given = assumed is not None and any(a is not None for a in assumed)
        for s, (net, r) in enumerate(zip(networks, positions)):
            pair = assumed[s] if given else None
            parts["ad"].append(np.asarray(net.delay if pair is None else pair[0], dtype=float))
            r = np.asarray(r, dtype=np.int64)
            parts["to"].append(r[net.to])
            parts["frm"].append(r[net.frm])
            for key, arr in (("w", net.w), ("b", net.b), ("delay", net.delay)):
                parts[key].append(np.asarray(arr, dtype=float))
            lead = net.leader
            if lead is not None:
                e0 = lead.to.size
                parts["lto"].append(r[lead.to])
                for key, arr in (("lw", lead.w), ("lb", lead.b), ("ld", lead.delay)):
                    parts[key].append(np.asarray(arr, dtype=float))
                parts["lp"].append(np.tile(np.asarray(lead.position, dtype=float), (e0, 1)))
                parts["lv"].append(np.tile(np.asarray(lead.velocity, dtype=float), (e0, 1)))
                parts["lad"].append(np.asarray(lead.delay if pair is None else pair[1], dtype=float))

        def cat(key, dtype=float, shape=(0,)):
            return np.concatenate(parts[key]).astype(dtype) if parts[key] else np.zeros(shape, dtype=dtype)

        return cls(n=n, to=cat("to", np.int64), frm=cat("frm", np.int64), w=cat("w"), b=cat("b"),
                   delay=cat("delay"), leader_to=cat("lto", np.int64), leader_w=cat("lw"), leader_b=cat("lb"),
                   leader_delay=cat("ld"), leader_position=cat("lp", shape=(0, m)),
                   leader_velocity=cat("lv", shape=(0, m)),
                   assumed_delay=cat("ad") if given else None, leader_assumed_delay=cat("lad") if given else None)

    @property
    def compensation_delay(self) -> tuple[np.ndarray, np.ndarray]:
        """(T̂ (E,), T̂_0 (E0,)): the delays of eq. (6)/(23)'s term 1 + sum_j w_ij T_ij + w_i0 T_i0."""
        if self.assumed_delay is None:
            return self.delay, self.leader_delay
        return self.assumed_delay, self.leader_assumed_delay

    def select(self, edges: np.ndarray, leader: np.ndarray) -> "LinkSet":
        """The links where the boolean masks ``edges`` (E,) and ``leader`` (E0,) hold (same agents)."""
        def pick(arr, mask):
            return None if arr is None else arr[mask]
        return LinkSet(n=self.n, to=self.to[edges], frm=self.frm[edges], w=self.w[edges], b=self.b[edges],
                       delay=self.delay[edges], leader_to=self.leader_to[leader], leader_w=self.leader_w[leader],
                       leader_b=self.leader_b[leader], leader_delay=self.leader_delay[leader],
                       leader_position=self.leader_position[leader], leader_velocity=self.leader_velocity[leader],
                       assumed_delay=pick(self.assumed_delay, edges),
                       leader_assumed_delay=pick(self.leader_assumed_delay, leader))

    def weights(self, which: str, *, leader: bool = False) -> np.ndarray:
        """w (``"w"``) or b (``"b"``) of the follower links, or of the leader links."""
        if which not in ("w", "b"):
            raise ValueError(f"which must be 'w' or 'b', got {which!r}")
        if leader:
            return self.leader_w if which == "w" else self.leader_b
        return self.w if which == "w" else self.b

    def in_degree(self, which: str) -> np.ndarray:
        """(n,) sum_j x_ij + x_i0 with x = w or b (the diagonal of D_w or D_b, leader included)."""
        return (np.bincount(self.to, weights=self.weights(which), minlength=self.n)
                + np.bincount(self.leader_to, weights=self.weights(which, leader=True), minlength=self.n))


@dataclass(frozen=True)
class SumSpec:
    """One link sum, resolved for the delay lines: sum_j x_ij s(t - T_ij) over received links.

    ``signal_rows`` selects the signal s within the transmitted rows; ``weight`` is ``"w"`` or
    ``"b"``; ``source`` is ``"sender"`` (s_j, the neighbour's signal) or ``"receiver"`` (s_i,
    the agent's own signal delayed by the link's delay); ``leader_c0``, ``leader_c1`` (m, E0)
    give the leader's signal s_0(t) = c0 + c1 t on leader links.
    """

    signal_rows: slice
    weight: str
    source: str
    leader_c0: np.ndarray
    leader_c1: np.ndarray


class DelayLines(ABC):
    """What a stepper needs from the links; one implementation per link model.

    Times are given in steps: grid point k is t_k = k h, a stage time is t_k + c h. Arrays are
    coordinate-major like the simulator's state: the transmitted signals z are (c, N), one row
    per signal component, one column per agent. A stepper calls :meth:`record` with z at each
    grid point, then asks for the link sums at stage times (:meth:`sums`) or, for some
    receivers, at arbitrary times (:meth:`sums_at`).

    Attributes
    ----------
    interpolation : str
        What delayed reads needed: ``"exact"`` (every read on a stored point), ``"linear"``
        or ``"cubic Hermite"``.
    """

    interpolation: str

    @abstractmethod
    def record(self, k: int, z: np.ndarray, dz_right: np.ndarray | None = None,
               dz_left: np.ndarray | None = None) -> None:
        """Store the transmitted signals z(t_k) (c, N) and, for Hermite reads, their one-sided
        time derivatives at t_k (from above and from below; default equal)."""

    @abstractmethod
    def sums(self, k: int, c: float, *, side: str = "right") -> np.ndarray:
        """(sum rows, N) every receiver's link sums at t_k + c h (c in {0, 1/2, 1})."""

    @abstractmethod
    def sums_at(self, agents: np.ndarray, tau: np.ndarray, *, side: str) -> np.ndarray:
        """(sum rows, R) the link sums of the receivers ``agents`` (sorted columns) at times
        ``tau`` (steps, (R,))."""

    @abstractmethod
    def breakpoints(self, max_order: int, horizon: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Instants (in steps, < ``horizon``) where a receiver's inputs are not smooth.

        Returns (agents, tau, order): order 0 where an input jumps, order d where its d-th
        derivative first may jump, up to ``max_order``. An input switching on after a zero
        history jumps (order 0); after a constant history only its derivative jumps (order 1).
        """

    @property
    @abstractmethod
    def shortest_delay(self) -> float:
        """The smallest delay (s), leader links included (inf without links)."""


class ConstantDelayLines(DelayLines):
    """Constant, exactly known delays (the paper's links), in a ring buffer of grid points
    (linear reads between grid points) or an agent-major window of them (cubic Hermite reads in
    continuous mode, with their one-sided derivatives; reads at whole lags, the values alone).

    Parameters
    ----------
    links : LinkSet
    sums : sequence of SumSpec
        The link sums the protocol needs, in the order it reads them.
    step : float
        Grid spacing h (s).
    interpolation : "linear" or "hermite"
    history : "zero" or "constant", or (N,) of them
        What each sender's links deliver before t = T_ij (per agent: batches mix scenarios).
    initial : (c, N) array
        The transmitted signals at t = 0 (the constant history, and grid point 0).
    horizon : int, optional
        The run's number of steps. Every read of a link whose lag passes it (t - T_ij < 0 up to
        t = (horizon + 1) h) is its history, so such a lag is cut to just past the run, keeping
        its fraction of a step: the ring then holds the run, not the delay (a 2 s run on a link
        of 1e6 s needs 400 slots, not 2e8).
    """

    def __init__(self, links: LinkSet, sums: Sequence[SumSpec], step: float, *, interpolation: str,
                 history, initial: np.ndarray, horizon: int | None = None):
        if interpolation not in INTERPOLATIONS:
            raise ValueError(f"interpolation must be one of {INTERPOLATIONS}, got {interpolation!r}")
        kinds = np.broadcast_to(np.asarray(history, dtype=object), (links.n,))
        bad = [h for h in set(kinds.tolist()) if h not in HISTORIES]
        if bad:
            raise ValueError(f"history must be one of {HISTORIES}, got {bad[0]!r}")
        self.links = links
        self.n = links.n
        self._constant = kinds == "constant"
        self.step = float(step)
        self.hermite = interpolation == "hermite"
        init = self._initial = np.array(initial, dtype=float)      # (kept: plan_nodes remakes the window)
        self.ncols = init.shape[0]
        self._recorded = False
        #: (ncols, N) what each agent's links deliver before their delay has passed
        self.history = np.where(self._constant[None, :], init, 0.0)
        self.specs = tuple(sums)
        self.m = self.specs[0].signal_rows.stop - self.specs[0].signal_rows.start if self.specs else 0
        self.width = self.m * len(self.specs)
        self.lag = self._lags(links.delay, horizon)
        self.leader_lag = self._lags(links.leader_delay)
        self.max_lag = float(max(self.lag.max(initial=0.0), self.leader_lag.max(initial=0.0)))
        self.slots = int(np.floor(self.lag.max(initial=0.0))) + 3
        self._reads = [g for g in (self._read_group(src, init) for src in ("sender", "receiver")) if g is not None]
        # one group whose sums are every row in order: its product is the output as is
        self._direct = len(self._reads) == 1 and self._reads[0].out_index == list(range(len(self.specs)))
        exact = all(bool(np.all(g.theta == 0.0)) for g in self._reads)
        self.interpolation = "exact" if exact else ("cubic Hermite" if self.hermite else "linear")
        # ring buffer of the transmitted signals (and one-sided derivatives) at grid points,
        # agent-major so that a link's read is one contiguous row: slot (k mod slots) holds rows
        # [slot N, (slot + 1) N); slots not yet written hold z(0) (or the history, below), a
        # finite value every read multiplies by zero weight
        # (read with cubic Hermite, the window below holds the same points and replaces it)
        # Reads at whole lags (sampled mode on delays that are multiples of h) keep the ring
        # twice over, slot s also at rows [(s + slots) N, (s + slots + 1) N): the points every
        # read of step k needs are then one contiguous stretch whatever k is, so that past the
        # histories a stage's sums are one sparse product of a constant plan with it
        # (:meth:`_window_plan`), where the ring took 4,993 links' rows one by one then weighed
        # and summed them (1,000 arms). Kept in the ring's order (slot by slot), unlike the
        # Hermite window: a sample is then two block copies, not 2 N points scattered over an
        # agent-major window, and the product's rows are the sums' (rows, N) as the stepper
        # takes them, without a transpose (1,000 arms: record and sums 105 instead of 140 us).
        # Its slots not yet written hold each agent's history, so that the product's reads on
        # the grid (c = 0, from above) are right from the first sample on, before the delays
        # have passed too.
        windowed = bool(self._reads) and self.hermite
        ring = not windowed
        self._ring_twice = None
        if ring and bool(self._reads) and exact:
            self._ring_twice = np.tile(self.history.T, (2 * self.slots, 1))
            self._ring_twice_flat = self._ring_twice.reshape(-1)     # made once: read at every step
            self.values = self._ring_twice[:self.slots * self.n]
        else:
            self.values = np.tile(init.T, (self.slots, 1)) if ring else None
        self.dright = np.zeros_like(self.values) if ring and self.hermite else None
        self.dleft = np.zeros_like(self.values) if ring and self.hermite else None
        self._leader = self._leader_terms()
        self._nodes = None           # extra stored points (continuous mode), see plan_nodes
        self._node_phase_end = -1
        self._plans: dict = {}
        self._window_products: dict = {}
        # networks read with cubic Hermite (continuous mode): the recent grid points, each slot
        # written twice (at k mod slots and k mod slots + slots) so that the points every read
        # of step k needs are one contiguous window whatever k is, and an agent's points at t and
        # t + 1 one block (every other read gathers both ends of its interval at once); once no
        # read sees a history or an extra point, a stage's sums are then one sparse product of a
        # constant matrix (interpolation weights times link weights, :meth:`_window_plan`) with
        # that window, instead of four gathers over the links and a product (linear reads
        # gather twice, no faster that way).
        # Small networks gain too: one call instead of about ten per stage (20 and 100 double
        # integrators: 1.4x and 1.9x faster runs). Agent-major, (N, 2 slots, kind, signal): the
        # points one link reads lie within a few cache lines, and the product's rows run
        # receiver by receiver, so the senders' blocks are reused while cached (10,000 double
        # integrators: a window of 8.6 MB read through 720,000 entries per stage, 6.6 ms per
        # product in time-major order)
        self._window = None
        if windowed:
            # value, derivative from above, from below
            kinds = 3
            self._window = np.zeros((self.n, 2 * self.slots, kinds, self.ncols))
            self._window[:, :, 0, :] = init.T[:, None, :]
            self._window_flat = self._window.reshape(-1)
            self._window_copies = self._window.reshape(self.n, 2, self.slots, kinds, self.ncols)
            self._window_points = self._window.reshape(-1, kinds, self.ncols)
            # a point's three kinds gathered before both copies are written
            self._window_point = np.empty((self.n, kinds, self.ncols))
        self._window_end = None      # (k, sums at t_k + h) made with the midpoint's

    # ------------------------------------------------------------------ construction
    def _lags(self, delay: np.ndarray, horizon: int | None = None) -> np.ndarray:
        """T / h, snapped to the nearest whole number when within the tolerance; beyond
        ``horizon`` + 2 cut to horizon + 2 plus the lag's fraction of a step."""
        lag = snapped_lags(delay, self.step)
        if horizon is not None:
            cut = float(horizon) + 2.0
            lag = np.where(lag > cut, cut + (lag - np.floor(lag)), lag)
        return lag

    def _read_group(self, source: str, init: np.ndarray):
        """Everything to read the sums of one source (the senders' or the receivers' signals)."""
        links = self.links
        specs = [s for s in self.specs if s.source == source]
        if not specs or links.to.size == 0:
            return None
        idx = [k for k, s in enumerate(self.specs) if s.source == source]
        agents = links.frm if source == "sender" else links.to
        rows = np.concatenate([np.arange(s.signal_rows.start, s.signal_rows.stop) for s in specs])
        weights = np.concatenate([np.tile(links.weights(s.weight), (s.signal_rows.stop - s.signal_rows.start, 1))
                                  for s in specs]).T
        hist = np.where(self._constant[agents][:, None], init[rows][:, agents].T, 0.0)
        whole = np.floor(self.lag).astype(np.int64)
        e = links.to.size
        # link -> receiver sums with the weights folded in: one product per run of sums that
        # share a weight (the paper's: w for q and q̇, b for v)
        blocks, start = [], 0
        for s in specs:
            width = s.signal_rows.stop - s.signal_rows.start
            if blocks and blocks[-1][0] == s.weight:
                blocks[-1][1] = slice(blocks[-1][1].start, start + width)
            else:
                blocks.append([s.weight, slice(start, start + width)])
            start += width
        if self.n * e <= DENSE_LIMIT:
            # small networks: numpy's per-call cost dominates, so one weighting and one product
            g = np.zeros((e, self.n))
            g[np.arange(e), links.to] = 1.0
            gathers = [(None, g)]
        elif len(blocks) == 1:
            gathers = [(cols, sp.csr_matrix((links.weights(weight), (links.to, np.arange(e))), shape=(self.n, e)))
                       for weight, cols in blocks]
        else:
            # several weights (the paper's w and b): weight the reads, then one unweighted sparse
            # product over every row; the same products summed in the same order as one weighted
            # product per block, without slicing the reads' columns (1,000 arms: 230 -> 140 us)
            gathers = [("weighted", sp.csr_matrix((np.ones(e), (links.to, np.arange(e))), shape=(self.n, e)))]
        identity = bool(np.array_equal(rows, np.arange(self.ncols)))
        return _ReadGroup(source=source, out_index=idx, agents=agents, rows=None if identity else rows,
                          weights=weights, history=hist, whole=whole, theta=self.lag - whole, lag=self.lag,
                          gathers=gathers, by_receiver=np.argsort(links.to, kind="stable"),
                          indptr=np.concatenate([[0], np.cumsum(np.bincount(links.to, minlength=self.n))]))

    def _leader_terms(self):
        """Leader links: s_0(t - T_i0) = c0 + c1 (t - T_i0) after T_i0, the history before."""
        links = self.links
        if links.leader_to.size == 0 or not self.specs:
            return None
        e0, m = links.leader_to.size, self.m
        after0, after1, before = (np.zeros((self.width, e0)) for _ in range(3))
        constant = self._constant[links.leader_to][None, :]
        for k, spec in enumerate(self.specs):
            rows = slice(k * m, (k + 1) * m)
            wts = links.weights(spec.weight, leader=True)[None, :]
            if spec.source != "sender":
                raise NotImplementedError("sums of the receiver's own delayed signal over leader links")
            # x_i0 (c0 + c1 (t - T_i0)) = x_i0 (c0 - c1 T_i0) + x_i0 c1 t
            after0[rows] = wts * (spec.leader_c0 - spec.leader_c1 * links.leader_delay[None, :])
            after1[rows] = wts * spec.leader_c1
            before[rows] = np.where(constant, wts * spec.leader_c0, 0.0)
        return _LeaderTerms(to=links.leader_to, lag=self.leader_lag, after0=after0, after1=after1, before=before,
                            n=self.n)

    @property
    def shortest_delay(self) -> float:
        lags = np.concatenate([self.lag, self.leader_lag])
        return float(lags.min()) * self.step if lags.size else math.inf

    # ------------------------------------------------------------------ storing
    def record(self, k, z, dz_right=None, dz_left=None):
        self._recorded = True
        if self.values is not None:
            rows = slice((k % self.slots) * self.n, (k % self.slots + 1) * self.n)
            self.values[rows] = z.T
            if self.hermite:
                self.dright[rows] = dz_right.T
                self.dleft[rows] = (dz_right if dz_left is None else dz_left).T
            if self._ring_twice is not None:
                later = self.slots * self.n
                self._ring_twice[rows.start + later:rows.stop + later] = self.values[rows]
        if self._window is not None:
            # one point of every agent (its kinds and signals), written to both copies of the
            # slot at once (a view whose axis 1 is the two copies)
            both = self._window_copies[:, :, k % self.slots]
            point = self._window_point
            point[:, 0] = z.T
            point[:, 1] = dz_right.T
            point[:, 2] = (dz_right if dz_left is None else dz_left).T
            both[...] = point[:, None]

    def plan_nodes(self, agents: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """Declare extra stored points of the senders' trajectories (continuous mode): agent
        ``agents[i]`` at time ``tau[i]`` (steps, off the grid). Returns their ids for
        :meth:`record_nodes`. A read between two grid points with such points between them
        interpolates on the piece of the trajectory that holds it."""
        agents = np.asarray(agents, dtype=np.int64)
        tau = np.asarray(tau, dtype=float)
        count = agents.size
        if count == 0:
            self._nodes, self._node_phase_end = None, -1
            return np.zeros(0, dtype=np.int64)
        interval = np.floor(tau).astype(np.int64)
        frac = tau - interval
        order = np.lexsort((frac, interval, agents))
        key_agent, key_int = agents[order], interval[order]
        new = np.ones(count, dtype=bool)
        new[1:] = (key_agent[1:] != key_agent[:-1]) | (key_int[1:] != key_int[:-1])
        key_of = np.cumsum(new) - 1                    # (agent, interval) key of each sorted point
        starts = np.flatnonzero(new)
        counts = np.diff(np.append(starts, count))
        pad_frac = np.full((starts.size, int(counts.max())), np.inf)
        pad_id = np.full(pad_frac.shape, -1, dtype=np.int64)
        slot = np.arange(count) - starts[key_of]
        pad_frac[key_of, slot] = frac[order]
        pad_id[key_of, slot] = order
        horizon = int(key_int.max()) + 1
        table = np.full((self.n, horizon), -1, dtype=np.int64)
        table[key_agent[new], key_int[new]] = np.arange(starts.size)
        # reads can land in an interval with points until the longest lag has passed the last one
        self._node_phase_end = horizon + int(np.ceil(self.max_lag)) + 1
        if self._window is not None:
            # the points go after the window's, in its layout (value, derivative from above,
            # from below), so that a read gathers its piece's ends, grid or extra, in one call;
            # the window is made again with them (nothing recorded yet: its initial values),
            # the old one released first so that the two are never held at once
            if self._recorded:
                raise RuntimeError("plan_nodes must come before the first record")
            shape = self._window.shape
            grid_rows = shape[0] * shape[1]
            self._window = self._window_flat = self._window_points = None
            points = np.zeros((grid_rows + count,) + shape[2:])
            self._window_points = points
            self._window = points[:grid_rows].reshape(shape)
            self._window[:, :, 0, :] = self._initial.T[:, None, :]
            self._window_flat = self._window.reshape(-1)
            self._window_copies = self._window.reshape(self.n, 2, self.slots, *shape[2:])
            extra = points[grid_rows:]
            values, dright, dleft = extra[:, 0], extra[:, 1], extra[:, 2]
        else:
            values, dleft, dright = (np.zeros((count, self.ncols)) for _ in range(3))
        self._nodes = _Nodes(table=table, frac=pad_frac, ids=pad_id, counts=counts, values=values, dleft=dleft,
                             dright=dright, last_interval=horizon - 1)
        return np.arange(count, dtype=np.int64)

    def record_nodes(self, ids: np.ndarray, z: np.ndarray, dz_left: np.ndarray, dz_right: np.ndarray) -> None:
        """Store extra points declared by :meth:`plan_nodes`: values and one-sided derivatives (c, R)."""
        nodes = self._nodes
        nodes.values[ids] = z.T
        nodes.dleft[ids] = dz_left.T
        nodes.dright[ids] = dz_right.T

    # ------------------------------------------------------------------ reading at stage times
    def _stage_plan(self, group, c: float):
        """Per-link read plan at stage t_k + c h: grid columns and interpolation weights."""
        key = (group.source, c)
        plan = self._plans.get(key)
        if plan is not None:
            return plan
        x = c - group.theta
        inside = x > 0
        left = np.where(inside, -group.whole, -group.whole - 1)   # left grid point, relative to k
        s = np.where(inside, x, 1.0 + x)                           # local coordinate in (0, 1]
        size = self.slots * self.n
        base_left = (left * self.n + group.agents) % size
        base_right = ((left + 1) * self.n + group.agents) % size
        if np.all(s == 1.0):
            wts = None                                   # every read is a stored point
        elif self.hermite:
            h00, h10, h01, h11 = hermite_weights(s[:, None])
            wts = (h00, self.step * h10, h01, self.step * h11)
        else:
            wts = (1.0 - s[:, None], s[:, None])
        plan = (base_left, base_right, wts, left)
        self._plans[key] = plan
        return plan

    def _delayed(self, group, k: int, c: float, left_side: bool) -> np.ndarray:
        """(E, signal rows) the signals every link delivers at t_k + c h (agent-major)."""
        base_left, base_right, wts, left = self._stage_plan(group, c)
        t = k + c
        early = None
        if t <= self.max_lag:
            # before t = T_ij a link delivers its history; exactly at T_ij, the side asked for
            early = (t < group.lag) | ((t == group.lag) & left_side)
            if not early.any():
                early = None
        near = None
        if k <= self._node_phase_end:
            # reads between two grid points with an extra point of the sender between them
            interval = left + k
            nodes = self._nodes
            check = (interval >= 0) & (interval <= nodes.last_interval)
            if early is not None:
                check &= ~early
            near = np.flatnonzero(check)
            if near.size:
                near = near[nodes.table[group.agents[near], interval[near]] >= 0]
            if 2 * near.size > group.lag.size:
                # most reads see an extra point: every read after the history the general way
                late = np.arange(group.lag.size) if early is None else np.flatnonzero(~early)
                out = np.empty(group.history.shape)
                if early is not None:
                    out[early] = group.history[early]
                out[late] = self._general(group, late, t - group.lag[late], left_side)
                return out
        if self._window is not None:
            pairs = _by_quantity(self._window_pairs(group.agents, k + left))
            if wts is None:
                out = pairs[1, 0]
            else:                                   # cubic Hermite (the window's only reads)
                out = pairs[0, 0]
                out *= wts[0][:, 0]
                out += wts[1][:, 0] * pairs[0, 1]
                out += wts[2][:, 0] * pairs[1, 0]
                out += wts[3][:, 0] * pairs[1, 2]
            return self._finish_delayed(group, out.T, early, near, t, left_side)
        shift = (k % self.slots) * self.n
        ir = base_right + shift                     # take(mode="wrap") does the ring's modulo
        vals = self.values
        if wts is None:
            out = np.take(vals, ir, axis=0, mode="wrap")
        else:
            il = base_left + shift
            out = np.take(vals, il, axis=0, mode="wrap")
            out *= wts[0]
            if self.hermite:
                out += wts[1] * np.take(self.dright, il, axis=0, mode="wrap")
                out += wts[2] * np.take(vals, ir, axis=0, mode="wrap")
                out += wts[3] * np.take(self.dleft, ir, axis=0, mode="wrap")
            else:
                out += wts[1] * np.take(vals, ir, axis=0, mode="wrap")
        return self._finish_delayed(group, out, early, near, t, left_side)

    def _finish_delayed(self, group, out, early, near, t, left_side):
        """The stage reads ``out`` (E, transmitted rows) narrowed to the group's rows, with the
        history where a link's delay has not passed and the general read where an extra point
        lies in the interval."""
        if group.rows is not None:
            out = out[:, group.rows]
        if early is not None:
            out = np.where(early[:, None], group.history, out)
        if near is not None and near.size:
            out[near] = self._general(group, near, t - group.lag[near], left_side)
        return out

    def _window_pairs(self, agents: np.ndarray, left: np.ndarray) -> np.ndarray:
        """(R, 2, kinds, signals) the grid points at times ``left`` and ``left`` + 1 (steps,
        whole) of each of ``agents``, from the window (rows agent 2 slots + slot of
        :attr:`_window_points`; extra points follow them): one gather of two adjacent points. Times
        before 0 give the window's initial values (finite; such reads are replaced by the history)."""
        row = agents * (2 * self.slots) + left % self.slots
        return np.take(self._window_points, np.stack([row, row + 1], axis=1), axis=0)

    def _window_plan(self, stages: tuple[float, ...]):
        """The sparse matrix mapping the window of grid points (times k - L - 1 .. k, L the
        longest whole lag) to all the link sums at the stages t_k + c h, c in ``stages``: each
        link's interpolation weights times its link weight, one entry per point it reads. Its
        columns address the flat window from the first slot of the step's window on, so one
        plan serves every step.

        Read with cubic Hermite, the window holds every agent's values and one-sided
        derivatives (agent a's time k - L - 1 + r at a 2 slots K C + r K C, K = 3 kinds and C
        signals) and the sums come out receiver-major (N, stages, width); read at whole lags
        it is the ring twice over (time k - L - 1 + r of agent a at (r N + a) C) and the sums
        come out as the stepper takes them, (stages, width, N)."""
        key = ("window", stages)
        plan = self._plans.get(key)
        if plan is not None:
            return plan
        n, m, base, ncols = self.n, self.m, self.slots - 2, self.ncols   # window row of time k + r is r + base
        out_width = len(stages) * self.width
        if self._window is not None:
            point, per_agent = self._window.shape[2] * ncols, self._window[0].size
            length = n * per_agent - (self.slots - 1) * point     # the shortest window (the last slot's)

            def column(agents, when, kind, signal):
                return agents * per_agent + when * point + kind * ncols + signal

            def row(stage, entry):
                return self.links.to * out_width + stage * self.width + entry
        else:
            length = self.slots * n * ncols

            def column(agents, when, kind, signal):
                return (when * n + agents) * ncols + signal

            def row(stage, entry):
                return (stage * self.width + entry) * n + self.links.to
        rows, cols, vals = [], [], []
        for (stage, c), group in itertools.product(enumerate(stages), self._reads):
            x = c - group.theta
            inside = x > 0
            left = np.where(inside, -group.whole, -group.whole - 1) + base
            s = np.where(inside, x, 1.0 + x)
            if self.hermite:
                h00, h10, h01, h11 = hermite_weights(s)
                reads = ((left, 0, h00), (left, 1, self.step * h10), (left + 1, 0, h01), (left + 1, 2, self.step * h11))
            else:
                reads = ((left, 0, 1.0 - s), (left + 1, 0, s))
            for i in group.out_index:
                spec = self.specs[i]
                x_ij = self.links.weights(spec.weight)
                for d in range(m):
                    signal = spec.signal_rows.start + d
                    for when, kind, coef in reads:
                        rows.append(row(stage, i * m + d))
                        cols.append(column(group.agents, when, kind, signal))
                        vals.append(x_ij * coef)
        plan = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                             shape=(out_width * n, length))
        plan.sum_duplicates()
        plan.eliminate_zeros()          # an exact read's weight on the point before it
        self._plans[key] = plan
        self._window_products[stages] = product(plan)      # split across threads when large
        return plan

    def _window_sums(self, k: int, c: float) -> np.ndarray:
        """The link sums at t_k + c h from the window of grid points (see :meth:`_window_plan`).

        A step's stages read only the past (h is at most the smallest delay), so the midpoint
        (c = 1/2) computes the end's sums (c = 1) in the same product: both stages read the same
        senders' points, which are then fetched into the cache once."""
        if c == 1.0 and self._window_end is not None and self._window_end[0] == k:
            out, self._window_end = self._window_end[1], None
            return out
        stages = (0.5, 1.0) if c == 0.5 else (c,)
        plan, times = self._window_plan(stages), self._window_products[stages]
        first_slot = (k - (self.slots - 2)) % self.slots
        if self._window is None:                   # the ring twice over: (stages, width, N) rows
            first = first_slot * self.n * self.ncols
            sums = times(self._ring_twice_flat[first:first + plan.shape[1]]).reshape(
                len(stages), self.width, self.n)
            if c == 0.5:
                self._window_end = (k, sums[1])
            return sums[0]
        first = first_slot * self._window[0, 0].size
        sums = times(self._window_flat[first:first + plan.shape[1]]).reshape(self.n, len(stages), self.width)
        if c == 0.5:
            self._window_end = (k, np.ascontiguousarray(sums[:, 1].T))
        return np.ascontiguousarray(sums[:, 0].T)

    def sums(self, k, c, *, side="right"):
        left_side = side == "left"
        windowed = self._window is not None or self._ring_twice is not None
        on_grid = self._ring_twice is not None and c == 0.0 and not left_side     # (see __init__)
        if windowed and k > self._node_phase_end and (on_grid or k + c > self.max_lag + 1.0):
            # every read is past the history (or on the grid of the ring that holds it) and
            # clear of extra points
            out = self._window_sums(k, c)
            if self._leader is not None:
                self._leader.add(out, k + c, self.step, left_side)
            return out
        if self._direct:
            group = self._reads[0]
            out = _gather_sum(group, self._delayed(group, k, c, left_side))
        else:
            out = np.zeros((self.width, self.n))
            for group in self._reads:
                group.scatter(out, _gather_sum(group, self._delayed(group, k, c, left_side)), self.m)
        if self._leader is not None:
            self._leader.add(out, k + c, self.step, left_side)
        return out

    # ------------------------------------------------------------------ reading at any time
    def _general(self, group, e: np.ndarray, s: np.ndarray, left_side: bool) -> np.ndarray:
        """(len(e), signal rows) delayed values of links ``e`` at sender times ``s`` (steps, >= 0):
        one-sided Hermite (or linear) interpolation on the piece of the sender's trajectory
        holding each point (grid points and extra stored points)."""
        agents = group.agents[e]
        interval = np.floor(s).astype(np.int64)
        frac = s - interval
        take = np.take
        lo_frac, hi_frac = np.zeros(e.size), np.ones(e.size)
        # the piece's ends: extra stored points where the interval holds some on that side,
        # the grid points around the interval otherwise (gathered only where used)
        grid_lo = grid_hi = None
        lo_parts, hi_parts = [], []
        nodes = self._nodes
        if nodes is not None:
            inside = (interval >= 0) & (interval <= nodes.last_interval)
            key = np.full(e.size, -1, dtype=np.int64)
            key[inside] = nodes.table[agents[inside], interval[inside]]
            has = np.flatnonzero(key >= 0)
            if has.size:
                kk = key[has]
                count = self._points_before(kk, frac[has], left_side)
                use_lo = count > 0
                if use_lo.any():
                    sel, kl, cl = has[use_lo], kk[use_lo], count[use_lo] - 1
                    ids = nodes.ids[kl, cl]
                    lo_frac[sel] = nodes.frac[kl, cl]
                    lo_parts.append((sel, ids))
                use_hi = count < nodes.counts[kk]
                if use_hi.any():
                    sel, kh, ch = has[use_hi], kk[use_hi], count[use_hi]
                    ids = nodes.ids[kh, ch]
                    hi_frac[sel] = nodes.frac[kh, ch]
                    hi_parts.append((sel, ids))
                if lo_parts and self._window is None:
                    grid_lo = np.ones(e.size, dtype=bool)
                    grid_lo[lo_parts[0][0]] = False
                    grid_lo = np.flatnonzero(grid_lo)
                if hi_parts and self._window is None:
                    grid_hi = np.ones(e.size, dtype=bool)
                    grid_hi[hi_parts[0][0]] = False
                    grid_hi = np.flatnonzero(grid_hi)
        if self._window is not None:
            # both ends of every piece in one gather: grid points from the window, extra points
            # from the rows after it; then (signals, reads) rows, the weights broadcast along the reads
            row = agents * (2 * self.slots) + interval % self.slots
            ends_at = np.stack([row, row + 1], axis=1)
            grid_rows = self._window.shape[0] * self._window.shape[1]
            for end, parts in ((0, lo_parts), (1, hi_parts)):
                for sel, ids in parts:
                    ends_at[sel, end] = grid_rows + ids
            pairs = _by_quantity(np.take(self._window_points, ends_at, axis=0))
            lo_val, hi_val = pairs[0, 0], pairs[1, 0]
            lo_der, hi_der = pairs[0, 1], pairs[1, 2]          # the window is read with cubic Hermite only
            out = self._interpolate(frac, lo_frac, hi_frac, lo_val, lo_der, hi_val, hi_der, axis=1).T
            return out if group.rows is None else out[:, group.rows]
        lo_col = (interval % self.slots) * self.n + agents
        hi_col = lo_col + self.n
        hi_col[hi_col >= self.slots * self.n] -= self.slots * self.n

        def ends(col, grid, parts, ring_der, node_der):
            # values (and derivatives) at one end of every read's piece
            if grid is None:
                return take(self.values, col, axis=0), (take(ring_der, col, axis=0) if self.hermite else None)
            val = np.empty((e.size, self.ncols))
            der = np.empty((e.size, self.ncols)) if self.hermite else None
            c = col[grid]
            val[grid] = take(self.values, c, axis=0)
            if self.hermite:
                der[grid] = take(ring_der, c, axis=0)
            for sel, ids in parts:
                val[sel] = take(nodes.values, ids, axis=0)
                if self.hermite:
                    der[sel] = take(node_der, ids, axis=0)
            return val, der

        lo_val, lo_der = ends(lo_col, grid_lo, lo_parts, self.dright, None if nodes is None else nodes.dright)
        hi_val, hi_der = ends(hi_col, grid_hi, hi_parts, self.dleft, None if nodes is None else nodes.dleft)
        out = self._interpolate(frac, lo_frac, hi_frac, lo_val, lo_der, hi_val, hi_der, axis=0)
        return out if group.rows is None else out[:, group.rows]

    def _interpolate(self, frac, lo_frac, hi_frac, lo_val, lo_der, hi_val, hi_der, *, axis: int):
        """The reads at ``frac`` (R,) on pieces from ``lo_frac`` to ``hi_frac`` (fractions of
        their grid interval) with the given end values and one-sided derivatives (overwritten;
        the reads along ``axis``)."""
        along = (slice(None), None) if axis == 0 else (None, slice(None))
        length = (hi_frac - lo_frac)[along]
        u = (frac[along] - lo_frac[along]) / length
        if self.hermite:
            h00, h10, h01, h11 = hermite_weights(u)
            hl = self.step * length
            out = lo_val
            out *= h00
            lo_der *= h10 * hl
            out += lo_der
            hi_val *= h01
            out += hi_val
            hi_der *= h11 * hl
            out += hi_der
        else:
            out = (1.0 - u) * lo_val + u * hi_val
        return out

    def _points_before(self, keys: np.ndarray, frac: np.ndarray, left_side: bool) -> np.ndarray:
        """How many extra points of each (agent, interval) key lie before the read at ``frac``
        within the interval (at the read itself: counted when reading from above). The points
        of a key are sorted and inf-padded, so a read leaves the count as soon as one point is
        not before it: the work is the points actually passed, not the padded width."""
        nodes = self._nodes
        before = np.less if left_side else np.less_equal
        count = np.zeros(keys.size, dtype=np.int64)
        rows = np.arange(keys.size)
        for j in range(nodes.frac.shape[1]):
            rows = rows[before(nodes.frac[keys[rows], j], frac[rows])]
            if rows.size == 0:
                break
            count[rows] += 1
        return count

    def sums_at(self, agents, tau, *, side):
        agents = np.asarray(agents, dtype=np.int64)
        tau = np.asarray(tau, dtype=float)
        left_side = side == "left"
        out = np.zeros((self.width, agents.size))
        for group in self._reads:
            counts = group.indptr[agents + 1] - group.indptr[agents]
            if counts.sum() == 0:
                continue
            pos = np.repeat(np.arange(agents.size), counts)
            offs = np.arange(pos.size) - np.repeat(np.cumsum(counts) - counts, counts)
            e = group.by_receiver[np.repeat(group.indptr[agents], counts) + offs]
            s = tau[pos] - group.lag[e]
            early = (s < 0) | ((s == 0) & left_side)
            late = np.flatnonzero(~early)
            if late.size == e.size:
                vals = self._general(group, e, s, left_side)
            else:
                vals = np.where(early[:, None], group.history[e], 0.0)
                if late.size:
                    vals[late] = self._general(group, e[late], s[late], left_side)
            vals *= np.take(group.weights, e, axis=0)
            # the links are grouped by receiver (pos ascending): one sum per run
            has = np.flatnonzero(counts)
            part = np.zeros((agents.size, vals.shape[1]))
            part[has] = np.add.reduceat(vals, np.cumsum(counts)[has] - counts[has], axis=0)
            group.scatter(out, part.T, self.m)
        if self._leader is not None:
            self._leader.add_at(out, agents, tau, self.step, left_side)
        return out

    # ------------------------------------------------------------------ breakpoints
    def breakpoints(self, max_order, horizon):
        links = self.links
        tol = WHOLE_STEP_TOL
        # the agents whose signals a receiver reads over each link: the sender, and the receiver
        # itself when a sum reads its own delayed signal
        read_from = np.concatenate([g.agents for g in self._reads]) if self._reads else np.zeros(0, np.int64)
        read_to = np.concatenate([links.to for _ in self._reads]) if self._reads else read_from
        read_lag = np.concatenate([self.lag for _ in self._reads]) if self._reads else np.zeros(0)
        # the switch-on of each link's input at t = T_ij (leader links included): a jump (order 0)
        # after a zero history; after a constant history (the signal's value at t = 0) the value
        # is continuous and only its derivative jumps (order 1)
        start_agents = np.concatenate([read_to, links.leader_to])
        start_tau = np.concatenate([read_lag, self.leader_lag])
        start_order = np.concatenate([self._constant[read_from], self._constant[links.leader_to]]).astype(np.int64)
        level_agents, level_tau = _unique_times(start_agents[start_order == 0], start_tau[start_order == 0],
                                                horizon, tol)
        found = [(level_agents, level_tau, np.zeros(level_agents.size, dtype=np.int64))]
        for order in range(1, max_order + 1):
            new_agents, new_tau = [start_agents[start_order == order]], [start_tau[start_order == order]]
            if level_agents.size and read_from.size:
                # a breakpoint of agent j at tau reaches its reader i at tau + T_ij, one derivative smoother
                srt = np.argsort(level_agents, kind="stable")
                la, lt = level_agents[srt], level_tau[srt]
                ptr = np.concatenate([[0], np.cumsum(np.bincount(la, minlength=self.n))])
                counts = ptr[read_from + 1] - ptr[read_from]
                e = np.repeat(np.arange(read_from.size), counts)
                offs = np.arange(e.size) - np.repeat(np.cumsum(counts) - counts, counts)
                new_agents.append(read_to[e])
                new_tau.append(lt[ptr[read_from[e]] + offs] + read_lag[e])
            level_agents, level_tau = _unique_times(np.concatenate(new_agents), np.concatenate(new_tau), horizon, tol)
            found.append((level_agents, level_tau, np.full(level_agents.size, order, dtype=np.int64)))
        agents, tau, order = (np.concatenate(parts) for parts in zip(*found))
        # one entry per (agent, instant): the lowest order wins
        srt = np.lexsort((order, tau, agents))
        agents, tau, order = agents[srt], tau[srt], order[srt]
        keep = np.ones(agents.size, dtype=bool)
        keep[1:] = (agents[1:] != agents[:-1]) | (np.abs(tau[1:] - tau[:-1]) > tol * np.maximum(1.0, tau[1:]))
        return agents[keep], tau[keep], order[keep]


def _by_quantity(pairs: np.ndarray) -> np.ndarray:
    """(2, kinds, signals, R) the gathered points (R, 2, kinds, signals) with every quantity a
    contiguous row: an (R, signals) slice of the gather is neither C- nor Fortran-ordered, so
    every operation on it runs an inner loop per read (6x slower on 60,000 reads)."""
    return np.ascontiguousarray(pairs.transpose(1, 2, 3, 0))


def _gather_sum(group, delayed: np.ndarray) -> np.ndarray:
    """(rows, N) every receiver's weighted sum over its links of ``delayed`` (E, rows)."""
    if len(group.gathers) == 1:
        (cols, g), = group.gathers
        if cols is None:                          # dense: weights not folded in
            return (group.weights * delayed).T @ g
        if isinstance(cols, str):                 # sparse, unweighted: the reads are weighted first
            return np.ascontiguousarray((g @ (group.weights * delayed)).T)
        return np.ascontiguousarray((g @ delayed).T)
    out = np.empty((delayed.shape[1], group.indptr.size - 1))
    for cols, g in group.gathers:
        out[cols] = delayed[:, cols].T @ g if isinstance(g, np.ndarray) else (g @ delayed[:, cols]).T
    return out


def _unique_times(agents: np.ndarray, tau: np.ndarray, horizon: float, tol: float):
    """Distinct (agent, tau) pairs with 0 < tau < horizon, tau within ``tol`` merged."""
    sel = (tau > 0) & (tau < horizon)
    agents, tau = agents[sel].astype(np.int64), tau[sel]
    if agents.size == 0:
        return agents, tau
    srt = np.lexsort((tau, agents))
    agents, tau = agents[srt], tau[srt]
    keep = np.ones(agents.size, dtype=bool)
    keep[1:] = (agents[1:] != agents[:-1]) | (np.abs(tau[1:] - tau[:-1]) > tol * np.maximum(1.0, tau[1:]))
    return agents[keep], tau[keep]


@dataclass
class _ReadGroup:
    """The links read for the sums of one source, with their constant read data (E links)."""

    source: str
    out_index: list               # which of the protocol's sums these are
    agents: np.ndarray            # (E,) the agent whose signal each link reads
    rows: np.ndarray | None       # transmitted rows the sums read (None: all, in order)
    weights: np.ndarray           # (E, rows) x_ij of each sum row
    history: np.ndarray           # (E, rows) what a link delivers before T_ij
    whole: np.ndarray             # (E,) floor(T / h)
    theta: np.ndarray             # (E,) T / h - floor(T / h)
    lag: np.ndarray               # (E,) T / h
    gathers: list                 # (rows, link -> receiver matrix): dense (E, N) unweighted (rows None), sparse
                                  # (N, E) unweighted over every row (rows "weighted"), or
                                  # sparse (N, E) with the weights folded in, one per run of sums
    by_receiver: np.ndarray       # links sorted by receiver
    indptr: np.ndarray            # (N + 1,) each receiver's range in by_receiver

    def scatter(self, out: np.ndarray, part: np.ndarray, m: int) -> None:
        """Add this group's sums (its specs' rows, in order) into the full sums array."""
        for j, k in enumerate(self.out_index):
            out[k * m:(k + 1) * m] += part[j * m:(j + 1) * m]


@dataclass
class _LeaderTerms:
    """Leader links, evaluated exactly: the leader's signals are polynomials in t. Arrays are
    (sum rows, E0); each agent has at most one leader link."""

    to: np.ndarray
    lag: np.ndarray
    after0: np.ndarray
    after1: np.ndarray
    before: np.ndarray

    n: int

    def __post_init__(self):
        self.lag_max = float(self.lag.max())
        # after every switch-on, the terms of all receivers are dense0 + dense1 t
        self.dense0 = np.zeros((self.after0.shape[0], self.n))
        self.dense1 = np.zeros_like(self.dense0)
        self.dense0[:, self.to] = self.after0
        self.dense1[:, self.to] = self.after1

    def add(self, out, tau: float, step: float, left_side: bool) -> None:
        """Add every leader link's terms at time tau (steps) to its receiver's column of ``out``."""
        if tau > self.lag_max:
            out += self.dense0
            out += self.dense1 * (tau * step)
            return
        terms = self.after0 + self.after1 * (tau * step)
        early = (tau < self.lag) | ((tau == self.lag) & left_side)
        out[:, self.to] += np.where(early, self.before, terms)

    def add_at(self, out, agents, tau, step, left_side) -> None:
        """Add the leader terms of the receivers ``agents`` (sorted) at their times ``tau`` (steps)."""
        pos = np.minimum(np.searchsorted(agents, self.to), agents.size - 1)
        link = np.flatnonzero(agents[pos] == self.to)
        if link.size:
            at = pos[link]
            t = tau[at]
            early = (t < self.lag[link]) | ((t == self.lag[link]) & left_side)
            terms = self.after0[:, link] + self.after1[:, link] * (t * step)
            out[:, at] += np.where(early, self.before[:, link], terms)


@dataclass
class _Nodes:
    """Extra stored points of the senders' trajectories, keyed by (agent, grid interval)."""

    table: np.ndarray             # (N, intervals) key index, -1 without points
    frac: np.ndarray              # (keys, width) positions in the interval, sorted, inf-padded
    ids: np.ndarray               # (keys, width) point ids, -1 padding
    counts: np.ndarray            # (keys,) points per key
    values: np.ndarray            # (points, c)
    dleft: np.ndarray
    dright: np.ndarray
    last_interval: int
