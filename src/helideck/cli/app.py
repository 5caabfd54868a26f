"""The ``helideck`` command line: a thin layer over the library.

Degrees at this edge, radians inside. Every command takes ``--preset NAME``
or ``--config FILE`` and ``--json``. User errors print one line on stderr and
exit with status 2; they never show a traceback.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import Annotated, Any, Optional

import typer

from helideck.errors import HelideckError

app = typer.Typer(
    name="helideck",
    help="Design, digital twin and control runtime for a 3-RPS motion-compensated helideck.",
    add_completion=False,
    no_args_is_help=True,
    pretty_exceptions_enable=False,
)

PresetOpt = Annotated[Optional[str], typer.Option("--preset", help="Shipped design preset (prototype, conventional).")]
ConfigOpt = Annotated[Optional[Path], typer.Option("--config", help="Design TOML file.")]
JsonOpt = Annotated[bool, typer.Option("--json", help="Print machine-readable JSON only.")]


def _emit(obj: dict[str, Any]) -> None:
    from helideck.io.report import to_jsonable

    sys.stdout.write(json.dumps(to_jsonable(obj)) + "\n")


def _pose_dict(pose) -> dict[str, float]:
    return {
        "x_m": float(pose[0]), "y_m": float(pose[1]), "z_m": float(pose[2]),
        "roll_deg": math.degrees(pose[3]), "pitch_deg": math.degrees(pose[4]), "yaw_deg": math.degrees(pose[5]),
    }


def _finite(name: str, v: float | None) -> float | None:
    from helideck.errors import check_finite

    return None if v is None else check_finite(name, v)


def _check_angles(design, roll_deg: float, pitch_deg: float, names: tuple[str, str] = ("--roll", "--pitch")) -> None:
    """Angle limits in degrees, named as the CLI options."""
    from helideck.errors import AngleLimitError

    lim = design.limits
    for name, v, m in ((names[0], roll_deg, lim.roll_max_rad), (names[1], pitch_deg, lim.pitch_max_rad)):
        if abs(v) > math.degrees(m) * (1 + 1e-12):
            raise AngleLimitError(name, v, f"within +-{math.degrees(m):.4g} deg")


def _print_kv(title: str, rows: list[tuple[str, str]]) -> None:
    from rich.console import Console
    from rich.table import Table

    t = Table(title=title, show_header=False)
    t.add_column("quantity")
    t.add_column("value", justify="right")
    from rich.markup import escape

    for k, v in rows:
        t.add_row(escape(k), escape(v))
    Console().print(t)


@app.command()
def ik(
    roll: Annotated[float, typer.Option("--roll", help="Roll alpha [deg].")],
    pitch: Annotated[float, typer.Option("--pitch", help="Pitch beta [deg].")],
    z: Annotated[Optional[float], typer.Option("--z", help="Platform-centre height [m] (thesis model: p).")] = None,
    model: Annotated[str, typer.Option("--model", help="exact | thesis")] = "exact",
    preset: PresetOpt = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Inverse kinematics: leg lengths and the whole platform pose."""
    from helideck.errors import ParameterError
    from helideck.io.config import resolve_design
    from helideck.kinematics import ExactKinematics
    from helideck.kinematics.thesis import ThesisModel

    roll = _finite("--roll", roll)
    pitch = _finite("--pitch", pitch)
    z = _finite("--z", z)
    if model not in ("exact", "thesis"):
        raise ParameterError("--model", model, "'exact' or 'thesis'")
    if z is not None and z <= 0:
        raise ParameterError("--z", z, "> 0 m (platform above the base plane)")
    design = resolve_design(preset, config)
    _check_angles(design, roll, pitch)
    a, b = math.radians(roll), math.radians(pitch)
    kin = ExactKinematics(design)
    if model == "exact":
        r = kin.ik(design.geometry.home_height_m if z is None else z, a, b)
        lengths, pose, phi = r.lengths, r.pose, r.leg_angles
    else:
        tm = ThesisModel(design)
        lengths, pose = tm.ik(a, b, p=z)
        kin._check_stroke(lengths)
        phi = None
    out = {"model": model, "lengths_m": [float(v) for v in lengths], "pose": _pose_dict(pose)}
    if as_json:
        _emit(out)
        return
    rows = [(f"l{i + 1} [m]", f"{v:.6f}") for i, v in enumerate(lengths)]
    rows += [(k, f"{v:.6f}") for k, v in out["pose"].items()]
    if phi is not None:
        rows += [(f"phi{i + 1} [deg]", f"{math.degrees(v):.4f}") for i, v in enumerate(phi)]
    _print_kv(f"IK ({model}) - {design.name}", rows)


@app.command()
def fk(
    lengths: Annotated[tuple[float, float, float], typer.Option("--lengths", help="l1 l2 l3 [m].")],
    model: Annotated[str, typer.Option("--model", help="exact | thesis")] = "exact",
    preset: PresetOpt = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Forward kinematics: pose and leg angles from the three leg lengths."""
    import numpy as np

    from helideck.errors import ParameterError
    from helideck.io.config import resolve_design
    from helideck.kinematics import ExactKinematics
    from helideck.kinematics.thesis import ThesisModel

    L = np.array([_finite(f"--lengths[{i + 1}]", v) for i, v in enumerate(lengths)])
    if model not in ("exact", "thesis"):
        raise ParameterError("--model", model, "'exact' or 'thesis'")
    design = resolve_design(preset, config)
    kin = ExactKinematics(design)
    if model == "exact":
        r = kin.fk(L)
        out = {"pose": _pose_dict(r.pose), "leg_angles_deg": [math.degrees(v) for v in r.leg_angles],
               "iterations": r.iterations, "residual": r.residual}
    elif model == "thesis":
        kin._check_stroke(L)
        tm = ThesisModel(design)
        r = tm.fk(L, angles="signed")
        _check_angles(design, math.degrees(r.alpha), math.degrees(r.beta), names=("roll", "pitch"))
        centre = r.points.mean(axis=0)
        pose = [centre[0], centre[1], centre[2], r.alpha, r.beta, 0.0]
        out = {"pose": _pose_dict(pose), "leg_angles_deg": [math.degrees(v) for v in r.leg_angles],
               "iterations": r.iterations, "residual": r.residual}
    if as_json:
        _emit(out)
        return
    rows = [(k, f"{v:.6f}") for k, v in out["pose"].items()]
    rows += [(f"phi{i + 1} [deg]", f"{v:.4f}") for i, v in enumerate(out["leg_angles_deg"])]
    rows += [("iterations", str(out["iterations"])), ("residual [m^2]", f"{out['residual']:.3e}")]
    _print_kv(f"FK ({model}) - {design.name}", rows)


@app.command()
def statics(
    mass: Annotated[float, typer.Option("--mass", help="Payload mass [kg].")],
    roll: Annotated[float, typer.Option("--roll", help="Roll [deg].")] = 0.0,
    pitch: Annotated[float, typer.Option("--pitch", help="Pitch [deg].")] = 0.0,
    z: Annotated[Optional[float], typer.Option("--z", help="Platform-centre height [m].")] = None,
    at: Annotated[Optional[tuple[float, float]], typer.Option("--at", help="Load point X Y on the platform [m].")] = None,
    height: Annotated[float, typer.Option("--height", help="Load point height above the joint plane [m].")] = 0.0,
    helicopter: Annotated[bool, typer.Option("--helicopter", help="Spread the mass over a scaled Panther gear.")] = False,
    gear_scale: Annotated[float, typer.Option("--gear-scale", help="Gear length scale vs the AS565 Panther.")] = 0.2,
    heading: Annotated[float, typer.Option("--heading", help="Helicopter heading on the deck [deg].")] = 0.0,
    gravity: Annotated[float, typer.Option("--gravity", help="g [m/s^2].")] = 9.80665,
    preset: PresetOpt = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Static actuator forces for a payload (or a parked helicopter) at a pose."""
    from helideck.dynamics import Helicopter, gear_loads, payload_forces
    from helideck.errors import check_positive
    from helideck.io.config import resolve_design
    from helideck.kinematics import ExactKinematics

    from helideck.errors import ParameterError

    mass = check_positive("--mass", mass)
    roll, pitch, z = _finite("--roll", roll), _finite("--pitch", pitch), _finite("--z", z)
    xy = (0.0, 0.0) if at is None else tuple(_finite(f"--at[{i + 1}]", v) for i, v in enumerate(at))
    _finite("--height", height)
    gravity = check_positive("--gravity", gravity)
    gear_scale = check_positive("--gear-scale", gear_scale)
    if z is not None and z <= 0:
        raise ParameterError("--z", z, "> 0 m (platform above the base plane)")
    design = resolve_design(preset, config)
    r_deck = design.geometry.deck_radius_m
    if math.hypot(*xy) > r_deck:
        raise ParameterError("--at", f"({xy[0]:g}, {xy[1]:g})", f"on the deck, within {r_deck:.6g} m of its centre")
    _check_angles(design, roll, pitch)
    kin = ExactKinematics(design)
    r = kin.ik(design.geometry.home_height_m if z is None else z, math.radians(roll), math.radians(pitch))
    out: dict[str, Any]
    if helicopter:
        heli = Helicopter.panther().scaled(gear_scale, mass)
        gl = gear_loads(design.geometry, r.pose, heli, xy, math.radians(_finite("--heading", heading)),
                        deck_height_m=height, gravity_m_s2=gravity)
        st = gl.statics
        out = {"forces_N": st.forces_N, "tyre_loads_N": gl.normal_N, "tyre_points_m": gl.points_m_P,
               "lift_off": gl.lift_off, "contact_area_m2": [p.area_m2 for p in gl.patches]}
    else:
        st = payload_forces(design.geometry, r.pose, mass, (xy[0], xy[1], height), gravity)
        out = {"forces_N": st.forces_N}
    if as_json:
        _emit(out)
        return
    rows = [(f"F{i + 1} [N]", f"{v:.2f}") for i, v in enumerate(st.forces_N)]
    rows += [(f"lambda{i + 1} [N]", f"{v:.2f}") for i, v in enumerate(st.constraint_N)]
    if helicopter:
        rows += [(f"tyre {n} [N]", f"{v:.2f}") for n, v in zip(("FL", "FR", "RL", "RR"), out["tyre_loads_N"])]
    _print_kv(f"Statics - {design.name}, {mass:g} kg", rows)


@app.command()
def workspace(
    stroke: Annotated[Optional[float], typer.Option("--stroke", help="Stroke [m] (default: the usable stroke).")] = None,
    no_angle_limits: Annotated[bool, typer.Option("--no-angle-limits", help="Show the stroke-limited set.")] = False,
    n_z: Annotated[int, typer.Option("--n-z", help="Heights in the grid.")] = 9,
    plot: Annotated[Optional[Path], typer.Option("--plot", help="Write a PNG of the alpha-beta ranges.")] = None,
    preset: PresetOpt = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Reachable (z, alpha, beta) set and the alpha-beta range at each height (Fig. 5.6)."""
    from helideck.io.config import resolve_design
    from helideck.kinematics import ExactKinematics
    from helideck.kinematics.mobility import THREE_RPS_LINKS, kutzbach_grubler, three_rps_joints
    from helideck.kinematics.workspace import heave_range
    from helideck.kinematics.workspace import workspace as ws_fn

    design = resolve_design(preset, config)
    kin = ExactKinematics(design)
    s = design.limits.usable_stroke_m if stroke is None else _finite("--stroke", stroke)
    if not (0 < s <= design.limits.stroke_m):
        from helideck.errors import ParameterError

        raise ParameterError("--stroke", s, f"within (0, {design.limits.stroke_m:.6g}] m (the physical stroke)")
    if n_z < 1:
        from helideck.errors import ParameterError

        raise ParameterError("--n-z", n_z, ">= 1")
    w = ws_fn(kin, s, angle_limits=not no_angle_limits, n_z=n_z)
    zlo, zhi = heave_range(kin, s)
    rows = [{"z_m": r.z_m, "roll_min_deg": math.degrees(r.roll_min), "roll_max_deg": math.degrees(r.roll_max),
             "pitch_min_deg": math.degrees(r.pitch_min), "pitch_max_deg": math.degrees(r.pitch_max),
             "square_half_width_deg": math.degrees(r.square_half_width), "area_deg2": math.degrees(math.degrees(r.area_sr))}
            for r in w.ranges()]
    out = {"design": design.name, "stroke_m": s, "angle_limits": not no_angle_limits,
           "heave_range_m": [zlo, zhi], "volume_m_rad2": w.volume,
           "dof_kutzbach_grubler": kutzbach_grubler(THREE_RPS_LINKS, three_rps_joints()), "ranges": rows}
    if plot is not None:
        from helideck.io.atomic import write_bytes
        from helideck.io.plots import workspace_png

        write_bytes(plot, workspace_png({(design.name, s): w}, design.name))
    if as_json:
        _emit(out)
        return
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"Workspace - {design.name}, stroke {s:g} m, heave [{zlo:.4f}, {zhi:.4f}] m, DOF = {out['dof_kutzbach_grubler']}")
    for c in ("z \\[m]", "roll min", "roll max", "pitch min", "pitch max", "square +-", "area \\[deg^2]"):
        t.add_column(c, justify="right")
    for r in rows:
        t.add_row(*(f"{v:.4f}" if k == "z_m" else f"{v:.2f}" for k, v in r.items()))
    Console().print(t)


@app.command()
def singularity(
    z: Annotated[Optional[float], typer.Option("--z", help="Height of the map [m] (default home).")] = None,
    span: Annotated[float, typer.Option("--span", help="Map half-width [deg].")] = 50.0,
    n: Annotated[int, typer.Option("--n", help="Grid points per axis.")] = 81,
    plot: Annotated[Optional[Path], typer.Option("--plot", help="Write a PNG map.")] = None,
    preset: PresetOpt = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Singularity measures over the workspace and the nearest singular tilt."""
    import numpy as np

    from helideck.errors import ParameterError
    from helideck.io.config import resolve_design
    from helideck.kinematics import ExactKinematics
    from helideck.kinematics.singularity import nearest_singularity, singularity_map

    from helideck.kinematics.workspace import heave_range

    if not (0 < _finite("--span", span) < 89):
        raise ParameterError("--span", span, "within (0, 89) deg")
    if n < 3:
        raise ParameterError("--n", n, ">= 3")
    design = resolve_design(preset, config)
    kin = ExactKinematics(design)
    zlo, zhi = heave_range(kin, design.limits.usable_stroke_m)
    zz = design.geometry.home_height_m if z is None else _finite("--z", z)
    if not (zlo <= zz <= zhi):
        raise ParameterError("--z", zz, f"within the level heave range [{zlo:.6g}, {zhi:.6g}] m")
    grid = np.radians(np.linspace(-span, span, n))
    m = singularity_map(kin, zz, grid, grid, design.limits.usable_stroke_m)
    near = nearest_singularity(kin, zz)
    inside = m.reachable & (np.abs(grid)[:, None] <= design.limits.roll_max_rad) & (
        np.abs(grid)[None, :] <= design.limits.pitch_max_rad)
    if not inside.any():
        raise ParameterError("--z", zz, "a height with reachable poses on the map grid (try a larger --n)")
    sel = {k: v[inside] for k, v in m.measures.items()}
    out = {
        "design": design.name, "z_m": zz,
        "workspace": {
            "wrench_sigma_min": float(np.min(sel["wrench_sigma_min"])),
            "wrench_cond_max": float(np.max(sel["wrench_cond"])),
            "constraint_sigma_min": float(np.min(sel["constraint_sigma_min"])),
            "det_J_inv_rel_min": float(np.min(np.abs(sel["det_J_inv_rel"]))),
            "det_A_norm_min": float(np.min(np.abs(sel["det_A_norm"]))),
        },
        "nearest_singularity": {"tilt_deg": math.degrees(near.tilt_rad),
                                "direction_deg": math.degrees(near.direction_rad), "kind": near.kind},
    }
    if plot is not None:
        from helideck.io.atomic import write_bytes
        from helideck.io.plots import singularity_png

        write_bytes(plot, singularity_png({design.name: m}))
    if as_json:
        _emit(out)
        return
    rows = [(k, f"{v:.4g}") for k, v in out["workspace"].items()]
    rows += [("nearest singular tilt [deg]", f"{out['nearest_singularity']['tilt_deg']:.2f}"),
             ("direction atan2(beta, alpha) [deg]", f"{out['nearest_singularity']['direction_deg']:.1f}"),
             ("kind", near.kind)]
    _print_kv(f"Singularity - {design.name}, z = {zz:.4f} m (inside the workspace)", rows)


@app.command()
def track(
    roll: Annotated[float, typer.Option("--roll", help="Target roll [deg].")] = 0.0,
    pitch: Annotated[float, typer.Option("--pitch", help="Target pitch [deg].")] = 0.0,
    z: Annotated[Optional[float], typer.Option("--z", help="Target platform-centre height [m].")] = None,
    controller: Annotated[str, typer.Option("--controller", help="pid | gpi | gpi-cubic | adrc | adaptive-pid")] = "pid",
    plant: Annotated[str, typer.Option("--plant", help="reduced | rigid | decoupled | mujoco")] = "rigid",
    actuator: Annotated[str, typer.Option("--actuator", help="ideal | linak-la23")] = "ideal",
    platform_mass: Annotated[float, typer.Option("--platform-mass", help="Moving mass [kg] (Table 5.4: 8.9).")] = 8.9,
    controller_mass: Annotated[Optional[float], typer.Option("--controller-mass", help="Mass the controller assumes [kg].")] = None,
    damping: Annotated[float, typer.Option("--damping", help="Viscous damping per leg [N s/m].")] = 0.0,
    gain: Annotated[Optional[list[str]], typer.Option("--gain", help="Controller parameter NAME=VALUE (repeatable).")] = None,
    identify: Annotated[bool, typer.Option("--identify", help="Identify the mass per leg online.")] = False,
    initial_masses: Annotated[Optional[tuple[float, float, float]], typer.Option("--initial-masses", help="Identifier guesses [kg].")] = None,
    no_gravity: Annotated[bool, typer.Option("--no-gravity", help="Gravity off (as in the SOMIM runs).")] = False,
    duration: Annotated[float, typer.Option("--duration", help="Simulated time [s].")] = 8.0,
    move_time: Annotated[float, typer.Option("--move-time", help="Duration of the rest-to-rest move [s].")] = 5.0,
    dt: Annotated[float, typer.Option("--dt", help="Control and integration step [s].")] = 1e-3,
    integrator: Annotated[str, typer.Option("--integrator", help="rk4 | semi-implicit-euler (fast, first order).")] = "rk4",
    noise: Annotated[float, typer.Option("--noise", help="Leg-length measurement noise, RMS [m].")] = 0.0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the measurement noise.")] = 1,
    plot: Annotated[Optional[Path], typer.Option("--plot", help="Write a PNG of the run.")] = None,
    out: Annotated[Optional[Path], typer.Option("--out", help="Write the time series as NetCDF.")] = None,
    preset: PresetOpt = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Track a platform attitude with a controller on a plant (thesis §4.10, §5.4-5.5)."""
    from helideck.errors import ParameterError, check_positive
    from helideck.io.config import resolve_design
    from helideck.studies.track import CONTROLLERS, PLANTS, TrackSpec, run_track

    roll, pitch, z = _finite("--roll", roll), _finite("--pitch", pitch), _finite("--z", z)
    if controller not in CONTROLLERS:
        raise ParameterError("--controller", controller, "one of " + ", ".join(CONTROLLERS))
    if plant not in PLANTS:
        raise ParameterError("--plant", plant, "one of " + ", ".join(PLANTS))
    check_positive("--platform-mass", platform_mass)
    if controller_mass is not None:
        check_positive("--controller-mass", controller_mass)
    check_positive("--damping", damping, strict=False)
    check_positive("--duration", duration)
    check_positive("--move-time", move_time)
    check_positive("--dt", dt)
    if dt > 0.02:
        raise ParameterError("--dt", dt, "<= 0.02 s")
    if integrator not in ("rk4", "semi-implicit-euler"):
        raise ParameterError("--integrator", integrator, "'rk4' or 'semi-implicit-euler'")
    check_positive("--noise", noise, strict=False)
    gains = {}
    for item in gain or []:
        name, sep, val = item.partition("=")
        if not sep:
            raise ParameterError("--gain", item, "NAME=VALUE")
        try:
            gains[name.strip()] = float(val)
        except ValueError:
            raise ParameterError(f"--gain {name.strip()}", val, "a number") from None
    if initial_masses is not None:
        for i, m in enumerate(initial_masses):
            check_positive(f"--initial-masses[{i + 1}]", m)
    if z is not None and z <= 0:
        raise ParameterError("--z", z, "> 0 m")
    design = resolve_design(preset, config)
    _check_angles(design, roll, pitch)
    if actuator != "ideal":
        from helideck.dynamics.actuators import load_actuator_preset

        load_actuator_preset(actuator)  # validates the name before the run
    spec = TrackSpec(
        roll_rad=math.radians(roll), pitch_rad=math.radians(pitch), z_m=z, controller=controller, plant=plant,
        actuator=actuator, platform_mass_kg=platform_mass, controller_mass_kg=controller_mass,
        damping_N_s_m=damping, gains=gains, identify=identify,
        initial_masses_kg=tuple(initial_masses) if initial_masses else (8.0, 30.0, 20.0),
        gravity_m_s2=0.0 if no_gravity else design.gravity_m_s2, duration_s=duration, t_move_s=move_time,
        dt_s=dt, noise_m=noise, seed=seed, integrator=integrator,
    )
    res = run_track(design, spec)
    m = res.metrics
    outj = {k: m[k] for k in ("max_tracking_error_m", "final_attitude_error_deg", "peak_force_N")}
    if identify:
        outj.update({k: m[k] for k in ("true_mass_kg", "identified_mass_kg", "identification_settle_s")})
    if plot is not None:
        import io as _io

        from helideck.io.atomic import write_bytes

        fig = res.plot(title=f"{controller} on {plant}, roll {roll:g} / pitch {pitch:g} deg")
        buf = _io.BytesIO()
        fig.savefig(buf, format="png", dpi=120)
        write_bytes(plot, buf.getvalue())
    if out is not None:
        res.to_netcdf(out)
    if not res.completed:
        raise ParameterError("run", f"stopped at t = {res.t[-1]:.4g} s", "a run that stays assemblable",
                             detail="the plant left its workspace; check the target, gains and step")
    if as_json:
        _emit(outj)
        return
    rows = [(f"max tracking error l{i + 1} [m]", f"{v:.3e}") for i, v in enumerate(m["max_tracking_error_m"])]
    rows += [(f"final {k} error [deg]", f"{v:.4f}") for k, v in m["final_attitude_error_deg"].items()]
    rows += [(f"peak force F{i + 1} [N]", f"{v:.1f}") for i, v in enumerate(m["peak_force_N"])]
    if identify:
        rows += [(f"m{i + 1} true / identified [kg]", f"{a:.3f} / {b:.3f}")
                 for i, (a, b) in enumerate(zip(m["true_mass_kg"], m["identified_mass_kg"]))]
        rows += [(f"identification settle l{i + 1} [s]", f"{v:.3f}") for i, v in enumerate(m["identification_settle_s"])]
    _print_kv(f"track - {controller} on {plant} ({design.name})", rows)


@app.command()
def touchdown(
    mass: Annotated[float, typer.Option("--mass", help="Helicopter (mock-up) mass [kg].")] = 300.0,
    sink_rate: Annotated[float, typer.Option("--sink-rate", help="Sink rate at contact [m/s] (limit 2.5).")] = 1.0,
    gear_scale: Annotated[float, typer.Option("--gear-scale", help="Gear scale vs the AS565 Panther (1: full).")] = 0.2,
    duration: Annotated[float, typer.Option("--duration", help="Simulated time [s].")] = 3.0,
    drop_height: Annotated[float, typer.Option("--drop-height", help="Tyres above the deck at t = 0 [m].")] = 0.03,
    offset_x: Annotated[float, typer.Option("--offset-x", help="Touchdown point, deck x [m].")] = 0.0,
    offset_y: Annotated[float, typer.Option("--offset-y", help="Touchdown point, deck y [m].")] = 0.0,
    cg_x: Annotated[float, typer.Option("--cg-x", help="Helicopter CG ahead of the gear centre [m].")] = 0.0,
    cg_y: Annotated[float, typer.Option("--cg-y", help="Helicopter CG left of the gear centre [m].")] = 0.0,
    heading: Annotated[float, typer.Option("--heading", help="Helicopter heading on the deck [deg].")] = 0.0,
    platform_mass: Annotated[Optional[float], typer.Option("--platform-mass", help="Moving platform mass [kg] (default 8.9 kg, scaled as the design's size cubed).")] = None,
    deck_roll: Annotated[float, typer.Option("--deck-roll", help="Deck (base) roll amplitude [deg].")] = 0.0,
    deck_pitch: Annotated[float, typer.Option("--deck-pitch", help="Deck (base) pitch amplitude [deg].")] = 0.0,
    deck_heave: Annotated[float, typer.Option("--deck-heave", help="Deck (base) heave amplitude [m].")] = 0.0,
    deck_period: Annotated[float, typer.Option("--deck-period", help="Deck motion period [s].")] = 4.0,
    no_compensation: Annotated[bool, typer.Option("--no-compensation", help="Hold the legs; the platform follows the deck.")] = False,
    no_load_feedforward: Annotated[bool, typer.Option("--no-load-feedforward", help="No deck load cells: the identifier alone (thesis).")] = False,
    no_identify: Annotated[bool, typer.Option("--no-identify", help="Fixed-mass PID instead of the adaptive one.")] = False,
    rating: Annotated[str, typer.Option("--rating", help="Actuator preset whose rating the forces are checked against.")] = "linak-la23",
    video: Annotated[Optional[Path], typer.Option("--video", help="Write an MP4 or GIF of the run.")] = None,
    keyframes: Annotated[Optional[Path], typer.Option("--keyframes", help="Write keyframe PNGs to this directory.")] = None,
    fps: Annotated[float, typer.Option("--fps", help="Frame rate of the video [1/s].")] = 30.0,
    backend: Annotated[str, typer.Option("--render-backend", help="auto, egl, osmesa or software.")] = "auto",
    preset: PresetOpt = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """A helicopter lands on the deck of the MuJoCo virtual prototype, on a still or moving deck."""
    from helideck.errors import ParameterError, check_positive
    from helideck.io.config import resolve_design
    from helideck.studies.touchdown import TouchdownSpec, run_touchdown
    from helideck.studies.track import DeckMotion

    check_positive("--mass", mass)
    check_positive("--sink-rate", sink_rate, strict=False)
    if sink_rate > 2.5:
        raise ParameterError("--sink-rate", sink_rate, "<= 2.5 m/s (the gear's design limit)")
    check_positive("--gear-scale", gear_scale)
    check_positive("--duration", duration)
    check_positive("--fps", fps)
    if fps > 200:
        raise ParameterError("--fps", fps, "<= 200 frames/s")
    for name, v in (("--deck-roll", deck_roll), ("--deck-pitch", deck_pitch)):
        if abs(_finite(name, v)) > 15.0:
            raise ParameterError(name, v, "|.| <= 15 deg")
    if video is not None and video.suffix.lower() not in (".mp4", ".gif"):
        raise ParameterError("--video", str(video), "a .mp4 or .gif path")
    if backend not in ("auto", "egl", "osmesa", "software"):
        raise ParameterError("--render-backend", backend, "one of auto, egl, osmesa, software")
    design = resolve_design(preset, config)
    motion = None
    if deck_roll or deck_pitch or deck_heave:
        motion = DeckMotion(heave_m=deck_heave, roll_rad=math.radians(deck_roll), pitch_rad=math.radians(deck_pitch),
                            period_s=deck_period)
    spec = TouchdownSpec(mass_kg=mass, sink_rate_m_s=sink_rate, gear_scale=gear_scale, duration_s=duration,
                         drop_height_m=drop_height, offset_m=(offset_x, offset_y), cg_offset_m=(cg_x, cg_y),
                         heading_rad=math.radians(heading), platform_mass_kg=platform_mass, deck_motion=motion,
                         compensate_deck=not no_compensation, load_feedforward=not no_load_feedforward,
                         controller="pid" if no_identify else "adaptive-pid", identify=not no_identify, rating=rating,
                         frame_rate_hz=fps if (video is not None or keyframes is not None) else 0.0)
    res, rep = run_touchdown(design, spec)
    if video is not None or keyframes is not None:
        rep["visual"] = _render_run(res, video, keyframes, fps, backend)
    if as_json:
        _emit(rep)
        return
    rows = [(k, json.dumps(v) if isinstance(v, (list, dict)) else f"{v}") for k, v in rep.items()]
    _print_kv(f"touchdown - {mass:g} kg at {sink_rate:g} m/s on {design.name}", rows)


def _render_run(res, video: Path | None, keyframes: Path | None, fps: float, backend: str) -> dict:
    """Render the frames a MuJoCo run recorded to a video and/or keyframe PNGs."""
    import mujoco

    from helideck.io.render import render_frames, write_keyframes, write_video

    m = mujoco.MjModel.from_xml_string(res.extra["mjcf"])
    qpos = res.extra["frames_qpos"]
    mocap = res.extra["frames_mocap"]
    kw = {}
    if m.nmocap:
        kw = dict(mocap_pos=mocap[:, None, :3], mocap_quat=mocap[:, None, 3:])
    frames, used = render_frames(m, qpos, width=640, height=480, backend=backend, **kw)
    out: dict = {"backend": used, "frames": int(frames.shape[0])}
    if video is not None:
        out["video"] = str(write_video(frames, video, fps))
    if keyframes is not None:
        t = res.extra["frames_t_s"]
        import numpy as np

        pick = np.unique(np.linspace(0, len(t) - 1, min(6, len(t))).round().astype(int))
        out["keyframes"] = [str(p) for p in write_keyframes(frames[pick], t[pick], keyframes)]
    return out


@app.command()
def reproduce(
    out: Annotated[Path, typer.Option("--out", help="Output directory.")] = Path("out/reproduce"),
    preset: PresetOpt = None,
    config: ConfigOpt = None,
    as_json: JsonOpt = False,
) -> None:
    """Regenerate every thesis table of the kinematics issue: published, ours, difference.

    The design (default: prototype) must have the thesis's layout; it is compared with its
    radial-plane counterpart.
    """
    from rich.console import Console
    from rich.progress import Progress

    from helideck.io.config import resolve_design
    from helideck.io.provenance import provenance
    from helideck.io.report import write_reproduction
    from helideck.studies.reproduce import reproduce_kinematics
    from helideck.studies.table import fmt

    from helideck.kinematics.thesis import ThesisModel
    from helideck.studies.reproduce import radial_counterpart

    # validate everything before the progress bar starts
    from helideck.errors import ParameterError

    if out.exists() and not out.is_dir():
        raise ParameterError("--out", str(out), "a directory (a file of that name exists)")
    proto = resolve_design(preset, config)
    ThesisModel(proto)
    conv = resolve_design("conventional", None) if (proto.name == "prototype" and config is None) else (
        radial_counterpart(proto))
    out.mkdir(parents=True, exist_ok=True)
    console = Console(stderr=True)
    from helideck.studies.reproduce_control import reproduce_control

    with Progress(console=console, transient=True) as prog:
        task = prog.add_task("kinematics", total=4)
        rep = reproduce_kinematics(proto, conv)
        prog.update(task, advance=1, description="closed-loop runs")
        ctl = reproduce_control(proto)
        from helideck.studies.virtual_prototype import (
            loop_closure_table,
            plant_comparison_table,
            table_5_3,
            wood_aluminium_table,
        )

        prog.update(task, description="MuJoCo virtual prototype")
        ctl.tables.extend([table_5_3(proto), loop_closure_table(proto), plant_comparison_table(proto),
                           wood_aluminium_table(proto)])
        prog.update(task, advance=1, description="writing tables")
        prov = provenance({"presets": {"prototype": str(proto), "conventional": str(conv)}})
        write_reproduction(out, rep, prov, progress=lambda s: prog.update(task, description=s), control=ctl)
        prog.update(task, advance=2)
    s = rep.summary
    if as_json:
        _emit({"out": str(out), "summary": s, "control": ctl.summary})
        return
    rows = [
        ("Table 5.1 max |diff| [m] (<= 5e-5)", fmt(s["table_5_1_max_abs_diff_m"], 6)),
        ("Table 5.2 max |diff| phi [deg] (<= 0.01)", fmt(s["table_5_2_max_abs_diff_phi_deg"], 4)),
        ("Table 5.2 max |diff| alpha,beta [deg] (<= 0.02)", fmt(s["table_5_2_max_abs_diff_angle_deg"], 4)),
        ("§4.6 F1..F3 [N] (2343.5)", ", ".join(f"{v:.2f}" for v in s["statics_F_N"])),
        ("§4.7 contact area [in^2] (34.81)", fmt(s["tyre_area_in2_faithful"], 4)),
        ("published IK: max angle error [deg]", fmt(s["published_ik_max_angle_error_deg"], 3)),
        ("published IK: max centre error [mm]", fmt(s["published_ik_max_centre_error_mm"], 1)),
    ]
    for name, e in s["singularity"].items():
        rows.append((f"{name}: singular inside workspace", "yes" if e["singular_in_workspace"] else "no"))
        rows.append((f"{name}: nearest singular tilt [deg]", f"{e['nearest_singular_tilt_deg']:.1f}"))
    c = ctl.summary
    rows += [
        ("Table 5.4 k_i: designed from (4.64) (printed 8)", f"{c['table_5_4_ki_designed']:.0f}"),
        ("reduced vs rigid, max attitude difference [deg]", f"{c['reduced_vs_rigid_max_deg']:.3f}"),
        ("identification: max relative error", f"{c['identification_max_rel_error']:.2e}"),
        ("identification: max settle time (2 %) [s]", f"{c['identification_max_settle_s']:.3f}"),
    ]
    _print_kv(f"helideck reproduce -> {out}", rows)


def main(argv: list[str] | None = None) -> int:
    """Entry point: run the app and turn user errors into one line and exit code 2."""
    cmd = typer.main.get_command(app)
    try:
        rc = cmd.main(args=argv if argv is not None else sys.argv[1:], prog_name="helideck", standalone_mode=False)
        if isinstance(rc, int) and not isinstance(rc, bool) and rc != 0:
            # typer returns (not raises) the exit code of an abort: Ctrl-C comes back as 130
            if rc == 130:
                sys.stderr.write("error: interrupted\n")
            return rc
    except HelideckError as exc:
        sys.stderr.write(f"error: {exc}\n")
        return 2
    except typer.Exit as exc:
        return int(exc.exit_code or 0)
    except typer.Abort:
        sys.stderr.write("error: aborted\n")
        return 130
    except typer.TyperException as exc:  # usage errors (bad or missing options)
        msg = " ".join(exc.format_message().split())
        if msg:  # an empty message follows the help text printed for a bare `helideck`
            sys.stderr.write(f"error: {msg}\n")
        return 2
    except OSError as exc:
        where = f" {exc.filename}" if getattr(exc, "filename", None) else ""
        sys.stderr.write(f"error: cannot write{where}: {exc.strerror or exc}\n")
        return 2
    except KeyboardInterrupt:
        sys.stderr.write("error: interrupted\n")
        return 130
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())


def entry() -> None:
    """Console-script wrapper."""
    sys.exit(main())


# Commands defined in sibling modules register themselves on ``app`` when imported (after everything above
# exists, so their ``from helideck.cli.app import ...`` sees a complete module).
from helideck.cli import sea_cmds as _sea_cmds  # noqa: E402,F401
from helideck.cli import simulate_cmd as _simulate_cmd  # noqa: E402,F401
from helideck.cli import operability_cmd as _operability_cmd  # noqa: E402,F401
from helideck.cli import optimise_cmd as _optimise_cmd  # noqa: E402,F401
from helideck.cli import runtime_cmds as _runtime_cmds  # noqa: E402,F401
from helideck.cli import log_cmds as _log_cmds  # noqa: E402,F401
from helideck.cli import serial_cmds as _serial_cmds  # noqa: E402,F401
from helideck.cli import characterise_cmd as _characterise_cmd  # noqa: E402,F401
from helideck.cli import console_cmd as _console_cmd  # noqa: E402,F401
