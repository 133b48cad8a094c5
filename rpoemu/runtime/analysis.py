"""Read a session log back and measure how well the emulation tracked."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import numpy as np

from rpoemu.runtime.mcap_log import read_log


def summarize(path: str | Path) -> dict:
    """Tracking errors (state against reference at equal stamps), counts and events."""
    refs = {"base": {}, "plate": {}}
    states = {"base": {}, "plate": {}}
    counts: Counter = Counter()
    timed_events, malformed = [], 0
    # file order: sorting every message by log time was half of the time here; only the
    # events need an order, and a stable sort by log time gives them the same one
    for topic, schema, log_time, _, msg in read_log(path, log_time_order=False):
        counts[schema or topic] += 1
        if msg is None:
            malformed += 1
            continue
        name = schema.removeprefix("rpoemu.")
        if name == "BaseReference":
            refs["base"][msg.stamp_ns] = msg.pose_m_rad
        elif name == "PlatformReference":
            refs["plate"][msg.stamp_ns] = msg.pose_m_rad
        elif name == "BaseState":
            states["base"][msg.stamp_ns] = msg.pose_m_rad
        elif name == "PlatformState":
            states["plate"][msg.stamp_ns] = msg.pose_m_rad
        elif name == "SessionEvent":
            timed_events.append((log_time, msg))
    timed_events.sort(key=lambda e: e[0])
    events = [{"node": m.node, "kind": m.kind, "text": m.text} for _, m in timed_events]
    ends = [m.text for _, m in timed_events if m.kind in ("finished", "stopped")]
    stats = json.loads(ends[-1]) if ends else {}
    out = {"messages": sum(counts.values()), "messages_by_type": dict(counts),
           "malformed": malformed, "events": events, **stats}
    for part, (pos, ang) in (("base", (slice(0, 2), 2)), ("stewart", (slice(0, 3), 5))):
        key = "base" if part == "base" else "plate"
        stamps = sorted(set(refs[key]) & set(states[key]))
        if not stamps:
            continue
        r = np.array([refs[key][s] for s in stamps])
        x = np.array([states[key][s] for s in stamps])
        e = np.linalg.norm(r[:, pos] - x[:, pos], axis=1)
        a = np.abs(np.angle(np.exp(1j * (r[:, ang] - x[:, ang]))))
        out[f"{part}_pos_err_rms_m"] = float(np.sqrt(np.mean(e**2)))
        out[f"{part}_pos_err_max_m"] = float(e.max())
        out[f"{part}_yaw_err_max_rad"] = float(a.max())
        out[f"{part}_samples"] = len(stamps)
    return out
