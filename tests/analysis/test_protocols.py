"""Consensus protocols as closed-loop delay systems (analysis.protocols): each closed loop's
characteristic matrix against the protocol's equations written out by hand, the paper's cascade
against its W and B systems, and the structural zero roots."""
from __future__ import annotations

import numpy as np
import pytest

from delaycons.analysis import generators
from delaycons.analysis.network import Network, make_leader
from delaycons.analysis.protocols import (PROTOCOLS, ProtocolError, closed_loop, make_protocol,
                                          scaled_network)

#: det of an N x N matrix with entries O(1) evaluated two ways agrees to about N eps times its
#: condition; at the sample points below (Re p > 0, away from roots) 1e-10 relative is ample.
DET_RTOL = 1e-10

P_SAMPLES = np.array([0.3 + 0.7j, 1.1 - 0.4j, 0.05 + 2.3j])


def _slogdet(m):
    sign, logabs = np.linalg.slogdet(m)
    return sign, logabs


def _same_det(a, b):
    sa, la = _slogdet(a)
    sb, lb = _slogdet(b)
    assert abs(la - lb) <= DET_RTOL * max(1.0, abs(la))
    assert abs(sa - sb) <= 1e-9


def _laplacian_t(net: Network, p: complex, weights=None) -> np.ndarray:
    """sum over links of a_ij exp(-T_ij p) (E_ii - E_ij): the delayed Laplacian of both-term delays."""
    a = net.w if weights is None else weights
    out = np.zeros((net.n, net.n), dtype=complex)
    for i, j, aij, t in zip(net.to, net.frm, a, net.delay):
        e = aij * np.exp(-t * p)
        out[i, i] += e
        out[i, j] -= e
    return out


@pytest.fixture(scope="module")
def digraph():
    return generators.random_digraph(7, degree=2, rng=np.random.default_rng(11))


def test_paper_cascade_has_the_roots_of_w_b_and_the_sliding_loop(digraph):
    k = 1.7
    cl = closed_loop(digraph, make_protocol("paper", k=k))
    n = digraph.n
    assert cl.system.size == 3 * n and len(cl.blocks) == 3
    for p in P_SAMPLES:
        mw, mb = digraph.system("w").matrix(p), digraph.system("b").matrix(p)
        # det M = det M_W det M_B (p + k)^n because the (q, v, s) loop is block triangular
        sign, logabs = np.linalg.slogdet(cl.system.matrix(p))
        parts = [np.linalg.slogdet(mw), np.linalg.slogdet(mb)]
        ref_log = sum(x[1] for x in parts) + n * np.log(abs(p + k))
        ref_sign = parts[0][0] * parts[1][0] * ((p + k) / abs(p + k)) ** n
        assert abs(logabs - ref_log) <= DET_RTOL * max(1.0, abs(ref_log))
        assert abs(sign - ref_sign) <= 1e-9


def test_paper_reference_velocity_coupling_is_d_t(digraph):
    """q' = -sum w (q_i - q_j(t - T)) + (1 + sum w T) v + s: the v -> q entries are D_T of eq. (6)."""
    cl = closed_loop(digraph, "paper")
    a0 = cl.system.a0.toarray()
    n = digraph.n
    np.testing.assert_array_equal(np.diag(a0[:n, n:2 * n]), digraph.delay_compensation())
    np.testing.assert_array_equal(np.diag(a0[:n, 2 * n:]), np.ones(n))


def test_first_order_is_delay_on_both_terms(digraph):
    cl = closed_loop(digraph, "first-order")
    for p in P_SAMPLES:
        want = p * np.eye(digraph.n) + _laplacian_t(digraph, p)
        np.testing.assert_allclose(cl.system.matrix(p), want, rtol=0, atol=1e-14)


def test_second_order_is_delay_on_both_terms(digraph):
    beta = 0.8
    cl = closed_loop(digraph, make_protocol("second-order", beta=beta))
    n = digraph.n
    for p in P_SAMPLES:
        lt = _laplacian_t(digraph, p)
        # first-order form of x'' = -L(p)(x + beta x'): det M(p) = det(p^2 I + (1 + beta p) L(p))
        _same_det(cl.system.matrix(p), p * p * np.eye(n) + (1 + beta * p) * lt)


def test_structural_zeros_with_a_spanning_tree(digraph):
    for kind, zeros in (("paper", 2), ("first-order", 1), ("second-order", 2)):
        cl = closed_loop(digraph, kind)
        assert cl.structural_zeros == cl.consensus_zeros == zeros
        assert cl.system.zero_multiplicity == zeros and cl.structure_allows_consensus


def test_structural_zeros_without_a_spanning_tree():
    # two separate pairs: two source groups, so twice the zeros consensus keeps
    net = Network.from_edges(4, [(1, 2, 1.0, 1.0, 0.2), (2, 1, 1.0, 1.0, 0.3),
                                 (3, 4, 1.0, 1.0, 0.2), (4, 3, 1.0, 1.0, 0.4)])
    for kind, per_group in (("paper", 2), ("first-order", 1), ("second-order", 2)):
        cl = closed_loop(net, kind)
        assert cl.structural_zeros == 2 * per_group and not cl.structure_allows_consensus
        # M(0) has exactly that many zero singular values for the single-integrator loop
    m0 = closed_loop(net, "first-order").system.matrix(0.0)
    assert np.sum(np.linalg.svd(m0, compute_uv=False) < 1e-12) == 2


def test_paper_loop_of_a_large_network_has_no_dense_block():
    """The sliding loop s' = -k s is the diagonal -k I kept as n entries: 10^5 agents with one
    link build in seconds (a dense eye(n) asked for 75 GiB and `margin` ended out of memory)."""
    net = Network.from_edges(100_000, [(1, 2, 1.0, 1.5, 0.5)])
    sliding = closed_loop(net, make_protocol("paper", k=2.0)).blocks[2]
    assert sliding.size == net.n and sliding.num_entries == 0
    assert np.array_equal(sliding.diagonal, np.full(net.n, -2.0))


def test_leader_grounds_the_baselines_on_the_leader_links():
    lead = make_leader([0.0], [1.0], [1, 3], [0.7, 1.2], [0.7, 1.2], [0.25, 0.4])
    net = generators.path(4, undirected=True, w=1.0, delay=0.3, leader=lead)
    cl = closed_loop(net, "first-order")
    assert cl.leader and cl.structural_zeros == cl.consensus_zeros == 0
    for p in P_SAMPLES:
        ground = np.zeros(4, dtype=complex)
        ground[[0, 2]] = np.array([0.7, 1.2]) * np.exp(-np.array([0.25, 0.4]) * p)
        want = p * np.eye(4) + _laplacian_t(net, p) + np.diag(ground)
        np.testing.assert_allclose(cl.system.matrix(p), want, rtol=0, atol=1e-14)
    so = closed_loop(net, make_protocol("second-order", beta=2.0))
    assert so.structural_zeros == 0
    m0 = so.system.matrix(0.0)
    assert np.linalg.svd(m0, compute_uv=False).min() > 1e-3      # no zero root with the leader


def test_gain_scales_every_weight(digraph):
    cl1 = closed_loop(digraph, "first-order")
    cl2 = closed_loop(digraph, "first-order", gain=2.5)
    for p in P_SAMPLES:
        np.testing.assert_allclose(cl2.system.matrix(p) - p * np.eye(digraph.n),
                                   2.5 * (cl1.system.matrix(p) - p * np.eye(digraph.n)), rtol=1e-14, atol=1e-14)
    scaled = scaled_network(digraph, 2.5)
    np.testing.assert_array_equal(scaled.w, 2.5 * digraph.w)
    np.testing.assert_array_equal(scaled.b, 2.5 * digraph.b)


def test_registry_and_errors():
    assert set(PROTOCOLS) == {"paper", "first-order", "second-order"}
    with pytest.raises(ProtocolError, match="kind must be one of"):
        make_protocol("third-order")
    with pytest.raises(ProtocolError, match="beta does not apply to the first-order protocol"):
        make_protocol("first-order", beta=1.0)
    with pytest.raises(ProtocolError, match=r"beta must be a finite number > 0, got -1"):
        make_protocol("second-order", beta=-1)
    with pytest.raises(ProtocolError, match="k must be a finite number > 0"):
        make_protocol("paper", k=0.0)
    with pytest.raises(ProtocolError, match="gain must be"):
        closed_loop(generators.ring(3), "first-order", gain=float("nan"))
    assert make_protocol("second-order").describe()["beta"] == 1.0
