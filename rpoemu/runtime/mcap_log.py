"""MCAP logs: one channel per key with its schema (``rpoemu.<Type>``'s JSON Schema, or for a
CDR message the OMG IDL of ``rpoemu::<Type>``: :mod:`rpoemu.runtime.wire`), the bus bytes as-is
(written by :mod:`rpoemu.runtime.mcap_writer`); a reader that validates CRCs and decodes
through the schemas (mcap's); recovery of a file whose writer died before ``finish`` or
that is damaged (every intact chunk comes back)."""

from __future__ import annotations

import io
import json
import struct
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from rpoemu.errors import RecordingError
from rpoemu.runtime.codec import Decoder, encoding_of
from rpoemu.runtime.mcap_chunk import ChunkError, inflate
from rpoemu.runtime.mcap_walk import Walk
from rpoemu.runtime.mcap_writer import (
    OP_CHANNEL,
    OP_CHUNK,
    OP_MESSAGE,
    OP_METADATA,
    OP_SCHEMA,
    McapWriter,
)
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


@contextmanager
def read_to_the_end(path: str | Path) -> Iterator[None]:
    """Around a read by mcap's own reader (which raises several kinds of error on a damaged
    file): a RecordingError naming the file, and what to do."""
    try:
        yield
    except Exception as err:  # noqa: BLE001 - mcap raises several kinds; say which file
        raise RecordingError(f"{path}: cannot be read to the end ({type(err).__name__}: "
                             f"{err}); `rpoemu log recover` it first") from err


def schema_key(name: str) -> str:
    """The name rpoemu knows a log's schema by: ``rpoemu.BaseState`` for the IDL's
    ``rpoemu::BaseState`` too (the same message, in CDR)."""
    return name.replace("::", ".")


_MSG = struct.Struct("<HIQQ")               # a message's channel, sequence, log, publish time


class _Intact:
    """The records of a log, walked (:class:`rpoemu.runtime.mcap_walk.Walk`), each chunk's
    inflated with its CRC checked: a damaged chunk is skipped whole and named; a schema or
    channel record that differs from the summary's copy (whose CRC matched) is replaced by
    it, and one lost is found there (``channel``, ``schema``)."""

    def __init__(self, f) -> None:
        self.walk = Walk(f)
        self.chunks = 0
        self.schemas: dict[int, object] = {}
        self.channels: dict[int, object] = {}

    def records(self) -> Iterator[tuple[int, int, memoryview | bytes]]:
        """(offset, opcode, body) of every record, in file order, a chunk's records in its
        place (at its offset)."""
        w = self.walk
        for pos, op, body in w.records():
            if op != OP_CHUNK:
                copy = w.summary.get(op, {}).get(struct.unpack_from("<H", body)[0]) \
                    if op in (OP_SCHEMA, OP_CHANNEL) else None
                if copy is not None and copy != body:
                    w.damaged_records.append({"offset": pos, "why": (
                        "it differs from the summary's copy (whose CRC matches): that is read "
                        "instead")})
                    body = copy
                self._keep(op, body)
                yield pos, op, body
                continue
            try:
                inner = list(_inner(inflate(body)))      # all of it checked before used
            except ChunkError as err:
                w.damaged_chunks.append({"offset": pos, "why": str(err)})
                continue
            self.chunks += 1
            for op_in, body_in in inner:
                self._keep(op_in, body_in)
                yield pos, op_in, body_in
        w.damaged_records += w.crc_damage(bool(w.damaged_chunks or w.damaged_records))

    def _keep(self, op: int, body) -> None:
        if op in (OP_SCHEMA, OP_CHANNEL):
            rec = _parsed(op, body)
            (self.schemas if op == OP_SCHEMA else self.channels)[rec.id] = rec

    def channel(self, cid: int):
        """A channel's record, as read or (lost) from the summary; None if neither."""
        if cid not in self.channels and cid in self.walk.summary.get(OP_CHANNEL, {}):
            self.channels[cid] = _parsed(OP_CHANNEL, self.walk.summary[OP_CHANNEL][cid])
        return self.channels.get(cid)

    def schema(self, sid: int):
        if sid not in self.schemas and sid in self.walk.summary.get(OP_SCHEMA, {}):
            self.schemas[sid] = _parsed(OP_SCHEMA, self.walk.summary[OP_SCHEMA][sid])
        return self.schemas.get(sid)

    @property
    def damage(self) -> str:
        """What the file lost or has damaged, in words ("" if nothing)."""
        w = self.walk
        parts = [f"cut short ({w.truncated})"] if w.truncated else []
        parts += [f"a damaged chunk at byte {d['offset']} ({d['why']})" for d in
                  w.damaged_chunks] + [f"damage at byte {d['offset']} ({d['why']})" for d in
                                       w.damaged_records]
        return "; ".join(parts)


def _parsed(op: int, body):
    """A schema, channel or metadata record by mcap's own parser."""
    from mcap.data_stream import ReadDataStream
    from mcap.records import Channel, Metadata, Schema

    return {OP_SCHEMA: Schema, OP_CHANNEL: Channel, OP_METADATA: Metadata}[op].read(
        ReadDataStream(io.BytesIO(body)))


def _inner(data) -> Iterator[tuple[int, memoryview]]:
    view, pos = memoryview(data), 0
    while pos < len(data):
        op, length = struct.unpack_from("<BQ", data, pos) if pos + 9 <= len(data) else (0, -1)
        if length < 0 or pos + 9 + length > len(data) or op == OP_MESSAGE and \
                length < _MSG.size:
            raise ChunkError("a record inside it runs past its end")
        yield op, view[pos + 9:pos + 9 + length]
        pos += 9 + length


def _in_file_order(f, path) -> Iterator[tuple]:
    """(schema, channel, message) chunk by chunk, CRCs validated, one chunk in memory at a
    time. (mcap's own reader, asked for file order, reads every chunk before it yields the
    first message: 531 MB for the demo's 74 MB log.) A file that ends early or is damaged
    yields every intact chunk, then raises RecordingError naming what it lost."""
    from mcap.records import Message as McapMessage

    n = 0
    intact = _Intact(f)
    for _, op, body in intact.records():
        if op != OP_MESSAGE:
            continue
        cid, seq, log_ns, pub_ns = _MSG.unpack_from(body)
        channel = intact.channel(cid)
        if channel is None:                       # its record lost: the walk says so
            continue
        n += 1
        yield intact.schema(channel.schema_id), channel, McapMessage(
            channel_id=cid, sequence=seq, log_time=log_ns, publish_time=pub_ns,
            data=bytes(body[_MSG.size:]))
    if intact.damage:
        raise RecordingError(f"{path}: after {n} messages: the file is {intact.damage}; "
                             "`rpoemu log recover` copies every intact chunk")


def metadata_of(path: str | Path) -> dict[str, str]:
    from mcap.reader import make_reader

    with Path(path).open("rb") as f:
        for m in make_reader(f, validate_crcs=True).iter_metadata():
            if m.name == "rpoemu":
                return dict(m.metadata)
    return {}


@dataclass
class Salvaged:
    """What ``salvage`` copied: messages, the source's intact chunks, what it dropped."""

    messages: int
    chunks: int
    damaged_chunks: list[dict]
    damaged_records: list[dict]
    truncated: str


def salvage(src: str | Path, dst: str | Path) -> Salvaged:
    """Copy the metadata, schemas, channels and every message of every intact chunk of a
    damaged or truncated log into a valid one (a chunk that does not inflate or whose CRC
    does not match is dropped, and named)."""
    count = 0
    with Path(src).open("rb") as fin, Path(dst).open("wb") as fout:
        w = McapWriter(fout, CHUNK_BYTES, library="rpoemu-recover")
        schemas: dict[int, int] = {}                     # the source's ids -> the copy's
        channels: dict[int, int] = {}
        found = _Intact(fin)

        def channel(cid: int) -> int | None:
            if cid not in channels and (rec := found.channel(cid)) is not None:
                sch = found.schema(rec.schema_id)
                if sch is not None and sch.id not in schemas:
                    schemas[sch.id] = w.add_schema(sch.name, sch.encoding, sch.data)
                channels[cid] = w.add_channel(rec.topic, rec.message_encoding,
                                              schemas.get(rec.schema_id, 0), rec.metadata)
            return channels.get(cid)

        for _, op, body in found.records():
            if op == OP_MESSAGE:
                cid, seq, log_ns, pub_ns = _MSG.unpack_from(body)
                if (copied := channel(cid)) is not None:
                    w.add_message(copied, seq, log_ns, pub_ns, bytes(body[_MSG.size:]))
                    count += 1
            elif op == OP_CHANNEL:
                channel(struct.unpack_from("<H", body)[0])
            elif op == OP_METADATA:
                rec = _parsed(op, body)
                w.add_metadata(rec.name, rec.metadata)
        w.finish()
    walk = found.walk
    return Salvaged(count, found.chunks, walk.damaged_chunks, walk.damaged_records,
                    walk.truncated)


def recover(src: str | Path, dst: str | Path) -> int:
    """``salvage``: the number of messages copied."""
    return salvage(src, dst).messages
