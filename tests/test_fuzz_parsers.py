"""Fuzzing the MRU wire parsers (TSS1, EM3000) and the Modbus input-register decoding (issue 9
acceptance: at least 1e5 inputs per parser, no exception other than the parser's own).

Three fuzzers share the reference decoders and invariant checks of ``tests/fuzz_targets.py`` (written
from the format descriptions, REFERENCES.md section 3, not from the codecs):

* a seeded numpy mutational fuzzer (deterministic): valid frames from the codecs' encoders, mutated
  (bit flips, substitutions, insertions, deletions, truncations, concatenations, crossovers,
  format-aware field edits), fed to the frame decoders, the stream decoders (one shot, random chunks,
  one byte at a time, datagrams) and DriveBus.read's register decoding;
* atheris (libFuzzer, coverage guided), one campaign of 1e5 runs per parser, in subprocesses;
* hypothesis with structured strategies (near-valid TSS1 lines from a regular expression, binary).

Issue 15 adds three atheris targets (the runtime's control port, the console's websocket/REST parser, the
recorder's MCAP reader) and a regression corpus, ``tests/fuzz_corpus/<target>/``: every file of it goes
through its target once in CI, the security review's crashing inputs also through a real ``_ControlPort``
on loopback, and each open finding's reproducer in an xfail(strict=True) test.

See docs/fuzzing.md for the invariants and for longer campaigns (``make fuzz``).
"""

from __future__ import annotations

import importlib.util
import json
import math
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from helideck.errors import ParameterError
from helideck.io.drives import from_regs, to_regs
from helideck.io.mru_codecs import (
    AttitudeSample,
    Em3000StreamDecoder,
    MruStatus,
    Tss1StreamDecoder,
    encode_em3000,
    encode_em3000_sample,
    encode_tss1,
    encode_tss1_sample,
)
from helideck.io.mru_udp import MruReceiver

_TARGETS = Path(__file__).with_name("fuzz_targets.py")
_spec = importlib.util.spec_from_file_location("fuzz_targets", _TARGETS)
ft = importlib.util.module_from_spec(_spec)
sys.modules.setdefault("fuzz_targets", ft)
_spec.loader.exec_module(ft)

N_INPUTS = 100_000  # per parser and per fuzzed path (the acceptance item's 1e5)
FAST = settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.too_slow], derandomize=True)
CDEG = ft.CDEG


# ------------------------------------------------------------------ seeded draws and the mutator
class _Draw:
    """Seeded integers drawn in bulk by numpy and handed out one by one: ``d(k)`` is uniform on
    ``[0, k)`` (bias below k / 2^31). Per-byte calls to ``Generator.integers`` would cost more than the
    decoders under test."""

    def __init__(self, seed: int) -> None:
        self.rng = np.random.default_rng(seed)
        self._it = self._ints()

    def _ints(self):
        while True:
            yield from self.rng.integers(0, 2 ** 31, 1 << 16).tolist()

    def __call__(self, k: int) -> int:
        return next(self._it) % k

    def bytes(self, n: int) -> bytes:
        return self.rng.bytes(n)

    def pick(self, seq):
        return seq[self(len(seq))]


def _mutate(d: _Draw, data: bytes, alphabet: bytes, donors: list[bytes], field_edit) -> bytes:
    """One to four random mutations of ``data``."""
    b = bytearray(data)
    for _ in range(1 + d(4)):
        n = len(b)
        op = d(10)
        if op == 0 and n:  # bit flip
            b[d(n)] ^= 1 << d(8)
        elif op == 1 and n:  # any byte
            b[d(n)] = d(256)
        elif op == 2 and n:  # a byte of the format's alphabet
            b[d(n)] = d.pick(alphabet)
        elif op == 3:  # insertion
            i = d(n + 1)
            b[i:i] = d.bytes(1 + d(4)) if d(2) else bytes(d.pick(alphabet) for _ in range(1 + d(4)))
        elif op == 4 and n:  # deletion
            i = d(n)
            del b[i:i + 1 + d(4)]
        elif op == 5:  # truncation at either end
            k = d(n + 1)
            b = b[:k] if d(2) else b[k:]
        elif op == 6:  # concatenation with a frame or garbage
            x = d.pick(donors)
            b = b + x if d(2) else bytearray(x) + b
        elif op == 7:  # crossover
            x = d.pick(donors)
            b = b[:d(n + 1)] + bytearray(x[d(len(x) + 1):])
        else:  # format-aware field edit
            field_edit(d, b)
    return bytes(b)


def _tss1_field_edit(d: _Draw, b: bytearray) -> None:
    """A byte the position allows (keeps a valid frame valid: other digits, lower-case hex, '-0000')."""
    i = d(27)
    if i < len(b):
        b[i] = d.pick(ft.TSS1_CLASSES[i])


def _em3000_field_edit(d: _Draw, b: bytearray) -> None:
    """An interesting 16-bit value in a field, or another status byte (in or just out of the set)."""
    if len(b) < 2:
        return
    if d(3) == 0:
        b[0] = d.pick(b"\x00\x8f\x90\x91\x99\x9a\x9f\xa0\xaf\xb0\xff")
        return
    off = 2 * (1 + d(4))
    if off + 2 <= len(b):
        b[off:off + 2] = (d.pick(ft.EM_INTERESTING) & 0xFFFF).to_bytes(2, "little")


_TSS1_EDGE = {"xx": (0, 1, 254, 255), "aa": (-32768, -1, 0, 1, 32767), "cm": (-9999, -1, 0, 1, 9999)}


def _tss1_valid(d: _Draw, n: int) -> list[tuple[bytes, tuple]]:
    """Valid TSS1 frames from the encoders with the integer fields meant: random (half), range edges
    (a quarter), and project-convention samples through encode_tss1_sample (a quarter)."""
    out = []
    for k in range(n):
        kind = k % 4
        q = d.pick(ft.TSS1_STATUS_CHARS)
        if kind < 3:
            if kind < 2:
                xx, aa, hh, rr, pp = d(256), d(65536) - 32768, d(19999) - 9999, d(19999) - 9999, d(19999) - 9999
            else:
                xx, aa = d.pick(_TSS1_EDGE["xx"]), d.pick(_TSS1_EDGE["aa"])
                hh, rr, pp = (d.pick(_TSS1_EDGE["cm"]) for _ in range(3))
            f = encode_tss1(xx * ft.SWAY_LSB, aa * ft.HEAVE_ACC_LSB, hh * 0.01, rr * CDEG, pp * CDEG, q)
            assert ft.ref_tss1(f) == (xx, aa, hh, q, rr, pp), f  # the encoder against the reference
        else:
            s = AttitudeSample(0.0, (d(12001) - 6000) * CDEG, (d(12001) - 6000) * CDEG, (d(10001) - 5000) * 0.01,
                               status=MruStatus(d(5)))
            f = encode_tss1_sample(s, sway_acc_m_s2=d(256) * ft.SWAY_LSB)
        ref = ft.ref_tss1(f)
        assert ref is not None, f
        out.append((f, ref))
    return out


def _em3000_valid(d: _Draw, n: int) -> list[tuple[bytes, tuple]]:
    status = sorted(ft.EM_STATUS)
    out = []
    for k in range(n):
        s0 = d.pick(status)
        if k % 4 < 3:
            if k % 4 < 2:
                rr, pp, hh, psi = d(35999) - 17999, d(35999) - 17999, d(1999) - 999, d(36000)
            else:
                rr, pp = d.pick((-17999, -1, 0, 1, 17999)), d.pick((-17999, -1, 0, 1, 17999))
                hh, psi = d.pick((-999, -1, 0, 1, 999)), d.pick((0, 1, 18000, 35999))
            f = encode_em3000(rr * CDEG, pp * CDEG, hh * 0.01, psi * CDEG, s0)
            assert ft.ref_em3000(f) == (s0, rr, pp, hh, psi), f
        else:
            s = AttitudeSample(0.0, (d(12001) - 6000) * CDEG, (d(12001) - 6000) * CDEG, (d(1901) - 950) * 0.01,
                               yaw_rad=(d(36000) - 18000) * CDEG)
            f = encode_em3000_sample(s, status_byte=s0, course_rad=0.3)
        ref = ft.ref_em3000(f)
        assert ref is not None, f
        out.append((f, ref))
    return out


FORMATS = {
    "tss1": dict(valid=_tss1_valid, alphabet=ft.TSS1_ALPHABET, edit=_tss1_field_edit, check=ft.check_tss1_frame,
                 other=lambda d, n: [f for f, _ in _em3000_valid(d, n)], length=27),
    "em3000": dict(valid=_em3000_valid, alphabet=ft.EM_ALPHABET, edit=_em3000_field_edit,
                   check=ft.check_em3000_frame, other=lambda d, n: [f for f, _ in _tss1_valid(d, n)], length=10),
}


def _pools(fmt: str, seed: int):
    d = _Draw(seed)
    spec = FORMATS[fmt]
    valid = spec["valid"](d, 2000)
    garbage = [d.bytes(1 + d(40)) for _ in range(200)]
    donors = [f for f, _ in valid[:400]] + garbage + spec["other"](d, 50)
    return d, spec, valid, donors


class _Failures:
    """Collects the inputs that broke an invariant or raised another exception, for one report."""

    def __init__(self) -> None:
        self.items: list[tuple[object, str]] = []

    def run(self, fn, *args, **kw):
        try:
            return fn(*args, **kw)
        except Exception as e:  # noqa: BLE001 - any escape is a finding, reported with its input
            self.items.append((args, f"{type(e).__name__}: {e}"[:400]))
            return None

    def check(self, what: str) -> None:
        assert not self.items, f"{what}: {len(self.items)} failing inputs; first: " + "; ".join(
            f"{x!r:.600} -> {m}" for x, m in self.items[:3])


# ------------------------------------------------------------------ numpy fuzzer: frame decoders
@pytest.mark.parametrize("fmt", ["tss1", "em3000"])
def test_frame_decoder_fuzz_1e5(fmt):
    """1e5 mutated frames (10 % left valid) per format: FrameError exactly where the reference rejects;
    every accepted frame's fields equal the reference's, lie within the format's range, are finite,
    re-encode to a frame that decodes to the same values, and convert to finite samples."""
    d, spec, valid, donors = _pools(fmt, seed=11 if fmt == "tss1" else 12)
    fails = _Failures()
    accepted = 0
    for k in range(N_INPUTS):
        base = valid[k % len(valid)][0]
        x = base if d(10) == 0 else _mutate(d, base, spec["alphabet"], donors, spec["edit"])
        if k % 10 == 0:
            x = bytearray(x) if k % 20 else memoryview(x)  # every bytes-like type the decoders accept
        accepted += fails.run(spec["check"], x) is not None
    fails.check(f"{fmt} frame decoder")
    print(f"{fmt} frames: {N_INPUTS} inputs, {accepted} accepted")
    # the fuzzer reaches both outcomes in bulk (measured: 18 % accepted for TSS1, 21 % for EM3000)
    assert 0.1 * N_INPUTS < accepted < 0.6 * N_INPUTS, accepted


# ------------------------------------------------------------------ numpy fuzzer: stream decoders
def _segment(d: _Draw, spec, valid, donors) -> bytes:
    kind = d(20)
    if kind < 6:
        return valid[d(len(valid))][0]
    if kind < 15:
        return _mutate(d, valid[d(len(valid))][0], spec["alphabet"], donors, spec["edit"])
    if kind < 17:
        return d.bytes(d(41))
    if kind < 19:
        return bytes(d.pick(spec["alphabet"]) for _ in range(d(30)))
    return d.pick(donors[-50:])  # a frame of the other format


@pytest.mark.parametrize("fmt", ["tss1", "em3000"])
def test_stream_decoder_fuzz_1e5(fmt):
    """1e5 mutated segments per format, concatenated into streams of 1-12 segments, each followed by
    one to three valid frames (EM3000: half of them behind nine header-free bytes). Every stream:
    decoded frames = the reference's, bytes conserved, the same frames and counters in random chunks
    (one byte at a time for every 8th stream), and the valid tail recovered (TSS1 always; EM3000 behind
    the guard always, without it all but a measured fraction). Every 4th stream is also cut into
    datagrams (feed_datagram, samples under a random roll definition)."""
    d, spec, valid, donors = _pools(fmt, seed=21 if fmt == "tss1" else 22)
    fails = _Failures()
    n_seg = n_streams = n_frames = n_samples = 0
    lost = tail_total = 0
    while n_seg < N_INPUTS:
        k = 1 + d(12)
        body = b"".join(_segment(d, spec, valid, donors) for _ in range(k))
        tail = [valid[d(len(valid))] for _ in range(1 + d(3))]
        guarded = fmt == "tss1" or d(2) == 0  # TSS1 needs no guard: ':' never occurs inside a frame
        guard = b"" if fmt == "tss1" or not guarded else bytes(d.pick(ft.EM_SAFE) for _ in range(9))
        stream = body + guard + b"".join(f for f, _ in tail)
        cuts = [d(len(stream) + 1) for _ in range(d(7))]
        ref = fails.run(ft.check_stream, fmt, stream, cuts, bytewise=n_streams % 8 == 0)
        n_seg += k
        n_streams += 1
        if ref is None:
            continue
        n_frames += len(ref)
        want = [r for _, r in tail]
        if guarded:  # resynchronisation: after any garbage the valid tail comes out, in full
            if ref[-len(want):] != want:
                fails.items.append((stream, f"tail {want} not recovered: {ref[-len(want):]}"))
        else:  # EM3000 without a guard: a false frame may hide tail frames (measured below)
            j = next(j for j in range(len(want) + 1) if want[j:] == ref[len(ref) - len(want) + j:])
            lost += j
            tail_total += len(want)
        if n_streams % 4 == 0:
            bounds = sorted({0, len(stream), *(d(len(stream) + 1) for _ in range(d(5)))})
            dgs = [stream[a:b] for a, b in zip(bounds[:-1], bounds[1:])]
            n_samples += fails.run(ft.check_datagrams, fmt, dgs, d.pick(("hippy", "tate-bryant"))) or 0
    fails.check(f"{fmt} stream decoder")
    print(f"{fmt} streams: {n_seg} segments in {n_streams} streams, {n_frames} frames, {n_samples} samples, "
          f"unguarded tail frames lost {lost}/{tail_total}")
    assert n_frames > 2 * n_streams and n_samples > 0.1 * n_frames, (n_frames, n_streams, n_samples)
    if fmt == "em3000":
        # measured loss of the first unguarded tail frame to a false sync (e.g. a status byte right
        # before a 0x90 frame): 7 of 15 217 (4.6e-4) with this seed; bound at 1e-2
        assert lost / tail_total < 1e-2, (lost, tail_total)


# ------------------------------------------------------------------ numpy fuzzer: Modbus decoding
def test_modbus_register_decoding_fuzz_1e5():
    """1e5 answers to DriveBus.read and DriveBus.cycle (FC 23), half each (33 334 exchanges of three
    drives): register blocks of 0 to span + 4
    registers (a fifth shorter than the map), biased to edge values, error responses and transport
    exceptions. A full block decodes to the reference (struct '>i'); anything else is comm_ok False,
    never a guessed state; nothing escapes."""
    d = _Draw(31)
    bus, fake = ft.make_bus()
    span = ft.ir_span()
    edges = (0, 1, 0x7FFF, 0x8000, 0xFFFE, 0xFFFF)
    fails = _Failures()
    decoded = short = 0
    for _ in range(-(-N_INPUTS // 3)):
        items = []
        for _u in range(3):
            kind = d(20)
            if kind == 0:
                items.append("error")
            elif kind == 1:
                items.append(d.pick((ConnectionError("reset"), TimeoutError("timeout"), OSError("no route"))))
            else:
                n = span if kind < 14 else d(span) if kind < 18 else span + 1 + d(4)
                short += n < span
                items.append([d.pick(edges) if d(3) == 0 else d(65536) for _ in range(n)])
        decoded += fails.run(lambda it: ft.check_drive_read(bus, fake, it, cycle=bool(d(2))), items) or 0
    fails.check("DriveBus.read decoding")
    print(f"modbus: {3 * -(-N_INPUTS // 3)} answers, {decoded} decoded, {short} short blocks")
    # expected 0.6 (kinds 2-13 of 20: a block longer than asked for is no answer any more), 0.2
    assert decoded > 0.55 * N_INPUTS and short > 0.1 * N_INPUTS, (decoded, short)


def test_from_regs_and_to_regs_fuzz_1e5():
    """from_regs on 1e5 pairs of arbitrary objects (ints of any size, numpy integers of every width,
    floats, bools, None, str, bytes): only ParameterError, exactly for the non-16-bit ones, and the
    struct int32 otherwise; to_regs round-trips 1e5 int32 values and refuses the rest."""
    d = _Draw(32)
    np_types = (np.int8, np.uint8, np.int16, np.uint16, np.int32, np.uint32, np.int64, np.uint64)

    def obj():
        k = d(10)
        if k < 4:
            return d(65536)
        if k == 4:
            return d(1 << 22) - (1 << 21)
        if k == 5:
            t = d.pick(np_types)
            info = np.iinfo(t)
            return t(max(info.min, min(info.max, d(1 << 18) - (1 << 17))))
        if k == 6:
            return d.pick((2 ** 70, -(2 ** 70), True, False))
        if k == 7:
            return d.pick((3.0, 0.5, -1.0, math.nan, math.inf, np.float64(7.0)))
        return d.pick((None, "12", b"\x00\x01", [1], np.bool_(True)))

    fails = _Failures()
    ok = 0
    for _ in range(N_INPUTS):
        ok += fails.run(lambda p: ft.check_from_regs(*p), (obj(), obj())) is not None
    vals = np.random.default_rng(33).integers(-(2 ** 31), 2 ** 31, N_INPUTS).tolist()
    for v in vals:
        fails.run(lambda x: _to_regs_round_trip(x), v)
    for bad in (2 ** 31, -(2 ** 31) - 1, 2 ** 40):
        with pytest.raises(ParameterError):
            to_regs(bad)
    fails.check("from_regs / to_regs")
    print(f"from_regs: {N_INPUTS} pairs, {ok} decoded; to_regs: {N_INPUTS} round trips")
    assert 0.2 * N_INPUTS < ok < 0.6 * N_INPUTS, ok


def _to_regs_round_trip(v: int) -> None:
    hi, lo = to_regs(v)
    assert 0 <= hi <= 0xFFFF and 0 <= lo <= 0xFFFF
    assert ft.check_from_regs(hi, lo) == v


@pytest.mark.parametrize("value", [math.nan, math.inf, 1.7, "3", True])
def test_to_regs_refuses_non_finite_with_its_own_error(value):
    """Found by this fuzzing: to_regs(nan) raised int()'s ValueError, to_regs(1.7) truncated silently."""
    with pytest.raises(ParameterError):
        to_regs(value)


# ------------------------------------------------------------------ the receiver on fuzzed datagrams
@pytest.mark.parametrize("fmt", ["tss1", "em3000"])
def test_receiver_classifies_fuzzed_datagrams(fmt):
    """1500 fuzzed datagrams (a fifth repeating the previous one) over loopback into MruReceiver (its
    rate-of-change check off: this oracle is the codecs and the per-sample classes; the rate check has
    its own tests in test_mru_input_hardening.py): it
    yields exactly the samples a fresh decoder gets from each datagram, and classifies each as the
    module docstring says (INVALID iff the status says so; OUT_OF_RANGE beyond the limits; FROZEN
    after frozen_n identical attitudes; VALID otherwise, and only then usable as current)."""
    d, spec, valid, donors = _pools(fmt, seed=41 if fmt == "tss1" else 42)
    enc = encode_tss1_sample if fmt == "tss1" else encode_em3000_sample
    calm = [enc(AttitudeSample(0.0, (d(5001) - 2500) * CDEG, (d(5001) - 2500) * CDEG, (d(801) - 400) * 0.01,
                               yaw_rad=0.1, status=MruStatus.VALID if d(4) else MruStatus.DEGRADED))
            for _ in range(200)]  # in range, mostly valid: the fuzzed ones are mostly out of range
    dgs: list[bytes] = []
    for _ in range(1500):
        if dgs and d(5) == 0:
            dgs.append(dgs[-1])
        elif d(2):
            dgs.append(d.pick(calm))
        else:
            dgs.append(b"".join(_segment(d, spec, valid, donors) for _ in range(1 + d(3))))
    max_angle, max_heave, frozen_n = math.radians(20.0), 5.0, 3
    got = []
    with MruReceiver(fmt, max_angle_rad=max_angle, max_heave_m=max_heave, frozen_n=frozen_n, stale_s=0.05,
                     max_rate_rad_s=math.inf, max_heave_rate_m_s=math.inf, max_per_poll=10000) as rx, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        for k in range(0, len(dgs), 50):
            for dg in dgs[k:k + 50]:
                tx.sendto(dg, rx.address)
            deadline = time.monotonic() + 5.0
            while rx.counts.datagrams < min(k + 50, len(dgs)) and time.monotonic() < deadline:
                got += rx.poll(now=k * 0.01)
            status, sample, age = rx.current(k * 0.01 + 0.01)
            if status == "VALID":  # the last valid sample, fresh, and nothing the MRU declared bad after it
                assert sample is rx.last_valid.sample and age <= 0.05
                assert rx.last is rx.last_valid or rx.last.verdict == "OUT_OF_RANGE"
            elif rx.last is not None and rx.last.verdict == "OUT_OF_RANGE":  # rejected only: unusable once stale
                assert rx.last_valid is None or k * 0.01 + 0.01 - rx.last_valid.t_rx > 0.05
        assert rx.counts.datagrams == len(dgs)
        c = rx.counts
        assert c.samples == len(got) == c.valid + c.invalid + c.out_of_range + c.frozen
    ref = []
    for dg in dgs:
        ref += (Tss1StreamDecoder() if fmt == "tss1" else Em3000StreamDecoder()).feed_datagram(dg)

    def key(s):
        return s.roll_rad, s.pitch_rad, s.heave_m, s.status, s.raw_status

    assert [key(g.sample) for g in got] == [key(s) for s in ref]
    run = 0
    verdicts = set()
    for i, g in enumerate(got):
        s = g.sample
        att = (s.roll_rad, s.pitch_rad, s.heave_m)
        run = run + 1 if i and att == (got[i - 1].sample.roll_rad, got[i - 1].sample.pitch_rad,
                                       got[i - 1].sample.heave_m) else 1
        within = abs(s.roll_rad) <= max_angle and abs(s.pitch_rad) <= max_angle and abs(s.heave_m) <= max_heave
        want = ("INVALID" if s.status is not MruStatus.VALID else "OUT_OF_RANGE" if not within
                else "FROZEN" if run >= frozen_n else "VALID")
        assert g.verdict == want, (i, g, run)
        verdicts.add(g.verdict)
    assert verdicts == {"VALID", "INVALID", "OUT_OF_RANGE", "FROZEN"}


# ------------------------------------------------------------------ atheris (coverage guided)
@pytest.mark.skipif(importlib.util.find_spec("atheris") is None, reason="atheris is not installed")
@pytest.mark.long  # make test-long and make fuzz; the corpus regression runs in make test
def test_atheris_campaigns_1e5_runs(tmp_path):
    """One libFuzzer campaign per parser, 1e5 runs each, seed 1, in three concurrent subprocesses: each
    exits 0 having done all its runs (a violated invariant or a foreign exception would be a crash)."""
    root = Path(__file__).resolve().parents[1]
    # -rss_limit_mb: the interpreter with numpy, numba and the codecs already holds ~2.8 GB of address
    # space under some loads, above libFuzzer's 2 GB default (an OOM of the harness, not a finding)
    procs = {t: subprocess.Popen([sys.executable, "tests/fuzz_targets.py", t, "-runs=100000", "-seed=1",
                                  "-rss_limit_mb=8192", f"-artifact_prefix={tmp_path}/{t}-"], cwd=root, stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True)
             for t in ("tss1", "em3000", "modbus")}  # the issue-15 targets: test_atheris_issue15_campaigns
    try:
        outs = {t: p.communicate(timeout=240)[0] for t, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    for t, out in outs.items():
        assert procs[t].returncode == 0 and "Done 100000 runs" in out, f"{t}:\n{out[-4000:]}"


# ------------------------------------------------------------------ hypothesis (structured)
#: Near-valid TSS1 lines: the layout with wrong characters allowed at every field (G in hex, '+' or '0'
#: as a sign, a 3- or 5-digit field, '?' or blank status as TSS 335B and Seapath send, missing CR/LF).
NEAR_TSS1 = (rb"\A:[0-9A-Fa-fGg:]{2}[0-9A-Fa-f ]{4}[ \-+][ \-+0][0-9]{3,5}[UuGgHhFf? X][ \-][0-9]{4}[ ]?"
             rb"[ \-][0-9]{3,5}\r?\n?\Z")
VALID_TSS1 = rb"\A" + ft.TSS1_RE.pattern + rb"\Z"


@FAST
@given(st.from_regex(NEAR_TSS1, fullmatch=True) | st.from_regex(VALID_TSS1, fullmatch=True))
def test_hypothesis_tss1_near_valid_lines(line):
    ft.check_tss1_frame(line)


@FAST
@given(parts=st.lists(st.from_regex(VALID_TSS1, fullmatch=True) | st.from_regex(NEAR_TSS1, fullmatch=True)
                      | st.binary(max_size=30), max_size=8),
       cuts=st.lists(st.integers(0, 300), max_size=5))
def test_hypothesis_tss1_streams(parts, cuts):
    stream = b"".join(parts)
    ft.check_stream("tss1", stream, [c % (len(stream) + 1) for c in cuts])


_EM_FIELDS = st.tuples(st.sampled_from([0x00, 0x01, 0x8F, 0x90, 0x91, 0x9A, 0xA0, 0xAF, 0xB0, 0xFF]),
                       st.sampled_from([0x90, 0x90, 0x91, 0x10]),
                       *(st.sampled_from(ft.EM_INTERESTING) | st.integers(-32768, 32767) for _ in range(3)),
                       st.sampled_from([0, 35999, 36000, 65535]) | st.integers(0, 65535)).map(
    lambda f: ft.struct.pack("<BBHHHH", *f[:2], *(v & 0xFFFF for v in f[2:])))


@FAST
@given(st.binary(max_size=14) | _EM_FIELDS)
def test_hypothesis_em3000_frames(frame):
    ft.check_em3000_frame(frame)


@FAST
@given(parts=st.lists(st.binary(max_size=14) | _EM_FIELDS,
                      max_size=10),
       cuts=st.lists(st.integers(0, 200), max_size=5))
def test_hypothesis_em3000_streams(parts, cuts):
    stream = b"".join(parts)
    ft.check_stream("em3000", stream, [c % (len(stream) + 1) for c in cuts])


_BUS = None


@FAST
@given(st.lists(st.lists(st.integers(0, 0xFFFF), max_size=12) | st.just("error") | st.binary(min_size=1, max_size=24),
                min_size=3, max_size=3), st.booleans())
def test_hypothesis_modbus_blocks(items, cycle):
    global _BUS
    if _BUS is None:
        _BUS = ft.make_bus()
    ft.check_drive_read(*_BUS, items, cycle=cycle)


_ANY = (st.integers() | st.floats(allow_nan=True) | st.booleans() | st.none() | st.text(max_size=3)
        | st.integers(-(2 ** 63), 2 ** 63 - 1).map(np.int64) | st.integers(0, 2 ** 16 + 5).map(np.uint32))


@settings(max_examples=1000, deadline=None, derandomize=True)
@given(_ANY, _ANY)
def test_hypothesis_from_regs_any_objects(hi, lo):
    ft.check_from_regs(hi, lo)


# ------------------------------------------------------------------ the checks can fail
def test_checks_catch_planted_bugs(monkeypatch):
    """The invariant checks flag a decoder that raises a foreign exception, one that mis-scales a field,
    and a stream decoder that loses a frame after garbage."""
    good = encode_tss1(0.0, 0.0, 1.23, 0.01, -0.02, "F")

    def raises(b):
        raise IndexError("planted")

    monkeypatch.setattr(ft, "decode_tss1", raises)
    with pytest.raises(IndexError):
        ft.check_tss1_frame(good)
    real = ft.decode_em3000
    monkeypatch.setattr(ft, "decode_em3000", lambda b: ft.Em3000Frame(*[getattr(real(b), n) for n in (
        "status_byte", "roll_port_up_rad", "pitch_bow_up_rad")], real(b).heave_up_m * 10, real(b).heading_rad))
    with pytest.raises(AssertionError):
        ft.check_em3000_frame(encode_em3000(0.1, 0.2, 0.3, 0.4))

    class Forgetful(Em3000StreamDecoder):
        def feed_frames(self, data):
            return super().feed_frames(data)[1:]

    monkeypatch.setitem(ft._DECODERS, "em3000", (Forgetful, *ft._DECODERS["em3000"][1:]))
    with pytest.raises(AssertionError):
        ft.check_stream("em3000", b"\x01\x02" + encode_em3000(0.1, 0.2, 0.3, 0.4))
    assert from_regs(0xFFFF, 0xFFFF) == -1


# ================================================================== issue 15: control port, console, MCAP reader
CORPUS = Path(__file__).with_name("fuzz_corpus")
_NEEDS_ATHERIS = ("tss1", "em3000", "modbus")  # their targets draw with atheris.FuzzedDataProvider
_OPEN_FILES = {(target, name) for target, name, _, _ in ft.OPEN_FINDINGS.values()}


def _corpus_failures(target: str, files, open_seen: dict | None = None) -> list[tuple[str, str]]:
    """Each file through its target once: the files whose run raised, with the exception. With
    ``open_seen``, an exception that is one of the target's open findings (ft.OPEN_FINDINGS: an input
    `make fuzz` kept while it tolerated them) is counted there instead."""
    fn = ft.TARGETS[target]
    known = [(k, pred) for k, (t, _, _, pred) in ft.OPEN_FINDINGS.items() if t == target]
    out = []
    for p in files:
        try:
            fn(p.read_bytes())
        except Exception as e:  # noqa: BLE001 - any escape is a regression, reported with its file
            k = next((k for k, pred in known if pred(e)), None) if open_seen is not None else None
            if k is None:
                out.append((p.name, f"{type(e).__name__}: {e}"[:300]))
            else:
                open_seen[k] = open_seen.get(k, 0) + 1
    return out


def test_corpus_regression_every_file_once():
    """Every file of every corpus folder (the named seeds, the crash inputs, what `make fuzz` kept) goes
    through its target once, uninstrumented, and nothing unexpected escapes: the open findings'
    reproducers are left to test_open_findings_are_still_open, and a kept input that hits an open finding
    is only counted (it fails here once the finding leaves ft.OPEN_FINDINGS). The whole corpus takes a
    few seconds (bound: 30 s, loaded CI)."""
    if importlib.util.find_spec("atheris") is None:
        targets = [t for t in ft.TARGETS if t not in _NEEDS_ATHERIS]
    else:
        targets = list(ft.TARGETS)
    assert {p.name for p in CORPUS.iterdir() if p.is_dir()} == set(ft.TARGETS)
    t0 = time.perf_counter()
    fails, n, seen = {}, 0, {}
    for target in targets:
        files = sorted(p for p in (CORPUS / target).iterdir() if p.is_file() and (target, p.name) not in _OPEN_FILES)
        assert files, target
        n += len(files)
        if bad := _corpus_failures(target, files, seen):
            fails[target] = bad
    dt = time.perf_counter() - t0
    print(f"corpus: {n} files through {len(targets)} targets in {dt:.2f} s; open findings hit: {seen}")
    assert not fails, fails
    assert dt < 30.0, dt


def test_corpus_holds_the_seeds_and_the_crash_inputs():
    """The named files are those of ft.seed_corpus() (written by `tools/fuzz_all.py --write-seeds`), byte for
    byte, except the Recorder's segments (written by the real Recorder: checked by reading them back); the
    review's crash inputs are what the findings describe."""
    for target, files in ft.seed_corpus().items():
        for name, data in files.items():
            p = CORPUS / target / name
            assert p.is_file(), f"missing corpus file {p}"
            if name.startswith("seed-recorder-segment"):
                seg = ft.read_segment_bytes(p.read_bytes())
                assert [b[0] for b in seg.blocks].count("mru") == 1
                assert seg.complete is (name == "seed-recorder-segment")
            else:
                assert p.read_bytes() == data, f"{p} differs from seed_corpus() (tools/fuzz_all.py --write-seeds)"
    c = CORPUS / "control"
    assert ft.control_datagram((c / "crash-finding2-deep-brackets").read_bytes()) == b"[" * 3000
    assert ft.control_datagram((c / "crash-finding2-deep-brackets-signed").read_bytes()) == ft.control_sign(b"[" * 2048)
    body = (c / "crash-finding3-huge-integer-setpoint").read_bytes()[1:]
    assert json.loads(body)["cmd"] == "SETPOINT" and len(str(json.loads(body)["alpha_rad"])) == 400
    ws = (CORPUS / "console_ws" / "crash-finding11-deep-ws-json").read_bytes()
    msg, max_bytes, _ = ft.console_input(ws)
    assert isinstance(msg, str) and len(msg) <= max_bytes == 4096 and msg.count("[") > 2000
    for target, names in ft.CRASH_FILES.items():
        for name in names:
            assert (CORPUS / target / name).is_file() and (target, name) not in _OPEN_FILES


def _hits_open_finding(p: Path) -> bool:
    seen: dict = {}
    _corpus_failures("mcap", [p], seen)
    return bool(seen)


def test_mcap_corpus_through_open_recording(tmp_path):
    """Each MCAP corpus file (the segment it stands for, ft.mcap_case) as the one segment of a real recording
    (info.json and event log by the Recorder): open_recording gives a Recording whose columns all have one
    length per channel, or raises LogCorruptError, nothing else."""
    from helideck.io.recorder import LogCorruptError, Recorder, open_recording

    folder = tmp_path / "rec"
    with Recorder(folder, stats_s=1000.0) as r:
        r.add_channel("mru", ["roll"])
        r.record("mru", 1.0, [0.1])
    (seg,) = (folder / "telemetry").iterdir()
    fails, n_ok = [], 0
    for p in sorted((CORPUS / "mcap").iterdir()):
        if ("mcap", p.name) in _OPEN_FILES or _hits_open_finding(p):
            continue  # (the open findings' inputs: their own test)
        seg.write_bytes(ft.mcap_case(p.read_bytes())[1])  # the file the input stands for
        try:
            rec = open_recording(folder)
        except LogCorruptError:
            continue
        except Exception as e:  # noqa: BLE001
            fails.append((p.name, f"{type(e).__name__}: {e}"[:300]))
            continue
        for name, cols in rec.channels.items():
            if len({len(v) for v in cols.values()} | {len(rec.session_of[name])}) != 1:
                fails.append((p.name, f"channel {name}: columns of different lengths"))
        n_ok += 1
    assert not fails, fails
    assert n_ok >= 5, n_ok  # the Recorder's segment, its torn half, the written ones


@pytest.mark.parametrize("finding", sorted(ft.OPEN_FINDINGS))
def test_open_findings_are_still_open(finding, request):
    """Each open finding's reproducer still raises what it did (xfail, strict): a fix makes it pass, which
    fails this test until the entry leaves ft.OPEN_FINDINGS and the file is renamed ``crash-...``."""
    target, name, exc, pred = ft.OPEN_FINDINGS[finding]
    request.applymarker(pytest.mark.xfail(strict=True, raises=exc, reason=f"open finding {finding}"))
    try:
        ft.TARGETS[target]((CORPUS / target / name).read_bytes())
    except Exception as e:
        assert pred(e), e  # (an AssertionError here is not ``exc``: the xfail then fails)
        raise


#: The findings of the issue-15 targets that are fixed (docs/fuzzing.md, "Findings"): name -> (target, the
#: reproducer in the corpus, once ``open-...``). Each must now be refused by the parser's own exception.
FIXED_FINDINGS = {
    "mcap-utf8-string": ("mcap", "crash-mcap-invalid-utf8-string"),
    "mcap-deep-schema-json": ("mcap", "crash-mcap-deep-schema-json"),
    "mcap-schema-int-digits": ("mcap", "crash-mcap-schema-int-digits"),
    "mcap-schema-field-names": ("mcap", "crash-mcap-schema-field-not-a-name"),
    "mcap-unchunked-message": ("mcap", "crash-mcap-unchunked-message"),
    "console-nonfinite-number": ("console_ws", "crash-console-1e400-is-infinity"),
}


def test_open_findings_and_their_files_match():
    """Every ``open-*`` corpus file is an open finding's reproducer and every open finding has its file; the
    fixed findings' reproducers are ``crash-*`` files and no longer open."""
    on_disk = {(p.parent.name, p.name) for p in CORPUS.glob("*/open-*")}
    assert on_disk == _OPEN_FILES, (on_disk, _OPEN_FILES)
    for finding, (target, name) in FIXED_FINDINGS.items():
        assert (CORPUS / target / name).is_file() and finding not in ft.OPEN_FINDINGS, finding
        assert not (CORPUS / target / name.replace("crash-", "open-", 1)).exists(), finding


@pytest.mark.parametrize("finding", sorted(FIXED_FINDINGS))
def test_fixed_findings_are_refused_by_the_parsers_own_error(finding):
    """The reproducer of each fixed finding goes through its target without a crash, and the parser refuses it
    with its own exception: LogCorruptError from the recorder's segment reader (and open_recording's), a
    ParameterError from parse_client_message. Before the fixes: UnicodeDecodeError, RecursionError, ValueError,
    a forged block read as valid, field names that broke open_recording, and inf for 1e400."""
    from helideck.io.recorder import LogCorruptError

    target, name = FIXED_FINDINGS[finding]
    data = (CORPUS / target / name).read_bytes()
    ft.TARGETS[target](data)  # no exception: the target's invariants hold
    if target == "mcap":
        with pytest.raises(LogCorruptError):
            ft.read_segment_bytes(ft.mcap_case(data)[1])
    else:
        msg, max_bytes, allow = ft.console_input(data)
        assert not allow
        with pytest.raises(ParameterError):
            ft.parse_client_message(msg, max_bytes=max_bytes, allow_constants=allow)


@pytest.mark.parametrize("text", ['{"lease":1e400}', '{"a":-1e400}', '{"a":[1,{"b":1E+309}]}', '{"a":1.8e308}',
                                  '{"a":123456789e301}', '{"a":NaN}', '{"a":-Infinity}'])
def test_console_refuses_non_finite_numbers_without_constants(text):
    """Finding console-nonfinite-number: with allow_constants=False (the websocket) parse_client_message
    returned inf for a literal beyond the float range (1e400), against its docstring; now ParameterError, as
    for NaN and Infinity. With allow_constants (REST bodies) it gives the float, for the schema to refuse."""
    from helideck.io.console import parse_client_message

    for data in (text, text.encode()):
        with pytest.raises(ParameterError, match="UTF-8 JSON"):
            parse_client_message(data, allow_constants=False)
        assert not all(math.isfinite(x) for x in ft._floats(parse_client_message(data, allow_constants=True)))
    assert ft.check_client_message(text, allow_constants=False) is None  # the reference refuses it too


def test_console_keeps_finite_extremes_without_constants():
    """The largest and smallest finite floats, -0.0 and an underflow to 0.0 (1e-400, finite) still parse."""
    from helideck.io.console import parse_client_message

    m = parse_client_message('{"a":1.7976931348623157e308,"b":-1.7976931348623157e308,"c":5e-324,"d":-0.0,'
                             '"e":1e-400,"f":12345678901234567890}', allow_constants=False)
    assert m == {"a": 1.7976931348623157e308, "b": -1.7976931348623157e308, "c": 5e-324, "d": 0.0, "e": 0.0,
                 "f": 12345678901234567890}
    assert math.copysign(1.0, m["d"]) == -1.0


def _exchange(port, tx, dg: bytes, *, answer: bool) -> tuple[list, list, dict | None]:
    """Send one datagram to a real port over loopback, poll until it is handled, answer as the runtime's
    loop does (a refusal with the field, value and rule; the state for an accepted command), and return
    ``(messages, rejects, the client's verified answer or None)``."""
    from helideck.io.runtime import _refusal

    tx.sendto(dg, port.sock.getsockname())
    deadline = time.monotonic() + 5.0
    out, rejects = [], []
    while not (out or rejects) and time.monotonic() < deadline:
        o, r = port.poll()
        out += o
        rejects += r
        time.sleep(0.001)
    assert len(out) + len(rejects) == 1, (out, rejects)
    for addr, msg, err, echo in out:
        ans = {"ok": True, **echo}
        if msg is None:
            ans.update(_refusal(err))
        else:
            ans.update(state="IDLE", cmd=msg.cmd)
        port.reply(addr, ans)
    got = None
    try:
        data = tx.recv(70000)
        got = json.loads(ft.cm.verify(ft.CONTROL_KEY, data, max_body=ft.cm.MAX_ANSWER).decode())
    except (TimeoutError, socket.timeout):
        pass
    assert (got is not None) is answer, (dg[:60], out, rejects, got)
    return out, rejects, got


def _port_survives_the_crash_inputs(port_cls):
    port = port_cls(0, ft.CONTROL_KEY)
    c = CORPUS / "control"
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
            tx.bind(("127.0.0.1", 0))
            tx.settimeout(0.3)
            # finding 2: the 3000-byte datagram of '[' is refused unauthenticated, unparsed, unanswered
            _, rej, _ = _exchange(port, tx, ft.control_datagram((c / "crash-finding2-deep-brackets").read_bytes()),
                                  answer=False)
            assert "at most" in rej[0] and port.rejected == 1
            # ... and behind the MAC, 2048 '[' reach the parser: refused as not JSON, answered
            out, _, ans = _exchange(port, tx, ft.control_datagram(
                (c / "crash-finding2-deep-brackets-signed").read_bytes()), answer=True)
            assert out[0][1] is None and ans["ok"] is False and ans["parameter"] == "message" and port.invalid == 1
            # finding 3: the 400-digit alpha_rad is refused by name, the sid and ctr echoed
            out, _, ans = _exchange(port, tx, ft.control_datagram(
                (c / "crash-finding3-huge-integer-setpoint").read_bytes()), answer=True)
            assert ans["ok"] is False and ans["parameter"] == "alpha_rad" and "400 digits" in str(ans["value"])
            assert ans["sid"] == ft.FUZZ_AUTH["sid"] and ans["ctr"] == ft.FUZZ_AUTH["ctr"] and port.invalid == 2
            # finding 11's deep websocket message, sent to the control port: refused unauthenticated
            _exchange(port, tx, (CORPUS / "console_ws" / "crash-finding11-deep-ws-json").read_bytes(), answer=False)
            assert port.rejected == 2 and port.accepted == 0
            # still usable: a fresh signed STATUS is accepted and answered
            s = ft.cm.ClientSession(ft.CONTROL_KEY, "test:fuzz", "viewer")
            out, _, ans = _exchange(port, tx, s.message("STATUS"), answer=True)
            assert out[0][1].cmd == "STATUS" and ans["ok"] is True and ans["ctr"] == 1 and port.accepted == 1
    finally:
        port.close()


def test_crash_inputs_through_the_real_control_port():
    """The review's crash inputs over loopback UDP into a real _ControlPort (a test key, a free port):
    each is refused (unauthenticated: counted, unanswered; authentic: a signed refusal naming the field),
    nothing escapes poll(), and the port then accepts and answers a valid signed STATUS."""
    from helideck.io.runtime import _ControlPort

    _port_survives_the_crash_inputs(_ControlPort)


@pytest.mark.skipif(importlib.util.find_spec("atheris") is None, reason="atheris is not installed")
def test_atheris_issue15_campaigns(tmp_path):
    """Short libFuzzer campaigns of the control, console_ws and mcap targets from their corpus (read only:
    new inputs go to a temporary folder), concurrently, open findings tolerated (they have their own
    xfail tests): each does all its runs without a crash."""
    root = Path(__file__).resolve().parents[1]
    runs = {"control": 3000, "console_ws": 6000, "mcap": 600}
    env = dict(__import__("os").environ, HELIDECK_FUZZ_TOLERATE_OPEN="1")
    procs = {}
    for t, n in runs.items():
        (tmp_path / t).mkdir()
        procs[t] = subprocess.Popen([sys.executable, "tests/fuzz_targets.py", t, str(tmp_path / t), str(CORPUS / t),
                                     f"-runs={n}", "-seed=1", "-rss_limit_mb=8192",
                                     f"-artifact_prefix={tmp_path}/{t}-"],
                                    cwd=root, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
    try:
        outs = {t: p.communicate(timeout=240)[0] for t, p in procs.items()}
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    for t, out in outs.items():
        assert procs[t].returncode == 0 and f"Done {runs[t]} runs" in out, f"{t}:\n{out[-4000:]}"


@pytest.mark.parametrize("value, accepted", [("0.5", True), ("-1e6", True), ("1000000", True), ("1000001", False),
                                             ("1e400", False), ("true", False), ('"0.1"', False), ("9" * 400, False),
                                             ("[0.1]", False), ("null", False)])
def test_control_reference_agrees_on_setpoint_numbers(value, accepted):
    """The control target's reference and parse_body on the SETPOINT number slot (mode 2, template 0)."""
    dg = ft.control_datagram(b"\x02\x00" + value.encode())
    assert ft.check_control_datagram(dg) == ("accepted" if accepted else "invalid")


def test_issue15_checks_catch_planted_bugs(monkeypatch):
    """The new targets' checks fail on planted bugs: a control parser that lets RecursionError escape, a
    replay guard that passes replays, a verify that skips the MAC; a console parser without its bounds, one
    without the depth limit; an MCAP reader that raises struct.error on a torn tail, one that calls a torn
    segment complete; the corpus runner reports a failing file; and the UDP check fails on a port whose
    poll() raises."""
    import struct as _struct

    from helideck.io.recorder import _SegmentData
    from helideck.io.runtime import _ControlPort

    cm, c, w, m = ft.cm, CORPUS / "control", CORPUS / "console_ws", CORPUS / "mcap"
    with monkeypatch.context() as mp:  # 1. json.loads without its RecursionError handling
        mp.setattr(cm, "parse_body", lambda body: cm.validate_command(json.loads(body)))
        with pytest.raises(RecursionError):
            ft.target_control((c / "crash-finding2-deep-brackets-signed").read_bytes())
    with monkeypatch.context() as mp:  # 2. replays pass
        mp.setattr(cm.ReplayGuard, "check", lambda self, msg: None)
        with pytest.raises(AssertionError, match="replayed"):
            ft.target_control((c / "seed-status-signed").read_bytes())
    with monkeypatch.context() as mp:  # 3. the MAC is not checked
        mp.setattr(cm, "verify", lambda key, dg, max_body=cm.MAX_BODY: bytes(dg[36:]))
        with pytest.raises(AssertionError, match="not authentic"):
            ft.target_control((c / "seed-tampered-status").read_bytes())
    with monkeypatch.context() as mp:  # 4. the console's parser as a bare json.loads
        mp.setattr(ft, "parse_client_message", lambda data, **kw: json.loads(data))
        with pytest.raises(RecursionError):
            ft.target_console_ws((w / "crash-finding11-deep-ws-json").read_bytes())
    with monkeypatch.context() as mp:  # 5. no depth limit
        mp.setattr(ft, "parse_client_message", lambda data, **kw: json.loads(data))
        with pytest.raises(AssertionError, match="reference refuses"):
            ft.check_client_message(b'{"a":' + b"[" * 16 + b"]" * 16 + b"}")
    real = ft._read_segment

    def torn_raises(path):
        seg = real(path)
        if not seg.complete:
            raise _struct.error("planted: unpack requires a buffer")
        return seg

    with monkeypatch.context() as mp:  # 6. a torn tail raises a foreign exception
        mp.setattr(ft, "_read_segment", torn_raises)
        with pytest.raises(_struct.error):
            ft.target_mcap((m / "seed-recorder-segment-torn").read_bytes())
    with monkeypatch.context() as mp:  # 7. a torn segment reads as complete
        mp.setattr(ft, "_read_segment", lambda path: _SegmentData(real(path).blocks, True))
        with pytest.raises(AssertionError, match="reads as complete"):
            ft.target_mcap((m / "seed-written-lz4-cut").read_bytes())
    with monkeypatch.context() as mp:  # 8. the corpus runner reports the file that fails
        mp.setitem(ft.TARGETS, "control", lambda data: ft.target_control(data) if data[:1] != b"\x03" else 1 / 0)
        bad = _corpus_failures("control", sorted(c.iterdir()))
        assert [n for n, _ in bad] == ["seed-tampered-status"] and "ZeroDivisionError" in bad[0][1]

    class NaivePort(_ControlPort):  # 9. a port that parses before it authenticates (finding 2's bug)
        def poll(self):
            try:
                data, _ = self.sock.recvfrom(65536)
            except BlockingIOError:
                return [], []
            json.loads(data)
            return [], ["never"]

    with pytest.raises(RecursionError):
        _port_survives_the_crash_inputs(NaivePort)
