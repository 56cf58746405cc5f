"""Consensus protocols as closed-loop linear delay systems, one registry entry per protocol.

Each protocol turns a :class:`~delaycons.analysis.network.Network` into the linear delay system
of its closed loop (one coordinate per agent and state: the agents' coordinates decouple, so
the m-dimensional network is m copies of this system), a
:class:`~delaycons.analysis.system.DelaySystem` that declares its structural zero roots, so
that roots, margins and charts treat every protocol the same way.

``paper`` -- the paper's scheme with double integrators (Remark 3). In the coordinates
(q, v, s) of eq. (13), with s_i = q̇_i - q̇_{r,i} (eq. 7) and the reference velocity of eq. (6),

    q̇_i = -sum_j w_ij [q_i - q_j(t - T_ij)] + (1 + sum_j w_ij T_ij) v_i + s_i,
    v̇_i = -sum_j b_ij [v_i - v_j(t - T_ij)],                                 (eq. 4)
    ṡ_i = -k s_i                                                             (Remark 3)

is block triangular: its characteristic roots are those of the position system W (eq. 15), of
the observer B (eq. 4) and -k (n times). With a leader (eqs. 22-23) both W and B are grounded
(Corollary 1, eq. 25) and D_T also carries w_i0 T_i0; the coordinates are then the errors from
the leader.

``first-order`` -- single integrators, delay on both terms (Olfati-Saber & Murray, IEEE TAC 49
(2004) 1520-1533, their protocol with uniform delay):

    ẋ_i(t) = sum_j a_ij [x_j(t - T_ij) - x_i(t - T_ij)].

``second-order`` -- double integrators, delays on both terms (Yu, Chen & Cao, Automatica 46
(2010), the delayed second-order protocol):

    ẍ_i(t) = sum_j a_ij [(x_j - x_i)(t - T_ij) + beta (ẋ_j - ẋ_i)(t - T_ij)].

The weights a_ij are the network's w_ij. With a leader (vertex 0, constant velocity) the
baselines are grounded analogously, on the leader links' own weight and delay: the terms
a_i0 [x_0(t - T_i0) - x_i(t - T_i0)] (and beta a_i0 [ẋ_0 - ẋ_i](t - T_i0)) enter agent i, so in
the errors e_i = x_i - x_0 the closed loop gains the delayed diagonal entries -a_i0 (and
-beta a_i0) at delay T_i0. (For single integrators a moving leader leaves a constant tracking lag;
the error system's stability, which is what its roots decide, does not depend on it.)

Structural zero roots. Each ungrounded source group of the follower graph (a closed strongly
connected component that no leader link reaches) contributes a zero root of multiplicity 1
(first-order), 2 (second-order: x'' has a double integrator in every group), or 2 for the paper's
scheme (one from W, one from B). Consensus keeps exactly one group's worth of them (a spanning
tree), none with a leader that reaches everyone; :attr:`ClosedLoop.consensus_zeros` says how
many, :attr:`ClosedLoop.structural_zeros` how many this network's structure gives (the
system's declared ``zero_multiplicity``).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields, replace
from typing import ClassVar, Mapping

import numpy as np

from .network import Leader, Network
from .system import DelaySystem

__all__ = ["ClosedLoop", "FirstOrderProtocol", "PROTOCOLS", "PaperProtocol", "Protocol", "ProtocolError",
           "SecondOrderProtocol", "closed_loop", "make_protocol", "scaled_network"]


class ProtocolError(ValueError):
    """A protocol or one of its parameters that cannot be used; the message names it."""


def _positive(name: str, value) -> float:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ProtocolError(f"{name} must be a finite number > 0, got {value!r}")
    value = float(value)
    if not math.isfinite(value) or value <= 0:
        raise ProtocolError(f"{name} must be a finite number > 0, got {value!r}")
    return value


@dataclass(frozen=True)
class ClosedLoop:
    """A protocol's closed loop on one network.

    Attributes
    ----------
    protocol : Protocol
        The protocol and its parameters.
    system : DelaySystem
        The closed loop x'(t) = A_0 x + sum_k A_k x(t - tau_k), N states (module docstring), with
        ``zero_multiplicity`` = :attr:`structural_zeros`.
    blocks : tuple of DelaySystem
        Diagonal blocks of a block-triangular form of ``system``: its characteristic roots are
        the union of theirs (the paper's W, B and sliding loop; the system itself otherwise).
    consensus_zeros : int
        The zero roots consensus keeps: 1 (first-order), 2 (second-order; paper: one from W and
        one from B), 0 with a leader.
    structural_zeros : int
        The zero roots this network's structure gives (per ungrounded source group, as above).
    gain : float
        The factor applied to every weight w_ij, b_ij (and w_i0, b_i0) before building.
    leader : bool
        Grounded by the leader's links (the coordinates are errors from the leader).
    network : Network
        The (gain-scaled) network the loop was built on.
    """

    protocol: "Protocol"
    system: DelaySystem
    blocks: tuple[DelaySystem, ...]
    consensus_zeros: int
    structural_zeros: int
    gain: float
    leader: bool
    network: Network = field(repr=False)

    @property
    def structure_allows_consensus(self) -> bool:
        """The structural zeros are exactly those consensus keeps (a spanning tree, or a leader
        reaching every agent); otherwise no delay gives consensus."""
        return self.structural_zeros == self.consensus_zeros

    @property
    def uniform_delay(self) -> float | None:
        """The common delay (s) when every coupling entry has the same delay > 0, else None."""
        delayed = self.system.delays[self.system.delays > 0]
        if delayed.size == 0 or not np.all(delayed == delayed[0]):
            return None
        return float(delayed[0])


@dataclass(frozen=True)
class Protocol:
    """A consensus protocol: what its closed loop is on any network (subclasses below)."""

    #: registry key, as in a scenario file's ``protocol: {kind: ...}``
    kind: ClassVar[str] = ""
    #: one line for tables and figure titles
    title: ClassVar[str] = ""
    #: the published source of the protocol
    reference: ClassVar[str] = ""
    #: zero roots per ungrounded source group
    zeros_per_group: ClassVar[int] = 1

    def parameters(self) -> Mapping[str, float]:
        """The protocol's own parameters by name (``beta``, ``k``)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def with_parameters(self, **values) -> "Protocol":
        """A copy with some parameters replaced (validated); unknown names raise ProtocolError."""
        known = {f.name for f in fields(self)}
        unknown = sorted(set(values) - known)
        if unknown:
            allowed = ", ".join(sorted(known)) or "none"
            raise ProtocolError(f"{unknown[0]} does not apply to the {self.kind} protocol (its parameters: {allowed})")
        return replace(self, **values)

    def closed_loop(self, network: Network, *, leader: bool | None = None, gain: float = 1.0) -> ClosedLoop:
        """The closed loop on ``network``.

        Parameters
        ----------
        network : Network
        leader : bool, optional
            Ground by the leader's links; default: when the network has a leader.
        gain : float
            Multiplies every weight w_ij, b_ij, w_i0, b_i0 (> 0).
        """
        gain = _positive("gain", gain)
        if leader is None:
            leader = network.leader is not None
        if leader and network.leader is None:
            raise ProtocolError("leader=True but the network has no leader")
        net = scaled_network(network, gain)
        groups = _ungrounded_groups(net, bool(leader))
        zeros = self.zeros_per_group * groups
        consensus = 0 if leader else self.zeros_per_group
        system, blocks = self._build(net, bool(leader), zeros)
        return ClosedLoop(protocol=self, system=system, blocks=blocks, consensus_zeros=consensus,
                          structural_zeros=zeros, gain=gain, leader=bool(leader), network=net)

    def _build(self, net: Network, leader: bool, zeros: int) -> tuple[DelaySystem, tuple[DelaySystem, ...]]:
        raise NotImplementedError

    def describe(self) -> dict:
        """Plain description (for JSON): kind, parameters, title, reference."""
        return {"kind": self.kind, **self.parameters(), "title": self.title, "reference": self.reference}


def _links(net: Network, leader: bool):
    """(to, frm, a, T) of the links and (to, a0, T0) of the leader links (empty without)."""
    if leader:
        lead = net.leader
        return (net.to, net.frm, net.w, net.delay), (lead.to, lead.w, lead.delay)
    empty_i, empty_f = np.zeros(0, dtype=np.int64), np.zeros(0)
    return (net.to, net.frm, net.w, net.delay), (empty_i, empty_f, empty_f)


def _labels(n: int, *names: str) -> tuple[str, ...]:
    return tuple(f"{name}[{i}]" for name in names for i in range(1, n + 1))


@dataclass(frozen=True)
class PaperProtocol(Protocol):
    """The paper's scheme with double-integrator agents: observer (4), reference velocity (6) and
    Remark 3's sliding loop ṡ = -k s; delay-independent (Theorem 1).

    Parameters
    ----------
    k : float
        Remark 3's gain k > 0 (a scenario's ``controller.k``).
    """

    kind: ClassVar[str] = "paper"
    title: ClassVar[str] = "paper: observer (4) + reference velocity (6) + Remark 3"
    reference: ClassVar[str] = "Wang & Cheng, second-order consensus with communication delays, Theorem 1 and Remark 3"
    zeros_per_group: ClassVar[int] = 2
    k: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "k", _positive("k", self.k))

    def _build(self, net, leader, zeros):
        n = net.n
        sys_w, sys_b = net.system("w", leader=leader), net.system("b", leader=leader)
        # D_T of eq. (6), or of eq. (23) with a leader: it couples v into q (an off-diagonal block)
        d_t = net.delay_compensation()
        if leader:
            d_t = d_t.copy()
            d_t[net.leader.to] += net.leader.w * net.leader.delay
        idx = np.arange(n)
        q, v, s = idx, n + idx, 2 * n + idx
        rows = np.concatenate([q, q, sys_w.rows, n + sys_b.rows, v, s])
        cols = np.concatenate([v, s, sys_w.cols, n + sys_b.cols, v, s])
        values = np.concatenate([d_t, np.ones(n), sys_w.values, sys_b.values, sys_b.diagonal,
                                 np.full(n, -self.k)])
        delays = np.concatenate([np.zeros(2 * n), sys_w.delays, sys_b.delays, np.zeros(2 * n)])
        # q's own diagonal (-(sum_j w_ij + w_i0)) enters as an undelayed diagonal entry
        rows, cols = np.concatenate([rows, q]), np.concatenate([cols, q])
        values, delays = np.concatenate([values, sys_w.diagonal]), np.concatenate([delays, np.zeros(n)])
        system = DelaySystem.from_entries(3 * n, rows, cols, values, delays, zero_multiplicity=zeros,
                                          name=f"{net.name}: paper closed loop (q, v, s; Remark 3)",
                                          labels=_labels(n, "q", "v", "s"))
        # the diagonal -k I as entries: a dense eye(n) is n^2 floats (75 GiB at 10^5 agents)
        sliding = DelaySystem.from_entries(n, idx, idx, np.full(n, -self.k), np.zeros(n),
                                           name=f"{net.name}: sliding loop s' = -k s", labels=_labels(n, "s"),
                                           zero_multiplicity=0)
        return system, (sys_w, sys_b, sliding)


@dataclass(frozen=True)
class FirstOrderProtocol(Protocol):
    """Single integrators, x'_i = sum_j a_ij [x_j(t - T_ij) - x_i(t - T_ij)] (module docstring).
    On an undirected graph with one delay T it reaches consensus iff T < pi / (2 lambda_max(L))
    (Olfati-Saber & Murray 2004, Theorem 10)."""

    kind: ClassVar[str] = "first-order"
    title: ClassVar[str] = "first-order: x' = sum a (x_j - x_i)(t - T)"
    reference: ClassVar[str] = "Olfati-Saber & Murray, IEEE TAC 49 (2004) 1520-1533"
    zeros_per_group: ClassVar[int] = 1

    def _build(self, net, leader, zeros):
        (to, frm, a, T), (to0, a0, T0) = _links(net, leader)
        n = net.n
        rows = np.concatenate([to, to, to0])
        cols = np.concatenate([frm, to, to0])
        values = np.concatenate([a, -a, -a0])
        delays = np.concatenate([T, T, T0])
        system = DelaySystem.from_entries(n, rows, cols, values, delays, zero_multiplicity=zeros,
                                          name=f"{net.name}: first-order closed loop", labels=_labels(n, "x"))
        return system, (system,)


@dataclass(frozen=True)
class SecondOrderProtocol(Protocol):
    """Double integrators, x''_i = sum_j a_ij [(x_j - x_i) + beta (x'_j - x'_i)](t - T_ij)
    (module docstring). On an undirected graph with one delay T and Laplacian eigenvalues
    mu_k > 0 it reaches consensus iff T < min_k arctan(beta omega_k) / omega_k, omega_k^2 =
    (beta^2 mu_k^2 + sqrt(beta^4 mu_k^4 + 4 mu_k^2)) / 2 (Yu, Chen & Cao 2010).

    Parameters
    ----------
    beta : float
        The velocity-coupling gain beta > 0.
    """

    kind: ClassVar[str] = "second-order"
    title: ClassVar[str] = "second-order: x'' = sum a [(x_j - x_i) + beta (x'_j - x'_i)](t - T)"
    reference: ClassVar[str] = "Yu, Chen & Cao, Automatica 46 (2010) 1089-1095"
    zeros_per_group: ClassVar[int] = 2
    beta: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "beta", _positive("beta", self.beta))

    def _build(self, net, leader, zeros):
        (to, frm, a, T), (to0, a0, T0) = _links(net, leader)
        n, beta = net.n, self.beta
        x, y = 0, n                            # offsets of positions and velocities
        rows = np.concatenate([np.arange(n), y + to, y + to, y + to, y + to, y + to0, y + to0])
        cols = np.concatenate([y + np.arange(n), x + frm, x + to, y + frm, y + to, x + to0, y + to0])
        values = np.concatenate([np.ones(n), a, -a, beta * a, -beta * a, -a0, -beta * a0])
        delays = np.concatenate([np.zeros(n), T, T, T, T, T0, T0])
        system = DelaySystem.from_entries(2 * n, rows, cols, values, delays, zero_multiplicity=zeros,
                                          name=f"{net.name}: second-order closed loop (beta = {beta:g})",
                                          labels=_labels(n, "x", "x'"))
        return system, (system,)


#: kind -> protocol class
PROTOCOLS: dict[str, type[Protocol]] = {cls.kind: cls for cls in (PaperProtocol, FirstOrderProtocol,
                                                                    SecondOrderProtocol)}


def make_protocol(kind: str, **parameters) -> Protocol:
    """The protocol ``kind`` (a key of :data:`PROTOCOLS`) with ``parameters`` (validated).

    Raises
    ------
    ProtocolError
        Unknown kind, a parameter the protocol does not have, or an invalid value; the message
        names it.
    """
    if kind not in PROTOCOLS:
        raise ProtocolError(f"kind must be one of {', '.join(PROTOCOLS)}, got {kind!r}")
    return PROTOCOLS[kind]().with_parameters(**parameters)


def closed_loop(network: Network, protocol: Protocol | str = "paper", *, leader: bool | None = None,
                gain: float = 1.0) -> ClosedLoop:
    """``protocol.closed_loop(network, leader=leader, gain=gain)``; a kind name uses defaults."""
    if isinstance(protocol, str):
        protocol = make_protocol(protocol)
    return protocol.closed_loop(network, leader=leader, gain=gain)


def scaled_network(network: Network, gain: float) -> Network:
    """``network`` with every weight w_ij, b_ij (and the leader's w_i0, b_i0) multiplied by ``gain``."""
    if gain == 1.0:
        return network
    lead = network.leader
    if lead is not None:
        lead = Leader(position=lead.position, velocity=lead.velocity, to=lead.to, w=lead.w * gain,
                      b=lead.b * gain, delay=lead.delay)
    return Network(n=network.n, dof=network.dof, to=network.to, frm=network.frm, w=network.w * gain,
                   b=network.b * gain, delay=network.delay, leader=lead, name=network.name)


def _ungrounded_groups(net: Network, leader: bool) -> int:
    """Source groups of the follower graph that no leader link reaches (each carries zero roots)."""
    groups = net.spanning_tree.source_groups
    if not leader:
        return len(groups)
    grounded = set(net.leader.to.tolist())
    return sum(1 for g in groups if not grounded.intersection(int(i) for i in g))
