"""The study file: the smallest one as written, the design's order and seeds, and refusals by name."""
import json

import numpy as np
import pytest

from delaycons.reports.cli import main
from delaycons.reports.study import StudyError, parse_study, read_study
from delaycons.reports.study.spec import task_seed

SMALLEST = """\
base: network.yaml              # a scenario file, relative to the study file (or `family:`)
axes:                           # a grid: every combination
  delay_scale: [0.5, 1.0, 2.0]  # every delay multiplied
  gain: [0.5, 1.0]              # every w and b multiplied
seeds: 2                        # repetitions per point (random families, random delays)
seed: 1                         # the study seed
compute: [check, simulate]      # and/or analyze
"""


def test_smallest_study_file_as_written(study_dir):
    spec = read_study(study_dir("study.yaml", SMALLEST))
    assert spec.axis_names == ("delay_scale", "gain") and spec.seeds == 2 and spec.compute == ("check", "simulate")
    tasks = spec.tasks()
    assert len(tasks) == spec.num_tasks == 12
    # the grid's first axis varies slowest, the repetitions fastest
    assert [dict(t.values) for t in tasks[:4]] == [{"delay_scale": 0.5, "gain": 0.5}] * 2 + \
        [{"delay_scale": 0.5, "gain": 1.0}] * 2
    assert [(t.point, t.repeat) for t in tasks[:3]] == [(0, 0), (0, 1), (1, 0)]
    assert spec.base_path == study_dir.folder / "network.yaml"


def test_task_seeds_are_the_spawned_children_of_the_study_seed():
    children = np.random.SeedSequence(1).spawn(5)
    for i, child in enumerate(children):
        assert task_seed(1, i) == int(child.generate_state(1, np.uint64)[0] >> np.uint64(1))
    assert len({task_seed(1, i) for i in range(100)}) == 100
    assert task_seed(2, 0) != task_seed(1, 0)


def test_random_axes_are_drawn_together_and_reproducibly(study_dir):
    text = """\
    base: network.yaml
    axes:
      delay_scale: [1.0, 2.0]
      gain: {uniform: [0.5, 2.0]}
      k: {loguniform: [10.0, 100.0]}
    samples: 5
    seed: 3
    compute: [check]
    """
    a = read_study(study_dir("a.yaml", text))
    b = read_study(study_dir("b.yaml", text))
    assert a.points == b.points and len(a.points) == 10
    gains = [p["gain"] for p in a.points]
    # the same five draws at every grid value (common random numbers across the grid)
    assert gains[:5] == gains[5:] and len(set(gains[:5])) == 5
    assert all(0.5 <= g <= 2.0 for g in gains) and all(10.0 <= p["k"] <= 100.0 for p in a.points)
    other = read_study(study_dir("c.yaml", text.replace("seed: 3", "seed: 4")))
    assert [p["gain"] for p in other.points] != gains


def test_seed_axis_seeds_each_task_directly(study_dir):
    spec = read_study(study_dir("s.yaml", """\
    family: {graph: ring, agents: 3}
    axes: {seed: [11, 12]}
    compute: [check]
    """))
    assert [t.seed for t in spec.tasks()] == [11, 12]
    from delaycons.reports.study import run_chunk
    from delaycons.reports.study.table import columns
    rows = run_chunk(spec.plain(), [t.plain() for t in spec.tasks()])
    cols = columns(rows, spec.axis_names)
    assert cols.count("seed") == 1 and [r["seed"] for r in rows] == [11, 12]


def test_fingerprint_follows_the_study_and_the_base(study_dir):
    path = study_dir("study.yaml", SMALLEST)
    first = read_study(path).fingerprint
    assert read_study(path).fingerprint == first
    assert read_study(study_dir("study.yaml", SMALLEST.replace("seed: 1", "seed: 2"))).fingerprint != first
    net = study_dir.folder / "network.yaml"
    net.write_text(net.read_text().replace("delay: 0.3", "delay: 0.35"))
    assert read_study(study_dir("study.yaml", SMALLEST)).fingerprint != first


BAD = [
    ("axes: {dealy_scale: [1.0]}", "axes: unknown axis 'dealy_scale'"),
    ("axes: {delay_scale: []}", "axes.delay_scale is an empty grid"),
    ("axes: {gain: [1.0, -2.0]}", r"axes.gain\[1\] must be a finite number > 0, got -2.0"),
    # finite and > 0, but beyond a scenario's range: the message says which bound
    ("axes: {gain: [1.0, 1e300]}", r"axes.gain\[1\] = 1e\+300 is out of the range .* \(1e-100 to 1e\+100\)"),
    ("axes: {delay_scale: [1e-200]}", r"axes.delay_scale\[0\] = 1e-200 is out of the range"),
    ("axes: {gain: {normal: [1.0, 0.1]}}\nsamples: 3", "axes.gain: unknown distribution 'normal'"),
    ("axes: {gain: {uniform: [2.0, 1.0]}}\nsamples: 3", r"axes.gain.uniform = \[2, 1\] needs low <= high"),
    ("axes: {gain: {loguniform: [0.0, 1.0]}}\nsamples: 3", r"axes.gain.loguniform\[0\] must be a finite number > 0"),
    ("axes: {gain: {uniform: [1.0]}}\nsamples: 3", r"axes.gain.uniform must be \[low, high\]"),
    ("axes: {gain: {uniform: [0.5, 1.0]}}", "samples: missing"),
    ("axes: {beta: [0.5, 1.0]}", "axes.beta: beta is the second-order baseline protocol's velocity gain"),
    ("axes: {receiver: [latest]}", "axes.receiver: receiver policies"),
    ("axes: {protocol: [first-order]}", "axes.protocol: 'first-order' cannot be studied"),
    ("axes: {sample_period: [0.005, 50.0]}", "sample_period = 50 exceeds the duration 4"),
    ("compute: [check, simulation]", r"compute\[1\]: unknown 'simulation'"),
    ("seeds: 0", "seeds must be a whole number"),
    ("controller: {K: -1}", "controller.K must be > 0"),
    ("simulation: {mode: rk45}", "simulation.mode must be one of"),
    # the design is built before any task: a million points take ~13 s and ~0.7 GB
    ("axes: {gain: {uniform: [0.5, 2.0]}}\nsamples: 2000000", "samples must be a whole number"),
    ("axes: {gain: {uniform: [0.5, 2.0]}}\nsamples: 600000\nseeds: 2", "1,200,000 tasks, more than the 1,000,000"),
]


def _refused(study_dir, capsys, path) -> str:
    """Run the study file ``path``: refused with exit 2 in one line, before any work (no output
    folder); returns the line."""
    code = main(["study", str(path), "--out", str(study_dir.folder / "out"), "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and len(err.strip().splitlines()) == 1, err
    assert not (study_dir.folder / "out").exists()
    return err


@pytest.mark.parametrize("extra, message", BAD)
def test_bad_study_files_are_one_line_errors_with_exit_2(study_dir, capsys, extra, message):
    path = study_dir("bad.yaml", "base: network.yaml\n" + extra + "\n")
    err = _refused(study_dir, capsys, path)
    assert "Traceback" not in err
    import re
    assert re.search(message, err), err


@pytest.mark.parametrize("text, message", [
    ("axes: {gain: [1.0]}", r"missing 'base' \(a scenario file\) or 'family'"),
    ("base: nowhere.yaml", "base: .*nowhere.yaml: no such file"),
    ("base: network.yaml\nfamily: {graph: ring, agents: 3}", "give either 'base' or 'family'"),
    ("family: {graph: lattice, agents: 3}", "family.graph: unknown 'lattice'"),
    ("family: {graph: erdos_renyi, agents: 5}", "family: missing 'p'"),
    ("family: {graph: erdos_renyi, agents: 5, p: 1.5}", r"family.p must be a probability in \[0, 1\], got 1.5"),
    ("family: {graph: erdos_renyi, agents: 5, p: -0.5}", r"family.p must be a probability in \[0, 1\]"),
    # a count of links per agent is below the number of agents (the generators' own rule)
    ("family: {graph: random_digraph, agents: 3, degree: 10}", r"family.degree must be a whole number in 0..2, got 10"),
    ("family: {graph: ring_lattice, agents: 3, k: 0}", r"family.k must be a whole number in 1..2, got 0"),
    ("family: {graph: scale_free, agents: 3, m: 5}", r"family.m must be a whole number in 1..2, got 5"),
    # a graph that is no name, not a key of the registry (it was an internal error)
    ("family: {graph: [ring], agents: 3}", r"family.graph: unknown \['ring'\]"),
    ("family: {graph: {ring: 1}, agents: 3}", r"family.graph: unknown \{'ring': 1\}"),
    ("family: {graph: ring, agents: 5, w: [2.0, 1.0]}", r"family.w = \[2, 1\] needs low <= high"),
    ("family: {graph: ring, agents: 5, model: {kind: planar2}}", "family.model: a planar2 family needs 'links'"),
    ("family: {graph: ring, agents: 5, colour: red}", "family: unknown key 'colour'"),
    ("base: network.yaml\nrandomize: {delay_step: 0.01}", "randomize.delay_step needs randomize.delay"),
])
def test_bad_bases_and_families(study_dir, capsys, text, message):
    import re
    path = study_dir("bad.yaml", text + "\n")
    code = main(["study", str(path), "--out", str(study_dir.folder / "out"), "--json"])
    captured = capsys.readouterr()
    assert code == 2 and len(captured.err.strip().splitlines()) == 1
    assert re.search(message, captured.err), captured.err
    assert json.loads(captured.out)["error"]["kind"] == "error"


def test_parse_study_names_the_top_level_key():
    with pytest.raises(StudyError, match="top level: unknown key 'axis'"):
        parse_study({"family": {"graph": "ring", "agents": 3}, "axis": {}})


def test_distributions_draw_what_they_name(study_dir):
    # 4000 draws: each fraction below has binomial standard deviation <= sqrt(0.25 / 4000) = 0.0079,
    # so 5 standard deviations allow 0.04
    spec = read_study(study_dir("d.yaml", """\
    family: {graph: ring, agents: 3, model: {kind: planar2, links: {m1: 1.5, m2: 0.8, l1: 0.6, lc1: 0.3,
                                                                     lc2: 0.3, I1: 0.3, I2: 0.25}}}
    axes:
      gain: {uniform: [1.0, 3.0]}
      K: {loguniform: [0.5, 4.0]}
      Gamma: {choice: [1.0, 2.0, 5.0]}
    samples: 4000
    compute: [check]
    """))
    gain = np.array([p["gain"] for p in spec.points])
    K = np.array([p["K"] for p in spec.points])
    gamma = np.array([p["Gamma"] for p in spec.points])
    assert gain.min() >= 1.0 and gain.max() <= 3.0 and abs(np.mean(gain < 1.5) - 0.25) < 0.04
    # log-uniform: P(K < 1) = log(1 / 0.5) / log(4 / 0.5) = 1/3
    assert K.min() >= 0.5 and K.max() <= 4.0 and abs(np.mean(K < 1.0) - 1.0 / 3.0) < 0.04
    assert set(gamma) == {1.0, 2.0, 5.0} and abs(np.mean(gamma == 5.0) - 1.0 / 3.0) < 0.04


def test_a_base_with_a_delay_trace_is_refused_by_name(study_dir):
    # the trace resolves beside the base file, but workers read no files: refuse, naming the link
    (study_dir.folder / "delays.csv").write_text("0.4\n0.5\n0.6\n")
    (study_dir.folder / "traced.yaml").write_text(
        "agents: 2\nedges:\n  - {to: 1, from: 2, w: 1.0, delay: 0.5}\n"
        "  - {to: 2, from: 1, w: 1.0, delay: {kind: trace, file: delays.csv}}\n")
    path = study_dir("traced-study.yaml", "base: traced.yaml\naxes: {gain: [1.0]}\n")
    with pytest.raises(StudyError, match=r"traced.yaml: edges\[1\].delay: a delay trace file cannot be used"):
        read_study(path)


@pytest.mark.parametrize("extra, key", [("axes: {delay_scale: [1.0, 2.0]}", "axes.delay_scale"),
                                        ("randomize: {delay: [0.1, 0.6]}", "randomize.delay")])
def test_changing_the_delays_of_a_real_link_base_is_refused_by_name(study_dir, capsys, extra, key):
    # a delay process has delays of its own (its bounds, the assumed delay of eq. 6): scaling the
    # network's nominal delays alone cannot make a consistent scenario, so every task would fail
    (study_dir.folder / "lossy.yaml").write_text(
        "agents: 2\nedges:\n  - {to: 1, from: 2, w: 1.0, delay: 0.5}\n"
        "  - {to: 2, from: 1, w: 1.0, delay: {kind: uniform, min: 0.2, max: 0.6}, loss: 0.1}\n")
    path = study_dir("lossy-study.yaml", f"base: lossy.yaml\n{extra}\ncompute: [check]\n")
    err = _refused(study_dir, capsys, path)
    assert f"{key}: the base's edges[1] (uniform 0.2..0.6 s, loss 0.1" in err
    # the weights are not the links' business: a gain axis runs
    spec = read_study(study_dir("gain-study.yaml", "base: lossy.yaml\naxes: {gain: [0.5, 2.0]}\ncompute: [check]\n"))
    assert spec.num_tasks == 2


def test_a_base_that_selects_a_baseline_protocol_is_refused_by_name(study_dir, capsys):
    # `delaycons simulate` runs the file's second-order law; a study runs the paper's scheme only,
    # so its rows would silently describe another closed loop than the file's
    (study_dir.folder / "baseline.yaml").write_text(
        (study_dir.folder / "network.yaml").read_text() + "protocol: {kind: second-order, beta: 1.0}\n")
    path = study_dir("baseline-study.yaml", "base: baseline.yaml\ncompute: [check, simulate]\n")
    err = _refused(study_dir, capsys, path)
    assert "baseline.yaml: protocol: the file selects 'second-order'" in err
    (study_dir.folder / "paper.yaml").write_text(
        (study_dir.folder / "network.yaml").read_text() + "protocol: {kind: paper}\n")
    assert read_study(study_dir("paper-study.yaml", "base: paper.yaml\ncompute: [check]\n")).num_tasks == 1


@pytest.mark.parametrize("base, axis, message", [
    ("network.yaml", "K", "models: double_integrator, whose controllers use Remark 3's k"),
    ("network.yaml", "Gamma", "models: double_integrator"),
    ("arms.yaml", "k", "models: planar2, whose controllers use the arms' K and Gamma"),
])
def test_a_gain_axis_that_drives_no_agent_is_refused(study_dir, capsys, base, axis, message):
    # double integrators run Remark 3's law (gain k only), arms Slotine-Li (K, Gamma): an axis of
    # the other gains changes no task, and its rows would differ only in that column
    (study_dir.folder / "arms.yaml").write_text(
        (study_dir.folder / "network.yaml").read_text()
        + "model: {kind: planar2, links: {m1: 1.5, m2: 0.8, l1: 0.6, lc1: 0.3, lc2: 0.3, I1: 0.3, I2: 0.25}}\n")
    path = study_dir("gains.yaml", f"base: {base}\naxes: {{{axis}: [1.0, 2.0]}}\ncompute: [check]\n")
    err = _refused(study_dir, capsys, path)
    assert f"axes.{axis}: no agent of the study is driven by it ({message}" in err
    other = {"K": "k", "Gamma": "k", "k": "K"}[axis]
    ok = study_dir("gains-ok.yaml", f"base: {base}\naxes: {{{other}: [1.0, 2.0]}}\ncompute: [check]\n")
    assert read_study(ok).num_tasks == 2
