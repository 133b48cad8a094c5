"""Several processes: ``rpoemu router`` and ``rpoemu node NAME``: by default a client of the
router; with ``--listen`` a peer, so that processes can link directly (no router hop, about
1.4x faster in lockstep, docs/benchmarks.md); or as a Zenoh config file says.

Every node process plans the trajectory itself from the same files (the plan is
deterministic), so nothing but bus messages crosses between processes. The supervisor node
arms the session when all six nodes' liveliness tokens are up and exits with the outcome."""

from __future__ import annotations

import gc
import signal
import threading

import zenoh

from rpoemu.runtime.bus import Bus, load_zenoh_config, node_config, zenoh_config
from rpoemu.runtime.nodes import node_class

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


def run_node(args) -> int:
    from rpoemu.rig import load_rig
    from rpoemu.runtime.run import build_setup, confirm_arming

    connect = args.connect or ([] if args.listen else [ROUTER])
    cfg = node_config(args.zenoh_config, args.listen or [], connect)
    args.armed = args.name == "backend" and confirm_arming(args, load_rig(args.rig))
    setup, report = build_setup(args)
    if not report.feasible:
        return 1
    bus = Bus.open(cfg)                  # linked to all its endpoints before its token is up
    node = node_class(args.name)(setup, bus)
    gc.collect()         # then keep what exists out of every collection during the session:
    gc.freeze()          # a full collection over it stalls the node for 17+ ms
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    code = 0
    try:
        if args.name == "supervisor":
            node.start()
            if node.arm_and_run(timeout_s=60.0):
                while not node.finished.wait(0.2) and not stop.is_set():
                    pass
            code = 0 if node.state == "done" else 1
            print(f"session {node.state}: {node.reason}", flush=True)  # noqa: T201
            stop.wait(1.0)                       # let the others see the final status
        else:
            node.start()
            while not stop.wait(0.1):
                if node.session_state in ("done", "faulted") and args.name != "recorder":
                    stop.wait(1.0)
                    break
                if args.name == "recorder" and node.session_state in ("done", "faulted") \
                        and node.quiet_for_ns() > 0.5e9:
                    break
    finally:
        node.stop()
        node.join()
        if args.name == "recorder":
            node.finish()
        bus.close()
    return code
