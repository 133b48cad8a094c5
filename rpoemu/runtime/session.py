"""Run a whole emulation session in one process, every node in its own thread, no router.

Two ways to put the nodes on the bus (``BUS_LAYOUTS``):
- ``shared`` (the default): one Zenoh session for all nodes, sharing ``LocalRoutes``, so the
  control loop's messages are handed over, typed, inside the publisher's ``put`` (no TCP, no
  decode, no thread hand-off);
- ``mesh``: every node its own Zenoh session, a full mesh of peers on 127.0.0.1, so every
  message crosses a loopback TCP link as it would between machines (about 2x slower).
The keys, messages and bytes are the same; a test checks the logs are identical."""

from __future__ import annotations

import gc
import sys
from dataclasses import dataclass
from pathlib import Path

import zenoh

from rpoemu.runtime.bus import Bus, mesh_configs, zenoh_config
from rpoemu.runtime.clock import monotonic_ns
from rpoemu.runtime.local_routes import LocalRoutes
from rpoemu.runtime.nodes import node_class
from rpoemu.runtime.setup import BUS_LAYOUTS, NODE_NAMES, SessionSetup

DRAIN_QUIET_S = 0.3


@dataclass
class RunResult:
    state: str
    reason: str
    mcap: Path
    stats: str
    wall_s: float


def open_buses(layout: str) -> tuple[list[Bus], list]:
    """One bus per node: views of one shared session, or own peers in a mesh."""
    if layout == "shared":
        s = zenoh.open(zenoh_config("peer"))
        routes = LocalRoutes()
        return [Bus(s, owns_session=False, inline=True, local=routes) for _ in NODE_NAMES], [s]
    if layout == "mesh":
        buses: list[Bus] = []
        try:
            for cfg in mesh_configs(len(NODE_NAMES)):
                buses.append(Bus.open(cfg))
        except BaseException:
            for b in reversed(buses):
                b.close()
            raise
        return buses, []
    raise ValueError(f"bus layout {layout!r}: expected one of {BUS_LAYOUTS}")


def run_embedded(setup: SessionSetup, bus: str = "shared", progress: bool = True) -> RunResult:
    buses, extra = open_buses(bus)
    nodes = {}
    t0 = monotonic_ns()
    try:
        for name, bus in zip(NODE_NAMES, buses, strict=True):
            nodes[name] = node_class(name)(setup, bus)
        sup = nodes["supervisor"]
        for name in NODE_NAMES[1:]:
            nodes[name].start()
        sup.start()
        gc.collect()     # then keep what exists out of every collection during the session:
        gc.freeze()      # a full collection over it stalls every thread for 17+ ms
        if sup.arm_and_run():
            _wait(setup, sup, t0, progress)
        nodes["recorder"].wait_until_quiet(DRAIN_QUIET_S)
    finally:
        gc.unfreeze()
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
