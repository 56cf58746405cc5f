"""Small-network kernels (simulation.kernels): the dense block-diagonal forms of the planar arm's
held RK4 step and of Slotine-Li's regressor products against the elementwise code they stand in
for (the same maths rearranged, so they must agree to rounding), and which plants use them."""
import numpy as np
import pytest

from delaycons.simulation import Planar2Arm, standard_arms
from delaycons.simulation.kernels import DENSE_AGENTS, ArmHoldKernel, DiagonalMap, RegressorKernel
from delaycons.simulation.models import Plant

#: the rearranged sums of the kernels differ from the elementwise code by rounding only: a few
#: hundred float64 operations per step on O(1) numbers, so agreement to 1e-12 of the scale
ROUNDING = 1e-12


def _arms(n, rng, *, offset=True):
    """n arms: the shipped arm scaled (centre of mass off link 2's axis, a4 != 0), or with delta = 0."""
    factors = rng.uniform(0.8, 1.6, n)
    if offset:
        return standard_arms(factors)
    return tuple(Planar2Arm.from_links(m1=1.0 * f, m2=2.0 * f, l1=1.0, lc1=0.5, lc2=0.6, I1=0.12 * f,
                                       I2=0.25 * f, delta=0.0) for f in factors)


def test_diagonal_map_applies_per_agent_coefficients():
    rng = np.random.default_rng(0)
    n = 5
    m = DiagonalMap(2, 3, n)
    c = rng.normal(size=(2, 3, n))
    for o in range(2):
        for r in range(3):
            m.add(o, r, c[o, r])
    m.add(1, 2, 0.5)                         # adding twice accumulates
    x = rng.normal(size=(3, n))
    expected = np.einsum("orn,rn->on", c, x)
    expected[1] += 0.5 * x[2]
    np.testing.assert_allclose((m.matrix @ x.ravel()).reshape(2, n), expected, rtol=1e-14, atol=1e-14)


@pytest.mark.parametrize("n", [1, 6, DENSE_AGENTS])
@pytest.mark.parametrize("offset", [True, False])
@pytest.mark.parametrize("substeps", [1, 3])
def test_dense_held_step_equals_the_elementwise_rk4(n, offset, substeps):
    rng = np.random.default_rng(n + 10 * substeps)
    plant = Planar2Arm.plant(_arms(n, rng, offset=offset), 2)
    assert plant._dense
    y0 = np.vstack([rng.uniform(-np.pi, np.pi, (2, n)), rng.uniform(-2, 2, (2, n))])
    tau = rng.uniform(-20, 20, (2, n))
    h = 0.005 * substeps
    dense, elementwise = y0.copy(), y0.copy()
    plant.held_step(dense, tau, h, substeps)
    plant._elementwise_held_step(elementwise, tau, h / substeps, substeps)
    assert np.abs(dense - y0).max() > 1e-3               # the step moved the arms
    np.testing.assert_allclose(dense, elementwise, rtol=0, atol=ROUNDING * np.abs(y0).max())


def test_dense_held_step_matches_the_kernel_built_directly_and_reuses_it():
    rng = np.random.default_rng(4)
    models = _arms(6, rng)
    plant = Planar2Arm.plant(models, 2)
    y = np.vstack([rng.uniform(-1, 1, (2, 6)), rng.uniform(-1, 1, (2, 6))])
    tau = rng.uniform(-5, 5, (2, 6))
    direct = y.copy()
    ArmHoldKernel(np.array([m.a for m in models]), 0.005).step(direct, tau, 1)
    via_plant = y.copy()
    plant.held_step(via_plant, tau, 0.005, 1)
    np.testing.assert_array_equal(via_plant, direct)
    plant.held_step(via_plant, tau, 0.005, 1)
    assert list(plant._kernels) == [0.005]               # one kernel per RK4 step length


@pytest.mark.parametrize("n", [1, 6, DENSE_AGENTS])
def test_regressor_kernel_equals_y_a_and_y_transpose_s(n):
    """(Y â, Y^T s) from the kernel against the regressor Y of eq. (3) formed explicitly."""
    rng = np.random.default_rng(20 + n)
    plant = Planar2Arm.plant(_arms(n, rng), 2)
    q, qd, zeta, zeta_dot = (rng.uniform(-2, 2, (2, n)) for _ in range(4))
    ahat, s = rng.uniform(-3, 3, (4, n)), rng.uniform(-1, 1, (2, n))
    ya, yts = plant.regressor_products(q, qd, zeta, zeta_dot, ahat, s)
    ya_ref, yts_ref = Plant.regressor_products(plant, q, qd, zeta, zeta_dot, ahat, s)
    np.testing.assert_allclose(ya, ya_ref, rtol=0, atol=ROUNDING * np.abs(ya_ref).max())
    np.testing.assert_allclose(yts, yts_ref, rtol=0, atol=ROUNDING * np.abs(yts_ref).max())
    assert isinstance(plant._regressor_kernel, RegressorKernel)


def test_large_groups_and_gravity_use_the_elementwise_code():
    rng = np.random.default_rng(5)
    assert not Planar2Arm.plant(_arms(DENSE_AGENTS + 1, rng), 2)._dense
    heavy = tuple(Planar2Arm.from_links(m1=1.0, m2=2.0, l1=1.0, lc1=0.5, lc2=0.6, I1=0.12, I2=0.25, gravity=9.81)
                  for _ in range(3))
    plant = Planar2Arm.plant(heavy, 2)
    assert plant.gravity and not plant._dense and plant._regressor_kernel is None
