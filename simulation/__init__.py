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
"""
from .channels import (DELAY_PROCESSES, Channel, ChannelSpecError, ConstantDelay, LinkChannels, Receiver,
                       SinusoidDelay, TraceDelay, UniformDelay)
from .controllers import CONTROLLERS, Remark3, SlotineLi, TrackingController
from .integrate import SimulationDiverged, SimulationTooLarge, simulate
from .models import MODELS, AgentModel, DoubleIntegrator, ModelSpecError, Planar2Arm, standard_arms
from .protocol import PROTOCOLS, FirstOrderProtocol, PaperProtocol, Protocol, SecondOrderProtocol, protocol_class
from .results import LinkStatistics, RunSettings, RunStatistics, SimulationResult
from .scenario import ControllerSettings, Scenario, SimulationSettings
from .steppers import STEPPERS

__all__ = ["AgentModel", "CONTROLLERS", "Channel", "ChannelSpecError", "ConstantDelay", "ControllerSettings",
           "DELAY_PROCESSES", "DoubleIntegrator", "LinkChannels", "LinkStatistics", "MODELS", "ModelSpecError",
           "FirstOrderProtocol", "PROTOCOLS", "PaperProtocol", "SecondOrderProtocol", "Planar2Arm", "Protocol", "Receiver", "Remark3", "RunSettings",
           "RunStatistics", "STEPPERS", "Scenario", "SimulationDiverged", "SimulationResult",
           "SimulationSettings", "SimulationTooLarge", "SinusoidDelay", "SlotineLi", "TraceDelay",
           "TrackingController", "UniformDelay", "protocol_class", "simulate", "standard_arms"]
