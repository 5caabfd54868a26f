"""Co-simulation on the MuJoCo virtual prototype: the same controllers, identifiers and actuator
models as the numba engine, stepping MuJoCo at the control rate.

The whole loop runs in numba: MuJoCo's ``mj_step`` is called through ctypes on the model and data of
the Python bindings (``MjModel._address``), and the state is read from the bindings' zero-copy views
of ``qpos``, ``qvel`` and ``site_xpos``. The loop therefore runs at close to the raw ``mj_step`` rate.
``mj_step`` is the kernel's first argument (a ctypes function: numba passes its address at run time), so
numba caches the kernel on disk. Until 2026-12-17 it was a closure over the C function, whose address
numba bakes in and then refuses to cache; every process compiled it again (about 25 s, 47 s under a
profiler).
"""

from __future__ import annotations

import ctypes
import glob
import math
import os
from functools import lru_cache

import numpy as np
from numba import njit

from helideck.errors import HelideckError
from helideck.plants.engine import control_tick

__all__ = ["ConstraintViolationError", "mj_step_cfunc", "mujoco_indices", "simulate_mujoco"]


class ConstraintViolationError(HelideckError, ArithmeticError):
    """A loop-closure (spherical-joint) constraint drifted past its threshold during a run."""


@lru_cache(maxsize=1)
def mj_step_cfunc():
    """``mj_step(const mjModel*, mjData*)`` from the MuJoCo library bundled with the bindings."""
    import mujoco

    here = os.path.dirname(mujoco.__file__)
    libs = sorted(glob.glob(os.path.join(here, "libmujoco.so*")) + glob.glob(os.path.join(here, "libmujoco*.dylib"))
                  + glob.glob(os.path.join(here, "mujoco.dll")))
    if not libs:
        raise HelideckError(f"MuJoCo library not found next to the bindings in {here}")
    lib = ctypes.CDLL(libs[0])
    f = lib.mj_step
    f.argtypes = [ctypes.c_void_p, ctypes.c_void_p]
    f.restype = None
    return f


def mujoco_indices(m) -> dict[str, np.ndarray]:
    """qpos/qvel addresses of the slides and the platform, and the site pairs of the loops."""
    import mujoco

    sl = np.array([m.jnt_qposadr[m.joint(f"slide{i + 1}").id] for i in range(3)], np.int64)
    sv = np.array([m.jnt_dofadr[m.joint(f"slide{i + 1}").id] for i in range(3)], np.int64)
    pf = int(m.jnt_qposadr[m.joint("platform_free").id])
    tips = np.array([m.site(f"leg{i + 1}_tip").id for i in range(3)], np.int64)
    plat = np.array([m.site(f"platform_b{i + 1}").id for i in range(3)], np.int64)
    _ = mujoco
    return {"slide_q": sl, "slide_v": sv, "platform_q": np.array([pf], np.int64), "tips": tips, "plat": plat}


@njit(cache=True, nogil=True, error_model="numpy")
def _cosim_kernel(step, m_addr, d_addr, qpos, qvel, ctrl, site_xpos, sl, sv, pf, tips, plat, l_home,
                  ctrl_kind, cp, cs, act_kind, ap, acs, ident_on, ip, ist, ref, noise, t0, dt, n, gap_max,
                  out_L, out_ld, out_pose, out_Fc, out_Fa, out_m, out_flags, gap_info, sensordata, extra_idx, out_extra,
                  feed_mh, mcap, ff_on, K_load, tyre_sites, load_adr, out_ff,
                  base_on, mocap_pos, mocap_quat, mid, base_traj, frame_every, out_qpos, out_mocap,
                  lift_body, lift_N, lift_decay_s, xfrc, lift_state):
    """Run ``n`` control steps of the co-simulation; returns the number completed (``< n``: a loop
    closure drifted past ``gap_max``, see ``gap_info``).

    ``step``: ``mj_step`` (:func:`mj_step_cfunc`); ``m_addr``, ``d_addr``: the model's and data's
    addresses; ``qpos``, ``qvel``, ``ctrl``, ``site_xpos``, ``sensordata``, ``mocap_*``, ``xfrc``: the
    bindings' zero-copy views. The controller, actuator and identifier arguments are those of
    :func:`helideck.plants.engine.control_tick`.
    """
    Lm = np.empty(3)
    rp = np.empty(3)
    rv = np.empty(3)
    ra = np.empty(3)
    mh = np.zeros(3)
    me = np.zeros(3)
    Fc = np.empty(3)
    Fa = np.zeros(3)
    Fx = np.zeros(3)
    L = np.empty(3)
    ld = np.empty(3)
    nq = qpos.shape[0]
    for k in range(n):
        t = t0 + k * dt
        if base_on:  # the deck's prescribed motion drives the base (mocap weld)
            for j in range(3):
                mocap_pos[mid, j] = base_traj[k, j]
            for j in range(4):
                mocap_quat[mid, j] = base_traj[k, 3 + j]
        if frame_every > 0 and k % frame_every == 0:
            f = k // frame_every
            for j in range(nq):
                out_qpos[f, j] = qpos[j]
            for j in range(3):
                out_mocap[f, j] = mocap_pos[mid, j] if base_on else 0.0
            for j in range(4):
                out_mocap[f, 3 + j] = mocap_quat[mid, j] if base_on else (1.0 if j == 0 else 0.0)
        if lift_body >= 0:
            # rotor lift holds the helicopter's weight (a constant sink rate) until its tyres load the
            # deck, then the collective comes down linearly over lift_decay_s
            if lift_state[0] < 0.0:
                wsum = 0.0
                for j in range(4):
                    wsum += sensordata[load_adr[j]]
                if wsum > 0.01 * lift_N:
                    lift_state[0] = t
            fl = lift_N
            if lift_state.shape[0] >= 5 and lift_state[3] > 0.0 and lift_state[0] < 0.0:
                # pilot: the collective holds a constant sink rate relative to the deck (a helicopter
                # landing on a moving deck follows it), lift = m g + m k (v_deck - sink - v_heli)
                hz = int(lift_state[1])
                pz = int(lift_state[2])
                kp = lift_state[3]
                v_rel = qvel[pz] - lift_state[4] - qvel[hz]
                fl = lift_N + lift_N / 9.80665 * kp * v_rel
                if lift_state.shape[0] >= 9:
                    # and station-keeping over the touchdown point of the deck (critically damped)
                    hq = int(lift_state[5])
                    pq = int(lift_state[6])
                    for j in range(2):
                        e_p = qpos[pq + j] + lift_state[7 + j] - qpos[hq + j]
                        e_v = qvel[pz - 2 + j] - qvel[hz - 2 + j]
                        xfrc[lift_body, j] = lift_N / 9.80665 * (kp * e_v + 0.25 * kp * kp * e_p)
            if lift_state[0] >= 0.0:
                fl = lift_N * max(0.0, 1.0 - (t - lift_state[0]) / lift_decay_s)
                xfrc[lift_body, 0] = 0.0  # weight on wheels: the station keeping stops
                xfrc[lift_body, 1] = 0.0
            xfrc[lift_body, 2] = fl
        for i in range(3):
            L[i] = l_home[i] + qpos[sl[i]]
            ld[i] = qvel[sv[i]]
        # platform pose from the free joint (w, x, y, z) -> R -> (alpha, beta, gamma) of Rx Ry Rz
        p0 = pf[0]
        w = qpos[p0 + 3]
        x = qpos[p0 + 4]
        y = qpos[p0 + 5]
        z = qpos[p0 + 6]
        R00 = 1.0 - 2.0 * (y * y + z * z)
        R01 = 2.0 * (x * y - w * z)
        R02 = 2.0 * (x * z + w * y)
        R10 = 2.0 * (x * y + w * z)
        R11 = 1.0 - 2.0 * (x * x + z * z)
        R12 = 2.0 * (y * z - w * x)
        R20 = 2.0 * (x * z - w * y)
        R21 = 2.0 * (y * z + w * x)
        R22 = 1.0 - 2.0 * (x * x + y * y)
        if ff_on:
            # deck load cells: each tyre's normal load at its contact point, in the platform frame,
            # mapped to the legs by the statics at home (K_load @ [W, W x_P, W y_P])
            s0 = 0.0
            s1 = 0.0
            s2 = 0.0
            for j in range(4):
                Wj = sensordata[load_adr[j]]
                dx = site_xpos[tyre_sites[j], 0] - qpos[p0]
                dy = site_xpos[tyre_sites[j], 1] - qpos[p0 + 1]
                dz = site_xpos[tyre_sites[j], 2] - qpos[p0 + 2]
                s0 += Wj
                s1 += Wj * (R00 * dx + R10 * dy + R20 * dz)
                s2 += Wj * (R01 * dx + R11 * dy + R21 * dz)
            for i in range(3):
                Fx[i] = K_load[i, 0] * s0 + K_load[i, 1] * s1 + K_load[i, 2] * s2
                out_ff[k, i] = Fx[i]
        flags = control_tick(ctrl_kind, cp, cs, act_kind, ap, acs, ident_on, ip, ist, t, k, L, ld, noise, ref,
                             dt, Lm, rp, rv, ra, mh, me, Fc, Fa, Fx, feed_mh, mcap)
        out_pose[k, 0] = qpos[p0]
        out_pose[k, 1] = qpos[p0 + 1]
        out_pose[k, 2] = qpos[p0 + 2]
        out_pose[k, 3] = math.atan2(-R12, R22)
        out_pose[k, 4] = math.atan2(R02, math.sqrt(R00 * R00 + R01 * R01))
        out_pose[k, 5] = math.atan2(-R01, R00)
        for i in range(3):
            out_L[k, i] = L[i]
            out_ld[k, i] = ld[i]
            out_Fc[k, i] = Fc[i]
            out_Fa[k, i] = Fa[i]
            out_m[k, i] = me[i]
            ctrl[i] = Fa[i]
        out_flags[k] = flags
        for j in range(extra_idx.shape[0]):
            out_extra[k, j] = sensordata[extra_idx[j]]
        step(m_addr, d_addr)
        if k % 50 == 0:
            for i in range(3):
                dx = site_xpos[tips[i], 0] - site_xpos[plat[i], 0]
                dy = site_xpos[tips[i], 1] - site_xpos[plat[i], 1]
                dz = site_xpos[tips[i], 2] - site_xpos[plat[i], 2]
                gap = math.sqrt(dx * dx + dy * dy + dz * dz)
                if gap > gap_info[1]:
                    gap_info[1] = gap
                if not (gap <= gap_max):
                    gap_info[0] = i
                    gap_info[2] = t
                    return k + 1
    return n



def simulate_mujoco(*args):
    """Run the co-simulation kernel (:func:`_cosim_kernel`, after its ``step``; see it for the arguments)."""
    return _cosim_kernel(mj_step_cfunc(), *args)
