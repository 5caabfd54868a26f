"""``helideck characterise``: the thesis's sec. 5.6 actuator characterisation on a simulated or real rig."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from helideck.cli.app import JsonOpt, _emit, _print_kv, app
from helideck.errors import ParameterError

_RIGS = ("sim", "serial")


def _finite(name: str, v: float, lo: float, hi: float, unit: str = "") -> float:
    if not (math.isfinite(v) and lo <= v <= hi):
        raise ParameterError(name, v, f"within [{lo:g}, {hi:g}]" + (f" {unit}" if unit else ""))
    return float(v)


@app.command("characterise")
def characterise(
    axis: Annotated[int, typer.Option("--axis", help="Actuator number, 1..3.")],
    rig: Annotated[str, typer.Option("--rig", help="sim (the H-bridge LA23 model) | serial (a board on --port).")] = "sim",
    port: Annotated[Optional[str], typer.Option("--port", help="Serial device of the LA23 board (--rig serial); "
                                                "'sim' starts a simulated board on a pseudo-terminal.")] = None,
    test: Annotated[str, typer.Option("--test", help="Estimation signal: pulse | step | prbs.")] = "pulse",
    amplitude_v: Annotated[float, typer.Option("--amplitude-v", help="Test voltage amplitude [V].")] = 12.0,
    duration: Annotated[float, typer.Option("--duration", help="Length of each open-loop test [s].")] = 10.0,
    rate_hz: Annotated[Optional[float], typer.Option("--rate-hz", help="Sample rate [Hz] (sim 200, serial 50).")] = None,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the PRBS and of the simulated noise.")] = 1,
    phase_margin: Annotated[float, typer.Option("--phase-margin", help="Phase margin to meet [deg].")] = 60.0,
    overshoot: Annotated[float, typer.Option("--overshoot", help="Largest overshoot of the step [%].")] = 5.0,
    step_mm: Annotated[float, typer.Option("--step-mm", help="Set-point step the PID is tuned for [mm].")] = 30.0,
    u_max_v: Annotated[Optional[float], typer.Option("--u-max-v", help="Largest control voltage [V] (default: the supply).")] = None,
    crossover: Annotated[Optional[float], typer.Option("--crossover", help="Target gain crossover [rad/s] (default: fastest settling).")] = None,
    poles: Annotated[int, typer.Option("--poles", help="Poles of the fitted transfer function.")] = 2,
    zeros: Annotated[int, typer.Option("--zeros", help="Zeros of the fitted transfer function.")] = 1,
    fit_delay: Annotated[bool, typer.Option("--fit-delay", help="Estimate an input delay too.")] = False,
    load_kg: Annotated[float, typer.Option("--load-kg", help="Mass on the rod of the simulated rig [kg].")] = 3.0,
    noise_mm: Annotated[float, typer.Option("--noise-mm", help="Measurement noise of the simulated rig [mm].")] = 0.01,
    closed_loop: Annotated[bool, typer.Option("--closed-loop/--no-closed-loop", help="Verify the PID with a step on the rig.")] = True,
    actuator: Annotated[str, typer.Option("--actuator", help="Actuator preset or TOML file.")] = "linak-la23",
    out: Annotated[Path, typer.Option("--out", help="Output folder.")] = Path("out/characterise"),
    as_json: JsonOpt = False,
) -> None:
    """Pulse/step/PRBS tests on one actuator, a transfer-function fit (compare thesis Table 5.5), a PID tuned
    to the specs and checked on the rig; writes DIR/axis<N>_actuator.toml, DIR/axis<N>_characterisation.toml
    (.png, .json)."""
    from helideck.io.characterise_job import (
        CharacteriseSpec, SerialRig, SimulatedRig, resolve_actuator, run_characterisation, write_characterisation,
    )
    from helideck.studies.characterise import PIDSpec

    if rig not in _RIGS:
        raise ParameterError("--rig", rig, "one of " + ", ".join(_RIGS))
    if isinstance(axis, bool) or not 1 <= axis <= 3:
        raise ParameterError("--axis", axis, "an actuator number within 1..3")
    if rig == "serial" and not port:
        raise ParameterError("--port", port, "a serial device (or 'sim') with --rig serial")
    if rig == "sim" and port:
        raise ParameterError("--port", port, "given only with --rig serial")
    act = resolve_actuator(actuator)
    if act.kind != 1:
        raise ParameterError("--actuator", actuator, "an electric actuator (a voltage-driven motor)")
    rate = rate_hz if rate_hz is not None else (200.0 if rig == "sim" else 50.0)
    _finite("--rate-hz", rate, 1.0, 5000.0, "Hz")
    _finite("--amplitude-v", amplitude_v, 0.1, act.supply_voltage_V, "V")
    _finite("--duration", duration, 0.5, 3600.0, "s")
    _finite("--phase-margin", phase_margin, 10.0, 89.0, "deg")
    _finite("--overshoot", overshoot, 0.0, 100.0, "%")
    _finite("--step-mm", step_mm, 0.1, (act.stroke_m or 1.0) * 1e3 / 2, "mm")
    u_max = act.supply_voltage_V if u_max_v is None else _finite("--u-max-v", u_max_v, 0.1, act.supply_voltage_V, "V")
    if crossover is not None:
        _finite("--crossover", crossover, 1e-6, 1e6, "rad/s")
    _finite("--load-kg", load_kg, 1e-3, 1e4, "kg")
    _finite("--noise-mm", noise_mm, 0.0, 10.0, "mm")
    if seed < 0:
        raise ParameterError("--seed", seed, ">= 0")
    if not 1 <= poles <= 5:
        raise ParameterError("--poles", poles, "within 1..5")
    if not 0 <= zeros <= poles:
        raise ParameterError("--zeros", zeros, f"within 0..--poles ({poles})")
    pid = PIDSpec(phase_margin_deg=phase_margin, overshoot_pct=overshoot, u_max_V=u_max, step_m=step_mm * 1e-3,
                  crossover_rad_s=crossover)
    spec = CharacteriseSpec(axis=axis, test=test, amplitude_V=amplitude_v, duration_s=duration, rate_hz=rate,
                            seed=seed, n_poles=poles, n_zeros=zeros, delay="fit" if fit_delay else 0.0, pid=pid,
                            closed_loop=closed_loop)
    g = 9.80665
    sim_board = None
    if rig == "sim":
        the_rig = SimulatedRig(act, load_mass_kg=load_kg, gravity_m_s2=g, noise_m=noise_mm * 1e-3, seed=seed)
    else:
        dev = port
        if port == "sim":
            from helideck.dynamics.hbridge import HBridgeAxis
            from helideck.io.la23_ascii import SimLa23

            sim_board = SimLa23(axis=HBridgeAxis(act, load_mass_kg=load_kg, gravity_m_s2=g))
            dev = sim_board.start()
        try:
            the_rig = SerialRig(dev, origin_m=act.length_min_m, supply_V=act.supply_voltage_V)
        except BaseException:
            if sim_board is not None:
                sim_board.stop()
            raise
    from rich.console import Console
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    try:
        with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                      TimeElapsedColumn(), console=Console(stderr=True), transient=True, disable=as_json) as prog:
            task = prog.add_task("starting", total=1.0)
            res = run_characterisation(spec, the_rig, act, load_N=load_kg * g,
                                       progress=lambda m, f: prog.update(task, description=m, completed=f))
            files = write_characterisation(res, out)
    finally:
        the_rig.close()
        if sim_board is not None:
            sim_board.stop()
    summ = res.summary()
    summ["files"] = {k: str(v) for k, v in files.items()}
    if as_json:
        _emit(summ)
        return
    f = res.fit
    t = res.tuning
    a = t.achieved
    rows = [
        ("axis / rig / actuator", f"{axis} / {res.rig} / {act.name}"),
        ("test", f"{test}, {amplitude_v:g} V, {duration:g} s at {rate:g} Hz"),
        ("G(s) num", " ".join(f"{v:.5g}" for v in f.num)),
        ("G(s) den", " ".join(f"{v:.5g}" for v in f.den)),
        ("fit / validation [%]", f"{f.fit_percent:.2f} / {res.validation_fit['fit_percent']:.2f}"),
        ("velocity gain b0/a1 [mm/s per V]", f"{f.velocity_gain_m_s_V * 1e3:.5g}"
         + (f" (model {res.speed_per_volt_model * 1e3:.5g})" if res.speed_per_volt_model else "")),
        ("PID kp [V/m], ki [V/(m s)], kd [V s/m]", f"{t.gains.kp:.5g}, {t.gains.ki:.5g}, {t.gains.kd:.5g}"),
        ("set-point weight b, filter tf [s]", f"{t.gains.b:.3g}, {t.gains.tf_s:.3g}"),
        ("phase margin [deg] / crossover [rad/s]", f"{a['phase_margin_deg']:.1f} / {a['crossover_rad_s']:.4g}"),
        ("model: overshoot [%], rise [s], settling [s], peak u [V]",
         f"{a['overshoot_pct']:.2f}, {a['rise_time_s']:.3g}, {a['settling_time_s']:.3g}, {a['peak_u_V']:.3g}"),
    ]
    if res.closed_loop_metrics is not None:
        m = res.closed_loop_metrics
        rows.append(("rig: overshoot [%], rise [s], settling [s], peak u [V]",
                     f"{m['overshoot_pct']:.2f}, {m['rise_time_s']:.3g}, {m['settling_time_s']:.3g}, {m['peak_u_V']:.3g}"))
    rows += [("specs met (model)", "yes" if t.ok else ", ".join(k for k, v in t.meets.items() if not v)),
             ("actuator file", str(files["actuator"])), ("characterisation", str(files["characterisation"]))]
    _print_kv(f"helideck characterise -> {out}", rows)
