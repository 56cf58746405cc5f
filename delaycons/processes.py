"""Worker processes that leave when the process that started them dies.

A process pool's worker waits on the pool's call queue, whose write end it holds itself (it
inherits it), so when the process that owns the pool is killed (SIGKILL: nothing in it can shut
the pool down) the worker never sees the queue close: it finishes its call, then sleeps on,
holding its memory and the pipes of whoever started the command. A pool initializer that calls
:func:`leave_with_parent` gives each worker a thread that ends it once its parent is gone.

Also here, for the pools of a study and of a chart: :class:`InterruptiblePool`, whose workers
leave a Ctrl-C to their parent and which ends busy workers at once when left on one (the named
failures that cross from its workers derive from :class:`delaycons.errors.ShippableError`).
"""
from __future__ import annotations

import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from contextlib import contextmanager
from typing import Iterator

__all__ = ["ORPHAN_POLL", "TERMINATE_WAIT", "InterruptiblePool", "ignore_sigint", "leave_with_parent",
           "sigint_blocked", "sigint_ignored"]

#: Seconds between a worker's checks that the process that started it is alive.
ORPHAN_POLL = 0.5
#: Seconds a terminated worker is given to exit before it is killed.
TERMINATE_WAIT = 2.0


def _exit_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(ORPHAN_POLL)
    os._exit(1)


def leave_with_parent(parent: int | None = None) -> None:
    """Start the daemon thread that exits this process (``os._exit``) within ORPHAN_POLL seconds of
    ``parent`` (default: the current parent) no longer being its parent."""
    parent = os.getppid() if parent is None else int(parent)
    threading.Thread(target=_exit_when_orphaned, args=(parent,), name="delaycons-orphan-watch", daemon=True).start()


def ignore_sigint() -> None:
    """In a pool worker's initializer: ignore SIGINT from now on (the parent decides what a
    Ctrl-C ends), and unblock it, as :class:`InterruptiblePool` started the worker with it blocked."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if hasattr(signal, "pthread_sigmask"):
        signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})


@contextmanager
def sigint_blocked() -> Iterator[None]:
    """SIGINT blocked in the calling thread inside; one that arrives meanwhile is delivered on
    leaving. A process started inside inherits the blocked signal (through fork and exec)."""
    if not hasattr(signal, "pthread_sigmask"):
        yield
        return
    previous = signal.pthread_sigmask(signal.SIG_BLOCK, {signal.SIGINT})
    try:
        yield
    finally:
        signal.pthread_sigmask(signal.SIG_SETMASK, previous)


@contextmanager
def sigint_ignored() -> Iterator[None]:
    """SIGINT ignored inside, so that a second Ctrl-C cannot cut a cleanup half-way (a pool
    with workers still running, a client left open). Only the main thread may change a signal's
    handler; elsewhere (where no Ctrl-C is raised anyway) this does nothing."""
    try:
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
    except ValueError:
        yield
        return
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, signal.SIG_DFL if previous is None else previous)


class InterruptiblePool(ProcessPoolExecutor):
    """A process pool whose workers are born with SIGINT blocked (their initializer should call
    :func:`ignore_sigint`) and which :meth:`terminate` ends at once, busy or not: a Ctrl-C is the
    parent's alone, and leaving the pool on it need not wait for calls whose results nobody takes."""

    def submit(self, fn, /, *args, **kwargs):
        # the pool starts its worker processes inside submit; each is born with SIGINT blocked,
        # so that a Ctrl-C before its initializer has run cannot raise (and print) inside it
        with sigint_blocked():
            return super().submit(fn, *args, **kwargs)

    def terminate(self) -> None:
        """Cancel the queued calls and end every worker process now, busy or not: ``shutdown``
        would wait for the running calls, however long they take. (Python 3.14's
        ``terminate_workers`` does the same; earlier versions only have the pool's process table.)"""
        processes = list((self._processes or {}).values())
        self.shutdown(wait=False, cancel_futures=True)
        for process in processes:
            process.terminate()
        for process in processes:
            process.join(TERMINATE_WAIT)
            if process.is_alive():
                process.kill()
                process.join()
