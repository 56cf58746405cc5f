"""Delay-scale margins: how far every delay of a closed loop can grow together before consensus
is lost, computed from the exact imaginary-axis crossings of its characteristic roots.

Scale every delay of x'(t) = A_0 x + sum_e a_e E_e x(t - tau_e) by s >= 0. The characteristic
matrix M(p; s) = p I - A_0 - sum_e a_e exp(-s tau_e p) E_e has a root p = j omega on the
imaginary axis exactly when

    j omega is an eigenvalue of  B(theta) = A_0 + sum_e a_e exp(-j theta tau_e) E_e,
    theta = s omega,

because on the axis every exponential depends on s and omega only through their product. So
the crossings over (omega > 0, s > 0) are found by one sweep over the real variable theta:
follow the eigenvalues mu_i(theta) of B(theta) (an N x N eigenproblem per sample, with the
derivatives mu_i' = u_i^H B'(theta) v_i / u_i^H v_i for cubic Hermite models between samples),
and wherever Re mu_i changes sign with Im mu_i = omega > 0, refine theta by Brent's method on
Re mu_i(theta) (each evaluation an exact dense eigenvalue). Then omega = Im mu_i, s = theta /
omega, and M(j omega; s) is singular to rounding (its relative sigma_min is recorded). Every
crossing with s <= S has omega <= the Gershgorin bound rho of B (rows and columns, any theta), so
theta <= S rho bounds the sweep; with commensurate delays (tau_e = n_e h) B is periodic in theta
with period 2 pi / h and one period gives every crossing, repeated at theta + 2 pi m / h.

The direction of each crossing is the first-order sensitivity of the roots at j omega: with
right and left null vectors V, U of M(j omega; s), dp/ds are the eigenvalues of
-(U^H M_p V)^{-1} (U^H M_s V) (M_p = dM/dp, M_s = dM/ds; the scalar -u^H M_s v / u^H M_p v for
a simple root). Each crossing changes the number of roots in the closed right half-plane by
2 sum sign Re dp/ds (the conjugate crosses with it). Counting from s = 0, where the system is
the ODE x' = B(0) x, gives the number of unstable roots on every interval between crossings, the
stable intervals and the margin s*: stable on [0, s*), not at s*. The structural zero roots of
consensus stay at p = 0 for every s (M(0; s) = M(0)); their generalized eigenvectors span an
invariant subspace of every B(theta) for protocols whose delays act on both terms, and that
subspace is projected out before the sweep so that the zero eigenvalues (a Jordan block for
double integrators) do not disturb it.

A search that finds nothing proves nothing beyond its sampling; ``delay_independent`` is true
only with a proof: the Gershgorin certificate
(:func:`~delaycons.analysis.spectrum.delay_independent_certificate`) of every diagonal block of
the closed loop (for the paper's scheme, its W and B systems and the sliding loop with k > 0,
Theorem 1), with exactly the zero roots consensus keeps. Results are checked (``verify``) against
:func:`~delaycons.analysis.spectrum.rightmost_roots` just before and after the margin and inside
the stable intervals and their neighbours.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np
from scipy.optimize import brentq, linear_sum_assignment

from delaycons.errors import ShippableError
from delaycons.limits import require_memory
from delaycons.threads import single_blas_thread

from .protocols import ClosedLoop
from .system import DelaySystem

__all__ = ["Crossing", "CrossingRefinementError", "CrossingSearch", "DelayMargin", "MarginError",
           "MarginVerificationError", "ScaleRangeTooLarge", "Verification", "delay_independence", "delay_margin",
           "imaginary_axis_crossings", "ode_matrix", "require_crossing_memory", "scaled", "structural_subspace"]


#: Crossing scales closer than this (relative) are one breakpoint.
MERGE_TOL = 1e-8


class MarginError(ArithmeticError):
    """A numerical failure of the margin computation (base class)."""


class CrossingRefinementError(ShippableError, MarginError):
    """Brent's refinement of a crossing did not land on a singular M(j omega; s)."""

    def __init__(self, theta: float, omega: float, residual: float):
        self.theta, self.omega, self.residual = theta, omega, residual
        super().__init__(f"crossing near theta = {theta:.6g}, omega = {omega:.6g} rad/s did not refine: "
                         f"relative sigma_min(M) = {residual:.3g}")


class MarginVerificationError(MarginError):
    """An independent check (rightmost roots either side of a crossing) contradicts the crossings."""


class ScaleRangeTooLarge(ValueError):
    """The range of delay scales asked for needs more eigenproblems or crossings than are
    resolved (bad input where the range is the caller's, e.g. ``margin --max-scale``); the
    message gives the numbers."""


#: Largest relative sigma_min of M(j omega; s) accepted at a refined crossing.
CROSSING_RESIDUAL = 1e-9
#: Eigenvalues of B(theta) within this (relative to max(1, |mu|)) are one multiple eigenvalue.
CLUSTER_TOL = 1e-6
#: At most this many crossings (periodic copies included) are resolved: each costs an eigenvalue
#: problem and an SVD, and the copies of a crossing at frequency w recur every period / w in s, so
#: a scale range like 1e308 would otherwise fill the memory.
MAX_CROSSINGS = 100_000
#: At most this many eigenproblems in the first sweep over theta (delays without a common period
#: are swept up to max_scale times the frequency bound).
MAX_SWEEP_SAMPLES = 1_000_000
#: Relative scale step either side of the margin where the rightmost roots are checked.
VERIFY_STEP = 1e-3
#: Dense complex N x N matrices the crossing search holds at once (the structural subspace's
#: B(theta)^m and their stacked SVD, the complement's QR) besides its sweep, and per phase theta of
#: a sweep batch (B, B', their projections and eigenvectors): the peak memory of the first-order
#: ring of 100 and 200 agents was 25-46 and 3 per sample such matrices.
CROSSING_MATRICES, CROSSING_MATRICES_PER_THETA = 32, 4
#: Phases theta of the sweep sent to LAPACK in one batch, when the memory budget allows.
SWEEP_BATCH = 256


# ------------------------------------------------------------------------------ delay scaling
def scaled(system: DelaySystem, scale: float) -> DelaySystem:
    """``system`` with every delay multiplied by ``scale`` >= 0 (0 gives the ODE x' = B(0) x).

    The structural zero roots do not move with the delays (M(0; s) = M(0)), so the declared
    ``zero_multiplicity`` (or a network system's own) carries over.
    """
    scale = float(scale)
    if not math.isfinite(scale) or scale < 0:
        raise ValueError(f"scale must be a finite number >= 0, got {scale}")
    zeros = system.zero_multiplicity
    if zeros is None and system.is_network:
        zeros = system.zero_root.multiplicity
    name = f"{system.name} (delays x {scale:g})"
    if scale == 0.0:
        return DelaySystem.from_entries(system.size, np.concatenate([np.arange(system.size), system.rows]),
                                        np.concatenate([np.arange(system.size), system.cols]),
                                        np.concatenate([system.diagonal, system.values]),
                                        np.zeros(system.size + system.num_entries), name=name,
                                        labels=system.labels, zero_multiplicity=zeros)
    return DelaySystem(diagonal=system.diagonal, rows=system.rows, cols=system.cols, values=system.values,
                       delays=system.delays * scale, name=name, labels=system.labels, zero_multiplicity=zeros)


def ode_matrix(system: DelaySystem) -> np.ndarray:
    """(N, N) real B(0) = A_0 + sum_k A_k: the system with every delay set to zero."""
    out = np.diag(system.diagonal).astype(float)
    np.add.at(out, (system.rows, system.cols), system.values)
    return out


def _phase_matrices(system: DelaySystem, theta: np.ndarray, basis: np.ndarray | None):
    """B(theta_k) and B'(theta_k) = dB/dtheta, (K, N', N') each, projected on ``basis`` (N, N')."""
    theta = np.asarray(theta, dtype=float).reshape(-1)
    n = system.size
    phase = np.exp(-1j * np.outer(theta, system.delays))                  # (K, E)
    b = np.zeros((theta.size, n, n), dtype=complex)
    idx = np.arange(n)
    b[:, idx, idx] = system.diagonal
    db = np.zeros_like(b)
    if system.num_entries:
        np.add.at(b, (slice(None), system.rows, system.cols), system.values * phase)
        np.add.at(db, (slice(None), system.rows, system.cols), -1j * system.delays * system.values * phase)
    if basis is not None:
        bh = basis.conj().T
        b = bh @ b @ basis
        db = bh @ db @ basis
    return b, db


def structural_subspace(system: DelaySystem, multiplicity: int | None = None) -> np.ndarray | None:
    """Orthonormal (N, m) basis of the generalized eigenvectors of the structural zero roots when
    they are the same for every B(theta), else None.

    For consensus protocols whose delays act on both terms of every difference, B(theta) 1 = 0
    (first order) or B(theta) maps span{(1, 0), (0, 1)} into itself (double integrators) for
    every theta: the null space of B(theta)^m is theta-independent. It is computed as the common
    null space of B(theta)^m at three unrelated phases and accepted only with dimension m.
    """
    m = system.zero_multiplicity if multiplicity is None else multiplicity
    if not m:
        return None
    tau = max(system.tau_max, 1e-300)
    b, _ = _phase_matrices(system, np.array([0.0, 0.7548776662 / tau, 2.3819660113 / tau]), None)
    stack = np.concatenate([np.linalg.matrix_power(bk, int(m)) for bk in b], axis=0)
    _, sv, vh = np.linalg.svd(stack, full_matrices=False)
    tol = 1e3 * system.size * np.finfo(float).eps * max(float(sv[0]), 1.0)
    null = vh[sv <= tol].conj().T if sv.size else np.zeros((system.size, 0))
    # rows of vh past the rank are also null directions when the stack is wide
    if vh.shape[0] > sv.size:
        null = np.concatenate([null, vh[sv.size:].conj().T], axis=1)
    if null.shape[1] != m:
        return None
    return null


def _complement(basis: np.ndarray | None, n: int) -> np.ndarray | None:
    """Orthonormal basis of the orthogonal complement of ``basis`` (the deflated coordinates)."""
    if basis is None:
        return None
    q, _ = np.linalg.qr(np.concatenate([basis, np.eye(n)], axis=1))
    return q[:, basis.shape[1]:n]


def _delay_period(delays: np.ndarray) -> float | None:
    """2 pi / h when every delay > 0 is a whole multiple n_e h of one h (n_e <= 1000), else None."""
    taus = np.unique(delays[delays > 0])
    if taus.size == 0:
        return None
    base = float(taus[0])
    denominators = []
    for tau in taus:
        ratio = float(tau) / base
        frac = Fraction(ratio).limit_denominator(1000)
        if abs(float(frac) - ratio) > 1e-12 * ratio:
            return None
        denominators.append(frac.denominator)
    lcm = 1
    for d in denominators:
        lcm = lcm * d // math.gcd(lcm, d)
    h = base / lcm
    if np.max(np.round(taus / h)) > 1000:
        return None
    return 2.0 * math.pi / h


def frequency_bound(system: DelaySystem) -> float:
    """rho >= |mu| for every eigenvalue mu of every B(theta): the smaller of the row and column
    Gershgorin bounds max_i |d_i| + sum |a_e|. Every crossing frequency omega is <= rho."""
    mags = np.abs(system.values)
    rows = np.abs(system.diagonal) + np.bincount(system.rows, weights=mags, minlength=system.size)
    cols = np.abs(system.diagonal) + np.bincount(system.cols, weights=mags, minlength=system.size)
    return float(min(rows.max(), cols.max()))


# ------------------------------------------------------------------------------ crossings
@dataclass(frozen=True)
class Crossing:
    """Characteristic roots on the imaginary axis at one delay scale.

    Attributes
    ----------
    scale : float
        s, the factor on every delay.
    frequency : float
        omega > 0 (rad/s): the roots are +-j omega.
    theta : float
        s omega, the sweep variable (rad/s times the dimensionless scale).
    multiplicity : int
        Number of roots at j omega (eigenvalues of B(theta) at j omega; > 1 for symmetric graphs).
    rates : tuple of complex
        dp/ds of those roots (1/s per unit scale).
    count_change : int
        Change of the number of roots in the closed right half-plane as s passes ``scale``
        upwards: 2 sum sign Re dp/ds (the conjugates included).
    residual : float
        sigma_min(M(j omega; s)) / (omega + ||B||), the relative singularity of M there.
    """

    scale: float
    frequency: float
    theta: float
    multiplicity: int
    rates: tuple[complex, ...]
    count_change: int
    residual: float

    @property
    def direction(self) -> int:
        """+1: roots enter the right half-plane as s grows; -1: they leave; 0: they touch."""
        return int(np.sign(self.count_change))

    def as_dict(self) -> dict:
        return {"scale": self.scale, "frequency": self.frequency, "theta": self.theta,
                "multiplicity": self.multiplicity, "direction": self.direction,
                "count_change": self.count_change, "rates": [[r.real, r.imag] for r in self.rates],
                "residual": self.residual}


@dataclass(frozen=True)
class CrossingSearch:
    """Every imaginary-axis crossing with 0 < s <= max_scale (module docstring).

    Attributes
    ----------
    crossings : tuple of Crossing
        Sorted by scale.
    unstable_at_zero : int
        Roots of the ODE x' = B(0) x with Re >= 0 other than the structural zeros (marginal ones
        included): N(0).
    marginal_at_zero : int
        Of those, the ones on the imaginary axis (|Re| <= tolerance).
    entering_at_zero : int
        Marginal ODE roots that move into the right half-plane as s leaves 0 (the rest move left).
    max_scale : float
    frequency_bound : float
        rho (rad/s), the Gershgorin bound on every crossing frequency.
    theta_max : float
        End of the theta sweep: min(max_scale rho, one period).
    period : float or None
        2 pi / h for commensurate delays (then crossings repeat every period in theta).
    samples : int
        Eigenproblems of B(theta) solved by the sweep (after refinement of ambiguous steps).
    deflated : int
        Structural zero roots projected out (dimension of :func:`structural_subspace`).
    blocks : int
        Diagonal blocks of M(p) searched one by one (1: the whole system at once; see
        :func:`imaginary_axis_crossings`).
    """

    crossings: tuple[Crossing, ...]
    unstable_at_zero: int
    marginal_at_zero: int
    entering_at_zero: int
    max_scale: float
    frequency_bound: float
    theta_max: float
    period: float | None
    samples: int
    deflated: int
    blocks: int = 1

    def unstable_counts(self) -> tuple[tuple[float, ...], tuple[int, ...]]:
        """Breakpoints (distinct crossing scales) and the number of right half-plane roots on
        each interval [0, b_1), (b_1, b_2), ..., (b_last, max_scale]."""
        scales, changes = [], []
        for c in self.crossings:
            # crossings of several roots at one scale (symmetric graphs) are refined separately and
            # agree only to the refinement's accuracy (~1e-9 relative): one breakpoint
            if scales and abs(c.scale - scales[-1]) <= MERGE_TOL * max(1.0, c.scale):
                changes[-1] += c.count_change
            else:
                scales.append(c.scale)
                changes.append(c.count_change)
        start = self.unstable_at_zero - self.marginal_at_zero + self.entering_at_zero
        counts = [start]
        for ch in changes:
            counts.append(counts[-1] + ch)
        return tuple(scales), tuple(counts)


def _eig_batch(b: np.ndarray, db: np.ndarray):
    """Eigenvalues (K, N) and their theta-derivatives (K, N) of a stack of B(theta)."""
    mu, vec = np.linalg.eig(b)
    try:
        left = np.linalg.inv(vec)
    except np.linalg.LinAlgError:
        left = np.linalg.pinv(vec)
    dmu = np.einsum("kij,kjl,kli->ki", left, db, vec)
    return mu, dmu


def _match(mu0, dmu0, mu1, h, scale):
    """Assign the eigenvalues mu1 to the tracks mu0 (predicted by mu0 + h dmu0).

    Returns the permutation and, per track, whether its assignment is ambiguous: a prediction
    error above a quarter of the distance to the next different eigenvalue."""
    pred = mu0 + h * dmu0
    cost = np.abs(pred[:, None] - mu1[None, :])
    _, perm = linear_sum_assignment(cost)
    err = cost[np.arange(mu0.size), perm]
    distinct = np.abs(mu1[None, :] - mu1[perm][:, None]) > CLUSTER_TOL * scale
    alt = np.where(distinct, cost, np.inf)
    nearest = alt.argmin(axis=1)
    ambiguous = err > 0.25 * alt[np.arange(mu0.size), nearest]
    return perm, ambiguous, nearest


def _hermite_brackets(t0, t1, r0, r1, d0, d1):
    """Sub-intervals of [t0, t1] where the cubic Hermite model of r (values r0, r1, slopes d0, d1)
    changes sign; each is (a, b) with a sign change expected between a and b."""
    h = t1 - t0
    if r0 == 0.0:
        return [(t0, t0)]
    # cubic c(x) on x in [0, 1]
    a3 = 2 * r0 - 2 * r1 + h * d0 + h * d1
    a2 = -3 * r0 + 3 * r1 - 2 * h * d0 - h * d1
    a1 = h * d0
    crit = [x.real for x in np.roots([3 * a3, 2 * a2, a1]) if abs(x.imag) < 1e-12 and 0 < x.real < 1] \
        if abs(a3) + abs(a2) > 0 else []
    pts = [0.0] + sorted(crit) + [1.0]
    vals = [r0] + [((a3 * x + a2) * x + a1) * x + r0 for x in sorted(crit)] + [r1]
    out = []
    for (xa, va), (xb, vb) in zip(zip(pts, vals), zip(pts[1:], vals[1:])):
        # opposite signs, or a zero at the end; the signs, not va * vb, which overflows at gains of 1e150
        if ((va < 0) != (vb < 0) and va != 0.0) or vb == 0.0:
            out.append((t0 + xa * h, t0 + xb * h))
    return out


def require_crossing_memory(system: DelaySystem) -> int:
    """Refuse (MemoryLimitExceeded) a crossing search whose dense N x N eigenproblems cannot fit
    even one phase per batch; returns the memory budget. Callers that do dense work of the same
    size first (a stability chart) ask before it."""
    return require_memory((CROSSING_MATRICES + CROSSING_MATRICES_PER_THETA) * 16.0 * system.size ** 2,
                          f"the crossing search's dense {system.size:,} x {system.size:,} eigenproblems")


@single_blas_thread()       # eigenproblems of a few dozen rows: one thread is faster
def imaginary_axis_crossings(system: DelaySystem, *, max_scale: float = 10.0, zero_multiplicity: int | None = None,
                             samples_per_turn: int = 16, max_refine: int = 5) -> CrossingSearch:
    """Every crossing of the imaginary axis by characteristic roots for 0 < s <= ``max_scale``.

    Parameters
    ----------
    system : DelaySystem
        At its own delays (s = 1).
    max_scale : float
        The largest delay scale searched (> 0).
    zero_multiplicity : int, optional
        Structural zero roots to project out (default: the system's declared ones).
    samples_per_turn : int
        Samples of theta per turn (2 pi) of the fastest phase theta tau_max; steps whose
        eigenvalue assignment is ambiguous are subdivided (4 sub-steps, up to ``max_refine`` times).

    A system whose M(p) is block triangular (several strongly connected components, e.g. a
    chain or a tree of agents) is searched block by block: the roots of det M are the union of
    the diagonal blocks' roots, and the eigenvalues of the whole B(theta) are those of the
    blocks' B_c(theta). Searched at once, identical blocks down a chain make one eigenvalue of
    B(theta) defective (a Jordan block of the chain's length m), which LAPACK resolves only to
    eps^(1/m): the crossings of one multiple root came out scattered by 1e-6..1e-4 in the scale,
    counted as separate crossings.

    Raises
    ------
    CrossingRefinementError
        A detected crossing does not refine to a singular M(j omega; s).
    """
    max_scale = float(max_scale)
    if not math.isfinite(max_scale) or max_scale <= 0:
        raise ValueError(f"max_scale must be a finite number > 0, got {max_scale}")
    m = system.zero_multiplicity if zero_multiplicity is None else zero_multiplicity
    if m is None and system.is_network:
        m = system.zero_root.multiplicity
    m = int(m or 0)
    # the search is dense: refused before the first N x N allocation when even one phase per
    # batch would not fit, and its batches shrink to what the budget holds
    matrix = 16.0 * system.size ** 2
    budget = require_crossing_memory(system)
    parts = _diagonal_blocks(system, m)
    if parts is not None:
        return _blockwise_crossings(parts, max_scale=max_scale, samples_per_turn=samples_per_turn,
                                    max_refine=max_refine)
    spare = budget - CROSSING_MATRICES * matrix
    batch = int(max(1, min(SWEEP_BATCH, spare // (CROSSING_MATRICES_PER_THETA * matrix))))
    basis = _complement(structural_subspace(system, m), system.size)
    deflated = m if basis is not None else 0
    rho = frequency_bound(system)
    scale = max(1.0, rho)
    # s = 0: the ODE x' = B(0) x
    b0, db0 = _phase_matrices(system, np.array([0.0]), basis)
    mu0, dmu0 = _eig_batch(b0, db0)
    mu0 = mu0[0]
    if basis is None and m:
        mu0 = mu0[np.argsort(np.abs(mu0))[m:]]             # the structural zeros, not projected out
    on_axis = np.abs(mu0.real) <= 1e3 * np.finfo(float).eps * scale
    unstable0 = int(np.sum((mu0.real > 0) | on_axis))
    marginal = int(np.sum(on_axis))
    entering = 0
    for lam in mu0[on_axis]:
        if lam.imag != 0:
            rates = _rates(system, complex(lam), 0.0, 1)
            entering += int(rates[0].real > 0)
    tau_max = system.tau_max
    if tau_max == 0.0 or system.num_entries == 0:
        return CrossingSearch(crossings=(), unstable_at_zero=unstable0, marginal_at_zero=marginal,
                              entering_at_zero=entering, max_scale=max_scale, frequency_bound=rho,
                              theta_max=0.0, period=None, samples=1, deflated=deflated)
    theta_full = max_scale * rho
    period = _delay_period(system.delays)
    theta_max = min(theta_full, period) if period is not None else theta_full
    step = 2 * math.pi / (samples_per_turn * tau_max)
    if not theta_max / step <= MAX_SWEEP_SAMPLES:
        raise ScaleRangeTooLarge(f"delay scales up to {max_scale:g} need a sweep of theta = s omega over "
                                 f"[0, {theta_max:.4g}], {theta_max / step:.3g} eigenproblems (the delays have no "
                                 f"common period to stop at one); at most {MAX_SWEEP_SAMPLES:,}: ask for a smaller "
                                 "scale range")
    count = max(2, int(math.ceil(theta_max / step)) + 1)
    thetas = np.linspace(0.0, theta_max, count)
    mu, dmu = _sample(system, thetas, basis, batch)
    samples = thetas.size
    floor = 1e-7 * scale
    for _ in range(max_refine):
        bad = []
        for k in range(1, thetas.size):
            h = thetas[k] - thetas[k - 1]
            perm, ambiguous, nearest = _match(mu[k - 1], dmu[k - 1], mu[k], h, scale)
            if not np.any(ambiguous):
                continue
            # a wrong assignment matters only when one of the eigenvalues it could swap may cross:
            # the track's start, the alternative, or the eigenvalue it was given (which the crossing
            # test below reads as the track's end, in the upper half-plane while the start is not)
            reach = 2.0 * h * np.abs(dmu[k - 1]) + CLUSTER_TOL * scale
            cand, given = mu[k][nearest], mu[k][perm]
            risky = ambiguous & ((np.abs(mu[k - 1].real) <= reach) | (np.abs(cand.real) <= reach)
                                 | (np.abs(given.real) <= reach))
            risky &= (_may_cross(mu[k - 1], thetas[k], max_scale, floor) | _may_cross(cand, thetas[k], max_scale, floor)
                      | _may_cross(given, thetas[k], max_scale, floor))
            if np.any(risky):
                bad.append(k)
        if not bad:
            break
        extra = np.concatenate([thetas[k - 1] + (thetas[k] - thetas[k - 1]) * np.array([0.25, 0.5, 0.75])
                                for k in bad])
        mu_x, dmu_x = _sample(system, extra, basis, batch)
        samples += extra.size
        order = np.argsort(np.concatenate([thetas, extra]), kind="stable")
        thetas = np.concatenate([thetas, extra])[order]
        mu, dmu = np.concatenate([mu, mu_x])[order], np.concatenate([dmu, dmu_x])[order]
    # tracks: reorder every sample to follow the previous one
    for k in range(1, thetas.size):
        perm, _, _ = _match(mu[k - 1], dmu[k - 1], mu[k], thetas[k] - thetas[k - 1], scale)
        mu[k], dmu[k] = mu[k][perm], dmu[k][perm]
    found: list[tuple[float, complex]] = []
    for k in range(1, thetas.size):
        t0, t1 = thetas[k - 1], thetas[k]
        r0, r1 = mu[k - 1].real, mu[k].real
        d0, d1 = dmu[k - 1].real, dmu[k].real
        # a crossing needs omega = Im mu > 0 and s = theta / omega <= max_scale
        near = np.flatnonzero((_may_cross(mu[k - 1], t0, max_scale, floor) | _may_cross(mu[k], t0, max_scale, floor))
                              & ((np.sign(r0) != np.sign(r1)) | (np.abs(r0) < (t1 - t0) * (np.abs(d0) + np.abs(d1)))))
        for i in near:
            for a, b in _hermite_brackets(t0, t1, r0[i], r1[i], d0[i], d1[i]):
                hit = _refine(system, basis, (t0, t1), (mu[k - 1][i], mu[k][i]), (dmu[k - 1][i], dmu[k][i]),
                              (a, b), scale)
                if hit is not None and hit[1].imag > floor:
                    found.append(hit)
    crossings = _crossings(system, basis, found, max_scale, period, scale)
    return CrossingSearch(crossings=crossings, unstable_at_zero=unstable0, marginal_at_zero=marginal,
                          entering_at_zero=entering, max_scale=max_scale, frequency_bound=rho,
                          theta_max=float(theta_max), period=period, samples=samples, deflated=deflated)


def _diagonal_blocks(system: DelaySystem, zeros: int) -> list[tuple[DelaySystem, int]] | None:
    """The diagonal blocks of M(p) (strongly connected components, :attr:`DelaySystem.components`)
    with their zero-root orders, when there are several and their orders add up to ``zeros``;
    None otherwise (the whole system is then searched at once)."""
    from .spectrum import ZeroMultiplicityError
    if len(system.components) < 2:
        return None
    try:
        comps = system.spectral_components
    except ZeroMultiplicityError:
        return None
    orders = [c.zero_multiplicity for c in comps]
    if any(z is None for z in orders) or sum(orders) != zeros:
        return None
    return [(system.subsystem(c.states, zero_multiplicity=int(c.zero_multiplicity)), int(c.zero_multiplicity))
            for c in comps]


def _blockwise_crossings(parts, *, max_scale, samples_per_turn, max_refine) -> CrossingSearch:
    """One :class:`CrossingSearch` from the searches of the diagonal blocks ``parts``.

    Identical blocks (a chain of equal links) are searched once: their crossings are the same
    numbers, kept as one crossing of the summed multiplicity. An undelayed block whose roots are
    all its zero roots (M_c(p) = p I: an agent that hears nobody) has nothing to cross and is
    left out."""
    done: dict[bytes, list] = {}
    for sub, zeros in parts:
        if sub.num_entries == 0 and sub.size == zeros:
            continue
        key = b"|".join([np.int64(zeros).tobytes(), sub.diagonal.tobytes(), sub.rows.tobytes(), sub.cols.tobytes(),
                         sub.values.tobytes(), sub.delays.tobytes()])
        if key in done:
            done[key][1] += 1
        else:
            done[key] = [imaginary_axis_crossings(sub, max_scale=max_scale, zero_multiplicity=zeros,
                                                  samples_per_turn=samples_per_turn, max_refine=max_refine), 1]
    searches = list(done.values())
    found = sorted(((c, copies) for search, copies in searches for c in search.crossings),
                   key=lambda item: (item[0].theta, item[0].frequency))
    # one root of several blocks (equal links on different branches) crosses once: blocks whose
    # crossings agree within CLUSTER_TOL are one crossing, as the tracks of one search are (kept in
    # theta order, so only the last few kept can be that close: no quadratic scan of 10^5)
    crossings: list[Crossing] = []
    for c, copies in found:
        reach = CLUSTER_TOL * max(1.0, c.theta)
        same = None
        for k in range(len(crossings) - 1, -1, -1):
            if crossings[k].theta < c.theta - reach:
                break
            if abs(crossings[k].frequency - c.frequency) <= CLUSTER_TOL * max(1.0, c.frequency):
                same = k
                break
        if same is None:
            crossings.append(Crossing(scale=c.scale, frequency=c.frequency, theta=c.theta,
                                      multiplicity=c.multiplicity * copies, rates=c.rates * copies,
                                      count_change=c.count_change * copies, residual=c.residual))
        else:
            kept = crossings[same]
            crossings[same] = Crossing(scale=kept.scale, frequency=kept.frequency, theta=kept.theta,
                                       multiplicity=kept.multiplicity + c.multiplicity * copies,
                                       rates=kept.rates + c.rates * copies,
                                       count_change=kept.count_change + c.count_change * copies,
                                       residual=max(kept.residual, c.residual))
    periods = [sr.period for sr, _ in searches if sr.theta_max > 0]
    # the period reported only when every delayed block stopped its sweep at its own period
    whole_periods = all(sr.period is not None and sr.period <= sr.theta_max * (1 + 1e-12)
                        for sr, _ in searches if sr.theta_max > 0)
    return CrossingSearch(
        crossings=tuple(sorted(crossings, key=lambda c: (c.scale, c.frequency))),
        unstable_at_zero=sum(sr.unstable_at_zero * k for sr, k in searches),
        marginal_at_zero=sum(sr.marginal_at_zero * k for sr, k in searches),
        entering_at_zero=sum(sr.entering_at_zero * k for sr, k in searches),
        max_scale=max_scale, frequency_bound=max((sr.frequency_bound for sr, _ in searches), default=0.0),
        theta_max=max((sr.theta_max for sr, _ in searches), default=0.0),
        period=max(periods) if periods and whole_periods else None,
        samples=sum(sr.samples for sr, _ in searches), deflated=sum(sr.deflated * k for sr, k in searches),
        blocks=len(parts))


def _may_cross(mu, theta, max_scale, floor):
    """Eigenvalues whose crossing, if any near theta, would have omega > floor and s <= max_scale
    (with 25 % slack for the motion within a step)."""
    with np.errstate(over="ignore"):          # a huge max_scale: inf compares as it should
        return (mu.imag > floor) & (theta <= 1.25 * max_scale * mu.imag)


def _sample(system, thetas, basis, chunk: int = SWEEP_BATCH):
    mus, dmus = [], []
    for s in range(0, thetas.size, chunk):
        b, db = _phase_matrices(system, thetas[s:s + chunk], basis)
        mu, dmu = _eig_batch(b, db)
        mus.append(mu)
        dmus.append(dmu)
    return np.concatenate(mus), np.concatenate(dmus)


def _refine(system, basis, ends, mus, dmus, bracket, scale):
    """Brent on Re mu(theta) inside ``bracket``, mu the eigenvalue of B(theta) nearest the track's
    Hermite model; returns (theta, mu) or None when the model's sign change is not real."""
    (t0, t1), (m0, m1), (g0, g1) = ends, mus, dmus
    h = t1 - t0

    def model(t):
        x = (t - t0) / h
        h00, h10, h01, h11 = 2 * x**3 - 3 * x**2 + 1, x**3 - 2 * x**2 + x, -2 * x**3 + 3 * x**2, x**3 - x**2
        return h00 * m0 + h10 * h * g0 + h01 * m1 + h11 * h * g1

    def pick(t):
        return _nearest_eigenvalue(system, basis, t, model(t))

    a, b = bracket
    fa = m0.real if a == t0 else pick(a).real
    fb = m1.real if b == t1 else pick(b).real
    if fa == 0.0:
        return (a, m0 if a == t0 else pick(a))
    if fa * fb > 0:
        # the model's dip was not confirmed at its extremum: look closer before giving up
        grid = np.linspace(a, b, 17)
        vals = np.array([pick(t).real for t in grid])
        change = np.flatnonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))
        if change.size == 0:
            return None
        a, b = grid[change[0]], grid[change[0] + 1]
    theta, mu = _real_part_zero(system, basis, (a, b), model)
    if abs(mu.real) <= 1e-6 * scale:
        return theta, mu
    # the sign change was the model's pick jumping between eigenvalues (near a repeated pair, the
    # Hermite model of a poorly sampled track lies between two): follow the eigenvalues
    # continuously through the bracket instead, from either end
    hit, closest = _retracked(system, basis, (a, b), model, scale)
    if hit is not None:
        return hit
    if closest > 1e-6 * scale:
        return None          # no eigenvalue followed through the bracket changes sign there
    raise CrossingRefinementError(theta, mu.imag, abs(mu.real) / scale)


#: Points of the fine grid on which :func:`_retracked` follows eigenvalues through a bracket.
RETRACK_POINTS = 65


def _nearest_eigenvalue(system, basis, theta, target):
    """The eigenvalue of B(theta) (projected on ``basis``) nearest ``target``."""
    b, _ = _phase_matrices(system, np.array([theta]), basis)
    ev = np.linalg.eigvals(b[0])
    return ev[np.argmin(np.abs(ev - target))]


def _real_part_zero(system, basis, bracket, guide):
    """Brent on Re mu(theta) in ``bracket``, mu the eigenvalue nearest ``guide(theta)``: (theta, mu)."""
    lo, hi = bracket

    def follow(t):
        return _nearest_eigenvalue(system, basis, t, guide(t))
    theta = brentq(lambda t: follow(t).real, lo, hi, xtol=4 * np.finfo(float).eps * max(1.0, abs(lo)),
                   rtol=4 * np.finfo(float).eps, maxiter=200)
    return float(theta), complex(follow(theta))


def _retracked(system, basis, bracket, model, scale):
    """A crossing in ``bracket`` found on eigenvalues followed continuously (each step to the
    nearest eigenvalue) from the model's pick at either end: ``((theta, mu) or None, the least
    |Re mu| seen where a followed eigenvalue's real part changes sign, inf when none does)``."""
    grid = np.linspace(bracket[0], bracket[1], RETRACK_POINTS)
    b, _ = _phase_matrices(system, grid, basis)
    evs = np.linalg.eigvals(b)
    closest = np.inf
    for order in (np.arange(grid.size), np.arange(grid.size)[::-1]):
        track = np.empty(grid.size, dtype=complex)
        previous = model(grid[order[0]])
        for i in order:
            track[i] = previous = evs[i][np.argmin(np.abs(evs[i] - previous))]
        for i in np.flatnonzero(np.sign(track.real[:-1]) != np.sign(track.real[1:])):
            lo, hi, z0, z1 = grid[i], grid[i + 1], track[i], track[i + 1]
            theta, mu = _real_part_zero(system, basis, (lo, hi),
                                        lambda t, lo=lo, hi=hi, z0=z0, z1=z1: z0 + (z1 - z0) * (t - lo) / (hi - lo))
            if abs(mu.real) <= 1e-6 * scale:
                return (theta, mu), abs(mu.real)
            closest = min(closest, abs(mu.real))
    return None, closest


def _crossings(system, basis, found, max_scale, period, scale) -> tuple[Crossing, ...]:
    """Crossings from refined (theta, mu): periodic images, dedupe, multiplicity, directions."""
    if period is not None:
        copies = sum(max(0.0, (max_scale * float(mu.imag) - float(theta)) / period) + 1.0 for theta, mu in found)
        if copies > MAX_CROSSINGS:
            many = f"about {copies:.3g}" if math.isfinite(copies) else "unboundedly many"
            raise ScaleRangeTooLarge(f"delay scales up to {max_scale:g} hold {many} imaginary-axis crossings (each "
                                     f"recurs every {period:g} / omega in the scale); at most {MAX_CROSSINGS:,} are "
                                     "resolved: ask for a smaller scale range")
    candidates = []
    for theta, mu in found:
        omega = mu.imag
        thetas = [theta]
        if period is not None:
            m = 1
            while (theta + m * period) / omega <= max_scale * (1 + 1e-12):
                thetas.append(theta + m * period)
                m += 1
        for t in thetas:
            if t / omega <= max_scale * (1 + 1e-12) and t > 0:
                candidates.append((t, omega))
    candidates.sort(key=lambda c: (c[0] / c[1], c[1]))
    # One multiple crossing is found once per eigenvalue track through it, each refined to a
    # slightly different (theta, omega): an m-fold eigenvalue moves by eps^(1/m) under rounding,
    # 5e-8 relative for the triple crossings of the paper's graph. The multiplicity below counts
    # every eigenvalue within CLUSTER_TOL of j omega, so candidates within that tolerance of one
    # kept are the same crossing (keeping them doubled the unstable count per copy).
    # (the kept ones are looked up by theta in sorted order: a scan of all of them was quadratic,
    # hours for the 10^5 crossings of delays of hours)
    cand_t = np.array([c[0] for c in candidates], dtype=float)
    cand_w = np.array([c[1] for c in candidates], dtype=float)
    by_t = np.argsort(cand_t, kind="stable")
    sorted_t = cand_t[by_t]
    kept = np.zeros(len(candidates), dtype=bool)
    for i in range(len(candidates)):
        t, omega = cand_t[i], cand_w[i]
        reach = CLUSTER_TOL * max(1.0, t)
        near = by_t[np.searchsorted(sorted_t, t - reach, "left"):np.searchsorted(sorted_t, t + reach, "right")]
        near = near[kept[near]]
        if near.size and np.any(np.abs(omega - cand_w[near]) <= CLUSTER_TOL * max(1.0, omega)):
            continue
        kept[i] = True
    unique = [candidates[i] for i in np.flatnonzero(kept)]
    out = []
    for t, omega in unique:
        b, _ = _phase_matrices(system, np.array([t]), basis)
        ev = np.linalg.eigvals(b[0])
        mult = int(np.sum(np.abs(ev - 1j * omega) <= CLUSTER_TOL * max(1.0, omega)))
        mult = max(mult, 1)
        s = t / omega
        rates = _rates(system, 1j * omega, s, mult)
        change = 2 * int(sum(np.sign(r.real) if abs(r.real) > 1e-9 * max(abs(r), 1e-300) else 0 for r in rates))
        full, _ = _phase_matrices(system, np.array([t]), None)
        sv = np.linalg.svd(1j * omega * np.eye(system.size) - full[0], compute_uv=False)
        residual = float(sv[-1] / (omega + frequency_bound(system)))
        if residual > CROSSING_RESIDUAL:
            raise CrossingRefinementError(t, omega, residual)
        out.append(Crossing(scale=float(s), frequency=float(omega), theta=float(t), multiplicity=mult,
                            rates=tuple(complex(r) for r in rates), count_change=change, residual=residual))
    return tuple(sorted(out, key=lambda c: (c.scale, c.frequency)))


def _rates(system: DelaySystem, p: complex, s: float, mult: int) -> np.ndarray:
    """dp/ds of the ``mult`` roots at p of M(p; s) (first-order perturbation of the null space)."""
    n = system.size
    expo = system.values * np.exp(-s * system.delays * p)
    m = p * np.eye(n, dtype=complex) - np.diag(system.diagonal)
    np.subtract.at(m, (system.rows, system.cols), expo)
    mp = np.eye(n, dtype=complex)
    np.add.at(mp, (system.rows, system.cols), s * system.delays * expo)
    ms = np.zeros((n, n), dtype=complex)
    np.add.at(ms, (system.rows, system.cols), system.delays * p * expo)
    u, _, vh = np.linalg.svd(m)
    right, left = vh[-mult:].conj().T, u[:, -mult:]
    g = left.conj().T @ mp @ right
    h = left.conj().T @ ms @ right
    return np.linalg.eigvals(-np.linalg.solve(g, h))


# ------------------------------------------------------------------------------ margins
@dataclass(frozen=True)
class Verification:
    """One independent check of the crossing count.

    ``method`` says what was compared: the number of nonstructural roots with Re >= 0 among
    :func:`rightmost_roots`, or the sign of their spectral abscissa (``found`` 1 when >= 0);
    ``expected`` is what the crossings predict at ``scale``."""

    scale: float
    method: str
    expected: int
    found: int
    detail: str = ""

    @property
    def passed(self) -> bool:
        return self.expected == self.found


@dataclass(frozen=True)
class DelayMargin:
    """The delay-scale margin of a closed loop (module docstring).

    Attributes
    ----------
    protocol : str or None
        The protocol's kind (None for a bare DelaySystem).
    delay_independent : bool
        Proven stable for every delay (``proof`` says how); never from a search alone.
    proof : str or None
        The certificate, in words, when ``delay_independent``.
    delay_scale_margin : float or None
        s*: consensus for every s in [0, s*), not at s*. None when delay-independent, when
        unstable at s = 0, or when no loss occurs up to ``max_scale`` (``margin_beyond``).
    margin_beyond : bool
        Stable at zero and no loss of consensus up to ``max_scale`` without a proof.
    margin_seconds : float or None
        s* times the common delay when every delay is equal.
    crossing_frequency : float or None
        omega (rad/s) of the roots that reach the imaginary axis at s*.
    stable_at_zero : bool
        The delay-free closed loop (s = 0) keeps consensus.
    stable_intervals : tuple of (float, float)
        Scale intervals [lo, hi] of consensus, up to ``max_scale`` (open at crossings).
    consensus_at_nominal : bool
        Consensus at the system's own delays (s = 1).
    crossings : tuple of Crossing
    unstable_counts : tuple of int
        Right half-plane roots on each interval between the distinct crossing scales.
    breakpoints : tuple of float
        The distinct crossing scales.
    max_scale : float
    method : str
    verification : tuple of Verification
    search : CrossingSearch or None
    structural_zeros, consensus_zeros : int
    system : DelaySystem
        The closed loop, at its own delays (s = 1).
    """

    protocol: str | None
    delay_independent: bool
    proof: str | None
    delay_scale_margin: float | None
    margin_beyond: bool
    margin_seconds: float | None
    crossing_frequency: float | None
    stable_at_zero: bool
    stable_intervals: tuple[tuple[float, float], ...]
    consensus_at_nominal: bool
    crossings: tuple[Crossing, ...]
    unstable_counts: tuple[int, ...]
    breakpoints: tuple[float, ...]
    max_scale: float
    method: str
    verification: tuple[Verification, ...]
    search: CrossingSearch | None
    structural_zeros: int
    consensus_zeros: int
    system: DelaySystem = field(repr=False)

    def stable_at(self, scale: float) -> bool:
        """Consensus at delay scale ``scale`` (must lie within the computed range)."""
        return any(lo <= scale < hi or (scale == hi == self.max_scale and lo < hi)
                   for lo, hi in self.stable_intervals) and not any(
            abs(scale - b) <= 1e-12 * max(1.0, b) for b in self.breakpoints)

    def to_dict(self) -> dict:
        """The JSON object of ``delaycons margin --json``."""
        return {"protocol": self.protocol, "delay_independent": self.delay_independent, "proof": self.proof,
                "delay_scale_margin": self.delay_scale_margin, "margin_beyond_max_scale": self.margin_beyond,
                "margin_seconds": self.margin_seconds, "crossing_frequency": self.crossing_frequency,
                "stable_at_zero": self.stable_at_zero,
                "stable_intervals": [[lo, hi] for lo, hi in self.stable_intervals],
                "consensus_at_nominal_delays": self.consensus_at_nominal, "max_scale": self.max_scale,
                "method": self.method, "structural_zeros": self.structural_zeros,
                "consensus_zeros": self.consensus_zeros,
                "crossings": [c.as_dict() for c in self.crossings],
                "unstable_counts": list(self.unstable_counts), "breakpoints": list(self.breakpoints),
                "verification": [{"scale": v.scale, "method": v.method, "expected": v.expected,
                                  "found": v.found, "passed": v.passed, "detail": v.detail}
                                 for v in self.verification]}


def delay_independence(loop: ClosedLoop | DelaySystem) -> tuple[bool, str]:
    """(proven, reason): every diagonal block of the closed loop has the Gershgorin certificate
    (no root in Re p >= 0 but p = 0, for all delays) and the zero roots are those of consensus."""
    from .spectrum import delay_independent_certificate
    blocks = loop.blocks if isinstance(loop, ClosedLoop) else (loop,)
    if isinstance(loop, ClosedLoop) and not loop.structure_allows_consensus:
        return False, (f"{loop.structural_zeros} structural zero roots, consensus keeps {loop.consensus_zeros} "
                       "(no spanning tree)")
    reasons = []
    for block in blocks:
        cert = delay_independent_certificate(block)
        if not cert.holds:
            return False, f"{block.name}: {cert.offending}"
        reasons.append(block.name)
    return True, "Gershgorin certificate (strict diagonal dominance on Re p >= 0, p != 0, any delays) of " + \
        "; ".join(reasons)


@single_blas_thread()
def delay_margin(loop: ClosedLoop | DelaySystem, *, max_scale: float = 10.0, verify: bool = True,
                 samples_per_turn: int = 16) -> DelayMargin:
    """The delay-scale margin s* of a closed loop, its stable intervals and crossings.

    Parameters
    ----------
    loop : ClosedLoop or DelaySystem
        A protocol's closed loop (:mod:`analysis.protocols`), or any delay system whose declared
        ``zero_multiplicity`` are the zero roots consensus keeps.
    max_scale : float
        Scales searched: [0, max(max_scale, 1)] (s = 1 always, to decide the nominal delays).
    verify : bool
        Check the crossings against :func:`rightmost_roots` at s*(1 -+ VERIFY_STEP) and inside
        the stable intervals, their neighbours and the interval of s = 1.
    samples_per_turn : int
        See :func:`imaginary_axis_crossings`.

    Raises
    ------
    MarginVerificationError
        An independent check disagrees with the crossings.
    CrossingRefinementError
    """
    max_scale = float(max_scale)
    if not math.isfinite(max_scale) or max_scale <= 0:
        raise ValueError(f"max_scale must be a finite number > 0, got {max_scale}")
    if isinstance(loop, ClosedLoop):
        system, kind = loop.system, loop.protocol.kind
        structural, consensus = loop.structural_zeros, loop.consensus_zeros
        uniform = loop.uniform_delay
    else:
        system, kind = loop, None
        structural = consensus = int(system.zero_multiplicity or 0)
        delayed = system.delays[system.delays > 0]
        uniform = float(delayed[0]) if delayed.size and np.all(delayed == delayed[0]) else None
    common = dict(protocol=kind, max_scale=max_scale, structural_zeros=structural, consensus_zeros=consensus,
                  system=system)
    proven, reason = delay_independence(loop)
    if structural != consensus:
        return DelayMargin(delay_independent=False, proof=None, delay_scale_margin=None, margin_beyond=False,
                           margin_seconds=None, crossing_frequency=None, stable_at_zero=False, stable_intervals=(),
                           consensus_at_nominal=False, crossings=(), unstable_counts=(), breakpoints=(),
                           method=f"structure: {reason}", verification=(), search=None, **common)
    if proven:
        return DelayMargin(delay_independent=True, proof=reason, delay_scale_margin=None, margin_beyond=False,
                           margin_seconds=None, crossing_frequency=None, stable_at_zero=True,
                           stable_intervals=((0.0, max_scale),), consensus_at_nominal=True, crossings=(),
                           unstable_counts=(0,), breakpoints=(), method=f"delay-independent: {reason}",
                           verification=(), search=None, **common)
    reach = max(max_scale, 1.0)
    search = imaginary_axis_crossings(system, max_scale=reach, zero_multiplicity=structural,
                                      samples_per_turn=samples_per_turn)
    breakpoints, counts = search.unstable_counts()
    if min(counts) < 0:
        raise MarginVerificationError(f"crossing directions give {min(counts)} unstable roots on an interval")
    edges = (0.0,) + breakpoints + (reach,)
    stable_zero = search.unstable_at_zero == 0
    intervals = []
    for j, n_unstable in enumerate(counts):
        lo, hi = edges[j], min(edges[j + 1], max_scale)
        if n_unstable == 0 and lo < max_scale and hi > lo:
            intervals.append((float(lo), float(hi)))
    margin = crossing = None
    beyond = False
    if stable_zero:
        if breakpoints and breakpoints[0] <= max_scale:
            margin = float(breakpoints[0])
            first = [c for c in search.crossings if abs(c.scale - margin) <= 1e-10 * max(1.0, margin)]
            entering = [c for c in first if c.count_change > 0] or first
            crossing = float(entering[0].frequency)
        else:
            beyond = True
    nominal_j = int(np.searchsorted(np.asarray(breakpoints), 1.0, side="right"))
    on_crossing = any(abs(b - 1.0) <= 1e-12 for b in breakpoints)
    nominal = counts[nominal_j] == 0 and not on_crossing
    method = ("imaginary-axis crossings: eigenvalues of B(theta) = A0 + sum A_e exp(-j theta tau_e) swept over "
              f"theta = s omega in [0, {search.theta_max:.4g}]"
              + (" (one period 2 pi / h of the commensurate delays)" if search.period is not None
                 and search.period <= search.theta_max * (1 + 1e-12) else "")
              + f", {search.samples} eigenproblems"
              + (f" over the {search.blocks} diagonal blocks of M(p)" if search.blocks > 1 else "")
              + ", Brent-refined; directions from dp/ds at j omega")
    checks: tuple[Verification, ...] = ()
    if verify:
        checks = _verify(system, search, breakpoints, counts, margin, crossing, reach, max_scale)
        bad = [v for v in checks if not v.passed]
        if bad:
            v = bad[0]
            raise MarginVerificationError(f"at delay scale {v.scale:.6g}: {v.method} finds {v.found}, the "
                                          f"crossings predict {v.expected} ({v.detail})")
        method += "; checked by rightmost roots either side of s* and inside the intervals"
    return DelayMargin(delay_independent=False, proof=None, delay_scale_margin=margin, margin_beyond=beyond,
                       margin_seconds=None if margin is None or uniform is None else margin * uniform,
                       crossing_frequency=crossing, stable_at_zero=stable_zero,
                       stable_intervals=tuple(intervals), consensus_at_nominal=bool(nominal),
                       crossings=search.crossings, unstable_counts=counts, breakpoints=breakpoints,
                       method=method, verification=checks, search=search, **common)


def _verify(system, search, breakpoints, counts, margin, omega, reach, max_scale) -> tuple[Verification, ...]:
    """Rightmost roots just before and after s* (the root near j omega* must change side) and in
    every stable interval, its neighbours and the interval of s = 1: the number of right
    half-plane roots when the crossings predict a few (<= COUNT_CHECK_LIMIT), else whether any."""
    out = []
    if margin is not None:
        for sign in (-1, 1):
            s = margin * (1 + sign * VERIFY_STEP)
            res = _roots(scaled(system, s), 8)
            near = res.roots[np.argmin(np.abs(res.roots - 1j * omega))]
            out.append(Verification(scale=s, method="rightmost_roots: sign of the spectral abscissa",
                                    expected=0 if sign < 0 else 1, found=int(res.spectral_abscissa >= 0),
                                    detail=f"spectral abscissa {res.spectral_abscissa:.3e}, root near j omega* "
                                           f"{near.real:.3e}{near.imag:+.6f}j"))
    edges = (0.0,) + breakpoints + (reach,)
    wanted = set()
    for j, c in enumerate(counts):
        if c == 0:
            wanted.update({j - 1, j, j + 1})
        if edges[j] <= 1.0 < edges[j + 1]:
            wanted.add(j)
    for j in sorted(w for w in wanted if 0 <= w < len(counts)):
        lo, hi = edges[j], edges[j + 1]
        mid = 0.5 * (lo + hi)
        if mid <= 0 or lo >= reach:
            continue
        expected = int(counts[j])
        if expected <= COUNT_CHECK_LIMIT:
            k = expected + 4
            res = _roots(scaled(system, mid), k)
            while res.roots.real.min() >= 0 and k < 4 * COUNT_CHECK_LIMIT:
                k *= 2
                res = _roots(scaled(system, mid), k)
            unstable = (res.roots.real >= 0) & (res.roots != 0)
            found = int(np.sum(res.multiplicities[unstable]))
            out.append(Verification(scale=float(mid), method="rightmost_roots: roots with Re >= 0", expected=expected,
                                    found=found, detail=f"spectral abscissa {res.spectral_abscissa:.3e}"))
        else:
            res = _roots(scaled(system, mid), 4)
            out.append(Verification(scale=float(mid), method="rightmost_roots: sign of the spectral abscissa",
                                    expected=1, found=int(res.spectral_abscissa >= 0),
                                    detail=f"{expected} roots predicted in Re >= 0; spectral abscissa "
                                           f"{res.spectral_abscissa:.3e}"))
    return tuple(out)


#: Up to this many predicted right half-plane roots the verification compares counts.
COUNT_CHECK_LIMIT = 8


def _roots(system: DelaySystem, k: int):
    from .spectrum import SpectrumIncompleteError, rightmost_roots
    try:
        return rightmost_roots(system, k=k)
    except SpectrumIncompleteError:
        # the validating argument count can miss roots close to its line; the collocation and
        # Newton steps stand on their own, and the check compares them with the crossings
        return rightmost_roots(system, k=k, validate=False)
