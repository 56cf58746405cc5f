"""Consensus protocols: what agents transmit, which link sums they form, and the reference they
hand the tracking controller.

A :class:`Protocol` declares

* ``transmits``: the state blocks every agent sends over its links (e.g. q, q̇, v);
* ``link_sums``: the sums over received links it needs, each a :class:`LinkSum`
  sum_j x_ij s(t - T_ij) of one transmitted signal s with weights x = w or b, of the
  neighbour's signal (``source="sender"``) or of the agent's own signal delayed by the link's
  delay (``source="receiver"``, as the classical laws x'_i = sum_j a_ij (x_j(t - T) - x_i(t - T))
  need);
* ``states``: its own states (m columns each), with their initial values;
* what the leader transmits (:meth:`Protocol.leader_signal`);
* :meth:`Protocol.evaluate`: its states' rates and a :class:`Reference` (q̇_r, q̈_r) for the
  tracking controller, from the state and the link sums.

The delay lines and the steppers only see these declarations, so a protocol is one class here
and one entry in :data:`PROTOCOLS`.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import ClassVar, NamedTuple

import numpy as np

from .layout import StateLayout
from .links import LinkSet

__all__ = ["BASELINES", "FirstOrderProtocol", "LinkSum", "PROTOCOLS", "PaperProtocol", "Protocol", "Reference",
           "SecondOrderProtocol", "protocol_class"]


@dataclass(frozen=True)
class LinkSum:
    """sum_j x_ij s(t - T_ij) over the received links (leader links included).

    Attributes
    ----------
    signal : str
        A transmitted state block (``"q"``, ``"qdot"``, ``"v"``, ...).
    weight : "w" or "b"
    source : "sender" or "receiver"
        s_j (the neighbour's signal) or s_i (the receiver's own, delayed by T_ij).
    """

    signal: str
    weight: str
    source: str = "sender"


class Reference(NamedTuple):
    """What a protocol hands the tracking controller: the reference velocity q̇_r and
    acceleration q̈_r, (m, N) each (coordinate-major, like the state)."""

    velocity: np.ndarray
    acceleration: np.ndarray


class Protocol(ABC):
    """A consensus protocol bound to a flattened network (see the module docstring).

    Parameters
    ----------
    links : LinkSet
    layout : StateLayout
        Holds the protocol's ``states`` blocks.
    """

    name: ClassVar[str]
    transmits: ClassVar[tuple[str, ...]]
    states: ClassVar[tuple[str, ...]] = ()
    link_sums: ClassVar[tuple[LinkSum, ...]]

    def __init__(self, links: LinkSet, layout: StateLayout):
        self.links = links
        self.layout = layout
        self.m = layout.dof

    @abstractmethod
    def initial_states(self, q0: np.ndarray, qdot0: np.ndarray) -> dict[str, np.ndarray]:
        """Initial values (m, N) of the protocol's states, from q(0) and q̇(0) (m, N)."""

    @abstractmethod
    def leader_signal(self, signal: str, position: np.ndarray, velocity: np.ndarray):
        """(c0, c1): the constant-velocity leader transmits c0 + c1 t for ``signal``; arrays
        (m, E0) for the leader links' q_L(0) and q̇_L, (m, E0) each."""

    @abstractmethod
    def evaluate(self, x: np.ndarray, sums: np.ndarray, rates: np.ndarray) -> Reference:
        """Write the rates of the protocol's states into ``rates`` (width, N) and return the
        reference for the tracking controllers; ``sums`` (len(link_sums) m, N) in declared order."""

    @abstractmethod
    def local_rates(self) -> dict[str, np.ndarray]:
        """Magnitudes (N,) of the undelayed self-feedback rates it creates, by name (for the
        stability limit of a step)."""

    @abstractmethod
    def subset(self, rows: np.ndarray) -> "Protocol":
        """The protocol restricted to the agents at internal rows ``rows``."""


class PaperProtocol(Protocol):
    """The paper's protocol: the distributed observer and the delay-compensated reference.

    Observer (eq. 4; eq. 21 with the leader):
        v̇_i = -sum_j b_ij (v_i - v_j(t - T_ij)) - b_i0 (v_i - q̇_L(t - T_i0)),   v_i(0) = q̇_i(0).
    Reference velocity (eq. 6; eq. 23 with the leader) and its time derivative:
        q̇_r,i = D_T,i v_i - sum_j w_ij (q_i - q_j(t - T_ij)) - w_i0 (q_i - q_L(t - T_i0)),
        q̈_r,i = D_T,i v̇_i - sum_j w_ij (q̇_i - q̇_j(t - T_ij)) - w_i0 (q̇_i - q̇_L(t - T_i0)),
    with D_T,i = 1 + sum_j w_ij T_ij + w_i0 T_i0. Agents transmit q, q̇ and v; the leader
    transmits q_L(t) = q_L(0) + q̇_L t, q̇_L and, as its observer signal, q̇_L.

    D_T is where the controller's knowledge of the delays enters: it is formed with the links'
    assumed delays T̂ (:attr:`LinkSet.compensation_delay`), which are the true constant delays
    in the paper and may differ from what the links do (delay mismatch, time-varying delays).
    """

    name: ClassVar[str] = "paper"
    transmits: ClassVar[tuple[str, ...]] = ("q", "qdot", "v")
    states: ClassVar[tuple[str, ...]] = ("v",)
    link_sums: ClassVar[tuple[LinkSum, ...]] = (LinkSum("q", "w"), LinkSum("qdot", "w"), LinkSum("v", "b"))

    def __init__(self, links, layout):
        super().__init__(links, layout)
        t_hat, t0_hat = links.compensation_delay
        w_t = (np.bincount(links.to, weights=links.w * t_hat, minlength=links.n)
               + np.bincount(links.leader_to, weights=links.leader_w * t0_hat, minlength=links.n))
        self._set(d_w=links.in_degree("w"), d_b=links.in_degree("b"), d_t=1.0 + w_t)

    def _set(self, *, d_w, d_b, d_t):
        m, lay = self.m, self.layout
        self.d_w, self.d_b, self.d_t = d_w, d_b, d_t
        # the same (N,) numbers repeated over the m coordinate rows: numpy broadcasting an (N,)
        # operand over (m, N) rows costs twice a same-shape operation
        self._rows_w, self._rows_b, self._rows_t = (np.tile(d, (m, 1)) for d in (d_w, d_b, d_t))
        self._q, self._qd, self._v = lay.q, lay.qdot, lay["v"]
        self._sq, self._sqd, self._sv = slice(0, m), slice(m, 2 * m), slice(2 * m, 3 * m)

    def initial_states(self, q0, qdot0):
        return {"v": np.array(qdot0, dtype=float)}           # v_i(0) = q̇_i(0) (eq. 4); (m, N)

    def leader_signal(self, signal, position, velocity):
        zero = np.zeros_like(velocity)
        return {"q": (position, velocity), "qdot": (velocity, zero), "v": (velocity, zero)}[signal]

    def evaluate(self, x, sums, rates):
        mul, sub, add = np.multiply, np.subtract, np.add
        v = x[self._v]
        vdot = rates[self._v]
        mul(self._rows_b, v, vdot)
        sub(sums[self._sv], vdot, vdot)                        # eq. (4)/(21)
        qr_d = mul(self._rows_t, v)
        tmp = mul(self._rows_w, x[self._q])
        sub(qr_d, tmp, qr_d)
        add(qr_d, sums[self._sq], qr_d)                        # eq. (6)/(23)
        qr_dd = mul(self._rows_t, vdot)
        mul(self._rows_w, x[self._qd], tmp)
        sub(qr_dd, tmp, qr_dd)
        add(qr_dd, sums[self._sqd], qr_dd)                     # d/dt of eq. (6)/(23)
        return Reference(qr_d, qr_dd)

    def local_rates(self):
        return {"d_w": self.d_w, "d_b": self.d_b}

    def subset(self, rows):
        out = object.__new__(type(self))
        out.links, out.layout, out.m = self.links, self.layout, self.m
        out._set(d_w=self.d_w[rows], d_b=self.d_b[rows], d_t=self.d_t[rows])
        return out


class SecondOrderProtocol(Protocol):
    """The classical delayed second-order law, delays on both terms (Yu, Chen & Cao 2010):

        u_i = sum_j a_ij [(q_j - q_i)(t - T_ij) + beta (q̇_j - q̇_i)(t - T_ij)]
              + a_i0 [(q_L - q_i)(t - T_i0) + beta (q̇_L - q̇_i)(t - T_i0)],

    a_ij = w_ij. It needs the agent's own delayed signals (the receiver's q_i(t - T_ij)). It has
    no states and hands the tracking controller the reference (q̇_r, q̈_r) = (q̇, u): Remark 3's
    law τ = q̈_r - k s then applies τ = u exactly, since s = q̇ - q̇_r = 0 (double integrators).
    ``beta`` is a class attribute; :func:`protocol_class` makes one with another value.
    """

    name: ClassVar[str] = "second-order"
    transmits: ClassVar[tuple[str, ...]] = ("q", "qdot")
    link_sums: ClassVar[tuple[LinkSum, ...]] = (LinkSum("q", "w"), LinkSum("q", "w", "receiver"),
                                                LinkSum("qdot", "w"), LinkSum("qdot", "w", "receiver"))
    beta: ClassVar[float] = 1.0

    def initial_states(self, q0, qdot0):
        return {}

    def leader_signal(self, signal, position, velocity):
        return {"q": (position, velocity), "qdot": (velocity, np.zeros_like(velocity))}[signal]

    def evaluate(self, x, sums, rates):
        m = self.m
        u = sums[:m] - sums[m:2 * m]
        u += self.beta * (sums[2 * m:3 * m] - sums[3 * m:])
        return Reference(x[self.layout.qdot], u)

    def local_rates(self):
        return {}                  # every feedback is delayed: no undelayed self-rate limits the step

    def subset(self, rows):
        return self


class FirstOrderProtocol(Protocol):
    """The classical delayed first-order law on the agents' velocities (Olfati-Saber & Murray 2004):

        u_i = sum_j a_ij (q̇_j - q̇_i)(t - T_ij) + a_i0 (q̇_L - q̇_i)(t - T_i0),   q̈_i = u_i,

    so x_i = q̇_i obeys exactly x'_i = sum_j a_ij (x_j - x_i)(t - T_ij), the first-order
    consensus law of single integrators with the delay on both terms (positions integrate x).
    The reference (q̇_r, q̈_r) = (q̇, u) makes Remark 3's controller apply τ = u.
    """

    name: ClassVar[str] = "first-order"
    transmits: ClassVar[tuple[str, ...]] = ("qdot",)
    link_sums: ClassVar[tuple[LinkSum, ...]] = (LinkSum("qdot", "w"), LinkSum("qdot", "w", "receiver"))

    def initial_states(self, q0, qdot0):
        return {}

    def leader_signal(self, signal, position, velocity):
        return {"qdot": (velocity, np.zeros_like(velocity))}[signal]

    def evaluate(self, x, sums, rates):
        m = self.m
        return Reference(x[self.layout.qdot], sums[:m] - sums[m:2 * m])

    def local_rates(self):
        return {}

    def subset(self, rows):
        return self


#: name -> protocol class
PROTOCOLS = {cls.name: cls for cls in (PaperProtocol, FirstOrderProtocol, SecondOrderProtocol)}

#: Protocols that drive double integrators directly (the reference is (q̇, u)); the paper's scheme
#: drives any agent model through its tracking controller.
BASELINES = ("first-order", "second-order")


def protocol_class(kind: str, **parameters) -> type[Protocol]:
    """The registered protocol ``kind`` with its parameters set (``beta`` of the second-order law).

    Raises ValueError naming an unknown kind or parameter.
    """
    if kind not in PROTOCOLS:
        raise ValueError(f"protocol must be one of {', '.join(PROTOCOLS)}, got {kind!r}")
    base = PROTOCOLS[kind]
    allowed = {"second-order": ("beta",)}.get(kind, ())
    for key, value in parameters.items():
        if key not in allowed:
            raise ValueError(f"protocol {kind!r} takes no parameter {key!r}")
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value) or value <= 0:
            raise ValueError(f"protocol {kind}: {key} must be a finite number > 0, got {value!r}")
    if not parameters:
        return base
    label = ", ".join(f"{k}={v:g}" for k, v in sorted(parameters.items()))
    return type(f"{base.__name__}({label})", (base,), {k: float(v) for k, v in parameters.items()})
