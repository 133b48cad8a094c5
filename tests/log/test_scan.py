"""The log scan (rpoemu.log.scan) against the ``mcap`` package's own reader: every message of a
real session's log, in every round size; logs of mcap's own writer (chunked, without message
indexes, unchunked, uncompressed, lz4); and corrupt files, each a RecordingError or a
truncation, never a wrong message."""

from __future__ import annotations

import struct

import pytest
from mcap.reader import make_reader
from mcap.records import Message, MessageIndex
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, IndexType, Writer

from rpoemu.errors import RecordingError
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
    assert s.header.truncated == ""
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


def test_a_chunk_that_does_not_match_its_crc_is_a_recording_error(tmp_path):
    path = tmp_path / "plain.mcap"
    _foreign(path, compression=CompressionType.NONE)
    at, length = _first_chunk(path.read_bytes())
    bad = _edited(path, tmp_path / "bad.mcap", at + length - 20, b"\xff")
    with pytest.raises(RecordingError, match="CRC does not match"):
        _read_all(bad)
    assert _read_all(path).header.truncated == ""             # the unedited one reads


def test_a_chunk_that_does_not_inflate_or_names_another_compression_is_an_error(
        session_log, tmp_path):
    raw = session_log.read_bytes()
    at, length = _first_chunk(raw)
    bad = _edited(session_log, tmp_path / "bad.mcap", at + length // 2, b"\x00" * 64)
    with pytest.raises(RecordingError, match="does not inflate|CRC does not match"):
        _read_all(bad)
    name_at = raw.index(b"zstd", at)                  # the chunk's compression field
    other = _edited(session_log, tmp_path / "other.mcap", name_at, b"brot")
    with pytest.raises(RecordingError, match="compressed with 'brot'"):
        _read_all(other)


def test_a_message_index_pointing_outside_its_chunk_is_a_recording_error(session_log,
                                                                         tmp_path):
    raw = session_log.read_bytes()
    at, length = _first_chunk(raw)
    index = at + length                               # the first message index record
    assert raw[index] == 0x07
    offset_at = index + 9 + 2 + 4 + 8                 # its first entry's offset
    bad = _edited(session_log, tmp_path / "bad.mcap", offset_at, struct.pack("<Q", 1 << 40))
    with pytest.raises(RecordingError, match="points at no message"):
        _read_all(bad)


def test_a_record_length_past_the_end_is_read_as_a_cut_file(session_log, tmp_path):
    """A file whose footer is whole but a chunk's length field says it runs past the end
    (the footer check alone cannot see it): read up to that chunk, flagged truncated."""
    raw = session_log.read_bytes()
    at, _ = _first_chunk(raw)
    second = at + struct.unpack_from("<Q", raw, at - 8)[0]
    while raw[second] != 0x06:
        second += 9 + struct.unpack_from("<Q", raw, second + 1)[0]
    bad = _edited(session_log, tmp_path / "bad.mcap", second + 1, struct.pack("<Q", 1 << 50))
    s = LogScan(bad)
    count = sum(len(b) for b in s)
    assert f"read up to byte {second} " in s.header.truncated
    assert count == _messages_in_first_chunk(session_log) > 0


def _messages_in_first_chunk(path) -> int:
    """By mcap's stream reader: the messages it gives before the first chunk's indexes."""
    n = 0
    with path.open("rb") as f:
        for record in StreamReader(f).records:
            if isinstance(record, MessageIndex):
                return n
            n += isinstance(record, Message)
    return n
