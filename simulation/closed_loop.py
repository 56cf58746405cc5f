"""The networked closed loop of a batch of scenarios: protocol, tracking controllers and plants.

A batch runs as the disjoint union of its networks. Agents are grouped once by model
(:attr:`AgentModel.group_key`) and stored group after group, so every group is a contiguous
range of the state's columns (agents) and each group's batched plant and controller work on
views, not copies. The steppers see three operations: the controls (protocol + controllers)
from the state and the link sums, the plant's rates, and the plant's step under a held torque.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .controllers import CONTROLLERS, TrackingController
from .layout import StateLayout
from .links import LinkSet, SumSpec
from .models import Plant
from .protocol import PaperProtocol, Protocol

__all__ = ["ClosedLoop"]


@dataclass
class _Group:
    """Agents of one model group: columns ``cols`` of the state, their plant and controller."""

    cols: slice
    plant: Plant
    controller: TrackingController
    state: slice | None           # the controller's rows of x (None without states)


class ClosedLoop:
    """Agents of a batch of scenarios, their protocol, controllers and plants, flattened.

    Parameters
    ----------
    scenarios : sequence of Scenario
        All with the same dof.
    protocol : type of Protocol
        The consensus protocol (default the paper's).

    Attributes
    ----------
    n, m : int
        Agents in the batch, dof.
    layout : StateLayout
    links : LinkSet
        The disjoint union of the networks, agents numbered by their state column.
    order : (n,) int array
        ``order[col]`` is the batch position (scenario offset + agent position) of the agent in
        state column ``col``.
    offsets : (S + 1,) int array
        Batch positions of each scenario's agents: ``offsets[s]:offsets[s + 1]``.
    x0 : (width, n) array
        The initial state (coordinate-major: one row per state component).
    """

    def __init__(self, scenarios: Sequence, protocol: type[Protocol] = PaperProtocol):
        dofs = {sc.network.dof for sc in scenarios}
        if len(dofs) != 1:
            raise ValueError(f"a batch must share one dof, got {sorted(dofs)}")
        self.m = m = dofs.pop()
        for cls in {type(mod) for sc in scenarios for mod in sc.models}:
            cls.check_dof(m)
        sizes = [sc.network.n for sc in scenarios]
        self.offsets = np.concatenate([[0], np.cumsum(sizes)]).astype(np.int64)
        self.n = n = int(self.offsets[-1])
        models = [mod for sc in scenarios for mod in sc.models]
        keys = [mod.group_key for mod in models]
        distinct = sorted(set(keys), key=keys.index)             # in order of first appearance
        group_of = np.array([distinct.index(key) for key in keys], dtype=np.int64)
        self.order = np.argsort(group_of, kind="stable")
        col_of = np.empty(n, dtype=np.int64)
        col_of[self.order] = np.arange(n)
        self.links = LinkSet.union([sc.network for sc in scenarios],
                                   [col_of[lo:hi] for lo, hi in zip(self.offsets[:-1], self.offsets[1:])],
                                   assumed=[sc.assumed_delays for sc in scenarios])

        # per-agent gains, in column order
        scen_of = np.repeat(np.arange(len(scenarios)), sizes)[self.order]
        gains = {key: np.array([getattr(sc.controller, key) for sc in scenarios], dtype=float)[scen_of]
                 for key in ("K", "Gamma", "k", "ahat0")}

        # groups: plants and controllers, and the controllers' state blocks
        starts = np.searchsorted(group_of[self.order], np.arange(len(distinct)))
        stops = np.append(starts[1:], n)
        plants, controllers = [], []
        widths: dict[str, int] = {}
        for g, key in enumerate(distinct):
            members = [models[i] for i in self.order[starts[g]:stops[g]]]
            cls = type(members[0])
            plant = cls.plant(members, m)
            ctrl_cls = CONTROLLERS[cls.controller]
            controller = ctrl_cls(plant, {k: v[starts[g]:stops[g]] for k, v in gains.items()})
            plants.append(plant)
            controllers.append(controller)
            if ctrl_cls.state is not None:
                widths[ctrl_cls.state] = max(widths.get(ctrl_cls.state, 0), ctrl_cls.state_width(plant))
        self.layout = StateLayout(m, protocol.states, list(widths.items()))
        self.protocol = protocol(self.links, self.layout)
        self.groups = []
        for g, (plant, controller) in enumerate(zip(plants, controllers)):
            # one group covering every agent uses full slices: whole rows, no strided views
            cols = slice(None) if len(plants) == 1 else slice(int(starts[g]), int(stops[g]))
            st = type(controller).state
            state = None
            if st is not None:
                block = self.layout[st]
                state = slice(block.start, block.start + type(controller).state_width(plant))
            self.groups.append(_Group(cols=cols, plant=plant, controller=controller, state=state))
        self._bounds = [(int(a), int(b)) for a, b in zip(starts, stops)]
        # controller rows a group does not use stay zero in every rate
        self._unused_rows = []
        for grp in self.groups:
            rows = []
            for name, width in widths.items():
                block = self.layout[name]
                own = grp.state is not None and type(grp.controller).state == name
                used = grp.state.stop - grp.state.start if own else 0
                if used < width:
                    rows.append(slice(block.start + used, block.stop))
            self._unused_rows.append(rows)
        self._unused = [(rows, grp.cols) for grp, group_rows in zip(self.groups, self._unused_rows)
                        for rows in group_rows]

        # initial state
        q0 = np.concatenate([np.asarray(sc.q0, dtype=float) for sc in scenarios])[self.order].T
        qd0 = np.concatenate([np.asarray(sc.qdot0, dtype=float) for sc in scenarios])[self.order].T
        x0 = np.zeros((self.layout.width, n))
        x0[self.layout.q] = q0
        x0[self.layout.qdot] = qd0
        for name, value in self.protocol.initial_states(q0, qd0).items():
            x0[self.layout[name]] = value
        for grp in self.groups:
            if grp.state is not None:
                x0[grp.state, grp.cols] = grp.controller.initial_state()
        self.x0 = x0
        self.transmitted = self.layout.span(self.protocol.transmits)
        self._restricted: dict = {}

    # ------------------------------------------------------------------ what the links need
    def sum_specs(self) -> list[SumSpec]:
        """The protocol's link sums, resolved to transmitted columns and leader signals."""
        first = self.transmitted.start
        specs = []
        for ls in self.protocol.link_sums:
            block = self.layout[ls.signal]
            c0, c1 = self.protocol.leader_signal(ls.signal, self.links.leader_position.T, self.links.leader_velocity.T)
            specs.append(SumSpec(signal_rows=slice(block.start - first, block.stop - first), weight=ls.weight,
                                 source=ls.source, leader_c0=np.asarray(c0, dtype=float),
                                 leader_c1=np.asarray(c1, dtype=float)))
        return specs

    # ------------------------------------------------------------------ the pieces of a step
    def controls(self, x: np.ndarray, sums: np.ndarray, rates: np.ndarray, tau: np.ndarray) -> None:
        """Protocol and controllers at one instant: the rates of the protocol's and controllers'
        states go into ``rates`` (width, N), the torques into ``tau`` (m, N)."""
        ref = self.protocol.evaluate(x, sums, rates)
        lay = self.layout
        if len(self.groups) == 1:          # one kind: whole rows, no column views
            grp = self.groups[0]
            st = grp.state
            grp.controller.evaluate(x[lay.q], x[lay.qdot], None if st is None else x[st], ref, tau,
                                    None if st is None else rates[st])
            return
        for grp in self.groups:
            c = grp.cols
            sub_ref = type(ref)(ref.velocity[:, c], ref.acceleration[:, c])
            if grp.state is None:
                grp.controller.evaluate(x[lay.q, c], x[lay.qdot, c], None, sub_ref, tau[:, c], None)
            else:
                grp.controller.evaluate(x[lay.q, c], x[lay.qdot, c], x[grp.state, c], sub_ref, tau[:, c],
                                        rates[grp.state, c])

    def plant_rates(self, x: np.ndarray, tau: np.ndarray, rates: np.ndarray) -> None:
        """d/dt (q, q̇) of every agent under the torques ``tau``, into ``rates[plant]``."""
        plant = self.layout.plant
        for grp in self.groups:
            grp.plant.rate(x[plant, grp.cols], tau[:, grp.cols], rates[plant, grp.cols])

    def rate(self, x: np.ndarray, sums: np.ndarray, tau: np.ndarray) -> np.ndarray:
        """The closed loop's full right-hand side dx/dt (width, N); torques into ``tau`` (m, N)."""
        rates = np.empty_like(x)
        for rows, cols in self._unused:
            rates[rows, cols] = 0.0
        self.controls(x, sums, rates, tau)
        self.plant_rates(x, tau, rates)
        return rates

    def held_plant_step(self, x: np.ndarray, tau: np.ndarray, h: float, substeps: int) -> None:
        """Advance every plant's (q, q̇) in place over h under the held torques (zero-order hold)."""
        plant = self.layout.plant
        for grp in self.groups:
            grp.plant.held_step(x[plant, grp.cols], tau[:, grp.cols], h, substeps)

    def restricted(self, cols: np.ndarray) -> "ClosedLoop":
        """The same closed loop on the agents in the sorted state columns ``cols`` only (for
        steps split at breakpoints); its arrays are (..., len(cols))."""
        key = cols.tobytes()
        sub = self._restricted.get(key)
        if sub is not None:
            return sub
        sub = object.__new__(ClosedLoop)
        sub.m, sub.layout, sub.n = self.m, self.layout, int(cols.size)
        sub.protocol = self.protocol.subset(cols)
        sub.groups, sub._unused = [], []
        for grp, (start, stop), rows in zip(self.groups, self._bounds, self._unused_rows):
            lo, hi = (int(i) for i in np.searchsorted(cols, [start, stop]))
            if hi == lo:
                continue
            local = cols[lo:hi] - start
            sub.groups.append(_Group(cols=slice(lo, hi), plant=grp.plant.subset(local),
                                     controller=grp.controller.subset(local), state=grp.state))
            sub._unused.extend((r, slice(lo, hi)) for r in rows)
        self._restricted[key] = sub
        return sub

    # ------------------------------------------------------------------ stability of a step
    def local_rates(self) -> tuple[np.ndarray, np.ndarray]:
        """The undelayed closed-loop rates of every agent: ((R, N) values in 1/s, (R, N) labels).

        Rows are the protocol's (e.g. d_w, d_b) and the controllers' (k, or K / lambda_min(M)):
        the magnitudes of the real eigenvalues of each agent's loop without its delayed inputs.
        """
        values, labels = [], []
        for name, val in self.protocol.local_rates().items():
            values.append(np.broadcast_to(np.asarray(val, dtype=float), (self.n,)))
            labels.append(np.full(self.n, name, dtype=object))
        ctrl = np.zeros(self.n)
        ctrl_label = np.full(self.n, "", dtype=object)
        for grp in self.groups:
            label, val = grp.controller.local_rate()
            ctrl[grp.cols] = val
            ctrl_label[grp.cols] = label
        values.append(ctrl)
        labels.append(ctrl_label)
        return np.stack(values), np.stack(labels)
