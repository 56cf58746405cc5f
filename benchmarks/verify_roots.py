"""Check rightmost_roots' completeness certificate on generated small networks, independently.

For each network (3-10 agents; rings, chains, stars, complete digraphs, random digraphs with a
ring backbone and bidirectional rings in turn; weights log-uniform over --weights, delays
log-uniform over [d, 100 d] with d cycling through 0.5 ms, 5 ms, 50 ms, 0.5 s and 3 s) and each
of its systems (positions W, observer B):

* every root reported lies right of the validation line, and
* the zeros of det M(p) in the box of proven bounds right of that line, counted by the phase
  of det M on a uniform sampling of the boundary bisected wherever a step exceeds 0.3 rad (no
  deflation, no rate criterion: nothing shared with the contour code but M(p)), equal the
  roots reported with their multiplicities.

Verdicts: OK; MISMATCH (the counts differ, or a root lies left of the line); UNRESOLVED (the
phase was not resolved within --cap samples a side); ACYCLIC (a block without cycles: its roots
are the exact -d_i and the box has no height, nothing to count); ERROR (rightmost_roots raised: a
named failure, not a wrong answer). Exit status 1 when any MISMATCH was seen.

Bisection only refines steps it sees: where thousands of roots crowd the line (strong links on
long delays), a first sampling coarser than their spacing can step over whole turns of 2 pi
unseen and report a false MISMATCH with small steps. So each side's first sampling is sized to
the winding det M can have there (8 samples per turn of its largest delay exponent, at least
--samples, at most --cap); raise --samples before taking a MISMATCH for a wrong certificate.

Run: python benchmarks/verify_roots.py [--seed 2] [--weights 0.01 1] [--networks 96]
This is a verification, not a timing: the counts take seconds to minutes on long delays.
"""
from __future__ import annotations

import argparse
import sys
import time

import numpy as np

from delaycons.analysis.network import Network
from delaycons.analysis.spectrum import rightmost_roots
from delaycons.analysis.spectrum.structure import vertical_bound
from delaycons.analysis.spectrum.threads import single_blas_thread

SHAPES = ("ring", "chain", "star", "complete", "random", "biring")
SCALES = (5e-4, 5e-3, 0.05, 0.5, 3.0)


def network(k: int, rng: np.random.Generator, weights: tuple[float, float]) -> Network:
    n, shape, d = int(rng.integers(3, 11)), SHAPES[k % len(SHAPES)], SCALES[k % len(SCALES)]
    ring = {(i, (i + 1) % n) for i in range(n)}
    edges = {"ring": ring, "chain": {(i + 1, i) for i in range(n - 1)}, "star": {(i, 0) for i in range(1, n)},
             "complete": {(i, j) for i in range(n) for j in range(n) if i != j},
             "biring": ring | {((i + 1) % n, i) for i in range(n)}, "random": set(ring)}[shape]
    if shape == "random":
        for i in range(n):
            edges |= {(i, int(j)) for j in rng.choice(n, size=int(rng.integers(1, 4)), replace=False) if j != i}
    log_w = np.log(weights)
    rows = []
    for i, j in sorted(edges):
        w, b = np.exp(rng.uniform(*log_w, size=2))
        rows.append((i + 1, j + 1, float(w), float(b), float(np.exp(rng.uniform(np.log(d), np.log(100 * d))))))
    return Network.from_edges(n, rows, name=f"n{k:02d}-{shape}-{n}")


def phase_turns(system, a: complex, b: complex, samples: int, cap: int) -> tuple[float, float]:
    """Phase change of det M along [a, b] / 2 pi, and the largest step left."""
    def sign(p):
        out = []
        for s in range(0, p.size, 4000):
            m = system.matrix_stack(p[s:s + 4000])
            m /= np.maximum(np.linalg.norm(m, axis=2), np.finfo(float).tiny)[:, :, None]
            out.append(np.linalg.slogdet(m)[0])
        return np.concatenate(out)
    t = np.linspace(0.0, 1.0, samples)
    sg = sign(a + (b - a) * t)
    while True:
        with np.errstate(divide="ignore", invalid="ignore"):
            steps = np.angle(sg[1:] / sg[:-1])
        bad = np.flatnonzero(~(np.abs(steps) <= 0.3))
        if bad.size == 0 or t.size + bad.size > cap:
            break
        mid = 0.5 * (t[bad] + t[bad + 1])
        order = np.argsort(np.concatenate([t, mid]), kind="stable")
        t, sg = np.concatenate([t, mid])[order], np.concatenate([sg, sign(a + (b - a) * mid)])[order]
    return float(np.nansum(steps)) / (2 * np.pi), float(np.nanmax(np.abs(steps)) if bad.size == 0 else np.inf)


def first_samples(system, a: complex, b: complex, floor: int, cap: int) -> int:
    """Uniform samples for the side [a, b] that resolve the winding of det M on it: det M is an
    exponential polynomial whose largest delay exponent is s = sum over rows of the row's
    longest delay, so along a side of length l its phase turns about s l / 2 pi times (plus a
    few per state); 8 samples a turn keep each step below the bisection's 0.3 rad where the turns
    are even, and bisection takes care of the rest. A coarser first sampling can step over
    whole turns where roots crowd the line, unseen (see the module docstring)."""
    longest = np.zeros(system.size)
    np.maximum.at(longest, system.rows, system.delays)
    turns = float(longest.sum()) * abs(b - a) / (2 * np.pi) + system.size
    return int(min(cap, max(floor, np.ceil(8 * turns))))


def check(system, samples: int, cap: int) -> tuple[str, str]:
    try:
        res = rightmost_roots(system, k=10)
    except ArithmeticError as exc:
        return "ERROR", f"{type(exc).__name__}: {str(exc)[:90]}"
    line = res.validation.line
    reported = int(np.sum(res.multiplicities))
    height = 1.05 * vertical_bound(system, line) + 1.0
    if not np.isfinite(height) or height <= 1.0 + 1e-9:
        return "ACYCLIC", f"line {line:.6g}, {reported} roots, box height {height:.3g}"
    right = system.right_bound() + 1.0
    corners = [complex(right, -height), complex(right, height), complex(line, height), complex(line, -height)]
    total, worst = 0.0, 0.0
    for a, b in zip(corners, corners[1:] + corners[:1]):
        turns, step = phase_turns(system, a, b, first_samples(system, a, b, samples, cap), cap)
        total += turns
        worst = max(worst, step)
    counted = int(round(total))
    detail = f"line {line:.6g}, reported {reported}, counted {counted}, largest step {worst:.2f}"
    if not np.all(res.roots.real > line):
        return "MISMATCH", detail + ", a root reported left of the line"
    if worst > 0.3:
        return "UNRESOLVED", detail
    return ("OK" if counted == reported else "MISMATCH"), detail


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--weights", type=float, nargs=2, default=(0.01, 1.0), metavar=("LO", "HI"))
    ap.add_argument("--networks", type=int, default=96)
    ap.add_argument("--samples", type=int, default=20000, help="first uniform samples a side")
    ap.add_argument("--cap", type=int, default=3_000_000, help="most samples a side")
    opts = ap.parse_args()
    rng = np.random.default_rng(opts.seed)
    seen: dict[str, int] = {}
    with single_blas_thread():
        for k in range(opts.networks):
            net = network(k, rng, tuple(opts.weights))
            for which in ("w", "b"):
                t0 = time.perf_counter()
                verdict, detail = check(net.system(which), opts.samples, opts.cap)
                seen[verdict] = seen.get(verdict, 0) + 1
                print(f"{net.name:<22} {which} {verdict:<10} {detail} ({time.perf_counter() - t0:.1f} s)", flush=True)
    print("verdicts:", ", ".join(f"{v} {c}" for v, c in sorted(seen.items())))
    return 1 if seen.get("MISMATCH") else 0


if __name__ == "__main__":
    sys.exit(main())
