"""The validated network of the paper: who receives from whom, with which weights and delays.

Conventions kept from the paper (Section II-A): agents are **labelled** ``1..n`` (the virtual
leader is vertex ``0``) in files, messages, JSON and every constructor that takes agents
(:meth:`Network.from_edges`, :meth:`Network.from_arrays`, :func:`make_leader`,
:meth:`Network.from_networkx`). Arrays are indexed by **position** ``0..n-1``: the fields
``Network.to`` / ``Network.frm`` and ``Leader.to`` hold positions, and row ``i`` of every
(n, ...) array is agent ``i + 1``. ``w_ij > 0`` means agent *i* receives from agent *j*;
``T_ij`` is the delay of that link. ``W`` (position coupling, eq. 6) and ``B`` (observer, eq. 4)
share one edge set.

The edge list is the primary representation, so that 10^6-agent sparse graphs stay cheap;
dense ``W``, ``B``, ``T`` are derived on demand for small networks. Every array of a network is
read-only, and the facts derived from it (the spanning tree, gamma, the delay systems) are
computed once and cached on the object.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.sparse as sp

from delaycons.limits import MAX_MAGNITUDE, MIN_POSITIVE

__all__ = ["Leader", "Network", "NetworkError", "make_leader"]


class NetworkError(ValueError):
    """A network that violates the model's assumptions; the message names the entry."""


def _frozen(arr: np.ndarray) -> np.ndarray:
    arr = np.array(arr, copy=True)
    arr.setflags(write=False)
    return arr


def _float_array(name: str, value, *, ndim: int = 1) -> np.ndarray:
    """A float array of exactly ``ndim`` dimensions; strings, booleans and objects are refused."""
    arr = np.asarray(value)
    if arr.dtype.kind not in "iuf" and arr.size:
        raise NetworkError(f"{name} must hold numbers, got {arr.dtype.name} values")
    arr = arr.astype(float)
    if arr.ndim != ndim:
        raise NetworkError(f"{name} must be a {ndim}-dimensional array, got shape {arr.shape}")
    return arr


def _index_array(name: str, value, *, base: int) -> np.ndarray:
    """Whole-number agent labels (``base`` 1) or positions (``base`` 0) as a 0-based int array."""
    arr = np.asarray(value)
    if arr.ndim != 1:
        raise NetworkError(f"{name} must be a 1-dimensional array, got shape {arr.shape}")
    if arr.size and arr.dtype.kind not in "iuf":
        raise NetworkError(f"{name} must hold whole-number agent labels, got {arr.dtype.name} values")
    if arr.dtype.kind == "f":
        bad = np.flatnonzero(~np.isfinite(arr) | (arr != np.round(arr)))
        if bad.size:
            raise NetworkError(f"{name}[{bad[0]}] = {arr[bad[0]]!r} is not a whole-number agent label")
    return arr.astype(np.int64) - base


def _positive_whole(name: str, value) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, np.integer, float)):
        raise NetworkError(f"{name} must be a positive whole number, got {value!r}")
    if isinstance(value, float) and (not np.isfinite(value) or value != int(value)):
        raise NetworkError(f"{name} must be a positive whole number, got {value!r}")
    if int(value) < 1:
        raise NetworkError(f"{name} must be a positive whole number, got {value!r}")
    return int(value)


def _positive_finite(where: str, vals: np.ndarray) -> None:
    bad = np.flatnonzero(~np.isfinite(vals) | (vals <= 0))
    if bad.size:
        k = bad[0]
        raise NetworkError(f"{where.format(k=k)} must be a finite number > 0, got {vals[k]}")


@dataclass(frozen=True, eq=False)
class Leader:
    """A constant-velocity virtual leader (vertex 0, Section IV).

    Build with :func:`make_leader` (agent labels); the constructor takes positions and validates
    everything but the agent range, which the owning :class:`Network` checks.

    Parameters
    ----------
    position : (m,) array
        q_L(0).
    velocity : (m,) array
        The constant velocity q̇_L.
    to : (E0,) int array
        0-based positions of the agents that receive from the leader.
    w, b, delay : (E0,) arrays
        w_i0, b_i0 and T_i0 (s) of those links, each > 0.
    """

    position: np.ndarray
    velocity: np.ndarray
    to: np.ndarray
    w: np.ndarray
    b: np.ndarray
    delay: np.ndarray

    def __post_init__(self):
        pos = _float_array("leader.position", self.position)
        vel = _float_array("leader.velocity", self.velocity)
        if pos.shape != vel.shape:
            raise NetworkError(f"leader.position has {pos.size} entries but leader.velocity has {vel.size}")
        for label, arr in (("position", pos), ("velocity", vel)):
            if not np.all(np.isfinite(arr)):
                raise NetworkError(f"leader.{label} must be finite, got {arr.tolist()}")
        to = _index_array("leader.edges.to", self.to, base=0)
        arrays = {"w": _float_array("leader.edges.w", self.w), "b": _float_array("leader.edges.b", self.b),
                  "delay": _float_array("leader.edges.delay", self.delay)}
        if not all(a.shape == to.shape for a in arrays.values()):
            raise NetworkError("leader edge arrays must have equal lengths")
        if to.size == 0:
            raise NetworkError("leader.edges must list at least one agent that receives from the leader")
        uniq, counts = np.unique(to, return_counts=True)
        if np.any(counts > 1):
            agent = uniq[counts > 1][0]
            k = int(np.flatnonzero(to == agent)[1])
            raise NetworkError(f"leader.edges[{k}] duplicates the leader link to agent {agent + 1}")
        for label, vals in arrays.items():
            _positive_finite(f"leader.edges[{{k}}].{label}", vals)
        for name, arr in (("position", pos), ("velocity", vel), ("to", to), *arrays.items()):
            object.__setattr__(self, name, _frozen(arr))

    @property
    def dof(self) -> int:
        return int(self.velocity.shape[0])

    def dense(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(w_i0, b_i0, T_i0) as length-n vectors, zero where agent i has no leader link."""
        out = [np.zeros(n), np.zeros(n), np.zeros(n)]
        for vec, values in zip(out, (self.w, self.b, self.delay)):
            vec[self.to] = values
        return out[0], out[1], out[2]

    def weights(self, which: str) -> np.ndarray:
        """w_i0 (``"w"``) or b_i0 (``"b"``) of the leader links."""
        return {"w": self.w, "b": self.b}[_which(which)]

    def _key(self):
        return tuple(a.tobytes() for a in (self.position, self.velocity, self.to, self.w, self.b, self.delay))

    def __eq__(self, other):
        if not isinstance(other, Leader):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    def __repr__(self):
        agents = [int(i) + 1 for i in self.to]
        return f"Leader(velocity={self.velocity.tolist()}, to agents {agents})"


def make_leader(position, velocity, to, w, b, delay) -> Leader:
    """A leader from agent **labels** ``to`` (1..n), with w_i0, b_i0 and T_i0 of each link."""
    return Leader(position=position, velocity=velocity, to=_index_array("leader.edges.to", to, base=1),
                  w=w, b=b, delay=delay)


def _which(which: str) -> str:
    if which not in ("w", "b"):
        raise ValueError(f"which must be 'w' (W, positions) or 'b' (B, observer), got {which!r}")
    return which


@dataclass(frozen=True, eq=False)
class Network:
    """A directed network with one constant delay per link.

    Build it from agent labels with :meth:`from_edges`, :meth:`from_arrays`,
    :meth:`from_networkx`, or from dense matrices with :meth:`from_matrices`. The fields hold
    0-based positions; direct construction validates them the same way.

    Parameters
    ----------
    n : int
        Number of agents.
    dof : int
        m, the dimension of each agent's configuration.
    to, frm : (E,) int arrays
        0-based positions of receiver i and sender j of each link (information flows j -> i).
    w, b : (E,) arrays
        w_ij (eq. 1, 6) and b_ij (eq. 4) of each link, > 0.
    delay : (E,) array
        T_ij in seconds, > 0.
    leader : Leader or None
    name : str
    """

    n: int
    dof: int
    to: np.ndarray
    frm: np.ndarray
    w: np.ndarray
    b: np.ndarray
    delay: np.ndarray
    leader: Leader | None = None
    name: str = field(default="network")

    def __post_init__(self):
        n = _positive_whole("agents", self.n)
        dof = _positive_whole("dof", self.dof)
        to = _index_array("edges.to", self.to, base=0)
        frm = _index_array("edges.from", self.frm, base=0)
        e = to.shape[0]
        w, b = _float_array("edges.w", self.w), _float_array("edges.b", self.b)
        delay = _float_array("edges.delay", self.delay)
        if not (frm.shape[0] == w.shape[0] == b.shape[0] == delay.shape[0] == e):
            raise NetworkError("edge arrays must have equal lengths")
        for label, idx in (("to", to), ("from", frm)):
            bad = np.flatnonzero((idx < 0) | (idx >= n))
            if bad.size:
                k = bad[0]
                raise NetworkError(f"edges[{k}].{label} = {idx[k] + 1} is not an agent (labels are 1..{n})")
        loops = np.flatnonzero(to == frm)
        if loops.size:
            k = loops[0]
            raise NetworkError(f"edges[{k}] is a self-loop on agent {to[k] + 1}")
        for label, vals in (("w", w), ("b", b), ("delay", delay)):
            _positive_finite(f"edges[{{k}}].{label}", vals)
        order = np.argsort(to * n + frm, kind="stable")       # by (receiver, sender)
        to, frm, w, b, delay = to[order], frm[order], w[order], b[order], delay[order]
        dup = np.flatnonzero((np.diff(to) == 0) & (np.diff(frm) == 0))
        if dup.size:
            k = dup[0]
            first, second = sorted((order[k], order[k + 1]))
            raise NetworkError(f"edges[{second}] duplicates edges[{first}]: link {frm[k] + 1} -> {to[k] + 1}")
        if self.leader is not None:
            if not isinstance(self.leader, Leader):
                raise NetworkError(f"leader must be a Leader (see make_leader), got {type(self.leader).__name__}")
            if self.leader.dof != dof:
                raise NetworkError(f"leader.velocity must have {dof} entries (dof), got {self.leader.dof}")
            bad = np.flatnonzero(self.leader.to >= n)
            if bad.size:
                k = bad[0]
                raise NetworkError(f"leader.edges[{k}].to = {self.leader.to[k] + 1} is not an agent "
                                   f"(labels are 1..{n})")
        if not isinstance(self.name, str):
            raise NetworkError(f"name must be a string, got {self.name!r}")
        for label, value in (("n", n), ("dof", dof), ("to", _frozen(to)), ("frm", _frozen(frm)),
                             ("w", _frozen(w)), ("b", _frozen(b)), ("delay", _frozen(delay))):
            object.__setattr__(self, label, value)

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_edges(cls, n: int, edges, *, dof: int = 1, leader: Leader | None = None,
                   name: str = "network") -> "Network":
        """Build from an iterable of ``(to, from, w, b, delay)`` with agent labels 1..n."""
        rows = list(edges)
        if not rows:
            return cls.from_arrays(n, [], [], [], [], [], dof=dof, leader=leader, name=name)
        try:
            arr = np.asarray(rows, dtype=float)
        except (TypeError, ValueError):
            raise NetworkError("edges must be (to, from, w, b, delay) tuples of numbers") from None
        if arr.ndim != 2 or arr.shape[1] != 5:
            raise NetworkError("edges must be (to, from, w, b, delay) tuples")
        return cls.from_arrays(n, arr[:, 0], arr[:, 1], arr[:, 2], arr[:, 3], arr[:, 4], dof=dof,
                               leader=leader, name=name)

    @classmethod
    def from_arrays(cls, n: int, to, frm, w, b, delay, *, dof: int = 1,
                    leader: Leader | None = None, name: str = "network") -> "Network":
        """Build from edge arrays whose endpoints ``to``, ``frm`` are agent labels 1..n.

        Validates, and sorts links by (receiver, sender).
        """
        return cls(n=n, dof=dof, to=_index_array("edges.to", to, base=1),
                   frm=_index_array("edges.from", frm, base=1), w=w, b=b, delay=delay, leader=leader,
                   name=name)

    @classmethod
    def from_matrices(cls, W, B, T, *, dof: int = 1, leader: Leader | None = None,
                      name: str = "network") -> "Network":
        """Build from dense n x n ``W``, ``B``, ``T`` (entry [i, j]: agent i + 1 receives from j + 1)."""
        mats = {}
        for label, value in (("W", W), ("B", B), ("T", T)):
            arr = _float_array(label, value, ndim=2)
            if arr.shape[0] != arr.shape[1]:
                raise NetworkError(f"{label} must be a square matrix, got shape {arr.shape}")
            bad = np.argwhere(~np.isfinite(arr) | (arr < 0))
            if bad.size:
                i, j = bad[0]
                raise NetworkError(f"{label}[{i + 1}][{j + 1}] must be finite and >= 0, got {arr[i, j]}")
            mats[label] = arr
        n = mats["W"].shape[0]
        for label in ("B", "T"):
            if mats[label].shape != (n, n):
                raise NetworkError(f"{label} must have shape ({n}, {n}) like W, got {mats[label].shape}")
        for label in ("W", "B", "T"):
            diag = np.flatnonzero(np.diag(mats[label]) != 0)
            if diag.size:
                i = diag[0]
                raise NetworkError(f"{label}[{i + 1}][{i + 1}] is a self-loop on agent {i + 1}")
        support_w, support_b = mats["W"] > 0, mats["B"] > 0
        diff = np.argwhere(support_w != support_b)
        if diff.size:
            i, j = diff[0]
            raise NetworkError(f"W and B have different edge sets: W[{i + 1}][{j + 1}] = {mats['W'][i, j]}"
                               f" but B[{i + 1}][{j + 1}] = {mats['B'][i, j]}")
        missing = np.argwhere(support_w & (mats["T"] <= 0))
        if missing.size:
            i, j = missing[0]
            raise NetworkError(f"T[{i + 1}][{j + 1}] must be > 0 on the link {j + 1} -> {i + 1}, got {mats['T'][i, j]}")
        stray = np.argwhere(~support_w & (mats["T"] != 0))
        if stray.size:
            i, j = stray[0]
            raise NetworkError(f"T[{i + 1}][{j + 1}] = {mats['T'][i, j]} but there is no link {j + 1} -> {i + 1}")
        to, frm = np.nonzero(support_w)
        return cls(n=n, dof=dof, to=to, frm=frm, w=mats["W"][to, frm], b=mats["B"][to, frm],
                   delay=mats["T"][to, frm], leader=leader, name=name)

    @classmethod
    def from_networkx(cls, graph, *, dof: int = 1, leader: Leader | None = None,
                      name: str | None = None) -> "Network":
        """Build from a networkx ``DiGraph`` whose nodes are the agent labels 1..n.

        An edge ``u -> v`` means information flows from u to v: agent v receives from agent u.
        Edge attributes: ``w`` (required), ``b`` (defaults to ``w``) and ``delay`` (s, required).
        The graph's ``name`` attribute, when set, names the network.
        """
        import networkx as nx
        if not isinstance(graph, nx.DiGraph) or graph.is_multigraph():
            raise NetworkError(f"from_networkx needs a networkx DiGraph, got {type(graph).__name__}")
        nodes = list(graph.nodes)
        n = len(nodes)
        whole = all(isinstance(v, (int, np.integer)) and not isinstance(v, bool) for v in nodes)
        if n == 0 or not whole or sorted(int(v) for v in nodes) != list(range(1, n + 1)):
            raise NetworkError(f"the DiGraph's nodes must be the agent labels 1..{n}, got {sorted(map(str, nodes))[:6]}")
        to, frm, w, b, delay = [], [], [], [], []
        for u, v, data in graph.edges(data=True):
            for key in ("w", "delay"):
                if key not in data:
                    raise NetworkError(f"edge {u} -> {v} has no attribute {key!r}")
            to.append(v)
            frm.append(u)
            w.append(data["w"])
            b.append(data.get("b", data["w"]))
            delay.append(data["delay"])
        label = name if name is not None else graph.graph.get("name") or "network"
        return cls.from_arrays(n, np.asarray(to, dtype=np.int64), np.asarray(frm, dtype=np.int64),
                               np.asarray(w, dtype=float), np.asarray(b, dtype=float),
                               np.asarray(delay, dtype=float), dof=dof, leader=leader, name=str(label))

    def to_networkx(self):
        """The network as a networkx ``DiGraph`` (nodes 1..n, edge j -> i with ``w``, ``b``, ``delay``).

        The leader is not part of the graph (it is not an agent); keep ``network.leader``.
        ``Network.from_networkx(net.to_networkx(), dof=net.dof, leader=net.leader)`` gives back
        an equal network.
        """
        import networkx as nx
        graph = nx.DiGraph(name=self.name)
        graph.add_nodes_from(range(1, self.n + 1))
        for i, j, w, b, t in zip(self.to.tolist(), self.frm.tolist(), self.w.tolist(), self.b.tolist(),
                                 self.delay.tolist()):
            graph.add_edge(j + 1, i + 1, w=w, b=b, delay=t)
        return graph

    # ------------------------------------------------------------------ identity
    def _key(self):
        return (self.n, self.dof, self.to.tobytes(), self.frm.tobytes(), self.w.tobytes(),
                self.b.tobytes(), self.delay.tobytes(), self.leader)

    def __eq__(self, other):
        """Same agents, links, weights, delays and leader (the name is not compared)."""
        if not isinstance(other, Network):
            return NotImplemented
        return self._key() == other._key()

    def __hash__(self):
        return hash(self._key())

    def __repr__(self):
        lead = "" if self.leader is None else f", {self.leader!r}"
        return f"Network({self.name!r}: {self.n} agents, {self.num_edges} links, dof {self.dof}{lead})"

    # ------------------------------------------------------------------ derived views
    @property
    def num_edges(self) -> int:
        return int(self.to.shape[0])

    @property
    def shortest_delay(self) -> float:
        """The smallest delay T_ij or T_i0 (s), the leader's links included; inf without links: the
        longest step a continuous-mode run may take."""
        delays = [self.delay] + ([self.leader.delay] if self.leader is not None else [])
        return float(min((d.min() for d in delays if d.size), default=np.inf))

    def edges(self):
        """Iterator of ``(to, from, w, b, delay)`` with agent labels (the :meth:`from_edges` form)."""
        for i, j, w, b, t in zip(self.to.tolist(), self.frm.tolist(), self.w.tolist(), self.b.tolist(),
                                 self.delay.tolist()):
            yield i + 1, j + 1, w, b, t

    def _dense(self, values: np.ndarray) -> np.ndarray:
        out = np.zeros((self.n, self.n))
        out[self.to, self.frm] = values
        out.setflags(write=False)
        return out

    @cached_property
    def W(self) -> np.ndarray:
        """(n, n) weighted adjacency W = [w_ij] (eq. 1)."""
        return self._dense(self.w)

    @cached_property
    def B(self) -> np.ndarray:
        """(n, n) observer adjacency B = [b_ij] (eq. 4)."""
        return self._dense(self.b)

    @cached_property
    def T(self) -> np.ndarray:
        """(n, n) delays T_ij in seconds, 0 where there is no link."""
        return self._dense(self.delay)

    def weights(self, which: str) -> np.ndarray:
        """Edge weights of ``"w"`` (W) or ``"b"`` (B)."""
        return self.w if _which(which) == "w" else self.b

    def adjacency(self, which: str = "w") -> sp.csr_matrix:
        """Sparse (n, n) adjacency of W or B."""
        return sp.csr_matrix((self.weights(which), (self.to, self.frm)), shape=(self.n, self.n))

    def laplacian(self, which: str = "w", *, sparse: bool = False):
        """Laplacian L = D - A of eq. (1), for W (``"w"``) or B (``"b"``)."""
        a = self.adjacency(which)
        lap = sp.diags(np.asarray(a.sum(axis=1)).ravel()) - a
        return lap.tocsr() if sparse else lap.toarray()

    def in_degree_weights(self, which: str = "w") -> np.ndarray:
        """(n,) diagonal of D_w (or D_b): sum_j w_ij."""
        return np.bincount(self.to, weights=self.weights(which), minlength=self.n)

    def delay_compensation(self) -> np.ndarray:
        """(n,) diagonal of D_T = diag(1 + sum_j w_ij T_ij) of eq. (15)/(6), without the leader."""
        return 1.0 + np.bincount(self.to, weights=self.w * self.delay, minlength=self.n)

    def scaled(self, *, gain: float = 1.0, delay_scale: float = 1.0, name: str | None = None) -> "Network":
        """The same graph with every weight w_ij, b_ij (and the leader's w_i0, b_i0) multiplied by
        ``gain`` and every delay T_ij (and T_i0) by ``delay_scale``; both must be finite and > 0.

        The sweeps of a study and the delay-scale axis of a margin are this operation.
        """
        for label, factor in (("gain", gain), ("delay_scale", delay_scale)):
            if isinstance(factor, (bool, np.bool_)) or not np.isfinite(factor) or factor <= 0:
                raise NetworkError(f"{label} must be a finite number > 0, got {factor!r}")
        gain, delay_scale = float(gain), float(delay_scale)
        self._check_scaling("gain", gain, ("w", "b"))
        self._check_scaling("delay_scale", delay_scale, ("delay",))
        lead = self.leader
        if lead is not None:
            lead = Leader(position=lead.position, velocity=lead.velocity, to=lead.to, w=lead.w * gain,
                          b=lead.b * gain, delay=lead.delay * delay_scale)
        return Network(n=self.n, dof=self.dof, to=self.to, frm=self.frm, w=self.w * gain, b=self.b * gain,
                       delay=self.delay * delay_scale, leader=lead, name=self.name if name is None else name)

    def link_label(self, e: int) -> str:
        """"link j -> i" (agents from 1) for follower link ``e``, "leader link 0 -> i" for
        ``e >= num_edges`` (the leader's links, in order, after the followers')."""
        if e < self.num_edges:
            return f"link {int(self.frm[e]) + 1} -> {int(self.to[e]) + 1}"
        return f"leader link 0 -> {int(self.leader.to[e - self.num_edges]) + 1}"

    def _check_scaling(self, label: str, factor: float, fields: tuple[str, ...]) -> None:
        """NetworkError naming the link when ``factor`` takes one of its positive ``fields`` (w, b,
        delay; the leader's too) out of the range a scenario allows (MIN_POSITIVE to MAX_MAGNITUDE):
        gain 1e300 on weights of 2 reached LAPACK as inf and ended in "SVD did not converge"."""
        if factor == 1.0:
            return
        lead = self.leader
        for key in fields:
            values = [np.asarray(getattr(self, key), dtype=float)]
            if lead is not None:
                values.append(np.asarray(getattr(lead, key), dtype=float))
            flat = np.concatenate(values)
            positive = flat > 0
            if not positive.any():
                continue
            scaled = np.where(positive, flat, 1.0) * factor
            bad = np.flatnonzero(positive & ((scaled > MAX_MAGNITUDE) | (scaled < MIN_POSITIVE)))
            if bad.size:
                e = int(bad[0])
                link = self.link_label(e)
                bound = f"more than {MAX_MAGNITUDE:g}" if scaled[e] > MAX_MAGNITUDE else f"less than {MIN_POSITIVE:g}"
                raise NetworkError(f"{label} {factor:g} takes {key} of {link} from {flat[e]:g} to {scaled[e]:.3g}, "
                                   f"{bound} (the range a scenario's numbers may take)")

    def without_leader(self) -> "Network":
        return Network(n=self.n, dof=self.dof, to=self.to, frm=self.frm, w=self.w, b=self.b,
                       delay=self.delay, leader=None, name=self.name)

    def labels(self) -> list[int]:
        return list(range(1, self.n + 1))

    # ------------------------------------------------------------------ cached facts
    @cached_property
    def spanning_tree(self):
        """:class:`delaycons.analysis.graph.SpanningTree` of the follower graph, computed once."""
        from .graph import spanning_tree
        return spanning_tree(self)

    def gamma(self, which: str = "w") -> np.ndarray:
        """gamma of Lemma 1 for L_w or L_b (read-only, computed once per Laplacian).

        Raises ``ValueError`` without a spanning tree, where gamma is not unique.
        """
        cache = self.__dict__.setdefault("_gamma_cache", {})
        if _which(which) not in cache:
            from .graph import consensus_gamma
            cache[which] = _frozen(consensus_gamma(self, which, self.spanning_tree))
        return cache[which]

    def system(self, which: str = "w", *, leader: bool = False):
        """The :class:`~delaycons.analysis.system.DelaySystem` of W (``"w"``, positions, eq. 15)
        or B (``"b"``, observer, eq. 4), grounded by the leader's links when ``leader``
        (Corollary 1, eq. 25). One object per (which, leader), so its derived facts are computed once."""
        cache = self.__dict__.setdefault("_system_cache", {})
        key = (_which(which), bool(leader))
        if key not in cache:
            from .system import DelaySystem
            cache[key] = DelaySystem.from_network(self, which, leader=leader)
        return cache[key]
