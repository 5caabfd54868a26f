"""The thesis's reduced Euler-Lagrange model (4.43)-(4.48), in ``q = (z, alpha, beta)``.

Assumptions (the thesis's): actuator forces act vertically (phi_i ~ 90 deg) on
fixed moment arms, legs are massless, the platform is a rigid body of mass
``m`` whose centre of mass sits ``l_o`` above the spherical-joint plane, with
kinetic energy ``K = 1/2 J_x alpha'^2 + 1/2 J_y beta'^2 + 1/2 m v_G^2`` (4.44)
and COM (4.45) ``x_G = l_o cos a sin b, y_G = -l_o sin a, z_G = z + l_o cos a cos b``.

(4.45) is ``l_o Ry(beta) Rx(alpha) e_z``, the opposite order of (4.5): one of
the approximations the rigid model removes (docs/dynamics.md). (4.47) is the
correct Euler-Lagrange result of (4.44)-(4.46) (re-derived symbolically).

In ``M(q) q'' + C(q, q') q' + g(q) = u`` form, with ``q = (z, alpha, beta)``:

``M = [[m, -m l sa cb, -m l ca sb], [., J_x + m l^2, 0], [., 0, J_y + m l^2 ca^2]]``,
``g = (m g, -m g l sa cb, -m g l ca sb)``, ``C`` from the Christoffel symbols
of ``M`` (so ``M' - 2C`` is skew-symmetric), and
``u = B_u F - B_u diag(b) B_u^T q'`` with the moment-arm matrix of (4.43)

``B_u = [[1, 1, 1], [0, -d2, d3], [-d1', d2', d3']]``.

Sign of the alpha moment: ``F3 d3 - F2 d2`` as in the thesis (4.43). A vertical
force F at ``(x, y)`` has the moment ``r x F = (y F, -x F, 0)``; leg 3 sits at
``y = +H sin(theta)``, and with (4.9) a positive alpha lifts the +y side, so F3
drives +alpha. The paper's opposite sign contradicts (4.9).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

#: Only "approximate functions": lets LLVM fuse sin/cos into one sincos call (on this libm the values
#: were bit-identical to plain sin/cos over 1e6 samples; every accuracy test runs with it). No nnan/ninf:
#: the NaN checks must stay.
_FM = {"afn"}

from helideck.dynamics._linalg import solve3
from helideck.dynamics.body import RigidBody
from helideck.errors import check_positive
from helideck.params.records import Geometry

__all__ = ["ReducedParams", "reduced_matrices", "reduced_qdd", "reduced_energy", "NP_REDUCED"]

NP_REDUCED = 13  # m, l_o, J_x, J_y, g, d1', d2, d3, d2', d3', b1, b2, b3


@dataclass(frozen=True)
class ReducedParams:
    """Parameters of the reduced model (thesis Table 5.4 names where they exist)."""

    mass_kg: float
    com_height_m: float
    J_x: float
    J_y: float
    d1p: float
    d2: float
    d3: float
    d2p: float
    d3p: float
    damping_N_s_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    gravity_m_s2: float = 9.80665

    @classmethod
    def from_body(cls, geometry: Geometry, body: RigidBody, damping_N_s_m=(0.0, 0.0, 0.0),
                  gravity_m_s2: float = 9.80665) -> "ReducedParams":
        """Moment arms of the level pose (the thesis's fixed arms, §4.6)."""
        H, th = geometry.base_radius_m, geometry.theta_rad
        return cls(body.mass_kg, body.com_m_P[2], body.inertia_kg_m2[0][0], body.inertia_kg_m2[1][1],
                   d1p=H, d2=H * math.sin(th), d3=H * math.sin(th), d2p=H * math.cos(th), d3p=H * math.cos(th),
                   damping_N_s_m=tuple(damping_N_s_m), gravity_m_s2=gravity_m_s2)

    def __post_init__(self) -> None:
        check_positive("mass_kg", self.mass_kg)
        for n in ("J_x", "J_y", "d1p", "d2", "d3", "d2p", "d3p"):
            check_positive(n, getattr(self, n))
        for i, b in enumerate(self.damping_N_s_m):
            check_positive(f"damping_N_s_m[{i}]", b, strict=False)
        check_positive("gravity_m_s2", self.gravity_m_s2, strict=False)

    def pack(self) -> np.ndarray:
        return np.array([self.mass_kg, self.com_height_m, self.J_x, self.J_y, self.gravity_m_s2, self.d1p, self.d2,
                         self.d3, self.d2p, self.d3p, *self.damping_N_s_m], float)

    @property
    def B_u(self) -> np.ndarray:
        return np.array([[1.0, 1.0, 1.0], [0.0, -self.d2, self.d3], [-self.d1p, self.d2p, self.d3p]])


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def reduced_matrices(p, q, qd, M, C, g):
    """Fill ``M``, ``C`` (Christoffel), ``g`` at ``(q, q')``; ``q = (z, alpha, beta)``."""
    m = p[0]
    l = p[1]
    Jx = p[2]
    Jy = p[3]
    grav = p[4]
    sa = math.sin(q[1])
    ca = math.cos(q[1])
    sb = math.sin(q[2])
    cb = math.cos(q[2])
    M[0, 0] = m
    M[0, 1] = M[1, 0] = -m * l * sa * cb
    M[0, 2] = M[2, 0] = -m * l * ca * sb
    M[1, 1] = Jx + m * l * l
    M[1, 2] = M[2, 1] = 0.0
    M[2, 2] = Jy + m * l * l * ca * ca
    # dM[i] = dM/dq_i  (i = 0: z, 1: alpha, 2: beta)
    dM = np.zeros((3, 3, 3))
    dM[1, 0, 1] = dM[1, 1, 0] = -m * l * ca * cb
    dM[1, 0, 2] = dM[1, 2, 0] = m * l * sa * sb
    dM[1, 2, 2] = -2.0 * m * l * l * ca * sa
    dM[2, 0, 1] = dM[2, 1, 0] = m * l * sa * sb
    dM[2, 0, 2] = dM[2, 2, 0] = -m * l * ca * cb
    for k in range(3):
        for j in range(3):
            acc = 0.0
            for i in range(3):
                acc += 0.5 * (dM[i, k, j] + dM[j, k, i] - dM[k, i, j]) * qd[i]
            C[k, j] = acc
    g[0] = m * grav
    g[1] = -m * grav * l * sa * cb
    g[2] = -m * grav * l * ca * sb


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def reduced_qdd(p, q, qd, F, qdd):
    """``q'' = M^{-1} (B_u (F - b l') - h - g)`` with ``h = C q'`` in closed form; allocation-free.

    ``h = (-m l [ca cb (a'^2 + b'^2) - 2 sa sb a' b'], m l^2 sa ca b'^2, -2 m l^2 sa ca a' b')``,
    the velocity terms of (4.47). Returns the determinant of M.
    """
    m = p[0]
    l = p[1]
    grav = p[4]
    sa = math.sin(q[1])
    ca = math.cos(q[1])
    sb = math.sin(q[2])
    cb = math.cos(q[2])
    zd = qd[0]
    ad = qd[1]
    bd = qd[2]
    m01 = -m * l * sa * cb
    m02 = -m * l * ca * sb
    m11 = p[2] + m * l * l
    m22 = p[3] + m * l * l * ca * ca
    h0 = -m * l * (ca * cb * (ad * ad + bd * bd) - 2.0 * sa * sb * ad * bd)
    h1 = m * l * l * sa * ca * bd * bd
    h2 = -2.0 * m * l * l * sa * ca * ad * bd
    g0 = m * grav
    g1 = -m * grav * l * sa * cb
    g2 = -m * grav * l * ca * sb
    d1p = p[5]
    d2 = p[6]
    d3 = p[7]
    d2p = p[8]
    d3p = p[9]
    # leg rates (B_u^T q') and net leg forces
    f1 = F[0] - p[10] * (zd - d1p * bd)
    f2 = F[1] - p[11] * (zd - d2 * ad + d2p * bd)
    f3 = F[2] - p[12] * (zd + d3 * ad + d3p * bd)
    u0 = f1 + f2 + f3
    u1 = -d2 * f2 + d3 * f3
    u2 = -d1p * f1 + d2p * f2 + d3p * f3
    return solve3(m, m01, m02, m01, m11, 0.0, m02, 0.0, m22, u0 - h0 - g0, u1 - h1 - g1, u2 - h2 - g2, qdd)


def reduced_energy(p: np.ndarray, q: np.ndarray, qd: np.ndarray) -> float:
    """Kinetic + potential energy (4.44), (4.46) [J]."""
    M = np.empty((3, 3))
    C = np.empty((3, 3))
    g = np.empty(3)
    reduced_matrices(p, np.asarray(q, float), np.asarray(qd, float), M, C, g)
    m, l, grav = p[0], p[1], p[4]
    zG = q[0] + l * math.cos(q[1]) * math.cos(q[2])
    return float(0.5 * qd @ M @ qd + m * grav * zG)
