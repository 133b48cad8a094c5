"""Joining file segments into one time series, with the checks the readers share."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rpoemu.errors import TrajectoryError

GAP_FACTOR = 2.0   # a gap between segments may be at most this many sample spacings


def join_segments(path: Path, segments) -> tuple[np.ndarray, np.ndarray, list]:
    """segments: (meta line, frame, interpolation, time keys, rows[(epoch_ns, values, line)]).

    Checks: epochs strictly increasing (duplicates named), inside START/STOP_TIME, enough
    samples for the declared interpolation, and no gap between segments that the
    interpolation cannot bridge. Keeps only the USEABLE span when given.
    Returns (epochs ns (N,), values (N, k), [(start, end, interpolation)]).
    """
    p = str(path)
    all_epochs, all_values, parts = [], [], []
    prev_last, prev_line, prev_step = None, None, None
    for meta_line, _frame, interp, times, rows in segments:
        ep = np.array([r[0] for r in rows], dtype=np.int64)
        lines = [r[2].number for r in rows]
        for k in range(1, ep.size):
            if ep[k] <= ep[k - 1]:
                reason = "duplicate epoch" if ep[k] == ep[k - 1] else \
                    "time not strictly increasing"
                raise TrajectoryError(p, reason, line=lines[k], key="epoch")
        for k in (0, ep.size - 1):
            if not times["START_TIME"] <= ep[k] <= times["STOP_TIME"]:
                raise TrajectoryError(p, "epoch outside START_TIME..STOP_TIME of its segment",
                                      line=lines[k], key="epoch")
        lo = times.get("USEABLE_START_TIME", ep[0])
        hi = times.get("USEABLE_STOP_TIME", ep[-1])
        keep = (ep >= lo) & (ep <= hi)
        ep = ep[keep]
        vals = np.array([r[1] for r in rows])[keep]
        lines = [n for n, k in zip(lines, keep, strict=True) if k]
        need = 2 if interp.method != "LAGRANGE" else interp.degree + 1
        if ep.size < need:
            raise TrajectoryError(p, f"segment has {ep.size} usable samples; {interp.method} "
                                  f"degree {interp.degree} needs {need}", line=meta_line)
        step = float(np.median(np.diff(ep)))
        if prev_last is not None:
            if ep[0] <= prev_last:
                reason = "duplicate epoch" if ep[0] == prev_last else \
                    "time not strictly increasing"
                raise TrajectoryError(p, f"{reason} across segments (previous segment ends "
                                      f"at line {prev_line})", line=lines[0], key="epoch")
            gap = ep[0] - prev_last
            if gap > GAP_FACTOR * max(step, prev_step):
                raise TrajectoryError(p, f"gap of {gap * 1e-9:.6g} s between segments that "
                                      "the interpolation cannot bridge", line=lines[0],
                                      key="epoch")
        start = sum(e.size for e in all_epochs)
        parts.append((start, start + ep.size, interp))
        all_epochs.append(ep)
        all_values.append(vals)
        prev_last, prev_line, prev_step = ep[-1], lines[-1], step
    return np.concatenate(all_epochs), np.vstack(all_values), parts
