"""Run a whole emulation session in one process: every node its own thread and (by default)
its own Zenoh session, the sessions a full mesh of peers on 127.0.0.1 (no router)."""

from __future__ import annotations

import sys
from dataclasses import dataclass
from pathlib import Path

import zenoh

from rpoemu.runtime.bus import Bus, mesh_configs, zenoh_config
from rpoemu.runtime.clock import monotonic_ns, sleep_s
from rpoemu.runtime.nodes import node_class
from rpoemu.runtime.setup import NODE_NAMES, SessionSetup

DRAIN_QUIET_S = 0.3


@dataclass
class RunResult:
    state: str
    reason: str
    mcap: Path
    stats: str
    wall_s: float


def open_buses(shared: bool) -> tuple[list[Bus], list]:
    """One bus per node: own peers in a mesh, or one shared session."""
    if shared:
        s = zenoh.open(zenoh_config("peer"))
        return [Bus(s, owns_session=False) for _ in NODE_NAMES], [s]
    return [Bus.open(c) for c in mesh_configs(len(NODE_NAMES))], []


def run_embedded(setup: SessionSetup, shared_session: bool = False,
                 progress: bool = True) -> RunResult:
    buses, extra = open_buses(shared_session)
    nodes = {}
    t0 = monotonic_ns()
    try:
        for name, bus in zip(NODE_NAMES, buses, strict=True):
            nodes[name] = node_class(name)(setup, bus)
        sup = nodes["supervisor"]
        for name in NODE_NAMES[1:]:
            nodes[name].start()
        sup.start()
        if sup.arm_and_run():
            _wait(setup, sup, t0, progress)
        rec = nodes["recorder"]
        deadline = monotonic_ns() + 10e9
        while rec.quiet_for_ns() < DRAIN_QUIET_S * 1e9 and monotonic_ns() < deadline:
            sleep_s(0.05)
    finally:
        for name in reversed(NODE_NAMES):
            if name in nodes:
                nodes[name].stop()
        for name in reversed(NODE_NAMES):
            if name in nodes:
                nodes[name].join()
        if "recorder" in nodes:
            nodes["recorder"].finish()
        for bus in reversed(buses):
            bus.close()
        for s in extra:
            s.close()
    wall = (monotonic_ns() - t0) * 1e-9
    sup = nodes["supervisor"]
    return RunResult(sup.state, sup.reason, Path(setup.metadata["out"]), sup.stats, wall)


def _wait(setup: SessionSetup, sup, t0: int, progress: bool) -> None:
    """Wait for the end; a progress bar on a terminal, a line every 10 s otherwise."""
    total = setup.steps * setup.period_ns * 1e-9
    tty = sys.stderr.isatty()
    every = 0.5e9 if tty else 10e9
    last = monotonic_ns()
    while not sup.finished.wait(0.2):
        if progress and monotonic_ns() - last > every:
            last = monotonic_ns()
            sim = sup.sim_progress_ns * 1e-9
            wall = (last - t0) * 1e-9
            bar = "#" * int(30 * sim / total) if total else ""
            line = (f"[{bar:30s}] sim {sim:8.2f}/{total:.2f} s  RTF "
                    f"{sim / wall if wall else 0:5.2f}x  base error "
                    f"{sup.tracking_err_m * 1e3:7.3f} mm")
            sys.stderr.write(f"\r{line}" if tty else f"{line}\n")
            sys.stderr.flush()
    if progress and tty:
        sys.stderr.write("\n")
