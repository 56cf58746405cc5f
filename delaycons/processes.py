"""Worker processes that leave when the process that started them dies.

A process pool's worker waits on the pool's call queue, whose write end it holds itself (it
inherits it), so when the process that owns the pool is killed (SIGKILL: nothing in it can shut
the pool down) the worker never sees the queue close: it finishes its call, then sleeps on,
holding its memory and the pipes of whoever started the command. A pool initializer that calls
:func:`leave_with_parent` gives each worker a thread that ends it once its parent is gone.
"""
from __future__ import annotations

import os
import threading
import time

__all__ = ["ORPHAN_POLL", "leave_with_parent"]

#: Seconds between a worker's checks that the process that started it is alive.
ORPHAN_POLL = 0.5


def _exit_when_orphaned(parent: int) -> None:
    while os.getppid() == parent:
        time.sleep(ORPHAN_POLL)
    os._exit(1)


def leave_with_parent(parent: int | None = None) -> None:
    """Start the daemon thread that exits this process (``os._exit``) within ORPHAN_POLL seconds of
    ``parent`` (default: the current parent) no longer being its parent."""
    parent = os.getppid() if parent is None else int(parent)
    threading.Thread(target=_exit_when_orphaned, args=(parent,), name="delaycons-orphan-watch", daemon=True).start()
