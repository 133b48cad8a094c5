"""Read a session log back and measure how well the emulation tracked."""

from __future__ import annotations

import json
import math
from collections import Counter
from pathlib import Path

from rpoemu.errors import RecordingError
from rpoemu.runtime.mcap_log import read_log
from rpoemu.viz.recording import TOPICS

VIEWERS = frozenset(TOPICS.values())


class _Tracking:
    """Position and heading error of states against references at equal stamps, summed as
    the pairs complete. In file order the reference runs ahead of the states, so only a
    window of either waits here: memory stays bounded however long the session was."""

    def __init__(self, n_pos: int, i_ang: int) -> None:
        self.n_pos, self.i_ang = n_pos, i_ang
        self.waiting: tuple[dict, dict] = ({}, {})          # references, states
        self.samples, self.sum_sq, self.max_e, self.max_a = 0, 0.0, 0.0, 0.0

    def add(self, is_state: bool, stamp_ns: int, pose: list[float]) -> None:
        other = self.waiting[not is_state].pop(stamp_ns, None)
        if other is None:
            self.waiting[is_state][stamp_ns] = pose
            return
        ref, state = (other, pose) if is_state else (pose, other)
        e = math.sqrt(sum((ref[i] - state[i]) ** 2 for i in range(self.n_pos)))
        a = abs(math.remainder(ref[self.i_ang] - state[self.i_ang], math.tau))
        self.samples += 1
        self.sum_sq += e * e
        self.max_e, self.max_a = max(self.max_e, e), max(self.max_a, a)

    def report(self, part: str) -> dict:
        if not self.samples:
            return {}
        return {f"{part}_pos_err_rms_m": math.sqrt(self.sum_sq / self.samples),
                f"{part}_pos_err_max_m": self.max_e, f"{part}_yaw_err_max_rad": self.max_a,
                f"{part}_samples": self.samples}


def summarize(path: str | Path) -> dict:
    """Tracking errors (state against reference at equal stamps), counts, events and the
    session time run (``session_s``, the last state's stamp); of a log that ends early, what
    it holds plus ``log_truncated``."""
    base, plate = _Tracking(2, 2), _Tracking(3, 5)
    tracks = {"BaseReference": (base, False), "BaseState": (base, True),
              "PlatformReference": (plate, False), "PlatformState": (plate, True)}
    counts: Counter = Counter()
    timed_events, malformed, last_state_ns = [], 0, 0
    # file order: sorting every message by log time was half of the time here; only the
    # events need an order, and a stable sort by log time gives them the same one
    truncated = {}
    try:
        for topic, schema, log_time, _, msg in read_log(path, log_time_order=False):
            counts[schema or topic] += 1
            if msg is None:
                malformed += topic not in VIEWERS      # the viewers' channels are not ours
                continue
            name = schema.removeprefix("rpoemu.")
            if name in tracks:
                track, is_state = tracks[name]
                if is_state:
                    track.add(True, msg.stamp_ns, msg.pose_m_rad)
                    last_state_ns = max(last_state_ns, msg.stamp_ns)
                else:                                   # a reference window
                    for i, pose in enumerate(msg.pose_m_rad):
                        track.add(False, msg.stamp_of(i), pose)
            elif name == "SessionEvent":
                timed_events.append((log_time, msg))
    except RecordingError as err:             # what is there still counts; say it ends early
        truncated = {"log_truncated": str(err)}
    timed_events.sort(key=lambda e: e[0])
    events = [{"node": m.node, "kind": m.kind, "text": m.text} for _, m in timed_events]
    ends = [m.text for _, m in timed_events if m.kind in ("finished", "stopped")]
    stats = json.loads(ends[-1]) if ends else {}
    return {"messages": sum(counts.values()), "messages_by_type": dict(counts),
            "session_s": last_state_ns * 1e-9,
            "malformed": malformed, "events": events, **stats, **truncated,
            **base.report("base"), **plate.report("stewart")}
