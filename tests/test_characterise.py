"""Actuator characterisation (thesis sec. 5.6): fit, PID tuning, rigs, CLI.

References used against the code: scipy.signal.lsim (the truth for the fits), scipy.linalg.expm,
python-control 0.10.2 (margins, closed-loop step responses), the analytical steady speed of the DC
motor model and the long-run slope of ``HBridgeAxis.simulate``, and thesis Table 5.5 (lab_tf).
"""

import json
import math
import subprocess
import sys
import tomllib
from pathlib import Path

import control
import numpy as np
import pytest
from scipy import linalg, signal

from helideck.dynamics.actuators import actuator_from_mapping, load_actuator_preset
from helideck.dynamics.hbridge import LA23_HALL_COUNTS_PER_M, HBridgeAxis, HBridgeSim
from helideck.errors import ParameterError
from helideck.io import characterise_job as J
from helideck.studies import characterise as C
from helideck.studies import lab_tf as L

G_ = 9.80665
LOAD_KG = 3.0  # thesis Table 5.4: 3.08 kg per actuator
Q = 1.0 / LA23_HALL_COUNTS_PER_M  # one Hall count, 0.1875 mm


@pytest.fixture(scope="module")
def la23():
    return load_actuator_preset("linak-la23")


def _lsim(num, den, u, dt, delay=0.0):
    """The truth: scipy's zero-order-hold lsim on the sample grid (delay: on a 100x finer grid)."""
    t = np.arange(u.size) * dt
    if delay == 0.0:
        _, y, _ = signal.lsim((num, den), u, t, interp=False)
        return y
    f = 100
    uf = np.repeat(u, f)
    k = int(round(delay / (dt / f)))
    uf = np.concatenate([np.zeros(k), uf[:-k]])
    _, yf, _ = signal.lsim((num, den), uf, np.arange(uf.size) * dt / f, interp=False)
    return yf[::f]


# ----------------------------------------------------------------------------- sampled simulation
def test_small_expm_matches_scipy():
    # the matrices the fit exponentiates: A dt (+ the input column) with stable or integrating A
    rng = np.random.default_rng(3)
    for scale in (1e-3, 0.4, 3.0, 50.0):
        B = rng.normal(size=(4, 4))
        M = (-(B @ B.T) + (B - B.T)) * scale / 4
        M[:, -1] = rng.normal(size=4) * scale  # the Van Loan block: an input column, a zero eigenvalue
        M[-1, :] = 0.0
        E = linalg.expm(M)
        np.testing.assert_allclose(C._expm(M), E, rtol=1e-10, atol=1e-13 * np.abs(E).max())


@pytest.mark.parametrize("delay", [0.0, 0.01, 0.0237])
def test_zoh_response_matches_lsim(delay):
    num, den, _ = L.scaled(L.TABLE_5_5[0], "ms")
    sig = C.design_signal("prbs", 10.0, 3.0, 0.005, seed=4)
    y = C.simulate_tf(num, den, sig.u_V, sig.dt_s, delay)
    ref = _lsim(num, den, sig.u_V, sig.dt_s, delay)
    assert np.max(np.abs(y - ref)) < 1e-9 * np.max(np.abs(ref))


def test_biproper_and_pure_gain():
    u = np.r_[0.0, np.ones(50)]
    y = C.simulate_tf([2.0, 3.0], [1.0, 1.0], u, 0.01)  # 2 + 1/(s+1): jump 2 then rise to 3
    assert y[1] == pytest.approx(2.0, abs=1e-12)
    assert y[-1] == pytest.approx(3.0 - math.exp(-0.49), rel=1e-12)  # step from t = 0.01, read at 0.50
    assert C.simulate_tf([4.0], [2.0], u, 0.01)[5] == pytest.approx(2.0)
    with pytest.raises(ParameterError):
        C.simulate_tf([1.0, 0.0, 0.0], [1.0, 1.0], u, 0.01)  # improper


# ----------------------------------------------------------------------------- signals
def test_signals():
    p = C.design_signal("pulse", 12.0, 10.0, 0.01)
    edges = np.nonzero(np.diff(p.u_V))[0] + 1
    assert p.u_V.max() == 12.0 and p.u_V.min() == -12.0
    assert edges[0] * 0.01 == pytest.approx(0.5)  # after the rest
    assert np.sum(p.u_V) == pytest.approx(0.0)  # a doublet: back where it started
    s = C.design_signal("step", 5.0, 2.0, 0.01, pre_s=0.2)
    assert np.all(s.u_V[:20] == 0) and np.all(s.u_V[20:] == 5.0)
    a = C.design_signal("prbs", 3.0, 4.0, 0.01, seed=7, hold_s=0.05)
    b = C.design_signal("prbs", 3.0, 4.0, 0.01, seed=7, hold_s=0.05)
    c = C.design_signal("prbs", 3.0, 4.0, 0.01, seed=8, hold_s=0.05)
    assert np.array_equal(a.u_V, b.u_V) and not np.array_equal(a.u_V, c.u_V)
    assert set(np.unique(a.u_V[50:])) == {-3.0, 3.0}
    runs = np.diff(np.nonzero(np.diff(a.u_V[50:]))[0])
    assert runs.min() % 5 == 0  # switches only on the 50 ms clock
    for kw in ({"kind": "sine"}, {"amplitude_V": 0.0}, {"duration_s": 0.05}, {"pre_s": 20.0}):
        with pytest.raises(ParameterError):
            C.design_signal(**{"kind": "pulse", "amplitude_V": 12.0, "duration_s": 10.0, "dt_s": 0.01, **kw})


# ----------------------------------------------------------------------------- fits
def test_fit_recovers_table_5_5_row_in_ms():
    # G1 of Table 5.5 read in ms (the physically consistent unit, docs/actuators.md), pulse test, noise
    num, den, _ = L.scaled(L.TABLE_5_5[0], "ms")
    sig = C.design_signal("pulse", 12.0, 10.0, 0.005)
    rng = np.random.default_rng(11)
    y = 0.6131 + _lsim(num, den, sig.u_V, sig.dt_s) + rng.normal(0.0, 2e-5, sig.n)
    fit = C.fit_transfer_function(sig.t_s, sig.u_V, y)
    assert fit.names == ("b1", "b0", "a1", "a0", "offset_m")
    true = {"b1": num[0], "b0": num[1], "a1": den[1], "a0": den[2]}
    for k in ("b1", "b0", "a1"):
        v, se = fit.param(k)
        assert v == pytest.approx(true[k], rel=0.02), k
        assert abs(v - true[k]) < 4 * se, k  # the standard error is not absurdly small
    v, se = fit.param("a0")  # the near-integrator: 10 s hardly see a 1.6e-4 rad/s pole -> judged by its SE
    assert abs(v - true["a0"]) < 3 * se and se < 0.2 * true["a0"]
    assert fit.param("offset_m")[0] == pytest.approx(0.6131, abs=1e-5)
    assert fit.fit_percent > 95.0
    assert fit.velocity_gain_m_s_V == pytest.approx(num[1] / den[1], rel=0.01)


def test_fit_recovers_generic_second_order_and_delay():
    num, den, delay = [0.5, 2.0], [1.0, 0.8, 4.0], 0.035  # underdamped (zeta 0.2), a LHP zero
    sig = C.design_signal("prbs", 5.0, 20.0, 0.01, seed=3)
    y0 = _lsim(num, den, sig.u_V, sig.dt_s, delay)
    y = y0 + np.random.default_rng(1).normal(0.0, 0.01 * y0.std(), sig.n)
    fit = C.fit_transfer_function(sig.t_s, sig.u_V, y, delay="fit")
    np.testing.assert_allclose(fit.num, num, rtol=0.02)
    np.testing.assert_allclose(fit.den, den, rtol=0.02)
    assert fit.delay_s == pytest.approx(delay, rel=0.05)
    assert fit.fit_percent > 95.0
    # other orders: a first-order lag, and a third-order plant with a zero
    s1 = C.design_signal("step", 2.0, 5.0, 0.01)
    f1 = C.fit_transfer_function(s1.t_s, s1.u_V, _lsim([3.0], [1.0, 2.0], s1.u_V, 0.01), n_poles=1, n_zeros=0)
    np.testing.assert_allclose(np.r_[f1.num, f1.den], [3.0, 1.0, 2.0], rtol=1e-4)
    n3, d3 = [2.0, 10.0], np.polymul([1.0, 1.0], [1.0, 2.0, 10.0])
    f3 = C.fit_transfer_function(sig.t_s, sig.u_V, _lsim(n3, d3, sig.u_V, 0.01), n_poles=3, n_zeros=1)
    np.testing.assert_allclose(np.r_[f3.num, f3.den], np.r_[n3, d3], rtol=1e-3)


def test_standard_errors_match_monte_carlo():
    # the Jacobian standard errors against the spread of 24 noise realisations (white noise: they should agree)
    num, den = [1.0], [1.0, 1.5, 1.0]
    sig = C.design_signal("prbs", 1.0, 15.0, 0.02, seed=5, hold_s=0.4)
    y0 = _lsim(num, den, sig.u_V, sig.dt_s)
    est, ses = [], []
    for k in range(24):
        y = y0 + np.random.default_rng(100 + k).normal(0.0, 0.02, sig.n)
        f = C.fit_transfer_function(sig.t_s, sig.u_V, y, n_poles=2, n_zeros=0)
        est.append(f.values[:3])
        ses.append(f.stderr[:3])
    ratio = np.std(est, axis=0, ddof=1) / np.mean(ses, axis=0)
    assert np.all((ratio > 0.6) & (ratio < 1.6)), ratio  # chi-distribution spread of 24 samples: +-30 %


def test_validation_on_a_second_data_set():
    num, den, _ = L.scaled(L.TABLE_5_5[1], "ms")
    est = C.design_signal("pulse", 12.0, 8.0, 0.005)
    val = C.design_signal("prbs", 12.0, 8.0, 0.005, seed=9, hold_s=0.2)
    rng = np.random.default_rng(2)
    fit = C.fit_transfer_function(est.t_s, est.u_V, _lsim(num, den, est.u_V, 0.005) + rng.normal(0, 2e-5, est.n))
    yv = 0.5 + _lsim(num, den, val.u_V, 0.005) + rng.normal(0, 2e-5, val.n)
    good = C.validate_fit(fit, val.t_s, val.u_V, yv)
    assert good["fit_percent"] > 95.0 and good["offset_m"] == pytest.approx(0.5, abs=1e-4)
    wrong = C.TFFit(**{**fit.__dict__, "den": fit.den * np.array([1.0, 2.0, 1.0])})  # a pole twice as fast
    assert C.validate_fit(wrong, val.t_s, val.u_V, yv)["fit_percent"] < good["fit_percent"] - 1.0


def test_fit_rejects_bad_input():
    t = np.arange(100) * 0.01
    u = np.ones(100)
    for args, kw in (((t, u, np.r_[np.ones(99), np.nan]), {}), ((t, u[:50], u[:50]), {}),
                     ((t, np.zeros(100), u), {}), ((t, u, u), {"n_poles": 0}), ((t, u, u), {"n_zeros": 3}),
                     ((t ** 2, u, u), {}), ((t, u, u), {"delay": "auto"}), ((t, u, u), {"delay": -1.0})):
        with pytest.raises(ParameterError):
            C.fit_transfer_function(*args, **kw)


# ----------------------------------------------------------------------------- PID tuning
def _pc_loops(num, den, g: C.PIDGains, delay=0.0):
    G = control.tf(list(num), list(den))
    if delay > 0:
        G = G * control.tf(*control.pade(delay, 3))
    cn, cd = g.feedback_tf()
    rn, _ = g.setpoint_tf()
    Cy = control.tf(list(cn), list(cd))
    Cr = control.tf(list(rn), list(cd))
    return G, Cy, Cr, control.feedback(G, Cy) * Cr, Cr * control.feedback(1, G * Cy)


def _check_with_python_control(num, den, tun: C.PIDTuning, delay=0.0):
    sp = tun.spec
    G, Cy, Cr, Tyr, Tur = _pc_loops(num, den, tun.gains, delay)
    gm, pm, _, wpc, wgc, _ = control.stability_margins(Cy * G)
    assert pm >= sp.phase_margin_deg - 0.2
    gms = np.atleast_1d(control.stability_margins(Cy * G, returnall=True)[0])
    upper = gms[gms > 1.0]  # the spec is the upper gain margin (a lower one, gm < 1, is a gain reduction)
    if upper.size:
        assert 20 * math.log10(upper.min()) >= sp.gain_margin_db - 0.05
        assert tun.achieved["gain_margin_db"] == pytest.approx(20 * math.log10(upper.min()), abs=0.05)
    else:
        assert math.isinf(tun.achieved["gain_margin_db"])
    assert np.all(control.feedback(Cy * G, 1).poles().real < 0)
    t = np.linspace(0.0, tun.achieved["t"][-1], 20001)
    # the products keep a cancelling s/s (DC gain 0/0): the final value is the set-point (integral action)
    info = control.step_info(Tyr * sp.step_m, timepts=t, final_output=sp.step_m)
    assert info["Overshoot"] <= sp.overshoot_pct + 0.05
    u = control.forced_response(Tur, t, np.full(t.size, sp.step_m)).outputs
    assert np.max(np.abs(u)) <= sp.u_max_V * 1.002
    # and the tuner's own report agrees with python-control
    a = tun.achieved
    assert a["phase_margin_deg"] == pytest.approx(pm, abs=0.05)
    assert a["crossover_rad_s"] == pytest.approx(wgc, rel=1e-3)
    assert a["rise_time_s"] == pytest.approx(info["RiseTime"], rel=0.01)
    assert a["settling_time_s"] == pytest.approx(info["SettlingTime"], rel=0.02)
    return info


@pytest.mark.parametrize("plant", ["la23_model", "G1_ms", "generic"])
def test_tuned_pid_meets_its_specs_checked_by_python_control(plant, la23):
    if plant == "la23_model":  # velocity gain / (s (tau_m s + 1)(tau_e s + 1)) of the preset
        ax = HBridgeAxis(la23, load_mass_kg=LOAD_KG)
        kv = ax.steady_speed_m_s(12.0) / 12.0
        den = np.polymul([1.0, 0.0], np.polymul([ax.mechanical_time_constant_s, 1.0], [la23.tau_s, 1.0]))
        num, den = np.array([kv]) / den[0], den / den[0]
    elif plant == "G1_ms":
        num, den, _ = L.scaled(L.TABLE_5_5[0], "ms")
    else:
        num, den = np.array([0.5, 2.0]), np.array([1.0, 0.8, 4.0])
    spec = C.PIDSpec(phase_margin_deg=60.0, overshoot_pct=5.0, u_max_V=24.0, step_m=0.030)
    tun = C.tune_pid(num, den, spec)
    assert tun.ok, tun.meets
    _check_with_python_control(num, den, tun)


def test_tune_pid_hits_a_given_crossover_and_rejects_impossible_specs():
    num, den, _ = L.scaled(L.TABLE_5_5[0], "ms")
    tun = C.tune_pid(num, den, C.PIDSpec(crossover_rad_s=3.0, phase_margin_deg=60.0, u_max_V=24.0))
    _, pm, _, _, wgc, _ = control.stability_margins(_pc_loops(num, den, tun.gains)[1] * control.tf(num, den))
    assert wgc == pytest.approx(3.0, rel=1e-3) and pm >= 59.8
    # past the RHP zero (+17.8 rad/s) no PID keeps a 60 deg margin
    with pytest.raises(ParameterError, match="crossover_rad_s"):
        C.tune_pid(num, den, C.PIDSpec(crossover_rad_s=200.0))
    with pytest.raises(ParameterError):
        C.PIDSpec(phase_margin_deg=95.0)


def test_discrete_pid_follows_the_continuous_design():
    # the sampled controller (1 kHz, origin at 0.6 m) on the exact ZOH plant vs the continuous closed loop
    num, den, _ = L.scaled(L.TABLE_5_5[0], "ms")
    tun = C.tune_pid(num, den, C.PIDSpec())
    h = 1e-3
    A, B, Cc, D = signal.tf2ss(num, den)
    Ad, Bd, Cd, _, _ = signal.cont2discrete((A, B, Cc, D), h)
    pid = C.DiscretePID(tun.gains, h, u_max_V=1e9)
    pid.reset(0.6)
    x = np.zeros((2, 1))
    n = int(tun.achieved["t"][-1] / h)
    y = np.zeros(n)
    for k in range(n):
        y[k] = 0.6 + (Cd @ x).item()
        u = pid.step(0.6 + tun.spec.step_m, y[k])
        x = Ad @ x + Bd * u
    ref = np.interp(np.arange(n) * h, tun.achieved["t"], tun.achieved["y"])
    assert np.max(np.abs(y - 0.6 - ref)) < 0.01 * tun.spec.step_m


# ----------------------------------------------------------------------------- the simulated LA23
def test_speed_per_volt_two_derivations_and_the_simulation(la23):
    ax = HBridgeAxis(la23, load_mass_kg=LOAD_KG)
    for v in (6.0, 12.0, 24.0, -12.0):
        mine = C.steady_speed_per_volt(la23, v, LOAD_KG * G_) * abs(v)
        assert mine == pytest.approx(abs(ax.steady_speed_m_s(v)), rel=1e-12)
        out = ax.simulate(np.full(4000, v), 1e-3)  # 4 s: the slope of the last second
        slope = (out[-1, 0] - out[-1000, 0]) / 0.999
        assert abs(slope) == pytest.approx(mine, rel=2e-3)
    # no load: the data-sheet no-load speed at the supply (the calibration point, docs/actuators.md)
    assert C.steady_speed_per_volt(la23, 24.0) * 24.0 == pytest.approx(la23.no_load_speed_m_s, rel=1e-12)


def test_thesis_procedure_on_the_simulated_la23(la23):
    rig = J.SimulatedRig(la23, load_mass_kg=LOAD_KG, noise_m=1e-5, seed=1)
    sig = C.design_signal("pulse", 12.0, 10.0, 1 / 200)  # the CLI defaults
    rec = rig.run(1, sig.dt_s, sig.u_V)
    assert np.all(np.abs(np.diff(rec.y_m)) < 3 * Q)  # Hall steps, no jumps
    fit = C.fit_transfer_function(rec.t_s, rec.u_V, rec.y_m, *C.THESIS_STRUCTURE)
    assert fit.fit_percent > 95.0
    kv_model = 0.5 * (C.steady_speed_per_volt(la23, 12.0, LOAD_KG * G_) + C.steady_speed_per_volt(la23, -12.0, LOAD_KG * G_))
    assert fit.velocity_gain_m_s_V == pytest.approx(kv_model, rel=0.02)
    kv_nl = la23.no_load_speed_m_s / la23.supply_voltage_V  # 5 mm/s at 24 V: friction and load take ~2 %
    assert fit.velocity_gain_m_s_V == pytest.approx(kv_nl, rel=0.04)
    # Table 5.5: both readings of the thesis's fast pole against ours; the ms reading is within a
    # decade, the s reading ~4 decades away (docs/characterise.md)
    tab = C.table_5_5_comparison(fit, datasheet=la23)
    rows = tab.as_records()
    ours = rows[0]
    assert ours["model"] == "fit" and ours["pole_fast_rad_s"] < 0
    for unit, lo, hi in (("ms", 0.0, 1.5), ("s", 3.0, 5.0)):
        d = [abs(math.log10(ours["pole_fast_rad_s"] / r["pole_fast_rad_s"])) for r in rows if r["time_unit"] == unit
             and r["model"] != "fit"]
        assert all(lo <= x <= hi for x in d), (unit, d)
    kv_ms = [r["velocity_gain_m_s_V"] for r in rows if r["time_unit"] == "ms"]
    assert all(5.0 < k / fit.velocity_gain_m_s_V < 15.0 for k in kv_ms)  # the thesis's rig ~10x our assumed speed


def test_pid_on_the_hbridge_actuator_in_closed_loop(la23):
    # tune on a fit of the simulated LA23, then close the loop on HBridgeSim through its Hall counter
    rig = J.SimulatedRig(la23, load_mass_kg=LOAD_KG, noise_m=0.0)
    sig = C.design_signal("pulse", 12.0, 10.0, 1 / 200)
    rec = rig.run(1, sig.dt_s, sig.u_V)
    fit = C.fit_transfer_function(rec.t_s, rec.u_V, rec.y_m)
    h = sig.dt_s
    spec = C.PIDSpec(sample_time_s=h)
    tun = C.tune_pid(fit.num, fit.den, spec, fit.delay_s)
    _check_with_python_control(fit.num, fit.den, tun, delay=fit.delay_s + 0.5 * h)  # the ZOH's half sample
    sim = HBridgeSim([HBridgeAxis(la23, load_mass_kg=LOAD_KG)])
    lmin = la23.length_min_m
    y0 = lmin + sim.hall_counts[0] * Q
    pid = C.DiscretePID(tun.gains, h, 24.0)
    pid.reset(y0)
    n = int(2.5 * tun.achieved["settling_time_s"] / h)
    y = np.zeros(n)
    u = np.zeros(n)
    for k in range(n):
        y[k] = lmin + sim.hall_counts[0] * Q
        u[k] = pid.step(y0 + spec.step_m, y[k])
        sim.step([u[k]], h)
    m = C.step_metrics(np.arange(n) * h, y - y0, u, spec.step_m)
    assert m["overshoot_pct"] <= spec.overshoot_pct + 100 * Q / spec.step_m  # + one count
    assert m["peak_u_V"] <= 24.0
    assert abs(y[-1] - (y0 + spec.step_m)) <= 2 * Q
    assert m["rise_time_s"] == pytest.approx(tun.achieved["rise_time_s"], rel=0.1)
    assert m["settling_time_s"] == pytest.approx(tun.achieved["settling_time_s"], rel=0.25)


@pytest.mark.realtime  # a rig at 100 Hz over a pty: its timing jitter is checked
def test_serial_rig_on_simulated_board_matches_in_process_rig(la23):
    from runtime_harness import ProcLa23

    sig = C.design_signal("pulse", 24.0, 5.0, 0.01)
    # the board in its own process (`helideck sim-la23`, the same SimLa23 with HBridgeAxis(la23, load 3 kg,
    # gravity)): in this process its thread shared the interpreter lock with the rig's loop, and an answer
    # of 500 came after the 50 ms timeout now and then on the 2-core CI machine (comm_loss 0.002)
    with ProcLa23(load_kg=LOAD_KG, duration_s=60.0) as board:
        rig = J.SerialRig(board.path, origin_m=la23.length_min_m)
        try:
            y0 = rig.position_m(2)
            rec = rig.run(2, sig.dt_s, sig.u_V)
        finally:
            rig.close()
    assert y0 == pytest.approx(la23.length_min_m + 0.5 * la23.stroke_m, abs=Q)
    # the rig kept pace within 0.1 s (10 samples; a single 59 ms scheduling hiccup of a shared 2-core CI
    # machine was seen); that the pacing did not disturb the record is what the comparisons below check
    assert rec.comm_loss == 0.0 and rec.timing_jitter_s < 0.1
    ref = J.SimulatedRig(la23, load_mass_kg=LOAD_KG, noise_m=0.0).run(2, sig.dt_s, sig.u_V)
    # the board's 1 ms tick and the Hall counts shift an edge by at most a count or two; a voltage
    # applied late by the rig's wall-clock pacing moves the rod for that much longer or shorter: at most
    # the rod's top speed times the run's measured pacing error, at each of the pulse's two edges
    v_top = float(np.max(np.abs(np.diff(ref.y_m)))) / sig.dt_s
    err = float(np.max(np.abs((rec.y_m - rec.y_m[0]) - (ref.y_m - ref.y_m[0]))))
    assert err <= 2 * Q + 2 * v_top * rec.timing_jitter_s, (err, Q, v_top, rec.timing_jitter_s)
    fs = C.fit_transfer_function(rec.t_s, rec.u_V, rec.y_m)
    fi = C.fit_transfer_function(ref.t_s, ref.u_V, ref.y_m)
    # tolerance: one Hall count over the pulse's displacement (7.3 mm: 2.6 %); a count moved at a rest
    # level moved the 12 V / 4 s fit by 2.5 % for a 6.7 % share, so this has a margin of ~2.5
    tol = Q / np.ptp(ref.y_m)
    assert fs.velocity_gain_m_s_V == pytest.approx(fi.velocity_gain_m_s_V, rel=tol)
    assert fs.fit_percent > 90.0 and fi.fit_percent > 90.0


def test_rig_refuses_a_test_that_leaves_the_stroke(la23):
    rig = J.SimulatedRig(la23)
    spec = J.CharacteriseSpec(test="step", amplitude_V=24.0, duration_s=60.0)
    with pytest.raises(ParameterError, match="stroke"):
        J.run_characterisation(spec, rig, la23)
    with pytest.raises(ParameterError, match="--axis"):
        rig.run(4, 0.01, np.zeros(10))


# ----------------------------------------------------------------------------- CLI
def _cli(*args):
    exe = Path(sys.executable).with_name("helideck")
    return subprocess.run([str(exe), *args], capture_output=True, text=True, timeout=300)


def test_cli_characterise_writes_an_actuator_config_that_loads_back(tmp_path, la23):
    r = _cli("characterise", "--axis", "2", "--duration", "8", "--out", str(tmp_path), "--json")
    assert r.returncode == 0, r.stderr
    d = json.loads(r.stdout)
    act_file = tmp_path / "axis2_actuator.toml"
    chr_file = tmp_path / "axis2_characterisation.toml"
    assert {Path(p).name for p in d["files"].values()} == {act_file.name, chr_file.name, "axis2_characterisation.png",
                                                           "axis2_characterisation.json"}
    back = actuator_from_mapping(tomllib.loads(act_file.read_text()), origin=str(act_file))
    assert back.rated_force_N == la23.rated_force_N and back.no_load_speed_m_s == la23.no_load_speed_m_s
    assert chr_file.name in back.source
    table, gains, (num, den, delay) = J.load_characterisation(chr_file)
    assert gains.kp == pytest.approx(d["gains"]["kp_V_m"], rel=1e-12)
    assert table["axis"] == 2 and table["actuator_file"] == act_file.name
    est = table["data"]["estimation"]
    assert len(est["u_V"]) == len(est["y_m"]) == 1600
    # the saved gains on the saved model, checked independently
    G = control.tf(list(num), list(den))
    cn, cd = gains.feedback_tf()
    _, pm, _, _, _, _ = control.stability_margins(control.tf(list(cn), list(cd)) * G)
    assert pm >= 60.0 - 0.5  # ZOH half-sample delay is inside the design, not in this check: only more margin
    assert d["achieved_rig"]["overshoot_pct"] <= 5.0 + 100 * Q / 0.03
    assert d["velocity_gain_m_s_V"] == pytest.approx(d["model_speed_per_volt_m_s_V"], rel=0.03)
    rep = json.loads((tmp_path / "axis2_characterisation.json").read_text())
    assert rep["provenance"]["versions"]["numpy"] == np.__version__


@pytest.mark.parametrize("args,name", [(("--axis", "4"), "--axis"), (("--axis", "1", "--rig", "serial"), "--port"),
                                       (("--axis", "1", "--test", "chirp"), "--test"),
                                       (("--axis", "1", "--amplitude-v", "30"), "--amplitude-v")])
def test_cli_bad_input_is_one_line_exit_2(tmp_path, args, name):
    r = _cli("characterise", *args, "--out", str(tmp_path))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and name in lines[0]
    assert not list(tmp_path.iterdir())
