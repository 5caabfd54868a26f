"""Fixed-step closed-loop engine: plant + actuators + controller + identifier, compiled with numba.

One step (default 1 kHz) does, for the three legs:

1. measure the leg lengths and speeds from the plant state (+ seeded noise);
2. update the online mass identifiers with the previous applied force;
3. run the controller kernel (:func:`helideck.control.controllers.ctrl_step`);
4. run the actuator kernel (force lag, saturations, end-stops, duty);
5. advance the plant by one RK4 step with the actuator forces held (zero-order hold).

Plants (``PLANT_*``): the thesis's reduced Euler-Lagrange model, the exact
rigid-body model, and the per-actuator decoupled model (4.52)/(4.58)
``m_i l'' + b_i l' = F_i - m_i g_i`` where ``g_i`` is the gravity component along the leg at home.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from helideck.control.controllers import ctrl_step
from helideck.control.identification import ident_step
from helideck.dynamics.actuators import actuator_step
from helideck.dynamics.reduced import reduced_qdd
from helideck.dynamics.rigid import NW_RIGID, rigid_qdd, rigid_state
from helideck.kinematics._kernels import fk_one

__all__ = ["PLANT_REDUCED", "PLANT_RIGID", "PLANT_DECOUPLED", "simulate_kernel", "NW_ENGINE"]

PLANT_REDUCED = 0
PLANT_RIGID = 1
PLANT_DECOUPLED = 2
NW_ENGINE = NW_RIGID + 40


@njit(cache=True, nogil=True, error_model="numpy")
def _deriv(plant, pp, G, g_B, x, F, dx, wk, L, ld, pose):
    """State derivative; ``x = (q, q')`` for reduced/rigid, ``(l, l')`` for decoupled."""
    q = x[0:3]
    qd = x[3:6]
    qdd = dx[3:6]
    for i in range(3):
        dx[i] = x[3 + i]
    if plant == PLANT_REDUCED:
        return reduced_qdd(pp, q, qd, F, qdd) != 0.0
    if plant == PLANT_RIGID:
        return rigid_qdd(G, pp, q, qd, F, g_B, wk, qdd, L, ld, pose)
    # decoupled: pp = m(3), b(3), g_along(3)
    for i in range(3):
        qdd[i] = (F[i] - pp[3 + i] * qd[i]) / pp[i] - pp[6 + i]
    return True


@njit(cache=True, nogil=True, error_model="numpy")
def _measure(plant, pp, G, g_B, x, wk, L, ld, pose, phi):
    """Leg lengths/speeds and the platform pose of a state (exact kinematics)."""
    if plant == PLANT_DECOUPLED:
        for i in range(3):
            L[i] = x[i]
            ld[i] = x[3 + i]
        return fk_one(G, L, phi, pose, False, 4e-14 * G[18, 2] ** 2, 40, wk[NW_RIGID:NW_RIGID + 11]) == 0
    return rigid_state(G, pp, x[0:3], x[3:6], g_B, wk, pose, L, ld)


@njit(cache=True, nogil=True, error_model="numpy")
def simulate_kernel(plant, pp, G, g_B, x0,
                    ctrl_kind, cp, cs,
                    act_kind, ap, acs,
                    ident_on, ip, ist,
                    ref, noise, dt, n,
                    out_x, out_L, out_ld, out_pose, out_Fc, out_Fa, out_m, out_flags):
    """Run ``n`` steps. Returns the number of steps completed (``< n``: the plant left its workspace).

    ``ref`` (n, 3, 3): per step, leg [position, velocity, acceleration] x leg.
    ``noise`` (n, 3): additive leg-length measurement noise [m].
    ``acs`` (3, na): actuator states; ``ist`` (3, ni): identifier states.
    """
    wk = np.zeros(NW_ENGINE)
    x = x0.copy()
    L = np.empty(3)
    ld = np.empty(3)
    pose = np.empty(6)
    phi = np.full(3, 0.5 * math.pi)
    for i in range(3):
        phi[i] = G[21, i]
    Lm = np.empty(3)
    Fc = np.empty(3)
    Fa = np.zeros(3)
    mh = np.zeros(3)
    k1 = np.empty(6)
    k2 = np.empty(6)
    k3 = np.empty(6)
    k4 = np.empty(6)
    xs = np.empty(6)
    Ls = np.empty(3)
    lds = np.empty(3)
    ps = np.empty(6)
    for k in range(n):
        t = k * dt
        if not _measure(plant, pp, G, g_B, x, wk, L, ld, pose, phi):
            return k
        for i in range(3):
            Lm[i] = L[i] + noise[k, i]
        if ident_on:
            for i in range(3):
                mh[i] = ident_step(ip, ist[i], t, Lm[i], Fa[i])
        flags = ctrl_step(ctrl_kind, cp, cs, Lm, ld, ref[k, 0], ref[k, 1], ref[k, 2], mh, dt, Fc)
        for i in range(3):
            Fa[i] = actuator_step(act_kind, ap, acs[i], Fc[i], L[i], ld[i], dt)
        # record the state at t with the commands applied over [t, t + dt)
        for i in range(6):
            out_x[k, i] = x[i]
            out_pose[k, i] = pose[i]
        for i in range(3):
            out_L[k, i] = L[i]
            out_ld[k, i] = ld[i]
            out_Fc[k, i] = Fc[i]
            out_Fa[k, i] = Fa[i]
            out_m[k, i] = mh[i]
        out_flags[k] = flags
        # RK4, forces held
        if not _deriv(plant, pp, G, g_B, x, Fa, k1, wk, Ls, lds, ps):
            return k
        for i in range(6):
            xs[i] = x[i] + 0.5 * dt * k1[i]
        if not _deriv(plant, pp, G, g_B, xs, Fa, k2, wk, Ls, lds, ps):
            return k
        for i in range(6):
            xs[i] = x[i] + 0.5 * dt * k2[i]
        if not _deriv(plant, pp, G, g_B, xs, Fa, k3, wk, Ls, lds, ps):
            return k
        for i in range(6):
            xs[i] = x[i] + dt * k3[i]
        if not _deriv(plant, pp, G, g_B, xs, Fa, k4, wk, Ls, lds, ps):
            return k
        for i in range(6):
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    return n
