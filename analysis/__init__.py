"""Pure computation on the network. No file I/O and no plotting here.

Modules, one concept each:

- ``analysis.network``: the validated :class:`Network` (edges, weights W and B, delays T, leader).
- ``analysis.graph``: Lemma 1 (spanning tree, gamma, Laplacian spectrum), sigma_S, sigma_v, v̄ (eq. 5).
- ``analysis.spectrum``: rightmost roots of det M(p) (Chebyshev collocation + Newton), the zero
  root, argument-principle counts and the delay-independent Gershgorin certificate.
- ``analysis.symbolic``: exact sympy M(p), det M(p), G(p) and the derived limit of p G(p).
- ``analysis.frequency``: G(jw) with the exact delays as python-control FRD objects, the limit
  sweep, v̄ by the final value theorem and the Padé cross-check.
- ``analysis.summary``: every path above on one network, as checked claims.

The light graph layer is re-exported here; the heavier modules (sympy, python-control) are
imported from their own names so that ``import analysis`` stays fast.
"""
from .graph import (GraphCheck, LeaderCheck, Lemma1, SpanningTree, check_network,
                    consensus_gamma, leader_check, lemma1, sigma, spanning_tree, vbar)
from .network import Leader, Network, NetworkError, make_leader

__all__ = ["GraphCheck", "Leader", "LeaderCheck", "Lemma1", "Network", "NetworkError",
           "SpanningTree", "check_network", "consensus_gamma", "leader_check", "lemma1",
           "make_leader", "sigma", "spanning_tree", "vbar"]
