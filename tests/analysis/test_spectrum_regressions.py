"""Regression cases of the root computations, each against an independent reference: Lambert-W
closed forms, exact in-degree weights of single-agent blocks, and argument-principle counts."""
from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest
from scipy.special import lambertw

from delaycons.analysis import generators
from delaycons.analysis.network import Network, make_leader
from delaycons.analysis.spectrum import (ZeroMultiplicityError, argument_count, rhp_count, rightmost_roots,
                                         zero_root)
from delaycons.analysis.spectrum import contour
from delaycons.analysis.spectrum.refine import clusters, system_scale
from delaycons.analysis.summary import analyze_network
from delaycons.analysis.system import DelaySystem


# ------------------------------------------------- a contour far from any root is not "on a root"
def test_three_ring_analyze_end_to_end():
    # directed 3-ring, w = b = 0.5, T = 0.1 (links 1 <- 3, 2 <- 1, 3 <- 2): analyze used to stop
    # with "contour point on a root" at p = -53.75 - 241.78j, 11.9 away from the nearest root
    net = Network.from_edges(3, [(1, 3, 0.5, 0.5, 0.1), (2, 1, 0.5, 0.5, 0.1), (3, 2, 0.5, 0.5, 0.1)])
    summary = analyze_network(net)
    assert summary.all_pass
    ref = generators.ring_roots(3, 0.5, 0.1, branches=range(-30, 30))
    roots = summary.roots["w"].roots
    assert np.all(np.min(np.abs(roots[:, None] - ref[None, :]), axis=1) <= 1e-10 * np.maximum(1, np.abs(roots)))


def test_deflated_count_decides_on_root_on_the_undeflated_matrix():
    # dividing out hundreds of known roots makes |g| tiny along the whole contour (1e-10 ... 1e-60
    # in the old test of "on a root"); the decision must be taken on M(p) itself. The ring's
    # block through the collocation (method="dense"), counted right of a line with every
    # Lambert-W root there divided out: the count is still the Lambert-W count
    n, w, T = 3, 0.5, 0.1
    sys_ = generators.ring(n, w=w, delay=T).system("w")
    ref = generators.ring_roots(n, w, T, branches=range(-80, 80))
    line = -60.0
    known = ref[(ref.real > line - 40.0) & (np.abs(ref) > 1e-12)]
    count = argument_count(sys_, line, deflate=np.concatenate([known, [0j]]))
    assert count.count == int(np.sum(ref.real > line))


def test_known_factors_are_the_sums_of_the_ratios_logarithms():
    # the products of FACTOR_CHUNK ratios (p - r) / (p - f) against one logarithm and one
    # arctangent per ratio, on 0..21 roots (chunks cut short too), and points where a product
    # leaves the normal range: a point 1e-180 from a double root at 0 (the product underflows)
    # beside two roots at 1e200 (it overflows), and a point on a root (log 0)
    rng = np.random.default_rng(3)
    far = -40.0
    p = rng.uniform(-1.0, 1.0, 50) + 1j * rng.uniform(0.0, 30.0, 50)
    for k in (0, 1, 7, 8, 9, 21):
        roots = rng.uniform(-3.0, 0.5, k) + 1j * rng.uniform(-30.0, 30.0, k)
        ratios = (p[:, None] - roots[None, :]) / (p[:, None] - far)
        modulus, phase = contour.known_factors(p, roots, far)
        assert np.allclose(modulus, np.sum(np.log(np.abs(ratios)), axis=1), rtol=0.0, atol=1e-12)
        assert np.allclose(contour.wrapped(phase - np.sum(np.angle(ratios), axis=1)), 0.0, rtol=0.0, atol=1e-12)
    tiny = np.array([1e-180 + 1e-180j, 0.5 + 2j])
    roots = np.array([0j, 0j, 1e200 + 1j, 1e200 - 1j, 0.5 + 2j, 0.25 + 1j])
    modulus, phase = contour.known_factors(tiny, roots, far)
    ratios = (tiny[0] - roots) / (tiny[0] - far)
    assert np.isfinite(modulus[0])
    assert abs(modulus[0] - np.sum(np.log(np.abs(ratios)))) <= 1e-12 * abs(modulus[0])
    assert abs(contour.wrapped(phase[0] - np.sum(np.angle(ratios)))) <= 1e-12
    assert modulus[1] == -np.inf                     # on the root 0.5 + 2i


@pytest.mark.parametrize("line", [-0.05, -0.1, -0.2])
def test_a_count_asked_about_probes_the_bottom_of_its_box_first(monkeypatch, line):
    # a 4-ring on delays of 10 s, against its Lambert-W roots: with ``most`` the bottom
    # sixteenth of the box is counted first (every box probed here), and the count is the same;
    # asked about fewer roots than that bottom holds, the count stops there with a lower bound
    monkeypatch.setattr(contour, "PROBE_MIN_SAMPLES", 0)
    n, w, T = 4, 2.0, 10.0
    sys_ = generators.ring(n, w=w, delay=T).system("w")
    ref = generators.ring_roots(n, w, T, branches=range(-200, 200))
    true = int(np.sum(ref.real > line))
    zero = np.zeros(1, dtype=complex)
    whole = argument_count(sys_, line, deflate=zero)
    probed = argument_count(sys_, line, deflate=zero, most=true)
    assert whole.count == probed.count == true
    assert probed.points > whole.points          # the cut across the box was traced
    with pytest.raises(contour.CountAbove) as caught:
        argument_count(sys_, line, deflate=zero, most=2)
    right, height, _ = contour._box(sys_, line)
    bottom = ref[(ref.real > line) & (np.abs(ref.imag) < contour.PROBE_FRACTION * height)]
    assert caught.value.lower == bottom.size > 2


def test_a_sample_next_to_a_deflated_root_is_judged_on_root_by_the_matrix():
    # a ring's Lambert-W root divided out, and samples at 1e-14 (on it, to rounding) and 1e-9 of
    # the scale from it: the first is a root of M, the second is not (g is smooth across it)
    n, w, T = 3, 0.5, 0.1
    sys_ = generators.ring(n, w=w, delay=T).system("w")
    ref = generators.ring_roots(n, w, T, branches=range(-3, 4))
    root = ref[np.argmax(ref.imag)]
    known = np.array([root, root.conjugate()])
    evaluate = contour.log_g(sys_, known, -100.0)
    scale = system_scale(sys_)
    u = np.array([1j])
    with pytest.raises(contour.OnRootError):
        evaluate(np.array([root + 1e-14 * scale]), u)
    lg, rate = evaluate(np.array([root + 1e-9 * scale]), u)
    assert np.isfinite(lg[0]) and rate[0] * scale < 1e3


@pytest.mark.parametrize("n, T, w", list(itertools.product([2, 3, 4, 5, 6], [0.05, 0.1, 0.5, 1.0], [0.5, 1.0])))
def test_ring_sweep_counts_and_roots(n, T, w):
    # the sweep in which 15 of 192 ring computations failed (n 2-6, T 0.05-1, k 5-20), through
    # the closed form and through one collocation of the whole ring
    ref = generators.ring_roots(n, w, T, branches=range(-40, 40))
    for structure in (True, False):
        res = rightmost_roots(generators.ring(n, w=w, b=w, delay=T), k=20, structure=structure)
        dist = np.min(np.abs(res.roots[:, None] - ref[None, :]), axis=1)
        assert np.all(dist <= 1e-10 * np.maximum(1.0, np.abs(res.roots)))
        assert res.validation.count == int(np.sum(ref.real > res.validation.line))
    assert rhp_count(generators.ring(n, w=w, b=w, delay=T)).count == 0


# ------------------------------------------------------------ repeated and defective roots
def leader_chain(n: int, weights) -> Network:
    """A leader feeding agent 1 of the chain 1 -> 2 -> ... -> n; agent i hears one link of
    weight weights[i - 1] (the leader's for agent 1), T = 1."""
    lead = make_leader([0.0], [1.0], [1], [weights[0]], [weights[0]], [1.0])
    edges = [(i + 1, i, weights[i], weights[i], 1.0) for i in range(1, n)]
    return Network.from_edges(n, edges, dof=1, leader=lead)


def test_leader_chain_has_one_defective_root():
    # det M = (p + 1)^8: every agent is a block of its own with in-degree weight 1 (exact)
    net = leader_chain(8, [1.0] * 8)
    for which in ("w", "b"):
        res = rightmost_roots(net, which=which, leader=True, k=4)
        assert res.roots.tolist() == [-1.0] and res.multiplicities.tolist() == [8]
        assert res.spectral_abscissa == -1.0 and res.residuals.tolist() == [0.0]
        assert res.validation.count == 8
        assert rhp_count(net, which=which, leader=True).count == 0


@pytest.mark.parametrize("n", [10, 20])
def test_leader_chain_with_distinct_weights(n):
    # distinct in-degree weights 1.2, 1.23, 1.26, ...: the roots are exactly -c_i; the old code
    # raised at 20 agents and dropped -1.29 of the 10-agent chain's observer asked for 4 roots
    weights = 1.2 + 0.03 * np.arange(n)
    res = rightmost_roots(leader_chain(n, weights), which="b", leader=True, k=4)
    np.testing.assert_array_equal(res.roots, -weights[:4])
    assert np.all(res.multiplicities == 1) and np.all(res.methods == "structure")
    assert res.validation.count == 4 and np.all(res.residuals == 0)
    # (one collocation of the whole chain is no reference: M(p) is so far from normal there that
    # its IGD eigenvalues split by ~ eps^(1/n) and Newton stalls at points where M is singular to
    # working precision though det M = prod (p + c_i) is not; the structure makes them exact)


# ---------------------------------------------------------- a slow root next to the zero root
def slow_pair() -> Network:
    """A 2-cycle with w = 1e-3, T = 50 and a follower hearing agent 1 with w = 5000."""
    return Network.from_edges(3, [(1, 2, 1e-3, 1e-3, 50.0), (2, 1, 1e-3, 1e-3, 50.0), (3, 1, 5000.0, 5000.0, 50.0)])


def pair_roots(w: float, T: float) -> np.ndarray:
    """(p + w)^2 = w^2 e^{-2Tp}: p + w = +-w e^{-Tp}, p = W_l(+-w T e^{wT}) / T - w (Lambert W)."""
    z = w * T * np.exp(w * T)
    out = np.array([lambertw(s * z, l) / T - w for s in (1, -1) for l in range(-8, 8)])
    return out[np.lexsort((-out.imag, -out.real))]


@pytest.mark.parametrize("structure, method", [(True, None), (True, "dense"), (False, None)])
def test_slow_root_is_not_merged_into_the_zero_root(structure, method):
    # Lambert W: 0 (simple), -0.002111, -0.0897, ...; the old cluster rule took every eigenvalue
    # within 1e-6 max(1, in-degree) = 5e-3 of 0 as the zero root (reported double) and the
    # spectral abscissa came out 42x too fast
    ref = pair_roots(1e-3, 50.0)
    assert ref[0] == 0 and abs(ref[1] + 0.002111) < 1e-6
    res = rightmost_roots(slow_pair(), k=4, structure=structure, method=method)
    assert res.roots[0] == 0 and res.multiplicities[0] == 1 == zero_root(slow_pair()).multiplicity
    assert abs(res.roots[1] - ref[1]) <= 1e-12 and res.multiplicities[1] == 1
    assert res.spectral_abscissa == pytest.approx(ref[1].real, rel=1e-10)
    assert np.all(res.residuals <= 1e-10)


def test_zero_cluster_takes_exactly_the_structural_order():
    # IGD eigenvalues 1e-9 (the zero root, rounded) and 2e-3 (a true slow root): with order 1 the
    # second is an ordinary root however small; both near 0 with no clear gap are flagged
    lam = np.array([1e-9, -2e-3, -0.5 + 1j, -0.5 - 1j])
    vec = np.ones((2, lam.size), dtype=complex)
    cls = clusters(lam, vec, 1, scale=1.0)
    zero = [c for c in cls if c.zero]
    assert len(zero) == 1 and zero[0].members.size == 1 and zero[0].separated
    assert any(abs(c.centre + 2e-3) < 1e-15 for c in cls if not c.zero)
    ambiguous = clusters(np.array([-1e-3, -2e-3, -1.0]), vec[:, :3], 1, scale=1.0)
    assert not [c for c in ambiguous if c.zero][0].separated


def test_located_real_root_beside_the_deflated_zero_root():
    # agents 1 <- 2 (w = 1, T = 0.04 s) and 2 <- 1 (w = 2, T = 0.06 s): det M(p) = (p + 1)(p + 2) -
    # 2 e^{-0.1 p}, real roots 0 (simple) and one near -3.236 (brentq on the closed form), every
    # other root left of -5. Right of -3.5 the count (zero divided out) is one real root, in a box
    # around both it and 0: det M(x) changes sign at both, so the bisection found no sign change,
    # Newton from the box's centre went to 0, and the zero root came back twice with -3.236 lost
    from scipy.optimize import brentq
    from delaycons.analysis.spectrum.locate import locate_roots
    ref = brentq(lambda p: (p + 1) * (p + 2) - 2 * np.exp(-0.1 * p), -4.0, -3.0, xtol=1e-15)
    net = Network.from_edges(2, [(1, 2, 1.0, 1.0, 0.04), (2, 1, 2.0, 2.0, 0.06)])
    for line in (-3.5, -4.0, -5.0):
        roots, mults, how, total, _ = locate_roots(net.system("w"), line, 1)
        assert total == 2 and how.tolist() == ["zero", "newton"] and mults.tolist() == [1, 1]
        assert roots[0] == 0 and abs(roots[1] - ref) <= 1e-12 * abs(ref)


def test_declared_zero_order_that_the_roots_contradict_is_flagged():
    # x' = -x + x(t - 1): p + 1 - e^{-p} has a simple zero (derivative 2 at 0); declaring a
    # double zero must raise, not report one
    dde = DelaySystem.from_matrices([[-1.0]], [(1.0, [[1.0]])], zero_multiplicity=2)
    with pytest.raises(ZeroMultiplicityError):
        rightmost_roots(dde, k=3)
    # the same through the collocation: two coupled copies declared with a triple zero
    pair = DelaySystem.from_entries(2, [0, 1, 0, 1], [1, 0, 0, 1], [0.5, 0.5, 0.5, 0.5], [1.0, 1.0, 1.0, 1.0],
                                    zero_multiplicity=3)
    pair = DelaySystem(diagonal=[-1.0, -1.0], rows=pair.rows, cols=pair.cols, values=pair.values,
                       delays=pair.delays, zero_multiplicity=3)
    with pytest.raises(ZeroMultiplicityError):
        rightmost_roots(pair, k=3, method="dense")


def test_same_input_same_roots():
    # every iterative method is seeded: two runs give the same bytes (shift-invert path forced)
    net = generators.random_digraph(40, degree=3, rng=np.random.default_rng(5))
    a = rightmost_roots(net, k=10, method="sparse")
    b = rightmost_roots(net, k=10, method="sparse")
    assert a.roots.tobytes() == b.roots.tobytes() and a.residuals.tobytes() == b.residuals.tobytes()


# ------------------------------------------------ the validation line and the located path's cost
def ring_characteristic(weights, delay_sum, diagonal=None):
    """det M(p) of a directed ring with link weights w_i (one in-link each) and in-degrees d_i
    (default w_i; a leader's link adds to its agent's): prod (p + d_i) - prod w_i e^{-p T}, T the
    sum of the delays round the cycle; and the size of its two terms."""
    w = np.asarray(weights, dtype=float)
    d = w if diagonal is None else np.asarray(diagonal, dtype=float)

    def f(p):
        p = np.asarray(p, dtype=complex)[..., None]
        a = np.prod(p + d, axis=-1)
        b = np.prod(w) * np.exp(-p[..., 0] * delay_sum)
        return a - b, np.abs(a) + np.abs(b)
    return f


def scalar_count(f, line, right, height, points=400_000):
    """Zeros of the analytic f inside (line, right) x (-height, height), by the phase of f sampled
    densely along the boundary (an independent argument-principle count)."""
    s = np.linspace(0.0, 1.0, points)
    corners = [complex(right, -height), complex(right, height), complex(line, height), complex(line, -height)]
    total = 0.0
    for a, b in zip(corners, corners[1:] + corners[:1]):
        val, _ = f(a + (b - a) * s)
        steps = np.angle(val[1:] / val[:-1])
        assert np.max(np.abs(steps)) < 0.3              # the sampling resolves the phase
        total += float(np.sum(steps))
    return int(round(total / (2 * np.pi)))


def test_validation_line_stays_near_the_last_root_when_the_next_is_far(monkeypatch):
    # a 7-ring of strong and weak links on short delays: the 10th root is at -305 and the next
    # candidate near -800, and a line midway between them asked for a box of proven bounds of
    # height 2e6 (200,000 samples, most of the run); any line in the gap is as good a boundary
    from delaycons.analysis.spectrum import locate
    heights = []
    real_box = contour._box

    def box(system, line):
        out = real_box(system, line)
        heights.append(out[1])
        return out
    monkeypatch.setattr(contour, "_box", box)
    monkeypatch.setattr(locate, "_box", box)
    w = [0.3229, 14.93, 1.297, 21.97, 1.815, 0.5706, 11.42]
    tau = [0.003511, 0.06997, 0.01056, 0.00324, 0.004593, 0.0101, 0.006752]
    n = len(w)
    net = Network.from_edges(n, [(i + 1, (i + 1) % n + 1, w[i], w[i], tau[i]) for i in range(n)])
    res = rightmost_roots(net, which="w", k=10)
    f = ring_characteristic(w, sum(tau))
    val, size = f(res.roots)
    assert np.all(np.abs(val) <= 1e-10 * size)
    line = res.validation.line
    assert min(res.roots.real) - 0.5 / max(tau) - 1e-9 <= line < min(res.roots.real)
    # every root of the scalar characteristic function right of the line was returned: roots
    # right of the line have |p| <= max w + (prod w e^{-line T})^(1/n)
    radius = max(w) + (np.prod(w) * np.exp(-line * sum(tau))) ** (1.0 / n) + 1.0
    assert scalar_count(f, line, radius, radius) == res.validation.count == int(np.sum(res.multiplicities))
    # no count on the way was asked of a box far beyond the roots' reach
    assert heights and max(heights) < 1e4


def test_counts_of_cut_boxes_share_samples_and_agree_with_fresh_traces():
    # the location's counter keeps the samples of every side it traced: boxes cut from one
    # another must count as fresh, independent traces of their own boundaries do, at fewer det M
    # evaluations (a side along the line, next to the roots, is sampled once)
    from delaycons.analysis.spectrum import locate
    rng = np.random.default_rng(5)
    n = 4
    edges = [(i + 1, (i + 1) % n + 1, 1.0, 1.0, 1.0) for i in range(n)]
    edges += [(1, 3, 0.7, 0.7, 4.0), (3, 2, 1.3, 1.3, 9.0)]
    sys_ = Network.from_edges(n, edges).system("w")
    line = -0.35                                 # ten pairs right of it, up to Im 6.0
    counter = locate._Counter(sys_, line, 1, 400_000)

    def fresh(x1, x2, y1, y2):
        verts = [complex(x2, y1), complex(x2, y2), complex(x1, y2), complex(x1, y1), complex(x2, y1)]
        phase, points, _, _ = contour.trace(counter.evaluate, verts, counter.deflate, sys_,
                                            contour.MAX_PHASE_STEP, 400_000)
        return round(phase / (2 * np.pi)), points

    bottom = 0.1                                  # off the real axis (the zero root)
    whole, _ = fresh(line, counter.right, bottom, counter.height)
    assert whole == 10
    assert counter.count(line, counter.right, bottom, counter.height, False) == whole
    xs = np.sort(np.concatenate([[line, counter.right], rng.uniform(line, 0.0, 2)]))
    ys = np.sort(np.concatenate([[bottom, counter.height], rng.uniform(bottom, 7.0, 4)]))
    cells, fresh_points, before = 0, 0, counter.points
    for (x1, x2), (y1, y2) in itertools.product(zip(xs, xs[1:]), zip(ys, ys[1:])):
        shared = counter.count(x1, x2, y1, y2, False)
        alone, points = fresh(x1, x2, y1, y2)
        assert shared == alone
        cells += shared
        fresh_points += points
    assert cells == whole
    assert counter.points - before < 0.5 * fresh_points


def test_a_traced_side_kept_in_blocks_reads_as_one_sorted_array(monkeypatch):
    # a location merges a few samples at a time into sides of ~1e5 samples, which are kept in
    # blocks; the side must still read as one sorted array whose phase is summed step by step,
    # through inserts inside a block, at the joint between two and past a block's split
    from delaycons.analysis.spectrum import locate
    monkeypatch.setattr(locate, "PIECE_BLOCK", 8)
    rng = np.random.default_rng(11)

    def log_g(s):                               # the phase winds 60 rad, kept as principal values
        return np.log1p(s) + 1j * contour.wrapped(60.0 * s + np.sin(9.0 * s))

    t = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0.0, 1.0, 150)]))
    piece = locate._Piece(("v", -0.5), 0.0, 2.0)
    piece.set(t, log_g(t), t ** 2)
    flat = t.copy()
    for new in ([], rng.uniform(0.0, 1.0, 3), [0.5 * (t[7] + t[8])],
                np.concatenate([0.41 + 1e-3 * rng.uniform(0.0, 1.0, 40), rng.uniform(0.6, 1.0, 5)])):
        new = np.sort(np.setdiff1d(np.asarray(new, dtype=float), flat))
        if new.size:
            piece.insert(new, log_g(new), new ** 2)
            flat = np.sort(np.concatenate([flat, new]))
        phase = np.concatenate([[0.0], np.cumsum(contour.wrapped(np.diff(log_g(flat).imag)))])
        assert piece.size == flat.size
        assert piece.total == pytest.approx(phase[-1], abs=1e-12)
        assert phase[-1] == pytest.approx(60.0 + np.sin(9.0), abs=1e-12)
        assert np.allclose([piece.inner(0.0, x)[2] for x in flat], phase, rtol=0, atol=1e-12)
        s, lg, rate = piece.samples()
        assert np.array_equal(s, flat) and np.allclose(lg, log_g(flat)) and np.array_equal(rate, flat ** 2)
        i0, i1 = sorted(rng.integers(0, flat.size, 2))
        assert np.array_equal(piece.samples(i0, i1)[0], flat[i0:i1])
        for q in np.concatenate([rng.uniform(0.0, 1.0, 20), flat[::9], [0.0, 1.0]]):
            for side in ("left", "right"):
                assert piece.search(q, side) == np.searchsorted(flat, q, side)
        for s0, s1 in [sorted(rng.uniform(0.0, 1.0, 2)), (flat[3], flat[40]), (flat[3], flat[3]),
                       (0.5 * (flat[3] + flat[4]), 0.6 * flat[3] + 0.4 * flat[4])]:
            k0, k1 = np.searchsorted(flat, s0, "left"), np.searchsorted(flat, s1, "right") - 1
            inner = piece.inner(s0, s1)
            assert (inner is None) == (k0 > k1)
            if inner is not None:
                assert inner[:2] == (flat[k0], flat[k1]) and inner[2] == pytest.approx(phase[k1] - phase[k0], abs=1e-12)
        lg, rate = piece.values(np.array([flat[5], 0.5 * (flat[5] + flat[6])]))
        assert lg[0] == log_g(flat[5]) and rate[0] == flat[5] ** 2 and np.isnan(rate[1])
    assert len(piece._blocks) > flat.size // 16            # the crowded block was split


def test_located_roots_on_long_delays_are_complete_by_an_independent_count():
    # a 4-agent complete digraph with delays 0.9-90 s and weights 0.2-25: the collocation cannot
    # resolve roots spaced ~2 pi / 80 apart next to the axis, so the roots are located by counts.
    # The first line tried held 48 roots; the location is asked for few more than the 10 wanted
    rng = np.random.default_rng(6)
    n = int(rng.integers(3, 6))
    edges = [(i + 1, j + 1, float(rng.uniform(0.2, 25)), float(rng.uniform(0.2, 25)),
              float(np.exp(rng.uniform(np.log(0.9), np.log(90))))) for i in range(n) for j in range(n) if i != j]
    net = Network.from_edges(n, edges)
    res = rightmost_roots(net, which="w", k=10)
    assert "argument-principle" in res.method
    assert np.all(res.residuals <= 1e-10)
    located = [p for p in res.validation.parts if p.method == "argument-principle"]
    assert located and located[0].detail.count < 30
    # independent count of det M right of the line on a Gershgorin box: a root p with Re p >
    # line has |p + d_i| <= sum_j w_ij e^{-line tau_ij} for some row i
    line = res.validation.line
    to, frm = np.array([e[0] for e in edges]) - 1, np.array([e[1] for e in edges]) - 1
    w, tau = np.array([e[2] for e in edges]), np.array([e[4] for e in edges])
    d = np.bincount(to, weights=w, minlength=n)
    rho = float(np.max(d + np.bincount(to, weights=w * np.exp(-line * tau), minlength=n))) + 1.0

    def det(p):
        m = np.zeros(p.shape + (n, n), dtype=complex)
        m[..., np.arange(n), np.arange(n)] = p[..., None] + d
        m[..., to, frm] -= w * np.exp(-p[..., None] * tau)
        return np.linalg.det(m)

    corners = [complex(rho, -rho), complex(rho, rho), complex(line, rho), complex(line, -rho)]
    total = 0.0
    for a, b in zip(corners, corners[1:] + corners[:1]):
        # 4 samples per period of the longest delay, then halve every step that turns by > 0.2
        s = np.linspace(0.0, 1.0, int(4 * abs(b - a) * tau.max() / (2 * np.pi)) + 1001)
        val = det(a + (b - a) * s)
        for _ in range(40):
            steps = np.angle(val[1:] / val[:-1])
            wide = np.flatnonzero(np.abs(steps) > 0.2)
            if wide.size == 0:
                break
            mid = 0.5 * (s[wide] + s[wide + 1])
            s, val = np.insert(s, wide + 1, mid), np.insert(val, wide + 1, det(a + (b - a) * mid))
        assert np.max(np.abs(steps)) <= 0.2
        total += float(np.sum(steps))
    assert round(total / (2 * np.pi)) == res.validation.count == int(np.sum(res.multiplicities))


def test_contour_estimate_of_a_box_is_the_sum_of_its_roots():
    # the first moment (1 / 2 pi i) integral of p d(log g) over a box is the sum of the roots
    # inside: for a box of one root it starts Newton next to the root (from the box's centre
    # Newton took up to 30 steps on long delays, half the time without converging)
    from delaycons.analysis.spectrum import locate
    n = 4
    edges = [(i + 1, (i + 1) % n + 1, 1.0, 1.0, 1.0) for i in range(n)]
    edges += [(1, 3, 0.7, 0.7, 4.0), (3, 2, 1.3, 1.3, 9.0)]
    net = Network.from_edges(n, edges)
    sys_ = net.system("w")
    roots = rightmost_roots(net, which="w", k=21).roots
    upper = roots[roots.imag > 0.1]
    upper = upper[np.argsort(upper.imag)]
    gap = np.min(np.abs(np.diff(upper)))
    counter = locate._Counter(sys_, -0.4, 1, 400_000)
    rng = np.random.default_rng(3)
    for r in upper:
        a, b, c, d = rng.uniform(0.1, 0.45, 4) * gap
        box = (r.real - a, r.real + b, r.imag - c, r.imag + d)
        assert counter.count(*box, False) == 1
        assert abs(counter.root_estimate(*box) - r) <= 1e-3 * max(a + b, c + d)
    # two roots: the sum
    lo, hi = upper[2], upper[3]
    box = (min(lo.real, hi.real) - 0.2 * gap, max(lo.real, hi.real) + 0.2 * gap, lo.imag - 0.2 * gap,
           hi.imag + 0.2 * gap)
    assert counter.count(*box, False) == 2
    assert abs(counter.root_estimate(*box) - (lo + hi)) <= 1e-3 * abs(hi - lo)


def _count_lines(monkeypatch) -> list:
    """The lines of the root search's counts (roots.count_right_of), in order, as they are made."""
    from delaycons.analysis.spectrum import roots as roots_module
    lines = []
    real_count = roots_module.count_right_of

    def count(*args, **kwargs):
        lines.append(args[1])
        return real_count(*args, **kwargs)
    monkeypatch.setattr(roots_module, "count_right_of", count)
    return lines


def test_far_left_roots_of_a_weak_ring_and_the_cycle_bound_on_their_height(monkeypatch):
    # a leader-grounded 8-ring of weak links (w 0.02-1) on delays of 3 ms-0.2 s: 8 roots lie
    # right of -151 and the next ones near -224. Far left one link's e^{-tau line} is ~1e18, so
    # the Gershgorin height is ~1e18 while the roots' is the cycle's geometric mean, ~230: the
    # proven height stopped at 2e6 (halving from 1e18 for 40 steps; the Neumann series z = 1 + Bz
    # overflows there), the box could not be sampled past -211, and analyze took 380 s
    from delaycons.analysis.spectrum import roots as roots_module
    from delaycons.analysis.spectrum.structure import vertical_bound
    counts = _count_lines(monkeypatch)
    w = [0.02099, 0.02691, 0.167, 0.03222, 0.9898, 0.1365, 0.02281, 0.1361]
    tau = [0.01634, 0.02155, 0.003219, 0.004412, 0.003554, 0.003097, 0.02518, 0.2073]
    n, w_leader = len(w), 0.4264
    leader = make_leader([0.0], [1.0], [1], [w_leader], [1.0], [0.01903])
    net = Network.from_edges(n, [(i + 1, (i + 1) % n + 1, w[i], w[i], tau[i]) for i in range(n)], leader=leader)
    system = net.system("w", leader=True)
    # the height: rho(R) / y = 1 with R the cycle of |w_i| e^{-tau_i line}, rho(R) = its geometric mean
    for line in (-150.0, -212.0, -250.0):
        cycle = float(np.prod(np.array(w) * np.exp(-line * np.array(tau))) ** (1.0 / n))
        assert cycle <= vertical_bound(system, line) <= 1.011 * cycle
    res = rightmost_roots(net, which="w", leader=True, k=10)
    assert len(counts) <= 2 * (roots_module.SEARCH_COUNTS + 1)
    assert len(res.roots) >= 10 and min(res.roots.real) < -200
    d = np.array(w)
    d[0] += w_leader
    f = ring_characteristic(w, sum(tau), diagonal=d)
    # each root against Newton's method on the scalar characteristic function from it
    for r in res.roots:
        z = complex(r)
        for _ in range(20):
            a = np.prod(z + d)
            b = np.prod(w) * np.exp(-z * sum(tau))
            z -= (a - b) / (a * np.sum(1.0 / (z + d)) + sum(tau) * b)
        assert abs(z - r) <= 1e-9 * max(1.0, abs(r))
    line = res.validation.line
    radius = max(d) + (np.prod(w) * np.exp(-line * sum(tau))) ** (1.0 / n) + 1.0
    assert scalar_count(f, line, radius, radius) == res.validation.count == int(np.sum(res.multiplicities))


def _search_block():
    """A general block of a 4-agent ring with no candidates, for a line search whose counts a test
    replaces (``roots.count_right_of``)."""
    from delaycons.analysis.spectrum import roots as roots_module
    system = generators.ring(4, w=1.0, delay=0.5).system("w")
    block = roots_module._General(system.spectral_components[0], dict(nodes=None, newton=True, tol=1e-12,
                                                                       method=None, shifts=None), 0)
    block.rows, block.extra = [], []
    return block


def test_search_for_a_line_gives_up_at_a_bounded_cost_where_no_box_can_be_sampled(monkeypatch):
    # the search for a line with between `need` and cap / 2 roots right of it, when every box
    # deep enough is too large to sample and every line right of them has too few roots: it
    # used to close in on the largest box the budget allows, 60 counts of seconds each, again
    # and again; it must stop after SEARCH_COUNTS counts and say that no line was found
    from delaycons.analysis.spectrum import roots as roots_module
    from delaycons.analysis.spectrum.contour import BoxTooLarge
    block = _search_block()
    seen = []

    def count(sub, x, zero, **kwargs):
        seen.append(x)
        if x < -10.0:
            raise BoxTooLarge("too far left")
        return 5
    monkeypatch.setattr(roots_module, "count_right_of", count)
    found, line, crowded, edge = block._bisect_line(-40.0, 1.0, 11, 44, 1)
    assert not found and not crowded
    assert edge is None                  # boxes too large, not roots too crowded: no cloud
    assert len(seen) <= roots_module.SEARCH_COUNTS


@pytest.mark.parametrize("cliff", [-0.00543, -2.5])
def test_search_for_a_line_stops_at_the_edge_of_a_cloud_of_roots_too_crowded_to_count(monkeypatch, cliff):
    # strong links on long delays: right of a line 3 roots, and within 4e-6 left of it a cloud
    # of roots of nearly one real part, next to which no count can be sampled within its budget
    # (PhaseUnresolved). The search closed in on the gap for 16 counts of 0.45 s each, then
    # again with a larger cap and again on each retry: a minute, then a failure. It must
    # halve the gap and stop once it is EDGE_WIDTH wide, with the line right of it as the edge.
    from delaycons.analysis.spectrum import roots as roots_module
    from delaycons.analysis.spectrum.contour import PhaseUnresolved
    block = _search_block()
    seen = []

    def count(sub, x, zero, **kwargs):
        seen.append(x)
        if x < cliff:
            raise PhaseUnresolved("phase not resolved")
        return 3
    monkeypatch.setattr(roots_module, "count_right_of", count)
    found, line, crowded, edge = block._bisect_line(2.0 * cliff, 0.0, 10, 40, 1)
    assert not found and edge is not None
    right, crowded_line = edge
    assert crowded_line < cliff <= right <= crowded_line + roots_module.EDGE_WIDTH * max(abs(right), 1.0 / block.sub.tau_max)
    assert len(seen) <= 14                        # halving a gap of |cliff| to 1e-3 of it


@pytest.mark.parametrize("power", [2.0, 3.0])
@pytest.mark.parametrize("edge", [-0.0039, -0.02])
def test_search_for_a_line_approaches_a_cloud_of_roots_from_the_side_with_too_many(monkeypatch, power, edge):
    # the rightmost roots of strong links on long delays end in a cloud: right of its edge a line
    # has a handful of roots right of it, left of it their count rises steeply. A count at or
    # below the window traces the whole box (the costly ones); one above it stops early, with an
    # estimate scaled up from the part counted (here 3x too high). The search interpolated
    # log(count + 1) between the two ends and so landed right of the edge, on the flat side, 3-5
    # times on a 5- or 6-agent complete digraph; it must close in from the side with too many.
    # (The extrapolation of sqrt(count) falls short of the aim where the count rises at least
    # quadratically away from the edge, as here; where it rises more slowly it can overshoot.)
    from delaycons.analysis.spectrum import roots as roots_module
    from delaycons.analysis.spectrum.locate import TooManyRoots
    block = _search_block()
    width = 0.1 * abs(edge)                 # 40 roots right of edge - width, ~10,000 at the start
    start = edge - 8.0 * width

    def roots_right_of(x):
        return 1 + (int(39.0 * ((edge - x) / width) ** power) if x < edge else 0)

    seen = []

    def count(sub, x, zero, keep=None, limit=None, extend=None):
        c = roots_right_of(x)
        seen.append((x, c))
        if limit is not None and c > limit:
            if extend is not None and 3.0 * c <= extend[1]:
                if c <= extend[0]:
                    return c                  # finished to the extended limit
                limit = extend[0]
            raise TooManyRoots(x, limit + 1, 3.0 * c, complete=False)
        return c
    monkeypatch.setattr(roots_module, "count_right_of", count)
    need, cap = 10, 40
    found, line, crowded, _ = block._bisect_line(start, 0.0, need, cap, 1, 3.0 * roots_right_of(start))
    assert found and crowded
    assert need <= roots_right_of(line) <= cap
    below = [x for x, c in seen if c < need]
    assert len(below) <= 1, seen
    assert len(seen) <= 8


@pytest.mark.parametrize("n, seed", [(5, 4), (6, 2)])
def test_the_search_on_strong_complete_digraphs_takes_at_most_one_count_below_its_window(monkeypatch, n, seed):
    # the whole-box counts that find too few roots cost 2-8x those that stop early above the
    # window; the log-linear search took 3-5 of them on each of these blocks (5 agents: 1.5 s)
    from delaycons.analysis.spectrum import roots as roots_module
    from delaycons.analysis.spectrum.locate import TooManyRoots
    real_count = roots_module.count_right_of
    found = []

    def count(*args, **kwargs):
        try:
            c = real_count(*args, **kwargs)
        except TooManyRoots:
            found.append(None)
            raise
        found.append(c)
        return c
    monkeypatch.setattr(roots_module, "count_right_of", count)
    net = _strong_complete(n, seed)
    for which in ("w", "b"):
        found.clear()
        res = rightmost_roots(net.system(which), k=10)
        assert res.validation.methods == ("argument-principle",) and np.all(res.residuals <= 1e-10)
        assert len(found) >= 2                            # the search ran
        assert sum(1 for c in found if c is not None and c < 10) <= 1, found


@pytest.mark.parametrize("n, seed", [(3, 8), (5, 4)])
def test_the_search_on_strong_complete_digraphs_traces_one_whole_box(monkeypatch, n, seed):
    # a count that stops just past the window's top is finished when its estimate is near (its
    # line then holds up to cap roots, most often fewer than the estimate says): here the search
    # then traces the whole box of one line, the one it ends on, where it traced 2-3 before
    from delaycons.analysis.spectrum import locate
    real_box = locate._Counter.count_box
    whole = set()

    def count_box(self, limit=None, ladder=False):
        total, reached = real_box(self, limit, ladder)
        if reached == 1.0:
            whole.add(self.line)
        return total, reached
    monkeypatch.setattr(locate._Counter, "count_box", count_box)
    net = _strong_complete(n, seed)
    for which in ("w", "b"):
        whole.clear()
        res = rightmost_roots(net.system(which), k=10)
        assert res.validation.methods == ("argument-principle",) and np.all(res.residuals <= 1e-10)
        assert len(whole) == 1, (which, whole)


def test_grounded_system_counts_a_zero_root_in_its_abscissa():
    # agent 3 hears nobody and the leader does not reach it: det M(p) has the factor p (its row of
    # M(p) is p alone), a root at 0 that is no consensus mode once a leader grounds the system. It
    # was left out of the abscissa as the leaderless consensus root is, so the open-LHP claim
    # passed and the predicted decay rate was 1 / s while agent 3 never follows the leader
    leader = make_leader([0.0], [1.0], [1], [2.0], [2.0], [0.4])
    net = Network.from_edges(3, [(2, 1, 1.0, 1.0, 0.3)], leader=leader)
    summary = analyze_network(net)
    for which in ("w", "b"):
        res = summary.roots[which]
        assert np.any(res.roots == 0) and res.spectral_abscissa == 0.0
    assert summary.decay_rate_predicted == 0.0
    lhp = [c for c in summary.claims if c.claim.startswith("rightmost roots in the open LHP")]
    assert len(lhp) == 2 and not any(c.passed for c in lhp)
    # leaderless, the consensus root stays out of the abscissa
    ring = generators.ring(3, w=1.0, delay=0.3)
    assert rightmost_roots(ring, which="w").spectral_abscissa < 0.0


def test_perron_vector_proves_a_cycle_below_one_and_never_one_above():
    # a cycle of one strong and seven weak links: rho is the geometric mean of the weights, 18
    # decades apart; the proof (z > 0, b z < z) must hold below rho = 1 and can never hold above
    from delaycons.analysis.spectrum.structure import _perron_proves
    weights = np.array([1e18, 3e-3, 1e-2, 2e-3, 5e-2, 1e-3, 4e-3, 2e-2])
    n = weights.size
    cycle = np.zeros((n, n))
    cycle[np.arange(n), (np.arange(n) + 1) % n] = weights
    rho = float(np.prod(weights) ** (1.0 / n))
    assert _perron_proves(cycle / (rho / 0.9), np.ones(n))
    assert not _perron_proves(cycle / (rho / 1.1), np.ones(n))
    assert not _perron_proves(cycle / rho, np.ones(n))


def test_dense_proof_of_the_vertical_bound_never_proves_rho_one_or_more():
    # small dense blocks decide rho(B(y)) < 1 by one solve: a True must be a proof (z > 0,
    # b z < z) and hold only below rho = 1, a False only at or above it, whatever the matrix
    from delaycons.analysis.spectrum.structure import _dense_proof
    rng = np.random.default_rng(5)
    decided = 0
    for trial in range(300):
        n = int(rng.integers(2, 12))
        b = rng.uniform(0.0, 1.0, (n, n)) * (rng.uniform(size=(n, n)) < 0.5)
        rho = float(np.max(np.abs(np.linalg.eigvals(b))))
        if rho == 0.0:
            continue
        target = rng.uniform(0.5, 1.5)
        b *= target / rho
        out = _dense_proof(b, np.eye(n))
        if out:
            assert target < 1.0
            z = np.linalg.solve(np.eye(n) - b, np.ones(n))
            assert np.all(z > 0) and np.all(b @ z < z)
        if out is not None:
            decided += 1
            assert out == (target < 1.0)
    assert decided > 250


def test_vertical_bound_of_a_ring_meets_the_cycle_condition():
    # right of the line every root has |Im p| below the y where the cycle of |w_i| e^{-tau_i x} /
    # sqrt(m_i^2 + y^2) has geometric mean 1 (m_i = max(0, x + w_i)): the bound is within 1 % of it
    from delaycons.analysis.spectrum.structure import vertical_bound
    from scipy.optimize import brentq
    w = np.array([0.7, 2.0, 0.3, 1.1, 5.0, 0.9])
    tau = np.array([0.2, 1.5, 0.05, 0.7, 0.3, 1.0])
    n = w.size
    net = Network.from_edges(n, [(i + 1, (i + 1) % n + 1, w[i], w[i], tau[i]) for i in range(n)])
    system = net.system("w")
    for line in (-1.0, -2.5, -5.5, -8.0):      # m_i = 0 for some i: the condition has a root
        r = w * np.exp(-line * tau)
        m = np.maximum(0.0, line + w)
        y_star = brentq(lambda y: np.sum(np.log(r) - 0.5 * np.log(m ** 2 + y ** 2)), 1e-12, 1e6)
        assert y_star <= vertical_bound(system, line) <= 1.011 * y_star


def _ring_roots_against_the_scalar_function(b, tau, res):
    """Every root of a directed ring's result right of its line, each one a zero of the scalar
    characteristic function (Newton from it stays), and no other zero right of the line."""
    n = len(b)
    line = res.validation.line
    assert np.all(res.roots.real > line)
    f = ring_characteristic(b, sum(tau))
    for r in res.roots:
        z = complex(r)
        for _ in range(20):
            a = np.prod(z + np.array(b))
            e = np.prod(b) * np.exp(-z * sum(tau))
            z -= (a - e) / (a * np.sum(1.0 / (z + np.array(b))) + sum(tau) * e)
        assert abs(z - r) <= 1e-9 * max(1.0, abs(r))
    radius = max(b) + (np.prod(b) * np.exp(-line * sum(tau))) ** (1.0 / n) + 1.0
    assert scalar_count(f, line, radius, radius) == res.validation.count == int(np.sum(res.multiplicities))


def test_the_line_lies_left_of_every_kept_root_when_candidates_lie_right_of_the_last():
    # a 9-ring of weak observer links on delays of 0.8-12 ms: Newton took one eigenvalue to the
    # root -1843.3 + 655j, with unrefined candidates near -1801..-1810 right of it; the line was
    # put midway to them (-1822.3), right of the root reported 10th, and the count there (9, all
    # near the axis) passed, so roots between -1843 and -1822 (-1831.0 + 73.2j, -1832.3 + 219j,
    # ...) were never looked for
    b = [0.4251, 0.2865, 0.03548, 0.01996, 0.07008, 0.2323, 0.0492, 0.3557, 0.08746]
    tau = [0.0007635, 0.001188, 0.01032, 0.003666, 0.009233, 0.003035, 0.005261, 0.002164, 0.0122]
    n = len(b)
    net = Network.from_edges(n, [(i + 1, (i + 1) % n + 1, 1.0, b[i], tau[i]) for i in range(n)])
    res = rightmost_roots(net, which="b", k=10)
    _ring_roots_against_the_scalar_function(b, tau, res)
    assert np.isclose(res.roots[-1], complex(-1831.0105, -73.2010), atol=1e-3)


def test_unconfirmed_candidate_right_of_the_last_root_is_not_counted_as_found():
    # a 9-ring of weak observer links (b 0.018-0.55) on delays of 14-272 ms, collocated with 30
    # nodes: Newton from an eigenvalue near -74.5 went to the root -75.78 + 23.8j, the eigenvalue
    # -74.55 + 13.3j (no root) was left as an unrefined candidate right of it, and the line
    # between the two (-75.16) passed the count: it holds the root -75.15 + 4.80j that the
    # collocation missed, and the spurious candidate was taken as found in its place; the
    # result reported -75.78 + 23.8j, left of its own line, as the 10th root
    b = [0.0314, 0.5466, 0.03542, 0.01789, 0.07807, 0.4209, 0.2532, 0.4018, 0.1079]
    tau = [0.07346, 0.03256, 0.03218, 0.114, 0.1867, 0.03636, 0.01366, 0.01423, 0.2716]
    n = len(b)
    net = Network.from_edges(n, [(i + 1, (i + 1) % n + 1, 1.0, b[i], tau[i]) for i in range(n)])
    res = rightmost_roots(net, which="b", k=10, nodes=30)
    _ring_roots_against_the_scalar_function(b, tau, res)
    assert np.isclose(res.roots[-1], complex(-75.1538, -4.7976), atol=1e-3)


def test_locating_deeper_stops_past_the_collocation_candidates_instead_of_doubling(monkeypatch):
    # 8 agents with weak links (w 0.02-0.5) on delays of 0.6-47 ms: 8 roots lie near the axis and
    # the next ones near -387, where the root density grows like e^{tau |Re p|}; the located line
    # -375 held too few, and doubling the depth to -750 counted 11,704 roots (2 s of a 2.4 s
    # run) before bisecting back. The collocation's eigenvalues there say where to stop.
    from delaycons.analysis.spectrum import roots as roots_module
    from delaycons.analysis.spectrum.locate import TooManyRoots
    edges = [(1, 2, 0.4557, 0.003812), (1, 5, 0.03737, 0.008778), (2, 3, 0.4989, 0.002864), (2, 4, 0.2887, 0.008932),
             (3, 4, 0.06914, 0.0009859), (3, 5, 0.02827, 0.01128), (3, 6, 0.01747, 0.003544), (3, 7, 0.3145, 0.00508),
             (4, 5, 0.2255, 0.004893), (4, 6, 0.045, 0.005803), (5, 2, 0.03907, 0.04736), (5, 6, 0.06296, 0.002684),
             (6, 4, 0.1822, 0.001198), (6, 7, 0.2108, 0.003779), (6, 8, 0.04703, 0.0009593), (7, 4, 0.4311, 0.01578),
             (7, 8, 0.2335, 0.02066), (8, 1, 0.04042, 0.01598), (8, 6, 0.5128, 0.0005611), (8, 7, 0.05154, 0.002789)]
    net = Network.from_edges(8, [(i, j, w, w, t) for i, j, w, t in edges])
    crowded = []
    real_locate = roots_module.locate_roots

    def locate(*args, **kwargs):
        try:
            return real_locate(*args, **kwargs)
        except TooManyRoots as exc:
            crowded.append(exc.count)
            raise
    monkeypatch.setattr(roots_module, "locate_roots", locate)
    res = rightmost_roots(net, which="w", k=10)
    assert max(crowded, default=0) < 1000
    assert np.isclose(res.roots[-1], complex(-386.673, -58.674), atol=1e-3)
    system = net.system("w")
    for r in res.roots:
        s = np.linalg.svd(system.matrix(complex(r)), compute_uv=False)
        assert s[-1] <= 1e-10 * s[0]


def test_vertical_bound_of_a_graph_without_cycles_is_negligible_and_quiet():
    # B(y) of a star (no cycles) is nilpotent, so every y > 0 is proven: the bisection used to run
    # y down until y ** 2 underflowed, dividing by zero (warnings out of `analyze --json`)
    import warnings
    from delaycons.analysis.spectrum.structure import vertical_bound
    n = 6
    net = Network.from_edges(n, [(i, 1, 0.1 * i, 0.1 * i, 3.0 * i) for i in range(2, n + 1)])
    system = net.system("w")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        for line in (-0.5, -0.05, 0.0):
            assert vertical_bound(system, line) <= 1e-90


def _dense_count(system, line, right, height, per_side=20000, cap=2_000_000):
    """Zeros of det M in (line, right) x (-height, height) by its phase on a uniform sampling of
    the boundary, bisected where a step exceeds 0.3 rad (independent of the contour code: no
    deflation, no rate criterion)."""
    corners = [complex(right, -height), complex(right, height), complex(line, height), complex(line, -height)]

    def phase_of(p):
        m = system.matrix_stack(p)
        m /= np.linalg.norm(m, axis=2)[:, :, None]
        return np.linalg.slogdet(m)[0]
    total = 0.0
    for a, b in zip(corners, corners[1:] + corners[:1]):
        t = np.linspace(0.0, 1.0, per_side)
        sign = np.concatenate([phase_of(a + (b - a) * t[i:i + 20000]) for i in range(0, t.size, 20000)])
        while True:
            steps = np.angle(sign[1:] / sign[:-1])
            bad = np.flatnonzero(np.abs(steps) > 0.3)
            if bad.size == 0:
                break
            assert t.size + bad.size <= cap, "the phase is not resolved"
            mid = 0.5 * (t[bad] + t[bad + 1])
            new = np.concatenate([phase_of(a + (b - a) * mid[i:i + 20000]) for i in range(0, mid.size, 20000)])
            order = np.argsort(np.concatenate([t, mid]), kind="stable")
            t, sign = np.concatenate([t, mid])[order], np.concatenate([sign, new])[order]
        total += float(np.sum(steps))
    return int(round(total / (2 * np.pi)))


@pytest.mark.parametrize("seed", range(16))
def test_rightmost_roots_are_complete_by_a_dense_count_on_random_networks(seed):
    # random digraphs of 3-8 agents, weights over two decades and delays over 1:100: every root
    # reported lies right of the validation line, and a uniform dense count of det M on the box
    # of proven bounds right of it finds exactly the roots reported (with multiplicity)
    from delaycons.analysis.spectrum.structure import vertical_bound
    rng = np.random.default_rng(100 + seed)
    n = int(rng.integers(3, 9))
    lo_w = float(rng.choice([0.02, 0.2, 2.0]))
    lo_d = float(rng.choice([0.002, 0.02, 0.05]))
    net = generators.random_digraph(n, degree=min(n - 1, 2), w=(lo_w, 30 * lo_w), b=(lo_w, 30 * lo_w),
                                    delay=(lo_d, 100 * lo_d), rng=rng)
    for which in "wb":
        system = net.system(which)
        res = rightmost_roots(system, k=10)
        line = res.validation.line
        assert np.all(res.roots.real > line)
        height = 1.05 * vertical_bound(system, line) + 1.0
        assert _dense_count(system, line, system.right_bound() + 1.0, height) == int(np.sum(res.multiplicities))


def test_more_roots_than_counts_can_locate_is_a_clear_failure():
    # a general 3-agent block (distinct delays): at k = 201 the collocation misses roots, and the
    # retries asked the count-based locator for 1608 roots, which keeps a line with between the
    # roots wanted and 200: the message read "between 1608 and 200 roots"
    from delaycons.analysis.network import Network
    from delaycons.analysis.spectrum import SpectrumIncompleteError, rightmost_roots
    net = Network.from_edges(3, [(1, 3, 1.0, 1.0, 0.3), (2, 1, 1.5, 1.0, 0.7), (3, 2, 0.8, 1.0, 1.1),
                                 (1, 2, 0.6, 1.0, 0.5)])
    try:
        result = rightmost_roots(net.system("w"), k=201)
    except SpectrumIncompleteError as exc:
        assert "counts locate at most 200 roots of a block, not the" in str(exc)
    else:
        # should the collocation resolve them one day, they must be complete and genuine
        assert len(result.roots) >= 201 and result.validation is not None


def _strong_complete(n, seed):
    """A complete digraph of strong links (w, b in [30, 300]) on long delays (3-300 s): its
    rightmost roots lie within ~1e-3 of the axis, among thousands up to |Im p| ~ the weights."""
    rng = np.random.default_rng(seed)
    edges = [(i + 1, j + 1, float(np.exp(rng.uniform(np.log(30), np.log(300)))),
              float(np.exp(rng.uniform(np.log(30), np.log(300)))), float(np.exp(rng.uniform(np.log(3), np.log(300)))))
             for i in range(n) for j in range(n) if i != j]
    return Network.from_edges(n, edges)


def test_sides_where_the_delay_terms_cannot_turn_the_phase_start_sparse():
    # right of the roots e^{-tau p} has decayed: det M / prod (p - d_i) = det(I - X) stays within
    # N arcsin ||X|| of its start, so the box's right side and the right part of its top need no
    # sample per delay period (2 pi / 300 here); near the line they keep them
    system = _strong_complete(4, 3).system("w")
    line = -0.002
    right, height, _ = contour._box(system, line)
    dense = contour.first_samples(height, system.tau_max, 400_000)

    def factor_phase(p):
        m = system.matrix_stack(p)
        return np.angle(np.linalg.det(m) / np.prod(p[:, None] - system.diagonal[None, :], axis=1))

    right_side = contour.side_samples(system, complex(right, 0.0), complex(right, height), 400_000)
    assert right_side.size <= 100 < dense
    assert np.max(np.abs(factor_phase(right + 1j * np.linspace(0.0, height, 100_000)))) <= 0.5 * contour.MAX_PHASE_STEP
    top = contour.side_samples(system, complex(right, height), complex(line, height), 400_000)
    assert top[0] == 0.0 and top[-1] == 1.0 and np.all(np.diff(top) > 0)
    x = right + (line - right) * top
    gaps = np.abs(np.diff(x))
    sparse = np.flatnonzero(gaps > 10 * gaps.min())
    assert sparse.size and top.size < contour.first_samples(right - line, system.tau_max, 400_000)
    x_cut = x[sparse].min()              # the part right of it started sparse
    assert np.max(np.abs(factor_phase(np.linspace(x_cut, right, 100_000) + 1j * height))) <= 0.5 * contour.MAX_PHASE_STEP
    # near the line the delay terms are as large as the diagonal: the left side stays dense
    left = contour.side_samples(system, complex(line, height), complex(line, 0.0), 400_000)
    assert left.size == dense


@pytest.mark.parametrize("seed", [1, 3])
def test_rightmost_roots_of_strong_links_on_long_delays_are_complete_by_a_dense_count(seed):
    # 3-4 agents, complete digraph, w T up to 9e4: the roots are located by counts whose sides
    # start sparse where the delay terms are small; a uniform dense count (no sparse start, no
    # rate criterion) right of the validation line finds exactly the roots reported
    from delaycons.analysis.spectrum.structure import vertical_bound
    net = _strong_complete(3 + seed % 2, seed)
    system = net.system("w")
    res = rightmost_roots(system, k=10)
    assert np.all(res.residuals <= 1e-10)
    line = res.validation.line
    height = 1.05 * vertical_bound(system, line) + 1.0
    per_side = int(4 * height * system.tau_max / (2 * np.pi)) + 20000
    assert _dense_count(system, line, system.right_bound() + 1.0, height, per_side=per_side) \
        == int(np.sum(res.multiplicities))


def test_a_first_line_whose_phase_the_budget_cannot_resolve_is_moved_right(monkeypatch):
    # a 6-agent complete digraph of strong links took its first line from a collocation too
    # coarse for it, at Re p = -0.005: on a side of length 1019 next to ~1e4 roots the phase was
    # not resolved with 400,000 points, and analyze stopped there (ArgumentCountError). Such a
    # line is too deep, as a box too large is: the search moves right to a line it can count.
    # Here the budget runs out on the first line of a smaller network, by its first count failing
    from delaycons.analysis.spectrum import roots as roots_module
    from delaycons.analysis.spectrum.contour import PhaseUnresolved
    system = _strong_complete(3, 1).system("w")
    plain = rightmost_roots(system, k=10)
    real = roots_module.locate_roots
    calls = []

    def first_fails(*args, **kwargs):
        calls.append(args[1])
        if len(calls) == 1:
            raise PhaseUnresolved("phase not resolved with 400000 points on one side of the box")
        return real(*args, **kwargs)
    monkeypatch.setattr(roots_module, "locate_roots", first_fails)
    moved = rightmost_roots(system, k=10)
    assert len(calls) >= 2
    np.testing.assert_allclose(moved.roots, plain.roots, rtol=1e-9, atol=1e-12)


def test_a_count_past_its_limit_stops_early_and_one_within_it_is_the_whole_count():
    # a line 2-3x too deep on strong links holds hundreds of roots; the search only needs to know
    # that it holds more than its window, so such a count stops after the slabs that show it
    from delaycons.analysis.spectrum import locate
    system = _strong_complete(3, 2).system("w")
    line = -0.005
    plain = locate._Counter(system, line, 1, 400_000)
    whole = plain.count(line, plain.right, -plain.height, plain.height, True)
    assert whole > 200

    stopped = locate._Counter(system, line, 1, 400_000)
    part, reached = stopped.count_box(limit=20)
    assert 20 < part <= whole and reached < 1.0
    assert stopped.points < 0.6 * plain.points
    with pytest.raises(locate.TooManyRoots) as info:
        locate.count_right_of(system, line, 1, limit=20)
    assert not info.value.complete and 20 < info.value.count <= whole + 1
    assert f"at least {info.value.count} roots lie right of Re p = -0.005 (the count stopped there)" == str(info.value)

    # within the limit: the whole count, its pieces on the box's vertical sides joined, so that a
    # count of the box (or of a region inside it) reads them and evaluates nothing new
    full = locate._Counter(system, line, 1, 400_000)
    assert full.count_box(limit=whole) == (whole, 1.0)
    assert len(full._sides[("v", line)]) == len(full._sides[("v", full.right)]) == 1
    before = full.points
    assert full.count(line, full.right, -full.height, full.height, True) == whole
    assert full.points == before
    assert locate.count_right_of(system, line, 1, limit=whole + 1) == locate.count_right_of(system, line, 1) \
        == whole + 1


def test_a_count_stopped_next_to_its_limit_is_finished_to_the_extended_one(monkeypatch):
    # the search's counts stop once past the window's top (20 here), with an estimate that runs
    # 2-9x high; one estimated at most 160 goes on from its samples to 40, so that a line of
    # 21-40 roots ends the search instead of two more counts of the whole box
    from delaycons.analysis.spectrum import locate
    system = _strong_complete(4, 3).system("w")
    line = -0.0030579137022663807                 # 35 roots right of it, the zero root among them
    whole = locate.count_right_of(system, line, 1)
    assert 20 < whole <= 40
    with pytest.raises(locate.TooManyRoots) as stopped:
        locate.count_right_of(system, line, 1, limit=20)
    assert not stopped.value.complete and stopped.value.estimate <= 160
    keep = []
    assert locate.count_right_of(system, line, 1, limit=20, extend=(40, 160), keep=keep) == whole
    # the counter kept has the whole box, its pieces on the line's side joined, for the location
    assert len(keep) == 1 and len(keep[0]._sides[("v", line)]) == 1
    # an estimate above the bound, or a finish past the extended limit, still raises
    with pytest.raises(locate.TooManyRoots):
        locate.count_right_of(system, line, 1, limit=20, extend=(40, 0.5 * stopped.value.estimate))
    with pytest.raises(locate.TooManyRoots):
        locate.count_right_of(system, line, 1, limit=20, extend=(whole - 2, 160))
    # a side on course to exceed its sampling budget (and FINISH_GRIDS first grids) is not
    # finished, and one that runs out of it on the way raises what the count had found by its
    # first limit
    first = locate._Counter(system, line, 1, 400_000)
    _, reached = first.count_box(limit=19)
    taken = first.samples_on(("v", line))
    budget = int(0.5 * (taken + taken / reached))         # the first stop fits, the projection not
    monkeypatch.setattr(locate, "FINISH_GRIDS", 0.5 * taken / reached / first.first)
    real_box = locate._Counter.count_box
    limits = []
    monkeypatch.setattr(locate._Counter, "count_box", lambda self, limit=None: limits.append(limit) or real_box(self, limit))
    with pytest.raises(locate.TooManyRoots) as projected:
        locate.count_right_of(system, line, 1, limit=20, extend=(40, 160), max_points=budget)
    assert not projected.value.complete and projected.value.count == stopped.value.count
    assert limits == [19]                                  # (the zero root is counted apart)

    def out_of_budget_on_the_finish(self, limit=None):
        if limit is not None and limit > 20:
            raise locate.PhaseUnresolved("phase not resolved with 400000 points on one side of the box")
        return real_box(self, limit)
    monkeypatch.setattr(locate._Counter, "count_box", out_of_budget_on_the_finish)
    with pytest.raises(locate.TooManyRoots) as ran_out:
        locate.count_right_of(system, line, 1, limit=20, extend=(40, 160))
    assert not ran_out.value.complete and ran_out.value.count == stopped.value.count


def test_a_stopped_count_is_on_course_for_its_samples_and_the_rest_of_its_side_at_the_first_grid(monkeypatch):
    # the roots next to the line crowd the bottom of the box, where the refinement adds most of
    # the side's samples: a count stopped there is judged by what it has plus the rest of its
    # side at the first grid's density, not by its samples scaled to the whole height
    from delaycons.analysis.spectrum import locate
    system = _strong_complete(4, 3).system("w")
    line = -0.0030579137022663807                 # 35 roots right of it, the zero root among them
    whole = locate.count_right_of(system, line, 1)
    first = locate._Counter(system, line, 1, 400_000)
    _, reached = first.count_box(limit=19)
    taken = first.samples_on(("v", line))
    on_course = taken + (1.0 - reached) * first.first
    scaled = taken / reached
    assert reached < 1.0 and on_course < 0.9 * scaled      # the bottom is the densest
    # the budget alone bounds the finish: between the two projections it is finished ...
    monkeypatch.setattr(locate, "FINISH_GRIDS", 0.0)
    between = int(0.5 * (on_course + scaled))
    assert locate.count_right_of(system, line, 1, limit=20, extend=(40, 160), max_points=between) == whole
    # ... and below the first, not
    with pytest.raises(locate.TooManyRoots) as held:
        locate.count_right_of(system, line, 1, limit=20, extend=(40, 160), max_points=int(0.99 * on_course))
    assert not held.value.complete and held.value.count > 20


def test_a_whole_count_past_its_limit_is_taken_up_to_the_extended_one():
    # a box short enough to be counted in one piece is whole when it passes the limit: with an
    # extended limit its count is returned (and its counter kept for the location)
    from delaycons.analysis.spectrum import locate
    system = generators.ring(4, w=1.0, delay=0.5).system("w")
    whole = locate.count_right_of(system, -8.0, 1)
    assert 20 < whole <= 40
    with pytest.raises(locate.TooManyRoots) as info:
        locate.count_right_of(system, -8.0, 1, limit=20)
    assert info.value.complete and info.value.count == whole
    keep = []
    assert locate.count_right_of(system, -8.0, 1, limit=20, extend=(40, 160), keep=keep) == whole and len(keep) == 1
    with pytest.raises(locate.TooManyRoots):
        locate.count_right_of(system, -8.0, 1, limit=20, extend=(whole - 1, 160))


def test_a_count_far_above_its_limit_stops_within_the_first_slab():
    # 680 roots right of the line, ~70 of them in the first of 9 slabs: resolving those cost most
    # of a count that only had to show more than 20, so the first slab is counted in quarters
    from delaycons.analysis.spectrum import locate
    system = _strong_complete(4, 3).system("w")
    line = -0.006
    plain = locate._Counter(system, line, 1, 400_000)
    whole = plain.count(line, plain.right, -plain.height, plain.height, True)
    stopped = locate._Counter(system, line, 1, 400_000)
    slabs = int(2.0 * stopped.height * system.tau_max / np.pi // locate.SLAB_SAMPLES)
    assert locate.FINE_SLABS <= slabs <= locate.SLABS
    part, reached = stopped.count_box(limit=20)
    assert 20 < part < whole
    assert reached == pytest.approx(0.25 / slabs, rel=1e-12)
    assert stopped.points < 0.1 * plain.points
    # within its limit the count in finer slabs is the whole count
    assert locate._Counter(system, line, 1, 400_000).count_box(limit=whole) == (whole, 1.0)
    # a location's first count climbs a ladder of pieces, 4x each, and stops lower still (at
    # -0.007: 118 roots in the quarter, 26 in its quarter)
    line = -0.007
    quarters, laddered = locate._Counter(system, line, 1, 400_000), locate._Counter(system, line, 1, 400_000)
    slabs = int(2.0 * laddered.height * system.tau_max / np.pi // locate.SLAB_SAMPLES)
    assert quarters.count_box(limit=20)[1] == pytest.approx(0.25 / slabs, rel=1e-12)
    part, reached = laddered.count_box(limit=20, ladder=True)
    assert 20 < part and reached == pytest.approx(0.25 / 4 / slabs, rel=1e-12)
    assert laddered.points < 0.5 * quarters.points
    plain = locate._Counter(system, line, 1, 400_000)
    whole = plain.count(line, plain.right, -plain.height, plain.height, True)
    assert locate._Counter(system, line, 1, 400_000).count_box(limit=whole, ladder=True) == (whole, 1.0)
    with pytest.raises(locate.TooManyRoots) as info:
        locate.locate_roots(system, line, 1, max_roots=20)
    assert info.value.count == part


def test_a_count_in_slabs_is_read_again_by_a_count_of_the_whole_box(monkeypatch):
    # the slabs' heights are height * j / slabs: the top one's end could fall an ulp short of the
    # box's height, and a location from the count (a whole-box count first) then found no piece
    # of the line's side to read and sampled all of it again (a 5-agent complete digraph of
    # strong links: 62,693 points, 0.19 s, for a count already made)
    from delaycons.analysis.spectrum import locate
    system = _strong_complete(3, 2).system("w")
    monkeypatch.setattr(locate, "SLAB_SAMPLES", 1)
    # boxes whose height the slabs' rounding falls short of, and others
    boxes = [(slabs, line) for slabs in (3, 5, 6, 7) for line in np.linspace(-0.003, -0.001, 21)]
    short = [(s, x) for s, x in boxes if (lambda h: h * s / s < h)(locate._Counter(system, x, 1, 400_000).height)]
    assert short
    for slabs, line in short[:3] + [b for b in boxes if b not in short][:2]:
        monkeypatch.setattr(locate, "SLABS", slabs)
        counter = locate._Counter(system, line, 1, 400_000)
        whole, reached = counter.count_box(limit=10**6)
        before = counter.points
        assert reached == 1.0
        assert counter.count(line, counter.right, -counter.height, counter.height, True) == whole
        assert counter.points == before, (slabs, line)


def test_a_count_in_slabs_keeps_the_sampling_budget_of_one_side(monkeypatch):
    # each slab's piece of the line's side is short, but together they are the side: where the
    # side in one piece needs more than the budget (PhaseUnresolved: the line is too deep to
    # count), the slabs must not count it with the budget many times over
    from delaycons.analysis.spectrum import locate
    from delaycons.analysis.spectrum.contour import PhaseUnresolved
    # the side's budget is the one given (not a multiple of its first grid, which would let the
    # side in one piece through here)
    monkeypatch.setattr(contour, "GRID_BUDGET", 1.0)
    system = _strong_complete(3, 2).system("w")
    one = locate._Counter(system, -0.005, 1, 20_000)
    with pytest.raises(PhaseUnresolved):
        one.count(one.line, one.right, -one.height, one.height, True)
    slabs = locate._Counter(system, -0.005, 1, 20_000)
    with pytest.raises(PhaseUnresolved):
        slabs.count_box(limit=10**6)
    assert locate._Counter(system, -0.005, 1, 30_000).count_box(limit=10**6)[0] > 200


def test_roots_located_from_a_count_in_slabs_are_those_of_a_count_in_one_piece():
    from delaycons.analysis.spectrum import locate
    system = _strong_complete(4, 3).system("w")
    line = -0.002
    one = locate._Counter(system, line, 1, 400_000)
    one.count(line, one.right, -one.height, one.height, True)
    plain = locate.locate_roots(system, line, 1, counted=one)
    slabbed = locate.locate_roots(system, line, 1)          # counts its box in slabs first
    assert plain[3] == slabbed[3] >= 5
    order = [np.lexsort((r.imag, r.real)) for r in (plain[0], slabbed[0])]
    np.testing.assert_allclose(slabbed[0][order[1]], plain[0][order[0]], rtol=1e-10, atol=1e-13)
    np.testing.assert_array_equal(slabbed[1][order[1]], plain[1][order[0]])


@pytest.mark.parametrize("seed", [1, 4])
def test_the_search_for_a_line_never_counts_along_a_root(monkeypatch, seed):
    # its first count was at the rightmost candidate's real part, a refined root: the line ran
    # through it, and the count ended in OnRootError after most of its samples, every time
    from delaycons.analysis.spectrum import roots as roots_module
    from delaycons.analysis.spectrum.contour import OnRootError
    real = roots_module.count_right_of
    on_root = []

    def recorded(*args, **kwargs):
        try:
            return real(*args, **kwargs)
        except OnRootError:
            on_root.append(args[1])
            raise
    monkeypatch.setattr(roots_module, "count_right_of", recorded)
    res = rightmost_roots(_strong_complete(3, seed).system("w"), k=10)
    assert res.validation is not None and np.all(res.residuals <= 1e-10)
    assert on_root == []


def test_a_large_batch_of_contour_points_is_evaluated_in_two_threads_to_the_same_numbers(monkeypatch):
    # the two halves of a batch go to a helper thread and the caller: the same values as one call
    # (to rounding: the kernel carries its e^{-i tau y} along evenly spaced points, and the second
    # half starts them afresh), and a point on a root in the first half is the one named,
    # whichever half fails first
    system = _strong_complete(3, 2).system("w")
    evaluate = contour.log_g(system, np.zeros(1, dtype=complex), -100.0)
    p = -0.004 + 1j * np.linspace(0.1, 300.0, 3 * contour.SPLIT_POINTS + 1)
    u = np.full(p.size, 1j)
    monkeypatch.setattr(contour, "kernel_threads", lambda: 2)
    offered = []
    real_beside = contour.beside
    monkeypatch.setattr(contour, "beside", lambda fn, *a: offered.append(a[0].size) or real_beside(fn, *a))
    split = evaluate(p, u)
    assert offered == [p.size // 2]
    monkeypatch.setattr(contour, "kernel_threads", lambda: 1)
    one = evaluate(p, u)
    np.testing.assert_allclose(split[0], one[0], rtol=1e-11, atol=1e-11)
    np.testing.assert_allclose(split[1], one[1], rtol=1e-6)

    monkeypatch.setattr(contour, "kernel_threads", lambda: 2)
    found = rightmost_roots(system, k=4).roots
    root = found[found.imag > 0][0]
    q = np.array(p)
    q[10], q[-10] = np.conj(root), root
    with pytest.raises(contour.OnRootError) as info:
        evaluate(q, u)
    assert info.value.p == np.conj(root)
    q[10] = p[10]
    with pytest.raises(contour.OnRootError) as info:
        evaluate(q, u)
    assert info.value.p == root


def test_a_row_of_roots_beside_the_line_is_not_stepped_over():
    # seven roots 1.1e-7 left of the line, 1.37e-3 apart along it: a step whose ends lie
    # between roots of the row sees their terms of d log g cancel, and two roots inside it turn
    # the phase by 2 pi, which its ends cannot tell from 0. Found by benchmarks/stress_counts.py
    # (seed 1, trial 545): both counts found a pair right of the line where there is none, until
    # no step may be more than BALANCE times as long as a neighbour (the samples crowd round
    # the roots of the row that are caught). The miss depends on where the samples fall, so on
    # Q through the box's bounds: this Q reproduces it here (1 of 40 seeds tried)
    from delaycons.analysis.spectrum import locate
    row = [complex(-1.1088138967882169e-07, 0.12467519907620699 + k * 0.0013714622448148) for k in range(7)]
    far = [complex(-0.49176696710834117, 0.15043699025447319), complex(-0.08348909500321575, 0.15606006874146341),
           complex(-0.2242723833387215, 0.2011351820343271)]
    blocks = np.zeros((20, 20))
    for k, z in enumerate(row + far):
        blocks[2 * k:2 * k + 2, 2 * k:2 * k + 2] = [[z.real, z.imag], [-z.imag, z.real]]
    q, _ = np.linalg.qr(np.random.default_rng(6).standard_normal((20, 20)))
    system = DelaySystem.from_matrices(q @ blocks @ q.T, zero_multiplicity=0)
    assert locate.count_right_of(system, 0.0, 0) == 0
    assert contour.argument_count(system, 0.0).count == 0


def test_steps_beside_a_crowd_of_samples_are_graded_in_one_cut():
    # a step far longer than its neighbour is cut at H / 2, H / 4, ... towards it: afterwards no
    # step is more than BALANCE times a neighbour, at a few cuts per factor of 2 of contrast
    rng = np.random.default_rng(3)
    for _ in range(20):
        coarse = np.sort(rng.uniform(0.0, 1.0, 12))
        crowd = coarse[5] + np.sort(rng.uniform(0.0, 1.0, 6)) * 10.0 ** rng.uniform(-9, -4)
        t = np.unique(np.concatenate([[0.0, 1.0], coarse, crowd]))
        before = t.size
        for _ in range(3):
            long, counts, fracs = contour._unbalanced(t)
            if not long.size:
                break
            step = np.repeat(np.arange(long.size), counts)
            cuts = t[long][step] + (t[long + 1] - t[long])[step] * fracs
            assert np.all((cuts > t[long][step]) & (cuts < t[long + 1][step]))
            t = np.sort(np.concatenate([t, cuts]))
        h = np.diff(t)
        assert np.max(np.maximum(h[1:] / h[:-1], h[:-1] / h[1:])) <= contour.BALANCE
        assert contour._unbalanced(t)[0].size == 0
        assert t.size - before <= 2 * np.log2(1.0 / np.min(h)) + 20


def test_a_straight_sides_companion_step_is_one_value_along_it(monkeypatch):
    # the rate's companion lies h u from each sample, u the side's tangent: exactly i up a vertical
    # side and -1 along the top, so that the compiled kernel forms e^{-tau h u} once a side (a
    # complex division made u 1 - 1e-16 at one sample in ten thousand, and the step changed at
    # a quarter of a count's 816k evaluations on strong links)
    system = _strong_complete(4, 1).system("w")
    steps = []
    real = contour._kernel_log_det                 # what every evaluation asks first

    def kernel_log_det(system, p, check, step):
        if step is not None:
            steps.append(np.unique(step))
        return real(system, p, check, step)

    monkeypatch.setattr(contour, "_kernel_log_det", kernel_log_det)
    evaluate = contour.log_g(system, np.zeros(1, dtype=complex), -100.0)
    line, top = -0.004, 300.0
    for a, b, u in ((complex(line, 0.0), complex(line, top), 1j), (complex(5.0, top), complex(line, top), -1.0)):
        steps.clear()
        contour.trace(evaluate, [a, b], np.zeros(1, dtype=complex), system, 0.5, 400_000)
        seen = np.unique(np.concatenate(steps))
        assert seen.size == 1 and seen[0] / abs(seen[0]) == u
        path = lambda s, a=a, b=b: a + (b - a) * s          # noqa: E731
        assert np.all(contour._direction(path, np.linspace(0.0, 1.0, 20_001)) == u)


def _drawn_complete(seed: int, index: int, delays: tuple[float, float] = (3.0, 300.0)) -> Network:
    """The ``index``-th of the complete digraphs of 9 or 10 agents drawn from ``seed``: strong
    links (w, b log-uniform in [30, 300]) on delays log-uniform in ``delays`` (s), each to 4
    significant digits as a scenario file gives them (then the scenario's initial state)."""
    rng = np.random.default_rng(seed)
    for _ in range(index + 1):
        n = int(rng.choice([9, 10]))
        edges = []
        for i in range(1, n + 1):
            for j in range(1, n + 1):
                if i != j:
                    w, b = np.exp(rng.uniform(np.log(30.0), np.log(300.0), 2))
                    delay = np.exp(rng.uniform(np.log(delays[0]), np.log(delays[1])))
                    edges.append((i, j, float(f"{w:.4g}"), float(f"{b:.4g}"), float(f"{delay:.4g}")))
        rng.uniform(-1.0, 1.0, (2, n, 2))
    return Network.from_edges(n, edges, dof=2)


def test_the_roots_right_of_a_cloud_too_crowded_to_count_come_back_with_the_shortfall_said(monkeypatch):
    # a 9-agent complete digraph of strong links on long delays: 3 roots right of Re p = -0.005434,
    # and just left of it a cloud of roots no count can sample within a budget of 400k samples a
    # side. The search for a line with the 10 roots wanted failed after a minute of counts; the
    # roots right of the cloud are all the roots right of their line, and they come back with the
    # reason there are fewer than 10. (A side's budget grown from its first grid, 4 x 227k, counts
    # this cloud, so the test holds the budget at 400k: the cloud's edge is where a budget ends.)
    from delaycons.analysis.spectrum import roots as roots_module
    from delaycons.analysis.spectrum.contour import PhaseUnresolved, argument_count
    from delaycons.analysis.spectrum.locate import count_right_of
    monkeypatch.setattr(contour, "GRID_BUDGET", 1.0)
    net = _drawn_complete(19, 20)
    system = net.system("w")
    r = rightmost_roots(system, k=10)
    assert "crowd" in r.shortfall and 0 < r.roots.size < 10
    assert np.max(r.residuals) <= 1e-10
    line, edge = r.validation.line, r.validation.parts[0].detail.line
    assert edge < line < r.spectral_abscissa
    # the premise: left of the cloud's edge, within the edge's width, no count can be sampled
    with pytest.raises(PhaseUnresolved):
        count_right_of(system, edge - roots_module.EDGE_WIDTH * abs(edge), 1)
    # an independent count (the contour module's, not the location's) of the roots right of the
    # line: the ones returned and no other, so the spectral abscissa is the rightmost of them
    assert argument_count(system, line).count == int(np.sum(r.multiplicities))
    assert r.spectral_abscissa == max(z.real for z in r.roots if z != 0)


def _ten_roots_counted_whole(system) -> float:
    """The line of ``system``'s 10 rightmost roots, asserting they came whole (no shortfall,
    residuals <= 1e-10) and that an independent count (the contour module's, not the location's)
    at that line finds the roots returned and no other."""
    r = rightmost_roots(system, k=10)
    assert not r.shortfall
    assert int(np.sum(np.where(r.roots.imag > 0, 2, 1))) >= 10
    assert np.max(r.residuals) <= 1e-10
    line = r.validation.line
    assert argument_count(system, line).count == int(np.sum(r.multiplicities))
    return line


def test_a_line_past_a_fixed_sampling_budget_is_counted_with_a_budget_grown_from_its_first_grid(monkeypatch):
    # a 10-agent complete digraph of strong links, delays up to 262 s: its lines' sides start with
    # 210-220k samples, and the lines with any root but the zero root right of them took 450-600k in
    # all. With a fixed budget of 400k the search ended where it ran out, no root right of that
    # line but 0, and `delaycons analyze` failed. A side's budget of 4 first grids counts them
    from delaycons.analysis.spectrum.contour import PhaseUnresolved
    from delaycons.analysis.spectrum.locate import count_right_of
    system = _drawn_complete(19, 17).system("w")
    line = _ten_roots_counted_whole(system)
    # the premise: a fixed budget cannot count that line
    monkeypatch.setattr(contour, "GRID_BUDGET", 1.0)
    with pytest.raises(PhaseUnresolved):
        count_right_of(system, line, 1)


def test_a_line_whose_side_starts_with_more_samples_than_the_budget_is_counted(monkeypatch):
    # delays up to 1000 s: the side along the line the observer's roots need starts with 583k
    # samples. When the budget of 400k bounded the first grid too, the box of every line with any
    # root but the zero root right of it was too large to sample, and the search failed; the
    # first grid may now take FIRST_GRID_LIMIT budgets
    from delaycons.analysis.spectrum import locate
    from delaycons.analysis.spectrum.contour import BoxTooLarge
    system = _drawn_complete(21, 11, (10.0, 1000.0)).system("b")
    line = _ten_roots_counted_whole(system)
    # the premise: the line's side starts past the budget, which alone would not sample it
    assert locate._Counter(system, line, 1, 400_000).first > 400_000
    monkeypatch.setattr(contour, "FIRST_GRID_LIMIT", 1.0)
    with pytest.raises(BoxTooLarge):
        locate.count_right_of(system, line, 1)


def test_the_searchs_next_line_steps_from_the_deepest_count_where_the_nearest_estimates_tie():
    # a 10-agent complete digraph of strong links: the two counts nearest the window stopped at
    # the same estimate (41), so their square roots gave no slope, and the next line came from
    # log-interpolating towards the right bound 0 (no count there): a quarter of the way, far
    # right of the cloud's edge, where a whole count found 1 root, then 5; two wasted boxes of
    # 0.2-0.3 s. The deepest count still gives a step, short of the window
    from delaycons.analysis.spectrum.roots import _next_line
    above = [(-0.00657969, 40960.0), (-0.00593043, 3585.0), (-0.00567478, 1409.0), (-0.00539667, 41.0),
             (-0.00537306, 41.0)]
    lo, hi = -0.00537306, 0.0
    mid, held = _next_line(lo, hi, 41.0, 0.0, above, 10, 20)
    assert lo < mid < lo + 0.01 * (hi - lo)


def test_estimates_that_differ_in_their_last_bit_tie_for_the_searchs_next_line():
    # two stops at the same roots of a complete digraph with delays up to 1000 s, their
    # estimates one rounding apart: the step divided by the difference of their square roots
    # (a RuntimeWarning on the command's stderr where those were equal, a huge step otherwise)
    from delaycons.analysis.spectrum.roots import _next_line
    a, b = 46.714285714285715, 46.71428571428571
    assert a > b
    above = [(-0.00178362, 47873.0), (-0.00150612, 65.0), (-0.00147956, a), (-0.00147672, b)]
    lo, hi = -0.00147672, 0.0
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        mid, _ = _next_line(lo, hi, b, 0.0, above, 10, 20)
    tied, _ = _next_line(lo, hi, b, 0.0, above[:2] + [(-0.00147956, b), (lo, b)], 10, 20)
    assert mid == tied and lo < mid < lo + 0.01 * (hi - lo)


def test_a_step_held_back_by_the_deepest_count_goes_further_as_its_cap_grows():
    # the search of a complete digraph on delays of 10-1000 s: the deepest count (392,321 roots)
    # lies far left of the others, and the cap it puts on the step held every step back
    from delaycons.analysis.spectrum.roots import CREEP, _next_line
    above = [(-0.00220686, 392321.0), (-0.00188172, 6657.0), (-0.00174793, 833.0), (-0.00172381, 385.0)]
    lo, hi = -0.00172381, 0.0
    mid, held = _next_line(lo, hi, 385.0, 0.0, above, 10, 20)
    assert held
    wider, _ = _next_line(lo, hi, 385.0, 0.0, above, 10, 20, creep=4.0 * CREEP)
    # the cap grows the step in proportion, up to the one of the nearest two counts
    free, still = _next_line(lo, hi, 385.0, 0.0, above, 10, 20, creep=1e9)
    assert not still and lo < mid < wider <= free < hi
    assert wider - lo == pytest.approx(min(4.0 * (mid - lo), free - lo), rel=1e-9)


def test_a_search_whose_counts_are_dear_widens_its_window_and_finds_the_same_roots(monkeypatch):
    # a 9-agent complete digraph of strong links on delays of 10-1000 s: its line's first grid,
    # 1.27M samples at the search's start, makes each count of the search cost 0.5-2.5 s, while
    # a located root costs some 5 ms; the window widens and the steps grow, so the search takes
    # fewer counts (5 against 11), and the roots are the same as those of the plain search
    from delaycons.analysis.spectrum import roots as roots_module
    system = _drawn_complete(20, 18, delays=(10.0, 1000.0)).system("b")
    counts = _count_lines(monkeypatch)
    dear = rightmost_roots(system, k=10)
    n_dear = len(counts)
    counts.clear()
    monkeypatch.setattr(roots_module, "WIDE_FIRST_GRID", np.inf)
    plain = rightmost_roots(system, k=10)
    assert n_dear < len(counts)
    assert dear.roots.size == plain.roots.size == 11 and not dear.shortfall
    assert np.allclose(dear.roots, plain.roots, rtol=1e-10, atol=1e-14)
    assert np.max(dear.residuals) <= 1e-10


def test_no_root_left_of_a_clouds_edge_is_taken_for_one_of_the_rightmost(monkeypatch):
    # the same cloud (the same budget) with an agent that only listens to agent 1: a block of its
    # own, whose root -50 is exact. Left of the cloud's edge the cloud's block knows none of its
    # roots, so -50 must not join the rightmost (a line left of it would have the cloud counted there)
    monkeypatch.setattr(contour, "GRID_BUDGET", 1.0)
    net = _drawn_complete(19, 20)
    edges = [(int(t) + 1, int(f) + 1, float(w), float(b), float(d))
             for t, f, w, b, d in zip(net.to, net.frm, net.w, net.b, net.delay)]
    edges.append((net.n + 1, 1, 50.0, 40.0, 2.0))
    r = rightmost_roots(Network.from_edges(net.n + 1, edges, dof=2).system("w"), k=10)
    assert r.components == 2 and r.shortfall
    alone = rightmost_roots(net.system("w"), k=10)
    np.testing.assert_array_equal(r.roots, alone.roots)
    assert r.validation.line > r.validation.parts[0].detail.line > -50.0


def test_a_mid_sized_block_whose_roots_crowd_the_axis_is_located_by_counts():
    # 50 agents on delays of 1-100 s: thousands of roots within ~1e-2 of the axis, whose
    # shift-invert discs hold nearly equidistant eigenvalues (ARPACK gave up after 26 s); counts
    # are cheap there (first grid ~3,000 samples) and locate the rightmost roots in about a second
    from delaycons.analysis.spectrum import roots as roots_module

    net = generators.random_digraph(50, degree=3, rng=np.random.default_rng(11), w=(0.5, 20.0), b=(0.5, 20.0),
                                    delay=(1.0, 100.0))
    system = net.system("w")
    comp = system.spectral_components
    assert [c.size for c in comp] == [50]
    res = rightmost_roots(system, k=10)
    assert res.validation.methods == ("argument-principle",)
    assert np.max(res.residuals) <= 1e-10
    nonzero = res.roots[res.roots != 0]
    assert np.all(np.abs(nonzero.real) < 1e-2)            # the crowd next to the axis
    # the other counter agrees on how many roots lie right of the validation's line
    line = res.validation.line
    assert argument_count(system, line).count == res.validation.count
    assert res.validation.count == int(np.sum(res.multiplicities[res.roots.real > line]))
    # short delays on the same graph: the shift-invert path stays
    short = generators.random_digraph(50, degree=3, rng=np.random.default_rng(11), w=(0.5, 20.0), b=(0.5, 20.0),
                                      delay=(0.01, 1.0)).system("w")
    block = roots_module._General(short.spectral_components[0], {}, 0)
    assert not block._crowded()
    assert rightmost_roots(short, k=10).method.startswith("igd-sparse-shift-invert")


def test_a_block_whose_shift_invert_fails_is_located_by_counts(monkeypatch):
    # a mid-sized block whose shift-invert Arnoldi gives up (eigenvalues at nearly one distance
    # from every shift) is located by counts instead, from a small dense collocation
    from delaycons.analysis.spectrum import roots as roots_module
    from delaycons.analysis.spectrum.collocation import ShiftInvertError

    system = generators.random_digraph(60, degree=3, rng=np.random.default_rng(3), w=(0.5, 20.0), b=(0.5, 20.0),
                                       delay=(0.01, 1.0)).system("w")
    plain = rightmost_roots(system, k=10)
    assert plain.method.startswith("igd-sparse-shift-invert")
    calls = []

    def fails(*args, **kwargs):
        calls.append(1)
        raise ShiftInvertError("shift-invert Arnoldi gave up (test)")

    monkeypatch.setattr(roots_module, "krylov_candidates", fails)
    located = rightmost_roots(system, k=10)
    assert calls == [1]
    assert located.validation.methods == ("argument-principle",)
    np.testing.assert_allclose(np.sort_complex(located.roots), np.sort_complex(plain.roots), rtol=1e-10, atol=1e-12)
    assert np.max(located.residuals) <= 1e-10
