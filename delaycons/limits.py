"""Limits every command shares: how much memory one computation may allocate, and the range
of magnitudes a number of a scenario may take."""
from __future__ import annotations

import os

__all__ = ["LimitError", "MAX_MAGNITUDE", "MIN_POSITIVE", "MemoryLimitExceeded", "memory_budget",
           "require_memory"]

#: Largest magnitude of a number of a scenario (a weight, a delay, a gain), and the smallest
#: positive one (its reciprocal stays below MAX_MAGNITUDE). Far inside float64's range, so that
#: products of a few of them (w T, a determinant's terms) stay finite. A scaling (a study's
#: gain, a chart's axis) must keep its results in this range too.
MAX_MAGNITUDE = 1e100
MIN_POSITIVE = 1.0 / MAX_MAGNITUDE


class LimitError(ValueError):
    """A limit setting that cannot be read; the message names it."""


class MemoryLimitExceeded(ValueError):
    """A computation whose arrays would not fit :func:`memory_budget`; the message gives both sizes."""


def memory_budget() -> int:
    """Bytes a single computation may allocate: ``DELAYCONS_MEMORY_LIMIT`` (bytes, or with a
    suffix K, M, G) when set, else half of this machine's physical memory."""
    text = os.environ.get("DELAYCONS_MEMORY_LIMIT", "").strip()
    if text:
        scale = {"K": 2**10, "M": 2**20, "G": 2**30}.get(text[-1].upper(), 1)
        try:
            value = int(float(text[:-1] if scale > 1 else text) * scale)
        except ValueError:
            raise LimitError(f"DELAYCONS_MEMORY_LIMIT must be a number of bytes (e.g. 8G), got {text!r}") from None
        if value <= 0:
            raise LimitError(f"DELAYCONS_MEMORY_LIMIT must be positive, got {text!r}")
        return value
    try:
        return int(os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") // 2)
    except (ValueError, OSError, AttributeError):
        return 8 * 2**30


def require_memory(needed: float, what: str) -> int:
    """Refuse, before allocating, a computation whose arrays need ``needed`` bytes beyond
    :func:`memory_budget`; ``what`` names them ("the crossing search's ... eigenproblems").
    Returns the budget (bytes) for callers that size their batches by it."""
    budget = memory_budget()
    if needed > budget:
        where = ("set by DELAYCONS_MEMORY_LIMIT" if os.environ.get("DELAYCONS_MEMORY_LIMIT", "").strip()
                 else "half the machine's memory; set DELAYCONS_MEMORY_LIMIT to change it")
        raise MemoryLimitExceeded(f"{what} need {needed / 2**30:.3g} GiB, more than the {budget / 2**30:.3g} GiB "
                                  f"allowed ({where})")
    return budget
