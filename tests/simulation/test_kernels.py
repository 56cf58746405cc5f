"""Small-network kernels (simulation.kernels): the dense block-diagonal forms of the planar arm's
held RK4 step and of Slotine-Li's regressor products against the elementwise code they stand in
for (the same maths rearranged, so they must agree to rounding), and which plants use them."""
import numpy as np
import pytest

from delaycons.simulation import Planar2Arm, standard_arms
from delaycons.simulation.kernels import DENSE_AGENTS, ArmHoldKernel, DiagonalMap, RegressorKernel
from delaycons.simulation.models import Plant

from _compiled import require_built, skip_without_compiler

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


# ---------------------------------------------------------------------- the fused sampled step
def _arm_network_scenario(n, rng, *, history="zero", offset=True, delay_steps=None, leader=None, duration=2.0):
    """n arms on a directed ring plus random links, w != b, distinct whole-step delays (5 ms)."""
    from delaycons.analysis.network import Network
    from delaycons.simulation import ControllerSettings, Scenario, SimulationSettings

    h = 0.005
    edges = [(i + 1, (i - 1) % n + 1) for i in range(n)] if n > 1 else []
    for i in range(n):
        j = int(rng.integers(n))
        if n > 2 and j != i and (i + 1, j + 1) not in edges:
            edges.append((i + 1, j + 1))
    lags = rng.integers(1, 60, len(edges)) if delay_steps is None else np.resize(delay_steps, len(edges))
    rows = [(to, frm, rng.uniform(0.2, 1.0), rng.uniform(0.2, 1.0), h * lag) for (to, frm), lag in zip(edges, lags)]
    net = Network.from_edges(n, rows, dof=2, leader=leader)
    return Scenario(network=net, models=_arms(n, rng, offset=offset), q0=rng.uniform(-1, 1, (n, 2)),
                    qdot0=rng.uniform(-1, 1, (n, 2)), controller=ControllerSettings(K=30.0, Gamma=3.0, ahat0=0.1),
                    simulation=SimulationSettings(duration=duration, sample_period=h, history=history))


def _generic_and_fused(monkeypatch, sc, **options):
    from delaycons.simulation import simulate
    import delaycons.simulation.steppers as steppers

    fused = simulate(sc, record_every=1, **options)
    with monkeypatch.context() as m:
        m.setattr(steppers, "fused_arm_step", lambda *args, **kwargs: None)
        generic = simulate(sc, record_every=1, **options)
    return fused, generic


#: the two fused steps: the compiled one (simulation.native) and the numpy kernel
KERNELS = ("native", "numpy")


@pytest.fixture(params=KERNELS)
def kernel(request, monkeypatch):
    """Run the test with the compiled step, then with the numpy kernel (DELAYCONS_NATIVE=0)."""
    from delaycons.simulation import native

    monkeypatch.setenv(native.NATIVE_VARIABLE, "1" if request.param == "native" else "0")
    if request.param == "native":
        require_built()
    return request.param


def test_the_compiled_step_is_built():
    """Where a C compiler is at hand the install builds the extension: its absence would make the
    simulator quietly fall back to the numpy kernels."""
    from delaycons.simulation import native

    skip_without_compiler()
    assert native.built()


@pytest.mark.parametrize("n, history, offset, substeps",
                         [(6, "zero", True, 1), (6, "constant", False, 2), (1, "zero", True, 1),
                          (DENSE_AGENTS, "constant", True, 1)])
def test_fused_sampled_step_equals_the_generic_step(monkeypatch, kernel, n, history, offset, substeps):
    """The fused step (one kernel for protocol, controller and plant; compiled or numpy) is the
    generic sampled step rearranged: over 400 samples every recorded quantity agrees to rounding
    (the sums are formed in another order; 400 steps of a stable loop amplify that little)."""
    rng = np.random.default_rng(n + substeps)
    sc = _arm_network_scenario(n, rng, history=history, offset=offset)
    fused, generic = _generic_and_fused(monkeypatch, sc, substeps=substeps)
    for name in ("q", "qdot", "v", "ahat", "tau"):
        a, b = getattr(fused, name), getattr(generic, name)
        scale = max(1.0, float(np.abs(b).max()))
        assert np.abs(a - b).max() <= 10 * ROUNDING * scale, name
    assert fused.statistics.rhs_evaluations == generic.statistics.rhs_evaluations


def test_compiled_step_on_many_arms_equals_the_generic_step(monkeypatch, kernel):
    """Beyond the dense kernels' size only the compiled step is fused; it still is the generic step."""
    rng = np.random.default_rng(5)
    sc = _arm_network_scenario(3 * DENSE_AGENTS, rng, history="constant", duration=1.0)
    assert _is_fused(sc) == (kernel == "native")
    if kernel == "native":
        fused, generic = _generic_and_fused(monkeypatch, sc, substeps=2)
        for name in ("q", "qdot", "v", "ahat", "tau"):
            a, b = getattr(fused, name), getattr(generic, name)
            assert np.abs(a - b).max() <= 10 * ROUNDING * max(1.0, float(np.abs(b).max())), name


def test_compiled_step_refuses_a_state_it_cannot_write():
    from delaycons.simulation import native

    require_built()
    step = native.NativeArmStep(a=np.tile([3.0, 1.0, 0.5, 0.1], (2, 1)), K=[1.0, 1.0], Gamma=[1.0, 1.0],
                                d_w=[1.0, 1.0], d_b=[1.0, 1.0], d_t=[1.0, 1.0], to=[0, 1], frm=[1, 0],
                                w=[1.0, 1.0], b=[1.0, 1.0], lag=[2, 3], history=np.zeros((6, 2)), h=0.01,
                                substeps=1)
    for bad in (np.zeros((10, 3)), np.zeros((2, 10)).T, np.zeros((10, 2), dtype=np.float32)):
        with pytest.raises(ValueError, match="C-contiguous"):
            step.evaluate(0, bad)
    x = np.zeros((10, 2))
    x[2] = [1.0, -1.0]                  # q̇: the controls and the plant move it
    step.evaluate(0, x)
    step.advance(0, x)
    assert np.all(np.isfinite(x)) and step.statistics["rhs_evaluations"] == 1 and np.any(x[:2] != 0)


def _is_fused(sc) -> bool:
    from delaycons.simulation.closed_loop import ClosedLoop
    from delaycons.simulation.packets import make_delay_lines
    from delaycons.simulation.steppers import SampledStepper

    loop = ClosedLoop([sc])
    lines = make_delay_lines(loop, [sc], 0.005, 10, packets=True, interpolation="linear",
                             history=np.array([sc.simulation.history] * loop.n))
    return SampledStepper(loop, lines, 0.005, 10).fused is not None


def test_fused_sampled_step_is_what_the_paper_scenario_runs_and_matches_the_generic_step(monkeypatch, kernel):
    from delaycons.reports.load import builtin_path, load_scenario
    from delaycons.simulation.closed_loop import ClosedLoop
    from delaycons.simulation.packets import make_delay_lines
    from delaycons.simulation.steppers import SampledStepper

    paper = load_scenario(builtin_path("paper-leaderless"))
    loop = ClosedLoop([paper])
    lines = make_delay_lines(loop, [paper], 0.005, 10, packets=True, interpolation="linear",
                             history=np.array(["zero"] * paper.network.n))
    assert SampledStepper(loop, lines, 0.005, 10).fused is not None
    fused, generic = _generic_and_fused(monkeypatch, paper, duration=2.0)
    assert np.abs(fused.q - generic.q).max() <= 10 * ROUNDING * np.abs(generic.q).max()


def test_fused_sampled_step_is_left_out_where_it_would_differ(kernel):
    """Off-grid delays (linear interpolation), a leader, gravity, more arms than the dense
    kernels take (numpy kernel only), packet links: the generic step runs."""
    from delaycons.reports.load import builtin_path, load_scenario
    import dataclasses

    fused = _is_fused
    rng = np.random.default_rng(11)
    assert fused(_arm_network_scenario(6, rng))
    assert not fused(_arm_network_scenario(6, rng, delay_steps=[10.5, 20, 30]))
    assert fused(_arm_network_scenario(DENSE_AGENTS + 1, rng)) == (kernel == "native")
    heavy = _arm_network_scenario(3, rng)
    heavy = dataclasses.replace(heavy, models=tuple(Planar2Arm.from_links(
        m1=1.0, m2=2.0, l1=1.0, lc1=0.5, lc2=0.6, I1=0.12, I2=0.25, gravity=9.81) for _ in range(3)))
    assert not fused(heavy)
    assert not fused(load_scenario(builtin_path("paper-leader")))
    assert not fused(load_scenario(builtin_path("real-links")))
