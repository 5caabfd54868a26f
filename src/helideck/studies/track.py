"""Trajectory-tracking runs of the prototype (thesis §4.10, §5.4-5.5; `helideck track`).

A run moves the platform from home to a task-space target with the rest-to-rest
polynomial (4.65), maps it to leg references with the exact IK, and closes the
loop on a chosen plant, actuator model and controller, optionally with the
online mass identifier feeding the controller.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field, replace

import numpy as np

from helideck.control.controllers import ADRC, GPI, PID, AdaptivePID, Controller
from helideck.control.identification import AlgebraicIdentifier, IdentifierParams
from helideck.control.trajectory import joint_reference
from helideck.dynamics.actuators import ActuatorParams, load_actuator_preset, new_state
from helideck.dynamics.body import LegInertia, RigidBody, disc
from helideck.dynamics.reduced import ReducedParams
from helideck.dynamics.rigid import RigidParams
from helideck.dynamics.statics import payload_forces
from helideck.errors import ParameterError, check_finite, check_positive
from helideck.kinematics.exact import ExactKinematics
from helideck.params.records import Design
from helideck.plants.engine import (
    PLANT_DECOUPLED, PLANT_FUNCTIONS, PLANT_REDUCED, PLANT_RIGID, RK4, SEMI_IMPLICIT_EULER, simulate_kernel,
)
from helideck.plants.mjcf import DEFAULT_LEGS
from helideck.plants.result import SimResult

__all__ = ["TrackSpec", "run_track", "CONTROLLERS", "PLANTS", "TABLE_5_4"]

CONTROLLERS = ("pid", "gpi", "gpi-cubic", "adrc", "adaptive-pid")
PLANTS = {"reduced": PLANT_REDUCED, "rigid": PLANT_RIGID, "decoupled": PLANT_DECOUPLED, "mujoco": -1}

#: Table 5.4 of the thesis: M = 8.9 kg (m_i = M/3), k_p = 212, k_i = 8, k_d = 22.
TABLE_5_4 = {"mass_kg": 8.9, "kp": 212.0, "ki": 8.0, "kd": 22.0}


@dataclass(frozen=True)
class TrackSpec:
    """Inputs of one tracking run (SI, radians).

    ``platform_mass_kg`` is the true moving mass; ``controller_mass_kg`` the mass the controller
    assumes (default: the same). ``mass_step`` adds mass at a time (a helicopter touching down).
    """

    roll_rad: float = 0.0
    pitch_rad: float = 0.0
    z_m: float | None = None
    controller: str = "pid"
    plant: str = "rigid"
    actuator: str = "ideal"
    platform_mass_kg: float = TABLE_5_4["mass_kg"]
    controller_mass_kg: float | None = None
    damping_N_s_m: float = 0.0
    gains: dict = field(default_factory=dict)
    gravity_m_s2: float = 9.80665
    gravity_feedforward: bool = True
    identify: bool = False
    initial_masses_kg: tuple[float, float, float] = (8.0, 30.0, 20.0)
    t_start_s: float = 0.5
    t_move_s: float = 5.0
    duration_s: float = 8.0
    dt_s: float = 1e-3
    noise_m: float = 0.0
    seed: int = 1
    mass_step: tuple[float, float] | None = None  # (time [s], added mass [kg]) -- identification restart demo
    com_height_m: float = 0.01
    thickness_m: float = 0.02
    leg_inertia: LegInertia | None = None  # rigid: massless by default; mujoco: plants.mjcf.DEFAULT_LEGS
    gear: object | None = None  # plants.mjcf.GearModel: a helicopter landing on the deck (mujoco plant only)
    integrator: str = "rk4"  # or "semi-implicit-euler" (first order, one model evaluation per step)

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise ParameterError("controller", self.controller, "one of " + ", ".join(CONTROLLERS))
        if self.plant not in PLANTS:
            raise ParameterError("plant", self.plant, "one of " + ", ".join(PLANTS))
        check_finite("roll", self.roll_rad)
        check_finite("pitch", self.pitch_rad)
        check_positive("platform_mass_kg", self.platform_mass_kg)
        if self.controller_mass_kg is not None:
            check_positive("controller_mass_kg", self.controller_mass_kg)
        check_positive("damping_N_s_m", self.damping_N_s_m, strict=False)
        check_positive("duration_s", self.duration_s)
        check_positive("dt_s", self.dt_s)
        check_positive("t_move_s", self.t_move_s)
        check_positive("t_start_s", self.t_start_s, strict=False)
        check_positive("noise_m", self.noise_m, strict=False)
        for i, m in enumerate(self.initial_masses_kg):
            check_positive(f"initial_masses_kg[{i}]", m)
        if self.integrator not in ("rk4", "semi-implicit-euler"):
            raise ParameterError("integrator", self.integrator, "'rk4' or 'semi-implicit-euler'")
        if self.dt_s > 0.02:
            raise ParameterError("dt_s", self.dt_s, "<= 0.02 s")
        if self.duration_s / self.dt_s > 5e6:
            raise ParameterError("duration_s", self.duration_s, f"<= {5e6 * self.dt_s:g} s at dt = {self.dt_s:g} s")


#: Tunable parameters per controller (``TrackSpec.gains`` / ``helideck track --gain NAME=VALUE``).
GAIN_NAMES = {
    "pid": ("kp", "ki", "kd", "zeta", "omega_n", "p"),
    "adaptive-pid": ("kp", "ki", "kd", "zeta", "omega_n", "p"),
    "gpi": ("zeta", "omega"),
    "gpi-cubic": ("zeta", "omega"),
    "adrc": ("omega_c", "omega_o"),
}


def _controller(spec: TrackSpec, m_leg: np.ndarray, ff: np.ndarray, fmax: float) -> Controller:
    g = dict(spec.gains)
    allowed = GAIN_NAMES[spec.controller]
    for name, v in g.items():
        if name not in allowed:
            raise ParameterError("gain", name, f"one of {', '.join(allowed)} for the {spec.controller} controller")
        g[name] = check_finite(f"gain {name}", v)
    if {"kp", "ki", "kd"} & g.keys() and not {"kp", "ki", "kd"} <= g.keys():
        raise ParameterError("gain", sorted(g), "all three of kp, ki, kd (or none, to use zeta, omega_n, p)")
    common = dict(mass_kg=tuple(m_leg), force_max_N=fmax, force_ff_N=tuple(ff))
    try:
        if spec.controller in ("pid", "adaptive-pid"):
            cls = AdaptivePID if spec.controller == "adaptive-pid" else PID
            if {"kp", "ki", "kd"} <= g.keys():
                return cls(**common, damping_N_s_m=(spec.damping_N_s_m,) * 3, kp=g.pop("kp"), ki=g.pop("ki"),
                           kd=g.pop("kd"), **g)
            return cls.from_poles(common.pop("mass_kg"), damping_N_s_m=(spec.damping_N_s_m,) * 3, **common, **g)
        if spec.controller in ("gpi", "gpi-cubic"):
            return GPI(**common, order=4 if spec.controller == "gpi" else 6, **g)
        return ADRC(**common, **g)
    except TypeError as exc:
        raise ParameterError("gains", sorted(g), f"parameters of the {spec.controller} controller", detail=str(exc)) from None


def run_track(design: Design, spec: TrackSpec) -> SimResult:
    """Run one tracking simulation; see :class:`TrackSpec`."""
    kin = ExactKinematics(design)
    geo = design.geometry
    z = geo.home_height_m if spec.z_m is None else check_finite("z", spec.z_m)
    home = kin.home()
    target = kin.ik(z, spec.roll_rad, spec.pitch_rad)  # raises with limits
    n = int(round(spec.duration_s / spec.dt_s))
    t = np.arange(n) * spec.dt_s
    jr = joint_reference(kin, home.pose[2:5], target.pose[2:5], spec.t_start_s, spec.t_start_s + spec.t_move_s, t)
    ref = np.ascontiguousarray(np.stack([jr.lengths, jr.rates, jr.accelerations], axis=1))

    body = disc(spec.platform_mass_kg, geo.platform_radius_m, spec.thickness_m, com_height_m=spec.com_height_m)
    gB = np.array([0.0, 0.0, -spec.gravity_m_s2])
    b = spec.damping_N_s_m
    legs = spec.leg_inertia if spec.leg_inertia is not None else (DEFAULT_LEGS if spec.plant == "mujoco" else LegInertia())
    if spec.plant == "reduced":
        pp = ReducedParams.from_body(geo, body, damping_N_s_m=(b, b, b), gravity_m_s2=spec.gravity_m_s2).pack()
        x0 = np.array([home.pose[2], 0.0, 0.0, 0.0, 0.0, 0.0])
    elif spec.plant in ("rigid", "mujoco"):
        pp = RigidParams(body, legs, damping_N_s_m=(b, b, b)).pack(geo)
        x0 = np.array([home.pose[2], 0.0, 0.0, 0.0, 0.0, 0.0])
    else:
        m_leg = spec.platform_mass_kg / 3.0
        pp = np.array([m_leg] * 3 + [b] * 3 + [spec.gravity_m_s2] * 3)
        x0 = np.concatenate([home.lengths, np.zeros(3)])

    # static share of the weight per leg at home (exact statics) -> feedforward and "true" masses
    F_static = payload_forces(geo, home.pose, spec.platform_mass_kg, body.com_m_P,
                              max(spec.gravity_m_s2, 1e-12)).forces_N if spec.gravity_m_s2 > 0 else np.zeros(3)
    true_share = (F_static / spec.gravity_m_s2 if spec.gravity_m_s2 > 0
                  else np.full(3, spec.platform_mass_kg / 3.0))
    m_ctrl = np.full(3, (spec.controller_mass_kg or spec.platform_mass_kg) / 3.0)
    ff = (m_ctrl * spec.gravity_m_s2) if spec.gravity_feedforward else np.zeros(3)

    if spec.actuator == "ideal":
        ap_rec = ActuatorParams(kind="ideal")
    else:
        ap_rec = load_actuator_preset(spec.actuator)
    ap = ap_rec.pack()
    fmax = ap_rec.rated_force_N if ap_rec.rated_force_N else math.inf
    ctrl = _controller(spec, m_ctrl, ff, fmax)
    ctrl.check_step(spec.dt_s)
    ctrl.reset(home.lengths, np.zeros(3))
    acs = np.stack([new_state() for _ in range(3)])

    if spec.identify:
        # the engine holds the force over each step: the identifier integrates it as such
        ids = [AlgebraicIdentifier(IdentifierParams(gravity_m_s2=spec.gravity_m_s2, damping_N_s_m=b,
                                                    mass_guess_kg=m0, force_zoh=True))
               for m0 in spec.initial_masses_kg]
    else:
        ids = [AlgebraicIdentifier(IdentifierParams()) for _ in range(3)]
    ip = np.ascontiguousarray(np.stack([ident.pack() for ident in ids]))
    ist = np.ascontiguousarray(np.stack([ident.new_state(0.0) for ident in ids]))

    rng = np.random.default_rng(spec.seed)
    noise = rng.normal(0.0, spec.noise_m, (n, 3)) if spec.noise_m > 0 else np.zeros((n, 3))

    out = {k: np.zeros((n, 6)) for k in ("x", "pose")}
    out.update({k: np.zeros((n, 3)) for k in ("L", "ld", "Fc", "Fa", "m")})
    flags = np.zeros(n, dtype=np.int64)

    if spec.plant == "mujoco":
        return _run_mujoco(design, spec, kin, body, legs, ref, noise, ctrl, ap_rec, ap, acs, ip, ist, t, n, out,
                           flags, target, true_share)

    def segment(k0: int, k1: int, x_start: np.ndarray, pp_seg: np.ndarray) -> tuple[int, np.ndarray]:
        sl = slice(k0, k1)
        x_end = np.empty(6)
        done = simulate_kernel(*PLANT_FUNCTIONS[PLANTS[spec.plant]], pp_seg, kin._G, gB, x_start,
                               ctrl.kind, ctrl._p, ctrl._s, ap_rec.kind, ap, acs,
                               spec.identify, ip, ist,
                               ref[sl], noise[sl], k0 * spec.dt_s, spec.dt_s, k1 - k0,
                               RK4 if spec.integrator == "rk4" else SEMI_IMPLICIT_EULER,
                               out["x"][sl], out["L"][sl], out["ld"][sl], out["pose"][sl], out["Fc"][sl],
                               out["Fa"][sl], out["m"][sl], flags[sl], x_end)
        return k0 + done, x_end

    breaks = [n]
    if spec.mass_step is not None:
        breaks = [min(n, max(1, int(round(spec.mass_step[0] / spec.dt_s)))), n]
    k_done, x_cur, pp_cur = 0, x0, pp
    for j, kb in enumerate(breaks):
        k_done, x_cur = segment(k_done, kb, x_cur, pp_cur)
        if k_done < kb:
            break
        if j == 0 and spec.mass_step is not None:  # a heavier payload from here on, same state
            body = body.with_mass(spec.platform_mass_kg + spec.mass_step[1])
            if spec.plant == "reduced":
                pp_cur = ReducedParams.from_body(geo, body, damping_N_s_m=(b, b, b),
                                                 gravity_m_s2=spec.gravity_m_s2).pack()
            elif spec.plant == "rigid":
                pp_cur = RigidParams(body, damping_N_s_m=(b, b, b)).pack(geo)
            else:
                pp_cur = pp_cur.copy()
                pp_cur[0:3] = body.mass_kg / 3.0

    completed = k_done >= n
    sl = slice(0, k_done)
    res = SimResult(
        t=t[sl], q=out["x"][sl, :3], qd=out["x"][sl, 3:], lengths=out["L"][sl], ldot=out["ld"][sl],
        pose=out["pose"][sl], ref=ref[sl], F_cmd=out["Fc"][sl], F_act=out["Fa"][sl], mass_hat=out["m"][sl],
        flags=flags[sl], completed=completed,
        inputs={"design": design.name, "spec": _spec_dict(spec), "target_pose": target.pose.tolist(),
                "true_mass_kg": true_share.tolist(), "controller_gains": ctrl._gains().tolist(),
                "actuator": ap_rec.name},
    )
    res.metrics = _metrics(res, spec, target.pose, true_share)
    return res


def _run_mujoco(design, spec, kin, body, legs, ref, noise, ctrl, ap_rec, ap, acs, ip, ist, t, n, out, flags,
                target, true_share) -> SimResult:
    """The same run on the MuJoCo virtual prototype (``plant="mujoco"``)."""
    import mujoco

    from helideck.plants.mjcf import MjcfOptions, build_mjcf, home_leg_lengths
    from helideck.plants.mujoco_plant import ConstraintViolationError, mujoco_indices, simulate_mujoco

    if spec.mass_step is not None:
        raise ParameterError("mass_step", spec.mass_step, "None on the mujoco plant (land a helicopter with gear=)")
    opts = MjcfOptions(timestep_s=spec.dt_s, gravity_m_s2=spec.gravity_m_s2, slide_damping_N_s_m=spec.damping_N_s_m)
    m = mujoco.MjModel.from_xml_string(build_mjcf(design, body=body, legs=legs, options=opts, gear=spec.gear))
    d = mujoco.MjData(m)
    extra_names = []
    if spec.gear is not None:
        d.qvel[m.jnt_dofadr[m.joint("heli_free").id] + 2] = -spec.gear.sink_rate_m_s
        extra_names = [f"tyre_load_{n}" for n in ("FL", "FR", "RL", "RR")]
    extra_idx = np.array([m.sensor_adr[m.sensor(nm).id] for nm in extra_names], np.int64)
    out_extra = np.zeros((n, max(1, extra_idx.size)))
    mujoco.mj_forward(m, d)
    idx = mujoco_indices(m)
    lh = home_leg_lengths(design)
    gap_info = np.array([-1.0, 0.0, 0.0])
    done = simulate_mujoco(m._address, d._address, d.qpos, d.qvel, d.ctrl, d.site_xpos, idx["slide_q"],
                           idx["slide_v"], idx["platform_q"], idx["tips"], idx["plat"], lh,
                           ctrl.kind, ctrl._p, ctrl._s, ap_rec.kind, ap, acs, spec.identify, ip, ist, ref, noise, 0.0,
                           spec.dt_s, n, 1e-3, out["L"], out["ld"], out["pose"], out["Fc"], out["Fa"], out["m"],
                           flags, gap_info, d.sensordata, extra_idx, out_extra)
    if gap_info[0] >= 0:
        raise ConstraintViolationError(
            f"spherical joint {int(gap_info[0]) + 1}: loop-closure gap {1000 * gap_info[1]:.3g} mm exceeds 1 mm at "
            f"t = {gap_info[2]:.4g} s (stiffer connect solref or a smaller step)")
    sl = slice(0, done)
    pose = out["pose"][sl]
    res = SimResult(
        t=t[sl], q=pose[:, 2:5].copy(), qd=np.gradient(pose[:, 2:5], spec.dt_s, axis=0) if done > 1 else pose[:, 2:5] * 0,
        lengths=out["L"][sl], ldot=out["ld"][sl], pose=pose, ref=ref[sl], F_cmd=out["Fc"][sl], F_act=out["Fa"][sl],
        mass_hat=out["m"][sl], flags=flags[sl], completed=done >= n,
        inputs={"design": design.name, "spec": _spec_dict(spec), "target_pose": target.pose.tolist(),
                "true_mass_kg": true_share.tolist(), "controller_gains": ctrl._gains().tolist(),
                "actuator": ap_rec.name, "mujoco": mujoco.__version__, "max_loop_gap_m": float(gap_info[1])},
    )
    if extra_names:
        res.extra["tyre_load_N"] = out_extra[sl, :4].copy()
    res.metrics = _metrics(res, spec, target.pose, true_share)
    res.metrics["max_loop_gap_m"] = float(gap_info[1])
    return res


def _spec_dict(spec: TrackSpec) -> dict:
    d = asdict(spec)
    d["roll_deg"] = math.degrees(spec.roll_rad)
    d["pitch_deg"] = math.degrees(spec.pitch_rad)
    return d


def _metrics(res: SimResult, spec: TrackSpec, target: np.ndarray, true_share: np.ndarray) -> dict:
    err = res.tracking_error()
    m = {
        "completed": res.completed,
        "max_tracking_error_m": np.abs(err).max(axis=0).tolist() if err.size else [math.nan] * 3,
        "final_tracking_error_m": err[-1].tolist() if err.size else [math.nan] * 3,
        "final_attitude_error_deg": {
            "roll": math.degrees(res.pose[-1, 3] - target[3]) if res.t.size else math.nan,
            "pitch": math.degrees(res.pose[-1, 4] - target[4]) if res.t.size else math.nan,
        },
        "peak_force_N": np.abs(res.F_act).max(axis=0).tolist() if res.t.size else [math.nan] * 3,
    }
    if spec.identify:
        truth = true_share.copy()
        if spec.mass_step is not None:
            truth = truth * (spec.platform_mass_kg + spec.mass_step[1]) / spec.platform_mass_kg
        m["true_mass_kg"] = truth.tolist()
        m["identified_mass_kg"] = res.mass_hat[-1].tolist()
        settle = []
        for i in range(3):
            bad = np.flatnonzero(np.abs(res.mass_hat[:, i] - truth[i]) > 0.02 * truth[i])
            settle.append(float(res.t[bad[-1] + 1]) if bad.size and bad[-1] + 1 < res.t.size
                          else (0.0 if not bad.size else math.nan))
        m["identification_settle_s"] = settle
    return m


_ = replace, RigidBody
