"""Speed of continuous mode (classical RK4 on the closed-loop delay equation) on large sparse
networks of double integrators under Remark 3's law, and against JiTCDDE at equal accuracy.

The networks: ``analysis.generators.random_digraph(n, degree=5)`` (each agent receives from 5
random agents and its ring predecessor, ~6 links each), w, b ~ U(0.5, 2), distinct delays
~ U(0.2, 1.0) s, dof 1, k = 1, 50 s, every link's history the sender's value at t = 0
("constant"). The constant history is used because JiTCDDE's past is one cubic Hermite spline,
which can hold a constant past but not the zero history's jump at t = 0: with it both solve
the same delay equation.

Accuracy: every final state (q, q̇, v of every agent) is compared, in the max norm, with ours
at a smaller step (4 times below the smallest step timed on the head-to-head networks, 0.00625 s
on the large one; fourth order: its error is 60 to 250 times smaller, and the large network's
output prints its estimate and the observed order). JiTCDDE's initial kinks are left to its adaptive error
control (its ``step_on_discontinuities`` would step on all several hundred distinct delays); its
errors are measured the same way. JiTCDDE runs at rtol = atol = 1e-4 and at its own defaults
(rtol = 1e-5, atol = 1e-10). "Equal accuracy" pairs each JiTCDDE setting with our largest step
whose error is not larger.

The 10,000-agent network is timed at the steps whose error matches what JiTCDDE reached on the
largest network it was run on (each chosen from the observed order, then measured), and at each
such step once more with ``breakpoint_order=1`` (steps split at input breakpoints of order <= 1
only: third order, an option of ``simulate``), with its error printed beside it. JiTCDDE
itself is not run there: its code generation and compilation and its integration both grow
faster than n (measured on the head-to-head sizes and printed); the extrapolated time is
printed, marked as such.

JiTCDDE is an optional reference (``pip install 'delaycons[bench]'``); without it that part is
skipped with one line. Every timing is the best of --repeat runs (--jit-repeat for JiTCDDE);
compile time is apart.

Run: python benchmarks/bench_continuous.py [--agents 10000] [--sizes 200 500] [--repeat 3] [--affordable 600]
"""
from __future__ import annotations

import argparse
import math
import os
import threading
import time

import numpy as np

from delaycons.analysis.generators import random_digraph
from delaycons.simulation import DoubleIntegrator, Scenario, SimulationSettings, simulate

DURATION = 50.0
DEGREE = 5
DELAYS = (0.2, 1.0)
#: our steps (s) on the head-to-head networks (the smallest to match JiTCDDE's defaults, ~1e-7), and
#: their reference step (4x below the smallest)
STEPS = (0.1, 0.05, 0.025, 0.0125, 0.00625)
REFERENCE_STEP = 0.0015625
#: the same on the large network (the two steps give the observed order)
LARGE_STEPS = (0.1, 0.05)
LARGE_REFERENCE_STEP = 0.00625          # error ~1e-8: below the targets of JiTCDDE's defaults
#: JiTCDDE's (rtol, atol): equal tolerances, and its defaults (set_integration_parameters)
TOLERANCES = ((1e-4, 1e-4), (1e-5, 1e-10))
#: the longest (s) JiTCDDE may take at one setting and size by default (--affordable): its repeats
#: are cut to fit, and a run predicted longer than this is not started
AFFORDABLE = 600.0


def scenario(n: int, seed: int = 0) -> Scenario:
    rng = np.random.default_rng(seed)
    net = random_digraph(n, degree=DEGREE, delay=DELAYS, dof=1, rng=rng, name=f"random-{n}")
    return Scenario(network=net, models=(DoubleIntegrator(),) * n, q0=rng.uniform(-1, 1, (n, 1)),
                    qdot0=rng.uniform(-1, 1, (n, 1)), name=f"random-{n}",
                    simulation=SimulationSettings(duration=DURATION, sample_period=0.05, mode="continuous",
                                                  history="constant"))


def final_state(result) -> np.ndarray:
    """(3 n,) q_1, q̇_1, v_1, q_2, ... at the end (JiTCDDE's order of the state)."""
    return np.stack([result.q[-1, :, 0], result.qdot[-1, :, 0], result.v[-1, :, 0]], axis=1).ravel()


def best_of(fn, repeat: int):
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def best_within(fn, repeat: int, budget: float):
    """best_of, stopping early when one more run would take the total past ``budget`` (s);
    returns (best time, last output, runs made)."""
    best, out, spent, runs = math.inf, None, 0.0, 0
    while runs < repeat:
        t0 = time.perf_counter()
        out = fn()
        took = time.perf_counter() - t0
        best, spent, runs = min(best, took), spent + took, runs + 1
        if spent + took > budget:
            break
    return best, out, runs


def ours(sc: Scenario, h: float, repeat: int, breakpoint_order=None):
    return best_of(lambda: final_state(simulate(sc, sample_period=h, record_every=10**9,
                                                breakpoint_order=breakpoint_order)), repeat)


# ---------------------------------------------------------------------- JiTCDDE
def jitcdde_model(sc: Scenario):
    """The same delay equation for JiTCDDE, written from eqs. (4), (6) and Remark 3 link by link:

        v̇_i = sum_j b_ij v_j(t - T_ij) - d_b,i v_i
        q̇_r,i = D_T,i v_i - d_w,i q_i + sum_j w_ij q_j(t - T_ij)
        q̈_i = D_T,i v̇_i - d_w,i q̇_i + sum_j w_ij q̇_j(t - T_ij) - k (q̇_i - q̇_r,i)

    State order q_1, q̇_1, v_1, q_2, ...; returns (compiled integrator, compile time in s)."""
    from jitcdde import jitcdde, t, y

    net, k = sc.network, sc.controller.k
    n = net.n
    to, frm = net.to.tolist(), net.frm.tolist()
    w, b, delay = net.w.tolist(), net.b.tolist(), net.delay.tolist()
    d_w = np.bincount(net.to, weights=net.w, minlength=n).tolist()
    d_b = np.bincount(net.to, weights=net.b, minlength=n).tolist()
    d_t = (1.0 + np.bincount(net.to, weights=net.w * net.delay, minlength=n)).tolist()
    received = [[] for _ in range(n)]
    for e, i in enumerate(to):
        received[i].append(e)

    def rhs():
        for i in range(n):
            sq = sum(w[e] * y(3 * frm[e], t - delay[e]) for e in received[i])
            su = sum(w[e] * y(3 * frm[e] + 1, t - delay[e]) for e in received[i])
            sv = sum(b[e] * y(3 * frm[e] + 2, t - delay[e]) for e in received[i])
            q, u, v = y(3 * i), y(3 * i + 1), y(3 * i + 2)
            vdot = sv - d_b[i] * v
            qr_d = d_t[i] * v - d_w[i] * q + sq
            qr_dd = d_t[i] * vdot - d_w[i] * u + su
            yield u
            yield qr_dd - k * (u - qr_d)
            yield vdot

    t0 = time.perf_counter()
    dde = jitcdde(rhs, n=3 * n, max_delay=max(delay), verbose=False)
    dde.compile_C(simplify=False, do_cse=False, verbose=False)
    return dde, time.perf_counter() - t0


def jitcdde_run(dde, sc: Scenario, rtol: float, atol: float) -> np.ndarray:
    """Integrate from the constant past x(0) to the duration at the given tolerances."""
    x0 = np.stack([sc.q0[:, 0], sc.qdot0[:, 0], sc.qdot0[:, 0]], axis=1).ravel()
    dde.purge_past()
    dde.reset_integrator()
    dde.constant_past(x0, time=0.0)
    dde.set_integration_parameters(rtol=rtol, atol=atol)
    dde.initial_discontinuities_handled = True        # left to the adaptive error control (see above)
    return dde.integrate(DURATION)


def in_large_stack(fn):
    """Run fn in a thread with a 512 MiB stack: JiTCDDE's generated code keeps anchors of the
    whole state on the stack (8 MiB overflows from a few hundred agents on)."""
    box = {}

    def target():
        try:
            box["out"] = fn()
        except BaseException as exc:               # re-raised in the caller
            box["error"] = exc

    old = threading.stack_size(512 * 2**20)
    try:
        th = threading.Thread(target=target)
        th.start()
        th.join()
    finally:
        threading.stack_size(old)
    if "error" in box:
        raise box["error"]
    return box["out"]


# ---------------------------------------------------------------------- parts
def head_to_head(sizes, repeat: int, jit_repeat: int, affordable: float) -> dict:
    """JiTCDDE against ours on each size; returns {n: {"compile": s, setting: (time, error)}},
    with only the settings that ran at that size."""
    try:
        import jitcdde  # noqa: F401
    except ImportError:
        print("JiTCDDE not installed: skipped (pip install 'delaycons[bench]')")
        return {}
    print(f"against JiTCDDE (adaptive Bogacki-Shampine, compiled C) on networks of the same family, "
          f"{DURATION:g} s; errors against ours at h = {REFERENCE_STEP:g} s:")
    found = {}
    for n in sizes:
        sc = scenario(n)
        _, ref = ours(sc, REFERENCE_STEP, 1)
        mine = {}
        for h in STEPS:
            t, x = ours(sc, h, repeat)
            mine[h] = (t, float(np.abs(x - ref).max()))
        dde, t_compile = in_large_stack(lambda: jitcdde_model(sc))
        found[n] = {"compile": t_compile}
        print(f"  n = {n} ({sc.network.num_edges} links): JiTCDDE code generation and compilation {t_compile:.1f} s "
              "(not counted below)")
        for h, (t, err) in mine.items():
            print(f"    ours    h = {h:<6g}                   {t:8.3f} s   error {err:.1e}")
        for rtol, atol in TOLERANCES:
            setting = (rtol, atol)
            label = f"    JiTCDDE rtol = {rtol:<6g} atol = {atol:<6g}"
            guess = predicted(found, setting, n)
            runs = jit_repeat
            if guess is not None:
                if guess[0] > affordable:
                    print(f"{label} NOT RUN: one run predicted ~{guess[0]:.0f} s ({guess[1]}), more than the "
                          f"{affordable:.0f} s allowed")
                    continue
                runs = max(1, min(jit_repeat, int(affordable // guess[0])))
            t, x, runs = best_within(lambda: in_large_stack(lambda: jitcdde_run(dde, sc, rtol, atol)), runs,
                                     affordable)
            err = float(np.abs(x - ref).max())
            found[n][setting] = (t, err)
            fits = [h for h, (_, e) in mine.items() if e <= err]
            if fits:
                h = max(fits)
                pair = (f"as accurate: ours at h = {h:g} s ({mine[h][1]:.1e}); JiTCDDE / ours = "
                        f"{t / mine[h][0]:.1f}")
            else:
                pair = "no step of ours here is as accurate"
            best = f"best of {runs}" + (f" (of {jit_repeat} wanted: {affordable:.0f} s allowed)" if runs < jit_repeat else "")
            print(f"{label} {t:8.3f} s   error {err:.1e}   {pair}; {best}")
    return found


#: growth exponent assumed for a JiTCDDE cost measured at one size only (measured between 20 and
#: 500 agents: n^1.8 to n^3.6 for its runs; at its defaults 57 s on 200 agents became 991 s on 500,
#: n^3.1, where n^2 had predicted 357 s)
ASSUMED_GROWTH = 3.0


def growth(found: dict, key) -> tuple[float, float, int, int | None] | None:
    """(exponent, value at the largest size, that size, the size before) of a JiTCDDE cost
    (``"compile"`` or a setting's run time) over the sizes where it was measured; the exponent
    is :data:`ASSUMED_GROWTH` (and the size before None) with one size."""
    sizes = sorted(m for m in found if key in found[m])
    if not sizes:
        return None
    value = (lambda m: found[m][key] if key == "compile" else found[m][key][0])   # noqa: E731
    if len(sizes) == 1:
        return ASSUMED_GROWTH, value(sizes[0]), sizes[0], None
    n0, n1 = sizes[-2], sizes[-1]
    return math.log(value(n1) / value(n0)) / math.log(n1 / n0), value(n1), n1, n0


def predicted(found: dict, key, n: int) -> tuple[float, str] | None:
    """JiTCDDE's predicted cost on n agents from its growth, and how it was predicted."""
    fit = growth(found, key)
    if fit is None:
        return None
    p, value, n1, n0 = fit
    how = (f"n^{p:.2f} as measured from n = {n0} to {n1}" if n0 is not None
           else f"n^{p:g} assumed from n = {n1}")
    return value * (n / n1) ** p, how


def large_network(n: int, repeat: int, found: dict, affordable: float) -> None:
    sc = scenario(n)
    print(f"{n:,} double integrators, {sc.network.num_edges:,} links ({sc.network.num_edges / n:.1f} per agent), "
          f"{DURATION:g} s continuous:")
    t_ref, ref = ours(sc, LARGE_REFERENCE_STEP, 1)
    errors, times = {}, {}

    def run(h):
        t, x = ours(sc, h, repeat)
        errors[h], times[h] = float(np.abs(x - ref).max()), t
        print(f"  h = {h:g} s: {t:.2f} s ({1e3 * t / round(DURATION / h):.1f} ms/step), max error {errors[h]:.1e} "
              f"against h = {LARGE_REFERENCE_STEP:g} s (|x| <= {np.abs(ref).max():.2f})")

    for h in LARGE_STEPS:
        run(h)
    hs = sorted(errors, reverse=True)
    order = math.log(errors[hs[0]] / errors[hs[1]]) / math.log(hs[0] / hs[1])
    ref_error = errors[hs[1]] * (LARGE_REFERENCE_STEP / hs[1]) ** order
    print(f"  observed order {order:.2f} (h {hs[0]:g} -> {hs[1]:g}); the reference run took {t_ref:.1f} s, its own "
          f"error ~{ref_error:.0e} by that order")
    if not found:
        return
    for setting in TOLERANCES:
        where = [m for m in found if setting in found[m]]
        if not where:
            continue
        largest = max(where)
        target = found[largest][setting][1]
        # the largest step on the grid of whole steps per second whose predicted error is below the target
        h_pred = hs[1] * (target / errors[hs[1]]) ** (1.0 / order)
        h = 1.0 / math.ceil(1.0 / min(h_pred, hs[0]))
        while True:
            if h not in errors:
                run(h)
            if errors[h] <= target:
                break
            h = 1.0 / math.ceil(1.15 / h)            # 15% more steps
        caveat = (f"; the reference's own error ~{ref_error:.0e} is not far below it" if target < 5 * ref_error
                  else "")
        print(f"  as accurate as JiTCDDE at rtol = {setting[0]:g}, atol = {setting[1]:g} on n = {largest} "
              f"({target:.1e}): ours at h = {h:.4g} s, {times[h]:.2f} s (error {errors[h]:.1e}{caveat})")
        # the same step splitting only at breakpoints of order <= 1 (third order: an option, not the default)
        t1, x1 = ours(sc, h, repeat, breakpoint_order=1)
        print(f"    the same step with breakpoint_order=1: {t1:.2f} s (error {float(np.abs(x1 - ref).max()):.1e})")
    cost = [predicted(found, key, n) for key in ("compile", TOLERANCES[0])]
    if all(c is not None for c in cost):
        (t_compile, how_compile), (t_run, how_run) = cost
        verdict = (f"beyond the {affordable:.0f} s allowed" if t_compile + t_run > affordable
                   else f"within the {affordable:.0f} s allowed: rerun with --sizes ... {n}")
        print(f"  JiTCDDE on this network: NOT RUN. Its code generation and compilation grow as {how_compile}, "
              f"its integration at rtol = {TOLERANCES[0][0]:g} as {how_run}; extrapolated to n = {n:,}: "
              f"~{t_compile:.0f} s to compile and ~{t_run:.0f} s per run, {verdict}. The ratios are those measured "
              "above, at the largest sizes run.")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=10000)
    parser.add_argument("--sizes", type=int, nargs="*", default=[200, 500])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--jit-repeat", type=int, default=3)
    parser.add_argument("--affordable", type=float, default=AFFORDABLE,
                        help="seconds JiTCDDE may take at one setting and size (default %(default)s)")
    args = parser.parse_args()
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores; "
          f"best of {args.repeat} (JiTCDDE {args.jit_repeat})")
    found = head_to_head(args.sizes, args.repeat, args.jit_repeat, args.affordable)
    large_network(args.agents, args.repeat, found, args.affordable)
    load = os.getloadavg()
    print(f"load average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


if __name__ == "__main__":
    main()
