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


def best(fn, repeats: int, *, warm: bool = True) -> float:
    """The best wall time [s] of ``repeats`` calls of ``fn`` (after one warm-up call when ``warm``)."""
    import time

    if warm:
        fn()
    ts = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t)
    return min(ts)
