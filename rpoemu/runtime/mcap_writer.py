"""A lean MCAP writer for the recorder's hot path (format: https://mcap.dev/spec).

A message is one ``struct.pack`` into the open chunk's buffer and one append to its channel's
message index (an ``array`` of log_time, offset pairs, so the index record is one
``tobytes``). A closed chunk goes to a writer thread, which zstd-compresses it (the
compressor releases the GIL), checksums and writes it with its message indexes; ``finish``
writes the data-end record and the summary mcap's seeking reader uses (schemas, channels,
statistics, metadata and chunk indexes, summary offsets). mcap's own ``Writer`` spends
2.5 us of Python per message, this one 0.5 us (docs/benchmarks.md). Reading stays with the
mcap package (``mcap_log``), which validates every CRC written here.
"""

from __future__ import annotations

import queue
import struct
import sys
import threading
import zlib
from array import array
from typing import BinaryIO

import zstandard

from rpoemu.errors import RecordingError
from rpoemu.runtime.clock import monotonic_ns

MAGIC = b"\x89MCAP0\r\n"
OP_HEADER, OP_FOOTER, OP_SCHEMA, OP_CHANNEL, OP_MESSAGE, OP_CHUNK = 0x01, 0x02, 0x03, 0x04, \
    0x05, 0x06
OP_MESSAGE_INDEX, OP_CHUNK_INDEX, OP_STATISTICS, OP_METADATA, OP_METADATA_INDEX = 0x07, 0x08, \
    0x0B, 0x0C, 0x0D
OP_SUMMARY_OFFSET, OP_DATA_END = 0x0E, 0x0F

_RECORD = struct.Struct("<BQ")                      # opcode, content length
_MESSAGE = struct.Struct("<BQHIQQ")                 # + channel, sequence, log_time, publish_time
_MESSAGE_FIXED = _MESSAGE.size - _RECORD.size
_U16, _U32, _U64 = struct.Struct("<H"), struct.Struct("<I"), struct.Struct("<Q")
MAX_QUEUED_CHUNKS = 64
"""Chunks waiting for the writer thread before ``add_message`` blocks (a stalled disk then
slows the session instead of filling memory)."""
STALL_S = 2.0
"""A disk that takes a whole queue of chunks (16 MB) and this long more is stalled: the
writer's callers get a RecordingError instead of blocking for ever (in an embedded session
they are every publisher, the backend's loop included)."""
ZSTD_LEVEL = 1
"""On a session's JSON, level 1 compresses 2.1x faster than zstandard's default level 3 and
smaller (ratio 3.58 against 3.14; docs/benchmarks.md, fifth pass): the writer thread's CPU is
taken from the control loop on a small machine."""


def _string(s: str) -> bytes:
    b = s.encode()
    return _U32.pack(len(b)) + b


def _prefixed(b: bytes) -> bytes:
    return _U32.pack(len(b)) + b


def _string_map(d: dict[str, str]) -> bytes:
    return _prefixed(b"".join(_string(k) + _string(v) for k, v in d.items()))


def _record(op: int, body: bytes) -> bytes:
    return _RECORD.pack(op, len(body)) + body


def _index_bytes(index: array) -> bytes:
    if sys.byteorder != "little":
        index = array("Q", index)
        index.byteswap()
    return index.tobytes()


class McapWriter:
    """``add_schema``/``add_channel`` (ids from 1), ``add_metadata``, ``add_message``,
    ``flush`` (close the chunk, write it, flush the file; or ``request_flush`` then ``wait``),
    ``finish``. Not thread-safe: the caller serialises calls (``wait`` excepted); the file is
    written only by the writer thread, then ``finish``."""

    def __init__(self, f: BinaryIO, chunk_bytes: int, library: str = "rpoemu",
                 zstd_level: int = ZSTD_LEVEL) -> None:
        self._f = f
        self._chunk_bytes = chunk_bytes
        self._level = zstd_level
        self._buf = bytearray()
        self._index: dict[int, array] = {}
        self._t_min = self._t_max = 0
        self._schemas: list[bytes] = []
        self._channels: list[bytes] = []
        self._metadata_count = 0
        # what only the writer thread touches until it is joined
        self._pos = 0
        self._crc = 0
        self._chunk_indexes: list[bytes] = []
        self._metadata_indexes: list[bytes] = []
        self._counts: dict[int, int] = {}
        self._time_range: list[int] = []
        self._error: BaseException | None = None
        self._jobs: queue.Queue = queue.Queue(MAX_QUEUED_CHUNKS)
        self._thread = threading.Thread(target=self._write_loop, name="mcap-writer",
                                        daemon=True)
        self._thread.start()
        self._put(("raw", MAGIC + _record(OP_HEADER, _string("") + _string(library))))

    # -- the caller's side
    def add_schema(self, name: str, encoding: str, data: bytes) -> int:
        sid = len(self._schemas) + 1
        rec = _record(OP_SCHEMA, _U16.pack(sid) + _string(name) + _string(encoding)
                      + _prefixed(data))
        self._schemas.append(rec)
        self._put(("raw", rec))
        return sid

    def add_channel(self, topic: str, message_encoding: str, schema_id: int,
                    metadata: dict[str, str] | None = None) -> int:
        cid = len(self._channels) + 1
        rec = _record(OP_CHANNEL, _U16.pack(cid) + _U16.pack(schema_id) + _string(topic)
                      + _string(message_encoding) + _string_map(metadata or {}))
        self._channels.append(rec)
        self._put(("raw", rec))
        return cid

    def add_metadata(self, name: str, metadata: dict[str, str]) -> None:
        self._metadata_count += 1
        self._put(("metadata", name, _record(OP_METADATA, _string(name)
                                              + _string_map(metadata))))

    def add_message(self, channel_id: int, sequence: int, log_time: int, publish_time: int,
                    data: bytes) -> None:
        buf = self._buf
        index = self._index.get(channel_id)
        if index is None:
            index = self._index[channel_id] = array("Q")
        if not buf:
            self._t_min = self._t_max = log_time
        elif log_time < self._t_min:
            self._t_min = log_time
        elif log_time > self._t_max:
            self._t_max = log_time
        index.append(log_time)
        index.append(len(buf))
        buf += _MESSAGE.pack(OP_MESSAGE, _MESSAGE_FIXED + len(data), channel_id, sequence,
                             log_time, publish_time)
        buf += data
        if len(buf) >= self._chunk_bytes:
            self._close_chunk()

    def flush(self) -> None:
        """Close the open chunk and wait until it and everything before it is in the file."""
        self.wait(self.request_flush())

    def request_flush(self) -> threading.Event:
        """Close the open chunk; the event is set once it is in the file (``wait``)."""
        self._close_chunk()
        done = threading.Event()
        self._put(("flush", done))
        return done

    def wait(self, done: threading.Event, timeout_s: float = 10 * STALL_S) -> None:
        """:raises RecordingError: on a write error, or when the disk stalls past
        ``timeout_s``"""
        deadline = monotonic_ns() + round(timeout_s * 1e9)
        while not done.wait(0.1):
            self._check()
            if monotonic_ns() > deadline:
                self._stalled(f"a flush not done within {timeout_s:g} s")
        self._check()

    def finish(self) -> None:
        """Write what is left, the data-end record, the summary and the footer."""
        self._close_chunk()
        self._put(("stop",))
        self._thread.join(10 * STALL_S)
        if self._thread.is_alive():
            self._stalled(f"its writer still busy {10 * STALL_S:g} s after the end")
        self._check()
        self._write(_record(OP_DATA_END, _U32.pack(self._crc)))
        summary_start = self._pos
        summary = bytearray()
        groups = []
        for op, records in ((OP_SCHEMA, self._schemas), (OP_CHANNEL, self._channels),
                            (OP_STATISTICS, [self._statistics()]),
                            (OP_METADATA_INDEX, self._metadata_indexes),
                            (OP_CHUNK_INDEX, self._chunk_indexes)):
            if records:
                start = len(summary)
                summary += b"".join(records)
                groups.append(struct.pack("<BQQ", op, summary_start + start,
                                          len(summary) - start))
        offsets_start = summary_start + len(summary)
        summary += b"".join(_record(OP_SUMMARY_OFFSET, g) for g in groups)
        summary += _RECORD.pack(OP_FOOTER, 20) + struct.pack("<QQ", summary_start, offsets_start)
        summary += _U32.pack(zlib.crc32(summary))     # from the summary's start to here
        self._write(bytes(summary) + MAGIC)
        self._f.flush()

    def _statistics(self) -> bytes:
        counts = b"".join(_U16.pack(c) + _U64.pack(n) for c, n in sorted(self._counts.items()))
        t = self._time_range or [0, 0]
        return _record(OP_STATISTICS, struct.pack(
            "<QHIIIIQQ", sum(self._counts.values()), len(self._schemas), len(self._channels), 0,
            self._metadata_count, len(self._chunk_indexes), t[0], t[1]) + _prefixed(counts))

    def _close_chunk(self) -> None:
        if self._buf:
            self._put(("chunk", self._buf, self._index, self._t_min, self._t_max))
            self._buf, self._index = bytearray(), {}

    def _put(self, job: tuple) -> None:
        self._check()
        try:
            self._jobs.put(job, timeout=STALL_S)
        except queue.Full:
            self._stalled(f"{MAX_QUEUED_CHUNKS} chunks waiting for {STALL_S:g} s more")

    def _stalled(self, what: str) -> None:
        self._error = self._error or TimeoutError(f"the disk stalled: {what}")
        self._check()

    def _check(self) -> None:
        if self._error is not None:
            raise RecordingError(f"writing {getattr(self._f, 'name', 'the log')}: "
                                 f"{self._error}") from self._error

    # -- the writer thread
    def _write(self, b: bytes) -> None:
        self._f.write(b)
        self._crc = zlib.crc32(b, self._crc)
        self._pos += len(b)

    def _write_loop(self) -> None:
        compressor = zstandard.ZstdCompressor(level=self._level)
        while True:
            job = self._jobs.get()
            if job[0] == "stop":
                return
            if self._error is not None:              # keep draining so no caller blocks
                if job[0] == "flush":
                    job[1].set()
                continue
            try:
                if job[0] == "raw":
                    self._write(job[1])
                elif job[0] == "chunk":
                    self._write_chunk(compressor, *job[1:])
                elif job[0] == "metadata":
                    start = self._pos
                    self._write(job[2])
                    self._metadata_indexes.append(_record(OP_METADATA_INDEX, struct.pack(
                        "<QQ", start, self._pos - start) + _string(job[1])))
                elif job[0] == "flush":
                    self._f.flush()
                    job[1].set()
            except Exception as err:  # noqa: BLE001 - reported to the caller by _check
                self._error = err
                if job[0] == "flush":
                    job[1].set()

    def _write_chunk(self, compressor, buf: bytearray, index: dict[int, array], t_min: int,
                     t_max: int) -> None:
        packed = compressor.compress(buf)
        head = struct.pack("<QQQI", t_min, t_max, len(buf), zlib.crc32(buf)) + _string("zstd")
        chunk_start = self._pos
        self._write(_RECORD.pack(OP_CHUNK, len(head) + 8 + len(packed)) + head
                    + _U64.pack(len(packed)))
        self._write(packed)
        chunk_length = self._pos - chunk_start
        offsets = []
        for cid, idx in index.items():
            offsets.append(_U16.pack(cid) + _U64.pack(self._pos))
            entries = _index_bytes(idx)
            self._write(_record(OP_MESSAGE_INDEX, _U16.pack(cid) + _prefixed(entries)))
            self._counts[cid] = self._counts.get(cid, 0) + len(idx) // 2
        if self._time_range:
            self._time_range = [min(self._time_range[0], t_min), max(self._time_range[1], t_max)]
        else:
            self._time_range = [t_min, t_max]
        self._chunk_indexes.append(_record(OP_CHUNK_INDEX, struct.pack(
            "<QQQQ", t_min, t_max, chunk_start, chunk_length) + _prefixed(b"".join(offsets))
            + _U64.pack(self._pos - chunk_start - chunk_length) + _string("zstd")
            + _U64.pack(len(packed)) + _U64.pack(len(buf))))
