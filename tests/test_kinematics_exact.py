"""Exact kinematics: constraints, closed forms, round trips, second methods, bad input."""

import math

import numpy as np
import pytest
from scipy.optimize import fsolve

from helideck.errors import AngleLimitError, ParameterError, StrokeLimitError, UnreachablePoseError
from helideck.kinematics import ExactKinematics, Status
from helideck.kinematics.jacobian import jacobians
from helideck.kinematics.rotations import matrix_to_rpy, rotx, roty, rotz, rpy_to_matrix

from conftest import random_workspace_poses


def _points(geometry, pose):
    R = rpy_to_matrix(pose[3], pose[4], pose[5])
    return np.asarray(pose[:3]) + geometry.b_P @ R.T  # B_i in B


def test_rotation_order_is_x_then_y_then_z():
    a, b, g = 0.3, -0.2, 0.1
    R = rpy_to_matrix(a, b, g)
    assert R == pytest.approx(rotx(a) @ roty(b) @ rotz(g))
    # (4.9) entries
    assert R[0, 2] == pytest.approx(math.sin(b))
    assert R[1, 2] == pytest.approx(-math.cos(b) * math.sin(a))
    assert R[0, 1] == pytest.approx(-math.sin(g) * math.cos(b))
    assert matrix_to_rpy(R) == pytest.approx([a, b, g])


def test_ik_satisfies_joint_constraints(any_kin):
    g = any_kin.design.geometry
    q = random_workspace_poses(any_kin, 2000, seed=5)
    res = any_kin.ik_batch(q)
    assert np.all(res.status == Status.OK)
    for k in range(0, 2000, 7):
        B = _points(g, res.pose[k])
        L = B - g.a_B
        assert np.einsum("ij,ij->i", L, g.u_B) == pytest.approx(np.zeros(3), abs=1e-14)  # in the leg plane
        assert np.linalg.norm(L, axis=1) == pytest.approx(res.lengths[k], abs=1e-14)
        assert res.pose[k, 2:5] == pytest.approx(q[k], abs=0)


def test_helideck_parasitic_motion_closed_form(kin):
    """Derived in docs/kinematics.md: gamma = 0, x = (h cos b - H)/2, y = -h sin a sin b."""
    g = kin.design.geometry
    H, h = g.base_radius_m, g.platform_radius_m
    q = random_workspace_poses(kin, 500, seed=9)
    res = kin.ik_batch(q)
    a, b = q[:, 1], q[:, 2]
    assert res.pose[:, 5] == pytest.approx(np.zeros(500), abs=1e-15)
    assert res.pose[:, 0] == pytest.approx((h * np.cos(b) - H) / 2, abs=1e-15)
    assert res.pose[:, 1] == pytest.approx(-h * np.sin(a) * np.sin(b), abs=1e-15)


@pytest.mark.filterwarnings("ignore:The iteration is not making good progress")
def test_conventional_parasitic_motion_vs_fsolve(kin_conv):
    """Second method: scipy fsolve on the three revolute constraints in (x, y, gamma)."""
    g = kin_conv.design.geometry
    q = random_workspace_poses(kin_conv, 60, seed=11)
    res = kin_conv.ik_batch(q)
    for k in range(60):
        z, a, b = q[k]

        def cons(d):
            B = _points(g, [d[0], d[1], z, a, b, d[2]])
            return np.einsum("ij,ij->i", B - g.a_B, g.u_B)

        d = fsolve(cons, [0, 0, 0], xtol=1e-12)
        assert [res.pose[k, 0], res.pose[k, 1], res.pose[k, 5]] == pytest.approx(d, abs=1e-12)
    # the conventional layout does have parasitic yaw, unlike the thesis design
    assert np.abs(res.pose[:, 5]).max() > 1e-3


@pytest.mark.slow
def test_round_trip_ik_fk_1e5(any_kin):
    """IK -> FK over 1e5 seeded poses covering the workspace: <= 1e-10 m and rad."""
    q = random_workspace_poses(any_kin, 100_000, seed=42)
    assert (q[:, 1] < 0).any() and (q[:, 1] > 0).any() and (q[:, 2] < 0).any() and (q[:, 2] > 0).any()
    ik = any_kin.ik_batch(q)
    fk = any_kin.fk_batch(ik.lengths)
    assert np.all(fk.status == Status.OK)
    err = np.abs(fk.pose - ik.pose)
    assert err[:, :3].max() <= 1e-10
    assert err[:, 3:].max() <= 1e-10
    assert np.all(np.isfinite(fk.pose))


def test_fk_vs_fsolve_on_ik_equations(kin):
    """Second method: fsolve on l_i(z, alpha, beta) = L_i with the exact IK."""
    rng = np.random.default_rng(4)
    for _ in range(30):
        L = rng.uniform(0.52, 0.70, 3)
        r = kin.fk(L, check_limits=False)

        def eq(q):
            return kin.ik(q[0], q[1], q[2], check_limits=False).lengths - L

        q = fsolve(eq, [0.6131, 0.0, 0.0], xtol=1e-12)
        assert r.pose[2:5] == pytest.approx(q, abs=1e-11)


def test_fk_from_bad_guesses_keeps_working_mode(kin):
    r = kin.ik(0.6, 0.2, -0.1)
    for guess in [(0.3, 2.8, 0.3), (2.5, 2.5, 2.5), (0.1, 0.1, 0.1), (-1.0, 4.0, 1.0)]:
        f = kin.fk(r.lengths, guess=guess)
        assert f.pose == pytest.approx(r.pose, abs=1e-12)


def test_fk_any_guess_gives_the_home_branch(any_kin):
    """Random lengths over the stroke box with random guesses in (0, pi): same pose as a start from home.

    The revolute range (|phi - 90 deg| <= 30 deg) rejects the other assembly modes, and continuation from
    home recovers the working one.
    """
    lim = any_kin.design.limits
    rng = np.random.default_rng(17)
    for _ in range(1500):
        L = rng.uniform(lim.leg_min_m, lim.leg_max_m, 3)
        cold = any_kin.fk(L, check_limits=False)
        warm = any_kin.fk(L, guess=rng.uniform(0.0, np.pi, 3), check_limits=False)
        assert warm.pose == pytest.approx(cold.pose, abs=1e-10)
    # the reviewer's case: a guess that used to land on another assembly (roll 53.8 deg, phi2 = 4.7 deg)
    if any_kin.design.geometry.orientation.value == "helideck":
        r = any_kin.fk([0.63055, 0.49416, 0.75352], guess=np.radians([80.0, 4.7, 100.5]), check_limits=False)
        assert math.degrees(r.pose[3]) == pytest.approx(17.4, abs=0.05)


def test_fk_never_returns_nan_over_the_stroke_box(any_kin):
    lim = any_kin.design.limits
    rng = np.random.default_rng(0)
    L = rng.uniform(lim.leg_min_m, lim.leg_max_m, (50_000, 3))
    fk = any_kin.fk_batch(L)
    ok = fk.status == Status.OK
    assert ok.mean() > 0.9
    assert np.all(np.isfinite(fk.pose[ok]))
    # every OK solution is an assembly of these lengths in the working mode
    back = any_kin.ik_batch(fk.pose[ok][:, 2:5])
    assert np.abs(back.lengths - L[ok]).max() < 1e-10
    R22 = np.cos(fk.pose[ok, 3]) * np.cos(fk.pose[ok, 4])
    assert np.all(R22 > 0) and np.all(fk.pose[ok, 2] > 0)


def test_fk_no_assembly_is_reported():
    """Lengths with no assembly: a design whose legs cannot close the platform triangle."""
    from helideck.params import design_from_mapping

    d = design_from_mapping({
        "name": "wide",
        "geometry": {"base_radius_m": 1.5, "platform_radius_m": 0.3, "home_height_m": 0.2},
        "limits": {"retracted_length_m": 0.1, "stroke_m": 2.5, "usable_stroke_m": 2.0},
    })
    k = ExactKinematics(d)
    with pytest.raises(UnreachablePoseError):
        k.fk([0.2, 2.5, 0.2], check_limits=False)


def test_fk_bad_input(kin):
    with pytest.raises(ParameterError, match="l2"):
        kin.fk([0.6, float("nan"), 0.6])
    with pytest.raises(StrokeLimitError, match=r"l1 = 0\.9.*stroke \[0\.4631, 0\.7631\]"):
        kin.fk([0.9, 0.6, 0.6])
    with pytest.raises(ParameterError):
        kin.fk([0.6, 0.6])
    L = kin.ik(0.6131, math.radians(20), 0.0, check_limits=False).lengths
    with pytest.raises(AngleLimitError, match="roll"):
        kin.fk(L)


def test_ik_bad_input(kin):
    with pytest.raises(ParameterError, match="roll"):
        kin.ik(0.6, float("inf"), 0.0)
    with pytest.raises(ParameterError, match="z"):
        kin.ik(-0.1, 0.0, 0.0)
    with pytest.raises(AngleLimitError, match="pitch"):
        kin.ik(0.6131, 0.0, math.radians(15.5))
    with pytest.raises(StrokeLimitError, match="l3"):
        kin.ik(0.6131, math.radians(14), math.radians(14))


def test_warm_solver_tracks_a_trajectory(kin):
    t = np.linspace(0, 10, 2001)
    q = np.column_stack([0.6131 + 0.03 * np.sin(0.7 * t), 0.12 * np.sin(t), 0.1 * np.cos(1.3 * t)])
    ik = kin.ik_batch(q)
    w = kin.warm_solver()
    out = np.array([w.solve(np.ascontiguousarray(L)).copy() for L in ik.lengths])
    assert np.abs(out - ik.pose).max() < 1e-12
    with pytest.raises(StrokeLimitError, match="l1 = 0.9"):
        w.solve(np.array([0.9, 0.6, 0.6]))
    with pytest.raises(ParameterError, match="l2 = nan"):
        w.solve(np.array([0.6, np.nan, 0.6]))
    # the warm start was reset to home: the next sample solves normally
    assert w.solve(np.ascontiguousarray(ik.lengths[0])) == pytest.approx(ik.pose[0], abs=1e-12)


def _fd(fun, x, eps=1e-6):
    cols = []
    for j in range(len(x)):
        d = np.zeros(len(x))
        d[j] = eps
        cols.append((fun(x + d) - fun(x - d)) / (2 * eps))
    return np.stack(cols, axis=-1)


def test_inverse_and_direct_jacobians_vs_finite_differences(any_kin):
    g = any_kin.design.geometry
    q = random_workspace_poses(any_kin, 40, seed=3)
    for qk in q:
        pose = any_kin.ik(*qk).pose
        jac = jacobians(g, pose)
        Jinv_fd = _fd(lambda x: any_kin.ik(*x, check_limits=False).lengths, qk)
        D_fd = _fd(lambda x: any_kin.ik(*x, check_limits=False).pose[[0, 1, 5]], qk)
        assert jac.J_inv == pytest.approx(Jinv_fd, abs=1e-8)
        assert jac.D == pytest.approx(D_fd, abs=1e-8)
        L = any_kin.ik(*qk).lengths
        J_fd = _fd(lambda l: any_kin.fk(l, check_limits=False).pose[2:5], L)
        assert jac.J == pytest.approx(J_fd, abs=1e-7)
