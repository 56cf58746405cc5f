"""Property test: ``analyze_network`` answers on every small network, whatever its scales.

Random digraphs of 2-8 agents, weights 1e-3-1e3 and delays 0.01-50 s (log-uniform, three
significant digits as a scenario file would give them), with or without a leader, run the whole
analysis (graph conditions, roots, counts, certificates, sweeps, the exact derivation, Padé):
it must return, with no named numerical failure (every one is an ArithmeticError), and every
root it reports must have a relative residual sigma_min(M) / term scale of at most 1e-10.
Hypothesis runs derandomized (the same draws in every CI run) with a bounded number of examples.
"""
from __future__ import annotations

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from delaycons.analysis.network import Network, make_leader
from delaycons.analysis.summary import analyze_network

#: The residual every reported root must meet (relative sigma_min of M at the root).
RESIDUAL_TARGET = 1e-10


def _sig3(x: float) -> float:
    return float(f"{x:.3g}")


@st.composite
def networks(draw):
    n = draw(st.integers(2, 8))
    pairs = [(i, j) for i in range(1, n + 1) for j in range(1, n + 1) if i != j]
    links = draw(st.lists(st.sampled_from(pairs), min_size=1, max_size=min(len(pairs), 3 * n), unique=True))
    log_w = st.floats(-3.0, 3.0, allow_nan=False)
    log_t = st.floats(-2.0, float(np.log10(50.0)), allow_nan=False)
    edges = [(i, j, _sig3(10 ** draw(log_w)), _sig3(10 ** draw(log_w)), _sig3(10 ** draw(log_t)))
             for i, j in links]
    leader = None
    if draw(st.booleans()):
        to = draw(st.lists(st.integers(1, n), min_size=1, max_size=2, unique=True))
        w0 = [_sig3(10 ** draw(log_w)) for _ in to]
        b0 = [_sig3(10 ** draw(log_w)) for _ in to]
        t0 = [_sig3(10 ** draw(log_t)) for _ in to]
        leader = make_leader([0.0], [1.0], to, w0, b0, t0)
    net = Network.from_edges(n, edges, dof=1, leader=leader)
    qdot0 = np.array([[_sig3(draw(st.floats(-2.0, 2.0)))] for _ in range(n)])
    return net, qdot0


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(networks())
def test_analysis_answers_on_any_small_network(case):
    net, qdot0 = case
    summary = analyze_network(net, qdot0)          # any named numerical failure fails the test
    for which in ("w", "b"):
        res = summary.roots[which]
        assert res.roots.size >= 1
        assert np.all(np.isfinite(res.roots))
        assert np.all(res.residuals <= RESIDUAL_TARGET), (which, res.roots, res.residuals)
        assert res.validation is not None and res.validation.count >= 1
        assert summary.rhp[which].count >= 0
