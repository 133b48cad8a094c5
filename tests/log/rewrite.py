"""Edited copies of a real log, written with the mcap format's own records: the tests' way to
a log with a known offset, a known gap, or another version's schema. Read with the ``mcap``
package (not rpoemu's reader, whose results the tests check), CDR payloads decoded and
encoded by ``rosbags`` (its own IDL parser and serializer) from the IDL the log holds."""

from __future__ import annotations

import dataclasses
import json
import re
from collections.abc import Callable
from functools import cache
from pathlib import Path

import numpy as np
from mcap.reader import make_reader
from rosbags.typesys import Stores, get_types_from_idl, get_typestore

from rpoemu.runtime.mcap_log import CHUNK_BYTES, LOG_TIME_OFFSET
from rpoemu.runtime.mcap_writer import McapWriter
from rpoemu.runtime.messages import MESSAGE_TYPES, json_schema


def messages(path: Path) -> list[tuple[str, str, bytes, int, int, bytes]]:
    """(topic, schema name, schema data, session time, sequence, payload) in log-time order;
    the session time is the record's publish_time (its log_time is the real date). Names as
    ``rpoemu.BaseState`` also for the IDL's ``rpoemu::BaseState``."""
    return [(topic, name, data, t, seq, payload)
            for topic, name, data, _, t, seq, payload in _records(path)]


def decoded(path: Path) -> list[tuple[str, str, int, int, dict]]:
    """(topic, schema name, session time, sequence, message as a dict) in log-time order:
    JSON by ``json``, CDR by rosbags (a choice as its label, arrays as lists)."""
    return [(topic, name, t, seq, as_dict(data, encoding, payload, name))
            for topic, name, data, encoding, t, seq, payload in _records(path)]


def _records(path: Path) -> list[tuple]:
    with path.open("rb") as f:
        return [(c.topic, (s.name if s else "").replace("::", "."), s.data if s else b"",
                 c.message_encoding, m.publish_time, m.sequence, m.data)
                for s, c, m in make_reader(f).iter_messages(log_time_order=True)]


@cache
def _store(idl: bytes):
    ts = get_typestore(Stores.EMPTY)
    ts.register(get_types_from_idl(idl.decode()))
    labels = {(m.group(1), m.group(2)): {int(v): k for k, v in re.findall(
        r"const\s+uint8\s+(\w+)\s*=\s*(\d+)", m.group(3))}
        for m in re.finditer(r"module\s+(\w+?)_(\w+)\s*\{([^{}]*)\}", idl.decode())}
    return ts, labels


def as_dict(schema_data: bytes, encoding: str, payload: bytes, name: str) -> dict:
    if encoding != "cdr":
        return json.loads(payload)
    ts, labels = _store(schema_data)
    short = name.rpartition(".")[2]
    msg = ts.deserialize_cdr(payload, f"rpoemu/{short}")
    out = {}
    for f in dataclasses.fields(msg):
        if f.name.startswith("__"):               # rosbags' own (__msgtype__)
            continue
        v = getattr(msg, f.name)
        if (short, f.name) in labels:
            v = labels[short, f.name][v]
        elif isinstance(v, list):                 # a sequence of rpoemu::V<k> structs
            v = [e.v.tolist() for e in v]
        out[f.name] = v.tolist() if isinstance(v, np.ndarray) else v
    return out


def to_cdr(schema_data: bytes, name: str, msg: dict) -> bytes:
    ts, labels = _store(schema_data)
    short = name.rpartition(".")[2]
    cls = ts.types[f"rpoemu/{short}"]
    index = {(s, f): {v: k for k, v in d.items()} for (s, f), d in labels.items()}
    def value(k, v):
        if (short, k) in index:
            return index[short, k][v]
        if isinstance(v, list) and v and isinstance(v[0], list):     # a window's samples
            return [ts.types[f"rpoemu/V{len(e)}"](v=np.array(e, float)) for e in v]
        return np.array(v, float) if isinstance(v, list) else v

    kw = {k: value(k, v) for k, v in msg.items()}
    return bytes(ts.serialize_cdr(cls(**kw), f"rpoemu/{short}"))


def metadata(path: Path) -> dict[str, str]:
    with path.open("rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}["rpoemu"]


def rewrite(src: Path, dst: Path, edit: Callable[[str, dict], dict | None] = lambda s, m: m,
            schema_of: Callable[[str, bytes], bytes] | None = None,
            last: Callable[[str], bool] = lambda name: False,
            meta_edit: Callable[[dict], dict] = lambda meta: meta,
            raw: tuple[tuple[str, int, bytes], ...] = ()) -> int:
    """A copy of ``src`` where ``edit(schema, message dict)`` may change a message (None drops
    it); returns the number of messages written. CDR stays CDR, unless ``schema_of(name,
    data)`` gives the JSON Schema stored for a type: then every message is written as JSON,
    as the versions before CDR wrote them (``data`` the type's JSON Schema then). Messages
    of the schemas ``last`` names are written after all the others (in the file's order:
    their log times stay theirs). ``meta_edit`` may change the run's metadata record; ``raw``
    (topic, session time, bytes) are added at the end on schemaless channels, as the recorder
    writes what it cannot read a stamp of."""
    n = 0
    meta = meta_edit(dict(metadata(src)))
    offset = int(meta.get(LOG_TIME_OFFSET, 0))          # log_time = the real date
    with dst.open("wb") as f:
        w = McapWriter(f, CHUNK_BYTES)
        w.add_metadata("rpoemu", meta)
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        records = _records(src)
        records = [r for r in records if not last(r[1])] + [r for r in records if last(r[1])]
        for topic, name, data, encoding, session_ns, seq, payload in records:
            msg = edit(name, as_dict(data, encoding, payload, name))
            if msg is None:
                continue
            cdr = encoding == "cdr" and schema_of is None
            if topic not in channels:
                if name not in schemas:
                    if cdr:
                        schemas[name] = w.add_schema(name.replace(".", "::"), "omgidl", data)
                    else:
                        if encoding == "cdr":
                            t = MESSAGE_TYPES[name.rpartition(".")[2]]
                            data = json.dumps(json_schema(t)).encode()
                        schemas[name] = w.add_schema(name, "jsonschema", (
                            schema_of or (lambda _, d: d))(name, data))
                channels[topic] = w.add_channel(topic, "cdr" if cdr else "json",
                                                schemas[name])
            w.add_message(channels[topic], seq, session_ns + offset, session_ns,
                          to_cdr(data, name, msg) if cdr else
                          json.dumps(msg, separators=(",", ":")).encode())
            n += 1
        for topic, session_ns, payload in raw:
            if topic not in channels:
                channels[topic] = w.add_channel(topic, "application/octet-stream", 0)
            w.add_message(channels[topic], n, session_ns + offset, session_ns, payload)
            n += 1
        w.finish()
    return n
