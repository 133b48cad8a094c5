"""Several processes: ``rpoemu router`` and ``rpoemu node NAME[,NAME...]``: by default a
client of the router; with ``--listen`` a peer, so that processes can link directly (no
router hop, about 1.4x faster in lockstep, docs/benchmarks.md); or as a Zenoh config file
says. Several names share one process and one session (and its ``LocalRoutes``): the
recorder beside the backend saves every state message a link crossing (6.0x against 4.9x as
six peers, benchmarks).

Every node process plans the trajectory itself from the same files (the plan is
deterministic), so nothing but bus messages crosses between processes. The supervisor node
arms the session when all six nodes' liveliness tokens are up and exits with the outcome."""

from __future__ import annotations

import gc
import signal
import threading

import zenoh

from rpoemu.runtime.bus import Bus, load_zenoh_config, node_config, zenoh_config
from rpoemu.runtime.local_routes import LocalRoutes
from rpoemu.runtime.nodes import node_class
from rpoemu.runtime.nodes.base import ENDED
from rpoemu.runtime.setup import NODE_NAMES

ROUTER = "tcp/127.0.0.1:7447"


def run_router(listen: str, zenoh_file: str | None = None) -> int:
    cfg = load_zenoh_config(zenoh_file) if zenoh_file else zenoh_config("router", listen=[listen])
    session = zenoh.open(cfg)
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    print(f"rpoemu router listening on {cfg.get_json('listen/endpoints')}", flush=True)  # noqa: T201
    stop.wait()
    session.close()
    return 0


RECORDER_QUIET_S = 0.5
BACKEND_END_S = 30.0
"""How long the backend may take, once the session has ended, to finish braking and stop its
drives before the process tears its bus down anyway."""


def node_names(text: str) -> tuple[str, ...]:
    """``NAME[,NAME...]`` from the command line, in the session's order.
    :raises ValueError: for an unknown or repeated name"""
    names = [n.strip() for n in text.split(",")]
    for n in names:
        if n not in NODE_NAMES:
            raise ValueError(f"{text!r}: unknown node {n!r}; known: {', '.join(NODE_NAMES)}")
        if names.count(n) > 1:
            raise ValueError(f"{text!r}: node {n!r} given twice")
    return tuple(n for n in NODE_NAMES if n in names)


def run_node(args) -> int:
    """One node, or a group of nodes sharing one session (e.g. the control host's
    supervisor, reference and both controllers): messages between them stay in the
    process, the rest crosses the link. The exit code is the supervisor's outcome when it
    is in the group, else 0."""
    from rpoemu.rig import load_rig
    from rpoemu.runtime.run import build_setup, confirm_arming

    names = args.name                    # checked and ordered by the parser (node_names)
    connect = args.connect or ([] if args.listen else [ROUTER])
    cfg = node_config(args.zenoh_config, args.listen or [], connect)
    args.armed = "backend" in names and confirm_arming(args, load_rig(args.rig))
    setup, report = build_setup(args)
    if not report.feasible:
        return 1
    routes = LocalRoutes()               # the group's messages to each other skip Zenoh
    root = Bus.open(cfg, local=routes)   # linked to all its endpoints before any token is up
    buses = [root, *(Bus(root.session, owns_session=False, local=routes) for _ in names[1:])]
    nodes = {}
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    try:
        for name, bus in zip(names, buses, strict=True):
            nodes[name] = node_class(name)(setup, bus)
        gc.collect()     # then keep what exists out of every collection during the session:
        gc.freeze()      # a full collection over it stalls the node for 17+ ms
        for name in names:
            nodes[name].start()
        return _until_the_end(nodes, stop)
    finally:
        for node in nodes.values():
            node.stop()
        for node in nodes.values():
            node.join()
        if "recorder" in nodes:
            nodes["recorder"].finish()
        for bus in reversed(buses):
            bus.close()


def _until_the_end(nodes: dict, stop: threading.Event) -> int:
    """Wait for the session's end (or a signal): the supervisor arms, runs and reports it;
    the other nodes follow its status. Then the backend finishes braking and stops its
    drives, and the recorder takes the last messages until the bus is quiet, or the others
    get a second to see the final status."""
    sup, rec, backend = nodes.get("supervisor"), nodes.get("recorder"), nodes.get("backend")
    if sup is not None:
        if sup.arm_and_run(timeout_s=60.0):
            while not sup.finished.wait(0.2) and not stop.is_set():
                pass
    else:
        while not stop.wait(0.1) and not all(n.session_state in ENDED
                                             for n in nodes.values()):
            pass
    if backend is not None and not stop.is_set():
        backend.join(BACKEND_END_S)
    if rec is not None:
        rec.wait_until_quiet(RECORDER_QUIET_S, stop=stop)
    else:
        stop.wait(1.0)
    if sup is None:
        return 0
    print(f"session {sup.state}: {sup.reason}", flush=True)  # noqa: T201
    return 0 if sup.state == "done" else 1
