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
from dataclasses import dataclass, field
from pathlib import Path

import zenoh

from rpoemu.runtime.bus import Bus
from rpoemu.runtime.clock import monotonic_ns
from rpoemu.runtime.ending import (
    estop_here,
    outcome,
    taken_down,
    wait_for_backend,
    wait_for_end,
)
from rpoemu.runtime.interrupts import Interrupts
from rpoemu.runtime.local_routes import LocalRoutes
from rpoemu.runtime.nodes import node_class
from rpoemu.runtime.session_claim import Claim, name_session
from rpoemu.runtime.setup import BUS_LAYOUTS, NODE_NAMES, SessionSetup
from rpoemu.runtime.zenoh_setup import zenoh_config

DRAIN_QUIET_S = 0.3


@dataclass
class RunResult:
    state: str
    reason: str
    mcap: Path
    stats: str
    wall_s: float
    exit_code: int = 1
    """0 only for ``done``; 128 + N when signal N stopped it; 1 otherwise (ending.outcome)."""
    events: list[dict] = field(default_factory=list)
    """The session's events as the supervisor heard them (what a truncated log lacks)."""
    ended_s: float | None = None
    """The backend's session time when the session ended, as the supervisor heard it."""


def open_buses(layout: str) -> tuple[list[Bus], list]:
    """One bus per node: views of one shared session, or own peers in a mesh."""
    if layout == "shared":
        s = zenoh.open(zenoh_config("peer"))
        routes = LocalRoutes()
        return [Bus(s, owns_session=False, inline=True, local=routes) for _ in NODE_NAMES], [s]
    if layout == "mesh":
        return open_mesh(len(NODE_NAMES)), []
    raise ValueError(f"bus layout {layout!r}: expected one of {BUS_LAYOUTS}")


def open_mesh(count: int, inline: bool = False) -> list[Bus]:
    """A full mesh of ``count`` peer sessions on 127.0.0.1 in this process: each listens on a
    port the kernel picks (no port handed out beforehand that another program could take)
    and connects to every one before it."""
    buses: list[Bus] = []
    try:
        for _ in range(count):
            earlier = [loc for b in buses for loc in b.listening]
            buses.append(Bus.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"],
                                               connect=earlier), inline=inline))
    except BaseException:
        for b in reversed(buses):
            b.close()
        raise
    return buses


def run_embedded(setup: SessionSetup, bus: str = "shared", progress: bool = True,
                 interrupts: Interrupts | None = None) -> RunResult:
    """The whole session; with ``interrupts`` (installed by the caller) a signal stops it the
    normal way. Returns once the backend has stopped its drives (or ``end_timeout_s``).
    A setup without a session id is named here (``session_claim``); this takes no host
    lock (``rpoemu run`` does: a sweep runs many sessions of one rig side by side)."""
    if not setup.session_id:
        name_session(setup, Claim.new())
    buses, extra = open_buses(bus)
    nodes: dict = {}
    t0 = monotonic_ns()
    problems: list[str] = []
    interrupted = (lambda: interrupts.reason) if interrupts is not None else (lambda: "")
    with taken_down(nodes, buses, problems, extra):
        for name, bus in zip(NODE_NAMES, buses, strict=True):
            nodes[name] = node_class(name)(setup, bus)
        sup = nodes["supervisor"]
        for name in NODE_NAMES[1:]:
            nodes[name].start()
        sup.start()
        gc.collect()     # then keep what exists out of every collection during the session:
        gc.freeze()      # a full collection over it stalls every thread for 17+ ms
        sup.arm_and_run(interrupted=interrupted)
        if gave_up := wait_for_end(sup, interrupted, _progress(setup, sup, t0) if progress
                                   else lambda: None):
            problems.append(gave_up)
            estop_here(nodes, gave_up)           # no one else will stop the backend now
        problems.append(wait_for_backend(nodes["backend"]))
        nodes["recorder"].wait_until_quiet(DRAIN_QUIET_S)
    if progress and sys.stderr.isatty():
        _write_err("\n")
    wall = (monotonic_ns() - t0) * 1e-9
    end = outcome(sup.state, sup.reason, tuple(problems), interrupts)
    return RunResult(end.state, end.reason, Path(setup.metadata["out"]), sup.stats, wall,
                     end.exit_code, [{"node": e.node, "kind": e.kind, "text": e.text}
                                     for e in sup.events],
                     None if sup.ended_ns is None else sup.ended_ns * 1e-9)


def _write_err(text: str) -> None:
    """Progress on stderr; a stderr that went away (its pipe's reader killed) is no fault."""
    try:
        sys.stderr.write(text)
        sys.stderr.flush()
    except OSError:
        pass


def _progress(setup: SessionSetup, sup, t0: int):
    """A progress bar on a terminal, a line every 10 s otherwise."""
    total = setup.steps * setup.period_ns * 1e-9
    tty = sys.stderr.isatty()
    every = 0.5e9 if tty else 10e9
    last = monotonic_ns()

    def show() -> None:
        nonlocal last
        if monotonic_ns() - last <= every:
            return
        last = monotonic_ns()
        sim = sup.sim_progress_ns * 1e-9
        wall = (last - t0) * 1e-9
        bar = "#" * int(30 * sim / total) if total else ""
        line = (f"[{bar:30s}] {setup.backend}: t {sim:8.2f}/{total:.2f} s  RTF "
                f"{sim / wall if wall else 0:5.2f}x  base error "
                f"{sup.reported_base_error_m * 1e3:7.3f} mm")
        _write_err(f"\r{line}" if tty else f"{line}\n")
    return show
