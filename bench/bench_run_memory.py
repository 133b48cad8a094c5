"""Peak memory (RSS) of ``rpoemu run`` during its session and during the summary it prints
after: a generated fly-around of ``--duration-s`` session seconds, run in this process with
the RSS sampled every 0.2 s from /proc/self/status.

Usage: .venv/bin/python bench/bench_run_memory.py [--duration-s 600]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import threading
import time
from pathlib import Path

from timing import calibration_line


def rss_mb() -> int:
    with open("/proc/self/status") as f:
        return int(f.read().split("VmRSS:")[1].split()[0]) // 1024


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=600.0)
    a = ap.parse_args()
    if not 0 < a.duration_s <= 7200:
        ap.error("--duration-s: in (0, 7200]")
    import rpoemu.runtime.run as run
    from rpoemu.cli import main as rpoemu

    print(calibration_line(), flush=True)
    peak, done = [0], threading.Event()

    def sample() -> None:
        while not done.wait(0.2):
            peak[0] = max(peak[0], rss_mb())

    threading.Thread(target=sample, daemon=True).start()
    summary = run.session_summary
    seen: dict[str, float] = {}

    def measured(result):
        seen.update(session_peak=max(peak[0], rss_mb()), at_summary=rss_mb(),
                    t=time.perf_counter())
        peak[0] = 0
        out = summary(result)
        seen.update(summary_peak=max(peak[0], rss_mb()), summary_s=time.perf_counter() - seen["t"])
        return out

    run.session_summary = measured
    with tempfile.TemporaryDirectory(prefix="rpoemu-mem-") as tmp:
        d = Path(tmp)
        if rpoemu(["gen", "flyaround", "--duration-s", str(a.duration_s), "--out",
                   str(d / "fly.oem"), "--attitude-out", str(d / "fly.aem")]):
            sys.exit("gen failed")
        t0 = time.perf_counter()
        code = rpoemu(["run", str(d / "fly.oem"), "--attitude", str(d / "fly.aem"), "--out",
                       str(d / "run.mcap"), "--no-progress"])
        wall = time.perf_counter() - t0
    done.set()
    print(f"{a.duration_s:g} s session: exit {code}, {wall:.1f} s wall; peak RSS "
          f"{seen['session_peak']} MB during the session, {seen['at_summary']} MB when the "
          f"summary began, {seen['summary_peak']} MB during the summary "
          f"({seen['summary_s']:.1f} s)")
    print(calibration_line())


if __name__ == "__main__":
    main()
