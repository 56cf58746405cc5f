"""Tracking controllers: torques that make an agent follow the protocol's reference (q̇_r, q̈_r).

A :class:`TrackingController` is bound to one batched plant (agents of one kind) and their
gains. It may carry states of its own (the adaptive law's parameter estimates â) in a state
block of the layout. Registered in :data:`CONTROLLERS`; a model class names the controller
that drives it (``AgentModel.controller``).

``slotine-li`` (eqs. 10-11; Remark 2)
    τ = Y(q, q̇, q̇_r, q̈_r) â - K s,   â̇ = -Γ Y^T s,   s = q̇ - q̇_r (eq. 7).
``remark3`` (double integrators)
    τ = q̈_r - k s: the same law with M = I, C = 0 and known parameters, which gives Remark 3's
    closed loop and the sliding dynamics ṡ = -k s.
"""
from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar

import numpy as np

from .models import Plant
from .protocol import Reference

__all__ = ["CONTROLLERS", "Remark3", "SlotineLi", "TrackingController"]


class TrackingController(ABC):
    """A tracking law for the N agents of one batched plant.

    Parameters
    ----------
    plant : Plant
    gains : dict of (N,) arrays
        Per-agent gains: ``K``, ``Gamma``, ``k`` and the initial estimate ``ahat0``.

    Arrays are coordinate-major like the state: q, q̇ and τ are (m, N), states (width, N).

    Class attributes
    ----------------
    name : str
    state : str or None
        The name of its state block, or None when it has no states.
    """

    name: ClassVar[str]
    state: ClassVar[str | None] = None

    def __init__(self, plant: Plant, gains: dict[str, np.ndarray]):
        self.plant = plant
        self.gains = gains

    @classmethod
    def state_width(cls, plant: Plant) -> int:
        """Columns of its state block for this plant (0 without states)."""
        return 0

    def initial_state(self) -> np.ndarray:
        """(state_width, N) initial values of its states."""
        return np.zeros((0, self.plant.n))

    @abstractmethod
    def evaluate(self, q, qdot, state, ref: Reference, tau: np.ndarray, state_rate: np.ndarray | None) -> None:
        """Write τ (m, N) into ``tau`` and its states' rates into ``state_rate``."""

    @abstractmethod
    def local_rate(self) -> tuple[str, np.ndarray]:
        """(label, (N,) magnitudes) of the fastest undelayed closed-loop rate the law creates
        (for the stability limit of a step)."""

    def subset(self, idx: np.ndarray) -> "TrackingController":
        """The controller of the agents at positions ``idx`` of its plant."""
        return type(self)(self.plant.subset(idx), {k: v[idx] for k, v in self.gains.items()})


class SlotineLi(TrackingController):
    """τ = Y â - K s and â̇ = -Γ Y^T s (eqs. 10-11), K = K_i I and Γ = Γ_i I."""

    name: ClassVar[str] = "slotine-li"
    state: ClassVar[str | None] = "ahat"

    def __init__(self, plant, gains):
        super().__init__(plant, gains)
        # K over the m rows of s and -Gamma over the p rows of Y^T s, as whole arrays: numpy
        # broadcasting an (N,) operand over rows costs twice a same-shape operation
        self._rows_k = np.tile(gains["K"], (plant.m, 1))
        self._rows_minus_gamma = np.tile(-gains["Gamma"], (plant.p, 1))

    @classmethod
    def state_width(cls, plant):
        return plant.p

    def initial_state(self):
        return np.broadcast_to(self.gains["ahat0"], (self.plant.p, self.plant.n)).copy()

    def evaluate(self, q, qdot, state, ref, tau, state_rate):
        s = np.subtract(qdot, ref.velocity)                               # eq. (7)
        # Y â and Y^T s with Y = Y(q, q̇, q̇_r, q̈_r) of eq. (3)
        ya, yts = self.plant.regressor_products(q, qdot, ref.velocity, ref.acceleration, state, s)
        np.multiply(s, self._rows_k, s)
        np.subtract(ya, s, tau)                                           # eq. (10)
        np.multiply(yts, self._rows_minus_gamma, state_rate)              # eq. (11)

    def local_rate(self):
        return "K / lambda_min(M)", self.gains["K"] / self.plant.smallest_inertia()


class Remark3(TrackingController):
    """τ = q̈_r - k s (Remark 3), for unit-mass double integrators."""

    name: ClassVar[str] = "remark3"

    def evaluate(self, q, qdot, state, ref, tau, state_rate):
        np.subtract(qdot, ref.velocity, out=tau)
        tau *= -self.gains["k"]
        tau += ref.acceleration

    def local_rate(self):
        return "k", np.array(self.gains["k"])


#: name -> tracking controller class
CONTROLLERS = {cls.name: cls for cls in (SlotineLi, Remark3)}
