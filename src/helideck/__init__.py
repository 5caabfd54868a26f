"""helideck: a 3-RPS motion-compensated helicopter deck, from design to hardware.

The package is layered (see ``docs/architecture.md``); importing ``helideck``
itself is cheap and has no side effects.
"""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("helideck")
except PackageNotFoundError:  # pragma: no cover - running from a source tree
    __version__ = "0+unknown"

__all__ = ["__version__"]
