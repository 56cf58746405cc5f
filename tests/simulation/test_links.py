"""Delay lines (simulation.links): delayed reads against closed forms of known signals, the
one-sided switch-on at t = T_ij, histories, breakpoints of chains, extra stored points across a
kink, and the leader's exact terms."""
import numpy as np
import pytest

from delaycons.analysis.network import Network, make_leader
from delaycons.simulation.links import ConstantDelayLines, LinkSet, SumSpec, _gather_sum, hermite_weights

H = 0.1


def _lines(delays, *, interpolation="hermite", history="zero", leader=None, init=None, sources=("sender",)):
    """A 3-agent chain 1 -> 2 -> 3 plus 1 -> 3, one scalar signal, sums sum_j w_ij s(t - T_ij)."""
    edges = [(2, 1, 1.0, 1.0, delays[0]), (3, 2, 2.0, 2.0, delays[1]), (3, 1, 0.5, 0.5, delays[2])]
    net = Network.from_edges(3, edges, dof=1, leader=leader)
    links = LinkSet.union([net], [np.arange(3)])
    zero = np.zeros((1, links.leader_to.size))
    c0 = links.leader_position.T if leader is not None else zero
    c1 = links.leader_velocity.T if leader is not None else zero
    specs = [SumSpec(signal_rows=slice(0, 1), weight="w", source=src, leader_c0=c0, leader_c1=c1) for src in sources]
    init = np.array([[1.0, 2.0, 3.0]]) if init is None else init
    return net, ConstantDelayLines(links, specs, H, interpolation=interpolation, history=history, initial=init)


def _signal(t):
    """A cubic per agent (exactly reproduced by cubic Hermite interpolation) and its derivative."""
    c = np.array([[1.0, 2.0, 3.0], [0.5, -1.0, 0.3], [0.2, 0.1, -0.4], [-0.05, 0.02, 0.01]])
    return c[0] + c[1] * t + c[2] * t**2 + c[3] * t**3, c[1] + 2 * c[2] * t + 3 * c[3] * t**2


def _expected(net, steps, side="right"):
    """sum_j w_ij s_j(t - T_ij) at t = steps h, times counted in steps (exact on the grid)."""
    out = np.zeros(3)
    for i, j, w, _, T in zip(net.to, net.frm, net.w, net.b, net.delay):
        s = steps - round(T / H, 9)
        if s > 0 or (s == 0 and side == "right"):
            out[i] += w * _signal(s * H)[0][j]
    return out


def _fill(lines, upto):
    for k in range(upto + 1):
        z, dz = _signal(k * H)
        lines.record(k, z[None, :], dz[None, :])


@pytest.mark.parametrize("delays", [(0.2, 0.3, 0.5), (0.237, 0.3141, 0.5005)])
def test_hermite_reads_are_exact_for_cubics_with_zero_history(delays):
    """Cubic Hermite from values and derivatives reproduces a cubic exactly, on or off the grid;
    before t = T_ij the link delivers 0 (Section III-A)."""
    net, lines = _lines(delays)
    assert lines.interpolation == ("exact" if delays[0] == 0.2 else "cubic Hermite")
    for k in range(12):
        _fill_one = _signal(k * H)
        lines.record(k, _fill_one[0][None, :], _fill_one[1][None, :])
        for c in (0.0, 0.5, 1.0):
            got = lines.sums(k, c, side="left" if c == 1.0 else "right")[0]
            np.testing.assert_allclose(got, _expected(net, k + c, "left" if c == 1.0 else "right"),
                                       rtol=1e-13, atol=1e-13)


@pytest.mark.parametrize("n, draws", [(150, 1000), (8, 30)])
def test_window_sums_equal_the_link_by_link_reads(n, draws):
    """Every network read with cubic Hermite keeps the window of grid points (150 agents with
    ~970 links, and 8 agents with ~25; off-grid delays, two weights, signals of three rows):
    once past the histories, a stage's sums from the window's one sparse product equal the
    gathers over the links and the closed form of the cubic signals (which cubic Hermite
    reproduces), for every stage of many steps around the ring."""
    rng = np.random.default_rng(3)
    key = np.unique(rng.integers(0, n, draws) * n + rng.integers(1, n, draws))   # distinct links, no self-loops
    to, frm = key // n, (key // n + key % n) % n
    e = key.size
    net = Network.from_arrays(n, to + 1, frm + 1, rng.uniform(0.5, 2, e), rng.uniform(0.5, 2, e),
                              H * rng.uniform(1.0, 9.0, e), dof=1)
    links = LinkSet.union([net], [np.arange(n)])
    none = np.zeros((1, 0))
    specs = [SumSpec(signal_rows=slice(r, r + 1), weight=wt, source="sender", leader_c0=none, leader_c1=none)
             for r, wt in ((0, "w"), (1, "w"), (2, "b"))]
    coef = rng.standard_normal((4, 3, n))

    def signal(t):
        return (coef[0] + coef[1] * t + coef[2] * t**2 + coef[3] * t**3,
                coef[1] + 2 * coef[2] * t + 3 * coef[3] * t**2)

    linear = ConstantDelayLines(links, specs, H, interpolation="linear", history="zero", initial=signal(0.0)[0])
    assert linear._window is None                 # sampled mode's linear reads keep their gathers
    lines = ConstantDelayLines(links, specs, H, interpolation="hermite", history="zero", initial=signal(0.0)[0])
    assert lines._window is not None
    start = int(np.ceil(lines.max_lag)) + 2
    for k in range(start + 3 * lines.slots):
        z, dz = signal(k * H)
        lines.record(k, z, dz)
        if k < start:
            continue
        for c in (0.0, 0.5, 1.0):
            window = lines.sums(k, c)
            gathered = np.zeros_like(window)          # the per-link reads (gathers of both ends)
            for group in lines._reads:
                group.scatter(gathered, _gather_sum(group, lines._delayed(group, k, c, False)), lines.m)
            np.testing.assert_allclose(window, gathered, rtol=1e-12, atol=1e-12)
            t = (k + c) * H - net.delay
            delayed = sum(coef[p][:, net.frm] * t**p for p in range(4))           # (3, E)
            exact = np.stack([np.bincount(net.to, net.weights(wt) * delayed[r], minlength=n)
                              for r, wt in ((0, "w"), (1, "w"), (2, "b"))])
            np.testing.assert_allclose(window, exact, rtol=1e-11, atol=1e-11)


@pytest.mark.parametrize("history", ["zero", "constant"])
def test_whole_lag_sums_from_the_doubled_ring_equal_the_link_by_link_reads(history):
    """Delays that are whole multiples of h (sampled mode's exact reads) keep the ring twice
    over, its unwritten slots holding the history: a stage's sums are one sparse product with
    it, on the grid (c = 0) from the first sample on and at any stage once past the histories.
    They must equal the gathers over the links and the closed form of signals linear in t
    (which linear reads between samples reproduce, so the midpoint stage is exact too), with
    each link's history before its delay has passed, for many steps around the ring."""
    rng = np.random.default_rng(5)
    n, draws = 120, 700
    key = np.unique(rng.integers(0, n, draws) * n + rng.integers(1, n, draws))
    to, frm = key // n, (key // n + key % n) % n
    e = key.size
    net = Network.from_arrays(n, to + 1, frm + 1, rng.uniform(0.5, 2, e), rng.uniform(0.5, 2, e),
                              H * rng.integers(1, 12, e), dof=1)
    lag = np.rint(net.delay / H)                  # (the network keeps its links in its own order)
    links = LinkSet.union([net], [np.arange(n)])
    none = np.zeros((1, 0))
    specs = [SumSpec(signal_rows=slice(r, r + 1), weight=wt, source="sender", leader_c0=none, leader_c1=none)
             for r, wt in ((0, "w"), (1, "w"), (2, "b"))]
    coef = rng.standard_normal((2, 3, n))

    def signal(t):
        return coef[0] + coef[1] * t

    lines = ConstantDelayLines(links, specs, H, interpolation="linear", history=history, initial=signal(0.0))
    assert lines.interpolation == "exact" and lines._window is None and lines._ring_twice is not None
    past = int(np.ceil(lines.max_lag)) + 2
    for k in range(past + 3 * lines.slots):
        lines.record(k, signal(k * H))
        for c in (0.0, 0.5, 1.0):
            got = lines.sums(k, c)
            since = k + c - lag                       # steps since the link's delay passed (from above at 0)
            before = coef[0][:, net.frm] if history == "constant" else 0.0
            delayed = np.where(since >= 0, coef[0][:, net.frm] + coef[1][:, net.frm] * (since * H), before)
            exact = np.stack([np.bincount(net.to, net.weights(wt) * delayed[r], minlength=n)
                              for r, wt in ((0, "w"), (1, "w"), (2, "b"))])
            np.testing.assert_allclose(got, exact, rtol=1e-12, atol=1e-12)
            if k >= past or c == 0.0:
                gathered = np.zeros_like(got)
                for group in lines._reads:
                    group.scatter(gathered, _gather_sum(group, lines._delayed(group, k, c, False)), lines.m)
                np.testing.assert_allclose(got, gathered, rtol=1e-13, atol=1e-13)


def test_linear_reads_interpolate_between_samples():
    net, lines = _lines((0.25, 0.35, 0.45), interpolation="linear")
    assert lines.interpolation == "linear"
    _fill(lines, 10)
    got = lines.sums(10, 0.0)[0]
    # agent 2 reads agent 1 at t = 0.75 halfway between the samples at 0.7 and 0.8
    z7, z8 = _signal(0.7)[0][0], _signal(0.8)[0][0]
    assert got[1] == pytest.approx(0.5 * (z7 + z8), rel=1e-14)


def test_switch_on_is_one_sided_exactly_at_t_equal_T():
    """T = 3 h: at t = 0.3 the limit from below is the history (0), from above the signal."""
    net, lines = _lines((0.3, 0.3, 0.3))
    _fill(lines, 3)
    below, above = lines.sums(2, 1.0, side="left")[0], lines.sums(3, 0.0, side="right")[0]
    assert below[1] == 0.0 and above[1] == pytest.approx(_signal(0.0)[0][0], rel=1e-15)


def test_constant_history_delivers_the_value_at_zero():
    init = np.array([[1.0, 2.0, 3.0]])
    net, lines = _lines((0.3, 0.4, 0.5), history="constant", init=init)
    lines.record(0, init, np.zeros((1, 3)))
    got = lines.sums(0, 0.5)[0]
    np.testing.assert_allclose(got, [0.0, 1.0 * 1.0, 2.0 * 2.0 + 0.5 * 1.0], rtol=1e-15)


def test_receiver_sums_read_the_agents_own_signal():
    """sum_j w_ij s_i(t - T_ij): each link reads its receiver's own history."""
    net, lines = _lines((0.2, 0.3, 0.5), sources=("sender", "receiver"))
    _fill(lines, 9)
    got = lines.sums(9, 0.5)
    t = 0.95
    own = np.zeros(3)
    for i, w, T in zip(net.to, net.w, net.delay):
        own[i] += w * _signal(t - T)[0][i]
    np.testing.assert_allclose(got[1], own, rtol=1e-13)
    np.testing.assert_allclose(got[0], _expected(net, 9.5), rtol=1e-13)


def test_sums_at_agree_with_stage_reads():
    net, lines = _lines((0.237, 0.3141, 0.5005))
    _fill(lines, 9)
    agents = np.array([1, 2])
    for c in (0.0, 0.5, 1.0):
        at = lines.sums_at(agents, np.full(2, 9 + c), side="right")
        np.testing.assert_allclose(at, lines.sums(9, c)[:, agents], rtol=1e-14, atol=1e-14)


def test_breakpoints_of_a_chain_are_sums_of_delays():
    """Agent 2 reads 1 (T = 0.2); 3 reads 2 (0.3) and 1 (0.5): order 0 at T_ij, order 1 at
    T_32 + T_21 = 0.5, which coincides with the order-0 jump of link 3 <- 1 (lowest order kept)."""
    net, lines = _lines((0.2, 0.3, 0.5))
    agents, tau, order = lines.breakpoints(2, horizon=100.0)
    got = sorted(zip(agents.tolist(), np.round(tau * H, 12).tolist(), order.tolist()))
    assert got == [(1, 0.2, 0), (2, 0.3, 0), (2, 0.5, 0)]
    net, lines = _lines((0.21, 0.33, 0.5))
    agents, tau, order = lines.breakpoints(2, horizon=100.0)
    got = sorted(zip(agents.tolist(), np.round(tau * H, 12).tolist(), order.tolist()))
    assert got == [(1, 0.21, 0), (2, 0.33, 0), (2, 0.5, 0), (2, 0.54, 1)]


def test_breakpoints_after_a_constant_history_start_one_order_smoother():
    """With the constant history a link's input is continuous at its switch-on T_ij and only its
    derivative jumps there: the chain's breakpoints are those of the zero history, one order up
    (so a stepper that cuts orders up to 2 cuts one level fewer of sums of delays)."""
    for delays, zero in (((0.2, 0.3, 0.5), [(1, 0.2, 0), (2, 0.3, 0), (2, 0.5, 0)]),
                         ((0.21, 0.33, 0.5), [(1, 0.21, 0), (2, 0.33, 0), (2, 0.5, 0), (2, 0.54, 1)])):
        net, lines = _lines(delays, history="constant")
        agents, tau, order = lines.breakpoints(2, horizon=100.0)
        got = sorted(zip(agents.tolist(), np.round(tau * H, 12).tolist(), order.tolist()))
        assert got == [(a, t, o + 1) for a, t, o in zero]
        # orders above the limit are left out: the order-2 kink of the second chain goes
        agents, tau, order = lines.breakpoints(1, horizon=100.0)
        assert order.max() == 1 and len(order) == 3
    # a batch mixing the histories: each link's switch-on follows the history of the agent it reads
    net, lines = _lines((0.21, 0.33, 0.5), history=np.array(["constant", "zero", "zero"], dtype=object))
    agents, tau, order = lines.breakpoints(2, horizon=100.0)
    got = sorted(zip(agents.tolist(), np.round(tau * H, 12).tolist(), order.tolist()))
    assert got == [(1, 0.21, 1), (2, 0.33, 0), (2, 0.5, 1), (2, 0.54, 2)]


def test_extra_points_keep_a_kink_out_of_the_interpolation():
    """Sender 1's signal has a kink at t* = 0.437 (s = |t - t*| shape, piecewise linear). With
    t* declared as a stored point, reads on either side are exact; without it, Hermite across
    the kink errs by O(h)."""
    t_star = 0.437

    def kinked(t):
        return np.array([abs(t - t_star), 0.0, 0.0]), np.array([np.sign(t - t_star) if t != t_star else 1.0, 0, 0])

    results = {}
    for declare in (False, True):
        net, lines = _lines((0.2, 0.3, 0.5))
        if declare:
            ids = lines.plan_nodes(np.array([0]), np.array([t_star / H]))
        for k in range(10):
            z, dz = kinked(k * H)
            lines.record(k, z[None, :], dz[None, :])
            if declare and k * H < t_star <= (k + 1) * H:
                lines.record_nodes(ids, np.zeros((1, 1)), -np.ones((1, 1)), np.ones((1, 1)))
        # agent 2 reads agent 1 at t - 0.2: s = 0.41 and 0.46 lie on either side of t* in [0.4, 0.5]
        results[declare] = [lines.sums_at(np.array([1]), np.array([(s + 0.2) / H]), side="right")[0, 0]
                            for s in (0.41, 0.46)]
    np.testing.assert_allclose(results[True], [abs(0.41 - t_star), abs(0.46 - t_star)], rtol=1e-12)
    assert abs(results[False][0] - abs(0.41 - t_star)) > 1e-3


def test_leader_links_are_exact_polynomials():
    """q_L(t - T_i0) = q_L(0) + q̇_L (t - T_i0) after T_i0, zero before (zero history)."""
    lead = make_leader([0.5], [2.0], [1, 3], [1.5, 0.7], [1.0, 1.0], [0.25, 0.33])
    net, lines = _lines((0.2, 0.3, 0.5), leader=lead)
    _fill(lines, 4)
    for k, c in ((2, 0.0), (2, 0.5), (3, 0.3), (4, 1.0)):
        t = (k + c) * H
        got = lines.sums(k, c)[0]
        expect = _expected(net, k + c)
        for i, w, T in ((0, 1.5, 0.25), (2, 0.7, 0.33)):
            if t - T >= 0:
                expect[i] += w * (0.5 + 2.0 * (t - T))
        np.testing.assert_allclose(got, expect, rtol=1e-13, atol=1e-13)


def test_hermite_basis():
    s = np.linspace(0, 1, 5)
    h00, h10, h01, h11 = hermite_weights(s)
    np.testing.assert_allclose(h00 + h01, 1.0)
    assert (h00[0], h01[-1], h10[0], h11[-1]) == (1.0, 1.0, 0.0, 0.0)


def test_sparse_and_dense_sums_agree(monkeypatch):
    """Large networks sum with sparse matrices (weights folded in), small ones with a dense
    product: the same run both ways, to roundoff."""
    import delaycons.simulation.links as links_mod
    from delaycons.simulation import DoubleIntegrator, Scenario, SimulationSettings, simulate
    rng = np.random.default_rng(4)
    n = 300
    to = np.r_[np.arange(n), np.arange(n)]
    frm = np.r_[(np.arange(n) - 1) % n, (np.arange(n) + rng.integers(2, n - 1, n)) % n]
    net = Network.from_arrays(n, to + 1, frm + 1, rng.uniform(0.2, 1, 2 * n), rng.uniform(0.2, 1, 2 * n),
                              rng.uniform(0.2, 0.6, 2 * n), dof=2)
    assert n * net.num_edges > links_mod.DENSE_LIMIT
    sc = Scenario(network=net, models=(DoubleIntegrator(),) * n, q0=rng.normal(size=(n, 2)),
                  qdot0=rng.normal(size=(n, 2)), simulation=SimulationSettings(duration=1.0, sample_period=0.01))
    runs = {}
    for mode in ("sampled", "continuous"):
        sparse = simulate(sc, mode=mode)
        monkeypatch.setattr(links_mod, "DENSE_LIMIT", 10**12)
        dense = simulate(sc, mode=mode)
        monkeypatch.undo()
        np.testing.assert_allclose(sparse.q, dense.q, rtol=0, atol=1e-12)
        runs[mode] = sparse
    assert runs["continuous"].statistics.split_steps > 0


def test_extra_points_are_declared_before_the_first_record():
    """plan_nodes remakes the Hermite window with the extra points after it (its initial values,
    nothing recorded yet), so declaring them after a record is refused rather than losing it."""
    net = Network.from_arrays(3, [1, 2, 3], [2, 3, 1], [1.0] * 3, [1.0] * 3, [0.35, 0.5, 0.45], dof=1)
    links = LinkSet.union([net], [np.arange(3)])
    none = np.zeros((1, 0))
    specs = [SumSpec(signal_rows=slice(0, 1), weight="w", source="sender", leader_c0=none, leader_c1=none)]
    init = np.array([[1.0, 2.0, 3.0]])
    lines = ConstantDelayLines(links, specs, 0.1, interpolation="hermite", history="constant", initial=init)
    ids = lines.plan_nodes(np.array([0, 1]), np.array([3.5, 4.5]))
    assert ids.tolist() == [0, 1]
    np.testing.assert_array_equal(lines._window[:, :, 0, 0], np.repeat(init.T, 2 * lines.slots, axis=1))
    lines.record(0, init, np.zeros((1, 3)))
    with pytest.raises(RuntimeError, match="before the first record"):
        lines.plan_nodes(np.array([2]), np.array([5.5]))
