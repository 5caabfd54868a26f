"""Sea-state commands: ``helideck spectrum``, ``helideck seastate``, ``helideck rao``.

Degrees and knots at this edge; radians and m/s inside. The wave heading is the direction the waves
travel relative to the bow (the RAO set's ``beta``): 180 deg head seas, 0 following, 90 waves travelling
to port (coming from starboard). "Waves 45 deg off the bow" is ``--heading 135`` (or 225).
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Annotated, Optional

import typer

from helideck.cli.app import JsonOpt, _emit, _finite, _print_kv, app
from helideck.errors import ParameterError

KNOT_M_S = 1852.0 / 3600.0


def _cli_error(e: ParameterError) -> ParameterError:
    """The library's parameter name (``hs``, ``tp_s``, ``rate_hz``) as the CLI option (``--hs``, ``--tp``)."""
    name = e.name
    for suffix in ("_m", "_s", "_hz"):
        name = name.removesuffix(suffix)
    name = {"duration": "duration", "rate": "rate"}.get(name, name)
    if name in ("hs", "tp", "tz", "gamma", "duration", "rate", "spreading", "tp/tz"):
        return ParameterError("--" + name.replace("/", "/--"), e.value, e.limit, e.detail)
    return e


def _spectrum_fn(kind: str, hs: float, tz: float | None, tp: float | None, gamma: float | None):
    """The spectrum as a callable, validated here so that bad input fails before any work."""
    try:
        return _spectrum_fn_checked(kind, hs, tz, tp, gamma)
    except ParameterError as e:
        raise _cli_error(e) from None


def _spectrum_fn_checked(kind: str, hs: float, tz: float | None, tp: float | None, gamma: float | None):
    from helideck.sea.spectra import jonswap, pierson_moskowitz

    if kind not in ("pm", "jonswap"):
        raise ParameterError("--kind", kind, "pm or jonswap")
    if (tz is None) == (tp is None):
        raise ParameterError("--tz/--tp", (tz, tp), "exactly one of --tz or --tp")
    if kind == "pm":
        if gamma not in (None, 1.0):
            raise ParameterError("--gamma", gamma, "only with --kind jonswap")
        pierson_moskowitz(1.0, hs, tz=tz, tp=tp)
        return lambda w: pierson_moskowitz(w, hs, tz=tz, tp=tp)
    if tp is None:
        raise ParameterError("--tz", tz, "not used with --kind jonswap (give --tp)")
    g = 3.3 if gamma is None else gamma
    jonswap(1.0, hs, tp, g)
    return lambda w: jonswap(w, hs, tp, g)


def _integrals(S, omega_p: float) -> dict[str, float]:
    """m0, H_s, T_p, T_z of the continuous spectrum (a fine grid to 40 omega_p: the tail beyond is
    < 1e-7 of m0 for PM/JONSWAP), independent of the grid the user asked to print."""
    import numpy as np

    from helideck.sea.spectra import hs_from_m0, spectral_moments, tp_from_spectrum, tz_from_moments

    w = np.linspace(0.0, 40.0 * omega_p, 200_001)
    s = np.asarray(S(w), float)
    m = spectral_moments(w, s, (0, 2))
    # the w^-5 tail beyond the grid, analytically: int_W^inf A w^(n-5) dw = A W^(n-4) / (4 - n), A = S(W) W^5
    W = w[-1]
    a_tail = s[-1] * W**5
    m0 = m[0] + a_tail / (4.0 * W**4)
    m2 = m[2] + a_tail / (2.0 * W**2)
    return {"m0_m2": m0, "hs_m": hs_from_m0(m0), "tp_s": tp_from_spectrum(w, s), "tz_s": tz_from_moments(m0, m2)}


@app.command()
def spectrum(
    kind: Annotated[str, typer.Option("--kind", help="pm | jonswap")] = "jonswap",
    hs: Annotated[float, typer.Option("--hs", help="Significant wave height H_s [m].")] = 3.25,
    tz: Annotated[Optional[float], typer.Option("--tz", help="Mean zero-crossing period T_z [s] (PM).")] = None,
    tp: Annotated[Optional[float], typer.Option("--tp", help="Peak period T_p [s].")] = None,
    gamma: Annotated[Optional[float], typer.Option("--gamma", help="JONSWAP peak enhancement (default 3.3).")] = None,
    omega_min: Annotated[float, typer.Option("--omega-min", help="Lowest frequency printed [rad/s].")] = 0.1,
    omega_max: Annotated[float, typer.Option("--omega-max", help="Highest frequency printed [rad/s].")] = 3.0,
    n: Annotated[int, typer.Option("--n", help="Frequencies printed.")] = 300,
    plot: Annotated[Optional[Path], typer.Option("--plot", help="Write a PNG of the spectrum.")] = None,
    as_json: JsonOpt = False,
) -> None:
    """Wave spectrum S(omega): Pierson-Moskowitz (H_s with T_z or T_p) or JONSWAP (H_s, T_p, gamma).

    m0, H_s, T_p and T_z are those of the continuous spectrum, not of the printed grid.
    """
    import numpy as np

    for name, v in (("--hs", hs), ("--tz", tz), ("--tp", tp), ("--gamma", gamma), ("--omega-min", omega_min),
                    ("--omega-max", omega_max)):
        _finite(name, v)
    if tp is None and tz is None:
        tp = 9.7 if kind == "jonswap" else None
    if not 0.0 <= omega_min < omega_max:
        raise ParameterError("--omega-min", omega_min, f"0 <= omega-min < omega-max = {omega_max:g} rad/s")
    if n < 2 or n > 1_000_000:
        raise ParameterError("--n", n, "2 <= n <= 1000000")
    from helideck.sea.spectra import PM_TP_OVER_TZ

    w = np.linspace(omega_min, omega_max, n)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        S = _spectrum_fn(kind, hs, tz, tp, gamma)
        omega_p = 2.0 * math.pi / (tp if tp is not None else PM_TP_OVER_TZ * tz)
        s = np.asarray(S(w), float)
        res = _integrals(S, omega_p)
    out = {"kind": kind, "omega_rad_s": w, "S_m2_s_rad": s, **res,
           "gamma": (3.3 if gamma is None else gamma) if kind == "jonswap" else 1.0,
           "warnings": sorted({str(c.message) for c in caught})}
    if plot is not None:
        from helideck.io.atomic import write_bytes as write_bytes_atomic
        from helideck.io.plots import spectrum_png

        write_bytes_atomic(plot, spectrum_png(w, s, f"{kind} H_s {hs:g} m, T_p {res['tp_s']:.3g} s"))
        out["plot"] = str(plot)
    if as_json:
        _emit(out)
        return
    for m in out["warnings"]:
        typer.echo(f"warning: {m}", err=True)
    _print_kv(f"{kind} spectrum", [
        ("m0 [m^2]", f"{res['m0_m2']:.5g}"), ("H_s = 4 sqrt(m0) [m]", f"{res['hs_m']:.4g}"),
        ("T_p [s]", f"{res['tp_s']:.4g}"), ("T_z [s]", f"{res['tz_s']:.4g}"),
        ("peak S [m^2 s/rad]", f"{s.max():.4g} at {w[int(np.argmax(s))]:.3g} rad/s"),
    ])


@app.command()
def seastate(
    hs: Annotated[float, typer.Option("--hs", help="Significant wave height H_s [m].")] = 3.25,
    tp: Annotated[Optional[float], typer.Option("--tp", help="Peak period T_p [s] (JONSWAP).")] = None,
    tz: Annotated[Optional[float], typer.Option("--tz", help="Mean zero-crossing period T_z [s] (PM).")] = None,
    gamma: Annotated[float, typer.Option("--gamma", help="JONSWAP gamma (1 = Pierson-Moskowitz).")] = 3.3,
    heading: Annotated[float, typer.Option("--heading", help="Wave travel direction vs the bow [deg]: 180 head, 0 following.")] = 135.0,
    speed: Annotated[float, typer.Option("--speed", help="Ship speed [kn].")] = 10.0,
    duration: Annotated[float, typer.Option("--duration", help="Record length [s].")] = 1200.0,
    rate: Annotated[float, typer.Option("--rate", help="Sample rate [Hz].")] = 50.0,
    seed: Annotated[int, typer.Option("--seed", help="Seed of the wave phases.")] = 1,
    spreading: Annotated[float, typer.Option("--spreading", help="cos-2s spreading exponent s (0: long-crested).")] = 0.0,
    rao_file: Annotated[Optional[Path], typer.Option("--rao", help="RAO file (.nc or .csv); default the shipped Sierra-class set.")] = None,
    deck_x: Annotated[float, typer.Option("--deck-x", help="Helideck ahead of the CG [m] (default 28 m aft).")] = -28.0,
    deck_z: Annotated[float, typer.Option("--deck-z", help="Helideck above the CG [m].")] = 3.5,
    out: Annotated[Path, typer.Option("--out", help="Deck motion file: .parquet or .nc.")] = Path("out/seastate.parquet"),
    plot: Annotated[Optional[Path], typer.Option("--plot", help="PNG of the record (default: next to --out).")] = None,
    as_json: JsonOpt = False,
) -> None:
    """Ship and helideck motion in an irregular sea: the record as Parquet or NetCDF, plus a plot."""
    import numpy as np

    from helideck.io.timeseries import FORMATS

    for name, v in (("--hs", hs), ("--tp", tp), ("--tz", tz), ("--gamma", gamma), ("--heading", heading),
                    ("--speed", speed), ("--duration", duration), ("--rate", rate), ("--spreading", spreading),
                    ("--deck-x", deck_x), ("--deck-z", deck_z)):
        _finite(name, v)
    if out.suffix.lower() not in FORMATS:
        raise ParameterError("--out", str(out), f"a file ending in {' or '.join(FORMATS)}")
    if speed < 0.0 or speed > 40.0:
        raise ParameterError("--speed", speed, "within [0, 40] kn")
    if tp is None and tz is None:
        tp = 9.7
    from helideck.sea.deck import HelideckLocation, SeaStateSpec, sea_state_deck_motion
    from helideck.sea.spectra import SeaStateWarning

    rao = None
    if rao_file is not None:
        from helideck.sea.rao import load_csv, load_netcdf

        if not rao_file.is_file():
            raise ParameterError("--rao", str(rao_file), "an existing .nc or .csv file")
        rao = load_netcdf(rao_file) if rao_file.suffix.lower() == ".nc" else load_csv(rao_file)
    from helideck.sea.rao import load_shipped
    from helideck.studies.simulate import check_rao_covers

    check_rao_covers(rao if rao is not None else load_shipped(), speed, heading, speed_key="--speed",
                     heading_key="--heading")  # before anything runs
    from rich.console import Console
    from rich.progress import Progress

    from helideck.io.atomic import write_bytes as write_bytes_atomic
    from helideck.io.plots import deck_motion_png
    from helideck.io.timeseries import write_deck_motion

    png = plot if plot is not None else out.with_suffix(".png")
    with warnings.catch_warnings(record=True) as caught, Progress(transient=True, console=Console(stderr=True)) as prog:
        warnings.simplefilter("always", SeaStateWarning)
        task = prog.add_task("synthesising deck motion", total=3)
        try:
            sea = SeaStateSpec(hs_m=hs, tp_s=tp, tz_s=tz, gamma=gamma if tz is None else 1.0,
                               spectrum="pm" if tz is not None or gamma == 1.0 else "jonswap",
                               spreading_s=spreading)
            rec = sea_state_deck_motion(sea, math.radians(heading), speed * KNOT_M_S, duration, rate, seed,
                                        rao=rao, location=HelideckLocation(r_GD_S=(deck_x, 0.0, deck_z)))
        except ParameterError as e:
            raise _cli_error(e) from None
        prog.update(task, advance=1, description=f"writing {out}")
        write_deck_motion(rec, out, extra={"command": "seastate", "heading_deg": heading, "speed_kn": speed,
                                           "rao_file": None if rao_file is None else str(rao_file)})
        prog.update(task, advance=1, description="plotting")
        write_bytes_atomic(png, deck_motion_png(rec, f"H_s {hs:g} m, heading {heading:g} deg, {speed:g} kn, "
                                                     f"seed {seed}"))
        prog.update(task, advance=1)
    deck_heave = rec.p_WD[:, 2] - rec.p_WD[:, 2].mean()
    # significant amplitude = 2 sigma (half the significant double amplitude H_1/3 = 4 sigma)
    stats = {
        "out": str(out), "plot": str(png), "n_samples": int(rec.t.size),
        "eta_hs_m": 4.0 * float(np.std(rec.eta)),
        "deck_heave_sig_amp_m": 2.0 * float(np.std(deck_heave)),
        "deck_heave_max_m": float(np.max(np.abs(deck_heave))),
        "roll_sig_amp_deg": math.degrees(2.0 * float(np.std(rec.rpy_WS[:, 0]))),
        "pitch_sig_amp_deg": math.degrees(2.0 * float(np.std(rec.rpy_WS[:, 1]))),
        "roll_max_deg": math.degrees(float(np.max(np.abs(rec.rpy_WS[:, 0])))),
        "pitch_max_deg": math.degrees(float(np.max(np.abs(rec.rpy_WS[:, 1])))),
        "deck_vertical_acc_rms_m_s2": float(np.sqrt(np.mean(rec.a_WD[:, 2] ** 2))),
        "warnings": sorted({str(c.message) for c in caught}),
    }
    if as_json:
        _emit(stats)
        return
    for m in stats["warnings"]:
        typer.echo(f"warning: {m}", err=True)
    _print_kv(f"helideck seastate -> {out}", [
        ("samples", f"{stats['n_samples']}"),
        ("wave H_s of the record [m]", f"{stats['eta_hs_m']:.3g}"),
        ("deck heave, significant amplitude (2 sigma) / max [m]",
         f"{stats['deck_heave_sig_amp_m']:.3g} / {stats['deck_heave_max_m']:.3g}"),
        ("roll, significant amplitude / max [deg]", f"{stats['roll_sig_amp_deg']:.3g} / {stats['roll_max_deg']:.3g}"),
        ("pitch, significant amplitude / max [deg]",
         f"{stats['pitch_sig_amp_deg']:.3g} / {stats['pitch_max_deg']:.3g}"),
        ("deck vertical acceleration, RMS [m/s^2]", f"{stats['deck_vertical_acc_rms_m_s2']:.3g}"),
        ("plot", str(png)),
    ])


@app.command()
def rao(
    rao_file: Annotated[Optional[Path], typer.Option("--rao", help="RAO file (.nc or .csv); default the shipped Sierra-class set.")] = None,
    plot: Annotated[Optional[Path], typer.Option("--plot", help="Write a PNG of the RAO magnitudes.")] = None,
    as_json: JsonOpt = False,
) -> None:
    """The ship's RAOs: grid, provenance, natural periods and peak responses; optional plot."""
    import numpy as np

    from helideck.sea.rao import DOF_NAMES, ROTATION_DOFS, load_csv, load_netcdf, load_shipped

    if rao_file is None:
        rs = load_shipped()
    elif not rao_file.is_file():
        raise ParameterError("--rao", str(rao_file), "an existing .nc or .csv file")
    else:
        rs = load_netcdf(rao_file) if rao_file.suffix.lower() == ".nc" else load_csv(rao_file)
    mag = np.abs(rs.rao)
    peaks = {}
    for d, name in enumerate(DOF_NAMES):
        i, j = np.unravel_index(int(np.argmax(mag[:, :, d])), mag.shape[:2])
        v = float(mag[i, j, d])
        peaks[name] = {"peak": math.degrees(v) if d in ROTATION_DOFS else v,
                       "unit": "deg/m" if d in ROTATION_DOFS else "m/m",
                       "omega_rad_s": float(rs.omega[i]), "heading_deg": math.degrees(float(rs.wave_direction[j]))}
    attrs = {k: (v.tolist() if hasattr(v, "tolist") else v) for k, v in rs.attrs.items()}
    out = {"omega_rad_s": rs.omega, "heading_deg": np.degrees(rs.wave_direction), "peaks": peaks,
           "natural_periods_s": {k.removeprefix("natural_period_").removesuffix("_s"): attrs[k]
                                 for k in attrs if k.startswith("natural_period_")},
           "attrs": attrs}
    if plot is not None:
        from helideck.io.atomic import write_bytes as write_bytes_atomic
        from helideck.io.plots import rao_png

        write_bytes_atomic(plot, rao_png(rs))
        out["plot"] = str(plot)
    if as_json:
        _emit(out)
        return
    rows = [("vessel", str(attrs.get("vessel", attrs.get("source", "?")))),
            ("frequencies [rad/s]", f"{rs.omega.size}: {rs.omega[0]:.3g} .. {rs.omega[-1]:.3g}"),
            ("headings [deg]", f"{rs.wave_direction.size}: every {np.degrees(np.diff(rs.wave_direction)).min():.3g}")]
    for k, v in out["natural_periods_s"].items():
        rows.append((f"natural period {k} [s]", f"{float(v):.3g}"))
    for name, p in peaks.items():
        rows.append((f"peak |{name}| [{p['unit']}]", f"{p['peak']:.3g} at {p['omega_rad_s']:.3g} rad/s, "
                     f"{p['heading_deg']:.0f} deg"))
    if plot is not None:
        rows.append(("plot", str(plot)))
    _print_kv("ship RAOs", rows)
