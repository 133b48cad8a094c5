"""Where a lockstep session's time goes: CPU per control period by thread (from
/proc/self/task, named by ``threading.enumerate()``), optionally with the plant replaced by a
no-op (what the messaging and node glue cost alone), and the lockstep RTF under several GIL
switch intervals (same process).

Usage: .venv/bin/python bench/bench_session_profile.py [--duration 20] [--no-plant]
       [--switch-intervals]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import threading
import time
from pathlib import Path

from rpoemu.runtime.analysis import summarize
from rpoemu.runtime.run import build_setup
from rpoemu.runtime.session import run_embedded

sys.path.insert(0, str(Path(__file__).resolve().parent))
from bench_session import args_for  # noqa: E402

TICK = os.sysconf("SC_CLK_TCK")


def thread_cpu_s() -> dict[int, float]:
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            stat = open(f"/proc/self/task/{tid}/stat").read()
        except OSError:
            continue
        f = stat.rsplit(")", 1)[1].split()
        out[int(tid)] = (int(f[11]) + int(f[12])) / TICK
    return out


def profile(tmp: Path, duration: float) -> None:
    setup, _ = build_setup(args_for(tmp / "p.mcap", duration))
    first: dict[int, float] = {}
    last: dict[int, float] = {}
    names: dict[int, str] = {}
    done = threading.Event()

    def sample() -> None:                     # node threads are gone by the end: sample live
        while not done.is_set():
            cpu = thread_cpu_s()
            for t in threading.enumerate():
                if t.native_id:
                    names[t.native_id] = t.name
            for tid, c in cpu.items():
                first.setdefault(tid, c)
            last.update(cpu)
            time.sleep(0.1)

    threading.Thread(target=sample, daemon=True, name="sampler").start()
    time.sleep(0.3)
    r = run_embedded(setup, progress=False)
    done.set()
    wall = summarize(r.mcap)["loop_wall_s"]
    print(f"lockstep RTF {duration / wall:.2f}x, {wall / setup.steps * 1e6:.1f} us per period; "
          f"CPU per period by thread:")
    by_name: dict[str, float] = {}
    for tid, c in last.items():
        name = names.get(tid, "(not a Python thread)")
        by_name[name] = by_name.get(name, 0.0) + c - first[tid]
    for name, c in sorted(by_name.items(), key=lambda x: -x[1]):
        if c > 0:
            print(f"  {name:24s} {c / setup.steps * 1e6:7.1f} us")
    print(f"  {'total':24s} {sum(by_name.values()) / setup.steps * 1e6:7.1f} us")


def switch_intervals(tmp: Path, duration: float) -> None:
    for si in (0.005, 0.0005, 0.0001):
        sys.setswitchinterval(si)
        setup, _ = build_setup(args_for(tmp / f"s{si}.mcap", duration))
        r = run_embedded(setup, progress=False)
        print(f"switch interval {si * 1e3:g} ms: RTF "
              f"{duration / summarize(r.mcap)['loop_wall_s']:.2f}x")
    sys.setswitchinterval(0.005)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--no-plant", action="store_true",
                    help="the plant returns its sample without integrating")
    ap.add_argument("--switch-intervals", action="store_true")
    a = ap.parse_args()
    if a.no_plant:
        from rpoemu.plant_sim.coupled_plant import CoupledPlant

        def step(self, *_):
            self.t_ns += self.period_ns
            return self.sample()

        CoupledPlant.step = step
    with tempfile.TemporaryDirectory() as d:
        profile(Path(d), a.duration)
        if a.switch_intervals:
            switch_intervals(Path(d), a.duration)


if __name__ == "__main__":
    main()
