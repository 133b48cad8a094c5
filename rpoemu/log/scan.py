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
from rpoemu.runtime.mcap_log import MAGIC, complete_prefix

OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK, OP_MESSAGE_INDEX, OP_METADATA = \
    0x03, 0x04, 0x05, 0x06, 0x07, 0x0C
_HEAD = struct.Struct("<BQ")
_MSG = struct.Struct("<HIQQ")                # channel, sequence, log time, publish time
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
_CHUNK = struct.Struct("<QQQI")              # start, end, uncompressed size, CRC
_PAYLOAD = 9 + _MSG.size                     # a message record's bytes before its payload
_PUBLISH = 9 + 2 + 4 + 8                     # ... and before its publish_time
AHEAD = 4
"""Chunks decompressed ahead of the one being handed on (256 KB each, about 1 MB inflated)."""


@dataclass(frozen=True)
class Channel:
    id: int
    topic: str
    schema: str                  # the schema's name ("rpoemu.BaseState"), "" for raw bytes
    schema_data: bytes           # the JSON Schema the log itself holds


@dataclass
class Batch:
    """A chunk's messages on one channel, in file order."""

    channel: Channel
    session_ns: np.ndarray       # int64: the session clock, the records' publish_time (an
    #                              rpoemu log's log_time is the real date, for viewers)
    sequence: np.ndarray         # int64
    payloads: list[bytes] = field(default_factory=list)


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


def _gather(data: np.ndarray, at: np.ndarray, dtype: str) -> np.ndarray:
    """Little-endian integers of ``dtype`` at byte offsets ``at`` (unaligned)."""
    width = np.dtype(dtype).itemsize
    return data[at[:, None] + np.arange(width)].view(dtype).ravel()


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
            ahead: deque[tuple] = deque()            # chunks decompressing, with their indexes
            while pos + 9 <= limit:
                op, length = _HEAD.unpack(f.read(9))
                body = f.read(length)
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
            topic, _ = _string(b, 4)
            name, data = self._schemas.get(sid, ("", b""))
            self.header.channels[cid] = Channel(cid, topic, name, data)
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
        view = np.frombuffer(data, np.uint8)
        for body in indexes:
            cid = _U16.unpack_from(body, 0)[0]
            pairs = np.frombuffer(body, "<u8", offset=6)
            offsets = pairs[1::2].astype(np.int64)
            times = _gather(view, offsets + _PUBLISH, "<u8").astype(np.int64)
            ends = offsets + 9 + _gather(view, offsets + 1, "<u8").astype(np.int64)
            seqs = _gather(view, offsets + 11, "<u4").astype(np.int64)
            yield Batch(self._channel(cid), times, seqs,
                        [data[s:e] for s, e in zip((offsets + _PAYLOAD).tolist(),
                                                   ends.tolist(), strict=True)])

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
