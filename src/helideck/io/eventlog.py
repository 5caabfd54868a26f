"""The runtime's event log (issue 9, part 6): append-only, one fsync per event, gap-free sequence numbers.

Format: JSON Lines, UTF-8, one event per line::

    {"seq": 17, "t_mono": 12.345, "t_wall": "2026-12-17T03:04:05.678901+00:00", "code": "STOP", ...,
     "crc": "1c291ca3"}

``crc`` is the CRC-32 (zlib) of the line's JSON without the ``crc`` key (sorted keys, compact), so a
torn or corrupted line is recognised. Why JSON Lines and not the telemetry's chunked container: events
are rare and must each be durable on their own; a line appended with ``O_APPEND`` and fsynced before
:meth:`EventLog.append` returns is exactly that, readable by any tool, and recoverable by truncating an
unterminated last line.

**Durability.** :meth:`EventLog.append` returns only after ``os.write`` of the whole line and
``os.fsync`` of the file: an event it returned for is on the disk. A process killed during the write
leaves at most one unterminated (or CRC-failing) last line, of an event whose ``append`` had not
returned; :class:`EventLog` (re)opening the file truncates that tail and continues the numbering after
the last complete event, so the sequence stays gap-free across crashes.

**Never blocking the loop** is the recorder's job (it writes events from its own thread with an
unbounded queue, and drops only telemetry); this class does the durable write itself.
"""

from __future__ import annotations

import datetime as _dt
import json
import os
import zlib
from pathlib import Path
from typing import Any, Iterator, Mapping

from helideck.errors import ParameterError

__all__ = ["EventLog", "read_events", "LogCorruptError"]


class LogCorruptError(ParameterError):
    """An event log that is damaged in its middle (not only a torn tail), or has a gap."""


def _crc(obj: Mapping[str, Any]) -> str:
    body = json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False)
    return f"{zlib.crc32(body.encode('utf-8')) & 0xFFFFFFFF:08x}"


def _line(obj: Mapping[str, Any]) -> bytes:
    full = dict(obj)
    full["crc"] = _crc(obj)
    return (json.dumps(full, sort_keys=True, separators=(",", ":"), ensure_ascii=False) + "\n").encode("utf-8")


def _parse(raw: bytes) -> dict | None:
    """The event of one complete line, or None if it is torn or corrupt."""
    try:
        obj = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError):
        return None
    if not isinstance(obj, dict) or "crc" not in obj or "seq" not in obj:
        return None
    crc = obj.pop("crc")
    return obj if crc == _crc(obj) else None


def _scan(path: Path) -> tuple[list[dict], int]:
    """The valid events and the byte offset where the valid part ends (a torn tail after it)."""
    data = path.read_bytes() if path.exists() else b""
    events, good_end, pos = [], 0, 0
    while pos < len(data):
        nl = data.find(b"\n", pos)
        if nl < 0:  # an unterminated last line: a write that did not finish
            break
        ev = _parse(data[pos:nl])
        if ev is None:
            rest = data[nl + 1:]
            if rest.strip():  # damage with complete events after it: not a torn tail
                raise LogCorruptError("event log", str(path), "intact before its last line",
                                      f"line at byte {pos} fails its CRC and events follow it")
            break
        events.append(ev)
        pos = nl + 1
        good_end = pos
    for i, ev in enumerate(events):
        if ev["seq"] != (events[0]["seq"] if i == 0 else events[i - 1]["seq"] + 1):
            raise LogCorruptError("event log", str(path), "gap-free sequence numbers",
                                  f"seq {events[i - 1]['seq']} is followed by {ev['seq']}")
    return events, good_end


def read_events(path: str | Path) -> list[dict]:
    """The events of a log (a torn last line is left out); :class:`LogCorruptError` if damaged inside."""
    p = Path(path)
    if not p.exists():
        raise ParameterError("event log", str(p), "an existing file")
    return _scan(p)[0]


class EventLog:
    """An append-only, fsynced event log (module docstring).

    Opening recovers the file: a torn last line is truncated, and the numbering continues after the
    last complete event (``first_seq`` for a new file). Not thread-safe: one writer thread owns it.
    """

    def __init__(self, path: str | Path, *, first_seq: int = 0) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        events, good_end = _scan(self.path)
        self.recovered_torn_bytes = 0
        if self.path.exists() and self.path.stat().st_size > good_end:
            self.recovered_torn_bytes = self.path.stat().st_size - good_end
            with open(self.path, "r+b") as f:
                f.truncate(good_end)
                f.flush()
                os.fsync(f.fileno())
        self.next_seq = events[-1]["seq"] + 1 if events else int(first_seq)
        self._fd = os.open(self.path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o644)
        # the directory entry of a new file is durable too
        dfd = os.open(self.path.parent, os.O_RDONLY)
        try:
            os.fsync(dfd)
        finally:
            os.close(dfd)

    def append(self, code: str, text: str = "", *, t_mono: float | None = None, **fields: Any) -> int:
        """Write one event durably; returns its sequence number once it is on disk."""
        if self._fd < 0:
            raise ParameterError("event log", str(self.path), "open (it was closed)")
        if not code or not isinstance(code, str):
            raise ParameterError("code", code, "a non-empty string")
        ev = {"seq": self.next_seq, "code": code, "text": str(text),
              "t_mono": float(t_mono) if t_mono is not None else None,
              "t_wall": _dt.datetime.now(_dt.timezone.utc).isoformat(), **fields}
        data = _line(ev)
        start = os.fstat(self._fd).st_size  # one writer: where this line begins
        try:
            n = 0
            while n < len(data):  # O_APPEND: each write lands at the end; a partial write is continued
                n += os.write(self._fd, data[n:])
            os.fsync(self._fd)
        except BaseException:
            # not acknowledged: take the partial or unsynced line back, so that a retry neither writes
            # after a torn line (damage inside) nor repeats a sequence number
            try:
                os.ftruncate(self._fd, start)
            except OSError:
                pass  # the torn tail is then truncated when the log is next opened
            raise
        self.next_seq += 1
        return ev["seq"]

    def close(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1

    def __enter__(self) -> "EventLog":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def __iter__(self) -> Iterator[dict]:
        return iter(read_events(self.path))
