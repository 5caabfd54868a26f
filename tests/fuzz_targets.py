"""Fuzz targets for the MRU wire parsers (TSS1, EM3000) and the Modbus input-register decoding, with
independent reference decoders and the invariant checks shared with ``tests/test_fuzz_parsers.py``.

Run one atheris (libFuzzer) campaign, one target per parser::

    python tests/fuzz_targets.py tss1   -runs=100000 -seed=1
    python tests/fuzz_targets.py em3000 -runs=100000 -seed=1
    python tests/fuzz_targets.py modbus -runs=100000 -seed=1

Any libFuzzer flag may follow the target (``-max_total_time=3600``, a corpus folder, ``-jobs=4``...).
An invariant violated, or an exception other than the parser's own (``FrameError`` for the MRU codecs,
``ParameterError`` for the register decoder), escapes the target and libFuzzer reports a crash with the
input that caused it. See ``docs/fuzzing.md``.

The references are written from the format descriptions (REFERENCES.md section 3: NovAtel OEM7 TSS1,
Kongsberg EM3000 interface help; the register map in ``helideck.io.drives``'s docstring), not from the
codecs: a regular expression for TSS1, ``struct`` plus range checks for EM3000, a leftmost scan of the
header positions for an EM3000 stream, ``struct`` ``>i`` for the int32 register pairs.
"""

from __future__ import annotations

import math
import re
import struct
import sys

if __name__ == "__main__":  # instrument the module under test before anything imports it
    import importlib

    import atheris

    _UNDER_TEST = "helideck.io.drives" if sys.argv[1:2] == ["modbus"] else "helideck.io.mru_codecs"
    with atheris.instrument_imports(include=[_UNDER_TEST]):
        importlib.import_module(_UNDER_TEST)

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
class _Resp:
    def __init__(self, registers, error: bool = False) -> None:
        self.registers = registers
        self._error = error

    def isError(self) -> bool:  # noqa: N802 - pymodbus's name
        return self._error


class FakeModbusClient:
    """Stands in for ``pymodbus.client.ModbusTcpClient`` under :class:`DriveBus`: each
    ``read_input_registers`` call answers the next queued item (a register list, ``"error"`` for an
    error response, or an exception instance to raise, as a transport failure does)."""

    def __init__(self) -> None:
        self.queue: list = []
        self.counts: list[int] = []

    def read_input_registers(self, address, count=1, slave=1):
        self.counts.append(int(count))
        item = self.queue.pop(0)
        if isinstance(item, BaseException):
            raise item
        if isinstance(item, str):
            return _Resp([], error=True)
        return _Resp(list(item))

    def close(self) -> None:
        pass


def make_bus() -> tuple[DriveBus, FakeModbusClient]:
    bus = DriveBus("127.0.0.1", 1, timeout_s=0.05)  # never connected: its client is replaced
    bus._c.close()
    fake = FakeModbusClient()
    bus._c = fake  # the decoding path of DriveBus.read has no public seam (see docs/fuzzing.md)
    return bus, fake


#: The int32 input registers (two registers, high word first) and their scale to SI, from the register
#: map in helideck.io.drives's docstring; FORCE_DN only where the map has it.
_IR_INT32 = {"POSITION_UM": ("position_m", 1e-6), "VELOCITY_UM_S": ("velocity_m_s", 1e-6),
             "FORCE_DN": ("force_N", 0.1)}
_STATUS_BITS = {"enabled": 1, "fault": 2, "quick_stop": 4, "watchdog_expired": 8, "target_reached": 16}


def ir_span() -> int:
    """Registers the map spans: the block DriveBus.read must ask for."""
    return max(a + (2 if n in _IR_INT32 else 1) for n, a in IR.items())


def ref_drive_state(item) -> dict | None:
    """What DriveBus.read must report for one answer: None (comm_ok False) or the decoded fields."""
    if isinstance(item, (str, BaseException)) or len(item) < ir_span():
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


def check_drive_read(bus: DriveBus, fake: FakeModbusClient, items: list) -> int:
    """DriveBus.read over one answer per drive: never raises; a short, error or failed answer is
    comm_ok False and no state (never guessed); a full one decodes to the reference. Returns the
    states decoded."""
    assert len(items) == len(bus.units)
    fake.queue[:] = list(items)
    fake.counts.clear()
    out = bus.read()
    assert len(out) == len(items) and not fake.queue and fake.counts == [ir_span()] * len(items), fake.counts
    n = 0
    for item, (ok, state) in zip(items, out):
        ref = ref_drive_state(item)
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
    """DriveBus.read on one fuzzed answer per drive (register blocks of 0-10 registers, error
    responses, transport exceptions), then from_regs on two integers of 18 bits."""
    import atheris

    global _BUS
    if _BUS is None:
        _BUS = make_bus()
    bus, fake = _BUS
    fdp = atheris.FuzzedDataProvider(data)
    items = []
    for _ in bus.units:
        kind = fdp.ConsumeIntInRange(0, 7)
        if kind == 0:
            items.append("error")
        elif kind == 1:
            items.append(ConnectionError("fuzz: transport failure"))
        else:
            items.append(fdp.ConsumeIntListInRange(fdp.ConsumeIntInRange(0, 10), 0, 0xFFFF))
    check_drive_read(bus, fake, items)
    check_from_regs(fdp.ConsumeIntInRange(-(2 ** 17), 2 ** 17), fdp.ConsumeIntInRange(-(2 ** 17), 2 ** 17))


TARGETS = {"tss1": target_tss1, "em3000": target_em3000, "modbus": target_modbus}


def main(argv: list[str]) -> None:
    import atheris

    if len(argv) < 2 or argv[1] not in TARGETS:
        sys.exit(f"usage: {argv[0]} {{{','.join(TARGETS)}}} [libFuzzer flags]")
    flags = argv[2:]
    if not any(f.startswith("-max_len=") for f in flags):
        flags.append("-max_len=128")  # frames are 10 and 27 bytes; the stream mode adds up to 64 bytes
    atheris.Setup([argv[0], *flags], TARGETS[argv[1]])
    atheris.Fuzz()


if __name__ == "__main__":
    main(sys.argv)
