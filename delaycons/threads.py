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

A short command can also hand a whole independent part to a second core: :func:`forked` runs a
call in a forked child (the exact sympy derivation of `delaycons analyze`, whose import alone is
half a second, beside the parent's root computations), under the same policy. Where the command
knows from the start that it will hand such a call over, :func:`fork_warm` forks its child before
the command's own imports, and the child imports what the call needs meanwhile, on the core the
parent's imports leave idle; :func:`forked_warm` then gives it the call.
"""
from __future__ import annotations

import contextlib
import contextvars
import importlib
import os
import pickle
import select
import signal
import sys
import threading
from concurrent.futures import Future, ThreadPoolExecutor

__all__ = ["THREADS_VARIABLE", "Beside", "Forked", "beside", "fork_warm", "forked", "forked_warm", "kernel_threads",
           "one_kernel_thread", "release_warm", "single_blas_thread"]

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


class Forked:
    """A call running in a forked child process (:func:`forked`).

    :meth:`result` waits for the child and returns its value, or raises the exception it raised.
    It runs the call in the caller instead when no child was started (one core, or a study
    worker), when the child ended without an answer (killed, out of memory) and when its answer
    cannot be read back (an object that does not unpickle), so a child's failure never costs
    the answer. Leaving a ``with`` block, or :meth:`cancel`, ends a child whose result was not
    collected (a Ctrl-C in the parent).
    """

    def __init__(self, fn, args, kwargs, pid: int | None = None, fd: int | None = None):
        self._call = (fn, args, kwargs)
        self._pid, self._fd = pid, fd
        #: whether a child process was started for the call
        self.in_child = pid is not None

    def result(self):
        fn, args, kwargs = self._call
        if self._pid is None:
            return fn(*args, **kwargs)
        chunks = []
        while chunk := os.read(self._fd, 1 << 20):
            chunks.append(chunk)
        self._reap()
        try:
            ok, value = pickle.loads(b"".join(chunks))
        except Exception:                        # nothing written (the child died), or unreadable
            return fn(*args, **kwargs)
        if ok:
            return value
        raise value

    def ready(self, timeout: float = 0.0) -> bool:
        """Whether :meth:`result` would return without waiting for the child (True when there
        is no child: the call then runs in the caller), waiting up to ``timeout`` s for it."""
        if self._pid is None:
            return True
        readable, _, _ = select.select([self._fd], [], [], timeout)
        return bool(readable)

    def cancel(self) -> None:
        """End the child if it still runs (its result is then never read)."""
        if self._pid is not None:
            try:
                os.kill(self._pid, signal.SIGKILL)
            except ProcessLookupError:           # pragma: no cover - already gone
                pass
            self._reap()

    def _reap(self) -> None:
        os.close(self._fd)
        os.waitpid(self._pid, 0)
        self._pid = self._fd = None

    def __enter__(self) -> "Forked":
        return self

    def __exit__(self, *exc) -> None:
        self.cancel()


def forked(fn, *args, **kwargs) -> Forked:
    """Start ``fn(*args, **kwargs)`` in a forked child, where :func:`kernel_threads` > 1 and the
    platform forks; the caller goes on and collects ``.result()`` (:class:`Forked`). The value
    comes back pickled through a pipe, so it should be plain data: an object of a module the
    parent has not imported (sympy's) would import it there when it is read.

    The child does nothing but the call: it dies on a Ctrl-C without a traceback (SIGINT's
    default action) and ends by ``os._exit``, so it never flushes the parent's buffered output
    (flushed here before the fork) or runs its exit handlers."""
    if kernel_threads() < 2 or not hasattr(os, "fork"):
        return Forked(fn, args, kwargs)
    read_end, write_end = os.pipe()
    pid = _fork(lambda: _answer(fn, args, kwargs, write_end), child_ends=(write_end,), parent_ends=(read_end,))
    if pid is None:                              # no process to spare: the caller does it
        return Forked(fn, args, kwargs)
    return Forked(fn, args, kwargs, pid=pid, fd=read_end)


def _fork(body, child_ends: tuple[int, ...], parent_ends: tuple[int, ...]) -> int | None:
    """Fork a child that runs ``body()`` and ends by ``os._exit`` (SIGINT at its default action,
    the parent's buffered output flushed before the fork, so the child never writes it again);
    each side closes the other's ends of the pipes. Returns the child's pid, or None with every
    end closed where no process can be forked."""
    sys.stdout.flush()
    sys.stderr.flush()
    try:
        pid = os.fork()
    except OSError:
        for fd in child_ends + parent_ends:
            os.close(fd)
        return None
    if pid == 0:                                 # pragma: no cover - runs in the child
        try:
            signal.signal(signal.SIGINT, signal.SIG_DFL)
            for fd in parent_ends:
                os.close(fd)
            body()
        finally:
            os._exit(0)
    for fd in child_ends:
        os.close(fd)
    return pid


def _answer(fn, args, kwargs, write_end: int) -> None:
    """A child's part of :func:`forked`: the call's value, or the exception it raised, pickled
    into ``write_end`` (nothing where the answer does not pickle: the parent then does it)."""
    try:
        payload = (True, fn(*args, **kwargs))
    except Exception as exc:
        payload = (False, exc)
    try:
        data = pickle.dumps(payload)
    except Exception:
        data = b""
    with os.fdopen(write_end, "wb") as out:
        out.write(data)


#: the child fork_warm() started and no call has taken yet: (pid, the call's pipe to it, the
#: answer's pipe from it, the pid of the process that started it)
_WARM: tuple[int, int, int, int] | None = None


def fork_warm(modules: tuple[str, ...]) -> None:
    """Fork a child now that imports ``modules`` and then waits for one call of
    :func:`forked_warm`, where :func:`kernel_threads` > 1 and the platform forks (else nothing).

    For a command that will hand a call to a child once its own imports are done (`delaycons
    analyze`'s exact derivation, which needs sympy): forked here, before them, the child loads
    sympy on the core the parent's imports leave idle, instead of beside the parent's root
    computations. A module that fails to import is left to the call. Unused, the child ends with
    :func:`release_warm` (or when the parent's end closes the call's pipe)."""
    global _WARM
    if _WARM is not None or kernel_threads() < 2 or not hasattr(os, "fork"):
        return
    call_read, call_write = os.pipe()
    answer_read, answer_write = os.pipe()

    def child():                                 # pragma: no cover - runs in the child
        for name in modules:
            try:
                importlib.import_module(name)
            except Exception:
                pass
        data = _read_call(call_read)
        if data is not None:
            fn, args, kwargs = pickle.loads(data)
            _answer(fn, args, kwargs, answer_write)
    pid = _fork(child, child_ends=(call_read, answer_write), parent_ends=(call_write, answer_read))
    if pid is not None:                          # (else no process to spare: forked() does it later)
        _WARM = (pid, call_write, answer_read, os.getpid())


def forked_warm(fn, *args, **kwargs) -> Forked:
    """:func:`forked`, in the child :func:`fork_warm` started where this process has one that no
    call has taken (its modules loaded or loading meanwhile). The call and its arguments go to it
    pickled, from a helper thread, as the child reads them only once its imports are done; where
    they do not pickle, the child ends and :func:`forked` does the call."""
    global _WARM
    warm, _WARM = _WARM, None
    if warm is None or warm[3] != os.getpid():
        return forked(fn, *args, **kwargs)
    pid, call_write, answer_read, _ = warm
    try:
        data = pickle.dumps((fn, args, kwargs))
    except Exception:
        _end_warm(warm)
        return forked(fn, *args, **kwargs)

    def send():
        try:
            with os.fdopen(call_write, "wb") as out:
                out.write(len(data).to_bytes(8, "little") + data)
        except OSError:                          # the child has gone: the parent then does the call
            pass
    threading.Thread(target=send, name="delaycons-warm-call", daemon=True).start()
    return Forked(fn, args, kwargs, pid=pid, fd=answer_read)


def _read_call(fd: int) -> bytes | None:
    """The call a warm child reads: its length in 8 bytes, then that many (not up to the pipe's
    end: a child the parent forks later holds a copy of the pipe's write end, so the end would
    come only with that child's). None where the pipe ends first (the parent went)."""
    data = bytearray()
    want = 8
    while len(data) < want:
        chunk = os.read(fd, min(want - len(data), 1 << 20))
        if not chunk:
            return None
        data += chunk
        if want == 8 and len(data) == 8:
            want += int.from_bytes(data, "little")
    return bytes(data[8:])


def release_warm() -> None:
    """End the child of :func:`fork_warm` if no call took it."""
    global _WARM
    warm, _WARM = _WARM, None
    if warm is not None and warm[3] == os.getpid():
        _end_warm(warm)


def _end_warm(warm: tuple[int, int, int, int]) -> None:
    """Kill and reap the warm child, as a cancelled :class:`Forked` call's."""
    pid, call_write, answer_read, _ = warm
    os.close(call_write)
    Forked(None, (), {}, pid=pid, fd=answer_read).cancel()
