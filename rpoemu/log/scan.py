"""One pass over an MCAP log in bounded memory, a round of chunks at a time: the records'
heads are read with ``struct``; each chunk is inflated (on a second thread: zstd and the CRC
release the GIL) straight into its round's buffer (about ROUND_BYTES) and its CRC checked;
then every message of the round is found through the chunks' message indexes and its log
time, sequence number and payload span gathered with numpy, once per round, and handed on
as one batch per channel. mcap's own reader builds a record object per message; this reads
the demo log several times faster (docs/benchmarks.md). The next round inflates while one
is handed on.

A file whose footer and closing magic are there is whole; any other is read up to its last
complete record and flagged ``truncated`` (a killed recorder, a full disk). A chunk that does
not inflate, whose CRC does not match or whose index points at no message is a
RecordingError; another writer's file (channels inside chunks, no message indexes, messages
outside chunks, lz4 or uncompressed chunks) reads as well.
"""

from __future__ import annotations

import struct
import zlib
from collections import deque
from collections.abc import Iterator
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import lz4.frame
import numpy as np
import zstandard

from rpoemu.errors import RecordingError
from rpoemu.runtime.mcap_log import MAGIC, complete_prefix, schema_key

OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX, OP_METADATA = \
    0x03, 0x04, 0x05, 0x06, 0x07, 0x0C
_HEAD = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")                # channel, sequence, log time, publish time
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_CHUNK = struct.Struct("<QQQI")              # start, end, uncompressed size, CRC
_PAYLOAD = 9 + _MSG.size                     # a message record's bytes before its payload
_PUBLISH = 9 + 2 + 4 + 8                     # ... and before its publish_time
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
    """What a log says besides its messages: metadata and channels (filled as it is read)."""

    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    truncated: str = ""
    """Why the file ends early ("" when it is whole)."""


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


def at_every_byte(data: bytes, dtype) -> np.ndarray:
    """``data`` as items of ``dtype`` starting at every byte (a view, stride 1): indexing it
    with byte offsets reads unaligned items with one numpy call, no index matrix."""
    dtype = np.dtype(dtype)
    return np.ndarray((max(len(data) - dtype.itemsize + 1, 0),), dtype, data, 0, (1,))


def _gather(data: bytes, at: np.ndarray, dtype: str) -> np.ndarray:
    """Little-endian integers of ``dtype`` at byte offsets ``at`` (unaligned)."""
    return at_every_byte(data, dtype)[at]


LOOSE = 32768
"""Messages outside chunks handed on together (another writer's unchunked file)."""
MAX_CHUNK_BYTES = 1 << 30
"""A chunk said to inflate to more is corrupt (mcap's writers default to 1 MB, ours 256 KB)."""
BLOCK = 4 << 20
"""Bytes read at a time: most records are small (a message index per channel and chunk:
two ``f.read`` calls each were 31 634 calls for the demo log)."""


class _Round:
    """Chunks inflated into one buffer (``capacity`` bytes, not zeroed), their message
    indexes beside them: handed on together."""

    __slots__ = ("buf", "used", "chunks")

    def __init__(self, capacity: int) -> None:
        self.buf = np.empty(capacity, np.uint8)
        self.used = 0
        self.chunks: list[tuple[Future, int, int, list[bytes]]] = []   # (inflating, at, size)

    def fits(self, size: int) -> bool:
        return self.used + size <= len(self.buf)

    def add(self, pool: ThreadPoolExecutor, inflate, body: bytes, size: int) -> None:
        at = self.used
        self.used += size
        dest = memoryview(self.buf)[at:at + size]
        self.chunks.append((pool.submit(inflate, body, dest), at, size, []))


class LogScan:
    """``for batch in LogScan(path): ...`` (or ``rounds()``: the batches of each round
    together); ``header`` fills as the file is read (metadata and channels come before
    the messages that need them)."""

    def __init__(self, path: str | Path, check_crc: bool = True) -> None:
        self.path = Path(path)
        self.check_crc = check_crc
        self.header = Header()
        self._schemas: dict[int, tuple[str, bytes]] = {}

    def __iter__(self) -> Iterator[Batch]:
        for batches in self.rounds():
            yield from batches

    def head(self) -> Header:
        """The header as far as the first chunk or message (an rpoemu log's metadata and
        first channels), read without inflating anything."""
        with self.path.open("rb") as f:
            limit, _ = complete_prefix(f)
            for op, body in self._top_records(f, limit):
                if op in (OP_CHUNK, OP_MESSAGE):
                    break
                if op in (OP_SCHEMA, OP_CHANNEL, OP_METADATA):
                    self._meta_record(op, body)
        return self.header

    def rounds(self) -> Iterator[list[Batch]]:
        """The messages, a round at a time (about ROUND_BYTES of them inflated: one batch
        per channel and round), in file order. While one round is handed on, the next
        inflates on the second thread.
        :raises RecordingError: a chunk that does not inflate or whose CRC does not match"""
        with self.path.open("rb") as f, ThreadPoolExecutor(1) as pool:
            limit, whole = complete_prefix(f)
            if not whole:
                self._cut(limit)
            if limit < len(MAGIC):
                return
            closed: deque[_Round] = deque()          # inflating, in file order
            filling: _Round | None = None
            loose: list[bytes] = []                  # messages outside chunks (not ours)
            for op, body in self._top_records(f, limit):
                if op == OP_CHUNK:
                    if loose:
                        yield from self._drain(closed, None, loose)
                        loose = []
                    size = _U64.unpack_from(body, 16)[0]
                    if size > MAX_CHUNK_BYTES:
                        raise RecordingError(f"{self.path}: a chunk says it inflates to "
                                             f"{size} bytes (over {MAX_CHUNK_BYTES})")
                    if filling is None or not filling.fits(size):
                        if filling is not None:
                            closed.append(filling)
                        if len(closed) >= 2:         # one handed on, one inflating
                            yield self._batches(closed.popleft())
                        filling = _Round(max(ROUND_BYTES, size))
                    filling.add(pool, self._inflate, body, size)
                    continue
                if op == OP_MESSAGE_INDEX and filling is not None and filling.chunks:
                    filling.chunks[-1][3].append(body)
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
                    self._meta_record(op, body)
            yield from self._drain(closed, filling, loose)

    def _top_records(self, f, limit: int) -> Iterator[tuple[int, bytes]]:
        """(opcode, content) of each top-level record up to ``limit``, read in blocks. A
        record said to end past ``limit`` (a length the footer check could not see) ends the
        file there."""
        pos = len(MAGIC)
        f.seek(pos)
        buf, at = b"", 0
        while pos + 9 <= limit:
            if at + 9 > len(buf):
                buf, at = buf[at:] + f.read(BLOCK), 0
            op, length = _HEAD.unpack_from(buf, at)
            if pos + 9 + length > limit:
                self._cut(pos)
                return
            end = at + 9 + length
            if end > len(buf):
                buf = buf[at:] + f.read(max(BLOCK, end - len(buf)))
                end, at = end - at, 0
            yield op, buf[at + 9:end]
            pos += 9 + length
            at = end

    def _cut(self, limit: int) -> None:
        self.header.truncated = (f"{self.path}: the file ends early (its writer died or its "
                                 f"disk failed); read up to byte {limit} of "
                                 f"{self.path.stat().st_size}")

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

    def _meta_record(self, op: int, b: bytes) -> None:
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
            name, data = self._schemas.get(sid, ("", b""))
            self.header.channels[cid] = Channel(cid, topic, schema_key(name), data, encoding)
        else:
            name, pos = _string(b, 0)
            self.header.metadata[name], _ = _string_map(b, pos)

    def _channel(self, cid: int) -> Channel:
        return self.header.channels.get(cid) or Channel(cid, f"#channel-{cid}", "", b"")

    def _inflate(self, body: bytes, dest: memoryview) -> None:
        """One chunk into its place in the round (on the second thread: zstd and the CRC
        release the GIL)."""
        _, _, size, crc = _CHUNK.unpack_from(body, 0)
        compression, pos = _string(body, _CHUNK.size)
        n = _U64.unpack_from(body, pos)[0]
        raw = memoryview(body)[pos + 8:pos + 8 + n]
        if compression == "zstd":
            got = 0
            try:
                with zstandard.ZstdDecompressor().stream_reader(raw) as inflating:
                    while got < size and (k := inflating.readinto(dest[got:])):
                        got += k
            except zstandard.ZstdError as err:
                raise RecordingError(f"{self.path}: a chunk does not inflate: {err}") from err
        elif compression in ("", "lz4"):       # lz4: another writer's (mcap's own can)
            try:
                data = lz4.frame.decompress(raw) if compression else raw
            except RuntimeError as err:
                raise RecordingError(f"{self.path}: a chunk does not inflate: {err}") from err
            got = min(len(data), size)
            dest[:got] = data[:got]
        else:
            raise RecordingError(f"{self.path}: a chunk compressed with {compression!r}, "
                                 "which rpoemu does not read")
        if got != size:
            raise RecordingError(f"{self.path}: a chunk holds {got} bytes, not the {size} its "
                                 "header says")
        if self.check_crc and crc and zlib.crc32(dest) != crc:
            raise RecordingError(f"{self.path}: a chunk's CRC does not match its data")

    def _batches(self, rnd: _Round) -> list[Batch]:
        """A round's messages as one batch per channel (found through the chunks' message
        indexes: every field of every message gathered with numpy, once per round)."""
        buf, out = rnd.buf, []
        cids, parts, bases, ends_of = [], [], [], []
        for future, at, size, indexes in rnd.chunks:
            future.result()
            if not indexes:                          # another writer's chunk
                out += self._record_by_record(bytes(buf[at:at + size]))
                continue
            ids = [_U16.unpack_from(body, 0)[0] for body in indexes]
            if not self.header.channels.keys() >= set(ids):
                self._record_by_record(bytes(buf[at:at + size]), messages=False)
            cids += ids
            for body in indexes:
                parts.append(np.frombuffer(body, "<u8", offset=6)[1::2])
                bases.append(at)
                ends_of.append(at + size)
        if not parts:
            return out
        lengths = np.fromiter(map(len, parts), np.int64, len(parts))
        lows = np.repeat(bases, lengths)
        offsets = np.concatenate(parts).astype(np.int64) + lows
        limits = np.repeat(ends_of, lengths)
        cid_of = np.repeat(np.array(cids, np.int64), lengths)
        order = np.argsort(cid_of, kind="stable")        # by channel, each in index order
        offsets, lows, limits, cid_of = offsets[order], lows[order], limits[order], \
            cid_of[order]
        inside = (offsets >= lows) & (offsets + _PAYLOAD <= limits)
        if not inside.all() or (_gather(buf, offsets, "u1") != OP_MESSAGE).any():
            raise RecordingError(f"{self.path}: a message index points at no message")
        ends = offsets + 9 + _gather(buf, offsets + 1, "<u8").astype(np.int64)
        if (ends > limits).any():
            raise RecordingError(f"{self.path}: a message runs past the end of its chunk")
        times = _gather(buf, offsets + _PUBLISH, "<u8").astype(np.int64)
        seqs = _gather(buf, offsets + 11, "<u4").astype(np.int64)
        starts = offsets + _PAYLOAD
        cuts = np.flatnonzero(np.diff(cid_of)) + 1
        for a, b in zip([0, *cuts.tolist()], [*cuts.tolist(), len(cid_of)], strict=True):
            out.append(Batch(self._channel(int(cid_of[a])), times[a:b], seqs[a:b],
                             spans=((buf, starts[a:b], ends[a:b]),)))
        return out

    def _record_by_record(self, data: bytes, messages: bool = True) -> list[Batch]:
        """Records one by one (another writer's chunk without message indexes, or its
        messages outside chunks); without ``messages``, only its schemas and channels (an
        indexed chunk that holds the channels its messages need: mcap's own writer's)."""
        groups: dict[int, tuple[list, list, list]] = {}
        pos, end = 0, len(data)
        while pos + 9 <= end:
            op, length = _HEAD.unpack_from(data, pos)
            pos += 9
            if pos + length > end:
                raise RecordingError(f"{self.path}: a record runs past the end of its chunk")
            if op == OP_MESSAGE and messages:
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
