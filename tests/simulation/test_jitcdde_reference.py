"""Continuous mode against another tool: JiTCDDE (compiled adaptive Bogacki-Shampine with
Hermite history) on a random digraph with distinct delays and the constant history. Skipped
when JiTCDDE is not installed (``pip install 'delaycons[bench]'``)."""
import dataclasses

import numpy as np
import pytest

from _dde import remark3_jitcdde
from delaycons.analysis.generators import random_digraph
from delaycons.simulation import DoubleIntegrator, Scenario, SimulationSettings, simulate

pytest.importorskip("jitcdde")

#: JiTCDDE's global error relative to its tolerance on these networks: measured 0.4-0.9 x rtol
#: on 50-100 agent networks of this family over 50 s (benchmarks/bench_continuous.py); 10 x
#: leaves room without making the comparison vacuous
JITCDDE_ERROR_PER_RTOL = 10.0


def test_continuous_mode_agrees_with_jitcdde():
    rng = np.random.default_rng(7)
    n = 12
    net = random_digraph(n, degree=3, delay=(0.2, 1.0), dof=2, rng=rng)
    sc = Scenario(network=net, models=(DoubleIntegrator(),) * n, q0=rng.uniform(-1, 1, (n, 2)),
                  qdot0=rng.uniform(-1, 1, (n, 2)),
                  simulation=SimulationSettings(duration=10.0, sample_period=0.02, mode="continuous",
                                                history="constant"))
    assert np.unique(net.delay).size == net.num_edges        # distinct delays

    def final(r):
        return np.stack([r.q[-1], r.qdot[-1], r.v[-1]])

    ours, half = final(simulate(sc)), final(simulate(sc, sample_period=0.01))
    richardson = np.abs(ours - half).max() * 16.0 / 15.0     # error of the h = 0.02 s run, fourth order
    rtol = 1e-8
    theirs = remark3_jitcdde(sc, 10.0, rtol=rtol)
    bound = 2.0 * richardson + JITCDDE_ERROR_PER_RTOL * rtol
    err = np.abs(ours - theirs).max()
    assert err <= bound, (err, richardson)
    assert bound < 1e-5                                         # the comparison is not vacuous
    # and the zero history is a different problem: JiTCDDE's answer is not ours for it
    zero = final(simulate(dataclasses.replace(sc, simulation=dataclasses.replace(sc.simulation, history="zero"))))
    assert np.abs(zero - theirs).max() > 100 * bound
