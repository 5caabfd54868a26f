"""Helicopter landing-gear loads and tyre contact patches (thesis §4.7).

Assumptions, stated once:

* the deck (platform top) is rigid and the tyres are equally stiff, so the
  normal tyre loads vary linearly over the contact plane (the least-squares
  distribution of a statically indeterminate four-point support);
* the in-plane share of the weight on an inclined deck is carried by tyre
  friction, equally by every tyre, plus the least-norm tangential pattern
  that balances the yaw moment (so the helicopter is in full equilibrium);
* the contact patch is the "1.6 ellipse" of US Army Corps of Engineers
  report S-77-1 as quoted by the thesis (4.41)-(4.42): major axis = 1.6 x
  minor axis, area = load / inflation pressure (4.40).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from helideck.dynamics.statics import PointLoad, StaticsResult, actuator_forces
from helideck.errors import ParameterError, check_finite, check_positive
from helideck.kinematics.rotations import rpy_to_matrix
from helideck.params.records import Geometry

__all__ = ["PSI_PA", "LBF_N", "IN_M", "Helicopter", "ContactPatch", "contact_patch", "GearLoads", "gear_loads"]

PSI_PA = 6894.757293168361  # 1 psi [Pa]
LBF_N = 4.4482216152605  # 1 lbf [N]
IN_M = 0.0254  # 1 in [m]

#: Minor-axis factor of the 1.6 ellipse: area = (pi/4)(1.6 b) b  =>  b = sqrt(A / (0.4 pi)).
ELLIPSE_MINOR_FACTOR = 1.0 / math.sqrt(0.4 * math.pi)  # 0.8921
#: The rounded factor the thesis uses in (4.41).
THESIS_MINOR_FACTOR = 0.894


@dataclass(frozen=True)
class Helicopter:
    """A helicopter on a four-tyre gear, in its own body frame H (x forward, y left, z up).

    Parameters
    ----------
    mass_kg : float
    wheelbase_m : float
        Longitudinal distance between the front and rear tyre pairs [m].
    track_m : float
        Lateral distance between left and right tyres [m].
    cg_m_H : array (3,)
        Centre of gravity relative to the gear centre on the contact plane [m].
    tyre_pressure_Pa : float
        Inflation pressure [Pa].
    """

    name: str
    mass_kg: float
    wheelbase_m: float
    track_m: float
    cg_m_H: tuple[float, float, float] = (0.0, 0.0, 1.0)
    tyre_pressure_Pa: float = 68.0 * PSI_PA

    def __post_init__(self) -> None:
        check_positive("mass_kg", self.mass_kg)
        check_positive("wheelbase_m", self.wheelbase_m)
        check_positive("track_m", self.track_m)
        check_positive("tyre_pressure_Pa", self.tyre_pressure_Pa)
        if len(self.cg_m_H) != 3:
            raise ParameterError("cg_m_H", self.cg_m_H, "three coordinates")
        for i, v in enumerate(self.cg_m_H):
            check_finite(f"cg_m_H[{i}]", v)
        if self.cg_m_H[2] < 0:
            raise ParameterError("cg_m_H[2]", self.cg_m_H[2], ">= 0 m (CG above the contact plane)")

    @classmethod
    def panther(cls, mass_kg: float = 4300.0) -> "Helicopter":
        """Eurocopter AS565 Panther (thesis Table 3.3, 4.1, §4.7, §4.11.1).

        The thesis gives the gear as 3.64 m "seen from the side" and 1.90 m
        "seen from the front" (§4.11.1): wheelbase 3.64 m, track 1.90 m.
        Tyres 15x6.0-6 at 68 psi (Fig. 4.11). CG height 1.2 m is an assumption.
        """
        return cls("AS565 Panther", mass_kg, wheelbase_m=3.64, track_m=1.90, cg_m_H=(0.0, 0.0, 1.2))

    def scaled(self, length_factor: float, mass_kg: float) -> "Helicopter":
        """A geometrically scaled mock-up with a given mass (same tyre pressure)."""
        k = check_positive("length_factor", length_factor)
        return Helicopter(
            f"{self.name} x{k:.3g}", mass_kg, self.wheelbase_m * k, self.track_m * k,
            tuple(c * k for c in self.cg_m_H), self.tyre_pressure_Pa,
        )

    @property
    def tyre_points_m_H(self) -> np.ndarray:
        """Tyre contact points in H, rows FL, FR, RL, RR [m]."""
        a, b = 0.5 * self.wheelbase_m, 0.5 * self.track_m
        return np.array([[a, b, 0.0], [a, -b, 0.0], [-a, b, 0.0], [-a, -b, 0.0]])


@dataclass(frozen=True)
class ContactPatch:
    area_m2: float
    minor_axis_m: float
    major_axis_m: float

    @property
    def area_in2(self) -> float:
        return self.area_m2 / IN_M**2

    @property
    def minor_axis_in(self) -> float:
        return self.minor_axis_m / IN_M

    @property
    def major_axis_in(self) -> float:
        return self.major_axis_m / IN_M


def contact_patch(load_N: float, pressure_Pa: float, *, minor_factor: float = ELLIPSE_MINOR_FACTOR) -> ContactPatch:
    """Tyre contact patch (4.40)-(4.42): ``A = N / p``, 1.6 ellipse.

    ``minor_factor=THESIS_MINOR_FACTOR`` reproduces the thesis's rounding.
    """
    n = check_positive("load_N", load_N)
    p = check_positive("pressure_Pa", pressure_Pa)
    area = n / p
    minor = minor_factor * math.sqrt(area)
    return ContactPatch(area_m2=area, minor_axis_m=minor, major_axis_m=1.6 * minor)


@dataclass(frozen=True)
class GearLoads:
    """Loads of a parked helicopter on the deck."""

    normal_N: np.ndarray  # (4,) tyre normal loads, rows as Helicopter.tyre_points_m_H
    tangential_N_P: np.ndarray  # (4, 3) friction force on each tyre, in P
    points_m_P: np.ndarray  # (4, 3) contact points in P
    statics: StaticsResult  # actuator forces
    patches: tuple[ContactPatch, ...]
    lift_off: bool  # a tyre would need a negative normal load


def gear_loads(
    geometry: Geometry,
    pose: ArrayLike,
    heli: Helicopter,
    position_m_P: ArrayLike = (0.0, 0.0),
    heading_rad: float = 0.0,
    *,
    deck_height_m: float = 0.0,
    gravity_m_s2: float = 9.80665,
) -> GearLoads:
    """Tyre and actuator loads of a helicopter parked at ``position_m_P`` on the deck.

    Parameters
    ----------
    pose : array (6,)
        Platform pose ``[x, y, z, alpha, beta, gamma]``.
    position_m_P : (x, y)
        Gear centre on the deck, platform frame [m].
    heading_rad : float
        Helicopter heading about the platform normal [rad].
    deck_height_m : float
        Height of the deck surface above the spherical-joint plane [m].
    """
    X = np.asarray(pose, float).reshape(6)
    pos = np.asarray(position_m_P, float).reshape(2)
    for i, v in enumerate(pos):
        check_finite(f"position_m_P[{i}]", v)
    psi = check_finite("heading_rad", heading_rad)
    g = check_positive("gravity_m_s2", gravity_m_s2)
    R_BP = rpy_to_matrix(X[3], X[4], X[5])
    c, s = math.cos(psi), math.sin(psi)
    R_PH = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    origin_P = np.array([pos[0], pos[1], deck_height_m])
    rho = heli.tyre_points_m_H  # in H, on the contact plane
    pts_xy = origin_P[:2] + rho[:, :2] @ R_PH[:2, :2].T
    r_deck = geometry.deck_radius_m
    for name, pt in zip(("FL", "FR", "RL", "RR"), pts_xy):
        if math.hypot(pt[0], pt[1]) > r_deck * (1 + 1e-12):
            raise ParameterError(f"tyre {name} position", f"({pt[0]:.4g}, {pt[1]:.4g}) m",
                                 f"on the deck, within {r_deck:.6g} m of its centre")
    weight_H = (R_BP @ R_PH).T @ np.array([0.0, 0.0, -heli.mass_kg * g])
    M_H = np.cross(np.asarray(heli.cg_m_H, float), weight_H)
    # N_j = a + b x_j + c y_j with sum N = -W_z, sum y N = -M_x, sum x N = M_y
    xj, yj = rho[:, 0], rho[:, 1]
    Phi = np.stack([np.ones(4), xj, yj], axis=1)  # (4, 3)
    Aeq = np.stack([np.ones(4), yj, xj])  # rows: force, x-moment, y-moment
    rhs = np.array([-weight_H[2], -M_H[0], M_H[1]])
    coef = np.linalg.solve(Aeq @ Phi, rhs)
    N = Phi @ coef
    # friction: equal shares of the in-plane weight, plus the least-norm tangential
    # pattern k (e_z x rho_j) that balances the yaw moment
    T_H = np.tile(-np.array([weight_H[0], weight_H[1], 0.0]) / 4.0, (4, 1))
    ez_x_rho = np.stack([-rho[:, 1], rho[:, 0], np.zeros(4)], axis=1)
    yaw = np.cross(rho, T_H).sum(axis=0)[2] + M_H[2]
    T_H = T_H - (yaw / np.sum(rho[:, :2] ** 2)) * ez_x_rho
    pts_P = origin_P + rho @ R_PH.T
    loads = []
    for j in range(4):
        f_on_tyre_H = N[j] * np.array([0.0, 0.0, 1.0]) + T_H[j]
        loads.append(PointLoad(-(R_BP @ R_PH @ f_on_tyre_H), pts_P[j]))
    st = actuator_forces(geometry, X, loads)
    patches = tuple(contact_patch(max(n, 1e-9), heli.tyre_pressure_Pa) for n in N)
    return GearLoads(
        normal_N=N, tangential_N_P=T_H @ R_PH.T, points_m_P=pts_P, statics=st, patches=patches,
        lift_off=bool(np.any(N < 0.0)),
    )
