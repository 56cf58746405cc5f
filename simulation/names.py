"""The names a scenario file chooses its run settings from.

They live apart from the integrators and delay lines that implement them, so that reading and
checking a file (``delaycons check`` / ``analyze``) loads no integrator.
"""
from __future__ import annotations

__all__ = ["HISTORIES", "MODES"]

#: The simulation modes (``simulation.mode``); simulation.steppers.STEPPERS has one stepper each.
MODES = ("sampled", "continuous")
#: What a link delivers before t = T_ij (``simulation.history``); simulation.links reads them.
HISTORIES = ("zero", "constant")
