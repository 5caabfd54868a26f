"""Loop timing of ``helideck run`` on loopback (issue 9): the period distribution at 200 Hz and 1 kHz.

    .venv/bin/python benchmarks/bench_runtime_timing.py [--duration 600] [--rates 200,1000] [--quick]

For each rate: ``helideck sim-drives`` (rate-limited servos, Modbus TCP), ``helideck sim-mru`` (the
default scenario's MRU at 50 Hz, UDP) and ``helideck run`` (the default scenario, unattended HOME and
START, recording on) run as separate processes on this machine for ``--duration`` seconds. The runtime's
own summary gives the tick period distribution (p50 / p99 / max), the work time per tick and the
overruns; the recording's loop channel gives the histogram. Prints one JSON object with the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _machine import cpu_name

EXE = str(Path(sys.executable).with_name("helideck"))


def _port(kind=socket.SOCK_DGRAM) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run_rate(rate: float, duration: float, folder: Path) -> dict:
    import tomli_w

    from helideck.kinematics.exact import ExactKinematics
    from helideck.studies.scenario import load_shipped_scenario
    from helideck.studies.simulate import prepare

    home = float(ExactKinematics(prepare(load_shipped_scenario("default")).design).home().lengths[0])
    mp, dp = _port(), _port(socket.SOCK_STREAM)
    cfg = {"runtime": {"rate_hz": rate, "scenario": "default", "commands": ["HOME", "START"], "duration_s": duration},
           "mru": {"url": f"udp://127.0.0.1:{mp}"},
           "drives": {"url": f"modbus://127.0.0.1:{dp}", "watchdog_ms": 100, "timeout_ms": 20.0},
           "supervisor": {"tracking_max_m": 0.5},
           "record": {"folder": str(folder / f"rec{int(rate)}")}}
    p = folder / f"rt{int(rate)}.toml"
    p.write_text(tomli_w.dumps(cfg))
    sd = subprocess.Popen([EXE, "sim-drives", "--port", str(dp), "--duration", str(duration + 120), "--initial", f"{home:.6f}",
                           "--v-max", "1.0", "--a-max", "30"], stderr=subprocess.PIPE, text=True)
    for line in sd.stderr:
        if "listening" in line:
            break
    mru = subprocess.Popen([EXE, "sim-mru", "--port", str(mp), "--scenario", "default", "--duration", str(duration + 60)],
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        r = subprocess.run([EXE, "run", "--config", str(p), "--json"], capture_output=True, text=True,
                           timeout=duration + 300)
        if r.returncode != 0:
            raise SystemExit(r.stderr[-2000:])
        s = json.loads(r.stdout)
    finally:
        for q in (mru, sd):
            q.send_signal(signal.SIGTERM)
            q.wait(30)
    import numpy as np

    from helideck.io.recorder import open_recording

    rec = open_recording(folder / f"rec{int(rate)}")
    per = rec.channels["loop"]["period"][1:] * 1e3
    edges = np.array([0, 0.5, 0.9, 0.99, 1.01, 1.1, 1.5, 2, 5, 10, 1e9]) * 1e3 / rate
    hist, _ = np.histogram(per, edges)
    s["histogram_ms"] = {f"{a:.3g}-{b:.3g}": int(h) for a, b, h in zip(edges[:-1], edges[1:], hist)}
    s["period_recorded_ms"] = {"p50": float(np.percentile(per, 50)), "p99": float(np.percentile(per, 99)),
                               "p99.9": float(np.percentile(per, 99.9)), "max": float(per.max())}
    s["overrun_fraction"] = s["overruns"] / max(s["ticks"], 1)
    return s


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--rates", default="200,1000")
    ap.add_argument("--quick", action="store_true", help="10 s per rate")
    a = ap.parse_args()
    dur = 10.0 if a.quick else a.duration
    out = {"machine": {"cpu": cpu_name(), "cores": os.cpu_count(), "python": platform.python_version(),
                       "platform": platform.platform(), "load_avg_at_start": os.getloadavg()},
           "duration_s_per_rate": dur, "peers": "sim-drives (servo) + sim-mru (default scenario) + helideck run, loopback"}
    with tempfile.TemporaryDirectory() as d:
        for rate in (float(x) for x in a.rates.split(",")):
            t0 = time.time()
            out[f"{int(rate)}_hz"] = run_rate(rate, dur, Path(d))
            out[f"{int(rate)}_hz"]["wall_s"] = time.time() - t0
    out["machine"]["load_avg_at_end"] = os.getloadavg()
    print(json.dumps(out, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
