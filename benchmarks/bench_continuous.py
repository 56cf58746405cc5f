"""Speed of continuous mode (classical RK4 on the closed-loop delay equation) on large sparse
networks of double integrators under Remark 3's law, and against JiTCDDE at equal accuracy.

The networks: ``analysis.generators.random_digraph(n, degree=5)`` (each agent receives from 5
random agents and its ring predecessor, ~6 links each), w, b ~ U(0.5, 2), distinct delays
~ U(0.2, 1.0) s, dof 1, k = 1, 50 s, every link's history the sender's value at t = 0
("constant"). The constant history is used because JiTCDDE's past is one cubic Hermite spline,
which can hold a constant past but not the zero history's jump at t = 0: with it both solve
the same delay equation.

Accuracy: every final state (q, q̇, v of every agent) is compared, in the max norm, with ours
at a step 4 times below the smallest step timed (fourth order: its error is ~250 times smaller;
the output prints the observed order). JiTCDDE's initial kinks are left to its adaptive error control (its
``step_on_discontinuities`` would step on all several hundred distinct delays); its errors
are measured the same way. "Equal accuracy" pairs each JiTCDDE tolerance with our largest step
whose error is not larger.

JiTCDDE is an optional reference (``pip install 'delaycons[bench]'``); without it that part is
skipped with one line. Every timing is the best of --repeat runs; compile time is apart.

Run: python benchmarks/bench_continuous.py [--agents 10000] [--sizes 100 200] [--repeat 3]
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
#: our steps (s) on the head-to-head networks, and their reference step (4x below the smallest)
STEPS = (0.1, 0.05, 0.025, 0.0125)
REFERENCE_STEP = 0.003125
#: the same on the large network
LARGE_STEPS = (0.1, 0.05)
LARGE_REFERENCE_STEP = 0.0125
TOLERANCES = (1e-4, 1e-5, 1e-6)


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


def ours(sc: Scenario, h: float, repeat: int):
    return best_of(lambda: final_state(simulate(sc, sample_period=h, record_every=10**9)), repeat)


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


def jitcdde_run(dde, sc: Scenario, rtol: float) -> np.ndarray:
    """Integrate from the constant past x(0) to the duration at rtol = atol (states are O(1))."""
    x0 = np.stack([sc.q0[:, 0], sc.qdot0[:, 0], sc.qdot0[:, 0]], axis=1).ravel()
    dde.purge_past()
    dde.reset_integrator()
    dde.constant_past(x0, time=0.0)
    dde.set_integration_parameters(rtol=rtol, atol=rtol)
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
def large_network(n: int, repeat: int) -> None:
    sc = scenario(n)
    print(f"{n:,} double integrators, {sc.network.num_edges:,} links ({sc.network.num_edges / n:.1f} per agent), "
          f"{DURATION:g} s continuous:")
    t_ref, ref = ours(sc, LARGE_REFERENCE_STEP, 1)
    errors = {}
    for h in LARGE_STEPS:
        t, x = ours(sc, h, repeat)
        errors[h] = float(np.abs(x - ref).max())
        print(f"  h = {h:g} s: {t:.2f} s ({1e3 * t / round(DURATION / h):.1f} ms/step), max error {errors[h]:.1e} "
              f"against h = {LARGE_REFERENCE_STEP:g} s (|x| <= {np.abs(ref).max():.2f})")
    hs = sorted(errors, reverse=True)
    print(f"  observed order {math.log2(errors[hs[0]] / errors[hs[1]]):.2f} (h {hs[0]:g} -> {hs[1]:g}); "
          f"the reference run took {t_ref:.1f} s")


def head_to_head(sizes, repeat: int, jit_repeat: int) -> list[tuple[int, float]]:
    try:
        import jitcdde  # noqa: F401
    except ImportError:
        print("JiTCDDE not installed: skipped (pip install 'delaycons[bench]')")
        return []
    print(f"against JiTCDDE (adaptive Bogacki-Shampine, compiled C) on smaller networks of the same family, "
          f"{DURATION:g} s; errors against ours at h = {REFERENCE_STEP:g} s:")
    rates = []
    for n in sizes:
        sc = scenario(n)
        _, ref = ours(sc, REFERENCE_STEP, 1)
        mine = {}
        for h in STEPS:
            t, x = ours(sc, h, repeat)
            mine[h] = (t, float(np.abs(x - ref).max()))
        dde, t_compile = in_large_stack(lambda: jitcdde_model(sc))
        print(f"  n = {n} ({sc.network.num_edges} links): JiTCDDE code generation and compilation {t_compile:.1f} s "
              "(not counted below)")
        for h, (t, err) in mine.items():
            print(f"    ours    h = {h:<6g}      {t:8.3f} s   error {err:.1e}")
        for rtol in TOLERANCES:
            t, x = best_of(lambda: in_large_stack(lambda: jitcdde_run(dde, sc, rtol)), jit_repeat)
            err = float(np.abs(x - ref).max())
            fits = [h for h, (_, e) in mine.items() if e <= err]
            if fits:
                h = max(fits)
                pair = (f"as accurate: ours at h = {h:g} s ({mine[h][1]:.1e}); JiTCDDE / ours = "
                        f"{t / mine[h][0]:.1f}")
            else:
                pair = "no step of ours here is as accurate"
            print(f"    JiTCDDE rtol = {rtol:<6g} {t:8.3f} s   error {err:.1e}   {pair}")
            if rtol == TOLERANCES[1]:
                rates.append((n, t))
    return rates


def extrapolate(rates, n: int) -> None:
    if len(rates) < 2:
        return
    (n0, t0), (n1, t1) = rates[-2], rates[-1]
    slope = math.log(t1 / t0) / math.log(n1 / n0)
    print(f"  JiTCDDE's time at rtol = {TOLERANCES[1]:g} grows as n^{slope:.2f} from n = {n0} to {n1} (each delayed "
          "read copies an anchor of the whole state); extrapolated to n = "
          f"{n:,}: ~{t1 * (n / n1) ** slope:.0f} s, NOT MEASURED (not run: too long to compile and integrate)")


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--agents", type=int, default=10000)
    parser.add_argument("--sizes", type=int, nargs="*", default=[100, 200])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--jit-repeat", type=int, default=3)
    args = parser.parse_args()
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores; "
          f"best of {args.repeat} (JiTCDDE {args.jit_repeat})")
    large_network(args.agents, args.repeat)
    rates = head_to_head(args.sizes, args.repeat, args.jit_repeat)
    extrapolate(rates, args.agents)
    load = os.getloadavg()
    print(f"load average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


if __name__ == "__main__":
    main()
