"""Benchmark the CAN backend: 12 simulated drives on two virtual buses, moved by the plant.

Measures (one process; threads told apart by /proc/self/task CPU times):
- lockstep: cycles per second of ``CanBackend.step`` (the highest lockstep rate);
- master CPU per cycle and per frame: the stepping thread plus the masters' notifier threads;
  the drives' and plant's threads are counted apart;
- realtime at 500 Hz: the same loop paced by the wall clock; master CPU as a fraction of one
  core, lateness p50/p99/max, cycles later than one period;
- full sessions (``rpoemu run``), --backend can vs --backend sim, lockstep RTF.

Usage: .venv/bin/python bench/bench_can.py [--cycles 5000] [--realtime-s 10] [--session-s 10]
       [--session-runs 2]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np
from timing import calibration_line

from rpoemu.drivers.can_backend import CanBackend
from rpoemu.runtime.clock import Pacer
from rpoemu.runtime.run import build_setup
from rpoemu.signals import LegCommand, LegMode, WheelCommand, WheelMode

REPO = Path(__file__).resolve().parent.parent
TICK = os.sysconf("SC_CLK_TCK")


def thread_cpu_s() -> dict[int, float]:
    out = {}
    for tid in os.listdir("/proc/self/task"):
        try:
            f = open(f"/proc/self/task/{tid}/stat").read().rsplit(")", 1)[1].split()
        except OSError:
            continue
        out[int(tid)] = (int(f[11]) + int(f[12])) / TICK
    return out


def master_tids(be: CanBackend) -> set[int]:
    tids = {threading.get_native_id()}
    for m in be.masters.values():
        tids |= {t.native_id for t in m.network.notifier._readers
                 if isinstance(t, threading.Thread)}
    return tids


def make_backend(tmp: Path, raw_log: bool = False) -> tuple[CanBackend, object]:
    ns = argparse.Namespace(
        rig=str(REPO / "examples/rig.toml"), session=str(REPO / "examples/session_can.toml"),
        trajectory=str(REPO / "examples/flyaround.csv"), attitude=None, target=None,
        format=None, duration=1.0, out=str(tmp / "b.mcap"), realtime=False, backend="can",
        plant_rate=None)
    setup, _ = build_setup(ns)
    if not raw_log:                                          # measured apart, below
        setup.backend_options["raw_log_prefix"] = None
    return CanBackend.from_setup(setup), setup


def loop(be: CanBackend, cycles: int, pacer: Pacer | None) -> dict:
    wheel = WheelCommand(WheelMode.VOLTAGE, np.full(6, 0.5))
    leg = LegCommand(LegMode.LOCKED, np.zeros(6))            # on brakes; frames are the same
    be.step(wheel, leg)
    tids = master_tids(be)
    c0, w0 = thread_cpu_s(), time.perf_counter()
    late = []
    for k in range(cycles):
        if pacer is not None:
            late.append(pacer.wait(k + 1))
        be.step(wheel, leg)
    wall = time.perf_counter() - w0
    c1 = thread_cpu_s()
    master = sum(c1.get(t, 0) - c0.get(t, 0) for t in tids)
    total = sum(c1[t] - c0.get(t, 0) for t in c1)
    out = {"cycles_per_s": cycles / wall, "master_cpu_us_per_cycle": master / cycles * 1e6,
           "other_cpu_us_per_cycle": (total - master) / cycles * 1e6,
           "master_core_fraction": master / wall}
    if late:
        lat = np.array(late) / 1e3
        out.update(late_p50_us=float(np.percentile(lat, 50)),
                   late_p99_us=float(np.percentile(lat, 99)), late_max_us=float(lat.max()),
                   over_one_period=int((lat > 2000).sum()))
    return out


def session_rtf(tmp: Path, backend: str, duration: float) -> float:
    import json

    out = tmp / f"{backend}.mcap"
    env = dict(os.environ, RPOEMU_RUN_DIR=str(tmp / "run"))    # not another agent's rig lock
    r = subprocess.run([sys.executable, "-m", "rpoemu.cli", "run",
                        str(REPO / "examples/flyaround.csv"), "--session",
                        str(REPO / "examples/session_can.toml"), "--backend", backend,
                        "--duration", str(duration), "--out", str(out), "--json"],
                       capture_output=True, text=True, check=True, env=env)
    s = json.loads(r.stdout[r.stdout.index("{"):])
    return duration / s["loop_wall_s"]


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=5000)
    ap.add_argument("--realtime-s", type=float, default=10.0)
    ap.add_argument("--session-s", type=float, default=10.0)
    ap.add_argument("--session-runs", type=int, default=2)
    a = ap.parse_args()
    print(calibration_line(), f"; load average {os.getloadavg()[0]:.2f} on "
          f"{os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        be, setup = make_backend(tmp)
        with be:
            be.start(*setup.initial_state())
            ls = loop(be, a.cycles, None)
            frames = 2 * (6 + 1 + 6)                      # per bus: RPDOs, SYNC, TPDOs
            print(f"lockstep, 12 drives on 2 buses: {ls['cycles_per_s']:.0f} cycles/s "
                  f"(RTF {ls['cycles_per_s'] / 500:.2f}x at 500 Hz)")
            print(f"  master CPU {ls['master_cpu_us_per_cycle']:.0f} us/cycle = "
                  f"{ls['master_cpu_us_per_cycle'] / frames:.1f} us/frame ({frames} frames); "
                  f"drives + plant {ls['other_cpu_us_per_cycle']:.0f} us/cycle")
            n = round(a.realtime_s * 500)
            rt = loop(be, n, Pacer(2_000_000))
            print(f"realtime 500 Hz, {n} cycles: master {rt['master_core_fraction']:.1%} of a "
                  f"core ({rt['master_cpu_us_per_cycle']:.0f} us/cycle); lateness p50 "
                  f"{rt['late_p50_us']:.0f} us, p99 {rt['late_p99_us']:.0f} us, max "
                  f"{rt['late_max_us']:.0f} us; {rt['over_one_period']} cycles > 2 ms late")
        be, setup = make_backend(tmp, raw_log=True)
        with be:
            be.start(*setup.initial_state())
            lr = loop(be, a.cycles, None)
        print(f"lockstep with the raw-frame log on: {lr['cycles_per_s']:.0f} cycles/s, master "
              f"CPU {lr['master_cpu_us_per_cycle']:.0f} us/cycle")
        for k in range(a.session_runs):                   # alternated: the same host load
            can_rtf = session_rtf(tmp, "can", a.session_s)
            sim_rtf = session_rtf(tmp, "sim", a.session_s)
            print(f"full session {k + 1}, loop RTF (lockstep, {a.session_s:g} s at 500 Hz): "
                  f"can {can_rtf:.2f}x, sim {sim_rtf:.2f}x (ratio can/sim {can_rtf / sim_rtf:.2f})"
                  f"; load average {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
