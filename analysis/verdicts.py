"""What crosses to and from the child that derives `delaycons analyze`'s exact limits.

The command derives Theorem 1's lim p G(p) exactly (:func:`analysis.symbolic.derived_limit`) in a
child it forked before its own imports (:func:`delaycons.threads.fork_warm`). The child gets the
links of each network system as plain arrays (:class:`Links`) and sends back the verdicts
(:class:`LimitVerdict`), so that neither side loads what only the other needs: the parent never
imports sympy, and the child neither scipy nor the graph layer (together 0.3-0.4 s of CPU, which
on a 2-core machine is taken from the root computations beside it). This module needs numpy only.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["LimitVerdict", "Links", "limit_verdicts"]


@dataclass(frozen=True)
class Links:
    """The links of one network system: what the exact derivation reads of it.

    Attributes
    ----------
    which : str
        ``"w"`` (positions, eq. 15) or ``"b"`` (observer, eq. 4).
    leader : bool
        Grounded by the leader's links (eq. 25).
    size : int
        Agents n.
    rows, cols : (E,) int arrays
        Agent i reads agent j over link e: x_ij at (rows[e], cols[e]), 0-based.
    values, delays : (E,) float arrays
        The weight x_ij and the delay T_ij (s) of each link.
    grounding : (n,) float array
        x_i0 (zeros without the leader).
    gamma : (n,) float array or None
        gamma of Lemma 1 from the graph layer's floats, to compare the exact one with; None with
        a leader or without a spanning tree (no gamma to compare).
    sigma : float or None
        1 / (1 + sum_ij gamma_i x_ij T_ij) from the same floats (sigma_S, or sigma_v with b).
    """

    which: str
    leader: bool
    size: int
    rows: np.ndarray
    cols: np.ndarray
    values: np.ndarray
    delays: np.ndarray
    grounding: np.ndarray
    gamma: np.ndarray | None
    sigma: float | None

    @classmethod
    def of(cls, system) -> "Links":
        """The links of a network system (:class:`~analysis.system.DelaySystem` with a network)."""
        graph = not system.leader and system._network().spanning_tree.holds
        return cls(which=system.which, leader=bool(system.leader), size=int(system.size), rows=system.rows,
                   cols=system.cols, values=system.values, delays=system.delays, grounding=system.grounding,
                   gamma=system.gamma if graph else None, sigma=float(system.sigma) if graph else None)


@dataclass(frozen=True)
class LimitVerdict:
    """What the claims read of an exact derivation (:class:`~analysis.symbolic.LimitDerivation`),
    as plain values: it crosses from a forked child without importing sympy in the parent."""

    which: str
    zero_root_simple: bool
    limit_matches_formula: bool
    graph_agrees: bool
    note: str


def limit_verdicts(systems: tuple[Links, ...]) -> dict[str, LimitVerdict]:
    """The exact derivation of lim p G(p) (:func:`~analysis.symbolic.derived_limit`) for each
    system, as verdicts keyed by ``which``."""
    from .symbolic import derived_limit     # sympy: half a second to import
    out = {}
    for links in systems:
        d = derived_limit(links)
        out[links.which] = LimitVerdict(which=links.which, zero_root_simple=d.zero_root_simple,
                                        limit_matches_formula=d.limit_matches_formula,
                                        graph_agrees=d.graph_agrees, note=d.note)
    return out
