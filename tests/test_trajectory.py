"""Rest-to-rest trajectories (thesis 4.65-4.66) and their exact-IK leg-length images."""

import math

import numpy as np
import pytest
from numpy.polynomial import Polynomial

from helideck.control.trajectory import (
    THESIS_GAMMA,
    joint_reference,
    peak_speed_factor,
    rest_to_rest,
    rest_to_rest_profile,
    rest_to_rest_symmetric,
    unit_profile,
)
from helideck.errors import AngleLimitError, ParameterError, StrokeLimitError

GAMMA = THESIS_GAMMA


def _thesis_poly(sign6=-1.0):
    """s(mu) = mu^5 (g1 - g2 mu + g3 mu^2 - g4 mu^3 + g5 mu^4 -/+ g6 mu^5), built from (4.65)."""
    g1, g2, g3, g4, g5, g6 = GAMMA
    return Polynomial([0, 0, 0, 0, 0, g1, -g2, g3, -g4, g5, sign6 * g6])


SYMMETRIC = Polynomial([0, 0, 0, 0, 0, 126, -420, 540, -315, 70])
MU = Polynomial([0, 1])


def test_thesis_polynomial_boundary_derivatives_symbolic():
    s = _thesis_poly()
    assert s.degree() == 10
    assert s(0.0) == 0.0 and s(1.0) == 1.0
    for k in range(1, 5):  # velocity, acceleration, jerk, snap vanish at both ends
        assert s.deriv(k)(0.0) == 0.0, k
        assert s.deriv(k)(1.0) == 0.0, k
    # one order more at the end than at the start: the profile is not symmetric
    assert s.deriv(5)(0.0) == pytest.approx(1260 * math.factorial(4))
    assert s.deriv(5)(1.0) == 0.0
    assert s.deriv(6)(1.0) != 0.0
    # closed form of the derivative: s' = 1260 mu^4 (1 - mu)^5
    closed = 1260 * MU**4 * (1 - MU) ** 5
    assert np.allclose(s.deriv().coef, closed.coef, rtol=0, atol=1e-9)


def test_printed_sign_of_gamma6_and_printed_middle_case_are_typos():
    # (4.65) prints "... + gamma6 mu^5": with + the move does not end at z_f
    assert _thesis_poly(+1.0)(1.0) == pytest.approx(253.0)
    # (4.66) prints sigma(t) z_f for t_i <= t < t_f: at t_i that is 252 z_f, not z_i
    zi, zf = 0.2, 0.5
    sigma0 = GAMMA[0]
    assert sigma0 * zf != pytest.approx(zi)
    r = rest_to_rest_profile([0.0, 1e-12], 0.0, 2.0, zi, zf)
    assert r.position == pytest.approx([zi, zi], abs=1e-15)  # continuous with the hold value


def test_symmetric_profile_boundary_derivatives_symbolic():
    s = SYMMETRIC
    assert s(0.0) == 0.0 and s(1.0) == pytest.approx(1.0, abs=1e-13)
    for k in range(1, 5):
        assert s.deriv(k)(0.0) == 0.0
        assert s.deriv(k)(1.0) == pytest.approx(0.0, abs=1e-9)
    assert np.allclose(s.deriv().coef, (630 * MU**4 * (1 - MU) ** 4).coef, atol=1e-9)


@pytest.mark.parametrize("profile, poly", [("thesis", _thesis_poly()), ("symmetric", SYMMETRIC)])
def test_unit_profile_matches_polynomial_and_its_derivatives(profile, poly):
    mu = np.linspace(0.0, 1.0, 1001)
    u = unit_profile(mu, profile)
    assert u[:, 0] == pytest.approx(poly(mu), abs=1e-12)  # numpy.polynomial rounds ~1e-13 near 1
    for k in (1, 2, 3):
        d = poly.deriv(k)
        assert u[:, k] == pytest.approx(d(mu), abs=1e-10 * max(1.0, np.abs(d(mu)).max()))
    # clamped outside [0, 1]: held end values, zero derivatives
    out = unit_profile([-0.5, 1.5], profile)
    assert out[0] == pytest.approx([0, 0, 0, 0], abs=0)
    assert out[1] == pytest.approx([1, 0, 0, 0], abs=1e-13)


@pytest.mark.parametrize("profile", ["thesis", "symmetric"])
def test_boundary_values_and_holds_numerically(profile):
    ti, tf, zi, zf = 0.7, 2.2, 0.61, 0.55
    t = np.array([-1.0, 0.0, ti, tf, 3.0, 10.0])
    r = rest_to_rest_profile(t, ti, tf, zi, zf, profile=profile)
    assert r.position == pytest.approx([zi, zi, zi, zf, zf, zf], abs=1e-15)
    for arr in (r.velocity, r.acceleration, r.jerk):
        assert np.all(arr == 0.0)
    # just inside the ends every derivative up to the jerk is O(h^2) or smaller
    h = 1e-4
    near = rest_to_rest_profile([ti + h * (tf - ti), tf - h * (tf - ti)], ti, tf, zi, zf, profile=profile)
    dz, T = zf - zi, tf - ti
    assert np.all(np.abs(near.velocity) < 1e-9 * abs(dz) / T)
    assert np.all(np.abs(near.acceleration) < 1e-5 * abs(dz) / T**2)
    assert np.all(np.abs(near.jerk) < 2e-4 * abs(dz) / T**3)


@pytest.mark.parametrize("profile", ["thesis", "symmetric"])
def test_derivatives_match_finite_differences(profile):
    ti, tf, zi, zf = 1.0, 3.0, -0.02, 0.08
    t = np.linspace(0.0, 4.0, 40001)
    dt = t[1] - t[0]
    r = rest_to_rest_profile(t, ti, tf, zi, zf, profile=profile)
    v_fd = np.gradient(r.position, dt)
    a_fd = np.gradient(r.velocity, dt)
    j_fd = np.gradient(r.acceleration, dt)
    sl = slice(2, -2)
    assert v_fd[sl] == pytest.approx(r.velocity[sl], abs=1e-7 * np.abs(r.velocity).max())
    assert a_fd[sl] == pytest.approx(r.acceleration[sl], abs=1e-6 * np.abs(r.acceleration).max())
    assert j_fd[sl] == pytest.approx(r.jerk[sl], abs=1e-5 * np.abs(r.jerk).max())


@pytest.mark.parametrize("profile", ["thesis", "symmetric"])
@pytest.mark.parametrize("zi, zf", [(0.0, 0.1), (0.3, -0.2)])
def test_monotonic(profile, zi, zf):
    t = np.linspace(-0.5, 2.5, 30001)
    r = rest_to_rest_profile(t, 0.0, 2.0, zi, zf, profile=profile)
    sign = np.sign(zf - zi)
    assert np.all(sign * np.diff(r.position) >= 0.0)
    assert np.all(sign * r.velocity >= 0.0)
    assert np.all(np.minimum(zi, zf) <= r.position) and np.all(r.position <= np.maximum(zi, zf))


def test_symmetry_about_the_midpoint():
    mu = np.linspace(0.0, 1.0, 2001)
    sym = unit_profile(mu, "symmetric")[:, 0] + unit_profile(1.0 - mu, "symmetric")[:, 0]
    assert sym == pytest.approx(np.ones_like(mu), abs=1e-13)
    # the printed (thesis) profile is NOT symmetric: s(1/2) = P(Bin(10, 1/2) >= 5) = 319/512
    thesis = unit_profile(mu, "thesis")[:, 0] + unit_profile(1.0 - mu, "thesis")[:, 0]
    assert unit_profile([0.5])[0, 0] == pytest.approx(319 / 512, abs=1e-15)
    assert np.abs(thesis - 1.0).max() > 0.2


@pytest.mark.parametrize("profile, mu_star, factor", [
    ("thesis", 4 / 9, 1260 * 4**4 * 5**5 / 9**9),
    ("symmetric", 0.5, 630 / 256),
])
def test_max_velocity_is_the_analytic_value(profile, mu_star, factor):
    assert peak_speed_factor(profile) == pytest.approx((mu_star, factor), rel=1e-15)
    ti, tf, zi, zf = 0.5, 2.0, 0.1, 0.35
    t = np.linspace(ti, tf, 150001)
    r = rest_to_rest_profile(t, ti, tf, zi, zf, profile=profile)
    k = int(np.argmax(r.velocity))
    assert r.velocity[k] == pytest.approx(factor * (zf - zi) / (tf - ti), rel=1e-9)
    assert (t[k] - ti) / (tf - ti) == pytest.approx(mu_star, abs=2e-5)
    # the acceleration changes sign exactly there
    poly = _thesis_poly() if profile == "thesis" else SYMMETRIC
    roots = poly.deriv(2).roots()
    inner = roots[(roots.real > 0.01) & (roots.real < 0.99) & (abs(roots.imag) < 1e-9)].real
    assert inner == pytest.approx([mu_star], abs=1e-9)


@pytest.mark.parametrize("profile, kernel", [("thesis", rest_to_rest), ("symmetric", rest_to_rest_symmetric)])
def test_numba_scalar_equals_numpy(profile, kernel):
    rng = np.random.default_rng(11)
    out = np.empty(4)
    for _ in range(20):
        ti = rng.uniform(-1, 1)
        tf = ti + rng.uniform(0.2, 3)
        zi, zf = rng.uniform(-1, 1, 2)
        t = rng.uniform(ti - 0.5, tf + 0.5, 50)
        ref = rest_to_rest_profile(t, ti, tf, zi, zf, profile=profile).stack()
        for k in range(t.size):
            kernel(t[k], ti, tf, zi, zf, out)
            assert out == pytest.approx(ref[k], rel=1e-13, abs=1e-13)


def test_vector_end_values_give_a_straight_line():
    t = np.linspace(0, 2, 11)
    zi, zf = np.array([0.6, 0.0, 0.1]), np.array([0.62, 0.2, -0.1])
    r = rest_to_rest_profile(t, 0.0, 2.0, zi, zf)
    assert r.position.shape == (11, 3)
    sc = rest_to_rest_profile(t, 0.0, 2.0, 0.0, 1.0)
    assert r.position == pytest.approx(zi + sc.position[:, None] * (zf - zi), abs=1e-15)
    assert r.jerk == pytest.approx(sc.jerk[:, None] * (zf - zi), abs=1e-12)


def test_bad_inputs_raise_typed_errors():
    with pytest.raises(ParameterError, match="t_f"):
        rest_to_rest_profile([0.0], 1.0, 1.0, 0.0, 1.0)
    with pytest.raises(ParameterError, match="t_f"):
        rest_to_rest_profile([0.0], 1.0, 0.5, 0.0, 1.0)
    with pytest.raises(ParameterError, match=r"t\[1\]"):
        rest_to_rest_profile([0.0, math.nan], 0.0, 1.0, 0.0, 1.0)
    with pytest.raises(ParameterError, match="t_i"):
        rest_to_rest_profile([0.0], math.inf, 1.0, 0.0, 1.0)
    with pytest.raises(ParameterError, match="profile"):
        rest_to_rest_profile([0.0], 0.0, 1.0, 0.0, 1.0, profile="cubic")
    with pytest.raises(ParameterError, match="z_i"):
        rest_to_rest_profile([0.0], 0.0, 1.0, math.nan, 1.0)


# ------------------------------------------------------------------ joint space
Q_START = (0.6131, 0.0, 0.0)
Q_GOAL = (0.64, math.radians(10.0), math.radians(-8.0))


@pytest.fixture(scope="module")
def ref_move(kin):
    t = np.linspace(0.0, 3.0, 3001)
    return t, joint_reference(kin, Q_START, Q_GOAL, 0.5, 2.5, t)


def test_joint_reference_consistent_with_exact_ik(kin, ref_move):
    t, jr = ref_move
    assert jr.lengths.shape == jr.rates.shape == jr.accelerations.shape == (t.size, 3)
    ik = kin.ik_batch(jr.q)
    assert np.array_equal(ik.lengths, jr.lengths)
    for k in range(0, t.size, 97):  # the one-pose IK with limits agrees too
        one = kin.ik(*jr.q[k])
        assert one.lengths == pytest.approx(jr.lengths[k], abs=1e-15)
    assert jr.q[0] == pytest.approx(Q_START, abs=0)
    assert jr.q[-1] == pytest.approx(Q_GOAL, abs=1e-15)
    # task-space path is the profile applied to each coordinate
    r = rest_to_rest_profile(t, 0.5, 2.5, np.array(Q_START), np.array(Q_GOAL))
    assert jr.q == pytest.approx(r.position, abs=1e-15)
    assert jr.q_dot == pytest.approx(r.velocity, abs=1e-15)


def test_joint_reference_derivatives_match_finite_differences(ref_move):
    t, jr = ref_move
    dt = t[1] - t[0]
    fd1 = (jr.lengths[2:] - jr.lengths[:-2]) / (2 * dt)
    fd2 = (jr.lengths[2:] - 2 * jr.lengths[1:-1] + jr.lengths[:-2]) / dt**2
    vmax = np.abs(jr.rates).max()
    amax = np.abs(jr.accelerations).max()
    assert vmax > 0.01 and amax > 0.02  # a real move
    assert fd1 == pytest.approx(jr.rates[1:-1], abs=5e-6 * vmax)
    assert fd2 == pytest.approx(jr.accelerations[1:-1], abs=5e-6 * amax)


def test_joint_acceleration_vs_path_parameter_differences(kin):
    """Second method, independent of J_inv: l(s) by IK only, 5-point stencils in s."""
    ti, tf = 0.0, 1.5
    t = np.linspace(0.05, 1.45, 29)
    jr = joint_reference(kin, Q_START, Q_GOAL, ti, tf, t)
    u = unit_profile((t - ti) / (tf - ti))
    s, s1, s2 = u[:, 0], u[:, 1] / (tf - ti), u[:, 2] / (tf - ti) ** 2
    qs, dq = np.array(Q_START), np.array(Q_GOAL) - np.array(Q_START)
    h = 1e-3

    def L(ss):
        return kin.ik_batch(qs + ss[:, None] * dq).lengths

    Lm2, Lm1, L0, Lp1, Lp2 = (L(s + k * h) for k in (-2, -1, 0, 1, 2))
    dl = (Lm2 - 8 * Lm1 + 8 * Lp1 - Lp2) / (12 * h)
    ddl = (-Lm2 + 16 * Lm1 - 30 * L0 + 16 * Lp1 - Lp2) / (12 * h * h)
    rates = dl * s1[:, None]
    acc = ddl * (s1**2)[:, None] + dl * s2[:, None]
    assert jr.rates == pytest.approx(rates, abs=1e-10)
    assert jr.accelerations == pytest.approx(acc, abs=1e-7)


def test_joint_reference_at_rest_outside_the_move(kin):
    t = np.array([-1.0, 0.5, 2.5, 4.0])
    jr = joint_reference(kin, Q_START, Q_GOAL, 0.5, 2.5, t)
    assert np.all(jr.rates == 0.0) and np.all(jr.accelerations == 0.0)
    assert jr.lengths[0] == pytest.approx(kin.ik(*Q_START).lengths, abs=1e-15)
    assert jr.lengths[-1] == pytest.approx(kin.ik(*Q_GOAL).lengths, abs=1e-15)


def test_joint_reference_limits_and_bad_input(kin):
    t = np.linspace(0, 1, 5)
    with pytest.raises(AngleLimitError):
        joint_reference(kin, Q_START, (0.6131, math.radians(20.0), 0.0), 0.0, 1.0, t)
    with pytest.raises(StrokeLimitError):
        joint_reference(kin, Q_START, (0.9, 0.0, 0.0), 0.0, 1.0, t)
    with pytest.raises(ParameterError, match="q_goal"):
        joint_reference(kin, Q_START, (0.6, 0.0), 0.0, 1.0, t)
    with pytest.raises(ParameterError, match=r"q_start\[1\]"):
        joint_reference(kin, (0.6, math.nan, 0.0), Q_GOAL, 0.0, 1.0, t)
    with pytest.raises(ParameterError, match="t_f"):
        joint_reference(kin, Q_START, Q_GOAL, 1.0, 0.0, t)
