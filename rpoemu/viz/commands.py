"""``rpoemu view TRAJ --connect EP``: the live view of a multi-process session, as one more
Zenoh client on the bus that only listens (no session node: the supervisor neither waits for
it nor knows it, the control loop is untouched). It plans the session's files itself for the
paths and the ghost, subscribes to the states and the status, and serves the scene of
:mod:`rpoemu.viz.recording` as ``rpoemu run --live`` does. It ends with the session: its last
status (exit 0 for ``done``, 1 otherwise), or the supervisor's liveliness token gone without
one (its process died: exit 1, :data:`LOST_GRACE_S` after, in case the status is on its
way); or on SIGINT/SIGTERM (128 + N), which end the view only: the session goes on."""

from __future__ import annotations

import sys
import threading

from rpoemu.errors import EXIT_CHECK_FAILED, EXIT_OK, BusError, Interrupted
from rpoemu.runtime.clock import monotonic_ns, wall_ns

POLL_S = 0.1
LOST_GRACE_S = 2.0
"""After the supervisor's token went, how long a last status may still come (the two arrive
on separate Zenoh threads, in either order)."""
LEAVING = "leaving the view (it only listens: the session goes on)"


def run_view(args) -> int:
    from rpoemu.extras import need

    need("live", "rpoemu view")
    from rpoemu.runtime.bus import Bus
    from rpoemu.runtime.interrupts import Interrupts
    from rpoemu.runtime.messages import BaseState, PlatformState, SessionStatus
    from rpoemu.runtime.nodes.base import ENDED
    from rpoemu.runtime.request import RunRequest
    from rpoemu.runtime.run import build_setup
    from rpoemu.runtime.setup import DEFAULT_ROUTER
    from rpoemu.runtime.zenoh_setup import node_config
    from rpoemu.viz.live import LiveServer
    from rpoemu.viz.recording import SceneRecorder

    request = RunRequest(args.trajectory, rig=args.rig, session=args.session,
                         attitude=args.attitude, target=args.target, format=args.format,
                         out="/dev/null", scene=False)
    setup, _ = build_setup(request)
    connect = args.connect or [DEFAULT_ROUTER]
    live = LiveServer(8765 if args.live_port is None else args.live_port)
    ended = threading.Event()
    outcome: list[str] = []
    lost: list[int] = []               # when the supervisor's token went, once it had been up
    seen = threading.Event()
    with Interrupts(LEAVING, "already leaving the view") as interrupts:
        try:
            bus = Bus.open(node_config(None, [], connect), abort=lambda: interrupts.reason)
        except BusError as err:
            live.close()
            if interrupts.signum is not None:
                raise Interrupted(interrupts.signum, str(err)) from err
            raise
        try:
            # the real date, as the session's log has it, within the view's start-up
            offset = wall_ns()
            viz = SceneRecorder.of_setup(setup, lambda topic, name, data, t: live.write(
                topic, data, t + offset), offset)
            viz.start(0)
            lock = threading.Lock()

            def feed(msg) -> None:
                with lock:          # base and plate states come from one Zenoh thread each
                    viz.on_message(type(msg), msg, b"", msg.stamp_ns)
                if isinstance(msg, SessionStatus) and msg.state in ENDED:
                    outcome.append(f"{msg.state}: {msg.reason}")
                    ended.set()
            def token(key: str, alive: bool) -> None:
                if alive:
                    seen.set()
                elif seen.is_set() and not lost:
                    lost.append(monotonic_ns())
            keys = setup.keys
            for key, t in ((keys.base_state, BaseState), (keys.platform_state, PlatformState),
                           (keys.status, SessionStatus)):
                bus.subscribe(key, t, feed)
            bus.watch_liveliness(keys.alive("supervisor"), token)
            print(f"rpoemu view: the scene of rig {setup.rig.rig.name!r} on {live.url}, "
                  f"linked to {', '.join(connect)}", flush=True)
            deadline = monotonic_ns() + round(args.timeout * 1e9) if args.timeout else None
            announced = False
            while not ended.wait(POLL_S):
                if seen.is_set() and not announced:
                    announced = True
                    print("rpoemu view: the session's supervisor is up", flush=True)
                if interrupts.reason:
                    print(f"rpoemu view: {interrupts.reason}", file=sys.stderr)
                    return 128 + interrupts.signum
                if lost and monotonic_ns() - lost[0] > LOST_GRACE_S * 1e9:
                    outcome.append("without an end status: the session's supervisor is gone "
                                   "(its liveliness token)")
                    break
                if deadline is not None and monotonic_ns() > deadline:
                    print(f"rpoemu view: no end of the session within {args.timeout:g} s",
                          file=sys.stderr)
                    return EXIT_CHECK_FAILED
        finally:
            bus.close()
            live.close()
    print(f"rpoemu view: the session ended {outcome[0]}", flush=True)
    return EXIT_OK if outcome[0].startswith("done") else EXIT_CHECK_FAILED


def add_command(sub) -> None:
    from rpoemu.cli_args import CONNECT_ENDPOINT, PORT, POSITIVE_S, add_plan_arguments

    v = sub.add_parser("view")
    add_plan_arguments(v, "the session's trajectory (for the planned paths)")
    v.add_argument("--connect", action="append", metavar="EP", type=CONNECT_ENDPOINT,
                   help="the router (default tcp/127.0.0.1:7447); repeatable")
    v.add_argument("--live-port", type=PORT, default=None, metavar="N", help="the live view's "
                   "port (default 8765; 0: any free port, printed)")
    v.add_argument("--timeout", type=POSITIVE_S, default=None, metavar="S", help="give up "
                   "(exit 1) if the session has not ended after S seconds")
    v.set_defaults(func=run_view)
