"""The voltage-driven LA23 behind an H-bridge (helideck.dynamics.hbridge).

References: the preset's data-sheet points (no-load / full-load speed at 24 V), the DC-motor steady
state ``K_e (V - K_e v)/R = F_c + b v`` written out here, and the closed-form (matrix-exponential, via
scipy) step response of the linear RL + inertia model with the time constants computed from the
preset's parameters.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.linalg import expm

from helideck.dynamics.actuators import load_actuator_preset
from helideck.dynamics.hbridge import LA23_HALL_COUNTS_PER_M, HBridgeAxis, HBridgeSim
from helideck.errors import ParameterError

LA23 = load_actuator_preset("linak-la23")
KE = LA23.back_emf_constant_V_s_m
R = LA23.winding_resistance_ohm
FC = LA23.coulomb_friction_N
B = LA23.viscous_friction_N_s_m
G = 9.80665


def _steady(ax: HBridgeAxis, volts: float, seconds: float = 2.0, dt: float = 1e-3) -> float:
    out = ax.simulate(np.full(int(seconds / dt), volts), dt)
    return float(out[-int(0.2 / dt):, 1].mean())


def test_no_load_speed_at_24V_is_the_data_sheet_point():
    ax = HBridgeAxis(LA23, gravity_m_s2=0.0)
    assert _steady(ax, 24.0) == pytest.approx(LA23.no_load_speed_m_s, rel=1e-4)  # 5.0 mm/s


def test_rated_load_speed_at_24V_is_the_full_load_point():
    # the rated 2500 N as a weight on a vertical rod; the default current limit sits exactly at the
    # full-load current, so the last part of the approach is slow (m_eff / b ~ 1.8 s): run 25 s
    ax = HBridgeAxis(LA23, load_mass_kg=LA23.rated_force_N / G, gravity_m_s2=G)
    assert _steady(ax, 24.0, seconds=25.0) == pytest.approx(LA23.full_load_speed_m_s, rel=2e-3)  # 3.5 mm/s
    # with a current limit out of the way the line alone gives the same point (faster approach)
    ax2 = replace(ax, actuator=replace(LA23, current_limit_A=10.0))
    assert _steady(ax2, 24.0, seconds=3.0) == pytest.approx(LA23.full_load_speed_m_s, rel=1e-3)


def test_speed_is_linear_in_voltage_above_the_friction_threshold():
    ax = HBridgeAxis(LA23, gravity_m_s2=0.0)
    volts = np.array([2.0, 4.0, 8.0, 12.0, 16.0, 20.0, 24.0])
    v = np.array([_steady(ax, u, seconds=0.5) for u in volts])
    # DC motor steady state K_e (V - K_e v)/R = F_c + b v  =>  v = (K_e V/R - F_c) / (K_e^2/R + b)
    expect = (KE * volts / R - FC) / (KE ** 2 / R + B)
    np.testing.assert_allclose(v, expect, rtol=1e-4)
    slope, icpt = np.polyfit(volts, v, 1)
    assert np.max(np.abs(np.polyval([slope, icpt], volts) - v)) < 1e-3 * v.max()  # a straight line
    assert -icpt / slope == pytest.approx(R * FC / KE, rel=1e-3)  # threshold 0.30 V: friction
    # below the threshold the screw does not move
    assert abs(_steady(ax, 0.9 * R * FC / KE, seconds=0.5)) < 1e-9


def test_reverse_voltage_reverses():
    ax = HBridgeAxis(LA23, gravity_m_s2=0.0)
    for u in (6.0, 24.0):
        assert _steady(ax, -u, seconds=0.5) == pytest.approx(-_steady(ax, u, seconds=0.5), rel=1e-9)
        assert _steady(ax, -u, seconds=0.5) < 0
    # lowering a weight through the self-locking screw: the motor must push it down,
    # K_e (V - K_e v)/R = -F_c + eta_b W + b v (eta_b < 0) while v < 0
    m = 50.0
    axg = HBridgeAxis(LA23, load_mass_kg=m)
    eb = LA23.backdrive_efficiency
    u = -12.0
    expect = (KE * u / R + FC - eb * m * G) / (KE ** 2 / R + B)
    assert _steady(axg, u, seconds=1.0) == pytest.approx(expect, rel=1e-3)
    assert expect < 0


def test_end_stops_hold_and_the_screw_holds_a_weight():
    ax = HBridgeAxis(LA23, load_mass_kg=50.0)
    lmax, lmin = LA23.length_max_m, LA23.length_min_m
    out = ax.simulate(np.full(6000, 24.0), 1e-3, x0=(lmax - 0.01, 0.0))  # 10 mm from the end, 6 s at 5 mm/s
    assert out[-1, 0] == pytest.approx(lmax, abs=0.5e-3)
    assert np.all(out[:, 0] < lmax + 0.5e-3)
    assert abs(out[-1, 1]) < 1e-6
    out = ax.simulate(np.full(6000, -24.0), 1e-3, x0=(lmin + 0.01, 0.0))
    assert out[-1, 0] == pytest.approx(lmin, abs=0.5e-3)
    assert np.all(out[:, 0] > lmin - 0.5e-3)
    # 0 V (braking) with a 50 kg weight: the self-locking screw holds it
    out = ax.simulate(np.zeros(5000), 1e-3)
    assert np.ptp(out[:, 0]) < 1e-6


def test_step_response_first_order_without_inductance():
    # tau_s = 0: w' = (K_e V/R - F_c - (K_e^2/R + b) w) / m_eff, a first-order lag with
    # tau_m = m_eff R / (K_e^2 + b R) from the parameters; initial slope w_inf / tau_m
    act = replace(LA23, tau_s=0.0)
    ax = HBridgeAxis(act, load_mass_kg=5.0, gravity_m_s2=0.0)
    m_eff = act.reflected_mass_kg + 5.0 / act.screw_efficiency
    tau_m = m_eff / (KE ** 2 / R + B)
    assert ax.mechanical_time_constant_s == pytest.approx(tau_m)
    assert 5e-3 < tau_m < 10e-3
    u = 6.0  # below the current limit: the line alone
    w_inf = (KE * u / R - FC) / (KE ** 2 / R + B)
    dt = 1e-4
    sim = HBridgeSim([ax])
    w = []
    for _ in range(500):
        sim.step([u], dt)
        w.append(sim.nut_speeds[0])  # the motor side (the rod follows through the 100 Hz link)
    w = np.array(w)
    t = dt * np.arange(1, 501)
    np.testing.assert_allclose(w, w_inf * (1 - np.exp(-t / tau_m)), atol=0.005 * w_inf)
    slope = w[2] / t[2]  # over the first 0.3 ms (4 % of tau_m)
    assert slope == pytest.approx(w_inf / tau_m, rel=0.03)
    # the rod: the same final speed, and the travel w_inf (t - tau_m (1 - e^-t/tau_m)) once the link settled
    out = ax.simulate(np.full(500, u), dt)
    assert out[-1, 1] == pytest.approx(w_inf, rel=0.01)
    x_ref = w_inf * (t[-1] - tau_m * (1 - math.exp(-t[-1] / tau_m)))
    assert out[-1, 0] - out[0, 0] == pytest.approx(x_ref, rel=0.03)


def test_step_response_second_order_with_inductance():
    # tau_e x' = K_e (V - K_e w)/R - x,  m_eff w' = x - F_c - b w: the motor starts when x reaches F_c
    # (at t0 = -tau_e ln(1 - F_c R / (K_e V))); closed form from there by the matrix exponential
    ax = HBridgeAxis(LA23, load_mass_kg=5.0, gravity_m_s2=0.0)
    tau_e = LA23.tau_s
    m_eff = ax.effective_mass_kg
    u = 6.0
    x_inf = KE * u / R
    t0 = -tau_e * math.log(1 - FC / x_inf)
    a = np.array([[-1 / tau_e, -KE ** 2 / (R * tau_e), 0.0],
                  [1 / m_eff, -B / m_eff, -1.0 / m_eff],
                  [0.0, 0.0, 0.0]])
    forcing = np.array([x_inf / tau_e, 0.0, 0.0])  # (constant input folded into an augmented state)
    aug = np.zeros((4, 4))
    aug[:3, :3] = a
    aug[:3, 3] = forcing
    z0 = np.array([FC, 0.0, FC, 1.0])  # x, w, F_c (constant), 1
    dt = 2e-4
    t = dt * np.arange(1, 301)
    ref = np.array([(expm(aug * (ti - t0)) @ z0)[1] if ti > t0 else 0.0 for ti in t])
    sim = HBridgeSim([ax])
    w = []
    for _ in t:
        sim.step([u], dt)
        w.append(sim.nut_speeds[0])
    w = np.array(w)
    w_inf = (x_inf - FC) / (KE ** 2 / R + B)
    np.testing.assert_allclose(w, ref, atol=0.005 * w_inf)
    out = ax.simulate(np.full(t.size, u), dt)
    assert out[-1, 1] == pytest.approx(ref[-1], rel=0.01)  # the rod, after the link settled
    # the RL start: the current rises at V/L = V/(R tau_e) at t = 0
    sim = HBridgeSim([ax])
    sim.step([u], 1e-5)
    assert sim.currents_A[0] / 1e-5 == pytest.approx(u / (R * tau_e), rel=0.01)
    # underdamped as the time constants say: zeta = sqrt(tau_m/tau_e)/2 < 1 -> an overshoot
    zeta = 0.5 * math.sqrt(ax.mechanical_time_constant_s / tau_e)
    assert zeta < 1 and w.max() > w_inf * 1.01


def test_hall_counts_are_quantised_at_the_la23_resolution():
    assert 1e3 / LA23_HALL_COUNTS_PER_M == pytest.approx(0.1875)  # mm a count, 3 mm spindle
    ax = HBridgeAxis(LA23, gravity_m_s2=0.0)
    sim = HBridgeSim([ax, ax], x0=(LA23.length_min_m, 0.0))
    seen = []
    for _ in range(200):
        sim.step([24.0, 0.0], 1e-3)
        seen.append(sim.hall_counts.copy())
    seen = np.array(seen)
    assert seen.dtype == np.int64
    stroke = sim.strokes[0]
    assert seen[-1, 0] == math.floor(stroke * LA23_HALL_COUNTS_PER_M)
    assert np.all(np.diff(seen[:, 0]) >= 0) and seen[-1, 0] >= 4  # ~1 mm in 0.2 s: 5 counts
    assert np.all(seen[:, 1] == 0)


def test_state_carries_between_steps_and_matches_simulate():
    ax = HBridgeAxis(LA23, load_mass_kg=20.0)
    volts = np.concatenate([np.full(300, 12.0), np.full(300, -20.0), np.full(300, 3.0)])
    ref = ax.simulate(volts, 1e-3)
    sim = HBridgeSim([ax])
    for u in volts:
        sim.step([u], 1e-3)
    assert sim.positions[0] == pytest.approx(ref[-1, 0], abs=1e-12)
    assert sim.speeds[0] == pytest.approx(ref[-1, 1], abs=1e-12)


def test_bad_input_names_the_parameter():
    ax = HBridgeAxis(LA23)
    with pytest.raises(ParameterError, match="volts"):
        ax.simulate(np.array([30.0]), 1e-3)
    with pytest.raises(ParameterError, match="volts"):
        ax.simulate(np.array([np.nan]), 1e-3)
    with pytest.raises(ParameterError, match="dt"):
        ax.simulate(np.array([1.0]), 0.0)
    with pytest.raises(ParameterError, match="load_mass_kg"):
        HBridgeAxis(LA23, load_mass_kg=0.0)
    with pytest.raises(ParameterError, match="actuator"):
        HBridgeAxis(replace(LA23, kind="ideal"))
    with pytest.raises(ParameterError, match="volts"):
        HBridgeSim([ax, ax]).step([1.0], 1e-3)
