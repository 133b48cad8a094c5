"""Two versions of rpoemu side by side, in one run: the embedded lockstep session's control
loop real-time factor, in interleaved pairs (old, new, old, new, ...), each version imported
from its own tree (the old one a ``git worktree`` of the commit to compare with).

Usage: git worktree add /tmp/old COMMIT
       .venv/bin/python bench/bench_versions.py --old /tmp/old [--pairs 3] [--duration 20]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parent.parent
ONE_RUN = r"""
import argparse, json, sys, tempfile
from pathlib import Path
from rpoemu.runtime.analysis import summarize
from rpoemu.runtime.run import build_setup
from rpoemu.runtime.session import run_embedded
repo, duration = Path(sys.argv[1]), float(sys.argv[2])
with tempfile.TemporaryDirectory() as d:
    a = argparse.Namespace(rig=str(repo / "examples/rig.toml"),
        session=str(repo / "examples/session.toml"),
        trajectory=str(repo / "examples/flyaround.csv"), attitude=None, target=None,
        format=None, duration=duration, out=str(Path(d) / "v.mcap"), realtime=False,
        backend="sim", plant_rate=None, can_fault=None, can_interface=None, arm=False,
        metrology=None)
    setup, _ = build_setup(a)
    r = run_embedded(setup, progress=False)
    print(json.dumps({"loop_rtf": duration / summarize(r.mcap)["loop_wall_s"],
                      "state": r.state}))
"""


def one(tree: Path, duration: float) -> float:
    env = {**os.environ, "PYTHONPATH": str(tree)}
    out = subprocess.run([sys.executable, "-c", ONE_RUN, str(tree), str(duration)], env=env,
                         capture_output=True, text=True, timeout=900, cwd=tree, check=True)
    got = json.loads(out.stdout.strip().splitlines()[-1])
    assert got["state"] == "done", got
    return got["loop_rtf"]


def main() -> None:
    from timing import calibration_line

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--old", type=Path, required=True, help="the old version's tree")
    ap.add_argument("--pairs", type=int, default=3)
    ap.add_argument("--duration", type=float, default=20.0)
    a = ap.parse_args()
    print(calibration_line(), flush=True)
    one(a.old, 1.0)                              # compile each tree's kernels first
    one(REPO, 1.0)
    rows = {"old": [], "new": []}
    for _ in range(a.pairs):
        rows["old"].append(one(a.old, a.duration))
        rows["new"].append(one(REPO, a.duration))
        print(f"pair: old {rows['old'][-1]:.2f}x, new {rows['new'][-1]:.2f}x", flush=True)
    for k, v in rows.items():
        print(f"{k}: median {statistics.median(v):.2f}x ({min(v):.2f}-{max(v):.2f})")
    print(f"new/old: {statistics.median(rows['new']) / statistics.median(rows['old']):.3f}")
    print(calibration_line())


if __name__ == "__main__":
    main()
