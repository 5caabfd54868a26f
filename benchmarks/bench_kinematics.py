"""Kinematics benchmarks (issue 2). Prints absolute rates, the machine, and ratios measured in this run.

    .venv/bin/python benchmarks/bench_kinematics.py [--quick]

Pinned to one core (sched_setaffinity) and one numba thread. Each figure is the best of N repeats of the
same call after a warm-up (JIT compile excluded). Baseline: scipy.optimize.fsolve on the same triangle
equations (4.12) in the leg angles, same start (home) and tolerance.
"""

from __future__ import annotations

import argparse
import json
import warnings
import os
import platform
import sys

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from _machine import best as _best, cpu_name, pin_one_core  # noqa: E402
from scipy.optimize import fsolve  # noqa: E402

from helideck.kinematics import ExactKinematics  # noqa: E402
from helideck.kinematics import _kernels as K  # noqa: E402
from helideck.params import load_preset  # noqa: E402




def best(fn, repeats: int) -> float:
    """Best of ``repeats`` calls, no warm-up call (the callers warm up themselves)."""
    return _best(fn, repeats, warm=False)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="smaller sizes (CI smoke run)")
    args = ap.parse_args()
    pin_one_core()
    n_fk = 100_000 if args.quick else 1_000_000
    n_ik = 1_000_000 if args.quick else 10_000_000
    n_scipy = 300 if args.quick else 2000
    reps = 3 if args.quick else 5

    design = load_preset("prototype")
    kin = ExactKinematics(design)
    G = kin._G
    rng = np.random.default_rng(42)
    lim = design.limits

    # ---- FK batch on random lengths over the stroke (each from home) --------
    L = rng.uniform(lim.leg_min_m, lim.leg_max_m, (n_fk, 3))
    pose = np.empty((n_fk, 6))
    phi = np.empty((n_fk, 3))
    info = np.empty((n_fk, 2))
    st = np.empty(n_fk, dtype=np.int8)
    args_fk = (G, L, kin._phi_home, pose, phi, info, st, True, kin.tol, kin.max_iter)
    K.fk_batch(*(a[:10] if isinstance(a, np.ndarray) and a.ndim == 2 else a for a in args_fk))
    t_fk = best(lambda: K.fk_batch(*args_fk), reps)
    t_fk_api = best(lambda: kin.fk_batch(L), reps)
    ok = float(np.mean(st == 0))
    mean_it = float(info[:, 0].mean())

    # ---- FK warm-started, one call at a time from Python ---------------------
    t = np.linspace(0, 60, 60_001)
    q = np.column_stack([0.6131 + 0.03 * np.sin(0.7 * t), 0.12 * np.sin(t), 0.1 * np.cos(1.3 * t)])
    Ls = [np.ascontiguousarray(r) for r in kin.ik_batch(q).lengths]
    w = kin.warm_solver()
    w.solve(Ls[0])

    def stream():
        for l in Ls:
            w.solve(l)

    t_warm = best(stream, reps) / len(Ls)

    # ---- scipy fsolve on the same equations ----------------------------------
    s = [(G[3 + i] - G[3 + j]) @ (G[3 + i] - G[3 + j]) for i, j in ((0, 1), (1, 2), (2, 0))]

    def f(ph, l):
        B = G[0:3] + l[:, None] * (np.cos(ph)[:, None] * G[9:12] + np.sin(ph)[:, None] * np.array([0, 0, 1.0]))
        return [
            (B[0] - B[1]) @ (B[0] - B[1]) - s[0],
            (B[1] - B[2]) @ (B[1] - B[2]) - s[1],
            (B[2] - B[0]) @ (B[2] - B[0]) - s[2],
        ]

    def jac(ph, l):
        c, sn = np.cos(ph), np.sin(ph)
        B = G[0:3] + l[:, None] * (c[:, None] * G[9:12] + sn[:, None] * np.array([0, 0, 1.0]))
        T = l[:, None] * (-sn[:, None] * G[9:12] + c[:, None] * np.array([0, 0, 1.0]))
        J = np.zeros((3, 3))
        for k, (i, j) in enumerate(((0, 1), (1, 2), (2, 0))):
            d = B[i] - B[j]
            J[k, i] = 2 * d @ T[i]
            J[k, j] = -2 * d @ T[j]
        return J

    Lsc = L[:n_scipy]

    def scipy_all():
        for l in Lsc:
            fsolve(f, kin._phi_home, args=(l,), xtol=1e-13)

    def scipy_all_jac():
        for l in Lsc:
            fsolve(f, kin._phi_home, args=(l,), fprime=jac, xtol=1e-13)

    warnings.filterwarnings("ignore", category=RuntimeWarning)  # fsolve's 'not making good progress' at 1e-13
    t_scipy = best(scipy_all, 1) / n_scipy
    t_scipy_jac = best(scipy_all_jac, 1) / n_scipy
    # check the baseline solves the same problem
    ph_sc = fsolve(f, kin._phi_home, args=(Lsc[0],), xtol=1e-13)
    same = bool(np.allclose(ph_sc, phi[0], atol=1e-9))

    # ---- IK batch -------------------------------------------------------------
    qi = np.column_stack([
        rng.uniform(0.5, 0.72, n_ik), rng.uniform(-0.26, 0.26, n_ik), rng.uniform(-0.26, 0.26, n_ik)])
    pose_i = np.empty((n_ik, 6))
    len_i = np.empty((n_ik, 3))
    st_i = np.empty(n_ik, dtype=np.int8)
    K.ik_batch(G, qi[:10], pose_i[:10], len_i[:10], st_i[:10])
    t_ik = best(lambda: K.ik_batch(G, qi, pose_i, len_i, st_i), reps)
    t_ik_api = best(lambda: kin.ik_batch(qi), max(1, reps - 2))

    res = {
        "machine": {"cpu": cpu_name(), "platform": platform.platform(), "python": sys.version.split()[0],
                    "numpy": np.__version__, "numba": __import__("numba").__version__, "cores_used": 1},
        "fk_batch": {"n": n_fk, "solves_per_s": n_fk / t_fk, "solves_per_s_api_with_alloc": n_fk / t_fk_api,
                     "ok_fraction": ok, "mean_iterations": mean_it, "target_per_s": 2e6},
        "fk_warm_single_call_us": {"value": t_warm * 1e6, "target": 2.0},
        "fk_vs_fsolve": {"fsolve_us_per_solve": t_scipy * 1e6, "fsolve_analytic_jac_us_per_solve": t_scipy_jac * 1e6,
                         "ours_batch_us_per_solve": t_fk / n_fk * 1e6,
                         "ratio_batch": t_scipy / (t_fk / n_fk), "ratio_single_call": t_scipy / t_warm,
                         "ratio_batch_vs_analytic_jac": t_scipy_jac / (t_fk / n_fk),
                         "same_solution": same, "target_ratio": 200},
        "ik_batch": {"n": n_ik, "poses_per_s": n_ik / t_ik, "poses_per_s_api_with_alloc": n_ik / t_ik_api,
                     "target_per_s": 1e7},
    }
    print(f"machine: {res['machine']['cpu']} | {res['machine']['platform']} | 1 core | "
          f"numpy {np.__version__} numba {res['machine']['numba']}")
    print(f"FK batch    : {n_fk / t_fk / 1e6:8.2f} M solves/s (API incl. allocation {n_fk / t_fk_api / 1e6:.2f} M/s;"
          f" {ok:.1%} assembled, {mean_it:.2f} Newton it.)   target >= 2 M/s")
    print(f"FK warm     : {t_warm * 1e6:8.3f} us per call from Python                         target <= 2 us")
    print(f"FK vs fsolve: fsolve {t_scipy * 1e6:.1f} us/solve -> ratio {t_scipy / (t_fk / n_fk):.0f}x (batch), "
          f"{t_scipy / t_warm:.0f}x (single warm call); same solution: {same}   target >= 200x")
    print(f"              fsolve with our analytic Jacobian {t_scipy_jac * 1e6:.1f} us/solve -> "
          f"{t_scipy_jac / (t_fk / n_fk):.0f}x (batch)")
    print(f"IK batch    : {n_ik / t_ik / 1e6:8.2f} M poses/s (API incl. allocation {n_ik / t_ik_api / 1e6:.2f} M/s)"
          f"   target >= 10 M/s")
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
