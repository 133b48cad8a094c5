"""Where a lockstep session's time goes: CPU per control period by thread (from
/proc/self/task), and the lockstep RTF under several GIL switch intervals (same process).

Usage: .venv/bin/python bench/bench_session_profile.py [--duration 10]
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

from rpoemu.runtime.analysis import summarize
from rpoemu.runtime.run import build_setup
from rpoemu.runtime.session import run_embedded

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_session import args_for  # noqa: E402

TICK = os.sysconf("SC_CLK_TCK")


def thread_cpu() -> dict[int, tuple[str, float]]:
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            s = open(f"/proc/self/task/{tid}/stat").read()
        except OSError:
            continue
        f = s.rsplit(")", 1)[1].split()
        out[int(tid)] = (s[s.index("(") + 1:s.rindex(")")], (int(f[11]) + int(f[12])) / TICK)
    return out


def profile(tmp: Path, duration: float) -> None:
    setup, _ = build_setup(args_for(tmp / "p.mcap", duration))
    last: dict[int, tuple[str, float]] = {}
    done = threading.Event()

    def sample() -> None:                     # node threads are gone by the end: sample live
        while not done.is_set():
            last.update(thread_cpu())
            time.sleep(0.2)

    c0 = thread_cpu()
    threading.Thread(target=sample, daemon=True).start()
    run_embedded(setup, progress=False)
    done.set()
    by_name: dict[str, float] = {}
    for tid, (name, c) in last.items():
        by_name[name] = by_name.get(name, 0.0) + c - c0.get(tid, (name, 0.0))[1]
    print(f"CPU per 1 kHz period by thread ({setup.steps} periods):")
    for name, c in sorted(by_name.items(), key=lambda x: -x[1])[:8]:
        print(f"  {name:20s} {c / setup.steps * 1e6:7.1f} us")


def switch_intervals(tmp: Path, duration: float) -> None:
    for si in (0.005, 0.0005, 0.0001):
        sys.setswitchinterval(si)
        setup, _ = build_setup(args_for(tmp / f"s{si}.mcap", duration))
        r = run_embedded(setup, progress=False)
        print(f"switch interval {si * 1e3:g} ms: RTF "
              f"{duration / summarize(r.mcap)['loop_wall_s']:.2f}x")
    sys.setswitchinterval(0.005)


def main() -> None:
    import tempfile

    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=10.0)
    a = ap.parse_args()
    with tempfile.TemporaryDirectory() as d:
        profile(Path(d), a.duration)
        switch_intervals(Path(d), a.duration)


if __name__ == "__main__":
    main()
