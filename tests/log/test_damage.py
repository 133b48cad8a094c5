"""Seeded bit flips in the full-length demo's log (in chunks' data and heads, in message
indexes, in the summary and the footer): a damaged chunk is skipped, counted and named, every
other message is read, and ``log recover`` writes every intact chunk into a valid log.

What must survive is computed here from the file's own layout, apart from rpoemu's reader:
the top-level records walked by their lengths in the undamaged file, each chunk read by the
``mcap`` package (CRC validated). A flip in a chunk's opcode, length, uncompressed size, CRC,
compression or compressed size, or one in its data that ``mcap`` cannot read past, loses that
chunk; one in its two time fields (outside its CRC and unused by readers) loses nothing but is
damage still; a flip in a message index, the summary or the footer loses no message."""

from __future__ import annotations

import io
import json
import random
import struct
import zlib
from dataclasses import dataclass

import numpy as np
import pytest
from mcap.data_stream import ReadDataStream
from mcap.records import Channel, Chunk, Message
from mcap.stream_reader import StreamReader, breakup_chunk

from rpoemu.cli import main
from rpoemu.log.metrics import analyze
from rpoemu.log.scan import LogScan


@dataclass
class Layout:
    raw: bytes
    chunks: list[tuple[int, int, int]]     # (offset, record bytes, head bytes)
    indexes: list[tuple[int, int]]         # (offset, record bytes) of the message indexes
    others: dict[int, list[tuple[int, int]]]   # opcode -> (offset, bytes) of the other records
    summary: tuple[int, int]               # [start, footer) bytes
    footer: tuple[int, int]                # the footer record and the closing magic
    messages: list[np.ndarray]             # per chunk: (topic, publish_time, sequence, crc)
    topics: list[str]


ROW = np.dtype([("topic", "<i4"), ("t", "<i8"), ("seq", "<i8"), ("crc", "<u4")])


def _read_chunk(chunk_body: bytes) -> list[Message] | None:
    """The messages of one chunk record's body by mcap, or None if mcap cannot read it."""
    try:
        chunk = Chunk.read(ReadDataStream(io.BytesIO(chunk_body)))
        records = breakup_chunk(chunk, validate_crc=True)
    except Exception:  # noqa: BLE001 - any failure of mcap's reader: the chunk is lost
        return None
    return [r for r in records if isinstance(r, Message)]


@pytest.fixture(scope="module")
def layout(demo_log) -> Layout:
    raw = demo_log.read_bytes()
    chunks, indexes, messages, topics, topic_of, others = [], [], [], [], {}, {}
    pos, end = 8, len(raw) - 8 - 29                   # the magic; footer + magic at the end
    summary_start = struct.unpack_from("<Q", raw, end + 9)[0]
    while pos < summary_start:
        op, length = struct.unpack_from("<BQ", raw, pos)
        body = raw[pos + 9:pos + 9 + length]
        if op == 0x04:
            ch = Channel.read(ReadDataStream(io.BytesIO(body)))
            topic_of[ch.id] = len(topics)
            topics.append(ch.topic)
        if op == 0x06:
            head = 9 + 28 + 4 + struct.unpack_from("<I", body, 28)[0] + 8
            chunks.append((pos, 9 + length, head))
            ms = _read_chunk(body)
            assert ms is not None
            messages.append(np.array([(topic_of[m.channel_id], m.publish_time, m.sequence,
                                       zlib.crc32(m.data)) for m in ms], ROW))
        elif op == 0x07:
            indexes.append((pos, 9 + length))
        else:
            others.setdefault(op, []).append((pos, 9 + length))
        pos += 9 + length
    assert pos == summary_start and raw[pos - 13] == 0x0F     # the data end just before
    return Layout(raw, chunks, indexes, others, (summary_start, end), (end, len(raw)),
                  messages, topics)


CASES = [("chunk data", s) for s in range(8)] + [("chunk head", s) for s in range(4)] + \
    [("message index", s) for s in range(4)] + [("summary", s) for s in range(2)] + \
    [("footer", s) for s in range(2)]


def _flip(lay: Layout, kind: str, seed: int) -> tuple[bytes, int, int | None]:
    """The damaged bytes, the flipped byte's offset, and the chunk lost (its index)."""
    rng = random.Random(f"{kind} {seed}")
    if kind.startswith("chunk"):
        at, size, head = lay.chunks[rng.randrange(len(lay.chunks))]
        where = at + (rng.randrange(head) if kind == "chunk head" else
                      rng.randrange(head, size))
    elif kind == "message index":
        at, size = lay.indexes[rng.randrange(len(lay.indexes))]
        where = at + rng.randrange(size)
    else:
        lo, hi = lay.summary if kind == "summary" else lay.footer
        where = rng.randrange(lo, hi)
    return _flipped(lay, where, rng.randrange(8))


def _flipped(lay: Layout, where: int, bit: int) -> tuple[bytes, int, int | None]:
    """The file with bit ``bit`` of byte ``where`` flipped, and the chunk it loses (by the
    format: a flip in a chunk record loses it, unless in its time fields or in data mcap
    still reads with its CRC matching)."""
    bad = bytearray(lay.raw)
    bad[where] ^= 1 << bit
    for k, (at, size, head) in enumerate(lay.chunks):
        if at <= where < at + size:
            if at + 9 <= where < at + 9 + 16:         # message start and end time
                break
            if where < at + head or _read_chunk(bytes(bad[at + 9:at + size])) is None:
                return bytes(bad), where, k
    return bytes(bad), where, None


FIELDS = {  # record, offset in it, bit: a flip in each field of a chunk and a message index
    "chunk opcode to 0x07 (a message index's)": ("chunk", 0, 0),
    "chunk opcode to 0x86 (a writer's own)": ("chunk", 0, 7),
    "chunk length": ("chunk", 1, 3), "chunk length past the end": ("chunk", 6, 2),
    "chunk start time": ("chunk", 9 + 2, 5), "chunk end time": ("chunk", 9 + 8, 0),
    "chunk uncompressed size": ("chunk", 9 + 16, 4), "chunk CRC": ("chunk", 9 + 24, 0),
    "chunk compression's length": ("chunk", 9 + 28, 1),
    "chunk compression": ("chunk", 9 + 32, 0), "chunk compressed size": ("chunk", 9 + 36, 2),
    "index opcode to 0x05 (a message's)": ("index", 0, 1),
    "index opcode to 0x87 (a writer's own)": ("index", 0, 7), "index length": ("index", 1, 4),
    "index channel": ("index", 9, 0), "index entry count": ("index", 9 + 2, 4),
    "index entry's time": ("index", 9 + 6, 0), "index entry's offset": ("index", 9 + 14, 3),
    "data-end opcode": ("data end", 0, 2), "data-section CRC": ("data end", 9, 0),
    "footer's summary start": ("footer", 9, 0), "closing magic": ("footer", 29, 1),
    # outside any CRC but the data section's: the metadata's text, a channel's topic (the
    # summary's copy, whose CRC matches, is read instead) and its length
    "metadata text": ("metadata", 4000, 3), "channel topic": ("channel", 9 + 2 + 2 + 4 + 3, 1),
    "channel topic's length": ("channel", 9 + 2 + 2, 2)}


def _field(lay: Layout, name: str) -> tuple[bytes, int, int | None]:
    record, offset, bit = FIELDS[name]
    rng = random.Random(name)
    at = {"chunk": lambda: rng.choice(lay.chunks)[0], "index": lambda: rng.choice(
        lay.indexes)[0], "data end": lambda: lay.summary[0] - 13,
        "footer": lambda: lay.footer[0], "metadata": lambda: lay.others[0x0C][0][0],
        "channel": lambda: rng.choice(lay.others[0x04])[0]}[record]()
    return _flipped(lay, at + offset, bit)


def _expected(lay: Layout, lost: int | None) -> dict[str, np.ndarray]:
    rows = np.concatenate([m for i, m in enumerate(lay.messages) if i != lost])
    return {lay.topics[t]: rows[rows["topic"] == t] for t in np.unique(rows["topic"])}


def _scanned(path) -> tuple[dict[str, np.ndarray], LogScan]:
    parts: dict[str, list] = {}
    s = LogScan(path)
    for b in s:
        parts.setdefault(b.channel.topic, []).append(np.array(list(zip(
            [0] * len(b), b.session_ns.tolist(), b.sequence.tolist(),
            map(zlib.crc32, b.payloads), strict=True)), ROW))
    return {t: np.concatenate(p) for t, p in parts.items()}, s


def _same(got: dict[str, np.ndarray], want: dict[str, np.ndarray]) -> None:
    assert got.keys() == want.keys()
    for topic, w in want.items():
        g = got[topic]
        assert len(g) == len(w), topic
        for f in ("t", "seq", "crc"):
            assert (g[f] == w[f]).all(), (topic, f)


def _check(lay: Layout, bad: bytes, where: int, lost: int | None, path) -> None:
    path.write_bytes(bad)
    try:
        want = _expected(lay, lost)
        got, scan = _scanned(path)
        _same(got, want)
        h = scan.header
        assert h.truncated == ""
        offsets = [d["offset"] for d in h.damaged_chunks]
        assert offsets == ([] if lost is None else [lay.chunks[lost][0]]), (where, h)
        assert h.damaged_chunks or h.damaged_records, f"a flip at byte {where} went unseen"
        r = analyze(path)
        assert not r["complete"] and r["damaged_chunks"] == h.damaged_chunks
        assert r["damaged_records"] == h.damaged_records
        counts = {t: c["count"] for t, c in r["timing"]["channels"].items()}
        assert counts == {t: len(w) for t, w in want.items()}
    finally:
        path.unlink()


@pytest.mark.timeout(600)
@pytest.mark.parametrize(("kind", "seed"), CASES)
def test_a_flipped_bit_loses_at_most_its_chunk_and_is_named(layout, tmp_path, kind, seed):
    _check(layout, *_flip(layout, kind, seed), tmp_path / "flipped.mcap")


@pytest.mark.timeout(600)
@pytest.mark.parametrize("name", list(FIELDS))
def test_a_flip_in_each_field_of_the_records(layout, tmp_path, name):
    """Each field of a chunk's head, of a message index, the data end and the footer: the
    lengths and opcodes (the walk resynchronises), the CRCs and sizes."""
    _check(layout, *_field(layout, name), tmp_path / "flipped.mcap")


@pytest.mark.timeout(600)
def test_every_log_command_names_a_damaged_chunk_and_analyze_exits_1(layout, tmp_path,
                                                                     capsys):
    bad, _, lost = _flip(layout, "chunk data", 0)
    assert lost is not None
    path = tmp_path / "flipped.mcap"
    path.write_bytes(bad)
    want = _expected(layout, lost)
    try:
        assert main(["log", "info", str(path), "--json"]) == 0
        info = json.loads(capsys.readouterr().out)
        assert not info["complete"] and info["messages"] == sum(map(len, want.values()))
        assert [d["offset"] for d in info["damaged_chunks"]] == [layout.chunks[lost][0]]
        assert main(["export", str(path), "-o", str(tmp_path / "tables"), "--format",
                     "csv", "--topics", "base/state"]) == 0
        assert f"skipped at byte {layout.chunks[lost][0]}: " in capsys.readouterr().out
        manifest = json.loads((tmp_path / "tables" / "manifest.json").read_text())
        assert manifest["damaged_chunks"] == info["damaged_chunks"]
        (rows,) = [f["rows"] for f in manifest["files"] if f.get("topic", "").endswith(
            "base/state")]
        assert rows == len(want["rpoemu/tamu-asoc/base/state"])
        assert main(["analyze", str(path)]) == 1
        first = capsys.readouterr().out.splitlines()[0]
        at = layout.chunks[lost][0]
        assert first.startswith(f"{path}: FAIL: ") and \
            f"1 damaged chunk skipped: at byte {at} (its CRC does not match its data)" in first
        assert main(["analyze", str(path), "--allow-incomplete"]) == 0
        first = capsys.readouterr().out.splitlines()[0]
        assert first.startswith(f"{path}: PASS (incomplete, analysed anyway: ") and \
            f"1 damaged chunk skipped: at byte {at} (" in first
    finally:
        path.unlink()


def _recovered(path) -> dict[str, np.ndarray]:
    """Every message of a log by mcap's stream reader, CRCs (chunks, data section) checked."""
    topics: dict[int, str] = {}
    parts: dict[str, list] = {}
    with path.open("rb") as f:
        for rec in StreamReader(f, validate_crcs=True).records:
            if isinstance(rec, Channel):
                topics[rec.id] = rec.topic
            elif isinstance(rec, Message):
                parts.setdefault(topics[rec.channel_id], []).append(
                    (0, rec.publish_time, rec.sequence, zlib.crc32(rec.data)))
    return {t: np.array(p, ROW) for t, p in parts.items()}


@pytest.mark.timeout(900)
@pytest.mark.parametrize("case", [("chunk data", 1), "chunk length", ("message index", 0),
                                  "index opcode to 0x87 (a writer's own)", ("summary", 0),
                                  "channel topic"])
def test_log_recover_salvages_every_intact_chunk(layout, tmp_path, capsys, case):
    bad, where, lost = _field(layout, case) if isinstance(case, str) else _flip(layout, *case)
    path, fixed = tmp_path / "flipped.mcap", tmp_path / "fixed.mcap"
    path.write_bytes(bad)
    try:
        assert main(["log", "recover", str(path), "-o", str(fixed)]) == 0
        out = capsys.readouterr().out
        want = _expected(layout, lost)
        n = sum(map(len, want.values()))
        dropped = 0 if lost is None else 1
        assert f": {n} messages of {len(layout.chunks) - dropped} intact chunks written to " \
            f"{fixed}; {dropped} damaged chunk" in out, out
        _same(_recovered(fixed), want)
        assert main(["log", "info", str(fixed), "--json"]) == 0
        info = json.loads(capsys.readouterr().out)
        assert info["complete"] and info["messages"] == n
    finally:
        path.unlink()
        fixed.unlink(missing_ok=True)
