"""Reduced (thesis 4.43-4.48) and exact rigid-body models: invariants and independent references."""

import math

import numpy as np
import pytest
from numba import njit

from helideck.dynamics.body import LegInertia, RigidBody, combine, disc
from helideck.dynamics.reduced import ReducedParams, reduced_energy, reduced_matrices, reduced_qdd
from helideck.dynamics.rigid import NW_RIGID, RigidParams, rigid_energy, rigid_qdd
from helideck.dynamics.statics import payload_forces
from helideck.errors import ParameterError

BODY = RigidBody(9.0, (0.01, -0.02, 0.05), ((0.6, 0.01, 0.0), (0.01, 0.55, 0.02), (0.0, 0.02, 1.1)))
LEGS = LegInertia(rod_mass_kg=0.5, housing_inertia_kg_m2=0.05, housing_mass_kg=1.0, housing_com_m=0.2)


@pytest.fixture(scope="module")
def red(proto):
    body = disc(8.9, 0.5, 0.02, com_height_m=0.05)
    return ReducedParams.from_body(proto.geometry, body, damping_N_s_m=(0, 0, 0)).pack()


def test_reduced_equals_printed_4_47(red):
    """M q'' + C q' + g reproduces the printed equations (4.47) term by term (q = (z, alpha, beta))."""
    m, l, Jx, Jy, g = red[:5]
    rng = np.random.default_rng(0)
    for _ in range(20):
        z, a, b = 0.6, *rng.uniform(-0.3, 0.3, 2)
        zd, ad, bd = rng.normal(size=3)
        zdd, add, bdd = rng.normal(size=3)
        M = np.empty((3, 3))
        C = np.empty((3, 3))
        gv = np.empty(3)
        reduced_matrices(red, np.array([z, a, b]), np.array([zd, ad, bd]), M, C, gv)
        lhs = M @ [zdd, add, bdd] + C @ [zd, ad, bd] + gv
        sa, ca, sb, cb = math.sin(a), math.cos(a), math.sin(b), math.cos(b)
        eq_a = (Jx + m * l * l) * add - m * l * zdd * cb * sa + m * l * l * bd**2 * ca * sa - m * g * l * sa * cb
        eq_b = ((Jy + m * l * l * ca**2) * bdd - m * l * zdd * ca * sb - 2 * m * l * l * ad * bd * ca * sa
                - m * g * l * ca * sb)
        eq_z = (m * zdd - m * l * add * cb * sa - m * l * bdd * ca * sb + 2 * m * l * ad * bd * sb * sa
                - m * l * ca * cb * (ad**2 + bd**2) + m * g)
        assert lhs == pytest.approx([eq_z, eq_a, eq_b], rel=1e-12, abs=1e-12)


def test_reduced_Mdot_minus_2C_is_skew(red):
    rng = np.random.default_rng(1)
    for _ in range(20):
        q = np.array([0.6, *rng.uniform(-0.3, 0.3, 2)])
        qd = rng.normal(size=3)
        M0, M1, C = np.empty((3, 3)), np.empty((3, 3)), np.empty((3, 3))
        g = np.empty(3)
        eps = 1e-7
        reduced_matrices(red, q + eps * qd, qd, M1, C, g)
        reduced_matrices(red, q - eps * qd, qd, M0, C, g)
        Md = (M1 - M0) / (2 * eps)
        reduced_matrices(red, q, qd, M0, C, g)
        N = Md - 2 * C
        assert N + N.T == pytest.approx(np.zeros((3, 3)), abs=1e-7)
        assert qd @ N @ qd == pytest.approx(0.0, abs=1e-7)


def test_reduced_fast_path_matches_matrices(red):
    rng = np.random.default_rng(2)
    for _ in range(20):
        q = np.array([0.6, *rng.uniform(-0.3, 0.3, 2)])
        qd = rng.normal(size=3)
        F = rng.normal(30, 10, 3)
        M, C, g = np.empty((3, 3)), np.empty((3, 3)), np.empty(3)
        reduced_matrices(red, q, qd, M, C, g)
        Bu = np.array([[1, 1, 1], [0, -red[6], red[7]], [-red[5], red[8], red[9]]])
        expect = np.linalg.solve(M, Bu @ F - C @ qd - g)
        out = np.empty(3)
        reduced_qdd(red, q, qd, F, out)
        assert out == pytest.approx(expect, rel=1e-10)


@njit
def _rk4(f_kind, G, p, q, qd, gB, dt, n, kspring, l0):
    wk = np.zeros(NW_RIGID)
    L = np.empty(3)
    ld = np.empty(3)
    pose = np.empty(6)
    x = np.concatenate((q, qd))
    ks = np.empty((4, 6))
    F = np.zeros(3)

    def deriv(x, out):
        # spring forces need the lengths of the stage state: evaluate once for L, then with F
        rigid_qdd(G, p, x[:3], x[3:], np.zeros(3), gB, wk, out[3:], L, ld, pose)
        for i in range(3):
            F[i] = -kspring * (L[i] - l0[i])
        if f_kind == 0:
            rigid_qdd(G, p, x[:3], x[3:], F, gB, wk, out[3:], L, ld, pose)
        else:
            reduced_qdd(p, x[:3], x[3:], F, out[3:])
        out[:3] = x[3:]

    for _ in range(n):
        deriv(x, ks[0])
        deriv(x + 0.5 * dt * ks[0], ks[1])
        deriv(x + 0.5 * dt * ks[1], ks[2])
        deriv(x + dt * ks[2], ks[3])
        x = x + dt / 6 * (ks[0] + 2 * ks[1] + 2 * ks[2] + ks[3])
    return x


@pytest.mark.parametrize("legs", [LegInertia(), LEGS], ids=["massless-legs", "leg-inertia"])
def test_rigid_energy_conserved_forces_off(kin, proto, legs):
    """Free motion (forces off, gravity off), 10 s at the default 1 ms step: drift <= 1e-6 relative."""
    p = RigidParams(BODY, legs).pack(proto.geometry)
    q0, qd0 = np.array([0.6131, 0.05, -0.04]), np.array([0.01, 0.02, -0.015])
    g0 = np.zeros(3)
    E0 = rigid_energy(kin._G, p, q0, qd0, g0)
    x = _rk4(0, kin._G, p, q0, qd0, g0, 1e-3, 10_000, 0.0, np.zeros(3))
    E1 = rigid_energy(kin._G, p, x[:3], x[3:], g0)
    assert abs(E1 - E0) / E0 <= 1e-6
    assert np.abs(x[3:] - qd0).max() > 1e-3  # it really moved (the motion is not uniform)


def test_rigid_energy_with_gravity_and_leg_springs(kin, proto):
    """Conservative leg springs + gravity: total energy drift small and shrinking with dt^4."""
    p = RigidParams(BODY, LEGS).pack(proto.geometry)
    gB = np.array([0.0, 0.0, -9.80665])
    l0 = kin.home().lengths
    q0, qd0 = np.array([0.6131, 0.05, -0.04]), np.array([0.0, 0.02, -0.015])

    def E(x):
        L = kin.ik(*x[:3], check_limits=False).lengths
        return rigid_energy(kin._G, p, x[:3], x[3:], gB) + 0.5 * 2e4 * np.sum((L - l0) ** 2)

    x0 = np.concatenate([q0, qd0])
    d = []
    for dt in (1e-3, 5e-4):
        x = _rk4(0, kin._G, p, q0, qd0, gB, dt, int(round(2.0 / dt)), 2e4, l0)
        d.append(abs(E(x) - E(x0)) / abs(E(x0)))
    assert d[0] < 1e-4 and d[1] < d[0] / 8  # 4th-order convergence of a consistent model


def test_rigid_static_equilibrium_matches_statics(kin, proto):
    """Forces from the independent wrench-balance statics hold the rigid model still (q'' = 0)."""
    p = RigidParams(BODY, LegInertia()).pack(proto.geometry)
    gB = np.array([0.0, 0.0, -9.80665])
    rng = np.random.default_rng(3)
    wk = np.zeros(NW_RIGID)
    for _ in range(20):
        q = np.array([rng.uniform(0.55, 0.67), *rng.uniform(-0.2, 0.2, 2)])
        pose = kin.ik(*q, check_limits=False).pose
        F = payload_forces(proto.geometry, pose, BODY.mass_kg, BODY.com_m_P).forces_N
        qdd, L, ld, ps = np.empty(3), np.empty(3), np.empty(3), np.empty(6)
        assert rigid_qdd(kin._G, p, q, np.zeros(3), F, gB, wk, qdd, L, ld, ps)
        assert qdd == pytest.approx(np.zeros(3), abs=1e-9)
        qdd2 = np.empty(3)
        rigid_qdd(kin._G, p, q, np.zeros(3), F * 1.01, gB, wk, qdd2, L, ld, ps)
        assert np.abs(qdd2).max() > 1e-3


def test_rigid_matches_reduced_at_home(kin, proto):
    """At home the thesis's assumptions hold exactly (vertical legs, exact arms): same accelerations."""
    body = disc(8.9, 0.5, 0.02, com_height_m=0.05)
    pr = ReducedParams.from_body(proto.geometry, body).pack()
    pg = RigidParams(body).pack(proto.geometry)
    q = np.array([0.6131, 0.0, 0.0])
    F = np.array([40.0, 20.0, 35.0])
    a_red, a_rig = np.empty(3), np.empty(3)
    reduced_qdd(pr, q, np.zeros(3), F, a_red)
    L, ld, ps = np.empty(3), np.empty(3), np.empty(6)
    rigid_qdd(kin._G, pg, q, np.zeros(3), F, np.array([0, 0, -9.80665]), np.zeros(NW_RIGID), a_rig, L, ld, ps)
    assert a_rig == pytest.approx(a_red, rel=1e-9)


def test_body_records():
    d = disc(9.0, 0.5, 0.02)
    assert d.I_c[0, 0] == pytest.approx(9 * (3 * 0.25 + 0.0004) / 12)
    c = combine(RigidBody(1.0, (1, 0, 0)), RigidBody(1.0, (-1, 0, 0)))
    assert c.c == pytest.approx([0, 0, 0]) and c.I_c[1, 1] == pytest.approx(2.0) and c.I_c[0, 0] == pytest.approx(0)
    with pytest.raises(ParameterError, match="mass_kg"):
        RigidBody(-1.0)
    with pytest.raises(ParameterError, match="inertia"):
        RigidBody(1.0, inertia_kg_m2=((1, 0, 0), (0, 1, 0), (0, 0, 5)))
    with pytest.raises(ParameterError, match="housing_inertia"):
        LegInertia(housing_inertia_kg_m2=0.001, housing_mass_kg=1.0, housing_com_m=0.2)
