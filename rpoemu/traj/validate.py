"""Checks shared by the readers, each reporting the file and the offending line."""

from __future__ import annotations

import numpy as np

from rpoemu.errors import TrajectoryError

QUAT_NORM_TOLERANCE = 1e-3


def check_times(path: str, t: np.ndarray, lines: list[int], field: str) -> None:
    """Strictly increasing times; a repeated one is a duplicate epoch."""
    d = np.diff(t)
    bad = np.flatnonzero(d <= 0)
    if bad.size:
        k = int(bad[0]) + 1
        reason = "duplicate epoch" if d[k - 1] == 0 else "time not strictly increasing"
        raise TrajectoryError(path, f"{reason} ({t[k]:g} after {t[k - 1]:g})", line=lines[k],
                              key=field)


def check_unit_quaternions(path: str, q: np.ndarray, lines: list[int]) -> np.ndarray:
    """Reject quaternions far from unit norm; normalise the rest."""
    n = np.linalg.norm(q, axis=1)
    bad = np.flatnonzero(np.abs(n - 1.0) > QUAT_NORM_TOLERANCE)
    if bad.size:
        k = int(bad[0])
        raise TrajectoryError(path, f"quaternion far from unit norm (|q| = {n[k]:.6g})",
                              line=lines[k], key="quaternion")
    return q / n[:, None]
