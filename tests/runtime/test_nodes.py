"""Node state around the supervisor's liveliness token. Zenoh runs the status subscriber and
the token watcher on two threads, so these drive both orders of their callbacks directly."""

from __future__ import annotations

import pytest
import zenoh

from rpoemu.runtime.bus import Bus, zenoh_config
from rpoemu.runtime.messages import EStop, SessionStatus
from rpoemu.runtime.nodes.backend import BackendNode
from rpoemu.runtime.nodes.reference import ReferenceNode

KEY = "rpoemu/rig/alive/supervisor"


def _status(state: str) -> SessionStatus:
    return SessionStatus(stamp_ns=0, seq=0, state=state, reason="")


@pytest.fixture
def bus():
    b = Bus(zenoh.open(zenoh_config("peer")))
    yield b
    b.close()


@pytest.mark.parametrize("token_first", [False, True], ids=["status-first", "token-first"])
def test_a_lost_supervisor_ends_the_session_whichever_callback_runs_first(make_setup, bus,
                                                                          token_first):
    node = ReferenceNode(make_setup(), bus)
    node._on_supervisor_token(KEY, True)
    if token_first:                  # it died right after arming: its statuses come late
        node._on_supervisor_token(KEY, False)
        assert node.session_state == "idle"
        node._on_status(_status("armed"))
        node._on_status(_status("running"))
    else:
        node._on_status(_status("armed"))
        node._on_status(_status("running"))
        node._on_supervisor_token(KEY, False)
    assert node.session_state == "faulted"
    if token_first:
        assert node.inbox.empty()                  # the node never saw the session run


def test_an_ended_session_stays_ended(make_setup, bus):
    node = ReferenceNode(make_setup(), bus)
    node._on_supervisor_token(KEY, True)
    node._on_status(_status("running"))
    node._on_status(_status("done"))
    node._on_supervisor_token(KEY, False)          # the supervisor's normal exit
    assert node.session_state == "done"
    node._on_supervisor_token(KEY, True)           # another one, another session's status
    node._on_status(_status("running"))
    assert node.session_state == "done"


def test_before_arming_a_node_waits_for_another_supervisor(make_setup, bus):
    node = ReferenceNode(make_setup(), bus)
    node._on_supervisor_token(KEY, True)
    node._on_supervisor_token(KEY, False)          # restarted before it armed anything
    assert node.session_state == "idle"
    node._on_supervisor_token(KEY, True)
    node._on_status(_status("running"))
    assert node.session_state == "running"


def test_the_backend_brakes_when_the_supervisor_is_lost_while_running(make_setup, bus):
    node = BackendNode(make_setup(), bus)
    node._on_supervisor_token(KEY, True)
    node._on_status(_status("running"))
    assert node.inbox.get_nowait()[0] == "status"
    node._on_supervisor_token(KEY, False)
    topic, msg = node.inbox.get_nowait()
    assert topic == "estop" and isinstance(msg, EStop)
    assert "supervisor lost" in msg.reason and node.session_state == "faulted"


def test_a_backend_waiting_to_run_ends_when_the_session_ends_first(make_setup, bus):
    """The supervisor gave up arming (a node did not come up): the backend's thread must end,
    not wait for a "running" that will never come."""
    node = BackendNode(make_setup(), bus)
    node.start()
    try:
        node._on_status(_status("faulted"))
        node.join(5.0)
        assert not node._thread.is_alive()
    finally:
        node.stop()
        node.join()
