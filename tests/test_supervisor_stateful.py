"""B9 (REFERENCES.md section 8, docs/fault_table.md): hypothesis stateful tests on the controller and the
simulated (CiA-402-like) drives.

**Design.** :class:`RuntimeMachine` is a hypothesis ``RuleBasedStateMachine`` over the *whole* runtime
(:class:`helideck.io.runtime.Runtime`: the supervisor, the control stage, the drive and MRU inputs, the
signed control port and its deadman), not over the supervisor alone. ``Runtime.run`` owns its loop, so
the loop runs in a thread of its own, in lockstep on the virtual clock of
:class:`runtime_harness.LockstepRig` (the drives' model :class:`helideck.io.drives.LockstepDrives` over
``SimDrives``, stepped 5 ms a step as the rig does with a clock passed in; the MRU stream
``ScheduledMru``), and the rig's ``on_tick`` hook hands control back to the state machine after every
tick it asked for: each rule does one thing, then runs the loop a drawn number of ticks, and the
invariants are checked over every tick run so far (what the tick hook saw: the supervisor's state and
mode, the set-points sent, the drives' registers, their answers, their model). Only one of the two
threads runs at a time, so an example is as deterministic as any lockstep run. The rules (the
alphabet):

* operator commands over the control port (``START``, ``STOP``, ``HOLD``, ``HOME``, ``RESET``), each with a
  drawn role (a ``viewer`` may only STOP), two of them read in the same tick (two clients), and the
  engineer's ``SETPOINT`` (α, β, z, duration; the runtime refuses what it must);
* shortcuts made of those commands (HOME, wait for READY, START; RESET first; HOME before a SETPOINT), so
  that the moving states are reached often;
* a drive fault injected on an axis, and its cause removed; the faulted drives power-cycled while the
  runtime is stopped (without it a drive fault could never be cleared here: F1 below);
* lost drive answers, or a dead link (requests lost too), on an axis for ``n`` exchanges;
* an MRU silence window (the datagrams due in it never arrive, as with ``FaultPlan.silent``);
* console lease loss: its keepalive (a STATUS poll every 50 ms) stops, at any time or while the deck
  moves under its command (the runtime's deadman, ``runtime.deadman_s`` = 0.5 s), or it sends HOLD; and
  it comes back;
* plain waiting.

**The invariants** (after every rule, over every tick). A *motion command* is a set-point that reaches a
drive (its set-point register changes) while its control word enables it without a quick stop (a drive
disabled or quick-stopping does not follow its set-point; in QUICK_STOP, OFF and FAULT the runtime's
command follows the measured legs, which is therefore no motion command). The moving states are
:data:`helideck.control.supervisor.MOVING_STATES` (HOMING, READY, COMPENSATING, HOLD, SETPOINT): the design
moves in HOMING, on a SETPOINT, in HOLD's braking and its ramp to neutral too, so B9's "COMPENSATING
only" is adapted to them.

(i) A motion command only while the supervisor is in a moving state, not latched, and every drive's last
    answer (what the runtime read in that tick; a missed answer within ``drives.max_missed`` keeps the
    one before) reports it enabled and not faulted; and while latched or not in a moving state, every
    control word the runtime writes disables the drives or quick-stops them.
(ii) After a STOP (it latches: any role, any state) or any latching fault, no moving state until RESET,
    then HOME, then START, in that order. Checked per tick against an oracle of the supervisor's
    transitions (:func:`_reachable`): with the commands read in that tick, each taken or refused, in the
    supervisor's order, the new state must be reachable; a stop is left only for OFF and only by a
    RESET read in that tick or pending (0.5 s), HOMING only by a HOME, COMPENSATING only by a START
    (``mru_recovery = "rearm"``), SETPOINT only by an engineer's SETPOINT. A START while latched is
    refused, in the event log (``START_IGNORED`` "... (reset first)" in that tick) and in its signed
    answer. From leaving the moving states the legs are at rest within 0.25 s (the drives' quick stop
    takes 33 ms) and stay so until the next moving state.
(iii) Outside a stop (modes QUICK_STOP, DISABLED) the commanded set-points' speed is at most
    ``v_max (1 + 1e-9)`` in every tick, and their second difference at most ``a_max T^2 (1 + 1e-9)``
    over every three ticks none of which is a stop: in every mode (TRACK and SETPOINT, which follow
    their targets through :func:`helideck.control.supervisor.track_step`, and the ramps HOMING,
    HOLD_POSITION, RAMP_NEUTRAL) and across every switch between them; ``v_max``, ``a_max``, ``T``:
    ``rt.v_max``, ``rt.a_max``, ``rt.T``.
(iv) A drive's fault is cleared, in the drives' model's own cycle, only on a rising edge of its
    fault-reset bit with the cause gone, and such an edge clears it (:class:`EdgeWatch`); the runtime
    raises the bit only in the tick of an operator's RESET while latched or with a drive fault reported
    (a RESET while compensating touches nothing).
(lease) While COMPENSATING or on a SETPOINT the last authenticated control message is never older than
    ``runtime.deadman_s``: a lost console gives HOLD (which never resumes on its own, by (ii)).

:class:`DriveModelMachine` is a second, smaller machine over the drives' model alone: random control
words (the reset bit held high, raised with the cause present, raised and dropped between two cycles,
which the runtime never does), faults and their causes, set-points, heartbeats or none (the watchdog),
lost answers and dead links; (iv) there, and a drive enabled only when asked and not faulted.

**Findings** (of these machines; each has a reproducer at the end of the module on the plain rig):

Fixed in issue 15 (their tests now pass and the invariants hold without exceptions for them):

* F1: the runtime's fault-reset pulse never reached a drive: in the tick of a RESET it wrote
  ``enable=False, fault_reset=True`` and, in the same tick, its output stage wrote the control word
  again; a drive that samples its control word once a cycle never saw the bit. Now the reset word stands
  for its whole tick and the next tick's word drops the bit (a one-period rising edge).
* F4: on HOME from OFF the homing ramp started in the tick of the enable, before any drive reported
  enabled. Now the set-point stays where the legs were until every drive reports enabled (and a drive
  that answers "not enabled" 0.5 s after acknowledging its enable is a drive fault, NOT_ENABLED).
* F7: a STOP and a RESET read in the same tick: the RESET cleared the STOP it came with, and was answered
  "nothing to reset". Now the STOP wins and the RESET is refused ("a STOP came in the same tick").
* F8: a control word lost on a dead link was never written again: a link dead for less than the
  drive's own watchdog across a quick stop left that drive enabled, following set-points, in FAULT. Now
  a word some drive did not acknowledge is sent again every tick until all do.

* F2: in TRACK the command was clamped in speed only: its second difference exceeded ``a_max T^2`` many
  times over in a plain compensating run (the compensator's reference jumps at each MRU sample). F3:
  the same on entering TRACK while HOLD still brakes: the fade-in started from zero velocity. F6: a
  SETPOINT's quintic was checked against the speed limit only. Now TRACK and SETPOINT follow their
  targets through ``track_step`` (velocity and acceleration limited, carried over from the mode before).
* F5: HOMING entered while the command moved (HOME from an operator HOLD still braking) reset the
  command to the measured legs and its velocity to zero: a step of up to several ``v_max T`` and a
  second difference of up to ~200 ``a_max T^2``. Now the homing ramp goes on from the command.

No finding is open: (iii) is asserted in every mode and across every switch.

``HELIDECK_B9_EXAMPLES`` sets the runtime machine's number of examples (default 10: about 15-20 s on a
loaded two-core machine), ``HELIDECK_B9_STEPS`` its steps per example (default 24), and
``HELIDECK_B9_SHRINK=1`` turns shrinking on (off by default: a shrink takes minutes). The examples are
derandomized (the same every run, as every random test of the suite); ``HELIDECK_B9_RANDOM=1`` draws new
ones."""

from __future__ import annotations

import json
import math
import os
import shutil
import socket
import tempfile
import threading
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, Phase, settings
from hypothesis import strategies as st
from hypothesis.stateful import RuleBasedStateMachine, invariant, precondition, rule

from helideck.control.supervisor import MOVING_STATES
from helideck.io.control_msg import MAX_ANSWER, ClientSession, verify
from helideck.io.drives import CONTROL, HR, from_regs
from helideck.io.runtime import VirtualClock
from runtime_harness import LockstepRig, config, free_port

_EXAMPLES = int(os.environ.get("HELIDECK_B9_EXAMPLES", "10"))
_STEPS = int(os.environ.get("HELIDECK_B9_STEPS", "24"))
MOVING = {s.value for s in MOVING_STATES}
LATCH_STATES = {"QUICK_STOP", "FAULT"}
STOP_MODES = {"QUICK_STOP", "DISABLED"}
OPERATOR = {"operator", "engineer"}  # the roles that may HOME, START, HOLD, RESET (control_msg.ROLE_OF_COMMAND)
TOL = 1e-9
REST_S = 0.25  # the legs at rest within this after a latch (drives' quick stop: v_max / a_max = 33 ms)
DEADMAN_S = 0.5
KEEPALIVE_TICKS = 10  # the console's STATUS poll: every 50 ms at 200 Hz
ENABLE_LAG_TICKS = 1  # F4: the ticks the runtime commands before the drives' answer shows the enable
PENDING_RESET_S = 0.5  # the runtime's wait for the drives' faults to clear after a RESET (runtime.py)


def _word_moves(word: int) -> bool:
    """A control word with which a drive follows its set-point: enabled, no quick stop."""
    return bool(word & CONTROL["ENABLE"]) and not (word & CONTROL["QUICK_STOP"])


def _reachable(prev: str, msgs, reset_ok: bool) -> set:
    """The states the supervisor may be in after one tick that began in ``prev``, with the commands
    ``msgs`` read in it: (ii)'s oracle. Each command may be taken or refused (its guards, the MRU, the
    drives, are not modelled), in the supervisor's order: STOP first, then the others as read, RESET last
    (the runtime's), then the deadman's HOLD; a trip (a limit, a drive fault, a lost link) may come
    before them, and the automatic transitions after (homed, the MRU lost, stopped). What no path
    allows: leaving a stop without a RESET, HOMING without a HOME, COMPENSATING without a START,
    SETPOINT without an engineer's SETPOINT."""
    cmds = [c for c, r, _, _ in msgs if (c == "STOP") or (c == "SETPOINT" and r == "engineer")
            or (c in ("HOME", "START", "HOLD", "RESET") and r in OPERATOR)]
    seq = [c for c in cmds if c == "STOP"][:1] + [c for c in cmds if c not in ("STOP", "RESET")] + \
        (["RESET"] if reset_ok else []) + ["HOLD"]
    hops = {"HOME": ({"OFF", "READY", "SETPOINT", "HOLD"}, "HOMING"),
            "START": ({"READY", "SETPOINT", "HOLD"}, "COMPENSATING"),
            "SETPOINT": ({"READY", "SETPOINT", "HOLD"}, "SETPOINT"),
            "HOLD": ({"COMPENSATING", "SETPOINT", "HOLD"}, "HOLD"),
            "RESET": (LATCH_STATES, "OFF")}
    can = {prev, "FAULT" if prev == "FAULT" else "QUICK_STOP"}
    for c in seq:
        if c == "STOP":
            can |= {"FAULT" if s == "FAULT" else "QUICK_STOP" for s in can}
        else:
            src, dst = hops[c]
            if can & src:
                can.add(dst)
    auto = {"HOMING": "READY", "COMPENSATING": "HOLD", "QUICK_STOP": "FAULT"}
    return can | {auto[s] for s in can if s in auto}


# ------------------------------------------------------------------------------------ the MRU's silence
class SilenceableMru:
    """The lockstep MRU with silence windows drawn while the run goes on: while silent, the datagrams that
    fall due are skipped unread (never delivered, as ``FaultPlan.silent`` leaves them out)."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.silent_until = -math.inf

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def poll(self, now: float):
        if now < self.silent_until:
            m = self.inner
            while m._i < len(m._sched) and m.t0 + (m._sched[m._i][0] - m._base) <= now:
                m._i += 1
            return []
        return self.inner.poll(now)

    def current(self, now: float):
        return self.inner.current(now)


# ------------------------------------------------------------------------------------ (iv), in the drives
class EdgeWatch:
    """Watches every cycle of a ``SimDrives`` model (its ``_tick``): a fault may go away only in a cycle
    that sees a rising edge of the axis's fault-reset bit (high now, low in the cycle before) with the
    cause gone, and such an edge clears it. ``violations``: (time, axis, what, word, previous word);
    ``resets``: the faults cleared so."""

    def __init__(self, sd) -> None:
        self.sd, self.violations, self.resets = sd, [], 0
        self.seen = [int(sd._get_hr(i, HR["CONTROL"])[0]) for i in range(3)]  # the words of the last cycle
        tick = sd._tick

        def tick_(now):
            pre = sd.fault.copy()
            words = [int(sd._get_hr(i, HR["CONTROL"])[0]) for i in range(3)]
            cause = sd._inject.copy()
            tick(now)
            for i in range(3):
                edge = bool(words[i] & CONTROL["FAULT_RESET"]) and not (self.seen[i] & CONTROL["FAULT_RESET"])
                if pre[i] and not sd.fault[i]:
                    if edge and not cause[i]:
                        self.resets += 1
                    else:
                        self.violations.append((now, i, "cleared without a rising edge", words[i], self.seen[i]))
                elif pre[i] and edge and not cause[i]:
                    self.violations.append((now, i, "a rising edge with the cause gone did not clear it", words[i],
                                            self.seen[i]))
                self.seen[i] = words[i]

        sd._tick = tick_


# ------------------------------------------------------------------------------------ one tick, as seen
@dataclass
class Tick:
    k: int
    t: float  # virtual time of the tick (the runtime's ``now``)
    state: str
    mode: str
    latched: bool
    sp: np.ndarray  # the set-points the runtime sent this tick
    sp_reg: np.ndarray  # the drives' set-point registers after the exchange [um]
    ctrl_reg: tuple  # the drives' control words after the tick
    stale: tuple  # per drive: the runtime's last control word was lost on its way (a dead link)
    rep_enabled: tuple  # the drives' last answers, as the runtime read them this tick
    rep_fault: tuple
    vel: np.ndarray  # the drives' model: velocities after the tick
    msgs: list = field(default_factory=list)  # (cmd, role, sid, ctr) read by the runtime this tick
    words: list = field(default_factory=list)  # the control words the runtime wrote this tick (kwargs)


class Lockstep:
    """The runtime in a thread, run tick by tick on the virtual clock: :meth:`step` runs ``n`` ticks
    and returns when the loop waits in its ``on_tick`` hook."""

    def __init__(self, folder: Path, *, offset_m: float = 0.0, duration_s: float = 90.0) -> None:
        self.port = free_port()
        cfg = config(folder, runtime={"commands": [], "control_port": self.port, "deadman_s": DEADMAN_S},
                     record={"enabled": False})
        # a VirtualClock passed in: the drives' model steps 5 ms (one step a tick; the plain lockstep rig
        # steps 1 ms, five times the work, for a servo that follows each set-point within 5 ms either way)
        self.rig = rig = LockstepRig(folder, cfg=cfg, duration_s=duration_s, drives_offset_m=offset_m,
                                     clock=VirtualClock())
        self.rt, self.sd, self.bus = rig.rt, rig.sd, rig.bus
        self.mru = SilenceableMru(rig.rx)
        rig.rt._mru = self.mru
        self.ticks: list[Tick] = []
        self.events: list[dict] = []  # the runtime's event log, in order (every event, seq checked)
        self.answers: dict = {}  # (sid, ctr) -> signed answer
        self._outbox: list = []  # datagrams sent, read by the runtime's next tick
        self._words: list = []
        self._last_answer = [None, None, None]  # the drives' last answered status
        self._rep = ((False,) * 3, (False,) * 3)
        self._stale = (False, False, False)  # the runtime's last control word did not reach the drive
        self.console_alive = True
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sock.bind(("127.0.0.1", 0))
        self._sock.setblocking(False)
        self._sess = {r: ClientSession(rig.key, f"b9-{r}", r) for r in ("viewer", "operator", "engineer")}
        self._wrap_drives()
        rig.each_tick.append(self._on_tick)
        self._left = 1
        self._go, self._done = threading.Semaphore(0), threading.Semaphore(0)
        self.error: BaseException | None = None
        self.finished = False
        self._th = threading.Thread(target=self._run, name="b9-runtime", daemon=True)
        self._th.start()
        self._wait()

    # -------------------------------------------------------------------------------- instrumentation
    def _wrap_drives(self) -> None:
        bus, sd = self.bus, self.sd
        cycle, control = bus.cycle, bus.control

        def cycle_(positions_m):
            self._rep = (tuple(bool(s and s.enabled) for s in self._last_answer),
                         tuple(bool(s and s.fault) for s in self._last_answer))
            self._sp = np.array(positions_m, float)
            out = cycle(positions_m)
            for i, (ok, s) in enumerate(out):
                if ok and s is not None:
                    self._last_answer[i] = s
            return out

        def control_(**kw):
            self._words.append(dict(kw))
            out = control(**kw)
            self._stale = tuple(not ok for ok in out)  # the write did not reach the drive (a dead link)
            return out

        bus.cycle, bus.control = cycle_, control_
        self.edges = EdgeWatch(sd)

    def _on_tick(self, rig) -> None:
        rt, sd = self.rt, self.sd
        now = rig.clock.now()
        k = len(self.ticks)
        msgs, self._outbox = self._outbox, []
        words, self._words = self._words, []
        self.ticks.append(Tick(
            k=k, t=now, state=rt.sup.state.value, mode=rt.sup.mode(now).value, latched=rt.sup.latched,
            sp=self._sp.copy(), sp_reg=np.array([from_regs(*sd._get_hr(i, HR["SETPOINT_UM"], 2)) for i in range(3)]),
            ctrl_reg=tuple(int(sd._get_hr(i, HR["CONTROL"])[0]) for i in range(3)), stale=self._stale,
            rep_enabled=self._rep[0],
            rep_fault=self._rep[1], vel=sd.vel.copy(), msgs=msgs, words=words))
        last = self.events[-1]["seq"] if self.events else 0
        self.events.extend(e for e in list(rt.events) if e["seq"] > last)
        if self.console_alive and k % KEEPALIVE_TICKS == 0:
            self.send("STATUS", "viewer")
        self._left -= 1
        if self._left <= 0:
            self._done.release()
            self._go.acquire()

    # -------------------------------------------------------------------------------- the thread
    def _run(self) -> None:
        try:
            self.rig.run()
        except BaseException as exc:  # noqa: BLE001 - reported by step()
            self.error = exc
        finally:
            self.finished = True
            self._done.release()

    def _wait(self) -> None:
        if not self._done.acquire(timeout=120.0):
            raise AssertionError("the runtime thread did not come back within 120 s")
        if self.error is not None:
            raise AssertionError(f"the runtime failed: {self.error!r}") from self.error

    def step(self, n: int) -> None:
        if self.finished:
            raise AssertionError("the run ended early (its duration)")
        self._left = int(n)
        self._go.release()
        self._wait()
        self._drain_answers()

    def step_until(self, pred, max_ticks: int) -> None:
        for _ in range(max_ticks):
            if pred(self):
                return
            self.step(1)

    def close(self) -> None:
        if not self.finished:
            self.rt.request_exit()
            self._left = 1 << 30
            self._go.release()
        self._th.join(60.0)
        self._sock.close()

    # -------------------------------------------------------------------------------- the operator
    def send(self, cmd: str, role: str = "operator", **fields) -> tuple:
        s = self._sess[role]
        self._sock.sendto(s.message(cmd, **fields), ("127.0.0.1", self.port))
        key = (cmd, role, s.sid, s.ctr)
        self._outbox.append(key)
        return key

    def _drain_answers(self) -> None:
        while True:
            try:
                d = self._sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                return
            a = json.loads(verify(self.rig.key, d, max_body=MAX_ANSWER))
            self.answers[(a.get("sid"), a.get("ctr"))] = a

    @property
    def state(self) -> str:
        return self.rt.sup.state.value


# ------------------------------------------------------------------------------------ the runtime machine
ROLES = st.sampled_from(["operator", "operator", "operator", "engineer", "viewer"])
TICKS = st.integers(1, 60)


class RuntimeMachine(RuleBasedStateMachine):
    def __init__(self) -> None:
        super().__init__()
        self.dir = Path(tempfile.mkdtemp(prefix="b9-"))
        # the run's length: at most ~600 ticks (3 s) a step (the shortcuts wait for READY)
        self.ls = Lockstep(self.dir, offset_m=0.02, duration_s=10.0 + 3.0 * _STEPS)
        rt = self.ls.rt
        self.T, self.v_max, self.a_max = rt.T, rt.v_max, rt.a_max
        self.z_home, self.ranges = rt.z_home, rt.setpoint_ranges
        self.cur = {"i": 0, "ii": 0, "iii": 0, "iv": 0, "lease": 0, "events": 0}
        # (ii)'s model, from the ticks seen
        self.t_reset = -math.inf  # the last tick an operator's RESET was read
        self.rest_axis = [-math.inf] * 3  # F8: per drive, at rest from this time on (see (ii))
        self.rest_from: float | None = -math.inf  # the legs must be at rest from this time until HOMING
        self.t_msg = -math.inf  # the last tick an authenticated message was read
        self.start_while_latched: list = []  # (tick, key)
        self.enable_at = [-10 ** 9] * 3  # the tick a drive's control word last became a moving one

    def teardown(self) -> None:
        self.ls.close()
        shutil.rmtree(self.dir, ignore_errors=True)

    # -------------------------------------------------------------------------------- rules
    @rule(cmd=st.sampled_from(["START", "STOP", "HOLD", "HOME", "RESET"]), role=ROLES, n=TICKS)
    def command(self, cmd, role, n):
        self.ls.send(cmd, role)
        self.ls.step(n)

    @rule(a=st.floats(-0.4, 0.4), b=st.floats(-0.4, 0.4), dz=st.floats(-0.04, 0.04), dur=st.floats(0.2, 3.0),
          role=st.sampled_from(["engineer", "engineer", "operator"]), via_home=st.booleans(), n=TICKS)
    def setpoint(self, a, b, dz, dur, role, via_home, n):
        """The engineer's set-point (α, β as fractions of their limits, z from home); ``via_home``: HOME
        and wait for READY first (at most 2 s)."""
        if via_home:
            self.ls.send("HOME")
            self.ls.step(1)
            self.ls.step_until(lambda ls: ls.state != "HOMING", 400)
        r = self.ranges
        self.ls.send("SETPOINT", role, alpha_rad=a * r["alpha_max_rad"], beta_rad=b * r["beta_max_rad"],
                     z_m=self.z_home + dz, duration_s=dur)
        self.ls.step(n)

    @rule(n=TICKS)
    def home_then_start(self, n):
        """HOME, wait for READY (at most 2 s), START: the way to the moving states."""
        self.ls.send("HOME")
        self.ls.step(1)
        self.ls.step_until(lambda ls: ls.state != "HOMING", 400)
        self.ls.send("START")
        self.ls.step(n)

    @rule(n=TICKS)
    def reset_home_start(self, n):
        """RESET, wait for OFF (at most 0.6 s), then HOME and START as above."""
        self.ls.send("RESET")
        self.ls.step(1)
        self.ls.step_until(lambda ls: ls.state not in LATCH_STATES, 120)
        self.home_then_start(n)

    @rule(axis=st.integers(0, 2), n=TICKS)
    def drive_fault(self, axis, n):
        self.ls.sd.inject_fault(axis)
        self.ls.step(n)

    @rule(axis=st.integers(0, 2), n=TICKS)
    def drive_fault_cause_gone(self, axis, n):
        self.ls.sd.clear_fault_injection(axis)
        self.ls.step(n)

    @precondition(lambda self: self.ls.state not in MOVING and self.ls.sd.fault.any())
    @rule(n=TICKS)
    def power_cycle_faulted_drives(self, n):
        """A maintainer switches the faulted drives off and on (their causes removed) while the runtime is
        stopped: the only way out of a drive fault while F1 stands. Outside the drives' cycle, so (iv) does
        not take it for a reset."""
        sd = self.ls.sd
        for i in np.flatnonzero(sd.fault):
            sd.clear_fault_injection(int(i))
            sd.fault[i] = 0
        self.ls.step(n)

    @rule(axis=st.integers(0, 2), lost=st.integers(1, 40), request=st.booleans(), n=TICKS)
    def drive_answers_lost(self, axis, lost, request, n):
        self.ls.bus.lose(axis, lost, request=request)
        self.ls.step(n)

    @rule(s=st.floats(0.05, 1.5), n=TICKS)
    def mru_silence(self, s, n):
        self.ls.mru.silent_until = self.ls.rig.clock.now() + s
        self.ls.step(n)

    @rule(alive=st.booleans(), n=st.integers(1, 200))
    def console(self, alive, n):
        """The console's keepalive stops (its lease is lost: the deadman) or comes back."""
        self.ls.console_alive = alive
        self.ls.step(n)

    @precondition(lambda self: self.ls.state in ("COMPENSATING", "SETPOINT"))
    @rule(n=st.integers(60, 160))
    def lease_lost_while_moving(self, n):
        """The console dies while the deck moves under its command, and nobody else talks for ``n``
        ticks (the deadman, 100 ticks, expires in most)."""
        self.ls.console_alive = False
        self.ls.step(n)

    @rule(c1=st.sampled_from(["START", "STOP", "HOLD", "HOME", "RESET"]), r1=ROLES,
          c2=st.sampled_from(["START", "STOP", "HOLD", "HOME", "RESET"]), r2=ROLES, n=TICKS)
    def two_clients_at_once(self, c1, r1, c2, r2, n):
        """Two clients' commands read in the same tick."""
        self.ls.send(c1, r1)
        self.ls.send(c2, r2)
        self.ls.step(n)

    @rule(n=st.integers(1, 200))
    def wait(self, n):
        self.ls.step(n)

    # -------------------------------------------------------------------------------- helpers
    def _new(self, name: str) -> list:
        ticks = self.ls.ticks
        i = self.cur[name]
        self.cur[name] = len(ticks)
        return ticks[i:]

    def _prev(self, k: int) -> Tick | None:
        return self.ls.ticks[k - 1] if k > 0 else None

    @staticmethod
    def _delivered(tk: Tick, cmd: str, roles=OPERATOR) -> bool:
        return any(c == cmd and r in roles for c, r, _, _ in tk.msgs)

    # -------------------------------------------------------------------------------- invariants
    @invariant()
    def i_motion_commands_only_when_moving_and_enabled(self):
        for tk in self._new("i"):
            p = self._prev(tk.k)
            for j in range(3):
                if _word_moves(tk.ctrl_reg[j]) and not (p is not None and _word_moves(p.ctrl_reg[j])):
                    self.enable_at[j] = tk.k
            # the control word written while latched or not moving never lets a drive follow
            if tk.latched or tk.state not in MOVING:
                for w in tk.words:
                    assert not (w.get("enable") and not w.get("quick_stop")), (tk.k, tk.state, w)
            if p is None:
                continue
            for j in range(3):
                moved = tk.sp_reg[j] != p.sp_reg[j]
                if not (moved and _word_moves(tk.ctrl_reg[j])):
                    continue
                assert tk.state in MOVING and not tk.latched, (tk.k, tk.state, j, "motion command while not moving")
                ok = all(tk.rep_enabled) and not any(tk.rep_fault)
                assert ok, (tk.k, tk.state, j, tk.rep_enabled, tk.rep_fault, self.enable_at,
                            "motion command to drives that do not all report enabled")

    @invariant()
    def ii_after_a_stop_nothing_moves_until_reset_home_start(self):
        ticks = self.ls.ticks
        for tk in self._new("ii"):
            p = self._prev(tk.k)
            ps = p.state if p is not None else None
            if tk.k == 0:
                assert tk.state == "OFF" and not tk.latched
            if self._delivered(tk, "RESET"):
                self.t_reset = tk.t
            if self._delivered(tk, "STOP", roles={"viewer", "operator", "engineer"}):
                # (a RESET read in the same tick is refused: the STOP stands)
                assert tk.latched and tk.state in LATCH_STATES, (tk.k, tk.state, "a STOP did not latch")
            if tk.state not in MOVING and p is not None and ps in MOVING:
                self.rest_from = tk.t + REST_S
            if tk.latched:
                assert tk.state in LATCH_STATES, (tk.k, tk.state, "latched in a moving state")
            if p is not None and p.latched and self._delivered(tk, "START"):
                for key in tk.msgs:
                    if key[0] == "START" and key[1] in OPERATOR:
                        self.start_while_latched.append((tk.k, key))
            if p is not None:
                # a RESET acts in its tick, or up to 0.5 s later once the drives' faults have cleared
                reset_ok = tk.t - self.t_reset <= PENDING_RESET_S + TOL
                can = _reachable(ps, tk.msgs, reset_ok)
                assert tk.state in can, (tk.k, ps, tk.state, [m[:2] for m in tk.msgs], reset_ok, "a transition the "
                                         "commands read in this tick do not allow")
            # the legs: at rest within the quick stop after a latch, and until the next HOMING (a control
            # word lost on a dead link is sent again: every drive, the dead link's too once it is back)
            if tk.state in MOVING:
                self.rest_from = None
            elif self.rest_from is not None and tk.t >= self.rest_from:
                v = [abs(tk.vel[j]) for j in range(3) if tk.t >= self.rest_axis[j]]
                assert max(v, default=0.0) < 1e-6, (tk.k, tk.state, tk.vel, tk.ctrl_reg, "legs moving after a stop")
        # a START while latched: refused, in the event log and in its answer
        left = []
        for k, key in self.start_while_latched:
            tk = ticks[k]
            evs = [e for e in self.ls.events if e["t"] == tk.t and e["code"] == "START_IGNORED"]
            assert evs and all("reset first" in e["text"] for e in evs), (k, [e["code"] for e in self.ls.events
                                                                               if e["t"] == tk.t])
            a = self.ls.answers.get((key[2], key[3]))
            if a is None:
                left.append((k, key))  # answered at the end of that tick: read with the next step
                continue
            assert a["ok"] is False and "reset first" in a["error"], a
        self.start_while_latched = left

    @invariant()
    def iii_commanded_speed_and_acceleration_within_limits(self):
        ticks = self.ls.ticks
        vT, aT2 = self.v_max * self.T * (1 + TOL), self.a_max * self.T ** 2 * (1 + TOL)
        for tk in self._new("iii"):
            k = tk.k
            if k < 2:
                continue
            m2, m1, m0 = ticks[k - 2].mode, ticks[k - 1].mode, tk.mode
            if m0 in STOP_MODES or m1 in STOP_MODES:
                continue
            d1 = tk.sp - ticks[k - 1].sp
            assert np.max(np.abs(d1)) <= vT, (k, m1, m0, d1 / self.T, "commanded speed above v_max")
            if m2 not in STOP_MODES:  # every mode and every switch between them (F2, F3, F5, F6 fixed)
                d2 = tk.sp - 2 * ticks[k - 1].sp + ticks[k - 2].sp
                assert np.max(np.abs(d2)) <= aT2, (k, m2, m1, m0, d2 / self.T ** 2, "second difference above a_max T^2")

    @invariant()
    def iv_fault_reset_only_on_a_rising_edge(self):
        assert not self.ls.edges.violations, self.ls.edges.violations[:3]
        for tk in self._new("iv"):
            p = self._prev(tk.k)
            resets = [w for w in tk.words if w.get("fault_reset")]
            if resets:
                assert self._delivered(tk, "RESET"), (tk.k, "fault reset without an operator's RESET")
                assert (p is not None and p.latched) or tk.latched or any(tk.rep_fault), \
                    (tk.k, tk.state, "fault reset outside a stop")

    @invariant()
    def lease_loss_holds_within_the_deadman(self):
        for tk in self._new("lease"):
            if tk.msgs:
                self.t_msg = tk.t
            if tk.state in ("COMPENSATING", "SETPOINT"):
                silent = tk.t - self.t_msg
                assert silent <= DEADMAN_S + TOL, (tk.k, tk.state, silent, "no HOLD after the deadman")

    @invariant()
    def the_event_log_has_no_gap(self):
        seqs = [e["seq"] for e in self.ls.events[max(self.cur["events"] - 1, 0):]]
        assert all(b == a + 1 for a, b in zip(seqs, seqs[1:])), "events missed between two ticks"
        self.cur["events"] = len(self.ls.events)


# no shrinking unless asked (HELIDECK_B9_SHRINK=1): a shrink of these examples takes minutes on a busy
# machine; the failing sequence is printed as found
_PHASES = tuple(Phase) if os.environ.get("HELIDECK_B9_SHRINK") else (Phase.explicit, Phase.reuse, Phase.generate)
# derandomized: the suite runs the same examples every time (a seed of hypothesis's own, from the test);
# HELIDECK_B9_RANDOM=1 explores new ones
_DERANDOMIZE = os.environ.get("HELIDECK_B9_RANDOM") != "1"
RuntimeMachine.TestCase.settings = settings(max_examples=_EXAMPLES, stateful_step_count=_STEPS, deadline=None,
                                            database=None, phases=_PHASES, suppress_health_check=list(HealthCheck),
                                            derandomize=_DERANDOMIZE)
test_runtime_stateful = RuntimeMachine.TestCase


# ------------------------------------------------------------------------------------ the drives' model
class DriveModelMachine(RuleBasedStateMachine):
    """(iv) on the drives' model alone, with the bits the runtime never produces: the fault-reset bit held
    high, raised with the cause still present, raised and dropped between two cycles; faults injected and
    their causes removed; set-points; heartbeats, or none (the watchdog); lost answers and dead links.
    Besides (iv): a drive is enabled only when its control word asks it and it has no fault."""

    def __init__(self) -> None:
        super().__init__()
        from helideck.io.drives import LockstepDrives, SimDrives

        self.clk = VirtualClock()
        self.sd = SimDrives(initial_m=(0.6, 0.6, 0.6), v_max=0.5, a_max=30.0, lo_m=0.3, hi_m=0.9)
        self.bus = LockstepDrives(self.sd, self.clk)
        self.bus.configure(100)
        self.edges = EdgeWatch(self.sd)
        self.sp = np.full(3, 0.6)

    @rule(enable=st.booleans(), quick_stop=st.booleans(), fault_reset=st.booleans())
    def control_word(self, enable, quick_stop, fault_reset):
        self.bus.control(enable=enable, quick_stop=quick_stop, fault_reset=fault_reset)

    @rule(axis=st.integers(0, 2), held=st.booleans(), gone=st.booleans(), enable=st.booleans(),
          hold_ms=st.integers(0, 20), drop=st.booleans())
    def fault_then_reset(self, axis, held, gone, enable, hold_ms, drop):
        """A fault on an axis while the reset bit is already high (``held``: no edge comes) or low, its
        cause gone or not, then the bit raised (an edge, unless held) for ``hold_ms`` (0: dropped again
        before the next cycle when ``drop``), and dropped or left high."""
        if held:
            self.bus.control(enable=enable, fault_reset=True)
            self._run(5, True)
        self.sd.inject_fault(axis)
        self._run(5, True)
        if gone:
            self.sd.clear_fault_injection(axis)
        if not held:
            self.bus.control(enable=enable)
            self._run(5, True)
            self.bus.control(enable=enable, fault_reset=True)
        if hold_ms:
            self._run(hold_ms, True)
        if drop:
            self.bus.control(enable=enable)

    @rule(axis=st.integers(0, 2))
    def fault(self, axis):
        self.sd.inject_fault(axis)

    @rule(axis=st.one_of(st.none(), st.integers(0, 2)))
    def cause_gone(self, axis):
        """One axis's injected cause goes away, or every axis's (None)."""
        for i in ([axis] if axis is not None else range(3)):
            self.sd.clear_fault_injection(i)

    @rule(d=st.lists(st.floats(-0.1, 0.1), min_size=3, max_size=3))
    def setpoint(self, d):
        self.sp = np.clip(self.sp + np.array(d), 0.35, 0.85)

    @rule(axis=st.integers(0, 2), n=st.integers(1, 30), request=st.booleans())
    def lost(self, axis, n, request):
        self.bus.lose(axis, n, request=request)

    @rule(ms=st.integers(1, 60), heartbeat=st.booleans())
    def run(self, ms, heartbeat):
        """``ms`` of the drives' time, one exchange every 5 ms (with the heartbeat) or reads only (none)."""
        self._run(ms, heartbeat)

    def _run(self, ms, heartbeat):
        for _ in range(max(1, ms // 5)):
            self.clk.advance(0.005 if ms >= 5 else ms * 1e-3)
            if heartbeat:
                self.bus.cycle(self.sp)
            else:
                self.bus.read()

    @invariant()
    def iv_a_fault_clears_only_on_a_rising_edge_with_its_cause_gone(self):
        assert not self.edges.violations, self.edges.violations[:3]

    @invariant()
    def enabled_only_when_asked_and_not_faulted(self):
        sd = self.sd
        for i in range(3):  # as of the drives' last cycle (a word written since is read by the next)
            if sd.enabled[i]:
                assert self.edges.seen[i] & CONTROL["ENABLE"] and sd.fault[i] == 0, (i, self.edges.seen, sd.fault)


DriveModelMachine.TestCase.settings = settings(max_examples=100, stateful_step_count=30, deadline=None, database=None,
                                               derandomize=_DERANDOMIZE,
                                               phases=_PHASES, suppress_health_check=list(HealthCheck))
test_drive_model_stateful = DriveModelMachine.TestCase


# ------------------------------------------------------------------------------------ the known bugs
# Each is a deterministic lockstep run on the plain rig (``LockstepRig``: the drives' model at 1 ms) that
# asserts what the criterion asks; each failed before its fix (the "Got:" of its docstring).
def _rig(tmp_path, *, duration_s, offset_m=0.0, **over):
    port = free_port()
    cfg = config(tmp_path, runtime={"commands": [], "control_port": port, "deadman_s": 0.0, **over},
                 record={"enabled": False})
    return LockstepRig(tmp_path, cfg=cfg, duration_s=duration_s, drives_offset_m=offset_m)


def _commands(rig) -> tuple:
    """Per tick: (t from the start, mode, the commanded set-points), from the loop itself."""
    out = []
    rig.each_tick.append(lambda r: out.append((r.clock.now() - r.rt._t0, r.rt.sup.mode(r.clock.now()).value,
                                               r.rt._L_cmd_now.copy())))
    return out


def _second_differences(rows, modes) -> float:
    """The largest |second difference| of the set-points over ticks whose three modes are in ``modes``,
    in units of a_max T^2 (a_max T^2 of the rig's runtime is 1)."""
    worst = 0.0
    for a, b, c in zip(rows, rows[1:], rows[2:]):
        if a[1] in modes[0] and b[1] in modes[1] and c[1] in modes[2]:
            worst = max(worst, float(np.max(np.abs(c[2] - 2 * b[2] + a[2]))))
    return worst


def _hold_when_fast(rig, rows, then: str) -> None:
    """After 1 s (the fade-in of 0.5 s done), an operator HOLD once the command moves at 0.3 v_max or more, and
    ``then`` three ticks later (the hold still braking)."""
    fast = (lambda r: len(rows) > 2 and rows[-1][0] > 1.0 and rows[-1][1] == "TRACK"
            and np.max(np.abs(rows[-1][2] - rows[-2][2])) >= 0.3 * r.rt.v_max * r.rt.T)
    rig.at(fast, lambda r: r.send("HOLD"))
    for _ in range(2):
        rig.at(lambda r: True, lambda r: None)
    rig.at(lambda r: True, lambda r: r.send(then))


def _home_and_start(rig):
    rig.at(0.05, lambda r: r.send("HOME"))
    rig.at(rig.in_state("READY"), lambda r: r.send("START"))


def test_f1_a_reset_clears_a_drive_fault_whose_cause_is_gone(tmp_path):
    """A drive fault while compensating, its cause removed, then RESET: the drives' fault reset must reach
    the drive, the supervisor's reset follows (OFF). Got: RESET_REFUSED 0.5 s later ("a drive fault is
    present"), the drive still INJECTED-faulted, FAULT for good."""
    rig = _rig(tmp_path, duration_s=3.5)
    _home_and_start(rig)
    rig.at(1.5, lambda r: r.sd.inject_fault(1))
    rig.at(2.0, lambda r: r.sd.clear_fault_injection(1))
    rig.at(2.3, lambda r: r.send("RESET"))
    rig.run()
    c = [e["code"] for e in rig.rt.events]
    assert "DRIVE_FAULT" in c and "RESET_REFUSED" not in c, c
    assert rig.summary["state"] == "OFF" and not rig.sd.fault.any()


def test_f2_compensating_commands_stay_within_the_acceleration_limit(tmp_path):
    """(iii) in a plain compensating run (the calm scenario, no fault): the set-points' second difference
    within a_max T^2. Got: over 12 a_max T^2 in 3 s (a velocity step of 0.3 m/s in one tick; 64 a_max T^2,
    a step of 1.6 m/s, within 12 s)."""
    rig = _rig(tmp_path, duration_s=3.0)
    rows = _commands(rig)
    _home_and_start(rig)
    rig.run()
    lim = rig.rt.a_max * rig.rt.T ** 2
    track = {"TRACK"}
    assert _second_differences(rows, (track, track, track)) <= lim * (1 + TOL)


def test_f3_start_while_a_hold_still_brakes_keeps_the_acceleration_limit(tmp_path):
    """An operator HOLD while the command moves at 0.3 v_max or more, START 15 ms later (the hold still
    braking): the second difference across the switch within a_max T^2. Got: about 10 a_max T^2."""
    rig = _rig(tmp_path, duration_s=2.5, fade_s=0.5)
    rows = _commands(rig)
    _home_and_start(rig)
    _hold_when_fast(rig, rows, "START")
    rig.run()
    hold, track = {"HOLD_POSITION"}, {"TRACK"}
    lim = rig.rt.a_max * rig.rt.T ** 2
    assert max(_second_differences(rows, (hold, hold, track)), _second_differences(rows, (hold, track, track))) \
        <= lim * (1 + TOL)


def test_f4_no_motion_command_before_every_drive_reports_enabled(tmp_path):
    """HOME from OFF with the legs 20 mm from home: no set-point change reaches a drive before every
    drive's answer shows it enabled. Got: the first two ticks of the ramp go out unacknowledged."""
    rig = _rig(tmp_path, duration_s=0.4, offset_m=0.02)
    seen = []
    cycle = rig.bus.cycle
    last = {"sp": None, "ans": None}

    def cycle_(positions):
        sp = np.array(positions, float)
        if last["sp"] is not None and np.any(sp != last["sp"]):
            seen.append(last["ans"] is not None and all(s is not None and s.enabled for _, s in last["ans"]))
        last["sp"] = sp
        last["ans"] = cycle(positions)
        return last["ans"]

    rig.bus.cycle = cycle_
    rig.at(0.05, lambda r: r.send("HOME"))
    rig.run()
    assert seen and all(seen), seen[:5]


def test_f5_home_while_a_hold_still_brakes_keeps_the_speed_and_acceleration_limits(tmp_path):
    """An operator HOLD while the command moves at 0.3 v_max or more, HOME 15 ms later (the hold still
    braking): the set-points stay within v_max T per tick and a_max T^2 in second difference across the
    switch. Got: a second difference of about 25 a_max T^2 (from a hold braking at full speed: a step of
    4 v_max T and 200 a_max T^2)."""
    rig = _rig(tmp_path, duration_s=2.5, fade_s=0.5)
    rows = _commands(rig)
    _home_and_start(rig)
    _hold_when_fast(rig, rows, "HOME")
    rig.run()
    T, v_max, a_max = rig.rt.T, rig.rt.v_max, rig.rt.a_max
    i = next(k for k, r in enumerate(rows) if r[1] == "HOMING" and k > 100)
    step = float(np.max(np.abs(rows[i][2] - rows[i - 1][2])))
    d2 = max(float(np.max(np.abs(rows[j][2] - 2 * rows[j - 1][2] + rows[j - 2][2]))) for j in (i, i + 1))
    assert step <= v_max * T * (1 + TOL) and d2 <= a_max * T ** 2 * (1 + TOL), \
        (step / (v_max * T), d2 / (a_max * T * T))


def test_f6_a_short_setpoint_keeps_the_acceleration_limit(tmp_path):
    """An engineer's SETPOINT of 30 mm heave in 0.2 s (accepted: within the speed check): its quintic's
    second difference within a_max T^2, or the set-point refused. Got: about 1.6 a_max T^2."""
    rig = _rig(tmp_path, duration_s=0.8)
    rows = _commands(rig)
    rig.at(0.05, lambda r: r.send("HOME"))
    rig.at(rig.in_state("READY"), lambda r: r.send("SETPOINT", role="engineer", alpha_rad=0.0, beta_rad=0.0,
                                                   z_m=r.rt.z_home + 0.03, duration_s=0.2))
    rig.run()
    sp = {"SETPOINT"}
    assert "SETPOINT" in [e["code"] for e in rig.rt.events]
    assert _second_differences(rows, (sp, sp, sp)) <= rig.rt.a_max * rig.rt.T ** 2 * (1 + TOL)


def test_f7_a_reset_read_with_a_stop_is_refused_and_the_stop_stands(tmp_path):
    """A viewer's STOP and an operator's RESET read in the same tick, READY at rest: the STOP wins. It
    latches and stays latched; the RESET is not applied and its signed answer says so ("a STOP came in
    the same tick: reset again"). Before the fix (finding F7) the supervisor took both, the RESET
    clearing the STOP it came with, and the RESET was answered "nothing to reset", decided before the
    STOP was applied."""
    rig = _rig(tmp_path, duration_s=0.6)
    rig.at(0.05, lambda r: r.send("HOME"))

    def both(r):
        r.send("STOP", role="viewer")
        r.send("RESET")

    rig.at(lambda r: r.state() == "READY" and r.clock.now() - r.rt._t0 > 0.3, both)
    rig.run()
    codes = [e["code"] for e in rig.rt.events]
    assert "STOP" in codes and "RESET" not in codes, codes
    assert rig.summary["latched"] == ["STOP"], rig.summary
    ans = [a for a in rig.answers() if a.get("value") == "RESET" or "reset" in str(a.get("error", ""))]
    assert ans and not any(a["ok"] for a in ans) and all("same tick" in a["error"] for a in ans), ans


def test_f8_every_drive_is_disabled_in_fault_after_a_dead_link_comes_back(tmp_path):
    """A dead link to drive 1 for 75 ms while compensating (below the drive's 100 ms watchdog): COMM_LOST,
    a quick stop, FAULT. The quick stop and the disable written while the link was dead never reach drive
    1, and the runtime writes a control word only when the one it wants changes: drive 1 stays enabled
    (control word ENABLE, no quick stop) in FAULT, following the runtime's set-points (which follow the
    measured legs), until a RESET; its status says enabled and nothing checks it."""
    rig = _rig(tmp_path, duration_s=3.0)
    seen = []
    rig.each_tick.append(lambda r: seen.append((r.clock.now() - r.rt._t0, r.state(), r.sd.enabled.copy(),
                                                [int(r.sd._get_hr(i, HR["CONTROL"])[0]) for i in range(3)])))
    _home_and_start(rig)
    rig.at(2.0, lambda r: r.bus.lose(0, 15, request=True))
    rig.run()
    assert rig.summary["state"] == "FAULT" and "COMM_LOST" in rig.summary["latched"]
    late = [(round(t, 3), en.tolist(), w) for t, st_, en, w in seen if t > 2.3 and st_ == "FAULT" and en.any()]
    assert not late, late[:2]  # (t, drives enabled, their control words)
