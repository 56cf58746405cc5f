"""analysis.frequency against closed forms (ring), exact sympy limits and the Lambert-W ring roots."""
import numpy as np
import pytest
import sympy as sp

from delaycons.analysis.graph import check_network
from delaycons.analysis.network import Network, make_leader
from delaycons.analysis.frequency import (frequency_response, limit_sweep, pade_crosscheck,
                                vbar_from_frequency)
from delaycons.analysis.symbolic import P, derived_limit, observer_vbar_exact, symbolic_model


from delaycons.analysis.generators import ring, ring_roots, rooted_digraph


def test_frequency_response_matches_ring_closed_form():
    # circulant: G_11(p) = (p + w)^{n-1} / ((p + w)^n - w^n e^{-nTp}) for the ring
    n, w, T = 4, 1.0, 0.5
    omega = np.logspace(-3, 2, 50)
    frd = frequency_response(ring(n, w=w, b=1.5, delay=T, dof=2), omega=omega)
    assert (frd.noutputs, frd.ninputs) == (n, n)
    p = 1j * omega
    g11 = (p + w) ** (n - 1) / ((p + w) ** n - w ** n * np.exp(-n * T * p))
    # rounding of an n x n inverse: a few eps times the condition number ~ 1/(sigma w) at low w
    assert np.max(np.abs(frd.frdata[0, 0] - g11) / np.abs(g11)) <= 1e3 * np.finfo(float).eps / omega[0]


def test_frequency_response_matches_sympy_G():
    net = rooted_digraph(7, n=3, roots=2)
    m = symbolic_model(net)
    G = sp.lambdify(P, m.G, "numpy")
    omega = np.array([0.01, 0.3, 2.0, 40.0])
    frd = frequency_response(net, omega=omega)
    for k, wk in enumerate(omega):
        ref = np.array(G(1j * wk), dtype=complex)
        assert np.max(np.abs(frd.frdata[:, :, k] - ref)) <= 1e-12 * max(1.0, np.max(np.abs(ref)))


def test_ring_limit_sweep():
    n, w, T = 5, 0.8, 0.3
    s = limit_sweep(ring(n, w=w, b=1.5, delay=T, dof=2))
    sigma = 1.0 / (1.0 + w * T)  # closed form, gamma = 1/n
    assert s.sigma == pytest.approx(sigma, rel=1e-14)
    assert np.allclose(s.gamma, 1.0 / n, rtol=0, atol=1e-15)
    # O(w) error: the slope over the lowest decade is 1 up to the relative size of the next term
    assert abs(s.slope - 1.0) <= 10 * s.slope_omega[1]
    assert s.error_extrapolated <= 1e-8
    assert s.extrapolation_estimate <= 1e-12 * max(1.0, np.abs(s.limit_extrapolated).max())
    assert np.max(np.abs(s.limit_extrapolated - sigma / n)) <= 1e-8


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("which", ["w", "b"])
def test_random_digraph_sweep_vs_exact(seed, which):
    net = rooted_digraph(seed)
    s = limit_sweep(net, which=which)
    exact = np.array(derived_limit(net, which=which, max_det_check=0).limit.evalf(20), dtype=float)
    assert np.max(np.abs(s.limit_extrapolated - exact)) <= 1e-8
    assert s.error_extrapolated <= 1e-8
    assert abs(s.slope - 1.0) <= 10 * s.slope_omega[1]
    assert s.error_smallest < s.error[-1]


def test_vbar_from_frequency_paper_and_random():
    from delaycons.reports.load import load_scenario
    sc = load_scenario("simulation/data/paper_leaderless.yaml")
    v = vbar_from_frequency(sc.network, sc.qdot0)
    assert np.max(np.abs(v.final_velocity - np.array([3 / 7, -2 / 7]))) <= 1e-8  # eq. (5), paper scenario
    assert v.agrees and v.spread <= 1e-8
    for seed in (3, 4):
        net = rooted_digraph(seed)
        q = np.round(np.random.default_rng(seed).uniform(-2, 2, (6, 2)), 2)
        v = vbar_from_frequency(net, q)
        exact = np.array(observer_vbar_exact(net, q).vbar.evalf(20), dtype=float).ravel()
        assert v.agrees
        assert np.max(np.abs(v.vbar - exact)) <= 1e-8
        assert np.max(np.abs(v.reference - check_network(net, q).vbar)) == 0


def test_leader_limit_and_velocity():
    leader = make_leader([0.5, 0.5], [1.5, 2.0], [1, 3], [1.0, 0.5], [1.5, 0.25], [0.5, 0.3])
    net = ring(4, w=1.0, b=1.5, delay=0.5, dof=2, leader=leader)
    s = limit_sweep(net, leader=True)
    assert s.sigma is None and np.all(s.reference == 0)
    assert s.error_extrapolated <= 1e-12  # grounded G(0) is finite: p G(p) = O(p), limit 0 exactly
    assert abs(s.slope - 1.0) <= 1e-2
    v = vbar_from_frequency(net, np.arange(8.0).reshape(4, 2), leader=True)
    assert v.agrees and np.max(np.abs(v.final_velocity - np.array([1.5, 2.0]))) <= 1e-8  # Corollary 1


def test_no_spanning_tree_is_refused():
    net = Network.from_edges(3, [(3, 1, 1.0, 1.0, 0.5), (3, 2, 1.0, 1.0, 0.2)])
    with pytest.raises(ValueError, match="spanning tree"):
        limit_sweep(net)


def test_pade_converges_to_lambert_roots():
    n, w, T = 4, 1.0, 0.5
    ref = ring_roots(n, w, T, branches=range(-3, 3))
    ref = ref[np.abs(ref) > 1e-9]
    ref = ref[np.argsort(-ref.real)][:6]  # the six rightmost nonzero roots
    pc = pade_crosscheck(ring(n, w=w, b=1.5, delay=T, dof=2), reference_roots=ref)
    assert np.all(np.diff(pc.errors[:6]) < 0)  # orders 1..6 improve monotonically
    # Padé [N/N] of e^{-x} errs by ~ (N!)^2 / ((2N)! (2N+1)!) |x|^{2N+1}; at N = 10, |x| = T|p| <= 3.3
    # that is ~1e-14, so order 10 must put every reference root within 1e-8
    assert pc.errors[-1] <= 1e-8 and pc.best_order >= 8
    assert np.all(pc.max_real_nonzero < 0)
    assert list(pc.num_states) == [n + n * k for k in pc.orders]


def test_pade_leader_grounded_ring():
    # every agent grounded by g: the grounded ring's roots shift by -g inside the Lambert-W form
    n, w, T, g = 3, 1.0, 0.4, 0.5
    leader = make_leader([0.0, 0.0], [1.0, 0.0], [1, 2, 3], [g] * 3, [g] * 3, [0.2] * 3)
    net = ring(n, w=w, b=1.0, delay=T, dof=2, leader=leader)
    ref = ring_roots(n, w, T, ground=g, branches=range(-3, 3))
    ref = ref[np.argsort(-ref.real)][:4]
    pc = pade_crosscheck(net, reference_roots=ref, leader=True, orders=(1, 2, 3, 4, 6))
    assert np.all(np.diff(pc.errors) < 0) and pc.errors[-1] <= 1e-6
    # no zero root with the leader: every pole of every model is strictly stable
    assert all(np.max(poles.real) < 0 for poles in pc.poles)


def eight_agent_network() -> Network:
    """Edges (to <- from: w, b, T) of a digraph whose W limit sat just above the old Neville
    target (1e-12) at its rounding floor (~2e-12)."""
    edges = [(1, 2, 1.0, 0.4, 0.3), (2, 3, 0.6, 1.3, 0.75), (3, 1, 1.4, 0.9, 1.2), (4, 3, 0.8, 1.0, 0.45),
             (4, 5, 1.1, 0.6, 0.2), (5, 4, 0.9, 0.2, 2.5), (6, 5, 0.5, 1.7, 0.6), (6, 8, 1.0, 1.0, 0.35),
             (7, 6, 2.0, 0.5, 1.0), (8, 7, 0.3, 0.8, 3.0), (7, 1, 0.7, 1.2, 0.15)]
    return Network.from_edges(8, edges, dof=2)


@pytest.mark.parametrize("which", ["w", "b"])
def test_extrapolation_stops_at_the_rounding_floor(which):
    # halving w0 below the floor makes the estimate grow (M(jw) has cond ~ 1/w); the best estimate
    # is kept and compared with the claim's tolerance, against the exact sympy limit
    net = eight_agent_network()
    s = limit_sweep(net, which=which)
    exact = np.array(derived_limit(net, which=which, max_det_check=0).limit.evalf(20), dtype=float)
    assert np.max(np.abs(s.limit_extrapolated - exact)) <= 1e-10
    assert s.error_extrapolated <= 1e-8
    # the error estimate is honest: within a factor 10 of the true error or below 1e-11
    true_err = np.max(np.abs(s.limit_extrapolated - exact))
    assert true_err <= max(10 * s.extrapolation_estimate, 1e-11)


def test_extrapolation_fails_only_below_the_achievable_floor():
    from delaycons.analysis.frequency import ExtrapolationFailed
    net = eight_agent_network()
    s = limit_sweep(net, which="w")
    assert s.extrapolation_method == "neville"
    # asked for ten times better than Neville's best, the circle's mean answers, to the exact limit
    tight = limit_sweep(net, which="w", rtol=1e-16, require=0.1 * s.extrapolation_estimate)
    assert tight.extrapolation_method == "circle"
    exact = np.array(derived_limit(net, which="w", max_det_check=0).limit.evalf(20), dtype=float)
    assert np.max(np.abs(tight.limit_extrapolated - exact)) <= 0.1 * s.extrapolation_estimate
    # below what either reaches in double precision it is undecided
    with pytest.raises(ExtrapolationFailed):
        limit_sweep(net, which="w", rtol=1e-16, require=1e-18)
    v = vbar_from_frequency(net, np.arange(16.0).reshape(8, 2))
    assert v.agrees


def test_grounded_limit_with_a_slow_root_is_extrapolated_below_the_rounding_floor():
    # agents heard only by the leader, one of them weakly: G = diag(1 / (p + w_i0)), whose
    # slowest pole -0.0057 is far above the rounding floor (~4e-5 rad/s for w_i0 up to 174).
    # The floor models M(jw) ~ singular near a zero root; grounded, M(0) is regular and the
    # rounding does not grow as w falls, so the extrapolation may go below it (it stopped there
    # before, INCONCLUSIVE at an estimate of 9e-7)
    w0 = [0.0057, 40.7, 174.0]
    leader = make_leader([0.0], [1.0], [1, 2, 3], w0, w0, [0.5] * 3)
    net = Network(n=3, dof=1, to=[], frm=[], w=[], b=[], delay=[], leader=leader)
    s = limit_sweep(net, which="w", leader=True)
    assert s.error_extrapolated <= 1e-12            # the limit is 0 (Corollary 1)
    assert s.extrapolation_omega[-1] < 4e-5


def slow_tree() -> Network:
    """A 9-agent tree (to <- from: w, b, T) whose weights run from 0.017 to 53 on 1-73 ms links:
    its W roots nearest 0 are -0.017, -0.028, against ||M(0)|| ~ 100."""
    edges = [(2, 1, 0.02831, 2.345, 0.0158), (3, 1, 0.04114, 0.1388, 0.001455), (4, 2, 0.2345, 0.04119, 0.002012),
             (5, 3, 0.1181, 0.0512, 0.07318), (6, 1, 10.89, 0.01546, 0.002064), (7, 2, 53.15, 1.819, 0.008063),
             (8, 4, 0.01711, 0.01777, 0.006901), (9, 7, 0.395, 0.2916, 0.001181)]
    return Network.from_edges(9, edges, dof=2)


def test_a_limit_neville_cannot_reach_is_the_mean_on_a_circle(monkeypatch):
    # near the zero root the nodes on the axis must come within a fraction of the slow roots'
    # distance, where M(jw)'s rounding, grown by Neville's corrections, stayed at 1.3e-8 > 1e-8
    # (INCONCLUSIVE). Inside the circle a count found free of other roots, Cauchy's mean of p G(p)
    # meets the exact sympy limit
    from delaycons.analysis import frequency
    net = slow_tree()
    s = limit_sweep(net, which="w")
    assert s.extrapolation_method == "circle"
    exact = np.array(derived_limit(net, which="w", max_det_check=0).limit.evalf(20), dtype=float)
    assert np.max(np.abs(s.limit_extrapolated - exact)) <= 1e-12
    assert s.error_extrapolated <= 1e-12
    assert s.extrapolation_estimate <= 1e-10
    qdot0 = np.arange(18.0).reshape(9, 2) / 10
    v = vbar_from_frequency(net, qdot0)
    exact_v = np.array(observer_vbar_exact(net, qdot0).final_velocity.evalf(20), dtype=float)
    assert v.agrees and np.allclose(v.final_velocity, exact_v, atol=1e-10)
    # analyze judged the positions' limit INCONCLUSIVE (exit status 1 on a network that meets the conditions)
    from delaycons.analysis.summary import analyze_network
    summary = analyze_network(net, qdot0, k=4, symbolic=False, pade=False)
    judged = {c.claim: c for c in summary.claims if c.path == "frequency"}
    assert {c.verdict.name for c in judged.values()} == {"PASS"}
    assert "circle" in judged["lim jw G(jw) = sigma 1 gamma_w^T (G(p), positions)"].method
    # without the circle the axis alone cannot decide it
    monkeypatch.setattr(frequency, "_circle_mean", lambda fun, rho: (np.zeros((9, 9)), np.inf, np.array([rho])))
    with pytest.raises(frequency.ExtrapolationFailed):
        limit_sweep(net, which="w")


def test_a_grounded_limit_beside_a_slow_root_is_the_mean_on_a_circle():
    # a bidirectional path of 5 agents with links of 0.001-1.7 and the leader on agent 1 at 0.089:
    # the grounded W has a root at -5.2e-7, and Neville's best was 1e-7 (INCONCLUSIVE); the limit
    # of p G(p) is 0 (det M(0) != 0, Corollary 1)
    edges = [(1, 2, 1.465, 0.6257, 0.4267), (2, 1, 0.8444, 0.5014, 0.1101), (2, 3, 1.503, 0.2787, 0.0444),
             (3, 2, 0.001259, 6.491, 0.03954), (3, 4, 0.008926, 0.006323, 0.02398), (4, 3, 0.002161, 0.04096, 0.01733),
             (4, 5, 1.657, 0.5295, 0.1819), (5, 4, 0.1053, 2.804, 0.5774)]
    leader = make_leader([0.5, -0.5], [1.0, 0.5], [1], [0.0887], [1.0], [0.06518])
    net = Network.from_edges(5, edges, dof=2, leader=leader)
    s = limit_sweep(net, which="w", leader=True)
    assert s.extrapolation_method == "circle"
    assert s.error_extrapolated <= 1e-10


def test_a_root_below_the_rounding_floor_makes_the_limit_undecided_not_wrong():
    # star from agent 1 with b = 1, 1 and 1e54 (the last on a 1e-25 s link): det M_b = p (p + 1)^2
    # (p + 1e54 - ...), and ||M_b(0)|| = 1e54 puts the rounding floor near 4e39 rad/s, far above
    # the roots at -1, so no circle above the floor is free of nonzero roots. Neville on nodes
    # there converged (estimate 8e-9) to p G(p) of the fast part, at distance 1 from the exact
    # limit 1 gamma^T (gamma = e_1, sigma_v = 1: the root has no links in), and analyze said FAIL
    # to Theorem 1's limit and to eq. (5)
    from delaycons.analysis.frequency import ExtrapolationFailed
    from delaycons.analysis.summary import analyze_network
    net = Network.from_edges(4, [(2, 1, 1.0, 1.0, 1.0), (3, 1, 1.0, 1.0, 1.0), (4, 1, 1.0, 1e54, 1e-25)])
    with pytest.raises(ExtrapolationFailed, match="not trusted"):
        limit_sweep(net, which="b")
    summary = analyze_network(net, np.array([[1.0], [0.0], [0.0], [0.0]]), k=4, symbolic=False, pade=False)
    verdicts = {c.claim: c.verdict.name for c in summary.claims}
    assert "FAIL" not in verdicts.values(), verdicts
    assert verdicts["lim jw G(jw) = sigma 1 gamma_b^T (observer)"] == "INCONCLUSIVE"
    assert verdicts["v̄ of eq. (5)"] == "INCONCLUSIVE"
    # the positions' system (w = 1 on every link) keeps its certified radius and its PASS
    assert verdicts["lim jw G(jw) = sigma 1 gamma_w^T (G(p), positions)"] == "PASS"
