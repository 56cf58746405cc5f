"""Names a package offers from its modules, each imported on first use (PEP 562).

``import delaycons``, ``delaycons.analysis`` and ``delaycons.simulation`` list what they offer
without importing it: importing one module of the package then loads only what that module needs
(reading a scenario does not load the simulator; the child that `delaycons analyze` forks for its
exact derivation imports ``analysis.symbolic`` without the graph layer's scipy.sparse).
"""
from __future__ import annotations

import importlib
import sys
from typing import Mapping

__all__ = ["lazy_names"]


def lazy_names(package: str, names: Mapping[str, str]):
    """``(__getattr__, __dir__)`` for the package ``package`` (its ``__name__``): ``names`` maps
    each name it offers to the module under it that defines the name (``"graph"`` for
    ``package.graph``). A name is imported on first access and then kept in the package."""
    namespace = sys.modules[package].__dict__

    def __getattr__(name: str):
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        namespace[name] = value
        return value

    def __dir__():
        return sorted(set(namespace) | set(names))

    return __getattr__, __dir__
