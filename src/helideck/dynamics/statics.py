"""Static actuator forces through the exact Jacobian (thesis §4.5-4.6 generalised).

Sign convention: ``F_i > 0`` is compression -- leg i pushes the platform away
from the base along ``s_i`` (from ``A_i`` to ``B_i``). ``lambda_i`` is the
constraint force the revolute joint of leg i transmits along ``u_i``.

Two independent routes are implemented and tested against each other:

* the 6x6 wrench balance ``W^T [F; lambda] + w_ext = 0`` (gives the
  constraint reactions too);
* virtual work on the 3-DOF model, ``J_inv^T F + Q = 0`` with
  ``Q = (T S_q)^T w_ext``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
from numpy.typing import ArrayLike

from helideck.errors import ParameterError, SingularityError, check_finite, check_positive
from helideck.kinematics.jacobian import jacobians, leg_state
from helideck.params.records import Geometry

__all__ = [
    "PointLoad", "StaticsResult", "external_wrench", "actuator_forces", "actuator_forces_virtual_work",
    "payload_forces", "thesis_reactions",
]


@dataclass(frozen=True)
class PointLoad:
    """A force applied at a point fixed to the platform.

    Parameters
    ----------
    force_N_B : array (3,)
        Force in the base frame B [N].
    point_m_P : array (3,)
        Application point in the platform frame P [m].
    """

    force_N_B: np.ndarray
    point_m_P: np.ndarray

    def __post_init__(self) -> None:
        f = np.asarray(self.force_N_B, float).reshape(3)
        p = np.asarray(self.point_m_P, float).reshape(3)
        if not (np.all(np.isfinite(f)) and np.all(np.isfinite(p))):
            raise ParameterError("PointLoad", (f.tolist(), p.tolist()), "finite force and point")
        object.__setattr__(self, "force_N_B", f)
        object.__setattr__(self, "point_m_P", p)


@dataclass(frozen=True)
class StaticsResult:
    forces_N: np.ndarray  # (3,) actuator forces, + = compression
    constraint_N: np.ndarray  # (3,) revolute-joint reactions along u_i
    wrench_ext: np.ndarray  # (6,) applied wrench about the platform centre, in B
    condition: float  # condition number of the scaled wrench matrix


def external_wrench(R: np.ndarray, loads: Sequence[PointLoad]) -> np.ndarray:
    """Resultant ``[f, m]`` of point loads about the platform centre, in B."""
    w = np.zeros(6)
    for ld in loads:
        r = R @ ld.point_m_P
        w[:3] += ld.force_N_B
        w[3:] += np.cross(r, ld.force_N_B)
    return w


def actuator_forces(geometry: Geometry, pose: ArrayLike, loads: Sequence[PointLoad]) -> StaticsResult:
    """Actuator and constraint forces that hold ``loads`` at ``pose``.

    Raises
    ------
    SingularityError
        If the wrench matrix is singular (condition number > 1e12).
    """
    X = np.asarray(pose, float).reshape(6)
    st = leg_state(geometry, X)
    jac = jacobians(geometry, X)
    w = external_wrench(st.R, loads)
    Ws = jac.W.copy()
    Ws[:, 3:] /= geometry.platform_radius_m
    cond = float(np.linalg.cond(Ws))
    if not np.isfinite(cond) or cond > 1e12:
        raise SingularityError(f"wrench matrix singular at pose {np.round(X, 6).tolist()} (cond {cond:.3g})")
    sol = -np.linalg.solve(jac.W.T, w)
    return StaticsResult(forces_N=sol[:3], constraint_N=sol[3:], wrench_ext=w, condition=cond)


def actuator_forces_virtual_work(geometry: Geometry, pose: ArrayLike, loads: Sequence[PointLoad]) -> np.ndarray:
    """Same forces by virtual work on the 3-DOF model (second method)."""
    X = np.asarray(pose, float).reshape(6)
    st = leg_state(geometry, X)
    jac = jacobians(geometry, X)
    w = external_wrench(st.R, loads)
    Q = (jac.T @ jac.S_q).T @ w
    return -np.linalg.solve(jac.J_inv.T, Q)


def payload_forces(
    geometry: Geometry,
    pose: ArrayLike,
    mass_kg: float,
    point_m_P: ArrayLike = (0.0, 0.0, 0.0),
    gravity_m_s2: float = 9.80665,
) -> StaticsResult:
    """Actuator forces for a mass at a point of the platform (weight along -z of B)."""
    m = check_positive("mass_kg", mass_kg)
    g = check_positive("gravity_m_s2", gravity_m_s2)
    p = np.asarray(point_m_P, float).reshape(3)
    for i, v in enumerate(p):
        check_finite(f"point_m_P[{i}]", v)
    return actuator_forces(geometry, pose, [PointLoad(np.array([0.0, 0.0, -m * g]), p)])


def thesis_reactions(w_N: float, d1p: float, d2p: float, d2: float = 1.0, d3: float = 1.0) -> np.ndarray:
    """The thesis's level-platform reactions (4.30)-(4.38).

    ``F2 = w d1' / (2 (d1' + d2'))`` (4.37), ``F3 = F2 d2 / d3`` (4.38),
    ``F1 = w - 2 F2`` (4.36). Valid for a centred load on a level platform with
    vertical legs, ``d2' = d3'``.
    """
    w = check_positive("w_N", w_N)
    d1p = check_positive("d1'", d1p)
    d2p = check_positive("d2'", d2p)
    F2 = w * d1p / (2.0 * (d1p + d2p))
    F3 = F2 * d2 / d3
    F1 = w - 2.0 * F2
    return np.array([F1, F2, F3])
