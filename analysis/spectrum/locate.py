"""Every root of a small block right of a line, by recursive argument-principle counts.

For blocks whose det M(p) is cheap to evaluate this needs no discretisation at all, and it
keeps working where a collocation cannot resolve the roots (long delays on large weights put
thousands of roots next to the imaginary axis, up to |Im p| ~ the weights). The box of proven
bounds (:mod:`.contour`) holding every root right of the line is split recursively, each part
counted by the argument principle, until every part holds one root (then Newton from its centre,
or bisection of det M(x) on the real axis for a real one) or is so small that its roots form one
cluster (then the power sums of :func:`~.contour.disc_moments`). The data are real: a box on the
real axis is counted on its upper half (its roots are real or come in conjugate pairs), boxes
above it stand for their mirror images too.
"""
from __future__ import annotations

import bisect
from dataclasses import dataclass

import numpy as np

from delaycons.errors import ShippableError

from ..system import DelaySystem
from .contour import (MAX_PHASE_STEP, ArgumentCountError, BoxTooLarge, OnRootError, PhaseUnresolved, _box,
                      _evaluate_path, _refine, box_too_large, disc_moments, first_grid, first_grid_fits, log_g,
                      merged_samples, side_budget, side_samples, wrapped)
from .refine import RootRefinementError, newton_refine, system_scale

__all__ = ["LOCATE_LIMIT", "LOCATE_MAX_ROOTS", "TooManyRoots", "count_right_of", "locate_roots"]

#: Blocks up to this many states may be located without collocation.
LOCATE_LIMIT = 40
#: A region right of the line holding more roots than this is not located (move the line right).
LOCATE_MAX_ROOTS = 400
#: A region smaller than this (relative to its distance from 0, or to the block's scale near 0)
#: holds one cluster of roots.
TINY = 1e-7
#: Newton steps for the one root of a region (from the contour's estimate) before the region is
#: split instead: from near the root Newton converges in 2-5 steps, and with the sides' samples
#: kept a split costs less than the 30 steps a start far from the root could take.
SINGLE_NEWTON_STEPS = 8
#: A count that may stop once it passes a limit is taken in horizontal slabs, each starting with
#: about this many samples on its side along the line (where nearly all the samples of a long
#: box lie), at most SLABS of them: a count far above the limit then stops after a slab or two
#: (a line 2-3x too deep on strong links: 233k samples for the whole box).
SLAB_SAMPLES = 4000
SLABS = 16
#: From this many slabs on, the first is counted in quarters (two cuts more), or, for a
#: location's first count, in pieces from the real axis up, each 4x the last, the lowest starting
#: with about FIRST_PIECE samples on the line's side.
FINE_SLABS = 4
FIRST_PIECE = 128
#: Samples of a traced side kept in one block (:class:`_Piece`).
PIECE_BLOCK = 2048
#: A count that stopped early is finished (count_right_of's ``extend``) only while its side along
#: the line is on course to take at most this many first grids of the side (or the budget given,
#: where that is more): :func:`_finish_fits`. Det M evaluations against the budget alone (400k),
#: the course then judged by the samples so far scaled to the whole height: 6 blocks of strong
#: links, 6.12M -> 5.54M; 40 of the slowest blocks, -3 %; 48 blocks of complete digraphs with
#: delays up to 300 s, -9 %; 24 with delays up to 1000 s, whose first grid exceeds 400k, 280M ->
#: 178M. With 4 (the side's whole budget): +6 %, +2 %, and 150M.
FINISH_GRIDS = 2.0


class TooManyRoots(ShippableError, ArithmeticError):
    """More roots lie right of the line than a location would be worth.

    ``count`` roots were counted (all of them, or, when the count stopped at its limit, those of
    the part of the box it reached); ``estimate`` is the whole box's count, or the partial one
    scaled to the box's height (a guess that only places the next line)."""

    def __init__(self, line: float, count: int, estimate: float | None = None, complete: bool = True):
        self.line, self.count, self.complete = line, count, complete
        self.estimate = float(count if estimate is None else estimate)
        super().__init__(f"{'' if complete else 'at least '}{count} roots lie right of Re p = {line:.6g}"
                         + ("" if complete else " (the count stopped there)"))


@dataclass
class _Region:
    x1: float
    x2: float
    y1: float          # -y2 for a region symmetric about the real axis
    y2: float
    count: int
    sym: bool
    depth: int = 0

    @property
    def centre(self) -> complex:
        return complex(0.5 * (self.x1 + self.x2), 0.0 if self.sym else 0.5 * (self.y1 + self.y2))

    @property
    def size(self) -> float:
        return max(self.x2 - self.x1, self.y2 - self.y1)


class _Counter:
    """Argument-principle counts of boxes inside the first one, sharing their samples.

    Every box side lies on a horizontal or vertical line, and the boxes of a location are cut from
    one another: a child's sides are pieces of its parent's, plus the cut, which its sibling
    traces the other way. So the log g samples of each traced side are kept per line, and a side
    within a traced one reads the samples between its ends: only its ends are new, and the
    refinement (the same rules as :func:`~.contour.trace`) runs again on the new steps. The
    side along the line itself, next to the roots and the costliest, is sampled once.
    """

    def __init__(self, system: DelaySystem, line: float, zero: int, max_points: int):
        self.system, self.line, self.zero = system, float(line), int(zero)
        right, height, _ = _box(system, line)
        self.right, self.height = right, height
        self.deflate = np.zeros(zero, dtype=complex)
        self.evaluate = log_g(system, self.deflate, line - 4.0 * max(right - line, height))
        # the budget of a side (the sum of its pieces'), from the first grid of the line's side
        self.base_points = max_points
        self.first = first_grid(height, system.tau_max)
        self.max_points = side_budget(self.first, max_points)
        self.points = 0
        # ("v", x) or ("h", y) -> the sides traced on that line
        self._sides: dict[tuple[str, float], list[_Piece]] = {}

    def count(self, x1, x2, y1, y2, sym: bool) -> int:
        if sym:
            verts = [complex(x2, 0.0), complex(x2, y2), complex(x1, y2), complex(x1, 0.0)]
        else:
            verts = [complex(x2, y1), complex(x2, y2), complex(x1, y2), complex(x1, y1), complex(x2, y1)]
        total = sum(self._side(a, b) for a, b in zip(verts[:-1], verts[1:]))
        winding = total / (np.pi if sym else 2.0 * np.pi)
        if abs(winding - round(winding)) > 0.1:
            raise ArgumentCountError(f"winding number {winding:.4f} on [{x1:.6g}, {x2:.6g}] x [{y1:.6g}, "
                                     f"{y2:.6g}] is not close to an integer")
        # the zero root is divided out of g: the winding counts every other root inside
        return int(round(winding))

    def count_box(self, limit: int | None = None, ladder: bool = False) -> tuple[int, float]:
        """Roots in the whole box right of the line (the zero root divided out), and the
        fraction of its height counted: 1 unless ``limit`` stopped the count early, once more
        than ``limit`` roots were counted (a lower bound of the box's count, then).

        With a limit, a tall box is counted in horizontal slabs from the real axis up (the
        bottom one symmetric, each above it for its mirror image too), SLAB_SAMPLES first
        samples of the line's side each (the first in quarters when there are FINE_SLABS or more,
        or with ``ladder`` in pieces growing 4x from FIRST_PIECE samples: a location's first
        count, at the line the collocation gave, which mostly lies far too deep, so that a sliver
        of the box shows it; the searches' counts keep the quarters, whose stops estimate the
        whole count for the next line); the cuts are short sides across the box. Their traced
        pieces on the box's two vertical sides are then joined, so that later counts inside the
        box (a location's regions) read one side each, as after a count in one piece."""
        x1, x2, height = self.line, self.right, self.height
        slabs = 1
        if limit is not None:
            slabs = int(min(SLABS, max(1, self.first // SLAB_SAMPLES))) if np.isfinite(self.first) else 1
        if slabs == 1:
            return self.count(x1, x2, -height, height, True), 1.0
        ys = height * np.arange(slabs + 1) / slabs
        # the top slab ends at the box's height to the last bit, or a count of the whole box
        # would not find the joined side within its pieces, and sample it all again
        ys[-1] = height
        if slabs >= FINE_SLABS:
            # the first slab in pieces: far above the limit the roots next to the line crowd the
            # first slab already, and resolving them all cost most of such a count (2,414 roots
            # in the first of 16 slabs of a 10-agent complete digraph of strong links at the
            # collocation's line: 50k samples, 0.2 s, where 144 in its 16th showed it in 0.03 s)
            if ladder:
                levels = max(1, int(np.log(self.first / slabs / FIRST_PIECE) / np.log(4.0)))
                ys = np.concatenate([[0.0], ys[1] * 4.0 ** -np.arange(levels, 0, -1), ys[1:]])
            else:
                ys = np.concatenate([[0.0, 0.25 * ys[1], 0.5 * ys[1]], ys[1:]])
        total = self.count(x1, x2, -ys[1], ys[1], True)
        for j in range(1, ys.size - 1):
            if total > limit:
                return total, float(ys[j] / height)
            self._check_budget(("v", x1))
            total += 2 * self.count(x1, x2, ys[j], ys[j + 1], False)
        self._check_budget(("v", x1))
        for x in (x1, x2):
            self._join(("v", x))
        return total, 1.0

    def samples_on(self, key) -> int:
        """Samples of the pieces traced on the line ``key`` (("v", x) or ("h", y))."""
        return sum(pc.size for pc in self._sides.get(key, ()))

    def _check_budget(self, key) -> None:
        """PhaseUnresolved once the pieces traced on the line ``key`` hold more than max_points
        samples: the budget of one side holds for a side traced in slabs too (BoxTooLarge where
        the line's side would start with more first samples than the budget allows)."""
        if self.samples_on(key) > self.max_points:
            if not first_grid_fits(self.first, self.base_points):
                # the line's side in slabs, each piece's first grid within the limit but not the whole
                raise box_too_large("the line's side", self.first, self.base_points)
            raise PhaseUnresolved(f"phase not resolved with {self.max_points} points on one side of the box")

    def _join(self, key) -> None:
        """One piece for each run of traced pieces on the line ``key`` that meet end to end."""
        pieces = sorted(self._sides.get(key, ()), key=lambda pc: pc.lo)
        runs = []
        for pc in pieces:
            if runs and runs[-1][-1].hi == pc.lo:
                runs[-1].append(pc)
            else:
                runs.append([pc])
        joined = []
        for run in runs:
            if len(run) == 1:
                joined.append(run[0])
                continue
            lo, hi = run[0].lo, run[-1].hi
            piece = _Piece(key, lo, hi)
            # each piece's first sample is the previous one's last (the same point)
            kept = [pc.samples(int(i > 0)) for i, pc in enumerate(run)]
            t = np.concatenate([(pc.lo + (pc.hi - pc.lo) * s[0] - lo) / (hi - lo) for pc, s in zip(run, kept)])
            t[0], t[-1] = 0.0, 1.0
            # (rounding at a joint must not reverse two samples)
            piece.set(np.maximum.accumulate(t), np.concatenate([s[1] for s in kept]),
                      np.concatenate([s[2] for s in kept]))
            joined.append(piece)
        self._sides[key] = joined

    def root_estimate(self, x1, x2, y1, y2) -> complex:
        """(1 / 2 pi i) times the integral of p d(log g) round a box just counted (off the real axis),
        by the midpoint rule on its kept samples: the sum of the roots inside, so for a box of one
        root a start for Newton much nearer than the centre (the phase steps of at most 0.5 rad
        make it rough, not wrong: Newton decides)."""
        verts = [complex(x2, y1), complex(x2, y2), complex(x1, y2), complex(x1, y1), complex(x2, y1)]
        total = 0j
        for a, b in zip(verts[:-1], verts[1:]):
            key, c0, c1, sign = _side_key(a, b)
            piece = self._piece(key, c0, c1)
            span = piece.hi - piece.lo
            t, lg, _ = piece.samples(piece.search((c0 - piece.lo) / span, "left"),
                                     piece.search((c1 - piece.lo) / span, "right"))
            z = piece.path(t)
            if sign < 0:
                z, lg = z[::-1], lg[::-1]
            dlg = np.diff(lg.real) + 1j * wrapped(np.diff(lg.imag))
            total += np.sum(0.5 * (z[1:] + z[:-1]) * dlg)
        return complex(total / (2j * np.pi))

    def _piece(self, key, c0: float, c1: float):
        """The traced side on the line ``key`` that holds [c0, c1], or None."""
        return next((pc for pc in self._sides.get(key, ()) if pc.lo <= c0 and c1 <= pc.hi), None)

    def _side(self, a: complex, b: complex) -> float:
        """Phase change of g from a to b along an axis-parallel side."""
        key, c0, c1, sign = _side_key(a, b)
        piece = self._piece(key, c0, c1)
        if piece is not None:
            return sign * self._within(piece, c0, c1)
        piece = _Piece(key, c0, c1)
        t = side_samples(self.system, complex(piece.path(0.0)), complex(piece.path(1.0)), self.base_points)
        lg, rate = _evaluate_path(self.evaluate, piece.path, t, self.deflate)
        _, t, lg, rate = _refine(self.evaluate, piece.path, t, lg, rate, MAX_PHASE_STEP, self.max_points, self.deflate)
        self.points += t.size
        piece.set(t, lg, rate)
        self._sides.setdefault(key, []).append(piece)
        return sign * piece.total

    def _within(self, piece: "_Piece", c0: float, c1: float) -> float:
        """The phase change over [c0, c1] inside a traced piece: the accepted steps between its
        samples there, and new steps from each end to the nearest sample, refined by the tracing
        rules (which judge each step by its own two ends); the piece keeps the new samples."""
        span = piece.hi - piece.lo
        s0, s1 = (c0 - piece.lo) / span, (c1 - piece.lo) / span
        inner = piece.inner(s0, s1)
        if inner is None:
            ends = [(s0, s1)]
            total = 0.0
        else:
            ends = [(s0, inner[0]), (inner[1], s1)]
            total = inner[2]
        added = []
        for a, b in ends:
            if a == b:
                continue
            ts = np.array([a, b])
            lg, rate = piece.values(ts)
            fresh = np.isnan(rate)
            if fresh.any():
                lg[fresh], rate[fresh] = _evaluate_path(self.evaluate, piece.path, ts[fresh], self.deflate)
            steps, ts, lg, rate = _refine(self.evaluate, piece.path, ts, lg, rate, MAX_PHASE_STEP, self.max_points,
                                          self.deflate)
            total += float(np.sum(steps))
            # the refinement adds midpoints only, all within the gap between two of the piece's
            # samples: what is new is those, and the ends that were not samples already
            new = np.ones(ts.size, dtype=bool)
            new[0], new[-1] = fresh[0], fresh[1]
            added.append((ts[new], lg[new], rate[new]))
        if added:
            piece.insert(*(np.concatenate(x) for x in zip(*added)))
            self.points += sum(x[0].size for x in added)
        return total


def _side_key(a: complex, b: complex):
    """(line, low end, high end, direction) of the axis-parallel side from a to b: the line is
    ("v", x) or ("h", y), the ends its coordinates along it, the direction -1 when b's is the lower."""
    key, c0, c1 = (("v", a.real), a.imag, b.imag) if a.real == b.real else (("h", a.imag), a.real, b.real)
    return (key, c1, c0, -1.0) if c1 < c0 else (key, c0, c1, 1.0)


class _Piece:
    """log g sampled along one traced side, t in [0, 1] from lo to hi on the line ``key``
    (("v", x): x + i y for y from lo to hi; ("h", y): x + i y for x from lo to hi).

    The samples are kept in blocks of about PIECE_BLOCK, each with its phase from its own first
    sample, and the phase at each block's start: the few samples a location's count adds at a
    time are merged into their block alone (on a side of 400k samples, merging them into one
    array and summing its phase again took a third of a 26-root location)."""

    def __init__(self, key, lo: float, hi: float):
        self.key, self.lo, self.hi = key, lo, hi
        fixed = key[1]
        if key[0] == "v":
            self.path = lambda s: fixed + 1j * (lo + (hi - lo) * s)
        else:
            self.path = lambda s: (lo + (hi - lo) * s) + 1j * fixed

    def set(self, t, lg, rate) -> None:
        self._blocks = [self._block(t[c:c + PIECE_BLOCK], lg[c:c + PIECE_BLOCK], rate[c:c + PIECE_BLOCK])
                        for c in range(0, t.size, PIECE_BLOCK)]
        self._meta = [self._summary(blk) for blk in self._blocks]
        self._index()

    @staticmethod
    def _block(t, lg, rate) -> tuple:
        return t, lg, rate, np.concatenate([[0.0], np.cumsum(wrapped(np.diff(lg.imag)))])

    @staticmethod
    def _summary(blk) -> tuple:
        """(first t, size, phase from first to last sample, first and last phase of log g)."""
        return float(blk[0][0]), blk[0].size, float(blk[3][-1]), float(blk[1][0].imag), float(blk[1][-1].imag)

    def _index(self) -> None:
        """The blocks' first samples and first indices, and the phase at each block's start (the
        step into a block is the wrapped one from the last block's last sample)."""
        if len(self._meta) == 1:                # most sides: a few thousand samples
            self._first, self._start, self._offset = [self._meta[0][0]], [0, self._meta[0][1]], [0.0]
            return
        first, sizes, ends, heads, tails = (np.array(x) for x in zip(*self._meta))
        self._first = first.tolist()           # (bisect on lists: scalar searches on arrays cost 1 us)
        self._start = np.concatenate([[0], np.cumsum(sizes)]).tolist()
        self._offset = np.concatenate([[0.0], np.cumsum(ends[:-1] + wrapped(heads[1:] - tails[:-1]))]).tolist()

    @property
    def size(self) -> int:
        return self._start[-1]

    @property
    def total(self) -> float:
        """The phase change from the first sample to the last."""
        return self._offset[-1] + float(self._blocks[-1][3][-1])

    def _after(self, s: float) -> tuple[int, int]:
        """(block, index in it) of the first sample at or after s; (number of blocks, 0) past the last."""
        b = max(bisect.bisect_left(self._first, s) - 1, 0)
        j = int(np.searchsorted(self._blocks[b][0], s, "left"))
        return (b, j) if j < self._blocks[b][0].size else (b + 1, 0)

    def _before(self, s: float) -> tuple[int, int]:
        """(block, index in it) of the last sample at or before s (s >= the first sample)."""
        b = bisect.bisect_right(self._first, s) - 1
        return b, int(np.searchsorted(self._blocks[b][0], s, "right")) - 1

    def search(self, s: float, side: str) -> int:
        """np.searchsorted over all the samples' t."""
        b, j = self._after(s) if side == "left" else self._before(s)
        return self._start[b] + j + (side == "right")

    def inner(self, s0: float, s1: float):
        """(t of the first sample at or after s0, t of the last at or before s1, the phase change
        from the one to the other), or None when no sample lies in [s0, s1]."""
        (b0, j0), (b1, j1) = self._after(s0), self._before(s1)
        if (b0, j0) > (b1, j1):
            return None
        first, last = self._blocks[b0], self._blocks[b1]
        phase = (self._offset[b1] + float(last[3][j1])) - (self._offset[b0] + float(first[3][j0]))
        return float(first[0][j0]), float(last[0][j1]), phase

    def _at(self, i: int) -> tuple[int, int]:
        b = bisect.bisect_right(self._start, i) - 1
        return b, i - self._start[b]

    def samples(self, i0: int = 0, i1: int | None = None):
        """(t, log g, rate) of samples i0 to i1 - 1 (all by default)."""
        i1 = self.size if i1 is None else i1
        if i1 <= i0:
            empty = np.empty(0)
            return empty, empty.astype(complex), empty
        (b0, j0), (b1, j1) = self._at(i0), self._at(i1 - 1)
        parts = [(blk[0], blk[1], blk[2]) for blk in self._blocks[b0:b1 + 1]]
        if b0 == b1:
            return tuple(x[j0:j1 + 1] for x in parts[0])
        parts[0] = tuple(x[j0:] for x in parts[0])
        parts[-1] = tuple(x[:j1 + 1] for x in parts[-1])
        return tuple(np.concatenate(x) for x in zip(*parts))

    def values(self, ts):
        """(log g, rate) at ts: the kept sample where there is one, NaN elsewhere."""
        lg = np.full(len(ts), np.nan + 0j)
        rate = np.full(len(ts), np.nan)
        for k, s in enumerate(ts):
            b, j = self._after(s)
            if b < len(self._blocks) and self._blocks[b][0][j] == s:
                lg[k], rate[k] = self._blocks[b][1][j], self._blocks[b][2][j]
        return lg, rate

    def insert(self, t, lg, rate) -> None:
        """Add samples at ``t`` (increasing, none of them one of the piece's, all between its
        first and last; :func:`~.contour.merged_samples`), each into the block it falls in."""
        where = np.clip(np.searchsorted(np.array(self._first), t, "right") - 1, 0, None)
        # t increases, so each block's new samples are one run; from the last run back, as a
        # split block shifts the blocks after it
        runs = np.concatenate([[0], np.flatnonzero(np.diff(where)) + 1, [t.size]])
        for r0, r1 in zip(runs[-2::-1], runs[:0:-1]):
            b, mine = int(where[r0]), slice(r0, r1)
            merged = merged_samples(self._blocks[b][:3], (t[mine], lg[mine], rate[mine]))
            half = merged[0].size // 2 if merged[0].size > 2 * PIECE_BLOCK else merged[0].size
            parts = [self._block(*(x[:half] for x in merged))]
            if half < merged[0].size:
                parts.append(self._block(*(x[half:] for x in merged)))
            self._blocks[b:b + 1] = parts
            self._meta[b:b + 1] = [self._summary(blk) for blk in parts]
        self._index()


def count_right_of(system: DelaySystem, line: float, zero: int, *, max_points: int = 400_000,
                   keep: list | None = None, limit: int | None = None,
                   extend: tuple[int, float] | None = None) -> int:
    """Roots with Re p > line, the zero root's ``zero`` copies included when line < 0 (``keep``:
    a list to append the counter to, whose samples :func:`locate_roots` at the same line reuses).

    With ``limit``, more than ``limit`` roots raise TooManyRoots, and the count may stop as soon
    as it has counted that many (:meth:`_Counter.count_box`; the exception's ``complete`` says
    whether it did, its ``estimate`` guesses the whole count). With ``extend`` = (further,
    below) as well, a count that stops at ``limit`` with an estimate of at most ``below`` goes
    on from the samples it has to the limit ``further``, unless its side along the line is
    on course to take more than FINISH_GRIDS first grids (or ``max_points``, where that is more;
    :func:`_finish_fits`); a whole count up to ``further`` is returned, which may then lie
    between the two limits (should the budget run out on the way, the first stop's
    TooManyRoots is raised)."""
    c = _Counter(system, line, zero, max_points)
    extra = zero if line < 0.0 else 0
    other, reached = c.count_box(limit=None if limit is None else limit - extra)
    out = other + extra
    # (a finish on course to take more than FINISH_GRIDS first grids of the side, or the budget
    # given where that is more, most often ends above the limit further, after costing as much as
    # a whole count)
    if limit is not None and out > limit and extend is not None:
        estimate = other / reached + extra
        if reached == 1.0:
            limit = max(limit, min(out, extend[0]))        # whole already: within the extended limit?
        elif estimate <= extend[1] and _finish_fits(c, reached):
            first = TooManyRoots(line, out, estimate, complete=False)
            limit = extend[0]
            try:
                other, reached = c.count_box(limit=limit - extra)
            except (PhaseUnresolved, BoxTooLarge):
                raise first from None             # what the count up to the first limit found stands
            out = other + extra
    if limit is not None and out > limit:
        raise TooManyRoots(line, out, other / reached + extra, complete=reached == 1.0)
    if keep is not None:
        keep.append(c)
    return out


def _finish_fits(c: _Counter, reached: float) -> bool:
    """Whether a count stopped at the fraction ``reached`` of its box's height is on course to
    finish its side along the line within FINISH_GRIDS first grids of that side (or the counter's
    budget, where that is more): the samples it has, plus the rest of the side at the first
    grid's density.

    The roots next to the line crowd the bottom of the box, where the refinement adds most of
    the side's samples, so the side's samples so far scaled to its whole height overstate the
    rest. On a 10-agent complete digraph of strong links over delays of 3-300 s, that rule turned
    down a finish at 0.125 of the height (88k samples, against 0.125 x 2 x 265k), whose whole
    count was 31 of the limit 40, and the block took 1.18M det M evaluations instead of 0.46M.
    Judged by this projection, 96 blocks of complete digraphs over 3-300 s: 25.3M -> 22.6M
    evaluations, 434 counts -> 413; 64 blocks of complete and random digraphs over 3-300 s,
    -6 %; over 1-100 s and over 10-1000 s, the same within 0.1 %; the same roots throughout
    (within 6e-14)."""
    rest = (1.0 - reached) * c.first
    return c.samples_on(("v", c.line)) + rest <= max(c.base_points, FINISH_GRIDS * c.first)


def locate_roots(system: DelaySystem, line: float, zero: int, *, tol: float = 1e-12,
                 max_roots: int = LOCATE_MAX_ROOTS, max_points: int = 400_000, counted=None):
    """Every root of det M with Re p > line, with multiplicities.

    Parameters
    ----------
    system : DelaySystem
        A block small enough to sample densely (LOCATE_LIMIT states).
    line : float
    zero : int
        The zero root's order (divided out of every count; reported as exactly 0).
    tol : float
        Newton's relative step tolerance.
    max_roots : int
        Raise TooManyRoots above this count.
    counted : optional
        The counter a :func:`count_right_of` of this system at this line kept (its samples are
        reused; any other is ignored).

    Returns
    -------
    roots : (K,) complex array
        Real ones and the upper half plane's (mirror images not listed), the zero root first.
    multiplicities : (K,) int array
    refinement : (K,) str array
        "zero", "newton" or "contour" (a cluster's mean from its power sums).
    total : int
        Roots right of the line with multiplicity, both half planes.
    points : int
        det M evaluations.
    """
    if (counted is not None and counted.system is system and counted.line == line and counted.zero == zero
            and counted.base_points == max_points):
        counter = counted
    else:
        counter = _Counter(system, line, zero, max_points)
    scale = system_scale(system)
    if counter is counted:
        other = counter.count(line, counter.right, -counter.height, counter.height, True)
        reached = 1.0
    else:
        other, reached = counter.count_box(limit=max_roots, ladder=True)
    if other > max_roots:
        raise TooManyRoots(line, other, other / reached, complete=reached == 1.0)
    queue = [_Region(line, counter.right, -counter.height, counter.height, other, True)]
    found: list[tuple[complex, int, str]] = []
    total = other
    if zero and line < 0.0:
        found.append((0j, zero, "zero"))
        total += zero
    while queue:
        reg = queue.pop()
        if reg.count <= 0:
            if reg.count < 0:
                raise ArgumentCountError(f"negative root count {reg.count} in a region (contour sampling)")
            continue
        if reg.depth > 200:
            raise ArgumentCountError("root location did not converge (region depth > 200)")
        tiny = TINY * max(abs(reg.centre), 1e-3 * scale)
        if reg.size <= tiny:
            found.extend(_cluster(system, reg, tol, scale))
            continue
        if reg.count == 1:
            start = None if reg.sym else counter.root_estimate(reg.x1, reg.x2, reg.y1, reg.y2)
            root = _single(system, reg, tol, scale, zero, start)
            if root is not None:
                found.append(root)
                continue
        queue.extend(_split(counter, reg))
    roots = np.array([f[0] for f in found], dtype=complex)
    mults = np.array([f[1] for f in found], dtype=int)
    how = np.array([f[2] for f in found])
    return roots, mults, how, total, counter.points


def _split(counter: _Counter, reg: _Region) -> list[_Region]:
    """Two (or, on the real axis, a symmetric and an upper) children whose counts add up."""
    w, h = reg.x2 - reg.x1, reg.y2 - reg.y1
    for attempt in range(7):
        # off-centre a little more on each retry, so that a new edge through a root moves away
        frac = 0.5 + (0.0 if attempt == 0 else 0.07 * attempt * (-1) ** attempt)
        try:
            if reg.sym and reg.y2 > w:
                cut = reg.y2 * frac
                up = counter.count(reg.x1, reg.x2, cut, reg.y2, False)
                low = counter.count(reg.x1, reg.x2, -cut, cut, True)
                children = [_Region(reg.x1, reg.x2, -cut, cut, low, True, reg.depth + 1),
                            _Region(reg.x1, reg.x2, cut, reg.y2, up, False, reg.depth + 1)]
                if low + 2 * up != reg.count:
                    raise ArgumentCountError(f"counts {low} + 2 x {up} do not add up to {reg.count}")
            elif reg.sym or w >= h:
                cut = reg.x1 + w * frac
                a = counter.count(reg.x1, cut, reg.y1, reg.y2, reg.sym)
                b = counter.count(cut, reg.x2, reg.y1, reg.y2, reg.sym)
                children = [_Region(reg.x1, cut, reg.y1, reg.y2, a, reg.sym, reg.depth + 1),
                            _Region(cut, reg.x2, reg.y1, reg.y2, b, reg.sym, reg.depth + 1)]
                if a + b != reg.count:
                    raise ArgumentCountError(f"counts {a} + {b} do not add up to {reg.count}")
            else:
                cut = reg.y1 + h * frac
                a = counter.count(reg.x1, reg.x2, reg.y1, cut, False)
                b = counter.count(reg.x1, reg.x2, cut, reg.y2, False)
                children = [_Region(reg.x1, reg.x2, reg.y1, cut, a, False, reg.depth + 1),
                            _Region(reg.x1, reg.x2, cut, reg.y2, b, False, reg.depth + 1)]
                if a + b != reg.count:
                    raise ArgumentCountError(f"counts {a} + {b} do not add up to {reg.count}")
            return children
        except OnRootError:
            continue
    raise ArgumentCountError(f"every cut of [{reg.x1:.6g}, {reg.x2:.6g}] x [{reg.y1:.6g}, {reg.y2:.6g}] "
                             "passes through a root")


def _inside(reg: _Region, z: complex, slack: float) -> bool:
    if reg.sym:
        return reg.x1 - slack <= z.real <= reg.x2 + slack and abs(z.imag) <= reg.y2 + slack
    return (reg.x1 - slack <= z.real <= reg.x2 + slack) and (reg.y1 - slack <= z.imag <= reg.y2 + slack)


def _single(system: DelaySystem, reg: _Region, tol: float, scale: float, zero: int = 0, start=None):
    """The one root of a region besides the zero root of order ``zero`` (divided out of its
    count): on the real axis by bisection of det M(x) / x^zero then Newton; above it by Newton
    from ``start`` (the contour's estimate, moved into the region) or else from the centre.
    None when Newton does not land inside, or lands on the zero root (split further)."""
    def sign(x):
        # the zero root changes the sign of det M(x) at x = 0 when its order is odd; the count
        # left it out, so the bisection must too
        return np.linalg.slogdet(system.matrix(x).real)[0] * (np.sign(x) if zero % 2 else 1.0)

    if reg.sym:
        # an odd count in a region symmetric about the axis: the root is real
        lo, hi = reg.x1, reg.x2
        s_lo = sign(lo)
        s_hi = sign(hi)
        if s_lo * s_hi < 0:
            for _ in range(60):
                mid = 0.5 * (lo + hi)
                s_mid = sign(mid)
                if s_mid == 0:
                    lo = hi = mid
                    break
                if s_mid * s_lo < 0:
                    hi = mid
                else:
                    lo, s_lo = mid, s_mid
                if hi - lo <= 1e-6 * max(abs(mid), 1e-3 * scale):
                    break
            start = complex(0.5 * (lo + hi))
        else:
            start = reg.centre
    elif start is None or not np.isfinite(start):
        start = reg.centre
    else:
        # the estimate's rounding can put a root just inside the box just outside it
        start = complex(min(max(start.real, reg.x1), reg.x2), min(max(start.imag, reg.y1), reg.y2))
    _, _, vh = np.linalg.svd(system.matrix(start))
    try:
        lam, _, _ = newton_refine(system, start, vh[-1].conj(), tol, dense=True, floor=1e-8 * scale,
                                  max_iter=SINGLE_NEWTON_STEPS)
    except RootRefinementError:
        return None
    if reg.sym:
        lam = complex(lam.real, 0.0) if abs(lam.imag) <= 1e-9 * max(abs(lam), 1e-3 * scale) else lam
    if not _inside(reg, lam, 1e-9 * max(abs(lam), reg.size)):
        return None
    if zero and abs(lam) <= 1e-8 * scale:
        return None         # Newton went to the zero root, which the region's count excludes
    if reg.sym and lam.imag != 0.0:
        return None
    return (lam, 1, "newton")


def _cluster(system: DelaySystem, reg: _Region, tol: float, scale: float) -> list:
    """Roots of a tiny region: one multiple root at the mean of its power sums when they
    coincide; otherwise the zeros of the polynomial those power sums define."""
    radius = max(reg.size, np.finfo(float).eps * max(abs(reg.centre), scale))
    disc = disc_moments(system, reg.centre, radius)
    if disc.count == 0:
        raise ArgumentCountError(f"a region counted {reg.count} roots but its disc holds none")
    if disc.single():
        mean = disc.mean
        if reg.sym:
            mean = complex(mean.real, 0.0)
        return [(mean, int(disc.count), "contour")]
    # Newton's identities: power sums -> monic polynomial coefficients
    c = disc.count
    e = [1.0 + 0j]
    for j in range(1, c + 1):
        e.append(sum((-1) ** (i - 1) * e[j - i] * disc.power_sums[i] for i in range(1, j + 1)) / j)
    coeffs = [(-1) ** j * e[j] for j in range(c + 1)]
    zs = disc.centre + np.roots(coeffs)
    out = []
    for z in zs:
        if reg.sym and z.imag < -1e-12 * max(abs(z), 1.0):
            continue
        if not reg.sym and not _inside(reg, z, reg.size):
            continue
        out.append((complex(z.real, 0.0) if reg.sym and abs(z.imag) <= 1e-12 * max(abs(z), 1.0) else complex(z),
                    1, "contour"))
    return out
