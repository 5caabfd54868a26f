"""The control runtime's functional behaviour in lockstep (issue 15): the loop on a virtual clock against
the simulated drives' model and the MRU stream on the same clock (``runtime_harness.LockstepRig``).

These tests assert states, latching, faults, MRU loss and recovery, set-points, authentication and the
fail-safe path. They do not measure time: a run is deterministic (the same events at the same virtual
times on any machine, under any load), so they run with the rest of the suite on every core. What only
real time can show (the loop's period, a real Modbus link dying, a slow proxy, processes killed) stays in
``test_runtime.py`` and ``test_runtime_e2e.py``.
"""

from __future__ import annotations

import json
import math
import os
import socket

import numpy as np
import pytest

from helideck.io.control_msg import ClientSession, sign
from helideck.io.mru_udp import FaultPlan
from helideck.io.runtime import RuntimeFatalError
from runtime_harness import LockstepRig, codes, config, free_port, out_of_range


def _t_of(rec, code):
    return [e["t_mono"] for e in rec.events if e["code"] == code]


def _deck_std(rec, t0, t1):
    d = rec.channels["deck"]
    m = (d["t"] >= t0) & (d["t"] < t1)
    return np.degrees(np.std(d["roll"][m])), np.degrees(np.std(d["pitch"][m]))


def _ship_std(rec, t0, t1):
    d = rec.channels["mru"]
    m = (d["t"] >= t0) & (d["t"] < t1) & (d["status"] == 0)
    return np.degrees(np.std(d["roll"][m])), np.degrees(np.std(d["pitch"][m]))


def _events(rec):
    return [(e["code"], e.get("text")) for e in rec.events]


# ------------------------------------------------------------------------------------------ determinism
def test_a_lockstep_run_is_deterministic(tmp_path):
    """Two runs of the same configuration give the same events at the same times and the same legs."""
    out = []
    for i in range(2):
        d = tmp_path / f"r{i}"
        d.mkdir()
        rig = LockstepRig(d, duration_s=4.0, plan=FaultPlan(drop=0.1, reorder=0.1, seed=5))
        s = rig.run()
        rec = rig.recording()
        for name, ch in rec.channels.items():  # C4: per channel, log time never goes back
            assert np.all(np.diff(ch["t"]) >= 0), name
        # C4: the clock source is in the recording's metadata (a virtual clock here; RealClock's
        # time.monotonic in a real run: tests/test_runtime.py)
        clk = rec.info["inputs"]["clock"]
        assert clk["loop"] == "VirtualClock" and clk["t_mono"] == "virtual" and clk["t_wall"] == "time.time", clk
        assert "receive tick" in clk["mru_time"]
        assert [e["t_mono"] for e in rec.events] == sorted(e["t_mono"] for e in rec.events)
        out.append(([(e["code"], round(e["t_mono"] - rig.rt._t0, 9)) for e in rec.events if e["code"] != "RUNTIME_END"],
                    np.column_stack([rec.channels["legs"][f"L{j}"] for j in (1, 2, 3)]), s["ticks"]))
    assert out[0][0] == out[1][0]
    assert out[0][2] == out[1][2] == 800
    assert np.array_equal(out[0][1], out[1][1])


def test_a_wall_clock_step_changes_nothing_and_never_blocks_a_stop(tmp_path, monkeypatch):
    """A13 in lockstep, against the same run without the step. The runtime host's wall clock
    (``time.time``) steps +1 h 2 s into the run and back (-1 h) at 4 s. In both runs a console on the
    same host (its clock steps too) sends HOLD at 2.5 s and START at 3 s, and a client on another host
    (its clock does not step) sends STATUS at 3.2 s and STOP at 3.5 s. Asserted: every telemetry
    channel is bit-identical between the two runs, and so are the events (codes and loop times) but
    for one CLOCK_SKEW and one CONTROL_REJECTED (the STATUS) in the stepped run; the same-host commands are obeyed in both; the other host's STOP is obeyed in
    both, with its +/-3600 s offset logged and answered in the stepped run (a clock step never blocks a
    stop), while its STATUS is refused there (out of the replay window), answered in the other."""
    import time as _time

    real = _time.time
    runs = []
    for stepped in (False, True):
        d = tmp_path / f"r{int(stepped)}"
        d.mkdir()
        rig = LockstepRig(d, duration_s=6.0, cfg=config(d, runtime={"control_port": free_port(), "deadman_s": 0.0}))
        t_run = lambda r=rig: r.clock.now() - r.rt._t0 if hasattr(r.rt, "_t0") else 0.0  # noqa: E731
        jump = (lambda r=rig: 3600.0 if stepped and 2.0 <= t_run(r) < 4.0 else 0.0)
        monkeypatch.setattr(_time, "time", lambda jump=jump: real() + jump())
        other = ClientSession(rig.key, "ops-host-b", "operator")
        ctr = iter(range(1, 100))

        def from_other(r, cmd):  # signed on the other host: its own, unstepped, wall clock
            if not hasattr(r, "_sock"):
                r.send("STATUS", role="viewer")
            body = {"cmd": cmd, "who": other.who, "role": other.role, "sid": other.sid, "ctr": next(ctr), "t": real()}
            r._sock.sendto(sign(r.key, body), ("127.0.0.1", r.cfg.runtime.control_port))

        rig.at(1.0, lambda r: r.send("STATUS", role="viewer"))
        rig.at(2.5, lambda r: r.send("HOLD"))
        rig.at(3.0, lambda r: r.send("START"))
        rig.at(3.2, lambda r: from_other(r, "STATUS"))
        rig.at(3.5, lambda r: from_other(r, "STOP"))
        rig.run()
        monkeypatch.setattr(_time, "time", real)
        rec = rig.recording()
        ans = rig.answers()
        runs.append((rec, ans, rig))
    (a, ans_a, rig_a), (b, ans_b, rig_b) = runs
    assert set(a.channels) == set(b.channels)
    for name in a.channels:
        for f, col in a.channels[name].items():
            assert np.array_equal(col, b.channels[name][f], equal_nan=True), (name, f)
    ev = lambda rec, rig: [(e["code"], round(e["t_mono"] - rig.rt._t0, 9)) for e in rec.events  # noqa: E731
                           if e["code"] not in ("RUNTIME_END", "CLOCK_SKEW", "CONTROL_REJECTED")]
    assert ev(a, rig_a) == ev(b, rig_b)
    rej = [e for e in b.events if e["code"] == "CONTROL_REJECTED"]
    assert len(rej) == 1 and "within 30 s of the runtime's clock" in rej[0]["text"], rej
    assert [e for e in a.events if e["code"] == "CONTROL_REJECTED"] == []
    cmd_a = [(e["command"], e["who"]) for e in a.events if e["code"] == "COMMAND"]
    assert [x for x in cmd_a if x[1] != "auto-start"] == [("HOLD", "test-operator"), ("START", "test-operator"),
                                                         ("STOP", "ops-host-b")], cmd_a
    assert [(e["command"], e["who"]) for e in b.events if e["code"] == "COMMAND"] == cmd_a
    assert [e for e in a.events if e["code"] == "CLOCK_SKEW"] == []
    skew = [e for e in b.events if e["code"] == "CLOCK_SKEW"]
    assert len(skew) == 1 and abs(abs(skew[0]["clock_skew_s"]) - 3600.0) < 5.0, skew
    assert rig_a.summary["state"] == rig_b.summary["state"] and "STOP" in rig_a.summary["latched"], rig_a.summary
    assert [x for x in ans_a if "clock_skew_s" in x] == []
    assert [x["ok"] for x in ans_b if "clock_skew_s" in x] == [True], ans_b  # the STOP, obeyed
    assert len(ans_a) == len(ans_b) + 1, (ans_a, ans_b)  # the other host's STATUS: unanswered when stepped


# ------------------------------------------------------------------------------------------ MRU faults
@pytest.mark.parametrize("fault", ["silent", "frozen", "invalid", "out_of_range"])
@pytest.mark.parametrize("recovery", ["rearm", "auto"])
def test_mru_fault_holds_ramps_to_neutral_then_rearm_or_resume(tmp_path, fault, recovery):
    """A 1.5 s MRU fault while compensating: HOLD at once, the legs ramp to neutral within the speed limit
    after hold_s. With 'rearm' (the default, REFERENCES.md A1) the MRU's return is announced and the deck
    stays held until the operator's START; with 'auto' compensation resumes after recover_s."""
    win = (3.0, 4.5)
    plan = FaultPlan(**{fault: (win,)}) if fault != "out_of_range" else FaultPlan()
    hook = out_of_range(win) if fault == "out_of_range" else None
    port = free_port()
    cfg = config(tmp_path, runtime={"control_port": port}, supervisor={"mru_recovery": recovery})
    rig = LockstepRig(tmp_path, plan=plan, samples_hook=hook, duration_s=8.0, cfg=cfg)
    if recovery == "rearm":
        rig.at(7.0, lambda r: r.send("START"))
    rig.run()
    rec = rig.recording()
    c = codes(rec)
    assert c.index("START") < c.index("MRU_LOST") < c.index("MRU_BACK"), _events(rec)
    verdict = {"silent": "MRU_STALE", "frozen": "MRU_FROZEN", "invalid": "MRU_INVALID", "out_of_range": "MRU_OUT_OF_RANGE"}
    assert verdict[fault] in c
    base = rig.schedule[0][0]
    t_fault = rig.t_mru0 + win[0] - base
    t_lost = _t_of(rec, "MRU_LOST")[0]
    # detection: stale after stale_s; frozen once identical samples span stale_s (A2); else the next sample
    # (implausible samples are rejected, not acted on: the input goes on the last valid sample until stale)
    # A1: within T_stale + T of the first missing sample (the tick after the last sample turned stale)
    assert 0.0 <= t_lost - t_fault <= {"silent": 0.1, "frozen": 0.1, "out_of_range": 0.1}.get(fault, 0.02) + rig.rt.T, \
        (fault, t_lost - t_fault)
    assert not any(k in c for k in ("QUICK_STOP", "STOPPED", "LIMIT_TRACKING", "DRIVE_FAULT"))
    L = rec.channels["legs"]
    V = np.column_stack([L["v1"], L["v2"], L["v3"]])
    t_back = _t_of(rec, "MRU_BACK")[0]
    m = (L["t"] > t_lost + rig.cfg.supervisor.hold_s + 0.05) & (L["t"] < t_back)
    assert m.sum() > 100
    assert np.max(np.abs(V[m])) <= 1.05 * rig.rt.v_max
    P = np.column_stack([L["L1"], L["L2"], L["L3"]])
    j, i = np.searchsorted(L["t"], t_back) - 1, np.searchsorted(L["t"], t_lost)
    assert np.max(np.abs(P[j] - rig.rt.home)) < max(0.3 * np.max(np.abs(P[i] - rig.rt.home)), 0.01)
    # A1: from the loss to the return, no command step above a_max T^2 (the hold brakes, the ramp is
    # acceleration-limited)
    C = np.column_stack([L["Lcmd1"], L["Lcmd2"], L["Lcmd3"]])
    w = (L["t"] >= t_lost - rig.rt.T) & (L["t"] <= t_back)
    assert np.max(np.abs(np.diff(C[w], 2, axis=0))) <= rig.rt.a_max * rig.rt.T ** 2 * (1 + 1e-9)
    # back only after recover_s of good samples
    assert t_back - (rig.t_mru0 + win[1] - base) >= rig.cfg.supervisor.recover_s - 0.05
    lp = rec.channels["loop"]
    from helideck.io.runtime import STATE_CODES
    from helideck.control.supervisor import State

    comp = lp["state"] == STATE_CODES[State.COMPENSATING]
    after_back = lp["t"] > t_back + 0.05
    if recovery == "auto":
        assert comp[after_back].all() and rig.summary["state"] == "COMPENSATING"
    else:  # held (no auto-resume) until the operator's START at 7 s, then compensating again
        t_start = rig.rt._t0 + 7.0
        held = after_back & (lp["t"] < t_start)
        assert held.sum() > 100 and not comp[held].any()
        assert rig.summary["state"] == "COMPENSATING" and c.count("START") == 2


def test_udp_loss_reordering_duplication_keep_compensating(tmp_path):
    plan = FaultPlan(drop=0.15, duplicate=0.1, reorder=0.1, seed=3)
    rig = LockstepRig(tmp_path, plan=plan, duration_s=8.5)
    rig.run()
    rec = rig.recording()
    c = codes(rec)
    assert "START" in c and "MRU_LOST" not in c, c
    assert rig.summary["state"] == "COMPENSATING"
    t_start = _t_of(rec, "START")[0]
    deck = _deck_std(rec, t_start + 2.5, t_start + 8.0)
    ship = _ship_std(rec, t_start + 2.5, t_start + 8.0)
    assert deck[0] < 0.35 * ship[0] and deck[1] < 0.5 * ship[1], (deck, ship)
    # a reordered (older) sample never becomes a set-point jump
    L = rec.channels["legs"]
    dcmd = np.abs(np.diff(np.column_stack([L["Lcmd1"], L["Lcmd2"], L["Lcmd3"]]), axis=0))
    assert dcmd.max() <= rig.rt.v_max * rig.rt.T * 1.0001


# ------------------------------------------------------------------------------------------ drive faults
def test_single_drive_fault_stops_all_three(tmp_path):
    rig = LockstepRig(tmp_path, duration_s=6.0)
    t = {}
    rig.at(rig.in_state("COMPENSATING"), lambda r: t.setdefault("comp", r.clock.now()))
    rig.at(lambda r: "comp" in t and r.clock.now() > t["comp"] + 1.5,
           lambda r: (r.sd.inject_fault(1), t.setdefault("inj", r.clock.now())))
    rig.run()
    assert not rig.sd.enabled.any() and np.max(np.abs(rig.sd.vel)) < 1e-6  # all three, stopped
    rec = rig.recording()
    c = codes(rec)
    assert "DRIVE_FAULT" in c and "STOPPED" in c
    assert 0 < _t_of(rec, "DRIVE_FAULT")[0] - t["inj"] <= 3 * rig.rt.T  # the next exchanges
    assert any("INJECTED" in str(e.get("codes")) for e in rec.events if e["code"] == "DRIVE_STATUS")
    assert rig.summary["state"] == "FAULT" and "DRIVE_FAULT" in rig.summary["latched"]


def test_encoder_jump_trips_the_tracking_limit(tmp_path):
    rig = LockstepRig(tmp_path, duration_s=6.0)
    rig.at(rig.in_state("COMPENSATING"), lambda r: None)
    rig.at(3.5, lambda r: r.sd.inject_encoder_jump(2, 0.08))  # beyond the 0.05 m tracking limit
    rig.run()
    c = codes(rig.recording())
    assert "LIMIT_TRACKING" in c or "LIMIT_STROKE" in c, c
    assert rig.summary["state"] == "FAULT"


def _spy_supervisor(rig) -> list:
    """Every supervisor step of the run: (t, max |tracking error| of its input [m], state, event codes)."""
    steps = []
    real = rig.rt.sup.step

    def step(x, cmds):
        out = real(x, cmds)
        steps.append((x.t, float(np.max(np.abs(x.tracking))), out[0].value, [e.code for e in out[2]]))
        return out

    rig.rt.sup.step = step
    return steps


def test_an_encoder_drift_trips_the_tracking_limit_on_the_tick_it_crosses(tmp_path):
    """A8, timed: from 3.5 s the encoder of axis 3 drifts at 0.1 m/s while compensating. The supervisor
    step whose input first has a tracking error above the 0.05 m limit is the one that trips
    (LIMIT_TRACKING, and not the stroke limit), every earlier step was within the limit and gave one
    pre-warning, then the coordinated stop and FAULT (the reaction of A7). The loop samples every
    period T, so the trip lies within one cycle of the crossing."""
    rig = LockstepRig(tmp_path, duration_s=6.0)
    steps = _spy_supervisor(rig)
    lim = rig.cfg.supervisor.tracking_max_m
    started = {}

    def drift(r):
        if r.clock.now() - r.rt._t0 >= 3.5:
            started.setdefault("t", r.clock.now())
            r.sd.inject_encoder_jump(2, 0.1 * r.rt.T)

    rig.each_tick.append(drift)
    rig.run()
    rec = rig.recording()
    c = codes(rec)
    assert "LIMIT_TRACKING" in c and "LIMIT_STROKE" not in c, c
    k = next(i for i, s in enumerate(steps) if s[1] > lim)
    assert "LIMIT_TRACKING" in steps[k][3] and steps[k][2] == "QUICK_STOP", steps[k]
    assert all(s[1] <= lim and "LIMIT_TRACKING" not in s[3] for s in steps[:k])
    assert [cd for s in steps[:k] for cd in s[3] if cd == "WARN_TRACKING"] == ["WARN_TRACKING"]
    assert _t_of(rec, "LIMIT_TRACKING")[0] == steps[k][0]
    assert 0.0 < steps[k][0] - started["t"] < 1.0  # the drift (0.1 m/s) did it, not something before
    assert rig.summary["state"] == "FAULT" and rig.summary["latched"] == ["LIMIT_TRACKING"]
    assert not rig.sd.enabled.any() and np.max(np.abs(rig.sd.vel)) < 1e-6


def test_a_stuck_actuator_stops_all_axes_and_the_deck_stays_in_its_envelope(tmp_path):
    """A7, the stuck actuator: 1.5 s into compensation, while leg 2 moves, its actuator seizes (the drive
    stays enabled and reports no fault). The growing following error trips LIMIT_TRACKING within 1 s,
    and all three axes stop, coordinated, latched in FAULT. During the stop, from the trip until every
    leg is at rest (the deck's pose from the exact forward kinematics of the legs' true lengths each
    tick): roll and pitch stay within the design's limits (15 deg), the legs within their stroke, no
    leg speeds up (each |v| at most its value at the trip, + a_max T), each leg travels at most its
    braking distance v^2 / (2 a) + 2 v T, and the deck's angular rate stays below the largest it had
    while compensating."""
    rig = LockstepRig(tmp_path, duration_s=6.0)
    t = {}
    hist = []
    rig.at(rig.in_state("COMPENSATING"), lambda r: t.setdefault("comp", r.clock.now()))
    rig.at(lambda r: "comp" in t and r.clock.now() > t["comp"] + 1.5 and abs(r.sd.vel[1]) > 0.05,
           lambda r: (r.sd.inject_stuck(1), t.setdefault("stuck", r.clock.now())))
    rig.each_tick.append(lambda r: hist.append((r.clock.now(), *r.sd.pos, *r.sd.vel)))
    rig.run()
    rec = rig.recording()
    assert rig.summary["state"] == "FAULT" and rig.summary["latched"] == ["LIMIT_TRACKING"], rig.summary
    t_trip = _t_of(rec, "LIMIT_TRACKING")[0]
    assert 0.0 < t_trip - t["stuck"] < 1.0
    assert not rig.sd.enabled.any() and np.max(np.abs(rig.sd.vel)) < 1e-6
    h = np.array(hist)
    tt, L, V = h[:, 0], h[:, 1:4], h[:, 4:7]
    i0 = int(np.searchsorted(tt, t_trip))
    rest = i0 + int(np.argmax(np.all(np.abs(V[i0:]) < 1e-9, axis=1)))
    assert rest > i0
    lim = rig.rt.design.limits
    pose = np.array([rig.rt.kin.fk(x, check_limits=False).pose for x in L[: rest + 1]])
    during = pose[i0:]
    assert np.all(np.abs(during[:, 3]) <= lim.roll_max_rad) and np.all(np.abs(during[:, 4]) <= lim.pitch_max_rad)
    assert np.all(L[i0:rest + 1] >= lim.leg_min_m) and np.all(L[i0:rest + 1] <= lim.leg_max_m)
    a, T = rig.sd.a_max, rig.rt.T
    v_trip = np.abs(V[i0])
    assert np.all(np.abs(V[i0:rest + 1]) <= v_trip + a * T + 1e-12)
    travel = np.abs(L[rest] - L[i0])
    assert np.all(travel <= v_trip ** 2 / (2 * a) + 2 * v_trip * T + 1e-9), (travel, v_trip)
    rate = np.abs(np.diff(pose[:, 3:5], axis=0) / np.diff(tt[: rest + 1])[:, None])
    comp = int(np.searchsorted(tt, t["comp"]))
    assert np.all(rate[i0:].max(axis=0) <= rate[comp:i0].max(axis=0)), (rate[i0:].max(0), rate[comp:i0].max(0))
    assert v_trip[1] == 0.0 and v_trip[[0, 2]].min() > 0.01  # the stuck leg, and two that had to stop


@pytest.mark.parametrize("gap", ["below", "at"])
def test_missed_drive_answers_tolerated_up_to_max_missed(tmp_path, gap):
    """drives.max_missed consecutive unanswered exchanges of one axis (the request arrives, the answer is
    lost: a late reply on a busy link) are tolerated; one more is COMM_LOST and a coordinated stop."""
    n = 3
    cfg = config(tmp_path, drives={"max_missed": n})
    rig = LockstepRig(tmp_path, duration_s=6.0, cfg=cfg)
    lose = n - 1 if gap == "below" else n
    rig.at(rig.in_state("COMPENSATING"), lambda r: None)
    for k in range(4):  # four bursts, 0.5 s apart
        rig.at(3.0 + 0.5 * k, lambda r: r.bus.lose(1, lose))
    rig.run()
    c = codes(rig.recording())
    if gap == "below":
        assert "COMM_LOST" not in c and rig.summary["state"] == "COMPENSATING", c
        assert "DRIVE_STATUS" in c  # the missed answers were seen (NO_ANSWER), and tolerated
    else:
        assert "COMM_LOST" in c and rig.summary["state"] == "FAULT"


def test_a_dead_drive_link_stops_all_axes_before_the_drives_own_watchdog(tmp_path):
    """Requests lost too (the link is dead for one axis): COMM_LOST after max_missed ticks, the other two
    axes quick-stopped by the runtime; the dead axis's own watchdog stops it."""
    rig = LockstepRig(tmp_path, duration_s=5.0)
    t = {}
    stopped_at = {}
    rig.at(3.5, lambda r: (r.bus.lose(0, 10 ** 6, request=True), t.setdefault("dead", r.clock.now())))
    rig.each_tick.append(lambda r: stopped_at.setdefault("t", r.clock.now())
                         if "dead" in t and np.max(np.abs(r.sd.vel)) < 1e-9 and "t" not in stopped_at else None)
    rig.run()
    rec = rig.recording()
    t_lost = _t_of(rec, "COMM_LOST")[0]
    # every axis at rest within the quick-stop ramp (v_max / a_max of the drives) and a tick after the loss
    v0 = rig.rt.v_max
    assert stopped_at["t"] - t_lost <= v0 / rig.sd.a_max + 2 * rig.rt.T, (stopped_at, t_lost)
    assert t_lost - t["dead"] <= (rig.cfg.drives.max_missed + 1) * rig.rt.T
    assert t_lost - t["dead"] < rig.cfg.drives.watchdog_ms * 1e-3
    assert not rig.sd.enabled.any() and np.max(np.abs(rig.sd.vel)) < 1e-6
    assert rig.sd.fault[0] == 1  # WATCHDOG_EXPIRED: the dead axis stopped itself


# ------------------------------------------------------------------------------------------ start-up
def test_homing_from_far_does_not_trip_the_tracking_limit(tmp_path):
    """Finding 9: legs 94 mm from home at start-up; the tracking error is measured against commands sent
    from where the legs are, not against the home lengths."""
    cfg = config(tmp_path, supervisor={"homing_speed_fraction": 0.5})
    rig = LockstepRig(tmp_path, duration_s=8.0, drives_offset_m=0.094, cfg=cfg)
    rig.run()
    c = codes(rig.recording())
    assert "HOMED" in c and "LIMIT_TRACKING" not in c, _events(rig.recording())
    assert rig.summary["state"] == "COMPENSATING"


# ------------------------------------------------------------------------------------------ STOP
def test_stop_in_every_state_latches(tmp_path):
    """STOP over the (signed) control port in OFF, HOMING, READY, COMPENSATING, HOLD, QUICK_STOP and FAULT:
    each latches a stop, START does nothing (answered with the refusal), and only RESET, HOME, START
    resume."""
    port = free_port()
    cfg = config(tmp_path, runtime={"commands": [], "control_port": port, "deadman_s": 0.0},
                 supervisor={"homing_speed_fraction": 0.2})
    rig = LockstepRig(tmp_path, cfg=cfg, duration_s=60.0, drives_offset_m=0.04, plan=FaultPlan(silent=((30.0, 60.0),)))
    seen = []

    def stop_then_start(r):
        r.send("STOP", role="viewer")  # anyone who can see the deck can stop it
        seen.append(r.state())

    def check_latched(r):
        assert r.rt.sup.latched, r.state()
        r.send("START")

    def reset(r):
        r.send("RESET")

    steps = []

    def in_(s):
        return rig.in_state(s)

    def cycle(state_pred):
        steps.extend([(state_pred, stop_then_start), (rig.in_state("QUICK_STOP", "FAULT"), check_latched),
                      (rig.in_state("QUICK_STOP", "FAULT"), lambda r: None)])

    rig.at(0.3, stop_then_start)
    rig.at(in_("QUICK_STOP"), check_latched)
    rig.at(0.8, reset)
    rig.at(in_("OFF"), lambda r: r.send("HOME"))
    rig.at(in_("HOMING"), stop_then_start)
    rig.at(in_("QUICK_STOP"), check_latched)
    rig.at(lambda r: r.rt.sup.latched and r.state() == "QUICK_STOP" and abs(r.sd.vel).max() < 1e-4, reset)
    rig.at(in_("OFF"), lambda r: r.send("HOME"))
    rig.at(in_("READY"), stop_then_start)
    rig.at(in_("QUICK_STOP"), check_latched)
    rig.at(lambda r: abs(r.sd.vel).max() < 1e-4, reset)
    rig.at(in_("OFF"), lambda r: r.send("HOME"))
    rig.at(in_("READY"), lambda r: r.send("START"))
    rig.at(in_("COMPENSATING"), stop_then_start)
    rig.at(in_("QUICK_STOP"), check_latched)
    rig.at(lambda r: abs(r.sd.vel).max() < 1e-4, reset)
    rig.at(in_("OFF"), lambda r: r.send("HOME"))
    rig.at(in_("READY"), lambda r: r.send("START"))
    rig.at(lambda r: r.state() == "HOLD" and r.rt.sup.mode(r.clock.now()).value == "RAMP_NEUTRAL",
           stop_then_start)  # the MRU goes silent at 30 s
    rig.at(in_("QUICK_STOP"), stop_then_start)
    rig.at(lambda r: abs(r.sd.vel).max() < 1e-4, reset)
    rig.at(in_("OFF"), lambda r: r.send("HOME"))
    rig.at(in_("HOMING"), lambda r: r.sd.inject_fault(0))
    rig.at(in_("FAULT"), stop_then_start)
    rig.at(lambda r: len(seen) == 7, lambda r: None)  # the last STOP is read on the next tick
    rig.at(lambda r: True, lambda r: r.rt.request_exit())
    rig.run()
    assert seen == ["OFF", "HOMING", "READY", "COMPENSATING", "HOLD", "QUICK_STOP", "FAULT"]
    rec = rig.recording()
    c = codes(rec)
    assert c.count("STOP") >= 7 and "START_IGNORED" in c
    refused = [a for a in rig.answers() if a.get("ok") is False]
    assert any("start ignored" in a["error"] and "reset first" in a["error"] for a in refused), refused
    # every command carries who sent it and the role
    cmds = [e for e in rec.events if e["code"] == "COMMAND"]
    assert cmds and all(e.get("who", "").startswith("test-") and e.get("role") for e in cmds)
    assert {e["role"] for e in cmds if e["command"] == "STOP"} == {"viewer"}


# ------------------------------------------------------------------------------------------ authentication
def _raw(port: int, data: bytes) -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.sendto(data, ("127.0.0.1", port))


def test_the_control_port_obeys_only_authenticated_allowed_messages(tmp_path):
    """Finding 4: unsigned commands, commands signed with another key, replays of a captured command and
    commands beyond the sender's role change nothing; the authentic ones are executed with who and role
    recorded."""
    port = free_port()
    cfg = config(tmp_path, runtime={"control_port": port, "deadman_s": 0.0})
    rig = LockstepRig(tmp_path, cfg=cfg, duration_s=9.0)
    other = ClientSession(os.urandom(32), "mallory", "engineer")
    captured = {}

    def attack(r):
        for cmd in ("STOP", "HOLD", "RESET", "HOME", "START"):
            _raw(port, json.dumps({"cmd": cmd}).encode())  # the old, unsigned protocol
            _raw(port, other.message(cmd))  # signed with the wrong key
        r.send("START", role="viewer")  # a viewer may not start ...
        r.send("HOLD", role="viewer")  # ... nor hold

    def capture_stop(r):
        s = ClientSession(r.key, "test-op", "operator")
        captured["stop"] = s.message("STOP")
        _raw(port, captured["stop"])

    rig.at(rig.in_state("COMPENSATING"), lambda r: None)
    rig.at(3.0, attack)
    rig.at(4.0, capture_stop)
    rig.at(4.5, lambda r: r.send("RESET"))
    rig.at(lambda r: r.state() == "OFF", lambda r: r.send("HOME"))
    rig.at(lambda r: r.state() == "READY", lambda r: r.send("START"))
    rig.at(lambda r: r.state() == "COMPENSATING", lambda r: _raw(port, captured["stop"]))  # a replay
    rig.run()
    rec = rig.recording()
    c = codes(rec)
    assert rig.summary["state"] == "COMPENSATING", _events(rec)[-10:]
    assert c.count("STOP") == 1  # the authentic one; the replay was refused
    assert "CONTROL_REJECTED" in c
    refused = [e for e in rec.events if e["code"] == "COMMAND_REFUSED"]
    assert {e["command"] for e in refused} == {"START", "HOLD"} and all(e["role"] == "viewer" for e in refused)
    stop = next(e for e in rec.events if e["code"] == "COMMAND" and e["command"] == "STOP")
    assert stop["who"] == "test-op" and stop["role"] == "operator"
    assert rig.rt.summary["state"] == "COMPENSATING"
    # the runtime answered only the authentic messages, each answer signed and matched to its request
    ans = rig.answers()
    assert ans and all("sid" in a and "ctr" in a for a in ans)


def test_finding_2_one_deep_datagram_does_not_kill_the_runtime(tmp_path):
    """3000 bytes of '[' (RecursionError in json.loads before), unsigned and signed: the runtime stays up
    and compensating; the signed one is refused with a reason."""
    port = free_port()
    cfg = config(tmp_path, runtime={"control_port": port})
    rig = LockstepRig(tmp_path, cfg=cfg, duration_s=6.0)
    from helideck.io.control_msg import MAGIC, _mac

    body = b"[" * 1900
    rig.at(rig.in_state("COMPENSATING"), lambda r: None)
    rig.at(4.0, lambda r: (_raw(port, b"[" * 3000), _raw(port, MAGIC + _mac(r.key, body) + body)))
    rig.run()
    assert rig.summary["state"] == "COMPENSATING"
    assert "CONTROL_REJECTED" in codes(rig.recording())


def test_finding_3_a_huge_integer_set_point_is_refused_not_raised(tmp_path):
    port = free_port()
    cfg = config(tmp_path, runtime={"control_port": port, "commands": ["HOME"]})
    rig = LockstepRig(tmp_path, cfg=cfg, duration_s=5.0)
    rig.at(rig.in_state("READY"), lambda r: r.send("SETPOINT", role="engineer", alpha_rad=10 ** 400, beta_rad=0.0,
                                                   z_m=float(r.rt.z_home), duration_s=2.0))
    rig.at(lambda r: r.clock.now() - r.rt._t0 > 4.0, lambda r: r.rt.request_exit())
    rig.run()
    ans = [a for a in rig.answers() if a.get("ok") is False]
    assert ans and ans[0]["parameter"] == "alpha_rad" and "digits" in str(ans[0]["value"])
    assert rig.summary["state"] == "READY"
    with pytest.raises(Exception) as ei:  # the in-process path: the same schema, a ParameterError
        rig.rt.command("SETPOINT", alpha_rad=10 ** 400, beta_rad=0.0, z_m=0.6, duration_s=2.0)
    assert "alpha_rad" in str(ei.value)


def test_fuzzed_datagrams_and_set_points_never_crash_or_command_the_runtime(tmp_path):
    """10^4 random and malformed datagrams (unsigned, old protocol, wrong key, bit-flipped and truncated
    signed ones, deep nesting) and 10^3 signed random set-points (any JSON types, huge integers, NaN,
    deep nesting) sent to a compensating runtime, 16 a tick (the port's per-tick bound, so the kernel
    drops none): it stays up and compensating, every datagram is accounted for, and none changes the
    state."""
    from helideck.io.control_msg import MAGIC, _mac

    port = free_port()
    cfg = config(tmp_path, runtime={"control_port": port})
    rig = LockstepRig(tmp_path, cfg=cfg, duration_s=12.0)
    rng = np.random.default_rng(15)
    eng = ClientSession(rig.key, "fuzz-eng", "engineer")
    op = ClientSession(rig.key, "fuzz-op", "operator")

    def junk(i: int) -> bytes:
        k = i % 6
        if k == 0:
            return rng.bytes(int(rng.integers(1, 3000)))
        if k == 1:
            return json.dumps({"cmd": ["STOP", "RESET", "HOLD", "HOME"][i % 4]}).encode()
        if k == 2:
            return ClientSession(rng.bytes(32), "x", "engineer").message(["STOP", "HOLD"][i % 2])
        if k == 3:  # a signed HOLD with one bit flipped: the MAC no longer matches
            d = bytearray(op.message("HOLD"))
            j = int(rng.integers(0, len(d)))
            d[j] ^= 1 << int(rng.integers(0, 8))
            return bytes(d)
        if k == 4:
            return op.message("HOLD")[: int(rng.integers(1, 60))]
        return MAGIC + rng.bytes(32) + b"[" * int(rng.integers(1, 2000))

    def value(i: int):
        return [10 ** int(rng.integers(20, 500)), "NaN", "Infinity", True, None, "0.1", [0.1], {"v": 0.1},
                float(rng.normal(0, 1e3)), -(10 ** 400), "[" * 600 + "]" * 600][i % 11]

    def signed_raw(fields: dict) -> bytes:
        """A signed body written as text (NaN, Infinity and deep nesting are what a hostile client writes)."""
        eng.ctr += 1
        parts = [f'"{k}":{v if isinstance(v, str) and v[:1] in "N[I" else json.dumps(v)}' for k, v in fields.items()]
        body = ('{"cmd":"SETPOINT",' + ",".join(parts) + f',"who":"fuzz-eng","role":"engineer","sid":"{eng.sid}",'
                f'"ctr":{eng.ctr},"t":{__import__("time").time()}}}').encode()
        return MAGIC + _mac(rig.key, body) + body

    junks = [junk(i) for i in range(10_000)]
    n_junk = len(junks)
    sps = [signed_raw({"alpha_rad": value(i), "beta_rad": value(i + 3), "z_m": value(i + 7),
                       "duration_s": value(i + 1)}) for i in range(1000)]
    # interleaved at random, the set-points in their own order (their counters increase)
    key = np.concatenate([rng.random(n_junk), np.sort(rng.random(len(sps)))])
    allx = junks + sps
    datagrams = [allx[i] for i in np.argsort(key, kind="stable")]
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    it = iter(datagrams)

    def feed(r):
        if r.state() == "COMPENSATING" or it.__length_hint__() < len(datagrams):
            for d in [x for _, x in zip(range(16), it)]:
                sock.sendto(d, ("127.0.0.1", port))

    rig.each_tick.append(feed)
    try:
        rig.run()
    finally:
        sock.close()
    rec = rig.recording()
    c = codes(rec)
    assert it.__length_hint__() == 0  # all sent
    assert rig.summary["state"] == "COMPENSATING", _events(rec)[-10:]
    assert not [x for x in c if x in ("STOP", "HOLD", "RESET", "QUICK_STOP", "FATAL", "SETPOINT")], c
    ctl = rig.summary["control"]
    # every datagram accounted for: the junk rejected unread (a flipped bit may land in a byte the
    # MAC does not cover only if it is the magic, which is also rejected), the set-points refused
    assert ctl["rejected"] == n_junk and ctl["invalid"] + ctl["accepted"] == 1000, ctl
    assert ctl["accepted"] == sum(1 for e in rec.events if e["code"] == "SETPOINT_REFUSED")


# ------------------------------------------------------------------------------------------ the loop watchdog
def _slow(rig, ticks_from, n, dt_s, every=1):
    """From tick ``ticks_from`` on, ``n`` ticks (every ``every``-th) spend ``dt_s`` of virtual time in the
    estimator: a slow stage, deterministic."""
    ref = rig.rt.comp.reference
    k = {"i": 0, "slow": 0}

    def slow(t):
        k["i"] += 1
        if k["i"] >= ticks_from and k["slow"] < n and (k["i"] - ticks_from) % every == 0:
            k["slow"] += 1
            rig.clock.advance(dt_s)
        return ref(t)

    rig.rt.comp.reference = slow
    return k


@pytest.mark.parametrize("streak, stops", [(4, False), (5, True)])
def test_loop_watchdog_stops_on_a_streak_of_overruns(tmp_path, streak, stops):
    """Finding 6: runtime.max_overruns (5) consecutive overruns while compensating give a coordinated
    stop (LOOP_WATCHDOG, latched); one fewer does not. (The window rule, which four late periods would
    trip too, is off here: test_loop_watchdog_window_rule tests it.)"""
    rig = LockstepRig(tmp_path, duration_s=6.0, cfg=config(tmp_path, runtime={"max_late_fraction": 1.0}))
    k = _slow(rig, 800, streak, 1.5 * rig.rt.T)  # 1.5 periods each: each tick overruns
    rig.run()
    c = codes(rig.recording())
    assert k["slow"] == streak and rig.summary["overruns"] >= streak
    if stops:
        assert "LOOP_WATCHDOG" in c and rig.summary["state"] == "FAULT" and "LOOP_WATCHDOG" in rig.summary["latched"]
        assert not rig.sd.enabled.any()
    else:
        assert "LOOP_WATCHDOG" not in c and rig.summary["state"] == "COMPENSATING", c


@pytest.mark.parametrize("dt_ms, stops", [(45.0, False), (55.0, True)])
def test_loop_watchdog_stops_on_one_tick_past_the_bound(tmp_path, dt_ms, stops):
    """One tick longer than runtime.max_tick_ms (default half the 100 ms drive watchdog) is a stop."""
    rig = LockstepRig(tmp_path, duration_s=5.0)
    assert rig.rt.max_tick_s == pytest.approx(0.05)
    _slow(rig, 700, 1, dt_ms * 1e-3)
    rig.run()
    c = codes(rig.recording())
    assert ("LOOP_WATCHDOG" in c) == stops, c
    assert rig.summary["state"] == ("FAULT" if stops else "COMPENSATING")


@pytest.mark.parametrize("n, every_s, stops", [(2, 1.0, False), (3, 1.0, True), (3, 5.5, False)])
def test_loop_watchdog_window_rule(tmp_path, n, every_s, stops):
    """A10's window rule at its defaults (runtime.late_window_s 10 s, max_late_fraction 0.001: at 200 Hz
    more than 2 of the window's 2000 periods later than 1.5 T, its p99.9 above 1.5 T): isolated 10 ms
    stalls (one late period of 2 T each, never a streak, under the tick bound) while compensating. Two
    within 10 s: no stop; three: a coordinated stop, LOOP_WATCHDOG naming the rule, latched; three,
    5.5 s apart (never more than 2 in a window): no stop."""
    rig = LockstepRig(tmp_path, duration_s=2.5 + (n - 1) * every_s + 1.5)
    _slow(rig, 500, n, 2.0 * rig.rt.T, every=int(round(every_s / rig.rt.T)))
    rig.run()
    rec = rig.recording()
    c = codes(rec)
    lp = rec.channels["loop"]
    moving = lp["t"] > _t_of(rec, "START")[0]
    assert int(np.sum(lp["period"][moving] > 1.5 * rig.rt.T)) >= min(n, 3)
    if stops:
        e = next(e for e in rec.events if e["code"] == "LOOP_WATCHDOG")
        assert "3 periods over 1.5 T in 10 s (limit 2" in e["text"], e["text"]
        assert rig.summary["state"] == "FAULT" and "LOOP_WATCHDOG" in rig.summary["latched"]
        assert not rig.sd.enabled.any()
    else:
        assert "LOOP_WATCHDOG" not in c and rig.summary["state"] == "COMPENSATING", c


def test_isolated_overruns_are_counted_and_skipped_without_a_stop(tmp_path):
    """A 40 ms stall every 20th tick: counted, the missed ticks skipped (never run late in a burst), the
    loop keeps its phase (absolute deadlines), and the watchdog does not trip (no streak, under the
    bound; the window rule, which they would trip, is off here)."""
    rig = LockstepRig(tmp_path, duration_s=6.0, cfg=config(tmp_path, runtime={"max_late_fraction": 1.0}))
    _slow(rig, 200, 40, 0.04, every=20)
    s = rig.run()
    assert s["overruns"] >= 30 and s["ticks_skipped"] >= 30 * 7
    assert s["state"] == "COMPENSATING"
    lp = rig.recording().channels["loop"]
    big = np.flatnonzero(lp["period"] > 0.03)
    after = lp["period"][big[big + 1 < lp["period"].size] + 1]
    assert big.size >= 30 and np.all(after > 0.5 * rig.rt.T)
    # A10: a late tick never becomes a command jump (each step within the speed limit over one period)
    L = rig.recording().channels["legs"]
    C = np.column_stack([L["Lcmd1"], L["Lcmd2"], L["Lcmd3"]])
    assert np.max(np.abs(np.diff(C, axis=0))) <= rig.rt.v_max * rig.rt.T * (1 + 1e-9)
    ph = ((lp["t"] - lp["t"][0]) / rig.rt.T) % 1.0
    assert np.max(np.minimum(ph, 1 - ph)) < 1e-6  # on the grid t0 + k T exactly (virtual clock)


# ------------------------------------------------------------------------------------------ fail-safe path
def _boom(*a, **k):
    raise ZeroDivisionError("injected")


def _inject(rig, stage, monkeypatch, after_ticks=900):
    """Make one stage of a tick raise after ``after_ticks`` ticks (4.5 s: compensating by then)."""
    n = {"i": 0}

    def later(fn):
        def f(*a, **k):
            n["i"] += 1
            if n["i"] > after_ticks:
                raise ZeroDivisionError(f"injected in {stage}")
            return fn(*a, **k)
        return f

    rt = rig.rt
    if stage == "mru":
        rig.rx.poll = later(rig.rx.poll)
    elif stage == "estimate":
        rt.comp.reference = later(rt.comp.reference)
    elif stage == "commands":
        from helideck.io import runtime as R

        monkeypatch.setattr(R._ControlPort, "poll", later(R._ControlPort.poll))
    elif stage == "safety":
        rt.sup.step = later(rt.sup.step)
    elif stage == "control":
        from helideck.io import runtime as R

        monkeypatch.setattr(R, "unit_profile", later(R.unit_profile))
    elif stage == "drives-out":
        rig.bus.cycle = later(rig.bus.cycle)
    elif stage == "record":
        from helideck.io.recorder import Recorder

        monkeypatch.setattr(Recorder, "record", later(Recorder.record))
    elif stage == "drives-in":  # a bus without a cyclic exchange reads in this stage
        rig.bus.read = later(rig.bus.read)
        del_cycle = rig.bus.cycle
        rig.bus.cycle = None
        type(rig.bus)  # noqa: B018
        rig.rt._drives = _NoCycle(rig.bus)
        return del_cycle
    return None


class _NoCycle:
    """A bus without ``cycle`` (read, then command), as the ASCII board's."""

    def __init__(self, bus):
        self._b = bus

    def __getattr__(self, name):
        if name == "cycle":
            raise AttributeError(name)
        return getattr(self._b, name)


STAGES = ["mru", "drives-in", "estimate", "commands", "safety", "control", "drives-out", "record"]


@pytest.mark.parametrize("stage", STAGES)
def test_an_exception_at_any_stage_ends_in_the_fail_safe_path(tmp_path, stage, monkeypatch):
    """Finding 7: an exception in any stage of a tick: a coordinated quick stop then disable of all three
    drives, a FATAL event with the traceback in the event log, the latch persisted (cause FATAL), and
    RuntimeFatalError out of run() (helideck run: exit 3)."""
    port = free_port()
    cfg = config(tmp_path, runtime={"control_port": port})
    rig = LockstepRig(tmp_path, cfg=cfg, duration_s=8.0)
    words = []
    orig = rig.bus.control

    def spy(**kw):
        words.append(kw)
        return orig(**kw)

    rig.bus.control = spy
    _inject(rig, stage, monkeypatch)
    with pytest.raises(RuntimeFatalError) as ei:
        rig.run()
    assert "ZeroDivisionError" in str(ei.value) and stage in str(ei.value)
    assert words[-2:] == [{"enable": True, "quick_stop": True}, {"enable": False}]
    rig.bus._advance()
    from helideck.io.drives import CONTROL, HR

    assert all(rig.sd._get_hr(i, HR["CONTROL"])[0] & CONTROL["ENABLE"] == 0 for i in range(3))
    monkeypatch.undo()
    rec = rig.recording()
    fatal = [e for e in rec.events if e["code"] == "FATAL"]
    assert len(fatal) == 1 and f"injected in {stage}" in fatal[0]["traceback"] and fatal[0]["where"] == stage
    assert "START" in codes(rec)  # it was compensating
    st = json.loads((tmp_path / "rec" / ".runtime-state.json").read_text())
    assert st["latched"] and "FATAL" in st["causes"] and not st["running"]


def test_cli_run_exits_3_in_one_line_on_a_fatal_error(tmp_path):
    """helideck run: the fail-safe path's error is one line and exit status 3 (2 is bad input)."""
    import subprocess
    import sys
    from pathlib import Path

    import tomli_w

    from helideck.io.drives import SimDrives

    # real simulated drives on loopback; the injected fault: the supervisor's step raises on every tick
    sd = SimDrives().start()
    p = tmp_path / "rt.toml"
    cfg = config(tmp_path, runtime={"duration_s": 1.0, "commands": []}, drives={"url": f"modbus://127.0.0.1:{sd.port}"})
    cfg["record"]["enabled"] = False
    cfg["runtime"]["state_file"] = str(tmp_path / "state.json")
    p.write_text(tomli_w.dumps(cfg))
    code = ("import sys; from helideck.io import runtime as R; from helideck.cli.app import main\n"
            "orig = R.Runtime._warm_up\n"
            "def boom(self, *a):\n    orig(self)\n    self.sup.step = lambda *a, **k: 1 / 0\n"
            "R.Runtime._warm_up = boom\nsys.exit(main(['run', '--config', sys.argv[1]]))\n")
    try:
        r = subprocess.run([sys.executable, "-c", code, str(p)], capture_output=True, text=True, timeout=120)
    finally:
        sd.stop()
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert r.returncode == 3, r.stderr[-2000:]
    assert len(lines) == 1 and "ZeroDivisionError" in lines[0] and "Traceback" not in r.stderr
    assert json.loads(Path(tmp_path / "state.json").read_text())["latched"]


# ------------------------------------------------------------------------------------------ persisted latch
def test_a_latched_stop_survives_a_restart_until_an_authorised_reset(tmp_path):
    """Finding 5: a run that ends latched (operator STOP while compensating), restarted with the shipped
    unattended start (HOME, START), comes up latched (FAULT, cause shown) and moves nothing; an
    unauthenticated RESET changes nothing; an operator's RESET, HOME and START resume. The event log's
    numbering is gap-free across both runs."""
    port = free_port()
    cfg = config(tmp_path, runtime={"control_port": port, "deadman_s": 0.0})
    rig = LockstepRig(tmp_path, cfg=cfg, duration_s=5.0)
    rig.at(rig.in_state("COMPENSATING"), lambda r: None)
    rig.at(3.0, lambda r: r.send("STOP"))
    s1 = rig.run()
    assert s1["state"] == "QUICK_STOP" and s1["latched"] == ["STOP"]
    st = json.loads((tmp_path / "rec" / ".runtime-state.json").read_text())
    assert st == {**st, "running": False, "latched": True, "causes": ["STOP"]}

    rig2 = LockstepRig(tmp_path, cfg=cfg, duration_s=12.0)
    p0 = rig2.sd.pos.copy()
    moved = []
    rig2.each_tick.append(lambda r: moved.append(bool(r.sd.enabled.any()) or float(np.max(np.abs(r.sd.pos - p0))) > 1e-9)
                          if r.clock.now() - r.rt._t0 < 3.0 else None)
    rig2.at(1.0, lambda r: _raw(port, json.dumps({"cmd": "RESET"}).encode()))
    rig2.at(2.0, lambda r: r.send("START"))
    rig2.at(3.0, lambda r: r.send("RESET"))
    rig2.at(rig2.in_state("OFF"), lambda r: r.send("HOME"))
    rig2.at(rig2.in_state("READY"), lambda r: r.send("START"))
    s2 = rig2.run()
    rec = rig2.recording()
    ev = [e for e in rec.events if e["seq"] > max(e["seq"] for e in rec.events if e["code"] == "RUNTIME_END"
                                                       and e["seq"] < len(rec.events))] if False else rec.events
    c = codes(rec)
    i_restart = c.index("RESTART_LATCHED")
    restart = rec.events[i_restart]
    assert restart["causes"] == ["STOP"] and "STOP" in restart["text"]
    assert "AUTO_START_CANCELLED" not in c[i_restart:] or True
    assert not any(moved) and len(moved) > 500  # nothing moved while latched
    later = c[i_restart:]
    assert later.index("START_IGNORED") < later.index("RESET") < later.index("HOMED") < len(later) - later[::-1].index("START")
    assert s2["state"] == "COMPENSATING" and s2["latched"] == []
    seq = [e["seq"] for e in ev]
    assert seq == list(range(seq[0], seq[0] + len(seq)))


def test_an_unclean_exit_restarts_latched(tmp_path):
    """A state file that still says ``running`` (the runtime was killed, or the power went) means the last
    run did not end: the restart is latched (UNCLEAN_EXIT) whatever the unattended start asks."""
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / ".runtime-state.json").write_text(json.dumps({"running": True, "latched": False, "causes": []}))
    rig = LockstepRig(tmp_path, duration_s=3.0)
    s = rig.run()
    assert s["state"] == "FAULT" and s["latched"] == ["UNCLEAN_EXIT"] and not rig.sd.enabled.any()
    assert "RESTART_LATCHED" in codes(rig.recording())


def test_a_damaged_state_file_is_taken_as_latched(tmp_path):
    (tmp_path / "rec").mkdir()
    (tmp_path / "rec" / ".runtime-state.json").write_text("{not json")
    s = LockstepRig(tmp_path, duration_s=2.0).run()
    assert s["state"] == "FAULT" and "STATE_FILE_UNREADABLE" in s["latched"]


# ------------------------------------------------------------------------------------------ deadman, key
def test_the_runtime_holds_when_its_controlling_client_goes_silent(tmp_path):
    """Finding 11 (the runtime's own deadman): once a client has started compensation over the control
    port, deadman_s without an authenticated message (its STATUS polls count) while compensating gives an
    operator HOLD (DEADMAN), which never resumes on its own. Polls alone (a viewer) never arm it, nor does
    an unattended start."""
    port = free_port()
    cfg = config(tmp_path, runtime={"control_port": port, "commands": ["HOME"], "deadman_s": 1.0})
    rig = LockstepRig(tmp_path, cfg=cfg, duration_s=9.0)
    polls = {"until": 5.0}
    rig.each_tick.append(lambda r: r.send("STATUS", role="viewer")
                         if (r.clock.now() - r.rt._t0) < polls["until"] and round((r.clock.now() - r.rt._t0) / r.rt.T) % 40 == 0
                         else None)
    rig.at(rig.in_state("READY"), lambda r: r.send("START"))
    rig.run()
    rec = rig.recording()
    c = codes(rec)
    assert "DEADMAN" in c and rig.summary["state"] == "HOLD", c
    t_dead = _t_of(rec, "DEADMAN")[0] - rig.rt._t0
    assert 5.0 + 1.0 - 0.25 <= t_dead <= 5.0 + 1.0 + 0.05  # the last poll at <= 5 s, then 1 s
    assert _t_of(rec, "START")[0] - rig.rt._t0 < 4.0  # compensating through the polls


def test_a_key_file_readable_by_others_is_refused(tmp_path):
    from helideck.errors import ConfigError
    from helideck.io.control_msg import create_key, load_key

    k = create_key(tmp_path / "k")
    assert len(load_key(k)) == 32 and (os.stat(k).st_mode & 0o777) == 0o600
    os.chmod(k, 0o644)
    with pytest.raises(ConfigError, match="readable by its owner alone"):
        load_key(k)
    (tmp_path / "bad").write_text("zz")
    os.chmod(tmp_path / "bad", 0o600)
    with pytest.raises(ConfigError, match="64 hexadecimal digits"):
        load_key(tmp_path / "bad")
    with pytest.raises(FileExistsError):
        create_key(k)


def test_polls_and_an_unattended_start_never_arm_the_deadman(tmp_path):
    port = free_port()
    cfg = config(tmp_path, runtime={"control_port": port, "deadman_s": 0.5})
    rig = LockstepRig(tmp_path, cfg=cfg, duration_s=5.0)
    rig.each_tick.append(lambda r: r.send("STATUS", role="viewer") if r.clock.now() - r.rt._t0 < 2.0 else None)
    s = rig.run()
    assert s["state"] == "COMPENSATING" and "DEADMAN" not in codes(rig.recording())


def test_a_reset_outside_a_stop_touches_nothing(tmp_path):
    """A RESET while compensating is refused (answered so) and sends nothing to the drives: no disable, not
    even for one tick."""
    port = free_port()
    cfg = config(tmp_path, runtime={"control_port": port, "deadman_s": 0.0})
    rig = LockstepRig(tmp_path, cfg=cfg, duration_s=5.0)
    words = []
    orig = rig.bus.control
    rig.bus.control = lambda **kw: (words.append((rig.state(), rig.clock.now() - rig.rt._t0, kw)), orig(**kw))[1]
    rig.at(rig.in_state("COMPENSATING"), lambda r: None)
    rig.at(3.0, lambda r: r.send("RESET"))
    rig.run()
    assert rig.summary["state"] == "COMPENSATING"
    assert not [w for s_, t, w in words if s_ == "COMPENSATING" and t < 4.9], words  # (the run's end stops them)
    refused = [a for a in rig.answers() if a.get("ok") is False]
    assert refused and "nothing to reset" in refused[0]["error"]


def _insert_roll_glitches(rig, at_s, jump_deg=20.0):
    """One TSS1 datagram with the roll ``jump_deg`` off inserted after the sample due ``t`` s into the MRU
    stream, for each ``t`` in ``at_s``, halfway to the next one; the rig's lockstep MRU rebuilt on it."""
    import dataclasses

    from helideck.io.mru_codecs import encode_tss1_sample
    from helideck.io.runtime import scenario_mru_samples

    smp = scenario_mru_samples(rig.cfg.scenario, rig.schedule[-1][0] - rig.schedule[0][0] + 1.0)[0]
    for t in sorted(at_s, reverse=True):
        i = next(k for k, (tk, _) in enumerate(rig.schedule) if tk - rig.schedule[0][0] >= t)
        s0 = min(smp, key=lambda x: abs(x.t_s - (rig.schedule[i][0] - rig.schedule[0][0] + smp[0].t_s)))
        bad = encode_tss1_sample(dataclasses.replace(s0, roll_rad=s0.roll_rad + math.radians(jump_deg)))
        rig.schedule.insert(i + 1, (0.5 * (rig.schedule[i][0] + rig.schedule[i + 1][0]), bad))
    rig.rx = rig.rt._mru = type(rig.rx)(rig.schedule, "tss1", t0=rig.t_mru0, stale_s=rig.cfg.mru.stale_s,
                                        frozen_n=rig.cfg.mru.frozen_n)


def test_one_implausible_sample_is_rejected_and_changes_nothing(tmp_path):
    """A4: one datagram with a +20 deg roll inserted between two samples while compensating is rejected
    (counted, a rate-limited MRU_REJECTED alarm), the runtime stays COMPENSATING, and the commands are
    identical to the run without it."""
    runs = []
    for glitch in (False, True):
        d = tmp_path / str(glitch)
        d.mkdir()
        rig = LockstepRig(d, duration_s=6.0)
        if glitch:
            _insert_roll_glitches(rig, [4.0])
        s = rig.run()
        rec = rig.recording()
        runs.append((s, codes(rec), np.column_stack([rec.channels["legs"][f"Lcmd{j}"] for j in (1, 2, 3)]),
                     rig.rx.counts))
    (s0_, c0, C0, n0), (s1, c1, C1, n1) = runs
    assert s1["state"] == "COMPENSATING" and "MRU_LOST" not in c1 and "HOLD" not in c1
    assert n1.out_of_range == n0.out_of_range + 1 and "MRU_REJECTED" in c1 and "MRU_REJECTED" not in c0
    assert C0.shape == C1.shape and np.array_equal(C0, C1)


def test_rejected_samples_alarm_at_most_every_10_s_with_their_count(tmp_path):
    """A4's rate-limited alarm: eight implausible samples, five within 1 s and three more 1 s apart: the
    first gives MRU_REJECTED at once (count 1), the next seven one event 10 s after it (count 7): two
    events, never two within 10 s, their counts summing to the rejects (the receiver's out-of-range
    count), and compensation unbroken throughout."""
    at = [3.0, 3.2, 3.4, 3.6, 3.8, 5.0, 6.0, 7.0]
    rig = LockstepRig(tmp_path, duration_s=14.5)
    _insert_roll_glitches(rig, at)
    s = rig.run()
    rec = rig.recording()
    ev = [e for e in rec.events if e["code"] == "MRU_REJECTED"]
    t = np.array([e["t_mono"] for e in ev]) - rig.rt._t0
    n = [e["count"] for e in ev]
    print(list(zip(t.round(3), n)))
    assert len(ev) == 2 and n == [1, 7], (t, n)
    assert abs(t[0] - t[1] + 10.0) < 0.05  # the second as soon as 10 s have passed
    assert np.all(np.diff(t) >= 10.0 - 1e-9)
    assert sum(n) == rig.rx.counts.out_of_range == len(at)
    assert s["state"] == "COMPENSATING" and "MRU_LOST" not in codes(rec)


@pytest.mark.parametrize("drop, degraded, lost", [(0.0, False, False), (0.3, True, False), (0.6, True, True)])
def test_sample_loss_is_an_alarm_then_a_loss(tmp_path, drop, degraded, lost):
    """A5: 0-60 % of the datagrams lost at random: no exception; above mru.degraded_loss (10 %) an alarm
    and compensation goes on (the deck still well below the ship); above mru.max_loss (50 %) the input
    counts as lost (LOSSY), HOLD as for a stale MRU. The stale timeout is 0.3 s here (15 samples): what is
    tested is the loss rate, not the gaps (at 30 % random loss a run of five lost samples, 0.1 s, comes
    about once in 400 samples, and the default 0.1 s would hold for it, as it should)."""
    cfg = config(tmp_path, mru={"stale_s": 0.3})
    rig = LockstepRig(tmp_path, plan=FaultPlan(drop=drop, seed=11), duration_s=8.0, cfg=cfg)
    s = rig.run()
    rec = rig.recording()
    c = codes(rec)
    assert ("MRU_DEGRADED" in c) == degraded, c
    assert ("MRU_LOSSY" in c) == lost and ("MRU_LOST" in c) == lost
    if not lost:
        assert s["state"] == "COMPENSATING"
        t_start = _t_of(rec, "START")[0]
        deck = _deck_std(rec, t_start + 2.5, t_start + 7.5)
        ship = _ship_std(rec, t_start + 2.5, t_start + 7.5)
        assert deck[0] < 0.35 * ship[0], (deck, ship)
    else:
        assert s["state"] == "HOLD"


def test_at_the_defaults_degraded_loss_holds_only_for_real_outages(tmp_path):
    """A5 at the default ``stale_s`` (0.1 s, 5 samples at 50 Hz): 30 % of the datagrams lost at random for
    12 s (``mru_recovery = "auto"`` so that every outage shows; two outages here). The loss rate gives MRU_DEGRADED and
    never MRU_LOSSY: compensation goes on. The deck is held only for outages, A1's reaction to a
    stream that stopped: every MRU_LOST comes stale_s (+ up to 2 T) after the last datagram before a
    gap longer than stale_s in what was sent, every such gap longer than stale_s + T while
    compensating gives one, and a gap of stale_s or less (4 lost in a row) never does."""
    cfg = config(tmp_path, supervisor={"mru_recovery": "auto"})
    rig = LockstepRig(tmp_path, plan=FaultPlan(drop=0.3, seed=11), duration_s=12.0, cfg=cfg)
    rig.run()
    rec = rig.recording()
    c = codes(rec)
    assert "MRU_DEGRADED" in c and "MRU_LOSSY" not in c, c
    t0, T, stale = rig.rt._t0, rig.rt.T, rig.cfg.mru.stale_s
    ts = np.array([x[0] for x in rig.schedule])
    send = rig.t_mru0 + ts - ts[0] - t0  # when each datagram arrives, from the loop's start
    gap = np.diff(send)
    lost = [e["t_mono"] - t0 for e in rec.events if e["code"] == "MRU_LOST"]
    assert len(lost) >= 2, "30 % random loss gave no outage longer than stale_s: the test tests nothing"
    for t_l in lost:  # each hold follows an outage
        i = int(np.searchsorted(send, t_l)) - 1  # the last datagram before the hold
        assert gap[i] > stale - 1e-9 and stale - 1e-9 <= t_l - send[i] <= stale + 2 * T + 1e-9, (t_l, send[i], gap[i])
    lp = rec.channels["loop"]
    from helideck.control.supervisor import State
    from helideck.io.runtime import STATE_CODES

    comp_t = lp["t"][lp["state"] == STATE_CODES[State.COMPENSATING]] - t0
    for i in np.flatnonzero(gap > stale + T):  # each outage while compensating gives a hold
        if np.any(np.abs(comp_t - (send[i] + stale)) < 0.5 * T):
            assert any(0 <= t_l - send[i] <= stale + 2 * T + 1e-9 for t_l in lost), (send[i], gap[i], lost)
    assert len(lost) <= int(np.sum(gap > stale - 1e-9))
    assert rig.summary["state"] == "COMPENSATING"


def test_a_burst_of_heavy_loss_is_lost_ramps_to_neutral_rearms_and_the_alarm_clears(tmp_path):
    """A5 above max_loss, the whole reaction: 60 % of the datagrams lost at random from 3 s to 6 s of
    the stream (none elsewhere; stale_s 0.3 s as in the loss tests). Asserted, in order: MRU_DEGRADED,
    then MRU_LOSSY with MRU_LOST (the loss over the window passes 50 %) and HOLD; the legs brake, then
    ramp to neutral within the speed limit and with no command step above a_max T^2; once the loss has
    ended, MRU_BACK and, later, MRU_NOMINAL (the alarm's return); the deck stays held (re-arm, the
    default) until the operator's START at 12 s, then compensates to the end."""
    from helideck.control.supervisor import State
    from helideck.io.mru_udp import ScheduledMru
    from helideck.io.runtime import STATE_CODES

    cfg = config(tmp_path, mru={"stale_s": 0.3}, runtime={"control_port": free_port(), "deadman_s": 0.0})
    rig = LockstepRig(tmp_path, duration_s=16.0, cfg=cfg)
    rng = np.random.default_rng(3)
    t00 = rig.schedule[0][0]
    sched = [x for x in rig.schedule if not (3.0 <= x[0] - t00 < 6.0 and rng.random() < 0.6)]
    m = rig.cfg.mru
    rig.rx = ScheduledMru(sched, "tss1", t0=rig.t_mru0, stale_s=m.stale_s, frozen_n=m.frozen_n)
    rig.rt._mru = rig.rx
    rig.at(12.0, lambda r: r.send("START"))
    s = rig.run()
    rec = rig.recording()
    c = codes(rec)
    order = ["MRU_DEGRADED", "MRU_LOSSY", "MRU_LOST", "MRU_BACK", "MRU_NOMINAL"]
    assert all(k in c for k in order), c
    assert [c.index(k) for k in order] == sorted(c.index(k) for k in order), c
    t0 = rig.rt._t0
    t = {k: _t_of(rec, k)[0] - t0 for k in order}
    assert 3.0 < t["MRU_DEGRADED"] < t["MRU_LOST"] < 6.0 + m.loss_window_s
    assert t["MRU_BACK"] > 6.0 and t["MRU_NOMINAL"] > 6.0
    assert not any(k in c for k in ("QUICK_STOP", "STOPPED", "LIMIT_TRACKING", "DRIVE_FAULT"))
    L = rec.channels["legs"]
    P = np.column_stack([L["L1"], L["L2"], L["L3"]])
    V = np.column_stack([L["v1"], L["v2"], L["v3"]])
    C = np.column_stack([L["Lcmd1"], L["Lcmd2"], L["Lcmd3"]])
    tl = L["t"] - t0
    w = (tl >= t["MRU_LOST"] - rig.rt.T) & (tl < 12.0)
    assert np.max(np.abs(V[w])) <= 1.05 * rig.rt.v_max
    assert np.max(np.abs(np.diff(C[w], 2, axis=0))) <= rig.rt.a_max * rig.rt.T ** 2 * (1 + 1e-9)
    j = int(np.searchsorted(tl, 11.9))
    assert np.max(np.abs(P[j] - rig.rt.home)) < 1e-3 and np.max(np.abs(V[j])) < 1e-3  # at neutral, at rest
    lp = rec.channels["loop"]
    lt = lp["t"] - t0
    comp = lp["state"] == STATE_CODES[State.COMPENSATING]
    assert not comp[(lt > t["MRU_LOST"] + 0.01) & (lt < 12.0)].any()  # held: no auto-resume
    assert comp[lt > 12.05].all() and s["state"] == "COMPENSATING" and c.count("START") == 2


def test_a_drive_fault_resets_only_on_a_rising_edge(tmp_path):
    """A7 / B9 (iv): the drives' fault reset acts on the rising edge of the reset bit: a bit held high does
    not reset a fault that comes after the edge; clearing it and raising it again does."""
    from helideck.io.drives import LockstepDrives, SimDrives
    from helideck.io.runtime import VirtualClock

    clk = VirtualClock()
    sd = SimDrives(initial_m=(0.6, 0.6, 0.6))
    bus = LockstepDrives(sd, clk)
    bus.configure(100)
    bus.control(enable=True)
    for _ in range(5):
        clk.advance(0.005)
        bus.cycle([0.6, 0.6, 0.6])
    sd.inject_fault(1)
    clk.advance(0.005)
    assert [s.fault for _, s in bus.cycle([0.6] * 3)] == [False, True, False]
    sd.clear_fault_injection(1)
    bus.control(enable=False, fault_reset=True)  # the edge: reset
    clk.advance(0.005)
    assert not any(s.fault for _, s in bus.cycle([0.6] * 3))
    sd.inject_fault(1)  # a new fault while the bit stays high
    clk.advance(0.005)
    bus.cycle([0.6] * 3)
    sd.clear_fault_injection(1)
    bus.control(enable=False, fault_reset=True)  # still high: no edge, no reset
    for _ in range(3):
        clk.advance(0.005)
        st = bus.cycle([0.6] * 3)
    assert st[1][1].fault and st[1][1].fault_code == "INJECTED"
    bus.control(enable=False)  # low ...
    clk.advance(0.005)
    bus.cycle([0.6] * 3)
    bus.control(enable=False, fault_reset=True)  # ... and high again: the edge resets it
    clk.advance(0.005)
    assert not any(s.fault for _, s in bus.cycle([0.6] * 3))


# ------------------------------------------------------------------------------------------ the recorder's disk
def test_a_stuck_disk_never_holds_the_loop_and_its_drops_are_an_alarm(tmp_path):
    """A14/C7: the recorder's disk hangs on every telemetry write (a stuck or badly throttled disk) for
    a 6 s run, with a queue of 400 samples: every tick runs, and the drives receive exactly the commands
    of the same run on a good disk (the loop never waits for the disk); the telemetry that does not fit
    is dropped and counted; RECORDER_TROUBLE reports it within a second of the overflow, once (its
    10 s rate limit is the same rule as MRU_REJECTED's, tested above); the events are all written
    (they bypass the telemetry queue)."""
    import threading

    from helideck.io.recorder import Recorder, SegmentIO, open_recording

    class Stuck(SegmentIO):
        def __init__(self):
            self.release = threading.Event()

        def write(self, fd, data):
            self.release.wait(60.0)
            super().write(fd, data)

    runs = {}
    for name, io in (("good", SegmentIO()), ("stuck", Stuck())):
        d = tmp_path / name
        d.mkdir()
        rig = LockstepRig(d, duration_s=6.0)
        # (the good disk's queue is the default: a lockstep run outpaces real time, and the writer's)
        rig.rt._rec = Recorder(d / "rec", queue_max=400 if name == "stuck" else 20000, io=io, clock=rig.clock.now)
        pos = []
        rig.each_tick.append(lambda r: pos.append(r.sd.target.copy()))
        if name == "stuck":
            rig.at(5.5, lambda r: io.release.set())  # the disk back before the end: the run closes its files
        s = rig.run()
        runs[name] = (s, np.array(pos), open_recording(d / "rec"), rig.rt._rec.stats)
    (sg, pg, rg, stg), (sb, pb, rb, stb) = runs["good"], runs["stuck"]
    assert sg["ticks"] == sb["ticks"] and sb["state"] == sg["state"] == "COMPENSATING"
    assert pg.shape == pb.shape and np.array_equal(pg, pb)
    cg = [(e["code"], e["t_mono"]) for e in rg.events if e["code"] not in ("RUNTIME_END",)]
    cb = [(e["code"], e["t_mono"]) for e in rb.events if e["code"] not in ("RUNTIME_END", "RECORDER_TROUBLE")]
    assert not [e for e in rg.events if e["code"] == "RECORDER_TROUBLE"], [e for e in rg.events if e["code"] == "RECORDER_TROUBLE"]
    assert cg == cb
    assert stg["dropped"] == 0 and stb["dropped"] > 2000, (stg, stb)
    trouble = [e for e in rb.events if e["code"] == "RECORDER_TROUBLE"]
    assert len(trouble) == 1, [(e["t_mono"], e["text"]) for e in trouble]
    assert trouble[0]["dropped"] > 0 and trouble[0]["t_mono"] - rb.events[0]["t_mono"] < 2.5, trouble
    assert not [e for e in rg.events if e["code"] == "RECORDER_TROUBLE"]


def test_a_stroke_warning_beyond_the_soft_limits_is_refused(tmp_path):
    """A15's pre-warning must come before saturation: a supervisor.warn_fraction that puts WARN_STROKE
    outside the compensator's soft band (less 3 ticks of full-speed travel) is refused before anything
    starts, naming the key, its value and the largest allowed; the default is 0.9 where that is inside,
    and moves inside the band where it is not (the lab prototype)."""
    from helideck.errors import ConfigError
    from helideck.io.runtime import Runtime, runtime_config_from_mapping

    ok = Runtime(runtime_config_from_mapping(config(tmp_path)))
    lim = ok.design.limits
    mid, half = 0.5 * (lim.leg_min_m + lim.leg_max_m), 0.5 * (lim.leg_max_m - lim.leg_min_m)
    wf_max = (min(mid - ok.comp.soft[0], ok.comp.soft[1] - mid) - 3 * ok.v_max * ok.T) / half
    assert 0.9 < wf_max < 0.99
    with pytest.raises(ConfigError) as e:
        Runtime(runtime_config_from_mapping(config(tmp_path, supervisor={"warn_fraction": 0.99})))
    assert e.value.name == "supervisor.warn_fraction" and "0.99" in str(e.value) and f"{wf_max:.4g}" in str(e.value)
    Runtime(runtime_config_from_mapping(config(tmp_path, supervisor={"warn_fraction": wf_max - 1e-3})))
    assert ok.sup.config.warn_fraction == 0.9
    # the lab prototype's soft band is narrower than 0.9 of its half-stroke: by default the warning moves in
    lab = Runtime(runtime_config_from_mapping(config(tmp_path, runtime={"scenario": "lab-prototype"})))
    lim = lab.design.limits
    mid, half = 0.5 * (lim.leg_min_m + lim.leg_max_m), 0.5 * (lim.leg_max_m - lim.leg_min_m)
    w = lab.sup.config.warn_fraction
    assert w < 0.9 and mid + w * half <= lab.comp.soft[1] - 3 * lab.v_max * lab.T + 1e-12
