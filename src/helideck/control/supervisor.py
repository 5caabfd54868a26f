"""The safety supervisor of the control runtime (issue 9, part 5): a state machine, pure logic.

**The software is not the safety function.** The hardwired emergency stop (which removes drive power
through a safety relay) and the drives' own safe stop (STO/quick stop, and their communication
watchdog) are. This supervisor stops the platform in an orderly way when it can, keeps the three
legs coordinated (one stopped leg tilts the deck), and refuses to restart without an explicit reset
and start; it must never be the only thing between a fault and a moving deck.

States (:class:`State`)::

    OFF --HOME--> HOMING --homed--> READY --START--> COMPENSATING <--> HOLD
     ^                                 |  ^                |             |
     |                       SETPOINT  v  | START          |             |
     |                                SETPOINT ------------+--HOLD-------+
     |                                                     |             |
     |                                   (limit, comm lost, drive fault, STOP: from any state)
     |                                                     v             v
     +------------- RESET (causes cleared) ------------ QUICK_STOP --stopped--> FAULT (a fault)
                                                        (latched; stays there after an operator STOP)

* **STOP** is accepted in every state and latches: QUICK_STOP, all three axes, then the stop stays
  latched. Nothing restarts without **RESET** (accepted only once every cause has cleared: drives
  talking, no drive fault) and then HOME and START: RESET goes to OFF.
* **MRU stale or invalid** while compensating: HOLD (the legs hold their last reference for
  ``hold_s``, then ramp to neutral within the velocity and acceleration limits, :func:`ramp_step`).
  With ``mru_recovery="rearm"`` (the default, REFERENCES.md A1: no auto-resume) the MRU's return is
  announced (``MRU_BACK``) once it has been good for ``recover_s`` and the operator's START resumes
  compensation (with its fade-in); with ``"auto"`` it returns to COMPENSATING on its own.
* **External trips** (:meth:`Supervisor.trip`: the runtime's loop watchdog, a fatal error) latch a
  stop like a limit; :meth:`Supervisor.restore_latch` starts a supervisor latched (FAULT) with the
  causes a previous run persisted: a restart never moves before an authorised RESET.
* **Operator HOLD** (the console's lease lost, or the operator's HOLD) from COMPENSATING or SETPOINT:
  HOLD that holds the position until the operator's START (compensation, with its fade-in), SETPOINT
  or HOME (back to neutral); it never resumes on its own.
* **SETPOINT** (the engineer's α, β, z target and rest-to-rest duration, the thesis's LabVIEW panel)
  from READY, SETPOINT or an operator HOLD: the runtime moves along the trajectory and holds the target.
  HOME from READY, SETPOINT or an operator HOLD returns to neutral (HOMING, then READY).
* **Drive communication lost** (any axis): QUICK_STOP of all axes, latched, then FAULT.
* **One actuator faulted**: a coordinated QUICK_STOP of all three, then FAULT.
* **Limits** on stroke, speed, force, tracking error and singularity margin: crossing a pre-warning
  band raises a warning event (once per crossing); crossing the limit trips QUICK_STOP (latched, FAULT).
* **Drive watchdog** must be configured non-zero: :class:`SupervisorConfig` refuses otherwise, so the
  runtime refuses to start.

:meth:`Supervisor.step` takes the operator's commands and the measured inputs of one control tick and
returns the state, the output mode (what the runtime may send to the drives) and the events of the
tick. No clock, no I/O: the runtime passes its monotonic time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import Enum

import numpy as np

from helideck.errors import ParameterError, check_positive

__all__ = ["State", "Command", "Mode", "MOVING_STATES", "SupervisorConfig", "Inputs", "Event", "Supervisor", "ramp_step",
           "track_step"]


class State(str, Enum):
    OFF = "OFF"
    HOMING = "HOMING"
    READY = "READY"
    COMPENSATING = "COMPENSATING"
    HOLD = "HOLD"
    QUICK_STOP = "QUICK_STOP"
    FAULT = "FAULT"
    SETPOINT = "SETPOINT"  # last: the recorded state codes of older recordings keep their meaning


#: states in which the drives may move (limits checked, a stop quick-stops)
MOVING_STATES = (State.HOMING, State.READY, State.COMPENSATING, State.HOLD, State.SETPOINT)


class Command(str, Enum):
    HOME = "HOME"
    START = "START"
    STOP = "STOP"
    RESET = "RESET"
    HOLD = "HOLD"
    SETPOINT = "SETPOINT"


class Mode(str, Enum):
    """What the runtime may send to the drives this tick."""

    DISABLED = "DISABLED"  # drives disabled (no torque)
    HOMING = "HOMING"  # the homing move
    HOLD_POSITION = "HOLD_POSITION"  # hold the measured/last reference
    TRACK = "TRACK"  # follow the compensation reference
    RAMP_NEUTRAL = "RAMP_NEUTRAL"  # ramp to the neutral (home) lengths within the limits
    QUICK_STOP = "QUICK_STOP"  # the drives' quick stop, all axes
    SETPOINT = "SETPOINT"  # follow the engineer's set-point trajectory


@dataclass(frozen=True)
class SupervisorConfig:
    """Limits (SI) and timings; pre-warnings at ``warn_fraction`` of each limit.

    ``leg_min_m``/``leg_max_m``: the stroke (hard) limits; ``speed_max_m_s``, ``force_max_N``,
    ``tracking_max_m``: per-axis magnitudes; ``singularity_min``: the smallest allowed margin (e.g. the
    inverse condition number); ``drive_watchdog_s``: the drives' own communication watchdog (must be
    > 0); ``hold_s``: how long HOLD holds before ramping to neutral; ``recover_s``: how long the MRU
    must be good again before HOLD returns to COMPENSATING; ``stopped_speed_m_s``: below it an axis
    counts as stopped.
    """

    leg_min_m: float
    leg_max_m: float
    speed_max_m_s: float
    force_max_N: float
    tracking_max_m: float
    singularity_min: float
    drive_watchdog_s: float
    warn_fraction: float = 0.9
    hold_s: float = 0.5
    recover_s: float = 1.0
    stopped_speed_m_s: float = 1e-3
    mru_recovery: str = "rearm"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.drive_watchdog_s) and self.drive_watchdog_s > 0):
            raise ParameterError("drive_watchdog_s", self.drive_watchdog_s,
                                 "> 0 s (the drives' communication watchdog must be enabled)")
        for n in ("speed_max_m_s", "force_max_N", "tracking_max_m", "leg_max_m", "leg_min_m"):
            check_positive(n, getattr(self, n))
        if not self.leg_min_m < self.leg_max_m:
            raise ParameterError("leg_min_m", self.leg_min_m, f"< leg_max_m = {self.leg_max_m}")
        if not 0.0 < self.warn_fraction < 1.0:
            raise ParameterError("warn_fraction", self.warn_fraction, "within (0, 1)")
        check_positive("singularity_min", self.singularity_min, strict=False)
        check_positive("hold_s", self.hold_s, strict=False)
        check_positive("recover_s", self.recover_s, strict=False)
        check_positive("stopped_speed_m_s", self.stopped_speed_m_s)
        if self.mru_recovery not in ("rearm", "auto"):
            raise ParameterError("mru_recovery", self.mru_recovery, "'rearm' or 'auto'")


@dataclass(frozen=True)
class Inputs:
    """One tick's measurements: ``t`` monotonic [s]; per axis (3,) lengths [m], speeds [m/s], forces [N],
    tracking errors [m], ``comm_ok`` (the drive answered within its deadline), ``drive_fault``; the MRU
    sample in force is valid and fresh (``mru_ok``); ``homed`` (the homing move has finished);
    ``singularity_margin`` of the current pose."""

    t: float
    lengths: tuple = (0.0, 0.0, 0.0)
    speeds: tuple = (0.0, 0.0, 0.0)
    forces: tuple = (0.0, 0.0, 0.0)
    tracking: tuple = (0.0, 0.0, 0.0)
    comm_ok: tuple = (True, True, True)
    drive_fault: tuple = (False, False, False)
    mru_ok: bool = True
    homed: bool = False
    singularity_margin: float = 1.0


@dataclass(frozen=True)
class Event:
    """A supervisor event: ``code`` (stable, machine-readable), ``text``, the time and the states."""

    t: float
    code: str
    text: str
    state_from: str
    state_to: str
    severity: str = "info"  # info | warning | stop | fault


@dataclass
class _Latch:
    causes: list = field(default_factory=list)
    fault: bool = False


class Supervisor:
    """The state machine (module docstring). Not thread-safe: one control loop owns it."""

    def __init__(self, config: SupervisorConfig) -> None:
        if not isinstance(config, SupervisorConfig):
            raise ParameterError("config", type(config).__name__, "a SupervisorConfig")
        self.config = config
        self.state = State.OFF
        self._latch: _Latch | None = None
        self._hold_since: float | None = None
        self._mru_good_since: float | None = None
        self._operator_hold = False
        self._warned: set = set()
        self._mru_back = False  # rearm: the MRU is good again after a loss, START resumes

    def trip(self, t: float, code: str, text: str, *, fault: bool = True) -> list:
        """Latch a stop from outside the state machine (the loop watchdog, a fatal error); its events."""
        events: list = []
        if code not in self.latch_causes:
            self._trip(float(t), code, text, events, fault=fault)
        return events

    def restore_latch(self, t: float, causes, text: str) -> list:
        """Start latched in FAULT with ``causes`` (a previous run's persisted latch); its events."""
        events: list = []
        self._latch = _Latch(causes=[str(c) for c in causes], fault=True)
        self._go(State.FAULT, float(t), "RESTART_LATCHED", text, "fault", events)
        return events

    # ------------------------------------------------------------------------------------------ helpers
    @property
    def latched(self) -> bool:
        return self._latch is not None

    @property
    def latch_causes(self) -> tuple:
        return tuple(self._latch.causes) if self._latch else ()

    def _go(self, new: State, t: float, code: str, text: str, severity: str, events: list) -> None:
        events.append(Event(t, code, text, self.state.value, new.value, severity))
        if new is not State.HOLD:
            self._operator_hold = False
            self._mru_back = False
        self.state = new

    def _trip(self, t: float, code: str, text: str, events: list, *, fault: bool) -> None:
        if self._latch is None:
            self._latch = _Latch()
        self._latch.causes.append(code)
        self._latch.fault = self._latch.fault or fault
        if self.state is State.FAULT:
            events.append(Event(t, code, text, self.state.value, self.state.value, "fault" if fault else "stop"))
            return
        self._go(State.QUICK_STOP, t, code, text, "fault" if fault else "stop", events)

    def _limits(self, x: Inputs, events: list) -> None:
        c = self.config
        checks = []
        L = np.asarray(x.lengths, float)
        span = c.leg_max_m - c.leg_min_m
        # stroke: distance into the end zones; warn in the last (1 - warn) of half the stroke
        mid = 0.5 * (c.leg_min_m + c.leg_max_m)
        checks.append(("stroke", float(np.max(np.abs(L - mid))) / (0.5 * span), "leg length near an end of the stroke"))
        checks.append(("speed", float(np.max(np.abs(x.speeds))) / c.speed_max_m_s, "leg speed"))
        checks.append(("force", float(np.max(np.abs(x.forces))) / c.force_max_N, "actuator force"))
        checks.append(("tracking", float(np.max(np.abs(x.tracking))) / c.tracking_max_m, "tracking error"))
        if c.singularity_min > 0:
            margin = float(x.singularity_margin)
            checks.append(("singularity", c.singularity_min / margin if margin > 0 else math.inf, "singularity margin"))
        for name, ratio, what in checks:
            if not math.isfinite(ratio) or ratio >= 1.0:
                self._trip(x.t, f"LIMIT_{name.upper()}", f"{what} beyond its limit (x{ratio:.3g} of the limit)",
                           events, fault=True)
            elif ratio >= c.warn_fraction:
                if name not in self._warned:
                    self._warned.add(name)
                    events.append(Event(x.t, f"WARN_{name.upper()}", f"{what} at {100 * ratio:.0f} % of its limit",
                                        self.state.value, self.state.value, "warning"))
            elif ratio < c.warn_fraction * 0.95:  # hysteresis: warn again after a clear dip
                self._warned.discard(name)

    # ------------------------------------------------------------------------------------------- step
    def step(self, x: Inputs, commands=()) -> tuple[State, Mode, list]:
        """Advance one tick with the operator's ``commands`` (iterable of :class:`Command` or their
        names) and measurements ``x``; returns ``(state, mode, events)``."""
        events: list = []
        t = float(x.t)
        cmds = [Command(c) if not isinstance(c, Command) else c for c in commands]
        comm_lost = not all(bool(v) for v in x.comm_ok)
        faulted = [i for i, f in enumerate(x.drive_fault) if f]
        # 1. STOP first, in every state
        if Command.STOP in cmds:
            self._trip(t, "STOP", "operator STOP", events, fault=False)
        # 2. the hard causes, in every state where the drives may move
        moving_states = MOVING_STATES
        if comm_lost and (self.state in moving_states or self.state is State.QUICK_STOP) and "COMM_LOST" not in self.latch_causes:
            axes = [i + 1 for i, v in enumerate(x.comm_ok) if not v]
            self._trip(t, "COMM_LOST", f"drive communication lost (axis {axes}): quick stop of all axes", events, fault=True)
        if faulted and "DRIVE_FAULT" not in self.latch_causes and self.state is not State.OFF:
            self._trip(t, "DRIVE_FAULT", f"drive fault on axis {[i + 1 for i in faulted]}: coordinated stop of all three",
                       events, fault=True)
        if self.state in MOVING_STATES:
            self._limits(x, events)
        # 3. the operator's other commands
        for c in cmds:
            if c is Command.STOP:
                continue
            if c is Command.RESET:
                if self.state in (State.QUICK_STOP, State.FAULT):
                    stopped = float(np.max(np.abs(x.speeds))) <= self.config.stopped_speed_m_s
                    if comm_lost or faulted or not stopped:
                        why = "drive communication lost" if comm_lost else ("a drive fault is present" if faulted else "the axes are still moving")
                        events.append(Event(t, "RESET_REFUSED", f"reset refused: {why}", self.state.value, self.state.value, "warning"))
                    else:
                        self._latch = None
                        self._warned.clear()
                        self._go(State.OFF, t, "RESET", "reset: the latched stop is cleared; HOME and START to resume",
                                 "info", events)
                else:
                    events.append(Event(t, "RESET_IGNORED", "reset outside a stop state: nothing to reset",
                                        self.state.value, self.state.value, "info"))
            elif c is Command.HOLD:
                if self.state in (State.COMPENSATING, State.SETPOINT) or (self.state is State.HOLD and not self._operator_hold):
                    self._operator_hold = True
                    self._hold_since = t
                    self._go(State.HOLD, t, "HOLD", "operator hold: the legs hold their position until START, "
                             "SETPOINT or HOME", "warning", events)
                else:
                    events.append(Event(t, "HOLD_IGNORED", f"hold ignored in {self.state.value}", self.state.value,
                                        self.state.value, "info"))
            elif c is Command.SETPOINT:
                if self.state in (State.READY, State.SETPOINT) or (self.state is State.HOLD and self._operator_hold):
                    self._operator_hold = False
                    self._go(State.SETPOINT, t, "SETPOINT", "moving to the engineer's set-point", "info", events)
                else:
                    events.append(Event(t, "SETPOINT_IGNORED", f"set-point ignored in {self.state.value}"
                                        + (" (reset first)" if self.latched else " (HOME first)" if self.state is State.OFF else ""),
                                        self.state.value, self.state.value, "info"))
            elif c is Command.HOME and (self.state in (State.READY, State.SETPOINT)
                                        or (self.state is State.HOLD and self._operator_hold)):
                self._operator_hold = False
                self._go(State.HOMING, t, "HOME", "homing: back to neutral", "info", events)
            elif c is Command.HOME:
                if self.state is State.OFF and not self.latched:
                    if comm_lost or faulted:
                        events.append(Event(t, "HOME_REFUSED", "home refused: drives not ready", self.state.value,
                                            self.state.value, "warning"))
                    else:
                        self._go(State.HOMING, t, "HOME", "homing", "info", events)
                else:
                    events.append(Event(t, "HOME_IGNORED", f"home ignored in {self.state.value}", self.state.value,
                                        self.state.value, "info"))
            elif c is Command.START:
                if self.state in (State.READY, State.SETPOINT) or (self.state is State.HOLD and (self._operator_hold or self._mru_back)):
                    if x.mru_ok:
                        self._mru_good_since = t
                        self._mru_back = False
                        self._operator_hold = False
                        self._go(State.COMPENSATING, t, "START", "compensating", "info", events)
                    else:
                        events.append(Event(t, "START_REFUSED", "start refused: no valid MRU", self.state.value,
                                            self.state.value, "warning"))
                else:
                    events.append(Event(t, "START_IGNORED", f"start ignored in {self.state.value}"
                                        + (" (reset first)" if self.latched else ""), self.state.value, self.state.value, "info"))
        # 4. the automatic transitions
        if self.state is State.HOMING and x.homed:
            self._go(State.READY, t, "HOMED", "homed: ready", "info", events)
        elif self.state is State.COMPENSATING and not x.mru_ok:
            self._hold_since = t
            self._mru_good_since = None
            self._mru_back = False
            self._go(State.HOLD, t, "MRU_LOST", "MRU stale or invalid: hold, then ramp to neutral", "warning", events)
        elif self.state is State.HOLD and not self._operator_hold:
            if x.mru_ok:
                if self._mru_good_since is None:
                    self._mru_good_since = t
                if t - self._mru_good_since >= self.config.recover_s and not self._mru_back:
                    if self.config.mru_recovery == "auto":
                        self._go(State.COMPENSATING, t, "MRU_BACK", "MRU good again: compensating", "info", events)
                    else:
                        self._mru_back = True
                        events.append(Event(t, "MRU_BACK", "MRU good again: START to resume compensating",
                                            self.state.value, self.state.value, "info"))
            else:
                self._mru_good_since = None
                if self._mru_back:
                    self._mru_back = False
                    events.append(Event(t, "MRU_LOST", "MRU stale or invalid again", self.state.value,
                                        self.state.value, "warning"))
        elif self.state is State.QUICK_STOP and self._latch is not None and self._latch.fault:
            if float(np.max(np.abs(x.speeds))) <= self.config.stopped_speed_m_s:
                self._go(State.FAULT, t, "STOPPED", "all axes stopped after a fault: " + ", ".join(self._latch.causes),
                         "fault", events)
        return self.state, self.mode(t), events

    def mode(self, t: float) -> Mode:
        """The output mode of the current state."""
        s = self.state
        if s is State.OFF or s is State.FAULT:
            return Mode.DISABLED
        if s is State.HOMING:
            return Mode.HOMING
        if s is State.READY:
            return Mode.HOLD_POSITION
        if s is State.COMPENSATING:
            return Mode.TRACK
        if s is State.SETPOINT:
            return Mode.SETPOINT
        if s is State.HOLD:
            if self._operator_hold:
                return Mode.HOLD_POSITION
            return Mode.HOLD_POSITION if (self._hold_since is not None and t - self._hold_since < self.config.hold_s) \
                else Mode.RAMP_NEUTRAL
        return Mode.QUICK_STOP


def ramp_step(position: np.ndarray, velocity: np.ndarray, target: np.ndarray, v_max: float, a_max: float,
              dt: float) -> tuple[np.ndarray, np.ndarray]:
    """One step of a time-optimal ramp of each axis to ``target`` within ``|v| <= v_max``, ``|a| <= a_max``.

    The position advances by the new velocity (``p + v_new dt``: a set-point per tick, held over it), so
    the command's second difference is ``(v_new - v) dt``, never above ``a_max dt^2`` (REFERENCES.md A1:
    no command step above ``a_max T^2``). The velocity wanted is the largest that can still stop at the
    target braking one step of ``a_max dt`` at a time (the discrete ``sqrt(2 a_max |e|)``: the distance
    ``dt (v + (v - a dt) + ... )``), capped at ``v_max`` and reached within ``a_max dt`` of the current
    velocity. Near the target the step lands on it exactly when that too is within ``a_max dt`` of the
    velocity and one more ``a_max dt`` brings it to rest (``|e| <= a_max dt^2``); the next step stops.
    It passes the target by at most one step of travel (``v_max dt``, the braking point falls between
    two ticks), plus what an initial speed towards the target above the braking curve forces. Vectorised
    over the axes; the runtime calls it once per tick in HOLD's ramp (a per-tick computation, not a loop
    over samples)."""
    check_positive("v_max", v_max)
    check_positive("a_max", a_max)
    check_positive("dt", dt)
    p = np.asarray(position, float)
    v = np.asarray(velocity, float)
    e = np.asarray(target, float) - p
    # the largest speed from which braking at a_max, one step of a_max dt at a time, stops within |e|
    # (the discrete form of sqrt(2 a |e|): the continuous one overshoots by about v dt)
    ad = a_max * dt
    v_want = np.sign(e) * np.minimum(v_max, ad * (np.sqrt(0.25 + 2.0 * np.abs(e) / (ad * dt)) - 0.5))
    dv = np.clip(v_want - v, -ad, ad)
    v_new = v + dv
    p_new = p + v_new * dt
    # the last step: the velocity that lands exactly on the target, when one step reaches it and the next
    # stops from it (each within a_max dt)
    v_land = e / dt
    land = (np.abs(e) <= ad * dt * (1 + 1e-12)) & (np.abs(v_land - v) <= ad * (1 + 1e-12))
    p_new = np.where(land, np.asarray(target, float), p_new)
    v_new = np.where(land, v_land, v_new)  # on the target, the next step comes to rest (v_want = 0)
    return p_new, v_new


def track_step(position: np.ndarray, velocity: np.ndarray, target: np.ndarray, target_velocity: np.ndarray,
               v_max: float, a_max: float, dt: float,
               band: tuple[float, float] | None = None) -> tuple[np.ndarray, np.ndarray]:
    """One step of following a moving ``target`` within ``|v| <= v_max``, ``|a| <= a_max`` (issue 15, B9 F2).

    The command set-point of a tracking mode (compensation, an engineer's set-point): ``target`` is
    where the command should be this tick, ``target_velocity`` how fast the target itself moves (the
    compensator's extrapolation rate, a profile's derivative: a smooth signal, not a difference of
    positions, which would carry every jump and every bit of noise into the feed-forward). A target
    that moves within the limits is followed exactly (``p_new = target``). When it does not (the
    compensator's reference jumps at each MRU sample, a fade-in that begins while the command still
    moves, a short set-point), the command's velocity changes by at most ``a_max dt`` a tick, so its
    second difference stays within ``a_max dt^2`` (REFERENCES.md B9 (iii)), and it closes the gap
    without ringing: in the target's moving frame (gap ``d = target - v_t dt - p``, relative velocity
    ``v_new - v_t``) the relative velocity wanted is :func:`ramp_step`'s discrete braking curve towards
    the gap, landing on it when one step reaches it.

    ``band`` ``(lo, hi)``: the command never passes these (the compensator's soft limits): its speed
    towards each is capped by the same braking curve to it, so it stops at the band's edge within
    ``a_max`` however fast the target arrives there (a command inside the curve stays inside it).

    Why not a library (ruckig): its online trajectory generation is the right tool for a target state
    known ahead; here the target is re-sampled every tick and one vectorised step of three axes per tick
    is what the loop needs."""
    check_positive("v_max", v_max)
    check_positive("a_max", a_max)
    check_positive("dt", dt)
    p = np.asarray(position, float)
    v = np.asarray(velocity, float)
    v_t = np.clip(np.asarray(target_velocity, float), -v_max, v_max)
    d = np.asarray(target, float) - v_t * dt - p
    ad = a_max * dt

    def curve(dist):
        """The largest speed from which braking by ``a_max dt`` a step (the last step possibly less)
        stops within ``dist`` exactly: with ``n`` whole braking steps it covers
        ``dt (n + 1) (v - n a_max dt / 2)``, solved for ``v``. A speed on this curve is on it again, one
        ``a_max dt`` lower, after its step; below ``a_max dt`` it lands on ``dist`` in one step."""
        dist = np.maximum(dist, 0.0)
        n = np.floor(np.sqrt(0.25 + 2.0 * dist / (ad * dt)) - 0.5 + 1e-12)
        return dist / (dt * (n + 1.0)) + 0.5 * n * ad

    v_rel = np.sign(d) * curve(np.abs(d))
    v_new = np.clip(np.clip(v_t + v_rel, v - ad, v + ad), -v_max, v_max)
    if band is not None:
        v_new = np.clip(v_new, -curve(p - band[0]), curve(band[1] - p))
    return p + v_new * dt, v_new
