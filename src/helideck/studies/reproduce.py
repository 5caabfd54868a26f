"""Reproduction of the thesis's kinematic, static and tyre results (Ch. 4-5).

Every function returns :class:`~helideck.studies.table.Table` records with
the published value, ours and the difference side by side, plus the raw grids
the report plots. Nothing here writes files.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from helideck.dynamics.statics import payload_forces, thesis_reactions
from helideck.dynamics.tyres import LBF_N, PSI_PA, THESIS_MINOR_FACTOR, Helicopter, contact_patch, gear_loads
from helideck.kinematics.exact import ExactKinematics, Status
from helideck.kinematics.mobility import THREE_RPS_LINKS, kutzbach_grubler, numerical_mobility, three_rps_joints
from helideck.kinematics.singularity import (
    SingularityMap,
    SingularityRay,
    nearest_singularity,
    singularity_map,
    singularity_measures,
)
from helideck.kinematics.thesis import ThesisModel
from helideck.kinematics.workspace import Workspace, heave_range, workspace
from helideck.params.records import Design
from helideck.studies import thesis_data as T
from helideck.studies.table import Table

__all__ = ["Discrepancy", "KinematicsReproduction", "reproduce_kinematics", "discrepancy_grid"]

D = math.degrees
R = math.radians


def _printed_lengths(corrected: bool = True) -> np.ndarray:
    L = np.array(T.TABLE_5_1_LENGTHS_PRINTED, float)
    if corrected:
        i, j, v = T.TABLE_5_1_MISPRINT
        L[i, j] = v
    return L


def table_5_1(model: ThesisModel) -> Table:
    """Published IK (4.10) vs Table 5.1."""
    rows = []
    Lp = np.array(T.TABLE_5_1_LENGTHS_PRINTED)
    Lc = _printed_lengths(True)
    for k, (a, b) in enumerate(T.TABLE_5_1_ANGLES_DEG):
        L, _ = model.ik(R(a), R(b))
        for i in range(3):
            note = "misprint: Table 5.2 and the papers print 0.7101" if (k, i) == T.TABLE_5_1_MISPRINT[:2] else ""
            rows.append((k + 1, a, b, f"l{i + 1}", float(Lp[k, i]), float(Lc[k, i]), float(L[i]),
                         float(L[i] - Lc[k, i]), note))
    return Table(
        key="table_5_1_ik", title="Table 5.1: inverse kinematics (published model, eq. 4.7-4.11)",
        columns=("row", "alpha_deg", "beta_deg", "leg", "printed_m", "published_m", "ours_m", "diff_m", "note"),
        rows=tuple(rows), source="Thesis Table 5.1; published model helideck.kinematics.thesis",
        notes=("'published' is the printed value with the row-6 misprint corrected.",
               "Acceptance: |diff| < 5e-5 m (4 printed decimals)."),
    )


def table_5_2(model: ThesisModel, kin: ExactKinematics) -> Table:
    """Published FK (Newton-Kantorovich, 10 iterations) on the printed lengths vs Table 5.2."""
    rows = []
    Lc = _printed_lengths(True)
    for k in range(len(T.TABLE_5_2)):
        pub = T.TABLE_5_2[k]
        r = model.fk(Lc[k], iterations=10)
        ex = kin.fk(Lc[k], check_limits=False)
        ours = list(np.degrees(r.leg_angles)) + [D(r.alpha), D(r.beta)]
        exact = list(np.degrees(ex.leg_angles)) + [D(ex.pose[3]), D(ex.pose[4])]
        for name, p, o, e in zip(("phi1", "phi2", "phi3", "alpha", "beta"), pub, ours, exact):
            rows.append((k + 1, name, float(p), float(o), float(o - p), float(e)))
    return Table(
        key="table_5_2_fk", title="Table 5.2: forward kinematics of the Table 5.1 lengths",
        columns=("row", "quantity", "published_deg", "ours_deg", "diff_deg", "exact_fk_deg"),
        rows=tuple(rows), digits=3,
        source="Thesis Table 5.2; FK (4.12)-(4.25) in helideck.kinematics.thesis; exact FK helideck.kinematics.exact",
        notes=("ours: thesis FK, 10 Newton-Kantorovich iterations from phi = 90 deg, (4.15) with typos fixed,"
               " angles by arccos (4.23 supplement, 4.25).",
               "exact_fk: the exact mechanism FK (signed angles). Both solve the same constraint equations, so"
               " they agree to solver precision.",
               "Acceptance: phi within 0.01 deg (+ 0.005 print rounding), alpha/beta within 0.02 deg."),
    )


def table_5_10(model: ThesisModel, kin: ExactKinematics) -> Table:
    """Leg displacements for |beta| = 15 deg (§5.4.1, Fig. 5.10)."""
    L, _ = model.ik(0.0, R(15.0))
    home = model.design.geometry.home_height_m
    ex = kin.ik(home, 0.0, R(15.0)).lengths
    rows = []
    for i in range(3):
        rows.append((f"l{i + 1}", T.FIG_5_10_DELTA_L[i], float(L[i] - home), float(L[i] - home - T.FIG_5_10_DELTA_L[i]),
                     float(ex[i] - kin.home().lengths[i])))
    return Table(
        key="fig_5_10_beta15", title="§5.4.1 / Fig. 5.10: leg displacement from home for |beta| = 15 deg",
        columns=("leg", "published_m", "ours_m", "diff_m", "exact_ik_m"), rows=tuple(rows),
        source="Thesis §5.4.1 (text next to Fig. 5.10)",
        notes=("The thesis describes the motion as 0 to -15 deg in ADAMS's frame; with (4.9) the same leg motion"
               " is beta = +15 deg (l1 shortens).",),
    )


def table_statics(design: Design, kin: ExactKinematics) -> Table:
    """§4.6 reactions: 716.66 kg at the centre of the level platform."""
    d = T.STATICS_D
    w = T.STATICS_MASS_KG * T.THESIS_GRAVITY
    F_thesis = thesis_reactions(w, d["d1p"], d["d2p"], d["d2"], d["d3"])
    F_jac = payload_forces(design.geometry, kin.home().pose, T.STATICS_MASS_KG, gravity_m_s2=T.THESIS_GRAVITY).forces_N
    rows = [("w_N", T.STATICS_WEIGHT_N, w, w - T.STATICS_WEIGHT_N, "m g, g = 9.81 (the thesis's value)")]
    for i in range(3):
        rows.append((f"F{i + 1}_N (Jacobian)", T.STATICS_FORCE_N, float(F_jac[i]), float(F_jac[i] - T.STATICS_FORCE_N),
                     "exact wrench balance at home"))
    for i in range(3):
        rows.append((f"F{i + 1}_N (4.37-4.38)", T.STATICS_FORCE_N, float(F_thesis[i]),
                     float(F_thesis[i] - T.STATICS_FORCE_N), "thesis formulas, thesis distances"))
    return Table(
        key="statics_4_6", title="§4.6: actuator reactions, 716.66 kg at the platform centre",
        columns=("quantity", "published", "ours", "diff", "method"), rows=tuple(rows), digits=2,
        source="Thesis §4.6, eq. (4.30)-(4.38)",
    )


def table_tyre() -> Table:
    """§4.7 contact patch of one tyre of the 4300 kg Panther."""
    load_typo = T.TYRE_LOAD_LB_PRINTED * LBF_N
    p = T.TYRE_PRESSURE_PSI * PSI_PA
    faithful = contact_patch(load_typo, p, minor_factor=THESIS_MINOR_FACTOR)
    load_true = T.HELI_MASS_KG * 9.80665 / 4.0
    exact = contact_patch(load_true, p)
    raw = [
        ("tyre load [lb]", T.TYRE_LOAD_LB_PRINTED, T.TYRE_LOAD_LB_PRINTED, load_true / LBF_N,
         "9479.88/4 = 2369.97: the printed 2366.97 is a typo"),
        ("area [in^2]", T.PATCH_AREA_IN2, faithful.area_in2, exact.area_in2, "(4.40) A = W/p"),
        ("minor axis [in]", T.PATCH_MINOR_IN, faithful.minor_axis_in, exact.minor_axis_in,
         "(4.41) 0.894 sqrt(A); exact 1.6-ellipse factor is 1/sqrt(0.4 pi) = 0.8921"),
        ("major axis [in]", T.PATCH_MAJOR_IN, faithful.major_axis_in, exact.major_axis_in, "(4.42) 1.6 x minor"),
    ]
    rows = [(q, p, f, f - p, c, c - p, n) for q, p, f, c, n in raw]
    return Table(
        key="tyre_4_7", title="§4.7: tyre contact patch, AS565 Panther, 4300 kg, 68 psi",
        columns=("quantity", "published", "ours_faithful", "diff_faithful", "ours_corrected", "diff_corrected",
                 "note"), rows=tuple(rows),
        source="Thesis Table 4.1, eq. (4.39)-(4.42), US Army CE report S-77-1 as cited",
        notes=("ours_faithful uses the printed 2366.97 lb and the 0.894 factor; ours_corrected uses"
               " 4300 kg x 9.80665 / 4 and the exact ellipse factor.",),
    )


def table_mobility(design: Design, kin: ExactKinematics) -> Table:
    M = kutzbach_grubler(THREE_RPS_LINKS, three_rps_joints())
    rng = np.random.default_rng(7)
    poses = []
    for _ in range(20):
        a, b = rng.uniform(-0.25, 0.25, 2)
        poses.append(kin.ik(design.geometry.home_height_m, a, b, check_limits=False).pose)
    free = {numerical_mobility(design.geometry, p)[0] for p in poses}
    locked = {numerical_mobility(design.geometry, p)[1] for p in poses}
    raw = [
        ("n (links, incl. base)", T.KUTZBACH["n"], THREE_RPS_LINKS, ""),
        ("j (joints)", T.KUTZBACH["j"], len(three_rps_joints()), ""),
        ("sum f_i", T.KUTZBACH["sum_f"], sum(j.dof for j in three_rps_joints()), ""),
        ("M (4.1)", T.KUTZBACH["M"], M, "Kutzbach-Grubler"),
    ]
    rows = [(q, p, o, o - p, n) for q, p, o, n in raw]
    for label, pub, vals, note in (
        ("M numerical, actuators free", T.KUTZBACH["M"], free, "6 - rank(constraint wrenches) at 20 seeded poses"),
        ("M numerical, actuators locked", 0, locked, "6 - rank(W): a rigid structure (not printed in the thesis)"),
    ):
        rows.append((label, pub, ",".join(map(str, sorted(vals))), max(abs(v - pub) for v in vals), note))
    return Table(key="mobility_4_2", title="§4.2: degrees of freedom",
                 columns=("quantity", "published", "ours", "diff", "note"), rows=tuple(rows),
                 source="Thesis (4.1)-(4.2)")


@dataclass(frozen=True)
class Discrepancy:
    """Published IK vs the mechanism: FK of the published lengths on a grid."""

    alpha_rad: np.ndarray
    beta_rad: np.ndarray
    d_alpha: np.ndarray  # FK alpha - requested [rad]
    d_beta: np.ndarray
    d_gamma: np.ndarray  # FK gamma (published model assumes 0)
    d_pos: np.ndarray  # (na, nb, 3) FK centre - published centre (4.7) [m]
    d_pos_vs_exact: np.ndarray  # (na, nb, 3) FK centre - exact-IK centre at the same (z_FK, alpha, beta) [m]
    status: np.ndarray  # FK status


def discrepancy_grid(model: ThesisModel, kin: ExactKinematics, n: int = 31, max_deg: float = 15.0) -> Discrepancy:
    a = np.radians(np.linspace(-max_deg, max_deg, n))
    A, B = np.meshgrid(a, a, indexing="ij")
    L, pose_pub = model.ik(A, B)
    fk = kin.fk_batch(L.reshape(-1, 3), check_stroke=False)
    fp = fk.pose.reshape(n, n, 6)
    ex = kin.ik_batch(np.column_stack([fp[..., 2].ravel(), A.ravel(), B.ravel()]))
    return Discrepancy(
        alpha_rad=a, beta_rad=a,
        d_alpha=fp[..., 3] - A, d_beta=fp[..., 4] - B, d_gamma=fp[..., 5],
        d_pos=fp[..., :3] - pose_pub[..., :3],
        d_pos_vs_exact=fp[..., :3] - ex.pose[:, :3].reshape(n, n, 3),
        status=fk.status.reshape(n, n),
    )


def table_discrepancy(dis: Discrepancy) -> Table:
    def mr(x: np.ndarray, scale: float) -> tuple[float, float]:
        x = np.asarray(x)[dis.status == Status.OK] * scale
        return float(np.max(np.abs(x))), float(np.sqrt(np.mean(x**2)))

    rows = []
    for name, arr, sc, unit in (
        ("alpha (FK - requested)", dis.d_alpha, 180 / math.pi, "deg"),
        ("beta (FK - requested)", dis.d_beta, 180 / math.pi, "deg"),
        ("gamma (FK; published assumes 0)", dis.d_gamma, 180 / math.pi, "deg"),
        ("x centre (FK - eq. 4.7)", dis.d_pos[..., 0], 1000, "mm"),
        ("y centre (FK - eq. 4.7)", dis.d_pos[..., 1], 1000, "mm"),
        ("z centre (FK - eq. 4.7)", dis.d_pos[..., 2], 1000, "mm"),
        ("|centre| (FK - eq. 4.7)", np.linalg.norm(dis.d_pos, axis=-1), 1000, "mm"),
    ):
        m, r = mr(arr, sc)
        rows.append((name, unit, m, r))
    n_bad = int(np.sum(dis.status != Status.OK))
    return Table(
        key="discrepancy_published_ik", title="Published IK vs the mechanism over a +-15 deg grid of alpha, beta",
        columns=("quantity", "unit", "max_abs", "rms"), rows=tuple(rows), digits=4,
        source="Published IK (4.7)-(4.11) -> lengths -> exact FK",
        notes=(f"{dis.alpha_rad.size}x{dis.beta_rad.size} grid at p = home height; {n_bad} grid points had no FK.",
               "The published model puts the centre at P = p R e_z, which breaks the revolute constraints:"
               " the true centre stays near the base axis while (4.7) swings it by up to p sin(15 deg)."),
    )


@dataclass(frozen=True)
class KinematicsReproduction:
    tables: list[Table]
    discrepancy: Discrepancy
    workspaces: dict[tuple[str, float], Workspace]
    singularity_maps: dict[str, SingularityMap]
    singularity_heights: dict[str, list[SingularityMap]]
    nearest: dict[str, list[SingularityRay]]
    summary: dict = field(default_factory=dict)


def _singularity_table(designs: dict[str, ExactKinematics], stroke_m: float,
                       nearest: dict[str, list[SingularityRay]]) -> tuple[Table, dict]:
    rows = []
    summ = {}
    for name, kin in designs.items():
        ws = workspace(kin, stroke_m, n_z=21, n_angle=41)
        Z, A, B = np.meshgrid(ws.z_m, ws.alpha_rad, ws.beta_rad, indexing="ij")
        q = np.column_stack([Z.ravel(), A.ravel(), B.ravel()])[ws.mask.ravel()]
        res = kin.ik_batch(q)
        m = singularity_measures(kin, res.pose)
        near = min(nearest[name], key=lambda r: r.tilt_rad)
        entry = {
            "poses": int(q.shape[0]),
            "wrench_sigma_min": float(np.min(m["wrench_sigma_min"])),
            "wrench_cond_max": float(np.max(m["wrench_cond"])),
            "constraint_sigma_min": float(np.min(m["constraint_sigma_min"])),
            "det_J_inv_rel_min": float(np.min(np.abs(m["det_J_inv_rel"]))),
            "det_A_norm_min": float(np.min(np.abs(m["det_A_norm"]))),
            "det_B_norm_min": float(np.min(np.abs(m["det_B_norm"]))),
            "nearest_singular_tilt_deg": D(near.tilt_rad),
            "nearest_singular_z_m": near.z_m,
            "nearest_kind": near.kind,
            "singular_in_workspace": bool(np.min(m["wrench_sigma_min"]) < 1e-3),
        }
        summ[name] = entry
        rows.append((name, entry["poses"], entry["wrench_sigma_min"], entry["wrench_cond_max"],
                     entry["constraint_sigma_min"], entry["det_J_inv_rel_min"], entry["det_A_norm_min"],
                     entry["det_B_norm_min"], entry["nearest_singular_tilt_deg"], entry["nearest_kind"],
                     entry["singular_in_workspace"]))
    t = Table(
        key="singularity_verdict", title=f"Singularities inside the workspace (stroke {stroke_m} m, +-15 deg)",
        columns=("design", "poses", "sigma_min(W)", "cond(W) max", "sigma_min(constraints)", "min |det J_inv|/home",
                 "min |det A|/H^6", "min |det B|/H^3", "nearest singular tilt [deg]", "kind", "singular inside"),
        rows=tuple(rows), digits=3,
        source="Thesis §4.4 (A, B of 4.27-4.29) and §2.1.1 claim; exact wrench system",
        notes=("W: 3 actuation + 3 constraint unit wrenches, moments / h. A zero singular value is a parallel or"
               " constraint singularity.",
               "det B of the leg-angle formulation vanishes at the level pose for H = h (an artefact of using phi as"
               " output coordinates, see docs/kinematics.md), so its minimum is 0 for both designs.",
               "Nearest singular tilt: walking rays from level in (alpha, beta), stroke ignored, at 3 heights."),
    )
    return t, summ


def table_helicopter(design: Design, kin: ExactKinematics) -> Table:
    """Per-tyre and per-actuator loads of an off-centre, scaled Panther mock-up on a tilted deck."""
    rows = []
    heli = Helicopter.panther().scaled(0.2, 300.0)
    cases = [
        ("centred, level", 0.0, 0.0, (0.0, 0.0), 0.0),
        ("off-centre (0.08, 0.04) m, heading 20 deg, level", 0.0, 0.0, (0.08, 0.04), R(20)),
        ("off-centre (0.08, 0.04) m, heading 20 deg, roll 5 / pitch -3 deg", R(5), R(-3), (0.08, 0.04), R(20)),
    ]
    for label, a, b, pos, psi in cases:
        pose = kin.ik(design.geometry.home_height_m, a, b).pose
        gl = gear_loads(design.geometry, pose, heli, pos, psi)
        rows.append((label, *[float(v) for v in gl.normal_N], *[float(v) for v in gl.statics.forces_N],
                     float(min(p.area_m2 for p in gl.patches) * 1e4), float(max(p.area_m2 for p in gl.patches) * 1e4)))
    return Table(
        key="helicopter_loads", title="Parked helicopter: tyre and actuator loads (Panther gear x0.2, 300 kg mock-up)",
        columns=("case", "tyre FL [N]", "tyre FR [N]", "tyre RL [N]", "tyre RR [N]", "F1 [N]", "F2 [N]", "F3 [N]",
                 "patch min [cm^2]", "patch max [cm^2]"),
        rows=tuple(rows), digits=1,
        source="Thesis §4.7 (tyres, 68 psi), §4.11.1 (gear 3.64 m x 1.90 m); helideck.dynamics.tyres",
        notes=("Gear scaled by 0.2 to fit the 1 m prototype deck (0.728 m wheelbase, 0.38 m track); CG 0.24 m above"
               " the contact plane. Equal-stiffness tyres on a rigid deck.",),
    )


def radial_counterpart(design: Design) -> Design:
    """The same dimensions with the conventional radial leg planes."""
    from dataclasses import replace

    from helideck.params.records import Orientation

    g = replace(design.geometry, orientation=Orientation.RADIAL, axis_azimuth_rad=None)
    return replace(design, name=f"{design.name}-radial" if design.name != "prototype" else "conventional", geometry=g)


def reproduce_kinematics(prototype: Design, conventional: Design | None = None) -> KinematicsReproduction:
    """Every kinematics/statics table of the thesis, plus our discrepancy and singularity studies.

    ``prototype`` must have the thesis's layout (helideck orientation, theta = 60 deg) because the
    published model is compared; ``conventional`` defaults to its radial counterpart.
    """
    if conventional is None:
        conventional = radial_counterpart(prototype)
    model = ThesisModel(prototype)
    kin = ExactKinematics(prototype)
    kin_c = ExactKinematics(conventional)
    tables = [table_5_1(model), table_5_2(model, kin), table_5_10(model, kin), table_statics(prototype, kin),
              table_tyre(), table_mobility(prototype, kin), table_helicopter(prototype, kin)]
    dis = discrepancy_grid(model, kin)
    tables.append(table_discrepancy(dis))

    wss: dict[tuple[str, float], Workspace] = {}
    ws_rows = []
    pair = ((prototype.name, kin), (conventional.name, kin_c))
    for name, k in pair:
        for s in (0.27, 0.30):
            w = workspace(k, s, angle_limits=False, n_z=9, n_angle=121)
            wss[(name, s)] = w
            wl = workspace(k, s, angle_limits=True, n_z=9, n_angle=61)
            zlo, zhi = heave_range(k, s)
            for r, rl in zip(w.ranges(), wl.ranges()):
                ws_rows.append((name, s, r.z_m, D(r.roll_min), D(r.roll_max), D(r.pitch_min), D(r.pitch_max),
                                D(r.square_half_width), D(rl.square_half_width), D(D(rl.area_sr))))
    tables.append(Table(
        key="workspace_5_3", title="§5.3 / Fig. 5.6: alpha-beta range at each height",
        columns=("design", "stroke_m", "z_m", "roll_min_deg", "roll_max_deg", "pitch_min_deg", "pitch_max_deg",
                 "square_deg (no angle limit)", "square_deg (+-15 limit)", "area_deg2 (+-15 limit)"),
        rows=tuple(ws_rows), digits=2,
        source="Thesis §5.3, Fig. 5.6 (0.27 m); LA23 full stroke 0.30 m",
        notes=("roll range at pitch 0 and pitch range at roll 0, stroke-limited (no angle limit), 0.5 deg grid.",
               "square: largest s such that every |alpha|, |beta| <= s is reachable at that height.",
               "The full +-15 deg square is not reachable on 0.27 m of stroke: see 'square' at home height."),
    ))

    hv = []
    for name, k in pair:
        for s in (0.27, 0.30):
            lo, hi = heave_range(k, s)
            hv.append((name, s, lo, hi, hi - lo))
    tables.append(Table(key="heave_range", title="Heave range of the level platform",
                        columns=("design", "stroke_m", "z_min_m", "z_max_m", "range_m"), rows=tuple(hv)))

    nearest = {
        n: [nearest_singularity(k, z) for z in (lambda lo_hi: (lo_hi[0], k.design.geometry.home_height_m, lo_hi[1]))(
            heave_range(k, 0.27))]
        for n, k in pair
    }
    sing_t, sing_sum = _singularity_table(dict(pair), 0.27, nearest)
    tables.append(sing_t)
    grid = np.radians(np.linspace(-50, 50, 101))
    maps = {n: singularity_map(k, k.design.geometry.home_height_m, grid, grid, 0.27)
            for n, k in pair}
    heights = {}
    for n, k in pair:
        zlo, zhi = heave_range(k, 0.27)
        zs = (zlo + 0.1 * (zhi - zlo), zhi - 0.1 * (zhi - zlo))
        heights[n] = [singularity_map(k, zz, grid, grid, 0.27) for zz in (zs[0], k.design.geometry.home_height_m, zs[1])]

    t51, t52 = tables[0], tables[1]
    dis_t = next(t for t in tables if t.key == "discrepancy_published_ik")
    summary = {
        "table_5_1_max_abs_diff_m": max(abs(v) for v in t51.column("diff_m")),
        "table_5_2_max_abs_diff_phi_deg": max(abs(r[4]) for r in t52.rows if r[1].startswith("phi")),
        "table_5_2_max_abs_diff_angle_deg": max(abs(r[4]) for r in t52.rows if r[1] in ("alpha", "beta")),
        "statics_F_N": [r[2] for r in tables[3].rows[1:4]],
        "tyre_area_in2_faithful": tables[4].rows[1][2],
        "designs": [prototype.name, conventional.name],
        "published_ik_max_angle_error_deg": dis_t.rows[0][2] if dis_t.rows[0][2] > dis_t.rows[1][2] else dis_t.rows[1][2],
        "published_ik_max_centre_error_mm": dis_t.rows[6][2],
        "singularity": sing_sum,
    }
    return KinematicsReproduction(tables=tables, discrepancy=dis, workspaces=wss, singularity_maps=maps,
                                  singularity_heights=heights, nearest=nearest, summary=summary)
