"""Shipped actuator presets (TOML package data, no code)."""
