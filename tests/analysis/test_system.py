"""DelaySystem: one owner of M(p) for network systems and for any linear delay system."""
from __future__ import annotations

import control
import numpy as np
import pytest
import sympy as sp
from scipy.special import lambertw

from delaycons.analysis import DelaySystem, DelaySystemError, Network, make_leader
from delaycons.analysis.spectrum import delay_independent_certificate, rhp_count, rightmost_roots, zero_root


def _network() -> Network:
    lead = make_leader([0.0, 0.0], [1.0, 0.5], [1, 3], [0.7, 0.4], [1.2, 0.3], [0.3, 0.9])
    edges = [(1, 2, 1.0, 1.5, 0.5), (2, 1, 0.8, 0.6, 0.25), (3, 1, 1.2, 0.9, 1.1), (3, 2, 0.4, 2.0, 0.7)]
    return Network.from_edges(3, edges, dof=2, leader=lead)


@pytest.mark.parametrize("which", ["w", "b"])
@pytest.mark.parametrize("leader", [False, True])
def test_network_system_is_the_papers_matrix(which, leader):
    # M(p) = p I + D_x (+ diag x_i0) - [x_ij e^{-T_ij p}] written out from the dense W/B and T
    net = _network()
    X = net.W if which == "w" else net.B
    ground = np.zeros(3)
    if leader:
        ground[[0, 2]] = [0.7, 0.4] if which == "w" else [1.2, 0.3]
    sys_ = net.system(which, leader=leader)
    assert sys_ is net.system(which, leader=leader)      # one object: facts are computed once
    for p in (0.3 + 1.1j, -0.2 - 2.0j, 0.0):
        ref = p * np.eye(3) + np.diag(X.sum(1) + ground) - X * np.exp(-net.T * p) * (X > 0)
        np.testing.assert_allclose(sys_.matrix(p), ref, rtol=1e-14, atol=1e-15)
        np.testing.assert_allclose(sys_.sparse(p).toarray(), ref, rtol=1e-14, atol=1e-15)
    # M'(p) against a central difference (error O(h^2))
    p, h = 0.4 + 0.7j, 1e-5
    fd = (sys_.matrix(p + h) - sys_.matrix(p - h)) / (2 * h)
    np.testing.assert_allclose(sys_.derivative(p), fd, atol=1e-9)
    np.testing.assert_allclose(sys_.sparse_derivative(p).toarray(), sys_.derivative(p), atol=1e-15)
    stack = sys_.matrix_stack(np.array([0.1j, 1.0 + 2j]))
    np.testing.assert_allclose(stack[1], sys_.matrix(1.0 + 2j), rtol=1e-15)


def test_from_matrices_equals_from_network():
    net = _network()
    sys_w = net.system("w")
    delayed = [(tau, A.toarray()) for tau, A in sys_w.delayed_matrices()]
    rebuilt = DelaySystem.from_matrices(sys_w.a0.toarray(), delayed)
    assert rebuilt == sys_w and hash(rebuilt) == hash(sys_w)
    for p in (0.5j, 1.0 - 1j):
        np.testing.assert_allclose(rebuilt.matrix(p), sys_w.matrix(p), rtol=1e-15)


def test_entries_that_share_a_position_are_summed():
    # x' = -x + 0.5 x(t - 1) + 0.25 x(t - 1) - 0.1 x(t - 2): the two tau = 1 entries merge
    sys_ = DelaySystem.from_entries(1, [0, 0, 0, 0], [0, 0, 0, 0], [-1.0, 0.5, 0.25, -0.1], [0, 1, 1, 2])
    assert sys_.num_entries == 2 and sys_.diagonal.tolist() == [-1.0]
    p = 0.3 + 0.2j
    assert sys_.matrix(p)[0, 0] == pytest.approx(p + 1 - 0.75 * np.exp(-p) + 0.1 * np.exp(-2 * p), rel=1e-15)


def test_rows_scaled_while_the_stack_is_built_equal_the_stack_divided():
    # log_det builds M(p) with its rows already divided by their lengths where every entry is
    # one term; that must be the very numbers of dividing the finished stack (the argument
    # count's phases are compared across code paths), and the other systems keep dividing it
    rng = np.random.default_rng(4)
    p = rng.uniform(-2, 0.5, 7) + 1j * rng.uniform(-50, 50, 7)
    distinct = _network().system("w")
    # a delayed entry on the diagonal (x_1(t - 1)), beside the undelayed -1 and -2
    self_loop = DelaySystem.from_entries(2, [0, 0, 1, 0, 1], [0, 1, 0, 0, 1], [0.5, 1.0, 0.7, -1.0, -2.0],
                                         [1.0, 0.3, 0.2, 0.0, 0.0])
    shared = DelaySystem.from_entries(1, [0, 0], [0, 0], [0.5, 0.25], [1.0, 2.0])
    assert distinct.places_distinct and not self_loop.places_distinct and not shared.places_distinct
    for system in (distinct, self_loop, shared):
        scale = rng.uniform(0.5, 3.0, (p.size, system.size))
        expected = system.matrix_stack(p) / scale[:, :, None]
        assert np.array_equal(system.matrix_stack(p, row_scale=scale), expected)


@pytest.mark.parametrize("a, b, tau", [(-1.0, 0.5, 1.0), (-0.5, -1.2, 0.8), (0.2, -1.0, 2.0)])
def test_scalar_dde_roots_match_lambert_w(a, b, tau):
    # x' = a x + b x(t - tau): p - a = b e^{-tau p}  <=>  p = a + W_l(b tau e^{-a tau}) / tau
    sys_ = DelaySystem.from_matrices([[a]], [(tau, [[b]])])
    ref = np.array([a + lambertw(b * tau * np.exp(-a * tau), l) / tau for l in range(-6, 7)])
    res = rightmost_roots(sys_, k=6)
    dist = np.min(np.abs(res.roots[:, None] - ref[None, :]), axis=1)
    assert np.all(dist <= 1e-10 * np.maximum(1.0, np.abs(res.roots)))
    rightmost = ref[np.argmax(ref.real)].real
    assert res.spectral_abscissa == pytest.approx(rightmost, abs=1e-10)
    expected_rhp = int(np.sum(ref.real > 0))
    assert rhp_count(sys_).count == expected_rhp


def test_second_order_consensus_loop_declares_its_double_zero():
    # two double integrators, x_i'' = a [(x_j(t-T) - x_i(t-T)) + beta (x_j'(t-T) - x_i'(t-T))]:
    # state (x1, x2, y1, y2); the consensus zero root is double (x = c t + d), declared here
    a, beta, T = 1.0, 1.0, 0.3
    rows, cols, vals, dels = [0, 1], [2, 3], [1.0, 1.0], [0.0, 0.0]
    for i, j in ((0, 1), (1, 0)):
        rows += [2 + i] * 4
        cols += [j, i, 2 + j, 2 + i]
        vals += [a, -a, a * beta, -a * beta]
        dels += [T] * 4
    sys_ = DelaySystem.from_entries(4, rows, cols, vals, dels, zero_multiplicity=2)
    z = zero_root(sys_)
    assert z.present and not z.simple and z.multiplicity == 2
    # det M(p) = p^2 (p^2 + 2 a e^{-Tp} (1 + beta p)): the nonzero roots solve the second factor
    res = rightmost_roots(sys_, k=5)
    assert res.roots[0] == 0 and res.multiplicities[0] == 2
    for lam in res.roots[1:]:
        assert abs(lam ** 2 + 2 * a * np.exp(-T * lam) * (1 + beta * lam)) < 1e-9 * max(1, abs(lam) ** 2)
    # below the delay margin for this T: stable apart from the double zero
    assert res.spectral_abscissa < 0


def test_certificate_of_a_general_system():
    holds = DelaySystem.from_matrices([[-2.0, 0.5], [0.0, -1.0]], [(1.0, [[0.0, 1.0], [0.9, 0.0]])])
    cert = delay_independent_certificate(holds)
    assert cert.holds and cert.zero_excluded and cert.margin_at_zero == pytest.approx(0.1)
    fails = DelaySystem.from_matrices([[-1.0]], [(1.0, [[1.5]])])
    cert = delay_independent_certificate(fails)
    assert not cert.holds and "x[1]" in cert.offending


def test_pade_model_poles_approach_the_roots():
    sys_ = DelaySystem.from_matrices([[-1.0]], [(1.0, [[0.5]])])
    ref = rightmost_roots(sys_, k=3).roots
    errors = []
    for order in (2, 4, 8):
        model = sys_.pade(order)
        assert isinstance(model, control.StateSpace)
        poles = control.poles(model)
        errors.append(max(np.min(np.abs(poles - r)) for r in ref[:1]))
    assert errors[-1] < 1e-8 and errors[0] > errors[-1]


def test_sympy_matrix_evaluates_to_the_numeric_one():
    net = _network()
    for sys_ in (net.system("b", leader=True), DelaySystem.from_matrices([[-1.0, 0.2], [0.0, -0.5]],
                                                                          [(0.3, [[0.0, 0.4], [0.7, 0.1]])])):
        for exact in (True, False):
            M, values, p = sys_.sympy_matrix(exact=exact)
            num = np.array(M.subs(values).subs(p, sp.Rational(3, 10) + sp.I / 2).evalf(), dtype=complex)
            np.testing.assert_allclose(num, sys_.matrix(0.3 + 0.5j), rtol=1e-13)


def test_network_facts_are_cached_and_read_only():
    net = _network()
    sys_ = net.system("w")
    assert sys_.zero_root is sys_.zero_root and sys_.certificate is sys_.certificate
    assert net.spanning_tree is net.spanning_tree and net.gamma("b") is net.gamma("b")
    for arr in (sys_.diagonal, sys_.values, net.W, net.gamma("w"), net.delay):
        with pytest.raises(ValueError):
            arr[0] = 1.0


@pytest.mark.parametrize("kwargs, message", [
    (dict(diagonal=[np.nan], rows=[], cols=[], values=[], delays=[]), "diagonal"),
    (dict(diagonal=[-1.0], rows=[0], cols=[1], values=[1.0], delays=[1.0]), "cols"),
    (dict(diagonal=[-1.0], rows=[0], cols=[0], values=[1.0], delays=[-1.0]), "delays"),
    (dict(diagonal=[-1.0], rows=[0], cols=[0], values=[1.0], delays=[0.0]), "diagonal"),
])
def test_invalid_systems_name_the_entry(kwargs, message):
    with pytest.raises(DelaySystemError, match=message):
        DelaySystem(**kwargs)


def test_a_delay_system_refuses_network_options():
    sys_ = _network().system("w")
    with pytest.raises(TypeError):
        rightmost_roots(sys_, which="b")
