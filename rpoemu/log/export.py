"""``rpoemu export LOG --format parquet|csv|ndjson [--topics ...] [--align ...] -o DIR``.

``export(log, out, fmt, topics, align)`` writes every channel's long table
(:mod:`rpoemu.log.tables`: lossless, integer-nanosecond stamps, a reference window one row per
sample) and, for the plate and the base, an aligned table of state, reference and error per
stamp; and ``manifest.json``: the provenance, every file with its rows, and what the
alignment could not match (counted, never dropped in silence). Parquet files carry the
provenance in their key-value metadata too (``rpoemu.provenance``)."""

from __future__ import annotations

import argparse
import json
import math
import re
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from rpoemu.cli_args import OUT_DIR
from rpoemu.errors import EXIT_OK, InputError
from rpoemu.log.accumulate import wrapped
from rpoemu.log.kept import BASE_AXES, PLATE_LAB_AXES
from rpoemu.log.model import Log

if TYPE_CHECKING:        # pyarrow and the tables' numba pass: imported when exporting
    import pyarrow as pa

FORMATS = {"parquet": ".parquet", "csv": ".csv", "ndjson": ".ndjson"}
BODIES = {"platform": ("platform/state", "platform/ref", PLATE_LAB_AXES, slice(3, 6)),
          "base": ("base/state", "base/ref", BASE_AXES, slice(2, 3))}
"""Aligned table -> its state and reference channels, pose axes, the angles among them."""
_UNITS = {"ns": 1, "us": 1_000, "ms": 1_000_000, "s": 1_000_000_000}


def align_mode(text: str) -> tuple[str, int]:
    """``exact``, ``asof`` or ``grid:PERIOD`` (``grid:1ms``, ``grid:500us``, ``grid:0.01s``)
    -> (mode, grid period in ns; 0 for the first two)."""
    if text in ("exact", "asof"):
        return text, 0
    m = re.fullmatch(r"grid:([0-9]*\.?[0-9]+(?:e[-+]?[0-9]+)?)(ns|us|ms|s)", text)
    if m is None:
        raise argparse.ArgumentTypeError(f"{text!r}: expected exact, asof or grid:PERIOD "
                                         "with a unit (e.g. grid:1ms)")
    period = float(m.group(1)) * _UNITS[m.group(2)]
    if not (math.isfinite(period) and period >= 1 and period == round(period)):
        raise argparse.ArgumentTypeError(f"{text!r}: the period must be a whole number of "
                                         "nanoseconds, at least 1 ns")
    return "grid", int(period)


align_mode.bad_examples = lambda: ["near", "grid:", "grid:1", "grid:0ms",  # type: ignore
                                   "grid:-1ms", "grid:0.5ns"]


def add_command(sub) -> None:
    ex = sub.add_parser("export")
    ex.add_argument("log", help="an rpoemu MCAP log (one cut short as far as it goes, a damaged "
                    "chunk skipped)")
    ex.add_argument("--format", choices=list(FORMATS), default="parquet")
    ex.add_argument("--topics", nargs="+", metavar="TOPIC", help="only these channels (their "
                    "key's last parts, e.g. base/state platform/ref, or globs; default all)")
    ex.add_argument("--align", type=align_mode, default=("exact", 0),
                    metavar="exact|asof|grid:PERIOD",
                    help="the aligned tables: states at their reference's stamp (exact), "
                    "with the latest reference at or before (asof), or both as held at each "
                    "multiple of PERIOD (grid:1ms)")
    ex.add_argument("-o", "--out", required=True, metavar="DIR", type=OUT_DIR)
    ex.set_defaults(func=cmd_export)


def cmd_export(args) -> int:
    from rpoemu.extras import need

    need("analysis", "rpoemu export", "pyarrow")
    manifest = export(Path(args.log), Path(args.out), args.format, args.topics, args.align)
    for f in manifest["files"]:
        print(f"{f['file']:40s} {f['rows']:9d} rows")
    for name, un in manifest["unmatched"].items():
        print(f"{name}: {un}")
    if manifest["not_exported"]:
        print(f"not exported (the viewers' channels, made from the states; name them in "
              f"--topics to export them): {', '.join(manifest['not_exported'])}")
    if manifest["truncated"]:
        print(f"the log was cut short: {manifest['truncated']}")
    for d in manifest["damaged_chunks"]:
        print(f"a damaged chunk of the log was skipped at byte {d['offset']}: {d['why']}")
    print(f"wrote {len(manifest['files'])} tables and manifest.json to {args.out}")
    return EXIT_OK


def export(log: Log | str | Path, out: Path, fmt: str = "parquet",
           topics: Sequence[str] | None = None, align: tuple[str, int] = ("exact", 0)
           ) -> dict:
    """Write the tables of ``log`` into ``out``; returns the manifest (also written)."""
    if fmt not in FORMATS:
        raise InputError("--format", f"{fmt!r}: one of {', '.join(FORMATS)}")
    from rpoemu.log.tables import tables

    log = log if isinstance(log, Log) else Log(log)
    if out.exists() and not out.is_dir():
        raise InputError("--out", f"{out} exists and is not a directory")
    provenance = log.provenance.to_dict()
    viewers: list[str] = []
    long = tables(log, topics, viewers)
    out.mkdir(parents=True, exist_ok=True)
    files, unmatched = [], {}
    for name, t in long.items():
        files.append(_write(t, out / (name.replace("/", ".") + FORMATS[fmt]), fmt, provenance))
    for body, (state, ref, axes, angles) in BODIES.items():
        if state in long and ref in long:
            t, un = aligned(long[state], long[ref], axes, angles, align)
            unmatched[f"aligned.{body}"] = un
            files.append(_write(t, out / (f"aligned.{body}" + FORMATS[fmt]), fmt, provenance))
    manifest = {"log": str(log.path), "format": fmt, "align": _align_text(align),
                "truncated": log.truncated, "damaged_chunks": log.damaged_chunks,
                "damaged_records": log.damaged_records, "provenance": provenance, "files": files,
                "unmatched": unmatched,
                "not_exported": {t: "a viewers' channel, made from the states (rpoemu.viz): "
                                 f"--topics {t} exports it" for t in sorted(viewers)}}
    (out / "manifest.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def tracking(log: Log | str | Path, body: str = "platform",
             align: tuple[str, int] = ("exact", 0)) -> tuple[pa.Table, dict]:
    """The aligned table of ``body`` ("platform" or "base"): state, reference and error per
    stamp (as ``export`` writes it), and its unmatched counts.
    :raises InputError: a body other than those, or a log without its channels"""
    from rpoemu.log.tables import tables

    if body not in BODIES:
        raise InputError("body", f"{body!r}: one of {', '.join(BODIES)}")
    state, ref, axes, angles = BODIES[body]
    t = tables(log, [state, ref])
    return aligned(t[state], t[ref], axes, angles, align)


def _align_text(align: tuple[str, int]) -> str:
    return f"grid:{align[1]}ns" if align[0] == "grid" else align[0]


def aligned(state: pa.Table, ref: pa.Table, axes: tuple[str, ...], angles: slice,
            align: tuple[str, int]) -> tuple[pa.Table, dict]:
    """State, reference and error (state - reference, angles wrapped to [-pi, pi)) per row:
    at the states' stamps (exact, asof) or on a grid; and what could not be matched."""
    import pyarrow as pa

    n = len(axes)
    by_stamp = np.argsort(state.column("stamp_ns").to_numpy(), kind="stable")
    s_t = state.column("stamp_ns").to_numpy()[by_stamp]
    s_p = _pose(state, n)[by_stamp]
    r_t_all = ref.column("stamp_ns").to_numpy()
    # a stamp in more than one window: the first window's sample (as rpoemu analyze)
    order = np.argsort(r_t_all, kind="stable")
    r_sorted = r_t_all[order]
    first = np.ones(r_sorted.size, bool)
    first[1:] = r_sorted[1:] != r_sorted[:-1]
    r_t, r_p = r_sorted[first], _pose(ref, n)[order[first]]
    un = {"superseded_reference_samples": int((~first).sum())}
    mode, period = align
    if mode == "grid":
        if s_t.size and r_t.size:        # the span both cover; what lies outside is counted
            lo, hi = max(int(s_t[0]), int(r_t[0])), min(int(s_t[-1]), int(r_t[-1]))
        else:
            lo, hi = 0, -1
        t = np.arange(-(-lo // period) * period, hi + 1, period, dtype=np.int64)
        si, ri = _held(s_t, t), _held(r_t, t)
        un["states_outside_grid"] = int(((s_t < lo) | (s_t > hi)).sum())
        un["references_outside_grid"] = int(((r_t < lo) | (r_t > hi)).sum())
    else:
        t, si = s_t, np.arange(s_t.size)
        if mode == "exact":
            pos = np.minimum(np.searchsorted(r_t, s_t), r_t.size - 1)
            ri = np.where(r_t[pos] == s_t, pos, -1) if r_t.size else np.full(s_t.size, -1)
        else:
            ri = _held(r_t, s_t)
        keep = ri >= 0
        un["states_without_reference"] = int((~keep).sum())
        if mode == "exact":
            un["references_without_state"] = int(r_t.size - np.unique(ri[keep]).size)
        t, si, ri = t[keep], si[keep], ri[keep]
    sp, rp = s_p[si], r_p[ri]
    err = sp - rp
    err[:, angles] = wrapped(err[:, angles])
    cols: dict[str, np.ndarray] = {"stamp_ns": t}
    if mode != "grid":
        cols["reference_stamp_ns"] = r_t[ri]
    else:
        cols["state_stamp_ns"], cols["reference_stamp_ns"] = s_t[si], r_t[ri]
    for prefix, v in (("state", sp), ("reference", rp), ("error", err)):
        cols.update({f"{prefix}_{a}": v[:, i] for i, a in enumerate(axes)})
    return pa.table(cols), un


def _pose(t: pa.Table, n: int) -> np.ndarray:
    return np.column_stack([t.column(f"pose_m_rad_{i}").to_numpy(zero_copy_only=False)
                            for i in range(n)]).astype(np.float64)


def _held(stamps: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Index of the latest of the sorted ``stamps`` at or before each of ``at``; -1 if none."""
    return np.searchsorted(stamps, at, side="right") - 1


def _write(t: pa.Table, path: Path, fmt: str, provenance: dict) -> dict:
    import pyarrow as pa
    import pyarrow.csv as pcsv
    import pyarrow.parquet as pq

    if fmt == "parquet":
        meta = dict(t.schema.metadata or {})
        meta[b"rpoemu.provenance"] = json.dumps(provenance).encode()
        # dictionary pages for text only: tried on every float column they cost the time
        # (a 102 101-row table of 40 float columns: 0.74 s with them, 0.11 s without, and
        # 20 % smaller without)
        text = [f.name for f in t.schema if pa.types.is_string(f.type)]
        pq.write_table(t.replace_schema_metadata(meta), path, use_dictionary=text)
    elif fmt == "csv":
        pcsv.write_csv(t, path)
    else:
        with path.open("w") as f:
            for batch in t.to_batches(max_chunksize=65536):
                f.writelines(json.dumps(row, allow_nan=True) + "\n"
                             for row in batch.to_pylist())
    return {"file": path.name, "rows": t.num_rows, "columns": t.column_names,
            **({"topic": t.schema.metadata[b"rpoemu.topic"].decode()}
               if t.schema.metadata and b"rpoemu.topic" in t.schema.metadata else {})}
