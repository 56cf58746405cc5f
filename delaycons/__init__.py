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

import os

from .lazy import lazy_names

__version__ = "0.2.0"

# In a source checkout the subpackages sit beside this folder, at the repository's top level (the
# product's layout); an installed wheel holds them inside it. When Python finds this folder first
# (``python -m delaycons`` run from the checkout, which puts the working directory first on the
# path), look for ``delaycons.analysis`` and the others in the checkout, so that the checkout's
# code runs whole instead of failing half-way between the two copies.
_checkout = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
if not os.path.isdir(os.path.join(os.path.dirname(os.path.abspath(__file__)), "analysis")) and all(
        os.path.isfile(os.path.join(_checkout, sub, "__init__.py")) for sub in ("analysis", "simulation", "reports")):
    __path__.append(_checkout)
del _checkout

#: name -> the module under ``delaycons`` that defines it (imported on first use)
_ENTRY_POINTS = {
    "Network": "analysis.network",
    "Leader": "analysis.network",
    "DelaySystem": "analysis.system",
    "check_network": "analysis.graph",
    "analyze_network": "analysis.summary",
    "rightmost_roots": "analysis.spectrum",
    "Scenario": "simulation.scenario",
    "simulate": "simulation.integrate",
    "SimulationResult": "simulation.results",
    "load_scenario": "reports.load",
    "verify": "reports.verify",
    "run_report": "reports.report",
    "main": "reports.cli",
}

__all__ = ["__version__", *_ENTRY_POINTS]

__getattr__, __dir__ = lazy_names(__name__, _ENTRY_POINTS)
