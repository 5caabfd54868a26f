"""The identified actuator transfer functions of thesis Table 5.5, and what they imply.

§5.6: each LA23 of the lab prototype was driven by a voltage pulse and its
displacement [m] recorded; MATLAB's System Identification Toolbox fitted

``G_i(s) = (b1 s + b0) / (s^2 + a1 s + a0)``   [m per V]

and PID Tuner gave ``C(s) = kp + ki / s + kd s`` (ideal parallel form, no
derivative filter published) for a 30 mm step. This module checks the model
physically (pure functions, numpy/scipy only; ``tests/test_lab_tf.py``
cross-checks every number against python-control):

* poles and zeros: a right-half-plane zero and a near-integrator;
* DC gain (meaningless: it is set by the near-integrator) and the velocity
  gain ``b0 / a1`` [m/s per V], i.e. the no-load speed per volt;
* that speed at 24 V against the LA23 data-sheet speed, and the time unit
  hypothesis (the model's time in ms instead of s, ``s -> s / 1000``);
* the closed loop with the published gains: poles, stability, gain crossover,
  phase margin, the 30 mm step response.

Every table returned is a :class:`helideck.studies.table.Table`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from helideck.dynamics.actuators import ActuatorParams, load_actuator_preset
from helideck.errors import ParameterError, check_positive
from helideck.studies.table import Table

__all__ = [
    "IdentifiedTF", "TABLE_5_5", "STEP_REFERENCE_M", "TIME_UNITS", "SUPPLY_V",
    "scaled", "open_loop", "closed_loop", "step_metrics", "identified_state_space", "simulate_identified",
    "table_published", "table_open_loop", "table_time_unit", "table_closed_loop", "lab_tf_tables",
]

SOURCE = "Thesis Table 5.5 and sec. 5.6 (30 mm step tests, input voltage pulse, output displacement in m)"
STEP_REFERENCE_M = 0.030
SUPPLY_V = 24.0
#: seconds per unit of the model's time variable for each hypothesis
TIME_UNITS = {"s": 1.0, "ms": 1e-3}


@dataclass(frozen=True)
class IdentifiedTF:
    """One row of Table 5.5: ``(b1 s + b0) / (s^2 + a1 s + a0)`` and its PID gains."""

    actuator: int
    num: tuple[float, float]
    den: tuple[float, float, float]
    kp: float
    ki: float
    kd: float


TABLE_5_5 = (
    IdentifiedTF(1, (-2.47e-6, 4.4e-8), (1.0, 0.02057, 3.21e-9), 3986.4, 0.69, 219653.2),
    IdentifiedTF(2, (-6.075e-7, 2.38e-8), (1.0, 0.0108, 8.15e-18), 7715.8, 3.54, 993512.6),
    IdentifiedTF(3, (-1.52e-6, 1.74e-8), (1.0, 0.008, 2.58e-9), 13908.8, 73.34, 659446.1),
)


def _unit(time_unit: str) -> float:
    if time_unit not in TIME_UNITS:
        raise ParameterError("time_unit", time_unit, "one of " + ", ".join(TIME_UNITS))
    return TIME_UNITS[time_unit]


def scaled(tf: IdentifiedTF, time_unit: str = "s") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Plant numerator, denominator and PID ``(kd, kp, ki)`` in seconds.

    If the model's time unit is ``u`` seconds, its Laplace variable is
    ``p = u s``: ``G(s) = G_pub(u s)`` and ``C(s) = kp + ki / (u s) + kd u s``.
    Returned as monic-denominator polynomial coefficients (highest power first).
    """
    u = _unit(time_unit)
    b1, b0 = tf.num
    _, a1, a0 = tf.den
    num = np.array([b1 * u, b0]) / u**2
    den = np.array([1.0, a1 / u, a0 / u**2])
    pid = np.array([tf.kd * u, tf.kp, tf.ki / u])
    return num, den, pid


def open_loop(tf: IdentifiedTF, time_unit: str = "s", supply_V: float = SUPPLY_V,
              reference_m: float = STEP_REFERENCE_M) -> dict[str, float]:
    """Poles, zero, gains and their physical reading for one plant [SI, time in s]."""
    check_positive("supply_V", supply_V)
    num, den, pid = scaled(tf, time_unit)
    poles = np.sort(np.roots(den).real)  # both real for all three rows
    zero = -num[1] / num[0]
    fast, slow = poles[0], poles[1]
    kv = num[1] / den[1]  # velocity gain of the integrator approximation [m/s per V]
    return {
        "pole_fast": float(fast),
        "pole_slow": float(slow),
        "zero": float(zero),
        "rhp_zero": bool(zero > 0.0),
        "dc_gain_m_V": float(num[1] / den[2]),
        "velocity_gain_m_s_V": float(kv),
        "mech_time_constant_s": float(-1.0 / fast),
        "slow_time_constant_s": float(-1.0 / slow),
        "zero_delay_equiv_s": float(2.0 / zero),  # first-order Pade: e^{-sT} ~ (1 - sT/2)/(1 + sT/2)
        "speed_at_supply_m_s": float(kv * supply_V),
        "time_for_reference_s": float(reference_m / (kv * supply_V)),
        "p_kick_V": float(pid[1] * reference_m),
    }


def _loop(num, den, pid):
    nl = np.polymul(pid, num)  # (kd s^2 + kp s + ki)(b1 s + b0)
    dl = np.polymul([1.0, 0.0], den)  # s (s^2 + a1 s + a0)
    return nl, dl


def _crossover(nl, dl, lo: float, hi: float) -> tuple[float, float]:
    """Gain crossover [rad/s] and phase margin [deg] of ``L = nl/dl`` (first crossing from below)."""
    def logmag(lw):
        s = 1j * 10.0**lw
        return math.log(abs(np.polyval(nl, s) / np.polyval(dl, s)))
    grid = np.linspace(math.log10(lo), math.log10(hi), 4001)
    vals = np.array([logmag(g) for g in grid])
    idx = np.nonzero(np.sign(vals[:-1]) != np.sign(vals[1:]))[0]
    if idx.size == 0:
        return math.nan, math.nan
    k = int(idx[0])
    lw = optimize.brentq(logmag, grid[k], grid[k + 1], xtol=1e-12)
    wc = 10.0**lw
    ph = math.degrees(np.angle(np.polyval(nl, 1j * wc) / np.polyval(dl, 1j * wc)))
    pm = (180.0 + ph + 180.0) % 360.0 - 180.0
    return wc, pm


def closed_loop(tf: IdentifiedTF, time_unit: str = "s") -> dict[str, object]:
    """Unity-feedback loop with the published ideal PID: characteristic polynomial, poles, margins."""
    num, den, pid = scaled(tf, time_unit)
    nl, dl = _loop(num, den, pid)
    char = np.polyadd(dl, nl)
    poles = np.roots(char)
    stable = bool(np.all(poles.real < 0.0))
    mags = np.abs(np.concatenate([np.roots(den), np.roots(num), poles]))
    mags = mags[mags > 0]
    wc, pm = _crossover(nl, dl, mags.min() * 1e-3, mags.max() * 1e3)
    return {
        "char_poly": char,
        "poles": poles,
        "stable": stable,
        "leading_coeff": float(char[0]),  # 1 + kd b1: the ideal D term against the RHP zero
        "kd_b1": float(pid[0] * num[0]),
        "kd_critical": float(-1.0 / tf.num[0]),  # published-unit kd at which 1 + kd b1 = 0 (any time unit)
        "feedthrough": float(nl[0] / char[0]),  # T(inf): the instantaneous jump of the output
        "crossover_rad_s": wc,
        "phase_margin_deg": pm,
        "dominant_pole": float(poles.real.max()),
    }


def step_metrics(tf: IdentifiedTF, time_unit: str = "s", reference_m: float = STEP_REFERENCE_M,
                 n: int = 20001) -> dict[str, object]:
    """Closed-loop response to a ``reference_m`` step: time [s] and output [m] plus metrics."""
    cl = closed_loop(tf, time_unit)
    num, den, pid = scaled(tf, time_unit)
    nl, _ = _loop(num, den, pid)
    char = cl["char_poly"]
    p = cl["poles"]
    t_end = 10.0 / float(np.min(np.abs(p.real)))
    if not cl["stable"]:
        t_end = 5.0 / float(np.max(p.real))
    t = np.linspace(0.0, t_end, n)
    _, y = signal.step(signal.lti(nl, char), T=t)
    y = y * reference_m
    out: dict[str, object] = {"t": t, "y": y, "stable": cl["stable"]}
    if not cl["stable"]:
        out.update(initial_m=math.nan, undershoot_m=math.nan, overshoot_pct=math.nan, settling_s=math.nan,
                   rise_s=math.nan, final_m=math.nan)
        return out
    r = reference_m
    outside = np.nonzero(np.abs(y - r) > 0.02 * r)[0]
    settle = float(t[outside[-1] + 1]) if outside.size and outside[-1] + 1 < n else (0.0 if not outside.size else math.nan)
    i10 = np.argmax(y >= 0.1 * r)
    i90 = np.argmax(y >= 0.9 * r)
    out.update(
        initial_m=float(cl["feedthrough"] * r),
        undershoot_m=float(min(0.0, y.min())),
        overshoot_pct=float(max(0.0, (y.max() - r) / r * 100.0)),
        settling_s=settle,
        rise_s=float(t[i90] - t[i10]),
        final_m=float(y[-1]),
    )
    return out


def identified_state_space(tf: IdentifiedTF, time_unit: str = "s"):
    """Controllable-canonical ``(A, B, C, D)`` of the plant: input voltage [V], output displacement [m]."""
    num, den, _ = scaled(tf, time_unit)
    return signal.tf2ss(num, den)


def simulate_identified(tf: IdentifiedTF, voltage_V, dt: float, time_unit: str = "s") -> np.ndarray:
    """Displacement [m] of the identified model for a sampled voltage (zero-order hold, from rest)."""
    h = check_positive("dt", dt)
    u = np.asarray(voltage_V, float)
    if u.ndim != 1 or not np.all(np.isfinite(u)):
        raise ParameterError("voltage_V", u.shape, "a finite 1-D array")
    A, B, C, D = identified_state_space(tf, time_unit)
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), h, method="zoh")
    _, y, _ = signal.dlsim((Ad, Bd, Cd, Dd, h), u)
    return y[:, 0]


# -- tables -----------------------------------------------------------------------
def table_published() -> Table:
    rows = tuple((t.actuator, t.num[0], t.num[1], t.den[1], t.den[2], t.kp, t.ki, t.kd) for t in TABLE_5_5)
    return Table("lab_tf_published", "Table 5.5 as published: G(s) = (b1 s + b0)/(s^2 + a1 s + a0), ideal PID",
                 ("actuator", "b1", "b0", "a1", "a0", "kp", "ki", "kd"), rows, source=SOURCE, digits=4)


def table_open_loop(time_unit: str = "s") -> Table:
    rows = []
    for t in TABLE_5_5:
        o = open_loop(t, time_unit)
        rows.append((t.actuator, o["pole_fast"], o["pole_slow"], o["zero"], o["rhp_zero"], o["dc_gain_m_V"],
                     o["velocity_gain_m_s_V"], o["mech_time_constant_s"], o["slow_time_constant_s"],
                     o["zero_delay_equiv_s"]))
    return Table(
        f"lab_tf_open_loop_{time_unit}", f"Table 5.5 plants read with time in {time_unit} (derived)",
        ("actuator", "pole_fast_rad_s", "pole_slow_rad_s", "zero_rad_s", "rhp_zero", "dc_gain_m_V",
         "velocity_gain_m_s_V", "mech_tau_s", "slow_tau_s", "zero_as_delay_s"),
        tuple(rows), source=SOURCE,
        notes=("dc_gain = b0/a0 is set by the near-integrator pole a0/a1 (unidentifiable from a short test): "
               "it is not a physical static gain; the plant is a velocity source, velocity_gain = b0/a1.",
               "zero_as_delay = 2/z: the dead time a first-order Pade approximation with that RHP zero stands for."),
    )


def table_time_unit(datasheet: ActuatorParams | None = None, supply_V: float = SUPPLY_V) -> Table:
    """Speed at the supply voltage under both time-unit hypotheses vs the data-sheet no-load speed."""
    ds = datasheet if datasheet is not None else load_actuator_preset("linak-la23")
    v_ds = ds.no_load_speed_m_s
    rows = []
    for t in TABLE_5_5:
        for unit in TIME_UNITS:
            o = open_loop(t, unit, supply_V)
            rows.append((t.actuator, unit, o["velocity_gain_m_s_V"], o["speed_at_supply_m_s"] * 1e3, v_ds * 1e3,
                         o["speed_at_supply_m_s"] / v_ds, o["mech_time_constant_s"], o["zero_delay_equiv_s"],
                         o["time_for_reference_s"]))
    return Table(
        "lab_tf_time_unit", f"Time unit of Table 5.5: s or ms? (speed at {supply_V:g} V vs data sheet)",
        ("actuator", "time_unit", "velocity_gain_m_s_V", "speed_at_supply_mm_s", "datasheet_no_load_mm_s",
         "speed_ratio", "mech_tau_s", "zero_as_delay_s", "time_for_30mm_s"),
        tuple(rows), source=SOURCE + f"; data sheet speed from preset {ds.name} (an assumption, docs/actuators.md)",
        notes=("The input scale is unknown (the DAQ voltage may be a 0-5 V or 0-10 V command, not the 24 V "
               "across the motor); speed_ratio is per 24 V.",),
    )


def table_closed_loop(time_unit: str = "s", reference_m: float = STEP_REFERENCE_M) -> Table:
    rows = []
    for t in TABLE_5_5:
        c = closed_loop(t, time_unit)
        m = step_metrics(t, time_unit, reference_m)
        p = np.sort_complex(c["poles"])
        rows.append((t.actuator, c["stable"], c["leading_coeff"], c["kd_critical"],
                     " ".join(f"{z.real:.4g}" + (f"{z.imag:+.3g}j" if abs(z.imag) > 0 else "") for z in p),
                     c["crossover_rad_s"], c["phase_margin_deg"], m["initial_m"], m["undershoot_m"],
                     m["overshoot_pct"], m["settling_s"], t.kp * reference_m))
    return Table(
        f"lab_tf_closed_loop_{time_unit}",
        f"Closed loop with the published PID, time in {time_unit}; {reference_m * 1e3:g} mm step (derived)",
        ("actuator", "stable", "s3_coeff_1_plus_kd_b1", "kd_critical_published_units", "poles_rad_s",
         "crossover_rad_s", "phase_margin_deg", "initial_jump_m", "undershoot_m", "overshoot_pct", "settling_2pct_s",
         "p_kick_V"),
        tuple(rows), source=SOURCE,
        notes=("Ideal PID kp + ki/s + kd s in unity feedback; char. poly (1 + kd b1) s^3 + (a1 + kd b0 + kp b1) s^2 "
               "+ (a0 + kp b0 + ki b1) s + ki b0.",
               "p_kick = kp x 30 mm: the proportional part of the first control voltage (the derivative adds an "
               "impulse); compare with the 24 V supply."),
    )


def lab_tf_tables() -> list[Table]:
    """Every table of the study: published, open loop (s, ms), time-unit test, closed loop (s, ms)."""
    return [table_published(), table_open_loop("s"), table_open_loop("ms"), table_time_unit(),
            table_closed_loop("s"), table_closed_loop("ms")]
