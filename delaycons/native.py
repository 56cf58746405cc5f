"""The package's compiled kernels (``delaycons/csrc``), reached through ctypes.

Kernels where numpy's cost is its number of calls or passes rather than its arithmetic:

* the paper's sampled step of planar arms without gravity (``armstep.c``;
  :class:`delaycons.simulation.native.NativeArmStep`);
* log det M(p) of a small delay system at many points (``logdet.c``; the argument-principle
  counts of :mod:`delaycons.analysis.spectrum.contour`);
* the delayed terms' reading and BiCGSTAB of one shift-invert solve on a large block
  (``shiftinvert.c``; :class:`delaycons.analysis.spectrum.collocation.ShiftInvert`).

The extension ``delaycons._native`` is built when the package is installed and a C compiler is
at hand; without one the package installs without it, :func:`available` is False and every
caller uses its numpy code, which gives the same results to rounding. ``DELAYCONS_NATIVE=0``
turns the compiled kernels off (to compare, or to rule them out).
"""
from __future__ import annotations

import ctypes
import os

__all__ = ["NATIVE_VARIABLE", "available", "built", "enabled", "function", "library"]

#: Environment variable that turns the compiled kernels off when set to 0 (or "no", "off", "false").
NATIVE_VARIABLE = "DELAYCONS_NATIVE"

_library: ctypes.CDLL | None = None
_loaded = False


def library() -> ctypes.CDLL | None:
    """The loaded extension (its C functions by name), or None when it is not built."""
    global _library, _loaded
    if not _loaded:
        _loaded = True
        try:
            from . import _native
        except ImportError:
            return None
        _library = ctypes.CDLL(_native.__file__)
    return _library


def enabled() -> bool:
    """Whether the environment allows the compiled kernels (:data:`NATIVE_VARIABLE`)."""
    return os.environ.get(NATIVE_VARIABLE, "").strip().lower() not in ("0", "no", "off", "false")


def built() -> bool:
    """Whether the extension is built and loadable (whatever the environment says)."""
    return library() is not None


def available() -> bool:
    """Whether the compiled kernels are built and allowed by the environment: what the callers use."""
    return enabled() and built()


def function(name: str, restype, argtypes: tuple):
    """The extension's C function ``name`` with its signature set, or None when the extension is
    not built (whether the environment allows it is the caller's :func:`available` or
    :func:`enabled`). Setting the signature again is cheap: callers bind once per kernel they make."""
    lib = library()
    if lib is None:
        return None
    fn = getattr(lib, name)
    fn.argtypes, fn.restype = argtypes, restype
    return fn
