"""Fill numba's on-disk cache with the closed-loop kernels before the tests run in parallel.

On a clean clone the cache is empty. Without this step, the first test worker (or CLI, dask worker or
simulated-drive process) to reach a kernel compiles it while the other worker's tests share the 2
cores, and a second process that gets there before the cache is saved compiles it again. Here each
kernel compiles once, two processes at a time: 65 s on this 2-core machine. Measured in the parallel
test phase: 7 min 11 s from a clean clone, 5 min 41 s with the cache filled, so the step saves about
25 s, and it takes the compile out of the test timings (docs/control.md, section 5).

    .venv/bin/python tools/warm_numba.py
"""

from __future__ import annotations

import math
import sys
import time
from concurrent.futures import ProcessPoolExecutor


def warm(plant: str) -> tuple[str, float]:
    from helideck.params import load_preset
    from helideck.studies.track import TrackSpec, run_track

    t0 = time.perf_counter()
    run_track(load_preset("prototype"), TrackSpec(roll_rad=math.radians(2.0), plant=plant, duration_s=0.2))
    return plant, time.perf_counter() - t0


def main() -> int:
    t0 = time.perf_counter()
    # the MuJoCo and rigid kernels take longest: one of them first in each process
    with ProcessPoolExecutor(max_workers=2) as ex:
        for plant, s in ex.map(warm, ("mujoco", "rigid", "reduced", "decoupled")):
            print(f"numba cache: the {plant} kernel ready after {s:.1f} s", flush=True)
    print(f"numba cache filled in {time.perf_counter() - t0:.1f} s", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
