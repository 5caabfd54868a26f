"""The control runtime on loopback (issue 9): faults injected, states, event logs and deck motion asserted.

Every test starts its peers (simulated drives on Modbus TCP, a simulated MRU on UDP, the runtime) and
stops them. The drives here are the fast rate-limited servos of ``SimDrives``; the end-to-end test
(``test_runtime_e2e.py``) uses the drives on the project's plant models.
"""

from __future__ import annotations

import time

import numpy as np
import pytest

from helideck.errors import ConfigError
from helideck.io.mru_udp import FaultPlan
from helideck.io.runtime import _rot, _rpy, runtime_config_from_mapping
from runtime_harness import DelayProxy, Rig, codes, config, free_port, out_of_range, send_command


def _deck_std(rec, t0, t1):
    d = rec.channels["deck"]
    m = (d["t"] >= t0) & (d["t"] < t1)
    return np.degrees(np.std(d["roll"][m])), np.degrees(np.std(d["pitch"][m]))


def _ship_std(rec, t0, t1):
    d = rec.channels["mru"]
    m = (d["t"] >= t0) & (d["t"] < t1) & (d["status"] == 0)
    return np.degrees(np.std(d["roll"][m])), np.degrees(np.std(d["pitch"][m]))


def _t_of(rec, code):
    return [e["t_mono"] for e in rec.events if e["code"] == code]


def test_rotation_helpers_match_the_library():
    from helideck.kinematics.rotations import matrix_to_rpy, rpy_to_matrix

    rng = np.random.default_rng(0)
    for a in rng.uniform(-1.2, 1.2, (200, 3)):
        assert np.allclose(_rot(*a), rpy_to_matrix(*a), atol=1e-14)
        assert np.allclose(_rpy(_rot(*a)), matrix_to_rpy(rpy_to_matrix(*a)), atol=1e-12)


# ------------------------------------------------------------------------------------------ MRU faults
@pytest.mark.parametrize("fault", ["silent", "frozen", "invalid", "out_of_range"])
def test_mru_fault_holds_then_ramps_to_neutral_and_recovers(tmp_path, fault):
    """A 1.5 s MRU fault while compensating: HOLD at once, the legs ramp to neutral within the speed and
    acceleration limits after hold_s, and compensation resumes recover_s after the MRU is good again."""
    win = (3.0, 4.5)
    plan = FaultPlan(**{fault: (win,)}) if fault != "out_of_range" else FaultPlan()
    hook = out_of_range(win) if fault == "out_of_range" else None
    rig = Rig(tmp_path, plan=plan, samples_hook=hook, duration_s=6.5).start()
    rig.join()
    rec = rig.recording()
    c = codes(rec)
    assert "START" in c and "MRU_LOST" in c and "MRU_BACK" in c, [(e["code"], e.get("text")) for e in rec.events]
    assert c.index("START") < c.index("MRU_LOST") < c.index("MRU_BACK")
    verdict = {"silent": "MRU_STALE", "frozen": "MRU_FROZEN", "invalid": "MRU_INVALID", "out_of_range": "MRU_OUT_OF_RANGE"}
    assert verdict[fault] in c
    base = rig.schedule[0][0]  # the stream's time origin (stream_udp sends the first datagram at t_mru0)
    t_fault = rig.t_mru0 + win[0] - base
    t_lost = _t_of(rec, "MRU_LOST")[0]
    # detection: stale after stale_s; frozen after frozen_n samples (10 at 50 Hz); else the next sample
    assert 0.0 <= t_lost - t_fault < {"silent": 0.2, "frozen": 0.3}.get(fault, 0.1) + 0.05
    # no latched stop, no fault: HOLD is not a stop
    assert not any(k in c for k in ("QUICK_STOP", "STOPPED", "LIMIT_TRACKING", "DRIVE_FAULT"))
    # the ramp: after hold_s the legs go towards neutral within the limits
    L = rec.channels["legs"]
    V = np.column_stack([L["v1"], L["v2"], L["v3"]])  # as the drives report them
    m = (L["t"] > t_lost + rig.cfg.supervisor.hold_s + 0.05) & (L["t"] < _t_of(rec, "MRU_BACK")[0])
    assert m.sum() > 50
    assert np.max(np.abs(V[m])) <= 1.05 * rig.rt.v_max
    L = rec.channels["legs"]
    j = np.searchsorted(L["t"], _t_of(rec, "MRU_BACK")[0]) - 1
    moved_home = np.abs(np.array([L["L1"][j], L["L2"][j], L["L3"][j]]) - rig.rt.home)
    i = np.searchsorted(L["t"], t_lost)
    before = np.abs(np.array([L["L1"][i], L["L2"][i], L["L3"][i]]) - rig.rt.home)
    assert np.max(moved_home) < max(0.3 * np.max(before), 0.01)
    # back after recover_s of good samples: compensating at the end
    assert rig.summary["state"] == "COMPENSATING"
    assert _t_of(rec, "MRU_BACK")[0] - (rig.t_mru0 + win[1] - base) >= rig.cfg.supervisor.recover_s - 0.05


def test_udp_loss_reordering_duplication_keep_compensating(tmp_path):
    plan = FaultPlan(drop=0.15, duplicate=0.1, reorder=0.1, seed=3)
    rig = Rig(tmp_path, plan=plan, duration_s=8.5).start()
    rig.join()
    rec = rig.recording()
    c = codes(rec)
    assert "START" in c and "MRU_LOST" not in c, c
    assert rig.summary["state"] == "COMPENSATING", [(e["code"], e.get("text")) for e in rec.events][-8:]
    t_start = _t_of(rec, "START")[0]
    # compensation works through the faults: the deck moves a fraction of the ship (after the fade)
    deck = _deck_std(rec, t_start + 2.5, t_start + 8.0)
    ship = _ship_std(rec, t_start + 2.5, t_start + 8.0)
    assert deck[0] < 0.35 * ship[0] and deck[1] < 0.5 * ship[1], (deck, ship)
    # a reordered (older) sample never becomes a set-point jump
    L = rec.channels["legs"]
    dcmd = np.abs(np.diff(np.column_stack([L["Lcmd1"], L["Lcmd2"], L["Lcmd3"]]), axis=0))
    assert dcmd.max() <= rig.rt.v_max * rig.rt.T * 1.0001


# ------------------------------------------------------------------------------------------ drive faults
def test_single_drive_fault_stops_all_three(tmp_path):
    rig = Rig(tmp_path, duration_s=7.0).start()
    rig.wait_state("COMPENSATING", 8.0)
    time.sleep(1.5)
    rig.sd.inject_fault(1)
    t_inj = time.monotonic()
    rig.wait_state("FAULT", 3.0)
    time.sleep(0.3)
    assert not rig.sd.enabled.any()  # the coordinated stop: all three, not only the faulted one
    assert np.max(np.abs(rig.sd.vel)) < 1e-6
    rig.join()
    rec = rig.recording()
    c = codes(rec)
    assert "DRIVE_FAULT" in c and "STOPPED" in c
    assert _t_of(rec, "DRIVE_FAULT")[0] - t_inj < 0.1
    assert any("INJECTED" in str(e.get("codes")) for e in rec.events if e["code"] == "DRIVE_STATUS")
    assert rig.summary["state"] == "FAULT" and "DRIVE_FAULT" in rig.summary["latched"]


def test_encoder_jump_trips_the_tracking_limit(tmp_path):
    rig = Rig(tmp_path, duration_s=6.0).start()
    rig.wait_state("COMPENSATING", 8.0)
    time.sleep(1.0)
    rig.sd.inject_encoder_jump(2, 0.08)  # beyond the 0.05 m tracking limit
    rig.wait_state("FAULT", 3.0)
    rig.join()
    c = codes(rig.recording())
    assert "LIMIT_TRACKING" in c or "LIMIT_STROKE" in c, c
    assert rig.summary["state"] == "FAULT"


def test_drive_server_killed_is_comm_lost_and_the_drives_stop(tmp_path):
    rig = Rig(tmp_path, duration_s=6.0).start()
    rig.wait_state("COMPENSATING", 8.0)
    time.sleep(1.0)
    rig.sd.stop()  # the drives' server dies
    t_kill = time.monotonic()
    rig.wait_state("FAULT", 3.0)
    rig.join()
    rec = rig.recording()
    assert "COMM_LOST" in codes(rec)
    assert _t_of(rec, "COMM_LOST")[0] - t_kill < 0.2
    assert rig.summary["state"] == "FAULT"


def test_slow_drive_responses_overrun_but_do_not_stop(tmp_path):
    """Responses held 6 ms each (3 per tick > the 5 ms period): the loop overruns and counts it, skips the
    missed ticks (no burst), and keeps compensating. What is tested is the overrun, not a lost exchange
    (test_drive_server_killed_is_comm_lost...): the timeout is 40 ms and two exchanges in a row may go
    unanswered, since on a loaded 2-core machine a 6 ms hold in a Python proxy thread came back after
    more than 20 ms once (a CI run: COMM_LOST, then FAULT)."""
    rig = Rig(tmp_path, duration_s=6.0, cfg=config(tmp_path, drives={"timeout_ms": 40.0, "max_missed": 2}))
    rig.sd.start()
    proxy = DelayProxy((rig.sd.host, rig.sd.port), 0.006)
    from helideck.io.drives import DriveBus

    rig.bus = DriveBus("127.0.0.1", proxy.port, timeout_s=rig.cfg.drives.timeout_ms * 1e-3)
    rig.sd.start = lambda: rig.sd  # already started
    orig = Rig.start

    def start(self):
        import threading

        self._rt_th = threading.Thread(target=self._run, daemon=True)
        self._rt_th.start()
        self._mru_th = threading.Thread(target=self._stream, daemon=True)
        self._mru_th.start()
        return self

    Rig.start = start
    try:
        rig.start()
    finally:
        Rig.start = orig
    s = rig.join()
    proxy.close()
    assert s["overruns"] > 50 and s["ticks_skipped"] > 50
    assert s["period_ms"]["p50"] > 15.0  # three held responses per tick
    assert s["period_ms"]["min"] > 0.5 * 5.0  # skipped, not run late in a burst
    assert s["state"] == "COMPENSATING", codes(rig.recording())
    assert "OVERRUN" in codes(rig.recording())


def test_loop_overruns_are_counted_and_skipped(tmp_path, monkeypatch):
    """The estimator made slow (40 ms every 20th MRU sample): overruns are counted, the missed ticks
    skipped (the next period is never short), and the loop keeps its phase (absolute deadlines)."""
    rig = Rig(tmp_path, duration_s=6.0)
    node = rig.rt.comp.node
    n = {"k": 0}

    def slow(t):
        n["k"] += 1
        if n["k"] % 20 == 0:
            time.sleep(0.04)
        return node(t)

    rig.rt.comp.node = slow
    rig.start()
    s = rig.join()
    assert s["overruns"] >= 5
    assert s["ticks_skipped"] >= 5 * 7
    rec = rig.recording()
    lp = rec.channels["loop"]
    big = np.flatnonzero(lp["period"] > 0.03)
    assert big.size >= 5
    # after each long tick the next starts on the grid: its period is not a burst of catch-up ticks
    after = lp["period"][big[big + 1 < lp["period"].size] + 1]
    assert np.all(after > 0.5 * rig.rt.T)
    # phase: tick start times stay on t0 + k T (within scheduling noise)
    t = lp["t"]
    ph = ((t - t[0]) / rig.rt.T) % 1.0
    ph = np.minimum(ph, 1 - ph)
    assert np.median(ph) < 0.2


def test_wall_clock_jump_changes_nothing(tmp_path, monkeypatch):
    """The wall clock jumps an hour forward and back mid-run; only time.monotonic schedules, so the
    periods, the states and the event order are unaffected (event t_wall shows the jump)."""
    import time as _time

    real = _time.time
    t_start = real()
    monkeypatch.setattr(_time, "time", lambda: real() + (3600.0 if 2.0 < real() - t_start < 4.0 else 0.0))
    rig = Rig(tmp_path, duration_s=6.0).start()
    s = rig.join()
    assert s["state"] == "COMPENSATING"
    rec = rig.recording()
    tm = [e["t_mono"] for e in rec.events]
    assert tm == sorted(tm)
    lp = rec.channels["loop"]
    assert np.all(lp["period"] < 0.2) and np.all(lp["period"] > 0)


# ------------------------------------------------------------------------------------------ STOP
def test_stop_in_every_state_latches(tmp_path):
    """STOP over the control port in OFF, HOMING, READY, COMPENSATING, HOLD, QUICK_STOP and FAULT: each
    latches a stop, nothing restarts on START, and only RESET, HOME, START resume."""
    port = free_port()
    cfg = config(tmp_path, runtime={"commands": [], "control_port": port}, supervisor={"homing_speed_fraction": 0.2})
    rig = Rig(tmp_path, cfg=cfg, duration_s=40.0, drives_offset_m=0.4, plan=FaultPlan(silent=((18.0, 40.0),)))
    rig.start()
    seen = {}

    def stop_in(state):
        r = send_command(port, "STOP")
        seen[state] = r
        time.sleep(0.1)
        assert rig.rt.sup.latched
        assert send_command(port, "START")["state"] in ("QUICK_STOP", "FAULT")
        time.sleep(0.1)
        assert rig.rt.sup.state.value in ("QUICK_STOP", "FAULT")

    def reset():
        deadline = time.monotonic() + 5
        while rig.rt.sup.state.value != "OFF":
            send_command(port, "RESET")
            time.sleep(0.3)
            assert time.monotonic() < deadline
    time.sleep(0.5)
    assert rig.rt.sup.state.value == "OFF"
    stop_in("OFF")
    reset()
    send_command(port, "HOME")
    rig.wait_state("HOMING", 2)
    stop_in("HOMING")
    reset()
    send_command(port, "HOME")
    rig.wait_state("READY", 6)
    stop_in("READY")
    reset()
    send_command(port, "HOME")
    rig.wait_state("READY", 6)
    send_command(port, "START")
    rig.wait_state("COMPENSATING", 2)
    stop_in("COMPENSATING")
    reset()
    send_command(port, "HOME")
    rig.wait_state("READY", 8)
    send_command(port, "START")
    rig.wait_state("COMPENSATING", 2)
    rig.wait_state("HOLD", 20)  # the MRU goes silent at 18 s
    stop_in("HOLD")
    stop_in("QUICK_STOP")
    reset()
    send_command(port, "HOME")
    rig.wait_state("HOMING", 2)
    rig.sd.inject_fault(0)
    rig.wait_state("FAULT", 3)
    stop_in("FAULT")
    rig.rt.request_exit()
    rig.join()
    assert set(seen) == {"OFF", "HOMING", "READY", "COMPENSATING", "HOLD", "QUICK_STOP", "FAULT"}
    c = codes(rig.recording())
    assert c.count("STOP") >= 7 and "START_IGNORED" in c


# ------------------------------------------------------------------------------------------ configs
@pytest.mark.parametrize("over,match", [
    ({"drives": {"watchdog_ms": 0}}, "drives.watchdog_ms = 0 is invalid: must be > 0 ms"),
    ({"drives": {"watchdog_ms": 10}}, "drives.watchdog_ms = 10 is invalid: must be >= 3 control periods"),
    ({"drives": {"timeout_ms": 200.0}}, "drives.timeout_ms = 200 is invalid: must be < drives.watchdog_ms"),
    ({"runtime": {"rate_hz": 0.0}}, "runtime.rate_hz = 0 is invalid"),
    ({"runtime": {"rate_hz": 5000.0}}, "runtime.rate_hz = 5000 is invalid"),
    ({"runtime": {"scenario": "atlantis"}}, "runtime.scenario = 'atlantis' is invalid"),
    ({"runtime": {"commands": ["FLY"]}}, "runtime.commands.0"),
    ({"mru": {"url": "tcp://x:1"}}, "mru.url = 'tcp://x:1' is invalid"),
    ({"drives": {"url": "modbus://nohost"}}, "drives.url = 'modbus://nohost' is invalid"),
    ({"mru": {"rate": 50}}, "unknown key 'mru.rate'"),
    ({"supervisor": {"tracking_max_m": -1.0}}, "supervisor.tracking_max_m = -1 is invalid"),
])
def test_invalid_configs_are_refused_before_anything_starts(tmp_path, over, match):
    with pytest.raises(ConfigError) as ei:
        runtime_config_from_mapping(config(tmp_path, **over), origin="t.toml")
    assert match in str(ei.value)


def test_cli_refuses_a_config_without_watchdog_in_one_line(tmp_path):
    import subprocess
    import sys
    from pathlib import Path

    p = tmp_path / "rt.toml"
    p.write_text('[runtime]\nscenario = "default"\n[drives]\nwatchdog_ms = 0\n')
    exe = Path(sys.executable).with_name("helideck")
    r = subprocess.run([str(exe), "run", "--config", str(p)], capture_output=True, text=True, timeout=120)
    assert r.returncode == 2
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "drives.watchdog_ms = 0 is invalid" in lines[0] and "Traceback" not in r.stderr
    assert not (tmp_path / "out").exists()


def test_the_shipped_example_config_is_valid():
    from pathlib import Path

    from helideck.io.runtime import load_runtime_config

    cfg = load_runtime_config(Path(__file__).parents[1] / "examples" / "runtime-loopback.toml")
    assert cfg.drives.watchdog_ms == 100 and cfg.runtime.rate_hz == 200.0 and cfg.scenario.name == "default"


def test_runtime_over_serial_mru_and_the_la23_board(tmp_path):
    """The lab prototype's chain: TSS1 over a serial line (a pseudo-terminal) and the LA23 board's ASCII
    protocol (``SimLa23`` on another one); the runtime homes, compensates (within the LA23's 5 mm/s),
    and a STOP latches the board's own quick stop."""
    import os
    import threading

    from helideck.io.la23_ascii import SimLa23
    from helideck.io.mru_udp import encode_stream
    from helideck.io.runtime import Runtime, _scenario, scenario_mru_samples

    board = SimLa23()
    dev = board.start()
    master, slave = os.openpty()
    cfg = runtime_config_from_mapping(config(
        tmp_path, runtime={"rate_hz": 50.0, "scenario": "lab-prototype", "fade_s": 1.0},
        mru={"url": f"serial://{os.ttyname(slave)}?baud=19200"},
        drives={"url": f"ascii://{dev}", "watchdog_ms": 200, "timeout_ms": 50.0}))
    rt = Runtime(cfg)
    samples, _ = scenario_mru_samples(_scenario("lab-prototype"), 12.0)
    sched = encode_stream(samples, "tss1")
    stop = threading.Event()

    def feed():
        t0 = time.monotonic()
        for t, data in sched:
            if stop.is_set():
                return
            d = t0 + t - sched[0][0] - time.monotonic()
            if d > 0 and stop.wait(d):
                return
            try:
                os.write(master, data)
            except OSError:  # the pty closed: the test is over
                return

    th = threading.Thread(target=feed, daemon=True)
    th.start()
    out = {}
    rth = threading.Thread(target=lambda: out.update(rt.run(9.0)), daemon=True)
    rth.start()
    t0 = time.monotonic()
    while rt.sup.state.value != "COMPENSATING" and time.monotonic() - t0 < 8:
        time.sleep(0.02)
    assert rt.sup.state.value == "COMPENSATING"
    time.sleep(4.0)
    snap0 = board.snapshot()
    rt.command("STOP")
    time.sleep(0.5)
    snap1 = board.snapshot()
    rth.join(20)
    stop.set()
    th.join(5)  # the feeder has stopped writing before its pty closes
    board.stop()
    os.close(master)
    os.close(slave)
    rec = open_rec(cfg)
    c = codes(rec)
    assert "START" in c and "STOP" in c and out["latched"] == ["STOP"]
    L = rec.channels["legs"]
    lo, hi = rt.design.limits.leg_min_m, rt.design.limits.leg_max_m
    assert np.all((L["L1"] > lo) & (L["L1"] < hi))  # leg lengths (origin + stroke), not strokes
    moved = np.ptp(np.column_stack([L["L1"], L["L2"], L["L3"]]), axis=0)
    assert np.max(moved) > 2e-3  # the LA23s compensated a little (5 mm/s)
    assert np.max(np.abs(np.column_stack([L["v1"], L["v2"], L["v3"]]))) <= 5.2e-3
    m = rec.channels["mru"]
    assert np.all(m["status"] == 0) and m["t"].size > 300  # the serial MRU delivered, all valid
    assert np.all(snap0["enabled"])  # compensating: the board's axes enabled ...
    assert not np.any(snap1["enabled"]) and np.all(snap1["volts"] == 0)  # ... STOP: the board's own stop


def open_rec(cfg):
    from helideck.io.recorder import open_recording

    return open_recording(cfg.record.folder)
