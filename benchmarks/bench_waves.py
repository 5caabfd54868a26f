"""Wave-record synthesis benchmarks (helideck.sea.waves). Prints absolute times, the machine and the ratios
measured in this run.

    .venv/bin/python benchmarks/bench_waves.py [--quick]

Pinned to one core (sched_setaffinity) and one numba thread. Each figure is the best of N repeats after a
warm-up (JIT compile excluded).

(a) 3 h at 10 Hz, one channel (the wave elevation): 108 000 samples, 54 000 components on the record's FFT
    grid; ours = :func:`elevation` end to end (FFT grid, JONSWAP on it, components, record check, one irfft)
    and :func:`synthesize` alone.
(b) 30 min at 100 Hz, 6 channels (random complex transfer functions standing in for RAOs): 180 000 samples,
    90 000 components; ours = components + :func:`synthesize` with the (6, N) transfer.
(c) 30 min at 100 Hz, the full deck motion at the helideck (helideck.sea.deck.sea_state_deck_motion): the
    shipped Sierra-class RAOs interpolated at 4000 wave components, encounter frequency at 10 kn, the six ship
    DOFs and their two derivatives (18 inverse FFTs), lever-arm kinematics with exact rotations: position,
    attitude, velocities and accelerations in W. Baseline: the naive numpy sum of cosines for the six DOFs
    and their derivatives at the same 4000 components (timed on a subset, scaled).

Baseline: the naive numpy sum of cosines, ``eta += a_j cos(w_j t + phi_j)`` vectorised over the samples,
one component (and channel) at a time. Its cost is linear in the number of components, so it is timed on a subset of them
and scaled to the full count (printed as "extrapolated"); on that subset it is checked against our result.
The numba reference ``synthesize_cosines`` (used off the FFT grid) is timed and scaled the same way.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import warnings
from functools import partial

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from _machine import best as _best, cpu_name, pin_one_core  # noqa: E402

from helideck.sea.spectra import SeaStateWarning, jonswap  # noqa: E402
from helideck.sea.waves import (  # noqa: E402
    WaveComponents,
    elevation,
    fft_grid,
    synthesize,
    synthesize_cosines,
    wave_components,
)

SPEC = partial(jonswap, hs=4.0, tp=9.0, gamma=3.3)  # T_p / sqrt(H_s) = 4.5: DNV's JONSWAP range


def best(fn, repeats: int) -> float:
    """Best of ``repeats`` calls, no warm-up call (the callers warm up themselves)."""
    return _best(fn, repeats, warm=False)


def naive_numpy(omega, amp, phase, t, H=None):
    """Re sum_j H_cj a_j e^{i(w_j t + phi_j)} the plain way: one vectorised cos over the samples per component.

    (Faster here than cos of (n_t, chunk) outer-product blocks, which are memory-bound.)
    """
    if H is None:
        H = np.ones((1, omega.size), complex)
    gain = np.abs(H) * amp
    arg = np.angle(H) + phase
    out = np.zeros((H.shape[0], t.size))
    for c in range(H.shape[0]):
        for j in range(omega.size):
            out[c] += gain[c, j] * np.cos(omega[j] * t + arg[c, j])
    return out


def subset(comps: WaveComponents, n_sub: int) -> np.ndarray:
    """Indices of ``n_sub`` components around the spectral peak (the energetic ones: a meaningful check)."""
    k = int(np.argmax(comps.amplitude))
    lo = max(0, k - n_sub // 2)
    return np.arange(lo, min(comps.n, lo + n_sub))


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true", help="fewer baseline components and repeats (CI smoke run)")
    ap.add_argument("--rao", default=None, help="RAO NetCDF for (c) (default: the shipped set)")
    args = ap.parse_args()
    pin_one_core()
    reps = 3 if args.quick else 7
    n_sub_a = 100 if args.quick else 1000
    n_sub_b = 30 if args.quick else 200
    warnings.simplefilter("error", SeaStateWarning)  # the benchmark records must pass the record checks

    # ---- (a) 3 h at 10 Hz, one channel ------------------------------------------------------------
    T_a, fs_a = 3 * 3600.0, 10.0
    elevation(SPEC, 60.0 * 20, fs_a, 1)  # warm-up (and the JIT of nothing: the FFT path is numpy)
    t_a, w_a = fft_grid(T_a, fs_a)
    comps_a = wave_components(w_a, SPEC(w_a), seed=1)
    t_elev = best(lambda: elevation(SPEC, T_a, fs_a, 1), reps)
    t_synth_a = best(lambda: synthesize(comps_a, t_a), reps)
    t_nocheck = best(lambda: elevation(SPEC, T_a, fs_a, 1, check=False), reps)
    _, eta = elevation(SPEC, T_a, fs_a, 1)
    var_err = float(eta.var() / (4.0**2 / 16) - 1)

    idx = subset(comps_a, n_sub_a)
    sub_a = WaveComponents(comps_a.omega[idx], comps_a.amplitude[idx], comps_a.phase[idx])
    ours_sub = synthesize(sub_a, t_a)
    naive_sub = naive_numpy(sub_a.omega, sub_a.amplitude, sub_a.phase, t_a)[0]
    same_a = float(np.max(np.abs(ours_sub - naive_sub)))
    t_naive_a = best(lambda: naive_numpy(sub_a.omega, sub_a.amplitude, sub_a.phase, t_a), max(2, reps // 3))
    t_naive_a_full = t_naive_a * comps_a.n / sub_a.n
    synthesize_cosines(sub_a.omega[:4], sub_a.amplitude[:4], sub_a.phase[:4], t_a[:10])  # JIT warm-up
    t_numba_a = best(lambda: synthesize_cosines(sub_a.omega, sub_a.amplitude, sub_a.phase, t_a), max(2, reps // 3))
    t_numba_a_full = t_numba_a * comps_a.n / sub_a.n

    # ---- (b) 30 min at 100 Hz, 6 channels ---------------------------------------------------------
    T_b, fs_b, n_ch = 1800.0, 100.0, 6
    t_b, w_b = fft_grid(T_b, fs_b)
    rng = np.random.default_rng(42)
    H = (rng.normal(size=(n_ch, w_b.size)) + 1j * rng.normal(size=(n_ch, w_b.size))) / np.sqrt(2.0)
    S_b = SPEC(w_b)
    comps_b = wave_components(w_b, S_b, seed=2)
    t_synth_b = best(lambda: synthesize(comps_b, t_b, H), reps)
    t_total_b = best(lambda: synthesize(wave_components(w_b, SPEC(w_b), seed=2), t_b, H), reps)

    idx = subset(comps_b, n_sub_b)
    sub_b = WaveComponents(comps_b.omega[idx], comps_b.amplitude[idx], comps_b.phase[idx])
    ours_sub_b = synthesize(sub_b, t_b, H[:, idx])
    naive_sub_b = naive_numpy(sub_b.omega, sub_b.amplitude, sub_b.phase, t_b, H[:, idx])
    same_b = float(np.max(np.abs(ours_sub_b - naive_sub_b)))
    t_naive_b = best(lambda: naive_numpy(sub_b.omega, sub_b.amplitude, sub_b.phase, t_b, H[:, idx]), 2)
    t_naive_b_full = t_naive_b * comps_b.n / sub_b.n
    t_numba_b = best(lambda: synthesize_cosines(sub_b.omega, sub_b.amplitude, sub_b.phase, t_b, H[:, idx]), 2)
    t_numba_b_full = t_numba_b * comps_b.n / sub_b.n

    # ---- (c) 30 min at 100 Hz, deck motion at the helideck ------------------------------------------
    import math

    from helideck.sea.deck import SeaStateSpec, sea_state_deck_motion
    from helideck.sea.rao import load_netcdf, load_shipped

    raos = load_shipped() if args.rao is None else load_netcdf(args.rao)
    sea = SeaStateSpec(hs_m=4.0, tp_s=9.0, gamma=3.3)
    run_c = partial(sea_state_deck_motion, sea, math.radians(135.0), 10 * 1852 / 3600, T_b, fs_b, 3, rao=raos)
    run_c()  # warm-up
    t_deck = best(run_c, reps)
    rec = run_c()
    # naive reference: 6 DOFs x 3 derivative orders, one cos per component over all samples
    n_comp_c = 4000
    n_sub_c = 10 if args.quick else 40
    w_c = np.linspace(0.15, 3.0, n_comp_c)
    H_c = raos.interp(w_c, np.full(n_comp_c, math.radians(135.0)))
    amp_c = np.sqrt(2 * SPEC(w_c) * (w_c[1] - w_c[0]))
    ph_c = np.random.default_rng(3).uniform(0, 2 * np.pi, n_comp_c)
    k0 = int(np.argmax(amp_c)) - n_sub_c // 2
    sl = slice(k0, k0 + n_sub_c)
    t_naive_c = best(lambda: [naive_numpy(w_c[sl], amp_c[sl] * w_c[sl] ** o, ph_c[sl] + o * np.pi / 2, t_b, H_c[:, sl])
                              for o in range(3)], 2)
    t_naive_c_full = t_naive_c * n_comp_c / n_sub_c

    res = {
        "machine": {"cpu": cpu_name(), "platform": platform.platform(), "python": sys.version.split()[0],
                    "numpy": np.__version__, "numba": __import__("numba").__version__, "cores_used": 1},
        "a_3h_10Hz_1ch": {
            "samples": int(t_a.size), "components": comps_a.n,
            "ours_elevation_s": t_elev, "ours_elevation_no_check_s": t_nocheck, "ours_synthesize_s": t_synth_a,
            "naive_numpy_s_extrapolated": t_naive_a_full, "naive_numpy_subset": {"components": sub_a.n,
                                                                                 "s": t_naive_a},
            "numba_cosines_s_extrapolated": t_numba_a_full,
            "ratio_naive_over_ours_elevation": t_naive_a_full / t_elev,
            "ratio_naive_over_ours_synthesize": t_naive_a_full / t_synth_a,
            "max_abs_diff_vs_naive_on_subset_m": same_a, "variance_rel_error_vs_hs2_16": var_err,
            "target_s": 0.05,
        },
        "b_30min_100Hz_6ch": {
            "samples": int(t_b.size), "components": comps_b.n, "channels": n_ch,
            "ours_synthesize_s": t_synth_b, "ours_spectrum_components_synthesize_s": t_total_b,
            "naive_numpy_s_extrapolated": t_naive_b_full, "naive_numpy_subset": {"components": sub_b.n,
                                                                                 "s": t_naive_b},
            "numba_cosines_s_extrapolated": t_numba_b_full,
            "ratio_naive_over_ours": t_naive_b_full / t_total_b,
            "max_abs_diff_vs_naive_on_subset": same_b, "target_s": 0.5,
        },
        "c_deck_motion_30min_100Hz": {
            "samples": int(rec.t.size), "wave_components": n_comp_c, "ours_sea_state_deck_motion_s": t_deck,
            "naive_numpy_s_extrapolated": t_naive_c_full, "naive_numpy_subset": {"components": n_sub_c,
                                                                                 "s": t_naive_c},
            "ratio_naive_over_ours": t_naive_c_full / t_deck, "target_s": 0.5,
            "rao_vessel": str(raos.attrs.get("vessel", "")),
        },
    }
    a, b = res["a_3h_10Hz_1ch"], res["b_30min_100Hz_6ch"]
    print(f"machine: {res['machine']['cpu']} | {res['machine']['platform']} | 1 core | "
          f"numpy {np.__version__} numba {res['machine']['numba']}")
    print(f"(a) 3 h @ 10 Hz, 1 channel ({a['samples']} samples, {a['components']} components)")
    print(f"    ours elevation() {t_elev * 1e3:8.2f} ms (without check_record {t_nocheck * 1e3:.2f} ms; "
          f"synthesize alone {t_synth_a * 1e3:.2f} ms)   target <= 50 ms")
    print(f"    naive numpy      {t_naive_a_full:8.2f} s  (extrapolated from {sub_a.n} components, "
          f"{t_naive_a * 1e3:.1f} ms) -> ratio {t_naive_a_full / t_elev:,.0f}x (elevation), "
          f"{t_naive_a_full / t_synth_a:,.0f}x (synthesize)")
    print(f"    numba cosines    {t_numba_a_full:8.2f} s  (extrapolated); max |ours - naive| on the subset "
          f"{same_a:.2e} m; variance / (H_s^2/16) - 1 = {var_err:+.2e}")
    print(f"(b) 30 min @ 100 Hz, {n_ch} channels ({b['samples']} samples, {b['components']} components)")
    print(f"    ours             {t_total_b * 1e3:8.2f} ms (spectrum + components + synthesize; synthesize alone "
          f"{t_synth_b * 1e3:.2f} ms)   target <= 500 ms")
    print(f"    naive numpy      {t_naive_b_full:8.1f} s  (extrapolated from {sub_b.n} components, "
          f"{t_naive_b * 1e3:.1f} ms) -> ratio {t_naive_b_full / t_total_b:,.0f}x")
    print(f"    numba cosines    {t_numba_b_full:8.1f} s  (extrapolated); max |ours - naive| on the subset "
          f"{same_b:.2e}")
    c = res["c_deck_motion_30min_100Hz"]
    print(f"(c) 30 min @ 100 Hz deck motion at the helideck ({c['samples']} samples, 6 DOF + derivatives, "
          f"{n_comp_c} wave components, RAOs: {c['rao_vessel']})")
    print(f"    ours sea_state_deck_motion() {t_deck * 1e3:8.2f} ms   target <= 500 ms")
    print(f"    naive numpy      {t_naive_c_full:8.1f} s  (extrapolated from {n_sub_c} components, "
          f"{t_naive_c * 1e3:.1f} ms) -> ratio {t_naive_c_full / t_deck:,.0f}x")
    print(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
