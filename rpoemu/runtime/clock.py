"""Session clocks as integer nanoseconds. The only module (with the scheduler parts here)
allowed to read the wall clock or sleep."""

from __future__ import annotations

import time


def wall_ns() -> int:
    return time.time_ns()


def monotonic_ns() -> int:
    return time.monotonic_ns()


class Pacer:
    """Realtime pacing at a fixed period: ``wait(k)`` sleeps until the start of period k and
    returns how late it woke (ns); deadline misses are counted by the caller.

    It only sleeps, never spins: a spinning Python thread holds the GIL and starves the other
    nodes' threads for a whole switch interval."""

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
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
