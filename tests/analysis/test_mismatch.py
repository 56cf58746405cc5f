"""Constant delay mismatch: the closed form of the consensus velocity and the steady offsets
against an exact sympy solution of the steady-state equations of eq. (6) / (23)."""
from __future__ import annotations

import numpy as np
import pytest
import sympy as sp

from delaycons.analysis import Network, make_leader
from delaycons.analysis.generators import rooted_digraph
from delaycons.analysis.mismatch import mismatch_prediction


def _exact(x):
    return sp.Rational(repr(float(x)))


def _steady_state_exact(net: Network, T_hat, vbar):
    """Solve c (1 + sum_j w T) + (L_w delta)_i = (1 + sum_j w T̂) v̄ exactly, delta_1 = 0 (m = 1)."""
    n = net.n
    c = sp.Symbol("c")
    d = [sp.S.Zero] + list(sp.symbols(f"d2:{n + 1}"))
    rows = {i: [] for i in range(n)}
    for k, (i, j) in enumerate(zip(net.to.tolist(), net.frm.tolist())):
        rows[i].append((j, _exact(net.w[k]), _exact(net.delay[k]), _exact(T_hat[k])))
    eqs = []
    for i in range(n):
        comp_true = 1 + sum(w * t for _, w, t, _ in rows[i])
        comp_hat = 1 + sum(w * th for _, w, _, th in rows[i])
        lap = sum(w * (d[i] - d[j]) for j, w, _, _ in rows[i])
        eqs.append(sp.Eq(c * comp_true + lap, comp_hat * vbar))
    sol = sp.solve(eqs, [c] + d[1:], dict=True)
    assert len(sol) == 1
    return sol[0][c], [sp.S.Zero] + [sol[0][s] for s in d[1:]]


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_leaderless_closed_form_matches_exact_steady_state(seed):
    net = rooted_digraph(seed, n=5, roots=2, dof=1)
    rng = np.random.default_rng(seed)
    T_hat = np.round(net.delay * rng.uniform(0.5, 1.5, net.num_edges), 2)
    qdot0 = np.round(rng.uniform(-1, 1, (net.n, 1)), 2)
    pred = mismatch_prediction(net, T_hat, qdot0)
    vbar = sp.nsimplify(float(pred.observer_velocity[0]), rational=True, tolerance=1e-15)
    c, delta = _steady_state_exact(net, T_hat, vbar)
    assert float(c) == pytest.approx(pred.consensus_velocity[0], rel=1e-12)
    exact_diff = np.array([float(x - delta[0]) for x in delta])
    np.testing.assert_allclose(pred.offsets[:, 0] - pred.offsets[0, 0], exact_diff, rtol=1e-10, atol=1e-12)
    assert not pred.position_consensus and pred.velocity_bias > 0


def test_no_mismatch_keeps_consensus_and_vbar():
    net = rooted_digraph(4, n=6, roots=3)
    qdot0 = np.random.default_rng(0).normal(size=(6, 2))
    pred = mismatch_prediction(net, net.delay, qdot0)
    np.testing.assert_allclose(pred.consensus_velocity, pred.observer_velocity, rtol=1e-14)
    assert pred.position_consensus and pred.velocity_bias <= 1e-15


def test_uniform_scaling_of_assumed_delays_on_a_ring_changes_the_speed_only():
    # a uniform ring is symmetric: every agent's r_i is equal, so r = 0 and positions agree, and
    # c = v̄ (1 + w T̂) / (1 + w T) exactly
    from delaycons.analysis.generators import ring
    net = ring(4, w=0.8, delay=0.5)
    qdot0 = np.array([[1.0], [0.0], [0.5], [-0.5]])
    pred = mismatch_prediction(net, np.full(4, 0.7), qdot0)
    assert pred.consensus_velocity[0] == pytest.approx(pred.observer_velocity[0] * (1 + 0.8 * 0.7) / (1 + 0.8 * 0.5),
                                                       rel=1e-14)
    assert pred.position_consensus


def test_leader_offsets_solve_the_grounded_system():
    lead = make_leader([0.0], [2.0], [1], [1.5], [1.5], [0.4])
    net = Network.from_edges(3, [(2, 1, 1.0, 1.0, 0.5), (3, 2, 0.5, 0.5, 0.3)], leader=lead)
    T_hat = np.array([0.6, 0.3])               # link 1 -> 2 assumed 0.6 s (true 0.5)
    pred = mismatch_prediction(net, T_hat, assumed_leader_delay=[0.2])
    # agent 1: 1.5 delta_1 = 2 * 1.5 (0.2 - 0.4); agent 2: delta_2 - delta_1 = 2 (0.6 - 0.5); agent 3 follows 2
    d1 = 2.0 * 1.5 * (0.2 - 0.4) / 1.5
    d2 = d1 + 2.0 * 1.0 * 0.1
    np.testing.assert_allclose(pred.offsets[:, 0], [d1, d2, d2], rtol=1e-13)
    assert pred.consensus_velocity.tolist() == [2.0] and not pred.position_consensus
