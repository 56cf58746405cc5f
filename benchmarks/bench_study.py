"""Benchmark: a study of random 20-agent networks, check + 10 rightmost roots + a 40 s simulation each.

Study: ``networks`` tasks (default 1,000) of a directed Erdős–Rényi family (20 agents, link
probability 0.15 with a spanning tree added, w_ij, b_ij uniform in [0.2, 0.6], delays uniform in
[0.1, 1] s on the 5 ms grid), planar 2-DOF arms whose masses and inertias are spread like the
paper's (m1 in [1.35, 2.1] kg, m2 in [0.72, 1.12] kg, I1 in [0.27, 0.42], I2 in [0.225, 0.35]
kg m^2, l1 = 0.6 m, lc1 = lc2 = 0.3 m), 40 s sampled at 5 ms, K = 40, Gamma = 2; study seed 2024.
The weights keep each agent's in-degree sum near the paper's (d_i = 1..3): with weights in
[0.5, 2] (sums up to 8) these arms under a 5 ms zero-order hold diverge within 40 ms, a stiffness
limit of the sampled scheme that continuous RK4 at 1 ms does not show.
Target: under 10 minutes with 2 workers on the project's 2-core machine.

Prints the wall time (with and without the process pool's start and the figures), the tasks per
second, and the per-task cost split (seconds in build / check / analyze / simulate, the
simulations run as vectorised batches of ``StudySpec.batch_size`` tasks, their cost shared).

Run: python benchmarks/bench_study.py [--networks N] [--workers W] [--model double_integrator]
"""
from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

STUDY = """\
name: bench-{networks}
family:
  graph: erdos_renyi
  agents: 20
  p: 0.15
  w: [0.2, 0.6]
  b: [0.2, 0.6]
  delay: [0.1, 1.0]
  model: {model}
seeds: {networks}
seed: 2024
compute: [check, analyze, simulate]
analyze: {{roots: 10}}
simulation: {{duration: 40.0, sample_period: 0.005, mode: sampled}}
controller: {{K: 40.0, Gamma: 2.0}}
"""

ARMS = ("{kind: planar2, links: {m1: [1.35, 2.1], m2: [0.72, 1.12], l1: 0.6, lc1: 0.3, lc2: 0.3, "
        "I1: [0.27, 0.42], I2: [0.225, 0.35]}}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--networks", type=int, default=1000)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--model", choices=("planar2", "double_integrator"), default="planar2")
    parser.add_argument("--out", help="the study folder (default: a temporary one)")
    args = parser.parse_args()

    from delaycons.reports.study import open_executor, read_study, run_study

    model = ARMS if args.model == "planar2" else "{kind: double_integrator}"
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.yaml"
        path.write_text(STUDY.format(networks=args.networks, model=model))
        out = Path(args.out) if args.out else Path(tmp) / "out"
        spec = read_study(path)
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        with open_executor("local", workers=args.workers) as (executor, engine):
            run = run_study(spec, out, executor=executor, engine=engine, progress=True, figures=False)
        total = time.perf_counter() - t0
        summary = json.loads((out / "study.json").read_text())
    timing = summary["timing"]
    per_task = {stage: t["mean"] for stage, t in timing.items()}
    busy = sum(per_task.values())
    print(f"study: {run.spec.num_tasks} random 20-agent networks ({args.model}), {args.workers} workers, "
          f"batches of {run.spec.batch_size} tasks; load average before {load:.2f}")
    print(f"wall time: {total:.1f} s ({total / 60:.2f} min) [target < 10 min for 1,000], "
          f"{run.spec.num_tasks / total:.2f} tasks/s, {run.failed} failed")
    print("per task (worker seconds): " + ", ".join(f"{k} {v:.3f}" for k, v in per_task.items())
          + f"; total {busy:.3f}")
    for stage, value in per_task.items():
        print(f"  {stage:<9} {100 * value / busy:5.1f} %")
    print(f"ideal wall time at {args.workers} workers: {busy * run.spec.num_tasks / args.workers:.1f} s")
    if run.failed:
        print("errors:", json.dumps(summary["errors"]["kinds"]))


if __name__ == "__main__":
    main()
