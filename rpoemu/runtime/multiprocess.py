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
import json
import signal
import sys
import threading

import zenoh

from rpoemu.errors import BusError, InputError, Interrupted, SecurityError
from rpoemu.runtime.bus import Bus
from rpoemu.runtime.clock import monotonic_ns, sleep_s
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
from rpoemu.runtime.nodes.base import ENDED
from rpoemu.runtime.run import print_summary
from rpoemu.runtime.setup import DEFAULT_ROUTER, NODE_NAMES
from rpoemu.runtime.zenoh_setup import (
    endpoints_of,
    listening_on,
    load_zenoh_config,
    node_config,
    port_of,
    zenoh_config,
)

RECORDER_QUIET_S = 0.5
AFTER_STOP_S = 15.0
"""A process that was interrupted waits this long (plus the braking) for the session to
end."""


def run_router(listen: str, zenoh_file: str | None = None, secure: str | None = None,
               rt_priority: int | None = None) -> int:
    """Until SIGINT or SIGTERM; prints where it listens (the port the kernel chose, for
    port 0). ``secure``: a PKI directory (mutual TLS, the ACL of its rig); ``rt_priority``:
    SCHED_FIFO for its threads (checked by the caller).
    :raises BusError: when it cannot listen there"""
    from rpoemu.errors import BusError

    if secure:
        from rpoemu.secure.pki import load
        from rpoemu.secure.tls import router_config

        pki = load(secure)
        cfg = router_config(pki, [listen])
        print(f"rpoemu router: mutual TLS with the CA of {pki.dir}, "  # noqa: T201
              f"default-deny ACL of rig {pki.rig!r}", file=sys.stderr, flush=True)
    elif zenoh_file:
        cfg = load_zenoh_config(zenoh_file)
    else:
        cfg = zenoh_config("router", listen=[listen])
    stop = threading.Event()
    for sig in (signal.SIGINT, signal.SIGTERM):
        signal.signal(sig, lambda *_: stop.set())
    denials = None
    if secure:
        from rpoemu.secure.denials import Denials

        denials = Denials()               # what the ACL refuses, named in this output
        denials.start()
    if rt_priority:                       # before Zenoh's threads start: they inherit it
        from rpoemu.runtime.clock import realtime_priority

        realtime_priority(rt_priority, [threading.get_native_id()])
    try:
        try:
            session = zenoh.open(cfg)
        except zenoh.ZError as err:
            raise BusError(f"the router cannot listen on {endpoints_of(cfg, 'listen')}: "
                           f"{err}") from err
        try:
            where = listening_on(session) or endpoints_of(cfg, "listen")
            print(f"rpoemu router listening on {json.dumps(where)}", flush=True)  # noqa: T201
            stop.wait()
        finally:
            session.close()
    finally:
        if denials is not None:
            denials.stop()
    return 0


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
    process, the rest crosses the link. The exit code is the session's outcome as this
    process saw it: 0 only for a completed session, 128 + N after signal N, else 1."""
    from rpoemu.backend import backend_options
    from rpoemu.runtime.request import RunRequest
    from rpoemu.runtime.run import build_setup, preflight_verdict, say_defaults

    names = args.name                    # checked and ordered by the parser (node_names)
    if args.zenoh_config and (args.connect or args.listen):
        raise InputError("--connect" if args.connect else "--listen", "--zenoh-config gives "
                         "the endpoints; give one or the other")
    request = RunRequest.from_namespace(args, "" if "backend" in names else
                                        "applies to the process of the backend node only")
    if args.secure:
        cfg, connect, pki = _secure_node(args, names)
    else:
        connect = args.connect or ([] if args.listen else [DEFAULT_ROUTER])
        cfg = node_config(args.zenoh_config, args.listen or [], connect)
    setup, report = build_setup(request)
    if args.secure and pki.rig != setup.rig.rig.name:
        raise InputError("--secure", f"the certificates of {pki.dir} are for rig "
                         f"{pki.rig!r}; the rig file names {setup.rig.rig.name!r}")
    if not preflight_verdict(setup, report, print):
        return 1
    say_defaults(report, print)
    if "backend" in names:
        setup.backend_options["armed"] = backend_options(args.backend).arm(request, setup.rig)
    with Interrupts() as interrupts:
        routes = LocalRoutes()           # the group's messages to each other skip Zenoh
        if connect:
            print(f"rpoemu node: linking to {', '.join(connect)}", file=sys.stderr,  # noqa: T201
                  flush=True)
        try:
            root = Bus.open(cfg, local=routes, abort=lambda: interrupts.reason)
        except BusError as err:
            if interrupts.signum is not None:
                raise Interrupted(interrupts.signum, str(err)) from err
            if args.secure:
                from rpoemu.secure.probe import presented

                for found in filter(None, (presented(pki, names[0], e) for e in connect)):
                    raise SecurityError(f"{names[0]} will not link to a server that is "
                                        f"not this lab's router: {found}") from err
                raise SecurityError(f"the router at {', '.join(connect)} refused the mutual "
                                    f"TLS link of {names[0]} (or is not there): its CA is "
                                    f"not {pki.ca}'s, or it revoked or expired this "
                                    f"certificate, or it is not a secured router; {err}"
                                    ) from err
            raise
        if args.listen and any(port_of(e) == "0" for e in args.listen):
            print(f"rpoemu node listening on {json.dumps(root.listening)}", flush=True)  # noqa: T201
        try:
            held = _enter(root, setup, names, args.start_timeout, interrupts)
        except BaseException:
            root.close()
            raise
        if held is None:
            return _no_session(root, names, args.start_timeout, interrupts)
        buses = [root, *(Bus(root.session, owns_session=False, local=routes)
                         for _ in names[1:])]
        nodes: dict = {}
        problems: list[str] = []
        try:
            with taken_down(nodes, buses, problems):
                for name, bus in zip(names, buses, strict=True):
                    nodes[name] = node_class(name)(setup, bus)
                if "supervisor" in nodes:               # the owner answers with its state
                    held[0].state_of = lambda: nodes["supervisor"].state
                gc.collect()  # then keep what exists out of every collection during the session:
                gc.freeze()   # a full collection over it stalls the node for 17+ ms
                for name in names:
                    nodes[name].start()
                state, reason = _until_the_end(nodes, interrupts, args.start_timeout,
                                               problems)
        finally:
            for h in held:
                h.close()
        end = outcome(state, reason, tuple(problems), interrupts)
        _report(nodes, end)
        return end.exit_code


def _enter(bus: Bus, setup, names: tuple[str, ...], start_timeout_s: float,
           interrupts: Interrupts) -> list | None:
    """The session this process's nodes belong to (``session_claim.py``): the supervisor's
    process names it and claims the rig (this host's lock, then the bus); any other asks
    the owner to join, waiting as long as ``_follow`` would. What to close at the end, or
    None when no session admitted it in time.
    :raises SessionBusyError: another session holds the rig, or this process's roles"""
    from rpoemu.runtime.session_claim import Claim, HostLock, Owner, join, name_session

    rig = setup.rig.rig.name
    if "supervisor" in names:
        claim = Claim.new()
        lock = HostLock(rig, claim)
        owner = Owner(bus.session, setup.keys.owner, rig, claim, names)
        try:
            owner.take()
        except BaseException:
            lock.close()
            raise
        name_session(setup, claim)
        return [owner, lock]
    answer = join(bus.session, setup.keys.owner, names, _start_limit_s(start_timeout_s),
                  lambda: interrupts.reason)
    if answer is None:
        return None
    name_session(setup, answer.claim)
    return []


def _start_limit_s(start_timeout_s: float) -> float:
    """How long a process without the supervisor waits for a session: the supervisor's own
    wait for the nodes, and a margin."""
    return start_timeout_s + min(start_timeout_s, 10.0)


def _no_session(bus: Bus, names: tuple[str, ...], start_timeout_s: float,
                interrupts: Interrupts) -> int:
    """No session admitted this process: nothing of it was declared; say so, exit 1 (or
    128 + N when a signal ended the wait)."""
    bus.close()
    if interrupts.signum is not None:
        raise Interrupted(interrupts.signum, f"{interrupts.reason} while waiting for a "
                          "session to join: nothing was started")
    end = outcome("faulted", f"no session started within {_start_limit_s(start_timeout_s):g} "
                  "s (no supervisor, or its session ended before this process came up)")
    print(f"session {end.state}: {end.reason} (as {', '.join(names)} saw it)\n"  # noqa: T201
          f"  exit code {end.exit_code}", flush=True)
    return end.exit_code


def _secure_node(args, names: tuple[str, ...]):
    """The config of a secured node process: one role (its certificate), a client of the
    router by mutual TLS. Refused: a group (one certificate per process, one ACL subject
    per role), a peer mesh (the ACL lives on the router), a Zenoh config file."""
    from rpoemu.secure.pki import load
    from rpoemu.secure.tls import DEFAULT_SECURE_ROUTER, client_config

    for option, given in (("--listen", args.listen), ("--zenoh-config", args.zenoh_config)):
        if given:
            raise InputError(option, "a secured node is a client of the secured router "
                             "(its ACL guards every put): no peer mesh, no other config")
    if len(names) > 1:
        raise InputError("--secure", f"{','.join(names)}: a secured process runs one node, "
                         "with that node's certificate")
    pki = load(args.secure)
    connect = args.connect or [DEFAULT_SECURE_ROUTER]
    return client_config(pki, names[0], connect), connect, pki


def _until_the_end(nodes: dict, interrupts: Interrupts, start_timeout_s: float,
                   problems: list[str]) -> tuple[str, str]:
    """Wait for the session's end: the supervisor arms, runs and reports it; the other nodes
    follow its status. Then the backend finishes braking and stops its drives, and the
    recorder takes the last messages until the bus is quiet. The session's end as this
    process saw it; what went wrong on the way out goes to ``problems``."""
    sup, rec, backend = nodes.get("supervisor"), nodes.get("recorder"), nodes.get("backend")
    interrupted = lambda: interrupts.reason        # noqa: E731
    if sup is not None:
        sup.arm_and_run(timeout_s=start_timeout_s, interrupted=interrupted)
        if gave_up := wait_for_end(sup, interrupted):
            problems.append(gave_up)
            estop_here(nodes, gave_up)
        state, reason = sup.state, sup.reason
    else:
        state, reason = _follow(nodes, interrupts, start_timeout_s)
    problems.append(wait_for_backend(backend))
    if rec is not None:
        rec.wait_until_quiet(RECORDER_QUIET_S)
    elif sup is not None:
        sleep_s(1.0)                   # the others see the final status before it goes
    return state, reason


def _report(nodes: dict, end) -> None:
    """The supervisor's process prints the summary it can make without the log; another
    process the outcome it saw."""
    sup = nodes.get("supervisor")
    if sup is None:
        print(f"session {end.state}: {end.reason} (as {', '.join(nodes)} saw it)\n"  # noqa: T201
              f"  exit code {end.exit_code}", flush=True)
        return
    from rpoemu.log.timing import timing_counts

    stats = json.loads(sup.stats) if sup.stats else {}
    events = [{"node": e.node, "kind": e.kind, "text": e.text} for e in sup.events]
    print_summary({**stats, **timing_counts(stats, events), "state": end.state,
                   "reason": end.reason, "exit": end.exit_code,
                   "ended_s": None if sup.ended_ns is None else sup.ended_ns * 1e-9,
                   "events": events})


def _follow(nodes: dict, interrupts: Interrupts, start_timeout_s: float) -> tuple[str, str]:
    """A process without the supervisor: until its nodes see the session end. A signal sends
    the e-stop from here, whatever the state (this process's backend, the supervisor and
    every other backend hear it); a session that does not start within the start timeout
    (no supervisor, or one that ended before this process came up) ends the wait, its
    backend stopped all the same (it may have seen "running" just now)."""
    first = next(iter(nodes.values()))
    t0 = monotonic_ns()
    stop_sent_ns = None
    start_limit_ns = _start_limit_s(start_timeout_s) * 1e9
    while True:
        states = {n.session_state for n in nodes.values()}
        if states <= set(ENDED):
            return first.session_state, first.session_reason
        if interrupts.reason and stop_sent_ns is None:
            stop_sent_ns = monotonic_ns()
            estop_here(nodes, f"{interrupts.reason} (process of {', '.join(nodes)})")
            if states == {"idle"}:
                return "stopped", f"{interrupts.reason} before the session started"
        if stop_sent_ns is not None and monotonic_ns() - stop_sent_ns > (
                AFTER_STOP_S + first.setup.stop_duration_s) * 1e9:
            return "faulted", f"{interrupts.reason}: the session did not end after the e-stop"
        if states == {"idle"} and monotonic_ns() - t0 > start_limit_ns:
            reason = (f"no session started within {start_limit_ns * 1e-9:g} s (no "
                      "supervisor, or its session ended before this process came up)")
            estop_here(nodes, reason)
            return "faulted", reason
        sleep_s(0.1)
