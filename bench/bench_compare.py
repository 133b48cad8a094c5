"""Benchmark ``rpoemu compare A A --json`` (a log against itself: every stamp compared) as a
whole command, its wall time and peak memory (RSS), beside ``rpoemu analyze A --json`` of the
same log (compare reads it twice, side by side), in one run.

Usage: .venv/bin/python bench/bench_compare.py [LOG ...] [--repeat 3]
(default LOG: out/demo/session.mcap, written by ``make demo``; an hour-long one:
``rpoemu gen flyaround --duration-s 3600 --out fly.oem`` and ``rpoemu run fly.oem``)
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

from bench_analyze import REPO, command_s
from timing import calibration_line


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="*", type=Path, default=[REPO / "out/demo/session.mcap"])
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    print(calibration_line(), flush=True)
    for log in a.logs:
        runs = {"analyze": [], "compare": []}
        for _ in range(a.repeat):                      # alternated: the same load for both
            runs["analyze"].append(command_s("analyze", str(log), "--json"))
            runs["compare"].append(command_s("compare", str(log), str(log), "--json"))
        mb = log.stat().st_size / 1e6
        for name, got in runs.items():
            wall = statistics.median(w for w, _ in got)
            rss = max(r for _, r in got)
            print(f"{log.name} ({mb:.0f} MB): {name:8s} {wall:6.2f} s (median of {a.repeat}), "
                  f"peak RSS {rss:.0f} MB", flush=True)


if __name__ == "__main__":
    main()
