"""Pure computation on the network. No file I/O and no plotting here.

Modules, one concept each:

- ``analysis.network``: the validated :class:`Network` (edges, weights W and B, delays T, leader).
- ``analysis.system``: :class:`DelaySystem`, the one owner of a delay system's characteristic
  matrix M(p) (the network's position and observer systems, grounded or not, and any other
  x' = A_0 x + sum A_k x(t - tau_k)).
- ``analysis.claims``: checked claims as structured records with PASS / FAIL / INCONCLUSIVE.
- ``analysis.graph``: Lemma 1 (spanning tree, gamma, Laplacian spectrum), sigma_S, sigma_v, v̄ (eq. 5).
- ``analysis.spectrum`` (a subpackage): rightmost roots of det M(p) (Chebyshev collocation + Newton), the zero
  root, argument-principle counts and the delay-independent Gershgorin certificate.
- ``analysis.symbolic``: exact sympy M(p), det M(p), G(p) and the derived limit of p G(p).
- ``analysis.frequency``: G(jw) with the exact delays as python-control FRD objects, the limit
  sweep, v̄ by the final value theorem and the Padé cross-check.
- ``analysis.summary``: every path above on one network, as checked claims.
- ``analysis.protocols``: the closed loops of the paper's scheme and of the baseline laws
  (first-order, second-order) on a network, as DelaySystems.
- ``analysis.margins``: delay-independence proofs, exact imaginary-axis crossings and the
  delay-scale margin of a protocol.
- ``analysis.charts``: stability charts over two of delay scale, gain, beta and k.
- ``analysis.mismatch``: the consensus velocity when eq. (6) compensates with delays other than
  the true ones (closed form).
- ``analysis.generators``: networks for tests, benchmarks and studies (rings, stars, complete
  graphs, paths, random digraphs) and their Lambert-W closed-form roots.

The light graph layer is re-exported here; the heavier modules (sympy, python-control) are
imported from their own names so that ``import delaycons.analysis`` stays fast.
"""
from .graph import (GraphCheck, LeaderCheck, Lemma1, SpanningTree, check_network,
                    consensus_gamma, leader_check, lemma1, sigma, spanning_tree, vbar)
from .network import Leader, Network, NetworkError, make_leader
from .system import DelaySystem, DelaySystemError
from .claims import Claim, Verdict

__all__ = ["Claim", "DelaySystem", "DelaySystemError", "GraphCheck", "Leader", "LeaderCheck", "Lemma1",
           "Network", "NetworkError", "SpanningTree", "Verdict", "check_network", "consensus_gamma",
           "leader_check", "lemma1", "make_leader", "sigma", "spanning_tree", "vbar"]
