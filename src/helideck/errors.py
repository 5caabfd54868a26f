"""Typed exceptions shared by every layer.

Every error raised for bad input names the parameter, the offending value and
the limit it broke, so the CLI can print it as one line. The classes subclass
the matching builtin (``ValueError``, ``ArithmeticError``) so generic callers
can still catch them.
"""

from __future__ import annotations

import math
from typing import Any

__all__ = [
    "HelideckError",
    "ParameterError",
    "ConfigError",
    "LimitError",
    "StrokeLimitError",
    "AngleLimitError",
    "UnreachablePoseError",
    "ConvergenceError",
    "SingularityError",
    "check_finite",
    "check_positive",
    "check_range",
]


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.6g}"
    return repr(value) if isinstance(value, str) else str(value)


class HelideckError(Exception):
    """Base class of every helideck error."""


class ParameterError(HelideckError, ValueError):
    """A parameter has an invalid value.

    Parameters
    ----------
    name : str
        Parameter name as the user wrote it (``"stroke_m"``, ``"--roll"``).
    value : object
        The offending value.
    limit : str
        The rule it broke, e.g. ``"> 0"`` or ``"within [0.46, 0.76] m"``.
    """

    def __init__(self, name: str, value: Any, limit: str, detail: str = "") -> None:
        self.name = name
        self.value = value
        self.limit = limit
        self.detail = detail
        msg = f"{name} = {_fmt(value)} is invalid: must be {limit}"
        if detail:
            msg += f" ({detail})"
        super().__init__(msg)


class ConfigError(ParameterError):
    """A configuration file or mapping is malformed or inconsistent.

    ``message`` replaces the standard "name = value is invalid: must be limit"
    text where that form reads badly (a missing key, a cross-field rule).
    """

    def __init__(self, name: str, value: Any, limit: str, detail: str = "", message: str | None = None) -> None:
        super().__init__(name, value, limit, detail)
        if message is not None:
            self.args = (message + (f" ({detail})" if detail else ""),)

    def __str__(self) -> str:
        return str(self.args[0])


class LimitError(ParameterError):
    """A value lies outside a mechanical or software limit."""


class StrokeLimitError(LimitError):
    """A leg length lies outside the actuator stroke."""


class AngleLimitError(LimitError):
    """A platform or joint angle lies outside its limit."""


class UnreachablePoseError(HelideckError, ValueError):
    """No assembly of the mechanism realises the request."""


class ConvergenceError(HelideckError, ArithmeticError):
    """An iterative solver did not converge."""

    def __init__(self, message: str, iterations: int = 0, residual: float = math.nan) -> None:
        self.iterations = iterations
        self.residual = residual
        super().__init__(message)


class SingularityError(HelideckError, ArithmeticError):
    """The mechanism is at (or numerically at) a singular configuration."""


def check_finite(name: str, value: float) -> float:
    """Return ``float(value)`` or raise :class:`ParameterError` if it is NaN/inf."""
    v = float(value)
    if not math.isfinite(v):
        raise ParameterError(name, v, "a finite number")
    return v


def check_positive(name: str, value: float, *, strict: bool = True) -> float:
    """Return ``value`` if finite and > 0 (or >= 0 with ``strict=False``)."""
    v = check_finite(name, value)
    if (v <= 0.0) if strict else (v < 0.0):
        raise ParameterError(name, v, "> 0" if strict else ">= 0")
    return v


def check_range(name: str, value: float, lo: float, hi: float, unit: str = "") -> float:
    """Return ``value`` if finite and within ``[lo, hi]``."""
    v = check_finite(name, value)
    if not (lo <= v <= hi):
        u = f" {unit}" if unit else ""
        raise ParameterError(name, v, f"within [{lo:.6g}, {hi:.6g}]{u}")
    return v
