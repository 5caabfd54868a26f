"""Numba kernels of the exact 3-RPS kinematics (private; see ``exact.py``).

The geometry is packed into one ``(23, 3)`` float64 array ``G`` (built by
:func:`pack_geometry`) so that the kernels take plain arrays and compile once
for every design:

====  =====================================================
rows  content
====  =====================================================
0-2   ``a_i`` base joints in B [m]
3-5   ``b_i`` platform joints in P [m]
6-8   ``u_i`` revolute axes in B (unit, horizontal)
9-11  ``w_i = e_z x u_i`` inward in-plane directions
12-13 ``U^+`` (2x3): pseudo-inverse of ``U = [u_ix, u_iy]``
14    ``n``: left null vector of ``U`` (``n^T U = 0``)
15-17 ``M_P^{-1}`` with ``M_P = [b1-b3, b2-b3, (b1-b3)x(b2-b3)]``
18    ``[l_min, l_max, H]`` leg range checked by FK [m]
19    centroid of the ``b_i`` in P [m]
20    home leg lengths [m] (level pose at home height)
21    home leg angles ``phi_i`` [rad]
22    ``[leg_tilt_max, 0, 0]``: revolute range ``|phi_i - pi/2|`` of the working mode [rad]
====  =====================================================

Status codes are those of :class:`helideck.kinematics.exact.Status`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

#: Only "approximate functions": lets LLVM fuse sin/cos into one sincos call (on this libm the values
#: were bit-identical to plain sin/cos over 1e6 samples; every accuracy test runs with it). No nnan/ninf:
#: the NaN checks must stay.
_FM = {"afn"}

# Status codes (mirrored by exact.Status).
OK = 0
STROKE = 1
NO_ASSEMBLY = 2
NOT_CONVERGED = 3
WRONG_MODE = 4
NONFINITE = 5

#: Newton step [rad] below which the solve is accepted with a first-order update.
STEP_TOL = 3e-9

_PAIRS = ((0, 1), (1, 2), (2, 0))  # f1: B1B2, f2: B2B3, f3: B3B1 as in (4.12)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def ik_one(G, z, al, be, pose, lengths):
    """Exact IK of one pose. Fills ``pose = (x, y, z, alpha, beta, gamma)`` and ``lengths``.

    The three revolute constraints ``u_i . (p + R b_i - a_i) = 0`` are linear
    in ``(x, y)`` and in ``(cos g, sin g)``; eliminating ``(x, y)`` with the
    left null vector ``n`` of ``U`` leaves ``A cos g + B sin g = C``.
    """
    if not (math.isfinite(z) and math.isfinite(al) and math.isfinite(be)):
        return NONFINITE
    ca = math.cos(al)
    sa = math.sin(al)
    cb = math.cos(be)
    sb = math.sin(be)
    # R_ab = Rx(al) Ry(be)
    r00 = cb
    r10 = sa * sb
    r11 = ca
    r20 = -ca * sb
    r21 = sa
    k0 = 0.0
    k1 = 0.0
    k2 = 0.0
    m0 = 0.0
    m1 = 0.0
    m2 = 0.0
    A = 0.0
    B = 0.0
    C = 0.0
    for i in range(3):
        bx = G[3 + i, 0]
        by = G[3 + i, 1]
        ux = G[6 + i, 0]
        uy = G[6 + i, 1]
        # R_ab b (b_z = 0) and R_ab (e_z x b) = R_ab (-by, bx, 0); only x, y rows matter (u_z = 0)
        kx = r00 * bx
        ky = r10 * bx + r11 * by
        mx = -r00 * by
        my = -r10 * by + r11 * bx
        ki = ux * kx + uy * ky
        mi = ux * mx + uy * my
        ci = ux * G[i, 0] + uy * G[i, 1]
        ni = G[14, i]
        A += ni * ki
        B += ni * mi
        C += ni * ci
        if i == 0:
            k0 = ki
            m0 = mi
        elif i == 1:
            k1 = ki
            m1 = mi
        else:
            k2 = ki
            m2 = mi
    r = math.sqrt(A * A + B * B)
    scale = G[18, 2]
    if r <= 1e-12 * scale:
        if abs(C) > 1e-12 * scale:
            return NO_ASSEMBLY
        cg = 1.0  # constraint-singular: gamma is free; keep the home branch
        sg = 0.0
    else:
        # roots of A cos g + B sin g = C as unit vectors (cos g, sin g):
        # rho (cd, sd) +- e (-sd, cd); keep the one nearer g = 0 (larger cos g).
        rho = C / r
        if rho > 1.0 or rho < -1.0:
            return NO_ASSEMBLY
        cd = A / r
        sd = B / r
        e = math.sqrt(1.0 - rho * rho)
        c1 = rho * cd - e * sd
        c2 = rho * cd + e * sd
        if c1 >= c2:
            cg = c1
            sg = rho * sd + e * cd
        else:
            cg = c2
            sg = rho * sd - e * cd
    g = math.atan2(sg, cg)
    rhs0 = G[0, 0] * G[6, 0] + G[0, 1] * G[6, 1] - cg * k0 - sg * m0
    rhs1 = G[1, 0] * G[7, 0] + G[1, 1] * G[7, 1] - cg * k1 - sg * m1
    rhs2 = G[2, 0] * G[8, 0] + G[2, 1] * G[8, 1] - cg * k2 - sg * m2
    x = G[12, 0] * rhs0 + G[12, 1] * rhs1 + G[12, 2] * rhs2
    y = G[13, 0] * rhs0 + G[13, 1] * rhs1 + G[13, 2] * rhs2
    pose[0] = x
    pose[1] = y
    pose[2] = z
    pose[3] = al
    pose[4] = be
    pose[5] = g
    # full R = R_ab Rz(g)
    R00 = r00 * cg
    R01 = -r00 * sg
    R10 = r10 * cg + r11 * sg
    R11 = -r10 * sg + r11 * cg
    R20 = r20 * cg + r21 * sg
    R21 = -r20 * sg + r21 * cg
    for i in range(3):
        bx = G[3 + i, 0]
        by = G[3 + i, 1]
        Lx = x + R00 * bx + R01 * by - G[i, 0]
        Ly = y + R10 * bx + R11 * by - G[i, 1]
        Lz = z + R20 * bx + R21 * by - G[i, 2]
        lengths[i] = math.sqrt(Lx * Lx + Ly * Ly + Lz * Lz)
    return OK


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def ik_batch(G, q, pose, lengths, status):
    """IK over ``q[:, (z, alpha, beta)]``."""
    for k in range(q.shape[0]):
        status[k] = ik_one(G, q[k, 0], q[k, 1], q[k, 2], pose[k], lengths[k])


@njit(cache=True, nogil=True, inline="always")
def _store(phi, p0, p1, p2, work, B0x, B0y, B0z, B1x, B1y, B1z, B2x, B2y, B2z):
    """Write the leg angles and the joint centres (``work[0:9]``)."""
    phi[0] = p0
    phi[1] = p1
    phi[2] = p2
    work[0] = B0x
    work[1] = B0y
    work[2] = B0z
    work[3] = B1x
    work[4] = B1y
    work[5] = B1z
    work[6] = B2x
    work[7] = B2y
    work[8] = B2z


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def _newton(G, lengths, phi, tol, max_iter, work):
    """Damped Newton on the triangle-side equations (4.12) in ``phi``.

    Returns ``(iterations, residual)``; ``residual`` is ``max |f_k|`` [m^2]
    at the returned ``phi``, and ``work[0:9]`` holds the joint centres ``B_i``
    there (reused by :func:`pose_from_points`). The Jacobian has the cyclic sparsity of (4.18)
    and is solved by Cramer's rule in closed form, as the thesis does.
    Scalars only: no allocation in the loop.
    """
    s01 = (G[3, 0] - G[4, 0]) ** 2 + (G[3, 1] - G[4, 1]) ** 2
    s12 = (G[4, 0] - G[5, 0]) ** 2 + (G[4, 1] - G[5, 1]) ** 2
    s20 = (G[5, 0] - G[3, 0]) ** 2 + (G[5, 1] - G[3, 1]) ** 2
    w0x = G[9, 0]
    w0y = G[9, 1]
    w1x = G[10, 0]
    w1y = G[10, 1]
    w2x = G[11, 0]
    w2y = G[11, 1]
    l0 = lengths[0]
    l1 = lengths[1]
    l2 = lengths[2]
    p0 = phi[0]
    p1 = phi[1]
    p2 = phi[2]
    it = 0
    while True:
        c0 = math.cos(p0)
        s0 = math.sin(p0)
        c1 = math.cos(p1)
        s1 = math.sin(p1)
        c2 = math.cos(p2)
        s2 = math.sin(p2)
        B0x = G[0, 0] + l0 * c0 * w0x
        B0y = G[0, 1] + l0 * c0 * w0y
        B0z = G[0, 2] + l0 * s0
        B1x = G[1, 0] + l1 * c1 * w1x
        B1y = G[1, 1] + l1 * c1 * w1y
        B1z = G[1, 2] + l1 * s1
        B2x = G[2, 0] + l2 * c2 * w2x
        B2y = G[2, 1] + l2 * c2 * w2y
        B2z = G[2, 2] + l2 * s2
        d01x = B0x - B1x
        d01y = B0y - B1y
        d01z = B0z - B1z
        d12x = B1x - B2x
        d12y = B1y - B2y
        d12z = B1z - B2z
        d20x = B2x - B0x
        d20y = B2y - B0y
        d20z = B2z - B0z
        f1 = d01x * d01x + d01y * d01y + d01z * d01z - s01
        f2 = d12x * d12x + d12y * d12y + d12z * d12z - s12
        f3 = d20x * d20x + d20y * d20y + d20z * d20z - s20
        res = max(abs(f1), max(abs(f2), abs(f3)))
        if not (res < math.inf):
            phi[0] = p0
            phi[1] = p1
            phi[2] = p2
            return it, math.inf
        if res <= tol or it >= max_iter:
            _store(phi, p0, p1, p2, work, B0x, B0y, B0z, B1x, B1y, B1z, B2x, B2y, B2z)
            return it, res
        # dB_i/dphi_i = l_i (-sin phi_i w_i + cos phi_i e_z)
        t0x = -l0 * s0 * w0x
        t0y = -l0 * s0 * w0y
        t0z = l0 * c0
        t1x = -l1 * s1 * w1x
        t1y = -l1 * s1 * w1y
        t1z = l1 * c1
        t2x = -l2 * s2 * w2x
        t2y = -l2 * s2 * w2y
        t2z = l2 * c2
        # Jacobian, pattern [[a11, a12, 0], [0, a22, a23], [a31, 0, a33]] (4.18)
        a11 = 2.0 * (d01x * t0x + d01y * t0y + d01z * t0z)
        a12 = -2.0 * (d01x * t1x + d01y * t1y + d01z * t1z)
        a22 = 2.0 * (d12x * t1x + d12y * t1y + d12z * t1z)
        a23 = -2.0 * (d12x * t2x + d12y * t2y + d12z * t2z)
        a33 = 2.0 * (d20x * t2x + d20y * t2y + d20z * t2z)
        a31 = -2.0 * (d20x * t0x + d20y * t0y + d20z * t0z)
        det = a11 * a22 * a33 + a12 * a23 * a31
        if det == 0.0 or not (abs(det) < math.inf):
            phi[0] = p0
            phi[1] = p1
            phi[2] = p2
            return it, math.inf
        inv = 1.0 / det
        # Cramer's rule for A dphi = -f (thesis 4.18-4.20)
        dp1 = (-f1 * a22 * a33 + f2 * a12 * a33 - f3 * a12 * a23) * inv
        dp2 = (-a11 * f2 * a33 + a11 * a23 * f3 - a31 * f1 * a23) * inv
        dp3 = (-a11 * a22 * f3 - a31 * a12 * f2 + a31 * a22 * f1) * inv
        # damping: cap the step so Newton cannot jump to another assembly mode
        big = max(abs(dp1), max(abs(dp2), abs(dp3)))
        if big > 0.2:
            sc = 0.2 / big
            dp1 *= sc
            dp2 *= sc
            dp3 *= sc
        p0 += dp1
        p1 += dp2
        p2 += dp3
        it += 1
        if big < STEP_TOL:
            # Quadratic convergence: after a step this small the error is O(big^2)
            # (~1e-17 rad), so move the points to first order instead of paying
            # another trigonometric evaluation, and report their exact residual.
            B0x += dp1 * t0x
            B0y += dp1 * t0y
            B0z += dp1 * t0z
            B1x += dp2 * t1x
            B1y += dp2 * t1y
            B1z += dp2 * t1z
            B2x += dp3 * t2x
            B2y += dp3 * t2y
            B2z += dp3 * t2z
            e01 = (B0x - B1x) ** 2 + (B0y - B1y) ** 2 + (B0z - B1z) ** 2 - s01
            e12 = (B1x - B2x) ** 2 + (B1y - B2y) ** 2 + (B1z - B2z) ** 2 - s12
            e20 = (B2x - B0x) ** 2 + (B2y - B0y) ** 2 + (B2z - B0z) ** 2 - s20
            res = max(abs(e01), max(abs(e12), abs(e20)))
            _store(phi, p0, p1, p2, work, B0x, B0y, B0z, B1x, B1y, B1z, B2x, B2y, B2z)
            return it, res


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def pose_from_points(G, work, pose):
    """Platform pose from the joint centres ``work[0:9]`` (exact when (4.12) holds).

    ``R = M_B M_P^{-1}`` with ``M = [B1-B3, B2-B3, (B1-B3)x(B2-B3)]``;
    ``p = mean(B) - R mean(b)``. Returns the working-mode status.
    """
    B0x = work[0]
    B0y = work[1]
    B0z = work[2]
    B1x = work[3]
    B1y = work[4]
    B1z = work[5]
    B2x = work[6]
    B2y = work[7]
    B2z = work[8]
    e1x = B0x - B2x
    e1y = B0y - B2y
    e1z = B0z - B2z
    e2x = B1x - B2x
    e2y = B1y - B2y
    e2z = B1z - B2z
    nx = e1y * e2z - e1z * e2y
    ny = e1z * e2x - e1x * e2z
    nz = e1x * e2y - e1y * e2x
    R00 = e1x * G[15, 0] + e2x * G[16, 0] + nx * G[17, 0]
    R01 = e1x * G[15, 1] + e2x * G[16, 1] + nx * G[17, 1]
    R02 = e1x * G[15, 2] + e2x * G[16, 2] + nx * G[17, 2]
    R10 = e1y * G[15, 0] + e2y * G[16, 0] + ny * G[17, 0]
    R11 = e1y * G[15, 1] + e2y * G[16, 1] + ny * G[17, 1]
    R12 = e1y * G[15, 2] + e2y * G[16, 2] + ny * G[17, 2]
    R20 = e1z * G[15, 0] + e2z * G[16, 0] + nz * G[17, 0]
    R21 = e1z * G[15, 1] + e2z * G[16, 1] + nz * G[17, 1]
    R22 = e1z * G[15, 2] + e2z * G[16, 2] + nz * G[17, 2]
    cbx = G[19, 0]
    cby = G[19, 1]
    cbz = G[19, 2]
    pose[0] = (B0x + B1x + B2x) / 3.0 - (R00 * cbx + R01 * cby + R02 * cbz)
    pose[1] = (B0y + B1y + B2y) / 3.0 - (R10 * cbx + R11 * cby + R12 * cbz)
    pose[2] = (B0z + B1z + B2z) / 3.0 - (R20 * cbx + R21 * cby + R22 * cbz)
    pose[3] = math.atan2(-R12, R22)
    pose[4] = math.atan2(R02, math.sqrt(R00 * R00 + R01 * R01))
    pose[5] = math.atan2(-R01, R00)
    # working assembly mode: platform above the base with its normal up, every
    # joint centre above the base plane (phi_i in (0, pi))
    if R22 <= 0.0 or pose[2] <= 0.0 or B0z <= 0.0 or B1z <= 0.0 or B2z <= 0.0:
        return WRONG_MODE
    return OK


@njit(cache=True, nogil=True, inline="always")
def _in_revolute_range(G, phi):
    """Every leg within the revolute range ``|phi_i - pi/2| <= G[22, 0]`` (working mode)."""
    lim = G[22, 0]
    h = 0.5 * math.pi
    return abs(phi[0] - h) <= lim and abs(phi[1] - h) <= lim and abs(phi[2] - h) <= lim


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def _continuation(G, lengths, phi, tol, max_iter, work):
    """Follow the working assembly branch from the home pose to ``lengths``.

    Starts at the home leg lengths and angles (``G[20]``, ``G[21]``) and marches
    the lengths along a straight path in 16 steps, each Newton warm-started
    from the last. Returns ``(status, iterations)``.
    """
    l_k = np.empty(3)
    for i in range(3):
        phi[i] = G[21, i]
        l_k[i] = G[20, i]
    total, res = _newton(G, l_k, phi, tol, max_iter, work)
    if not (res <= tol):
        work[10] = res
        return NOT_CONVERGED, total
    nstep = 16
    for k in range(1, nstep + 1):
        t = k / nstep
        for i in range(3):
            l_k[i] = (1.0 - t) * G[20, i] + t * lengths[i]
        it, res = _newton(G, l_k, phi, tol, max_iter, work)
        total += it
        if not (res <= tol):
            work[10] = res
            return NO_ASSEMBLY, total
    work[10] = res
    return OK, total


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def fk_one(G, lengths, phi, pose, check_stroke, tol, max_iter, work):
    """Exact FK of one set of leg lengths, warm-started from ``phi`` (updated in place).

    ``work`` (>= 11 floats) receives the joint centres (0:9), the iteration
    count (9) and the residual [m^2] (10). If Newton fails from the given
    start, or lands outside the working assembly mode (platform up, joints
    above the base, every leg within the revolute range ``G[22, 0]``), the
    solve is repeated by :func:`_continuation`, which follows the home branch.
    """
    for i in range(3):
        if not math.isfinite(lengths[i]):
            return NONFINITE
    if check_stroke:
        for i in range(3):
            if lengths[i] < G[18, 0] or lengths[i] > G[18, 1]:
                return STROKE
    it, res = _newton(G, lengths, phi, tol, max_iter, work)
    if res <= tol:
        st = pose_from_points(G, work, pose)
        if st == OK and _in_revolute_range(G, phi):
            work[9] = it
            work[10] = res
            return OK
    st, it2 = _continuation(G, lengths, phi, tol, max_iter, work)
    work[9] = it + it2
    if st != OK:
        return st
    st = pose_from_points(G, work, pose)
    if st == OK and not _in_revolute_range(G, phi):
        return WRONG_MODE
    return st


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def fk_batch(G, lengths, phi0, pose, phi, info, status, check_stroke, tol, max_iter):
    """FK over ``lengths[k]``; each sample starts from ``phi0`` (cold) ."""
    work = np.empty(11)
    for k in range(lengths.shape[0]):
        for i in range(3):
            phi[k, i] = phi0[i]
        status[k] = fk_one(G, lengths[k], phi[k], pose[k], check_stroke, tol, max_iter, work)
        info[k, 0] = work[9]
        info[k, 1] = work[10]


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def leg_angles(G, pose, phi):
    """Leg angles ``phi_i`` of a pose: ``atan2(L_i . e_z, L_i . w_i)``."""
    ca = math.cos(pose[3])
    sa = math.sin(pose[3])
    cb = math.cos(pose[4])
    sb = math.sin(pose[4])
    cg = math.cos(pose[5])
    sg = math.sin(pose[5])
    R00 = cb * cg
    R01 = -cb * sg
    R10 = sa * sb * cg + ca * sg
    R11 = -sa * sb * sg + ca * cg
    R20 = -ca * sb * cg + sa * sg
    R21 = ca * sb * sg + sa * cg
    for i in range(3):
        bx = G[3 + i, 0]
        by = G[3 + i, 1]
        Lx = pose[0] + R00 * bx + R01 * by - G[i, 0]
        Ly = pose[1] + R10 * bx + R11 * by - G[i, 1]
        Lz = pose[2] + R20 * bx + R21 * by - G[i, 2]
        phi[i] = math.atan2(Lz, Lx * G[9 + i, 0] + Ly * G[9 + i, 1])


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def leg_angles_batch(G, pose, phi):
    for k in range(pose.shape[0]):
        leg_angles(G, pose[k], phi[k])


def pack_geometry(
    a: np.ndarray, b: np.ndarray, u: np.ndarray, l_min: float, l_max: float, home_height: float,
    leg_tilt_max: float = 0.5 * np.pi,
) -> np.ndarray:
    """Pack the joint layout into the kernel array ``G`` (home pose solved here by IK)."""
    a = np.asarray(a, float)
    b = np.asarray(b, float)
    u = np.asarray(u, float)
    w = np.stack([-u[:, 1], u[:, 0], np.zeros(3)], axis=1)
    U = u[:, :2]
    Upinv = np.linalg.pinv(U)
    # left null vector of U (3x2): last left-singular vector
    uu, _, _ = np.linalg.svd(U)
    n = uu[:, 2]
    MP = np.stack([b[0] - b[2], b[1] - b[2], np.cross(b[0] - b[2], b[1] - b[2])], axis=1)
    G = np.zeros((23, 3))
    G[22, 0] = leg_tilt_max
    G[0:3] = a
    G[3:6] = b
    G[6:9] = u
    G[9:12] = w
    G[12:14] = Upinv
    G[14] = n
    G[15:18] = np.linalg.inv(MP)
    G[18] = (l_min, l_max, np.linalg.norm(a[0]))
    G[19] = b.mean(axis=0)
    pose = np.empty(6)
    lengths = np.empty(3)
    phi = np.full(3, 0.5 * np.pi)
    if ik_one(G, home_height, 0.0, 0.0, pose, lengths) == OK:
        leg_angles(G, pose, phi)
        G[20] = lengths
    else:  # no level assembly at home height: anchor at mid-stroke, vertical legs
        G[20] = 0.5 * (l_min + l_max)
    G[21] = phi
    return G
