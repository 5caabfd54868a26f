"""The runtime's control messages (issue 15): one validated schema, one parser, HMAC authentication.

Every command the runtime accepts (``helideck run``'s control port, the console's forwarding, the
in-process :meth:`helideck.io.runtime.Runtime.command`) goes through :func:`validate_command`: a strict
pydantic schema per command (types, finite values, bounded sizes, no unknown keys). A message that does
not validate is refused with the parameter, its value and the rule, and changes nothing.

**Authentication on the wire.** A datagram is::

    b"HDK1" || HMAC-SHA256(key, b"HDK1" || body) || body        (body: UTF-8 JSON, <= MAX_BODY bytes)

The key is 32 random bytes, hex, in a file readable by the runtime's user alone (:func:`load_key`
refuses a file whose mode lets group or others read it, as ssh does with a private key;
:func:`create_key` writes one with mode 0600). The MAC is checked (constant time) **before** the body
is parsed: an unauthenticated sender never reaches the JSON parser, whatever it sends. The body
carries ``who`` (the person or program, e.g. ``"console:alice"``), ``role`` (viewer, operator,
engineer: what the key holder vouches for; the runtime enforces :data:`ROLE_OF_COMMAND`), a session id
``sid`` (random per client), a counter ``ctr`` strictly increasing within a session, and the sender's
wall time ``t``. :class:`ReplayGuard` refuses a message whose time is off by more than ``window_s``
or whose counter is not above the last one of its session: a captured datagram cannot be replayed.
The runtime's answers are signed the same way, so a client knows an answer is the runtime's.

Why hand-written and not a library: the standard library's :mod:`hmac` is the primitive; a datagram
protocol with a replay counter is a dozen lines, whereas DTLS or a Unix-socket credential scheme
would tie the port to one transport and add a dependency the loop would have to poll.
"""

from __future__ import annotations

import hashlib
import hmac
import json
import math
import os
import re
import secrets
import stat
import time
from collections import OrderedDict
from pathlib import Path
from typing import Annotated, Any, Literal, Union

from pydantic import BaseModel, ConfigDict, Field, StrictBool, StrictFloat, StrictInt, TypeAdapter, ValidationError

from helideck.errors import ConfigError, ParameterError

__all__ = ["MAGIC", "MAX_BODY", "MAX_ANSWER", "MAX_DATAGRAM", "ROLES", "ROLE_OF_COMMAND", "AuthError", "validate_command",
           "role_allows", "sign", "verify", "load_key", "create_key", "ReplayGuard", "ClientSession", "parse_body"]

MAGIC = b"HDK1"
_MAC_N = 32
MAX_BODY = 2048  #: bytes of a request's JSON body: every valid command fits in a few hundred
MAX_ANSWER = 60000  #: bytes of an answer's body (a STATUS with telemetry, events and info; one UDP datagram)
MAX_DATAGRAM = len(MAGIC) + _MAC_N + MAX_BODY
ROLES = ("viewer", "operator", "engineer")
_RANK = {r: i for i, r in enumerate(ROLES)}
#: the least role each command needs. STOP: anyone who can see the deck can stop it
#: (REFERENCES.md section 6, ISO 13850); STATUS only reads
ROLE_OF_COMMAND = {"STATUS": "viewer", "STOP": "viewer", "HOLD": "operator", "HOME": "operator", "START": "operator",
                   "RESET": "operator", "SETPOINT": "engineer"}
_NAME = re.compile(r"^[A-Za-z0-9_.:@+\-]{1,64}$")
_BIG = 1e6  # |value| bound of any number in a command (SI): far above any real set-point, far below overflow


class AuthError(ParameterError):
    """A datagram that is not authentic (bad size, magic, MAC, stale time, replayed counter)."""


# --------------------------------------------------------------------------------------------- schema
_Num = Annotated[Union[StrictInt, StrictFloat], Field(ge=-_BIG, le=_BIG, allow_inf_nan=False)]
_Who = Annotated[str, Field(min_length=1, max_length=64, pattern=_NAME.pattern)]


class _Msg(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False, strict=True)


class _Auth(_Msg):
    """What every authenticated message carries (absent for in-process commands)."""

    who: _Who | None = None
    role: Literal["viewer", "operator", "engineer"] | None = None
    sid: Annotated[str, Field(min_length=8, max_length=32, pattern=r"^[0-9a-f]+$")] | None = None
    ctr: Annotated[int, Field(ge=0, le=2 ** 53)] | None = None
    t: Annotated[float, Field(ge=0.0, le=1e11)] | None = None


class Plain(_Auth):
    cmd: Literal["HOME", "START", "STOP", "RESET", "HOLD"]


class Status(_Auth):
    cmd: Literal["STATUS"]
    telemetry: StrictBool = False
    info: StrictBool = False
    since: Annotated[int, Field(ge=0, le=2 ** 53)] = 0


class Setpoint(_Auth):
    cmd: Literal["SETPOINT"]
    alpha_rad: _Num
    beta_rad: _Num
    z_m: _Num
    duration_s: _Num


_Command = Annotated[Union[Plain, Status, Setpoint], Field(discriminator="cmd")]
_ADAPTER = TypeAdapter(_Command)


def _error(exc: ValidationError) -> ParameterError:
    e = exc.errors(include_url=False)[0]
    loc = ".".join(str(p) for p in e["loc"] if p not in ("Plain", "Status", "Setpoint")) or "message"
    for k in ("HOME", "START", "STOP", "RESET", "HOLD", "STATUS", "SETPOINT"):
        loc = loc.removeprefix(k + ".")
    v = e.get("input")
    if loc.endswith((".int", ".float")):  # a number field (int | float): one rule, said once
        return ParameterError(loc.rsplit(".", 1)[0], _short(v), f"a finite number within +-{_BIG:g} (not a boolean)")
    if e["type"] in ("union_tag_invalid", "union_tag_not_found"):
        return ParameterError("cmd", _short(v.get("cmd") if isinstance(v, dict) else v),
                              "one of " + ", ".join(ROLE_OF_COMMAND))
    if e["type"] == "extra_forbidden":
        return ParameterError(loc, _short(v), "a known field of this command (unknown key)")
    return ParameterError(loc, _short(v), e["msg"].removeprefix("Input should be ").removeprefix("Value error, "))


def _short(v: Any) -> Any:
    """A value fit to quote in an error: a huge or deep one is cut (an error must not be the attack)."""
    if isinstance(v, bool) or v is None:
        return v
    if isinstance(v, int):
        return v if abs(v) < 10 ** 18 else f"<integer of {len(str(abs(v))) if abs(v) < 10 ** 4000 else 'over 4000'} digits>"
    if isinstance(v, float):
        return v
    if isinstance(v, str):
        return v if len(v) <= 40 else v[:40] + "..."
    return f"<{type(v).__name__}>"


def validate_command(obj: Any) -> BaseModel:
    """One command as a validated model (:class:`Plain`, :class:`Status` or :class:`Setpoint`), or a
    :class:`ParameterError` naming the field, its value and the rule. ``cmd`` is case-insensitive."""
    if not isinstance(obj, dict):
        raise ParameterError("message", _short(obj), "a JSON object")
    if len(obj) > 16:
        raise ParameterError("message", f"<{len(obj)} keys>", "at most 16 keys")
    c = obj.get("cmd")
    if isinstance(c, str) and len(c) <= 16 and c.isascii():  # ASCII only: 'ſtop'.upper() is 'STOP'
        obj = {**obj, "cmd": c.upper()}
    try:
        return _ADAPTER.validate_python(obj)
    except ValidationError as exc:
        raise _error(exc) from None
    except (RecursionError, OverflowError, ValueError, TypeError) as exc:  # pydantic's own limits
        raise ParameterError("message", type(exc).__name__, "a well-formed command") from None


def parse_body(body: bytes) -> BaseModel:
    """JSON bytes to a validated command; every failure is a :class:`ParameterError` (never another
    exception: a deep nesting or a 4000-digit number is refused, not raised)."""
    if len(body) > MAX_BODY:
        raise ParameterError("message", f"<{len(body)} bytes>", f"at most {MAX_BODY} bytes")
    try:
        obj = json.loads(body.decode("utf-8"), parse_constant=_no_constant)
    except (ValueError, RecursionError, UnicodeDecodeError) as exc:
        raise ParameterError("message", type(exc).__name__, "UTF-8 JSON") from None
    return validate_command(obj)


def _no_constant(name: str):
    raise ValueError(f"{name} is not JSON")


def role_allows(role: str | None, cmd: str) -> bool:
    """Whether ``role`` may send ``cmd`` (:data:`ROLE_OF_COMMAND`)."""
    need = ROLE_OF_COMMAND.get(cmd)
    return need is not None and role in _RANK and _RANK[role] >= _RANK[need]


# ----------------------------------------------------------------------------------------- the wire
def _mac(key: bytes, body: bytes) -> bytes:
    return hmac.new(key, MAGIC + body, hashlib.sha256).digest()


def sign(key: bytes, obj: dict, *, max_body: int = MAX_BODY) -> bytes:
    """The datagram for ``obj`` (compact JSON, NaN refused); ``max_body``: :data:`MAX_BODY` for a
    request, :data:`MAX_ANSWER` for an answer."""
    body = json.dumps(obj, separators=(",", ":"), allow_nan=False).encode("utf-8")
    if len(body) > max_body:
        raise ParameterError("message", f"<{len(body)} bytes>", f"at most {max_body} bytes")
    return MAGIC + _mac(key, body) + body


def verify(key: bytes, datagram: bytes, *, max_body: int = MAX_BODY) -> bytes:
    """The body of an authentic datagram, or :class:`AuthError`. Nothing of the body is parsed here.
    ``max_body`` as :func:`sign` (a client verifying answers passes :data:`MAX_ANSWER`)."""
    limit = len(MAGIC) + _MAC_N + int(max_body)
    if not isinstance(datagram, (bytes, bytearray)) or len(datagram) > limit:
        raise AuthError("datagram", f"<{len(datagram) if hasattr(datagram, '__len__') else '?'} bytes>",
                        f"at most {limit} bytes")
    if len(datagram) < len(MAGIC) + _MAC_N or datagram[:4] != MAGIC:
        raise AuthError("datagram", "<unsigned>", "signed with the control key (HDK1 + HMAC-SHA256)")
    mac, body = bytes(datagram[4:4 + _MAC_N]), bytes(datagram[4 + _MAC_N:])
    if not hmac.compare_digest(mac, _mac(key, body)):
        raise AuthError("datagram", "<bad MAC>", "signed with the control key")
    return body


class ReplayGuard:
    """Per session the last counter; a message is fresh when its wall time is within ``window_s`` of
    ours and its counter is above its session's last. Sessions unseen for ``2 window_s`` are forgotten
    (a replay of theirs is then stale by time); at most ``max_sessions`` are kept (only key holders
    create sessions)."""

    def __init__(self, window_s: float = 30.0, max_sessions: int = 256, wall=None) -> None:
        # ``wall`` None: ``time.time`` looked up at each call (so a test can step the clock)
        self.window_s, self.max_sessions = float(window_s), int(max_sessions)
        self.wall = wall if wall is not None else (lambda: time.time())
        self._last: OrderedDict[str, tuple[int, float]] = OrderedDict()

    def check(self, msg: BaseModel) -> float | None:
        """Raise :class:`AuthError` for a stale or replayed message. Returns ``None``, or for a STOP whose
        time is outside the window, its clock offset [s]: a STOP is obeyed whatever the clocks say (a
        wall-clock step of either host, an NTP correction, must never block a stop; REFERENCES.md
        section 6). Its counter is still checked; a replayed STOP of a forgotten session can only stop
        the deck, the safe direction."""
        now = self.wall()
        if msg.sid is None or msg.ctr is None or msg.t is None or msg.who is None or msg.role is None:
            raise AuthError("message", "<no who/role/sid/ctr/t>", "who, role, sid, ctr and t on the wire")
        skew = None
        if abs(msg.t - now) > self.window_s:
            if getattr(msg, "cmd", None) != "STOP":
                raise AuthError("t", round(msg.t - now, 3),
                                f"within {self.window_s:g} s of the runtime's clock (stale or replayed)")
            skew = float(msg.t - now)
        for sid, (_, seen) in list(self._last.items()):
            if now - seen > 2 * self.window_s:
                del self._last[sid]
        last = self._last.get(msg.sid)
        if last is not None and msg.ctr <= last[0]:
            raise AuthError("ctr", msg.ctr, f"> {last[0]} (replayed)")
        self._last[msg.sid] = (msg.ctr, now)
        self._last.move_to_end(msg.sid)
        while len(self._last) > self.max_sessions:
            self._last.popitem(last=False)
        return skew


class ClientSession:
    """A client's side: ``who`` and ``role``, a fresh session id, the counter; :meth:`message` signs a
    command, :meth:`answer` checks and decodes a signed answer."""

    def __init__(self, key: bytes, who: str, role: str) -> None:
        if not _NAME.match(str(who)):
            raise ParameterError("who", who, "1-64 characters of A-Z a-z 0-9 _ . : @ + -")
        if role not in ROLES:
            raise ParameterError("role", role, "one of " + ", ".join(ROLES))
        self.key, self.who, self.role = key, who, role
        self.sid = secrets.token_hex(8)
        self.ctr = 0

    def message(self, cmd: str, **fields) -> bytes:
        self.ctr += 1
        return sign(self.key, {"cmd": cmd, **fields, "who": self.who, "role": self.role, "sid": self.sid,
                               "ctr": self.ctr, "t": time.time()})

    def answer(self, datagram: bytes) -> dict:
        body = verify(self.key, datagram, max_body=MAX_ANSWER)
        return json.loads(body.decode("utf-8"))


# ---------------------------------------------------------------------------------------- key files
def create_key(path: str | Path) -> Path:
    """A new key file (32 random bytes, hex) with mode 0600; refuses to overwrite one."""
    import tempfile

    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", dir=p.parent)  # mode 0600
    try:
        os.write(fd, (secrets.token_hex(32) + "\n").encode())
        os.fsync(fd)
        os.close(fd)
        os.link(tmp, p)  # appears whole, or not at all; never over an existing key (FileExistsError)
    finally:
        os.unlink(tmp)
    return p


def load_key(path: str | Path, *, create: bool = False, name: str = "runtime.control_key_file") -> bytes:
    """The key in ``path``; :class:`ConfigError` when it is missing (unless ``create``), readable or
    writable by group or others, owned by another user, or not 64 hex digits."""
    p = Path(path)
    if not p.exists():
        if not create:
            raise ConfigError(name, str(p), "an existing key file (helideck run creates one when the control port is on)")
        create_key(p)
    st = os.stat(p)
    if not stat.S_ISREG(st.st_mode):
        raise ConfigError(name, str(p), "a regular file")
    if st.st_mode & 0o077:
        raise ConfigError(name, str(p), f"readable by its owner alone (mode {stat.S_IMODE(st.st_mode):04o}; chmod 600)")
    if hasattr(os, "getuid") and st.st_uid != os.getuid():
        raise ConfigError(name, str(p), "owned by the user that runs helideck")
    text = p.read_text(encoding="ascii", errors="replace").strip()
    if not re.fullmatch(r"[0-9a-fA-F]{64}", text):
        raise ConfigError(name, str(p), "64 hexadecimal digits (32 bytes)")
    return bytes.fromhex(text)


def finite_json(obj: Any) -> Any:
    """``obj`` with non-finite floats as None (answers are strict JSON)."""
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, dict):
        return {k: finite_json(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [finite_json(v) for v in obj]
    return obj
