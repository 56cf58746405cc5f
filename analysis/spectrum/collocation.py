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

__all__ = ["DENSE_IGD_LIMIT", "NODES_MAX", "NODES_MIN", "SPECTRAL_TARGET", "dense_spectrum",
           "default_shifts", "first_modulus", "igd_matrix", "nodes_for", "sparse_spectrum"]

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
    a = igd_matrix(system, nodes, sparse=False)
    lam, vec = sla.eig(a, check_finite=False, overwrite_a=True)
    return lam, vec[:system.size]


def sparse_spectrum(system: DelaySystem, nodes: int, shifts, nev: int) -> tuple[np.ndarray, np.ndarray]:
    a = igd_matrix(system, nodes, sparse=True)
    size = a.shape[0]
    lams, vecs = np.empty(0, dtype=complex), np.empty((system.size, 0), dtype=complex)
    for sigma in shifts:
        sigma = complex(sigma)
        real = sigma.imag == 0.0          # real shift: real LU and real ARPACK, twice as fast
        dtype = float if real else complex
        shifted = a - (sigma.real if real else sigma) * sp.identity(size, dtype=dtype, format="csc")
        lu = spla.splu(sp.csc_matrix(shifted, dtype=dtype), permc_spec="MMD_AT_PLUS_A")
        inv = spla.LinearOperator((size, size), matvec=lu.solve, dtype=dtype)
        mu, vec = spla.eigs(inv, k=min(nev, size - 2), which="LM", tol=1e-10)
        lam = sigma + 1.0 / mu
        sets = [(lam, vec[:system.size])] if real else [(lam, vec[:system.size]), (lam.conj(), vec[:system.size].conj())]
        # the real problem's conjugates; a set found again from another shift is dropped
        for new_l, new_v in sets:
            if lams.size:
                scale = np.maximum(1.0, np.abs(new_l))
                dist = np.min(np.abs(new_l[:, None] - lams[None, :]), axis=1)
                fresh = dist > 1e-8 * scale
                new_l, new_v = new_l[fresh], new_v[:, fresh]
            lams = np.concatenate([lams, new_l])
            vecs = np.concatenate([vecs, new_v], axis=1)
    return lams, vecs


def default_shifts(system: DelaySystem, attempt: int, found: np.ndarray) -> tuple[complex, ...]:
    """Shift-invert targets: one real shift just right of the imaginary axis (real arithmetic);
    on the second retry, also shifts up the imaginary axis to the largest |Im| found so far."""
    sigma0 = 0.1 * max(float(np.median(np.abs(system.diagonal))), 1e-3)
    if attempt <= 1:
        return (complex(sigma0),)
    top = max(float(np.max(np.abs(found.imag))) if found.size else 0.0, float(np.max(np.abs(system.diagonal))))
    return (complex(sigma0),) + tuple(complex(sigma0, w)
                                      for w in np.linspace(0.0, top, 1 + attempt)[1:])


def first_modulus(system: DelaySystem, k: int) -> float:
    # one Lambert-W branch (|Im| ~ 2 pi / tau_max) per n wanted roots; the rule is corrected
    # upwards from the eigenvalues actually found
    return 2.0 * np.pi * np.ceil(k / system.size) / system.tau_max


