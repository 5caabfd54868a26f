"""Degrees of freedom: Kutzbach-Grubler (4.1)-(4.2) and a numerical cross-check."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np

from helideck.errors import ParameterError
from helideck.kinematics.jacobian import wrench_matrix
from helideck.params.records import Geometry

__all__ = ["Joint", "kutzbach_grubler", "three_rps_joints", "THREE_RPS_LINKS", "numerical_mobility"]


@dataclass(frozen=True)
class Joint:
    name: str
    dof: int


#: Links of a 3-RPS: base, platform, and a cylinder and a rod in each leg (thesis: n = 8).
THREE_RPS_LINKS = 8


def three_rps_joints() -> list[Joint]:
    """The nine joints of a 3-RPS: per leg a revolute (1), a prismatic (1), a spherical (3)."""
    out = []
    for i in range(1, 4):
        out += [Joint(f"R{i}", 1), Joint(f"P{i}", 1), Joint(f"S{i}", 3)]
    return out


def kutzbach_grubler(n_links: int, joints: Sequence[Joint], lam: int = 6) -> int:
    """Mobility ``M = lam (n - j - 1) + sum f_i`` (4.1); ``n`` counts the fixed link.

    The thesis's conference paper prints ``n = 3``; with ``n = 8`` (4.2) gives 3.
    """
    if n_links < 1:
        raise ParameterError("n_links", n_links, ">= 1")
    if lam not in (3, 6):
        raise ParameterError("lam", lam, "3 (planar) or 6 (spatial)")
    return lam * (n_links - len(joints) - 1) + sum(j.dof for j in joints)


def numerical_mobility(geometry: Geometry, pose: np.ndarray, tol: float = 1e-9) -> tuple[int, int]:
    """``(mobility with actuators free, with actuators locked)`` from wrench-matrix ranks.

    Free: ``6 - rank(constraint wrenches)``; locked: ``6 - rank(W)``.
    """
    W = wrench_matrix(geometry, pose, length_scale=geometry.platform_radius_m)
    r_c = int(np.linalg.matrix_rank(W[3:], tol=tol))
    r_all = int(np.linalg.matrix_rank(W, tol=tol))
    return 6 - r_c, 6 - r_all
