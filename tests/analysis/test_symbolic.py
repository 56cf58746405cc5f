"""Exact checks of analysis.symbolic: M(p), det M(p), G(p) and the derivation of Theorem 1's limit."""
import numpy as np
import pytest
import sympy as sp

from delaycons.analysis.frequency import limit_sweep
from delaycons.analysis.graph import check_network
from delaycons.analysis.network import Network, make_leader
from delaycons.analysis.symbolic import P, derived_limit, observer_vbar_exact, symbolic_model


from delaycons.analysis.generators import ring, rooted_digraph


def test_ring_limit_is_closed_form():
    # directed ring: gamma = 1/n, sigma_S = 1/(1 + n (1/n) w T) = 1/(1 + w T); w = 0.8, T = 0.3 -> 25/31
    net = ring(5, w=0.8, b=1.5, delay=0.3, dof=2)
    d = derived_limit(net)
    sigma = sp.Rational(25, 31)
    assert d.sigma == sigma
    assert d.gamma == sp.ones(1, 5) / 5
    assert d.limit == sigma * sp.ones(5, 5) / 5
    assert d.zero_root_simple and d.adj_is_rank_one_1_gammaT and d.det_derivative_matches
    assert d.limit_matches_formula and d.graph_agrees
    # c = product of the nonzero eigenvalues of L = w (1 - zeta_k), k = 1..4: n w^(n-1) (Lagrange)
    assert d.c == 5 * sp.Rational(4, 5) ** 4


def test_ring_det_is_closed_form():
    # det((p + w) I - w e^{-Tp} S) for the cyclic shift S: (p + w)^n - w^n e^{-nTp}
    m = symbolic_model(ring(4, w=1.0, b=1.5, delay=0.5, dof=2))
    assert sp.simplify(m.det - ((P + 1) ** 4 - sp.exp(-2 * P))) == 0


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_random_rooted_digraph_derivation(seed):
    net = rooted_digraph(seed)
    d = derived_limit(net)
    assert d.zero_root_simple
    assert d.adj_is_rank_one_1_gammaT
    assert d.det_derivative_matches is True
    assert d.limit_matches_formula
    assert d.graph_agrees, (d.graph_difference, d.graph_tolerance)
    # gamma vanishes exactly off the root group {1, 2, 3} (Lemma 1, item 3)
    assert all(g == 0 for g in d.gamma[3:]) and all(g > 0 for g in d.gamma[:3])
    # symbolic limit == the numeric sweep's Neville extrapolation (its estimate is < 1e-12)
    sweep = limit_sweep(net)
    exact = np.array(d.limit.evalf(20), dtype=float)
    assert np.max(np.abs(sweep.limit_extrapolated - exact)) <= 1e-8
    assert np.max(np.abs(sweep.reference - exact)) <= 1e-8


def test_symbols_three_agents_hand_derivation():
    # roots {1, 2} (1 <-> 2), agent 3 receives from 1. gamma^T L = 0 on the roots gives
    # gamma = (w21, w12, 0) / (w12 + w21), so sigma = (w12 + w21) / (w12 + w21 + w12 w21 (T12 + T21)).
    net = Network.from_edges(3, [(1, 2, 0.5, 1.0, 0.2), (2, 1, 1.5, 1.0, 0.7), (3, 1, 2.0, 1.0, 0.4)])
    d = derived_limit(net, exact=False)
    w12, w21 = sp.Symbol("w_{1,2}", positive=True), sp.Symbol("w_{2,1}", positive=True)
    T12, T21 = sp.Symbol("T_{1,2}", positive=True), sp.Symbol("T_{2,1}", positive=True)
    assert sp.simplify(d.gamma - sp.Matrix([[w21, w12, 0]]) / (w12 + w21)) == sp.zeros(1, 3)
    assert sp.simplify(d.sigma - (w12 + w21) / (w12 + w21 + w12 * w21 * (T12 + T21))) == 0
    assert d.adj_is_rank_one_1_gammaT and d.det_derivative_matches and d.limit_matches_formula
    assert d.graph_agrees
    # substituting the numbers gives the exact=True derivation
    num = derived_limit(net)
    assert (d.limit.subs(d.values).applyfunc(sp.nsimplify) - num.limit) == sp.zeros(3, 3)


def test_symbols_four_agent_model():
    net = Network.from_edges(4, [(1, 2, 1.0, 1.0, 0.1), (2, 1, 1.0, 1.0, 0.2), (3, 2, 1.0, 1.0, 0.3),
                                 (4, 3, 1.0, 1.0, 0.4), (4, 1, 1.0, 1.0, 0.5)])
    m = symbolic_model(net, exact=False)
    d = derived_limit(net, exact=False)
    # M'(0) of the derivation is sympy's derivative of M(p) at 0
    assert sp.simplify(d.M1 - sp.diff(m.M, P).subs(P, 0)) == sp.zeros(4, 4)
    assert d.adj_is_rank_one_1_gammaT and d.det_derivative_matches and d.limit_matches_formula
    assert set(m.latex) == {"G", "det", "limit", "limit_note"}


def test_G_times_M_is_identity():
    net = rooted_digraph(5, n=3, roots=2)
    m = symbolic_model(net)
    assert sp.simplify(m.G * m.M - sp.eye(3)) == sp.zeros(3, 3)


def test_large_network_skips_full_inverse_and_det_check():
    net = ring(9, w=1.0, b=1.0, delay=0.25, dof=2)
    m = symbolic_model(net, max_full_inverse=6)
    assert m.G is None and "max_full_inverse" in m.G_note and "M" in m.latex and "G" not in m.latex
    d = derived_limit(net)
    assert d.det_derivative_matches is None and "max_det_check" in d.det_check_note
    assert d.limit == sp.Rational(4, 5) * sp.ones(9, 9) / 9  # sigma = 1/(1 + 1/4)


def test_no_spanning_tree_reports_nonsimple_zero_root():
    # agents 1 and 2 both only send: two source groups, rank L = 1 = n - 2
    net = Network.from_edges(3, [(3, 1, 1.0, 1.0, 0.5), (3, 2, 1.0, 1.0, 0.2)])
    d = derived_limit(net)
    assert d.adj_M0 == sp.zeros(3, 3) and d.det_derivative == 0 and d.c == 0
    assert d.limit is None and d.gamma is None and not d.zero_root_simple
    assert not d.limit_matches_formula and "not simple" in d.note


def test_observer_vbar_paper_scenario():
    from delaycons.reports.load import load_scenario
    sc = load_scenario("simulation/data/paper_leaderless.yaml")
    o = observer_vbar_exact(sc.network, sc.qdot0)
    # the reconstructed scenario's eq. (5) value, v̄ = [3/7, -2/7] (paper Section V)
    assert o.vbar == sp.Matrix([[sp.Rational(3, 7), sp.Rational(-2, 7)]])
    assert o.consensus and o.matches_exact and o.agrees


@pytest.mark.parametrize("seed", [3, 4])
def test_observer_vbar_random(seed):
    net = rooted_digraph(seed)
    q = np.round(np.random.default_rng(seed).uniform(-2, 2, (6, 2)), 2)
    o = observer_vbar_exact(net, q)
    assert o.consensus and o.matches_exact
    ref = check_network(net, q).vbar
    assert np.max(np.abs(np.array(o.vbar.evalf(20), dtype=float).ravel() - ref)) <= o.tolerance


def test_leader_limit_is_zero_and_v_goes_to_leader_velocity():
    leader = make_leader([0.5, 0.5], [1.5, 2.0], [1, 3], [1.0, 0.5], [1.5, 0.25], [0.5, 0.3])
    net = ring(4, w=1.0, b=1.5, delay=0.5, dof=2, leader=leader)
    d = derived_limit(net, leader=True)
    assert d.det_M0 != 0 and d.limit == sp.zeros(4, 4) and d.limit_matches_formula
    o = observer_vbar_exact(net, np.arange(8.0).reshape(4, 2), leader=True)
    # Corollary 1: v -> q̇_L for every agent
    assert o.final_velocity == sp.ones(4, 1) * sp.Matrix([[sp.Rational(3, 2), 2]])
    assert o.matches_exact and o.agrees


def test_leader_not_reaching_everyone():
    # leader reaches agent 1 only, and agent 1 receives from 2 but nobody receives from 1
    leader = make_leader([0.0], [1.0], [1], [1.0], [1.0], [0.5])
    net = Network.from_edges(2, [(1, 2, 1.0, 1.0, 0.5)], leader=leader)
    d = derived_limit(net, leader=True)
    assert d.det_M0 == 0 and d.limit is None
    with pytest.raises(ValueError, match="does not reach"):
        observer_vbar_exact(net, [[0.0], [1.0]], leader=True)


def test_adjugate_and_determinant_through_integers_equal_sympys_own():
    # the derivation clears the denominators of a rational matrix and works over ZZ: against
    # sympy's Matrix.adjugate and Matrix.det on rational, integer, singular and symbolic matrices
    import sympy as sp
    from delaycons.analysis.symbolic import _adjugate, _det
    rng = np.random.default_rng(2)
    a, b = sp.symbols("a b", positive=True)
    cases = [sp.Matrix(5, 5, lambda i, j: sp.Rational(int(rng.integers(-50, 50)), int(rng.integers(1, 40)))),
             sp.Matrix(4, 4, lambda i, j: int(rng.integers(-9, 9))),
             sp.Matrix([[sp.Rational(3, 10), -sp.Rational(3, 10)], [-sp.Rational(7, 4), sp.Rational(7, 4)]]),
             sp.Matrix([[a + 1, -a], [-b, b + sp.Rational(1, 2)]])]
    for m in cases:
        assert sp.simplify(_adjugate(m) - m.adjugate()) == sp.zeros(*m.shape)
        assert sp.simplify(_det(m) - m.det()) == 0


def test_expansion_terms_counts_the_permutations_of_the_pattern():
    # against brute force over every permutation, on random digraphs with and without a leader
    import itertools

    from delaycons.analysis.generators import random_digraph
    from delaycons.analysis.symbolic import expansion_terms
    rng = np.random.default_rng(9)
    for n in (1, 2, 4, 6):
        for degree in range(0, n):
            net = random_digraph(n, degree=degree, backbone=bool(rng.integers(2)), rng=rng)
            s = net.system("w")
            nonzero = np.eye(n, dtype=bool)
            nonzero[s.rows, s.cols] = True
            want = sum(all(nonzero[i, sigma[i]] for i in range(n)) for sigma in itertools.permutations(range(n)))
            assert expansion_terms(net, which="w") == want
            assert expansion_terms(net, which="b", leader=False) == want   # B has W's links
