"""Structure before numerics: the block-triangular split of det M(p), exact and Lambert-W roots of
blocks, proven bounds, the located roots of small blocks, and completeness against independent
references (Lambert-W closed forms, a dense collocation of the whole network at a high node count,
and an argument-principle count written here with numpy alone)."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import connected_components
from scipy.special import lambertw

from delaycons.analysis import generators
from delaycons.analysis.network import Network, make_leader
from delaycons.analysis.spectrum import decompose, rhp_count, rightmost_roots, vertical_bound, zero_root
from delaycons.analysis.spectrum.closedform import LambertBranchError
from delaycons.analysis.spectrum.structure import _single_linkage
from delaycons.analysis.system import DelaySystem

from _large_block import large_block_path


def independent_count(system: DelaySystem, line: float) -> int:
    """Zeros of det M(p) with Re p > line, by the winding of numpy's det along a rectangle.

    The rectangle is bounded here from the data alone (Gershgorin: a root with Re p >= line has
    |p - d_i| <= sum_e |a_e| e^{-tau_e line} for some row i), so it holds every such root. The
    sampling starts uniform (16 points per period 2 pi / tau_max of the delay terms, at least
    20,000 per side) and is bisected until every phase step is below 0.5 rad.
    """
    radii = np.bincount(system.rows, weights=np.abs(system.values) * np.exp(-line * system.delays),
                        minlength=system.size)
    reach = float(np.max(np.abs(system.diagonal - line) + radii)) + 1.0
    right, top = line + reach, reach
    corners = [complex(right, -top), complex(right, top), complex(line, top), complex(line, -top)]
    points = max(20000, int(16 * 2 * top * system.tau_max / (2 * np.pi)))
    t = np.linspace(0.0, 4.0, 4 * points, endpoint=False)

    def on_path(s):
        side = np.minimum(s.astype(int), 3)
        a, b = np.array(corners)[side], np.array(corners[1:] + corners[:1])[side]
        return a + (b - a) * (s - side)

    def g(s):
        # det M / (p - far)^N: the same zeros, no poles, and no growth of |p|^N along the sides
        p = on_path(s)
        return np.linalg.det(system.matrix_stack(p)) / (p - (line - 4.0 * reach)) ** system.size

    vals = g(t)
    for _ in range(40):
        steps = np.angle(np.roll(vals, -1) / vals)
        bad = np.flatnonzero(np.abs(steps) >= 0.5)
        if bad.size == 0:
            break
        nxt = np.where(bad + 1 < t.size, t[(bad + 1) % t.size], 4.0)
        mid = 0.5 * (t[bad] + nxt)
        t = np.concatenate([t, mid])
        vals = np.concatenate([vals, g(mid)])
        order = np.argsort(t)
        t, vals = t[order], vals[order]
    steps = np.angle(np.roll(vals, -1) / vals)
    assert np.max(np.abs(steps)) < 0.5, "the reference count is under-sampled"
    return int(round(np.sum(steps) / (2 * np.pi)))


def check_complete_by_independent_count(system: DelaySystem, res) -> None:
    """The roots returned are all there are right of a line in their widest gap (a line at least
    as far right as the validation line, so inside the region the result claims complete, and
    far enough from every root for uniform sampling): an independent count there must equal the
    multiplicities right of it."""
    reals = np.unique(np.concatenate([res.roots.real, [res.validation.line]]))[::-1]
    gaps = reals[:-1] - reals[1:]
    i = int(np.argmax(gaps))
    line = 0.5 * (reals[i] + reals[i + 1])
    assert independent_count(system, line) == int(np.sum(res.multiplicities[res.roots.real > line]))


def lambert_union(parts, branches=range(-30, 30)) -> np.ndarray:
    """Roots of each (n, w, T, ground) directed ring block, concatenated (closed form)."""
    return np.concatenate([generators.ring_roots(n, w, T, ground=g, branches=branches) for n, w, T, g in parts])


def assert_is_rightmost(res, reference: np.ndarray, tol: float = 1e-10):
    """Every root returned is a reference root, and no reference root right of the validation
    line is missing (multiplicities counted by repetition in ``reference``)."""
    dist = np.min(np.abs(res.roots[:, None] - reference[None, :]), axis=1)
    assert np.all(dist <= tol * np.maximum(1.0, np.abs(res.roots))), dist
    line = res.validation.line
    right = reference[reference.real > line]
    assert len(right) == res.validation.count == int(np.sum(res.multiplicities[res.roots.real > line]))


# ------------------------------------------------------------------------------- the split
def block_network() -> Network:
    """Three rings A (agents 1-3), B (4-7), C (8-9), B hearing A and C hearing B, each agent of
    B and C hearing exactly one agent of the ring before: uniform diagonals (ring weight + g)."""
    edges = []
    for ring, w, T in (((1, 2, 3), 1.0, 0.5), ((4, 5, 6, 7), 2.0, 1.3), ((8, 9), 0.7, 3.0)):
        for i, j in zip(ring, ring[-1:] + ring[:-1]):
            edges.append((i, j, w, w, T))
    edges += [(4, 1, 0.5, 0.5, 0.2), (5, 2, 0.5, 0.5, 0.9), (6, 3, 0.5, 0.5, 0.4), (7, 1, 0.5, 0.5, 1.1),
              (8, 4, 0.3, 0.3, 2.0), (9, 6, 0.3, 0.3, 0.1)]
    return Network.from_edges(9, edges)


def test_components_are_in_topological_order_and_factor_det():
    sys_ = block_network().system("w")
    comps = sys_.components
    assert [c.tolist() for c in comps] == [[0, 1, 2], [3, 4, 5, 6], [7, 8]]
    label = np.empty(sys_.size, dtype=int)
    for c, states in enumerate(comps):
        label[states] = c
    assert np.all(label[sys_.cols] <= label[sys_.rows])            # a block reads only earlier blocks
    rng = np.random.default_rng(1)
    for p in rng.uniform(-2, 1, 4) + 1j * rng.uniform(-3, 3, 4):
        whole = np.linalg.det(sys_.matrix(p))
        parts = np.prod([np.linalg.det(sys_.subsystem(s).matrix(p)) for s in comps])
        assert whole == pytest.approx(parts, rel=1e-12)
    kinds = [c.kind for c in decompose(sys_)]
    assert kinds == ["lambert", "lambert", "lambert"]
    assert [c.zero_multiplicity for c in decompose(sys_)] == [1, 0, 0]


def test_block_triangular_rings_give_the_union_of_their_lambert_roots():
    # reference: each block is a ring with its own delay; B and C are grounded by the one link
    # each agent hears from the ring before (ground = 0.5, 0.3)
    ref = lambert_union([(3, 1.0, 0.5, 0.0), (4, 2.0, 1.3, 0.5), (2, 0.7, 3.0, 0.3)])
    res = rightmost_roots(block_network(), k=25)
    assert set(res.methods) == {"lambert-w"} and res.components == 3
    assert_is_rightmost(res, ref)
    assert res.roots[0] == 0 and res.multiplicities[0] == 1
    assert np.all(res.residuals <= 1e-13)
    # the plain approach, one collocation of the whole network, agrees
    plain = rightmost_roots(block_network(), k=25, structure=False)
    assert set(plain.methods) == {"igd-dense"}
    np.testing.assert_allclose(plain.roots, res.roots, rtol=0, atol=1e-10)


@pytest.mark.parametrize("n, T", [(2, 0.1), (3, 20.0), (7, 1.0), (20, 0.4), (200, 2.0)])
def test_directed_rings_match_lambert_w(n, T):
    w = 1.3
    res = rightmost_roots(generators.ring(n, w=w, delay=T), k=12)
    ref = generators.ring_roots(n, w, T, branches=range(-40, 40))
    assert_is_rightmost(res, ref)
    assert set(res.methods) == {"lambert-w"}
    assert np.all(res.residuals <= 1e-10)


def test_ring_whose_lambert_argument_is_beyond_the_float_range():
    # a 2-ring with w = 20 on T = 40 s: z = tau mu e^{-d tau} = 800 e^{800} overflows a float. Each
    # root must solve its scalar factor f(p) = p + 20 - mu e^{-40 p} (mu = +-20, the eigenvalues of
    # the ring's coupling) to the rounding of p = d + W / tau (a Newton step |f / f'| within a few
    # eps |d|), and an independent count must find no root missing
    w, T = 20.0, 40.0
    net = generators.ring(2, w=w, delay=T)
    res = rightmost_roots(net, k=12)
    assert set(res.methods) == {"lambert-w"}
    assert np.all(np.isfinite(res.roots))
    p, mu = res.roots[:, None], np.array([w, -w])[None, :]
    step = np.abs((p + w - mu * np.exp(-T * p)) / (1.0 + T * mu * np.exp(-T * p)))
    assert np.all(np.min(step, axis=1) <= 64 * np.finfo(float).eps * w)
    assert res.roots[0] == 0 and res.multiplicities[0] == 1 and np.all(res.roots[1:].real < 0)
    check_complete_by_independent_count(net.system("w"), res)


@pytest.mark.parametrize("T", [1e4, 1e6])
def test_ring_on_a_delay_of_days_has_its_roots_next_to_the_axis_to_full_precision(T):
    # a 2-ring with w = 1: the roots right of the k-th all lie within ~1e-17 of the axis (Re p
    # ~ -(Im p)^2 / (2 T)), far closer than eps |d| = 2e-16, where p = d + W / T would leave no
    # digit of their real parts; all of them tie unless a tie's floor shrinks with T; and the
    # plain branch bound passes them only after ~T / (2 pi) branches. Reference: the same closed
    # form in 60-digit arithmetic (mpmath). Re p = (log(tau |mu|) - log |W|) / tau keeps about
    # eps log(tau |mu|) / tau absolute: 4-5 digits of 5e-18 at T = 1e6 s
    import mpmath
    net = generators.ring(2, w=1.0, delay=T)
    res = rightmost_roots(net, k=6)
    assert set(res.methods) == {"lambert-w"} and 6 <= res.roots.size <= 8
    assert res.roots[0] == 0 and res.multiplicities[0] == 1 and np.all(res.roots[1:].real < 0)
    with mpmath.workdps(60):
        ref = []
        for mu in (1, -1):                                   # the eigenvalues of the ring's coupling
            z = T * mu * mpmath.exp(T)                       # tau mu e^{-d tau}, d = -1
            ref += [complex(-1 + mpmath.lambertw(z, b) / T) for b in range(-6, 7)]
    ref = np.array(ref)
    for p in res.roots[1:]:
        q = ref[np.argmin(np.abs(ref - p))]
        assert abs(p.imag - q.imag) <= 1e-12 * abs(q.imag) and abs(p.real - q.real) <= 1e-3 * abs(q.real), (p, q)


@pytest.mark.parametrize("a, T", [(1.0, 1.0), (1.0, 2.0), (1.0, 7.0), (1.0, 8.5), (3.0, 20.0), (0.5, 0.1)])
def test_right_half_plane_count_of_a_scalar_delay_equation_from_its_closed_form(a, T):
    # x' = -a x(t - T): a pair of roots crosses into Re p > 0 at a T = pi/2 + 2 pi k (Hayes), so
    # 2 ceil((a T - pi/2) / (2 pi)) roots lie right of the axis; the closed-form count and the
    # argument principle on the box of proven bounds both give it
    from delaycons.analysis.spectrum.contour import argument_count
    sys_ = DelaySystem.from_entries(1, [0], [0], [-a], [T])
    expected = 2 * max(0, int(np.ceil((a * T - np.pi / 2) / (2 * np.pi))))
    count = rhp_count(sys_)
    assert count.method == "lambert-w" and count.count == expected
    assert argument_count(sys_, 0.0, None, deflate=np.zeros(0, dtype=complex)).count == expected


def test_right_half_plane_count_next_to_the_axis_on_a_delay_of_days():
    # the 2-ring on 1e6 s: its roots lie ~5e-18 left of the axis, where a contour along the axis
    # meets an LU pivot at rounding level (OnRootError); the closed form tells their side
    res = rhp_count(generators.ring(2, w=1.0, delay=1e6))
    assert res.count == 0 and res.method == "lambert-w"


@pytest.mark.parametrize("T, said", [(1e8, "within its rounding error"), (1e12, "closer than float64 tells roots apart"),
                                     (1e100, "closer than float64 tells roots apart")])
def test_delays_too_long_for_float64_are_a_named_failure(T, said):
    # past ~3e7 s (unit weights) the roots next to the axis lie closer to it than their rounding,
    # and past ~6e9 s neighbouring branches merge: the enumeration never reached a line left of
    # them (a hang), or would have merged distinct roots into false multiplicities
    with pytest.raises(ArithmeticError, match=f"{said}.*too long to analyse"):
        rightmost_roots(generators.ring(2, w=1.0, delay=T), k=6)


def test_sharp_branch_bound_holds_for_every_branch_past_it():
    # the roots of p - d - mu e^{-tau p} on branches |l| >= l0 (scipy's lambertw, 60 branches on)
    # lie left of the sharp bound, which is never right of the plain one
    from scipy.special import lambertw
    from delaycons.analysis.spectrum.closedform import branch_bound
    rng = np.random.default_rng(5)
    for _ in range(200):
        d, tau = -float(np.exp(rng.uniform(-3, 3))), float(np.exp(rng.uniform(-3, 4)))
        mu = complex(*rng.normal(size=2)) * float(np.exp(rng.uniform(-2, 2)))
        l0 = int(rng.integers(2, 40))
        sharp = branch_bound(np.array([abs(mu)]), tau, l0, diagonal=d)[0]
        assert sharp <= branch_bound(np.array([abs(mu)]), tau, l0)[0]
        z = tau * mu * np.exp(-d * tau)
        if not np.isfinite(z):
            continue
        ls = np.concatenate([np.arange(l0, l0 + 60), -np.arange(l0, l0 + 60)])
        p = d + lambertw(z, ls) / tau
        assert np.all(p.real <= sharp + 1e-12 * max(1.0, abs(sharp))), (d, tau, mu, l0)


def test_single_linkage_through_a_tree_groups_as_the_sweep_does(monkeypatch):
    from delaycons.analysis.spectrum import structure
    rng = np.random.default_rng(3)
    for relative in (False, True):
        z = rng.normal(size=1500) * 1e-9 + 1j * rng.normal(size=1500) * rng.choice([1e-9, 1.0, 1e3], 1500)
        z = np.concatenate([z, z + 1e-11 * rng.normal(size=1500)])
        monkeypatch.setattr(structure, "KD_TREE_FROM", 10 ** 9)
        sweep = structure._single_linkage(z, 1e-10, relative=relative)
        monkeypatch.setattr(structure, "KD_TREE_FROM", 100)
        tree = structure._single_linkage(z, 1e-10, relative=relative)
        assert 1000 < len(sweep) < 3000
        assert len(tree) == len(sweep) and all(np.array_equal(a, b) for a, b in zip(tree, sweep))


def test_long_delays_end_in_a_named_failure_not_an_endless_enumeration():
    """A 3-ring with tau |mu| = 1e9 needs some 3e8 Lambert-W branches before its rightmost roots
    are certified, and at tau = 1e100 neighbouring branches (2 pi / tau apart) merge in float64:
    both are named failures (they doubled the branches without end); tau = 1e4 s still solves,
    each root a root of its scalar factor p + w - mu e^{-tau p} (mu = w zeta, zeta^3 = 1) to the
    rounding of p = d + W / tau, a Newton step within a few eps w."""
    for T in (1e9, 1e100):
        with pytest.raises(LambertBranchError):
            rightmost_roots(generators.ring(3, w=1.0, delay=T), k=10)
    w, T = 1.0, 1e4
    res = rightmost_roots(generators.ring(3, w=w, delay=T), k=10)
    assert set(res.methods) == {"lambert-w"} and res.roots[0] == 0
    p, mu = res.roots[:, None], w * np.exp(2j * np.pi * np.arange(3) / 3)[None, :]
    step = np.abs((p + w - mu * np.exp(-T * p)) / (1.0 + T * mu * np.exp(-T * p)))
    assert np.all(np.min(step, axis=1) <= 64 * np.finfo(float).eps * w)


def test_single_linkage_groups_a_vertical_line_as_all_pairs_do():
    """The groups of _single_linkage (a scan along the axis the points spread on) against every
    pair compared: a vertical line of roots, as one long delay gives, with close pairs on it, and
    a cloud with near-duplicates."""
    rng = np.random.default_rng(7)
    gaps = np.where(np.arange(799) % 3 == 0, 5e-11, 2e-9)
    line = -1e-9 + 1j * np.concatenate([[0.0], np.cumsum(gaps)]) - 4e-7j
    cloud = rng.normal(size=300) + 1j * rng.normal(size=300)
    cloud = np.concatenate([cloud, cloud[:40] * (1 + 3e-11), 1e3 * cloud[40:60], 1e3 * cloud[40:60] + 5e-8])
    tol = 1e-10
    for z in (line, cloud, np.concatenate([line, cloud])):
        mag = np.maximum(1.0, np.abs(z))
        close = np.abs(z[:, None] - z[None, :]) <= tol * np.maximum(mag[:, None], mag[None, :])
        _, labels = connected_components(csr_matrix(close), directed=False)
        expected = {frozenset(np.flatnonzero(labels == g).tolist()) for g in np.unique(labels)}
        assert {frozenset(g.tolist()) for g in _single_linkage(z, tol, relative=True)} == expected


@pytest.mark.parametrize("n, k, T", [(6, 2, 0.1), (9, 3, 1.5), (12, 4, 20.0)])
def test_circulant_ring_lattices_match_lambert_w(n, k, T):
    w = 0.8
    res = rightmost_roots(generators.ring_lattice(n, k, w=w, delay=T), k=14)
    ref = generators.circulant_roots(n, [w] * k, T, branches=range(-40, 40))
    assert_is_rightmost(res, ref)
    assert set(res.methods) == {"lambert-w"}


def test_large_ring_is_a_weighted_cycle():
    # 2,000 agents: the cycle's eigenvalues are the N-th roots of the product of its weights, no
    # dense eigenvalue problem at all
    n, w, T = 2000, 1.0, 0.5
    res = rightmost_roots(generators.ring(n, w=w, delay=T), k=10)
    comp = generators.ring(n, w=w, delay=T).system("w").spectral_components[0]
    assert comp.mu_method == "cycle"
    assert_is_rightmost(res, generators.ring_roots(n, w, T, branches=range(-3, 3)))
    assert res.seconds < 30


def test_identical_blocks_give_double_roots():
    # rings B = {4, 5, 6} and C = {7, 8, 9} hear ring A = {1, 2, 3} the same way: every root of
    # B's closed form is a root of C's too, so det M has it twice
    edges = [(1, 3, 1.0, 1.0, 0.5), (2, 1, 1.0, 1.0, 0.5), (3, 2, 1.0, 1.0, 0.5)]
    for ring in ((4, 5, 6), (7, 8, 9)):
        for i, j in zip(ring, ring[-1:] + ring[:-1]):
            edges.append((i, j, 2.0, 2.0, 0.8))
        edges += [(ring[0], 1, 0.5, 0.5, 0.3), (ring[1], 2, 0.5, 0.5, 0.3), (ring[2], 3, 0.5, 0.5, 0.3)]
    res = rightmost_roots(Network.from_edges(9, edges), k=16)
    b = generators.ring_roots(3, 2.0, 0.8, ground=0.5, branches=range(-20, 20))
    a = generators.ring_roots(3, 1.0, 0.5, branches=range(-20, 20))
    assert_is_rightmost(res, np.concatenate([a, b, b]))
    from_b = np.min(np.abs(res.roots[:, None] - b[None, :]), axis=1) <= 1e-10
    assert np.all(res.multiplicities[from_b] == 2) and np.all(res.multiplicities[~from_b] == 1)


def test_complete_graph_repeated_eigenvalue():
    # A = w (J - I) has eigenvalues (n - 1) w once and -w (n - 1) times, so every Lambert-W
    # root of p + (n - 1) w + w e^{-Tp} = 0 has multiplicity n - 1
    n, w, T = 5, 1.0, 0.7
    res = rightmost_roots(generators.complete(n, w=w, delay=T), k=8)
    d = (n - 1) * w
    simple = np.array([lambertw(T * d * w / w * np.exp(d * T), l) / T - d for l in range(-10, 10)])
    repeated = np.array([lambertw(-T * w * np.exp(d * T), l) / T - d for l in range(-10, 10)])
    assert_is_rightmost(res, np.concatenate([simple] + [repeated] * (n - 1)))
    rep = np.min(np.abs(res.roots[:, None] - repeated[None, :]), axis=1) <= 1e-10
    assert rep.any() and np.all(res.multiplicities[rep] == n - 1)


# ----------------------------------------------------------------------- proven bounds
@pytest.mark.parametrize("seed", [0, 1])
def test_right_and_vertical_bounds_hold_for_the_roots(seed):
    net = generators.random_digraph(7, degree=2, rng=np.random.default_rng(seed))
    sys_ = net.system("b")
    res = rightmost_roots(sys_, k=30)
    assert sys_.right_bound() == 0.0 and np.all(res.roots.real <= 0.0)
    for line in (-0.5, -1.0, -2.0):
        y = vertical_bound(sys_, line)
        right = res.roots[res.roots.real >= line]
        assert np.all(np.abs(right.imag) < y)
    # a scalar DDE with a positive root: p = 0.5 + W(0.3 e^{-0.5}) is right of the bound's zero
    dde = DelaySystem.from_matrices([[0.5]], [(1.0, [[0.3]])])
    top = float(np.real(0.5 + lambertw(0.3 * np.exp(-0.5))))
    assert dde.right_bound() >= top > 0


# ------------------------------------------------------------ random digraphs vs references
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_digraph_against_dense_generator_and_independent_count(seed):
    rng = np.random.default_rng(seed)
    net = generators.random_digraph(6, degree=2, delay=(0.1, 2.0), backbone=False, rng=rng)
    res = rightmost_roots(net, k=10)
    # DDE-BIFTOOL's approach: one dense Chebyshev generator of the whole network at a high node
    # count (60 nodes resolve exp(lambda theta) on [-2, 0] far beyond these roots)
    plain = rightmost_roots(net, k=len(res.roots), structure=False, nodes=60, newton=False, validate=False)
    dist = np.min(np.abs(res.roots[:, None] - plain.roots[None, :]), axis=1)
    assert np.all(dist <= 1e-8 * np.maximum(1.0, np.abs(res.roots)))
    assert independent_count(net.system("w"), res.validation.line) == res.validation.count
    assert np.all(res.residuals <= 1e-12)


def test_small_network_with_delays_over_two_decades_against_a_fine_dense_generator():
    # 10 agents, delays from 0.3 to 26 s: the k rightmost roots need more nodes than a small
    # block's dense collocation is allowed, so some are located by counts; the union must be the
    # rightmost roots of a dense generator of the whole network at a node count resolving them
    rng = np.random.default_rng(11)
    net = generators.random_digraph(10, degree=2, delay=(0.3, 26.0), backbone=True, rng=rng)
    res = rightmost_roots(net, k=10)
    assert "argument-principle" in set(res.methods)
    plain = rightmost_roots(net, k=len(res.roots) + 6, structure=False, method="dense", nodes=150,
                            newton=False, validate=False)
    dist = np.min(np.abs(res.roots[:, None] - plain.roots[None, :]), axis=1)
    assert np.all(dist <= 1e-7 * np.maximum(1.0, np.abs(res.roots)))
    # nothing the fine generator finds right of the reported k-th root is missing
    missing = plain.roots[plain.roots.real > res.roots.real.min() + 1e-9]
    assert np.all(np.min(np.abs(missing[:, None] - res.roots[None, :]), axis=1) <= 1e-7)
    assert np.all(res.residuals <= 1e-10)
    check_complete_by_independent_count(net.system("w"), res)


def test_near_neutral_block_is_located_by_counts():
    # large weights on long delays put thousands of roots next to the imaginary axis (up to
    # |Im p| ~ the weights): the collocation cannot resolve the ones right of the k-th, so the
    # block's roots are located by recursive argument-principle counts
    edges = [(1, 2, 308.25, 309.9, 0.1013), (1, 3, 6.18, 9.48, 44.637), (2, 3, 769.35, 636.66, 0.278),
             (3, 1, 233.52, 199.64, 10.93)]
    net = Network.from_edges(3, edges)
    res = rightmost_roots(net, k=10)
    assert "argument-principle" in set(res.methods)
    assert np.all(res.residuals <= 1e-10)
    check_complete_by_independent_count(net.system("w"), res)
    assert rhp_count(net).count == 0


def test_block_without_delays_gives_its_eigenvalues():
    # agent 1 (d = -1) feeds an undelayed mutual pair {2, 3}: the pair's block is x' = A0 x with
    # A0 = [[-2, 1], [1, -2]], eigenvalues -2 +- 1 (closed form); with agent 1's own root, -1 is
    # double
    sys_ = DelaySystem.from_entries(3, [1, 2, 1], [2, 1, 0], [1.0, 1.0, 0.5], [0.0, 0.0, 1.0])
    sys_ = DelaySystem(diagonal=[-1.0, -2.0, -2.0], rows=sys_.rows, cols=sys_.cols, values=sys_.values,
                       delays=sys_.delays)
    res = rightmost_roots(sys_, k=3)
    np.testing.assert_allclose(res.roots, [-1.0, -3.0], atol=1e-14)
    assert res.multiplicities.tolist() == [2, 1] and res.methods.tolist() == ["structure+eig", "eig"]


def test_grounded_chain_with_leader_is_exact():
    lead = make_leader([0.0], [1.0], [1], [1.0], [1.0], [1.0])
    res = rightmost_roots(generators.path(8, w=1.0, b=1.0, delay=1.0, leader=lead), leader=True, k=4)
    assert res.roots.tolist() == [-1.0] and res.multiplicities.tolist() == [8]
    assert res.methods.tolist() == ["structure"] and res.refinement.tolist() == ["exact"]


def test_shift_invert_cover_agrees_with_the_argument_principle(monkeypatch):
    # a 100-agent random digraph: its 94-state block is certified by the argument principle;
    # with the threshold lowered the same block is certified by the shift-invert cover instead,
    # and both must return the same roots (the cover's evidence: discs up to the vertical bound)
    import delaycons.analysis.spectrum.roots as roots_module
    net = generators.random_digraph(100, degree=3, backbone=False, rng=np.random.default_rng(2024))
    counted = rightmost_roots(net, k=10)
    assert counted.validation.methods == ("argument-principle",)
    monkeypatch.setattr(roots_module, "ARG_DENSE_LIMIT", 50)
    covered = rightmost_roots(net, k=10)
    assert covered.validation.methods == ("krylov-cover",)
    cover = covered.validation.parts[0].detail
    assert cover.covered and cover.line <= covered.validation.line
    np.testing.assert_allclose(covered.roots, counted.roots, rtol=0, atol=1e-10)
    assert np.all(covered.residuals <= 1e-10)


def test_each_cover_disc_is_collocated_for_its_own_reach(monkeypatch):
    # each shift's generator has the nodes that resolve exp(lambda theta) on its own disc
    # (|lambda| <= |sigma_j| + rho_j, the node rule at the candidates' accuracy) and no fewer, so
    # the discs low in the strip take fewer nodes than its top; the roots are those the argument
    # principle certifies
    import delaycons.analysis.spectrum.roots as roots_module
    from delaycons.analysis.spectrum.collocation import nodes_for
    net = generators.random_digraph(100, degree=3, backbone=False, rng=np.random.default_rng(2024))
    counted = rightmost_roots(net, k=10)
    monkeypatch.setattr(roots_module, "ARG_DENSE_LIMIT", 50)
    covered = rightmost_roots(net, k=10)
    cover = covered.validation.parts[0].detail
    block = max(net.system("w").spectral_components, key=lambda c: c.size).system
    assert len(cover.node_counts) == len(cover.shifts) == len(cover.radii)
    for z, rho, n in zip(cover.shifts, cover.radii, cover.node_counts):
        assert nodes_for(1.1 * (abs(z) + rho), block.tau_max, target=roots_module.CANDIDATE_TARGET) <= n
    assert cover.nodes == max(cover.node_counts) > min(cover.node_counts)
    np.testing.assert_allclose(covered.roots, counted.roots, rtol=0, atol=1e-10)


def test_cover_line_passes_a_conjugate_pair_that_the_count_splits():
    # k = 4 roots counted one by one: 0, -1 +- i, and the upper half of -2 +- i; the selection
    # keeps the pair together and places the validation line between -2 and -3, so the cover
    # must reach left of -3, not stop on the pair's real part
    from delaycons.analysis.spectrum import krylov
    lam = np.array([0.0, -1 + 1j, -1 - 1j, -2 + 1j, -2 - 1j, -3.0, -5.0])
    assert krylov._line(lam, 4, 1) < -3.0
    assert krylov._line(lam, 3, 1) == pytest.approx(-2.5)      # no tie: just left of the 4th


def test_iterative_shift_invert_solves_like_the_lu():
    # the preconditioned BiCGSTAB of large blocks against the LU of medium ones, on one block,
    # at a shift inside the strip of the rightmost roots (where M_N(sigma) is not diagonally
    # dominant): the same (A_N - sigma I)^{-1} f to the solver's own tolerance
    from delaycons.analysis.spectrum import collocation
    net = generators.random_digraph(100, degree=3, backbone=False, rng=np.random.default_rng(2024))
    block = max(net.system("w").spectral_components, key=lambda c: c.size).system
    f = np.random.default_rng(1).standard_normal(block.size * 17)
    for sigma in (-0.2, -0.2 + 0.9j):
        lu = collocation.ShiftInvert(block, 16, sigma, solver="sparse-lu")
        it = collocation.ShiftInvert(block, 16, sigma, solver="iterative")
        assert it.solver_kind == "iterative"
        x, y = lu.solve(f), it.solve(f)
        # the solve's error is its relative residual times the condition number of M_N(sigma)
        cond = np.linalg.cond(lu.matrix.toarray())
        assert np.linalg.norm(y - x) <= 100 * collocation.ITERATIVE_RTOL * cond * np.linalg.norm(x)
    with pytest.raises(ValueError, match="solver must be one of"):
        collocation.ShiftInvert(block, 16, -0.2, solver="splu")


def test_iterative_cover_agrees_with_the_argument_principle(monkeypatch):
    # the path of blocks too large to factorise (thousands of states) on a block small enough
    # for the argument principle: shift-invert cover with BiCGSTAB solves and the first shift
    # placed by the cloud-edge estimate, the same roots
    import delaycons.analysis.spectrum.collocation as collocation
    import delaycons.analysis.spectrum.krylov as krylov
    import delaycons.analysis.spectrum.roots as roots_module
    net = generators.random_digraph(100, degree=3, backbone=False, rng=np.random.default_rng(2024))
    counted = rightmost_roots(net, k=10)
    assert counted.validation.methods == ("argument-principle",)
    monkeypatch.setattr(roots_module, "ARG_DENSE_LIMIT", 50)
    monkeypatch.setattr(collocation, "DENSE_LU_LIMIT", 10)
    monkeypatch.setattr(collocation, "ITERATIVE_LIMIT", 50)
    monkeypatch.setattr(krylov, "ITERATIVE_LIMIT", 50)
    solvers = []
    real_init = collocation.ShiftInvert.__init__

    def spy(self, *args, **kwargs):
        real_init(self, *args, **kwargs)
        solvers.append(self.solver_kind)
    monkeypatch.setattr(collocation.ShiftInvert, "__init__", spy)
    covered = rightmost_roots(net, k=10)
    assert solvers and set(solvers) == {"iterative"}
    assert covered.validation.methods == ("krylov-cover",)
    np.testing.assert_allclose(covered.roots, counted.roots, rtol=0, atol=1e-10)
    assert np.all(covered.residuals <= 1e-10)


def test_unconverged_shift_invert_is_a_named_error(monkeypatch):
    # ARPACK converging on neither Krylov space (the wider one converges where the first did not,
    # so its failure is played here): the failure names the shift, the count and the space
    # instead of surfacing as ARPACK's own exception
    from delaycons.analysis.spectrum import ShiftInvertError, collocation
    net = generators.random_digraph(100, degree=3, backbone=False, rng=np.random.default_rng(2024))
    block = max(net.system("w").spectral_components, key=lambda c: c.size).system
    spaces = []

    def never(*args, **kwargs):
        spaces.append(kwargs["ncv"])
        raise collocation.spla.ArpackNoConvergence("no convergence", np.zeros(7), np.zeros((1, 7)))
    monkeypatch.setattr(collocation.spla, "eigs", never)
    with pytest.raises(ShiftInvertError, match="-0.2[+]0.5j.*7 of the 40 eigenvalues nearest sigma.*on 162 Krylov"):
        collocation.shift_invert_spectrum(block, 16, -0.2 + 0.5j, 40, rng=np.random.default_rng(0))
    assert spaces == [81, 162]


def test_shift_invert_that_does_not_converge_starts_again_on_a_wider_space(monkeypatch):
    # equidistant eigenvalues (a cover shift high in a large block's strip) defeat ARPACK on its
    # first Krylov space; the shift starts again on one twice as wide, from the same start vector
    from delaycons.analysis.spectrum import collocation
    net = generators.random_digraph(100, degree=3, backbone=False, rng=np.random.default_rng(2024))
    block = max(net.system("w").spectral_components, key=lambda c: c.size).system
    sigma = -0.2 + 0.5j
    plain, _, rho = collocation.shift_invert_spectrum(block, 16, sigma, 20, rng=np.random.default_rng(0))
    real_eigs = collocation.spla.eigs
    spaces = []

    def first_fails(*args, **kwargs):
        spaces.append((kwargs["ncv"], kwargs["maxiter"]))
        if len(spaces) == 1:
            raise collocation.spla.ArpackNoConvergence("no convergence", np.zeros(3), np.zeros((1, 3)))
        return real_eigs(*args, **kwargs)
    monkeypatch.setattr(collocation.spla, "eigs", first_fails)
    again, _, rho_again = collocation.shift_invert_spectrum(block, 16, sigma, 20, rng=np.random.default_rng(0))
    assert spaces == [(41, collocation.FIRST_RESTARTS), (82, collocation.ARPACK_RESTARTS)]
    np.testing.assert_allclose(np.sort_complex(again), np.sort_complex(plain), rtol=0, atol=1e-9)
    assert rho_again == pytest.approx(rho, rel=1e-9)


def test_wide_shift_invert_starts_on_the_wider_space():
    # wide=True skips the first Krylov space: one ARPACK run on the space twice as wide, with the
    # eigenvalues of the plain call; ``spaces`` names the spaces tried
    from delaycons.analysis.spectrum import collocation
    net = generators.random_digraph(100, degree=3, backbone=False, rng=np.random.default_rng(2024))
    block = max(net.system("w").spectral_components, key=lambda c: c.size).system
    sigma = -0.2 + 0.5j
    narrow, wide = [], []
    plain, _, rho = collocation.shift_invert_spectrum(block, 16, sigma, 20, rng=np.random.default_rng(0),
                                                      spaces=narrow)
    again, _, rho_again = collocation.shift_invert_spectrum(block, 16, sigma, 20, rng=np.random.default_rng(0),
                                                            wide=True, spaces=wide)
    assert narrow == [41] and wide == [82]
    np.testing.assert_allclose(np.sort_complex(again), np.sort_complex(plain), rtol=0, atol=1e-9)
    assert rho_again == pytest.approx(rho, rel=1e-9)


def test_cover_shifts_above_a_crowded_one_start_on_the_wide_space(monkeypatch):
    # the first cover shift fails on its first Krylov space (played here) and converges on the
    # wide one; every cover shift above it starts there, and the roots are those counted
    import delaycons.analysis.spectrum.collocation as collocation
    import delaycons.analysis.spectrum.krylov as krylov
    counted = rightmost_roots(generators.random_digraph(100, degree=3, backbone=False,
                                                        rng=np.random.default_rng(2024)), k=10)
    net = large_block_path(monkeypatch)
    # one shift at a time: two at once both start before either could find the first space short
    monkeypatch.setattr(krylov, "_workers", lambda: 1)
    real_eigs, real_solve = collocation.spla.eigs, collocation.shift_invert_spectrum
    failed = []

    def first_cover_space_fails(*args, **kwargs):
        if kwargs["tol"] == krylov.LOOSE_TOL and not failed:
            failed.append(kwargs["ncv"])
            raise collocation.spla.ArpackNoConvergence("no convergence", np.zeros(3), np.zeros((1, 3)))
        return real_eigs(*args, **kwargs)
    calls = []

    def spy(*args, **kwargs):
        out = real_solve(*args, **kwargs)
        calls.append((kwargs["tol"], list(kwargs["spaces"]) if kwargs.get("spaces") is not None else None))
        return out
    monkeypatch.setattr(collocation.spla, "eigs", first_cover_space_fails)
    monkeypatch.setattr(krylov, "shift_invert_spectrum", spy)
    covered = rightmost_roots(net, k=10)
    cover = [spaces for tol, spaces in calls if tol == krylov.LOOSE_TOL]
    assert len(cover) >= 3 and failed
    assert len(cover[0]) == 2 and cover[0][0] == failed[0]            # narrow, then wide
    assert all(spaces == [cover[0][1]] for spaces in cover[1:])       # wide at once
    # shifts outside the cover (the first one, the polish) keep the narrow space first
    assert all(spaces[0] < cover[0][1] for tol, spaces in calls if tol != krylov.LOOSE_TOL)
    np.testing.assert_allclose(covered.roots, counted.roots, rtol=0, atol=1e-10)


def test_cover_shifts_are_collocated_to_the_cover_target(monkeypatch):
    # on the path without Newton the block is collocated to KRYLOV_TARGET, except the cover's
    # shifts: those ask the node rule for COVER_TARGET at their disc (up the strip that is fewer
    # nodes), while the first shift and the polish keep KRYLOV_TARGET; the roots still meet the
    # residual target and agree with the argument principle's
    import delaycons.analysis.spectrum.collocation as collocation
    import delaycons.analysis.spectrum.krylov as krylov
    import delaycons.analysis.spectrum.roots as roots_module
    counted = rightmost_roots(generators.random_digraph(100, degree=3, backbone=False,
                                                        rng=np.random.default_rng(2024)), k=10)
    net = large_block_path(monkeypatch)
    real_solve = collocation.shift_invert_spectrum
    calls = {}

    def spy(system, nodes, sigma, nev, **kwargs):
        lam, vec, rho = real_solve(system, nodes, sigma, nev, **kwargs)
        modulus = 1.1 * (abs(sigma) + rho)
        # a disc that came out larger than guessed is solved again with more nodes: the last
        # solve at each shift is the one kept
        calls[(kwargs["tol"], complex(sigma))] = (
            kwargs["tol"], nodes, collocation.nodes_for(modulus, system.tau_max, target=krylov.COVER_TARGET),
            collocation.nodes_for(modulus, system.tau_max, target=roots_module.KRYLOV_TARGET))
        return lam, vec, rho
    monkeypatch.setattr(krylov, "shift_invert_spectrum", spy)
    covered = rightmost_roots(net, k=10)
    cover = [c for c in calls.values() if c[0] == krylov.LOOSE_TOL]
    others = [c for c in calls.values() if c[0] != krylov.LOOSE_TOL]
    assert cover and others
    assert all(nodes >= loose for _, nodes, loose, _ in cover)         # each disc resolved to COVER_TARGET
    assert any(nodes < tight for _, nodes, _, tight in cover)          # ... and not to KRYLOV_TARGET
    assert all(nodes >= tight for _, nodes, _, tight in others)
    np.testing.assert_allclose(covered.roots, counted.roots, rtol=0, atol=1e-10)
    assert np.all(covered.residuals <= 1e-10)


def test_cloud_edge_lies_among_the_rightmost_roots():
    # the circular-law estimate that places a large block's first shift: on the 94-state block
    # of the 100-agent benchmark network it falls between the rightmost nonzero root and the
    # 10th root certified by the argument principle (it is a placement, not a bound)
    from delaycons.analysis.spectrum import krylov
    net = generators.random_digraph(100, degree=3, backbone=False, rng=np.random.default_rng(2024))
    block = max(net.system("w").spectral_components, key=lambda c: c.size).system
    roots = rightmost_roots(block, k=10).roots.real
    edge = krylov._cloud_edge(block, block.right_bound())
    assert roots[-1] < edge < roots[1] < 0


def test_large_network_zero_root_without_the_laplacian_product(monkeypatch):
    # above PRODUCT_LU_LIMIT agents the LU of the Laplacian's minor is skipped: the zero root is
    # still simple with the same gamma^T M'(0) 1, and c, det'(0) are None rather than a guess
    from delaycons.analysis.spectrum import structure
    net = generators.random_digraph(12, degree=3, rng=np.random.default_rng(5))
    full = zero_root(net)
    monkeypatch.setattr(structure, "PRODUCT_LU_LIMIT", 5)
    small = zero_root(net)
    assert full.simple and small.simple and small.multiplicity == 1
    assert small.gammaT_Mprime_1 == full.gammaT_Mprime_1
    assert full.det_derivative > 0 and small.det_derivative is None and small.log10_laplacian_product is None


def test_system_without_delays_has_the_eigenvalues_of_a0():
    # x' = A_0 x: det M(p) = det(pI - A_0), a finite spectrum, all of it found and certified
    a0 = np.random.default_rng(3).normal(size=(7, 7)) - 3.0 * np.eye(7)
    res = rightmost_roots(DelaySystem.from_matrices(a0), k=20)
    found = np.sort_complex(np.repeat(res.roots, res.multiplicities))
    np.testing.assert_allclose(found, np.sort_complex(np.linalg.eigvals(a0)), atol=1e-10)


def test_single_agent_following_a_leader():
    # one agent, no links among agents, a leader heard with weight 1 and delay 0.3: the grounded
    # system is p + 1 (the leader's signal is an input), its one root is -1
    from delaycons.analysis.summary import analyze_network
    net = Network.from_edges(1, [], leader=make_leader([0.0], [1.0], to=[1], w=[1.0], b=[1.0], delay=[0.3]))
    summary = analyze_network(net, k=4)
    assert summary.all_pass
    np.testing.assert_allclose(summary.roots["w"].roots, [-1.0], atol=1e-14)


def test_large_block_reports_cover_eigenvalues_only_after_a_tight_solve(monkeypatch):
    # the path of blocks too large for Newton (thousands of states) on the 94-state block: no
    # Newton step, so the reported roots are the shift-invert eigenvalues themselves. The cover's
    # shifts run at LOOSE_TOL; here their eigenvalues are spoiled by 10 LOOSE_TOL relative (what
    # that tolerance allows; ARPACK happens to do far better on so small a block), so a reported
    # root taken from one of them without the tight solve again would miss both the argument
    # principle's roots and the residual target
    import delaycons.analysis.spectrum.collocation as collocation
    import delaycons.analysis.spectrum.krylov as krylov
    counted = rightmost_roots(generators.random_digraph(100, degree=3, backbone=False,
                                                        rng=np.random.default_rng(2024)), k=10)
    net = large_block_path(monkeypatch)
    tols, polished = [], []
    real_solve, real_polish = collocation.shift_invert_spectrum, krylov._polish

    def spoiled_solve(*args, **kwargs):
        tols.append(kwargs["tol"])
        lam, vec, radius = real_solve(*args, **kwargs)
        if kwargs["tol"] > krylov.TIGHT_TOL:
            lam = lam * (1.0 + 10 * kwargs["tol"])
        return lam, vec, radius

    def spy_polish(lam, vec, tol_all, line, *args):
        polished.append(int(np.sum((tol_all > krylov.TIGHT_TOL) & (lam.real > line))))
        return real_polish(lam, vec, tol_all, line, *args)
    monkeypatch.setattr(krylov, "shift_invert_spectrum", spoiled_solve)
    monkeypatch.setattr(krylov, "_polish", spy_polish)
    covered = rightmost_roots(net, k=10)
    assert covered.validation.methods == ("krylov-cover",)
    assert set(covered.refinement.tolist()) <= {"none", "zero"}
    # the cover found roots right of the line at the loose tolerance: the tight solves were needed
    assert krylov.LOOSE_TOL in tols and polished and min(polished) > 0
    np.testing.assert_allclose(covered.roots, counted.roots, rtol=0, atol=1e-10)
    assert np.all(covered.residuals <= 1e-10)
