"""MRU over serial (helideck.io.mru_serial) on a pseudo-terminal pair: the simulated MRU's TSS1 and
EM3000 byte streams, with garbage between frames and frames split across writes, read by the serial
receiver; and the URL factory ``open_mru``.

References: the emitted samples themselves (every one must come back within the codec's resolution,
0.01 deg and 1 cm, nothing more), the fault plan's frozen window and the receiver's stale time.
"""

from __future__ import annotations

import math
import os
import time
import tty

import numpy as np
import pytest

from helideck.errors import ParameterError
from helideck.io.mru_codecs import AttitudeSample, encode_em3000_sample, encode_tss1_sample
from helideck.io.mru_serial import MruSerialReceiver, open_mru
from helideck.io.mru_udp import FaultPlan, MruReceiver, encode_stream, sim_mru_samples

SEA = dict(hs_m=3.25, tp_s=9.7, heading_deg=135.0, speed_kn=10.0)
RES_ANGLE = math.radians(0.01) * 1.4  # the codecs' round-trip bound (test_mru_codecs)
RES_HEAVE = 0.005 + 1e-9  # cm on the wire: half a count


@pytest.fixture(scope="module")
def samples():
    return sim_mru_samples(**SEA, duration_s=6.0, rate_hz=50.0, seed=5)


@pytest.fixture
def pty_pair():
    master, slave = os.openpty()
    tty.setraw(slave)  # raw before any byte arrives (pyserial sets it again when it opens the port)
    yield master, os.ttyname(slave)
    os.close(master)
    os.close(slave)


def _write_and_poll(master, rx, chunks):
    """Write each (t, bytes) chunk to the pty master, then poll the receiver at t until it has read every
    byte written so far: the decoder sees each chunk separately (frames split across reads)."""
    got = []
    total = rx.counts.bytes
    for t, chunk in chunks:
        os.write(master, chunk)
        total += len(chunk)
        deadline = time.monotonic() + 2.0
        while rx.counts.bytes < total and time.monotonic() < deadline:
            got.extend(rx.poll(t))
        assert rx.counts.bytes == total, "the pty did not deliver the bytes"
    return got


def _chunked(schedule, rng, *, garbage: bool):
    """The schedule as a byte stream cut at random places (1-40 bytes a write), garbage between frames.

    Garbage: random bytes, or the first part of a real frame (a truncated frame, as after a line glitch).
    """
    out = []
    for t, frame in schedule:
        data = b""
        if garbage and rng.random() < 0.5:
            if rng.random() < 0.5:
                data += rng.bytes(int(rng.integers(1, 30)))
            else:
                data += frame[: int(rng.integers(1, len(frame)))]
        data += frame
        while data:
            k = int(rng.integers(1, 41))
            out.append((t, data[:k]))
            data = data[k:]
    return out


def _check_every_frame_back(got, samples):
    assert len(got) == len(samples)
    assert all(c.verdict == "VALID" for c in got)
    for key, tol in (("roll_rad", RES_ANGLE), ("pitch_rad", RES_ANGLE), ("heave_m", RES_HEAVE)):
        err = np.abs(np.array([getattr(c.sample, key) for c in got]) - np.array([getattr(s, key) for s in samples]))
        assert err.max() <= tol, key
    # the receive time is the poll time of the chunk that completed the frame: never before the emission
    assert np.all(np.array([c.t_rx for c in got]) >= np.array([s.t_s for s in samples]) - 1e-12)


@pytest.mark.parametrize("fmt", ["tss1", "em3000"])
def test_stream_with_garbage_and_split_frames(samples, pty_pair, fmt):
    master, path = pty_pair
    rng = np.random.default_rng(11 if fmt == "tss1" else 12)
    sched = encode_stream(samples, fmt)
    with MruSerialReceiver(path, fmt, baudrate=19200) as rx:
        got = _write_and_poll(master, rx, _chunked(sched, rng, garbage=True))
        _check_every_frame_back(got, samples)
        assert rx.counts.rejected_bytes > 0 and rx.counts.datagrams > len(samples)
        assert rx.current(samples[-1].t_s)[0] == "VALID"


@pytest.mark.parametrize("fmt", ["tss1", "em3000"])
def test_garbage_never_comes_out_valid(pty_pair, fmt):
    """Garbage only (seeded): nothing VALID; an out-of-range frame inside garbage is decoded and
    classified OUT_OF_RANGE.

    TSS1: random bytes and truncated frames (the layout check covers every byte, CR LF included).
    EM3000: random bytes only. It has no checksum: random bytes pass its field checks with probability
    ~2.5e-6 per byte (docs/mru.md; 0.03 false frames expected in these ~12 kB), and a frame cut short
    and completed by random bytes passes with a chance of order 1e-2 (a random heading is in range half
    the time): that is the format's limit, not the receiver's. A truncated frame followed by a real one
    is always rejected (the real header's 0x90 bytes put the field they land in out of range), which
    the stream test covers.
    """
    master, path = pty_pair
    rng = np.random.default_rng(21)
    enc = encode_tss1_sample if fmt == "tss1" else encode_em3000_sample
    frame = enc(AttitudeSample(0.0, math.radians(1.0), 0.0, 0.5, 0.0))
    junk = []
    for k in range(600):
        junk.append((0.001 * k, rng.bytes(int(rng.integers(1, 40)))))
        if fmt == "tss1":
            junk.append((0.001 * k, frame[: int(rng.integers(1, len(frame)))]))  # never completed
    with MruSerialReceiver(path, fmt, max_angle_rad=math.radians(30.0)) as rx:
        got = _write_and_poll(master, rx, junk)
        assert not any(c.verdict == "VALID" for c in got)
        assert rx.current(1.0)[0] == "STALE"
        assert rx.counts.rejected_bytes > 0.9 * rx.counts.bytes
        far = enc(AttitudeSample(0.0, math.radians(35.0), 0.0, 0.0, 0.0), saturate=True)
        got = _write_and_poll(master, rx, [(1.0, b"\x00\x01" + far)])
        assert [c.verdict for c in got] == ["OUT_OF_RANGE"]
        assert rx.current(1.0)[0] == "OUT_OF_RANGE"


@pytest.mark.parametrize("fmt", ["tss1", "em3000"])
def test_frozen_stream_turns_frozen_and_silence_turns_stale(samples, pty_pair, fmt):
    master, path = pty_pair
    rng = np.random.default_rng(3)
    sched = encode_stream(samples, fmt, FaultPlan(frozen=((2.0, 4.0),)))
    with MruSerialReceiver(path, fmt, frozen_n=10, stale_s=0.1) as rx:
        got = _write_and_poll(master, rx, _chunked(sched, rng, garbage=False))
        assert len(got) == len(sched)
        t = np.array([c.t_rx for c in got])
        v = np.array([c.verdict for c in got])
        fz = (t >= 2.0) & (t < 4.0)
        # FROZEN once the identical samples span stale_s (the 6th at 50 Hz), before frozen_n's 10th
        assert np.all(v[fz][:5] == "VALID") and np.all(v[fz][5:] == "FROZEN") and fz.sum() > 20, v[fz][:12]
        assert np.all(v[~fz] == "VALID")
        last = sched[-1][0]
        assert rx.current(last + 0.05)[0] == "VALID"
        # silence: nothing more arrives; past stale_s the input is STALE
        assert rx.poll(last + 0.2) == []
        status, sample, age = rx.current(last + 0.2)
        assert status == "STALE" and sample is None and age == pytest.approx(0.2)
        # and the frozen window, queried while it lasted, read FROZEN
    with MruSerialReceiver(path, fmt, frozen_n=10) as rx2:
        _write_and_poll(master, rx2, [(t, d) for t, d in sched if t < 3.0])
        assert rx2.current(3.0)[0] == "FROZEN"


def test_closed_device_reads_as_no_data(samples):
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)
    rx = MruSerialReceiver(path, "tss1")
    _write_and_poll(master, rx, encode_stream(samples[:5], "tss1"))
    assert rx.current(samples[4].t_s)[0] == "VALID"
    os.close(master)  # the device goes away (a USB adapter unplugged)
    os.close(slave)
    assert rx.poll(10.0) == []
    assert rx.current(10.0)[0] == "STALE"
    rx.close()


def test_open_mru_urls(pty_pair):
    master, path = pty_pair
    with open_mru(f"serial://{path}?baud=9600", "em3000", stale_s=0.2) as rx:
        assert isinstance(rx, MruSerialReceiver) and rx.baudrate == 9600 and rx.fmt == "em3000" and rx.stale_s == 0.2
        got = _write_and_poll(master, rx, [(0.0, encode_em3000_sample(AttitudeSample(0.0, 0.01, 0.02, 0.3, 0.0)))])
        assert len(got) == 1 and got[0].sample.heave_m == pytest.approx(0.3, abs=RES_HEAVE)
    with open_mru(f"serial:{path}", "tss1") as rx:
        assert isinstance(rx, MruSerialReceiver) and rx.baudrate == 19200 and rx.port == path
    with open_mru("udp://127.0.0.1:0", "tss1", frozen_n=4) as rx:
        assert isinstance(rx, MruReceiver) and rx.frozen_n == 4 and rx.address[0] == "127.0.0.1"


@pytest.mark.parametrize("url", ["tcp://127.0.0.1:5000", "udp://127.0.0.1", "udp://127.0.0.1:70000", "udp://h:5/x",
                                 "serial:", "serial://host/dev/ttyS0", "serial:/dev/ttyS0?speed=9600",
                                 "serial:/dev/ttyS0?baud=fast", "serial:/dev/ttyS0?baud=0", "/dev/ttyS0", "",
                                 "udp://no-such-host.invalid:5000"])
def test_open_mru_bad_url_names_it(url):
    with pytest.raises(ParameterError) as e:
        open_mru(url, "tss1")
    assert e.value.name == "url" and e.value.value == url


def test_bad_port_baud_and_format():
    with pytest.raises(ParameterError, match="port"):
        MruSerialReceiver("/dev/does-not-exist-helideck", "tss1")
    with pytest.raises(ParameterError, match="baudrate"):
        MruSerialReceiver("/dev/null", "tss1", baudrate=0)
    with pytest.raises(ParameterError, match="format"):
        open_mru("serial:/dev/null", "nmea")
    with pytest.raises(ParameterError, match="baudrate"):
        open_mru("serial:/dev/null?baud=9600", "tss1", baudrate=19200)
