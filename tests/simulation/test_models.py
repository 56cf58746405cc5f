"""Agent models as a registry (simulation.models): file entries, dof rules, parameters, and the
batched plants against simulation.arm's closed forms and an independent integrator."""
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from delaycons.simulation import arm
from delaycons.simulation.models import (MODELS, AgentModel, DoubleIntegrator, ModelSpecError, Planar2Arm,
                                         default_kind, standard_arms)

LINKS = {"m1": 1.5, "m2": 0.8, "l1": 0.6, "lc1": 0.3, "lc2": 0.3, "I1": 0.3, "I2": 0.25}


def test_registry_holds_one_class_per_kind():
    assert set(MODELS) == {"planar2", "double_integrator"}
    for kind, cls in MODELS.items():
        assert issubclass(cls, AgentModel) and cls.kind == kind
    assert Planar2Arm.fixed_dof == 2 and DoubleIntegrator.fixed_dof is None
    assert (Planar2Arm.controller, DoubleIntegrator.controller) == ("slotine-li", "remark3")


def test_from_spec_reads_links_and_parameters():
    arm_ = Planar2Arm.from_spec({"links": LINKS}, where="agents[0].model", agent=1)
    np.testing.assert_array_equal(arm_.a, arm.minimal_parameters(**LINKS))
    assert arm_.links == LINKS and not arm_.gravity and arm_.parameters.shape == (4,)
    assert not arm_.a.flags.writeable
    with_g = Planar2Arm.from_spec({"links": LINKS, "gravity": 9.81}, where="model", agent=1)
    assert with_g.gravity and with_g.group_key == ("planar2", 6)
    direct = Planar2Arm.from_spec({"a": arm_.a.tolist()}, where="model", agent=1)
    assert direct == arm_ and hash(direct) == hash(arm_)
    assert DoubleIntegrator.from_spec({}, where="model", agent=1) == DoubleIntegrator()
    np.testing.assert_array_equal(DoubleIntegrator().parameters, [1.0])


@pytest.mark.parametrize("spec, message", [
    ({"links": {**LINKS, "m1": -1.0}}, "agents[3].model.links.m1 must be > 0, got -1.0"),
    ({"links": {**LINKS, "m2": "heavy"}}, "agents[3].model.links.m2 must be a number"),
    ({"links": {k: v for k, v in LINKS.items() if k != "I2"}}, "agents[3].model.links: missing 'I2'"),
    ({"links": {**LINKS, "mass": 1.0}}, "agents[3].model.links: unknown key 'mass'"),
    ({"links": LINKS, "a": [1, 1, 0, 0]}, "give either 'links' or 'a', not both"),
    ({"a": [1.0, 0.5, 0.2]}, "agent 4: the minimal parameter vector a must have 4 entries"),
    ({"a": [1.0, 0.5, 0.2, 0.1], "gravity": 9.81}, "needs a with 6 entries"),
    ({"gravity": -1.0, "links": LINKS}, "agents[3].model.gravity must be >= 0"),
    ({}, "needs 'links' (physical data) or 'a'"),
])
def test_bad_arm_entries_name_the_entry(spec, message):
    with pytest.raises(ModelSpecError) as info:
        Planar2Arm.from_spec(spec, where="agents[3].model", agent=4)
    assert message in str(info.value)


def test_double_integrator_refuses_gravity_and_dof_rules_are_per_kind():
    DoubleIntegrator.from_spec({"gravity": 0.0}, where="model", agent=1)
    with pytest.raises(ModelSpecError, match=r"model.gravity must be 0 for a double_integrator"):
        DoubleIntegrator.from_spec({"gravity": 9.81}, where="model", agent=1)
    with pytest.raises(ModelSpecError, match="dof = 3, but planar2 agents have dof 2"):
        Planar2Arm.check_dof(3)
    DoubleIntegrator.check_dof(7)


def test_default_kind_follows_the_keys_a_kind_owns():
    assert default_kind({"links": LINKS}) == "planar2"
    assert default_kind({"a": [1, 1, 0, 0]}) == "planar2"
    assert default_kind({}) == default_kind({"gravity": 0.0}) == "double_integrator"


def test_standard_arms_are_slotine_and_li_scaled():
    """Slotine & Li's textbook arm (m1 = 1, m2 = 2, l1 = 1, lc1 = 0.5, lc2 = 0.6, I1 = 0.12,
    I2 = 0.25, delta = 30 deg): a1 = I1 + m1 lc1^2 + I2 + m2 (l1^2 + lc2^2) = 3.34 at f = 1."""
    arms = standard_arms()
    assert len(arms) == 6 and len({a.a.tobytes() for a in arms}) == 6
    np.testing.assert_allclose(arms[0].a, [3.34, 0.97, 1.2 * math.cos(math.pi / 6), 1.2 * math.sin(math.pi / 6)],
                               rtol=1e-14)
    np.testing.assert_allclose(standard_arms((2.0,))[0].a[:2], 2 * np.array([3.34, 0.97]), rtol=1e-14)


#: more arms than the dense kernels take (simulation.kernels.DENSE_AGENTS): the elementwise code
MANY = 30


def _arms_and_states(seed, gravity=False, n=7):
    rng = np.random.default_rng(seed)
    models = [Planar2Arm.from_links(m1=1.0 + f, m2=0.5 + f, l1=0.7, lc1=0.3, lc2=0.35, I1=0.05 * (1 + f),
                                    I2=0.03 * (1 + f), delta=0.0 if gravity else 0.4 * f,
                                    gravity=9.81 if gravity else 0.0)
              for f in rng.uniform(0, 1, n)]
    a = np.stack([mod.a for mod in models])
    q, qd, z, zd, tau, s = (rng.normal(size=(n, 2)) for _ in range(6))
    ahat = rng.normal(size=(n, a.shape[1]))
    return models, a, q, qd, z, zd, tau, ahat, s


@pytest.mark.parametrize("gravity, n", [(False, 7), (False, MANY), (True, 7)])
def test_batched_arm_plant_matches_the_closed_forms(gravity, n):
    """Coordinate-major kernels against simulation.arm (agent-major, written separately): a few
    arms (the dense kernels without gravity), many (the elementwise code), with gravity."""
    models, a, q, qd, z, zd, tau, ahat, s = _arms_and_states(3, gravity, n)
    plant = Planar2Arm.plant(models, 2)
    assert plant.dense == (not gravity and n == 7)
    np.testing.assert_allclose(plant.acceleration(q.T, qd.T, tau.T).T, arm.forward_dynamics(q, qd, tau, a),
                               rtol=1e-12, atol=1e-12)
    y = arm.regressor(q, qd, z, zd, p=a.shape[1])                 # (N, 2, p)
    ya, yts = plant.regressor_products(q.T, qd.T, z.T, zd.T, ahat.T, s.T)
    np.testing.assert_allclose(ya.T, np.einsum("nij,nj->ni", y, ahat), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(yts.T, np.einsum("nij,ni->nj", y, s), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(plant.regressor(q.T, qd.T, z.T, zd.T), np.transpose(y, (1, 2, 0)), rtol=0, atol=0)
    np.testing.assert_allclose(plant.smallest_inertia(), arm.smallest_inertia_eigenvalue(a), rtol=0)
    sub = plant.subset(np.array([4, 1]))
    np.testing.assert_allclose(sub.acceleration(q[[4, 1]].T, qd[[4, 1]].T, tau[[4, 1]].T).T,
                               arm.forward_dynamics(q[[4, 1]], qd[[4, 1]], tau[[4, 1]], a[[4, 1]]), rtol=1e-12)


@pytest.mark.parametrize("n", [7, MANY])
def test_held_step_is_classical_rk4_against_dop853(n):
    """One sample of the zero-order hold: RK4 with `substeps` steps has error O(h^5) per step.
    Against DOP853 (rtol 1e-13) the error of 1 and of 2 substeps must fall by about 2^4, for a
    few arms (the dense kernel) and for many (the Runge-Kutta-Nystroem form, elementwise)."""
    models, a, q, qd, _, _, tau, _, _ = _arms_and_states(5, n=n)
    plant = Planar2Arm.plant(models, 2)
    h = 0.05

    def f(_, y):
        yy = y.reshape(4, -1)
        return np.r_[yy[2:], plant.acceleration(yy[:2], yy[2:], tau.T)].ravel()

    y0 = np.r_[q.T, qd.T]
    exact = solve_ivp(f, (0, h), y0.ravel(), method="DOP853", rtol=1e-13, atol=1e-15).y[:, -1].reshape(4, -1)
    errs = []
    for substeps in (1, 2):
        y = y0.copy()
        plant.held_step(y, tau.T, h, substeps)
        errs.append(np.abs(y - exact).max())
    # local error of RK4 over h: C h^5 for one step, 2 C (h/2)^5 = C h^5 / 16 for two
    assert 10 < errs[0] / errs[1] < 40, errs
    # a strided view into a larger state (one group of a mixed batch) is advanced in place
    big = np.zeros((6, n + 2))
    big[:4, 1:n + 1] = y0
    view = big[:4, 1:n + 1]
    assert not view.flags.c_contiguous
    plant.held_step(view, tau.T, h, 1)
    y1 = y0.copy()
    plant.held_step(y1, tau.T, h, 1)
    np.testing.assert_array_equal(big[:4, 1:n + 1], y1)
    assert not big[:, [0, n + 1]].any()


#: the Runge-Kutta-Nystroem step and the stage-by-stage RK4 are the same polynomial in h with
#: the products rearranged: they differ by the rounding of some hundred float64 operations on
#: O(1) numbers, so they agree to 1e-12 of the state's scale
ROUNDING = 1e-12


@pytest.mark.parametrize("offset", [True, False])
@pytest.mark.parametrize("substeps", [1, 3])
def test_nystroem_held_step_equals_the_elementwise_rk4(offset, substeps):
    """Many arms without gravity step by classical RK4 written on accelerations only: it must
    equal the four-stage elementwise RK4 (k1..k4 on [q; q̇]) to rounding, with the centre of
    mass off link 2's axis on either side (a4 of both signs) or on it (a4 = 0)."""
    rng = np.random.default_rng(7 + substeps)
    factors = rng.uniform(0.5, 2.0, MANY)
    deltas = rng.uniform(-1.2, 1.2, MANY) if offset else np.zeros(MANY)
    models = [Planar2Arm.from_links(m1=1.0 * f, m2=2.0 * f, l1=1.0, lc1=0.5, lc2=0.6, I1=0.12 * f, I2=0.25 * f,
                                    delta=d) for f, d in zip(factors, deltas)]
    plant = Planar2Arm.plant(models, 2)
    assert not plant.dense and (np.any(plant.a4 > 0) and np.any(plant.a4 < 0) if offset else not plant.offset)
    y0 = np.vstack([rng.uniform(-np.pi, np.pi, (2, MANY)), rng.uniform(-3, 3, (2, MANY))])
    tau = rng.uniform(-20, 20, (2, MANY))
    h = 0.005 * substeps
    nystroem, elementwise = y0.copy(), y0.copy()
    plant.held_step(nystroem, tau, h, substeps)
    assert plant._hold is not None                       # the step took the Nystroem form
    plant._elementwise_held_step(elementwise, tau, h / substeps, substeps)
    assert np.abs(elementwise - y0).max() > 1e-2         # the arms moved
    np.testing.assert_allclose(nystroem, elementwise, rtol=0, atol=ROUNDING * np.abs(y0).max())


def test_held_step_reuses_the_regressors_trigonometry_only_at_its_state():
    """The sampled controller evaluates Y at the sample's state and then holds its torque from
    it: the first stage then takes cos q2 and sin q2 from the regressor. That must give the
    elementwise RK4 step to rounding, and a state whose q2 differs from the regressor's must
    not take them (a stale cosine would move the step by about the change in q2)."""
    models, a, q, qd, z, zd, tau, ahat, s = _arms_and_states(8, n=MANY)
    plant = Planar2Arm.plant(models, 2)
    y0 = np.r_[q.T, qd.T]
    plant.regressor_products(q.T, qd.T, z.T, zd.T, ahat.T, s.T)
    elementwise = y0.copy()
    plant._elementwise_held_step(elementwise, tau.T, 0.01, 1)
    reused = y0.copy()
    plant.held_step(reused, tau.T, 0.01, 1)
    np.testing.assert_allclose(reused, elementwise, rtol=0, atol=ROUNDING * np.abs(y0).max())
    moved = y0.copy()
    moved[1] += 0.1                                      # not the state the regressor saw
    expected = moved.copy()
    plant._elementwise_held_step(expected, tau.T, 0.01, 1)
    plant.held_step(moved, tau.T, 0.01, 1)
    np.testing.assert_allclose(moved, expected, rtol=0, atol=ROUNDING * np.abs(y0).max())


def test_gravity_arms_keep_the_elementwise_rk4():
    """With gravity, q̈ depends on q1 too: those arms step by the stage-by-stage RK4, exactly."""
    models, a, q, qd, _, _, tau, _, _ = _arms_and_states(6, gravity=True, n=MANY)
    plant = Planar2Arm.plant(models, 2)
    y0 = np.r_[q.T, qd.T]
    held, elementwise = y0.copy(), y0.copy()
    plant.held_step(held, tau.T, 0.01, 2)
    plant._elementwise_held_step(elementwise, tau.T, 0.005, 2)
    np.testing.assert_array_equal(held, elementwise)
    assert plant._hold is None


def test_double_integrator_held_step_is_exact():
    """q̈ = τ constant: q(h) = q + h q̇ + h^2 τ / 2, q̇(h) = q̇ + h τ (closed form)."""
    plant = DoubleIntegrator.plant([DoubleIntegrator()] * 3, 2)
    rng = np.random.default_rng(2)
    q, qd, tau = (rng.normal(size=(2, 3)) for _ in range(3))
    y = np.r_[q, qd]
    plant.held_step(y, tau, 0.3, 4)
    np.testing.assert_allclose(y, np.r_[q + 0.3 * qd + 0.045 * tau, qd + 0.3 * tau], rtol=1e-15)
    ya, yts = plant.regressor_products(q, qd, q, tau, np.ones((1, 3)), qd)
    np.testing.assert_allclose(ya, tau)                              # Y(ζ̇) a = ζ̇ with a = [1]
    np.testing.assert_allclose(yts, (tau * qd).sum(axis=0)[None, :])
