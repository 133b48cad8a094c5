"""``rpoemu estop``: the operator's e-stop, and what became of it. A denied or lost put is
silent in Zenoh, so the answer is read from the bus: the session's status (``stopping``,
``stopped``, ``faulted``: confirmed), or the backend's own event that it brakes on this
e-stop (confirmed, whatever the supervisor does: a frozen one says nothing); else a second
link of the same certificate that subscribed to the e-stop key tells whether the router
passed the e-stop at all (it delivers it back only if its ACL let the put in, and this
certificate's subscription); the supervisor's liveliness token and any status tell whether a
session is there."""

from __future__ import annotations

import socket
import threading
import time

EXIT_CONFIRMED, EXIT_UNCONFIRMED, EXIT_NO_SESSION, EXIT_DENIED = 0, 1, 3, 4
"""0 the session confirmed the stop; 1 a session is there and did not confirm it in time
(or the bus failed); 3 the router passed the e-stop and no session is there; 4 the router
did not pass it: this certificate's put (or its watch) was refused (revoked, not in the
router's register, or a router without this role's grant)."""
STOP_SEEN = ("stopping", "stopped", "faulted")
"""Session states that confirm an e-stop was heard."""
MATCH_WAIT_S = 2.0
"""At most this long for the router to know of the echo subscription before the put."""


SUPERVISOR_GRACE_S = 1.0
"""After the backend's braking event, how long the supervisor's own answer is waited for
before the confirmation names the backend alone (the two race: either may come first)."""

def send(cfg, rig: str, reason: str, timeout_s: float) -> tuple[int, str]:
    """Put the e-stop on ``cfg``'s bus; the exit code and what to tell the operator."""
    import zenoh

    from rpoemu.errors import BusError
    from rpoemu.runtime.bus import Bus
    from rpoemu.runtime.keys import Keys
    from rpoemu.runtime.messages import EStop, SessionEvent, SessionStatus

    keys = Keys(rig)
    seen: list[SessionStatus] = []
    answered, echoed = threading.Event(), threading.Event()
    supervised = threading.Event()          # the supervisor's own answer
    source = f"operator@{socket.gethostname()}"

    def on_status(msg: SessionStatus) -> None:
        seen.append(msg)
        if msg.state in STOP_SEEN:
            supervised.set()
            answered.set()

    braking: list[str] = []

    def on_backend(msg: SessionEvent) -> None:
        if msg.kind == "estop" and f"e-stop from {source} ({reason})" in msg.text:
            braking.append(msg.text)
            answered.set()

    def on_echo(msg: EStop) -> None:
        if msg.source == source and msg.reason == reason:
            echoed.set()

    try:
        bus = Bus.open(cfg, link_timeout_s=timeout_s)
        echo = Bus.open(cfg, link_timeout_s=timeout_s)
    except BusError as err:
        raise BusError(f"the e-stop could not reach the router: {err}") from err
    alive = False
    try:
        bus.subscribe(keys.status, SessionStatus, on_status, lambda *_: None)
        bus.subscribe(keys.event("backend"), SessionEvent, on_backend, lambda *_: None)
        echo.subscribe(keys.estop, EStop, on_echo, lambda *_: None)
        pub = bus.publisher(keys.estop)
        probe = bus.session.declare_publisher(keys.estop)    # to read its matching status
        deadline = time.monotonic() + min(MATCH_WAIT_S, timeout_s)
        while not probe.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.02)
        probe.undeclare()
        pub.put(lambda seq: EStop(stamp_ns=0, seq=seq, source=source, reason=reason))
        t0 = time.monotonic()
        answered.wait(timeout_s)
        took_s = time.monotonic() - t0
        if answered.is_set() and not supervised.is_set():   # the backend's braking first:
            supervised.wait(SUPERVISOR_GRACE_S)                # the supervisor may be a hop behind
        if not answered.is_set():
            echoed.wait(max(0.0, t0 + timeout_s - time.monotonic()) + 0.5)
            alive = any(True for r in bus.session.liveliness().get(
                keys.alive("supervisor"), timeout=1.0) if r.ok is not None)
    except zenoh.ZError as err:
        raise BusError(f"the e-stop could not be sent: {err}") from err
    finally:
        echo.close()
        bus.close()
    if answered.is_set():
        last = next((m for m in reversed(seen) if m.state in STOP_SEEN), None)
        by = f"session {last.state}: {last.reason}" if last is not None else \
            f"the backend: {braking[0]} (the supervisor did not answer within " \
            f"{SUPERVISOR_GRACE_S:g} s of it)"
        return EXIT_CONFIRMED, f"e-stop confirmed after {took_s:.2f} s: {by}"
    if not echoed.is_set():
        return EXIT_DENIED, (f"e-stop DENIED on rig {rig!r}: the router did not pass it (not "
                             "even back to this terminal): it refused this certificate's put "
                             "or its watch (revoked, not in the router's register, or another "
                             "lab's router). The session, if any, did not hear it. Stop the "
                             "motors another way.")
    if alive or seen:
        state = seen[-1].state if seen else "its supervisor alive"
        return EXIT_UNCONFIRMED, (f"e-stop passed by the router, but the session of rig "
                                  f"{rig!r} ({state}) did not confirm it within "
                                  f"{timeout_s:g} s. Stop the motors another way.")
    return EXIT_NO_SESSION, (f"no session on rig {rig!r}: the router passed the e-stop and no "
                             f"supervisor is there (none answered within {timeout_s:g} s)")
