"""Delay-scale margins (analysis.margins) against closed forms, Lambert-W crossings of directed
rings, rightmost roots either side of the margin, and an independent time-domain integration.

References:
* first-order protocol, undirected graph, one delay T: consensus iff T < pi / (2 lambda_max(L))
  (Olfati-Saber & Murray, IEEE TAC 49 (2004), Theorem 10); the roots reach the axis at
  omega = lambda_max.
* second-order protocol, undirected graph, one delay T, Laplacian eigenvalues mu_k > 0:
  T < min_k arctan(beta omega_k) / omega_k with omega_k^2 = (beta^2 mu_k^2 +
  sqrt(beta^4 mu_k^4 + 4 mu_k^2)) / 2 (Yu, Chen & Cao, Automatica 46 (2010)): from
  p^2 + (1 + beta p) mu e^{-pT} = 0 at p = j omega.
* first-order protocol on the directed ring with weight w and delay T: the modes are
  p + w (1 - zeta_j) e^{-pT} = 0, zeta_j = e^{2 pi i j / n}, so p T = W_l(-w (1 - zeta_j) T) (Lambert W)
  and the roots cross at omega_j = w |1 - zeta_j| when omega_j T = pi/2 + arg(1 - zeta_j) + 2 pi m.
"""
from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import solve_ivp
from scipy.special import lambertw

from delaycons.analysis import generators
from delaycons.analysis.margins import (DelayMargin, delay_margin, imaginary_axis_crossings, scaled)
from delaycons.analysis.network import Network, make_leader
from delaycons.analysis.protocols import closed_loop, make_protocol
from delaycons.analysis.spectrum import rightmost_roots

#: The closed forms must be met to this relative error (the crossings are refined to rounding).
CLOSED_FORM_RTOL = 1e-8


def random_undirected(n: int, p: float, seed: int, delay: float) -> Network:
    """A connected G(n, p) graph, one weight per pair drawn from [0.5, 2], one delay for all."""
    import networkx as nx
    rng = np.random.default_rng(seed)
    g = nx.gnp_random_graph(n, p, seed=seed)
    while not nx.is_connected(g):
        seed += 1000
        g = nx.gnp_random_graph(n, p, seed=seed)
    edges = []
    for u, v in g.edges:
        w = float(rng.uniform(0.5, 2.0))
        edges += [(u + 1, v + 1, w, w, delay), (v + 1, u + 1, w, w, delay)]
    return Network.from_edges(n, edges, name=f"gnp-{n}-{seed}")


UNDIRECTED = [
    ("path", generators.path(6, undirected=True, w=1.3, delay=0.2), 0.2),
    ("star", generators.star(7, w=0.8, delay=0.3), 0.3),
    ("complete", generators.complete(5, w=0.5, delay=0.25), 0.25),
    ("random", random_undirected(8, 0.4, 3, 0.15), 0.15),
    ("random-weights-path", generators.path(5, undirected=True, w=(0.5, 2.0), delay=0.4,
                                            rng=np.random.default_rng(5)), 0.4),
]


def _laplacian_eigenvalues(net: Network) -> np.ndarray:
    lap = net.laplacian("w")
    assert np.allclose(lap, lap.T)                          # undirected, as the closed forms need
    return np.sort(np.linalg.eigvalsh(lap))


@pytest.mark.parametrize("name,net,delay", UNDIRECTED, ids=[u[0] for u in UNDIRECTED])
def test_first_order_closed_form(name, net, delay):
    lam = _laplacian_eigenvalues(net)
    res = delay_margin(closed_loop(net, "first-order"), max_scale=10.0, verify=False)
    assert res.stable_at_zero and not res.delay_independent
    want = np.pi / (2.0 * lam[-1]) / delay
    assert abs(res.delay_scale_margin - want) <= CLOSED_FORM_RTOL * want
    assert abs(res.crossing_frequency - lam[-1]) <= CLOSED_FORM_RTOL * lam[-1]
    assert abs(res.margin_seconds - np.pi / (2.0 * lam[-1])) <= CLOSED_FORM_RTOL * want * delay
    assert res.stable_intervals[0][0] == 0.0 and res.stable_intervals[0][1] == res.delay_scale_margin


@pytest.mark.parametrize("beta", [0.5, 1.0, 2.5])
@pytest.mark.parametrize("name,net,delay", UNDIRECTED, ids=[u[0] for u in UNDIRECTED])
def test_second_order_closed_form(name, net, delay, beta):
    mu = _laplacian_eigenvalues(net)[1:]                   # mu_k > 0 (connected)
    omega = np.sqrt((beta**2 * mu**2 + np.sqrt(beta**4 * mu**4 + 4 * mu**2)) / 2)
    bound = np.arctan(beta * omega) / omega
    res = delay_margin(closed_loop(net, make_protocol("second-order", beta=beta)), max_scale=10.0, verify=False)
    want = bound.min() / delay
    assert res.stable_at_zero
    assert abs(res.delay_scale_margin - want) <= CLOSED_FORM_RTOL * want
    w_star = omega[np.argmin(bound)]
    assert abs(res.crossing_frequency - w_star) <= CLOSED_FORM_RTOL * w_star


def test_margin_verified_by_rightmost_roots_either_side():
    net = generators.path(6, undirected=True, w=1.3, delay=0.2)
    res = delay_margin(closed_loop(net, make_protocol("second-order", beta=1.0)), max_scale=4.0, verify=True)
    kinds = {v.method for v in res.verification}
    assert any("rightmost_roots" in k for k in kinds) and all(v.passed for v in res.verification)


# ------------------------------------------------------------------------------ paper protocol
@pytest.mark.parametrize("seed", range(4))
def test_paper_protocol_is_delay_independent_on_random_digraphs(seed):
    net = generators.random_digraph(9, degree=2, delay=(0.05, 3.0), rng=np.random.default_rng(seed))
    assert np.unique(net.delay).size > 5                    # heterogeneous delays
    cl = closed_loop(net, make_protocol("paper", k=0.7))
    res = delay_margin(cl)
    assert res.delay_independent and res.proof and "Gershgorin" in res.proof
    assert res.delay_scale_margin is None and res.stable_intervals == ((0.0, 10.0),)
    assert res.consensus_at_nominal and res.crossings == ()
    # the sweep, which proves nothing by itself, agrees: no root of W reaches the imaginary axis
    assert imaginary_axis_crossings(net.system("w"), max_scale=5.0).crossings == ()


def test_paper_protocol_without_spanning_tree_has_no_consensus():
    net = Network.from_edges(4, [(1, 2, 1.0, 1.0, 0.2), (2, 1, 1.0, 1.0, 0.3),
                                 (3, 4, 1.0, 1.0, 0.2), (4, 3, 1.0, 1.0, 0.4)])
    for kind in ("paper", "first-order", "second-order"):
        res = delay_margin(closed_loop(net, kind))
        assert not res.delay_independent and not res.stable_at_zero and not res.consensus_at_nominal
        assert res.stable_intervals == () and res.delay_scale_margin is None
        assert "no spanning tree" in res.method


# ------------------------------------------------------------------------------ directed rings
def _ring_crossings(n: int, w: float, T: float, max_scale: float) -> list[tuple[float, float]]:
    """(scale, omega) of every crossing of the first-order directed ring (module docstring)."""
    out = []
    for j in range(1, n):
        c = w * (1 - np.exp(2j * np.pi * j / n))
        omega, phi = abs(c), np.angle(c)
        m = 0
        while (np.pi / 2 + phi + 2 * np.pi * m) / omega / T <= max_scale:
            t = (np.pi / 2 + phi + 2 * np.pi * m) / omega
            if t > 0:
                out.append((t / T, omega))
            m += 1
    return sorted(out)


def _ring_lambert_roots(n: int, w: float, T: float, branches=range(-3, 3)) -> np.ndarray:
    c = w * (1 - np.exp(2j * np.pi * np.arange(1, n) / n))
    return np.concatenate([lambertw(-c * T, k) / T for k in branches])


@pytest.mark.parametrize("n", [3, 5, 6, 8])
def test_directed_ring_against_lambert_w(n):
    w, T, max_scale = 1.3, 0.4, 12.0
    net = generators.ring(n, w=w, delay=T)
    res = delay_margin(closed_loop(net, "first-order"), max_scale=max_scale, verify=False)
    ref = _ring_crossings(n, w, T, max_scale)
    got = [(c.scale, c.frequency) for c in res.crossings for _ in range(c.multiplicity)]
    assert len(got) == len(ref)
    for (s, om), (s_ref, om_ref) in zip(got, ref):
        assert abs(s - s_ref) <= CLOSED_FORM_RTOL * s_ref and abs(om - om_ref) <= CLOSED_FORM_RTOL * om_ref
    assert all(c.count_change == 2 * c.multiplicity for c in res.crossings)   # every crossing destabilises
    s_star = res.delay_scale_margin
    assert s_star == pytest.approx(ref[0][0], rel=CLOSED_FORM_RTOL)
    # the Lambert-W roots put a root on the axis at s* and move the rightmost across it
    at = _ring_lambert_roots(n, w, s_star * T)
    assert np.min(np.abs(at - 1j * res.crossing_frequency)) <= 1e-9 * res.crossing_frequency
    assert _ring_lambert_roots(n, w, (1 - 1e-4) * s_star * T).real.max() < 0
    assert _ring_lambert_roots(n, w, (1 + 1e-4) * s_star * T).real.max() > 0


def test_the_crossing_search_fits_its_batches_to_the_memory_budget(monkeypatch):
    """A budget below even one phase per batch refuses the dense search before its first N x N
    matrix, with the size (10^5 agents asked for 447 GiB of B(theta) and ended 'out of memory');
    a budget for a few phases at a time gives the crossings the 256-phase batches give."""
    from delaycons.analysis.margins import CROSSING_MATRICES, CROSSING_MATRICES_PER_THETA
    from delaycons.limits import MemoryLimitExceeded
    net = Network.from_edges(3, [(1, 3, 1.0, 1.0, 0.5), (2, 1, 1.0, 1.0, 0.7), (3, 2, 1.0, 1.0, 1.1)], dof=1)
    cl = closed_loop(net, make_protocol("first-order"))
    whole = imaginary_axis_crossings(cl.system, max_scale=10.0, zero_multiplicity=cl.structural_zeros)
    matrix = 16 * cl.system.size ** 2
    monkeypatch.setenv("DELAYCONS_MEMORY_LIMIT", str((CROSSING_MATRICES + 3 * CROSSING_MATRICES_PER_THETA) * matrix))
    batched = imaginary_axis_crossings(cl.system, max_scale=10.0, zero_multiplicity=cl.structural_zeros)
    assert batched.samples == whole.samples and batched.crossings == whole.crossings
    monkeypatch.setenv("DELAYCONS_MEMORY_LIMIT", str(CROSSING_MATRICES * matrix))
    with pytest.raises(MemoryLimitExceeded, match=r"the crossing search's dense 3 x 3 eigenproblems need [0-9.e-]+ "
                                                  r"GiB, more than the [0-9.e-]+ GiB allowed"):
        imaginary_axis_crossings(cl.system, max_scale=10.0, zero_multiplicity=cl.structural_zeros)


# ------------------------------------------------------------------------------ heterogeneous
@pytest.mark.parametrize("kind,beta,seed", [("first-order", None, 1), ("second-order", 1.0, 2),
                                            ("second-order", 3.0, 3)])
def test_heterogeneous_digraph_against_rightmost_roots(kind, beta, seed):
    net = generators.random_digraph(10, degree=2, delay=(0.1, 1.0), rng=np.random.default_rng(seed))
    proto = make_protocol(kind) if beta is None else make_protocol(kind, beta=beta)
    cl = closed_loop(net, proto)
    res = delay_margin(cl, max_scale=3.0, verify=False)
    assert res.stable_at_zero and res.delay_scale_margin is not None and res.margin_seconds is None
    s_star, om = res.delay_scale_margin, res.crossing_frequency
    before = rightmost_roots(scaled(cl.system, s_star * (1 - 1e-4)), k=6)
    after = rightmost_roots(scaled(cl.system, s_star * (1 + 1e-4)), k=6)
    assert before.spectral_abscissa < 0 < after.spectral_abscissa
    near = after.roots[np.argmin(np.abs(after.roots - 1j * om))]
    # the root that crossed is the one moving as dp/ds predicts (first order in the step)
    rate = res.crossings[0].rates[0]
    assert abs(near - (1j * om + 1e-4 * s_star * rate)) <= 1e-6 * max(1.0, om)
    # M(j omega*; s*) is singular to rounding
    sv = np.linalg.svd(scaled(cl.system, s_star).matrix(1j * om), compute_uv=False)
    assert sv[-1] <= 1e-10 * sv[0]



def test_sweep_refines_a_step_whose_track_is_given_an_upper_half_plane_eigenvalue():
    """A fast eigenvalue of B(theta) (|dmu/dtheta| ~ 700 near theta = 38.6) in the lower half-plane
    was assigned, over one unrefined step, the end value of another track in the upper half-plane;
    the step was not subdivided because only the track's start and its alternative were asked
    whether they may cross, and Brent then refined across the jump between the two eigenvalues
    (a CrossingRefinementError at omega < 0 on a valid network). Found by a seeded scenario
    generator: four double integrators, the second-order law with beta = 2.3645, two leader links."""
    net = Network.from_edges(4, [(1, 2, 0.0941, 0.0941, 17.0072), (2, 1, 0.0941, 0.0941, 13.1504),
                                 (2, 3, 20.1801, 20.1801, 16.9183), (3, 1, 1.3686, 1.3686, 13.9467),
                                 (3, 2, 20.1801, 20.1801, 0.734), (3, 4, 0.1434, 0.1434, 1.8075)],
                             leader=make_leader([0.0], [1.0], [3, 4], [1.0295, 42.9876], [1.0295, 42.9876],
                                                [1.9905, 7.5909]))
    cl = closed_loop(net, make_protocol("second-order", beta=2.3645))
    search = imaginary_axis_crossings(cl.system, max_scale=8.0, zero_multiplicity=cl.structural_zeros)
    first = search.crossings[0]
    # every crossing refined to a singular M(j omega; s) (Crossing.residual), at omega > 0
    assert all(c.frequency > 0 for c in search.crossings)
    assert max(c.residual for c in search.crossings) <= 1e-9
    # the first one is a loss of consensus: the rightmost roots change side there
    before = rightmost_roots(scaled(cl.system, first.scale * (1 - 1e-3)), k=6)
    after = rightmost_roots(scaled(cl.system, first.scale * (1 + 1e-3)), k=6)
    assert first.count_change > 0 and before.spectral_abscissa < 0 < after.spectral_abscissa

def _oscillator_crossings(zeta: float, k: float, max_scale: float) -> list[tuple[float, float, int]]:
    """(tau, omega, count change) of every crossing of p^2 + 2 zeta p + 1 + k e^{-p tau} = 0
    (delay tau = scale, Cooke & Grossman, J. Math. Anal. Appl. 86 (1982) 592-627): on the axis
    (1 - w^2)^2 + 4 zeta^2 w^2 = k^2, so w^2 = 1 - 2 zeta^2 +- sqrt((1 - 2 zeta^2)^2 - 1 + k^2),
    and e^{-j w tau} = -(1 - w^2 + 2 j zeta w) / k; the larger w destabilises, the smaller one
    stabilises."""
    root = np.sqrt((1 - 2 * zeta**2) ** 2 - 1 + k**2)
    out = []
    for w2, change in ((1 - 2 * zeta**2 + root, 2), (1 - 2 * zeta**2 - root, -2)):
        w = np.sqrt(w2)
        phase = np.mod(-np.angle(-(1 - w2 + 2j * zeta * w) / k), 2 * np.pi)     # w tau mod 2 pi
        m = 0
        while (phase + 2 * np.pi * m) / w <= max_scale:
            out.append(((phase + 2 * np.pi * m) / w, w, change))
            m += 1
    return sorted(out)


def test_stability_switches_of_a_delayed_oscillator():
    """x'' + 2 zeta x' + x = -k x(t - s): consensus-free, but the margin machinery is generic and
    this is the classical case where stability is lost, regained and lost again."""
    from delaycons.analysis.system import DelaySystem
    zeta, k, max_scale = 0.05, 0.3, 40.0
    system = DelaySystem.from_matrices([[0.0, 1.0], [-1.0, -2 * zeta]], [(1.0, [[0.0, 0.0], [-k, 0.0]])],
                                       zero_multiplicity=0)
    res = delay_margin(system, max_scale=max_scale, verify=True)
    ref = _oscillator_crossings(zeta, k, max_scale)
    assert len(res.crossings) == len(ref)
    for c, (tau, w, change) in zip(res.crossings, ref):
        assert abs(c.scale - tau) <= CLOSED_FORM_RTOL * tau and abs(c.frequency - w) <= CLOSED_FORM_RTOL * w
        assert c.count_change == change
    assert len(res.stable_intervals) >= 3                    # stability comes back twice
    edges = (0.0,) + res.breakpoints + (max_scale,)
    zero = [(edges[j], min(edges[j + 1], max_scale)) for j, c in enumerate(res.unstable_counts) if c == 0]
    assert [tuple(i) for i in res.stable_intervals] == zero
    assert all(v.passed for v in res.verification) and len(res.verification) >= 4


def test_json_keys_and_nominal_status():
    net = generators.path(4, undirected=True, w=1.0, delay=0.5)
    res = delay_margin(closed_loop(net, "first-order"), verify=False)
    data = res.to_dict()
    for key in ("protocol", "delay_independent", "delay_scale_margin", "margin_seconds", "crossing_frequency",
                "stable_at_zero", "stable_intervals", "method"):
        assert key in data
    lam_max = 2 + np.sqrt(2)                                  # path P4: 2 - 2 cos(k pi / 4)
    assert res.consensus_at_nominal == (0.5 < np.pi / (2 * lam_max))
    assert isinstance(res, DelayMargin) and res.stable_at(0.5 * res.delay_scale_margin)
    assert not res.stable_at(1.01 * res.delay_scale_margin)


# ------------------------------------------------------------------------------ time domain
def _integrate(a0: np.ndarray, a1: np.ndarray, tau: float, x0: np.ndarray, horizon: float):
    """x' = A0 x + A1 x(t - tau), x = x0 for t <= 0, by the method of steps with DOP853 (rtol
    1e-10): on [k tau, (k + 1) tau] the delayed term is the previous interval's dense output."""
    pieces = []
    t0, xs = 0.0, x0.astype(float)
    hist = lambda t: x0  # noqa: E731
    samples_t, samples_x = [0.0], [x0.copy()]
    while t0 < horizon:
        t1 = min(t0 + tau, horizon)
        prev = hist

        def rhs(t, x, prev=prev, t0=t0):
            return a0 @ x + a1 @ prev(t - tau)
        sol = solve_ivp(rhs, (t0, t1), xs, method="DOP853", rtol=1e-10, atol=1e-12, dense_output=True)
        pieces.append(sol)
        dense = sol.sol
        hist = (lambda t, dense=dense, prev=prev, t0=t0: dense(t) if t >= t0 else prev(t))
        grid = np.linspace(t0, t1, 9)[1:]
        samples_t.extend(grid)
        samples_x.extend(dense(g) for g in grid)
        t0, xs = t1, sol.y[:, -1]
    return np.asarray(samples_t), np.asarray(samples_x)


@pytest.mark.parametrize("kind", ["first-order", "second-order"])
def test_time_domain_decays_below_and_grows_above_the_margin(kind):
    net = generators.path(4, undirected=True, w=1.0, delay=0.5)
    proto = make_protocol(kind) if kind == "first-order" else make_protocol(kind, beta=1.0)
    cl = closed_loop(net, proto)
    res = delay_margin(cl, verify=False)
    s_star = res.delay_scale_margin
    (tau, a1), = cl.system.delayed_matrices()
    a0 = cl.system.a0.toarray()
    rng = np.random.default_rng(4)
    x0 = rng.standard_normal(cl.system.size)
    n = net.n
    for factor, grows in ((0.9, False), (1.1, True)):
        s = s_star * factor
        alpha = rightmost_roots(scaled(cl.system, s), k=4).spectral_abscissa
        assert (alpha > 0) == grows
        # long enough for the rightmost mode to change the envelope by e^6
        horizon = 6.0 / abs(alpha)
        t, x = _integrate(a0, a1.toarray(), tau * s, x0, horizon)
        pos = x[:, :n]
        spread = np.abs(pos - pos.mean(axis=1, keepdims=True)).max(axis=1)   # disagreement
        early = spread[t <= horizon / 3].max()
        late = spread[t >= 2 * horizon / 3].max()
        # the envelope follows e^{alpha t}: over the last third against the first it changes by
        # about e^{alpha horizon / 3} = e^{+-2}; e^{+-1} leaves room for the other modes' transient
        if grows:
            assert late > np.e * early
        else:
            assert late < early / np.e


@pytest.mark.parametrize("delays", [(0.5, 0.5, 0.5), (0.5, 0.7, 1.1)])
def test_a_scale_range_beyond_any_sweep_is_refused_before_the_work(delays):
    # commensurate delays: the crossings' periodic copies; distinct ones: the sweep length. Both
    # grow with max_scale and filled the memory at 1e308; now a ValueError says why, at once
    net = Network.from_edges(3, [(1, 3, 1.0, 1.0, delays[0]), (2, 1, 1.0, 1.0, delays[1]), (3, 2, 1.0, 1.0, delays[2])],
                             dof=1)
    cl = closed_loop(net, make_protocol("first-order"))
    for huge in (1e308, 1e12):
        with pytest.raises(ValueError, match="ask for a smaller scale range"):
            imaginary_axis_crossings(cl.system, max_scale=huge, zero_multiplicity=cl.structural_zeros)
    assert imaginary_axis_crossings(cl.system, max_scale=10.0, zero_multiplicity=cl.structural_zeros).crossings


def test_a_pick_jumping_between_eigenvalues_is_not_a_crossing():
    # the paper's graph under the second-order law at beta = 0.9448: near theta = 2.356 the
    # Hermite model of a track lay between a repeated pair at Re 0.26 and an eigenvalue left of
    # the axis, so its pick changed sign by jumping between them, and the refinement raised
    # CrossingRefinementError (a chart over beta 0.1..5 failed with it). Followed continuously
    # no eigenvalue crosses there; the margin agrees with rightmost_roots either side of it
    from delaycons.reports.load import builtin_path, load_scenario
    sc = load_scenario(builtin_path("paper-leaderless"))
    loop = make_protocol("second-order", beta=0.9448275862068966).closed_loop(sc.network, leader=False)
    margin = delay_margin(loop)
    s = margin.delay_scale_margin
    assert all(v.expected == v.found for v in margin.verification)
    below = rightmost_roots(scaled(loop.system, s * (1 - 1e-3)), k=8).spectral_abscissa
    above = rightmost_roots(scaled(loop.system, s * (1 + 1e-3)), k=8).spectral_abscissa
    assert below < 0 < above


#: Directed chains 1 -> 2 -> ... -> n with one weight and one delay, and the same chain hung from a
#: leader (0 -> 1 -> ... -> n). M(p) is block lower triangular with identical diagonal blocks, so
#: B(theta) has one eigenvalue of multiplicity n - 1 (n with the leader) in a single Jordan block.
CHAINS = [("first-order", 4, False, None), ("first-order", 6, True, None), ("second-order", 3, False, 1.0),
          ("second-order", 5, False, 4.48), ("second-order", 4, True, 0.7)]


@pytest.mark.parametrize("kind,n,leader,beta", CHAINS, ids=[f"{c[0]}-{c[1]}{'-leader' if c[2] else ''}"
                                                           for c in CHAINS])
def test_chain_of_identical_links_against_the_one_link_closed_form(kind, n, leader, beta):
    """Every block of the chain is one agent following one neighbour: p + w e^{-pT} = 0 (first
    order; stable iff w T < pi/2, the classical delayed integrator, crossing at omega = w) or
    p^2 + w (1 + beta p) e^{-pT} = 0 (the Yu-Chen-Cao condition with mu = w). All the blocks cross
    together, so the margin is that closed form and the count just beyond it is two per block. The
    eigenvalue of B(theta) is defective there: computed on the whole B(theta) it splits by
    eps^(1/m) and the crossings came apart (first-order chain of four: s* = 1.5707912 instead of
    pi/2, then a verification failure; second-order chain of five: 9e-5 off)."""
    w, T = 1.7, 0.6
    lead = make_leader([0.0], [1.0], [1], [w], [w], [T]) if leader else None
    net = generators.path(n, w=w, delay=T, leader=lead)
    protocol = make_protocol(kind) if beta is None else make_protocol(kind, beta=beta)
    res = delay_margin(closed_loop(net, protocol), max_scale=10.0)        # verified
    if kind == "first-order":
        want, omega = np.pi / (2 * w * T), w
    else:
        omega = np.sqrt((beta**2 * w**2 + np.sqrt(beta**4 * w**4 + 4 * w**2)) / 2)
        want = np.arctan(beta * omega) / omega / T
    blocks = n if leader else n - 1
    assert abs(res.delay_scale_margin - want) <= CLOSED_FORM_RTOL * want
    assert abs(res.crossing_frequency - omega) <= CLOSED_FORM_RTOL * omega
    assert res.stable_intervals[0] == (0.0, res.delay_scale_margin)
    assert res.unstable_counts[:2] == (0, 2 * blocks)
