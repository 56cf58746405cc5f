"""A complete scenario: the network, the agents' models, the initial state and the run settings.

``reports.load`` builds it from a file; the simulator takes it (or a batch of them) as given.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from delaycons.analysis.network import Network

from .channels import LinkChannels
from .models import AgentModel
from .names import HISTORIES, MODES

__all__ = ["ControllerSettings", "HISTORIES", "MODES", "Scenario", "SimulationSettings"]


@dataclass(frozen=True)
class ControllerSettings:
    """Gains of eqs. (10)-(11) and Remark 3: K_i = K I, Gamma_i = Gamma I, â_i(0) = ahat0 (every
    entry), and the double integrators' gain k (Remark 3)."""

    K: float = 40.0
    Gamma: float = 2.0
    ahat0: float = 0.0
    k: float = 1.0

    def __post_init__(self):
        for name in ("K", "Gamma", "k"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
                raise ValueError(f"controller.{name} must be a finite number > 0 (a gain), got {value!r}")
        if isinstance(self.ahat0, bool) or not isinstance(self.ahat0, (int, float)) or not math.isfinite(self.ahat0):
            raise ValueError(f"controller.ahat0 must be a finite number, got {self.ahat0!r}")


@dataclass(frozen=True)
class SimulationSettings:
    """duration (s, or None for "auto": chosen by the verification layer from the predicted
    rates, see ``reports.verify.resolve_duration``), sample_period (s), mode (a key of
    ``steppers.STEPPERS``: "sampled" or "continuous"), history for t < T_ij ("zero": the paper's
    convention; "constant": the signal's value at t = 0)."""

    duration: float | None = None
    sample_period: float = 0.005
    mode: str = "sampled"
    history: str = "zero"


@dataclass(frozen=True)
class Scenario:
    """Network + per-agent models + initial state + settings.

    Parameters
    ----------
    network : Network
    models : tuple of AgentModel
        One per agent, in label order (agent i is ``models[i - 1]``).
    q0, qdot0 : (n, m) arrays
        q_i(0) and q̇_i(0); the observer starts at v_i(0) = q̇_i(0) (eq. 4). Stored read-only.
    controller, simulation : settings
    name, description : str
    has_initial_q, has_initial_qdot : bool
        Whether the file gave them (v̄ needs the initial velocities).
    channels : LinkChannels or None
        Each link's delay process, losses, receiver and assumed delay, and the scenario's seed
        (:mod:`simulation.channels`); None for the paper's links (constant, exactly known
        delays). Their nominal delays are the network's delays.
    """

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
    channels: LinkChannels | None = None

    def __post_init__(self):
        shape = (self.network.n, self.network.dof)
        for label in ("q0", "qdot0"):
            arr = np.array(getattr(self, label), dtype=float)
            if arr.shape != shape:
                raise ValueError(f"{label} must have shape {shape}, got {arr.shape}")
            arr.setflags(write=False)
            object.__setattr__(self, label, arr)
        models = tuple(self.models)
        if len(models) != self.network.n or not all(isinstance(mod, AgentModel) for mod in models):
            raise ValueError(f"models must hold one AgentModel per agent ({self.network.n}), got {len(models)}")
        object.__setattr__(self, "models", models)
        ch = self.channels
        if ch is not None:
            if not isinstance(ch, LinkChannels):
                raise ValueError(f"channels must be a LinkChannels, got {type(ch).__name__}")
            lead = self.network.leader
            e0 = 0 if lead is None else lead.to.size
            if len(ch.edges) != self.network.num_edges or len(ch.leader) != e0:
                raise ValueError(f"channels must hold one channel per link ({self.network.num_edges} links, {e0} "
                                 f"leader links), got {len(ch.edges)} and {len(ch.leader)}")
            if not (np.array_equal(ch.nominal_delay, self.network.delay)
                    and (lead is None or np.array_equal(ch.leader_nominal_delay, lead.delay))):
                raise ValueError("the channels' nominal delays must be the network's delays")

    def with_channels(self, channels: LinkChannels | None, *, name: str | None = None) -> "Scenario":
        """The same scenario on other channels of the same links: the network's delays become
        the channels' nominal delays (None: the paper's links at the current delays)."""
        net = self.network
        if channels is None:
            return replace(self, channels=None, name=self.name if name is None else name)
        lead = net.leader
        if lead is not None:
            lead = replace(lead, delay=channels.leader_nominal_delay)
        network = Network(n=net.n, dof=net.dof, to=net.to, frm=net.frm, w=net.w, b=net.b,
                          delay=channels.nominal_delay, leader=lead, name=net.name)
        return replace(self, network=network, channels=channels, name=self.name if name is None else name)

    @property
    def assumed_delays(self) -> tuple[np.ndarray, np.ndarray] | None:
        """(T̂ (E,), T̂_0 (E0,)): the delays eq. (6)/(23) compensates with, or None when they are
        the network's own (the paper's case)."""
        if self.channels is None or not self.channels.mismatched:
            return None
        return self.channels.assumed_delay, self.channels.leader_assumed_delay

    @property
    def ideal_links(self) -> bool:
        """Every link is the paper's: a constant delay, nothing lost, no receiver buffer."""
        return self.channels is None or self.channels.ideal
