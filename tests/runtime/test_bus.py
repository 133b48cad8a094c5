"""The bus seam: how callbacks are delivered on a shared session; the Zenoh config files."""

from __future__ import annotations

import json
import queue
import threading

import pytest
import zenoh

from rpoemu.cli import main
from rpoemu.errors import BusError
from rpoemu.runtime.bus import (
    Bus,
    free_ports,
    load_zenoh_config,
    outgoing_links,
    zenoh_config,
)
from rpoemu.runtime.messages import WheelCommand
from tests.runtime.conftest import REPO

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


@pytest.mark.parametrize("role", ["router", "peer", "client"])
def test_deploy_configs_load_and_stay_on_loopback(role):
    cfg = load_zenoh_config(REPO / "deploy" / "zenoh" / f"{role}.json5")
    assert json.loads(cfg.get_json("mode")) == role
    eps = json.loads(cfg.get_json("listen/endpoints")) + \
        json.loads(cfg.get_json("connect/endpoints"))
    assert eps and all(e.startswith("tcp/127.0.0.1:") for e in eps)
    assert json.loads(cfg.get_json("scouting/gossip/enabled")) is False


@pytest.mark.parametrize("command", ["node", "router"])
def test_a_config_that_scouts_by_multicast_is_refused(tmp_path, capsys, command):
    bad = tmp_path / "lab.json5"
    bad.write_text('{ mode: "peer", listen: { endpoints: ["tcp/127.0.0.1:7447"] } }\n')
    args = ["node", "backend", str(REPO / "examples/flyaround.csv")] if command == "node" \
        else ["router"]
    assert main([*args, "--zenoh-config", str(bad)]) == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "`scouting/multicast/enabled` must be false" in err


def test_a_client_without_its_router_fails_at_once_naming_the_endpoint():
    ep = f"tcp/127.0.0.1:{free_ports(1)[0]}"
    with pytest.raises(BusError, match=ep):
        Bus.open(zenoh_config("client", connect=[ep]))


def test_a_peer_waits_for_its_links_and_gives_up_naming_them():
    ep = f"tcp/127.0.0.1:{free_ports(1)[0]}"
    with pytest.raises(BusError, match=f"no link to every endpoint of .*{ep}"):
        Bus.open(zenoh_config("peer", connect=[ep]), link_timeout_s=0.5)
    first = Bus.open(zenoh_config("peer", listen=[ep]))
    try:
        second = Bus.open(zenoh_config("peer", connect=[ep]), link_timeout_s=10.0)
        assert second.session.info.peers_zid() == [first.session.info.zid()]
        # the listener's one link came in: it does not count towards its own connects
        assert outgoing_links(second.session, []) == 1
        assert outgoing_links(first.session, [ep]) == 0
        second.close()
    finally:
        first.close()


def test_a_put_after_the_bus_closed_is_a_typed_error_naming_the_key():
    session = zenoh.open(zenoh_config("peer"))
    bus = Bus(session, owns_session=False)
    pub = bus.publisher(KEY_CMD)
    pub.put(lambda seq: _cmd(1, seq))
    bus.close()
    with pytest.raises(BusError, match=f"put on {KEY_CMD}: .*Undeclared"):
        pub.put(lambda seq: _cmd(2, seq))
    session.close()


@pytest.mark.parametrize("inline", [True, False])
def test_a_raw_tap_hands_over_every_sample_in_order_inline_or_on_drain(inline):
    """Inline: the sink runs inside put. Queued: nothing reaches Python until ``drain``, then
    every sample in order, exact bytes (how the recorder gets its input)."""
    session = zenoh.open(zenoh_config("peer"))
    bus = Bus(session, owns_session=False, inline=inline)
    got: list[tuple[str, bytes]] = []
    try:
        tap = bus.subscribe_raw("rpoemu/test/**", lambda key, data: got.append((key, data)))
        pubs = [bus.publisher("rpoemu/test/a"), bus.publisher("rpoemu/test/b/c")]
        sent = [pubs[k % 2].put(lambda seq, k=k: _cmd(k, seq)) for k in range(300)]
        keys = [("rpoemu/test/a", "rpoemu/test/b/c")[k % 2] for k in range(300)]
        if inline:
            assert got == list(zip(keys, sent, strict=True)) and tap.drain() == 0
        else:
            assert got == []                          # queued on the Zenoh side
            n, waited = 0, threading.Event()
            while n < 300 and not waited.wait(0.01):
                n += tap.drain(yield_every=16)
            assert n == 300 and got == list(zip(keys, sent, strict=True))
    finally:
        bus.close()
        session.close()
