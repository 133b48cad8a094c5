"""Peak memory (VmHWM, the kernel's high-water mark of RSS) of an embedded lockstep session by
phase: after the plan and its preflight (``build_setup``), at the session's end, after the
summary. A generated fly-around of ``--duration-s`` session seconds, through the API (no host
lock: it runs beside another session of the rig). Run each length in a fresh process.

Usage: .venv/bin/python bench/bench_session_peak.py [--duration-s 600]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from timing import calibration_line


def rss_hwm_mb() -> tuple[int, int]:
    with open("/proc/self/status") as f:
        s = f.read()
    return tuple(int(s.split(k)[1].split()[0]) // 1024 for k in ("VmRSS:", "VmHWM:"))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration-s", type=float, default=600.0)
    a = ap.parse_args()
    from rpoemu.cli import main as rpoemu
    from rpoemu.runtime.request import RunRequest
    from rpoemu.runtime.run import build_setup, session_summary
    from rpoemu.runtime.session import run_embedded

    print(calibration_line(), flush=True)
    with tempfile.TemporaryDirectory(prefix="rpoemu-peak-") as tmp:
        d = Path(tmp)
        if rpoemu(["gen", "flyaround", "--duration-s", str(a.duration_s), "--out",
                   str(d / "fly.oem"), "--attitude-out", str(d / "fly.aem")]):
            raise SystemExit("gen failed")
        t0 = time.perf_counter()
        setup, _ = build_setup(RunRequest.of(d / "fly.oem", attitude=d / "fly.aem",
                                             out=d / "run.mcap"))
        print(f"plan + preflight: {setup.steps + 1} periods, RSS / peak {rss_hwm_mb()} MB "
              f"({time.perf_counter() - t0:.1f} s)", flush=True)
        result = run_embedded(setup, progress=False)
        print(f"session {result.state} ({result.wall_s:.1f} s wall): RSS / peak "
              f"{rss_hwm_mb()} MB", flush=True)
        del setup
        session_summary(result)
        print(f"summary: RSS / peak {rss_hwm_mb()} MB")
    print(calibration_line())


if __name__ == "__main__":
    main()
