"""The lean MCAP writer against mcap's own readers: every record, index and CRC it writes is
read back by the seeking reader (summary, chunk and message indexes) and the stream reader
(data-section CRC), and a file cut short gives back exactly the messages of its complete
chunks."""

from __future__ import annotations

import struct
import zlib

import pytest
import zstandard
from mcap.reader import make_reader
from mcap.records import Chunk, Message
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

from rpoemu.errors import RecordingError
from rpoemu.runtime.mcap_log import LogWriter, recover
from rpoemu.runtime.mcap_writer import McapWriter


def _write(path, n, chunk_bytes=4096, flush_at=()):
    """n messages on two channels, log times out of order within each chunk."""
    sent = []
    with path.open("wb") as f:
        w = McapWriter(f, chunk_bytes)
        w.add_metadata("rpoemu", {"rig": "lab", "commit": "abc"})
        sid = w.add_schema("rpoemu.X", "jsonschema", b'{"type": "object"}')
        ch = [w.add_channel("a/x", "json", sid), w.add_channel("a/y", "json", sid, {"k": "v"})]
        for i in range(n):
            t = 1_000 + 10 * i + (7 if i % 5 == 0 else 0)
            data = b'{"i": %d, "pad": "%s"}' % (i, b"z" * (i % 40))
            w.add_message(ch[i % 3 == 0], i, t, t + 1, data)
            sent.append((("a/x", "a/y")[i % 3 == 0], i, t, data))
            if i in flush_at:
                w.flush()
        w.finish()
    return sent


def test_the_seeking_reader_finds_every_message_through_the_summary(tmp_path):
    p = tmp_path / "a.mcap"
    sent = _write(p, 3000)
    with p.open("rb") as f:
        r = make_reader(f, validate_crcs=True)
        s = r.get_summary()
        assert s.statistics.message_count == 3000
        assert s.statistics.channel_message_counts == {1: 2000, 2: 1000}
        assert s.statistics.chunk_count == len(s.chunk_indexes) > 10
        assert (s.statistics.message_start_time, s.statistics.message_end_time) == \
            (min(m[2] for m in sent), max(m[2] for m in sent))
        assert [c.topic for c in s.channels.values()] == ["a/x", "a/y"]
        assert s.channels[2].metadata == {"k": "v"}
        assert s.schemas[1].name == "rpoemu.X"
        got = [(c.topic, m.sequence, m.log_time, m.data)
               for _, c, m in r.iter_messages(log_time_order=False)]
        assert got == sent
        ordered = [m.log_time for _, _, m in r.iter_messages()]
        assert ordered == sorted(m[2] for m in sent)
        # a time window on one topic goes through the chunk indexes
        window = [m.sequence for _, _, m in r.iter_messages(topics=["a/y"], starting_at=5_000,
                                                            ending_before=9_000)]
        assert window == [m[1] for m in sent if m[0] == "a/y" and 5_000 <= m[2] < 9_000]
        assert dict(next(iter(r.iter_metadata())).metadata) == {"rig": "lab", "commit": "abc"}


def test_chunk_message_indexes_point_at_their_messages(tmp_path):
    p = tmp_path / "a.mcap"
    _write(p, 500)
    raw = p.read_bytes()
    with p.open("rb") as f:
        s = make_reader(f).get_summary()
    for ci in s.chunk_indexes:                   # parsed by hand, straight from the spec
        at = ci.chunk_start_offset
        op, _, t0, t1, size, crc, n = struct.unpack_from("<BQQQQII", raw, at)
        assert (op, raw[at + 41:at + 41 + n]) == (0x06, b"zstd")
        (packed_len,) = struct.unpack_from("<Q", raw, at + 41 + n)
        start = at + 49 + n
        records = zstandard.ZstdDecompressor().decompress(raw[start:start + packed_len],
                                                          max_output_size=size)
        assert len(records) == size == ci.uncompressed_size and zlib.crc32(records) == crc
        assert start + packed_len == at + ci.chunk_length
        seen = 0
        for cid, off in ci.message_index_offsets.items():
            op, _, ch, nbytes = struct.unpack_from("<BQHI", raw, off)
            assert (op, ch) == (0x07, cid)
            for k in range(nbytes // 16):
                t, rel = struct.unpack_from("<QQ", raw, off + 15 + 16 * k)
                rec_op, _, rec_ch, _, log_time = struct.unpack_from("<BQHIQ", records, rel)
                assert (rec_op, rec_ch, log_time) == (0x05, cid, t) and t0 <= t <= t1
                seen += 1
        pos, in_chunk = 0, 0                      # every message record is indexed once
        while pos < size:
            rec_op, length = struct.unpack_from("<BQ", records, pos)
            in_chunk += rec_op == 0x05
            pos += 9 + length
        assert pos == size and seen == in_chunk > 0


def test_the_stream_reader_validates_the_data_section_crc(tmp_path):
    p = tmp_path / "a.mcap"
    _write(p, 800)
    with p.open("rb") as f:
        n = sum(isinstance(r, Message) for r in
                StreamReader(f, skip_magic=False, validate_crcs=True).records)
    assert n == 800
    raw = p.read_bytes()
    assert raw.count(b"lab") == 1             # the metadata record, outside any chunk
    (tmp_path / "bad.mcap").write_bytes(raw.replace(b"lab", b"lAb"))
    with (tmp_path / "bad.mcap").open("rb") as f, pytest.raises(CRCValidationError,
                                                                 match="DataEnd"):
        list(StreamReader(f, skip_magic=False, validate_crcs=True).records)


def test_a_writer_that_dies_after_a_flush_leaves_every_flushed_message(tmp_path):
    p = tmp_path / "a.mcap"
    with p.open("wb") as f:
        w = McapWriter(f, 1 << 20)                    # one big chunk: only flush closes it
        cid = w.add_channel("a/x", "json", w.add_schema("X", "jsonschema", b"{}"))
        for i in range(1000):
            w.add_message(cid, i, i, i, b'{"i": %d}' % i)
        w.flush()
        for i in range(1000, 1500):
            w.add_message(cid, i, i, i, b'{"i": %d}' % i)
        # the writer "dies" here: no finish, the open chunk never reaches the file
    assert recover(p, tmp_path / "back.mcap") == 1000
    with (tmp_path / "back.mcap").open("rb") as f:
        seqs = [m.sequence for _, _, m in make_reader(f, validate_crcs=True).iter_messages()]
    assert seqs == list(range(1000))


def _chunk_spans(path) -> list[tuple[int, int, int]]:
    """(first byte, end, message count) of every chunk of an intact file, read by mcap: the
    byte ranges from the summary's chunk indexes, the counts from the chunks' own records."""
    with path.open("rb") as f:
        indexes = sorted(make_reader(f).get_summary().chunk_indexes,
                         key=lambda ci: ci.chunk_start_offset)
    with path.open("rb") as f:
        chunks = [r for r in StreamReader(f, skip_magic=False, emit_chunks=True).records
                  if isinstance(r, Chunk)]
    assert len(chunks) == len(indexes)
    spans = []
    for ci, chunk in zip(indexes, chunks, strict=True):
        assert chunk.message_start_time == ci.message_start_time
        n = sum(isinstance(r, Message) for r in breakup_chunk(chunk, validate_crc=True))
        spans.append((ci.chunk_start_offset, ci.chunk_start_offset + ci.chunk_length, n))
    return spans


def _check_cuts(tmp_path, raw: bytes, sent: list, spans: list, cuts) -> None:
    """At each cut, recovery gives back exactly the messages of the chunks wholly before it,
    in order and byte for byte, in a file mcap reads with every CRC valid."""
    cut_file, back = tmp_path / "cut.mcap", tmp_path / "back.mcap"
    for cut in sorted(cuts):
        k = sum(n for _, end, n in spans if end <= cut)
        cut_file.write_bytes(raw[:cut])
        assert recover(cut_file, back) == k, cut
        with back.open("rb") as f:
            got = [(c.topic, m.sequence, m.log_time, m.data) for _, c, m in
                   make_reader(f, validate_crcs=True).iter_messages(log_time_order=False)]
        assert got == sent[:k], cut


def _cut_file(tmp_path):
    p = tmp_path / "a.mcap"
    sent = _write(p, 1000)
    raw, spans = p.read_bytes(), _chunk_spans(p)
    assert len(spans) > 10 and sum(n for *_, n in spans) == len(sent)
    return raw, sent, spans


def test_a_file_cut_between_records_gives_back_every_complete_chunk(tmp_path):
    """Cuts at every record boundary (the spec's framing: magic, then opcode, u64 length,
    body), from the magic to the footer: between a chunk and its message indexes, inside the
    summary, the whole file."""
    raw, sent, spans = _cut_file(tmp_path)
    bounds, pos = [0, 8], 8
    while pos < len(raw) - 8:
        (n,) = struct.unpack_from("<Q", raw, pos + 1)
        pos += 9 + n
        bounds.append(pos)
    assert bounds[-1] == len(raw) - 8 and raw[-8:] == raw[:8]       # closing magic
    assert {end for _, end, _ in spans} <= set(bounds)
    _check_cuts(tmp_path, raw, sent, spans, bounds + [len(raw)])


def test_a_file_cut_anywhere_gives_back_every_complete_chunk(tmp_path):
    """A writer killed mid-write leaves the file cut at any byte (the OS buffer decides):
    every byte of the file's head, every 251 bytes across it, around every chunk, every 29
    bytes of the message indexes and the summary after the last chunk."""
    raw, sent, spans = _cut_file(tmp_path)
    cuts = set(range(spans[0][0] + 1)) | set(range(0, len(raw) + 1, 251)) | {len(raw)}
    for start, end, _ in spans:
        cuts |= {start + 1, start + 9, start + 40, (start + end) // 2, end - 1, end, end + 1,
                 end + 9, end + 20}
    cuts |= set(range(spans[-1][1], len(raw) + 1, 29))
    _check_cuts(tmp_path, raw, sent, spans, cuts)


def test_log_writer_refuses_a_message_after_close_and_reports_a_dead_disk(tmp_path):
    w = LogWriter(tmp_path / "a.mcap", {"k": "v"})
    w.write("rpoemu/x", None, b"raw", 1, 1, 1)
    w.close()
    with pytest.raises(RecordingError, match="after the log closed"):
        w.write("rpoemu/x", None, b"raw", 2, 2, 2)
    w2 = LogWriter(tmp_path / "b.mcap", {})
    w2._f.close()                                      # the file goes away under the writer
    w2.write("rpoemu/x", None, b"raw", 1, 1, 1)
    with pytest.raises(RecordingError, match="b.mcap"):
        w2.flush()
    with pytest.raises(RecordingError):
        w2.close()
