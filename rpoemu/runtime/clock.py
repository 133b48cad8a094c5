"""Session clocks as integer nanoseconds. The only module (with the scheduler parts here)
allowed to read the wall clock or sleep."""

from __future__ import annotations

import ctypes
import time


def wall_ns() -> int:
    return time.time_ns()


def monotonic_ns() -> int:
    return time.monotonic_ns()


PR_SET_TIMERSLACK, PR_GET_TIMERSLACK = 29, 30      # linux/prctl.h
TIMER_SLACK_NS = 1_000


def tighten_timer_slack(slack_ns: int = TIMER_SLACK_NS) -> int | None:
    """Let the calling thread's sleeps end within ``slack_ns`` (Linux ``prctl``; the default
    is 50 us, which was the whole of the realtime loop's median lateness: 54 us -> 4 us,
    docs/benchmarks.md). Returns the slack now in force, or None where there is no prctl."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        libc.prctl(PR_SET_TIMERSLACK, slack_ns, 0, 0, 0)
        return libc.prctl(PR_GET_TIMERSLACK, 0, 0, 0, 0)
    except (OSError, AttributeError):
        return None


class Pacer:
    """Realtime pacing at a fixed period: ``wait(k)`` sleeps until the start of period k and
    returns how late it woke (ns); deadline misses are counted by the caller. Build it in the
    thread it paces: it tightens that thread's timer slack.

    It only sleeps, never spins: a spinning Python thread holds the GIL and starves the other
    nodes' threads for a whole switch interval."""

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self.timer_slack_ns = tighten_timer_slack()
        self.t0 = time.monotonic_ns()

    def wait(self, k: int) -> int:
        target = self.t0 + k * self.period_ns
        while True:
            ahead = target - time.monotonic_ns()
            if ahead <= 0:
                return -ahead
            time.sleep(ahead * 1e-9)


def sleep_s(seconds: float) -> None:
    time.sleep(seconds)
