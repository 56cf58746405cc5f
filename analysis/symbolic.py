"""G(p) of eq. (15) in closed form, and Theorem 1's limit derived exactly rather than evaluated.

The characteristic matrix of the position loop (eq. 15) and of the observer (eq. 4) is

    M(p) = p I + D_x - X_T(p),   X_T(p) = [x_ij e^{-T_ij p}],   x = w (eq. 15) or b (eq. 4),

and G(p) = M(p)^{-1} = adj M(p) / det M(p). With a virtual leader (Section IV, eq. 25) the
grounded matrix adds diag(x_i0). Weights and delays enter either as exact rationals (the decimal
form of the floats: 0.1 -> 1/10) or as symbols w_{i,j}, T_{i,j}.

The limit lim_{p->0} p G(p) = sigma_S 1 gamma^T quoted in Theorem 1's proof is derived here for
any n by a first-order expansion, every step an exact identity checked in sympy:

    det M(p) = det M(0) + det'(0) p + O(p^2),   det M(0) = det L = 0,
    det'(0)  = tr(adj(M(0)) M'(0))             (Jacobi's formula),   M'(0) = I + [x_ij T_ij],
    adj(L)   = c 1 gamma^T,  c = tr adj L      (rank L = n - 1, L 1 = 0, gamma^T L = 0),
    lim p G(p) = adj(M(0)) / det'(0) = 1 gamma^T / (1 + sum_ij gamma_i x_ij T_ij) = sigma 1 gamma^T.

When the zero root is not simple (no spanning tree) adj(L) = 0 and det'(0) = 0, and the
derivation says so instead of returning a limit.
"""
from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import TYPE_CHECKING, Mapping

import numpy as np
import sympy as sp
from sympy.polys.matrices import DomainMatrix

from .verdicts import Links

if TYPE_CHECKING:
    from .network import Network
    from .system import DelaySystem

# The graph layer and the DelaySystem (scipy.sparse) are imported where a function needs them:
# the exact derivation of plain Links (analysis.verdicts) runs in a child that loads only sympy.

__all__ = [
    "delay_system_sympy",
    "LimitDerivation",
    "ObserverLimit",
    "SymbolicModel",
    "derived_limit",
    "expansion_terms",
    "observer_vbar_exact",
    "symbolic_model",
]

#: The Laplace variable of every expression in this module.
P = sp.Symbol("p")


def _system(obj, which: str | None, leader: bool | None) -> DelaySystem:
    """:func:`analysis.system.as_system`, imported on the first call (module comment above)."""
    from .system import as_system
    return as_system(obj, which, leader)


def _exact(x: float) -> sp.Rational:
    """The rational a float's shortest decimal form denotes (0.1 -> 1/10, not 3602879701896397/2^55)."""
    return sp.Rational(repr(float(x)))


@dataclass(frozen=True)
class _Entries:
    """Weights x_ij, delays T_ij and grounding x_i0 as sympy objects, plus symbol values."""

    X: sp.Matrix
    T: sp.Matrix
    x0: sp.Matrix  # (n, 1); zero without leader grounding
    values: Mapping[sp.Symbol, sp.Rational]


def _entries(system: DelaySystem | Links, exact: bool) -> _Entries:
    """The link weights x_ij, delays T_ij and grounding x_i0 of a network system (or of its links)."""
    which, n = system.which, system.size
    X, T = sp.zeros(n, n), sp.zeros(n, n)
    x0 = sp.zeros(n, 1)
    values: dict[sp.Symbol, sp.Rational] = {}
    for i, j, x, t in zip(system.rows.tolist(), system.cols.tolist(), system.values.tolist(), system.delays.tolist()):
        if exact:
            X[i, j], T[i, j] = _exact(x), _exact(t)
        else:
            xs = sp.Symbol(f"{which}_{{{i + 1},{j + 1}}}", positive=True)
            ts = sp.Symbol(f"T_{{{i + 1},{j + 1}}}", positive=True)
            X[i, j], T[i, j] = xs, ts
            values[xs], values[ts] = _exact(x), _exact(t)
    if system.leader:
        for i in np.flatnonzero(system.grounding > 0).tolist():
            x = float(system.grounding[i])
            if exact:
                x0[i] = _exact(x)
            else:
                xs = sp.Symbol(f"{which}_{{{i + 1},0}}", positive=True)
                x0[i] = xs
                values[xs] = _exact(x)
    return _Entries(X=X, T=T, x0=x0, values=MappingProxyType(values))


def delay_system_sympy(system: DelaySystem, *, exact: bool = True):
    """(M, values, p): the sympy M(p) of any :class:`DelaySystem` (see :meth:`DelaySystem.sympy_matrix`)."""
    if system.is_network:
        e = _entries(system, exact)
        return _matrix_M(e), e.values, P
    M = sp.diag(*[P - _exact(d) for d in system.diagonal.tolist()])
    values: dict[sp.Symbol, sp.Rational] = {}
    for r, c, a, t in zip(system.rows.tolist(), system.cols.tolist(), system.values.tolist(),
                          system.delays.tolist()):
        if exact:
            aval, tval = _exact(a), _exact(t)
        else:
            aval = sp.Symbol(f"a_{{{r + 1},{c + 1}}}" + (f"^{{({t:g})}}" if t else ""), real=True)
            values[aval] = _exact(a)
            tval = sp.S.Zero
            if t:
                tval = sp.Symbol(f"tau_{{{r + 1},{c + 1}}}", positive=True)
                values[tval] = _exact(t)
        M[r, c] -= aval * sp.exp(-tval * P) if t else aval
    return M, MappingProxyType(values), P


def expansion_terms(system, *, which: str | None = None, leader: bool | None = None) -> int:
    """Terms of det M(p)'s Leibniz expansion: the permutations sigma with every M[i, sigma(i)]
    structurally nonzero (the diagonal p + d_i always is), i.e. the permanent of M's 0/1
    pattern, by Ryser's formula over the 2^n column sets. What forming det M(p) and G(p) in
    sympy costs grows with it: the symbolic model's size test, for networks of up to a dozen
    agents (2^n rows of n sums)."""
    system = _system(system, which, leader)
    n = system.size
    pattern = np.eye(n, dtype=np.int64)
    pattern[system.rows, system.cols] = 1
    masks = np.arange(1, 2 ** n, dtype=np.int64)
    chosen = (masks[:, None] >> np.arange(n)) & 1                     # (2^n - 1, n) column sets
    products = np.prod(chosen @ pattern.T, axis=1)                     # prod_i sum_{j in S} a_ij
    signs = np.where((n - chosen.sum(axis=1)) % 2 == 0, 1, -1)
    return int(np.sum(signs * products))


def _matrix_M(e: _Entries) -> sp.Matrix:
    n = e.X.shape[0]
    degree = [sum(e.X.row(i)) + e.x0[i] for i in range(n)]
    return sp.Matrix(n, n, lambda i, j: P + degree[i] if i == j
                     else (-e.X[i, j] * sp.exp(-e.T[i, j] * P) if e.X[i, j] != 0 else sp.S.Zero))


def _matrix_M0(e: _Entries) -> sp.Matrix:
    """M(0) = L_x (+ diag x_i0): the Laplacian of eq. (1), grounded with a leader."""
    n = e.X.shape[0]
    degree = [sum(e.X.row(i)) + e.x0[i] for i in range(n)]
    return sp.Matrix(n, n, lambda i, j: degree[i] if i == j else -e.X[i, j])


def _matrix_M1(e: _Entries) -> sp.Matrix:
    """M'(0) = I + [x_ij T_ij] (d/dp of -x_ij e^{-T_ij p} is x_ij T_ij e^{-T_ij p})."""
    n = e.X.shape[0]
    return sp.eye(n) + e.X.multiply_elementwise(e.T)


def _over_field(*mats: sp.Matrix) -> list[DomainMatrix]:
    """The matrices as DomainMatrices over one field: QQ for rational entries, a fraction field
    of the symbols otherwise. Its elements are canonical (== 0 is a proof) and its arithmetic
    skips sympy's expression trees (5-10x faster on the derivation's 9 x 9 rationals)."""
    dms = [DomainMatrix.from_Matrix(m) for m in mats]
    field = dms[0].domain
    for dm in dms[1:]:
        field = field.unify(dm.domain)
    field = field.get_field()
    return [dm.convert_to(field) for dm in dms]


def _adj_det(A: DomainMatrix, *, adjugate: bool = True):
    """(adj A or None, det A) over A's field, fraction-free: with s the denominators cleared,
    B = s A has entries in the ring (ZZ, or polynomials in the symbols), adj A = adj B / s^(n-1)
    and det A = det B / s^n (the charpoly adjugate runs 5x faster on integers than on
    rationals: no gcd after every operation)."""
    field, n = A.domain, A.shape[0]
    s, B = A.clear_denoms(convert=True)
    if adjugate:
        adj, det = B.adj_det()
    else:
        adj, det = None, B.det()
    s = field.convert_from(s.element, s.domain)     # a DomainScalar of the ring
    det = field.quo(field.convert_from(det, B.domain), s ** n)
    if adj is not None:
        adj = adj.convert_to(field) * field.quo(field.one, s ** (n - 1))
    return adj, det


def _adjugate(A: sp.Matrix) -> sp.Matrix:
    """Exact adjugate of a sympy matrix of rationals or rational functions (see :func:`_adj_det`)."""
    return _adj_det(_over_field(A)[0])[0].to_Matrix()


def _det(A: sp.Matrix):
    """Exact determinant (see :func:`_adj_det`)."""
    dm = _over_field(A)[0]
    return dm.domain.to_sympy(_adj_det(dm)[1])


@dataclass(frozen=True)
class SymbolicModel:
    """M(p), det M(p) and, for small n, G(p) = adj M / det M of eq. (15) (or eq. 4 with ``which="b"``).

    Attributes
    ----------
    system : DelaySystem
        For a network system X = W (position loop, eq. 15) or B (observer, eq. 4), grounded by
        the leader links (M(p) + diag(x_i0), eq. 25) when ``system.leader``.
    exact : bool
        True: entries are exact rationals from the floats' decimal form; False: symbols.
    p : sympy.Symbol
        The Laplace variable.
    M : (n, n) sympy.Matrix
    det : sympy.Expr
        The characteristic quasi-polynomial det M(p).
    G : (n, n) sympy.Matrix or None
        adj M(p) / det M(p) for n <= ``max_full_inverse``; None above, see ``G_note``.
    G_note : str
    limit : (n, n) sympy.Matrix or None
        lim_{p->0} p G(p) by :func:`derived_limit` (None when the zero root is not simple).
    values : mapping Symbol -> Rational
        The numbers the symbols stand for (empty when ``exact``).
    latex : mapping str -> str
        ``"G"`` (or ``"M"`` when G was not formed), ``"det"`` and ``"limit"``.
    """

    system: DelaySystem
    exact: bool
    max_full_inverse: int
    p: sp.Symbol
    M: sp.Matrix
    det: sp.Expr
    G: sp.Matrix | None
    G_note: str
    limit: sp.Matrix | None
    limit_note: str
    values: Mapping[sp.Symbol, sp.Rational]
    latex: Mapping[str, str]


def symbolic_model(system, *, which: str | None = None, leader: bool | None = None, exact: bool = True,
                   max_full_inverse: int = 6) -> SymbolicModel:
    """Build M(p), det M(p), G(p) and lim p G(p) in sympy (eq. 15; eq. 4 with ``which="b"``).

    Parameters
    ----------
    system : DelaySystem or Network
        Any delay system; the limit of p G(p) is derived for network systems only.
    which, leader : optional
        Select a Network's system (leader: pI + D_x + diag(x_i0) - X_T(p), Corollary 1, eq. 25).
    exact : bool
        Exact rationals (True) or symbols w_{i,j}, T_{i,j} (False).
    max_full_inverse : int
        Form G(p) = adj M / det M only up to this many agents (the adjugate of a matrix of
        exponentials grows combinatorially); above it G is None and the LaTeX shows M(p).
    """
    system = _system(system, which, leader)
    M, values, _ = delay_system_sympy(system, exact=exact)
    n = system.size
    det = sp.expand(M.det(method="berkowitz"))
    if n <= max_full_inverse:
        adjM = M.adjugate(method="berkowitz")
        G = adjM / det
        G_note = f"G(p) = adj M(p) / det M(p) formed (n = {n} <= {max_full_inverse})"
    else:
        G = None
        G_note = (f"G(p) not formed: n = {n} > max_full_inverse = {max_full_inverse}; "
                  "M(p) and det M(p) are given instead")
    if system.is_network:
        deriv = derived_limit(system, exact=exact, max_det_check=0)
        limit, limit_note = deriv.limit, deriv.note
    else:
        limit, limit_note = None, "lim p G(p) is derived for network systems only"
    latex = {"det": sp.latex(det), "limit": sp.latex(limit) if limit is not None else "",
             "limit_note": limit_note}
    if G is not None:
        latex["G"] = r"\frac{1}{\det M(p)}" + sp.latex(adjM)
    else:
        latex["M"] = sp.latex(M)
    return SymbolicModel(system=system, exact=exact, max_full_inverse=max_full_inverse, p=P, M=M, det=det,
                         G=G, G_note=G_note, limit=limit, limit_note=limit_note, values=values,
                         latex=MappingProxyType(latex))


@dataclass(frozen=True)
class LimitDerivation:
    """Theorem 1's lim_{p->0} p G(p) derived step by step in exact arithmetic.

    Attributes
    ----------
    network, which, leader, exact : the inputs (see :func:`symbolic_model`); ``network`` is None
        for a derivation from a system's :class:`~analysis.verdicts.Links`.
    M0 : (n, n) sympy.Matrix
        M(0) = L_x (grounded: L_x + diag x_i0).
    det_M0 : sympy.Expr
        det M(0); 0 without a leader, nonzero when the leader reaches every agent.
    adj_M0 : (n, n) sympy.Matrix
    c : sympy.Expr
        tr adj M(0): the product of the nonzero eigenvalues of L when the zero root is simple.
    gamma : (1, n) sympy.Matrix or None
        A row of adj(L) divided by c: the gamma of Lemma 1 (None when c = 0).
    M1 : (n, n) sympy.Matrix
        M'(0) = I + [x_ij T_ij].
    det_derivative : sympy.Expr
        det'(0) = tr(adj M(0) M'(0)) (Jacobi's formula).
    sigma : sympy.Expr or None
        1 / (1 + sum_ij gamma_i x_ij T_ij) (sigma_S of Theorem 1, or sigma_v of eq. 5 with b).
    limit : (n, n) sympy.Matrix or None
        adj M(0) / det'(0); the zero matrix with a leader (no zero root); None when the zero
        root is not simple.
    zero_root_simple : bool
        det M(0) = 0 and det'(0) != 0.
    adj_is_rank_one_1_gammaT : bool
        adj(L) == c 1 gamma^T exactly, with gamma^T L = 0 and sum gamma = 1.
    det_derivative_matches : bool or None
        det'(0) equals d/dp det M(p) at 0 formed column by column; None when skipped
        (``det_check_note``).
    limit_matches_formula : bool
        limit == sigma 1 gamma^T exactly (the closed form of Theorem 1's proof).
    graph_difference : float
        max |gamma - gamma_graph| + |sigma - sigma_graph| against analysis.graph's floats.
    graph_agrees : bool
        ``graph_difference <= graph_tolerance``.
    graph_tolerance : float
        256 n eps kappa, kappa the condition number of L + 1 gamma^T (gamma's float sensitivity).
    note : str
        What was found, in words (e.g. why there is no limit).
    values : mapping Symbol -> Rational
    latex : mapping str -> str
    """

    network: Network | None
    which: str
    leader: bool
    exact: bool
    M0: sp.Matrix
    det_M0: sp.Expr
    adj_M0: sp.Matrix
    c: sp.Expr
    gamma: sp.Matrix | None
    M1: sp.Matrix
    det_derivative: sp.Expr
    sigma: sp.Expr | None
    limit: sp.Matrix | None
    zero_root_simple: bool
    adj_is_rank_one_1_gammaT: bool
    det_derivative_matches: bool | None
    det_check_note: str
    limit_matches_formula: bool
    graph_difference: float
    graph_agrees: bool
    graph_tolerance: float
    note: str
    values: Mapping[sp.Symbol, sp.Rational]
    latex: Mapping[str, str]


def _numeric(expr, values) -> complex:
    return complex(sp.N(sp.sympify(expr).subs(values), 30))


def derived_limit(system, *, which: str | None = None, leader: bool | None = None, exact: bool = True,
                  max_det_check: int = 8) -> LimitDerivation:
    """Derive lim_{p->0} p G(p) = sigma 1 gamma^T (Theorem 1's proof) exactly, for any n.

    Parameters
    ----------
    system : DelaySystem, Network or Links
        A network system: W (sigma_S, Theorem 1) or B (sigma_v, eq. 5); grounded (eq. 25):
        det M(0) != 0 when the leader reaches every agent, hence lim p G(p) = 0 * G(0) = 0.
        Or its :class:`~analysis.verdicts.Links` (with the graph layer's gamma and sigma).
    which, leader : optional
        Select a Network's system.
    exact : bool
        Exact rationals or symbols (see :func:`symbolic_model`).
    max_det_check : int
        Compare det'(0) with the derivative of det M(p) at 0 formed column by column (det is
        multilinear: sum_i det M(0) with column i replaced by M'(0)'s) only up to this many
        agents; above it the check is skipped with a reason.
    """
    if isinstance(system, Links):
        links, network = system, None
    else:
        system = _system(system, which, leader)
        links, network = Links.of(system), system._network()
    which, leader, n = links.which, links.leader, links.size
    e = _entries(links, exact)
    M0, M1 = _matrix_M0(e), _matrix_M1(e)
    # every step in one exact field (QQ, or the symbols' fraction field): == is a proof there
    dM0, dM1 = _over_field(M0, M1)
    K = dM0.domain
    dadj, d_det0 = _adj_det(dM0)
    adj_rows, m1_rows = dadj.to_list(), dM1.to_list()
    d_c = sum((adj_rows[i][i] for i in range(n)), K.zero)
    # tr(adj M(0) M'(0)) = sum_ij adj_ij M'(0)_ji
    d_det1 = sum((adj_rows[i][j] * m1_rows[j][i] for i in range(n) for j in range(n)), K.zero)
    if n <= max_det_check:
        # d/dp det M(p) at 0 depends only on M(0) and M'(0); det is linear in each column, so
        # it is the sum over columns i of det M(0) with column i replaced by M'(0)'s: n exact
        # determinants, formed apart from the adjugate (the polynomial det(M(0) + p M'(0)) and
        # its derivative cost 10x more on 8 agents)
        m0_rows = dM0.to_list()
        direct = K.zero
        for i in range(n):
            swapped = [r0[:i] + [r1[i]] + r0[i + 1:] for r0, r1 in zip(m0_rows, m1_rows)]
            direct += _adj_det(DomainMatrix(swapped, (n, n), K), adjugate=False)[1]
        det_ok = direct == d_det1
        det_note = (f"det'(0) compared with d/dp det M(p) at p = 0 by columns, sum_i det M(0) with column i "
                    f"from M'(0) (n = {n} <= {max_det_check})")
    else:
        det_ok = None
        det_note = (f"d/dp det M(p) at p = 0 not formed by columns: n = {n} > max_det_check = {max_det_check} "
                    f"({n} exact determinants of {n} x {n} matrices)")
    adj, det0, c, det1 = dadj.to_Matrix(), K.to_sympy(d_det0), K.to_sympy(d_c), K.to_sympy(d_det1)
    gamma = sig = limit = None
    rank_one = formula = False
    graph_diff, graph_tol, graph_ok = float("nan"), float("nan"), False
    M0f = np.array((M0.subs(e.values) if e.values else M0).tolist(), dtype=float)
    if leader:
        zero_simple = False
        if d_det0 == K.zero:
            note = ("det M(0) = 0 with the leader links: the leader does not reach every agent, "
                    "so the grounded G(p) keeps a zero root")
        else:
            limit = sp.zeros(n, n)
            formula = True
            note = (f"det M(0) = {det0} != 0: no zero root, so lim p G(p) = 0 * G(0) = 0 "
                    "(Corollary 1, eq. 25)")
    else:
        zero_simple = d_det0 == K.zero and d_det1 != K.zero
        if d_c == K.zero:
            note = ("adj(L) = 0 and det'(0) = tr(adj(L) M'(0)) = 0: the zero root of det M(p) is not "
                    "simple (rank L <= n - 2, no spanning tree), so lim p G(p) is not sigma 1 gamma^T")
        else:
            g = [K.quo(a, d_c) for a in adj_rows[0]]
            # adj(L) = c 1 gamma^T: every row of adj(L) is its first (c gamma^T)
            gamma_L = DomainMatrix([g], (1, n), K) * dM0
            rank_one = (all(row == adj_rows[0] for row in adj_rows) and gamma_L.is_zero_matrix
                        and sum(g, K.zero) == K.one)
            # sum_ij gamma_i x_ij T_ij, x_ij T_ij the off-diagonal of M'(0) - I
            xt = sum((g[i] * m1_rows[i][j] for i in range(n) for j in range(n) if i != j), K.zero)
            d_sig = K.quo(K.one, K.one + xt)
            d_limit = [[K.quo(a, d_det1) for a in row] for row in adj_rows]
            formula = all(row == [d_sig * gi for gi in g] for row in d_limit)
            gamma = sp.Matrix([[K.to_sympy(gi) for gi in g]])
            sig = K.to_sympy(d_sig)
            limit = DomainMatrix(d_limit, (n, n), K).to_Matrix()
            gamma_f = np.array([_numeric(gi, e.values).real for gi in gamma])
            sig_f = _numeric(sig, e.values).real
            kappa = float(np.linalg.cond(M0f + np.outer(np.ones(n), gamma_f)))
            graph_tol = 256.0 * n * np.finfo(float).eps * kappa
            if links.gamma is not None:
                # (None only where the graph layer finds no spanning tree, which c != 0 rules out)
                graph_diff = float(np.max(np.abs(gamma_f - links.gamma)) + abs(sig_f - links.sigma))
                graph_ok = graph_diff <= graph_tol
            note = (f"zero root simple (det'(0) = {'c (1 + sum gamma_i x_ij T_ij)' if not exact else det1}); "
                    "lim p G(p) = adj(L) / det'(0) = sigma 1 gamma^T")
    latex = {"adj_M0": sp.latex(adj), "det_derivative": sp.latex(det1),
             "limit": sp.latex(limit) if limit is not None else r"\text{no simple zero root}"}
    if sig is not None:
        latex["sigma"] = sp.latex(sig)
        latex["gamma"] = sp.latex(gamma)
    return LimitDerivation(network=network, which=which, leader=leader, exact=exact, M0=M0,
                           det_M0=det0, adj_M0=adj, c=c, gamma=gamma, M1=M1, det_derivative=det1,
                           sigma=sig, limit=limit, zero_root_simple=bool(zero_simple),
                           adj_is_rank_one_1_gammaT=bool(rank_one), det_derivative_matches=det_ok,
                           det_check_note=det_note, limit_matches_formula=bool(formula),
                           graph_difference=graph_diff, graph_agrees=bool(graph_ok),
                           graph_tolerance=graph_tol, note=note, values=e.values,
                           latex=MappingProxyType(latex))


@dataclass(frozen=True)
class ObserverLimit:
    """The observer's final velocity lim_{t->oo} v(t) = lim_{p->0} p V(p), exact (eq. 4 / eq. 21).

    Without a leader V(p) = G_b(p) v(0) (zero history), so lim p V(p) = lim p G_b(p) v(0)
    = sigma_v 1 gamma_b^T v(0): eq. (5) with gamma of L_b. With the leader (eq. 21, input
    b_i0 q̇_L e^{-T_i0 p} / p) V(p) = G_g(p) [v(0) + diag(b_i0) 1 q̇_L^T e^{-T_i0 p} / p] and
    lim p V(p) = 0 + G_g(0) diag(b_i0) 1 q̇_L^T = 1 q̇_L^T, since (L_b + diag b_i0) 1 = b_0
    (Corollary 1). The final value theorem applies because p V(p) has no pole in Re p >= 0
    (Gershgorin; the only candidate, p = 0, is simple without leader and absent with one).

    Attributes
    ----------
    network : Network
    leader : bool
    qdot0 : (n, m) float array
        v(0) = q̇(0).
    final_velocity : (n, m) sympy.Matrix
        lim p V(p), exact.
    vbar : (1, m) sympy.Matrix
        Its first row (all rows equal when ``consensus``).
    consensus : bool
        Every row of ``final_velocity`` is the same, exactly.
    reference_exact : (1, m) sympy.Matrix
        Eq. (5) with the exact gamma_b and sigma_v of the derivation, or the exact q̇_L.
    matches_exact : bool
        ``vbar == reference_exact`` exactly.
    reference : (m,) float array
        analysis.graph.vbar (eq. 5), or the leader velocity.
    difference : float
        max |vbar - reference| in floats.
    tolerance : float
        16 eps (1 + max|q̇(0)|) times the graph tolerance of the derivation (floats of reference).
    agrees : bool
    derivation : LimitDerivation or None
        The ``which="b"`` derivation (without leader).
    """

    network: Network
    leader: bool
    qdot0: np.ndarray
    final_velocity: sp.Matrix
    vbar: sp.Matrix
    consensus: bool
    reference_exact: sp.Matrix
    matches_exact: bool
    reference: np.ndarray
    difference: float
    tolerance: float
    agrees: bool
    derivation: LimitDerivation | None


def _qdot0(network: Network, qdot0) -> np.ndarray:
    q = np.asarray(qdot0, dtype=float)
    if q.ndim == 1:
        q = q.reshape(-1, 1)
    if q.shape[0] != network.n or not np.all(np.isfinite(q)):
        raise ValueError(f"qdot0 must be a finite ({network.n}, m) array, got shape {q.shape}")
    return q


def observer_vbar_exact(network: Network, qdot0, *, leader: bool = False) -> ObserverLimit:
    """Exact v̄ = lim p G_b(p) v(0) compared with eq. (5); with ``leader`` the limit q̇_L (Corollary 1).

    Parameters
    ----------
    network : Network
    qdot0 : (n, m) array
        Initial velocities, v(0) = q̇(0).
    leader : bool
        Use the leader-grounded observer of eq. (21).
    """
    q = _qdot0(network, qdot0)
    n, m = q.shape
    v0 = sp.Matrix(n, m, lambda i, j: _exact(q[i, j]))
    if leader:
        e = _entries(network.system("b", leader=True), True)
        M0 = _matrix_M0(e)
        dm = DomainMatrix.from_Matrix(M0)
        if dm.det() == dm.domain.zero:
            raise ValueError("the leader does not reach every agent: the grounded observer keeps a "
                             "zero root and v does not converge to the leader velocity")
        qL = sp.Matrix(1, m, lambda _, j: _exact(network.leader.velocity[j]))
        # p G_g(p) v(0) -> 0 (no zero root); p * G_g(p) diag(b0) 1 q̇_L^T e^{-T0 p}/p -> G_g(0) b0 q̇_L^T
        final = (M0.LUsolve(e.x0) * qL).applyfunc(sp.cancel)
        ref_exact = qL
        reference = np.asarray(network.leader.velocity, dtype=float)
        deriv = None
        tol = 16.0 * np.finfo(float).eps * (1.0 + float(np.max(np.abs(reference))))
    else:
        deriv = derived_limit(network.system("b"), exact=True, max_det_check=0)
        if deriv.limit is None:
            raise ValueError("no consensus velocity: " + deriv.note)
        final = (deriv.limit * v0).applyfunc(sp.cancel)
        ref_exact = (deriv.sigma * deriv.gamma * v0).applyfunc(sp.cancel)
        from .graph import check_network
        reference = np.asarray(check_network(network, q).vbar, dtype=float).reshape(m)
        tol = (1.0 + float(np.max(np.abs(q)))) * max(deriv.graph_tolerance, 16.0 * np.finfo(float).eps)
    row = final.row(0)
    consensus = all(final.row(i) == row for i in range(n))
    matches = row == ref_exact
    diff = float(np.max(np.abs(np.array(row.evalf(30), dtype=float).reshape(m) - reference)))
    return ObserverLimit(network=network, leader=leader, qdot0=q, final_velocity=final, vbar=row,
                         consensus=bool(consensus), reference_exact=ref_exact, matches_exact=bool(matches),
                         reference=reference, difference=diff, tolerance=tol, agrees=diff <= tol,
                         derivation=deriv)
