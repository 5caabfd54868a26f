"""The MuJoCo virtual prototype against the thesis's ADAMS results (Table 5.3) and its solver settings."""

from __future__ import annotations

import math

import numpy as np

from helideck.kinematics.exact import ExactKinematics
from helideck.kinematics.rotations import matrix_to_rpy
from helideck.params.records import Design
from helideck.plants.mjcf import MjcfOptions, build_mjcf, home_leg_lengths
from helideck.studies import thesis_data as T
from helideck.studies.table import Table

__all__ = ["settle", "table_5_3", "loop_closure_table"]


def _model(design: Design, options: MjcfOptions):
    import mujoco

    m = mujoco.MjModel.from_xml_string(build_mjcf(design, options=options))
    return m, mujoco.MjData(m)


def settle(design: Design, lengths: np.ndarray, *, gravity_m_s2: float = 0.0, steps: int = 3000,
           options: MjcfOptions | None = None) -> dict:
    """Servo the slides to ``lengths`` and let the model settle; returns pose, leg angles and loop error."""
    import mujoco

    o = options or MjcfOptions(gravity_m_s2=gravity_m_s2, actuator="position", slide_damping_N_s_m=500.0,
                               hinge_damping_N_m_s=5.0)
    m, d = _model(design, o)
    lh = home_leg_lengths(design)
    d.ctrl[:] = np.asarray(lengths, float) - lh
    for _ in range(steps):
        mujoco.mj_step(m, d)
    adr = m.jnt_qposadr[m.joint("platform_free").id]
    R = np.empty(9)
    mujoco.mju_quat2Mat(R, d.qpos[adr + 3:adr + 7])
    pose = np.concatenate([d.qpos[adr:adr + 3], matrix_to_rpy(R.reshape(3, 3))])
    sl = [m.jnt_qposadr[m.joint(f"slide{i + 1}").id] for i in range(3)]
    L = lh + d.qpos[sl]
    gap = max(float(np.linalg.norm(d.site(f"leg{i + 1}_tip").xpos - d.site(f"platform_b{i + 1}").xpos))
              for i in range(3))
    phi = ExactKinematics(design).leg_angles(pose)
    return {"pose": pose, "lengths": L, "leg_angles": phi, "loop_gap_m": gap, "qvel_max": float(np.abs(d.qvel).max())}


def table_5_3(design: Design) -> Table:
    """Table 5.3 (ADAMS) with a MuJoCo column: the same printed lengths (row 6 l3 = 0.7101)."""
    L = np.array(T.TABLE_5_1_LENGTHS_PRINTED, float)
    i, j, v = T.TABLE_5_1_MISPRINT
    L[i, j] = v
    kin = ExactKinematics(design)
    rows = []
    for k in range(len(L)):
        mj = settle(design, L[k])
        ex = kin.fk(L[k], check_limits=False)
        ours = list(np.degrees(mj["leg_angles"])) + [math.degrees(mj["pose"][3]), math.degrees(mj["pose"][4])]
        fk = list(np.degrees(ex.leg_angles)) + [math.degrees(ex.pose[3]), math.degrees(ex.pose[4])]
        # ADAMS's columns read as (phi1, 180 - phi3, phi2, alpha, beta) of our legs (see the notes)
        remap = [ours[0], 180.0 - ours[2], ours[1], ours[3], ours[4]]
        for name, adams, fk_pub, o, rm, f in zip(("phi1", "phi2", "phi3", "alpha", "beta"), T.TABLE_5_3[k],
                                                 T.TABLE_5_2[k], ours, remap, fk):
            rows.append((k + 1, name, float(fk_pub), float(adams), float(o), float(o - adams), float(rm - adams),
                         float(o - f)))
    return Table(
        key="table_5_3_adams_mujoco", title="Table 5.3: ADAMS vs MuJoCo for the Table 5.1 lengths",
        columns=("row", "quantity", "published FK (5.2) [deg]", "ADAMS (5.3) [deg]", "MuJoCo [deg]",
                 "MuJoCo - ADAMS [deg]", "MuJoCo - ADAMS, legs 2/3 remapped [deg]", "MuJoCo - exact FK [deg]"),
        rows=tuple(rows), digits=3,
        source="Thesis Tables 5.2, 5.3; helideck MuJoCo model (gravity off, slides servoed, settled 3 s)",
        notes=("Table 5.3's phi2 and phi3 do not follow the legs of the same row (NOTES.md calls it a row shift)."
               " They match exactly when read as ADAMS phi2 = 180 deg - our phi3 and ADAMS phi3 = our phi2: legs 2"
               " and 3 swapped and one angle measured from the outward side (row 1: 180 - 88.83 = 91.17, 88.31)."
               " With that reading every leg angle agrees within 0.01 deg; alpha and beta agree with ADAMS to"
               " 0.065 deg, as the thesis says.",
               "MuJoCo and the exact FK agree to solver precision: they are independent solutions of the same"
               " mechanism."),
    )


def loop_closure_table(design: Design) -> Table:
    """Loop-closure error of the connect constraints with gravity on, for solver settings."""
    kin = ExactKinematics(design)
    poses = [(design.geometry.home_height_m, 0.0, 0.0), (0.6131, math.radians(12), math.radians(-8)),
             (0.55, math.radians(-10), math.radians(6))]
    rows = []
    for dt in (1e-3, 5e-4):
        for solref in ((0.02, 1.0), (0.005, 1.0), (0.002, 1.0)):
            if solref[0] < 2 * dt:
                continue
            o = MjcfOptions(timestep_s=dt, gravity_m_s2=9.80665, actuator="position", slide_damping_N_s_m=500.0,
                            hinge_damping_N_m_s=5.0, connect_solref=solref)
            gaps = [settle(design, kin.ik(*q, check_limits=False).lengths, options=o, steps=int(3.0 / dt))["loop_gap_m"]
                    for q in poses]
            rows.append((dt, f"{solref[0]:g} {solref[1]:g}", " ".join(f"{v:g}" for v in o.connect_solimp),
                         1000 * max(gaps), max(gaps) < 1e-4))
    return Table(
        key="mujoco_loop_closure", title="MuJoCo loop-closure error with gravity on (8.9 kg platform, LA23-class legs)",
        columns=("timestep [s]", "connect solref", "connect solimp", "max gap [mm]", "< 0.1 mm"),
        rows=tuple(rows), digits=4,
        source="helideck MuJoCo model; gap = distance between leg tip and platform joint site after settling 3 s",
    )


def plant_comparison_table(design: Design, duration_s: float = 8.0) -> Table:
    """Reduced, rigid and MuJoCo on the thesis manoeuvres with the same controller and inertias."""
    from helideck.plants.mjcf import DEFAULT_LEGS
    from helideck.studies.reproduce_control import MANOEUVRES, _stroke_for
    from helideck.studies.track import TrackSpec, run_track

    rows = []
    for label, roll, pitch in MANOEUVRES:
        d = _stroke_for(design, roll, pitch)
        runs = {}
        for plant in ("reduced", "rigid", "mujoco"):
            spec = TrackSpec(roll_rad=math.radians(roll), pitch_rad=math.radians(pitch), plant=plant,
                             leg_inertia=None if plant == "reduced" else DEFAULT_LEGS, duration_s=duration_s)
            runs[plant] = run_track(d, spec)
        ref = runs["mujoco"]
        for plant, r in runs.items():
            n = min(r.t.size, ref.t.size)
            da = math.degrees(float(np.abs(r.pose[:n, 3] - ref.pose[:n, 3]).max()))
            db = math.degrees(float(np.abs(r.pose[:n, 4] - ref.pose[:n, 4]).max()))
            rows.append((label, plant, max(r.metrics["max_tracking_error_m"]),
                         r.metrics["final_attitude_error_deg"]["roll"], r.metrics["final_attitude_error_deg"]["pitch"],
                         da, db))
    return Table(
        key="plants_vs_mujoco", title="Thesis manoeuvres on the reduced, rigid and MuJoCo plants (same PID, k_i = 800)",
        columns=("manoeuvre", "plant", "max leg tracking error [m]", "final roll error [deg]", "final pitch error [deg]",
                 "max |alpha - alpha_mujoco| [deg]", "max |beta - beta_mujoco| [deg]"),
        rows=tuple(rows), digits=5,
        source="Thesis §5.4 (Fig. 5.11-5.16); helideck MuJoCo model; rigid and MuJoCo with the same LA23-class legs,"
               " the reduced model with massless legs (its assumption)",
    )


def wood_aluminium_table(design: Design, duration_s: float = 8.0) -> Table:
    """IJARS Fig. 16-19 on MuJoCo: wood 9 kg vs aluminium 56.1 kg, fixed-mass PID vs identified mass."""
    from helideck.studies.track import TrackSpec, run_track

    rows = []
    for label, mass in (("wood", 9.0), ("aluminium", 56.1)):
        for ident in (False, True):
            spec = TrackSpec(roll_rad=math.radians(10), controller="adaptive-pid" if ident else "pid", plant="mujoco",
                             platform_mass_kg=mass, controller_mass_kg=8.9, identify=ident,
                             initial_masses_kg=(8.0, 30.0, 20.0), duration_s=duration_s)
            r = run_track(design, spec)
            m = r.metrics
            rows.append((label, mass, "identified" if ident else "fixed 8.9 kg", max(m["max_tracking_error_m"]),
                         m["final_attitude_error_deg"]["roll"], max(m["peak_force_N"]),
                         ", ".join(f"{v:.2f}" for v in m["identified_mass_kg"]) if ident else "-"))
    return Table(
        key="wood_aluminium_mujoco", title="IJARS Fig. 16-19 on MuJoCo: platform mass vs the controller's mass",
        columns=("platform", "mass [kg]", "controller mass", "max leg tracking error [m]", "final roll error [deg]",
                 "peak force [N]", "identified per leg [kg]"),
        rows=tuple(rows), digits=5,
        source="Thesis Annex D (IJARS 2019, Fig. 16-19); alpha = 10 deg; weight feed-forward from the controller's"
               " mass; identified masses include the legs' share on MuJoCo",
    )
