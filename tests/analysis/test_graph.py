"""Lemma 1 on random digraphs (hypothesis), spanning-tree witnesses, sigma and v̄ of eq. (5)."""
import networkx as nx
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from delaycons.analysis.graph import DENSE_EIGENVALUE_LIMIT, check_network, consensus_gamma, spanning_tree, vbar
from delaycons.analysis.network import Network, make_leader


@st.composite
def digraphs(draw, max_n=9):
    """Random weighted digraphs: any edge set (so with or without spanning trees, strongly
    connected or not), independent W and B weights and delays."""
    n = draw(st.integers(2, max_n))
    pairs = [(i, j) for i in range(n) for j in range(n) if i != j]
    chosen = draw(st.lists(st.sampled_from(pairs), unique=True, max_size=len(pairs)))
    pos = st.floats(0.1, 5.0)
    w = [draw(pos) for _ in chosen]
    b = [draw(pos) for _ in chosen]
    T = [draw(st.floats(0.01, 3.0)) for _ in chosen]
    to = [i for i, _ in chosen]
    frm = [j for _, j in chosen]
    return Network.from_arrays(n, np.add(to, 1), np.add(frm, 1), w, b, T)


def _nx_roots(net: Network) -> set[int]:
    """Independent reference: vertices from which every agent is reachable (networkx BFS)."""
    g = nx.DiGraph()
    g.add_nodes_from(range(net.n))
    g.add_edges_from(zip(net.frm.tolist(), net.to.tolist()))  # information flows j -> i
    return {v for v in g.nodes if len(nx.descendants(g, v)) == net.n - 1}


@settings(max_examples=150, deadline=None)
@given(digraphs())
def test_spanning_tree_and_roots_match_networkx(net):
    tree = spanning_tree(net)
    roots = _nx_roots(net)
    assert tree.holds == bool(roots)
    assert set(tree.roots) == roots
    # the source groups partition no agent twice and each receives from nobody outside itself
    seen = [i for g in tree.source_groups for i in g]
    assert len(seen) == len(set(seen))
    for group in tree.source_groups:
        inside = set(group)
        senders = {int(j) for i, j in zip(net.to, net.frm) if int(i) in inside}
        assert senders <= inside


@settings(max_examples=150, deadline=None)
@given(digraphs())
def test_gamma_properties_of_lemma1(net):
    tree = spanning_tree(net)
    if not tree.holds:
        with pytest.raises(ValueError, match="no spanning tree"):
            consensus_gamma(net, "w", tree)
        result = check_network(net)
        assert not result.lemma1_w.simple_zero_eigenvalue and not result.conditions_hold
        # the null space of L has one dimension per source group (semisimple zero eigenvalue)
        ev = np.linalg.eigvals(net.laplacian("w"))
        assert np.sum(np.abs(ev) < 1e-9) == len(tree.source_groups)
        return
    for which in ("w", "b"):
        gamma = consensus_gamma(net, which, tree)
        lap = net.laplacian(which)
        scale = np.abs(lap).sum(axis=1).max()
        assert np.all(gamma >= 0)
        assert gamma.sum() == pytest.approx(1.0, abs=1e-12)
        assert np.abs(gamma @ lap).max() <= 1e-12 * max(scale, 1.0)
        # gamma_i > 0 exactly at the roots (Lemma 1, item 3)
        assert set(np.flatnonzero(gamma > 1e-12)) == set(tree.roots)
    result = check_network(net)
    assert result.lemma1_w.holds and result.lemma1_b.holds and result.conditions_hold


def test_root_group_of_several_agents_not_strongly_connected():
    """Agents 1, 2, 3 form a ring (roots); 4 and 5 only receive. gamma of a uniform ring is 1/3."""
    edges = [(1, 3, 1.0, 2.0, 0.5), (2, 1, 1.0, 2.0, 0.5), (3, 2, 1.0, 2.0, 0.5),
             (4, 1, 2.0, 1.0, 0.2), (5, 4, 1.0, 1.0, 0.3), (4, 5, 1.0, 1.0, 0.3)]
    net = Network.from_edges(5, edges)
    result = check_network(net, np.array([[1.0], [2.0], [3.0], [9.0], [9.0]]))
    assert result.tree.roots == (0, 1, 2) and result.root_agents == (1, 2, 3)
    np.testing.assert_allclose(result.gamma_w, [1 / 3, 1 / 3, 1 / 3, 0, 0], atol=1e-15)
    # sigma_S = 1 / (1 + sum_roots gamma w T) = 1 / (1 + 3 * 1/3 * 1.0 * 0.5) (Theorem 1's proof)
    assert result.sigma_S == pytest.approx(1 / 1.5, rel=1e-14)
    # eq. (5) with gamma_b: sigma_v = 1 / (1 + 2.0 * 0.5) = 1/2, vbar = 1/2 * mean(1, 2, 3) = 1
    assert result.sigma_v == pytest.approx(0.5, rel=1e-14)
    np.testing.assert_allclose(result.vbar, [1.0], rtol=1e-14)


def test_no_spanning_tree_explains_the_groups():
    """Two rings that do not hear each other: two source groups, no single vertex reaches all."""
    edges = [(1, 2, 1, 1, 1), (2, 1, 1, 1, 1), (3, 4, 1, 1, 1), (4, 3, 1, 1, 1), (5, 1, 1, 1, 1), (5, 3, 1, 1, 1)]
    net = Network.from_edges(5, edges)
    tree = spanning_tree(net)
    assert not tree.holds and tree.roots == ()
    assert sorted(tree.source_groups) == [(0, 1), (2, 3)]
    assert "[1, 2]" in tree.explanation() and "[3, 4]" in tree.explanation()
    result = check_network(net, np.ones((5, 1)))
    assert result.gamma_w is None and result.vbar is None and not result.conditions_hold


def test_gamma_w_and_gamma_b_differ_when_weights_are_not_proportional():
    """A 2-agent root pair: gamma is proportional to the weight each receives from the other
    reversed (gamma_1 w_12 = gamma_2 w_21), so W and B give different gammas."""
    net = Network.from_edges(3, [(1, 2, 1.0, 3.0, 0.4), (2, 1, 2.0, 1.0, 0.4), (3, 1, 1.0, 1.0, 0.4)])
    result = check_network(net)
    np.testing.assert_allclose(result.gamma_w, [2 / 3, 1 / 3, 0], atol=1e-15)
    np.testing.assert_allclose(result.gamma_b, [1 / 4, 3 / 4, 0], atol=1e-15)


def test_vbar_uses_gamma_b_by_the_conserved_quantity():
    """Integrate the observer (eq. 4) by the method of steps: its limit is eq. (5) with gamma_b."""
    from scipy.integrate import solve_ivp
    net = Network.from_edges(2, [(1, 2, 1.0, 3.0, 0.5), (2, 1, 2.0, 1.0, 0.5)])
    v0 = np.array([1.0, -2.0])
    B, T = net.B, 0.5
    sol_prev = None
    t0 = 0.0
    y = v0.copy()
    for _ in range(60):  # 30 s in intervals of one delay; v(t - T) = 0 before t = T
        def rhs(t, v, prev=sol_prev):
            delayed = np.zeros(2) if prev is None else prev(t - T)
            return -B.sum(1) * v + B @ delayed
        sol = solve_ivp(rhs, (t0, t0 + T), y, method="DOP853", rtol=1e-12, atol=1e-14, dense_output=True)
        sol_prev, t0, y = sol.sol, t0 + T, sol.y[:, -1]
    gamma_b = consensus_gamma(net, "b")
    predicted = vbar(net, gamma_b, v0[:, None])
    np.testing.assert_allclose(y, predicted[0], atol=1e-8)
    gamma_w = consensus_gamma(net, "w")
    wrong = 1 / (1 + np.sum(gamma_w[net.to] * net.b * net.delay)) * gamma_w @ v0
    assert abs(y[0] - wrong) > 1e-2  # gamma of L_w would predict another value here


def test_leader_spanning_tree():
    net = Network.from_edges(3, [(2, 1, 1, 1, 1), (3, 2, 1, 1, 1)],
                             leader=make_leader([0.0], [1.0], [1], [1.0], [1.0], [0.5]))
    assert check_network(net).leader.spanning_tree
    net2 = Network.from_edges(3, [(2, 1, 1, 1, 1), (1, 3, 1, 1, 1)],
                              leader=make_leader([0.0], [1.0], [2], [1.0], [1.0], [0.5]))
    lead = check_network(net2).leader
    assert not lead.spanning_tree and lead.unreached == (0, 2)


def test_power_iteration_and_direct_gamma_agree(monkeypatch):
    """Large root groups use the lazy-walk power iteration; it must match the direct solve."""
    import delaycons.analysis.graph as graph
    rng = np.random.default_rng(3)
    n = 900
    to = np.repeat(np.arange(n), 3)
    frm = (to + rng.integers(1, n, to.size)) % n
    _, first = np.unique(to * n + frm, return_index=True)
    net = Network.from_arrays(n, to[first] + 1, frm[first] + 1, rng.uniform(0.5, 2, first.size),
                              rng.uniform(0.5, 2, first.size), rng.uniform(0.1, 1, first.size))
    assert n > graph.DIRECT_SOLVE_LIMIT
    iterative = consensus_gamma(net, "w")
    monkeypatch.setattr(graph, "DIRECT_SOLVE_LIMIT", 10 * n)
    direct = consensus_gamma(net, "w")
    np.testing.assert_allclose(iterative, direct, rtol=1e-9, atol=1e-15)
    assert check_network(net).lemma1_w.holds


@pytest.mark.parametrize("exponent", [-10, -6, -3, 0, 3, 7, 11])
def test_graph_verdicts_are_scale_invariant(exponent):
    """Scaling every weight by 10^k changes no verdict of Lemma 1 (the tolerances follow the
    weights' scale; gamma's are dimensionless)."""
    from delaycons.analysis import generators
    scale = 10.0 ** exponent
    rng = np.random.default_rng(4)
    nets = [generators.ring(2, w=1.0, delay=0.5), generators.ring(100, w=1.0, delay=0.5),
            generators.rooted_digraph(3), generators.random_digraph(30, degree=2, backbone=False, rng=rng)]
    for net in nets:
        scaled = Network.from_arrays(net.n, net.to + 1, net.frm + 1, net.w * scale, net.b * scale, net.delay)
        base, big = check_network(net), check_network(scaled)
        assert base.lemma1_w.as_dict() == big.lemma1_w.as_dict(), (net.name, exponent)
        assert base.lemma1_b.as_dict() == big.lemma1_b.as_dict(), (net.name, exponent)
        assert base.conditions_hold == big.conditions_hold
        if base.gamma_w is not None:
            np.testing.assert_allclose(big.gamma_w, base.gamma_w, rtol=1e-9, atol=1e-15)


@pytest.mark.parametrize("weights", [(1.0e12, 1.0), (1.0, 1.0e-10), (3.0e-7, 2.0e5)])
def test_lemma1_holds_when_the_weights_span_many_decades(weights):
    # a star from agent 1: L is triangular, its eigenvalues 0 and the weights, exactly; the
    # smaller weight is an eigenvalue far below the largest, not a second zero
    net = Network.from_edges(3, [(2, 1, weights[0], 1.0, 0.5), (3, 1, weights[1], 1.0, 0.5)])
    result = check_network(net)
    assert result.lemma1_w.simple_zero_eigenvalue and result.lemma1_w.other_eigenvalues_in_open_rhp
    assert result.conditions_hold
    # and two source groups ({1} and the lone agent 3) still give two zeros
    split = Network.from_edges(3, [(2, 1, weights[0], 1.0, 0.5)])
    assert not check_network(split).lemma1_w.simple_zero_eigenvalue


def test_a_root_agent_with_a_tiny_gamma_is_still_a_root():
    # a directed ring of 3,000 (sparse path) with one link weight of 1e9: gamma_i w_i is the same
    # for every agent, so that agent's gamma is ~3e-13, below the old threshold 64 sqrt(n) eps
    # (3.4e-12), which read it as no root and said the conditions fail. gamma is exactly 0 off
    # the root group, so positivity is its sign there; reference: gamma_i proportional to 1 / w_i
    n = 3000
    edges = [((i + 1) % n + 1, i + 1, 1e9 if i == 0 else 1.0, 1.0, 0.5) for i in range(n)]
    check = check_network(Network.from_edges(n, edges))
    assert check.lemma1_w.gamma_positive_exactly_at_roots and check.conditions_hold
    weights = np.ones(n)
    weights[1] = 1e9                     # the link 1 -> 2 goes into agent 2
    expected = (1.0 / weights) / np.sum(1.0 / weights)
    np.testing.assert_allclose(check.gamma_w, expected, rtol=1e-9)


@pytest.mark.parametrize("n, big", [(100, 1e11), (3, 1e14), (200, 1e13)])
def test_dense_spectrum_cannot_overrule_the_graph_when_it_cannot_resolve(n, big):
    # a directed ring with one weight far above the others: its eigenvalues near 0 are genuine
    # but below the roundoff of ||L||, so the dense spectrum shows a second "zero" (or a root on
    # the axis). Lemma 1's items 1-2 are theorems of the graph (one source group; Gershgorin):
    # the verdict must stay yes and the method must say the spectrum could not confirm it
    edges = [((i + 1) % n + 1, i + 1, big if i == 0 else 1.0, 1.0, 0.5) for i in range(n)]
    check = check_network(Network.from_edges(n, edges))
    assert check.lemma1_w.holds and check.conditions_hold
    assert "cannot resolve" in check.lemma1_w.eigenvalue_method
    # the same ring with unit weights: the spectrum resolves and agrees
    plain = [((i + 1) % n + 1, i + 1, 1.0, 1.0, 0.5) for i in range(n)]
    assert "agree: 1 within roundoff" in check_network(Network.from_edges(n, plain)).lemma1_w.eigenvalue_method
    # and the ring cut twice (two paths, two source groups) is still NO, whatever its weights
    cut = [e for e in edges if e[1] not in (1, n // 2 + 1)]
    split = check_network(Network.from_edges(n, cut))
    assert len(split.tree.source_groups) == 2 and not split.conditions_hold
    assert not split.lemma1_w.simple_zero_eigenvalue


def _exact_gamma(net: Network, which: str) -> np.ndarray:
    """Independent reference: the left null vector of L in exact rationals (sympy) of the binary
    floats the network holds, normalised to sum 1."""
    from fractions import Fraction

    import sympy
    lap = sympy.zeros(net.n, net.n)
    for i, j, x in zip(net.to.tolist(), net.frm.tolist(), net.weights(which).tolist()):
        lap[i, j] -= sympy.Rational(Fraction(x))
        lap[i, i] += sympy.Rational(Fraction(x))
    (null,) = lap.T.nullspace()
    return np.array([float(v) for v in null / sum(null)])


#: Strongly connected, weights from 2.6e-8 to 1.0e5 (13 decades), every agent's tiny link from
#: agent 1 (found by fuzzing): grounding gamma_1 = 1 loses d_i - sum_j w_ij in roundoff.
TINY_LINK_EDGES = [(1, 2, 2.6065567143293e-08, 1.0, 0.1), (1, 3, 14.909270310307956, 1.0, 0.1),
                   (1, 5, 245.9812342239382, 1.0, 0.1), (2, 1, 6.692805696882243e-08, 1.0, 0.1),
                   (2, 5, 103191.03266064408, 1.0, 0.1), (3, 2, 0.008335389220562001, 1.0, 0.1),
                   (3, 5, 71.24161306088827, 1.0, 0.1), (4, 2, 3.477362989247566e-08, 1.0, 0.1),
                   (4, 3, 1.0543957953494036, 1.0, 0.1), (5, 3, 5.241934808539956e-08, 1.0, 0.1),
                   (5, 4, 2.9411539214568832e-05, 1.0, 0.1)]


def test_gamma_when_a_tiny_link_leads_into_the_grounded_agent():
    # strongly connected, weights from 2.6e-8 to 1.0e5 (13 decades): every agent's tiny link
    # comes from agent 1, so grounding gamma_1 = 1 left d_i - sum_j w_ij below roundoff, the
    # grounded system singular and gamma NaN, and check said Lemma 1 fails (found by fuzzing)
    net = Network.from_edges(5, TINY_LINK_EDGES)
    check = check_network(net, np.ones((5, 1)))
    assert check.lemma1_w.holds and check.conditions_hold
    np.testing.assert_allclose(check.gamma_w, _exact_gamma(net, "w"), rtol=1e-12, atol=0)


def test_gamma_is_accurate_in_every_entry_whatever_the_weights_span():
    # random strongly connected digraphs with weights over 10^-10..10^10: gamma against exact
    # rationals entry by entry, relative to each entry (the smallest are ~1e-20 and still roots)
    rng = np.random.default_rng(11)
    for _ in range(40):
        n = int(rng.integers(3, 7))
        pairs = {(i, (i - 2) % n + 1) for i in range(1, n + 1)}            # a ring: strongly connected
        pairs |= {(i, j) for i in range(1, n + 1) for j in range(1, n + 1) if i != j and rng.random() < 0.4}
        edges = [(i, j, float(10.0 ** rng.uniform(-10, 10)), 1.0, 0.1) for i, j in sorted(pairs)]
        net = Network.from_edges(n, edges)
        check = check_network(net)
        assert check.conditions_hold and check.lemma1_w.gamma_positive_exactly_at_roots
        np.testing.assert_allclose(check.gamma_w, _exact_gamma(net, "w"), rtol=1e-11, atol=0)


def test_a_large_groups_failed_sparse_solve_falls_back_to_state_reduction(monkeypatch):
    # the same network as a "large" group (limits lowered): the power iteration is skipped and
    # the grounded sparse solve gives NaN; state reduction takes over while affordable, and
    # beyond that the failure is named instead of a NaN gamma (a wrong "fails Lemma 1")
    from delaycons.analysis import graph
    net = Network.from_edges(5, TINY_LINK_EDGES)
    lrr = net.laplacian("w", sparse=True).tocsr()
    monkeypatch.setattr(graph, "DIRECT_SOLVE_LIMIT", 1)
    gamma = graph._root_group_gamma(lrr, max_iterations=0)
    np.testing.assert_allclose(gamma, _exact_gamma(net, "w"), rtol=1e-12, atol=0)
    monkeypatch.setattr(graph, "GTH_FALLBACK_LIMIT", 4)
    with pytest.raises(graph.GammaError, match=r"root group \(5 agents\) came out (NaN|negative)"):
        graph._root_group_gamma(lrr, max_iterations=0)
