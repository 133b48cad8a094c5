"""The built-in metrics, one declaration each (:class:`rpoemu.log.registry.Metric`), in the
order of the analysis: state counts, emulation fidelity (the plate against its planned pose,
per axis, in the lab and in the target's orbital frame), base tracking, phases, control
effort, timing health, events, the session's end, the docking verdict at first contact
(:mod:`rpoemu.log.docking`) and what could not be read; and how each is summarised from
what its accumulator (:mod:`rpoemu.log.kept`) kept."""

from __future__ import annotations

import json

import numpy as np

from rpoemu.log import page, text
from rpoemu.log.accumulate import Errors, stats
from rpoemu.log.kept import Channels, Contact, Efforts, Happenings, StateCounts, Tracking
from rpoemu.log.metric import Context, Kept, Metric
from rpoemu.log.timing import timing_counts

MIN_HOLD_S = 1.0
"""A planned stop shorter than this is not a hold of its own."""
NORMS = {"position_m": (0, 1, 2), "attitude_rad": (3, 4, 5)}
FIGURES = "rpoemu.log.figures"


# -- summaries: (kept, ctx) -> value (None: absent)
def fidelity(kept: Kept, ctx: Context) -> dict:
    tr = kept[Tracking]
    out = {"lab": tr.plate.report(NORMS)}
    if ctx.lab is not None:
        out["orbit"] = tr.orbit.report(NORMS)
        out["orbit"]["scales"] = {"distance_scale": ctx.lab.distance_scale,
                                  "time_scale": ctx.lab.time_scale}
    return out


def phases(kept: Kept, ctx: Context) -> list[dict]:
    """Holds and legs of the plan (by the planned plate speed; a stop shorter than
    MIN_HOLD_S, a speed reversal, is part of its leg), each with its errors."""
    base, plate = kept[Tracking].base, kept[Tracking].plate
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


def effort(kept: Kept, ctx: Context) -> dict:
    e, rig, dt = kept[Efforts], ctx.prov.rig, ctx.period_ns * 1e-9
    out = {}
    if rig is not None:
        m = rig.base.motor
        out["wheels"] = e.wheels.report(dt, m.continuous_current_A, "current", "A")
        if e.wheels.n:
            out["wheels"]["voltage_rms_V"] = np.sqrt(e.wheels.sq_v / e.wheels.n).tolist()
            out["wheels"]["electrical_energy_J"] = e.wheels.power * dt
            out["wheels"]["continuous_rating_A"] = m.continuous_current_A
        if rig.platform is not None:
            a = rig.platform.actuator
            legs = e.legs.report(dt, a.force_limit_N, "force", "N")
            if e.legs.n:
                legs["current_rms_A"] = (np.sqrt(e.legs.sq_i / e.legs.n)
                                         / a.force_per_A).tolist()
                legs["mechanical_work_J"] = e.leg_work_J
            out["legs"] = legs
    return out


def backend_stats(happenings: Happenings) -> dict:
    """What the backend said of its run when it ended (its last ``finished`` or
    ``stopped`` event's JSON: steps, deadline misses, jitter ...), {} if it did not."""
    ends = [e for e in happenings.ordered_events() if e["kind"] in ("finished", "stopped")]
    try:
        return json.loads(ends[-1]["text"]) if ends else {}
    except ValueError:
        return {}


def timing(kept: Kept, ctx: Context) -> dict:
    dt = ctx.period_ns * 1e-9
    found = kept[Channels].channels
    backend = backend_stats(kept[Happenings])
    last_ns = max((c["last_ns"] for c in found.values()), default=0)
    first_ns = min((c["first_ns"] for c in found.values()), default=0)
    span_s = (last_ns - first_ns) * 1e-9
    channels = {}
    for topic, c in sorted(found.items()):
        rate = c["count"] / span_s if span_s > 0 else 0.0
        channels[topic] = {"schema": c["schema"], "count": c["count"],
                           "seq_gaps": c["seq_gaps"], "seq_lost": c["seq_lost"],
                           "rate_Hz": rate}
    out = {"session_s": span_s, "channels": channels,
           "control_rate_Hz": 1 / dt if dt else None,
           "heartbeat_lag_s": heartbeat_lag(kept[Happenings].beats)}
    for k in ("jitter_p50_us", "jitter_p99_us", "jitter_max_us", "lateness_hist_us",
              "steps", "loop_wall_s"):
        if k in backend:
            out[k] = backend[k]
    return {**out, **timing_counts(backend, kept[Happenings].ordered_events())}


def heartbeat_lag(beats: dict[str, list[tuple[int, int]]]) -> dict:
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


def _tracked(errors: str):
    def summary(kept: Kept, ctx: Context) -> dict:
        e: Errors = getattr(kept[Tracking], errors)
        return e.report({"position_m": (0, 1)})
    return summary


def _end(kept: Kept, ctx: Context) -> dict:
    statuses = kept[Happenings].statuses
    return statuses[-1] if statuses else {"state": "unknown", "reason": "no status logged"}


def _docking(kept: Kept, ctx: Context) -> dict | None:
    watch = kept[Contact].watch
    return watch.report() if watch is not None else None


BUILT_IN: tuple[Metric, ...] = (
    Metric("states", "", "states analysed (inside the window, finite)",
           lambda k, c: k[StateCounts].kept, StateCounts, counted=True),
    Metric("non_finite_states", "", "states with a pose not finite (left out)",
           lambda k, c: k[StateCounts].non_finite, StateCounts, counted=True),
    Metric("states_without_reference", "", "states no reference sample came for",
           lambda k, c: k[Tracking].waiting(), Tracking, counted=True),
    Metric("fidelity", "m, rad (orbit: orbit m)", "the plate against its planned pose, per "
           "axis and as norms, in the lab and the orbital frame", fidelity, Tracking,
           text.fidelity, page.fidelity,
           (("error", "Fidelity: plate error, lab and orbital frame", f"{FIGURES}:fig_error"),)),
    Metric("base_tracking", "m, rad", "the base against its planned pose",
           _tracked("base"), Tracking, text.base_tracking, page.base_tracking,
           (("pose", "Pose: planned against emulated", f"{FIGURES}:fig_pose"),)),
    Metric("phases", "s, m", "holds and legs of the plan, each with its errors", phases,
           Tracking, text.phases, page.phases),
    Metric("effort", "A, V, N, J", "wheel currents and voltages, leg forces, energy and work",
           effort, Efforts, text.effort, page.effort,
           (("effort", "Effort: wheel currents and leg forces", f"{FIGURES}:fig_effort"),)),
    Metric("timing", "s, Hz, us", "channels, rates, sequence gaps, clock lags, the timing "
           "words (rpoemu.log.timing)", timing, Channels, text.timing, page.timing,
           (("timing", "Timing: realtime loop lateness", f"{FIGURES}:fig_timing"),)),
    Metric("events", "s", "the session's events, their first lines",
           lambda k, c: [{**e, "text": e["text"].split("\n", 1)[0]}
                         for e in k[Happenings].events],
           Happenings, text.events, page.events,
           (("events", "Events", f"{FIGURES}:fig_events"),)),
    Metric("end", "s", "the session's last status", _end, Happenings),
    Metric("docking", "m, m/s, deg, deg/s", "the verdict at first contact with the "
           "target's port (rpoemu.log.docking)", _docking, Contact, text.docking,
           page.docking),
    Metric("malformed", "", "messages the recorder or the reader could not read",
           lambda k, c: k[Channels].malformed, Channels, counted=True),
)
