"""The log as Arrow tables: one long table per channel, lossless.

A long table has ``session_ns``, ``stamp_ns`` and ``seq`` (int64) first, then every field
of the message in its payload's order: a list as one column per element (``pose_m_rad_0``,
``pose_m_rad_1``, ...), text as strings. A reference window becomes one row per sample
(``stamp_ns`` the sample's, ``seq`` and ``session_ns`` the window's, ``sample`` its index
in the window, and ``period_ns``).

Reading: JSON float parsing is most of the cost (256 MB of payloads in the demo log), so
the payloads of a channel are read in pieces on worker threads beside the scan. A piece's
messages that share one shape (every byte but the numbers equal: the same keys, lengths and
strings) are cut into number tokens by a compiled pass and the tokens converted by Arrow's
exact parser (``cast``), column by position: about 3x faster than Arrow's JSON reader. What
has another shape is read by Arrow's JSON reader, typed by the JSON Schema the log holds;
what that cannot take, message by message (``flat_rows``)."""

from __future__ import annotations

import base64
import json
from collections.abc import Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from dataclasses import dataclass, field
from fnmatch import fnmatchcase
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.json as pj

from rpoemu.errors import InputError
from rpoemu.log.cdr_tables import cdr_table, ordered, raw_table
from rpoemu.log.model import Log
from rpoemu.log.scan import Batch, Channel

PIECE_BYTES = 8 << 20
"""Payload bytes of one channel parsed at a time, on a worker thread."""
IN_FLIGHT = 6
"""Pieces queued or being parsed before the scan waits for the oldest (bounds memory)."""
TOKENS_BYTES = 1 << 20
"""A piece of fewer JSON bytes goes to Arrow's JSON reader at once: loading the compiled
token pass (numba) costs 0.3-0.5 s, more than reading a heartbeat channel takes."""
SHAPES = 4
"""Shapes of message a piece is read as by tokens; the rest go to Arrow's JSON reader."""
def suffix_of(topic: str) -> str:
    """``rpoemu/<rig>/base/state`` -> ``base/state`` (any other topic as it is)."""
    parts = topic.split("/")
    return "/".join(parts[2:]) if parts[0] == "rpoemu" and len(parts) > 2 else topic


def _wanted(suffix: str, topics: Sequence[str] | None) -> list[str]:
    """The requested names that select this channel (its key ends in one, or a glob)."""
    if topics is None:
        return [""]
    return [t for t in topics if suffix == t or suffix.endswith("/" + t.strip("/"))
            or fnmatchcase(suffix, t)]


def _arrow_type(prop: dict) -> pa.DataType | None:
    kind = prop.get("type")
    if kind in ("integer", "number", "boolean"):
        return {"integer": pa.int64(), "number": pa.float64(), "boolean": pa.bool_()}[kind]
    if kind == "string" or (kind is None and prop.get("enum")
                            and all(isinstance(e, str) for e in prop["enum"])):
        return pa.string()
    if kind == "array" and isinstance(prop.get("items"), dict):
        item = _arrow_type(prop["items"])
        return pa.list_(item) if item is not None else None
    return None


@dataclass
class _Channel:
    """One channel being read: its schema's types, its payload order, its pieces."""

    channel: Channel
    skip: bool = False
    types: dict[str, pa.DataType] = field(default_factory=dict)
    order: list[str] = field(default_factory=list)
    payloads: list[bytes] = field(default_factory=list)
    log_times: list[np.ndarray] = field(default_factory=list)
    held: list[Batch] = field(default_factory=list)
    """CDR: the batches themselves (a fixed layout gathers their payloads where they lie)."""
    nbytes: int = 0
    pieces: list[Future] = field(default_factory=list)

    def start(self, first: bytes) -> None:
        try:
            self.order = list(json.loads(first))
        except (ValueError, TypeError):
            self.order = []
        try:
            props = json.loads(self.channel.schema_data).get("properties", {})
        except (ValueError, AttributeError):
            props = {}
        self.types = {k: t for k, p in props.items() if (t := _arrow_type(p)) is not None}


def _parse(ch: _Channel, payloads: list[bytes] | Batch, log_ns: np.ndarray) -> pa.Table:
    """One piece of a channel as long-table rows, in message order (a CDR channel's piece
    a Batch)."""
    if not ch.channel.schema:                     # raw bytes: kept as they are (base64)
        return raw_table(payloads.payloads if isinstance(payloads, Batch) else payloads, log_ns)
    if ch.channel.encoding == "cdr":
        return cdr_table(ch.channel, payloads, log_ns)
    rest = np.arange(len(payloads))
    parts: list[pa.Table] = []
    if sum(map(len, payloads)) >= TOKENS_BYTES:     # worth the compiled pass's loading
        from rpoemu.log.json_tokens import KIND as _KIND
        from rpoemu.log.json_tokens import tokens as _tokens
    for _ in range(SHAPES if sum(map(len, payloads)) >= TOKENS_BYTES else 0):
        if not rest.size:
            break
        sub = [payloads[i] for i in rest]
        buf = np.frombuffer(b"".join(sub), np.uint8)
        ends = np.cumsum(np.fromiter(map(len, sub), np.int64, len(sub)))
        data, offs, count, same = _tokens(buf, ends, _KIND)
        try:
            tokens = pa.StringArray.from_buffers(len(offs) - 1, pa.py_buffer(offs),
                                                 pa.py_buffer(data))
            part = _by_tokens(json.loads(sub[0]), tokens, np.cumsum(count) - count, same,
                              int(count[0]), log_ns[rest], ch)
        except (ValueError, TypeError, pa.ArrowInvalid, _Irregular):
            break
        parts.append(part.append_column("_msg", pa.array(
            np.repeat(rest[same], part.num_rows // max(int(same.sum()), 1)))))
        rest = rest[~same]
    if rest.size:
        sub = [payloads[i] for i in rest]
        part = _json(sub, log_ns[rest], ch)
        parts.append(part.append_column("_msg", pa.array(np.repeat(
            rest, np.bincount(part.column("_row").to_numpy(), minlength=rest.size)))
            ).drop_columns("_row"))
    t = parts[0] if len(parts) == 1 else pa.concat_tables(parts, promote_options="permissive")
    if len(parts) > 1:
        t = t.take(pc.sort_indices(t, [("_msg", "ascending")]))
    return t.drop_columns("_msg")


class _Irregular(Exception):  # noqa: N818 (a signal to take the next path)
    """A piece or shape this path does not take as it is."""


def _numbers(v) -> bool:
    return isinstance(v, list) and all(isinstance(x, int | float) and not isinstance(x, bool)
                                       for x in v)


def _by_tokens(first: dict, tokens: pa.StringArray, start: np.ndarray, same: np.ndarray,
               count: int, log_ns: np.ndarray, ch: _Channel) -> pa.Table:
    """The messages of the first's shape (``same``), their fields by token position."""
    if not isinstance(first, dict):
        raise _Irregular
    base = start[same]
    windows = {k: v for k, v in first.items() if isinstance(v, list) and v
               and all(_numbers(r) and len(r) == len(v[0]) for r in v)}
    samples = {len(v) for v in windows.values()}
    if windows and (len(samples) > 1 or not isinstance(first.get("period_ns"), int)
                    or not isinstance(first.get("stamp_ns"), int)):
        raise _Irregular
    S = samples.pop() if windows else 1
    floats: list[np.ndarray] = []

    def num(idx: np.ndarray, kind: pa.DataType) -> pa.Array:
        if pa.types.is_integer(kind):
            return pc.cast(tokens.take(pa.array(idx)), pa.int64())
        if not floats:
            floats.append(pc.cast(tokens, pa.float64()).to_numpy())
        return pa.array(floats[0][idx])

    def kind_of(name: str, values: list, item: bool) -> pa.DataType:
        t = ch.types.get(name)
        while item and t is not None and pa.types.is_list(t):
            t = t.value_type
        if t is not None and (pa.types.is_integer(t) or pa.types.is_floating(t)):
            return t
        return pa.int64() if all(isinstance(x, int) for x in values) else pa.float64()

    rows = base.size * S
    j = np.tile(np.arange(S), base.size)
    at = np.repeat(base, S)                       # each row's message's first token
    out: dict[str, pa.Array] = {"session_ns": pa.array(np.repeat(log_ns[same], S))}
    pos = 0
    for name, v in first.items():
        if name in windows:
            w = len(v[0])
            for i in range(w):
                out[f"{name}_{i}"] = num(at + pos + j * w + i,
                                         kind_of(name, [x for r in v for x in r], True))
            pos += S * w
        elif _numbers(v):
            for i in range(len(v)):
                out[f"{name}_{i}"] = num(at + pos + i, kind_of(name, v, True))
            pos += len(v)
        elif isinstance(v, int | float) and not isinstance(v, bool):
            out[name] = num(at + pos, kind_of(name, [v], False))
            pos += 1
        elif v is None or isinstance(v, str | bool):
            out[name] = pa.repeat(pa.scalar(v, ch.types.get(name)), rows)
        else:
            raise _Irregular                       # deeper than lists of numbers
    if pos != count:
        raise _Irregular                           # not the tokens the shape has
    if windows:
        stamp = out["stamp_ns"].to_numpy() + out["period_ns"].to_numpy() * j
        out["stamp_ns"], out["sample"] = pa.array(stamp), pa.array(j)
    return pa.table({n: out[n] for n in ordered(list(out), ch.order)})


def _json(payloads: list[bytes], log_ns: np.ndarray, ch: _Channel) -> pa.Table:
    """Arrow's JSON reader (no windows), else message by message; ``_row``: the message."""
    buf = b"\n".join(payloads)
    schema = pa.schema(list(ch.types.items())) if ch.types else None
    try:
        t = pj.read_json(pa.BufferReader(buf),
                         read_options=pj.ReadOptions(use_threads=False,
                                                     block_size=len(buf) + 1),
                         parse_options=pj.ParseOptions(explicit_schema=schema,
                                                       unexpected_field_behavior="infer"))
        if t.num_rows != len(payloads):
            raise _Irregular
        out: dict[str, pa.Array] = {"session_ns": pa.array(log_ns, pa.int64()),
                                    "_row": pa.array(np.arange(len(payloads)))}
        for n in ordered(t.column_names, ch.order):
            c = t.column(n).combine_chunks()
            if pa.types.is_list(c.type) and not pa.types.is_nested(c.type.value_type):
                k = pc.max(pc.list_value_length(c)).as_py() or 0
                c = pc.list_slice(c, 0, k, return_fixed_size_list=True)
                out.update({f"{n}_{i}": pc.list_element(c, i) for i in range(k)})
            elif pa.types.is_nested(c.type):
                raise _Irregular
            else:
                out[n] = c
        return pa.table(out)
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError, _Irregular):
        return _slow(payloads, log_ns, ch.order)


def flat_rows(msg: dict, log_ns: int) -> list[dict]:
    """The long-table rows of one decoded message (what the fast paths must give): a window
    one row per sample (shorter fields padded with None), a list one key per element."""
    windows = [k for k, v in msg.items() if isinstance(v, list) and v
               and all(isinstance(r, list) for r in v)]
    if windows and isinstance(msg.get("period_ns"), int) and isinstance(msg.get("stamp_ns"),
                                                                          int):
        width = {k: max(len(r) for r in msg[k]) for k in windows}
        rows = []
        for j in range(max(len(msg[k]) for k in windows)):
            row = {"session_ns": log_ns, "stamp_ns": msg["stamp_ns"] + j * msg["period_ns"],
                   "sample": j}
            for k, v in msg.items():
                if k in windows:
                    _put(row, k, v[j] if j < len(v) else [None] * width[k])
                elif k != "stamp_ns":
                    _put(row, k, v)
            rows.append(row)
        return rows
    row: dict = {"session_ns": log_ns}
    for k, v in msg.items():
        _put(row, k, v)
    return [row]


def _put(row: dict, key: str, value) -> None:
    if isinstance(value, list) and not any(isinstance(v, list | dict) for v in value):
        row.update({f"{key}_{i}": v for i, v in enumerate(value)})
    elif isinstance(value, list | dict):
        row[key] = json.dumps(value)                 # deeper than lists of numbers: as text
    else:
        row[key] = value


def _slow(payloads: list[bytes], log_ns: np.ndarray, order: list[str]) -> pa.Table:
    """Message by message; a payload that is not a JSON object keeps its bytes
    (``payload_base64``)."""
    rows: list[dict] = []
    for r, (p, t) in enumerate(zip(payloads, log_ns.tolist(), strict=True)):
        try:
            msg = json.loads(p)
        except ValueError:
            msg = None
        got = flat_rows(msg, t) if isinstance(msg, dict) else \
            [{"session_ns": t, "payload_base64": base64.b64encode(p).decode()}]
        rows.extend({**g, "_row": r} for g in got)
    cols = {}
    for n in ordered(list(dict.fromkeys(k for r in rows for k in r)), order):
        values = [r.get(n) for r in rows]
        try:
            cols[n] = pa.array(values)
        except (pa.ArrowInvalid, pa.ArrowTypeError):
            cols[n] = pa.array([None if v is None else json.dumps(v) for v in values])
    return pa.table(cols)


def is_viewer(topic: str) -> bool:
    """A channel for viewers (``/tf``, ``/scene/*``, ``/plots``: :mod:`rpoemu.viz`), derived
    from the session's own; not a bus key."""
    return topic.startswith("/")


def tables(log: Log | str | Path, topics: Sequence[str] | None = None,
           skipped: list[str] | None = None) -> dict[str, pa.Table]:
    """Every session channel of ``log`` (or those whose key ends in one of ``topics``, or
    matches it as a glob: the viewers' channels only so) as a long table, by key suffix
    (``base/state``), sorted; each table's schema metadata names its topic and schema. The
    viewers' channels left out are appended to ``skipped``. One pass over the file;
    afterwards ``log.truncated`` says whether it was whole.
    :raises InputError: a requested topic the log does not have (key ``--topics``)"""
    log = log if isinstance(log, Log) else Log(log)
    chans: dict[int, _Channel] = {}
    seen: set[str] = set()
    used: set[str] = set()
    waiting: list[Future] = []
    with ThreadPoolExecutor(2) as pool:
        def flush(ch: _Channel) -> None:
            while len(waiting) >= IN_FLIGHT:
                waiting.pop(0).result()
            f = pool.submit(_parse, ch, Batch.joined(ch.held) if ch.held else ch.payloads,
                            np.concatenate(ch.log_times))
            ch.pieces.append(f)
            waiting.append(f)
            ch.payloads, ch.held, ch.log_times, ch.nbytes = [], [], [], 0

        for batch, _ in log.batches({}):
            ch = chans.get(batch.channel.id)
            if ch is None:
                suffix = suffix_of(batch.channel.topic)
                seen.add(suffix)
                hits = _wanted(suffix, topics)
                if topics is None and is_viewer(batch.channel.topic):
                    hits = []
                    if skipped is not None:
                        skipped.append(batch.channel.topic)
                used.update(hits)
                ch = chans[batch.channel.id] = _Channel(batch.channel, skip=not hits)
                if hits and batch.channel.encoding != "cdr":
                    ch.start(batch.payloads[0])
            if ch.skip:
                continue
            if batch.channel.encoding == "cdr":
                ch.held.append(batch)
            else:
                ch.payloads.extend(batch.payloads)
            ch.log_times.append(batch.session_ns)
            ch.nbytes += batch.nbytes
            if ch.nbytes >= PIECE_BYTES:
                flush(ch)
        unknown = [t for t in topics or () if t not in used]
        if unknown:
            raise InputError("--topics", f"{', '.join(map(repr, unknown))}: not in "
                             f"{log.path}, which holds {', '.join(sorted(seen)) or 'nothing'}")
        for ch in chans.values():
            if ch.payloads or ch.held:
                flush(ch)
        out = {}
        for ch in chans.values():
            if ch.pieces:
                parts = [f.result() for f in ch.pieces]
                t = parts[0] if len(parts) == 1 else pa.concat_tables(
                    parts, promote_options="permissive")
                out[suffix_of(ch.channel.topic)] = t.replace_schema_metadata(
                    {"rpoemu.topic": ch.channel.topic, "rpoemu.schema": ch.channel.schema})
    return dict(sorted(out.items()))
