"""The CDR channels of a log as long-table columns (:mod:`rpoemu.log.tables`), straight
from numpy record arrays of the layout the log's own IDL gives (``rpoemu.runtime.wire``);
and what every long table shares: its leading columns, raw bytes as base64."""

from __future__ import annotations

import base64
from collections.abc import Sequence

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc

from rpoemu.log.scan import Batch, Channel
from rpoemu.runtime import wire

LEADING = ("session_ns", "stamp_ns", "seq", "sample", "period_ns")


def ordered(names: Sequence[str], order: list[str]) -> list[str]:
    rank: dict[str, int] = {}
    for n in (*LEADING, *order):
        rank.setdefault(n, len(rank))
    return sorted(names, key=lambda n: rank.get(n.rpartition("_")[0], rank.get(n, len(rank)))
                  if n not in rank else rank[n])


def raw_table(payloads: list[bytes], log_ns: np.ndarray) -> pa.Table:
    return pa.table({"session_ns": pa.array(log_ns, pa.int64()),
                     "payload_base64": [base64.b64encode(p).decode() for p in payloads]})


def _records(lay, payloads: list[bytes] | Batch, log_ns: np.ndarray
             ) -> tuple[dict, np.ndarray]:
    rec, kept = lay.gather(payloads.spans) if isinstance(payloads, Batch) else \
        lay.records(payloads)
    cols = {"session_ns": pa.array(log_ns[kept], pa.int64())}
    for f in lay.fields:
        col = rec[f.name]
        if f.labels:
            cols[f.name] = pa.array(np.array(f.labels, dtype=object)[col], pa.string())
        elif f.count:
            for i in range(f.count):
                cols[f"{f.name}_{i}"] = pa.array(np.ascontiguousarray(col[:, i]))
        else:
            cols[f.name] = pa.array(np.asarray(col, np.int64 if f.kind != "double" else float))
    return cols, kept


def _windows(lay, payloads: list[bytes], log_ns: np.ndarray) -> tuple[dict, np.ndarray]:
    """A window one row per sample (``stamp_ns`` the sample's, ``sample`` its index); each
    window length one record array (``WindowLayout.records``); what fits none keeps its
    bytes."""
    kept = np.zeros(len(payloads), bool)
    parts = []
    for idx, rec in lay.records(payloads):
        kept[idx] = True
        n = rec.dtype[next(f.name for f in lay.fields if f.seq)].shape[0]
        parts.append((np.repeat(idx, n), rec, n))
    order = np.argsort(np.concatenate([p[0] for p in parts]), kind="stable") if parts \
        else np.zeros(0, np.int64)

    def column(values: list) -> np.ndarray:
        v = np.concatenate(values) if values else np.zeros(0)
        return np.ascontiguousarray(v[order] if len(parts) > 1 else v)

    names = set(lay.dtype_for(1).names)
    cols = {"session_ns": pa.array(column([log_ns[rows] for rows, _, _ in parts]  # per row
                                          ).astype(np.int64), pa.int64())}
    if {"stamp_ns", "period_ns"} <= names:
        cols["stamp_ns"] = pa.array(column([(r["stamp_ns"][:, None] + r["period_ns"][:, None]
                                              * np.arange(n)).ravel() for _, r, n in parts]
                                           ).astype(np.int64), pa.int64())
        cols["sample"] = pa.array(column([np.tile(np.arange(n), len(r)) for _, r, n in parts]
                                         ).astype(np.int64), pa.int64())
    for f in lay.fields:
        if f.seq:
            v = column([r[f.name].reshape(-1, f.seq) for _, r, _ in parts]) if parts else \
                np.zeros((0, f.seq))
            cols.update({f"{f.name}_{i}": pa.array(np.ascontiguousarray(v[:, i]))
                         for i in range(f.seq)})
        elif f.name != "stamp_ns" or "sample" not in cols:
            cols[f.name] = pa.array(column([np.repeat(r[f.name], n) for _, r, n in parts]))
    return {k: cols[k] for k in ordered(list(cols), [])}, kept


def cdr_table(channel: Channel, payloads: list[bytes] | Batch, log_ns: np.ndarray) -> pa.Table:
    """CDR messages by the layout of the log's own IDL: columns straight from the record
    array; a payload that does not fit it keeps its bytes (``payload_base64``).
    ``payloads``: a list, or a Batch (a fixed layout reads it where it lies)."""
    try:
        lay = wire.parse_idl(channel.schema_data.decode(), channel.schema)
    except (ValueError, UnicodeDecodeError):
        lay = None
    if isinstance(payloads, Batch) and (lay is None or lay.size is None or not payloads.spans):
        payloads = payloads.payloads
    if lay is None:
        return raw_table(payloads, log_ns)
    cols, kept = (_windows if lay.size is None else _records)(lay, payloads, log_ns)
    t = pa.table(cols)
    if kept.all():
        return t
    bad = ~kept
    if isinstance(payloads, Batch):
        payloads = payloads.payloads
    rest = raw_table([p for p, b in zip(payloads, bad, strict=True) if b], log_ns[bad])
    both = pa.concat_tables([t.append_column("_msg", pa.array(np.flatnonzero(kept))),
                             rest.append_column("_msg", pa.array(np.flatnonzero(bad)))],
                            promote_options="permissive")
    return both.take(pc.sort_indices(both, [("_msg", "ascending")])).drop_columns("_msg")
