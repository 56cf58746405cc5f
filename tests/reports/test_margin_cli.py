"""`delaycons margin` and `delaycons chart`: exit codes, JSON keys, the scenario's `protocol:`
entry and its errors, and the chart folder written as a set."""
from __future__ import annotations

import json

import numpy as np
import pytest

from delaycons.reports.cli import main
from delaycons.reports.load import ScenarioError, builtin_path, load_protocol, parse_scenario

MARGIN_KEYS = {"protocol", "delay_independent", "delay_scale_margin", "margin_seconds", "crossing_frequency",
               "stable_at_zero", "stable_intervals", "method"}

PATH4 = """agents: 4
edges:
  - {to: 1, from: 2, w: 1.0, delay: %(T)s}
  - {to: 2, from: 1, w: 1.0, delay: %(T)s}
  - {to: 2, from: 3, w: 1.0, delay: %(T)s}
  - {to: 3, from: 2, w: 1.0, delay: %(T)s}
  - {to: 3, from: 4, w: 1.0, delay: %(T)s}
  - {to: 4, from: 3, w: 1.0, delay: %(T)s}
"""
#: path P4: lambda_max(L) = 2 + sqrt(2), so the first-order margin is pi / (2 (2 + sqrt 2)) s
FIRST_ORDER_MARGIN_S = np.pi / (2 * (2 + np.sqrt(2)))


def _file(tmp_path, text, name="net.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return str(path)


def _run_json(capsys, argv):
    code = main(argv)
    captured = capsys.readouterr()
    return code, json.loads(captured.out), captured.err


def test_margin_paper_protocol_is_delay_independent(capsys):
    code, data, _ = _run_json(capsys, ["margin", str(builtin_path("paper-leaderless")), "--json"])
    assert code == 0 and MARGIN_KEYS <= set(data)
    assert data["protocol"] == "paper" and data["delay_independent"] is True
    assert data["delay_scale_margin"] is None and data["margin_seconds"] is None
    assert data["stable_intervals"] == [[0.0, 10.0]] and data["stable_at_zero"] is True


def test_margin_beyond_the_memory_budget_is_one_line_with_the_size(tmp_path, capsys, monkeypatch):
    """The crossing search is dense in the closed loop's size: beyond DELAYCONS_MEMORY_LIMIT it
    is refused before allocating, as bad input with the GiB it needs (10^5 agents ended "out of
    memory; try a smaller network" with no size)."""
    ring = "agents: 40\nprotocol: first-order\nedges:\n" + "".join(
        f"  - {{to: {i}, from: {i % 40 + 1}, w: 1.0, delay: 0.5}}\n" for i in range(1, 41))
    monkeypatch.setenv("DELAYCONS_MEMORY_LIMIT", "512K")
    assert main(["margin", _file(tmp_path, ring)]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and err[0].startswith("delaycons: error: the crossing search's dense 40 x 40 "
                                               "eigenproblems need "), err
    assert "GiB allowed (set by DELAYCONS_MEMORY_LIMIT)" in err[0]


def test_chart_beyond_the_memory_budget_is_refused_before_its_grid(tmp_path, capsys, monkeypatch):
    # each grid line does the crossing search's dense work; a 3,000-agent chart spent minutes in
    # its first line's dense eigenproblems before the search itself would have been refused
    ring = "agents: 40\nprotocol: first-order\nedges:\n" + "".join(
        f"  - {{to: {i}, from: {i % 40 + 1}, w: 1.0, delay: 0.5}}\n" for i in range(1, 41))
    monkeypatch.setenv("DELAYCONS_MEMORY_LIMIT", "512K")
    path = _file(tmp_path, ring)
    assert main(["chart", path, "--x", "delay-scale:0:2:3", "--y", "gain:0.5:2:2", "--out", str(tmp_path / "c"),
                 "--workers", "1"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert len(err) == 1 and "the crossing search's dense 40 x 40 eigenproblems need" in err[0], err
    assert not (tmp_path / "c").exists()
    # with the default budget the same chart is drawn
    monkeypatch.delenv("DELAYCONS_MEMORY_LIMIT")
    assert main(["chart", path, "--x", "delay-scale:0:2:3", "--y", "gain:0.5:2:2", "--out", str(tmp_path / "c"),
                 "--workers", "1"]) == 0


def test_margin_exit_codes_follow_the_file_delays(tmp_path, capsys):
    short = _file(tmp_path, PATH4 % {"T": 0.3} + "protocol: first-order\n", "short.yaml")
    long = _file(tmp_path, PATH4 % {"T": 0.6} + "protocol: {kind: first-order}\n", "long.yaml")
    code, data, _ = _run_json(capsys, ["margin", short, "--json", "--no-verify"])
    assert code == 0 and data["protocol"] == "first-order"
    assert data["margin_seconds"] == pytest.approx(FIRST_ORDER_MARGIN_S, rel=1e-10)
    assert data["delay_scale_margin"] == pytest.approx(FIRST_ORDER_MARGIN_S / 0.3, rel=1e-10)
    code, data, _ = _run_json(capsys, ["margin", long, "--json", "--no-verify"])
    assert code == 1 and data["stable_intervals"][0][1] == pytest.approx(FIRST_ORDER_MARGIN_S / 0.6, rel=1e-10)
    assert data["crossing_frequency"] == pytest.approx(2 + np.sqrt(2), rel=1e-10)


def test_margin_protocol_and_beta_override(tmp_path, capsys):
    path = _file(tmp_path, PATH4 % {"T": 0.3})
    code, data, _ = _run_json(capsys, ["margin", path, "--protocol", "second-order", "--beta", "2", "--json",
                                       "--max-scale", "4", "--no-verify"])
    mu = np.array([2 - np.sqrt(2), 2.0, 2 + np.sqrt(2)])
    omega = np.sqrt((4 * mu**2 + np.sqrt(16 * mu**4 + 4 * mu**2)) / 2)
    want = np.min(np.arctan(2 * omega) / omega)               # Yu, Chen & Cao (2010), beta = 2
    assert data["protocol"] == "second-order" and data["margin_seconds"] == pytest.approx(want, rel=1e-10)
    assert code == (0 if want > 0.3 else 1)


def test_margin_text_output(tmp_path, capsys):
    path = _file(tmp_path, PATH4 % {"T": 0.3} + "protocol: first-order\n")
    assert main(["margin", path, "--no-verify"]) == 0
    out = capsys.readouterr().out
    assert "delay-scale margin s* =" in out and "consensus at the file's delays (s = 1): yes" in out


@pytest.mark.parametrize("entry,message", [
    ("protocol: {kind: third-order}", "protocol.kind must be one of paper, first-order, second-order"),
    ("protocol: {kind: first-order, beta: 1.0}", "protocol.beta does not apply to the first-order protocol"),
    ("protocol: {kind: second-order, beta: -2}", "protocol.beta must be > 0"),
    ("protocol: {kind: second-order, gamma: 1}", "protocol: unknown key 'gamma'"),
    ("protocol: [second-order]", "protocol must be a mapping"),
    ("protocol: {kind: [second-order]}", "protocol.kind must be one of"),
])
@pytest.mark.parametrize("command", ["margin", "check"])
def test_bad_protocol_entries_are_one_line_errors(tmp_path, capsys, entry, message, command):
    path = _file(tmp_path, PATH4 % {"T": 0.3} + entry + "\n")
    assert main([command, path]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Traceback" not in err


def test_beta_option_needs_the_second_order_protocol(tmp_path, capsys):
    path = _file(tmp_path, PATH4 % {"T": 0.3} + "protocol: first-order\n")
    assert main(["margin", path, "--beta", "1.0"]) == 2
    err = capsys.readouterr().err
    assert "--beta applies to the second-order protocol" in err and len(err.strip().splitlines()) == 1


def test_load_protocol_defaults_to_the_paper_with_the_controller_gain(tmp_path):
    path = _file(tmp_path, PATH4 % {"T": 0.3} + "controller: {k: 2.5}\n")
    _, proto = load_protocol(path)
    assert proto.kind == "paper" and proto.k == 2.5
    with pytest.raises(ScenarioError, match="protocol.kind"):
        parse_scenario({"agents": 2, "edges": [{"to": 1, "from": 2, "w": 1, "delay": 0.1}], "protocol": "x"})


# ------------------------------------------------------------------------------ chart
CHART_ARGS = ["--x", "delay-scale:0:1.2:5", "--y", "beta:0.5:2:3", "--checks", "1", "--workers", "1"]


def test_chart_writes_the_set(tmp_path, capsys):
    path = _file(tmp_path, PATH4 % {"T": 0.3} + "protocol: {kind: second-order, beta: 1.0}\n")
    out = tmp_path / "chart"
    code = main(["chart", path, *CHART_ARGS, "--out", str(out), "--json"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["protocol"] == "second-order"
    assert sorted(p.name for p in out.iterdir()) == ["chart.csv", "chart.json", "chart.png", "chart.svg",
                                                      "manifest.json"]
    assert json.loads((out / "manifest.json").read_text())["kind"] == "stability chart"
    from PIL import Image
    with Image.open(out / "chart.png") as img:
        assert min(img.info["dpi"]) >= 150
    assert (out / "chart.svg").read_text().lstrip().startswith("<?xml")
    rows = (out / "chart.csv").read_text().strip().splitlines()
    assert rows[0] == "delay-scale,beta,spectral_abscissa,unstable_roots,stable" and len(rows) == 1 + 5 * 3
    chart = json.loads((out / "chart.json").read_text())
    assert chart["kind"] == "delaycons-chart" and np.asarray(chart["spectral_abscissa"]).shape == (3, 5)
    assert chart["operating_point"]["beta"] == 1.0 and chart["operating_margin"]["protocol"] == "second-order"
    # an earlier chart is replaced as a whole; an edited one is not
    assert main(["chart", path, *CHART_ARGS, "--out", str(out)]) == 0
    capsys.readouterr()
    (out / "chart.csv").write_text("edited")
    assert main(["chart", path, *CHART_ARGS, "--out", str(out)]) == 2
    assert "was changed after the earlier stability chart wrote it" in capsys.readouterr().err


def test_chart_refuses_a_folder_that_is_not_a_chart(tmp_path, capsys):
    path = _file(tmp_path, PATH4 % {"T": 0.3} + "protocol: {kind: second-order, beta: 1.0}\n")
    out = tmp_path / "mine"
    out.mkdir()
    (out / "notes.txt").write_text("keep me")
    assert main(["chart", path, *CHART_ARGS, "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "no manifest.json of an earlier stability chart" in err and len(err.strip().splitlines()) == 1
    assert [p.name for p in out.iterdir()] == ["notes.txt"]


def test_chart_refuses_k_and_wrong_axes(tmp_path, capsys):
    path = _file(tmp_path, PATH4 % {"T": 0.3})
    for axes, message in ((["--x", "delay-scale:0:1:3", "--y", "K:1:50:3"], "Slotine-Li"),
                          (["--x", "delay-scale:0:1:3", "--y", "beta:0.5:2:3"], "beta does not apply to the paper"),
                          (["--x", "delay-scale:0:1", "--y", "gain:0.5:2:3"], "NAME:LO:HI:COUNT")):
        assert main(["chart", path, *axes, "--out", str(tmp_path / "c")]) == 2
        err = capsys.readouterr().err
        assert message in err and "Traceback" not in err
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("x", ["k:0.1:1:100000", "delay-scale:0:2:99999999999999999999"])
def test_chart_refuses_an_axis_of_more_values_than_it_can_draw(tmp_path, capsys, x):
    # such a grid ran for hours (~0.1 s a point), or ended in numpy's "Maximum allowed size exceeded"
    path = _file(tmp_path, PATH4 % {"T": 0.3})
    name = x.partition(":")[0]
    assert main(["chart", path, "--x", x, "--y", "gain:0.5:2:3", "--out", str(tmp_path / "c"), "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.err.strip() == f"delaycons: error: {name} axis: count must be at most 1000, got {x.rpartition(':')[2]}"
    assert json.loads(captured.out)["error"]["kind"] == "error"
    assert not (tmp_path / "c").exists()


@pytest.mark.parametrize("y, message", [
    ("gain:1:1e300:3", "gain axis: gain 1e+300 takes w of link"),
    ("beta:1e-200:1:3", "beta axis: 1e-200 is out of the range"),
])
def test_chart_refuses_an_axis_beyond_a_scenarios_range(tmp_path, capsys, y, message):
    # a gain axis to 1e300 made weights of 1e300: "SVD did not converge" beside four overflow
    # warnings, exit 1. It is bad usage: one line, exit 2, nothing written
    path = _file(tmp_path, PATH4 % {"T": 0.3})
    assert main(["chart", path, "--protocol", "second-order", "--x", "delay-scale:0:2:3", "--y", y,
                 "--out", str(tmp_path / "c")]) == 2
    err = capsys.readouterr().err
    assert message in err and len(err.strip().splitlines()) == 1 and "Warning" not in err
    assert not (tmp_path / "c").exists()
