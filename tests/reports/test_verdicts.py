"""Verdicts on users' own networks: networks the theorem covers pass with the defaults (the
duration chosen from the predicted rates), a too-short run is INCONCLUSIVE with the duration that
decides it, and only contradictions FAIL (a wrong v̄, a graph without a spanning tree, a run that
diverges)."""
from __future__ import annotations

import dataclasses
import re
from pathlib import Path

import numpy as np
import pytest

from delaycons.analysis.claims import Verdict
from delaycons.reports.load import load_scenario, parse_scenario
from delaycons.reports.verify import Expectations, verify

DATA = Path(__file__).resolve().parents[1] / "data"


def _simulated(v):
    return [c for c in v.checks if c.path == "simulation"]


@pytest.mark.parametrize("name", ["five_arms_leader", "slow_di_leader", "slow_arms_leaderless", "slow_di_leaderless"])
def test_covered_networks_pass_with_the_defaults(name):
    # arms with b != w and delays 0.2-1.2 s; weak rings (rates 0.05-0.09 /s); delays up to 5 s
    v = verify(load_scenario(DATA / f"{name}.yaml"))
    assert v.duration_reason.startswith("auto"), v.duration_reason
    bad = [(c.claim, c.verdict.value, c.detail) for c in v.checks if c.verdict is not Verdict.PASS]
    assert not bad, bad
    # the paper's three simulated claims on positions/velocities and three of Remark 3 (the
    # baselines' margin cross-check adds runs of its own on double integrators)
    assert len([c for c in _simulated(v) if c.statement != "Baselines"]) == 6


def test_a_too_short_run_is_inconclusive_and_says_what_decides_it():
    sc = load_scenario(DATA / "slow_di_leader.yaml")
    short = verify(sc, duration=40.0)
    undecided = [c for c in _simulated(short) if c.verdict is Verdict.INCONCLUSIVE]
    assert undecided and not [c for c in short.checks if c.verdict is Verdict.FAIL]
    needed = max(float(re.search(r"run about (\d+) s", c.decide).group(1)) for c in undecided)
    assert needed > 40.0
    longer = verify(sc, duration=needed)
    assert all(c.verdict is Verdict.PASS for c in _simulated(longer)), [c.detail for c in _simulated(longer)]


def test_a_wrong_consensus_velocity_fails():
    sc = load_scenario(DATA / "slow_di_leader.yaml")
    wrong = Expectations(consensus_velocity={sc.name: (0.55,)})      # q̇_L is 0.5
    v = verify(sc, expectations=wrong, duration=300.0)
    failed = {c.claim for c in v.checks if c.verdict is Verdict.FAIL}
    assert "observer v_i -> q̇_L" in failed and "q̇_i -> q̇_L" in failed
    assert any("settled" in c.detail for c in v.checks if c.verdict is Verdict.FAIL)
    # positions are judged against the leader's trajectory, which the override does not move
    positions = [c for c in v.checks if c.claim == "q_i - q_L -> 0"]
    assert positions and all(c.verdict is Verdict.PASS for c in positions)


def test_a_graph_without_a_spanning_tree_fails():
    data = {"agents": 3, "edges": [{"to": 2, "from": 1, "w": 1.0, "delay": 0.5}],
            "initial": {"qdot": [[0.1], [0.2], [0.3]]}, "simulation": {"duration": 5.0, "sample_period": 0.01}}
    v = verify(parse_scenario(data, default_name="split"))
    lemma1 = [c for c in v.checks if c.statement == "Lemma 1"]
    assert lemma1 and lemma1[0].verdict is Verdict.FAIL and not v.passed


def test_links_shorter_than_the_sample_period_are_stepped_at_their_delay_in_continuous_mode():
    # a 3-ring on 1.5-3 ms links and the default 5 ms sample period: Remark 3's continuous run
    # (RK4 on the delay equation) refused a step longer than a delay, and the report stopped
    # with exit status 2 on a network the theorem covers
    data = {"agents": 3, "edges": [{"to": 2, "from": 1, "w": 2.0, "delay": 0.0015},
                                   {"to": 3, "from": 2, "w": 1.0, "delay": 0.002},
                                   {"to": 1, "from": 3, "w": 1.5, "delay": 0.003}],
            "initial": {"qdot": [[0.1], [0.2], [0.6]]}, "simulation": {"duration": 12.0}}
    v = verify(parse_scenario(data, default_name="fast-links"))
    runs = {run.label: run for run in v.runs}
    assert runs["scenario"].scenario.simulation.sample_period == 0.005
    assert runs["Remark 3"].scenario.simulation.sample_period == 0.0015
    assert runs["Remark 3"].result is not None and not runs["Remark 3"].diverged
    assert not [c for c in v.checks if c.verdict is Verdict.FAIL], [c.detail for c in v.checks]


def test_a_diverging_run_fails_and_names_a_stable_step():
    # double integrators with a stiff link: h k < 2 fails at k = 300, h = 0.01
    sc = load_scenario(DATA / "slow_di_leader.yaml")
    stiff = dataclasses.replace(sc, controller=dataclasses.replace(sc.controller, k=300.0))
    v = verify(stiff, duration=20.0)
    runs = {run.label: run for run in v.runs}
    assert runs["scenario"].result is None and "stable" in runs["scenario"].diverged
    failed = [c for c in v.checks if c.path == "simulation" and c.verdict is Verdict.FAIL]
    assert len(failed) >= 3 and all("diverged" in c.detail for c in failed)


def test_the_decision_level_follows_the_run():
    v = verify(load_scenario(DATA / "slow_di_leader.yaml"), duration=300.0)
    run = v.runs[0]
    for key, c in run.convergence.items():
        # the level is 1e-3 of the error's own initial size (or ten floors), not a fixed number
        assert c.level == pytest.approx(max(10 * c.floor, 1e-3 * c.error_start))
        assert np.isfinite(c.floor) and c.floor < c.level
