"""An ASCII serial protocol for a microcontroller that drives three LA23 actuators through H-bridges
(issue 9, part 3): the codec, the host side (:class:`AsciiDriveBus`, the interface of
:class:`helideck.io.drives.DriveBus`), the microcontroller's logic (:class:`La23Mcu`) and a simulated
microcontroller on a pseudo-terminal (:class:`SimLa23`, ``helideck sim-la23``).

The full specification, with timing and the guidance for real firmware, is ``docs/serial_protocols.md``.
In short:

* 115200 baud 8N1; ASCII lines ending ``\\n`` (a ``\\r`` before it is ignored), at most
  :data:`MAX_LINE` bytes before the terminator; every line ends ``*HH``, the XOR of every byte before
  the ``*`` as two upper-case hex digits (NMEA style). Fields are separated by one space; integers are
  decimal (at most 10 digits, ``-`` for negatives, no ``+``).
* Host -> MCU (each valid line is also a heartbeat): ``W <ms>`` watchdog (0..65535, 0 = off),
  ``E <mask>`` enable (0..7), ``P <um1> <um2> <um3>`` closed-loop set-points [um of stroke from the
  fully retracted end], ``U <axis> <mV>`` open-loop voltage (axis 1..3, -24000..24000 mV), ``S`` quick
  stop (latched), ``R`` fault reset, ``Q`` query.
* MCU -> host, exactly one line per command: ``A <status> <pos1> <pos2> <pos3> <vel1> <vel2> <vel3>
  <f1> <f2> <f3>`` (status in hex, :data:`STATUS`; positions [um] from the Hall counts, speeds [um/s],
  per-axis fault codes :data:`FAULT_CODES`) or ``N <code> <text>`` (:data:`NAK`).

Pure functions :func:`encode_command`, :func:`parse_command`, :func:`encode_reply`, :func:`parse_reply`
raise :class:`ProtocolError` (a :class:`~helideck.errors.ParameterError`) for anything malformed and
nothing else, whatever the input.

The microcontroller's watchdog and the hardwired emergency stop, not this software, are the safety
function: the host can only ask.
"""

from __future__ import annotations

import errno
import math
import os
import re
import select
import threading
import time
import tty
from collections import deque
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from helideck.dynamics.actuators import load_actuator_preset
from helideck.dynamics.hbridge import HBridgeAxis, HBridgeSim
from helideck.errors import ParameterError, check_positive
from helideck.io.drives import DriveState

__all__ = [
    "BAUDRATE", "MAX_LINE", "N_AXES", "MV_MAX", "STATUS", "STATUS_AXIS_ENABLED_SHIFT", "STATUS_AXIS_TARGET_SHIFT",
    "NAK", "FAULT_CODES", "ProtocolError", "Command", "Ack", "Nak", "checksum", "encode_command",
    "parse_command", "encode_reply", "parse_reply", "La23Mcu", "SimLa23", "AsciiDriveBus",
]

BAUDRATE = 115200
MAX_LINE = 128  #: bytes before the line terminator, ``*HH`` included
N_AXES = 3
MV_MAX = 24000
_INT32 = (-(2 ** 31), 2 ** 31 - 1)

#: Status bits of an ``A`` reply (hex field).
STATUS = {"ENABLED": 0x1, "FAULT": 0x2, "QUICK_STOP": 0x4, "WATCHDOG": 0x8, "TARGET": 0x10, "OPEN_LOOP": 0x20}
STATUS_AXIS_ENABLED_SHIFT = 8  #: bits 8-10: axis 1-3 enabled
STATUS_AXIS_TARGET_SHIFT = 12  #: bits 12-14: axis 1-3 at its closed-loop set-point

#: Refusal codes of an ``N`` reply and their text.
NAK = {1: "checksum", 2: "syntax", 3: "watchdog not set", 4: "out of range", 5: "fault latched",
       6: "quick stop latched", 7: "axis not enabled", 8: "line too long"}
#: Per-axis fault codes of an ``A`` reply (latched until ``R``).
FAULT_CODES = {0: "NONE", 1: "WATCHDOG_EXPIRED", 2: "STALL", 3: "HALL_ERROR", 4: "INJECTED"}

_ARGS = {b"W": ((0, 65535),), b"E": ((0, 7),), b"P": (_INT32, _INT32, _INT32), b"U": ((1, 3), (-MV_MAX, MV_MAX)),
         b"S": (), b"R": (), b"Q": ()}
_INT_RE = re.compile(rb"-?[0-9]{1,10}")
_HEX_RE = re.compile(rb"[0-9A-F]{1,4}")
_HEX2 = frozenset(b"0123456789ABCDEF")
_BODY_RE = re.compile(rb"[\x20-\x29\x2B-\x7E]*")  # printable ASCII except '*'



class ProtocolError(ParameterError):
    """A malformed line of the LA23 ASCII protocol.

    Attributes
    ----------
    code : int
        The refusal code a microcontroller answers it with (:data:`NAK`: 1 checksum, 2 syntax,
        4 out of range, 8 line too long).
    reason : str
        What is wrong.
    """

    def __init__(self, code: int, reason: str, line=b"") -> None:
        self.code = int(code)
        self.reason = reason
        shown = line if isinstance(line, (bytes, bytearray, str)) else type(line).__name__
        if isinstance(shown, (bytes, bytearray)):
            shown = bytes(shown[:60])
        super().__init__("line", shown, f"a valid LA23 ASCII line ({NAK.get(self.code, '?')}: {reason})")


@dataclass(frozen=True)
class Command:
    """A host command: ``op`` one of ``W E P U S R Q``, ``args`` its integers."""

    op: str
    args: tuple[int, ...] = ()


@dataclass(frozen=True)
class Ack:
    """An ``A`` reply: status bits (:data:`STATUS`), per axis position [um], speed [um/s], fault code."""

    status: int
    pos_um: tuple[int, int, int]
    vel_um_s: tuple[int, int, int]
    faults: tuple[int, int, int]


@dataclass(frozen=True)
class Nak:
    """An ``N`` reply: refusal ``code`` (:data:`NAK`) and its ``text``."""

    code: int
    text: str


# ----------------------------------------------------------------------------------------- codec
def checksum(body: bytes | str) -> int:
    """XOR of every byte of ``body`` (the part of a line before ``*``)."""
    b = body.encode("ascii") if isinstance(body, str) else bytes(body)
    c = 0
    for x in b:  # lines are < 128 bytes: a loop is simpler than anything vectorised
        c ^= x
    return c


def _frame(body: bytes) -> bytes:
    if len(body) + 3 > MAX_LINE:
        raise ProtocolError(8, f"{len(body) + 3} bytes > {MAX_LINE}", body)
    return body + b"*%02X\n" % checksum(body)


def _body(line) -> bytes:
    """Check terminator, length, checksum; return the body (bytes before ``*``)."""
    if isinstance(line, str):
        try:
            line = line.encode("ascii")
        except UnicodeEncodeError:
            raise ProtocolError(2, "non-ASCII character", line) from None
    elif isinstance(line, (bytearray, memoryview)):
        line = bytes(line)
    elif not isinstance(line, bytes):
        raise ProtocolError(2, f"a line must be bytes or str, not {type(line).__name__}", line)
    if line.endswith(b"\n"):
        line = line[:-1]
    if line.endswith(b"\r"):
        line = line[:-1]
    if len(line) > MAX_LINE:
        raise ProtocolError(8, f"{len(line)} bytes > {MAX_LINE}", line)
    if len(line) < 3 or line[-3] != 0x2A or not (line[-2] in _HEX2 and line[-1] in _HEX2):
        raise ProtocolError(1, "no *HH checksum at the end", line)
    body = line[:-3]
    if int(line[-2:], 16) != checksum(body):
        raise ProtocolError(1, f"checksum {line[-2:].decode()} != {checksum(body):02X}", line)
    if not _BODY_RE.fullmatch(body):
        raise ProtocolError(2, "a control, non-ASCII or '*' character in the line", line)
    return body


def _int(tok: bytes, lo: int, hi: int, what: str, line: bytes) -> int:
    if not _INT_RE.fullmatch(tok):
        raise ProtocolError(2, f"{what}: {tok[:12]!r} is not a decimal integer", line)
    v = int(tok)
    if not lo <= v <= hi:
        raise ProtocolError(4, f"{what} = {v} not within [{lo}, {hi}]", line)
    return v


def encode_command(op: str | Command, *args: int) -> bytes:
    """The line of a host command, ``b"P 1000 2000 3000*HH\\n"``.

    ``op`` is one of ``W E P U S R Q`` (or a :class:`Command`); ``args`` its integers (ranges as
    :func:`parse_command` checks them). Raises :class:`ProtocolError` for anything else.
    """
    if isinstance(op, Command):
        op, args = op.op, tuple(op.args) + tuple(args)
    if not isinstance(op, str) or op.encode("ascii", "replace") not in _ARGS:
        raise ProtocolError(2, f"unknown command {op!r}")
    spec = _ARGS[op.encode()]
    if len(args) != len(spec):
        raise ProtocolError(2, f"{op} takes {len(spec)} arguments, got {len(args)}")
    toks = [op.encode()]
    for i, (a, (lo, hi)) in enumerate(zip(args, spec)):
        if isinstance(a, bool) or not isinstance(a, (int, np.integer)):
            raise ProtocolError(2, f"{op} argument {i + 1} must be an integer, not {a!r}")
        if not lo <= int(a) <= hi:
            raise ProtocolError(4, f"{op} argument {i + 1} = {int(a)} not within [{lo}, {hi}]")
        toks.append(b"%d" % int(a))
    return _frame(b" ".join(toks))


def parse_command(line: bytes | str) -> Command:
    """Parse one host line (with or without its ``\\n``). Raises :class:`ProtocolError` (with the
    refusal code) for a bad checksum, bad syntax or an argument out of its range."""
    body = _body(line)
    toks = body.split(b" ")
    op = toks[0]
    if op not in _ARGS:
        raise ProtocolError(2, f"unknown command {op[:8]!r}", line)
    spec = _ARGS[op]
    if len(toks) - 1 != len(spec):
        raise ProtocolError(2, f"{op.decode()} takes {len(spec)} arguments, got {len(toks) - 1}", line)
    args = tuple(_int(t, lo, hi, f"{op.decode()} argument {i + 1}", body)
                 for i, (t, (lo, hi)) in enumerate(zip(toks[1:], spec)))
    return Command(op.decode(), args)


def encode_reply(reply: Ack | Nak) -> bytes:
    """The line of an MCU reply. Raises :class:`ProtocolError` for fields out of range."""
    if isinstance(reply, Ack):
        st = reply.status
        if isinstance(st, bool) or not isinstance(st, (int, np.integer)) or not 0 <= st <= 0xFFFF:
            raise ProtocolError(4, f"status {st!r} not within [0, 0xFFFF]")
        vals = []
        for name, group, (lo, hi) in (("pos_um", reply.pos_um, _INT32), ("vel_um_s", reply.vel_um_s, _INT32),
                                      ("faults", reply.faults, (0, 255))):
            if len(group) != N_AXES:
                raise ProtocolError(2, f"{name} needs {N_AXES} values, got {len(group)}")
            for v in group:
                if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or not lo <= v <= hi:
                    raise ProtocolError(4, f"{name} value {v!r} not an integer within [{lo}, {hi}]")
                vals.append(b"%d" % int(v))
        return _frame(b"A %X " % int(st) + b" ".join(vals))
    if isinstance(reply, Nak):
        if isinstance(reply.code, bool) or not isinstance(reply.code, (int, np.integer)) or not 1 <= reply.code <= 99:
            raise ProtocolError(4, f"code {reply.code!r} not within [1, 99]")
        t = reply.text
        if not isinstance(t, str) or not t or t != t.strip() or any(not (0x20 <= ord(c) <= 0x7E) or c == "*" for c in t):
            raise ProtocolError(2, f"text {t!r} must be printable ASCII without '*' or edge spaces")
        return _frame(b"N %d %s" % (int(reply.code), t.encode()))
    raise ProtocolError(2, f"a reply is an Ack or a Nak, not {type(reply).__name__}")


def parse_reply(line: bytes | str) -> Ack | Nak:
    """Parse one MCU line (with or without its ``\\n``). Raises :class:`ProtocolError` for anything malformed."""
    body = _body(line)
    if body.startswith(b"N "):
        parts = body.split(b" ", 2)
        if len(parts) != 3 or not parts[2] or parts[2] != parts[2].strip(b" "):
            raise ProtocolError(2, "N needs a code and a text", line)
        return Nak(_int(parts[1], 1, 99, "N code", body), parts[2].decode("ascii"))
    toks = body.split(b" ")
    if toks[0] != b"A":
        raise ProtocolError(2, f"unknown reply {toks[0][:8]!r}", line)
    if len(toks) != 2 + 3 * N_AXES:
        raise ProtocolError(2, f"A takes {1 + 3 * N_AXES} fields, got {len(toks) - 1}", line)
    if not _HEX_RE.fullmatch(toks[1]):
        raise ProtocolError(2, f"status {toks[1][:8]!r} is not 1-4 upper-case hex digits", line)
    pos = tuple(_int(t, *_INT32, "position", body) for t in toks[2:5])
    vel = tuple(_int(t, *_INT32, "speed", body) for t in toks[5:8])
    flt = tuple(_int(t, 0, 255, "fault code", body) for t in toks[8:11])
    return Ack(int(toks[1], 16), pos, vel, flt)


# ------------------------------------------------------------------------------ microcontroller
class La23Mcu:
    """The microcontroller's logic, independent of the transport: what firmware should do.

    Parameters
    ----------
    plant : HBridgeSim
        The H-bridges and actuators (1 to 3 axes); the MCU sees only their Hall counts.
    kp_V_per_count : float
        Proportional gain of the position loop on the Hall-count error [V/count].
    deadband_counts : int
        The loop applies 0 V (bridge braking) while ``|error| <= deadband_counts``; ``0`` stops inside
        the target count (the Hall quantisation is itself one count wide).
    stall_V, stall_s : float
        An axis driven one way at ``|V| >= stall_V`` without a Hall edge for ``stall_s`` faults ``STALL``
        (a voltage that changes sign restarts the count: a fast alternating test signal is no stall).
    speed_window_s : float
        The speed is estimated from the Hall edges of this window (edge times, as input capture does).
    """

    def __init__(self, plant: HBridgeSim, *, kp_V_per_count: float = 4.0, deadband_counts: int = 0,
                 stall_V: float = 6.0, stall_s: float = 1.0, speed_window_s: float = 0.5, now: float = 0.0) -> None:
        if not isinstance(plant, HBridgeSim) or not 1 <= plant.n_axes <= N_AXES:
            raise ParameterError("plant", plant, f"an HBridgeSim of 1..{N_AXES} axes")
        check_positive("kp_V_per_count", kp_V_per_count)
        if int(deadband_counts) != deadband_counts or deadband_counts < 0:
            raise ParameterError("deadband_counts", deadband_counts, "an integer >= 0")
        check_positive("stall_V", stall_V)
        check_positive("stall_s", stall_s)
        check_positive("speed_window_s", speed_window_s)
        self.plant = plant
        n = plant.n_axes
        self.n = n
        self.kp = float(kp_V_per_count)
        self.deadband = int(deadband_counts)
        self.stall_V, self.stall_s, self.window = float(stall_V), float(stall_s), float(speed_window_s)
        ax = plant.axes
        self.cpm = np.array([a.hall_counts_per_m for a in ax])
        self.v_supply = np.array([a.supply_voltage_V for a in ax])
        self.max_counts = np.array([math.floor(a.actuator.stroke_m * a.hall_counts_per_m) for a in ax])
        self.watchdog_ms = 0
        self.enabled = np.zeros(n, bool)
        self.fault = np.zeros(n, np.int64)
        self.quick_stop = False
        self.watchdog_expired = False
        self.open_loop = np.zeros(n, bool)
        self.u = np.zeros(n)
        self.volts = np.zeros(n)
        self.counts = plant.hall_counts.copy()
        self.setpoint = self.counts.copy()
        self._edges = [deque([(now, int(c))]) for c in self.counts]
        self._stall_t = np.full(n, now)
        self._stall_sign = np.zeros(n, np.int64)
        self._inject = np.zeros(n, bool)
        self.t = now
        self.t_heartbeat = now

    # -- helpers ------------------------------------------------------------------------------
    def _um(self, counts) -> np.ndarray:
        return np.rint(np.asarray(counts) * 1e6 / self.cpm).astype(np.int64)

    def _speed_counts_s(self, now: float) -> np.ndarray:
        v = np.zeros(self.n)
        for i, e in enumerate(self._edges):
            if len(e) < 2:
                continue
            (t0, c0), (t1, c1) = e[0], e[-1]
            if t1 <= t0:
                continue
            est = (c1 - c0) / (t1 - t0)
            # no edge for longer than the last interval: the speed is at most one count over that time
            since = now - t1
            if since > 0 and abs(est) * since > 1.0:
                est = math.copysign(1.0 / since, est)
            v[i] = est
        return v

    def status(self, now: float) -> Ack:
        """The ``A`` reply for the current state."""
        st = 0
        if self.enabled.any():
            st |= STATUS["ENABLED"]
        if (self.fault != 0).any():
            st |= STATUS["FAULT"]
        if self.quick_stop:
            st |= STATUS["QUICK_STOP"]
        if self.watchdog_expired:
            st |= STATUS["WATCHDOG"]
        reached = self.enabled & ~self.open_loop & (np.abs(self.setpoint - self.counts) <= self.deadband)
        closed = self.enabled & ~self.open_loop
        if closed.any() and reached[closed].all():
            st |= STATUS["TARGET"]
        if (self.open_loop & self.enabled).any():
            st |= STATUS["OPEN_LOOP"]
        for i in range(self.n):
            st |= int(self.enabled[i]) << (STATUS_AXIS_ENABLED_SHIFT + i)
            st |= int(reached[i]) << (STATUS_AXIS_TARGET_SHIFT + i)
        pos = [0] * N_AXES
        vel = [0] * N_AXES
        flt = [0] * N_AXES
        um = self._um(self.counts)
        vv = np.rint(self._speed_counts_s(now) * 1e6 / self.cpm).astype(np.int64)
        for i in range(self.n):
            pos[i], vel[i], flt[i] = int(um[i]), int(vv[i]), int(self.fault[i])
        return Ack(st, tuple(pos), tuple(vel), tuple(flt))

    def _stop_all(self) -> None:
        self.enabled[:] = False
        self.open_loop[:] = False
        self.volts[:] = 0.0

    def inject_fault(self, axis: int) -> None:
        """Fault one axis (code ``INJECTED``), as a test hook; it persists through ``R`` until
        :meth:`clear_injected`."""
        self._inject[int(axis)] = True

    def clear_injected(self) -> None:
        self._inject[:] = False

    # -- the host's lines --------------------------------------------------------------------------
    def handle(self, line: bytes, now: float) -> bytes:
        """Answer one received line (its terminator stripped or not): exactly one reply line."""
        try:
            cmd = parse_command(line)
        except ProtocolError as exc:
            return encode_reply(Nak(exc.code, NAK[exc.code]))
        self.t_heartbeat = now  # every well-formed command is a heartbeat
        nak = self._apply(cmd)
        if nak:
            return encode_reply(Nak(nak, NAK[nak]))
        return encode_reply(self.status(now))

    def _apply(self, cmd: Command) -> int:
        op, a = cmd.op, cmd.args
        if op == "Q":
            return 0
        if op == "W":
            if a[0] == 0 and self.enabled.any():
                return 3  # the watchdog cannot be switched off while an axis is enabled
            self.watchdog_ms = a[0]
            return 0
        if op == "S":
            self.quick_stop = True
            self._stop_all()
            return 0
        if op == "R":
            self.quick_stop = False
            self.watchdog_expired = False
            self.fault[:] = np.where(self._inject, 4, 0)
            return 0
        if op == "E":
            mask = a[0]
            if mask >> self.n:
                return 4
            if mask == 0:
                self._stop_all()
                return 0
            if self.watchdog_ms == 0:
                return 3
            if (self.fault != 0).any():
                return 5
            if self.quick_stop:
                return 6
            for i in range(self.n):
                on = bool(mask >> i & 1)
                if on and not self.enabled[i]:
                    self.setpoint[i] = self.counts[i]  # bumpless: hold where it stands until a P
                    self.open_loop[i] = False
                    self._stall_t[i] = self.t
                if not on:
                    self.open_loop[i] = False
                self.enabled[i] = on
            return 0
        if op == "P":
            sp = np.rint(np.asarray(a[:self.n], float) * 1e-6 * self.cpm).astype(np.int64)
            if (np.asarray(a[:self.n]) < 0).any() or (sp > self.max_counts).any():
                return 4
            self.setpoint[:] = sp
            self.open_loop[:] = False
            return 0
        if op == "U":
            i = a[0] - 1
            if i >= self.n:
                return 4
            if self.fault[i] != 0:
                return 5
            if self.quick_stop:
                return 6
            if not self.enabled[i]:
                return 7
            self.open_loop[i] = True
            self.u[i] = float(np.clip(a[1] * 1e-3, -self.v_supply[i], self.v_supply[i]))
            return 0
        return 2  # pragma: no cover - parse_command knows only these

    # -- the control tick ----------------------------------------------------------------------
    def tick(self, now: float) -> None:
        """Run the MCU from its last tick to ``now``: watchdog, faults, the position loop, the plant."""
        dt = now - self.t
        if dt <= 0:
            return
        dt = min(dt, 0.05)  # a stalled host thread does not make the plant jump
        self.t = now
        if self._inject.any():
            for i in np.flatnonzero(self._inject):
                if self.fault[i] == 0:
                    self.fault[i] = 4
        if (self.watchdog_ms > 0 and self.enabled.any() and not self.watchdog_expired
                and now - self.t_heartbeat > self.watchdog_ms * 1e-3):
            self.watchdog_expired = True
            self.fault[:] = np.where(self.fault == 0, 1, self.fault)
        self.enabled &= self.fault == 0
        self.open_loop &= self.enabled
        e = self.setpoint - self.counts
        v_cl = np.clip(self.kp * e, -self.v_supply, self.v_supply)
        v_cl[np.abs(e) <= self.deadband] = 0.0
        v = np.where(self.open_loop, self.u, v_cl)
        v[~self.enabled | self.quick_stop] = 0.0  # bridge braking: the safe state
        self.volts = v
        self.plant.step(v, dt)
        c = self.plant.hall_counts
        for i in range(self.n):
            edge = c[i] != self.counts[i]
            if edge:
                self._edges[i].append((now, int(c[i])))
            while len(self._edges[i]) > 1 and self._edges[i][0][0] < now - self.window:
                self._edges[i].popleft()
            sgn = 1 if v[i] > 0 else -1
            if edge or abs(v[i]) < self.stall_V or sgn != self._stall_sign[i]:
                self._stall_t[i] = now  # the stall clock runs only while driven hard one way without an edge
                self._stall_sign[i] = sgn
            elif now - self._stall_t[i] > self.stall_s and self.fault[i] == 0:
                self.fault[i] = 2
        self.counts = c


# ------------------------------------------------------------------------------ simulated MCU
class SimLa23:
    """A simulated LA23 microcontroller on a pseudo-terminal.

    A background thread reads the host's lines from the pty master and answers each at once, and runs
    :class:`La23Mcu` (with an :class:`HBridgeSim` plant) every ``tick_s`` on the monotonic clock.

    Parameters
    ----------
    axes : int
        Number of actuators, 1..3 (the protocol always carries 3; absent axes read 0).
    axis : HBridgeAxis, optional
        The plant of every axis; default the ``linak-la23`` preset with a 5 kg load on a vertical rod.
    x0_um : sequence of float, optional
        Initial stroke of each axis [um from fully retracted]; default mid-stroke.
    tick_s : float
        MCU loop period [s] (default 1 ms).
    **mcu_kw
        :class:`La23Mcu` options (``kp_V_per_count``, ``deadband_counts``, ``stall_V``, ``stall_s``, ...).
    """

    def __init__(self, axes: int = 3, *, axis: HBridgeAxis | None = None, x0_um: Sequence[float] | None = None,
                 tick_s: float = 1e-3, **mcu_kw) -> None:
        if isinstance(axes, bool) or int(axes) != axes or not 1 <= axes <= N_AXES:
            raise ParameterError("axes", axes, f"an integer in 1..{N_AXES}")
        self.n_axes = int(axes)
        self.axis = axis if axis is not None else HBridgeAxis(load_actuator_preset("linak-la23"))
        if not isinstance(self.axis, HBridgeAxis):
            raise ParameterError("axis", axis, "an HBridgeAxis")
        self.tick_s = check_positive("tick_s", tick_s)
        a = self.axis.actuator
        if x0_um is None:
            x0_um = [0.5 * a.stroke_m * 1e6] * self.n_axes
        x0 = np.asarray(x0_um, float).reshape(-1)
        if x0.shape != (self.n_axes,) or not np.all((x0 >= 0) & (x0 <= a.stroke_m * 1e6)):
            raise ParameterError("x0_um", x0_um, f"{self.n_axes} strokes within [0, {a.stroke_m * 1e6:g}] um")
        self._x0 = np.column_stack([a.length_min_m + x0 * 1e-6, np.zeros(self.n_axes)])
        self._mcu_kw = mcu_kw
        self.mcu = La23Mcu(HBridgeSim([self.axis] * self.n_axes, self._x0), now=time.monotonic(), **mcu_kw)
        self.lock = threading.Lock()
        self._master: int | None = None
        self._slave: int | None = None
        self.path: str | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self.lines_in = 0
        self.error: BaseException | None = None

    def start(self) -> str:
        """Open the pty, start the thread; returns the device path for the host (``/dev/pts/N``)."""
        if self._thread is not None:
            return self.path
        master, slave = os.openpty()
        tty.setraw(slave)  # raw from the first byte (the host's pyserial sets it again when it opens)
        os.set_blocking(master, False)
        self._master, self._slave = master, slave
        self.path = os.ttyname(slave)
        with self.lock:
            self.mcu.t = self.mcu.t_heartbeat = time.monotonic()
        self._stop.clear()
        self._thread = threading.Thread(target=self._run, name="sim-la23", daemon=True)
        self._thread.start()
        return self.path

    def _run(self) -> None:
        buf = bytearray()
        overflow = False
        t_next = time.monotonic()
        try:
            while not self._stop.is_set():
                now = time.monotonic()
                wait = max(0.0, t_next - now)
                try:
                    r, _, _ = select.select([self._master], [], [], wait)
                except (OSError, ValueError):
                    break
                if r:
                    try:
                        data = os.read(self._master, 4096)
                    except BlockingIOError:
                        data = b""
                    except OSError as exc:  # EIO: no one has the slave open right now
                        if exc.errno != errno.EIO:
                            raise
                        data = b""
                        time.sleep(self.tick_s)
                    buf += data
                    while True:
                        k = buf.find(b"\n")
                        if k < 0:
                            if len(buf) > MAX_LINE + 1:  # no terminator in sight: drop, answer once at the '\n'
                                overflow = True
                                del buf[:]
                            break
                        line = bytes(buf[:k + 1])
                        del buf[:k + 1]
                        t = time.monotonic()
                        with self.lock:
                            self.mcu.tick(t)
                            if overflow:
                                reply = encode_reply(Nak(8, NAK[8]))
                                overflow = False
                            else:
                                reply = self.mcu.handle(line, t)
                            self.lines_in += 1
                        self._write(reply)
                now = time.monotonic()
                if now >= t_next:
                    with self.lock:
                        self.mcu.tick(now)
                    t_next += self.tick_s
                    if now - t_next > 0.1:  # fell behind: do not spiral
                        t_next = now + self.tick_s
        except BaseException as exc:  # noqa: BLE001 - kept for the owner to inspect; the thread ends
            self.error = exc

    def _write(self, data: bytes) -> None:
        try:
            os.write(self._master, data)
        except OSError:  # the host side is gone or its buffer is full: the line is lost, as on a wire
            pass

    def stop(self) -> None:
        """Stop the thread and close the pty (the host then reads a dead link)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        for fd in (self._master, self._slave):
            if fd is not None:
                try:
                    os.close(fd)
                except OSError:
                    pass
        self._master = self._slave = None

    def inject_fault(self, axis: int) -> None:
        with self.lock:
            self.mcu.inject_fault(axis)

    def snapshot(self) -> dict:
        """Plant and MCU state, consistent (under the lock): strokes [m], speeds [m/s], volts, counts."""
        with self.lock:
            p = self.mcu.plant
            return {"stroke_m": p.strokes, "speed_m_s": p.speeds, "volts": self.mcu.volts.copy(),
                    "counts": self.mcu.counts.copy(), "enabled": self.mcu.enabled.copy(),
                    "fault": self.mcu.fault.copy(), "time_s": p.time_s}

    def __enter__(self) -> "SimLa23":
        self.start()
        return self

    def __exit__(self, *exc) -> None:
        self.stop()


# ------------------------------------------------------------------------------ host side
HANDSHAKE_S = 0.5  #: how long connect() waits for the board's answer to its identification query (Q)

class AsciiDriveBus:
    """The runtime's client of the LA23 microcontroller, with the interface of
    :class:`helideck.io.drives.DriveBus`.

    Every call sends one line and waits up to ``timeout_s`` for its reply. Returned ``ok`` flags are per
    axis (one link serves all three, so they are equal): True when the MCU answered ``A`` (accepted);
    False when it answered ``N`` (refused: :attr:`last_reply` holds the :class:`Nak`) or not at all. A
    dead link reads as not ok, never as a guess. Not thread-safe (the control loop owns it).

    Parameters
    ----------
    port : str
        Serial device.
    timeout_s : float
        Reply timeout [s].
    origin_m : float
        Leg length at zero stroke [m]: positions are ``origin_m + stroke`` (the protocol carries the
        stroke from the fully retracted end); 0 gives the stroke itself.
    baudrate : int
        Line rate (the protocol's 115200 by default).
    """

    def __init__(self, port: str, *, timeout_s: float = 0.05, origin_m: float = 0.0, baudrate: int = BAUDRATE) -> None:
        check_positive("timeout_s", timeout_s)
        if not math.isfinite(origin_m):
            raise ParameterError("origin_m", origin_m, "finite")
        self.port = str(port)
        self.timeout_s = float(timeout_s)
        self.origin_m = float(origin_m)
        self.baudrate = int(baudrate)
        self.n_axes = N_AXES
        self._ser = None
        self.last_reply: Ack | Nak | None = None

    def connect(self) -> bool:
        """Open the port; True when the MCU answers a query."""
        import serial

        if self._ser is None:
            try:
                self._ser = serial.Serial(self.port, self.baudrate, bytesize=8, parity="N", stopbits=1,
                                          timeout=self.timeout_s, write_timeout=self.timeout_s, xonxoff=False,
                                          rtscts=False)
            except (serial.SerialException, OSError, ValueError):
                self._ser = None
                return False
        # the identification query is a handshake, not a cyclic exchange: it may wait HANDSHAKE_S for the
        # answer (an MCU that has just been opened, or a board simulator still starting on a loaded
        # machine, answers the first line late: the 50 ms cyclic timeout refused a working board, the
        # characterisation test's failure of issue 15); connect() runs before the control loop starts
        saved = self.timeout_s
        self.timeout_s = max(saved, HANDSHAKE_S)
        try:
            self._ser.timeout = self._ser.write_timeout = self.timeout_s
            return isinstance(self._transact(encode_command("Q")), Ack)
        except Exception:  # noqa: BLE001 - a port that fails here is one that does not answer
            return False
        finally:
            self.timeout_s = saved
            if self._ser is not None:
                try:
                    self._ser.timeout = self._ser.write_timeout = saved
                except Exception:  # noqa: BLE001
                    pass

    def close(self) -> None:
        if self._ser is not None:
            try:
                self._ser.close()
            except Exception:  # noqa: BLE001 - closing a dead port
                pass
            self._ser = None

    def __enter__(self) -> "AsciiDriveBus":
        self.connect()
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def _transact(self, line: bytes) -> Ack | Nak | None:
        """Send one line; the parsed reply, or None (no answer in time, dead link)."""
        self.last_reply = None
        if self._ser is None:
            return None
        try:
            self._ser.reset_input_buffer()  # a late reply to an earlier command must not answer this one
            self._ser.write(line)
            deadline = time.monotonic() + self.timeout_s
            while time.monotonic() < deadline:
                got = self._ser.read_until(b"\n")
                if not got.endswith(b"\n"):
                    return None
                try:
                    self.last_reply = parse_reply(got)
                    return self.last_reply
                except ProtocolError:
                    continue  # a damaged line: wait for a good one until the deadline
        except Exception:  # noqa: BLE001 - any transport failure is "no answer" for the supervisor
            return None
        return None

    def _ok(self, line: bytes) -> list[bool]:
        return [isinstance(self._transact(line), Ack)] * self.n_axes

    def configure(self, watchdog_ms: int) -> list[bool]:
        """Set the MCU's communication watchdog (must be > 0: refused here as by the MCU)."""
        if isinstance(watchdog_ms, bool) or int(watchdog_ms) != watchdog_ms or not 0 < watchdog_ms <= 0xFFFF:
            raise ParameterError("watchdog_ms", watchdog_ms, "an integer in 1..65535 ms (the watchdog must be on)")
        return self._ok(encode_command("W", int(watchdog_ms)))

    def control(self, *, enable: bool, quick_stop: bool = False, fault_reset: bool = False) -> list[bool]:
        """Fault reset (``R``) first if asked; then quick stop (``S``) if asked, else enable all axes or
        none (``E 7`` / ``E 0``). The flags are those of the last line sent."""
        if fault_reset:
            self._ok(encode_command("R"))
        if quick_stop:
            return self._ok(encode_command("S"))
        return self._ok(encode_command("E", (1 << self.n_axes) - 1 if enable else 0))

    def command(self, positions_m) -> list[bool]:
        """Send the three closed-loop set-points (leg lengths [m], ``origin_m`` + stroke); a heartbeat."""
        pos = np.asarray(positions_m, float).reshape(-1)
        if pos.shape != (self.n_axes,) or not np.all(np.isfinite(pos)):
            raise ParameterError("positions_m", positions_m, f"{self.n_axes} finite lengths [m]")
        um = np.rint((pos - self.origin_m) * 1e6)
        if np.any(np.abs(um) > 2 ** 31 - 1):
            raise ParameterError("positions_m", positions_m, "strokes within the int32 um range")
        return self._ok(encode_command("P", *(int(u) for u in um)))

    def voltage(self, axis: int, volts: float) -> bool:
        """Open-loop voltage on one axis (``axis`` 0-based: wire ``U 1..3``) [V]; True when accepted.
        The axis leaves closed loop until the next :meth:`command`."""
        if isinstance(axis, bool) or int(axis) != axis or not 0 <= axis < self.n_axes:
            raise ParameterError("axis", axis, f"an index in 0..{self.n_axes - 1}")
        if not (math.isfinite(volts) and abs(volts) <= MV_MAX * 1e-3):
            raise ParameterError("volts", volts, f"within +-{MV_MAX * 1e-3:g} V")
        return isinstance(self._transact(encode_command("U", int(axis) + 1, int(round(volts * 1e3)))), Ack)

    def cycle(self, positions_m) -> list[tuple[bool, DriveState | None]]:
        """The runtime's cyclic exchange: the set-points (``P``, as :meth:`command`) and the state from
        its reply, one line each way per tick (at 115200 baud a reply takes ~5 ms on the wire)."""
        self.command(positions_m)
        return self._states(self.last_reply)

    def read(self) -> list[tuple[bool, DriveState | None]]:
        """Query (``Q``, also a heartbeat): per axis ``(comm_ok, DriveState)``."""
        return self._states(self._transact(encode_command("Q")))

    def _states(self, r) -> list[tuple[bool, DriveState | None]]:
        if not isinstance(r, Ack):
            return [(False, None)] * self.n_axes
        out = []
        for i in range(self.n_axes):
            f = r.faults[i]
            out.append((True, DriveState(
                position_m=self.origin_m + r.pos_um[i] * 1e-6, velocity_m_s=r.vel_um_s[i] * 1e-6,
                enabled=bool(r.status >> (STATUS_AXIS_ENABLED_SHIFT + i) & 1),
                fault=f != 0, quick_stop=bool(r.status & STATUS["QUICK_STOP"]),
                watchdog_expired=bool(r.status & STATUS["WATCHDOG"]),
                target_reached=bool(r.status >> (STATUS_AXIS_TARGET_SHIFT + i) & 1),
                fault_code=FAULT_CODES.get(f, f"UNKNOWN_{f}"))))
        return out
