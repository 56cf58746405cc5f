"""The protocol seam (simulation.protocol): the paper's observer and reference velocity against
the paper's equations, Remark 3's closed loop, and a baseline law dropped in without touching
the steppers, checked against an independent delay-equation solver."""
import numpy as np
import pytest

from _dde import solve_by_steps
from delaycons.analysis.network import Network, make_leader
from delaycons.simulation import DoubleIntegrator, Scenario, SimulationSettings, protocol_class, simulate
from delaycons.simulation.controllers import Remark3
from delaycons.simulation.layout import StateLayout
from delaycons.simulation.links import LinkSet
from delaycons.simulation.models import DoubleIntegrator as DI
from delaycons.simulation.protocol import (PROTOCOLS, FirstOrderProtocol, LinkSum, PaperProtocol, Protocol, Reference,
                                           SecondOrderProtocol)


def _network(leader=True):
    edges = [(1, 4, 1.0, 1.5, 0.2), (2, 1, 0.8, 1.2, 0.4), (3, 2, 1.2, 1.0, 0.3), (4, 3, 1.0, 0.7, 0.5),
             (3, 1, 0.5, 0.9, 0.25)]
    lead = make_leader([0.5, -0.2, 0.1], [1.5, 2.0, -0.5], [1, 3], [0.7, 1.1], [1.3, 0.6], [0.35, 0.45]) if leader else None
    return Network.from_edges(4, edges, dof=3, leader=lead)


def _bound(net):
    links = LinkSet.union([net], [np.arange(net.n)])
    layout = StateLayout(net.dof, PaperProtocol.states)
    return PaperProtocol(links, layout), layout


def test_registry_and_declarations():
    assert PROTOCOLS == {"paper": PaperProtocol, "first-order": FirstOrderProtocol,
                         "second-order": SecondOrderProtocol}
    assert all(PROTOCOLS[name].name == name for name in PROTOCOLS)
    assert PaperProtocol.transmits == ("q", "qdot", "v") and PaperProtocol.states == ("v",)
    assert PaperProtocol.link_sums == (LinkSum("q", "w"), LinkSum("qdot", "w"), LinkSum("v", "b"))


def test_paper_protocol_is_eqs_4_6_21_23():
    """v̇ = sum_j b_ij v_j(t-T) + b_i0 q̇_L(t-T_i0) - d_b v; q̇_r = D_T v - d_w q + sum_j w_ij q_j(t-T)
    + w_i0 q_L(t-T_i0); q̈_r its time derivative, with D_T = 1 + sum w T + w_i0 T_i0 (eqs. 21, 23)."""
    net = _network()
    proto, layout = _bound(net)
    n, m = net.n, net.dof
    rng = np.random.default_rng(7)
    x = rng.normal(size=(layout.width, n))
    sums = rng.normal(size=(3 * m, n))                   # [Sq; Sqd; Sv], leader terms included
    rates = np.zeros_like(x)
    ref = proto.evaluate(x, sums, rates)
    w0, b0, t0 = net.leader.dense(n)
    d_w = net.W.sum(axis=1) + w0
    d_b = net.B.sum(axis=1) + b0
    d_t = 1.0 + (net.W * net.T).sum(axis=1) + w0 * t0
    q, qd, v = x[0:m], x[m:2 * m], x[2 * m:3 * m]
    vdot = sums[2 * m:] - d_b * v
    np.testing.assert_allclose(rates[layout["v"]], vdot, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(ref.velocity, d_t * v - d_w * q + sums[:m], rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(ref.acceleration, d_t * vdot - d_w * qd + sums[m:2 * m], rtol=1e-14, atol=1e-14)
    assert not rates[layout.plant].any()                  # the protocol writes only its own states
    # the subset used for split steps is the same law on fewer agents
    sub = proto.subset(np.array([1, 3]))
    rs = np.zeros((layout.width, 2))
    ref_s = sub.evaluate(x[:, [1, 3]], sums[:, [1, 3]], rs)
    np.testing.assert_allclose(ref_s.velocity, ref.velocity[:, [1, 3]], rtol=1e-15)
    np.testing.assert_allclose(rs[layout["v"]], rates[layout["v"]][:, [1, 3]], rtol=1e-15)


def test_leader_transmits_its_trajectory():
    proto, _ = _bound(_network())
    pos, vel = np.array([[1.0], [2.0]]), np.array([[0.5], [-1.0]])
    for signal, (c0, c1) in (("q", (pos, vel)), ("qdot", (vel, 0 * vel)), ("v", (vel, 0 * vel))):
        got = proto.leader_signal(signal, pos, vel)
        np.testing.assert_array_equal(got[0], c0)
        np.testing.assert_array_equal(got[1], c1)


def test_remark3_expansion():
    """τ = q̈_r - k s with q̇_r (eq. 6) equals Remark 3's closed-loop right-hand side."""
    rng = np.random.default_rng(5)
    net = _network(leader=False)
    proto, layout = _bound(net)
    n, m, k = net.n, net.dof, 1.7
    x = rng.normal(size=(layout.width, n))
    sums = rng.normal(size=(3 * m, n))
    rates = np.zeros_like(x)
    ref = proto.evaluate(x, sums, rates)
    plant = DI.plant([DI()] * n, m)
    tau = np.empty((m, n))
    Remark3(plant, {"k": np.full(n, k)}).evaluate(x[:m], x[m:2 * m], None, ref, tau, None)
    q, qd, v = x[:m], x[m:2 * m], x[2 * m:3 * m]
    sq, sqd = sums[:m], sums[m:2 * m]
    vdot = rates[layout["v"]]
    d_w, d_t = net.W.sum(axis=1), 1.0 + (net.W * net.T).sum(axis=1)
    # Remark 3: -sum w (q̇_i - q̇_j(t-T)) - k sum w (q_i - q_j(t-T)) + D_T (v̇ + k v) - k q̇
    remark3 = -(d_w * qd - sqd) - k * (d_w * q - sq) + d_t * (vdot + k * v) - k * qd
    np.testing.assert_allclose(tau, remark3, rtol=1e-13, atol=1e-13)


class SecondOrder(Protocol):
    """The classical second-order law with delays on both terms (Yu, Chen & Cao 2010):

        x''_i = sum_j a_ij [(x_j(t - T_ij) - x_i(t - T_ij)) + beta (x'_j(t - T_ij) - x'_i(t - T_ij))],

    which needs the agent's own delayed signals. Written here, outside the package, to show
    that a protocol is one class: it transmits q and q̇, has no states, and hands Remark 3's
    controller the reference (q̇_r, q̈_r) = (q̇, u), so that τ = u exactly."""

    name = "second-order"
    transmits = ("q", "qdot")
    link_sums = (LinkSum("q", "w"), LinkSum("q", "w", "receiver"), LinkSum("qdot", "w"),
                 LinkSum("qdot", "w", "receiver"))
    beta = 0.8

    def initial_states(self, q0, qdot0):
        return {}

    def leader_signal(self, signal, position, velocity):
        return {"q": (position, velocity), "qdot": (velocity, 0 * velocity)}[signal]

    def evaluate(self, x, sums, rates):
        m = self.m
        u = (sums[:m] - sums[m:2 * m]) + self.beta * (sums[2 * m:3 * m] - sums[3 * m:])
        return Reference(x[self.layout.qdot], u)

    def local_rates(self):
        return {}

    def subset(self, rows):
        return self


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_a_baseline_protocol_runs_through_the_same_steppers(mode):
    """The second-order law against DOP853 by the method of steps (rtol 1e-12; zero history on
    every delayed signal, the agent's own included), delays off the step grid. Continuous mode
    is fourth order: halving h divides the error by about 16 (measured order in [3.5, 4.6]);
    sampled mode is a first-order discretisation: halving h halves it."""
    edges = [(1, 3, 0.6, 0.6, 0.3137), (2, 1, 0.5, 0.5, 0.2291), (3, 2, 0.7, 0.7, 0.1733), (3, 1, 0.4, 0.4, 0.2857)]
    net = Network.from_edges(3, edges, dof=1)
    q0, qd0 = np.array([[0.4], [-0.3], [0.9]]), np.array([[0.2], [-0.5], [0.1]])
    beta = SecondOrder.beta
    links = list(zip(net.to.tolist(), net.frm.tolist(), net.w.tolist(), net.delay.tolist()))

    def rhs(t, y, past, mid):
        xd = y[3:]
        acc = np.zeros(3)
        for i, j, a, T in links:
            if mid - T < 0:
                continue
            z = past(t - T)
            acc[i] += a * ((z[j] - z[i]) + beta * (z[3 + j] - z[3 + i]))
        return np.r_[xd, acc]

    ref = solve_by_steps(rhs, np.r_[q0.ravel(), qd0.ravel()], net, 6.0, own=True)
    errors = []
    for h in (0.02, 0.01):
        sc = Scenario(network=net, models=(DoubleIntegrator(),) * 3, q0=q0, qdot0=qd0,
                      simulation=SimulationSettings(duration=6.0, sample_period=h, mode=mode))
        run = simulate(sc, protocol=SecondOrder)
        assert run.v is None and run.ahat is None and run.settings.protocol == "second-order"
        errors.append(max(np.abs(run.q[-1, :, 0] - ref[:3]).max(), np.abs(run.qdot[-1, :, 0] - ref[3:]).max()))
    order = np.log2(errors[0] / errors[1])
    if mode == "continuous":
        assert 3.5 < order < 4.6 and errors[1] < 1e-9, errors
    else:
        assert 0.7 < order < 1.3, errors


def test_the_second_order_law_with_a_leader_against_the_method_of_steps():
    """With a leader, u_i gains a_i0 [(q_L - q_i) + beta (q̇_L - q̇_i)](t - T_i0): the agent's own
    signal delayed over its leader link too. Against DOP853 with the leader's exact trajectory
    q_L(t) = q_L(0) + q̇_L t (zero history before each delay), continuous mode, off-grid delays."""
    edges = [(2, 1, 0.5, 0.5, 0.2291), (3, 2, 0.7, 0.7, 0.1733), (3, 1, 0.4, 0.4, 0.2857)]
    lead = make_leader([0.3], [0.4], [1, 3], [0.9, 0.3], [0.9, 0.3], [0.3137, 0.1917])
    net = Network.from_edges(3, edges, dof=1, leader=lead)
    q0, qd0 = np.array([[0.4], [-0.3], [0.9]]), np.array([[0.2], [-0.5], [0.1]])
    beta = 0.8
    links = list(zip(net.to.tolist(), net.frm.tolist(), net.w.tolist(), net.delay.tolist()))
    lead_links = list(zip(lead.to.tolist(), lead.w.tolist(), lead.delay.tolist()))

    def rhs(t, y, past, mid):
        acc = np.zeros(3)
        for i, j, a, T in links:
            if mid - T >= 0:
                z = past(t - T)
                acc[i] += a * ((z[j] - z[i]) + beta * (z[3 + j] - z[3 + i]))
        for i, a, T in lead_links:
            if mid - T >= 0:
                z = past(t - T)
                q_l = 0.3 + 0.4 * (t - T)
                acc[i] += a * ((q_l - z[i]) + beta * (0.4 - z[3 + i]))
        return np.r_[y[3:], acc]

    ref = solve_by_steps(rhs, np.r_[q0.ravel(), qd0.ravel()], net, 6.0, own=True, extra=tuple(lead.delay))
    sc = Scenario(network=net, models=(DoubleIntegrator(),) * 3, q0=q0, qdot0=qd0,
                  simulation=SimulationSettings(duration=6.0, sample_period=0.01, mode="continuous"))
    run = simulate(sc, protocol=protocol_class("second-order", beta=beta))
    assert run.q.shape[1] == 3 and run.scenario_name == sc.name
    np.testing.assert_allclose(run.leader_q[-1], [0.3 + 0.4 * run.t[-1]], rtol=0, atol=1e-12)
    err = max(np.abs(run.q[-1, :, 0] - ref[:3]).max(), np.abs(run.qdot[-1, :, 0] - ref[3:]).max())
    assert err < 1e-8, err
