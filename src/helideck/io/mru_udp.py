"""MRU over UDP (issue 9, parts 2 and 4): the runtime's receiver, and a simulated MRU that streams a sea
state's deck motion as TSS1 or EM3000 datagrams (``helideck sim-mru``).

**Receiver** (:class:`MruReceiver`). A non-blocking UDP socket, polled once per control tick: every
pending datagram is decoded by the codecs' resynchronising stream decoders
(:mod:`helideck.io.mru_codecs`, which reject any frame that fails its checks) and every decoded sample
is classified before anything may use it:

* ``INVALID``: the MRU's own status says so (TSS1 status character, EM3000 status byte);
* ``OUT_OF_RANGE``: roll or pitch beyond ``max_angle_rad`` or heave beyond ``max_heave_m``;
* ``FROZEN``: the attitude repeats exactly for ``frozen_n`` consecutive samples (a hung sensor repeats
  its last frame; a live one moves in its last digit with its noise). Under a sample with repeats below
  that count, nothing is flagged;
* otherwise ``VALID``.

The decoding and the classification live in the transport-independent :class:`MruInput`; the serial
receiver (:class:`helideck.io.mru_serial.MruSerialReceiver`) shares them.

:meth:`MruReceiver.current` says what the controller may use now: the last VALID sample, if it is not
older (by receive time, the runtime's monotonic clock) than ``stale_s``; ``STALE`` otherwise. Neither
format carries a sequence number or a time: a duplicated datagram is an exact repeat (counted, harmless
below ``frozen_n``); a reordered one is an older attitude arriving late, one sample's glitch, which the
runtime's trackers absorb.

**Simulated MRU** (:func:`sim_mru_samples`, :func:`stream_udp`): the deck motion of a sea state
(:func:`helideck.sea.deck.sea_state_deck_motion`) through the MRU model (:func:`helideck.sea.mru.sample`:
noise, latency, dropouts), encoded and sent at the MRU's rate on the wall clock, with injected faults:
loss, duplication and reordering probabilities, and time windows where the MRU is silent, frozen or
reports an invalid status.
"""

from __future__ import annotations

import math
import socket
import time
from dataclasses import dataclass, replace

import numpy as np

from helideck.errors import ParameterError, check_positive
from helideck.io.mru_codecs import (AttitudeSample, Em3000StreamDecoder, MruStatus, Tss1StreamDecoder,
                                    encode_em3000_sample, encode_tss1_sample)

__all__ = ["MruInput", "MruReceiver", "Classified", "make_stream_decoder", "FaultPlan", "sim_mru_samples", "encode_stream", "stream_udp", "FORMATS"]

FORMATS = ("tss1", "em3000")


@dataclass(frozen=True)
class Classified:
    sample: AttitudeSample
    verdict: str  # VALID | INVALID | OUT_OF_RANGE | FROZEN
    t_rx: float


@dataclass
class _Counts:
    datagrams: int = 0  # UDP datagrams (serial: reads that returned bytes)
    samples: int = 0
    valid: int = 0
    invalid: int = 0
    out_of_range: int = 0
    frozen: int = 0
    repeats: int = 0
    rejected_bytes: int = 0
    bytes: int = 0  # bytes received
    read_errors: int = 0  # transport errors on a read (serial: the device went away)


def make_stream_decoder(fmt: str):
    """The codecs' resynchronising stream decoder for ``fmt`` (:data:`FORMATS`)."""
    if fmt not in FORMATS:
        raise ParameterError("format", fmt, "one of " + ", ".join(FORMATS))
    return Tss1StreamDecoder() if fmt == "tss1" else Em3000StreamDecoder()


class MruInput:
    """Transport-independent MRU input: decodes bytes with the codecs' stream decoders and classifies
    every sample (module docstring). Subclasses read a transport in :meth:`poll` and hand the bytes to
    :meth:`_ingest`; :class:`MruReceiver` (UDP) and :class:`helideck.io.mru_serial.MruSerialReceiver`.

    Parameters
    ----------
    fmt : {"tss1", "em3000"}
    stale_s : float
        Age [s] past which the last valid sample is no longer used (``STALE``).
    frozen_n : int
        Identical consecutive samples that make the stream ``FROZEN`` (>= 2).
    max_angle_rad, max_heave_m : float
        Plausibility limits on roll/pitch [rad] and heave [m] (``OUT_OF_RANGE`` beyond).
    """

    def __init__(self, fmt: str = "tss1", *, stale_s: float = 0.1, frozen_n: int = 10,
                 max_angle_rad: float = math.radians(45.0), max_heave_m: float = 20.0) -> None:
        if fmt not in FORMATS:
            raise ParameterError("format", fmt, "one of " + ", ".join(FORMATS))
        check_positive("stale_s", stale_s)
        if int(frozen_n) != frozen_n or frozen_n < 2:
            raise ParameterError("frozen_n", frozen_n, "an integer >= 2")
        check_positive("max_angle_rad", max_angle_rad)
        check_positive("max_heave_m", max_heave_m)
        self.fmt = fmt
        self.stale_s = float(stale_s)
        self.frozen_n = int(frozen_n)
        self.max_angle_rad = float(max_angle_rad)
        self.max_heave_m = float(max_heave_m)
        self._dec = make_stream_decoder(fmt)
        self.counts = _Counts()
        self._last_key: tuple | None = None
        self._repeat = 0
        self.last_valid: Classified | None = None
        self.last: Classified | None = None

    def _classify(self, s: AttitudeSample, t_rx: float) -> Classified:
        key = (s.roll_rad, s.pitch_rad, s.heave_m)
        if key == self._last_key:
            self._repeat += 1
            self.counts.repeats += 1
        else:
            self._repeat = 0
            self._last_key = key
        if not s.usable:
            verdict = "INVALID"
            self.counts.invalid += 1
        elif not (abs(s.roll_rad) <= self.max_angle_rad and abs(s.pitch_rad) <= self.max_angle_rad
                  and abs(s.heave_m) <= self.max_heave_m and all(map(math.isfinite, key))):
            verdict = "OUT_OF_RANGE"
            self.counts.out_of_range += 1
        elif self._repeat + 1 >= self.frozen_n:
            verdict = "FROZEN"
            self.counts.frozen += 1
        else:
            verdict = "VALID"
            self.counts.valid += 1
        return Classified(s, verdict, t_rx)

    def _ingest(self, data: bytes, now: float, *, datagram: bool) -> list[Classified]:
        """Decode ``data`` received at ``now`` (one datagram on its own, or the next chunk of a byte
        stream whose partial frame waits for the next chunk) and classify its samples."""
        self.counts.bytes += len(data)
        before = self._dec.stats.discarded_bytes
        samples = self._dec.feed_datagram(data, t_s=now) if datagram else self._dec.feed(data, t_s=now)
        out = []
        for s in samples:
            self.counts.samples += 1
            c = self._classify(s, now)
            out.append(c)
            self.last = c
            if c.verdict == "VALID":
                self.last_valid = c
        self.counts.rejected_bytes += max(0, self._dec.stats.discarded_bytes - before)
        return out

    def poll(self, now: float) -> list[Classified]:  # pragma: no cover - abstract
        """Read everything pending on the transport; the classified samples (receive time ``now``)."""
        raise NotImplementedError

    def current(self, now: float) -> tuple[str, AttitudeSample | None, float]:
        """``(status, sample, age)``: VALID with the last valid sample when it is fresh; otherwise the
        reason (STALE, or the last sample's verdict when the last sample was not valid) and no sample."""
        if self.last is not None and self.last.verdict != "VALID" and self.last.t_rx >= (self.last_valid.t_rx if self.last_valid else -math.inf):
            return self.last.verdict, None, now - self.last.t_rx
        if self.last_valid is None:
            return "STALE", None, math.inf
        age = now - self.last_valid.t_rx
        if age > self.stale_s:
            return "STALE", None, age
        return "VALID", self.last_valid.sample, age

    def close(self) -> None:  # pragma: no cover - abstract
        raise NotImplementedError

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class MruReceiver(MruInput):
    """UDP MRU input (module docstring). ``port=0`` binds an ephemeral port (see :attr:`address`);
    thresholds as :class:`MruInput`."""

    def __init__(self, fmt: str = "tss1", host: str = "127.0.0.1", port: int = 0, *, stale_s: float = 0.1,
                 frozen_n: int = 10, max_angle_rad: float = math.radians(45.0), max_heave_m: float = 20.0) -> None:
        super().__init__(fmt, stale_s=stale_s, frozen_n=frozen_n, max_angle_rad=max_angle_rad, max_heave_m=max_heave_m)
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)
            self._sock.bind((host, int(port)))
        except OSError:
            self._sock.close()
            raise
        self._sock.setblocking(False)

    @property
    def address(self) -> tuple[str, int]:
        return self._sock.getsockname()

    def poll(self, now: float) -> list[Classified]:
        """Read every pending datagram; the classified samples (receive time ``now``)."""
        out = []
        while True:
            try:
                data = self._sock.recv(65536)
            except (BlockingIOError, InterruptedError):
                break
            self.counts.datagrams += 1
            out.extend(self._ingest(data, now, datagram=True))
        return out

    def close(self) -> None:
        self._sock.close()

    def __enter__(self) -> "MruReceiver":
        return self


# ------------------------------------------------------------------------------------- simulated MRU
@dataclass(frozen=True)
class FaultPlan:
    """Faults injected into a simulated MRU stream: probabilities per datagram and time windows [s]."""

    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    silent: tuple = ()  # ((t0, t1), ...)
    frozen: tuple = ()
    invalid: tuple = ()
    seed: int = 0

    def __post_init__(self) -> None:
        for n in ("drop", "duplicate", "reorder"):
            v = getattr(self, n)
            if not (0.0 <= v <= 1.0):
                raise ParameterError(n, v, "a probability in [0, 1]")
        for n in ("silent", "frozen", "invalid"):
            for w in getattr(self, n):
                if len(w) != 2 or not w[0] <= w[1]:
                    raise ParameterError(n, w, "(t0, t1) windows with t0 <= t1")


def _inside(t: float, windows) -> bool:
    return any(a <= t < b for a, b in windows)


def sim_mru_samples(hs_m: float, tp_s: float, heading_deg: float, speed_kn: float, duration_s: float, *,
                    rate_hz: float = 50.0, seed: int = 1, gamma: float = 3.3) -> list[AttitudeSample]:
    """The samples a simulated MRU at the default helideck delivers for a sea state (the main job's deck
    and MRU models; dropouts left out)."""
    from helideck.sea.deck import HelideckLocation, SeaStateSpec, sea_state_deck_motion
    from helideck.sea.mru import MRUSpec, sample
    from helideck.io.mru_codecs import attitude_samples

    import warnings

    from helideck.sea.spectra import SeaStateWarning

    # a short stream is the start of a record long enough to hold the spectrum (as the main job does)
    full = max(float(duration_s), 20.0 * float(tp_s), 200.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", SeaStateWarning)
        rec = sea_state_deck_motion(SeaStateSpec(hs_m=hs_m, tp_s=tp_s, gamma=gamma), math.radians(heading_deg),
                                    speed_kn * 1852.0 / 3600.0, full, max(4.0 * rate_hz, 100.0), seed,
                                    location=HelideckLocation())
    motion = np.column_stack([rec.rpy_WS[:, 0], rec.rpy_WS[:, 1], rec.p_WD[:, 2], rec.rpy_WS[:, 2]])
    mru = sample(MRUSpec(seed=seed + 1000, rate_hz=rate_hz), rec.t, motion)
    return [s for s in attitude_samples(mru) if s.t_s < duration_s]


def encode_stream(samples: list[AttitudeSample], fmt: str, plan: FaultPlan = FaultPlan()) -> list[tuple[float, bytes]]:
    """``(send time, datagram)`` for the samples under the fault plan (the schedule, before sending)."""
    if fmt not in FORMATS:
        raise ParameterError("format", fmt, "one of " + ", ".join(FORMATS))
    rng = np.random.default_rng(plan.seed)
    enc = encode_tss1_sample if fmt == "tss1" else encode_em3000_sample
    out: list[tuple[float, bytes]] = []
    held: AttitudeSample | None = None
    for s in samples:
        t = s.t_s
        if _inside(t, plan.silent):
            continue
        if _inside(t, plan.frozen):
            held = held or s
            s = replace(held, t_s=t)
        else:
            held = None
        if _inside(t, plan.invalid):
            s = replace(s, status=MruStatus.INVALID)
        if rng.random() < plan.drop:
            continue
        frame = enc(s, saturate=True)
        out.append((t, frame))
        if rng.random() < plan.duplicate:
            out.append((t, frame))
        if len(out) >= 2 and rng.random() < plan.reorder:
            # the later frame goes out first (at the earlier slot): send times stay increasing
            out[-2], out[-1] = (out[-2][0], out[-1][1]), (out[-1][0], out[-2][1])
    return out


def _loopback(host: str) -> bool:
    import ipaddress

    try:
        return host == "localhost" or ipaddress.ip_address(host).is_loopback
    except ValueError:
        return False


def stream_udp(schedule: list[tuple[float, bytes]], host: str, port: int, *, realtime: bool = True,
               t0: float | None = None, stop=None) -> int:
    """Send the datagrams of a schedule to ``host:port`` at their times (monotonic clock); returns the
    number sent. ``stop()`` returning True ends the stream early."""
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    if _loopback(host):  # a sender bound to loopback: no port of it is open on the other interfaces
        sock.bind(("127.0.0.1", 0))
    n = 0
    start = time.monotonic() if t0 is None else t0
    base = schedule[0][0] if schedule else 0.0
    try:
        for t, data in schedule:
            if stop is not None and stop():
                break
            if realtime:
                delay = start + (t - base) - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            sock.sendto(data, (host, int(port)))
            n += 1
    finally:
        sock.close()
    return n
