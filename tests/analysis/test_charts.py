"""Stability charts (analysis.charts): the continued spectral abscissa against independent
rightmost_roots at grid points, the unstable counts, the margin curve against delay_margin, and
the axis rules."""
from __future__ import annotations

import os
import re
import signal
import time

import numpy as np
import pytest

from _processes import kill_and_wait, started, still_running, wait_for_children

from delaycons.analysis import generators
from delaycons.analysis.charts import CHECK_TOL, Axis, ChartError, stability_chart
from delaycons.analysis.margins import delay_margin, scaled
from delaycons.analysis.protocols import make_protocol
from delaycons.analysis.spectrum import rightmost_roots


def _reference(system, k=6):
    """Spectral abscissa by the spectrum package (its own IGD + Newton), or the ODE's eigenvalues."""
    if system.tau_max == 0:
        return None
    return rightmost_roots(system, k=k)


@pytest.fixture(scope="module")
def digraph():
    return generators.random_digraph(6, degree=2, delay=(0.1, 1.0), rng=np.random.default_rng(21))


@pytest.fixture(scope="module")
def chart(digraph):
    return stability_chart(digraph, make_protocol("second-order", beta=1.0), Axis.parse("delay-scale:0:2:13"),
                           Axis.parse("beta:0.4:3:4"), checks=2, workers=1)


def test_continued_abscissa_matches_rightmost_roots(digraph, chart):
    errors = []
    for i, beta in enumerate(chart.y.values):
        loop = make_protocol("second-order", beta=float(beta)).closed_loop(digraph)
        for j, s in enumerate(chart.x.values):
            if (i + j) % 2 or s == 0:
                continue
            ref = _reference(scaled(loop.system, float(s)))
            errors.append(abs(chart.abscissa[i, j] - ref.spectral_abscissa) / max(1.0, abs(ref.spectral_abscissa)))
    assert len(errors) >= 20 and max(errors) <= CHECK_TOL


def test_unstable_counts_match_rightmost_roots(digraph, chart):
    i = chart.y.count - 1
    loop = make_protocol("second-order", beta=float(chart.y.values[i])).closed_loop(digraph)
    for j in (3, 7, 12):
        expected = int(chart.unstable[i, j])
        res = rightmost_roots(scaled(loop.system, float(chart.x.values[j])), k=expected + 4)
        assert res.roots.real.min() < 0                      # every unstable root is among them
        found = int(np.sum(res.multiplicities[(res.roots.real >= 0) & (res.roots != 0)]))
        assert found == expected
    assert np.all((chart.unstable == 0) == (chart.abscissa < 0))


def test_margin_curve_is_the_margin_of_each_line(digraph, chart):
    for i, beta in enumerate(chart.y.values):
        res = delay_margin(make_protocol("second-order", beta=float(beta)).closed_loop(digraph), max_scale=2.0,
                           verify=False)
        if res.delay_scale_margin is None:
            assert np.isnan(chart.margin_curve[i])
        else:
            assert chart.margin_curve[i] == pytest.approx(res.delay_scale_margin, rel=1e-12)
            # the boundary holds the same crossing (refined in the chart's own sweep)
            assert any(abs(bx - res.delay_scale_margin) <= 1e-12 * bx and by == float(beta)
                       for bx, by in chart.boundary)
    assert all(c.passed for c in chart.checks) and len(chart.checks) == 2


def test_chart_over_gain_and_beta_at_the_file_delays(digraph):
    ch = stability_chart(digraph, make_protocol("second-order", beta=1.0), Axis.parse("gain:0.2:2:7"),
                         Axis.parse("beta:0.5:2.5:3"), checks=1, workers=1, margin=False)
    assert ch.continuation_axis == "gain" and ch.margin_curve is None
    for i, beta in enumerate(ch.y.values):
        for j, gain in enumerate(ch.x.values):
            if (i + j) % 3:
                continue
            loop = make_protocol("second-order", beta=float(beta)).closed_loop(digraph, gain=float(gain))
            ref = rightmost_roots(loop.system, k=6)
            assert abs(ch.abscissa[i, j] - ref.spectral_abscissa) <= CHECK_TOL * max(1.0, abs(ref.spectral_abscissa))


def test_paper_protocol_chart_is_stable_everywhere(digraph):
    ch = stability_chart(digraph, make_protocol("paper", k=1.5), Axis.parse("delay-scale:0:4:6"),
                         Axis.parse("gain:0.5:2:3"), checks=1, workers=1)
    assert ch.delay_independent and np.all(ch.stable) and np.all(ch.abscissa < 0)
    # the sliding loop's root -k is a root everywhere, so the abscissa is at least -k
    assert np.all(ch.abscissa >= -1.5 - 1e-12)


def test_axes_rules():
    with pytest.raises(ChartError, match="Slotine-Li"):
        Axis.parse("K:1:10:5")
    with pytest.raises(ChartError, match="axis must be one of"):
        Axis.parse("tau:0:1:5")
    with pytest.raises(ChartError, match="NAME:LO:HI:COUNT"):
        Axis.parse("beta:0:1")
    with pytest.raises(ChartError, match="lo < hi"):
        Axis.parse("beta:2:1:5")
    with pytest.raises(ChartError, match="values must be > 0"):
        Axis.parse("beta:0:1:5")
    net = generators.ring(3)
    with pytest.raises(ChartError, match="beta does not apply to the first-order protocol"):
        stability_chart(net, make_protocol("first-order"), Axis.parse("delay-scale:0:1:3"), Axis.parse("beta:1:2:3"))
    with pytest.raises(ChartError, match="both delay-scale"):
        stability_chart(net, make_protocol("first-order"), Axis.parse("delay-scale:0:1:3"),
                        Axis.parse("delay-scale:0:2:3"))


def test_to_dict_and_grid_rows(chart):
    data = chart.to_dict()
    assert data["kind"] == "delaycons-chart" and data["x"]["name"] == "delay-scale"
    assert np.asarray(data["spectral_abscissa"]).shape == (chart.y.count, chart.x.count)
    rows = list(chart.grid_rows())
    assert len(rows) == chart.x.count * chart.y.count
    assert rows[1][0] == pytest.approx(chart.x.values[1]) and rows[1][1] == pytest.approx(chart.y.values[0])


def test_repeated_crossings_count_once_and_the_chart_still_completes():
    # The paper's graph under the second-order law, beta = 0.2: its ten nonzero roots sit at
    # -0.2 +- 1.4j (triple) and -0.1 +- 0.995j (double) without delays. Each eigenvalue track of
    # a multiple crossing was refined to a slightly different place and counted with the whole
    # multiplicity again (22 unstable roots at s = 0.4 instead of 10).
    from delaycons.analysis.margins import imaginary_axis_crossings
    from delaycons.reports.load import builtin_path, load_scenario
    net = load_scenario(builtin_path("paper-leaderless")).network
    loop = make_protocol("second-order", beta=0.2).closed_loop(net)
    search = imaginary_axis_crossings(loop.system, max_scale=0.4, zero_multiplicity=loop.structural_zeros)
    breaks, counts = search.unstable_counts()
    at = rightmost_roots(scaled(loop.system, 0.4), k=12)
    nonzero = at.roots != 0
    assert counts[-1] == int(at.multiplicities[nonzero & (at.roots.real >= 0)].sum()) == 10
    assert sorted(c.multiplicity for c in search.crossings) == [2, 3]
    # the continuation cannot follow these repeated roots; the lines fall back to rightmost_roots
    # point by point, and the counts still agree with the crossings
    chart = stability_chart(net, make_protocol("second-order", beta=0.2), Axis.parse("delay-scale:0:0.6:4"),
                            Axis.parse("beta:0.2:0.3:2"), checks=1, workers=1, margin=False)
    assert chart.unstable[0].tolist() == [0, 0, 10, 10]
    np.testing.assert_allclose(chart.abscissa[0, 2], rightmost_roots(scaled(loop.system, 0.4), k=12).spectral_abscissa,
                               rtol=1e-9)


def _chart_script(path, line: list[str], main: list[str]):
    """A script whose charts._line is ``line`` (the body of line(task)) and whose main block
    prints its process id, then runs ``main`` (8 lines on 2 workers, say); written to ``path``."""
    text = ["import os, sys, time", "from delaycons.analysis import charts", "def line(task):"]
    text += ["    " + row for row in line]
    text += ["charts._line = line", "if __name__ == '__main__':", "    print(os.getpid(), flush=True)"]
    text += ["    " + row for row in main]
    path.write_text("\n".join(text) + "\n")
    return path


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads the process table from /proc")
def test_chart_workers_leave_when_the_chart_process_is_killed(tmp_path):
    # a chart's local pool, its workers busy, the chart process killed by SIGKILL: nothing in it
    # can shut the pool down, and a worker waiting on the pool's queue never saw it go
    script = _chart_script(tmp_path / "hold.py", ["time.sleep(600)"], ["charts._run(list(range(8)), None, 2)"])
    with started(script) as proc:
        pid = int(proc.stdout.readline())
        workers = wait_for_children(pid, 2)
        assert len(workers) >= 2
        alive = kill_and_wait(proc, workers)
        assert not alive, f"chart workers {alive} outlived the chart process"


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads the process table from /proc")
@pytest.mark.parametrize("whom", ["process", "group"])
def test_ctrl_c_ends_a_chart_with_busy_workers_at_once(tmp_path, whom):
    # a Ctrl-C while the pool's lines ran: the chart waited for every busy line (minutes on a fine
    # grid), and to a terminal's whole group each worker printed its own KeyboardInterrupt
    script = _chart_script(tmp_path / "hold.py", ["time.sleep(600)"],
                           ["try:", "    charts._run(list(range(8)), None, 2)", "except KeyboardInterrupt:",
                            "    print('interrupted', flush=True)", "    sys.exit(130)"])
    with started(script) as proc:
        pid = int(proc.stdout.readline())
        workers = wait_for_children(pid, 2)
        assert len(workers) >= 2
        time.sleep(1.0)                        # the workers past their initializer, in their lines
        t0 = time.monotonic()
        if whom == "group":
            os.killpg(pid, signal.SIGINT)
        else:
            os.kill(pid, signal.SIGINT)
        assert proc.wait(timeout=10) == 130 and time.monotonic() - t0 < 5.0
        assert proc.stdout.readline().strip() == "interrupted"
        assert not still_running(workers, timeout=5.0)


@pytest.mark.skipif(not os.path.isdir("/proc"), reason="reads the process table from /proc")
def test_a_failed_line_ends_the_chart_without_waiting_for_the_others(tmp_path):
    # one line's named failure is the chart's answer; the other busy lines are not waited for
    script = _chart_script(tmp_path / "fail.py",
                           ["if task == 0:", "    time.sleep(2.0)", "    raise ArithmeticError('line 0 failed')",
                            "time.sleep(600)"],
                           ["try:", "    charts._run(list(range(8)), None, 2)", "except ArithmeticError as exc:",
                            "    print(exc, flush=True)", "    sys.exit(1)"])
    with started(script) as proc:
        pid = int(proc.stdout.readline())
        t0 = time.monotonic()
        workers = wait_for_children(pid, 2)
        assert len(workers) >= 2
        assert proc.wait(timeout=30) == 1 and time.monotonic() - t0 < 15.0
        assert proc.stdout.readline().strip() == "line 0 failed"
        assert not still_running(workers, timeout=5.0)


@pytest.mark.parametrize("leader", [False, True], ids=["leaderless", "leader"])
def test_delay_free_column_of_a_chain_of_identical_links(leader):
    """A chain of equal links (1 -> 2 -> 3 -> 4, hung from a leader or not) gives B(0) one
    eigenvalue per block, each repeated down the chain in a single Jordan block. Without delays
    every block is p^2 + w (1 + beta p) = 0, so the abscissa is -beta w / 2 when beta^2 w < 4
    (complex pair) and (-beta w + sqrt(beta^2 w^2 - 4 w)) / 2 otherwise. Taken from the dense
    B(0), LAPACK placed the triple eigenvalue eps^(1/3) off (-0.2499954 for -0.25, and -0.99701
    for the defective double root -1 of w = 1, beta = 2)."""
    from delaycons.analysis.network import make_leader
    w, T = 1.7, 0.6
    lead = make_leader([0.0], [1.0], [1], [w], [w], [T]) if leader else None
    net = generators.path(4, w=w, delay=T, leader=lead)
    betas = np.array([0.5, 3.0])
    chart = stability_chart(net, make_protocol("second-order", beta=1.0), Axis.parse("delay-scale:0:0.3:3"),
                            Axis.parse("beta:0.5:3:2"), checks=1, workers=1, margin=False)
    disc = betas**2 * w**2 - 4 * w
    want = np.where(disc < 0, -betas * w / 2, (-betas * w + np.sqrt(np.abs(disc))) / 2)
    # simple eigenvalues of a 2 x 2 block: rounding times their condition number (< 10 here)
    assert np.all(np.abs(chart.abscissa[:, 0] - want) <= 1e3 * np.finfo(float).eps * np.abs(want))


def test_a_root_continued_far_left_is_dropped_not_a_linalg_error():
    """A leader link of weight 84 beside a chain of weights 0.1-0.3: along the delay scale the
    tangent sent roots so far left that M(lambda) overflowed (exp(-tau lambda) = inf, inf * 0 =
    NaN) and the SVD of the NaN matrix ended the chart with "numerical failure (LinAlgError): SVD
    did not converge". Every block is one agent hearing one link, p + a e^{-p s T} = 0, whose
    rightmost root is W_0(-a s T) / (s T) (principal Lambert W), or -a at s = 0."""
    from scipy.special import lambertw
    from delaycons.analysis.network import Network, make_leader
    a = np.array([84.2724, 0.190693, 0.132123, 0.118769, 0.277128])
    T = np.array([0.450931, 0.0475727, 0.0103824, 0.0370941, 0.0173837])
    lead = make_leader([0.0], [1.0], [1], [a[0]], [a[0]], [T[0]])
    net = Network.from_edges(5, [(i + 1, i, a[i], a[i], T[i]) for i in range(1, 5)], leader=lead)
    chart = stability_chart(net, make_protocol("first-order"), Axis.parse("delay-scale:0:2:5"),
                            Axis.parse("gain:0.5:2:2"), checks=2, workers=1, margin=False)
    for i, gain in enumerate(chart.y.values):
        for j, s in enumerate(chart.x.values):
            if s == 0:
                want = float(np.max(-gain * a))
            else:
                want = float(np.max((lambertw(-gain * a * s * T, 0) / (s * T)).real))
            assert abs(chart.abscissa[i, j] - want) <= CHECK_TOL * max(1.0, abs(want)), (gain, s)


def test_leader_fed_agents_chart_at_their_lambert_w_roots():
    # agents 2 and 3 hear only the leader (first-order law: x_i' = g w_i0 (x_0 - x_i)(t - s T_i0)),
    # so each is the scalar block p + g w_i0 e^{-s T_i0 p} = 0 whose rightmost root is a Lambert-W
    # branch; agent 1 also feeds a short chain 1 -> 4 -> 5 far to the left. A fuzzer reported the
    # chart giving agent 3's root at s = 2, gain 0.5 (-0.03724) where agent 2's (-0.03145) is the
    # rightmost, on this network (not reproduced since); every point must be the largest of the
    # blocks' closed forms
    from scipy.special import lambertw

    from delaycons.analysis.network import Network, make_leader
    leader = make_leader([0.0], [1.0], to=[1, 2, 3], w=[0.159817, 0.227128, 0.05607], b=[1.0, 1.0, 1.0],
                         delay=[0.239139, 4.5918, 9.80119])
    net = Network.from_edges(5, [(4, 1, 3.01985, 3.01985, 0.01), (5, 4, 1.15804, 1.15804, 0.01)], leader=leader)
    chart = stability_chart(net, make_protocol("first-order"), Axis.parse("delay-scale:0:2:5"),
                            Axis.parse("gain:0.5:2:2"), workers=1)
    blocks = [(0.159817, 0.239139), (0.227128, 4.5918), (0.05607, 9.80119), (3.01985, 0.01), (1.15804, 0.01)]
    for i, g in enumerate(chart.y.values):
        for j, s in enumerate(chart.x.values):
            want = max(-g * w if s == 0 else max((lambertw(-g * w * s * T, k) / (s * T)).real for k in range(-4, 5))
                       for w, T in blocks)
            assert chart.abscissa[i, j] == pytest.approx(want, abs=1e-9), (g, s)


def test_a_line_with_more_crossings_than_followed_is_refused_naming_where(monkeypatch):
    # long delays at high gains put thousands of imaginary-axis crossings on a delay-scale line
    # (4104 up to scale 5 on a 9-agent complete digraph), each continued and carried back: the
    # chart ran for hours. Past MAX_LINE_CROSSINGS it is refused (bad input: the range is the
    # caller's) with the scale where the limit is reached; up to there it is drawn. Here the
    # limit is lowered to 3 on a pair whose lines cross 4 and 6 times up to scale 4.
    from delaycons.analysis import charts
    from delaycons.analysis.margins import ScaleRangeTooLarge, imaginary_axis_crossings
    from delaycons.analysis.network import Network
    monkeypatch.setattr(charts, "MAX_LINE_CROSSINGS", 3)
    net = Network.from_edges(2, [(1, 2, 1.0, 1.0, 2.0), (2, 1, 1.5, 1.5, 3.0)])
    reach = {}
    for beta in (1.0, 2.0):
        loop = make_protocol("second-order", beta=beta).closed_loop(net)
        search = imaginary_axis_crossings(loop.system, max_scale=4.0, zero_multiplicity=loop.structural_zeros)
        assert len(search.crossings) > 3
        reach[beta] = search.crossings[3].scale
    proto = make_protocol("second-order", beta=1.0)
    with pytest.raises(ScaleRangeTooLarge, match=r"has (4|6) imaginary-axis crossings up to delay scale 4 ") as exc:
        stability_chart(net, proto, Axis.parse("delay-scale:0:4:3"), Axis.parse("beta:1:2:2"), checks=1, workers=1,
                        margin=False)
    named = float(re.search(r"beta = ([0-9.]+) has", str(exc.value)).group(1))
    assert f"reached at delay scale {reach[named]:.4g}" in str(exc.value)
    below = 0.999 * min(reach.values())
    chart = stability_chart(net, proto, Axis.parse(f"delay-scale:0:{below}:3"), Axis.parse("beta:1:2:2"), checks=1,
                            workers=1, margin=False)
    assert chart.abscissa.shape == (2, 3) and np.all(np.isfinite(chart.abscissa))
