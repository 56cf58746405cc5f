"""Argument-principle counts of the roots of det M(p): on a right half-plane cut to a box by proven
bounds, and on small circles (power sums of a cluster of roots).

The counted region right of a line x0 is the box x0 < Re p < X, |Im p| < Y: every root with
Re p > x0 lies inside it, because X exceeds the proven right bound of
:meth:`DelaySystem.right_bound` and Y the proven vertical bound of
:func:`~.structure.vertical_bound` (both from the structure of M, with no numerics). The data
are real, so det M(conj p) = conj det M(p) and the phase is followed on the upper half of the
boundary only (the lower half turns by the same amount).

The phase followed is that of g(p) = det M(p) / (p - f)^N / prod_r ((p - r) / (p - f)) over the
known roots r (with multiplicity), f a point far left of the box: no poles, the same zeros as
det M apart from the known ones, and smooth wherever the known roots lie, so the sampling only
has to resolve roots that are not known. Whether a sample lies on a root is decided on M(p)
itself (a cancelled LU pivot of M with its rows scaled to unit length), never on the deflated g.
"""
from __future__ import annotations

import warnings
import weakref
from dataclasses import dataclass
from math import comb

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from delaycons.errors import ShippableError

from ..system import DelaySystem, as_system
from .structure import delay_independent_certificate, vertical_bound
from .threads import beside, kernel_threads, single_blas_thread

__all__ = ["ArgumentCount", "ArgumentCountError", "BoxTooLarge", "CountAbove", "OnRootError", "PhaseUnresolved",
           "argument_count", "box_too_large", "disc_moments", "first_grid", "first_grid_fits", "indentation",
           "log_det", "log_g", "normalised_det", "rhp_count", "side_budget", "side_samples", "trace"]

#: Largest admissible phase step (rad) between consecutive contour points.
MAX_PHASE_STEP = 0.5
#: No step between contour samples may be longer than this times a neighbouring one
#: (:func:`_refine`). benchmarks/stress_counts.py, seeds 1 and 2 (6,000 trials, 2,000 of them
#: rows of roots beside the line): none miscounted with 8, 2 rows without the rule. On the
#: first 400 rows 32 left both misses, and 2 took a 10-agent block of strong links 2.9x its
#: samples, where 8 takes the same number.
BALANCE = 8.0
#: The box's margin above the proven height, as a fraction of its margin right of the right bound.
HEIGHT_MARGIN = 0.2
#: A contour point lies on a root when an LU pivot of M(p) (rows scaled to unit length) falls
#: below this times the largest: the pivot then carries a relative rounding error of ~ N eps /
#: this (N <= ARG_DENSE_LIMIT), which could move the phase of det M by more than ~1e-2 rad.
ON_ROOT_THRESHOLD = 1e-11
#: Up to this many states det M(p) is evaluated by batched dense LU, above by sparse LU.
ARG_DENSE_LIMIT = 400
#: Up to this many states, where the compiled kernel is built (:mod:`delaycons.native`), det M(p)
#: of a system with one term per entry is evaluated by it: every block a count takes by dense LU.
#: Per point with its companion, against numpy's batched LU (one BLAS thread), on random digraphs
#: of 3 links per agent: 30 states 4.5 us against 41, 100 states 84 us against 333, 200 states
#: 0.50 ms against 1.46, 400 states 4.3 ms against 10.4 (and 10.9 for a sparse LU); a 30-agent
#: block on delays of 1-100 s, rightmost_roots 2.6-3.6 s -> 0.4-0.7 s (runs a few minutes apart).
NATIVE_DET_LIMIT = ARG_DENSE_LIMIT
#: Largest n^3 times the points of one call of the compiled kernel: a call cannot be interrupted
#: (Ctrl-C waits for it), so large blocks take their points in pieces (400 states: 64 points,
#: some 0.3 s; 10 states: 2^27 / 1000 points).
NATIVE_CALL_WORK = 2 ** 27
#: A batch of at least this many contour points is evaluated in two halves, one of them on a
#: helper thread, where the process may use two cores (the compiled det and numpy's loops release
#: the GIL). Batches this large hold 90-95 % of the points of a 7-10 agent block of strong links;
#: a 10-agent one alone on this 2-core machine, 1.5 s -> 1.0-1.46 s. Where `delaycons analyze`
#: already runs two blocks at once the split neither gains nor loses measurably.
SPLIT_POINTS = 1024
#: Above this many states a component's count costs a sparse LU per contour point; rhp_count
#: then accepts the Gershgorin certificate when it holds (proven, no sampling).
ARG_SPARSE_LIMIT = 3000
#: A count with a ``most`` first counts the bottom of its box, this fraction of its height, when
#: the side along the line starts with PROBE_MIN_SAMPLES samples or more.
PROBE_FRACTION = 1.0 / 16.0
PROBE_MIN_SAMPLES = 2000
#: A side's first grid (4 samples per period of the longest delay) may take up to this many
#: times the budget ``max_points``; past it the side's box is too large (BoxTooLarge).
FIRST_GRID_LIMIT = 4.0
#: A side may take up to this many times its first grid's samples in all (never fewer than
#: ``max_points``; :func:`side_budget`).
GRID_BUDGET = 4.0


class ArgumentCountError(ArithmeticError):
    """A contour point lies (numerically) on a root, or the phase could not be resolved."""


@dataclass(frozen=True)
class ArgumentCount:
    """Roots of det M(p) with Re p > line (other than known ones divided out), by the argument principle.

    Attributes
    ----------
    count : int
        The number of roots (with multiplicity) with Re p > line: round(winding) plus the known
        roots inside that were divided out. For :func:`rhp_count`, the zero root is not counted.
    winding : float
        Winding number of g(p) (module docstring) along the box's boundary; an integer up to
        the phase-tracking error.
    poles : int
        Diagonal entries d_i inside the box (informational: g has no poles, its normalisation
        by (p - f)^N removes them).
    radius : float
        The largest |p - line| over the box: every counted root satisfies |p - line| < radius.
    indentation : float or None
        Radius of the quarter circles around p = 0 into the RHP (only when line = 0 and the zero
        root's multiplicity is not known, so it cannot be divided out).
    points : int
        Evaluations of det M(p) after adaptive refinement (phase steps <= ``max_step`` and
        log-modulus steps <= 2 ``max_step``).
    line : float
    max_step : float
    which, leader : the network system it belongs to (None, False for other systems).
    right, height : float
        The box: line < Re p < right, |Im p| < height.
    deflated : int
        Known roots divided out (with multiplicity; the zero root included).
    method : str
        "argument-principle", or "gershgorin" (a component too large to sample whose
        delay-independent certificate proves there is no root in Re p >= 0 other than 0), or
        "structure" (a component whose roots are exact), summed over components for
        :func:`rhp_count` ("+"-joined).
    """

    count: int
    winding: float
    poles: int
    radius: float
    indentation: float | None
    points: int
    line: float
    max_step: float
    which: str | None
    leader: bool
    right: float = float("nan")
    height: float = float("nan")
    deflated: int = 0
    method: str = "argument-principle"


def _perm_parity(perm: np.ndarray) -> int:
    n = perm.size
    graph = sp.csr_matrix((np.ones(n), (np.arange(n), perm)), shape=(n, n))
    cycles, _ = sp.csgraph.connected_components(graph, directed=True, connection="weak")
    return (n - cycles) % 2


def normalised_det(system: DelaySystem, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sign (unit complex) and log|.| of f(p) = det(I - diag(p - d)^{-1} C(p)) for each p."""
    p = np.asarray(p, dtype=complex).reshape(-1)
    sign, logabs, _ = log_det(system, p)
    shift = np.sum(np.log(p[:, None] - system.diagonal[None, :]), axis=1)
    return sign * np.exp(-1j * shift.imag), logabs - shift.real


def _conjugate_closed(values: np.ndarray) -> np.ndarray:
    """The multiset with the conjugate of every unmatched nonreal value added: the phase is
    followed on the upper half only, which needs g real on the real axis. (Dividing out a value
    that is no root is harmless to the count, see :func:`argument_count`.)"""
    if values.size == 0:
        return values
    out = list(values)
    pool = list(values.conj())
    missing = []
    for v in values:
        if v.imag == 0.0:
            continue
        # match v with a distinct conjugate copy in the multiset
        d = np.abs(np.array(pool) - v)
        i = int(np.argmin(d))
        if d[i] <= 1e-14 * max(1.0, abs(v)):
            pool.pop(i)
        else:
            missing.append(v.conjugate())
    return np.array(out + missing, dtype=complex)


def log_det(system: DelaySystem, p: np.ndarray, *, check: bool = True,
            step: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """sign (unit complex) and log|det M(p)| for each p, and whether M(p) is numerically singular.
    With ``step`` (one per p), the same at the points p followed by the points p + step (the
    compiled kernel evaluates such companions for less).

    Rows are scaled to unit length first: a positive row scaling changes |det| by a known factor
    and not its phase, and it keeps the LU (and the singularity test) independent of the rows'
    sizes (e^{-tau p} grows without bound left of the imaginary axis). M(p) counts as singular
    when the LU of the scaled matrix has cancelled to a pivot at which LU's
    rounding could hide the phase: a pivot of its LU below ON_ROOT_THRESHOLD times the largest.
    Dense batched LU up to ARG_DENSE_LIMIT states (a Hadamard-ratio screen, then the pivots of
    the suspects), one sparse LU per point above; up to NATIVE_DET_LIMIT states of a system with
    one term per entry, the compiled kernel does the same point by point where it is built
    (:func:`_native_log_det`). ``check=False`` skips the pivot test (the
    caller screens the points itself, see :func:`log_g`); ``singular`` then flags only
    non-finite values.
    """
    p = np.asarray(p, dtype=complex).reshape(-1)
    out = _kernel_log_det(system, p, check, step)
    return out[:3] if out is not None else _numpy_log_det(system, p, check, step)


def _numpy_log_det(system: DelaySystem, p: np.ndarray, check: bool, step):
    """:func:`log_det` by numpy and scipy (batched dense LU, or sparse LU above ARG_DENSE_LIMIT)."""
    n = system.size
    if step is not None:
        p = np.concatenate([p, p + np.asarray(step, dtype=complex).reshape(-1)])
    sign = np.empty(p.size, dtype=complex)
    logabs = np.empty(p.size)
    singular = np.zeros(p.size, dtype=bool)
    if n <= ARG_DENSE_LIMIT:
        chunk = max(1, int(2e6 // max(n * n, 1)))
        for s in range(0, p.size, chunk):
            pk = p[s:s + chunk]
            with np.errstate(over="ignore", invalid="ignore"):      # checked just below
                if system.places_distinct:
                    # the row lengths from p alone, and the stack built with its rows scaled
                    norms = _row_norms(system, pk)
                else:
                    mats = system.matrix_stack(pk)
                    norms = np.linalg.norm(mats, axis=2)
            if not np.all(np.isfinite(norms)):
                k = int(np.flatnonzero(~np.all(np.isfinite(norms), axis=1))[0])
                raise BoxTooLarge(f"M(p) overflows at p = {complex(p[s + k]):.6g}: the line lies too far "
                                  "left for these delays")
            norms = np.maximum(norms, np.finfo(float).tiny)
            if system.places_distinct:
                with np.errstate(over="ignore", invalid="ignore"):
                    mats = system.matrix_stack(pk, row_scale=norms)
            else:
                mats /= norms[:, :, None]
            sg, la = np.linalg.slogdet(mats)
            sign[s:s + chunk] = sg
            logabs[s:s + chunk] = la + np.sum(np.log(norms), axis=1)
            # |det| of unit rows is at most 1 (Hadamard); a small value flags a candidate, and
            # its LU pivots decide: a pivot tiny against the largest means cancellation, where
            # the rounding could hide the phase (a non-normal but regular matrix, a triangular
            # one say, has a tiny |det| and no tiny pivot: its det is accurate)
            suspects = np.flatnonzero(~np.isfinite(la) | ((la < np.log(ON_ROOT_THRESHOLD)) & check))
            for i in suspects:
                with warnings.catch_warnings():
                    # an exactly zero pivot is what this test looks for; scipy's LinAlgWarning
                    # about it would reach the user beside the OnRootError that names the point
                    warnings.simplefilter("ignore", sla.LinAlgWarning)
                    lu, _ = sla.lu_factor(mats[i], check_finite=False)
                u = np.abs(np.diag(lu))
                singular[s + i] = not (np.min(u) > ON_ROOT_THRESHOLD * np.max(u))
        return sign, logabs, singular
    idx = np.arange(n)
    rows, cols = np.concatenate([idx, system.rows]), np.concatenate([idx, system.cols])
    for b, pb in enumerate(p):
        with np.errstate(over="ignore", invalid="ignore"):          # checked just below
            vals = np.concatenate([pb - system.diagonal, -system._coupling(pb)[0]])
            m = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
            norms = np.sqrt(np.asarray(abs(m).power(2).sum(axis=1)).ravel())
        if not np.all(np.isfinite(norms)):
            raise BoxTooLarge(f"M(p) overflows at p = {complex(pb):.6g}: the line lies too far left "
                              "for these delays")
        norms = np.maximum(norms, np.finfo(float).tiny)
        m = sp.diags(1.0 / norms) @ m
        try:
            lu = spla.splu(sp.csc_matrix(m), permc_spec="MMD_AT_PLUS_A")
        except RuntimeError:                           # exactly singular
            sign[b], logabs[b], singular[b] = 1.0, -np.inf, True
            continue
        u = lu.U.diagonal()
        au = np.abs(u)
        parity = _perm_parity(lu.perm_r) ^ _perm_parity(lu.perm_c)
        phase = np.prod(u / au)
        sign[b] = -phase if parity else phase
        logabs[b] = np.sum(np.log(au)) + np.sum(np.log(norms))
        singular[b] = bool(np.min(au) <= ON_ROOT_THRESHOLD * np.max(au))
    return sign, logabs, singular


#: the compiled det kernel bound to each system it was asked for (None: not built), made once
#: per system rather than at each of a count's hundreds of log_det calls
_DET_KERNELS: "weakref.WeakKeyDictionary[DelaySystem, object]" = weakref.WeakKeyDictionary()


def _kernel_log_det(system: DelaySystem, p: np.ndarray, check: bool, step):
    """log_det's (sign, log|det M|, singular) from the compiled kernel, with the pivot test's
    verdict at every point (p, then p + step) as a fourth item: the flags ``check=True`` would
    set, which the kernel's LU gives for nothing; None where log_det takes the numpy code. The
    points go in pieces of NATIVE_CALL_WORK / n^3 (at least 64)."""
    n = system.size
    if not (n <= NATIVE_DET_LIMIT and system.places_distinct and p.size):
        return None
    kernel = _native_log_det(system)
    if kernel is None:
        return None
    piece = max(64, NATIVE_CALL_WORK // n ** 3)
    if step is not None:
        step = np.asarray(step, dtype=complex).reshape(-1)
        if step.size != p.size:
            raise ValueError(f"log_det: {step.size} steps for {p.size} points")
    if p.size <= piece:
        return kernel(p, check, step)
    parts = []
    for i in range(0, p.size, piece):
        out = kernel(p[i:i + piece], check, None if step is None else step[i:i + piece])
        if out is None:
            return None
        parts.append(out)
    if step is None:
        return tuple(np.concatenate(x) for x in zip(*parts))
    # each piece holds its points, then their companions: the points of all, then the companions
    return tuple(np.concatenate([x[:x.size // 2] for x in xs] + [x[x.size // 2:] for x in xs]) for xs in zip(*parts))


def _native_log_det(system: DelaySystem):
    """:func:`log_det` on the compiled kernel (``delaycons/csrc/logdet.c``) for a system with one
    term per entry, or None where the kernel is not built or turned off. The same numbers to
    rounding: the rows scaled to unit length, an LU with LAPACK's choice of pivots, and the pivot
    test on the points the Hadamard screen flags."""
    from delaycons import native

    if not native.enabled():
        return None
    try:
        return _DET_KERNELS[system]
    except KeyError:
        kernel = _DET_KERNELS[system] = _det_kernel(system)
        return kernel


def _det_kernel(system: DelaySystem):
    """The kernel of :func:`_native_log_det` bound to ``system``'s arrays (None where the extension
    is not built)."""
    import ctypes

    from delaycons import native

    p_double, p_int, ptr = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int64), ctypes.c_void_p
    head = (ctypes.c_int64, ctypes.c_int64, p_double, p_int, p_int, p_double, p_double, ctypes.c_int64)
    fn = native.function("dc_log_det", ctypes.c_int64, head + (ptr,) * 5)
    pairs = native.function("dc_log_det_pairs", ctypes.c_int64, head + (ptr,) * 6)
    if fn is None:
        return None
    doubles = [np.ascontiguousarray(a, dtype=float) for a in (system.diagonal, system.values, system.delays)]
    ints = [np.ascontiguousarray(a, dtype=np.int64) for a in (system.rows, system.cols)]
    diagonal, values, delays = (a.ctypes.data_as(ctypes.POINTER(ctypes.c_double)) for a in doubles)
    rows, cols = (a.ctypes.data_as(ctypes.POINTER(ctypes.c_int64)) for a in ints)
    n, e = system.size, system.num_entries
    threshold = np.log(ON_ROOT_THRESHOLD)

    def evaluate(p, check, step, _keep=(doubles, ints)):     # _keep: the arrays the pointers point into
        """:func:`_kernel_log_det`'s answer, or None when a row length overflows among companions
        (the numpy code then names the first such point in order)."""
        p = np.ascontiguousarray(p, dtype=complex)
        size = p.size if step is None else 2 * p.size
        sign = np.empty(size, dtype=complex)
        scaled, logabs, ratio = np.empty(size), np.empty(size), np.empty(size)
        outputs = (sign.ctypes.data, scaled.ctypes.data, logabs.ctypes.data, ratio.ctypes.data)
        if step is None:
            at = fn(n, e, diagonal, rows, cols, values, delays, p.size, p.ctypes.data, *outputs)
        else:
            step = np.ascontiguousarray(step, dtype=complex).reshape(-1)
            if step.size != p.size:
                raise ValueError(f"log_det: {step.size} steps for {p.size} points")
            at = pairs(n, e, diagonal, rows, cols, values, delays, p.size, p.ctypes.data, step.ctypes.data,
                       *outputs)
        if at == -2:
            raise MemoryError("the compiled det kernel could not allocate its work matrix")
        if at == -3:
            return None
        if at >= 0:
            raise BoxTooLarge(f"M(p) overflows at p = {complex(p[at]):.6g}: the line lies too far "
                              "left for these delays")
        finite = np.isfinite(scaled)
        cancelled = ~(ratio > ON_ROOT_THRESHOLD)
        tested = (~finite | (scaled < threshold)) & cancelled
        return sign, logabs, tested if check else ~finite & cancelled, tested
    return evaluate


def _row_norms(system: DelaySystem, p: np.ndarray) -> np.ndarray:
    """(K, N) Euclidean row lengths of the stack M(p_k) when every entry is one term
    (:attr:`DelaySystem.places_distinct`): |M_ii|^2 + sum_e |a_e|^2 e^{-2 tau_e Re p} over row i's
    entries, without forming the stack (a third of the time of a 94-state count)."""
    diag = np.abs(p[:, None] - system.diagonal[None, :]) ** 2
    off = (np.abs(system.values) ** 2)[None, :] * np.exp(-2.0 * np.outer(p.real, system.delays))
    sums = (system.row_sums @ off.T).T
    return np.sqrt(diag + sums)


def _box(system: DelaySystem, line: float) -> tuple[float, float, float]:
    """(right, height, margin) of the box that holds every root with Re p > line: margin right of
    the proven right bound, and a fifth of that above the proven height (the side along the line,
    next to the roots, is nearly all of a count's samples, and its length is the height)."""
    from .refine import system_scale
    b = system.right_bound()
    y = vertical_bound(system, line)
    margin = 0.25 * max(b - line, y, 1e-3 * system_scale(system))
    return b + margin, y + HEIGHT_MARGIN * margin, margin


def argument_count(system: DelaySystem, line: float, indent: float | None = None, *,
                   deflate: np.ndarray | None = None, max_step: float = MAX_PHASE_STEP,
                   max_points: int = 400_000, most: int | None = None) -> ArgumentCount:
    """Count the zeros of det M with Re p > line, on the box of proven bounds (module docstring).

    Parameters
    ----------
    system : DelaySystem
    line : float
        The count is of roots with Re p > line; a root on the line makes it fail.
    indent : float, optional
        Only with line = 0: keep p = 0 out with quarter circles of this radius into Re p > 0
        (for a zero root whose multiplicity is not known; otherwise divide it out).
    deflate : (K,) complex array, optional
        Known roots, repeated by multiplicity and closed under conjugation (the zero root
        included, as 0 repeated). Those inside the box are added back to the count, and the
        sampling need only resolve roots that are not known.
    max_step : float
        Largest phase step (rad) between consecutive samples.
    max_points : int
        Sampling budget of a side, grown with the side's first grid (:func:`side_budget`);
        exceeding it raises PhaseUnresolved (a first grid past it, BoxTooLarge).
    most : int, optional
        The count asked about (not with ``indent``): when the side along the line starts with at
        least PROBE_MIN_SAMPLES samples, the bottom of the box (|Im p| below PROBE_FRACTION of
        its height) is counted first, and CountAbove raised if its roots and the known ones in
        the box already exceed ``most``. (The rest of the box can lower the count only through
        poles of g at deflated values that are no roots; a count far above the one expected,
        where the collocation missed a cloud of roots, is known from a few per cent of the
        samples.) The count is otherwise the same: the rest of the box is traced, and the cut
        between the two, traced once, drops out; the line's side is then two sides, each with
        the sampling budget of one.

    Raises
    ------
    ArgumentCountError
        A contour point lies on a root (an LU pivot below ON_ROOT_THRESHOLD times the largest), the
        phase could not be resolved, or the winding is not an integer.
    CountAbove
        With ``most``: the bottom of the box holds more than ``most`` roots.
    """
    deflate = _conjugate_closed(np.empty(0, dtype=complex) if deflate is None
                                else np.asarray(deflate, dtype=complex).reshape(-1))
    line = float(line)
    if indent is not None and line != 0.0:
        raise ValueError("an indentation around p = 0 needs line = 0")
    right, height, margin = _box(system, line)
    common = dict(line=line, max_step=max_step, which=system.which, leader=system.leader, right=right,
                  height=height, deflated=int(deflate.size))
    if right - margin < line:
        # the proven right bound lies left of the line: no root to count, nothing to sample
        return ArgumentCount(count=0, winding=0.0, poles=0, radius=0.0, indentation=indent, points=0, **common)
    far = line - 4.0 * max(right - line, height)
    evaluate = log_g(system, deflate, far)
    known = int(np.sum((deflate.real > line) & (deflate.real < right) & (np.abs(deflate.imag) < height)))
    probe = None
    if most is not None and indent is None:
        wanted = first_grid(height, system.tau_max)          # the line's side's first samples
        if np.isfinite(wanted) and wanted >= PROBE_MIN_SAMPLES:
            probe = PROBE_FRACTION * height
    if probe is None:
        corner = complex(line, 0.0) if indent is None else complex(0.0, indent)
        vertices = [complex(right, 0.0), complex(right, height), complex(corner.real, height), corner]
        total, points, first_value, last_value = trace(evaluate, vertices, deflate, system, max_step, max_points)
    else:
        # the bottom: up the right side, across the cut, down the line's side (the mirror image
        # below the real axis turns by the same amount)
        low, cut, top = complex(right, probe), complex(line, probe), complex(right, height)
        right_low, points, first_value, _ = trace(evaluate, [complex(right, 0.0), low], deflate, system,
                                                  max_step, max_points)
        across, n_cut, _, _ = trace(evaluate, [low, cut], deflate, system, max_step, max_points)
        line_low, n_low, _, last_value = trace(evaluate, [cut, complex(line, 0.0)], deflate, system,
                                               max_step, max_points)
        bottom = (right_low + across + line_low) / np.pi
        if abs(bottom - round(bottom)) > 0.1:
            raise ArgumentCountError(f"winding number {bottom:.4f} of the box's bottom, |Im p| < {probe:.6g}, "
                                     "is not close to an integer")
        if int(round(bottom)) + known > most:
            raise CountAbove(line, int(round(bottom)) + known, probe)
        rest, n_rest, _, _ = trace(evaluate, [low, top, complex(line, height), cut], deflate, system,
                                   max_step, max_points)
        total = right_low + line_low + rest
        points += n_cut + n_low + n_rest
    if indent is not None:
        path = lambda s: indent * np.exp(0.5j * np.pi * (1.0 - s))        # noqa: E731  (i indent -> indent)
        t = np.linspace(0.0, 1.0, 65)
        lg, rate = _evaluate_path(evaluate, path, t, deflate)
        steps, t, lg, _ = _refine(evaluate, path, t, lg, rate, max_step, max_points, deflate)
        total += float(np.sum(steps))
        points += t.size
        last_value = lg[-1]
    # g is real at both real-axis ends, so the upper half turns by a multiple of pi; the lower
    # half (the mirror image) turns by the same amount
    winding = total / np.pi
    if abs(winding - round(winding)) > 0.1:
        hint = ""
        if line == 0.0 and np.any(deflate == 0):
            hint = f"; is p = 0 a root of order {int(np.sum(deflate == 0))}, as divided out?"
        raise ArgumentCountError(f"winding number {winding:.4f} is not close to an integer (phase at the "
                                 f"real-axis ends {np.angle(np.exp(1j * first_value.imag)):.3g}, "
                                 f"{np.angle(np.exp(1j * last_value.imag)):.3g}){hint}")
    inside = (system.diagonal > line) & (system.diagonal < right)
    if indent is not None:
        inside &= system.diagonal > indent
    radius = float(abs(complex(right, height) - line))
    return ArgumentCount(count=int(round(winding)) + known, winding=float(winding), poles=int(np.sum(inside)),
                         radius=radius, indentation=indent, points=points, **common)


class CountAbove(ArgumentCountError):
    """More roots than the count was asked about lie in the bottom of the box right of the line
    (``lower`` of them, the known ones in the box included, below |Im p| = ``height``)."""

    def __init__(self, line: float, lower: int, height: float):
        self.line, self.lower, self.height = float(line), int(lower), float(height)
        super().__init__(f"at least {self.lower} roots lie right of Re p = {self.line:.6g} (counted "
                         f"below |Im p| = {self.height:.6g})")


class BoxTooLarge(ArgumentCountError):
    """The box of proven bounds right of the line is too large to sample (far left of the
    imaginary axis e^{-tau p} grows without bound, and the vertical bound with it)."""


class PhaseUnresolved(ArgumentCountError):
    """The sampling budget of one side ran out before the phase of det M was resolved (the side
    passes next to more roots than it can afford to resolve: a line too far left)."""


class OnRootError(ShippableError, ArgumentCountError):
    """A contour point lies on a root of det M (the contour must move)."""

    def __init__(self, p: complex):
        self.p = complex(p)
        super().__init__(f"contour point p = {self.p:.6g} lies on a root of det M "
                         f"(an LU pivot of M(p) below {ON_ROOT_THRESHOLD:g} times the largest)")


def log_g(system: DelaySystem, deflate: np.ndarray, far: float):
    """(p, u) -> (log g(p), |d log g / ds|) with log g = log det M(p) - sum_r log(p - r)
    - (N - K) log(p - far) (module docstring) and s the arc length along the unit direction u,
    raising OnRootError where M(p) is numerically singular.

    The rate is a difference quotient over a step eps far below any sampling step: near a root
    at distance delta it is ~ 1 / max(delta, eps), so a sampling step h with h rate <= 1 cannot
    step across a turn of the phase. (One more LU per point; the exact rate tr(M^{-1} M') would
    cost N solves.)"""
    n = system.size
    from .refine import system_scale
    eps = 1e-7 * system_scale(system)

    scale = max(system_scale(system), np.finfo(float).tiny)

    def one(p, check, step=None, plain=False):
        """(log g, None, tested) at p (and at p + step after it); with ``plain``, (log g, log det M
        - N log(p - far), tested): the second undeflated. ``tested``: the pivot test's verdict at
        each of the points p, where the compiled kernel gave it with the values (else None)."""
        out = _kernel_log_det(system, p, check, step)
        sign, logabs, singular = out[:3] if out is not None else _numpy_log_det(system, p, check, step)
        tested = out[3][:p.size] if out is not None else None
        if step is not None:
            p = np.concatenate([p, p + step])
        if np.any(singular):
            raise OnRootError(p[int(np.flatnonzero(singular)[0])])
        # the modulus and the phase apart, by real logarithms and arctangents (complex
        # logarithms took 95 ns a point against 21, next to the compiled det's ~700)
        x, y = p.real, p.imag
        modulus = logabs - n * np.log(np.hypot(x - far, y))
        phase = np.angle(sign) - n * np.arctan2(y, x - far)
        lg = np.empty(p.size, dtype=complex)
        lg.real, lg.imag = modulus, phase
        undeflated = lg.copy() if plain else None
        if deflate.size:
            known_modulus, known_phase = known_factors(p, deflate, far)
            lg.real -= known_modulus
            lg.imag -= known_phase
        return lg, undeflated, tested

    def evaluate(p, u):
        if p.size < SPLIT_POINTS or kernel_threads() < 2:
            return whole(p, u)
        half = p.size // 2
        first = beside(whole, p[:half], u[:half])
        try:
            lg, rate = whole(p[half:], u[half:])
        except Exception:
            first.result()                 # a failure at one of the first half's points comes first
            raise
        lg_first, rate_first = first.result()
        return np.concatenate([lg_first, lg]), np.concatenate([rate_first, rate])

    def whole(p, u):
        h = eps * np.maximum(1.0, np.abs(p) / scale)
        both, undeflated, tested = one(p, check=n > ARG_DENSE_LIMIT, step=h * u, plain=deflate.size > 0)
        rate = quotient(both, p.size, h)
        # only a point within ~1e-6 of the scale from a zero of det M can be on a root: the
        # pivot test runs there alone. The deflated roots' zeros of det M cancel in g, so there
        # the rate of det M itself is the one to look at: its difference quotient over h, which
        # a point at a distance delta << h from a zero puts at ~ log(h / delta) / h, as g's does
        # for the zeros not deflated (the bound rate + sum 1 / |p - r| cost a pass over every
        # point and known root, as much as the det itself with 200 roots deflated)
        raw = rate if undeflated is None else quotient(undeflated, p.size, h)
        near = np.flatnonzero(raw * scale > 1e6)
        if near.size and n <= ARG_DENSE_LIMIT:
            if tested is None:
                one(p[near], check=True)
            elif tested[near].any():
                # the kernel's LU of these very points gave the test: on long delays the rates
                # of most points pass the screen (61 % of a 10-agent block's with delays up to
                # 1000 s), and evaluating them again one by one took 0.94M of its 4.0M dets and
                # a quarter of the kernel's time (scattered points share no phasors)
                raise OnRootError(p[near[int(np.argmax(tested[near]))]])
        return both[:p.size], rate
    return evaluate


def quotient(both: np.ndarray, k: int, h: np.ndarray) -> np.ndarray:
    """|log g(p + s) - log g(p)| / h for log g at k points followed by the same at p + s, |s| = h."""
    diff = (both.real[k:] - both.real[:k]) + 1j * wrapped(both.imag[k:] - both.imag[:k])
    return np.abs(diff) / h


#: Known roots whose ratios (p - r) / (p - f) :func:`known_factors` multiplies before it takes
#: one logarithm and one arctangent of the product.
FACTOR_CHUNK = 8


def known_factors(p: np.ndarray, deflate: np.ndarray, far: float) -> tuple[np.ndarray, np.ndarray]:
    """(sum_r log |q_r|, sum_r arg q_r), the second up to a multiple of 2 pi, for the ratios
    q_r = (p - r) / (p - far) over the known roots r: what g divides out (module docstring).

    The ratios are multiplied FACTOR_CHUNK at a time, and the product's logarithm and argument
    taken once (a logarithm and an arctangent per root and point took 25 ms a batch of 4,096
    points with 202 roots, a third of such a count; now 2 ms). With f this far left of the box,
    |q_r| is at most about 2 for a root beside it, so a product leaves the normal range only at
    a point some 1e-290 |p - f| from a known root, or with known roots far outside the box;
    there (a product outside [1e-290, 1e290]) the ratios' logarithms are taken one by one."""
    inverse = 1.0 / (p - far)
    modulus = np.zeros(p.size)
    phase = np.zeros(p.size)
    for start in range(0, deflate.size, FACTOR_CHUNK):
        chunk = deflate[start:start + FACTOR_CHUNK]
        with np.errstate(over="ignore", under="ignore", invalid="ignore"):   # such products are taken apart below
            product = (p - chunk[0]) * inverse
            for r in chunk[1:]:
                ratio = p - r
                ratio *= inverse
                product *= ratio
        size = np.abs(product)
        odd = np.flatnonzero(~((size > 1e-290) & (size < 1e290)))
        size[odd], product[odd] = 1.0, 1.0
        modulus += np.log(size)
        phase += np.angle(product)
        if odd.size:
            ratios = (p[odd, None] - chunk[None, :]) * inverse[odd, None]
            with np.errstate(divide="ignore"):           # a point on a known root: log 0 = -inf, as before
                modulus[odd] += np.sum(np.log(np.abs(ratios)), axis=1)
            phase[odd] += np.sum(np.angle(ratios), axis=1)
    return modulus, phase


def trace(evaluate, vertices, deflate: np.ndarray, system: DelaySystem, max_step: float, max_points: int):
    """Total phase change of g along the polyline through ``vertices``, sampled adaptively.

    Each segment starts with :func:`side_samples` points (33, plus 4 per period 2 pi / tau_max
    of the delay terms where they can turn the phase), and is bisected where a phase step
    exceeds ``max_step``, a log-modulus step 2 ``max_step``, or the step length times the
    larger rate |d log g / ds| at its ends 2 ``max_step`` (a root near the segment makes that
    rate ~ 1 / distance, so the phase cannot turn unseen between samples), or where it is more
    than BALANCE times as long as a neighbour (a row of roots along the segment can cancel that
    rate at a step's ends; see :func:`_refine`).
    Returns (total phase, points, log g at the first vertex, log g at the last).
    """
    total, points = 0.0, 0
    first_value = last_value = None
    for a, b in zip(vertices[:-1], vertices[1:]):
        t = side_samples(system, a, b, max_points)
        path = lambda s, a=a, b=b: a + (b - a) * s          # noqa: E731
        lg, rate = _evaluate_path(evaluate, path, t, deflate)
        steps, t, lg, _ = _refine(evaluate, path, t, lg, rate, max_step, side_budget(t.size, max_points), deflate)
        total += float(np.sum(steps))
        points += t.size
        first_value = lg[0] if first_value is None else first_value
        last_value = lg[-1]
    return total, points, first_value, last_value


def side_samples(system: DelaySystem, a: complex, b: complex, max_points: int) -> np.ndarray:
    """The parameters t in [0, 1] (p = a + t (b - a)) the straight side from a to b starts with:
    :func:`first_samples` for the delay terms' period where they can turn the phase of det M by
    a sampling step, 33 where they cannot.

    On a piece of the side M(p) = diag(p - d) (I - X(p)) with X = diag(p - d)^{-1} C(p), and
    ||X(p)||_inf <= eps = max_i r_i(x) / dist(d_i, piece) (x the piece's smallest real part,
    where the Gershgorin radius r_i of row i is largest). With eps < 1 every eigenvalue of
    I - X lies in the disc |z - 1| <= eps, so the phase of det(I - X) stays within
    N arcsin(eps) of 0 along the piece. When that is at most MAX_PHASE_STEP / 2 it cannot hide
    a turn between two samples, and what is left to resolve there is the phase of
    prod (p - d_i) / (p - f)^N, a rational function the refinement follows from any start. So
    far right of the roots, where e^{-tau p} has decayed, a side needs no sample per delay
    period, and a horizontal side only on its part left of where that starts.
    """
    length = abs(b - a)
    if length == 0.0 or not system.num_entries:
        return np.linspace(0.0, 1.0, first_samples(length, 0.0, max_points))
    d = system.diagonal

    def negligible(p0: complex, p1: complex) -> bool:
        # the delay terms on the segment from p0 to p1 cannot turn the phase
        with np.errstate(over="ignore"):
            r = system.gershgorin_radii(min(p0.real, p1.real))
        span = abs(p1 - p0)
        u = (p1 - p0) / span if span > 0 else 0j
        s = np.clip(((d - p0) * np.conj(u)).real, 0.0, span)
        dist = np.abs(d - (p0 + s * u))
        with np.errstate(divide="ignore", invalid="ignore"):
            eps = float(np.max(np.where(r > 0, r / dist, 0.0)))
        return eps < 1.0 and system.size * np.arcsin(eps) <= 0.5 * MAX_PHASE_STEP

    def grid(n_points: int) -> np.ndarray:
        return np.linspace(0.0, 1.0, n_points)

    if negligible(a, b):
        return grid(first_samples(length, 0.0, max_points))
    y, xl, xr = a.imag, min(a.real, b.real), max(a.real, b.real)
    if a.imag != b.imag or not negligible(complex(xr, y), complex(xr, y)):
        return grid(first_samples(length, system.tau_max, max_points))
    # a horizontal side: the delay terms only grow leftwards, so the part where they are
    # negligible is [x*, xr] for some x*, found by bisection
    ok, bad = xr, xl
    while ok - bad > 1e-3 * length:
        mid = 0.5 * (ok + bad)
        if negligible(complex(mid, y), complex(xr, y)):
            ok = mid
        else:
            bad = mid
    xs = np.concatenate([xl + (ok - xl) * grid(first_samples(ok - xl, system.tau_max, max_points)),
                         ok + (xr - ok) * grid(first_samples(xr - ok, 0.0, max_points))[1:]])
    t = (xs - a.real) / (b.real - a.real)
    t[0 if b.real > a.real else -1] = 0.0
    t[-1 if b.real > a.real else 0] = 1.0
    return np.sort(t)


def side_budget(first: float, max_points: int) -> int:
    """The samples a side may take in all, when its first grid takes ``first``: ``max_points``,
    or GRID_BUDGET times the first grid where that is more (and the first grid is within
    FIRST_GRID_LIMIT times ``max_points``; past that the box is too large to sample).

    The roots next to a line, each of which the refinement resolves with a few samples per
    halving of its distance, grow in number with tau_max times the side's height, as the first
    grid does. A fixed budget of 400k left a 10-agent complete digraph with delays up to 262 s
    (first grid 210-220k) unable to count any line with more than the zero root right of it,
    where each of the lines it needed took 450-600k samples; with delays up to 995 s the first
    grid alone reached 400k where only the zero root lay right of the line."""
    if not first_grid_fits(first, max_points):
        return int(max_points)
    return int(max(max_points, GRID_BUDGET * first))


def first_grid_fits(first: float, max_points: int) -> bool:
    """Whether a side whose first grid takes ``first`` samples can be sampled within the budget
    ``max_points`` (FIRST_GRID_LIMIT); if not, :func:`box_too_large` says so."""
    return bool(np.isfinite(first) and first <= FIRST_GRID_LIMIT * max_points)


def box_too_large(what: str, first: float, max_points: int) -> BoxTooLarge:
    """The error for a side (``what``) whose first grid does not fit the budget."""
    return BoxTooLarge(f"{what} would need about {first:.3g} first samples (at most "
                       f"{FIRST_GRID_LIMIT * max_points:.3g}): the line lies too far left for these delays")


def first_grid(length: float, tau: float) -> float:
    """The first grid of a side of this length: 4 samples per period 2 pi / tau of the delay
    terms (what its count costs at the least)."""
    return 2.0 * length * tau / np.pi


def first_samples(length: float, tau: float, max_points: int) -> int:
    """Samples a side of this length starts with: 33 plus its first grid (:func:`first_grid`);
    BoxTooLarge past FIRST_GRID_LIMIT times the budget."""
    wanted_points = first_grid(length, tau)
    if not first_grid_fits(wanted_points, max_points):
        raise box_too_large(f"a side of length {length:.3g}", wanted_points, max_points)
    return max(33, int(np.ceil(wanted_points)) + 33)


def _direction(path, t):
    """Unit tangent of the path at t, exactly +-1 or +-i along a horizontal or vertical side.

    Each part is divided by the length apart: a complex array divided by a real one is a complex
    division, whose rounding put 1 - 1e-16 into every few samples' tangent of a vertical side, and
    the companion's step h u (:func:`log_g`) then changed from sample to sample. The compiled
    kernel forms e^{-tau s} again at each new step: 216k times of 816k evaluations on the
    position block of a 10-agent complete digraph of strong links, a fifth of its time."""
    d = path(np.minimum(t + 1e-7, 1.0)) - path(np.maximum(t - 1e-7, 0.0))
    size = np.maximum(np.abs(d), np.finfo(float).tiny)
    u = np.empty(np.shape(d), dtype=complex)
    u.real, u.imag = d.real / size, d.imag / size
    return u


def _evaluate_path(evaluate, path, t, deflate):
    """(log g, rate) on the path. A known root exactly on a sample (the zero root where the line
    Re p = 0 meets the real axis) is approached along the path: g is analytic and nonzero there
    and real on the real axis, so its phase there is the multiple of pi nearest the phase a
    hundredth of a sample spacing away."""
    p = path(t)
    u = _direction(path, t)
    hit = np.zeros(t.size, dtype=bool)
    if deflate.size:
        hit = np.isin(p, deflate)
    if not hit.any():
        return evaluate(p, u)
    out = np.empty(t.size, dtype=complex)
    rate = np.empty(t.size)
    if (~hit).any():
        out[~hit], rate[~hit] = evaluate(p[~hit], u[~hit])
    for i in np.flatnonzero(hit):
        j = i - 1 if i > 0 else i + 1
        s_near = t[i] + 1e-2 * (t[j] - t[i])
        near, r = evaluate(np.array([path(s_near)]), _direction(path, np.array([s_near])))
        near = near[0]
        out[i] = complex(near.real, np.pi * np.round(near.imag / np.pi)) if p[i].imag == 0.0 else near
        rate[i] = r[0]
    return out, rate


def wrapped(phase: np.ndarray) -> np.ndarray:
    """Phase differences brought into [-pi, pi], as np.angle(np.exp(1j phase)) (bar the sign at
    +-pi), but exact where they lie there already, and without the complex exponential, which
    took a third of a refinement's time (a side of 80,000 samples, each pass over all of them)."""
    return phase - 2.0 * np.pi * np.rint(phase / (2.0 * np.pi))


def _refine(evaluate, path, t, lg, rate, max_step, max_points, deflate):
    """Bisect until consecutive samples differ by <= max_step in phase and 2 max_step in log|g|,
    step length times the rate is <= 2 max_step, and no step is more than BALANCE times as long
    as a neighbour; returns (phase steps, t, log g, rate).

    Each pass judges only the halves of the steps the last one split (a step is judged by its
    own two ends, so the others stand), and bisects those that fail, their midpoints evaluated
    in order along the path. Once none fails, the samples are merged into place, and the steps
    too long beside a neighbour are cut towards it (:func:`_unbalanced`), their pieces judged in
    turn, until none is."""
    # the steps to judge, by their ends (a, b), in order along the path
    ta, tb, la, lb, ra, rb = t[:-1], t[1:], lg[:-1], lg[1:], rate[:-1], rate[1:]
    added = []
    total = t.size
    while True:
        while ta.size:
            h = np.abs(path(tb) - path(ta))
            bad = ((np.abs(wrapped(lb.imag - la.imag)) > max_step)
                   | (np.abs(lb.real - la.real) > 2 * max_step) | (h * np.fmax(ra, rb) > 2 * max_step))
            if not bad.any():
                break
            ta, tb, la, lb, ra, rb = ta[bad], tb[bad], la[bad], lb[bad], ra[bad], rb[bad]
            if total + ta.size > max_points:
                raise PhaseUnresolved(f"phase not resolved with {max_points} points on one side of the box")
            mid = 0.5 * (ta + tb)
            lm, rm = _evaluate_path(evaluate, path, mid, deflate)
            added.append((mid, lm, rm))
            total += mid.size
            # each split step's two halves, still in order along the path
            ta, tb = np.column_stack([ta, mid]).ravel(), np.column_stack([mid, tb]).ravel()
            la, lb = np.column_stack([la, lm]).ravel(), np.column_stack([lm, lb]).ravel()
            ra, rb = np.column_stack([ra, rm]).ravel(), np.column_stack([rm, rb]).ravel()
        if added:
            new = np.concatenate([a[0] for a in added])
            order = np.argsort(new, kind="stable")
            t, lg, rate = merged_samples((t, lg, rate), (new[order], np.concatenate([a[1] for a in added])[order],
                                                         np.concatenate([a[2] for a in added])[order]))
            added = []
        # a step far longer than a neighbour: the rules judge a step by its ends, and a row of
        # roots along the path, close to it, can hide between them (the terms of d log g from
        # the roots on either side of an end cancel, and two roots turn the phase by 2 pi); the
        # samples crowding round the row's caught roots then sit beside such a step
        long, counts, fracs = _unbalanced(t)
        if not long.size:
            break
        if total + fracs.size > max_points:
            raise PhaseUnresolved(f"phase not resolved with {max_points} points on one side of the box")
        step = np.repeat(np.arange(long.size), counts)
        a, b = t[long][step], t[long + 1][step]
        mid = a + (b - a) * fracs
        lm, rm = _evaluate_path(evaluate, path, mid, deflate)
        added.append((mid, lm, rm))
        total += mid.size
        # the pieces of each cut step, for the rules to judge: its ends with the cuts between
        last = np.cumsum(counts + 1) - 1                      # where each cut step's end goes
        ts = np.empty(fracs.size + long.size)
        ls = np.empty(ts.size, dtype=complex)
        rs = np.empty(ts.size)
        inner = np.ones(ts.size, dtype=bool)
        inner[last] = False
        ts[inner], ls[inner], rs[inner] = mid, lm, rm
        ts[last], ls[last], rs[last] = t[long + 1], lg[long + 1], rate[long + 1]
        starts = last - counts                                # each cut step's first cut
        ta, la, ra = np.empty(ts.size), np.empty(ts.size, dtype=complex), np.empty(ts.size)
        ta[1:], la[1:], ra[1:] = ts[:-1], ls[:-1], rs[:-1]
        ta[starts], la[starts], ra[starts] = t[long], lg[long], rate[long]
        tb, lb, rb = ts, ls, rs
    return wrapped(np.diff(lg.imag)), t, lg, rate


def merged_samples(samples, new):
    """(t, log g, rate) with the samples ``new`` = (t', log g', rate') merged in, t' increasing and
    none of it one of t: by searchsorted and insert, in place of a sort of the whole (hundreds of
    small merges into a side of ~10^5 samples made a sort a tenth of a location's time)."""
    at = np.searchsorted(samples[0], new[0])
    return tuple(np.insert(old, at, more) for old, more in zip(samples, new))


def _unbalanced(t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The steps of the sorted samples t longer than BALANCE times a neighbour, and where to cut
    each: (steps, cuts per step, the cuts as fractions of their step, increasing within each).
    A step of length H beside a neighbour of length h is cut at H / 2, H / 4, ... towards it,
    until the piece beside it is at most BALANCE h: the pieces double away from the neighbour,
    as bisections towards it would leave them, in one cut. A step at the resolution of t, which
    bisection cannot split, is no measure."""
    none = np.empty(0, dtype=np.int64)
    h = np.diff(t)
    if h.size < 2:
        return none, none, np.empty(0)
    usable = (0.5 * (t[:-1] + t[1:]) > t[:-1]) & (h > 0)
    h = np.where(usable, h, np.inf)
    left, right = np.concatenate([[np.inf], h[:-1]]), np.concatenate([h[1:], [np.inf]])
    long = np.flatnonzero(usable & (h > BALANCE * np.minimum(left, right)))
    if not long.size:
        return none, none, np.empty(0)
    with np.errstate(divide="ignore"):
        depth = [np.clip(np.ceil(np.log2(h[long] / (BALANCE * side[long])) - 1e-9), 1, 50).astype(np.int64)
                 for side in (left, right)]
    # towards the left end 2^-depth .. 2^-1, towards the right 1 - 2^-2 .. 1 - 2^-depth
    n_left, n_right = depth[0], depth[1] - 1
    counts = n_left + n_right
    step = np.repeat(np.arange(long.size), counts)
    j = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    on_left = j < n_left[step]
    k = np.where(on_left, n_left[step] - j, j - n_left[step] + 2)
    fracs = np.where(on_left, 2.0 ** -k, 1.0 - 2.0 ** -k)
    return long, counts, fracs


def indentation(system: DelaySystem) -> float:
    """Radius of the quarter circles that keep p = 0 outside the right-half-plane count when the
    zero root's multiplicity is not known (far below the distance to any nonzero root)."""
    from .refine import system_scale
    return 1e-4 * min(system_scale(system), 1.0 / max(system.tau_max, np.finfo(float).tiny))


def rhp_count(system, *, which: str | None = None, leader: bool | None = None) -> ArgumentCount:
    """Number of roots of det M(p) with Re p >= 0 other than p = 0, by the argument principle.

    det M(p) = prod_c det M_c(p) over the strongly connected components
    (:func:`~.structure.decompose`), so the count is summed over the blocks: an exact block
    (p - d_i) has its root at d_i; every other block is counted on the box of proven bounds
    right of the imaginary axis (module docstring), with its zero root divided out when its
    multiplicity is known from the structure (p^m: the line passes through p = 0 without an
    indentation) and indented otherwise. A block too large to sample (ARG_SPARSE_LIMIT states)
    whose delay-independent Gershgorin certificate holds has none (method "gershgorin").

    Parameters
    ----------
    system : DelaySystem or Network
    which, leader : select a Network's system.

    Raises
    ------
    ArgumentCountError
        A contour point lies on a root (e.g. a root on the imaginary axis).
    """
    system = as_system(system, which, leader)
    with single_blas_thread():
        return _rhp_count(system)


def _rhp_count(system: DelaySystem) -> ArgumentCount:
    parts = []
    for comp in system.spectral_components:
        if comp.kind == "exact":
            parts.append(ArgumentCount(count=int(comp.diagonal > 0), winding=0.0, poles=int(comp.diagonal > 0),
                                       radius=0.0, indentation=None, points=0, line=0.0,
                                       max_step=MAX_PHASE_STEP, which=system.which, leader=system.leader,
                                       method="structure"))
            continue
        sub = comp.system
        if comp.kind == "lambert" and comp.zero_multiplicity is not None:
            parts.append(_lambert_rhp_count(comp, system))
            continue
        if sub.size > ARG_SPARSE_LIMIT:
            cert = delay_independent_certificate(sub)
            if cert.holds:
                parts.append(ArgumentCount(count=0, winding=0.0, poles=0, radius=0.0, indentation=None, points=0,
                                           line=0.0, max_step=MAX_PHASE_STEP, which=system.which,
                                           leader=system.leader, method="gershgorin"))
                continue
        m = comp.zero_multiplicity
        if m is None:
            parts.append(argument_count(sub, 0.0, indentation(sub)))
        else:
            parts.append(argument_count(sub, 0.0, None, deflate=np.zeros(m, dtype=complex)))
    methods = "+".join(sorted({p.method for p in parts}))
    indents = [p.indentation for p in parts if p.indentation is not None]
    return ArgumentCount(count=sum(p.count for p in parts), winding=float(sum(p.winding for p in parts)),
                         poles=sum(p.poles for p in parts), radius=max(p.radius for p in parts),
                         indentation=min(indents) if indents else None, points=sum(p.points for p in parts),
                         line=0.0, max_step=MAX_PHASE_STEP, which=system.which, leader=system.leader,
                         right=max((p.right for p in parts if np.isfinite(p.right)), default=float("nan")),
                         height=max((p.height for p in parts if np.isfinite(p.height)), default=float("nan")),
                         deflated=sum(p.deflated for p in parts), method=methods)


def _lambert_rhp_count(comp, system: DelaySystem) -> ArgumentCount:
    """A Lambert-W block's roots with Re p >= 0 besides its structural zero, from the closed form.

    The branches are enumerated until their bound lies left of the axis, so every root right of
    it is listed; each listed root is on the axis's side its real part says unless it lies within
    its error bound (:func:`~.closedform.newton_error`, for the scalar factor it solves best).
    Such a root raises :class:`ArgumentCountError`. Where the roots next to the axis
    are far closer to it than eps |d| (delays of days), a contour along the axis passes within
    rounding of them; the closed form, and this bound, still tell the side.
    """
    from .closedform import lambert_component_roots, newton_error, zero_root_index
    from .roots import MERGE_TOL
    roots, mults, _ = lambert_component_roots(comp, line=0.0, merge_tol=MERGE_TOL)
    d, tau = comp.diagonal, comp.delay
    err = np.min(newton_error(roots[:, None], np.asarray(comp.mu)[None, :], d, tau), axis=1)
    zero = np.zeros(roots.size, dtype=bool)
    if comp.zero_multiplicity:
        zero[zero_root_index(roots, mults, comp.zero_multiplicity, comp.system)] = True
    undecided = ~zero & (np.abs(roots.real) <= err)
    if np.any(undecided):
        r = roots[undecided][0]
        raise ArgumentCountError(f"{comp.system.name}: the root {r:.6g} lies within its error bound "
                                 f"{err[undecided][0]:.2g} of the imaginary axis")
    count = int(np.sum(mults[~zero & (roots.real > 0)]))
    return ArgumentCount(count=count, winding=float(count), poles=comp.system.size * int(d > 0), radius=0.0,
                         indentation=None, points=0, line=0.0, max_step=MAX_PHASE_STEP, which=system.which,
                         leader=system.leader, deflated=int(comp.zero_multiplicity), method="lambert-w")


#: Points on the circle of a cluster's contour integral (doubled until the phase is resolved).
DISC_POINTS = 64
#: Central moments |sum (z - zbar)^k| below this times m rho^k mean one root of multiplicity m.
DISC_SPREAD_TOL = 1e-10


@dataclass(frozen=True)
class _Disc:
    count: int                 # zeros of det M in |p - centre| < radius
    power_sums: np.ndarray     # (count + 1,) sum over those zeros of (z - centre)^j, j = 0..count
    centre: complex
    radius: float

    @property
    def mean(self) -> complex:
        return self.centre + self.power_sums[1] / self.count

    def single(self) -> bool:
        """All zeros coincide: the central moments sum (z - zbar)^j vanish for j = 2..count."""
        d = self.centre - self.mean
        for j in range(2, self.count + 1):
            mu = sum(comb(j, i) * self.power_sums[i] * d ** (j - i) for i in range(j + 1))
            if abs(mu) > DISC_SPREAD_TOL * self.count * self.radius ** j:
                return False
        return True


def disc_moments(system: DelaySystem, centre: complex, radius: float, *,
                  max_points: int = 4096) -> _Disc:
    """Argument principle and power sums of the zeros of det M in a small disc.

    On p = centre + rho e^{i theta}, log f(p) (f = det M / prod_i (p - d_i), poles q = d_i) is
    sum_z log(p - z) - sum_q log(p - q) + h(p) with h analytic in the disc, and
    log(p - z) = log rho + i theta - sum_j ((z - centre) / rho)^j e^{-i j theta} / j. So, after
    removing (Z - P)(log rho + i theta), the Fourier coefficient a_{-j} of the unwrapped log f
    gives sum_z (z - centre)^j = -j rho^j a_{-j} + sum_q (q - centre)^j (trapezoidal rule on
    equispaced points: exponentially accurate while the zeros and poles stay off the circle).
    These symmetric functions of a cluster are well conditioned even when its roots are not.
    """
    points = DISC_POINTS
    while True:
        theta = 2.0 * np.pi * np.arange(points) / points
        p = centre + radius * np.exp(1j * theta)
        sign, logabs, singular = log_det(system, p)
        if np.any(singular):
            raise ArgumentCountError(f"circle |p - {centre:.6g}| = {radius:.3g} passes through a root")
        # f = det M / prod (p - d_i): the poles q = d_i inside are accounted below
        shift = np.sum(np.log(p[:, None] - system.diagonal[None, :]), axis=1)
        sign, logabs = sign * np.exp(-1j * shift.imag), logabs - shift.real
        steps = np.angle(np.roll(sign, -1) / sign)
        jumps = np.abs(np.roll(logabs, -1) - logabs)
        if np.max(np.abs(steps)) <= MAX_PHASE_STEP and np.max(jumps) <= 2 * MAX_PHASE_STEP:
            break
        if 2 * points > max_points:
            raise ArgumentCountError(f"phase on |p - {centre:.6g}| = {radius:.3g} not resolved "
                                     f"with {max_points} points")
        points *= 2
    winding = float(np.sum(steps)) / (2.0 * np.pi)
    if abs(winding - round(winding)) > 0.1:
        raise ArgumentCountError(f"winding number {winding:.4f} is not close to an integer")
    q = system.diagonal[np.abs(system.diagonal - centre) < radius].astype(complex)
    turns = int(round(winding))
    count = turns + q.size
    arg = np.angle(sign[0]) + np.concatenate([[0.0], np.cumsum(steps[:-1])])
    g = logabs + 1j * arg - turns * (np.log(radius) + 1j * theta)
    j = np.arange(count + 1)
    coeff = np.mean(g[None, :] * np.exp(1j * np.outer(j, theta)), axis=1)     # a_{-j}
    sums = -j * radius ** j * coeff + np.array([np.sum((q - centre) ** i) for i in j])
    sums[0] = count
    return _Disc(count=count, power_sums=sums, centre=complex(centre), radius=float(radius))



