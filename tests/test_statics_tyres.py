"""Statics and tyre loads: thesis §4.6-4.7, analytic lever rules, equilibrium and virtual work."""

import math

import numpy as np
import pytest

from helideck.dynamics import Helicopter, contact_patch, gear_loads, payload_forces, thesis_reactions
from helideck.dynamics.statics import PointLoad, actuator_forces, actuator_forces_virtual_work
from helideck.dynamics.tyres import LBF_N, PSI_PA, THESIS_MINOR_FACTOR
from helideck.errors import ParameterError
from helideck.kinematics.rotations import rpy_to_matrix
from helideck.studies import thesis_data as T

from conftest import random_workspace_poses


def test_thesis_4_6_reactions(proto, kin):
    """716.66 kg at the centre, level: F1 = F2 = F3 = 2343.5 N (g = 9.81 as in the thesis)."""
    F = payload_forces(proto.geometry, kin.home().pose, T.STATICS_MASS_KG, gravity_m_s2=9.81).forces_N
    assert F == pytest.approx([T.STATICS_FORCE_N] * 3, abs=0.05)
    d = T.STATICS_D
    Ft = thesis_reactions(T.STATICS_WEIGHT_N, d["d1p"], d["d2p"], d["d2"], d["d3"])
    assert Ft == pytest.approx([T.STATICS_FORCE_N] * 3, abs=0.05)


def test_off_centre_lever_rule(proto, kin):
    """Level, vertical legs, load at (x, 0): F1 = w (1 + 2x/H) / 3, F2 = F3 (moment balance)."""
    H = proto.geometry.base_radius_m
    w = 100 * 9.80665
    for x in (-0.2, 0.1, 0.3):
        F = payload_forces(proto.geometry, kin.home().pose, 100.0, (x, 0, 0)).forces_N
        assert F[0] == pytest.approx(w * (1 + 2 * x / H) / 3, rel=1e-12)
        assert F[1] == pytest.approx(F[2], rel=1e-12)
        assert F.sum() == pytest.approx(w, rel=1e-12)


def test_two_methods_agree_and_equilibrium_holds(any_kin):
    g = any_kin.design.geometry
    rng = np.random.default_rng(12)
    for q in random_workspace_poses(any_kin, 30, seed=13):
        pose = any_kin.ik(*q).pose
        loads = [PointLoad(rng.normal(0, 500, 3), rng.uniform(-0.3, 0.3, 3)) for _ in range(3)]
        st = actuator_forces(g, pose, loads)
        assert actuator_forces_virtual_work(g, pose, loads) == pytest.approx(st.forces_N, rel=1e-9, abs=1e-8)
        # independent equilibrium check with the leg and axis vectors
        R = rpy_to_matrix(*pose[3:])
        r = g.b_P @ R.T
        L = pose[:3] + r - g.a_B
        s = L / np.linalg.norm(L, axis=1)[:, None]
        f = (st.forces_N[:, None] * s + st.constraint_N[:, None] * g.u_B)
        f_ext = sum(ld.force_N_B for ld in loads)
        m_ext = sum(np.cross(R @ ld.point_m_P, ld.force_N_B) for ld in loads)
        assert f.sum(axis=0) + f_ext == pytest.approx(np.zeros(3), abs=1e-8)
        assert np.cross(r, f).sum(axis=0) + m_ext == pytest.approx(np.zeros(3), abs=1e-8)


def test_virtual_work_with_finite_displacement(kin, proto):
    """F . dl = -(weight) . dp_load for a small motion along the mechanism (independent of the Jacobian)."""
    g = proto.geometry
    m, c = 200.0, np.array([0.1, -0.05, 0.2])
    q = np.array([0.6, 0.1, -0.08])
    F = payload_forces(g, kin.ik(*q).pose, m, c).forces_N
    for dq in np.eye(3) * 1e-6:
        p1, p0 = kin.ik(*(q + dq)), kin.ik(*(q - dq))
        dl = p1.lengths - p0.lengths

        def load_pos(pose):
            return pose[:3] + rpy_to_matrix(*pose[3:]) @ c

        dW = np.array([0, 0, -m * 9.80665]) @ (load_pos(p1.pose) - load_pos(p0.pose))
        assert F @ dl == pytest.approx(-dW, rel=1e-6, abs=1e-9)


def test_contact_patch_thesis_and_corrected():
    faithful = contact_patch(T.TYRE_LOAD_LB_PRINTED * LBF_N, 68 * PSI_PA, minor_factor=THESIS_MINOR_FACTOR)
    assert faithful.area_in2 == pytest.approx(34.81, abs=0.005)
    assert faithful.minor_axis_in == pytest.approx(5.27, abs=0.005)
    assert faithful.major_axis_in == pytest.approx(8.44, abs=0.005)
    exact = contact_patch(4300 * 9.80665 / 4, 68 * PSI_PA)
    assert exact.area_in2 == pytest.approx(9479.88 / 4 / 68, rel=1e-4)
    # the 1.6 ellipse with the exact factor has exactly the contact area
    assert math.pi / 4 * exact.minor_axis_m * exact.major_axis_m == pytest.approx(exact.area_m2, rel=1e-12)
    with pytest.raises(ParameterError, match="load_N"):
        contact_patch(-1.0, 1e5)


def test_gear_loads_level_centred_and_offset(kin, proto):
    heli = Helicopter.panther().scaled(0.2, 300.0)
    W = 300 * 9.80665
    gl = gear_loads(proto.geometry, kin.home().pose, heli)
    assert gl.normal_N == pytest.approx([W / 4] * 4, rel=1e-12)
    # CG shifted forward by e: front pair carries W/4 (1 + 2e/wheelbase) each
    e = 0.05
    h2 = Helicopter("t", 300.0, heli.wheelbase_m, heli.track_m, (e, 0.0, 0.3))
    gl = gear_loads(proto.geometry, kin.home().pose, h2)
    assert gl.normal_N[:2] == pytest.approx([W / 4 * (1 + 2 * e / heli.wheelbase_m)] * 2, rel=1e-12)
    assert not gl.lift_off
    far = Helicopter("t", 300.0, heli.wheelbase_m, heli.track_m, (heli.wheelbase_m, 0.0, 0.3))
    assert gear_loads(proto.geometry, kin.home().pose, far).lift_off


def test_gear_loads_equal_a_point_mass_at_the_cg(kin, proto):
    """The tyre forces' resultant is the weight through the CG, so actuator forces must match."""
    heli = Helicopter("t", 250.0, 0.6, 0.4, (0.03, -0.02, 0.25))
    pose = kin.ik(0.61, math.radians(6), math.radians(-4)).pose
    pos, psi, deck = (0.05, 0.04), 0.4, 0.02
    gl = gear_loads(proto.geometry, pose, heli, pos, psi, deck_height_m=deck)
    c, s = math.cos(psi), math.sin(psi)
    cg_P = np.array([pos[0], pos[1], deck]) + np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]) @ np.array(heli.cg_m_H)
    ref = payload_forces(proto.geometry, pose, 250.0, cg_P).forces_N
    assert gl.statics.forces_N == pytest.approx(ref, rel=1e-9)
    tilt = math.acos(math.cos(pose[3]) * math.cos(pose[4]))
    assert gl.normal_N.sum() == pytest.approx(250 * 9.80665 * math.cos(tilt), rel=1e-12)
