"""``helideck console``: the operator console in a browser (issue 10; docs/console.md)."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Annotated, Optional

import typer

from helideck.cli.app import JsonOpt, app
from helideck.errors import ParameterError


@app.command("console")
def console(
    runtime: Annotated[Optional[str], typer.Option("--runtime", help="HOST:PORT of a running `helideck run`'s control port.")] = None,
    control_key: Annotated[Optional[str], typer.Option("--control-key", help="With --runtime: the runtime's control key file (its runtime.control_key_file, mode 0600).")] = None,
    simulate: Annotated[Optional[str], typer.Option("--simulate", help="Scenario (shipped name or TOML) to run live: runtime, simulated drives and MRU.")] = None,
    replay: Annotated[Optional[str], typer.Option("--replay", help="A runtime recording folder to replay (read-only).")] = None,
    host: Annotated[str, typer.Option("--host", help="Address to listen on; loopback unless --allow-remote.")] = "127.0.0.1",
    port: Annotated[int, typer.Option("--port", help="TCP port (0: any free one).")] = 8765,
    allow_remote: Annotated[bool, typer.Option("--allow-remote", help="Allow a non-loopback --host (needs --tokens, --tls-cert and --tls-key).")] = False,
    tls_cert: Annotated[Optional[str], typer.Option("--tls-cert", help="PEM certificate (chain): serve HTTPS (with HSTS); needed by --allow-remote.")] = None,
    tls_key: Annotated[Optional[str], typer.Option("--tls-key", help="PEM private key of --tls-cert (unencrypted; keep it mode 0600).")] = None,
    tokens: Annotated[Optional[str], typer.Option("--tokens", help="TOML file with viewer, operator and engineer tokens; default: generated for this session.")] = None,
    out: Annotated[str, typer.Option("--out", help="Folder of the live simulation (recording, logs).")] = "out/console",
    duration: Annotated[float, typer.Option("--duration", help="Length of the live simulation's sea record [s].")] = 1800.0,
    speed: Annotated[float, typer.Option("--speed", help="Replay speed (x real time).")] = 1.0,
    limit_set: Annotated[str, typer.Option("--limits", help="Helideck limit set of the traffic light.")] = "cap437",
    as_json: JsonOpt = False,
) -> None:
    """Serve the operator console: 3-D view, plots, the helideck-limit light, events, set-points and STOP.

    Prints the page's address for each role (the token travels in the URL's fragment, which the browser
    never sends to a server, so it reaches no log). Ctrl-C stops it (a live simulation stops its drives)."""
    import signal
    import threading

    from helideck.io.console import ConsoleServer, ReplaySource, RuntimeSource, SimulateSource, Tokens, tls_context
    from helideck.studies.limits import load_limit_set

    chosen = [n for n, v in (("--runtime", runtime), ("--simulate", simulate), ("--replay", replay)) if v is not None]
    if len(chosen) != 1:
        raise ParameterError("source", chosen or "none", "exactly one of --runtime, --simulate, --replay")
    if control_key is not None and runtime is None:
        raise ParameterError("--control-key", control_key, "given with --runtime only (--simulate makes its own key)")
    if not 0 <= port < 65536:
        raise ParameterError("--port", port, "within 0..65535")
    if not (math.isfinite(duration) and 1.0 <= duration <= 86400.0):
        raise ParameterError("--duration", duration, "within [1, 86400] s")
    load_limit_set(limit_set)
    tok = Tokens.from_file(tokens) if tokens else Tokens.generate()
    # the server is checked (address, authentication) before any source starts
    ConsoleServer._check_bind(host, allow_remote, tokens is not None, tls_context(tls_cert, tls_key) is not None)
    if replay is not None:
        src = ReplaySource(replay, speed=speed)
    elif runtime is not None:
        src = RuntimeSource(runtime, control_key)
    else:
        src = SimulateSource(simulate, folder=Path(out), duration_s=duration)
    srv = ConsoleServer(src, tok, host=host, port=port, allow_remote=allow_remote, tokens_given=tokens is not None,
                        limit_set=limit_set, tls_cert=tls_cert, tls_key=tls_key)
    done = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: done.set())
    signal.signal(signal.SIGINT, lambda *a: done.set())
    if not as_json:
        typer.echo(f"starting the {src.kind} source ...", err=True)
    src.start()
    try:
        url = srv.serve_in_thread()
        if as_json:
            typer.echo(json.dumps({"event": "listening", "url": url, "source": src.kind}), nl=True)
        else:
            typer.echo(f"helideck console ({src.kind}) on {url}")
            if tokens is None:  # generated: the only place they are shown (never logged)
                for r in ("viewer", "operator", "engineer"):
                    typer.echo(f"  {r:9s} {url}#token={getattr(tok, r)}")
            else:
                typer.echo(f"  tokens from {tokens}: open {url}#token=<token>")
            typer.echo("Ctrl-C to stop.")
        import sys

        sys.stdout.flush()
        while not done.wait(0.5):
            pass
    finally:
        srv.shutdown()
        src.stop()
