"""Benchmark the log analysis: ``rpoemu analyze LOG --json`` as a whole command (process
start-up included) against iterating the same file's raw records with the ``mcap``
package, in one run (the ratio is what compares across machines), and the command's peak
memory (RSS).

Usage: .venv/bin/python bench/bench_analyze.py [LOG ...] [--repeat 3]
(default LOG: out/demo/session.mcap, written by ``make demo``)
"""

from __future__ import annotations

import argparse
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path

from timing import calibration_line

REPO = Path(__file__).resolve().parent.parent


def mcap_records_s(path: Path) -> float:
    """Iterating every record with mcap's StreamReader (no decoding), in this process."""
    from mcap.stream_reader import StreamReader

    t0 = time.perf_counter()
    with path.open("rb") as f:
        for _ in StreamReader(f).records:
            pass
    return time.perf_counter() - t0


def command_s(*args: str) -> tuple[float, float]:
    """Wall seconds and the child's peak RSS (MB) of one rpoemu command."""
    before = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-m", "rpoemu.cli", *args], check=False,
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, cwd=REPO)
    wall = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss
    return wall, max(rss, before) / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="*", type=Path, default=[REPO / "out/demo/session.mcap"])
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args()
    print(calibration_line(), flush=True)
    for log in a.logs:
        size_mb = log.stat().st_size / 1e6
        raw = [mcap_records_s(log) for _ in range(a.repeat)]
        runs = [command_s("analyze", str(log), "--json") for _ in range(a.repeat)]
        version = command_s("--version")[0]
        walls = [w for w, _ in runs]
        print(f"{log} ({size_mb:.1f} MB): mcap raw records {statistics.median(raw):.2f} s "
              f"({min(raw):.2f}-{max(raw):.2f}); rpoemu analyze --json "
              f"{statistics.median(walls):.2f} s ({min(walls):.2f}-{max(walls):.2f}), "
              f"peak RSS {max(r for _, r in runs):.0f} MB; ratio "
              f"{statistics.median(raw) / statistics.median(walls):.2f}x; "
              f"rpoemu --version {version:.2f} s", flush=True)
    print(calibration_line())


if __name__ == "__main__":
    main()
