"""Exact rigid-body dynamics of the platform on the exact 3-RPS kinematics.

State: the independent coordinates ``q = (z, alpha, beta)`` and their rates.
At every evaluation the parasitic coordinates ``(x, y, gamma)`` come from the
closed-form exact IK, so the joint constraints hold exactly (no drift, no
Baumgarte terms). With the twist ``t = (v, omega)`` of P in B:

* ``t = A q'`` with ``A = T S``: ``S`` stacks the identity (independent rows)
  and ``D = -K_cd^{-1} K_cq`` (parasitic rows, ``helideck.kinematics.jacobian``),
  ``T = blockdiag(I, E(alpha, beta))``;
* ``t' = A q'' + c``: ``c`` is the acceleration at ``q'' = 0``, from the
  differentiated constraints ``u_i . (v' + omega' x r_i + omega x (omega x r_i)) = 0``;
* Newton-Euler about P: ``M6 t' + b6 = W_a^T F + w_g + W_c^T lambda`` with
  ``M6 = [[m I, -m [rho]x], [m [rho]x, I_P]]``, ``b6 = (m w x (w x rho), w x I_P w)``;
* projecting on the admissible motions (``A^T W_c^T = 0``) removes lambda:

``(A^T M6 A + sum I_h J_phi^T J_phi) q'' = A^T (W_a^T (F - b l') + w_g - M6 c - b6) - sum I_h J_phi^T psi + Q_h``,

where the optional leg terms model each cylinder housing as a body rotating
about its revolute axis (inertia ``I_h`` about ``A_i``, mass ``m_h`` at ``d_h``
along the leg): ``phi'_i = (u_i x s_i) . B'_i / l_i = J_phi q' + ...``. The piston
rods are lumped at ``B_i`` into the platform body (``helideck.dynamics.body.combine``).
Actuator forces act along the legs (``F > 0`` pushes); ``b`` is viscous damping
along the legs. ``g_B`` is the gravitational acceleration in B (later: minus the
base acceleration for a moving ship).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from numba import njit

#: Only "approximate functions": lets LLVM fuse sin/cos into one sincos call (on this libm the values
#: were bit-identical to plain sin/cos over 1e6 samples; every accuracy test runs with it). No nnan/ninf:
#: the NaN checks must stay.
_FM = {"afn"}

from helideck.dynamics._linalg import solve3, solve3o
from helideck.dynamics.body import LegInertia, RigidBody, combine
from helideck.errors import check_positive
from helideck.kinematics._kernels import OK, ik_one
from helideck.params.records import Geometry

__all__ = ["RigidParams", "rigid_qdd", "rigid_accel", "rigid_energy", "rigid_state", "NP_RIGID", "NW_RIGID"]

NP_RIGID = 16  # m, c(3), I_c (xx, xy, xz, yy, yz, zz), I_h, m_h, d_h, b(3)
NW_RIGID = 176  # work buffer size


@dataclass(frozen=True)
class RigidParams:
    """Platform (+ payload) body, leg inertia and damping for :func:`rigid_qdd`."""

    body: RigidBody
    legs: LegInertia = field(default_factory=LegInertia)
    damping_N_s_m: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for i, b in enumerate(self.damping_N_s_m):
            check_positive(f"damping_N_s_m[{i}]", b, strict=False)

    def total_body(self, geometry: Geometry) -> RigidBody:
        """Platform body plus the rod masses lumped at the spherical joints."""
        if self.legs.rod_mass_kg == 0.0:
            return self.body
        rods = [RigidBody(self.legs.rod_mass_kg, tuple(b), name=f"rod{i + 1}") for i, b in enumerate(geometry.b_P)]
        return combine(self.body, *rods, name=self.body.name + "+rods")

    def pack(self, geometry: Geometry) -> np.ndarray:
        b = self.total_body(geometry)
        I = b.I_c
        return np.array([b.mass_kg, *b.c, I[0, 0], I[0, 1], I[0, 2], I[1, 1], I[1, 2], I[2, 2],
                         self.legs.housing_inertia_kg_m2, self.legs.housing_mass_kg, self.legs.housing_com_m,
                         *self.damping_N_s_m], float)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def rigid_state(G, rp, q, qd, g_B, wk, pose, lengths, ldot):
    """Kinematic quantities of a state, stored in ``wk``; returns False if the IK fails.

    ``wk`` layout: R 0:9, r_i 9:18, s_i 18:27, E 27:36, D 36:45, A (6x3) 45:63,
    omega 63:66, theta' 66:69, v 69:72, c (6) 72:78, B'_i 78:87; temporaries 87:174.
    """
    if ik_one(G, q[0], q[1], q[2], pose, lengths) != OK:
        return False
    al = pose[3]
    be = pose[4]
    ga = pose[5]
    ca = math.cos(al)
    sa = math.sin(al)
    cb = math.cos(be)
    sb = math.sin(be)
    cg = math.cos(ga)
    sg = math.sin(ga)
    wk[0 + (0)] = cb * cg
    wk[0 + (1)] = -cb * sg
    wk[0 + (2)] = sb
    wk[0 + (3)] = sa * sb * cg + ca * sg
    wk[0 + (4)] = -sa * sb * sg + ca * cg
    wk[0 + (5)] = -sa * cb
    wk[0 + (6)] = -ca * sb * cg + sa * sg
    wk[0 + (7)] = ca * sb * sg + sa * cg
    wk[0 + (8)] = ca * cb
    for i in range(3):
        bx = G[3 + i, 0]
        by = G[3 + i, 1]
        rx = wk[0 + (0)] * bx + wk[0 + (1)] * by
        ry = wk[0 + (3)] * bx + wk[0 + (4)] * by
        rz = wk[0 + (6)] * bx + wk[0 + (7)] * by
        wk[9 + (3 * i)] = rx
        wk[9 + (3 * i + 1)] = ry
        wk[9 + (3 * i + 2)] = rz
        Lx = pose[0] + rx - G[i, 0]
        Ly = pose[1] + ry - G[i, 1]
        Lz = pose[2] + rz - G[i, 2]
        li = lengths[i]
        wk[18 + (3 * i)] = Lx / li
        wk[18 + (3 * i + 1)] = Ly / li
        wk[18 + (3 * i + 2)] = Lz / li
    # E: columns e_x, Rx(a) e_y, Rx(a) Ry(b) e_z (row-major)
    wk[27 + (0)] = 1.0
    wk[27 + (1)] = 0.0
    wk[27 + (2)] = sb
    wk[27 + (3)] = 0.0
    wk[27 + (4)] = ca
    wk[27 + (5)] = -sa * cb
    wk[27 + (6)] = 0.0
    wk[27 + (7)] = sa
    wk[27 + (8)] = ca * cb
    # constraint rows K_c = [u, (r x u)^T E]; split into q = (z, a, b) and d = (x, y, g) columns
    for i in range(3):
        ux = G[6 + i, 0]
        uy = G[6 + i, 1]
        mx, my, mz = _cross(wk[9 + (3 * i)], wk[9 + (3 * i + 1)], wk[9 + (3 * i + 2)], ux, uy, 0.0)
        me0 = mx * wk[27 + (0)] + my * wk[27 + (3)] + mz * wk[27 + (6)]
        me1 = mx * wk[27 + (1)] + my * wk[27 + (4)] + mz * wk[27 + (7)]
        me2 = mx * wk[27 + (2)] + my * wk[27 + (5)] + mz * wk[27 + (8)]
        wk[87 + 3 * (i) + (0)] = ux
        wk[87 + 3 * (i) + (1)] = uy
        wk[87 + 3 * (i) + (2)] = me2
        wk[96 + 3 * (i) + (0)] = 0.0
        wk[96 + 3 * (i) + (1)] = me0
        wk[96 + 3 * (i) + (2)] = me1
    for j in range(3):
        det = solve3o(wk[87 + 3 * (0) + (0)], wk[87 + 3 * (0) + (1)], wk[87 + 3 * (0) + (2)], wk[87 + 3 * (1) + (0)], wk[87 + 3 * (1) + (1)], wk[87 + 3 * (1) + (2)], wk[87 + 3 * (2) + (0)], wk[87 + 3 * (2) + (1)],
                     wk[87 + 3 * (2) + (2)], -wk[96 + 3 * (0) + (j)], -wk[96 + 3 * (1) + (j)], -wk[96 + 3 * (2) + (j)], wk, 105)
        if det == 0.0:
            return False
        wk[36 + (j)] = wk[105 + (0)]
        wk[36 + (3 + j)] = wk[105 + (1)]
        wk[36 + (6 + j)] = wk[105 + (2)]
    # A = T S (6x3), q = (z, a, b)
    for j in range(3):
        wk[45 + (0 * 3 + j)] = wk[36 + (0 * 3 + j)]
        wk[45 + (1 * 3 + j)] = wk[36 + (1 * 3 + j)]
        wk[45 + (2 * 3 + j)] = 1.0 if j == 0 else 0.0
        ea = 1.0 if j == 1 else 0.0
        eb = 1.0 if j == 2 else 0.0
        dg = wk[36 + (2 * 3 + j)]
        for k in range(3):
            wk[45 + ((3 + k) * 3 + j)] = wk[27 + (k * 3 + 0)] * ea + wk[27 + (k * 3 + 1)] * eb + wk[27 + (k * 3 + 2)] * dg
    for k in range(3):
        wk[63 + (k)] = wk[45 + ((3 + k) * 3)] * qd[0] + wk[45 + ((3 + k) * 3 + 1)] * qd[1] + wk[45 + ((3 + k) * 3 + 2)] * qd[2]
        wk[69 + (k)] = wk[45 + (k * 3)] * qd[0] + wk[45 + (k * 3 + 1)] * qd[1] + wk[45 + (k * 3 + 2)] * qd[2]
    wk[66 + (0)] = qd[1]
    wk[66 + (1)] = qd[2]
    wk[66 + (2)] = wk[36 + (6)] * qd[0] + wk[36 + (7)] * qd[1] + wk[36 + (8)] * qd[2]
    # E' theta'
    ad = wk[66 + (0)]
    bd = wk[66 + (1)]
    gd = wk[66 + (2)]
    edx = cb * bd * gd
    edy = -sa * ad * bd + (-ca * cb * ad + sa * sb * bd) * gd
    edz = ca * ad * bd + (-sa * cb * ad - ca * sb * bd) * gd
    # velocity-product acceleration: K_cd X''_d0 = -((r x u) . E' theta' + u . (w x (w x r)))
    rhs0 = 0.0
    rhs1 = 0.0
    rhs2 = 0.0
    for i in range(3):
        ux = G[6 + i, 0]
        uy = G[6 + i, 1]
        rx = wk[9 + (3 * i)]
        ry = wk[9 + (3 * i + 1)]
        rz = wk[9 + (3 * i + 2)]
        mx, my, mz = _cross(rx, ry, rz, ux, uy, 0.0)
        wrx, wry, wrz = _cross(wk[63 + (0)], wk[63 + (1)], wk[63 + (2)], rx, ry, rz)
        wwx, wwy, wwz = _cross(wk[63 + (0)], wk[63 + (1)], wk[63 + (2)], wrx, wry, wrz)
        val = -(mx * edx + my * edy + mz * edz + ux * wwx + uy * wwy)
        if i == 0:
            rhs0 = val
        elif i == 1:
            rhs1 = val
        else:
            rhs2 = val
        wk[78 + 3 * i + (0)] = wk[69 + (0)] + wrx
        wk[78 + 3 * i + (1)] = wk[69 + (1)] + wry
        wk[78 + 3 * i + (2)] = wk[69 + (2)] + wrz
        ldot[i] = wk[18 + (3 * i)] * wk[78 + 3 * i + (0)] + wk[18 + (3 * i + 1)] * wk[78 + 3 * i + (1)] + wk[18 + (3 * i + 2)] * wk[78 + 3 * i + (2)]
    det = solve3o(wk[87 + 3 * (0) + (0)], wk[87 + 3 * (0) + (1)], wk[87 + 3 * (0) + (2)], wk[87 + 3 * (1) + (0)], wk[87 + 3 * (1) + (1)], wk[87 + 3 * (1) + (2)], wk[87 + 3 * (2) + (0)], wk[87 + 3 * (2) + (1)], wk[87 + 3 * (2) + (2)],
                 rhs0, rhs1, rhs2, wk, 105)
    if det == 0.0:
        return False
    wk[72 + (0)] = wk[105 + (0)]
    wk[72 + (1)] = wk[105 + (1)]
    wk[72 + (2)] = 0.0
    wk[72 + (3)] = wk[27 + (2)] * wk[105 + (2)] + edx
    wk[72 + (4)] = wk[27 + (5)] * wk[105 + (2)] + edy
    wk[72 + (5)] = wk[27 + (8)] * wk[105 + (2)] + edz
    return True


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def rigid_qdd(G, rp, q, qd, F, g_B, wk, qdd, lengths, ldot, pose):
    """Accelerations ``q''`` of the exact rigid model; returns False if the state is not assemblable."""
    if not rigid_state(G, rp, q, qd, g_B, wk, pose, lengths, ldot):
        return False
    return rigid_accel(G, rp, F, g_B, wk, qdd, lengths, ldot)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def rigid_accel(G, rp, F, g_B, wk, qdd, lengths, ldot):
    """The force-dependent half of :func:`rigid_qdd`, on a ``wk`` filled by :func:`rigid_state`.

    Lets a closed-loop engine reuse the state it measured for the first integration stage.
    """
    m = rp[0]
    # rho = R c_P ; I_c in B = R I R^T ; I_P = I_c + m (rho.rho I - rho rho^T)
    cp0 = rp[1]
    cp1 = rp[2]
    cp2 = rp[3]
    rho0 = wk[0 + (0)] * cp0 + wk[0 + (1)] * cp1 + wk[0 + (2)] * cp2
    rho1 = wk[0 + (3)] * cp0 + wk[0 + (4)] * cp1 + wk[0 + (5)] * cp2
    rho2 = wk[0 + (6)] * cp0 + wk[0 + (7)] * cp1 + wk[0 + (8)] * cp2
    wk[108 + 3 * (0) + (0)] = rp[4]
    wk[108 + 3 * (0) + (1)] = wk[108 + 3 * (1) + (0)] = rp[5]
    wk[108 + 3 * (0) + (2)] = wk[108 + 3 * (2) + (0)] = rp[6]
    wk[108 + 3 * (1) + (1)] = rp[7]
    wk[108 + 3 * (1) + (2)] = wk[108 + 3 * (2) + (1)] = rp[8]
    wk[108 + 3 * (2) + (2)] = rp[9]
    rr = rho0 * rho0 + rho1 * rho1 + rho2 * rho2
    rho = (rho0, rho1, rho2)
    for a_ in range(3):
        for b_ in range(3):
            acc = 0.0
            for k in range(3):
                for l_ in range(3):
                    acc += wk[0 + (a_ * 3 + k)] * wk[108 + 3 * (k) + (l_)] * wk[0 + (b_ * 3 + l_)]
            wk[117 + 3 * (a_) + (b_)] = acc + m * ((rr if a_ == b_ else 0.0) - rho[a_] * rho[b_])
    # generalized quantities: Mq = A^T M6 A ; Q = A^T (w_applied - M6 c - b6)
    # M6 x for x = (xv, xw): (m xv - m rho x xw, Ip xw + m rho x xv)
    for j in range(3):
        xv0 = wk[45 + (0 * 3 + j)]
        xv1 = wk[45 + (1 * 3 + j)]
        xv2 = wk[45 + (2 * 3 + j)]
        xw0 = wk[45 + (3 * 3 + j)]
        xw1 = wk[45 + (4 * 3 + j)]
        xw2 = wk[45 + (5 * 3 + j)]
        t0, t1, t2 = _cross(rho0, rho1, rho2, xw0, xw1, xw2)
        wk[135 + 3 * (0) + (j)] = m * (xv0 - t0)
        wk[135 + 3 * (1) + (j)] = m * (xv1 - t1)
        wk[135 + 3 * (2) + (j)] = m * (xv2 - t2)
        u0, u1, u2 = _cross(rho0, rho1, rho2, xv0, xv1, xv2)
        wk[135 + 3 * (3) + (j)] = wk[117 + 3 * (0) + (0)] * xw0 + wk[117 + 3 * (0) + (1)] * xw1 + wk[117 + 3 * (0) + (2)] * xw2 + m * u0
        wk[135 + 3 * (4) + (j)] = wk[117 + 3 * (1) + (0)] * xw0 + wk[117 + 3 * (1) + (1)] * xw1 + wk[117 + 3 * (1) + (2)] * xw2 + m * u1
        wk[135 + 3 * (5) + (j)] = wk[117 + 3 * (2) + (0)] * xw0 + wk[117 + 3 * (2) + (1)] * xw1 + wk[117 + 3 * (2) + (2)] * xw2 + m * u2
    for i_ in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(6):
                acc += wk[45 + (k * 3 + i_)] * wk[135 + 3 * (k) + (j)]
            wk[126 + 3 * (i_) + (j)] = acc
    # applied wrench minus M6 c and b6
    for k in range(6):
        wk[153 + (k)] = 0.0
    # gravity on the body
    fg0 = m * g_B[0]
    fg1 = m * g_B[1]
    fg2 = m * g_B[2]
    n0, n1, n2 = _cross(rho0, rho1, rho2, fg0, fg1, fg2)
    wk[153 + (0)] += fg0
    wk[153 + (1)] += fg1
    wk[153 + (2)] += fg2
    wk[153 + (3)] += n0
    wk[153 + (4)] += n1
    wk[153 + (5)] += n2
    # legs (actuation wrenches), damping along the legs
    for i in range(3):
        fi = F[i] - rp[13 + i] * ldot[i]
        sx = wk[18 + (3 * i)]
        sy = wk[18 + (3 * i + 1)]
        sz = wk[18 + (3 * i + 2)]
        mx, my, mz = _cross(wk[9 + (3 * i)], wk[9 + (3 * i + 1)], wk[9 + (3 * i + 2)], sx, sy, sz)
        wk[153 + (0)] += fi * sx
        wk[153 + (1)] += fi * sy
        wk[153 + (2)] += fi * sz
        wk[153 + (3)] += fi * mx
        wk[153 + (4)] += fi * my
        wk[153 + (5)] += fi * mz
    # - M6 c
    t0, t1, t2 = _cross(rho0, rho1, rho2, wk[72 + (3)], wk[72 + (4)], wk[72 + (5)])
    wk[153 + (0)] -= m * (wk[72 + (0)] - t0)
    wk[153 + (1)] -= m * (wk[72 + (1)] - t1)
    wk[153 + (2)] -= m * (wk[72 + (2)] - t2)
    u0, u1, u2 = _cross(rho0, rho1, rho2, wk[72 + (0)], wk[72 + (1)], wk[72 + (2)])
    wk[153 + (3)] -= wk[117 + 3 * (0) + (0)] * wk[72 + (3)] + wk[117 + 3 * (0) + (1)] * wk[72 + (4)] + wk[117 + 3 * (0) + (2)] * wk[72 + (5)] + m * u0
    wk[153 + (4)] -= wk[117 + 3 * (1) + (0)] * wk[72 + (3)] + wk[117 + 3 * (1) + (1)] * wk[72 + (4)] + wk[117 + 3 * (1) + (2)] * wk[72 + (5)] + m * u1
    wk[153 + (5)] -= wk[117 + 3 * (2) + (0)] * wk[72 + (3)] + wk[117 + 3 * (2) + (1)] * wk[72 + (4)] + wk[117 + 3 * (2) + (2)] * wk[72 + (5)] + m * u2
    # - b6 = -(m w x (w x rho), w x Ip w)
    a0, a1, a2 = _cross(wk[63 + (0)], wk[63 + (1)], wk[63 + (2)], rho0, rho1, rho2)
    b0, b1, b2 = _cross(wk[63 + (0)], wk[63 + (1)], wk[63 + (2)], a0, a1, a2)
    wk[153 + (0)] -= m * b0
    wk[153 + (1)] -= m * b1
    wk[153 + (2)] -= m * b2
    Iw0 = wk[117 + 3 * (0) + (0)] * wk[63 + (0)] + wk[117 + 3 * (0) + (1)] * wk[63 + (1)] + wk[117 + 3 * (0) + (2)] * wk[63 + (2)]
    Iw1 = wk[117 + 3 * (1) + (0)] * wk[63 + (0)] + wk[117 + 3 * (1) + (1)] * wk[63 + (1)] + wk[117 + 3 * (1) + (2)] * wk[63 + (2)]
    Iw2 = wk[117 + 3 * (2) + (0)] * wk[63 + (0)] + wk[117 + 3 * (2) + (1)] * wk[63 + (1)] + wk[117 + 3 * (2) + (2)] * wk[63 + (2)]
    d0, d1, d2 = _cross(wk[63 + (0)], wk[63 + (1)], wk[63 + (2)], Iw0, Iw1, Iw2)
    wk[153 + (3)] -= d0
    wk[153 + (4)] -= d1
    wk[153 + (5)] -= d2
    for j in range(3):
        acc = 0.0
        for k in range(6):
            acc += wk[45 + (k * 3 + j)] * wk[153 + (k)]
        wk[159 + (j)] = acc
    # optional leg housings rotating about u_i
    Ih = rp[10]
    mh = rp[11]
    dh = rp[12]
    if Ih > 0.0 or mh > 0.0:
        for i in range(3):
            ux = G[6 + i, 0]
            uy = G[6 + i, 1]
            sx = wk[18 + (3 * i)]
            sy = wk[18 + (3 * i + 1)]
            sz = wk[18 + (3 * i + 2)]
            li = lengths[i]
            nx, ny, nz = _cross(ux, uy, 0.0, sx, sy, sz)
            rx = wk[9 + (3 * i)]
            ry = wk[9 + (3 * i + 1)]
            rz = wk[9 + (3 * i + 2)]
            # J_phi (1x3): n . (A_v - r x A_w) / l ; GA = B'_i per unit q'
            for j in range(3):
                cx, cy, cz = _cross(rx, ry, rz, wk[45 + (9 + j)], wk[45 + (12 + j)], wk[45 + (15 + j)])
                wk[165 + 3 * (0) + (j)] = wk[45 + (j)] - cx
                wk[165 + 3 * (1) + (j)] = wk[45 + (3 + j)] - cy
                wk[165 + 3 * (2) + (j)] = wk[45 + (6 + j)] - cz
                wk[162 + (j)] = (nx * wk[165 + 3 * (0) + (j)] + ny * wk[165 + 3 * (1) + (j)] + nz * wk[165 + 3 * (2) + (j)]) / li
            phid = (nx * wk[78 + 3 * i + (0)] + ny * wk[78 + 3 * i + (1)] + nz * wk[78 + 3 * i + (2)]) / li
            # B''_0 = c_v + c_w x r + w x (w x r)
            e0, e1, e2 = _cross(wk[72 + (3)], wk[72 + (4)], wk[72 + (5)], rx, ry, rz)
            f0, f1, f2 = _cross(wk[63 + (0)], wk[63 + (1)], wk[63 + (2)], rx, ry, rz)
            h0, h1, h2 = _cross(wk[63 + (0)], wk[63 + (1)], wk[63 + (2)], f0, f1, f2)
            B0 = wk[72 + (0)] + e0 + h0
            B1 = wk[72 + (1)] + e1 + h1
            B2 = wk[72 + (2)] + e2 + h2
            ld = ldot[i]
            sdx = (wk[78 + 3 * i + (0)] - sx * ld) / li
            sdy = (wk[78 + 3 * i + (1)] - sy * ld) / li
            sdz = (wk[78 + 3 * i + (2)] - sz * ld) / li
            ndx, ndy, ndz = _cross(ux, uy, 0.0, sdx, sdy, sdz)
            psi = (ndx * wk[78 + 3 * i + (0)] + ndy * wk[78 + 3 * i + (1)] + ndz * wk[78 + 3 * i + (2)] + nx * B0 + ny * B1 + nz * B2) / li - phid * ld / li
            # gravity on the housing: Q_g = (m_h d_h / l) GA^T (I - s s^T) g
            gs = sx * g_B[0] + sy * g_B[1] + sz * g_B[2]
            gp0 = g_B[0] - sx * gs
            gp1 = g_B[1] - sy * gs
            gp2 = g_B[2] - sz * gs
            for j in range(3):
                wk[159 + (j)] += -Ih * wk[162 + (j)] * psi + (mh * dh / li) * (wk[165 + 3 * (0) + (j)] * gp0 + wk[165 + 3 * (1) + (j)] * gp1 + wk[165 + 3 * (2) + (j)] * gp2)
                for k in range(3):
                    wk[126 + 3 * (j) + (k)] += Ih * wk[162 + (j)] * wk[162 + (k)]
    det = solve3(wk[126 + 3 * (0) + (0)], wk[126 + 3 * (0) + (1)], wk[126 + 3 * (0) + (2)], wk[126 + 3 * (1) + (0)], wk[126 + 3 * (1) + (1)], wk[126 + 3 * (1) + (2)], wk[126 + 3 * (2) + (0)], wk[126 + 3 * (2) + (1)], wk[126 + 3 * (2) + (2)],
                 wk[159 + (0)], wk[159 + (1)], wk[159 + (2)], qdd)
    return det != 0.0


def rigid_energy(G, rp, q, qd, g_B) -> float:
    """Kinetic plus potential energy of a state [J] (independent of :func:`rigid_qdd`'s algebra).

    Kinetic: ``1/2 t^T M6 t`` with the twist from finite differences of the
    exact IK pose is avoided; we use ``t = A q'`` and the body's mass properties.
    """
    wk = np.zeros(NW_RIGID)
    pose = np.empty(6)
    lengths = np.empty(3)
    ldot = np.empty(3)
    ok = rigid_state(G, rp, np.asarray(q, float), np.asarray(qd, float), np.asarray(g_B, float), wk, pose,
                     lengths, ldot)
    if not ok:
        raise ValueError("state not assemblable")
    R = wk[0:9].reshape(3, 3)
    s = wk[18:27].reshape(3, 3)
    w = wk[63:66]
    v = wk[69:72]
    m = rp[0]
    c_P = rp[1:4]
    Ic = np.array([[rp[4], rp[5], rp[6]], [rp[5], rp[7], rp[8]], [rp[6], rp[8], rp[9]]])
    rho = R @ c_P
    vG = v + np.cross(w, rho)
    Iw = R @ Ic @ R.T
    T = 0.5 * m * vG @ vG + 0.5 * w @ Iw @ w
    V = -m * np.asarray(g_B) @ (pose[:3] + rho)
    Ih, mh, dh = rp[10], rp[11], rp[12]
    for i in range(3):
        u = np.array([G[6 + i, 0], G[6 + i, 1], 0.0])
        n = np.cross(u, s[i])
        phid = n @ wk[78 + 3 * i: 81 + 3 * i] / lengths[i]
        T += 0.5 * Ih * phid**2
        V += -mh * np.asarray(g_B) @ (G[i] + dh * s[i])
    return float(T + V)
