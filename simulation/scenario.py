"""A complete scenario: the network, the robots, the initial state and the run settings.

``reports.load`` builds it from a file; the simulator takes it (or a batch of them) as given.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from delaycons.analysis.network import Network

__all__ = ["AgentModel", "ControllerSettings", "Scenario", "SimulationSettings",
           "MODEL_KINDS", "MODES", "HISTORIES"]

MODEL_KINDS = ("planar2", "double_integrator")
MODES = ("sampled", "continuous")
HISTORIES = ("zero", "constant")


@dataclass(frozen=True)
class AgentModel:
    """One agent's dynamics.

    ``kind`` is ``"planar2"`` (eq. 2, m = 2) with its minimal parameter vector ``a`` (4 entries,
    6 with gravity; see :mod:`simulation.arm`), or ``"double_integrator"`` (Remark 3, any m,
    ``a`` is None).
    """

    kind: str
    a: np.ndarray | None = None
    links: dict | None = field(default=None, compare=False)

    @property
    def gravity(self) -> bool:
        return self.a is not None and self.a.shape[0] == 6


@dataclass(frozen=True)
class ControllerSettings:
    """Gains of eqs. (10)-(11) and Remark 3: K_i = K I, Gamma_i = Gamma I, â_i(0) = ahat0,
    and the double integrators' gain k (Remark 3)."""

    K: float = 40.0
    Gamma: float = 2.0
    ahat0: float = 0.0
    k: float = 1.0


@dataclass(frozen=True)
class SimulationSettings:
    """duration (s), sample_period (s), mode ("sampled" or "continuous"), history for t < T_ij
    ("zero": the paper's convention; "constant": the signal's value at t = 0)."""

    duration: float = 40.0
    sample_period: float = 0.005
    mode: str = "sampled"
    history: str = "zero"


@dataclass(frozen=True)
class Scenario:
    """Network + per-agent models + initial state (q0, qdot0: (n, m)) + settings."""

    network: Network
    models: tuple[AgentModel, ...]
    q0: np.ndarray
    qdot0: np.ndarray
    controller: ControllerSettings = ControllerSettings()
    simulation: SimulationSettings = SimulationSettings()
    name: str = "scenario"
    description: str = ""
    has_initial_q: bool = True
    has_initial_qdot: bool = True
