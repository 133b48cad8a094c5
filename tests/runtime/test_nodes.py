"""Node state around the supervisor's liveliness token (Zenoh runs the status subscriber and
the token watcher on two threads, so these drive both orders of their callbacks directly),
and reference windows between the reference node and a controller."""

from __future__ import annotations

import numpy as np
import pytest
import zenoh

from rpoemu.control.base_dynamic import DynamicBaseController
from rpoemu.runtime import convert
from rpoemu.runtime.bus import Bus
from rpoemu.runtime.messages import BaseReference, EStop, Heartbeat, SessionStatus, WheelCommand
from rpoemu.runtime.nodes.backend import BackendNode
from rpoemu.runtime.nodes.base import Node
from rpoemu.runtime.nodes.controllers import BaseControllerNode
from rpoemu.runtime.nodes.reference import AHEAD_LOCKSTEP, WINDOW_PERIODS, ReferenceNode
from rpoemu.runtime.zenoh_setup import zenoh_config
from rpoemu.signals import BaseReference as BaseRef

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


def _beat(k: int, period_ns: int) -> Heartbeat:
    return Heartbeat(stamp_ns=k * period_ns, seq=0, node="backend", wall_ns=0)


def test_reference_windows_have_fixed_boundaries_whatever_the_beats(make_setup, bus):
    setup = make_setup(duration=5.0)
    node = ReferenceNode(setup, bus)
    got = bus.queue(setup.keys.base_ref, BaseReference)
    node._on_status(_status("running"))
    p = setup.period_ns
    for k in (3, 1234, 1240, setup.steps):         # beats at arbitrary periods
        node.handle("beat", _beat(k, p))
        if k == 3:                                 # only what the first beat makes due
            assert node.k == -(-(3 + AHEAD_LOCKSTEP + 1) // WINDOW_PERIODS) * WINDOW_PERIODS
    n_windows = -(-(setup.steps + 1) // WINDOW_PERIODS)
    assert node.k == setup.steps + 1 and node.base_pub.seq == node.plate_pub.seq == n_windows
    windows = [got.get(timeout=5) for _ in range(n_windows)]
    stamps = [w.stamp_of(i) for w in windows for i in range(len(w.pose_m_rad))]
    assert stamps == [k * p for k in range(setup.steps + 1)]
    assert all(w.stamp_ns % (WINDOW_PERIODS * p) == 0 for w in windows)
    assert [w.pose_m_rad for w in windows[:2]] == \
        [setup.playback.base_pos[k:k + WINDOW_PERIODS].tolist() for k in (0, WINDOW_PERIODS)]


def test_a_controller_waits_for_the_window_that_holds_its_state_s_reference(make_setup, bus):
    setup = make_setup()
    node = BaseControllerNode(setup, bus)
    cmds = bus.queue(setup.keys.base_cmd, WheelCommand)
    p, b, n = setup.period_ns, setup.playback, WINDOW_PERIODS
    k0 = 20 * n                                    # mid-flight: the samples differ
    q_b, v_b, _, _ = setup.initial_state()
    qd_b = np.concatenate([v_b, np.zeros(9)])
    states = [convert.base_state_msg((k0 + j) * p, j, q_b + 0.001 * j, qd_b, [0.0] * 6,
                                     [0.0] * 6) for j in range(n + 2)]
    window = BaseReference(stamp_ns=k0 * p, seq=0, period_ns=p,
                           pose_m_rad=b.base_pos[k0:k0 + n].tolist(),
                           velocity_m_s_rad_s=b.base_vel[k0:k0 + n].tolist(),
                           acceleration_m_s2_rad_s2=b.base_acc[k0:k0 + n].tolist())
    for s in states[:3]:                           # states first: nothing to compute yet
        node.handle("base_state", s)
    assert node.computed == 0
    node.handle("base_ref", window)
    assert node.computed == 3 and node.sim_ns == (k0 + 2) * p
    for s in states[3:]:
        node.handle("base_state", s)
    assert node.computed == n                      # the last two wait for the next window
    assert sorted(node.waiting) == [(k0 + n) * p, (k0 + n + 1) * p]
    # each command answers its own sample of the window: the plan's, period k0 + j
    ctrl = DynamicBaseController(setup.rig.controller_base_model, setup.rig.base_controller)
    for j in range(n):
        k = k0 + j
        want = ctrl.step(k * p, BaseRef(b.base_pos[k], b.base_vel[k], b.base_acc[k]),
                         convert.base_measurement(states[j]))
        got = cmds.get(timeout=5)
        assert got.stamp_ns == (k0 + j) * p and got.values == want.values.tolist()
    assert len({tuple(r) for r in window.velocity_m_s_rad_s}) > 1
    k1 = k0 + n                                    # the next window frees the last two
    node.handle("base_ref", BaseReference(
        stamp_ns=k1 * p, seq=1, period_ns=p, pose_m_rad=b.base_pos[k1:k1 + n].tolist(),
        velocity_m_s_rad_s=b.base_vel[k1:k1 + n].tolist(),
        acceleration_m_s2_rad_s2=b.base_acc[k1:k1 + n].tolist()))
    assert node.computed == n + 2 and not node.waiting
    for j in (n, n + 1):
        k = k0 + j
        want = ctrl.step(k * p, BaseRef(b.base_pos[k], b.base_vel[k], b.base_acc[k]),
                         convert.base_measurement(states[j]))
        assert cmds.get(timeout=5).values == want.values.tolist()


def test_a_window_that_does_not_fit_the_session_s_periods_is_reported_not_used(make_setup,
                                                                              bus):
    setup = make_setup()
    node = BaseControllerNode(setup, bus)
    p, b = setup.period_ns, setup.playback
    q_b, v_b, _, _ = setup.initial_state()
    node.handle("base_state", convert.base_state_msg(0, 0, q_b, np.concatenate(
        [v_b, np.zeros(9)]), [0.0] * 6, [0.0] * 6))
    for period_ns, stamp_ns in ((p // 2, 0), (p, p // 3)):
        node.handle("base_ref", BaseReference(
            stamp_ns=stamp_ns, seq=0, period_ns=period_ns, pose_m_rad=b.base_pos[:4].tolist(),
            velocity_m_s_rad_s=b.base_vel[:4].tolist(),
            acceleration_m_s2_rad_s2=b.base_acc[:4].tolist()))
    assert node.computed == 0 and node.malformed == 2 and list(node.waiting) == [0]
    assert [node.inbox.get_nowait()[0] for _ in range(2)] == ["_malformed"] * 2


class _EarlyNode(Node):
    """A direct node whose subscription delivers inside its own ``declare``, before the
    attribute its handler uses exists (as the reference node's heartbeat could on a busy
    peer mesh: "'ReferenceNode' object has no attribute 'seen'")."""

    name = "early"
    direct = True

    def declare(self) -> None:
        key = self.keys.heartbeat("test")
        self.bus.subscribe(key, Heartbeat, self.inbox_sink("beat"))
        self.bus.publisher(key).put(lambda seq: Heartbeat(stamp_ns=7, seq=seq, node="test",
                                                          wall_ns=0))
        self.seen: list[int] = []

    def handle(self, topic, msg) -> None:
        if topic == "beat":
            self.seen.append(msg.stamp_ns)


def test_a_direct_node_queues_what_comes_before_it_is_declared(make_setup):
    from rpoemu.runtime.clock import monotonic_ns, sleep_s
    from rpoemu.runtime.local_routes import LocalRoutes

    session = zenoh.open(zenoh_config("peer"))
    bus = Bus(session, owns_session=False, inline=True, local=LocalRoutes())
    try:
        node = _EarlyNode(make_setup(), bus)
        assert node.seen == [] and not node.tripped      # not handled in the callback
        node.start()
        deadline = monotonic_ns() + 5_000_000_000
        while node.seen != [7] and monotonic_ns() < deadline:
            sleep_s(0.01)
        assert node.seen == [7] and not node.tripped     # handled once declared, no fault
        node.stop()
        node.join()
    finally:
        bus.close()
        session.close()


def test_the_recorder_faults_on_messages_the_bus_dropped(make_setup, tmp_path):
    """Zenoh's DROP delivery (keys.Delivery) loses a slow subscriber's copy without a word:
    the recorder counts the jump in a key's seq (here 3 and 4 never came) and faults; a stray
    low seq (a second publisher's) is no loss; the e-stop, which every node puts, is not
    counted."""
    from rpoemu.errors import RecordingError
    from rpoemu.runtime.nodes.recorder import RecorderNode

    setup = make_setup("gaps.mcap")
    session = zenoh.open(zenoh_config("peer"))
    rec = RecorderNode(setup, Bus(session, owns_session=False))
    key = setup.keys.heartbeat("backend")
    try:
        for seq in (0, 1, 2, 0, 2):
            rec.record_local(key, Heartbeat(stamp_ns=0, seq=seq, node="backend", wall_ns=0), b"{}")
        for seq in (0, 7, 3):
            rec.record_local(setup.keys.estop, EStop(stamp_ns=0, seq=seq, source="x", reason=""),
                             b"{}")
        assert rec.error is None and rec.lost == 0
        rec.record_local(key, Heartbeat(stamp_ns=0, seq=5, node="backend", wall_ns=0), b"{}")
        assert rec.lost == 2
        with pytest.raises(RecordingError, match=f"{key} seq 3 to 4"):
            rec.tick()
    finally:
        rec.finish()
        session.close()


def test_a_node_ends_the_session_when_the_supervisor_stops_beating(make_setup, bus):
    """A frozen supervisor keeps its token (Zenoh's lease outlives it, a router keeps it): a
    node judges it by its heartbeats, and past the beat deadline it is lost."""
    from rpoemu.runtime.clock import monotonic_ns

    setup = make_setup()
    node = ReferenceNode(setup, bus)
    node._on_supervisor_token(KEY, True)
    node._on_status(_status("running"))
    now = monotonic_ns()
    node._watch_supervisor(now + round(0.9 * setup.beat_deadline_s * 1e9))
    assert node.session_state == "running"
    node._on_supervisor_beat(Heartbeat(stamp_ns=0, seq=0, node="supervisor", wall_ns=0))
    node._watch_supervisor(monotonic_ns() + round(1.1 * setup.beat_deadline_s * 1e9))
    assert node.session_state == "faulted"
    assert node.session_reason == ("supervisor lost (supervisor silent: no heartbeat for 2 s "
                                   "(its process or thread is stuck))")
