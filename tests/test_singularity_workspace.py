"""Singularity measures, mobility and workspace against analytic references."""

import math

import numpy as np
import pytest

from helideck.kinematics.jacobian import wrench_matrix
from helideck.kinematics.mobility import (
    THREE_RPS_LINKS,
    kutzbach_grubler,
    numerical_mobility,
    three_rps_joints,
)
from helideck.kinematics.singularity import (
    leg_angle_matrices,
    nearest_singularity,
    singularity_map,
    singularity_measures,
)
from helideck.kinematics.thesis import ThesisModel
from helideck.kinematics.workspace import heave_range, reachable, workspace

from conftest import random_workspace_poses


def test_kutzbach_grubler_4_2():
    assert kutzbach_grubler(THREE_RPS_LINKS, three_rps_joints()) == 3
    # the conference paper's n = 3 cannot give 3 DOF
    assert kutzbach_grubler(3, three_rps_joints()) != 3


def test_numerical_mobility_three_free_zero_locked(any_kin):
    for q in random_workspace_poses(any_kin, 25, seed=8):
        pose = any_kin.ik(*q).pose
        assert numerical_mobility(any_kin.design.geometry, pose) == (3, 0)


def test_generalised_leg_angle_matrices_equal_thesis_4_29(kin, proto):
    """For the thesis layout the generalised A, B equal (4.29)'s A and the derived B."""
    tm = ThesisModel(proto)
    for q in random_workspace_poses(kin, 20, seed=2):
        r = kin.ik(*q)
        A, B = leg_angle_matrices(kin, r.lengths, r.leg_angles)
        assert A == pytest.approx(tm.matrix_A(r.leg_angles, r.lengths), abs=1e-12)
        assert B == pytest.approx(tm.matrix_B(r.leg_angles, r.lengths), abs=1e-12)


def test_det_B_vanishes_at_level_home_for_equal_radii(kin):
    """Artefact of phi as output coordinates: heave keeps phi = 90 deg (docs/kinematics.md)."""
    h = kin.home()
    _, B = leg_angle_matrices(kin, h.lengths, h.leg_angles)
    assert abs(np.linalg.det(B)) < 1e-15
    m = singularity_measures(kin, h.pose[None])
    assert m["wrench_sigma_min"][0] > 0.5  # the mechanism itself is far from singular there


@pytest.mark.parametrize("orientation", ["helideck", "radial"])
def test_platform_in_the_base_plane_is_singular(orientation):
    """Ref. [28] of the thesis: the platform fallen onto the base. With h < H the legs then lie in the
    base plane, so all six wrench lines are coplanar: rank 3, sigma_min -> 0."""
    from helideck.kinematics import ExactKinematics
    from helideck.params import design_from_mapping

    d = design_from_mapping({
        "name": "small-top",
        "geometry": {"base_radius_m": 0.5, "platform_radius_m": 0.3, "home_height_m": 0.5,
                     "orientation": orientation},
        "limits": {"retracted_length_m": 0.1, "stroke_m": 0.8, "usable_stroke_m": 0.8},
    })
    k = ExactKinematics(d)
    r = k.ik(1e-6, 0.0, 0.0, check_limits=False)
    m = singularity_measures(k, r.pose[None])
    assert m["wrench_sigma_min"][0] < 1e-5
    W = wrench_matrix(d.geometry, r.pose, length_scale=0.3)
    assert np.linalg.matrix_rank(W, tol=1e-4) == 3
    # and away from it the same design is regular
    assert singularity_measures(k, k.ik(0.4, 0.0, 0.0, check_limits=False).pose[None])["wrench_sigma_min"][0] > 0.1


def test_no_singularity_inside_workspace_for_either_layout(any_kin):
    """Verdict on the thesis claim (§2.1.1, §4.4): both layouts are regular inside the workspace."""
    q = random_workspace_poses(any_kin, 4000, seed=21)
    res = any_kin.ik_batch(q)
    m = singularity_measures(any_kin, res.pose)
    assert m["wrench_sigma_min"].min() > 0.5
    assert np.abs(m["det_J_inv_rel"]).min() > 0.8
    assert m["constraint_sigma_min"].min() > 0.7


def test_nearest_singularity_is_real(kin):
    ray = nearest_singularity(kin, 0.6131, n_dirs=24)
    assert math.radians(30) < ray.tilt_rad < math.radians(60)
    q = np.array([[0.6131, ray.tilt_rad * math.cos(ray.direction_rad), ray.tilt_rad * math.sin(ray.direction_rad)]])
    m = singularity_measures(kin, kin.ik_batch(q).pose)
    assert m["wrench_sigma_min"][0] < 2e-3


def test_singularity_map_shapes(kin):
    g = np.radians(np.linspace(-20, 20, 9))
    m = singularity_map(kin, 0.6131, g, g, 0.27)
    assert m.reachable.shape == (9, 9) and m.measures["wrench_cond"].shape == (9, 9)
    assert m.reachable[4, 4]


def test_level_heave_range_is_the_stroke_for_equal_radii(any_kin):
    """H = h: legs stay vertical in pure heave, so z spans exactly the leg range."""
    for s in (0.27, 0.30):
        lo, hi = heave_range(any_kin, s)
        exp = any_kin.design.limits.leg_range_m(s)
        assert (lo, hi) == pytest.approx(exp, abs=1e-9)


def test_workspace_points_respect_the_stroke(kin):
    """The mask equals an independent computation: closed-form parasitic motion (docs/kinematics.md §2),
    joint points from rotations, stroke check."""
    from helideck.kinematics.rotations import rpy_to_matrix

    w = workspace(kin, 0.27, n_z=7, n_angle=31)
    g = kin.design.geometry
    H, h = g.base_radius_m, g.platform_radius_m
    Z, A, B = np.meshgrid(w.z_m, w.alpha_rad, w.beta_rad, indexing="ij")
    z, a, b = Z.ravel(), A.ravel(), B.ravel()
    p = np.stack([(h * np.cos(b) - H) / 2, -h * np.sin(a) * np.sin(b), z], axis=1)
    R = rpy_to_matrix(a, b, np.zeros_like(a))
    L = np.linalg.norm(p[:, None, :] + np.einsum("nij,kj->nki", R, g.b_P) - g.a_B, axis=-1)
    lo, hi = 0.6131 - 0.135, 0.6131 + 0.135
    inside = np.all((L >= lo - 1e-12) & (L <= hi + 1e-12), axis=1)
    assert np.array_equal(w.mask.ravel(), inside)
    assert 0.2 < inside.mean() < 0.9  # a real boundary runs through the grid


def test_workspace_roll_symmetry_and_stroke_monotonicity(kin):
    """Mirror symmetry y -> -y of the layout; a longer stroke contains the shorter one's set."""
    w27 = workspace(kin, 0.27, angle_limits=False, n_z=5, n_angle=61)
    for r in w27.ranges():
        if not math.isnan(r.roll_max):
            assert r.roll_min == pytest.approx(-r.roll_max, abs=1e-12)
    w30 = workspace(kin, 0.30, z_m=w27.z_m, angle_limits=False, n_angle=61)
    assert np.all(w30.mask[w27.mask])
    assert w30.volume > w27.volume


def test_full_15_degree_square_not_reachable_on_027(kin):
    """At home height, (15, 15) deg needs l3 beyond the 0.27 m stroke; (11, 11) fits."""
    assert not reachable(kin, np.array([[0.6131, math.radians(15), math.radians(15)]]), 0.27)[0]
    assert reachable(kin, np.array([[0.6131, math.radians(11), math.radians(11)]]), 0.27)[0]
