"""Real links at the interface: the scenario keys (delay processes, loss, receivers, assumed
delays, seed), their one-line errors, the mismatch prediction in check/analyze, what simulate
reports about the links, the built-in example and the report's section "Real links"."""
import io
import json
import re

import numpy as np
import pytest

from delaycons.analysis.mismatch import mismatch_prediction
from delaycons.reports import real_links
from delaycons.reports.cli import main
from delaycons.reports.load import BUILTIN_SCENARIOS, builtin_path, load_scenario
from delaycons.reports.report import run_report
from delaycons.simulation import simulate
from delaycons.simulation.channels import SinusoidDelay, TraceDelay, UniformDelay

# Four double integrators on a strongly connected digraph with W != B (the report test's graph).
BASE = """\
name: {name}
agents: 4
dof: 2
{top}
edges:
  - {{to: 1, from: 4, w: 1.0, b: 1.5, delay: {d0}}}
  - {{to: 2, from: 1, w: 2.0, b: 1.0, delay: {d1}}}
  - {{to: 3, from: 2, w: 1.5, b: 2.0, delay: {d2}}}
  - {{to: 4, from: 3, w: 0.7, b: 1.2, delay: {d3}}}
  - {{to: 3, from: 1, w: 0.5, b: 0.8, delay: {d4}}}
initial:
  q: [[0.8, -0.4], [-0.6, 0.9], [0.3, 0.5], [-1.0, -0.7]]
  qdot: [[1.0, -0.3], [0.4, -0.6], [-0.5, 0.8], [0.3, 0.4]]
model: {{kind: double_integrator}}
controller: {{k: 1.0}}
simulation: {{duration: {duration}, sample_period: 0.01, mode: sampled}}
"""
CONSTANT = dict(d0="0.3", d1="0.2", d2="0.4", d3="0.5", d4="0.25")


def _write(tmp_path, *, name="links", top="", duration=30.0, **delays):
    spec = {**CONSTANT, **delays}
    path = tmp_path / f"{name}.yaml"
    path.write_text(BASE.format(name=name, top=top, duration=duration, **spec), encoding="utf-8")
    return path


# ---------------------------------------------------------------------- the file format
def test_every_link_key_is_read_and_follows_the_networks_link_order(tmp_path):
    (tmp_path / "traces").mkdir()
    (tmp_path / "traces" / "d.csv").write_text("# measured\ndelay\n0.2\n0.35\n0.3\n", encoding="utf-8")
    path = _write(tmp_path, top="seed: 42\nreceiver: {policy: buffer, delay: 0.8}",
                  d0="{kind: uniform, min: 0.1, max: 0.6}, loss: 0.1",
                  d1="{kind: sinusoid, mean: 0.4, amplitude: 0.2, period: 5.0}, receiver: {policy: latest}",
                  d2="{kind: trace, file: traces/d.csv}, assumed_delay: 0.7",
                  d3="0.5, assumed_delay: 0.55")
    sc = load_scenario(path)
    ch = sc.channels
    assert ch.seed == 42
    by_entry = {c.where: c for c in ch.edges}
    # the network sorts its links by (receiver, sender): edges[0] (1 <- 4) first, edges[4] (3 <- 1) third
    assert [c.where for c in ch.edges] == ["edges[0]", "edges[1]", "edges[4]", "edges[2]", "edges[3]"]
    assert isinstance(by_entry["edges[0]"].process, UniformDelay) and by_entry["edges[0]"].loss == 0.1
    assert by_entry["edges[0]"].receiver.delay == 0.8 and by_entry["edges[0]"].assumed_delay == 0.8
    sin = by_entry["edges[1]"]
    assert isinstance(sin.process, SinusoidDelay) and sin.receiver.policy == "latest"
    assert sin.assumed_delay == sin.nominal_delay == 0.4                 # unbuffered: the process mean
    trace = by_entry["edges[2]"].process
    assert isinstance(trace, TraceDelay) and trace.values.tolist() == [0.2, 0.35, 0.3] and trace.source == "d.csv"
    assert by_entry["edges[2]"].assumed_delay == 0.7 and by_entry["edges[2]"].nominal_delay == 0.8
    assert by_entry["edges[3]"].nominal_delay == 0.8                    # buffered constant delay
    # the analysis sees the nominal delays, in the network's order
    np.testing.assert_array_equal(sc.network.delay, ch.nominal_delay)


def test_files_without_link_keys_keep_their_meaning(tmp_path):
    assert load_scenario(builtin_path("paper-leaderless")).channels is None
    assert load_scenario(_write(tmp_path, top="seed: 3")).channels is None        # nothing random to seed
    with_matrix = load_scenario(_write(tmp_path, name="m", top="receiver: {policy: buffer, delay: 0.6}"))
    assert all(c.receiver.delay == 0.6 for c in with_matrix.channels.edges)


def test_matrix_form_with_a_buffer_receiver_carries_the_virtual_delays(tmp_path, capsys):
    # Remark 1: a buffer of virtual delay D makes every link a constant delay D, in the matrix
    # form (W, B, T) as in the edges form; the loader refused the matrix form with an error
    # about the channels' nominal delays that named no entry of the file
    matrices = tmp_path / "matrices.yaml"
    matrices.write_text("""\
agents: 3
W: [[0, 1.0, 0], [0, 0, 2.0], [1.5, 0, 0]]
B: [[0, 0.5, 0], [0, 0, 1.0], [2.0, 0, 0]]
T: [[0, 0.3, 0], [0, 0, 0.2], [0.4, 0, 0]]
receiver: {policy: buffer, delay: 0.5}
initial: {q: [[0.0], [1.0], [2.0]], qdot: [[1.0], [0.0], [-1.0]]}
simulation: {duration: 2.0, sample_period: 0.01}
""", encoding="utf-8")
    edges = tmp_path / "edges.yaml"
    edges.write_text("""\
agents: 3
edges:
  - {to: 1, from: 2, w: 1.0, b: 0.5, delay: 0.3}
  - {to: 2, from: 3, w: 2.0, b: 1.0, delay: 0.2}
  - {to: 3, from: 1, w: 1.5, b: 2.0, delay: 0.4}
receiver: {policy: buffer, delay: 0.5}
initial: {q: [[0.0], [1.0], [2.0]], qdot: [[1.0], [0.0], [-1.0]]}
simulation: {duration: 2.0, sample_period: 0.01}
""", encoding="utf-8")
    from_matrices, from_edges = load_scenario(matrices), load_scenario(edges)
    np.testing.assert_array_equal(from_matrices.network.delay, [0.5, 0.5, 0.5])
    assert from_matrices.network == from_edges.network
    assert [c.where for c in from_matrices.channels.edges] == ["T[1][2]", "T[2][3]", "T[3][1]"]
    assert [c.process.value for c in from_matrices.channels.edges] == [0.3, 0.2, 0.4]
    assert main(["simulate", str(matrices), "--json", "--quiet"]) == 0
    run = json.loads(capsys.readouterr().out)
    assert [link["virtual_delay"] for link in run["links"]] == [0.5, 0.5, 0.5]


BAD = [
    (dict(d0="{kind: uniform, min: 0.6, max: 0.1}"), r"edges\[0\].delay: min = 0.6 exceeds max = 0.1"),
    (dict(d0="{kind: uniform, min: 0.1}"), r"edges\[0\].delay: missing key 'max'"),
    (dict(d0="0.3, loss: 1.0"), r"edges\[0\].loss must be in \[0, 1\)"),
    (dict(d0="0.3, loss: -0.1"), r"edges\[0\].loss must be >= 0"),
    (dict(d0="{kind: trace, file: missing.csv}"), r"edges\[0\].delay.file: the trace file .*missing.csv does not exist"),
    (dict(d0="{kind: trace, file: bad.csv}"), r"bad.csv line 3: 'abc' is not a delay in seconds"),
    (dict(d0="{kind: trace, file: negative.csv}"), r"negative.csv line 2: a delay must be a finite number >= 0"),
    (dict(d0="{kind: trace, file: empty.csv}"), r"the trace file empty.csv holds no delays"),
    (dict(d0="{kind: trace, file: wide.csv}"), r"wide.csv line 1: expected one delay \(s\) per line, got 2 columns"),
    (dict(d0="0.3, receiver: {policy: buffer, delay: 0}"), r"edges\[0\].receiver.delay must be > 0"),
    (dict(d0="0.3, receiver: {policy: buffer, delay: -1}"), r"edges\[0\].receiver.delay must be > 0"),
    (dict(d0="0.3, receiver: {policy: buffer}"), r"edges\[0\].receiver: missing key 'delay'"),
    (dict(d0="0.3, receiver: {policy: newest}"), r"edges\[0\].receiver.policy must be latest or buffer"),
    (dict(d0="0.3, receiver: {policy: latest, delay: 0.5}"), r"receiver.delay does not apply to the latest policy"),
    (dict(d0="{kind: sinusoid, mean: 0.2, amplitude: 0.3, period: 1.0}"), r"amplitude = 0.3 exceeds mean = 0.2"),
    (dict(d0="{kind: gamma, shape: 2}"), r"edges\[0\].delay.kind must be one of uniform, sinusoid, trace"),
    # a kind that is a list or a mapping (unhashable) was an internal TypeError with status 1
    (dict(d0="{kind: [uniform], min: 0.1, max: 0.2}"), r"edges\[0\].delay.kind must be one of .*, got \['uniform'\]"),
    (dict(d0="{kind: {a: 1}}"), r"edges\[0\].delay.kind must be one of .*, got \{'a': 1\}"),
    # a trace whose delays are all 0 named only the file, not the link
    (dict(d0="{kind: trace, file: zeros.csv}"), r"edges\[0\].delay.file: zeros.csv: every delay is 0"),
    (dict(d0="{kind: uniform, min: 0.1, max: 0.2, mean: 0.15}"), r"edges\[0\].delay: unknown key 'mean'"),
    (dict(d0="0.3, assumed_delay: 0"), r"edges\[0\].assumed_delay must be > 0"),
    (dict(top="seed: -1"), r"seed must be a whole number in \[0, 2\^63\)"),
    (dict(top="receiver: {policy: buffer, delay: 0.0}"), r"^delaycons: error: .*receiver.delay must be > 0"),
]


@pytest.mark.parametrize("spec, message", BAD, ids=[m.split(":")[0][:40] for _, m in BAD])
def test_bad_link_specifications_are_one_line_errors_with_status_2(tmp_path, capsys, spec, message):
    (tmp_path / "bad.csv").write_text("0.2\n0.3\nabc\n", encoding="utf-8")
    (tmp_path / "negative.csv").write_text("0.2\n-0.3\n", encoding="utf-8")
    (tmp_path / "empty.csv").write_text("# nothing\n\n", encoding="utf-8")
    (tmp_path / "wide.csv").write_text("0.0,0.2\n", encoding="utf-8")
    (tmp_path / "zeros.csv").write_text("delay\n0\n0\n", encoding="utf-8")
    path = _write(tmp_path, **spec)
    for command in ("check", "simulate"):
        assert main([command, str(path), "--quiet"] if command == "simulate" else [command, str(path)]) == 2
        err = capsys.readouterr().err
        lines = err.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in err, err
        assert re.search(message, lines[0]), lines[0]


# ---------------------------------------------------------------------- check, analyze, simulate
def test_check_gives_the_mismatch_closed_form_whenever_a_file_assumes_delays(tmp_path, capsys):
    plain = _write(tmp_path, name="plain")
    assert main(["check", str(plain), "--json"]) == 0
    assert "mismatch" not in json.loads(capsys.readouterr().out)
    path = _write(tmp_path, d0="0.3, assumed_delay: 0.4", d2="0.4, assumed_delay: 0.3")
    assert main(["check", str(path), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)["mismatch"]
    sc = load_scenario(path)
    pred = mismatch_prediction(sc.network, sc.channels.assumed_delay, sc.qdot0)
    np.testing.assert_allclose(data["consensus_velocity"], pred.consensus_velocity, rtol=1e-15)
    np.testing.assert_allclose(data["offsets"], pred.offsets, rtol=1e-15)
    assert data["position_disagreement"] == pytest.approx(pred.position_disagreement, rel=1e-15)
    assert pred.position_disagreement > 0.01
    assert data["position_consensus"] is False and len(data["links"]) == 5
    assert {"entry": "edges[0]", "to": 1, "from": 4, "delay": 0.3, "assumed_delay": 0.4} in data["links"]
    assert main(["check", str(path)]) == 0
    text = capsys.readouterr().out
    assert "mismatch (assumed delays in eq. 6): consensus velocity c = " in text and "consensus lost" in text
    assert main(["analyze", str(path), "--json", "--roots", "2"]) in (0, 1)
    assert json.loads(capsys.readouterr().out)["mismatch"]["consensus_velocity"] == data["consensus_velocity"]


def _mismatch_closed_form(to, frm, w, b, qdot0, true, assumed):
    """(v̄, c) of a leaderless network with links to <- frm (0-based), delays ``true`` and eq. (6)
    compensating with ``assumed``: v̄ = gamma_b^T q̇(0) / (1 + sum gamma_b,i b_ij T_ij) (eq. 5)
    and c = v̄ (1 + sum gamma_w,i w_ij T̂_ij) / (1 + sum gamma_w,i w_ij T_ij), gamma the left
    null vector of each Laplacian with entries summing to 1 (scipy's null_space)."""
    from scipy.linalg import null_space
    n = int(max(to.max(), frm.max())) + 1

    def gamma(weights):
        lap = np.zeros((n, n))
        np.add.at(lap, (to, frm), -weights)
        lap += np.diag(-lap.sum(axis=1))
        g = null_space(lap.T)[:, 0]
        return g / g.sum()

    g_b, g_w = gamma(b), gamma(w)
    vbar = (g_b @ qdot0) / (1.0 + np.sum(g_b[to] * b * true))
    c = vbar * (1.0 + np.sum(g_w[to] * w * assumed)) / (1.0 + np.sum(g_w[to] * w * true))
    return vbar, c


def test_simulate_measures_a_mismatched_run_against_the_consensus_velocity_it_reaches(tmp_path, capsys):
    # eq. (6) compensating with assumed delays T̂ != T: the observer still reaches eq. (5)'s v̄,
    # but at a steady state q̇_i = c, s_i = 0 gives (1 + sum_j w_ij T_ij) c + (L_w q)_i =
    # (1 + sum_j w_ij T̂_ij) v̄, and gamma_w^T L_w = 0 leaves
    # c = v̄ (1 + sum gamma_w,i w_ij T̂_ij) / (1 + sum gamma_w,i w_ij T_ij); simulate measured the
    # velocities and fitted their decay against v̄, which they never reach
    path = _write(tmp_path, duration=60.0, d0="0.3, assumed_delay: 0.45", d3="0.5, assumed_delay: 0.6")
    to, frm = np.array([1, 2, 3, 4, 3]) - 1, np.array([4, 1, 2, 3, 1]) - 1      # BASE's links, in file order
    w, b = np.array([1.0, 2.0, 1.5, 0.7, 0.5]), np.array([1.5, 1.0, 2.0, 1.2, 0.8])
    true, assumed = np.array([0.3, 0.2, 0.4, 0.5, 0.25]), np.array([0.45, 0.2, 0.4, 0.6, 0.25])
    qdot0 = np.array([[1.0, -0.3], [0.4, -0.6], [-0.5, 0.8], [0.3, 0.4]])
    vbar, c = _mismatch_closed_form(to, frm, w, b, qdot0, true, assumed)
    assert np.abs(c - vbar).max() > 1e-3                     # the two targets are apart

    assert main(["simulate", str(path), "--json", "--quiet"]) == 0
    run = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(run["vbar_predicted"], vbar, rtol=1e-12)
    np.testing.assert_allclose(run["velocity_predicted"], c, rtol=1e-12)
    assert "mismatch" in run["velocity_reference"]
    final = np.array(run["final_velocity"])
    assert run["velocity_error"] == pytest.approx(np.abs(final - c).max(), rel=1e-12)
    # 60 s at the slowest rate decides the error well below the gap between v̄ and c
    assert run["velocity_error"] < 1e-3 * np.abs(c - vbar).max()
    assert run["decay_rate_simulated"] == pytest.approx(run["decay_rate_predicted"], rel=0.2)
    assert main(["simulate", str(path), "--quiet"]) == 0
    text = capsys.readouterr().out
    line = next(x for x in text.splitlines() if x.startswith("predicted consensus velocity"))
    assert f"{c[0]:.4g}" in line and "v̄" in line


def test_simulate_reports_the_links_and_warns_of_a_short_buffer(tmp_path, capsys):
    path = _write(tmp_path, duration=5.0, top="seed: 4",
                  d0="{kind: uniform, min: 0.1, max: 0.6}, loss: 0.2, receiver: {policy: buffer, delay: 0.5}",
                  d1="{kind: sinusoid, mean: 0.3, amplitude: 0.1, period: 2.0}")
    assert main(["simulate", str(path), "--json", "--quiet"]) == 0
    captured = capsys.readouterr()
    data = json.loads(captured.out)
    assert captured.err.count("delaycons: warning: edges[0]: the buffer delay 0.5 s is shorter") == 1
    assert "about 20% of the samples arrive late" in captured.err
    assert data["link_warnings"] and data["link_warnings"][0].startswith("edges[0]")
    first = {row["entry"]: row for row in data["links"]}["edges[0]"]
    assert first["policy"] == "buffer" and first["sent"] == 501 and first["lost"] > 0 and first["late"] > 0
    assert 0.1 <= first["delay_min"] <= first["delay_mean"] <= first["delay_max"] <= 0.6
    ideal = {row["entry"]: row for row in data["links"]}["edges[2]"]
    assert ideal["policy"] == "ideal" and ideal["lost"] == 0 and ideal["delay_mean"] == 0.4
    bias = data["link_bias"]
    assert bias["prediction_source"] == "v̄ of eq. (5) with the nominal delays" and bias["seed"] == 4
    np.testing.assert_allclose(np.asarray(bias["velocity_bias"]),
                               np.asarray(bias["tail_velocity"]) - np.asarray(bias["prediction"]), rtol=1e-12)
    # the same file and seed: the same run, bit for bit
    assert main(["simulate", str(path), "--json", "--quiet"]) == 0
    assert json.loads(capsys.readouterr().out)["final_velocity"] == data["final_velocity"]


def test_continuous_mode_refuses_a_time_varying_link_with_status_2(tmp_path, capsys):
    path = _write(tmp_path, d1="{kind: uniform, min: 0.1, max: 0.3}")
    assert main(["simulate", str(path), "--mode", "continuous", "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "edges[1] (uniform 0.1..0.3 s, latest sample) does not deliver a constant delay" in err[0]


def test_the_built_in_example_has_time_varying_delays_and_losses():
    assert "real-links" in BUILTIN_SCENARIOS
    sc = load_scenario(builtin_path("real-links"))
    kinds = {c.process.kind for c in sc.channels.edges}
    assert {"uniform", "sinusoid"} <= kinds and any(c.loss > 0 for c in sc.channels.edges)
    assert sc.channels.seed == 14 and not sc.channels.warnings(sc.simulation.sample_period)
    assert main(["check", str(builtin_path("real-links"))]) == 0


# ---------------------------------------------------------------------- the report's section
def test_study_of_a_mismatch_meets_the_closed_form(tmp_path):
    sc = load_scenario(_write(tmp_path, duration=40.0, d0="0.3, assumed_delay: 0.45", d3="0.5, assumed_delay: 0.35"))
    s = real_links.study(sc, simulate(sc))
    assert [r.label for r in s.runs] == ["as given"]            # constant links: no packet variants
    assert s.mismatch is not None and s.offsets_measured is not None
    assert s.conclusion.startswith("Compensating with the assumed delays moves")
    # the scenario's own run is judged against the closed form with the paper's claims
    from delaycons.reports.verify import verify
    v = verify(sc)
    judged = {c.claim: c for c in v.checks if c.path == "simulation" and "mismatch" in c.claim}
    assert set(judged) == {"q̇_i -> c (mismatch closed form)", "q_i - q_j -> delta_i - delta_j (mismatch)"}
    assert all(c.passed for c in judged.values()), [c.detail for c in judged.values()]
    figs = real_links.draw_figures(s)
    assert set(figs) == {"real_links-velocities", "real_links-disagreement", "real_links-offsets"}
    import matplotlib.pyplot as plt
    for fig in figs.values():
        plt.close(fig)


def test_report_has_a_real_links_section_with_buffered_and_unbuffered_runs(tmp_path):
    path = _write(tmp_path, duration=30.0, top="seed: 2\nreceiver: {policy: buffer, delay: 0.6}",
                  d0="{kind: uniform, min: 0.1, max: 0.6}", d1="{kind: uniform, min: 0.05, max: 0.45}",
                  d2="{kind: sinusoid, mean: 0.35, amplitude: 0.15, period: 3.0}")
    out = tmp_path / "report"
    status = run_report([path], out, progress=False, generated="test", stdout=io.StringIO())
    md = (out / "report.md").read_text(encoding="utf-8")
    section = md[md.index("### Real links"):md.index("### Notes")]
    for label in ("as given", "unbuffered (latest sample)", "constant delays T̄, nothing lost (reference)"):
        assert f"| {label} |" in section
    assert "buffered links reach eq. (5)'s v̄ with the virtual delays" in section
    for name in ("velocities", "disagreement", "delays"):
        assert (out / "figures" / f"links-real_links-{name}.png").stat().st_size > 0
    checks = json.loads((out / "checks.json").read_text(encoding="utf-8"))["scenarios"][0]
    assert [c["statement"] for c in checks["checks"]].count("Remark 1") == 3
    given = checks["real_links"]["runs"][0]
    assert given["label"] == "as given"
    # buffers covering every delay: every sample is used exactly 0.6 s old, so the heuristic at the
    # mean ages is eq. (5) at the virtual delays, the run's own prediction
    np.testing.assert_allclose(given["heuristic_at_mean_ages"]["observer_velocity"], given["prediction"], rtol=1e-12)
    assert "v̄ at the mean ages" in section
    # the file's buffers (0.6 s) cover every delay, so the paper's checks hold too
    assert status == 0, [c for c in checks["checks"] if c["verdict"] != "PASS"]


LEADER_BUFFERED = """\
name: buffered-off-grid
agents: 2
seed: 5
leader:
  velocity: [0.8]
  edges:
    - {to: 1, w: 1.2, delay: {kind: uniform, min: 0.05, max: 0.1}, receiver: {policy: buffer, delay: 0.1023}}
edges:
  - {to: 2, from: 1, w: 0.9, delay: {kind: sinusoid, mean: 0.2, amplitude: 0.1, period: 2.0}, receiver: {policy: buffer, delay: 0.3071}}
  - {to: 1, from: 2, w: 0.5, delay: {kind: uniform, min: 0.1, max: 0.25}, receiver: {policy: buffer, delay: 0.2538}}
initial: {q: [[0.3], [-0.4]], qdot: [[0.1], [0.5]]}
model: {kind: double_integrator}
simulation: {duration: 60.0, sample_period: 0.005, mode: sampled}
"""


def test_buffers_off_the_sample_grid_are_judged_by_the_delay_they_deliver(tmp_path):
    """A lossless buffer covering every delay plays each sample ceil(D / h) h after it was sent
    (the warning says so) while eq. (23) compensates with D: in a sampled run it is a constant
    delay mismatch, so q_i - q_L settles at the offsets of (L_w + diag w_i0) delta = q̇_L
    (sum_j w_ij (D_ij - ceil(D_ij / h) h) + w_i0 (D_i0 - ceil(D_i0 / h) h)) (the steady state of
    eq. (23), solved here by numpy), not at 0. The claims were judged against 0 and FAILed
    (Corollary 2) on a run that does what the scheme predicts."""
    from delaycons.reports.verify import verify
    path = tmp_path / "off_grid.yaml"
    path.write_text(LEADER_BUFFERED, encoding="utf-8")
    sc = load_scenario(path)
    h, qL = 0.005, 0.8
    ceil = lambda d: np.ceil(d / h - 1e-9) * h                        # noqa: E731
    lap = np.array([[0.5, -0.5], [-0.9, 0.9]])
    mism = np.array([0.5 * (0.2538 - ceil(0.2538)) + 1.2 * (0.1023 - ceil(0.1023)), 0.9 * (0.3071 - ceil(0.3071))])
    delta = np.linalg.solve(lap + np.diag([1.2, 0.0]), mism * qL)
    run = simulate(sc)
    # the run itself settles at those offsets (and they are far from 0 at the report's level)
    np.testing.assert_allclose(run.q[-1, :, 0] - run.leader_q[-1, 0], delta, atol=1e-6)
    assert np.abs(delta).max() > 1e-3
    v = verify(sc, robustness_section=False)
    own = [c for c in v.checks if c.path == "simulation" and c.statement in ("Corollary 1", "Corollary 2")]
    assert own and not [c for c in own if c.verdict.name == "FAIL"], [(c.claim, c.detail) for c in own]
    position = [c for c in own if c.claim.startswith("q_i - q_L")]
    assert [c.claim for c in position] == ["q_i - q_L -> delta_i (mismatch)"]


LEADERLESS_BUFFERED = """\
name: buffered-off-grid-leaderless
agents: 3
seed: 5
edges:
  - {to: 2, from: 1, w: 0.9, b: 0.7, delay: {kind: uniform, min: 0.1, max: 0.3}, receiver: {policy: buffer, delay: 0.3071}}
  - {to: 3, from: 2, w: 0.5, b: 1.1, delay: {kind: uniform, min: 0.1, max: 0.25}, receiver: {policy: buffer, delay: 0.2538}}
  - {to: 1, from: 3, w: 1.3, b: 0.6, delay: {kind: uniform, min: 0.05, max: 0.1}, receiver: {policy: buffer, delay: 0.1023}}
initial: {q: [[0.3], [-0.4], [0.1]], qdot: [[0.1], [0.5], [-0.2]]}
model: {kind: double_integrator}
simulation: {duration: 60.0, sample_period: 0.005, mode: sampled}
"""


def test_simulate_predicts_what_buffers_off_the_sample_grid_deliver(tmp_path, capsys):
    """Leaderless, every buffer covering its link's delays but off the 5 ms grid: the run plays
    each sample ceil(D / h) h after sending and eq. (6) compensates with D. The observer then
    reaches eq. (5)'s v̄ at the delivered delays, and the velocities the mismatch closed form's
    c = v̄ (1 + sum gamma_w,i w_ij D_ij) / (1 + sum gamma_w,i w_ij ceil(D_ij / h) h). `simulate`
    predicted v̄ at the virtual delays D, 4e-4 from where every run ends."""
    path = tmp_path / "off_grid.yaml"
    path.write_text(LEADERLESS_BUFFERED, encoding="utf-8")
    h = 0.005
    to, frm = np.array([1, 2, 0]), np.array([0, 1, 2])
    w, b = np.array([0.9, 0.5, 1.3]), np.array([0.7, 1.1, 0.6])
    virtual = np.array([0.3071, 0.2538, 0.1023])
    played = np.ceil(virtual / h - 1e-9) * h
    qdot0 = np.array([0.1, 0.5, -0.2])
    vbar, c = _mismatch_closed_form(to, frm, w, b, qdot0, played, virtual)
    at_virtual, _ = _mismatch_closed_form(to, frm, w, b, qdot0, virtual, virtual)
    assert abs(c - at_virtual) > 1e-4
    assert main(["simulate", str(path), "--json", "--quiet"]) == 0
    run = json.loads(capsys.readouterr().out)
    np.testing.assert_allclose(run["velocity_predicted"], [c], rtol=1e-12)
    np.testing.assert_allclose(run["vbar_predicted"], [vbar], rtol=1e-12)
    assert "mismatch" in run["velocity_reference"]
    # the run ends there, far closer than the gap to the virtual delays' v̄
    assert run["velocity_error"] < 1e-6 * abs(c - at_virtual)
    np.testing.assert_allclose(run["link_bias"]["observer_final"], [vbar], rtol=1e-9)
