"""The ship at forward speed: its equations of motion at the encounter frequency (issue 16).

A ship at speed ``U`` meets a wave of frequency ``w`` travelling in direction ``beta`` (0 following seas,
pi head seas) at the encounter frequency ``w_e = w - w^2 U cos(beta) / g`` (deep water). The wave
excites the hull at ``w_e`` too, but the *force* it exerts is that of a wave of length ``2 pi g / w^2``;
the hull's inertia, damping and restoring respond at ``w_e``. So the response per unit wave amplitude is

    X(w, beta; U) = Z(w_e; U)^-1 F(w, beta)

    Z(w_e; U) = -w_e^2 (M + A(|w_e|)) + i w_e (B(|w_e|) + B_visc) + C + Z_STF(w_e; U) + Z_ck(w_e)

(``exp(+i w_e t)``, the project's convention; :mod:`helideck.sea.rao`). The dynamic amplification
sits where ``w_e`` equals a natural frequency: with ``Z`` evaluated at ``w`` instead (the zero-speed
RAO used at speed), the roll resonance of a ship in bow-quartering seas lands at the wrong wave
frequency (issue 16: the deck roll peaked at 5.4 s, while the ship's roll period is 7.36 s).

What is kept, and where it comes from:

* ``M``, ``C``, ``A``, ``B``, ``F``: the zero-speed BEM (capytaine) results of the RAO set's
  coefficients (``RAOSet.coefficients``), ``A`` and ``B`` interpolated at ``|w_e|``, ``F`` at the
  wave frequency and heading (linear in ``w``, periodic-linear in ``beta``, as the RAOs themselves).
  Outside the BEM band: ``A`` is held at its end values; ``B`` is held above the band and tapers
  linearly to 0 at ``w_e = 0`` below it (radiation damping vanishes in the long-wave limit).
* The forward-speed terms of strip theory in the vertical plane (Salvesen, Tuck and Faltinsen 1970,
  "Ship motions and sea loads", Trans. SNAME 78, their Table 1 without the transom terms), applied to the
  3-D zero-speed coefficients at ``w_e`` (the superscript 0); the lateral ones below them are computed by
  :func:`stf_impedance` (``lateral=True``) but **not used**:

      A35 = A35^0 - U/w_e^2 B33^0    B35 = B35^0 + U A33^0
      A53 = A53^0 + U/w_e^2 B33^0    B53 = B53^0 - U A33^0
      A55 = A55^0 + U^2/w_e^2 A33^0  B55 = B55^0 + U^2/w_e^2 B33^0
      A26 = A26^0 + U/w_e^2 B22^0    B26 = B26^0 - U A22^0
      A62 = A62^0 - U/w_e^2 B22^0    B62 = B62^0 + U A22^0
      A66 = A66^0 + U^2/w_e^2 A22^0  B66 = B66^0 + U^2/w_e^2 B22^0
      A46 = A46^0 + U/w_e^2 B24^0    B46 = B46^0 - U A24^0
      A64 = A64^0 - U/w_e^2 B24^0    B64 = B64^0 + U A24^0

  in the project's frame (x forward, y to port, z up; pitch positive bow down, yaw bow to port). They
  enter ``Z`` as ``-w_e^2 dA + i w_e dB``, written out so that no ``1/w_e^2`` is formed:
  ``Z35 += U B33 + i w_e U A33``, ``Z55 += -U^2 A33 + i U^2 B33 / w_e`` and so on
  (:func:`stf_impedance`); with ``B`` tapering to 0 at ``w_e = 0`` every term stays finite. The
  heave-pitch signs were derived here too, from the strip's relative vertical velocity
  ``d/dt(eta3 - x eta5) + U eta5`` (docs/sea.md). The lateral terms are left out because, without the
  hull's lift in sway and yaw (the manoeuvring derivatives Y_v, N_r, which potential flow at zero speed
  does not give), their ``-U^2 A22`` in yaw is the Munk moment with nothing to balance it: in
  stern-quartering seas at 10 kn it made the sway and yaw responses 3-6 times what they are without it,
  a spurious near-resonance, not a physical one. Sway, roll and yaw at speed therefore differ from zero
  speed through the encounter frequency (the largest effect: where roll resonates), course keeping and,
  with the Ikeda roll damping, the hull lift in roll.
* Not kept: the speed terms of the excitation (STF's ``-U/(i w) H_3`` on the diffraction part of the
  pitch and yaw moments; the shipped coefficients hold the excitation as one sum), the steady wave
  field's interaction with the unsteady one (Neumann-Kelvin), the hull's lift in sway and yaw. The
  speed-dependent roll damping (hull lift, bilge keels) is the roll-damping model's (issue 16, part 2).
* Course keeping (``Z_ck``): at speed, sway and yaw have no restoring, and as ``w_e -> 0`` (following
  and stern-quartering seas) their response would grow without bound. A ship under way keeps its
  course (autopilot, rudder) and drifts only slowly sideways, so surge, sway and yaw get a weak spring
  and damping of period :data:`COURSE_KEEPING_PERIOD_S` (150 s) and damping ratio
  :data:`COURSE_KEEPING_DAMPING` (0.2), both **ASSUMED** (a low-bandwidth autopilot). They keep the drift
  finite. Where the encounter frequency is above 0.3 rad/s they change surge, sway, heave, roll and pitch
  by less than 2.5 % (the spring raises a free DOF's response by 1 / (1 - (w_c / w_e)^2), 2 % at 0.3
  rad/s; the damping acts in quadrature), and yaw by less than 8 % (7.5 % in beam seas at 0.3 rad/s, where
  the yaw response is small): tested. At zero speed the shipped zero-speed RAO table is used, unchanged.

The RAO set's range of speeds: up to :data:`MAX_FROUDE` (0.4) of ``sqrt(g L)``, where strip theory's
forward-speed terms are still applied in practice (beyond it the dynamic trim and the hull's lift
change the flow); a higher speed is refused naming the limit (:func:`max_speed_m_s`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from helideck.errors import ParameterError, check_finite

__all__ = ["MAX_FROUDE", "COURSE_KEEPING_PERIOD_S", "COURSE_KEEPING_DAMPING", "SpeedCoefficients", "max_speed_m_s",
           "stf_impedance", "encounter_raos"]

#: the largest Froude number U / sqrt(g L) the forward-speed RAOs are computed for
MAX_FROUDE = 0.4
#: the course keeping's period [s] and damping ratio for surge, sway and yaw at speed: ASSUMED
COURSE_KEEPING_PERIOD_S = 150.0
COURSE_KEEPING_DAMPING = 0.2


def max_speed_m_s(length_m: float, g: float = 9.80665) -> float:
    """The highest ship speed [m/s] the forward-speed RAOs are computed for: ``MAX_FROUDE sqrt(g L)``."""
    return MAX_FROUDE * math.sqrt(g * float(length_m))


@dataclass(frozen=True)
class SpeedCoefficients:
    """The zero-speed hydrodynamic coefficients the forward-speed responses are built from.

    ``omega`` (n,) [rad/s]; ``wave_direction`` (nb,) [rad] on [0, 2 pi); ``A``, ``B`` (n, 6, 6);
    ``F`` (n, nb, 6) complex [N/m, N m/m]; ``M``, ``C``, ``B_visc`` (6, 6); ``length_m``, ``g``."""

    omega: np.ndarray
    wave_direction: np.ndarray
    A: np.ndarray
    B: np.ndarray
    F: np.ndarray
    M: np.ndarray
    C: np.ndarray
    B_visc: np.ndarray
    length_m: float
    g: float = 9.80665

    @classmethod
    def from_dataset(cls, ds, *, length_m: float, g: float = 9.80665) -> "SpeedCoefficients":
        """From an RAO set's ``coefficients`` (xarray.Dataset, :func:`helideck.sea.bem.compute_rao_set`)."""
        mat = ("omega", "influenced_dof", "radiating_dof")
        A = np.asarray(ds["added_mass"].transpose(*mat).values, float)
        B = np.asarray(ds["radiation_damping"].transpose(*mat).values, float)
        F = np.asarray(ds["excitation_force"].transpose("omega", "wave_direction", "influenced_dof").values, complex)
        Bv = np.asarray(ds["viscous_damping"].values, float) if "viscous_damping" in ds else np.zeros((6, 6))
        return cls(omega=np.asarray(ds["omega"].values, float), wave_direction=np.asarray(ds["wave_direction"].values, float),
                   A=A, B=B, F=F, M=np.asarray(ds["inertia_matrix"].values, float),
                   C=np.asarray(ds["hydrostatic_stiffness"].values, float), B_visc=Bv, length_m=float(length_m), g=float(g))

    def radiation(self, we_abs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``A``, ``B`` (N, 6, 6) at the frequencies ``we_abs`` >= 0 (the module's rules outside the band)."""
        grid = self.omega
        x = np.asarray(we_abs, float)
        xc = np.clip(x, grid[0], grid[-1])
        i = np.clip(np.searchsorted(grid, xc, side="right") - 1, 0, grid.size - 2)
        s = ((xc - grid[i]) / (grid[i + 1] - grid[i]))[:, None, None]
        A = (1 - s) * self.A[i] + s * self.A[i + 1]
        B = (1 - s) * self.B[i] + s * self.B[i + 1]
        taper = np.where(x < grid[0], x / grid[0], 1.0)[:, None, None]
        return A, B * taper

    def excitation(self, w: np.ndarray, beta: np.ndarray) -> np.ndarray:
        """``F`` (N, 6) at wave frequencies within the band and any headings (bilinear, periodic in beta)."""
        from helideck.sea.rao import bilinear_table

        return bilinear_table(self.omega, self.wave_direction, self.F, w, beta).T


def stf_impedance(we: np.ndarray, A: np.ndarray, B: np.ndarray, U: float, *, lateral: bool = False) -> np.ndarray:
    """The forward-speed terms of Salvesen-Tuck-Faltinsen as an impedance ``-w_e^2 dA + i w_e dB``,
    (N, 6, 6), from the zero-speed ``A``, ``B`` at ``|w_e|`` (the module docstring's table; ``we``
    signed: the terms keep ``Z(-w) = conj(Z(w))``). ``lateral``: the sway-yaw and roll-yaw terms too
    (not used by :func:`encounter_raos`: see the module docstring)."""
    we = np.asarray(we, float)
    Z = np.zeros((we.size, 6, 6), complex)
    if U == 0.0:
        return Z
    iw = 1j * we
    # B / w_e, finite: B tapers to 0 at w_e = 0 (below the band B ~ |w_e|)
    with np.errstate(divide="ignore", invalid="ignore"):
        b_over = lambda b: np.where(we != 0.0, b / np.where(we != 0.0, we, 1.0), 0.0)  # noqa: E731
        A33, B33, A22, B22, A24, B24 = A[:, 2, 2], B[:, 2, 2], A[:, 1, 1], B[:, 1, 1], A[:, 1, 3], B[:, 1, 3]
        Z[:, 2, 4] = U * B33 + iw * U * A33
        Z[:, 4, 2] = -U * B33 - iw * U * A33
        Z[:, 4, 4] = -U ** 2 * A33 + 1j * U ** 2 * b_over(B33)
        if not lateral:
            return Z
        Z[:, 1, 5] = -U * B22 - iw * U * A22
        Z[:, 5, 1] = U * B22 + iw * U * A22
        Z[:, 5, 5] = -U ** 2 * A22 + 1j * U ** 2 * b_over(B22)
        Z[:, 3, 5] = -U * B24 - iw * U * A24
        Z[:, 5, 3] = U * B24 + iw * U * A24
    return Z


def encounter_raos(coef: SpeedCoefficients, omega, beta, speed_m_s: float, *, stf: bool = True,
                   course_keeping_period_s: float | None = COURSE_KEEPING_PERIOD_S,
                   extra_damping: np.ndarray | None = None, roll_extra=None) -> np.ndarray:
    """Complex RAOs (6, N) at speed ``speed_m_s`` for the wave frequencies ``omega`` (within the
    coefficients' band) and headings ``beta`` (module docstring). ``extra_damping`` (6, 6), or (N, 6, 6)
    one per frequency, adds to ``B_visc`` (a roll damping other than the set's); ``roll_extra``, a
    callable of the encounter frequencies ``w_e`` (signed) returning (N,) [N m s/rad], adds to B44
    (:meth:`helideck.sea.roll_damping.RollDampingResult.extra_b44`)."""
    U = check_finite("speed_m_s", speed_m_s)
    umax = max_speed_m_s(coef.length_m, coef.g)
    if U < 0.0 or U > umax * (1 + 1e-12):
        raise ParameterError("speed_m_s", U, f"within [0, {umax:.4g}] m/s (Froude number <= {MAX_FROUDE:g} "
                             f"for L = {coef.length_m:g} m)")
    w = np.asarray(omega, float).ravel()
    b = np.broadcast_to(np.asarray(beta, float), w.shape).ravel()
    we = w - w * w * U * np.cos(b) / coef.g
    A, B = coef.radiation(np.abs(we))
    Bv = coef.B_visc if extra_damping is None else coef.B_visc + np.asarray(extra_damping, float)  # (6, 6) or (N, 6, 6)
    if roll_extra is not None:
        Bv = np.broadcast_to(Bv, (w.size, 6, 6)).copy()
        Bv[:, 3, 3] += np.asarray(roll_extra(we), float)
    Z = -(we ** 2)[:, None, None] * (coef.M + A) + 1j * we[:, None, None] * (B + Bv) + coef.C
    if stf:
        Z = Z + stf_impedance(we, A, B, U)  # the vertical plane (module docstring)
    if course_keeping_period_s is not None and U > 0.0:
        wc = 2.0 * math.pi / float(course_keeping_period_s)
        Ac, _ = coef.radiation(np.array([wc]))
        for j in (0, 1, 5):
            m = coef.M[j, j] + Ac[0, j, j]
            Z[:, j, j] += m * wc * wc + 1j * we * 2.0 * COURSE_KEEPING_DAMPING * m * wc
    F = coef.excitation(w, b)
    X = np.linalg.solve(Z, F[..., None])[..., 0]
    return X.T.copy()
