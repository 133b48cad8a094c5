"""Edited copies of a real log, written with the mcap format's own records: the tests' way to
a log with a known offset, a known gap, or another version's schema. Read with the ``mcap``
package (not rpoemu's reader, whose results the tests check)."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

from mcap.reader import make_reader

from rpoemu.runtime.mcap_log import CHUNK_BYTES, LOG_TIME_OFFSET
from rpoemu.runtime.mcap_writer import McapWriter


def messages(path: Path) -> list[tuple[str, str, bytes, int, int, int]]:
    """(topic, schema name, schema data, session time, sequence, payload) in log-time order;
    the session time is the record's publish_time (its log_time is the real date)."""
    with path.open("rb") as f:
        return [(c.topic, s.name if s else "", s.data if s else b"", m.publish_time,
                 m.sequence, m.data)
                for s, c, m in make_reader(f).iter_messages(log_time_order=True)]


def metadata(path: Path) -> dict[str, str]:
    with path.open("rb") as f:
        return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}["rpoemu"]


def rewrite(src: Path, dst: Path, edit: Callable[[str, dict], dict | None] = lambda s, m: m,
            schema_of: Callable[[str, bytes], bytes] = lambda name, data: data) -> int:
    """A copy of ``src`` where ``edit(schema, message dict)`` may change a message (None drops
    it) and ``schema_of(name, data)`` the JSON Schema stored for a type; returns the number
    of messages written."""
    n = 0
    meta = metadata(src)
    offset = int(meta.get(LOG_TIME_OFFSET, 0))          # log_time = the real date
    with dst.open("wb") as f:
        w = McapWriter(f, CHUNK_BYTES)
        w.add_metadata("rpoemu", meta)
        schemas: dict[str, int] = {}
        channels: dict[str, int] = {}
        for topic, name, data, session_ns, seq, payload in messages(src):
            msg = edit(name, json.loads(payload))
            if msg is None:
                continue
            if topic not in channels:
                if name not in schemas:
                    schemas[name] = w.add_schema(name, "jsonschema", schema_of(name, data))
                channels[topic] = w.add_channel(topic, "json", schemas[name])
            w.add_message(channels[topic], seq, session_ns + offset, session_ns,
                          json.dumps(msg, separators=(",", ":")).encode())
            n += 1
        w.finish()
    return n
