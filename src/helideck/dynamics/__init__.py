"""Layer 3: statics, landing loads (and, later, dynamics and actuators)."""

from helideck.dynamics.statics import PointLoad, StaticsResult, actuator_forces, payload_forces, thesis_reactions
from helideck.dynamics.tyres import ContactPatch, GearLoads, Helicopter, contact_patch, gear_loads

__all__ = [
    "PointLoad",
    "StaticsResult",
    "actuator_forces",
    "payload_forces",
    "thesis_reactions",
    "ContactPatch",
    "GearLoads",
    "Helicopter",
    "contact_patch",
    "gear_loads",
]
