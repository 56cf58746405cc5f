"""The steppers (simulation.steppers): continuous RK4 against the exact delay equation (scipy DOP853
by the method of steps) and its measured order, on and off the step grid; the sampled
zero-order hold's exact v̄; the stability limit a diverging run names."""
import dataclasses

import numpy as np
import pytest

from _dde import remark3_reference
from _scenarios import VBAR_PAPER, di_ring_scenario, light_arms, off_grid_scenario
from delaycons.analysis.graph import check_network
from delaycons.analysis.network import Network, make_leader
from delaycons.reports.load import builtin_path, load_scenario
from delaycons.reports.verify import compare
from delaycons.simulation import DoubleIntegrator, SimulationDiverged, simulate
from delaycons.simulation.arm import smallest_inertia_eigenvalue
from delaycons.simulation.steppers import MODES, RK4_REAL_STABILITY, STEPPERS, ContinuousStepper, SampledStepper


def _final(r):
    return np.stack([r.q[-1], r.qdot[-1], r.v[-1]])


def test_registry():
    assert STEPPERS == {"sampled": SampledStepper, "continuous": ContinuousStepper} and MODES == tuple(STEPPERS)


def test_rk4_real_stability_limit_is_the_root_of_the_stability_polynomial():
    """|R(z)| = 1 with R(z) = 1 + z + z^2/2 + z^3/6 + z^4/24 at z = -2.7853 (classical RK4)."""
    z = -RK4_REAL_STABILITY
    assert abs(abs(1 + z + z**2 / 2 + z**3 / 6 + z**4 / 24) - 1.0) < 1e-13
    zs = -np.linspace(0.01, RK4_REAL_STABILITY - 1e-9, 1000)
    assert np.all(np.abs(1 + zs + zs**2 / 2 + zs**3 / 6 + zs**4 / 24) < 1.0)


def test_continuous_mode_order_of_convergence():
    """Errors at h, h/2, h/4 against h/16 (delays multiples of h): classical RK4 with Hermite
    history must show order 4; the observed order is accepted in [3.5, 4.6]."""
    base = di_ring_scenario(duration=3.0)
    hs = [0.1, 0.05, 0.025]
    ref = _final(simulate(base, sample_period=0.1 / 16))
    errs = [np.abs(_final(simulate(base, sample_period=h)) - ref).max() for h in hs]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.5) & (orders < 4.6)), (errs, orders)


def test_continuous_mode_agrees_with_dop853_method_of_steps():
    sc = di_ring_scenario(duration=3.0)
    h = 0.05
    ours = _final(simulate(sc, sample_period=h))
    half = _final(simulate(sc, sample_period=h / 2))
    # order 4: error(h) ~ |y_h - y_{h/2}| * 16/15 (Richardson); allow a factor 2 and DOP853's tolerance
    tolerance = 2.0 * np.abs(ours - half).max() * 16.0 / 15.0 + 1e-8
    reference = remark3_reference(sc, 3.0, rtol=1e-10, atol=1e-12)
    err = np.abs(ours - reference).max()
    assert err <= tolerance, (err, tolerance)
    assert tolerance < 1e-4  # the comparison is not vacuous


def test_off_grid_delays_match_the_exact_delay_equation():
    """Five agents, W != B, delays 0.33339 ... 1.66695 s (none a multiple of 5 ms), h = 5 ms.
    The zero history switches on inside steps: the run must still match DOP853 (rtol 1e-12) to
    the Richardson estimate of its own fourth-order error, and the observer must sit on v̄ as
    the exact solution does (the first-order switch-on gave |v - v̄| = 2.6e-4 at the end)."""
    sc = off_grid_scenario(duration=20.0)
    ours = simulate(sc)
    half = simulate(sc, sample_period=0.0025)
    exact = remark3_reference(sc, 20.0)
    richardson = np.abs(_final(ours) - _final(half)).max() * 16.0 / 15.0
    err = np.abs(_final(ours) - exact).max()
    assert err <= 2.0 * richardson + 1e-11, (err, richardson)
    assert err < 1e-9                                        # not vacuous: first order gave ~1e-3
    assert ours.settings.interpolation == "cubic Hermite" and ours.statistics.split_steps > 0
    vbar = check_network(sc.network, sc.qdot0).vbar
    exact_obs = np.abs(exact[2] - vbar).max()
    assert abs(np.abs(ours.v[-1] - vbar).max() - exact_obs) < 1e-9


def test_off_grid_delays_keep_fourth_order():
    """Halving h divides the error against DOP853 by about 16 with delays off the grid (the
    measured order, log2 of the ratio, in [3.5, 4.6]); errors stay far above DOP853's 1e-12."""
    sc = off_grid_scenario(duration=10.0)
    exact = remark3_reference(sc, 10.0)
    errs = [np.abs(_final(simulate(sc, sample_period=h)) - exact).max() for h in (0.02, 0.01, 0.005)]
    orders = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all((orders > 3.5) & (orders < 4.6)), (errs, orders)
    assert errs[-1] > 1e-11


def test_constant_history_keeps_fourth_order_with_one_level_fewer_of_cuts():
    """The constant history (each link delivers its sender's value at t = 0 before T_ij) with a
    leader: the switch-on kinks are order 1, so the stepper cuts orders 1 and 2 only, and still
    converges at order 4 against DOP853 with the same history (measured order in [3.5, 4.6])."""
    base = off_grid_scenario(duration=8.0)
    lead = make_leader([0.5, -0.5], [1.5, 2.0], [1, 4], [0.8, 1.1], [1.3, 0.9], [0.41237, 0.63331])
    net = base.network
    sc = dataclasses.replace(base, network=Network.from_arrays(net.n, net.to + 1, net.frm + 1, net.w, net.b,
                                                               net.delay, dof=2, leader=lead),
                             simulation=dataclasses.replace(base.simulation, history="constant"))
    exact = remark3_reference(sc, 8.0, history="constant")
    zero = remark3_reference(dataclasses.replace(sc, simulation=base.simulation), 8.0)
    assert np.abs(exact - zero).max() > 1e-2          # the two histories are different problems
    runs = [simulate(sc, sample_period=h) for h in (0.02, 0.01)]
    errs = [np.abs(_final(r) - exact).max() for r in runs]
    order = np.log2(errs[0] / errs[1])
    assert 3.5 < order < 4.6 and errs[1] < 1e-8, errs
    zero_runs = simulate(dataclasses.replace(sc, simulation=base.simulation), sample_period=0.01)
    assert runs[1].statistics.split_steps < zero_runs.statistics.split_steps


def test_off_grid_leader_links_keep_fourth_order():
    """A constant-velocity leader (eqs. 21, 23) on agents 1 and 4 with delays 0.41237 and
    0.63331 s: its switch-on and the jumps it sends through the network are breakpoints too.
    Against DOP853 with the leader's exact q_L(t): order in [3.5, 4.6]."""
    base = off_grid_scenario(duration=8.0)
    lead = make_leader([0.5, -0.5], [1.5, 2.0], [1, 4], [0.8, 1.1], [1.3, 0.9], [0.41237, 0.63331])
    net = base.network
    sc = dataclasses.replace(base, network=Network.from_arrays(net.n, net.to + 1, net.frm + 1, net.w, net.b,
                                                               net.delay, dof=2, leader=lead))
    exact = remark3_reference(sc, 8.0)
    errs = [np.abs(_final(simulate(sc, sample_period=h)) - exact).max() for h in (0.02, 0.01)]
    order = np.log2(errs[0] / errs[1])
    assert 3.5 < order < 4.6 and errs[1] < 1e-8, errs


def test_breakpoints_of_orders_up_to_two_are_what_fourth_order_needs():
    """Cutting steps only where inputs jump (order 0) leaves kinks inside steps: the order drops.
    With orders 0 and 1 the run is third order; with 0, 1 and 2 fourth (the default). The run
    records the order it split at."""
    sc = off_grid_scenario(duration=10.0)
    exact = remark3_reference(sc, 10.0)
    measured, split = {}, {}
    for order in (0, 1, 2, None):
        runs = [simulate(sc, sample_period=h, breakpoint_order=order) for h in (0.01, 0.005)]
        errs = [np.abs(_final(r) - exact).max() for r in runs]
        measured[order] = np.log2(errs[0] / errs[1])
        split[order] = (runs[0].settings.breakpoint_order, runs[0].statistics.split_steps)
    assert measured[1] < 3.3 and 3.5 < measured[2] < 4.6 and measured[None] == measured[2], measured
    assert ContinuousStepper.breakpoint_order == 2
    assert [split[o][0] for o in (0, 1, 2, None)] == [0, 1, 2, 2]
    assert split[0][1] < split[1][1] < split[2][1], split          # fewer orders, fewer steps cut


def test_breakpoint_order_is_refused_outside_continuous_mode_and_outside_0_to_2():
    sc = off_grid_scenario(duration=0.5)
    assert simulate(sc, mode="sampled", sample_period=0.005).settings.breakpoint_order is None
    with pytest.raises(ValueError, match="breakpoint_order applies to continuous mode only"):
        simulate(sc, mode="sampled", sample_period=0.005, breakpoint_order=1)
    for bad in (3, -1, 1.5, True):
        with pytest.raises(ValueError, match="breakpoint_order must be 0, 1 or 2"):
            simulate(sc, breakpoint_order=bad)


def test_sampled_observer_keeps_vbar_exactly_and_double_integrators_reach_consensus():
    """Forward Euler at the samples conserves the discrete analogue of eq. (5)'s quantity."""
    sc = load_scenario(builtin_path("paper-leaderless"))
    di = dataclasses.replace(sc, models=tuple(DoubleIntegrator() for _ in range(6)))
    r = simulate(di)
    cmp = compare(r, di, check_network(di.network, di.qdot0))
    np.testing.assert_allclose(cmp.vbar_predicted, VBAR_PAPER, rtol=1e-12)
    # the roots (agents 1-2) hold v̄ to roundoff: no O(h) bias from the 5 ms Euler steps
    assert np.abs(r.v[-1, :2] - VBAR_PAPER).max() < 1e-10
    assert np.abs(r.v[-1] - VBAR_PAPER).max() < 1e-5
    assert cmp.velocity_error < 1e-3 and cmp.position_spread < 1e-2
    st = r.settings
    assert st.interpolation == "exact" and st.mode == "sampled" and st.history == "zero"


def test_too_light_arms_diverge_at_5ms_and_the_error_names_the_stable_step():
    """K = 40 under a 5 ms zero-order hold needs h K < 2 lambda_min(M); here h K = 0.2 > 0.026."""
    sc = dataclasses.replace(load_scenario(builtin_path("paper-leaderless")), models=light_arms())
    with pytest.raises(SimulationDiverged) as info:
        simulate(sc, duration=2.0)
    err = info.value
    assert err.t < 1.0 and 1 <= err.agent <= 6
    assert err.quantity in ("q", "qdot", "v", "ahat", "tau")
    # the limit of the sampled loop: 2 lambda_min(M) / K over the agents (simulation.arm's closed form)
    lam = min(smallest_inertia_eigenvalue(arm_.a) for arm_ in light_arms())
    assert err.stable_step == pytest.approx(2.0 * lam / 40.0, rel=1e-12)
    assert err.stable_step < 0.005 and "max_i(K / lambda_min(M))" in str(err) and f"{err.stable_step:.3g}" in str(err)


def test_stiff_links_name_the_stable_continuous_step():
    """Weights of 1e3 at 5 ms: RK4 on the undelayed loop needs h max(d_w, d_b, k) < 2.785, so
    h < 2.785 / 1e3 s; the error says so, and a run below that step does not diverge."""
    edges = [(1, 2, 1e3, 1e3, 0.5), (2, 1, 1e3, 1e3, 0.5)]
    net = Network.from_edges(2, edges, dof=1)
    sc = dataclasses.replace(di_ring_scenario(), network=net, models=(DoubleIntegrator(),) * 2,
                             q0=np.array([[0.1], [-0.2]]), qdot0=np.array([[0.3], [0.1]]))
    with pytest.raises(SimulationDiverged) as info:
        simulate(sc, sample_period=0.005, duration=2.0)
    err = info.value
    assert err.stable_step == pytest.approx(RK4_REAL_STABILITY / 1e3, rel=1e-12)
    assert "2.785 / max_i(d_w)" in str(err) or "2.785 / max_i(d_b)" in str(err)
    simulate(sc, sample_period=0.002, duration=2.0)          # 0.002 < 0.00279: stable


def test_continuous_mode_rejects_step_above_min_delay():
    with pytest.raises(ValueError, match="smallest delay"):
        simulate(di_ring_scenario(), sample_period=0.3)


def test_non_multiple_delays_are_interpolated_and_recorded():
    sc = di_ring_scenario(delays=(0.213, 0.407, 0.2, 0.4), mode="sampled", h=0.01, duration=1.0)
    assert simulate(sc).settings.interpolation == "linear"
    assert simulate(sc, mode="continuous").settings.interpolation == "cubic Hermite"
