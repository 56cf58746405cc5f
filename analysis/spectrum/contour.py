"""Argument-principle counts of the roots of det M(p): on a right half-plane bounded by a proven
radius, and on small circles (power sums of a cluster of roots).

Every count follows the phase of f(p) = det M(p) / prod_i (p - d_i) (M(p) = diag(p - d) - C(p)),
which has the same zeros in the regions counted, poles at the known points d_i, and tends to 1
far out in the right half-plane, so its phase turns only near roots.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import comb

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..system import DelaySystem, as_system

__all__ = ["ArgumentCount", "ArgumentCountError", "argument_count", "disc_moments", "indentation",
           "normalised_det", "rhp_count"]

#: Largest admissible phase step (rad) between consecutive contour points.
MAX_PHASE_STEP = 0.5
#: |normalised det| below this at a contour point means the contour passes through a root.
ON_ROOT_THRESHOLD = 1e-9

class ArgumentCountError(ArithmeticError):
    """A contour point lies (numerically) on a root, or the phase could not be resolved."""


@dataclass(frozen=True)
class ArgumentCount:
    """Roots of det M(p) in Re p > line (other than an indented zero root), by the argument principle.

    Attributes
    ----------
    count : int
        round(winding) + poles (+ deflated known roots inside): the number of roots (with
        multiplicity) enclosed.
    winding : float
        Raw winding number of f(p) = det M(p) / prod_i (p - d_i) (divided by prod (p - r) over
        known roots r when validating :func:`rightmost_roots`) along the counterclockwise
        contour (total phase change / 2 pi); an integer up to the phase-tracking error.
    poles : int
        Zeros of prod_i (p - d_i) inside the contour (added back; 0 for nonnegative diagonals
        when line = 0 and the zero root is indented).
    radius : float
        R: the contour is the arc |p - line| = R, Re p >= line, closed by the line Re p = line.
    indentation : float or None
        Radius of the half circle around p = 0 into the RHP (only when the zero root exists and
        line = 0), which keeps p = 0 outside.
    points : int
        Evaluations of det M(p) after adaptive refinement (phase steps <= ``max_step`` and
        log-modulus steps <= 2 ``max_step``).
    line : float
    max_step : float
    which, leader : the network system it belongs to (None, False for other systems).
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


def _perm_parity(perm: np.ndarray) -> int:
    n = perm.size
    graph = sp.csr_matrix((np.ones(n), (np.arange(n), perm)), shape=(n, n))
    cycles, _ = sp.csgraph.connected_components(graph, directed=True, connection="weak")
    return (n - cycles) % 2


def normalised_det(system: DelaySystem, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sign (unit complex) and log|.| of f(p) = det(I - diag(p - d)^{-1} C(p)) for each p.

    Dense batched slogdet up to 400 states, one sparse LU per point above.
    """
    p = np.asarray(p, dtype=complex).reshape(-1)
    n = system.size
    sign = np.empty(p.size, dtype=complex)
    logabs = np.empty(p.size)
    if n <= 400:
        chunk = max(1, int(2e6 // max(n * n, 1)))
        eye = np.eye(n, dtype=complex)
        for s in range(0, p.size, chunk):
            pc = p[s:s + chunk]
            mats = np.broadcast_to(eye, (pc.size, n, n)).copy()
            system.subtract_coupling(mats, system.normalised_coupling(pc))
            sign[s:s + chunk], logabs[s:s + chunk] = np.linalg.slogdet(mats)
        return sign, logabs
    idx = np.arange(n)
    rows, cols = np.concatenate([idx, system.rows]), np.concatenate([idx, system.cols])
    for b, pb in enumerate(p):
        vals = np.concatenate([np.ones(n, dtype=complex), -system.normalised_coupling(pb)[0]])
        lu = spla.splu(sp.csc_matrix((vals, (rows, cols)), shape=(n, n)), permc_spec="COLAMD")
        u = lu.U.diagonal()
        parity = _perm_parity(lu.perm_r) ^ _perm_parity(lu.perm_c)
        phase = np.prod(u / np.abs(u))
        sign[b] = -phase if parity else phase
        logabs[b] = np.sum(np.log(np.abs(u)))
    return sign, logabs


def argument_count(system: DelaySystem, line: float, indent: float | None = None, *,
                    deflate: np.ndarray | None = None, max_step: float = MAX_PHASE_STEP,
                    max_points: int = 400_000) -> ArgumentCount:
    """Count zeros of det M in {Re p > line, |p - line| < R}, minus an indentation at 0.

    R = 1.5 max(1, bound) with the proven Gershgorin bound of :meth:`DelaySystem.root_bound`.

    ``deflate`` lists known roots (with repetition for multiplicity): the phase is tracked for
    f(p) / prod (p - r), which is smooth near them, so the sampling need only resolve roots
    that are *not* known; those inside are added back to the count.
    """
    deflate = np.empty(0, dtype=complex) if deflate is None else np.asarray(deflate, dtype=complex)

    def evaluate(p):
        sign, logabs = normalised_det(system, p)
        if deflate.size:
            # divide by prod (p - r) / (p - far): the poles at ``far`` lie outside the contour,
            # and each factor tends to 1 on the arc, so |.| stays O(1) there
            ratio = (p[:, None] - deflate[None, :]) / (p[:, None] - far)
            sign = sign * np.prod(np.abs(ratio) / ratio, axis=1)
            logabs = logabs - np.sum(np.log(np.abs(ratio)), axis=1)
        return sign, logabs

    # Gershgorin on Re p >= line: |e^{-T p}| <= e^{-line T}, so a root satisfies, for some i,
    # |p - d_i| <= r_i(line), hence |p - line| <= |line - d_i| + r_i(line)
    bound = system.root_bound(line)
    radius = 1.5 * max(bound, 1.0)
    far = line - 2.0 * radius
    pieces = [lambda t: line + radius * np.exp(1j * np.pi * (t - 0.5))]          # arc, -pi/2 -> pi/2
    if indent is None:
        pieces.append(lambda t: line + 1j * radius * (1.0 - 2.0 * t))              # down the line
    else:
        pieces.append(lambda t: line + 1j * (radius - (radius - indent) * t))
        pieces.append(lambda t: indent * np.exp(1j * np.pi * (0.5 - t)))          # into the RHP
        pieces.append(lambda t: line - 1j * (indent + (radius - indent) * t))
    total, points = 0.0, 0
    for piece in pieces:
        t = np.linspace(0.0, 1.0, 257)
        sign, logabs = evaluate(piece(t))
        while True:
            if np.any(logabs < np.log(ON_ROOT_THRESHOLD)):
                k = int(np.argmin(logabs))
                raise ArgumentCountError(f"contour point p = {complex(piece(t[k])):.6g} lies on a root "
                                         f"(|det M / prod(p + c)| = {np.exp(logabs[k]):.3g})")
            steps = np.angle(sign[1:] / sign[:-1])
            bad = np.flatnonzero((np.abs(steps) > max_step) | (np.abs(np.diff(logabs)) > 2 * max_step))
            if bad.size == 0:
                break
            if t.size + bad.size > max_points:
                raise ArgumentCountError(f"phase not resolved with {max_points} points per piece")
            mid = 0.5 * (t[bad] + t[bad + 1])
            s_mid, l_mid = evaluate(piece(mid))
            order = np.argsort(np.concatenate([t, mid]), kind="stable")
            t = np.concatenate([t, mid])[order]
            sign = np.concatenate([sign, s_mid])[order]
            logabs = np.concatenate([logabs, l_mid])[order]
        total += float(np.sum(steps))
        points += t.size
    winding = total / (2.0 * np.pi)
    centre = system.diagonal
    inside = (centre > line) & (np.abs(centre - line) < radius)
    if indent is not None:
        inside &= np.abs(centre) > indent
    poles = int(np.sum(inside))
    if abs(winding - round(winding)) > 0.1:
        raise ArgumentCountError(f"winding number {winding:.4f} is not close to an integer")
    known = int(np.sum((deflate.real > line) & (np.abs(deflate - line) < radius)))
    return ArgumentCount(count=int(round(winding)) + poles + known, winding=winding, poles=poles,
                         radius=radius, indentation=indent, points=points, line=float(line),
                         max_step=max_step, which=system.which, leader=system.leader)


def indentation(system: DelaySystem) -> float:
    """Radius of the half circle that keeps p = 0 outside the right-half-plane contour."""
    # far below the distance to any nonzero root: near 0, det M(p) ~ det'(0) p, and the nonzero
    # roots of the Gershgorin region stay away from 0 on the scale 1 / (d_max T_max)
    scale = max(1.0, float(np.max(np.abs(system.diagonal)))) * max(1.0, system.tau_max)
    return 1e-4 / scale


def rhp_count(system, *, which: str | None = None, leader: bool | None = None) -> ArgumentCount:
    """Number of roots of det M(p) with Re p >= 0 other than p = 0, by the argument principle.

    The counterclockwise contour is the arc |p| = R in the RHP from -jR to jR, then down the
    imaginary axis back to -jR, with a half circle of radius :func:`indentation` around p = 0
    bulging into the RHP when the zero root exists (:func:`~.structure.zero_root`), so p = 0 is
    outside. R is a proven bound: by Gershgorin, a root p with Re p >= 0 has |p - d_i| <= r_i
    for some row i (|e^{-T p}| <= 1 there); R is 1.5 times max_i (|d_i| + r_i). The phase of
    f(p) = det M(p) / prod_i (p - d_i) (complex LU via slogdet; same zeros, fewer turns) is
    tracked with adaptive bisection until every step is below 0.5 rad.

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
    indent = indentation(system) if system.zero_root.present else None
    return argument_count(system, 0.0, indent)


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
        sign, logabs = normalised_det(system, p)
        if np.any(logabs < np.log(ON_ROOT_THRESHOLD)):
            raise ArgumentCountError(f"circle |p - {centre:.6g}| = {radius:.3g} passes through a root")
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



