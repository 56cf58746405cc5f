"""Benchmark: the 10 rightmost characteristic roots of random digraphs, validated, against the
plain dense Chebyshev-generator eigensolve, plus the BLAS thread policy measured both ways.

Networks (``generators.random_digraph``, numpy seed 2024, no ring backbone): 100 and 1,000 agents
hearing 3 random agents each, 10,000 agents hearing 5; weights w_ij uniform in [0.5, 2], one delay
per link uniform in [0.1, 2] s. Targets on the project's 2-core machine: 100 agents < 1 s,
1,000 < 15 s, 10,000 < 120 s, every reported root with residual <= 1e-10.

For each network the script times ``rightmost_roots(k=10)`` (structure, collocation, refinement
and the completeness check) and then the DDE-BIFTOOL approach: one dense eigenvalue problem of
the Chebyshev infinitesimal generator of the whole network, its node count from the same node
rule but the total size capped (DDE-BIFTOOL caps it at 200 by default, which leaves 100 agents 1
node; the cap here is DENSE_CAP), and prints the speed ratio and the largest distance from a
returned root to the nearest dense eigenvalue. A size the machine cannot afford is not run: the
script prints the size and the O(n^3) time it would take at the measured rate.

BLAS threads: a stack of 128 complex 100 x 100 determinants, a sparse LU of the 1,000-agent M(p)
and a 800 x 800 real eigenvalue problem (the small-matrix work of the spectrum), each with one
thread and with the default threads, and ``rightmost_roots`` on the 100- and 1,000-agent networks
with the one-thread policy switched off.

Then three random digraphs of 50-120 agents whose roots crowd the axis (delays in [1, 100] s),
located by counts, timed.

Run: python benchmarks/bench_roots.py [--skip-10000]
"""
from __future__ import annotations

import argparse
import contextlib
import os
import time

import numpy as np
import scipy.linalg as sla
import scipy.sparse.linalg as spla
from threadpoolctl import threadpool_limits

from delaycons.analysis.generators import random_digraph
from delaycons.analysis.spectrum import (CoverError, IterativeSolveError, ShiftInvertError,
                                         SpectrumIncompleteError, rightmost_roots)
from delaycons.analysis.spectrum import roots as roots_module
from delaycons.analysis.spectrum.collocation import dense_spectrum, first_modulus, nodes_for

#: Largest dense generator the comparison builds (a 2,000 x 2,000 real eig takes ~5 s here).
DENSE_CAP = 2000
TARGETS = {100: 1.0, 1000: 15.0, 10000: 120.0}


def load() -> str:
    """The 1-, 5- and 15-minute load averages: the machine is shared, so timings are noisy."""
    return "load average " + ", ".join(f"{x:.2f}" for x in os.getloadavg())


def best_of(f, repeat: int = 3) -> float:
    out = np.inf
    for _ in range(repeat):
        t0 = time.perf_counter()
        f()
        out = min(out, time.perf_counter() - t0)
    return out


def blas_both_ways() -> None:
    rng = np.random.default_rng(0)
    stack = rng.standard_normal((128, 100, 100)) + 1j * rng.standard_normal((128, 100, 100))
    m1000 = random_digraph(1000, degree=3, backbone=False, rng=np.random.default_rng(2024)).system("w").sparse(0.1 + 0.3j)
    a800 = rng.standard_normal((800, 800))
    cases = {"128 complex 100x100 slogdet": lambda: np.linalg.slogdet(stack),
             "sparse LU, 1,000-agent M(p)": lambda: spla.splu(m1000, permc_spec="MMD_AT_PLUS_A"),
             "800x800 real eig (dense IGD)": lambda: sla.eig(a800)}
    print("BLAS threads (best of 3):")
    for name, f in cases.items():
        with threadpool_limits(1):
            one = best_of(f)
        with threadpool_limits(None):
            default = best_of(f)
        print(f"  {name:32s} 1 thread {one * 1e3:9.1f} ms   default threads {default * 1e3:9.1f} ms")


def dense_generator(system, k: int):
    """DDE-BIFTOOL's approach: all eigenvalues of one dense IGD of the whole system."""
    n = system.size
    nodes = nodes_for(first_modulus(system, k), system.tau_max)
    nodes = max(1, min(nodes, DENSE_CAP // n - 1))
    t0 = time.perf_counter()
    lam, _ = dense_spectrum(system, nodes)
    return lam, nodes, time.perf_counter() - t0


def run(n: int, degree: int, *, dense_rate: float | None, compare_threads: bool) -> float | None:
    net = random_digraph(n, degree=degree, backbone=False, rng=np.random.default_rng(2024), name=f"random-{n}")
    system = net.system("w")
    blocks = system.spectral_components
    big = max(c.size for c in blocks)
    print(f"\n{n} agents, {net.num_edges} links, delays {net.delay.min():.3f}-{net.delay.max():.3f} s: "
          f"{len(blocks)} blocks, largest {big} states ({load()})")
    t0 = time.perf_counter()
    try:
        res = rightmost_roots(system, k=10, progress=False)
    except (SpectrumIncompleteError, CoverError, IterativeSolveError, ShiftInvertError) as exc:
        print(f"  rightmost_roots(k=10) FAILED after {time.perf_counter() - t0:.2f} s: "
              f"{type(exc).__name__}: {exc} ({load()})")
        return dense_rate
    t_ours = time.perf_counter() - t0
    ok = "meets" if t_ours < TARGETS[n] else "MISSES"
    print(f"  rightmost_roots(k=10), validated: {t_ours:.2f} s [{ok} target < {TARGETS[n]:g} s] ({load()})")
    print(f"  method {res.method}, nodes {res.nodes}, shifts {len(res.shifts)}, completeness "
          f"{'+'.join(res.validation.methods)} right of Re p = {res.validation.line:.6f} "
          f"({res.validation.count} roots, {res.validation.points} det evaluations)")
    print(f"  max residual {np.max(res.residuals):.2e} [{'meets' if np.max(res.residuals) <= 1e-10 else 'MISSES'} "
          f"<= 1e-10] ({res.residual_kind})")
    for z, m, how in zip(res.roots, res.multiplicities, res.methods):
        print(f"    {z.real:+.10f} {z.imag:+.10f}j  x{m}  {how}")
    if compare_threads:
        # the same call with the one-thread policy switched off
        saved = roots_module.single_blas_thread
        roots_module.single_blas_thread = contextlib.nullcontext
        try:
            t0 = time.perf_counter()
            rightmost_roots(system, k=10, progress=False)
            t_default = time.perf_counter() - t0
        finally:
            roots_module.single_blas_thread = saved
        print(f"  with the default BLAS threads instead: {t_default:.2f} s")
    size_guess = n * (nodes_for(first_modulus(system, 10), system.tau_max) + 1)
    if n * 2 > DENSE_CAP:
        est = f", ~{dense_rate * (n * 2) ** 3:.0f} s at the measured rate" if dense_rate else ""
        print(f"  dense generator: not run (even 1 node gives a {n * 2} x {n * 2} dense eigenproblem{est}; "
              f"the node rule asks for {size_guess})")
        return dense_rate
    with threadpool_limits(1):
        lam, nodes, t_dense = dense_generator(system, 10)
    dist = np.min(np.abs(res.roots[:, None] - lam[None, :]), axis=1)
    print(f"  dense generator ({nodes} nodes, size {n * (nodes + 1)}, capped at {DENSE_CAP}; the rule asks for "
          f"{size_guess}): {t_dense:.2f} s, ratio dense / ours = {t_dense / t_ours:.1f}; largest distance from a "
          f"returned root to a dense eigenvalue {np.max(dist):.2e}")
    return t_dense / (n * (nodes + 1)) ** 3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--skip-10000", action="store_true", help="leave out the 10,000-agent network")
    args = parser.parse_args()
    print(f"start: {load()} on {os.cpu_count()} cores")
    blas_both_ways()
    rate = run(100, 3, dense_rate=None, compare_threads=True)
    rate = run(1000, 3, dense_rate=rate, compare_threads=True)
    if not args.skip_10000:
        run(10000, 5, dense_rate=rate, compare_threads=False)
    crowded()
    print(f"end: {load()}")


def crowded() -> None:
    """Random digraphs of 50, 80 and 120 agents (3 in-links each and a ring) whose roots crowd the
    axis: weights w_ij uniform in [0.5, 20], delays in [1, 100] s, the strongly connected block
    located by counts (roots._General._crowded; shift-invert Arnoldi gave up on each after
    26-59 s). No target of the issue's table covers them; the figure is printed."""
    print("\nroots crowding the axis (w in [0.5, 20], delays in [1, 100] s):")
    for n, seed in ((50, 11), (80, 5), (120, 14)):
        net = random_digraph(n, degree=3, rng=np.random.default_rng(seed), w=(0.5, 20.0), b=(0.5, 20.0),
                             delay=(1.0, 100.0), name=f"crowded-{n}")
        t0 = time.perf_counter()
        res = rightmost_roots(net.system("w"), k=10, progress=False)
        print(f"  {n} agents: {time.perf_counter() - t0:.2f} s, {'+'.join(res.validation.methods)} right of "
              f"Re p = {res.validation.line:.6f}, max residual {np.max(res.residuals):.1e} ({load()})")


if __name__ == "__main__":
    main()
