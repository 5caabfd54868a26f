"""Fill numba's on-disk cache once, in one process, before the tests run in parallel (`make test`).

With a cold cache (a fresh clone, as in CI) every test process and every subprocess the tests start (the
simulated drives, dask workers, CLI runs) would otherwise compile the same kernels at the same time on
the same two cores; compiled once here, they load from the cache. Not a test: it asserts nothing."""

import time

t0 = time.perf_counter()
from helideck.params import load_preset  # noqa: E402
from helideck.studies.track import TrackSpec, run_track  # noqa: E402

design = load_preset("prototype")
run_track(design, TrackSpec(duration_s=0.05))  # the closed-loop kernel (every plant behind one signature)
print(f"numba caches warm in {time.perf_counter() - t0:.1f} s")
