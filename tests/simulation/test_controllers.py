"""Tracking controllers (simulation.controllers): Slotine-Li's law and adaptation (eqs. 10-12)
against the regressor of simulation.arm and the error dynamics of eq. (12); Remark 3's law."""
import numpy as np
import pytest

from delaycons.simulation import arm
from delaycons.simulation.controllers import CONTROLLERS, Remark3, SlotineLi
from delaycons.simulation.models import DoubleIntegrator, Planar2Arm
from delaycons.simulation.protocol import Reference


def _arms(seed):
    rng = np.random.default_rng(seed)
    models = [Planar2Arm.from_links(m1=1.2 + f, m2=0.6 + f, l1=0.6, lc1=0.3, lc2=0.3, I1=0.1, I2=0.08, delta=0.3 * f)
              for f in rng.uniform(0, 1, 5)]
    q, qd, qr_d, qr_dd = (rng.normal(size=(2, 5)) for _ in range(4))
    ahat = rng.normal(size=(4, 5))
    gains = {"K": rng.uniform(5, 40, 5), "Gamma": rng.uniform(0.5, 3, 5), "k": np.ones(5), "ahat0": np.zeros(5)}
    return models, q, qd, Reference(qr_d, qr_dd), ahat, gains


def test_registry():
    assert CONTROLLERS == {"slotine-li": SlotineLi, "remark3": Remark3}
    assert SlotineLi.state == "ahat" and Remark3.state is None


def test_slotine_li_is_eqs_10_and_11():
    """τ = Y(q, q̇, q̇_r, q̈_r) â - K s and â̇ = -Γ Y^T s with s = q̇ - q̇_r, Y from simulation.arm."""
    models, q, qd, ref, ahat, gains = _arms(1)
    ctrl = SlotineLi(Planar2Arm.plant(models, 2), gains)
    tau, rate = np.empty((2, 5)), np.empty((4, 5))
    ctrl.evaluate(q, qd, ahat, ref, tau, rate)
    y = arm.regressor(q.T, qd.T, ref.velocity.T, ref.acceleration.T)    # (N, 2, 4)
    s = (qd - ref.velocity).T
    np.testing.assert_allclose(tau.T, np.einsum("nij,jn->ni", y, ahat) - gains["K"][:, None] * s, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(rate.T, -gains["Gamma"][:, None] * np.einsum("nij,ni->nj", y, s), rtol=1e-12, atol=1e-12)
    assert ctrl.initial_state().shape == (4, 5) and not ctrl.initial_state().any()
    label, lr = ctrl.local_rate()
    np.testing.assert_allclose(lr, gains["K"] / arm.smallest_inertia_eigenvalue(np.stack([m.a for m in models])))


def test_exact_parameters_give_the_error_dynamics_of_eq_12():
    """With â = a the closed loop is M(q) ṡ + C(q, q̇) s = -K s (eq. 12 with Δa = 0): the plant's
    q̈ under τ, minus q̈_r, is ṡ; checked with simulation.arm's M and C."""
    models, q, qd, ref, _, gains = _arms(2)
    plant = Planar2Arm.plant(models, 2)
    a = np.stack([m.a for m in models]).T
    tau = np.empty((2, 5))
    SlotineLi(plant, gains).evaluate(q, qd, a, ref, tau, np.empty((4, 5)))
    sdot = plant.acceleration(q, qd, tau) - ref.acceleration
    s = qd - ref.velocity
    lhs = (np.einsum("nij,nj->ni", arm.inertia(q.T, a.T), sdot.T)
           + np.einsum("nij,nj->ni", arm.coriolis(q.T, qd.T, a.T), s.T))
    np.testing.assert_allclose(lhs, -gains["K"][:, None] * s.T, rtol=1e-10, atol=1e-10)


def test_remark3_law_and_its_sliding_loop():
    """τ = q̈_r - k s on q̈ = τ gives ṡ = q̈ - q̈_r = -k s (the sliding loop of Remark 3)."""
    rng = np.random.default_rng(3)
    q, qd, qr_d, qr_dd = (rng.normal(size=(3, 4)) for _ in range(4))
    k = np.array([0.5, 1.0, 2.0, 0.05])
    plant = DoubleIntegrator.plant([DoubleIntegrator()] * 4, 3)
    ctrl = Remark3(plant, {"k": k})
    tau = np.empty((3, 4))
    ctrl.evaluate(q, qd, None, Reference(qr_d, qr_dd), tau, None)
    sdot = plant.acceleration(q, qd, tau) - qr_dd
    np.testing.assert_allclose(sdot, -k * (qd - qr_d), rtol=1e-14, atol=1e-14)
    assert ctrl.local_rate()[0] == "k" and np.array_equal(ctrl.local_rate()[1], k)
    sub = ctrl.subset(np.array([3]))
    assert sub.plant.n == 1 and sub.gains["k"].tolist() == [0.05]


@pytest.mark.parametrize("cls", [SlotineLi, Remark3])
def test_subset_is_the_same_law_on_fewer_agents(cls):
    models, q, qd, ref, ahat, gains = _arms(4)
    plant = Planar2Arm.plant(models, 2) if cls is SlotineLi else DoubleIntegrator.plant([DoubleIntegrator()] * 5, 2)
    full, part = cls(plant, gains), cls(plant, gains).subset(np.array([0, 3]))
    tau, tau_s = np.empty((2, 5)), np.empty((2, 2))
    rate, rate_s = np.empty((4, 5)), np.empty((4, 2))
    st = ahat if cls is SlotineLi else None
    full.evaluate(q, qd, st, ref, tau, rate if st is not None else None)
    part.evaluate(q[:, [0, 3]], qd[:, [0, 3]], None if st is None else st[:, [0, 3]],
                  Reference(ref.velocity[:, [0, 3]], ref.acceleration[:, [0, 3]]), tau_s,
                  rate_s if st is not None else None)
    np.testing.assert_allclose(tau_s, tau[:, [0, 3]], rtol=1e-15)
