"""Joining file segments into one time series, with the checks the readers share."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from rpoemu.errors import TrajectoryError

GAP_FACTOR = 2.0   # a gap between segments may be at most this many sample spacings


def join_segments(path: Path, segments) -> tuple[np.ndarray, np.ndarray, list]:
    """segments: (meta line, frame, interpolation, time keys, rows[(epoch_ns, values, line)]).

    Checks: epochs strictly increasing within a segment (duplicates named), inside
    START/STOP_TIME, enough samples for the declared interpolation, and no gap between
    segments that the interpolation cannot bridge. Keeps only the USEABLE span when given.
    A segment may start at the epoch where the previous one ends (CCSDS OEM: an impulsive
    manoeuvre, the state on each side of it): both samples are kept, so the epochs are
    non-decreasing, each segment interpolates within itself, and at the shared epoch the
    later one takes over (``rpoemu.traj.load.sample_positions``).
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
        step = float(np.median(np.diff(ep))) if ep.size > 1 else 0.0
        if prev_last is not None:
            if ep[0] < prev_last or (ep[0] == prev_last and ep.size < 2):
                reason = "a one-sample segment at the previous one's last epoch" if \
                    ep[0] == prev_last else "time not strictly increasing"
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
        if int(ep[-1]) - int(all_epochs[0][0]) > np.iinfo(np.int64).max:   # Python ints
            raise TrajectoryError(p, "more than 292 years after the first epoch: the time "
                                  "from it does not fit int64 nanoseconds", line=lines[-1],
                                  key="epoch")
    return np.concatenate(all_epochs), np.vstack(all_values), parts


POSITION_JUMP_M = 1e-3
"""Two segments meeting at one epoch may differ in velocity only: more than this in position
is an error in the file, not a manoeuvre."""


def impulses_of(path: Path, t: np.ndarray, r: np.ndarray, v: np.ndarray | None
                ) -> list[tuple[float, float]]:
    """(t_s, |delta v|) at each epoch that appears twice (two segments meet there).
    :raises TrajectoryError: when the two sides' positions differ (more than 1 mm)"""
    out = []
    for k in np.flatnonzero(np.diff(t) == 0) + 1:
        jump = float(np.linalg.norm(r[k] - r[k - 1]))
        if jump > POSITION_JUMP_M:
            raise TrajectoryError(str(path), f"the segments meeting at t = {t[k]:.6g} s "
                                  f"disagree on the position by {jump:.6g} m (only the "
                                  "velocity may jump there: an impulsive manoeuvre)",
                                  key="epoch")
        out.append((float(t[k]), float(np.linalg.norm(v[k] - v[k - 1])) if v is not None
                    else 0.0))
    return out
