"""The runtime's crash-safe recorder (issue 9, part 6): telemetry to segmented MCAP, events to the event log.

A recording is a folder::

    info.json                      # atomically rewritten at each session start: format, sessions, their info
    events.jsonl                   # helideck.io.eventlog.EventLog: fsynced per event, gap-free seq
    telemetry/s0001-00000.mcap     # session 1, segment file 0
    telemetry/s0001-00001.mcap     # ... a new file every ``file_s`` seconds
    telemetry/s0002-00000.mcap     # a restarted runtime appends session 2 to the same folder

**Telemetry format.** Each segment file is an MCAP file (``mcap`` package) with one channel per
telemetry channel. A message holds a *block* of consecutive samples of one channel: the little-endian
float64 array of shape ``(n, 1 + k)``, row-major, columns ``t, field_1 .. field_k`` (``t`` in the
runtime's seconds). The channel's schema (encoding ``helideck-f64rows``) is a JSON document naming the
columns, so a file is self-describing; the channel metadata repeats them. Blocks of 0.1 s instead of one
message per sample: the Python ``mcap`` writer costs ~10 us per message (measured), 5 % of a core at
1 kHz x 5 channels, all of it holding the GIL the control loop needs; a block costs about the same for
100 samples (the writer thread uses ~1.5 % of a core in all). Every flush writes one zstd chunk (CRC-32
of its content), so a reader knows exactly which chunks are whole.

**Durability.** The writer thread drains the queue, writes one chunk every ``flush_s`` (0.1 s) with a
single ``write`` (the bytes are in the kernel page cache and survive ``kill -9`` of the process), fsyncs
the open file every ``segment_s`` (0.5 s; what survives a power cut), and finishes the file (MCAP
footer, fsync) every ``file_s`` (60 s) before starting the next. A crash leaves at most the open file
without its footer: :func:`open_recording` reads it chunk by chunk, keeps every chunk whose length and
CRC are whole and drops the torn tail (listed in :attr:`Recording.recovered`). Loss bound on ``kill -9``:
the samples not yet written, ``flush_s`` plus one drain period (measured in ``tests/test_recorder.py``,
see ``docs/recording.md``).

**Never blocking the loop.** :meth:`Recorder.record` only appends to a bounded ``collections.deque``
(atomic under the GIL, ~1 us): when the queue is full (a slow disk) its *oldest* sample is dropped and
counted to make room (what led up to the present is what an incident review needs: REFERENCES.md C7);
when the writer has failed (a full disk) the new sample is dropped and counted; nothing is waited for. The writer retries a failed disk every
``retry_s`` with a new segment file. Events are not telemetry: :meth:`Recorder.event` writes them
synchronously through :class:`~helideck.io.eventlog.EventLog` (fsync before it returns); if the disk
refuses the write, the event is kept in memory in order and retried (``stats["events_pending"]``),
never dropped. The recorder's own counters (``stats``) are recorded once a second on the channel
``_recorder``, so drops and write errors stay visible after a kill.
"""

from __future__ import annotations

import collections
import datetime as _dt
import errno
import json
import math
import os
import re
import shutil
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from helideck.errors import ParameterError
from helideck.io.atomic import write_bytes
from helideck.io.eventlog import EventLog, LogCorruptError, read_events

__all__ = [
    "Recorder",
    "SegmentIO",
    "Recording",
    "open_recording",
    "export_recording",
    "cap437_from_recording",
    "LogCorruptError",
    "FORMAT",
    "STATS_CHANNEL",
    "MESSAGE_ENCODING",
]

FORMAT = "helideck-recording"
FORMAT_VERSION = 1
#: MCAP message encoding and schema encoding of a telemetry block (module docstring)
MESSAGE_ENCODING = "helideck-f64rows"
_SEG_RE = re.compile(r"^s(\d{4,})-(\d{5,})\.mcap$")
_INFO = "info.json"
_EVENTS = "events.jsonl"
_TELEMETRY = "telemetry"
#: the recorder's own channel: its counters, one row per ``stats_s`` and one at close
STATS_CHANNEL = "_recorder"
STATS_FIELDS = ("records", "dropped", "queue", "write_errors", "events", "events_pending", "segments")
#: The longest channel or field name the Recorder writes and the reader accepts, in characters
MAX_NAME_CHARS = 128
#: Column names the reader adds itself, so no field may have them: ``t`` (each channel's time column) and
#: ``session`` (the export's session column)
RESERVED_FIELDS = ("t", "session")


def _name_problem(name: Any) -> str | None:
    """None for a channel or field name the Recorder writes (a non-empty printable string of at most
    :data:`MAX_NAME_CHARS` characters), else what it must be."""
    if type(name) is not str or not name:
        return "a non-empty string"
    if len(name) > MAX_NAME_CHARS:
        return f"at most {MAX_NAME_CHARS} characters long"
    if not name.isprintable():
        return "printable (no control characters)"
    return None


def _fields_problem(fields: tuple) -> str | None:
    """None for a channel's field names as the Recorder writes them (and the reader accepts them): a
    non-empty sequence of unique names (:func:`_name_problem`), none of :data:`RESERVED_FIELDS`; else what
    they must be. Shared by :meth:`Recorder.add_channel` and the reader, so that nothing written is refused."""
    if not fields:
        return "a non-empty sequence of names"
    for f in fields:
        why = _name_problem(f)
        if why:
            return f"names that are each {why}"
    if len(set(fields)) != len(fields) or any(f in RESERVED_FIELDS for f in fields):
        return "unique names, none of them " + " or ".join(repr(r) for r in RESERVED_FIELDS)
    return None


# --------------------------------------------------------------------------------------------
# disk access of the telemetry writer (injectable: a test simulates a slow or full disk)
# --------------------------------------------------------------------------------------------
class SegmentIO:
    """How the telemetry writer touches the disk: ``open``, ``write``, ``fsync``, ``close`` on a file
    descriptor. Subclass it to simulate a slow or failing disk; every method may raise :class:`OSError`.
    """

    def open(self, path: Path) -> int:
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o644)
        try:  # the new directory entry is durable too (power cut)
            dfd = os.open(path.parent, os.O_RDONLY)
            try:
                os.fsync(dfd)
            finally:
                os.close(dfd)
        except OSError:
            os.close(fd)
            raise
        return fd

    def write(self, fd: int, data: bytes) -> None:
        view = memoryview(data)
        while view:  # os.write may write less than asked; continue
            n = os.write(fd, view)
            view = view[n:]

    def fsync(self, fd: int) -> None:
        os.fsync(fd)

    def close(self, fd: int) -> None:
        os.close(fd)


class _Sink:
    """The stream the ``mcap`` Writer writes to: keeps the bytes until the recorder writes them to the
    file in one call (so one flush is one ``write``), and keeps the file position for the indexes."""

    def __init__(self) -> None:
        self._parts: list[bytes] = []
        self._pos = 0

    def write(self, data: bytes) -> int:
        b = bytes(data)
        self._parts.append(b)
        self._pos += len(b)
        return len(b)

    def tell(self) -> int:
        return self._pos

    def flush(self) -> None:
        pass

    def take(self) -> bytes:
        out = b"".join(self._parts)
        self._parts.clear()
        return out


@dataclass
class _Channel:
    cid: int
    name: str
    fields: tuple[str, ...]
    ts: list = field(default_factory=list)  # pending samples, writer thread only
    vals: list = field(default_factory=list)
    blocks: int = 0


def _schema_json(name: str, fields: Sequence[str]) -> bytes:
    doc = {
        "channel": name,
        "layout": "row-major float64 array of shape (n, 1 + len(fields)), little-endian",
        "dtype": "<f8",
        "columns": ["t", *fields],
        "fields": list(fields),
        "t_unit": "s",
    }
    return json.dumps(doc).encode("utf-8")


def _versions() -> dict[str, str | None]:
    out: dict[str, str | None] = {"python": sys.version.split()[0]}
    for p in ("helideck", "mcap", "numpy"):
        try:
            out[p] = version(p)
        except PackageNotFoundError:
            out[p] = None
    return out


def _jsonable(obj: Any) -> Any:
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, np.generic):
        return obj.item()
    if isinstance(obj, (Path, os.PathLike)):
        return os.fspath(obj)
    if isinstance(obj, (set, frozenset, tuple)):
        return list(obj)
    return str(obj)


def _read_info(folder: Path) -> dict | None:
    p = folder / _INFO
    if not p.exists():
        return None
    try:
        info = json.loads(p.read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise LogCorruptError("info.json", str(p), "a readable JSON file", detail=str(exc)) from None
    if not isinstance(info, dict) or info.get("format") != FORMAT or not isinstance(info.get("sessions"), list):
        raise LogCorruptError("info.json", str(p), f"a {FORMAT} info file (format, sessions)")
    return info


def _segment_files(folder: Path) -> list[tuple[int, int, Path]]:
    d = folder / _TELEMETRY
    if not d.is_dir():
        return []
    out = []
    for p in d.iterdir():
        m = _SEG_RE.match(p.name)
        if m:
            out.append((int(m.group(1)), int(m.group(2)), p))
    return sorted(out)


def _ns(t: float) -> int:
    """MCAP log time [ns] of a record time [s] (clipped to the uint64 range; only used for indexing)."""
    if not math.isfinite(t) or t <= 0.0:
        return 0
    return min(int(round(t * 1e9)), 2**64 - 1)


# --------------------------------------------------------------------------------------------
# the writer lock: one recorder per folder, and readers can tell a live recording from a closed one
# --------------------------------------------------------------------------------------------
_LOCK = ".writer.lock"


def _take_writer_lock(folder: Path) -> int:
    """An exclusive ``flock`` on ``folder/.writer.lock``, held while a Recorder writes there. The kernel
    drops it when the process dies (``kill -9`` included), so a stale lock cannot outlive its writer."""
    import fcntl

    fd = os.open(folder / _LOCK, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        raise ParameterError("folder", str(folder), "a recording no other recorder is writing",
                             detail="a live recorder holds its writer lock") from None
    return fd


def writer_alive(folder: str | os.PathLike[str]) -> bool:
    """Whether a Recorder (of any process) is writing ``folder`` now."""
    import fcntl

    path = Path(folder) / _LOCK
    try:
        fd = os.open(path, os.O_RDONLY | os.O_CLOEXEC)
    except FileNotFoundError:
        return False
    try:
        fcntl.flock(fd, fcntl.LOCK_SH | fcntl.LOCK_NB)
    except OSError:
        return True
    finally:
        os.close(fd)  # closing drops the shared lock if it was taken
    return False


# --------------------------------------------------------------------------------------------
# the recorder
# --------------------------------------------------------------------------------------------
class Recorder:
    """Record telemetry channels (segmented MCAP) and events (fsynced JSON Lines) into ``folder``.

    Parameters
    ----------
    folder : path
        Created if missing. A folder that already holds a recording gets a new *session* appended
        (earlier sessions are kept; event numbering continues); a non-empty folder that is not a
        recording is refused.
    segment_s : float, s
        The open segment file is fsynced at least this often: what a power cut can lose.
    queue_max : int
        Bound of the sample queue; a full queue drops (and counts) its oldest samples.
    info : mapping, optional
        The run's inputs (design, configuration, ...), stored in ``info.json`` with versions.
    clock : callable
        The runtime's clock [s]: the events' default ``t_mono`` and the ``_recorder`` rows' times. The
        writer's schedule (flush, fsync, file change, retry) runs on ``time.monotonic``, wall time, so
        a paused or simulated clock cannot stretch the loss bound.
    flush_s : float, s
        A chunk is written (to the kernel: survives ``kill -9``) this often; ``<= segment_s``.
    file_s : float, s
        A segment file is finished (footer, fsync) and the next one started this often.
    file_bytes : int, optional
        ... or as soon as it holds at least this many bytes (rotation by size; checked at each chunk, so
        a file exceeds it by at most one chunk and its summary). ``None``: by time only.
    retry_s : float, s
        After a disk error, the writer retries with a new file after this long.
    stats_s : float, s
        The recorder's counters (:attr:`stats`) are recorded on channel ``_recorder`` this often.
    io : SegmentIO, optional
        The writer's disk access (tests inject a slow or full disk).
    """

    def __init__(
        self,
        folder: str | os.PathLike[str],
        *,
        segment_s: float = 0.5,
        queue_max: int = 20000,
        info: Mapping[str, Any] | None = None,
        clock: Callable[[], float] = time.monotonic,
        flush_s: float = 0.1,
        file_s: float = 60.0,
        retry_s: float = 0.5,
        stats_s: float = 1.0,
        io: SegmentIO | None = None,
        file_bytes: int | None = None,
    ) -> None:
        for name, v in (("segment_s", segment_s), ("flush_s", flush_s), ("file_s", file_s), ("retry_s", retry_s),
                        ("stats_s", stats_s)):
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ParameterError(name, v, "a finite number > 0 s")
        if isinstance(queue_max, bool) or not isinstance(queue_max, int) or queue_max < 1:
            raise ParameterError("queue_max", queue_max, "an integer >= 1")
        if file_bytes is not None and (isinstance(file_bytes, bool) or not isinstance(file_bytes, int)
                                       or file_bytes < 4096):
            raise ParameterError("file_bytes", file_bytes, "None or an integer >= 4096 bytes")
        self.file_bytes = file_bytes
        self.folder = Path(folder)
        self.segment_s = float(segment_s)
        self.flush_s = min(float(flush_s), self.segment_s)
        self.file_s = max(float(file_s), self.segment_s)
        self.retry_s = float(retry_s)
        self.stats_s = float(stats_s)
        self._clock = clock
        self._io = io if io is not None else SegmentIO()
        self._qmax = int(queue_max)

        if self.folder.exists() and not self.folder.is_dir():
            raise ParameterError("folder", str(self.folder), "a folder (a file of that name exists)")
        self.folder.mkdir(parents=True, exist_ok=True)
        self._lock_fd: int | None = _take_writer_lock(self.folder)
        old = _read_info(self.folder)
        if old is None and any(not p.name.startswith(".") for p in self.folder.iterdir()):
            raise ParameterError("folder", str(self.folder), "an empty folder or an existing recording",
                                 detail="it holds files but no info.json")
        sessions = list(old["sessions"]) if old else []
        last = max([int(s.get("session", 0)) for s in sessions] + [s for s, _, _ in _segment_files(self.folder)] + [0])
        self.session = last + 1
        entry = {
            "session": self.session,
            "started_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(),
            "t_mono_start": float(clock()),
            "pid": os.getpid(),
            "segment_s": self.segment_s,
            "flush_s": self.flush_s,
            "file_s": self.file_s,
            "queue_max": self._qmax,
            "versions": _versions(),
            "info": dict(info) if info is not None else {},
        }
        doc = {"format": FORMAT, "version": FORMAT_VERSION, "sessions": [*sessions, entry]}
        write_bytes(self.folder / _INFO, (json.dumps(doc, indent=1, default=_jsonable) + "\n").encode("utf-8"))
        (self.folder / _TELEMETRY).mkdir(exist_ok=True)

        self._ev_lock = threading.Lock()
        self._elog: EventLog | None = EventLog(self.folder / _EVENTS)
        self._next_seq = self._elog.next_seq
        self._ev_pending: collections.deque = collections.deque()
        self._events_written = 0
        self._event_errors = 0

        # shared with the writer thread; the deque's append/popleft/len are atomic under the GIL
        self._q: collections.deque = collections.deque()
        self._chan: dict[str, _Channel] = {}
        self._by_id: dict[int, _Channel] = {}
        self._accepting = True
        self._closed = False
        self._dropped = 0  # by record() (the loop's thread only)
        self._lost = 0  # by the writer thread: samples it could not write (each counter has one writer)
        self._failed = False
        self._records = 0
        self._segments = 0
        self._write_errors = 0
        self.last_error: str | None = None

        # writer-thread state
        self._fd: int | None = None
        self._writer = None
        self._sink: _Sink | None = None
        self._file_ids: dict[int, int] = {}
        self._file_index = 0
        self._file_deadline = 0.0
        self._file_size = 0
        self._sync_due = False
        self._retry_at = 0.0
        self._stop = threading.Event()
        # the recorder's own counters go into the recording too (drops stay visible after a kill)
        self._stats_ch = _Channel(cid=0, name=STATS_CHANNEL, fields=STATS_FIELDS)
        self._by_id[0] = self._stats_ch
        self._thread = threading.Thread(target=self._run, name=f"helideck-recorder-{self.session}", daemon=True)
        self._thread.start()

    # ---------------------------------------------------------------- the loop's side
    def add_channel(self, name: str, fields: Sequence[str]) -> None:
        """Declare a telemetry channel and its field names (before its first :meth:`record`).

        ``name``: a non-empty printable string of at most :data:`MAX_NAME_CHARS` characters, not starting
        with ``_``; ``fields``: unique such names, none of :data:`RESERVED_FIELDS` (``t``, ``session``). The
        reader refuses a file whose names break these rules, so the Recorder never writes one."""
        if _name_problem(name) or name.startswith("_"):
            raise ParameterError("channel", name, f"a non-empty printable string of at most {MAX_NAME_CHARS} "
                                 "characters, not starting with '_'")
        fl = tuple(fields)
        why = _fields_problem(fl)
        if why:  # the reader refuses what this refuses (see _read_segment)
            raise ParameterError(f"fields of {name}", fl, why)
        old = self._chan.get(name)
        if old is not None:
            if old.fields != fl:
                raise ParameterError(f"fields of {name}", fl, f"the fields it was added with, {old.fields}")
            return
        ch = _Channel(cid=len(self._chan) + 1, name=name, fields=fl)
        self._by_id[ch.cid] = ch
        self._chan[name] = ch

    def record(self, channel: str, t: float, values: Sequence[float] | np.ndarray) -> bool:
        """Queue one sample; never blocks. False (and a counted drop) if the queue was full (its oldest
        sample made room for this one) or the writer is failing (this one dropped). Raises :class:`ParameterError` only for an unknown channel or a wrong
        number of values (programming errors, not disk trouble)."""
        ch = self._chan.get(channel)
        if ch is None:
            raise ParameterError("channel", channel, "a channel declared with add_channel")
        if not self._accepting:
            self._dropped += 1
            return False
        # a copy: the caller may reuse its array; tolist() keeps every float64 bit
        vals = values.tolist() if type(values) is np.ndarray else tuple(values)
        if len(vals) != len(ch.fields):
            raise ParameterError(f"values of {channel}", f"{len(vals)} values", f"{len(ch.fields)} ({', '.join(ch.fields)})")
        kept = True
        if len(self._q) >= self._qmax:  # a slow disk: the oldest sample goes (C7), counted
            try:
                self._q.popleft()
            except IndexError:  # the writer drained the queue meanwhile
                pass
            else:
                self._dropped += 1
                kept = False
        self._q.append((ch.cid, t, vals))
        return kept

    def event(self, code: str, text: str = "", *, t_mono: float | None = None, **fields: Any) -> int:
        """Write an event durably (fsync before return) and return its sequence number.

        ``t_mono`` defaults to the recorder's clock; the event also gets ``session``. If the disk
        refuses the write, the event is kept in memory, in order, and retried by every later call and
        by the writer thread (``stats["events_pending"]``); it is never dropped while the process lives.
        """
        if not code or not isinstance(code, str):
            raise ParameterError("code", code, "a non-empty string")
        if self._closed:
            raise ParameterError("recorder", str(self.folder), "open (it was closed)")
        clash = sorted(set(fields) & {"seq", "t_wall", "crc", "t_wall_queued"})
        if clash:
            raise ParameterError("event fields", ", ".join(clash), "not seq, t_wall, crc or t_wall_queued (the log's own)")
        fields.setdefault("session", self.session)
        # [code, text, t_mono, fields, wall time of the call, failed before]
        item = [code, str(text), float(self._clock() if t_mono is None else t_mono), fields,
                _dt.datetime.now(_dt.timezone.utc).isoformat(), False]
        with self._ev_lock:
            self._ev_pending.append(item)
            seq = self._next_seq + len(self._ev_pending) - 1
            self._write_pending_events()
            return seq

    def _write_pending_events(self) -> None:
        """Write queued events in order (caller holds ``_ev_lock``); on a disk error keep the rest."""
        while self._ev_pending:
            code, text, t_mono, fields, t_wall_call, failed_before = self._ev_pending[0]
            extra = {"t_wall_queued": t_wall_call} if failed_before else {}
            try:
                if self._elog is None:
                    self._reopen_event_log()
                    continue  # the reopened log may already hold the head event
                self._elog.append(code, text, t_mono=t_mono, **fields, **extra)
            except OSError as exc:
                self._event_errors += 1
                self.last_error = f"event log: {exc}"
                self._ev_pending[0][5] = True
                if self._elog is not None:
                    try:
                        self._elog.close()
                    except OSError:
                        pass
                    self._elog = None
                try:  # reopening truncates a line torn by the failed write
                    self._reopen_event_log()
                except OSError:
                    pass
                return
            self._ev_pending.popleft()
            self._next_seq += 1
            self._events_written += 1

    def _reopen_event_log(self) -> None:
        """Open the event log again (after an error) and reconcile it with the pending events: a line
        that reached the file before the error (say ``write`` done, ``fsync`` failed) is there, and
        writing it again would duplicate it; the next append's fsync covers it."""
        self._elog = EventLog(self.folder / _EVENTS)
        while self._elog.next_seq > self._next_seq and self._ev_pending:
            self._ev_pending.popleft()
            self._next_seq += 1
            self._events_written += 1

    @property
    def stats(self) -> dict[str, Any]:
        """``records`` (samples written), ``dropped``, ``segments`` (files started), ``queue``,
        ``write_errors``, ``events``, ``events_pending``, ``event_errors``, ``session``."""
        return {
            "records": self._records,
            "dropped": self._dropped + self._lost,
            "segments": self._segments,
            "queue": len(self._q),
            "write_errors": self._write_errors,
            "events": self._events_written,
            "events_pending": len(self._ev_pending),
            "event_errors": self._event_errors,
            "session": self.session,
        }

    def close(self, timeout_s: float | None = None) -> None:
        """Write everything queued, finish the open segment, close the event log. Idempotent.

        Raises :class:`OSError` if events are still pending (the disk refuses them): they are not
        lost silently.
        """
        if self._closed:
            return
        self._closed = True
        self._accepting = False
        self._stop.set()
        self._thread.join(timeout_s)
        if not self._thread.is_alive():
            self._lost += len(self._q)  # queued after the writer's last drain (a race with close)
            self._q.clear()
        with self._ev_lock:
            self._write_pending_events()
            pending = len(self._ev_pending)
            if self._elog is not None:
                self._elog.close()
                self._elog = None
        if self._lock_fd is not None and not self._thread.is_alive():
            os.close(self._lock_fd)  # releases the writer lock
            self._lock_fd = None
        if pending:
            raise OSError(errno.EIO, f"{pending} events could not be written to {self.folder / _EVENTS}")

    def __enter__(self) -> "Recorder":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    # ---------------------------------------------------------------- the writer thread
    def _run(self) -> None:
        poll = min(0.02, self.flush_s / 2)
        now = time.monotonic()
        next_flush = now + self.flush_s
        next_sync = now + self.segment_s
        next_event_retry = now + self.retry_s
        next_stats = now
        try:
            while True:
                stopping = self._stop.is_set()
                self._drain()
                now = time.monotonic()
                if stopping:
                    self._drain(limit=len(self._q))
                    self._stats_row()
                    self._flush(final=True)
                    return
                if now >= next_stats:
                    self._stats_row()
                    next_stats = now + self.stats_s
                if now >= next_flush:
                    self._flush(final=False)
                    now = time.monotonic()
                    next_flush = now + self.flush_s
                if now >= next_sync:
                    self._sync()
                    next_sync = time.monotonic() + self.segment_s
                if self._ev_pending and now >= next_event_retry:
                    with self._ev_lock:
                        self._write_pending_events()
                    next_event_retry = now + self.retry_s
                self._stop.wait(poll)
        except BaseException as exc:  # a bug, not the disk: stop accepting, say why
            self._accepting = False
            self.last_error = f"writer thread: {exc!r}"
            self._write_errors += 1
            raise

    def _stats_row(self) -> None:
        st = self.stats
        self._stats_ch.ts.append(float(self._clock()))  # on the runtime's clock, like its samples
        self._stats_ch.vals.append(tuple(float(st[k]) for k in STATS_FIELDS))

    def _drain(self, limit: int = 4000) -> None:
        """Move queued samples into the per-channel buffers (bounded work per call: the GIL is shared)."""
        q, by_id = self._q, self._by_id
        for _ in range(min(len(q), limit)):
            try:
                cid, t, vals = q.popleft()
            except IndexError:  # record() dropped the oldest meanwhile (a full queue)
                break
            ch = by_id[cid]
            ch.ts.append(t)
            ch.vals.append(vals)

    def _blocks(self) -> list[tuple[_Channel, np.ndarray]]:
        out = []
        for ch in list(self._by_id.values()):
            if not ch.ts:
                continue
            ts, vals = ch.ts, ch.vals
            ch.ts, ch.vals = [], []
            k = len(ch.fields)
            arr = np.empty((len(ts), 1 + k), dtype="<f8")
            try:
                arr[:, 0] = ts
                arr[:, 1:] = vals
            except (TypeError, ValueError):  # a non-numeric value somewhere: keep the good rows
                good = []
                for t, v in zip(ts, vals):
                    try:
                        good.append([float(t), *map(float, v)])
                    except (TypeError, ValueError):
                        self._lost += 1
                arr = np.asarray(good, dtype="<f8").reshape(-1, 1 + k)
            ok = np.isfinite(arr[:, 0])
            if not ok.all():
                self._lost += int((~ok).sum())
                arr = arr[ok]
            if arr.shape[0]:
                out.append((ch, arr))
        return out

    def _open_file(self) -> None:
        from mcap.writer import CompressionType, Writer

        path = self.folder / _TELEMETRY / f"s{self.session:04d}-{self._file_index:05d}.mcap"
        self._file_index += 1
        fd = self._io.open(path)
        sink = _Sink()
        # chunk_size huge: chunks are cut by our flush() calls, one per flush_s, not by size
        w = Writer(sink, chunk_size=1 << 40, compression=CompressionType.ZSTD)
        w.start(profile="", library=f"helideck-recorder (mcap-python {version('mcap')})")
        self._fd, self._writer, self._sink, self._file_ids = fd, w, sink, {}
        self._file_size = 0
        self._segments += 1
        self._file_deadline = time.monotonic() + self.file_s
        for ch in list(self._by_id.values()):
            self._register(ch)
        w.flush()
        self._write(sink.take())  # header, schemas, channels: also tests that the disk takes data

    def _register(self, ch: _Channel) -> int:
        w = self._writer
        sid = w.register_schema(name=f"helideck.{ch.name}", encoding=MESSAGE_ENCODING,
                                data=_schema_json(ch.name, ch.fields))
        mid = w.register_channel(topic=ch.name, message_encoding=MESSAGE_ENCODING, schema_id=sid,
                                 metadata={"fields": ",".join(ch.fields), "columns": ",".join(("t",) + ch.fields),
                                           "dtype": "<f8", "t_unit": "s", "session": str(self.session)})
        self._file_ids[ch.cid] = mid
        return mid

    def _fail(self, exc: OSError, lost: int) -> None:
        self._write_errors += 1
        self._lost += lost
        self._failed = True
        self.last_error = f"telemetry: {exc}"
        self._accepting = False
        if self._fd is not None:
            try:
                self._io.close(self._fd)
            except OSError:
                pass
        self._fd = self._writer = self._sink = None
        self._retry_at = time.monotonic() + self.retry_s

    def _flush(self, *, final: bool) -> None:
        if self._failed and not final and time.monotonic() < self._retry_at:
            self._discard_pending()  # the disk failed; not yet time to retry
            return
        blocks = self._blocks()
        if self._fd is None and not blocks and not (self._failed and not final):
            return  # nothing to write: no file is created for an idle recorder
        n = sum(int(a.shape[0]) for ch, a in blocks if ch.cid)  # the stats rows are not samples
        try:
            if self._fd is None:
                self._open_file()
                self._failed = False
                self._accepting = not self._closed
            w = self._writer
            for ch, arr in blocks:
                mid = self._file_ids.get(ch.cid)
                if mid is None:
                    mid = self._register(ch)
                w.add_message(channel_id=mid, log_time=_ns(float(arr[0, 0])), data=arr.tobytes(),
                              publish_time=_ns(float(arr[-1, 0])), sequence=ch.blocks)
                ch.blocks += 1
            if blocks:
                w.flush()
                self._write(self._sink.take())
            self._records += n
            n = 0
            if (final or time.monotonic() >= self._file_deadline
                    or (self.file_bytes is not None and self._file_size >= self.file_bytes)):
                w.finish()
                self._write(self._sink.take())
                self._io.fsync(self._fd)
                self._io.close(self._fd)
                self._fd = self._writer = self._sink = None
                self._sync_due = False
            else:
                self._sync_due = self._sync_due or bool(blocks)
        except OSError as exc:
            self._fail(exc, n)
            if final:
                self._discard_pending()

    def _write(self, data: bytes) -> None:
        self._io.write(self._fd, data)
        self._file_size += len(data)

    def _discard_pending(self) -> None:
        self._drain(limit=len(self._q))
        for ch in self._by_id.values():
            if ch.cid:
                self._lost += len(ch.ts)
            ch.ts, ch.vals = [], []

    def _sync(self) -> None:
        if self._fd is None or not self._sync_due:
            return
        try:
            self._io.fsync(self._fd)
            self._sync_due = False
        except OSError as exc:
            self._fail(exc, 0)


# --------------------------------------------------------------------------------------------
# reading
# --------------------------------------------------------------------------------------------
class _Torn(Exception):
    """The bytes end inside a record."""


class _Bad(Exception):
    """A whole record (its declared length lies inside the file) that is damaged: it does not parse, or
    is of a kind the Recorder never writes where it stands, or (a chunk) fails its CRC."""


class _StrictBytes:
    """A byte stream that raises on a short read, so a torn record is never parsed as a whole one
    (``mcap``'s ReadDataStream accepts a short read as long as it is not empty)."""

    def __init__(self, data: bytes) -> None:
        self._data = data
        self.pos = 0

    def read(self, n: int = -1) -> bytes:
        if n is None or n < 0:
            n = len(self._data) - self.pos
        if self.pos + n > len(self._data):
            raise _Torn()
        out = self._data[self.pos:self.pos + n]
        self.pos += n
        return out


@dataclass
class _SegmentData:
    blocks: list[tuple[str, tuple[str, ...], np.ndarray]]
    complete: bool
    note: str = ""


_MCAP_MAGIC = b"\x89MCAP0\r\n"
#: Deepest JSON nesting of a schema the reader parses (the Recorder's is 2: an object holding lists)
_SCHEMA_MAX_DEPTH = 4
_JSON_TOKEN_RE = re.compile(r'"(?:[^"\\]|\\.)*"|[\[\]{}]', re.DOTALL)


def _json_depth(text: str) -> int:
    """Nesting depth of JSON ``text`` by a scan of its brackets outside string literals (no recursion)."""
    depth = deepest = 0
    for m in _JSON_TOKEN_RE.finditer(text):
        c = m.group()
        if c in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif c in "]}":
            depth -= 1
    return deepest


def _schema_fields(data: bytes) -> tuple[str, ...]:
    """The field names of a ``helideck-f64rows`` schema (its JSON document), or ValueError saying why not:
    UTF-8, JSON of at most :data:`_SCHEMA_MAX_DEPTH` levels (checked before parsing: no recursion on the
    file's data) within the interpreter's integer digit limit, an object whose ``fields`` the Recorder
    could have written (:func:`_fields_problem`)."""
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise ValueError("not UTF-8") from None
    if _json_depth(text) > _SCHEMA_MAX_DEPTH:
        raise ValueError(f"JSON nested over {_SCHEMA_MAX_DEPTH} levels")
    try:
        doc = json.loads(text)
    except (ValueError, RecursionError) as exc:  # JSONDecodeError, the int digit limit (a plain ValueError)
        raise ValueError(f"not JSON ({type(exc).__name__})") from None
    if not isinstance(doc, dict) or not isinstance(doc.get("fields"), list):
        raise ValueError("not an object with a list 'fields'")
    fields = tuple(doc["fields"])
    why = _fields_problem(fields)
    if why:
        raise ValueError(f"its fields are not {why}")
    return fields


def _read_segment(path: Path) -> _SegmentData:
    """Every whole chunk of one segment file; a torn tail is dropped, damage before the end raises.

    The file must be laid out as the Recorder writes it (``mcap``'s Writer, one chunk per flush): magic,
    Header, then Chunks each followed by its MessageIndexes, DataEnd, the summary (Schema, Channel,
    Statistics, ChunkIndex, SummaryOffset, ...), Footer, magic. Each record is parsed within its declared
    length (and must fill it). Schemas, channels and messages are taken only from chunks whose CRC-32 (always
    checked, even a stored 0) and size match: nothing returned comes from bytes no CRC covers. A
    MessageIndex must describe the messages of the whole chunk before it; a summary Schema or Channel must
    parse and agree with its chunks' definition. A record that fails any of this is *damaged*: the last
    one of the file (nothing whole after it but its chunk's message indexes, or zeros) is a torn tail, as a
    chunk cut short is; one with a whole record after it raises :class:`LogCorruptError`. Anything the
    ``mcap`` parser raises on a record's bytes (``UnicodeDecodeError`` from a string field, ...) is such
    damage, never an escape.
    """
    import zlib

    from mcap.data_stream import ReadDataStream
    from mcap.opcode import Opcode
    from mcap.records import (
        AttachmentIndex,
        Channel,
        Chunk,
        ChunkIndex,
        DataEnd,
        Footer,
        Header,
        Message,
        MessageIndex,
        MetadataIndex,
        Schema,
        Statistics,
        SummaryOffset,
    )

    data = path.read_bytes()
    if len(data) < 8 or not data.strip(b"\0"):
        return _SegmentData([], False, "empty (created just before a crash)")
    if not data.startswith(_MCAP_MAGIC):
        raise LogCorruptError("telemetry segment", str(path), "an MCAP file", detail="bad magic")
    schemas: dict[int, tuple[str, ...]] = {}
    channels: dict[int, tuple[str, tuple[str, ...]]] = {}
    blocks: list[tuple[str, tuple[str, ...], np.ndarray]] = []
    summary_parsers = {Opcode.STATISTICS: Statistics.read, Opcode.CHUNK_INDEX: ChunkIndex.read,
                       Opcode.ATTACHMENT_INDEX: AttachmentIndex.read, Opcode.METADATA_INDEX: MetadataIndex.read,
                       Opcode.SUMMARY_OFFSET: SummaryOffset.read}

    def parse(read: Callable, body: bytes, *args: Any) -> Any:
        """One record from exactly its body; anything the parser raises (a string that is not UTF-8, a
        field past the record's end, ...) or bytes left over make it damaged."""
        s = _StrictBytes(body)
        try:
            rec = read(ReadDataStream(s), *args)
        except Exception as exc:  # noqa: BLE001 - the mcap parser on damaged bytes: UnicodeDecodeError, ...
            raise _Bad(f"does not parse ({type(exc).__name__})") from None
        if s.pos != len(body):
            raise _Bad(f"{len(body) - s.pos} bytes past its fields")
        return rec

    def split(buf: bytes, pos: int) -> tuple[int, int, bytes]:
        """``(opcode, end, body)`` of the record at ``pos``; _Torn if it ends past ``buf``."""
        if len(buf) - pos < 9:
            raise _Torn()
        opcode, length = buf[pos], int.from_bytes(buf[pos + 1:pos + 9], "little")
        if length > len(buf) - pos - 9:
            raise _Torn()
        return opcode, pos + 9 + length, buf[pos + 9:pos + 9 + length]

    def decompress(chunk: Any) -> bytes:
        try:
            if chunk.compression == "zstd":
                import zstandard

                content = zstandard.decompress(chunk.data, chunk.uncompressed_size)
            elif chunk.compression == "lz4":
                import lz4.frame

                content = lz4.frame.decompress(chunk.data)
            elif chunk.compression == "":
                content = chunk.data
            else:
                raise _Bad(f"fails its CRC check (unknown compression {chunk.compression[:20]!r})")
        except _Bad:
            raise
        except Exception as exc:  # noqa: BLE001 - zstd, lz4, MemoryError (a huge uncompressed_size): damaged
            raise _Bad(f"fails its CRC check (its content does not decompress: {type(exc).__name__})") from None
        if len(content) != chunk.uncompressed_size:
            raise _Bad(f"fails its CRC check ({len(content)} bytes uncompressed, not {chunk.uncompressed_size})")
        if zlib.crc32(content) != chunk.uncompressed_crc:
            raise _Bad("fails its CRC")
        return content

    def chunk_records(content: bytes) -> tuple[list, dict[int, list[tuple[int, int]]]]:
        """The Schema, Channel and Message records of a chunk's (CRC-checked) content, and its message
        index (per channel: log time and offset of each message); _Bad if it is not what the Writer puts
        in a chunk."""
        out, index, pos = [], {}, 0
        while pos < len(content):
            try:
                opcode, end, body = split(content, pos)
            except _Torn:
                raise _Bad(f"its record at byte {pos} of its content ends past the content") from None
            if opcode == Opcode.SCHEMA:
                out.append(parse(Schema.read, body))
            elif opcode == Opcode.CHANNEL:
                out.append(parse(Channel.read, body))
            elif opcode == Opcode.MESSAGE:
                msg = parse(Message.read, body, len(body))
                index.setdefault(msg.channel_id, []).append((msg.log_time, pos))
                out.append(msg)
            else:
                raise _Bad(f"holds a record of opcode {opcode:#04x}, which the Recorder never writes in a chunk")
            pos = end
        return out, index

    def take(rec: Any) -> None:
        """A record of a whole chunk: define a schema or channel, or decode a message into a block."""
        if isinstance(rec, Schema):
            try:
                if rec.encoding != MESSAGE_ENCODING:
                    raise ValueError(f"encoding {rec.encoding[:40]!r}")
                fl = _schema_fields(rec.data)
            except ValueError as exc:
                raise LogCorruptError("telemetry schema", rec.name[:80], "a helideck-f64rows JSON schema",
                                      detail=f"{exc}; {path}") from None
            if schemas.setdefault(rec.id, fl) != fl:
                raise LogCorruptError("telemetry schema", rec.name[:80], f"the fields of schema {rec.id} as first "
                                      "defined in the file", detail=str(path))
        elif isinstance(rec, Channel):
            if rec.message_encoding != MESSAGE_ENCODING or rec.schema_id not in schemas:
                raise LogCorruptError("telemetry channel", rec.topic[:80], f"encoding {MESSAGE_ENCODING} with its schema",
                                      detail=str(path))
            why = _name_problem(rec.topic)
            if why:
                raise LogCorruptError("telemetry channel", rec.topic[:80], f"a name that is {why}", detail=str(path))
            ch = (rec.topic, schemas[rec.schema_id])
            if channels.setdefault(rec.id, ch) != ch:
                raise LogCorruptError("telemetry channel", rec.topic[:80], f"channel {rec.id} as first defined in "
                                      "the file", detail=str(path))
        elif isinstance(rec, Message):
            if rec.channel_id not in channels:
                raise LogCorruptError("telemetry message", rec.channel_id, "on a declared channel", detail=str(path))
            name, fl = channels[rec.channel_id]
            width = 8 * (1 + len(fl))
            if len(rec.data) % width:
                raise LogCorruptError(f"telemetry block of {name}", f"{len(rec.data)} bytes",
                                      f"a multiple of {width}", detail=str(path))
            blocks.append((name, fl, np.frombuffer(rec.data, dtype="<f8").reshape(-1, 1 + len(fl))))

    def check_summary(rec: Any) -> None:
        """A summary Schema or Channel (no CRC of ours covers it): parses as the chunks' would, and agrees
        with the definition of the same id in the chunks, if any. It never defines what a message means."""
        if isinstance(rec, Schema):
            try:
                if rec.encoding != MESSAGE_ENCODING:
                    raise ValueError("its encoding")
                fl = _schema_fields(rec.data)
            except ValueError as exc:
                raise _Bad(f"is not a helideck-f64rows schema: {exc}") from None
            if schemas.get(rec.id, fl) != fl:
                raise _Bad(f"disagrees with schema {rec.id} of the chunks")
        else:
            if rec.message_encoding != MESSAGE_ENCODING or _name_problem(rec.topic):
                raise _Bad("is not a helideck-f64rows channel")
            if rec.id in channels and (channels[rec.id][0] != rec.topic
                                       or schemas.get(rec.schema_id) != channels[rec.id][1]):
                raise _Bad(f"disagrees with channel {rec.id} of the chunks")

    # a file that ends with a Footer record (opcode, length 20, 20 bytes) and the magic was finished by the
    # Recorder: nothing in it can be torn, so a record running past its end is damage (a flipped length bit)
    foot = len(data) - len(_MCAP_MAGIC) - 29
    finished = (foot >= len(_MCAP_MAGIC) and data.endswith(_MCAP_MAGIC) and data[foot] == Opcode.FOOTER
                and data[foot + 1:foot + 9] == (20).to_bytes(8, "little"))

    def tail(why: str) -> str:
        """The note of a file that ends here; in a finished file, damage instead."""
        if finished:
            raise LogCorruptError("telemetry segment", str(path), "intact (it ends with a footer)",
                                  detail=f"{bad[1]} record at byte {bad[0]} {bad[2]}" if bad else why)
        return note or why

    phase = "header"  # -> "data" (chunks) -> "summary" (after DataEnd) -> "done" (after the footer)
    index: dict[int, list[tuple[int, int]]] | None = None  # the message index of the last whole chunk
    indexed: set[int] = set()
    prev = None  # opcode of the last record
    bad: tuple[int, str, str] | None = None  # (offset, record kind, why) of a damaged record
    complete = False
    note = ""
    pos = len(_MCAP_MAGIC)
    while phase != "done":
        if pos == len(data):
            note = tail(f"no footer: the records end at byte {pos}")
            break
        if data[pos] == 0 and not data[pos:].strip(b"\0"):  # (opcode 0 is no MCAP record: test only then)
            note = tail(f"zero-filled tail from byte {pos} of {len(data)} (a power cut)")
            break
        try:
            opcode, end, body = split(data, pos)
        except _Torn:
            note = tail(f"torn tail: the record at byte {pos} ends past the end of the file ({len(data)} bytes)")
            break
        try:
            kind = Opcode(opcode).name
        except ValueError:
            kind = f"opcode {opcode:#04x}"
        if bad is not None and opcode != Opcode.MESSAGE_INDEX:
            # a whole record (other than the damaged chunk's own message indexes) after it: not a torn tail
            at, bkind, why = bad
            raise LogCorruptError("telemetry segment", str(path), "intact before its last record",
                                  detail=f"the {bkind} record at byte {at} {why}, and a whole {kind} record "
                                         f"follows it at byte {pos}")
        try:
            if bad is not None:
                pass  # the damaged record's message indexes: they describe nothing we read
            elif phase == "header":
                if opcode != Opcode.HEADER:
                    raise _Bad("stands where the Header must be")
                parse(Header.read, body)
                phase = "data"
            elif phase == "data" and opcode == Opcode.CHUNK:
                records, index = chunk_records(decompress(parse(Chunk.read, body)))
                indexed = set()
                for r in records:
                    take(r)
            elif phase == "data" and opcode == Opcode.MESSAGE_INDEX:
                if prev not in (Opcode.CHUNK, Opcode.MESSAGE_INDEX) or index is None:
                    raise _Bad("does not follow a chunk")
                mi = parse(MessageIndex.read, body)
                if mi.channel_id in indexed or index.get(mi.channel_id) != mi.records:
                    raise _Bad("does not describe the messages of the chunk before it")
                indexed.add(mi.channel_id)
            elif phase == "data" and opcode == Opcode.DATA_END:
                parse(DataEnd.read, body)
                phase = "summary"
            elif phase == "summary" and opcode in (Opcode.SCHEMA, Opcode.CHANNEL):
                check_summary(parse(Schema.read if opcode == Opcode.SCHEMA else Channel.read, body))
            elif phase == "summary" and opcode in summary_parsers:
                parse(summary_parsers[opcode], body)
            elif phase == "summary" and opcode == Opcode.FOOTER:
                parse(Footer.read, body)
                complete, phase = True, "done"
            elif opcode == Opcode.MESSAGE:
                raise _Bad("is a message outside any chunk, which the Recorder never writes and no CRC covers")
            else:
                raise _Bad(f"stands where the Recorder never writes one (in the {phase} section)")
        except _Bad as exc:
            bad = (pos, kind, str(exc))
            note = (f"last chunk damaged ({exc})" if opcode == Opcode.CHUNK
                    else f"last record damaged (the {kind} record at byte {pos} {exc})")
            index = None
        prev = opcode
        pos = end
    if complete:
        closing = data[pos:pos + len(_MCAP_MAGIC)]
        if closing != _MCAP_MAGIC:  # (the records are all whole: a note, the segment stays complete)
            note = "closing magic cut" if _MCAP_MAGIC.startswith(closing) else "bad closing magic"
    return _SegmentData(blocks, complete, note)


@dataclass
class Recording:
    """A recording read back by :func:`open_recording` (times in the runtime's seconds).

    Attributes
    ----------
    folder : Path
    info : dict
        The ``info`` mapping of the last session (the run's inputs).
    sessions : list of dict
        Every session of ``info.json``: number, start time, settings, versions, ``info``.
    events : list of dict
        The event log, gap-free ``seq``.
    channels : dict
        ``channels[name]`` maps ``"t"`` and each field to a float64 array, in recording order.
    fields : dict
        The field names of each channel, as the files declare them.
    session_of : dict
        ``session_of[name]``: the session number of each row.
    segments : int
        Number of segment files read.
    recovered : list of str
        Segment files that ended without a footer (a crash or a disk error) and were read up to their
        last whole chunk, as ``"telemetry/NAME: why"``.
    recorder : dict
        The recorder's own counters (channel ``_recorder``: ``t`` and :data:`STATS_FIELDS`, cumulative
        per session) and ``"session"``; empty arrays if none was recorded.
    open_segments : list of str
        With ``closed_only``: the live writer's files without a footer yet, left out (``"telemetry/NAME"``).
    """

    folder: Path
    info: dict
    sessions: list[dict]
    events: list[dict]
    channels: dict[str, dict[str, np.ndarray]]
    fields: dict[str, tuple[str, ...]]
    session_of: dict[str, np.ndarray]
    segments: int
    recovered: list[str]
    recorder: dict[str, np.ndarray] = field(default_factory=dict)
    open_segments: list[str] = field(default_factory=list)

    def rows(self, channel: str) -> int:
        return int(self.channels[channel]["t"].shape[0])

    def dropped_by_session(self) -> dict[int, int]:
        """Telemetry samples the recorder dropped, per session, as it last recorded its counters."""
        out: dict[int, int] = {}
        for s, d in zip(self.recorder.get("session", []), self.recorder.get("dropped", [])):
            out[int(s)] = max(out.get(int(s), 0), int(d))
        return out


def _check_folder(folder: str | os.PathLike[str]) -> Path:
    p = Path(folder)
    if not p.is_dir():
        raise ParameterError("recording folder", str(p), "an existing folder")
    if not (p / _INFO).exists():
        raise ParameterError("recording folder", str(p), "a recording (a folder holding info.json)")
    return p


def open_recording(
    folder: str | os.PathLike[str],
    *,
    channels: Sequence[str] | None = None,
    sessions: Sequence[int] | None = None,
    closed_only: bool = False,
) -> Recording:
    """Read a recording folder (in memory), recovering torn segment tails.

    ``channels`` / ``sessions`` restrict what is decoded (files of other sessions are not read).
    ``closed_only``: while a Recorder is writing the folder (:func:`writer_alive`), its session's
    files that have no footer yet are left out (listed in ``open_segments``), so only closed files are
    read; without a live writer, a file without a footer is a torn one and is recovered as usual.

    Raises :class:`ParameterError` for a folder that is not a recording and :class:`LogCorruptError`
    for damage beyond a torn tail (a damaged record of a segment with a whole record after it, see
    :func:`_read_segment`; a broken event log inside; a bad ``info.json``), never another exception.
    """
    p = _check_folder(folder)
    info = _read_info(p)
    assert info is not None
    events = read_events(p / _EVENTS) if (p / _EVENTS).exists() else []
    want = None if channels is None else {*channels, STATS_CHANNEL}
    parts: dict[str, list[tuple[tuple[str, ...], np.ndarray]]] = {}
    sess: dict[str, list[np.ndarray]] = {}
    fields: dict[str, tuple[str, ...]] = {}
    recovered = []
    open_segments: list[str] = []
    live = (int(info["sessions"][-1]["session"]) if closed_only and info["sessions"] and writer_alive(p)
            else None)
    files = [f for f in _segment_files(p) if sessions is None or f[0] in set(sessions)]
    read = []
    for s, _, path in files:
        seg = _read_segment(path)
        if not seg.complete and s == live:
            open_segments.append(f"{_TELEMETRY}/{path.name}")
            continue
        read.append(path)
        if not seg.complete:
            recovered.append(f"{_TELEMETRY}/{path.name}: {seg.note}")
        for name, fl, arr in seg.blocks:
            if want is not None and name not in want:
                continue
            old = fields.get(name)
            if old is None:
                fields[name] = fl
            elif old != fl:  # a later session changed the channel: the union of the fields, NaN where absent
                fields[name] = old + tuple(f for f in fl if f not in old)
            parts.setdefault(name, []).append((fl, arr))
            sess.setdefault(name, []).append(np.full(arr.shape[0], s, dtype=np.int64))
    cols_of: dict[str, dict[str, np.ndarray]] = {}
    for name, blocks in parts.items():
        cols = {"t": np.concatenate([a[:, 0] for _, a in blocks])}
        for f in fields[name]:
            cols[f] = np.concatenate([a[:, 1 + bf.index(f)] if f in bf else np.full(a.shape[0], np.nan)
                                      for bf, a in blocks])
        cols_of[name] = cols
    session_of = {k: np.concatenate(v) for k, v in sess.items()}
    stats = cols_of.pop(STATS_CHANNEL, None)
    if stats is None:
        stats = {"t": np.empty(0), **{f: np.empty(0) for f in STATS_FIELDS}}
    stats["session"] = session_of.pop(STATS_CHANNEL, np.empty(0, dtype=np.int64))
    fields.pop(STATS_CHANNEL, None)
    all_sessions = list(info["sessions"])
    return Recording(
        folder=p,
        info=dict(all_sessions[-1].get("info", {})) if all_sessions else {},
        sessions=all_sessions,
        events=events,
        channels=cols_of,
        fields=fields,
        session_of=session_of,
        segments=len(read),
        recovered=recovered,
        recorder=stats,
        open_segments=open_segments,
    )


# --------------------------------------------------------------------------------------------
# export
# --------------------------------------------------------------------------------------------
_EVENT_COLUMNS = ("seq", "session", "t_mono", "t_wall", "code", "text")
_FORMATS = ("parquet", "csv")


def _event_frame(events: list[dict]):
    import pandas as pd

    rows = []
    for ev in events:
        rest = {k: v for k, v in ev.items() if k not in _EVENT_COLUMNS}
        rows.append({"seq": int(ev["seq"]), "session": ev.get("session"), "t_mono": ev.get("t_mono"),
                     "t_wall": ev.get("t_wall"), "code": ev.get("code"), "text": ev.get("text", ""),
                     "fields": json.dumps(rest, sort_keys=True, default=str)})
    df = pd.DataFrame(rows, columns=[*_EVENT_COLUMNS, "fields"])
    df["seq"] = df["seq"].astype("int64")
    df["session"] = pd.array(df["session"], dtype="Int64")
    df["t_mono"] = df["t_mono"].astype("float64")
    for c in ("t_wall", "code", "text", "fields"):
        df[c] = df[c].astype("string")
    return df


def _table_bytes(df, fmt: str) -> bytes:
    if fmt == "csv":
        # pandas writes floats with repr: the shortest text that reads back to the same float64
        return df.to_csv(index=False).encode("utf-8")
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    buf = io.BytesIO()
    pq.write_table(pa.Table.from_pandas(df, preserve_index=False), buf)
    return buf.getvalue()


def export_recording(folder: str | os.PathLike[str], out: str | os.PathLike[str], fmt: str = "parquet") -> list[Path]:
    """Export a recording to ``out/`` as one table per channel plus the events, atomically.

    Files: ``out/<channel>.<fmt>`` with columns ``session, t, <fields...>`` (float64; ``session`` int64),
    ``out/events.<fmt>`` with ``seq, session, t_mono, t_wall, code, text, fields`` (``fields`` the
    event's other keys as JSON) and ``out/manifest.json`` (rows per file, segments, recovered tails).

    Only closed files are exported: while a Recorder is writing ``folder``, the file it has open is
    left out (``open_segments`` of the manifest; export again after the run for the rest).

    Atomic as a set: every file is written (fsynced) into a hidden staging folder next to ``out``, which
    is then renamed to ``out``; a failure before that leaves ``out`` as it was. A kill leaves at most a
    staging folder (``.<out>.*.staging``), never a file at ``out``; the next export removes the staging
    folders of exports whose process is gone. ``out`` must not exist,
    or be an earlier export (it holds ``manifest.json``) or an empty folder, which is replaced.
    Returns the final paths, manifest last.
    """
    import pandas as pd

    if fmt not in _FORMATS:
        raise ParameterError("format", fmt, "one of " + ", ".join(_FORMATS))
    rec = open_recording(folder, closed_only=True)
    dest = Path(out)
    if dest.exists():
        if not dest.is_dir():
            raise ParameterError("out", str(dest), "a folder (a file of that name exists)")
        if any(dest.iterdir()) and not (dest / "manifest.json").exists():
            raise ParameterError("out", str(dest), "a new folder, an empty one or an earlier export (manifest.json)")
    if not dest.parent.is_dir():
        raise ParameterError("out", str(dest), "a path whose parent folder exists")
    names = {}
    for name in rec.channels:
        safe = re.sub(r"[^A-Za-z0-9_.-]", "_", name)
        if safe in ("events", "manifest", "recorder_stats") or safe in names.values():
            safe = f"channel_{safe}"
        names[name] = safe
    tables: list[tuple[str, bytes, int]] = []
    files: dict[str, dict[str, Any]] = {}
    for name, cols in rec.channels.items():
        df = pd.DataFrame({"session": rec.session_of[name], **cols})
        fn = f"{names[name]}.{fmt}"
        tables.append((fn, _table_bytes(df, fmt), len(df)))
        files[fn] = {"channel": name, "columns": list(df.columns), "rows": len(df)}
    if rec.recorder["t"].shape[0]:
        fn = f"recorder_stats.{fmt}"
        df = pd.DataFrame({"session": rec.recorder["session"], "t": rec.recorder["t"],
                           **{f: rec.recorder[f].astype(np.int64) for f in STATS_FIELDS}})
        tables.append((fn, _table_bytes(df, fmt), len(df)))
        files[fn] = {"table": "recorder counters", "columns": list(df.columns), "rows": len(df)}
    fn = f"events.{fmt}"
    tables.append((fn, _table_bytes(_event_frame(rec.events), fmt), len(rec.events)))
    files[fn] = {"table": "events", "columns": [*_EVENT_COLUMNS, "fields"], "rows": len(rec.events)}
    manifest = {
        "format": f"{FORMAT}-export", "table_format": fmt, "source": str(rec.folder.resolve()),
        "created_utc": _dt.datetime.now(_dt.timezone.utc).isoformat(),
        "sessions": [s["session"] for s in rec.sessions], "segments": rec.segments, "recovered": rec.recovered,
        "open_segments": rec.open_segments, "files": files,
    }
    _remove_dead_staging(dest)
    stage = Path(tempfile.mkdtemp(prefix=f".{dest.name}.{os.getpid()}.", suffix=".staging", dir=dest.parent))
    try:
        for fn, data, _ in tables:
            write_bytes(stage / fn, data)
        write_bytes(stage / "manifest.json", (json.dumps(manifest, indent=1) + "\n").encode("utf-8"))
        os.chmod(stage, 0o777 & ~_umask())
        old = None
        if dest.exists():
            old = dest.parent / f".{dest.name}.{os.getpid()}.old"
            os.rename(dest, old)
        try:
            os.rename(stage, dest)
        except OSError:
            if old is not None:
                os.rename(old, dest)
            raise
        _fsync_dir(dest.parent)
        if old is not None:
            shutil.rmtree(old, ignore_errors=True)
    except BaseException:
        shutil.rmtree(stage, ignore_errors=True)
        raise
    return [dest / fn for fn, _, _ in tables] + [dest / "manifest.json"]


def _remove_dead_staging(dest: Path) -> None:
    """Clean up after killed exports in ``dest``'s folder: ``.<name>.<pid>.*.staging`` folders of a
    process that is gone are removed; a ``.<name>.<pid>.old`` (an earlier export moved aside, the
    killed export's rename not done) is put back at ``<name>`` if that is free, and removed otherwise."""
    pat = re.compile(r"^\.(.+)\.(\d+)\.(.+\.staging|old)$")
    for q in dest.parent.iterdir():
        m = pat.match(q.name)
        if not m or not q.is_dir():
            continue
        pid = int(m.group(2))
        if pid == os.getpid():
            continue  # this process's own (a concurrent export in another thread)
        try:
            os.kill(pid, 0)
            continue  # that export is still running
        except ProcessLookupError:
            pass
        except PermissionError:
            continue  # another user's live process
        home = dest.parent / m.group(1)
        if m.group(3) == "old" and not home.exists():
            os.rename(q, home)
        else:
            shutil.rmtree(q, ignore_errors=True)


def _umask() -> int:
    m = os.umask(0)
    os.umask(m)
    return m


def _fsync_dir(d: Path) -> None:
    try:
        fd = os.open(d, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)
    except OSError:
        pass


# --------------------------------------------------------------------------------------------
# CAP 437 maxima from a recording
# --------------------------------------------------------------------------------------------
#: CAP 437: the values reported are the maximum peak levels in the 10 minutes before operations
HEAVE_WINDOW_S = 600.0


def heave_cycles_p2p(t_s: np.ndarray, heave_m: np.ndarray) -> np.ndarray:
    """Peak-to-peak heave [m] of each whole cycle, cycles cut at the up-crossings of the mean.

    CAP 437 reports heave as the peak-to-peak of a single cycle. Returns an empty array when the record
    holds no whole cycle.
    """
    h = np.asarray(heave_m, dtype=float)
    x = h - h.mean()
    up = np.flatnonzero((x[:-1] < 0.0) & (x[1:] >= 0.0)) + 1
    if up.shape[0] < 2:
        return np.empty(0)
    hi = np.maximum.reduceat(h, up)[:-1]  # the segment after the last up-crossing is not a whole cycle
    lo = np.minimum.reduceat(h, up)[:-1]
    return hi - lo


def cap437_from_recording(
    folder: str | os.PathLike[str] | Recording,
    *,
    channel: str = "deck",
    limit_set: str | os.PathLike[str] = "cap437",
    night: bool = False,
    session: int | None = None,
    dt_s: float | None = None,
    max_gap_s: float = 1.0,
    status_ok: float | None = 0.0,
) -> dict[str, Any]:
    """Recompute the helideck motion maxima of a recorded channel against a limit set.

    ``channel`` needs the fields ``roll``, ``pitch`` [rad] and ``heave`` [m]: ``deck`` (the landing deck)
    or ``mru`` (the ship's, uncompensated). The samples (of ``session``, or of all sessions) are sorted
    by time and evaluated by :func:`helideck.studies.limits.evaluate_limits`, the heave rate being
    ``numpy.gradient`` of the heave. Maxima (pitch, roll, inclination) are taken on the samples as
    recorded, even when unevenly spaced. The windowed RMS criteria (the significant heave rate) count
    samples, so when the spacing is not uniform (loop jitter, dropped telemetry), or ``dt_s`` is given,
    they are evaluated on the samples linearly interpolated onto a uniform grid of ``dt_s`` (default:
    the median spacing). The output says which (``resampled``, ``on_grid``, ``resampling``).

    Returns a JSON-ready dict: per criterion the worst windowed value over the record and the latest
    (the window ending at the last sample: what CAP 437 reports before operations), limits and status,
    in the limit file's units (deg, m/s); the largest single-cycle heave peak-to-peak of the last
    10 minutes (and rounded up to the metre, as CAP 437 reports it); gaps longer than ``max_gap_s``.

    A channel with a ``status`` field (``mru``: the runtime's MRU verdict, 0 = valid) contributes only
    its rows with ``status == status_ok``; ``status_ok=None`` keeps every row. The excluded rows are
    counted in the output (``samples_excluded_status``) and leave gaps like dropped telemetry.
    """
    from helideck.studies.limits import evaluate_limits, load_limit_set

    rec = folder if isinstance(folder, Recording) else open_recording(
        folder, channels=[channel], sessions=None if session is None else [int(session)])
    if channel not in rec.channels:
        raise ParameterError("channel", channel, "a recorded channel: " + (", ".join(sorted(rec.channels)) or "none"))
    cols = rec.channels[channel]
    need = ("roll", "pitch", "heave")
    missing = [f for f in need if f not in cols]
    if missing:
        raise ParameterError(f"fields of {channel}", ", ".join(rec.fields[channel]), "roll, pitch and heave")
    if max_gap_s <= 0 or not math.isfinite(max_gap_s):
        raise ParameterError("max_gap_s", max_gap_s, "a finite number > 0 s")
    sel = np.ones(cols["t"].shape[0], dtype=bool)
    if session is not None:
        sel = rec.session_of[channel] == int(session)
    excluded = 0
    if status_ok is not None and "status" in cols:
        good = cols["status"] == float(status_ok)
        excluded = int((sel & ~good).sum())
        sel = sel & good
    data = np.column_stack([cols["t"][sel], *(cols[f][sel] for f in need)])
    data = data[np.isfinite(data).all(axis=1)]
    data = data[np.argsort(data[:, 0], kind="stable")]
    if data.shape[0]:
        keep = np.concatenate(([True], np.diff(data[:, 0]) > 0))  # drop repeated times
        data = data[keep]
    if data.shape[0] < 2:
        raise ParameterError(f"samples of {channel}", int(data.shape[0]), "at least 2 with finite values")
    t, roll, pitch, heave = data.T
    d = np.diff(t)
    dt_med = float(np.median(d))
    uniform = bool(np.max(np.abs(d - dt_med)) <= 1e-6 * dt_med)
    gaps = [{"t_start_s": float(t[i]), "t_end_s": float(t[i + 1]), "length_s": float(d[i])}
            for i in np.flatnonzero(d > max_gap_s)]
    ls = load_limit_set(limit_set, night=night)
    # maxima on the samples as recorded (evaluate_limits handles uneven spacing, and interpolation
    # could only shave peaks); windowed RMS statistics count samples, so they need a uniform grid
    rep = evaluate_limits(t, roll, pitch, heave_m=heave, limit_set=ls)
    chosen = list(rep.results)
    resampled = dt_s is not None or not uniform
    on_grid: list[str] = []
    step = dt_med
    note = "samples uniform: every criterion evaluated on the samples as recorded"
    if resampled:
        step = float(dt_s) if dt_s is not None else dt_med
        if not (math.isfinite(step) and step > 0):
            raise ParameterError("dt_s", dt_s, "a finite number > 0 s")
        grid = t[0] + step * np.arange(int(math.floor((t[-1] - t[0]) / step + 1e-9)) + 1)
        g = evaluate_limits(grid, *(np.interp(grid, t, x) for x in (roll, pitch, heave)), limit_set=ls)
        for k, r in enumerate(g.results):
            if r.criterion.statistic != "max":
                chosen[k] = r
                on_grid.append(r.criterion.key)
        why = (f"irregular sample times (spacing {float(d.min()):.6g}..{float(d.max()):.6g} s)" if not uniform
               else "a grid was asked for")
        note = (f"{why}: maxima on the samples as recorded; {', '.join(on_grid) or 'no criterion'} on the "
                f"samples linearly interpolated onto a uniform {step:.6g} s grid")
        if gaps:
            note += f"; {len(gaps)} gap(s) longer than {max_gap_s:g} s interpolated across (see gaps)"
    criteria = {}
    for r in chosen:
        dct = r.to_dict()
        dct["latest"] = float(r.values[-1]) / r.criterion.display_factor
        dct["latest_status"] = ("red" if r.values[-1] > r.criterion.limit else
                                "amber" if r.values[-1] > r.criterion.amber_threshold else "green")
        dct["on_grid"] = r.criterion.key in on_grid
        criteria[r.criterion.key] = dct
    order = {"green": 0, "amber": 1, "red": 2}
    last = t >= t[-1] - HEAVE_WINDOW_S
    p2p = heave_cycles_p2p(t[last], heave[last])
    p2p_max = float(p2p.max()) if p2p.shape[0] else float(heave[last].max() - heave[last].min())
    return {
        "channel": channel,
        "session": session,
        "limit_set": rep.limit_set,
        "condition": rep.condition,
        "status": max((r.status for r in chosen), key=order.__getitem__),
        "window_complete": all(r.window_complete for r in chosen),
        "t_start_s": float(t[0]),
        "t_end_s": float(t[-1]),
        "duration_s": rep.duration_s,
        "samples_recorded": int(data.shape[0]),
        "samples_excluded_status": excluded,
        "samples_evaluated": rep.n_samples,
        "resampled": resampled,
        "on_grid": on_grid,
        "dt_s": step,
        "resampling": note,
        "gaps": gaps,
        "criteria": criteria,
        "heave_p2p_max_m": p2p_max,
        "heave_p2p_cycles": int(p2p.shape[0]),
        "heave_p2p_reported_m": float(math.ceil(p2p_max - 1e-9)),
        "heave_window_s": HEAVE_WINDOW_S,
    }
