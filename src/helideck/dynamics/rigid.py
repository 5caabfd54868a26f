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

from helideck.dynamics._linalg import solve3
from helideck.dynamics.body import LegInertia, RigidBody, combine
from helideck.errors import check_positive
from helideck.kinematics._kernels import OK, ik_one
from helideck.params.records import Geometry

__all__ = ["RigidParams", "rigid_qdd", "rigid_energy", "rigid_state", "NP_RIGID", "NW_RIGID"]

NP_RIGID = 16  # m, c(3), I_c (xx, xy, xz, yy, yz, zz), I_h, m_h, d_h, b(3)
NW_RIGID = 160  # work buffer size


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


@njit(cache=True, nogil=True, error_model="numpy", inline="always")
def _cross(ax, ay, az, bx, by, bz):
    return ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx


@njit(cache=True, nogil=True, error_model="numpy")
def rigid_state(G, rp, q, qd, g_B, wk, pose, lengths, ldot):
    """Kinematic quantities of a state, stored in ``wk``; returns False if the IK fails.

    ``wk`` layout: R 0:9, r_i 9:18, s_i 18:27, E 27:36, D 36:45, A (6x3) 45:63,
    omega 63:66, theta' 66:69, v 69:72, c (6) 72:78, B'_i 78:87.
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
    R = wk[0:9]
    R[0] = cb * cg
    R[1] = -cb * sg
    R[2] = sb
    R[3] = sa * sb * cg + ca * sg
    R[4] = -sa * sb * sg + ca * cg
    R[5] = -sa * cb
    R[6] = -ca * sb * cg + sa * sg
    R[7] = ca * sb * sg + sa * cg
    R[8] = ca * cb
    r = wk[9:18]
    s = wk[18:27]
    for i in range(3):
        bx = G[3 + i, 0]
        by = G[3 + i, 1]
        rx = R[0] * bx + R[1] * by
        ry = R[3] * bx + R[4] * by
        rz = R[6] * bx + R[7] * by
        r[3 * i] = rx
        r[3 * i + 1] = ry
        r[3 * i + 2] = rz
        Lx = pose[0] + rx - G[i, 0]
        Ly = pose[1] + ry - G[i, 1]
        Lz = pose[2] + rz - G[i, 2]
        li = lengths[i]
        s[3 * i] = Lx / li
        s[3 * i + 1] = Ly / li
        s[3 * i + 2] = Lz / li
    # E: columns e_x, Rx(a) e_y, Rx(a) Ry(b) e_z (row-major)
    E = wk[27:36]
    E[0] = 1.0
    E[1] = 0.0
    E[2] = sb
    E[3] = 0.0
    E[4] = ca
    E[5] = -sa * cb
    E[6] = 0.0
    E[7] = sa
    E[8] = ca * cb
    # constraint rows K_c = [u, (r x u)^T E]; split into q = (z, a, b) and d = (x, y, g) columns
    Kcd = np.empty((3, 3))  # small fixed-size temporaries (stack-like, numba elides when possible)
    Kcq = np.empty((3, 3))
    for i in range(3):
        ux = G[6 + i, 0]
        uy = G[6 + i, 1]
        mx, my, mz = _cross(r[3 * i], r[3 * i + 1], r[3 * i + 2], ux, uy, 0.0)
        me0 = mx * E[0] + my * E[3] + mz * E[6]
        me1 = mx * E[1] + my * E[4] + mz * E[7]
        me2 = mx * E[2] + my * E[5] + mz * E[8]
        Kcd[i, 0] = ux
        Kcd[i, 1] = uy
        Kcd[i, 2] = me2
        Kcq[i, 0] = 0.0
        Kcq[i, 1] = me0
        Kcq[i, 2] = me1
    D = wk[36:45]
    col = np.empty(3)
    for j in range(3):
        det = solve3(Kcd[0, 0], Kcd[0, 1], Kcd[0, 2], Kcd[1, 0], Kcd[1, 1], Kcd[1, 2], Kcd[2, 0], Kcd[2, 1],
                     Kcd[2, 2], -Kcq[0, j], -Kcq[1, j], -Kcq[2, j], col)
        if det == 0.0:
            return False
        D[j] = col[0]
        D[3 + j] = col[1]
        D[6 + j] = col[2]
    # A = T S (6x3), q = (z, a, b)
    A = wk[45:63]
    for j in range(3):
        A[0 * 3 + j] = D[0 * 3 + j]
        A[1 * 3 + j] = D[1 * 3 + j]
        A[2 * 3 + j] = 1.0 if j == 0 else 0.0
        ea = 1.0 if j == 1 else 0.0
        eb = 1.0 if j == 2 else 0.0
        dg = D[2 * 3 + j]
        for k in range(3):
            A[(3 + k) * 3 + j] = E[k * 3 + 0] * ea + E[k * 3 + 1] * eb + E[k * 3 + 2] * dg
    w = wk[63:66]
    th = wk[66:69]
    v = wk[69:72]
    for k in range(3):
        w[k] = A[(3 + k) * 3] * qd[0] + A[(3 + k) * 3 + 1] * qd[1] + A[(3 + k) * 3 + 2] * qd[2]
        v[k] = A[k * 3] * qd[0] + A[k * 3 + 1] * qd[1] + A[k * 3 + 2] * qd[2]
    th[0] = qd[1]
    th[1] = qd[2]
    th[2] = D[6] * qd[0] + D[7] * qd[1] + D[8] * qd[2]
    # E' theta'
    ad = th[0]
    bd = th[1]
    gd = th[2]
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
        rx = r[3 * i]
        ry = r[3 * i + 1]
        rz = r[3 * i + 2]
        mx, my, mz = _cross(rx, ry, rz, ux, uy, 0.0)
        wrx, wry, wrz = _cross(w[0], w[1], w[2], rx, ry, rz)
        wwx, wwy, wwz = _cross(w[0], w[1], w[2], wrx, wry, wrz)
        val = -(mx * edx + my * edy + mz * edz + ux * wwx + uy * wwy)
        if i == 0:
            rhs0 = val
        elif i == 1:
            rhs1 = val
        else:
            rhs2 = val
        Bd = wk[78 + 3 * i: 81 + 3 * i]
        Bd[0] = v[0] + wrx
        Bd[1] = v[1] + wry
        Bd[2] = v[2] + wrz
        ldot[i] = s[3 * i] * Bd[0] + s[3 * i + 1] * Bd[1] + s[3 * i + 2] * Bd[2]
    det = solve3(Kcd[0, 0], Kcd[0, 1], Kcd[0, 2], Kcd[1, 0], Kcd[1, 1], Kcd[1, 2], Kcd[2, 0], Kcd[2, 1], Kcd[2, 2],
                 rhs0, rhs1, rhs2, col)
    if det == 0.0:
        return False
    c = wk[72:78]
    c[0] = col[0]
    c[1] = col[1]
    c[2] = 0.0
    c[3] = E[2] * col[2] + edx
    c[4] = E[5] * col[2] + edy
    c[5] = E[8] * col[2] + edz
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def rigid_qdd(G, rp, q, qd, F, g_B, wk, qdd, lengths, ldot, pose):
    """Accelerations ``q''`` of the exact rigid model; returns False if the state is not assemblable."""
    if not rigid_state(G, rp, q, qd, g_B, wk, pose, lengths, ldot):
        return False
    R = wk[0:9]
    r = wk[9:18]
    s = wk[18:27]
    A = wk[45:63]
    w = wk[63:66]
    c = wk[72:78]
    m = rp[0]
    # rho = R c_P ; I_c in B = R I R^T ; I_P = I_c + m (rho.rho I - rho rho^T)
    cp0 = rp[1]
    cp1 = rp[2]
    cp2 = rp[3]
    rho0 = R[0] * cp0 + R[1] * cp1 + R[2] * cp2
    rho1 = R[3] * cp0 + R[4] * cp1 + R[5] * cp2
    rho2 = R[6] * cp0 + R[7] * cp1 + R[8] * cp2
    Ib = np.empty((3, 3))
    Ip = np.empty((3, 3))
    Ib[0, 0] = rp[4]
    Ib[0, 1] = Ib[1, 0] = rp[5]
    Ib[0, 2] = Ib[2, 0] = rp[6]
    Ib[1, 1] = rp[7]
    Ib[1, 2] = Ib[2, 1] = rp[8]
    Ib[2, 2] = rp[9]
    rr = rho0 * rho0 + rho1 * rho1 + rho2 * rho2
    rho = (rho0, rho1, rho2)
    for a_ in range(3):
        for b_ in range(3):
            acc = 0.0
            for k in range(3):
                for l_ in range(3):
                    acc += R[a_ * 3 + k] * Ib[k, l_] * R[b_ * 3 + l_]
            Ip[a_, b_] = acc + m * ((rr if a_ == b_ else 0.0) - rho[a_] * rho[b_])
    # generalized quantities: Mq = A^T M6 A ; Q = A^T (w_applied - M6 c - b6)
    # M6 x for x = (xv, xw): (m xv - m rho x xw, Ip xw + m rho x xv)
    Mq = np.zeros((3, 3))
    MA = np.empty((6, 3))
    for j in range(3):
        xv0 = A[0 * 3 + j]
        xv1 = A[1 * 3 + j]
        xv2 = A[2 * 3 + j]
        xw0 = A[3 * 3 + j]
        xw1 = A[4 * 3 + j]
        xw2 = A[5 * 3 + j]
        t0, t1, t2 = _cross(rho0, rho1, rho2, xw0, xw1, xw2)
        MA[0, j] = m * (xv0 - t0)
        MA[1, j] = m * (xv1 - t1)
        MA[2, j] = m * (xv2 - t2)
        u0, u1, u2 = _cross(rho0, rho1, rho2, xv0, xv1, xv2)
        MA[3, j] = Ip[0, 0] * xw0 + Ip[0, 1] * xw1 + Ip[0, 2] * xw2 + m * u0
        MA[4, j] = Ip[1, 0] * xw0 + Ip[1, 1] * xw1 + Ip[1, 2] * xw2 + m * u1
        MA[5, j] = Ip[2, 0] * xw0 + Ip[2, 1] * xw1 + Ip[2, 2] * xw2 + m * u2
    for i_ in range(3):
        for j in range(3):
            acc = 0.0
            for k in range(6):
                acc += A[k * 3 + i_] * MA[k, j]
            Mq[i_, j] = acc
    # applied wrench minus M6 c and b6
    wr = np.zeros(6)
    # gravity on the body
    fg0 = m * g_B[0]
    fg1 = m * g_B[1]
    fg2 = m * g_B[2]
    n0, n1, n2 = _cross(rho0, rho1, rho2, fg0, fg1, fg2)
    wr[0] += fg0
    wr[1] += fg1
    wr[2] += fg2
    wr[3] += n0
    wr[4] += n1
    wr[5] += n2
    # legs (actuation wrenches), damping along the legs
    for i in range(3):
        fi = F[i] - rp[13 + i] * ldot[i]
        sx = s[3 * i]
        sy = s[3 * i + 1]
        sz = s[3 * i + 2]
        mx, my, mz = _cross(r[3 * i], r[3 * i + 1], r[3 * i + 2], sx, sy, sz)
        wr[0] += fi * sx
        wr[1] += fi * sy
        wr[2] += fi * sz
        wr[3] += fi * mx
        wr[4] += fi * my
        wr[5] += fi * mz
    # - M6 c
    t0, t1, t2 = _cross(rho0, rho1, rho2, c[3], c[4], c[5])
    wr[0] -= m * (c[0] - t0)
    wr[1] -= m * (c[1] - t1)
    wr[2] -= m * (c[2] - t2)
    u0, u1, u2 = _cross(rho0, rho1, rho2, c[0], c[1], c[2])
    wr[3] -= Ip[0, 0] * c[3] + Ip[0, 1] * c[4] + Ip[0, 2] * c[5] + m * u0
    wr[4] -= Ip[1, 0] * c[3] + Ip[1, 1] * c[4] + Ip[1, 2] * c[5] + m * u1
    wr[5] -= Ip[2, 0] * c[3] + Ip[2, 1] * c[4] + Ip[2, 2] * c[5] + m * u2
    # - b6 = -(m w x (w x rho), w x Ip w)
    a0, a1, a2 = _cross(w[0], w[1], w[2], rho0, rho1, rho2)
    b0, b1, b2 = _cross(w[0], w[1], w[2], a0, a1, a2)
    wr[0] -= m * b0
    wr[1] -= m * b1
    wr[2] -= m * b2
    Iw0 = Ip[0, 0] * w[0] + Ip[0, 1] * w[1] + Ip[0, 2] * w[2]
    Iw1 = Ip[1, 0] * w[0] + Ip[1, 1] * w[1] + Ip[1, 2] * w[2]
    Iw2 = Ip[2, 0] * w[0] + Ip[2, 1] * w[1] + Ip[2, 2] * w[2]
    d0, d1, d2 = _cross(w[0], w[1], w[2], Iw0, Iw1, Iw2)
    wr[3] -= d0
    wr[4] -= d1
    wr[5] -= d2
    Q = np.zeros(3)
    for j in range(3):
        acc = 0.0
        for k in range(6):
            acc += A[k * 3 + j] * wr[k]
        Q[j] = acc
    # optional leg housings rotating about u_i
    Ih = rp[10]
    mh = rp[11]
    dh = rp[12]
    if Ih > 0.0 or mh > 0.0:
        for i in range(3):
            ux = G[6 + i, 0]
            uy = G[6 + i, 1]
            sx = s[3 * i]
            sy = s[3 * i + 1]
            sz = s[3 * i + 2]
            li = lengths[i]
            nx, ny, nz = _cross(ux, uy, 0.0, sx, sy, sz)
            Bd = wk[78 + 3 * i: 81 + 3 * i]
            rx = r[3 * i]
            ry = r[3 * i + 1]
            rz = r[3 * i + 2]
            # J_phi (1x3): n . (A_v - r x A_w) / l ; GA = B'_i per unit q'
            Jp = np.empty(3)
            GA = np.empty((3, 3))
            for j in range(3):
                cx, cy, cz = _cross(rx, ry, rz, A[9 + j], A[12 + j], A[15 + j])
                GA[0, j] = A[j] - cx
                GA[1, j] = A[3 + j] - cy
                GA[2, j] = A[6 + j] - cz
                Jp[j] = (nx * GA[0, j] + ny * GA[1, j] + nz * GA[2, j]) / li
            phid = (nx * Bd[0] + ny * Bd[1] + nz * Bd[2]) / li
            # B''_0 = c_v + c_w x r + w x (w x r)
            e0, e1, e2 = _cross(c[3], c[4], c[5], rx, ry, rz)
            f0, f1, f2 = _cross(w[0], w[1], w[2], rx, ry, rz)
            h0, h1, h2 = _cross(w[0], w[1], w[2], f0, f1, f2)
            B0 = c[0] + e0 + h0
            B1 = c[1] + e1 + h1
            B2 = c[2] + e2 + h2
            ld = ldot[i]
            sdx = (Bd[0] - sx * ld) / li
            sdy = (Bd[1] - sy * ld) / li
            sdz = (Bd[2] - sz * ld) / li
            ndx, ndy, ndz = _cross(ux, uy, 0.0, sdx, sdy, sdz)
            psi = (ndx * Bd[0] + ndy * Bd[1] + ndz * Bd[2] + nx * B0 + ny * B1 + nz * B2) / li - phid * ld / li
            # gravity on the housing: Q_g = (m_h d_h / l) GA^T (I - s s^T) g
            gs = sx * g_B[0] + sy * g_B[1] + sz * g_B[2]
            gp0 = g_B[0] - sx * gs
            gp1 = g_B[1] - sy * gs
            gp2 = g_B[2] - sz * gs
            for j in range(3):
                Q[j] += -Ih * Jp[j] * psi + (mh * dh / li) * (GA[0, j] * gp0 + GA[1, j] * gp1 + GA[2, j] * gp2)
                for k in range(3):
                    Mq[j, k] += Ih * Jp[j] * Jp[k]
    det = solve3(Mq[0, 0], Mq[0, 1], Mq[0, 2], Mq[1, 0], Mq[1, 1], Mq[1, 2], Mq[2, 0], Mq[2, 1], Mq[2, 2],
                 Q[0], Q[1], Q[2], qdd)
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
