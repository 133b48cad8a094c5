"""Vectorised interpolation of sampled series: Lagrange, Hermite, linear, and quaternion slerp.

Samples are only interpolated within their own segment; a query outside every segment is an
error for the caller to report (a gap the interpolation cannot bridge).
"""

from __future__ import annotations

import numpy as np


def _windows(t: np.ndarray, tq: np.ndarray, width: int) -> np.ndarray:
    """Index of the first of ``width`` samples centred on each query (clamped to the ends)."""
    i = np.searchsorted(t, tq, side="right") - 1
    start = i - (width - 1) // 2
    return np.clip(start, 0, max(0, t.size - width))


def lagrange(t: np.ndarray, y: np.ndarray, tq: np.ndarray, degree: int) -> np.ndarray:
    """Lagrange interpolation of y (N, D) at tq with ``degree + 1`` neighbouring samples."""
    width = min(degree + 1, t.size)
    start = _windows(t, tq, width)
    idx = start[:, None] + np.arange(width)[None, :]
    tw = t[idx]                                  # (M, W)
    out = np.zeros((tq.size, y.shape[1]))
    for j in range(width):
        w = np.ones(tq.size)
        for m in range(width):
            if m != j:
                w *= (tq - tw[:, m]) / (tw[:, j] - tw[:, m])
        out += w[:, None] * y[idx[:, j]]
    return out


def hermite(t: np.ndarray, y: np.ndarray, yd: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """Cubic Hermite between neighbouring samples using the file's velocities."""
    i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2)
    h = t[i + 1] - t[i]
    s = ((tq - t[i]) / h)[:, None]
    h = h[:, None]
    h00 = 2 * s**3 - 3 * s**2 + 1
    h10 = s**3 - 2 * s**2 + s
    h01 = -2 * s**3 + 3 * s**2
    h11 = s**3 - s**2
    return h00 * y[i] + h10 * h * yd[i] + h01 * y[i + 1] + h11 * h * yd[i + 1]


def linear(t: np.ndarray, y: np.ndarray, tq: np.ndarray) -> np.ndarray:
    return np.column_stack([np.interp(tq, t, y[:, k]) for k in range(y.shape[1])])


def slerp(t: np.ndarray, q: np.ndarray, tq: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of unit quaternions (N, 4) at tq (shortest arc)."""
    if t.size == 1:
        return np.repeat(q, tq.size, axis=0)
    i = np.clip(np.searchsorted(t, tq, side="right") - 1, 0, t.size - 2)
    dt = t[i + 1] - t[i]               # 0 at an epoch two segments share: the later's sample
    s = np.clip(np.divide(tq - t[i], dt, out=np.ones_like(tq, dtype=float), where=dt > 0),
                0.0, 1.0)[:, None]
    q0, q1 = q[i], q[i + 1].copy()
    dot = np.sum(q0 * q1, axis=1)
    q1[dot < 0] *= -1
    dot = np.abs(dot)[:, None]
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    small = theta[:, 0] < 1e-9
    sin_t = np.where(small[:, None], 1.0, np.sin(theta))
    a = np.where(small[:, None], 1 - s, np.sin((1 - s) * theta) / sin_t)
    b = np.where(small[:, None], s, np.sin(s * theta) / sin_t)
    out = a * q0 + b * q1
    return out / np.linalg.norm(out, axis=1, keepdims=True)
