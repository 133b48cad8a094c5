"""The summary ``rpoemu run`` prints after a session: the few numbers of its log's analysis
(:mod:`rpoemu.log.metrics`, one batched pass) that say how well it tracked, its counts, its
events and how the backend ended."""

from __future__ import annotations

from collections import Counter
from pathlib import Path

from rpoemu.errors import InputError, RecordingError
from rpoemu.viz.recording import TOPICS

VIEWERS = frozenset(TOPICS.values())


def summarize(path: str | Path) -> dict:
    """Tracking errors (state against reference at equal stamps, every matched state: the
    base in x, y and yaw, the plate in x, y, z and yaw), counts, events, the timing words
    (:mod:`rpoemu.log.timing`) and the session time run (``session_s``, the last state's
    stamp); of a log that ends early, what it holds plus ``log_truncated``."""
    from rpoemu.log.metrics import FIELDS, Analysis
    from rpoemu.log.model import Log
    from rpoemu.log.timing import timing_counts

    try:
        log = Log(path)
    except InputError as err:              # the recorder died before writing its magic
        return {"messages": 0, "messages_by_type": {}, "session_s": 0.0, "malformed": 0,
                "events": [], "log_truncated": f"the log is truncated: {err}"}
    a = Analysis(log, figures=False)
    lost = ""
    try:
        for batch, cols in log.batches(FIELDS):
            a.feed(batch, cols)
    except RecordingError as err:          # what is there still counts; say it ends early
        lost = str(err)
    lost = f"the log is truncated: {lost or log.truncated}" if lost or log.truncated else \
        "; ".join(f"the log is damaged at byte {d['offset']}: {d['why']}"
                  for d in log.damaged_chunks + log.damaged_records)
    counts: Counter = Counter()
    for topic, c in a.channels.items():
        counts[c["schema"] or topic] += c["count"]
    events = a.ordered_events()
    backend = a.backend_stats()
    last_state_ns = max((c["last_ns"] for c in a.channels.values()
                         if c["schema"] in ("rpoemu.BaseState", "rpoemu.PlatformState")),
                        default=0)
    return {"messages": sum(counts.values()), "messages_by_type": dict(counts),
            "session_s": last_state_ns * 1e-9, "malformed": a.malformed,
            "events": [{"node": e["node"], "kind": e["kind"], "text": e["text"]}
                       for e in events],
            **backend, **timing_counts(backend, events),
            **({"log_truncated": lost} if lost else {}),
            **_tracking("base", a.base.report({"position_m": (0, 1)}), "yaw_rad"),
            **_tracking("stewart", a.plate.report({"position_m": (0, 1, 2)}), "yaw_rad")}


def _tracking(part: str, r: dict, yaw: str) -> dict:
    if not r["samples"]:
        return {}
    return {f"{part}_pos_err_rms_m": r["position_m"]["rms"],
            f"{part}_pos_err_max_m": r["position_m"]["max"],
            f"{part}_yaw_err_max_rad": r[yaw]["max"], f"{part}_samples": r["samples"]}
