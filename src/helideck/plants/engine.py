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
import types

import numpy as np
from numba import njit

#: Only "approximate functions": lets LLVM fuse sin/cos into one sincos call (on this libm the values
#: were bit-identical to plain sin/cos over 1e6 samples; every accuracy test runs with it). No nnan/ninf:
#: the NaN checks must stay.
_FM = {"afn"}

from helideck.control.controllers import PID_KIND, ctrl_step
from helideck.control.identification import S_EVER_VALID, ident_step
from helideck.dynamics.actuators import IDEAL, actuator_step
from helideck.dynamics.reduced import reduced_qdd
from helideck.dynamics.rigid import NW_RIGID, rigid_accel, rigid_qdd, rigid_state
from helideck.kinematics._kernels import OK, fk_one, ik_one

__all__ = ["PLANT_REDUCED", "PLANT_RIGID", "PLANT_DECOUPLED", "PLANT_FUNCTIONS", "RK4", "SEMI_IMPLICIT_EULER",
           "simulate_kernel", "control_tick", "NW_ENGINE"]

PLANT_REDUCED = 0
PLANT_RIGID = 1
PLANT_DECOUPLED = 2
RK4 = 0
SEMI_IMPLICIT_EULER = 1
NW_ENGINE = NW_RIGID + 40  # + FK scratch (11) + q/q' copies


# Plant functions. Each plant gets its own three functions with one signature, and its own compiled loop
# (:func:`_plant_kernel`): a runtime switch over all plants inside one loop kept the rigid model's call
# alive in every loop and cost ~40 %.
# x = (q, q') for reduced/rigid, (l, l') for decoupled; q, qd, qdd are 3-element scratch arrays.


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def deriv_reduced(pp, G, g_B, x, F, dx, wk, L, ld, pose, q, qd, qdd):
    for i in range(3):
        q[i] = x[i]
        qd[i] = x[3 + i]
        dx[i] = x[3 + i]
    ok = reduced_qdd(pp, q, qd, F, qdd) != 0.0
    for i in range(3):
        dx[3 + i] = qdd[i]
    return ok


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def deriv_rigid(pp, G, g_B, x, F, dx, wk, L, ld, pose, q, qd, qdd):
    for i in range(3):
        q[i] = x[i]
        qd[i] = x[3 + i]
        dx[i] = x[3 + i]
    ok = rigid_qdd(G, pp, q, qd, F, g_B, wk, qdd, L, ld, pose)
    for i in range(3):
        dx[3 + i] = qdd[i]
    return ok


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def first_rigid(pp, G, g_B, x, F, dx, wk, L, ld, pose, q, qd, qdd):
    """First stage on the state just measured: reuse the kinematics already in ``wk``."""
    for i in range(3):
        dx[i] = x[3 + i]
    ok = rigid_accel(G, pp, F, g_B, wk, qdd, L, ld)
    for i in range(3):
        dx[3 + i] = qdd[i]
    return ok


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def deriv_decoupled(pp, G, g_B, x, F, dx, wk, L, ld, pose, q, qd, qdd):
    """``m_i l'' + b_i l' = F_i - m_i g_i``; ``pp = m(3), b(3), g_along(3)``."""
    for i in range(3):
        dx[i] = x[3 + i]
        dx[3 + i] = (F[i] - pp[3 + i] * x[3 + i]) / pp[i] - pp[6 + i]
    return True


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def measure_reduced(pp, G, g_B, x, wk, L, ld, pose, phi, q, qd):
    """Exact IK lengths and the model's own leg rates ``B_u^T q'`` (its vertical-leg assumption)."""
    if ik_one(G, x[0], x[1], x[2], pose, L) != OK:
        return False
    ld[0] = x[3] - pp[5] * x[5]
    ld[1] = x[3] - pp[6] * x[4] + pp[8] * x[5]
    ld[2] = x[3] + pp[7] * x[4] + pp[9] * x[5]
    return True


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def measure_rigid(pp, G, g_B, x, wk, L, ld, pose, phi, q, qd):
    """Exact lengths and speeds; leaves ``wk`` filled for :func:`first_rigid`."""
    for i in range(3):
        q[i] = x[i]
        qd[i] = x[3 + i]
    return rigid_state(G, pp, q, qd, g_B, wk, pose, L, ld)


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)
def measure_decoupled(pp, G, g_B, x, wk, L, ld, pose, phi, q, qd):
    """The state itself; the platform pose by the exact FK (warm-started)."""
    for i in range(3):
        L[i] = x[i]
        ld[i] = x[3 + i]
    return fk_one(G, L, phi, pose, False, 4e-14 * G[18, 2] ** 2, 40, wk[NW_RIGID:NW_RIGID + 11]) == 0


@njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM, inline="always")
def control_tick(ctrl_kind, cp, cs, act_kind, ap, acs, ident_on, ip, ist, t, k, L, ld, noise, ref, dt,
                 Lm, rp, rv, ra, mh, me, Fc, Fa, Fx, feed_mh, mcap):
    """Identifiers, controller and actuators for one step on measured ``L``, ``ld``; returns the flags.

    ``Fa`` holds the previous applied force on entry (the identifiers need it) and the new one on exit.
    ``me`` receives the identifiers' outputs (their initial guesses until a first valid estimate);
    ``mh``, what the controller uses, stays 0 (= its nominal mass) until an estimate has been valid,
    and always when ``feed_mh`` is 0 (the estimate is then only recorded). ``feed_mh`` 1: the adaptive
    PID uses the estimate for its gains and its weight feedforward; 2: for its gains only, the weight
    feedforward stays the nominal one (a measured-load feedforward ``Fx`` then carries the rest), and the
    estimate is clamped to ``mcap`` (the transient of a touchdown must not schedule the gains up 50-fold).
    ``Fx``: a measured-load feedforward per leg added to the controller's command (then clipped to
    the controller's force limit), e.g. the deck's load cells during a touchdown.
    Used by the MuJoCo co-simulation (the engine writes the same steps out inline).
    """
    for i in range(3):
        Lm[i] = L[i] + noise[k, i]
    if ident_on:
        for i in range(3):
            me[i] = ident_step(ip[i], ist[i], t, Lm[i], Fa[i])
            mh[i] = me[i] if (feed_mh > 0 and ist[i, S_EVER_VALID] > 0.5) else 0.0
            if feed_mh == 2 and mh[i] > 0.0:
                mh[i] = min(max(mh[i], cp[1 + i]), mcap[i])
    for i in range(3):
        rp[i] = ref[k, 0, i]
        rv[i] = ref[k, 1, i]
        ra[i] = ref[k, 2, i]
    flags = ctrl_step(ctrl_kind, cp, cs, Lm, ld, rp, rv, ra, mh, dt, Fc)
    fmax = cp[0]
    if feed_mh == 2 and ctrl_kind == PID_KIND and cp[7] > 0.5:
        for i in range(3):  # undo the PID's scaling of the weight feedforward by m_hat / m
            if mh[i] > 0.0:
                Fc[i] -= cp[15 + i] * (mh[i] / cp[1 + i] - 1.0)
    for i in range(3):  # the load feed-forward and the undone scaling above stay within the rating too
        f = Fc[i] + Fx[i]
        if f > fmax:
            f = fmax
            flags |= 1
        elif f < -fmax:
            f = -fmax
            flags |= 1
        Fc[i] = f
    if act_kind == IDEAL:
        for i in range(3):
            Fa[i] = Fc[i]
    else:
        for i in range(3):
            Fa[i] = actuator_step(act_kind, ap, acs[i], Fc[i], L[i], ld[i], dt)
    return flags


#: (measure, first stage, other stages) per plant kind.
PLANT_FUNCTIONS = {
    PLANT_REDUCED: (measure_reduced, deriv_reduced, deriv_reduced),
    PLANT_RIGID: (measure_rigid, first_rigid, deriv_rigid),
    PLANT_DECOUPLED: (measure_decoupled, deriv_decoupled, deriv_decoupled),
}


def _simulate_loop(pp, G, g_B, x0,
                   ctrl_kind, cp, cs,
                   act_kind, ap, acs,
                   ident_on, ip, ist,
                   ref, noise, t0, dt, n, integrator,
                   out_x, out_L, out_ld, out_pose, out_Fc, out_Fa, out_m, out_flags, x_final):
    """Run ``n`` steps. Returns the number of steps completed (``< n``: the plant left its workspace).

    The template of the per-plant kernels (:func:`_plant_kernel`): ``measure``, ``first`` and ``deriv``
    are globals of each kernel's copy, bound to the plant's functions (:data:`PLANT_FUNCTIONS`).

    ``ref`` (n, 3, 3): per step, leg [position, velocity, acceleration] x leg.
    ``integrator``: ``RK4`` (default, 4th order) or ``SEMI_IMPLICIT_EULER`` (1st order, symplectic,
    one model evaluation per step: for speed studies; it reuses the measured state).
    ``noise`` (n, 3): additive leg-length measurement noise [m].
    ``acs`` (3, na): actuator states; ``ip`` (3, np) and ``ist`` (3, ni): identifier parameters
    (each leg its own initial guess) and states. ``x_final`` receives the state after the last step,
    so a run can continue in another call (e.g. after a change of payload).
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
    me = np.zeros(3)
    k1 = np.empty(6)
    k2 = np.empty(6)
    k3 = np.empty(6)
    k4 = np.empty(6)
    xs = np.empty(6)
    Ls = np.empty(3)
    lds = np.empty(3)
    ps = np.empty(6)
    qs = np.empty(3)
    qds = np.empty(3)
    qdds = np.empty(3)
    rp = np.empty(3)
    rv = np.empty(3)
    ra = np.empty(3)
    for k in range(n):
        t = t0 + k * dt
        if not measure(pp, G, g_B, x, wk, L, ld, pose, phi, qs, qds):
            x_final[:] = x
            return k
        # Same steps as control_tick, written out: calling it here (even inlined) cost ~1.8x per step
        # in this loop (measured: 263 vs 460 ns, RK4, reduced plant); the MuJoCo loop, dominated by
        # mj_step, uses control_tick.
        for i in range(3):
            Lm[i] = L[i] + noise[k, i]
        if ident_on:
            for i in range(3):
                me[i] = ident_step(ip[i], ist[i], t, Lm[i], Fa[i])
                mh[i] = me[i] if ist[i, S_EVER_VALID] > 0.5 else 0.0
        for i in range(3):
            rp[i] = ref[k, 0, i]
            rv[i] = ref[k, 1, i]
            ra[i] = ref[k, 2, i]
        flags = ctrl_step(ctrl_kind, cp, cs, Lm, ld, rp, rv, ra, mh, dt, Fc)
        if act_kind == IDEAL:
            for i in range(3):
                Fa[i] = Fc[i]
        else:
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
            out_m[k, i] = me[i]
        out_flags[k] = flags
        # the first stage is evaluated on the measured state (the rigid plant reuses its kinematics)
        if not first(pp, G, g_B, x, Fa, k1, wk, L, ld, pose, qs, qds, qdds):
            x_final[:] = x
            return k
        if integrator == SEMI_IMPLICIT_EULER:
            for i in range(3):
                x[3 + i] += dt * k1[3 + i]
                x[i] += dt * x[3 + i]
            continue
        # RK4, forces held
        for i in range(6):
            xs[i] = x[i] + 0.5 * dt * k1[i]
        if not deriv(pp, G, g_B, xs, Fa, k2, wk, Ls, lds, ps, qs, qds, qdds):
            x_final[:] = x
            return k
        for i in range(6):
            xs[i] = x[i] + 0.5 * dt * k2[i]
        if not deriv(pp, G, g_B, xs, Fa, k3, wk, Ls, lds, ps, qs, qds, qdds):
            x_final[:] = x
            return k
        for i in range(6):
            xs[i] = x[i] + dt * k3[i]
        if not deriv(pp, G, g_B, xs, Fa, k4, wk, Ls, lds, ps, qs, qds, qdds):
            x_final[:] = x
            return k
        for i in range(6):
            x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i])
    x_final[:] = x
    return n


def _plant_kernel(kind: int):
    """The closed-loop kernel of one plant: a copy of :func:`_simulate_loop` whose globals ``measure``,
    ``first``, ``deriv`` are the plant's functions, compiled and cached by numba.

    Why a copy with its own globals: numba compiles a call to a global jitted function directly (as fast
    as the plant written into the loop), and caches a function whose arguments are plain arrays and
    numbers. The alternatives were each measured (one run, 10 s of the default roll, best of 3):

    * the plant's functions as arguments (the kernel before): fast (reduced 4.5 ms, rigid 22.5 ms,
      decoupled 3.0 ms), but numba types a function argument by the dispatcher object, whose pickle
      changes from process to process, so the cache never hit (its index grew by three entries every
      run) and every process compiled it again, 12-23 s per plant;
    * the plant as an integer and a branch to its functions: cached, but 1.2-1.9x slower per step even
      with the branch on a constant (reduced 7.7 ms, rigid 25.8 ms, decoupled 3.7 ms);
    * a closure over the functions: as fast, and never cached for the same reason as the arguments.

    Each copy has its own qualified name, so its cache index is its own file (the code is the same for
    the three; numba's key would not tell them apart). numba refreshes the cache when this file changes.
    """
    measure, first, deriv = PLANT_FUNCTIONS[kind]
    name = f"_simulate_{('reduced', 'rigid', 'decoupled')[kind]}"
    g = dict(globals(), measure=measure, first=first, deriv=deriv)
    f = types.FunctionType(_simulate_loop.__code__, g, name)
    f.__qualname__ = name
    f.__doc__ = _simulate_loop.__doc__
    return njit(cache=True, nogil=True, error_model="numpy", fastmath=_FM)(f)


_KERNELS = {kind: _plant_kernel(kind) for kind in PLANT_FUNCTIONS}


def simulate_kernel(kind: int, *args):
    """Run ``n`` steps of the closed loop on plant ``kind`` (:data:`PLANT_REDUCED`, :data:`PLANT_RIGID`,
    :data:`PLANT_DECOUPLED`). ``args``: those of :func:`_simulate_loop` (``pp, G, g_B, x0, ctrl_kind,
    cp, cs, act_kind, ap, acs, ident_on, ip, ist, ref, noise, t0, dt, n, integrator, out_x, out_L,
    out_ld, out_pose, out_Fc, out_Fa, out_m, out_flags, x_final``). Returns the number of steps
    completed (``< n``: the plant left its workspace)."""
    try:
        kernel = _KERNELS[kind]
    except KeyError:
        raise ValueError(f"plant kind = {kind!r}: one of {sorted(_KERNELS)}") from None
    return kernel(*args)

