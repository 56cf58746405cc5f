"""The compiled kernels of one shift-invert solve (delaycons/csrc/shiftinvert.c) against the code
they stand in for: the delayed terms' reading against the sparse product, BiCGSTAB against
scipy's on the true residual, and a whole solve of (A_N - sigma I)^{-1} with DELAYCONS_NATIVE=0
against the dense generator."""
from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from delaycons import native
from delaycons.analysis import generators
from delaycons.analysis.spectrum import collocation

from _compiled import require_built


@pytest.fixture(autouse=True)
def _built():
    require_built()


@pytest.fixture(scope="module")
def block():
    net = generators.random_digraph(300, degree=4, backbone=False, rng=np.random.default_rng(11))
    return max(net.system("w").spectral_components, key=lambda c: c.size).system


def test_coupling_kernel_reads_the_delayed_terms_as_the_sparse_product(block):
    # rows with several entries, rows without any (the kernel's row pointers), and nodal values
    # held with a row stride (the compact eigensolver's state-major blocks with f_0 beside them)
    op = collocation.ShiftInvert(block, 14, -0.3 + 2.0j)
    assert op._coupling_kernel is not None
    rng = np.random.default_rng(0)
    wide = rng.standard_normal((block.size, 15)) + 1j * rng.standard_normal((block.size, 15))
    h_t = wide[:, 1:]
    expected = op.coupling @ np.ascontiguousarray(h_t).reshape(-1)
    got = op._coupling_kernel(h_t)
    np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-13 * np.max(np.abs(expected)))
    # the same from the edge list directly: sum_e a_e ell_e . h[col_e] into row_e
    direct = np.zeros(block.size, dtype=complex)
    np.add.at(direct, block.rows, block.values * np.einsum("ek,ek->e", op.ell[:, 1:], h_t[block.cols]))
    np.testing.assert_allclose(got, direct, rtol=1e-12, atol=1e-12 * np.max(np.abs(direct)))


def test_compiled_bicgstab_meets_the_tolerance_on_the_true_residual(block):
    op = collocation.ShiftInvert(block, 14, -0.3 + 2.0j, solver="iterative")
    diag = op.matrix.diagonal()
    scaled = (sp.diags(1.0 / diag) @ op.matrix).tocsr()
    kernel = collocation._native_bicgstab(scaled)
    assert kernel is not None
    b = np.random.default_rng(1).standard_normal(block.size) + 1j * np.random.default_rng(2).standard_normal(block.size)
    x, info = kernel(b, 1e-13, 1200)
    assert info == 0
    assert np.linalg.norm(scaled @ x - b) <= 1e-12 * np.linalg.norm(b)
    ref, ref_info = spla.bicgstab(scaled, b, rtol=1e-13, atol=0.0, maxiter=1200)
    assert ref_info == 0
    np.testing.assert_allclose(x, ref, rtol=0, atol=1e-11 * np.linalg.norm(ref))
    # a zero right-hand side, and too few iterations (scipy's info > 0)
    zero, info0 = kernel(np.zeros(block.size, dtype=complex), 1e-13, 1200)
    assert info0 == 0 and not np.any(zero)
    _, short = kernel(b, 1e-13, 2)
    assert short == 2
    # real matrices stay with scipy
    assert collocation._native_bicgstab(scaled.real.tocsr()) is None


@pytest.mark.parametrize("sigma", [-0.3 + 2.0j, -0.25])
def test_solve_with_and_without_the_kernels_is_the_dense_solve(block, sigma, monkeypatch):
    # (A_N - sigma I)^{-1} f by the iterative path, compiled and not, against numpy's dense solve
    nodes = 10
    a = collocation.igd_matrix(block, nodes, sparse=False)
    rng = np.random.default_rng(3)
    f = rng.standard_normal(a.shape[0]) + 1j * rng.standard_normal(a.shape[0])
    expected = np.linalg.solve(a - sigma * np.eye(a.shape[0]), f)
    for flag in ("1", "0"):
        monkeypatch.setenv(native.NATIVE_VARIABLE, flag)
        op = collocation.ShiftInvert(block, nodes, sigma, solver="iterative")
        assert (op._coupling_kernel is not None) == (flag == "1")
        got = op.solve(f)
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-10 * np.linalg.norm(expected))


def test_loose_shifts_solve_loosely_without_moving_their_eigenvalues(block, monkeypatch):
    # Ritz values wanted to tol = 1e-8 are computed with solves to 1e-3 tol: against solves to
    # 1e-13 the eigenvalues differ by no more than the tolerance allows (|d lambda| ~ tol |lambda -
    # sigma|), and the radius the same to that accuracy
    sigma = -0.3 + 2.0j
    rtols = []
    real = collocation._iterative

    def spy(m, diag, *, rtol):
        rtols.append(rtol)
        return real(m, diag, rtol=rtol)
    monkeypatch.setitem(collocation.LINEAR_SOLVERS, "iterative", spy)
    out = {}
    for fraction in (collocation.ITERATIVE_TOL_FRACTION, 1e-6):
        monkeypatch.setattr(collocation, "ITERATIVE_TOL_FRACTION", fraction)
        out[fraction] = collocation.shift_invert_spectrum(block, 14, sigma, 12, rng=np.random.default_rng(4),
                                                          tol=1e-8, solver="iterative")
    assert rtols == [pytest.approx(1e-11), collocation.ITERATIVE_RTOL]
    (loose, _, rho_l), (tight, _, rho_t) = out.values()
    assert loose.size == tight.size
    for z in tight:
        assert np.min(np.abs(loose - z)) <= 10 * 1e-8 * abs(z - sigma)
    assert rho_l == pytest.approx(rho_t, rel=1e-7)
