"""Fuzz targets for the MRU wire parsers (TSS1, EM3000), the Modbus input-register decoding (issue 9), the
runtime's control port, the console's websocket/REST parser and the recorder's MCAP reader (issue 15), with
independent reference oracles and the invariant checks shared with ``tests/test_fuzz_parsers.py``.

Run one atheris (libFuzzer) campaign, one target per parser::

    python tests/fuzz_targets.py tss1       -runs=100000 -seed=1
    python tests/fuzz_targets.py em3000     -runs=100000 -seed=1
    python tests/fuzz_targets.py modbus     -runs=100000 -seed=1
    python tests/fuzz_targets.py modbus_tcp tests/fuzz_corpus/modbus_tcp -runs=1000000
    python tests/fuzz_targets.py control    tests/fuzz_corpus/control -runs=1000000
    python tests/fuzz_targets.py console_ws tests/fuzz_corpus/console_ws -max_total_time=600
    python tests/fuzz_targets.py mcap       tests/fuzz_corpus/mcap -max_total_time=600

(``make fuzz`` runs all seven on their corpora: tools/fuzz_all.py.) Any libFuzzer flag may follow the target
(``-max_total_time=3600``, corpus folders, ``-jobs=4``, ``-merge=1``...). An invariant violated, or an
exception other than the parser's own (``FrameError`` for the MRU codecs, ``ParameterError`` for the
register decoder, ``AuthError``/``ParameterError`` for the control layer, ``ParameterError`` for the console
parser, ``LogCorruptError`` for the MCAP reader), escapes the target and libFuzzer reports a crash with the
input that caused it. See ``docs/fuzzing.md``.

The references are written from the format descriptions (REFERENCES.md section 3: NovAtel OEM7 TSS1,
Kongsberg EM3000 interface help; the register map in ``helideck.io.drives``'s docstring), not from the
codecs: a regular expression for TSS1, ``struct`` plus range checks for EM3000, a leftmost scan of the
header positions for an EM3000 stream, ``struct`` ``>i`` for the int32 register pairs. The issue-15
references follow the documented contracts: the wire format and command schema of ``control_msg``'s
docstring (HMAC recomputed with ``hmac``, the schema's rules as plain Python), ``parse_client_message``'s
docstring (sizes, UTF-8, constants, a bracket scan for the depth), and the recorder's reading promises (a
segment written as the Recorder writes one reads back whole; cut anywhere, never an error).
"""

from __future__ import annotations

import math
import re
import struct
import sys

#: The modules each atheris target instruments (only the code under test: everything else runs at full
#: speed). The MCAP reader is the recorder's ``_read_segment`` on top of the ``mcap`` package's record
#: parser, so both are instrumented for that target.
UNDER_TEST = {"tss1": ("helideck.io.mru_codecs",), "em3000": ("helideck.io.mru_codecs",),
              "modbus": ("helideck.io.drives", "helideck.io.modbus_tcp"),
              "modbus_tcp": ("helideck.io.modbus_tcp",), "control": ("helideck.io.control_msg",),
              "console_ws": ("helideck.io.console",),
              "mcap": ("helideck.io.recorder", "mcap.data_stream", "mcap.records", "mcap.stream_reader",
                       "mcap.exceptions")}

if __name__ == "__main__":  # instrument the module under test before anything imports it
    import importlib

    import atheris

    _UNDER_TEST = UNDER_TEST.get(sys.argv[1] if len(sys.argv) > 1 else "", ())
    # atheris instruments whole top-level packages (``helideck``, ``mcap``) imported inside the block: the
    # project modules the code under test imports are imported first, uninstrumented
    _DEPS = {"console_ws": ("helideck.io.control_msg",),
             "mcap": ("numpy", "helideck.io.atomic", "helideck.io.eventlog")}
    for _m in ("helideck.errors", *_DEPS.get(sys.argv[1] if len(sys.argv) > 1 else "", ())):
        importlib.import_module(_m)
    with atheris.instrument_imports(include=list(_UNDER_TEST)):
        for _m in _UNDER_TEST:
            importlib.import_module(_m)

import numpy as np  # noqa: E402

from helideck.errors import ParameterError  # noqa: E402
from helideck.io.drives import FAULT_CODES, IR, DriveBus, DriveState, from_regs  # noqa: E402
from helideck.io.mru_codecs import (  # noqa: E402
    Em3000Frame,
    Em3000StreamDecoder,
    FrameError,
    MruStatus,
    Tss1Frame,
    Tss1StreamDecoder,
    decode_em3000,
    decode_tss1,
    encode_em3000_sample,
    encode_tss1_sample,
)

# ------------------------------------------------------------------ constants from the format descriptions
CDEG = math.pi / 18000.0  # 0.01 deg in rad
SWAY_LSB, HEAVE_ACC_LSB = 0.0383, 0.000625  # m/s^2 (NovAtel: 3.83 cm/s^2, 0.0625 cm/s^2)
TSS1_STATUS_CHARS = "UuGgHhFf"
REL = 1e-12  # float tolerance: the codecs may scale in another order than these references

#: TSS1 ``:XXAAAA MHHHHQMRRRR MPPPP<CR><LF>`` as a regular expression (groups: sway, heave acc, heave
#: sign, heave, status, roll sign, roll, pitch sign, pitch).
TSS1_RE = re.compile(rb":([0-9A-Fa-f]{2})([0-9A-Fa-f]{4}) ([ -])([0-9]{4})([UuGgHhFf])([ -])([0-9]{4}) "
                     rb"([ -])([0-9]{4})\r\n")
_HEXB, _DIGB, _SIGNB = b"0123456789ABCDEFabcdef", b"0123456789", b" -"
#: The bytes each of the 27 positions allows (for the fuzzers' valid-preserving substitutions).
TSS1_CLASSES: tuple[bytes, ...] = ((b":",) + (_HEXB,) * 6 + (b" ", _SIGNB) + (_DIGB,) * 4
                                   + (TSS1_STATUS_CHARS.encode(), _SIGNB) + (_DIGB,) * 4 + (b" ", _SIGNB)
                                   + (_DIGB,) * 4 + (b"\r", b"\n"))
TSS1_ALPHABET = b":0123456789ABCDEFabcdef -UuGgHhFf\r\n"
EM_STATUS = frozenset([0x00, *range(0x90, 0xB0)])
EM_ALPHABET = bytes([0x00, 0x01, 0x03, 0x7F, 0x80, 0x8F, 0x90, 0x91, 0x9A, 0xA0, 0xAF, 0xB0, 0xE7, 0xFC, 0xFF])
#: Header-free bytes: neither a status byte (0x00, 0x90-0xAF) nor the sync byte 0x90.
EM_SAFE = bytes(b for b in range(256) if b not in EM_STATUS)
#: Interesting 16-bit field values (range limits and their neighbours, sign boundaries).
EM_INTERESTING = (0, 1, -1, 999, 1000, -999, -1000, 17999, 18000, -17999, -18000, 35999, 36000, 32767, -32768)


# ------------------------------------------------------------------ reference decoders
def ref_tss1(b: bytes) -> tuple | None:
    """``(sway LSB, heave acc LSB (signed), heave cm, status, roll cdeg, pitch cdeg)`` or None."""
    m = TSS1_RE.fullmatch(bytes(b))
    return None if m is None else _tss1_ints(m)


def _tss1_ints(m: re.Match) -> tuple:
    g = m.groups()
    aa = int(g[1], 16)

    def sm(sign: bytes, digits: bytes) -> int:
        return -int(digits) if sign == b"-" else int(digits)

    return (int(g[0], 16), aa - 0x10000 if aa >= 0x8000 else aa, sm(g[2], g[3]), g[4].decode(),
            sm(g[5], g[6]), sm(g[7], g[8]))


def ref_tss1_stream(b: bytes) -> list[tuple]:
    """Every TSS1 frame in a byte stream. Two valid frames can never overlap (a ``:`` appears only at a
    frame's index 0), so the non-overlapping matches of the pattern are exactly the frames."""
    return [_tss1_ints(m) for m in TSS1_RE.finditer(bytes(b))]


def ref_em3000(b: bytes) -> tuple | None:
    """``(status, roll cdeg, pitch cdeg, heave cm, heading cdeg)`` or None (the source's ranges)."""
    b = bytes(b)
    if len(b) != 10:
        return None
    s, sync, r, p, h, psi = struct.unpack("<BBhhhH", b)
    if s not in EM_STATUS or sync != 0x90 or abs(r) > 17999 or abs(p) > 17999 or abs(h) > 999 or psi > 35999:
        return None
    return s, r, p, h, psi


_EM_HEADER = re.compile(rb"(?=[\x00\x90-\xaf]\x90)")  # lookahead: overlapping header positions


def ref_em3000_stream(b: bytes) -> list[tuple]:
    """Leftmost-first EM3000 frames in a stream: every position holding a header (status byte, 0x90) is
    tried in order, a valid window is taken and its 10 bytes skipped, as any decoder without a checksum
    must do (a later start would be a different, overlapping frame)."""
    b = bytes(b)
    out, nxt = [], 0
    for m in _EM_HEADER.finditer(b):
        i = m.start()
        if i >= nxt:
            f = ref_em3000(b[i:i + 10])
            if f is not None:
                out.append(f)
                nxt = i + 10
    return out


def em3000_ref_status(s: int) -> MruStatus:
    """Byte 0 -> status, from the source's table (0x90 valid, 0x91-0x99 reduced accuracy...)."""
    if s == 0x90:
        return MruStatus.VALID
    if 0x91 <= s <= 0x99:
        return MruStatus.DEGRADED
    if 0x9A <= s <= 0x9F:
        return MruStatus.INVALID
    if 0xA0 <= s <= 0xAF:
        return MruStatus.SENSOR_ERROR
    assert s == 0x00, s
    return MruStatus.NO_STATUS


TSS1_REF_STATUS = {"U": MruStatus.VALID, "G": MruStatus.VALID, "F": MruStatus.VALID, "H": MruStatus.INVALID,
                   "u": MruStatus.DEGRADED, "g": MruStatus.DEGRADED, "f": MruStatus.DEGRADED,
                   "h": MruStatus.DEGRADED}


def tss1_frame_ints(f: Tss1Frame) -> tuple:
    """The integer fields of a decoded frame, by the reference decoder on its re-encoding."""
    ints = ref_tss1(f.encode())
    assert ints is not None, f"re-encoded frame {f.encode()!r} does not match the TSS1 pattern"
    return ints


def em3000_frame_ints(f: Em3000Frame) -> tuple:
    ints = ref_em3000(f.encode())
    assert ints is not None, f"re-encoded frame {f.encode()!r} is not a valid EM3000 frame"
    return ints


def _close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=REL, abs_tol=1e-15)


def tss1_matches(f: Tss1Frame, ref: tuple) -> bool:
    """The decoded frame holds the reference's integer fields (scaled by the format's LSBs)."""
    xx, aa, hh, q, rr, pp = ref
    return (f.status == q and _close(f.sway_acc_m_s2, xx * SWAY_LSB) and _close(f.heave_acc_m_s2, aa * HEAVE_ACC_LSB)
            and _close(f.heave_up_m, hh * 0.01) and _close(f.roll_port_up_rad, rr * CDEG)
            and _close(f.pitch_bow_up_rad, pp * CDEG))


def em3000_matches(f: Em3000Frame, ref: tuple) -> bool:
    s0, rr, pp, hh, psi = ref
    return (f.status_byte == s0 and _close(f.roll_port_up_rad, rr * CDEG) and _close(f.pitch_bow_up_rad, pp * CDEG)
            and _close(f.heave_up_m, hh * 0.01) and _close(f.heading_rad, psi * CDEG))


def _hippy_verdict(r_cdeg: int, p_cdeg: int) -> bool | None:
    """True: a possible attitude under the hippy roll; False: impossible; None: within 1e-9 of the edge."""
    q = math.sin(r_cdeg * CDEG) ** 2 + math.sin(p_cdeg * CDEG) ** 2
    return True if q < 1 - 1e-9 else False if q > 1 + 1e-9 else None


# ------------------------------------------------------------------ invariant checks (AssertionError on a violation)
def check_tss1_frame(data: bytes, deep: bool = True) -> Tss1Frame | None:
    """decode_tss1 on ``data``: FrameError exactly when the reference rejects it; otherwise the fields,
    their ranges, the frame round trip and the project-convention sample are checked. Any other
    exception propagates (that is a finding)."""
    ref = ref_tss1(data)
    try:
        f = decode_tss1(data)
    except FrameError as e:
        assert ref is None, f"decode_tss1 rejected a valid frame {bytes(data)!r}: {e}"
        assert e.fmt == "TSS1" and e.frame == bytes(data)
        return None
    assert ref is not None, f"decode_tss1 accepted an invalid frame {bytes(data)!r}"
    check_tss1_values(f, ref, deep)
    return f


def check_tss1_values(f: Tss1Frame, ref: tuple, deep: bool = True) -> None:
    """Fields against the reference and the format's ranges; if ``deep`` (off only in the atheris
    targets, where instrumented code is slow) also the frame round trip, the project-convention samples
    under both roll definitions and their re-encoding."""
    xx, aa, hh, q, rr, pp = ref
    vals = (f.sway_acc_m_s2, f.heave_acc_m_s2, f.heave_up_m, f.roll_port_up_rad, f.pitch_bow_up_rad)
    assert all(isinstance(v, float) and math.isfinite(v) for v in vals), f
    assert tss1_matches(f, ref), (f, ref)
    # representable ranges of the format
    assert 0.0 <= f.sway_acc_m_s2 <= 255 * SWAY_LSB * (1 + REL)
    assert -20.48 * (1 + REL) <= f.heave_acc_m_s2 <= 20.479375 * (1 + REL)
    assert abs(f.heave_up_m) <= 99.99 * (1 + REL)
    assert max(abs(f.roll_port_up_rad), abs(f.pitch_bow_up_rad)) <= math.radians(99.99) * (1 + REL)
    if not deep:
        return
    # round trip: the re-encoded frame decodes to the same values
    assert decode_tss1(f.encode()) == f, f
    assert tss1_frame_ints(f) == ref
    for rd in ("hippy", "tate-bryant"):
        try:
            s = f.to_sample(2.5, roll_definition=rd)
        except FrameError:
            assert rd == "hippy" and _hippy_verdict(rr, pp) is not True, (f, rd)
            continue
        assert rd != "hippy" or _hippy_verdict(rr, pp) is not False, (f, rd)
        assert all(math.isfinite(v) for v in (s.roll_rad, s.pitch_rad, s.heave_m)), s
        assert abs(s.roll_rad) <= math.pi / 2 + 1e-12 and abs(s.pitch_rad) <= math.pi + 1e-12, s
        assert s.heave_m == f.heave_up_m and math.isnan(s.yaw_rad) and s.t_s == 2.5
        assert s.status is TSS1_REF_STATUS[q] and s.raw_status == q
        if max(abs(rr), abs(pp)) <= 8900:  # away from 90 deg, where the angle maps are ill-conditioned
            again = encode_tss1_sample(s, sway_acc_m_s2=f.sway_acc_m_s2, heave_acc_m_s2=f.heave_acc_m_s2, status=q,
                                       roll_definition=rd)
            assert ref_tss1(again) == ref, (f, rd, again)


def check_em3000_frame(data: bytes, deep: bool = True) -> Em3000Frame | None:
    """decode_em3000 on ``data``, as :func:`check_tss1_frame`."""
    ref = ref_em3000(data)
    try:
        f = decode_em3000(data)
    except FrameError as e:
        assert ref is None, f"decode_em3000 rejected a valid frame {bytes(data)!r}: {e}"
        assert e.fmt == "EM3000" and e.frame == bytes(data)
        return None
    assert ref is not None, f"decode_em3000 accepted an invalid frame {bytes(data)!r}"
    check_em3000_values(f, ref, deep)
    return f


def check_em3000_values(f: Em3000Frame, ref: tuple, deep: bool = True) -> None:
    """As :func:`check_tss1_values`."""
    s0, rr, pp, hh, psi = ref
    vals = (f.roll_port_up_rad, f.pitch_bow_up_rad, f.heave_up_m, f.heading_rad)
    assert all(isinstance(v, float) and math.isfinite(v) for v in vals), f
    assert em3000_matches(f, ref), (f, ref)
    assert max(abs(f.roll_port_up_rad), abs(f.pitch_bow_up_rad)) <= math.radians(179.99) * (1 + REL)
    assert abs(f.heave_up_m) <= 9.99 * (1 + REL) and 0.0 <= f.heading_rad <= math.radians(359.99) * (1 + REL)
    assert f.mru_status is em3000_ref_status(s0)
    if not deep:
        return
    assert decode_em3000(f.encode()) == f and em3000_frame_ints(f) == ref
    for rd in ("hippy", "tate-bryant"):
        try:
            s = f.to_sample(7.0, course_rad=0.3, roll_definition=rd)
        except FrameError:
            assert rd == "hippy" and _hippy_verdict(rr, pp) is not True, (f, rd)
            continue
        assert rd != "hippy" or _hippy_verdict(rr, pp) is not False, (f, rd)
        assert all(math.isfinite(v) for v in (s.roll_rad, s.pitch_rad, s.heave_m, s.yaw_rad)), s
        assert abs(s.roll_rad) <= math.pi / 2 + 1e-12 and abs(s.pitch_rad) <= math.pi + 1e-12, s
        assert -math.pi < s.yaw_rad <= math.pi + 1e-12 and s.heave_m == f.heave_up_m and s.t_s == 7.0
        assert s.status is em3000_ref_status(s0) and s.raw_status == s0
        if max(abs(rr), abs(pp)) <= 8900:
            again = encode_em3000_sample(s, course_rad=0.3, status_byte=s0, roll_definition=rd)
            assert ref_em3000(again) == ref, (f, rd, again)


_DECODERS = {"tss1": (Tss1StreamDecoder, 27, ref_tss1_stream, tss1_matches),
             "em3000": (Em3000StreamDecoder, 10, ref_em3000_stream, em3000_matches)}


def _stats(dec) -> tuple:
    s = dec.stats
    return s.frames, s.malformed, s.resyncs, s.discarded_bytes, s.not_usable, s.implausible


def check_stream(fmt: str, stream: bytes, cuts=(), *, bytewise: bool = False, chunked: bool = True) -> list[tuple]:
    """Stream-decoder invariants on one stream; returns the reference frames (their integer fields).

    * one-shot decoding gives exactly the reference's frames;
    * byte conservation: fed = discarded + frame length x frames + pending, pending < frame length;
    * if ``chunked``, the same stream fed in chunks (cut at ``cuts``; one byte at a time if ``bytewise``)
      gives the same frames, counters and pending bytes.
    """
    cls, length, ref_stream, matches = _DECODERS[fmt]
    ref = ref_stream(stream)
    d1 = cls()
    got = d1.feed_frames(stream)
    assert len(got) == len(ref) and all(map(matches, got, ref)), \
        f"{fmt} stream {stream!r}: decoded frames differ from the reference"
    _check_conservation(d1, len(stream), length)
    assert d1.stats.frames == len(got) and d1.stats.malformed <= d1.stats.discarded_bytes
    if not chunked:
        return ref
    bounds = range(len(stream) + 1) if bytewise else sorted({0, *cuts, len(stream)})
    bounds = list(bounds)
    d2 = cls()
    got2 = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        got2 += d2.feed_frames(memoryview(stream)[a:b])
    assert got2 == got, f"{fmt} stream {stream!r} cut at {bounds}: chunked decoding differs"
    assert _stats(d2) == _stats(d1) and d2.pending == d1.pending, (fmt, stream, bounds, d1.stats, d2.stats)
    return ref


def _check_conservation(dec, fed: int, length: int) -> None:
    s = dec.stats
    assert s.discarded_bytes + length * s.frames + dec.pending == fed, (fed, s, dec.pending)
    assert 0 <= dec.pending < length, dec.pending


def check_datagrams(fmt: str, datagrams: list[bytes], roll_definition: str) -> int:
    """One decoder over many datagrams (``feed_datagram``): each yields the reference's frames of that
    datagram alone (no state leaks between datagrams), as samples or counted implausible; nothing stays
    pending. Returns the number of samples."""
    cls, length, ref_stream, _ = _DECODERS[fmt]
    dec = cls(roll_definition=roll_definition)
    fed = n = 0
    for k, dg in enumerate(datagrams):
        before = _stats(dec)
        samples = dec.feed_datagram(dg, t_s=float(k))
        after = _stats(dec)
        ref = ref_stream(dg)
        fed += len(dg)
        assert after[0] - before[0] == len(ref), (fmt, dg)
        assert len(samples) + after[5] - before[5] == len(ref), (fmt, dg)
        assert dec.pending == 0
        _check_conservation(dec, fed, length)
        # the samples are the plausible reference frames, in order: heave and raw status identify them
        heave_i, status_i = (2, 3) if fmt == "tss1" else (3, 0)
        plaus = [r for r in ref if roll_definition != "hippy" or _hippy_verdict(r[-2 if fmt == "tss1" else 1],
                                                                                 r[-1 if fmt == "tss1" else 2])
                 is not False]
        if len(plaus) == len(samples):  # (edge cases within 1e-9 of the hippy limit may go either way)
            assert [(round(s.heave_m * 100), s.raw_status) for s in samples] == \
                   [(r[heave_i], r[status_i]) for r in plaus], (fmt, dg)
        for s in samples:
            assert s.t_s == float(k) and all(math.isfinite(v) for v in (s.roll_rad, s.pitch_rad, s.heave_m))
        n += len(samples)
    return n


# ------------------------------------------------------------------ Modbus: DriveBus.read on given register blocks
class FakeModbusClient:
    """Stands in for the network under :class:`DriveBus`: its transport is a real
    :class:`~helideck.io.modbus_tcp.ModbusTcpMaster` whose ``transact`` answers the next queued item
    instead of a socket: a register list (sent back as a function-code-4 answer of that many registers,
    whatever was asked), ``"error"`` (an exception answer), raw ``bytes`` (the answer PDU as is) or an
    exception instance (the transport failed: the master's ``None``). The master's answer checks and
    DriveBus's decoding are what is fuzzed."""

    def __init__(self) -> None:
        from helideck.io.modbus_tcp import ModbusTcpMaster

        self.queue: list = []
        self.counts: list[int] = []
        self.master = ModbusTcpMaster("127.0.0.1", 1, timeout_s=0.05)  # never connected
        self.master.transact = self._transact

    def _transact(self, unit: int, pdu: bytes):
        self.counts.append(struct.unpack_from(">H", pdu, 3)[0])
        item = self.queue.pop(0)
        if isinstance(item, BaseException):
            return None
        if isinstance(item, str):
            return bytes([pdu[0] | 0x80, 4])  # SERVER DEVICE FAILURE
        if isinstance(item, bytes):
            return item
        regs = [int(x) for x in item]
        return bytes([pdu[0], (2 * len(regs)) & 0xFF]) + struct.pack(f">{len(regs)}H", *regs)


def make_bus() -> tuple[DriveBus, FakeModbusClient]:
    bus = DriveBus("127.0.0.1", 1, timeout_s=0.05)  # never connected: its transport is replaced
    fake = FakeModbusClient()
    bus._c = fake.master  # the decoding path of DriveBus.read has no public seam (see docs/fuzzing.md)
    return bus, fake


#: The int32 input registers (two registers, high word first) and their scale to SI, from the register
#: map in helideck.io.drives's docstring; FORCE_DN only where the map has it.
_IR_INT32 = {"POSITION_UM": ("position_m", 1e-6), "VELOCITY_UM_S": ("velocity_m_s", 1e-6),
             "FORCE_DN": ("force_N", 0.1)}
_STATUS_BITS = {"enabled": 1, "fault": 2, "quick_stop": 4, "watchdog_expired": 8, "target_reached": 16}


def ir_span() -> int:
    """Registers the map spans: the block DriveBus.read must ask for."""
    return max(a + (2 if n in _IR_INT32 else 1) for n, a in IR.items())


def ref_drive_state(item, fc: int = 4) -> dict | None:
    """What DriveBus.read (function code 4) or DriveBus.cycle (23) must report for one answer: None
    (comm_ok False) or the decoded fields."""
    if isinstance(item, (str, BaseException)):
        return None
    if isinstance(item, bytes):  # a raw answer PDU: a drive's status only as exactly the FC 4 answer asked for
        n = ir_span()
        if len(item) != 2 + 2 * n or item[0] != fc or item[1] != 2 * n:
            return None
        item = list(struct.unpack(f">{n}H", item[2:]))
    if len(item) != ir_span():  # a block of another length than asked for is not an answer
        return None
    g = [int(x) for x in item]
    st = g[IR["STATUS"]]
    out = {k: bool(st & bit) for k, bit in _STATUS_BITS.items()}
    for name, (field, scale) in _IR_INT32.items():
        if name in IR:
            a = IR[name]
            out[field] = struct.unpack(">i", struct.pack(">HH", g[a], g[a + 1]))[0] * scale
    code = g[IR["FAULT_CODE"]]
    out["fault_code"] = FAULT_CODES.get(code, f"UNKNOWN_{code}")
    return out


def check_drive_read(bus: DriveBus, fake: FakeModbusClient, items: list, *, cycle: bool = False) -> int:
    """DriveBus.read (or, with ``cycle``, the cyclic exchange DriveBus.cycle, function code 23) over one
    answer per drive: never raises; an answer of another length than asked for, an exception answer, a
    malformed PDU or a failed transport is comm_ok False and no state (never guessed); a full one decodes
    to the reference. Returns the states decoded."""
    assert len(items) == len(bus.units)
    fake.queue[:] = list(items)
    fake.counts.clear()
    out = bus.cycle([0.6, 0.6, 0.6]) if cycle else bus.read()
    assert len(out) == len(items) and not fake.queue and fake.counts == [ir_span()] * len(items), fake.counts
    n = 0
    for item, (ok, state) in zip(items, out):
        ref = ref_drive_state(item, 23 if cycle else 4)
        if ref is None:
            assert ok is False and state is None, (item, ok, state)
            continue
        assert ok is True and isinstance(state, DriveState), (item, ok, state)
        got = {k: getattr(state, k) for k in ref}
        for k in ("position_m", "velocity_m_s"):
            assert math.isfinite(got[k]) and abs(got[k]) <= 2 ** 31 * 1e-6, (item, got)
        assert all(_close(got[k], ref[k]) if isinstance(ref[k], float) else got[k] == ref[k] for k in ref), \
            (item, got, ref)
        n += 1
    return n


def check_from_regs(hi, lo) -> int | None:
    """from_regs on any two objects: ParameterError exactly when either is not an integer in [0, 65535]
    (bool and numpy integers are integers); otherwise the int32 that ``struct`` gives."""
    valid = all(isinstance(r, (int, np.integer)) and 0 <= int(r) <= 0xFFFF for r in (hi, lo))
    try:
        v = from_regs(hi, lo)
    except ParameterError:
        assert not valid, (hi, lo)
        return None
    assert valid, (hi, lo, v)
    assert type(v) is int and v == struct.unpack(">i", struct.pack(">HH", int(hi), int(lo)))[0], (hi, lo, v)
    return v


# ------------------------------------------------------------------ atheris targets
_NOVATEL = b":00FFCA -0003F-0325  0319\r\n"  # NovAtel's TSS1 example (REFERENCES.md 3.1)
_EM_BASE = struct.pack("<BBhhhH", 0x90, 0x90, 125, -310, 42, 9000)


def _tss1_from(fdp) -> bytearray:
    """A valid TSS1 frame whose every byte the fuzzer picks from the bytes its position allows (cheaper
    under instrumentation than the encoder, which the numpy fuzzer uses)."""
    raw = fdp.ConsumeBytes(27)
    return bytearray(c[raw[i] % len(c)] if i < len(raw) else _NOVATEL[i] for i, c in enumerate(TSS1_CLASSES))


def _em3000_from(fdp) -> bytearray:
    """A valid EM3000 frame from the fuzzer's integers."""
    s = sorted(EM_STATUS)[fdp.ConsumeIntInRange(0, len(EM_STATUS) - 1)]
    return bytearray(struct.pack("<BBhhhH", s, 0x90, fdp.ConsumeIntInRange(-17999, 17999),
                                 fdp.ConsumeIntInRange(-17999, 17999), fdp.ConsumeIntInRange(-999, 999),
                                 fdp.ConsumeIntInRange(0, 35999)))


def _edit(fdp, frame: bytearray, alphabet: bytes, classes=None) -> bytes:
    """Up to four edits driven by the fuzzer's bytes: substitution (any byte, an alphabet byte, or one
    the position allows), insertion, deletion."""
    for _ in range(fdp.ConsumeIntInRange(0, 4)):
        if not frame:
            break
        i = fdp.ConsumeIntInRange(0, len(frame) - 1)
        op = fdp.ConsumeIntInRange(0, 4)
        if op == 0:
            frame[i] = fdp.ConsumeIntInRange(0, 255)
        elif op == 1:
            frame[i] = alphabet[fdp.ConsumeIntInRange(0, len(alphabet) - 1)]
        elif op == 2 and classes is not None and i < len(classes):
            frame[i] = classes[i][fdp.ConsumeIntInRange(0, len(classes[i]) - 1)]
        elif op == 3:
            frame.insert(i, alphabet[fdp.ConsumeIntInRange(0, len(alphabet) - 1)])
        else:
            del frame[i]
    return bytes(frame)


def target_tss1(data: bytes) -> None:
    """One check per input, chosen by its first byte: the rest as a frame (deep checks); a valid frame
    built from the bytes, then edited (light checks); or up to 64 of the bytes as garbage before a valid
    frame, decoded as a stream, which must end with that frame. Chunking is the numpy fuzzer's part."""
    import atheris

    mode = data[0] % 4 if data else 0
    if mode == 0:
        check_tss1_frame(data[1:])
        return
    fdp = atheris.FuzzedDataProvider(data[1:])
    good = bytes(_tss1_from(fdp))
    if mode < 3:
        check_tss1_frame(_edit(fdp, bytearray(good), TSS1_ALPHABET, TSS1_CLASSES), deep=False)
        return
    junk = fdp.ConsumeBytes(fdp.ConsumeIntInRange(0, 64))
    stream = junk + good
    ref = check_stream("tss1", stream, (), chunked=False)
    assert ref and ref[-1] == ref_tss1(good), (junk, good)


def target_em3000(data: bytes) -> None:
    """As :func:`target_tss1`; the stream puts nine header-free bytes before the valid frame."""
    import atheris

    mode = data[0] % 4 if data else 0
    if mode == 0:
        check_em3000_frame(data[1:])
        return
    fdp = atheris.FuzzedDataProvider(data[1:])
    good = bytes(_em3000_from(fdp))
    if mode < 3:
        near = bytearray(good)
        if fdp.ConsumeBool():  # an interesting value in one field
            off = 2 * fdp.ConsumeIntInRange(1, 4)
            v = EM_INTERESTING[fdp.ConsumeIntInRange(0, len(EM_INTERESTING) - 1)]
            near[off:off + 2] = (v & 0xFFFF).to_bytes(2, "little")
        check_em3000_frame(_edit(fdp, near, EM_ALPHABET), deep=False)
        return
    junk = fdp.ConsumeBytes(fdp.ConsumeIntInRange(0, 64))
    stream = junk + b"\x01" * 9 + good
    ref = check_stream("em3000", stream, (), chunked=False)
    assert ref and ref[-1] == ref_em3000(good), (junk, good)


_BUS = None


def target_modbus(data: bytes) -> None:
    """DriveBus.read on one fuzzed answer per drive (register blocks of 0-10 registers, raw answer PDUs,
    error responses, transport exceptions), then from_regs on two integers of 18 bits."""
    import atheris

    global _BUS
    if _BUS is None:
        _BUS = make_bus()
    bus, fake = _BUS
    fdp = atheris.FuzzedDataProvider(data)
    items = []
    for _ in bus.units:
        kind = fdp.ConsumeIntInRange(0, 8)
        if kind == 0:
            items.append("error")
        elif kind == 1:
            items.append(ConnectionError("fuzz: transport failure"))
        elif kind == 2:
            items.append(fdp.ConsumeBytes(fdp.ConsumeIntInRange(1, 24)))
        else:
            items.append(fdp.ConsumeIntListInRange(fdp.ConsumeIntInRange(0, 10), 0, 0xFFFF))
    check_drive_read(bus, fake, items, cycle=fdp.ConsumeBool())
    check_from_regs(fdp.ConsumeIntInRange(-(2 ** 17), 2 ** 17), fdp.ConsumeIntInRange(-(2 ** 17), 2 ** 17))


# ------------------------------------------------------------------ Modbus TCP: the master on a raw stream
def ref_master_answer(stream: bytes, unit: int, tid: int, count: int) -> list[int] | None:
    """What a function-code-4 request (transaction ``tid``, ``unit``, ``count`` registers) must get from
    a server that sends ``stream`` and then closes: the registers of the first frame with both ids, when
    that frame is a well-formed answer, and no frame header before it is broken (protocol id not 0, a
    length outside 2..254); otherwise nothing (MBAP per the Modbus Messaging on TCP/IP guide, 3.1.3)."""
    i = 0
    while len(stream) - i >= 7:
        t, proto, length, u = struct.unpack(">HHHB", stream[i:i + 7])
        if proto != 0 or not 2 <= length <= 254 or i + 6 + length > len(stream):
            return None
        pdu = stream[i + 7:i + 6 + length]
        i += 6 + length
        if (t, u) == (tid, unit):
            ok = pdu[0] == 4 and len(pdu) == 2 + 2 * count and pdu[1] == 2 * count
            return list(struct.unpack(f">{count}H", pdu[2:])) if ok else None
    return None


def check_master_stream(stream: bytes, unit: int = 1, count: int = 8) -> bool:
    """A fresh master on one end of a socket pair asks ``unit`` for ``count`` input registers; the
    other end has sent ``stream`` and closed. The master never raises, never waits past its timeout
    and answers exactly :func:`ref_master_answer` (its first transaction id is 1). True when it got
    registers."""
    import socket
    import time

    from helideck.io.modbus_tcp import ModbusTcpMaster

    a, b = socket.socketpair()
    try:
        b.sendall(stream)
        b.shutdown(socket.SHUT_WR)
        m = ModbusTcpMaster.over(a, timeout_s=1.0)
        t0 = time.monotonic()
        got = m.read_input_registers(0, count, unit)
        assert time.monotonic() - t0 < 0.9, "the master waited for a closed peer"
        ref = ref_master_answer(stream, unit, 1, count)
        assert got == ref, (stream, got, ref)
        assert m.stats["transactions"] == 1
        return got is not None
    finally:
        a.close()
        b.close()


def target_modbus_tcp(data: bytes) -> None:
    """The master reading one answer from a server that sent the fuzzer's bytes: a prefix of stale
    answers (well-formed frames of other transaction or unit ids, built from the bytes) before them,
    half the time, so that the matching logic is reached often."""
    if data and data[0] & 1:
        k = data[1] % 4 if len(data) > 1 else 0
        stale = b"".join(struct.pack(">HHHB", 2 + j, 0, 18, 1) + bytes([4, 16]) + bytes(16) for j in range(k))
        data = stale + data[2:]
    check_master_stream(bytes(data))


TARGETS = {"tss1": target_tss1, "em3000": target_em3000, "modbus": target_modbus, "modbus_tcp": target_modbus_tcp}


# ================================================================== issue 15: control port, console, MCAP reader
# The runtime's control port, the console's websocket/REST parser and the recorder's MCAP segment reader, with
# references written from their documented contracts (control_msg's and parse_client_message's docstrings, the
# recorder's reading section), not from the code. ``_Take`` replaces atheris's FuzzedDataProvider in these
# targets, so the CI regression run of the corpus (tests/test_fuzz_parsers.py) needs no atheris.
import base64  # noqa: E402
import hashlib  # noqa: E402
import hmac  # noqa: E402
import json  # noqa: E402
import os  # noqa: E402
import resource  # noqa: E402
import time  # noqa: E402

from helideck.io import control_msg as cm  # noqa: E402
from helideck.io.console import MAX_BODY as CONSOLE_MAX_BODY  # noqa: E402
from helideck.io.console import MAX_DEPTH, Lease, Tokens, parse_client_message  # noqa: E402
from helideck.io.recorder import MESSAGE_ENCODING, LogCorruptError, _read_segment, _schema_json  # noqa: E402

#: The fixed key of the fuzzed control port (a test key, never a real one) and the fixed wall clock of its
#: replay guard: a corpus file means the same thing on every run.
CONTROL_KEY = bytes(range(0xA0, 0xC0))
FUZZ_NOW = 1_700_000_000.0
#: Wall-clock bound on one input of any of these targets, uninstrumented or under atheris (measured: under 10 ms
#: for the largest inputs; the bound only catches pathological ones, e.g. a quadratic parse, even on a loaded
#: CI machine; libFuzzer's -timeout=10 stands behind it).
INPUT_TIME_BOUND_S = 2.0
#: ru_maxrss growth allowed while one MCAP input is read (the reader's memory is bounded by the file size for its
#: records and by zstd's maximum ratio, 2^15 : 1, for a chunk's content; see docs/fuzzing.md).
MCAP_RSS_BOUND_MB = 512
ZSTD_MAX_RATIO = 1 << 15


class _Take:
    """Deterministic draws from the tail of a fuzz input: each call consumes bytes; past the end, zeros."""

    def __init__(self, data: bytes) -> None:
        self.b, self.i = bytes(data), 0

    def byte(self) -> int:
        v = self.b[self.i] if self.i < len(self.b) else 0
        self.i += 1
        return v

    def int(self, lo: int, hi: int) -> int:
        """An integer in [lo, hi] from as many bytes as the span needs."""
        span, v, n = hi - lo + 1, 0, 0
        while (1 << (8 * n)) < span:
            v, n = (v << 8) | self.byte(), n + 1
        return lo + v % span

    def bytes(self, n: int) -> bytes:
        out = self.b[self.i:self.i + n]
        self.i += n
        return out

    def rest(self) -> bytes:
        out = self.b[self.i:]
        self.i = len(self.b)
        return out


def _bounded(t0: float, what: str) -> None:
    dt = time.perf_counter() - t0
    assert dt < INPUT_TIME_BOUND_S, f"{what}: one input took {dt:.3f} s (bound {INPUT_TIME_BOUND_S} s)"


# ------------------------------------------------------------------ control port: reference
_AUTH_KEYS = ("who", "role", "sid", "ctr", "t")
_CMD_KEYS = {"HOME": (), "START": (), "STOP": (), "RESET": (), "HOLD": (), "STATUS": ("telemetry", "info", "since"),
             "SETPOINT": ("alpha_rad", "beta_rad", "z_m", "duration_s")}
_WHO_RE = re.compile(r"[A-Za-z0-9_.:@+\-]{1,64}")
_SID_RE = re.compile(r"[0-9a-f]{8,32}")


def control_sign(body: bytes) -> bytes:
    """The wire format of control_msg's docstring: ``HDK1 || HMAC-SHA256(key, HDK1 || body) || body``."""
    return b"HDK1" + hmac.new(CONTROL_KEY, b"HDK1" + body, hashlib.sha256).digest() + body


def ref_authentic(dg: bytes) -> bool:
    """Whether a datagram is authentic: 36 to 36 + 2048 bytes, the magic, and the MAC of the rest."""
    dg = bytes(dg)
    return (36 <= len(dg) <= 36 + 2048 and dg[:4] == b"HDK1"
            and hmac.compare_digest(dg[4:36], hmac.new(CONTROL_KEY, b"HDK1" + dg[36:], hashlib.sha256).digest()))


def _json_depth(text: str) -> int:
    """The deepest nesting of ``[``/``{`` outside string literals (the JSON grammar's; no recursion)."""
    depth = top = 0
    in_str = esc = False
    for ch in text:
        if in_str:
            if esc:
                esc = False
            elif ch == "\\":
                esc = True
            elif ch == '"':
                in_str = False
        elif ch == '"':
            in_str = True
        elif ch in "[{":
            depth += 1
            top = max(top, depth)
        elif ch in "]}":
            depth -= 1
    return top


def _reject_constant(name):
    raise ValueError(name)


def _num(v) -> bool:
    return type(v) is int or (type(v) is float and math.isfinite(v))  # (isfinite of a huge int overflows)


def ref_command(body: bytes) -> dict | None:
    """What parse_body must accept, as the model's full field dict (``model_dump()``), or None: at most 2048
    bytes of UTF-8 JSON without NaN/Infinity, a flat object of at most 16 keys, ``cmd`` one of the seven
    (case-insensitive), no other keys than the command's and the authentication fields, each of its type (ints
    and floats strict: no booleans, no numeric strings) and within its bounds; a missing optional field takes
    its default."""
    if len(body) > 2048:
        return None
    try:
        text = bytes(body).decode("utf-8")
    except UnicodeDecodeError:
        return None
    if _json_depth(text) > 1:  # every command is one flat object: anything nested is refused
        return None
    try:
        obj = json.loads(text, parse_constant=_reject_constant)
    except ValueError:
        return None
    if not isinstance(obj, dict) or len(obj) > 16:
        return None
    c = obj.get("cmd")
    cmd = c.upper() if isinstance(c, str) and len(c) <= 16 and c.isascii() else c
    if cmd not in _CMD_KEYS or set(obj) - {"cmd", *_AUTH_KEYS, *_CMD_KEYS[cmd]}:
        return None
    out = {k: None for k in _AUTH_KEYS}
    for k in _AUTH_KEYS:
        v = obj.get(k)
        if v is None:
            continue
        ok = {"who": lambda v: type(v) is str and _WHO_RE.fullmatch(v),
              "role": lambda v: v in ("viewer", "operator", "engineer") and type(v) is str,
              "sid": lambda v: type(v) is str and _SID_RE.fullmatch(v),
              "ctr": lambda v: type(v) is int and 0 <= v <= 2 ** 53,
              "t": lambda v: type(v) in (int, float) and 0.0 <= v <= 1e11}[k](v)
        if not ok:
            return None
        out[k] = float(v) if k == "t" else v
    out["cmd"] = cmd
    if cmd == "STATUS":
        for k, default in (("telemetry", False), ("info", False)):
            v = obj.get(k, default)
            if type(v) is not bool:
                return None
            out[k] = v
        v = obj.get("since", 0)
        if type(v) is not int or not 0 <= v <= 2 ** 53:
            return None
        out["since"] = v
    elif cmd == "SETPOINT":
        for k in _CMD_KEYS[cmd]:
            v = obj.get(k)
            if not (_num(v) and -1e6 <= v <= 1e6):
                return None
            out[k] = v
    return out


def ref_fresh(m: dict) -> bool:
    """ReplayGuard on a fresh session: every authentication field present, time within 30 s of the clock
    (any time for a STOP: a clock step must never block a stop, issue 15 A13)."""
    return all(m[k] is not None for k in _AUTH_KEYS) and (abs(m["t"] - FUZZ_NOW) <= 30.0 or m.get("cmd") == "STOP")


def _typed(d: dict) -> dict:
    """Values with their types (1 and 1.0, 0.0 and -0.0 differ)."""
    return {k: (type(v).__name__, repr(v)) for k, v in d.items()}


def ref_echo(body: bytes) -> dict:
    """The ``sid``/``ctr`` an invalid but authentic body is answered with, when it can be read."""
    try:
        text = bytes(body).decode("utf-8")
        if _json_depth(text) > 200:
            return {}
        o = json.loads(text)
    except ValueError:
        return {}
    if not isinstance(o, dict):
        return {}
    return {k: o[k] for k in ("sid", "ctr") if type(o.get(k)) in (str, int)}


# ------------------------------------------------------------------ control port: the real port, no socket
class _FakeUdp:
    """Stands in for the port's socket: ``recvfrom`` hands out the queued datagrams, then BlockingIOError."""

    ADDR = ("127.0.0.1", 40999)

    def __init__(self) -> None:
        self.inbox: list[bytes] = []
        self.sent: list[tuple[bytes, tuple]] = []

    def recvfrom(self, n: int):
        if not self.inbox:
            raise BlockingIOError
        return self.inbox.pop(0)[:n], self.ADDR

    def sendto(self, data: bytes, addr) -> int:
        self.sent.append((bytes(data), addr))
        return len(data)

    def close(self) -> None:
        pass


_PORT = None


def control_port():
    """One :class:`helideck.io.runtime._ControlPort` (the runtime's real datagram path) whose socket is a
    :class:`_FakeUdp`: its bound socket is closed and replaced (there is no public seam; see docs/fuzzing.md)."""
    global _PORT
    if _PORT is None:
        from helideck.io.runtime import _ControlPort

        port = _ControlPort(0, CONTROL_KEY)
        port.sock.close()
        port.sock = _FakeUdp()
        _PORT = port
    return _PORT


def check_answer(sent: list, echo: dict, ok: bool) -> dict:
    """The port sent exactly one answer, signed with the key, within MAX_ANSWER, JSON, echoing sid/ctr."""
    assert len(sent) == 1, sent
    dg, addr = sent[0]
    assert addr == _FakeUdp.ADDR and len(dg) <= 36 + cm.MAX_ANSWER, (addr, len(dg))
    assert dg[:4] == b"HDK1" and hmac.compare_digest(dg[4:36], hmac.new(CONTROL_KEY, b"HDK1" + dg[36:],
                                                                         hashlib.sha256).digest())
    ans = json.loads(dg[36:].decode("utf-8"))
    assert ans["ok"] is ok and all(ans.get(k) == v for k, v in echo.items()), (ans, echo)
    return ans


def check_control_datagram(dg: bytes) -> str:
    """One datagram through the control layer and the runtime's port; returns the outcome ("rejected",
    "invalid", "stale", "accepted"). Invariants:

    * ``verify`` returns the body exactly when the reference calls the datagram authentic, else AuthError;
    * ``parse_body`` accepts exactly the reference's commands (else ParameterError, nothing else), and an
      accepted model has the reference's fields and types and re-validates to an equal model from
      ``model_dump(exclude_none=True)``;
    * ``ReplayGuard.check`` passes exactly the reference's fresh messages (else AuthError); the same message
      again is refused (replay) and its successor counter passes;
    * ``_ControlPort.poll`` never raises, counts the datagram once in the right counter, and its result
      gives a signed answer (:func:`check_answer`) unless it was refused unauthenticated;
    * one datagram costs less than INPUT_TIME_BOUND_S.
    """
    from helideck.io.runtime import _refusal

    t0 = time.perf_counter()
    dg = bytes(dg)
    authentic = ref_authentic(dg)
    try:
        body = cm.verify(CONTROL_KEY, dg)
    except ParameterError as e:
        assert type(e) is cm.AuthError, f"verify raised {type(e).__name__}, not AuthError: {e}"
        assert not authentic, f"verify refused an authentic datagram: {e}"
        outcome = "rejected"
    else:
        assert authentic and body == dg[36:], "verify accepted a datagram that is not authentic"
        ref = ref_command(body)
        try:
            msg = cm.parse_body(body)
        except ParameterError as e:
            assert ref is None, f"parse_body refused a valid command {body[:200]!r}: {e}"
            outcome = "invalid"
        else:
            assert ref is not None, f"parse_body accepted an invalid command {body[:200]!r}: {msg!r}"
            assert _typed(msg.model_dump()) == _typed(ref), (msg.model_dump(), ref)
            again = cm.validate_command(msg.model_dump(exclude_none=True))
            assert again == msg and _typed(again.model_dump()) == _typed(msg.model_dump()), (again, msg)
            guard = cm.ReplayGuard(wall=lambda: FUZZ_NOW)
            try:
                guard.check(msg)
            except ParameterError as e:
                assert type(e) is cm.AuthError, f"ReplayGuard raised {type(e).__name__}: {e}"
                assert not ref_fresh(ref), f"ReplayGuard refused a fresh message {ref}: {e}"
                outcome = "stale"
            else:
                assert ref_fresh(ref), f"ReplayGuard passed a message that is not fresh: {ref}"
                try:
                    guard.check(msg)
                except cm.AuthError:
                    pass
                else:
                    raise AssertionError(f"ReplayGuard passed a replayed message: {ref}")
                guard.check(msg.model_copy(update={"ctr": msg.ctr + 1}))
                outcome = "accepted"
    # the runtime's port: same datagram, same verdict, never an exception, an answer when authentic
    port = control_port()
    port.guard = cm.ReplayGuard(wall=lambda: FUZZ_NOW)
    port.sock.inbox[:] = [dg]
    port.sock.sent.clear()
    before = (port.rejected, port.invalid, port.accepted)
    out, rejects = port.poll()
    after = (port.rejected, port.invalid, port.accepted)
    want = {"rejected": (1, 0, 0), "stale": (1, 0, 0), "invalid": (0, 1, 0), "accepted": (0, 0, 1)}[outcome]
    assert tuple(a - b for a, b in zip(after, before)) == want, (outcome, before, after)
    assert len(out) + len(rejects) == 1 and not port.sock.inbox, (out, rejects)
    if out:
        addr, msg, err, echo = out[0]
        assert addr == _FakeUdp.ADDR and set(echo) <= {"sid", "ctr"}
        if outcome == "invalid":
            assert msg is None and isinstance(err, ParameterError) and not isinstance(err, cm.AuthError), err
            assert echo == ref_echo(dg[36:]), (echo, ref_echo(dg[36:]))
            ans = {"ok": True, **echo}
            ans.update(_refusal(err))  # as the runtime's loop answers a refusal
            port.reply(addr, ans)
            check_answer(port.sock.sent, echo, ok=False)
        else:
            assert err is None and msg is not None and echo == {"sid": msg.sid, "ctr": msg.ctr}, (msg, echo)
            port.reply(addr, {"ok": True, **echo, "state": "IDLE", "cmd": msg.cmd})
            check_answer(port.sock.sent, echo, ok=True)
    else:
        assert isinstance(rejects[0], str) and len(rejects[0]) < 1000, rejects
        assert not port.sock.sent
    _bounded(t0, "control")
    return outcome


#: Authentication fields of a fresh message at FUZZ_NOW (the fuzz targets' clock).
FUZZ_AUTH = {"who": "fuzz:test", "role": "engineer", "sid": "0123456789abcdef", "ctr": 7, "t": FUZZ_NOW}
_AUTH_JSON = json.dumps(FUZZ_AUTH, separators=(",", ":"))[1:-1].encode()
#: Mode 2's bodies: fuzz bytes in one slot of a valid command (a number, the since counter, cmd, free tail).
CONTROL_TEMPLATES = (
    (b'{"cmd":"SETPOINT","alpha_rad":', b',"beta_rad":0.01,"z_m":0,"duration_s":2.0,' + _AUTH_JSON + b"}"),
    (b'{"cmd":"STATUS","telemetry":true,"since":', b"," + _AUTH_JSON + b"}"),
    (b'{"cmd":', b"," + _AUTH_JSON + b"}"),
    (b"{" + _AUTH_JSON + b",", b""),
)


def control_datagram(data: bytes) -> bytes:
    """The datagram a ``control`` input stands for; its first byte (mod 4) chooses:

    0. the rest as the datagram, unauthenticated (what anyone on the host can send);
    1. the rest as a body, correctly signed with CONTROL_KEY (the parser behind the MAC);
    2. the rest after one byte (template, mod 4) in a slot of a valid signed command (CONTROL_TEMPLATES);
    3. the rest after one byte as a signed body, then that byte's bit flipped at a position it picks:
       a tampered datagram, which must be refused.
    """
    data = bytes(data)
    mode = data[0] % 4 if data else 0
    rest = data[1:]
    if mode == 0:
        return rest
    if mode == 1:
        return control_sign(rest)
    k, rest = (rest[0], rest[1:]) if rest else (0, b"")
    if mode == 2:
        head, tail = CONTROL_TEMPLATES[k % 4]
        return control_sign(head + rest + tail)
    dg = bytearray(control_sign(rest))
    dg[(k * 37) % len(dg)] ^= 1 << (k % 8)
    return bytes(dg)


def target_control(data: bytes) -> None:
    """The control port's datagram path (:func:`check_control_datagram`) on :func:`control_datagram`."""
    dg = control_datagram(data)
    outcome = check_control_datagram(dg)
    if data and data[0] % 4 == 3:
        assert outcome == "rejected", "a tampered datagram was accepted"


# ------------------------------------------------------------------ console: parse_client_message
CONSOLE_TOKENS = Tokens(viewer="fuzz-viewer-token-0123456789", operator="fuzz-operator-token-0123456789",
                        engineer="fuzz-engineer-token-0123456789")
CONSOLE_LEASE = "fuzz-lease-id-0123456789abcdef"
_REJECT = object()


class NonFiniteAccepted(AssertionError):
    """parse_client_message returned a NaN or an infinity although ``allow_constants`` was False."""


def ref_client_message(data, max_bytes: int, allow_constants: bool):
    """What parse_client_message must return (the object), or _REJECT: text or bytes of at most ``max_bytes``
    (characters and UTF-8 bytes), UTF-8, JSON (non-finite numbers, NaN, Infinity or 1e400, only if
    ``allow_constants``), nested at most
    MAX_DEPTH deep, an object."""
    if isinstance(data, str):
        if len(data) > max_bytes:
            return _REJECT
        try:
            raw = data.encode("utf-8")
        except UnicodeEncodeError:
            return _REJECT
    elif isinstance(data, (bytes, bytearray, memoryview)):
        raw = bytes(data)
    else:
        return _REJECT
    if len(raw) > max_bytes:
        return _REJECT
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        return _REJECT
    if _json_depth(text) > MAX_DEPTH:
        return _REJECT
    try:
        obj = json.loads(text, parse_constant=float if allow_constants else _reject_constant)
    except ValueError:
        return _REJECT
    if not allow_constants and not all(math.isfinite(x) for x in _floats(obj)):
        return _REJECT  # a literal beyond the float range (1e400) is a non-finite number too
    return obj if isinstance(obj, dict) else _REJECT


def _floats(obj):
    stack = [obj]
    while stack:
        o = stack.pop()
        if isinstance(o, float):
            yield o
        elif isinstance(o, dict):
            stack.extend(o.values())
        elif isinstance(o, list):
            stack.extend(o)


def check_client_message(data, max_bytes: int = CONSOLE_MAX_BODY, allow_constants: bool = False):
    """parse_client_message on ``data``: ParameterError exactly when the reference refuses (nothing else
    escapes); a returned object is a dict equal to the reference's, at most MAX_DEPTH deep, whose
    ``json.dumps`` round-trips; without ``allow_constants`` it holds only finite numbers (NonFiniteAccepted);
    the websocket handler's next steps on it (the auth token's role, a lease heartbeat) do not raise."""
    t0 = time.perf_counter()
    ref = ref_client_message(data, max_bytes, allow_constants)
    try:
        m = parse_client_message(data, max_bytes=max_bytes, allow_constants=allow_constants)
    except ParameterError as e:
        assert ref is _REJECT, f"parse_client_message refused a valid message {data!r:.300}: {e}"
        _bounded(t0, "console_ws")
        return None
    assert ref is not _REJECT, f"parse_client_message accepted {data!r:.300} (the reference refuses it)"
    assert type(m) is dict, type(m)
    s = json.dumps(m)
    assert s == json.dumps(ref), (m, ref)
    assert json.dumps(json.loads(s)) == s
    assert _json_depth(s) <= MAX_DEPTH, _json_depth(s)
    if not allow_constants and not all(math.isfinite(x) for x in _floats(m)):
        raise NonFiniteAccepted(f"allow_constants=False returned non-finite numbers: {s[:200]}")
    tok = m.get("token")
    role = CONSOLE_TOKENS.role_of(tok)
    assert role == next((r for r in ("viewer", "operator", "engineer") if tok == getattr(CONSOLE_TOKENS, r)), None)
    lease = Lease(clock=lambda: 0.0)
    lease.id, lease.role = CONSOLE_LEASE, "operator"
    assert lease.heartbeat(m.get("lease")) is (m.get("lease") == CONSOLE_LEASE)
    _bounded(t0, "console_ws")
    return m


_SIZES = (CONSOLE_MAX_BODY, CONSOLE_MAX_BODY, 256, 16)


def console_input(data: bytes) -> tuple:
    """``(message, max_bytes, allow_constants)`` of a ``console_ws`` input. First byte: bit 0 allow_constants
    (the REST bodies' setting), bits 1-2 the type (bytes, bytearray, str decoded with 'replace', str with
    'surrogateescape': lone surrogates), bit 3 the rest inside ``{"type":"auth","token": ...}``, bits 4-5
    max_bytes (4096, 4096, 256, 16)."""
    data = bytes(data)
    mode = data[0] if data else 0
    rest = data[1:]
    if mode & 8:
        rest = b'{"type":"auth","token":' + rest + b"}"
    kind = (mode >> 1) & 3
    msg = (rest, bytearray(rest), rest.decode("utf-8", "replace"), rest.decode("utf-8", "surrogateescape"))[kind]
    return msg, _SIZES[(mode >> 4) & 3], bool(mode & 1)


def target_console_ws(data: bytes) -> None:
    check_client_message(*console_input(data))


# ------------------------------------------------------------------ MCAP: the recorder's segment reader
class BytesPath:
    """What ``_read_segment`` uses of its path (``read_bytes``, ``str``): the fuzz input, no file."""

    def __init__(self, data: bytes) -> None:
        self._data = bytes(data)
        self.name = "fuzz.mcap"

    def read_bytes(self) -> bytes:
        return self._data

    def __str__(self) -> str:
        return "<fuzz input>"


def read_segment_bytes(data: bytes):
    """The recorder's segment reader on bytes: ``_read_segment`` (or LogCorruptError)."""
    return _read_segment(BytesPath(data))


_MCAP_MAGIC = b"\x89MCAP0\r\n"


def _printable(s: str) -> str:
    return "".join(c if c.isprintable() else "?" for c in s)


def write_segment(t: "_Take") -> tuple[bytes, list, list[int]]:
    """A segment as the Recorder writes one (Writer settings, schema JSON, channel metadata, one chunk per
    flush), from fuzz draws: compression, 1-3 channels (names and fields from the input), 1-3 chunks of
    0-4 blocks of 0-3 rows of any float64. Returns ``(bytes, blocks written, [(offset after each flush,
    blocks written until then)])``."""
    import io

    from mcap.writer import CompressionType, Writer

    comp = (CompressionType.ZSTD, CompressionType.NONE, CompressionType.LZ4)[t.int(0, 2)]
    buf = io.BytesIO()
    w = Writer(buf, chunk_size=1 << 40, compression=comp)
    w.start(profile="", library="helideck-recorder (fuzz)")
    chans = []
    for k in range(t.int(1, 3)):
        # names as Recorder.add_channel takes them: printable (a control character becomes "?")
        name = _printable(t.bytes(t.int(0, 6)).decode("utf-8", "replace")) or f"ch{k}"
        fields = tuple(dict.fromkeys(_printable(t.bytes(1).decode("latin-1")) + str(j) for j in range(t.int(1, 3))))
        sid = w.register_schema(name=f"helideck.{name}", encoding=MESSAGE_ENCODING, data=_schema_json(name, fields))
        cid = w.register_channel(topic=name, message_encoding=MESSAGE_ENCODING, schema_id=sid,
                                 metadata={"fields": ",".join(fields)})
        chans.append((cid, name, fields))
    blocks, ends = [], []
    for _ in range(t.int(1, 3)):
        for _ in range(t.int(0, 4)):
            cid, name, fields = chans[t.int(0, len(chans) - 1)]
            rows = t.int(0, 3)
            raw = t.bytes(8 * rows * (1 + len(fields))).ljust(8 * rows * (1 + len(fields)), b"\0")
            arr = np.frombuffer(raw, dtype="<f8").reshape(rows, 1 + len(fields))
            w.add_message(channel_id=cid, log_time=t.int(0, 2 ** 40), data=arr.tobytes(), publish_time=0)
            blocks.append((name, fields, arr))
        w.flush()
        ends.append((buf.tell(), len(blocks)))
    w.finish()
    return buf.getvalue(), blocks, ends


def _same_block(a, b) -> bool:
    return a[0] == b[0] and tuple(a[1]) == tuple(b[1]) and a[2].shape == b[2].shape and a[2].tobytes() == b[2].tobytes()


def _is_subsequence(got: list, written: list) -> bool:
    it = iter(written)
    return all(any(_same_block(g, w) for w in it) for g in got)


class ForgedBlock(AssertionError):
    """The reader returned a block that was never written (from a damaged segment)."""


class BadFieldNames(AssertionError):
    """The reader returned a block whose field names the Recorder could never have written (not unique
    non-empty strings, or ``t``/``session``): open_recording then fails or mislabels columns."""


def check_segment(data: bytes):
    """The reader on any bytes: a result or LogCorruptError, nothing else; blocks of float64 rows of
    ``1 + fields`` columns, the fields valid names (BadFieldNames); decoded bytes within zstd's ratio of the
    input; bounded time and RSS growth."""
    t0 = time.perf_counter()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    try:
        seg = read_segment_bytes(data)
    except LogCorruptError as e:
        seg = e
    else:
        assert isinstance(seg.complete, bool) and isinstance(seg.note, str)
        assert seg.complete or seg.note, "an incomplete segment without a note"
        total = 0
        for name, fields, arr in seg.blocks:
            assert isinstance(name, str) and isinstance(fields, tuple), (name, fields)
            assert arr.dtype == np.dtype("<f8") and arr.ndim == 2 and arr.shape[1] == 1 + len(fields), arr.shape
            total += arr.nbytes
            if not (all(type(f) is str and f and f not in ("t", "session") for f in fields)
                    and len(set(fields)) == len(fields)):
                raise BadFieldNames(f"channel {name!r:.60}: fields {fields!r:.120}")
        assert total <= ZSTD_MAX_RATIO * len(data) + (1 << 17), (total, len(data))
    rss = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - rss0) / 1024
    assert rss < MCAP_RSS_BOUND_MB, f"one MCAP input of {len(data)} bytes grew the RSS by {rss:.0f} MB"
    _bounded(t0, "mcap")
    return seg


def mcap_case(data: bytes) -> tuple:
    """``(mode, file bytes, blocks written, chunk ends, at)`` of an ``mcap`` input: an input starting with
    MCAP's first byte (0x89) is the file as it is (mode "raw": the Recorder's files and their mutations);
    otherwise the first byte (mod 3) chooses a segment written from the rest (:func:`write_segment`), "whole",
    "cut" at a byte the input picks (a crash's torn tail; ``at``: the cut and the whole length), or with one
    bit "flipped" (``at``: that bit)."""
    data = bytes(data)
    if not data or data[0] == 0x89:
        return "raw", data, None, None, None
    mode = ("whole", "cut", "flipped")[data[0] % 3]
    t = _Take(data[1:])
    cut_at, flip = t.int(0, 2 ** 16), t.int(0, 2 ** 19)
    seg_bytes, written, ends = write_segment(t)
    if mode == "whole":
        return mode, seg_bytes, written, ends, None
    if mode == "cut":
        cut = cut_at % (len(seg_bytes) + 1)
        return mode, seg_bytes[:cut], written, ends, (cut, len(seg_bytes))
    b = bytearray(seg_bytes)
    i = flip % (8 * len(b))
    b[i // 8] ^= 1 << (i % 8)
    return mode, bytes(b), written, ends, i


def target_mcap(data: bytes) -> None:
    """:func:`check_segment` on :func:`mcap_case`'s file; a written segment read back whole gives every block
    written, complete; cut, it never raises (a torn tail is not an error) and gives the blocks of every whole
    chunk before the cut and nothing else, incomplete; with a bit flipped, any result holds only blocks that
    were written, in order."""
    mode, file, written, ends, at = mcap_case(data)
    seg = check_segment(file)
    if mode == "whole":
        assert not isinstance(seg, Exception), f"a segment as the Recorder writes it was refused: {seg}"
        assert seg.complete and len(seg.blocks) == len(written), (seg.note, len(seg.blocks), len(written))
        assert all(map(_same_block, seg.blocks, written))
    elif mode == "cut":
        cut, whole = at
        assert not isinstance(seg, Exception), f"a torn tail (cut at {cut} of {whole}) raised {seg!r}"
        lo = max([n for end, n in ends if end <= cut], default=0)  # chunks (and their indexes) before the cut
        hi = next((n for end, n in ends if end >= cut), len(written))  # ... and the chunk the cut is in
        assert lo <= len(seg.blocks) <= hi and all(map(_same_block, seg.blocks, written)), \
            f"cut at {cut} of {whole} (chunks end at {ends}): {len(seg.blocks)} blocks read, not a prefix"
        if cut < whole - len(_MCAP_MAGIC):  # (a footer without the closing magic is whole)
            assert not seg.complete, f"cut at {cut} of {whole} reads as complete"
    elif mode == "flipped" and not isinstance(seg, Exception) and not _is_subsequence(seg.blocks, written):
        raise ForgedBlock(f"bit {at} flipped: a block was read that was never written ({seg.note or 'complete'})")


TARGETS.update({"control": target_control, "console_ws": target_console_ws, "mcap": target_mcap})
MAX_LEN = {"control": 4096, "console_ws": 4200, "mcap": 8192, "modbus_tcp": 1024}  #: -max_len of the issue-15 targets


# ------------------------------------------------------------------ open findings and the seed corpus
#: Findings of these targets in code outside the harness, still open (docs/fuzzing.md, "Findings"): name ->
#: (target, corpus file holding a minimal reproducer, what it raises, the test that recognises it).
#: tests/test_fuzz_parsers.py runs each reproducer in an xfail(strict=True) test, so a fix shows up as an
#: unexpected pass (then remove the entry and rename the file ``crash-...``). With
#: ``HELIDECK_FUZZ_TOLERATE_OPEN=1`` (tools/fuzz_all.py sets it; ``--strict`` does not) a campaign goes on
#: past an input that matches one, reporting each finding once, so it can find the others.
OPEN_FINDINGS: dict = {
    # none open: the six found by these targets are fixed (docs/fuzzing.md, "Findings"); their reproducers are
    # the corpus files crash-mcap-* and console_ws/crash-console-1e400-is-infinity
}


def _tolerant(name: str, fn):
    """``fn`` with the open findings of target ``name`` reported once each instead of raised."""
    mine = [(k, pred) for k, (t, _, _, pred) in OPEN_FINDINGS.items() if t == name]
    seen: set[str] = set()

    def run(data: bytes) -> None:
        try:
            fn(data)
        except Exception as e:  # noqa: BLE001 - anything not matched is re-raised: libFuzzer reports it
            k = next((k for k, pred in mine if pred(e)), None)
            if k is None:
                raise
            if k not in seen:
                seen.add(k)
                print(f"OPEN FINDING {k} (tolerated): {type(e).__name__}: {str(e)[:160]}", file=sys.stderr, flush=True)

    return run


def _recorder_segment() -> bytes:
    """A tiny segment written by the project's Recorder: a channel of five rows and the recorder's own."""
    import tempfile
    from pathlib import Path

    from helideck.io.recorder import Recorder

    with tempfile.TemporaryDirectory() as d:
        with Recorder(Path(d) / "rec", clock=lambda: 1.0, stats_s=1000.0) as r:
            r.add_channel("mru", ["roll", "pitch", "heave"])
            for i in range(5):
                r.record("mru", 1.0 + 0.01 * i, [0.01 * i, -0.02 * i, 0.5])
        (seg,) = sorted((Path(d) / "rec" / "telemetry").iterdir())
        return seg.read_bytes()


def _segment_with_schema(schema: bytes, header_library: bytes = b"fuzz") -> bytes:
    """A segment as the Recorder lays one out, by hand: a header whose library string is ``header_library``
    (any bytes), one uncompressed chunk (with its CRC) holding a schema with ``schema`` as its data, a channel
    and a message of two float64, then a footer."""
    import zlib

    from mcap.data_stream import RecordBuilder
    from mcap.records import Channel, Chunk, Footer, Message, Schema

    inner = RecordBuilder()
    Schema(id=1, name="s", encoding=MESSAGE_ENCODING, data=schema).write(inner)
    Channel(id=1, topic="x", message_encoding=MESSAGE_ENCODING, schema_id=1, metadata={}).write(inner)
    Message(channel_id=1, sequence=0, log_time=0, publish_time=0, data=b"\0" * 16).write(inner)
    records = inner.end()
    rb = RecordBuilder()
    Chunk(compression="", data=records, message_start_time=0, message_end_time=0,
          uncompressed_crc=zlib.crc32(records), uncompressed_size=len(records)).write(rb)
    Footer(summary_start=0, summary_offset_start=0, summary_crc=0).write(rb)
    fields = struct.pack("<I", 0) + struct.pack("<I", len(header_library)) + header_library  # profile, library
    header = struct.pack("<BQ", 0x01, len(fields)) + fields
    return _MCAP_MAGIC + header + rb.end() + _MCAP_MAGIC


#: libFuzzer's input (mcap, mode "flipped", shrunk): a segment of uncompressed chunks in which one bit turns the
#: second chunk's opcode 0x07 (Chunk) into 0x05 (Message); the reader takes the chunk's bytes as a message
#: outside any chunk, so outside any CRC, and returns them as telemetry, "complete".
_FORGED_B64 = (
    "AgEXGGVlZWVlZWVlZWVlZWVlZSwiIiIiIiIxMTExMTExMTIxMTEAAAAAAAAxMTExMTExMTExMTExMTExMTExMTExLjExMTExMTEx"
    "MTExMTExMTExMTExMTExMTExMTExMTExMTExMTExMTExMTExMTExAQIAAAMABwoNEBMWGRwfIra2tra2trb//ysumTE0Nzo9QENG"
    "SUxPUlVYWwIAAAMABwooMTExMTExMTExMTExMTExMTEuMTExMTExMTExMTEx5+fn5+fn5+fn5+fn5+fn5+fn5+fn5+fn5+fn5+fn"
    "Mf8rLpkxNDc6PUBDRklMT1JVWP//Ww==")


def seed_corpus() -> dict[str, dict[str, bytes]]:
    """The named files of tests/fuzz_corpus/<target>/: valid seeds (``seed-*``), the security review's
    crashing inputs (``crash-*``: fixed, must stay harmless) and the open findings' reproducers (``open-*``)."""
    def body(obj) -> bytes:
        return json.dumps(obj, separators=(",", ":")).encode()

    status = body({"cmd": "STATUS", "telemetry": True, "since": 0, **FUZZ_AUTH})
    setpoint = body({"cmd": "SETPOINT", "alpha_rad": 0.02, "beta_rad": -0.01, "z_m": 0.1, "duration_s": 3.0,
                     **FUZZ_AUTH})
    stop = body({"cmd": "STOP", **{**FUZZ_AUTH, "role": "viewer"}})
    huge = body({"cmd": "SETPOINT", "alpha_rad": 0, "beta_rad": 0.0, "z_m": 0.0, "duration_s": 2.0, **FUZZ_AUTH})
    huge = huge.replace(b'"alpha_rad":0,', b'"alpha_rad":' + b"9" * 400 + b",")
    t = CONSOLE_TOKENS
    ws = {"seed-ws-auth-viewer": b"\x04" + body({"type": "auth", "token": t.viewer}),
          "seed-ws-auth-engineer-bytes": b"\x00" + body({"type": "auth", "token": t.engineer}),
          "seed-ws-heartbeat": b"\x04" + body({"type": "heartbeat", "lease": CONSOLE_LEASE}),
          "seed-ws-auth-token-slot": b"\x0c" + json.dumps(t.operator).encode(),
          "seed-rest-setpoint-nan": b"\x01" + b'{"lease":"' + CONSOLE_LEASE.encode()
          + b'","alpha_rad":0.01,"beta_rad":NaN,"z_m":0,"duration_s":2}',
          "seed-rest-lease-client": b"\x00" + body({"client": "abcDEF123_-x"}),
          # finding 11: deep JSON on the console websocket (RecursionError in json before the fix), 4084 bytes
          "crash-finding11-deep-ws-json": b"\x04" + b'{"type":"auth","token":' + b"[" * 2030 + b"]" * 2030 + b"}",
          "crash-console-1e400-is-infinity": b"\x04" + b'{"type":"heartbeat","lease":1e400}'}
    seg = _recorder_segment()
    mcap = {"seed-recorder-segment": seg,
            "seed-recorder-segment-torn": seg[:len(seg) // 2],
            "seed-written-zstd-whole": b"\x00\x00" + bytes(range(64)),
            "seed-written-lz4-cut": b"\x01" + b"\x02\x00\x00\x03\x00" + bytes(range(7, 200, 3)),
            "seed-written-flip": b"\x02\x01\x10\x00\x00" + bytes(range(1, 120)),
            "crash-mcap-invalid-utf8-string": _segment_with_schema(b'{"fields":["a"]}', header_library=b"\xc3("),
            "crash-mcap-deep-schema-json": _segment_with_schema(b"[" * 1500),
            "crash-mcap-schema-int-digits": _segment_with_schema(b'{"fields":' + b"1" * 4400 + b"}"),
            "crash-mcap-schema-field-not-a-name": _segment_with_schema(b'{"fields":[{}]}'),
            "crash-mcap-unchunked-message": base64.b64decode(_FORGED_B64)}
    return {
        "tss1": {"seed-novatel-frame": b"\x00" + _NOVATEL, "seed-built-frame": b"\x01" + bytes(range(27)),
                 "seed-stream": b"\x03" + bytes(range(40))},
        "em3000": {"seed-frame": b"\x00" + _EM_BASE, "seed-built-frame": b"\x01" + bytes(range(1, 20)),
                   "seed-stream": b"\x03" + bytes(range(30))},
        "modbus": {"seed-full-blocks": bytes([7]) + bytes(range(0, 250, 3)), "seed-errors": bytes([0, 1, 0, 1] * 4)},
        # the issue-15 finding: an answer that came after its request timed out, then the right one
        "modbus_tcp": {"seed-stale-then-answer": bytes([1, 2]) + struct.pack(">HHHB", 1, 0, 19, 1) + bytes([4, 16]) + bytes(range(16)),
                       "seed-answer": bytes([0, 0]) + struct.pack(">HHHB", 1, 0, 19, 1) + bytes([4, 16]) + bytes(range(16)),
                       "seed-exception": bytes([0, 0]) + struct.pack(">HHHB", 1, 0, 3, 1) + bytes([0x84, 4]),
                       "seed-bad-protocol": bytes([0, 0]) + struct.pack(">HHHB", 1, 7, 19, 1) + bytes(18)},
        "control": {
            "seed-status-signed": b"\x01" + status,
            "seed-setpoint-signed": b"\x01" + setpoint,
            "seed-stop-viewer-signed": b"\x01" + stop,
            "seed-status-datagram-raw": b"\x00" + control_sign(status),  # mode 0: an authentic datagram as it is
            "seed-template-setpoint-alpha": b"\x02\x00" + b"0.05",
            "seed-template-status-since": b"\x02\x01" + b"12",
            "seed-template-cmd": b"\x02\x02" + b'"hold"',
            "seed-tampered-status": b"\x03\x05" + status,
            # finding 2: one 3000-byte datagram of '[' (RecursionError before the fix): unauthenticated, as sent
            "crash-finding2-deep-brackets": b"\x00" + b"[" * 3000,
            # ... and behind the MAC (the parser reached): the longest body, 2048 '['
            "crash-finding2-deep-brackets-signed": b"\x01" + b"[" * 2048,
            # finding 3: a signed SETPOINT whose alpha_rad is an integer of 400 digits (OverflowError)
            "crash-finding3-huge-integer-setpoint": b"\x01" + huge,
        },
        "console_ws": ws,
        "mcap": mcap,
    }


#: The security review's crashing inputs (issue 15): corpus files that must exist and stay harmless.
CRASH_FILES = {"control": ("crash-finding2-deep-brackets", "crash-finding2-deep-brackets-signed",
                           "crash-finding3-huge-integer-setpoint"),
               "console_ws": ("crash-finding11-deep-ws-json",)}


def _launcher(target: str) -> str:
    """An executable that runs this file for ``target`` with the same interpreter. libFuzzer runs its
    program name again for -merge=1, -minimize_crash=1, -fork and -jobs, with only libFuzzer's flags: it is
    given this instead of the script (which is not executable and needs the target name first)."""
    import shlex
    import tempfile

    path = os.path.join(tempfile.gettempdir(), f"helideck-fuzz-{os.getuid()}-{target}.sh")
    text = (f"#!/bin/sh\nexec {shlex.quote(sys.executable)} {shlex.quote(os.path.abspath(__file__))} "
            f"{shlex.quote(target)} \"$@\"\n")
    try:
        with open(path) as f:
            if f.read() == text and os.access(path, os.X_OK):
                return path
    except OSError:
        pass
    tmp = f"{path}.{os.getpid()}"
    with open(tmp, "w") as f:
        f.write(text)
    os.chmod(tmp, 0o700)
    os.replace(tmp, path)
    return path


def main(argv: list[str]) -> None:
    import atheris

    if len(argv) < 2 or argv[1] not in TARGETS:
        sys.exit(f"usage: {argv[0]} {{{','.join(TARGETS)}}} [libFuzzer flags]")
    flags = argv[2:]
    if not any(f.startswith("-max_len=") for f in flags):
        # frames are 10 and 27 bytes, the stream mode adds up to 64; a control datagram is at most 2084 bytes
        # (the crash input of finding 2 is 3000), a console message 4096, a test segment about 2 kB
        flags.append(f"-max_len={MAX_LEN.get(argv[1], 128)}")
    if argv[1] in MAX_LEN and not any(f.startswith("-timeout=") for f in flags):
        flags.append("-timeout=10")  # libFuzzer's own per-input bound, behind the targets' INPUT_TIME_BOUND_S
    fn = TARGETS[argv[1]]
    if os.environ.get("HELIDECK_FUZZ_TOLERATE_OPEN") == "1":
        fn = _tolerant(argv[1], fn)
    atheris.Setup([_launcher(argv[1]), *flags], fn)
    atheris.Fuzz()


if __name__ == "__main__":
    main(sys.argv)
