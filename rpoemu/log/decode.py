"""A batch of payloads -> columns (numpy arrays), by the schema the log itself names.

CDR payloads (the states and commands: :mod:`rpoemu.runtime.wire`) are read by the layout
of the IDL the log holds, the whole batch as one numpy record array: no text to parse.

A schema that is today's (the JSON Schema stored in the log equals the one this version
generates) decodes through msgspec structs, one ``decode`` per batch, and only the fields
asked for become Python floats (msgspec skips the others without building them: decoding a
state with a third of its fields takes about half the time). Any other version's messages
decode as plain JSON objects, field by field: a field the log does not have is reported
missing (and its column is NaN), never a crash; a log of another schema is read as far as
its fields are the same."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from itertools import chain

import msgspec
import numpy as np

from rpoemu.runtime import wire
from rpoemu.runtime.messages import MESSAGE_TYPES, json_schema, schema_name

_CURRENT = {schema_name(t): json_schema(t) for t in MESSAGE_TYPES.values()}


@dataclass
class Columns:
    """One batch as columns: ``stamp_ns`` and ``seq`` (int64), each asked field as an
    array: (n,) for a number, (n, k) for a list, object for text."""

    n: int
    data: dict[str, np.ndarray]
    missing: set[str] = field(default_factory=set)
    malformed: int = 0
    """Payloads that did not decode as their schema (left out of the columns)."""


class _CdrDecoder:
    """For one CDR schema (the IDL as the log holds it) and a set of fields."""

    def __init__(self, schema: str, schema_data: bytes, fields: tuple[str, ...]) -> None:
        self.fields = fields
        self.widths = _widths(schema)
        try:
            self.layout = wire.parse_idl(schema_data.decode(), schema)
        except (ValueError, UnicodeDecodeError):
            self.layout = None                   # a schema rpoemu cannot read: all malformed
        have = {f.name: f for f in self.layout.fields} if self.layout else {}
        self.missing = {f for f in fields if f not in have}
        self._labels = {f.name: np.array(f.labels, dtype=object) for f in have.values()
                        if f.labels}
        self._width = {f.name: f.seq for f in have.values() if f.seq}
        self._seq_name = next(iter(self._width), "")

    def __call__(self, payloads: list[bytes]) -> Columns:
        if self.layout is None:
            return Columns(0, {"stamp_ns": np.zeros(0, np.int64), "seq": np.zeros(0, np.int64)},
                           set(self.fields), len(payloads))
        if self.layout.size is None:
            return self._windows(payloads)
        return self.columns(*self.layout.records(payloads))

    @property
    def fixed(self) -> bool:
        return self.layout is not None and self.layout.size is not None

    def columns(self, rec: np.ndarray, kept: np.ndarray) -> Columns:
        """A fixed layout's record array (and which payloads it holds) as columns."""
        n, bad = len(rec), len(kept) - len(rec)
        data = {"stamp_ns": np.asarray(rec["stamp_ns"], np.int64) if "stamp_ns" in
                self.layout.dtype.names else np.full(n, -1, np.int64),
                "seq": np.asarray(rec["seq"], np.int64) if "seq" in self.layout.dtype.names
                else np.full(n, -1, np.int64)}
        for f in self.fields:
            if f in self.missing:                    # NaN, in today's shape
                width = self.widths.get(f, 0)
                data[f] = np.full((n, width) if width else n, np.nan)
            elif f in self._labels:
                data[f] = self._labels[f][rec[f]]
            else:
                data[f] = np.array(rec[f], dtype=float)
        return Columns(n, data, set(self.missing), bad)

    def _windows(self, payloads: list[bytes]) -> Columns:
        """Reference windows, one row per sample, as the JSON path gives them; each window
        length of the batch one record array. What its type would refuse (a window not
        finite, ``period_ns`` <= 0) or what fits no record (ragged, cut) is malformed."""
        rows, kept = [], 0
        for idx, rec in self.layout.records(payloads):
            ok = rec["period_ns"] > 0 if "period_ns" in rec.dtype.names else \
                np.ones(len(rec), bool)
            for f in self.layout.fields:
                if f.seq:
                    ok &= np.isfinite(rec[f.name]).all(axis=(1, 2))
            idx, rec = idx[ok], rec[ok]
            kept += len(rec)
            n = rec.dtype[self._seq_name].shape[0] if len(rec) else 0
            rows.append((np.repeat(idx, n), rec, n))
        order = np.argsort(np.concatenate([r[0] for r in rows]), kind="stable") if rows \
            else np.zeros(0, np.int64)

        def column(values) -> np.ndarray:
            v = np.concatenate(values) if values else np.zeros(0)
            return v[order] if len(rows) > 1 else v

        names = set(self.layout.dtype_for(1).names)
        has = {f: f in names for f in ("stamp_ns", "seq", "period_ns")}
        stamps = [(rec["stamp_ns"][:, None] + rec["period_ns"][:, None] * np.arange(n)).ravel()
                  if has["stamp_ns"] and has["period_ns"] else np.full(len(rec) * n, -1)
                  for _, rec, n in rows]
        data = {"stamp_ns": column(stamps).astype(np.int64),
                "seq": column([np.repeat(rec["seq"] if has["seq"] else -1, n) for _, rec, n
                               in rows]).astype(np.int64),
                "period_ns": column([np.repeat(rec["period_ns"] if has["period_ns"] else -1,
                                               n) for _, rec, n in rows])}
        total = len(data["stamp_ns"])
        for f in self.fields:
            if f == "period_ns":
                continue
            width = self.widths.get(f, 0) or self._width.get(f, 1)
            if f in self.missing:
                data[f] = np.full((total, width), np.nan)
            else:
                data[f] = column([rec[f].reshape(-1, width) for _, rec, _ in rows]) \
                    if rows else np.zeros((0, width))
        return Columns(total, data, set(self.missing), len(payloads) - kept)


class _Decoder:
    """For one JSON schema (as the log holds it) and a set of fields."""

    def __init__(self, schema: str, schema_data: bytes, fields: tuple[str, ...]) -> None:
        self.fields = fields
        self.current = schema in _CURRENT and _same_schema(schema_data, _CURRENT[schema])
        self.widths = _widths(schema)
        if self.current:
            base = MESSAGE_TYPES[schema.removeprefix("rpoemu.")]
            wanted = {"stamp_ns", "seq", *fields}
            hints = {f.name: f.type for f in msgspec.structs.fields(base) if f.name in wanted}
            # the fields asked for only: msgspec skips the rest without building them
            lean = msgspec.defstruct(f"Lean{base.__name__}", list(hints.items()),
                                     kw_only=True)
            self._dec = msgspec.json.Decoder(list[lean])
            self.missing = set(fields) - set(hints)
        else:
            self._dec = msgspec.json.Decoder(list[dict])
            props = _properties(schema_data)
            self.missing = {f for f in fields if props is not None and f not in props}

    def __call__(self, payloads: list[bytes]) -> Columns:
        bad = 0
        try:
            msgs = self._dec.decode(b"[" + b",".join(payloads) + b"]")
        except (msgspec.DecodeError, msgspec.ValidationError):   # one bad apple: one by one
            msgs = []
            for p in payloads:
                try:
                    msgs += self._dec.decode(b"[" + p + b"]")
                except (msgspec.DecodeError, msgspec.ValidationError):
                    bad += 1
        cols = self._windows(msgs) if "period_ns" in self.fields else self._columns(msgs)
        cols.malformed = bad
        return cols

    def _columns(self, msgs: list) -> Columns:
        n = len(msgs)
        if self.current:
            get = getattr
            data = {"stamp_ns": np.fromiter((m.stamp_ns for m in msgs), np.int64, n),
                    "seq": np.fromiter((m.seq for m in msgs), np.int64, n)}
            for f in self.fields:
                if f in self.missing:
                    continue
                width = self.widths.get(f)
                if width:                 # a fixed-size vector: one flat pass, no row lists
                    flat = chain.from_iterable(get(m, f) for m in msgs)
                    data[f] = np.fromiter(flat, float, n * width).reshape(n, width)
                else:
                    data[f] = _column([get(m, f) for m in msgs])
            return Columns(n, data, set(self.missing))
        missing = set(self.missing)
        data = {"stamp_ns": np.array([m.get("stamp_ns", -1) for m in msgs], np.int64),
                "seq": np.array([m.get("seq", -1) for m in msgs], np.int64)}
        for f in self.fields:
            values = [m.get(f) for m in msgs]
            if not values or any(v is None for v in values):    # NaN, in today's shape
                missing.add(f)
                width = self.widths.get(f, 0)
                blank = [np.nan] * width if width else np.nan
                values = [blank if v is None else v for v in values]
            data[f] = _column(values) if values else np.zeros((0, self.widths.get(f, 0)))
        return Columns(n, data, missing)

    def _windows(self, msgs: list) -> Columns:
        """Reference windows, one row per sample: ``stamp_ns`` = the window's stamp + i
        periods, ``seq`` the window's; the per-sample fields (n, width)."""
        get = getattr if self.current else (lambda m, f, d=None: m.get(f, d))
        sizes = [len(get(m, "pose_m_rad", []) or []) for m in msgs]
        n = sum(sizes)
        stamps = np.concatenate([get(m, "stamp_ns") + get(m, "period_ns") * np.arange(k)
                                 for m, k in zip(msgs, sizes, strict=True)]) if n else \
            np.zeros(0, np.int64)
        data = {"stamp_ns": stamps.astype(np.int64),
                "seq": np.repeat([get(m, "seq") for m in msgs], sizes).astype(np.int64),
                "period_ns": np.repeat([get(m, "period_ns") for m in msgs], sizes)}
        missing = set(self.missing)
        for f in self.fields:
            if f == "period_ns" or f in missing:
                continue
            rows = [r for m in msgs for r in (get(m, f) or [])]
            if len(rows) != n:
                missing.add(f)
                continue
            data[f] = np.array(rows, dtype=float)
        return Columns(n, data, missing)


def _widths(schema: str) -> dict[str, int]:
    """Today's length of each fixed-size list field of a schema (V3: 3, V6: 6)."""
    props = _CURRENT.get(schema, {}).get("properties", {})
    return {k: v["maxItems"] for k, v in props.items()
            if v.get("type") == "array" and v.get("maxItems") == v.get("minItems")}


def _column(values: list) -> np.ndarray:
    if values and isinstance(values[0], str):
        return np.array(values, dtype=object)
    try:
        return np.array(values, dtype=float)
    except ValueError:                       # ragged (reference windows): one object each
        return np.array(values, dtype=object)


def _same_schema(stored: bytes, current: dict) -> bool:
    try:
        return json.loads(stored) == current
    except ValueError:
        return False


def _properties(stored: bytes) -> set[str] | None:
    try:
        return set(json.loads(stored).get("properties", {}))
    except (ValueError, AttributeError):
        return None


class Decoders:
    """Decoders by (schema, its stored JSON Schema, fields), made once each."""

    def __init__(self) -> None:
        self._made: dict[tuple, _Decoder] = {}

    def decode(self, channel, batch, fields: tuple[str, ...]) -> Columns:
        """``batch``: a scan's Batch (its payloads, or where they lie), or a list of
        payloads."""
        key = (channel.schema, channel.schema_data, channel.encoding, fields)
        dec = self._made.get(key)
        if dec is None:
            make = _CdrDecoder if channel.encoding == "cdr" else _Decoder
            dec = self._made[key] = make(channel.schema, channel.schema_data, fields)
        if isinstance(batch, list):
            return dec(batch)
        if isinstance(dec, _CdrDecoder) and batch.spans and dec.fixed:
            return dec.columns(*dec.layout.gather(batch.spans))     # no bytes per message
        return dec(batch.payloads)
