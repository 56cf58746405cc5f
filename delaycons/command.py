"""The ``delaycons`` script's entry point (and ``python -m delaycons``'s).

The command line's libraries take about half a second to load (numpy, scipy, networkx; sympy
later, inside a command). Their import runs here inside a guard, so that a Ctrl-C while they
load ends as one during a command does, "delaycons: interrupted" and exit status 130, instead
of a traceback of whichever import it fell in. When the command ends, what is alive is frozen
out of the garbage collector (the exit then frees it untraced).

Every command runs with one BLAS thread (:mod:`delaycons.reports.cli`), so OpenBLAS is told so
before numpy and scipy load it (``OPENBLAS_NUM_THREADS``, where the caller has not set it): else
each of their two OpenBLAS libraries starts a pool of threads that spin for a while after the
load and after each call, and on this 2-core machine the import of numpy and scipy.linalg with
two eigenproblems took 0.43-0.54 s of CPU against 0.23-0.31 s without the pools, in part while
a command's forked children want the cores (`delaycons analyze` on a 10-agent complete digraph
of strong links, 8 runs each way: 3.96 s of CPU against 4.5, and 2.39 s of wall against 2.51).

`delaycons analyze` derives its exact limits with sympy in a forked child. That child is forked
here, before the imports (:func:`delaycons.threads.fork_warm`), and loads sympy and
``analysis.symbolic`` on the core they leave idle (not scipy: it gets the links as plain arrays,
:mod:`delaycons.analysis.verdicts`); the command hands it the derivation when it gets there.
"""
from __future__ import annotations

import gc
import os
import sys

__all__ = ["main"]

#: Exit status of an interrupted command (128 + SIGINT), as :mod:`delaycons.reports.cli` returns it.
EXIT_INTERRUPTED = 130
#: What the child of an `analyze` command imports while the parent loads the command line: its
#: exact derivation's modules (:func:`delaycons.analysis.summary.analyze_network`).
WARM_MODULES = ("sympy", "delaycons.analysis.symbolic")


def _derives_exactly(argv) -> bool:
    """Whether the command is `delaycons analyze` (not its help), which hands its exact
    derivation to a child."""
    words = list(sys.argv[1:] if argv is None else argv)
    return words[:1] == ["analyze"] and not {"-h", "--help"} & set(words)


def main(argv=None) -> int:
    """Load the command line and run one command; returns its exit status."""
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    release = None
    try:
        try:
            from delaycons import threads
            release = threads.release_warm
            if _derives_exactly(argv):
                threads.fork_warm(WARM_MODULES)
            from delaycons.reports.cli import main as run
        except KeyboardInterrupt:
            print("delaycons: interrupted", file=sys.stderr)
            return EXIT_INTERRUPTED
        status = run(argv)
    finally:
        if release is not None:
            release()
    # the command is the process's last act: what it leaves alive needs no garbage collection,
    # which the interpreter's exit would run over every object of numpy, scipy and networkx
    # (0.1-0.2 s, a tenth of `delaycons analyze` on a small network); frozen, it is freed
    # without being traced
    gc.freeze()
    return status
