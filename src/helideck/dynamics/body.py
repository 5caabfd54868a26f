"""Mass properties of the moving platform with its payload (thesis §4.8, Table 5.4).

All in the platform frame P: the centre of mass ``com_m_P`` relative to the
platform centre (the centroid of the spherical joints) and the inertia tensor
about the centre of mass. The thesis's reduced model uses only the mass, the
COM height ``l_o = com_m_P[2]`` and ``J_x, J_y`` (4.44)-(4.45).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from helideck.errors import ParameterError, check_finite, check_positive

__all__ = ["RigidBody", "LegInertia", "disc", "combine"]


@dataclass(frozen=True)
class RigidBody:
    """A rigid body fixed to the platform.

    Parameters
    ----------
    mass_kg : float
    com_m_P : (3,) centre of mass in P [m]
    inertia_kg_m2 : (3, 3) inertia about the centre of mass, P axes [kg m^2]
    """

    mass_kg: float
    com_m_P: tuple[float, float, float] = (0.0, 0.0, 0.0)
    inertia_kg_m2: tuple[tuple[float, float, float], ...] = field(
        default=((0.0, 0.0, 0.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)))
    name: str = "body"

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass_kg", check_positive("mass_kg", self.mass_kg))
        c = tuple(check_finite(f"com_m_P[{i}]", v) for i, v in enumerate(self.com_m_P))
        if len(c) != 3:
            raise ParameterError("com_m_P", self.com_m_P, "three coordinates")
        object.__setattr__(self, "com_m_P", c)
        I = np.asarray(self.inertia_kg_m2, float)
        if I.shape != (3, 3) or not np.all(np.isfinite(I)):
            raise ParameterError("inertia_kg_m2", self.inertia_kg_m2, "a finite 3x3 matrix")
        if not np.allclose(I, I.T, atol=1e-12 * max(1.0, np.abs(I).max())):
            raise ParameterError("inertia_kg_m2", I.tolist(), "symmetric")
        ev = np.linalg.eigvalsh(I)
        if ev.min() < -1e-12 * max(1.0, ev.max()):
            raise ParameterError("inertia_kg_m2", ev.tolist(), "positive semi-definite (eigenvalues >= 0)")
        # triangle inequality of principal moments (a physical body)
        if ev.max() > ev.sum() - ev.max() + 1e-9 * max(1.0, ev.max()):
            raise ParameterError("inertia_kg_m2", ev.tolist(), "principal moments obeying I1 <= I2 + I3")
        object.__setattr__(self, "inertia_kg_m2", tuple(tuple(float(v) for v in r) for r in I))

    @property
    def I_c(self) -> np.ndarray:
        return np.array(self.inertia_kg_m2, float)

    @property
    def c(self) -> np.ndarray:
        return np.array(self.com_m_P, float)

    def with_mass(self, mass_kg: float) -> "RigidBody":
        """Same shape, scaled density."""
        k = check_positive("mass_kg", mass_kg) / self.mass_kg
        return RigidBody(mass_kg, self.com_m_P, tuple(tuple(k * v for v in r) for r in self.inertia_kg_m2),
                         self.name)


def disc(mass_kg: float, radius_m: float, thickness_m: float, *, com_height_m: float | None = None,
         name: str = "disc") -> RigidBody:
    """A solid disc of the platform, COM at ``com_height_m`` above the joint plane (default t/2)."""
    m = check_positive("mass_kg", mass_kg)
    r = check_positive("radius_m", radius_m)
    t = check_positive("thickness_m", thickness_m)
    Ixx = m * (3 * r * r + t * t) / 12.0
    Izz = 0.5 * m * r * r
    zc = 0.5 * t if com_height_m is None else check_finite("com_height_m", com_height_m)
    return RigidBody(m, (0.0, 0.0, zc), ((Ixx, 0, 0), (0, Ixx, 0), (0, 0, Izz)), name)


def combine(*bodies: RigidBody, name: str = "combined") -> RigidBody:
    """One rigid body equivalent to several (parallel-axis theorem)."""
    if not bodies:
        raise ParameterError("bodies", (), "at least one body")
    m = sum(b.mass_kg for b in bodies)
    c = sum(b.mass_kg * b.c for b in bodies) / m
    I = np.zeros((3, 3))
    for b in bodies:
        d = b.c - c
        I += b.I_c + b.mass_kg * (d @ d * np.eye(3) - np.outer(d, d))
    return RigidBody(m, tuple(c), tuple(map(tuple, I)), name)


@dataclass(frozen=True)
class LegInertia:
    """Optional leg inertia for the rigid model (massless legs: all zero).

    Parameters
    ----------
    rod_mass_kg : float
        Piston-rod mass lumped at the spherical joint B_i (moves with the platform).
    housing_inertia_kg_m2 : float
        Inertia of the cylinder housing about its revolute axis at A_i [kg m^2].
    housing_mass_kg, housing_com_m : float
        Housing mass and the distance of its COM from A_i along the leg (for gravity).
    """

    rod_mass_kg: float = 0.0
    housing_inertia_kg_m2: float = 0.0
    housing_mass_kg: float = 0.0
    housing_com_m: float = 0.0

    def __post_init__(self) -> None:
        for n in ("rod_mass_kg", "housing_inertia_kg_m2", "housing_mass_kg", "housing_com_m"):
            object.__setattr__(self, n, check_positive(n, getattr(self, n), strict=False))
        if self.housing_mass_kg > 0 and self.housing_inertia_kg_m2 < self.housing_mass_kg * self.housing_com_m**2:
            raise ParameterError("housing_inertia_kg_m2", self.housing_inertia_kg_m2,
                                 f">= housing_mass_kg * housing_com_m^2 = "
                                 f"{self.housing_mass_kg * self.housing_com_m ** 2:.6g} (inertia about A_i)")

    @property
    def massless(self) -> bool:
        return self.rod_mass_kg == 0 and self.housing_inertia_kg_m2 == 0 and self.housing_mass_kg == 0


_ = math
