"""The BLAS thread policy of the analyses (:mod:`delaycons.threads`, shared with the simulator):
one thread where the matrices are small."""
from __future__ import annotations

from delaycons.threads import single_blas_thread

__all__ = ["single_blas_thread"]
