"""The verdict rules on synthetic error signals whose behaviour is known exactly."""
from __future__ import annotations

import numpy as np
import pytest

from delaycons.analysis.claims import Verdict
from delaycons.reports.judge import judge_convergence, needed_duration, numerical_floor

FLOOR = 1e-13


def _t(t_end, n=2001):
    return np.linspace(0.0, t_end, n)


def test_exponential_at_the_predicted_rate_passes():
    t = _t(40.0)
    c = judge_convergence(t, np.exp(-0.5 * t), floor=FLOOR, rate=0.5)
    assert c.verdict is Verdict.PASS and c.rate_fitted == pytest.approx(0.5, rel=1e-6)


def test_too_short_a_run_is_inconclusive_with_the_duration_that_decides():
    t = _t(10.0)
    c = judge_convergence(t, np.exp(-0.5 * t), floor=FLOOR, rate=0.5)
    assert c.verdict is Verdict.INCONCLUSIVE
    # e(10) = e^-5 must fall to 1e-3: t = ln(1000)/0.5 = 13.8 s, with the 1.2 margin and rounding 20 s
    assert c.needed == 20.0 and "run about 20 s" in c.decide
    longer = _t(c.needed)
    assert judge_convergence(longer, np.exp(-0.5 * longer), floor=FLOOR, rate=0.5).verdict is Verdict.PASS


def test_slower_than_predicted_contradicts_the_rate():
    t = _t(40.0)
    c = judge_convergence(t, np.exp(-0.1 * t), floor=FLOOR, rate=0.5)
    assert c.verdict is Verdict.FAIL and "slower than the predicted rate" in c.reason


def test_oscillating_decay_with_a_defective_root_stays_within_the_envelope():
    # t e^{-rt} |cos(3t)|: a double rightmost root and an oscillation; the envelope allows t^{m-1}
    t = _t(30.0, 6001)
    e = (1 + t) * np.exp(-0.4 * t) * (0.5 + 0.5 * np.abs(np.cos(3 * t)))
    assert judge_convergence(t, e, floor=FLOOR, rate=0.4, multiplicity=2).verdict is not Verdict.FAIL


def test_settling_on_a_different_value_fails():
    # the agents stopped moving but sit 0.2 away from the predicted velocity
    t = _t(60.0)
    e = 0.2 + np.exp(-0.8 * t)
    c = judge_convergence(t, e, floor=FLOOR, settled_scale=1e-12)
    assert c.verdict is Verdict.FAIL and "settled" in c.reason


def test_settling_is_no_contradiction_where_the_predicted_rate_is_as_slow():
    # a grounded root at -5.2e-7 /s: over the last quarter of a 2000 s run the error, 68, decays by
    # 0.018 at that rate, below the level 0.068, exactly as settled signals would; the run is too
    # short to tell (it said FAIL), while at a rate that would have moved it the plateau still fails
    t = _t(2000.0)
    e = 68.0 * np.exp(-5.2e-7 * t)
    c = judge_convergence(t, e, floor=FLOOR, rate=5.2e-7, settled_scale=0.018)
    assert c.verdict is Verdict.INCONCLUSIVE and "too slow" in c.reason
    # the duration that decides, at the predicted rate: 1.2 ln(e_end / level) / 5.2e-7 s after t_end
    assert c.needed == pytest.approx(2000.0 + 1.2 * np.log(c.error_end / c.level) / 5.2e-7, abs=10.0)
    assert c.needed > 1e7
    assert c.decide == f"run about {c.needed:.3g} s"
    c = judge_convergence(t, e, floor=FLOOR, rate=5e-3, settled_scale=0.018)
    assert c.verdict is Verdict.FAIL and "settled" in c.reason


def test_growth_fails_and_divergence_fails():
    t = _t(20.0)
    assert judge_convergence(t, 0.1 * np.exp(0.3 * t), floor=FLOOR).verdict is Verdict.FAIL
    c = judge_convergence(t, np.zeros_like(t), floor=FLOOR, diverged="agent 3, q = 1e9 at t = 2 s")
    assert c.verdict is Verdict.FAIL and "diverged" in c.reason


def test_adaptive_loop_without_a_rate():
    t = _t(40.0)
    wobble = 5e-4 * (1 + 0.5 * np.sin(t))
    start = np.exp(-t) + wobble                          # a fast transient, then an oscillating tail
    assert judge_convergence(t, start, floor=FLOOR).verdict is Verdict.PASS
    stuck = np.exp(-t) + 10 * wobble                     # 5e-3, three orders not reached, not decaying
    c = judge_convergence(t, stuck, floor=FLOOR)
    assert c.verdict is Verdict.INCONCLUSIVE and "run longer" in c.decide
    # still moving (settled_scale above the level): not a contradiction, however slow
    c = judge_convergence(t, stuck, floor=FLOOR, settled_scale=1e-2)
    assert c.verdict is Verdict.INCONCLUSIVE


def test_floor_and_duration_helpers():
    f = numerical_floor(2.0, 10_000, mode="sampled", step=0.005, fastest=None, initial=1.0)
    assert f == pytest.approx(1e3 * np.finfo(float).eps * 2.0 * 100.0)
    g = numerical_floor(2.0, 10_000, mode="continuous", step=0.01, fastest=50.0, initial=1.0)
    assert g == pytest.approx(f + 0.5 ** 4)
    assert needed_duration(40.0, 1e-3, 1e-4, None) is None
    assert needed_duration(40.0, 1e-5, 1e-4, 0.3) is None
