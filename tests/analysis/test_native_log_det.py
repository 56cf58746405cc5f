"""The compiled det kernel of the argument-principle counts (delaycons/csrc/logdet.c) against the
numpy code it stands in for (analysis.spectrum.contour.log_det with DELAYCONS_NATIVE=0): the same
phases, moduli, singular points and overflow errors to rounding, on systems of 1 to 400 states."""
from __future__ import annotations

import numpy as np
import pytest

from delaycons import native
from delaycons.analysis import DelaySystem, Network
from delaycons.analysis.spectrum import contour, rightmost_roots

from _compiled import require_built


@pytest.fixture(autouse=True)
def _built():
    require_built()


def _both(monkeypatch, system, p, **kw):
    with monkeypatch.context() as m:
        m.setenv(native.NATIVE_VARIABLE, "0")
        expected = contour.log_det(system, p, **kw)
    with monkeypatch.context() as m:
        m.setenv(native.NATIVE_VARIABLE, "1")
        got = contour.log_det(system, p, **kw)
    return expected, got


def _random_network(n, rng, weights=(0.1, 30.0), delays=(0.01, 10.0)) -> Network:
    edges = [(i + 1, (i + 1) % n + 1) for i in range(n)] if n > 1 else []
    for i in range(n):
        for j in rng.choice(n, size=min(n - 1, 2), replace=False):
            if j != i and (i + 1, int(j) + 1) not in {(a, b) for a, b in edges}:
                edges.append((i + 1, int(j) + 1))
    rows = [(a, b, float(np.exp(rng.uniform(*np.log(weights)))), float(np.exp(rng.uniform(*np.log(weights)))),
             float(np.exp(rng.uniform(*np.log(delays))))) for a, b in edges]
    return Network.from_edges(n, rows, dof=1)


@pytest.mark.parametrize("n", [2, 3, 5, 10, 17, 24, 60, 150, contour.NATIVE_DET_LIMIT])
def test_compiled_det_equals_numpy(monkeypatch, n):
    rng = np.random.default_rng(n)
    system = _random_network(n, rng).system("w")
    assert system.places_distinct
    # left of the axis (growing exponentials), on it and right of it, low and high frequencies
    # (fewer points for the largest blocks, whose numpy LU takes some 10 ms a point)
    m = 300 if n <= 60 else 20
    p = np.concatenate([rng.uniform(-0.5, 0.0, m) + 1j * rng.uniform(-5, 5, m),
                        rng.uniform(-0.05, 2.0, m) + 1j * rng.uniform(-500, 500, m),
                        -0.01 + 1j * np.linspace(0.0, 80.0, m)])
    (sign0, log0, sing0), (sign1, log1, sing1) = _both(monkeypatch, system, p)
    # the two LUs round apart, by some n eps
    assert np.abs(sign1 - sign0).max() <= 1e-12 * max(1.0, n / 10)
    assert np.abs(log1 - log0).max() <= 1e-12 * max(1.0, np.abs(log0).max())
    assert np.array_equal(sing1, sing0)
    # with companions, taken in pieces (NATIVE_CALL_WORK) on the largest blocks
    step = np.full(p.size, 1e-7j)
    (sign0, log0, _), (sign1, log1, _) = _both(monkeypatch, system, p, check=False, step=step)
    assert sign1.size == 2 * p.size
    assert np.abs(sign1 - sign0).max() <= 1e-12 * max(1.0, n / 10)
    assert np.abs(log1 - log0).max() <= 1e-12 * max(1.0, np.abs(log0).max())


def test_compiled_det_far_up_the_axis_equals_numpy(monkeypatch):
    # the kernel's own cosines and sines (a Cody-Waite reduction for |tau Im p| <= 1e6) and, past
    # that, the C library's: both against numpy, to the rounding of the argument tau Im p
    system = _random_network(5, np.random.default_rng(4), delays=(1.0, 20.0)).system("b")
    for top in (4e4, 4e5):          # tau_max Im p below the kernel's limit, then above it
        p = -0.01 + 1j * np.sort(np.random.default_rng(1).uniform(0.5 * top, top, 400))
        (sign0, log0, sing0), (sign1, log1, sing1) = _both(monkeypatch, system, p)
        argument_ulp = np.spacing(system.delays.max() * top)
        assert np.abs(sign1 - sign0).max() <= 1e-12 + 8 * argument_ulp
        assert np.abs(log1 - log0).max() <= 1e-12 * np.abs(log0).max() + 8 * argument_ulp
        assert np.array_equal(sing1, sing0)


def test_compiled_det_flags_the_points_on_a_root_as_numpy_does(monkeypatch):
    # M(0) of a network's W system is its Laplacian: singular. Points beside the roots of a
    # 3-ring (closed form: p + 1 = e^{-tau p} w, Lambert W) are regular, then singular on them.
    from scipy.special import lambertw

    tau, w = 0.7, 1.3
    ring = Network.from_edges(3, [(1, 3, w, 1.0, tau), (2, 1, w, 1.0, tau), (3, 2, w, 1.0, tau)], dof=1)
    system = ring.system("w")
    # det M = prod over the cube roots c of (p + w - c w e^{-tau p}); roots p = -w + W(c w tau e^{w tau}) / tau
    roots = [-w + complex(lambertw(c * w * tau * np.exp(w * tau), branch)) / tau
             for c in np.exp(2j * np.pi * np.arange(3) / 3) for branch in (-1, 0, 1)]
    roots = np.array([r for r in roots if abs(ring.system("w").matrix(r)).max() < 1e6])
    p = np.concatenate([[0.0], roots, roots + 1e-3, roots * (1 + 1e-13)])
    (sign0, log0, sing0), (sign1, log1, sing1) = _both(monkeypatch, system, p)
    assert sing0[0] and sing1[0]
    assert np.array_equal(sing1, sing0)
    assert sing1[1:1 + roots.size].all() and not sing1[1 + roots.size:1 + 2 * roots.size].any()
    regular = ~sing0
    assert np.abs(sign1 - sign0)[regular].max() <= 1e-10
    # without the pivot test only non-finite values are flagged
    (_, _, sing0), (_, _, sing1) = _both(monkeypatch, system, p, check=False)
    assert np.array_equal(sing1, sing0)


def test_compiled_det_names_the_point_where_m_overflows(monkeypatch):
    system = _random_network(4, np.random.default_rng(1), delays=(1.0, 5.0)).system("w")
    p = np.array([-1.0 + 2j, -400.0 + 1j, -500.0])            # e^{5 * 400} overflows
    messages = []
    for flag in ("0", "1"):
        monkeypatch.setenv(native.NATIVE_VARIABLE, flag)
        with pytest.raises(contour.BoxTooLarge) as err:
            contour.log_det(system, p)
        messages.append(str(err.value))
    assert messages[0] == messages[1] and "-400" in messages[1]


@pytest.mark.parametrize("d0", [-1e-160, -1e-170, -3e-310])
def test_compiled_det_with_a_pivot_whose_square_underflows(monkeypatch, d0):
    # agent 1 hears 2, nobody hears 1: column 1 of M(p) holds p - d_1 alone, and its pivot at
    # p = 0 is d_1 over a row length ~1; |d_1|^2 underflows (and 1 / d_1 overflows for the
    # subnormal one), where LAPACK divides by the pivot instead
    system = DelaySystem(np.array([d0, -1.0, -2.0]), np.array([0, 1]), np.array([1, 2]), np.array([1.0, 2.0]),
                         np.array([0.5, 2.0]))
    p = np.array([0.0, 1e-165, 0.1 + 2j, -0.3 + 1e-150j])
    (sign0, log0, sing0), (sign1, log1, sing1) = _both(monkeypatch, system, p)
    assert np.all(np.isfinite(log1))
    assert np.abs(sign1 - sign0).max() <= 1e-12
    assert np.abs(log1 - log0).max() <= 1e-12 * np.abs(log0).max()
    assert np.array_equal(sing1, sing0) and sing1[0]
    # with companions (the pairs' kernel, which hands such points to the single one)
    (sign0, log0, _), (sign1, log1, _) = _both(monkeypatch, system, p, check=False, step=np.full(p.size, 1e-7j))
    assert np.abs(sign1 - sign0).max() <= 1e-12
    assert np.abs(log1 - log0).max() <= 1e-12 * np.abs(log0).max()


def test_systems_the_kernel_does_not_take_keep_the_numpy_code(monkeypatch):
    # entries sharing a place (two delays on one link), or more states than NATIVE_DET_LIMIT
    shared = DelaySystem.from_entries(2, [0, 0, 1, 1], [1, 1, 0, 1], [0.5, 0.25, 1.0, -1.0], [1.0, 2.0, 0.5, 0.0])
    big = _random_network(contour.NATIVE_DET_LIMIT + 1, np.random.default_rng(2)).system("w")
    calls = []
    monkeypatch.setattr(contour, "_native_log_det", lambda system: calls.append(system) or None)
    for system in (shared, big):
        contour.log_det(system, np.array([0.1 + 1j]))
    assert not calls
    small = _random_network(3, np.random.default_rng(3)).system("w")
    contour.log_det(small, np.array([0.1 + 1j]))
    assert calls == [small]


def test_rightmost_roots_are_the_same_with_either_code(monkeypatch):
    system = _random_network(6, np.random.default_rng(9), weights=(30.0, 300.0), delays=(3.0, 30.0)).system("b")
    results = []
    for flag in ("0", "1"):
        monkeypatch.setenv(native.NATIVE_VARIABLE, flag)
        results.append(rightmost_roots(system, k=8))
    a, b = results
    assert a.roots.shape == b.roots.shape and list(a.methods) == list(b.methods)
    assert np.abs(a.roots - b.roots).max() <= 1e-9 * max(1.0, np.abs(a.roots).max())
    assert a.validation.count == b.validation.count
    assert b.validation.line == pytest.approx(a.validation.line, rel=1e-12)   # placed from the roots


def test_companion_points_equal_numpy_at_the_points_themselves(monkeypatch):
    # log_det(p, step=s) is log_det at [p, p + s]; the kernel forms e^{-tau (p + s)} as
    # e^{-tau p} e^{-tau s}, so agreement is to rounding
    rng = np.random.default_rng(12)
    system = _random_network(7, rng, weights=(30.0, 300.0), delays=(3.0, 300.0)).system("w")
    p = -0.004 + 1j * np.sort(rng.uniform(0.0, 400.0, 500))
    step = 1e-5 * np.exp(1j * rng.uniform(0, 2 * np.pi, p.size))
    (sign0, log0, sing0), (sign1, log1, sing1) = _both(monkeypatch, system, p, check=False, step=step)
    assert sign1.shape == (2 * p.size,)
    assert np.abs(sign1 - sign0)[:p.size].max() <= 1e-12 and np.abs(log1 - log0)[:p.size].max() <= 1e-11
    # at p + s numpy rounds tau (p + s) itself, an argument of up to 300 x 400: the entries'
    # phases are only good to a few ulps of that, which the product does not round
    argument_ulp = np.spacing(system.delays.max() * np.abs(p.imag).max())
    assert np.abs(sign1 - sign0)[p.size:].max() <= 8 * argument_ulp
    assert np.abs(log1 - log0)[p.size:].max() <= 8 * argument_ulp
    assert np.array_equal(sing1, sing0)
    # the difference quotient the counts steer by agrees to far better than its own size
    quotient = [np.abs(np.log(s[p.size:] / s[:p.size]) + (lg[p.size:] - lg[:p.size])) / 1e-5
                for s, lg in ((sign0, log0), (sign1, log1))]
    assert np.abs(quotient[1] - quotient[0]).max() <= 1e-5 * quotient[0].max()
    # a companion that overflows: the numpy code names the first such point
    messages = []
    for flag in ("0", "1"):
        monkeypatch.setenv(native.NATIVE_VARIABLE, flag)
        with pytest.raises(contour.BoxTooLarge) as err:
            contour.log_det(system, np.array([-0.001 + 1j, -0.002 + 2j]), step=np.array([0.0, -10.0]))
        messages.append(str(err.value))
    assert messages[0] == messages[1] and "-10.002" in messages[1]


def test_companions_far_from_their_points_equal_numpy(monkeypatch):
    # the kernel eliminates a point and its companion in lockstep with the point's pivots, and
    # evaluates them apart where the companion's pivot is poor: with steps of order 1 the two
    # matrices differ wholly, and both paths must give numpy's numbers
    rng = np.random.default_rng(5)
    system = _random_network(6, rng, weights=(0.5, 5.0), delays=(0.1, 3.0)).system("w")
    p = rng.uniform(-0.3, 0.5, 400) + 1j * rng.uniform(0.0, 30.0, 400)
    step = rng.uniform(0.5, 3.0, p.size) * np.exp(1j * rng.uniform(0, 2 * np.pi, p.size))
    (sign0, log0, sing0), (sign1, log1, sing1) = _both(monkeypatch, system, p, check=False, step=step)
    assert np.abs(sign1 - sign0).max() <= 1e-11
    assert np.abs(log1 - log0).max() <= 1e-11 * max(1.0, np.abs(log0).max())
    assert np.array_equal(sing1, sing0)


def test_compiled_det_along_an_evenly_spaced_side_equals_numpy(monkeypatch):
    # a side's first samples are evenly spaced, and the kernel turns each point's factors
    # e^{-tau p} from the last one's by e^{-i tau h} (the step's rounding corrected to first
    # order) instead of a sine and cosine each: strong links on delays up to 300 s, beside a cloud
    # of roots, 20,000 points a side, with and without the companions p + s
    rng = np.random.default_rng(5)
    system = _random_network(5, rng, weights=(30.0, 300.0), delays=(3.0, 300.0)).system("w")
    assert system.tau_max > 100.0
    line = -0.004 + 1j * np.linspace(0.0, 400.0, 20_000)
    # steps that differ by rounding-sized amounts, within what the kernel corrects for
    jitter = rng.uniform(-1.0, 1.0, line.size) * 2e-10 / system.tau_max
    wobbly = line + 1j * jitter
    across = np.linspace(-0.004, 60.0, 3000) + 400j
    for p in (line, wobbly, across, line[::-1]):
        for step in (None, np.full(p.size, 1j * 1e-7 * 1000.0)):
            (sign0, log0, _), (sign1, log1, _) = _both(monkeypatch, system, p, step=step, check=False)
            assert np.abs(sign1 - sign0).max() <= 1e-9
            assert np.abs(log1 - log0).max() <= 1e-9 * max(1.0, np.abs(log0).max())


def test_the_kernels_versions_for_each_processor_give_the_same_bits(monkeypatch, tmp_path):
    # logdet.c builds point(), pair() and turns() for x86-64 with AVX2 and for the rest, and the
    # loader takes the first where the processor has AVX2 (target_clones); without fused
    # multiply-adds both round alike. Against a build of the one portable version
    # (-DDELAYCONS_ONE_VERSION) the module's must give the same bits, pairs and single points on
    # evenly spaced and scattered points, 2 to 17 states.
    import ctypes
    import shutil
    import subprocess
    import sysconfig
    from pathlib import Path

    from _compiled import compiler

    source = Path(__file__).resolve().parents[2] / "delaycons" / "csrc" / "logdet.c"
    if not source.exists() or shutil.which(compiler()) is None:
        pytest.skip("needs the kernel's source and the C compiler")
    one = tmp_path / f"one{sysconfig.get_config_var('SHLIB_SUFFIX') or '.so'}"
    subprocess.run([compiler(), "-O3", "-shared", "-fPIC", "-DDELAYCONS_ONE_VERSION", str(source), "-o", str(one),
                    "-lm"], check=True, capture_output=True)
    rng = np.random.default_rng(3)
    systems = [_random_network(n, rng, weights=w, delays=d).system(which)
               for n, w, d, which in ((2, (0.1, 3.0), (0.1, 2.0), "w"), (5, (30.0, 300.0), (3.0, 300.0), "b"),
                                      (10, (30.0, 300.0), (3.0, 300.0), "w"), (17, (0.5, 5.0), (0.01, 10.0), "w"))]
    p = np.concatenate([-0.004 + 1j * np.linspace(0.0, 400.0, 2000),
                        rng.uniform(-0.3, 0.5, 500) + 1j * rng.uniform(-30.0, 30.0, 500)])
    step = np.full(p.size, 1e-7j)

    def outputs(library):
        monkeypatch.setattr(native, "_library", library)
        monkeypatch.setattr(native, "_loaded", True)
        got = []
        for system in systems:
            contour._DET_KERNELS.pop(system, None)
            for s in (None, step):
                sign, logabs, singular = contour.log_det(system, p, check=True, step=s)
                got.append(np.concatenate([sign.view(float), logabs, singular]))
            contour._DET_KERNELS.pop(system, None)
        return got

    module = outputs(native.library())
    portable = outputs(ctypes.CDLL(str(one)))
    for a, b in zip(module, portable):
        assert np.array_equal(a, b, equal_nan=True)


def test_log_g_takes_the_pivot_test_of_the_points_its_rate_flags_from_the_same_lu(monkeypatch):
    # a point whose rate passes the screen (within ~1e-6 of the scale from a zero of det M, or on
    # long delays merely a fast turn) gets the pivot test; the kernel's LU of the very point gives
    # it, so a batch is one kernel call, and a point on a root raises as the numpy code does
    from delaycons.analysis.spectrum.refine import system_scale

    system = _random_network(4, np.random.default_rng(5), weights=(30.0, 300.0), delays=(10.0, 1000.0)).system("w")
    monkeypatch.setattr(contour, "kernel_threads", lambda: 1)
    calls = []
    real = contour._kernel_log_det
    monkeypatch.setattr(contour, "_kernel_log_det",
                        lambda system, p, check, step: calls.append((p.size, step is None)) or real(system, p, check, step))
    evaluate = contour.log_g(system, np.zeros(1, dtype=complex), -100.0)
    p = -0.002 + 1j * np.linspace(0.1, 50.0, 4000)
    u = np.full(p.size, 1j)
    lg, rate = evaluate(p, u)
    assert np.mean(rate * system_scale(system) > 1e6) > 0.02          # the screen passes some
    assert calls == [(p.size, False)]
    with monkeypatch.context() as m:
        m.setenv(native.NATIVE_VARIABLE, "0")
        lg_numpy, rate_numpy = evaluate(p, u)
    np.testing.assert_allclose(lg, lg_numpy, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(rate, rate_numpy, rtol=1e-5)

    found = rightmost_roots(system, k=4).roots
    root = found[found.imag > 0][0]
    q = p.copy()
    q[100] = root
    for flag in ("1", "0"):
        with monkeypatch.context() as m:
            m.setenv(native.NATIVE_VARIABLE, flag)
            with pytest.raises(contour.OnRootError) as info:
                evaluate(q, u)
        assert info.value.p == root


def test_the_kernel_takes_a_large_block_in_pieces_with_the_same_numbers(monkeypatch):
    # a call cannot be interrupted, so the points go in pieces of NATIVE_CALL_WORK / n^3: the
    # outputs are those of one call, the companions after all the points, and an overflow in a
    # later piece is named as in one call
    system = _random_network(12, np.random.default_rng(6), delays=(1.0, 5.0)).system("w")
    rng = np.random.default_rng(7)
    p = rng.uniform(-0.3, 0.5, 500) + 1j * rng.uniform(-40.0, 40.0, 500)
    step = np.full(p.size, 1e-7j)
    whole = [contour._kernel_log_det(system, p, True, s) for s in (None, step)]
    monkeypatch.setattr(contour, "NATIVE_CALL_WORK", 100 * 12 ** 3)        # pieces of 100
    calls = []
    real = contour._native_log_det(system)
    monkeypatch.setitem(contour._DET_KERNELS, system, lambda q, check, s: calls.append(q.size) or real(q, check, s))
    for s, one in zip((None, step), whole):
        calls.clear()
        pieces = contour._kernel_log_det(system, p, True, s)
        assert calls == [100] * 5
        for a, b in zip(pieces, one):
            assert np.array_equal(a, b, equal_nan=True)
    q = p.copy()
    q[333] = -500.0                                       # e^{5 * 500} overflows
    with pytest.raises(contour.BoxTooLarge) as err:
        contour._kernel_log_det(system, q, True, None)
    assert "-500" in str(err.value)
    # with companions the kernel hands the overflow to the numpy code, which names the point
    assert contour._kernel_log_det(system, q, True, step) is None
    with pytest.raises(contour.BoxTooLarge) as err:
        contour.log_det(system, q, step=step)
    assert "-500" in str(err.value)
    with pytest.raises(ValueError):
        contour._kernel_log_det(system, p, True, step[:-1])
