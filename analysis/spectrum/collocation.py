"""Chebyshev collocation of the infinitesimal generator of x'(t) = A_0 x + sum A_k x(t - tau_k)
(Breda, Maset & Vermiglio, SIAM J. Sci. Comput. 27 (2005) 482-495): its eigenvalues approximate
the rightmost characteristic roots; dense LAPACK or sparse shift-invert ARPACK."""
from __future__ import annotations

from math import lgamma

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..system import DelaySystem
from .arnoldi import KrylovSchurNoConvergence, compact_krylov_schur

__all__ = ["DENSE_IGD_LIMIT", "LINEAR_SOLVERS", "NODES_MAX", "NODES_MIN", "SPECTRAL_TARGET", "IterativeSolveError",
           "ShiftInvert", "ShiftInvertError",
           "dense_spectrum", "first_modulus", "igd_matrix", "nodal_times", "nodes_for", "shift_invert_spectrum"]

#: Above this many IGD unknowns n (N + 1) the sparse shift-invert path is used.
DENSE_IGD_LIMIT = 800

def _cheb(nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Chebyshev extremal points x_k = cos(k pi / N), k = 0..N, and the differentiation matrix."""
    k = np.arange(nodes + 1)
    x = np.cos(np.pi * k / nodes)
    c = np.where((k == 0) | (k == nodes), 2.0, 1.0) * (-1.0) ** k
    dx = x[:, None] - x[None, :]
    d = np.outer(c, 1.0 / c) / (dx + np.eye(nodes + 1))
    d -= np.diag(d.sum(axis=1))
    return x, d


def _lagrange_at(x: np.ndarray, s: np.ndarray) -> np.ndarray:
    """(len(s), N+1) Lagrange basis on the Chebyshev points x evaluated at s (barycentric)."""
    nodes = x.size - 1
    wts = (-1.0) ** np.arange(nodes + 1)
    wts[[0, -1]] *= 0.5
    diff = s[:, None] - x[None, :]
    hit = np.abs(diff) < 1e-15
    diff[hit] = 1.0
    q = wts[None, :] / diff
    out = q / q.sum(axis=1, keepdims=True)
    rows = np.flatnonzero(hit.any(axis=1))
    out[rows] = hit[rows].astype(float)
    return out


def igd_matrix(system: DelaySystem, nodes: int, *, sparse: bool):
    """The N (nodes + 1) square IGD matrix of x' = A_0 x + sum_e a_e E_e x(t - tau_e).

    Unknowns are u_k = phi(theta_k) at theta_k = tau (x_k - 1) / 2 (theta_0 = 0,
    theta_N = -tau_max), ordered node-major. Block row 0 is the DDE at theta = 0 with delayed
    values read from the interpolant; block rows 1..N are phi' = (2 / tau) D phi.
    """
    n, tau = system.size, system.tau_max
    x, d = _cheb(nodes)
    d = d * (2.0 / tau)
    ell = _lagrange_at(x, 1.0 - 2.0 * system.delays / tau)                # (E, N+1)
    k = np.arange(nodes + 1)
    rows_link = np.repeat(system.rows, nodes + 1)
    cols_link = (k[None, :] * n + system.cols[:, None]).ravel()
    vals_link = (system.values[:, None] * ell).ravel()
    kk, ll = np.meshgrid(np.arange(1, nodes + 1), k, indexing="ij")     # (N, N+1)
    ii = np.arange(n)
    rows_d = (kk[:, :, None] * n + ii[None, None, :]).ravel()
    cols_d = (ll[:, :, None] * n + ii[None, None, :]).ravel()
    vals_d = np.repeat(d[1:, :].ravel(), n)
    rows = np.concatenate([ii, rows_link, rows_d])
    cols = np.concatenate([ii, cols_link, cols_d])
    vals = np.concatenate([system.diagonal, vals_link, vals_d])
    size = n * (nodes + 1)
    if sparse:
        return sp.csc_matrix((vals, (rows, cols)), shape=(size, size))
    a = np.zeros((size, size))
    np.add.at(a, (rows, cols), vals)
    return a


#: Spectral accuracy aimed at by the node rule (Newton then refines to ``tol``).
SPECTRAL_TARGET = 1e-8
NODES_MIN = 12
NODES_MAX = 160


def nodes_for(modulus: float, tau_max: float, *, target: float = SPECTRAL_TARGET) -> int:
    """Chebyshev nodes N resolving exp(lambda theta) on [-tau_max, 0] for |lambda| <= modulus.

    With z = modulus * tau_max / 2, the Chebyshev coefficients of exp(z s) on [-1, 1] are
    2 I_k(z) <= 2 (|z|/2)^k / k! (relative to the function's size), so N is the smallest
    integer >= NODES_MIN with 2 (|z|/2)^(N+1) / (N+1)! <= target.
    """
    z = 0.5 * modulus * tau_max
    log_t = np.log(target / 2.0)
    nodes = NODES_MIN
    while nodes < NODES_MAX and (nodes + 1) * np.log(max(z / 2.0, 1e-300)) - lgamma(nodes + 2) > log_t:
        nodes += 1
    return nodes



def dense_spectrum(system: DelaySystem, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    """Every eigenvalue of the dense IGD matrix, and the eigenvectors' values at theta = 0."""
    a = igd_matrix(system, nodes, sparse=False)
    lam, vec = sla.eig(a, check_finite=False, overwrite_a=True)
    return lam, vec[:system.size]


#: Above this many states the collocated characteristic matrix M_N(sigma) is factorised sparse.
DENSE_LU_LIMIT = 400
#: Above this many states M_N(sigma) is solved iteratively (Jacobi-preconditioned BiCGSTAB, GMRES
#: when it stalls) at every shift, never by a sparse LU: the fill of the LU grows like N_c^2 on
#: expander-like graphs (the 9,926-state block of a 10,000-agent random digraph hearing 5 agents:
#: 24 million entries and 62 s for one complex LU with the best of SuperLU's orderings, against
#: ~15 ms for one preconditioned BiCGSTAB solve to 1e-13).
ITERATIVE_LIMIT = 3000
#: Relative residual of the iterative solves: shift-invert Arnoldi needs the operator to about this.
ITERATIVE_RTOL = 1e-13
#: ... or, for Ritz values wanted to a looser ``tol``, to this fraction of it: the operator's error
#: then moves them by a thousandth of what the tolerance allows (one cover shift of the
#: 10,000-agent benchmark's block at tol 1e-8: 32 BiCGSTAB iterations per solve instead of 39).
ITERATIVE_TOL_FRACTION = 1e-3


class ShiftInvert:
    """(A_N - sigma I)^{-1} for the Chebyshev IGD matrix A_N, through an N_c x N_c solve.

    Write a nodal vector as u_k = phi(theta_k), k = 0..N. The rows k >= 1 of (A_N - sigma I) u = f
    read (D_rr - sigma I) U_r + D_r0 u_0 = F_r (D = (2 / tau_max) x the Chebyshev matrix), so
    U_r = S F_r + g_r u_0^T with S = (D_rr - sigma I)^{-1}, g_r = -S D_r0, g_0 = 1: the
    collocation of phi' = sigma phi + f with phi(0) = u_0. Row 0 then becomes

        -M_N(sigma) u_0 = f_0 - sum_e a_e (ell_e . h[:, col_e]) e_{row_e},     h = [0; S F_r],

    where M_N(sigma) = diag(sigma - d) - sum_e a_e eta_e E_e and eta_e = ell_e . g is the
    collocated e^{-tau_e sigma} (ell_e: the Lagrange basis at theta = -tau_e). So one solve costs
    an N x N product per state, a gather over the coupling entries and one solve with M_N(sigma),
    which has M's sparsity: dense LU for small blocks, sparse LU for medium ones, and
    Jacobi-preconditioned BiCGSTAB for large ones (``solver`` chooses: "dense", "sparse-lu" or
    "iterative"; default by size). Every iterative solve is checked on its true residual, which
    must reach ``rtol`` (never asked below ITERATIVE_RTOL).

    Real shifts use real arithmetic throughout.
    """

    def __init__(self, system: DelaySystem, nodes: int, sigma: complex, *, solver: str | None = None,
                 rtol: float = ITERATIVE_RTOL):
        if solver not in (None, *LINEAR_SOLVERS):
            raise ValueError(f"solver must be one of {sorted(LINEAR_SOLVERS)}, got {solver!r}")
        self.system, self.nodes = system, int(nodes)
        sigma = complex(sigma)
        self.real = sigma.imag == 0.0
        self.sigma = sigma.real if self.real else sigma
        dtype = float if self.real else complex
        tau = system.tau_max
        x, dmat = _cheb(self.nodes)
        dmat = dmat * (2.0 / tau)
        self.ell = _lagrange_at(x, 1.0 - 2.0 * system.delays / tau)              # (E, N+1)
        drr = dmat[1:, 1:] - self.sigma * np.eye(self.nodes)
        self.S = np.linalg.inv(drr.astype(dtype))
        self.g = np.concatenate([[1.0], -self.S @ dmat[1:, 0]]).astype(dtype)
        eta = self.ell @ self.g
        n = system.size
        self.coef = system.values * eta                                             # (E,)
        diag = self.sigma - system.diagonal
        m = sp.csr_matrix((-self.coef, (system.rows, system.cols)), shape=(n, n), dtype=dtype)
        m = (m + sp.diags(diag.astype(dtype))).tocsr()
        self.matrix = m
        # the delayed terms' reading of h_r: rhs_i = sum_e a_e (ell_e . h_r[:, col_e]) over row i's
        # entries, with h_r state-major ((N_c, N)): compiled for complex data, else one sparse
        # N_c x N N_c product (no gather)
        weights = system.values[:, None] * self.ell[:, 1:]                          # (E, N)
        k = np.arange(self.nodes)
        self.coupling = sp.csr_matrix(
            (weights.ravel(), (np.repeat(system.rows, self.nodes), (system.cols[:, None] * self.nodes + k).ravel())),
            shape=(n, self.nodes * n))
        self._coupling_kernel = _native_coupling(system, weights)
        if solver is None:
            solver = "dense" if n <= DENSE_LU_LIMIT else "sparse-lu" if n <= ITERATIVE_LIMIT else "iterative"
        self.solver_kind = solver
        self.solver = LINEAR_SOLVERS[solver](m, diag.astype(dtype), rtol=max(float(rtol), ITERATIVE_RTOL))
        self.dtype = dtype
        self.solves = 0

    def head(self, f0: np.ndarray, hr_t: np.ndarray) -> np.ndarray:
        """u_0 of (A_N - sigma I)^{-1} f from f_0 and h_r = S F_r held state-major: ``hr_t`` is
        (N_c, N), h_r's transpose, with its rows contiguous. The one N_c x N_c solve."""
        if self._coupling_kernel is not None and np.iscomplexobj(hr_t):
            rhs_c = self._coupling_kernel(hr_t)
        else:
            flat = np.ascontiguousarray(hr_t).reshape(-1)
            if np.isrealobj(flat):
                rhs_c = self.coupling @ flat
            else:
                # real entries times a complex vector: both parts in one pass, without a complex copy of them
                rhs_c = (self.coupling @ flat.view(np.float64).reshape(-1, 2)).view(complex).reshape(-1)
        self.solves += 1
        rhs = f0 - rhs_c
        if self.real and np.iscomplexobj(rhs):
            # a real M_N(sigma) on complex data (the compact eigensolver's complex arithmetic)
            return -(self.solver(np.ascontiguousarray(rhs.real)) + 1j * self.solver(np.ascontiguousarray(rhs.imag)))
        return -self.solver(rhs)

    def solve(self, f: np.ndarray) -> np.ndarray:
        n, nodes = self.system.size, self.nodes
        F = np.asarray(f).reshape(nodes + 1, n)
        hr_t = F[1:].T @ self.S.T                                                    # (n, N)
        u0 = self.head(F[0], hr_t)
        out = np.empty((nodes + 1, n), dtype=np.result_type(self.dtype, F.dtype))
        out[0] = u0
        out[1:] = hr_t.T + self.g[1:, None] * u0[None, :]
        return out.reshape(-1)


def _native_coupling(system: DelaySystem, weights: np.ndarray):
    """:meth:`ShiftInvert.head`'s reading of the delayed terms on the compiled kernel
    (``delaycons/csrc/shiftinvert.c``): h_t ((N_c, N) complex, rows contiguous) -> rhs (N_c,),
    or None where the kernel is not built or turned off."""
    import ctypes

    from delaycons import native

    if not native.available():
        return None
    fn = native.function("dc_coupling", None, (ctypes.c_int64,) + (ctypes.c_void_p,) * 3
                         + (ctypes.c_int64, ctypes.c_void_p, ctypes.c_int64, ctypes.c_void_p))
    n, nodes = system.size, weights.shape[1]
    order = np.argsort(system.rows, kind="stable")
    indptr = np.concatenate([[0], np.cumsum(np.bincount(system.rows, minlength=n))]).astype(np.int64)
    cols = np.ascontiguousarray(system.cols[order], dtype=np.int64)
    coef = np.ascontiguousarray(weights[order], dtype=float)

    def reading(h_t, _keep=(indptr, cols, coef)):             # _keep: what the pointers point into
        if h_t.strides[1] != h_t.itemsize or h_t.dtype != complex:
            h_t = np.ascontiguousarray(h_t, dtype=complex)
        out = np.empty(n, dtype=complex)
        fn(n, indptr.ctypes.data, cols.ctypes.data, coef.ctypes.data, nodes, h_t.ctypes.data,
           h_t.strides[0] // h_t.itemsize, out.ctypes.data)
        return out
    return reading


def _dense_lu(m: sp.csr_matrix, diag: np.ndarray, *, rtol: float):
    # (a direct solve: exact to rounding whatever rtol asks)
    lu = sla.lu_factor(m.toarray(), check_finite=False)
    return lambda b: sla.lu_solve(lu, b, check_finite=False)


def _sparse_lu(m: sp.csr_matrix, diag: np.ndarray, *, rtol: float):
    return spla.splu(sp.csc_matrix(m), permc_spec="MMD_AT_PLUS_A").solve


def _iterative(m: sp.csr_matrix, diag: np.ndarray, *, rtol: float):
    """x = m^{-1} b by BiCGSTAB on the Jacobi-scaled system (I - K) x = b / diag: K's spectrum is
    a bulk well inside the unit disc plus a few outliers (the modes near roots), which BiCGSTAB
    handles in a few dozen iterations without GMRES's growing orthogonalisation. A stalled
    BiCGSTAB is continued by restarted GMRES; a solve that misses ``rtol`` on its true residual
    raises IterativeSolveError (no inaccurate operator reaches Arnoldi)."""
    n = m.shape[0]
    inv_diag = 1.0 / diag
    scaled = sp.diags(inv_diag) @ m
    scaled = scaled.tocsr()
    compiled = _native_bicgstab(scaled)

    def solve(b):
        rhs = inv_diag * b
        norm = np.linalg.norm(rhs)
        if norm == 0.0:
            return np.zeros_like(rhs)
        if compiled is not None and np.iscomplexobj(rhs):
            x, info = compiled(rhs, rtol, ITERATIVE_MAXITER)
        else:
            x, info = spla.bicgstab(scaled, rhs, rtol=rtol, atol=0.0, maxiter=ITERATIVE_MAXITER)
        err = np.linalg.norm(scaled @ x - rhs) / norm
        if info != 0 or err > 10 * rtol:
            x, info = spla.gmres(scaled, rhs, x0=x, rtol=rtol, atol=0.0, restart=80, maxiter=20)
            err = np.linalg.norm(scaled @ x - rhs) / norm
            if err > 10 * rtol:
                raise IterativeSolveError(f"BiCGSTAB and GMRES on the collocated M(sigma) ({n} states) reach a "
                                          f"relative residual of only {err:.2e} (wanted {rtol:g})")
        return x
    return solve


def _native_bicgstab(scaled: sp.csr_matrix):
    """BiCGSTAB on the compiled kernel (``delaycons/csrc/shiftinvert.c``) for a complex matrix:
    (b, rtol, maxiter) -> (x, info) with scipy's info (0 converged, > 0 not, < 0 breakdown), or
    None where the kernel is not built or turned off, or the matrix is real."""
    import ctypes

    from delaycons import native

    if not np.iscomplexobj(scaled.data) or not native.available():
        return None
    fn = native.function("dc_bicgstab", ctypes.c_int64,
                         (ctypes.c_int64,) + (ctypes.c_void_p,) * 5 + (ctypes.c_double, ctypes.c_int64, ctypes.c_void_p))
    n = scaled.shape[0]
    indptr, indices = (np.ascontiguousarray(a, dtype=np.int64) for a in (scaled.indptr, scaled.indices))
    data = np.ascontiguousarray(scaled.data, dtype=complex)

    def solve(b, rtol, maxiter, _keep=(indptr, indices, data)):      # _keep: what the pointers point into
        b = np.ascontiguousarray(b, dtype=complex)
        x = np.empty(n, dtype=complex)
        work = np.empty(5 * n, dtype=complex)          # per call: the solver may be shared by threads
        its = fn(n, indptr.ctypes.data, indices.ctypes.data, data.ctypes.data, b.ctypes.data, x.ctypes.data,
                 float(rtol), int(maxiter), work.ctypes.data)
        return x, 0 if its >= 0 else (maxiter if its == -1 else -1)
    return solve


#: Iterations of one BiCGSTAB solve at most before GMRES takes over.
ITERATIVE_MAXITER = 1200

#: How M_N(sigma) is solved, by name (:class:`ShiftInvert`'s ``solver``).
LINEAR_SOLVERS = {"dense": _dense_lu, "sparse-lu": _sparse_lu, "iterative": _iterative}


#: Above this many states a complex shift's eigenvalues come from :func:`~.arnoldi.compact_krylov_schur`
#: (ARPACK's sweeps over its nodal vectors cost more than the solves there; below it the solves are
#: cheap and ARPACK's compiled loop wins). Real shifts stay with ARPACK in real arithmetic.
COMPACT_LIMIT = ITERATIVE_LIMIT
#: The Krylov eigensolvers of :func:`shift_invert_spectrum`.
EIGENSOLVERS = ("arpack", "compact")
#: Implicit restarts of ARPACK per shift before ShiftInvertError: the wanted eigenvalues of a
#: shift converge in a few dozen restarts unless many lie at nearly the same distance from it
#: (a dense cloud of roots), where more restarts would only postpone the failure.
ARPACK_RESTARTS = 300
#: ... of which the first Krylov space (ncv = max(2 nev + 1, nev + 20)) gets this many; a shift
#: that has not converged by then starts again on a space twice as wide, which tells equidistant
#: eigenvalues apart (a cover shift of the 10,000-agent benchmark's block at height 8.5, 16
#: eigenvalues within 0.665-0.685 of it: 300 restarts and 3,303 solves failed on 36 vectors,
#: 64 converged in 120 s). A caller that expects equidistant eigenvalues starts on the wide space
#: (``wide``): at that shift 60 restarts on 36 vectors fail in ~35 s, then 72 vectors converge in
#: ~40 s (three start vectors).
FIRST_RESTARTS = 60


class ShiftInvertError(ArithmeticError):
    """Shift-invert Arnoldi did not converge to the eigenvalues nearest its shift."""


class IterativeSolveError(ArithmeticError):
    """An iterative solve did not reach its tolerance on the collocated characteristic matrix."""


def shift_invert_spectrum(system: DelaySystem, nodes: int, sigma: complex, nev: int, *,
                          rng: np.random.Generator, solver: str | None = None,
                          tol: float = 1e-12, wide: bool = False, spaces: list | None = None,
                          eigensolver: str | None = None,
                          start: tuple[complex, np.ndarray] | None = None) -> tuple[np.ndarray, np.ndarray, float]:
    """The ``nev`` IGD eigenvalues nearest ``sigma`` by shift-invert Arnoldi on :class:`ShiftInvert`.

    Returns the eigenvalues, their eigenvectors' values at theta = 0 ((N_c, K)) and the radius of
    the disc around sigma that they fill: every IGD eigenvalue closer to sigma than that radius
    is among them (the nev of largest |1 / (lambda - sigma)|). The start vector is drawn from
    ``rng``, so the same input gives the same eigenvalues. ``solver`` names how M_N(sigma) is
    solved (:class:`ShiftInvert`); ``tol`` is ARPACK's relative accuracy of the Ritz values, and
    the radius is shrunk by 100 ``tol`` (at least 1e-9) so that the farthest Ritz value's error
    cannot carry an eigenvalue across it. ``wide`` skips the first Krylov space and starts on
    the one twice as wide (see FIRST_RESTARTS); ``spaces``, when given, gets the size of each
    space tried. ``eigensolver`` is "arpack" (scipy's ARPACK on the nodal vectors) or "compact"
    (:func:`~.arnoldi.compact_krylov_schur`, one cycle length: the wide space); by default
    compact for complex shifts on blocks above COMPACT_LIMIT states, ARPACK otherwise.
    ``start`` = (lambda, v), an eigenvalue estimate and its vector at theta = 0, starts the
    compact solver's Krylov space on the nodal vector e^{lambda theta_k} v (perturbed randomly by
    1e-6 relative), which converges to that eigenvalue in a few steps where a random start needs
    a full cycle; a real shift then runs in complex arithmetic.
    """
    if eigensolver not in (None, *EIGENSOLVERS):
        raise ValueError(f"eigensolver must be one of {EIGENSOLVERS}, got {eigensolver!r}")
    op = ShiftInvert(system, nodes, sigma, solver=solver, rtol=ITERATIVE_TOL_FRACTION * tol)
    size = system.size * (nodes + 1)
    nev = int(min(nev, size - 2))
    if eigensolver is None:
        eigensolver = "compact" if start is not None or (not op.real and system.size > COMPACT_LIMIT) else "arpack"
    elif start is not None and eigensolver != "compact":
        raise ValueError(f"a start eigenpair needs the compact eigensolver, not {eigensolver!r}")
    ncv = min(size, max(2 * nev + 1, nev + 20))
    wider = min(size, 2 * ncv)
    if eigensolver == "compact":
        space = min(wider, size - 1)
        tries = ((space, ARPACK_RESTARTS),)
    else:
        tries = ((ncv, min(FIRST_RESTARTS, ARPACK_RESTARTS)), (wider, ARPACK_RESTARTS)) if wider > ncv else \
            ((ncv, ARPACK_RESTARTS),)
        if wide:
            tries = tries[-1:]
    solve = compact_krylov_schur if eigensolver == "compact" else _arpack
    if start is not None:
        start = (np.exp(complex(start[0]) * nodal_times(nodes, system.tau_max)), np.asarray(start[1]))
    for space, restarts in tries:
        if spaces is not None:
            spaces.append(space)
        try:
            mu, vec = solve(op, nev, space=space, tol=tol, rng=rng, restarts=restarts, start=start)
            break
        except (spla.ArpackNoConvergence, KrylovSchurNoConvergence) as exc:
            compact = isinstance(exc, KrylovSchurNoConvergence)
            converged = exc.converged if compact else len(exc.eigenvalues)
            why = f" ({exc.why})" if compact and exc.why else ""
    else:
        raise ShiftInvertError(f"shift-invert Arnoldi ({eigensolver}) at sigma = {complex(sigma):.6g} on "
                               f"{system.size} states x {nodes + 1} nodes: {converged} of the {nev} eigenvalues "
                               f"nearest sigma converged in {tries[-1][1]} restarts on {tries[-1][0]} Krylov vectors "
                               f"({op.solves} solves in all); the eigenvalues there are too close together in "
                               f"distance from sigma to be told apart{why}") from None
    lam = complex(sigma) + 1.0 / mu
    vec = vec[:system.size]
    # every eigenvalue strictly closer to sigma than the farthest one returned was returned
    radius = float(np.max(np.abs(lam - complex(sigma)))) * (1.0 - max(1e-9, 100.0 * tol))
    if op.real:
        # a real operator's eigenvalues pair up; ARPACK may return one of the farthest pair
        scale = np.maximum(1.0, np.abs(lam))
        missing = [i for i in range(lam.size) if abs(lam[i].imag) > 1e-10 * scale[i]
                   and np.min(np.abs(lam - lam[i].conjugate())) > 1e-8 * scale[i]]
        lam = np.concatenate([lam, lam[missing].conj()])
        vec = np.concatenate([vec, vec[:, missing].conj()], axis=1)
    return lam, vec, radius


def nodal_times(nodes: int, tau_max: float) -> np.ndarray:
    """theta_k = tau_max (x_k - 1) / 2, k = 0..N: the times of the IGD's nodal unknowns."""
    return 0.5 * tau_max * (_cheb(nodes)[0] - 1.0)


def _arpack(op: ShiftInvert, nev: int, *, space: int, tol: float, rng: np.random.Generator, restarts: int,
            start: None = None):
    """scipy's ARPACK on the nodal vectors: (mu, vec) of the nev largest |mu| (from a random start:
    ARPACK fills its whole first space before it tests convergence, so a start near the answer
    would save nothing)."""
    size = op.system.size * (op.nodes + 1)
    lin = spla.LinearOperator((size, size), matvec=op.solve, dtype=op.dtype)
    v0 = rng.standard_normal(size)
    if op.dtype is complex:
        v0 = v0 + 1j * rng.standard_normal(size)
    return spla.eigs(lin, k=nev, which="LM", tol=tol, v0=v0, ncv=space, maxiter=restarts)


def first_modulus(system: DelaySystem, k: int) -> float:
    # one Lambert-W branch (|Im| ~ 2 pi / tau_max) per n wanted roots; the rule is corrected
    # upwards from the eigenvalues actually found
    return 2.0 * np.pi * np.ceil(k / system.size) / system.tau_max


