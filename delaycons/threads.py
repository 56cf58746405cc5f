"""The BLAS thread policy every command shares: one thread where the arrays are small.

OpenBLAS's default threading pays off on large dense products, but this package works on many
small matrices (blocks of M(p), Chebyshev nodes, stacks of contour and frequency matrices, Padé
models of a few hundred states) and on long vectors in short calls (a simulation step's
divergence test is one dot product of the state), where thread start-up and, on a busy machine,
contention cost far more than they give. Measured on this project's 2-core machine:

* a stack of 128 complex 100 x 100 determinants: 1.9 s with the default threads, 0.03 s with one;
* a sparse LU of a 1,000-agent M(p): 9.9 s against 0.06 s (benchmarks/bench_roots.py measures
  both ways);
* the dot product of a 40,000-entry state with itself (10,000 double integrators), while
  another process ran on the other core: 8 ms against 13 us, at every step of a run.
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
