"""Network.scaled: every weight times a gain, every delay times a scale, the leader's links too."""
import numpy as np
import pytest

from delaycons.analysis.generators import random_digraph, ring, ring_roots
from delaycons.analysis.graph import check_network
from delaycons.analysis.network import NetworkError, make_leader
from delaycons.analysis.spectrum import rightmost_roots


def test_scaled_arrays_and_leader():
    lead = make_leader([0.0], [1.0], [1, 3], [1.0, 2.0], [0.5, 0.25], [0.2, 0.4])
    net = random_digraph(5, rng=np.random.default_rng(3), leader=lead, name="r5")
    out = net.scaled(gain=2.0, delay_scale=0.5)
    np.testing.assert_array_equal(out.w, net.w * 2.0)
    np.testing.assert_array_equal(out.b, net.b * 2.0)
    np.testing.assert_array_equal(out.delay, net.delay * 0.5)
    np.testing.assert_array_equal(out.leader.w, [2.0, 4.0])
    np.testing.assert_array_equal(out.leader.b, [1.0, 0.5])
    np.testing.assert_array_equal(out.leader.delay, [0.1, 0.2])
    np.testing.assert_array_equal(out.leader.velocity, lead.velocity)
    assert out.name == "r5" and net.scaled(name="x").name == "x"
    assert net.scaled() == net


def test_sigma_follows_the_product_of_gain_and_delay_scale():
    # sigma_v = 1 / (1 + sum gamma_i b_ij T_ij) (eq. 5): gamma is invariant under a common gain,
    # so the sum is multiplied by gain * delay_scale
    net = random_digraph(7, rng=np.random.default_rng(5))
    base = check_network(net)
    out = check_network(net.scaled(gain=3.0, delay_scale=0.25))
    assert out.sigma_v == pytest.approx(1.0 / (1.0 + 0.75 * (1.0 / base.sigma_v - 1.0)), rel=1e-13)
    np.testing.assert_allclose(out.gamma_b, base.gamma_b, rtol=1e-12)


def test_scaled_ring_roots_match_lambert_w():
    # the directed ring with weight g w and delay s T: the closed form of generators.ring_roots
    net = ring(5, w=1.0, delay=1.0).scaled(gain=1.5, delay_scale=0.4)
    roots = rightmost_roots(net.system("w"), k=6).roots
    exact = ring_roots(5, 1.5, 0.4)
    for z in roots:
        assert np.min(np.abs(exact - z)) < 1e-9 * max(1.0, abs(z))


@pytest.mark.parametrize("kwargs", [{"gain": 0.0}, {"gain": -1.0}, {"delay_scale": float("nan")},
                                    {"delay_scale": float("inf")}, {"gain": True}])
def test_scaled_refuses_bad_factors(kwargs):
    with pytest.raises(NetworkError, match="must be a finite number > 0"):
        ring(3).scaled(**kwargs)


@pytest.mark.parametrize("kwargs, entry", [({"gain": 1e100}, "w of link"), ({"gain": 1e-101}, "w of link"),
                                           ({"delay_scale": 1e120}, "delay of link"),
                                           ({"delay_scale": 1e-120}, "delay of link")])
def test_scaled_keeps_the_numbers_in_a_scenarios_range(kwargs, entry):
    # weights of 3 times 1e100 pass 1e100, the largest a scenario's number may be; products of
    # such weights reached LAPACK as inf. The refusal names the first link out of range
    net = ring(3, w=3.0, delay=0.5)
    with pytest.raises(NetworkError, match=f"{entry} 3 -> 1 from .* (more|less) than 1e[+-]100"):
        net.scaled(**kwargs)
    # the leader's links count too: followers' weights (1e-3) stay in range, the leader's (1e3) not
    lead = make_leader([0.0], [1.0], [2], [1e3], [1.0], [0.2])
    weak = type(net)(n=3, dof=1, to=net.to, frm=net.frm, w=np.full(3, 1e-3), b=net.b, delay=net.delay, leader=lead)
    with pytest.raises(NetworkError, match="w of leader link 0 -> 2"):
        weak.scaled(gain=1e98)
    # the range's own ends are allowed
    assert net.scaled(gain=1e100 / 3.0).w.max() <= 1e100
