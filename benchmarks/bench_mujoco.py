"""MuJoCo co-simulation benchmark (issue 4): closed loop at 1 kHz vs the raw mj_step rate, one run.

    .venv/bin/python benchmarks/bench_mujoco.py [--quick]

Raw rate: ``mujoco.mj_step`` called from Python on the same model, with the controls held at the
static load so the platform stays in the same configuration (and the same call from the compiled
loop, without the controller). Closed loop: the compiled co-simulation kernel
with the PID, identifier off, ideal actuators, contacts off. One core.
"""

from __future__ import annotations

import argparse
import math
import platform
import sys
import time

import mujoco
from _machine import cpu_name, pin_one_core
from numba import njit

import helideck.plants.mujoco_plant as MP
import helideck.studies.track as T
from helideck.params import load_preset
from helideck.plants.mjcf import MjcfOptions, build_mjcf


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    pin_one_core()
    d = load_preset("prototype")
    n = 2000 if a.quick else 20000
    m = mujoco.MjModel.from_xml_string(build_mjcf(d, options=MjcfOptions()))
    data = mujoco.MjData(m)
    hold = T.run_track(d, T.TrackSpec(plant="mujoco", duration_s=1.0)).F_act[-1]
    data.ctrl[:] = hold
    t0 = time.perf_counter()
    for _ in range(n):
        mujoco.mj_step(m, data)
    raw_py = (time.perf_counter() - t0) / n
    step = MP.mj_step_cfunc()

    @njit
    def raw_loop(ma, da, n):
        for _ in range(n):
            step(ma, da)

    mujoco.mj_resetData(m, data)
    data.ctrl[:] = hold
    raw_loop(m._address, data._address, 10)
    t0 = time.perf_counter()
    raw_loop(m._address, data._address, n)
    raw_nb = (time.perf_counter() - t0) / n

    times = []
    orig = MP.simulate_mujoco

    def timed(*args):
        t = time.perf_counter()
        r = orig(*args)
        times.append((time.perf_counter() - t) / args[25])
        return r

    MP.simulate_mujoco = timed
    try:
        spec = T.TrackSpec(roll_rad=math.radians(15), plant="mujoco", duration_s=n / 1000.0, t_move_s=n / 2000.0)
        T.run_track(d, spec)
        for _ in range(2):
            T.run_track(d, spec)
    finally:
        MP.simulate_mujoco = orig
    closed = min(times[1:])
    print(f"raw mj_step from Python      : {raw_py * 1e6:7.2f} us/step = {1e-3 / raw_py:6.0f}x real time at 1 kHz")
    print(f"raw mj_step in compiled loop : {raw_nb * 1e6:7.2f} us/step = {1e-3 / raw_nb:6.0f}x")
    print(f"closed loop (PID in the loop): {closed * 1e6:7.2f} us/step = {1e-3 / closed:6.0f}x real time   "
          f"(target >= 100x); ratio to raw Python mj_step {raw_py / closed:.2f}, to raw compiled {raw_nb / closed:.2f}")
    print(f"machine: {cpu_name()} | {platform.platform()} | mujoco {mujoco.__version__}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
