"""The runtime's event log (issue 9, part 6): durable, gap-free, and recovered after kill -9."""

import json
import os
import select
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from helideck.io.eventlog import EventLog, LogCorruptError, read_events

_CHILD = r"""
import sys
from helideck.io.eventlog import EventLog
log = EventLog(sys.argv[1])
i = 0
while True:
    seq = log.append("TICK", "x" * (i % 300), t_mono=i * 0.005, state="COMPENSATING", n=i)
    sys.stdout.write(f"{seq}\n")
    sys.stdout.flush()
    i += 1
"""


def test_append_read_and_continue(tmp_path):
    p = tmp_path / "events.jsonl"
    with EventLog(p) as log:
        assert [log.append("A", "first", t_mono=0.0), log.append("B", "second", t_mono=1.0, axis=2)] == [0, 1]
    ev = read_events(p)
    assert [e["code"] for e in ev] == ["A", "B"] and ev[1]["axis"] == 2 and ev[0]["t_mono"] == 0.0
    with EventLog(p) as log:
        assert log.append("C") == 2
    assert [e["seq"] for e in read_events(p)] == [0, 1, 2]


def test_torn_tail_is_truncated_and_numbering_continues(tmp_path):
    p = tmp_path / "events.jsonl"
    with EventLog(p) as log:
        for k in range(5):
            log.append("E", str(k))
    with open(p, "ab") as f:
        f.write(b'{"seq": 5, "code": "HALF')  # a write cut by a crash
    assert [e["seq"] for e in read_events(p)] == [0, 1, 2, 3, 4]
    log = EventLog(p)
    assert log.recovered_torn_bytes > 0 and log.append("F") == 5
    log.close()
    assert [e["seq"] for e in read_events(p)] == list(range(6))


def test_damage_inside_is_an_error_not_a_silent_loss(tmp_path):
    p = tmp_path / "events.jsonl"
    with EventLog(p) as log:
        for k in range(4):
            log.append("E", str(k))
    lines = p.read_bytes().splitlines(keepends=True)
    lines[1] = lines[1].replace(b'"E"', b'"X"')  # CRC now fails, and events follow
    p.write_bytes(b"".join(lines))
    with pytest.raises(LogCorruptError, match="CRC"):
        read_events(p)
    with pytest.raises(LogCorruptError):
        EventLog(p)


def test_kill_minus_9_loses_no_acknowledged_event(tmp_path):
    """20 trials: a writer appending as fast as it can is SIGKILLed at a random moment; every event whose
    append had returned (acknowledged on stdout) is in the recovered file, the sequence is gap-free, and
    the next writer continues it."""
    rng = np.random.default_rng(20)
    p = tmp_path / "events.jsonl"
    total = 0
    for trial in range(20):
        proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(p)], stdout=subprocess.PIPE)
        fd = proc.stdout.fileno()
        buf = b""
        deadline = time.monotonic() + float(rng.uniform(0.05, 0.4))
        started = False
        while time.monotonic() < deadline or not started:
            r, _, _ = select.select([fd], [], [], 0.01)
            if r:
                chunk = os.read(fd, 1 << 16)
                buf += chunk
                started = started or bool(chunk)
        proc.send_signal(signal.SIGKILL)
        proc.wait(timeout=10)
        while True:  # what the writer acknowledged before it died
            chunk = os.read(fd, 1 << 16)
            if not chunk:
                break
            buf += chunk
        proc.stdout.close()
        acked = [int(x) for x in buf.decode().split("\n")[:-1] if x.strip()]
        log = EventLog(p)  # recovery
        log.close()
        seqs = [e["seq"] for e in read_events(p)]
        assert seqs == list(range(len(seqs))), "gap in the sequence"
        assert set(acked) <= set(seqs), f"trial {trial}: acknowledged events lost"
        assert len(seqs) >= total + len(acked)
        total = len(seqs)
    assert total > 20


class _PowerCut(Exception):
    """The machine loses power here (raised from inside a write or an fsync)."""


def test_power_loss_keeps_every_acknowledged_event_and_each_append_is_fsynced(tmp_path, monkeypatch):
    """C3, a simulated power loss (a kill keeps the page cache; a power cut does not). ``os.write`` and
    ``os.fsync`` are wrapped: each fsync of the log records the file's size, the durable part. Each of
    60 trials appends until a power cut at a random point (inside a write, after part of the line, or
    between the write and its fsync), then the file is cut back to its last fsynced size plus a random
    part of what came after it (the page cache partly written back), and the log is reopened.
    Asserted: (a) every append returns only after an fsync of the log that covers its whole line (the
    fsync count equals the acknowledged appends); (b) after each cut every acknowledged event is
    present, the sequence is gap-free, and the next writer continues it."""
    rng = np.random.default_rng(437)
    p = tmp_path / "events.jsonl"
    real_write, real_fsync = os.write, os.fsync
    state = {"fd": None, "synced": 0, "fsyncs": 0, "cut": None}

    def write(fd, data):
        if fd == state["fd"] and state["cut"] == "write":
            k = int(rng.integers(0, len(data)))
            real_write(fd, bytes(data[:k]))
            raise _PowerCut
        return real_write(fd, data)

    def fsync(fd):
        if fd == state["fd"]:
            if state["cut"] == "fsync":
                raise _PowerCut
            real_fsync(fd)
            state["synced"] = os.fstat(fd).st_size
            state["fsyncs"] += 1
            return None
        return real_fsync(fd)

    monkeypatch.setattr(os, "write", write)
    monkeypatch.setattr(os, "fsync", fsync)
    acked: list[int] = []
    for trial in range(60):
        log = EventLog(p)
        state.update(fd=log._fd, synced=os.fstat(log._fd).st_size, fsyncs=0, cut=None)
        n_ok = int(rng.integers(0, 12))
        for k in range(n_ok):
            seq = log.append("TICK", "y" * int(rng.integers(0, 200)), t_mono=k * 0.01, trial=trial)
            assert state["synced"] == os.fstat(log._fd).st_size  # (a) the whole line is durable
            acked.append(seq)
        assert state["fsyncs"] == n_ok
        state["cut"] = ("write", "fsync")[trial % 2]
        with pytest.raises(_PowerCut):
            log.append("LAST", "never acknowledged", t_mono=1.0)
        size = os.fstat(log._fd).st_size
        keep = state["synced"] + int(rng.integers(0, size - state["synced"] + 1))  # page cache partly lost
        state["cut"] = None
        os.close(log._fd)  # the power cut: the process is gone
        os.truncate(p, keep)
        rec = EventLog(p)  # recovery
        rec.close()
        seqs = [e["seq"] for e in read_events(p)]
        assert seqs == list(range(len(seqs))), f"trial {trial}: gap in the sequence"
        assert set(acked) <= set(seqs), f"trial {trial}: acknowledged events lost"
        assert len(seqs) <= len(acked) + 1  # at most the one unacknowledged event survived whole
        acked = seqs  # a surviving unacknowledged event is part of the log from now on
    assert len(acked) > 100


def test_a_failed_append_leaves_no_torn_line_and_no_repeated_number(tmp_path, monkeypatch):
    """A disk error in the middle of an append (ENOSPC after part of the line, or from fsync) takes the
    line back: the append raises, the next one gets the same number, and the file reads gap-free
    without a reopen. Before issue 15 the partial line stayed, the retry was written after it, and the
    log no longer read (a damaged line inside: LogCorruptError)."""
    import errno

    p = tmp_path / "events.jsonl"
    real_write, real_fsync = os.write, os.fsync
    with EventLog(p) as log:
        log.append("A")
        fail = {"what": None}

        def write(fd, data):
            if fd == log._fd and fail["what"] == "write":
                real_write(fd, bytes(data[: len(data) // 2]))
                raise OSError(errno.ENOSPC, "No space left on device (simulated)")
            return real_write(fd, data)

        def fsync(fd):
            if fd == log._fd and fail["what"] == "fsync":
                raise OSError(errno.EIO, "I/O error (simulated)")
            return real_fsync(fd)

        monkeypatch.setattr(os, "write", write)
        monkeypatch.setattr(os, "fsync", fsync)
        for what in ("write", "fsync"):
            fail["what"] = what
            with pytest.raises(OSError):
                log.append("B", "retried")
            fail["what"] = None
            assert [e["seq"] for e in read_events(p)] == list(range(log.next_seq))
        assert log.append("B", "retried") == 1
    assert [(e["seq"], e["code"]) for e in read_events(p)] == [(0, "A"), (1, "B")]
