"""Large sparse products split across threads.

A continuous-mode step of a large network spends most of its time in one product per stage: a
constant CSR matrix (the links' interpolation weights, :meth:`simulation.links.DelayLines.sums`)
times the window of recent points: for 10,000 double integrators on 6 links each, 1.44 million
nonzeros and 3.5-4.5 ms. scipy's CSR product releases the GIL, so blocks of the matrix's rows
multiplied in threads run at once on separate cores: 2.6 ms in two threads on this project's
2-core machine. Each row's sum is computed exactly as in the whole product (the same terms in
the same order), so the result is bit-identical to ``matrix @ x``.

How many threads: :func:`delaycons.threads.kernel_threads` (the ``DELAYCONS_THREADS`` and
``OMP_NUM_THREADS`` variables; a study's workers use one). Products below
:data:`SPLIT_NONZEROS` stay whole: handing a block to a thread costs tens of microseconds.
"""
from __future__ import annotations

import numpy as np

from delaycons.threads import beside, kernel_threads

__all__ = ["SPLIT_NONZEROS", "RowSplitProduct", "product"]

#: Fewest nonzeros a product is split at (about 0.6 ms of work at 3 ns a nonzero); a product uses
#: one thread per half of them, at most kernel_threads().
SPLIT_NONZEROS = 200_000
#: Blocks per thread: the caller takes over blocks no helper has started, a quarter of a thread's
#: share at a time.
BLOCKS_PER_THREAD = 4


class RowSplitProduct:
    """y = A x for a CSR matrix A, its rows cut into blocks of about equal nonzeros.

    Helper threads take the blocks from the front while the caller multiplies them from the
    back, taking over any a helper has not started (:class:`delaycons.threads.Beside`): where
    the other cores are busy the caller does nearly all of it instead of waiting for them.

    Parameters
    ----------
    matrix : scipy.sparse.csr_matrix
    blocks : int
        How many (>= 2).
    """

    def __init__(self, matrix, blocks: int):
        self.shape = matrix.shape
        indptr = matrix.indptr
        # block b holds rows [cut[b], cut[b + 1]): the first row whose nonzeros reach b/blocks of all
        targets = np.arange(1, int(blocks)) * (matrix.nnz / int(blocks))
        cut = np.concatenate([[0], np.searchsorted(indptr, targets), [matrix.shape[0]]])
        self.cut = np.maximum.accumulate(cut)
        self.blocks = [matrix[int(a):int(b)] for a, b in zip(self.cut[:-1], self.cut[1:])]

    def __call__(self, x: np.ndarray) -> np.ndarray:
        offered = [beside(block.dot, x) for block in self.blocks[:-1]]
        parts = [self.blocks[-1].dot(x)]
        parts.extend(call.result() for call in reversed(offered))
        return np.concatenate(parts[::-1])


def product(matrix):
    """A callable x -> matrix @ x: :class:`RowSplitProduct` for a large CSR matrix when more than
    one kernel thread is allowed, else the matrix's own product."""
    threads = min(kernel_threads(), 2 * matrix.nnz // SPLIT_NONZEROS)
    if threads > 1 and matrix.shape[0] >= BLOCKS_PER_THREAD * threads:
        return RowSplitProduct(matrix, BLOCKS_PER_THREAD * threads)
    return matrix.dot
