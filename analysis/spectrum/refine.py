"""From IGD eigenvalues to characteristic roots: clusters of eigenvalues, bordered Newton on
M(lambda) v = 0 for simple roots, contour power sums for multiple ones, and residuals."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..system import DelaySystem
from .contour import ArgumentCountError, disc_moments
from .structure import ZeroRoot

__all__ = ["CLUSTER_TOL", "DENSE_SVD_LIMIT", "Cluster", "RootRefinementError", "clusters", "newton_refine",
           "realify", "residual", "resolve_cluster", "term_scale", "wanted"]

#: Above this many agents residuals are backward errors of the Newton pair, not SVD ratios.
DENSE_SVD_LIMIT = 600

class RootRefinementError(ArithmeticError):
    """Newton's method on M(lambda) v = 0 did not converge from an IGD eigenvalue."""

    def __init__(self, start: complex, last: complex, residual: float, iterations: int):
        self.start, self.last, self.residual, self.iterations = start, last, residual, iterations
        super().__init__(f"Newton refinement from {start:.6g} did not converge in {iterations} steps "
                         f"(last iterate {last:.6g}, residual {residual:.3g})")


def newton_refine(system: DelaySystem, lam0: complex, v0: np.ndarray, tol: float, *, dense: bool,
            max_iter: int = 30) -> tuple[complex, np.ndarray, int]:
    """Bordered Newton on [M(l) v; c^H v - 1] = 0 with Jacobian [[M(l), M'(l) v], [c^H, 0]]."""
    n = system.size
    v = np.asarray(v0, dtype=complex)
    v = v / np.linalg.norm(v)
    c = v.copy()
    lam = complex(lam0)
    for it in range(1, max_iter + 1):
        if dense:
            m, md = system.matrix(lam), system.derivative(lam)
            jac = np.zeros((n + 1, n + 1), dtype=complex)
            jac[:n, :n] = m
            jac[:n, n] = md @ v
            jac[n, :n] = c.conj()
            rhs = -np.concatenate([m @ v, [c.conj() @ v - 1.0]])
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
        if abs(step[n]) <= tol * max(1.0, abs(lam)):
            return lam, v, it
    m = system.matrix(lam) if dense else system.sparse(lam)
    res = float(np.linalg.norm(m @ v) / max(np.linalg.norm(v), 1e-300))
    raise RootRefinementError(complex(lam0), lam, res, max_iter)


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


#: IGD eigenvalues closer than this (relative to max(1, |lambda|)) are grouped into one cluster;
#: a defective m-fold root splits them by ~ (discretisation error)^(1/m).
CLUSTER_TOL = 1e-3

@dataclass(frozen=True)
class Cluster:
    centre: complex
    members: np.ndarray  # its IGD eigenvalues (both half planes for a real cluster)
    vectors: np.ndarray  # (n, size) eigenfunction values at theta = 0 (eigenvectors of M)
    gap: float           # distance from the centre to the nearest IGD eigenvalue outside it

    @property
    def multiplicity(self) -> int:
        """IGD eigenvalues in the cluster (for a complex one: those in the upper half plane)."""
        return int(self.members.size)

    @property
    def spread(self) -> float:
        return float(np.max(np.abs(self.members - self.centre))) if self.members.size else 0.0


def clusters(lam: np.ndarray, vecs: np.ndarray, scale: float, zr: ZeroRoot) -> list[Cluster]:
    """Group IGD eigenvalues by single linkage within CLUSTER_TOL; keep the real and upper ones.

    Eigenvalues within 1e-6 scale of 0 form the structural zero root's cluster (exactly 0).
    Clustering is done on the whole (conjugate-symmetric) set, so a real multiple root whose
    eigenvalues split into a conjugate pair forms one real cluster.
    """
    n = vecs.shape[0]
    out = []
    rest = np.ones(lam.size, dtype=bool)
    if zr.present:
        near = np.abs(lam) <= 1e-6 * scale
        rest = ~near
        members = np.zeros(int(near.sum()) or (zr.multiplicity or zr.geometric_multiplicity or 1), dtype=complex)
        vec = vecs[:, near][:, :1] if near.any() else np.ones((n, 1), dtype=complex)
        gap = float(np.min(np.abs(lam[rest]))) if rest.any() else np.inf
        out.append(Cluster(0j, members, vec, gap))
    lam_r, vec_r = lam[rest], vecs[:, rest]
    if lam_r.size:
        mag = np.maximum(1.0, np.abs(lam_r))
        dist = np.abs(lam_r[:, None] - lam_r[None, :])
        close = dist <= CLUSTER_TOL * np.maximum(mag[:, None], mag[None, :])
        ncomp, label = sp.csgraph.connected_components(sp.csr_matrix(close), directed=False)
        for c in range(ncomp):
            idx = np.flatnonzero(label == c)
            centre = complex(lam_r[idx].mean())
            if abs(centre.imag) <= 1e-6 * max(scale, abs(centre)):
                centre = complex(centre.real, 0.0)       # closed under conjugation: a real root
            elif centre.imag < 0:
                continue                                  # mirror of an upper cluster
            others = np.ones(lam.size, dtype=bool)
            others[np.flatnonzero(rest)[idx]] = False
            gap = float(np.min(np.abs(lam[others] - centre))) if others.any() else np.inf
            out.append(Cluster(centre, lam_r[idx], vec_r[:, idx], gap))
    out.sort(key=lambda cl: (-cl.centre.real, -cl.centre.imag))
    return out


def wanted(clusters: list[Cluster], k: int) -> int:
    """How many clusters make up the k rightmost distinct roots (conjugates count as two)."""
    total = 0
    for idx, cl in enumerate(clusters):
        total += 2 if cl.centre.imag > 0 else 1
        if total >= k:
            return idx + 1
    return len(clusters)



def resolve_cluster(system: DelaySystem, cl: Cluster, *, newton: bool, tol: float, dense: bool) -> list:
    """Rows (root, spectral, refinement, vector, multiplicity) for one IGD cluster (upper half).

    A single IGD eigenvalue is Newton-refined. A cluster of several (or one where Newton fails)
    is examined by :func:`disc_moments` on a circle of radius min(gap / 4, |centre| / 4) around
    it: if its zeros coincide it is one root of that multiplicity, placed at their mean (the
    contour integral, accurate where Newton is singular or linear); otherwise each member is
    Newton-refined as a simple root. When neither works the cluster mean is returned unrefined.
    """
    real = cl.centre.imag == 0.0
    if cl.multiplicity == 1:
        if not newton:
            return [(cl.centre, cl.centre, "none", cl.vectors[:, 0], 1)]
        try:
            lam, v, _ = newton_refine(system, cl.centre, cl.vectors[:, 0], tol, dense=dense)
            if abs(lam - cl.centre) <= 0.5 * cl.gap:
                return [(realify(lam, real), cl.centre, "newton", v, 1)]
        except RootRefinementError:
            pass
    radius = min(0.25 * cl.gap, 0.25 * max(1.0, abs(cl.centre)))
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
                lam, v, _ = newton_refine(system, start, cl.vectors[:, i], tol, dense=dense)
                row = (realify(lam, abs(start.imag) <= 1e-12 * max(1.0, abs(start))), complex(start),
                       "newton", v, 1)
            except RootRefinementError:
                pass
        rows.append(row)
    return rows


def realify(lam: complex, real: bool) -> complex:
    lam = complex(lam)
    if real or abs(lam.imag) <= 1e-12 * max(1.0, abs(lam)):
        return complex(lam.real, 0.0)
    return lam



