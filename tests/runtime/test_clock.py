"""The realtime pacer: it paces to period boundaries and tightens its own thread's timer slack
(per thread: other threads keep theirs)."""

from __future__ import annotations

import ctypes
import threading

from rpoemu.runtime.clock import PR_GET_TIMERSLACK, TIMER_SLACK_NS, Pacer, monotonic_ns


def _slack_ns() -> int:
    return ctypes.CDLL(None).prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)


PERIOD_NS, PERIODS = 2_000_000, 100


def test_the_pacer_wakes_at_period_boundaries_with_a_tight_slack_in_its_own_thread():
    seen: dict[str, object] = {}

    def paced() -> None:
        before = _slack_ns()
        pacer = Pacer(PERIOD_NS)
        seen["slack"] = (before, pacer.timer_slack_ns, _slack_ns())
        seen["late"] = [pacer.wait(k) for k in range(1, PERIODS + 1)]
        seen["end"] = monotonic_ns() - pacer.t0

    t = threading.Thread(target=paced)
    t.start()
    t.join(10.0)
    before, reported, after = seen["slack"]
    assert before > TIMER_SLACK_NS                 # the kernel's default (50 us)
    assert reported == after == TIMER_SLACK_NS
    assert _slack_ns() == before                   # this thread untouched
    assert all(late >= 0 for late in seen["late"])
    assert seen["end"] >= PERIODS * PERIOD_NS       # never early
    # nor slow: the mean period over 200 ms is the period. A loaded host delays a wake by a
    # few ms, and a late wake does not shift the next boundary, so only the last one counts;
    # a pacer 2x slow takes >= 400 ms
    assert seen["end"] / PERIODS < 2.0 * PERIOD_NS, seen["end"] / PERIODS
    assert seen["late"][-1] <= seen["end"] - PERIODS * PERIOD_NS   # lateness as the clock saw
