"""Packet links (simulation.packets, simulation.channels): Remark 1's buffers against constant
delays, the receivers' bookkeeping against a brute-force replay of the packets, reproducible
draws, what a run reports about its links, and what continuous mode refuses."""
import dataclasses

import numpy as np
import pytest

from _scenarios import di_ring_scenario
from delaycons.analysis.graph import check_network
from delaycons.analysis.network import Network, make_leader
from delaycons.reports.load import builtin_path, load_scenario
from delaycons.simulation import DoubleIntegrator, simulate
from delaycons.simulation import packets as packets_module
from delaycons.simulation.channels import (LATEST, Channel, ChannelSpecError, ConstantDelay, LinkChannels, Receiver,
                                           SinusoidDelay, TraceDelay, UniformDelay)
from delaycons.simulation.links import LinkSet, SumSpec
from delaycons.simulation.packets import PacketDelayLines

H = 0.005


def _paper_di(duration=30.0):
    """The paper's leaderless graph with double integrators (Remark 3), sampled at 5 ms."""
    sc = load_scenario(builtin_path("paper-leaderless"))
    return dataclasses.replace(sc, models=tuple(DoubleIntegrator() for _ in range(6)),
                               simulation=dataclasses.replace(sc.simulation, duration=duration))


def _with(sc, make, *, seed=0, leader=None):
    """sc on channels make(k) for its k-th link (and leader(k) for its leader links)."""
    net = sc.network
    edges = tuple(make(k) for k in range(net.num_edges))
    lead = () if net.leader is None else tuple((leader or make)(k) for k in range(net.leader.to.size))
    return sc.with_channels(LinkChannels(edges=edges, leader=lead, seed=seed))


def _uniform_buffered(k, *, virtual=0.6, loss=0.0):
    return Channel(UniformDelay(0.05 + 0.02 * k, 0.55), loss=loss, receiver=Receiver("buffer", virtual),
                   where=f"edges[{k}]")


def test_covering_buffers_are_the_constant_virtual_delays_and_reach_vbar_of_them():
    """Remark 1: every sample played back exactly D = 0.6 s (120 samples) after it was sent, all on
    time, is the constant delay D; so the run is the constant-delay run at T = D (to roundoff of
    the sums' order) and the sampled observer holds eq. (5)'s v̄ computed with D exactly."""
    sc = _paper_di()
    buffered = _with(sc, _uniform_buffered, seed=5)
    constant = sc.with_channels(None)
    constant = dataclasses.replace(constant, network=buffered.network)          # T = 0.6 s on every link
    rb, rc = simulate(buffered), simulate(constant)
    assert rb.links is not None and rc.links is None
    scale = np.abs(rc.q).max()
    assert np.abs(rb.q - rc.q).max() <= 64 * np.finfo(float).eps * scale
    assert np.abs(rb.v - rc.v).max() <= 64 * np.finfo(float).eps * np.abs(rc.v).max()
    vbar = check_network(buffered.network, sc.qdot0).vbar
    assert not np.allclose(vbar, check_network(sc.network, sc.qdot0).vbar, atol=1e-3)   # T̄ changes v̄
    # the roots (agents 1, 2) conserve eq. (5)'s quantity exactly under forward Euler
    assert np.abs(rb.v[-1, :2] - vbar).max() < 1e-10
    links = rb.links
    assert links.policy == ("buffer",) * 8 and (links.late == 0).all() and (links.lost == 0).all()
    np.testing.assert_allclose(links.age_mean, 0.6, rtol=1e-12)      # the loop sees exactly D
    assert (links.delay_max <= 0.55).all() and (links.delay_min >= 0.05).all()


def test_a_seed_reproduces_a_run_bit_for_bit_whatever_the_draw_blocks(monkeypatch):
    make = lambda k: Channel(UniformDelay(0.1, 0.6), loss=0.1, where=f"edges[{k}]")   # noqa: E731
    sc = _with(_paper_di(duration=4.0), make, seed=11)
    first, again = simulate(sc), simulate(sc)
    assert np.array_equal(first.q, again.q) and np.array_equal(first.links.lost, again.links.lost)
    assert first.settings.seed == 11
    other = simulate(sc, seed=12)
    assert not np.array_equal(first.q, other.q) and other.settings.seed == 12
    # a link's k-th sample gets the same numbers whether drawn 256 or 7 samples at a time
    monkeypatch.setattr(packets_module, "BLOCK", 7)
    small_blocks = simulate(sc)
    assert np.array_equal(first.q, small_blocks.q) and np.array_equal(first.links.discarded, small_blocks.links.discarded)


def test_receivers_do_not_change_the_draws():
    """The same file and seed with other receivers sees the same packets (delays and losses)."""
    make = lambda k: Channel(UniformDelay(0.1, 0.6), loss=0.2, where=f"edges[{k}]")   # noqa: E731
    sc = _with(_paper_di(duration=3.0), make, seed=3)
    latest, buffered = simulate(sc), simulate(sc.with_channels(sc.channels.covering_buffers(H)))
    for name in ("lost", "sent"):
        assert np.array_equal(getattr(latest.links, name), getattr(buffered.links, name))
    for name in ("delay_min", "delay_mean", "delay_max"):
        assert np.array_equal(getattr(latest.links, name), getattr(buffered.links, name))


def _replay_lines(trace, *, loss=0.0, loss_seed=0, receiver=LATEST, steps=60, h=0.1):
    """One link 1 -> 2 (weight 1) carrying the signals z_1(t_k) = k and z_2(t_k) = 10 k: the
    sender's sum is the send index of the sample in use, and a sum of the receiver's own delayed
    signal (the classical laws' x_i(t - T_ij)) reads the receiver's sample of the same index.
    Losses come from numpy's generator seeded ``loss_seed``: sample k is lost when the k-th number
    it draws is below ``loss`` (the lines draw (samples, links) arrays)."""
    net = Network.from_edges(2, [(2, 1, 1.0, 1.0, 0.3)], dof=1)
    links = LinkSet.union([net], [np.arange(2)])
    specs = [SumSpec(signal_rows=slice(0, 1), weight="w", source=source, leader_c0=np.zeros((1, 0)),
                     leader_c1=np.zeros((1, 0))) for source in ("sender", "receiver")]
    channel = Channel(TraceDelay(np.asarray(trace, dtype=float)), loss=loss, receiver=receiver, where="edges[0]")
    generators = [(np.random.default_rng(99), np.random.default_rng(loss_seed), 1)]
    lines = PacketDelayLines(links, specs, h, steps, history="zero", initial=np.zeros((1, 2)),
                             packet=np.array([True]), leader_packet=np.zeros(0, dtype=bool), channels=[channel],
                             columns=np.array([0]), generators=generators)
    delivered = []
    for k in range(steps + 1):
        lines.record(k, np.array([[float(k), 10.0 * k]]))
        sums = lines.sums(k, 0.0)
        assert sums[1, 1] == 10.0 * sums[0, 1] and sums[:, 0].tolist() == [0.0, 0.0]
        delivered.append(sums[0, 1])
    return np.array(delivered), lines


@pytest.mark.parametrize("loss", [0.0, 0.3])
def test_out_of_order_arrivals_never_move_the_receiver_backwards(loss):
    """A trace that makes later samples overtake earlier ones: the latest receiver uses, at each
    instant, the newest sample (by send time) that has arrived and was not lost, from a
    brute-force replay of the packets, and what it delivers never decreases."""
    h, steps = 0.1, 60
    rng = np.random.default_rng(4)
    trace = np.round(rng.uniform(0.05, 0.95, steps + 1), 2)          # delays up to 9 steps: heavy reordering
    delivered, lines = _replay_lines(trace, loss=loss, loss_seed=21, steps=steps, h=h)
    lost = np.random.default_rng(21).random(steps + 1) < loss
    assert lost.any() == (loss > 0)
    arrival = np.where(lost, np.inf, np.arange(steps + 1) + np.ceil(trace / h - 1e-9))
    expected = [max([k for k in range(n + 1) if arrival[k] <= n], default=None) for n in range(steps + 1)]
    for n, (got, want) in enumerate(zip(delivered, expected)):
        assert got == (0.0 if want is None else float(want)), n
    assert (np.diff(delivered) >= 0).all()
    # every sample arrived; those that came after a newer one was in use were discarded
    used = len({int(v) for v, w in zip(delivered, expected) if w is not None})
    arrived = int((arrival <= steps).sum())
    assert lines.arrived[0] == arrived and lines.adopted[0] == used and lines.lost[0] == lost.sum()
    assert 0 < arrived - used == lines.arrived[0] - lines.adopted[0]


def test_a_buffer_plays_each_sample_exactly_its_delay_after_sending_and_drops_late_ones():
    """Buffer D = 0.5 s = 5 steps: at t_n the receiver uses sample n - 5 if it arrived within 0.5 s,
    else holds the last one it played; late samples are counted."""
    h, steps = 0.1, 60
    rng = np.random.default_rng(8)
    trace = np.round(rng.uniform(0.1, 0.7, steps + 1), 2)
    delivered, lines = _replay_lines(trace, receiver=Receiver("buffer", 0.5), steps=steps, h=h)
    on_time = trace <= 0.5
    held = None
    for n in range(steps + 1):
        k = n - 5
        if k >= 0 and on_time[k]:
            held = k
        assert delivered[n] == (0.0 if held is None else float(held)), n
    assert lines.late[0] == int((~on_time).sum()) and lines.arrived[0] == lines.adopted[0]


def test_losses_and_delays_seen_are_counted():
    """Loss p = 0.25 on 1 + T / h samples per link: the lost count is binomial; the delays seen
    stay in the process's bounds; the mean age of a latest receiver is below its mean delay
    (the newest of several samples in flight is younger than a typical one)."""
    make = lambda k: Channel(UniformDelay(0.1, 0.6), loss=0.25, where=f"edges[{k}]")   # noqa: E731
    r = simulate(_with(_paper_di(duration=10.0), make, seed=2))
    links = r.links
    sent = 2001
    assert (links.sent == sent).all()
    sigma = np.sqrt(sent * 0.25 * 0.75)
    assert (np.abs(links.lost - 0.25 * sent) <= 5 * sigma).all()
    assert (links.delay_min >= 0.1).all() and (links.delay_max <= 0.6).all()
    assert (np.abs(links.delay_mean - 0.35) <= 5 * 0.5 / np.sqrt(12 * 0.75 * sent)).all()
    assert (links.age_mean < links.delay_mean).all() and (links.discarded > 0).all()
    assert links.to_list()[0]["entry"] == "edges[0]"


def test_a_short_buffer_is_a_warning_with_its_late_fraction_and_the_run_counts_them():
    """Buffer 0.45 s on U(0.1, 0.6): a fraction (0.6 - 0.45) / 0.5 = 0.3 of the samples is late."""
    make = lambda k: Channel(UniformDelay(0.1, 0.6), receiver=Receiver("buffer", 0.45), where=f"edges[{k}]")  # noqa: E731
    sc = _with(_paper_di(duration=10.0), make, seed=9)
    warnings = sc.channels.warnings(H)
    assert len(warnings) == 8 and all("30% of the samples arrive late" in w for w in warnings)
    assert warnings[0].startswith("edges[0]: the buffer delay 0.45 s is shorter")
    links = simulate(sc).links
    sigma = np.sqrt(2001 * 0.3 * 0.7) / 2001
    assert (np.abs(links.late_fraction - 0.3) <= 5 * sigma).all()
    # a sinusoid 0.4 ± 0.2 above 0.5 for arccos(0.5) / pi = 1/3 of its period
    assert Channel(SinusoidDelay(0.4, 0.2, 5.0), receiver=Receiver("buffer", 0.5)).late_fraction == pytest.approx(1 / 3)
    assert LinkChannels(edges=(Channel(SinusoidDelay(0.4, 0.2, 5.0), receiver=Receiver("buffer", 0.6)),)).warnings() == []


def test_buffered_leader_links_are_the_constant_leader_delay():
    net = Network.from_edges(3, [(2, 1, 1.0, 1.5, 0.2), (3, 2, 0.8, 1.0, 0.3), (1, 3, 1.2, 0.7, 0.25)], dof=2,
                             leader=make_leader([0.5, 0.5], [1.5, 2.0], [1], [1.0], [1.5], [0.4]))
    base = di_ring_scenario(mode="sampled", h=H, duration=6.0)
    sc = dataclasses.replace(base, network=net, models=base.models[:3], q0=base.q0[:3], qdot0=base.qdot0[:3])
    lead = lambda k: Channel(UniformDelay(0.1, 0.45), receiver=Receiver("buffer", 0.45), where="leader.edges[0]")  # noqa: E731
    buffered = _with(sc, lambda k: Channel(ConstantDelay(float(net.delay[k])), where=f"edges[{k}]"), leader=lead)
    constant = dataclasses.replace(sc, network=buffered.network)
    rb, rc = simulate(buffered), simulate(constant)
    assert rb.links.policy == ("ideal", "ideal", "ideal", "buffer") and rb.links.sender[-1] == 0
    assert np.abs(rb.q - rc.q).max() <= 1e-12 * np.abs(rc.q).max()


def test_a_batch_with_packet_links_equals_separate_runs():
    make = lambda k: Channel(UniformDelay(0.1, 0.6), loss=0.1, where=f"edges[{k}]")   # noqa: E731
    a = _with(_paper_di(duration=2.0), make, seed=1)
    b = _paper_di(duration=2.0)
    ra, rb = simulate([a, b])
    sa, sb = simulate(a), simulate(b)
    assert np.abs(ra.q - sa.q).max() <= 1e-13 and np.abs(rb.q - sb.q).max() <= 1e-13
    assert rb.links is None and np.array_equal(ra.links.lost, sa.links.lost)


def test_continuous_mode_runs_covering_buffers_and_refuses_other_processes():
    sc = di_ring_scenario(mode="continuous", h=0.01, duration=2.0)
    covered = _with(sc, lambda k: Channel(UniformDelay(0.1, 0.45), receiver=Receiver("buffer", 0.5), where=f"edges[{k}]"))
    constant = dataclasses.replace(sc, network=covered.network)
    assert np.array_equal(simulate(covered).q, simulate(constant).q)     # exactly the constant delay D
    for make in (lambda k: Channel(UniformDelay(0.1, 0.45), where=f"edges[{k}]"),
                 lambda k: Channel(ConstantDelay(0.3), loss=0.1, where=f"edges[{k}]"),
                 lambda k: Channel(UniformDelay(0.1, 0.6), receiver=Receiver("buffer", 0.5), where=f"edges[{k}]")):
        with pytest.raises(ValueError, match=r"edges\[0\] .* continuous mode integrates constant delays only"):
            simulate(_with(sc, make))


def test_a_trace_too_short_for_the_run_is_refused_by_name():
    sc = _with(_paper_di(duration=1.0), lambda k: Channel(TraceDelay(np.full(50, 0.3), "x.csv"), where=f"edges[{k}]"))
    with pytest.raises(ChannelSpecError, match=r"edges\[0\]: the trace x.csv holds 50 delays but the run sends 201"):
        simulate(sc)


def test_assumed_and_nominal_delays_follow_their_defaults():
    uni = UniformDelay(0.1, 0.5)
    assert Channel(uni).assumed_delay == pytest.approx(0.3) == Channel(uni).nominal_delay   # unbuffered: the mean
    buf = Channel(uni, receiver=Receiver("buffer", 0.8))
    assert buf.assumed_delay == buf.nominal_delay == 0.8 and buf.constant_equivalent and not buf.mismatched
    mism = Channel(ConstantDelay(0.5), assumed_given=0.6)
    assert mism.nominal_delay == 0.5 and mism.assumed_delay == 0.6 and mism.mismatched and mism.ideal
    assert not Channel(uni, assumed_given=0.45).mismatched        # unbuffered: the analysis uses the assumed delay
    with pytest.raises(ChannelSpecError, match="min = 0.6 exceeds max = 0.1"):
        UniformDelay(0.6, 0.1)
    with pytest.raises(ChannelSpecError, match=r"loss must be in \[0, 1\)"):
        Channel(uni, loss=1.0)
    with pytest.raises(ChannelSpecError, match="a buffer's delay must be a finite number > 0"):
        Receiver("buffer", 0.0)


def test_a_buffer_between_two_samples_is_played_at_the_next_sample_instant():
    """D = 0.5025 s is 100.5 samples of 5 ms: a sampled receiver can use a sample only at its
    instants, so each is used from 0.505 s after it was sent, and the file is warned about it."""
    make = lambda k: Channel(UniformDelay(0.1, 0.5), receiver=Receiver("buffer", 0.5025), where=f"edges[{k}]")  # noqa: E731
    sc = _with(_paper_di(duration=2.0), make)
    warnings = sc.channels.warnings(H)
    assert len(warnings) == 8 and "uses each sample from 0.505 s after it was sent" in warnings[0]
    links = simulate(sc).links
    np.testing.assert_allclose(links.age_mean, 0.505, rtol=1e-12)
    np.testing.assert_allclose(links.first_use, 0.505, rtol=1e-12)
