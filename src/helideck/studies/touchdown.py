"""Helicopter touchdown on the MuJoCo virtual prototype (`helideck touchdown`).

A helicopter mock-up (scaled AS565 Panther gear: oleo struts and tyres as spring-dampers) descends at
a given sink rate onto the deck while the adaptive PID with the online mass identifier holds the
platform level. The report: peak actuator forces and strokes, the platform's attitude excursion and
recovery time, peak tyre loads against the static ones (§4.7), whether an actuator exceeded its rating,
and the mass re-identified after touchdown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from helideck.dynamics.actuators import load_actuator_preset
from helideck.dynamics.tyres import Helicopter
from helideck.errors import check_positive
from helideck.params.records import Design
from helideck.plants.mjcf import GearModel
from helideck.plants.result import SimResult
from helideck.studies.track import TrackSpec, run_track

__all__ = ["TouchdownSpec", "run_touchdown"]


@dataclass(frozen=True)
class TouchdownSpec:
    mass_kg: float = 300.0  # lab mock-up (issue default); 716.66 kg is the thesis's static case
    gear_scale: float = 0.2
    sink_rate_m_s: float = 1.0
    drop_height_m: float = 0.03
    duration_s: float = 3.0
    controller: str = "adaptive-pid"
    identify: bool = True
    actuator: str = "ideal"
    rating: str = "linak-la23"  # the actuator whose rating the forces are checked against

    def __post_init__(self) -> None:
        check_positive("mass_kg", self.mass_kg)
        check_positive("gear_scale", self.gear_scale)
        check_positive("duration_s", self.duration_s)
        check_positive("drop_height_m", self.drop_height_m, strict=False)


def run_touchdown(design: Design, spec: TouchdownSpec) -> tuple[SimResult, dict]:
    heli = Helicopter.panther().scaled(spec.gear_scale, spec.mass_kg)
    gear = GearModel(heli, drop_height_m=spec.drop_height_m, sink_rate_m_s=spec.sink_rate_m_s)
    track = TrackSpec(plant="mujoco", controller=spec.controller, identify=spec.identify, actuator=spec.actuator,
                      duration_s=spec.duration_s, t_start_s=spec.duration_s, t_move_s=1.0, gear=gear,
                      initial_masses_kg=(3.0, 3.0, 3.0))
    res = run_track(design, track)
    tyres = res.extra["tyre_load_N"]
    g = 9.80665
    touch = np.flatnonzero(tyres.max(axis=1) > 1.0)
    t_td = float(res.t[touch[0]]) if touch.size else math.nan
    after = res.t >= (t_td if touch.size else 0.0)
    att = np.degrees(np.abs(res.pose[:, 3:5])).max(axis=1)
    ok = np.flatnonzero(att[after] > 0.1)
    recovery = float(res.t[after][ok[-1]] - t_td + res.t[1] - res.t[0]) if ok.size else 0.0
    rated = load_actuator_preset(spec.rating).rated_force_N
    lim = design.limits
    tail = res.t > res.t[-1] - 0.3
    true_share = res.F_act[tail].mean(axis=0) / g  # what each actuator carries at rest after touchdown
    report = {
        "touchdown_time_s": t_td,
        "peak_actuator_force_N": np.abs(res.F_act).max(axis=0).tolist(),
        "actuator_rating_N": rated,
        "rating_exceeded": bool(np.abs(res.F_act).max() > rated),
        "leg_length_range_m": [res.lengths.min(axis=0).tolist(), res.lengths.max(axis=0).tolist()],
        "stroke_used_m": (res.lengths.max(axis=0) - res.lengths.min(axis=0)).tolist(),
        "stroke_limits_m": [lim.leg_min_m, lim.leg_max_m],
        "attitude_excursion_deg": float(att[after].max()) if after.any() else 0.0,
        "recovery_time_s": recovery,
        "peak_tyre_load_N": tyres.max(axis=0).tolist(),
        "static_tyre_load_N": (tyres[tail].mean(axis=0)).tolist(),
        "tyre_load_factor": float(tyres.max() / max(tyres[tail].mean(), 1e-9)),
        "identified_mass_kg": res.mass_hat[-1].tolist() if spec.identify else None,
        "true_mass_share_kg": true_share.tolist(),
        "sink_rate_m_s": spec.sink_rate_m_s,
        "helicopter_mass_kg": spec.mass_kg,
    }
    return res, report
