"""Characteristic roots of the delayed consensus dynamics, and certificates about them.

The characteristic matrix (eq. 15 for the position subsystem, eq. 4 for the observer) is

    M(p) = p I + D_x + G - X_T(p),     X_T(p) = [x_ij exp(-T_ij p)],

with ``x = w`` (``which="w"``) or ``x = b`` (``which="b"``), D_x = diag(sum_j x_ij) and, for the
leader-grounded system of Corollary 1 / eq. (25), G = diag(x_i0) (zero otherwise). Its roots are
the characteristic roots of the retarded DDE

    x'(t) = -(D_x + G) x(t) + sum over links x_ij e_i e_j^T x(t - T_ij).

Four independent views are offered:

* :func:`rightmost_roots` -- Chebyshev collocation of the DDE's infinitesimal generator
  (Breda, Maset & Vermiglio, SIAM J. Sci. Comput. 27 (2005) 482-495) followed by Newton
  refinement on the nonlinear eigenproblem M(lambda) v = 0 and an argument-principle check that
  no root to the right of the last one returned was missed;
* :func:`zero_root` -- the structural zero root (M(0) = L) and det'(0) = c (1 + sum gamma x T);
* :func:`rhp_count` -- the argument principle on the closed right half-plane;
* :func:`delay_independent_certificate` -- Gershgorin dominance of M(p) on Re p >= 0, p != 0.
"""
from __future__ import annotations

from dataclasses import dataclass
from math import comb, lgamma

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from .graph import consensus_gamma, spanning_tree
from .network import Network

__all__ = [
    "ArgumentCount",
    "ArgumentCountError",
    "Certificate",
    "RootRefinementError",
    "RootsResult",
    "SpectrumIncompleteError",
    "ZeroRoot",
    "delay_independent_certificate",
    "nodes_for",
    "rhp_count",
    "rightmost_roots",
    "zero_root",
]

#: Above this many IGD unknowns n (N + 1) the sparse shift-invert path is used.
DENSE_IGD_LIMIT = 800
#: Above this many agents residuals are backward errors of the Newton pair, not SVD ratios.
DENSE_SVD_LIMIT = 600
#: Largest admissible phase step (rad) between consecutive contour points.
MAX_PHASE_STEP = 0.5
#: |normalised det| below this at a contour point means the contour passes through a root.
ON_ROOT_THRESHOLD = 1e-9


class RootRefinementError(ArithmeticError):
    """Newton's method on M(lambda) v = 0 did not converge from an IGD eigenvalue."""

    def __init__(self, start: complex, last: complex, residual: float, iterations: int):
        self.start, self.last, self.residual, self.iterations = start, last, residual, iterations
        super().__init__(f"Newton refinement from {start:.6g} did not converge in {iterations} steps "
                         f"(last iterate {last:.6g}, residual {residual:.3g})")


class SpectrumIncompleteError(ArithmeticError):
    """The argument principle counts more roots right of a line than the discretisation found."""

    def __init__(self, line: float, counted: int, found: int):
        self.line, self.counted, self.found = line, counted, found
        super().__init__(f"{counted} roots lie right of Re p = {line:.6g} by the argument principle "
                         f"but the collocation found {found}")


class ArgumentCountError(ArithmeticError):
    """A contour point lies (numerically) on a root, or the phase could not be resolved."""


# ---------------------------------------------------------------------------------- the system
@dataclass(frozen=True)
class _System:
    """The data of M(p) = p I + diag(c) - sum_links x e^{-T p} E_{to, frm}."""

    n: int
    to: np.ndarray
    frm: np.ndarray
    x: np.ndarray
    delay: np.ndarray
    c: np.ndarray          # diagonal D_x + G
    ground: np.ndarray     # G (zeros without leader grounding)

    @property
    def tau_max(self) -> float:
        return float(self.delay.max()) if self.delay.size else 0.0

    def dense(self, p: complex) -> np.ndarray:
        m = np.diag(p + self.c.astype(complex))
        m[self.to, self.frm] -= self.x * np.exp(-self.delay * p)
        return m

    def dense_derivative(self, p: complex) -> np.ndarray:
        m = np.eye(self.n, dtype=complex)
        m[self.to, self.frm] += self.x * self.delay * np.exp(-self.delay * p)
        return m

    def sparse(self, p: complex) -> sp.csc_matrix:
        vals = np.concatenate([p + self.c, -self.x * np.exp(-self.delay * p)])
        idx = np.arange(self.n)
        return sp.csc_matrix((vals, (np.concatenate([idx, self.to]), np.concatenate([idx, self.frm]))),
                             shape=(self.n, self.n))

    def sparse_derivative(self, p: complex) -> sp.csc_matrix:
        vals = np.concatenate([np.ones(self.n), self.x * self.delay * np.exp(-self.delay * p)])
        idx = np.arange(self.n)
        return sp.csc_matrix((vals, (np.concatenate([idx, self.to]), np.concatenate([idx, self.frm]))),
                             shape=(self.n, self.n), dtype=complex)


def _system(network: Network, which: str, leader: bool) -> _System:
    x = np.asarray(network.weights(which), dtype=float)
    c = network.in_degree_weights(which).astype(float)
    ground = np.zeros(network.n)
    if leader:
        if network.leader is None:
            raise ValueError("leader=True but the network has no leader")
        w0, b0, _ = network.leader.dense(network.n)
        ground = np.asarray(w0 if which == "w" else b0, dtype=float)
        c = c + ground
    return _System(n=network.n, to=np.asarray(network.to), frm=np.asarray(network.frm), x=x,
                   delay=np.asarray(network.delay, dtype=float), c=c, ground=ground)


# --------------------------------------------------------------------------------- zero root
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
    which, leader : the system it belongs to.
    """

    present: bool
    simple: bool
    geometric_multiplicity: int
    gammaT_Mprime_1: float | None
    laplacian_product: float | None
    log10_laplacian_product: float | None
    det_derivative: float | None
    log10_det_derivative: float | None
    which: str
    leader: bool


def zero_root(network: Network, *, which: str = "w", leader: bool = False) -> ZeroRoot:
    """Structural description of the zero root of det M(p) (Theorem 1's proof).

    M(0) = L_x (plus G = diag(x_i0) when ``leader``). The null space of a Laplacian has one
    dimension per source group of the digraph; a grounded group (some member has x_i0 > 0)
    contributes none. When the null space is one-dimensional with right vector 1 and left
    vector gamma (gamma^T 1 = 1), adj(L) = c 1 gamma^T and

        det'(0) = tr(adj(M(0)) M'(0)) = c gamma^T M'(0) 1 = c (1 + sum_ij gamma_i x_ij T_ij),

    with M'(0) = I + [x_ij T_ij]; since c > 0 and the bracket is >= 1 the zero root is then
    algebraically simple. Without a spanning tree (two or more source groups) it is not simple.

    Parameters
    ----------
    network : Network
    which : {"w", "b"}
        W (position subsystem, eq. 15) or B (observer, eq. 4).
    leader : bool
        Ground by the leader's links (Corollary 1, eq. 25).
    """
    network.weights(which)
    tree = spanning_tree(network)
    sys_ = _system(network, which, leader)
    ungrounded = [g for g in tree.source_groups if not np.any(sys_.ground[list(g)] > 0)]
    mult = len(ungrounded)
    if mult == 0:
        return ZeroRoot(present=False, simple=False, geometric_multiplicity=0, gammaT_Mprime_1=None,
                        laplacian_product=None, log10_laplacian_product=None, det_derivative=None,
                        log10_det_derivative=None, which=which, leader=leader)
    if mult > 1:
        return ZeroRoot(present=True, simple=False, geometric_multiplicity=mult, gammaT_Mprime_1=None,
                        laplacian_product=None, log10_laplacian_product=None, det_derivative=0.0,
                        log10_det_derivative=-np.inf, which=which, leader=leader)
    if leader:
        return _zero_root_grounded(sys_, which)
    gamma = consensus_gamma(network, which, tree)
    bracket = 1.0 + float(np.sum(gamma[sys_.to] * sys_.x * sys_.delay))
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
                    which=which, leader=leader)


def _pow10(x: float) -> float:
    with np.errstate(over="ignore"):
        return float(np.power(10.0, x))


def _log_abs_det_real(a: sp.spmatrix) -> float:
    if a.shape[0] <= 400:
        _, logdet = np.linalg.slogdet(a.toarray())
        return float(logdet)
    lu = spla.splu(sp.csc_matrix(a))
    return float(np.sum(np.log(np.abs(lu.U.diagonal()))))


def _zero_root_grounded(sys_: _System, which: str) -> ZeroRoot:
    """Partially grounded network with one ungrounded source group: dense null vectors."""
    m0 = sys_.dense(0.0).real
    u, s, vh = np.linalg.svd(m0)
    right, left = vh[-1].conj(), u[:, -1]
    md = sys_.dense_derivative(0.0).real
    # adj(M0) = c r l^T / (l^T r) with c the product of the nonzero eigenvalues
    ev = np.linalg.eigvals(m0)
    ev = ev[np.argsort(np.abs(ev))][1:]
    c = float(np.prod(ev).real)
    bracket = float(left @ md @ right / (left @ right))
    d = c * bracket
    return ZeroRoot(present=True, simple=bool(abs(d) > 0), geometric_multiplicity=1,
                    gammaT_Mprime_1=bracket, laplacian_product=c,
                    log10_laplacian_product=float(np.log10(abs(c))), det_derivative=d,
                    log10_det_derivative=float(np.log10(abs(d))), which=which, leader=True)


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
        min over grounded rows of g_i (their dominance gap at p = 0); 0 without grounding.
    offending : str or None
        Why the certificate fails, naming the entry.
    which, leader : the system it belongs to.
    centres, radii : (n,) arrays
        d_i + g_i (the diagonal of M(0)) and d_i = sum_j |x_ij| (Gershgorin radii on Re p >= 0).
    """

    holds: bool
    margin: float
    low_frequency_coefficient: float
    zero_excluded: bool
    margin_at_zero: float
    offending: str | None
    which: str
    leader: bool
    centres: np.ndarray
    radii: np.ndarray

    def gap(self, r) -> np.ndarray:
        """gap(r) = min_i sqrt(centre_i^2 + r^2) - radius_i for radii r >= 0 (any shape)."""
        r = np.asarray(r, dtype=float)
        g = np.sqrt(self.centres[:, None] ** 2 + r.reshape(-1)[None, :] ** 2) - self.radii[:, None]
        return np.min(g, axis=0).reshape(r.shape)


def delay_independent_certificate(network: Network, *, which: str = "w",
                                  leader: bool = False) -> Certificate:
    """Gershgorin certificate: M(p) strictly diagonally dominant on Re p >= 0, p != 0.

    For Re p >= 0 and nonnegative weights, |sum_j x_ij e^{-T_ij p}| <= sum_j x_ij = d_i and
    |p + d_i + g_i| >= sqrt((d_i + g_i)^2 + |p|^2) > d_i for p != 0, whatever the delays; so
    the row-i dominance gap is at least sqrt((d_i + g_i)^2 + |p|^2) - d_i > 0. The certificate is
    verified from the data: it fails (naming the link) when a weight is negative.

    Parameters
    ----------
    network : Network
    which : {"w", "b"}
    leader : bool
        Grounded system (eq. 25); also certifies p = 0 when the leader reaches every agent.
    """
    network.weights(which)
    sys_ = _system(network, which, leader)
    radii = np.bincount(sys_.to, weights=np.abs(sys_.x), minlength=sys_.n)
    common = dict(which=which, leader=leader, centres=sys_.c.copy(), radii=radii)
    bad = np.flatnonzero(~np.isfinite(sys_.x) | (sys_.x < 0))
    if bad.size:
        k = int(bad[0])
        return Certificate(holds=False, margin=float("nan"), low_frequency_coefficient=float("nan"),
                           zero_excluded=False, margin_at_zero=0.0,
                           offending=(f"link {sys_.frm[k] + 1} -> {sys_.to[k] + 1} has "
                                      f"{which}_ij = {sys_.x[k]} < 0, so |sum x e^(-Tp)| <= d_i "
                                      "is not guaranteed"), **common)
    if np.any(sys_.ground < 0):
        i = int(np.flatnonzero(sys_.ground < 0)[0])
        return Certificate(holds=False, margin=float("nan"), low_frequency_coefficient=float("nan"),
                           zero_excluded=False, margin_at_zero=0.0,
                           offending=f"leader weight of agent {i + 1} is negative", **common)
    grounded = sys_.ground > 0
    cert = Certificate(holds=True, margin=0.0, low_frequency_coefficient=0.0, zero_excluded=False,
                       margin_at_zero=0.0, offending=None, **common)
    d_max = float(np.max(radii)) if sys_.n else 0.0
    zero_ok = bool(leader and not zero_root(network, which=which, leader=True).present)
    return Certificate(holds=True, margin=float(cert.gap(1.0)),
                       low_frequency_coefficient=float(1.0 / (np.sqrt(d_max ** 2 + 1.0) + d_max)),
                       zero_excluded=zero_ok,
                       margin_at_zero=float(np.min(sys_.ground[grounded])) if np.any(grounded) else 0.0,
                       offending=None, **common)


# ------------------------------------------------------------------------- argument principle
@dataclass(frozen=True)
class ArgumentCount:
    """Roots of det M(p) in Re p > line (other than an indented zero root), by the argument principle.

    Attributes
    ----------
    count : int
        round(winding) + poles (+ deflated known roots inside): the number of roots (with
        multiplicity) enclosed.
    winding : float
        Raw winding number of f(p) = det M(p) / prod_i (p + c_i) (divided by prod (p - r) over
        known roots r when validating :func:`rightmost_roots`) along the counterclockwise
        contour (total phase change / 2 pi); an integer up to the phase-tracking error.
    poles : int
        Zeros of prod_i (p + c_i) inside the contour (added back; 0 for nonnegative diagonals
        when line = 0 and the zero root is indented).
    radius : float
        R: the contour is the arc |p - line| = R, Re p >= line, closed by the line Re p = line.
    indentation : float or None
        Radius of the half circle around p = 0 into the RHP (only when the zero root exists and
        line = 0), which keeps p = 0 outside.
    points : int
        Evaluations of det M(p) after adaptive refinement (phase steps <= ``max_step`` and
        log-modulus steps <= 2 ``max_step``).
    line : float
    max_step : float
    which, leader : the system it belongs to.
    """

    count: int
    winding: float
    poles: int
    radius: float
    indentation: float | None
    points: int
    line: float
    max_step: float
    which: str
    leader: bool


def _perm_parity(perm: np.ndarray) -> int:
    n = perm.size
    graph = sp.csr_matrix((np.ones(n), (np.arange(n), perm)), shape=(n, n))
    cycles, _ = sp.csgraph.connected_components(graph, directed=True, connection="weak")
    return (n - cycles) % 2


def _normalised_det(sys_: _System, p: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """sign (unit complex) and log|.| of f(p) = det(I - (pI + C)^{-1} X_T(p)) for each p."""
    p = np.asarray(p, dtype=complex).reshape(-1)
    n = sys_.n
    sign = np.empty(p.size, dtype=complex)
    logabs = np.empty(p.size)
    if n <= 400:
        chunk = max(1, int(2e6 // max(n * n, 1)))
        eye = np.eye(n, dtype=complex)
        for s in range(0, p.size, chunk):
            pc = p[s:s + chunk]
            mats = np.broadcast_to(eye, (pc.size, n, n)).copy()
            scale = 1.0 / (pc[:, None] + sys_.c[None, :])          # (B, n)
            vals = sys_.x[None, :] * np.exp(-np.outer(pc, sys_.delay)) * scale[:, sys_.to]
            mats[:, sys_.to, sys_.frm] -= vals
            sign[s:s + chunk], logabs[s:s + chunk] = np.linalg.slogdet(mats)
        return sign, logabs
    idx = np.arange(n)
    rows, cols = np.concatenate([idx, sys_.to]), np.concatenate([idx, sys_.frm])
    for b, pb in enumerate(p):
        vals = np.concatenate([np.ones(n, dtype=complex),
                               -sys_.x * np.exp(-sys_.delay * pb) / (pb + sys_.c[sys_.to])])
        lu = spla.splu(sp.csc_matrix((vals, (rows, cols)), shape=(n, n)), permc_spec="COLAMD")
        u = lu.U.diagonal()
        parity = _perm_parity(lu.perm_r) ^ _perm_parity(lu.perm_c)
        phase = np.prod(u / np.abs(u))
        sign[b] = -phase if parity else phase
        logabs[b] = np.sum(np.log(np.abs(u)))
    return sign, logabs


def _argument_count(sys_: _System, line: float, indent: float | None, *, which: str, leader: bool,
                    deflate: np.ndarray | None = None, max_step: float = MAX_PHASE_STEP,
                    max_points: int = 400_000) -> ArgumentCount:
    """Count zeros of det M in {Re p > line, |p - line| < R}, minus an indentation at 0.

    ``deflate`` lists known roots (with repetition for multiplicity): the phase is tracked for
    f(p) / prod (p - r), which is smooth near them, so the sampling need only resolve roots
    that are *not* known; those inside are added back to the count.
    """
    deflate = np.empty(0, dtype=complex) if deflate is None else np.asarray(deflate, dtype=complex)

    def evaluate(p):
        sign, logabs = _normalised_det(sys_, p)
        if deflate.size:
            # divide by prod (p - r) / (p - far): the poles at ``far`` lie outside the contour,
            # and each factor tends to 1 on the arc, so |.| stays O(1) there
            ratio = (p[:, None] - deflate[None, :]) / (p[:, None] - far)
            sign = sign * np.prod(np.abs(ratio) / ratio, axis=1)
            logabs = logabs - np.sum(np.log(np.abs(ratio)), axis=1)
        return sign, logabs

    # Gershgorin on Re p >= line: |e^{-T p}| <= e^{-line T}, so a root satisfies, for some i,
    # |p + c_i| <= r_i(line) = sum_j |x_ij| e^{-line T_ij}, hence |p - line| <= |line + c_i| + r_i.
    r = np.bincount(sys_.to, weights=np.abs(sys_.x) * np.exp(-line * sys_.delay), minlength=sys_.n)
    bound = float(np.max(np.abs(line + sys_.c) + r)) if sys_.n else 1.0
    radius = 1.5 * max(bound, 1.0)
    far = line - 2.0 * radius
    pieces = [lambda t: line + radius * np.exp(1j * np.pi * (t - 0.5))]          # arc, -pi/2 -> pi/2
    if indent is None:
        pieces.append(lambda t: line + 1j * radius * (1.0 - 2.0 * t))              # down the line
    else:
        pieces.append(lambda t: line + 1j * (radius - (radius - indent) * t))
        pieces.append(lambda t: indent * np.exp(1j * np.pi * (0.5 - t)))          # into the RHP
        pieces.append(lambda t: line - 1j * (indent + (radius - indent) * t))
    total, points = 0.0, 0
    for piece in pieces:
        t = np.linspace(0.0, 1.0, 257)
        sign, logabs = evaluate(piece(t))
        while True:
            if np.any(logabs < np.log(ON_ROOT_THRESHOLD)):
                k = int(np.argmin(logabs))
                raise ArgumentCountError(f"contour point p = {complex(piece(t[k])):.6g} lies on a root "
                                         f"(|det M / prod(p + c)| = {np.exp(logabs[k]):.3g})")
            steps = np.angle(sign[1:] / sign[:-1])
            bad = np.flatnonzero((np.abs(steps) > max_step) | (np.abs(np.diff(logabs)) > 2 * max_step))
            if bad.size == 0:
                break
            if t.size + bad.size > max_points:
                raise ArgumentCountError(f"phase not resolved with {max_points} points per piece")
            mid = 0.5 * (t[bad] + t[bad + 1])
            s_mid, l_mid = evaluate(piece(mid))
            order = np.argsort(np.concatenate([t, mid]), kind="stable")
            t = np.concatenate([t, mid])[order]
            sign = np.concatenate([sign, s_mid])[order]
            logabs = np.concatenate([logabs, l_mid])[order]
        total += float(np.sum(steps))
        points += t.size
    winding = total / (2.0 * np.pi)
    centre = -sys_.c
    inside = (centre > line) & (np.abs(centre - line) < radius)
    if indent is not None:
        inside &= np.abs(centre) > indent
    poles = int(np.sum(inside))
    if abs(winding - round(winding)) > 0.1:
        raise ArgumentCountError(f"winding number {winding:.4f} is not close to an integer")
    known = int(np.sum((deflate.real > line) & (np.abs(deflate - line) < radius)))
    return ArgumentCount(count=int(round(winding)) + poles + known, winding=winding, poles=poles,
                         radius=radius, indentation=indent, points=points, line=float(line),
                         max_step=max_step, which=which, leader=leader)


def _indentation(sys_: _System) -> float:
    # far below the distance to any nonzero root: near 0, det M(p) ~ det'(0) p, and the nonzero
    # roots of the Gershgorin region stay away from 0 on the scale 1 / (d_max T_max)
    scale = max(1.0, float(np.max(sys_.c)) if sys_.n else 1.0) * max(1.0, sys_.tau_max)
    return 1e-4 / scale


def rhp_count(network: Network, *, which: str = "w", leader: bool = False) -> ArgumentCount:
    """Number of roots of det M(p) with Re p >= 0 other than p = 0, by the argument principle.

    The counterclockwise contour is the arc |p| = R in the RHP from -jR to jR, then down the
    imaginary axis back to -jR -- the contour "up the imaginary axis, closed by the arc" taken
    in the positive sense -- with a half circle of radius ``indentation`` around p = 0 bulging
    into the RHP when the zero root exists (:func:`zero_root`), so p = 0 is outside. R is a
    proven bound: by Gershgorin, a root p with Re p >= 0 has |p + c_i| <= sum_j |x_ij| for some
    row i (|e^{-T p}| <= 1 there), so |p| <= max_i (c_i + sum_j |x_ij|) (= 2 max d_i for
    nonnegative weights without grounding); R is 1.5 times that bound. The phase of
    f(p) = det M(p) / prod_i (p + c_i) (complex LU via slogdet; same zeros, fewer turns) is
    tracked with adaptive bisection until every step is below 0.5 rad.

    Raises
    ------
    ArgumentCountError
        A contour point lies on a root (e.g. a root on the imaginary axis).
    """
    network.weights(which)
    sys_ = _system(network, which, leader)
    z = zero_root(network, which=which, leader=leader)
    indent = _indentation(sys_) if z.present else None
    return _argument_count(sys_, 0.0, indent, which=which, leader=leader)


# ------------------------------------------------------------------ infinitesimal generator (IGD)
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


def _igd_matrix(sys_: _System, nodes: int, *, sparse: bool):
    """The n (N+1) square IGD matrix of x' = -C x + sum x_ij e_i e_j^T x(t - T_ij).

    Unknowns are u_k = phi(theta_k) at theta_k = tau (x_k - 1) / 2 (theta_0 = 0,
    theta_N = -tau_max), ordered node-major. Block row 0 is the DDE at theta = 0 with delayed
    values read from the interpolant; block rows 1..N are phi' = (2 / tau) D phi.
    """
    n, tau = sys_.n, sys_.tau_max
    x, d = _cheb(nodes)
    d = d * (2.0 / tau)
    ell = _lagrange_at(x, 1.0 - 2.0 * sys_.delay / tau)                # (E, N+1)
    k = np.arange(nodes + 1)
    rows_link = np.repeat(sys_.to, nodes + 1)
    cols_link = (k[None, :] * n + sys_.frm[:, None]).ravel()
    vals_link = (sys_.x[:, None] * ell).ravel()
    kk, ll = np.meshgrid(np.arange(1, nodes + 1), k, indexing="ij")     # (N, N+1)
    ii = np.arange(n)
    rows_d = (kk[:, :, None] * n + ii[None, None, :]).ravel()
    cols_d = (ll[:, :, None] * n + ii[None, None, :]).ravel()
    vals_d = np.repeat(d[1:, :].ravel(), n)
    rows = np.concatenate([ii, rows_link, rows_d])
    cols = np.concatenate([ii, cols_link, cols_d])
    vals = np.concatenate([-sys_.c, vals_link, vals_d])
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


# ------------------------------------------------------------------------- Newton refinement
def _newton(sys_: _System, lam0: complex, v0: np.ndarray, tol: float, *, dense: bool,
            max_iter: int = 30) -> tuple[complex, np.ndarray, int]:
    """Bordered Newton on [M(l) v; c^H v - 1] = 0 with Jacobian [[M(l), M'(l) v], [c^H, 0]]."""
    n = sys_.n
    v = np.asarray(v0, dtype=complex)
    v = v / np.linalg.norm(v)
    c = v.copy()
    lam = complex(lam0)
    for it in range(1, max_iter + 1):
        if dense:
            m, md = sys_.dense(lam), sys_.dense_derivative(lam)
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
            m, md = sys_.sparse(lam), sys_.sparse_derivative(lam)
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
    m = sys_.dense(lam) if dense else sys_.sparse(lam)
    res = float(np.linalg.norm(m @ v) / max(np.linalg.norm(v), 1e-300))
    raise RootRefinementError(complex(lam0), lam, res, max_iter)


def _residual(sys_: _System, lam: complex, v: np.ndarray | None) -> float:
    if sys_.n <= DENSE_SVD_LIMIT:
        s = np.linalg.svd(sys_.dense(lam), compute_uv=False)
        return float(s[-1] / s[0])
    m = sys_.sparse(lam)
    norm = spla.norm(m, 1)
    return float(np.linalg.norm(m @ v, 1) / (norm * np.linalg.norm(v, 1)))


# ------------------------------------------------------------------------------- the roots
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
        ``residual_kind`` of M(root): "relative smallest singular value" sigma_min / sigma_max
        (n <= DENSE_SVD_LIMIT) or "relative backward error" ||M v||_1 / (||M||_1 ||v||_1).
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
CLUSTER_TOL = 1e-3
#: Points on the circle of a cluster's contour integral (doubled until the phase is resolved).
DISC_POINTS = 64
#: Central moments |sum (z - zbar)^k| below this times m rho^k mean one root of multiplicity m.
DISC_SPREAD_TOL = 1e-10


@dataclass(frozen=True)
class _Cluster:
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


def _clusters(lam: np.ndarray, vecs: np.ndarray, scale: float, zr: ZeroRoot) -> list[_Cluster]:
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
        members = np.zeros(int(near.sum()) or zr.geometric_multiplicity, dtype=complex)
        vec = vecs[:, near][:, :1] if near.any() else np.ones((n, 1), dtype=complex)
        gap = float(np.min(np.abs(lam[rest]))) if rest.any() else np.inf
        out.append(_Cluster(0j, members, vec, gap))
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
            out.append(_Cluster(centre, lam_r[idx], vec_r[:, idx], gap))
    out.sort(key=lambda cl: (-cl.centre.real, -cl.centre.imag))
    return out


def _wanted(clusters: list[_Cluster], k: int) -> int:
    """How many clusters make up the k rightmost distinct roots (conjugates count as two)."""
    total = 0
    for idx, cl in enumerate(clusters):
        total += 2 if cl.centre.imag > 0 else 1
        if total >= k:
            return idx + 1
    return len(clusters)


@dataclass(frozen=True)
class _Disc:
    count: int                 # zeros of det M in |p - centre| < radius
    power_sums: np.ndarray     # (count + 1,) sum over those zeros of (z - centre)^j, j = 0..count
    centre: complex
    radius: float

    @property
    def mean(self) -> complex:
        return self.centre + self.power_sums[1] / self.count

    def single(self) -> bool:
        """All zeros coincide: the central moments sum (z - zbar)^j vanish for j = 2..count."""
        d = self.centre - self.mean
        for j in range(2, self.count + 1):
            mu = sum(comb(j, i) * self.power_sums[i] * d ** (j - i) for i in range(j + 1))
            if abs(mu) > DISC_SPREAD_TOL * self.count * self.radius ** j:
                return False
        return True


def _disc_moments(sys_: _System, centre: complex, radius: float, *,
                  max_points: int = 4096) -> _Disc:
    """Argument principle and power sums of the zeros of det M in a small disc.

    On p = centre + rho e^{i theta}, log f(p) (f = det M / prod_i (p + c_i), poles q = -c_i) is
    sum_z log(p - z) - sum_q log(p - q) + h(p) with h analytic in the disc, and
    log(p - z) = log rho + i theta - sum_j ((z - centre) / rho)^j e^{-i j theta} / j. So, after
    removing (Z - P)(log rho + i theta), the Fourier coefficient a_{-j} of the unwrapped log f
    gives sum_z (z - centre)^j = -j rho^j a_{-j} + sum_q (q - centre)^j (trapezoidal rule on
    equispaced points: exponentially accurate while the zeros and poles stay off the circle).
    These symmetric functions of a cluster are well conditioned even when its roots are not.
    """
    points = DISC_POINTS
    while True:
        theta = 2.0 * np.pi * np.arange(points) / points
        p = centre + radius * np.exp(1j * theta)
        sign, logabs = _normalised_det(sys_, p)
        if np.any(logabs < np.log(ON_ROOT_THRESHOLD)):
            raise ArgumentCountError(f"circle |p - {centre:.6g}| = {radius:.3g} passes through a root")
        steps = np.angle(np.roll(sign, -1) / sign)
        jumps = np.abs(np.roll(logabs, -1) - logabs)
        if np.max(np.abs(steps)) <= MAX_PHASE_STEP and np.max(jumps) <= 2 * MAX_PHASE_STEP:
            break
        if 2 * points > max_points:
            raise ArgumentCountError(f"phase on |p - {centre:.6g}| = {radius:.3g} not resolved "
                                     f"with {max_points} points")
        points *= 2
    winding = float(np.sum(steps)) / (2.0 * np.pi)
    if abs(winding - round(winding)) > 0.1:
        raise ArgumentCountError(f"winding number {winding:.4f} is not close to an integer")
    q = -sys_.c[np.abs(-sys_.c - centre) < radius].astype(complex)
    turns = int(round(winding))
    count = turns + q.size
    arg = np.angle(sign[0]) + np.concatenate([[0.0], np.cumsum(steps[:-1])])
    g = logabs + 1j * arg - turns * (np.log(radius) + 1j * theta)
    j = np.arange(count + 1)
    coeff = np.mean(g[None, :] * np.exp(1j * np.outer(j, theta)), axis=1)     # a_{-j}
    sums = -j * radius ** j * coeff + np.array([np.sum((q - centre) ** i) for i in j])
    sums[0] = count
    return _Disc(count=count, power_sums=sums, centre=complex(centre), radius=float(radius))


def _resolve_cluster(sys_: _System, cl: _Cluster, *, newton: bool, tol: float, dense: bool) -> list:
    """Rows (root, spectral, refinement, vector, multiplicity) for one IGD cluster (upper half).

    A single IGD eigenvalue is Newton-refined. A cluster of several (or one where Newton fails)
    is examined by :func:`_disc_moments` on a circle of radius min(gap / 4, |centre| / 4) around
    it: if its zeros coincide it is one root of that multiplicity, placed at their mean (the
    contour integral, accurate where Newton is singular or linear); otherwise each member is
    Newton-refined as a simple root. When neither works the cluster mean is returned unrefined.
    """
    real = cl.centre.imag == 0.0
    if cl.multiplicity == 1:
        if not newton:
            return [(cl.centre, cl.centre, "none", cl.vectors[:, 0], 1)]
        try:
            lam, v, _ = _newton(sys_, cl.centre, cl.vectors[:, 0], tol, dense=dense)
            if abs(lam - cl.centre) <= 0.5 * cl.gap:
                return [(_realify(lam, real), cl.centre, "newton", v, 1)]
        except RootRefinementError:
            pass
    radius = min(0.25 * cl.gap, 0.25 * max(1.0, abs(cl.centre)))
    disc = None
    if cl.spread <= 0.25 * radius:
        try:
            disc = _disc_moments(sys_, cl.centre, radius)
        except ArgumentCountError:
            disc = None
    if disc is not None and disc.count >= 1 and disc.single():
        lam = _realify(disc.mean, real) if newton else cl.centre
        return [(lam, cl.centre, "contour" if newton else "none", cl.vectors[:, 0], disc.count)]
    rows = []
    for i, start in enumerate(cl.members):
        if real and start.imag < 0:
            continue
        row = (complex(start), complex(start), "none", cl.vectors[:, i], 1)
        if newton:
            try:
                lam, v, _ = _newton(sys_, start, cl.vectors[:, i], tol, dense=dense)
                row = (_realify(lam, abs(start.imag) <= 1e-12 * max(1.0, abs(start))), complex(start),
                       "newton", v, 1)
            except RootRefinementError:
                pass
        rows.append(row)
    return rows


def _realify(lam: complex, real: bool) -> complex:
    lam = complex(lam)
    if real or abs(lam.imag) <= 1e-12 * max(1.0, abs(lam)):
        return complex(lam.real, 0.0)
    return lam


def _dense_spectrum(sys_: _System, nodes: int) -> tuple[np.ndarray, np.ndarray]:
    a = _igd_matrix(sys_, nodes, sparse=False)
    lam, vec = sla.eig(a, check_finite=False, overwrite_a=True)
    return lam, vec[:sys_.n]


def _sparse_spectrum(sys_: _System, nodes: int, shifts, nev: int) -> tuple[np.ndarray, np.ndarray]:
    a = _igd_matrix(sys_, nodes, sparse=True)
    size = a.shape[0]
    lams, vecs = np.empty(0, dtype=complex), np.empty((sys_.n, 0), dtype=complex)
    for sigma in shifts:
        sigma = complex(sigma)
        real = sigma.imag == 0.0          # real shift: real LU and real ARPACK, twice as fast
        dtype = float if real else complex
        shifted = a - (sigma.real if real else sigma) * sp.identity(size, dtype=dtype, format="csc")
        lu = spla.splu(sp.csc_matrix(shifted, dtype=dtype), permc_spec="MMD_AT_PLUS_A")
        inv = spla.LinearOperator((size, size), matvec=lu.solve, dtype=dtype)
        mu, vec = spla.eigs(inv, k=min(nev, size - 2), which="LM", tol=1e-10)
        lam = sigma + 1.0 / mu
        sets = [(lam, vec[:sys_.n])] if real else [(lam, vec[:sys_.n]), (lam.conj(), vec[:sys_.n].conj())]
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


def _default_shifts(sys_: _System, attempt: int, found: np.ndarray) -> tuple[complex, ...]:
    """Shift-invert targets: one real shift just right of the imaginary axis (real arithmetic);
    on the second retry, also shifts up the imaginary axis to the largest |Im| found so far."""
    sigma0 = 0.1 * max(float(np.median(sys_.c)), 1e-3)
    if attempt <= 1:
        return (complex(sigma0),)
    top = max(float(np.max(np.abs(found.imag))) if found.size else 0.0, float(np.max(sys_.c)))
    return (complex(sigma0),) + tuple(complex(sigma0, w)
                                      for w in np.linspace(0.0, top, 1 + attempt)[1:])


def _first_modulus(sys_: _System, k: int) -> float:
    # one Lambert-W branch (|Im| ~ 2 pi / tau_max) per n wanted roots; the rule is corrected
    # upwards from the eigenvalues actually found
    return 2.0 * np.pi * np.ceil(k / sys_.n) / sys_.tau_max


def rightmost_roots(network: Network, *, which: str = "w", leader: bool = False, k: int = 10,
                    nodes: int | None = None, newton: bool = True, tol: float = 1e-12,
                    validate: bool = True, method: str | None = None,
                    shifts=None) -> RootsResult:
    """The k rightmost roots of det M(p) = 0, M(p) = pI + D_x + G - X_T(p) (eq. 15 / eq. 4 / eq. 25).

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
    network : Network
    which : {"w", "b"}
        W (position subsystem) or B (observer).
    leader : bool
        Ground with diag(x_i0) (Corollary 1, eq. 25).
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
    network.weights(which)
    sys_ = _system(network, which, leader)
    zr = zero_root(network, which=which, leader=leader)
    if sys_.tau_max <= 0.0:
        raise ValueError("the network has no delayed links; its roots are -c_i")
    scale = max(1.0, float(np.max(sys_.c)))
    N = int(nodes) if nodes is not None else nodes_for(_first_modulus(sys_, k), sys_.tau_max)
    attempts = 1 if shifts is not None else 3
    found = np.empty(0, dtype=complex)
    for attempt in range(attempts):
        nev = max(3 * k + 20, 50) * 2 ** attempt
        for _ in range(6):
            use_dense = method == "dense" or (method is None and sys_.n * (N + 1) <= DENSE_IGD_LIMIT)
            if use_dense:
                lam, vec = _dense_spectrum(sys_, N)
                shift_list: tuple = ()
            else:
                shift_list = (tuple(complex(z) for z in shifts) if shifts is not None
                              else _default_shifts(sys_, attempt, found))
                lam, vec = _sparse_spectrum(sys_, N, shift_list, nev=nev)
            found = lam
            clusters = _clusters(lam, vec, scale, zr)
            m = _wanted(clusters, k)
            if nodes is not None:
                break
            need = nodes_for(1.25 * max(abs(cl.centre) for cl in clusters[:m + 1]), sys_.tau_max)
            if need <= N:
                break
            N = need
        result, cut = _refine(sys_, clusters, m, k, zr, newton=newton, tol=tol)
        roots, mults = result[0], result[3]
        validation = None
        following = [c[0].real for c in cut] + [cl.centre.real for cl in clusters[m:m + 1]]
        if validate and following:
            line = 0.5 * (float(np.min(roots.real)) + max(following))
            deflate = _known_roots(sys_, clusters[m:], roots, mults, cut, line, tol)
            validation = _argument_count(sys_, line, None, which=which, leader=leader,
                                         deflate=deflate)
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
    kind = ("relative smallest singular value" if sys_.n <= DENSE_SVD_LIMIT
            else "relative backward error")
    return RootsResult(roots=roots, spectral_roots=spectral, residuals=residuals, residual_kind=kind,
                       multiplicities=mults, refined=refined, refinement=refinement, zero_root=zr,
                       spectral_abscissa=abscissa, method=label + ("+newton" if newton else ""),
                       nodes=N, shifts=shift_list, validation=validation, which=which,
                       leader=leader, k=int(k), tol=float(tol))


def _refine(sys_: _System, clusters: list[_Cluster], m: int, k: int, zr: ZeroRoot, *,
            newton: bool, tol: float):
    """Resolve the m wanted clusters, dedupe, add conjugates, keep the k rightmost distinct roots.

    Returns (roots, spectral, refinement, multiplicities, residuals) for the kept roots and the
    (root, multiplicity) pairs cut off beyond k (a cluster may resolve into several roots).
    """
    dense = sys_.n <= 400
    rows = []
    for cl in clusters[:m]:
        if zr.present and cl.centre == 0:
            rows.append((0j, 0j, "zero", None, cl.multiplicity))
        else:
            rows.extend(_resolve_cluster(sys_, cl, newton=newton, tol=tol, dense=dense))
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
                          _residual(sys_, t[0], t[3] if t[3] is not None else np.ones(sys_.n))
                          for t in full])
    return (roots, np.array([t[1] for t in full], dtype=complex), np.array([t[2] for t in full]),
            np.array([t[4] for t in full], dtype=int), residuals), cut


def _known_roots(sys_: _System, rest: list[_Cluster], roots: np.ndarray, mults: np.ndarray,
                 cut: list, line: float, tol: float) -> np.ndarray:
    """Roots to divide out for the validation contour: the returned and cut-off ones (repeated by
    multiplicity) and, Newton-refined, every remaining IGD candidate within a band around the
    line, so that only roots the collocation missed make the sampled phase vary quickly."""
    known = [np.repeat(roots, mults), np.repeat([c[0] for c in cut], [c[1] for c in cut])]
    band = max(0.5, 0.5 * abs(line))
    dense = sys_.n <= 400
    for cl in rest:
        if abs(cl.centre.real - line) > band:
            continue
        value = cl.centre
        if cl.multiplicity == 1:
            try:
                value, _, _ = _newton(sys_, cl.centre, cl.vectors[:, 0], tol, dense=dense)
            except RootRefinementError:
                continue
            if abs(value - cl.centre) > 1e-4 * max(1.0, abs(cl.centre)):
                continue     # converged elsewhere: not a trustworthy deflation point
            value = _realify(value, cl.centre.imag == 0)
        vals = [value] if value.imag == 0 else [value, value.conjugate()]
        known.append(np.repeat(vals, cl.multiplicity))
    return np.concatenate(known).astype(complex)
