"""Reading user design files (TOML), validated before anything runs."""

from __future__ import annotations

import tomllib
from pathlib import Path

from helideck.errors import ConfigError, ParameterError
from helideck.kinematics.exact import check_design
from helideck.params.presets import design_from_mapping, load_preset
from helideck.params.records import Design

__all__ = ["load_design_file", "resolve_design"]


def load_design_file(path: str | Path) -> Design:
    """Load and validate a design TOML file (schema: ``helideck.params.presets.DesignSchema``)."""
    p = Path(path)
    if not p.is_file():
        raise ConfigError("--config", str(p), "an existing design file")
    try:
        data = tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise ConfigError("--config", str(p), "valid TOML", detail=str(exc)) from None
    design = design_from_mapping(data, origin=str(p))
    _check(design, str(p))
    return design


def _check(design: Design, origin: str) -> None:
    try:
        check_design(design)
    except ConfigError:
        raise
    except ParameterError as exc:
        raise ConfigError(exc.name, exc.value, exc.limit, detail=f"{origin}: {exc.detail}" if exc.detail else origin) from None


def resolve_design(preset: str | None, config: str | Path | None) -> Design:
    """A design from ``--preset`` or ``--config`` (not both)."""
    if preset is not None and config is not None:
        raise ConfigError("--config", str(config), "given without --preset (choose one)")
    if config is not None:
        return load_design_file(config)
    design = load_preset(preset or "prototype")
    _check(design, f"preset {design.name}")
    return design
