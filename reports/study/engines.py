"""Where a study's tasks run: any ``concurrent.futures.Executor``, opened by name.

The study code only calls ``executor.submit(fn, *args)`` and waits on the futures it returns,
so an engine is a function that opens an executor and a description of it. Two are built in:

``local``
    A process pool on this machine (``workers`` processes, default the number of cores), each
    with one BLAS thread, started by ``spawn`` (no threads of the parent are inherited). A worker
    whose parent dies (a study killed by SIGKILL) exits within
    :data:`delaycons.processes.ORPHAN_POLL` seconds. Workers ignore SIGINT, so a Ctrl-C (which a
    terminal sends to the whole foreground process group) is the study process's alone; when the
    study leaves the pool on an exception (a Ctrl-C among them) the pool ends its workers at once,
    busy or not, instead of waiting for their calls.
``dask``
    A Dask distributed cluster: ``distributed.Client(scheduler).get_executor()``; needs the
    ``dask`` extra (``pip install 'delaycons[dask]'``). Leaving it cancels the study's calls and
    closes the client; the cluster, which is the user's, keeps running.

Another engine (an MPI pool, Ray) is one more entry of :data:`ENGINES`: a context manager
taking keyword options and yielding ``(executor, description)``.
"""
from __future__ import annotations

import multiprocessing
import os
from concurrent.futures import Executor
from contextlib import contextmanager
from typing import Callable, Iterator

from delaycons.processes import InterruptiblePool, ignore_sigint, leave_with_parent, sigint_ignored

__all__ = ["BLAS_VARIABLES", "ENGINES", "EngineError", "dask_engine", "local_engine", "open_executor"]

#: Environment variables that the common BLAS and OpenMP runtimes read for their thread count.
BLAS_VARIABLES = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "BLIS_NUM_THREADS",
                  "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")


class EngineError(RuntimeError):
    """An engine that cannot be opened (a missing extra, an unreachable scheduler)."""


#: Seconds a Dask client is given to close (well under one on a live scheduler).
CLOSE_WAIT = 5.0


def _worker_initializer(parent: int) -> None:
    """Process-pool initializer: SIGINT ignored (the study process decides what a Ctrl-C ends),
    one BLAS/OpenMP thread in this worker process, and a watch on the study process ``parent``
    (:func:`delaycons.processes.leave_with_parent`)."""
    ignore_sigint()
    leave_with_parent(parent)
    for name in BLAS_VARIABLES:
        os.environ[name] = "1"
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return
    threadpool_limits(limits=1)


def _cores() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):
        return os.cpu_count() or 1


@contextmanager
def local_engine(*, workers: int | None = None) -> Iterator[tuple[Executor, dict]]:
    """A local process pool of ``workers`` processes (default: the cores this process may use).

    Left normally, the pool finishes its calls; left on an exception (a Ctrl-C, a failed call),
    the calls still running have no one to take their rows, so their processes are ended."""
    count = _cores() if workers is None else int(workers)
    if count < 1:
        raise EngineError(f"workers must be >= 1, got {count}")
    pool = InterruptiblePool(max_workers=count, mp_context=multiprocessing.get_context("spawn"),
                      initializer=_worker_initializer, initargs=(os.getpid(),))
    try:
        yield pool, {"engine": "local", "workers": count}
    except BaseException:
        with sigint_ignored():
            pool.terminate()
        raise
    pool.shutdown(wait=True, cancel_futures=True)


@contextmanager
def dask_engine(*, scheduler: str, timeout: float = 30.0) -> Iterator[tuple[Executor, dict]]:
    """The Dask distributed cluster whose scheduler listens at ``scheduler`` (e.g. tcp://host:8786)."""
    try:
        from distributed import Client
    except ImportError:
        raise EngineError("--scheduler needs Dask distributed: pip install 'delaycons[dask]'") from None
    try:
        client = Client(scheduler, timeout=timeout)
    except (OSError, TimeoutError, ValueError) as exc:
        raise EngineError(f"cannot reach the Dask scheduler at {scheduler}: {' '.join(str(exc).split())}") from None
    executor = client.get_executor(pure=False)
    try:
        workers = len(client.scheduler_info().get("workers", {}))
        yield executor, {"engine": "dask", "scheduler": scheduler, "workers": workers}
    finally:
        # ended or stopped (a Ctrl-C, a failed call): cancel the study's calls still on the
        # cluster (a running one finishes its task, as a Dask worker cannot stop a thread, but its
        # result is dropped) and close this client; the cluster, which is the user's, stays up
        with sigint_ignored():
            executor.shutdown(wait=False)
            try:
                client.close(timeout=CLOSE_WAIT)
            except (OSError, TimeoutError):
                pass          # a scheduler that does not answer drops the client with its connection


#: Engine name -> context manager yielding (executor, description).
ENGINES: dict[str, Callable[..., object]] = {"local": local_engine, "dask": dask_engine}


def open_executor(engine: str = "local", **options):
    """Open the engine ``engine`` of :data:`ENGINES` with its keyword ``options``; a context
    manager yielding ``(executor, description)``."""
    if engine not in ENGINES:
        raise EngineError(f"unknown engine {engine!r} (known: {', '.join(ENGINES)})")
    return ENGINES[engine](**options)
