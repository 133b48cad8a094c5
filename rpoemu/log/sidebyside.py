"""What two or more logs differ by: their provenance, their analyses' numbers, and, read side
by side, chunk by chunk, in bounded memory, each exactly once: each log's analysis
(:class:`rpoemu.log.metrics.Analysis`) and, against the first log, the physics check (every
control-loop message's bytes at every log time, as ``tests/runtime/conftest.py::
physics_messages`` compares them) and the state difference (plate and base pose, B - A, at
equal stamps).

Alignment: a channel's messages are in its log in the order of their stamps (one publisher
per key, written as they arrive; a message behind its channel is counted ``out_of_order``).
So when both logs have passed stamp t on a channel, neither has more of it before t: those
are compared and dropped. Each log's *clock* is the newest state it has given (the
backend's, which every other channel follows within :data:`LAG_NS`; the reference windows
published ahead run in front of it and do not move it); the log furthest behind by that
clock is read next, so memory is about one round of the scan per log however long the
sessions are. A channel one log lacks (a divergence) is settled by the other log's clock
less LAG_NS, so it does not pile up either."""

from __future__ import annotations

import json
import math
import re
import statistics
from collections.abc import Sequence
from pathlib import Path

import msgspec
import numpy as np

from rpoemu.log.accumulate import Series, wrapped
from rpoemu.log.kept import BASE_AXES, PLATE_LAB_AXES
from rpoemu.log.metrics import FIELDS, Analysis
from rpoemu.log.model import Log, open_log
from rpoemu.runtime.codec import any_encoding
from rpoemu.runtime.messages import MESSAGE_TYPES

PHYSICS = ("rpoemu.BaseReference", "rpoemu.PlatformReference", "rpoemu.BaseState",
           "rpoemu.PlatformState", "rpoemu.WheelCommand", "rpoemu.LegCommand")
"""The control-loop messages, in the order a period makes them (ties of a divergence's stamp
go to the earliest): in lockstep their bytes must not depend on wall-clock timing."""
LAG_NS = 5_000_000_000
"""A message stamped t is in its log before the log's clock (its newest state) passes
t + LAG_NS: the recorder writes what arrives, and the nodes publish within a few periods of
the backend's state. It bounds only how long a channel that one log lacks is waited for; a
channel both logs have settles by its own stamps, whatever this is."""
CLOCK = ("rpoemu.BaseState", "rpoemu.PlatformState")
"""Whose stamps are a log's clock (:data:`LAG_NS`)."""
BODIES = {"rpoemu.PlatformState": ("plate", PLATE_LAB_AXES, 3),
          "rpoemu.BaseState": ("base", BASE_AXES, 2)}
"""Schema -> (body, axes of its pose, index of its first angle)."""
INF = math.inf
PROVENANCE = ("trajectory_sha256", "trajectory_files", "rpoemu_version", "git_commit",
              "backend", "clock", "can_interface", "can_faults", "metrology", "plant_rate_Hz",
              "bus_layout")
GEOMETRY = ("rig.base.geometry.", "rig.platform.geometry.")
NOT_METRICS = {"log", "provenance", "events"}
INSTANTS = {"t_max_s", "at_s", "at_orbit_s", "start_s", "end_s", "t_s"}
"""Times of something: B - A, but no relative change."""


class _Pending:
    """One channel's messages not yet compared, per side: chunks of (times, items)."""

    def __init__(self) -> None:
        self.chunks: tuple[list, list] = ([], [])
        self.last = [-INF, -INF]
        self.settled = -INF
        self.late = 0

    def add(self, side: int, times: np.ndarray, items) -> None:
        if not times.size:
            return
        self.chunks[side].append((times, items))
        self.last[side] = max(self.last[side], int(times.max()))
        self.late += int((times < self.settled).sum())

    def take(self, horizon: float) -> tuple[tuple, tuple] | None:
        """Both sides' entries with times below ``horizon``, sorted by time (stable)."""
        if not any(t.size and t.min() < horizon for c in self.chunks for t, _ in c):
            return None
        out = []
        for side in (0, 1):
            chunks = self.chunks[side]
            if not chunks:
                out.append((np.zeros(0, np.int64), []))
                continue
            t = np.concatenate([c[0] for c in chunks])
            items = chunks[0][1] if len(chunks) == 1 else (
                [x for c in chunks for x in c[1]] if isinstance(chunks[0][1], list)
                else np.concatenate([c[1] for c in chunks]))
            if t.size > 1 and (np.diff(t) < 0).any():
                order = np.argsort(t, kind="stable")
                t = t[order]
                items = [items[k] for k in order] if isinstance(items, list) else items[order]
            k = int(np.searchsorted(t, horizon, "left")) if horizon < INF else t.size
            self.chunks[side][:] = [(t[k:], items[k:])] if k < t.size else []
            out.append((t[:k], items[:k]))
        self.settled = max(self.settled, horizon)
        return out[0], out[1]


class Pair:
    """Log B against log A (side 0): the physics check and the state difference."""

    def __init__(self) -> None:
        self.raw: dict[str, _Pending] = {}
        self.schemas: dict[str, str] = {}
        self.topics: dict[str, str] = {}
        self.states: dict[str, _Pending] = {}
        self.channels: dict[str, dict] = {}
        self.sums = {body: _Sums(axes) for body, axes, _ in BODIES.values()}
        self.unmatched_states = 0
        self.series = Series()

    def add(self, side: int, batch, cols) -> None:
        ch = batch.channel
        if ch.schema in PHYSICS:
            parts = ch.topic.split("/", 2)                  # by the topic past the rig's name
            key = parts[2] if len(parts) == 3 and parts[0] == "rpoemu" else ch.topic
            self.schemas[key] = ch.schema
            self.topics.setdefault(key, ch.topic)
            self.raw.setdefault(key, _Pending()).add(side, batch.session_ns, batch.payloads)
        if ch.schema in BODIES and cols.data:
            self.states.setdefault(ch.schema, _Pending()).add(
                side, cols.data["stamp_ns"], cols.data["pose_m_rad"])

    def settle(self, clock: tuple[float, float]) -> None:
        """Compares what is below both sides' horizons on each channel (``clock``: each
        side's clock, see the module's doc; INF once its reading has ended, so that
        everything left is compared). A side has given every message of a channel stamped
        before the newest it gave of it, and of any channel before its clock - LAG_NS."""
        for key, pending, compare in [*((k, p, self._bytes) for k, p in self.raw.items()),
                                      *((k, p, self._poses) for k, p in self.states.items())]:
            horizon = min(max(pending.last[s], clock[s] - LAG_NS) for s in (0, 1))
            got = pending.take(horizon)
            if got is not None:
                compare(key, *got)

    # -- the physics: bytes at equal log times
    def _bytes(self, key: str, a: tuple, b: tuple) -> None:
        (ta, pa), (tb, pb) = a, b
        topic = self.topics[key]
        c = self.channels.setdefault(topic, {"schema": self.schemas[key], "compared": 0,
                                             "differing": 0, "first": None})
        if np.array_equal(ta, tb) and not (np.diff(ta) == 0).any():
            c["compared"] += len(pa)
            if pa == pb:
                return
            bad = [i for i, (x, y) in enumerate(zip(pa, pb, strict=True)) if x != y]
            c["differing"] += len(bad)
            if c["first"] is None:
                c["first"] = _divergence(topic, c["schema"], int(ta[bad[0]]), [pa[bad[0]]],
                                         [pb[bad[0]]])
            return
        by_a: dict[int, list] = {}
        by_b: dict[int, list] = {}
        for times, items, by in ((ta, pa, by_a), (tb, pb, by_b)):
            for t, p in zip(times.tolist(), items, strict=True):
                by.setdefault(t, []).append(p)
        for t in sorted(by_a.keys() | by_b.keys()):     # a stamp's messages: its larger side
            x, y = sorted(by_a.get(t, [])), sorted(by_b.get(t, []))
            c["compared"] += max(len(x), len(y))
            if x != y:
                c["differing"] += max(len(x), len(y))
                if c["first"] is None:
                    c["first"] = _divergence(topic, c["schema"], t, x, y)

    # -- the state difference: poses at equal stamps
    def _poses(self, schema: str, a: tuple, b: tuple) -> None:
        (ta, va), (tb, vb) = a, b
        common, ia, ib = np.intersect1d(ta, tb, return_indices=True)
        self.unmatched_states += ta.size + tb.size - 2 * common.size
        if not common.size:
            return
        body, _, angle = BODIES[schema]
        d = vb[ib] - va[ia]
        d[:, angle:] = wrapped(d[:, angle:])
        ok = np.isfinite(d).all(1)
        d, common = d[ok], common[ok]
        d = np.column_stack([d, np.sqrt((d[:, :angle] ** 2).sum(1))])
        self.sums[body].add(common, d)
        self.series.add(body, common, d)

    def report(self) -> dict:
        channels = {t: c for t, c in sorted(self.channels.items(),
                                            key=lambda kv: PHYSICS.index(kv[1]["schema"]))}
        firsts = [c["first"] for c in channels.values() if c["first"] is not None]
        first = min(firsts, key=lambda f: (f["stamp_ns"], PHYSICS.index(f["schema"])),
                    default=None)
        compared = sum(c["compared"] for c in channels.values())
        differing = sum(c["differing"] for c in channels.values())
        late = sum(p.late for p in self.raw.values())
        physics = {"identical": compared > 0 and differing == 0, "compared": compared,
                   "differing": differing, "first_divergence": first, "channels": channels}
        if late:
            physics["out_of_order"] = late
        state = {"samples": {b: s.n for b, s in self.sums.items()},
                 "unmatched": self.unmatched_states,
                 **{b: s.report() for b, s in self.sums.items()}}
        return {"physics": physics, "state_difference": state}


class _Sums:
    """RMS, max |value| and its stamp per column, summed as they stream."""

    def __init__(self, axes: tuple[str, ...]) -> None:
        self.names = (*axes, "position_m")
        k = len(self.names)
        self.n, self.sq, self.max = 0, np.zeros(k), np.zeros(k)
        self.t_max = np.zeros(k, np.int64)

    def add(self, stamps: np.ndarray, d: np.ndarray) -> None:
        if not stamps.size:
            return
        a = np.abs(d)
        self.n += len(d)
        self.sq += (a * a).sum(0)
        k = a.argmax(0)
        top = a[k, np.arange(a.shape[1])]
        more = top > self.max
        self.max[more], self.t_max[more] = top[more], stamps[k[more]]

    def report(self) -> dict:
        if not self.n:
            return {}
        rms = np.sqrt(self.sq / self.n)
        return {name: {"rms": float(rms[i]), "max": float(self.max[i]),
                       "t_max_s": float(self.t_max[i] * 1e-9)}
                for i, name in enumerate(self.names)}


def _as_dict(schema: str, data: bytes) -> dict:
    """A payload's fields (CDR or JSON, as the message was logged), {} when unreadable."""
    t = MESSAGE_TYPES.get(schema.removeprefix("rpoemu."))
    msg = any_encoding(t)(data) if t is not None else None
    if msg is not None:
        return msgspec.to_builtins(msg)
    try:
        got = json.loads(data)
    except ValueError:
        return {}
    return got if isinstance(got, dict) else {}


def _divergence(topic: str, schema: str, stamp: int, a: list[bytes], b: list[bytes]) -> dict:
    """Where two logs first differ on a channel, and by how much (the largest difference of
    a numeric field of the messages there)."""
    out = {"t_s": stamp * 1e-9, "stamp_ns": stamp, "topic": topic, "schema": schema}
    if not a or not b:
        out["kind"] = f"only in {'B' if not a else 'A'}"
        return out
    out["kind"] = "bytes differ"
    fa, fb = flatten(_as_dict(schema, a[0]), "", True), flatten(_as_dict(schema, b[0]), "", True)
    differing = [k for k in fa.keys() | fb.keys() if repr(fa.get(k)) != repr(fb.get(k))]
    out["fields_differing"] = len(differing)
    numeric = [(abs(fb[k] - fa[k]), k) for k in differing
               if isinstance(fa.get(k), float | int) and isinstance(fb.get(k), float | int)]
    if numeric:
        size, field = max(numeric)
        out.update(field=field, a=fa[field], b=fb[field], difference=size)
    elif differing:
        field = sorted(differing)[0]
        out.update(field=field, a=fa.get(field), b=fb.get(field))
    return out


def side_by_side(paths: Sequence[str | Path], progress_to=None
                 ) -> tuple[list[Log], list[Analysis], list[Pair]]:
    """Reads every log once, together: their analyses (fed), and a Pair of each log after
    the first against the first (settled). ``progress_to``: a terminal stream to say how far
    the reading has come on.
    :raises InputError: no such file; RecordingError: a corrupt one"""
    from rpoemu.log.progress import ReadProgress

    logs = [open_log(p) for p in paths]
    progress = ReadProgress(f"compare {len(logs)} logs", logs, progress_to)
    analyses = [Analysis(log) for log in logs]
    pairs = [Pair() for _ in logs[1:]]
    readers = [iter(log.rounds(FIELDS)) for log in logs]
    clock = [-INF] * len(logs)          # each log's newest state, of the rounds it has given
    live = set(range(len(logs)))
    while live:
        i = min(live, key=clock.__getitem__)
        got = next(readers[i], None)
        if got is None:
            live.discard(i)
            clock[i] = INF
        else:
            newest = clock[i]
            for batch, cols in got:
                analyses[i].feed(batch, cols)
                if batch.channel.schema in CLOCK and len(batch):
                    newest = max(newest, int(batch.session_ns.max()))
                for j, pair in enumerate(pairs):
                    if i in (0, j + 1):
                        pair.add(0 if i == 0 else 1, batch, cols)
            clock[i] = newest                   # the whole round is in: the clock may move
            progress()
        for j, pair in enumerate(pairs):
            if i in (0, j + 1):
                pair.settle((clock[0], clock[j + 1]))
    for pair in pairs:
        pair.settle((INF, INF))
    progress.done()
    return logs, analyses, pairs


# -- what else the logs differ by
def provenance_diff(provs: list) -> dict:
    """What differs between the logs' provenance (the rig and session files key by key), and
    whether they are comparable: the same trajectory and rig geometry."""
    flat = []
    for p in provs:
        f = {k: p.metadata.get(k, "") for k in PROVENANCE}
        for name, parsed in (("rig", p.rig), ("session", p.session)):
            if parsed is not None:
                f.update(flatten(msgspec.to_builtins(parsed), name))
            else:
                f[name] = p.metadata.get(f"{name}_toml", "")
        f.update(flatten({k: v for k, v in p.options.items() if k != "out"}, "options"))
        flat.append(f)
    keys = sorted(set().union(*flat))
    differs = {k: [f.get(k) for f in flat] for k in keys
               if any(f.get(k) != flat[0].get(k) for f in flat)}
    warnings = [f"log {label(i)}: {problem}" for i, p in enumerate(provs)
                for problem in p.problems]
    if "trajectory_sha256" in differs:
        warnings.append("NOT COMPARABLE: the trajectories differ (trajectory_sha256)")
    elif not flat[0]["trajectory_sha256"]:
        warnings.append("NOT COMPARABLE: the logs hold no trajectory hash")
    geometry = [k for k in differs if k.startswith(GEOMETRY) or k == "rig"]
    if geometry:
        warnings.append(f"NOT COMPARABLE: the rig geometry differs ({', '.join(geometry)})")
    comparable = not any(w.startswith("NOT COMPARABLE") for w in warnings)
    return {"comparable": comparable, "warnings": warnings, "differs": differs,
            "rigs": [p.rig_name for p in provs],
            "started_utc": [p.metadata.get("started_utc", "") for p in provs]}


def metric_table(numbers: list[dict[str, float]]) -> dict[str, dict]:
    """Per dotted path: each log's value (None where it has none), B - A and (B - A) / |A|
    where both have it (no relative change for an instant, or of A = 0), and over more than
    two logs their distribution."""
    out = {}
    for path in sorted(set().union(*numbers), key=_natural):
        values = [n.get(path) for n in numbers]
        row: dict = {"values": values}
        a, b = values[0], values[1]
        if a is not None and b is not None:
            row["delta"] = b - a
            instant = path.rsplit(".", 1)[-1] in INSTANTS
            row["relative"] = (b - a) / abs(a) if a and math.isfinite(a) and not instant \
                else None
        have = [(v, i) for i, v in enumerate(values) if v is not None and not math.isnan(v)]
        if len(numbers) > 2 and have:
            lo, hi = (f(have, key=lambda x: x[0]) for f in (min, max))   # ties: the first
            row.update(min=lo[0], median=statistics.median(v for v, _ in have), max=hi[0],
                       min_log=lo[1], max_log=hi[1])
        out[path] = row
    return out


def numbers_of(report: dict) -> dict[str, float]:
    """Every number of an analysis, by dotted path (``[i]`` for a list's element)."""
    flat = flatten({k: v for k, v in report.items() if k not in NOT_METRICS}, "", lists=True)
    return {k: v for k, v in flat.items()
            if isinstance(v, int | float) and not isinstance(v, bool)}


def flatten(d, prefix: str, lists: bool = False) -> dict:
    if isinstance(d, dict):
        return {k2: v for k, x in d.items()
                for k2, v in flatten(x, f"{prefix}.{k}" if prefix else str(k), lists).items()}
    if lists and isinstance(d, list):
        return {k2: v for i, x in enumerate(d)
                for k2, v in flatten(x, f"{prefix}[{i}]", lists).items()}
    return {prefix: d}


def _natural(path: str) -> list:
    return [int(s) if s.isdigit() else s for s in re.split(r"(\d+)", path)]


def label(i: int) -> str:
    return chr(ord("A") + i) if i < 26 else f"log{i}"
