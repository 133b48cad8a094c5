"""The analysis of one log in one pass, in bounded memory: every registered metric
(:mod:`rpoemu.log.registry`; the built-in ones in :mod:`rpoemu.log.metric_defs`) fed batch by
batch through its accumulator, then summarised. ``analyze(path)`` returns a plain dict (what
``rpoemu analyze --json`` prints); ``rpoemu.log.requirements`` checks any of its numbers."""

from __future__ import annotations

import math

import numpy as np

from rpoemu.log.accumulate import NoSeries, Series
from rpoemu.log.frames import LabMap
from rpoemu.log.kept import Channels, Happenings, StateCounts, Tracking
from rpoemu.log.model import Log
from rpoemu.log.registry import Context, Kept, metrics

FIELDS = {
    "rpoemu.BaseState": ("pose_m_rad", "velocity_m_s_rad_s", "motor_currents_A",
                         "motor_voltages_V"),
    "rpoemu.PlatformState": ("pose_m_rad", "velocity_m_s_rad_s", "leg_forces_N",
                             "leg_speeds_m_s"),
    "rpoemu.BaseReference": ("period_ns", "pose_m_rad", "velocity_m_s_rad_s"),
    "rpoemu.PlatformReference": ("period_ns", "pose_m_rad", "velocity_m_s_rad_s"),
    "rpoemu.WheelCommand": (),      # no field: checked only, to count the malformed ones
    "rpoemu.LegCommand": (),
    "rpoemu.Heartbeat": ("node", "wall_ns"),
    "rpoemu.SessionEvent": ("node", "kind", "text"),
    "rpoemu.SessionStatus": ("state", "reason"),
}
STATES = ("BaseState", "PlatformState")


class Analysis:
    """Fed batch by batch (``feed``), then ``report``; ``series`` for the figures. Every
    registered metric's accumulator is fed (one of each class), in the registry's order."""

    def __init__(self, log: Log, window_s: tuple[float, float] | None = None,
                 figures: bool = True) -> None:
        p = self.prov = log.provenance
        window_ns = None if window_s is None else (round(window_s[0] * 1e9),
                                                   round(window_s[1] * 1e9))
        lab = LabMap.of(p.session, p.rig) if p.session and p.rig and p.rig.platform else None
        period_ns = round(1e9 / p.control_rate_Hz) if p.control_rate_Hz else 0
        self.ctx = Context(log, p, lab, period_ns, window_ns)
        self.series = Series() if figures else NoSeries()
        self.kept = Kept(self.series)
        self.metrics = [m for m in metrics() if not m.beside_log]
        for cls in (StateCounts, Channels, Happenings, Tracking,
                    *(m.accumulator for m in self.metrics if m.accumulator)):
            if cls not in self.kept.by_class:
                self.kept.by_class[cls] = cls(self.ctx, self.kept)
        accs = list(self.kept.by_class.values())
        self._by_schema = {name: [a for a in accs if name in a.SCHEMAS]
                           for name in {s for a in accs for s in a.SCHEMAS}}

    # what the run's summary (rpoemu.runtime.analysis) and compare read
    channels = property(lambda self: self.kept[Channels].channels)
    malformed = property(lambda self: self.kept[Channels].malformed)
    base = property(lambda self: self.kept[Tracking].base)
    plate = property(lambda self: self.kept[Tracking].plate)

    def ordered_events(self) -> list[dict]:
        return self.kept[Happenings].ordered_events()

    def backend_stats(self) -> dict:
        from rpoemu.log.metric_defs import backend_stats

        return backend_stats(self.kept[Happenings])

    # -- one batch
    def feed(self, batch, cols) -> None:
        for acc in self.kept.by_class.values():
            acc.batch(batch, cols)
        d = cols.data
        if not d:
            return
        name = batch.channel.schema.removeprefix("rpoemu.")
        if name in STATES:
            self._states(name, d)
        for acc in self._by_schema.get(name, ()):
            acc.message(name, d)

    def _states(self, name: str, d: dict) -> None:
        """The states inside the window with a finite pose, to every accumulator."""
        counts, w = self.kept[StateCounts], self.ctx.window_ns
        t = d["stamp_ns"]
        keep = np.ones(t.size, bool) if w is None else (t >= w[0]) & (t <= w[1])
        finite = np.isfinite(d["pose_m_rad"]).all(1)
        counts.non_finite += int((~finite).sum())
        keep &= finite
        if not keep.any():
            return
        if not keep.all():
            d = {k: v[keep] for k, v in d.items()}
        counts.kept += int(keep.sum())
        for acc in self.kept.by_class.values():
            acc.states(name, d)

    # -- the report
    def report(self, log: Log) -> dict:
        """The log's head (file, provenance, damage), then every metric's value in the
        registry's order (absent where it has none)."""
        out: dict = {"log": str(log.path), "provenance": self.prov.to_dict(),
                     "complete": log.whole, "truncated": log.truncated,
                     "damaged_chunks": log.damaged_chunks,
                     "damaged_records": log.damaged_records}
        if log.missing:
            out["fields_missing"] = {k: sorted(v) for k, v in log.missing.items()}
        for m in self.metrics:
            value = m.summary(self.kept, self.ctx)
            if value is not None:
                out[m.name] = value
        bad: list[str] = []
        out = _finite(out, "", bad)
        if bad:
            out["non_finite_metrics"] = bad
        return out


def _finite(v, where: str, bad: list[str]):
    """The report with every NaN or infinity (a field a log of another version lacks, say)
    as None, and where each was: JSON has no NaN, and a number that is not one must not
    pass for a result."""
    if isinstance(v, dict):
        return {k: _finite(x, f"{where}.{k}" if where else k, bad) for k, x in v.items()}
    if isinstance(v, list):
        return [_finite(x, f"{where}[{i}]", bad) for i, x in enumerate(v)]
    if isinstance(v, float) and not math.isfinite(v):
        bad.append(where)
        return None
    return v


def run_analysis(path, window_s: tuple[float, float] | None = None, figures: bool = True,
                 progress_to=None) -> tuple[dict, Analysis]:
    """The analysis of one log (a truncated one as far as it goes): its report, and the
    Analysis itself (its ``series`` for figures, kept when ``figures``). ``progress_to``: a
    terminal stream to say how far the reading has come on (:mod:`rpoemu.log.progress`)."""
    from rpoemu.log.progress import ReadProgress

    log = Log(path)
    a = Analysis(log, window_s, figures)
    progress = ReadProgress(f"analyze {log.path.name}", [log], progress_to)
    for batches in log.rounds(FIELDS):
        for batch, cols in batches:
            a.feed(batch, cols)
        progress()
    progress.done()
    result = a.report(log)
    for m in metrics():                   # what files beside the log hold (a backend's own)
        if m.beside_log and (value := m.summary(a.kept, a.ctx)) is not None:
            result[m.name] = value
    return result, a


def analyze(path, window_s: tuple[float, float] | None = None) -> dict:
    """The report of ``run_analysis``: what ``rpoemu analyze --json`` prints."""
    return run_analysis(path, window_s)[0]


__all__ = ["FIELDS", "Analysis", "analyze", "run_analysis"]
