"""``python -m delaycons``: the same command line as the ``delaycons`` script."""
import sys

from delaycons.command import main

sys.exit(main())
