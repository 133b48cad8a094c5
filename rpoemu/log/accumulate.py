"""What the analysis keeps as a log streams through it, in bounded memory: reference
samples until their states pass, per-sample errors (float32), sums of effort, a thinned
series for figures; and the statistics of a column."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np


def wrapped(rad: np.ndarray) -> np.ndarray:
    """Angle differences into [-pi, pi] exactly, as ``math.remainder(x, 2 pi)`` (but for the
    sign at an exact tie): ``fmod`` is exact, and so is taking 2 pi off what is past pi
    (Sterbenz). Adding pi first and taking it off after rounded any difference below pi's
    spacing (4e-16 rad) to 0; ``x - round(x / 2 pi) 2 pi`` loses bits past a turn."""
    r = np.fmod(rad, math.tau)
    return r - np.where(r > math.pi, math.tau, np.where(r < -math.pi, -math.tau, 0.0))


def stats(values: np.ndarray, stamps_ns: np.ndarray) -> dict:
    """RMS, percentiles of |value|, max |value| and the session time of the max."""
    if values.size == 0:
        return {}
    a = np.abs(values.astype(np.float64))
    k = int(np.argmax(a))
    p50, p95, p99 = np.percentile(a, [50, 95, 99])
    return {"rms": float(np.sqrt(np.mean(a * a))), "p50": float(p50), "p95": float(p95),
            "p99": float(p99), "max": float(a[k]), "t_max_s": float(stamps_ns[k] * 1e-9)}


class Windows:
    """Reference samples by stamp, as windows arrive (expanded rows); matched to states of
    the same stamp, dropped once every state of theirs has passed."""

    def __init__(self) -> None:
        self.blocks: list[dict[str, np.ndarray]] = []
        self.waiting: list[tuple] = []          # state batches that came before their window

    def add(self, cols: dict[str, np.ndarray]) -> None:
        if len(cols["stamp_ns"]):
            self.blocks.append(cols)

    def match(self, stamps: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """Indexes into ``stamps`` that have a reference sample, and those samples."""
        found = np.full(stamps.size, -1)
        rows: dict[str, list] = {}
        picks = []
        for bi, b in enumerate(self.blocks):
            s = b["stamp_ns"]
            pos = np.searchsorted(s, stamps)
            ok = (pos < s.size) & (s[np.minimum(pos, s.size - 1)] == stamps) & (found < 0)
            if ok.any():
                found[ok] = len(picks)
                picks.append((bi, np.flatnonzero(ok), pos[ok]))
        idx = np.flatnonzero(found >= 0)
        order = []
        for bi, where, pos in picks:
            order.append(where)
            for k, v in self.blocks[bi].items():
                rows.setdefault(k, []).append(v[pos])
        if not picks:
            return idx, {}
        perm = np.argsort(np.concatenate(order), kind="stable")
        out = {k: np.concatenate(v)[perm] for k, v in rows.items()}
        if stamps.size:                           # states come in stamp order: prune
            lo = stamps.min()
            self.blocks = [b for b in self.blocks if b["stamp_ns"][-1] >= lo]
        return idx, out


@dataclass
class Errors:
    """Per-sample errors of one tracked body, kept as float32 (bounded: 4 bytes an axis)."""

    axes: tuple[str, ...]
    stamps: list[np.ndarray] = field(default_factory=list)
    values: list[np.ndarray] = field(default_factory=list)
    moving: list[np.ndarray] = field(default_factory=list)

    def add(self, stamps: np.ndarray, values: np.ndarray, moving: np.ndarray) -> None:
        self.stamps.append(stamps)
        self.values.append(values.astype(np.float32))
        self.moving.append(moving)

    def arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if not self.stamps:
            return (np.zeros(0, np.int64), np.zeros((0, len(self.axes)), np.float32),
                    np.zeros(0, bool))
        return (np.concatenate(self.stamps), np.concatenate(self.values),
                np.concatenate(self.moving))

    def report(self, norms: dict[str, tuple[int, ...]]) -> dict:
        t, v, _ = self.arrays()
        out = {"samples": int(t.size)}
        for i, name in enumerate(self.axes):
            out[name] = stats(v[:, i], t)
        for name, cols in norms.items():
            out[name] = stats(np.sqrt((v[:, list(cols)].astype(np.float64) ** 2).sum(1)), t)
        return out


@dataclass
class Effort:
    """Sums over the session as it streams (session-time integrals, dt = one period)."""

    n: int = 0
    abs_i: np.ndarray = field(default_factory=lambda: np.zeros(6))
    sq_i: np.ndarray = field(default_factory=lambda: np.zeros(6))
    sq_v: np.ndarray = field(default_factory=lambda: np.zeros(6))
    at_limit: np.ndarray = field(default_factory=lambda: np.zeros(6))
    power: float = 0.0
    max_i: np.ndarray = field(default_factory=lambda: np.zeros(6))

    def add(self, i: np.ndarray, v: np.ndarray | None, limit: float) -> None:
        a = np.abs(i)
        self.n += len(i)
        self.abs_i += a.sum(0)
        self.sq_i += np.einsum("ij,ij->j", i, i)          # (no temporary: half the time)
        self.at_limit += np.count_nonzero(a >= 0.999 * limit, axis=0)
        self.max_i = np.maximum(self.max_i, a.max(0))
        if v is not None:
            self.sq_v += np.einsum("ij,ij->j", v, v)
            self.power += float(np.einsum("ij,ij->", v, i))

    def report(self, dt: float, rating: float, what: str, unit: str) -> dict:
        if not self.n:
            return {}
        rms = np.sqrt(self.sq_i / self.n)
        return {f"{what}_integral_{unit}s": (self.abs_i * dt).tolist(),
                f"{what}_rms_{unit}": rms.tolist(), f"{what}_max_{unit}": self.max_i.tolist(),
                f"{what}_rms_over_rating": float(rms.max() / rating),
                "time_at_limit_s": (self.at_limit * dt).tolist()}


@dataclass
class Series:
    """A thinned copy of what the report plots: every sample whose stamp is a multiple of
    ``stride_ns``; past MAX_POINTS the stride doubles and every other point goes (bounded
    whatever the session's length)."""

    stride_ns: int = 10_000_000
    columns: dict[str, list[np.ndarray]] = field(default_factory=dict)

    def add(self, name: str, stamps: np.ndarray, values: np.ndarray) -> None:
        keep = stamps % self.stride_ns == 0
        if keep.any():
            self.columns.setdefault(name, []).append(
                np.column_stack([stamps[keep] * 1e-9, values[keep]]))
        if sum(len(a) for a in self.columns.get(name, [])) > MAX_POINTS:
            self.stride_ns *= 2
            for k, parts in self.columns.items():
                a = np.concatenate(parts)
                on = np.round(a[:, 0] * 1e9).astype(np.int64) % self.stride_ns == 0
                self.columns[k] = [a[on]]

    def get(self, name: str) -> np.ndarray:
        """(n, 1 + width): session time (s), then the values."""
        parts = self.columns.get(name)
        return np.concatenate(parts) if parts else np.zeros((0, 1))


class NoSeries(Series):
    """What an analysis without figures keeps for them: nothing."""

    def add(self, name: str, stamps: np.ndarray, values: np.ndarray) -> None:
        return


MAX_POINTS = 20_000
SERIES = {"plate_ref": "the plate's planned pose (lab)", "plate": "its pose",
          "plate_error": "pose error (lab)", "plate_error_orbit": "error in RTN / body axes",
          "base_ref": "the base's planned pose", "base": "its pose",
          "base_error": "base pose error", "wheel_current_A": "wheel currents",
          "leg_force_N": "leg forces"}
"""What ``Series`` keeps (the report's figures)."""


