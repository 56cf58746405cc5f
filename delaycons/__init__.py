"""delaycons: second-order consensus of networked mechanical systems with communication delays.

The toolkit of Wang & Cheng's scheme (a distributed velocity observer with delayed neighbour data,
a Slotine-Li adaptive controller with a delay-compensated reference velocity) and of the checks
of its claims: graph conditions, symbolic derivation, frequency domain and time domain.

Subpackages
-----------
``delaycons.analysis``
    Pure computation on the network: graph conditions (Lemma 1), the delay system M(p) and its
    characteristic roots, symbolic and frequency-domain views.
``delaycons.simulation``
    Pure computation in time: agent models, protocol, tracking controllers, delay lines, steppers.
``delaycons.reports``
    Scenario files, the command line, JSON, reports and figures.

The main entry points are available from here and are imported on first use, so that
``import delaycons`` stays fast::

    import delaycons
    sc = delaycons.load_scenario("network.yaml")
    check = delaycons.check_network(sc.network, sc.qdot0)
    run = delaycons.simulate(sc)
"""
from __future__ import annotations

import importlib

__version__ = "0.2.0"

#: name -> module that defines it (imported lazily by ``__getattr__``)
_ENTRY_POINTS = {
    "Network": "delaycons.analysis.network",
    "Leader": "delaycons.analysis.network",
    "DelaySystem": "delaycons.analysis.system",
    "check_network": "delaycons.analysis.graph",
    "analyze_network": "delaycons.analysis.summary",
    "rightmost_roots": "delaycons.analysis.spectrum",
    "Scenario": "delaycons.simulation.scenario",
    "simulate": "delaycons.simulation.integrate",
    "SimulationResult": "delaycons.simulation.results",
    "load_scenario": "delaycons.reports.load",
    "verify": "delaycons.reports.verify",
    "run_report": "delaycons.reports.report",
    "main": "delaycons.reports.cli",
}

__all__ = ["__version__", *_ENTRY_POINTS]


def __getattr__(name: str):
    module = _ENTRY_POINTS.get(name)
    if module is None:
        raise AttributeError(f"module 'delaycons' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__():
    return sorted(set(globals()) | set(_ENTRY_POINTS))
