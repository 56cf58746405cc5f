"""The k rightmost characteristic roots of a delay system, validated by the argument principle."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..system import DelaySystem, as_system
from .collocation import (DENSE_IGD_LIMIT, default_shifts, dense_spectrum, first_modulus, nodes_for,
                          sparse_spectrum)
from .contour import ArgumentCount, argument_count
from .refine import (DENSE_SVD_LIMIT, Cluster, RootRefinementError, clusters as make_clusters,
                     newton_refine, realify, residual, resolve_cluster, wanted)
from .structure import ZeroRoot

__all__ = ["RootsResult", "SpectrumIncompleteError", "rightmost_roots"]


class SpectrumIncompleteError(ArithmeticError):
    """The argument principle counts more roots right of a line than the discretisation found."""

    def __init__(self, line: float, counted: int, found: int):
        self.line, self.counted, self.found = line, counted, found
        super().__init__(f"{counted} roots lie right of Re p = {line:.6g} by the argument principle "
                         f"but the collocation found {found}")


@dataclass(frozen=True)
class RootsResult:
    """The rightmost characteristic roots of det M(p) = 0.

    Attributes
    ----------
    roots : (K,) complex array
        Distinct roots (a multiple root appears once, see ``multiplicities``), real part descending (ties: nonnegative imaginary part first). K = k,
        or k + 1 when the k-th root's complex conjugate would otherwise be cut off. The zero root,
        when present, is exactly 0 and counts towards k.
    spectral_roots : (K,) complex array
        The same roots as IGD eigenvalues before refinement (cluster means for multiple roots,
        which split by ~ error^(1/m) when defective).
    residuals : (K,) array
        ``residual_kind`` of M(root): sigma_min(M) divided by the size of M's terms
        (|lambda| + max_i (|d_i| + sum_e |a_e e^{-tau_e lambda}|), see
        :func:`~.refine.term_scale`) up to DENSE_SVD_LIMIT states, or the backward error
        ||M v||_1 / (term scale ||v||_1) above.
    residual_kind : str
    multiplicities : (K,) int array
        Algebraic multiplicity (order of vanishing of det M). 1 for a Newton-refined root; for a
        cluster of IGD eigenvalues, the argument-principle count of zeros of det M in a small
        circle around it (the snapped zero root: the number of IGD eigenvalues at 0).
        ``validation.count`` is compared with the SUM of these (conjugates listed separately).
    refined : (K,) bool array
        Refined beyond the IGD eigenvalue: ``refinement`` is "newton" or "contour".
    refinement : (K,) str array
        "newton" (bordered Newton, quadratic: simple roots), "contour" (a multiple root placed at
        the mean of the zeros in its circle, sum z = (1 / 2 pi i) oint p f'/f dp from the FFT of
        log det M; Newton's bordered system is singular there), "zero" (the structural zero
        root, exactly 0) or "none" (``newton=False``, or neither method applied: the IGD value).
    zero_root : ZeroRoot
    spectral_abscissa : float
        Largest real part among the roots other than the zero root (-inf if there are none).
    method : str
        "igd-dense" (numpy/LAPACK eig) or "igd-sparse-shift-invert" (ARPACK), "+newton".
    nodes : int
        Chebyshev nodes N (N + 1 collocation points on [-tau_max, 0]).
    shifts : tuple of complex
        Shift-invert targets of the sparse path (empty for the dense path).
    validation : ArgumentCount or None
        Argument-principle count of the roots right of the line between the last returned root
        and the next one; equal to the number of IGD eigenvalues there (else
        SpectrumIncompleteError was raised).
    which, leader, k, tol : inputs.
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
    validation: ArgumentCount | None
    which: str
    leader: bool
    k: int
    tol: float


#: IGD eigenvalues closer than this (relative to max(1, |lambda|)) are grouped into one cluster;
#: a defective m-fold root splits them by ~ (discretisation error)^(1/m). Each cluster of two or
#: more is then resolved by the argument principle on a circle around it (:func:`_disc_moments`).

def rightmost_roots(system, *, which: str | None = None, leader: bool | None = None, k: int = 10,
                    nodes: int | None = None, newton: bool = True, tol: float = 1e-12,
                    validate: bool = True, method: str | None = None,
                    shifts=None) -> RootsResult:
    """The k rightmost roots of det M(p) = 0 (M(p) = pI + D_x + G - X_T(p) of eq. 15 / 4 / 25 for
    a network system, pI - A_0 - sum A_k e^{-tau_k p} for any :class:`DelaySystem`).

    Method: Chebyshev collocation of the infinitesimal generator of
    x'(t) = -(D_x + G) x(t) + sum_links x_ij e_i e_j^T x(t - T_ij) on [-tau_max, 0]
    (Breda-Maset-Vermiglio); eigenvalues within CLUSTER_TOL (relative) are grouped. A lone
    eigenvalue gets bordered Newton refinement on M(lambda) v = 0. A group (a multiple root:
    repeated in-degree weights of agents alone in their strongly connected components make
    det M contain (p + c)^m) is resolved by the argument principle on a circle around it:
    the count of zeros inside is the multiplicity, and, when the power sums show they coincide,
    their mean is the root; otherwise its members are Newton-refined as distinct roots. Then
    (``validate``) an argument-principle count of the roots right of the line midway between
    the last returned root and the next candidate must equal the sum of the multiplicities
    there. Known roots are divided out of det M for that count, so
    the contour sampling only has to resolve roots the collocation missed.

    Node rule (``nodes=None``): N = :func:`nodes_for` (modulus, tau_max), the fewest Chebyshev
    nodes that interpolate exp(lambda theta) on [-tau_max, 0] to SPECTRAL_TARGET for
    |lambda| <= modulus. The first pass takes modulus = 2 pi ceil(k / n) / tau_max (one
    Lambert-W branch, |Im| ~ 2 pi / tau, per n roots); the pass is repeated with
    modulus = 1.25 max |lambda| over the wanted roots and the next candidate whenever that asks
    for more nodes.

    Large problems (n (N + 1) > DENSE_IGD_LIMIT) use the sparse IGD matrix with shift-invert
    ARPACK (sparse LU, minimum-degree ordering) at a real shift 0.1 median(c_i) right of the
    imaginary axis; if the argument count shows a miss, the number of eigenvalues per shift is
    doubled (first retry), then doubled again with shifts up the imaginary axis added.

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
        Fix N instead of the rule.
    newton : bool
        Refine with Newton (else the IGD eigenvalues are returned; residuals still computed).
    tol : float
        Newton stops when |delta lambda| <= tol max(1, |lambda|).
    validate : bool
        Run the argument-principle check (a contour of det M evaluations).
    method : {"dense", "sparse"}, optional
        Default: dense eig when n (N + 1) <= DENSE_IGD_LIMIT, else sparse shift-invert.
    shifts : sequence of complex, optional
        Shift-invert targets for the sparse path (default above).

    Raises
    ------
    SpectrumIncompleteError
        The argument principle counts roots right of the line that the collocation missed.
    """
    if isinstance(k, bool) or int(k) != k or k < 1:
        raise ValueError(f"k must be a positive whole number, got {k!r}")
    if method not in (None, "dense", "sparse"):
        raise ValueError(f"method must be 'dense' or 'sparse', got {method!r}")
    system = as_system(system, which, leader)
    which, leader = system.which, system.leader
    zr = system.zero_root
    if system.tau_max <= 0.0:
        raise ValueError(f"{system.name} has no delayed entries; its roots are the eigenvalues of A_0")
    scale = max(1.0, float(np.max(np.abs(system.diagonal))))
    N = int(nodes) if nodes is not None else nodes_for(first_modulus(system, k), system.tau_max)
    attempts = 1 if shifts is not None else 3
    found = np.empty(0, dtype=complex)
    for attempt in range(attempts):
        nev = max(3 * k + 20, 50) * 2 ** attempt
        for _ in range(6):
            use_dense = method == "dense" or (method is None and system.size * (N + 1) <= DENSE_IGD_LIMIT)
            if use_dense:
                lam, vec = dense_spectrum(system, N)
                shift_list: tuple = ()
            else:
                shift_list = (tuple(complex(z) for z in shifts) if shifts is not None
                              else default_shifts(system, attempt, found))
                lam, vec = sparse_spectrum(system, N, shift_list, nev=nev)
            found = lam
            clusters = make_clusters(lam, vec, scale, zr)
            m = wanted(clusters, k)
            if nodes is not None:
                break
            need = nodes_for(1.25 * max(abs(cl.centre) for cl in clusters[:m + 1]), system.tau_max)
            if need <= N:
                break
            N = need
        result, cut = _refine(system, clusters, m, k, zr, newton=newton, tol=tol)
        roots, mults = result[0], result[3]
        validation = None
        following = [c[0].real for c in cut] + [cl.centre.real for cl in clusters[m:m + 1]]
        if validate and following:
            line = 0.5 * (float(np.min(roots.real)) + max(following))
            deflate = _known_roots(system, clusters[m:], roots, mults, cut, line, tol)
            validation = argument_count(system, line, None, deflate=deflate)
            # the sum of multiplicities of every root and candidate right of the line
            expected = (int(np.sum(mults[roots.real > line]))
                        + sum(c[1] for c in cut if c[0].real > line)
                        + sum(cl.multiplicity * (2 if cl.centre.imag > 0 else 1)
                              for cl in clusters[m:] if cl.centre.real > line))
            if validation.count != expected:
                if use_dense or attempt == attempts - 1:
                    raise SpectrumIncompleteError(line, validation.count, expected)
                continue
        break
    roots, spectral, refinement, mults, residuals = result
    refined = np.isin(refinement, ("newton", "contour"))
    nonzero = roots[~((roots == 0) & zr.present)]
    abscissa = float(nonzero.real.max()) if nonzero.size else float("-inf")
    label = "igd-dense" if use_dense else "igd-sparse-shift-invert"
    kind = ("sigma_min(M) / term scale" if system.size <= DENSE_SVD_LIMIT
            else "backward error ||M v|| / (term scale ||v||)")
    return RootsResult(roots=roots, spectral_roots=spectral, residuals=residuals, residual_kind=kind,
                       multiplicities=mults, refined=refined, refinement=refinement, zero_root=zr,
                       spectral_abscissa=abscissa, method=label + ("+newton" if newton else ""),
                       nodes=N, shifts=shift_list, validation=validation, which=which,
                       leader=leader, k=int(k), tol=float(tol))


def _refine(system: DelaySystem, clusters: list[Cluster], m: int, k: int, zr: ZeroRoot, *,
            newton: bool, tol: float):
    """Resolve the m wanted clusters, dedupe, add conjugates, keep the k rightmost distinct roots.

    Returns (roots, spectral, refinement, multiplicities, residuals) for the kept roots and the
    (root, multiplicity) pairs cut off beyond k (a cluster may resolve into several roots).
    """
    dense = system.size <= 400
    rows = []
    for cl in clusters[:m]:
        if zr.present and cl.centre == 0:
            rows.append((0j, 0j, "zero", None, cl.multiplicity))
        else:
            rows.extend(resolve_cluster(system, cl, newton=newton, tol=tol, dense=dense))
    distinct = []
    for row in rows:
        if all(abs(row[0] - other[0]) > 1e-8 * max(1.0, abs(row[0])) for other in distinct):
            distinct.append(row)
    full = []
    for lam, spec, how, v, mult in distinct:
        full.append((lam, spec, how, v, mult))
        if lam.imag > 0:
            full.append((lam.conjugate(), spec.conjugate(), how, None if v is None else v.conj(), mult))
    full.sort(key=lambda t: (-round(t[0].real, 12), -t[0].imag))
    keep = min(k, len(full))
    if keep < len(full) and full[keep - 1][0].imag > 0:
        keep += 1                                   # do not split a conjugate pair
    full, cut = full[:keep], [(t[0], t[4]) for t in full[keep:]]
    roots = np.array([t[0] for t in full], dtype=complex)
    residuals = np.array([0.0 if (zr.present and t[0] == 0) else
                          residual(system, t[0], t[3] if t[3] is not None else np.ones(system.size))
                          for t in full])
    return (roots, np.array([t[1] for t in full], dtype=complex), np.array([t[2] for t in full]),
            np.array([t[4] for t in full], dtype=int), residuals), cut


def _known_roots(system: DelaySystem, rest: list[Cluster], roots: np.ndarray, mults: np.ndarray,
                 cut: list, line: float, tol: float) -> np.ndarray:
    """Roots to divide out for the validation contour: the returned and cut-off ones (repeated by
    multiplicity) and, Newton-refined, every remaining IGD candidate within a band around the
    line, so that only roots the collocation missed make the sampled phase vary quickly."""
    known = [np.repeat(roots, mults), np.repeat([c[0] for c in cut], [c[1] for c in cut])]
    band = max(0.5, 0.5 * abs(line))
    dense = system.size <= 400
    for cl in rest:
        if abs(cl.centre.real - line) > band:
            continue
        value = cl.centre
        if cl.multiplicity == 1:
            try:
                value, _, _ = newton_refine(system, cl.centre, cl.vectors[:, 0], tol, dense=dense)
            except RootRefinementError:
                continue
            if abs(value - cl.centre) > 1e-4 * max(1.0, abs(cl.centre)):
                continue     # converged elsewhere: not a trustworthy deflation point
            value = realify(value, cl.centre.imag == 0)
        vals = [value] if value.imag == 0 else [value, value.conjugate()]
        known.append(np.repeat(vals, cl.multiplicity))
    return np.concatenate(known).astype(complex)


