"""From IGD eigenvalues to characteristic roots: clusters of eigenvalues, bordered Newton on
M(lambda) v = 0 for simple roots, contour power sums for multiple ones, and residuals."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.linalg.lapack import zgesv

from delaycons.errors import ShippableError

from ..system import DelaySystem
from .contour import ArgumentCountError, disc_moments

__all__ = ["CLUSTER_TOL", "DENSE_SVD_LIMIT", "Cluster", "RootRefinementError", "clusters", "newton_refine",
           "realify", "residual", "resolve_cluster", "system_scale", "term_scale", "wanted"]

#: Above this many agents residuals are backward errors of the Newton pair, not SVD ratios.
DENSE_SVD_LIMIT = 600

class RootRefinementError(ShippableError, ArithmeticError):
    """Newton's method on M(lambda) v = 0 did not converge from an IGD eigenvalue."""

    def __init__(self, start: complex, last: complex, residual: float, iterations: int):
        self.start, self.last, self.residual, self.iterations = start, last, residual, iterations
        super().__init__(f"Newton refinement from {start:.6g} did not converge in {iterations} steps "
                         f"(last iterate {last:.6g}, residual {residual:.3g})")


def newton_refine(system: DelaySystem, lam0: complex, v0: np.ndarray, tol: float, *, dense: bool,
                  floor: float = 0.0, max_iter: int = 30) -> tuple[complex, np.ndarray, int]:
    """Bordered Newton on [M(l) v; c^H v - 1] = 0 with Jacobian [[M(l), M'(l) v], [c^H, 0]].

    Stops when |delta lambda| <= tol max(|lambda|, floor); ``floor`` (a fraction of the
    system's own scale) keeps the test relative for roots near 0 without demanding digits
    below rounding.
    """
    n = system.size
    v = np.asarray(v0, dtype=complex)
    norm = np.linalg.norm(v)
    if not (np.isfinite(norm) and norm > 0):
        # an eigenvector of the discretisation that overflowed or vanished: no direction to
        # refine along (dividing by its norm only added numpy's warning to the same failure)
        raise RootRefinementError(complex(lam0), complex(lam0), np.inf, 0)
    v = v / norm
    c = v.copy()
    lam = complex(lam0)
    bordered = _Bordered(system, c) if dense and system.places_distinct else None
    for it in range(1, max_iter + 1):
        if not np.isfinite(lam):
            break
        if bordered is not None:
            jac, rhs = bordered.system(lam, v)
            if not (np.isfinite(jac).all() and np.isfinite(rhs).all()):
                break
            *_, step, info = zgesv(jac, rhs)       # LAPACK's solve, without numpy's wrapper (a third of the time)
            if info != 0:
                break                              # an exactly singular matrix, as numpy's LinAlgError
        elif dense:
            with np.errstate(over="ignore", invalid="ignore"):       # a step far left: checked below
                m, md = system.matrix(lam), system.derivative(lam)
            if not (np.all(np.isfinite(m)) and np.all(np.isfinite(md))):
                break
            jac = np.zeros((n + 1, n + 1), dtype=complex)
            jac[:n, :n] = m
            with np.errstate(over="ignore", invalid="ignore"):       # a diverging iterate: checked below
                jac[:n, n] = md @ v
                rhs = -np.concatenate([m @ v, [c.conj() @ v - 1.0]])
            jac[n, :n] = c.conj()
            if not (np.all(np.isfinite(jac)) and np.all(np.isfinite(rhs))):
                break
            try:
                step = np.linalg.solve(jac, rhs)
            except np.linalg.LinAlgError:
                break
        else:
            m, md = system.sparse(lam), system.sparse_derivative(lam)
            jac = sp.bmat([[m, sp.csc_matrix((md @ v)[:, None])],
                           [sp.csc_matrix(c.conj()[None, :]), None]], format="csc")
            rhs = -np.concatenate([m @ v, [c.conj() @ v - 1.0]])
            step = spla.spsolve(jac, rhs)
        if not np.all(np.isfinite(step)):
            break
        v = v + step[:n]
        lam = lam + step[n]
        if abs(step[n]) <= tol * max(abs(lam), floor):
            return lam, v, it
    with np.errstate(all="ignore"):
        m = system.matrix(lam) if dense else system.sparse(lam)
        res = float(np.linalg.norm(m @ v) / max(np.linalg.norm(v), 1e-300))
    raise RootRefinementError(complex(lam0), lam, res, max_iter)


class _Bordered:
    """The bordered Newton system [[M(l), M'(l) v], [c^H, 0]] step = -[M(l) v; c^H v - 1] of a dense
    block whose coupling entries each have a place of their own off the diagonal
    (:attr:`DelaySystem.places_distinct`), formed in one array from one exponential per entry.
    (M(l) and M'(l) apart, and numpy's solve, took 90 of the 130 us of a 4-agent block's Newton
    step; Newton from the hundreds of eigenvalues of a collocation takes thousands of them.)"""

    def __init__(self, system: DelaySystem, c: np.ndarray):
        n = system.size
        self.n = n
        self.rows, self.delays, self.values = system.rows, system.delays, system.values
        self.cols = system.cols
        self.places = system.rows * (n + 1) + system.cols      # in the flattened (n + 1, n + 1) array
        self.diagonal_places = np.arange(n) * (n + 2)
        self.diagonal = system.diagonal
        self.border = c.conj()

    def system(self, lam: complex, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.n
        jac = np.zeros((n + 1) * (n + 1), dtype=complex)
        with np.errstate(over="ignore", invalid="ignore"):       # a step far left: the caller checks
            terms = self.values * np.exp(-lam * self.delays)
            jac[self.places] = -terms
            jac[self.diagonal_places] = lam - self.diagonal
            # M'(l) v = v + sum_e tau_e a_e e^{-tau_e l} v_col(e) in row(e)
            slope = self.delays * terms * v[self.cols]
            jac = jac.reshape(n + 1, n + 1)
            jac[:n, n] = v + np.bincount(self.rows, weights=slope.real, minlength=n) \
                + 1j * np.bincount(self.rows, weights=slope.imag, minlength=n)
            jac[n, :n] = self.border
            rhs = np.empty(n + 1, dtype=complex)
            rhs[:n] = -(jac[:n, :n] @ v)
            rhs[n] = 1.0 - self.border @ v
        return jac, rhs


def term_scale(system: DelaySystem, lam: complex) -> float:
    """|lam| + max_i (|d_i| + sum_e |a_e| |e^{-tau_e lam}|): the size of the terms of M(lam).

    It bounds ||M(lam)||_inf and stays away from 0 at a root, so residuals divided by it are
    relative (backward) errors of the nonlinear eigenproblem, with no 0/0 at small systems.
    """
    rowsum = np.bincount(system.rows, weights=np.abs(system.values) * np.exp(-lam.real * system.delays),
                         minlength=system.size)
    return float(abs(lam) + np.max(np.abs(system.diagonal) + rowsum))


def residual(system: DelaySystem, lam: complex, v: np.ndarray | None) -> float:
    """Relative residual of a root: sigma_min(M(lam)) / :func:`term_scale` (dense, up to
    DENSE_SVD_LIMIT states), else the backward error ||M v||_1 / (term_scale ||v||_1)."""
    lam = complex(lam)
    scale = max(term_scale(system, lam), np.finfo(float).tiny)
    if system.size <= DENSE_SVD_LIMIT:
        s = np.linalg.svd(system.matrix(lam), compute_uv=False)
        return float(s[-1] / scale)
    m = system.sparse(lam)
    return float(np.linalg.norm(m @ v, 1) / (scale * np.linalg.norm(v, 1)))


#: IGD eigenvalues closer than this (relative to their modulus, or to CLUSTER_FLOOR times the
#: system's scale near 0) are grouped into one cluster; a defective m-fold root splits them by
#: ~ (discretisation error)^(1/m).
CLUSTER_TOL = 1e-3
CLUSTER_FLOOR = 1e-3
#: The zero root's IGD eigenvalues must lie this much closer to 0 than the next eigenvalue,
#: else the structural multiplicity is checked by a contour count around 0.
ZERO_SEPARATION = 0.1


def system_scale(system: DelaySystem) -> float:
    """max_i (|d_i| + sum_e |a_e|): the size of M(0)'s terms, the system's own frequency scale."""
    return float(max(np.max(np.abs(system.diagonal) + system.gershgorin_radii(0.0)), np.finfo(float).tiny))


@dataclass(frozen=True)
class Cluster:
    centre: complex
    members: np.ndarray  # its IGD eigenvalues (both half planes for a real cluster)
    vectors: np.ndarray  # (n, size) eigenfunction values at theta = 0 (eigenvectors of M)
    gap: float           # distance from the centre to the nearest IGD eigenvalue outside it
    zero: bool = False   # the structural zero root (exactly 0)
    declared: int | None = None   # its multiplicity when the structure states it
    separated: bool = True        # its members are clearly closer to 0 than any other eigenvalue

    @property
    def multiplicity(self) -> int:
        """The declared zero multiplicity, or the IGD eigenvalues in the cluster (for a complex
        one: those in the upper half plane)."""
        if self.zero and self.declared is not None:
            return int(self.declared)
        return int(self.members.size)

    @property
    def spread(self) -> float:
        return float(np.max(np.abs(self.members - self.centre))) if self.members.size else 0.0


def clusters(lam: np.ndarray, vecs: np.ndarray, zero_multiplicity: int | None, scale: float) -> list[Cluster]:
    """Group IGD eigenvalues into clusters; keep the real and upper half-plane ones.

    The zero root is set apart first. With a structural multiplicity m (``zero_multiplicity``)
    exactly the m eigenvalues nearest 0 form it, whatever their size, and every other eigenvalue
    is an ordinary root: a slow root next to 0 is never absorbed into it. Without one,
    eigenvalues within 1e-6 ``scale`` of 0 form it (its multiplicity is then counted by the
    argument principle). The rest are grouped by single linkage within CLUSTER_TOL of their
    modulus (CLUSTER_FLOOR ``scale`` near 0); a cluster closed under conjugation is real.
    """
    n = vecs.shape[0]
    out = []
    rest = np.ones(lam.size, dtype=bool)
    mag = np.abs(lam)
    if zero_multiplicity is None or zero_multiplicity > 0:
        if zero_multiplicity:
            near = np.zeros(lam.size, dtype=bool)
            near[np.argsort(mag, kind="stable")[:zero_multiplicity]] = True
        else:
            near = mag <= 1e-6 * scale
        if near.any():
            rest = ~near
            nxt = float(np.min(mag[rest])) if rest.any() else np.inf
            separated = bool(np.max(mag[near]) <= ZERO_SEPARATION * nxt)
            out.append(Cluster(0j, lam[near], vecs[:, near], nxt, zero=True, declared=zero_multiplicity,
                               separated=separated))
        elif zero_multiplicity:
            out.append(Cluster(0j, np.zeros(0, dtype=complex), np.ones((n, 1), dtype=complex), np.inf,
                               zero=True, declared=zero_multiplicity, separated=False))
    idx_rest = np.flatnonzero(rest)
    lam_r, vec_r = lam[rest], vecs[:, rest]
    floor = CLUSTER_FLOOR * scale
    for g in _single_linkage_floor(lam_r, CLUSTER_TOL, floor):
        centre = complex(lam_r[g].mean())
        if abs(centre.imag) <= 1e-6 * max(abs(centre), floor):
            centre = complex(centre.real, 0.0)       # closed under conjugation: a real root
        elif centre.imag < 0:
            continue                                  # mirror of an upper cluster
        others = np.ones(lam.size, dtype=bool)
        others[idx_rest[g]] = False
        gap = float(np.min(np.abs(lam[others] - centre))) if others.any() else np.inf
        out.append(Cluster(centre, lam_r[g], vec_r[:, g], gap))
    out.sort(key=lambda cl: (-cl.centre.real, -cl.centre.imag))
    return out


def _single_linkage_floor(z: np.ndarray, tol: float, floor: float) -> list[np.ndarray]:
    """Single-linkage groups of z with distance <= tol max(|z_i|, |z_j|, floor)."""
    from .structure import _single_linkage
    if z.size == 0:
        return []
    # _single_linkage's relative mode measures against max(1, |z|): rescale so that 1 <-> floor
    return _single_linkage(z / floor, tol, relative=True)


def wanted(clusters: list[Cluster], k: int) -> int:
    """How many clusters make up the k rightmost distinct roots (conjugates count as two)."""
    total = 0
    for idx, cl in enumerate(clusters):
        total += 2 if cl.centre.imag > 0 else 1
        if total >= k:
            return idx + 1
    return len(clusters)


def resolve_cluster(system: DelaySystem, cl: Cluster, *, newton: bool, tol: float, dense: bool,
                    scale: float) -> list:
    """Rows (root, spectral, refinement, vector, multiplicity) for one IGD cluster (upper half).

    A single IGD eigenvalue is Newton-refined. A cluster of several (or one where Newton fails)
    is examined by :func:`disc_moments` on a circle of radius min(gap / 4, |centre| / 4) around
    it: if its zeros coincide it is one root of that multiplicity, placed at their mean (the
    contour integral, accurate where Newton is singular or linear); otherwise each member is
    Newton-refined as a simple root. When neither works the cluster mean is returned unrefined.
    """
    real = cl.centre.imag == 0.0
    floor = 1e-8 * scale
    if cl.multiplicity == 1:
        if not newton:
            return [(cl.centre, cl.centre, "none", cl.vectors[:, 0], 1)]
        try:
            lam, v, _ = newton_refine(system, cl.centre, cl.vectors[:, 0], tol, dense=dense, floor=floor)
            if abs(lam - cl.centre) <= 0.5 * cl.gap:
                return [(realify(lam, real), cl.centre, "newton", v, 1)]
        except RootRefinementError:
            pass
    radius = min(0.25 * cl.gap, 0.25 * max(abs(cl.centre), CLUSTER_FLOOR * scale))
    disc = None
    if cl.spread <= 0.25 * radius:
        try:
            disc = disc_moments(system, cl.centre, radius)
        except ArgumentCountError:
            disc = None
    if disc is not None and disc.count >= 1 and disc.single():
        lam = realify(disc.mean, real) if newton else cl.centre
        return [(lam, cl.centre, "contour" if newton else "none", cl.vectors[:, 0], disc.count)]
    rows = []
    for i, start in enumerate(cl.members):
        if real and start.imag < 0:
            continue
        row = (complex(start), complex(start), "none", cl.vectors[:, i], 1)
        if newton:
            try:
                lam, v, _ = newton_refine(system, start, cl.vectors[:, i], tol, dense=dense, floor=floor)
                # a step that leaves the cluster's neighbourhood found some other root
                if abs(lam - start) <= 0.5 * cl.gap + cl.spread:
                    row = (realify(lam, abs(start.imag) <= 1e-12 * max(abs(start), floor)), complex(start),
                           "newton", v, 1)
            except RootRefinementError:
                pass
        rows.append(row)
    return rows


def realify(lam: complex, real: bool) -> complex:
    lam = complex(lam)
    if real or abs(lam.imag) <= 1e-12 * abs(lam):
        return complex(lam.real, 0.0)
    return lam
