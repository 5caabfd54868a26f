"""Reproduction of the thesis's control results (§5.4-5.6, Table 5.4, 5.5, Fig. 5.11-5.24, GPI papers).

Pure computations: tables and simulation records for :mod:`helideck.io.report`.
Assumptions stated in every table: a 1 m disc platform 20 mm thick with its COM
10 mm above the joint plane; actuators ideal force sources (as in the thesis's
simulations); the move is the rest-to-rest polynomial from home over 5 s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from helideck.control.controllers import PID, pid_gains
from helideck.params.records import Design
from helideck.plants.result import SimResult
from helideck.studies import lab_tf
from helideck.studies.table import Table
from helideck.studies.track import TABLE_5_4, TrackSpec, run_track

__all__ = ["ControlReproduction", "reproduce_control", "MANOEUVRES"]

R = math.radians
MANOEUVRES = (("alpha 15", 15.0, 0.0), ("beta 15", 0.0, 15.0), ("alpha 15 + beta 15", 15.0, 15.0))


@dataclass
class ControlReproduction:
    tables: list[Table]
    runs: dict[str, SimResult] = field(default_factory=dict)
    summary: dict = field(default_factory=dict)


def _gain_table() -> Table:
    kp, ki, kd = pid_gains(0.7, 10.0, 8.0)
    rows = [("k_p", TABLE_5_4["kp"], kp, kp - TABLE_5_4["kp"], "w^2 + 2 zeta w p = 100 + 112"),
            ("k_d", TABLE_5_4["kd"], kd, kd - TABLE_5_4["kd"], "2 zeta w + p = 14 + 8"),
            ("k_i", TABLE_5_4["ki"], ki, ki - TABLE_5_4["ki"], "w^2 p = 800; Table 5.4's 8 is p itself")]
    for label, kii in (("poles with k_i = 800", 800.0), ("poles with k_i = 8 (Table 5.4)", 8.0)):
        poles = np.sort_complex(PID(mass_kg=3.0, kp=212.0, ki=kii, kd=22.0).closed_loop_poles())
        rows.append((label, None, ", ".join(f"{z.real:.4g}{z.imag:+.4g}j" for z in poles), None,
                     "slowest time constant {:.3g} s".format(1.0 / min(abs(z.real) for z in poles))))
    return Table(key="table_5_4_gains", title="Table 5.4 / (4.64): PID gains from (s^2 + 2 0.7 10 s + 100)(s + 8)",
                 columns=("quantity", "published", "ours", "diff", "note"), rows=tuple(rows), digits=3,
                 source="Thesis (4.60)-(4.64), Table 5.4",
                 notes=("With k_i = 8 the integral pole sits at -0.038 rad/s: a 26 s time constant, so within a 10 s"
                        " run the weight is carried by the proportional term (a PD in practice). The designed"
                        " polynomial needs k_i = 800.",))


def _stroke_for(design: Design, roll: float, pitch: float) -> Design:
    """The design, with the stroke lifted where the target is outside it (the ADAMS model had no end-stops)."""
    from helideck.kinematics.exact import ExactKinematics

    r = ExactKinematics(design).ik(design.geometry.home_height_m, R(roll), R(pitch), check_limits=False)
    lim = design.limits
    need = max(lim.mid_stroke_length_m - r.lengths.min(), r.lengths.max() - lim.mid_stroke_length_m) * 2 + 0.02
    if need <= lim.stroke_m:
        return design
    new_lim = replace(lim, stroke_m=need, usable_stroke_m=need,
                      retracted_length_m=lim.mid_stroke_length_m - need / 2)
    return replace(design, name=design.name + " (stroke lifted)", limits=new_lim)


def reproduce_control(design: Design, *, duration_s: float = 8.0) -> ControlReproduction:
    tables = [_gain_table()]
    runs: dict[str, SimResult] = {}
    rows = []
    cmp_rows = []
    ctrls = (("PID k_i=8 (Table 5.4)", "pid", {"kp": 212.0, "ki": 8.0, "kd": 22.0}),
             ("PID k_i=800 (designed)", "pid", {}),
             ("GPI order 4", "gpi", {}))
    for label, roll, pitch in MANOEUVRES:
        d = _stroke_for(design, roll, pitch)
        for cname, ckind, gains in ctrls:
            res_by_plant = {}
            for plant in ("reduced", "rigid", "decoupled"):
                spec = TrackSpec(roll_rad=R(roll), pitch_rad=R(pitch), controller=ckind, plant=plant, gains=gains,
                                 gravity_feedforward=False, duration_s=duration_s)
                r = run_track(d, spec)
                res_by_plant[plant] = r
                m = r.metrics
                rows.append((label, cname, plant, d.limits.stroke_m, max(m["max_tracking_error_m"]),
                             m["final_attitude_error_deg"]["roll"], m["final_attitude_error_deg"]["pitch"],
                             max(m["peak_force_N"])))
                if ckind == "pid" and not gains and plant == "rigid":
                    runs[f"track_{label.replace(' ', '').replace('+', '_')}"] = r
            a, b = res_by_plant["reduced"], res_by_plant["rigid"]
            n = min(a.t.size, b.t.size)
            da = np.degrees(np.abs(a.pose[:n, 3] - b.pose[:n, 3])).max()
            db = np.degrees(np.abs(a.pose[:n, 4] - b.pose[:n, 4])).max()
            cmp_rows.append((label, cname, da, db))
    tables.append(Table(
        key="tracking_5_11_5_16", title="Fig. 5.11-5.16: tracking runs, Table 5.4 parameters (M = 8.9 kg)",
        columns=("manoeuvre", "controller", "plant", "stroke_m", "max leg tracking error [m]",
                 "final roll error [deg]", "final pitch error [deg]", "peak force [N]"),
        rows=tuple(rows), digits=4,
        source="Thesis §5.4, Fig. 5.11-5.16, Table 5.4; rest-to-rest move from home over 5 s, 8 s runs, gravity on,"
               " no weight feedforward (the thesis's law (4.60))",
        notes=("alpha = beta = 15 deg needs l3 = 0.791 m, beyond the LA23's 0.30 m stroke: that run lifts the stroke"
               " (the ADAMS model had no end-stops).",
               "With k_i = 8 the weight share (29 N per leg) sags the platform by m g / (m k_p) = g / k_p = 46 mm,"
               " recovered with the 26 s integral time constant: the error column shows it."),
    ))
    tables.append(Table(
        key="reduced_vs_rigid", title="The thesis's '+-2 deg': reduced model vs exact rigid model, same controller",
        columns=("manoeuvre", "controller", "max |alpha_reduced - alpha_rigid| [deg]",
                 "max |beta_reduced - beta_rigid| [deg]"), rows=tuple(cmp_rows), digits=4,
        source="Thesis §5.4 / abstract: 'dynamic model vs ADAMS: max error +-2 deg'",
        notes=("Both plants are closed-loop on leg lengths, so their attitude difference measures how the model"
               " error shows through the control loop; the leg lengths themselves come from the same exact IK.",),
    ))

    # identification (Fig. 5.18-5.24): wood then aluminium, guesses 8, 30, 20 kg, platform moving in z only
    id_rows = []
    for label, mass in (("wood platform", 9.0), ("aluminium platform", 56.1)):
        spec = TrackSpec(z_m=design.geometry.home_height_m + 0.05, controller="adaptive-pid", plant="rigid",
                         platform_mass_kg=mass, controller_mass_kg=8.9, identify=True,
                         initial_masses_kg=(8.0, 30.0, 20.0), duration_s=duration_s, t_move_s=3.0)
        r = run_track(design, spec)
        runs[f"identification_{mass:g}kg"] = r
        m = r.metrics
        for i in range(3):
            id_rows.append((label, f"l{i + 1}", (8.0, 30.0, 20.0)[i], m["true_mass_kg"][i], m["identified_mass_kg"][i],
                            m["identified_mass_kg"][i] - m["true_mass_kg"][i], m["identification_settle_s"][i]))
    spec = TrackSpec(z_m=design.geometry.home_height_m + 0.05, controller="adaptive-pid", plant="rigid",
                     platform_mass_kg=9.0, controller_mass_kg=8.9, identify=True, duration_s=duration_s, t_move_s=6.0,
                     mass_step=(4.0, 47.1))
    r = run_track(design, spec)
    runs["identification_mass_step"] = r
    m = r.metrics
    for i in range(3):
        id_rows.append(("9 -> 56.1 kg at t = 4 s", f"l{i + 1}", 8.0, m["true_mass_kg"][i], m["identified_mass_kg"][i],
                        m["identified_mass_kg"][i] - m["true_mass_kg"][i], m["identification_settle_s"][i] - 4.0))
    tables.append(Table(
        key="identification_5_18_5_24", title="Fig. 5.18-5.24: algebraic identification of the mass per actuator",
        columns=("run", "leg", "initial guess [kg]", "true share [kg]", "identified [kg]", "diff [kg]",
                 "settle within 2 % [s]"), rows=tuple(id_rows), digits=3,
        source="Thesis §5.5 (9 kg wood, 56.1 kg aluminium; guesses 8, 30, 20 kg; 'about 3 kg per actuator')",
        notes=("Adaptive PID on the rigid plant, the platform raised 50 mm in 3 s; true share = static actuator force / g"
               " at home. The mass-step row's settle time is counted from the step (the restart fires by itself).",),
    ))

    # GPI disturbance (SOMIM 2018): mass raised to 55.8 kg, same gains, gravity off
    g_rows = []
    for label, mass in (("nominal 8.9 kg", 8.9), ("disturbed 55.8 kg", 55.8)):
        for cname, ckind in (("GPI order 4", "gpi"), ("GPI order 6", "gpi-cubic"), ("PID k_i=800", "pid"),
                             ("ADRC", "adrc")):
            spec = TrackSpec(roll_rad=R(15.0), controller=ckind, plant="rigid", platform_mass_kg=mass,
                             controller_mass_kg=8.9, gravity_m_s2=0.0, duration_s=duration_s)
            r = run_track(design, spec)
            if ckind == "gpi":
                runs[f"gpi_{mass:g}kg"] = r
            mm = r.metrics
            g_rows.append((label, cname, max(mm["max_tracking_error_m"]), mm["final_attitude_error_deg"]["roll"],
                           max(mm["peak_force_N"])))
    tables.append(Table(
        key="gpi_disturbance", title="SOMIM/IASTEM 2018: GPI with the platform mass raised to 55.8 kg, same gains",
        columns=("case", "controller", "max leg tracking error [m]", "final roll error [deg]", "peak force [N]"),
        rows=tuple(g_rows), digits=5,
        source="Thesis Annex D.3 (SOMIM 2018, IASTEM 2018): alpha = 15 deg, gravity off, controller mass 8.9 kg",
    ))

    for t in (lab_tf.table_published(), lab_tf.table_open_loop(), lab_tf.table_time_unit(), lab_tf.table_closed_loop()):
        tables.append(t)
    summary = {
        "table_5_4_ki_designed": pid_gains()[1],
        "reduced_vs_rigid_max_deg": max(max(r[2], r[3]) for r in cmp_rows),
        "identification_max_rel_error": max(abs(r[5]) / r[3] for r in id_rows),
        "identification_max_settle_s": max(r[6] for r in id_rows),
    }
    return ControlReproduction(tables=tables, runs=runs, summary=summary)
