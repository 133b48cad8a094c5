"""One pass over an MCAP log in bounded memory, a round of chunks at a time: the top-level
records come from :class:`rpoemu.runtime.mcap_walk.Walk` (each judged by its structure, a
damaged one skipped); each chunk is inflated (on a second thread: zstd and the CRC release
the GIL) straight into its round's buffer (about ROUND_BYTES) and its CRC checked; then
every message of the round is found through the chunks' message indexes, each entry checked
against the message it points at, and its log time, sequence number and payload span
gathered with numpy, once per round, and handed on as one batch per channel. mcap's own
reader builds a record object per message; this reads the demo log several times faster
(docs/benchmarks.md). The next round inflates while one is handed on.

A file whose footer and closing magic are there is whole; one that ends early is read up to
its last complete record and flagged ``truncated`` (a killed recorder, a full disk). A chunk
that does not inflate, whose CRC does not match or that the walk had to skip is counted and
named in ``damaged_chunks`` (its byte offset and why) and the rest is read; a chunk whose
message indexes do not match its messages is read record by record (its data is what its
CRC vouches for) and named in ``damaged_records``, with the other damage outside the chunks'
data (the summary, the footer, a record the walk skipped, the data section's CRC). Another
writer's file (channels inside chunks, no message indexes, messages outside chunks, lz4 or
uncompressed chunks) reads as well.
"""

from __future__ import annotations

import struct
from collections import deque
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from rpoemu.log.chunk_index import Entries
from rpoemu.runtime.mcap_chunk import CHUNK_HEAD, ChunkError, inflate_into
from rpoemu.runtime.mcap_log import schema_key
from rpoemu.runtime.mcap_walk import Walk
from rpoemu.runtime.mcap_writer import (
    OP_CHANNEL,
    OP_CHUNK,
    OP_MESSAGE,
    OP_MESSAGE_INDEX,
    OP_METADATA,
    OP_SCHEMA,
)

_HEAD = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")                # channel, sequence, log time, publish time
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
ROUND_BYTES = 12 << 20
"""Inflated bytes handed on together (a round: about 48 of the recorder's 256 KB chunks,
35 000 of its states): numpy's cost per call is then paid per round, not per chunk and
channel (docs/benchmarks.md, log analysis)."""


@dataclass(frozen=True)
class Channel:
    id: int
    topic: str
    schema: str                  # the schema's name ("rpoemu.BaseState"), "" for raw bytes
    schema_data: bytes           # the schema the log itself holds: a JSON Schema, or IDL
    encoding: str = "json"       # the messages' ("json" or "cdr": rpoemu.runtime.wire)


class Batch:
    """Messages on one channel, in file order: ``session_ns`` (int64: the session clock, the
    records' publish_time; an rpoemu log's log_time is the real date, for viewers),
    ``sequence`` (int64) and the payloads, as bytes (``payloads``, made on first use) or
    where they lie in the decompressed chunks (``spans``: (chunk, starts, ends)), which a
    fixed-layout reader gathers with numpy, without a bytes object per message."""

    __slots__ = ("channel", "session_ns", "sequence", "spans", "_payloads")

    def __init__(self, channel: Channel, session_ns: np.ndarray, sequence: np.ndarray,
                 payloads: list[bytes] | None = None,
                 spans: tuple[tuple[bytes, np.ndarray, np.ndarray], ...] = ()) -> None:
        self.channel, self.session_ns, self.sequence = channel, session_ns, sequence
        self.spans = spans if payloads is None else ()
        self._payloads = payloads

    def __len__(self) -> int:
        return len(self.session_ns)

    @property
    def payloads(self) -> list[bytes]:
        if self._payloads is None:
            self._payloads = [bytes(data[a:b]) for data, starts, ends in self.spans
                              for a, b in zip(starts.tolist(), ends.tolist(), strict=True)]
        return self._payloads

    @property
    def nbytes(self) -> int:
        """The payloads' bytes."""
        if self._payloads is not None:
            return sum(map(len, self._payloads))
        return int(sum((ends - starts).sum() for _, starts, ends in self.spans))

    @classmethod
    def joined(cls, parts: list[Batch]) -> Batch:
        """One batch of several of one channel, in their order."""
        if len(parts) == 1:
            return parts[0]
        times = np.concatenate([b.session_ns for b in parts])
        seqs = np.concatenate([b.sequence for b in parts])
        if all(b._payloads is None for b in parts):
            return cls(parts[0].channel, times, seqs, spans=tuple(
                s for b in parts for s in b.spans))
        return cls(parts[0].channel, times, seqs, [p for b in parts for p in b.payloads])


@dataclass
class Header:
    """What a log says besides its messages: metadata and channels (filled as it is read),
    and how whole the file is (final once every message is read)."""

    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    truncated: str = ""
    """Why the file ends early ("" when it does not)."""
    damaged_chunks: list[dict] = field(default_factory=list)
    """Chunks skipped, in file order: ``{"offset": byte, "why": text}``."""
    damaged_records: list[dict] = field(default_factory=list)
    """The other damage (no message lost by it), in file order, as ``damaged_chunks``."""


def _string(b, pos: int) -> tuple[str, int]:
    n = _U32.unpack_from(b, pos)[0]
    return bytes(b[pos + 4:pos + 4 + n]).decode(), pos + 4 + n


def _string_map(b, pos: int) -> tuple[dict[str, str], int]:
    end = pos + 4 + _U32.unpack_from(b, pos)[0]
    pos += 4
    out = {}
    while pos < end:
        k, pos = _string(b, pos)
        v, pos = _string(b, pos)
        out[k] = v
    return out, end


LOOSE = 32768
"""Messages outside chunks handed on together (another writer's unchunked file)."""


class _Chunk:
    __slots__ = ("inflating", "at", "size", "offset", "indexes")

    def __init__(self, inflating: Future, at: int, size: int, offset: int) -> None:
        self.inflating, self.at, self.size, self.offset = inflating, at, size, offset
        self.indexes: list[bytes] = []


class _Round:
    """Chunks inflated into one buffer (``capacity`` bytes, not zeroed), their message
    indexes beside them: handed on together."""

    __slots__ = ("buf", "used", "chunks")

    def __init__(self, capacity: int) -> None:
        self.buf = np.empty(capacity, np.uint8)
        self.used = 0
        self.chunks: list[_Chunk] = []

    def fits(self, size: int) -> bool:
        return self.used + size <= len(self.buf)

    def add(self, pool: ThreadPoolExecutor, inflate, body: bytes, size: int, offset: int
            ) -> None:
        at = self.used
        self.used += size
        dest = memoryview(self.buf)[at:at + size]
        self.chunks.append(_Chunk(pool.submit(inflate, body, dest), at, size, offset))


class LogScan:
    """``for batch in LogScan(path): ...`` (or ``rounds()``: the batches of each round
    together); ``header`` fills as the file is read (metadata and channels come before
    the messages that need them)."""

    def __init__(self, path: str | Path, check_crc: bool = True) -> None:
        self.path = Path(path)
        self.check_crc = check_crc
        self.header = Header()
        self._schemas: dict[int, tuple[str, bytes]] = {}
        self._summary: dict[int, dict[int, bytes]] = {}
        self.position = 0
        """The file offset the reading has reached (for a progress line)."""

    def __iter__(self) -> Iterator[Batch]:
        for batches in self.rounds():
            yield from batches

    def head(self) -> Header:
        """The header as far as the first chunk or message (an rpoemu log's metadata and
        first channels), read without inflating anything."""
        with self.path.open("rb") as f:
            walk = Walk(f)
            self._summary = walk.summary
            for pos, op, body in walk.records():
                if op in (OP_CHUNK, OP_MESSAGE):
                    break
                if op in (OP_SCHEMA, OP_CHANNEL, OP_METADATA):
                    self._meta_record(op, body, pos)
        return self.header

    def rounds(self) -> Iterator[list[Batch]]:
        """The messages, a round at a time (about ROUND_BYTES of them inflated: one batch
        per channel and round), in file order. While one round is handed on, the next
        inflates on the second thread. A damaged chunk is skipped (``header``)."""
        with self.path.open("rb") as f, ThreadPoolExecutor(1) as pool:
            walk = Walk(f)
            self._summary = walk.summary
            closed: deque[_Round] = deque()          # inflating, in file order
            filling: _Round | None = None
            loose: list[bytes] = []                  # messages outside chunks (not ours)
            for pos, op, body in walk.records():
                self.position = pos
                if op == OP_CHUNK:
                    if loose:
                        yield from self._drain(closed, None, loose)
                        loose = []
                    size = CHUNK_HEAD.unpack_from(body, 0)[2]   # the walk's: a size read
                    if filling is None or not filling.fits(size):
                        if filling is not None:
                            closed.append(filling)
                        if len(closed) >= 2:         # one handed on, one inflating
                            yield self._batches(closed.popleft())
                        filling = _Round(max(ROUND_BYTES, size))
                    filling.add(pool, self._inflate, body, size, pos)
                    continue
                if op == OP_MESSAGE_INDEX and filling is not None and filling.chunks:
                    filling.chunks[-1].indexes.append(body)
                    continue
                # what follows may need what came before (a channel, its messages)
                yield from self._drain(closed, filling, [] if op == OP_MESSAGE else loose)
                filling = None
                if op == OP_MESSAGE:
                    loose.append(body)
                    if len(loose) >= LOOSE:            # a file of them: bounded memory too
                        yield from self._drain(closed, None, loose)
                        loose = []
                    continue
                loose = []
                if op in (OP_SCHEMA, OP_CHANNEL, OP_METADATA):
                    self._meta_record(op, body, pos)
            yield from self._drain(closed, filling, loose)
        self.position = walk.size
        self._judged(walk)

    def _judged(self, walk: Walk) -> None:
        """The walk's verdicts joined to the scan's own, in file order."""
        h = self.header
        if walk.truncated:
            h.truncated = (f"{self.path}: the file ends early (its writer died or its disk "
                           f"failed); {walk.truncated}")
        h.damaged_chunks = sorted(h.damaged_chunks + walk.damaged_chunks,
                                  key=lambda d: d["offset"])
        h.damaged_records += walk.crc_damage(bool(h.damaged_chunks or h.damaged_records))
        h.damaged_records = sorted(h.damaged_records + walk.damaged_records,
                                   key=lambda d: d["offset"])

    def _damaged(self, offset: int, why: str, chunk: bool = True) -> None:
        (self.header.damaged_chunks if chunk else self.header.damaged_records).append(
            {"offset": offset, "why": why})

    def _drain(self, closed: deque, filling: _Round | None, loose: list[bytes]
               ) -> Iterator[list[Batch]]:
        """What is held, in file order (rounds and loose messages are never both held)."""
        while closed:
            yield self._batches(closed.popleft())
        if filling is not None:
            yield self._batches(filling)
        if loose:
            yield self._record_by_record(b"".join(_HEAD.pack(OP_MESSAGE, len(b)) + b
                                                  for b in loose))

    def _meta_record(self, op: int, b: bytes, pos: int | None = None) -> None:
        """A schema, channel or metadata record (``pos``: at the top level, where a summary
        whose CRC matched vouches for the schemas and channels)."""
        if pos is not None and op in self._summary:
            kept = self._summary[op].get(_U16.unpack_from(b, 0)[0])
            if kept is not None and kept != b:
                self._damaged(pos, "it differs from the summary's copy (whose CRC matches): "
                              "that is read instead", chunk=False)
                b = kept
        try:
            self._parse_meta(op, b)
        except UnicodeDecodeError as err:
            if pos is None:
                raise ChunkError(f"a record inside it does not decode: {err}") from err
            self._damaged(pos, f"its text does not decode: {err}", chunk=False)

    def _parse_meta(self, op: int, b: bytes) -> None:
        if op == OP_SCHEMA:
            sid = _U16.unpack_from(b, 0)[0]
            name, pos = _string(b, 2)
            _, pos = _string(b, pos)                     # encoding
            n = _U32.unpack_from(b, pos)[0]
            self._schemas[sid] = (name, bytes(b[pos + 4:pos + 4 + n]))
        elif op == OP_CHANNEL:
            cid, sid = struct.unpack_from("<HH", b, 0)
            topic, pos = _string(b, 4)
            encoding, _ = _string(b, pos)
            if sid not in self._schemas and sid in self._summary.get(OP_SCHEMA, {}):
                self._parse_meta(OP_SCHEMA, self._summary[OP_SCHEMA][sid])
            name, data = self._schemas.get(sid, ("", b""))
            self.header.channels[cid] = Channel(cid, topic, schema_key(name), data, encoding)
        else:
            name, pos = _string(b, 0)
            self.header.metadata[name], _ = _string_map(b, pos)

    def _channel(self, cid: int) -> Channel:
        """A channel by id; one whose record was lost, from the summary (CRC-checked)."""
        if cid not in self.header.channels and cid in self._summary.get(OP_CHANNEL, {}):
            self._parse_meta(OP_CHANNEL, self._summary[OP_CHANNEL][cid])
        return self.header.channels.get(cid) or Channel(cid, f"#channel-{cid}", "", b"")

    def _inflate(self, body: bytes, dest: memoryview) -> None:
        inflate_into(body, dest, self.check_crc)

    def _batches(self, rnd: _Round) -> list[Batch]:
        """A round's messages as one batch per channel and run of chunks read through their
        message indexes (each entry checked against the message it points at: every field
        of every message gathered with numpy, once per round); a chunk without indexes, or
        whose indexes do not match its messages, record by record, in its place."""
        buf, ok = rnd.buf, []
        for c in rnd.chunks:
            try:
                c.inflating.result()
                ok.append(c)
            except ChunkError as err:
                self._damaged(c.offset, str(err))
        found = Entries(buf, [c for c in ok if c.indexes])
        out: list[Batch] = []
        start = 0
        for k, c in enumerate(ok):
            if c.indexes and found.whole[id(c)]:
                continue
            out += self._indexed(found, ok[start:k])
            out += self._chunk_by_records(c, buf, found)
            start = k + 1
        return out + self._indexed(found, ok[start:])

    def _indexed(self, found: Entries, chunks: list[_Chunk]) -> list[Batch]:
        return [Batch(self._channel(cid), times, seqs, spans=((found.buf, starts, ends),))
                for cid, times, seqs, starts, ends in found.runs(chunks)]

    def _chunk_by_records(self, c: _Chunk, buf: np.ndarray, found: Entries) -> list[Batch]:
        try:
            batches = self._record_by_record(bytes(buf[c.at:c.at + c.size]))
        except ChunkError as err:
            self._damaged(c.offset, str(err))
            return []
        n, listed = sum(map(len, batches)), found.listed.get(id(c), 0)
        if c.indexes and (found.bad[id(c)] or n != listed):
            what = "point at records that are not its messages" if found.bad[id(c)] else \
                f"list {listed} of its {n} messages"
            self._damaged(c.offset, f"its message indexes {what}: it is read record by record",
                          chunk=False)
        return batches

    def _record_by_record(self, data: bytes) -> list[Batch]:
        """Records one by one (a chunk without message indexes, or whose indexes do not
        match it, or messages outside chunks).
        :raises ChunkError: a record that runs past the end of the data"""
        groups: dict[int, tuple[list, list, list]] = {}
        pos, end = 0, len(data)
        while pos + 9 <= end:
            op, length = _HEAD.unpack_from(data, pos)
            pos += 9
            if pos + length > end or op == OP_MESSAGE and length < _MSG.size:
                raise ChunkError("a record inside it runs past its end")
            if op == OP_MESSAGE:
                cid, seq, _, publish = _MSG.unpack_from(data, pos)
                g = groups.setdefault(cid, ([], [], []))
                g[0].append(publish)
                g[1].append(seq)
                g[2].append(data[pos + _MSG.size:pos + length])
            elif op in (OP_SCHEMA, OP_CHANNEL):
                self._meta_record(op, data[pos:pos + length])
            pos += length
        return [Batch(self._channel(cid), np.array(times, np.int64), np.array(seqs, np.int64),
                      payloads) for cid, (times, seqs, payloads) in groups.items()]
