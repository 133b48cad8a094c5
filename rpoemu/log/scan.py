"""One pass over an MCAP log, chunk by chunk, in bounded memory: the records' heads are read
with ``struct``, each chunk decompressed once (on a second thread, one chunk ahead: zstd
releases the GIL) and its CRC checked, its messages handed on grouped by channel (log times
and sequence numbers as arrays, payloads as bytes), found through the chunk's message
indexes with numpy rather than record by record. mcap's own reader builds a record object
per message; this reads the demo log about 3x faster (docs/benchmarks.md).

A file cut anywhere (a killed recorder, a full disk) is read up to its last complete record
and flagged ``truncated``; a CRC that does not match is a RecordingError.
"""

from __future__ import annotations

import struct
import zlib
from collections import deque
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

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
AHEAD = 48
"""Chunks decompressed ahead of the one being handed on (256 KB each inflated: 12 MB): as
many as a round of :data:`rpoemu.log.model.COALESCE` messages fills, so that the next
round can inflate on the second core while this one is decoded."""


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
            self._payloads = [data[a:b] for data, starts, ends in self.spans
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


class _Blocks:
    """``read(n)`` from a file, served from blocks of ``BLOCK`` bytes: most of a log's records
    are small (a message index per channel and chunk): two ``f.read`` calls each were 31 634
    calls for the demo log."""

    BLOCK = 4 << 20

    def __init__(self, f) -> None:
        self._f, self._buf, self._at = f, b"", 0

    def read(self, n: int) -> bytes:
        if self._at + n > len(self._buf):
            rest = self._buf[self._at:]
            self._buf, self._at = rest + self._f.read(max(self.BLOCK, n - len(rest))), 0
        out = self._buf[self._at:self._at + n]
        self._at += n
        return out


class LogScan:
    """``for batch in LogScan(path): ...``; ``header`` fills as the file is read (metadata
    and channels come before the messages that need them)."""

    def __init__(self, path: str | Path, check_crc: bool = True) -> None:
        self.path = Path(path)
        self.check_crc = check_crc
        self.header = Header()
        self._schemas: dict[int, tuple[str, bytes]] = {}

    def __iter__(self) -> Iterator[Batch]:
        with self.path.open("rb") as f, ThreadPoolExecutor(1) as pool:
            limit, whole = complete_prefix(f)
            if not whole:
                self.header.truncated = (f"{self.path}: the file ends early (its writer died "
                                         f"or its disk failed); read up to byte {limit} of "
                                         f"{self.path.stat().st_size}")
            if limit < len(MAGIC):
                return
            f.seek(len(MAGIC))
            pos = len(MAGIC)
            read = _Blocks(f).read
            ahead: deque[tuple] = deque()            # chunks decompressing, with their indexes
            while pos + 9 <= limit:
                op, length = _HEAD.unpack(read(9))
                body = read(length)
                pos += 9 + length
                if op == OP_MESSAGE_INDEX and ahead:
                    ahead[-1][1].append(body)
                    continue
                if op == OP_CHUNK:
                    if len(ahead) >= AHEAD:
                        yield from self._chunk_messages(*ahead.popleft())
                    ahead.append((pool.submit(self._decompress, body), []))
                    continue
                while ahead:                             # what follows needs what came
                    yield from self._chunk_messages(*ahead.popleft())
                if op in (OP_SCHEMA, OP_CHANNEL, OP_METADATA):
                    self._meta_record(op, body)
                elif op == OP_MESSAGE:                   # outside chunks (not ours)
                    cid, seq, _, publish = _MSG.unpack_from(body, 0)
                    yield Batch(self._channel(cid), np.array([publish], np.int64),
                                np.array([seq], np.int64), [body[_MSG.size:]])
            while ahead:
                yield from self._chunk_messages(*ahead.popleft())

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

    def _decompress(self, body: bytes) -> bytes:
        _, _, size, crc = _CHUNK.unpack_from(body, 0)
        compression, pos = _string(body, _CHUNK.size)
        n = _U64.unpack_from(body, pos)[0]
        raw = body[pos + 8:pos + 8 + n]
        if compression == "zstd":
            data = zstandard.ZstdDecompressor().decompress(raw, max_output_size=size)
        elif compression == "":
            data = raw
        else:
            raise RecordingError(f"{self.path}: a chunk compressed with {compression!r}, "
                                 "which rpoemu does not read")
        if self.check_crc and crc and zlib.crc32(data) != crc:
            raise RecordingError(f"{self.path}: a chunk's CRC does not match its data")
        return data

    def _chunk_messages(self, future, indexes: list[bytes]) -> Iterator[Batch]:
        data = future.result()
        if not indexes:
            yield from self._record_by_record(data)
            return
        view = data
        # every channel's offsets at once: numpy's cost per call is paid per chunk, not per
        # channel and chunk (three gathers of ~10 messages each cost more than the bytes)
        cids = [_U16.unpack_from(body, 0)[0] for body in indexes]
        parts = [np.frombuffer(body, "<u8", offset=6)[1::2] for body in indexes]
        offsets = np.concatenate(parts).astype(np.int64)
        times = _gather(view, offsets + _PUBLISH, "<u8").astype(np.int64)
        ends = offsets + 9 + _gather(view, offsets + 1, "<u8").astype(np.int64)
        seqs = _gather(view, offsets + 11, "<u4").astype(np.int64)
        starts = offsets + _PAYLOAD
        at = 0
        for cid, part in zip(cids, parts, strict=True):
            k = at + len(part)
            yield Batch(self._channel(cid), times[at:k], seqs[at:k],
                        spans=((data, starts[at:k], ends[at:k]),))
            at = k

    def _record_by_record(self, data: bytes) -> Iterator[Batch]:
        """A chunk without message indexes (another writer's): its records one by one."""
        groups: dict[int, tuple[list, list, list]] = {}
        pos, end = 0, len(data)
        while pos < end:
            op, length = _HEAD.unpack_from(data, pos)
            pos += 9
            if op == OP_MESSAGE:
                cid, seq, _, publish = _MSG.unpack_from(data, pos)
                g = groups.setdefault(cid, ([], [], []))
                g[0].append(publish)
                g[1].append(seq)
                g[2].append(data[pos + _MSG.size:pos + length])
            elif op in (OP_SCHEMA, OP_CHANNEL):
                self._meta_record(op, data[pos:pos + length])
            pos += length
        for cid, (times, seqs, payloads) in groups.items():
            yield Batch(self._channel(cid), np.array(times, np.int64),
                        np.array(seqs, np.int64), payloads)
