"""Error base classes the subpackages share, kept free of imports: every command loads this."""
from __future__ import annotations

__all__ = ["ShippableError"]


def _rebuilt(cls, message: str, state: dict):
    error = cls.__new__(cls)
    Exception.__init__(error, message)
    error.__dict__.update(state)
    return error


class ShippableError(Exception):
    """Mixin (first base) for an error whose constructor takes other arguments than its message:
    pickled as its message and attributes, so that it crosses from a pool worker to the parent.
    Pickled the default way, its unpickling calls the constructor with the message alone, which
    fails there and breaks the whole pool (a chart's CrossingRefinementError in a worker ended
    in BrokenProcessPool, an internal error, instead of the named failure)."""

    def __reduce__(self):
        return _rebuilt, (type(self), str(self), dict(self.__dict__))
