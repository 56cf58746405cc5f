"""Benchmark: the graph check of `delaycons check` on large random sparse digraphs.

Targets on the 2-core reference machine, about 5 in-links per agent: 10^5 agents under 5 s
(the default), 10^6 agents under 20 s (``--agents 1000000``), and 10^6 agents with a single link
(``--agents 1000000 --links 0``: 999,999 source groups, no spanning tree) in well under that.
Prints the time of each stage.
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from delaycons.analysis.generators import random_digraph
from delaycons.analysis.graph import check_network
from delaycons.analysis.network import Network


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--agents", type=int, default=100_000)
    parser.add_argument("--links", type=int, default=5)
    parser.add_argument("--seed", type=int, default=1)
    args = parser.parse_args()
    rng = np.random.default_rng(args.seed)
    t0 = time.perf_counter()
    # each agent receives from ~links random others (no ring backbone: the roots are whatever
    # source group the random graph has); weights w, b in [0.5, 2], delays in [0.1, 2] s
    net = random_digraph(args.agents, degree=args.links, backbone=False, dof=2, rng=rng)
    if args.links == 0:
        net = Network.from_arrays(args.agents, [2], [1], [1.0], [1.0], [0.5], dof=2)
    t1 = time.perf_counter()
    qdot0 = rng.normal(size=(args.agents, 2))
    result = check_network(net, qdot0)
    t2 = time.perf_counter()
    print(f"agents: {net.n}, links: {net.num_edges}")
    print(f"build network (incl. validation): {t1 - t0:.2f} s")
    target = "5 s" if args.agents <= 100_000 else "20 s"
    print(f"check_network (spanning tree, gamma_w, gamma_b, Lemma 1, sigma, vbar): {t2 - t1:.2f} s "
          f"(target < {target})")
    print(f"spanning tree: {result.tree.holds}, roots: {len(result.tree.roots)}, "
          f"Lemma 1 (L_w) holds: {result.lemma1_w.holds}, residual |gamma^T L_w|: {result.lemma1_w.residual_gammaL:.2e}")


if __name__ == "__main__":
    main()
