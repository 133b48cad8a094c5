"""MCAP logs: one channel per key with its schema (``rpoemu.<Type>``'s JSON Schema, or for a
CDR message the OMG IDL of ``rpoemu::<Type>``: :mod:`rpoemu.runtime.wire`), the bus bytes as-is
(written by :mod:`rpoemu.runtime.mcap_writer`); a reader that validates CRCs and decodes
through the schemas (mcap's); recovery of a file whose writer died before ``finish`` (every
complete chunk comes back)."""

from __future__ import annotations

import io
import json
import os
import struct
import threading
from collections.abc import Iterator
from pathlib import Path

from rpoemu.errors import RecordingError
from rpoemu.runtime.codec import Decoder, encoding_of
from rpoemu.runtime.mcap_writer import McapWriter
from rpoemu.runtime.messages import MESSAGE_TYPES, Message, json_schema, schema_name
from rpoemu.runtime.wire import idl, idl_name

LOG_TIME_OFFSET = "log_time_offset_ns"
"""Metadata key: what the recorder adds to the session clock for the records' log_time (the
wall clock at the session's start, = started_utc), so a viewer shows the real date; the
session clock stays in publish_time and in every message's stamp_ns."""
CHUNK_BYTES = 256 * 1024
"""Uncompressed bytes per chunk. 1 MiB made embedded lockstep ~2 % faster (the writer thread
woke 4x less often), but realtime lateness peaks grew from ~1.2 to ~2.2 ms across processes:
the writer's work per chunk runs in one burst (docs/benchmarks.md, sixth pass). A flush
(every 0.5 s) closes a chunk early, so it bounds what a crash loses, whatever this size."""


class LogWriter:
    """Writes bus messages (from any thread: one lock per message); ``flush`` closes the
    current chunk and puts it in the file, so a crash loses only what came after it."""

    def __init__(self, path: Path, metadata: dict[str, str], chunk_bytes: int = CHUNK_BYTES
                 ) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = self.path.open("wb")
        self._w = McapWriter(self._f, chunk_bytes)
        self._w.add_metadata("rpoemu", metadata)
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._lock = threading.Lock()
        self._closed = False
        self.count = 0

    def _channel(self, key: str, t: type[Message] | None, encoding: str | None) -> int:
        if t is None:
            return self._w.add_channel(key, "application/octet-stream", 0)
        if (encoding or encoding_of(t)) == "cdr":
            name = idl_name(t)
            if name not in self._schemas:
                self._schemas[name] = self._w.add_schema(name, "omgidl", idl(t).encode())
            return self._w.add_channel(key, "cdr", self._schemas[name])
        return self._json_channel(key, schema_name(t), lambda: json.dumps(json_schema(t)).encode())

    def _json_channel(self, key: str, name: str, schema) -> int:
        if name not in self._schemas:
            self._schemas[name] = self._w.add_schema(name, "jsonschema", schema())
        return self._w.add_channel(key, "json", self._schemas[name])

    def write(self, key: str, t: type[Message] | None, data: bytes, log_ns: int,
              publish_ns: int, seq: int, encoding: str | None = None) -> None:
        """``encoding``: what ``data`` is when not what ``t`` travels as today (a copy of an
        older log's JSON)."""
        with self._lock:
            if self._closed:
                raise RecordingError(f"{self.path}: a message on {key} after the log closed")
            cid = self._channels.get(key)
            if cid is None:
                cid = self._channels[key] = self._channel(key, t, encoding)
            self._w.add_message(cid, seq & 0xFFFFFFFF, log_ns, publish_ns, data)
            self.count += 1

    def write_json(self, topic: str, name: str, schema: bytes, data: bytes, log_ns: int,
                   publish_ns: int) -> None:
        """A log-only JSON channel under a foreign schema (Foxglove's, for viewers)."""
        with self._lock:
            if self._closed:
                raise RecordingError(f"{self.path}: a message on {topic} after the log closed")
            cid = self._channels.get(topic)
            if cid is None:
                cid = self._channels[topic] = self._json_channel(topic, name, lambda: schema)
            self._w.add_message(cid, 0, log_ns, publish_ns, data)
            self.count += 1

    def flush(self) -> None:
        """Wait for the write outside the lock: a realtime loop writing through an inline
        callback must not wait out a chunk's compression."""
        with self._lock:
            if self._closed:
                return
            done = self._w.request_flush()
        self._w.wait(done)

    def close(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True
            try:
                self._w.finish()
            finally:
                try:
                    self._f.close()              # flushes what is buffered: may fail too
                except OSError as err:
                    raise RecordingError(f"closing {self.path}: {err}") from err


def read_log(path: str | Path, log_time_order: bool = True
             ) -> Iterator[tuple[str, str, int, bytes, Message]]:
    """(topic, schema name, session time, bytes, decoded message) for every message, in
    log-time order (or, faster and in bounded memory, in file order), CRCs validated, each
    decoded by the type its schema names. The session time is the record's publish_time (the
    message's stamp; its log_time is the real date a viewer shows: ``LOG_TIME_OFFSET``)."""
    decoders = {(schema_name(t), enc): Decoder(t, enc) for t in MESSAGE_TYPES.values()
                 for enc in ("json", "cdr") if enc == "json" or encoding_of(t) == "cdr"}
    from mcap.reader import make_reader  # imported here: rpoemu.log's scan does without it

    with Path(path).open("rb") as f:
        if log_time_order:
            messages = make_reader(f, validate_crcs=True).iter_messages(log_time_order=True)
        else:
            messages = _in_file_order(f, path)
        for schema, channel, message in messages:
            name = schema_key(schema.name) if schema is not None else ""
            dec = decoders.get((name, channel.message_encoding))
            msg = dec(message.data) if dec is not None else None
            yield channel.topic, name, message.publish_time, message.data, msg


def schema_key(name: str) -> str:
    """The name rpoemu knows a log's schema by: ``rpoemu.BaseState`` for the IDL's
    ``rpoemu::BaseState`` too (the same message, in CDR)."""
    return name.replace("::", ".")


MAGIC = b"\x89MCAP0\r\n"


class _Prefix(io.RawIOBase):
    """The first ``limit`` bytes of a file, as a stream: mcap's reader raises its EndOfFile
    only on a read that returns nothing, and a short read inside a record (a file cut
    anywhere) would be a ``struct.error``; cut at a record's end, it ends cleanly."""

    def __init__(self, f, limit: int) -> None:
        self._f, self._left = f, limit

    def readable(self) -> bool:
        return True

    def readinto(self, b) -> int:
        n = self._f.readinto(memoryview(b)[:max(0, min(len(b), self._left))])
        self._left -= n
        return n


_FOOTER = struct.Struct("<BQ20s8s")          # the footer record (20 bytes), then the magic


def complete_prefix(f) -> tuple[int, bool]:
    """Bytes of ``f`` up to the end of its last complete top-level record, and whether the
    file is whole (a footer record and the closing magic end it: then nothing else is read;
    else every record's 9-byte head, to the last that ends inside the file)."""
    size = os.fstat(f.fileno()).st_size
    f.seek(0)
    if f.read(len(MAGIC)) != MAGIC:
        f.seek(0)
        return 0, False
    if size >= len(MAGIC) + _FOOTER.size:
        f.seek(size - _FOOTER.size)
        op, length, _, magic = _FOOTER.unpack(f.read(_FOOTER.size))
        if op == 0x02 and length == 20 and magic == MAGIC:
            f.seek(0)
            return size, True
    pos = len(MAGIC)
    while pos + 9 <= size:
        f.seek(pos)
        head = f.read(9)
        end = pos + 9 + struct.unpack_from("<Q", head, 1)[0]
        if end > size:
            break
        pos = end
    f.seek(pos)
    whole = pos + len(MAGIC) == size and f.read(len(MAGIC)) == MAGIC
    f.seek(0)
    return (size if whole else pos), whole


def _records(f, validate_crcs: bool) -> tuple[Iterator, bool]:
    """The complete records of a file, and whether it is whole."""
    from mcap.stream_reader import StreamReader

    limit, whole = complete_prefix(f)
    if limit < len(MAGIC):
        return iter(()), whole
    return StreamReader(_Prefix(f, limit), skip_magic=False,
                        validate_crcs=validate_crcs).records, whole


def _in_file_order(f, path) -> Iterator[tuple]:
    """(schema, channel, message) chunk by chunk, CRCs validated, one chunk in memory at a
    time. (mcap's own reader, asked for file order, reads every chunk before it yields the
    first message: 531 MB for the demo's 74 MB log.) A file that ends early (its writer died
    or its disk failed) yields every complete chunk, then raises RecordingError."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Schema
    from mcap.records import Message as McapMessage

    schemas, channels = {}, {}
    n = 0
    records, whole = _records(f, validate_crcs=True)
    try:
        for rec in records:
            if isinstance(rec, McapMessage):
                channel = channels[rec.channel_id]
                n += 1
                yield schemas.get(channel.schema_id), channel, rec
            elif isinstance(rec, Schema):
                schemas[rec.id] = rec
            elif isinstance(rec, Channel):
                channels[rec.id] = rec
    except EndOfFile:
        whole = False
    if not whole:
        raise RecordingError(f"{path}: truncated after {n} messages (the writer stopped "
                             "before finishing; mcap_log.recover copies what is complete)")


def metadata_of(path: str | Path) -> dict[str, str]:
    from mcap.reader import make_reader

    with Path(path).open("rb") as f:
        for m in make_reader(f, validate_crcs=True).iter_metadata():
            if m.name == "rpoemu":
                return dict(m.metadata)
    return {}


def recover(src: str | Path, dst: str | Path) -> int:
    """Copy every message of every complete chunk of a truncated log into a readable one.
    Returns the number of messages recovered."""
    from mcap.exceptions import EndOfFile
    from mcap.records import Channel, Metadata, Schema
    from mcap.records import Message as McapMessage

    count = 0
    with Path(src).open("rb") as fin, Path(dst).open("wb") as fout:
        w = McapWriter(fout, CHUNK_BYTES, library="rpoemu-recover")
        schemas, channels = {}, {}
        records, _ = _records(fin, validate_crcs=False)
        try:
            for rec in records:
                if isinstance(rec, Schema):
                    schemas[rec.id] = w.add_schema(rec.name, rec.encoding, rec.data)
                elif isinstance(rec, Channel):
                    channels[rec.id] = w.add_channel(rec.topic, rec.message_encoding,
                                                     schemas.get(rec.schema_id, 0),
                                                     rec.metadata)
                elif isinstance(rec, McapMessage):
                    w.add_message(channels[rec.channel_id], rec.sequence, rec.log_time,
                                  rec.publish_time, rec.data)
                    count += 1
                elif isinstance(rec, Metadata):
                    w.add_metadata(rec.name, rec.metadata)
        except EndOfFile:
            pass
        w.finish()
    return count
