"""The analysis of one log in one pass (bounded memory: per-sample errors are kept as float32,
everything else is summed as it streams): emulation fidelity (the plate against its planned
pose, per axis, in the lab and in the target's orbital frame), base and Stewart tracking with
phases, control effort, timing health, events and the end, and the docking verdict at first
contact (``rpoemu.log.docking``). ``analyze(path)`` returns a plain dict (what ``rpoemu
analyze --json`` prints); ``rpoemu.log.requirements`` checks any of its numbers."""

from __future__ import annotations

import json
import math

import numpy as np

from rpoemu.log.accumulate import (
    Effort,
    Errors,
    NoSeries,
    Series,
    Windows,
    stats,
    wrapped,
)
from rpoemu.log.can_side import analyze_can
from rpoemu.log.docking import ContactWatch
from rpoemu.log.frames import LabMap, attitude_error
from rpoemu.log.model import Log
from rpoemu.log.timing import timing_counts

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
PLATE_LAB_AXES = ("x_m", "y_m", "z_m", "roll_rad", "pitch_rad", "yaw_rad")
PLATE_ORBIT_AXES = ("R_m", "T_m", "N_m", "rot_x_rad", "rot_y_rad", "rot_z_rad")
"""Orbital frame: the position error in RTN (orbit metres); the attitude error as a rotation
vector in the chaser's body axes."""
BASE_AXES = ("x_m", "y_m", "yaw_rad")
MIN_HOLD_S = 1.0
"""A planned stop shorter than this is not a hold of its own."""
HOLD_SPEED_M_S = 1e-5
"""A planned plate speed below this (lab) is a hold."""


class Analysis:
    """Fed batch by batch (``feed``), then ``report``; ``series`` for the figures."""

    def __init__(self, log: Log, window_s: tuple[float, float] | None = None,
                 figures: bool = True) -> None:
        self.prov = log.provenance
        self.window_ns = None if window_s is None else (round(window_s[0] * 1e9),
                                                        round(window_s[1] * 1e9))
        p = self.prov
        self.lab = LabMap.of(p.session, p.rig) if p.session and p.rig and p.rig.platform \
            else None
        self.period_ns = round(1e9 / p.control_rate_Hz) if p.control_rate_Hz else 0
        self.refs = {"base": Windows(), "plate": Windows()}
        self.base = Errors(BASE_AXES)
        self.plate = Errors(PLATE_LAB_AXES)
        self.orbit = Errors(PLATE_ORBIT_AXES)
        self.wheels, self.legs = Effort(), Effort()
        self.leg_work_J = 0.0
        self.channels: dict[str, dict] = {}
        self.events: list[dict] = []
        self.statuses: list[dict] = []
        self.beats: dict[str, list[tuple[int, int]]] = {}
        self.contact = ContactWatch(self.lab, p.session.docking) if self.lab else None
        self.states = 0
        self.non_finite = 0
        self.malformed = 0
        self.pending: dict[str, list] = {"BaseReference": [], "PlatformReference": []}
        """States whose reference window has not come yet (tried again when one comes)."""
        self.unmatched = 0
        self.series = Series() if figures else NoSeries()

    # -- one batch
    def feed(self, batch, cols) -> None:
        ch = batch.channel
        self._count(ch.topic, ch.schema, batch)
        self.malformed += cols.malformed
        d = cols.data
        if not d:
            return
        name = ch.schema.removeprefix("rpoemu.")
        if name in ("BaseReference", "PlatformReference"):
            self.refs["base" if name == "BaseReference" else "plate"].add(d)
            pending, self.pending[name] = self.pending[name], []
            for state in pending:                 # states that came before this window:
                self._track(state[0], state[1])   # tracked now (counted when they came)
        elif name in ("BaseState", "PlatformState"):
            self._state(name, d)
        elif name == "SessionEvent":
            for t, node, kind, text in zip(d["stamp_ns"].tolist(), d["node"], d["kind"],
                                           d["text"], strict=True):
                self.events.append({"t_s": t * 1e-9, "node": node, "kind": kind,
                                    "text": str(text)})
        elif name == "SessionStatus":
            for t, state, reason in zip(d["stamp_ns"].tolist(), d["state"], d["reason"],
                                        strict=True):
                self.statuses.append({"t_s": t * 1e-9, "state": state, "reason": reason})
        elif name == "Heartbeat":
            for t, node, wall in zip(d["stamp_ns"].tolist(), d["node"], d["wall_ns"].tolist(),
                                     strict=True):
                self.beats.setdefault(node, []).append((t, int(wall)))

    def _count(self, topic: str, schema: str, batch) -> None:
        c = self.channels.get(topic)
        seq = batch.sequence
        if c is None:
            c = self.channels[topic] = {"schema": schema, "count": 0, "seq_gaps": 0,
                                        "seq_lost": 0, "first_ns": int(batch.session_ns[0]),
                                        "last_ns": 0, "_last_seq": None}
        c["count"] += len(seq)
        if topic.endswith("#malformed"):      # what the recorder could not read a stamp of
            self.malformed += len(seq)
        c["first_ns"] = min(c["first_ns"], int(batch.session_ns.min()))
        c["last_ns"] = max(c["last_ns"], int(batch.session_ns.max()))
        full = seq if c["_last_seq"] is None else np.concatenate([[c["_last_seq"]], seq])
        steps = np.diff(full)
        c["seq_gaps"] += int((steps > 1).sum())
        c["seq_lost"] += int(np.clip(steps - 1, 0, None).sum())
        c["_last_seq"] = int(seq[-1])

    def _state(self, name: str, d: dict) -> None:
        t = d["stamp_ns"]
        keep = np.ones(t.size, bool) if self.window_ns is None else \
            (t >= self.window_ns[0]) & (t <= self.window_ns[1])
        finite = np.isfinite(d["pose_m_rad"]).all(1)
        self.non_finite += int((~finite).sum())
        keep &= finite
        if not keep.any():
            return
        if not keep.all():
            d = {k: v[keep] for k, v in d.items()}
        self.states += int(keep.sum())
        if name == "BaseState":
            self.wheels.add(d["motor_currents_A"], d["motor_voltages_V"], self._wheel_limit())
            self.series.add("wheel_current_A", d["stamp_ns"], d["motor_currents_A"])
        else:
            forces = d["leg_forces_N"]
            self.series.add("leg_force_N", d["stamp_ns"], forces)
            self.legs.add(forces, None, self._leg_limit())
            self.leg_work_J += float(np.abs(forces * d["leg_speeds_m_s"]).sum()) * \
                self.period_ns * 1e-9
            if self.contact is not None:
                self.contact.add(d["stamp_ns"], d["pose_m_rad"], d["velocity_m_s_rad_s"])
        self._track(name, d)

    def _track(self, name: str, d: dict) -> None:
        """States against their reference samples; those without one yet wait for it."""
        t = d["stamp_ns"]
        ref_kind = "BaseReference" if name == "BaseState" else "PlatformReference"
        idx, ref = self.refs["base" if name == "BaseState" else "plate"].match(t)
        if idx.size < t.size:
            rest = np.setdiff1d(np.arange(t.size), idx)
            self.pending[ref_kind].append((name, {k: v[rest] for k, v in d.items()}))
        if not idx.size:
            return
        if name == "BaseState":
            e = d["pose_m_rad"][idx] - ref["pose_m_rad"]
            e[:, 2] = wrapped(e[:, 2])
            self.base.add(t[idx], e, _moving(ref))
            for key, values in (("base_ref", ref["pose_m_rad"]),
                                ("base", d["pose_m_rad"][idx]), ("base_error", e)):
                self.series.add(key, t[idx], values)
            return
        pose, rp = d["pose_m_rad"][idx], ref["pose_m_rad"]
        e = pose - rp
        e[:, 3:] = wrapped(e[:, 3:])
        moving = _moving(ref)
        self.plate.add(t[idx], e, moving)
        for key, values in (("plate_ref", rp), ("plate", pose), ("plate_error", e)):
            self.series.add(key, t[idx], values)
        if self.lab is not None:
            rot = attitude_error(rp, pose) @ self.lab.A          # body axes of the chaser
            orbit = np.column_stack([self.lab.vector(e[:, :3]), rot])
            self.orbit.add(t[idx], orbit, moving)
            self.series.add("plate_error_orbit", t[idx], orbit)

    def _wheel_limit(self) -> float:
        return self.prov.rig.base.motor.peak_current_A if self.prov.rig else math.inf

    def _leg_limit(self) -> float:
        rig = self.prov.rig
        return rig.platform.actuator.force_limit_N if rig and rig.platform else math.inf

    # -- the report
    def report(self, log: Log) -> dict:
        dt = self.period_ns * 1e-9
        rig = self.prov.rig
        out: dict = {"log": str(log.path), "provenance": self.prov.to_dict(),
                     "complete": log.whole, "truncated": log.truncated,
                     "damaged_chunks": log.damaged_chunks,
                     "damaged_records": log.damaged_records}
        if log.missing:
            out["fields_missing"] = {k: sorted(v) for k, v in log.missing.items()}
        out["states"] = self.states
        out["non_finite_states"] = self.non_finite
        out["states_without_reference"] = sum(len(d["stamp_ns"]) for v in self.pending.values()
                                              for _, d in v)
        out["fidelity"] = {"lab": self.plate.report({"position_m": (0, 1, 2),
                                                     "attitude_rad": (3, 4, 5)})}
        if self.lab is not None:
            out["fidelity"]["orbit"] = self.orbit.report({"position_m": (0, 1, 2),
                                                          "attitude_rad": (3, 4, 5)})
            out["fidelity"]["orbit"]["scales"] = {
                "distance_scale": self.lab.distance_scale, "time_scale": self.lab.time_scale}
        out["base_tracking"] = self.base.report({"position_m": (0, 1)})
        out["phases"] = _phases(self.base, self.plate)
        out["effort"] = self._effort(dt, rig)
        out["timing"] = self._timing(dt)
        out["events"] = [{**e, "text": e["text"].split("\n", 1)[0]} for e in self.events]
        out["end"] = self.statuses[-1] if self.statuses else {"state": "unknown",
                                                              "reason": "no status logged"}
        docking = self.contact.report() if self.contact is not None else None
        if docking is not None:
            out["docking"] = docking
        out["malformed"] = self.malformed
        bad: list[str] = []
        out = _finite(out, "", bad)
        if bad:
            out["non_finite_metrics"] = bad
        return out

    def _effort(self, dt: float, rig) -> dict:
        out = {}
        if rig is not None:
            m = rig.base.motor
            out["wheels"] = self.wheels.report(dt, m.continuous_current_A, "current", "A")
            if self.wheels.n:
                out["wheels"]["voltage_rms_V"] = np.sqrt(self.wheels.sq_v /
                                                         self.wheels.n).tolist()
                out["wheels"]["electrical_energy_J"] = self.wheels.power * dt
                out["wheels"]["continuous_rating_A"] = m.continuous_current_A
            if rig.platform is not None:
                a = rig.platform.actuator
                legs = self.legs.report(dt, a.force_limit_N, "force", "N")
                if self.legs.n:
                    legs["current_rms_A"] = (np.sqrt(self.legs.sq_i / self.legs.n)
                                             / a.force_per_A).tolist()
                    legs["mechanical_work_J"] = self.leg_work_J
                out["legs"] = legs
        return out

    def backend_stats(self) -> dict:
        """What the backend said of its run when it ended (its last ``finished`` or
        ``stopped`` event's JSON: steps, deadline misses, jitter ...), {} if it did not."""
        ends = [e for e in self.ordered_events() if e["kind"] in ("finished", "stopped")]
        try:
            return json.loads(ends[-1]["text"]) if ends else {}
        except ValueError:
            return {}

    def ordered_events(self) -> list[dict]:
        """The events in log order (a log's log time is its session stamp plus one offset:
        a stable sort by stamp is that order)."""
        return sorted(self.events, key=lambda e: e["t_s"])

    def _timing(self, dt: float) -> dict:
        backend = self.backend_stats()
        last_ns = max((c["last_ns"] for c in self.channels.values()), default=0)
        first_ns = min((c["first_ns"] for c in self.channels.values()), default=0)
        span_s = (last_ns - first_ns) * 1e-9
        channels = {}
        for topic, c in sorted(self.channels.items()):
            rate = c["count"] / span_s if span_s > 0 else 0.0
            channels[topic] = {"schema": c["schema"], "count": c["count"],
                               "seq_gaps": c["seq_gaps"], "seq_lost": c["seq_lost"],
                               "rate_Hz": rate}
        out = {"session_s": span_s, "channels": channels,
               "control_rate_Hz": 1 / dt if dt else None,
               "heartbeat_lag_s": _heartbeat_lag(self.beats)}
        for k in ("jitter_p50_us", "jitter_p99_us", "jitter_max_us", "lateness_hist_us",
                  "steps", "loop_wall_s"):
            if k in backend:
                out[k] = backend[k]
        return {**out, **timing_counts(backend, self.ordered_events())}   # log/timing.py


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


def _moving(ref: dict) -> np.ndarray:
    v = ref["velocity_m_s_rad_s"]
    return np.abs(v).max(1) > HOLD_SPEED_M_S


def _phases(base: Errors, plate: Errors) -> list[dict]:
    """Holds and legs of the plan (by the planned plate speed; a stop shorter than
    MIN_HOLD_S, a speed reversal, is part of its leg), each with its errors."""
    t, v, moving = plate.arrays()
    if not t.size:
        return []
    moving = moving.copy()
    cuts = np.flatnonzero(np.diff(moving.astype(np.int8))) + 1
    edges = np.concatenate([[0], cuts, [t.size]])
    for a, b in zip(edges[:-1], edges[1:], strict=True):      # brief stops join their leg
        if not moving[a] and 0 < a and b < t.size and (t[b - 1] - t[a]) * 1e-9 < MIN_HOLD_S:
            moving[a:b] = True
    cuts = np.flatnonzero(np.diff(moving.astype(np.int8))) + 1
    starts, ends = np.concatenate([[0], cuts]), np.concatenate([cuts, [t.size]])
    bt, bv, _ = base.arrays()
    out, counts = [], {"hold": 0, "leg": 0}
    for a, b in zip(starts, ends, strict=True):
        kind = "leg" if moving[a] else "hold"
        counts[kind] += 1
        plate_pos = np.sqrt((v[a:b, :3].astype(np.float64) ** 2).sum(1))
        sel = (bt >= t[a]) & (bt <= t[b - 1])
        base_pos = np.hypot(bv[sel, 0], bv[sel, 1]).astype(np.float64)
        out.append({"phase": f"{kind} {counts[kind]}", "start_s": float(t[a] * 1e-9),
                    "end_s": float(t[b - 1] * 1e-9),
                    "plate_position_m": stats(plate_pos, t[a:b]),
                    "base_position_m": stats(base_pos, bt[sel])})
    if out and out[-1]["phase"].startswith("hold"):
        out[-1]["phase"] = "settling tail"
    return out


def _heartbeat_lag(beats: dict[str, list[tuple[int, int]]]) -> dict:
    """Per node: how far its session clock trails the backend's at the same wall time
    (its heartbeats' stamps against the backend's, interpolated), median and max in s; a node
    whose clock runs ahead (the reference node publishes its windows ahead of the states)
    says how far ahead instead (``ahead_median``, ``ahead_max``): never a negative lag."""
    ref = sorted(beats.get("backend", []), key=lambda b: b[1])
    if len(ref) < 2:
        return {}
    wall = np.array([w for _, w in ref], float)
    stamp = np.array([s for s, _ in ref], float)
    out = {}
    for node, rows in sorted(beats.items()):
        if node == "backend" or not rows:
            continue
        s = np.array([r[0] for r in rows], float)
        w = np.array([r[1] for r in rows], float)
        if np.ptp(s) == 0:                     # a node without a session clock of its own
            continue
        inside = (w >= wall[0]) & (w <= wall[-1])
        if not inside.any():
            continue
        lag = (np.interp(w[inside], wall, stamp) - s[inside]) * 1e-9
        if np.median(lag) < 0:         # it runs ahead (the reference node's windows): a lead
            out[node] = {"ahead_median": float(np.median(-lag)), "ahead_max": float((-lag).max())}
        else:
            out[node] = {"median": float(np.median(lag)), "max": float(lag.max())}
    return out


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
    meta = log.provenance.metadata
    can = analyze_can(log.path, log.provenance.rig, meta.get("clock", ""),
                      meta.get("can_wheel_mode", ""))
    if can:
        result["can"] = can
    return result, a


def analyze(path, window_s: tuple[float, float] | None = None) -> dict:
    """The report of ``run_analysis``: what ``rpoemu analyze --json`` prints."""
    return run_analysis(path, window_s)[0]


__all__ = ["FIELDS", "Analysis", "analyze", "run_analysis"]
