"""Process helpers of the tests that kill a command with SIGKILL and watch its pool's workers (a
module, not a test file: pytest does not collect it)."""
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager


def running(pid: int) -> bool:
    """The process exists and has not exited (a zombie only waits to be reaped)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="utf-8") as fh:
            return fh.read().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False
    except OSError:                       # no /proc: whether the pid exists at all
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        return True


def children(pid: int) -> list[int]:
    """Processes whose parent is ``pid`` (from /proc)."""
    out = []
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat", encoding="utf-8") as fh:
                    fields = fh.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                out.append(int(entry))
    return out


@contextmanager
def started(script, *args, stderr: bool = False):
    """The Python ``script`` with ``args`` running in a session of its own, stdout piped (and
    stderr with ``stderr=True``); on leaving, everything left in that session is killed."""
    proc = subprocess.Popen([sys.executable, str(script), *map(str, args)], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE if stderr else None, text=True, start_new_session=True)
    try:
        yield proc
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.communicate()


def wait_for_children(pid: int, count: int, timeout: float = 30.0) -> list[int]:
    """The children of ``pid`` once there are ``count`` of them (or those there are at ``timeout``)."""
    deadline = time.monotonic() + timeout
    found = children(pid)
    while len(found) < count and time.monotonic() < deadline:
        time.sleep(0.05)
        found = children(pid)
    return found


def still_running(pids, timeout: float = 3.0) -> list[int]:
    """Wait up to ``timeout`` s for ``pids`` to exit; those still running."""
    deadline = time.monotonic() + timeout
    while any(running(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return [p for p in pids if running(p)]


def kill_and_wait(proc, pids, timeout: float = 20.0) -> list[int]:
    """SIGKILL ``proc``, then wait up to ``timeout`` s for ``pids`` to exit; those still running."""
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    return still_running(pids, timeout)
