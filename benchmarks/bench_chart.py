"""Benchmark: a 50 x 50 stability chart (delay scale x beta) of the second-order protocol on a
20-agent digraph, and the delay-scale margin of the same network.

Network: 20 agents, each receiving from 3 random agents plus its ring predecessor (a spanning
tree), weights w_ij uniform in [0.5, 1.5], delays uniform in [0.05, 0.5] s (one per link),
numpy seed 7. Chart: delay-scale 0..3 (50 values) x beta 0.1..5 (50 values), 6 grid points
checked against rightmost_roots. Target: under 60 s on the project's 2-core machine.
Prints the wall time, the summed and longest per-line times (the serial cost: grid lines are
independent and run in a pool of processes), the load average before and after (other work on
the machine shares the cores), the checks and the margin at beta = 1.

Run: python benchmarks/bench_chart.py [--workers W]
"""
from __future__ import annotations

import argparse
import os
import time

import numpy as np

from delaycons.analysis.charts import Axis, stability_chart
from delaycons.analysis.generators import random_digraph
from delaycons.analysis.margins import delay_margin
from delaycons.analysis.protocols import make_protocol


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=None, help="processes (default: all cores)")
    args = parser.parse_args()
    net = random_digraph(20, degree=3, w=(0.5, 1.5), b=(0.5, 1.5), delay=(0.05, 0.5),
                         rng=np.random.default_rng(7), name="random-20")
    proto = make_protocol("second-order", beta=1.0)
    print(f"network: {net.n} agents, {net.num_edges} links, delays {net.delay.min():.3f}..{net.delay.max():.3f} s; "
          f"{os.cpu_count()} cores, workers = {args.workers or os.cpu_count()}")
    t0 = time.perf_counter()
    margin = delay_margin(proto.closed_loop(net), max_scale=10.0)
    t_margin = time.perf_counter() - t0
    print(f"delay_margin (beta = 1, max_scale 10, verified): {t_margin:.2f} s; s* = {margin.delay_scale_margin}, "
          f"omega* = {margin.crossing_frequency}, {len(margin.crossings)} crossings, "
          f"{margin.search.samples} eigenproblems of B(theta)")
    load0 = os.getloadavg()[0]
    t0 = time.perf_counter()
    chart = stability_chart(net, proto, Axis.parse("delay-scale:0:3:50"), Axis.parse("beta:0.1:5:50"), checks=6,
                            workers=args.workers)
    t_chart = time.perf_counter() - t0
    lines = np.asarray(chart.line_seconds)
    print(f"stability_chart 50 x 50: {t_chart:.2f} s wall [target < 60 s]; {chart.reseeded} lines re-seeded; "
          f"stable points {int(chart.stable.sum())} / {chart.stable.size}")
    print(f"  grid lines: {lines.size}, summed {lines.sum():.1f} s, mean {lines.mean():.2f} s, longest {lines.max():.2f} s; "
          f"load average {load0:.2f} before, {os.getloadavg()[0]:.2f} after")
    for c in chart.checks:
        print(f"  check ({chart.x.name} = {chart.x.values[c.col]:.4f}, {chart.y.name} = {chart.y.values[c.row]:.4f}): "
              f"continued {c.continued:+.12f}, {c.method} {c.reference:+.12f}, rel. error {c.error:.1e}")
    finite = chart.margin_curve[np.isfinite(chart.margin_curve)]
    print(f"margin curve s*(beta): {finite.size} lines lose consensus in range; "
          f"min {finite.min():.4f}, max {finite.max():.4f}" if finite.size else "margin curve: none in range")


if __name__ == "__main__":
    main()
