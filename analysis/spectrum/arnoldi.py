"""Compact Krylov-Schur on the shift-inverted collocated generator (A_N - sigma I)^{-1}.

The operator of :class:`~.collocation.ShiftInvert` maps nodal blocks F = (f_0, F_r) to
(u_0, S F_r + g u_0^T): its rows 1..N are the input's rows 1..N mixed by the small N x N
matrix S, plus one new N_c-vector u_0. So every Krylov vector started from a rank-one vector
c x^T has its N + 1 blocks in the span of one orthonormal N_c x r basis Q, which gains one
column per step: the vector is stored as its (N + 1) x r coefficients C (blocks = C Q^T), and
inner products of vectors are those of their coefficients. Arnoldi's orthogonalisation then works
on vectors (N + 1) N_c / r times shorter than the nodal ones (the idea of TOAR and CORK: Kressner
& Roman, Numer. Linear Algebra Appl. 21 (2014) 569-588; Van Beeumen, Meerbergen & Michiels, SIAM
J. Matrix Anal. Appl. 36 (2015) 820-838), and one step costs the N_c x N_c solve plus an (N + 1) x r
by r x N_c product. Restarts are Stewart's Krylov-Schur (SIAM J. Matrix Anal. Appl. 23 (2002)
601-614), after which Q is compressed to the rank its kept vectors use.

ARPACK's implicitly restarted Arnoldi stores all ncv nodal vectors and sweeps them at every
step and restart: on the 9,926-state block of the 10,000-agent benchmark with 27 nodes that was
~70 % of a shift's time, against the solves' ~25 %.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg as sla

__all__ = ["KrylovSchurNoConvergence", "compact_krylov_schur"]

#: Singular values of the kept coefficients below this (relative to the largest) are dropped
#: when Q is compressed at a restart: what they carry is below the vectors' rounding.
RANK_TOL = 1e-14


class KrylovSchurNoConvergence(ArithmeticError):
    """The wanted Ritz values did not converge in the restarts allowed (``converged`` did)."""

    def __init__(self, converged: int, wanted: int, restarts: int, why: str = ""):
        super().__init__(why or f"{converged} of {wanted} Ritz values converged in {restarts} restarts")
        self.converged, self.why = converged, why


def _wanted(hess: np.ndarray, m: int, nev: int, tol: float):
    """The nev Ritz values of largest modulus of the relation's first m columns, their unit
    vectors in the Krylov basis, whether each is converged (residual |h_{m+1} y| <= tol |mu|) and
    the moduli of all m Ritz values, largest first (where a restart cuts)."""
    ev, ys = sla.eig(hess[:m, :m], check_finite=False)
    order = np.argsort(-np.abs(ev), kind="stable")
    moduli = np.abs(ev[order])
    wanted = order[:nev]
    ev, ys = ev[wanted], ys[:, wanted] / np.linalg.norm(ys[:, wanted], axis=0)
    return ev, ys, np.abs(hess[m, :m] @ ys) <= tol * np.abs(ev), moduli


def compact_krylov_schur(op, nev: int, *, space: int, tol: float, rng: np.random.Generator,
                         restarts: int, start: tuple[np.ndarray, np.ndarray] | None = None,
                         check: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The ``nev`` eigenvalues of largest modulus of ``op``'s (A_N - sigma I)^{-1}.

    Parameters
    ----------
    op : ShiftInvert
        Supplies S ((N, N)), g ((N + 1,)) and :meth:`~.collocation.ShiftInvert.head`.
    nev : int
        Eigenvalues wanted.
    space : int
        Krylov vectors per cycle (nev < space).
    tol : float
        A Ritz pair (mu, y) is converged when ||(A_N - sigma I)^{-1} y - mu y|| <= tol |mu| (as
        ARPACK's ``tol``).
    rng : numpy.random.Generator
        Draws the rank-one start vector c x^T.
    restarts : int
        Cycles before :class:`KrylovSchurNoConvergence`.
    start : ((N + 1,), (N_c,)) arrays, optional
        c and x of a start vector c x^T near the wanted eigenvectors (an eigenvector's nodal
        values e^{lambda theta_k} and its value at theta = 0); ``rng`` perturbs it by 1e-6
        relative, so that it still has a part along every eigenvector.
    check : int, optional
        Convergence is also tested every ``check`` steps within a cycle, not only at its end
        (default: every 8 steps from a ``start``, which converges in a few; a random start
        converges only after restarts, and each test costs a dense eigensolve of the cycle).

    Returns
    -------
    mu : (nev,) complex array
        Largest first.
    vec : (N_c, nev) complex array
        The Ritz vectors' blocks at theta = 0 (u_0).
    """
    if check is None:
        check = 8 if start is not None else space
    n, width = op.system.size, op.nodes + 1
    s_mat, g_tail = op.S.astype(complex), op.g[1:].astype(complex)
    keep = nev + (space - nev) // 2
    x = rng.standard_normal(n) + 1j * rng.standard_normal(n)
    c = rng.standard_normal(width) + 1j * rng.standard_normal(width)
    if start is not None:
        c0, x0 = (np.asarray(v, dtype=complex) for v in start)
        c = c0 / np.linalg.norm(c0) + 1e-6 * c / np.linalg.norm(c)
        x = x0 / np.linalg.norm(x0) + 1e-6 * x / np.linalg.norm(x)
    # basis rows (Q^T, so that both products below run on contiguous rows) and coefficients
    qt = np.zeros((space + 1, n), dtype=complex)
    qt[0] = x / np.linalg.norm(x)
    rank = 1
    coef = np.zeros((space + 1, width, space + 1), dtype=complex)
    coef[0, :, 0] = c / np.linalg.norm(c)
    hess = np.zeros((space + 1, space), dtype=complex)
    done = 0                                     # columns of the Krylov-Schur relation so far
    converged = 0

    def result(ev, ys, m):
        head = np.einsum("jr,jw->wr", coef[:m, 0, :rank], ys)
        return ev, (head @ qt[:rank]).T

    for cycle in range(restarts):
        for j in range(done, space):
            cj = coef[j, :, :rank]
            a = s_mat @ cj[1:]                                  # coefficients of S F_r
            blocks = qt[:rank].T @ np.concatenate([cj[:1], a]).T   # f_0 and h_r = S F_r, explicit, state-major
            u0 = op.head(blocks[:, 0], blocks[:, 1:])
            # u_0 against the basis, twice (classical Gram-Schmidt with reorthogonalisation; np.dot,
            # unlike matmul, releases the GIL for a matrix times a vector)
            t = np.dot(qt[:rank], u0.conj()).conj()
            u = u0 - np.dot(qt[:rank].T, t)
            t2 = np.dot(qt[:rank], u.conj()).conj()
            u -= np.dot(qt[:rank].T, t2)
            t += t2
            beta_q = float(np.linalg.norm(u))
            w = np.zeros((width, coef.shape[2]), dtype=complex)
            w[0, :rank] = t
            w[1:, :rank] = a + g_tail[:, None] * t[None, :]
            if beta_q > 1e-13 * float(np.linalg.norm(u0)):
                qt[rank] = u / beta_q
                w[0, rank] = beta_q
                w[1:, rank] = g_tail * beta_q
                rank += 1
            # the new vector against the Krylov basis, twice
            basis = coef[:j + 1, :, :rank].reshape(j + 1, -1)
            wf = w[:, :rank].reshape(-1)
            h = basis.conj() @ wf
            wf = wf - basis.T @ h
            h2 = basis.conj() @ wf
            wf -= basis.T @ h2
            h += h2
            beta = float(np.linalg.norm(wf))
            if not beta > 1e-13 * float(np.linalg.norm(h)):
                raise KrylovSchurNoConvergence(0, nev, cycle, f"the Krylov space became invariant after {j + 1} "
                                               "steps: the start vector lacks a part along some eigenvectors")
            hess[:j + 1, j] = h
            hess[j + 1, j] = beta
            coef[j + 1] = 0.0
            coef[j + 1, :, :rank] = (wf / beta).reshape(width, rank)
            m = j + 1
            if m < space and m > nev and (m - done) % check == 0:
                ev, ys, ok, _ = _wanted(hess, m, nev, tol)
                if ok.all():
                    return result(ev, ys, m)
        ev, ys, ok, moduli = _wanted(hess, space, nev, tol)
        converged = int(ok.sum())
        if ok.all():
            return result(ev, ys, space)
        cut = moduli[keep - 1] * (1.0 - 1e-12)
        tri, z, kept = sla.schur(hess[:space, :space], output="complex", sort=lambda v: abs(v) >= cut,
                                 check_finite=False)
        kept = min(int(kept), space - 1)
        tail = hess[space] @ z                               # the relation's last row, in Schur vectors
        # restart on the kept Schur vectors, then compress the basis to the rank they use
        kept_coef = np.einsum("jlr,jp->plr", coef[:space, :, :rank], z[:, :kept])
        last = coef[space, :, :rank]
        stack = np.concatenate([kept_coef.reshape(-1, rank), last])
        _, sv, vh = np.linalg.svd(stack, full_matrices=False)
        new_rank = int(np.sum(sv > RANK_TOL * sv[0]))
        proj = vh[:new_rank]                                # (new_rank, rank): Q' = Q proj^T
        new_qt = np.zeros((new_rank + space + 1, n), dtype=complex)
        new_qt[:new_rank] = proj @ qt[:rank]
        new_coef = np.zeros((space + 1, width, new_rank + space + 1), dtype=complex)
        new_coef[:kept, :, :new_rank] = kept_coef @ proj.conj().T
        new_coef[kept, :, :new_rank] = last @ proj.conj().T
        qt, coef, rank = new_qt, new_coef, new_rank
        hess = np.zeros((space + 1, space), dtype=complex)
        hess[:kept, :kept] = tri[:kept, :kept]
        hess[kept, :kept] = tail[:kept]
        done = kept
    raise KrylovSchurNoConvergence(converged, nev, restarts)
