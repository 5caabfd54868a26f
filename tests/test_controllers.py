"""Controller contract suite and the thesis's gain designs (4.60)-(4.64), GPI papers, ADRC."""

import math

import numpy as np
import pytest
from scipy import signal

from helideck.control.controllers import ADRC, GPI, PID, AdaptivePID, CtrlStatus, gpi_gains, pid_gains
from helideck.errors import ParameterError

M = 3.0  # kg per leg
B = 5.0  # N s/m


def run(ctrl, T=3.0, dt=1e-4, ref=lambda t: (0.0, 0.0, 0.0), dist=lambda t: 0.0, l0=0.0, v0=0.0, b=B):
    """Three identical legs m l'' + b l' = F + P(t), controller at dt, plant by RK4 with F held."""
    n = int(round(T / dt))
    x = np.array([l0, v0])
    out = np.empty((n, 3))
    ctrl.reset(np.full(3, l0), np.full(3, v0))

    def f(x, F, t):
        return np.array([x[1], (F - b * x[1] + dist(t)) / M])

    for k in range(n):
        t = k * dt
        r = ref(t)
        F, st = ctrl.step((np.full(3, x[0]), np.full(3, x[1])), tuple(np.full(3, v) for v in r), dt)
        u = F[0]
        k1 = f(x, u, t)
        k2 = f(x + dt / 2 * k1, u, t + dt / 2)
        k3 = f(x + dt / 2 * k2, u, t + dt / 2)
        k4 = f(x + dt * k3, u, t + dt)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        out[k] = (t, x[0] - r[0], u)
    return out


def make(kind, **kw):
    if kind == "pid":
        return PID.from_poles((M,) * 3, damping_N_s_m=(B,) * 3, **kw)
    if kind == "adaptive":
        return AdaptivePID(mass_kg=(M,) * 3, damping_N_s_m=(B,) * 3, **kw)
    if kind == "gpi4":
        return GPI(mass_kg=(M,) * 3, order=4, **kw)
    if kind == "gpi6":
        return GPI(mass_kg=(M,) * 3, order=6, **kw)
    if kind == "adrc":
        return ADRC(mass_kg=(M,) * 3, omega_c=10.0, omega_o=50.0, **kw)
    raise KeyError(kind)


KINDS = ["pid", "adaptive", "gpi4", "gpi6", "adrc"]


def test_pid_gains_from_the_thesis_polynomial():
    """(s^2 + 2 0.7 10 s + 100)(s + 8): k_d = 22, k_p = 212 (Table 5.4) and k_i = 800 (Table 5.4 prints 8)."""
    kp, ki, kd = pid_gains(0.7, 10.0, 8.0)
    assert (kp, ki, kd) == pytest.approx((212.0, 800.0, 22.0))
    assert np.sort_complex(PID(mass_kg=M).closed_loop_poles()) == pytest.approx(
        np.sort_complex(np.array([-8, -7 + 7.14142843j, -7 - 7.14142843j])), abs=1e-6)
    # Table 5.4's k_i = 8: the same k_p, k_d leave an integral pole 20x slower than the design
    poles = PID(mass_kg=M, kp=212, ki=8, kd=22).closed_loop_poles()
    slow = poles[np.argmin(np.abs(poles))]
    assert abs(slow.imag) < 1e-12 and -0.04 < slow.real < -0.037  # time constant ~ 26 s


def test_gpi_gains():
    assert gpi_gains(4, 1.5, 8.0) == pytest.approx([4096, 3072, 704, 48])  # (s^2 + 24 s + 64)^2
    k6 = gpi_gains(6, 1.5, 8.0)
    assert np.poly1d([1, *k6[::-1]]) == np.poly1d([1, 24, 64]) ** 3


@pytest.mark.parametrize("kind", ["pid", "gpi4", "gpi6"])
def test_closed_loop_error_matches_the_designed_polynomial(kind):
    """Initial error response of the sampled loop = continuous response of the characteristic polynomial.

    PID cancels the damping (b l' term); the GPI laws treat it as part of the disturbance, so they are
    checked on the undamped double integrator they are designed for.
    """
    c = make(kind)
    res = run(c, T=1.5, dt=1e-4, l0=0.01, b=B if kind == "pid" else 0.0)
    den = np.real(np.poly(c.closed_loop_poles()))
    n = len(den) - 1
    # error ODE with e(0) = 0.01, all other states 0: integrals start at 0, e' (0) = 0
    A = np.zeros((n, n))
    A[:-1, 1:] = np.eye(n - 1)
    A[-1] = -den[1:][::-1]
    x0 = np.zeros(n)
    x0[n - 2] = 0.01  # state vector (int^{n-2} e, ..., e, e')
    sys = signal.StateSpace(A, np.zeros((n, 1)), np.eye(n)[n - 2:n - 1], [[0.0]])
    _, y, _ = signal.lsim(sys, np.zeros(res.shape[0]), res[:, 0] + 1e-4, X0=x0)
    assert res[:, 1] == pytest.approx(y, abs=2e-5)


def test_adrc_tracks_with_its_bandwidth():
    c = make("adrc")
    res = run(c, T=2.0, dt=1e-4, ref=lambda t: (0.01, 0.0, 0.0), dist=lambda t: -M * 9.81)
    assert abs(res[-1, 1]) < 1e-5  # constant disturbance rejected
    # 2 % settling of the PD part with w_c = 10 (double pole): ~0.58 s, observer faster
    i = np.argmax(np.abs(res[:, 1]) < 0.02 * 0.01)
    assert res[i, 0] < 1.2


@pytest.mark.parametrize("kind", KINDS)
def test_contract_constant_disturbance_rejected(kind):
    """The weight share (a constant disturbance) is rejected by every controller."""
    c = make(kind)
    res = run(c, T=4.0, dt=5e-4, ref=lambda t: (0.02, 0.0, 0.0), dist=lambda t: -M * 9.81)
    assert abs(res[-1, 1]) < 2e-5


def test_gpi_ramp_measured_vs_reconstructed_velocity():
    """Ramp disturbance a0 + a1 t: zero error with measured speed; the papers' integral reconstructor
    leaves the constant offset (1 + k3) a1 / (m k0) (docs/control.md)."""
    a0, a1 = -20.0, 6.0

    def dist(t):
        return a0 + a1 * t

    meas = run(make("gpi4"), T=6.0, dt=5e-4, dist=dist)
    rec = run(make("gpi4", reconstruct_velocity=True), T=6.0, dt=5e-4, dist=dist)
    k0, k3 = 4096.0, 48.0
    assert abs(meas[-1, 1]) < 1e-6
    # with the reconstructor the plant damping b also enters the disturbance: xi = (P - b l')/m
    assert rec[-1, 1] == pytest.approx((1 + k3) * (a1 / M) / k0, rel=0.05)


def test_gpi6_rejects_a_cubic_disturbance():
    res = run(make("gpi6"), T=5.0, dt=2e-4, dist=lambda t: 3.0 * t**3 - 4 * t**2 + 2 * t - 10)
    assert abs(res[-1, 1]) < 1e-6
    res4 = run(make("gpi4"), T=5.0, dt=2e-4, dist=lambda t: 3.0 * t**3 - 4 * t**2 + 2 * t - 10)
    assert abs(res4[-1, 1]) > 100 * abs(res[-1, 1])


@pytest.mark.parametrize("kind", KINDS)
def test_contract_saturation_and_anti_windup(kind):
    c = make(kind, force_max_N=20.0)
    res = run(c, T=3.0, dt=5e-4, ref=lambda t: (0.3, 0.0, 0.0))
    assert np.abs(res[:, 2]).max() <= 20.0 + 1e-12
    F, st = c.step((np.zeros(3), np.zeros(3)), (np.full(3, 0.5), np.zeros(3), np.zeros(3)), 5e-4)
    assert st & CtrlStatus.SATURATED
    if kind != "adrc":
        assert st & CtrlStatus.WINDUP_FROZEN
        assert np.abs(c.state[0::6]).max() < 1.0  # integrator did not wind up over 3 s of saturation


@pytest.mark.parametrize("kind", KINDS)
def test_contract_bad_input(kind):
    c = make(kind)
    with pytest.raises(ParameterError, match="dt"):
        c.step((np.zeros(3), np.zeros(3)), (np.zeros(3),) * 3, 0.0)
    with pytest.raises(ParameterError, match="dt"):
        c.step((np.zeros(3), np.zeros(3)), (np.zeros(3),) * 3, 0.5)  # too slow for the bandwidth
    with pytest.raises(ParameterError, match="lengths"):
        c.step((np.full(3, np.nan), np.zeros(3)), (np.zeros(3),) * 3, 1e-3)
    with pytest.raises(ParameterError, match="mass_kg"):
        type(c)(mass_kg=(1.0, -1.0, 1.0))


@pytest.mark.parametrize("kind", KINDS)
def test_contract_reset_is_deterministic(kind):
    a = run(make(kind), T=0.5, dt=1e-3, ref=lambda t: (0.01 * t, 0.01, 0.0))
    c = make(kind)
    run(c, T=0.2, dt=1e-3)
    b = run(c, T=0.5, dt=1e-3, ref=lambda t: (0.01 * t, 0.01, 0.0))
    assert a == pytest.approx(b, abs=0)


def test_non_hurwitz_gains_rejected_with_explanation():
    with pytest.raises(ParameterError, match="Hurwitz.*Re >= 0"):
        PID(mass_kg=M, kp=212.0, ki=5000.0, kd=22.0)  # kd kp < ki: Routh fails
    with pytest.raises(ParameterError, match="Hurwitz"):
        GPI(mass_kg=M, order=4, gains=(4096, 3072, 704, -48))
    with pytest.raises(ParameterError, match="omega_o"):
        ADRC(mass_kg=M, omega_c=20.0, omega_o=10.0)


def test_adaptive_pid_uses_identified_mass():
    c = make("adaptive")
    F1, _ = c.step((np.zeros(3), np.zeros(3)), (np.zeros(3), np.zeros(3), np.ones(3)), 1e-3, mass_hat=np.full(3, 6.0))
    c.reset()
    F2, _ = c.step((np.zeros(3), np.zeros(3)), (np.zeros(3), np.zeros(3), np.ones(3)), 1e-3)
    assert F1 == pytest.approx(2 * F2)
