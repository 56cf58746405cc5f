"""The named state layout: which columns of the packed closed-loop state hold what.

All agents' states live in one array x of shape (width, N): one row per state component, one
column per agent (coordinate-major), so that a stepper updates the whole network with a few
array operations and every component is one contiguous row. Its rows are named blocks: the
plant's ``q`` and ``qdot`` (m rows each), then the protocol's own states (e.g. the observer's
``v``), then the tracking controllers' states (e.g. the parameter estimates ``ahat``). Code
reads ``x[layout.q]`` or ``layout.view(x, "v")``, never row arithmetic.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["StateLayout"]

#: The plant's blocks, shared by every mechanical agent (eq. 2): position and velocity.
PLANT_BLOCKS = ("q", "qdot")


class StateLayout:
    """Named row blocks of the packed state x (width, N).

    Parameters
    ----------
    dof : int
        m, the rows of ``q`` and ``qdot``.
    protocol_states : sequence of str
        The protocol's state blocks, m columns each (e.g. ``("v",)``).
    controller_states : sequence of (str, int)
        The controllers' state blocks and their sizes in rows (e.g. ``[("ahat", 4)]``).

    Attributes
    ----------
    q, qdot, plant : slice
        Positions, velocities, and both (q then q̇: the plant's packed state).
    internal : slice
        Every block after the plant's (the states the plant does not integrate).
    width : int
    """

    def __init__(self, dof: int, protocol_states: Sequence[str] = (), controller_states: Sequence = ()):
        self.dof = int(dof)
        blocks = [(name, self.dof) for name in PLANT_BLOCKS]
        blocks += [(name, self.dof) for name in protocol_states]
        blocks += [(name, int(width)) for name, width in controller_states if int(width) > 0]
        self._slices: dict[str, slice] = {}
        start = 0
        for name, width in blocks:
            if name in self._slices:
                raise ValueError(f"state block {name!r} is declared twice")
            self._slices[name] = slice(start, start + width)
            start += width
        self.width = start
        self.q, self.qdot = self._slices["q"], self._slices["qdot"]
        self.plant = slice(0, 2 * self.dof)
        self.internal = slice(2 * self.dof, self.width)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(self._slices)

    def __contains__(self, name: str) -> bool:
        return name in self._slices

    def __getitem__(self, name: str) -> slice:
        try:
            return self._slices[name]
        except KeyError:
            raise KeyError(f"no state block {name!r}; the layout has {', '.join(self._slices)}") from None

    def span(self, names: Sequence[str]) -> slice:
        """One slice covering the blocks ``names``, which must be adjacent and in this order."""
        slices = [self[name] for name in names]
        for a, b in zip(slices, slices[1:]):
            if a.stop != b.start:
                raise ValueError(f"state blocks {tuple(names)} are not adjacent in the layout {self.names}")
        return slice(slices[0].start, slices[-1].stop) if slices else slice(0, 0)

    def view(self, x: np.ndarray, name: str) -> np.ndarray:
        """The block ``name`` of x (width, ...): a view."""
        return x[self[name]]

    def __repr__(self):
        return "StateLayout(" + ", ".join(f"{n}[{s.start}:{s.stop}]" for n, s in self._slices.items()) + ")"
