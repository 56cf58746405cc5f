"""Speed of simulation.simulate: the paper scenario (40 s) and 1,000 arms on a sparse digraph,
against a straightforward per-agent Python loop of the same sampled scheme; then the same runs
on packet links (per-sample delays and losses, simulation.packets). The paper scenario and the
1,000 arms run the compiled arm step (simulation.native) when it is built, and are timed again
on the numpy kernels (DELAYCONS_NATIVE=0) in the same run.

Run: python benchmarks/bench_simulate.py
"""
from __future__ import annotations

import contextlib
import os
import time

import numpy as np

from delaycons.analysis.graph import check_network
from delaycons.analysis.network import Network
from delaycons.reports.load import builtin_path, load_scenario
from delaycons.reports.verify import compare
from delaycons.simulation import Scenario, SimulationSettings, native, simulate, standard_arms
from delaycons.simulation.channels import Channel, LinkChannels, UniformDelay


def random_network(n: int, extra: int, rng: np.random.Generator, h: float) -> Network:
    """Directed ring (spanning tree) plus ``extra`` random in-links per agent; delays multiples of h."""
    to = [np.arange(n)]
    frm = [(np.arange(n) - 1) % n]
    for _ in range(extra):
        to.append(np.arange(n))
        frm.append((np.arange(n) + rng.integers(2, n - 1, n)) % n)
    to, frm = np.concatenate(to), np.concatenate(frm)
    key = np.unique(to * n + frm)
    to, frm = key // n, key % n
    e = to.size
    delay = h * rng.integers(20, 100, e)
    return Network.from_arrays(n, np.asarray(to) + 1, np.asarray(frm) + 1, rng.uniform(0.1, 0.4, e), rng.uniform(0.2, 0.6, e), delay, dof=2)


def loop_reference(sc: Scenario, steps: int) -> np.ndarray:
    """The same sampled scheme written agent by agent and link by link (no vectorisation)."""
    net, h = sc.network, sc.simulation.sample_period
    n = net.n
    K, G = sc.controller.K, sc.controller.Gamma
    a = [mod.a for mod in sc.models]
    q, qd = sc.q0.astype(float).copy(), sc.qdot0.astype(float).copy()
    v, ah = qd.copy(), np.zeros((n, 4))
    lag = np.rint(net.delay / h).astype(int)
    hist = {"q": [], "qd": [], "v": []}
    links = [[] for _ in range(n)]
    for e in range(net.num_edges):
        links[net.to[e]].append((net.frm[e], net.w[e], net.b[e], net.delay[e], lag[e]))

    def accel(i, qi, qdi, tau):
        a1, a2, a3, a4 = a[i]
        c, s = np.cos(qi[1]), np.sin(qi[1])
        A, E = a3 * c + a4 * s, a3 * s - a4 * c
        M = np.array([[a1 + 2 * A, a2 + A], [a2 + A, a2]])
        Cq = np.array([-E * (2 * qdi[0] * qdi[1] + qdi[1] ** 2), E * qdi[0] ** 2])
        return np.linalg.solve(M, tau - Cq)

    for k in range(steps):
        hist["q"].append(q.copy()); hist["qd"].append(qd.copy()); hist["v"].append(v.copy())
        newv, newah = v.copy(), ah.copy()
        for i in range(n):
            sq, sqd, sv, dw, db, dt = np.zeros(2), np.zeros(2), np.zeros(2), 0.0, 0.0, 1.0
            for j, w, b, T, d in links[i]:
                if k - d >= 0:
                    sq += w * hist["q"][k - d][j]; sqd += w * hist["qd"][k - d][j]; sv += b * hist["v"][k - d][j]
                dw += w; db += b; dt += w * T
            vdot = sv - db * v[i]
            qr_d = dt * v[i] - dw * q[i] + sq
            qr_dd = dt * vdot - dw * qd[i] + sqd
            s_i = qd[i] - qr_d
            c, sn = np.cos(q[i, 1]), np.sin(q[i, 1])
            u, r = 2 * qr_dd[0] + qr_dd[1], qd[i, 1] * qr_d[0] + (qd[i, 0] + qd[i, 1]) * qr_d[1]
            Y = np.array([[qr_dd[0], qr_dd[1], c * u - sn * r, sn * u + c * r],
                          [0.0, qr_dd[0] + qr_dd[1], c * qr_dd[0] + sn * qd[i, 0] * qr_d[0],
                           sn * qr_dd[0] - c * qd[i, 0] * qr_d[0]]])
            tau = Y @ ah[i] - K * s_i
            newv[i] = v[i] + h * vdot
            newah[i] = ah[i] - h * G * (Y.T @ s_i)
            y = np.concatenate([q[i], qd[i]])
            f = lambda z: np.concatenate([z[2:], accel(i, z[:2], z[2:], tau)])
            k1 = f(y); k2 = f(y + h / 2 * k1); k3 = f(y + h / 2 * k2); k4 = f(y + h * k3)
            y = y + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
            q[i], qd[i] = y[:2], y[2:]
        v, ah = newv, newah
    return q


@contextlib.contextmanager
def numpy_kernels():
    """Runs inside use the numpy kernels, not the compiled arm step."""
    before = os.environ.get(native.NATIVE_VARIABLE)
    os.environ[native.NATIVE_VARIABLE] = "0"
    try:
        yield
    finally:
        if before is None:
            del os.environ[native.NATIVE_VARIABLE]
        else:
            os.environ[native.NATIVE_VARIABLE] = before


def timed(fn, repeat=3):
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t0)
    return best, out


def main():
    load = os.getloadavg()
    print(f"load average {load[0]:.2f} {load[1]:.2f} {load[2]:.2f} on {os.cpu_count()} cores; every timing the best of 3")
    print(f"compiled arm step (simulation.native): {'built' if native.available() else 'NOT available'}")
    paper = load_scenario(builtin_path("paper-leaderless"))  # the shipped scenario, as is
    t_paper, r = timed(lambda: simulate(paper))
    steps = int(round(40.0 / 0.005))
    error = compare(r, paper, check_network(paper.network, paper.qdot0)).velocity_error
    print(f"paper scenario (6 arms, 8 links), 40 s at 5 ms sampled: {t_paper:.3f} s "
          f"({1e6 * t_paper / steps:.1f} us/step); velocity error {error:.2e}")
    with numpy_kernels():
        t_numpy, r_numpy = timed(lambda: simulate(paper))
    print(f"  with the numpy kernels ({native.NATIVE_VARIABLE}=0): {t_numpy:.3f} s "
          f"({1e6 * t_numpy / steps:.1f} us/step); max |q| difference {np.abs(r.q - r_numpy.q).max():.1e}")
    short = 400
    t_loop, q_loop = timed(lambda: loop_reference(paper, short))
    r_short = simulate(paper, duration=short * 0.005)
    agree = np.abs(r_short.q[-1] - q_loop).max()  # (q after `short` steps)
    print(f"  per-agent Python loop: {t_loop * steps / short:.2f} s scaled to 40 s "
          f"(ratio {t_loop * steps / short / t_paper:.1f}x); max |q| difference after {short} steps {agree:.1e}")

    batch = [paper] * 16
    t_batch, _ = timed(lambda: simulate(batch))
    print(f"  a batch of 16 paper scenarios in one vectorised call: {t_batch:.2f} s "
          f"({t_batch / 16:.3f} s per scenario)")

    rng = np.random.default_rng(0)
    n, h = 1000, 0.005
    net = random_network(n, 4, rng, h)
    big = Scenario(network=net, models=standard_arms(rng.uniform(1.5, 2.5, n)),
                   q0=rng.uniform(-1, 1, (n, 2)), qdot0=rng.uniform(-1, 1, (n, 2)),
                   simulation=SimulationSettings(duration=10.0, sample_period=h), name="random-1000")
    t_big, r_big = timed(lambda: simulate(big, record_every=100))
    print(f"1,000 arms, {net.num_edges} links ({net.num_edges / n:.1f} in-links each), 10 s at 5 ms: "
          f"{t_big:.2f} s ({1e3 * t_big / 2000:.2f} ms/step)")
    with numpy_kernels():
        t_big_numpy, r_big_numpy = timed(lambda: simulate(big, record_every=100))
    print(f"  with the numpy kernels: {t_big_numpy:.2f} s; max |q| difference "
          f"{np.abs(r_big.q - r_big_numpy.q).max():.1e}")
    short = 20
    t_loop_b, _ = timed(lambda: loop_reference(big, short))
    print(f"  per-agent Python loop: {t_loop_b * 2000 / short:.0f} s scaled to 10 s "
          f"(ratio {t_loop_b * 2000 / short / t_big:.0f}x)")

    # packet links: the built-in real-links scenario, and the 1,000 arms with every link drawing
    # U(T/2, 3T/2) per sample and losing 10% of its samples (latest-sample receivers)
    real = load_scenario(builtin_path("real-links"))
    t_real, _ = timed(lambda: simulate(real))
    print(f"real-links (6 arms, 8 packet links), 40 s at 5 ms: {t_real:.3f} s ({1e6 * t_real / steps:.1f} us/step, "
          f"{t_real / t_paper:.2f}x the paper's links)")
    lossy = big.with_channels(LinkChannels(edges=tuple(
        Channel(UniformDelay(0.5 * d, 1.5 * d), loss=0.1, where=f"edges[{k}]") for k, d in enumerate(net.delay))))
    t_lossy, _ = timed(lambda: simulate(lossy, record_every=100))
    print(f"1,000 arms on {net.num_edges} packet links, 10 s at 5 ms: {t_lossy:.2f} s "
          f"({1e3 * t_lossy / 2000:.2f} ms/step, {t_lossy / t_big:.2f}x the constant links)")
    load = os.getloadavg()
    print(f"load average at the end {load[0]:.2f} {load[1]:.2f} {load[2]:.2f}")


if __name__ == "__main__":
    main()
