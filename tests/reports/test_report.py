"""The verification report: builds, parses, carries its images and typeset formulas, judges
honestly (PASS, FAIL, INCONCLUSIVE), leaves the output folder alone on bad input, and shows its
figures and formulas in a real browser."""
from __future__ import annotations

import base64
import io
import json
import shutil
import struct
import subprocess
from html.parser import HTMLParser

import numpy as np
import pytest

from delaycons.reports.load import ScenarioError
from delaycons.reports.report import OutputDirError, run_report
from delaycons.reports.verify import Expectations

# A 4-agent strongly connected digraph with distinct weights and delays (no repeated roots),
# double integrators: 30 s at 10 ms simulate in well under a second. The slowest linear mode
# (spectral abscissa ~ -0.73 1/s) leaves ~e^-22 of the initial error at t_end, far below the
# decision levels (1e-3 of the initial errors).
SMALL = """\
# A small test scenario.
# RECONSTRUCTED: nothing; written for the report test.
name: small
agents: 4
dof: 2
edges:
  - {to: 1, from: 4, w: 1.0, b: 1.5, delay: 0.3}
  - {to: 2, from: 1, w: 2.0, b: 1.0, delay: 0.2}
  - {to: 3, from: 2, w: 1.5, b: 2.0, delay: 0.4}
  - {to: 4, from: 3, w: 0.7, b: 1.2, delay: 0.5}
  - {to: 3, from: 1, w: 0.5, b: 0.8, delay: 0.25}
initial:
  q: [[0.8, -0.4], [-0.6, 0.9], [0.3, 0.5], [-1.0, -0.7]]
  qdot: [[1.0, -0.3], [0.4, -0.6], [-0.5, 0.8], [0.3, 0.4]]
model: {kind: double_integrator}
controller: {K: 5.0, Gamma: 2.0, ahat0: 0.0, k: 1.0}
simulation: {duration: 30.0, sample_period: 0.01, mode: sampled}
"""

GENERATED = "Generated for the test."
FIGURE_NAMES = ("network", "spectrum", "bode", "sweeps", "positions_first", "velocities_first", "all_coordinates",
                "observer", "torques", "disagreement", "convergence", "velocity_comparison", "remark3",
                "robustness-chart", "robustness-crosscheck")


class _Page(HTMLParser):
    def __init__(self):
        super().__init__()
        self.imgs, self.tables, self.cells, self.scripts_src = [], 0, [], []
        self._in_td = False

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag == "img":
            self.imgs.append(a)
        elif tag == "table":
            self.tables += 1
        elif tag == "td":
            self._in_td = True
            self.cells.append("")
        elif tag == "script" and "src" in a:
            self.scripts_src.append(a["src"])
        elif tag == "link":
            self.scripts_src.append(a.get("href", ""))

    def handle_endtag(self, tag):
        if tag == "td":
            self._in_td = False

    def handle_data(self, data):
        if self._in_td:
            self.cells[-1] += data


@pytest.fixture(scope="module")
def small_file(tmp_path_factory):
    path = tmp_path_factory.mktemp("scen") / "small.yaml"
    path.write_text(SMALL, encoding="utf-8")
    return path


@pytest.fixture(scope="module")
def built(small_file, tmp_path_factory):
    out = tmp_path_factory.mktemp("rep") / "report"
    text = io.StringIO()
    status = run_report([small_file], out, progress=False, generated=GENERATED, stdout=text)
    return out, status, text.getvalue()


def test_report_builds_and_every_check_passes(built):
    out, status, printed = built
    assert status == 0
    for name in ("report.md", "report.html", "checks.json"):
        assert (out / name).is_file()
    doc = json.loads((out / "checks.json").read_text())
    (sc,) = doc["scenarios"]
    groups = {c["statement"] for c in sc["checks"]}
    # every claim of the paper that applies without a leader is in the table
    assert {"Lemma 1", "Lemma 2", "Theorem 1", "Remark 3"} <= groups
    assert all(c["verdict"] == "PASS" for c in sc["checks"]) and doc["passed"] is True
    assert doc["counts"] == {"PASS": len(sc["checks"]), "FAIL": 0, "INCONCLUSIVE": 0}
    # eq. (5) with gamma_b against the simulated final velocities (the independent time path)
    np.testing.assert_allclose(np.asarray(sc["runs"][0]["final_velocity"]),
                               np.tile(sc["predictions"]["consensus_velocity"], (4, 1)), atol=1e-6)
    assert "PASS" in printed and "FAIL" not in printed and "INCONCLUSIVE" not in printed
    md = (out / "report.md").read_text()
    assert "gamma of L_w" in md                       # the eq. (5) ambiguity is stated
    assert "RECONSTRUCTED" in md                      # the file's header says so, so it is shown
    assert "$$\n\\det M_w(p)" in md                 # formulas are typeset ($$ LaTeX $$)
    for fig in FIGURE_NAMES:
        for ext in ("png", "svg"):
            assert (out / "figures" / f"small-{fig}.{ext}").stat().st_size > 1000
        assert f"figures/small-{fig}.png" in md
    assert (out / "figures" / "small-formulas.tex").read_text().count("\\[") >= 4
    # delay robustness: the three protocols' margins, the paper's scheme delay-independent, and the
    # second-order margin checked in time either side
    section = md[md.index("### Delay robustness"):md.index("### Notes")]
    for row in ("| paper | yes |", "| first-order | no |", "| second-order (beta = 1) | no |"):
        assert row in section, section[:2000]
    baselines = [c for c in sc["checks"] if c["statement"] == "Baselines"]
    assert len(baselines) == 2 and all(c["verdict"] == "PASS" for c in baselines)


def test_html_parses_and_carries_its_images(built):
    out, _, _ = built
    page = _Page()
    page.feed((out / "report.html").read_text(encoding="utf-8"))
    page.close()
    assert len(page.imgs) == len(FIGURE_NAMES)
    for img in page.imgs:
        src = img["src"]
        assert src.startswith("data:image/png;base64,")
        png = base64.b64decode(src.split(",", 1)[1])
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        width, height = struct.unpack(">II", png[16:24])
        assert width > 600 and height > 200
        # print quality: the pHYs chunk states at least 150 dots per inch
        at = png.index(b"pHYs")
        per_metre_x, per_metre_y = struct.unpack(">II", png[at + 4:at + 12])
        assert min(per_metre_x, per_metre_y) * 0.0254 >= 150
    assert page.scripts_src == []                     # nothing fetched from the network
    assert page.tables >= 3
    doc = json.loads((out / "checks.json").read_text())
    text = (out / "report.html").read_text()
    # the checks table appears once: one verdict cell per check
    assert text.count('<td class="PASS">PASS</td>') == len(doc["scenarios"][0]["checks"])
    assert text.count("<math ") >= 4 and "<mfrac>" in text
    assert "\\det M_w(p)" in text                    # the raw LaTeX, inside the collapsed block


def test_same_inputs_same_report(built, small_file, tmp_path):
    out, _, _ = built
    again = tmp_path / "again"
    assert run_report([small_file], again, progress=False, generated=GENERATED, stdout=io.StringIO()) == 0
    files = sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(again) for p in again.rglob("*") if p.is_file())
    for rel in files:
        assert (out / rel).read_bytes() == (again / rel).read_bytes(), rel


def test_injected_wrong_expectation_fails_with_status_1(small_file, tmp_path):
    out = tmp_path / "wrong"
    text = io.StringIO()
    wrong = Expectations(paper_vbar={"small": (9.0, 9.0)})
    assert run_report([small_file], out, progress=False, expectations=wrong, stdout=text) == 1
    doc = json.loads((out / "checks.json").read_text())
    failed = [c for c in doc["scenarios"][0]["checks"] if not c["passed"]]
    assert [c["statement"] for c in failed] == ["Paper", "Paper"]
    assert all(c["verdict"] == "FAIL" for c in failed)
    assert "FAIL" in text.getvalue()
    assert '<td class="FAIL">FAIL</td>' in (out / "report.html").read_text()


def test_bad_file_raises_before_anything_is_written(small_file, tmp_path):
    out = tmp_path / "keep"
    out.mkdir()
    (out / "old.txt").write_text("previous report")
    bad = tmp_path / "bad.yaml"
    bad.write_text(SMALL.replace("delay: 0.3", "delay: -0.3"))
    before = sorted(p.name for p in tmp_path.iterdir())
    # the good file first: loading all files precedes any computation or writing
    with pytest.raises(ScenarioError, match="delay"):
        run_report([small_file, bad], out, progress=False, stdout=io.StringIO())
    assert sorted(p.name for p in out.iterdir()) == ["old.txt"]
    assert (out / "old.txt").read_text() == "previous report"
    assert sorted(p.name for p in tmp_path.iterdir()) == before      # no temporary folder left


def test_existing_report_is_replaced_as_a_whole(built, small_file, tmp_path):
    out = tmp_path / "replace"
    assert run_report([small_file], out, progress=False, stdout=io.StringIO()) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["kind"] == "report" and "report.html" in manifest["files"]
    (out / "report.md").unlink()                 # an earlier report, one of its files removed: still refused
    with pytest.raises(OutputDirError, match="'report.md' of the earlier report is missing"):
        run_report([small_file], out, progress=False, stdout=io.StringIO())
    (out / "report.md").write_text("hand-edited")
    with pytest.raises(OutputDirError, match="'report.md' was changed"):
        run_report([small_file], out, progress=False, stdout=io.StringIO())
    assert (out / "report.md").read_text() == "hand-edited"
    shutil.rmtree(out)
    assert run_report([small_file], out, progress=False, stdout=io.StringIO()) == 0
    assert run_report([small_file], out, progress=False, stdout=io.StringIO()) == 0   # a clean earlier report
    assert sorted(p.name for p in tmp_path.iterdir()) == ["replace"]             # nothing hidden left


def test_a_folder_that_looks_like_a_report_is_not_replaced(small_file, tmp_path):
    # the names of a report, but made by the user: no manifest, so refused, files kept
    out = tmp_path / "mine"
    (out / "figures").mkdir(parents=True)
    (out / "figures" / "fig1.png").write_text("my figure")
    (out / "report.md").write_text("my notes")
    with pytest.raises(OutputDirError, match="no manifest.json of an earlier report"):
        run_report([small_file], out, progress=False, stdout=io.StringIO())
    assert (out / "figures" / "fig1.png").read_text() == "my figure"


def test_a_file_saved_during_the_work_stops_the_swap(small_file, tmp_path, monkeypatch):
    import delaycons.reports.report as report_mod
    out = tmp_path / "busy"
    assert run_report([small_file], out, progress=False, stdout=io.StringIO()) == 0
    real = report_mod.render_report

    def render_and_meanwhile(verifications, directory, **kw):
        (out / "saved-meanwhile.txt").write_text("the user's")
        return real(verifications, directory, **kw)

    monkeypatch.setattr(report_mod, "render_report", render_and_meanwhile)
    with pytest.raises(OutputDirError, match="saved-meanwhile.txt"):
        run_report([small_file], out, progress=False, stdout=io.StringIO())
    assert (out / "saved-meanwhile.txt").read_text() == "the user's"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["busy"]


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _chromium(tmp_path, *args):
    flags = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
             "--disable-background-networking", "--disable-component-update", "--disable-sync",
             f"--user-data-dir={tmp_path / 'profile'}"]
    return subprocess.run([CHROMIUM, *flags, *args], capture_output=True, text=True, timeout=120)


@pytest.mark.skipif(CHROMIUM is None, reason="chromium is not installed")
def test_page_shows_its_figures_and_checks_in_chromium(built, tmp_path):
    out, _, _ = built
    url = (out / "report.html").resolve().as_uri()
    # the page's own load handler records how many <img> decoded to a non-zero naturalWidth
    dom = _chromium(tmp_path, "--virtual-time-budget=10000", "--dump-dom", url)
    assert dom.returncode == 0, dom.stderr[-2000:]
    page = dom.stdout
    count = len(FIGURE_NAMES)
    assert f'data-images-total="{count}"' in page and f'data-images-decoded="{count}"' in page
    # the formulas are typeset: every <math> is laid out, and no raw LaTeX shows in the text
    total = int(page.split('data-math-total="')[1].split('"')[0])
    assert total >= 4 and f'data-math-rendered="{total}"' in page
    assert 'data-raw-latex-visible="false"' in page
    assert '<td class="PASS">PASS</td>' in page and "<table class=\"checks\">" in page
    # and what it paints is not blank: the first 4000 px show the checks table and the network figure in colour
    shot = tmp_path / "shot.png"
    res = _chromium(tmp_path, "--window-size=1200,4000", f"--screenshot={shot}", url)
    assert res.returncode == 0 and shot.is_file(), res.stderr[-2000:]
    import matplotlib.image as mpimg
    rgb = mpimg.imread(shot)[..., :3]
    assert rgb.shape[0] == 4000 and rgb.shape[1] == 1200
    # pale green of PASS cells (#d9f2d9) is present, and the page is not one flat colour
    def count(hex_colour):
        target = np.array([int(hex_colour[i:i + 2], 16) for i in (1, 3, 5)]) / 255
        return int((np.abs(rgb - target).max(axis=2) < 0.02).sum())
    assert count("#d9f2d9") > 500          # PASS cells of the checks table
    assert count("#cfe2f3") > 500          # the agents' discs of the network figure (drawn in the PNG)
    assert rgb.std() > 0.05


def test_folder_with_other_files_is_never_replaced(small_file, tmp_path, monkeypatch, capsys):
    """The report replaces its folder as a whole, so a folder holding anything else is refused
    up front (exit 2 through the CLI) and keeps its files."""
    from delaycons.reports.cli import main
    from delaycons.reports.report import OutputDirError
    mine = tmp_path / "mine"
    mine.mkdir()
    (mine / "notes.txt").write_text("keep me")
    with pytest.raises(OutputDirError, match="holds 'notes.txt' but no manifest.json"):
        run_report([small_file], mine, progress=False)
    assert (mine / "notes.txt").read_text() == "keep me"
    monkeypatch.chdir(mine)
    assert main(["report", str(small_file), "--out", "."]) == 2
    assert "working folder" in capsys.readouterr().err
    assert sorted(p.name for p in mine.iterdir()) == ["notes.txt"]


def test_a_network_without_spanning_tree_is_reported_without_warnings(tmp_path):
    # two agents that hear nobody: no frequency-domain limit exists (Lemma 1 fails), so the
    # sweeps figure has no curve; matplotlib's "No artists with labels found" warning reached
    # the user's terminal under --quiet
    import warnings
    path = tmp_path / "split.yaml"
    path.write_text("name: split\nagents: 4\nedges:\n  - {to: 3, from: 1, w: 1.0, delay: 0.3}\n"
                    "  - {to: 4, from: 2, w: 1.0, delay: 0.3}\n"
                    "initial: {q: [[0.0], [1.0], [2.0], [3.0]], qdot: [[1.0], [0.0], [-1.0], [2.0]]}\n"
                    "model: {kind: double_integrator}\n", encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        status = run_report([path], tmp_path / "report", progress=False, generated=GENERATED,
                            stdout=io.StringIO(), duration=5.0)
    assert status == 1                                   # Lemma 1 fails: the report says so
    text = (tmp_path / "report" / "report.md").read_text(encoding="utf-8")
    assert "no spanning tree" in text


def test_a_margin_range_too_large_for_the_report_is_a_note_not_a_failed_report(small_file, monkeypatch):
    # on delays of days a baseline's margin over the report's own scale range (up to 10) holds
    # millions of axis crossings; ScaleRangeTooLarge is bad input for `margin --max-scale`, but
    # here the range is the report's, so the section records it and goes on
    from delaycons.analysis.margins import ScaleRangeTooLarge
    from delaycons.reports import robustness as rob
    from delaycons.reports.load import load_scenario
    real = rob.delay_margin

    def margin(loop, **kwargs):
        if "second-order" in loop.system.name:
            raise ScaleRangeTooLarge("delay scales up to 10 hold about 3e+06 imaginary-axis crossings")
        return real(loop, **kwargs)
    monkeypatch.setattr(rob, "delay_margin", margin)
    monkeypatch.setattr(rob, "stability_chart", lambda *a, **k: (_ for _ in ()).throw(ValueError("not drawn here")))
    section = rob.robustness(load_scenario(small_file))
    assert section.margins["second-order"].startswith("ScaleRangeTooLarge: delay scales up to 10")
    assert not isinstance(section.margins["first-order"], str)


RING_AT = """name: ring-at-rest
agents: 3
dof: 1
model: {kind: double_integrator}
edges:
  - {to: 1, from: 3, w: 1.0, b: 1.0, delay: 0.3}
  - {to: 2, from: 1, w: 1.0, b: 1.0, delay: 0.3}
  - {to: 3, from: 2, w: 1.0, b: 1.0, delay: 0.3}
initial:
  q: %s
  qdot: [[0.5], [0.5], [0.5]]
"""


@pytest.mark.parametrize("q, perturbed", [("[[0], [0], [0]]", True), ("[[0], [1], [-2]]", False)])
def test_the_baseline_cross_check_shows_growth_from_any_start(tmp_path, monkeypatch, q, perturbed):
    # a file at consensus is an equilibrium of the second-order law on both sides of its margin:
    # "no consensus just above" measured 0-fold growth and failed. Equal velocities with spread
    # positions made the spread start at 0, and growth from spread[0] passed whatever followed.
    # The runs now start off consensus and growth is measured from the run's first tenth
    from delaycons.reports import robustness as rob
    from delaycons.reports.load import load_scenario
    monkeypatch.setattr(rob, "stability_chart", lambda *a, **k: (_ for _ in ()).throw(ValueError("not drawn here")))
    path = tmp_path / "ring.yaml"
    path.write_text(RING_AT % q)
    section = rob.robustness(load_scenario(path))
    below, above = section.cross_checks
    assert below.perturbed is above.perturbed is perturbed
    claims = {c.claim.split(" (")[0]: c for c in section.claims if c.statement == "Baselines"}
    grew = claims["no consensus just above the second-order margin"]
    assert grew.verdict.name == "PASS" and ("fixed random offset" in grew.detail) is perturbed
    early = above.t <= 0.1 * above.t[-1]
    assert grew.measured == pytest.approx(above.spread[-1] / above.spread[early].max())
    assert claims["consensus just below the second-order margin"].verdict.name == "PASS"


def test_growth_from_a_spread_that_starts_at_zero_is_not_a_pass():
    # a spread that starts at 0, rises to 1 and then halves did not grow
    from delaycons.reports import robustness as rob
    t = np.linspace(0.0, 100.0, 1001)
    spread = np.where(t < 5.0, t / 5.0, 1.0 - 0.5 * (t - 5.0) / 95.0)
    claim = rob._judge(rob.CrossCheck(1.1, 0.05, t, spread, ""), below=False)
    assert claim.verdict.name == "FAIL" and claim.measured == pytest.approx(0.5)


def test_the_margin_cross_check_steps_within_a_short_leader_link():
    # the cross-check's continuous run stepped at min(0.01 s, the followers' shortest delay); a
    # leader link of 4 ms then stopped it with "the step 0.01 s must not exceed the smallest delay"
    from delaycons.analysis.network import Network, make_leader
    from delaycons.reports import robustness as rob
    from delaycons.simulation import DoubleIntegrator, Scenario
    lead = make_leader([0.0], [1.0], [1], [1.0], [1.0], [0.004])
    net = Network.from_edges(3, [(2, 1, 1.0, 1.0, 0.5), (3, 2, 1.0, 1.0, 0.5), (1, 3, 1.0, 1.0, 0.5)], leader=lead)
    sc = Scenario(network=net, models=(DoubleIntegrator(),) * 3, q0=np.zeros((3, 1)),
                  qdot0=np.array([[0.1], [0.2], [0.3]]))
    check = rob._cross_check(sc, 1.0, 1.0, True)
    assert not check.diverged and check.t is not None and np.all(np.isfinite(check.spread))


def test_a_shrinking_spread_under_a_growth_rate_too_slow_for_the_run_is_undecided():
    # just above the margin of a star of weak links the unstable mode grows at 5.1e-4 /s: 1.36-fold
    # over the 600 s run, while the decaying modes' transient took the spread to 0.41 of its start
    # (it said FAIL). Tenfold at that rate takes 1.2 ln(10) / 5.1e-4 = 5,400 s
    from delaycons.reports import robustness as rob
    t = np.linspace(0.0, 600.0, 6001)
    spread = 0.02 * np.exp(5.1e-4 * t) + np.exp(-0.01 * t)
    claim = rob._judge(rob.CrossCheck(1.917, 5.1e-4, t, spread, ""), below=False)
    assert claim.measured < 1.0
    assert claim.verdict.name == "INCONCLUSIVE" and claim.decide.startswith("run about 5.42e+03 s")
    # the same shrinking spread where the rate grows the mode tenfold within the run contradicts
    # it, and so it does where the analysis puts the point inside the margin (no growth at all)
    assert rob._judge(rob.CrossCheck(1.917, 5e-3, t, spread, ""), below=False).verdict.name == "FAIL"
    assert rob._judge(rob.CrossCheck(1.917, -1e-4, t, spread, ""), below=False).verdict.name == "FAIL"


PAIR = """name: pair
agents: 2
dof: 1
model: {kind: double_integrator}
edges:
  - {to: 1, from: 2, w: 1.0, b: 1.0, delay: 0.443}
  - {to: 2, from: 1, w: 1.0, b: 1.0, delay: 0.443}
initial: {q: [[0], [1]], qdot: [[1.0], [0.0]]}
simulation: %s
"""


def _pair_report(tmp_path, simulation: str) -> tuple[int, str]:
    """The report of a symmetric pair (T = 0.443 s) with the file's ``simulation`` mapping, 30 s
    runs: its exit status and report.md."""
    path = tmp_path / "pair.yaml"
    path.write_text(PAIR % simulation)
    status = run_report([path], tmp_path / "report", progress=False, generated=GENERATED, stdout=io.StringIO(),
                        duration=30.0)
    return status, (tmp_path / "report" / "report.md").read_text(encoding="utf-8")


def test_the_report_passes_a_sampled_zero_history_run_off_the_grid(tmp_path):
    # T = 0.443 s at h = 5 ms: the sampled observer settles at its scheme's limit, 1e-3 from
    # eq. (5); the report said FAIL for "observer v_i -> v̄" and "q̇_i -> v̄" on a network that
    # meets the conditions. It now judges the run against that limit and says so
    status, text = _pair_report(tmp_path, "{mode: sampled, sample_period: 0.005}")
    assert status == 0, text
    assert "sampled scheme's shift" in text


def test_the_report_judges_a_constant_history_run_against_its_own_limit(tmp_path):
    # with history: constant the observer conserves eq. (5)'s sum with the history's integral,
    # sigma_v (sum gamma_i q̇_i(0) + sum gamma_i b_ij T_ij q̇_j(0)) = 0.5 on this symmetric pair;
    # the time-domain claims aimed at the zero-history v̄ (0.3465) and failed all four
    status, text = _pair_report(tmp_path, "{mode: continuous, history: constant}")
    assert status == 0, text
    assert "eq. (5) conserved quantity with constant history = [0.5]" in text


LONG_PAIR = """name: long-pair
agents: 2
dof: 1
model: {kind: double_integrator}
edges:
  - {to: 1, from: 2, w: 1.0, b: 1.0, delay: 20.0}
  - {to: 2, from: 1, w: 1.5, b: 1.0, delay: 14.0}
initial: {q: [[0.5], [-0.5]], qdot: [[0.2], [-0.1]]}
"""


def test_no_chart_where_its_lines_cross_the_axis_too_often(tmp_path, monkeypatch):
    # long delays put dozens of imaginary-axis crossings on each chart line (61 here, by the
    # crossing search itself), and the chart carries each one back: 50 s for this pair, over five
    # minutes on a 4-agent digraph. The section skips the chart and says why; margins and the
    # time-domain cross-check still run
    from delaycons.analysis.margins import imaginary_axis_crossings
    from delaycons.analysis.protocols import closed_loop, make_protocol
    from delaycons.reports import robustness as rob
    from delaycons.reports.load import builtin_path, load_scenario
    drawn = []
    monkeypatch.setattr(rob, "stability_chart", lambda *a, **k: drawn.append(1))
    path = tmp_path / "pair.yaml"
    path.write_text(LONG_PAIR)
    sc = load_scenario(path)
    loop = closed_loop(sc.network, make_protocol("second-order", beta=5.0))
    many = len(imaginary_axis_crossings(loop.system, max_scale=3.0, zero_multiplicity=loop.structural_zeros).crossings)
    assert many > rob.CHART_CROSSINGS_LIMIT
    section = rob.robustness(sc)
    assert section.chart is None and not drawn
    assert any(n.startswith("No stability chart") and f"{many} imaginary-axis crossings" in n for n in section.notes)
    assert len(section.cross_checks) == 2
    # the paper's network is charted
    section = rob.robustness(load_scenario(builtin_path("paper-leaderless")))
    assert drawn and not any(n.startswith("No stability chart") for n in section.notes)
