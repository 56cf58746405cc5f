"""The planar arm's maths (simulation.arm, eq. 2) against an independent Lagrangian derivation,
Properties 1-3, and the smallest inertia eigenvalue against dense eigenvalues."""
import numpy as np
import pytest
import sympy as sp

from delaycons.simulation.arm import (check_minimal_parameters, coriolis as arm_coriolis,
                                      forward_dynamics as arm_forward_dynamics, gravity as arm_gravity,
                                      inertia as arm_inertia, minimal_parameters, regressor as arm_regressor,
                                      smallest_inertia_eigenvalue)
from delaycons.simulation.models import Planar2Arm

RTOL = 1e-12  # float64 evaluation of the same closed forms: agreement to roundoff


def _lagrangian_model():
    """Euler-Lagrange equations of two rigid links from their kinetic and potential energy.

    Link 2's centre of mass sits at angle q1 + q2 - delta: simulation.arm's a4 = +m2 l1 lc2 sin(delta)
    (Slotine & Li's parameterisation) measures delta clockwise.
    """
    t = sp.symbols("t")
    m1, m2, l1, lc1, lc2, i1, i2, dl, g = sp.symbols("m1 m2 l1 lc1 lc2 I1 I2 delta g", real=True)
    q1, q2 = sp.Function("q1")(t), sp.Function("q2")(t)
    p1 = sp.Matrix([lc1 * sp.cos(q1), lc1 * sp.sin(q1)])
    p2 = sp.Matrix([l1 * sp.cos(q1) + lc2 * sp.cos(q1 + q2 - dl), l1 * sp.sin(q1) + lc2 * sp.sin(q1 + q2 - dl)])
    v1, v2 = p1.diff(t), p2.diff(t)
    kin = (m1 * v1.dot(v1) + m2 * v2.dot(v2) + i1 * q1.diff(t) ** 2 + i2 * (q1.diff(t) + q2.diff(t)) ** 2) / 2
    pot = g * (m1 * p1[1] + m2 * p2[1])
    lag = kin - pot
    eqs = [sp.diff(lag.diff(qq.diff(t)), t) - lag.diff(qq) for qq in (q1, q2)]
    a1s, a2s, d1, d2 = sp.symbols("x1 x2 xd1 xd2")
    dd1, dd2 = sp.symbols("xdd1 xdd2")
    subs = {q1.diff(t, 2): dd1, q2.diff(t, 2): dd2}
    eqs = [e.subs(subs) for e in eqs]
    subs = {q1.diff(t): d1, q2.diff(t): d2}
    eqs = [e.subs(subs) for e in eqs]
    eqs = [sp.expand(e.subs({q1: a1s, q2: a2s})) for e in eqs]
    mass = sp.Matrix([[e.coeff(dd) for dd in (dd1, dd2)] for e in eqs])
    grav = sp.Matrix([e.subs({dd1: 0, dd2: 0, d1: 0, d2: 0}) for e in eqs])
    cor = sp.Matrix([e.subs({dd1: 0, dd2: 0}) for e in eqs]) - grav
    args = (a1s, a2s, d1, d2, m1, m2, l1, lc1, lc2, i1, i2, dl, g)
    return (sp.lambdify(args, mass, "numpy"), sp.lambdify(args, cor, "numpy"), sp.lambdify(args, grav, "numpy"))


@pytest.fixture(scope="module")
def lagrange():
    return _lagrangian_model()


@pytest.mark.parametrize("delta,gravity", [(0.4, 0.0), (0.0, 9.81)])
def test_arm_matches_euler_lagrange(lagrange, delta, gravity):
    mass_f, cor_f, grav_f = lagrange
    links = dict(m1=1.3, m2=0.8, l1=0.7, lc1=0.3, lc2=0.25, I1=0.05, I2=0.03)
    a = minimal_parameters(**links, delta=delta, gravity=gravity)
    rng = np.random.default_rng(1)
    q, qd = rng.uniform(-3, 3, (20, 2)), rng.uniform(-2, 2, (20, 2))
    m_ours, c_ours, g_ours = arm_inertia(q, a), arm_coriolis(q, qd, a), arm_gravity(q, a)
    for r in range(20):
        args = (q[r, 0], q[r, 1], qd[r, 0], qd[r, 1], *links.values(), delta, gravity)
        np.testing.assert_allclose(m_ours[r], np.array(mass_f(*args), dtype=float), rtol=RTOL, atol=RTOL)
        np.testing.assert_allclose(c_ours[r] @ qd[r], np.array(cor_f(*args), dtype=float).ravel(), rtol=RTOL, atol=1e-12)
        np.testing.assert_allclose(g_ours[r], np.array(grav_f(*args), dtype=float).ravel(), rtol=RTOL, atol=1e-12)


def _states(seed, n=50):
    rng = np.random.default_rng(seed)
    a = np.array([3.3, 0.97, 1.04, 0.6, 9.0, 6.0])
    return rng, a, [rng.normal(size=(n, 2)) * 2 for _ in range(5)]


def test_property2_mdot_minus_2c_skew():
    rng, a, (q, qd, *_rest) = _states(2)
    # Ṁ by central differences along q̇ (M depends on q2 only; error O(eps^2) ~ 1e-10)
    eps = 1e-5
    mdot = (arm_inertia(q + eps * qd, a) - arm_inertia(q - eps * qd, a)) / (2 * eps)
    n_mat = mdot - 2 * arm_coriolis(q, qd, a)
    assert np.abs(n_mat + np.swapaxes(n_mat, 1, 2)).max() < 1e-8


def test_property3_regressor_linear_in_a():
    _, a, (q, qd, z, zd, _) = _states(3)
    lhs = (np.einsum("nij,nj->ni", arm_inertia(q, a), zd) + np.einsum("nij,nj->ni", arm_coriolis(q, qd, a), z)
           + arm_gravity(q, a))
    np.testing.assert_allclose(arm_regressor(q, qd, z, zd, p=6) @ a, lhs, rtol=1e-13, atol=1e-12)
    lhs4 = lhs - arm_gravity(q, a)
    np.testing.assert_allclose(arm_regressor(q, qd, z, zd, p=4) @ a[:4], lhs4, rtol=1e-13, atol=1e-12)


def test_forward_dynamics_inverts_eq2_and_batched_plant_agrees():
    _, a, (q, qd, _, _, tau) = _states(4)
    qdd = arm_forward_dynamics(q, qd, tau, a)
    lhs = (np.einsum("nij,nj->ni", arm_inertia(q, a), qdd) + np.einsum("nij,nj->ni", arm_coriolis(q, qd, a), qd)
           + arm_gravity(q, a))
    np.testing.assert_allclose(lhs, tau, atol=1e-11)
    # the simulator's batched plant (coordinate-major) is the same model
    plant = Planar2Arm.plant([Planar2Arm(a)] * q.shape[0], 2)
    packed = np.empty((4, q.shape[0]))
    plant.rate(np.r_[q.T, qd.T], tau.T, packed)
    np.testing.assert_allclose(packed[2:].T, qdd, rtol=1e-12, atol=1e-12)
    np.testing.assert_array_equal(packed[:2].T, qd)


def test_property1_inertia_positive_definite_for_valid_parameters():
    a = minimal_parameters(m1=1.0, m2=0.8, l1=0.45, lc1=0.22, lc2=0.2, I1=0.025, I2=0.015)
    q = np.c_[np.zeros(361), np.linspace(-np.pi, np.pi, 361)]
    assert np.linalg.eigvalsh(arm_inertia(q, a)).min() > 0


@pytest.mark.parametrize("delta", [0.0, 0.5, -1.2])
def test_smallest_inertia_eigenvalue_matches_dense_eigenvalues_over_q2(delta):
    """min over q of lambda_min(M(q)) in closed form (an end of A's range) against numpy's
    eigvalsh on 3601 angles: equal to the grid's resolution (the minimum is at a grid angle)."""
    a = minimal_parameters(m1=1.1, m2=0.7, l1=0.5, lc1=0.25, lc2=0.3, I1=0.04, I2=0.03, delta=delta)
    q2 = np.linspace(-np.pi, np.pi, 3601)
    dense = np.linalg.eigvalsh(arm_inertia(np.c_[np.zeros_like(q2), q2], a)).min()
    closed = smallest_inertia_eigenvalue(a)
    assert closed <= dense + 1e-15                     # a true lower bound
    assert dense - closed < 1e-6 * dense               # and attained (grid step 1.7e-3 rad, quadratic)


def test_indefinite_parameters_name_the_inequality():
    with pytest.raises(ValueError, match=r"a1\*a2 - a2\^2 = 0.04 <= a3\^2 \+ a4\^2 = 0.13"):
        check_minimal_parameters([0.5, 0.4, 0.3, 0.2])
