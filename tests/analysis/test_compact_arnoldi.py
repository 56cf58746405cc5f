"""Compact Krylov-Schur on the shift-inverted collocated generator against the dense generator's
eigenvalues (LAPACK), against ARPACK on the nodal vectors, and on the large-block path against
the argument principle's roots."""
from __future__ import annotations

import numpy as np
import pytest

from delaycons.analysis import generators
from delaycons.analysis.spectrum import ShiftInvertError, collocation, rightmost_roots

from _large_block import large_block_path


@pytest.fixture(scope="module")
def block():
    net = generators.random_digraph(60, degree=3, backbone=False, rng=np.random.default_rng(3))
    return max(net.system("w").spectral_components, key=lambda c: c.size).system


@pytest.mark.parametrize("sigma", [-0.3 + 1.0j, -0.2 + 0.0j, -0.5 + 3.0j])
def test_compact_finds_every_dense_eigenvalue_of_its_disc(block, sigma):
    # every eigenvalue of the dense IGD (LAPACK) closer to sigma than the returned radius is
    # returned, to the accuracy asked (1e-12 relative in 1 / (lambda - sigma)), and each
    # returned vector is the dense eigenvector's value at theta = 0 (a real shift too: there
    # the compact solver runs in complex arithmetic and the conjugates complete the disc)
    nodes = 12
    dense, dense_vec = collocation.dense_spectrum(block, nodes)
    lam, vec, rho = collocation.shift_invert_spectrum(block, nodes, sigma, 12, rng=np.random.default_rng(0),
                                                      tol=1e-12, eigensolver="compact")
    inside = np.flatnonzero(np.abs(dense - sigma) < rho)
    assert inside.size >= 8
    for i in inside:
        j = int(np.argmin(np.abs(lam - dense[i])))
        assert abs(lam[j] - dense[i]) <= 1e-9 * abs(dense[i] - sigma) ** 2 * 100
        a, b = vec[:, j], dense_vec[:, i]
        cos = abs(np.vdot(a, b)) / (np.linalg.norm(a) * np.linalg.norm(b))
        assert cos == pytest.approx(1.0, abs=1e-8)
    # nothing returned that the dense generator does not have
    assert max(np.min(np.abs(dense - z)) for z in lam) <= 1e-9


def test_compact_and_arpack_agree(block):
    # the same eigenvalues nearest a complex shift and the same radius, whichever eigensolver
    sigma = -0.4 + 2.0j
    spaces_a, spaces_c = [], []
    arp, _, rho_a = collocation.shift_invert_spectrum(block, 16, sigma, 20, rng=np.random.default_rng(1),
                                                      eigensolver="arpack", spaces=spaces_a)
    cks, _, rho_c = collocation.shift_invert_spectrum(block, 16, sigma, 20, rng=np.random.default_rng(1),
                                                      eigensolver="compact", spaces=spaces_c)
    np.testing.assert_allclose(np.sort_complex(cks), np.sort_complex(arp), rtol=0, atol=1e-10)
    assert rho_c == pytest.approx(rho_a, rel=1e-10)
    # the compact solver runs one cycle length: the space ARPACK widens to
    assert spaces_a == [41] and spaces_c == [82]


def test_default_eigensolver_is_compact_only_for_complex_shifts_on_large_blocks(block, monkeypatch):
    used = []
    real = collocation.compact_krylov_schur

    def spy(*args, **kwargs):
        used.append(True)
        return real(*args, **kwargs)
    monkeypatch.setattr(collocation, "compact_krylov_schur", spy)
    collocation.shift_invert_spectrum(block, 12, -0.3 + 1.0j, 8, rng=np.random.default_rng(0))
    assert not used                                          # 59 states: below COMPACT_LIMIT
    monkeypatch.setattr(collocation, "COMPACT_LIMIT", 50)
    collocation.shift_invert_spectrum(block, 12, -0.3, 8, rng=np.random.default_rng(0))
    assert not used                                          # a real shift keeps real ARPACK
    collocation.shift_invert_spectrum(block, 12, -0.3 + 1.0j, 8, rng=np.random.default_rng(0))
    assert used


def test_unknown_eigensolver_is_refused(block):
    with pytest.raises(ValueError, match="eigensolver must be one of .*'lanczos'"):
        collocation.shift_invert_spectrum(block, 12, -0.3 + 1.0j, 8, rng=np.random.default_rng(0),
                                          eigensolver="lanczos")


def test_unconverged_compact_is_a_named_error(block, monkeypatch):
    # no Ritz value meets a zero tolerance: after the one cycle allowed, a ShiftInvertError that
    # names the eigensolver, the shift, the space and how many converged
    monkeypatch.setattr(collocation, "ARPACK_RESTARTS", 1)
    with pytest.raises(ShiftInvertError, match=r"\(compact\) at sigma = -0.3\+1j .*: \d+ of the 40 eigenvalues nearest "
                                               r"sigma converged in 1 restarts on 162 Krylov vectors"):
        collocation.shift_invert_spectrum(block, 12, -0.3 + 1.0j, 40, rng=np.random.default_rng(0), tol=0.0,
                                          eigensolver="compact")


def test_large_block_path_on_compact_arnoldi(monkeypatch):
    # the 94-state block of the 100-agent benchmark network down the path of blocks too large for
    # Newton, with every complex shift on the compact solver: the roots and residual targets of
    # the argument principle's certificate are met
    counted = rightmost_roots(generators.random_digraph(100, degree=3, backbone=False,
                                                        rng=np.random.default_rng(2024)), k=10)
    net = large_block_path(monkeypatch, compact=True)
    calls = []
    real = collocation.compact_krylov_schur

    def spy(*args, **kwargs):
        calls.append(kwargs["space"])
        return real(*args, **kwargs)
    monkeypatch.setattr(collocation, "compact_krylov_schur", spy)
    covered = rightmost_roots(net, k=10)
    assert covered.validation.methods == ("krylov-cover",)
    assert len(calls) >= 3
    np.testing.assert_allclose(covered.roots, counted.roots, rtol=0, atol=1e-10)
    assert np.all(covered.residuals <= 1e-10)


@pytest.mark.parametrize("real", [False, True])
def test_a_start_on_the_eigenpair_converges_in_fewer_solves(block, real, monkeypatch):
    # the polish of a loose eigenvalue: from a shift a quarter gap beside it (real beside a real
    # one, on sparse LU), a compact Krylov space started on the eigenpair estimate (here the dense
    # eigenpair, moved 1e-7) finds the dense eigenvalue in fewer solves than a random start does
    nodes = 16
    dense, dense_vec = collocation.dense_spectrum(block, nodes)
    pick = np.abs(dense.imag) < 1e-12 if real else np.abs(dense.imag) > 0.1
    i = int(np.argmax(np.where(pick & (np.abs(dense) > 1e-8), dense.real, -np.inf)))
    z = complex(dense[i].real, 0.0) if real else dense[i]
    gap = float(np.min(np.abs(np.delete(dense, i) - z)))
    sigma = z + 0.25 * gap
    solves = []
    real_head = collocation.ShiftInvert.head

    def counted(self, *args):
        solves[-1] += 1
        return real_head(self, *args)
    monkeypatch.setattr(collocation.ShiftInvert, "head", counted)
    found = []
    for start in (None, (z + 1e-7, dense_vec[:, i])):
        solves.append(0)
        lam, _, _ = collocation.shift_invert_spectrum(block, nodes, sigma, 1, rng=np.random.default_rng(2),
                                                      tol=1e-12, eigensolver="compact", start=start,
                                                      solver="sparse-lu" if real else None)
        found.append(lam[np.argmin(np.abs(lam - z))])
    assert abs(found[1] - z) <= 1e-10 and abs(found[0] - z) <= 1e-10
    assert 0 < solves[1] <= 0.5 * solves[0]


def test_a_start_eigenpair_needs_the_compact_solver(block):
    with pytest.raises(ValueError, match="start eigenpair needs the compact eigensolver, not 'arpack'"):
        collocation.shift_invert_spectrum(block, 12, -0.3 + 1.0j, 1, rng=np.random.default_rng(0),
                                          eigensolver="arpack", start=(-0.3 + 1.0j, np.ones(block.size)))


def test_cover_shifts_in_threads_give_the_same_roots_every_time(monkeypatch):
    # a large block's cover and polish shifts run two at a time in threads: the roots are the
    # argument principle's, the same bit for bit on a second run (each shift draws its own start
    # vector from the caller's generator, in order), and within the certificate's tolerance of
    # the one-thread cover, whose shifts sit elsewhere
    import threading

    import delaycons.analysis.spectrum.krylov as krylov
    counted = rightmost_roots(generators.random_digraph(100, degree=3, backbone=False,
                                                        rng=np.random.default_rng(2024)), k=10)
    net = large_block_path(monkeypatch, compact=True)
    monkeypatch.setattr(krylov, "_workers", lambda: 2)
    threads = set()
    real = collocation.shift_invert_spectrum

    def spy(*args, **kwargs):
        threads.add(threading.current_thread().name)
        return real(*args, **kwargs)
    monkeypatch.setattr(krylov, "shift_invert_spectrum", spy)
    first = rightmost_roots(net, k=10)
    assert len(threads) >= 2                                  # shifts ran in more than one thread
    again = rightmost_roots(net, k=10)
    np.testing.assert_array_equal(again.roots, first.roots)
    np.testing.assert_allclose(first.roots, counted.roots, rtol=0, atol=1e-10)
    assert np.all(first.residuals <= 1e-10)
    monkeypatch.setattr(krylov, "_workers", lambda: 1)
    single = rightmost_roots(net, k=10)
    np.testing.assert_allclose(single.roots, first.roots, rtol=0, atol=1e-10)
    assert len(single.shifts) <= len(first.shifts) + 1
