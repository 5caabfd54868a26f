"""Serial peers on the command line (issue 9): ``helideck sim-la23``, a simulated LA23 microcontroller
on a pseudo-terminal (protocol in ``docs/serial_protocols.md``)."""

from __future__ import annotations

import math
from typing import Annotated, Optional

import typer

from helideck.cli.app import JsonOpt, _emit, _print_kv, app
from helideck.errors import ParameterError


@app.command("sim-la23")
def sim_la23(
    duration: Annotated[Optional[float], typer.Option("--duration", help="Serve this long [s] (default: until interrupted).")] = None,
    axes: Annotated[int, typer.Option("--axes", help="Actuators on the microcontroller, 1..3.")] = 3,
    load: Annotated[float, typer.Option("--load", help="Moving mass on each rod [kg].")] = 5.0,
    gravity: Annotated[bool, typer.Option("--gravity/--horizontal", help="Gravity along the legs or none.")] = True,
    stroke: Annotated[Optional[float], typer.Option("--stroke", help="Initial stroke of every axis [mm] (default mid-stroke).")] = None,
    as_json: JsonOpt = False,
) -> None:
    """Simulated microcontroller driving LA23 actuators through H-bridges, on a pty (ASCII protocol, 115200 8N1).

    Prints ``sim-la23 on /dev/pts/N`` on stderr, then serves until the duration ends.
    """
    import time

    from helideck.dynamics.actuators import load_actuator_preset
    from helideck.dynamics.hbridge import HBridgeAxis
    from helideck.io.la23_ascii import SimLa23

    if duration is not None and not (math.isfinite(duration) and 0 < duration <= 30 * 86400):
        raise ParameterError("--duration", duration, "within (0, 2592000] s")
    if not 1 <= axes <= 3:
        raise ParameterError("--axes", axes, "within 1..3")
    if not (math.isfinite(load) and load > 0):
        raise ParameterError("--load", load, "> 0 kg")
    act = load_actuator_preset("linak-la23")
    x0 = None
    if stroke is not None:
        if not (math.isfinite(stroke) and 0 <= stroke <= act.stroke_m * 1e3):
            raise ParameterError("--stroke", stroke, f"within [0, {act.stroke_m * 1e3:g}] mm")
        x0 = [stroke * 1e3] * axes
    axis = HBridgeAxis(act, load_mass_kg=load, gravity_m_s2=9.80665 if gravity else 0.0)
    sim = SimLa23(axes, axis=axis, x0_um=x0)
    path = sim.start()
    t0 = time.monotonic()
    try:
        typer.echo(f"sim-la23 on {path}", err=True)
        end = math.inf if duration is None else t0 + duration
        while time.monotonic() < end and sim.error is None:
            time.sleep(min(0.1, max(0.0, end - time.monotonic())))
    except KeyboardInterrupt:  # pragma: no cover - interactive stop
        pass
    finally:
        sim.stop()
    if sim.error is not None:
        raise sim.error
    summary = {"device": path, "axes": axes, "served_s": round(time.monotonic() - t0, 3), "lines": sim.lines_in}
    if as_json:
        _emit(summary)
        return
    _print_kv("helideck sim-la23", [(k, str(v)) for k, v in summary.items()])
