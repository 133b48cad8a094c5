"""The timing words of a session's summary and analysis, defined once (README, "Timing
words"), from the backend's end counts and the session's events:

- ``missed_command_periods``: realtime periods the backend stepped without that period's
  commands (late or missing: the newest that came applied instead, zero torque once the
  command watchdog trips). Lockstep has none: it waits for them, up to the liveness deadline.
- ``overruns``: realtime periods whose loop woke more than one period late (the machine's
  scheduling). Lockstep has none: nothing paces it.
- ``watchdog_trips``: the watchdogs that fired, any node's: the backend's command watchdog
  (realtime: no command newer than ``watchdog_periods`` periods; lockstep: none within the
  liveness deadline) and the controllers' state watchdogs. Each ends the session.
- ``deadline_misses``: every deadline the session missed: each period with a missed command
  or an overrun (once, ``late_periods``), plus each watchdog trip. 0 means every period met
  its deadline and no watchdog fired.

When the backend did not report its counts (it never ended: a hung loop, a truncated log),
the periods are unknown: ``timing_complete`` is False and ``deadline_misses`` counts the
watchdog trips alone, a lower bound.
"""

from __future__ import annotations

WATCHDOG_EVENTS = ("command_watchdog", "state_watchdog")


def timing_counts(backend: dict, events: list[dict]) -> dict:
    """``backend``: its last ``finished``/``stopped`` event's counts ({} if none came);
    ``events``: the session's, each with a ``kind``."""
    trips = sum(e["kind"] in WATCHDOG_EVENTS for e in events)
    out = {"watchdog_trips": trips, "timing_complete": "steps" in backend}
    if not out["timing_complete"]:
        return {**out, "deadline_misses": trips}
    missed, over = backend.get("missed_command_periods", 0), backend.get("overruns", 0)
    late = backend.get("late_periods", max(missed, over))    # an older log's: at least that
    return {**out, "missed_command_periods": missed, "overruns": over, "late_periods": late,
            "deadline_misses": late + trips}
