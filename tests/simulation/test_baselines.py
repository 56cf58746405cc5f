"""The baseline consensus laws in time, against their delay margins: just below the margin the
simulated run reaches consensus, just above it the disagreement grows (the margins' closed forms:
pi / (2 lambda_max(L)) for the first-order law, min_k arctan(beta w_k) / w_k for the second-order)."""
from __future__ import annotations

import numpy as np
import pytest

from delaycons.analysis import generators
from delaycons.analysis.margins import delay_margin
from delaycons.analysis.protocols import closed_loop, make_protocol
from delaycons.analysis.spectrum import rightmost_roots
from delaycons.reports.cli import main
from delaycons.simulation import DoubleIntegrator, Scenario, SimulationSettings, protocol_class, simulate

Q0 = np.array([[0.0], [1.0], [-0.5], [0.3], [0.8]])
QD0 = np.array([[0.5], [-0.2], [0.1], [0.4], [-0.3]])


def _spread(run):
    return np.abs(run.qdot - run.qdot.mean(axis=1, keepdims=True)).max(axis=(1, 2))


@pytest.mark.parametrize("kind, params", [("first-order", {}), ("second-order", {"beta": 0.8})])
def test_runs_converge_below_the_margin_and_diverge_above(kind, params):
    net = generators.star(5, w=0.7, delay=0.3)
    protocol = make_protocol(kind, **params)
    margin = delay_margin(closed_loop(net, protocol))
    s_star = margin.delay_scale_margin
    lam = np.linalg.eigvalsh(net.laplacian("w"))
    if kind == "first-order":
        assert margin.margin_seconds == pytest.approx(np.pi / (2 * lam.max()), rel=1e-8)
    for factor, grows in ((0.9, False), (1.1, True)):
        scaled = net.scaled(delay_scale=factor * s_star)
        rate = rightmost_roots(closed_loop(scaled, protocol).system, k=4).spectral_abscissa
        assert (rate > 0) == grows                                   # the analysis either side
        duration = min(400.0, 12.0 / abs(rate))
        sc = Scenario(network=scaled, models=(DoubleIntegrator(),) * 5, q0=Q0, qdot0=QD0,
                      simulation=SimulationSettings(duration=duration, sample_period=0.005, mode="continuous"))
        e = _spread(simulate(sc, protocol=protocol_class(kind, **params)))
        if grows:
            assert e[-1] > 10 * e[0], (factor, e[0], e[-1])
        else:
            assert e[-1] < 1e-3 * e[0], (factor, e[0], e[-1])


def test_the_baselines_need_double_integrators_and_take_only_their_parameters():
    from delaycons.reports.load import builtin_path, load_scenario
    sc = load_scenario(builtin_path("paper-leader"))
    with pytest.raises(ValueError, match="drives double integrators"):
        simulate(sc, protocol="second-order", duration=1.0)
    with pytest.raises(ValueError, match="takes no parameter 'beta'"):
        protocol_class("first-order", beta=1.0)
    with pytest.raises(ValueError, match="beta must be a finite number > 0"):
        protocol_class("second-order", beta=-1.0)


def test_simulate_command_with_a_baseline(tmp_path, capsys):
    path = tmp_path / "star.yaml"
    path.write_text("agents: 3\nedges:\n  - {to: 2, from: 1, w: 1.0, delay: 0.2}\n  - {to: 1, from: 2, w: 1.0, delay: 0.2}\n"
                    "  - {to: 3, from: 1, w: 1.0, delay: 0.2}\n  - {to: 1, from: 3, w: 1.0, delay: 0.2}\n"
                    "initial: {qdot: [[0.5], [-0.2], [0.1]]}\nmodel: {kind: double_integrator}\n"
                    "protocol: {kind: second-order, beta: 1.2}\nsimulation: {sample_period: 0.01}\n")
    import json
    assert main(["simulate", str(path), "--json", "--quiet"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["protocol"] == "second-order" and data["parameters"]["beta"] == 1.2
    assert data["consensus_predicted"] and data["velocity_spread"] < 1e-3
    assert main(["simulate", str(path), "--json", "--quiet", "--protocol", "first-order", "--beta", "1"]) == 2
