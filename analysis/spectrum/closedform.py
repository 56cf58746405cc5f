"""Closed-form roots of the blocks whose determinant is a product of scalar delay equations.

A "lambert" component (:mod:`.structure`) has M_c(p) = (p - d) I - e^{-tau p} A, one delay tau > 0
and a uniform diagonal d. Triangularising A (Schur) gives det M_c(p) = prod_j (p - d - mu_j
e^{-tau p}) over the eigenvalues mu_j of A with their algebraic multiplicities, and each factor's
roots are, for mu_j != 0,

    p = d + W_l(tau mu_j e^{-d tau}) / tau,        l in Z,

(Lambert W: tau (p - d) e^{tau (p - d)} = tau mu_j e^{-d tau}). The directed ring and every
circulant network with one delay are the textbook cases; a scalar DDE x' = d x + a x(t - tau) is
the case N_c = 1.

Completeness right of a line is a bound on the branch index: a root with Re p >= x has
|W| = tau |p - d| = tau |mu| e^{-tau Re p} <= tau |mu| e^{-tau x}, while the branch W_l has
|Im W_l| > (2 |l| - 2) pi for |l| >= 1 (its range lies in the strip (2l - 2) pi < Im W < (2l + 1)
pi for l >= 1, mirrored for l <= -1; Corless et al., Adv. Comput. Math. 5 (1996) 329-359). So
every root of branch |l| >= l0 >= 2 has Re p <= -log((2 l0 - 2) pi / (tau |mu|)) / tau, and
sharper, since |p - d| >= hypot(Re p - d, Im p), left of the zero of a decreasing function
(:func:`branch_bound`). Where z = tau mu e^{-d tau} overflows, p is taken from
W + log W = log z + 2 pi i l without forming d + W / tau, whose two terms cancel next to the axis.
"""
from __future__ import annotations

import numpy as np

from .structure import Component, ZeroMultiplicityError, _single_linkage

__all__ = ["LAMBERT_MAX_ROOTS", "LambertBranchError", "branch_bound", "lambert_component_roots", "newton_error",
           "ode_component_roots", "zero_root_index"]

#: Most roots a block's branches are enumerated to (branches times mu_j): the rightmost roots of
#: a block with strong coupling on a long delay are certified only once the branch bound falls
#: below them, after up to about tau |mu| / pi branches; 2^18 covers tau |mu| up to ~10^5 in about
#: a second, and a longer delay fails fast.
LAMBERT_MAX_ROOTS = 2**18


class LambertBranchError(ArithmeticError):
    """A block's Lambert-W branches cannot certify its rightmost roots: neighbouring branches
    are closer than float64 tells apart, a root lies within its rounding of the imaginary axis,
    or more branches would be needed than :data:`LAMBERT_MAX_ROOTS` allows."""


def branch_bound(mu_abs: np.ndarray, tau: float, l0: int, diagonal: float | None = None) -> np.ndarray:
    """Upper bound on Re p over the branches |l| >= l0 (>= 2) of p - d - mu e^{-tau p} = 0.

    Such a root has |Im p| > Y = (2 l0 - 2) pi / tau and |p - d| = |mu| e^{-tau Re p} (the
    exponent carries p, not p - d). From |p - d| >= |Im p| alone, Re p < -log(Y / |mu|) / tau.
    With the ``diagonal`` d, |p - d| >= hypot(Re p - d, Y) sharpens it: Re p <= r*, the zero of

        f(r) = log |mu| - tau r - log hypot(r - d, Y),

    which decreases (f' <= -tau + 1 / (2 Y) < 0 for l0 >= 2) from f > 0 far left to f <= 0 at the
    plain bound. On long delays (tau |d| >> 2 pi) the roots next to the axis have |Im p| << |d|;
    the plain bound passes them only at l0 ~ tau |d| / (2 pi) branches, the sharp one at a few.
    """
    mu_abs = np.maximum(np.asarray(mu_abs, dtype=float), np.finfo(float).tiny)
    y = (2.0 * l0 - 2.0) * np.pi / tau
    plain = -np.log(y / mu_abs) / tau
    if diagonal is None:
        return plain
    d = float(diagonal)
    log_mu = np.log(mu_abs)

    def f(r):
        return log_mu - tau * r - np.log(np.hypot(r - d, y))

    hi = plain.copy()                         # f(hi) <= 0
    step = np.maximum(np.abs(hi - d), 1.0 / tau)
    lo = np.minimum(hi, d) - step
    for _ in range(2100):                     # f(lo) > 0: f grows at least 0.9 tau per unit leftwards
        low = f(lo) <= 0.0
        if not np.any(low):
            break
        step = np.where(low, 2.0 * step, step)
        lo = np.where(low, np.minimum(hi, d) - step, lo)
    for _ in range(1100):                     # bisection down to adjacent floats
        mid = 0.5 * (lo + hi)
        moved = (mid > lo) & (mid < hi)
        if not np.any(moved):
            break
        right = f(mid) <= 0.0
        hi = np.where(moved & right, mid, hi)
        lo = np.where(moved & ~right, mid, lo)
    # f as computed is within 4 eps (|log mu| + tau |r| + |log hypot|) of the true f, whose slope
    # is below -0.9 tau: the true zero is at most that error / (0.9 tau) right of hi
    err = 8.0 * np.finfo(float).eps * (np.abs(log_mu) + tau * np.abs(hi) + np.abs(np.log(np.hypot(hi - d, y))) + 1.0)
    return np.minimum(plain, hi + err / tau)


def lambert_component_roots(comp: Component, *, k: int | None = None, line: float | None = None,
                            merge_tol: float) -> tuple[np.ndarray, np.ndarray, float]:
    """Roots of a "lambert" component, complete right of a bound, with multiplicities.

    Parameters
    ----------
    comp : Component
        kind "lambert".
    k : int, optional
        Enumerate branches until at least ``k`` distinct roots lie right of the bound.
    line : float, optional
        ... or until the bound lies left of ``line`` (both may be given).
    merge_tol : float
        Roots closer than merge_tol max(1, |p|) are one root (a repeated mu_j, or the double
        root at tau mu e^{-d tau} = -1/e where W_0 = W_{-1}); their multiplicities add.

    Returns
    -------
    roots : (K,) complex array
        Every enumerated root, conjugate-closed, sorted by real part descending (then
        imaginary part descending).
    multiplicities : (K,) int array
    bound : float
        Every root of the component not listed has Re p <= bound.
    """
    d, tau = comp.diagonal, comp.delay
    mu, mult = np.asarray(comp.mu), np.asarray(comp.mu_multiplicity)
    zero_mu = np.abs(mu) <= np.finfo(float).tiny
    extra_d = int(np.sum(mult[zero_mu]))                  # factors p - d of mu_j = 0
    mu, mult = mu[~zero_mu], mult[~zero_mu]
    if mu.size == 0:
        return np.array([complex(d)]), np.array([extra_d]), -np.inf
    from scipy.special import lambertw   # scipy.special takes ~0.1 s to load; most networks need no closed form

    mu_abs = np.abs(mu)
    log_tau_mu = np.log(tau * mu_abs) + 1j * np.angle(mu)
    # with strong coupling on a long delay (-d tau above ~709) z overflows: those W_l come from log z
    log_z = log_tau_mu - d * tau
    huge = log_z.real > LOG_Z_DIRECT
    with np.errstate(over="ignore", invalid="ignore"):
        z = np.where(huge, 0.0, tau * mu * np.exp(-d * tau))

    def branch(b):
        """The roots p of the branches b, a row of one per mu_j for each."""
        b = np.asarray(b)[:, None]
        with np.errstate(invalid="ignore"):         # W_b(0) = -inf for b != 0: a huge entry, set below
            p = d + lambertw(z[None, :], b) / tau
        if np.any(huge):
            # W + log W = log z + 2 pi i b, so d tau + W = log(tau mu) + 2 pi i b - log W: the root
            # without the cancellation of d tau against W (|W| ~ -d tau > 700), which would leave
            # it only to about eps |d|, the whole size of roots next to the axis on long delays
            w = _lambertw_of_log(log_z[huge][None, :], b)
            p[:, huge] = (log_tau_mu[huge][None, :] + 2j * np.pi * b - np.log(w)) / tau
        return p

    l0 = 2
    while True:
        if (2 * l0 - 1) * mu.size > LAMBERT_MAX_ROOTS:
            goal = f"its {k} rightmost roots" if k is not None else f"its roots right of Re p = {line:g}"
            raise LambertBranchError(
                f"a block with delay {tau:g} s and coupling |mu| up to {mu_abs.max():.3g} needs more than "
                f"{LAMBERT_MAX_ROOTS:,} Lambert-W roots before {goal} are certified complete")
        branches = np.arange(-l0 + 1, l0)
        table = branch(branches)
        roots = table.ravel()
        if not np.all(np.isfinite(roots)):
            raise ArithmeticError(f"Lambert-W roots of a block with delay {tau:g} s and diagonal {d:g} are not "
                                  "finite")
        # neighbouring branches of one mu_j are distinct roots about 2 pi / tau apart: closer than
        # merge_tol, the merge below would make them one root of a false multiplicity
        gap = np.abs(np.diff(table, axis=0))
        if np.any(gap <= merge_tol * np.maximum(1.0, np.abs(table[1:]))):
            raise LambertBranchError(f"the roots of a block with delay {tau:g} s lie about {2 * np.pi / tau:.3g} rad/s "
                                     f"apart, closer than float64 tells roots apart (relative {merge_tol:g}): the "
                                     "delay is too long to analyse")
        # a root (not the zero root) whose real part is within its error of 0 has no side of the
        # axis; on very long delays (~1e8 s at unit weights) every root next to the axis is such
        # a one, and no line left of them is reached by enumeration
        err = newton_error(table, mu[None, :], d, tau)
        blind = (np.abs(table.real) <= err) & (np.abs(table) > 1e-8 * max(abs(d), 1.0))
        if np.any(blind):
            r = table[blind][0]
            raise LambertBranchError(f"the root {r:.6g} of a block with delay {tau:g} s lies within its rounding error "
                                     f"({err[blind][0]:.2g}) of the imaginary axis: the delay is too long to analyse")
        mults = np.tile(mult, len(branches))
        if extra_d:
            roots, mults = np.concatenate([roots, [complex(d)]]), np.concatenate([mults, [extra_d]])
        roots, mults = _conjugate_closed(roots, mults, merge_tol)
        bound = float(np.max(branch_bound(mu_abs, tau, l0, diagonal=d)))
        enough = (k is None or np.count_nonzero(roots.real > bound) >= k) and (line is None or bound < line)
        if enough:
            return roots, mults, bound
        l0 *= 2


def zero_root_index(roots: np.ndarray, mults: np.ndarray, order: int, system) -> int:
    """Where a Lambert-W block's structural zero root of ``order`` lies among its closed-form
    roots: the one nearest 0, which the closed form puts within 1e-8 S of it (S the system scale).
    Raises :class:`ZeroMultiplicityError` when that root has another multiplicity or lies farther."""
    from .refine import system_scale
    i = int(np.argmin(np.abs(roots)))
    if mults[i] != order or abs(roots[i]) > 1e-8 * system_scale(system):
        raise ZeroMultiplicityError(f"{system.name}: the structure gives a zero root of order {order}, but the nearest "
                                    f"Lambert-W root is {roots[i]:.3g} of multiplicity {mults[i]}")
    return i


def newton_error(p: np.ndarray, mu: np.ndarray, d: float, tau: float) -> np.ndarray:
    """A bound on the error of p as a root of f(p) = p - d - mu e^{-tau p}: the Newton step
    |f / f'| doubled, with the rounding of evaluating f, 4 eps (|p| + |d| + |mu e^{-tau p}|)
    (1 + tau |p|), added to |f|."""
    coupling = mu * np.exp(-tau * p)
    slope = np.maximum(np.abs(1.0 + tau * coupling), np.finfo(float).tiny)
    rounding = 4.0 * np.finfo(float).eps * (np.abs(p) + abs(d) + np.abs(coupling)) * (1.0 + tau * np.abs(p))
    return 2.0 * (np.abs(p - d - coupling) + rounding) / slope


#: Above this real part of log z, W_l(z) is computed from log z (:func:`_lambertw_of_log`); below
#: it z = e^{log z} is finite and scipy's lambertw takes it.
LOG_Z_DIRECT = 700.0


def _lambertw_of_log(log_z: np.ndarray, branch) -> np.ndarray:
    """W_l(z) from log z, for |z| beyond the float range.

    W_l(z) solves w + log w = log z + 2 pi i l (principal log; Corless et al., Adv. Comput. Math.
    5 (1996) 329-359, which holds away from the branch point -1/e, so for every |z| > e^700).
    Newton's method from the asymptotic value L - log L, L = log z + 2 pi i l, gains digits
    quadratically; |L| >= 700 makes the start already good to ~log(L) / L.
    """
    target = np.asarray(log_z, dtype=complex) + 2j * np.pi * branch
    w = target - np.log(target)
    for _ in range(8):
        w = w - (w + np.log(w) - target) / (1.0 + 1.0 / w)
    return w


def _conjugate_closed(roots: np.ndarray, mults: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """Merge roots within tol max(1, |p|) (multiplicities added), make real ones exactly real,
    and mirror the upper half-plane (the data are real, so the set is closed under conjugation;
    this removes the last-digit asymmetry of separately computed branches)."""
    real = np.abs(roots.imag) <= tol * np.maximum(1.0, np.abs(roots))
    roots = np.where(real, roots.real + 0j, roots)
    keep = real | (roots.imag > 0)
    roots, mults = roots[keep], mults[keep]
    groups = _single_linkage(roots, tol, relative=True)
    if len(groups) == roots.size:              # nothing to merge (the rule for long enumerations)
        first = np.array([g[0] for g in groups], dtype=np.int64)
        r, m = roots[first], mults[first].astype(np.int64)
    else:
        r = np.array([roots[g].mean() if g.size > 1 else roots[g[0]] for g in groups], dtype=complex)
        m = np.array([int(mults[g].sum()) for g in groups], dtype=np.int64)
    upper = r.imag > 0
    r = np.concatenate([r, r[upper].conj()])
    m = np.concatenate([m, m[upper]])
    order = np.lexsort((-r.imag, -r.real))
    return r[order], m[order]


def ode_component_roots(comp: Component, *, merge_tol: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Roots of a block without delays: the eigenvalues of its A_0 (LAPACK), with multiplicities.

    Eigenvalues within ``merge_tol`` (relative to the matrix norm) are one repeated eigenvalue. A
    defective one splits by ~ eps^(1/m); a group within LAMBERT_CLUSTER_LOOSE whose zeros the
    power sums of :func:`~.contour.disc_moments` show to coincide is one root at their mean.

    Returns (roots, multiplicities, refinement) with roots conjugate-closed and sorted by real
    part descending; refinement "exact" (an eigenvalue) or "contour" (a cluster's mean).
    """
    from .contour import ArgumentCountError, disc_moments
    from .structure import LAMBERT_CLUSTER_LOOSE
    sub = comp.system
    ev = np.linalg.eigvals(sub.a0.toarray())
    scale = max(float(np.max(np.abs(ev))), np.finfo(float).tiny)
    roots, mults, how = [], [], []
    for g in _single_linkage(ev, LAMBERT_CLUSTER_LOOSE * scale):
        mean = complex(ev[g].mean())
        if g.size > 1 and np.max(np.abs(ev[g] - mean)) > merge_tol * scale:
            radius = 4.0 * float(np.max(np.abs(ev[g] - mean))) + merge_tol * scale
            try:
                disc = disc_moments(sub, mean, radius)
            except ArgumentCountError:
                disc = None
            if disc is None or disc.count != g.size or not disc.single():
                for z in ev[g]:
                    roots.append(complex(z))
                    mults.append(1)
                    how.append("exact")
                continue
            mean = disc.mean
            roots.append(mean)
            mults.append(int(g.size))
            how.append("contour")
            continue
        roots.append(mean)
        mults.append(int(g.size))
        how.append("exact")
    r = np.array(roots, dtype=complex)
    real = np.abs(r.imag) <= 1e-12 * np.maximum(1.0, np.abs(r))
    r = np.where(real, r.real + 0j, r)
    order = np.lexsort((-r.imag, -r.real))
    return r[order], np.array(mults, dtype=np.int64)[order], np.array(how)[order]
