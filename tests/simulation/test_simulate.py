"""simulation.simulate end to end: the paper scenarios, batches (also of mixed agent kinds),
histories, divergence detection relative to the run's own scale, and option validation."""
import dataclasses

import numpy as np
import pytest

from _scenarios import VBAR_PAPER, di_ring_scenario, off_grid_scenario
from delaycons.analysis.graph import check_network
from delaycons.analysis.network import Network, make_leader
from delaycons.reports.load import builtin_path, load_scenario
from delaycons.reports.verify import compare
from delaycons.simulation import (ControllerSettings, DoubleIntegrator, Planar2Arm, Scenario, SimulationDiverged,
                                  simulate, standard_arms)
from delaycons.simulation.integrate import DIVERGENCE_FACTOR, default_divergence_bound


@pytest.mark.parametrize("name", ["paper-leaderless", "paper-leader"])
def test_paper_scenarios(name):
    """Section V as shipped: 40 s, 5 ms sampled, K = 40 I, Gamma = 2 I, â(0) = 0, six arms."""
    sc = load_scenario(builtin_path(name))
    r = simulate(sc)
    cmp = compare(r, sc, check_network(sc.network, sc.qdot0))
    assert r.t[-1] == pytest.approx(40.0) and r.ahat is not None and r.ahat.shape[2] == 4
    if name == "paper-leaderless":
        np.testing.assert_allclose(cmp.vbar_predicted, VBAR_PAPER, rtol=1e-12)
        assert np.abs(r.v[-1] - VBAR_PAPER).max() < 1e-5  # observer (eq. 4) at v̄ of eq. (5)
        # the paper's accuracy at the end of a 40 s run: velocities within 1e-3 of v̄, positions within 1e-2
        assert cmp.velocity_error < 1e-3 and cmp.position_spread < 1e-2
        assert cmp.leader_tracking_error is None and r.leader_q is None
    else:
        np.testing.assert_allclose(cmp.vbar_predicted, [1.5, 2.0])
        assert cmp.leader_tracking_error < 1e-2
        np.testing.assert_allclose(r.leader_q[-1], [0.5 + 1.5 * 40.0, 0.5 + 2.0 * 40.0], rtol=1e-15)


def test_batch_equals_separate_runs():
    a = di_ring_scenario(mode="sampled", h=0.01, duration=2.0)
    b = load_scenario(builtin_path("paper-leader"))
    b = dataclasses.replace(b, models=tuple(DoubleIntegrator() for _ in range(6)))
    b = dataclasses.replace(b, simulation=dataclasses.replace(b.simulation, duration=2.0, sample_period=0.01))
    ra, rb = simulate([a, b])
    sa, sb = simulate(a), simulate(b)
    np.testing.assert_array_equal(ra.q, sa.q)
    np.testing.assert_allclose(rb.q, sb.q, rtol=0, atol=1e-14)  # product order may differ
    assert rb.leader_q is not None and ra.leader_q is None


def _relabelled(sc, perm):
    """The same scenario with agent i renamed perm[i] (0-based positions)."""
    net = sc.network
    inv = np.argsort(perm)
    lead = net.leader
    if lead is not None:
        lead = make_leader(lead.position, lead.velocity, perm[lead.to] + 1, lead.w, lead.b, lead.delay)
    relabelled = Network.from_arrays(net.n, perm[net.to] + 1, perm[net.frm] + 1, net.w, net.b, net.delay,
                                     dof=net.dof, leader=lead)
    return dataclasses.replace(sc, network=relabelled, models=tuple(sc.models[i] for i in inv),
                               q0=sc.q0[inv], qdot0=sc.qdot0[inv])


@pytest.mark.parametrize("mode, base_name", [("sampled", "paper-leader"), ("continuous", "paper-leader"),
                                             ("continuous", "off-grid")])
def test_mixed_kinds_run_as_groups_whatever_the_labels(mode, base_name):
    """Arms and double integrators interleaved in one network: the simulator stores each kind as
    one contiguous group, so the run must not depend on how agents are labelled (relabelled so
    the kinds alternate differently, or batched behind another scenario); the double integrators
    follow q̈ = τ and adapt nothing, the arms adapt. The off-grid network also splits steps at
    breakpoints for agents of both groups at once."""
    if base_name == "off-grid":
        base = off_grid_scenario(duration=3.0)
    else:
        base = load_scenario(builtin_path(base_name))
        base = dataclasses.replace(base, simulation=dataclasses.replace(base.simulation, duration=3.0, mode=mode))
    n = base.network.n
    arms = standard_arms()
    mixed = dataclasses.replace(base, models=tuple(arms[i] if i % 2 else DoubleIntegrator() for i in range(n)))
    r = simulate(mixed)
    assert (r.statistics.split_steps > 0) == (base_name == "off-grid")
    perm = np.array([3, 0, 5, 1, 4, 2])[:n] if n == 6 else np.array([3, 0, 4, 1, 2])
    rp = simulate(_relabelled(mixed, perm))
    np.testing.assert_allclose(rp.q[:, perm], r.q, rtol=0, atol=1e-12)
    np.testing.assert_allclose(rp.tau[:, perm], r.tau, rtol=0, atol=1e-9)
    _, r2 = simulate([dataclasses.replace(base, models=arms[:n]), mixed])
    np.testing.assert_allclose(r2.q, r.q, rtol=0, atol=1e-13)
    assert r.ahat.shape[2] == 4 and not r.ahat[:, ::2].any() and r.ahat[-1, 1::2].any()
    if mode == "sampled":
        # a double integrator under a held torque: q(t + h) = q + h q̇ + h^2 τ / 2 (closed form)
        h = r.settings.step
        di = slice(0, None, 2)
        np.testing.assert_allclose(r.q[1, di], r.q[0, di] + h * r.qdot[0, di] + 0.5 * h * h * r.tau[0, di],
                                   rtol=1e-14, atol=1e-15)


def test_a_negative_gain_is_refused_by_name():
    with pytest.raises(ValueError, match="controller.k must be a finite number > 0"):
        ControllerSettings(k=-5.0)
    with pytest.raises(ValueError, match="controller.K"):
        ControllerSettings(K=float("nan"))


def test_divergence_names_a_stable_step():
    # Remark 3's sliding loop under the zero-order hold: s_{k+1} = (1 - h k) s_k diverges for h k > 2
    sc = dataclasses.replace(di_ring_scenario(mode="sampled", h=0.01, duration=20.0),
                             controller=ControllerSettings(k=300.0))
    with pytest.raises(SimulationDiverged) as info:
        simulate(sc)
    err = info.value
    assert err.quantity in ("q", "qdot", "v", "tau") and 1 <= err.agent <= 4 and 0 < err.t <= 20.0
    assert "agent" in str(err) and "stable" in str(err)


# Five arms on a strongly coupled digraph (w up to 4.6, K = 7.4, Gamma = 2.54): the adaptive law's
# loop, whose rate grows with Gamma |Y|^2 / M, is far faster than K / lambda_min(M) or d_w here.
STIFF_ARMS = """\
agents:
  - model: {links: {m1: 3.638, m2: 1.94, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.728, I2: 0.606}}
  - model: {links: {m1: 3.109, m2: 1.658, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.622, I2: 0.518}}
  - model: {links: {m1: 2.687, m2: 1.433, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.537, I2: 0.448}}
  - model: {links: {m1: 2.094, m2: 1.117, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.419, I2: 0.349}}
  - model: {links: {m1: 4.053, m2: 2.162, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.811, I2: 0.676}}
dof: 2
edges:
  - {to: 1, from: 2, w: 2.4189, delay: 0.25}
  - {to: 1, from: 5, w: 4.2212, b: 3.0962, delay: 2.0}
  - {to: 2, from: 1, w: 4.2292, delay: 1.0}
  - {to: 2, from: 3, w: 1.1544, delay: 0.05}
  - {to: 3, from: 2, w: 4.5872, b: 4.347, delay: 0.01}
  - {to: 3, from: 4, w: 1.8816, delay: 0.01}
  - {to: 4, from: 3, w: 1.9545, b: 3.2319, delay: 0.25}
  - {to: 4, from: 5, w: 2.0054, delay: 0.05}
  - {to: 5, from: 1, w: 1.6268, delay: 0.01}
  - {to: 5, from: 4, w: 3.2071, b: 1.1744, delay: 0.1}
initial:
  q: [[3.085, 0.367], [0.553, 1.21], [-0.513, -1.329], [-1.475, 1.534], [1.009, -0.979]]
  qdot: [[1.153, 0.184], [-1.34, 0.606], [-0.139, -1.329], [0.515, -0.345], [-0.392, 0.59]]
model: {kind: planar2, gravity: 0.0}
controller: {K: 7.4, Gamma: 2.54}
simulation: {duration: 1.0, sample_period: 0.002, mode: sampled}
"""


def test_divergence_within_the_linear_step_limit_does_not_rule_out_the_step(tmp_path):
    # the step limit counts the undelayed linear rates only (d_w, d_b, K / lambda_min(M)); the
    # message said "the cause is not the step" where a quarter of the step runs the same network
    path = tmp_path / "stiff.yaml"
    path.write_text(STIFF_ARMS, encoding="utf-8")
    sc = load_scenario(path)
    with pytest.raises(SimulationDiverged) as info:
        simulate(sc)
    err = info.value
    assert err.step < err.stable_step                      # within the linear limit ...
    assert "not the step" not in str(err) and "smaller step" in str(err)
    run = simulate(sc, sample_period=0.0005)               # ... and yet the step was the cause
    assert np.isfinite(run.qdot).all() and np.abs(run.qdot[-1]).max() < 10.0


def test_divergence_test_compares_entries_not_the_norm():
    """The per-step test goes by the sum of squares first but decides by the entries: a bound
    just above the largest |state| and |τ| of the run lets it finish although the sum of
    squares exceeds the bound squared at its first steps; just below it, the run stops where the
    largest entry occurs, naming it."""
    sc = load_scenario(builtin_path("paper-leaderless"))
    full = simulate(sc, duration=1.0, record_every=1)
    states = [full.q, full.qdot, full.v, full.ahat, full.tau]
    peak = max(float(np.abs(a).max()) for a in states)
    squares = sum(np.sum(a.reshape(a.shape[0], -1) ** 2, axis=1) for a in states)
    assert (squares > (peak * (1 + 1e-9)) ** 2).any()          # the entries decide at those steps
    simulate(sc, duration=1.0, divergence_bound=peak * (1 + 1e-9))
    with pytest.raises(SimulationDiverged) as info:
        simulate(sc, duration=1.0, divergence_bound=peak * (1 - 1e-9))
    first = min(k for k in range(full.t.size) if max(float(np.abs(a[k]).max()) for a in states) >= peak * (1 - 1e-9))
    assert info.value.t == pytest.approx(full.t[first])


def test_divergence_bound_is_relative_to_the_run():
    """Initial states of 1e9 are valid: the bound scales with them (and with the distance the
    agents travel), so the run does not stop at t = 0; the same run scaled down matches."""
    sc = di_ring_scenario(mode="sampled", h=0.01, duration=2.0)
    big = dataclasses.replace(sc, q0=sc.q0 * 1e9, qdot0=sc.qdot0 * 1e9)
    r_big, r = simulate(big), simulate(sc)
    np.testing.assert_allclose(r_big.q / 1e9, r.q, rtol=1e-12, atol=1e-12)   # the loop is linear
    bound = r_big.settings.divergence_bound
    assert bound == default_divergence_bound([big], 2.0) >= DIVERGENCE_FACTOR * 1e9 * np.abs(sc.qdot0).max() * 2
    # heavy robots: torques scale with the parameters (τ = Y â - K s), so does the bound
    heavy = load_scenario(builtin_path("paper-leaderless"))
    scaled = dataclasses.replace(heavy, models=tuple(Planar2Arm.from_parameters(m.a * 1e8) for m in heavy.models),
                                 controller=ControllerSettings(K=40.0 * 1e8, Gamma=2.0 * 1e8))
    r_heavy = simulate(scaled, duration=1.0)
    r_light = simulate(heavy, duration=1.0)
    # M, K and Gamma scaled together leave s, q and q̇ unchanged (M s' + C s = -K s + Y (â - a), â' = -Γ Y^T s)
    np.testing.assert_allclose(r_heavy.q, r_light.q, rtol=1e-9, atol=1e-12)
    assert simulate(sc, divergence_bound=1e3).settings.divergence_bound == 1e3
    with pytest.raises(SimulationDiverged):
        simulate(sc, divergence_bound=0.5)                               # |q0| = 1.0 > 0.5 at t = 0
    with pytest.raises(ValueError, match="divergence_bound"):
        simulate(sc, divergence_bound=float("nan"))


def test_constant_history_vbar_and_progress_bar(capsys):
    """With history="constant" the observer conserves eq. (5)'s quantity including the history's
    integral sum gamma_i b_ij T_ij v_j(0); the run lands on that value (roots, to roundoff)."""
    sc = di_ring_scenario(mode="sampled", h=0.01, duration=40.0)
    sc = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, history="constant"))
    r = simulate(sc, progress=True)
    check = check_network(sc.network, sc.qdot0)
    cmp = compare(r, sc, check)
    assert r.settings.history == "constant"
    assert np.abs(r.v[-1] - cmp.vbar_predicted).max() < 1e-9
    zero_sc = dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, history="zero"))
    zero = compare(simulate(zero_sc), zero_sc, check)
    assert np.abs(zero.vbar_predicted - cmp.vbar_predicted).max() > 1e-2  # the option changes the answer
    assert "simulate" in capsys.readouterr().err


def test_options_are_validated():
    sc = di_ring_scenario(mode="sampled", h=0.01, duration=1.0)
    for kwargs, message in (({"mode": "fast"}, "mode must be one of"), ({"sample_period": -1.0}, "sample_period"),
                            ({"duration": float("inf")}, "duration"), ({"substeps": 0}, "substeps"),
                            ({"record_every": 1.5}, "record_every"), ({"protocol": "olfati"}, "protocol"),
                            # shorter than one step: the run would be a whole step (0.01 s), not 0.004 s
                            ({"duration": 0.004}, r"duration = 0.004 s is shorter than one step \(sample_period = 0.01 s\)")):
        with pytest.raises(ValueError, match=message):
            simulate(sc, **kwargs)
    with pytest.raises(TypeError):
        simulate([])
    with pytest.raises(ValueError, match="different mode"):
        simulate([sc, dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, mode="continuous"))])
    with pytest.raises(ValueError, match="one AgentModel per agent"):
        Scenario(network=sc.network, models=(DoubleIntegrator(),), q0=sc.q0, qdot0=sc.qdot0)
    net = sc.network
    dof1 = Network.from_arrays(net.n, net.to + 1, net.frm + 1, net.w, net.b, net.delay, dof=1)
    arm_on_a_line = dataclasses.replace(sc, network=dof1, q0=sc.q0[:, :1], qdot0=sc.qdot0[:, :1],
                                        models=(Planar2Arm.from_parameters([3.0, 1.0, 0.5, 0.0]),) + sc.models[1:])
    with pytest.raises(ValueError, match="dof = 1, but planar2 agents have dof 2"):
        simulate(arm_on_a_line)


def test_recording_and_frozen_outputs():
    sc = di_ring_scenario(mode="sampled", h=0.01, duration=1.0)
    r = simulate(sc, record_every=7)
    np.testing.assert_allclose(r.t, np.r_[np.arange(0, 101, 7), 100] * 0.01, rtol=1e-15)
    assert r.settings.record_every == 7 and r.statistics.steps == 100 and r.statistics.rhs_evaluations == 101
    for arr in (r.t, r.q, r.qdot, r.v, r.tau):
        assert not arr.flags.writeable
    np.testing.assert_array_equal(r.q[0], sc.q0)
    np.testing.assert_array_equal(r.v[0], sc.qdot0)                       # v_i(0) = q̇_i(0) (eq. 4)
    assert not sc.q0.flags.writeable


@pytest.mark.parametrize("history, levels", [("zero", 3), ("constant", 2)])
def test_memory_estimate_counts_every_extra_point(history, levels, monkeypatch):
    """Continuous mode stores one extra point per breakpoint off the grid; the memory estimate
    counts the walks of up to 3 links (2 with the constant history) into each agent, which with
    distinct random delays and a horizon past every such sum is exactly the number stored."""
    from delaycons.analysis.generators import random_digraph
    from delaycons.simulation import SimulationSettings
    from delaycons.simulation import steppers
    from delaycons.simulation.integrate import _walks_into_agents
    rng = np.random.default_rng(1)
    n = 12
    net = random_digraph(n, degree=2, delay=(0.3, 0.9), dof=1, rng=rng)
    sc = Scenario(network=net, models=(DoubleIntegrator(),) * n, q0=rng.uniform(-1, 1, (n, 1)),
                  qdot0=rng.uniform(-1, 1, (n, 1)),
                  simulation=SimulationSettings(duration=5.0, sample_period=0.05, mode="continuous", history=history))
    stored = []
    plan = steppers.ContinuousStepper._plan_breakpoints

    def counted(self):
        plan(self)
        stored.append(self.lines._nodes.values.shape[0])
    monkeypatch.setattr(steppers.ContinuousStepper, "_plan_breakpoints", counted)
    simulate(sc, progress=False)
    assert stored[0] > net.num_edges
    assert _walks_into_agents(net, levels) == stored[0]


@pytest.mark.parametrize("mode, history", [("sampled", "zero"), ("sampled", "constant"), ("continuous", "zero"),
                                           ("continuous", "constant")])
def test_links_longer_than_the_run_keep_only_the_run(mode, history, monkeypatch):
    # a 4-agent ring with one link of 10 s (and one of 7.305 s, off the grid) on a 2 s run: those
    # links deliver only their history, so their lags are cut to just past the run; the run must
    # be bit for bit the one with the full rings (2,000 slots)
    from delaycons.simulation import SimulationSettings, links, packets
    edges = [(1, 2, 1.0, 1.0, 0.4), (2, 3, 1.0, 1.5, 10.0), (3, 4, 0.8, 1.0, 7.305), (4, 1, 1.2, 1.0, 0.25),
             (2, 1, 0.5, 0.5, 0.35)]
    lead = make_leader([0.2], [0.5], [3], [1.0], [1.0], [0.6])
    rng = np.random.default_rng(4)
    sc = Scenario(network=Network.from_edges(4, edges, leader=lead), models=(DoubleIntegrator(),) * 4,
                  q0=rng.uniform(-1, 1, (4, 1)), qdot0=rng.uniform(-1, 1, (4, 1)),
                  simulation=SimulationSettings(duration=2.0, sample_period=0.01, mode=mode, history=history))
    cut = simulate(sc, progress=False)

    class FullRings(links.ConstantDelayLines):
        def __init__(self, *args, horizon=None, **kwargs):
            super().__init__(*args, **kwargs)
            assert self.slots > 1000
    monkeypatch.setattr(packets, "ConstantDelayLines", FullRings)
    full = simulate(sc, progress=False)
    for name in ("q", "qdot", "v"):
        np.testing.assert_array_equal(getattr(cut, name), getattr(full, name))
    linkset = links.LinkSet.union([sc.network], [np.arange(4)])
    made = links.ConstantDelayLines(linkset, (), 0.01, interpolation="linear", history="zero", initial=np.zeros((1, 4)),
                                    horizon=200)
    assert made.slots == 205 and sorted(made.lag.tolist()) == [25.0, 35.0, 40.0, 202.0, 202.5]


@pytest.mark.parametrize("mode", ["continuous", "sampled"])
def test_memory_estimate_covers_the_delay_buffers(mode, monkeypatch):
    # a long-delay ring whose memory is its delay buffers: the run's peak allocation (numpy's,
    # traced) must not pass a budget the estimate accepts, so a budget 10 % under the peak is refused
    import tracemalloc
    from delaycons.analysis.generators import ring
    from delaycons.simulation import SimulationSettings, SimulationTooLarge
    n = 40
    rng = np.random.default_rng(0)
    # (a run longer than the delay, since a shorter one keeps only the run in its buffers; the
    # first and last points recorded, so that the record does not outweigh them)
    sc = Scenario(network=ring(n, w=1.0, b=1.0, delay=0.4, dof=2), models=(DoubleIntegrator(),) * n,
                  q0=rng.uniform(-1, 1, (n, 2)), qdot0=rng.uniform(-1, 1, (n, 2)),
                  simulation=SimulationSettings(duration=0.41, sample_period=0.0001, mode=mode))
    tracemalloc.start()
    try:
        simulate(sc, progress=False, record_every=10 ** 6)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    monkeypatch.setenv("DELAYCONS_MEMORY_LIMIT", str(int(0.9 * peak)))
    with pytest.raises(SimulationTooLarge, match="delay buffers"):
        simulate(sc, progress=False, record_every=10 ** 6)


@pytest.mark.parametrize("mode", ["sampled", "continuous"])
def test_the_run_holds_blas_to_one_thread(mode, monkeypatch):
    # a step's dot products are small or one long vector: with the default OpenBLAS threads the
    # divergence test's dot of a 10,000-agent state took 8 ms instead of 13 us on a busy 2-core
    # machine, at every step. The policy is seen from inside the step, then undone after the run.
    from threadpoolctl import threadpool_info

    from delaycons.simulation import steppers

    def blas_threads():
        return {lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"}

    seen = []
    cls = steppers.STEPPERS[mode]
    original = cls.advance

    def advance(self, k, x):
        if k == 0:
            seen.append(blas_threads())
        return original(self, k, x)

    monkeypatch.setattr(cls, "advance", advance)
    before = blas_threads()
    simulate(di_ring_scenario(mode=mode, h=0.05, duration=1.0))
    assert seen == [{1}]
    assert blas_threads() == before
