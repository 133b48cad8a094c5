"""The memory costs rpoemu/traj/memory.py bounds a trajectory by, measured: the readers' peak
per line (files of ``--lines`` samples in CSV, OEM and AEM) and the plan's peak per sample
(make_plan + check_plan with the example rig and session at 1 kHz), both by tracemalloc
(numpy's arrays and Python's objects; slow under it, so the times are not the point).

Usage: .venv/bin/python bench/bench_plan_memory.py [--lines 200000]
"""

from __future__ import annotations

import argparse
import tempfile
import tracemalloc
from pathlib import Path

import numpy as np

from rpoemu.rig import default_rig_path, load_rig
from rpoemu.session_config import default_session_path, load_session, with_control_rate
from rpoemu.traj import memory
from rpoemu.traj.formats import read_file
from rpoemu.traj.load import load_trajectory
from rpoemu.traj.preflight import check_plan, make_plan
from rpoemu.traj.writers import write_aem, write_csv, write_oem

REPO = Path(__file__).resolve().parents[1]


def peak(fn) -> int:
    tracemalloc.start()
    fn()
    out = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lines", type=int, default=200_000)
    a = ap.parse_args()
    if not 1000 <= a.lines <= 10_000_000:
        ap.error("--lines: in [1000, 10000000]")
    read_file(REPO / "examples" / "flyaround.csv")           # the modules imported first
    with tempfile.TemporaryDirectory() as d:
        t = np.arange(a.lines) * 0.5
        r = np.column_stack([np.zeros_like(t), -20 + 1e-4 * t, np.zeros_like(t)])
        v = np.tile([0.0, 1e-4, 0.0], (t.size, 1))
        q = np.tile([1.0, 0.0, 0.0, 0.0], (t.size, 1))
        files = (Path(d) / "a.csv", Path(d) / "a.oem", Path(d) / "a.aem")
        write_csv(files[0], t, r, v, q, ["drift"])
        write_oem(files[1], 1_767_225_600 * 10**9, t, r, v, ["drift"])
        write_aem(files[2], 1_767_225_600 * 10**9, t, q)
        for f in files:
            lines, p = memory.count_lines(f), peak(lambda f=f: read_file(f))
            print(f"read {f.suffix}: {lines} lines, peak {p / lines:.0f} B a line (the bound: "
                  f"{memory.READ_BYTES_PER_LINE})")
    rig = load_rig(default_rig_path())
    session = with_control_rate(load_session(default_session_path()), 1000.0)
    ex = REPO / "examples"
    for traj_file, att in ((ex / "vbar_demo.oem", ex / "vbar_demo.aem"),
                           (ex / "flyaround.csv", None)):
        traj = load_trajectory(traj_file, attitude=att)
        box = {}

        def plan(traj=traj, box=box) -> None:
            box["plan"] = make_plan(traj, session)
            check_plan(box["plan"], rig, session)

        p = peak(plan)
        n = box["plan"].base.t_s.size
        print(f"plan of {traj_file.name}: {n} samples, peak {p / n:.0f} B a sample (the "
              f"bound: {memory.PLAN_BYTES_PER_SAMPLE})")


if __name__ == "__main__":
    main()
