"""Shift-invert Krylov eigenvalues of a large component's collocated generator, and the discs
they fill: a cover of the strip right of a line up to the proven vertical bound.

ARPACK on (A_N - sigma I)^{-1} (:class:`~.collocation.ShiftInvert`) returns the nev eigenvalues of
A_N nearest sigma, so every eigenvalue of A_N in the open disc |lambda - sigma| < rho (rho: the
farthest returned) is known. With shifts sigma_j = s_j + i y_j, the disc j holds the whole strip
line <= Re p <= b (b: the proven right bound) at the heights |y - y_j| <= h_j =
sqrt(rho_j^2 - max(s_j - line, b - s_j)^2); when those intervals cover [0, Y] (Y: the proven
vertical bound of :func:`~.structure.vertical_bound`, the lower half is the mirror image), no
eigenvalue of A_N right of the line is missing. The shifts sit on the strip's middle line, where
small discs reach across (M_N(sigma) is factorised, or solved by preconditioned BiCGSTAB with a
checked residual on large blocks). It is a statement about the discretised
generator (with a random start vector, ARPACK misses an eigenvalue only with probability zero),
not the argument principle's proof about det M; it is used for blocks too large to sample det M.
Each disc is collocated with the nodes its own |sigma_j| + rho_j asks for (to COVER_TARGET: the
eigenvalues right of the line are solved again at the caller's accuracy), so the discs near the
real axis do not pay for the top of the strip.

On large blocks (above ITERATIVE_LIMIT states) the first shift sits midway between b and the
estimated edge of the block's dense cloud of roots (:func:`_cloud_edge`), and the cover's shifts
are computed COVER_WORKERS at a time in threads: the next one just above the covered part, the
others each where its disc would meet the one below if it came out as large as the last disc (a
gap left by a smaller disc is filled by the next round). Where the shifts sit changes only the
cost, never what the cover states.
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from contextlib import nullcontext
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from delaycons.errors import ShippableError
from delaycons.threads import kernel_threads

from ..system import DelaySystem
from .collocation import ITERATIVE_LIMIT, SPECTRAL_TARGET, ShiftInvertError, nodes_for, shift_invert_spectrum
from .structure import vertical_bound

__all__ = ["KrylovCover", "krylov_candidates"]

#: Eigenvalues requested per shift at most (the count doubles when a disc is too small).
NEV_MAX = 320
#: Shifts per cover at most.
MAX_SHIFTS = 200
#: ARPACK's relative accuracy of the Ritz values at shifts whose eigenvalues only widen the cover or
#: start Newton: a disc needs its radius, not twelve digits of its eigenvalues (one cover shift of
#: the 10,000-agent benchmark's block: 49 s at 1e-8, 75 s at 1e-12, the same radius to 1e-9).
LOOSE_TOL = 1e-8
#: ... and where eigenvalues are reported as they are (blocks without Newton refinement): the
#: first shift, and every eigenvalue right of the line that a loose shift found, solved again.
TIGHT_TOL = 1e-12
#: Collocation accuracy of the cover's shifts at most (the first shift and the polish keep the
#: caller's ``target``): a cover disc's eigenvalues only widen the cover, and those right of its
#: line are solved again (:func:`_polish`), so the disc needs its eigenvalues to stand for the
#: roots to well within their distance from the line, not to the digits reported.
COVER_TARGET = SPECTRAL_TARGET
#: Eigenvalues per cover shift on a block with a dense cloud of roots (elsewhere max(k, 16)): the
#: discs there reach just past the cloud's edge whatever their count, so fewer, found sooner, cover
#: more height per second (the 10,000-agent benchmark's block, three start vectors each: at height
#: 1, 8 eigenvalues cover 0.109 in 3.6 s, 16 cover 0.129 in 4.7 s; at height 4, 0.321 in 5.4 s
#: against 0.331 in 7.5 s).
CLOUD_PER_SHIFT = 8
#: Shifts of a large block's cover (and polish) computed at once, in threads, at most (never more
#: than :func:`delaycons.threads.kernel_threads`: the cores this process may use, 1 in a study's
#: worker): the shifts are independent given where they sit, and their work (the compiled
#: reading and solve, BLAS products) runs without the GIL.
COVER_WORKERS = 2


def _workers() -> int:
    return max(1, min(COVER_WORKERS, kernel_threads()))


@dataclass(frozen=True)
class KrylovCover:
    """Discs of shift-invert Arnoldi that together hold every IGD eigenvalue right of ``line``.

    Attributes
    ----------
    line : float
        Every eigenvalue of the collocated generator with Re > line lies in the discs.
    right : float
        The proven right bound b (:meth:`DelaySystem.right_bound`).
    height : float
        The proven vertical bound Y(line).
    shifts : tuple of complex
        Shift points sigma_j (upper half plane; real ones cover both halves).
    radii : tuple of float
        rho_j: every eigenvalue with |lambda - sigma_j| < rho_j was returned.
    nodes : int
        Chebyshev nodes of the generator: the most of any shift.
    covered : bool
        The intervals [y_j - h_j, y_j + h_j] cover [0, height].
    node_counts : tuple of int
        N_j of each shift: each disc has its own collocation, whose node rule resolves
        exp(lambda theta) for |lambda| <= |sigma_j| + rho_j, so its eigenvalues in the disc stand
        for the roots there (low discs need fewer nodes than the top of the strip).
    """

    line: float
    right: float
    height: float
    shifts: tuple
    radii: tuple
    nodes: int
    covered: bool
    node_counts: tuple = ()


def _dedupe(lams: list, vecs: list, tols: list) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Union of the shifts' eigenvalues, and the ARPACK accuracy each was found to; one found
    again from another shift is dropped, closer than 1e3 times the looser accuracy (at least
    1e-8) relative to max(1, |lambda|) to one found before: a loose copy of an eigenvalue differs
    from a tight one by more than 1e-8, and kept it would pass for a double root. Within one
    shift, repeats are kept: a repeated eigenvalue."""
    out_l, out_v, out_t = np.empty(0, dtype=complex), None, np.empty(0)
    for lam, vec, tol in zip(lams, vecs, tols):
        if out_l.size:
            scale = np.maximum(1.0, np.abs(lam))
            near = np.maximum(1e-8, 1e3 * np.maximum(out_t[None, :], tol)) * scale[:, None]
            fresh = ~np.any(np.abs(lam[:, None] - out_l[None, :]) <= near, axis=1)
            lam, vec = lam[fresh], vec[:, fresh]
        out_l = np.concatenate([out_l, lam])
        out_v = vec if out_v is None else np.concatenate([out_v, vec], axis=1)
        out_t = np.concatenate([out_t, np.full(lam.size, float(tol))])
    return out_l, out_v, out_t


def _line(lam: np.ndarray, k: int, zero: int) -> float:
    """A line just left of the first eigenvalue past the k-th by real part (conjugates counted,
    the zero root's copies once): the cover then reaches past the next candidate, so the
    validation line the caller places between the k-th root and the next lies inside it. The
    caller keeps eigenvalues tied with the k-th (within 1e-6 of its real part: the other half of
    a conjugate pair the count splits) together with it, so the line passes them too."""
    vals = np.sort(lam.real)[::-1]
    # a zero root of multiplicity m appears m times: it counts once towards k
    skip = max(zero - 1, 0)
    idx = min(k - 1 + skip, vals.size - 1)
    tie = 1e-6 * max(abs(float(vals[idx])), 1e-6)
    nxt = idx + 1
    while nxt < vals.size and vals[nxt] >= vals[idx] - tie:
        nxt += 1
    if nxt >= vals.size:
        return float(vals[-1]) - 1.0
    return float(vals[nxt]) - 0.5 * float(vals[nxt - 1] - vals[nxt])


def krylov_candidates(system: DelaySystem, k: int, *, nodes: int | None, zero: int,
                      rng: np.random.Generator, cover: bool, shifts=None, nev: int | None = None,
                      target: float, accurate: bool = True, tick=lambda: None):
    """IGD eigenvalues near the right of the spectrum by shift-invert Arnoldi.

    Parameters
    ----------
    system : DelaySystem
        One component.
    k : int
        Distinct roots wanted.
    nodes : int, optional
        Fixed N; by default each shift's own, from the disc it fills (``target`` accuracy for
        |lambda| <= |sigma_j| + rho_j, see :class:`KrylovCover`).
    zero : int
        Order of the zero root (its copies count once towards k).
    rng : numpy.random.Generator
        Start vectors (seeded by the caller: the same input gives the same eigenvalues).
    cover : bool
        Place shifts until their discs cover the strip right of the k-th eigenvalue's line up to
        the proven vertical bound (:class:`KrylovCover`); otherwise one real shift.
    shifts : sequence of complex, optional
        Explicit shift points (no cover).
    nev : int, optional
        Eigenvalues per shift (default max(3 k + 20, 50)).
    target : float
        Accuracy of the node rule.
    accurate : bool
        The eigenvalues right of the line are reported as they are (no Newton refinement
        follows): the first shift and explicit shifts run at TIGHT_TOL, and every eigenvalue
        right of the cover's line that a cover shift (LOOSE_TOL) found is solved again at
        TIGHT_TOL from a shift beside it. False: every shift at LOOSE_TOL.
    tick : callable
        Called after each shift (progress).

    Returns
    -------
    lam : (K,) complex array
    vecs : (N_c, K) complex array
        Eigenvectors' values at theta = 0.
    nodes : int
        The most nodes of any shift.
    used : tuple of complex
        The shifts.
    cover : KrylovCover or None
    """
    b = system.right_bound()
    diag = np.abs(system.diagonal)
    spread = max(float(np.median(diag)), 1e-3 * float(np.max(diag + system.gershgorin_radii(0.0))),
                 1.0 / system.tau_max)
    s = b + 0.1 * spread
    nev = int(nev) if nev is not None else max(3 * k + 20, 50)
    size = system.size
    first_nev = nev
    first_tol = TIGHT_TOL if accurate else LOOSE_TOL
    wall = _cloud_edge(system, b) if size > ITERATIVE_LIMIT and shifts is None else None
    if wall is not None:
        # a large random block's roots beyond its few rightmost ones form a dense cloud: from a
        # shift right of b they all lie at nearly one distance and Arnoldi cannot tell them
        # apart, from a shift midway to the cloud's estimated edge the nearest ones stand out
        s = 0.5 * (wall + b)
        first_nev = min(nev, max(k + 6, 16))
    if shifts is not None:
        n_nodes = int(nodes) if nodes is not None else nodes_for(2.0 * np.pi * np.ceil(k / size) / system.tau_max
                                                                  + max(abs(complex(z)) for z in shifts),
                                                                  system.tau_max, target=target)
        lams, vecs = [], []
        for z in shifts:
            lam, vec, _ = shift_invert_spectrum(system, n_nodes, z, nev, rng=rng, tol=first_tol)
            lams.append(lam)
            vecs.append(vec)
            tick()
        lam, vec, _ = _dedupe(lams, vecs, [first_tol] * len(lams))
        return lam, vec, n_nodes, tuple(complex(z) for z in shifts), None

    # once a cover shift needed the wide Krylov space, those above it start there: up the strip the
    # eigenvalues nearest the shifts only grow more nearly equidistant (the 10,000-agent benchmark's
    # block on ARPACK, from height ~2 on: each such shift spent ~35 s failing on the first space)
    crowded = False

    def disc(sigma: complex, count: int, tol: float, guess: float, accuracy: float = target, *,
             gen: np.random.Generator, wide: bool = False, start=None):
        """The ``count`` eigenvalues nearest sigma, collocated for this disc alone: N resolves
        |lambda| <= |sigma| + rho to ``accuracy`` (rho guessed first, the solve repeated with more
        nodes when the disc came out larger). Returns (eigenvalues, vectors, rho, N, whether a
        solve needed the wide Krylov space, solves). ``gen`` draws the start vectors; ``wide``,
        ``start``: as :func:`shift_invert_spectrum`'s. Safe to run in a thread (it touches no
        shared state)."""
        n_j = int(nodes) if nodes is not None else nodes_for(1.1 * (abs(sigma) + guess), system.tau_max,
                                                               target=accuracy)
        widened, solves = False, 0
        for _ in range(4):
            spaces = []
            lam_j, vec_j, rho_j = shift_invert_spectrum(system, n_j, sigma, count, rng=gen, tol=tol, wide=wide,
                                                        spaces=spaces, start=start)
            widened = widened or len(spaces) > 1
            solves += 1
            need = nodes_for(1.1 * (abs(sigma) + rho_j), system.tau_max, target=accuracy)
            if nodes is not None or need <= n_j:
                break
            n_j = need
        return lam_j, vec_j, rho_j, n_j, widened, solves

    def run(calls):
        """``disc`` on each (args, kwargs) of ``calls``, at once in threads on large blocks, in order
        otherwise; one progress tick per solve, in order. Each call gets its own generator, drawn
        from ``rng`` in order, so the result does not depend on which thread finishes first."""
        calls = [(args, {**kw, "gen": np.random.default_rng(rng.integers(2 ** 63))}) for args, kw in calls]
        if pool is None or len(calls) == 1:
            outs = [disc(*args, **kw) for args, kw in calls]
        else:
            outs = [f.result() for f in [pool.submit(disc, *args, **kw) for args, kw in calls]]
        for out in outs:
            for _ in range(out[5]):
                tick()
        return outs

    workers = _workers() if size > ITERATIVE_LIMIT else 1
    with ThreadPoolExecutor(workers) if workers > 1 else nullcontext() as pool:
        modulus = max(2.0 * np.pi * np.ceil(k / size) / system.tau_max, 4.0 * abs(s))
        # the first disc reaches about to the cloud's edge when there is one
        guess = 1.25 * (s - wall) if wall is not None else max(modulus - abs(s), 0.0)
        per_shift = max(k, 16) if wall is None else CLOUD_PER_SHIFT        # eigenvalues per cover shift
        ahead = []
        if cover and wall is not None and workers > 1:
            # beside the first shift, a cover shift where the line is expected (the cloud's edge):
            # a disc anywhere is evidence, so the second core need not wait for the first shift
            reach0 = 0.5 * (b - wall)
            ahead = [((complex(s, 0.45 * reach0), per_shift, LOOSE_TOL, 1.25 * reach0, max(target, COVER_TARGET)),
                      {})]
        outs = run([((complex(s), first_nev, first_tol, guess), {})] + ahead)
        lam0, vec0, rho0, n0, _, _ = outs[0]
        line = _line(lam0, k, zero)
        if not cover:
            return lam0, vec0, n0, (complex(s),), None

        used, radii, lams, vecs, tols, counts = [complex(s)], [rho0], [lam0], [vec0], [first_tol], [n0]

        def keep(z: complex, lam: np.ndarray, vec: np.ndarray, rho: float, n_j: int):
            """A cover shift's disc, and its eigenvalues with the mirror images of the nonreal ones
            (real data; a real one found from a complex shift carries an imaginary part of
            ~LOOSE_TOL: no mirror, or it would pass for a double root)."""
            used.append(z)
            radii.append(rho)
            counts.append(n_j)
            mirror = np.abs(lam.imag) > 100 * LOOSE_TOL * np.maximum(1.0, np.abs(lam))
            lams.append(np.concatenate([lam, lam[mirror].conj()]))
            vecs.append(np.concatenate([vec, vec[:, mirror].conj()], axis=1))
            tols.append(LOOSE_TOL)

        crowded = crowded or any(out[4] for out in outs[1:])
        for (args, _), (lam, vec, rho, n_j, _, _) in zip(ahead, outs[1:]):
            keep(args[0], lam, vec, rho, n_j)
        last = 0.0
        while True:
            lam_all, _, _ = _dedupe(lams, vecs, tols)
            line = max(line, _line(lam_all, k, zero))            # more eigenvalues only move it right
            height = vertical_bound(system, line)
            centre = 0.5 * (line + b)
            spans = [(z.imag, np.sqrt(max(r * r - max(z.real - line, b - z.real) ** 2, 0.0)))
                     for z, r in zip(used, radii)]
            covered_to = _covered(spans)
            if covered_to >= height:
                break
            # the cover's shifts sit on the strip's middle line, where small discs reach across it
            reach = max(centre - line, b - centre)
            step = last if last > 0 else 0.5 * reach
            # the next shift just above the covered part; with several threads, more above it, each
            # where its disc would meet the one below if it came out as large as the last one
            heights = [covered_to + 0.9 * step]
            while len(heights) < workers and heights[-1] + 0.9 * step < height:
                heights.append(heights[-1] + 1.8 * step)
            outs = run([((complex(centre, y), per_shift, LOOSE_TOL, 1.25 * max(reach, radii[-1]),
                          max(target, COVER_TARGET)), {"wide": crowded}) for y in heights])
            for y, (lam, vec, rho, n_j, widened, _) in zip(heights, outs):
                crowded = crowded or widened
                h = np.sqrt(max(rho * rho - reach * reach, 0.0))
                if y - h > covered_to:
                    # the disc missed the lowest uncovered height: more eigenvalues per shift, or closer
                    if h <= 0.25 * step and per_shift < NEV_MAX:
                        per_shift = min(2 * per_shift, NEV_MAX)
                    elif per_shift >= NEV_MAX and h <= 0.0:
                        raise CoverError(line, covered_to, height, per_shift)
                if h > 0:
                    last = h
                covered_to = max(covered_to, y + h) if y - h <= covered_to else covered_to
                keep(complex(centre, y), lam, vec, rho, n_j)
                if len(used) > MAX_SHIFTS:
                    raise CoverError(line, covered_to, height, per_shift)
        lam_all, vec_all, tol_all = _dedupe(lams, vecs, tols)
        if accurate:
            lam_all, vec_all, polished = _polish(lam_all, vec_all, tol_all, line, run)
            counts += polished
    return lam_all, vec_all, max(counts), tuple(used), KrylovCover(
        line=float(line), right=float(b), height=float(height), shifts=tuple(used), radii=tuple(radii),
        nodes=int(max(counts)), covered=True, node_counts=tuple(int(c) for c in counts[:len(used)]))


def _polish(lam: np.ndarray, vec: np.ndarray, tols: np.ndarray, line: float, run) -> tuple[np.ndarray, np.ndarray,
                                                                                           list]:
    """The eigenvalues right of ``line`` that a loose shift found, solved again at TIGHT_TOL by
    ``run`` (a list of disc calls ((sigma, count, tol, radius guess), options) -> their
    (eigenvalues, vectors, radius, nodes, ...), see :func:`krylov_candidates`); also returns the
    node counts used.

    Each is taken from a shift a quarter of the way to its nearest other eigenvalue (real for a
    real eigenvalue, which keeps real arithmetic): there it is by far the nearest, so Arnoldi
    converges to it as fast as inverse iteration, and M_N(sigma) stays away from singular for
    the iterative solves. The Krylov space starts on the loose eigenpair itself, so a few steps
    suffice (from a random start: a full cycle of ~40 solves, each slow so near a root); the
    eigenvalue found is checked to be that one. The mirror image of a nonreal one is its
    conjugate. The shifts are independent, so ``run`` may solve them at once.
    """
    lam, vec = lam.copy(), vec.copy()
    scale = np.maximum(1.0, np.abs(lam))
    real = np.abs(lam.imag) <= 100 * LOOSE_TOL * scale
    todo = np.flatnonzero((tols > TIGHT_TOL) & (lam.real > line) & (real | (lam.imag > 0)))
    plan = []
    for i in todo:
        z = complex(lam[i].real, 0.0) if real[i] else complex(lam[i])
        others = np.abs(np.delete(lam, i) - z)
        # (a repeated eigenvalue's copies are no gap: the shift stays off the eigenvalue)
        gap = max(float(np.min(others)) if others.size else scale[i], 1e-4 * scale[i])
        sigma = z.real + 0.25 * gap if real[i] else z + 0.25 * gap
        plan.append((i, z, gap, sigma))
    outs = run([((sigma, 1, TIGHT_TOL, 0.5 * gap), {"start": (z, vec[:, i])}) for i, z, gap, sigma in plan])
    used = []
    for (i, z, gap, sigma), (new, nvec, _, n_j, _, _) in zip(plan, outs):
        used.append(n_j)
        j = int(np.argmin(np.abs(new - z)))
        if abs(new[j] - z) > 0.25 * gap:
            raise ShiftInvertError(f"the eigenvalue {z:.8g} found at {LOOSE_TOL:g} was not found again at "
                                   f"{TIGHT_TOL:g} from the shift {sigma:.8g} beside it (nearest {new[j]:.8g})")
        value = complex(new[j].real, 0.0) if real[i] else complex(new[j])
        if not real[i]:
            # the mirror image: the loose eigenvalue nearest the conjugate
            k = int(np.argmin(np.abs(lam - z.conjugate())))
            if k != i and abs(lam[k] - z.conjugate()) <= 1e-6 * scale[i]:
                lam[k], vec[:, k] = value.conjugate(), nvec[:, j].conj()
        lam[i], vec[:, i] = value, nvec[:, j]
    return lam, vec, used


def _cloud_edge(system: DelaySystem, b: float) -> float | None:
    """Where the dense cloud of roots of a large random block begins (a heuristic that only
    places the first shift; nothing is concluded from it): the real x at which the variance
    matrix S(x) = [|a_e|^2 e^{-2 tau_e x} / (x - d_i)^2] of K(x) = diag(x - d)^{-1} C(x) has
    spectral radius 1. By the circular law for sparse random matrices with a variance profile,
    K(p)'s bulk eigenvalues fill a disc of radius ~ sqrt(rho(S)), and det M(p) = prod (p - d_i)
    det(I - K(p)) vanishes wherever the bulk reaches 1. None when it cannot be placed in
    (max d_i, b)."""
    n = system.size
    d_max = float(np.max(system.diagonal))
    if not b > d_max:
        return None
    base = np.abs(system.values) ** 2

    def radius(x: float) -> float:
        with np.errstate(over="ignore"):
            vals = base * np.exp(-2.0 * system.delays * x) / (x - system.diagonal[system.rows]) ** 2
        if not np.all(np.isfinite(vals)):
            return float("inf")
        s = sp.csr_matrix((vals, (system.rows, system.cols)), shape=(n, n))
        z = np.ones(n)
        for _ in range(60):
            y = s @ z
            top = float(np.max(y))
            if top == 0.0:
                return 0.0
            z = y / top
        return float(np.max(s @ z) / np.max(z))

    lo, hi = d_max + 1e-6 * max(abs(d_max), 1.0), b
    if radius(hi) >= 1.0 or radius(lo) <= 1.0:
        return None
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if radius(mid) > 1.0 else (lo, mid)
    return 0.5 * (lo + hi)


def _covered(spans) -> float:
    """Largest Y with [0, Y] inside the union of the intervals [y - h, y + h]."""
    top = 0.0
    for y, h in sorted(spans, key=lambda t: t[0] - t[1]):
        if h <= 0:
            continue
        if y - h <= top:
            top = max(top, y + h)
    return top


class CoverError(ShippableError, ArithmeticError):
    """Shift-invert discs could not cover the strip right of the line up to the vertical bound."""

    def __init__(self, line: float, covered: float, height: float, nev: int):
        super().__init__(f"shift-invert discs ({nev} eigenvalues each) cover the strip right of Re p = {line:.6g} "
                         f"only up to |Im p| = {covered:.6g} of the proven bound {height:.6g}")
