"""MJCF generator: the virtual prototype of any design as a MuJoCo model (in place of the thesis's ADAMS).

Structure (frames as in ``docs/conventions.md``; MuJoCo's world is our base frame B):

* ``base``: the fixed base (or, with ``moving_base=True``, a free body welded to the mocap body
  ``base_target`` so a prescribed 6-DOF deck motion can drive it);
* per leg i, body ``leg{i}_cylinder`` at ``A_i`` with a hinge about the revolute axis ``u_i``, and a child
  ``leg{i}_rod`` with a slide joint along the leg's home direction; the rod tip site ``leg{i}_tip`` sits at
  the home joint centre ``B_i``;
* ``platform``: a free body at the home pose with sites ``platform_b{i}`` at the ``b_i`` and an IMU site;
* the loops close with ``connect`` equality constraints between ``leg{i}_tip`` and ``platform_b{i}``
  (the spherical joints);
* actuators on the slides: force ``motor`` actuators (the default) or ``position`` servos;
* sensors: slide position and speed (leg length minus the home length, and its rate), actuator force,
  and an accelerometer, gyro and orientation at the platform IMU site;
* contacts are disabled (``<flag contact="disable"/>``): stray self-contacts corrupt the dynamics and
  triple the step cost.

The slide position is the extension from the home length: ``l_i = l_home_i + qpos[slide_i]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from xml.sax.saxutils import quoteattr

import numpy as np

from helideck.dynamics.body import LegInertia, RigidBody, disc
from helideck.errors import ParameterError, check_positive
from helideck.kinematics.exact import ExactKinematics
from helideck.kinematics.rotations import rpy_to_matrix
from helideck.params.records import Design

__all__ = ["MjcfOptions", "build_mjcf", "home_leg_lengths", "platform_quat", "DEFAULT_LEGS"]

#: Leg inertia used when none is given: an LA23-class actuator (assumption: piston rod 0.5 kg lumped at
#: the spherical joint, housing 1.0 kg with its COM 0.15 m from the revolute axis and 0.05 kg m^2 about
#: it). Massless legs make the MuJoCo model stiff and unstable: the leg hinge and slide would carry
#: no inertia between the actuators and the loop-closing constraints.
DEFAULT_LEGS = LegInertia(rod_mass_kg=0.5, housing_inertia_kg_m2=0.05, housing_mass_kg=1.0, housing_com_m=0.15)


@dataclass(frozen=True)
class MjcfOptions:
    """Settings of the generated model (SI)."""

    timestep_s: float = 1e-3
    gravity_m_s2: float = 9.80665
    actuator: str = "motor"  # or "position"
    position_kp_N_m: float = 2e4
    slide_damping_N_s_m: float = 0.0
    hinge_damping_N_m_s: float = 0.0
    connect_solref: tuple[float, float] = (0.002, 1.0)
    connect_solimp: tuple[float, float, float] = (0.99, 0.999, 0.001)
    integrator: str = "implicitfast"
    moving_base: bool = False
    force_range_N: float | None = None
    leg_radius_m: float = 0.03
    platform_thickness_m: float = 0.02

    def __post_init__(self) -> None:
        check_positive("timestep_s", self.timestep_s)
        check_positive("gravity_m_s2", self.gravity_m_s2, strict=False)
        if self.actuator not in ("motor", "position"):
            raise ParameterError("actuator", self.actuator, "'motor' or 'position'")
        if self.integrator not in ("Euler", "RK4", "implicit", "implicitfast"):
            raise ParameterError("integrator", self.integrator, "a MuJoCo integrator name")
        check_positive("connect_solref[0]", self.connect_solref[0])
        if self.connect_solref[0] < 2 * self.timestep_s:
            raise ParameterError("connect_solref[0]", self.connect_solref[0],
                                 f">= 2 x timestep = {2 * self.timestep_s:g} s (MuJoCo's stability rule)")


def home_leg_lengths(design: Design) -> np.ndarray:
    return ExactKinematics(design).home().lengths


def platform_quat(pose: np.ndarray) -> np.ndarray:
    """MuJoCo quaternion (w, x, y, z) of ``R = Rx(a) Ry(b) Rz(g)``."""
    R = rpy_to_matrix(pose[3], pose[4], pose[5])
    w = math.sqrt(max(0.0, 1.0 + R[0, 0] + R[1, 1] + R[2, 2])) / 2.0
    if w > 1e-6:
        return np.array([w, (R[2, 1] - R[1, 2]) / (4 * w), (R[0, 2] - R[2, 0]) / (4 * w), (R[1, 0] - R[0, 1]) / (4 * w)])
    # 180 deg rotations: not reachable by this mechanism, kept for completeness
    i = int(np.argmax(np.diag(R)))
    q = np.zeros(4)
    q[1 + i] = math.sqrt(max(0.0, 1.0 + 2 * R[i, i] - np.trace(R))) / 2.0
    return q


def _v(a) -> str:
    return " ".join(f"{float(x):.12g}" for x in np.ravel(a))


def build_mjcf(design: Design, body: RigidBody | None = None, legs: LegInertia | None = None,
               options: MjcfOptions | None = None) -> str:
    """MJCF text of the design's virtual prototype (see the module docstring)."""
    o = options or MjcfOptions()
    g = design.geometry
    body = body or disc(8.9, g.platform_radius_m, o.platform_thickness_m, com_height_m=0.01)
    legs = DEFAULT_LEGS if legs is None else legs
    if legs.rod_mass_kg <= 0 or legs.housing_mass_kg <= 0 or legs.housing_inertia_kg_m2 <= 0:
        raise ParameterError("legs", legs, "a leg inertia with rod mass, housing mass and housing inertia > 0",
                             detail="massless legs make the MuJoCo loop closure stiff and unstable")
    kin = ExactKinematics(design)
    home = kin.home()
    lh = home.lengths
    P0 = home.pose[:3]
    q0 = platform_quat(home.pose)
    I = body.I_c
    lo, hi = design.limits.leg_min_m, design.limits.leg_max_m
    fr = o.force_range_N
    out = []
    w = out.append
    w(f'<mujoco model={quoteattr("helideck-" + design.name)}>')
    w('  <compiler angle="radian" autolimits="true"/>')
    w(f'  <option timestep="{o.timestep_s:.9g}" gravity="0 0 {-o.gravity_m_s2:.9g}" integrator="{o.integrator}">')
    w('    <flag contact="disable"/>')
    w('  </option>')
    w('  <default>')
    w('    <geom contype="0" conaffinity="0" group="1" rgba="0.6 0.6 0.65 1"/>')
    w('    <site group="2" size="0.01"/>')
    w('  </default>')
    w('  <worldbody>')
    if o.moving_base:
        w('    <body name="base_target" mocap="true"/>')
        w('    <body name="base">')
        w('      <freejoint name="base_free"/>')
        w('      <inertial pos="0 0 0" mass="1000" diaginertia="100 100 100"/>')
    else:
        w('    <body name="base">')
    w(f'      <geom name="base_plate" type="cylinder" size="{1.1 * g.base_radius_m:.6g} 0.01" pos="0 0 -0.01" '
      f'rgba="0.3 0.3 0.35 1"/>')
    for i in range(3):
        a = g.a_B[i]
        u = g.u_B[i]
        s0 = (home.pose[:3] + rpy_to_matrix(*home.pose[3:]) @ g.b_P[i] - a) / lh[i]
        hm = legs.housing_mass_kg
        # housing inertia about A_i -> an isotropic inertia about its own COM (parallel-axis theorem);
        # LegInertia guarantees I_A >= m d^2
        I_com = max(legs.housing_inertia_kg_m2 - hm * legs.housing_com_m ** 2, 1e-9)
        w(f'      <body name="leg{i + 1}_cylinder" pos="{_v(a)}">')
        w(f'        <joint name="revolute{i + 1}" type="hinge" axis="{_v(u)}" damping="{o.hinge_damping_N_m_s:.6g}"/>')
        w(f'        <inertial pos="{_v(legs.housing_com_m * s0)}" mass="{hm:.9g}" '
          f'diaginertia="{I_com:.9g} {I_com:.9g} {I_com:.9g}"/>')
        w(f'        <geom type="capsule" fromto="0 0 0 {_v(0.5 * lo * s0)}" size="{o.leg_radius_m:.6g}" mass="0"/>')
        w(f'        <body name="leg{i + 1}_rod">')
        w(f'          <joint name="slide{i + 1}" type="slide" axis="{_v(s0)}" range="{lo - lh[i]:.9g} {hi - lh[i]:.9g}" '
          f'damping="{o.slide_damping_N_s_m:.6g}"/>')
        rm = legs.rod_mass_kg
        w(f'          <inertial pos="{_v(lh[i] * s0)}" mass="{rm:.9g}" diaginertia="1e-9 1e-9 1e-9"/>')
        w(f'          <geom type="capsule" fromto="{_v(0.45 * lo * s0)} {_v(lh[i] * s0)}" size="{0.6 * o.leg_radius_m:.6g}" '
          f'mass="0" rgba="0.8 0.8 0.85 1"/>')
        w(f'          <site name="leg{i + 1}_tip" pos="{_v(lh[i] * s0)}"/>')
        w('        </body>')
        w('      </body>')
    w('    </body>')
    w(f'    <body name="platform" pos="{_v(P0)}" quat="{_v(q0)}">')
    w('      <freejoint name="platform_free"/>')
    w(f'      <inertial pos="{_v(body.c)}" mass="{body.mass_kg:.9g}" '
      f'fullinertia="{I[0, 0]:.9g} {I[1, 1]:.9g} {I[2, 2]:.9g} {I[0, 1]:.9g} {I[0, 2]:.9g} {I[1, 2]:.9g}"/>')
    w(f'      <geom name="deck" type="cylinder" size="{g.deck_radius_m:.6g} {0.5 * o.platform_thickness_m:.6g}" '
      f'pos="0 0 {0.5 * o.platform_thickness_m:.6g}" mass="0" rgba="0.75 0.55 0.3 1"/>')
    for i in range(3):
        w(f'      <site name="platform_b{i + 1}" pos="{_v(g.b_P[i])}"/>')
    w('      <site name="imu" pos="0 0 0"/>')
    w('    </body>')
    w('  </worldbody>')
    w('  <equality>')
    for i in range(3):
        w(f'    <connect name="spherical{i + 1}" site1="leg{i + 1}_tip" site2="platform_b{i + 1}" '
          f'solref="{_v(o.connect_solref)}" solimp="{_v(o.connect_solimp)}"/>')
    if o.moving_base:
        w('    <weld name="base_drive" body1="base_target" body2="base" solref="0.002 1"/>')
    w('  </equality>')
    w('  <actuator>')
    for i in range(3):
        frs = f' forcerange="{-fr:.9g} {fr:.9g}"' if fr else ""
        if o.actuator == "motor":
            w(f'    <motor name="act{i + 1}" joint="slide{i + 1}" gear="1"{frs}/>')
        else:
            w(f'    <position name="act{i + 1}" joint="slide{i + 1}" kp="{o.position_kp_N_m:.9g}"{frs}/>')
    w('  </actuator>')
    w('  <sensor>')
    for i in range(3):
        w(f'    <jointpos name="extension{i + 1}" joint="slide{i + 1}"/>')
    for i in range(3):
        w(f'    <jointvel name="speed{i + 1}" joint="slide{i + 1}"/>')
    for i in range(3):
        w(f'    <actuatorfrc name="force{i + 1}" actuator="act{i + 1}"/>')
    w('    <accelerometer name="imu_acc" site="imu"/>')
    w('    <gyro name="imu_gyro" site="imu"/>')
    w('    <framequat name="imu_quat" objtype="site" objname="imu"/>')
    w('  </sensor>')
    w('</mujoco>')
    return "\n".join(out) + "\n"


_ = field
