"""Per-actuator tracking controllers (thesis §4.10, SOMIM/IASTEM 2018 GPI papers, ADRC).

Every controller acts on the three legs at once and follows one contract:

``command, status = ctrl.step(measurement, reference, dt)``

* ``measurement``: ``(lengths_m (3,), velocities_m_s (3,))``;
* ``reference``: ``(position (3,), velocity (3,), acceleration (3,))`` of the legs;
* ``command``: actuator forces (3,) [N], ``+`` pushes (extends);
* ``status``: :class:`CtrlStatus` flags (saturated, integrators frozen).

The Python objects are thin: the work is done by :func:`ctrl_step`, a numba kernel
on packed parameter and state arrays that the closed-loop engine calls at 1 kHz.

Laws (``e = l - l_d``, per leg, ``m`` the mass carried by the leg):

* ``PID`` (4.60): ``F = m (l_d'' - k_d e' - k_p e - k_i int e) + b l'``. The thesis prints ``b_i z_i``;
  cancelling the damping needs ``b l'``. Closed loop (4.63): ``s^3 + k_d s^2 + k_p s + k_i``.
* ``GPI`` of order 4 (ramp disturbance) and 6 (cubic): ``F = m u`` with
  ``u = l_d'' - k_{n-1} (v - l_d') - k_{n-2} e - k_{n-3} int e - ... - k_0 int^{n-2} e``,
  ``v`` the measured leg speed or the integral reconstructor ``int u dt``. Closed loop
  ``s^n + k_{n-1} s^{n-1} + ... + k_0``. With the measured speed the order-4 law rejects a ramp
  disturbance and the order-6 law a cubic one; with the integral reconstructor (as the papers
  write it) each rejects one degree less (docs/control.md).
* ``AdaptivePID``: the PID with ``m`` taken from the online identifier; the static weight
  feedforward ``force_ff_N`` scales with it (``ff m_hat / m``).
* ``ADRC`` (linear, Gao 2003): extended state observer of ``l'' = u/m + f`` with bandwidth
  ``w_o`` and a PD with bandwidth ``w_c`` on the estimated state, ``F = m (u0 - f_hat)``. The
  static feedforward ``force_ff_N`` only initialises ``f_hat`` (the ESO then tracks it).

Anti-windup: integrators are frozen while the command is clamped to ``force_max_N`` and the
error would push it further (clamping, Astrom & Hagglund); the ESO is fed the applied force.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import IntFlag
from typing import Sequence

import numpy as np
from numba import njit

#: Only "approximate functions": lets LLVM fuse sin/cos into one sincos call (on this libm the values
#: were bit-identical to plain sin/cos over 1e6 samples; every accuracy test runs with it). No nnan/ninf:
#: the NaN checks must stay.
_FM = {"afn"}

from helideck.errors import ParameterError, check_finite, check_positive

__all__ = [
    "CtrlStatus", "PID_KIND", "GPI4_KIND", "GPI6_KIND", "ADRC_KIND", "NP_CTRL", "NS_CTRL",
    "ctrl_step", "pid_gains", "gpi_gains", "check_hurwitz",
    "Controller", "PID", "AdaptivePID", "GPI", "ADRC",
]

PID_KIND = 0
GPI4_KIND = 1
GPI6_KIND = 2
ADRC_KIND = 3

# parameter layout: 0 F_max | 1:4 m_i | 4:7 b_i | 7 adaptive flag | 8 velocity source (0 meas, 1 reconstructed)
#                   9:15 gains k0..k5 (PID: kp, ki, kd at 9, 10, 11; ADRC: w_c, w_o at 9, 10) | 15:18 force ff_i
NP_CTRL = 18
NS_CTRL = 18  # per leg 6 states: integrators / reconstructor / ESO


class CtrlStatus(IntFlag):
    OK = 0
    SATURATED = 1
    WINDUP_FROZEN = 2


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def ctrl_step(kind, p, s, l, ld, rp, rv, ra, m_hat, dt, F):
    """One control step for the three legs; fills ``F`` and returns the status bitmask."""
    fmax = p[0]
    status = 0
    for i in range(3):
        m = p[1 + i]
        if p[7] > 0.5 and m_hat[i] > 0.0:
            m = m_hat[i]
        e = l[i] - rp[i]
        o = 6 * i  # this leg's state: s[o:o + 6]
        if kind == ADRC_KIND:
            wc = p[9]
            wo = p[10]
            z1 = s[o + 0]
            z2 = s[o + 1]
            z3 = s[o + 2]
            u0 = wc * wc * (rp[i] - z1) + 2.0 * wc * (rv[i] - z2) + ra[i]
            # the ESO estimates every disturbance, gravity included: the static feedforward only
            # initialises it (reset), adding it here would compensate the weight twice
            f = m * (u0 - z3)
        else:
            vel = ld[i] if p[8] < 0.5 else s[o + 5]
            ed = vel - rv[i]
            if kind == PID_KIND:
                u = ra[i] - p[11] * ed - p[9] * e - p[10] * s[o + 0]
                # the static feedforward scales with the mass in use (the identified one when adaptive)
                f = m * u + p[4 + i] * ld[i] + p[15 + i] * (m / p[1 + i])
            elif kind == GPI4_KIND:
                u = ra[i] - p[12] * ed - p[11] * e - p[10] * s[o + 0] - p[9] * s[o + 1]
                f = m * u + p[15 + i]
            else:
                u = (ra[i] - p[14] * ed - p[13] * e - p[12] * s[o + 0] - p[11] * s[o + 1] - p[10] * s[o + 2]
                     - p[9] * s[o + 3])
                f = m * u + p[15 + i]
        sat = False
        if f > fmax:
            f = fmax
            sat = True
        elif f < -fmax:
            f = -fmax
            sat = True
        F[i] = f
        if sat:
            status |= 1
        # state updates (forward Euler); anti-windup by clamping
        if kind == ADRC_KIND:
            wo = p[10]
            eo = l[i] - s[o + 0]
            z1 = s[o + 0] + dt * (s[o + 1] + 3.0 * wo * eo)
            z2 = s[o + 1] + dt * (s[o + 2] + f / m + 3.0 * wo * wo * eo)
            z3 = s[o + 2] + dt * (wo * wo * wo * eo)
            s[o + 0] = z1
            s[o + 1] = z2
            s[o + 2] = z3
        else:
            # freeze if saturated and the error drives deeper into saturation (integral term ~ -e)
            freeze = sat and ((f > 0.0 and e < 0.0) or (f < 0.0 and e > 0.0))
            if freeze:
                status |= 2
            else:
                # chain of iterated integrals, highest first so each uses the previous value
                s[o + 3] += dt * s[o + 2]
                s[o + 2] += dt * s[o + 1]
                s[o + 1] += dt * s[o + 0]
                s[o + 0] += dt * e
            # integral reconstructor of the leg speed from the applied acceleration command
            s[o + 5] += dt * (f - p[15 + i]) / m
    return status


def _poly_from_pairs(zeta: float, omega: float, n_pairs: int, extra_real: float | None = None) -> np.ndarray:
    p = np.array([1.0])
    for _ in range(n_pairs):
        p = np.polymul(p, [1.0, 2.0 * zeta * omega, omega * omega])
    if extra_real is not None:
        p = np.polymul(p, [1.0, extra_real])
    return p


def check_hurwitz(poly: Sequence[float], name: str) -> np.ndarray:
    """Roots of a monic polynomial; raise if any has a non-negative real part."""
    c = np.asarray(poly, float)
    if not np.all(np.isfinite(c)):
        raise ParameterError(name, c.tolist(), "finite coefficients")
    r = np.roots(c)
    bad = r[r.real >= 0.0]
    if bad.size:
        raise ParameterError(
            name, [float(v) for v in c[1:]],
            "gains of a Hurwitz closed-loop polynomial",
            detail=f"roots with Re >= 0: {', '.join(f'{z:.4g}' for z in bad)}; every coefficient must be > 0 and "
                   f"the Routh array positive",
        )
    return r


def pid_gains(zeta: float = 0.7, omega_n: float = 10.0, p: float = 8.0) -> tuple[float, float, float]:
    """``(k_p, k_i, k_d)`` matching ``(s^2 + 2 zeta w s + w^2)(s + p)`` (4.64).

    ``s^3 + (2 zeta w + p) s^2 + (w^2 + 2 zeta w p) s + w^2 p``: with the thesis's values
    ``k_d = 22, k_p = 212, k_i = 800``.
    """
    for n, v in (("zeta", zeta), ("omega_n", omega_n), ("p", p)):
        check_positive(n, v)
    c = _poly_from_pairs(zeta, omega_n, 1, p)
    return float(c[2]), float(c[3]), float(c[1])


def gpi_gains(order: int = 4, zeta: float = 1.5, omega: float = 8.0) -> np.ndarray:
    """Gains ``k_0 .. k_{n-1}`` of the order-``n`` GPI from ``(s^2 + 2 zeta w s + w^2)^{n/2}``."""
    if order not in (4, 6):
        raise ParameterError("order", order, "4 (ramp disturbance) or 6 (cubic disturbance)")
    check_positive("zeta", zeta)
    check_positive("omega", omega)
    c = _poly_from_pairs(zeta, omega, order // 2)
    return c[1:][::-1].copy()  # k_0 ... k_{n-1}


def _vec3(name: str, v) -> tuple[float, float, float]:
    a = np.broadcast_to(np.asarray(v, float), (3,))
    return tuple(check_finite(f"{name}[{i}]", x) for i, x in enumerate(a))  # type: ignore[return-value]


@dataclass
class Controller:
    """Base of the per-leg controllers (see the module docstring for the contract)."""

    mass_kg: tuple[float, float, float]
    damping_N_s_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    force_max_N: float = math.inf
    force_ff_N: tuple[float, float, float] = (0.0, 0.0, 0.0)
    kind: int = field(init=False, default=-1)

    def __post_init__(self) -> None:
        self.mass_kg = _vec3("mass_kg", self.mass_kg)
        for i, m in enumerate(self.mass_kg):
            check_positive(f"mass_kg[{i}]", m)
        self.damping_N_s_m = _vec3("damping_N_s_m", self.damping_N_s_m)
        for i, b in enumerate(self.damping_N_s_m):
            check_positive(f"damping_N_s_m[{i}]", b, strict=False)
        fm = float(self.force_max_N)
        if math.isnan(fm) or fm <= 0:
            raise ParameterError("force_max_N", fm, "> 0 N (or inf)")
        self.force_ff_N = _vec3("force_ff_N", self.force_ff_N)
        self._p = self._pack()
        self._s = np.zeros(NS_CTRL)

    # -- to be specialised
    def _gains(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    def closed_loop_poles(self) -> np.ndarray:  # pragma: no cover - abstract
        raise NotImplementedError

    adaptive: bool = field(init=False, default=False)
    velocity_source: int = field(init=False, default=0)

    def _pack(self) -> np.ndarray:
        p = np.zeros(NP_CTRL)
        p[0] = self.force_max_N
        p[1:4] = self.mass_kg
        p[4:7] = self.damping_N_s_m
        p[7] = 1.0 if self.adaptive else 0.0
        p[8] = float(self.velocity_source)
        g = self._gains()
        p[9:9 + g.size] = g
        p[15:18] = self.force_ff_N
        return p

    def pack(self) -> np.ndarray:
        return self._p.copy()

    @property
    def state(self) -> np.ndarray:
        return self._s

    def reset(self, lengths: np.ndarray | None = None, velocities: np.ndarray | None = None) -> None:
        """Zero the integrators; an ADRC observer starts at the given lengths and speeds."""
        self._s[:] = 0.0
        if self.kind == ADRC_KIND:
            for i in range(3):  # the known static load as the initial disturbance estimate
                self._s[6 * i + 2] = -self.force_ff_N[i] / self.mass_kg[i]
        if lengths is not None:
            for i in range(3):
                self._s[6 * i] = lengths[i] if self.kind == ADRC_KIND else 0.0
                if velocities is not None:
                    if self.kind == ADRC_KIND:
                        self._s[6 * i + 1] = velocities[i]
                    else:
                        self._s[6 * i + 5] = velocities[i]

    def check_step(self, dt: float) -> float:
        """Reject a step too large for the closed-loop bandwidth: ``max |pole| dt <= 0.3``."""
        dt = check_positive("dt", dt)
        wmax = float(np.max(np.abs(self.closed_loop_poles())))
        if wmax * dt > 0.3:
            raise ParameterError("dt", dt, f"<= {0.3 / wmax:.4g} s (0.3 / fastest closed-loop pole {wmax:.4g} rad/s)")
        return dt

    def step(self, measurement, reference, dt: float, mass_hat=None):
        """One step: ``(forces_N (3,), CtrlStatus)``. See the module docstring."""
        dt = self.check_step(dt)
        l, ld = (np.ascontiguousarray(np.asarray(x, float).reshape(3)) for x in measurement)
        rp, rv, ra = (np.ascontiguousarray(np.asarray(x, float).reshape(3)) for x in reference)
        for name, arr in (("lengths", l), ("velocities", ld), ("reference position", rp),
                          ("reference velocity", rv), ("reference acceleration", ra)):
            if not np.all(np.isfinite(arr)):
                raise ParameterError(name, arr.tolist(), "finite numbers")
        mh = np.zeros(3) if mass_hat is None else np.asarray(mass_hat, float).reshape(3)
        F = np.empty(3)
        st = ctrl_step(self.kind, self._p, self._s, l, ld, rp, rv, ra, mh, dt, F)
        return F, CtrlStatus(st)


@dataclass
class PID(Controller):
    """The thesis's PID-type tracking controller (4.60)."""

    kp: float = 212.0
    ki: float = 800.0
    kd: float = 22.0

    def __post_init__(self) -> None:
        self.kind = PID_KIND
        for n in ("kp", "ki", "kd"):
            setattr(self, n, check_finite(n, getattr(self, n)))
        check_hurwitz([1.0, self.kd, self.kp, self.ki], "PID gains (kp, ki, kd) -> (kd, kp, ki)")
        super().__post_init__()

    @classmethod
    def from_poles(cls, mass_kg, zeta: float = 0.7, omega_n: float = 10.0, p: float = 8.0, **kw) -> "PID":
        kp, ki, kd = pid_gains(zeta, omega_n, p)
        return cls(mass_kg=mass_kg, kp=kp, ki=ki, kd=kd, **kw)

    def _gains(self) -> np.ndarray:
        return np.array([self.kp, self.ki, self.kd])

    def closed_loop_poles(self) -> np.ndarray:
        return np.roots([1.0, self.kd, self.kp, self.ki])


@dataclass
class AdaptivePID(PID):
    """PID (4.60) whose mass comes from the online identifier (thesis §4.9-4.10)."""

    def __post_init__(self) -> None:
        self.adaptive = True
        super().__post_init__()


@dataclass
class GPI(Controller):
    """Robust GPI controller (SOMIM 2018 order 4, IASTEM 2018 order 6)."""

    order: int = 4
    zeta: float = 1.5
    omega: float = 8.0
    gains: tuple[float, ...] | None = None
    reconstruct_velocity: bool = False

    def __post_init__(self) -> None:
        if self.order not in (4, 6):
            raise ParameterError("order", self.order, "4 (ramp) or 6 (cubic)")
        self.kind = GPI4_KIND if self.order == 4 else GPI6_KIND
        if self.gains is None:
            self.gains = tuple(float(v) for v in gpi_gains(self.order, self.zeta, self.omega))
        if len(self.gains) != self.order:
            raise ParameterError("gains", self.gains, f"{self.order} gains k_0..k_{self.order - 1}")
        check_hurwitz([1.0, *self.gains[::-1]], f"GPI gains k_0..k_{self.order - 1}")
        self.velocity_source = 1 if self.reconstruct_velocity else 0
        super().__post_init__()

    def _gains(self) -> np.ndarray:
        return np.array(self.gains, float)

    def closed_loop_poles(self) -> np.ndarray:
        return np.roots([1.0, *self.gains[::-1]])


@dataclass
class ADRC(Controller):
    """Linear active-disturbance-rejection control with an extended state observer."""

    omega_c: float = 10.0
    omega_o: float = 40.0

    def __post_init__(self) -> None:
        self.kind = ADRC_KIND
        check_positive("omega_c", self.omega_c)
        check_positive("omega_o", self.omega_o)
        if self.omega_o < self.omega_c:
            raise ParameterError("omega_o", self.omega_o, f">= omega_c = {self.omega_c:g} rad/s (observer faster than"
                                 " the loop)")
        super().__post_init__()

    def _gains(self) -> np.ndarray:
        return np.array([self.omega_c, self.omega_o])

    def closed_loop_poles(self) -> np.ndarray:
        return np.concatenate([np.full(2, -self.omega_c), np.full(3, -self.omega_o)]).astype(complex)
