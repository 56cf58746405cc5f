"""Stability charts: the spectral abscissa of a protocol's closed loop over two parameters.

A chart colours each point of a grid over two of

* ``delay-scale`` -- the factor s on every delay (see :mod:`analysis.margins`),
* ``gain``        -- a factor on every weight w_ij, b_ij (and w_i0, b_i0),
* ``beta``        -- the second-order protocol's velocity gain,
* ``k``           -- the sliding gain of the paper's double-integrator controller (Remark 3),

by the spectral abscissa of the closed loop without its structural zero roots (negative:
consensus; its magnitude is the decay rate). The paper's K (the Slotine-Li gain of eq. 10 for
arms) is refused with the reason: it acts only on the nonlinear sliding subsystem, which is not a
linear delay system, and the linear part has no K in it.

Method, per line of the grid along the continuation axis (``delay-scale`` when it is one of the
two axes, else x), with the other parameter fixed:

1. The roots at s = 0 are the eigenvalues of the ODE matrix B(0) = A_0 + sum_k A_k (exact), the
   structural zeros projected out (:func:`~analysis.margins.structural_subspace`).
2. The rightmost of them are continued to every grid value by Newton's method on M(lambda) v = 0
   (bordered, batched over the roots): a tangent predictor d lambda / ds = -(u^H M_s v) /
   (u^H M_lambda v) (exact dM/ds on delay-scale lines, central differences otherwise), a step
   trusted only when it moves a root less than half-way to its nearest neighbour and Newton
   corrects it by less than half the predicted move, halving otherwise, and extra Newton starts
   beside roots whose step was troubled (two real roots meeting and leaving as a pair, a pair
   splitting on the real axis). States that only integrate another state (the positions of
   double integrators) are eliminated first: Newton works on n x n matrices with det equal to
   det M.
3. Roots born at s > 0 come in from Re p = -infinity; every one that reaches the right half-plane
   does so through an imaginary-axis crossing, and with the delay scale all of those are known
   exactly (:func:`~analysis.margins.imaginary_axis_crossings`, one sweep per line): each
   crossing root j omega joins at its crossing scale and, when no continued root passed through
   it, is also carried back to smaller scales. The number of roots in the right half-plane is
   then known at every grid value from the crossings and must equal the continued ones. Along
   another axis the line starts from the first value's roots obtained this way (delay scale 0 to
   the file's), and its last value's count is checked against that value's own crossings.
4. A few grid points (``checks``) are recomputed independently with
   :func:`~analysis.spectrum.rightmost_roots` and must agree to CHECK_TOL. A failed count is
   retried with three steps per grid interval, a failed check with that point's roots as extra
   seeds; after a third failure the line is computed point by point by rightmost_roots (with
   multiplicities; repeated, partly defective roots of symmetric graphs defeat the single-root
   steps), its unstable counts still held to the crossings' on a delay-scale line, and a
   disagreement there raises :class:`ChartValidationError`.

The stability boundary along a delay-scale line is the list of crossing scales where the number
of unstable roots changes between zero and nonzero (exact to rounding); along another axis it is
the sign change of the continued abscissa, refined by Brent's method on the crossing root.
Colours away from the boundary rest on the continuation (exact to Newton's tolerance for the
roots it follows) and on the checks; the unstable counts of delay-scale lines are exact.
"""
from __future__ import annotations

import math
import os
import time
from concurrent.futures import FIRST_EXCEPTION, Executor, wait
from dataclasses import dataclass, field
from functools import lru_cache

import numpy as np
from scipy.optimize import brentq

from delaycons.limits import MAX_MAGNITUDE, MIN_POSITIVE
from delaycons.threads import single_blas_thread

from .margins import (DelayMargin, ScaleRangeTooLarge, delay_margin, imaginary_axis_crossings, ode_matrix,
                      require_crossing_memory, scaled, structural_subspace, _complement, _diagonal_blocks)
from .network import Network, NetworkError
from .protocols import ClosedLoop, Protocol
from .system import DelaySystem

__all__ = ["AXES", "MAX_LINE_CROSSINGS", "Axis", "ChartCheck", "ChartError", "ChartValidationError",
           "ContinuationError", "StabilityChart", "stability_chart"]

#: Chart parameters and what they mean.
AXES = {
    "delay-scale": "factor s on every delay T_ij (and T_i0)",
    "gain": "factor on every weight w_ij, b_ij (and w_i0, b_i0)",
    "beta": "velocity gain beta of the second-order protocol",
    "k": "sliding gain k of the paper's double-integrator controller (Remark 3)",
}

#: Why the paper's K is not a chart axis.
K_REFUSAL = ("K (the Slotine-Li gain of eq. 10 for arms) acts only on the sliding subsystem "
             "M(q) s' + C s = -K s + Y Delta a of eq. (12), which is nonlinear and by Theorem 1's Lyapunov "
             "argument drives s -> 0 for every K > 0; the linear part whose roots a chart colours (the W and B "
             "systems of eqs. 15 and 4) contains no K, so a chart over K would be constant. For double "
             "integrators the sliding gain of Remark 3 is the axis 'k'.")

#: Most values on one axis: near the 1280 pixels across of the chart's PNG, and a 1000 x 1000 grid is
#: already the 10^6 eigenproblems that ``delaycons margin`` allows its sweep (a 3-agent grid costs
#: ~0.1 s a point on one core, so 100000 values on one axis would run for hours).
MAX_AXIS_COUNT = 1000

#: Most imaginary-axis crossings on one delay-scale line. Each crossing root is continued along
#: the line and carried back from where it crosses: about 100 crossings make a chart of two
#: lines of five values take a minute here, and long delays at high gains give thousands (a
#: 9-agent complete digraph with delays to 8.7 s, beta 15.8: 4104 up to scale 5), which ran for
#: hours. Past it the chart is refused with the scale where the limit is reached.
MAX_LINE_CROSSINGS = 200

#: Agreement required between the continued abscissa and an independent rightmost_roots.
CHECK_TOL = 1e-8
#: Newton stops when |delta lambda| <= NEWTON_TOL max(1, |lambda|).
NEWTON_TOL = 1e-12


class ChartError(ValueError):
    """An axis or parameter a chart cannot use; the message names it."""


class ContinuationError(ArithmeticError):
    """A root could not be continued between two grid values."""


class ChartValidationError(ArithmeticError):
    """The continued spectral abscissa disagrees with an independent computation."""


@dataclass(frozen=True)
class Axis:
    """One chart axis: ``count`` values of parameter ``name`` evenly from ``lo`` to ``hi``."""

    name: str
    lo: float
    hi: float
    count: int

    def __post_init__(self):
        if self.name == "K":
            raise ChartError(f"axis K is not offered: {K_REFUSAL}")
        if self.name not in AXES:
            raise ChartError(f"axis must be one of {', '.join(AXES)}, got {self.name!r}")
        for label in ("lo", "hi"):
            value = getattr(self, label)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value):
                raise ChartError(f"{self.name} axis: {label} must be a finite number, got {value!r}")
        if isinstance(self.count, bool) or not isinstance(self.count, int) or self.count < 2:
            raise ChartError(f"{self.name} axis: count must be a whole number >= 2, got {self.count!r}")
        if self.count > MAX_AXIS_COUNT:
            raise ChartError(f"{self.name} axis: count must be at most {MAX_AXIS_COUNT}, got {self.count}")
        if not self.lo < self.hi:
            raise ChartError(f"{self.name} axis: needs lo < hi, got {self.lo} and {self.hi}")
        low = 0.0 if self.name == "delay-scale" else None
        if low is not None and self.lo < low:
            raise ChartError(f"{self.name} axis: lo must be >= 0, got {self.lo}")
        if low is None and self.lo <= 0:
            raise ChartError(f"{self.name} axis: values must be > 0, got lo = {self.lo}")

    @classmethod
    def parse(cls, text: str) -> "Axis":
        """``"name:lo:hi:count"``, e.g. ``"delay-scale:0:3:61"``."""
        parts = str(text).split(":")
        if len(parts) != 4:
            raise ChartError(f"an axis is NAME:LO:HI:COUNT (e.g. delay-scale:0:3:61), got {text!r}")
        name, lo, hi, count = parts
        try:
            lo_f, hi_f = float(lo), float(hi)
        except ValueError:
            raise ChartError(f"axis {text!r}: LO and HI must be numbers") from None
        try:
            count_i = int(count)
        except ValueError:
            raise ChartError(f"axis {text!r}: COUNT must be a whole number") from None
        return cls(name=name, lo=lo_f, hi=hi_f, count=count_i)

    @property
    def values(self) -> np.ndarray:
        return np.linspace(self.lo, self.hi, self.count)

    def __str__(self) -> str:
        return f"{self.name}:{self.lo:g}:{self.hi:g}:{self.count}"


@dataclass(frozen=True)
class ChartCheck:
    """An independent check of one grid point: the continued abscissa against rightmost_roots."""

    row: int
    col: int
    continued: float
    reference: float
    method: str

    @property
    def error(self) -> float:
        return abs(self.continued - self.reference) / max(1.0, abs(self.reference))

    @property
    def passed(self) -> bool:
        return self.error <= CHECK_TOL


@dataclass(frozen=True)
class StabilityChart:
    """A stability chart (module docstring); rendering takes it as it is.

    Attributes
    ----------
    protocol : Protocol
        At the operating point's parameters.
    network_name : str
    x, y : Axis
    abscissa : (y.count, x.count) array
        Spectral abscissa (1/s) without the structural zeros; row i is y.values[i].
    unstable : (y.count, x.count) int array
        Roots in the closed right half-plane (from the crossings along a delay-scale line; from
        the continued roots otherwise).
    boundary : tuple of (x, y) pairs
        Points of the stability boundary: exact crossing scales on delay-scale lines, Brent-refined
        sign changes along other lines.
    margin_curve : (n,) array or None
        First loss of consensus s*(other parameter) along each delay-scale line (NaN where stable
        throughout, or unstable from s = 0); None without a delay-scale axis.
    operating_point : dict
        The file's parameter values (delay-scale 1, gain 1, the protocol's beta / k).
    operating_margin : DelayMargin or None
        The margin command's result at the operating point.
    delay_independent : bool
        The protocol is proven delay-independent at the operating point (margins module).
    checks : tuple of ChartCheck
    continuation_axis : str
    structural_zeros : int
    method : str
    seconds : float
        Wall time of the computation.
    reseeded : int
        Grid lines whose continued roots had to be re-seeded (count or check mismatch).
    direct : int
        Grid lines computed point by point by rightmost_roots: their delay-free roots repeat, or
        their continuation failed its checks three times (repeated, partly defective roots of
        symmetric graphs defeat the single-root steps).
    line_seconds : tuple of float
        Time each grid line took in its worker (their sum is the serial cost).
    """

    protocol: Protocol
    network_name: str
    x: Axis
    y: Axis
    abscissa: np.ndarray
    unstable: np.ndarray
    boundary: tuple[tuple[float, float], ...]
    margin_curve: np.ndarray | None
    operating_point: dict
    operating_margin: DelayMargin | None
    delay_independent: bool
    checks: tuple[ChartCheck, ...]
    continuation_axis: str
    structural_zeros: int
    method: str
    seconds: float
    reseeded: int = 0
    line_seconds: tuple = ()
    direct: int = 0

    @property
    def stable(self) -> np.ndarray:
        """(y.count, x.count) bool: consensus at the grid point."""
        return self.unstable == 0

    def grid_rows(self):
        """(x, y, abscissa, unstable roots, stable) per grid point, row-major (for CSV)."""
        xs, ys = self.x.values, self.y.values
        for i, yv in enumerate(ys):
            for j, xv in enumerate(xs):
                yield float(xv), float(yv), float(self.abscissa[i, j]), int(self.unstable[i, j]), bool(self.unstable[i, j] == 0)

    def to_dict(self) -> dict:
        """Plain data (the chart's JSON file)."""
        return {
            "kind": "delaycons-chart",
            "protocol": self.protocol.describe(),
            "network": self.network_name,
            "x": {"name": self.x.name, "lo": self.x.lo, "hi": self.x.hi, "count": self.x.count,
                  "values": self.x.values.tolist()},
            "y": {"name": self.y.name, "lo": self.y.lo, "hi": self.y.hi, "count": self.y.count,
                  "values": self.y.values.tolist()},
            "spectral_abscissa": self.abscissa.tolist(),
            "unstable_roots": self.unstable.tolist(),
            "boundary": [list(p) for p in self.boundary],
            "margin_curve": None if self.margin_curve is None else self.margin_curve.tolist(),
            "operating_point": dict(self.operating_point),
            "operating_margin": None if self.operating_margin is None else self.operating_margin.to_dict(),
            "delay_independent": self.delay_independent,
            "checks": [{"row": c.row, "col": c.col, "x": float(self.x.values[c.col]), "y": float(self.y.values[c.row]),
                        "continued": c.continued, "reference": c.reference, "relative_error": c.error,
                        "passed": c.passed, "method": c.method} for c in self.checks],
            "continuation_axis": self.continuation_axis,
            "structural_zeros": self.structural_zeros,
            "method": self.method,
            "seconds": self.seconds,
            "line_seconds": list(self.line_seconds),
            "reseeded": self.reseeded,
            "direct_lines": self.direct,
        }


# ------------------------------------------------------------------------------ parameters
def _parameter_names(protocol: Protocol) -> set[str]:
    return {"delay-scale", "gain"} | set(protocol.parameters())


def _check_axes(protocol: Protocol, x: Axis, y: Axis) -> None:
    if x.name == y.name:
        raise ChartError(f"x and y are both {x.name}; choose two different parameters")
    allowed = _parameter_names(protocol)
    for ax in (x, y):
        if ax.name not in allowed:
            raise ChartError(f"axis {ax.name} does not apply to the {protocol.kind} protocol "
                             f"(its chart parameters: {', '.join(sorted(allowed))})")


def _check_axis_ranges(network: Network, axes: tuple[Axis, ...]) -> None:
    """ChartError when an axis takes a number out of the range a scenario's numbers may take: a
    gain axis to 1e300 made weights of 1e300, which reached LAPACK as inf ("SVD did not converge"
    beside four overflow warnings). The ends of an axis are its extremes."""
    for ax in axes:
        ends = [v for v in (ax.lo, ax.hi) if v > 0]
        for value in ends:
            if ax.name in ("gain", "delay-scale"):
                try:
                    network.scaled(**{ax.name.replace("-", "_"): value})
                except NetworkError as exc:
                    raise ChartError(f"{ax.name} axis: {exc}") from None
            elif not MIN_POSITIVE <= value <= MAX_MAGNITUDE:
                raise ChartError(f"{ax.name} axis: {value:g} is out of the range a scenario's numbers may take "
                                 f"({MIN_POSITIVE:g} to {MAX_MAGNITUDE:g})")


def _loop(network: Network, protocol: Protocol, leader: bool, point: dict) -> ClosedLoop:
    own = {k: v for k, v in point.items() if k in protocol.parameters()}
    return protocol.with_parameters(**own).closed_loop(network, leader=leader, gain=point.get("gain", 1.0))


# ------------------------------------------------------------------------------ Newton machinery
class _Evaluator:
    """The characteristic matrix of one delay system for a batch of lambda, for Newton's method.

    Entries sharing a place are summed by one sparse product and written to the unique places.
    States that are pure integrators of another state (a row x_i' = x_j with nothing else, as
    the positions of double integrators) are eliminated: with S those states, j(s) their
    partners and R the rest, x_s = x_j(s) / p gives

        Q(p) = p M_RR(p) + M_RS(p) P,     P[s, j(s)] = 1,     det M(p) = p^(|S| - |R|) det Q(p),

    so Q has the same nonzero roots with |R| x |R| matrices (n x n instead of 2n x 2n for the
    second-order protocol). The bookkeeping depends only on the entries' positions and the
    integrator rows (``_STRUCTURES``). ``matrices`` returns Q, Q' (and dQ/ds on a delay-scale
    line, whose delays are ``scale`` times the line's base delays)."""

    def __init__(self, system: DelaySystem, scale: float | None = None):
        n = system.size
        self.system, self.scale = system, scale
        key = (n, system.rows.tobytes(), system.cols.tobytes(), system.diagonal.tobytes(),
               (system.values * (system.delays == 0)).tobytes())
        found = _STRUCTURES.get(key)
        if found is None:
            if len(_STRUCTURES) > 64:
                _STRUCTURES.clear()
            found = _STRUCTURES[key] = _Structure(system)
        self.st = found
        self.n = found.size

    def matrices(self, lams: np.ndarray, *, with_ds: bool = False):
        """(K, n, n) Q(lambda_k), Q'(lambda_k) and, with ``with_ds``, dQ/ds."""
        # far left exp(-tau lambda) overflows to inf (NaN beside a zero), which Newton reads as a
        # failed step (_near_null, _lstsq): the warnings are not the reader's
        with np.errstate(over="ignore", invalid="ignore"):
            return self._matrices(lams, with_ds=with_ds)

    def _matrices(self, lams: np.ndarray, *, with_ds: bool):
        st, sysm = self.st, self.system
        lams = np.asarray(lams, dtype=complex).reshape(-1)
        k, n = lams.size, st.size
        e = st.entries
        vals, taus = sysm.values[e], sysm.delays[e]
        lam = lams[:, None]
        ex = vals[None, :] * np.exp(-np.outer(lams, taus))                  # a_e exp(-tau_e lambda)
        # entries between kept states carry the factor lambda of p M_RR; entries into an
        # eliminated state's column enter through P with factor 1
        f = np.where(st.times_lambda[None, :], lam, 1.0)
        df = np.where(st.times_lambda[None, :], 1.0, 0.0)
        blocks = [ex * f, ex * (df - taus[None, :] * f)]
        if with_ds:
            if not self.scale:
                raise ValueError("dQ/ds needs the line's scale")
            blocks.append(ex * f * (taus / self.scale)[None, :] * lam)
        summed = (st.agg @ np.concatenate(blocks, axis=0).T).T                 # (len(blocks) K, P)
        d = sysm.diagonal[st.keep][None, :]
        q = np.zeros((k, n * n), dtype=complex)
        dq = np.zeros((k, n * n), dtype=complex)
        if st.reduced:
            q[:, st.diag] = lam * (lam - d)
            dq[:, st.diag] = 2.0 * lam - d
        else:
            q[:, st.diag] = lam - d
            dq[:, st.diag] = 1.0
        q[:, st.pos] -= summed[:k]
        dq[:, st.pos] -= summed[k:2 * k]
        out = [q.reshape(k, n, n), dq.reshape(k, n, n)]
        if with_ds:
            qs = np.zeros((k, n * n), dtype=complex)
            qs[:, st.pos] = summed[2 * k:]
            out.append(qs.reshape(k, n, n))
        return tuple(out)


class _Structure:
    """Where the coupling entries of a system land in its (reduced) characteristic matrix."""

    def __init__(self, system: DelaySystem):
        import scipy.sparse as sp
        keep, elim, partner = _integrators(system)
        n = keep.size
        index = np.full(system.size, -1, dtype=np.int64)
        index[keep] = np.arange(n)
        col_of = index.copy()
        col_of[elim] = partner
        # rows of eliminated states carry only their integrator entry, which P encodes
        e = np.flatnonzero(index[system.rows] >= 0)
        rows, cols = index[system.rows[e]], col_of[system.cols[e]]
        flat = rows * n + cols
        pos, inv = np.unique(flat, return_inverse=True)
        self.entries, self.keep, self.size, self.reduced = e, keep, n, bool(elim.size)
        self.times_lambda = (index[system.cols[e]] >= 0) if elim.size else np.zeros(e.size, dtype=bool)
        self.pos = pos
        self.agg = sp.csr_matrix((np.ones(flat.size), (inv.reshape(-1), np.arange(flat.size))),
                                 shape=(pos.size, max(flat.size, 1)))
        self.diag = np.arange(n) * (n + 1)


def _integrators(system: DelaySystem):
    """(kept states, eliminated states, their partners as positions among the kept ones): the
    states whose only equation is x_s' = x_j (undelayed diagonal 0, one undelayed entry 1 at j,
    j itself not eliminated)."""
    n = system.size
    per_row = np.bincount(system.rows, minlength=n)
    undelayed = system.delays == 0
    cand = {}
    for e in np.flatnonzero(undelayed & (system.values == 1.0)):
        r = int(system.rows[e])
        if per_row[r] == 1 and system.diagonal[r] == 0 and system.cols[e] != r:
            cand[r] = int(system.cols[e])
    elim = sorted(r for r, j in cand.items() if j not in cand)
    keep = np.array([i for i in range(n) if i not in set(elim)], dtype=np.int64)
    index = {int(i): k for k, i in enumerate(keep)}
    partner = np.array([index[cand[r]] for r in elim], dtype=np.int64)
    return keep, np.asarray(elim, dtype=np.int64), partner


_STRUCTURES: dict = {}


class _Line:
    """The closed loop along one grid line: its systems, evaluators and root tangents.

    A delay-scale line scales the delays of one base system (dM/ds is exact:
    sum_e tau_e lambda a_e exp(-s tau_e lambda) E_e); any other line rebuilds the system per value
    (``system_at``) and differentiates M by central differences."""

    def __init__(self, *, base: DelaySystem | None = None, system_at=None):
        self.base, self._system_at = base, system_at
        self._systems: dict = {}
        self._evaluators: dict = {}

    def system(self, t: float) -> DelaySystem:
        t = float(t)
        if t not in self._systems:
            self._systems[t] = scaled(self.base, t) if self.base is not None else self._system_at(t)
        return self._systems[t]

    def evaluator(self, t: float) -> _Evaluator:
        t = float(t)
        if t not in self._evaluators:
            if len(self._evaluators) > 256:
                self._evaluators.clear()
            self._evaluators[t] = _Evaluator(self.system(t), scale=t if self.base is not None else None)
        return self._evaluators[t]

    def tangent(self, t: float, lams: np.ndarray) -> np.ndarray:
        """d lambda / dt = -(u^H M_t v) / (u^H M_lambda v) at roots ``lams``, with v, u from one
        inverse-iteration step on M and M^H."""
        lams = np.asarray(lams, dtype=complex)
        if lams.size == 0:
            return lams
        if self.base is not None and t > 0:
            m, md, mt = self.evaluator(t).matrices(lams, with_ds=True)
        else:
            m, md = self.evaluator(t).matrices(lams)
            h = 1e-6 * max(1.0, abs(t))
            lo = max(t - h, 0.0) if self.base is not None else t - h
            m_hi, _ = _Evaluator(self.system(t + h)).matrices(lams)
            m_lo, _ = _Evaluator(self.system(lo)).matrices(lams)
            mt = (m_hi - m_lo) / (t + h - lo)
        v = _near_null(m)
        u = _near_null(np.conj(np.swapaxes(m, 1, 2)))
        with np.errstate(all="ignore"):
            out = -np.einsum("ki,kij,kj->k", u.conj(), mt, v) / np.einsum("ki,kij,kj->k", u.conj(), md, v)
        return np.where(np.isfinite(out), out, 0.0)


def _newton(ev: _Evaluator, lams: np.ndarray, max_iter: int = 12):
    """Bordered Newton on [M(l) v; c^H v - 1] = 0 for a batch of starting points, v started by one
    inverse-iteration step. Returns (roots, converged (K,) bool)."""
    lams = np.array(lams, dtype=complex).reshape(-1)
    k, n = lams.size, ev.n
    if k == 0:
        return lams, np.zeros(0, dtype=bool)
    m, _ = ev.matrices(lams)
    vecs = _near_null(m)
    c = vecs.conj()
    done = np.zeros(k, dtype=bool)
    alive = np.ones(k, dtype=bool)
    last = np.full(k, np.inf)
    active = np.arange(k)
    for _ in range(max_iter):
        lam_a, v_a, c_a = lams[active], vecs[active], c[active]
        m, md = ev.matrices(lam_a)
        jac = np.zeros((active.size, n + 1, n + 1), dtype=complex)
        jac[:, :n, :n] = m
        jac[:, :n, n] = np.einsum("kij,kj->ki", md, v_a)
        jac[:, n, :n] = c_a
        rhs = -np.concatenate([np.einsum("kij,kj->ki", m, v_a), (np.einsum("ki,ki->k", c_a, v_a) - 1.0)[:, None]],
                              axis=1)
        with np.errstate(all="ignore"):
            try:
                delta = np.linalg.solve(jac, rhs[..., None])[..., 0]
            except np.linalg.LinAlgError:
                delta = np.stack([_lstsq(j, r) for j, r in zip(jac, rhs)])
        finite = np.all(np.isfinite(delta), axis=1)
        delta[~finite] = 0.0
        vecs[active] = v_a + delta[:, :n]
        lams[active] = lam_a + delta[:, n]
        rel = np.abs(delta[:, n]) / np.maximum(1.0, np.abs(lams[active]))
        # quadratic convergence: once a step is below sqrt(tol) and a tenth of the one before,
        # the error after it is of the order of its square
        conv = finite & ((rel <= NEWTON_TOL) | ((rel <= math.sqrt(NEWTON_TOL)) & (rel <= 0.1 * last[active])))
        last[active] = rel
        done[active[conv]] = True
        alive[active[~finite]] = False
        active = active[~conv & finite]
        if active.size == 0:
            break
    return lams, done & alive


def _near_null(m: np.ndarray) -> np.ndarray:
    """(K, n) unit vectors near the null space of each M_k: one inverse-iteration step
    M_k^{-1} g from a fixed generic g (the all-ones vector is the consensus direction, and
    M^{-1} 1 would lead Newton to the structural zero root); an exactly singular M_k (a root to
    working precision) gets its right singular vector instead."""
    k, n = m.shape[:2]
    g = _generic_vector(n)
    with np.errstate(all="ignore"):
        try:
            vecs = np.linalg.solve(m, np.broadcast_to(g[:, None], (k, n, 1)))[..., 0]
        except np.linalg.LinAlgError:
            vecs = np.empty((k, n), dtype=complex)
            for i, mi in enumerate(m):
                if not np.all(np.isfinite(mi)):
                    # M(lambda) overflowed (a root predicted far left, exp(-tau lambda) = inf):
                    # no null vector; Newton from there fails and the step is refused or halved
                    vecs[i] = np.nan
                    continue
                try:
                    vecs[i] = np.linalg.solve(mi, g)
                except np.linalg.LinAlgError:
                    vecs[i] = np.linalg.svd(mi)[2][-1].conj()
    norms = np.linalg.norm(vecs, axis=1, keepdims=True)
    good = np.isfinite(norms) & (norms > 0)
    return np.where(good, vecs / np.where(good, norms, 1.0), g / np.linalg.norm(g))


@lru_cache(maxsize=16)
def _generic_vector(n: int) -> np.ndarray:
    """A fixed vector with no structure (reproducible: a seeded generator of its own)."""
    rng = np.random.default_rng(20240607)
    out = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    out.setflags(write=False)
    return out


def _lstsq(j, r):
    if not (np.all(np.isfinite(j)) and np.all(np.isfinite(r))):
        return np.full(r.shape, np.nan, dtype=complex)     # overflowed: a failed step, not an error
    sol, *_ = np.linalg.lstsq(j, r, rcond=None)
    return sol


def _distinct(roots: np.ndarray) -> np.ndarray:
    """Roots without repeats (relative 1e-8), closed under conjugation (the systems are real),
    real parts descending."""
    roots = np.asarray(roots, dtype=complex).reshape(-1)
    roots = roots[np.isfinite(roots)]
    roots = np.where(np.abs(roots.imag) <= 1e-10 * np.maximum(1.0, np.abs(roots)), roots.real + 0j, roots)
    roots = np.concatenate([roots, roots.conj()])
    roots = roots[np.lexsort((-roots.imag, -roots.real))]
    if roots.size < 2:
        return roots
    close = np.abs(roots[:, None] - roots[None, :]) <= 1e-8 * np.maximum(1.0, np.abs(roots))[:, None]
    # keep a root unless an earlier (kept or not: the relation is local) root is within tolerance
    dup = np.any(np.triu(close, 1).T, axis=1)
    return roots[~dup]


def _rightmost(roots: np.ndarray, k: int) -> np.ndarray:
    """The k rightmost of distinct roots (sorted), a conjugate pair not split."""
    if roots.size <= k:
        return roots
    out = roots[:k]
    if out[-1].imag != 0 and roots[k].imag != 0 and abs(roots[k] - out[-1].conj()) <= 1e-8 * max(1.0, abs(roots[k])):
        out = roots[:k + 1]
    return out


def _polish(ev: _Evaluator, candidates: np.ndarray, zeros: int) -> np.ndarray:
    """Newton from every candidate; the distinct roots reached (structural zeros excluded)."""
    cand = _distinct(candidates)
    cand = cand[cand.imag >= 0]                    # the conjugates follow by symmetry
    roots, ok = _newton(ev, cand)
    roots = roots[ok]
    if zeros:
        roots = roots[np.abs(roots) > 1e-7]
    return _distinct(roots)


def _perturbations(roots: np.ndarray, spacing: np.ndarray, moved: np.ndarray) -> np.ndarray:
    """Extra starting points beside roots whose step was troubled (two real roots about to meet
    and leave as a pair, a pair about to land and split, two paths passing close): Newton from a
    real point stays real, and from a pair's place both halves of a split land on one root.
    Around the old place and, where the step got there, the new one, at 0.3 of the distance to
    the neighbour."""
    out = []
    for r, d, m in zip(roots, spacing, moved):
        h = 0.3 * d
        for c in (r, m) if np.isfinite(m) else (r,):
            out.extend([c - h, c + h, c + 1j * h])
    return np.asarray(out, dtype=complex)


def _spacing(roots: np.ndarray, r: complex) -> float:
    """Distance from r to the nearest other root of ``roots`` (or |r| + 1 when alone)."""
    d = np.abs(roots - r)
    d = d[d > 1e-12 * max(1.0, abs(r))]
    return float(d.min()) if d.size else abs(r) + 1.0


def _follow(line: _Line, visit: np.ndarray, start: np.ndarray, keep_at, zeros: int,
            seeds: tuple = ()) -> tuple[dict, list]:
    """The rightmost roots (``keep_at(t)`` of them) at every visited value, continued in the order
    of ``visit`` (ascending) from the roots ``start`` at visit[0].

    Each root (one of a conjugate pair) is stepped by :func:`_step` (tangent predictor, Newton
    corrector, halving where a step is not trusted); Newton also starts beside roots whose step
    was troubled (:func:`_perturbations`). A seed (t_s, p), a root known at t_s,
    joins at the first visited value t >= t_s, carried there from t_s.

    Returns the roots by value and the seeds no continued root had reached (roots born after
    visit[0], to be carried back)."""
    cur = _rightmost(_distinct(start), keep_at(float(visit[0])))
    out = {float(visit[0]): cur}
    pending = sorted(((float(t), complex(p)) for t, p in seeds if p.imag >= 0), key=lambda tp: tp[0])
    novel = []
    for t0, t1 in zip(visit[:-1], visit[1:]):
        t0, t1 = float(t0), float(t1)
        reps = cur[cur.imag >= 0]
        spacing = np.array([_spacing(cur, r) for r in reps])
        top = float(cur.real.max()) if cur.size else 0.0
        # roots this far left of the rightmost one (and left of -0.5) do not colour the chart
        edge = min(top - (1.0 + 0.5 * abs(top)), -0.5)
        moved, troubled = _step(line, reps, t0, t1, spacing, edge)
        continued = _distinct(moved[np.isfinite(moved)])
        parts = [continued]
        # beside near-real roots whose step was troubled (meetings on the real axis) and beside
        # roots that could not be carried at all
        beside = (troubled & (np.abs(reps.imag) <= spacing)) | ~np.isfinite(moved)
        pert = _perturbations(reps[beside], spacing[beside], moved[beside])
        if pert.size:
            parts.append(_polish(line.evaluator(t1), pert, zeros))
        while pending and pending[0][0] <= t1:
            t_s, p = pending.pop(0)
            if t_s < t0:
                continue
            if t_s != t1:
                q, _ = _step(line, np.array([p]), t_s, t1, np.array([_spacing(continued, p)]), -np.inf)
                q = complex(q[0])
            else:
                q = p
            if not np.isfinite(q):
                continue
            if not np.any(np.abs(continued - q) <= 1e-6 * max(1.0, abs(q))):
                novel.append((t_s, p))
                parts.append(np.array([q]))
        roots = _distinct(np.concatenate(parts))
        if zeros and roots.size:
            roots = roots[np.abs(roots) > 1e-7]
        cur = _rightmost(roots, keep_at(t1))
        out[t1] = cur
    return out, novel


def _carry_back(line: _Line, visit: np.ndarray, novel: list, roots: dict, keep_at) -> None:
    """Roots born after the start of the line (seeds (t_s, p) that no continued root reached)
    carried to smaller values together, and merged into ``roots`` while each is not already there
    and is among the ``keep_at`` rightmost (it came from Re = -infinity)."""
    pending = sorted(novel, key=lambda sp: -sp[0])
    cur = np.zeros(0, dtype=complex)
    t_prev = None
    for t in (float(v) for v in visit[::-1]):
        at = roots[t]
        parts = []
        if cur.size:
            sp = np.array([_spacing(at, r) for r in cur])
            moved, _ = _step(line, cur, t_prev, t, sp, -np.inf)
            parts.append(moved[np.isfinite(moved)])
        while pending and pending[0][0] > t:
            t_s, p = pending.pop(0)
            q, _ = _step(line, np.array([p]), t_s, t, np.array([_spacing(at, p)]), -np.inf)
            parts.append(q[np.isfinite(q)])
        cur = np.concatenate(parts) if parts else np.zeros(0, dtype=complex)
        t_prev = t
        if cur.size == 0:
            if not pending:
                return
            continue
        # already followed there, or no longer among the rightmost: stop carrying it
        fresh = np.array([not np.any(np.abs(at - r) <= 1e-6 * max(1.0, abs(r))) for r in cur])
        cur = cur[fresh]
        if cur.size == 0:
            continue
        merged = _rightmost(_distinct(np.concatenate([at, cur])), keep_at(t))
        inside = np.array([np.any(np.abs(merged - r) <= 1e-8 * max(1.0, abs(r))) for r in cur])
        cur = cur[inside]
        roots[t] = merged


#: Halvings of one step before a root is given up.
MAX_HALVINGS = 6


def _step(line: _Line, reps: np.ndarray, t0: float, t1: float, spacing: np.ndarray, edge: float,
          depth: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Roots ``reps`` at t0 carried to t1: tangent prediction, Newton correction, accepted when the
    prediction moves a root less than half-way to its nearest neighbour (``spacing``), Newton
    corrects it by less than a quarter of that and by less than half the predicted move, and no
    two roots land on one place; the rest are carried by two half steps. Roots left of ``edge`` that resist are dropped (NaN): they do not
    colour the chart.

    Returns the roots at t1 and a mask of the roots whose first step was not accepted
    (``troubled``: beside them the caller also starts Newton from perturbed places)."""
    if reps.size == 0:
        return reps, np.zeros(0, dtype=bool)
    pred = reps + (t1 - t0) * line.tangent(t0, reps)
    moved, ok = _newton(line.evaluator(t1), pred)
    # Newton must correct the prediction by less than a quarter of the distance to the nearest
    # other root and by less than half the predicted move (the tangent is first-order accurate:
    # a larger correction means the step is too long for it, or Newton went to another root)
    step = np.abs(pred - reps)
    correction = np.abs(moved - pred)
    accept = ok & (correction <= 0.25 * spacing) & (step <= 0.5 * spacing) & \
        (correction <= 0.5 * step + 1e-9 * np.maximum(1.0, np.abs(reps)))
    same = np.abs(moved[:, None] - moved[None, :]) <= 1e-8 * np.maximum(1.0, np.abs(moved))[:, None]
    np.fill_diagonal(same, False)
    was = np.abs(reps[:, None] - reps[None, :]) <= 1e-8 * np.maximum(1.0, np.abs(reps))[:, None]
    accept &= ~np.any(same & ~was, axis=1)
    troubled = ~accept
    far = ~accept & (reps.real < edge)
    moved[far] = np.nan
    rej = np.flatnonzero(~accept & ~far)
    if rej.size == 0:
        return moved, troubled
    if depth >= MAX_HALVINGS:
        # near another root (a double root where two real roots become a pair or a pair splits,
        # or two paths passing close) the tangent is ill-conditioned and the ratio test cannot
        # pass: Newton's root is kept if it stayed within the spacing and no other root of this
        # batch went there; else the root is dropped and found again from the perturbed starts
        # beside it (a loss that matters shows in the unstable count or the independent checks)
        sub = rej[ok[rej] & (np.abs(moved[rej] - reps[rej]) <= spacing[rej])]
        lone = ~np.any(same[np.ix_(sub, sub)], axis=1) if sub.size else np.zeros(0, dtype=bool)
        bad = np.setdiff1d(rej, sub[lone])
        moved[bad] = np.nan
        return moved, troubled
    mid = 0.5 * (t0 + t1)
    half, _ = _step(line, reps[rej], t0, mid, spacing[rej], edge, depth + 1)
    alive = np.isfinite(half)
    full = np.full(rej.size, np.nan, dtype=complex)
    full[alive], _ = _step(line, half[alive], mid, t1, spacing[rej][alive], edge, depth + 1)
    moved[rej] = full
    return moved, troubled


def _follow_one(line: _Line, lam: complex, t0: float, t1: float, *, spacing: float | None = None,
                max_halvings: int = 10) -> complex:
    """One root from t0 to t1 (either direction): tangent predictor, Newton corrector, and the
    step halved while Newton fails or corrects by more than a quarter of ``spacing`` (default:
    a tenth of the predicted move plus 1e-6 |lambda|)."""
    steps = 2
    for _ in range(max_halvings):
        ts = np.linspace(t0, t1, steps + 1)
        cur, ok_all = complex(lam), True
        for a, b in zip(ts[:-1], ts[1:]):
            pred = cur + (b - a) * complex(line.tangent(float(a), np.array([cur]))[0])
            root, ok = _newton(line.evaluator(float(b)), np.array([pred]))
            limit = 0.25 * spacing if spacing is not None else 0.1 * abs(pred - cur)
            limit = max(limit, 1e-6 * max(1.0, abs(pred)))
            too_far = spacing is not None and abs(pred - cur) > 0.5 * spacing
            if not ok[0] or abs(root[0] - pred) > limit or too_far:
                ok_all = False
                break
            cur = complex(root[0])
        if ok_all:
            return cur
        steps *= 2
    raise ContinuationError(f"root {lam:.6g} could not be continued from {t0:.6g} to {t1:.6g}")



def _multiplicity(system: DelaySystem, lam: complex) -> int:
    """Geometric multiplicity of a root (the semisimple repeats of symmetric graphs): singular
    values of M(lambda) below 1e-8 of the size of its terms."""
    sv = np.linalg.svd(system.matrix(lam), compute_uv=False)
    rows = np.bincount(system.rows, weights=np.abs(system.values) * np.exp(-lam.real * system.delays),
                       minlength=system.size)
    scale = abs(lam) + float(np.max(np.abs(system.diagonal) + rows))
    return max(1, int(np.sum(sv <= 1e-8 * scale)))


# ------------------------------------------------------------------------------ one grid line
@dataclass(frozen=True)
class _LineTask:
    """Plain data for one grid line (picklable, for an Executor)."""

    network: Network
    protocol: Protocol
    leader: bool
    fixed: dict                      # the other parameters of this line (name -> value)
    axis: str                        # continuation parameter
    values: tuple                    # its grid values
    check_cols: tuple = ()           # columns (indices into values) to check independently


@dataclass(frozen=True)
class _LineResult:
    abscissa: np.ndarray
    unstable: np.ndarray
    boundary: tuple                  # parameter values on the boundary
    margin: float
    checks: tuple                    # (col, continued, reference, method)
    reseeded: bool
    seconds: float = field(default=0.0)
    direct: str = ""                 # why the line was computed point by point ("" when continued)


class _CheckFailed(Exception):
    """A count or an independent check disagreed at ``t``; ``reference()`` gives roots there
    (from rightmost_roots) to seed another pass."""

    def __init__(self, t: float, reference, message: str, *, count: bool):
        self.t, self.reference, self.count = t, reference, count
        super().__init__(message)


#: Roots kept at every grid value beyond the unstable ones (and at most the delay-free system's
#: count, up to KEEP_ODE, where nothing is unstable).
KEEP_MIN = 16
KEEP_ODE = 64


def _line(task: _LineTask) -> _LineResult:
    """One grid line, with up to two more passes when a check fails: a count that disagrees with
    the crossings (a root lost between grid values) is retried with three steps per grid
    interval, an abscissa that disagrees with rightmost_roots with that point's roots as seeds;
    the last pass has both. A line whose delay-free roots repeat (symmetric graphs: the paper's
    has a triple and a double pair) goes point by point at once, which is where those passes end."""
    t_start = time.perf_counter()
    repeated = _repeated_ode_roots(task)
    if repeated:
        return _line_direct(task, t_start=t_start, why=repeated)
    seeds: dict = {}
    density = 1
    for attempt in range(3):
        try:
            return _line_once(task, density=density, seeds=seeds, t_start=t_start, reseeded=attempt > 0)
        except _CheckFailed as failed:
            if attempt == 2:
                return _line_direct(task, t_start=t_start, why=str(failed))
            if failed.count and attempt == 0:
                density = 3
            else:
                density = 3 if attempt == 1 else density
                seeds.setdefault(failed.t, []).extend(complex(r) for r in failed.reference())
    raise AssertionError("unreachable")


@dataclass
class _DelayRoots:
    """The roots of one system along the delay scale, from the delay-free ODE, with the exact
    crossings: the roots at every value, the unstable count as a function of the scale, and the
    crossing search."""

    roots: dict
    counts: tuple
    breaks: np.ndarray
    search: object

    def count_at(self, s: float) -> int:
        return int(self.counts[int(np.searchsorted(self.breaks, s, side="right"))])


def _line_crossings(system: DelaySystem, max_scale: float, zeros: int, label: str):
    """The exact crossings of a line up to delay scale ``max_scale`` (:func:`imaginary_axis_crossings`);
    ScaleRangeTooLarge past MAX_LINE_CROSSINGS, naming the scale where the limit is reached."""
    search = imaginary_axis_crossings(system, max_scale=max_scale * (1 + 1e-12), zero_multiplicity=zeros)
    n = len(search.crossings)
    if n > MAX_LINE_CROSSINGS:
        reach = float(search.crossings[MAX_LINE_CROSSINGS].scale)
        raise ScaleRangeTooLarge(f"the chart's line at {label} has {n} imaginary-axis crossings up to delay scale "
                                 f"{max_scale:g} (long delays), each continued along it; at most "
                                 f"{MAX_LINE_CROSSINGS} are followed, a number reached at delay scale {reach:.4g}")
    return search


def _delay_roots(system: DelaySystem, zeros: int, visit: np.ndarray, seeds: dict, label: str) -> _DelayRoots:
    """Roots of ``system`` with its delays scaled by every value of ``visit`` (ascending, from
    >= 0): continued from the ODE's roots, joined by every crossing root (and ``seeds``) where it
    is known and carried back from there; the count of unstable roots is checked against the
    crossings at every value (:class:`_CheckFailed` with reference roots otherwise)."""
    line = _Line(base=system)
    search = _line_crossings(system, float(visit[-1]), zeros, label)
    breaks, counts = search.unstable_counts()
    found = _DelayRoots(roots={}, counts=counts, breaks=np.asarray(breaks), search=search)

    # every unstable root entered through a crossing, which seeds it (and carries it back into
    # the stable stretch before): beyond the unstable ones a few stable roots suffice
    def keep_at(t):
        return found.count_at(t) + KEEP_MIN
    ode = _ode_roots(system, zeros)
    start = ode
    if visit[0] > 0:
        start = _follow(line, np.linspace(0.0, float(visit[0]), 9), ode, keep_at, zeros)[0][float(visit[0])]
    lo, hi = float(visit[0]), float(visit[-1])
    seed_list = [(float(c.scale), 1j * c.frequency) for c in search.crossings if lo <= c.scale <= hi]
    seed_list += [(float(t), complex(p)) for t, lst in seeds.items() if lo <= t <= hi for p in lst]
    roots, novel = _follow(line, visit, start, keep_at, zeros, seeds=tuple(seed_list))
    if novel:
        _carry_back(line, visit, novel, roots, keep_at)
    for t in visit:
        expected = found.count_at(float(t))
        at = roots[float(t)]
        unstable = at[at.real >= 0]
        n_found = unstable.size
        if n_found < expected:              # repeated roots (symmetric graphs) count once in the set
            n_found = sum(_multiplicity(line.system(t), r) for r in unstable)
        if n_found != expected:
            raise _CheckFailed(float(t), _reference(line.system(t), expected + 6),
                               f"{n_found} continued roots in Re >= 0 at delay scale {t:.6g} ({label}) but the "
                               f"crossings give {expected}", count=True)
    found.roots = roots
    return found


def _line_once(task: _LineTask, *, density: int, seeds: dict, t_start: float, reseeded: bool) -> _LineResult:
    values = np.asarray(task.values, dtype=float)
    delay_axis = task.axis == "delay-scale"
    point0 = dict(task.fixed)
    label = ", ".join(f"{k} = {v:g}" for k, v in point0.items())
    cache: dict = {}

    def loop_at(t):
        if t not in cache:
            cache[t] = _loop(task.network, task.protocol, task.leader, {**point0, task.axis: t})
        return cache[t]

    # visited values: the grid (denser on later passes)
    visit = values if density == 1 else np.unique(np.concatenate(
        [np.linspace(a, b, density + 1) for a, b in zip(values[:-1], values[1:])]))
    boundary: list[float] = []
    margin = float("nan")
    if delay_axis:
        base = _loop(task.network, task.protocol, task.leader, point0)
        zeros = base.structural_zeros
        line = _Line(base=base.system)
        dr = _delay_roots(base.system, zeros, visit, seeds, label)
        roots = dr.roots
        boundary, margin = _delay_line_boundary(dr.breaks, dr.counts, values)
        unstable_n = np.array([dr.count_at(float(t)) for t in values])
    else:
        # another parameter at fixed delays: the first value's roots come from the delay-free
        # ODE along the delay scale with the exact crossings, then the parameter is continued; at
        # the last value the count is checked against that value's own crossings
        s_fixed = float(point0.get("delay-scale", 1.0))
        base = loop_at(float(values[0]))
        zeros = base.structural_zeros
        line = _Line(system_at=lambda t: scaled(loop_at(t).system, s_fixed))
        ramp = np.linspace(0.0, s_fixed, 9)
        first = f"{label}, {task.axis} = {values[0]:g}"
        start = _delay_roots(base.system, zeros, ramp, {}, first).roots[float(s_fixed)]
        keep_at = lambda t: int(min(KEEP_ODE, max(KEEP_MIN, start.size + KEEP_MIN)))  # noqa: E731
        seed_list = tuple((float(t), complex(p)) for t, lst in seeds.items() for p in lst)
        roots, novel = _follow(line, visit, start, keep_at, zeros, seeds=seed_list)
        if novel:
            _carry_back(line, visit, novel, roots, keep_at)
        last = float(values[-1])
        end = _line_crossings(loop_at(last).system, s_fixed, zeros, f"{label}, {task.axis} = {last:g}")
        bk, ck = end.unstable_counts()
        expected = ck[int(np.searchsorted(np.asarray(bk), s_fixed, side="right"))]
        at = roots[last]
        n_found = int(np.sum(at.real >= 0))
        if n_found < expected:
            n_found = sum(_multiplicity(line.system(last), r) for r in at[at.real >= 0])
        if n_found != expected:
            raise _CheckFailed(last, _reference(line.system(last), expected + 6),
                               f"{n_found} continued roots in Re >= 0 at {task.axis} = {last:.6g} ({label}) but "
                               f"its crossings give {expected}", count=True)
        unstable_n = np.array([sum(_multiplicity(line.system(t), r) for r in roots[float(t)] if r.real >= 0)
                               for t in values])
    abscissa = np.array([float(roots[float(t)].real.max()) if roots[float(t)].size else -np.inf for t in values])
    if not delay_axis:
        boundary = _refine_boundary(line, roots, values, abscissa)
    checks = []
    for col in task.check_cols:
        t = float(values[col])
        sys_t = line.system(t)
        if sys_t.tau_max == 0:
            ref_abscissa = float(_ode_roots(sys_t, zeros).real.max())
            method, ref_roots = "eigenvalues of the delay-free ODE", np.zeros(0)
        else:
            ref = _reference_roots(sys_t, 6)
            ref_abscissa, method, ref_roots = float(ref.spectral_abscissa), "rightmost_roots", ref.roots[ref.roots != 0]
        checks.append((int(col), float(abscissa[col]), ref_abscissa, method))
        if abs(abscissa[col] - ref_abscissa) > CHECK_TOL * max(1.0, abs(ref_abscissa)):
            raise _CheckFailed(t, lambda r=ref_roots: r, f"at {task.axis} = {t:.6g} ({label}) the continued abscissa "
                                                         f"{abscissa[col]:.12g} disagrees with {method} "
                                                         f"{ref_abscissa:.12g}", count=False)
    return _LineResult(abscissa=abscissa, unstable=unstable_n.astype(int), boundary=tuple(boundary), margin=margin,
                       checks=tuple(checks), reseeded=reseeded, seconds=time.perf_counter() - t_start)


def _delay_line_boundary(breaks, counts, values: np.ndarray) -> tuple[list[float], float]:
    """Of a delay-scale line's unstable counts (``counts[i]`` between ``breaks[i-1]`` and
    ``breaks[i]``): the crossing scales within the grid where the count changes between zero and
    nonzero, and the margin (the first scale where it leaves zero; NaN when stable throughout or
    unstable from s = 0)."""
    boundary = [float(b) for b, ca, cb in zip(breaks, counts[:-1], counts[1:])
                if (ca == 0) != (cb == 0) and values[0] <= b <= values[-1]]
    margin = float("nan")
    if counts[0] == 0:
        first = [b for b, cb in zip(breaks, counts[1:]) if cb > 0]
        margin = float(first[0]) if first else float("nan")
    return boundary, margin


def _repeated_ode_roots(task: _LineTask) -> str:
    """Why the continuation cannot follow this line's roots (repeated roots of the delay-free
    system at the line's first point, multiplicity above one to 1e-8), or "" when it can."""
    point = dict(task.fixed)
    point.setdefault(task.axis, float(task.values[0]))
    loop = _loop(task.network, task.protocol, task.leader, point)
    ode = _ode_roots(loop.system, loop.structural_zeros)
    if ode.size < 2:
        return ""
    close = np.abs(ode[:, None] - ode[None, :]) <= 1e-8 * np.maximum(1.0, np.abs(ode))[:, None]
    mult = close.sum(axis=1)
    if mult.max() <= 1:
        return ""
    i = int(np.argmax(mult))
    return f"the delay-free roots repeat ({ode[i]:.4g} is {int(mult[i])}-fold)"


def _line_direct(task: _LineTask, *, t_start: float, why: str) -> _LineResult:
    """One grid line computed point by point with rightmost_roots (with multiplicities), when the
    continuation cannot follow it (``why``: its delay-free roots repeat, or it failed its checks
    three times): repeated roots of symmetric graphs, several of them defective, defeat the
    single-root Newton steps. Slower, but each value rests
    on the spectrum's own completeness check. On a delay-scale line the unstable counts must still
    equal those of the exact crossings; a disagreement is a :class:`ChartValidationError`."""
    values = np.asarray(task.values, dtype=float)
    point0 = dict(task.fixed)
    label = ", ".join(f"{k} = {v:g}" for k, v in point0.items())
    delay_axis = task.axis == "delay-scale"
    base = _loop(task.network, task.protocol, task.leader, point0)
    zeros = base.structural_zeros

    def system_at(t: float) -> DelaySystem:
        if delay_axis:
            return scaled(base.system, t)
        return scaled(_loop(task.network, task.protocol, task.leader, {**point0, task.axis: t}).system,
                      float(point0.get("delay-scale", 1.0)))

    def roots_at(t: float, k: int):
        sys_t = system_at(t)
        if sys_t.tau_max == 0:
            ode = _ode_roots(sys_t, zeros)
            return float(ode.real.max()) if ode.size else -np.inf, int(np.sum(ode.real >= 0))
        res = _reference_roots(sys_t, k)
        nonzero = res.roots != 0
        unstable = int(np.sum(res.multiplicities[nonzero & (res.roots.real >= 0)]))
        return float(res.spectral_abscissa), unstable

    boundary: list[float] = []
    margin = float("nan")
    abscissa = np.empty(values.size)
    unstable_n = np.empty(values.size, dtype=int)
    if delay_axis:
        search = _line_crossings(base.system, float(values[-1]), zeros, label)
        breaks, counts = search.unstable_counts()
        breaks = np.asarray(breaks)
        boundary, margin = _delay_line_boundary(breaks, counts, values)
        for i, t in enumerate(values):
            expected = int(counts[int(np.searchsorted(breaks, t, side="right"))])
            abscissa[i], unstable_n[i] = roots_at(float(t), expected + 6)
            if unstable_n[i] != expected:
                raise ChartValidationError(f"at delay scale {t:.6g} ({label}) rightmost_roots gives {unstable_n[i]} "
                                           f"roots in Re >= 0 but the crossings give {expected} (the continuation "
                                           f"had failed too: {why})")
    else:
        for i, t in enumerate(values):
            abscissa[i], unstable_n[i] = roots_at(float(t), 12)
        for a, b, fa, fb in zip(values[:-1], values[1:], abscissa[:-1], abscissa[1:]):
            if (fa < 0) != (fb < 0):
                boundary.append(float(brentq(lambda t: roots_at(float(t), 12)[0], float(a), float(b),
                                             xtol=1e-9 * max(1.0, abs(float(b))))))
    return _LineResult(abscissa=abscissa, unstable=unstable_n, boundary=tuple(boundary), margin=margin, checks=(),
                       reseeded=True, seconds=time.perf_counter() - t_start, direct=why)


def _ode_roots(system: DelaySystem, zeros: int) -> np.ndarray:
    """Roots of the delay-free system x' = B(0) x without its structural zeros.

    Taken block by block over the diagonal blocks of M(p) when it is block triangular (as the
    crossing search does): equal links down a chain repeat one eigenvalue in a single Jordan
    block of B(0), which the dense eigenproblem resolves only to eps^(1/m) (m the chain's length)."""
    parts = _diagonal_blocks(system, zeros)
    if parts is not None:
        roots = [_ode_roots_whole(sub, z) for sub, z in parts if not (sub.num_entries == 0 and sub.size == z)]
        return np.concatenate(roots) if roots else np.zeros(0, dtype=complex)
    return _ode_roots_whole(system, zeros)


def _ode_roots_whole(system: DelaySystem, zeros: int) -> np.ndarray:
    ode = ode_matrix(system)
    comp = _complement(structural_subspace(system, zeros), system.size)
    if comp is not None:
        return np.linalg.eigvals(comp.conj().T @ ode @ comp)
    ev = np.linalg.eigvals(ode)
    return ev[np.argsort(np.abs(ev))[zeros:]]



def _reference(system: DelaySystem, k: int):
    """A function giving the nonzero roots of rightmost_roots(system, k) (computed when called)."""
    def roots():
        res = _reference_roots(system, k)
        return res.roots[res.roots != 0]
    return roots


def _reference_roots(system: DelaySystem, k: int):
    from .spectrum import SpectrumIncompleteError, rightmost_roots
    try:
        return rightmost_roots(system, k=k)
    except SpectrumIncompleteError:
        return rightmost_roots(system, k=k, validate=False)


def _refine_boundary(line: _Line, roots: dict, values: np.ndarray, abscissa: np.ndarray) -> list[float]:
    """Sign changes of the abscissa between grid values, refined by Brent on the real part of the
    rightmost root (followed from the unstable side)."""
    out = []
    for a, b, fa, fb in zip(values[:-1], values[1:], abscissa[:-1], abscissa[1:]):
        if (fa < 0) == (fb < 0):
            continue
        t_from = float(a) if fa >= 0 else float(b)
        lam0 = complex(roots[t_from][0])

        def re_at(t, lam0=lam0, t_from=t_from):
            return _follow_one(line, lam0, t_from, float(t)).real
        try:
            out.append(float(brentq(re_at, float(a), float(b), xtol=1e-12 * max(1.0, abs(b)))))
        except (ValueError, ContinuationError):
            out.append(float(0.5 * (a + b)))
    return out


# ------------------------------------------------------------------------------ the chart
@single_blas_thread()       # in this process; pool workers set their own (_worker_start)
def stability_chart(network: Network, protocol: Protocol, x: Axis, y: Axis, *, leader: bool | None = None,
                    operating: dict | None = None, checks: int = 4, margin: bool = True,
                    executor: Executor | None = None, workers: int | None = None) -> StabilityChart:
    """The stability chart of ``protocol`` on ``network`` over axes ``x`` and ``y``.

    Parameters
    ----------
    network : Network
    protocol : Protocol
        Its parameters are the operating point's (e.g. the file's beta).
    x, y : Axis
        Two different parameters of :data:`AXES` that apply to the protocol.
    leader : bool, optional
        Ground by the leader's links (default: when the network has one).
    operating : dict, optional
        Operating point (default: delay-scale 1, gain 1 and the protocol's own parameters).
    checks : int
        Grid points recomputed independently by rightmost_roots (spread over the grid).
    margin : bool
        Also compute the margin command's result at the operating point (overlaid on the figure).
    executor : concurrent.futures.Executor, optional
        Runs the grid lines (plain-data tasks); default: a local process pool of ``workers``
        (default: the machine's cores), or in-process when ``workers == 1``.

    Raises
    ------
    ChartError
        An axis that does not apply (K, beta for a protocol without it, the same axis twice), or
        whose values leave a scenario's range.
    MemoryLimitExceeded
        The dense eigenproblems of the crossing search would not fit the memory budget.
    ChartValidationError, ContinuationError
        Numerical failures (named).
    """
    t_start = time.perf_counter()
    _check_axes(protocol, x, y)
    _check_axis_ranges(network, (x, y))
    if leader is None:
        leader = network.leader is not None
    point = {"delay-scale": 1.0, "gain": 1.0, **protocol.parameters()}
    if operating:
        point.update(operating)
    # every grid line does the crossing search's dense work on systems of one size: refused now,
    # not after a 3,000-agent line spent minutes in its first dense eigenproblems
    require_crossing_memory(_loop(network, protocol, bool(leader), point).system)
    cont = "delay-scale" if "delay-scale" in (x.name, y.name) else x.name
    cont_axis, line_axis = (x, y) if cont == x.name else (y, x)
    cont_values = tuple(float(v) for v in cont_axis.values)
    picks = _check_points(line_axis.count, cont_axis.count, checks)
    tasks = []
    for i, value in enumerate(line_axis.values):
        fixed = {k: v for k, v in point.items() if k not in (cont,)}
        fixed[line_axis.name] = float(value)
        cols = tuple(c for r, c in picks if r == i)
        tasks.append(_LineTask(network=network, protocol=protocol, leader=bool(leader), fixed=fixed, axis=cont,
                               values=cont_values, check_cols=cols))
    results = _run(tasks, executor, workers)
    # assemble as (y, x)
    line_first = np.stack([r.abscissa for r in results])            # (lines, cont)
    unstable_lines = np.stack([r.unstable for r in results])
    abscissa = line_first if cont == x.name else line_first.T
    unstable = unstable_lines if cont == x.name else unstable_lines.T
    boundary = []
    for i, r in enumerate(results):
        lv = float(line_axis.values[i])
        for b in r.boundary:
            boundary.append((b, lv) if cont == x.name else (lv, b))
    chart_checks = []
    for i, r in enumerate(results):
        for col, cont_val, ref, method in r.checks:
            row, colx = (i, col) if cont == x.name else (col, i)
            chart_checks.append(ChartCheck(row=row, col=colx, continued=cont_val, reference=ref, method=method))
    margin_curve = np.array([r.margin for r in results]) if cont == "delay-scale" else None
    loop0 = _loop(network, protocol, bool(leader), point)
    op_margin = None
    from .margins import delay_independence
    independent, _ = delay_independence(loop0)
    if margin:
        op_margin = delay_margin(scaled_loop(loop0, point["delay-scale"]), max_scale=max(10.0, cont_axis.hi
                                 if cont == "delay-scale" else 10.0), verify=False)
    method = (f"roots continued along {cont} by bordered Newton on M(lambda) v = 0 from the delay-free ODE"
              + (", seeded at the exact imaginary-axis crossings (theta sweep) of every line; unstable counts "
                 "from the crossings" if cont == "delay-scale" else "; boundary by Brent on the crossing root")
              + f"; {len(chart_checks)} grid points checked against rightmost_roots")
    direct = [i for i, r in enumerate(results) if r.direct]
    if direct:
        method += (f"; {len(direct)} of {len(results)} lines computed point by point by rightmost_roots (with "
                   f"multiplicities), the continuation not following their roots: {results[direct[0]].direct}")
    return StabilityChart(protocol=protocol, network_name=network.name, x=x, y=y, abscissa=abscissa,
                          unstable=unstable, boundary=tuple(boundary), margin_curve=margin_curve,
                          operating_point=point, operating_margin=op_margin, delay_independent=independent,
                          checks=tuple(chart_checks), continuation_axis=cont, structural_zeros=loop0.structural_zeros,
                          method=method, seconds=time.perf_counter() - t_start,
                          reseeded=sum(r.reseeded for r in results),
                          line_seconds=tuple(float(r.seconds) for r in results),
                          direct=sum(bool(r.direct) for r in results))


def scaled_loop(loop: ClosedLoop, scale: float) -> ClosedLoop:
    """``loop`` with every delay multiplied by ``scale`` (its roots; the paper's D_T coupling, an
    off-diagonal block, keeps its value, which does not change the roots)."""
    if scale == 1.0:
        return loop
    from dataclasses import replace
    return replace(loop, system=scaled(loop.system, scale), blocks=tuple(scaled(b, scale) for b in loop.blocks))


def _check_points(lines: int, cols: int, count: int) -> list[tuple[int, int]]:
    """``count`` grid points spread over the grid (deterministic: a Halton-like sequence)."""
    out = []
    for k in range(count):
        a = (k + 0.5) / count
        b = ((k * 0.6180339887498949) + 0.3) % 1.0
        out.append((min(lines - 1, int(a * lines)), min(cols - 1, int(b * cols))))
    return out


def _run(tasks, executor, workers):
    """The grid lines through ``executor``, or in-process (``workers`` 1), or in a local process
    pool of ``workers`` (default: the machine's cores), one line per task, each worker with one
    BLAS thread and leaving when this process dies (:func:`_worker_start`)."""
    if executor is not None:
        return list(executor.map(_line, tasks))
    workers = (os.cpu_count() or 1) if workers is None else int(workers)
    if workers <= 1 or len(tasks) < 4:
        return [_line(t) for t in tasks]
    from delaycons.processes import InterruptiblePool, sigint_ignored
    pool = InterruptiblePool(max_workers=min(workers, len(tasks)), initializer=_worker_start, initargs=(os.getpid(),))
    try:
        futures = [pool.submit(_line, t) for t in tasks]
        pending = set(futures)
        while pending:
            # a timed wait: a Ctrl-C that another thread of this process received (OpenBLAS's,
            # say) is only raised here when this thread next runs, and a line can take a minute
            done, pending = wait(pending, timeout=WAIT_POLL, return_when=FIRST_EXCEPTION)
            for f in done:
                f.result()                     # a line's named failure ends the chart now
        lines = [f.result() for f in futures]
    except BaseException:
        # a Ctrl-C (or a failed line): the other lines' results have no taker, so their workers
        # are ended now instead of being waited for, line by line
        with sigint_ignored():
            pool.terminate()
        raise
    pool.shutdown(wait=True)
    return lines


#: Seconds between the chart process's looks at its pool (a Ctrl-C is acted on within them).
WAIT_POLL = 0.25


def _worker_start(parent: int) -> None:
    """Pool initializer: SIGINT ignored (the chart's process decides what a Ctrl-C ends), leave
    when ``parent`` dies (a chart killed by SIGKILL cannot shut its pool down,
    :mod:`delaycons.processes`), and one BLAS thread (:func:`_one_blas_thread`)."""
    from delaycons.processes import ignore_sigint, leave_with_parent
    ignore_sigint()
    leave_with_parent(parent)
    _one_blas_thread()


def _one_blas_thread() -> None:
    """Limit the OpenBLAS loaded by numpy to one thread in this (worker) process.

    A grid line is serial work on matrices of a few dozen rows; with a process per core, BLAS
    threads only compete with the other workers (OpenBLAS threads spin while waiting, which on a
    busy machine costs more than the line itself: the chart benchmark's summed line time halves).
    The worker is forked after numpy loaded the library, so the environment variable is too late;
    the library's own setter is called instead, and nothing happens where it cannot be found."""
    import ctypes
    try:
        with open("/proc/self/maps", encoding="utf-8") as fh:
            paths = {line.split()[-1] for line in fh if "openblas" in line.lower() and "/" in line}
    except OSError:
        return
    for path in paths:
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        for name in ("scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads",
                     "openblas_set_num_threads64_", "openblas_set_num_threads"):
            setter = getattr(lib, name, None)
            if setter is not None:
                setter(1)
                break
