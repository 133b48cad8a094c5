"""How a process waits for its session's end and takes it down, with a deadline on every
wait: shared by the embedded session and node processes.

The supervisor's own deadlines (arming, the backend's progress, a stop's confirmation) end
any session; here the waiting thread also watches the supervisor itself (its thread alive,
its ticks coming) and forwards a signal as a stop request once. A supervisor that died or
is stuck can end nothing: the process's backend gets the e-stop directly. Then the backend
has ``end_timeout_s`` (30 s) to finish braking and stop its drives, and the recorder closes
the log: a stop or a log that does not complete is reported, and the session cannot end
``done``."""

from __future__ import annotations

import gc
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass

from rpoemu.errors import EXIT_CHECK_FAILED, EXIT_OK, RpoemuError
from rpoemu.runtime.clock import monotonic_ns
from rpoemu.runtime.messages import EStop
from rpoemu.runtime.nodes.base import ENDED

SUPERVISOR_STUCK_S = 10.0
"""A supervisor whose thread has not ticked for this long is stuck: the wait gives up."""


@dataclass
class Outcome:
    state: str
    reason: str
    exit_code: int


def wait_for_end(sup, interrupted: Callable[[], str], on_wait: Callable[[], None] = lambda: None
                 ) -> str:
    """Until the supervisor ends the session; a signal (``interrupted()`` gives its reason)
    becomes its stop request, once. Returns "" or why the wait gave up on the supervisor."""
    asked = False
    while not sup.finished.wait(0.1):
        if not asked and (reason := interrupted()):
            asked = True
            sup.request_stop(reason)
        if not sup.is_alive():
            return "the supervisor's thread died"
        if monotonic_ns() - sup.last_tick_ns > SUPERVISOR_STUCK_S * 1e9:
            return f"the supervisor's thread is stuck (no tick for {SUPERVISOR_STUCK_S:g} s)"
        on_wait()
    return ""


def estop_here(nodes: dict, reason: str) -> None:
    """An e-stop to this process's backend (into its inbox: it brakes whatever the bus does)
    and, from one of the process's nodes, on the bus for the others."""
    backend = nodes.get("backend")
    if backend is not None:
        backend.inbox.put(("estop", EStop(stamp_ns=backend.sim_ns, seq=0,
                                          source=backend.name, reason=reason)))
    for node in nodes.values():
        try:
            node.send_estop(reason)
            return
        except RpoemuError:              # that node's bus is gone: try another
            continue


def wait_for_backend(backend) -> str:
    """The backend node's thread ends after its drives' stop (``end_timeout_s`` at most);
    what went wrong, if anything."""
    if backend is None:
        return ""
    limit_s = backend.setup.end_timeout_s
    if backend.join(limit_s):
        return ""
    return (f"the backend did not end within {limit_s:g} s of the session's end: its "
            "drives' stop is not confirmed")


def tear_down(nodes: dict, buses: list, sessions: list = ()) -> str:
    """Stop and join every node (last first), close the log, undeclare and close the buses;
    returns what went wrong closing the log, if anything."""
    problem = ""
    try:
        for node in reversed(list(nodes.values())):
            node.stop()
        for node in reversed(list(nodes.values())):
            node.join()
        if "recorder" in nodes:
            rec = nodes["recorder"]
            before = rec.error            # one from the session faulted it already
            try:
                rec.finish()
            except Exception as err:  # noqa: BLE001 - reported; the buses close regardless
                rec.error = rec.error or err
            if rec.error is not None and before is None:
                problem = f"the log could not be closed: {rec.error}"
    finally:                              # open Zenoh sessions would keep the process alive
        for bus in reversed(buses):
            bus.close()
        for s in sessions:
            s.close()
    return problem


@contextmanager
def taken_down(nodes: dict, buses: list, problems: list[str], sessions: list = ()):
    """Around a session's life in a process: if the waiting thread fails, the backend gets
    the e-stop and its stop is waited for before anything is torn down; at the end the
    garbage collector is unfrozen and ``tear_down`` runs (its problem joins ``problems``)."""
    try:
        yield
    except BaseException as err:
        if "backend" in nodes:
            estop_here(nodes, f"the process failed: {type(err).__name__}: {err}")
            wait_for_backend(nodes["backend"])
        raise
    finally:
        gc.unfreeze()
        problems.append(tear_down(nodes, buses, sessions))


def outcome(state: str, reason: str, problems: tuple[str, ...] = (),
            interrupts=None) -> Outcome:
    """The session's end as the exit code says it: 0 only for a completed trajectory whose
    drives confirmed their stop and whose log closed; 128 + N for a session that this
    process's signal N stopped; 1 for any other end (a fault, an operator's e-stop, a stop
    not confirmed, a stop that another process's signal caused)."""
    if state not in ENDED:
        state, reason = "faulted", f"the session never ended (its supervisor left it {state})"
    for problem in (p for p in problems if p):
        state, reason = "faulted", f"{reason}; {problem}" if reason else problem
    code = EXIT_OK if state == "done" else EXIT_CHECK_FAILED
    if state == "stopped" and interrupts is not None and interrupts.reason \
            and interrupts.reason in reason:
        code = interrupts.exit_code
    return Outcome(state, reason, code)
