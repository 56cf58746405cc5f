"""Turning results into plain JSON values: arrays to lists, complex to [re, im], NaN/inf to null."""
from __future__ import annotations

import json
import math

import numpy as np

__all__ = ["complex_pairs", "dumps", "plain"]


def plain(value):
    """Recursively convert numpy scalars/arrays and floats into JSON-safe Python values."""
    if isinstance(value, dict):
        return {str(k): plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [plain(v) for v in value]
    if isinstance(value, np.ndarray):
        return plain(value.tolist())
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        value = float(value)
        return value if math.isfinite(value) else None
    if isinstance(value, (complex, np.complexfloating)):
        return [plain(value.real), plain(value.imag)]
    return value


def complex_pairs(values) -> list[list[float]]:
    """Complex numbers as [re, im] pairs."""
    return [[float(z.real), float(z.imag)] for z in np.asarray(values, dtype=complex).ravel()]


def dumps(obj) -> str:
    return json.dumps(plain(obj), indent=2, allow_nan=False)
