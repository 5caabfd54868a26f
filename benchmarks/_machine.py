"""Shared by the benchmark scripts: pin to one core and describe the machine."""

from __future__ import annotations

import os
import platform


def pin_one_core() -> None:
    """Run on one core (Linux); elsewhere a no-op."""
    try:
        os.sched_setaffinity(0, {sorted(os.sched_getaffinity(0))[0]})
    except (AttributeError, OSError):
        pass


def cpu_name() -> str:
    try:
        with open("/proc/cpuinfo") as fh:
            for line in fh:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine() or "unknown"
