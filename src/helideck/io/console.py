"""The operator console's server (issue 10): one API for a live simulation, a running runtime or a replay.

``helideck console`` serves the page in ``console_static/`` and the API of ``docs/console.md``: a
websocket of telemetry frames and events, and REST for the commands. Three sources stand behind it,
with one interface (:class:`Source`):

* :class:`SimulateSource` -- the control runtime itself (:class:`helideck.io.runtime.Runtime`), in this
  process, against simulated drives (the servo plant of the scenario, Modbus TCP on 127.0.0.1) and the
  scenario's MRU stream (UDP on 127.0.0.1): the same code that drives hardware;
* :class:`RuntimeSource` -- a ``helideck run`` elsewhere, through its control port (JSON datagrams);
* :class:`ReplaySource` -- a recording (:mod:`helideck.io.recorder`), replayed at real time, read-only.

Security (docs/console.md): loopback by default; any other address only with ``allow_remote``, a token
file and TLS (``tls_cert``/``tls_key``; HSTS on every response); a token per role (viewer < operator <
engineer) compared in constant time and never logged; one control lease with a heartbeat, whose loss
sends HOLD until the runtime acknowledges it; STOP for every role, without the lease; request bodies and
websocket messages capped at 4 KiB and parsed by one function (:func:`parse_client_message`); the
``Host`` and ``Origin`` headers checked (DNS rebinding, cross-site requests). Every datagram to the
runtime is signed with its control key (:mod:`helideck.io.control_msg`), and nothing in a request's
handler waits on the runtime's socket: a slow runtime delays no other client's STOP.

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
import ssl
import threading
import time
from collections import OrderedDict, deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from helideck.errors import ConfigError, ParameterError
from helideck.io.control_msg import ROLE_OF_COMMAND

__all__ = ["Tokens", "Lease", "Source", "SimulateSource", "RuntimeSource", "ReplaySource", "ConsoleServer",
           "ROLES", "MAX_BODY", "MAX_DEPTH", "LimitTracker", "parse_client_message", "tls_context", "Refused",
           "RuntimeUnavailable", "refusal_status", "HSTS"]

log = logging.getLogger("helideck.console")

ROLES = ("viewer", "operator", "engineer")
RANK = {r: i for i, r in enumerate(ROLES)}
MAX_BODY = 4096
STATIC = Path(__file__).with_name("console_static")
LOOPBACK_NAMES = {"localhost"}
MAX_DEPTH = 16  #: nesting of a client's JSON (every valid message has 1 or 2 levels)
OPERATOR_COMMANDS = ("HOME", "START", "HOLD", "RESET")
#: the commands the console forwards (STATUS is the poller's); the least role of each is the runtime's
COMMANDS = tuple(c for c in ROLE_OF_COMMAND if c != "STATUS")
SETPOINT_FIELDS = ("alpha_rad", "beta_rad", "z_m", "duration_s")
MOVING = ("COMPENSATING", "SETPOINT")  #: the states in which the platform moves under the lease's authority
HSTS = "max-age=31536000"


def _cfg_err(message: str) -> ConfigError:
    """A :class:`ConfigError` whose text is ``message`` (it names the option, its value and the rule)."""
    return ConfigError("console", None, "", message=message)


# ----------------------------------------------------------------------------------------------- parsing
def parse_client_message(data: Any, *, max_bytes: int = MAX_BODY, allow_constants: bool = False) -> dict:
    """A client's JSON object (a websocket message, a request body), or a :class:`ParameterError` (a
    ``ValueError``) and nothing else, whatever ``data`` is: over ``max_bytes``, not UTF-8, not JSON, a
    non-finite number (``NaN``, ``Infinity``, or a literal beyond the float range such as ``1e400``, which
    Python's ``json`` reads as infinite) unless ``allow_constants`` (a set-point's NaN or infinity is then
    refused by the schema, with its field's name), nested deeper than :data:`MAX_DEPTH`, a number beyond
    the interpreter's digit limit, or not an object. Without ``allow_constants`` every float of the result
    is finite. Pure and module-level: a fuzz target for everything a client sends."""
    if isinstance(data, str):
        if len(data) > max_bytes:
            raise ParameterError("message", f"<{len(data)} characters>", f"at most {max_bytes} bytes")
        try:
            raw = data.encode("utf-8")
        except UnicodeEncodeError:  # a lone surrogate
            raise ParameterError("message", "UnicodeEncodeError", "UTF-8 text") from None
    elif isinstance(data, (bytes, bytearray, memoryview)):
        raw = bytes(data)
    else:
        raise ParameterError("message", type(data).__name__, "text or bytes")
    if len(raw) > max_bytes:
        raise ParameterError("message", f"<{len(raw)} bytes>", f"at most {max_bytes} bytes")
    try:
        if allow_constants:
            obj = json.loads(raw.decode("utf-8"), parse_constant=float)
        else:  # no NaN/Infinity, and no float literal that overflows to one (1e400)
            def finite_float(text: str) -> float:
                x = float(text)
                if not math.isfinite(x):
                    raise ValueError(f"{text[:40]} is beyond the float range")
                return x

            obj = json.loads(raw.decode("utf-8"), parse_constant=_no_constant, parse_float=finite_float)
    except (ValueError, RecursionError, UnicodeDecodeError, OverflowError, TypeError, MemoryError) as exc:
        raise ParameterError("message", type(exc).__name__, "UTF-8 JSON") from None
    _check_depth(obj)
    if not isinstance(obj, dict):
        raise ParameterError("message", type(obj).__name__, "a JSON object")
    return obj


def _no_constant(name: str):
    raise ValueError(f"{name} is not JSON")


def _check_depth(obj: Any) -> None:
    """Refuse a nesting deeper than :data:`MAX_DEPTH` (iteratively: no recursion on the client's data)."""
    stack = [(obj, 1)]
    while stack:
        o, d = stack.pop()
        if isinstance(o, (dict, list)):
            if d > MAX_DEPTH:
                raise ParameterError("message", f"<nested over {MAX_DEPTH} levels>", f"at most {MAX_DEPTH} levels deep")
            stack.extend((v, d + 1) for v in (o.values() if isinstance(o, dict) else o))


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

    async def acommand(self, cmd: str, *, role: str | None = None, who: str | None = None,
                       timeout_s: float | None = None, **args) -> dict:
        """The command on the event loop: the source's answer (a dict); :class:`Refused`,
        :class:`RuntimeUnavailable` (no answer), :class:`ParameterError` (a bad command) or
        :class:`NotControllable`. This default runs :meth:`command` in a worker thread."""
        r = await asyncio.to_thread(self.command, cmd, **args)
        return r if isinstance(r, dict) else {}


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


class RuntimeUnavailable(ConfigError):
    """No signed answer from the runtime within the time allowed (HTTP 503)."""

    def __init__(self, message: str) -> None:
        super().__init__("runtime", None, "", message=message)


class Refused(ParameterError):
    """The runtime answered a command with a refusal (``ok`` false): its error text, and the HTTP status
    the console answers with (:func:`refusal_status`). ``answer`` is the runtime's whole answer."""

    def __init__(self, answer: dict) -> None:
        self.answer = answer
        self.status = refusal_status(answer)
        text = answer.get("error")
        text = text if isinstance(text, str) and text else "refused by the runtime"
        super().__init__(str(answer.get("parameter") or "cmd"), answer.get("value"), str(answer.get("limit") or text))
        self.args = (text[:300],)

    def __str__(self) -> str:
        return str(self.args[0])


def refusal_status(answer: dict) -> int:
    """The HTTP status of a runtime's refusal: 403 for a role it does not allow (``parameter`` "role"),
    422 for a value it refuses (a set-point out of range), 409 for the rest (the state machine: START or
    HOME while latched, a command the state ignores)."""
    p = answer.get("parameter")
    if p == "role":
        return 403
    if p in SETPOINT_FIELDS or p == "message":
        return 422
    return 409


def _refused(answer: dict) -> bool:
    return answer.get("ok") is False or ("ok" not in answer and "error" in answer)


class _Waiter:
    """One request's slot for its answer: an event for a blocking caller, and an optional callback (run
    on the receiver thread) for the asyncio side and the poller."""

    __slots__ = ("event", "answer", "callback", "t")

    def __init__(self, callback=None) -> None:
        self.event = threading.Event()
        self.answer: dict | None = None
        self.callback = callback
        self.t = time.monotonic()


def _resolve(fut: "asyncio.Future", answer: dict) -> None:
    if not fut.done():
        fut.set_result(answer)


class RuntimeSource(Source):
    """A ``helideck run`` through its control port (``runtime.control_port``; signed datagrams,
    :mod:`helideck.io.control_msg`).

    ``key``: the runtime's ``runtime.control_key_file`` (a path, read with
    :func:`~helideck.io.control_msg.load_key`, which wants mode 0600) or the key's bytes. Every request
    is signed by a :class:`~helideck.io.control_msg.ClientSession` whose ``who`` is ``console:<role>``
    and whose role is the web user's (the poller: ``console:poll``, viewer). An answer is verified and
    matched to its request by ``sid`` and ``ctr``; an unsigned or forged datagram, or one that answers
    nothing pending, is dropped (:attr:`ignored` counts them).

    Nothing waits on a socket in a caller's thread: one non-blocking UDP socket, one receiver thread that
    hands each answer to its request, and a poller thread that sends STATUS with telemetry every 50 ms
    without waiting for the previous answer (the runtime's deadman, ``runtime.deadman_s``, hears the
    console at 20 Hz whatever the runtime's latency). :meth:`acommand` is the asyncio side (the server's
    handlers await a future resolved by the receiver); :meth:`command` the blocking one (scripts).
    STOP leaves at once, whatever else is pending, and is re-sent every 0.1 s until acknowledged."""

    kind = "runtime"
    _key_required = True
    poll_s = 0.05
    stop_resend_s = 0.1

    def __init__(self, address: str, key: bytes | str | Path | None = None, *, timeout_s: float = 0.5) -> None:
        host, _, port = str(address).rpartition(":")
        host = host or "127.0.0.1"
        try:
            self.addr = (host, int(port))
            if not 0 < self.addr[1] < 65536:
                raise ValueError
        except ValueError:
            raise ParameterError("--runtime", address, "HOST:PORT of the runtime's control port") from None
        if not (math.isfinite(timeout_s) and 0.01 <= timeout_s <= 30.0):
            raise ParameterError("timeout_s", timeout_s, "within [0.01, 30] s")
        self.timeout_s = float(timeout_s)
        self._key: bytes | None = None
        self._sessions: OrderedDict = OrderedDict()
        if key is not None:
            self._set_key(key)
        elif self._key_required:
            raise _cfg_err("--control-key is needed with --runtime: the runtime's runtime.control_key_file "
                           "(a key file of mode 0600; helideck run creates it)")
        self._latest: dict = {}
        self._info: dict | None = None
        self._events: deque = deque(maxlen=200)
        self._seq = 0
        self._applied_ctr = -1
        self._stop = threading.Event()
        self._lock = threading.Lock()  # what the answers bring: telemetry, events, info
        self._send_lock = threading.Lock()  # sign + send: a session's counters must reach the wire in order
        self._pending: dict = {}  # (sid, ctr) -> _Waiter
        self._sock: socket.socket | None = None
        self._rx: threading.Thread | None = None
        self._th: threading.Thread | None = None
        self._last_answer = -math.inf
        self.ignored = 0  #: datagrams dropped: unsigned, a bad MAC, not JSON, or answering nothing pending

    # ------------------------------------------------------------------------------ the link
    def _set_key(self, key: bytes | str | Path, *, create: bool = False, name: str = "--control-key") -> None:
        from helideck.io.control_msg import load_key

        if isinstance(key, (bytes, bytearray)):
            if len(key) < 16:
                raise _cfg_err(f"{name} is invalid: must be at least 16 bytes of key")
            self._key = bytes(key)
        else:
            self._key = load_key(key, create=create, name=name)
        self._sessions.clear()

    @property
    def connected(self) -> bool:
        """Whether a signed answer came within the last second (or two timeouts)."""
        return time.monotonic() - self._last_answer < max(1.0, 2.0 * self.timeout_s)

    def _link(self) -> socket.socket:
        with self._send_lock:
            if self._sock is None:
                s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
                try:
                    if _is_loopback(self.addr[0]):  # never an implicit bind to every interface
                        s.bind(("127.0.0.1", 0))
                    s.connect(self.addr)  # the kernel then hands us the runtime's datagrams only
                except OSError as exc:
                    s.close()
                    raise _cfg_err(f"--runtime = {self.addr[0]}:{self.addr[1]} is invalid: must be reachable "
                                   f"({exc.strerror or exc})") from None
                s.setblocking(False)
                self._sock = s
                self._rx = threading.Thread(target=self._receive, args=(s,), name="console-runtime-rx", daemon=True)
                self._rx.start()
            return self._sock

    def _session(self, who: str, role: str):
        from helideck.io.control_msg import ClientSession

        k = (who, role)
        s = self._sessions.get(k)
        if s is None:
            s = self._sessions[k] = ClientSession(self._key, who, role)
            while len(self._sessions) > 32:
                self._sessions.popitem(last=False)
        self._sessions.move_to_end(k)
        return s

    def _post(self, cmd: str, fields: dict, role: str, who: str | None = None, callback=None):
        """Sign and send one request; ``(key, waiter)``. Never blocks: a full socket buffer or an ICMP
        error is a request that gets no answer. The waiter is registered before the datagram leaves."""
        if self._key is None:
            raise _cfg_err("the console has no control key for the runtime (--control-key)")
        who = who or f"console:{role}"
        sock = self._link()
        w = _Waiter(callback)
        with self._send_lock:
            s = self._session(who, role)
            data = s.message(cmd, **fields)
            key = (s.sid, s.ctr)
            self._pending[key] = w
            try:
                sock.send(data)
            except OSError as exc:  # BlockingIOError; ECONNREFUSED while nothing listens yet
                log.debug("runtime %s:%s: %s not sent (%s)", self.addr[0], self.addr[1], cmd, exc)
        return key, w

    def _receive(self, sock: socket.socket) -> None:
        import select

        t_sweep = time.monotonic()
        while not self._stop.is_set():
            if time.monotonic() - t_sweep > 1.0:
                self._sweep()
                t_sweep = time.monotonic()
            try:
                ready, _, _ = select.select([sock], [], [], 0.2)
            except (OSError, ValueError):  # closed under us
                return
            if not ready:
                continue
            for _ in range(64):
                try:
                    data = sock.recv(65536)  # whole: a cut datagram fails its MAC, whatever verify's bound
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # ECONNREFUSED (an ICMP error for an earlier datagram), or closed
                    break
                self._dispatch(data)

    def _dispatch(self, data: bytes) -> None:
        from helideck.io.control_msg import MAX_ANSWER, verify

        try:
            ans = json.loads(verify(self._key, data, max_body=MAX_ANSWER).decode("utf-8"))
        except (ValueError, RecursionError, UnicodeDecodeError):  # AuthError is a ValueError
            self.ignored += 1
            return
        sid, ctr = (ans.get("sid"), ans.get("ctr")) if isinstance(ans, dict) else (None, None)
        w = None
        if isinstance(sid, str) and isinstance(ctr, int) and not isinstance(ctr, bool):
            w = self._pending.pop((sid, ctr), None)
        if w is None:
            self.ignored += 1
            return
        self._last_answer = time.monotonic()
        w.answer = ans
        w.event.set()
        if w.callback is not None:
            try:
                w.callback(ans)
            except Exception as exc:  # noqa: BLE001 - the receiver outlives a bad answer
                log.warning("runtime answer not taken: %s", exc)

    def _sweep(self, age_s: float = 5.0) -> None:
        """Forget the requests never answered (a dropped datagram) after ``age_s`` (or two timeouts)."""
        now = time.monotonic()
        for k, w in list(self._pending.items()):
            if now - w.t > max(age_s, 2.0 * self.timeout_s):
                self._pending.pop(k, None)

    def _ask(self, cmd: str, *, role: str = "viewer", who: str | None = None, timeout_s: float | None = None,
             **fields) -> dict | None:
        """One request and its answer (blocking: not for the event loop), or None."""
        key, w = self._post(cmd, fields, role, who)
        if not w.event.wait(self.timeout_s if timeout_s is None else timeout_s):
            self._pending.pop(key, None)
            return None
        return w.answer

    async def _aask(self, cmd: str, fields: dict, *, role: str, who: str | None, timeout_s: float,
                    resend_s: float | None = None) -> dict | None:
        """One request's answer awaited on the event loop (a future the receiver resolves), or None; with
        ``resend_s``, re-sent (a new counter) every ``resend_s`` until answered."""
        loop = asyncio.get_running_loop()
        fut = loop.create_future()

        def done(ans: dict) -> None:
            try:
                loop.call_soon_threadsafe(_resolve, fut, ans)
            except RuntimeError:  # the loop has closed
                pass

        deadline = loop.time() + timeout_s
        keys = []
        try:
            while True:
                keys.append(self._post(cmd, fields, role, who, callback=done)[0])
                left = deadline - loop.time()
                if left <= 0:
                    return None
                try:
                    return await asyncio.wait_for(asyncio.shield(fut), left if resend_s is None else min(resend_s, left))
                except asyncio.TimeoutError:
                    if resend_s is None or loop.time() >= deadline:
                        return None
        finally:
            for k in keys:
                self._pending.pop(k, None)

    # ------------------------------------------------------------------------------ the source
    def start(self) -> None:
        r = self._ask("STATUS", who="console:poll", telemetry=True, info=True, since=0)
        if r is None or "info" not in r:
            raise _cfg_err(f"--runtime = {self.addr[0]}:{self.addr[1]} is invalid: must be a running runtime's "
                           f"control port with this --control-key (no signed answer within {self.timeout_s:g} s)")
        self._take(r)
        self._th = threading.Thread(target=self._poll, name="console-runtime-poll", daemon=True)
        self._th.start()

    def _poll(self) -> None:
        while not self._stop.wait(self.poll_s):
            try:
                self._post("STATUS", {"telemetry": True, "since": self._seq}, "viewer", "console:poll", self._take)
            except ConfigError as exc:
                log.warning("runtime poll: %s", exc)

    def _take(self, r: dict) -> None:
        with self._lock:
            ctr = r.get("ctr") if isinstance(r.get("ctr"), int) else -1
            if isinstance(r.get("info"), dict):
                self._info = r["info"]
            if isinstance(r.get("telemetry"), dict) and ctr > self._applied_ctr:  # a late answer is not news
                self._latest = r["telemetry"]
                self._applied_ctr = ctr
            for e in r.get("events") or []:
                if isinstance(e, dict) and isinstance(e.get("seq"), int) and e["seq"] > self._seq:
                    self._events.append(e)
                    self._seq = e["seq"]

    def stop(self) -> None:
        self._stop.set()
        for th in (self._th, self._rx):
            if th is not None:
                th.join(2.0)
        if self._sock is not None:
            self._sock.close()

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

    @staticmethod
    def _check(cmd: Any, args: dict) -> tuple[str, dict]:
        """The command's name and fields, validated (:func:`helideck.io.control_msg.validate_command`) before
        anything is sent: a :class:`ParameterError` names the field, its value and the rule."""
        from helideck.io.control_msg import validate_command

        c = cmd.upper() if isinstance(cmd, str) and len(cmd) <= 16 else cmd
        if c not in COMMANDS:
            raise ParameterError("cmd", str(cmd)[:64], "one of " + ", ".join(COMMANDS))
        auth = sorted(set(args) & {"who", "role", "sid", "ctr", "t"})
        if auth:
            raise ParameterError(auth[0], "<given>", "set by the console, not by a request")
        validate_command(dict(args, cmd=c))
        return c, dict(args)

    async def acommand(self, cmd: str, *, role: str | None = None, who: str | None = None,
                       timeout_s: float | None = None, **args) -> dict:
        c, fields = self._check(cmd, args)
        role = role or ROLE_OF_COMMAND[c]
        t = self.timeout_s if timeout_s is None else float(timeout_s)
        ans = await self._aask(c, fields, role=role, who=who, timeout_s=t,
                               resend_s=self.stop_resend_s if c == "STOP" else None)
        if ans is None:
            raise RuntimeUnavailable(f"runtime at {self.addr[0]}:{self.addr[1]} did not answer {c} within {t:g} s")
        if _refused(ans):
            raise Refused(ans)
        return ans

    def command(self, cmd: str, *, role: str | None = None, who: str | None = None, timeout_s: float | None = None,
                **args) -> dict:
        """The blocking :meth:`acommand` (never on the event loop): the runtime's answer, :class:`Refused`
        when it refuses, :class:`RuntimeUnavailable` without an answer."""
        c, fields = self._check(cmd, args)
        role = role or ROLE_OF_COMMAND[c]
        t = self.timeout_s if timeout_s is None else float(timeout_s)
        ans = self._ask(c, role=role, who=who, timeout_s=t, **fields)
        if ans is None:
            raise RuntimeUnavailable(f"runtime at {self.addr[0]}:{self.addr[1]} did not answer {c} within {t:g} s")
        if _refused(ans):
            raise Refused(ans)
        return ans


class SimulateSource(RuntimeSource):
    """A live simulation, run as the hardware would be: three processes on 127.0.0.1 -- ``helideck
    sim-drives --scenario`` (the scenario's actuators and platform under the drives' position loop,
    Modbus TCP), ``helideck sim-mru --scenario`` (the scenario's ship motion as the MRU sees it, UDP)
    and ``helideck run`` (the control runtime, unchanged) -- and the console talks to the runtime through
    its control port, as :class:`RuntimeSource` does. Separate processes: the simulated drives, the
    runtime's loop and the web server do not share one interpreter's lock. The runtime homes itself,
    then waits for the operator: START compensates, SETPOINT moves to the engineer's target.

    The control port's key is ``folder/control.key`` (created with mode 0600 at :meth:`start` when
    missing, else read: it must still be 0600), named in the runtime's configuration
    (``runtime.control_key_file``, absolute) with ``runtime.deadman_s``."""

    kind = "simulate"
    _key_required = False  # the key is the simulation's own, made at start()

    def __init__(self, scenario: str = "default", *, duration_s: float = 1800.0, rate_hz: float = 50.0,
                 folder: str | Path = "out/console", record: bool = True, auto_home: bool = True,
                 deadman_s: float = 2.0) -> None:
        from helideck.io.runtime import _scenario, runtime_config_from_mapping

        _scenario(scenario)  # a bad scenario is refused here, before any process starts
        if not (math.isfinite(duration_s) and 1.0 <= duration_s <= 86400.0):
            raise ParameterError("--duration", duration_s, "within [1, 86400] s")
        self.scenario = scenario
        self.folder = Path(folder)
        self.key_file = self.folder.resolve() / "control.key"
        self.duration_s = float(duration_s)
        self.ports = {"mru": _free_port(socket.SOCK_DGRAM), "drives": _free_port(socket.SOCK_STREAM),
                      "control": _free_port(socket.SOCK_DGRAM)}
        self.config = {"runtime": {"rate_hz": float(rate_hz), "scenario": scenario,
                                   "commands": ["HOME"] if auto_home else [], "control_port": self.ports["control"],
                                   "control_key_file": str(self.key_file), "deadman_s": float(deadman_s),
                                   "duration_s": self.duration_s + 10.0,
                                   # the loop watchdog sized like the drives' link below, for the same shared
                                   # machine: 0.5 s of consecutive late ticks, one tick of half the watchdog, or
                                   # half the periods of 10 s later than 1.5 T
                                   "max_overruns": max(6, int(round(0.5 * float(rate_hz)))), "max_tick_ms": 500.0,
                                   "max_late_fraction": 0.5},
                       "mru": {"url": f"udp://127.0.0.1:{self.ports['mru']}"},
                       # a simulation on a shared machine (the browser beside it): a drive may miss a few
                       # exchanges before its link counts as lost; the simulated drives' watchdog stays on
                       "drives": {"url": f"modbus://127.0.0.1:{self.ports['drives']}", "watchdog_ms": 1000,
                                  "timeout_ms": 100.0, "max_missed": 5},
                       "record": {"folder": str(self.folder / "rec"), "enabled": bool(record)}}
        runtime_config_from_mapping(self.config, origin="console --simulate")  # validated before anything runs
        self._heli = _helicopter(_scenario(scenario))  # once, here: it prepares the scenario (seconds)
        self.procs: dict = {}
        super().__init__(f"127.0.0.1:{self.ports['control']}", None, timeout_s=0.5)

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
        self._set_key(self.key_file, create=True, name="runtime.control_key_file")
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
            r = self._ask("STATUS", who="console:poll", telemetry=True, info=True, since=0)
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
            r = self._ask("STATUS", who="console:poll")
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

    async def acommand(self, cmd: str, **args) -> dict:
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


def tls_context(cert: str | Path | None, key: str | Path | None) -> ssl.SSLContext | None:
    """The server's TLS context from a PEM certificate (chain) and its unencrypted private key, or None
    when neither is given; a :class:`ConfigError` naming the option otherwise (one given without the
    other, a missing file, not PEM, a key that does not match the certificate, an encrypted key)."""
    if cert is None and key is None:
        return None
    if cert is None or key is None:
        raise _cfg_err("--tls-cert and --tls-key go together: give both (a PEM certificate and its private key)")
    for name, p in (("--tls-cert", cert), ("--tls-key", key)):
        if not Path(p).is_file():
            raise _cfg_err(f"{name} = {str(p)!r} is invalid: must be a readable PEM file")

    def no_password():
        raise _cfg_err(f"--tls-key = {str(key)!r} is invalid: must be an unencrypted private key (no passphrase "
                       "prompt in a server)")

    ctx = ssl.create_default_context(ssl.Purpose.CLIENT_AUTH)
    ctx.minimum_version = ssl.TLSVersion.TLSv1_2
    try:
        ctx.load_cert_chain(str(cert), str(key), password=no_password)
    except ssl.SSLError as exc:
        why = f" ({exc.reason.replace('_', ' ').lower()})" if exc.reason else ""
        raise _cfg_err(f"--tls-cert = {str(cert)!r} with --tls-key = {str(key)!r} is invalid: must be a PEM "
                       f"certificate and its matching private key{why}") from None
    except OSError as exc:
        raise _cfg_err(f"--tls-cert = {str(cert)!r} is invalid: must be readable ({exc.strerror or exc})") from None
    return ctx


class ConsoleServer:
    """The aiohttp application of docs/console.md around a :class:`Source`.

    ``host`` must be a loopback address unless ``allow_remote``; a remote bind also needs ``tokens``
    given (not generated), and ``allow_remote`` needs TLS (``tls_cert`` and ``tls_key``, PEM files; on
    loopback TLS is optional). With TLS every response carries ``Strict-Transport-Security``.
    :meth:`serve_in_thread` runs it on a loop of its own (tests, the CLI)."""

    hold_every_s = 0.2  #: a lease's end: HOLD re-sent this often ...
    hold_for_s = 10.0  #: ... for this long, until the runtime acknowledges it

    def __init__(self, source: Source, tokens: Tokens, *, host: str = "127.0.0.1", port: int = 8765,
                 allow_remote: bool = False, tokens_given: bool = True, lease_ttl_s: float = 3.0,
                 telemetry_hz: float = 20.0, limit_set: str = "cap437", tls_cert: str | Path | None = None,
                 tls_key: str | Path | None = None) -> None:
        self.ssl = tls_context(tls_cert, tls_key)
        self._check_bind(host, allow_remote, tokens_given, self.ssl is not None)
        if not (0 <= int(port) < 65536):
            raise ParameterError("--port", port, "within 0..65535")
        if not (0.5 <= lease_ttl_s <= 60.0):
            raise ParameterError("lease_ttl_s", lease_ttl_s, "within [0.5, 60] s")
        self.source, self.tokens = source, tokens
        self.host, self.port = host, int(port)
        self.scheme = "https" if self.ssl is not None else "http"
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
        self._holds: set = set()
        self.lease_events: deque = deque(maxlen=100)
        self.bad_messages = 0  #: websocket messages refused by parse_client_message

    # ------------------------------------------------------------------------------ checks
    @staticmethod
    def _check_bind(host: str, allow_remote: bool, tokens_given: bool, tls: bool = False) -> None:
        if not _is_loopback(host) and not allow_remote:
            raise _cfg_err(f"--host = {host!r} is invalid: must be a loopback address (127.0.0.1, ::1, localhost) "
                              "unless --allow-remote is given")
        if not _is_loopback(host) and not tokens_given:
            raise _cfg_err(f"--host = {host!r} with --allow-remote is invalid: must come with --tokens FILE "
                              "(no remote console without authentication set up by its owner)")
        if allow_remote and not tls:
            raise _cfg_err("--allow-remote is invalid without TLS: must come with --tls-cert FILE and --tls-key FILE "
                           "(tokens and commands must not cross a network in clear)")

    def _allowed_hosts(self) -> set[str]:
        p = self.port
        names = {self.host, "127.0.0.1", "localhost", "[::1]"} if _is_loopback(self.host) else {self.host}
        return {f"{n}:{p}" for n in names} | ({f"[{self.host}]:{p}"} if ":" in self.host else set())

    def _origin_ok(self, request) -> bool:
        origin = request.headers.get("Origin")
        if origin is None:  # not a browser's cross-site request (curl, the tests' clients)
            return True
        return origin in {f"{self.scheme}://{h}" for h in self._allowed_hosts()}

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
                return await handler(request)
            except web.HTTPException as exc:
                if exc.status == 413:
                    return _err(413, "request body too large", limit=MAX_BODY)
                raise

        async def headers(request, resp):  # every response: errors, static files, the websocket's upgrade
            resp.headers.setdefault("X-Content-Type-Options", "nosniff")
            resp.headers.setdefault("X-Frame-Options", "DENY")
            resp.headers.setdefault("Referrer-Policy", "no-referrer")
            resp.headers.setdefault("Content-Security-Policy",
                                    "default-src 'self'; connect-src 'self'; img-src 'self' data:; "
                                    "style-src 'self' 'unsafe-inline'; frame-ancestors 'none'")
            if self.ssl is not None:
                resp.headers["Strict-Transport-Security"] = HSTS

        app = web.Application(middlewares=[guard], client_max_size=MAX_BODY)
        app.on_response_prepare.append(headers)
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
        """The JSON object of a request (:func:`parse_client_message`), or an error response: 413 over
        4 KiB, 422 for the rest (not JSON, not an object, too deep, unknown or missing fields)."""
        from aiohttp import web

        try:
            raw = await request.read()
        except web.HTTPRequestEntityTooLarge:
            return None, _err(413, "request body too large", limit=MAX_BODY)
        if len(raw) > MAX_BODY:
            return None, _err(413, "request body too large", limit=MAX_BODY)
        if not raw.strip():
            data: dict = {}
        else:
            try:
                data = parse_client_message(raw, allow_constants=True)
            except ValueError as exc:
                return None, _err(422, f"the body must be a JSON object (UTF-8): {exc}", parameter="body")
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
        """The lease ends (expired, released, its websocket closed): HOLD if the platform moves under
        control, sent again every :attr:`hold_every_s` until the runtime acknowledges it (at most
        :attr:`hold_for_s`), each unanswered try logged. Called on the event loop."""
        if not self.lease.held:
            return
        role = self.lease.role
        self.lease.release()
        state = self.source.frame().get("state")
        ev = {"t": time.monotonic(), "why": why, "role": role, "hold": False, "state": state, "tries": 0}
        self.lease_events.append(ev)
        if self.source.controllable and state in MOVING:
            task = asyncio.ensure_future(self._hold(ev, role, why))
            self._holds.add(task)
            task.add_done_callback(self._holds.discard)
        else:
            log.info("control lease of the %s ended: %s", role, why)

    async def _hold(self, ev: dict, role: str, why: str) -> None:
        loop = asyncio.get_running_loop()
        t0 = loop.time()
        while True:
            ev["tries"] += 1
            try:
                ans = await self.source.acommand("HOLD", role=role, timeout_s=self.hold_every_s)
            except Refused as exc:  # answered: the state took no hold (a stop came first, ...)
                ev["refused"] = str(exc)
                log.warning("control lease of the %s ended (%s): the runtime refused HOLD: %s", role, why, exc)
                return
            except ConfigError as exc:  # no answer: again
                log.warning("control lease of the %s ended (%s): HOLD try %d not acknowledged: %s", role, why,
                            ev["tries"], exc)
            except (ParameterError, NotControllable) as exc:
                ev["refused"] = str(exc)
                log.warning("control lease of the %s ended (%s): HOLD refused: %s", role, why, exc)
                return
            else:
                ev["hold"] = True
                ev["answer_state"] = ans.get("state")
                log.info("control lease of the %s ended: %s; HOLD acknowledged (try %d)", role, why, ev["tries"])
                return
            t_next = t0 + ev["tries"] * self.hold_every_s
            if t_next - t0 >= self.hold_for_s:
                ev["gave_up"] = True
                log.error("control lease of the %s ended (%s): HOLD never acknowledged in %d tries over %g s", role,
                          why, ev["tries"], self.hold_for_s)
                return
            await asyncio.sleep(max(0.0, t_next - loop.time()))

    def _frame(self, request_role: str | None = None, client: str | None = None) -> dict:
        f = self.source.frame()
        f = dict(f, type="telemetry", source=self.source.kind, limits=self.limits.result,
                 lease={"held": self.lease.held, "role": self.lease.role,
                        "mine": bool(client) and self.lease.held and self.lease.client == client,
                        "ttl_s": self.lease.ttl_s})
        return f

    async def _send(self, cmd: str, role: str, **args):
        """A checked command to the source, awaited without blocking the loop: 200 with the runtime's
        state; 400 (a field fails the command schema: its name, value and rule); 403, 409 or 422 (the
        runtime refused: its error text; :func:`refusal_status`); 503 (no answer)."""
        from aiohttp import web

        try:
            ans = await self.source.acommand(cmd, role=role, **args)
        except NotControllable:
            return _err(409, f"a {self.source.kind} takes no commands", parameter="source", value=self.source.kind)
        except Refused as exc:
            a = exc.answer
            return _err(exc.status, str(exc), parameter=_safe(a.get("parameter")), value=_safe(a.get("value")),
                        limit=_safe(a.get("limit")), state=_safe(a.get("state")))
        except ConfigError as exc:  # before ParameterError, its base class
            return _err(503, str(exc))
        except ParameterError as exc:
            return _err(400, str(exc), parameter=exc.name, value=_safe(exc.value), limit=exc.limit)
        return web.json_response({"accepted": True, "state": _safe(ans.get("state"))})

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
        role, e = self._need(request, "operator")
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
        return await self._send(cmd.upper(), role)

    async def _api_setpoint(self, request):
        from helideck.io.control_msg import validate_command

        role, e = self._need(request, "engineer")
        if e:
            return e
        fields = set(SETPOINT_FIELDS)
        data, e = await self._body(request, fields | {"lease"}, fields | {"lease"})
        if e:
            return e
        target = {k: data[k] for k in SETPOINT_FIELDS}
        try:  # the schema (types, finite, bounded) before anything is forwarded; the ranges are the runtime's
            validate_command(dict(target, cmd="SETPOINT"))
        except ParameterError as exc:
            return _err(400, str(exc), parameter=exc.name, value=_safe(exc.value), limit=exc.limit)
        e = self._lease_error(data)
        if e:
            return e
        return await self._send("SETPOINT", role, **target)

    async def _api_stop(self, request):
        """STOP: any role (anyone who can see the deck can stop it), no lease; a token is still needed."""
        role, e = self._need(request, "viewer")
        if e:
            return e
        data, e = await self._body(request, set())
        if e:
            return e
        if not self.source.controllable:
            return _err(409, f"a {self.source.kind} takes no commands", parameter="source", value=self.source.kind)
        log.warning("STOP requested by a %s", role)
        return await self._send("STOP", role)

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
                m = parse_client_message(msg.data)
                if m.get("type") == "auth":
                    role = self.tokens.role_of(m.get("token"))
            except ValueError:
                self.bad_messages += 1
        if role is None:
            if not ws.closed:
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
                        d = parse_client_message(m.data)
                    except ValueError:
                        self.bad_messages += 1
                        continue
                    if d.get("type") == "heartbeat" and RANK[role] >= 1:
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
        site = web.TCPSite(self._runner, self.host, self.port, reuse_address=True, ssl_context=self.ssl)
        await site.start()
        if self.port == 0:
            self.port = site._server.sockets[0].getsockname()[1]
        host = f"[{self.host}]" if ":" in self.host else self.host
        self.url = f"{self.scheme}://{host}:{self.port}/"
        self._tasks.append(asyncio.ensure_future(self._tick()))
        return self.url

    async def close(self) -> None:
        for t in self._tasks:
            t.cancel()
        for ws in list(self._clients.values()):
            await ws.close()
        if self.lease.held:
            self._end_lease("the console stopped")
        if self._holds:  # a lease that ended last: its HOLD gets its tries, within bounds
            await asyncio.wait(list(self._holds), timeout=self.hold_for_s)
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
            self._thread.join(self.hold_for_s + 10.0)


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
