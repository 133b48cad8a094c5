"""The log scan (rpoemu.log.scan) against the ``mcap`` package's own reader: every message of a
real session's log, in every round size; logs of mcap's own writer (chunked, without message
indexes, unchunked, uncompressed, lz4); and corrupt files: the damaged chunk skipped and
named, every other message read (as mcap reads the intact chunks), never a wrong message."""

from __future__ import annotations

import io
import re
import struct

import pytest
from mcap.data_stream import ReadDataStream
from mcap.reader import make_reader
from mcap.records import Channel, Chunk, Message, MessageIndex
from mcap.stream_reader import StreamReader, breakup_chunk
from mcap.writer import CompressionType, IndexType, Writer

from rpoemu.log import scan
from rpoemu.log.scan import LogScan


def _by_topic_mcap(path) -> dict[str, list[tuple[int, int, bytes]]]:
    """(publish_time, sequence, payload) per topic in file order, read by mcap."""
    out: dict[str, list] = {}
    with open(path, "rb") as f:
        for _, ch, m in make_reader(f).iter_messages(log_time_order=False):
            out.setdefault(ch.topic, []).append((m.publish_time, m.sequence, m.data))
    return out


def _by_topic_scan(path) -> dict[str, list[tuple[int, int, bytes]]]:
    out: dict[str, list] = {}
    s = LogScan(path)
    for b in s:
        out.setdefault(b.channel.topic, []).extend(zip(
            b.session_ns.tolist(), b.sequence.tolist(), b.payloads, strict=True))
    h = s.header
    assert h.truncated == "" and h.damaged_chunks == h.damaged_records == []   # none made up
    return out


@pytest.mark.parametrize("round_bytes", [scan.ROUND_BYTES, 600_000, 1])
def test_every_message_of_a_session_log_as_mcap_reads_it(session_log, monkeypatch,
                                                         round_bytes):
    """Rounds of many chunks, of two or three, and of one each (a chunk larger than a
    round is its own)."""
    monkeypatch.setattr(scan, "ROUND_BYTES", round_bytes)
    want, got = _by_topic_mcap(session_log), _by_topic_scan(session_log)
    assert got.keys() == want.keys() and sum(map(len, want.values())) > 10_000
    for topic in want:
        assert got[topic] == want[topic], topic


def _foreign(path, **options) -> list[tuple[str, int, int, bytes]]:
    """A log by mcap's own Writer (three channels, one without a schema); what it wrote."""
    w = Writer(str(path), chunk_size=4096, **options)
    w.start("test", "mcap's own writer")
    sid = w.register_schema("pkg.Thing", "jsonschema", b"{}")
    channels = {t: w.register_channel(t, "json", sid if t != "/raw" else 0)
                for t in ("/a", "/b", "/raw")}
    sent = []
    for k in range(1500):
        topic = ("/a", "/b", "/raw")[k % 3 if k % 7 else 0]
        data = b'{"k": %d, "pad": "%s"}' % (k, b"x" * (k % 40))
        w.add_message(channels[topic], log_time=1_000 + k, data=data, publish_time=k,
                      sequence=k)
        sent.append((topic, k, k, data))
    w.finish()
    return sent


@pytest.mark.parametrize("options", [
    {}, {"compression": CompressionType.NONE}, {"compression": CompressionType.LZ4},
    {"index_types": IndexType.NONE}, {"use_chunking": False}])
def test_a_log_of_mcap_s_own_writer_reads_as_written(tmp_path, monkeypatch, options):
    monkeypatch.setattr(scan, "LOOSE", 100)            # unchunked: several groups
    path = tmp_path / "foreign.mcap"
    sent = _foreign(path, **options)
    got = _by_topic_scan(path)
    want: dict[str, list] = {}
    for topic, t, seq, data in sent:
        want.setdefault(topic, []).append((t, seq, data))
    assert got == want
    assert {c.topic: c.schema for c in _read_all(path).header.channels.values()} == \
        {"/a": "pkg.Thing", "/b": "pkg.Thing", "/raw": ""}     # (inside its chunks)


def _first_chunk(raw: bytes) -> tuple[int, int]:
    """(offset, length) of the first chunk record's content, found by walking the records."""
    pos = 8
    while raw[pos] != 0x06:
        pos += 9 + struct.unpack_from("<Q", raw, pos + 1)[0]
    return pos + 9, struct.unpack_from("<Q", raw, pos + 1)[0]


def _edited(src, dst, at: int, new: bytes):
    raw = bytearray(src.read_bytes())
    raw[at:at + len(new)] = new
    dst.write_bytes(bytes(raw))
    return dst


def _read_all(path) -> LogScan:
    s = LogScan(path)
    for _ in s:
        pass
    return s


def _chunk_messages(path) -> list[tuple[int, list[tuple[str, int, int, bytes]]]]:
    """(record offset, its messages as (topic, publish_time, sequence, payload)) of every
    chunk of an intact file: the top-level records walked by their lengths, each chunk read
    by mcap (its channels may be inside it)."""
    raw, pos, out, topics = path.read_bytes(), 8, [], {}
    while raw[pos] != 0x0F:                           # up to the data end
        op, length = struct.unpack_from("<BQ", raw, pos)
        body = raw[pos + 9:pos + 9 + length]
        records = [Channel.read(ReadDataStream(io.BytesIO(body)))] if op == 0x04 else \
            breakup_chunk(Chunk.read(ReadDataStream(io.BytesIO(body))), True) if op == 0x06 \
            else []
        topics.update({r.id: r.topic for r in records if isinstance(r, Channel)})
        if op == 0x06:
            out.append((pos, [(topics[m.channel_id], m.publish_time, m.sequence, m.data)
                              for m in records if isinstance(m, Message)]))
        pos += 9 + length
    return out


def _without(path, lost: set[int]) -> dict[str, list[tuple[int, int, bytes]]]:
    """By topic, in file order, the messages of every chunk but those at ``lost``."""
    want: dict[str, list] = {}
    for at, ms in _chunk_messages(path):
        for topic, t, seq, data in ms if at not in lost else ():
            want.setdefault(topic, []).append((t, seq, data))
    return want


def _scanned(path) -> tuple[dict[str, list[tuple[int, int, bytes]]], LogScan]:
    out: dict[str, list] = {}
    s = LogScan(path)
    for b in s:
        out.setdefault(b.channel.topic, []).extend(zip(
            b.session_ns.tolist(), b.sequence.tolist(), b.payloads, strict=True))
    return out, s


def test_a_chunk_that_does_not_match_its_crc_is_skipped_named_and_the_rest_read(tmp_path):
    path = tmp_path / "plain.mcap"
    _foreign(path, compression=CompressionType.NONE)
    at, length = _first_chunk(path.read_bytes())
    bad = _edited(path, tmp_path / "bad.mcap", at + length - 20, b"\xff")
    got, s = _scanned(bad)
    assert s.header.damaged_chunks == [{"offset": at - 9,
                                        "why": "its CRC does not match its data"}]
    assert got == _without(path, {at - 9}) and sum(map(len, got.values())) > 1000
    assert _read_all(path).header.damaged_chunks == []        # the unedited one is whole


def test_a_chunk_that_does_not_inflate_or_names_another_compression_is_skipped(
        session_log, tmp_path):
    raw = session_log.read_bytes()
    at, length = _first_chunk(raw)
    bad = _edited(session_log, tmp_path / "bad.mcap", at + length // 2, b"\x00" * 64)
    got, s = _scanned(bad)
    (d,) = s.header.damaged_chunks
    assert d["offset"] == at - 9 and re.match("it does not inflate|its CRC does not match",
                                              d["why"])
    assert got == _without(session_log, {at - 9})
    name_at = raw.index(b"zstd", at)                  # the chunk's compression field
    other = _edited(session_log, tmp_path / "other.mcap", name_at, b"brot")
    got, s = _scanned(other)
    assert s.header.damaged_chunks == [{"offset": at - 9, "why": "compressed with 'brot', "
                                        "which rpoemu does not read"}]
    assert got == _without(session_log, {at - 9})


def test_a_message_index_pointing_outside_its_chunk_is_named_and_its_chunk_still_read(
        session_log, tmp_path):
    """Its chunk's data is what its CRC vouches for: read record by record instead."""
    raw = session_log.read_bytes()
    at, length = _first_chunk(raw)
    index = at + length                               # the first message index record
    assert raw[index] == 0x07
    offset_at = index + 9 + 2 + 4 + 8                 # its first entry's offset
    bad = _edited(session_log, tmp_path / "bad.mcap", offset_at, struct.pack("<Q", 1 << 40))
    got, s = _scanned(bad)
    assert s.header.damaged_chunks == [] and s.header.truncated == ""
    (d,) = s.header.damaged_records
    assert d == {"offset": at - 9, "why": "its message indexes point at records that are not "
                 "its messages: it is read record by record"}
    assert got == _without(session_log, set())


def test_a_record_length_past_the_end_loses_that_chunk_and_the_walk_goes_on(session_log,
                                                                             tmp_path):
    """A file whose footer is whole but a chunk's length field says it runs past the end:
    that chunk is skipped (the walk finds the next one) and named; the rest is read."""
    raw = session_log.read_bytes()
    at, _ = _first_chunk(raw)
    second = at + struct.unpack_from("<Q", raw, at - 8)[0]
    while raw[second] != 0x06:
        second += 9 + struct.unpack_from("<Q", raw, second + 1)[0]
    bad = _edited(session_log, tmp_path / "bad.mcap", second + 1, struct.pack("<Q", 1 << 50))
    got, s = _scanned(bad)
    assert s.header.truncated == ""
    (d,) = s.header.damaged_chunks
    assert d["offset"] == second and "bytes skipped to the next chunk" in d["why"]
    assert got == _without(session_log, {second})
    assert 0 < _messages_in_first_chunk(session_log) < sum(map(len, got.values()))


def _messages_in_first_chunk(path) -> int:
    """By mcap's stream reader: the messages it gives before the first chunk's indexes."""
    n = 0
    with path.open("rb") as f:
        for record in StreamReader(f).records:
            if isinstance(record, MessageIndex):
                return n
            n += isinstance(record, Message)
    return n
