"""`delaycons analyze`: JSON keys, agreement of the independent paths, exit codes."""
import json

import numpy as np
import pytest
from delaycons.analysis.generators import ring_roots

from delaycons.reports.cli import main

RING = """agents: 4
dof: 1
edges:
  - {to: 1, from: 4, w: 1.0, b: 2.0, delay: 0.5}
  - {to: 2, from: 1, w: 1.0, b: 2.0, delay: 0.5}
  - {to: 3, from: 2, w: 1.0, b: 2.0, delay: 0.5}
  - {to: 4, from: 3, w: 1.0, b: 2.0, delay: 0.5}
initial: {qdot: [[1.0], [2.0], [-1.0], [0.5]]}
"""


def test_analyze_ring_json(tmp_path, capsys):
    path = tmp_path / "ring.yaml"
    path.write_text(RING)
    code = main(["analyze", str(path), "--json", "--roots", "6"])
    data = json.loads(capsys.readouterr().out)
    assert code == 0 and data["all_pass"]
    for key in ("certificate", "zero_root", "roots_w", "roots_b", "spectral_abscissa_w", "spectral_abscissa_b",
                "rhp_count_w", "rhp_count_b", "sigma_S", "limit_error", "vbar_formula", "vbar_frequency"):
        assert key in data
    assert data["certificate"]["holds"] and data["certificate"]["margin"] > 0
    assert data["zero_root"]["simple"] and data["rhp_count_w"] == 0 and data["rhp_count_b"] == 0
    reference = ring_roots(4, 1.0, 0.5, branches=range(-3, 3))
    for re, im, residual in data["roots_w"]:
        assert np.min(np.abs(reference - complex(re, im))) < 1e-10
        assert residual < 1e-10
    reals = [r[0] for r in data["roots_w"]]
    assert reals == sorted(reals, reverse=True)
    ref_b = ring_roots(4, 2.0, 0.5, branches=range(-3, 3))
    assert data["spectral_abscissa_b"] == pytest.approx(np.sort(ref_b.real)[-2], abs=1e-10)
    # uniform ring: gamma = 1/4, sigma_S = 1/(1 + 0.5), v̄ = mean(qdot) / (1 + 2 * 0.5) (eq. 5)
    assert data["sigma_S"] == pytest.approx(1 / 1.5, rel=1e-14)
    np.testing.assert_allclose(data["vbar_formula"], [0.625 / 2.0], rtol=1e-14)
    np.testing.assert_allclose(data["vbar_frequency"], data["vbar_formula"], atol=1e-8)
    assert data["limit_error"]["extrapolated"] <= 1e-8 < data["limit_error"]["at_smallest_omega"]


def test_analyze_without_spanning_tree_fails(tmp_path, capsys):
    path = tmp_path / "split.yaml"
    path.write_text("agents: 4\nedges:\n  - {to: 1, from: 2, w: 1, delay: 0.3}\n  - {to: 2, from: 1, w: 1, delay: 0.3}\n"
                    "  - {to: 3, from: 4, w: 1, delay: 0.7}\n  - {to: 4, from: 3, w: 2, delay: 0.7}\n")
    code = main(["analyze", str(path), "--json", "--roots", "4"])
    data = json.loads(capsys.readouterr().out)
    assert code == 1 and not data["all_pass"]
    assert data["zero_root"]["simple"] is False


def test_analyze_text_lists_claims(tmp_path, capsys):
    path = tmp_path / "ring.yaml"
    path.write_text(RING)
    assert main(["analyze", str(path), "--roots", "4"]) == 0
    out = capsys.readouterr().out
    assert "PASS" in out and "FAIL" not in out and "every claim checks: yes" in out
    # the roots claim says how their completeness was shown, not only how they were found
    assert "complete right of Re p =" in out


def test_analyze_pade_only_on_request(tmp_path, capsys):
    # the Padé cross-check (python-control) is opt-in: without --pade the JSON has none
    path = tmp_path / "ring.yaml"
    path.write_text(RING)
    assert main(["analyze", str(path), "--json", "--roots", "4"]) == 0
    assert json.loads(capsys.readouterr().out)["pade"] is None
    assert main(["analyze", str(path), "--json", "--roots", "4", "--pade"]) == 0
    pade = json.loads(capsys.readouterr().out)["pade"]
    # ring of 4, w = 1, T = 0.5: the rational models' poles approach the Lambert-W roots
    assert pade["orders"][0] == 1 and min(pade["errors"]) < 1e-3 < pade["errors"][0]
    assert main(["analyze", str(path), "--roots", "4", "--pade"]) == 0
    assert "Padé cross-check (W, python-control)" in capsys.readouterr().out


def test_pade_on_a_network_without_links_is_skipped_with_a_note(tmp_path, capsys):
    # one agent and no links: M(p) = p, whose only root is the structural zero, so a Padé model
    # has nothing to be compared with; --pade (and the report, which always runs it) stopped
    # with "reference_roots must list at least one root" and exit status 2 on a valid file
    path = tmp_path / "single.yaml"
    path.write_text("agents: 1\nedges: []\ninitial: {q: [[0.5]], qdot: [[0.7]]}\n")
    assert main(["analyze", str(path), "--json", "--pade"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["pade"] is None and data["all_pass"]
    assert data["roots_w"] == [[0.0, 0.0, 0.0]]
    assert data["vbar_formula"] == [0.7]                  # eq. (5): gamma = [1], no delays
    assert any("Padé cross-check skipped" in note for note in data["notes"])


def test_analyze_does_not_import_the_simulator_or_python_control(tmp_path):
    # what keeps `delaycons analyze` fast: neither python-control (scipy.signal, pyplot) nor the
    # time-domain simulator (its integrators, delay lines, kernels) is loaded unless asked for
    import subprocess
    import sys
    path = tmp_path / "ring.yaml"
    path.write_text(RING)
    code = ("import sys; from delaycons.reports.cli import main; rc = main(['analyze', sys.argv[1], '--json']); "
            "print(sorted(m for m in ('control', 'matplotlib', 'delaycons.simulation.integrate', "
            "'delaycons.simulation.links', 'delaycons.simulation.steppers', 'delaycons.simulation.kernels') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, check=True).stdout
    assert out.strip().splitlines()[-1] == "[]"


def test_analyze_loads_sympy_only_for_the_exact_derivation(tmp_path):
    # sympy takes 0.4 s to import: analyze loads it only where the exact derivation runs (up to
    # SYMBOLIC_LIMIT agents), not for a larger network. On one thread the derivation runs in this
    # process (with more, in a forked child: tests/test_forked.py)
    import os
    import subprocess
    import sys
    from delaycons.analysis.summary import SYMBOLIC_LIMIT
    n = SYMBOLIC_LIMIT + 1
    edges = "\n".join(f"  - {{to: {i + 1}, from: {(i + 1) % n + 1}, w: 1.0, b: 1.0, delay: 0.2}}" for i in range(n))
    big, small = tmp_path / "big.yaml", tmp_path / "ring.yaml"
    big.write_text(f"agents: {n}\nedges:\n{edges}\n")
    small.write_text(RING)
    code = ("import sys; from delaycons.reports.cli import main; main(['analyze', sys.argv[1], '--json']); "
            "print('sympy' in sys.modules)")
    env = {**os.environ, "DELAYCONS_THREADS": "1"}
    for path, loaded in ((big, "False"), (small, "True")):
        out = subprocess.run([sys.executable, "-c", code, str(path)], capture_output=True, text=True, env=env).stdout
        assert out.strip().splitlines()[-1] == loaded


def test_analyze_json_gives_each_roots_multiplicity(tmp_path, capsys):
    # agents 2 and 3 hear only agent 1, with equal weights: det M(p) = p (p + 1)^2 (p + 2) in
    # topological order (M is block triangular), so -1 is one listed root of multiplicity 2
    path = tmp_path / "star.yaml"
    path.write_text("agents: 4\nedges:\n  - {to: 2, from: 1, w: 1.0, delay: 0.5}\n  - {to: 3, from: 1, w: 1.0, delay: 0.7}\n"
                    "  - {to: 4, from: 1, w: 2.0, delay: 0.3}\ninitial: {qdot: [[1.0], [0.0], [0.0], [0.0]]}\n")
    assert main(["analyze", str(path), "--json", "--roots", "3"]) == 0
    data = json.loads(capsys.readouterr().out)
    roots = [complex(re, im) for re, im, _ in data["roots_w"]]
    assert len(data["multiplicities_w"]) == len(roots) and len(data["multiplicities_b"]) == len(data["roots_b"])
    by_root = dict(zip(roots, data["multiplicities_w"]))
    assert by_root == {0j: 1, -1 + 0j: 2, -2 + 0j: 1}
