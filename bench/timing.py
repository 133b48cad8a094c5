"""Timing helper shared by the benchmarks (wall clock, medians of blocks)."""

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
