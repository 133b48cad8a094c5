"""Sweep throughput on the local Dask cluster: samples per hour at 1 and 2 workers (a spec of
the demo's approach, the given session seconds per sample), and the scaling, measured in one
run; the numba cache is warm (the sweep warms it before its cluster starts).

Usage: .venv/bin/python bench/bench_sweep.py [--samples 8] [--duration 10]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from timing import calibration_line

from rpoemu.sweep.run import run_sweep

REPO = Path(__file__).resolve().parent.parent


def spec_text(samples: int, duration: float) -> str:
    demo = (REPO / "examples" / "sweep" / "demo.toml").read_text()
    return (demo.replace('trajectory = "../vbar_demo.oem"',
                         f'trajectory = "{REPO / "examples" / "vbar_demo.oem"}"')
            .replace('attitude = "../vbar_demo.aem"',
                     f'attitude = "{REPO / "examples" / "vbar_demo.aem"}"')
            .replace("duration_s = 20.0", f"duration_s = {duration}")
            .replace("samples = 100", f"samples = {samples}"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=8)
    ap.add_argument("--duration", type=float, default=10.0, help="session seconds per sample")
    a = ap.parse_args()
    print(calibration_line(), flush=True)
    with tempfile.TemporaryDirectory() as d:
        spec = Path(d) / "spec.toml"
        spec.write_text(spec_text(a.samples, a.duration))
        rate = {}
        for workers in (1, 2):
            t0 = time.perf_counter()
            rows = run_sweep(spec, Path(d) / f"w{workers}", workers=workers, say=lambda s: None)
            wall = time.perf_counter() - t0
            assert all(r["state"] == "done" for r in rows), rows
            rate[workers] = len(rows) / wall * 3600
            print(f"{workers} worker(s): {len(rows)} samples of {a.duration:g} s in {wall:.1f} s "
                  f"(cluster start-up included): {rate[workers]:.0f} samples/hour", flush=True)
        print(f"scaling 1 -> 2 workers: {rate[2] / rate[1]:.2f}x", flush=True)


if __name__ == "__main__":
    main()
