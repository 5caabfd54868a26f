"""Frozen parameter records of a 3-RPS helideck mechanism.

All quantities are SI with angles in radians. Records validate themselves when
built and are derived with :func:`dataclasses.replace`; nothing here mutates.

Geometry (thesis eq. 4.3, 4.8; see ``docs/conventions.md``):

* base joint ``A_i = H [cos t_i, sin t_i, 0]`` in frame B, with
  ``t = (0, pi + theta, pi - theta)`` so that ``a_2 = H[-cos th, -sin th, 0]``,
  ``a_3 = H[-cos th, +sin th, 0]`` exactly as (4.8);
* platform joint ``b_i = h [cos t_i, sin t_i, 0]`` in frame P;
* revolute axis at ``A_i``: the horizontal unit vector
  ``u_i = [cos psi_i, sin psi_i, 0]``. Leg ``i`` moves in the plane through
  ``A_i`` normal to ``u_i``;
* in-plane inward direction ``w_i = e_z x u_i``. The leg angle ``phi_i`` of
  (4.13) is measured from ``w_i`` towards ``e_z``:
  ``B_i = A_i + l_i (cos phi_i w_i + sin phi_i e_z)``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from functools import cached_property

import numpy as np

from helideck.errors import ParameterError, check_finite, check_positive

__all__ = ["Orientation", "Geometry", "Limits", "Design"]


class Orientation(str, Enum):
    """How the revolute axes at the base are oriented.

    ``HELIDECK`` is the thesis's design (§4.1): the axes at ``A_2`` and ``A_3``
    are parallel to x, the axis at ``A_1`` is along y. ``RADIAL`` is the
    conventional 3-RPS: every axis is tangent to the base circle, so each leg
    moves in a radial plane through the base centre. ``CUSTOM`` takes explicit
    axis azimuths.
    """

    HELIDECK = "helideck"
    RADIAL = "radial"
    CUSTOM = "custom"


def _leg_azimuths(theta: float) -> tuple[float, float, float]:
    return (0.0, math.pi + theta, math.pi - theta)


def axis_azimuths_for(orientation: Orientation, theta: float) -> tuple[float, float, float]:
    """Revolute-axis azimuths ``psi_i`` [rad] of a named orientation."""
    if orientation is Orientation.HELIDECK:
        # u_1 = +y, u_2 = +x, u_3 = -x  ->  w = e_z x u points inward for all three.
        return (0.5 * math.pi, 0.0, math.pi)
    if orientation is Orientation.RADIAL:
        # tangent axes: u_i = e_z-rotated radial, w_i = -radial (inward).
        return tuple(t + 0.5 * math.pi for t in _leg_azimuths(theta))  # type: ignore[return-value]
    raise ParameterError("orientation", orientation.value, "'helideck' or 'radial' (custom needs azimuths)")


@dataclass(frozen=True)
class Geometry:
    """Joint layout of the 3-RPS mechanism.

    Parameters
    ----------
    base_radius_m : float
        ``H = |C A_i|`` [m], circumradius of the base joints (thesis 4.3).
    platform_radius_m : float
        ``h = |P B_i|`` [m], circumradius of the platform joints.
    theta_rad : float
        ``theta`` of (4.8) [rad]; 60 deg gives equilateral triangles.
    home_height_m : float
        Height of the platform centre above the base plane at the level home
        pose [m] (the thesis's ``p``).
    orientation : Orientation
        Revolute-axis layout; see :class:`Orientation`.
    axis_azimuth_rad : tuple of 3 floats, optional
        Only with ``Orientation.CUSTOM``: ``psi_i`` [rad].
    deck_radius_m : float, optional
        Radius of the usable deck surface around the platform centre [m]; loads
        must lie on it. Default: the platform radius ``h`` (the thesis's 1 m deck).
    """

    base_radius_m: float
    platform_radius_m: float
    home_height_m: float
    theta_rad: float = math.pi / 3.0
    orientation: Orientation = Orientation.HELIDECK
    axis_azimuth_rad: tuple[float, float, float] | None = None
    deck_radius_m: float | None = None

    def __post_init__(self) -> None:
        _set = object.__setattr__
        _set(self, "base_radius_m", check_positive("base_radius_m (H)", self.base_radius_m))
        _set(self, "platform_radius_m", check_positive("platform_radius_m (h)", self.platform_radius_m))
        _set(self, "home_height_m", check_positive("home_height_m (p)", self.home_height_m))
        if self.deck_radius_m is None:
            _set(self, "deck_radius_m", self.platform_radius_m)
        _set(self, "deck_radius_m", check_positive("deck_radius_m", self.deck_radius_m))
        th = check_finite("theta_rad", self.theta_rad)
        _set(self, "theta_rad", th)
        if not (0.0 < th < math.pi / 2.0):
            raise ParameterError("theta_rad", th, "within (0, pi/2) rad so the three joints are distinct")
        if not isinstance(self.orientation, Orientation):
            try:
                object.__setattr__(self, "orientation", Orientation(self.orientation))
            except ValueError:
                raise ParameterError("orientation", self.orientation, "one of helideck, radial, custom") from None
        if self.orientation is Orientation.CUSTOM:
            if self.axis_azimuth_rad is None or len(self.axis_azimuth_rad) != 3:
                raise ParameterError("axis_azimuth_rad", self.axis_azimuth_rad, "three azimuths for a custom orientation")
            _set(self, "axis_azimuth_rad",
                 tuple(check_finite(f"axis_azimuth_rad[{i}]", v) for i, v in enumerate(self.axis_azimuth_rad)))
        elif self.axis_azimuth_rad is not None:
            raise ParameterError("axis_azimuth_rad", self.axis_azimuth_rad, "unset unless orientation = 'custom'")
        # A leg whose plane contains the base centre line of its neighbours is fine,
        # but a leg moving tangentially to its own radius (w_i . a_i = 0) has no
        # inward side; the phi convention needs one.
        w_dot_a = np.einsum("ij,ij->i", self.w_B, self.a_B)
        for i, v in enumerate(w_dot_a):
            if v > -1e-9 * self.base_radius_m:
                raise ParameterError(
                    f"axis_azimuth_rad[{i}]", self.psi[i],
                    "an axis whose in-plane normal w = e_z x u points towards the base centre",
                )

    # -- derived arrays (cached, read-only) -----------------------------------
    @property
    def leg_azimuth_rad(self) -> tuple[float, float, float]:
        """Azimuths ``t_i`` of the joints around the centre [rad]."""
        return _leg_azimuths(self.theta_rad)

    @property
    def psi(self) -> tuple[float, float, float]:
        """Revolute-axis azimuths ``psi_i`` [rad]."""
        if self.orientation is Orientation.CUSTOM:
            assert self.axis_azimuth_rad is not None
            return tuple(float(v) for v in self.axis_azimuth_rad)  # type: ignore[return-value]
        return axis_azimuths_for(self.orientation, self.theta_rad)

    @cached_property
    def a_B(self) -> np.ndarray:
        """Base joint positions ``A_i`` in B, shape (3, 3), row i [m]."""
        t = np.asarray(self.leg_azimuth_rad)
        out = self.base_radius_m * np.stack([np.cos(t), np.sin(t), np.zeros(3)], axis=1)
        out.setflags(write=False)
        return out

    @cached_property
    def b_P(self) -> np.ndarray:
        """Platform joint positions ``b_i`` in P, shape (3, 3) [m]."""
        t = np.asarray(self.leg_azimuth_rad)
        out = self.platform_radius_m * np.stack([np.cos(t), np.sin(t), np.zeros(3)], axis=1)
        out.setflags(write=False)
        return out

    @cached_property
    def u_B(self) -> np.ndarray:
        """Unit revolute axes ``u_i`` in B, shape (3, 3)."""
        psi = np.asarray(self.psi)
        out = np.stack([np.cos(psi), np.sin(psi), np.zeros(3)], axis=1)
        out.setflags(write=False)
        return out

    @cached_property
    def w_B(self) -> np.ndarray:
        """In-plane inward directions ``w_i = e_z x u_i`` in B, shape (3, 3)."""
        u = self.u_B
        out = np.stack([-u[:, 1], u[:, 0], np.zeros(3)], axis=1)
        out.setflags(write=False)
        return out


@dataclass(frozen=True)
class Limits:
    """Mechanical and software limits.

    Parameters
    ----------
    retracted_length_m : float
        Pin-to-pin leg length with the actuator fully retracted [m].
    stroke_m : float
        Physical actuator stroke [m] (LA23: 0.30 m).
    usable_stroke_m : float
        Stroke used for the workspace, centred in the physical stroke [m]
        (the thesis's 0.27 m, §5.3).
    roll_max_rad, pitch_max_rad : float
        Software limits of the platform angles |alpha|, |beta| [rad] (§1.4: 15 deg).
    spherical_cone_max_rad : float or None
        Maximum angle between a leg and the platform normal at the spherical
        joint [rad]; ``None`` for no limit.
    leg_tilt_max_rad : float
        Revolute-joint range: the largest tilt of a leg from vertical in its
        plane, ``|phi_i - pi/2|`` [rad]. Default 30 deg (an assumption: the
        thesis gives none; its legs stay within 11 deg of vertical over the whole
        stroke box). It also fixes the working assembly mode of the FK.
    """

    retracted_length_m: float
    stroke_m: float
    usable_stroke_m: float
    roll_max_rad: float = math.radians(15.0)
    pitch_max_rad: float = math.radians(15.0)
    spherical_cone_max_rad: float | None = None
    leg_tilt_max_rad: float = math.radians(30.0)

    def __post_init__(self) -> None:
        _set = object.__setattr__
        for name in ("retracted_length_m", "stroke_m", "usable_stroke_m"):
            _set(self, name, check_positive(name, getattr(self, name)))
        v = check_positive("leg_tilt_max_rad", self.leg_tilt_max_rad)
        if v >= math.pi / 2:
            raise ParameterError("leg_tilt_max_rad", v, "< pi/2 rad")
        _set(self, "leg_tilt_max_rad", v)
        if self.usable_stroke_m > self.stroke_m:
            raise ParameterError("usable_stroke_m", self.usable_stroke_m, f"<= stroke_m = {self.stroke_m:.6g} m")
        for name in ("roll_max_rad", "pitch_max_rad"):
            v = check_positive(name, getattr(self, name))
            if v >= math.pi / 2:
                raise ParameterError(name, v, "< pi/2 rad")
            _set(self, name, v)
        if self.spherical_cone_max_rad is not None:
            v = check_positive("spherical_cone_max_rad", self.spherical_cone_max_rad)
            if v >= math.pi:
                raise ParameterError("spherical_cone_max_rad", v, "< pi rad")
            _set(self, "spherical_cone_max_rad", v)

    @property
    def leg_min_m(self) -> float:
        """Shortest leg length the actuator can reach [m]."""
        return self.retracted_length_m

    @property
    def leg_max_m(self) -> float:
        """Longest leg length the actuator can reach [m]."""
        return self.retracted_length_m + self.stroke_m

    @property
    def mid_stroke_length_m(self) -> float:
        """Leg length at mid-stroke [m]."""
        return self.retracted_length_m + 0.5 * self.stroke_m

    def leg_range_m(self, stroke_m: float | None = None) -> tuple[float, float]:
        """``(l_min, l_max)`` of a stroke centred in the physical stroke [m].

        ``stroke_m=None`` gives the physical range.
        """
        if stroke_m is None:
            return self.leg_min_m, self.leg_max_m
        s = check_positive("stroke_m", stroke_m)
        if s > self.stroke_m + 1e-12:
            raise ParameterError("stroke_m", s, f"<= physical stroke {self.stroke_m:.6g} m")
        mid = self.mid_stroke_length_m
        return mid - 0.5 * s, mid + 0.5 * s


@dataclass(frozen=True)
class Design:
    """A complete mechanism design: geometry, limits and provenance."""

    name: str
    geometry: Geometry
    limits: Limits
    description: str = ""
    source: str = ""
    gravity_m_s2: float = 9.80665

    def __post_init__(self) -> None:
        if not self.name or not isinstance(self.name, str):
            raise ParameterError("name", self.name, "a non-empty string")
        object.__setattr__(self, "gravity_m_s2", check_positive("gravity_m_s2", self.gravity_m_s2))
        # Whether the home pose lies inside the stroke needs the kinematics
        # (layer 2): see helideck.kinematics.check_design, which every loader calls.
