"""A voltage-driven LA23-class actuator behind an H-bridge (issue 9): the plant of a microcontroller
that drives the actuators' motors directly and counts their Hall pulses.

The motor model is :mod:`helideck.dynamics.actuators`'s ``ELECTRIC`` kernel, driven by voltage instead
of a current command. An averaged H-bridge (PWM at ``pwm_hz`` is far above every time constant here)
applies ``V`` in ``[-V_s, V_s]`` to the DC motor; referred to the rod (``K_e`` [V s/m = N/A], ``R``
[ohm] from :class:`~helideck.dynamics.actuators.ActuatorParams`)::

    i = (V - K_e w) / R,        x = K_e i           (motor force, rod side)

is fed as the force command of :func:`~helideck.dynamics.actuators.actuator_step`. The kernel clips it
to the drive's current limit, lags it with ``tau_s`` (read here as the winding's ``L/R``: the lag of
``x`` towards ``K_e (V - K_e w)/R`` is exactly ``L di/dt = V - K_e w - R i``), and moves the nut
through gear, screw (self-locking for the LA23), friction and the nut-to-pin link, with the built-in
electrical end-stop. ``w`` is the nut speed of the previous sub-step (the back-EMF is explicit; the
sub-step is kept at a hundredth of the electrical and mechanical time constants, so the error is
< 1 %). ``V = 0`` is the H-bridge braking (both low-side switches on): the back-EMF short-circuits.

The rod carries ``load_mass_kg`` with gravity ``gravity_m_s2`` along the leg (it loads the actuator
in compression) and a viscous damper ``rod_damping_N_s_m``; it is integrated semi-implicitly (velocity
first) at the same sub-step, well inside the link spring's stability limit.

Hall feedback: the LA23's dual Hall sensor (8-pole magnet on the spindle) gives 16 state shifts per
spindle turn; with the 3 mm spindle of the 2500 N version that is 0.1875 mm a count, 5333 counts/m
(LINAK LA23 / control-box manuals, "Dual Hall ... 16 shifts per spindle turn: 3 mm pitch = 0.1875 mm
per pulse; 533 pulses on 100 mm"). The counts read the nut (the sensor sits on the spindle), counted
from the fully retracted end.

Numbers from the ``linak-la23`` preset (``docs/actuators.md``): ``K_e`` = 4720 V s/m, ``R`` = 4.70 ohm,
electrical time constant 5 ms, mechanical ``m_eff R / K_e^2`` = 7.4 ms.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numba import njit

from helideck.dynamics.actuators import (
    ELECTRIC, S_CURRENT, S_FLAGS, S_W, S_X, S_Y, ActuatorParams, actuator_step, new_state,
)
from helideck.errors import ParameterError, check_finite, check_positive

__all__ = ["HBridgeAxis", "HBridgeSim", "LA23_HALL_COUNTS_PER_M", "hbridge_run"]

#: LA23 dual Hall: 16 state shifts per spindle turn, 3 mm spindle (2500 N version) -> 0.1875 mm a count.
LA23_HALL_COUNTS_PER_M = 16.0 / 0.003

# packed axis parameters (float64 array, see HBridgeAxis.pack_axis)
_A_KE, _A_R, _A_ETA, _A_M, _A_G, _A_C, _A_H, _A_VS = range(8)
_N_A = 8


@njit(cache=True, nogil=True, error_model="numpy")
def hbridge_run(p, s, a, rod, volts, dt, n_sub, out):
    """Advance one axis through a voltage sequence; fills ``out`` (N, 2) with length [m], speed [m/s].

    Parameters
    ----------
    p, s : float64 arrays
        Actuator parameters (:meth:`ActuatorParams.pack`) and kernel state (updated in place).
    a : float64 array
        Axis parameters of :meth:`HBridgeAxis.pack_axis`.
    rod : float64 array (2,)
        Rod length [m] and speed [m/s], updated in place.
    volts : float64 array (N,)
        Bridge voltage held over each interval ``dt`` [V].
    dt : float
        Sample interval [s].
    n_sub : int
        Sub-steps per interval (>= 1).
    out : float64 array (N, 2)
        Rod state at the end of each interval.
    """
    h = dt / n_sub
    ke = a[_A_KE]
    r = a[_A_R]
    eta = a[_A_ETA]
    m = a[_A_M]
    w_load = a[_A_M] * a[_A_G]
    c = a[_A_C]
    for k in range(volts.shape[0]):
        vk = volts[k]
        for _ in range(n_sub):
            w = s[S_W]
            x_cmd = ke * (vk - ke * w) / r  # DC motor at voltage V: i = (V - K_e w)/R, force K_e i
            f = actuator_step(ELECTRIC, p, s, eta * x_cmd, rod[0], rod[1], h)
            rod[1] += h * (f - w_load - c * rod[1]) / m
            rod[0] += h * rod[1]
        out[k, 0] = rod[0]
        out[k, 1] = rod[1]


@dataclass(frozen=True)
class HBridgeAxis:
    """One actuator behind an averaged H-bridge, with a load on the rod.

    Parameters
    ----------
    actuator : ActuatorParams
        An ``electric`` actuator with a stroke, e.g. ``load_actuator_preset("linak-la23")``.
    load_mass_kg : float
        Moving mass on the rod [kg], > 0.
    gravity_m_s2 : float
        Gravity along the leg [m/s^2] (loads the rod in compression; 0 for a horizontal leg).
    hall_counts_per_m : float
        Hall feedback resolution [counts/m] (LA23, 3 mm spindle: 16/3 mm = 5333).
    rod_damping_N_s_m : float
        Viscous damper on the rod [N s/m], >= 0.
    pwm_hz : float
        The bridge's PWM frequency [Hz]: documentation only, the model is averaged.
    """

    actuator: ActuatorParams
    load_mass_kg: float = 5.0
    gravity_m_s2: float = 9.80665
    hall_counts_per_m: float = LA23_HALL_COUNTS_PER_M
    rod_damping_N_s_m: float = 0.0
    pwm_hz: float = 20e3

    def __post_init__(self) -> None:
        a = self.actuator
        if not isinstance(a, ActuatorParams) or a.kind != ELECTRIC:
            raise ParameterError("actuator", getattr(a, "name", type(a).__name__), "an electric ActuatorParams")
        if a.stroke_m is None:
            raise ParameterError("actuator.stroke_m", None, "given (the H-bridge axis counts Hall pulses over a stroke)")
        check_positive("load_mass_kg", self.load_mass_kg)
        check_finite("gravity_m_s2", self.gravity_m_s2)
        check_positive("hall_counts_per_m", self.hall_counts_per_m)
        check_positive("rod_damping_N_s_m", self.rod_damping_N_s_m, strict=False)
        check_positive("pwm_hz", self.pwm_hz)

    # -- derived ------------------------------------------------------------------------------
    @property
    def supply_voltage_V(self) -> float:
        return self.actuator.supply_voltage_V

    @property
    def electrical_time_constant_s(self) -> float:
        """``L/R``, the actuator's ``tau_s`` [s]."""
        return self.actuator.tau_s

    @property
    def effective_mass_kg(self) -> float:
        """Mass referred to the motor side while motoring, ``m_r + m_load/eta`` [kg]."""
        return self.actuator.reflected_mass_kg + self.load_mass_kg / self.actuator.screw_efficiency

    @property
    def damping_N_s_m(self) -> float:
        """Speed-proportional force on the motor side: back-EMF ``K_e^2/R`` + friction + rod damper [N s/m]."""
        a = self.actuator
        return (a.back_emf_constant_V_s_m ** 2 / a.winding_resistance_ohm + a.viscous_friction_N_s_m
                + self.rod_damping_N_s_m / a.screw_efficiency)

    @property
    def mechanical_time_constant_s(self) -> float:
        """``m_eff / (K_e^2/R + b + c/eta)`` [s] (rigid link)."""
        return self.effective_mass_kg / self.damping_N_s_m

    def steady_speed_m_s(self, volts: float) -> float:
        """Steady extending (V > 0) or retracting (V < 0) speed at ``volts`` with the rod's own load [m/s].

        Motoring: ``K_e (V - K_e v)/R = W/eta + F_c + (b + c/eta) v`` for ``V > 0`` (``W`` the weight);
        lowering the weight through the self-locking screw needs ``eta_b W`` (< 0: motor force).
        Current-limit saturation is ignored; 0 below the friction threshold.
        """
        a = self.actuator
        ke, r = a.back_emf_constant_V_s_m, a.winding_resistance_ohm
        wgt = self.load_mass_kg * self.gravity_m_s2
        drive = ke * volts / r
        d = 1.0 if volts > 0 else -1.0
        g = wgt / a.screw_efficiency if wgt * d > 0 else a.backdrive_efficiency * wgt
        net = drive - g - d * a.coulomb_friction_N  # net force at rest in the direction d
        if net * d <= 0:
            return 0.0
        return net / self.damping_N_s_m

    @property
    def substep_s(self) -> float:
        """Largest sub-step the model takes [s]: 1 % of the electrical/mechanical time constants, and a
        tenth of the explicit limit of the rod on the link spring."""
        h = 0.01 * self.mechanical_time_constant_s
        if self.actuator.tau_s > 0:
            h = min(h, 0.01 * self.actuator.tau_s)
        return min(h, 0.1 * self.actuator.stable_time_step_s(self.load_mass_kg))

    def pack_axis(self) -> np.ndarray:
        """The float64 axis array of :func:`hbridge_run`."""
        a = self.actuator
        out = np.zeros(_N_A)
        out[_A_KE] = a.back_emf_constant_V_s_m
        out[_A_R] = a.winding_resistance_ohm
        out[_A_ETA] = a.screw_efficiency
        out[_A_M] = self.load_mass_kg
        out[_A_G] = self.gravity_m_s2
        out[_A_C] = self.rod_damping_N_s_m
        out[_A_H] = self.substep_s
        out[_A_VS] = a.supply_voltage_V
        return out

    def initial_state(self, x0=None) -> tuple[np.ndarray, np.ndarray]:
        """Kernel state and rod state for ``x0 = (length, speed)`` (default: mid-stroke at rest).

        The nut starts where the link spring carries the weight statically (no drop at t = 0).
        """
        a = self.actuator
        if x0 is None:
            x0 = (a.length_min_m + 0.5 * a.stroke_m, 0.0)
        ln, v = (float(x) for x in np.asarray(x0, float).reshape(2))
        check_finite("x0 length", ln)
        check_finite("x0 speed", v)
        s = new_state()
        y = ln + self.load_mass_kg * self.gravity_m_s2 / a.link_stiffness_N_m
        s[S_Y] = min(max(y, a.length_min_m), a.length_max_m)
        s[S_W] = 0.0
        return s, np.array([ln, v])

    def n_sub_for(self, dt: float) -> int:
        return max(1, math.ceil(dt / self.substep_s - 1e-9))

    def _check_volts(self, volts: np.ndarray) -> np.ndarray:
        v = np.ascontiguousarray(volts, np.float64)
        if v.ndim != 1:
            raise ParameterError("volts", v.shape, "a 1-D array")
        bad = ~np.isfinite(v) | (np.abs(v) > self.supply_voltage_V * (1 + 1e-9))
        if bad.any():
            raise ParameterError("volts", float(v[bad][0]), f"finite, within +-{self.supply_voltage_V:g} V (the supply)")
        return v

    def simulate(self, volts, dt: float, x0=None) -> np.ndarray:
        """Response to a voltage sequence held ``dt`` each.

        Parameters
        ----------
        volts : array (N,)
            Bridge voltage [V], within the supply.
        dt : float
            Sample interval [s].
        x0 : (length [m], speed [m/s]), optional
            Initial rod state; default mid-stroke at rest.

        Returns
        -------
        ndarray (N, 2)
            Rod length [m] and speed [m/s] at the end of each interval.
        """
        v = self._check_volts(volts)
        h = check_positive("dt", dt)
        s, rod = self.initial_state(x0)
        out = np.empty((v.shape[0], 2))
        hbridge_run(self.actuator.pack(), s, self.pack_axis(), rod, v, h, self.n_sub_for(h), out)
        return out


class HBridgeSim:
    """Several :class:`HBridgeAxis` stepped together, with their state carried between calls
    (the plant of a simulated microcontroller).

    Parameters
    ----------
    axes : sequence of HBridgeAxis
    x0 : array (n_axes, 2) or (2,), optional
        Initial rod length [m] and speed [m/s] per axis; default mid-stroke at rest.
    """

    def __init__(self, axes: Sequence[HBridgeAxis], x0=None) -> None:
        self.axes = tuple(axes)
        if not self.axes or not all(isinstance(a, HBridgeAxis) for a in self.axes):
            raise ParameterError("axes", axes, "a non-empty sequence of HBridgeAxis")
        n = len(self.axes)
        if x0 is None:
            x0s = [None] * n
        else:
            arr = np.broadcast_to(np.asarray(x0, float), (n, 2)) if np.ndim(x0) == 1 else np.asarray(x0, float)
            if arr.shape != (n, 2):
                raise ParameterError("x0", arr.shape, f"(2,) or ({n}, 2)")
            x0s = list(arr)
        self._p = [a.actuator.pack() for a in self.axes]
        self._a = [a.pack_axis() for a in self.axes]
        self._s, self._rod = [], []
        for ax, x in zip(self.axes, x0s):
            s, rod = ax.initial_state(x)
            self._s.append(s)
            self._rod.append(rod)
        self._buf = np.empty((1, 2))
        self._v = np.empty(1)
        self.time_s = 0.0

    @property
    def n_axes(self) -> int:
        return len(self.axes)

    def step(self, volts, dt: float, n_sub: int = 1) -> None:
        """Hold ``volts`` (n_axes,) [V] for ``dt`` [s]; ``n_sub`` is a minimum number of sub-steps
        (each axis takes at least as many as its :attr:`HBridgeAxis.substep_s` needs)."""
        v = np.asarray(volts, np.float64).reshape(-1)
        if v.shape[0] != self.n_axes:
            raise ParameterError("volts", v.shape, f"({self.n_axes},)")
        h = check_positive("dt", dt)
        if int(n_sub) != n_sub or n_sub < 1:
            raise ParameterError("n_sub", n_sub, "an integer >= 1")
        for i, ax in enumerate(self.axes):
            self._v[0] = ax._check_volts(v[i:i + 1])[0]
            hbridge_run(self._p[i], self._s[i], self._a[i], self._rod[i], self._v, h,
                        max(int(n_sub), ax.n_sub_for(h)), self._buf)
        self.time_s += h

    @property
    def positions(self) -> np.ndarray:
        """Rod lengths [m]."""
        return np.array([r[0] for r in self._rod])

    @property
    def speeds(self) -> np.ndarray:
        """Rod speeds [m/s]."""
        return np.array([r[1] for r in self._rod])

    @property
    def nut_speeds(self) -> np.ndarray:
        """Nut (drive-train) speeds [m/s]: the motor side, before the nut-to-pin link."""
        return np.array([s[S_W] for s in self._s])

    @property
    def strokes(self) -> np.ndarray:
        """Nut positions from the fully retracted end [m] (what the Hall sensor reads)."""
        return np.array([s[S_Y] - a.actuator.length_min_m for s, a in zip(self._s, self.axes)])

    @property
    def hall_counts(self) -> np.ndarray:
        """Hall counts from the fully retracted end (int64, quantised: floor of stroke x counts/m)."""
        return np.array([math.floor((s[S_Y] - a.actuator.length_min_m) * a.hall_counts_per_m)
                         for s, a in zip(self._s, self.axes)], np.int64)

    @property
    def currents_A(self) -> np.ndarray:
        """Motor currents [A]."""
        return np.array([s[S_CURRENT] for s in self._s])

    @property
    def motor_forces_N(self) -> np.ndarray:
        """Rod-referred motor forces ``K_e i`` [N]."""
        return np.array([s[S_X] for s in self._s])

    @property
    def flags(self) -> np.ndarray:
        """Actuator-kernel flags of the last sub-step per axis (1 current-limited, 4 end stop, 16 holding)."""
        return np.array([int(s[S_FLAGS]) for s in self._s], np.int64)
