"""Delay mismatch in time: eq. (6)/(23) compensating with assumed delays T̂ != T, simulated, against
the closed form of analysis.mismatch (consensus velocity c and steady offsets delta; the closed
form itself is checked against an exact sympy solution in tests/analysis/test_mismatch.py)."""
import dataclasses
from pathlib import Path

import numpy as np
import pytest

from _scenarios import off_grid_scenario
from delaycons.analysis.graph import check_network
from delaycons.analysis.mismatch import mismatch_prediction
from delaycons.analysis.network import make_leader
from delaycons.reports.load import load_scenario
from delaycons.simulation import simulate
from delaycons.simulation.channels import Channel, ConstantDelay, LinkChannels

DATA = Path(__file__).resolve().parents[1] / "data"
#: the target for double integrators in continuous mode; the runs below end near 1e-9 (their
#: slowest modes, rates about -0.33 1/s leaderless over 60 s and -0.20 1/s grounded by the
#: leader over 100 s, have decayed; RK4 at h = 0.01 s adds about 1e-9)
DI_TOLERANCE = 1e-6


def _mismatched(sc, factors, leader_assumed=None):
    """sc with T̂_ij = T_ij * factors[k] (rounded), and T̂_i0 = leader_assumed on the leader links."""
    net = sc.network
    t_hat = np.round(net.delay * np.asarray(factors), 4)
    edges = tuple(Channel(ConstantDelay(float(d)), assumed_given=float(a), where=f"edges[{k}]")
                  for k, (d, a) in enumerate(zip(net.delay, t_hat)))
    lead = ()
    if net.leader is not None:
        lead = tuple(Channel(ConstantDelay(float(d)), assumed_given=leader_assumed, where=f"leader.edges[{k}]")
                     for k, d in enumerate(net.leader.delay))
    return sc.with_channels(LinkChannels(edges=edges, leader=lead)), t_hat


def _offsets(sc, result):
    """Steady offsets in the closed form's normalisation: q_i - q_L, or q_i - sum_j gamma_w,j q_j."""
    q = result.q[-1]
    if result.leader_q is not None:
        return q - result.leader_q[-1]
    return q - sc.network.gamma("w") @ q


FACTORS = (1.3, 0.7, 1.2, 0.8, 1.1, 0.6, 1.4, 0.9)


@pytest.mark.parametrize("leader", [False, True])
def test_double_integrators_reach_the_closed_form_in_continuous_mode(leader):
    """Five double integrators (Remark 3), W != B, eight off-grid heterogeneous delays, T̂ = T x
    0.6..1.4 (and T̂_i0 = 0.75 s for leader delays 0.43..0.61 s); RK4 on the delay equation."""
    base = off_grid_scenario(duration=100.0 if leader else 60.0, h=0.01)
    if leader:
        lead = make_leader([0.2, -0.1], [0.4, -0.3], [1, 3, 5], [1.0, 1.2, 0.8], [1.5, 1.0, 1.2], [0.61, 0.43, 0.52])
        base = dataclasses.replace(base, network=dataclasses.replace(base.network, leader=lead))
    sc, t_hat = _mismatched(base, FACTORS, leader_assumed=0.75 if leader else None)
    pred = mismatch_prediction(sc.network, t_hat, sc.qdot0, assumed_leader_delay=[0.75] * 3 if leader else None)
    r = simulate(sc)
    assert r.settings.mode == "continuous"
    vel_err = np.abs(r.final_velocity - pred.consensus_velocity).max()
    off_err = np.abs(_offsets(sc, r) - pred.offsets).max()
    assert vel_err <= DI_TOLERANCE and off_err <= DI_TOLERANCE, (vel_err, off_err)
    # what the test tells apart: the paper's prediction (no mismatch) is far outside the tolerance
    assert pred.position_disagreement > 1e3 * DI_TOLERANCE
    if not leader:
        assert pred.velocity_bias > 1e3 * DI_TOLERANCE
        np.testing.assert_allclose(pred.observer_velocity, check_network(sc.network, sc.qdot0).vbar, rtol=1e-12)


@pytest.mark.parametrize("leader", [False, True])
def test_arms_reach_the_closed_form_to_the_simulations_floor(leader):
    """Five planar arms (Slotine-Li, eqs. 10-11), W != B, delays 0.2..1.2 s, 5 ms sampled, 40 s.
    The floor is what the same run without mismatch reaches against the paper's prediction (the
    adaptation transient of eq. (11) decays slowly); with mismatch the run must reach c and delta
    as closely."""
    base = load_scenario(DATA / "five_arms_leader.yaml")
    if not leader:
        base = dataclasses.replace(base, network=base.network.without_leader())
    base = dataclasses.replace(base, simulation=dataclasses.replace(base.simulation, duration=40.0))
    sc, t_hat = _mismatched(base, FACTORS[:7], leader_assumed=0.75 if leader else None)
    pred = mismatch_prediction(sc.network, t_hat, sc.qdot0, assumed_leader_delay=[0.75] if leader else None)
    mismatched, exact = simulate([sc, base])
    reference = np.asarray(check_network(base.network, base.qdot0).consensus_velocity)
    floor_v = np.abs(exact.final_velocity - reference).max()
    floor_q = np.abs(_offsets(base, exact)).max() if leader else np.ptp(_offsets(base, exact), axis=0).max()
    vel_err = np.abs(mismatched.final_velocity - pred.consensus_velocity).max()
    off_err = np.abs(_offsets(sc, mismatched) - pred.offsets).max()
    # within three times the floor: the transients of the two runs differ, not their accuracy
    assert vel_err <= 3 * floor_v and off_err <= 3 * floor_q, (vel_err, floor_v, off_err, floor_q)
    assert pred.position_disagreement > 30 * floor_q
    if not leader:
        assert pred.velocity_bias > 30 * floor_v
