"""Start-up of the command line: wall time and peak RSS of ``rpoemu --version``, ``rpoemu
--help`` and ``rpoemu run --help`` in fresh interpreters (median of N), beside the bare
interpreter's start (``python -c pass``), the floor under them.

Usage: PYTHONPATH=<tree> .venv/bin/python bench/bench_startup.py [--n 11] (run from /tmp)
(the installed plugins count: ``run --help`` reads every backend's options)
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

from timing import calibration_line

COMMANDS = (("python -c pass", ["-c", "pass"]),
            ("rpoemu --version", ["-m", "rpoemu.cli", "--version"]),
            ("rpoemu --help", ["-m", "rpoemu.cli", "--help"]),
            ("rpoemu run --help", ["-m", "rpoemu.cli", "run", "--help"]))


def one(args: list[str]) -> tuple[float, float]:
    """Wall seconds and peak RSS (MB) of one run of ``python *args``."""
    t0 = time.perf_counter()
    p = subprocess.Popen([sys.executable, *args], stdout=subprocess.DEVNULL,
                         cwd=tempfile.gettempdir())     # -m would find a tree in the cwd first
    _, status, usage = os.wait4(p.pid, 0)
    wall_s = time.perf_counter() - t0
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise SystemExit(f"python {' '.join(args)} exited {p.returncode}")
    return wall_s, usage.ru_maxrss / 1024          # Linux: ru_maxrss in KiB


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=11, help="runs per command (median)")
    a = ap.parse_args()
    print(calibration_line(), flush=True)
    print(f"PYTHONPATH={os.environ.get('PYTHONPATH', '')}")
    for label, args in COMMANDS:
        one(args)                                   # warm: page cache, .pyc files
        runs = [one(args) for _ in range(a.n)]
        walls = [w for w, _ in runs]
        print(f"{label:<20} median {statistics.median(walls):.3f} s  "
              f"(min {min(walls):.3f}, max {max(walls):.3f}, n {a.n})  "
              f"peak RSS {max(r for _, r in runs):.0f} MB", flush=True)


if __name__ == "__main__":
    main()
