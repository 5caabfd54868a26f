"""Table 5.5 analysis (helideck.studies.lab_tf) cross-checked against python-control."""

import math

import control
import numpy as np
import pytest
from scipy import signal

from helideck.errors import ParameterError
from helideck.studies import lab_tf as L
from helideck.studies.table import Table


def _ct(tf, unit="s"):
    num, den, pid = L.scaled(tf, unit)
    G = control.tf(num, den)
    C = control.tf(list(pid), [1.0, 0.0])
    return G, C


@pytest.mark.parametrize("tf", L.TABLE_5_5, ids=lambda t: f"G{t.actuator}")
def test_open_loop_against_python_control(tf):
    G, _ = _ct(tf)
    o = L.open_loop(tf)
    np.testing.assert_allclose(sorted(G.poles().real), [o["pole_fast"], o["pole_slow"]], rtol=1e-6)
    assert G.zeros().real[0] == pytest.approx(o["zero"], rel=1e-12) and o["rhp_zero"]
    assert control.dcgain(G) == pytest.approx(o["dc_gain_m_V"], rel=1e-9)
    # the near-integrator: slow pole ~ -a0/a1, far below the fast one
    assert o["pole_slow"] == pytest.approx(-tf.den[2] / tf.den[1], rel=1e-4)  # first order in a0/a1^2
    assert abs(o["pole_slow"]) < 1e-4 * abs(o["pole_fast"])


@pytest.mark.parametrize("tf", L.TABLE_5_5, ids=lambda t: f"G{t.actuator}")
def test_velocity_gain_is_the_ramp_slope(tf):
    # unit-voltage step: after the fast mode has died, y' = b0/a1 (independent: simulated with scipy)
    o = L.open_loop(tf)
    tau = o["mech_time_constant_s"]
    t = np.linspace(0.0, 20 * tau, 4001)
    _, y = signal.step(signal.lti(*L.scaled(tf)[:2]), T=t)
    slope = (y[-1] - y[-2]) / (t[-1] - t[-2])
    assert slope == pytest.approx(o["velocity_gain_m_s_V"], rel=2e-3)


@pytest.mark.parametrize("tf", L.TABLE_5_5, ids=lambda t: f"G{t.actuator}")
def test_closed_loop_against_python_control(tf):
    G, C = _ct(tf)
    T = control.feedback(C * G, 1)
    cl = L.closed_loop(tf)
    np.testing.assert_allclose(np.sort_complex(T.poles()), np.sort_complex(cl["poles"]), rtol=1e-6)
    assert cl["stable"] == bool(np.all(T.poles().real < 0))
    gm, pm, sm, wg, wc, ws = control.stability_margins(C * G)
    if cl["stable"]:
        assert cl["crossover_rad_s"] == pytest.approx(wc, rel=1e-6)
        assert cl["phase_margin_deg"] == pytest.approx(pm, abs=1e-4)


def test_published_gains_meet_pid_tuner_phase_margin_but_loop_3_is_unstable():
    cls = [L.closed_loop(t) for t in L.TABLE_5_5]
    assert cls[0]["stable"] and cls[1]["stable"] and not cls[2]["stable"]
    assert 55.0 < cls[0]["phase_margin_deg"] < 65.0 and 55.0 < cls[1]["phase_margin_deg"] < 65.0
    # loop 3: kd beyond -1/b1 flips the s^3 coefficient; the s^2 coefficient is negative as well, so the
    # instability does not hinge on the rounding of b1
    assert cls[2]["leading_coeff"] < 0 and cls[2]["char_poly"][1] < 0
    assert L.TABLE_5_5[2].kd > cls[2]["kd_critical"]


@pytest.mark.parametrize("tf", L.TABLE_5_5[:2], ids=lambda t: f"G{t.actuator}")
def test_step_response_against_python_control(tf):
    m = L.step_metrics(tf)
    G, C = _ct(tf)
    resp = control.step_response(control.feedback(C * G, 1), T=m["t"])
    y_ct = np.squeeze(resp.outputs) * L.STEP_REFERENCE_M
    np.testing.assert_allclose(m["y"], y_ct, atol=1e-6 * L.STEP_REFERENCE_M)
    assert m["final_m"] == pytest.approx(L.STEP_REFERENCE_M, rel=1e-3)
    # the RHP zero with an ideal D term: the output jumps the wrong way at once, by kd b1 / (1 + kd b1) r
    cl = L.closed_loop(tf)
    assert m["initial_m"] == pytest.approx(cl["kd_b1"] / cl["leading_coeff"] * L.STEP_REFERENCE_M)
    assert m["undershoot_m"] < -L.STEP_REFERENCE_M


@pytest.mark.parametrize("tf", L.TABLE_5_5, ids=lambda t: f"G{t.actuator}")
def test_ms_hypothesis_scales_time_by_1000(tf):
    s, ms = L.open_loop(tf, "s"), L.open_loop(tf, "ms")
    assert ms["pole_fast"] == pytest.approx(1e3 * s["pole_fast"])
    assert ms["zero"] == pytest.approx(1e3 * s["zero"])
    assert ms["velocity_gain_m_s_V"] == pytest.approx(1e3 * s["velocity_gain_m_s_V"])
    assert ms["dc_gain_m_V"] == pytest.approx(s["dc_gain_m_V"])
    cs, cms = L.closed_loop(tf, "s"), L.closed_loop(tf, "ms")
    np.testing.assert_allclose(np.sort_complex(cms["poles"]), 1e3 * np.sort_complex(cs["poles"]), rtol=1e-6)


def test_time_unit_table_numbers():
    t = L.table_time_unit()
    assert isinstance(t, Table) and len(t.rows) == 6
    rec = {(r["actuator"], r["time_unit"]): r for r in t.as_records()}
    # s: ~0.05 mm/s at 24 V, two orders below the data sheet; ms: ~51-53 mm/s, one order above
    for a in (1, 2, 3):
        assert 0.009 < rec[(a, "s")]["speed_ratio"] < 0.012
        assert 9.0 < rec[(a, "ms")]["speed_ratio"] < 12.0
        assert 0.04 < rec[(a, "ms")]["mech_tau_s"] < 0.13
    assert rec[(1, "ms")]["speed_at_supply_mm_s"] == pytest.approx(4.4e-8 / 0.02057 * 24 * 1e6)


def test_identified_model_simulation_matches_the_analytic_ramp():
    tf = L.TABLE_5_5[0]
    dt = 1e-3
    y = L.simulate_identified(tf, np.ones(3000), dt, "ms")  # 3 s of 1 V with the ms reading
    o = L.open_loop(tf, "ms")
    assert (y[-1] - y[-2]) / dt == pytest.approx(o["velocity_gain_m_s_V"], rel=1e-3)
    assert y[20] < 0  # the RHP zero: it first moves the wrong way
    with pytest.raises(ParameterError):
        L.simulate_identified(tf, [1.0, math.nan], dt)
    with pytest.raises(ParameterError):
        L.open_loop(tf, "minutes")


def test_all_tables_render_consistently():
    tabs = L.lab_tf_tables()
    assert [t.key for t in tabs] == ["lab_tf_published", "lab_tf_open_loop_s", "lab_tf_open_loop_ms",
                                     "lab_tf_time_unit", "lab_tf_closed_loop_s", "lab_tf_closed_loop_ms"]
    pub = tabs[0].as_records()
    assert pub[2]["kd"] == 659446.1 and pub[0]["b1"] == -2.47e-6
