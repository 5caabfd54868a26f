"""A Modbus TCP master for the runtime's cyclic exchange with its drives: one outstanding transaction
at a time, every answer matched to its request by **transaction id and unit id**, answers that arrive
after their request timed out discarded, the stream resynchronised by reconnecting when a frame
header is not Modbus.

Why not pymodbus's client (pymodbus stays the simulated drives' server): the pinned pymodbus 3.8 sync
client takes the first frame it reads as the answer, without looking at the transaction id. One answer
that arrives a few ms after its 20 ms timeout is then read as the answer to the *next* request: that
request is reported unanswered (or, when the units line up, answered with the previous cycle's data),
and every exchange after it stays one answer behind until two answers happen to arrive in one read.
On the 2-core CI machine one late answer so became a run of ``NO_ANSWER`` on all three axes and a
``COMM_LOST`` stop (the end-to-end loopback test, issue 15). pymodbus 3.12's sync framer skips frames
of another transaction id but decodes the buffer from its start again after a skip, so the right
answer behind a stale one is dropped. The framing is small and fixed (MBAP header, function codes 4,
16 and 23: the Modbus Application Protocol Specification V1.1b3 and the Modbus Messaging on TCP/IP
Implementation Guide V1.0b, sections 3.1.3 and 4.4.1), so it is written here, with
:func:`split_frames` fuzzed (``tests/fuzz_targets.py``) and the client tested against the pymodbus
server.
"""

from __future__ import annotations

import select
import socket
import struct
import time

from helideck.errors import ParameterError, check_positive

__all__ = ["ModbusTcpMaster", "split_frames", "MBAP_LEN", "MAX_PDU"]

MBAP_LEN = 7  #: transaction id, protocol id, length, unit id
MAX_PDU = 253  #: the largest Modbus PDU (MODBUS Application Protocol V1.1b3, section 4.1)
_MBAP = struct.Struct(">HHHB")


def split_frames(buf: bytes) -> tuple[list[tuple[int, int, bytes]], int, bool]:
    """The complete Modbus TCP frames at the start of ``buf``.

    Returns ``(frames, used, desync)``: each frame as ``(transaction id, unit id, pdu)``, the bytes they
    took, and whether a header that is not Modbus TCP was met (protocol id not 0, or a length field
    outside 2..254, MAX_PDU + 1): the stream cannot be resynchronised from inside, the caller drops the
    connection. A frame not yet complete is left unused.
    """
    frames: list[tuple[int, int, bytes]] = []
    used = 0
    n = len(buf)
    while n - used >= MBAP_LEN:
        tid, pid, length, unit = _MBAP.unpack_from(buf, used)
        if pid != 0 or not 2 <= length <= MAX_PDU + 1:
            return frames, used, True
        end = used + 6 + length
        if end > n:
            break
        frames.append((tid, unit, bytes(buf[used + MBAP_LEN:end])))
        used = end
    return frames, used, False


class ModbusTcpMaster:
    """The client side of Modbus TCP for a control loop: bounded in time, never guessing.

    Each request waits at most ``timeout_s`` for the answer with its transaction id; a late answer to an
    earlier request is counted (``stats["stale"]``) and dropped. An exception answer, a malformed one or
    no answer in time is ``None``/``False`` to the caller: the supervisor counts missed exchanges. A
    broken connection (reset, EOF, a header that is not Modbus) is closed and reopened on the next
    request (``stats["reconnects"]``). Not thread-safe: the control loop owns it.
    """

    def __init__(self, host: str, port: int, *, timeout_s: float = 0.05) -> None:
        check_positive("timeout_s", timeout_s)
        if not 0 < int(port) <= 0xFFFF:
            raise ParameterError("port", port, "an integer in 1..65535")
        self.host, self.port, self.timeout_s = str(host), int(port), float(timeout_s)
        self._sock: socket.socket | None = None
        self._buf = bytearray()
        self._tid = 0
        self._ever = False
        self.stats = {"transactions": 0, "answered": 0, "timeouts": 0, "stale": 0, "exceptions": 0, "malformed": 0,
                      "reconnects": 0, "desync": 0}

    # ---------------------------------------------------------------------------------- connection
    @classmethod
    def over(cls, sock: socket.socket, *, timeout_s: float = 0.05) -> "ModbusTcpMaster":
        """A master on a connected stream socket (a serial-to-TCP gateway's, a test's socket pair): it
        is not reopened once closed."""
        m = cls("0.0.0.0", 502, timeout_s=timeout_s)
        sock.setblocking(False)
        m._sock, m._ever, m.host = sock, True, ""
        return m

    def connect(self) -> bool:
        if self._sock is not None:
            return True
        if not self.host:
            return False
            return True
        try:
            s = socket.create_connection((self.host, self.port), timeout=self.timeout_s)
        except OSError:
            return False
        s.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        s.setblocking(False)
        self._sock, self._buf = s, bytearray()
        if self._ever:
            self.stats["reconnects"] += 1
        self._ever = True
        return True

    def close(self) -> None:
        if self._sock is not None:
            try:
                self._sock.close()
            finally:
                self._sock = None
                self._buf = bytearray()

    @property
    def connected(self) -> bool:
        return self._sock is not None

    # ---------------------------------------------------------------------------------- transactions
    def _next_tid(self) -> int:
        self._tid = self._tid % 0xFFFF + 1  # 1..65535: 0 is left out so that a zeroed header never matches
        return self._tid

    def transact(self, unit: int, pdu: bytes) -> bytes | None:
        """Send one request PDU to ``unit``; the answer's PDU, or None when none came in time."""
        if not 0 <= int(unit) <= 255 or not 1 <= len(pdu) <= MAX_PDU:
            raise ParameterError("request", (unit, len(pdu)), f"a unit id in 0..255 and a PDU of 1..{MAX_PDU} bytes")
        self.stats["transactions"] += 1
        if not self.connect():
            self.stats["timeouts"] += 1
            return None
        deadline = time.monotonic() + self.timeout_s
        tid = self._next_tid()
        sock = self._sock
        try:
            sock.sendall(_MBAP.pack(tid, 0, len(pdu) + 1, int(unit)) + pdu)
            while True:
                frames, used, desync = split_frames(self._buf)
                del self._buf[:used]
                for f_tid, f_unit, f_pdu in frames:  # before ours: answers that came after their request
                    if f_tid == tid and f_unit == int(unit):  # timed out, read now and dropped
                        self._buf.clear()  # one transaction in flight: nothing after our answer is ours
                        self.stats["answered"] += 1
                        return f_pdu
                    self.stats["stale"] += 1
                if desync:
                    self.stats["desync"] += 1
                    self.close()
                    return None
                left = deadline - time.monotonic()
                if left <= 0 or not select.select([sock], [], [], left)[0]:
                    self.stats["timeouts"] += 1
                    return None
                chunk = sock.recv(4096)
                if not chunk:  # the peer closed
                    self.close()
                    return None
                self._buf += chunk  # what is left unparsed is one incomplete frame (< 261 bytes) at most
        except (OSError, ValueError):
            self.close()
            return None

    def _answer(self, unit: int, pdu: bytes, fc: int) -> bytes | None:
        r = self.transact(unit, pdu)
        if r is None:
            return None
        if not r:  # not from a frame (its length field >= 2 leaves a PDU of >= 1 byte): from a stand-in transport
            self.stats["malformed"] += 1
            return None
        if r[0] == (fc | 0x80):
            self.stats["exceptions"] += 1
            return None
        if r[0] != fc:
            self.stats["malformed"] += 1
            return None
        return r[1:]

    def _registers(self, data: bytes | None, count: int) -> list[int] | None:
        if data is None:
            return None
        if len(data) != 1 + 2 * count or data[0] != 2 * count:
            self.stats["malformed"] += 1
            return None
        return list(struct.unpack(f">{count}H", data[1:]))

    def read_input_registers(self, address: int, count: int, unit: int) -> list[int] | None:
        """Function code 4."""
        _check_block(address, count, 125)
        return self._registers(self._answer(unit, struct.pack(">BHH", 4, address, count), 4), count)

    def write_registers(self, address: int, values, unit: int) -> bool:
        """Function code 16; True when the drive confirmed the address and count written."""
        values = [int(v) for v in values]
        _check_block(address, len(values), 123, values)
        pdu = struct.pack(f">BHHB{len(values)}H", 16, address, len(values), 2 * len(values), *values)
        data = self._answer(unit, pdu, 16)
        if data is None:
            return False
        if data != struct.pack(">HH", address, len(values)):
            self.stats["malformed"] += 1
            return False
        return True

    def readwrite_registers(self, read_address: int, read_count: int, write_address: int, values,
                            unit: int) -> list[int] | None:
        """Function code 23: the write is done before the read (Modbus Application Protocol 6.17)."""
        values = [int(v) for v in values]
        _check_block(read_address, read_count, 125)
        _check_block(write_address, len(values), 121, values)
        pdu = struct.pack(f">BHHHHB{len(values)}H", 23, read_address, read_count, write_address, len(values),
                          2 * len(values), *values)
        return self._registers(self._answer(unit, pdu, 23), read_count)


def _check_block(address: int, count: int, most: int, values=()) -> None:
    if not 0 <= int(address) <= 0xFFFF or not 1 <= int(count) <= most or int(address) + int(count) > 0x10000:
        raise ParameterError("register block", (address, count), f"an address in 0..65535 and 1..{most} registers")
    for v in values:
        if not 0 <= v <= 0xFFFF:
            raise ParameterError("register value", v, "an integer in [0, 65535]")
