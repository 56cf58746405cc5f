"""The BLAS thread policy of the analyses: one thread where the matrices are small.

OpenBLAS's default threading pays off on large dense products, but the analyses work on many
small matrices (blocks of M(p), Chebyshev nodes, stacks of contour and frequency matrices, Padé
models of a few hundred states), where thread start-up and, on a busy machine, contention cost
far more than they give: on this project's 2-core machine a stack of 128 complex 100 x 100
determinants took 1.9 s with the default threads and 0.03 s with one, and a sparse LU of a
1,000-agent M(p) 9.9 s against 0.06 s (benchmarks/bench_roots.py measures both ways).
"""
from __future__ import annotations

import contextlib

__all__ = ["single_blas_thread"]

_CONTROLLER = None


@contextlib.contextmanager
def single_blas_thread():
    """Limit BLAS to one thread inside the block (threadpoolctl; nested uses are cheap)."""
    global _CONTROLLER
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:                                  # pragma: no cover - a declared dependency
        yield
        return
    if _CONTROLLER is None:
        _CONTROLLER = ThreadpoolController()             # inspects the loaded libraries once
    with _CONTROLLER.limit(limits=1, user_api="blas"):
        yield
