"""Drives over Modbus TCP (issue 9, parts 3 and 4): the register map, the runtime's client
(:class:`DriveBus`, over :mod:`helideck.io.modbus_tcp`) and simulated drives (:class:`SimDrives`, a pymodbus server,
``helideck sim-drives``) whose axes follow velocity- and acceleration-limited servos and fault when
their communication watchdog expires.

**Register map** (one Modbus unit per axis, unit ids 1, 2, 3; 16-bit registers, 32-bit values as two
registers, high word first, two's complement):

Holding registers (written by the controller):

==== ====================== ==========================================================================
addr name                   meaning
==== ====================== ==========================================================================
0    ``CONTROL``            bit 0 enable, bit 1 quick stop (1 = stop), bit 2 fault reset (rising edge)
1-2  ``SETPOINT_UM``        position set-point [um], int32
3    ``WATCHDOG_MS``        the drive's communication watchdog [ms]; 0 = off, and a drive with it off
                            refuses to enable (fault ``WATCHDOG_NOT_SET``)
4    ``HEARTBEAT``          a counter the controller changes every cycle; the watchdog expires when it
                            has not changed for ``WATCHDOG_MS``
==== ====================== ==========================================================================

Input registers (read by the controller):

==== ====================== ==========================================================================
0    ``STATUS``             bit 0 enabled, bit 1 fault, bit 2 quick stop active, bit 3 watchdog expired,
                            bit 4 target reached
1-2  ``POSITION_UM``        actual position [um], int32
3-4  ``VELOCITY_UM_S``      actual velocity [um/s], int32
5    ``FAULT_CODE``         :data:`FAULT_CODES`
6-7  ``FORCE_DN``           actual rod force [0.1 N], int32 (0 where a drive does not measure it)
==== ====================== ==========================================================================

Holding registers 16-23 mirror input registers 0-7 (read-only in effect: the drive overwrites them
every cycle), so that one *Read/Write Multiple Registers* transaction (function code 23) per drive
writes the set-point, watchdog and heartbeat and reads the status back: :meth:`DriveBus.cycle`, the
runtime's cyclic exchange (3 transactions per tick instead of 6; a loopback transaction costs
0.3-1 ms on a busy 2-core machine).

On a watchdog expiry or a fault the drive performs its own quick stop (decelerating at its limit) and
stays faulted until a fault reset with the cause gone: the drive, not the controller, is the stop.
"""

from __future__ import annotations

import asyncio
import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from helideck.errors import ParameterError, check_positive

__all__ = ["HR", "IR", "STATUS", "CONTROL", "FAULT_CODES", "MIRROR", "to_regs", "from_regs", "decode_status",
           "DriveBus", "SimDrives", "DriveState", "LockstepDrives"]

HR = {"CONTROL": 0, "SETPOINT_UM": 1, "WATCHDOG_MS": 3, "HEARTBEAT": 4}
IR = {"STATUS": 0, "POSITION_UM": 1, "VELOCITY_UM_S": 3, "FAULT_CODE": 5, "FORCE_DN": 6}
CONTROL = {"ENABLE": 1, "QUICK_STOP": 2, "FAULT_RESET": 4}
STATUS = {"ENABLED": 1, "FAULT": 2, "QUICK_STOP": 4, "WATCHDOG": 8, "TARGET": 16}
FAULT_CODES = {0: "NONE", 1: "WATCHDOG_EXPIRED", 2: "WATCHDOG_NOT_SET", 3: "SETPOINT_OUT_OF_RANGE", 4: "INJECTED",
               5: "PLANT_FAILED"}
_N_HR, _N_IR = 5, 8
MIRROR = 16  #: holding-register address of the status mirror


def to_regs(value: int) -> list[int]:
    """An int32 as two 16-bit registers, high word first (two's complement). A non-integral, NaN or
    infinite value is a :class:`~helideck.errors.ParameterError` (found by tests/test_fuzz_parsers.py)."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        if not (isinstance(value, (float, np.floating)) and math.isfinite(value) and float(value).is_integer()):
            raise ParameterError("int32 value", value, "an integer within [-2^31, 2^31)")
    v = int(value)
    if not -(2 ** 31) <= v < 2 ** 31:
        raise ParameterError("int32 value", v, "within [-2^31, 2^31)")
    u = v & 0xFFFFFFFF
    return [(u >> 16) & 0xFFFF, u & 0xFFFF]


def from_regs(hi: int, lo: int) -> int:
    """Two 16-bit registers (high word first) as an int32; ParameterError if either is not 16-bit."""
    for n, r in (("high register", hi), ("low register", lo)):
        if not (isinstance(r, (int, np.integer)) and 0 <= int(r) <= 0xFFFF):
            raise ParameterError(n, r, "an integer in [0, 65535]")
    u = (int(hi) << 16) | int(lo)
    return u - (1 << 32) if u & 0x80000000 else u


@dataclass(frozen=True)
class DriveState:
    """One axis as the controller reads it."""

    position_m: float
    velocity_m_s: float
    enabled: bool
    fault: bool
    quick_stop: bool
    watchdog_expired: bool
    target_reached: bool
    fault_code: str
    force_N: float = math.nan


def decode_status(g) -> DriveState:
    """An axis's input registers 0-7 (or their mirror) as a :class:`DriveState`; a short block is a
    :class:`~helideck.errors.ParameterError`."""
    if len(g) < _N_IR:
        raise ParameterError("input registers", len(g), f">= {_N_IR} registers")
    st = int(g[IR["STATUS"]])
    fc = int(g[IR["FAULT_CODE"]])
    return DriveState(position_m=from_regs(g[1], g[2]) * 1e-6, velocity_m_s=from_regs(g[3], g[4]) * 1e-6,
                      enabled=bool(st & STATUS["ENABLED"]), fault=bool(st & STATUS["FAULT"]),
                      quick_stop=bool(st & STATUS["QUICK_STOP"]), watchdog_expired=bool(st & STATUS["WATCHDOG"]),
                      target_reached=bool(st & STATUS["TARGET"]), fault_code=FAULT_CODES.get(fc, f"UNKNOWN_{fc}"),
                      force_N=from_regs(g[6], g[7]) * 0.1)


# ------------------------------------------------------------------------------------------ client
class DriveBus:
    """The runtime's client of three drives (unit ids 1-3) over Modbus TCP.

    Every call returns per axis ``comm_ok`` (the drive answered within ``timeout_s``) with the data;
    a drive that does not answer is reported, never guessed: the transport is
    :class:`helideck.io.modbus_tcp.ModbusTcpMaster`, which matches each answer to its request by
    transaction id and drops answers that came too late. Not thread-safe (the control loop owns it).
    """

    def __init__(self, host: str, port: int, *, timeout_s: float = 0.05, units=(1, 2, 3)) -> None:
        from helideck.io.modbus_tcp import ModbusTcpMaster

        check_positive("timeout_s", timeout_s)
        self.units = tuple(int(u) for u in units)
        self._wd: dict = {}
        self._c = ModbusTcpMaster(host, int(port), timeout_s=timeout_s)
        self._heartbeat = 0

    @property
    def stats(self) -> dict:
        """The transport's counts: transactions, answered, timeouts, stale (late answers dropped),
        exceptions, malformed, reconnects, desync."""
        return dict(self._c.stats)

    def connect(self) -> bool:
        return bool(self._c.connect())

    def close(self) -> None:
        self._c.close()

    def _write(self, unit: int, address: int, values: list[int]) -> bool:
        return self._c.write_registers(address, values, unit)

    def configure(self, watchdog_ms: int) -> list[bool]:
        """Set every drive's communication watchdog (must be > 0: refused here as by the drives)."""
        if int(watchdog_ms) != watchdog_ms or not 0 < watchdog_ms <= 0xFFFF:
            raise ParameterError("watchdog_ms", watchdog_ms, "an integer in 1..65535 ms (the watchdog must be on)")
        self._wd = {u: int(watchdog_ms) for u in self.units}
        return [self._write(u, HR["WATCHDOG_MS"], [int(watchdog_ms)]) for u in self.units]

    def control(self, *, enable: bool, quick_stop: bool = False, fault_reset: bool = False) -> list[bool]:
        word = (CONTROL["ENABLE"] if enable else 0) | (CONTROL["QUICK_STOP"] if quick_stop else 0) | \
               (CONTROL["FAULT_RESET"] if fault_reset else 0)
        return [self._write(u, HR["CONTROL"], [word]) for u in self.units]

    def _setpoint_block(self, u: int, p: float) -> list[int]:
        # set-point, watchdog (it sits between them: rewritten with its configured value) and heartbeat
        return to_regs(int(round(p * 1e6))) + [self._wd.get(u, 0), self._heartbeat]

    def command(self, positions_m) -> list[bool]:
        """Write the three set-points and the heartbeat (one write per drive, the heartbeat changes)."""
        self._heartbeat = (self._heartbeat + 1) & 0xFFFF
        return [self._write(u, HR["SETPOINT_UM"], self._setpoint_block(u, p))
                for u, p in zip(self.units, np.asarray(positions_m, float))]

    @staticmethod
    def _decoded(regs) -> tuple[bool, DriveState | None]:
        if regs is None:
            return False, None
        try:
            return True, decode_status(regs)
        except ParameterError:  # a block that is not a drive's status: no answer
            return False, None

    def cycle(self, positions_m) -> list[tuple[bool, DriveState | None]]:
        """The cyclic exchange: per drive one FC 23 transaction writes the set-point, the watchdog and
        the heartbeat and reads the status mirror (HR 16-23) back."""
        self._heartbeat = (self._heartbeat + 1) & 0xFFFF
        return [self._decoded(self._c.readwrite_registers(MIRROR, _N_IR, HR["SETPOINT_UM"], self._setpoint_block(u, p), u))
                for u, p in zip(self.units, np.asarray(positions_m, float))]

    def read(self) -> list[tuple[bool, DriveState | None]]:
        return [self._decoded(self._c.read_input_registers(0, _N_IR, u)) for u in self.units]


# -------------------------------------------------------------------------------- simulated drives
class SimDrives:
    """Three simulated drives behind one Modbus TCP server (unit ids 1-3).

    Each axis is a position servo limited to ``v_max``/``a_max`` (the same time-optimal limiter as the
    supervisor's neutral ramp, :func:`helideck.control.supervisor.ramp_step`) within ``[lo, hi]``,
    updated every ``dt_s`` on the server's clock. A drive enables only with a non-zero watchdog; when
    the heartbeat has not changed for the watchdog's time it faults (``WATCHDOG_EXPIRED``) and stops
    itself at ``a_max``. ``inject_fault(axis)`` faults one drive.
    Run with :meth:`start` (a background thread with its own event loop) and :meth:`stop`.
    """

    def __init__(self, host: str = "127.0.0.1", port: int = 0, *, initial_m=(0.6131, 0.6131, 0.6131),
                 v_max: float = 0.05, a_max: float = 0.5, lo_m: float = 0.0, hi_m: float = 10.0, dt_s: float = 0.001,
                 plant=None) -> None:
        from pymodbus.datastore import ModbusSequentialDataBlock, ModbusServerContext, ModbusSlaveContext

        if int(port) == 0:  # pick a free port (pymodbus does not report an ephemeral one)
            import socket

            with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sk:
                sk.bind((host, 0))
                port = sk.getsockname()[1]
        self.host, self.port = host, int(port)
        self.plant = plant  # a helideck.studies.servo_plant.ServoPlant: the axes follow the project's models
        if plant is not None:
            v_max, a_max, lo_m, hi_m = plant.v_max, plant.a_max, plant.lo, plant.hi
            initial_m = plant.lengths
            dt_s = max(float(dt_s), 5 * plant.dt)  # the engine runs in chunks of whole steps
            self._n_sub = max(1, int(round(dt_s / plant.dt)))
            dt_s = self._n_sub * plant.dt
        self.v_max, self.a_max, self.lo, self.hi, self.dt = float(v_max), float(a_max), float(lo_m), float(hi_m), float(dt_s)
        self.pos = np.array(initial_m, float)
        self.force = np.zeros(3)
        self.encoder_offset = np.zeros(3)
        self.stuck = np.zeros(3, bool)  # actuators that no longer move (a seized screw or brake)
        self.vel = np.zeros(3)
        self.target = self.pos.copy()
        self.fault = np.zeros(3, int)
        self.enabled = np.zeros(3, bool)
        self._hb = [None, None, None]
        self._hb_t = np.zeros(3)
        self._prev_ctrl = [0, 0, 0]
        self._ctx = ModbusServerContext(slaves={u: ModbusSlaveContext(hr=ModbusSequentialDataBlock(0, [0] * (MIRROR + _N_IR + 1)),
                                                                      ir=ModbusSequentialDataBlock(0, [0] * (_N_IR + 1)))
                                                for u in (1, 2, 3)}, single=False)
        for i in range(3):
            self._set_hr(i, HR["SETPOINT_UM"], to_regs(int(round(self.pos[i] * 1e6))))
        self._thread: threading.Thread | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._server = None
        self._stop = threading.Event()
        self._ready = threading.Event()
        self._inject = np.zeros(3, bool)
        self._stopping = np.ones(3, bool)

    # pymodbus data blocks are 1-based internally: address a is stored at a + 1
    def _get_hr(self, i: int, a: int, n: int = 1) -> list[int]:
        return self._ctx[i + 1].getValues(3, a, count=n)

    def _set_hr(self, i: int, a: int, values: list[int]) -> None:
        self._ctx[i + 1].setValues(3, a, values)

    def _set_ir(self, i: int, a: int, values: list[int]) -> None:
        self._ctx[i + 1].setValues(4, a, values)

    def inject_fault(self, axis: int) -> None:
        self._inject[int(axis)] = True

    def clear_fault_injection(self, axis: int) -> None:
        """The injected cause goes away (a fault reset then clears the drive's fault)."""
        self._inject[int(axis)] = False

    def inject_encoder_jump(self, axis: int, jump_m: float) -> None:
        """From now on the axis reports its position ``jump_m`` off (a slipped or glitching encoder)."""
        self.encoder_offset[int(axis)] += float(jump_m)

    def inject_stuck(self, axis: int) -> None:
        """From now on the axis's actuator does not move (seized): the drive stays enabled, reports no
        fault and its true (frozen) position; only the following error shows it."""
        self.stuck[int(axis)] = True

    def _tick(self, now: float) -> None:
        from helideck.control.supervisor import ramp_step

        for i in range(3):
            ctrl, = self._get_hr(i, HR["CONTROL"])
            sp = from_regs(*self._get_hr(i, HR["SETPOINT_UM"], 2)) * 1e-6
            wd_ms, = self._get_hr(i, HR["WATCHDOG_MS"])
            hb, = self._get_hr(i, HR["HEARTBEAT"])
            if hb != self._hb[i]:
                self._hb[i], self._hb_t[i] = hb, now
            if (ctrl & CONTROL["FAULT_RESET"]) and not (self._prev_ctrl[i] & CONTROL["FAULT_RESET"]) and not self._inject[i]:
                self.fault[i] = 0
                self._hb_t[i] = now
            self._prev_ctrl[i] = ctrl
            want = bool(ctrl & CONTROL["ENABLE"])
            if want and wd_ms == 0 and self.fault[i] == 0:
                self.fault[i] = 2
            if self._inject[i] and self.fault[i] == 0:
                self.fault[i] = 4
            if self.enabled[i] and wd_ms > 0 and now - self._hb_t[i] > wd_ms * 1e-3 and self.fault[i] == 0:
                self.fault[i] = 1
            if not (self.lo <= sp <= self.hi) and self.fault[i] == 0 and want:
                self.fault[i] = 3
            if want and not self.enabled[i] and self.fault[i] == 0:
                self._hb_t[i] = now  # the watchdog runs from the enable on
            self.enabled[i] = want and self.fault[i] == 0
            stop = bool(ctrl & CONTROL["QUICK_STOP"]) or self.fault[i] != 0 or not self.enabled[i]
            if stop and not self._stopping[i]:  # the stop point, fixed when the stop begins: braking at a_max
                p0, v0 = (self.plant.p[i], self.plant.v[i]) if self.plant is not None else (self.pos[i], self.vel[i])
                self.target[i] = p0 + np.sign(v0) * v0 ** 2 / (2 * self.a_max)
            elif not stop:
                self.target[i] = sp
            self._stopping[i] = stop
        if self.plant is None:
            tgt = np.clip(self.target, self.lo, self.hi)
            if np.any(self._stopping):  # a stop: time-optimal braking to the stop point
                p, v = ramp_step(self.pos, self.vel, tgt, self.v_max, self.a_max, self.dt)
            else:  # cyclic synchronous position: follow each set-point within 5 ms, v and a limited, and
                # never faster than braking at a_max allows (no overshoot of a set-point that stops)
                e = tgt - self.pos
                v_des = np.sign(e) * np.minimum(np.minimum(np.abs(e) / max(0.005, self.dt), self.v_max),
                                                np.sqrt(2.0 * self.a_max * np.abs(e)))
                v = np.clip(v_des, self.vel - self.a_max * self.dt, self.vel + self.a_max * self.dt)
                p = self.pos + 0.5 * (self.vel + v) * self.dt
                land = (np.abs(e) < 1e-6) & (np.abs(v) < self.a_max * self.dt)
                p, v = np.where(land, tgt, p), np.where(land, 0.0, v)
            p, v = np.where(self.stuck, self.pos, p), np.where(self.stuck, 0.0, v)
            self.pos, self.vel = p, v
        else:  # the drives' generator, position loop, actuators and platform (the project's models)
            pl = self.plant
            if pl.failed and self.fault.max() == 0:
                self.fault[:] = 5
            pl.advance(self.target, self._n_sub, stopping=bool(np.any(self._stopping)))
            self.pos, self.vel, self.force = pl.lengths.copy(), pl.speeds.copy(), pl.forces.copy()
        for i in range(3):
            st = (STATUS["ENABLED"] if self.enabled[i] else 0) | (STATUS["FAULT"] if self.fault[i] else 0) | \
                 (STATUS["WATCHDOG"] if self.fault[i] == 1 else 0) | \
                 (STATUS["TARGET"] if abs(self.pos[i] - self.target[i]) < 1e-5 else 0)
            ctrl, = self._get_hr(i, HR["CONTROL"])
            st |= STATUS["QUICK_STOP"] if (ctrl & CONTROL["QUICK_STOP"]) or self.fault[i] else 0
            block = ([st] + to_regs(int(round((self.pos[i] + self.encoder_offset[i]) * 1e6))) + to_regs(int(round(self.vel[i] * 1e6)))
                     + [int(self.fault[i])] + to_regs(int(round(self.force[i] * 10.0))))
            self._set_ir(i, 0, block)
            self._set_hr(i, MIRROR, block)

    async def _main(self) -> None:
        from pymodbus.server import ModbusTcpServer

        self._tick(time.monotonic())  # the input registers hold the initial state before the first request
        self._server = ModbusTcpServer(self._ctx, address=(self.host, self.port))
        task = asyncio.ensure_future(self._server.serve_forever())
        await asyncio.sleep(0.2)  # the listening socket is up within the first loop iterations
        self._ready.set()
        t_next = time.monotonic()
        while not self._stop.is_set():
            now = time.monotonic()
            if now >= t_next:
                self._tick(now)
                t_next += self.dt
                if now - t_next > 0.1:  # fell behind: do not spiral
                    t_next = now + self.dt
            await asyncio.sleep(max(0.0, min(self.dt, t_next - time.monotonic())))
        await self._server.shutdown()
        task.cancel()

    def start(self) -> "SimDrives":
        def run():
            self._loop = asyncio.new_event_loop()
            self._loop.run_until_complete(self._main())
            self._loop.close()

        self._thread = threading.Thread(target=run, name="sim-drives", daemon=True)
        self._thread.start()
        if not self._ready.wait(5.0):
            raise RuntimeError("sim-drives did not start")
        return self

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(5.0)

    def __enter__(self) -> "SimDrives":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()


# ------------------------------------------------------------------------ lockstep (virtual-clock) drives
class LockstepDrives:
    """The simulated drives of :class:`SimDrives` (the same register map, servo and watchdog model,
    without a server) as an in-process bus with :class:`DriveBus`'s interface, advanced on a shared
    clock: every call first steps the drives' model to ``clock.now()``. The runtime's functional tests
    run on it in lockstep with a virtual clock (``helideck.io.runtime.VirtualClock``): deterministic, as
    fast as the CPU allows, and no missed answer unless a test injects one.

    ``sd`` is a :class:`SimDrives` (not started); ``lose(axis, n)`` makes the next ``n`` exchanges of
    an axis go unanswered (the request reaches the drive, the answer is lost: a late reply on a busy
    link), ``lose(axis, n, request=True)`` loses the requests too (a dead link: the drive's watchdog
    runs).
    """

    def __init__(self, sd: SimDrives, clock) -> None:
        self.sd, self.clock = sd, clock
        self.units = (1, 2, 3)
        self._wd: dict = {}
        self._heartbeat = 0
        self._t = float(clock.now())
        self._lost = np.zeros(3, int)
        self._lost_req = np.zeros(3, bool)
        self.exchanges = 0
        sd._tick(self._t)

    def _advance(self) -> None:
        now = float(self.clock.now())
        if not self.sd.enabled.any() and not np.any(self.sd.vel) and now - self._t > 10 * self.sd.dt:
            # disabled and at rest, nothing changes but the time: skip to it (on a real clock the set-up
            # before the loop's first tick would otherwise be stepped through in that tick)
            self._t = now - self.sd.dt
        while self._t + self.sd.dt <= now + 1e-12:
            self._t += self.sd.dt
            self.sd._tick(self._t)

    def lose(self, axis: int, n: int, *, request: bool = False) -> None:
        self._lost[int(axis)] = int(n)
        self._lost_req[int(axis)] = bool(request)

    def _answers(self, i: int) -> tuple[bool, bool]:
        """(request delivered, answer delivered) for axis ``i`` this exchange."""
        if self._lost[i] > 0:
            self._lost[i] -= 1
            return (not self._lost_req[i]), False
        return True, True

    def connect(self) -> bool:
        """The run starts: the drives' model (at rest, disabled) is brought to the clock's time without
        stepping (on a real clock the set-up before the run would otherwise be stepped through at once)."""
        self._t = max(self._t, float(self.clock.now()))
        self.sd._tick(self._t)
        return True

    def close(self) -> None:
        pass

    def configure(self, watchdog_ms: int) -> list[bool]:
        if int(watchdog_ms) != watchdog_ms or not 0 < watchdog_ms <= 0xFFFF:
            raise ParameterError("watchdog_ms", watchdog_ms, "an integer in 1..65535 ms (the watchdog must be on)")
        self._advance()
        self._wd = {u: int(watchdog_ms) for u in self.units}
        for i in range(3):
            self.sd._set_hr(i, HR["WATCHDOG_MS"], [int(watchdog_ms)])
        return [True] * 3

    def control(self, *, enable: bool, quick_stop: bool = False, fault_reset: bool = False) -> list[bool]:
        self._advance()
        word = (CONTROL["ENABLE"] if enable else 0) | (CONTROL["QUICK_STOP"] if quick_stop else 0) | \
               (CONTROL["FAULT_RESET"] if fault_reset else 0)
        out = []
        for i in range(3):
            dead = self._lost[i] > 0 and self._lost_req[i]
            if not dead:
                self.sd._set_hr(i, HR["CONTROL"], [word])
            out.append(not dead)
        return out

    def _write_setpoints(self, positions_m) -> list[tuple[bool, bool]]:
        self._heartbeat = (self._heartbeat + 1) & 0xFFFF
        out = []
        for i, p in enumerate(np.asarray(positions_m, float)):
            req, ans = self._answers(i)
            if req:
                self.sd._set_hr(i, HR["SETPOINT_UM"], to_regs(int(round(p * 1e6))) + [self._wd.get(i + 1, 0), self._heartbeat])
            out.append((req, ans))
        return out

    def command(self, positions_m) -> list[bool]:
        self._advance()
        return [ans for _, ans in self._write_setpoints(positions_m)]

    def cycle(self, positions_m) -> list[tuple[bool, DriveState | None]]:
        self._advance()
        self.exchanges += 1
        out = []
        for i, (_, ans) in enumerate(self._write_setpoints(positions_m)):
            out.append((True, decode_status(self.sd._get_hr(i, MIRROR, _N_IR))) if ans else (False, None))
        return out

    def read(self) -> list[tuple[bool, DriveState | None]]:
        self._advance()
        return [(True, decode_status(self.sd._get_hr(i, MIRROR, _N_IR))) for i in range(3)]
