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

What is listed in ``__all__`` is imported from its module on first use (as ``import delaycons``
does), so that importing one module of the package loads only what that module needs: the child
that `delaycons analyze` forks for its exact derivation imports ``analysis.symbolic`` (sympy)
without the graph layer's scipy.sparse.
"""
from __future__ import annotations

from delaycons.lazy import lazy_names

#: name -> the module of this package that defines it (imported lazily by ``__getattr__``)
_EXPORTS = {
    "GraphCheck": "graph", "LeaderCheck": "graph", "Lemma1": "graph", "SpanningTree": "graph",
    "check_network": "graph", "consensus_gamma": "graph", "leader_check": "graph", "lemma1": "graph",
    "sigma": "graph", "spanning_tree": "graph", "vbar": "graph",
    "Leader": "network", "Network": "network", "NetworkError": "network", "make_leader": "network",
    "DelaySystem": "system", "DelaySystemError": "system",
    "Claim": "claims", "Verdict": "claims",
}

__all__ = sorted(_EXPORTS)
__getattr__, __dir__ = lazy_names(__name__, _EXPORTS)
