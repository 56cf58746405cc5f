"""Characteristic roots of det M(p) = 0 (analysis.spectrum), checked against closed forms and
against each other: Lambert-W roots of a delayed ring, spectral vs Newton-refined roots, dense vs
sparse collocation, the argument principle, the structural zero root and Gershgorin."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.special import lambertw

from delaycons.analysis import generators
from delaycons.analysis.graph import consensus_gamma
from delaycons.analysis.network import Network, make_leader
from delaycons.analysis.spectrum import (ArgumentCountError, argument_count, delay_independent_certificate,
                                         nodes_for, rhp_count, rightmost_roots, zero_root)
from delaycons.analysis.spectrum.collocation import SPECTRAL_TARGET
from delaycons.analysis.system import DelaySystem


def ring(n: int, w: float, T: float, b: float = 1.5) -> Network:
    """Directed ring: agent i receives from agent i - 1 (agent 1 from agent n)."""
    return generators.ring(n, w=w, b=b, delay=T)


def ring_roots(n: int, w: float, T: float, branches: int = 6) -> np.ndarray:
    """Lambert-W closed form of the ring's roots over branches -branches..branches."""
    return generators.ring_roots(n, w, T, branches=range(-branches, branches + 1))


def random_digraph(n: int, extra: int, seed: int) -> Network:
    """A ring backbone (so a spanning tree exists) plus about ``extra`` random links."""
    return generators.random_digraph(n, degree=max(1, round(extra / n)), rng=np.random.default_rng(seed))


def det_m(net: Network, p: complex, which: str = "w") -> complex:
    return complex(np.linalg.det(net.system(which, leader=False).matrix(p)))


# ------------------------------------------------------------------------------ ring closed form
@pytest.mark.parametrize("n", [5, 6, 7, 8])
def test_ring_matches_lambert_w(n):
    w, T = 1.3, 0.7
    res = rightmost_roots(ring(n, w, T), k=10)
    ref = ring_roots(n, w, T)
    assert len(res.roots) in (10, 11)
    # every computed root is a Lambert-W root ...
    dist = np.min(np.abs(res.roots[:, None] - ref[None, :]), axis=1)
    assert np.all(dist <= 1e-10 * np.maximum(1.0, np.abs(res.roots)))
    # ... and no Lambert-W root to the right of the last one was skipped
    right = ref[ref.real > res.roots.real.min() + 1e-9]
    assert np.all(np.min(np.abs(right[:, None] - res.roots[None, :]), axis=1) <= 1e-10)
    assert res.roots[0] == 0 and res.zero_root.simple
    assert len(np.unique(np.round(res.roots, 8))) == len(res.roots)          # distinct
    assert np.all(np.diff(res.roots.real) <= 1e-12)                          # real part descending
    assert res.validation is not None and res.validation.line < res.roots.real.min()


def test_ring_observer_matrix_uses_b():
    n, T = 6, 0.4
    res = rightmost_roots(ring(n, 1.0, T, b=2.5), which="b", k=8)
    ref = ring_roots(n, 2.5, T)
    assert np.all(np.min(np.abs(res.roots[:, None] - ref[None, :]), axis=1) <= 1e-10)


def test_spectral_roots_agree_with_newton_to_spectral_accuracy():
    # the ring's block has a Lambert-W closed form; method="dense" forces the collocation
    n, w, T = 6, 1.3, 0.7
    net = ring(n, w, T)
    refined = rightmost_roots(net, k=10, method="dense")
    raw = rightmost_roots(net, k=10, newton=False, method="dense")
    assert set(refined.methods) == {"igd-dense"}
    assert not raw.refined[1:].any() and refined.refined[1:].all()
    assert raw.refinement[0] == refined.refinement[0] == "zero"
    np.testing.assert_array_equal(raw.nodes, refined.nodes)
    # the node rule interpolates exp(lambda theta) to SPECTRAL_TARGET; eigenvalue errors of a
    # well-conditioned (simple, |lambda| ~ 1) root are of that order
    err = np.abs(raw.roots - refined.roots)
    assert np.all(err <= SPECTRAL_TARGET * np.maximum(1.0, np.abs(refined.roots)))
    # and the collocation converges spectrally: each 2 more nodes gain at least a factor 3
    errs = []
    for nodes in (4, 6, 8, 10):
        r = rightmost_roots(net, k=10, nodes=nodes, newton=False, validate=False)
        errs.append(np.max(np.abs(r.roots - refined.roots)))
    assert all(b < a / 3 for a, b in zip(errs, errs[1:])), errs


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_bordered_newton_system_is_the_matrix_and_its_derivative(seed):
    # the Newton system formed in one array against M(l) and M'(l) of DelaySystem, at points on
    # both sides of the axis, for positions, observer and a leader-grounded system
    from delaycons.analysis.spectrum.refine import _Bordered
    net = generators.random_digraph(7, degree=3, rng=np.random.default_rng(seed),
                                    leader=make_leader([0.0], [1.0], [1], [0.8], [0.6], [0.3]))
    rng = np.random.default_rng(seed)
    for sys_ in (net.system("w"), net.system("b"), net.system("w", leader=True)):
        n = sys_.size
        c = rng.normal(size=n) + 1j * rng.normal(size=n)
        v = rng.normal(size=n) + 1j * rng.normal(size=n)
        bordered = _Bordered(sys_, c)
        for lam in (0.3 + 1.1j, -2.0 - 5.0j, -0.4):
            jac, rhs = bordered.system(lam, v)
            m, md = sys_.matrix(lam), sys_.derivative(lam)
            scale = np.abs(m).max()
            np.testing.assert_allclose(jac[:n, :n], m, rtol=0, atol=1e-15 * scale)
            np.testing.assert_allclose(jac[:n, n], md @ v, rtol=0, atol=1e-14 * np.abs(md).max() * np.abs(v).max())
            np.testing.assert_array_equal(jac[n, :n], c.conj())
            assert jac[n, n] == 0
            np.testing.assert_allclose(rhs, -np.concatenate([m @ v, [c.conj() @ v - 1.0]]), rtol=0,
                                       atol=1e-14 * scale * np.abs(v).max() * n)


def test_node_rule_grows_with_delay_times_modulus():
    assert nodes_for(1.0, 1.0) < nodes_for(20.0, 1.0) == nodes_for(10.0, 2.0)


# -------------------------------------------------------------------------- dense vs sparse paths
def test_sparse_shift_invert_matches_dense_eig():
    net = random_digraph(12, 14, seed=3)
    dense = rightmost_roots(net, k=10, method="dense")
    sparse = rightmost_roots(net, k=10, method="sparse")
    assert dense.method.startswith("igd-dense") and sparse.method.startswith("igd-sparse")
    assert len(dense.roots) == len(sparse.roots)
    np.testing.assert_allclose(sparse.roots, dense.roots, rtol=0, atol=1e-10)
    assert np.all(dense.residuals < 1e-13)


# ----------------------------------------------------------------------------- argument counts
@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("which", ["w", "b"])
def test_no_rhp_roots_for_spanning_tree_digraphs(seed, which):
    net = random_digraph(7 + seed, 6, seed)
    count = rhp_count(net, which=which)
    assert count.count == 0 and abs(count.winding) < 1e-6
    # the simple zero root is divided out (no indentation around p = 0)
    assert count.indentation is None and count.deflated == 1 and count.poles == 0
    res = rightmost_roots(net, which=which, k=6)
    assert res.spectral_abscissa < 0


@pytest.mark.parametrize("n", [5, 7])
def test_argument_count_matches_negative_weight_ring(n):
    # A ring with w < 0 is no consensus network (the validated Network forbids it) but a valid
    # DelaySystem: M(p) = pI + w I - w e^{-Tp} P, the ring's closed form still holds with w < 0,
    # and the Lambert-W roots with Re p > 0 are the reference count. The diagonal d_i = -w > 0
    # also puts n poles of det M / prod(p - d_i) inside the contour.
    w, T = -0.8, 0.7
    i = np.arange(n)
    net = DelaySystem.from_entries(n, np.concatenate([i, i]), np.concatenate([i, (i - 1) % n]),
                                   np.concatenate([np.full(n, -w), np.full(n, w)]),
                                   np.concatenate([np.zeros(n), np.full(n, T)]))
    ref = ring_roots(n, w, T, branches=8)
    expected = int(np.sum((ref.real > 0) & (np.abs(ref) > 1e-9)))
    assert expected > 0
    count = rhp_count(net)
    assert count.poles == n
    assert count.count == expected
    assert abs(count.winding - round(count.winding)) < 1e-6
    res = rightmost_roots(net, k=expected + 1)
    assert int(np.sum((res.roots.real > 0))) == expected
    assert res.spectral_abscissa > 0


def test_contour_through_a_root_raises():
    n, w, T = 5, 1.3, 0.7
    net = ring(n, w, T)
    ref = ring_roots(n, w, T)
    line = float(ref[1].real)          # the line Re p = Re(root) passes through that root
    with pytest.raises(ArgumentCountError):
        argument_count(net.system("w"), line, None)


# --------------------------------------------------------------------------------- zero root
def test_zero_root_simple_and_det_derivative():
    net = random_digraph(6, 5, seed=7)
    z = zero_root(net)
    assert z.present and z.simple and z.geometric_multiplicity == 1
    gamma = consensus_gamma(net, "w")
    bracket = 1.0 + np.sum(gamma[net.to] * net.w * net.delay)
    assert z.gammaT_Mprime_1 == pytest.approx(bracket, rel=1e-13)
    ev = np.linalg.eigvals(net.laplacian("w"))
    c = np.prod(ev[np.argsort(np.abs(ev))][1:]).real      # product of nonzero eigenvalues
    assert z.laplacian_product == pytest.approx(c, rel=1e-10)
    assert z.det_derivative == pytest.approx(c * bracket, rel=1e-10)
    # central difference of det M(p) at 0: error O(h^2 det'''/6), relative ~1e-8 at h = 1e-4
    h = 1e-4
    fd = (det_m(net, h) - det_m(net, -h)) / (2 * h)
    assert fd.real == pytest.approx(z.det_derivative, rel=1e-6)


def test_zero_root_not_simple_without_spanning_tree():
    # two disjoint rings: two source groups, dim null L = 2
    edges = [(1, 3, 1.0, 1.0, 0.5), (2, 1, 1.0, 1.0, 0.7), (3, 2, 1.0, 1.0, 0.3),
             (4, 5, 1.0, 1.0, 0.4), (5, 4, 2.0, 1.0, 0.9)]
    net = Network.from_edges(5, edges)
    z = zero_root(net)
    assert z.present and not z.simple and z.geometric_multiplicity == 2
    res = rightmost_roots(net, k=6)
    assert res.roots[0] == 0 and res.multiplicities[0] == 2
    assert np.sum(res.roots == 0) == 1
    assert res.spectral_abscissa < 0


def test_large_laplacian_product_reported_in_log10():
    net = random_digraph(60, 120, seed=11)
    z = zero_root(net)
    ev = np.linalg.eigvals(net.laplacian("w"))
    log10_c = np.sum(np.log10(np.abs(ev[np.argsort(np.abs(ev))][1:])))
    assert z.log10_laplacian_product == pytest.approx(log10_c, rel=1e-10)


# ------------------------------------------------------------------------------ leader grounded
def leader_network() -> Network:
    edges = [(2, 1, 1.0, 1.5, 0.5), (3, 2, 1.0, 1.5, 0.5), (4, 3, 1.0, 1.5, 0.5),
             (1, 4, 1.0, 1.5, 0.5), (5, 4, 1.0, 1.5, 0.5), (6, 5, 1.0, 1.5, 0.5),
             (4, 6, 1.0, 1.5, 0.5), (1, 6, 1.0, 1.5, 0.5)]
    lead = make_leader([0.5, 0.5], [1.5, 2.0], [1, 5], [1.0, 1.0], [1.5, 1.5], [0.5, 0.5])
    return Network.from_edges(6, edges, dof=2, leader=lead)


@pytest.mark.parametrize("which", ["w", "b"])
def test_leader_grounded_roots_in_open_lhp(which):
    net = leader_network()
    res = rightmost_roots(net, which=which, leader=True, k=8)
    assert not res.zero_root.present
    assert np.all(res.roots.real < 0) and res.spectral_abscissa == res.roots.real.max()
    count = rhp_count(net, which=which, leader=True)
    assert count.count == 0 and count.indentation is None
    cert = delay_independent_certificate(net, which=which, leader=True)
    assert cert.holds and cert.zero_excluded
    assert cert.margin_at_zero == (1.0 if which == "w" else 1.5)      # min grounding x_i0


def test_leaderless_matrix_of_leader_network_keeps_zero_root():
    assert zero_root(leader_network()).present


# ------------------------------------------------------------------------------- certificate
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_certificate_holds_and_bounds_dominance(seed):
    net = random_digraph(8, 8, seed)
    cert = delay_independent_certificate(net)
    assert cert.holds and cert.offending is None and not cert.zero_excluded
    d = net.in_degree_weights("w")
    assert cert.margin == pytest.approx(np.min(np.sqrt(d ** 2 + 1) - d), rel=1e-14)
    # the stated gap really bounds |M_ii(p)| - sum_j |M_ij(p)| at random points of Re p >= 0
    rng = np.random.default_rng(seed)
    sys_ = net.system("w", leader=False)
    for p in rng.uniform(0, 3, 20) + 1j * rng.uniform(-5, 5, 20):
        m = sys_.matrix(p)
        gap = np.abs(np.diag(m)) - (np.abs(m).sum(axis=1) - np.abs(np.diag(m)))
        assert gap.min() >= cert.gap(abs(p)) - 1e-12 > 0
    # gap(r) = r^2 / (sqrt(d^2 + r^2) + d) >= r^2 / (sqrt(d_max^2 + 1) + d_max) on r <= 1, with
    # equality at r = 1 for the d_max row (hence the rounding allowance)
    r = np.linspace(1e-3, 1.0, 50)
    assert np.all(cert.gap(r) >= cert.low_frequency_coefficient * r ** 2 * (1 - 1e-12))


def test_certificate_margin_of_heavy_links_is_positive():
    # d_i = 1e8: sqrt(d^2 + 1) - d rounds to 0 (a false FAIL of "margin > 0"); the gap is
    # 1 / (sqrt(d^2 + 1) + d) = 5e-9
    w = 1e8
    net = Network.from_edges(3, [(1, 3, w, w, 0.3), (2, 1, w, w, 0.5), (3, 2, w, w, 0.4)], dof=1)
    cert = delay_independent_certificate(net)
    assert cert.holds and cert.margin == pytest.approx(1.0 / (np.sqrt(w * w + 1.0) + w), rel=1e-14)
    assert cert.gap(np.array([[0.0, 2.0]]))[0, 1] == pytest.approx(4.0 / (np.sqrt(w * w + 4.0) + w), rel=1e-14)


def test_certificate_fails_for_negative_weight_and_names_the_entry():
    # the ring's position system with the second link's weight made negative (d_i = -sum_j w_ij)
    base = ring(5, 1.0, 0.5).system("w")
    values = np.array([1.0, -0.5, 1.0, 1.0, 1.0])
    diagonal = -np.bincount(base.rows, weights=values, minlength=5)
    sys_ = DelaySystem(diagonal=diagonal, rows=base.rows, cols=base.cols, values=values, delays=base.delays)
    cert = delay_independent_certificate(sys_)
    assert not cert.holds and "= -0.5 < 0" in cert.offending and "(2, 1)" in cert.offending
    assert np.isnan(cert.margin)


def test_partially_grounded_zero_root_derivative_matches_finite_difference():
    # the leader reaches only the first of two source groups: one ungrounded group remains,
    # so M(0) = L + G has a simple zero; det'(0) = c l^T M'(0) r / (l^T r) against a central
    # difference (O(h^2) error, h = 1e-5)
    edges = [(1, 3, 1.0, 1.0, 0.5), (2, 1, 1.0, 1.0, 0.7), (3, 2, 1.0, 1.0, 0.3),
             (4, 5, 1.0, 1.0, 0.4), (5, 4, 2.0, 1.0, 0.9)]
    lead = make_leader([0.0], [1.0], [1], [1.0], [1.0], [0.2])
    net = Network.from_edges(5, edges, dof=1, leader=lead)
    z = zero_root(net, leader=True)
    assert z.present and z.simple and z.geometric_multiplicity == 1
    sys_ = net.system("w", leader=True)
    h = 1e-5
    fd = (np.linalg.det(sys_.matrix(h)) - np.linalg.det(sys_.matrix(-h))) / (2 * h)
    assert fd.real == pytest.approx(z.det_derivative, rel=1e-8)
    res = rightmost_roots(net, leader=True, k=5)
    assert res.roots[0] == 0 and np.all(res.roots[1:].real < 0)
    assert rhp_count(net, leader=True).count == 0


# ------------------------------------------------------------------- repeated roots (paper net)
def paper_network() -> Network:
    """simulation/data/paper_leaderless.yaml / paper_leader.yaml: links 1<-2, 2<-1, 3<-1, 3<-2,
    4<-2, 5<-3, 6<-4, 6<-5, w = 1, b = 1.5, T = 0.5; leader links to agents 1 and 5."""
    pairs = [(1, 2), (2, 1), (3, 1), (3, 2), (4, 2), (5, 3), (6, 4), (6, 5)]
    lead = make_leader([0.5, 0.5], [1.5, 2.0], [1, 5], [1.0, 1.0], [1.5, 1.5], [0.5, 0.5])
    return Network.from_edges(6, [(i, j, 1.0, 1.5, 0.5) for i, j in pairs], dof=2, leader=lead)


def paper_det(p, x: float, T: float, leader: bool):
    """Closed form of det M(p): M is block triangular over the strongly connected components
    {1, 2}, {3}, ..., {6}. In-degree weights c = x (2x, 2x, x, x, 2x) for agents 1..6 (3 and 6
    hear two agents); the leader adds x to agents 1 and 5."""
    e = x * x * np.exp(-2 * T * p)
    if leader:
        return ((p + 2 * x) * (p + x) - e) * (p + 2 * x) ** 3 * (p + x)
    return ((p + x) ** 2 - e) * (p + 2 * x) ** 2 * (p + x) ** 2


def test_paper_det_closed_form_matches_matrix():
    # the reference factorisation itself, against LAPACK's determinant at random points
    rng = np.random.default_rng(5)
    net = paper_network()
    for leader in (False, True):
        for which, x in (("w", 1.0), ("b", 1.5)):
            sys_ = net.system(which, leader=leader)
            for p in rng.uniform(-3, 1, 5) + 1j * rng.uniform(-4, 4, 5):
                assert np.linalg.det(sys_.matrix(p)) == pytest.approx(paper_det(p, x, 0.5, leader),
                                                                     rel=1e-12)


@pytest.mark.parametrize("structure", [True, False])
@pytest.mark.parametrize("which, x", [("w", 1.0), ("b", 1.5)])
def test_paper_leaderless_repeated_roots(which, x, structure):
    # (p + x)^2 = x^2 e^{-2Tp} <=> p + x = +-x e^{-Tp} <=> T(p + x) e^{T(p + x)} = +-x T e^{xT},
    # so p = W_l(+-x T e^{x T}) / T - x (the n = 2 ring formula); W_0 of the + sign gives p = 0.
    # The diagonal factors give p = -x and p = -2x, each of multiplicity 2.
    T = 0.5
    net = paper_network()
    z = x * T * np.exp(x * T)
    scalar = np.array([lambertw(s * z, l) / T - x for s in (1, -1) for l in range(-6, 7)])
    assert abs(scalar[6]) < 1e-15                                   # W_0(+): the zero root
    # with structure the blocks {3}, ..., {6} give the delay-free roots exactly and the pair {1, 2}
    # has a Lambert-W closed form; without, one collocation of the whole network must resolve the
    # clusters of IGD eigenvalues at -x and -2x by contour integrals
    res = rightmost_roots(net, which=which, k=10, structure=structure)
    assert len(res.roots) in (10, 11) and len(np.unique(np.round(res.roots, 8))) == len(res.roots)
    mult = dict(zip(np.round(res.roots, 10), res.multiplicities))
    assert mult[-x] == 2 and mult[-2 * x] == 2
    poly = np.isin(np.round(res.roots, 10), (-x, -2 * x))
    # the delay-free roots are exact up to the contour integral's rounding (measured 0)
    assert np.all(np.abs(res.roots[poly] + np.array([x, 2 * x])) <= 1e-12 * x)
    assert np.all(res.refinement[poly] == ("exact" if structure else "contour"))
    assert np.all(res.methods[poly] == ("structure" if structure else "igd-dense"))
    # every other root is a Lambert-W root, simple and Newton-refined (or closed form) ...
    other = res.roots[~poly]
    assert np.all(np.min(np.abs(other[:, None] - scalar[None, :]), axis=1) <= 1e-10)
    assert np.all(res.multiplicities[~poly] == 1)
    assert np.all(res.refinement[~poly][1:] == ("exact" if structure else "newton")) and res.roots[0] == 0
    # ... none right of the last returned root is missing ...
    right = scalar[scalar.real > res.roots.real.min() + 1e-9]
    assert np.all(np.min(np.abs(right[:, None] - res.roots[None, :]), axis=1) <= 1e-10)
    # ... and the argument principle counts the sum of multiplicities right of its line
    line = res.validation.line
    assert res.validation.count == np.sum(res.multiplicities[res.roots.real > line])
    assert res.validation.count == np.sum(scalar.real > line) + 4
    assert np.all(res.residuals <= 1e-14)


def test_paper_multiple_roots_semisimple_and_defective():
    # what makes Newton's bordered system singular: M(-1) has a 2-dimensional null space
    # (agents 4 and 5 both hear a single agent: a semisimple double root), M(-2) a 1-dimensional
    # one (3 -> 5 -> 6 chains the agents with c = 2: a defective root); the grounded matrix at
    # -2 is defective too (agents 3, 5, 6 and the grounded 1: triple). Ranks by SVD.
    net = paper_network()
    def nullity(leader, p):
        s = np.linalg.svd(net.system("w", leader=leader).matrix(p), compute_uv=False)
        return int(np.sum(s <= 1e-12 * s[0]))
    assert nullity(False, -1.0) == 2 and nullity(False, -2.0) == 1 and nullity(True, -2.0) == 1


def scalar_zero_count(h, line: float, half_width: float, right: float, points: int = 40000) -> int:
    """Zeros of the analytic h in the rectangle line < Re p < right, |Im p| < half_width: the
    winding of h along its boundary, sampled finely enough that every phase step is < 0.5 rad."""
    t = np.linspace(0.0, 1.0, points, endpoint=False)
    corners = [complex(line, -half_width), complex(right, -half_width),
               complex(right, half_width), complex(line, half_width)]
    path = np.concatenate([a + (b - a) * t for a, b in zip(corners, corners[1:] + corners[:1])])
    val = h(path)
    steps = np.angle(np.roll(val, -1) / val)
    assert np.max(np.abs(steps)) < 0.5
    return int(round(np.sum(steps) / (2 * np.pi)))


@pytest.mark.parametrize("structure", [True, False])
@pytest.mark.parametrize("which, x", [("w", 1.0), ("b", 1.5)])
def test_paper_leader_grounded_repeated_roots(which, x, structure):
    # det = [(p + 2x)(p + x) - x^2 e^{-p}] (p + 2x)^3 (p + x): -2x triple (defective), -x simple
    T = 0.5
    net = paper_network()
    res = rightmost_roots(net, which=which, leader=True, k=10, structure=structure)
    assert not res.zero_root.present and np.all(res.roots.real < 0)
    mult = dict(zip(np.round(res.roots, 10), res.multiplicities))
    assert mult[-2 * x] == 3 and mult[-x] == 1
    i2 = int(np.flatnonzero(np.round(res.roots, 10) == -2 * x)[0])
    assert abs(res.roots[i2] + 2 * x) <= 1e-12 * x
    assert res.refinement[i2] == ("exact" if structure else "contour")
    # the others are roots of the scalar factor (relative to its terms' size) ...
    h = lambda p: (p + 2 * x) * (p + x) - x * x * np.exp(-2 * T * p)
    other = res.roots[~np.isin(np.round(res.roots, 10), (-x, -2 * x))]
    scale = np.abs((other + 2 * x) * (other + x)) + np.abs(x * x * np.exp(-2 * T * other))
    assert np.all(np.abs(h(other)) <= 1e-13 * scale)
    assert np.all(res.multiplicities[np.isin(res.refinement, ("newton", "exact"))][~np.isin(
        np.round(res.roots[np.isin(res.refinement, ("newton", "exact"))], 10), (-2 * x,))] == 1)
    # ... and all of them right of the validation line: an independent winding count of h on a
    # box holding every such zero (|(p + 2x)(p + x)| = x^2 e^{-2T Re p} <= x^2 e^{-2T line}, so
    # |p + 1.5x| <= sqrt(x^2 e^{-2T line} + x^2 / 4))
    line = res.validation.line
    bound = np.sqrt(x * x * np.exp(-2 * T * line) + x * x / 4) + 1.5 * x + 1.0
    assert scalar_zero_count(h, line, bound, bound) == len(other)
    assert res.validation.count == np.sum(res.multiplicities) == len(other) + 4


def test_paper_networks_counts_zero_root_and_certificate():
    net = paper_network()
    for which, x in (("w", 1.0), ("b", 1.5)):
        assert rhp_count(net, which=which).count == 0
        assert rhp_count(net, which=which, leader=True).count == 0
        z = zero_root(net, which=which)
        # gamma = (1/2, 1/2, 0, 0, 0, 0); agents 1 and 2 each hear one link of weight x, T = 0.5
        assert z.simple and z.gammaT_Mprime_1 == pytest.approx(1 + 0.5 * x, rel=1e-14)
        # d/dp of the closed form at 0: (2x + 2T x^2) (2x)^2 x^2
        assert z.det_derivative == pytest.approx((2 * x + x * x) * 4 * x ** 4, rel=1e-12)
        assert not zero_root(net, which=which, leader=True).present
        cert = delay_independent_certificate(net, which=which)
        assert cert.holds and not cert.zero_excluded
        grounded = delay_independent_certificate(net, which=which, leader=True)
        assert grounded.holds and grounded.zero_excluded and grounded.margin_at_zero == x


@pytest.mark.parametrize("structure", [True, False])
def test_close_distinct_roots_are_not_merged(structure):
    # agents 3 and 4 hear one agent each with weights 1 and 1 + 5e-4: two simple delay-free roots
    # -1 and -1.0005 (exact blocks); in one collocation of the whole network they fall within one
    # IGD cluster (CLUSTER_TOL) and the contour's power sums must separate them
    edges = [(1, 2, 1.0, 1.0, 0.5), (2, 1, 1.0, 1.0, 0.5), (3, 1, 1.0, 1.0, 0.5),
             (4, 2, 1.0005, 1.0, 0.5)]
    res = rightmost_roots(Network.from_edges(4, edges), k=6, structure=structure)
    for r in (-1.0, -1.0005):
        i = int(np.argmin(np.abs(res.roots - r)))
        assert abs(res.roots[i] - r) <= 1e-12 and res.multiplicities[i] == 1
        assert res.refinement[i] == ("exact" if structure else "newton")
    assert res.validation.count == np.sum(res.multiplicities[res.roots.real > res.validation.line])


@pytest.mark.parametrize("structure", [True, False])
def test_complex_double_roots_of_repeated_blocks(structure):
    # two identical mutual pairs {3, 4} and {5, 6}, each hearing the root pair {1, 2} the same
    # way: det M = [(p + 1)^2 - e^{-p}] [(p + 2)^2 - e^{-p}]^2 (block triangular), so the roots
    # p = 2 W_l(+-e / 2) - 2 of p + 2 = +-e^{-p/2} are double, mostly complex
    e = [(1, 2), (2, 1), (3, 4), (4, 3), (3, 1), (4, 2), (5, 6), (6, 5), (5, 1), (6, 2)]
    res = rightmost_roots(Network.from_edges(6, [(i, j, 1.0, 1.0, 0.5) for i, j in e]), k=10,
                          structure=structure)
    double = np.array([2 * lambertw(s * np.e / 2, l) - 2 for s in (1, -1) for l in range(-4, 5)])
    single = np.array([2 * lambertw(s * np.sqrt(np.e) / 2, l) - 1 for s in (1, -1)
                       for l in range(-4, 5)])
    d_double = np.min(np.abs(res.roots[:, None] - double[None, :]), axis=1)
    d_single = np.min(np.abs(res.roots[:, None] - single[None, :]), axis=1)
    is_double = d_double <= 1e-10
    assert np.all(is_double | (d_single <= 1e-10))
    assert np.sum(is_double & (res.roots.imag != 0)) >= 4
    np.testing.assert_array_equal(res.multiplicities, np.where(is_double, 2, 1))
    assert res.validation.count == np.sum(res.multiplicities[res.roots.real > res.validation.line])


def test_an_incomplete_spectrum_says_what_failed_without_placeholder_counts():
    # -1 stands for a number not known: the message must not quote it as a count of roots
    from delaycons.analysis.spectrum import SpectrumIncompleteError
    both = str(SpectrumIncompleteError(-0.5, 12, 10, "block 1"))
    assert both.startswith("12 roots lie right of Re p = -0.5") and "found 10: block 1" in both
    found = str(SpectrumIncompleteError(-0.5, -1, 7, "the cover reaches only Re p = -0.2"))
    assert "7 roots found right of Re p = -0.5" in found and "-1" not in found
    neither = str(SpectrumIncompleteError(-0.25, -1, -1, "every line tried passes through a root"))
    assert "could not be certified" in neither and "-1" not in neither


def test_phase_steps_are_wrapped_as_the_complex_exponential_would():
    # the counts' phase steps, each taken into [-pi, pi] by rounding off whole turns
    from delaycons.analysis.spectrum.contour import wrapped
    rng = np.random.default_rng(3)
    x = np.concatenate([rng.uniform(-60.0, 60.0, 10_000), rng.uniform(-np.pi, np.pi, 1000)])
    w = wrapped(x)
    assert np.all(np.abs(w) <= np.pi)
    np.testing.assert_allclose(w, np.angle(np.exp(1j * x)), rtol=0, atol=1e-13)
    inside = np.abs(x) < np.pi
    assert np.array_equal(w[inside], x[inside])            # exact where no turn comes off
    np.testing.assert_allclose(np.exp(1j * w), np.exp(1j * x), rtol=0, atol=1e-13)
