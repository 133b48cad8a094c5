"""The summary's timing words agree with each other and with what happened (README "Timing
words"): a session a watchdog faulted never says "deadline misses 0", and a loop that
overran is never "0 misses" either. Real sessions, faults injected as the campaign does."""

from __future__ import annotations

import json
import time

import pytest

from rpoemu.runtime.mcap_log import read_log
from rpoemu.runtime.nodes.backend import BackendNode
from rpoemu.runtime.run import print_summary, session_summary
from tests.faults import campaign
from tests.runtime.test_session import _run_with, _StalledBackend


def _watchdog_events(path) -> list[tuple[str, str]]:
    """The watchdog events, read from the log record by record (not through the summary)."""
    return [(m.node, m.kind) for _, s, _, _, m in read_log(path)
            if s == "rpoemu.SessionEvent" and m.kind in ("command_watchdog", "state_watchdog")]


def _printed(summary: dict, capsys) -> dict[str, str]:
    capsys.readouterr()
    print_summary(summary)
    rows = {}
    for line in capsys.readouterr().out.splitlines():
        label, _, value = line.strip().partition("  ")
        rows[label] = value.strip()
    return rows


@pytest.mark.timeout(120)
def test_a_state_watchdog_fault_counts_as_a_deadline_miss(make_setup, capsys, tmp_path):
    """The backend stalls 3 s at 0.3 s (the campaign's "stale state"): the controllers' state
    watchdogs fault the session; the backend then brakes and reports its counts (lockstep:
    no period late). The trips are the deadline misses, in the summary, its print and
    analyze's timing, and a requirement of none fails."""
    # liveness 0.75 s: the state watchdog (1.5 s) comes before the supervisor's beat deadline
    # (2 s), which would name the silent backend instead
    setup, r = campaign.embedded(make_setup, "stall", {"backend": campaign.StallingBackend},
                                 duration=3.0, liveness_s=0.75)
    assert r.state == "faulted" and "state_watchdog" in r.reason, r.reason
    trips = _watchdog_events(r.mcap)
    assert trips and {kind for _, kind in trips} == {"state_watchdog"}
    s = session_summary(r)
    assert s["timing_complete"] and s["missed_command_periods"] == 0 and s["overruns"] == 0
    assert s["watchdog_trips"] == len(trips)
    assert s["deadline_misses"] == len(trips) > 0
    shown = _printed(s, capsys)
    assert shown["deadline misses"] == str(len(trips))
    assert shown["watchdog trips"] == str(len(trips))
    from rpoemu.cli import main

    main(["analyze", str(r.mcap), "--json"])
    timing = json.loads(capsys.readouterr().out)["timing"]
    assert (timing["deadline_misses"], timing["watchdog_trips"]) == (len(trips), len(trips))
    req = tmp_path / "none.toml"
    req.write_text('[[require]]\nmetric = "timing.deadline_misses"\nmax = 0\n')
    assert main(["analyze", str(r.mcap), "--require", str(req), "--json"]) == 1
    rows = json.loads(capsys.readouterr().out)["requirements"]["rows"]
    assert [row["met"] for row in rows] == [False]


@pytest.mark.timeout(120)
def test_a_backend_hung_until_the_end_is_counted_too(make_setup, capsys):
    """The backend hangs for good at 0.3 s (the teardown frees it): the controllers' state
    watchdogs trip and the summary counts them, whatever the backend's own counts say."""
    setup = make_setup(duration=3.0)
    setup.liveness_s, setup.end_timeout_s = 0.75, 2.0      # the state watchdog first (1.5 s)
    r = _run_with(setup, {"backend": _StalledBackend})
    assert r.state == "faulted"
    trips = _watchdog_events(r.mcap)
    assert trips
    s = session_summary(r)
    assert s["watchdog_trips"] == len(trips)
    assert s["deadline_misses"] == s.get("late_periods", 0) + len(trips) > 0
    assert _printed(s, capsys)["deadline misses"].split()[0] == str(s["deadline_misses"])


def test_without_the_backend_s_counts_the_periods_are_unknown_not_zero(capsys):
    """No counts came (a backend that never ended, a log cut before its end): the deadline
    misses are at least the watchdog trips, and no period count is printed."""
    from rpoemu.log.timing import timing_counts

    events = [{"node": "stewart_controller", "kind": "state_watchdog", "text": "no state"},
              {"node": "backend", "kind": "notice", "text": "x"}]
    t = timing_counts({}, events)
    assert t == {"watchdog_trips": 1, "timing_complete": False, "deadline_misses": 1}
    shown = _printed({"state": "faulted", "reason": "r", "exit": 1, **t}, capsys)
    assert shown["deadline misses"] == "1 at least (the backend reported no counts: the " \
                                       "watchdog trips alone)"
    assert "missed command periods" not in shown and "loop overruns (> 1 period late)" \
        not in shown
    # an older log's counts (deadline misses were the missed command periods): at least the
    # larger of its two counts, plus the trips
    old = {"steps": 10, "missed_command_periods": 2, "deadline_misses": 2, "overruns": 5}
    assert timing_counts(old, events)["deadline_misses"] == 5 + 1


class _HiccupBackend(BackendNode):
    """Stalls 4 ms (four periods at 1 kHz) every 200 periods: the realtime loop wakes late."""

    def publish(self, k, s):
        if k and k % 200 == 0:
            time.sleep(0.004)
        super().publish(k, s)


@pytest.mark.timeout(120)
def test_overruns_are_deadline_misses(make_setup, capsys):
    """Realtime with a loop that stalls: each overrun is a late period, so the deadline
    misses are at least the overruns; the overruns are what the lateness histogram holds
    beyond one period (a second count of the same wake-ups)."""
    setup = make_setup(duration=2.0, realtime=True)
    r = _run_with(setup, {"backend": _HiccupBackend})
    assert r.state == "done", r.reason
    s = session_summary(r)
    stalls = setup.steps // 200
    assert s["overruns"] >= stalls > 0
    hist = s["lateness_hist_us"]
    beyond = sum(c for edge, c in zip(hist["edges"], hist["counts"], strict=False)
                 if edge >= setup.period_ns / 1000)
    beyond += hist["counts"][-1] if len(hist["counts"]) > len(hist["edges"]) else 0
    assert s["overruns"] == beyond
    assert s["late_periods"] >= max(s["overruns"], s["missed_command_periods"])
    assert s["late_periods"] <= s["overruns"] + s["missed_command_periods"]
    assert s["deadline_misses"] == s["late_periods"] + s["watchdog_trips"] >= s["overruns"]
    shown = _printed(s, capsys)
    assert int(shown["deadline misses"]) >= int(shown["loop overruns (> 1 period late)"]) > 0
