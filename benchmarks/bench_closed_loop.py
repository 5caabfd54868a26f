"""Closed-loop benchmarks (issue 3): real-time factors of the numba engine vs plain Python and solve_ivp.

    .venv/bin/python benchmarks/bench_closed_loop.py [--quick]

One core (sched_setaffinity), 1 kHz, PID on the prototype, alpha = 15 deg move, ideal actuators.
"ours" is the compiled kernel alone (references built beforehand), best of 3. Baselines run the same
loop: (a) plain Python calling the same model functions' pure-Python bodies (``.py_func``) with RK4 (their
nested kernels, e.g. the IK and the 3x3 solves, stay compiled, so this baseline flatters Python),
(b) the controller in Python and the plant advanced one control step at a time by scipy solve_ivp
(RK45, rtol 1e-8), the way a co-simulation would do it.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from _machine import cpu_name, pin_one_core  # noqa: E402
from scipy.integrate import solve_ivp  # noqa: E402

import helideck.studies.track as T  # noqa: E402
from helideck.control.controllers import PID  # noqa: E402
from helideck.dynamics.body import disc  # noqa: E402
from helideck.dynamics.reduced import ReducedParams, reduced_qdd  # noqa: E402
from helideck.dynamics.rigid import NW_RIGID, RigidParams, rigid_qdd  # noqa: E402
from helideck.kinematics import ExactKinematics  # noqa: E402
from helideck.params import load_preset  # noqa: E402




def ours(design, plant: str, integrator: str, duration: float) -> float:
    times = []
    orig = T.simulate_kernel

    def timed(*a):
        t0 = time.perf_counter()
        r = orig(*a)
        times.append(time.perf_counter() - t0)
        return r

    T.simulate_kernel = timed
    try:
        spec = T.TrackSpec(roll_rad=math.radians(15), plant=plant, duration_s=duration, integrator=integrator)
        T.run_track(design, spec)  # compile / warm
        times.clear()
        for _ in range(3):
            T.run_track(design, spec)
    finally:
        T.simulate_kernel = orig
    return duration / min(times)


def python_loop(design, plant: str, n: int, use_ivp: bool) -> float:
    """Seconds of wall time per simulated second."""
    kin = ExactKinematics(design)
    body = disc(8.9, 0.5, 0.02, com_height_m=0.01)
    if plant == "reduced":
        p = ReducedParams.from_body(design.geometry, body).pack()
    else:
        p = RigidParams(body).pack(design.geometry)
    G = kin._G
    gB = np.array([0.0, 0.0, -9.80665])
    ctrl = PID.from_poles((8.9 / 3,) * 3, force_ff_N=(8.9 / 3 * 9.80665,) * 3)
    x = np.array([0.6131, 0, 0, 0, 0, 0.0])
    ctrl.reset(kin.home().lengths, np.zeros(3))
    ref = (kin.home().lengths, np.zeros(3), np.zeros(3))
    wk = np.zeros(NW_RIGID)
    L, ld, pose = np.empty(3), np.empty(3), np.empty(6)
    f_red = reduced_qdd.py_func
    f_rig = rigid_qdd.py_func

    def deriv(x, F):
        qdd = np.empty(3)
        if plant == "reduced":
            f_red(p, x[:3], x[3:], F, qdd)
        else:
            f_rig(G, p, x[:3], x[3:], F, gB, wk, qdd, L, ld, pose)
        return np.concatenate([x[3:], qdd])

    dt = 1e-3
    t0 = time.perf_counter()
    for k in range(n):
        r = kin.ik(x[0], x[1], x[2], check_limits=False)
        lengths = r.lengths
        F, _ = ctrl.step((lengths, np.zeros(3)), ref, dt)
        if use_ivp:
            sol = solve_ivp(lambda t, y: deriv(y, F), (0.0, dt), x, rtol=1e-8, atol=1e-10)
            x = sol.y[:, -1]
        else:
            k1 = deriv(x, F)
            k2 = deriv(x + dt / 2 * k1, F)
            k3 = deriv(x + dt / 2 * k2, F)
            k4 = deriv(x + dt * k3, F)
            x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return (time.perf_counter() - t0) / (n * dt)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    a = ap.parse_args()
    pin_one_core()
    design = load_preset("prototype")
    dur = 2.0 if a.quick else 8.0
    n_py = 200 if a.quick else 1000
    res = {"machine": {"cpu": cpu_name(), "platform": platform.platform(), "python": sys.version.split()[0]}}
    for plant, target in (("reduced", 5000), ("rigid", 1000)):
        rk4 = ours(design, plant, "rk4", dur)
        sie = ours(design, plant, "semi-implicit-euler", dur)
        py = python_loop(design, plant, n_py, use_ivp=False)
        ivp = python_loop(design, plant, max(50, n_py // 4), use_ivp=True)
        res[plant] = {"rk4_x_real_time": rk4, "semi_implicit_euler_x_real_time": sie,
                      "python_rk4_x_real_time": 1.0 / py, "solve_ivp_x_real_time": 1.0 / ivp,
                      "ratio_rk4_vs_python": rk4 * py, "ratio_rk4_vs_solve_ivp": rk4 * ivp, "target_x_real_time": target}
        print(f"{plant:8s}: ours RK4 {rk4:7.0f}x real time, semi-implicit Euler {sie:7.0f}x  (target {target}x) | "
              f"plain Python RK4 {1 / py:6.2f}x -> ratio {rk4 * py:6.0f} | solve_ivp {1 / ivp:6.3f}x -> ratio "
              f"{rk4 * ivp:7.0f}")
    print(f"machine: {res['machine']['cpu']} | {res['machine']['platform']} | 1 core")
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
