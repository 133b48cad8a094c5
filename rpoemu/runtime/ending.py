"""How a process waits for its session's end, with a deadline on every wait: shared by the
embedded session and node processes.

The supervisor's own deadlines (arming, the backend's progress, a stop's confirmation) end
any session; here the waiting thread also watches the supervisor itself (its thread alive,
its ticks coming), forwards a signal as a stop request once, and then gives the backend
``end_timeout_s`` (30 s) to finish braking and stop its drives: one that does not is reported,
and the session cannot end ``done``."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

from rpoemu.runtime.clock import monotonic_ns
from rpoemu.runtime.nodes.base import ENDED

SUPERVISOR_STUCK_S = 10.0
"""A supervisor whose thread has not ticked for this long is stuck: the wait gives up."""


@dataclass
class Outcome:
    state: str
    reason: str
    exit_code: int


def wait_for_end(sup, interrupted: Callable[[], str], on_wait: Callable[[], None] = lambda: None
                 ) -> None:
    """Until the supervisor ends the session; a signal (``interrupted()`` gives its reason)
    becomes its stop request, once; a dead or stuck supervisor ends the wait."""
    asked = False
    while not sup.finished.wait(0.1):
        if not asked and (reason := interrupted()):
            asked = True
            sup.request_stop(reason)
        if not sup.is_alive() or monotonic_ns() - sup.last_tick_ns > SUPERVISOR_STUCK_S * 1e9:
            return
        on_wait()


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


def outcome(state: str, reason: str, problem: str = "", signal_exit: int | None = None
            ) -> Outcome:
    """The session's end as the exit code says it: 0 only for a completed trajectory whose
    drives confirmed their stop; 128 + N for a session that signal N stopped; 1 for any
    other end (a fault, an e-stop, a stop not confirmed)."""
    if state not in ENDED:
        state, reason = "faulted", f"the session never ended (its supervisor left it {state})"
    if problem:
        state, reason = "faulted", f"{reason}; {problem}" if reason else problem
    code = 0 if state == "done" else 1
    if state == "stopped" and signal_exit is not None:
        code = signal_exit
    return Outcome(state, reason, code)
