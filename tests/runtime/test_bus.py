"""The bus seam: how a subscriber's callback is delivered on a shared session."""

from __future__ import annotations

import queue
import threading

import pytest
import zenoh

from rpoemu.runtime.bus import Bus, zenoh_config
from rpoemu.runtime.messages import WheelCommand

KEY_STATE, KEY_CMD = "rpoemu/test/state", "rpoemu/test/cmd"


def _cmd(stamp_ns: int, seq: int = 0) -> WheelCommand:
    return WheelCommand(stamp_ns=stamp_ns, seq=seq, mode="voltage", values=[0.5] * 6)


def _loop(inline: bool):
    """A 'backend' and a 'controller' on one shared session: the controller answers each
    message with a command stamped like it; the backend queues the commands."""
    session = zenoh.open(zenoh_config("peer"))
    backend, controller = (Bus(session, owns_session=False, inline=inline) for _ in range(2))
    answers = controller.publisher(KEY_CMD)
    handled_in: list[int] = []

    def answer(msg: WheelCommand) -> None:
        handled_in.append(threading.get_ident())
        answers.put(lambda seq: _cmd(msg.stamp_ns, seq))

    controller.subscribe(KEY_STATE, WheelCommand, answer)
    inbox = backend.queue(KEY_CMD, WheelCommand)
    return session, (backend, controller), backend.publisher(KEY_STATE), inbox, handled_in


def test_inline_delivery_closes_the_loop_inside_put():
    session, buses, states, inbox, handled_in = _loop(inline=True)
    try:
        for k in range(50):
            states.put(lambda seq, k=k: _cmd(k * 1000, seq))
            got = inbox.get_nowait()        # already there when put returned: no thread hop
            assert got.stamp_ns == k * 1000
        assert set(handled_in) == {threading.get_ident()}
    finally:
        for b in buses:
            b.close()
        session.close()


def test_default_delivery_runs_on_another_thread():
    session, buses, states, inbox, handled_in = _loop(inline=False)
    try:
        states.put(lambda seq: _cmd(7, seq))
        assert inbox.get(timeout=5.0).stamp_ns == 7
        assert handled_in and threading.get_ident() not in handled_in
        with pytest.raises(queue.Empty):              # one state, one command
            inbox.get(timeout=0.2)
    finally:
        for b in buses:
            b.close()
        session.close()
