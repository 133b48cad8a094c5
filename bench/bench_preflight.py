"""Benchmark: preflight of a one-hour trajectory sampled at 1 kHz (3.6 million samples).

Usage: .venv/bin/python bench/bench_preflight.py

Generates a V-bar approach with long holds (about an hour) with ``rpoemu gen``, then times
each preflight stage on it: read, sample + map + ruckig split, and the checks.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path

from rpoemu.rig import default_rig_path, load_rig
from rpoemu.session_config import default_session_path, load_session, with_control_rate
from rpoemu.traj.load import load_trajectory
from rpoemu.traj.preflight import check_plan, make_plan


def main() -> None:
    with tempfile.TemporaryDirectory() as d:
        oem = Path(d) / "hour.oem"
        subprocess.run([sys.executable, "-m", "rpoemu.cli", "gen", "vbar", "--start-m", "20",
                        "--holds", "15:1200,11:1200,3:900", "--out", str(oem)], check=True)
        rig = load_rig(default_rig_path())
        session = with_control_rate(load_session(default_session_path()),
                                    rig.base_controller.rate_Hz)
        t0 = time.perf_counter()
        traj = load_trajectory(oem, attitude=oem.with_suffix(".aem"))
        t1 = time.perf_counter()
        plan = make_plan(traj, session)
        t2 = time.perf_counter()
        report = check_plan(plan, rig, session)
        t3 = time.perf_counter()
    print(f"samples {report.samples}  duration {report.duration_s:.1f} s  "
          f"feasible {report.feasible}")
    print(f"read {t1 - t0:.2f} s | sample+map+split {t2 - t1:.2f} s | checks {t3 - t2:.2f} s"
          f" | total {t3 - t0:.2f} s")


if __name__ == "__main__":
    main()
