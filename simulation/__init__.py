"""Pure computation in time: agent models, the consensus protocol, tracking controllers, delay
lines, steppers and the network simulator, plus the built-in scenarios (package data).

Modules, one concept each:

- ``simulation.arm``: the 2-DOF planar arm's maths (minimal parameters, M, C, g, regressor).
- ``simulation.models``: agent models as a registry (:data:`MODELS`), each with a batched plant.
- ``simulation.protocol``: consensus protocols (:data:`PROTOCOLS`): the paper's observer and
  reference velocity (eqs. 4, 6; 21, 23).
- ``simulation.controllers``: tracking controllers (:data:`CONTROLLERS`): Slotine-Li
  (eqs. 10-11) and Remark 3's.
- ``simulation.links``: delay lines (constant delays, history, one-sided interpolation).
- ``simulation.channels``: real links: delay processes, losses, receivers (latest sample,
  Remark 1's time-stamped buffer), assumed delays, the scenario's seed.
- ``simulation.packets``: delay lines of links that deliver samples (sampled mode).
- ``simulation.layout``: the named layout of the packed state.
- ``simulation.closed_loop``: a batch of scenarios as one flattened closed loop.
- ``simulation.steppers``: steppers (:data:`STEPPERS`): sampled zero-order hold, continuous RK4.
- ``simulation.integrate``: :func:`simulate`.
- ``simulation.results``: :class:`SimulationResult` and its outputs.
- ``simulation.scenario``: :class:`Scenario` and its settings.

The names below are imported from their modules on first use, so that reading a scenario file
(which needs the models and channels only) does not load the simulator.
"""
from __future__ import annotations

from delaycons.lazy import lazy_names

#: name -> the module (under ``delaycons.simulation``) that defines it
_NAMES = {
    **dict.fromkeys(("DELAY_PROCESSES", "Channel", "ChannelSpecError", "ConstantDelay", "LinkChannels", "Receiver",
                     "SinusoidDelay", "TraceDelay", "UniformDelay"), "channels"),
    **dict.fromkeys(("CONTROLLERS", "Remark3", "SlotineLi", "TrackingController"), "controllers"),
    **dict.fromkeys(("SimulationDiverged", "SimulationTooLarge", "simulate"), "integrate"),
    **dict.fromkeys(("MODELS", "AgentModel", "DoubleIntegrator", "ModelSpecError", "Planar2Arm", "standard_arms"),
                    "models"),
    **dict.fromkeys(("PROTOCOLS", "FirstOrderProtocol", "PaperProtocol", "Protocol", "SecondOrderProtocol",
                     "protocol_class"), "protocol"),
    **dict.fromkeys(("LinkStatistics", "RunSettings", "RunStatistics", "SimulationResult"), "results"),
    **dict.fromkeys(("ControllerSettings", "Scenario", "SimulationSettings"), "scenario"),
    "STEPPERS": "steppers",
}

__all__ = sorted(_NAMES)
__getattr__, __dir__ = lazy_names(__name__, _NAMES)
