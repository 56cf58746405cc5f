"""What the structure of M(p) tells before any numerics: the block-triangular split of det M(p)
over the strongly connected components, what each component's determinant allows (an exact
root, a Lambert-W closed form, or a spectral method), the zero root, proven bounds on where roots
can lie, and the Gershgorin certificate of delay-independent stability."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..system import DelaySystem, as_system

__all__ = ["COMPONENT_KINDS", "Certificate", "Component", "ZeroRoot", "decompose", "delay_independent_certificate",
           "vertical_bound", "zero_root"]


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
        det'(0) = c (1 + sum gamma x T) (float; may overflow to inf for large n). c and det'(0)
        are None above PRODUCT_LU_LIMIT agents (the zero root is still known to be simple).
    log10_det_derivative : float or None
        log10 of det'(0), always finite when det'(0) > 0.
    which, leader : the network system it belongs to (None, False for other systems).
    multiplicity : int or None
        Algebraic multiplicity of p = 0 (order of vanishing of det M). For a network system it is
        the number of ungrounded source groups: det M(p) is the product of the determinants of
        the strongly connected components' blocks (:func:`decompose`), the block of an ungrounded
        source group is the Laplacian of a strongly connected digraph with its delays, whose zero
        root is simple (det'(0) = c (1 + sum gamma x T) > 0), and every other block is
        nonsingular at 0 (irreducibly diagonally dominant: some row hears a link from outside or
        the leader). A general system reports its declared value; None when it declared none.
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


#: Above this many agents c (and so det'(0)) is not computed: it needs a sparse LU of the
#: Laplacian's minor, whose fill grows like n^2 on expander-like graphs (a 10,000-agent random
#: digraph hearing 5 agents: one to two minutes, longer than its rightmost roots should take).
PRODUCT_LU_LIMIT = 3000


def zero_root(system, *, which: str | None = None, leader: bool | None = None) -> ZeroRoot:
    """Structural description of the zero root of det M(p) (Theorem 1's proof).

    For a network system M(0) = L_x (plus G = diag(x_i0) when grounded). The null space of a
    Laplacian has one dimension per source group of the digraph; a grounded group (some member
    has x_i0 > 0) contributes none. When the null space is one-dimensional with right vector 1
    and left vector gamma (gamma^T 1 = 1), adj(L) = c 1 gamma^T and

        det'(0) = tr(adj(M(0)) M'(0)) = c gamma^T M'(0) 1 = c (1 + sum_ij gamma_i x_ij T_ij),

    with M'(0) = I + [x_ij T_ij]; since c > 0 and the bracket is >= 1 the zero root is then
    algebraically simple. Without a spanning tree (two or more source groups) it is not simple;
    its multiplicity is then the number of ungrounded source groups (see ``multiplicity``).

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
                        log10_det_derivative=-np.inf, which=which, leader=leader, multiplicity=mult)
    if leader:
        return _zero_root_grounded(system, which)
    gamma = system.gamma
    bracket = 1.0 + float(np.sum(gamma[system.rows] * system.values * system.delays))
    # matrix-tree identity: the (r, r) cofactor of L is c * gamma_r
    r = int(np.argmax(gamma))
    keep = np.flatnonzero(np.arange(network.n) != r)
    if network.n == 1:
        log_c = 0.0
    elif network.n - 1 > PRODUCT_LU_LIMIT:
        # simple all the same (the bracket is >= 1 and c > 0); only the size of det'(0) is unknown
        return ZeroRoot(present=True, simple=True, geometric_multiplicity=1, gammaT_Mprime_1=bracket,
                        laplacian_product=None, log10_laplacian_product=None, det_derivative=None,
                        log10_det_derivative=None, which=which, leader=leader, multiplicity=1)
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
        """gap(r) = min_i sqrt(centre_i^2 + r^2) - radius_i for radii r >= 0 (any shape).

        Formed as ((c - rho)(c + rho) + r^2) / (sqrt(c^2 + r^2) + rho): a network row has
        c = rho = d_i, and for d_i >> r the plain difference rounds to 0 (d_i = 1e8, r = 1:
        sqrt(1e16 + 1) == 1e8), where the gap is r^2 / (2 d_i). A difference c - rho at the
        rounding level of the two sums (1e-12 relative, the slack the certificate allows) is 0.
        """
        shape = np.shape(r)
        r = np.asarray(r, dtype=float).reshape(-1)[None, :]
        c, rho = self.centres[:, None], self.radii[:, None]
        diff = c - rho
        diff = np.where(np.abs(diff) <= 1e-12 * np.maximum(1.0, np.abs(c)), 0.0, diff)
        den = np.sqrt(c ** 2 + r ** 2) + rho
        with np.errstate(invalid="ignore", divide="ignore"):
            g = np.where(den > 0, (diff * (c + rho) + r ** 2) / np.where(den > 0, den, 1.0), 0.0)
        return np.min(g, axis=0).reshape(shape)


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


# ------------------------------------------------------------------------------ components
#: What a component's determinant allows, from the cheapest to the most expensive:
#: "exact" (one state, no self-coupling: det = p - d, root d), "ode" (no delay inside the block:
#: det = det(p I - A_0c), its roots the eigenvalues of the block's A_0), "lambert" (one common
#: delay tau > 0 on every coupling and a uniform diagonal d: det = prod_j (p - d - mu_j e^{-tau p})
#: over the eigenvalues mu_j of the coupling matrix, so every root is a Lambert-W value) and
#: "general" (a spectral method).
COMPONENT_KINDS = ("exact", "ode", "lambert", "general")

#: Largest component whose coupling matrix gets a dense eigenvalue decomposition for the
#: Lambert-W form (a single weighted cycle has closed-form eigenvalues at any size).
LAMBERT_EIG_LIMIT = 1500
#: Eigenvalues of the coupling matrix within this (relative to its norm) are one repeated
#: eigenvalue; a cluster wider than this but within LAMBERT_CLUSTER_LOOSE may be a defective one
#: (split by eps^(1/m)), whose Lambert-W roots would inherit that error: a "general" component.
LAMBERT_CLUSTER_TIGHT = 1e-12
LAMBERT_CLUSTER_LOOSE = 1e-5


@dataclass(frozen=True, eq=False)
class Component:
    """One diagonal block of M(p) in the block-triangular order of :attr:`DelaySystem.components`.

    Attributes
    ----------
    index : int
        Position in topological order.
    states : (N_c,) int array
        0-based states of the parent system.
    kind : str
        One of :data:`COMPONENT_KINDS`.
    zero_multiplicity : int or None
        Order of the zero root of this block's determinant (None: to be found numerically).
    system : DelaySystem or None
        The block as a system of its own (None for an "exact" component).
    diagonal : float
        d of an "exact" or "lambert" component (NaN otherwise).
    delay : float
        tau of a "lambert" component (NaN otherwise).
    mu : (N_c,) complex array or None
        Distinct eigenvalues of a "lambert" component's coupling matrix A (M_c(p) =
        (p - d) I - e^{-tau p} A), and ``mu_multiplicity`` their algebraic multiplicities.
    mu_method : str
        "cycle" (a weighted cycle: mu^N = product of its weights) or "eig" (LAPACK).
    """

    index: int
    states: np.ndarray
    kind: str
    zero_multiplicity: int | None
    system: DelaySystem | None
    diagonal: float = float("nan")
    delay: float = float("nan")
    mu: np.ndarray | None = None
    mu_multiplicity: np.ndarray | None = None
    mu_method: str = ""

    @property
    def size(self) -> int:
        return int(self.states.size)


def decompose(system: DelaySystem) -> tuple[Component, ...]:
    """Split det M(p) over the strongly connected components and classify each block.

    det M(p) = prod_c det M_c(p) for the principal blocks M_c of the components (M is block
    triangular in their topological order), so the roots of det M are the union of the blocks'
    roots, multiplicities added. Prefer :attr:`DelaySystem.spectral_components` (cached).
    """
    comps = system.components
    n = system.size
    label = np.empty(n, dtype=np.int64)
    for c, states in enumerate(comps):
        label[states] = c
    inside = label[system.rows] == label[system.cols]
    sizes = np.array([s.size for s in comps])
    self_coupled = np.zeros(n, dtype=bool)
    self_coupled[system.rows[system.rows == system.cols]] = True
    # zero multiplicities, structural where the system allows
    zero = _zero_multiplicities(system, comps, label, inside, sizes, self_coupled)
    out = []
    for c, states in enumerate(comps):
        if sizes[c] == 1 and not self_coupled[states[0]]:
            out.append(Component(index=c, states=states, kind="exact", zero_multiplicity=zero[c], system=None,
                                 diagonal=float(system.diagonal[states[0]])))
            continue
        sub = system.subsystem(states, zero_multiplicity=zero[c])
        out.append(_classify(c, states, sub, zero[c]))
    return tuple(out)


def _classify(c: int, states: np.ndarray, sub: DelaySystem, zero: int | None) -> Component:
    general = Component(index=c, states=states, kind="general", zero_multiplicity=zero, system=sub)
    if np.all(sub.delays == 0) and sub.size <= LAMBERT_EIG_LIMIT:
        return Component(index=c, states=states, kind="ode", zero_multiplicity=zero, system=sub)
    d = sub.diagonal
    if sub.delays.size == 0 or np.any(sub.delays != sub.delays[0]) or sub.delays[0] <= 0:
        return general
    if np.max(np.abs(d - d[0])) > 4 * np.finfo(float).eps * max(1.0, float(np.max(np.abs(d)))):
        return general
    tau = float(sub.delays[0])
    size = sub.size
    counts_r = np.bincount(sub.rows, minlength=size)
    counts_c = np.bincount(sub.cols, minlength=size)
    if np.all(counts_r == 1) and np.all(counts_c == 1):
        # a weighted cycle (a strongly connected permutation pattern): A^N = (prod a) I, so the
        # eigenvalues are the N-th roots of the product, each simple
        prod_abs = float(np.exp(np.sum(np.log(np.abs(sub.values))) / size))
        phase = (np.pi if np.sum(sub.values < 0) % 2 else 0.0)
        mu = prod_abs * np.exp(1j * (phase + 2.0 * np.pi * np.arange(size)) / size)
        return Component(index=c, states=states, kind="lambert", zero_multiplicity=zero, system=sub,
                         diagonal=float(np.mean(d)), delay=tau, mu=_ro_c(mu),
                         mu_multiplicity=_ro_i(np.ones(size, dtype=int)), mu_method="cycle")
    if size > LAMBERT_EIG_LIMIT:
        return general
    a = np.zeros((size, size))
    np.add.at(a, (sub.rows, sub.cols), sub.values)
    ev = np.linalg.eigvals(a)
    scale = max(float(np.max(np.abs(ev))), np.finfo(float).tiny)
    groups = _single_linkage(ev, LAMBERT_CLUSTER_LOOSE * scale)
    mu, mult = [], []
    for g in groups:
        if g.size > 1 and np.max(np.abs(ev[g] - ev[g].mean())) > LAMBERT_CLUSTER_TIGHT * scale:
            return general               # possibly defective: leave it to the spectral method
        mu.append(ev[g].mean())
        mult.append(g.size)
    return Component(index=c, states=states, kind="lambert", zero_multiplicity=zero, system=sub,
                     diagonal=float(np.mean(d)), delay=tau, mu=_ro_c(np.array(mu)),
                     mu_multiplicity=_ro_i(np.array(mult)), mu_method="eig")


def _ro_c(a) -> np.ndarray:
    a = np.asarray(a, dtype=complex).copy()
    a.setflags(write=False)
    return a


def _ro_i(a) -> np.ndarray:
    a = np.asarray(a, dtype=np.int64).copy()
    a.setflags(write=False)
    return a


def _single_linkage(z: np.ndarray, tol: float, *, relative: bool = False) -> list[np.ndarray]:
    """Groups of the complex points z chained by distances <= tol (times max(1, |z_i|, |z_j|)
    when ``relative``); sorted by real part, so only neighbours that close in Re are compared.
    Many points (a long delay's Lambert-W branches, all within rounding of one real part) are
    paired through a k-d tree instead, which costs n log n where the sweep costs n^2."""
    if z.size == 0:
        return []
    order = np.argsort(z.real, kind="stable")
    zs = z[order]
    mag = np.maximum(1.0, np.abs(zs)) if relative else np.ones(zs.size)
    if zs.size > KD_TREE_FROM:
        close_r, close_c = _close_pairs(zs, mag, tol)
    else:
        close_r, close_c = [], []
        for i in range(zs.size):
            j = i + 1
            while j < zs.size and zs[j].real - zs[i].real <= tol * max(mag[i], mag[j]):
                if abs(zs[j] - zs[i]) <= tol * max(mag[i], mag[j]):
                    close_r.append(i)
                    close_c.append(j)
                j += 1
    graph = sp.csr_matrix((np.ones(len(close_r)), (close_r, close_c)), shape=(zs.size, zs.size))
    _, lab = sp.csgraph.connected_components(graph, directed=False)
    by_label = np.argsort(lab, kind="stable")
    return np.split(order[by_label], np.flatnonzero(np.diff(lab[by_label])) + 1)


#: Above this many points :func:`_single_linkage` pairs them through a k-d tree.
KD_TREE_FROM = 1000


def _close_pairs(zs: np.ndarray, mag: np.ndarray, tol: float) -> tuple[np.ndarray, np.ndarray]:
    """The pairs i < j with |zs_i - zs_j| <= tol max(mag_i, mag_j). The tree returns every pair
    within tol max(mag) (a superset: each test is then made exactly as the sweep makes it)."""
    from scipy.spatial import cKDTree    # ~0.1 s to load, for the rare inputs this large
    radius = tol * float(np.max(mag))
    pairs = cKDTree(np.column_stack([zs.real, zs.imag])).query_pairs(radius, output_type="ndarray")
    i, j = np.sort(pairs, axis=1).T if pairs.size else (np.zeros(0, dtype=np.int64),) * 2
    ok = np.abs(zs[j] - zs[i]) <= tol * np.maximum(mag[i], mag[j])
    return i[ok], j[ok]


def _zero_multiplicities(system: DelaySystem, comps, label, inside, sizes, self_coupled) -> list:
    """Order of the zero root of each block's determinant, from the structure where it tells.

    An "exact" block p - d has a zero root iff d = 0. A network system's block of an
    ungrounded source group (no link from outside, no leader link) is a delayed Laplacian: a
    simple zero root; every other block is irreducibly diagonally dominant at p = 0: none. A
    general system's declared total is given to its only block singular at 0 (after the exact
    ones); with several singular blocks, or none declared, those blocks are left to a numerical
    count (None).
    """
    count = len(comps)
    exact = [(sizes[c] == 1 and not self_coupled[comps[c][0]]) for c in range(count)]
    out: list = [None] * count
    for c in range(count):
        if exact[c]:
            out[c] = int(system.diagonal[comps[c][0]] == 0.0)
    if system.is_network:
        external = np.zeros(count, dtype=bool)
        external[label[system.rows[~inside]]] = True
        grounded = np.bincount(label, weights=system.grounding, minlength=count) > 0
        for c in range(count):
            if not exact[c]:
                out[c] = int(not external[c] and not grounded[c])
        return out
    singular = [c for c in range(count) if not exact[c] and _singular_at_zero(system.subsystem(comps[c]))]
    for c in range(count):
        if not exact[c] and c not in singular:
            out[c] = 0
    declared = system.zero_multiplicity
    if declared is not None:
        rest = int(declared) - sum(out[c] for c in range(count) if exact[c])
        if len(singular) == 1 and rest >= 1:
            out[singular[0]] = rest
        elif not singular and rest != 0:
            raise ZeroMultiplicityError(f"{system.name}: zero_multiplicity = {declared} is declared but "
                                        f"det M has a zero root of order {declared - rest} by its structure")
    return out


def _singular_at_zero(sub: DelaySystem) -> bool:
    """M_c(0) is singular to working precision (dense SVD; sparse LU pivots for large blocks)."""
    m0 = sub.sparse(0.0).real
    if sub.size <= 2000:
        s = np.linalg.svd(m0.toarray(), compute_uv=False)
        return bool(s[-1] <= 1e3 * sub.size * np.finfo(float).eps * max(float(s[0]), 1e-300))
    try:
        lu = spla.splu(sp.csc_matrix(m0))
    except RuntimeError:                       # exactly singular
        return True
    u = np.abs(lu.U.diagonal())
    return bool(np.min(u) <= 1e3 * sub.size * np.finfo(float).eps * max(float(np.max(u)), 1e-300))


class ZeroMultiplicityError(ArithmeticError):
    """The zero root's order found numerically contradicts the one the structure states."""


# ------------------------------------------------------------------------------ proven bounds
#: Blocks up to this many states (those whose roots are counted by sampling det M, where the
#: box's height sets the cost) try the power iteration where the Neumann series overflows.
PERRON_LIMIT = 400


def _perron_proves(b, z: np.ndarray, iterations: int = 400) -> bool:
    """Whether an approximate Perron vector z of the nonnegative matrix b proves rho(b) < 1 by
    Collatz-Wielandt (z > 0 and b z < z; b z sums nonnegative terms, so its rounding is relative
    and far inside the 1e-12 margin). z comes from the power iteration on I + b (primitive when b
    is irreducible, with b's Perron vector), which has no cancellation, so even components many
    decades below the largest are accurate. Needed where the entries span many decades, as on a
    cycle of one strong and several weak links far left of the axis: the Neumann series
    z = 1 + b z then overflows long before it converges, while rho(b) (the cycle's geometric mean)
    is small."""
    z = np.array(z, dtype=float)
    with np.errstate(all="ignore"):
        for it in range(iterations):
            bz = b @ z
            if it % 10 == 0:
                if np.all(bz < (1.0 - 1e-12) * z):
                    return True
                if np.all(bz >= z):
                    return False        # min (b z)_i / z_i >= 1 proves rho(b) >= 1: no z can prove less
            z = z + bz
            top = z.max()
            if not (np.isfinite(top) and top > 0.0):
                return False
            z /= top
    return False


#: Largest ||b||_max n of a dense block whose solve :func:`_dense_proof` trusts to say rho(b) >= 1:
#: its rounding is about n eps ||b|| relative to the solution, so up to here far below the unit
#: margin a sign needs; larger entries (a strong link far left of the axis) go to the iterations.
DENSE_PROOF_SCALE = 1e6


def _dense_proof(b: np.ndarray, eye: np.ndarray) -> bool | None:
    """rho(b) < 1 decided for a small dense nonnegative b by one solve, or None to leave it to
    the iterations.

    z = (I - b)^{-1} 1 is positive exactly when rho(b) < 1: below 1, (I - b)^{-1} = sum_k b^k >= I
    makes z >= 1; and a positive z has b z = z - 1 < z, which bounds rho(b) below 1
    (Collatz-Wielandt). True is that proof, checked on the computed z (b z sums nonnegative
    terms, so its rounding is relative). False (a component of z <= 0, or I - b singular) is an
    estimate: a False only makes the bound less tight (the bisection keeps the smallest y it has
    proven), never wrong. One LU instead of an eigenvalue solve: 20x cheaper at 100 states.
    """
    top = float(b.max(initial=0.0))
    if not np.isfinite(top) or top * b.shape[0] > DENSE_PROOF_SCALE:
        return None
    try:
        z = np.linalg.solve(eye - b, np.ones(b.shape[0]))
    except np.linalg.LinAlgError:
        return False                     # 1 is an eigenvalue of b
    if not np.all(np.isfinite(z)):
        return None
    if np.all(z > 0.0):
        return True if np.all(b @ z < (1.0 - 1e-12) * z) else None
    return False


def vertical_bound(system: DelaySystem, line: float, *, steps: int = 40) -> float:
    """Y such that every root p with Re p >= line has |Im p| < Y (proven).

    For a root p = x + iy, x >= line, with eigenvector v: |p - d_i| |v_i| <= sum_e |a_e|
    e^{-tau_e x} |v_col| <= (R |v|)_i with R = [|a_e| e^{-tau_e line}] >= 0, and |p - d_i| >=
    sqrt(m_i^2 + y^2), m_i = max(0, line - d_i). So u = |v| >= 0, u != 0, satisfies u <= B(y) u
    for B(y) = diag(1 / sqrt(m^2 + y^2)) R, which forces rho(B(y)) >= 1. A positive z with
    B(y) z < z proves rho(B(y)) < 1 (Collatz-Wielandt), hence no root at that |Im p| or above
    (B decreases in y). Y is within 1 % of the smallest such y found by bisection (geometric
    while the bracket spans decades; z from one dense solve for small blocks,
    :func:`_dense_proof`, else from the Neumann series z = 1 + B z, warm-started, or where that
    overflows from the power iteration of I + B(y), :func:`_perron_proves`), never above the
    Gershgorin value where z = 1 already works.
    """
    if not system.num_entries:
        return 0.0
    n = system.size
    with np.errstate(over="ignore"):
        weights = np.abs(system.values) * np.exp(-line * system.delays)
    if not np.all(np.isfinite(weights)):
        return float("inf")
    r = sp.csr_matrix((weights, (system.rows, system.cols)), shape=(n, n))
    if n <= 256:
        r = r.toarray()                 # small: dense products are far cheaper than sparse calls
    m = np.maximum(0.0, line - system.diagonal)
    rowsum = np.asarray(r.sum(axis=1)).ravel()
    with np.errstate(over="ignore"):           # far left the bound is infinite: say so
        top = float(np.sqrt(np.max(np.maximum(rowsum - m, 0.0)) * np.max(rowsum + m)))
    if not np.isfinite(top):
        return float("inf")
    hi = top * (1.0 + 1e-9) + np.finfo(float).tiny
    if top == 0.0:
        return hi
    z_warm = np.ones(n)
    dense = not sp.issparse(r)
    eye = np.eye(n) if dense else None

    def proven(y: float) -> bool:
        nonlocal z_warm
        scale = 1.0 / np.sqrt(m ** 2 + y ** 2)
        if dense:
            decided = _dense_proof(scale[:, None] * r, eye)
            if decided is not None:
                return decided
        z = z_warm.copy()
        for it in range(240):
            bz = scale * (r @ z)
            if it % 8 == 0:
                if np.all(bz < (1.0 - 1e-12) * z):
                    z_warm = z / z.max()
                    return True
                if bz.max() > 1e12:                 # the Neumann series diverges: rho >= 1 likely
                    break
            z = 1.0 + bz
        if n > PERRON_LIMIT:
            return False
        return _perron_proves(r.multiply(scale[:, None]).tocsr() if sp.issparse(r) else scale[:, None] * r, z_warm)

    lo = 0.0
    # below this the height is zero for every purpose (a block without cycles, whose B(y) is
    # nilpotent, proves every y > 0): stop before y ** 2 and 1 / y leave the floats
    negligible = 1e-100 * max(1.0, abs(line), float(np.max(np.abs(system.diagonal))))
    for _ in range(steps):
        if hi <= negligible:
            break
        # geometric steps while the bracket spans decades (far left the Gershgorin value can be
        # 1e18 and the bound 300: halving would stop at 1e6 after 40 steps)
        floor = max(lo, 1e-30 * hi)
        mid = np.sqrt(floor * hi) if hi > 100.0 * floor else 0.5 * (lo + hi)
        if proven(mid):
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-2 * hi:
            break
    return float(hi)
