"""Algebraic mass identification (thesis 4.49-4.57, re-derived in docs/identification.md).

Every acceptance test runs the identifier on an independently simulated actuator
``m (x'' + g) + b x' = F`` with b != 0 and non-zero initial position and velocity:
either the exact closed-form response to a multi-sine force (open loop) or a
scipy ``solve_ivp`` (DOP853, rtol 1e-11) closed loop with a PD tracking controller.
Sampling 1 kHz.
"""

import math

import numpy as np
import pytest
from numba import njit
from scipy.integrate import quad, solve_ivp

from helideck.control import identification as ID
from helideck.control.identification import (
    AlgebraicIdentifier,
    IdentifierParams,
    IdentStatus,
    ident_reset,
    ident_step,
    identify_offline,
)
from helideck.control.trajectory import rest_to_rest_profile
from helideck.errors import ParameterError

G = 9.81
B = 15.0  # N s/m
DT = 1e-3

# multi-sine force: amplitudes [N], frequencies [rad/s], phases [rad]
FA = np.array([6.0, 4.0, 3.0, 2.0])
FW = 2 * np.pi * np.array([1.1, 2.3, 4.1, 6.7])
FP = np.array([0.3, 1.1, 2.0, 0.7])


def open_loop(t, m, b, g, x0, v0, t_start=0.0, f0=None):
    """Exact response of m (x'' + g) + b x' = F to F = f0 + sum A sin(w t + p), x(t_start) = x0, x'(t_start) = v0.

    Returns x, v, a, F at the times t.
    """
    t = np.asarray(t, dtype=float)
    f0 = m * g if f0 is None else f0
    e = np.exp(1j * (FW[:, None] * t + FP[:, None]))
    z = FA[:, None] / (b + 1j * m * FW[:, None])
    drift = (f0 - m * g) / b
    xp = drift * t + np.imag(e * z / (1j * FW[:, None])).sum(0)
    vp = drift + np.imag(e * z).sum(0)
    ap = np.imag(1j * FW[:, None] * e * z).sum(0)
    es = np.exp(1j * (FW * t_start + FP))
    zs = FA / (b + 1j * m * FW)
    xps = drift * t_start + np.imag(es * zs / (1j * FW)).sum()
    vps = drift + np.imag(es * zs).sum()
    c = b / m
    c2 = (vps - v0) / c
    c1 = x0 - xps - c2
    h = np.exp(-c * (t - t_start))
    x = xp + c1 + c2 * h
    v = vp - c * c2 * h
    a = ap + c * c * c2 * h
    F = f0 + (FA[:, None] * np.sin(FW[:, None] * t + FP[:, None])).sum(0)
    return x, v, a, F


def closed_loop(t, masses, t_change, x0, v0, ref, g=G, b=B, m_ctrl=3.08, kp=212.0, kd=22.0):
    """PD tracking of ``ref(t) -> (x_d, v_d, a_d)`` with gravity feed-forward on a nominal mass ``m_ctrl``.

    ``F = m_ctrl (a_d + kd (v_d - v) + kp (x_d - x) + g) + b v`` (thesis 4.60 without the integral);
    the plant mass is ``masses[0]`` before ``t_change`` and ``masses[1]`` after (x, v continuous).
    """
    def force(tt, x, v):
        xd, vd, ad = ref(tt)
        return m_ctrl * (ad + kd * (vd - v) + kp * (xd - x) + g) + b * v

    xs = np.empty_like(t)
    vs = np.empty_like(t)
    cuts = [t[0], t[-1]] if t_change is None else [t[0], t_change, t[-1]]
    y = np.array([x0, v0])
    for i in range(len(cuts) - 1):
        m = masses[i]
        a, e = cuts[i], cuts[i + 1]
        mask = (t >= a) & ((t < e) if i < len(cuts) - 2 else (t <= e))
        sol = solve_ivp(lambda tt, yy: [yy[1], (force(tt, yy[0], yy[1]) - b * yy[1]) / m - g], (a, e), y,
                        method="DOP853", rtol=1e-11, atol=1e-13, t_eval=t[mask], dense_output=True)
        xs[mask], vs[mask] = sol.y
        y = sol.sol(e)
    return xs, vs, force(t, xs, vs)


AM = np.array([4e-3, 3e-3, 2e-3, 1.5e-3])
WM = 2 * np.pi * np.array([0.9, 1.7, 3.1, 5.3])
PM = np.array([0.2, 1.3, 2.1, 0.4])


def multisine_ref(t):
    tt = np.asarray(t, dtype=float)[..., None]
    arg = WM * tt + PM
    return ((AM * np.sin(arg)).sum(-1), (AM * WM * np.cos(arg)).sum(-1), (-AM * WM**2 * np.sin(arg)).sum(-1))


def rel_err(est, true):
    return np.abs(np.asarray(est) / true - 1.0)


# ------------------------------------------------------------------ the simulator and the derivation
def test_open_loop_simulator_is_exact():
    t = np.linspace(0.0, 3.0, 301)
    m, b = 3.0, B
    x, v, a, F = open_loop(t, m, b, G, 0.012, -0.03)
    assert m * (a + G) + b * v == pytest.approx(F, abs=1e-12)
    assert (x[0], v[0]) == pytest.approx((0.012, -0.03), abs=1e-15)
    # v is the derivative of x
    xh, *_ = open_loop(t + 1e-6, m, b, G, 0.012, -0.03)
    xl, *_ = open_loop(t - 1e-6, m, b, G, 0.012, -0.03)
    assert (xh - xl) / 2e-6 == pytest.approx(v, abs=1e-8)


@pytest.mark.parametrize("order", [2, 3])
def test_derived_identity_holds_and_printed_4_55_does_not(order):
    """m D + b Q = P with the kernels of 1/s^n (scipy quad, not the kernel's moments), any t0."""
    m, b, g = 3.0, B, G
    t0 = 0.37  # mid-motion: x(t0), x'(t0) are whatever the plant has there

    def sig(s):
        x, _, _, F = open_loop(np.array([s]), m, b, g, 0.012, -0.03)
        return x[0], F[0]

    def integ(f, tau):
        return quad(f, 0.0, tau, epsabs=0, epsrel=1e-13, limit=200)[0]

    for tau in (0.05, 0.2, 0.6):
        X = lambda s: sig(t0 + s)[0]  # noqa: E731
        F = lambda s: sig(t0 + s)[1]  # noqa: E731
        if order == 2:  # kernels: 1/s -> 1, 1/s^2 -> (tau - s)
            D = tau**2 * X(tau) - 4 * integ(lambda s: s * X(s), tau) + 2 * integ(lambda s: (tau - s) * X(s), tau) \
                + g * tau**4 / 12
            Q = -2 * integ(lambda s: (tau - s) * s * X(s), tau) + integ(lambda s: s**2 * X(s), tau)
            P = integ(lambda s: (tau - s) * s**2 * F(s), tau)
            # the printed (4.55): + 4 int, - 2b int int, no gravity
            lhs = 2 * integ(lambda s: (tau - s) * X(s), tau) + 4 * integ(lambda s: s * X(s), tau) + tau**2 * X(tau)
            rhs = P - 2 * b * integ(lambda s: (tau - s) * s * X(s), tau) - b * integ(lambda s: s**2 * X(s), tau)
            assert abs(rhs / lhs / m - 1) > 0.5
        else:  # 1/s^3 -> (tau - s)^2 / 2
            D = integ(lambda s: s**2 * X(s), tau) - 4 * integ(lambda s: (tau - s) * s * X(s), tau) \
                + integ(lambda s: (tau - s) ** 2 * X(s), tau) + g * tau**5 / 60
            Q = -integ(lambda s: (tau - s) ** 2 * s * X(s), tau) + integ(lambda s: (tau - s) * s**2 * X(s), tau)
            P = integ(lambda s: 0.5 * (tau - s) ** 2 * s**2 * F(s), tau)
        assert m * D + b * Q == pytest.approx(P, rel=1e-9)
        assert (P - b * Q) / D == pytest.approx(m, rel=1e-8)


# ------------------------------------------------------------------ acceptance (1): noise-free, 1 % by 0.1 s
@pytest.mark.parametrize("g", [G, 0.0])
@pytest.mark.parametrize("mode, order", [("lsq", 3), ("lsq", 2), ("ratio", 2), ("ratio", 3)])
def test_noise_free_within_1pct_by_0p1s(g, mode, order):
    m = 3.0
    t = np.arange(0.0, 3.0, DT)
    x, _, _, F = open_loop(t, m, B, g, 0.012, -0.03)
    prm = IdentifierParams(gravity_m_s2=g, damping_N_s_m=B, mass_guess_kg=8.0, mode=mode, order=order)
    est = identify_offline(t, x, F, prm)
    after = t >= 0.1 - 1e-12
    assert rel_err(est[after], m).max() < 0.01
    assert rel_err(est[after], m).max() < 1e-5  # measured: <= 1.4e-6 (ratio, n=2, g=0)


# ------------------------------------------------------------------ acceptance (2): noise, 2 % by 0.25 s
@pytest.mark.parametrize("g", [G, 0.0])
@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_noisy_within_2pct_by_0p25s_and_stays(g, seed):
    """0.05 mm RMS position noise; the estimate stays within 2 % over [0.25, 8] s (no false restarts)."""
    m = 3.0
    t = np.arange(0.0, 8.0, DT)
    x, _, _, F = open_loop(t, m, B, g, 0.012, -0.03)
    xn = x + 5e-5 * np.random.default_rng(seed).standard_normal(t.size)
    prm = IdentifierParams(gravity_m_s2=g, damping_N_s_m=B, mass_guess_kg=20.0)
    tr = identify_offline(t, xn, F, prm, full=True)
    after = t >= 0.25 - 1e-12
    assert rel_err(tr.mass_kg[after], m).max() < 0.02
    assert rel_err(tr.mass_kg[after], m).max() < 0.01  # measured <= 5.3e-3 over 20 seeds (g = 0)
    assert not np.any(tr.status == IdentStatus.RESTARTED)
    assert np.all(tr.status[after] == IdentStatus.VALID)


# ------------------------------------------------------------------ acceptance (3): mass step, restart by itself
@pytest.mark.parametrize("t_change", [2.05, 2.4, 2.737])
@pytest.mark.parametrize("g, noise", [(G, 5e-5), (G, 0.0), (0.0, 0.0)])
def test_mass_step_restart_fires_and_reidentifies(t_change, g, noise):
    """3 kg -> 3 kg + 2.5 kg (helicopter share) during PD tracking; nobody calls reset."""
    m1, m2 = 3.0, 5.5
    t = np.arange(0.0, 4.5, DT)
    x, _, F = closed_loop(t, (m1, m2), t_change, 0.02, -0.1, multisine_ref, g=g)
    xn = x + noise * np.random.default_rng(5).standard_normal(t.size)
    ident = AlgebraicIdentifier(IdentifierParams(gravity_m_s2=g, damping_N_s_m=B, mass_guess_kg=8.0))
    est = np.empty(t.size)
    st = np.empty(t.size, dtype=int)
    for k in range(t.size):
        est[k], st[k] = ident.step(t[k], xn[k], F[k])
    restarts = t[st == IdentStatus.RESTARTED]
    assert restarts.size >= 1 and ident.change_restarts == restarts.size
    assert np.all(restarts > t_change)  # no false alarm before the step
    t_r = restarts[0]
    assert t_r - t_change < 0.45  # measured 0.05-0.38 s over 20 step times
    assert ident.last_change_time_s == restarts[-1]
    before = (t >= 0.25) & (t < t_change)
    assert rel_err(est[before], m1).max() < 0.02
    after = t >= t_r + 0.3
    assert rel_err(est[after], m2).max() < 0.02
    # the hand-over happens change_age_s after the restart
    settled = t >= t_r + ident.params.change_age_s + 2e-3
    assert rel_err(est[settled], m2).max() < 0.02


# ------------------------------------------------------------------ initial conditions, warm-up, conditioning
@pytest.mark.parametrize("g, t_from, mode, order, tol", [
    (G, 0.05, "lsq", 3, 1e-9), (G, 0.05, "lsq", 2, 1e-9), (G, 0.05, "ratio", 3, 1e-9), (G, 0.05, "ratio", 2, 1e-9),
    (0.0, 0.05, "lsq", 3, 1e-9), (0.0, 0.05, "lsq", 2, 1e-9),
    # ratio with g = 0: D(t) crosses zero, where N/D amplifies the O(h^6) quadrature error
    (0.0, 0.05, "ratio", 3, 1e-8), (0.0, 0.05, "ratio", 2, 1e-8),
])
def test_independent_of_initial_conditions(g, t_from, mode, order, tol):
    """Same force, different (x0, v0): the estimates agree from t0 + eps on (eps = 0.05 s)."""
    m = 3.0
    t = np.arange(0.0, 2.0, DT)
    prm = IdentifierParams(gravity_m_s2=g, damping_N_s_m=B, epsilon_s=t_from, mass_guess_kg=8.0, mode=mode,
                           order=order)
    x_ref, _, _, F = open_loop(t, m, B, g, 0.012, -0.03)
    ref = identify_offline(t, x_ref, F, prm, full=True)
    valid = (t >= t_from - 1e-12) & (ref.status == IdentStatus.VALID)
    assert valid.sum() > 0.95 * (t >= t_from).sum()
    for x0, v0 in [(-0.2, 0.4), (0.1, -0.5), (0.012, 0.3), (0.55, 0.0)]:
        x, _, _, F2 = open_loop(t, m, B, g, x0, v0)
        assert np.array_equal(F, F2)
        est = identify_offline(t, x, F, prm)
        assert np.abs(est[valid] / ref.mass_kg[valid] - 1).max() < tol


def test_position_offset_cancels_exactly():
    t = np.arange(0.0, 1.0, DT)
    x, _, _, F = open_loop(t, 3.0, B, G, 0.0, 0.1)
    prm = IdentifierParams(gravity_m_s2=G, damping_N_s_m=B)
    a = identify_offline(t, x, F, prm)
    b = identify_offline(t, x + 0.6131, F, prm)  # the same signal measured from another origin
    assert np.abs(b / a - 1).max() < 1e-12


@pytest.mark.parametrize("guess", [8.0, 30.0, 20.0])
def test_warming_up_returns_the_guess(guess):
    t = np.arange(0.0, 0.2, DT)
    x, _, _, F = open_loop(t, 3.0, B, G, 0.012, -0.03)
    prm = IdentifierParams(gravity_m_s2=G, damping_N_s_m=B, mass_guess_kg=guess, epsilon_s=0.03)
    ident = AlgebraicIdentifier(prm, t0=0.01)
    out = [ident.step(t[k], x[k], F[k]) for k in range(t.size)]
    m = np.array([o[0] for o in out])
    st = np.array([o[1] for o in out])
    warm = t < 0.01 + 0.03 - 1e-12
    assert np.all(m[warm] == guess)
    assert np.all(st[warm] == IdentStatus.WARMING_UP)
    assert np.all(st[~warm] == IdentStatus.VALID)
    assert rel_err(m[~warm], 3.0).max() < 1e-6


def test_ill_conditioned_without_excitation_then_valid():
    """g = 0: the actuator rests on its reference (F = 0, x constant) until a move starts at 0.5 s."""
    m = 3.0
    t = np.arange(0.0, 2.0, DT)
    ti, tf = 0.5, 1.5

    def ref(tt):
        r = rest_to_rest_profile(np.atleast_1d(tt), ti, tf, 0.15, 0.2)
        sel = (lambda a: a) if np.ndim(tt) else (lambda a: a[0])
        return sel(r.position), sel(r.velocity), sel(r.acceleration)

    x, _, F = closed_loop(t, (m,), None, 0.15, 0.0, ref, g=0.0)
    assert np.abs(x[t <= ti] - 0.15).max() < 1e-12 and np.abs(F[t <= ti]).max() < 1e-9
    prm = IdentifierParams(gravity_m_s2=0.0, damping_N_s_m=B, mass_guess_kg=8.0)
    tr = identify_offline(t, x, F, prm, full=True)
    rest = (t >= 0.02) & (t <= ti)
    assert np.all(tr.status[rest] == IdentStatus.ILL_CONDITIONED)
    assert np.all(tr.mass_kg[t <= ti] == 8.0)
    late = t >= ti + 0.2
    assert np.all(tr.status[late] == IdentStatus.VALID)
    assert rel_err(tr.mass_kg[late], m).max() < 1e-5


def test_holds_the_estimate_when_the_excitation_stops():
    """g = 0 (SOMIM runs): a rest-to-rest move under PD, then rest; the identified value is kept."""
    m = 3.0
    t = np.arange(0.0, 12.0, DT)
    ti, tf = 0.2, 1.2

    def ref(tt):
        r = rest_to_rest_profile(np.atleast_1d(tt), ti, tf, 0.15, 0.2)
        sel = (lambda a: a) if np.ndim(tt) else (lambda a: a[0])
        return sel(r.position), sel(r.velocity), sel(r.acceleration)

    x, _, F = closed_loop(t, (m,), None, 0.15, 0.0, ref, g=0.0)
    prm = IdentifierParams(gravity_m_s2=0.0, damping_N_s_m=B, mass_guess_kg=8.0, min_excitation_m=1e-7)
    ident = AlgebraicIdentifier(prm)
    est = np.empty(t.size)
    st = np.empty(t.size, dtype=int)
    ages = np.zeros(t.size)
    for k in range(t.size):
        est[k], st[k] = ident.step(t[k], x[k], F[k])
        s = ident.state
        if s[ID.S_OUT_BANK] >= 0:
            ages[k] = t[k] - s[ID.HDR + int(s[ID.S_OUT_BANK]) * ID.BANK + ID.B_T0]
    assert np.all(est[t < ti] == 8.0)  # at rest from the start: nothing to identify yet
    moving = (t >= ti + 0.1)
    assert rel_err(est[moving], m).max() < 1e-4
    # after the move the restarts are postponed: the output bank grows older than a window ...
    assert ages.max() > 2.0
    # ... until the hard limit (8 windows), then the value is held, flagged ILL_CONDITIONED
    assert np.all(st[t > 10.0] == IdentStatus.ILL_CONDITIONED)
    assert rel_err(est[t > 10.0], m).max() < 1e-4


# ------------------------------------------------------------------ thesis scenario
@pytest.mark.parametrize("m_true", [3.0, 56.1 / 3.0])  # wood platform 9 kg / aluminium 56.1 kg per actuator
def test_thesis_scenario_guesses_do_not_matter(m_true):
    """Rest-to-rest move (4.65) tracked by PD (Table 5.4 gains, controller mass 3.08 kg); guesses 8, 30, 20 kg."""
    t = np.arange(0.0, 3.0, DT)
    ti, tf, zi, zf = 0.5, 2.5, 0.15, 0.25

    def ref(tt):
        r = rest_to_rest_profile(np.atleast_1d(tt), ti, tf, zi, zf)
        return r.position if np.ndim(tt) else r.position[0], \
            r.velocity if np.ndim(tt) else r.velocity[0], r.acceleration if np.ndim(tt) else r.acceleration[0]

    x, _, F = closed_loop(t, (m_true,), None, 0.16, 0.05, ref)
    runs = {}
    for guess in (8.0, 30.0, 20.0):
        prm = IdentifierParams(gravity_m_s2=G, damping_N_s_m=B, mass_guess_kg=guess)
        runs[guess] = identify_offline(t, x, F, prm, full=True)
        warm = runs[guess].status == IdentStatus.WARMING_UP
        assert np.all(runs[guess].mass_kg[warm] == guess)
    valid = runs[8.0].status != IdentStatus.WARMING_UP
    for guess in (30.0, 20.0):
        assert np.array_equal(runs[guess].status, runs[8.0].status)
        assert np.array_equal(runs[guess].mass_kg[valid], runs[8.0].mass_kg[valid])
    assert rel_err(runs[8.0].mass_kg[t >= 0.1], m_true).max() < 0.01
    assert rel_err(runs[8.0].mass_kg[t >= ti + 0.1], m_true).max() < 1e-6


# ------------------------------------------------------------------ joint damping
def test_joint_mass_and_damping():
    m, b = 3.0, B
    t = np.arange(0.0, 3.0, DT)
    x, _, _, F = open_loop(t, m, b, G, 0.012, -0.03)
    prm = IdentifierParams(gravity_m_s2=G, damping_N_s_m=1.0, estimate_damping=True, mass_guess_kg=8.0)
    tr = identify_offline(t, x, F, prm, full=True)
    late = t >= 0.1
    assert rel_err(tr.mass_kg[late], m).max() < 1e-5
    assert rel_err(tr.damping_N_s_m[late], b).max() < 1e-4
    assert np.all(tr.damping_N_s_m[tr.status == IdentStatus.WARMING_UP] == 1.0)
    xn = x + 5e-5 * np.random.default_rng(2).standard_normal(t.size)
    trn = identify_offline(t, xn, F, prm, full=True)
    late = t >= 0.5
    assert rel_err(trn.mass_kg[late], m).max() < 0.02
    assert rel_err(trn.damping_N_s_m[late], b).max() < 0.1


def zoh_closed_loop(t, m, b, g, x0, v0, ref, m_ctrl=3.08, kp=212.0, kd=22.0):
    """Digital PD: u_k computed from the sample at t_k and held until t_k+1; exact propagation in between."""
    x = np.empty(t.size)
    u = np.empty(t.size)
    c = b / m
    xk, vk = x0, v0
    for k in range(t.size):
        x[k] = xk
        xd, vd, ad = (float(a) for a in ref(t[k]))
        u[k] = m_ctrl * (ad + kd * (vd - vk) + kp * (xd - xk) + g) + b * vk
        if k + 1 < t.size:
            h = t[k + 1] - t[k]
            e = math.exp(-c * h)
            vinf = (u[k] - m * g) / b  # terminal velocity under the held force
            xk, vk = xk + vinf * h + (vk - vinf) * (1.0 - e) / c, vinf + (vk - vinf) * e
    return x, u


@pytest.mark.parametrize("g", [G, 0.0])
def test_zero_order_hold_force(g):
    """A 1 kHz digital controller holds F between samples: force_zoh integrates it exactly."""
    m = 3.0
    t = np.arange(0.0, 4.0, DT)
    x, u = zoh_closed_loop(t, m, B, g, 0.02, -0.1, multisine_ref)
    exact = identify_offline(t, x, u, IdentifierParams(gravity_m_s2=g, damping_N_s_m=B, force_zoh=True))
    smooth = identify_offline(t, x, u, IdentifierParams(gravity_m_s2=g, damping_N_s_m=B))
    assert rel_err(exact[t >= 0.1], m).max() < 1e-6  # measured 1.5e-7 (g = 0)
    # treating the held force as smooth costs a half-sample lag: measured 0.2 % (g = 9.81) to 4 % (g = 0)
    assert rel_err(smooth[t >= 0.1], m).max() > 100 * rel_err(exact[t >= 0.1], m).max()


def test_nonuniform_sampling():
    m = 3.0
    rng = np.random.default_rng(4)
    t = np.cumsum(rng.uniform(0.7e-3, 1.3e-3, 2000))
    t -= t[0]
    x, _, _, F = open_loop(t, m, B, 0.0, 0.012, -0.03)
    est = identify_offline(t, x, F, IdentifierParams(damping_N_s_m=B))
    assert rel_err(est[t >= 0.1], m).max() < 1e-5


def test_periodic_restarts_keep_two_staggered_banks():
    t = np.arange(0.0, 5.0, DT)
    x, _, _, F = open_loop(t, 3.0, B, G, 0.0, 0.0)
    ident = AlgebraicIdentifier(IdentifierParams(gravity_m_s2=G, damping_N_s_m=B, window_s=1.0))
    ages = []
    for k in range(t.size):
        ident.step(t[k], x[k], F[k])
        s = ident.state
        out = int(s[ID.S_OUT_BANK])
        ages.append(t[k] - s[ID.HDR + out * ID.BANK + ID.B_T0])
    ages = np.array(ages)
    assert ident.periodic_restarts == 8  # bank 0 at 1, 2, 3, 4 s; bank 1 at 1.5, 2.5, 3.5, 4.5 s
    assert ident.change_restarts == 0
    assert np.all(ages[t >= 1.0] >= 0.5 - 1e-9)  # the output bank is always at least half a window old
    assert np.all(ages <= 1.0 + 1e-9)


# ------------------------------------------------------------------ the kernel inside a numba engine
@njit(cache=False)
def _engine(p, s, t, x, u, out):
    ident_reset(p, s, t[0])
    for k in range(t.shape[0]):
        out[k] = ident_step(p, s, t[k], x[k], u[k])


def test_kernel_runs_inside_a_numba_loop_and_matches_the_class():
    t = np.arange(0.0, 1.0, DT)
    x, _, _, F = open_loop(t, 3.0, B, G, 0.012, -0.03)
    ident = AlgebraicIdentifier(IdentifierParams(gravity_m_s2=G, damping_N_s_m=B), t0=0.0)
    p = ident.pack()
    assert p.shape == (ID.P_SIZE,) and ident.state_size == ID.STATE_SIZE
    s = np.empty(ident.state_size)
    out = np.empty(t.size)
    _engine(p, s, t, x, F, out)
    ref = np.array([ident.step(t[k], x[k], F[k])[0] for k in range(t.size)])
    assert np.array_equal(out, ref)
    assert np.array_equal(s, ident.state, equal_nan=True)
    # bad input is flagged without touching the state
    before = s.copy()
    m = ident_step(p, s, t[-1], 0.0, 0.0)  # same time again
    assert m == before[ID.S_MASS] and s[ID.S_STATUS] == ID.BAD_INPUT
    s[ID.S_STATUS] = before[ID.S_STATUS]
    assert np.array_equal(s, before, equal_nan=True)
    ident_step(p, s, t[-1] + DT, math.nan, 0.0)
    assert s[ID.S_STATUS] == ID.BAD_INPUT


# ------------------------------------------------------------------ bad input
def test_bad_inputs_raise_typed_errors():
    ident = AlgebraicIdentifier(IdentifierParams())
    ident.step(0.0, 0.0, 0.0)
    for args, name in [((math.nan, 0.0, 0.0), "t"), ((0.1, math.nan, 0.0), "x"), ((0.1, 0.0, math.inf), "u")]:
        with pytest.raises(ParameterError) as e:
            ident.step(*args)
        assert e.value.name == name
    with pytest.raises(ParameterError, match="previous sample") as e:
        ident.step(0.0, 0.0, 0.0)  # dt = 0
    assert e.value.name == "t"
    with pytest.raises(ParameterError, match="previous sample"):
        ident.step(-0.001, 0.0, 0.0)  # dt < 0
    with pytest.raises(ParameterError, match="t0"):
        ident.reset(math.nan)
    t = np.arange(5) * DT
    with pytest.raises(ParameterError, match=r"t\[3\]"):
        identify_offline(np.array([0.0, 1e-3, 2e-3, 2e-3, 4e-3]), np.zeros(5), np.zeros(5))
    with pytest.raises(ParameterError, match=r"x\[2\]"):
        identify_offline(t, np.array([0, 0, math.nan, 0, 0.0]), np.zeros(5))
    with pytest.raises(ParameterError, match="shape"):
        identify_offline(t, np.zeros(4), np.zeros(5))


@pytest.mark.parametrize("kwargs, name", [
    ({"epsilon_s": -0.01}, "epsilon_s"),
    ({"epsilon_s": 0.0}, "epsilon_s"),
    ({"epsilon_s": math.nan}, "epsilon_s"),
    ({"damping_N_s_m": -1.0}, "damping_N_s_m"),
    ({"mass_guess_kg": 0.0}, "mass_guess_kg"),
    ({"gravity_m_s2": math.inf}, "gravity_m_s2"),
    ({"window_s": 0.03}, "window_s"),
    ({"change_age_s": 0.6}, "change_age_s"),
    ({"change_age_s": 0.01}, "change_age_s"),
    ({"change_tol": -0.1}, "change_tol"),
    ({"min_excitation_m": 0.0}, "min_excitation_m"),
    ({"order": 4}, "order"),
    ({"mode": "kalman"}, "mode"),
    ({"mode": "ratio", "estimate_damping": True}, "mode"),
    ({"min_independence": 1.0}, "min_independence"),
    ({"max_window_s": 0.5}, "max_window_s"),
    ({"change_min_excitation_m": 1e-6}, "change_min_excitation_m"),
])
def test_bad_params_raise_typed_errors(kwargs, name):
    with pytest.raises(ParameterError) as e:
        IdentifierParams(**kwargs)
    assert e.value.name == name
    assert e.value.limit  # names the rule it broke


def test_params_pack_layout():
    prm = IdentifierParams(gravity_m_s2=-9.81, damping_N_s_m=12.0, epsilon_s=0.04, window_s=math.inf,
                           mass_guess_kg=7.0, order=2, mode="ratio")
    p = prm.pack()
    assert not p.flags.writeable
    assert p[ID.P_GRAVITY] == -9.81 and p[ID.P_DAMPING] == 12.0 and p[ID.P_EPSILON] == 0.04
    assert p[ID.P_WINDOW] == math.inf and p[ID.P_MASS_GUESS] == 7.0 and p[ID.P_ORDER] == 2
    assert p[ID.P_MODE] == ID.MODE_RATIO and p[ID.P_MAX_AGE] == math.inf
    assert p[ID.P_CHANGE_EXC] == 20 * p[ID.P_MIN_EXCITATION] and p[ID.P_FORCE_ZOH] == 0.0
    # window = inf: one bank, never restarts
    t = np.arange(0.0, 3.0, DT)
    x, _, _, F = open_loop(t, 3.0, B, G, 0.0, 0.0)
    ident = AlgebraicIdentifier(IdentifierParams(gravity_m_s2=G, damping_N_s_m=B, window_s=math.inf))
    for k in range(t.size):
        ident.step(t[k], x[k], F[k])
    assert ident.periodic_restarts == 0 and ident.state[ID.HDR + ID.BANK + ID.B_ACTIVE] == 0
