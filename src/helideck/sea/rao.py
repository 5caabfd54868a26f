"""Ship response amplitude operators (RAOs): the :class:`RAOSet` record and its file formats.

Conventions (fixed by the format; docs/ship_rao.md derives them)
---------------------------------------------------------------
* Frame S: origin at the centre of gravity G, x forward, y to port, z up. Rotations are
  right-handed about x (roll, +: port side up), y (pitch, +: **bow down**) and z (yaw, +: bow to
  port). DOF order surge, sway, heave, roll, pitch, yaw. Translations are those of G.
* Wave direction beta = direction of **propagation** in S, measured from +x towards +y:
  0 following seas, pi/2 waves travelling towards port (coming from starboard), pi head seas,
  3 pi/2 waves travelling towards starboard. Stored on [0, 2 pi).
* Time convention **exp(+i omega t)**: for the regular wave eta(t) = a cos(omega t + phi) at the
  phase reference (the point of the calm free surface vertically above G), the motion of DOF j is
  x_j(t) = Re(X_j a exp(i(omega t + phi))). A positive phase arg(X_j) is a **lead** on the wave.
  (Capytaine and WAMIT use exp(-i omega t): their RAOs are the complex conjugates of ours.)
* Units: SI and radians; RAO of a translation in m/m, of a rotation in rad/m. The CSV format
  below uses deg/m and degrees, as vessel RAO tables usually do.
* The table is the zero-speed response. At forward speed :meth:`RAOSet.interp` (``speed_m_s > 0``)
  solves the equations of motion at the encounter frequency from the set's hydrodynamic coefficients
  (:mod:`helideck.sea.forward_speed`); a set without coefficients (a CSV table) is zero-speed only.

Interpolation rule (:meth:`RAOSet.interp`)
------------------------------------------
Linear in omega on the real and imaginary parts, periodic-linear in beta. Outside the tabulated
frequency band the rule is explicit and selectable:

* ``below="long_wave"`` (default): blend to the exact long-wave limit (the hull follows the
  surface: surge = -i cos beta, sway = -i sin beta, heave = 1, roll = -i k sin beta,
  pitch = +i k cos beta, yaw = 0, with k = omega^2/g) as
  X(omega) = X_lw(omega) + (X(omega_min) - X_lw(omega_min)) (omega/omega_min)^2;
  ``"hold"`` keeps X(omega_min); ``"raise"`` raises :class:`~helideck.errors.ParameterError`.
* ``above="zero"`` (default): X = 0 (waves much shorter than the hull barely move it: at the
  shipped omega_max = 2 rad/s, lambda = 0.21 L, heave is <= 0.011 m/m within 45 deg of head or
  following seas, but still 0.36 m/m in beam seas, where lambda = 1.5 B; holding that value for all
  omega > 2 rad/s would add < 0.2 % of the beam-sea heave variance at T_p = 9.7 s, < 3 % at
  T_p = 5 s (Pierson-Moskowitz), so dropping it is a small, stated error);
  ``"hold"`` keeps X(omega_max); ``"raise"`` raises.

CSV format (:func:`load_csv`, :meth:`RAOSet.save_csv`)
------------------------------------------------------
Comma-separated, one header row, lines starting with ``#`` ignored, one row per
(frequency, heading, dof); columns (any order, extra columns ignored):

=================  ==========================================================================
``omega_rad_s``    wave angular frequency, rad/s, > 0 (give this **or** ``period_s``)
``period_s``       wave period, s, > 0
``heading_deg``    wave direction beta in degrees, convention above (0 following, 90 waves
                   travelling to port, 180 head seas); any real value, taken modulo 360
``dof``            surge, sway, heave, roll, pitch or yaw (case-insensitive)
``amplitude``      |X|: m/m for surge, sway, heave; deg/m for roll, pitch, yaw; >= 0
``phase_deg``      arg X in degrees, exp(+i omega t), lead on the wave positive
=================  ==========================================================================

Every (frequency, heading) pair must have all six DOFs. If every heading lies in [0, 180] deg
the set is completed to [0, 360) by port/starboard symmetry (beta -> -beta: sway, roll, yaw
change sign); pass ``mirror=False`` to forbid that.
"""

from __future__ import annotations

import csv
import functools
import io
import math
import os
import tempfile
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from types import MappingProxyType
from typing import Any, Mapping

import numpy as np

from helideck.errors import ParameterError

__all__ = [
    "DOF_NAMES",
    "MIRROR_SIGNS",
    "ROTATION_DOFS",
    "CONVENTION_ATTRS",
    "RAOSet",
    "bilinear_table",
    "long_wave_limit",
    "mirror_directions",
    "load_netcdf",
    "load_csv",
    "load_shipped",
    "SHIPPED_FILE",
]

DOF_NAMES = ("surge", "sway", "heave", "roll", "pitch", "yaw")
ROTATION_DOFS = (3, 4, 5)
MIRROR_SIGNS = np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
"""Sign of each DOF under the port/starboard reflection y -> -y (beta -> -beta)."""

SHIPPED_FILE = "sierra_wigley.nc"
_TWO_PI = 2.0 * math.pi
_G = 9.80665

CONVENTION_ATTRS: Mapping[str, str] = MappingProxyType({
    "format": "helideck RAO set v1",
    "time_convention": "exp(+i omega t): x_j(t) = Re(X_j a exp(i(omega t + phi))) for "
                       "eta(t) = a cos(omega t + phi) at the phase reference; arg X > 0 leads",
    "phase_reference": "calm free surface vertically above the centre of gravity G (origin of S)",
    "frame": "S: origin G, x forward, y port, z up; roll/pitch/yaw right-handed about x/y/z "
             "(pitch positive bow down); translations are those of G",
    "wave_direction_convention": "direction of propagation from +x towards +y: 0 following, "
                                 "pi/2 travelling to port (from starboard), pi head seas",
    "dof_order": " ".join(DOF_NAMES),
    "units_translation": "m/m",
    "units_rotation": "rad/m",
    "units_omega": "rad/s",
    "units_wave_direction": "rad",
    "forward_speed": "0 (zero-speed RAOs; use the encounter frequency for time)",
})


# ----------------------------------------------------------------------------------------------
def bilinear_table(grid_w: np.ndarray, grid_b: np.ndarray, table: np.ndarray, w: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``table`` (n_omega, n_dir, k) at (w, b) pairs: linear in omega (clamped to the grid: callers apply
    their own rule outside it), periodic-linear in beta; shape (k, N)."""
    w = np.clip(np.asarray(w, float), grid_w[0], grid_w[-1])
    b = np.asarray(b, float)
    i = np.clip(np.searchsorted(grid_w, w, side="right") - 1, 0, grid_w.size - 2)
    s = (w - grid_w[i]) / (grid_w[i + 1] - grid_w[i])
    nb = grid_b.size
    if nb == 1:
        r = table[:, 0, :]
        return ((1 - s)[:, None] * r[i] + s[:, None] * r[i + 1]).T
    ext = np.concatenate([grid_b, [grid_b[0] + _TWO_PI]])
    bd = np.mod(b, _TWO_PI)
    bd = np.where(bd < ext[0], bd + _TWO_PI, bd)
    j = np.clip(np.searchsorted(ext, bd, side="right") - 1, 0, nb - 1)
    t = (bd - ext[j]) / (ext[j + 1] - ext[j])
    j1 = (j + 1) % nb
    r = table
    val = ((1 - s) * (1 - t))[:, None] * r[i, j] + (s * (1 - t))[:, None] * r[i + 1, j] \
        + ((1 - s) * t)[:, None] * r[i, j1] + (s * t)[:, None] * r[i + 1, j1]
    return val.T.copy()


def long_wave_limit(omega, beta, g: float = _G) -> np.ndarray:
    """Exact omega -> 0 limit of the RAOs, complex (6, N): the hull follows the wave surface.

    For eta = cos(omega t - k (x cos b + y sin b)) (deep water, k = omega^2/g) the surface particle
    moves horizontally by sin(omega t - ...) along b and vertically by eta; the deck follows the
    slope: roll = d eta/dy, pitch = -d eta/dx (pitch is bow-down positive in z-up S). At the origin,
    in exp(+i omega t): surge -i cos b, sway -i sin b, heave 1, roll -i k sin b, pitch +i k cos b,
    yaw 0.
    """
    w, b = np.broadcast_arrays(np.asarray(omega, dtype=float), np.asarray(beta, dtype=float))
    w = w.ravel()
    b = b.ravel()
    k = w**2 / g
    out = np.zeros((6, w.size), dtype=complex)
    out[0] = -1j * np.cos(b)
    out[1] = -1j * np.sin(b)
    out[2] = 1.0
    out[3] = -1j * k * np.sin(b)
    out[4] = 1j * k * np.cos(b)
    return out


def mirror_directions(wave_direction: np.ndarray, values: np.ndarray, *, axis: int = 1,
                      dof_axis: int = -1, tol: float = 1e-9) -> tuple[np.ndarray, np.ndarray]:
    """Complete headings in [0, pi] to [0, 2 pi) by port/starboard symmetry.

    ``values`` has the heading on ``axis`` and the six DOFs on ``dof_axis``. A heading b in (0, pi)
    gains the mirror 2 pi - b with ``MIRROR_SIGNS`` applied; 0 and pi are their own mirrors.
    Returns ``(directions, values)`` sorted by direction.
    """
    beta = np.asarray(wave_direction, dtype=float)
    if np.any(beta < -tol) or np.any(beta > math.pi + tol):
        raise ParameterError("wave_direction", float(beta.max() if np.any(beta > math.pi) else beta.min()),
                             "within [0, pi] to be mirrored")
    vals = np.moveaxis(np.asarray(values), (axis, dof_axis), (0, -1))
    if vals.shape[-1] != 6:
        raise ParameterError("values", vals.shape, "six DOFs on dof_axis")
    inner = (beta > tol) & (beta < math.pi - tol)
    new_beta = np.concatenate([beta, _TWO_PI - beta[inner]])
    new_vals = np.concatenate([vals, vals[inner] * MIRROR_SIGNS], axis=0)
    order = np.argsort(new_beta)
    new_vals = np.moveaxis(new_vals[order], (0, -1), (axis, dof_axis))
    return new_beta[order], new_vals


def _clean_attr(v: Any):
    if isinstance(v, (bool, np.bool_)):
        return int(v)
    if v is None:
        return ""
    if isinstance(v, (int, float, str, np.integer, np.floating)):
        return v
    if isinstance(v, (list, tuple, np.ndarray)):
        a = np.asarray(v)
        return a if a.dtype.kind in "iuf" else " | ".join(map(str, v))
    return str(v)


def _atomic_write(path: Path, data: bytes) -> Path:
    """Temp file in the same folder, fsync, os.replace (helideck.io.atomic is a higher layer)."""
    path = Path(path)
    if not path.parent.is_dir():
        raise FileNotFoundError(2, "the folder does not exist", str(path.parent))
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".part", dir=path.parent)
    try:
        um = os.umask(0)
        os.umask(um)
        os.chmod(tmp, 0o666 & ~um)
        with os.fdopen(fd, "wb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path


# ----------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class RAOSet:
    """A table of complex RAOs X(omega, beta) for the six DOFs of a vessel.

    Attributes
    ----------
    omega : ndarray (n_omega,)
        Wave angular frequencies, rad/s, strictly increasing, > 0.
    wave_direction : ndarray (n_dir,)
        Wave directions beta, rad, strictly increasing within [0, 2 pi).
    rao : complex ndarray (n_omega, n_dir, 6)
        RAOs in exp(+i omega t), DOF order surge..yaw, m/m and rad/m.
    attrs : mapping
        Metadata (vessel, hull spec, mesh, solver version, date, damping, ...). The convention
        attributes of :data:`CONVENTION_ATTRS` are always present and cannot be overridden.
    coefficients : xarray.Dataset or None
        Optional hydrodynamic coefficients the RAOs came from (exp(+i omega t)): ``added_mass``,
        ``radiation_damping`` (omega, influenced_dof, radiating_dof), ``excitation_force``
        (omega, wave_direction, influenced_dof; N or N m per metre of wave amplitude),
        ``hydrostatic_stiffness``, ``inertia_matrix``, ``viscous_damping``.
    """

    omega: np.ndarray
    wave_direction: np.ndarray
    rao: np.ndarray
    attrs: Mapping[str, Any] = field(default_factory=dict)
    coefficients: Any = None

    def __post_init__(self) -> None:
        w = np.array(self.omega, dtype=float).ravel()
        b = np.array(self.wave_direction, dtype=float).ravel()
        r = np.array(self.rao, dtype=complex)
        if w.size < 2:
            raise ParameterError("omega", w.size, "at least 2 frequencies")
        if not np.all(np.isfinite(w)) or np.any(w <= 0.0) or np.any(np.diff(w) <= 0.0):
            raise ParameterError("omega", w, "finite, > 0 and strictly increasing")
        if b.size < 1 or not np.all(np.isfinite(b)) or np.any(b < 0.0) or np.any(b >= _TWO_PI) \
                or np.any(np.diff(b) <= 0.0):
            raise ParameterError("wave_direction", b, "strictly increasing within [0, 2 pi)")
        if r.shape != (w.size, b.size, 6):
            raise ParameterError("rao.shape", r.shape, f"(n_omega, n_dir, 6) = ({w.size}, {b.size}, 6)")
        bad = ~np.isfinite(r)
        if bad.any():
            i, j, d = np.argwhere(bad)[0]
            raise ParameterError(f"rao[omega={w[i]:.6g}, beta={b[j]:.6g}, {DOF_NAMES[d]}]",
                                 r[i, j, d], "finite")
        for a in (w, b, r):
            a.setflags(write=False)
        object.__setattr__(self, "omega", w)
        object.__setattr__(self, "wave_direction", b)
        object.__setattr__(self, "rao", r)
        attrs = {k: _clean_attr(v) for k, v in dict(self.attrs).items()}
        attrs.update(CONVENTION_ATTRS)
        object.__setattr__(self, "attrs", MappingProxyType(attrs))

    # -- access -----------------------------------------------------------------------------
    @property
    def dof_names(self) -> tuple[str, ...]:
        return DOF_NAMES

    def dof(self, name: str) -> np.ndarray:
        """RAO of one DOF, complex (n_omega, n_dir)."""
        try:
            return self.rao[:, :, DOF_NAMES.index(name.lower())]
        except ValueError:
            raise ParameterError("dof", name, f"one of {', '.join(DOF_NAMES)}") from None

    @property
    def gravity_m_s2(self) -> float:
        return float(self.attrs.get("gravity_m_s2", _G))

    # -- interpolation ------------------------------------------------------------------------
    def interp(self, omega, beta, *, below: str = "long_wave", above: str = "zero",
               speed_m_s: float = 0.0, roll_extra=None) -> np.ndarray:
        """Complex RAOs at (omega, beta) pairs, shape (6, N).

        ``omega`` (rad/s, >= 0) and ``beta`` (rad, any real, periodic) broadcast against each
        other and are flattened to N points. See the module docstring for the rule outside the
        tabulated band (``below``: "long_wave" | "hold" | "raise"; ``above``: "zero" | "hold" |
        "raise").

        ``speed_m_s`` > 0: the response of the ship at that speed, per unit amplitude of a wave of
        frequency ``omega`` (it oscillates at the encounter frequency): within the band, solved from
        the coefficients at the encounter frequency (:func:`helideck.sea.forward_speed.encounter_raos`);
        outside it, the zero-speed rules above (below the band the hull follows the long wave at any
        speed; above it, nothing). Refused for a set without coefficients and beyond the set's speed
        range (:func:`helideck.sea.forward_speed.max_speed_m_s`).

        ``roll_extra``: a roll damping other than the set's (a callable of the encounter frequency,
        :meth:`helideck.sea.roll_damping.RollDampingResult.extra_b44`): the responses within the band
        are then solved from the coefficients at any speed, 0 included.
        """
        if below not in ("long_wave", "hold", "raise"):
            raise ParameterError("below", below, "'long_wave', 'hold' or 'raise'")
        if above not in ("zero", "hold", "raise"):
            raise ParameterError("above", above, "'zero', 'hold' or 'raise'")
        w, b = np.broadcast_arrays(np.asarray(omega, dtype=float), np.asarray(beta, dtype=float))
        w = w.ravel().copy()
        b = b.ravel().copy()
        if not (np.all(np.isfinite(w)) and np.all(np.isfinite(b))):
            raise ParameterError("omega/beta", "non-finite", "finite numbers")
        if np.any(w < 0.0):
            raise ParameterError("omega", float(w.min()), ">= 0 rad/s")
        wmin, wmax = self.omega[0], self.omega[-1]
        lo = w < wmin
        hi = w > wmax
        if below == "raise" and lo.any():
            raise ParameterError("omega", float(w[lo].min()), f">= {wmin:.6g} rad/s (tabulated band)")
        if above == "raise" and hi.any():
            raise ParameterError("omega", float(w[hi].max()), f"<= {wmax:.6g} rad/s (tabulated band)")
        wc = np.clip(w, wmin, wmax)
        out = self._bilinear(wc, b)
        if speed_m_s != 0.0 or roll_extra is not None:
            U = self.check_speed(speed_m_s)
            inside = ~lo & ~hi
            if inside.any() and (U > 0.0 or roll_extra is not None):
                from helideck.sea.forward_speed import encounter_raos

                out[:, inside] = encounter_raos(self.speed_coefficients, w[inside], b[inside], U, roll_extra=roll_extra)
        if lo.any() and below == "long_wave":
            g = self.gravity_m_s2
            lim_w = long_wave_limit(w[lo], b[lo], g)
            lim_0 = long_wave_limit(np.full(lo.sum(), wmin), b[lo], g)
            out[:, lo] = lim_w + (out[:, lo] - lim_0) * (w[lo] / wmin) ** 2
        if hi.any() and above == "zero":
            out[:, hi] = 0.0
        return out

    def _bilinear(self, w: np.ndarray, b: np.ndarray) -> np.ndarray:
        return bilinear_table(self.omega, self.wave_direction, self.rao, w, b)

    # -- forward speed ------------------------------------------------------------------------
    @property
    def length_m(self) -> float | None:
        v = self.attrs.get("hull_length_m")
        return float(v) if v is not None else None

    def max_speed_m_s(self) -> float | None:
        """The highest speed [m/s] :meth:`interp` computes responses for (None: zero-speed only)."""
        from helideck.sea.forward_speed import max_speed_m_s

        if self.coefficients is None or self.length_m is None:
            return None
        return max_speed_m_s(self.length_m, self.gravity_m_s2)

    def check_speed(self, speed_m_s: float) -> float:
        """``speed_m_s`` as a float if this set gives responses at it, else :class:`ParameterError`
        naming the value and the limit (before any run starts)."""
        try:
            U = float(speed_m_s)
        except (TypeError, ValueError):
            raise ParameterError("speed_m_s", speed_m_s, "a number of m/s") from None
        if not math.isfinite(U) or U < 0.0:
            raise ParameterError("speed_m_s", U, ">= 0 m/s")
        if U == 0.0:
            return U
        umax = self.max_speed_m_s()
        if umax is None:
            raise ParameterError("speed_m_s", U, "0 m/s for this RAO set",
                                 "it has no hydrodynamic coefficients (a zero-speed table, e.g. a CSV file), "
                                 "so its responses at speed cannot be computed")
        if U > umax * (1 + 1e-12):
            from helideck.sea.forward_speed import MAX_FROUDE

            raise ParameterError("speed_m_s", U, f"<= {umax:.4g} m/s ({umax / 0.514444:.3g} kn: Froude number "
                                 f"{MAX_FROUDE:g} for L = {self.length_m:g} m), the RAO set's speed range")
        return U

    def check_heading(self, beta: float, max_gap_rad: float = math.radians(45.0)) -> float:
        """``beta`` if the set covers it: a tabulated direction, or between two that are at most
        ``max_gap_rad`` apart (periodically); else :class:`ParameterError` naming the tabulated ones."""
        b = float(np.mod(float(beta), _TWO_PI))
        d = self.wave_direction
        if np.any(np.abs(np.angle(np.exp(1j * (d - b)))) < 1e-9):
            return float(beta)
        ext = np.concatenate([d, [d[0] + _TWO_PI]])
        bb = b if b >= ext[0] else b + _TWO_PI
        j = int(np.clip(np.searchsorted(ext, bb, side="right") - 1, 0, d.size - 1))
        gap = ext[j + 1] - ext[j] if d.size > 1 else _TWO_PI
        if gap > max_gap_rad + 1e-12:
            raise ParameterError("heading", round(math.degrees(b), 6),
                                 f"a wave direction the RAO set covers: one of {', '.join(f'{math.degrees(x):g}' for x in d)} "
                                 f"deg, or between two at most {math.degrees(max_gap_rad):g} deg apart")
        return float(beta)

    @functools.cached_property
    def speed_coefficients(self):
        """:class:`~helideck.sea.forward_speed.SpeedCoefficients` of this set (cached)."""
        from helideck.sea.forward_speed import SpeedCoefficients

        if self.coefficients is None or self.length_m is None:
            raise ParameterError("coefficients", None, "hydrodynamic coefficients and hull_length_m in the RAO set")
        return SpeedCoefficients.from_dataset(self.coefficients, length_m=self.length_m, g=self.gravity_m_s2)

    # -- xarray / NetCDF ----------------------------------------------------------------------
    def to_xarray(self):
        """An :class:`xarray.Dataset` with the complex variable ``rao`` (and the coefficients)."""
        import xarray as xr

        ds = xr.Dataset(
            {"rao": (("omega", "wave_direction", "dof"), self.rao)},
            coords={"omega": self.omega, "wave_direction": self.wave_direction,
                    "dof": list(DOF_NAMES),
                    "dof_unit": ("dof", ["m/m"] * 3 + ["rad/m"] * 3)},
            attrs=dict(self.attrs),
        )
        ds.omega.attrs["units"] = "rad/s"
        ds.wave_direction.attrs["units"] = "rad"
        if self.coefficients is not None:
            ds = ds.merge(self.coefficients.drop_vars([v for v in ("dof_unit",) if v in self.coefficients]),
                          compat="override", combine_attrs="override")
            ds.attrs = dict(self.attrs)
        return ds

    @classmethod
    def from_xarray(cls, ds) -> "RAOSet":
        """Inverse of :meth:`to_xarray` (accepts the split ``*_real``/``*_imag`` NetCDF layout)."""
        ds = _join_complex(ds)
        if "rao" not in ds:
            raise ParameterError("rao", "missing", "a data variable of the dataset")
        dofs = [str(d).lower() for d in ds["dof"].values]
        if tuple(dofs) != DOF_NAMES:
            raise ParameterError("dof", dofs, f"exactly {', '.join(DOF_NAMES)} in that order")
        rao = ds["rao"].transpose("omega", "wave_direction", "dof").values
        coef_vars = [v for v in ds.data_vars if v != "rao"]
        coefficients = ds[coef_vars].drop_vars(["dof_unit"], errors="ignore") if coef_vars else None
        if coefficients is not None:
            coefficients = coefficients.drop_dims(["dof"], errors="ignore")
            coefficients.attrs = {}
        attrs = {k: v for k, v in ds.attrs.items() if k not in CONVENTION_ATTRS}
        return cls(ds["omega"].values, ds["wave_direction"].values, rao, attrs, coefficients)

    def to_netcdf_bytes(self) -> bytes:
        """NetCDF-3 bytes (scipy engine); complex variables are split into ``*_real``/``*_imag``."""
        ds = _split_complex(self.to_xarray())
        return bytes(ds.to_netcdf(engine="scipy"))

    def save_netcdf(self, path: str | os.PathLike) -> Path:
        """Write the set to ``path`` as NetCDF-3 (atomically). Read it back with :func:`load_netcdf`."""
        return _atomic_write(Path(path), self.to_netcdf_bytes())

    # -- CSV ------------------------------------------------------------------------------------
    def to_csv_text(self, *, frequency: str = "omega_rad_s", precision: int = 12) -> str:
        """The documented CSV format (module docstring) as text."""
        if frequency not in ("omega_rad_s", "period_s"):
            raise ParameterError("frequency", frequency, "'omega_rad_s' or 'period_s'")
        buf = io.StringIO()
        for k in ("vessel", "hull_name", "source", "created"):
            if k in self.attrs:
                buf.write(f"# {k}: {self.attrs[k]}\n")
        buf.write("# amplitude: m/m (surge, sway, heave), deg/m (roll, pitch, yaw); phase_deg: "
                  "exp(+i omega t), lead positive, reference = free surface above G\n")
        buf.write("# heading_deg: direction of propagation, 0 following, 90 travelling to port, "
                  "180 head seas\n")
        wr = csv.writer(buf, lineterminator="\n")
        wr.writerow([frequency, "heading_deg", "dof", "amplitude", "phase_deg"])
        f = f"{{:.{precision}g}}"
        for i, w in enumerate(self.omega):
            fv = w if frequency == "omega_rad_s" else _TWO_PI / w
            for j, b in enumerate(self.wave_direction):
                for d, name in enumerate(DOF_NAMES):
                    x = self.rao[i, j, d]
                    amp = abs(x) * (180.0 / math.pi if d in ROTATION_DOFS else 1.0)
                    wr.writerow([f.format(fv), f.format(math.degrees(b)), name, f.format(amp),
                                 f.format(math.degrees(np.angle(x)))])
        return buf.getvalue()

    def save_csv(self, path: str | os.PathLike, *, frequency: str = "omega_rad_s") -> Path:
        """Write the documented CSV format to ``path`` (atomically)."""
        return _atomic_write(Path(path), self.to_csv_text(frequency=frequency).encode("utf-8"))


# ----------------------------------------------------------------------------------------------
def _split_complex(ds):
    out = ds.copy()
    for v in list(out.data_vars):
        if np.iscomplexobj(out[v].values):
            a = out[v]
            out[f"{v}_real"] = a.real.assign_attrs(a.attrs)
            out[f"{v}_imag"] = a.imag.assign_attrs(a.attrs)
            out = out.drop_vars(v)
    return out


def _join_complex(ds):
    out = ds.copy()
    for v in list(out.data_vars):
        if v.endswith("_real") and v[:-5] + "_imag" in out:
            base = v[:-5]
            out[base] = (out[v] + 1j * out[base + "_imag"]).assign_attrs(out[v].attrs)
            out = out.drop_vars([v, base + "_imag"])
    return out


def load_netcdf(path: str | os.PathLike) -> RAOSet:
    """Read a set written by :meth:`RAOSet.save_netcdf`."""
    import xarray as xr

    p = Path(path)
    if not p.is_file():
        raise FileNotFoundError(2, "no RAO file", str(p))
    with open(p, "rb") as fh:
        data = fh.read()
    return _load_netcdf_bytes(data)


def _load_netcdf_bytes(data: bytes) -> RAOSet:
    import xarray as xr

    ds = xr.load_dataset(io.BytesIO(data), engine="scipy")
    return RAOSet.from_xarray(ds)


def load_shipped(name: str = SHIPPED_FILE) -> RAOSet:
    """Load a dataset shipped in ``helideck/data/rao`` (default: the Sierra-class Wigley RAOs)."""
    from importlib import resources

    res = resources.files("helideck.data.rao").joinpath(name)
    if not res.is_file():
        raise FileNotFoundError(2, "no shipped RAO dataset", name)
    return _load_netcdf_bytes(res.read_bytes())


# ----------------------------------------------------------------------------------------------
_REQUIRED = ("heading_deg", "dof", "amplitude", "phase_deg")


def load_csv(path: str | os.PathLike, *, mirror: bool | None = None,
             attrs: Mapping[str, Any] | None = None, gravity_m_s2: float = _G) -> RAOSet:
    """Read a user RAO table in the documented CSV format (module docstring).

    Errors are :class:`~helideck.errors.ParameterError` naming the file, line and column: a
    missing column, a non-numeric or non-finite value (NaN, inf), a negative amplitude, a
    non-positive frequency, an unknown DOF, a duplicate row, or an incomplete grid (a DOF or a
    heading missing for some frequency).

    ``mirror``: None (default) completes headings that all lie in [0, 180] deg by port/starboard
    symmetry; True requires that; False never mirrors.
    """
    p = Path(path)
    text = p.read_text(encoding="utf-8-sig")
    lines = [(n, ln) for n, ln in enumerate(text.splitlines(), start=1)
             if ln.strip() and not ln.lstrip().startswith("#")]
    if not lines:
        raise ParameterError(f"{p.name}", "empty", "a header row and data rows")
    reader = csv.reader([ln for _, ln in lines])
    rows = list(reader)
    header = [h.strip().lower() for h in rows[0]]
    hline = lines[0][0]
    freq_cols = [c for c in ("omega_rad_s", "period_s") if c in header]
    if len(freq_cols) != 1:
        raise ParameterError(f"{p.name}:{hline} header", ",".join(header),
                             "exactly one of the columns omega_rad_s, period_s")
    missing = [c for c in _REQUIRED if c not in header]
    if missing:
        raise ParameterError(f"{p.name}:{hline} header", ",".join(header),
                             f"to contain the columns {', '.join(missing)}")
    fcol = freq_cols[0]
    col = {c: header.index(c) for c in (fcol, *_REQUIRED)}
    if len(rows) < 2:
        raise ParameterError(f"{p.name}", "no data rows", "at least one data row")

    table: dict[tuple[float, float], dict[int, tuple[complex, int]]] = {}
    for (lineno, _), row in zip(lines[1:], rows[1:]):
        where = f"{p.name}:{lineno}"
        if len(row) < len(header):
            raise ParameterError(f"{where}", ",".join(row), f"{len(header)} columns like the header")

        def num(c: str) -> float:
            s = row[col[c]].strip()
            try:
                v = float(s)
            except ValueError:
                raise ParameterError(f"{where} column {c}", s, "a number") from None
            if not math.isfinite(v):
                raise ParameterError(f"{where} column {c}", s, "a finite number")
            return v

        fv = num(fcol)
        if fv <= 0.0:
            raise ParameterError(f"{where} column {fcol}", fv, "> 0")
        omega = fv if fcol == "omega_rad_s" else _TWO_PI / fv
        heading = num("heading_deg") % 360.0
        amp = num("amplitude")
        if amp < 0.0:
            raise ParameterError(f"{where} column amplitude", amp, ">= 0")
        phase = num("phase_deg")
        name = row[col["dof"]].strip().lower()
        if name not in DOF_NAMES:
            raise ParameterError(f"{where} column dof", name, f"one of {', '.join(DOF_NAMES)}")
        d = DOF_NAMES.index(name)
        if d in ROTATION_DOFS:
            amp = math.radians(amp)
        x = amp * complex(math.cos(math.radians(phase)), math.sin(math.radians(phase)))
        cell = table.setdefault((omega, heading), {})
        if d in cell:
            raise ParameterError(f"{where}", f"{fcol}={fv:.6g}, heading_deg={heading:.6g}, dof={name}",
                                 f"unique (already given on line {cell[d][1]})")
        cell[d] = (x, lineno)

    omegas = sorted({k[0] for k in table})
    headings = sorted({k[1] for k in table})
    first_line = {}  # first data line of each frequency, to point at an incomplete grid
    for (w, _), cell in table.items():
        ln = min(v[1] for v in cell.values())
        first_line[w] = min(first_line.get(w, ln), ln)
    rao = np.empty((len(omegas), len(headings), 6), dtype=complex)
    for i, w in enumerate(omegas):
        fv = w if fcol == "omega_rad_s" else _TWO_PI / w
        for j, h in enumerate(headings):
            cell = table.get((w, h))
            if cell is None:
                raise ParameterError(f"{p.name}:{first_line[w]} column heading_deg", h,
                                     f"given for every frequency (missing at {fcol} = {fv:.6g}, "
                                     f"whose rows start on line {first_line[w]})")
            miss = [DOF_NAMES[d] for d in range(6) if d not in cell]
            if miss:
                ln = min(v[1] for v in cell.values())
                raise ParameterError(f"{p.name}:{ln} column dof", ", ".join(miss),
                                     f"given at {fcol} = {fv:.6g}, heading_deg = {h:.6g} (the rows "
                                     f"from line {ln}): all six DOFs are required")
            for d in range(6):
                rao[i, j, d] = cell[d][0]
    if len(omegas) < 2:
        raise ParameterError(f"{p.name} {fcol}", len(omegas), "at least 2 distinct frequencies")

    beta = np.radians(np.array(headings))
    half = bool(np.all(np.array(headings) <= 180.0))
    if mirror is True and not half:
        raise ParameterError("mirror", True, "used with headings within [0, 180] deg only")
    if (mirror is None and half) or mirror is True:
        beta, rao = mirror_directions(beta, rao, axis=1, dof_axis=2)
    meta = {"source": f"CSV {p.name}", "gravity_m_s2": float(gravity_m_s2),
            "loaded": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            "mirrored_port_starboard": int((mirror is None and half) or bool(mirror))}
    meta.update(dict(attrs or {}))
    return RAOSet(np.array(omegas), beta, rao, meta)
