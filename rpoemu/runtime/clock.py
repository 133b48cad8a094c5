"""Session clocks as integer nanoseconds. The only module (with the scheduler parts here)
allowed to read the wall clock or sleep."""

from __future__ import annotations

import ctypes
import time
from collections.abc import Iterable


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


RT_PRIORITY_MAX = 99           # sched(7): SCHED_FIFO priorities are 1 (low) to 99 (high)


def check_realtime_priority(priority: int) -> None:
    """That this process may run at SCHED_FIFO ``priority``: tried on the calling thread
    and given back at once (before anything starts).
    :raises OSError: without the right (CAP_SYS_NICE, or RLIMIT_RTPRIO >= ``priority``)"""
    import os

    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    os.sched_setscheduler(0, os.SCHED_OTHER, os.sched_param(0))


def realtime_priority(priority: int, threads: Iterable[int]) -> None:
    """SCHED_FIFO at ``priority`` for these threads of this process (native ids; threads they
    start later inherit it). Only the control loop's: a FIFO thread is never time-sliced
    against its peers, so a recorder compressing a chunk, or any thread busy at start, at
    that priority holds a core from the loop (a six-process start at SCHED_FIFO for every
    thread lost its first state for 2 s, docs/benchmarks.md).
    :raises OSError: without the right (CAP_SYS_NICE, or RLIMIT_RTPRIO >= ``priority``)"""
    import os

    param = os.sched_param(priority)
    for tid in threads:
        try:
            os.sched_setscheduler(tid, os.SCHED_FIFO, param)
        except ProcessLookupError:        # a thread that ended meanwhile
            continue


def foreign_threads() -> set[int]:
    """This process's threads that Python did not start (Zenoh's runtime: the callbacks a
    controller computes in, the links' I/O)."""
    import os
    import threading

    python = {t.native_id for t in threading.enumerate()}
    return {int(t) for t in os.listdir("/proc/self/task")} - python
