"""What the structure of M(p) tells before any numerics: the zero root and the Gershgorin
certificate of delay-independent stability."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..system import DelaySystem, as_system

__all__ = ["Certificate", "ZeroRoot", "delay_independent_certificate", "zero_root"]


@dataclass(frozen=True)
class ZeroRoot:
    """The root p = 0 of det M(p), identified from the structure of M(0).

    Attributes
    ----------
    present : bool
        M(0) (= L_x, or L_x + G when grounded) is singular.
    simple : bool
        Algebraically simple: geometric multiplicity 1 and gamma^T M'(0) 1 != 0, i.e.
        det'(0) != 0. False without a spanning tree.
    geometric_multiplicity : int
        dim null M(0): the number of source groups (of the follower graph) that no leader link
        grounds (:func:`analysis.graph.spanning_tree`).
    gammaT_Mprime_1 : float or None
        gamma^T M'(0) 1 = 1 + sum_i sum_j gamma_i x_ij T_ij = 1 / sigma (Theorem 1's proof);
        None unless simple in the leaderless case.
    laplacian_product : float or None
        c = product of the nonzero eigenvalues of L_x, from the matrix-tree identity
        c = det(L with row and column r removed) / gamma_r for a root r.
    log10_laplacian_product : float or None
    det_derivative : float or None
        det'(0) = c (1 + sum gamma x T) (float; may overflow to inf for large n).
    log10_det_derivative : float or None
        log10 of det'(0), always finite when det'(0) > 0.
    which, leader : the network system it belongs to (None, False for other systems).
    multiplicity : int or None
        Algebraic multiplicity of p = 0 (order of vanishing of det M): 0, 1 when simple, the
        declared value of a general system; None when it is not known from the structure (a
        network without a spanning tree: at least ``geometric_multiplicity``).
    """

    present: bool
    simple: bool
    geometric_multiplicity: int
    gammaT_Mprime_1: float | None
    laplacian_product: float | None
    log10_laplacian_product: float | None
    det_derivative: float | None
    log10_det_derivative: float | None
    which: str | None
    leader: bool
    multiplicity: int | None = None


def zero_root(system, *, which: str | None = None, leader: bool | None = None) -> ZeroRoot:
    """Structural description of the zero root of det M(p) (Theorem 1's proof).

    For a network system M(0) = L_x (plus G = diag(x_i0) when grounded). The null space of a
    Laplacian has one dimension per source group of the digraph; a grounded group (some member
    has x_i0 > 0) contributes none. When the null space is one-dimensional with right vector 1
    and left vector gamma (gamma^T 1 = 1), adj(L) = c 1 gamma^T and

        det'(0) = tr(adj(M(0)) M'(0)) = c gamma^T M'(0) 1 = c (1 + sum_ij gamma_i x_ij T_ij),

    with M'(0) = I + [x_ij T_ij]; since c > 0 and the bracket is >= 1 the zero root is then
    algebraically simple. Without a spanning tree (two or more source groups) it is not simple.

    Any other :class:`DelaySystem` states its zero root's multiplicity when it is built
    (``zero_multiplicity``, e.g. the double zero of a second-order consensus protocol); this
    function reports it. Without one, M(0)'s rank decides presence only.

    Parameters
    ----------
    system : DelaySystem or Network
        A network is read as ``network.system(which, leader=leader)``.
    which : {"w", "b"}, optional
        W (position subsystem, eq. 15) or B (observer, eq. 4), for a Network.
    leader : bool, optional
        Ground by the leader's links (Corollary 1, eq. 25), for a Network.
    """
    system = as_system(system, which, leader)
    which, leader = system.which, system.leader
    if not system.is_network:
        return _zero_root_declared(system)
    network = system.network
    tree = network.spanning_tree
    ungrounded = [g for g in tree.source_groups if not np.any(system.grounding[list(g)] > 0)]
    mult = len(ungrounded)
    if mult == 0:
        return ZeroRoot(present=False, simple=False, geometric_multiplicity=0, gammaT_Mprime_1=None,
                        laplacian_product=None, log10_laplacian_product=None, det_derivative=None,
                        log10_det_derivative=None, which=which, leader=leader, multiplicity=0)
    if mult > 1:
        return ZeroRoot(present=True, simple=False, geometric_multiplicity=mult, gammaT_Mprime_1=None,
                        laplacian_product=None, log10_laplacian_product=None, det_derivative=0.0,
                        log10_det_derivative=-np.inf, which=which, leader=leader, multiplicity=None)
    if leader:
        return _zero_root_grounded(system, which)
    gamma = system.gamma
    bracket = 1.0 + float(np.sum(gamma[system.rows] * system.values * system.delays))
    # matrix-tree identity: the (r, r) cofactor of L is c * gamma_r
    r = int(np.argmax(gamma))
    keep = np.flatnonzero(np.arange(network.n) != r)
    if network.n == 1:
        log_c = 0.0
    else:
        minor = network.laplacian(which, sparse=True)[keep][:, keep]
        log_c = _log_abs_det_real(minor) - np.log(gamma[r])
    log10_c = log_c / np.log(10.0)
    log10_d = log10_c + np.log10(bracket)
    return ZeroRoot(present=True, simple=True, geometric_multiplicity=1, gammaT_Mprime_1=bracket,
                    laplacian_product=_pow10(log10_c), log10_laplacian_product=float(log10_c),
                    det_derivative=_pow10(log10_d), log10_det_derivative=float(log10_d),
                    which=which, leader=leader, multiplicity=1)


def _zero_root_declared(system: DelaySystem) -> ZeroRoot:
    """A general system: the declared multiplicity, or M(0)'s rank when none was declared."""
    m0 = system.matrix(0.0).real
    s = np.linalg.svd(m0, compute_uv=False) if system.size <= 2000 else None
    if system.zero_multiplicity is not None:
        mult = int(system.zero_multiplicity)
    elif s is not None:
        singular = s[-1] <= 1e3 * system.size * np.finfo(float).eps * max(float(s[0]), 1e-300)
        mult = None if singular else 0
    else:
        mult = None
    if mult == 0:
        return ZeroRoot(present=False, simple=False, geometric_multiplicity=0, gammaT_Mprime_1=None,
                        laplacian_product=None, log10_laplacian_product=None, det_derivative=None,
                        log10_det_derivative=None, which=None, leader=False, multiplicity=0)
    geometric = None
    if s is not None:
        geometric = int(np.sum(s <= 1e3 * system.size * np.finfo(float).eps * max(float(s[0]), 1e-300)))
    return ZeroRoot(present=True, simple=mult == 1, geometric_multiplicity=geometric, gammaT_Mprime_1=None,
                    laplacian_product=None, log10_laplacian_product=None, det_derivative=None,
                    log10_det_derivative=None, which=None, leader=False, multiplicity=mult)


def _pow10(x: float) -> float:
    with np.errstate(over="ignore"):
        return float(np.power(10.0, x))


def _log_abs_det_real(a: sp.spmatrix) -> float:
    if a.shape[0] <= 400:
        _, logdet = np.linalg.slogdet(a.toarray())
        return float(logdet)
    lu = spla.splu(sp.csc_matrix(a))
    return float(np.sum(np.log(np.abs(lu.U.diagonal()))))


def _zero_root_grounded(system: DelaySystem, which: str) -> ZeroRoot:
    """Partially grounded network with one ungrounded source group: dense null vectors."""
    m0 = system.matrix(0.0).real
    u, s, vh = np.linalg.svd(m0)
    right, left = vh[-1].conj(), u[:, -1]
    md = system.derivative(0.0).real
    # adj(M0) = c r l^T / (l^T r) with c the product of the nonzero eigenvalues
    ev = np.linalg.eigvals(m0)
    ev = ev[np.argsort(np.abs(ev))][1:]
    c = float(np.prod(ev).real)
    bracket = float(left @ md @ right / (left @ right))
    d = c * bracket
    return ZeroRoot(present=True, simple=bool(abs(d) > 0), geometric_multiplicity=1,
                    gammaT_Mprime_1=bracket, laplacian_product=c,
                    log10_laplacian_product=float(np.log10(abs(c))), det_derivative=d,
                    log10_det_derivative=float(np.log10(abs(d))), which=which, leader=True,
                    multiplicity=1 if abs(d) > 0 else None)


# ------------------------------------------------------------------------------ certificate
@dataclass(frozen=True)
class Certificate:
    """Delay-independent Gershgorin certificate for M(p) on Re p >= 0.

    Attributes
    ----------
    holds : bool
        M(p) is strictly row diagonally dominant for every Re p >= 0, p != 0, and every delay
        (so det M(p) != 0 there: no root in the closed RHP other than 0).
    margin : float
        The guaranteed dominance gap at unit frequency,
        min_i (sqrt((d_i + g_i)^2 + 1) - d_i) = gap(1), where gap(r) = min_i
        (sqrt((d_i + g_i)^2 + r^2) - d_i) lower-bounds |M_ii(p)| - sum_j |M_ij(p)| on
        Re p >= 0, |p| = r. NaN when ``holds`` is False.
    low_frequency_coefficient : float
        gap(r) >= coefficient * r^2 for r <= 1 without grounding: coefficient =
        1 / (sqrt(d_max^2 + 1) + d_max) (~ 1 / (2 d_max)); NaN when ``holds`` is False.
    zero_excluded : bool
        With grounding: M(0) is nonsingular because every row is reached from a strictly
        dominant (grounded) row (Taussky's theorem on irreducibly dominant matrices).
    margin_at_zero : float
        min over strictly dominant rows of -d_i - r_i (g_i for the grounded rows of a network:
        their dominance gap at p = 0); 0 when no row is strictly dominant.
    offending : str or None
        Why the certificate fails, naming the entry.
    which, leader : the network system it belongs to (None, False for other systems).
    centres, radii : (N,) arrays
        -d_i (= d_i + g_i for a network: the diagonal of M(0)) and r_i = sum_e |a_e| over the
        row's coupling entries (the Gershgorin radii on Re p >= 0).
    """

    holds: bool
    margin: float
    low_frequency_coefficient: float
    zero_excluded: bool
    margin_at_zero: float
    offending: str | None
    which: str | None
    leader: bool
    centres: np.ndarray
    radii: np.ndarray

    def gap(self, r) -> np.ndarray:
        """gap(r) = min_i sqrt(centre_i^2 + r^2) - radius_i for radii r >= 0 (any shape)."""
        r = np.asarray(r, dtype=float)
        g = np.sqrt(self.centres[:, None] ** 2 + r.reshape(-1)[None, :] ** 2) - self.radii[:, None]
        return np.min(g, axis=0).reshape(r.shape)


def delay_independent_certificate(system, *, which: str | None = None,
                                  leader: bool | None = None) -> Certificate:
    """Gershgorin certificate: M(p) strictly diagonally dominant on Re p >= 0, p != 0.

    With M(p) = diag(p - d) - C(p): for Re p >= 0, |C(p)_i row sum| <= r_i = sum_e |a_e| whatever
    the delays, and for d_i <= 0, |p - d_i| >= sqrt(d_i^2 + |p|^2) > r_i whenever |d_i| >= r_i and
    p != 0. So the certificate holds iff every row has d_i <= -r_i (for a network system:
    nonnegative weights, d_i = -(sum_j x_ij + x_i0)); the row-i dominance gap is then at least
    sqrt(d_i^2 + |p|^2) - r_i > 0. It is verified from the data and fails naming the row (and the
    negative entry, if any) otherwise.

    Parameters
    ----------
    system : DelaySystem or Network
    which, leader : select a Network's system (see :func:`zero_root`).
    """
    system = as_system(system, which, leader)
    which, leader = system.which, system.leader
    radii = system.gershgorin_radii(0.0)
    centres = -system.diagonal
    common = dict(which=which, leader=leader, centres=centres.copy(), radii=radii)
    slack = 1e-12 * np.maximum(1.0, np.abs(centres))
    bad_rows = np.flatnonzero((centres < 0) | (centres + slack < radii))
    if bad_rows.size:
        i = int(bad_rows[0])
        negative = np.flatnonzero((system.rows == i) & (system.values < 0))
        if negative.size and system.is_network:
            k = int(negative[0])
            why = (f"link {system.cols[k] + 1} -> {system.rows[k] + 1} has {which}_ij = {system.values[k]} < 0, "
                   "so |sum x e^(-Tp)| <= d_i is not guaranteed")
        elif negative.size:
            k = int(negative[0])
            why = (f"{system.labels[i]}: entry ({system.rows[k] + 1}, {system.cols[k] + 1}) = {system.values[k]} < 0 "
                   f"makes the coupling sum {radii[i]:.6g} exceed |M_ii(0)| = {centres[i]:.6g}")
        else:
            why = (f"{system.labels[i]}: |M_ii(0)| = {centres[i]:.6g} < coupling sum {radii[i]:.6g} "
                   "(or the undelayed diagonal is positive)")
        return Certificate(holds=False, margin=float("nan"), low_frequency_coefficient=float("nan"),
                           zero_excluded=False, margin_at_zero=0.0, offending=why, **common)
    strict = centres - radii > slack
    cert = Certificate(holds=True, margin=0.0, low_frequency_coefficient=0.0, zero_excluded=False,
                       margin_at_zero=0.0, offending=None, **common)
    d_max = float(np.max(radii)) if system.size else 0.0
    if system.is_network:
        zero_ok = bool(leader and not system.zero_root.present)
    else:
        zero_ok = bool(np.all(strict))
    return Certificate(holds=True, margin=float(cert.gap(1.0)),
                       low_frequency_coefficient=float(1.0 / (np.sqrt(d_max ** 2 + 1.0) + d_max)),
                       zero_excluded=zero_ok,
                       margin_at_zero=float(np.min((centres - radii)[strict])) if np.any(strict) else 0.0,
                       offending=None, **common)
