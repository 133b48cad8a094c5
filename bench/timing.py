"""Timing helpers shared by the benchmarks (wall clock, medians of blocks), and the
calibration figure every benchmark prints beside its results: a fixed pure-Python workload,
so that results from machines that differ (these VMs: up to 3x) can be put side by side.
Compare ratios measured in one run; scale absolute figures by the calibration."""

from __future__ import annotations

import statistics
import time


def per_step_us(fn, steps: int, repeat: int) -> float:
    """Median over ``repeat`` blocks of the mean time of one ``fn()`` call, in microseconds."""
    fn()
    blocks = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(steps):
            fn()
        blocks.append((time.perf_counter() - t0) / steps * 1e6)
    return statistics.median(blocks)


LOOP_N = 10_000_000


def python_loop_s(repeat: int = 3) -> float:
    """The best of ``repeat`` runs of ``for i in range(10_000_000): s += i``."""
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        s = 0
        for i in range(LOOP_N):
            s += i
        best = min(best, time.perf_counter() - t0)
    return best


def calibration_line() -> str:
    return f"calibration: pure-Python loop of {LOOP_N:,} additions {python_loop_s():.2f} s"
