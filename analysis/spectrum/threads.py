"""The thread policy of the analyses (:mod:`delaycons.threads`, shared with the simulator): one
BLAS thread where the matrices are small, and a helper thread for calls that release the GIL."""
from __future__ import annotations

from delaycons.threads import beside, kernel_threads, single_blas_thread

__all__ = ["beside", "kernel_threads", "single_blas_thread"]
