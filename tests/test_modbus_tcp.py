"""The runtime's Modbus TCP master (helideck.io.modbus_tcp), issue 15 finding 1: an answer that comes
after its request timed out must not be taken for the next request's (pymodbus 3.8's sync client did,
and one late answer became a run of NO_ANSWER and a COMM_LOST stop). Tested against a scripted server
that answers late on purpose, the pymodbus server of the simulated drives (a second implementation of
the protocol), and an independent frame reference on random streams."""

from __future__ import annotations

import socket
import struct
import threading
import time

import numpy as np
import pytest

import fuzz_targets as ft
from helideck.errors import ParameterError
from helideck.io.drives import HR, MIRROR, DriveBus, SimDrives
from helideck.io.modbus_tcp import ModbusTcpMaster, split_frames


class ScriptedServer:
    """A Modbus TCP server on loopback that answers each function-code-4/23 request with registers
    ``[transaction id, unit, request number, 0...]`` after ``delays[k]`` seconds (k: the request's number),
    or sends ``raw[k]`` bytes instead; requests are served in order, one connection at a time."""

    def __init__(self, delays=None, raw=None) -> None:
        self.delays, self.raw = dict(delays or {}), dict(raw or {})
        self.sk = socket.create_server(("127.0.0.1", 0))
        self.port = self.sk.getsockname()[1]
        self.n = 0
        self.connections = 0
        self._stop = False
        self.t = threading.Thread(target=self._serve, daemon=True)
        self.t.start()

    def _serve(self) -> None:
        self.sk.settimeout(0.2)
        while not self._stop:
            try:
                c, _ = self.sk.accept()
            except OSError:
                continue
            self.connections += 1
            c.settimeout(0.2)
            buf = b""
            with c:
                while not self._stop:
                    try:
                        d = c.recv(4096)
                    except socket.timeout:
                        continue
                    except OSError:
                        break
                    if not d:
                        break
                    buf += d
                    while len(buf) >= 7:
                        tid, _, ln, unit = struct.unpack(">HHHB", buf[:7])
                        if len(buf) < 6 + ln:
                            break
                        pdu, buf = buf[7:6 + ln], buf[6 + ln:]
                        k = self.n
                        self.n += 1
                        time.sleep(self.delays.get(k, 0.0))
                        if k in self.raw:
                            c.sendall(self.raw[k])
                            continue
                        fc = pdu[0]
                        count = struct.unpack(">H", pdu[3:5])[0]
                        regs = [tid, unit, k] + [0] * (count - 3)
                        body = bytes([fc, 2 * count]) + struct.pack(f">{count}H", *regs)
                        c.sendall(struct.pack(">HHHB", tid, 0, len(body) + 1, unit) + body)

    def close(self) -> None:
        self._stop = True
        self.t.join(2)
        self.sk.close()


@pytest.fixture
def server():
    made = []

    def make(**kw):
        s = ScriptedServer(**kw)
        made.append(s)
        return s

    yield make
    for s in made:
        s.close()


def test_a_late_answer_is_dropped_and_the_next_request_gets_its_own(server):
    """Finding 1's cause: request 0 answered 0.3 s late (after its 0.05 s timeout); request 1 must get
    request 1's answer (its own transaction id), not request 0's. The pymodbus 3.8 client returned
    request 0's registers here (or an error for a unit mismatch), and stayed one answer behind."""
    srv = server(delays={0: 0.3})
    m = ModbusTcpMaster("127.0.0.1", srv.port, timeout_s=0.05)
    assert m.read_input_registers(0, 8, 1) is None
    assert m.stats["timeouts"] == 1
    m.timeout_s = 5.0  # the second request waits long enough for both answers, whatever the load
    got = m.read_input_registers(0, 8, 2)
    assert got is not None and got[1:3] == [2, 1], got  # unit 2, request number 1
    assert got[0] == 2  # transaction id 2: the first was 1
    assert m.stats["stale"] == 1 and m.stats["answered"] == 1
    # and in step from now on
    for k in range(2, 6):
        assert m.read_input_registers(0, 8, 3)[1:3] == [3, k]
    assert m.stats["reconnects"] == 0


def test_drivebus_cycle_after_a_late_answer_reports_only_that_axis_missed(server):
    """The same at the DriveBus level: one late answer is one missed exchange of one axis, and the next
    cycle is complete (the runtime counts consecutive misses against drives.max_missed)."""
    srv = server(delays={1: 0.3})  # the second axis of the first cycle
    bus = DriveBus("127.0.0.1", srv.port, timeout_s=0.05)
    assert bus.connect()
    first = [ok for ok, _ in bus.cycle([0.6, 0.6, 0.6])]
    assert first == [True, False, False] or first == [True, False, True], first
    bus._c.timeout_s = 5.0
    assert [ok for ok, _ in bus.cycle([0.6, 0.6, 0.6])] == [True, True, True]
    assert bus.stats["stale"] >= 1


def test_exception_answer_wrong_function_and_wrong_count_are_no_answer(server):
    hdr = lambda tid, body: struct.pack(">HHHB", tid, 0, len(body) + 1, 1) + body  # noqa: E731
    srv = server(raw={0: hdr(1, bytes([0x84, 4])), 1: hdr(2, bytes([3, 16]) + bytes(16)),
                      2: hdr(3, bytes([4, 14]) + bytes(14))})
    m = ModbusTcpMaster("127.0.0.1", srv.port, timeout_s=2.0)
    assert m.read_input_registers(0, 8, 1) is None and m.stats["exceptions"] == 1
    assert m.read_input_registers(0, 8, 1) is None and m.stats["malformed"] == 1
    assert m.read_input_registers(0, 8, 1) is None and m.stats["malformed"] == 2
    assert m.read_input_registers(0, 8, 1)[2] == 3  # the fourth is a good answer
    assert m.stats["timeouts"] == 0


def test_a_header_that_is_not_modbus_drops_the_connection_and_the_next_request_reconnects(server):
    srv = server(raw={0: struct.pack(">HHHB", 1, 9, 19, 1) + bytes(18)})  # protocol id 9
    m = ModbusTcpMaster("127.0.0.1", srv.port, timeout_s=2.0)
    assert m.read_input_registers(0, 8, 1) is None
    assert m.stats["desync"] == 1 and not m.connected
    assert m.read_input_registers(0, 8, 1)[2] == 1
    assert m.stats["reconnects"] == 1 and srv.connections == 2


def test_no_server_and_a_silent_server_cost_at_most_the_timeout():
    with socket.create_server(("127.0.0.1", 0)) as silent:  # accepts (backlog), never answers
        m = ModbusTcpMaster("127.0.0.1", silent.getsockname()[1], timeout_s=0.05)
        t0 = time.monotonic()
        assert m.read_input_registers(0, 8, 1) is None
        assert time.monotonic() - t0 < 0.05 + 0.5  # the select() deadline, with room for a loaded machine
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]  # bound, not listening: refused
    assert ModbusTcpMaster("127.0.0.1", port, timeout_s=0.05).read_input_registers(0, 8, 1) is None


def test_against_the_pymodbus_server_of_the_simulated_drives():
    """A second implementation of the protocol: writes (FC 16), read/write (FC 23) and reads (FC 4)
    through the pymodbus server land in its data store and come back."""
    with SimDrives(initial_m=(0.5, 0.6, 0.7)) as sd:
        m = ModbusTcpMaster("127.0.0.1", sd.port, timeout_s=1.0)
        assert m.write_registers(HR["WATCHDOG_MS"], [150], 2)
        assert sd._get_hr(1, HR["WATCHDOG_MS"]) == [150]
        regs = m.readwrite_registers(MIRROR, 8, HR["SETPOINT_UM"], [0, 600000 & 0xFFFF, 150, 7], 2)
        assert regs is not None and len(regs) == 8
        assert sd._get_hr(1, HR["HEARTBEAT"]) == [7]
        ir = m.read_input_registers(0, 8, 3)
        assert (ir[1] << 16 | ir[2]) == 700000
        bus = DriveBus("127.0.0.1", sd.port, timeout_s=1.0)
        st = bus.read()
        assert [round(s.position_m, 6) for _, s in st] == [0.5, 0.6, 0.7]
        assert all(ok for ok, _ in bus.cycle([0.5, 0.6, 0.7]))


def test_request_arguments_are_checked():
    m = ModbusTcpMaster("127.0.0.1", 502)
    with pytest.raises(ParameterError, match="register block"):
        m.read_input_registers(0, 126, 1)
    with pytest.raises(ParameterError, match="register value"):
        m.write_registers(0, [70000], 1)
    with pytest.raises(ParameterError, match="port"):
        ModbusTcpMaster("127.0.0.1", 0)


def test_split_frames_and_the_master_on_1e4_random_streams():
    """1e4 server streams (stale well-formed frames, the right answer, wrong units, torn frames, broken
    headers, random bytes) through split_frames and through a master on a socket pair: the frames are
    the reference's and the master's answer is ft.ref_master_answer's, never an exception."""
    rng = np.random.default_rng(15)
    n_answered = n_desync = 0

    def frame(tid, unit, body):
        return struct.pack(">HHHB", tid, 0, len(body) + 1, unit) + body

    for _ in range(10_000):
        parts = []
        for _k in range(int(rng.integers(0, 5))):
            kind = int(rng.integers(0, 7))
            if kind == 0:
                parts.append(frame(1, 1, bytes([4, 16]) + rng.bytes(16)))  # the answer
            elif kind == 1:
                parts.append(frame(int(rng.integers(2, 9)), 1, bytes([4, 16]) + rng.bytes(16)))  # stale
            elif kind == 2:
                parts.append(frame(1, int(rng.integers(2, 4)), bytes([4, 16]) + rng.bytes(16)))  # other unit
            elif kind == 3:
                parts.append(frame(1, 1, rng.bytes(int(rng.integers(1, 30)))))  # malformed PDU
            elif kind == 4:
                parts.append(struct.pack(">HHHB", 1, int(rng.integers(0, 3)), int(rng.integers(0, 400)), 1))
            else:
                parts.append(rng.bytes(int(rng.integers(0, 12))))
        stream = b"".join(parts)
        frames, used, desync = split_frames(stream)
        # the reference: walk the headers one by one
        i, ref = 0, []
        while len(stream) - i >= 7:
            t, p, ln, u = struct.unpack(">HHHB", stream[i:i + 7])
            if p != 0 or not 2 <= ln <= 254:
                break
            if i + 6 + ln > len(stream):
                break
            ref.append((t, u, stream[i + 7:i + 6 + ln]))
            i += 6 + ln
        assert frames == ref and used == i, stream
        n_desync += desync
        n_answered += ft.check_master_stream(stream)
    print(f"answered {n_answered}, desync {n_desync} of 10000")
    assert n_answered > 1000 and n_desync > 500, (n_answered, n_desync)
