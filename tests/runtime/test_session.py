"""The embedded session over real Zenoh peers: runs, records, is deterministic, is safe."""

from __future__ import annotations

import json
import math
import threading
from collections import Counter

import numpy as np
import pytest

from rpoemu.runtime.analysis import VIEWERS, summarize
from rpoemu.runtime.mcap_log import metadata_of, read_log
from rpoemu.runtime.nodes.backend import BackendNode
from rpoemu.runtime.nodes.controllers import BaseControllerNode
from rpoemu.runtime.nodes.reference import WINDOW_PERIODS
from rpoemu.runtime.session import run_embedded
from tests.runtime.conftest import physics_messages


def test_a_session_runs_and_its_log_reads_back(make_setup):
    setup = make_setup()
    r = run_embedded(setup, progress=False)
    assert r.state == "done", r.reason
    s = summarize(r.mcap)
    n = setup.steps
    by = s["messages_by_type"]
    assert by["rpoemu.BaseState"] == n + 1 and by["rpoemu.PlatformState"] == n + 1
    assert by["rpoemu.WheelCommand"] >= n and by["rpoemu.LegCommand"] >= n
    # references travel in windows of fixed boundaries, each period in exactly one
    windows = -(-(n + 1) // WINDOW_PERIODS)
    assert by["rpoemu.BaseReference"] == by["rpoemu.PlatformReference"] == windows
    assert s["base_samples"] == s["stewart_samples"] == n + 1
    assert s["malformed"] == 0 and s["missed_command_periods"] == 0
    assert s["base_pos_err_max_m"] < 0.01 and s["stewart_pos_err_max_m"] < 1e-4
    meta = metadata_of(r.mcap)
    assert len(meta["trajectory_sha256"]) == 64 and "[base.geometry]" in meta["rig_toml"]
    assert "[split]" in meta["session_toml"] and meta["rpoemu_version"] and meta["git_commit"]
    ref_stamps, base_of, counts = [], {}, Counter()
    refs: dict[str, dict[int, list[float]]] = {"BaseReference": {}, "PlatformReference": {}}
    states: dict[str, list] = {"BaseState": [], "PlatformState": []}
    for topic, schema, _, _, msg in read_log(r.mcap):   # CRC-validated, decoded by schema
        counts[schema] += 1
        if topic in VIEWERS:                            # Foxglove's (tests/viz)
            continue
        assert msg is not None and schema == f"rpoemu.{type(msg).__name__}"
        name = type(msg).__name__
        if name in refs:
            refs[name].update((msg.stamp_of(i), p) for i, p in enumerate(msg.pose_m_rad))
        if name in states:
            states[name].append((msg.stamp_ns, msg.pose_m_rad))
        if schema == "rpoemu.BaseReference":
            assert msg.stamp_ns % (WINDOW_PERIODS * setup.period_ns) == 0
            ref_stamps += [msg.stamp_of(i) for i in range(len(msg.pose_m_rad))]
        elif schema in ("rpoemu.BaseState", "rpoemu.PlatformState"):
            pose = msg.pose_m_rad if schema == "rpoemu.BaseState" else msg.base_pose_m_rad
            rate = msg.velocity_m_s_rad_s if schema == "rpoemu.BaseState" else \
                msg.base_velocity_m_s_rad_s
            base_of.setdefault(msg.stamp_ns, []).append((pose, rate))
    assert ref_stamps == [k * setup.period_ns for k in range(n + 1)]
    # the base's motion in PlatformState (the Stewart controller's only input) is BaseState's
    assert len(base_of) == n + 1 and all(len(v) == 2 and v[0] == v[1] for v in base_of.values())
    assert len({tuple(v[0][0]) for v in base_of.values()}) > n // 2      # and it moves
    # the summary (one batched pass of rpoemu.log) against these messages one by one
    assert s["messages_by_type"] == dict(counts)
    for part, (ref, state, n_pos, i_yaw) in {
            "base": ("BaseReference", "BaseState", 2, 2),
            "stewart": ("PlatformReference", "PlatformState", 3, 5)}.items():
        pairs = [(refs[ref][t], p) for t, p in states[state]]
        e = [math.dist(a[:n_pos], b[:n_pos]) for a, b in pairs]
        yaw = max(abs(math.remainder(a[i_yaw] - b[i_yaw], math.tau)) for a, b in pairs)
        assert s[f"{part}_samples"] == len(pairs) == n + 1
        assert s[f"{part}_pos_err_rms_m"] == pytest.approx(
            math.sqrt(sum(x * x for x in e) / len(e)), rel=1e-6)     # kept as float32
        assert s[f"{part}_pos_err_max_m"] == pytest.approx(max(e), rel=1e-6) and max(e) > 0
        assert s[f"{part}_yaw_err_max_rad"] == pytest.approx(yaw, rel=1e-6, abs=1e-300)
    # the file-order reader (the summary's) gives the same messages, decoded the same way
    ordered = [(t, sc, lt, d, m) for t, sc, lt, d, m in read_log(r.mcap)]
    in_file = list(read_log(r.mcap, log_time_order=False))
    assert len(in_file) == len(ordered) > 4 * n
    assert sorted(in_file, key=lambda x: (x[0], x[2], x[3])) == \
        sorted(ordered, key=lambda x: (x[0], x[2], x[3]))


def test_lockstep_is_deterministic_and_transport_independent(make_setup):
    a = run_embedded(make_setup("a.mcap"), progress=False)
    b = run_embedded(make_setup("b.mcap"), progress=False)
    c = run_embedded(make_setup("c.mcap"), bus="mesh", progress=False)
    assert a.state == b.state == c.state == "done"
    assert a.exit_code == b.exit_code == c.exit_code == 0
    for r in (a, b, c):                      # nothing substituted for a command
        assert summarize(r.mcap)["missed_command_periods"] == 0
        # the end's time is the plan's (1.5 s), not the last 10 Hz heartbeat before it
        assert r.ended_s == pytest.approx(1.5, abs=1e-9)
    pa, pb, pc = physics_messages(a.mcap), physics_messages(b.mcap), physics_messages(c.mcap)
    assert len(pa) > 6 * 1000
    assert pa == pb == pc


class _SlowHostBaseController(BaseControllerNode):
    """A controller on a loaded host: once, at 0.3 s of session time, its command comes
    0.6 s of wall time late (three times the old 0.2 s lockstep wait)."""

    def compute(self, ref, state):
        from rpoemu.runtime.clock import sleep_s

        if self.sim_ns == 300_000_000:
            sleep_s(0.6)
        super().compute(ref, state)


def test_lockstep_waits_for_a_late_command_and_the_physics_do_not_change(make_setup):
    """In lockstep nothing is substituted for a late command: it is waited for, so a loaded
    machine gives the same physics, byte for byte, as an idle one."""
    a = run_embedded(make_setup("a.mcap"), progress=False)
    # on its own session (a mesh): the late command comes from another thread, so the
    # backend really waits for it (on the shared bus it would be computed inside the put)
    b = _run_with(make_setup("b.mcap"), {"base_controller": _SlowHostBaseController},
                  bus="mesh")
    assert a.state == b.state == "done", b.reason
    assert summarize(b.mcap)["missed_command_periods"] == 0
    assert physics_messages(a.mcap) == physics_messages(b.mcap)


WATCHDOG_KINDS = {"command_watchdog", "state_watchdog"}
"""The watchdogs' events (README, "Timing words"): each is a deadline missed."""


def _timing_from_the_log(path, setup) -> dict:
    """The summary's timing words held to what the log's own records say: the backend's end
    counts (its lateness histogram), the commands' stamps and the watchdogs' events."""
    s = summarize(path)
    log = list(read_log(path))
    events = [m for _, sc, _, _, m in log if sc == "rpoemu.SessionEvent"]
    raw = json.loads([e for e in events if e.kind in ("finished", "stopped")][-1].text)
    edges, counts = raw["lateness_hist_us"]["edges"], raw["lateness_hist_us"]["counts"]
    assert sum(counts) == raw["steps"] == s["steps"] > 0
    # the percentiles lie in the histogram's bins of their order statistics
    lows = np.repeat(edges, counts)
    highs = np.repeat([*edges[1:], math.inf], counts)
    for q, key in ((0.5, "jitter_p50_us"), (0.99, "jitter_p99_us"), (1.0, "jitter_max_us")):
        i = q * (len(lows) - 1)
        assert lows[math.floor(i)] <= s[key] < highs[math.ceil(i)], (key, s[key], counts)
    # an overrun wakes more than one period late
    period_us = setup.period_ns / 1e3
    bins = list(zip(edges, [*edges[1:], math.inf], counts, strict=True))
    assert sum(c for lo, _, c in bins if lo >= period_us) <= s["overruns"] \
        <= sum(c for _, hi, c in bins if hi > period_us)
    # a period whose command is not in the log at all was stepped without it
    stamps = {sc: {m.stamp_ns for _, t, _, _, m in log if t == sc}
              for sc in ("rpoemu.WheelCommand", "rpoemu.LegCommand")}
    unanswered = sum(any(k * setup.period_ns not in got for got in stamps.values())
                     for k in range(s["steps"]))
    assert s["missed_command_periods"] >= unanswered
    # a late period is one with a missed command or an overrun, counted once
    assert max(s["missed_command_periods"], s["overruns"]) <= s["late_periods"] \
        <= s["missed_command_periods"] + s["overruns"]
    trips = sum(e.kind in WATCHDOG_KINDS for e in events)
    assert s["watchdog_trips"] == trips
    assert s["deadline_misses"] == s["late_periods"] + trips
    return {**s, "unanswered": unanswered, "loop_wall_s": raw["loop_wall_s"]}


def test_realtime_clock_reports_deadlines_and_jitter(make_setup):
    """Pacing and its statistics. The watchdog is widened to 200 ms here: on a loaded 2-core
    machine a scheduling hiccup can exceed 20 ms, and the watchdogs have their own tests."""
    setup = make_setup(duration=1.0, realtime=True)
    setup.watchdog_periods = 200
    r = run_embedded(setup, progress=False)
    assert r.state == "done", r.reason
    assert 0.9 < r.wall_s                                   # paced, not as fast as possible
    s = _timing_from_the_log(r.mcap, setup)
    assert s["jitter_max_us"] >= s["jitter_p99_us"] >= s["jitter_p50_us"] >= 0
    assert s["steps"] == setup.steps and s["unanswered"] == 0 and s["watchdog_trips"] == 0
    assert s["loop_wall_s"] >= setup.steps * setup.period_ns * 1e-9     # never early
    assert s["session_s"] == pytest.approx(setup.steps * setup.period_ns * 1e-9)


class _SilentBaseController(BaseControllerNode):
    """A faulty controller: alive, but stops commanding after 0.3 s of session time."""

    def compute(self, ref, state):
        if self.sim_ns < 300_000_000:
            super().compute(ref, state)


class _DivergingBaseController(BaseControllerNode):
    """A controller whose law blows up after 0.3 s of session time (NaN volts)."""

    def reset(self) -> None:
        super().reset()
        step = self.ctrl.step

        def diverging(t_ns, ref, meas):
            cmd = step(t_ns, ref, meas)
            return cmd if t_ns < 300_000_000 else type(cmd)(cmd.mode, np.full(6, np.nan))
        self.ctrl.step = diverging


class _StalledBackend(BackendNode):
    """A faulty backend: alive (its token stays), but hangs after 0.3 s of session time."""

    def publish(self, k, s):
        from rpoemu.runtime.clock import sleep_s

        if k * self.setup.period_ns > 300_000_000:
            while not self.stop_flag.is_set():
                sleep_s(0.05)
            return
        super().publish(k, s)


def _run_with(setup, replace: dict, during=None, bus: str = "shared"):
    from rpoemu.runtime import session as sess
    from rpoemu.runtime.nodes import NODES

    saved = dict(NODES)
    try:
        for name, cls in replace.items():
            NODES[name] = (cls.__module__, cls.__name__)
        if during is not None:
            threading.Timer(0.0, during).start()
        return sess.run_embedded(setup, bus=bus, progress=False)
    finally:
        NODES.clear()
        NODES.update(saved)


def _events(path):
    """The summary's events (read in file order, then sorted): in log-time order, exactly as
    the ordered reader gives them."""
    got = [(e["node"], e["kind"]) for e in summarize(path)["events"]]
    assert got == [(m.node, m.kind) for _, s, _, _, m in read_log(path)
                   if s == "rpoemu.SessionEvent"]
    return got


def test_lockstep_without_commands_faults_at_the_liveness_deadline_and_brakes(make_setup):
    """Lockstep: the backend waits for the missing command (no substitute), up to the
    liveness deadline of wall time; then the session faults naming the missing command, and
    the backend brakes (0 V on every wheel) for stop_duration_s."""
    from rpoemu.runtime.clock import monotonic_ns

    setup = make_setup(duration=3.0)
    setup.liveness_s = 1.0
    t0 = monotonic_ns()
    r = _run_with(setup, {"base_controller": _SilentBaseController})
    assert (monotonic_ns() - t0) * 1e-9 > setup.liveness_s          # it did wait
    assert r.state == "faulted" and r.exit_code == 1
    assert r.reason.startswith("backend: command_watchdog: lockstep: no WheelCommand for "
                               "t = 0.300 s within the liveness deadline of 1 s"), r.reason
    assert ("backend", "command_watchdog") in _events(r.mcap)
    s = summarize(r.mcap)
    assert s["missed_command_periods"] == 0                  # nothing was substituted
    states = {lt: m for t, sc, lt, d, m in read_log(r.mcap) if sc == "rpoemu.BaseState"}
    braking = [m.motor_voltages_V for lt, m in states.items() if lt > 300_000_000]
    assert len(braking) == round(setup.stop_duration_s * 1e9 / setup.period_ns)
    assert np.allclose(braking, 0.0)
    assert max(states) == 300_000_000 + round(setup.stop_duration_s * 1e9)


def test_realtime_backend_without_commands_holds_zero_torque_and_reports(make_setup):
    """Realtime: a command not in by its period's end is a deadline miss; after
    watchdog_periods of them the wheels get zero torque and the session faults."""
    setup = make_setup(duration=1.5, realtime=True)
    r = _run_with(setup, {"base_controller": _SilentBaseController})
    assert r.state == "faulted" and "command_watchdog" in r.reason, r.reason
    assert ("backend", "command_watchdog") in _events(r.mcap)
    s = _timing_from_the_log(r.mcap, setup)
    assert s["missed_command_periods"] >= s["unanswered"] >= setup.watchdog_periods
    assert s["watchdog_trips"] >= 1 and s["deadline_misses"] > s["late_periods"]
    volts = [m.motor_voltages_V for t, sc, lt, d, m in read_log(r.mcap)
             if sc == "rpoemu.BaseState" and lt > 0.4e9]
    assert volts and np.allclose(volts, 0.0)


def test_a_nan_command_is_refused_at_its_source_and_the_session_brakes(make_setup):
    """JSON has no NaN (msgspec writes null): the command is not sent at all, whether its
    readers are in the process or not; the controller faults, the session stops on the
    e-stop, and the log holds only valid messages."""
    setup = make_setup(duration=3.0)
    r = _run_with(setup, {"base_controller": _DivergingBaseController})
    assert r.state == "faulted" and "NonFiniteError" in r.reason and "WheelCommand" in r.reason
    s = summarize(r.mcap)
    assert s["malformed"] == 0
    # one report: the states that keep coming while the backend brakes do not fault again
    assert [e["node"] for e in s["events"] if e["kind"] == "fault"] == ["base_controller"]
    log = list(read_log(r.mcap))
    cmds = [m.stamp_ns for _, sc, _, _, m in log if sc == "rpoemu.WheelCommand"]
    assert cmds and max(cmds) < 300_000_000                   # nothing after the blow-up
    assert any(sc == "rpoemu.EStop" for _, sc, _, _, _ in log)
    stop = next(m for _, sc, _, _, m in log if sc == "rpoemu.SessionEvent" and
                m.kind == "estop")
    states = [m for _, sc, lt, _, m in log if sc == "rpoemu.BaseState" and lt > stop.stamp_ns]
    assert states and all(v == [0.0] * 6 for v in (m.motor_voltages_V for m in states))


@pytest.mark.parametrize("realtime", [False, True], ids=["lockstep", "realtime"])
def test_a_hung_backend_stops_the_session(make_setup, realtime):
    """The backend's loop hangs at 0.3 s, its token up. Realtime: the controllers' state
    watchdog (20 periods) speaks first; lockstep (liveness 10 s, the default: the state
    watchdog would wait 20 s): the supervisor names the backend silent once its heartbeats
    have been missing for the lockstep beat deadline, 2 s (setup.BEAT_DEADLINE_S)."""
    setup = make_setup(duration=3.0, realtime=realtime)
    setup.end_timeout_s = 2.0
    assert setup.liveness_s == 10.0
    r = _run_with(setup, {"backend": _StalledBackend})
    assert r.state == "faulted"
    # the hung backend never confirms its drives' stop: the outcome says so
    assert r.reason.endswith("the backend did not end within 2 s of the session's end: its "
                             "drives' stop is not confirmed"), r.reason
    kinds = _events(r.mcap)
    if realtime:
        assert ("base_controller", "state_watchdog") in kinds or \
            ("stewart_controller", "state_watchdog") in kinds
    else:
        assert r.reason.startswith("backend silent: no heartbeat for 2 s"), r.reason
    assert any(s == "rpoemu.EStop" for _, s, _, _, _ in read_log(r.mcap))


def _keeping_nodes(node_class, made: dict):
    """A ``node_class`` that keeps each node it builds, and its bus, in ``made``."""
    def spy(name):
        cls = node_class(name)

        def build(setup_, bus):
            node = cls(setup_, bus)
            made[name] = (node, bus)
            return node
        return build
    return spy


def _until_session_time(made: dict, sim_ns: int) -> None:
    """Wait until the backend's clock passed ``sim_ns``: events timed in session time, not
    wall time, land mid-session however fast the loop runs."""
    from rpoemu.runtime.clock import monotonic_ns, sleep_s

    deadline = monotonic_ns() + 60_000_000_000
    while "backend" not in made or made["backend"][0].sim_ns < sim_ns:
        assert monotonic_ns() < deadline, f"the session never reached {sim_ns * 1e-9} s"
        sleep_s(0.005)


def test_estop_stops_the_backend_within_one_period(make_setup):
    """An operator's e-stop, published on the bus mid-run: the very next period brakes."""
    from rpoemu.runtime import session as sess
    from rpoemu.runtime.messages import EStop

    setup = make_setup(duration=20.0)
    made: dict = {}

    def press_estop():
        _until_session_time(made, 1_000_000_000)
        pub = made["supervisor"][1].publisher(setup.keys.estop)
        pub.put(lambda seq: EStop(stamp_ns=0, seq=seq, source="test", reason="operator"))

    original = sess.node_class
    sess.node_class = _keeping_nodes(original, made)
    try:
        threading.Thread(target=press_estop, daemon=True).start()
        r = sess.run_embedded(setup, progress=False)
    finally:
        sess.node_class = original
    # an operator's stop is no fault: the session ends "stopped", and not as a success
    assert r.state == "stopped" and r.reason == "e-stop from test: operator", r.reason
    assert r.exit_code == 1
    log = list(read_log(r.mcap))
    statuses = [m.state for _, sc, _, _, m in log if sc == "rpoemu.SessionStatus"]
    assert statuses == ["armed", "running", "stopping", "stopped"]
    estop_event = next(m for t, s, lt, d, m in log if s == "rpoemu.SessionEvent"
                       and m.kind == "estop")
    k = int(round(estop_event.stamp_ns / setup.period_ns))
    states = {lt: m for t, s, lt, d, m in log if s == "rpoemu.BaseState"}
    assert np.allclose(states[(k + 1) * setup.period_ns].motor_voltages_V, 0.0)   # next period
    assert max(states) < setup.steps * setup.period_ns         # it did not run to the end
    legs = [m for t, s, lt, d, m in log if s == "rpoemu.PlatformState" and lt > k * 1_000_000]
    assert legs                                                 # states kept coming: braking


def test_a_dead_node_faults_the_session(make_setup):
    setup = make_setup(duration=20.0)
    from rpoemu.runtime import session as sess

    made: dict = {}

    def kill_later():
        _until_session_time(made, 1_000_000_000)     # mid-session: 1 s of session time in
        node, bus = made["stewart_controller"]
        node.stop()
        bus.close()                                  # its liveliness token disappears

    original = sess.node_class
    sess.node_class = _keeping_nodes(original, made)
    try:
        threading.Thread(target=kill_later, daemon=True).start()
        r = sess.run_embedded(setup, progress=False)
    finally:
        sess.node_class = original
    # whichever the supervisor hears first: the token gone, or the dying node's own fault
    # event (its closed session refuses its next publish); either names the node
    assert r.state == "faulted", r.reason
    assert r.reason.startswith("stewart_controller") or \
        "node stewart_controller lost" in r.reason, r.reason
    assert any(s == "rpoemu.EStop" for _, s, _, _, _ in read_log(r.mcap))


def test_a_backend_that_wakes_late_still_takes_the_commands_already_in(make_setup):
    """Past its deadline (the loop itself overran), the backend takes what its inbox holds;
    only a command that has not arrived is a deadline miss."""
    import zenoh

    from rpoemu.runtime.bus import Bus
    from rpoemu.runtime.clock import Pacer, monotonic_ns
    from rpoemu.runtime.messages import LegCommand, WheelCommand
    from rpoemu.runtime.nodes.backend import BackendNode
    from rpoemu.runtime.zenoh_setup import zenoh_config

    session = zenoh.open(zenoh_config("peer"))
    bus = Bus(session, owns_session=False, inline=True)
    node = BackendNode(make_setup(), bus)
    try:
        period = node.setup.period_ns
        stamp = 5 * period
        pacer = Pacer(period)
        pacer.t0 = monotonic_ns() - 20 * period             # the loop is 14 periods late
        node.inbox.put(("wheel", WheelCommand(stamp_ns=stamp, seq=0, mode="voltage",
                                              values=[1.0] * 6)))
        node.inbox.put(("leg", LegCommand(stamp_ns=stamp, seq=0, mode="current",
                                          values=[0.5] * 6)))
        fresh = {"wheel": -1, "leg": -1}                 # nothing applied yet
        got, estop = node._collect(stamp, pacer, {}, fresh)
        assert (got["wheel"].values, got["leg"].values, estop) == ([1.0] * 6, [0.5] * 6, None)
        stamp += period
        node.inbox.put(("wheel", WheelCommand(stamp_ns=stamp, seq=1, mode="voltage",
                                              values=[2.0] * 6)))
        fresh = {"wheel": 5, "leg": 5}
        got, _ = node._collect(stamp, pacer, {}, fresh)       # the leg command never came
        assert got["wheel"].values == [2.0] * 6 and "leg" not in got
    finally:
        node.backend.close()
        bus.close()
        session.close()


def test_the_reference_node_keeps_the_plan_as_arrays_not_per_sample_objects(make_setup):
    """An hour at 1 kHz as Python lists would be ~5.7 GB, and every full garbage collection
    over them a 1.7 s stall of a realtime session: only the window being published is lists."""
    import gc

    import zenoh

    from rpoemu.runtime.bus import Bus
    from rpoemu.runtime.nodes.reference import ReferenceNode
    from rpoemu.runtime.zenoh_setup import zenoh_config

    setup = make_setup(duration=20.0)                    # 20 001 periods
    session = zenoh.open(zenoh_config("peer"))
    bus = Bus(session, owns_session=False, inline=True)
    try:
        gc.collect()
        before = len(gc.get_objects())
        node = ReferenceNode(setup, bus)
        gc.collect()
        assert len(gc.get_objects()) - before < 2_000       # lists per sample: 120 000
        assert node.k == 0 and setup.steps == 20_000
    finally:
        bus.close()
        session.close()


def test_a_disk_that_fills_mid_session_faults_it_and_leaves_what_was_written(make_setup,
                                                                             monkeypatch):
    """The log's disk fails after a few chunks: the session faults (the motors get the
    e-stop), and the log, short as it is, still summarises and recovers up to the failure."""
    import errno

    from rpoemu.runtime import mcap_writer
    from rpoemu.runtime.mcap_log import recover

    setup = make_setup(duration=20.0)
    real = mcap_writer.McapWriter._write_chunk
    written = []

    def failing(self, *args):
        if len(written) == 8:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(self, *args)
        written.append(1)

    monkeypatch.setattr(mcap_writer.McapWriter, "_write_chunk", failing)
    r = run_embedded(setup, progress=False)
    monkeypatch.undo()                                      # the disk is back (for recover)
    assert r.state == "faulted", r.reason
    assert r.reason.startswith("recorder: fault: RecordingError") and \
        "No space left on device" in r.reason, r.reason
    stopped = json.loads(r.stats)
    assert stopped["at_step"] < setup.steps // 2          # the backend braked and ended early
    s = summarize(r.mcap)
    assert "truncated" in s["log_truncated"] and s["messages"] > 1000
    n = recover(r.mcap, r.mcap.with_suffix(".recovered.mcap"))
    assert n == s["messages"]
    states = [lt for _, sc, lt, _, _ in read_log(r.mcap.with_suffix(".recovered.mcap"))
              if sc == "rpoemu.BaseState"]
    assert states == sorted(states) and states[0] == 0


def test_lockstep_references_keep_ahead_however_fast_the_loop_runs(make_setup, monkeypatch):
    """The reference node's window follows the backend's heartbeat. With wall-clock beats
    alone (10 Hz) a loop faster than ~20x would outrun the 2000-period window; in lockstep
    the backend also beats every LOCKSTEP_BEAT_PERIODS periods. Here the backend's wall-clock
    beats are left out, i.e. a loop 'infinitely fast' for them: the session must still get
    every command in time (the other nodes beat as usual: the supervisor judges them)."""
    from rpoemu.runtime.nodes.backend import BackendNode

    beat = BackendNode._beat
    monkeypatch.setattr(BackendNode, "_beat", lambda self, due=False: due and beat(self, True))
    setup = make_setup(duration=7.0)
    r = run_embedded(setup, progress=False)
    assert r.state == "done", r.reason
    s = summarize(r.mcap)
    assert s["steps"] == setup.steps > 3 * 2000
    assert s["missed_command_periods"] == 0
