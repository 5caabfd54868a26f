"""The crash-safe recorder (issue 9, part 6): round trip, kill -9, slow and full disk, export, CAP 437, CLI."""

import errno
import gc
import json
import math
import os
import random
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from helideck.errors import ParameterError
from helideck.io import eventlog as eventlog_mod
from helideck.io import recorder as recorder_mod
from helideck.io.eventlog import LogCorruptError, read_events
from helideck.io.recorder import (
    Recorder,
    SegmentIO,
    cap437_from_recording,
    export_recording,
    heave_cycles_p2p,
    open_recording,
)

CLI = Path(sys.executable).with_name("helideck")
LEGS = ["L1", "L2", "L3", "v1", "v2", "v3", "F1", "F2", "F3", "Lcmd1", "Lcmd2", "Lcmd3"]
MRU = ["roll", "pitch", "heave", "yaw", "status"]
DECK = ["roll", "pitch", "heave"]


def _bits(a):
    return np.ascontiguousarray(a, dtype="<f8").view("<u8")


def _pace(t0, i, dt=1e-3):
    while time.perf_counter() - t0 < i * dt:
        time.sleep(0.0002)


# ------------------------------------------------------------------------------------------------
# round trip
# ------------------------------------------------------------------------------------------------
def _signals(i):
    """Known values for tick i, exactly representable, with the awkward floats."""
    mru = np.array([math.sin(0.001 * i), -0.0 if i % 2 else 0.0, 5e-324 * (i % 3), 1e308 * (-1) ** i, float(i % 4)])
    deck = np.array([i / 3.0, -i / 7.0, np.nextafter(1.0, 2.0) * i])
    legs = np.array([i + j / 16.0 for j in range(12)])
    return mru, deck, legs


def test_round_trip_bits_times_and_field_names(tmp_path):
    from mcap.reader import make_reader

    folder = tmp_path / "rec"
    n = 2000  # 2 s at 1 kHz, 3 channels; file_s=0.4 s so the data spans several segment files
    t = 1234.5 + np.arange(n) * 1e-3 + np.random.default_rng(1).uniform(0, 2e-4, n)  # jittered times
    with Recorder(folder, file_s=0.4, info={"design": "prototype", "kp": 3.0}) as rec:
        rec.add_channel("mru", MRU)
        rec.add_channel("deck", DECK)
        rec.add_channel("legs", LEGS)
        t0 = time.perf_counter()
        for i in range(n):
            mru, deck, legs = _signals(i)
            assert rec.record("mru", t[i], mru)
            assert rec.record("deck", float(t[i]), list(deck))  # a list works as well as an array
            assert rec.record("legs", t[i], legs)
            _pace(t0, i + 1)
    st = rec.stats
    assert st["records"] == 3 * n and st["dropped"] == 0 and st["write_errors"] == 0 and st["segments"] >= 4
    r = open_recording(folder)
    assert r.recovered == [] and r.segments == st["segments"] and r.info == {"design": "prototype", "kp": 3.0}
    assert r.fields == {"mru": tuple(MRU), "deck": tuple(DECK), "legs": tuple(LEGS)}
    sig = [_signals(i) for i in range(n)]
    for k, (name, fields) in enumerate((("mru", MRU), ("deck", DECK), ("legs", LEGS))):
        ch = r.channels[name]
        assert np.array_equal(_bits(ch["t"]), _bits(t))
        want = np.array([s[k] for s in sig])
        for j, f in enumerate(fields):
            assert np.array_equal(_bits(ch[f]), _bits(want[:, j])), (name, f)
    # the files describe themselves: read one with the mcap library alone and decode it with numpy
    seg = sorted((folder / "telemetry").glob("*.mcap"))[1]
    with open(seg, "rb") as fh:
        reader = make_reader(fh)
        schemas = {s.name: json.loads(s.data) for s in reader.get_summary().schemas.values()}
        assert schemas["helideck.legs"]["columns"] == ["t", *LEGS]
        msgs = [(c.topic, m) for _, c, m in reader.iter_messages(topics=["deck"])]
    rows = np.concatenate([np.frombuffer(m.data, "<f8").reshape(-1, 4) for _, m in msgs])
    i0 = int(np.searchsorted(t, rows[0, 0]))
    assert np.array_equal(_bits(rows[:, 0]), _bits(t[i0:i0 + len(rows)]))
    assert np.array_equal(_bits(rows[:, 1]), _bits([sig[i][1][0] for i in range(i0, i0 + len(rows))]))


def test_every_closed_file_has_summary_statistics_equal_to_the_writers_counts_and_rotates_by_size(tmp_path):
    """C2. 1.5 s at 1 kHz on 3 channels, a new file every 16 KiB (rotation by size; by time off). Every
    file, read with the mcap library alone (not the project's reader), has a footer and a summary
    with CRCs checked, and its Statistics record equals what its chunks hold: the message count, and
    the count per channel. Summed over the files, the rows of each channel equal what the writer
    recorded (its ``records`` counter). Every file but the last was closed at >= 16 KiB, none
    exceeds it by more than one chunk and a summary."""
    from mcap.reader import make_reader

    folder = tmp_path / "rec"
    n, limit = 1500, 16384
    with Recorder(folder, file_s=600.0, file_bytes=limit, flush_s=0.05) as rec:
        rec.add_channel("mru", MRU)
        rec.add_channel("deck", DECK)
        rec.add_channel("legs", LEGS)
        t0 = time.perf_counter()
        for i in range(n):
            mru, deck, legs = _signals(i)
            rec.record("mru", 10.0 + i * 1e-3, mru)
            rec.record("deck", 10.0 + i * 1e-3, deck)
            rec.record("legs", 10.0 + i * 1e-3, legs)
            _pace(t0, i + 1)
    st = rec.stats
    assert st["records"] == 3 * n and st["dropped"] == 0 and st["write_errors"] == 0
    files = sorted((folder / "telemetry").glob("*.mcap"))
    assert len(files) == st["segments"] >= 4
    rows = {"mru": 0, "deck": 0, "legs": 0}
    width = {"mru": 1 + len(MRU), "deck": 1 + len(DECK), "legs": 1 + len(LEGS)}
    for k, path in enumerate(files):
        with open(path, "rb") as fh:
            reader = make_reader(fh, validate_crcs=True)
            summary = reader.get_summary()
            assert summary is not None and summary.statistics is not None, path.name
            per_channel: dict[int, int] = {}
            topic_of = {}
            for _, ch, msg in reader.iter_messages():
                per_channel[ch.id] = per_channel.get(ch.id, 0) + 1
                topic_of[ch.id] = ch.topic
                if ch.topic in rows:
                    rows[ch.topic] += len(msg.data) // (8 * width[ch.topic])
        stats = summary.statistics
        assert stats.message_count == sum(per_channel.values()), path.name
        assert {c: m for c, m in stats.channel_message_counts.items() if m} == per_channel, path.name
        size = path.stat().st_size
        if k < len(files) - 1:
            assert size >= limit, (path.name, size)
        assert size < limit + 12000, (path.name, size)  # one 50 ms chunk of 3 channels + the summary
    assert rows == {"mru": n, "deck": n, "legs": n}
    assert sum(rows.values()) == st["records"]
    r = open_recording(folder)
    assert r.recovered == [] and all(r.rows(c) == n for c in rows)
    with pytest.raises(ParameterError, match="file_bytes"):
        Recorder(tmp_path / "bad", file_bytes=100)


def test_bad_calls_and_sessions_in_one_folder(tmp_path):
    folder = tmp_path / "rec"
    with Recorder(folder) as rec:
        rec.add_channel("deck", DECK)
        with pytest.raises(ParameterError, match="channel"):
            rec.record("nope", 0.0, [1.0])
        with pytest.raises(ParameterError, match="3"):
            rec.record("deck", 0.0, [1.0, 2.0])
        with pytest.raises(ParameterError):
            rec.add_channel("deck", ["roll"])
        assert rec.record("deck", 1.0, [1.0, 2.0, 3.0])
        assert [rec.event("A"), rec.event("B", "text", axis=2)] == [0, 1]
    assert rec.record("deck", 2.0, [0.0, 0.0, 0.0]) is False  # closed: dropped, counted, no exception
    rec.close()  # idempotent
    with Recorder(folder) as rec2:  # a restarted runtime appends session 2; numbering continues
        rec2.add_channel("deck", DECK)
        rec2.record("deck", 5.0, [4.0, 5.0, 6.0])
        assert rec2.event("C") == 2 and rec2.session == 2
    r = open_recording(folder)
    assert [e["seq"] for e in r.events] == [0, 1, 2] and [e["session"] for e in r.events] == [1, 1, 2]
    assert r.channels["deck"]["t"].tolist() == [1.0, 5.0] and r.session_of["deck"].tolist() == [1, 2]
    assert len(r.sessions) == 2 and r.events[1]["axis"] == 2
    (tmp_path / "other").mkdir()
    (tmp_path / "other" / "notes.txt").write_text("x")
    with pytest.raises(ParameterError, match="existing recording"):
        Recorder(tmp_path / "other")
    with pytest.raises(ParameterError, match="recording"):
        open_recording(tmp_path / "other")
    with pytest.raises(ParameterError, match="existing folder"):
        open_recording(tmp_path / "missing")


# ------------------------------------------------------------------------------------------------
# torn and damaged segments
# ------------------------------------------------------------------------------------------------
def _chunk_spans(path):
    from mcap.reader import make_reader

    with open(path, "rb") as fh:
        return [(c.chunk_start_offset, c.chunk_length) for c in make_reader(fh).get_summary().chunk_indexes]


def test_torn_segment_recovers_a_prefix_and_damage_inside_raises(tmp_path):
    folder = tmp_path / "rec"
    with Recorder(folder, file_s=100.0) as rec:
        rec.add_channel("deck", DECK)
        t0 = time.perf_counter()
        for i in range(600):  # 0.6 s at 1 kHz: ~6 chunks in one file
            rec.record("deck", i * 1e-3, [i, -i, 0.5 * i])
            _pace(t0, i + 1)
    seg = next((folder / "telemetry").glob("*.mcap"))
    data = seg.read_bytes()
    spans = _chunk_spans(seg)
    assert len(spans) >= 3
    cuts = sorted(set(np.linspace(0, len(data), 41).astype(int).tolist()
                      + [s + d for s, n in spans for d in (-1, 0, 1, n - 1, n, n + 1)]))
    full = open_recording(folder).channels["deck"]
    work = tmp_path / "work"
    counts = {}
    for cut in cuts:
        shutil.rmtree(work, ignore_errors=True)
        shutil.copytree(folder, work)
        (work / "telemetry" / seg.name).write_bytes(data[:cut])
        r = open_recording(work)  # never raises for a torn tail
        got = r.channels.get("deck", {"t": np.empty(0)})["t"]
        assert np.array_equal(got, full["t"][: len(got)]), cut  # a prefix of what was written
        counts[cut] = len(got)
        assert (r.recovered == []) == (cut == len(data)), cut
    # a chunk counts whole or not at all: one byte short of its end gives what the chunks before gave
    ends = [s + n for s, n in spans]
    for k, end in enumerate(ends):
        assert counts[end - 1] == (counts[ends[k - 1]] if k else 0) < counts[end], k
    assert counts[len(data)] == len(full["t"]) == 600
    # a flipped byte inside the first chunk, whole chunks after it: damage, not a torn tail
    s0, n0 = spans[0]
    bad = bytearray(data)
    bad[s0 + n0 // 2] ^= 0xFF
    (work / "telemetry" / seg.name).write_bytes(bytes(bad))
    with pytest.raises(LogCorruptError, match="CRC"):
        open_recording(work)
    # the same flip in the last chunk of a finished file: damage too (the footer follows it)
    sl, nl = spans[-1]
    bad = bytearray(data)
    bad[sl + nl // 2] ^= 0xFF
    (work / "telemetry" / seg.name).write_bytes(bytes(bad))
    with pytest.raises(LogCorruptError, match="CRC"):
        open_recording(work)
    # ... but in the last chunk of a file without footer (a crash during that write, with or without
    # its message indexes): a torn tail, read up to the chunk before it
    from mcap.records import DataEnd
    from mcap.stream_reader import StreamReader

    stream = recorder_mod._StrictBytes(data)
    data_end = next(pos for rec in StreamReader(stream, emit_chunks=True).records
                    if isinstance(rec, DataEnd) for pos in [stream.pos])
    assert data_end - 13 > sl + nl  # message indexes lie between the last chunk and DataEnd (13 bytes)
    for end in (sl + nl, data_end - 13):
        (work / "telemetry" / seg.name).write_bytes(bytes(bad[:end]))
        r = open_recording(work)
        assert len(r.recovered) == 1 and "damaged" in r.recovered[0], r.recovered
        got = r.channels["deck"]["t"]
        assert 0 < len(got) < len(full["t"]) and np.array_equal(got, full["t"][: len(got)])


# ------------------------------------------------------------------------------------------------
# damaged segments found by fuzzing (docs/fuzzing.md, "Findings"): the reader's LogCorruptError or a
# torn tail, never another exception, never data that no CRC covers
# ------------------------------------------------------------------------------------------------
_MAGIC = b"\x89MCAP0\r\n"


def _raw(opcode, body):
    import struct

    return struct.pack("<BQ", opcode, len(body)) + body


def _rec_bytes(rec):
    from mcap.data_stream import RecordBuilder

    rb = RecordBuilder()
    rec.write(rb)
    return rb.end()


def _header(library=b"test"):
    import struct

    return _raw(0x01, struct.pack("<I", 0) + struct.pack("<I", len(library)) + library)


def _schema_rec(data, sid=1, encoding="helideck-f64rows"):
    from mcap.records import Schema

    return _rec_bytes(Schema(id=sid, name="s", encoding=encoding, data=data))


def _channel_rec(cid=1, sid=1, topic="x"):
    """A Channel record; ``topic`` may be bytes that are not UTF-8."""
    import struct

    topic = topic.encode() if isinstance(topic, str) else topic
    enc = b"helideck-f64rows"
    return _raw(0x04, struct.pack("<HHI", cid, sid, len(topic)) + topic + struct.pack("<I", len(enc)) + enc
                + struct.pack("<I", 0))


def _message_rec(rows, cid=1, log_time=0):
    from mcap.records import Message

    return _rec_bytes(Message(channel_id=cid, sequence=0, log_time=log_time, publish_time=0,
                              data=np.asarray(rows, dtype="<f8").tobytes()))


def _chunk(*records, crc=None):
    """An uncompressed chunk of ``records`` (raw bytes) with its CRC (or ``crc``) and its message indexes."""
    import struct
    import zlib

    from mcap.records import Chunk, MessageIndex

    content = b"".join(records)
    out = _rec_bytes(Chunk(compression="", data=content, message_start_time=0, message_end_time=0,
                           uncompressed_crc=zlib.crc32(content) if crc is None else crc,
                           uncompressed_size=len(content)))
    index, pos = {}, 0
    while pos < len(content):
        (length,) = struct.unpack_from("<Q", content, pos + 1)
        if content[pos] == 0x05:
            cid, _, log_time = struct.unpack_from("<HIQ", content, pos + 9)
            index.setdefault(cid, []).append((log_time, pos))
        pos += 9 + length
    return out + b"".join(_rec_bytes(MessageIndex(cid, recs)) for cid, recs in index.items())


def _segment(*records, footer=True, library=b"test"):
    """Magic, a header, ``records`` (raw bytes) and, with ``footer``, DataEnd, footer and magic."""
    from mcap.records import DataEnd, Footer

    tail = _rec_bytes(DataEnd(0)) + _rec_bytes(Footer(0, 0, 0)) + _MAGIC if footer else b""
    return _MAGIC + _header(library) + b"".join(records) + tail


_GOOD_SCHEMA = json.dumps({"fields": ["roll"]}).encode()


def _good_chunk(t=1.0):
    return _chunk(_schema_rec(_GOOD_SCHEMA), _channel_rec(), _message_rec([[t, 0.5]]))


@pytest.fixture
def one_segment(tmp_path):
    """A recording (info.json, event log) by the Recorder, and a function that replaces its one segment
    file with given bytes and opens the recording."""
    folder = tmp_path / "rec"
    with Recorder(folder, stats_s=1000.0) as rec:
        rec.add_channel("mru", ["roll"])
        rec.record("mru", 1.0, [0.1])
    (seg,) = (folder / "telemetry").iterdir()

    def read(data):
        seg.write_bytes(data)
        return open_recording(folder)

    read.seg = seg
    return read


def test_reader_good_hand_made_segment_reads(one_segment):
    """The hand-made segments of the tests below are read as the Recorder's are when nothing is wrong."""
    r = one_segment(_segment(_good_chunk(1.0), _chunk(_message_rec([[2.0, 0.25], [3.0, 0.75]]))))
    assert r.channels["x"]["t"].tolist() == [1.0, 2.0, 3.0] and r.channels["x"]["roll"].tolist() == [0.5, 0.25, 0.75]
    assert r.recovered == [] and r.fields["x"] == ("roll",)


def test_reader_strings_not_utf8_are_damage_not_unicode_errors(one_segment):
    """Finding mcap-utf8-string: a string field of mcap's records (header library, chunk compression, channel
    topic, ...) that is not UTF-8 raised UnicodeDecodeError out of open_recording. Damage before the end is
    LogCorruptError; as the file's last record (a crash's tail), a torn tail."""
    import struct

    with pytest.raises(LogCorruptError, match="HEADER record at byte 8 does not parse .UnicodeDecodeError"):
        one_segment(_segment(_good_chunk(), library=b"\xc3("))
    with pytest.raises(LogCorruptError, match="CHUNK record .* does not parse .UnicodeDecodeError"):
        # the chunk's compression field
        chunk = bytearray(_good_chunk())
        comp_at = 9 + 8 + 8 + 8 + 4  # opcode+length, start, end, size, crc: then the compression's length
        assert struct.unpack_from("<I", chunk, comp_at)[0] == 0
        chunk[comp_at:comp_at + 4] = struct.pack("<I", 1)
        chunk[comp_at + 4:comp_at + 4] = b"\xff"
        chunk[1:9] = struct.pack("<Q", struct.unpack_from("<Q", chunk, 1)[0] + 1)
        one_segment(_segment(bytes(chunk)))
    with pytest.raises(LogCorruptError, match="CHUNK record .*UnicodeDecodeError"):
        # a channel topic inside a chunk whose CRC is right: the chunk does not parse, records follow it
        one_segment(_segment(_chunk(_schema_rec(_GOOD_SCHEMA), _channel_rec(topic=b"\xc3("),
                                    _message_rec([[1.0, 2.0]]))))
    # the last record of a file without footer: a torn tail, the chunks before it kept
    r = one_segment(_segment(_good_chunk(), _chunk(_schema_rec(_GOOD_SCHEMA, sid=2),
                                                   _channel_rec(cid=2, sid=2, topic=b"\xff"),
                                                   _message_rec([[5.0, 1.0]], cid=2)), footer=False))
    assert r.channels["x"]["t"].tolist() == [1.0] and "damaged" in r.recovered[0], r.recovered
    r = one_segment(_MAGIC + _header(b"\xc3("))
    assert r.channels == {} and "damaged" in r.recovered[0] and "UnicodeDecodeError" in r.recovered[0]


@pytest.mark.parametrize("schema, why", [
    (b"[" * 1500, "nested"),  # finding mcap-deep-schema-json: RecursionError before
    (b'{"fields":["a"],"x":' + b"[" * 5000 + b"]" * 5000 + b"}", "nested"),
    (b'{"fields":' + b"1" * 4400 + b"}", "not JSON"),  # finding mcap-schema-int-digits: ValueError before
    (b'{"fields":["a"],"n":' + b"9" * 5000 + b"}", "not JSON"),
])
def test_reader_refuses_schema_json_it_cannot_parse_safely(one_segment, schema, why):
    """Findings mcap-deep-schema-json and mcap-schema-int-digits: a schema's JSON nested deeper than the
    reader allows (checked before parsing, no recursion) or holding an integer beyond the interpreter's digit
    limit is LogCorruptError, not RecursionError or a plain ValueError."""
    with pytest.raises(LogCorruptError, match="telemetry schema .*" + why):
        one_segment(_segment(_chunk(_schema_rec(schema), _channel_rec(), _message_rec([[1.0, 2.0]]))))


_BAD_FIELDS = [[{}], ["t"], ["session"], ["roll", "t"], ["a", "a"], [], [1], [""], [None], ["a\nb"], ["\x00"],
               ["x" * 129], "roll", {"roll": 1}, None]


@pytest.mark.parametrize("fields", _BAD_FIELDS, ids=repr)
def test_reader_refuses_schema_fields_the_recorder_cannot_write(one_segment, tmp_path, fields):
    """Finding mcap-schema-field-names: the schema's ``fields`` were taken as they are ([{}] made
    open_recording raise TypeError, ["t"] replaced the time column). Now: a list of unique non-empty printable
    names of at most 128 characters, none of them 't' or 'session' (the reader's own columns); otherwise
    LogCorruptError. add_channel refuses the same names, so the Recorder never writes such a file."""
    schema = json.dumps({"fields": fields} if fields is not None else {"columns": ["t"]}).encode()
    width = len(fields) if isinstance(fields, list) else 1
    with pytest.raises(LogCorruptError, match="telemetry schema"):
        one_segment(_segment(_chunk(_schema_rec(schema), _channel_rec(), _message_rec([[1.0] * (1 + width)]))))
    if isinstance(fields, list):
        with Recorder(tmp_path / "w") as rec, pytest.raises(ParameterError, match="fields of deck"):
            rec.add_channel("deck", fields)


def test_reader_and_recorder_agree_on_names(one_segment, tmp_path):
    """The longest and least usual names the Recorder takes read back as written; one past the bound is refused
    by both."""
    long_name, odd = "f" * recorder_mod.MAX_NAME_CHARS, "roll rate [rad/s], ψ"
    with Recorder(tmp_path / "names") as rec:
        rec.add_channel("c" * recorder_mod.MAX_NAME_CHARS, [long_name, odd])
        rec.record("c" * recorder_mod.MAX_NAME_CHARS, 1.0, [1.0, 2.0])
        for bad_name in ("c" * (recorder_mod.MAX_NAME_CHARS + 1), "a\tb", "", "_x"):
            with pytest.raises(ParameterError, match="channel"):
                rec.add_channel(bad_name, ["a"])
    r = open_recording(tmp_path / "names")
    assert r.fields["c" * recorder_mod.MAX_NAME_CHARS] == (long_name, odd)
    with pytest.raises(LogCorruptError, match="telemetry channel"):  # a topic the Recorder would refuse
        one_segment(_segment(_chunk(_schema_rec(_GOOD_SCHEMA), _channel_rec(topic="a\x00"), _message_rec([[1.0, 2.0]]))))


def test_reader_never_returns_a_message_outside_a_chunk(one_segment):
    """Finding mcap-unchunked-message: the reader took Message records outside any chunk, which the Recorder
    never writes and no CRC covers (one flipped opcode bit, a MessageIndex's 0x07 turned 0x05, read its bytes
    as a valid block). Such a record is damage: LogCorruptError before the end, a torn tail at it."""
    loose = _message_rec([[9.0, 9.0]])
    with pytest.raises(LogCorruptError, match="outside any chunk"):
        one_segment(_segment(_good_chunk(), loose, _chunk(_message_rec([[2.0, 0.5]]))))
    with pytest.raises(LogCorruptError, match="outside any chunk"):
        one_segment(_segment(_good_chunk(), loose))  # a finished file: the footer follows it
    r = one_segment(_segment(_good_chunk(), loose, footer=False))  # the last record of a crashed file
    assert r.channels["x"]["t"].tolist() == [1.0] and "outside any chunk" in r.recovered[0], r.recovered
    # a Schema or Channel outside a chunk may not redefine what the chunks' messages mean
    with pytest.raises(LogCorruptError, match="CHANNEL"):
        one_segment(_segment(_good_chunk(), _channel_rec(cid=1, sid=1, topic="y"), _chunk(_message_rec([[2.0, 0.5]]))))


def test_reader_checks_every_chunk_crc_even_a_stored_zero(one_segment):
    """mcap skips the CRC check of a chunk whose stored CRC is 0: the reader does not (a CRC of 0 is then
    only right for content whose CRC-32 is 0)."""
    with pytest.raises(LogCorruptError, match="CRC"):
        one_segment(_segment(_chunk(_schema_rec(_GOOD_SCHEMA), _channel_rec(), _message_rec([[1.0, 2.0]]), crc=0)))


def test_reader_any_flipped_bit_of_a_finished_segment_raises_or_changes_nothing(tmp_path):
    """A finished segment of the Recorder (several chunks) with one bit flipped, at every bit of every record's
    opcode and length and at 1500 other bits (seeded): the reader returns every block as written or raises
    LogCorruptError, nothing else; in particular no chunk is lost silently (a chunk's opcode turned into a
    MessageIndex's, or into an unknown one, used to be skipped) and no block is forged."""
    import struct

    folder = tmp_path / "rec"
    with Recorder(folder, flush_s=0.02, stats_s=0.05) as rec:
        rec.add_channel("deck", DECK)
        t0 = time.perf_counter()
        for i in range(200):  # 0.2 s: about 8 chunks of 20 ms
            rec.record("deck", i * 1e-3, [i, -i, 0.5 * i])
            _pace(t0, i + 1)
    (seg,) = (folder / "telemetry").iterdir()
    data = seg.read_bytes()
    whole = recorder_mod._read_segment(seg)
    assert whole.complete and len(whole.blocks) >= 4

    def same(seg_data):
        return len(seg_data.blocks) == len(whole.blocks) and all(
            a[0] == b[0] and a[1] == b[1] and a[2].tobytes() == b[2].tobytes() for a, b in zip(seg_data.blocks, whole.blocks))

    starts, pos = [], 8
    while pos < len(data) - 8:
        starts.append(pos)
        pos += 9 + struct.unpack_from("<Q", data, pos + 1)[0]
    assert pos == len(data) - 8 and sum(data[s] == 0x06 for s in starts) >= 3
    rng = random.Random(15)
    bits = [8 * (s + k) + b for s in starts for k in range(9) for b in range(8)]
    bits += rng.sample(range(8 * len(data)), 1500)
    class Flipped:  # what _read_segment uses of its path, without a file per flip
        name = seg.name

        def __init__(self, bit):
            self.bytes = bytearray(data)
            self.bytes[bit // 8] ^= 1 << (bit % 8)

        def read_bytes(self):
            return bytes(self.bytes)

    outcomes = {"raised": 0, "same": 0}
    for bit in bits:
        try:
            got = recorder_mod._read_segment(Flipped(bit))
        except LogCorruptError:
            outcomes["raised"] += 1
            continue
        assert same(got), (bit, got.note, len(got.blocks), len(whole.blocks))
        outcomes["same"] += 1
    print(f"{len(bits)} flipped bits: {outcomes}")
    assert outcomes["raised"] > 0.5 * len(bits), outcomes


# ------------------------------------------------------------------------------------------------
# kill -9
# ------------------------------------------------------------------------------------------------
_CHILD = r"""
import random, sys, time
from helideck.io.recorder import Recorder
folder, base, seed, file_s = sys.argv[1], float(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
rng = random.Random(seed)
rec = Recorder(folder, segment_s=0.5, flush_s=0.1, file_s=file_s, info={"base": base})
rec.add_channel("mru", ["roll", "pitch", "heave", "yaw", "status"])
rec.add_channel("deck", ["roll", "pitch", "heave"])
rec.add_channel("legs", ["L1", "L2", "L3", "v1", "v2", "v3", "F1", "F2", "F3", "Lcmd1", "Lcmd2", "Lcmd3"])
out = sys.stdout
out.write(f"S {rec.session}\n"); out.flush()
t0 = time.perf_counter()
i = 0
while True:
    t = base + i * 1e-3
    rec.record("mru", t, [i, i + 0.125, i + 0.25, i + 0.375, i % 4])
    rec.record("deck", t, [-i, i * 0.5, i * 0.25])
    rec.record("legs", t, [i + j / 16 for j in range(12)])
    if rng.random() < 0.01:
        seq = rec.event("TICK", f"i={i}", t_mono=t, i=i)
        out.write(f"E {seq}\n"); out.flush()
    if i % 10 == 0:
        out.write(f"T {i}\n"); out.flush()
    i += 1
    while time.perf_counter() - t0 < i * 1e-3:
        time.sleep(0.0002)
"""


def test_kill9_twenty_trials_every_file_recovers_no_event_lost(tmp_path):
    _kill9_trials(tmp_path, 20, 437)


@pytest.mark.long
def test_kill9_hundred_trials_every_file_recovers_no_event_lost(tmp_path):
    """C1's count: 100 SIGKILLs at random times (``make test-long``; ``make test`` runs 20)."""
    _kill9_trials(tmp_path, 100, 2026)


def _kill9_trials(tmp_path, n_trials, seed):
    folder = tmp_path / "rec"
    rng = random.Random(seed)
    acked_all: list[int] = []
    losses = []
    for trial in range(n_trials):
        base = 1000.0 * (trial + 1)
        early = trial % 7 == 3  # killed during start-up (imports, info.json, event log, first file)
        # odd trials roll segment files every 0.3 s (kills land in file changes too); even trials keep one
        # file, so only the chunks written every flush_s can bound the loss
        file_s = 0.3 if trial % 2 else 60.0
        proc = subprocess.Popen([sys.executable, "-c", _CHILD, str(folder), repr(base), str(trial), repr(file_s)],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        watchdog = threading.Timer(30.0, proc.kill)  # a child that hangs must not hang the test
        watchdog.start()
        if early:
            time.sleep(rng.uniform(0.05, 0.45))
        else:
            first = proc.stdout.readline()
            assert first.startswith(b"S "), proc.stderr.read().decode()
            time.sleep(rng.uniform(0.0, 0.8))
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        watchdog.cancel()
        text = ("" if early else first.decode()) + proc.stdout.read().decode()
        err = proc.stderr.read().decode()
        assert "Traceback" not in err, err
        lines = [ln for ln in text.split("\n")[:-1]]  # complete lines only
        acked = [int(ln[2:]) for ln in lines if ln.startswith("E ")]
        ticks = [int(ln[2:]) for ln in lines if ln.startswith("T ")]
        sess = [int(ln[2:]) for ln in lines if ln.startswith("S ")]
        acked_all += acked
        if not (folder / "info.json").exists():
            assert early and not acked
            continue
        r = open_recording(folder)  # every file recovers
        seqs = [e["seq"] for e in r.events]
        assert seqs == list(range(len(seqs)))  # gap-free over all trials so far
        assert set(acked_all) <= set(seqs), sorted(set(acked_all) - set(seqs))
        if not sess or not ticks:
            continue
        s = sess[0]
        for name, fn in (("mru", lambda i: [i, i + 0.125, i + 0.25, i + 0.375, i % 4]),
                         ("deck", lambda i: [-i, i * 0.5, i * 0.25]),
                         ("legs", lambda i: [i + j / 16 for j in range(12)])):
            if name not in r.channels:
                got_i = np.empty(0, dtype=int)
                cols = None
            else:
                sel = r.session_of[name] == s
                cols = {k: v[sel] for k, v in r.channels[name].items()}
                got_i = np.rint((cols["t"] - base) * 1e3).astype(int)
            assert np.array_equal(got_i, np.arange(len(got_i))), name  # a gap-free prefix
            if cols is not None and len(got_i):
                assert np.array_equal(cols["t"], base + got_i * 1e-3)
                want = np.array([fn(int(i)) for i in got_i], dtype=float)
                assert np.array_equal(np.column_stack([cols[f] for f in r.fields[name]]), want), name
            last = int(got_i[-1]) if len(got_i) else -1
            losses.append((ticks[-1] - last) * 1e-3)
    assert max(losses) <= 1.0, max(losses)  # the requirement
    assert max(losses) <= 0.5, max(losses)  # the design: flush_s (0.1 s) + a drain period, with margin
    assert len(acked_all) > 20  # the trials did write events
    r = open_recording(folder)
    assert [e["seq"] for e in r.events] == list(range(len(r.events)))
    print(f"\nkill -9: {len(losses) // 3} sessions, telemetry lost per kill: median {np.median(losses):.3f} s, "
          f"max {max(losses):.3f} s; {len(acked_all)} acknowledged events all present; "
          f"{len(r.recovered)} torn segments recovered")


# ------------------------------------------------------------------------------------------------
# slow and full disk
# ------------------------------------------------------------------------------------------------
class _FlakyDisk(SegmentIO):
    """A disk that is fast, slow (every write and fsync sleeps 0.2 s) or full (ENOSPC)."""

    def __init__(self):
        self.mode = "fast"

    def _trouble(self):
        if self.mode == "slow":
            time.sleep(0.2)
        elif self.mode == "full":
            raise OSError(errno.ENOSPC, "No space left on device (simulated)")

    def open(self, path):
        self._trouble()
        return super().open(path)

    def write(self, fd, data):
        self._trouble()
        super().write(fd, data)

    def fsync(self, fd):
        self._trouble()
        super().fsync(fd)


class _StuckDisk(SegmentIO):
    """A disk whose writes hang until ``release`` is set; ``entered`` is set once a write hangs."""

    def __init__(self):
        self.entered, self.release = threading.Event(), threading.Event()

    def write(self, fd, data):
        self.entered.set()
        self.release.wait(30.0)
        super().write(fd, data)


def test_a_full_queue_drops_its_oldest_samples_and_keeps_the_newest(tmp_path):
    """C7: the writer hangs on a write (a stuck disk) while the loop records 1000 samples into a queue of
    100: record() never blocks, 900 are dropped, counted and reported by record() returning False, and
    once the disk comes back the recording holds exactly the newest 100 (what led up to the present)
    with every event."""
    disk = _StuckDisk()
    with Recorder(tmp_path / "rec", queue_max=100, io=disk, flush_s=0.01) as rec:
        rec.add_channel("x", ["v"])
        rec.record("x", -1.0, [-1.0])
        assert disk.entered.wait(10.0)  # the writer is inside its first write, draining nothing
        ok = [rec.record("x", float(i), [float(i)]) for i in range(1000)]
        seq = rec.event("AFTER", "recorded while the disk hung")
        assert rec.stats["dropped"] == 900 and ok == [True] * 100 + [False] * 900
        disk.release.set()
    r = open_recording(tmp_path / "rec")
    assert np.array_equal(r.channels["x"]["t"], np.r_[-1.0, np.arange(900.0, 1000.0)])
    assert np.array_equal(r.channels["x"]["v"], r.channels["x"]["t"])
    assert [e["seq"] for e in r.events if e["code"] == "AFTER"] == [seq]


def test_slow_and_full_disk_never_block_drop_counted_events_kept(tmp_path):
    disk = _FlakyDisk()
    folder = tmp_path / "rec"
    phases = [("fast", 0.5), ("slow", 1.5), ("full", 0.7), ("fast", 1.2)]
    calls = {p: [] for p, _ in phases}
    accepted = []  # (t, phase index, ok) for deck
    seqs = []
    gc.collect()
    gc.freeze()  # what a runtime does after start-up: no full collection of the start-up heap in the loop
    try:
        with Recorder(folder, queue_max=600, retry_s=0.2, io=disk) as rec:
            for name, f in (("mru", MRU), ("deck", DECK), ("legs", LEGS)):
                rec.add_channel(name, f)
            i = 0
            t0 = time.perf_counter()
            for k, (mode, dur) in enumerate(phases):
                disk.mode = mode
                seqs.append(rec.event("PHASE", mode, k=k))
                end = i + int(dur * 1000)
                while i < end:
                    t = i * 1e-3
                    mru, deck, legs = _signals(i)
                    for name, v in (("mru", mru), ("deck", deck), ("legs", legs)):
                        a = time.perf_counter_ns()
                        ok = rec.record(name, t, v)
                        calls[mode].append(time.perf_counter_ns() - a)
                        if name == "deck":
                            accepted.append((t, k, ok))
                    if i % 100 == 0:
                        seqs.append(rec.event("TICK", i=i))
                    i += 1
                    _pace(t0, i)
            st_before_close = rec.stats
    finally:
        gc.unfreeze()
    st = rec.stats
    total = 3 * i
    us = {m: np.array(v) / 1e3 for m, v in calls.items()}
    for m in ("slow", "full"):
        assert np.percentile(us[m], 99) < 1000.0 and us[m].max() < 10000.0, (m, np.percentile(us[m], 99), us[m].max())
    acc = np.array(accepted)
    slow_ok = acc[acc[:, 1] == 1, 2]
    assert (slow_ok == 0).sum() > 100  # the slow disk made the queue overflow: samples dropped
    assert st["dropped"] > 0 and st["write_errors"] >= 1 and st_before_close["write_errors"] >= 1
    r = open_recording(folder)  # the file cut by ENOSPC is read up to its last whole chunk
    rows = sum(len(c["t"]) for c in r.channels.values())
    assert rows == st["records"] and rows + st["dropped"] == total  # every sample is on disk or counted
    assert [e["seq"] for e in r.events] == list(range(len(seqs))) == seqs  # no event lost
    assert r.dropped_by_session() == {1: st["dropped"]}  # the recorder's counters are in the recording
    assert r.recorder["write_errors"].max() == st["write_errors"]
    # recovered after the disk came back: every deck sample of the last 0.8 s is there, bit for bit
    t_last = acc[acc[:, 1] == 3, 0]
    want = t_last[t_last >= t_last[0] + 0.4]
    got = r.channels["deck"]["t"]
    assert np.isin(want, got).all()
    idx = np.searchsorted(got, want)
    assert np.array_equal(r.channels["deck"]["roll"][idx], [_signals(int(round(x * 1e3)))[1][0] for x in want])
    print(f"\nrecord() [us] p50/p99/max: fast {np.percentile(us['fast'], 50):.1f}/{np.percentile(us['fast'], 99):.1f}/"
          f"{us['fast'].max():.0f}, slow {np.percentile(us['slow'], 50):.1f}/{np.percentile(us['slow'], 99):.1f}/"
          f"{us['slow'].max():.0f}, full {np.percentile(us['full'], 50):.1f}/{np.percentile(us['full'], 99):.1f}/"
          f"{us['full'].max():.0f}; dropped {st['dropped']} of {total} "
          f"(slow phase: {(slow_ok == 0).mean():.0%} of deck samples), write errors {st['write_errors']}")


class _OsProxy:
    """``os`` for the event log, whose ``write`` fails (ENOSPC), optionally after writing half a line."""

    def __init__(self):
        self.full = False
        self.half = False
        self.fsync_fails = 0

    def __getattr__(self, name):
        return getattr(os, name)

    def fsync(self, fd):
        if self.fsync_fails:
            self.fsync_fails -= 1
            raise OSError(errno.EIO, "Input/output error (simulated)")
        return os.fsync(fd)

    def write(self, fd, data):
        if self.full:
            if self.half and len(data) > 4:
                self.half = False
                return os.write(fd, bytes(data[: len(data) // 2]))
            raise OSError(errno.ENOSPC, "No space left on device (simulated)")
        return os.write(fd, data)


def test_event_on_full_disk_is_kept_in_order_and_written_later(tmp_path, monkeypatch):
    proxy = _OsProxy()
    monkeypatch.setattr(eventlog_mod, "os", proxy)
    folder = tmp_path / "rec"
    with Recorder(folder, retry_s=0.05) as rec:
        assert rec.event("A") == 0
        proxy.full, proxy.half = True, True  # the next write tears a line, then the disk is full
        assert rec.event("B", "on a full disk") == 1  # returns at once, kept in memory
        assert rec.event("C") == 2
        assert rec.stats["events_pending"] == 2 and rec.stats["event_errors"] >= 2
        proxy.full = False
        assert rec.event("D") == 3  # B and C are written first, in order
        assert rec.stats["events_pending"] == 0
    ev = read_events(folder / "events.jsonl")  # the torn line was repaired: no LogCorruptError
    assert [(e["seq"], e["code"]) for e in ev] == [(0, "A"), (1, "B"), (2, "C"), (3, "D")]
    assert "t_wall_queued" in ev[1] and "t_wall_queued" not in ev[3]
    # the writer thread retries on its own while the loop sends no event
    with Recorder(folder, retry_s=0.05) as rec:
        proxy.full = True
        assert rec.event("E") == 4
        proxy.full = False
        time.sleep(0.3)
        assert rec.stats["events_pending"] == 0
        # the line is written, its fsync fails: the event log takes the line back (it is not durable),
        # so F stays pending and is written once, before G; never twice
        proxy.fsync_fails = 1
        assert rec.event("F") == 5 and rec.stats["events_pending"] == 1
        assert [e["code"] for e in read_events(folder / "events.jsonl")][-1] == "E"
        assert rec.event("G") == 6 and rec.stats["events_pending"] == 0
    ev = read_events(folder / "events.jsonl")
    assert [e["code"] for e in ev][-3:] == ["E", "F", "G"] and [e["seq"] for e in ev] == list(range(7))
    assert "t_wall_queued" in ev[-2]  # F: written later than it was logged, and it says so


# ------------------------------------------------------------------------------------------------
# export
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def small_recording(tmp_path_factory):
    folder = tmp_path_factory.mktemp("small") / "rec"
    n = 300
    for s in range(2):
        with Recorder(folder, info={"session": s}) as rec:
            rec.add_channel("deck", DECK)
            rec.add_channel("legs", LEGS)
            for i in range(n):
                _, deck, legs = _signals(i + s * n)
                rec.record("deck", 10.0 * s + i * 1e-2, deck)
                rec.record("legs", 10.0 * s + i * 1e-2, legs)
            rec.event("STOP", "operator", t_mono=1.5, axis=2, reason="test")
            rec.event("RESET")
    return folder


def test_export_parquet_and_csv_equal_the_recording(small_recording, tmp_path):
    import pandas as pd
    import pyarrow.parquet as pq

    n = 600
    deck = np.array([_signals(i)[1] for i in range(n)])
    legs = np.array([_signals(i)[2] for i in range(n)])
    t = np.concatenate([np.arange(300) * 1e-2, 10.0 + np.arange(300) * 1e-2])
    for fmt in ("parquet", "csv"):
        out = tmp_path / f"exp_{fmt}"
        paths = export_recording(small_recording, out, fmt)
        assert sorted(p.name for p in paths) == sorted([f"deck.{fmt}", f"legs.{fmt}", f"events.{fmt}",
                                                        f"recorder_stats.{fmt}", "manifest.json"])
        if fmt == "parquet":
            read = lambda p: pq.read_table(p).to_pandas()  # noqa: E731
        else:
            read = lambda p: pd.read_csv(p, float_precision="round_trip")  # noqa: E731
        d = read(out / f"deck.{fmt}")
        assert list(d.columns) == ["session", "t", *DECK]
        assert d["session"].tolist() == [1] * 300 + [2] * 300
        assert np.array_equal(_bits(d["t"].to_numpy()), _bits(t))
        for j, f in enumerate(DECK):
            assert np.array_equal(_bits(d[f].to_numpy()), _bits(deck[:, j])), (fmt, f)
        lg = read(out / f"legs.{fmt}")
        assert np.array_equal(lg[LEGS].to_numpy(), legs)
        ev = read(out / f"events.{fmt}")
        assert ev["seq"].tolist() == [0, 1, 2, 3] and ev["code"].tolist() == ["STOP", "RESET"] * 2
        assert json.loads(ev["fields"][0]) == {"axis": 2, "reason": "test"} and ev["t_mono"][0] == 1.5
        man = json.loads((out / "manifest.json").read_text())
        assert man["files"][f"deck.{fmt}"]["rows"] == 600 and man["sessions"] == [1, 2]


def test_export_is_atomic_when_it_fails_midway(small_recording, tmp_path, monkeypatch):
    out = tmp_path / "exp"
    export_recording(small_recording, out, "csv")
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    real = recorder_mod.write_bytes
    calls = []

    def failing(path, data, **kw):
        calls.append(path)
        if len(calls) == 2:  # the second table: the first one is already on disk
            raise OSError(errno.ENOSPC, "No space left on device (simulated)", str(path))
        return real(path, data, **kw)

    monkeypatch.setattr(recorder_mod, "write_bytes", failing)
    with pytest.raises(OSError):
        export_recording(small_recording, out, "parquet")
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # the earlier export, untouched
    with pytest.raises(OSError):
        calls.clear()
        export_recording(small_recording, tmp_path / "fresh", "parquet")
    assert not (tmp_path / "fresh").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["exp"]  # no staging folder left behind
    (tmp_path / "junk").mkdir()
    (tmp_path / "junk" / "mine.txt").write_text("keep")
    monkeypatch.setattr(recorder_mod, "write_bytes", real)
    with pytest.raises(ParameterError, match="earlier export"):
        export_recording(small_recording, tmp_path / "junk", "csv")


_EXPORT_CHILD = r"""
import sys, time
from helideck.io import recorder
from helideck.io.recorder import export_recording
import pandas, pyarrow.parquet  # imported before the signal, so the kill lands in the export itself
_write = recorder.write_bytes
def slow(path, data, **kw):  # 30 ms per file: the export's phases (files, renames) spread in time
    time.sleep(0.03)
    return _write(path, data, **kw)
recorder.write_bytes = slow
sys.stdout.write("R\n"); sys.stdout.flush()
export_recording(sys.argv[1], sys.argv[2], sys.argv[3])
sys.stdout.write("D\n"); sys.stdout.flush()
time.sleep(30)
"""


def _check_export(out, fmt):
    """An export folder is whole: the manifest, and every table it lists opens with the right rows."""
    import pandas as pd
    import pyarrow.parquet as pq

    man = json.loads((out / "manifest.json").read_text())
    assert sorted(p.name for p in out.iterdir()) == sorted([*man["files"], "manifest.json"])
    for fn, meta in man["files"].items():
        n = pq.read_metadata(out / fn).num_rows if fmt == "parquet" else len(pd.read_csv(out / fn))
        assert n == meta["rows"], fn
    return man


def test_kill9_during_export_never_leaves_a_broken_file_at_the_final_path(tmp_path):
    """C6: 12 exports SIGKILLed at times spread over the export (0.1 to 3 times its duration, measured
    in a child like them; each file's write is slowed by 30 ms so that the phases spread), alternately to a new path and over an earlier export. After each kill the
    final path holds either nothing (a new path), the earlier export, or the new one, always whole:
    the manifest and every table opening with pyarrow (or pandas, CSV) with the manifest's rows. The
    next export removes what the killed one left (its staging folder) or, if it was killed between
    its two renames, puts the earlier export back; in the end nothing but the exports is left."""
    folder = tmp_path / "rec"
    n = 12000
    with Recorder(folder, queue_max=10**6) as rec:
        for c in ("a", "b", "c", "d"):
            rec.add_channel(c, LEGS)
        row = [float(j) for j in range(len(LEGS))]
        for i in range(n):
            for c in ("a", "b", "c", "d"):
                rec.record(c, i * 1e-3, row)
    # the export's duration in a child like the killed ones, from its signal to its end
    proc = subprocess.Popen([sys.executable, "-c", _EXPORT_CHILD, str(folder), str(tmp_path / "timing"), "parquet"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        assert proc.stdout.readline() == b"R\n", proc.stderr.read().decode()
        t0 = time.perf_counter()
        assert proc.stdout.readline() == b"D\n", proc.stderr.read().decode()
        dt = time.perf_counter() - t0
    finally:
        proc.kill()
        proc.wait()
    shutil.rmtree(tmp_path / "timing")
    # kill times as fractions of the export's duration, spread from the first file to after the end
    fractions = [0.1, 0.3, 0.5, 0.7, 0.85, 0.95, 1.0, 1.05, 0.2, 0.6, 2.0, 3.0]
    random.Random(66).shuffle(fractions)
    outcomes = {"none": 0, "old": 0, "new": 0}
    for trial in range(12):
        fmt = ("parquet", "csv")[trial % 3 == 2]
        out = tmp_path / f"exp{trial // 2}_{fmt}"  # odd trials: over an earlier export
        if trial % 2 and not out.exists():
            export_recording(folder, out, fmt)
        before = json.loads((out / "manifest.json").read_text())["created_utc"] if out.exists() else None
        proc = subprocess.Popen([sys.executable, "-c", _EXPORT_CHILD, str(folder), str(out), fmt],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        watchdog = threading.Timer(60.0, proc.kill)
        watchdog.start()
        try:
            assert proc.stdout.readline() == b"R\n", proc.stderr.read().decode()
            time.sleep(fractions[trial] * dt)
            proc.send_signal(signal.SIGKILL)
            proc.wait()
        finally:
            watchdog.cancel()
        if not out.exists():
            outcomes["none"] += 1
            if trial % 2:  # killed between the two renames: the next export puts the earlier one back
                export_recording(folder, tmp_path / "other", "csv")
                shutil.rmtree(tmp_path / "other")
                assert json.loads((out / "manifest.json").read_text())["created_utc"] == before
                outcomes["old"] += 1
            continue
        man = _check_export(out, fmt)
        outcomes["old" if man["created_utc"] == before else "new"] += 1
    export_recording(folder, tmp_path / "last", "parquet")  # cleans what the killed exports left
    left = sorted(p.name for p in tmp_path.iterdir() if p.name.startswith("."))
    assert left == [], left
    assert outcomes["new"] >= 1 and outcomes["none"] + outcomes["old"] >= 1, outcomes  # kills on both sides
    print(f"\nexport takes {dt:.2f} s; after 12 kills: {outcomes}")


def test_a_live_recording_exports_only_its_closed_files(tmp_path):
    """C6, "export only from closed files": while a Recorder writes (a new file every 0.3 s), an export
    leaves out the file it has open (listed in the manifest's ``open_segments``, none ``recovered``);
    what it holds is a prefix of what the closed recording holds. A second Recorder on the live folder
    is refused; after close the lock is gone and an export holds everything."""
    folder = tmp_path / "rec"
    rec = Recorder(folder, file_s=0.3, flush_s=0.05)
    try:
        rec.add_channel("deck", DECK)
        t0 = time.perf_counter()
        for i in range(1000):
            rec.record("deck", i * 1e-3, _signals(i)[1])
            _pace(t0, i + 1)
        assert recorder_mod.writer_alive(folder)
        with pytest.raises(ParameterError, match="no other recorder"):
            Recorder(folder)
        export_recording(folder, tmp_path / "live", "parquet")
        for i in range(1000, 1200):
            rec.record("deck", i * 1e-3, _signals(i)[1])
    finally:
        rec.close()
    assert not recorder_mod.writer_alive(folder)
    import pyarrow.parquet as pq

    man = _check_export(tmp_path / "live", "parquet")
    assert len(man["open_segments"]) == 1 and man["recovered"] == [], man
    live = pq.read_table(tmp_path / "live" / "deck.parquet").to_pandas()
    full = open_recording(folder)
    assert 0 < len(live) < 1000 and full.rows("deck") == 1200
    assert np.array_equal(live["t"].to_numpy(), full.channels["deck"]["t"][: len(live)])
    man = _check_export(Path(export_recording(folder, tmp_path / "after", "parquet")[-1]).parent, "parquet")
    assert man["open_segments"] == [] and man["files"]["deck.parquet"]["rows"] == 1200


# ------------------------------------------------------------------------------------------------
# CAP 437
# ------------------------------------------------------------------------------------------------
A_ROLL, A_PITCH, A_HEAVE, F_HZ = math.radians(2.0), math.radians(3.0), 0.5, 0.1
W = 2 * math.pi * F_HZ


def _record_sines(folder, t, ship=False):
    with Recorder(folder, queue_max=10**6) as rec:
        rec.add_channel("deck", DECK)
        rec.add_channel("mru", MRU)
        s = np.sin(W * t)
        for i in range(len(t)):
            rec.record("deck", t[i], (A_ROLL * s[i], A_PITCH * s[i], A_HEAVE * s[i]))
            if ship:  # the ship deck: 4 deg roll, 1 deg pitch, 1.5 m heave, all in phase
                rec.record("mru", t[i], (math.radians(4) * s[i], math.radians(1) * s[i], 1.5 * s[i], 0.0, 0.0))
                if i % 1000 == 500:  # an invalid MRU sample (status 1) with a wild roll, just after it
                    rec.record("mru", t[i] + 0.01, (1.5, 0.0, 0.0, 0.0, 1.0))


def test_cap437_sinusoids_match_analytical_values_and_direct_evaluation(tmp_path):
    from helideck.studies.limits import evaluate_limits

    fs = 20.0
    t = np.arange(int(1300 * fs)) / fs  # > the 20-minute SHR window; peaks fall on samples (t = 2.5 + 10k)
    _record_sines(tmp_path / "rec", t, ship=True)
    rep = cap437_from_recording(tmp_path / "rec")
    c = rep["criteria"]
    assert not rep["resampled"] and rep["window_complete"] and rep["samples_evaluated"] == len(t)
    assert c["roll"]["latest"] == pytest.approx(2.0, abs=1e-9) and c["pitch"]["worst"] == pytest.approx(3.0, abs=1e-9)
    incl = math.degrees(math.acos(math.cos(A_ROLL) * math.cos(A_PITCH)))  # in phase: both peak together
    assert c["inclination"]["worst"] == pytest.approx(incl, abs=1e-9)
    # SHR = 2 RMS(heave rate) = sqrt(2) A w for a sinusoid; numpy.gradient's central difference scales the
    # rate by sin(w dt)/(w dt), and a 1200 s window holds whole periods, so the discrete RMS is exact
    dt = 1 / fs
    shr = math.sqrt(2) * A_HEAVE * W * math.sin(W * dt) / (W * dt)
    assert c["shr"]["worst"] == pytest.approx(shr, rel=1e-9)  # windows clear of the record's ends
    assert c["shr"]["latest"] == pytest.approx(shr, rel=1e-6)  # its last sample has a one-sided difference
    assert c["shr"]["latest"] == pytest.approx(math.sqrt(2) * A_HEAVE * W, rel=2e-4)
    assert rep["heave_p2p_max_m"] == pytest.approx(2 * A_HEAVE, abs=1e-9) and rep["heave_p2p_reported_m"] == 1.0
    assert (c["pitch"]["status"], c["roll"]["status"], c["inclination"]["status"]) == ("amber", "green", "red")
    s = np.sin(W * t)
    direct = evaluate_limits(t, A_ROLL * s, A_PITCH * s, heave_m=A_HEAVE * s, limit_set="cap437")
    for key, d in direct.to_dict()["criteria"].items():
        assert c[key]["worst"] == d["worst"] and c[key]["status"] == d["status"], key
    ship_rep = cap437_from_recording(tmp_path / "rec", channel="mru")
    ship = ship_rep["criteria"]
    assert ship_rep["samples_excluded_status"] == 26 and not ship_rep["resampled"]  # invalid rows left out
    assert ship["roll"]["worst"] == pytest.approx(4.0, abs=1e-9) and ship["pitch"]["worst"] == pytest.approx(1.0, abs=1e-9)
    assert ship["shr"]["latest"] == pytest.approx(math.sqrt(2) * 1.5 * W, rel=2e-4)
    wild = cap437_from_recording(tmp_path / "rec", channel="mru", status_ok=None)["criteria"]
    assert wild["roll"]["worst"] == pytest.approx(math.degrees(1.5))


def test_cap437_irregular_times_are_resampled_and_said_so(tmp_path):
    rng = np.random.default_rng(7)
    fs = 50.0
    t = np.arange(int(1300 * fs)) / fs + rng.uniform(-3e-3, 3e-3, int(1300 * fs))  # loop jitter
    keep = rng.random(t.shape[0]) > 0.05  # 5 % dropped telemetry
    keep[(t > 700.0) & (t < 702.5)] = False  # and a 2.5 s hole
    _record_sines(tmp_path / "rec", t[keep])
    rep = cap437_from_recording(tmp_path / "rec")
    c = rep["criteria"]
    # the grid step is the median spacing: 20 ms, a little more with 5 % of the samples missing
    assert rep["resampled"] and "interpolated" in rep["resampling"] and rep["dt_s"] == pytest.approx(0.02, rel=0.02)
    assert len(rep["gaps"]) == 1 and rep["gaps"][0]["length_s"] > 2.5
    assert rep["on_grid"] == ["shr"] and not c["roll"]["on_grid"]  # maxima on the samples as recorded
    # CAP 437 reproducibility target (REFERENCES C5): within 0.01 deg and 0.01 m
    assert c["roll"]["worst"] == pytest.approx(2.0, abs=0.01) and c["pitch"]["worst"] == pytest.approx(3.0, abs=0.01)
    incl = math.degrees(math.acos(math.cos(A_ROLL) * math.cos(A_PITCH)))
    assert c["inclination"]["worst"] == pytest.approx(incl, abs=0.01)
    assert c["shr"]["latest"] == pytest.approx(math.sqrt(2) * A_HEAVE * W, abs=0.005)
    assert rep["heave_p2p_max_m"] == pytest.approx(1.0, abs=0.01)
    with pytest.raises(ParameterError, match="channel"):
        cap437_from_recording(tmp_path / "rec", channel="legs")


def test_heave_cycles_peak_to_peak():
    t = np.linspace(0, 100, 100001)
    h = 0.3 + np.where(t < 50, 1.0, 2.0) * np.sin(2 * np.pi * 0.1 * t)  # 5 cycles of 2 m, then 5 of 4 m
    p = heave_cycles_p2p(t, h)
    assert len(p) >= 8 and p.max() == pytest.approx(4.0, abs=1e-6) and p.min() == pytest.approx(2.0, abs=1e-6)


# ------------------------------------------------------------------------------------------------
# CLI
# ------------------------------------------------------------------------------------------------
def _cli(*args):
    env = {**os.environ, "COLUMNS": "200"}  # rich wraps its tables at the terminal width
    return subprocess.run([str(CLI), *map(str, args)], capture_output=True, text=True, timeout=60, env=env)


def test_cli_log_export_cap437_info_and_errors(small_recording, tmp_path):
    out = tmp_path / "csv"
    p = _cli("log", "export", small_recording, "--out", out, "--format", "csv", "--json")
    assert p.returncode == 0, p.stderr
    files = json.loads(p.stdout)["files"]
    assert {Path(f).name for f in files} == {"deck.csv", "legs.csv", "events.csv", "recorder_stats.csv", "manifest.json"}
    assert all(Path(f).is_file() for f in files)
    p = _cli("log", "cap437", small_recording)  # (the JSON of cap437 is tested in-process above)
    assert p.returncode == 0, p.stderr
    assert "Significant heave rate" in p.stdout and "limit 1.30" in p.stdout and "Helideck inclination" in p.stdout
    roll_max = math.degrees(max(abs(_signals(i)[1][0]) for i in range(600)))
    assert f"worst {roll_max:.3f}" in p.stdout
    p = _cli("log", "info", small_recording, "--json")
    assert p.returncode == 0, p.stderr
    info = json.loads(p.stdout)
    assert info["sessions"] == 2 and info["events"] == 4 and info["channels"]["legs"]["rows"] == 600
    assert info["dropped"] == 0 and set(info["channels"]) == {"deck", "legs"}
    p = _cli("log", "export", tmp_path / "missing", "--out", tmp_path / "x")
    assert p.returncode == 2 and p.stderr.startswith("error:") and len(p.stderr.strip().splitlines()) == 1
    assert "missing" in p.stderr
    bad = tmp_path / "bad"
    shutil.copytree(small_recording, bad)
    seg = sorted((bad / "telemetry").glob("*.mcap"))[0]
    (s0, n0), *_ = _chunk_spans(seg)
    data = bytearray(seg.read_bytes())
    data[s0 + n0 // 2] ^= 0xFF
    seg.write_bytes(bytes(data))
    p = _cli("log", "cap437", bad, "--channel", "deck")
    assert p.returncode == 2 and p.stderr.startswith("error:") and len(p.stderr.strip().splitlines()) == 1, p.stderr
