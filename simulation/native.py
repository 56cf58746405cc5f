"""The compiled sampled step of planar arms (``delaycons/csrc/armstep.c``), reached through ctypes.

:class:`NativeArmStep` computes what :class:`simulation.kernels.SampledArmStep` computes (the
paper's protocol, Slotine-Li's law and the held RK4 plant step for arms without gravity, on
constant links whose delays are whole samples), with the same ``evaluate`` / ``advance``
interface, in two calls into C a step instead of about forty numpy calls. The results agree
with the numpy kernels up to rounding (the sums and products are taken in another order).

The kernel is part of the optional extension of :mod:`delaycons.native` (built where a C
compiler is at hand; ``DELAYCONS_NATIVE=0`` turns it off); without it the simulator uses its
numpy kernels.
"""
from __future__ import annotations

import ctypes

import numpy as np

from .. import native as _native
from ..native import NATIVE_VARIABLE, enabled

__all__ = ["NATIVE_VARIABLE", "NativeArmStep", "available", "built", "enabled"]

_P, _I = ctypes.POINTER(ctypes.c_double), ctypes.POINTER(ctypes.c_int64)


class _Arm(ctypes.Structure):
    """Mirror of ``dc_arm`` in armstep.c (checked against the C side's size on loading)."""

    _fields_ = [("n", ctypes.c_int64), ("e", ctypes.c_int64), ("slots", ctypes.c_int64),
                ("substeps", ctypes.c_int64), ("h", ctypes.c_double), ("hs", ctypes.c_double),
                ("a", _P), ("K", _P), ("Gamma", _P), ("d_w", _P), ("d_b", _P), ("d_t", _P),
                ("to", _I), ("frm", _I), ("lag", _I), ("w", _P), ("b", _P),
                ("ring", _P), ("sums", _P), ("tau", _P), ("next", _P)]


def _load() -> ctypes.CDLL | None:
    """The extension with the arm step's signatures set, or None when it is not built or its
    struct layout is not this mirror's (a stale build: never call it with the wrong layout)."""
    global _checked
    lib = _native.library()
    if lib is None:
        return None
    if _checked is None:
        _checked = _native.function("dc_arm_struct_size", ctypes.c_int64, ())() == ctypes.sizeof(_Arm)
        _native.function("dc_arm_evaluate", None, (ctypes.POINTER(_Arm), ctypes.c_int64, ctypes.c_void_p))
        _native.function("dc_arm_advance", None, (ctypes.POINTER(_Arm), ctypes.c_void_p))
    return lib if _checked else None


_checked: bool | None = None


def built() -> bool:
    """Whether the compiled arm step is built and loadable (whatever the environment says)."""
    return _load() is not None


def available() -> bool:
    """Whether the compiled arm step is built and allowed by the environment: what the
    simulator uses."""
    return _native.enabled() and built()


def _doubles(values, shape) -> np.ndarray:
    out = np.ascontiguousarray(np.broadcast_to(np.asarray(values, dtype=float), shape), dtype=float)
    return out.copy() if out.base is not None else out


class NativeArmStep:
    """The sampled step of :class:`simulation.kernels.SampledArmStep`, compiled.

    Takes the same keyword arguments (see there); ``evaluate(k, x)`` returns τ (2, n) (a view,
    valid until the next call) and ``advance(k, x)`` moves x (10, n, C-contiguous floats) from
    t_k to t_k + h in place. Raises RuntimeError when the extension is not available.
    """

    def __init__(self, *, a, K, Gamma, d_w, d_b, d_t, to, frm, w, b, lag, history, h, substeps):
        lib = _load()
        if lib is None:
            raise RuntimeError("the compiled arm step (delaycons._native) is not built")
        a = np.asarray(a, dtype=float)
        n = self.n = a.shape[0]
        to, frm, lag = (np.ascontiguousarray(v, dtype=np.int64) for v in (to, frm, lag))
        e = to.size
        self.h, self.substeps = float(h), int(substeps)
        slots = int(lag.max(initial=0)) + 1
        keep = self._keep = {
            "a": np.ascontiguousarray(a[:, :4].T), "to": to, "frm": frm, "lag": lag,
            "w": _doubles(w, (e,)), "b": _doubles(b, (e,)),
            "ring": np.tile(np.asarray(history, dtype=float)[None], (slots, 1, 1)),
            "sums": np.zeros((6, n)), "tau": np.zeros((2, n)), "next": np.zeros((6, n)),
        }
        for name, value in (("K", K), ("Gamma", Gamma), ("d_w", d_w), ("d_b", d_b), ("d_t", d_t)):
            keep[name] = _doubles(value, (n,))
        fields = {name: arr.ctypes.data_as(_I if arr.dtype == np.int64 else _P) for name, arr in keep.items()}
        self._arm = _Arm(n=n, e=e, slots=slots, substeps=self.substeps, h=self.h, hs=self.h / self.substeps,
                         **fields)
        #: τ(t_k) after :meth:`evaluate`
        self.tau = keep["tau"]
        #: evaluations of the controls so far (one per sample)
        self.statistics = {"rhs_evaluations": 0}
        self.evaluate, self.advance = self._compile(lib)

    def _compile(self, lib):
        """(evaluate, advance) as closures; x's address is looked up once per array."""
        arm, tau, statistics = ctypes.byref(self._arm), self.tau, self.statistics
        c_evaluate, c_advance = lib.dc_arm_evaluate, lib.dc_arm_advance
        n = self.n
        seen: list = [None, 0]                   # the last x and its address

        def address(x) -> int:
            if x is not seen[0]:
                if not (isinstance(x, np.ndarray) and x.dtype == np.float64 and x.shape == (10, n)
                        and x.flags.c_contiguous and x.flags.writeable):
                    raise ValueError(f"the arm state must be a writeable C-contiguous (10, {n}) float array")
                seen[0], seen[1] = x, x.ctypes.data
            return seen[1]

        def evaluate(k, x):
            c_evaluate(arm, k, address(x))
            statistics["rhs_evaluations"] += 1
            return tau

        def advance(k, x):
            c_advance(arm, address(x))

        return evaluate, advance
