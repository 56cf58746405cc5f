"""Pure computation in time: agent models, observer, controller, delay buffers and the network
integrator, plus the built-in scenarios (package data)."""
from .integrate import SimulationDiverged, simulate
from .results import SimulationResult
from .scenario import AgentModel, ControllerSettings, Scenario, SimulationSettings

__all__ = ["AgentModel", "ControllerSettings", "Scenario", "SimulationDiverged", "SimulationResult",
           "SimulationSettings", "simulate"]
