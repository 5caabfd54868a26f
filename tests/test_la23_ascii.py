"""The LA23 ASCII serial protocol (helideck.io.la23_ascii): codec, checksum, fuzzing, the
microcontroller's logic on a deterministic clock, and the host against the simulated microcontroller
over a pseudo-terminal.

References: the XOR checksum recomputed here another way (functools.reduce) and by hand for single
letters; the DC-motor steady state K_e (V - K_e v)/R = F_c + W/eta + b v of the preset's parameters for
the open-loop speed; the preset's no-load speed and the Hall resolution (16 counts per 3 mm turn) for
the closed loop; the protocol's own timing for the watchdog.
"""

from __future__ import annotations

import functools
import operator
import os
import subprocess
import sys
import time
import tty
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from helideck.dynamics.actuators import load_actuator_preset
from helideck.dynamics.hbridge import HBridgeAxis, HBridgeSim
from helideck.errors import ParameterError
from helideck.io.la23_ascii import (
    FAULT_CODES, MV_MAX, NAK, STATUS, Ack, AsciiDriveBus, Command, La23Mcu, Nak, ProtocolError, SimLa23, checksum,
    encode_command, encode_reply, parse_command, parse_reply,
)

LA23 = load_actuator_preset("linak-la23")
RES_UM = 1e6 / (16 / 0.003)  # 187.5 um a Hall count (LA23 dual Hall, 3 mm spindle)
G = 9.80665
V_NL = LA23.no_load_speed_m_s


# ------------------------------------------------------------------------------- random lines
def _rand_command(rng) -> Command:
    op = "WEPUSRQ"[int(rng.integers(7))]
    if op == "W":
        return Command(op, (int(rng.integers(0, 65536)),))
    if op == "E":
        return Command(op, (int(rng.integers(0, 8)),))
    if op == "P":
        return Command(op, tuple(int(x) for x in rng.integers(-(2 ** 31), 2 ** 31, 3)))
    if op == "U":
        return Command(op, (int(rng.integers(1, 4)), int(rng.integers(-MV_MAX, MV_MAX + 1))))
    return Command(op, ())


def _rand_reply(rng):
    if rng.random() < 0.3:
        words = ["".join(chr(c) for c in rng.integers(0x21, 0x7F, int(rng.integers(1, 12))) if c != 0x2A) or "x"
                 for _ in range(int(rng.integers(1, 4)))]
        return Nak(int(rng.integers(1, 100)), " ".join(words))
    big = lambda: tuple(int(x) for x in rng.integers(-(2 ** 31), 2 ** 31, 3))  # noqa: E731
    return Ack(int(rng.integers(0, 0x10000)), big(), big(), tuple(int(x) for x in rng.integers(0, 256, 3)))


def _rand_line(rng) -> bytes:
    line = encode_command(_rand_command(rng)) if rng.random() < 0.5 else encode_reply(_rand_reply(rng))
    if rng.random() < 0.2:
        line = line[:-1] + b"\r\n"
    return line


def _parse_any(line):
    """Parse as both kinds; returns the number of successful parses, raises anything not ProtocolError."""
    n = 0
    for f in (parse_command, parse_reply):
        try:
            f(line)
            n += 1
        except ProtocolError:
            pass
    return n


# ------------------------------------------------------------------------------- codec
def test_checksum_by_hand_and_nmea_style():
    assert encode_command("Q") == b"Q*51\n"  # 'Q' = 0x51, a single byte is its own XOR
    assert encode_command("R") == b"R*52\n" and encode_command("S") == b"S*53\n"
    # "W 0": 0x57 ^ 0x20 ^ 0x30 = 0x47
    assert encode_command("W", 0) == b"W 0*47\n"
    assert parse_command(b"W 0*47\r\n") == Command("W", (0,))  # the CR before LF is ignored
    assert parse_command("W 0*47") == Command("W", (0,))  # str, and no terminator


def test_codec_round_trip_against_an_independent_checksum():
    rng = np.random.default_rng(1)
    for _ in range(3000):
        c = _rand_command(rng)
        line = encode_command(c)
        body, cs = line[:-4], line[-3:-1]
        assert line[-4:-3] == b"*" and line.endswith(b"\n")
        assert int(cs, 16) == functools.reduce(operator.xor, body, 0) and cs == cs.upper()
        assert parse_command(line) == c
        r = _rand_reply(rng)
        line = encode_reply(r)
        assert int(line[-3:-1], 16) == functools.reduce(operator.xor, line[:-4], 0)
        assert parse_reply(line) == r
    assert checksum("A 0 0 0 0 0 0 0 0 0 0") == functools.reduce(operator.xor, b"A 0 0 0 0 0 0 0 0 0 0", 0)


def _rejected(parse, line) -> bool:
    try:
        parse(line)
    except ProtocolError:
        return True
    return False


def test_every_single_bit_error_is_rejected():
    """1e4 random lines (commands and replies, LF or CR LF), each with one random bit flipped, and 300 of
    them with every bit of every byte flipped in turn (~1e5 damaged lines): every one raises
    ProtocolError (XOR catches any single-bit error in the body; a flip in '*', the hex digits or the
    terminator breaks the frame)."""
    rng = np.random.default_rng(2)
    n_flips = 0
    for k in range(10_000):
        line = _rand_line(rng)
        parse = parse_reply if line[:2] in (b"A ", b"N ") else parse_command
        parse(line)  # the intact line parses
        flips = [(i, b) for i in range(len(line)) for b in range(8)] if k < 300 else \
            [(int(rng.integers(len(line))), int(rng.integers(8)))]
        for i, bit in flips:
            bad = bytearray(line)
            bad[i] ^= 1 << bit
            assert _rejected(parse, bytes(bad)), (line, i, bit)
            n_flips += 1
    assert n_flips > 50_000


def test_fuzz_random_and_mutated_lines_raise_only_protocol_error():
    """1e5 lines: random bytes, random printable text, and valid lines mutated (byte replaced, inserted,
    deleted, field duplicated, truncated) with the checksum recomputed half the time, so the parser
    behind the checksum is exercised too. Nothing but ProtocolError comes out."""
    rng = np.random.default_rng(3)
    ok = rejected_after_checksum = 0
    for k in range(100_000):
        kind = k % 4
        if kind == 0:
            line = rng.bytes(int(rng.integers(0, 200)))
        elif kind == 1:
            body = bytes(rng.integers(0x20, 0x7F, int(rng.integers(0, 60))).astype(np.uint8))
            line = body + b"*%02X\n" % checksum(body) if rng.random() < 0.7 else body
        else:
            line = bytearray(_rand_line(rng))
            for _ in range(int(rng.integers(1, 4))):
                if not line:
                    break
                op = int(rng.integers(5))
                i = int(rng.integers(0, len(line)))
                if op == 0:
                    line[i] = int(rng.integers(0, 256))
                elif op == 1:
                    line.insert(i, int(rng.choice([0x20, 0x2D, 0x30, 0x39, 0x2A, 0x41, 0x0A, 0x0D, 0x00, 0xFF])))
                elif op == 2 and len(line) > 1:
                    del line[i]
                elif op == 3:
                    j = int(rng.integers(i, len(line) + 1))
                    line[i:i] = line[i:j]
                else:
                    del line[i:]
            line = bytes(line)
            if kind == 3:  # recompute the checksum of whatever precedes the last '*'
                body = line.split(b"\n")[0].rsplit(b"*", 1)[0]
                line = body + b"*%02X\n" % checksum(body)
        n = _parse_any(line)
        ok += n
        if n == 0 and kind == 3:
            try:
                parse_command(line)
            except ProtocolError as e:
                rejected_after_checksum += e.code != 1
    assert ok > 1000  # mutations that stay valid lines parse
    assert rejected_after_checksum > 10_000  # and the syntax/range checks, not only the checksum, reject
    for odd in (None, 3, 1.5, [b"Q*51"], "Q*51\u00e9", "\u00c9*C9", b"", b"\n", b"*00", "Q*51\n\n"):
        _parse_any(odd)


@settings(max_examples=2000, deadline=None)
@given(st.one_of(st.binary(max_size=160), st.text(max_size=80),
                 st.builds(lambda b: b + b"*%02X" % checksum(b), st.binary(max_size=80))))
def test_hypothesis_parsers_raise_only_protocol_error(line):
    _parse_any(line)


@settings(max_examples=500, deadline=None)
@given(st.sampled_from("WEPUSRQ"), st.lists(st.integers(-(2 ** 31), 2 ** 31 - 1), max_size=4))
def test_hypothesis_encode_validates_or_round_trips(op, args):
    try:
        line = encode_command(op, *args)
    except ProtocolError:
        return
    assert parse_command(line) == Command(op, tuple(args))


def test_refusal_codes_of_malformed_commands():
    def code(line):
        with pytest.raises(ProtocolError) as e:
            parse_command(line)
        return e.value.code

    frame = lambda b: b + b"*%02X\n" % checksum(b)  # noqa: E731
    assert code(b"Q*50\n") == 1 and code(b"Q\n") == 1 and code(b"Q*5\n") == 1 and code(b"Q*51 \n") == 1
    assert code(b"Q*5a\n") == 1  # lower-case hex is not the protocol's
    assert code(frame(b"X")) == 2 and code(frame(b"Q 1")) == 2 and code(frame(b"P 1 2")) == 2
    assert code(frame(b"W +5")) == 2 and code(frame(b"W 1_0")) == 2 and code(frame(b"W  5")) == 2
    assert code(frame(b"E 8")) == 4 and code(frame(b"U 4 0")) == 4 and code(frame(b"U 1 24001")) == 4
    assert code(frame(b"W 65536")) == 4 and code(frame(b"P 2147483648 0 0")) == 4
    assert code(frame(b"Q " + b"0" * 200)) == 8
    with pytest.raises(ProtocolError):
        encode_command("P", 1, 2)
    with pytest.raises(ProtocolError):
        encode_reply(Nak(1, "a*b"))
    with pytest.raises(ProtocolError):
        encode_reply(Ack(0x10000, (0, 0, 0), (0, 0, 0), (0, 0, 0)))
    assert isinstance(ProtocolError(2, "x"), ParameterError)


# ------------------------------------------------------------------------------- MCU logic (own clock)
def _mcu(load=5.0, **kw):
    ax = HBridgeAxis(LA23, load_mass_kg=load)
    plant = HBridgeSim([ax] * 3, x0=(LA23.length_min_m + 0.15, 0.0))
    return La23Mcu(plant, **kw)


def _send(mcu, now, op, *args):
    return parse_reply(mcu.handle(encode_command(op, *args), now))


def _run(mcu, t0, t1, dt=1e-3):
    t = t0
    while t < t1 - 1e-12:
        t += dt
        mcu.tick(t)
    return t


def test_mcu_watchdog_trips_at_its_time_and_the_bridges_turn_off():
    mcu = _mcu()
    assert _send(mcu, 0.0, "E", 7) == Nak(3, "watchdog not set")  # W 0: refused
    assert isinstance(_send(mcu, 0.0, "W", 50), Ack)
    a = _send(mcu, 0.0, "E", 7)
    assert a.status & STATUS["ENABLED"] and (a.status >> 8) & 7 == 7
    assert _send(mcu, 0.0, "W", 0) == Nak(3, "watchdog not set")  # cannot switch it off while enabled
    _send(mcu, 0.0, "P", 160000, 140000, 150000)
    t = _run(mcu, 0.0, 0.049)
    assert not mcu.watchdog_expired and np.abs(mcu.volts).max() > 0  # moving, inside the 50 ms
    t = _run(mcu, t, 0.052)
    assert mcu.watchdog_expired and np.all(mcu.volts == 0) and not mcu.enabled.any()
    a = mcu.status(t)
    assert a.status & STATUS["WATCHDOG"] and a.status & STATUS["FAULT"] and a.faults == (1, 1, 1)
    assert FAULT_CODES[1] == "WATCHDOG_EXPIRED"
    # latched: E refused until R; R leaves the axes disabled
    assert _send(mcu, t, "E", 7) == Nak(5, "fault latched")
    assert _send(mcu, t, "R").faults == (0, 0, 0) and not mcu.enabled.any()
    assert isinstance(_send(mcu, t, "E", 7), Ack)


def test_mcu_stall_fault_when_driven_without_hall_edges():
    # a 300 kg weight (2940 N > the rated load) on axis 1 at 6 V: the motor cannot lift it -> no edges
    ax_heavy = HBridgeAxis(LA23, load_mass_kg=300.0)
    ax = HBridgeAxis(LA23)
    plant = HBridgeSim([ax_heavy, ax], x0=(LA23.length_min_m + 0.15, 0.0))
    mcu = La23Mcu(plant, stall_V=6.0, stall_s=1.0)
    _send(mcu, 0.0, "W", 5000)
    _send(mcu, 0.0, "E", 3)
    _send(mcu, 0.0, "U", 1, 10000)
    _send(mcu, 0.0, "U", 2, 10000)
    t = _run(mcu, 0.0, 0.99)
    assert mcu.fault[0] == 0
    _run(mcu, t, 1.1)
    assert mcu.fault[0] == 2 and mcu.fault[1] == 0 and mcu.enabled[1] and not mcu.enabled[0]
    assert mcu.volts[0] == 0 and mcu.volts[1] == 10.0


# ------------------------------------------------------------------------------- over a pty
@pytest.fixture
def sim_bus():
    sim = SimLa23(3)
    path = sim.start()
    bus = AsciiDriveBus(path, timeout_s=0.1, origin_m=LA23.length_min_m)
    assert bus.connect()
    yield sim, bus
    bus.close()
    sim.stop()
    assert sim.error is None


def _until(pred, timeout_s, every=None, period_s=0.01):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout_s:
        if every is not None:
            every()
        if pred():
            return time.monotonic() - t0
        time.sleep(period_s)
    return None


def test_enable_with_watchdog_off_is_refused(sim_bus):
    sim, bus = sim_bus
    assert bus.control(enable=True) == [False] * 3
    assert bus.last_reply == Nak(3, NAK[3])
    with pytest.raises(ParameterError, match="watchdog_ms"):
        bus.configure(0)
    assert all(ok and not s.enabled for ok, s in bus.read())
    assert bus.configure(200) == [True] * 3 and bus.control(enable=True) == [True] * 3
    assert all(ok and s.enabled for ok, s in bus.read())


def test_closed_loop_set_points_reached_within_the_hall_resolution_and_the_la23_speed(sim_bus):
    sim, bus = sim_bus
    o = LA23.length_min_m
    start = sim.snapshot()["stroke_m"]
    target = np.array([0.160, 0.1415, 0.1531])  # +10, -8.5, +3.1 mm from mid-stroke
    assert bus.configure(200) == [True] * 3 and bus.control(enable=True) == [True] * 3
    vmax = [0.0]

    def tick():
        assert bus.command(o + target) == [True] * 3
        vmax[0] = max(vmax[0], float(np.abs(sim.snapshot()["speed_m_s"]).max()))

    took = _until(lambda: all(ok and s.target_reached for ok, s in bus.read()), 6.0, every=tick, period_s=0.02)
    assert took is not None
    states = [s for _, s in bus.read()]
    pos = np.array([s.position_m for s in states]) - o
    # reported (Hall) position: the target count, within half a count of the set-point
    assert np.all(np.abs(pos - target) * 1e6 <= 0.5 * RES_UM + 1e-6)
    true = sim.snapshot()["stroke_m"]
    assert np.all(np.abs(true - target) * 1e6 <= 1.5 * RES_UM)  # the nut inside the target count
    # never faster than the LA23's no-load speed; the longest move took at least distance / v_nl
    dist = np.abs(target - start).max()
    assert vmax[0] <= V_NL * 1.001
    assert dist / V_NL - 0.05 <= took <= dist / V_NL + 0.6


def test_open_loop_voltage_gives_the_model_speed(sim_bus):
    sim, bus = sim_bus
    assert bus.configure(300) == [True] * 3 and bus.control(enable=True) == [True] * 3
    ke, r = LA23.back_emf_constant_V_s_m, LA23.winding_resistance_ohm
    w, eta, eb = 5.0 * G, LA23.screw_efficiency, LA23.backdrive_efficiency
    damp = ke ** 2 / r + LA23.viscous_friction_N_s_m
    u1, u2 = 12.0, -18.0
    v1 = (ke * u1 / r - LA23.coulomb_friction_N - w / eta) / damp  # extending, lifting the 5 kg
    v2 = (ke * u2 / r + LA23.coulomb_friction_N - eb * w) / damp  # retracting through the self-locking screw
    assert bus.voltage(0, u1) and bus.voltage(1, u2)
    _until(lambda: False, 0.4, every=bus.read, period_s=0.02)  # past the start (~30 ms) and the speed window
    s0, t0 = bus.read(), time.monotonic()
    vel = []
    _until(lambda: False, 1.5, every=lambda: vel.append([s.velocity_m_s for _, s in bus.read()]), period_s=0.02)
    s1, t1 = bus.read(), time.monotonic()
    vel = np.array(vel)
    # reported speed (Hall edge timing) and travel over 1.5 s (Hall counts) against the motor model
    assert np.median(vel[:, 0]) == pytest.approx(v1, rel=0.03)
    assert np.median(vel[:, 1]) == pytest.approx(v2, rel=0.03)
    travel = np.array([s1[i][1].position_m - s0[i][1].position_m for i in range(3)])
    tol = 2 * RES_UM * 1e-6 / (t1 - t0)
    assert travel[0] / (t1 - t0) == pytest.approx(v1, abs=tol + 0.02 * abs(v1))
    assert travel[1] / (t1 - t0) == pytest.approx(v2, abs=tol + 0.02 * abs(v2))
    assert abs(travel[2]) < 1e-9  # axis 3 holds its position in closed loop
    assert s1[0][1].target_reached is False and s1[2][1].target_reached
    # P returns the axes to closed loop: they stop (hold the new set-point)
    here = [s.position_m for _, s in s1]
    assert bus.command(here) == [True] * 3
    time.sleep(0.2)
    a = bus.read()
    time.sleep(0.3)
    b = bus.read()
    assert all(abs(a[i][1].position_m - b[i][1].position_m) < 1e-9 for i in range(3))


def test_watchdog_trips_when_the_host_goes_silent(sim_bus):
    sim, bus = sim_bus
    o = LA23.length_min_m
    assert bus.configure(100) == [True] * 3 and bus.control(enable=True) == [True] * 3
    _until(lambda: False, 0.3, every=lambda: bus.command([o + 0.2, o + 0.1, o + 0.2]), period_s=0.02)
    assert np.abs(sim.snapshot()["speed_m_s"]).max() > 0.9 * V_NL  # moving at full speed
    x_last = sim.snapshot()["stroke_m"]
    time.sleep(0.35)  # silence: > 100 ms
    snap = sim.snapshot()
    assert np.all(snap["volts"] == 0) and np.all(np.abs(snap["speed_m_s"]) < 1e-9)
    # stopped within the watchdog time plus a tick and the ~20 ms electrical/mechanical stop, at 5 mm/s
    assert np.abs(snap["stroke_m"] - x_last).max() < V_NL * (0.100 + 0.04)
    states = bus.read()
    assert all(ok and s.watchdog_expired and s.fault and not s.enabled and s.fault_code == "WATCHDOG_EXPIRED"
               for ok, s in states)
    # latched: commands do not move it, E is refused, R clears it
    bus.command([o + 0.2] * 3)
    assert bus.control(enable=True) == [False] * 3 and bus.last_reply.code == 5
    assert bus.control(enable=True, fault_reset=True) == [True] * 3
    assert all(ok and s.enabled and not s.fault for ok, s in bus.read())


def test_quick_stop_latches_until_reset(sim_bus):
    sim, bus = sim_bus
    o = LA23.length_min_m
    assert bus.configure(300) == [True] * 3 and bus.control(enable=True) == [True] * 3
    _until(lambda: False, 0.2, every=lambda: bus.command([o + 0.2] * 3), period_s=0.02)
    assert bus.control(enable=True, quick_stop=True) == [True] * 3
    time.sleep(0.05)
    a = sim.snapshot()
    _until(lambda: False, 0.3, every=lambda: bus.command([o + 0.2] * 3), period_s=0.02)  # P accepted, no motion
    b = sim.snapshot()
    assert np.all(b["volts"] == 0) and np.abs(b["stroke_m"] - a["stroke_m"]).max() < 1e-9
    assert all(ok and s.quick_stop and not s.enabled for ok, s in bus.read())
    assert bus.control(enable=True) == [False] * 3 and bus.last_reply == Nak(6, NAK[6])
    assert bus.voltage(0, 5.0) is False and bus.last_reply.code == 6
    assert bus.control(enable=True, fault_reset=True) == [True] * 3
    assert all(ok and not s.quick_stop and s.enabled for ok, s in bus.read())
    _until(lambda: False, 0.2, every=lambda: bus.command([o + 0.2] * 3), period_s=0.02)
    assert np.abs(sim.snapshot()["stroke_m"] - b["stroke_m"]).min() > 0.5e-3  # moving again


def test_bad_lines_on_the_wire_get_a_refusal(sim_bus):
    sim, bus = sim_bus
    ser = bus._ser
    for raw, code in ((b"Q*00\n", 1), (b"Q\n", 1), (b"Z*5A\n", 2), (b"E 9*" + b"%02X" % checksum(b"E 9") + b"\n", 4),
                      (b"Q " + b"1" * 300 + b"\n", 8)):
        ser.reset_input_buffer()
        ser.write(raw)
        assert parse_reply(ser.read_until(b"\n")) == Nak(code, NAK[code])
    assert all(ok for ok, _ in bus.read())  # the link is fine after them


def test_dead_link_reads_not_ok_per_axis(sim_bus):
    sim, bus = sim_bus
    assert all(ok for ok, _ in bus.read())
    sim.stop()
    t = time.monotonic()
    assert bus.read() == [(False, None)] * 3
    assert bus.command([0.6] * 3) == [False] * 3
    assert bus.control(enable=False) == [False] * 3 and bus.voltage(0, 1.0) is False
    assert time.monotonic() - t < 2.0
    # a device that never answers: not ok after the timeout
    master, slave = os.openpty()
    tty.setraw(slave)
    mute = AsciiDriveBus(os.ttyname(slave), timeout_s=0.05)
    t = time.monotonic()
    assert mute.connect() is False and mute.read() == [(False, None)] * 3
    assert 0.09 < time.monotonic() - t < 1.0
    mute.close()
    os.close(master)
    os.close(slave)
    assert AsciiDriveBus("/dev/does-not-exist-la23").connect() is False


def test_host_rejects_bad_arguments():
    bus = AsciiDriveBus("/dev/null")
    with pytest.raises(ParameterError, match="axis"):
        bus.voltage(3, 1.0)
    with pytest.raises(ParameterError, match="volts"):
        bus.voltage(0, 25.0)
    with pytest.raises(ParameterError, match="positions_m"):
        bus.command([0.1, 0.2])
    with pytest.raises(ParameterError, match="axes"):
        SimLa23(4)


def test_cli_sim_la23_serves_a_pty_for_its_duration():
    exe = str(Path(sys.executable).with_name("helideck"))
    proc = subprocess.Popen([exe, "sim-la23", "--duration", "3", "--json"], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    try:
        first = proc.stderr.readline()
        assert first.startswith("sim-la23 on /dev/")
        path = first.split(" on ", 1)[1].strip()
        bus = AsciiDriveBus(path, timeout_s=0.5)
        assert bus.connect()
        st_ = bus.read()
        assert all(ok for ok, _ in st_) and st_[0][1].position_m == pytest.approx(0.15, abs=RES_UM * 1e-6)
        bus.close()
        out, err = proc.communicate(timeout=20)
    finally:
        proc.kill()
    assert proc.returncode == 0, err
    assert '"lines"' in out
    rc = subprocess.run([exe, "sim-la23", "--axes", "5"], capture_output=True, text=True)
    assert rc.returncode != 0 and rc.stderr.startswith("error: --axes") and len(rc.stderr.strip().splitlines()) == 1


def test_mcu_stall_at_an_end_stop_but_not_under_an_alternating_signal():
    ax = HBridgeAxis(LA23)
    plant = HBridgeSim([ax, ax], x0=(LA23.length_min_m, 0.0))  # both fully retracted
    mcu = La23Mcu(plant, stall_V=6.0, stall_s=1.0)
    _send(mcu, 0.0, "W", 5000)
    _send(mcu, 0.0, "E", 3)
    t = 0.0
    for k in range(400):  # 2 s: axis 1 pushed into its end stop; axis 2 at +-10 V, sign every 5 ms
        _send(mcu, t, "U", 1, -10000)
        _send(mcu, t, "U", 2, 10000 if k % 2 else -10000)
        t = _run(mcu, t, t + 0.005)
    assert mcu.fault[0] == 2  # the limit switch cut the motor: no Hall edge while driven
    assert mcu.fault[1] == 0 and mcu.enabled[1] and mcu.counts[1] == 0  # dithering inside one count
