"""The safety supervisor (issue 9, part 5): transitions, latched stops, STOP in every state, reset rules,
MRU loss and recovery, communication loss, a single drive fault, limits with pre-warnings, the drive
watchdog, the neutral ramp; and a random-sequence invariant (nothing compensates after a latched stop
without RESET, HOME and START)."""

import math

import numpy as np
import pytest
import dataclasses

from hypothesis import given, settings
from hypothesis import strategies as st

from helideck.control.supervisor import (Command, Inputs, Mode, State, Supervisor, SupervisorConfig, ramp_step,
                                         track_step)
from helideck.errors import ParameterError

CFG = SupervisorConfig(leg_min_m=0.4631, leg_max_m=0.7631, speed_max_m_s=0.05, force_max_N=2500.0,
                       tracking_max_m=0.01, singularity_min=0.05, drive_watchdog_s=0.1, hold_s=0.5, recover_s=1.0)
CFG_AUTO = dataclasses.replace(CFG, mru_recovery="auto")
MID = (0.6131, 0.6131, 0.6131)


def ok(t, **kw):
    base = dict(t=t, lengths=MID, homed=True)
    base.update(kw)
    return Inputs(**base)


def compensating(sup=None):
    sup = sup or Supervisor(CFG)
    sup.step(ok(0.0, homed=False), [Command.HOME])
    sup.step(ok(0.1))  # homed
    st_, mode, ev = sup.step(ok(0.2), [Command.START])
    assert st_ is State.COMPENSATING and mode is Mode.TRACK
    return sup


def test_nominal_sequence():
    sup = Supervisor(CFG)
    assert sup.state is State.OFF and sup.mode(0.0) is Mode.DISABLED
    s, m, ev = sup.step(ok(0.0, homed=False), [Command.HOME])
    assert s is State.HOMING and m is Mode.HOMING and [e.code for e in ev] == ["HOME"]
    s, m, ev = sup.step(ok(0.1, homed=True))
    assert s is State.READY and m is Mode.HOLD_POSITION
    s, m, ev = sup.step(ok(0.2), ["START"])
    assert s is State.COMPENSATING and m is Mode.TRACK


def test_watchdog_must_be_enabled():
    for wd in (0.0, -1.0, math.nan):
        with pytest.raises(ParameterError, match="drive_watchdog_s"):
            SupervisorConfig(leg_min_m=0.4, leg_max_m=0.7, speed_max_m_s=0.05, force_max_N=2500, tracking_max_m=0.01,
                             singularity_min=0.05, drive_watchdog_s=wd)


def _drive_to(state: State) -> Supervisor:
    sup = Supervisor(CFG)
    if state is State.OFF:
        return sup
    sup.step(ok(0.0, homed=False), [Command.HOME])
    if state is State.HOMING:
        return sup
    sup.step(ok(0.1))
    if state is State.READY:
        return sup
    if state is State.SETPOINT:
        sup.step(ok(0.2), [Command.SETPOINT])
        return sup
    sup.step(ok(0.2), [Command.START])
    if state is State.COMPENSATING:
        return sup
    if state is State.HOLD:
        sup.step(ok(0.3, mru_ok=False))
        return sup
    sup.step(ok(0.3, speeds=(0.01, 0.0, 0.0)), [Command.STOP])
    if state is State.QUICK_STOP:
        return sup
    sup.step(ok(0.4, drive_fault=(True, False, False), speeds=(0.0, 0.0, 0.0)))
    assert sup.state is State.FAULT
    return sup


@pytest.mark.parametrize("state", list(State))
def test_stop_is_accepted_in_every_state_and_latches(state):
    sup = _drive_to(state)
    assert sup.state is state
    s, m, ev = sup.step(ok(10.0, speeds=(0.02, 0.0, 0.0)), [Command.STOP])
    assert any(e.code == "STOP" for e in ev)
    assert s in (State.QUICK_STOP, State.FAULT) and m in (Mode.QUICK_STOP, Mode.DISABLED)
    assert sup.latched
    # nothing restarts: START and HOME are ignored while latched
    for c in (Command.START, Command.HOME):
        s, m, ev = sup.step(ok(10.1), [c])
        assert s in (State.QUICK_STOP, State.FAULT) and m is not Mode.TRACK
    # reset, then home and start again
    s, _, ev = sup.step(ok(11.0), [Command.RESET])
    assert s is State.OFF and not sup.latched
    sup.step(ok(11.1, homed=False), [Command.HOME])
    sup.step(ok(11.2))
    s, m, _ = sup.step(ok(11.3), [Command.START])
    assert s is State.COMPENSATING and m is Mode.TRACK


def test_reset_refused_while_a_cause_remains_or_axes_move():
    sup = compensating()
    sup.step(ok(1.0, comm_ok=(True, False, True), speeds=(0.02, 0.02, 0.02)))
    assert sup.state is State.QUICK_STOP and "COMM_LOST" in sup.latch_causes
    s, m, ev = sup.step(ok(1.1, comm_ok=(True, False, True)), [Command.RESET])
    assert s is State.FAULT or s is State.QUICK_STOP
    assert any(e.code == "RESET_REFUSED" for e in ev)
    s, _, ev = sup.step(ok(1.2, speeds=(0.02, 0.0, 0.0)), [Command.RESET])  # comm back, still moving
    assert any(e.code == "RESET_REFUSED" for e in ev) and sup.latched
    s, _, ev = sup.step(ok(1.3), [Command.RESET])
    assert s is State.OFF and not sup.latched


def test_mru_loss_holds_then_ramps_then_recovers():
    """mru_recovery = 'auto': compensation resumes after recover_s of good MRU."""
    sup = compensating(Supervisor(CFG_AUTO))
    s, m, ev = sup.step(ok(1.0, mru_ok=False))
    assert s is State.HOLD and m is Mode.HOLD_POSITION and ev[0].code == "MRU_LOST"
    s, m, _ = sup.step(ok(1.0 + CFG.hold_s - 0.01, mru_ok=False))
    assert m is Mode.HOLD_POSITION
    s, m, _ = sup.step(ok(1.0 + CFG.hold_s + 0.01, mru_ok=False))
    assert s is State.HOLD and m is Mode.RAMP_NEUTRAL
    # good MRU again, but not yet for recover_s; a glitch restarts the confirmation
    sup.step(ok(2.0))
    sup.step(ok(2.5, mru_ok=False))
    s, _, _ = sup.step(ok(3.2))
    assert s is State.HOLD
    s, m, ev = sup.step(ok(3.2 + CFG.recover_s))
    assert s is State.COMPENSATING and m is Mode.TRACK and ev[-1].code == "MRU_BACK"


def test_start_needs_a_valid_mru():
    sup = _drive_to(State.READY)
    s, _, ev = sup.step(ok(0.5, mru_ok=False), [Command.START])
    assert s is State.READY and ev[0].code == "START_REFUSED"


def test_single_drive_fault_stops_all_three_then_faults():
    sup = compensating()
    s, m, ev = sup.step(ok(1.0, drive_fault=(False, True, False), speeds=(0.03, 0.03, 0.03)))
    assert s is State.QUICK_STOP and m is Mode.QUICK_STOP  # one mode for all three axes
    assert any(e.code == "DRIVE_FAULT" and e.severity == "fault" for e in ev)
    s, m, _ = sup.step(ok(1.1, drive_fault=(False, True, False), speeds=(0.001, 0.0, 0.0)))
    assert s is State.FAULT and m is Mode.DISABLED


def test_communication_loss_quick_stops():
    sup = compensating()
    s, m, ev = sup.step(ok(1.0, comm_ok=(False, True, True), speeds=(0.02, 0.02, 0.02)))
    assert s is State.QUICK_STOP and m is Mode.QUICK_STOP and ev[0].code == "COMM_LOST"


@pytest.mark.parametrize("field,value,code", [
    ("lengths", (0.7631 - 0.001, 0.6131, 0.6131), "WARN_STROKE"),
    ("lengths", (0.7631 + 1e-6, 0.6131, 0.6131), "LIMIT_STROKE"),
    ("speeds", (0.046, 0.0, 0.0), "WARN_SPEED"),
    ("speeds", (0.0, -0.051, 0.0), "LIMIT_SPEED"),
    ("forces", (2300.0, 0.0, 0.0), "WARN_FORCE"),
    ("forces", (0.0, 0.0, 2600.0), "LIMIT_FORCE"),
    ("tracking", (0.0095, 0.0, 0.0), "WARN_TRACKING"),
    ("tracking", (0.0, 0.011, 0.0), "LIMIT_TRACKING"),
    ("singularity_margin", 0.054, "WARN_SINGULARITY"),
    ("singularity_margin", 0.04, "LIMIT_SINGULARITY"),
])
def test_limits_warn_then_trip(field, value, code):
    sup = compensating()
    s, m, ev = sup.step(ok(1.0, **{field: value}))
    codes = [e.code for e in ev]
    assert code in codes
    if code.startswith("WARN"):
        assert s is State.COMPENSATING and m is Mode.TRACK
        _, _, ev2 = sup.step(ok(1.01, **{field: value}))
        assert code not in [e.code for e in ev2]  # once per crossing
    else:
        assert s in (State.QUICK_STOP, State.FAULT) and sup.latched  # FAULT at once when the axes are already still


def test_ramp_step_limits_and_lands():
    rng = np.random.default_rng(0)
    vm, am, dt = 0.3, 1.0, 0.005
    for _ in range(200):
        p, v, tgt = rng.uniform(-1, 1, 3), rng.uniform(-0.3, 0.3, 3), rng.uniform(-1, 1, 3)
        e0, v0 = tgt - p, v.copy()
        traj = [p.copy()]
        for k in range(8000):
            p2, v2 = ramp_step(p, v, tgt, vm, am, dt)
            assert np.all(np.abs(v2) <= vm + 1e-12)
            assert np.all(np.abs(v2 - v) <= am * dt + 1e-12)
            p, v = p2, v2
            traj.append(p)
            if np.all(p == tgt) and np.all(v == 0):
                break
        else:
            pytest.fail("the ramp did not reach the target")
        T = k * dt
        assert T <= np.max(np.abs(e0) / vm + 2 * vm / am + 2 * np.abs(v0) / am) + 10 * dt
        over = np.max(np.maximum(0.0, (np.array(traj) - tgt) * np.sign(e0)), axis=0)
        toward = np.sign(v0) == np.sign(e0)
        # beyond the target: what the initial speed towards it forces, plus at most one step of travel
        assert np.all(over <= np.where(toward, v0 ** 2 / (2 * am), 0.0) + vm * dt + 1e-9)
        # no command step above a_max dt^2 (REFERENCES.md A1): the landing too, and standing still after it
        P = np.vstack(traj + [traj[-1]])
        assert np.max(np.abs(np.diff(P, 2, axis=0))) <= am * dt * dt * (1 + 1e-9) + 1e-15


def test_track_step_follows_a_feasible_target_exactly():
    """A target moving within v_max and a_max (a sine of 0.05 m at 0.2 Hz, 200 Hz) is followed exactly:
    the command is the target at every tick once it started on it."""
    dt, vm, am = 0.005, 1.0, 5.0
    t = np.arange(2000) * dt
    tgt = 0.05 * np.sin(2 * np.pi * 0.2 * t)[:, None] * np.array([1.0, -0.5, 0.25])
    vel = 0.05 * 2 * np.pi * 0.2 * np.cos(2 * np.pi * 0.2 * t)[:, None] * np.array([1.0, -0.5, 0.25])
    p, v = tgt[0].copy(), vel[0].copy()
    out = [p]
    for k in range(1, len(t)):
        p, v = track_step(p, v, tgt[k], vel[k], vm, am, dt)
        out.append(p)
    assert np.max(np.abs(np.array(out) - tgt)) < 1e-12


def test_track_step_keeps_speed_and_acceleration_for_any_target_and_never_leaves_the_band():
    """Random targets (steps, jumps at random ticks, noise, beyond the band), 60 runs of 600 ticks:
    every step keeps |v| <= v_max and |dv| <= a_max dt (the second difference of the command within
    a_max dt^2), and, started inside the band, the command never leaves it. A step target is reached
    and held: within the time-optimal time (|e| / v_max + v_max / a_max + 2 |v0| / a_max) + 10 dt of
    it; beyond it at most what the entry speed v0 forces, v0^2 / (2 a_max), plus one step of travel."""
    rng = np.random.default_rng(15)
    dt, vm, am = 0.005, 1.0, 5.0
    band = (-0.4, 0.4)
    for run in range(60):
        n = 600
        kind = run % 3
        if kind == 0:  # a jumping, noisy target that also goes beyond the band
            tgt = np.cumsum(rng.normal(0, 0.01, (n, 3)), axis=0) + rng.normal(0, 0.02, (n, 3))
            tgt[rng.integers(0, n, 5)] += rng.uniform(-0.6, 0.6, (5, 3))
        elif kind == 1:  # steps
            tgt = np.repeat(rng.uniform(-0.6, 0.6, (4, 3)), n // 4, axis=0)
        else:  # a fast sine beyond the band (more than v_max at its peak)
            tt = np.arange(n) * dt
            tgt = 0.7 * np.sin(2 * np.pi * rng.uniform(0.3, 1.0) * tt)[:, None] * rng.uniform(0.5, 1.0, 3)
        # the target's velocity as a caller gives it: smooth (a moving average of its differences) and,
        # on the noisy targets, wrong by up to 0.5 m/s
        vt = np.vstack([np.zeros((1, 3)), np.diff(tgt, axis=0) / dt])
        vt = np.apply_along_axis(lambda c: np.convolve(c, np.ones(8) / 8, mode="same"), 0, vt)
        if kind == 0:
            vt += rng.uniform(-0.5, 0.5, vt.shape)
        elif kind == 1:
            vt[:] = 0.0  # a piecewise-constant target: its velocity is 0 (the steps are its jumps)
        p, v = rng.uniform(-0.3, 0.3, 3), rng.uniform(-0.2, 0.2, 3)
        P, Vs = [p], [v]
        for k in range(1, n):
            p2, v2 = track_step(p, v, tgt[k], vt[k], vm, am, dt, band=band)
            assert np.all(np.abs(v2) <= vm * (1 + 1e-12)), (run, k)
            assert np.all(np.abs(v2 - v) <= am * dt * (1 + 1e-9)), (run, k)
            assert np.all(p2 >= band[0] - 1e-12) and np.all(p2 <= band[1] + 1e-12), (run, k, p2)
            assert np.allclose(p2, p + v2 * dt, rtol=0, atol=1e-15)
            p, v = p2, v2
            P.append(p)
            Vs.append(v)
        if kind == 1:
            P, Vs = np.array(P), np.array(Vs)
            for j in range(4):
                seg = slice(j * (n // 4), (j + 1) * (n // 4))
                goal = np.clip(tgt[seg][0], *band)
                start = P[seg][0]
                v0 = np.max(np.abs(Vs[seg][0]))
                tmin = np.max(np.abs(goal - start)) / vm + vm / am + 2 * v0 / am
                reach = int(tmin / dt) + 10
                if reach < n // 4:
                    assert np.max(np.abs(P[seg][reach:] - goal)) < 1e-9, (run, j)
                sgn = np.sign(goal - start)
                over = np.max(np.maximum(0.0, (P[seg] - goal) * sgn))
                assert over <= v0 ** 2 / (2 * am) + vm * dt + 1e-9, (run, j, over)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(st.lists(st.tuples(st.sampled_from(["HOME", "START", "STOP", "RESET", None]), st.booleans(), st.booleans(),
                          st.booleans(), st.booleans()), min_size=1, max_size=60))
def test_no_restart_after_a_stop_without_reset_home_start(seq):
    """Invariant over random operator and fault sequences: after any latched stop, the supervisor
    reaches TRACK only after a RESET, then a HOME, then a START, in that order."""
    sup = Supervisor(CFG)
    need = None  # the sequence still needed after a latch
    for i, (cmd, mru, comm, fault, homed) in enumerate(seq):
        was_latched = sup.latched
        s, m, ev = sup.step(Inputs(t=0.01 * i, lengths=MID, mru_ok=mru, comm_ok=(comm, True, True),
                                   drive_fault=(fault, False, False), homed=homed), [cmd] if cmd else [])
        if sup.latched and not was_latched:
            need = ["RESET", "HOME", "START"]
        codes = [e.code for e in ev]
        if need and need[0] in codes:
            need.pop(0)
        if m is Mode.TRACK and need is not None:
            assert not need, (codes, need)
        if s is State.COMPENSATING:
            need = None if not sup.latched else need


def test_operator_hold_holds_until_start_and_never_resumes_alone():
    sup = compensating()
    s, m, ev = sup.step(ok(1.0), [Command.HOLD])
    assert s is State.HOLD and m is Mode.HOLD_POSITION and [e.code for e in ev] == ["HOLD"]
    # long after hold_s, with a good MRU: still holding its position (an MRU hold would ramp to neutral
    # after hold_s and resume after recover_s)
    for t in (2.0, 5.0, 30.0):
        s, m, _ = sup.step(ok(t))
        assert s is State.HOLD and m is Mode.HOLD_POSITION
    s, m, _ = sup.step(ok(31.0), [Command.START])
    assert s is State.COMPENSATING and m is Mode.TRACK


def test_mru_loss_rearm_announces_the_return_and_waits_for_start():
    """mru_recovery = 'rearm' (the default, REFERENCES.md A1): the MRU's return is announced once it has
    been good for recover_s, the deck stays held (ramped to neutral) until the operator's START; a new loss
    before the START withdraws it (a START is then ignored until the MRU is back)."""
    assert CFG.mru_recovery == "rearm"
    sup = compensating()
    sup.step(ok(1.0, mru_ok=False))
    s, m, _ = sup.step(ok(1.0 + CFG.hold_s + 0.01, mru_ok=False))
    assert s is State.HOLD and m is Mode.RAMP_NEUTRAL
    sup.step(ok(3.0))
    s, m, ev = sup.step(ok(3.0 + CFG.recover_s + 0.01))
    assert s is State.HOLD and m is Mode.RAMP_NEUTRAL and [e.code for e in ev] == ["MRU_BACK"]
    s, m, ev = sup.step(ok(10.0))  # never on its own
    assert s is State.HOLD and not ev
    s, m, ev = sup.step(ok(10.1, mru_ok=False))  # lost again: the re-arm is withdrawn
    assert [e.code for e in ev] == ["MRU_LOST"]
    s, _, ev = sup.step(ok(10.2, mru_ok=False), [Command.START])
    assert s is State.HOLD and ev[-1].code == "START_IGNORED"
    sup.step(ok(11.0))
    sup.step(ok(11.0 + CFG.recover_s + 0.01))
    s, m, ev = sup.step(ok(12.5), [Command.START])
    assert s is State.COMPENSATING and m is Mode.TRACK and ev[-1].code == "START"


def test_mru_hold_still_ramps_and_recovers_alone():
    sup = compensating(Supervisor(CFG_AUTO))
    s, m, _ = sup.step(ok(1.0, mru_ok=False))
    assert s is State.HOLD and m is Mode.HOLD_POSITION
    s, m, _ = sup.step(ok(1.0 + CFG.hold_s + 0.01, mru_ok=False))
    assert m is Mode.RAMP_NEUTRAL
    sup.step(ok(3.0))
    s, m, _ = sup.step(ok(3.0 + CFG.recover_s + 0.01))
    assert s is State.COMPENSATING


def test_setpoint_from_ready_and_hold_and_home_back():
    sup = _drive_to(State.READY)
    s, m, ev = sup.step(ok(1.0), [Command.SETPOINT])
    assert s is State.SETPOINT and m is Mode.SETPOINT
    s, m, _ = sup.step(ok(1.1), [Command.SETPOINT])  # a new target: stays in SETPOINT
    assert s is State.SETPOINT
    s, m, _ = sup.step(ok(1.2), [Command.HOLD])
    assert s is State.HOLD and m is Mode.HOLD_POSITION
    s, m, _ = sup.step(ok(1.3), [Command.SETPOINT])
    assert s is State.SETPOINT
    s, m, _ = sup.step(ok(1.4, homed=False), [Command.HOME])
    assert s is State.HOMING and m is Mode.HOMING
    s, _, _ = sup.step(ok(1.5, homed=True))
    assert s is State.READY
    # a set-point is ignored where it has no meaning
    for st in (State.OFF, State.COMPENSATING, State.QUICK_STOP):
        sup = _drive_to(st)
        s, _, ev = sup.step(ok(2.0), [Command.SETPOINT])
        assert s is st and [e.code for e in ev] == ["SETPOINT_IGNORED"]


def test_limits_are_checked_in_setpoint():
    sup = _drive_to(State.SETPOINT)
    s, m, ev = sup.step(ok(1.0, forces=(CFG.force_max_N * 1.01, 0.0, 0.0)))
    assert s in (State.QUICK_STOP, State.FAULT) and "LIMIT_FORCE" in sup.latch_causes
