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

The package's own kernels are the other way round: a few large operations of a continuous run
(a sparse product of a million nonzeros, gathers of 60,000 link reads) spend their time in code
that releases the GIL, and run in threads (:func:`kernel_threads`, :func:`beside`) where the
process may use several cores and is not one of a study's workers.
"""
from __future__ import annotations

import contextlib
import contextvars
import os
import threading
from concurrent.futures import Future, ThreadPoolExecutor

__all__ = ["THREADS_VARIABLE", "Beside", "beside", "kernel_threads", "one_kernel_thread", "single_blas_thread"]

_CONTROLLER = None

#: Environment variable that sets how many threads the package's own parallel kernels use.
THREADS_VARIABLE = "DELAYCONS_THREADS"
#: set inside one_kernel_thread (per thread: a cluster worker runs tasks in several threads)
_SINGLE = contextvars.ContextVar("delaycons_one_kernel_thread", default=False)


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


def kernel_threads() -> int:
    """Threads this package's own parallel kernels may use (the row-split sparse products of a
    large simulation, :mod:`simulation.sparse`): ``DELAYCONS_THREADS`` if set, else
    ``OMP_NUM_THREADS`` if set (a study's local workers set it to 1, as they run one task per
    core), else the cores this process may use; always 1 inside :func:`one_kernel_thread`.
    A value that is not a whole number >= 1 counts as 1."""
    if _SINGLE.get():
        return 1
    for name in (THREADS_VARIABLE, "OMP_NUM_THREADS"):
        value = os.environ.get(name)
        if value is not None:
            try:
                return max(1, int(value))
            except ValueError:
                return 1
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):                    # pragma: no cover - not Linux
        return os.cpu_count() or 1


@contextlib.contextmanager
def one_kernel_thread():
    """Inside the block, :func:`kernel_threads` is 1 (a study task on a cluster worker, which
    runs as many tasks as it has cores)."""
    token = _SINGLE.set(True)
    try:
        yield
    finally:
        _SINGLE.reset(token)


_POOL: ThreadPoolExecutor | None = None
_POOL_PID: int | None = None                   # a forked child builds its own
_POOL_LOCK = threading.Lock()


class Beside:
    """A call handed to a helper thread (:func:`beside`). :meth:`result` runs it in the caller
    instead when no helper has started it yet: on a busy machine the helper may wait for a core
    while the caller has one, and a caller that waited for it would run slower than alone."""

    def __init__(self, future: Future, fn, args, kwargs):
        self._future, self._call = future, (fn, args, kwargs)

    def result(self):
        if self._future.cancel():
            fn, args, kwargs = self._call
            return fn(*args, **kwargs)
        return self._future.result()


def beside(fn, *args, **kwargs) -> Beside:
    """Offer ``fn(*args, **kwargs)`` to a helper thread (one of :func:`kernel_threads` - 1, at
    least one, as many as that said at the process's first call), run in a copy of the caller's context so that numpy's error state and
    :func:`one_kernel_thread` hold there as in the caller. The caller goes on with its own share
    of the work and collects ``.result()`` (which runs the call itself if no helper took it).
    Only for calls that spend their time in code that releases the GIL (large numpy and scipy
    operations), and only where kernel_threads() > 1."""
    global _POOL, _POOL_PID
    with _POOL_LOCK:
        if _POOL_PID != os.getpid():
            _POOL = ThreadPoolExecutor(max_workers=max(1, kernel_threads() - 1), thread_name_prefix="delaycons")
            _POOL_PID = os.getpid()
        pool = _POOL
    return Beside(pool.submit(contextvars.copy_context().run, fn, *args, **kwargs), fn, args, kwargs)
