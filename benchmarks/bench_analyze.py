"""Benchmark: wall time of ``delaycons analyze FILE`` on small networks, as a user runs it.

Networks: random digraphs of 2 to 10 agents (numpy seed 7), each agent hearing 1-3 others with a
directed ring added so a spanning tree exists, weights w_ij, b_ij uniform in [0.5, 2], one delay
per link log-uniform in [0.02, 2] s, then again in [0.2, 20] s (a 1:100 ratio each; long delays put
many roots near the imaginary axis), double integrators in the plane; every other network has a
constant-velocity leader heard by agent 1. Then 3 to 10 agents, complete digraphs and random ones
in turn, weights log-uniform in [0.1, 30] and delays log-uniform over [d, 100 d] for d = 1 ms,
10 ms, 0.1 s, 1 s in turn; and two with weak links (w in [0.01, 1]) on delays from 3 ms and 30 ms,
with a leader. The paper's two scenarios are timed too.
Target on the project's 2-core machine: under 1.5 s per command, for every network of <= 10 agents.

Apart (``--strong``, once each): strong links on long delays, w, b log-uniform in [30, 300] and
delays in [3, 300] s (still a 1:100 ratio), a 4-agent random, a complete 5-agent and a 10-agent
random digraph, then complete digraphs of 6, 7, 8, 9 and 10 agents, and one of 10 agents on delays
in [10, 1000] s. Their rightmost roots lie in a cloud of thousands within ~1e-2 of the axis, up
to |Im p| ~ the weights, which only counts resolve; a count's box is as tall as the proven
vertical bound, and its side along the line takes some 2 tau_max / pi samples per unit of
height, so the largest complete digraphs can take longer than the target.

Each command is a fresh process (``python -m delaycons analyze FILE``), best of ``--repeat``; the
script prints the wall time, the CPU time (user + system: what a shared machine's load does not
inflate as much), the exit status (0: every claim checks) and, apart, the time of the
imports alone and of the same command with ``--pade`` (the python-control cross-check, which
imports scipy.signal and matplotlib).

Run: python benchmarks/bench_analyze.py [--repeat 3]
"""
from __future__ import annotations

import argparse
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

TARGET = 1.5
IMPORTS = "import delaycons.reports.cli, delaycons.analysis.summary, delaycons.analysis.symbolic"


def scenario_text(n: int, rng: np.random.Generator, leader: bool, delays=(0.02, 2.0), weights=None,
                  complete: bool = False) -> str:
    """A random digraph (a directed ring plus 1-3 random in-links per agent, or the complete
    digraph) with weights uniform in [0.5, 2] (or log-uniform over ``weights``) and delays
    log-uniform over ``delays``."""
    edges = {(i, (i + 1) % n) for i in range(n)} if n > 1 else set()
    for i in range(n):
        if complete:
            edges |= {(i, j) for j in range(n) if j != i}
            continue
        for j in rng.choice(n, size=min(n - 1, int(rng.integers(1, 4))), replace=False):
            if j != i:
                edges.add((i, int(j)))
    lines = [f"name: random-{n}{'-leader' if leader else ''}", f"agents: {n}", "dof: 2",
             "model: {kind: double_integrator}",
             "edges:"]

    def weight():
        return rng.uniform(0.5, 2.0) if weights is None else float(np.exp(rng.uniform(*np.log(weights))))
    for i, j in sorted(edges):
        w, b = weight(), weight()
        tau = float(np.exp(rng.uniform(*np.log(delays))))
        lines.append(f"  - {{to: {i + 1}, from: {j + 1}, w: {w:.4g}, b: {b:.4g}, delay: {tau:.4g}}}")
    if leader:
        lines += ["leader:", "  position: [0.5, -0.5]", "  velocity: [1.0, 0.5]", "  edges:",
                  f"    - {{to: 1, w: {weight():.4g}, b: 1.0, delay: {float(np.exp(rng.uniform(*np.log(delays)))):.4g}}}"]
    q = rng.uniform(-1, 1, size=(n, 2)).round(3).tolist()
    qd = rng.uniform(-1, 1, size=(n, 2)).round(3).tolist()
    lines += ["initial:", f"  q: {q}", f"  qdot: {qd}"]
    return "\n".join(lines) + "\n"


#: The children run as from an installed package: pip compiles a wheel's modules to bytecode when
#: it installs them, so a shell that forbids writing bytecode (PYTHONDONTWRITEBYTECODE, set on some
#: development machines) would time compiling delaycons at every start instead (0.1-0.2 s here).
CHILD_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}


def wall(args: list[str], repeat: int) -> tuple[float, float, int]:
    """Best wall time, best CPU time (user + system of the child) and the exit status."""
    best, best_cpu, rc = np.inf, np.inf, 0
    for _ in range(repeat):
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        rc = subprocess.run(args, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=CHILD_ENV).returncode
        best = min(best, time.perf_counter() - t0)
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        best_cpu = min(best_cpu, after.ru_utime - before.ru_utime + after.ru_stime - before.ru_stime)
    return best, best_cpu, rc


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--strong", action="store_true", help="also time three strong-link, long-delay networks")
    opts = ap.parse_args()
    py = sys.executable
    print(f"load average {', '.join(f'{x:.2f}' for x in os.getloadavg())}; best of {opts.repeat}")
    # a first start writes the bytecode of whatever is not compiled yet (an editable checkout)
    subprocess.run([py, "-c", IMPORTS], check=True, env=CHILD_ENV)
    t_imp, cpu_imp, _ = wall([py, "-c", IMPORTS], opts.repeat)
    print(f"imports alone (python start + delaycons.reports.cli, analysis.summary and analysis.symbolic): {t_imp:.2f} s wall, "
          f"{cpu_imp:.2f} s CPU")
    rng = np.random.default_rng(7)
    with tempfile.TemporaryDirectory() as tmp:
        files = []
        for name in ("paper-leaderless", "paper-leader"):
            path = Path(tmp, f"{name}.yaml")
            subprocess.run([py, "-m", "delaycons", "scenarios", name, "--out", str(path)], check=True,
                           stdout=subprocess.DEVNULL)
            files.append((path, 6))
        for delays in ((0.02, 2.0), (0.2, 20.0)):
            for k, n in enumerate(range(2, 11)):
                path = Path(tmp, f"random-{n}-T{delays[1]:g}.yaml")
                path.write_text(scenario_text(n, rng, leader=k % 2 == 1, delays=delays))
                files.append((path, n))
        # strong and weak links (w in [0.1, 30]) on delays of every scale, ratio 1:100: many roots
        # next to the axis (long delays) or far left of it (short delays on strong links)
        for k, n in enumerate(range(3, 11)):
            lo = (0.001, 0.01, 0.1, 1.0)[k % 4]
            complete = k % 2 == 0
            path = Path(tmp, f"{'complete' if complete else 'random'}-{n}-w30-T{100 * lo:g}.yaml")
            path.write_text(scenario_text(n, rng, leader=k % 3 == 1, delays=(lo, 100 * lo), weights=(0.1, 30.0),
                                          complete=complete))
            files.append((path, n))
        # weak links (w in [0.01, 1]) on short delays: the rightmost roots include ones far left
        # of the axis, where the box of proven bounds is tall
        for n, lo in ((8, 0.003), (10, 0.03)):
            path = Path(tmp, f"weak-{n}-T{100 * lo:g}.yaml")
            path.write_text(scenario_text(n, rng, leader=True, delays=(lo, 100 * lo), weights=(0.01, 1.0)))
            files.append((path, n))
        worst = 0.0
        print(f"{'network':<26}{'agents':>7}{'links':>7}{'analyze s':>11}{'CPU s':>7}{'exit':>6}{'--pade s':>10}")
        for path, n_agents in files:
            n_links = sum(1 for line in path.read_text().splitlines() if line.strip().startswith("- {to:"))
            t, cpu, rc = wall([py, "-m", "delaycons", "analyze", str(path)], opts.repeat)
            t_pade, _, _ = wall([py, "-m", "delaycons", "analyze", str(path), "--pade"], 1)
            worst = max(worst, t)
            print(f"{path.stem:<26}{n_agents:>7}{n_links:>7}{t:>11.2f}{cpu:>7.2f}{rc:>6}{t_pade:>10.2f}")
        print(f"slowest analyze: {worst:.2f} s (target < {TARGET} s: {'met' if worst < TARGET else 'NOT met'})")
        if opts.strong:
            strong_rng = np.random.default_rng(1)
            print("strong links (w, b in [30, 300]) on long delays (3-300 s; the last 10-1000 s), once each:")
            slowest = 0.0
            for n, complete, delays in ((4, False, (3.0, 300.0)), (5, True, (3.0, 300.0)), (10, False, (3.0, 300.0)),
                                        (6, True, (3.0, 300.0)), (7, True, (3.0, 300.0)), (8, True, (3.0, 300.0)),
                                        (9, True, (3.0, 300.0)), (10, True, (3.0, 300.0)),
                                        (10, True, (10.0, 1000.0))):
                path = Path(tmp, f"strong-{'complete' if complete else 'random'}-{n}-T{delays[1]:g}.yaml")
                path.write_text(scenario_text(n, strong_rng, leader=False, delays=delays,
                                              weights=(30.0, 300.0), complete=complete))
                n_links = sum(1 for line in path.read_text().splitlines() if line.strip().startswith("- {to:"))
                t, cpu, rc = wall([py, "-m", "delaycons", "analyze", str(path)], 1)
                slowest = max(slowest, t)
                print(f"{path.stem:<26}{n:>7}{n_links:>7}{t:>11.2f}{cpu:>7.2f}{rc:>6}")
            print(f"slowest with strong links: {slowest:.2f} s (target < {TARGET} s: "
                  f"{'met' if slowest < TARGET else 'NOT met'})")


if __name__ == "__main__":
    main()
