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
def started(script):
    """The Python ``script`` running in a session of its own, stdout piped; on leaving, everything
    left in that session is killed."""
    proc = subprocess.Popen([sys.executable, str(script)], stdout=subprocess.PIPE, text=True, start_new_session=True)
    try:
        yield proc
    finally:
        try:
            os.killpg(proc.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        proc.stdout.close()


def kill_and_wait(proc, pids, timeout: float = 20.0) -> list[int]:
    """SIGKILL ``proc``, then wait up to ``timeout`` s for ``pids`` to exit; those still running."""
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=30)
    deadline = time.monotonic() + timeout
    while any(running(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.05)
    return [p for p in pids if running(p)]
