"""Recordings on the command line (issue 9, part 6): ``helideck log info | export | cap437``."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from helideck.cli.app import JsonOpt, _emit, _print_kv, app
from helideck.errors import ParameterError

log_app = typer.Typer(help="Read, export and evaluate the runtime's recordings.", no_args_is_help=True,
                      add_completion=False)
app.add_typer(log_app, name="log")

FolderArg = Annotated[Path, typer.Argument(help="Recording folder (holds info.json, events.jsonl, telemetry/).",
                                           show_default=False)]


@log_app.command("info")
def info(folder: FolderArg, as_json: JsonOpt = False) -> None:
    """Sessions, segments, channels and rows, events, drops and recovered segment tails."""
    from helideck.io.recorder import open_recording

    rec = open_recording(folder)
    chans = {name: {"fields": list(rec.fields[name]), "rows": rec.rows(name),
                    "t_first_s": float(c["t"][0]) if rec.rows(name) else None,
                    "t_last_s": float(c["t"][-1]) if rec.rows(name) else None}
             for name, c in rec.channels.items()}
    codes: dict[str, int] = {}
    for ev in rec.events:
        codes[ev["code"]] = codes.get(ev["code"], 0) + 1
    drops = rec.dropped_by_session()  # the recorder's own counters, recorded every second and at close
    out = {"folder": str(rec.folder), "sessions": len(rec.sessions), "segments": rec.segments,
           "recovered": rec.recovered, "channels": chans, "events": len(rec.events), "event_codes": codes,
           "dropped": sum(drops.values()), "dropped_by_session": drops}
    if as_json:
        _emit(out)
        return
    rows = [("sessions", str(out["sessions"])), ("segment files", str(rec.segments)),
            ("recovered segment tails", str(len(rec.recovered))), ("events", str(len(rec.events)))]
    rows += [(f"event {k}", str(v)) for k, v in sorted(codes.items())]
    for name, c in chans.items():
        span = "" if c["rows"] == 0 else f", t {c['t_first_s']:.3f}..{c['t_last_s']:.3f} s"
        rows.append((f"channel {name} ({', '.join(c['fields'])})", f"{c['rows']} rows{span}"))
    rows.append(("telemetry samples dropped", str(out["dropped"])
                 + (f" (by session: {drops})" if len(drops) > 1 else "")))
    rows += [("recovered", r) for r in rec.recovered]
    _print_kv(f"helideck log info {folder}", rows)


@log_app.command("export")
def export(
    folder: FolderArg,
    out: Annotated[Path, typer.Option("--out", help="Export folder (new, empty, or an earlier export).")],
    fmt: Annotated[str, typer.Option("--format", help="parquet | csv")] = "parquet",
    as_json: JsonOpt = False,
) -> None:
    """Write every channel and the events as Parquet or CSV tables, atomically."""
    from helideck.io.recorder import export_recording

    if fmt not in ("parquet", "csv"):
        raise ParameterError("--format", fmt, "parquet or csv")
    paths = export_recording(folder, out, fmt)
    if as_json:
        _emit({"out": str(out), "format": fmt, "files": [str(p) for p in paths]})
        return
    _print_kv(f"helideck log export -> {out}", [(p.name, str(p)) for p in paths])


def _fmt(v: float, nd: int = 3) -> str:
    return "-" if v is None or not math.isfinite(v) else f"{v:.{nd}f}"


@log_app.command("cap437")
def cap437(
    folder: FolderArg,
    channel: Annotated[str, typer.Option("--channel", help="deck (landing deck) or mru (ship deck, uncompensated).")] = "deck",
    limit_set: Annotated[str, typer.Option("--limit-set", help="Limit set name (cap437, naval) or TOML path.")] = "cap437",
    night: Annotated[bool, typer.Option("--night", help="Night limits.")] = False,
    session: Annotated[Optional[int], typer.Option("--session", help="Only this session (default: all).")] = None,
    include_invalid: Annotated[bool, typer.Option("--include-invalid", help="Also rows whose status is not 0 (valid).")] = False,
    as_json: JsonOpt = False,
) -> None:
    """Recompute the CAP 437 helideck motion maxima (pitch, roll, inclination, SHR, heave) from a recording."""
    from helideck.io.recorder import cap437_from_recording

    rep = cap437_from_recording(folder, channel=channel, limit_set=limit_set, night=night, session=session,
                                status_ok=None if include_invalid else 0.0)
    if as_json:
        _emit(rep)
        return
    rows = [("overall status", rep["status"]), ("samples (recorded / evaluated)",
                                                 f"{rep['samples_recorded']} / {rep['samples_evaluated']}"),
            ("time span [s]", f"{rep['t_start_s']:.3f} .. {rep['t_end_s']:.3f}"), ("sampling", rep["resampling"])]
    if rep["samples_excluded_status"]:
        rows.append(("rows left out (status not valid)", str(rep["samples_excluded_status"])))
    for key, c in rep["criteria"].items():
        win = f"{c['window_s']:g} s" + ("" if c["window_complete"] else ", record shorter")
        rows.append((f"{c['name']} [{c['unit']}] ({c['statistic']}, {win})",
                     f"latest {_fmt(c['latest'])}, worst {_fmt(c['worst'])}, limit {_fmt(c['limit'], 2)}: "
                     f"{c['latest_status']} / {c['status']}"))
    rows.append(("heave peak-to-peak, last 10 min [m]",
                 f"{rep['heave_p2p_max_m']:.3f} (reported {rep['heave_p2p_reported_m']:.0f} m, "
                 f"{rep['heave_p2p_cycles']} cycles)"))
    for g in rep["gaps"]:
        rows.append(("gap [s]", f"{g['t_start_s']:.3f} .. {g['t_end_s']:.3f} ({g['length_s']:.3f} s)"))
    _print_kv(f"helideck log cap437 {folder} - channel {channel}, {rep['limit_set']} ({rep['condition']})", rows)
