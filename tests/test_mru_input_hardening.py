"""MRU input hardening (REFERENCES.md section 8, rows A3-A5; IEC 61508 out-of-range monitoring): source
pinning and bounded reads in the UDP receiver, bounded reads in the serial receiver, the rate-of-change
plausibility check of the transport-independent classifier, and the lockstep ScheduledMru.

References: the limits themselves (a step of 1 m in 20 ms is 50 m/s against a 15 m/s limit; 20 deg in
20 ms is 1000 deg/s against 60 deg/s), the shipped "default" scenario's MRU stream under the fault plan
of row A5, and a real loopback receiver for the lockstep MRU.
"""

from __future__ import annotations

import math
import os
import socket
import time
import tty
from dataclasses import replace

import numpy as np
import pytest

from helideck.errors import ParameterError
from helideck.io.mru_codecs import AttitudeSample, encode_em3000_sample, encode_tss1_sample
from helideck.io.mru_udp import FaultPlan, MruReceiver, ScheduledMru, encode_stream, sim_mru_samples

DEG = math.pi / 180.0
PLAN_A5 = dict(drop=0.15, duplicate=0.1, reorder=0.1)


@pytest.fixture(scope="module")
def default_samples():
    from helideck.io.runtime import scenario_mru_samples
    from helideck.studies.scenario import load_shipped_scenario

    return scenario_mru_samples(load_shipped_scenario("default"), 60.0)[0]


def _udp(bind="127.0.0.1"):
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind((bind, 0))
    return s


def _drain(rx, total, now=0.0, timeout_s=3.0):
    """Poll ``rx`` until it has read ``total`` datagrams (accepted or rejected); the samples."""
    got = []
    deadline = time.monotonic() + timeout_s
    while rx.counts.datagrams + rx.counts.rejected_source < total and time.monotonic() < deadline:
        got += rx.poll(now)
    return got


def _frame(roll_deg=0.0, pitch_deg=0.0, heave_m=0.0):
    return encode_tss1_sample(AttitudeSample(0.0, roll_deg * DEG, pitch_deg * DEG, heave_m))


# ----------------------------------------------------------------------------------- source pinning
def test_pinned_source_discards_a_spoofed_sender_unpinned_accepts_it():
    good, spoof = _udp(), _udp()
    try:
        src = good.getsockname()
        for pinned in (True, False):
            with MruReceiver("tss1", source=src if pinned else None) as rx:
                for k in range(40):  # interleaved: the spoofer's frames are valid TSS1 at 10 deg
                    spoof.sendto(_frame(roll_deg=10.0), rx.address)
                    good.sendto(_frame(roll_deg=0.01 * k), rx.address)
                got = _drain(rx, 80)
                rolls = [round(c.sample.roll_rad / DEG, 2) for c in got]
                if pinned:
                    assert rx.counts.rejected_source == 40 and rx.counts.datagrams == 40
                    assert rolls == [round(0.01 * k, 2) for k in range(40)]  # only the MRU's, in order
                    assert rx.counts.bytes == 40 * len(_frame())  # the spoofed bytes never reached the decoder
                else:
                    assert rx.counts.rejected_source == 0 and rx.counts.datagrams == 80
                    assert rolls.count(10.0) == 40
    finally:
        good.close()
        spoof.close()


def test_pinned_host_with_any_port_and_another_host():
    """``(host, None)`` accepts any port of that host; a sender on another loopback address is rejected."""
    try:
        other = _udp("127.0.0.2")
    except OSError:  # pragma: no cover - a loopback without 127.0.0.0/8
        pytest.skip("127.0.0.2 cannot be bound here")
    a, b = _udp(), _udp()
    try:
        with MruReceiver("tss1", source=("localhost", None)) as rx:  # a name, resolved once
            assert rx.source == ("127.0.0.1", None)
            for s in (a, b, other):
                s.sendto(_frame(), rx.address)
            _drain(rx, 3)
            assert rx.counts.datagrams == 2 and rx.counts.rejected_source == 1
    finally:
        for s in (a, b, other):
            s.close()


@pytest.mark.parametrize("kw,name", [
    (dict(source=("127.0.0.1", 0)), "source"), (dict(source=("127.0.0.1", 70000)), "source"),
    (dict(source="127.0.0.1:5601"), "source"), (dict(source=("no-such-host.invalid", None)), "source"),
    (dict(source=("127.0.0.1", True)), "source"),
    (dict(max_per_poll=0), "max_per_poll"), (dict(max_per_poll=2.5), "max_per_poll"),
    (dict(max_per_poll=True), "max_per_poll"),
    (dict(max_rate_rad_s=0.0), "max_rate_rad_s"), (dict(max_rate_rad_s=-1.0), "max_rate_rad_s"),
    (dict(max_rate_rad_s=math.nan), "max_rate_rad_s"), (dict(max_heave_rate_m_s=0.0), "max_heave_rate_m_s"),
    (dict(nominal_period_s=0.0), "nominal_period_s"), (dict(nominal_period_s=math.inf), "nominal_period_s"),
])
def test_bad_hardening_parameters_are_named(kw, name):
    with pytest.raises(ParameterError) as e:
        MruReceiver("tss1", **kw).close()
    assert e.value.name == name


# ----------------------------------------------------------------------------------- bounded reads
def test_max_per_poll_bounds_each_poll_and_loses_nothing():
    tx = _udp()
    try:
        with MruReceiver("tss1", max_per_poll=7) as rx:
            for k in range(100):
                tx.sendto(_frame(roll_deg=0.01 * k), rx.address)
            time.sleep(0.2)  # all 100 in the socket buffer before the first poll
            sizes, got = [], []
            for i in range(40):
                out = rx.poll(0.02 * i)
                sizes.append(len(out))
                got += out
            assert max(sizes) == 7 and sizes[:15] == [7] * 14 + [2]  # the rest waited for later polls
            assert [round(c.sample.roll_rad / DEG, 2) for c in got] == [round(0.01 * k, 2) for k in range(100)]
            assert rx.counts.poll_limited == 14 and rx.counts.datagrams == 100
    finally:
        tx.close()


def test_flooding_spoofer_cannot_hold_the_poll():
    """Rejected datagrams count towards the bound: a flood costs each poll at most max_per_poll reads,
    and the MRU's datagram behind it still arrives on a later poll."""
    good, spoof = _udp(), _udp()
    try:
        with MruReceiver("tss1", source=good.getsockname(), max_per_poll=16) as rx:
            for _ in range(100):
                spoof.sendto(_frame(roll_deg=5.0), rx.address)
            good.sendto(_frame(roll_deg=1.0), rx.address)
            time.sleep(0.2)
            reads = []
            got = []
            for i in range(30):
                before = rx.counts.rejected_source + rx.counts.datagrams
                got += rx.poll(0.01 * i)
                reads.append(rx.counts.rejected_source + rx.counts.datagrams - before)
            assert max(reads) == 16 and rx.counts.rejected_source == 100 and rx.counts.poll_limited == 6
            assert [round(c.sample.roll_rad / DEG, 2) for c in got] == [1.0]
    finally:
        good.close()
        spoof.close()


@pytest.fixture
def pty_pair():
    master, slave = os.openpty()
    tty.setraw(slave)
    yield master, os.ttyname(slave)
    os.close(master)
    os.close(slave)


def test_serial_max_bytes_per_poll(pty_pair):
    from helideck.io.mru_serial import MruSerialReceiver

    master, path = pty_pair
    frames = b"".join(_frame(roll_deg=0.01 * k) for k in range(60))  # 60 x 27 bytes
    with MruSerialReceiver(path, "tss1", max_bytes_per_poll=100) as rx:
        os.write(master, frames)
        time.sleep(0.2)
        steps, got = [], []
        deadline = time.monotonic() + 3.0
        while rx.counts.bytes < len(frames) and time.monotonic() < deadline:
            b0 = rx.counts.bytes
            got += rx.poll(0.0)
            steps.append(rx.counts.bytes - b0)
        assert rx.counts.bytes == len(frames) and max(steps) <= 100 and rx.counts.poll_limited >= 10
        assert [round(c.sample.roll_rad / DEG, 2) for c in got] == [round(0.01 * k, 2) for k in range(60)]
    with pytest.raises(ParameterError) as e:
        MruSerialReceiver(path, "tss1", max_bytes_per_poll=0)
    assert e.value.name == "max_bytes_per_poll"


# ----------------------------------------------------------------------------------- rate of change
def _lockstep(values, dt=0.02, t0=0.0, **kw):
    """A ScheduledMru over (roll_deg, pitch_deg, heave_m) samples ``dt`` apart; every one polled at its time."""
    sched = [(t0 + k * dt, _frame(*v)) for k, v in enumerate(values)]
    m = ScheduledMru(sched, "tss1", t0=t0, **kw)
    return m, [c for t, _ in sched for c in m.poll(t)]


@pytest.mark.parametrize("nominal", [None, 0.02])
def test_heave_jump_in_one_period_rejected_same_change_over_1s_accepted(nominal):
    calm = [(0.0, 0.0, 0.01 * (k % 3)) for k in range(20)]
    m, got = _lockstep(calm + [(0.0, 0.0, 1.0)] + calm, nominal_period_s=nominal)
    v = [c.verdict for c in got]
    assert v[20] == "OUT_OF_RANGE" and v.count("OUT_OF_RANGE") == 1 and v.count("VALID") == 40
    assert m.counts.rate_rejects == 1 and m.counts.out_of_range == 1
    # the rejected sample never became the controller's: the last valid one stays in use while fresh, and
    # once it is stale_s old current() says why (OUT_OF_RANGE, not STALE)
    m2, got2 = _lockstep(calm + [(0.0, 0.0, 1.0)], nominal_period_s=nominal)
    t_last = got2[-1].t_rx
    st_, smp, _ = m2.current(t_last)
    assert st_ == "VALID" and smp is m2.last_valid.sample and smp.heave_m == pytest.approx(0.01)
    assert m2.current(m2.last_valid.t_rx + m2.stale_s + 1e-6)[:2] == ("OUT_OF_RANGE", None)
    # the same 1 m over 1 s: as a ramp (1 m/s) ...
    ramp = calm + [(0.0, 0.0, 0.02 * k) for k in range(1, 51)]
    m3, got3 = _lockstep(ramp, nominal_period_s=nominal)
    assert all(c.verdict == "VALID" for c in got3) and m3.counts.rate_rejects == 0
    # ... or as one step after 1 s without samples (the allowed change grows with the gap)
    sched = [(0.02 * k, _frame(0.0, 0.0, 0.0)) for k in range(20)] + [(0.38 + 1.0, _frame(0.0, 0.0, 1.0))]
    m4 = ScheduledMru(sched, nominal_period_s=nominal)
    got4 = [c for t, _ in sched for c in m4.poll(t)]
    assert got4[-1].verdict == "VALID" and m4.counts.rate_rejects == 0


@pytest.mark.parametrize("axis", [0, 1])
def test_20_deg_roll_or_pitch_jump_rejected_and_never_locks_out(axis):
    base = [(0.0, 0.0, 0.0)] * 5 + [(0.02 * k, 0.01 * k, 0.0) for k in range(10)]
    jump = [tuple(20.0 if i == axis else 0.0 for i in range(2)) + (0.0,)]
    m, got = _lockstep(base + jump + base[-1:] * 3)
    assert got[15].verdict == "OUT_OF_RANGE" and m.counts.rate_rejects == 1
    assert [c.verdict for c in got[16:]] == ["VALID"] * 3
    # a step that stays (a real one, e.g. after a re-alignment) is accepted once 20 deg / 60 deg/s has passed
    step = [tuple(20.0 + 0.01 * (k % 3) if i == axis else 0.0 for i in range(2)) + (0.0,) for k in range(40)]
    m, got = _lockstep(base + step)  # the MRU's last digit moves: not frozen
    t_first = next(c.t_rx for c in got[15:] if c.verdict == "VALID")
    t_step = got[15].t_rx
    assert 20.0 / 60.0 - 0.05 <= t_first - t_step <= 20.0 / 60.0 + 0.04  # (from the last two valid ones)
    assert all(c.verdict == "VALID" for c in got if c.t_rx > t_first)


def test_samples_read_in_one_poll_are_not_an_instant_jump():
    """Several samples read in one poll share a receive time (dt = 0): the period floor (nominal, or
    estimated from the stream's spacing) keeps one period's motion acceptable, and a 1 m jump is not."""
    for nominal in (None, 0.02):
        sched = [(0.02 * k, _frame(0.05 * k, 0.0, 0.03 * k)) for k in range(20)]  # 2.5 deg/s, 1.5 m/s
        m = ScheduledMru(sched, nominal_period_s=nominal)
        for t, _ in sched:
            m.poll(t)
        # three more, and a 1 m jump, all read at once in one late poll
        t_late = 0.02 * 23
        more = [(0.02 * k, _frame(0.05 * k, 0.0, 0.03 * k)) for k in range(20, 23)] + [(t_late, _frame(0.05 * 22, 0.0, 1.66))]
        m2 = ScheduledMru(sched + more, nominal_period_s=nominal)
        for t, _ in sched:
            m2.poll(t)
        got = m2.poll(t_late)
        assert [c.verdict for c in got] == ["VALID"] * 3 + ["OUT_OF_RANGE"], nominal
        assert m.counts.rate_rejects == 0 and m2.counts.rate_rejects == 1
        assert m2.rate_period_s() == pytest.approx(0.02)


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_row_a5_faulty_stream_of_the_default_scenario_gives_no_rate_rejects(default_samples, seed):
    """Loss, duplication and reordering (row A5) of the shipped default scenario's 60 s MRU stream: the
    rate check never trips, read every datagram at its time, at the runtime's 200 Hz and in 0.1 s polls
    (five samples a poll)."""
    for fmt in ("tss1", "em3000"):
        sched = encode_stream(default_samples, fmt, FaultPlan(**PLAN_A5, seed=seed))
        m = ScheduledMru(sched, fmt, t0=sched[0][0])
        assert all(c.verdict == "VALID" for t, _ in sched for c in m.poll(t))
        assert m.counts.rate_rejects == 0 and m.counts.samples == len(sched)
        for tick in (0.005, 0.1):
            m = ScheduledMru(sched, fmt, t0=sched[0][0])
            for t in np.arange(sched[0][0], sched[-1][0] + 2 * tick, tick):
                m.poll(t)
            assert m.pending == 0 and m.counts.rate_rejects == 0 and m.counts.valid == len(sched), (fmt, tick)


def test_row_a5_faulty_stream_over_real_udp_gives_no_rate_rejects(default_samples):
    sched = encode_stream([s for s in default_samples if s.t_s < 20.0], "tss1", FaultPlan(**PLAN_A5, seed=4))
    tx = _udp()
    try:
        with MruReceiver("tss1", source=tx.getsockname()) as rx:
            got = _send_each_and_poll(rx, tx, sched)
    finally:
        tx.close()
    assert len(got) == len(sched) and all(c.verdict == "VALID" for c in got) and rx.counts.rate_rejects == 0


@pytest.mark.parametrize("stream", ["sim-mru", "lab-prototype"])
def test_faster_streams_reject_only_frames_sent_before_they_were_measured(stream):
    """Streams whose roll rate comes within 1.6x of the limit (``sim_mru_samples`` at SS5 beam-on, 35 deg/s;
    the lab prototype's Froude-scaled 38 deg/s): plain duplication and reordering, and loss with
    duplication, give no rate reject; with loss and reordering together the only rejects are frames that
    encode_stream's reordering sends at the slot before a run of lost ones, 2 or more periods before
    the MRU measured them (a sample from the future, rightly implausible)."""
    if stream == "sim-mru":
        smp = sim_mru_samples(3.25, 9.7, 135.0, 10.0, 60.0, seed=3)
    else:
        from helideck.io.runtime import scenario_mru_samples
        from helideck.studies.scenario import load_shipped_scenario

        smp = scenario_mru_samples(load_shipped_scenario("lab-prototype"), 120.0)[0]

    def key(s):  # a sample as the wire carries it
        return encode_tss1_sample(s, saturate=True)

    measured: dict = {}
    for s in smp:
        measured.setdefault(key(s), []).append(s.t_s)
    for plan in (dict(duplicate=0.1, reorder=0.1), dict(drop=0.15, duplicate=0.1), PLAN_A5):
        for seed in (1, 2, 3):
            sched = encode_stream(smp, "tss1", FaultPlan(**plan, seed=seed))
            m = ScheduledMru(sched, t0=0.0)
            got = [c for t in np.arange(0.0, sched[-1][0] + 0.01, 0.005) for c in m.poll(t)]
            bad = [c for c in got if c.verdict != "VALID"]
            assert m.counts.rate_rejects == len(bad) and m.pending == 0
            if "drop" not in plan or "reorder" not in plan:
                assert not bad, (plan, seed)
            for c in bad:  # sent (t_rx = its send time here) >= 2 periods before it was measured
                assert max(measured[key(c.sample)]) - c.t_rx >= 0.04 - 1e-9, (plan, seed, c)
            assert len(bad) <= 0.002 * len(got)


# ----------------------------------------------------------------------------------- lockstep MRU
def _send_each_and_poll(rx, tx, sched):
    """Send each datagram of the schedule, then poll at its send time until the receiver has read it."""
    got = []
    for k, (t, data) in enumerate(sched):
        tx.sendto(data, rx.address)
        deadline = time.monotonic() + 2.0
        while rx.counts.datagrams < k + 1 and time.monotonic() < deadline:
            got += rx.poll(t)
        assert rx.counts.datagrams == k + 1
    return got


def _faulty_schedule(samples, fmt):
    """The A5 plan with frozen and invalid windows, plus a 20 deg roll glitch, a 1 m heave glitch (each
    a datagram inserted next to a normal one), an out-of-range frame and garbage datagrams: every
    verdict occurs, two of them by the rate check."""
    enc = encode_tss1_sample if fmt == "tss1" else encode_em3000_sample
    sched = encode_stream(samples, fmt, FaultPlan(**PLAN_A5, frozen=((4.0, 5.0),), invalid=((7.0, 7.5),), seed=9))
    at = {s.t_s: s for s in samples}

    def insert_after(t_min, make):
        i = next(k for k, (t, _) in enumerate(sched) if t >= t_min)
        sched.insert(i + 1, (sched[i][0], make(at[sched[i][0]])))

    insert_after(3.0, lambda s: enc(replace(s, roll_rad=s.roll_rad + 20 * DEG)))
    insert_after(8.4, lambda s: enc(replace(s, heave_m=s.heave_m + 1.0)))
    insert_after(10.0, lambda s: enc(replace(s, roll_rad=80 * DEG)))
    rng = np.random.default_rng(5)
    for t_min in (2.0, 6.0, 14.0):
        insert_after(t_min, lambda s: rng.bytes(30))
    return sched


@pytest.mark.parametrize("fmt", ["tss1", "em3000"])
def test_scheduled_mru_classifies_as_a_loopback_receiver_and_is_deterministic(default_samples, fmt):
    sched = _faulty_schedule([s for s in default_samples if s.t_s < 20.0], fmt)
    tx = _udp()
    try:
        with MruReceiver(fmt, stale_s=0.1) as rx:
            udp = _send_each_and_poll(rx, tx, sched)
            udp_current = rx.current(sched[-1][0] + 0.05)
    finally:
        tx.close()
    lock = ScheduledMru(sched, fmt, t0=sched[0][0], stale_s=0.1)
    got = [c for t, _ in sched for c in lock.poll(t)]

    def key(c):
        s = c.sample
        return c.verdict, c.t_rx, s.roll_rad, s.pitch_rad, s.heave_m, s.status

    assert [key(c) for c in got] == [key(c) for c in udp]
    assert {c.verdict for c in got} == {"VALID", "INVALID", "OUT_OF_RANGE", "FROZEN"}
    assert lock.counts.rate_rejects == rx.counts.rate_rejects == 2
    assert lock.counts == rx.counts
    assert lock.current(sched[-1][0] + 0.05) == udp_current
    # deterministic: the same schedule on the same virtual clock gives the same samples, here at 200 Hz
    runs = []
    for _ in range(2):
        m = ScheduledMru(sched, fmt, t0=10.0)
        runs.append([(key(c), m.current(t)[0]) for t in np.arange(10.0, 31.0, 0.005) for c in m.poll(t)])
    assert runs[0] == runs[1] and len(runs[0]) == len(got)


def test_scheduled_mru_virtual_clock_and_bound():
    sched = [(5.0 + 0.02 * k, _frame(roll_deg=0.01 * k)) for k in range(100)]
    m = ScheduledMru(sched, t0=1.0, max_per_poll=10)
    assert m.poll(0.999) == [] and m.address == ("lockstep", 0)
    assert [round(c.sample.roll_rad / DEG, 2) for c in m.poll(1.0 + 0.02 * 2)] == [0.0, 0.01, 0.02]  # due: t0 + (t - t_first)
    sizes = [len(m.poll(100.0)) for _ in range(12)]
    assert sizes == [10] * 9 + [7, 0, 0] and m.counts.poll_limited == 9
    assert m.counts.datagrams == 100 and m.pending == 0
    m.close()
    with pytest.raises(ParameterError) as e:
        ScheduledMru([(1.0, b"x"), (0.5, b"y")])
    assert e.value.name == "schedule"
    with pytest.raises(ParameterError) as e:
        ScheduledMru([(1.0, "not bytes")])
    assert e.value.name == "schedule"
    with pytest.raises(ParameterError) as e:
        ScheduledMru(sched, max_per_poll=0)
    assert e.value.name == "max_per_poll"


@pytest.mark.parametrize("fmt, status", [("tss1", "f"), ("tss1", "H"), ("em3000", 0x9A), ("em3000", 0xA3)])
def test_one_invalid_sample_increments_the_invalid_count_and_is_never_used(fmt, status):
    """A3: one sample with a not-usable status (TSS1 lower-case 'f' DEGRADED, 'H' not aligned; EM3000
    0x9A INVALID, 0xA3 SENSOR_ERROR) among valid ones: ``counts.invalid`` goes up by exactly one, the
    sample is classified INVALID and the input says so at once (the device itself reports its data bad:
    the runtime holds, row A3), with no sample to use; the next valid sample is VALID again."""
    from helideck.io.mru_codecs import MruStatus

    enc = encode_tss1_sample if fmt == "tss1" else encode_em3000_sample
    raw = {"tss1": {"f": MruStatus.DEGRADED, "H": MruStatus.INVALID},
           "em3000": {0x9A: MruStatus.INVALID, 0xA3: MruStatus.SENSOR_ERROR}}[fmt][status]
    good = [AttitudeSample(0.0, 0.001 * k, 0.0, 0.0, yaw_rad=0.0) for k in range(6)]
    bad = AttitudeSample(0.0, 0.0035, 0.0, 0.0, yaw_rad=0.0, status=raw)
    kw = {"status": status} if fmt == "tss1" else {"status_byte": status}
    frames = [enc(s) for s in good[:3]] + [enc(bad, **kw)] + [enc(s) for s in good[3:]]
    m = ScheduledMru([(0.02 * k, f) for k, f in enumerate(frames)], fmt, t0=0.0)
    seen = []
    for k in range(len(frames)):
        seen += [c.verdict for c in m.poll(0.02 * k)]
        verdict, sample, _ = m.current(0.02 * k)
        assert verdict == ("INVALID" if k == 3 else "VALID"), (k, verdict)
    assert seen == ["VALID"] * 3 + ["INVALID"] + ["VALID"] * 3, seen
    assert m.counts.invalid == 1 and m.counts.valid == 6
