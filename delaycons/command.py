"""The ``delaycons`` script's entry point (and ``python -m delaycons``'s).

The command line's libraries take about half a second to load (numpy, scipy, networkx; sympy
later, inside a command). Their import runs here inside a guard, so that a Ctrl-C while they
load ends as one during a command does, "delaycons: interrupted" and exit status 130, instead
of a traceback of whichever import it fell in. When the command ends, what is alive is frozen
out of the garbage collector (the exit then frees it untraced).
"""
from __future__ import annotations

import gc
import sys

__all__ = ["main"]

#: Exit status of an interrupted command (128 + SIGINT), as :mod:`delaycons.reports.cli` returns it.
EXIT_INTERRUPTED = 130


def main(argv=None) -> int:
    """Load the command line and run one command; returns its exit status."""
    try:
        from delaycons.reports.cli import main as run
    except KeyboardInterrupt:
        print("delaycons: interrupted", file=sys.stderr)
        return EXIT_INTERRUPTED
    status = run(argv)
    # the command is the process's last act: what it leaves alive needs no garbage collection,
    # which the interpreter's exit would run over every object of numpy, scipy and networkx
    # (0.1-0.2 s, a tenth of `delaycons analyze` on a small network); frozen, it is freed
    # without being traced
    gc.freeze()
    return status
