"""Benchmark: the 10 rightmost Newton-refined characteristic roots of a 200-agent digraph.

Network: 200 agents, each receiving from 3 distinct random agents, delays uniform in
[0.1, 2] s (one per link), weights w_ij, b_ij uniform in [0.5, 2], numpy seed 2024.
Target: under 10 s on the project's 2-core machine. Prints the time, the method, the nodes,
the roots and their residuals, and (separately timed) the argument-principle validation.

Run: python benchmarks/bench_roots.py
"""
from __future__ import annotations

import time

import numpy as np


from delaycons.analysis.generators import random_digraph
from delaycons.analysis.spectrum import rightmost_roots


def main() -> None:
    net = random_digraph(200, degree=3, backbone=False, rng=np.random.default_rng(2024), name="random-200")
    t0 = time.perf_counter()
    res = rightmost_roots(net, which="w", k=10, validate=False)
    t_roots = time.perf_counter() - t0
    print(f"network: {net.n} agents, {net.num_edges} links, tau_max = {net.delay.max():.3f} s")
    print(f"rightmost_roots (k=10, Newton, no validation): {t_roots:.2f} s "
          f"[target < 10 s] method={res.method} nodes={res.nodes} shifts={len(res.shifts)}")
    print(f"residual kind: {res.residual_kind}")
    for r, s, res_i in zip(res.roots, res.spectral_roots, res.residuals):
        print(f"  root {r.real:+.12f} {r.imag:+.12f}j   |IGD - Newton| = {abs(r - s):.2e}"
              f"   residual = {res_i:.2e}")
    print(f"spectral abscissa (zero root excluded): {res.spectral_abscissa:.6f}")
    print(f"zero root: present={res.zero_root.present} simple={res.zero_root.simple} "
          f"log10 det'(0) = {res.zero_root.log10_det_derivative:.3f}")
    t0 = time.perf_counter()
    val = rightmost_roots(net, which="w", k=10, validate=True).validation
    t_val = time.perf_counter() - t0
    print(f"with argument-principle validation: {t_val:.2f} s total; line Re p = {val.line:.6f}, "
          f"count = {val.count} (winding {val.winding:.6f}, poles {val.poles}), "
          f"{val.points} det evaluations")


if __name__ == "__main__":
    main()
