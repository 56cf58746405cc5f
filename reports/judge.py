"""Verdicts on convergence claims from a finite run: PASS, FAIL or INCONCLUSIVE, and why.

A time-domain claim of the paper says an error e(t) >= 0 tends to 0 (v_i - v̄, q̇_i - v̄,
q_i - q_j). A finite run cannot prove a limit, but it can contradict one, support it, or fall
short of deciding. The rules, for a recorded e(t) on [0, t_end]:

* **scale** e_0: the largest error over the run's first tenth (errors can grow at first while
  the delayed links fill), and the **numerical floor** f of the run: accumulated roundoff
  ``FLOOR_EPS eps S sqrt(steps)`` for signals of size S, plus, in continuous mode, the RK4 global
  error ``(h |lambda|_max)^4 e_0`` of the fastest mode the analysis lists.
* the **decision level** L = max(10 f, RELATIVE_LEVEL e_0): the error has fallen three orders of
  magnitude below its initial size, or to the floor.
* **FAIL** only when the run contradicts the claim: it diverged; the error grew tenfold over the
  run; the signals settled (over the run's last quarter they changed by less than L) while the
  error stays far above L (they reached a value other than the predicted one), unless a linear
  loop's predicted rate r is so slow that decaying at it would change the error by less than L
  over that quarter too (e_end (e^{r t_end / 4} - 1) <= L: the run cannot tell); or, for a
  linear loop with a predicted rate r, the error left the predicted envelope
  A e^{-r t} (1 + r t)^{m-1} + f (A measured on the first half of the tail, m the multiplicity of
  the rightmost root) by more than ENVELOPE_SLACK while above L.
* **PASS** when e(t_end) <= L and nothing above holds.
* **INCONCLUSIVE** otherwise: the error is still decaying but has not reached L; the verdict says
  how long a run would decide, from the predicted rate (linear loops, however long that is) or
  the rate fitted to the run's tail (the adaptive loop, whose transient the linear analysis does
  not predict; up to MAX_EXTRAPOLATION times the run).
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from delaycons.analysis.claims import Verdict

__all__ = ["ENVELOPE_SLACK", "FLOOR_EPS", "RELATIVE_LEVEL", "Convergence", "judge_convergence",
           "numerical_floor", "needed_duration"]

#: The decision level relative to the initial error (three orders of magnitude).
RELATIVE_LEVEL = 1e-3
#: Multiple of eps * S * sqrt(steps) taken as the roundoff floor of a run.
FLOOR_EPS = 1e3
#: How far above the predicted envelope a linear loop's error may go before it contradicts the rate.
ENVELOPE_SLACK = 10.0
#: Growth of the error over the run (end against start) that contradicts convergence.
GROWTH_LIMIT = 10.0
#: An INCONCLUSIVE verdict names a duration only up to this many times the run's (a tail rate
#: measured on one run says little about a hundred times longer).
MAX_EXTRAPOLATION = 20.0


def numerical_floor(scale: float, steps: int, *, mode: str, step: float, fastest: float | None,
                    initial: float) -> float:
    """The smallest error a run can resolve (see the module docstring).

    Parameters
    ----------
    scale : float
        Size of the signals whose difference is the error (e.g. max |q(t_end)| for positions).
    steps : int
        Time steps of the run.
    mode : {"sampled", "continuous"}
    step : float
        h (s).
    fastest : float or None
        |lambda| of the fastest mode the analysis lists (continuous mode's RK4 error), or None.
    initial : float
        e_0, the initial size of the error.
    """
    eps = np.finfo(float).eps
    floor = FLOOR_EPS * eps * max(1.0, float(scale)) * math.sqrt(max(int(steps), 1))
    if mode == "continuous" and fastest is not None and np.isfinite(fastest):
        floor += (step * float(fastest)) ** 4 * float(initial)
    return float(floor)


def needed_duration(t_end: float, error_end: float, level: float, rate: float | None) -> float | None:
    """Time a run needs so that error_end e^{-rate (t - t_end)} reaches level, rounded up to 10 s."""
    if rate is None or not np.isfinite(rate) or rate <= 0 or error_end <= level:
        return None
    extra = 1.2 * math.log(error_end / level) / rate
    return float(10.0 * math.ceil((t_end + extra) / 10.0))


@dataclass(frozen=True)
class Convergence:
    """What one recorded error signal shows about its claim.

    Attributes
    ----------
    verdict : Verdict
    reason : str
        One sentence: why this verdict.
    decide : str
        For INCONCLUSIVE: what would decide it ("run about 140 s"); empty otherwise.
    error_start, error_end : float
        e_0 (the scale) and e(t_end).
    floor, level : float
        The numerical floor f and the decision level L.
    rate_predicted : float or None
        r of the linear analysis (error ~ e^{-r t}), None for the adaptive loop.
    rate_fitted : float or None
        Rate of a log-linear fit of the run's tail above the floor (positive: decaying).
    needed : float or None
        The duration (s) that would decide an INCONCLUSIVE claim, when it can be estimated.
    """

    verdict: Verdict
    reason: str
    decide: str
    error_start: float
    error_end: float
    floor: float
    level: float
    rate_predicted: float | None
    rate_fitted: float | None
    needed: float | None


def _fit_rate(t: np.ndarray, e: np.ndarray, floor: float) -> float | None:
    """Decay rate (positive when decaying) fitted to log e over the last half of the run,
    stopping where e reaches 10x the floor (below it only roundoff is left)."""
    half = np.flatnonzero(t >= 0.5 * t[-1])
    if half.size < 4:
        return None
    above = e[half] > 10.0 * floor
    stop = np.flatnonzero(~above)
    sel = half[: stop[0]] if stop.size else half
    if sel.size < 4 or t[sel[-1]] - t[sel[0]] <= 0:
        return None
    slope = np.polyfit(t[sel], np.log(e[sel]), 1)[0]
    return float(-slope)


def judge_convergence(t, error, *, floor: float, rate: float | None = None, multiplicity: int = 1,
                      settled_scale: float | None = None, diverged: str | None = None,
                      relative_level: float = RELATIVE_LEVEL) -> Convergence:
    """The verdict on "error(t) -> 0" from a run (rules in the module docstring).

    Parameters
    ----------
    t : (T,) array
        Recorded times (s), increasing, t[0] = 0.
    error : (T,) array
        e(t) >= 0.
    floor : float
        The run's numerical floor (:func:`numerical_floor`).
    rate : float, optional
        Predicted decay rate r > 0 of a linear loop (error ~ e^{-r t}); None for the adaptive loop.
    multiplicity : int
        Multiplicity of the rightmost root (a defective m-fold root decays like t^{m-1} e^{-rt}).
    settled_scale : float, optional
        Size of the change of the signals over the run's last quarter; the signals count as
        settled when it is below the decision level (then an error far above it is a limit other
        than the predicted one, unless ``rate`` is too slow to move it by the level either).
    diverged : str, optional
        The run stopped with a divergence (its message): FAIL.
    """
    t = np.asarray(t, dtype=float)
    e = np.abs(np.asarray(error, dtype=float))
    if diverged:
        return Convergence(Verdict.FAIL, f"the run diverged: {diverged}", "", float("nan"), float("nan"),
                           floor, float("nan"), rate, None, None)
    if t.size < 2 or not np.all(np.isfinite(e)):
        return Convergence(Verdict.FAIL, "the error is not finite", "", float("nan"), float("nan"),
                           floor, float("nan"), rate, None, None)
    t_end = float(t[-1])
    early = t <= max(0.1 * t_end, t[1])
    e0 = float(np.max(e[early]))
    e_end = float(e[-1])
    level = max(10.0 * floor, relative_level * e0)
    fitted = _fit_rate(t, e, floor)

    def result(verdict, reason, decide="", needed=None):
        return Convergence(verdict, reason, decide, e0, e_end, floor, level, rate, fitted, needed)

    if e_end > GROWTH_LIMIT * max(e0, level):
        return result(Verdict.FAIL, f"the error grew from {e0:.2e} to {e_end:.2e} over the run")
    # a linear loop whose predicted rate would itself move the error by less than the level over
    # the last quarter looks settled while it decays as predicted: that is a run too short to
    # tell, not a contradiction (a grounded root at -5e-7 /s: 68 -> 68 - 0.018 over 500 s)
    still = rate is not None and rate > 0 and e_end * math.expm1(0.25 * t_end * rate) <= level
    if settled_scale is not None and settled_scale <= level and e_end > 10.0 * level and not still:
        return result(Verdict.FAIL, f"the signals settled (they changed by {settled_scale:.1e} over the last "
                                    f"quarter of the run) {e_end:.2e} away from the prediction")
    if rate is not None and rate > 0 and e_end > level:
        t_a = 0.25 * t_end
        t_b = 0.5 * (t_a + t_end)
        first = (t >= t_a) & (t <= t_b)
        later = (t > t_b) & (e > 10.0 * floor)
        if np.count_nonzero(first) >= 2 and np.any(later):
            growth = (1.0 + rate * (t - t_a)) ** (max(int(multiplicity), 1) - 1)
            amplitude = float(np.max(e[first] * np.exp(rate * (t[first] - t_a)) / growth[first]))
            envelope = amplitude * np.exp(-rate * (t - t_a)) * growth + floor
            excess = e[later] / envelope[later]
            if float(np.max(excess)) > ENVELOPE_SLACK:
                return result(Verdict.FAIL, f"the error decays slower than the predicted rate {rate:.4g}/s "
                                            f"(fitted {fitted if fitted is not None else float('nan'):.4g}/s; "
                                            f"{float(np.max(excess)):.3g}x above the envelope)")
    if e_end <= level:
        return result(Verdict.PASS, f"the error fell from {e0:.2e} to {e_end:.2e} <= {level:.2e}")
    estimate = rate if rate is not None else fitted
    needed = needed_duration(t_end, e_end, level, estimate)
    if needed is not None and needed <= MAX_EXTRAPOLATION * t_end:
        return result(Verdict.INCONCLUSIVE, f"still decaying ({e_end:.2e} > {level:.2e} at t_end = {t_end:g} s)",
                      f"run about {needed:g} s", needed)
    if needed is not None and rate is not None:
        # the linear analysis' rate, not one fitted to this run's tail: its duration stands
        return result(Verdict.INCONCLUSIVE, f"{e_end:.2e} > {level:.2e} at t_end = {t_end:g} s: the predicted rate "
                                            f"{rate:.3g}/s is far too slow for this run",
                      f"run about {needed:.3g} s", needed)
    return result(Verdict.INCONCLUSIVE, f"{e_end:.2e} > {level:.2e} at t_end = {t_end:g} s and not yet decaying "
                                        "at a measurable rate", f"run longer (about {2 * t_end:g} s) to decide")
