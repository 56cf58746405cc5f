"""The ``delaycons`` script's entry point (and ``python -m delaycons``'s).

The command line's libraries take about half a second to load (numpy, scipy, networkx; sympy
later, inside a command). Their import runs here inside a guard, so that a Ctrl-C while they
load ends as one during a command does, "delaycons: interrupted" and exit status 130, instead
of a traceback of whichever import it fell in.
"""
from __future__ import annotations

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
    return run(argv)
