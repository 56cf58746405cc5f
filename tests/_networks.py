"""Networks shared by the analysis tests (a module, not a test file: pytest does not collect it)."""
import numpy as np
from scipy.special import lambertw

from delaycons.analysis.network import Network


def ring(n, w, b, T, *, leader=None):
    """Directed ring: agent i receives from agent i-1 (labels mod n)."""
    return Network.from_edges(n, [(i % n + 1, (i - 1) % n + 1, w, b, T) for i in range(1, n + 1)],
                              dof=2, leader=leader)


def rooted_digraph(seed, n=6, roots=3):
    """Random digraph whose root group {1..roots} is strongly connected (a cycle plus chords);
    every other agent receives from an earlier agent, and none feeds back into the roots.
    Weights have two decimals and delays are distinct, so the exact rationals stay small."""
    rng = np.random.default_rng(seed)
    links = {(i % roots + 1, (i - 1) % roots + 1) for i in range(1, roots + 1)}
    for i in range(1, roots + 1):
        for j in range(1, roots + 1):
            if i != j and rng.random() < 0.4:
                links.add((i, j))
    for i in range(roots + 1, n + 1):
        links.add((i, int(rng.integers(1, i))))
        for j in range(1, n + 1):
            if j != i and rng.random() < 0.25 and not (j > roots and j > i):
                links.add((i, j))
    links = sorted(links)
    delays = rng.permutation(np.arange(1, len(links) + 1)) * 0.07
    edges = [(i, j, round(float(rng.uniform(0.5, 2.0)), 2), round(float(rng.uniform(0.5, 2.0)), 2),
              round(float(t), 2)) for (i, j), t in zip(links, delays)]
    return Network.from_edges(n, edges, dof=2)


def lambert_ring_roots(n, w, T, *, ground=0.0, branches=range(-3, 3)):
    """Roots of det M(p) for a uniform directed ring, each agent grounded by `ground`:
    (p + w + g) e^{Tp} = w zeta_k, zeta_k = e^{2 pi i k/n}, so p = W_l(w T zeta_k e^{(w+g)T})/T - w - g."""
    roots = [lambertw(w * T * np.exp(2j * np.pi * k / n) * np.exp((w + ground) * T), l) / T - w - ground
             for l in branches for k in range(n)]
    return np.array(roots)
