"""The k rightmost characteristic roots of a delay system, complete right of a certified line.

Structure first: det M(p) is the product of the determinants of the strongly connected
components' blocks (:func:`~.structure.decompose`), so the roots are the union of the blocks'
roots, multiplicities added. Each block is solved by the cheapest method its determinant allows:

* "structure": a block p - d_i (one state, no self-coupling) has the exact root d_i;
* "lambert-w": a block with one delay and a uniform diagonal, (p - d) I - e^{-tau p} A, has the
  Lambert-W roots of its scalar factors (:mod:`.closedform`), complete right of a branch bound;
* "igd-dense" / "igd-sparse-shift-invert": every other block gets a Chebyshev collocation of its
  own infinitesimal generator (its own tau_max, nodes sized to the roots it must resolve), dense
  LAPACK when small, shift-invert Arnoldi through an N_c x N_c solve when large
  (:mod:`.collocation`), then Newton or contour refinement (:mod:`.refine`). Where the
  collocation leaves roots unresolved or misses some, blocks of up to LOCATE_LIMIT states, and
  blocks of up to LOCATE_DENSE_LIMIT whose roots crowd the axis (CROWDED_FIRST_GRID) or whose
  shift-invert fails, have their roots right of a line located by argument-principle counts
  (:mod:`.locate`).

Completeness: the k rightmost roots over all blocks fix a line between the k-th and the next
root or candidate left of it (no farther than 1 / (2 tau_max) left of the k-th, where the box of
proven bounds is still small; never right of a root reported). Every root right of it is
accounted for, block by block: exact blocks and Lambert-W
enumerations by construction, collocated blocks by an argument-principle count of their own
determinant on the box of proven bounds (:func:`~.contour.argument_count`) or, for blocks too
large to sample, by shift-invert discs covering the strip up to the proven vertical bound
(:mod:`.krylov`).
"""
from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field

import numpy as np

from delaycons.errors import ShippableError

from ..system import DelaySystem, as_system
from .closedform import lambert_component_roots, ode_component_roots, zero_root_index
from .collocation import DENSE_IGD_LIMIT, NODES_MIN, SPECTRAL_TARGET, ShiftInvertError, dense_spectrum, nodes_for
from .contour import (ARG_DENSE_LIMIT, MAX_PHASE_STEP, ArgumentCount, ArgumentCountError, BoxTooLarge,
                      PhaseUnresolved, OnRootError, argument_count, disc_moments, first_grid)
from .krylov import CoverError, KrylovCover, krylov_candidates
from .locate import LOCATE_LIMIT, LOCATE_MAX_ROOTS, TooManyRoots, count_right_of, locate_roots
from .refine import (DENSE_SVD_LIMIT, Cluster, RootRefinementError, clusters as make_clusters, newton_refine,
                     realify, residual, resolve_cluster, system_scale, wanted)
from .structure import Component, ZeroMultiplicityError, ZeroRoot, vertical_bound
from .threads import single_blas_thread

__all__ = ["ComponentCheck", "Completeness", "RootsResult", "SpectrumIncompleteError", "rightmost_roots"]

#: Two roots closer than this (relative to max(1, |p|)) are one root: below the accuracy of any
#: root reported (residual <= 1e-10), so two blocks' copies of one value cannot be told apart.
MERGE_TOL = 1e-10
#: Above this many states a block's roots are not Newton-refined (each step would need a sparse LU
#: of M(lambda), 80 s on a 10,000-agent random digraph); its generator is collocated to
#: KRYLOV_TARGET instead, so that the eigenvalues themselves meet the residual target (the discs
#: of its cover only to krylov.COVER_TARGET: what they find right of the line is solved again).
NEWTON_LIMIT = 3000
KRYLOV_TARGET = 1e-11
#: Shift-invert candidates that Newton refines need only this accuracy.
CANDIDATE_TARGET = 1e-6
#: Attempts per collocated block before SpectrumIncompleteError.
ATTEMPTS = 4
#: A block small enough to be located by counts (LOCATE_LIMIT states) stops growing its dense
#: collocation at this many states: locating the roots that collocation leaves unresolved is
#: cheaper than an eigenproblem twice the size (random digraphs of 5-10 agents, delays over
#: 1:100: 3x less time for the same roots to 1e-14 than growing to DENSE_IGD_LIMIT).
LOCATE_DENSE_LIMIT = 400
#: A block of more than LOCATE_LIMIT but at most LOCATE_DENSE_LIMIT states is located by counts
#: too (:meth:`_General._crowded`) where the first grid of a count's side along Re p = -1 / tau_c
#: up to the proven vertical bound holds at least this many samples: there the roots crowd the
#: axis, so the shift-invert discs nearest a shift hold nearly equidistant eigenvalues, and a
#: count costs little. Nine random digraphs of 45-250 agents, delays over 1:100 up to 10-100 s
#: (first grids of 350-15,000 samples): shift-invert took 14-151 s or gave a ShiftInvertError
#: after 19-59 s (6 of 9), located 0.7-25 s, the same roots where both gave them. Six more of
#: 45-200 agents, first grids of 46-209: shift-invert 1.05-35 s, located 0.35-11 s (at 46 the
#: same, 1.3 s). With delays up to 1-2 s (first grids of 8-35) shift-invert takes 0.2-6 s, and
#: located 0.5-98 s (200-400 states: 12-98 s).
CROWDED_FIRST_GRID = 50
#: The search for a line to locate from counts at most this many times (a search closing in on
#: the largest box the sampling budget allows took 60 counts of 7 s each, and was repeated).
SEARCH_COUNTS = 16
#: The search's step from the too-many side is at most this many times the one the deepest
#: count suggests (:func:`_next_line`).
CREEP = 1.5
#: The search's window (between the roots wanted and half a cap of 4 times that) widens in
#: proportion to the first grid of the line's side above this many samples, up to twice: a root
#: located costs some 5 ms there, a count of the search 0.5-2.5 s on delays of 10-1000 s.
WIDE_FIRST_GRID = 500_000
#: There the cap CREEP on a step grows this many times with each step it held back in a row.
CREEP_GROWTH = 2.0
#: A count of the search that stops early above the window, estimated at most this many times
#: the cap, is finished to the cap, and a line with up to cap roots ends the search. Such
#: estimates run 2-9x high (:func:`_next_line`; 4x on average over 60 counts of 15 networks),
#: so many of these lines hold fewer than cap roots, and the next count would likely fall below
#: the window, which costs a whole box (a count of strong links stopped at 21 roots, estimated
#: at 81: a finished count located 23; the search instead went on to two whole boxes, of 9 and
#: 17 roots). Finished counts estimated at 80-320 held 21-59 roots: on 20 blocks of strong
#: links, 8 rather than 4 took one whole box less on one block, one early count less on two, and
#: more on none.
NEAR_WINDOW = 8.0
#: The search takes a line for a cloud's edge (:meth:`_General._bisect_line`) once the gap between
#: it (fewer roots right of it than wanted) and a line too deep to sample is at most this times
#: |line|. On a 10-agent complete digraph of strong links the count went from 3 roots to one
#: that 400,000 samples could not resolve within 4e-6 of Re p = -0.00543, and 16 more counts
#: of 0.45 s each closed in on that gap in vain. (A side's budget now grows with its first grid,
#: :func:`~.contour.side_budget`, and counts that network whole: an edge is where it ends.)
EDGE_WIDTH = 1e-3


class _Relocated(Exception):
    """A block replaced its roots by located ones: select the k rightmost again."""


class SpectrumIncompleteError(ShippableError, ArithmeticError):
    """The roots right of a line could not be certified complete: the argument principle counts
    more than the discretisation found, or no line could be counted at all.

    ``counted`` and ``found`` are -1 where that number is not known (the message then says what
    failed instead of quoting it)."""

    def __init__(self, line: float, counted: int, found: int, where: str = ""):
        self.line, self.counted, self.found = line, counted, found
        if counted >= 0:
            what = (f"{counted} roots lie right of Re p = {line:.6g} by the argument principle "
                    f"but the collocation found {found}")
        elif found >= 0:
            what = f"the {found} roots found right of Re p = {line:.6g} could not be certified complete"
        else:
            what = f"the rightmost roots could not be certified complete (last line Re p = {line:.6g})"
        super().__init__(what + (f": {where}" if where else ""))


@dataclass(frozen=True)
class ComponentCheck:
    """How the roots of one block right of the validation line were accounted for.

    Attributes
    ----------
    component : int
        Its position in topological order (``system.spectral_components``).
    states : int
        Its size.
    kind : str
        "exact", "lambert" or "general" (:data:`~.structure.COMPONENT_KINDS`).
    method : str
        "exact" (the block's single root), "enumeration" (every Lambert-W branch right of the
        branch bound, or every eigenvalue of a block without delays), "argument-principle" (a count of the block's det on the box of proven
        bounds), "krylov-cover" (shift-invert discs covering the strip up to the proven
        vertical bound) or "none" (``validate=False``).
    count : int
        Roots of the block right of the line, with multiplicity.
    detail : ArgumentCount or KrylovCover or None
    """

    component: int
    states: int
    kind: str
    method: str
    count: int
    detail: object = None


@dataclass(frozen=True)
class Completeness:
    """Every root right of ``line`` is listed: the count per block and how it was established.

    Attributes
    ----------
    line : float
        Between the last root returned and the next one.
    count : int
        Roots right of the line over all blocks, with multiplicity (the returned ones plus any
        cut-off conjugate-free remainder: equal to the sum of the multiplicities right of it).
    parts : tuple of ComponentCheck
        Only blocks with a root right of the line, or whose check sampled anything.
    """

    line: float
    count: int
    parts: tuple = ()

    @property
    def methods(self) -> tuple[str, ...]:
        return tuple(sorted({p.method for p in self.parts}))

    @property
    def points(self) -> int:
        """det M evaluations of the argument-principle counts."""
        return sum(p.detail.points for p in self.parts if isinstance(p.detail, ArgumentCount))


@dataclass(frozen=True)
class RootsResult:
    """The rightmost characteristic roots of det M(p) = 0.

    Attributes
    ----------
    roots : (K,) complex array
        Distinct roots (a multiple root appears once, see ``multiplicities``), real part
        descending (ties: nonnegative imaginary part first). K = k, or k + 1 when the k-th
        root's complex conjugate would otherwise be cut off (more when roots tie in real part,
        fewer when det M has fewer distinct roots: a network whose blocks are all single agents).
        The zero root, when present, is exactly 0 and counts towards k. Fewer than k, too, where
        ``shortfall`` says why.
    spectral_roots : (K,) complex array
        The same roots before refinement: the IGD eigenvalues (cluster means for multiple roots,
        which split by ~ error^(1/m) when defective), or the exact / closed-form values.
    residuals : (K,) array
        ``residual_kind`` of M(root): sigma_min(M_c) divided by the size of M_c's terms (see
        :func:`~.refine.term_scale`) for the block M_c the root belongs to, up to
        DENSE_SVD_LIMIT states, or the backward error ||M_c v||_1 / (term scale ||v||_1) above.
        It bounds the same quantity for the whole M (block triangular: a null vector of M_c
        extends to an approximate null vector of M with the same residual, and M's terms are at
        least M_c's). 0 for exact roots and the structural zero root.
    residual_kind : str
    multiplicities : (K,) int array
        Algebraic multiplicity (order of vanishing of det M), summed over blocks.
    refined : (K,) bool array
        ``refinement`` is not "none".
    refinement : (K,) str array
        "exact" (a block's exact or closed-form root), "newton" (bordered Newton, quadratic:
        simple roots), "contour" (a multiple root placed at the mean of the zeros in its circle,
        from the FFT of log det M), "zero" (the structural zero root, exactly 0) or "none"
        (``newton=False``, large blocks or neither method applied: the IGD value).
    methods : (K,) str array
        How each root was found: "structure", "eig" (a block without delays), "lambert-w", "igd-dense",
        "igd-sparse-shift-invert" or "argument-principle" (a small block whose roots the
        collocation could not resolve, located by recursive counts, :mod:`.locate`);
        "+"-joined when blocks share a root.
    zero_root : ZeroRoot
    spectral_abscissa : float
        Largest real part among the roots other than the zero root of a leaderless system (-inf
        if there are none); in a leader-grounded system p = 0 counts like any root.
    method : str
        The methods used, "+"-joined, with "+newton" when any root was Newton-refined.
    nodes : int
        The largest Chebyshev node count N of the collocated blocks (0 if none).
    shifts : tuple of complex
        Shift-invert targets used (empty without the sparse path).
    validation : Completeness or None
        None when ``validate`` is False.
    which, leader, k, tol : inputs.
    components : int
        Strongly connected components of the coupling graph (blocks of M).
    seconds : float
        Wall time of the computation.
    shortfall : str
        Empty, or why fewer than k roots are returned though det M has more: a block whose roots
        crowd into a cloud of nearly one real part, which no count could sample, so only its
        roots right of the cloud were located. The roots returned are still every root right of
        ``validation.line``, so the spectral abscissa stands.
    """

    roots: np.ndarray
    spectral_roots: np.ndarray
    residuals: np.ndarray
    residual_kind: str
    multiplicities: np.ndarray
    refined: np.ndarray
    refinement: np.ndarray
    zero_root: ZeroRoot
    spectral_abscissa: float
    method: str
    nodes: int
    shifts: tuple
    validation: Completeness | None
    which: str | None
    leader: bool
    k: int
    tol: float
    methods: np.ndarray = field(default_factory=lambda: np.empty(0, dtype=str))
    components: int = 1
    seconds: float = 0.0
    shortfall: str = ""


class _Progress:
    """A tqdm counter on stderr that appears only when the work lasts more than 2 s."""

    def __init__(self, enabled: bool, desc: str):
        self.bar = None
        if enabled:
            try:
                from tqdm import tqdm
                self.bar = tqdm(desc=desc, unit=" step", delay=2.0, file=sys.stderr, leave=False)
            except ImportError:                          # pragma: no cover - a declared dependency
                self.bar = None

    def tick(self, note: str | None = None):
        if self.bar is not None:
            if note:
                self.bar.set_postfix_str(note, refresh=False)
            self.bar.update(1)

    def close(self):
        if self.bar is not None:
            self.bar.close()


# ------------------------------------------------------------------------------ root records
@dataclass
class _Root:
    value: complex
    multiplicity: int
    spectral: complex
    refinement: str
    method: str
    vector: np.ndarray | None
    component: int
    residual: float | None = None
    parts: tuple = ()           # every block holding this root, when blocks share it
    uncertain: bool = False     # an IGD eigenvalue Newton could not confirm (possibly spurious)

    def __post_init__(self):
        if not self.parts:
            self.parts = (self.component,)


def _conjugates(rows: list) -> list:
    out = []
    for r in rows:
        out.append(r)
        if r.value.imag > 0:
            out.append(_Root(r.value.conjugate(), r.multiplicity, r.spectral.conjugate(), r.refinement, r.method,
                             None if r.vector is None else r.vector.conj(), r.component, r.residual,
                             uncertain=r.uncertain))
    return out


def _sort_key(r):
    return (-r.value.real, -r.value.imag)


# ------------------------------------------------------------------------------ the blocks
class _Block:
    """One component's roots, computed on demand and complete right of ``bound``."""

    def __init__(self, comp: Component):
        self.comp = comp
        self.rows: list[_Root] = []        # roots found (both half planes), refined
        self.extra: list[_Root] = []       # further candidates (unrefined, both half planes)
        self.bound = np.inf                # every root not in rows/extra has Re <= bound (if known)
        self.nodes = 0
        self.shifts: tuple = ()
        self.cover: KrylovCover | None = None
        self.wanted = 0

    def values(self):
        return self.rows


class _Exact(_Block):
    def solve(self, k: int, ctx) -> None:
        c = self.comp
        d = complex(c.diagonal)
        zero = c.zero_multiplicity == 1
        self.rows = [_Root(0j if zero else d, 1, d, "zero" if zero else "exact", "structure", None, c.index, 0.0)]
        self.bound = -np.inf
        self.wanted = k


class _Lambert(_Block):
    def solve(self, k: int, ctx, line: float | None = None) -> None:
        c = self.comp
        roots, mults, bound = lambert_component_roots(c, k=k, line=line, merge_tol=MERGE_TOL)
        zero = c.zero_multiplicity
        if zero is None:
            # no structural order: the closed form is exact to rounding, so a root that small is 0
            near = np.flatnonzero(np.abs(roots) <= 1e-8 * system_scale(c.system))
            zero = int(mults[near[0]]) if near.size else 0
        rows = []
        snapped = False
        if zero:
            snapped = zero_root_index(roots, mults, zero, c.system)
        for i, (r, m) in enumerate(zip(roots.tolist(), mults.tolist())):
            if zero and i == snapped:
                rows.append(_Root(0j, m, r, "zero", "lambert-w", None, c.index, 0.0))
            else:
                rows.append(_Root(r, m, r, "exact", "lambert-w", None, c.index))
        rows.sort(key=_sort_key)
        self.rows, self.bound, self.wanted = rows, bound, k


class _Ode(_Block):
    """A block without delays: the eigenvalues of its A_0 are all of its roots."""

    def solve(self, k: int, ctx) -> None:
        c = self.comp
        roots, mults, how = ode_component_roots(c, merge_tol=MERGE_TOL)
        zero = c.zero_multiplicity
        scale = system_scale(c.system)
        near = np.flatnonzero(np.abs(roots) <= 1e-8 * scale)
        if zero is not None and zero > 0 and (near.size == 0 or mults[near[0]] != zero):
            raise ZeroMultiplicityError(f"{c.system.name}: the structure gives a zero root of order {zero}, but "
                                        f"the eigenvalues of A_0 do not")
        rows = []
        for i, (r, m, h) in enumerate(zip(roots.tolist(), mults.tolist(), how.tolist())):
            if near.size and i == near[0]:
                rows.append(_Root(0j, m, r, "zero", "eig", None, c.index, 0.0))
            else:
                rows.append(_Root(r, m, r, h, "eig", None, c.index))
        self.rows, self.bound, self.wanted = sorted(rows, key=_sort_key), -np.inf, k


class _General(_Block):
    """A block for the collocated generator: dense IGD, or shift-invert Arnoldi when large."""

    def __init__(self, comp: Component, opts: dict, seed: int):
        super().__init__(comp)
        self.opts, self.seed = opts, seed
        self.attempt = 0
        sub = comp.system
        self.sub = sub
        self.scale = system_scale(sub)
        self.large = sub.size > NEWTON_LIMIT
        self.dense_newton = sub.size <= ARG_DENSE_LIMIT
        # the count costs two LUs of the block per contour point: dense and cheap up to
        # ARG_DENSE_LIMIT states, above it the shift-invert cover is the cheaper evidence
        self.certify = "argument-principle" if sub.size <= ARG_DENSE_LIMIT else "krylov-cover"
        self.method_label = ""
        self.located: float | None = None     # every root right of this line was located by counts
        self.located_count = None
        # the block is located by counts where the collocation leaves roots unresolved (or misses
        # some): small blocks, and blocks whose roots crowd the axis (or whose shift-invert failed)
        self.relocatable = sub.size <= LOCATE_LIMIT or self._crowded()
        self.shortfall = ""                   # why fewer than the roots wanted were located (_locate)

    def solve(self, k: int, ctx) -> None:
        sub, opts = self.sub, self.opts
        if sub.tau_max <= 0.0:
            raise ValueError(f"{sub.name} has no delayed entries; its roots are the eigenvalues of A_0")
        self.wanted = k
        zero = self.comp.zero_multiplicity
        method = opts["method"]
        nodes = opts["nodes"]
        grow = 2 ** self.attempt
        rng = np.random.default_rng([self.seed, self.comp.index, self.attempt])
        krylov_target = KRYLOV_TARGET if self.large else (CANDIDATE_TARGET if opts["newton"] else SPECTRAL_TARGET)
        first = 2.0 * np.pi * np.ceil(k / sub.size) / sub.tau_max
        N = int(nodes) if nodes is not None else nodes_for(first, sub.tau_max)
        # what locating the roots by counts asks of the call, whatever the block
        may_locate = 2 * k <= LOCATE_MAX_ROOTS and method is None and opts["newton"] and opts["shifts"] is None
        locatable = self.relocatable and may_locate
        limit = LOCATE_DENSE_LIMIT if locatable else DENSE_IGD_LIMIT
        if locatable and nodes is None and sub.size * (N + 1) > limit:
            N = max(NODES_MIN, limit // sub.size - 1)      # what it leaves unresolved is located
        use_dense = method == "dense" or locatable or (method is None and opts["shifts"] is None
                                                       and sub.size * (N + 1) <= DENSE_IGD_LIMIT)
        self.underresolved = False
        if use_dense:
            for _ in range(8):
                lam, vec = dense_spectrum(sub, N)
                ctx.tick("dense IGD")
                cls = self._plausible(make_clusters(lam, vec, zero, self.scale), k)
                m = wanted(cls, k)
                if nodes is not None or not cls:
                    break
                need = nodes_for(1.25 * max(abs(cl.centre) for cl in cls[:m + 1]), sub.tau_max)
                if need <= N:
                    break
                if method is None and sub.size * (need + 1) > limit:
                    if locatable:
                        # the roots wanted need more nodes than a dense collocation of this
                        # block affords: its det is cheap, so they are located by counts instead
                        self.underresolved = True
                        break
                    N = need
                    use_dense = False
                    break
                N = need
        if not use_dense:
            # the discs cover the strip up to the proven vertical bound from the first pass: one
            # real shift misses the roots high up the wall of a large random network
            cover = True
            # a retry covers the strip with more shifts rather than asking more of each one
            try:
                lam, vec, N, used, cov = krylov_candidates(
                    sub, k, nodes=nodes, zero=zero or 0, rng=rng, cover=cover and opts["shifts"] is None,
                    shifts=opts["shifts"], nev=max(2 * k + 10, 30) * (1 if cover else grow), target=krylov_target,
                    accurate=self.large or not opts["newton"], tick=lambda: ctx.tick("shift-invert"))
            except (ShiftInvertError, CoverError):
                if self.relocatable or sub.size > LOCATE_DENSE_LIMIT or not may_locate:
                    raise
                # the eigenvalues nearest every shift lie at nearly one distance: counts locate
                # the roots instead, from a dense collocation as small blocks have
                self.relocatable = True
                return self.solve(k, ctx)
            self.shifts, self.cover = used, cov
            cls = self._plausible(make_clusters(lam, vec, zero, self.scale), k)
        self.nodes = N
        self.method_label = "igd-dense" if use_dense else "igd-sparse-shift-invert"
        rows, rest = self._resolve(cls, k)
        self.rows = sorted(_conjugates(rows), key=_sort_key)
        self.extra = sorted(_conjugates(rest), key=_sort_key)
        self.bound = np.inf        # known only after the validation at a line

    def _crowded(self) -> bool:
        """Whether a block of at most LOCATE_DENSE_LIMIT states has its roots crowding the axis:
        the first grid of a count's side along Re p = -1 / tau_c, up to the proven vertical bound
        there, holds CROWDED_FIRST_GRID samples or more."""
        sub = self.sub
        if sub.size > LOCATE_DENSE_LIMIT or not sub.tau_max > 0.0:
            return False
        line = -1.0 / sub.tau_max
        return bool(first_grid(vertical_bound(sub, line), sub.tau_max) >= CROWDED_FIRST_GRID)

    def _plausible(self, cls: list[Cluster], k: int) -> list[Cluster]:
        """Drop IGD clusters that cannot be roots: right of the proven right bound, or above the
        proven vertical bound Y(x0) with Re >= x0 (x0: the lowest real part among the clusters
        that could make up the k rightmost). Under-resolved collocations put spurious
        eigenvalues there (large |Im|, real parts right of the true roots at that height)."""
        sub = self.sub
        if not cls:
            return cls
        b = sub.right_bound()
        slack = 1e-9 * max(abs(b), self.scale)
        head = [cl for cl in cls if not cl.zero][: 3 * k + 10]
        x0 = min((cl.centre.real for cl in head), default=0.0)
        y0 = vertical_bound(sub, x0) if head else np.inf
        keep = []
        for cl in cls:
            if cl.zero:
                keep.append(cl)
            elif cl.centre.real > b + slack:
                continue
            elif cl.centre.real >= x0 and abs(cl.centre.imag) >= y0 * (1.0 + 1e-9):
                continue
            else:
                keep.append(cl)
        return keep

    def _resolve(self, cls: list[Cluster], k: int) -> tuple[list[_Root], list[_Root]]:
        """Refine clusters in order until k distinct roots are confirmed; the remaining clusters
        are candidates, and eigenvalues Newton could not confirm are kept as uncertain (the
        argument-principle count decides whether they are roots)."""
        sub, opts = self.sub, self.opts
        newton = opts["newton"] and not self.large
        rows, rest = [], []
        have = 0
        for cl in cls:
            if have >= k:
                rest.append(_Root(cl.centre, cl.multiplicity, cl.centre, "none", self.method_label,
                                  cl.vectors[:, 0] if cl.vectors.shape[1] else None, self.comp.index))
                continue
            if cl.zero:
                found = [self._zero_row(cl)]
            else:
                found = []
                for lam, spec, how, v, mult in resolve_cluster(sub, cl, newton=newton, tol=opts["tol"],
                                                               dense=self.dense_newton, scale=self.scale):
                    found.append(_Root(complex(lam), int(mult), complex(spec), how, self.method_label, v,
                                       self.comp.index, uncertain=newton and how == "none"))
            for r in found:
                if r.value.imag < 0:
                    # Newton from an upper eigenvalue reached the lower half: the data are real, so
                    # the mirror image is a root too (and the list stays closed under conjugation)
                    r.value, r.spectral = r.value.conjugate(), r.spectral.conjugate()
                    r.vector = None if r.vector is None else r.vector.conj()
                if r.uncertain:
                    rest.append(r)
                    continue
                # Newton from two clusters may reach one root: keep it once
                if self._known(r.value, rows):
                    continue
                rows.append(r)
                have += 2 if r.value.imag > 0 else 1
        return rows, rest

    def _zero_row(self, cl: Cluster) -> _Root:
        """The zero root: the declared order, checked by a contour count around 0 when the
        eigenvalues taken for it are not clearly apart from the rest; counted when undeclared."""
        sub = self.sub
        mult = cl.declared
        if mult is None or not cl.separated:
            radius = 0.5 * min(cl.gap, max(np.max(np.abs(cl.members)) * 1e3 if cl.members.size else 0.0,
                                           1e-6 * self.scale)) if np.isfinite(cl.gap) else 1e-3 * self.scale
            if mult is not None:
                radius = 0.5 * cl.gap if np.isfinite(cl.gap) else 1e-3 * self.scale
            try:
                disc = disc_moments(sub, 0j, radius)
            except ArgumentCountError as exc:
                raise ZeroMultiplicityError(f"{sub.name}: the order of the zero root could not be counted "
                                            f"({exc})") from None
            if mult is not None and disc.count != mult:
                raise ZeroMultiplicityError(
                    f"{sub.name}: the structure gives a zero root of order {mult}, but "
                    f"{disc.count} roots lie within {radius:.3g} of 0 by the argument principle")
            mult = disc.count
        vec = cl.vectors[:, 0] if cl.vectors.shape[1] else None
        return _Root(0j, int(mult), 0j, "zero", self.method_label, vec, self.comp.index, 0.0)

    # -------------------------------------------------------------- validation
    def validate(self, line: float, ctx) -> ComponentCheck:
        """Count this block's roots right of ``line`` and compare with those found.

        The count must equal the confirmed roots and candidates right of the line; uncertain
        eigenvalues there are then not roots (dropped). Any other count raises
        SpectrumIncompleteError (the caller retries with more nodes and eigenvalues).
        """
        if self.underresolved and self.located is None and self.opts["newton"]:
            self._locate(line, ctx)
            raise _Relocated()
        if self.located is not None and line >= self.located:
            count = sum(r.multiplicity for r in self.rows if r.value.real > line)
            return ComponentCheck(self.comp.index, self.sub.size, "general", "argument-principle", count,
                                  self.located_count)
        if self._confirm_candidates(line):
            raise _Relocated()
        trusted = sum(r.multiplicity for r in self.rows if r.value.real > line)
        cands = sum(r.multiplicity for r in self.extra if r.value.real > line and not r.uncertain)
        expected = trusted + cands
        if self.certify == "krylov-cover" and self.cover is not None:
            if self.cover.line > line:
                raise SpectrumIncompleteError(line, -1, expected, f"{self.sub.name}: the shift-invert cover "
                                              f"reaches only Re p = {self.cover.line:.6g}")
            self._drop_uncertain(line)
            self.bound = line
            return ComponentCheck(self.comp.index, self.sub.size, "general", "krylov-cover", expected, self.cover)
        known = self._deflation(line)
        try:
            # (a count above the expected one, where the collocation missed a cloud of roots, is
            # then known from the bottom of the box, and the roots are located)
            count = argument_count(self.sub, line, None, deflate=known,
                                   most=expected if self.relocatable else None)
        except ArgumentCountError:
            if not self.relocatable:
                raise
            count = None
        ctx.tick("argument principle")
        if count is None or count.count != expected:
            if self.relocatable:
                self._locate(line, ctx)
                raise _Relocated()
            raise SpectrumIncompleteError(line, count.count, expected, self.sub.name)
        self._drop_uncertain(line)
        self.bound = line
        return ComponentCheck(self.comp.index, self.sub.size, "general", "argument-principle", count.count, count)

    def _locate(self, line: float, ctx) -> None:
        """The collocation missed roots (or found spurious ones): find every root right of a line
        by recursive counts instead (:mod:`.locate`). The line starts at the one given; it moves
        right while too many roots lie beyond it, and left until at least the k wanted distinct
        roots do (so no other block's root can be taken before this block's unseen ones).

        "Too many" is first a few times the roots wanted (each located root costs some thousand
        det M evaluations, a count of the whole box about as many as one root): the line is
        searched for between the given one and the rightmost candidate until the count lies
        between the roots wanted and half that cap (or the cap, for a count finished next to
        the window: NEAR_WINDOW); where no such line exists (many roots of nearly one real
        part), the cap is LOCATE_MAX_ROOTS. Where the search ends at a cloud's edge (fewer roots
        than wanted right of a line, and left of it roots too crowded to count), the roots right
        of that line are located and the block says so (``shortfall``): they are all its roots
        right of the line, but fewer than wanted.

        Where the line's side starts with more than WIDE_FIRST_GRID samples (long delays), each
        count of the search costs far more than the few ms a located root does: the cap widens
        up to twice, and the search's steps may grow (CREEP_GROWTH). On 24 complete digraphs of
        strong links over delays of 10-1000 s: 28 % fewer det M evaluations, 229 counts instead
        of 372, the same roots."""
        sub, zero = self.sub, self.comp.zero_multiplicity or 0
        b = sub.right_bound()
        need = self.wanted
        if 2 * need > LOCATE_MAX_ROOTS:
            # the search keeps a line with between need and cap / 2 roots: none can exist
            raise SpectrumIncompleteError(line, -1, -1, f"{sub.name}: the collocation missed roots, and counts "
                                          f"locate at most {LOCATE_MAX_ROOTS // 2} roots of a block, "
                                          f"not the {need} wanted")
        # the window widens where each count of the search costs much more than locating the
        # roots it would let in (a whole count's samples grow with its line's first grid)
        first = first_grid(vertical_bound(sub, line), sub.tau_max)
        widen = min(max(first / WIDE_FIRST_GRID, 1.0), 2.0) if np.isfinite(first) else 2.0
        cap = min(LOCATE_MAX_ROOTS, max(int(4 * need * widen), need + 16))
        dear = widen > 1.0
        good = None              # the deepest line located so far (too few roots right of it)
        failed = None            # the shallowest line that could not be located
        counted = []             # the counters of the search's counts (one at the line is reused)
        edge = None              # the line at a cloud's edge that is located instead (_bisect_line)
        for _ in range(60):
            try:
                roots, mults, how, total, points = locate_roots(
                    sub, line, zero, tol=self.opts["tol"], max_roots=cap,
                    counted=next((c for c in reversed(counted) if c.line == line), None))
            except OnRootError:
                line = self._off_root(line)
                continue
            except (TooManyRoots, BoxTooLarge, ArgumentCountError) as exc:
                if good is None and isinstance(exc, (TooManyRoots, BoxTooLarge, PhaseUnresolved)):
                    # from the start too many roots beyond the line (or a box too large to
                    # sample, or a line next to more roots than the budget resolves): bisect
                    # for one with between ``need`` and cap / 2
                    start = line
                    known = exc.estimate if isinstance(exc, TooManyRoots) else None
                    found, line, crowded, edge = self._bisect_line(start, b, need, cap, zero, known, counted, dear)
                    if not found and crowded and cap < LOCATE_MAX_ROOTS and edge is None:
                        cap = LOCATE_MAX_ROOTS
                        found, line, crowded, edge = self._bisect_line(start, b, need, cap, zero, known, counted, dear)
                    if not found and edge is not None:
                        line = edge[0]        # the roots right of the cloud are all that can be located
                        continue
                    if not found:
                        raise SpectrumIncompleteError(start, -1, -1, f"{sub.name}: no line right of Re p = "
                                                      f"{start:.6g} with between {need} and {cap // 2} roots "
                                                      "right of it in a box that can be sampled") from None
                    continue
                if good is None:
                    raise
                # deeper than this cannot be located: retreat halfway towards the last good line
                failed = line
                line = 0.5 * (good[0] + failed)
                if abs(failed - good[0]) <= 1e-6 * max(abs(good[0]), self.scale):
                    raise SpectrumIncompleteError(good[0], -1, -1, f"{sub.name}: only {good[1]} roots could be "
                                                  f"located, {need} are wanted ({exc})") from None
                continue
            distinct = int(np.sum(np.where(roots.imag > 0, 2, 1)))
            if distinct >= need:
                break
            if edge is not None and line == edge[0]:
                if not np.any(roots != 0):
                    exc = SpectrumIncompleteError(line, -1, -1, f"{sub.name}: right of Re p = {line:.6g} lies no "
                                                  "root but the zero root, and just left of it the roots crowd too "
                                                  "closely for a count to be sampled (every other root lies left of "
                                                  "that line)")
                    exc.retry = False          # more nodes or roots wanted cannot sample the cloud
                    raise exc
                self.shortfall = (f"{sub.name}: {distinct} of the {need} roots wanted located; they are every "
                                  f"root right of Re p = {line:.6g}, and {line - edge[1]:.2g} left of that line "
                                  f"the roots crowd too closely for a count to be sampled within its budget "
                                  f"(a cloud of roots of nearly one real part)")
                break
            good = (line, distinct)
            # lower the line by the depth covered so far (never past a line that failed), or
            # only to just past the collocation's eigenvalues that would make up the roots still
            # wanted when they lie nearer: root density grows like e^{tau |Re p|} leftwards, and
            # doubling the depth from -375 to -750 on a network of weak links counted 11,704 roots
            top = float(np.max(roots.real)) if roots.size else b
            step = max(top - line, 1e-3 * self.scale)
            if failed is None:
                line = max(line - step, self._line_past_candidates(line, need - distinct))
            else:
                line = 0.5 * (line + failed)
        else:
            raise SpectrumIncompleteError(line, -1, -1, f"{sub.name}: no line with between {need} and "
                                          f"{LOCATE_MAX_ROOTS} roots right of it was found")
        ctx.tick("located")
        rows = [_Root(complex(z), int(m), complex(z), str(h), "argument-principle", None, self.comp.index,
                      0.0 if h == "zero" else None) for z, m, h in zip(roots, mults, how)]
        self.rows = sorted(_conjugates(rows), key=_sort_key)
        self.extra = []
        self.located, self.bound = float(line), float(line)
        self.located_count = ArgumentCount(count=int(total), winding=float(total), poles=0, radius=0.0,
                                           indentation=None, points=int(points), line=float(line),
                                           max_step=MAX_PHASE_STEP, which=sub.which, leader=sub.leader,
                                           deflated=int(zero), method="argument-principle")

    def _off_root(self, x: float) -> float:
        """A line just left of ``x`` (1e-6 relative): off a root whose real part x is, and with
        the same roots right of it otherwise."""
        return x - 1e-6 * max(abs(x), 1e-3 * self.scale)

    def _line_past_candidates(self, line: float, more: int) -> float:
        """A line left of the ``more`` distinct roots (conjugates count as two) that the
        collocation's eigenvalues left of ``line`` suggest, in the gap after them (at most
        1 / (2 tau_max) past the last, as in :func:`_select`); -inf when they are too few."""
        values = sorted({complex(r.value.real, abs(r.value.imag)) for r in self.rows + self.extra
                         if r.value.real < line}, key=lambda z: -z.real)
        total = 0
        for i, z in enumerate(values):
            total += 2 if z.imag > 0 else 1
            if total >= more:
                reach = 0.5 / self.sub.tau_max
                gap = z.real - values[i + 1].real if i + 1 < len(values) else np.inf
                return z.real - min(0.5 * gap, reach)
        return -np.inf

    def _bisect_line(self, line: float, b: float, need: int, cap: int, zero: int,
                     count_at_line: float | None = None,
                     counted: list | None = None, dear: bool = False) -> tuple[bool, float, bool, tuple | None]:
        """A line right of ``line`` with between ``need`` and cap / 2 roots right of it (or up to
        cap where a count that stopped early next to the window was finished: NEAR_WINDOW), by
        a safeguarded search on the count that closes in from the side with too many
        (:func:`_next_line`). The first count is just left of the rightmost nonzero candidate:
        that line ends the search when its count lies in the window, is the right end when fewer
        than ``need`` roots lie right of it, and the left end otherwise (the right end is then the
        proven bound b, with none).

        At most SEARCH_COUNTS counts; a box too large to sample, or a line whose phase the budget
        cannot resolve, counts as too deep. A count that passes the window may stop early
        (:func:`~.locate.count_right_of`'s ``limit``): its estimate places the next line.
        ``count_at_line`` is the count (or estimate) at ``line``. Returns whether a line was found, the last line tried,
        whether a count above the window was seen (else only lines too deep were: no such
        line can be sampled), and a cloud's edge as (the line right of it, the nearest line
        too crowded to sample) or None; ``counted`` gets the counters. Where ``dear`` (the
        counts cost far more than locating: :meth:`_locate`), a step the deepest count's cap held
        back lets that cap grow CREEP_GROWTH times for the next.

        A cloud: fewer than ``need`` roots right of a line (counted whole) and, within EDGE_WIDTH
        of it on the left, a line whose roots next to it need more samples than the budget
        (PhaseUnresolved). The roots crowd along one real part there, so every line through
        them is too deep, and the search ends with the first line as the cloud's edge. Between
        two such lines the search halves the gap; should its counts run out first, the two
        lines are the edge as far as it could tell."""
        sub = self.sub
        crowded = count_at_line is not None
        too_crowded = False          # the last count's line was too deep for the roots next to it

        def count(x, limit=None):
            """(the count, True), or (an estimate of a count above the window, False), or (None,
            False) where the line is too deep to sample (``too_crowded``: because the roots next
            to it need more samples than the budget, not because its box is too large)."""
            nonlocal too_crowded
            too_crowded = False
            for _ in range(8):
                try:
                    return count_right_of(sub, x, zero, keep=counted, limit=limit,
                                          extend=(cap, NEAR_WINDOW * cap)), True
                except TooManyRoots as exc:
                    return exc.estimate, False        # above the window: the count may have stopped early
                except (BoxTooLarge, PhaseUnresolved) as exc:
                    too_crowded = isinstance(exc, PhaseUnresolved)
                    return None, False                # too deep to sample
                except ArgumentCountError as exc:
                    if not isinstance(exc, OnRootError):
                        raise
                    x = self._off_root(x)                   # the count there is the same
            raise ArgumentCountError(f"{sub.name}: every line tried near Re p = {x:.6g} passes through a root")
        lo, hi = line, b
        c_lo = cap + 1 if count_at_line is None else count_at_line
        c_hi = 0
        # hi counted whole; lo too deep to sample for the roots next to it
        counted_hi, unsampled_lo = False, False

        def at_edge() -> bool:
            return counted_hi and unsampled_lo and hi - lo <= EDGE_WIDTH * max(abs(hi), 1.0 / sub.tau_max)
        # the counts (or estimates) above the window, by line: the next line extrapolates from them
        above = [] if count_at_line is None else [(line, float(count_at_line))]
        tops = [r.value.real for r in self.rows + self.extra if r.value != 0 and line < r.value.real < b]
        if tops:
            # just left of the rightmost candidate: a refined one is a root, and a side through
            # it ends in OnRootError after most of its samples (20-80k on strong links)
            top = self._off_root(max(tops))
            c_top, whole = count(top, limit=cap // 2) if top > line else (None, False)
            if c_top is not None and c_top < need:
                hi, c_hi, counted_hi = top, c_top, True
            elif whole:
                return True, top, crowded, None
            elif c_top is not None:
                lo, c_lo = top, c_top
                above.append((top, float(c_top)))
        mid, creep = line, CREEP
        for _ in range(SEARCH_COUNTS):
            if at_edge():
                return False, mid, crowded, (hi, lo)
            if unsampled_lo and counted_hi:
                # between a line too deep to sample and one with too few roots, both costing the
                # whole budget or box: halve the gap (the steps of _next_line, short from the
                # side of cheap stopped counts, took 16 counts to close in on a cloud's edge)
                mid = 0.5 * (lo + hi)
            else:
                mid, held = _next_line(lo, hi, c_lo, c_hi, above, need, cap // 2, creep)
                creep = creep * CREEP_GROWTH if held and dear else CREEP
            c, whole = count(mid, limit=cap // 2)
            if c is None:
                lo, c_lo, unsampled_lo = mid, cap + 1, too_crowded
            elif not whole:
                lo, c_lo, crowded, unsampled_lo = mid, c, True, False
                above.append((mid, float(c)))
            elif c < need:
                hi, c_hi, counted_hi = mid, c, True
            else:
                return True, mid, crowded, None
        # out of counts between a line too crowded to sample and one with too few roots: the
        # latter is the edge as far as the search could tell
        return False, mid, crowded, ((hi, lo) if counted_hi and unsampled_lo else None)

    def _confirm_candidates(self, line: float) -> bool:
        """Newton-refine the unrefined candidates right of ``line``: one that converges to itself
        is a root and joins the rows (returns True: the k rightmost must be selected again); one
        that does not is marked uncertain, so that the count does not take it for a root.

        Candidates lie left of the kept roots unless Newton from an earlier cluster went to a
        root far from its eigenvalue (an under-resolved collocation); the line lies left of the
        kept roots (:func:`_select`), so such a candidate is inside the count, and taking a
        spurious one as found there could match a count that holds a root nobody found (a
        9-ring of weak links: the candidate -74.55 + 13.3j stood in for the missed root
        -75.15 + 4.80j, and -75.78 + 23.8j was reported as the 10th root)."""
        if not self.opts["newton"] or self.large:
            return False
        added = []
        for r in self.extra:
            if r.value.real <= line or r.uncertain or r.value.imag < 0:
                continue
            confirmed = self._newton_confirms(r)
            # not a root, or one already found: not a further one
            if confirmed is None or self._known(confirmed[0], self.rows + added):
                r.uncertain = True
                continue
            added.append(_Root(confirmed[0], 1, r.spectral, "newton", self.method_label, confirmed[1],
                               self.comp.index))
        # the mirror images of the candidates follow their upper half
        doubtful = {r.value.conjugate() for r in self.extra if r.uncertain and r.value.imag > 0}
        for r in self.extra:
            if r.value.imag < 0 and r.value in doubtful:
                r.uncertain = True
        if not added:
            return False
        moved = {complex(a.spectral) for a in added}
        self.extra = [r for r in self.extra if complex(r.spectral) not in moved
                      and complex(r.spectral).conjugate() not in moved]
        self.rows = sorted(self.rows + _conjugates(added), key=_sort_key)
        return True

    def _newton_confirms(self, r: _Root) -> tuple[complex, np.ndarray] | None:
        """(root, vector) when Newton from the simple candidate ``r`` converges to within 1e-4 of
        it (a root it stands for), else None: no vector, a cluster, no convergence, or a root
        elsewhere."""
        if r.vector is None or r.multiplicity != 1:
            return None
        try:
            new, v, _ = newton_refine(self.sub, r.value, r.vector, self.opts["tol"], dense=self.dense_newton,
                                      floor=1e-8 * self.scale)
        except RootRefinementError:
            return None
        if abs(new - r.value) > 1e-4 * max(1.0, abs(r.value)):
            return None
        return complex(realify(new, r.value.imag == 0)), v

    def _known(self, value: complex, rows: list) -> bool:
        """Whether ``value`` is one of ``rows``' roots (Newton from two eigenvalues may reach one)."""
        return any(abs(value - o.value) <= 1e-8 * max(abs(value), 1e-8 * self.scale) for o in rows)

    def _drop_uncertain(self, line: float) -> None:
        """Right of a validated line the count leaves no room for unconfirmed eigenvalues."""
        self.extra = [r for r in self.extra if not (r.uncertain and r.value.real > line)]

    def _deflation(self, line: float) -> np.ndarray:
        """Roots to divide out for the count: the confirmed roots (repeated by multiplicity) and
        the candidates near the line that Newton confirms, so that only roots the collocation
        missed make the sampled phase turn quickly. Unconfirmed eigenvalues are not divided out:
        one that is no root puts a pole into g, and a pole just outside the box beside a root
        just inside turns the phase by 2 pi over a stretch the sampling may step across."""
        known = [np.repeat([r.value for r in self.rows], [r.multiplicity for r in self.rows])]
        band = max(0.5 * abs(line), 0.5 * self.scale * 1e-3, 0.5)
        for r in self.extra:
            value = r.value
            if abs(value.real - line) > band or value.imag < 0 or self.large or r.uncertain:
                continue
            confirmed = self._newton_confirms(r)
            if confirmed is None:
                continue     # converged elsewhere: not a trustworthy deflation point
            value = confirmed[0]
            known.append(np.array([value, value.conjugate()]) if value.imag > 0 else np.array([value]))
        return np.concatenate(known).astype(complex)


def _next_line(lo: float, hi: float, c_lo: float, c_hi: float, above: list, need: int, top: int,
               creep: float = CREEP) -> tuple[float, bool]:
    """The next line of :meth:`_General._bisect_line`'s search, strictly between ``lo`` (c_lo
    roots right of it, more than ``top``) and ``hi`` (c_hi, fewer than ``need``), aimed at
    sqrt(need top) roots; ``above`` holds the (line, count or estimate) of the counts above the
    window so far, the one at ``lo`` among them.

    The rightmost roots of a block with many of them end in a cloud: right of its edge a line has
    a handful of roots right of it, left of it their count rises steeply. A line placed by
    interpolating log(count + 1) towards the flat side lands there, again and again (a 5-agent
    complete digraph of strong links: three counts of 1 or 9 roots in a row), and the counts that
    find too few cost the most, as they trace the whole box, while those above the window stop
    early (their estimates, scaled up from the part of the box counted, are rough: often 2-9x
    too high). So the line comes from the too-many side: the square root of the count,
    extrapolated linearly from the two counts nearest the window, meets the aim there. It falls
    short of the aim, onto the cheap side, where the count rises at least quadratically away
    from the edge; the line moves at most CREEP times as far as the same extrapolation from the
    deepest count takes it, and where it would pass 0.9 of the bracket the bracket is halved.
    With fewer than two counts above the window, log(count + 1) is interpolated between the
    bracket's ends, but the line moves at most a quarter of the way from ``lo``. ``creep``
    replaces CREEP where the search's counts are dear (:meth:`_General._locate`); returns the
    line and whether the deepest count's cap held the step back."""
    aim = np.sqrt(need * top)
    if len(above) >= 2:
        (x1, c1), (x2, c2) = sorted(above)[-2:]
        # (the nearest two estimates can tie, or even rise rightwards: the deepest one still
        # gives a step, where the log-interpolation towards the far end jumped past the edge; two
        # stops at the same roots can differ in the last bits of their estimates, 46.714285714285715
        # and 46.71428571428571, and a tie within rounding is a tie)
        steps = [(np.sqrt(c2) - np.sqrt(aim)) * (x2 - x) / (np.sqrt(c) - np.sqrt(c2)) for x, c in (
            (x1, c1), min(above)) if c > c2 * (1.0 + 1e-9)]
        if x2 == lo and c2 > aim and steps:
            step = min(steps[0], creep * steps[-1])
            if step < 0.9 * (hi - lo):
                return float(lo + step), step < steps[0]
            return float(0.5 * (lo + hi)), False
    frac = (np.log(c_lo + 1.0) - np.log(aim + 1.0)) / (np.log(c_lo + 1.0) - np.log(c_hi + 1.0))
    return float(lo + (hi - lo) * min(max(frac, 0.1), 0.25)), False


# ------------------------------------------------------------------------------ the entry point
def rightmost_roots(system, *, which: str | None = None, leader: bool | None = None, k: int = 10,
                    nodes: int | None = None, newton: bool = True, tol: float = 1e-12,
                    validate: bool = True, method: str | None = None, shifts=None,
                    structure: bool = True, progress: bool = False,
                    rng: np.random.Generator | None = None) -> RootsResult:
    """The k rightmost roots of det M(p) = 0 (M(p) = pI + D_x + G - X_T(p) of eq. 15 / 4 / 25 for
    a network system, pI - A_0 - sum A_k e^{-tau_k p} for any :class:`DelaySystem`).

    Method (module docstring): split det M over the strongly connected components; exact roots
    and Lambert-W closed forms where a block allows, Chebyshev collocation of the block's
    infinitesimal generator on [-tau_c, 0] (Breda-Maset-Vermiglio) otherwise. IGD eigenvalues
    within CLUSTER_TOL are grouped; the structural zero root takes exactly as many eigenvalues
    nearest 0 as its order; a lone eigenvalue gets bordered Newton refinement on
    M(lambda) v = 0; a group (a multiple root) is resolved by the argument principle on a circle
    around it (its count is the multiplicity and, when the power sums show the zeros coincide,
    their mean is the root). Then (``validate``) every root right of the line between the last
    returned root and the next one is accounted for, block by block (:class:`Completeness`).

    Node rule (``nodes=None``): N = :func:`~.collocation.nodes_for` (modulus, tau_c), the fewest
    Chebyshev nodes that interpolate exp(lambda theta) on [-tau_c, 0] to SPECTRAL_TARGET for
    |lambda| <= modulus; first modulus = 2 pi ceil(k / N_c) / tau_c (one Lambert-W branch per
    N_c roots), raised to 1.25 max |lambda| over the wanted roots and the next candidate when
    that asks for more nodes. Blocks with N_c (N + 1) > DENSE_IGD_LIMIT use shift-invert Arnoldi
    (:class:`~.collocation.ShiftInvert`); blocks above NEWTON_LIMIT states are collocated to
    KRYLOV_TARGET instead of Newton-refined.

    Parameters
    ----------
    system : DelaySystem or Network
    which : {"w", "b"}, optional
        For a Network: W (position subsystem, default) or B (observer).
    leader : bool, optional
        For a Network: ground with diag(x_i0) (Corollary 1, eq. 25).
    k : int
        Number of DISTINCT roots wanted: a multiple root counts once whatever its multiplicity
        (the zero root counts; a conjugate pair is not split).
    nodes : int, optional
        Fix N for every collocated block instead of the rule.
    newton : bool
        Refine with Newton (else the IGD eigenvalues are returned; residuals still computed).
    tol : float
        Newton stops when |delta lambda| <= tol |lambda| (or tol times a small fraction of the
        block's scale near 0).
    validate : bool
        Account for every root right of the line (:class:`Completeness`).
    method : {"dense", "sparse"}, optional
        Force the collocated blocks' eigenvalue method; default by size.
    shifts : sequence of complex, optional
        Shift-invert targets for the sparse path (default: placed by the method).
    structure : bool
        Split det M over the strongly connected components (default). False treats the whole
        system as one collocated block (the plain approach; for cross-checks).
    progress : bool
        Show a progress counter on stderr when the work lasts more than 2 s (default off: the
        command line turns it on; charts, margins and reports call this many times).
    rng : numpy.random.Generator, optional
        Seeds the Arnoldi start vectors (default: a fixed seed, so the same input gives the
        same bytes).

    Raises
    ------
    SpectrumIncompleteError
        A block's roots right of the line could not all be found.
    ZeroMultiplicityError
        The zero root's order found numerically contradicts its structural order.
    """
    if isinstance(k, bool) or int(k) != k or k < 1:
        raise ValueError(f"k must be a positive whole number, got {k!r}")
    if method not in (None, "dense", "sparse"):
        raise ValueError(f"method must be 'dense' or 'sparse', got {method!r}")
    system = as_system(system, which, leader)
    if system.tau_max <= 0.0 and not structure:
        # the structure would hand it to the eigenvalues of A_0 (blocks without delays)
        raise ValueError(f"{system.name} has no delayed entries; its roots are the eigenvalues of A_0")
    seed = int((rng if rng is not None else np.random.default_rng(0)).integers(2 ** 62))
    opts = dict(nodes=nodes, newton=newton, tol=float(tol), method=method,
                shifts=None if shifts is None else tuple(complex(z) for z in shifts))
    t0 = time.perf_counter()
    ctx = _Progress(progress, f"roots of {system.name}")
    try:
        with single_blas_thread():
            return _rightmost(system, int(k), opts, seed, validate, ctx, t0, structure)
    finally:
        ctx.close()


def _rightmost(system: DelaySystem, k: int, opts: dict, seed: int, validate: bool, ctx, t0: float,
               structure: bool) -> RootsResult:
    zr = system.zero_root
    blocks = []
    comps = system.spectral_components if structure else (
        Component(index=0, states=np.arange(system.size), kind="general", zero_multiplicity=zr.multiplicity,
                  system=system),)
    for comp in comps:
        if comp.kind == "exact":
            blocks.append(_Exact(comp))
        elif comp.kind == "ode":
            blocks.append(_Ode(comp))
        elif comp.kind == "lambert" and opts["method"] is None and opts["nodes"] is None:
            blocks.append(_Lambert(comp))
        else:
            blocks.append(_General(comp, opts, seed))
    for b in blocks:
        b.solve(k, ctx)
    checks = None
    for _ in range(ATTEMPTS * max(1, len(blocks))):
        kept, line, rest_max = _select(blocks, k)
        # a closed form must be complete right of the line
        short = [b for b in blocks if isinstance(b, _Lambert) and b.bound >= line]
        if short:
            for b in short:
                b.solve(k, ctx, line=line - (kept[-1].value.real - line))
            continue
        if not validate:
            break
        try:
            checks = _validate_moving(blocks, kept, line, ctx)
            break
        except _Relocated:
            continue
        except (SpectrumIncompleteError, ArgumentCountError) as exc:
            if not getattr(exc, "retry", True):
                raise
            failed = getattr(exc, "block", None)
            retry = [b for b in blocks if isinstance(b, _General) and (failed is None or b is failed)]
            retry = [b for b in retry if b.attempt + 1 < ATTEMPTS]
            if not retry:
                raise
            for b in retry:
                b.attempt += 1
                b.solve(2 * b.wanted, ctx)
    else:
        raise SpectrumIncompleteError(line, -1, -1, "no line with every block complete was found")
    return _result(system, blocks, kept, line, checks, zr, k, opts, t0)


def _select(blocks, k: int):
    """The k rightmost distinct roots over the blocks (merged across blocks), and the line
    between the last of them and the next root or candidate left of it: midway, but no farther
    left of the last than 1 / (2 tau_max). Any line in the gap is as good a boundary, and left of
    the axis the proven box that holds every root right of the line grows like e^{-tau_max line}: a line
    halfway into a wide gap (a kept root at -305 and the next candidate at -800, tau_max = 0.07
    s) asked for a box of height 2e6 and 200,000 samples, one 1 / (2 tau_max) past the kept root
    for a box of height ~600."""
    # a block located only right of a cloud's edge (_General._locate) knows none of its roots left
    # of it: no root there can be taken as one of the rightmost
    floor = max((b.located for b in blocks if isinstance(b, _General) and b.shortfall), default=-np.inf)
    merged = [r for r in _merge([r for b in blocks for r in b.rows]) if r.value.real > floor]
    candidates = [r for b in blocks for r in b.extra if not r.uncertain]
    keep = min(k, len(merged))
    while keep < len(merged) and merged[keep - 1].value.imag > 0:
        keep += 1                                              # do not split a conjugate pair
    def next_real(start, below=np.inf):
        others = [r.value.real for r in merged[start:]] + [r.value.real for r in candidates]
        # blocks complete only right of a bound may hide roots just left of it
        others += [b.bound for b in blocks if isinstance(b, _Lambert) and np.isfinite(b.bound)]
        others += [b.located for b in blocks if isinstance(b, _General) and b.located is not None]
        others = [x for x in others if x < below]
        return max(others) if others else -np.inf
    tau = max((b.comp.system.tau_max for b in blocks if b.comp.system is not None), default=0.0)
    # near the axis a line resolves roots to about eps |M| / |M'| ~ eps / tau_max on long strong
    # links (|M'| ~ tau_max |a|): the absolute floor of a tie shrinks with it, or on a delay of
    # 1e6 s the roots next to the axis (10^-17 apart) would all tie and be kept
    scale = max((system_scale(b.comp.system) for b in blocks if b.comp.system is not None), default=1.0)
    floor = 1e-6 / max(1.0, tau * scale)
    while True:
        last = min(r.value.real for r in merged[:keep])
        rest = next_real(keep)
        # a line squeezed between roots closer than this would pass within rounding of both
        tie = 1e-6 * max(abs(last), floor)
        if keep < len(merged) and rest >= last - tie and merged[keep].value.real >= last - tie:
            keep += 1                                          # roots that tie in real part go together
            while keep < len(merged) and merged[keep - 1].value.imag > 0:
                keep += 1
            continue
        break
    reach = 0.5 / tau if tau > 0.0 else np.inf
    # the line lies left of every kept root: a candidate right of the last one (Newton from an
    # earlier eigenvalue went to a root far from it) is left inside the count, which decides it
    rest = next_real(keep, below=last - tie)
    if np.isfinite(rest):
        line = last - min(0.5 * (last - rest), reach)
    else:
        line = last - min(max(1.0, abs(last)), reach)
    return merged[:keep], line, rest


def _merge(rows: list) -> list:
    """One record per distinct root over the blocks, multiplicities added, sorted."""
    rows = sorted(rows, key=_sort_key)
    out: list = []
    for r in rows:
        for o in out[-8:]:
            if abs(o.value - r.value) <= MERGE_TOL * max(1.0, abs(r.value)):
                o.multiplicity += r.multiplicity
                if r.method not in o.method.split("+"):
                    o.method = o.method + "+" + r.method
                o.residual = None if (o.residual is None or r.residual is None) else max(o.residual, r.residual)
                o.parts = o.parts + (r.component,)
                break
        else:
            out.append(_Root(r.value, r.multiplicity, r.spectral, r.refinement, r.method, r.vector, r.component,
                             r.residual))
    out.sort(key=_sort_key)
    return out


def _validate_moving(blocks, kept, line: float, ctx) -> Completeness:
    """:func:`_validate`, moving the line towards the last kept root when it passes through an
    unknown root (any line strictly between the kept roots and the next one is as good)."""
    last = min(r.value.real for r in kept)
    for frac in (0.0, 0.25, 0.5, 0.75):
        try:
            return _validate(blocks, kept, line + frac * (last - line), ctx)
        except OnRootError:
            continue
    raise SpectrumIncompleteError(line, -1, -1, "every line tried passes through a root")


def _validate(blocks, kept, line: float, ctx) -> Completeness:
    parts = []
    total = 0
    for b in blocks:
        if isinstance(b, _Exact):
            count = sum(r.multiplicity for r in b.rows if r.value.real > line)
            if count:
                parts.append(ComponentCheck(b.comp.index, 1, "exact", "exact", count))
            total += count
        elif isinstance(b, (_Lambert, _Ode)):
            count = sum(r.multiplicity for r in b.rows if r.value.real > line)
            if count:
                parts.append(ComponentCheck(b.comp.index, b.comp.size, b.comp.kind, "enumeration", count))
            total += count
        else:
            try:
                check = b.validate(line, ctx)
            except (SpectrumIncompleteError, ArgumentCountError) as exc:
                exc.block = b
                raise
            except _Relocated:
                raise
            parts.append(check)
            total += check.count
    return Completeness(line=float(line), count=int(total), parts=tuple(parts))


def _result(system, blocks, kept, line, checks, zr, k, opts, t0) -> RootsResult:
    by_index = {b.comp.index: b for b in blocks}
    residuals = []
    for r in kept:
        if r.residual is None:
            values = []
            for c in r.parts:
                sub = by_index[c].comp.system
                values.append(0.0 if sub is None else _residual(sub, r.value, r.vector))
            r.residual = max(values)
        residuals.append(r.residual)
    roots = np.array([r.value for r in kept], dtype=complex)
    refinement = np.array([r.refinement for r in kept])
    methods = np.array([r.method for r in kept])
    # the zero root of a leaderless system is the consensus mode; grounded by a leader, p = 0 is
    # a root like any other (an agent the leader does not reach): it counts
    nonzero = roots[~((roots == 0) & zr.present & (not system.leader))]
    abscissa = float(nonzero.real.max()) if nonzero.size else float("-inf")
    order = ["structure", "eig", "lambert-w", "igd-dense", "igd-sparse-shift-invert", "argument-principle"]
    used = {m for r in kept for m in r.method.split("+")}
    label = "+".join(m for m in order if m in used)
    if any(r.refinement == "newton" for r in kept):
        label += "+newton"
    general = [b for b in blocks if isinstance(b, _General)]
    large = any(b.comp.system.size > DENSE_SVD_LIMIT for b in general)
    kind = ("sigma_min(M_c) / term scale" if not large
            else "sigma_min(M_c) / term scale up to 600 states, backward error ||M_c v|| / (term scale ||v||) above")
    shifts = tuple(z for b in general for z in b.shifts)
    for a in (roots,):
        a.setflags(write=False)
    out = dict(roots=roots, spectral_roots=np.array([r.spectral for r in kept], dtype=complex),
               residuals=np.array(residuals, dtype=float), residual_kind=kind,
               multiplicities=np.array([r.multiplicity for r in kept], dtype=int),
               refined=refinement != "none", refinement=refinement, zero_root=zr, spectral_abscissa=abscissa,
               method=label, nodes=max((b.nodes for b in general), default=0), shifts=shifts,
               validation=checks, which=system.which, leader=system.leader, k=int(k), tol=float(opts["tol"]),
               methods=methods, components=len(blocks), seconds=time.perf_counter() - t0,
               shortfall="; ".join(b.shortfall for b in general if b.shortfall))
    for key in ("spectral_roots", "residuals", "multiplicities", "refined", "refinement", "methods"):
        out[key].setflags(write=False)
    return RootsResult(**out)


def _residual(sub: DelaySystem, lam: complex, v) -> float:
    """Relative residual of a root of a block (an approximate null vector is found by one
    inverse-iteration step when a large block's root came without one)."""
    if sub.size <= DENSE_SVD_LIMIT or v is not None:
        return residual(sub, lam, v)
    import scipy.sparse.linalg as spla
    m = sub.sparse(lam)
    try:
        lu = spla.splu(m.tocsc())
        x = lu.solve(np.random.default_rng(0).standard_normal(sub.size).astype(complex))
    except RuntimeError:
        return 0.0                    # exactly singular at lam
    return residual(sub, lam, x)
