"""The bus seam: how callbacks are delivered on a shared session; the Zenoh config files."""

from __future__ import annotations

import json
import queue
import threading
import time

import pytest
import zenoh

from rpoemu.cli import main
from rpoemu.errors import BusError, DeliveryError
from rpoemu.runtime.bus import Bus
from rpoemu.runtime.codec import encode
from rpoemu.runtime.local_routes import LocalRoutes
from rpoemu.runtime.messages import BaseReference, LegCommand, WheelCommand
from rpoemu.runtime.zenoh_setup import (
    TX,
    leaves,
    listening_on,
    load_zenoh_config,
    outgoing_links,
    zenoh_config,
)
from tests.runtime.conftest import REPO, unused_endpoint

KEY_STATE, KEY_CMD = "rpoemu/test/state", "rpoemu/test/cmd"


def _cmd(stamp_ns: int, seq: int = 0) -> WheelCommand:
    return WheelCommand(stamp_ns=stamp_ns, seq=seq, mode="voltage", values=[0.5] * 6)


def _loop(inline: bool, local: bool = False):
    """A 'backend' and a 'controller' on one shared session: the controller answers each
    message with a command stamped like it; the backend queues the commands."""
    session = zenoh.open(zenoh_config("peer"))
    routes = LocalRoutes() if local else None
    backend, controller = (Bus(session, owns_session=False, inline=inline, local=routes)
                           for _ in range(2))
    answers = controller.publisher(KEY_CMD)
    handled_in: list[int] = []

    def answer(msg: WheelCommand) -> None:
        handled_in.append(threading.get_ident())
        answers.put(lambda seq: _cmd(msg.stamp_ns, seq))

    controller.subscribe(KEY_STATE, WheelCommand, answer)
    inbox = backend.queue(KEY_CMD, WheelCommand)
    return session, (backend, controller), backend.publisher(KEY_STATE), inbox, handled_in


@pytest.mark.parametrize("local", [False, True], ids=["zenoh", "local-routes"])
def test_inline_delivery_closes_the_loop_inside_put(local):
    session, buses, states, inbox, handled_in = _loop(inline=True, local=local)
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
    for key, value in leaves("transport/link/tx", TX):   # what rpoemu's own configs set
        assert json.loads(cfg.get_json(key)) == value, key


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
    with unused_endpoint() as ep, pytest.raises(BusError, match=ep):
        Bus.open(zenoh_config("client", connect=[ep]))


def test_a_peer_waits_for_its_links_and_gives_up_naming_them():
    with unused_endpoint() as ep, \
            pytest.raises(BusError, match=f"no link to every endpoint of .*{ep}"):
        Bus.open(zenoh_config("peer", connect=[ep]), link_timeout_s=0.5)
    first = Bus.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"]))
    ep = first.listening[0]
    assert ep.startswith("tcp/127.0.0.1:") and not ep.endswith(":0")   # the port it got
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


def _until(done, timeout_s: float = 10.0) -> bool:
    """Poll ``done()`` every 10 ms until it is true or the time is up; its last value."""
    deadline = time.monotonic() + timeout_s
    while not done() and time.monotonic() < deadline:
        time.sleep(0.01)
    return done()


@pytest.mark.parametrize("local", [False, True], ids=["zenoh", "local-routes"])
@pytest.mark.parametrize("inline", [True, False], ids=["inline", "queued"])
def test_a_raw_tap_hands_over_every_sample_in_order_inline_or_on_drain(inline, local):
    """Inline: the sink runs inside put. Queued: nothing reaches Python until ``drain``, then
    every sample in order, exact bytes (how the recorder gets its input), through Zenoh's
    queue or, with local routes, the tap's own."""
    session = zenoh.open(zenoh_config("peer"))
    bus = Bus(session, owns_session=False, inline=inline,
              local=LocalRoutes() if local else None)
    got: list[tuple[str, bytes]] = []
    try:
        tap = bus.subscribe_raw("rpoemu/test/**", lambda key, data: got.append((key, data)))
        pubs = [bus.publisher("rpoemu/test/a"), bus.publisher("rpoemu/test/b/c")]
        sent = [pubs[k % 2].put(lambda seq, k=k: _cmd(k, seq)) for k in range(300)]
        keys = [("rpoemu/test/a", "rpoemu/test/b/c")[k % 2] for k in range(300)]
        if inline:
            assert got == list(zip(keys, sent, strict=True)) and tap.drain() == 0
        else:
            assert got == []                          # queued, not in the publisher's thread
            n = [0]

            def drained() -> bool:
                n[0] += tap.drain(yield_every=16)
                return n[0] >= 300
            assert _until(drained) and n[0] == 300
            assert got == list(zip(keys, sent, strict=True))
    finally:
        bus.close()
        session.close()


def test_a_queued_tap_drops_and_counts_local_messages_past_its_bound(monkeypatch):
    """A stalled recorder must not stall the publisher (the backend's loop): past
    LOCAL_QUEUE, local messages are dropped and counted (the recorder faults on it)."""
    from rpoemu.runtime import raw_tap

    monkeypatch.setattr(raw_tap, "LOCAL_QUEUE", 5)
    session = zenoh.open(zenoh_config("peer"))
    bus = Bus(session, owns_session=False, local=LocalRoutes())
    got: list[str] = []
    try:
        tap = bus.subscribe_raw("rpoemu/test/**", lambda key, data: got.append(key))
        pub = bus.publisher(KEY_CMD)
        for k in range(8):
            pub.put(lambda seq, k=k: _cmd(k, seq))
        assert (tap.drain(), tap.dropped, got) == (5, 3, [KEY_CMD] * 5)
    finally:
        bus.close()
        session.close()


def _wait_matching(pub, timeout_s: float = 10.0) -> None:
    """Until Zenoh knows a subscriber in another session for this Zenoh publisher."""
    assert _until(lambda: pub.matching_status.matching, timeout_s), \
        f"no subscriber in another session for {pub.key_expr}"


def _wait_remote(pub) -> None:
    """Until our publisher (with local routes) knows a subscriber in another session."""
    assert _until(lambda: pub.remote), f"no subscriber in another session for {pub.key}"


def _linked_pair():
    """A session whose views share LocalRoutes, and another session linked to it."""
    session = zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"]))
    ep = listening_on(session)[0]
    routes = LocalRoutes()
    views = [Bus(session, owns_session=False, inline=True, local=routes) for _ in range(2)]
    return session, views, Bus.open(zenoh_config("peer", connect=[ep]))


def test_local_routes_hand_over_the_message_itself_once_and_zenoh_only_the_rest():
    """Views of one session sharing ``LocalRoutes`` (the embedded session): a local reader
    gets the very object the publisher built, once, not again through Zenoh; the recorder's
    tap gets the bytes that went on the bus; another session still gets every message, and
    what it publishes still reaches the local readers, decoded and validated."""
    session, (pub_view, sub_view), other = _linked_pair()
    got, raw, bad = [], [], []
    try:
        dec = sub_view.subscribe(KEY_CMD, WheelCommand, got.append, bad.append)
        sub_view.subscribe_raw("rpoemu/test/**", lambda key, data: raw.append((key, data)))
        remote = other.queue(KEY_CMD, WheelCommand)
        pub = pub_view.publisher(KEY_CMD)
        _wait_remote(pub)
        built, sent = [], []
        for k in range(20):
            def build(seq, k=k):
                built.append(_cmd(k, seq))
                return built[-1]
            sent.append(pub.put(build))
        assert len(got) == 20 and all(a is b for a, b in zip(got, built, strict=True))
        assert raw == [(KEY_CMD, d) for d in sent]
        assert [remote.get(timeout=5.0) for _ in range(20)] == built     # decoded there
        # the other session knows our subscribers (its probe, to other sessions only, does)
        _wait_matching(other.session.declare_publisher(
            KEY_CMD, allowed_destination=zenoh.Locality.REMOTE))
        from_other = other.publisher(KEY_CMD)
        for k in range(5):
            from_other.put(lambda seq, k=k: _cmd(100 + k, seq))
        other.session.put(KEY_CMD, b'{"stamp_ns": "soon"}')
        assert _until(lambda: len(got) >= 25 and dec.malformed >= 1)
        time.sleep(0.3)                                  # nothing else may come, not twice
        assert [m.stamp_ns for m in got] == [*range(20), *range(100, 105)]
        assert [k for k, _ in raw] == [KEY_CMD] * 26       # the tap logs the bad one too
        assert dec.malformed == 1 and bad and "WheelCommand: 20 bytes" in bad[0]
        # the other session's reader has its own session's five, nothing from us twice
        assert [remote.get(timeout=5.0).stamp_ns for _ in range(5)] == [*range(100, 105)]
        assert remote.empty()
    finally:
        other.close()
        pub_view.close()
        sub_view.close()
        session.close()


def test_a_routed_publisher_puts_to_zenoh_only_while_another_session_subscribes():
    """With local routes, Zenoh's put is skipped while no other session subscribes (a local
    reader does not count); a remote subscriber turns it on and gets what follows; its
    undeclaration turns it off again. The local reader gets every message throughout."""
    session, (pub_view, sub_view), other = _linked_pair()
    local, zenoh_puts = [], []

    class Counting:                            # the real Zenoh publisher, its puts counted
        def __init__(self, zpub) -> None:
            self.zpub = zpub

        def put(self, data) -> None:
            zenoh_puts.append(data)
            self.zpub.put(data)

    try:
        sub_view.subscribe(KEY_CMD, WheelCommand, local.append)
        pub = pub_view.publisher(KEY_CMD)
        pub._pub = Counting(pub._pub)
        time.sleep(0.3)                        # a wrongly matching local reader would show
        assert pub.remote is False
        pub.put(lambda seq: _cmd(0, seq))
        assert zenoh_puts == []
        remote = other.queue(KEY_CMD, WheelCommand)
        _wait_remote(pub)
        sent = [pub.put(lambda seq, k=k: _cmd(k, seq)) for k in range(1, 4)]
        assert zenoh_puts == sent
        assert [remote.get(timeout=5.0).stamp_ns for _ in range(3)] == [1, 2, 3]
        other.close()
        assert _until(lambda: pub.remote is False)
        pub.put(lambda seq: _cmd(4, seq))
        assert zenoh_puts == sent
        assert [m.stamp_ns for m in local] == [0, 1, 2, 3, 4]
    finally:
        other.close()
        pub_view.close()
        sub_view.close()
        session.close()


def test_a_local_message_of_the_wrong_type_is_counted_as_malformed():
    session = zenoh.open(zenoh_config("peer"))
    routes = LocalRoutes()
    a, b = (Bus(session, owns_session=False, inline=True, local=routes) for _ in range(2))
    got, bad = [], []
    try:
        dec = b.subscribe(KEY_CMD, LegCommand, got.append, bad.append)
        a.publisher(KEY_CMD).put(lambda seq: _cmd(1, seq))       # a WheelCommand
        assert got == [] and dec.malformed == 1
        assert bad == [f"{KEY_CMD}: expected a LegCommand, got a WheelCommand"]
    finally:
        a.close()
        b.close()
        session.close()


def test_local_routes_follow_declarations_and_a_failing_reader_stops_no_other():
    """A reader declared after the publisher is routed to; an undeclared one no longer, and
    only it (two taps with the very same sink); a reader that raises gets the publisher's
    ``put`` to raise DeliveryError naming the key and the cause (so the publishing node, and
    the session, fault: nothing is dropped in silence), after the others, and the other
    sessions, got the message."""
    session, (a, b), other = _linked_pair()
    late, after = [], []
    try:
        remote = other.queue(KEY_STATE, WheelCommand)
        pub = a.publisher(KEY_STATE)
        _wait_remote(pub)

        def fail(msg) -> None:
            raise RuntimeError("a reader's bug")

        b.subscribe(KEY_STATE, WheelCommand, fail)
        def sink(key: str, msg, data: bytes) -> None:
            late.append(key)

        def from_outside(key: str, data: bytes) -> None:
            late.append(f"outside {key}")

        tap = b.subscribe_raw(KEY_STATE, from_outside, sink)
        b.subscribe_raw(KEY_STATE, from_outside, sink)            # the same sink, twice
        b.subscribe(KEY_STATE, WheelCommand, after.append)
        with pytest.raises(DeliveryError, match=f"a reader of {KEY_STATE} in this process "
                           "failed: RuntimeError: a reader's bug") as raised:
            pub.put(lambda seq: _cmd(1, seq))
        assert isinstance(raised.value.__cause__, RuntimeError)
        assert late == [KEY_STATE, KEY_STATE] and [m.stamp_ns for m in after] == [1]
        assert remote.get(timeout=5.0).stamp_ns == 1
        b.undeclare(tap.subscriber)
        with pytest.raises(DeliveryError):
            pub.put(lambda seq: _cmd(2, seq))
        assert late == [KEY_STATE] * 3 and [m.stamp_ns for m in after] == [1, 2]
        assert remote.get(timeout=5.0).stamp_ns == 2
        a.undeclare(pub._pub)
        assert pub.local == ()
    finally:
        other.close()
        a.close()
        b.close()
        session.close()


def test_every_key_is_put_as_docs_keys_md_says_and_none_blocks():
    """The delivery table of docs/keys.md is the key table's (runtime/keys.py), and the
    publishers the bus declares carry it: DROP for every key, the priority given."""
    import re

    from rpoemu.runtime.keys import TOPICS, Keys

    doc = {m.group(1): (m.group(2), m.group(3) == "yes") for m in re.finditer(
        r"^\| `([^`]+)` \| ([A-Z_]+) \| (yes|no) \|$",
        (REPO / "docs" / "keys.md").read_text(), re.M)}
    assert doc == {leaf: (d.priority, d.express) for leaf, (_, d) in TOPICS.items()}
    keys = Keys("rig")
    session = zenoh.open(zenoh_config("peer"))
    bus = Bus(session, owns_session=False)
    try:
        for leaf in TOPICS:
            key = f"{keys.prefix}/{leaf.replace('*', 'backend')}"
            pub = bus.publisher(key)._pub
            assert pub.congestion_control == zenoh.CongestionControl.DROP, key
            assert pub.priority == getattr(zenoh.Priority, doc[leaf][0]), key
    finally:
        bus.close()
        session.close()


_FROZEN_SUBSCRIBER = """
import time, zenoh
from rpoemu.runtime.zenoh_setup import listening_on, zenoh_config
s = zenoh.open(zenoh_config("peer", listen=["tcp/127.0.0.1:0"]))
sub = s.declare_subscriber("rpoemu/rig/**", lambda sample: None)
print(listening_on(s)[0], flush=True)
time.sleep(600)
"""


def test_a_put_does_not_block_on_a_frozen_subscriber():
    """A peer that subscribes, then is frozen (SIGSTOP): its link fills, and with Zenoh's
    BLOCK every later put waited on it (a frozen recorder stalled the backend's loop). Now
    the puts go on: of 10000 reference windows of ~3.6 KB (36 MB, far past the kernel's
    socket buffers and the link's queue) none takes 0.5 s (with BLOCK one waited Zenoh's
    ``wait_before_close``, 5 s by default, then the link was closed)."""
    import signal
    import subprocess
    import sys
    import time

    frozen = subprocess.Popen([sys.executable, "-c", _FROZEN_SUBSCRIBER],
                              stdout=subprocess.PIPE, text=True)
    try:
        endpoint = frozen.stdout.readline().strip()
        assert endpoint.startswith("tcp/127.0.0.1:"), endpoint
        bus = Bus.open(zenoh_config("peer", connect=[endpoint]))
        try:
            pub = bus.publisher("rpoemu/rig/base/ref", BaseReference)
            window = [[0.5, 0.25, 0.125]] * 50
            msg = BaseReference(stamp_ns=0, seq=0, period_ns=1_000_000, pose_m_rad=window,
                                velocity_m_s_rad_s=window, acceleration_m_s2_rad_s2=window)
            assert len(encode(msg)) > 3000
            deadline = time.monotonic() + 5.0
            while not pub.remote and time.monotonic() < deadline:
                time.sleep(0.01)
            frozen.send_signal(signal.SIGSTOP)
            slowest_s = 0.0
            for _ in range(10000):
                t0 = time.monotonic()
                pub.put(lambda seq: msg)
                slowest_s = max(slowest_s, time.monotonic() - t0)
            assert slowest_s < 0.5, f"a put blocked {slowest_s:.2f} s on the frozen subscriber"
        finally:
            frozen.kill()                # first: a close would wait on the frozen link
            frozen.wait()
            bus.close()
    finally:
        frozen.kill()
        frozen.wait()
