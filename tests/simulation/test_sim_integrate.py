"""The network integrator: Remark 3 expansion, continuous-mode order and DOP853 agreement,
the paper scenarios, batching, and divergence detection."""
import dataclasses

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from delaycons.analysis.network import Network, make_leader
from delaycons.reports.load import builtin_path, load_scenario
from delaycons.simulation.arm import minimal_parameters
from delaycons.simulation.controller import double_integrator_torque, reference_acceleration, reference_velocity
from delaycons.simulation.integrate import SimulationDiverged, simulate
from delaycons.simulation.scenario import AgentModel, ControllerSettings, Scenario, SimulationSettings

VBAR_PAPER = np.array([3.0, -2.0]) / 7.0  # eq. (5) for the reconstructed graph = the paper's [0.4286, -0.2857]


def _standard_arms():
    """Six 'standard two-DOF planar robots': Slotine & Li's textbook arm (m1 = 1, l1 = 1, m2 = 2,
    lc1 = 0.5, lc2 = 0.6, I1 = 0.12, I2 = 0.25, delta = 30 deg) with masses and inertias scaled."""
    return tuple(AgentModel("planar2", minimal_parameters(m1=f, m2=2.0 * f, l1=1.0, lc1=0.5, lc2=0.6,
                                                           I1=0.12 * f, I2=0.25 * f, delta=np.pi / 6))
                 for f in (1.0, 1.2, 0.9, 1.4, 1.1, 1.3))


def _di_ring_scenario(*, delays=(0.2, 0.4, 0.2, 0.4), k=1.0, duration=3.0, h=0.05, mode="continuous"):
    """Four double integrators (Remark 3, m = 2): ring 1<-4<-3<-2<-1 plus link 3 <- 1."""
    edges = [(1, 4, 1.0, 1.5, delays[0]), (2, 1, 0.8, 1.2, delays[1]), (3, 2, 1.2, 1.0, delays[2]),
             (4, 3, 1.0, 0.7, delays[3]), (3, 1, 0.5, 0.9, delays[0])]
    net = Network.from_edges(4, edges, dof=2)
    q0 = np.array([[0.3, -0.2], [1.0, 0.5], [-0.4, 0.1], [0.2, 0.8]])
    qd0 = np.array([[0.5, 0.1], [-0.2, 0.3], [0.1, -0.4], [0.6, 0.2]])
    return Scenario(network=net, models=tuple(AgentModel("double_integrator") for _ in range(4)), q0=q0, qdot0=qd0,
                    controller=ControllerSettings(k=k), simulation=SimulationSettings(duration=duration, sample_period=h,
                                                                                     mode=mode), name="di-ring")


def test_remark3_expansion():
    """τ = q̈_r - k s with q̇_r (eq. 6) equals Remark 3's closed-loop right-hand side."""
    rng = np.random.default_rng(5)
    n, m, k = 7, 3, 1.7
    q, qd, v, vdot, sq, sqd = (rng.normal(size=(n, m)) for _ in range(6))
    d_w, d_t = rng.uniform(0.5, 2, (n, 1)), rng.uniform(1, 3, (n, 1))
    qr_d = reference_velocity(q, v, sq, d_w, d_t)
    qr_dd = reference_acceleration(qd, vdot, sqd, d_w, d_t)
    tau = double_integrator_torque(qr_dd, qd - qr_d, k)
    # Remark 3: -sum w (q̇_i - q̇_j(t-T)) - k sum w (q_i - q_j(t-T)) + D_T (v̇ + k v) - k q̇
    remark3 = -(d_w * qd - sqd) - k * (d_w * q - sq) + d_t * (vdot + k * v) - k * qd
    np.testing.assert_allclose(tau, remark3, rtol=1e-13, atol=1e-13)


def _method_of_steps(sc: Scenario, interval: float, rtol=1e-10, atol=1e-12):
    """Remark 3 as a DDE, solved with DOP853 on intervals of length ``interval`` (every delay is a
    multiple of it, so each interval is an ODE driven by earlier intervals' dense output)."""
    net = sc.network
    n, m, k = net.n, net.dof, sc.controller.k
    W, B, T = net.W, net.B, net.T
    lag = np.rint(T / interval).astype(int)
    d_w, d_b = W.sum(1)[:, None], B.sum(1)[:, None]
    d_t = 1.0 + (W * T).sum(1)[:, None]
    sols = []
    y0 = np.concatenate([sc.q0.ravel(), sc.qdot0.ravel(), sc.qdot0.ravel()])
    steps = int(round(sc.simulation.duration / interval))

    def past(j, t):
        if j < 0:
            return np.zeros((3, n, m))  # zero history (Section III-A)
        return sols[j](t).reshape(3, n, m)

    for j in range(steps):
        def rhs(t, y, j=j):
            q, qd, v = y.reshape(3, n, m)
            sq, sqd, sv = np.zeros((n, m)), np.zeros((n, m)), np.zeros((n, m))
            for i, l in zip(*np.nonzero(W)):
                zq, zqd, zv = past(j - lag[i, l], t - T[i, l])[:, l]
                sq[i] += W[i, l] * zq
                sqd[i] += W[i, l] * zqd
                sv[i] += B[i, l] * zv
            vdot = sv - d_b * v
            qdd = -(d_w * qd - sqd) - k * (d_w * q - sq) + d_t * (vdot + k * v) - k * qd
            return np.concatenate([qd.ravel(), qdd.ravel(), vdot.ravel()])
        sol = solve_ivp(rhs, (j * interval, (j + 1) * interval), y0, method="DOP853", rtol=rtol, atol=atol,
                        dense_output=True)
        assert sol.success
        sols.append(sol.sol)
        y0 = sol.y[:, -1]
    return y0.reshape(3, n, m)


def _final(r):
    return np.stack([r.q[-1], r.qdot[-1], r.v[-1]])


def test_continuous_mode_order_of_convergence():
    """Errors at h, h/2, h/4 against h/16 (delays multiples of h): classical RK4 with Hermite
    history must show order 4; the observed order is accepted in [3.5, 4.6]."""
    base = _di_ring_scenario(duration=3.0)
    hs = [0.1, 0.05, 0.025]
    ref = _final(simulate(base, sample_period=0.1 / 16))
    errs = [np.abs(_final(simulate(base, sample_period=h)) - ref).max() for h in hs]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.5) & (orders < 4.6)), (errs, orders)


def test_continuous_mode_agrees_with_dop853_method_of_steps():
    sc = _di_ring_scenario(duration=3.0)
    h = 0.05
    ours = _final(simulate(sc, sample_period=h))
    half = _final(simulate(sc, sample_period=h / 2))
    # order 4: error(h) ~ |y_h - y_{h/2}| * 16/15 (Richardson); allow a factor 2 and DOP853's tolerance
    tolerance = 2.0 * np.abs(ours - half).max() * 16.0 / 15.0 + 1e-8
    reference = _method_of_steps(sc, interval=0.2)
    err = np.abs(ours - reference).max()
    assert err <= tolerance, (err, tolerance)
    assert tolerance < 1e-4  # the comparison is not vacuous


def test_sampled_observer_keeps_vbar_exactly_and_double_integrators_reach_consensus():
    """Forward Euler at the samples conserves the discrete analogue of eq. (5)'s quantity."""
    sc = load_scenario(builtin_path("paper-leaderless"))
    di = dataclasses.replace(sc, models=tuple(AgentModel("double_integrator") for _ in range(6)))
    r = simulate(di)
    np.testing.assert_allclose(r.vbar_predicted, VBAR_PAPER, rtol=1e-12)
    # the roots (agents 1-2) hold v̄ to roundoff: no O(h) bias from the 5 ms Euler steps
    assert np.abs(r.v[-1, :2] - VBAR_PAPER).max() < 1e-10
    assert np.abs(r.v[-1] - VBAR_PAPER).max() < 1e-5
    assert r.velocity_error < 1e-3 and r.position_spread < 1e-2
    assert r.interpolation == "exact" and r.mode == "sampled" and r.history == "zero"


def _light_arms():
    """Arms of about a tenth of the shipped inertia (lambda_min(M) ~ 0.013 kg m^2)."""
    return tuple(AgentModel("planar2", minimal_parameters(m1=1.0 * f, m2=0.8 * f, l1=0.45, lc1=0.22, lc2=0.2,
                                                           I1=0.025 * f, I2=0.015 * f))
                 for f in (1.0, 1.2, 0.9, 1.4, 1.1, 1.3))


def test_too_light_arms_diverge_at_5ms():
    """K = 40 under a 5 ms zero-order hold needs h K < 2 lambda_min(M); here h K = 0.2 > 0.026."""
    sc = dataclasses.replace(load_scenario(builtin_path("paper-leaderless")), models=_light_arms())
    with pytest.raises(SimulationDiverged) as info:
        simulate(sc, duration=2.0)
    assert info.value.t < 1.0 and 1 <= info.value.agent <= 6
    assert info.value.quantity in ("q", "qdot", "v", "ahat", "tau")


@pytest.mark.parametrize("name", ["paper-leaderless", "paper-leader"])
def test_paper_scenarios(name):
    """Section V as shipped: 40 s, 5 ms sampled, K = 40 I, Gamma = 2 I, â(0) = 0, six arms."""
    sc = load_scenario(builtin_path(name))
    r = simulate(sc)
    assert r.t[-1] == pytest.approx(40.0) and r.ahat is not None and r.ahat.shape[2] == 4
    if name == "paper-leaderless":
        np.testing.assert_allclose(r.vbar_predicted, VBAR_PAPER, rtol=1e-12)
        assert np.abs(r.v[-1] - VBAR_PAPER).max() < 1e-5  # observer (eq. 4) at v̄ of eq. (5)
        # issue 4's targets at the end of the run
        assert r.velocity_error < 1e-3 and r.position_spread < 1e-2
        assert r.leader_tracking_error is None
    else:
        np.testing.assert_allclose(r.vbar_predicted, [1.5, 2.0])
        assert r.leader_tracking_error < 1e-2


def test_batch_equals_separate_runs():
    a = _di_ring_scenario(mode="sampled", h=0.01, duration=2.0)
    b = load_scenario(builtin_path("paper-leader"))
    b = dataclasses.replace(b, models=tuple(AgentModel("double_integrator") for _ in range(6)))
    b = dataclasses.replace(b, simulation=dataclasses.replace(b.simulation, duration=2.0, sample_period=0.01))
    ra, rb = simulate([a, b])
    sa, sb = simulate(a), simulate(b)
    np.testing.assert_array_equal(ra.q, sa.q)
    np.testing.assert_allclose(rb.q, sb.q, rtol=0, atol=1e-14)  # product order may differ
    assert rb.leader_tracking_error is not None and ra.leader_tracking_error is None


def test_divergence_named_for_negative_gain():
    sc = dataclasses.replace(_di_ring_scenario(mode="sampled", h=0.01, duration=20.0),
                             controller=ControllerSettings(k=-5.0))
    with pytest.raises(SimulationDiverged) as info:
        simulate(sc)
    err = info.value
    assert err.quantity in ("q", "qdot", "v", "tau") and 1 <= err.agent <= 4 and 0 < err.t <= 20.0
    assert "agent" in str(err)


def test_continuous_mode_rejects_step_above_min_delay():
    with pytest.raises(ValueError, match="smallest delay"):
        simulate(_di_ring_scenario(), sample_period=0.3)


def test_non_multiple_delays_are_interpolated_and_recorded():
    sc = _di_ring_scenario(delays=(0.213, 0.407, 0.2, 0.4), mode="sampled", h=0.01, duration=1.0)
    assert simulate(sc).interpolation == "linear"
    assert simulate(sc, mode="continuous").interpolation == "cubic Hermite"


def test_constant_history_vbar_and_progress_bar(capsys):
    """With history="constant" the observer conserves eq. (5)'s quantity including the history's
    integral sum gamma_i b_ij T_ij v_j(0); the run lands on that value (roots, to roundoff)."""
    sc = _di_ring_scenario(mode="sampled", h=0.01, duration=40.0)
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, history="constant"))
    r = simulate(sc, progress=True)
    assert r.history == "constant"
    assert np.abs(r.v[-1] - r.vbar_predicted).max() < 1e-9
    zero = simulate(dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, history="zero")))
    assert np.abs(zero.vbar_predicted - r.vbar_predicted).max() > 1e-2  # the option changes the answer
    assert "simulate" in capsys.readouterr().err
