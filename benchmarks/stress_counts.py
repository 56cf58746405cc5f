"""Stress: argument-principle counts right of a line against roots placed next to it.

The counts sample log g along the box's sides and bisect a step whose phase change exceeds the
phase step s, whose log-modulus change exceeds 2 s, or whose length times |d log g / ds| at
either end exceeds 2 s (:func:`analysis.spectrum.contour._refine`). Those rules judge a step by
its two ends only. This script measures how often they miss roots on the configurations where
ends can be fooled, with the true count known by construction:

* mirror pairs: roots at +-delta off the line at the same heights;
* clusters: up to 8 roots within delta of a point 3 delta off the line;
* rows: 3-18 roots evenly spaced along the line at distance delta, on one side or staggered
  on both (a step whose ends lie between roots sees their terms in d log g cancel).

Each trial is a delay-free system x' = A x, A = Q B Q^T with B block diagonal (2 x 2 rotation
blocks carrying the placed eigenvalues, plus three far to the left) and Q a random orthogonal
matrix; delta ranges over 1e-7 to 1e-1 of the roots' scale. Every trial is counted right of
Re p = 0 by the location's counter (:func:`analysis.spectrum.locate.count_right_of`) at each
phase step asked for, and by :func:`analysis.spectrum.contour.argument_count` at its default.
The script prints, per method, the trials counted right, counted wrong (with the trial's
configuration) and failed with a named error (a point on a root, a budget run out).

Run: python benchmarks/stress_counts.py [--trials 3000] [--seed 1] [--steps 0.5,1.0]
"""
from __future__ import annotations

import argparse
import time

import numpy as np

from delaycons.analysis.spectrum import contour, locate
from delaycons.analysis.system import DelaySystem

KINDS = ("mirror pairs", "cluster", "row")


def placed(rng, kind: str):
    """(eigenvalues with Im > 0, each standing for a conjugate pair; their scale; delta)."""
    scale = 10.0 ** rng.uniform(-1, 2)
    delta = scale * 10.0 ** rng.uniform(-7, -1)
    if kind == "mirror pairs":
        eigs = []
        for _ in range(rng.integers(1, 6)):
            y, d = scale * rng.uniform(0.05, 1.0), delta * rng.uniform(0.5, 2.0)
            eigs += [complex(d, y), complex(-d, y)]
    elif kind == "cluster":
        centre = complex(3.0 * delta * rng.choice([-1, 1]), scale * rng.uniform(0.05, 1.0))
        m = rng.integers(2, 9)
        eigs = list(centre + delta * (rng.uniform(-1, 1, m) + 1j * rng.uniform(-1, 1, m)))
    else:
        y0, spacing = scale * rng.uniform(0.05, 0.5), scale * 10.0 ** rng.uniform(-3, -0.5)
        m, side = rng.integers(3, 19), rng.choice([-1, 1])
        eigs = [complex(side * delta, y0 + k * spacing) for k in range(m)]
        if rng.uniform() < 0.5:
            eigs += [complex(-side * delta, y0 + (k + 0.5) * spacing) for k in range(m)]
    eigs += list(scale * (rng.uniform(-2, -0.2, 3) + 1j * rng.uniform(0, 1, 3)))
    return [z for z in eigs if z.imag > 0], scale, delta


def system_with(rng, eigs) -> DelaySystem:
    n = 2 * len(eigs)
    blocks = np.zeros((n, n))
    for k, z in enumerate(eigs):
        blocks[2 * k:2 * k + 2, 2 * k:2 * k + 2] = [[z.real, z.imag], [-z.imag, z.real]]
    q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return DelaySystem.from_matrices(q @ blocks @ q.T, zero_multiplicity=0)


def count(system: DelaySystem, method) -> int:
    if method == "contour":
        return contour.argument_count(system, 0.0).count
    default = locate.MAX_PHASE_STEP
    locate.MAX_PHASE_STEP = method       # the location's counter reads its step from the module
    try:
        return locate.count_right_of(system, 0.0, 0)
    finally:
        locate.MAX_PHASE_STEP = default


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--trials", type=int, default=3000)
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--steps", default=f"{locate.MAX_PHASE_STEP},1.0",
                        help="phase steps of the location's counter, comma-separated")
    args = parser.parse_args()
    methods = [float(s) for s in args.steps.split(",")] + ["contour"]
    rng = np.random.default_rng(args.seed)
    tally = {m: {"right": 0, "wrong": 0, "error": 0} for m in methods}
    wrong_kinds = {m: dict.fromkeys(KINDS, 0) for m in methods}
    t0 = time.perf_counter()
    for trial in range(args.trials):
        kind = KINDS[trial % 3]
        eigs, scale, delta = placed(rng, kind)
        system = system_with(rng, eigs)
        true = 2 * sum(z.real > 0 for z in eigs)
        for m in methods:
            try:
                got = count(system, m)
            except contour.ArgumentCountError:
                tally[m]["error"] += 1
                continue
            if got == true:
                tally[m]["right"] += 1
            else:
                tally[m]["wrong"] += 1
                wrong_kinds[m][kind] += 1
                print(f"  wrong: step {m}, trial {trial} ({kind}, {len(eigs)} pairs, delta/scale "
                      f"{delta / scale:.2g}): {got} counted, {true} placed", flush=True)
    print(f"{args.trials} trials, seed {args.seed}, {time.perf_counter() - t0:.0f} s")
    for m in methods:
        label = f"count_right_of, step {m}" if m != "contour" else \
            f"argument_count, step {contour.MAX_PHASE_STEP}"
        kinds = ", ".join(f"{k} {v}" for k, v in wrong_kinds[m].items() if v)
        print(f"{label:32s} right {tally[m]['right']:5d}  wrong {tally[m]['wrong']:3d}"
              f"{' (' + kinds + ')' if kinds else ''}  errors {tally[m]['error']}")


if __name__ == "__main__":
    main()
