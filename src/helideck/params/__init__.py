"""Layer 1: immutable, validated parameter records and the shipped presets."""

from helideck.params.records import Design, Geometry, Limits, Orientation
from helideck.params.presets import available_presets, design_from_mapping, load_preset

__all__ = [
    "Design",
    "Geometry",
    "Limits",
    "Orientation",
    "available_presets",
    "design_from_mapping",
    "load_preset",
]
