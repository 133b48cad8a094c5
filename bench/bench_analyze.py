"""Benchmark the log analysis: ``rpoemu analyze LOG --json`` and ``rpoemu export LOG``
(Parquet) as whole commands (process start-up included) against iterating the same file's
raw records with the ``mcap`` package, in one run, the two alternated (the ratio is what
compares across machines), and each command's peak memory (RSS).

Usage: .venv/bin/python bench/bench_analyze.py [LOG ...] [--repeat 3] [--no-export]
(default LOG: out/demo/session.mcap, written by ``make demo``)
"""

from __future__ import annotations

import argparse
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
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


CHILD_ENV = {k: v for k, v in os.environ.items() if k != "PYTHONDONTWRITEBYTECODE"}
"""The commands run as on a user's machine: Python caches the modules' bytecode (a sandbox
that sets PYTHONDONTWRITEBYTECODE compiles every rpoemu module on every start, 0.05 s)."""


def command_s(*args: str) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of one rpoemu command (GNU time's, per child)."""
    with tempfile.NamedTemporaryFile("r", suffix=".rss") as rss:
        t0 = time.perf_counter()
        subprocess.run(["/usr/bin/time", "-f", "%M", "-o", rss.name, sys.executable, "-m",
                        "rpoemu.cli", *args], check=False, stdout=subprocess.DEVNULL,
                       stderr=subprocess.DEVNULL, cwd=REPO, env=CHILD_ENV)
        wall = time.perf_counter() - t0
        return wall, int(rss.read().split()[-1]) / 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("logs", nargs="*", type=Path, default=[REPO / "out/demo/session.mcap"])
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--no-export", action="store_true", help="analyze only")
    a = ap.parse_args()
    print(calibration_line(), flush=True)
    for log in a.logs:
        size_mb = log.stat().st_size / 1e6
        command_s("analyze", str(log), "--json")         # warm-up: the bytecode cache
        raw, runs = [], []
        for _ in range(a.repeat):                         # alternated: the same load on both
            raw.append(mcap_records_s(log))
            runs.append(command_s("analyze", str(log), "--json"))
        version = command_s("--version")[0]
        walls = [w for w, _ in runs]
        print(f"{log} ({size_mb:.1f} MB): mcap raw records {statistics.median(raw):.2f} s "
              f"({min(raw):.2f}-{max(raw):.2f}); rpoemu analyze --json "
              f"{statistics.median(walls):.2f} s ({min(walls):.2f}-{max(walls):.2f}), "
              f"peak RSS {max(r for _, r in runs):.0f} MB; ratio "
              f"{statistics.median(raw) / statistics.median(walls):.2f}x; "
              f"rpoemu --version {version:.2f} s", flush=True)
        if not a.no_export:
            out = Path(tempfile.mkdtemp(prefix="rpoemu-export-"))
            try:
                ex = [command_s("export", str(log), "-o", str(out)) for _ in range(a.repeat)]
            finally:
                shutil.rmtree(out, ignore_errors=True)
            wx = [w for w, _ in ex]
            print(f"  rpoemu export (parquet) {statistics.median(wx):.2f} s ({min(wx):.2f}-"
                  f"{max(wx):.2f}), peak RSS {max(r for _, r in ex):.0f} MB; ratio "
                  f"{statistics.median(raw) / statistics.median(wx):.2f}x", flush=True)
    print(calibration_line())


if __name__ == "__main__":
    main()
