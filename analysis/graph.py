"""Graph conditions of Lemma 1 and the predictions that follow from them.

Everything here works on the edge list with sparse linear algebra, so a 10^5-agent digraph is
checked in seconds; dense eigenvalues of the Laplacian are added only for small networks.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from scipy.sparse.csgraph import breadth_first_order, connected_components

from delaycons.threads import single_blas_thread

from .network import Network, NetworkError

__all__ = [
    "DENSE_EIGENVALUE_LIMIT",
    "GammaError",
    "GraphCheck",
    "LeaderCheck",
    "Lemma1",
    "SpanningTree",
    "check_network",
    "consensus_gamma",
    "constant_history_vbar",
    "history_consensus_velocity",
    "lemma1",
    "spanning_tree",
    "sigma",
    "vbar",
]

#: Networks with at most this many agents also get their Laplacian eigenvalues densely, to confirm
#: Lemma 1's items 1-2 (which follow from the graph's structure at any size); a dense nonsymmetric
#: eigensolve costs O(n^3): seconds at 500 agents on a busy 2-core machine, tens at 2000.
DENSE_EIGENVALUE_LIMIT = 500


#: How many source groups an explanation lists (a 10^6-agent graph without links has 10^6).
EXPLAIN_GROUPS = 5


def _short(labels, limit: int = 12) -> str:
    """A list of agent labels, cut after ``limit`` entries."""
    labels = list(labels)
    if len(labels) <= limit:
        return str(labels)
    return "[" + ", ".join(map(str, labels[:limit])) + f", ... ({len(labels):,} agents)]"


@dataclass(frozen=True)
class SpanningTree:
    """Whether some vertex reaches every agent along received links, with a witness.

    ``roots`` are the 0-based positions of the agents that reach all others (empty when there
    is no spanning tree); ``root_agents`` are their labels. ``source_groups`` are the strongly
    connected groups of agents (positions) that receive from nobody outside themselves: exactly
    one group (the roots) when a spanning tree exists; two or more when none does, and then no
    single vertex can reach every agent. ``root_groups`` are those groups as labels.
    """

    holds: bool
    roots: tuple[int, ...]
    source_groups: tuple[tuple[int, ...], ...]

    @property
    def root_agents(self) -> tuple[int, ...]:
        """Labels (1..n) of the root agents."""
        return tuple(i + 1 for i in self.roots)

    @property
    def root_groups(self) -> tuple[tuple[int, ...], ...]:
        """Labels (1..n) of each source group."""
        return tuple(tuple(i + 1 for i in g) for g in self.source_groups)

    def __repr__(self) -> str:
        return f"SpanningTree(holds={self.holds}, root_agents={list(self.root_agents)}, root_groups={[list(g) for g in self.root_groups]})"

    def explanation(self) -> str:
        """A sentence a user can act on, in 1-based agent labels."""
        groups = [_short(g) for g in self.root_groups[:EXPLAIN_GROUPS]]
        if self.holds:
            return f"agents {groups[0]} reach every agent (the roots)"
        listed = "; ".join(groups)
        if len(self.root_groups) > EXPLAIN_GROUPS:
            listed += f"; and {len(self.root_groups) - EXPLAIN_GROUPS:,} more"
        return (f"no spanning tree: {len(self.root_groups):,} groups of agents receive from nobody outside "
                f"themselves ({listed}), so no single vertex reaches all")


def spanning_tree(network: Network) -> SpanningTree:
    """Spanning-tree check of Section II-A via the condensation of the digraph.

    The information graph has an arc j -> i for every link (i receives from j). Its strongly
    connected components with no arc entering from another component are the source groups; a
    spanning tree exists iff there is exactly one, and its members are the roots.
    """
    n = network.n
    info = sp.csr_matrix((np.ones(network.num_edges), (network.frm, network.to)), shape=(n, n))
    count, comp = connected_components(info, directed=True, connection="strong")
    entered = np.zeros(count, dtype=bool)
    cross = comp[network.frm] != comp[network.to]
    entered[comp[network.to[cross]]] = True
    sources = np.flatnonzero(~entered)
    # members of every component at once (a per-component scan would be quadratic)
    order = np.argsort(comp, kind="stable")
    starts = np.searchsorted(comp[order], sources)
    ends = np.searchsorted(comp[order], sources, side="right")
    groups = tuple(tuple(order[a:b].tolist()) for a, b in zip(starts, ends))
    holds = len(groups) == 1
    return SpanningTree(holds=holds, roots=groups[0] if holds else (), source_groups=groups)


def consensus_gamma(network: Network, which: str = "w", tree: SpanningTree | None = None) -> np.ndarray:
    """gamma of Lemma 1 for L_w (``"w"``) or L_b (``"b"``): gamma >= 0, sum 1, gamma^T L = 0.

    Computed, not assumed: the left null vector lives on the root group (roots receive only from
    roots), where state reduction (groups up to DIRECT_SOLVE_LIMIT agents) or a power iteration
    finds it (:func:`_root_group_gamma`). Raises ``ValueError`` when
    there is no spanning tree, where gamma is not unique.
    """
    tree = spanning_tree(network) if tree is None else tree
    if not tree.holds:
        raise ValueError("gamma is not unique without a spanning tree: " + tree.explanation())
    roots = np.asarray(tree.roots)
    gamma = np.zeros(network.n)
    if roots.size == 1:
        gamma[roots] = 1.0
        return gamma
    lap = network.laplacian(which, sparse=True)
    gamma_r = _root_group_gamma(lap[roots][:, roots].tocsr())
    gamma[roots] = gamma_r
    return gamma


#: Root groups up to this size get gamma by dense state reduction (:func:`_gth_gamma`); larger
#: ones first try the power iteration below, then a sparse direct solve, since a dense O(r^3)
#: elimination or the LU fill-in on random sparse digraphs grows far faster than the links.
DIRECT_SOLVE_LIMIT = 500
#: A larger group whose sparse solve fails (NaN or negative entries) gets state reduction up to
#: this size (2,000 agents: about 7 s on a busy 2-core machine, 32 MB).
GTH_FALLBACK_LIMIT = 2000


class GammaError(ArithmeticError):
    """gamma of a root group could not be computed to a positive vector; the message says why."""


def _root_group_gamma(lrr: sp.csr_matrix, *, max_iterations: int = 5000) -> np.ndarray:
    """Left null vector, summing to 1, of the Laplacian of a strongly connected group.

    gamma^T L = 0 is gamma^T D = gamma^T W, i.e. pi = D gamma is the stationary distribution of
    the random walk P = D^-1 W (rows sum to 1 on a source group). Large groups: power iteration
    on the lazy walk (1 - a) I + a P with a = 0.9 (laziness only to break periodicity: an
    eigenvalue lambda of P becomes 0.1 + 0.9 lambda, below 1 in modulus unless lambda = 1), which
    converges geometrically at the walk's spectral gap (fast
    on well-mixed graphs), stopped when |L^T gamma| is at roundoff level. Small groups:
    :func:`_gth_gamma`, exact to a few ulps in every entry however far the weights spread. A large
    walk that mixes too slowly: fix gamma_0 = 1 and solve the nonsingular grounded system directly.
    """
    r = lrr.shape[0]
    if r <= DIRECT_SOLVE_LIMIT:
        return _gth_gamma(lrr)
    d = lrr.diagonal()
    lt = lrr.T.tocsr()
    walk_t = (sp.diags(d) - lrr).T.tocsr() @ sp.diags(1.0 / d)   # P^T acting on pi
    pi = np.full(r, 1.0 / r)
    target = 8.0 * np.finfo(float).eps * float(d.max()) / r
    for it in range(max_iterations):
        pi = 0.1 * pi + 0.9 * (walk_t @ pi)
        if it % 10 == 9:
            gamma = pi / d
            gamma /= gamma.sum()
            if np.abs(lt @ gamma).max() <= target:
                return gamma
    a = lt[1:, 1:].tocsc()
    rhs = -np.asarray(lt[1:, 0].todense()).ravel()
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore")            # a singular solve is answered below, by name
        gamma = np.concatenate([[1.0], spla.spsolve(a, rhs)])
        gamma = gamma / gamma.sum()
    if np.all(np.isfinite(gamma)) and np.all(gamma > 0.0):
        return gamma
    # the grounded solve subtracts within d_i - sum_j w_ij, lost in roundoff when the weights
    # span many decades (NaN or negative entries): state reduction, dense, while it is affordable
    if r <= GTH_FALLBACK_LIMIT:
        return _gth_gamma(lrr)
    bad = "NaN" if not np.all(np.isfinite(gamma)) else "negative"
    raise GammaError(f"gamma of the root group ({r:,} agents) came out {bad} from the sparse solve (the weights "
                     f"span too many decades for it), and state reduction, dense, is offered up to "
                     f"{GTH_FALLBACK_LIMIT:,} agents")


def _gth_gamma(lrr: sp.csr_matrix) -> np.ndarray:
    """gamma of a strongly connected group by Grassmann-Taksar-Heyman state reduction.

    gamma^T L = 0 says that gamma is the stationary distribution of the continuous-time chain
    whose rate from state i to state j is w_ij (generator -L). GTH eliminates one state at a
    time and only ever adds, multiplies and divides positive numbers: the rates W (the
    off-diagonal of -L; the diagonal d_i is never used) and the sums of a row's rates to the
    states still left. So every entry comes out positive and accurate to a few ulps relative to
    itself, however many decades the weights span. A grounded solve (gamma_0 = 1) subtracts
    within d_i - sum_j w_ij instead: when agent i's tiny link (1e-8 beside 1e5) comes from the
    grounded agent, that difference is lost, the system is singular in floating point and
    gamma NaN, on a strongly connected graph. Dense, O(r^3): for root groups up to
    DIRECT_SOLVE_LIMIT agents (500 in a few tenths of a second).
    """
    a = -lrr.toarray()
    np.fill_diagonal(a, 0.0)
    r = a.shape[0]
    for k in range(r - 1, 0, -1):
        # the rates out of state k into the states not yet eliminated: positive on a strongly
        # connected group (eliminating states keeps the rest strongly connected)
        out = a[k, :k].sum()
        a[:k, k] /= out
        a[:k, :k] += np.outer(a[:k, k], a[k, :k])
    gamma = np.zeros(r)
    gamma[0] = 1.0
    for k in range(1, r):
        gamma[k] = gamma[:k] @ a[:k, k]
    return gamma / gamma.sum()


@dataclass(frozen=True)
class Lemma1:
    """Lemma 1 verified item by item for one Laplacian; each field is a measured fact."""

    which: str
    simple_zero_eigenvalue: bool
    other_eigenvalues_in_open_rhp: bool
    ones_right_null_vector: bool
    gamma_left_null_vector: bool
    gamma_nonnegative_sums_to_one: bool
    gamma_positive_exactly_at_roots: bool
    residual_L1: float
    residual_gammaL: float
    tolerance: float
    eigenvalue_method: str

    @property
    def holds(self) -> bool:
        return all(self.as_dict().values())

    def as_dict(self) -> dict[str, bool]:
        return {
            "simple_zero_eigenvalue": self.simple_zero_eigenvalue,
            "other_eigenvalues_in_open_rhp": self.other_eigenvalues_in_open_rhp,
            "ones_right_null_vector": self.ones_right_null_vector,
            "gamma_left_null_vector": self.gamma_left_null_vector,
            "gamma_nonnegative_sums_to_one": self.gamma_nonnegative_sums_to_one,
            "gamma_positive_exactly_at_roots": self.gamma_positive_exactly_at_roots,
        }


def _tolerance(lap: sp.csr_matrix) -> float:
    """Roundoff level of a residual of L: 64 sqrt(n) eps ||L||_inf (scales with the weights)."""
    scale = float(abs(lap).sum(axis=1).max()) if lap.nnz else 0.0
    return 64.0 * lap.shape[0] ** 0.5 * np.finfo(float).eps * scale


def _gamma_tolerance(n: int) -> float:
    """Roundoff level of gamma's entries: dimensionless (gamma sums to 1), so it must not scale
    with the weights; 64 sqrt(n) eps."""
    return 64.0 * max(n, 1) ** 0.5 * np.finfo(float).eps


def _spectrum_agreement(eigenvalues: np.ndarray, groups: int, tol: float) -> str:
    """What the dense spectrum says about Lemma 1's items 1-2, as a clause for the method.

    The zero eigenvalue of a Laplacian is semisimple and its eigenvectors well conditioned (1 on
    the right, gamma >= 0 on the left: condition <= sqrt(n)), so each of its ``groups`` computed
    copies lies within roundoff of ||L||, ``tol``; a genuine small eigenvalue may lie there too.
    """
    near_zero = np.abs(eigenvalues) <= tol
    found = int(near_zero.sum())
    rest_rhp = bool(np.all(eigenvalues[~near_zero].real > tol))
    if found == groups and rest_rhp:
        return (f"dense eigenvalues (numpy.linalg.eigvals) agree: {found} within roundoff ({tol:.1e}) of 0, "
                "the rest in the open right half-plane")
    return (f"dense eigenvalues (numpy.linalg.eigvals) cannot resolve it: {found} within roundoff ({tol:.1e}) "
            f"of 0 against {groups} source group{'s' if groups != 1 else ''}"
            + ("" if rest_rhp else ", and some others within roundoff of the imaginary axis")
            + "; the verdict rests on the graph's structure")


def lemma1(network: Network, which: str, tree: SpanningTree, gamma: np.ndarray | None,
           eigenvalues: np.ndarray | None) -> Lemma1:
    """Check the three items of Lemma 1 for L_w or L_b.

    Items 1 and 2 are theorems about the graph, and the verdict comes from them: the zero
    eigenvalue of a Laplacian with nonnegative weights is semisimple with multiplicity equal to
    the number of source groups, and Gershgorin's disks (centre d_i, radius d_i) put every other
    eigenvalue in the open right half-plane. With ``eigenvalues`` (dense path) the spectrum is a
    numerical confirmation, reported in ``eigenvalue_method``: it confirms when exactly as many
    eigenvalues as source groups lie within roundoff of 0 and the rest have real part above it.
    It cannot overrule the theorems: when the weights span many decades a genuine eigenvalue of
    L lies below the roundoff of ||L|| (a ring of 100 with one weight of 1e11 beside weights of
    1), and reading the spectrum alone said "no" to a graph that meets the conditions. Every
    tolerance is relative to the weights' scale (or dimensionless for gamma), so scaling all
    weights by 10^k changes no verdict.
    """
    lap = network.laplacian(which, sparse=True)
    tol = _tolerance(lap)
    gtol = _gamma_tolerance(network.n)
    res_1 = float(np.abs(lap @ np.ones(network.n)).max()) if network.n else 0.0
    simple = tree.holds
    others_rhp = True  # Gershgorin: disks |z - d_i| <= d_i touch the imaginary axis only at 0
    method = "source-group count and Gershgorin disks"
    if eigenvalues is None:
        method += " (sparse path)"
    else:
        method += "; " + _spectrum_agreement(eigenvalues, len(tree.source_groups), tol)
    if gamma is None:
        res_g = float("nan")
        gamma_null = nonneg = at_roots = False
    else:
        res_g = float(np.abs(lap.T @ gamma).max())
        gamma_null = bool(res_g <= tol)
        nonneg = bool(np.all(gamma >= -gtol) and abs(gamma.sum() - 1.0) <= gtol)
        # gamma is exactly 0 off the root group (consensus_gamma solves on the group alone), and
        # on it a genuine entry may be far below gtol: a ring of 10,000 with one weight of 1e9 has
        # gamma_i ~ 1e-13 there, and gamma > gtol read that root agent as no root (a wrong NO)
        positive = gamma > 0.0
        is_root = np.zeros(network.n, dtype=bool)
        is_root[list(tree.roots)] = True
        at_roots = bool(np.array_equal(positive, is_root))
    return Lemma1(which=which, simple_zero_eigenvalue=bool(simple),
                  other_eigenvalues_in_open_rhp=bool(others_rhp), ones_right_null_vector=bool(res_1 <= tol),
                  gamma_left_null_vector=bool(gamma_null), gamma_nonnegative_sums_to_one=bool(nonneg),
                  gamma_positive_exactly_at_roots=bool(at_roots), residual_L1=res_1,
                  residual_gammaL=res_g, tolerance=tol, eigenvalue_method=method)


def sigma(network: Network, gamma: np.ndarray, which: str) -> float:
    """1 / (1 + sum_i sum_j gamma_i x_ij T_ij) with x = w (sigma_S, Theorem 1) or b (eq. 5)."""
    return 1.0 / (1.0 + float(np.sum(gamma[network.to] * network.weights(which) * network.delay)))


def vbar(network: Network, gamma_b: np.ndarray, qdot0: np.ndarray) -> np.ndarray:
    """v̄ of eq. (5): sigma_v * sum_k gamma_k q̇_k(0), with gamma of L_b.

    The observer (eq. 4) conserves sum_i gamma_i v_i(t) + sum_ij gamma_i b_ij int_{t-T_ij}^t v_j,
    with gamma the left null vector of L_b: its time derivative is -gamma^T L_b v = 0. With zero
    history the integral starts at 0, and at consensus it is v̄ sum gamma_i b_ij T_ij, which
    gives eq. (5) with gamma = gamma_b (the paper's text names the gamma of L_w, which is the
    same only when B is proportional to W on each root group).
    """
    qdot0 = np.asarray(qdot0, dtype=float)
    return sigma(network, gamma_b, "b") * (gamma_b @ qdot0)


def constant_history_vbar(network: Network, gamma_b: np.ndarray, qdot0: np.ndarray) -> np.ndarray:
    """What the observer reaches when every link's history is the sender's value at t = 0.

    The conserved quantity of :func:`vbar` then starts with the history's integral T_ij q̇_j(0):
    v̄ = sigma_v (sum_i gamma_i q̇_i(0) + sum_ij gamma_i b_ij T_ij q̇_j(0)), gamma of L_b."""
    qdot0 = np.asarray(qdot0, dtype=float)
    start = gamma_b @ qdot0 + np.sum((gamma_b[network.to] * network.b * network.delay)[:, None] * qdot0[network.frm],
                                     axis=0)
    return sigma(network, gamma_b, "b") * start


def history_consensus_velocity(check: "GraphCheck", qdot0, history: str) -> np.ndarray | None:
    """What the agents agree on under a scenario's ``history``: ``check.consensus_velocity``
    (v̄ of eq. (5), the paper's zero history, or q̇_L with a leader), except that a constant
    history without a leader gives :func:`constant_history_vbar`."""
    if history != "constant" or check.leader is not None or check.vbar is None or qdot0 is None:
        return check.consensus_velocity
    return constant_history_vbar(check.network, check.gamma_b, qdot0)


@dataclass(frozen=True)
class LeaderCheck:
    """Corollaries 1-2: the augmented graph G* must have a spanning tree rooted at vertex 0."""

    spanning_tree: bool
    unreached: tuple[int, ...]
    velocity: np.ndarray

    @property
    def unreached_agents(self) -> tuple[int, ...]:
        """Labels (1..n) of the agents the leader does not reach (``unreached`` are positions)."""
        return tuple(i + 1 for i in self.unreached)

    def explanation(self) -> str:
        if self.spanning_tree:
            return "the leader (vertex 0) reaches every agent"
        return f"the leader has no path to agents {list(self.unreached_agents)}"


def leader_check(network: Network) -> LeaderCheck:
    """Spanning tree of G* rooted at the leader (vertex 0), with the agents it misses."""
    leader = network.leader
    if leader is None:
        raise ValueError("the network has no leader")
    n = network.n
    frm = np.concatenate([network.frm, np.full(leader.to.size, n)])
    to = np.concatenate([network.to, leader.to])
    info = sp.csr_matrix((np.ones(frm.size), (frm, to)), shape=(n + 1, n + 1))
    reached = breadth_first_order(info, n, directed=True, return_predecessors=False)
    mask = np.zeros(n + 1, dtype=bool)
    mask[reached] = True
    unreached = tuple(int(i) for i in np.flatnonzero(~mask[:n]))
    return LeaderCheck(spanning_tree=not unreached, unreached=unreached,
                       velocity=np.asarray(leader.velocity, dtype=float))


@dataclass(frozen=True)
class GraphCheck:
    """Everything `delaycons check` reports, computed once.

    gamma_w / gamma_b are None without a spanning tree. ``vbar`` is eq. (5) (gamma of L_b) for
    the given initial velocities, None without them or without a spanning tree. With a leader
    the agents reach the leader's velocity instead (Corollary 1): ``consensus_velocity`` is the
    velocity the agents are predicted to agree on in either case.

    Every key of :meth:`to_dict` (the JSON of `delaycons check --json`) is an attribute or a
    property of this object with the same name; agents appear there as labels 1..n.
    """

    network: Network
    tree: SpanningTree
    gamma_w: np.ndarray | None
    gamma_b: np.ndarray | None
    laplacian_eigenvalues_w: np.ndarray | None
    laplacian_eigenvalues_b: np.ndarray | None
    lemma1_w: Lemma1
    lemma1_b: Lemma1
    sigma_S: float | None
    sigma_v: float | None
    vbar: np.ndarray | None
    leader: LeaderCheck | None
    qdot0: np.ndarray | None

    @property
    def spanning_tree(self) -> bool:
        """The follower graph has a spanning tree (Lemma 1's condition)."""
        return self.tree.holds

    @property
    def root_agents(self) -> tuple[int, ...]:
        return self.tree.root_agents

    @property
    def root_groups(self) -> tuple[tuple[int, ...], ...]:
        return self.tree.root_groups

    @property
    def conditions_hold(self) -> bool:
        """Theorem 1's condition without a leader; Corollary 1-2's with one."""
        if self.leader is not None:
            return self.leader.spanning_tree
        return self.tree.holds and self.lemma1_w.holds and self.lemma1_b.holds

    @property
    def consensus_velocity(self) -> np.ndarray | None:
        """The predicted common velocity: q̇_L with a leader that reaches everyone, else v̄."""
        if self.leader is not None:
            return self.leader.velocity if self.leader.spanning_tree else None
        return self.vbar

    @property
    def predicted_velocity(self) -> np.ndarray | None:
        """Alias of :attr:`consensus_velocity`."""
        return self.consensus_velocity

    @property
    def leader_spanning_tree(self) -> bool | None:
        return None if self.leader is None else self.leader.spanning_tree

    @property
    def leader_unreached(self) -> tuple[int, ...] | None:
        return None if self.leader is None else self.leader.unreached_agents

    @property
    def leader_velocity(self) -> np.ndarray | None:
        return None if self.leader is None else self.leader.velocity

    def to_dict(self) -> dict:
        """Plain values for JSON (keys are this object's attribute names; agents are labels)."""
        net = self.network

        def vec(x):
            return None if x is None else np.asarray(x, dtype=float).tolist()

        def pairs(ev):
            return None if ev is None else [[float(z.real), float(z.imag)] for z in ev]

        out = {
            "scenario": net.name, "agents": net.n, "links": net.num_edges, "dof": net.dof,
            "spanning_tree": self.spanning_tree,
            "root_agents": list(self.root_agents),
            "root_groups": [list(g) for g in self.root_groups],
            "explanation": self.tree.explanation(),
            "gamma_w": vec(self.gamma_w), "gamma_b": vec(self.gamma_b),
            "laplacian_eigenvalues_w": pairs(self.laplacian_eigenvalues_w),
            "laplacian_eigenvalues_b": pairs(self.laplacian_eigenvalues_b),
            "lemma1_w": self.lemma1_w.as_dict(), "lemma1_b": self.lemma1_b.as_dict(),
            "lemma1_method": self.lemma1_w.eigenvalue_method,
            "sigma_S": self.sigma_S,
            "sigma_S_uses": "gamma_w (left null vector of L_w), w_ij, T_ij: Theorem 1's proof",
            "sigma_v": self.sigma_v,
            "vbar": vec(self.vbar),
            "vbar_uses": "gamma_b (left null vector of L_b), b_ij, T_ij: eq. (5), derived from the observer (4)",
            "consensus_velocity": vec(self.consensus_velocity),
            "conditions_hold": self.conditions_hold,
        }
        if self.leader is not None:
            out["leader_spanning_tree"] = self.leader_spanning_tree
            out["leader_unreached"] = list(self.leader_unreached)
            out["leader_velocity"] = vec(self.leader_velocity)
        return out


def _eigenvalues(network: Network, which: str) -> np.ndarray | None:
    if network.n > DENSE_EIGENVALUE_LIMIT:
        return None
    with single_blas_thread():         # 200 agents: 0.04 s against 1.1 s with the default threads
        ev = np.linalg.eigvals(network.laplacian(which))
    return ev[np.lexsort((ev.imag, ev.real))]


def _initial_velocities(network: Network, qdot0) -> np.ndarray:
    """q̇(0) as a finite (n, m) float array, or NetworkError naming what is wrong."""
    try:
        qd = np.asarray(qdot0, dtype=float)
    except (TypeError, ValueError):
        raise NetworkError("qdot0 must be an (n, m) array of numbers") from None
    if qd.ndim == 1:
        qd = qd[:, None]
    if qd.ndim != 2 or qd.shape[0] != network.n:
        raise NetworkError(f"qdot0 must have shape ({network.n}, m), got {qd.shape}")
    bad = np.argwhere(~np.isfinite(qd))
    if bad.size:
        i, k = bad[0]
        raise NetworkError(f"qdot0 of agent {i + 1}, coordinate {k + 1} must be finite, got {qd[i, k]}")
    qd.setflags(write=False)
    return qd


def check_network(network: Network, qdot0=None) -> GraphCheck:
    """Lemma 1 for L_w and L_b, gamma, sigma_S, sigma_v, v̄ and, with a leader, Corollary 1-2.

    Parameters
    ----------
    network : Network
    qdot0 : (n, m) array, optional
        Initial velocities q̇_i(0) = v_i(0), for v̄ of eq. (5).
    """
    tree = network.spanning_tree
    gamma_w = network.gamma("w") if tree.holds else None
    gamma_b = network.gamma("b") if tree.holds else None
    ev_w, ev_b = _eigenvalues(network, "w"), _eigenvalues(network, "b")
    l_w = lemma1(network, "w", tree, gamma_w, ev_w)
    l_b = lemma1(network, "b", tree, gamma_b, ev_b)
    sigma_s = sigma(network, gamma_w, "w") if gamma_w is not None else None
    sigma_v = sigma(network, gamma_b, "b") if gamma_b is not None else None
    qd = None if qdot0 is None else _initial_velocities(network, qdot0)
    v = vbar(network, gamma_b, qd) if (gamma_b is not None and qd is not None) else None
    lead = leader_check(network) if network.leader is not None else None
    for arr in (v, ev_w, ev_b):
        if arr is not None:
            arr.setflags(write=False)
    return GraphCheck(network=network, tree=tree, gamma_w=gamma_w, gamma_b=gamma_b,
                      laplacian_eigenvalues_w=ev_w, laplacian_eigenvalues_b=ev_b, lemma1_w=l_w, lemma1_b=l_b,
                      sigma_S=sigma_s, sigma_v=sigma_v, vbar=v, leader=lead, qdot0=qd)
