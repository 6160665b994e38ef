"""The plant: valve, cylinder and friction equations, the full model and the design model."""

from ehservo.plant.friction import steady_state_friction
from ehservo.plant.reduced import DesignModel
from ehservo.plant.servo import N_STATES, STATE_NAMES, STATE_SCALES, STATE_UNITS, initial_state, rhs

__all__ = [
    "N_STATES",
    "STATE_NAMES",
    "STATE_SCALES",
    "STATE_UNITS",
    "DesignModel",
    "initial_state",
    "rhs",
    "steady_state_friction",
]
