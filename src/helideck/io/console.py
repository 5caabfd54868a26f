"""The operator console's server (issue 10): one API for a live simulation, a running runtime or a replay.

``helideck console`` serves the page in ``console_static/`` and the API of ``docs/console.md``: a
websocket of telemetry frames and events, and REST for the commands. Three sources stand behind it,
with one interface (:class:`Source`):

* :class:`SimulateSource` -- the control runtime itself (:class:`helideck.io.runtime.Runtime`), in this
  process, against simulated drives (the servo plant of the scenario, Modbus TCP on 127.0.0.1) and the
  scenario's MRU stream (UDP on 127.0.0.1): the same code that drives hardware;
* :class:`RuntimeSource` -- a ``helideck run`` elsewhere, through its control port (JSON datagrams);
* :class:`ReplaySource` -- a recording (:mod:`helideck.io.recorder`), replayed at real time, read-only.

Security (docs/console.md): loopback by default, any other address only with ``allow_remote`` and a
token file; a token per role (viewer < operator < engineer) compared in constant time and never logged;
one control lease with a heartbeat, whose loss sends HOLD; STOP without the lease; request bodies capped
at 4 KiB; the ``Host`` and ``Origin`` headers checked (DNS rebinding, cross-site requests).

aiohttp serves both the websocket and REST from one small, well-kept library; the web page is static
(three.js and uPlot vendored in ``console_static/vendor``, no network at run time).
"""

from __future__ import annotations

import asyncio
import hmac
import ipaddress
import json
import logging
import math
import secrets
import socket
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from helideck.errors import ConfigError, ParameterError

__all__ = ["Tokens", "Lease", "Source", "SimulateSource", "RuntimeSource", "ReplaySource", "ConsoleServer",
           "ROLES", "MAX_BODY", "LimitTracker"]

log = logging.getLogger("helideck.console")

ROLES = ("viewer", "operator", "engineer")
RANK = {r: i for i, r in enumerate(ROLES)}
MAX_BODY = 4096
STATIC = Path(__file__).with_name("console_static")
LOOPBACK_NAMES = {"localhost"}
OPERATOR_COMMANDS = ("HOME", "START", "HOLD", "RESET")


def _cfg_err(message: str) -> ConfigError:
    """A :class:`ConfigError` whose text is ``message`` (it names the option, its value and the rule)."""
    return ConfigError("console", None, "", message=message)


# ----------------------------------------------------------------------------------------------- tokens
@dataclass(frozen=True)
class Tokens:
    """One secret per role. :meth:`role_of` compares a presented token with every role's in constant
    time (``hmac.compare_digest``, all three compared whatever matches). ``repr`` never shows them."""

    viewer: str
    operator: str
    engineer: str

    def __post_init__(self) -> None:
        seen = set()
        for r in ROLES:
            v = getattr(self, r)
            if not isinstance(v, str) or len(v) < 16 or not v.isascii() or not v.isprintable() or " " in v:
                raise _cfg_err(f"tokens.{r} = <{len(v) if isinstance(v, str) else type(v).__name__}"
                                  f" characters> is invalid: must be >= 16 printable ASCII characters, no spaces")
            if v in seen:
                raise _cfg_err(f"tokens.{r} is invalid: must differ from the other roles' tokens")
            seen.add(v)

    def __repr__(self) -> str:
        return "Tokens(<3 roles, hidden>)"

    @classmethod
    def generate(cls) -> "Tokens":
        return cls(*(secrets.token_urlsafe(24) for _ in ROLES))

    @classmethod
    def from_file(cls, path: str | Path) -> "Tokens":
        """A TOML (or JSON) file with ``viewer``, ``operator`` and ``engineer``."""
        import tomllib

        p = Path(path)
        try:
            text = p.read_text()
        except OSError as exc:
            raise _cfg_err(f"--tokens = {str(p)!r} is invalid: must be a readable file ({exc.strerror})") from None
        try:
            data = json.loads(text) if p.suffix == ".json" else tomllib.loads(text)
        except (ValueError, tomllib.TOMLDecodeError) as exc:
            raise _cfg_err(f"--tokens = {str(p)!r} is invalid: must be TOML or JSON ({exc})") from None
        extra = sorted(set(data) - set(ROLES))
        missing = [r for r in ROLES if r not in data]
        if extra or missing:
            raise _cfg_err(f"--tokens = {str(p)!r} is invalid: must have exactly the keys {', '.join(ROLES)}"
                              + (f" (missing {missing})" if missing else f" (unknown {extra})"))
        return cls(**{r: data[r] for r in ROLES})

    def role_of(self, token: str | None) -> str | None:
        if not token or not isinstance(token, str):
            return None
        given = token.encode("utf-8", "surrogatepass")[:256]
        found = None
        for r in ROLES:  # no early exit: the time does not tell which role matched, or how far
            if hmac.compare_digest(given, getattr(self, r).encode()):
                found = r
        return found


# ----------------------------------------------------------------------------------------------- lease
class Lease:
    """The one control lease: held by one operator or engineer client, kept by heartbeats.

    ``acquire`` fails while another holds it; a lease not renewed within ``ttl_s`` expires
    (:meth:`expire`, called by the server's clock task), and one bound to a websocket ends when that
    websocket closes. The ids are random and compared in constant time."""

    def __init__(self, ttl_s: float = 3.0, clock=time.monotonic) -> None:
        self.ttl_s = float(ttl_s)
        self.clock = clock
        self.id: str | None = None
        self.role: str | None = None
        self.client: str | None = None
        self.expires = 0.0

    @property
    def held(self) -> bool:
        return self.id is not None

    def acquire(self, role: str, client: str | None) -> str | None:
        if self.held:
            return None
        self.id, self.role, self.client = secrets.token_urlsafe(18), role, client
        self.expires = self.clock() + self.ttl_s
        return self.id

    def matches(self, lease_id: Any) -> bool:
        return self.held and isinstance(lease_id, str) and hmac.compare_digest(lease_id.encode("utf-8", "surrogatepass"),
                                                                               self.id.encode())

    def heartbeat(self, lease_id: Any) -> bool:
        if not self.matches(lease_id):
            return False
        self.expires = self.clock() + self.ttl_s
        return True

    def release(self) -> None:
        self.id = self.role = self.client = None

    def expired(self) -> bool:
        return self.held and self.clock() > self.expires


# ----------------------------------------------------------------------------------------------- limits
class LimitTracker:
    """The helideck-limit traffic light on the live deck motion: a trailing buffer of the deck's
    roll, pitch and heave (10 Hz, the longest window of the limit set), scored once a second by
    :func:`helideck.studies.limits.evaluate_limits`; the light is that of the window ending now (what
    CAP 437 reports before operations), with each criterion's rolling value."""

    def __init__(self, limit_set: str = "cap437", rate_hz: float = 10.0) -> None:
        from helideck.studies.limits import load_limit_set

        self.ls = load_limit_set(limit_set)
        self.dt = 1.0 / rate_hz
        self.window_s = max(c.window_s for c in self.ls.criteria)
        n = int(self.window_s * rate_hz) + 2
        self.buf: deque = deque(maxlen=n)
        self.t_next = -math.inf
        self.t_eval = -math.inf
        self.result: dict = {"light": "unknown", "window_s": self.window_s, "name": self.ls.name, "criteria": []}

    def add(self, t: float, roll: float, pitch: float, heave: float) -> None:
        if not all(math.isfinite(v) for v in (t, roll, pitch, heave)):
            return
        if t >= self.t_next:
            if self.buf and t <= self.buf[-1][0]:  # time went back (a replay looped): start afresh
                self.buf.clear()
            self.buf.append((t, roll, pitch, heave))
            self.t_next = t + self.dt
        if t - self.t_eval >= 1.0 and len(self.buf) >= 3:
            self.t_eval = t
            self._evaluate()

    def _evaluate(self) -> None:
        from helideck.studies.limits import evaluate_limits

        a = np.asarray(self.buf)
        try:
            rep = evaluate_limits(a[:, 0], a[:, 1], a[:, 2], heave_m=a[:, 3], limit_set=self.ls)
        except ParameterError:
            return
        crit = []
        worst = "green"
        order = {"green": 0, "amber": 1, "red": 2}
        for r in rep.results:
            v = float(r.values[-1]) if len(r.values) else float(r.worst)
            c = r.criterion
            light = "red" if v > c.limit else ("amber" if v > c.amber_threshold else "green")
            worst = max(worst, light, key=order.get)
            crit.append({"key": c.key, "name": c.name, "value": v, "limit": float(c.limit), "light": light,
                         "unit": c.unit, "display_unit": c.display_unit, "display_factor": float(c.display_factor),
                         "description": c.description, "window_s": float(c.window_s),
                         "complete": bool(r.window_complete)})
        self.result = {"light": worst, "window_s": self.window_s, "name": self.ls.name, "criteria": crit,
                       "span_s": float(a[-1, 0] - a[0, 0])}


# ----------------------------------------------------------------------------------------------- sources
class NotControllable(Exception):
    """The source takes no commands (a replay)."""


class Source:
    """What the console shows and commands. ``frame()``: the latest telemetry (docs/console.md, less
    ``limits`` and ``lease``, which the server adds); ``events_since(seq)``; ``command(cmd, **args)``
    raises :class:`ParameterError` for a bad command and :class:`NotControllable` for a replay."""

    kind = "?"
    controllable = True

    def start(self) -> None: ...

    def stop(self) -> None: ...

    def info(self) -> dict:
        raise NotImplementedError

    def frame(self) -> dict:
        raise NotImplementedError

    def events_since(self, seq: int) -> list[dict]:
        raise NotImplementedError

    def command(self, cmd: str, **args) -> None:
        raise NotImplementedError


def _helicopter(scenario) -> dict | None:
    """The scenario's helicopter for the 3-D view (its gear from the scenario; the fuselage drawn about
    2.6 wheelbases long and 2 CG heights tall, a picture, not a model), or None without one."""
    from helideck.studies.simulate import prepare

    try:
        h = prepare(scenario).heli
    except (ParameterError, ValueError, AttributeError):
        return None
    if h is None:
        return None
    return {"name": h.name, "mass_kg": float(h.mass_kg), "wheelbase_m": float(h.wheelbase_m), "track_m": float(h.track_m),
            "cg_m_H": [float(v) for v in h.cg_m_H], "length_m": 2.6 * float(h.wheelbase_m),
            "width_m": 1.1 * float(h.track_m), "height_m": 2.0 * float(h.cg_m_H[2])}


class RuntimeSource(Source):
    """A ``helideck run`` through its control port (``runtime.control_port``, JSON datagrams): STATUS
    with telemetry polled at 20 Hz in a thread, commands sent and their answers awaited."""

    kind = "runtime"

    def __init__(self, address: str, *, timeout_s: float = 0.5) -> None:
        host, _, port = str(address).rpartition(":")
        host = host or "127.0.0.1"
        try:
            self.addr = (host, int(port))
            if not 0 < self.addr[1] < 65536:
                raise ValueError
        except ValueError:
            raise ParameterError("--runtime", address, "HOST:PORT of the runtime's control port") from None
        self.timeout_s = float(timeout_s)
        self._latest: dict = {}
        self._info: dict | None = None
        self._events: deque = deque(maxlen=200)
        self._seq = 0
        self._stop = threading.Event()
        self._lock = threading.Lock()
        self._th: threading.Thread | None = None
        self.connected = False

    def _ask(self, msg: dict) -> dict | None:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            if _is_loopback(self.addr[0]):  # never an implicit bind to every interface
                s.bind(("127.0.0.1", 0))
            s.settimeout(self.timeout_s)
            try:
                s.sendto(json.dumps(msg).encode(), self.addr)
                return json.loads(s.recv(65535).decode())
            except (OSError, ValueError):
                return None

    def start(self) -> None:
        r = self._ask({"cmd": "STATUS", "telemetry": True, "info": True, "since": 0})
        if r is None or "info" not in r:
            raise _cfg_err(f"--runtime = {self.addr[0]}:{self.addr[1]} is invalid: must be a running runtime's "
                              f"control port (no answer within {self.timeout_s:g} s)")
        self._take(r)

        def poll():
            while not self._stop.wait(0.05):
                r = self._ask({"cmd": "STATUS", "telemetry": True, "since": self._seq})
                self.connected = r is not None
                if r is not None:
                    self._take(r)

        self._th = threading.Thread(target=poll, name="console-runtime-poll", daemon=True)
        self._th.start()

    def _take(self, r: dict) -> None:
        with self._lock:
            if "info" in r:
                self._info = r["info"]
            self._latest = r.get("telemetry") or self._latest
            for e in r.get("events", []):
                if e.get("seq", 0) > self._seq:
                    self._events.append(e)
                    self._seq = e["seq"]
            self.connected = True

    def stop(self) -> None:
        self._stop.set()
        if self._th is not None:
            self._th.join(2.0)

    def info(self) -> dict:
        i = dict(self._info or {})
        i["geometry"] = dict(i.get("geometry", {}), helicopter=None)
        return i

    def frame(self) -> dict:
        f = dict(self._latest)
        if not self.connected:
            f["error"] = "no answer from the runtime's control port"
        return f

    def events_since(self, seq: int) -> list[dict]:
        with self._lock:
            return [e for e in self._events if e["seq"] > seq]

    def command(self, cmd: str, **args) -> None:
        from helideck.control.supervisor import Command

        c = str(cmd).upper()
        if c not in {x.value for x in Command}:
            raise ParameterError("cmd", cmd, "one of " + ", ".join(x.value for x in Command))
        r = self._ask(dict({"cmd": c}, **args))
        if r is None:
            raise _cfg_err(f"runtime at {self.addr[0]}:{self.addr[1]} did not answer {c} within {self.timeout_s:g} s")
        if "error" in r:
            if "parameter" in r:
                raise ParameterError(r["parameter"], r.get("value"), r.get("limit", r["error"]))
            raise ParameterError("cmd", c, r["error"])


class SimulateSource(RuntimeSource):
    """A live simulation, run as the hardware would be: three processes on 127.0.0.1 -- ``helideck
    sim-drives --scenario`` (the scenario's actuators and platform under the drives' position loop,
    Modbus TCP), ``helideck sim-mru --scenario`` (the scenario's ship motion as the MRU sees it, UDP)
    and ``helideck run`` (the control runtime, unchanged) -- and the console talks to the runtime through
    its control port, as :class:`RuntimeSource` does. Separate processes: the simulated drives, the
    runtime's loop and the web server do not share one interpreter's lock. The runtime homes itself,
    then waits for the operator: START compensates, SETPOINT moves to the engineer's target."""

    kind = "simulate"

    def __init__(self, scenario: str = "default", *, duration_s: float = 1800.0, rate_hz: float = 50.0,
                 folder: str | Path = "out/console", record: bool = True, auto_home: bool = True) -> None:
        from helideck.io.runtime import _scenario, runtime_config_from_mapping

        _scenario(scenario)  # a bad scenario is refused here, before any process starts
        if not (math.isfinite(duration_s) and 1.0 <= duration_s <= 86400.0):
            raise ParameterError("--duration", duration_s, "within [1, 86400] s")
        self.scenario = scenario
        self.folder = Path(folder)
        self.duration_s = float(duration_s)
        self.ports = {"mru": _free_port(socket.SOCK_DGRAM), "drives": _free_port(socket.SOCK_STREAM),
                      "control": _free_port(socket.SOCK_DGRAM)}
        self.config = {"runtime": {"rate_hz": float(rate_hz), "scenario": scenario,
                                   "commands": ["HOME"] if auto_home else [], "control_port": self.ports["control"],
                                   "duration_s": self.duration_s + 10.0},
                       "mru": {"url": f"udp://127.0.0.1:{self.ports['mru']}"},
                       # a simulation on a shared machine (the browser beside it): a drive may miss a few
                       # exchanges before its link counts as lost; the simulated drives' watchdog stays on
                       "drives": {"url": f"modbus://127.0.0.1:{self.ports['drives']}", "watchdog_ms": 1000,
                                  "timeout_ms": 100.0, "max_missed": 5},
                       "record": {"folder": str(self.folder / "rec"), "enabled": bool(record)}}
        runtime_config_from_mapping(self.config, origin="console --simulate")  # validated before anything runs
        self._heli = _helicopter(_scenario(scenario))  # once, here: it prepares the scenario (seconds)
        self.procs: dict = {}
        super().__init__(f"127.0.0.1:{self.ports['control']}", timeout_s=0.5)

    def _spawn(self, name: str, *args: str) -> None:
        import subprocess
        import sys

        log_path = self.folder / f"{name}.log"
        fh = open(log_path, "wb")  # noqa: SIM115 - kept open for the child's lifetime
        self.procs[name] = (subprocess.Popen([sys.executable, "-c", "from helideck.cli.app import entry; entry()", *args],
                                             stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL), fh)

    def start(self, timeout_s: float = 120.0) -> None:
        import tomli_w

        self.folder.mkdir(parents=True, exist_ok=True)
        cfg_path = self.folder / "runtime.toml"
        cfg_path.write_text(tomli_w.dumps(self.config))
        self._spawn("sim-drives", "sim-drives", "--port", str(self.ports["drives"]), "--scenario", self.scenario,
                    "--duration", str(self.duration_s + 30.0))
        if not self._wait_log("sim-drives", "listening", timeout_s):
            self.stop()
            raise _cfg_err(f"--simulate = {self.scenario!r}: the simulated drives did not start "
                              f"(see {self.folder / 'sim-drives.log'})")
        self._spawn("run", "run", "--config", str(cfg_path), "--json")
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            r = self._ask({"cmd": "STATUS", "telemetry": True, "info": True, "since": 0})
            if r is not None and "info" in r:
                break
            if self.procs["run"][0].poll() is not None:
                break
            time.sleep(0.2)
        else:
            r = None
        if r is None or "info" not in r:
            self.stop()
            raise _cfg_err(f"--simulate = {self.scenario!r}: the runtime did not start (see {self.folder / 'run.log'})")
        self._spawn("sim-mru", "sim-mru", "--port", str(self.ports["mru"]), "--scenario", self.scenario,
                    "--duration", str(self.duration_s))
        # ready when the runtime sees the MRU (the stream needs a few seconds to synthesise the sea): a
        # START from the first page is then not refused for want of a valid MRU
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            r = self._ask({"cmd": "STATUS"})
            if r is not None and r.get("mru") == "VALID":
                break
            if any(p.poll() is not None for p, _ in self.procs.values()):
                break
            time.sleep(0.2)
        else:
            r = None
        if r is None or r.get("mru") != "VALID":
            self.stop()
            raise _cfg_err(f"--simulate = {self.scenario!r}: the simulated MRU did not reach the runtime "
                           f"(see {self.folder / 'sim-mru.log'})")
        super().start()

    def _wait_log(self, name: str, text: str, timeout_s: float) -> bool:
        p, _ = self.procs[name]
        path = self.folder / f"{name}.log"
        t0 = time.monotonic()
        while time.monotonic() - t0 < timeout_s:
            if text in path.read_text(errors="replace"):
                return True
            if p.poll() is not None:
                return False
            time.sleep(0.1)
        return False

    def frame(self) -> dict:
        f = super().frame()
        dead = [n for n, (p, _) in self.procs.items() if p.poll() is not None]
        if dead:
            f["error"] = f"simulation process ended: {', '.join(dead)} (logs in {self.folder})"
        return f

    def info(self) -> dict:
        i = super().info()
        i["geometry"]["helicopter"] = self._heli
        i["folder"] = str(self.folder)
        return i

    def stop(self) -> None:
        import signal

        super().stop()
        for name in ("sim-mru", "run", "sim-drives"):  # the runtime stops the drives before they go
            if name in self.procs:
                p, fh = self.procs[name]
                if p.poll() is None:
                    p.send_signal(signal.SIGTERM)
                    try:
                        p.wait(15.0)
                    except Exception:  # noqa: BLE001 - a child that ignores SIGTERM is killed
                        p.kill()
                        p.wait(5.0)
                fh.close()


def _free_port(kind) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class ReplaySource(Source):
    """A recording replayed at real time (``speed`` x), from its first sample, looping at the end.
    Read-only: every command is refused (409)."""

    kind = "replay"
    controllable = False

    def __init__(self, folder: str | Path, *, speed: float = 1.0, loop: bool = True, clock=time.monotonic) -> None:
        from helideck.io.recorder import open_recording
        from helideck.io.runtime import MODE_CODES, STATE_CODES, Runtime, runtime_config_from_mapping

        if not (math.isfinite(speed) and 0.01 <= speed <= 100.0):
            raise ParameterError("--speed", speed, "within [0.01, 100]")
        self.rec = open_recording(folder)
        ch = self.rec.channels
        if "legs" not in ch or not len(ch["legs"]["t"]):
            raise _cfg_err(f"--replay = {str(folder)!r} is invalid: must be a runtime recording with a 'legs' channel")
        self.ch = ch
        self.t0 = float(ch["legs"]["t"][0])
        self.t1 = float(ch["legs"]["t"][-1])
        self.speed, self.loop, self.clock = float(speed), bool(loop), clock
        self._states = {v: k.value for k, v in STATE_CODES.items()}
        self._modes = {v: k.value for k, v in MODE_CODES.items()}
        info = self.rec.info or {}
        scen = (info.get("inputs") or info).get("config", {}) if isinstance(info, dict) else {}
        # the geometry of the recorded runtime's scenario (the recording names it)
        scenario = ((scen or {}).get("runtime") or {}).get("scenario", "default")
        try:
            rt = Runtime(runtime_config_from_mapping({"runtime": {"scenario": scenario}}, origin="replay"))
        except (ConfigError, ParameterError, OSError):
            rt = Runtime(runtime_config_from_mapping({"runtime": {"scenario": "default"}}, origin="replay"))
        self._rt = rt
        self._info = rt.info()
        self._events = []
        for i, e in enumerate(sorted(self.rec.events, key=lambda e: e.get("t_mono", 0.0))):
            t = float(e.get("t_mono", self.t0))
            self._events.append({"seq": i + 1, "t": t, "t_run": t - self.t0, "code": e.get("code", "?"),
                                 "text": e.get("text", ""), "severity": e.get("severity", "info")})
        self._wall0 = None
        self._lap = 0

    def start(self) -> None:
        self._wall0 = self.clock()

    def _now(self) -> float:
        el = (self.clock() - (self._wall0 or self.clock())) * self.speed
        span = max(self.t1 - self.t0, 1e-6)
        if self.loop:
            self._lap = int(el // span)
            el = el % span
        return self.t0 + min(el, span)

    def _row(self, name: str, t: float):
        c = self.ch.get(name)
        if c is None or not len(c["t"]):
            return None
        i = int(np.clip(np.searchsorted(c["t"], t, side="right") - 1, 0, len(c["t"]) - 1))
        return {k: float(v[i]) for k, v in c.items()}

    def info(self) -> dict:
        i = dict(self._info)
        i["geometry"] = dict(i["geometry"], helicopter=None)
        i["replay"] = {"t0": self.t0, "t1": self.t1, "speed": self.speed, "loop": self.loop}
        return i

    def frame(self) -> dict:
        t = self._now()
        legs, deck, mru, lp = (self._row(n, t) for n in ("legs", "deck", "mru", "loop"))
        L = [legs[f"L{i}"] for i in (1, 2, 3)]
        fk = self._rt.kin.fk_batch(np.array(L)[None], check_stroke=False)
        pose = fk.pose[0].tolist() if fk.status[0] == 0 else self._rt.kin.home().pose.tolist()
        st = self._states.get(int(lp["state"]), "?") if lp else "?"
        return {"t_run": t - self.t0, "state": st, "mode": self._modes.get(int(lp["mode"]), "?") if lp else "?",
                "latched": st in ("QUICK_STOP", "FAULT"), "causes": [],
                "mru": {"roll": mru["roll"], "pitch": mru["pitch"], "heave": mru["heave"],
                        "verdict": "VALID" if mru.get("status", 0) == 0 else "INVALID"} if mru else None,
                "deck": {"roll": deck["roll"], "pitch": deck["pitch"], "heave": deck["heave"]} if deck else None,
                "legs": {"L": L, "v": [legs[f"v{i}"] for i in (1, 2, 3)], "F": [legs[f"F{i}"] for i in (1, 2, 3)],
                         "Lcmd": [legs[f"Lcmd{i}"] for i in (1, 2, 3)]},
                "pose": pose, "mass_kg": None, "replay": {"t": t - self.t0, "lap": self._lap}}

    def events_since(self, seq: int) -> list[dict]:
        t = self._now()
        return [e for e in self._events if e["seq"] > seq and e["t"] <= t]

    def command(self, cmd: str, **args) -> None:
        raise NotControllable("a replay takes no commands")


# ----------------------------------------------------------------------------------------------- server
def _is_loopback(host: str) -> bool:
    if host in LOOPBACK_NAMES:
        return True
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def _err(status: int, message: str, **kw):
    from aiohttp import web

    return web.json_response({"error": dict({"message": message}, **kw)}, status=status,
                             headers={"Cache-Control": "no-store"})


class ConsoleServer:
    """The aiohttp application of docs/console.md around a :class:`Source`.

    ``host`` must be a loopback address unless ``allow_remote``; a remote bind also needs ``tokens``
    given (not generated). :meth:`serve_in_thread` runs it on a loop of its own (tests, the CLI)."""

    def __init__(self, source: Source, tokens: Tokens, *, host: str = "127.0.0.1", port: int = 8765,
                 allow_remote: bool = False, tokens_given: bool = True, lease_ttl_s: float = 3.0,
                 telemetry_hz: float = 20.0, limit_set: str = "cap437") -> None:
        self._check_bind(host, allow_remote, tokens_given)
        if not (0 <= int(port) < 65536):
            raise ParameterError("--port", port, "within 0..65535")
        if not (0.5 <= lease_ttl_s <= 60.0):
            raise ParameterError("lease_ttl_s", lease_ttl_s, "within [0.5, 60] s")
        self.source, self.tokens = source, tokens
        self.host, self.port = host, int(port)
        self.lease = Lease(lease_ttl_s)
        self.period = 1.0 / float(telemetry_hz)
        self.limits = LimitTracker(limit_set)
        self._clients: dict[str, Any] = {}
        self.url: str | None = None
        self._runner = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._thread: threading.Thread | None = None
        self._ready = threading.Event()
        self._tasks: list = []
        self.lease_events: list[dict] = []

    # ------------------------------------------------------------------------------ checks
    @staticmethod
    def _check_bind(host: str, allow_remote: bool, tokens_given: bool) -> None:
        if not _is_loopback(host) and not allow_remote:
            raise _cfg_err(f"--host = {host!r} is invalid: must be a loopback address (127.0.0.1, ::1, localhost) "
                              "unless --allow-remote is given")
        if not _is_loopback(host) and not tokens_given:
            raise _cfg_err(f"--host = {host!r} with --allow-remote is invalid: must come with --tokens FILE "
                              "(no remote console without authentication set up by its owner)")

    def _allowed_hosts(self) -> set[str]:
        p = self.port
        names = {self.host, "127.0.0.1", "localhost", "[::1]"} if _is_loopback(self.host) else {self.host}
        return {f"{n}:{p}" for n in names} | ({f"[{self.host}]:{p}"} if ":" in self.host else set())

    def _origin_ok(self, request) -> bool:
        origin = request.headers.get("Origin")
        if origin is None:  # not a browser's cross-site request (curl, the tests' clients)
            return True
        return origin in {f"http://{h}" for h in self._allowed_hosts()}

    def _role(self, request) -> str | None:
        auth = request.headers.get("Authorization", "")
        scheme, _, token = auth.partition(" ")
        return self.tokens.role_of(token.strip()) if scheme.lower() == "bearer" else None

    # ------------------------------------------------------------------------------ app
    def _app(self):
        from aiohttp import web

        @web.middleware
        async def guard(request, handler):
            if request.headers.get("Host") not in self._allowed_hosts():
                return _err(421, "the Host header is not this console's address", parameter="Host",
                            limit=sorted(self._allowed_hosts()))
            if not self._origin_ok(request):
                return _err(403, "cross-origin request refused", parameter="Origin",
                            value=request.headers.get("Origin"))
            if request.content_length is not None and request.content_length > MAX_BODY:
                return _err(413, "request body too large", parameter="Content-Length", value=request.content_length,
                            limit=MAX_BODY)
            try:
                resp = await handler(request)
            except web.HTTPException as exc:
                if exc.status == 413:
                    return _err(413, "request body too large", limit=MAX_BODY)
                raise
            resp.headers.setdefault("X-Content-Type-Options", "nosniff")
            resp.headers.setdefault("X-Frame-Options", "DENY")
            resp.headers.setdefault("Referrer-Policy", "no-referrer")
            resp.headers.setdefault("Content-Security-Policy",
                                    "default-src 'self'; connect-src 'self'; img-src 'self' data:; "
                                    "style-src 'self' 'unsafe-inline'; frame-ancestors 'none'")
            return resp

        app = web.Application(middlewares=[guard], client_max_size=MAX_BODY)
        app.router.add_get("/", self._index)
        app.router.add_get("/api/info", self._api_info)
        app.router.add_get("/api/status", self._api_status)
        app.router.add_post("/api/lease", self._api_lease)
        app.router.add_post("/api/lease/heartbeat", self._api_heartbeat)
        app.router.add_post("/api/lease/release", self._api_release)
        app.router.add_post("/api/command", self._api_command)
        app.router.add_post("/api/setpoint", self._api_setpoint)
        app.router.add_post("/api/stop", self._api_stop)
        app.router.add_get("/api/ws", self._ws)
        if STATIC.is_dir():
            app.router.add_static("/static/", STATIC, follow_symlinks=False, show_index=False)
        return app

    async def _index(self, request):
        from aiohttp import web

        page = STATIC / "index.html"
        if not page.is_file():
            return _err(404, "the console page is not installed (console_static/index.html)")
        return web.FileResponse(page, headers={"Cache-Control": "no-store"})

    # ------------------------------------------------------------------------------ helpers
    def _need(self, request, role: str):
        """``(role, None)`` or ``(None, error response)``: 401 without a known token, 403 below ``role``."""
        have = self._role(request)
        if have is None:
            return None, _err(401, "a token is needed (Authorization: Bearer <token>)")
        if RANK[have] < RANK[role]:
            return None, _err(403, f"the {have} role may not do this: {role} or above", parameter="role", value=have,
                              limit=role)
        return have, None

    async def _body(self, request, allowed: set[str], required: set[str] = frozenset()):
        """The JSON object of a request, or an error response (422): not JSON, not an object, unknown or
        missing fields."""
        from aiohttp import web

        try:
            raw = await request.read()
        except web.HTTPRequestEntityTooLarge:
            return None, _err(413, "request body too large", limit=MAX_BODY)
        if len(raw) > MAX_BODY:
            return None, _err(413, "request body too large", limit=MAX_BODY)
        if not raw.strip():
            data: Any = {}
        else:
            try:
                data = json.loads(raw.decode("utf-8"))
            except (UnicodeDecodeError, ValueError, RecursionError):
                return None, _err(422, "the body is not valid JSON (UTF-8)", parameter="body")
        if not isinstance(data, dict):
            return None, _err(422, "the body must be a JSON object", parameter="body", value=type(data).__name__)
        extra = sorted(k for k in data if k not in allowed)
        if extra:
            return None, _err(422, "unknown fields", parameter=extra[0][:64], limit=sorted(allowed))
        missing = sorted(required - set(data))
        if missing:
            return None, _err(422, "missing fields", parameter=missing[0], limit=sorted(required))
        return data, None

    def _lease_error(self, data: dict):
        if not self.source.controllable:
            return _err(409, f"a {self.source.kind} takes no commands", parameter="source", value=self.source.kind)
        if not self.lease.matches(data.get("lease")):
            return _err(409, "the control lease is needed: take it first (POST /api/lease)" if not self.lease.held
                        else f"the control lease is held by another {self.lease.role}", parameter="lease",
                        holder_role=self.lease.role)
        return None

    def _end_lease(self, why: str) -> None:
        """The lease ends (expired, released, its websocket closed): HOLD if the platform moves under control."""
        if not self.lease.held:
            return
        role = self.lease.role
        self.lease.release()
        state = self.source.frame().get("state")
        sent = False
        if self.source.controllable and state in ("COMPENSATING", "SETPOINT"):
            try:
                self.source.command("HOLD")
                sent = True
            except (ParameterError, ConfigError, NotControllable) as exc:
                log.warning("lease ended (%s) but HOLD failed: %s", why, exc)
        self.lease_events.append({"t": time.monotonic(), "why": why, "role": role, "hold": sent, "state": state})
        log.info("control lease of the %s ended: %s%s", role, why, "; HOLD sent" if sent else "")

    def _frame(self, request_role: str | None = None, client: str | None = None) -> dict:
        f = self.source.frame()
        f = dict(f, type="telemetry", source=self.source.kind, limits=self.limits.result,
                 lease={"held": self.lease.held, "role": self.lease.role,
                        "mine": bool(client) and self.lease.held and self.lease.client == client,
                        "ttl_s": self.lease.ttl_s})
        return f

    def _send(self, cmd: str, **args):
        """A checked command to the source: 200, 422 (refused: the parameter, its value, its limit), or 503
        (the runtime did not answer)."""
        from aiohttp import web

        try:
            self.source.command(cmd, **args)
        except ConfigError as exc:  # before ParameterError, its base class
            return _err(503, str(exc))
        except ParameterError as exc:
            return _err(422, str(exc), parameter=exc.name, value=_safe(exc.value), limit=exc.limit)
        return web.json_response({"accepted": True})

    # ------------------------------------------------------------------------------ endpoints
    async def _api_info(self, request):
        from aiohttp import web

        role, e = self._need(request, "viewer")
        if e:
            return e
        return web.json_response(dict(self.source.info(), api=1, source=self.source.kind, role=role,
                                      controllable=self.source.controllable, lease_ttl_s=self.lease.ttl_s),
                                 headers={"Cache-Control": "no-store"})

    async def _api_status(self, request):
        from aiohttp import web

        _, e = self._need(request, "viewer")
        if e:
            return e
        return web.json_response(self._frame(), headers={"Cache-Control": "no-store"}, dumps=_dumps)

    async def _api_lease(self, request):
        from aiohttp import web

        role, e = self._need(request, "operator")
        if e:
            return e
        data, e = await self._body(request, {"client"})
        if e:
            return e
        if not self.source.controllable:
            return _err(409, f"a {self.source.kind} takes no commands", parameter="source", value=self.source.kind)
        client = data.get("client")
        if client is not None and (not isinstance(client, str) or client not in self._clients):
            return _err(422, "client must be the id this console's websocket gave", parameter="client")
        lid = self.lease.acquire(role, client)
        if lid is None:
            return _err(409, f"the control lease is held by another {self.lease.role}", parameter="lease",
                        holder_role=self.lease.role)
        log.info("control lease taken by a %s", role)
        return web.json_response({"lease": lid, "ttl_s": self.lease.ttl_s}, headers={"Cache-Control": "no-store"})

    async def _lease_body(self, request):
        """``({"lease": id}, None)`` from an operator or engineer, or ``(None, error response)``."""
        _, e = self._need(request, "operator")
        if e:
            return None, e
        return await self._body(request, {"lease"}, {"lease"})

    async def _api_heartbeat(self, request):
        from aiohttp import web

        data, e = await self._lease_body(request)
        if e:
            return e
        if not self.lease.heartbeat(data["lease"]):
            return _err(409, "not the current lease (expired or taken)", parameter="lease")
        return web.json_response({"ttl_s": self.lease.ttl_s})

    async def _api_release(self, request):
        from aiohttp import web

        data, e = await self._lease_body(request)
        if e:
            return e
        if not self.lease.matches(data["lease"]):
            return _err(409, "not the current lease", parameter="lease")
        self._end_lease("released")
        return web.json_response({})

    async def _api_command(self, request):
        _, e = self._need(request, "operator")
        if e:
            return e
        data, e = await self._body(request, {"lease", "cmd"}, {"lease", "cmd"})
        if e:
            return e
        cmd = data["cmd"]
        if not isinstance(cmd, str) or cmd.upper() not in OPERATOR_COMMANDS:
            return _err(422, "unknown command", parameter="cmd", value=str(cmd)[:64], limit=list(OPERATOR_COMMANDS))
        e = self._lease_error(data)
        if e:
            return e
        return self._send(cmd.upper())

    async def _api_setpoint(self, request):
        _, e = self._need(request, "engineer")
        if e:
            return e
        fields = {"alpha_rad", "beta_rad", "z_m", "duration_s"}
        data, e = await self._body(request, fields | {"lease"}, fields | {"lease"})
        if e:
            return e
        e = self._lease_error(data)
        if e:
            return e
        return self._send("SETPOINT", **{k: data[k] for k in fields})

    async def _api_stop(self, request):
        from aiohttp import web

        role, e = self._need(request, "operator")
        if e:
            return e
        data, e = await self._body(request, set())
        if e:
            return e
        if not self.source.controllable:
            return _err(409, f"a {self.source.kind} takes no commands", parameter="source", value=self.source.kind)
        try:
            self.source.command("STOP")
        except ConfigError as exc:
            return _err(503, str(exc))
        log.warning("STOP requested by a %s", role)
        return web.json_response({"accepted": True})

    async def _ws(self, request):
        from aiohttp import WSMsgType, web

        ws = web.WebSocketResponse(max_msg_size=MAX_BODY, heartbeat=10.0)
        await ws.prepare(request)
        try:
            msg = await asyncio.wait_for(ws.receive(), timeout=10.0)
        except asyncio.TimeoutError:
            await ws.close(code=4401, message=b"auth timeout")
            return ws
        role = None
        if msg.type == WSMsgType.TEXT:
            try:
                m = json.loads(msg.data)
                if isinstance(m, dict) and m.get("type") == "auth":
                    role = self.tokens.role_of(m.get("token"))
            except ValueError:
                pass
        if role is None:
            await ws.send_json({"type": "error", "error": {"message": "a token is needed", "status": 401}})
            await ws.close(code=4401, message=b"unauthorized")
            return ws
        client = secrets.token_urlsafe(12)
        self._clients[client] = ws
        seq = 0
        hello = dict(self.source.info(), type="hello", api=1, source=self.source.kind, role=role, client=client,
                     controllable=self.source.controllable, lease_ttl_s=self.lease.ttl_s)
        evs = self.source.events_since(0)[-100:]
        hello["events"] = evs
        if evs:
            seq = evs[-1]["seq"]
        await ws.send_str(_dumps(hello))

        async def reader():
            async for m in ws:
                if m.type == WSMsgType.TEXT:
                    try:
                        d = json.loads(m.data)
                    except ValueError:
                        continue
                    if isinstance(d, dict) and d.get("type") == "heartbeat" and RANK[role] >= 1:
                        self.lease.heartbeat(d.get("lease"))
                elif m.type in (WSMsgType.ERROR, WSMsgType.CLOSE):
                    break

        rd = asyncio.ensure_future(reader())
        try:
            while not ws.closed and not rd.done():
                for e in self.source.events_since(seq):
                    await ws.send_str(_dumps(dict(e, type="event")))
                    seq = e["seq"]
                await ws.send_str(_dumps(self._frame(role, client)))
                await asyncio.sleep(self.period)
        except (ConnectionResetError, RuntimeError):
            pass
        finally:
            rd.cancel()
            self._clients.pop(client, None)
            if self.lease.held and self.lease.client == client:
                self._end_lease("the holder's page closed")
        return ws

    # ------------------------------------------------------------------------------ clock
    async def _tick(self) -> None:
        while True:
            try:
                if self.lease.expired():
                    self._end_lease("no heartbeat")
                f = self.source.frame()
                d = f.get("deck") if isinstance(f, dict) else None
                if d and "t_run" in f:
                    self.limits.add(float(f["t_run"]), float(d["roll"]), float(d["pitch"]), float(d["heave"]))
            except Exception as exc:  # noqa: BLE001 - the clock must outlive a bad frame
                log.warning("console clock: %s", exc)
            await asyncio.sleep(0.1)

    # ------------------------------------------------------------------------------ run
    async def start(self) -> str:
        from aiohttp import web

        self._runner = web.AppRunner(self._app(), access_log_format='%a "%r" %s %b', handle_signals=False)
        await self._runner.setup()
        site = web.TCPSite(self._runner, self.host, self.port, reuse_address=True)
        await site.start()
        if self.port == 0:
            self.port = site._server.sockets[0].getsockname()[1]
        host = f"[{self.host}]" if ":" in self.host else self.host
        self.url = f"http://{host}:{self.port}/"
        self._tasks.append(asyncio.ensure_future(self._tick()))
        return self.url

    async def close(self) -> None:
        for t in self._tasks:
            t.cancel()
        for ws in list(self._clients.values()):
            await ws.close()
        if self._runner is not None:
            await self._runner.cleanup()

    def serve_in_thread(self) -> str:
        """Start the server on an event loop in a thread of its own; returns its URL."""
        err: list = []

        def run():
            loop = asyncio.new_event_loop()
            self._loop = loop
            asyncio.set_event_loop(loop)
            try:
                loop.run_until_complete(self.start())
            except Exception as exc:  # noqa: BLE001 - handed to the caller
                err.append(exc)
                self._ready.set()
                return
            self._ready.set()
            loop.run_forever()
            loop.run_until_complete(self.close())
            loop.close()

        self._thread = threading.Thread(target=run, name="console-http", daemon=True)
        self._thread.start()
        self._ready.wait(30.0)
        if err:
            raise err[0]
        return self.url

    def shutdown(self) -> None:
        if self._loop is not None:
            self._loop.call_soon_threadsafe(self._loop.stop)
        if self._thread is not None:
            self._thread.join(10.0)


def _safe(v: Any) -> Any:
    try:
        json.dumps(v)
        return v if not isinstance(v, str) else v[:64]
    except (TypeError, ValueError):
        return str(v)[:64]


def _dumps(obj: Any) -> str:
    """JSON with NaN/inf as null (a browser's JSON.parse refuses them)."""
    return json.dumps(_finite(obj), separators=(",", ":"))


def _finite(o: Any) -> Any:
    if isinstance(o, float):
        return o if math.isfinite(o) else None
    if isinstance(o, dict):
        return {k: _finite(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [_finite(v) for v in o]
    if isinstance(o, np.generic):
        return _finite(o.item())
    return o
