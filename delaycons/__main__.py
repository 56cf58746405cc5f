"""``python -m delaycons``: the same command line as the ``delaycons`` script."""
import sys

from delaycons.reports.cli import main

sys.exit(main())
