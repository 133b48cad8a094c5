"""Benchmark realtime sessions across processes: for four processes (the recorder beside the
backend) and six (one node each), through a router and as a peer mesh, one realtime session
at 1 kHz each: its outcome, missed command periods, loop overruns and the loop's wake-up
lateness (p50 / p99 / max), from the backend's final statistics in the log.

Usage: .venv/bin/python bench/bench_realtime_multiprocess.py [--seconds 20]
           [--layouts 4,6] [--links router,peers] [--repeat 1] [--rt-priority N]

``--repeat``: starts per layout and link, with a line each and a count of the clean ones;
``--rt-priority``: the nodes' and the router's SCHED_FIFO priority once the session runs.
A session that faulted is reported as such, with its counts up to the fault."""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from pathlib import Path

from timing import calibration_line

from rpoemu.runtime.analysis import summarize
from rpoemu.runtime.launch import start_nodes, stop_all
from rpoemu.runtime.setup import NODE_NAMES

REPO = Path(__file__).resolve().parent.parent
LAYOUTS = {
    "4": ("supervisor,reference", "recorder,backend", "base_controller", "stewart_controller"),
    "6": NODE_NAMES,
}


def session(tmp: Path, groups, peers: bool, seconds: float, rt_priority: int | None = None
            ) -> tuple[dict, dict[str, int]]:
    """One realtime session of the fly-around's first ``seconds``; the log's summary and
    each process's exit code."""
    out = tmp / f"rt-{len(groups)}-{'peers' if peers else 'router'}.mcap"
    rt = ["--rt-priority", str(rt_priority)] if rt_priority else []

    def args_of(group: str) -> list[str]:
        return [str(REPO / "examples/flyaround.csv"), "--duration", str(seconds),
                "--realtime", *rt,
                *(["--out", str(out)] if "recorder" in group.split(",") else [])]

    procs = start_nodes(groups, args_of, peers, router_args=rt)
    try:
        codes = {g: procs[g].wait(seconds + 600) for g in groups}
    finally:
        stop_all(procs)
    return summarize(out), codes


def clean(s: dict, codes: dict[str, int]) -> str | None:
    """None for a session that ended done, every process exit 0; else what went wrong."""
    end = next((e for e in reversed(s["events"]) if e["kind"] in ("finished", "stopped")),
               None)
    faults = [e for e in s["events"] if e["kind"] not in ("finished", "notice",
                                                            "drives_stopped")]
    if end and end["kind"] == "finished" and not faults and set(codes.values()) == {0}:
        return None
    return f"{faults[0]['kind']}: {faults[0]['text']}" if faults else str(codes)


def line(what: str, s: dict, codes: dict[str, int], wall_s: float) -> str:
    steps = s.get("steps", 0)
    per = 100_000 / max(1, steps)
    problem = clean(s, codes)
    outcome = "done" if problem is None else f"NOT done ({problem})"
    if "jitter_p50_us" not in s:
        return f"{what}: {outcome}; no final statistics in the log"
    return (f"{what}: {outcome}; {steps} periods; missed command periods "
            f"{s['missed_command_periods']} ({s['missed_command_periods'] * per:.0f} per 100k); "
            f"overruns {s['overruns']} ({s['overruns'] * per:.0f} per 100k); lateness p50 / "
            f"p99 / max {s['jitter_p50_us']:.0f} / {s['jitter_p99_us']:.0f} / "
            f"{s['jitter_max_us']:.0f} us; {wall_s:.0f} s wall")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="session time per run")
    ap.add_argument("--layouts", default="4,6", help="process counts: 4, 6 or both")
    ap.add_argument("--links", default="router,peers", help="router, peers or both")
    ap.add_argument("--repeat", type=int, default=1, help="starts per layout and link")
    ap.add_argument("--rt-priority", type=int, default=None, metavar="N",
                    help="SCHED_FIFO priority of the nodes and the router")
    a = ap.parse_args()
    print(calibration_line(), f"load average {os.getloadavg()[0]:.1f};",
          f"SCHED_FIFO {a.rt_priority}" if a.rt_priority else "no realtime priority",
          flush=True)
    with tempfile.TemporaryDirectory() as d:
        for n in a.layouts.split(","):
            for link in a.links.split(","):
                how = "peer mesh" if link == "peers" else "router clients"
                what = f"realtime 1 kHz, {n} processes, {how}"
                done = missed = periods = 0
                for _ in range(a.repeat):
                    t0 = time.monotonic()
                    s, codes = session(Path(d), LAYOUTS[n], link == "peers", a.seconds,
                                       a.rt_priority)
                    print(line(what, s, codes, time.monotonic() - t0), flush=True)
                    done += clean(s, codes) is None
                    missed += s.get("missed_command_periods", 0)
                    periods += s.get("steps", 0)
                if a.repeat > 1:
                    print(f"{what}: {done} of {a.repeat} starts done; missed command periods "
                          f"{missed} of {periods} ({missed * 1e5 / max(1, periods):.0f} per "
                          "100k)", flush=True)


if __name__ == "__main__":
    main()
