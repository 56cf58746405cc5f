"""What a worker computes: scenarios rebuilt from plain data, axes applied, quantities by their
definitions, batches that equal separate runs, and failures that stay in their own rows."""
import json

import numpy as np
import pytest

from delaycons.analysis.graph import check_network
from delaycons.analysis.spectrum import rightmost_roots
from delaycons.reports.cli import main
from delaycons.reports.load import load_scenario
from delaycons.reports.study import StudyError, read_study, run_chunk
from delaycons.reports.study.worker import WorkerStudy, build_scenario
from delaycons.reports.verify import compare
from delaycons.simulation.integrate import simulate


def _rows(spec, tasks=None):
    tasks = spec.tasks() if tasks is None else tasks
    return run_chunk(spec.plain(), [t.plain() for t in tasks])


def test_a_row_equals_the_simulate_command(study_dir, capsys):
    # the base file alone (no axes): its one task is the scenario `delaycons simulate` runs
    spec = read_study(study_dir("one.yaml", "base: network.yaml\ncompute: [check, analyze, simulate]\n"))
    row = _rows(spec)[0]
    assert main(["simulate", str(study_dir.folder / "network.yaml"), "--json", "--quiet"]) == 0
    single = json.loads(capsys.readouterr().out)
    for key in ("velocity_error", "observer_error", "position_spread", "decay_rate_simulated"):
        assert row[key] == pytest.approx(single[key], rel=1e-12), key
    assert [row["vbar_predicted_1"], row["vbar_predicted_2"]] == pytest.approx(single["vbar_predicted"], rel=1e-15)
    assert row["duration"] == single["duration"]
    assert "leader_tracking_error" not in row           # no leader: no such quantity


def test_axes_scale_the_base_and_set_the_gains(study_dir):
    spec = read_study(study_dir("s.yaml", """\
    base: network.yaml
    axes: {delay_scale: [2.0], gain: [0.5], k: [12.0], sample_period: [0.01]}
    compute: [check]
    """))
    sc = build_scenario(WorkerStudy.from_plain(spec.plain()), spec.tasks()[0].plain())
    base = load_scenario(study_dir.folder / "network.yaml")
    np.testing.assert_array_equal(sc.network.delay, base.network.delay * 2.0)
    np.testing.assert_array_equal(sc.network.b, base.network.b * 0.5)
    assert sc.controller.k == 12.0 and sc.simulation.sample_period == 0.01
    row = _rows(spec)[0]
    # sigma_v = 1 / (1 + sum gamma_i b_ij T_ij) scales by gain * delay_scale = 1 (eq. 5)
    assert row["sigma_v"] == pytest.approx(check_network(base.network).sigma_v, rel=1e-14)
    assert row["error"] == "" and row["spanning_tree"] is True


def test_family_draws_follow_the_task_seed(study_dir):
    spec = read_study(study_dir("f.yaml", """\
    family:
      graph: erdos_renyi
      agents: 12
      p: 0.1
      delay: [0.1, 1.0]
      model: {kind: planar2, links: {m1: [1.2, 2.0], m2: [0.6, 1.0], l1: 0.6, lc1: 0.3, lc2: 0.3,
                                     I1: [0.2, 0.4], I2: 0.25}}
      leader: {velocity: [1.0, -0.5], links: 2}
    seeds: 3
    compute: [check]
    """))
    ws = WorkerStudy.from_plain(spec.plain())
    tasks = [t.plain() for t in spec.tasks()]
    a, a2, b = build_scenario(ws, tasks[0]), build_scenario(ws, tasks[0]), build_scenario(ws, tasks[1])
    assert a.network == a2.network and np.array_equal(a.q0, a2.q0)
    assert a.network != b.network
    # delays on the 5 ms grid (the default sample period), within the range
    steps = a.network.delay / 0.005
    np.testing.assert_allclose(steps, np.round(steps), atol=1e-9)
    assert a.network.delay.min() >= 0.1 - 0.0025 and a.network.delay.max() <= 1.0 + 0.0025
    # the leader's first link goes to a root, so it reaches everyone (Corollary 1)
    assert len(a.network.leader.to) == 2
    assert int(a.network.leader.to[0]) in a.network.spanning_tree.roots
    assert check_network(a.network).leader.spanning_tree
    # every arm drawn in its ranges
    assert {m.kind for m in a.models} == {"planar2"} and len({tuple(m.a) for m in a.models}) == 12
    rows = _rows(spec)
    assert all(r["leader_spanning_tree"] and r["conditions_hold"] for r in rows)


def test_analyze_quantities_equal_the_analyze_command(study_dir, capsys):
    # the base file alone: its one task is the network `delaycons analyze` reads; a rate is
    # positive when stable (README: rates are minus the spectral abscissa)
    spec = read_study(study_dir("a.yaml", "base: network.yaml\ncompute: [analyze]\nanalyze: {roots: 4}\n"))
    row = _rows(spec)[0]
    assert main(["analyze", str(study_dir.folder / "network.yaml"), "--json", "--roots", "4"]) == 0
    single = json.loads(capsys.readouterr().out)
    assert single["decay_rate_predicted"] > 0
    for key in ("spectral_abscissa_w", "spectral_abscissa_b", "decay_rate_predicted"):
        assert row[key] == pytest.approx(single[key], rel=1e-12), key
    assert row["certificate_holds"] is single["certificate"]["holds"]
    assert row["certificate_margin"] == pytest.approx(single["certificate"]["margin"], rel=1e-12)


def test_a_base_without_initial_velocities_simulates_as_the_command_does(study_dir, capsys):
    # no initial: q(0) = q̇(0) = 0, so eq. (5) predicts v̄ = 0 and the agents stay at rest;
    # `delaycons check` gives no v̄ without the file's velocities, `simulate` predicts from q̇(0) = 0
    base = study_dir.folder / "rest.yaml"
    base.write_text((study_dir.folder / "network.yaml").read_text().replace(
        "initial:\n  qdot: [[1.0, 0.0], [0.0, 1.0], [0.5, 0.5], [-1.0, 0.2]]\n", ""))
    spec = read_study(study_dir("rest_study.yaml", "base: rest.yaml\naxes: {gain: [1.0, 2.0]}\n"
                                "compute: [check, simulate]\n"))
    rows = _rows(spec)
    assert main(["simulate", str(base), "--json", "--quiet"]) == 0
    single = json.loads(capsys.readouterr().out)
    assert single["vbar_predicted"] == [0.0, 0.0]
    for row in rows:
        assert row["error"] == ""
        assert "vbar_1" not in row                               # as `check --json`: vbar null
        assert [row["vbar_predicted_1"], row["vbar_predicted_2"]] == [0.0, 0.0]
        assert row["velocity_error"] == 0.0 and row["position_spread"] == 0.0


def test_delays_on_the_grid_stay_in_their_drawn_range(study_dir):
    # the multiples of 0.03 in [0.1, 0.2] are 0.12, 0.15, 0.18, and of 0.05 in [0.11, 0.29] are
    # 0.15, 0.2, 0.25: rounding to the nearest multiple alone gave 0.09 and 0.21, or 0.1 and 0.3
    spec = read_study(study_dir("g.yaml", """\
    base: network.yaml
    randomize: {delay: [0.1, 0.2], delay_step: 0.03}
    seeds: 20
    compute: [check]
    """))
    ws = WorkerStudy.from_plain(spec.plain())
    drawn = np.concatenate([build_scenario(ws, t.plain()).network.delay for t in spec.tasks()])
    np.testing.assert_allclose(np.unique(np.round(drawn, 12)), [0.12, 0.15, 0.18], rtol=1e-12)
    spec = read_study(study_dir("f.yaml", """\
    family: {graph: erdos_renyi, agents: 10, p: 0.3, delay: [0.11, 0.29], delay_step: 0.05,
             leader: {velocity: [1.0, 0.0], links: 3, delay: [0.11, 0.29]}}
    seeds: 5
    compute: [check]
    """))
    ws = WorkerStudy.from_plain(spec.plain())
    for t in spec.tasks():
        net = build_scenario(ws, t.plain()).network
        for delay in (net.delay, net.leader.delay):
            assert set(np.round(delay, 12)) <= {0.15, 0.2, 0.25}, delay
    # a range without a multiple of the step cannot be on the grid: refused before any work
    with pytest.raises(StudyError, match=r"randomize.delay: the range \(0.11, 0.14\) holds no whole multiple of "
                                         r"the delay step 0.05"):
        read_study(study_dir("n.yaml", "base: network.yaml\nrandomize: {delay: [0.11, 0.14], delay_step: 0.05}\n"))
    with pytest.raises(StudyError, match=r"family.leader.delay: the range \(0.001, 0.002\) holds no whole multiple"):
        read_study(study_dir("n.yaml", "family: {graph: erdos_renyi, agents: 3, p: 0.5, "
                                       "leader: {velocity: [0, 0], delay: [0.001, 0.002]}}\n"))


def test_batched_simulation_equals_separate_runs(study_dir, tmp_path):
    spec = read_study(study_dir("b.yaml", """\
    base: network.yaml
    randomize: {delay: [0.1, 0.6], delay_step: 0.005, qdot: [-1.0, 1.0]}
    seeds: 4
    compute: [check, analyze, simulate]
    analyze: {roots: 4}
    """))
    rows = _rows(spec)                       # one call: the four runs as one integration
    ws = WorkerStudy.from_plain(spec.plain())
    for task, row in zip(spec.tasks(), rows):
        sc = build_scenario(ws, task.plain())
        alone = simulate(sc)
        ref = compare(alone, sc, check_network(sc.network, sc.qdot0))
        # the disjoint union changes no agent's arithmetic beyond roundoff of the link sums
        for key in ("velocity_error", "position_spread", "decay_rate_simulated"):
            assert row[key] == pytest.approx(getattr(ref, key), rel=1e-9, abs=1e-13), key
        roots = rightmost_roots(sc.network.system("w"), k=4)
        assert row["spectral_abscissa_w"] == pytest.approx(roots.spectral_abscissa, rel=1e-12)
        assert row["decay_rate_predicted"] == -max(row["spectral_abscissa_w"], row["spectral_abscissa_b"])
    assert len({r["velocity_error"] for r in rows}) == 4         # four different draws


def test_a_diverging_task_is_a_row_with_its_error(study_dir):
    # b_ij * gain = 1.5 * 400 puts h d_b far above 2: the sampled observer's forward Euler diverges
    spec = read_study(study_dir("d.yaml", """\
    base: network.yaml
    axes: {gain: [1.0, 400.0, 2.0]}
    compute: [check, simulate]
    batch: 3
    """))
    rows = _rows(spec)
    ok, bad, ok2 = rows
    assert ok["error"] == "" and ok2["error"] == "" and ok["velocity_error"] is not None
    assert bad["error"].startswith("simulate: SimulationDiverged: simulation diverged")
    assert "velocity_error" not in bad and bad["sigma_v"] is not None     # the check still ran
    # the others equal a batch without the diverging task
    alone = _rows(spec, [spec.tasks()[0], spec.tasks()[2]])
    for key in ("velocity_error", "position_spread"):
        assert ok[key] == pytest.approx(alone[0][key], rel=1e-12) and ok2[key] == pytest.approx(alone[1][key], rel=1e-12)


def test_auto_duration_is_chosen_as_simulate_chooses_it(study_dir, capsys):
    # no simulation.duration in the base: "auto", resolved from the predicted rates per task
    base = study_dir.folder / "auto.yaml"
    base.write_text((study_dir.folder / "network.yaml").read_text().replace("simulation: {duration: 4.0}\n", ""))
    for compute in ("[check, simulate]", "all"):       # roots computed for the duration, or reused
        spec = read_study(study_dir("auto_study.yaml", f"base: auto.yaml\ncompute: {compute}\n"))
        row = _rows(spec)[0]
        assert main(["simulate", str(base), "--json", "--quiet"]) == 0
        single = json.loads(capsys.readouterr().out)
        assert row["error"] == "" and row["duration"] == single["duration"] > 4.0
        assert row["velocity_error"] == pytest.approx(single["velocity_error"], rel=1e-12)


def test_auto_duration_without_a_spanning_tree_does_not_depend_on_analyze(study_dir, capsys):
    # two pairs that never hear each other: no spanning tree, so `simulate` predicts no rate and
    # runs its 40 s; the roots an analyze stage computed must not shorten that
    base = study_dir.folder / "split.yaml"
    base.write_text("agents: 4\nedges:\n  - {to: 1, from: 2, w: 1.0, delay: 0.3}\n"
                    "  - {to: 2, from: 1, w: 1.0, delay: 0.5}\n  - {to: 3, from: 4, w: 2.0, b: 1.0, delay: 0.2}\n"
                    "  - {to: 4, from: 3, w: 1.0, delay: 0.4}\ninitial: {qdot: [[1.0], [0.0], [-1.0], [0.5]]}\n")
    assert main(["simulate", str(base), "--json", "--quiet"]) == 1        # run, but the conditions fail
    single = json.loads(capsys.readouterr().out)
    assert single["duration"] == 40.0 and single["conditions_hold"] is False
    for compute in ("[check, simulate]", "all"):
        text = f"base: split.yaml\ncompute: {compute}\nanalyze: {{roots: 3}}\n"
        spec = read_study(study_dir("split_study.yaml", text))
        row = _rows(spec)[0]
        assert row["conditions_hold"] is False and row["duration"] == 40.0, compute
        assert row["position_spread"] == pytest.approx(single["position_spread"], rel=1e-12)


def test_delay_buffers_that_cannot_fit_are_refused_before_the_auto_duration(study_dir, monkeypatch):
    # delays of 1e6..1e7 s over the 0.005 s step need ~10^9 samples a link: past the memory budget
    # whatever the duration, which the root search on such delays took minutes to choose
    from delaycons.reports.study import worker
    searched = []
    monkeypatch.setattr(worker, "_roots", lambda sc, k: searched.append(sc.name))
    spec = read_study(study_dir("big.yaml", """\
    family: {graph: ring, agents: 3, delay: [1.0e6, 1.0e7]}
    compute: [check, simulate]
    """))
    row, = _rows(spec)
    assert row["error"].startswith("simulate: SimulationTooLarge: the delay buffers need"), row["error"]
    assert row["conditions_hold"] is True and searched == []
