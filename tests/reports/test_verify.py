"""Where predictions meet simulations (reports.verify.compare): the consensus velocity, the decay
rate fitted only above the run's floor, and the predicted rate including every simulated linear
mode (Remark 3's sliding loop)."""
import dataclasses

import numpy as np
import pytest

from _scenarios import di_ring_scenario
from delaycons.analysis.graph import check_network
from delaycons.analysis.spectrum import rightmost_roots
from delaycons.reports.load import builtin_path, load_scenario
from delaycons.reports.verify import compare, consensus_error, fit_decay_rate
from delaycons.simulation import simulate


def _roots(sc):
    lead = sc.network.leader is not None
    return {w: rightmost_roots(sc.network, which=w, leader=lead, k=4) for w in ("w", "b")}


def test_fit_ignores_a_plateau_and_keeps_a_slow_mode():
    """Synthetic errors (closed forms): e^{-0.7 t} reaching a floor of 1e-11 is fitted at -0.7,
    not at the floor's slope 0 (to 1%: the fit stops where the floor is a tenth of e, and that
    tenth bends log e by < 0.1 over the window); a fast mode followed by a slow one is fitted at
    the slow rate, which is not a floor."""
    t = np.linspace(0, 60, 2001)
    rng = np.random.default_rng(0)
    plateau = np.exp(-0.7 * t) + 1e-11 * (1 + 0.3 * rng.standard_normal(t.size) ** 2)
    rate, window, floor = fit_decay_rate(t, plateau, 2.2e-12)
    assert rate == pytest.approx(-0.7, rel=1e-2) and window[1] < np.log(1e-10) / -0.7 + 1
    assert 1e-11 <= floor < 2e-11
    two = np.exp(-0.8 * t) + 0.01 * np.exp(-0.05 * t)
    rate, window, _ = fit_decay_rate(t, two, 2.2e-12)
    assert rate == pytest.approx(-0.05, rel=1e-3) and window == (30.0, 60.0)
    assert fit_decay_rate(t[:5], two[:5], 2.2e-12)[0] is None          # too few points


def test_decay_fit_stops_above_the_discretisation_floor():
    """Continuous RK4 at h = 10 ms reaches a consensus velocity O(h^4) ~ 7e-11 off v̄, so
    e(t) = max |q̇_i - v̄| plateaus there after ~30 s; the fit must measure the decay before it.
    Reference: the spectral abscissa of the W system, -0.822 (rightmost roots); the next modes
    (-1.0) bias the fitted slope by their weight, about e^{-0.18 t}, a few percent in the window."""
    sc = di_ring_scenario(mode="continuous", h=0.01, duration=60.0)
    r = simulate(sc)
    cmp = compare(r, sc, check_network(sc.network, sc.qdot0), _roots(sc))
    e = consensus_error(r.qdot, cmp.vbar_predicted)
    assert e[-1] > 1e-11                                                # the plateau is there
    assert cmp.decay_rate_predicted == pytest.approx(0.8219, abs=1e-4)        # rates are positive
    assert abs(cmp.decay_rate_simulated - cmp.decay_rate_predicted) < 0.05 * abs(cmp.decay_rate_predicted)
    assert cmp.decay_floor == pytest.approx(e[-1], rel=0.01) and cmp.decay_fit_window[1] < 30.0


def test_remark3_sliding_loop_is_a_predicted_mode():
    """With Remark 3's law ṡ = -k s: k = 0.05 is slower than every root (-0.82), so the predicted
    rate is -k (closed form) and the run decays at it."""
    sc = di_ring_scenario(mode="continuous", h=0.01, duration=60.0, k=0.05)
    r = simulate(sc)
    cmp = compare(r, sc, check_network(sc.network, sc.qdot0), _roots(sc))
    assert cmp.decay_rate_predicted == 0.05
    assert cmp.decay_modes["sliding loop of Remark 3, s' = -k s"] == 0.05
    assert cmp.decay_rate_simulated == pytest.approx(0.05, rel=1e-3)
    assert cmp.decay_note == ""


def test_auto_duration_takes_remark3_k_only_for_the_agents_it_drives():
    """resolve_duration's rule t = 2 T_max + 1.2 (ln 1e3 + ln 10) / r (x1.5 for arms), rounded up
    to 10 s: for the paper's arms, controller.k (Remark 3's gain, which drives no arm) must not
    be the slowest rate, as compare does not list it; for double integrators it is."""
    from types import SimpleNamespace

    from delaycons.reports.verify import resolve_duration
    arms = load_scenario(builtin_path("paper-leaderless"))
    arms = dataclasses.replace(arms, controller=dataclasses.replace(arms.controller, k=0.05))
    roots = _roots(arms)
    r = min(-roots[w].spectral_abscissa for w in ("w", "b"))
    assert r > 0.05
    expected = 10.0 * np.ceil((2.0 * 0.5 + 1.2 * np.log(1e4) / r) * 1.5 / 10.0)
    t, why = resolve_duration(arms, SimpleNamespace(roots=roots), override="auto")
    assert t == expected and "sliding loop" not in why
    di = di_ring_scenario(mode="continuous", h=0.01, duration=None, k=0.05)
    t, why = resolve_duration(di, SimpleNamespace(roots=_roots(di)), override="auto")
    longest = float(di.network.delay.max())
    assert t == 10.0 * np.ceil((2.0 * longest + 1.2 * np.log(1e4) / 0.05) / 10.0) and "sliding loop k" in why


def test_an_auto_duration_cut_to_its_cap_says_so():
    # a rate of 1e-4/s asks for about 1.1e5 s; the run is cut to the cap, and the reason said
    # "errors fall ... in about 2000 s", which that run cannot show
    from types import SimpleNamespace

    from delaycons.reports.verify import AUTO_DURATION_RANGE, resolve_duration
    di = di_ring_scenario(mode="continuous", h=0.01, duration=None, k=1e-4)
    t, why = resolve_duration(di, SimpleNamespace(roots=_roots(di)), override="auto")
    wanted = 10.0 * np.ceil((2.0 * float(di.network.delay.max()) + 1.2 * np.log(1e4) / 1e-4) / 10.0)
    assert t == AUTO_DURATION_RANGE[1] < wanted
    assert f"in about {wanted:g} s, cut to the longest auto duration, {t:g} s" in why
    # within the range nothing is cut
    t, why = resolve_duration(di_ring_scenario(mode="continuous", h=0.01, duration=None, k=0.05),
                              SimpleNamespace(roots=_roots(di)), override="auto")
    assert t < AUTO_DURATION_RANGE[1] and "cut to" not in why


def test_arms_say_the_adaptation_transient_is_not_predicted():
    sc = load_scenario(builtin_path("paper-leader"))
    r = simulate(sc, duration=2.0)
    cmp = compare(r, sc, check_network(sc.network, sc.qdot0), _roots(sc))
    assert "adaptation transient" in cmp.decay_note and "not predicted" in cmp.decay_note
    assert set(cmp.decay_modes) == {"positions (W), -spectral abscissa", "observer (B), -spectral abscissa"}
    assert cmp.decay_rate_predicted == pytest.approx(min(cmp.decay_modes.values()))
    np.testing.assert_allclose(cmp.vbar_predicted, [1.5, 2.0])           # q̇_L (Corollary 1)
    expected = np.abs(r.q[-1] - (np.array([0.5, 0.5]) + 2.0 * np.array([1.5, 2.0]))).max()
    assert cmp.leader_tracking_error == pytest.approx(expected, rel=1e-12)


def test_comparison_json_keys_and_no_roots():
    sc = di_ring_scenario(mode="sampled", h=0.01, duration=1.0)
    r = simulate(sc)
    cmp = compare(r, sc, check_network(sc.network, sc.qdot0))
    data = cmp.as_json()
    for key in ("final_velocity", "vbar_predicted", "velocity_error", "position_spread", "leader_tracking_error",
                "decay_rate_simulated", "decay_rate_predicted", "observer_error"):
        assert key in data
    assert data["decay_rate_predicted"] is None and data["leader_tracking_error"] is None
    assert data["velocity_error"] == pytest.approx(np.abs(r.qdot[-1] - cmp.vbar_predicted).max())
    spread = (r.q[-1].max(axis=0) - r.q[-1].min(axis=0)).max()
    assert data["position_spread"] == pytest.approx(spread)
    no_tree = dataclasses.replace(sc, network=type(sc.network).from_edges(4, [(1, 2, 1.0, 1.0, 0.2)], dof=2))
    cmp2 = compare(simulate(no_tree), no_tree, check_network(no_tree.network, no_tree.qdot0))
    assert cmp2.vbar_predicted is None and cmp2.velocity_error is None and cmp2.decay_rate_simulated is None


PAIR = """name: pair
agents: 2
dof: 1
model: {kind: double_integrator}
edges:
  - {to: 1, from: 2, w: 1.0, b: 1.0, delay: %(T)s}
  - {to: 2, from: 1, w: 1.0, b: 1.0, delay: %(T)s}
initial: {q: [[0], [1]], qdot: [[1.0], [0.0]]}
simulation: {mode: %(mode)s, sample_period: %(h)s, duration: 40, history: %(history)s}
"""


def _pair(**kw):
    import yaml

    from delaycons.reports.load import parse_scenario
    values = {"T": 0.443, "mode": "sampled", "h": 0.005, "history": "zero", **kw}
    return parse_scenario(yaml.safe_load(PAIR % values))


@pytest.mark.parametrize("h", [0.005, 0.0025, 0.004])
def test_a_sampled_run_with_zero_history_is_judged_against_its_own_schemes_limit(h):
    # T = 0.443 s is not a whole number of steps: the read at the last step before T gives the
    # zero history where linear reads on the grid would give (1 - f) q̇_j(0). The observer then
    # settles 1e-3 away from eq. (5) (0.345807 against 0.346500 at h = 0.005 and 0.0025 alike:
    # ceil(T / h) h - T is 2 ms for both), and the report said FAIL on a network that meets the
    # conditions. Reference: the simulated observer itself, which reaches the shifted limit
    from delaycons.reports.verify import sampled_zero_history_shift
    sc = _pair(h=h)
    check = check_network(sc.network, sc.qdot0)
    run = simulate(sc)
    cmp = compare(run, sc, check)
    gap = np.ceil(0.443 / h) * h - 0.443
    shift = sampled_zero_history_shift(sc.network, check, np.asarray(sc.qdot0), h)
    assert shift[0] == pytest.approx(-check.sigma_v * gap * 0.5 * 1.0, rel=1e-9)   # gamma = 1/2, b = 1
    np.testing.assert_allclose(cmp.vbar_predicted, check.vbar + shift, rtol=0, atol=1e-15)
    assert np.abs(run.v[-1] - cmp.vbar_predicted).max() < 1e-12
    assert np.abs(run.v[-1] - check.vbar).max() > 1e-4                   # eq. (5) itself is missed
    assert "sampled scheme's shift" in cmp.velocity_reference


@pytest.mark.parametrize("kw", [{"mode": "continuous"}, {"history": "constant"}, {"T": 0.445}])
def test_no_shift_where_the_run_reaches_eq5(kw):
    # continuous mode (Hermite reads), a constant history, or a delay of whole steps: the run
    # reaches eq. (5)'s conserved quantity itself, and no shift is added
    sc = _pair(**kw)
    check = check_network(sc.network, sc.qdot0)
    run = simulate(sc)
    cmp = compare(run, sc, check)
    assert "shift" not in cmp.velocity_reference
    assert np.abs(run.v[-1] - cmp.vbar_predicted).max() < 1e-9


_MISMATCH = """agents: 3
model: {kind: double_integrator}
edges:
  - {to: 1, from: 3, w: 1.0, b: 1.0, delay: 0.4437, assumed_delay: 0.30}
  - {to: 2, from: 1, w: 1.0, b: 1.0, delay: 0.3121, assumed_delay: 0.40}
  - {to: 3, from: 2, w: 1.0, b: 1.0, delay: 0.2573, assumed_delay: 0.25}
initial:
  q: [[0.0], [1.0], [-1.0]]
  qdot: [[1.0], [0.0], [0.5]]
simulation: {duration: 60, sample_period: 0.005, %s}
"""


@pytest.mark.parametrize("settings", ["mode: sampled", "mode: continuous, history: constant",
                                      "mode: sampled, history: constant"])
def test_a_mismatch_runs_velocities_reach_c_built_on_what_its_observer_reaches(tmp_path, settings):
    """c of the mismatch closed form is v̄ (1 + sum gamma_w w T̂) / (1 + sum gamma_w w T), with v̄
    what the observer reaches. It was built on eq. (5)'s zero-history v̄ whatever the run: a
    constant history (observer at 0.5068 against eq. (5)'s 0.3738) missed by 0.13, a sampled
    zero-history run on fractional delays by 8.7e-4. c's ratio to the observer's limit is the
    closed form's, and the run's velocities reach it."""
    path = tmp_path / "mismatch.yaml"
    path.write_text(_MISMATCH % settings)
    sc = load_scenario(path)
    check = check_network(sc.network, sc.qdot0)
    run = simulate(sc)
    cmp = compare(run, sc, check)
    assert cmp.observer_error < 1e-9
    from delaycons.analysis.mismatch import mismatch_prediction
    zero_history = mismatch_prediction(sc.network, sc.channels.assumed_delay, sc.qdot0)
    ratio = zero_history.consensus_velocity / zero_history.observer_velocity
    assert np.allclose(cmp.velocity_predicted, ratio * cmp.vbar_predicted, rtol=1e-13, atol=0)
    assert cmp.velocity_error < 1e-9, (cmp.velocity_error, cmp.velocity_reference)
    assert "mismatch closed form" in cmp.velocity_reference


def test_the_mismatch_section_of_check_follows_the_files_history(tmp_path):
    """check / analyze print c of the mismatch closed form on the observer limit of the file's
    history: eq. (5)'s v̄ with zero history, the constant history's conserved quantity with a
    constant one (it printed eq. (5)'s for both)."""
    from delaycons.analysis.graph import constant_history_vbar
    from delaycons.reports.real_links import check_entries

    found = {}
    for history in ("zero", "constant"):
        path = tmp_path / f"{history}.yaml"
        path.write_text(_MISMATCH % f"mode: continuous, history: {history}")
        sc = load_scenario(path)
        found[history] = check_entries(sc)["mismatch"]
        check = check_network(sc.network, sc.qdot0)
    np.testing.assert_allclose(found["zero"]["observer_velocity"], check.vbar, rtol=1e-14)
    np.testing.assert_allclose(found["constant"]["observer_velocity"],
                               constant_history_vbar(sc.network, check.gamma_b, sc.qdot0), rtol=1e-14)
    assert abs(found["constant"]["observer_velocity"][0] - found["zero"]["observer_velocity"][0]) > 0.1
    ratios = [found[h]["consensus_velocity"][0] / found[h]["observer_velocity"][0] for h in ("zero", "constant")]
    assert ratios[0] == pytest.approx(ratios[1], rel=1e-13)


def test_the_report_forms_symbolic_models_only_where_they_are_affordable():
    # a complete 5-agent digraph expands det M(p) into 5! = 120 terms: not formed, and the note
    # says so; the paper's network (2 terms) gets det M(p) and G(p); a bidirectional 4-ring
    # (9 terms: the identity, 4 neighbour swaps, 2 pairs of them, 2 turns) gets det M(p) only
    import time

    from delaycons.analysis.network import Network
    from delaycons.analysis.symbolic import expansion_terms
    from delaycons.reports.verify import SYMBOLIC_G_TERMS_LIMIT, SYMBOLIC_TERMS_LIMIT, symbolic_models
    complete = Network.from_edges(5, [(i, j, 1.0 + 0.1 * i, 1.0, 0.1 * (i + j)) for i in range(1, 6)
                                      for j in range(1, 6) if i != j])
    t0 = time.perf_counter()
    sym, note = symbolic_models(complete)
    assert time.perf_counter() - t0 < 5
    assert sym == {} and "120 terms" in note and "positions" in note and "observer" in note
    paper = load_scenario(builtin_path("paper-leaderless")).network
    sym, note = symbolic_models(paper)
    assert note == "" and set(sym) == {"w", "b"} and all(m.G is not None for m in sym.values())
    chords = Network.from_edges(4, [(i, j, 1.0, 1.0, 0.1 * (i + 2 * j)) for i in range(1, 5) for j in range(1, 5)
                                    if (i - j) % 4 in (1, 3)])
    terms = expansion_terms(chords, which="w")
    assert terms == 9 and SYMBOLIC_G_TERMS_LIMIT < terms <= SYMBOLIC_TERMS_LIMIT
    sym, note = symbolic_models(chords)
    assert note == "" and all(m.G is None and f"{terms} terms" in m.G_note for m in sym.values())
