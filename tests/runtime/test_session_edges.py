"""The edges of an embedded session: a node's thread that dies, a reader that fails, a fault
before arming, realtime braking, an interrupt: each ends truthfully, within its deadline,
with the motors told to stop."""

from __future__ import annotations

import threading

import numpy as np
import pytest

from rpoemu.runtime.clock import monotonic_ns
from rpoemu.runtime.mcap_log import read_log
from rpoemu.runtime.nodes.backend import BackendNode
from rpoemu.runtime.nodes.recorder import RecorderNode
from rpoemu.runtime.nodes.reference import ReferenceNode
from rpoemu.runtime.nodes.supervisor import Supervisor
from tests.runtime.test_session import _keeping_nodes, _run_with, _until_session_time


def _statuses(path) -> list[str]:
    return [m.state for _, s, _, _, m in read_log(path) if s == "rpoemu.SessionStatus"]


def _faults(path) -> list:
    return [m for _, s, _, _, m in read_log(path) if s == "rpoemu.SessionEvent"
            and m.kind == "fault"]


class _BrokenSupervisor(Supervisor):
    """A bug in the supervisor's own thread, 1 s of session time into the run."""

    def tick(self):
        if self.sim_progress_ns > 1_000_000_000:
            raise AttributeError("'Supervisor' object has no attribute 'bogus'")
        super().tick()


def test_a_supervisor_whose_thread_dies_faults_the_session_and_keeps_the_traceback(
        make_setup, capfd):
    """Its own fault path used to encode the exception itself into the e-stop (which failed),
    so the thread died in silence and the session waited for ever."""
    setup = make_setup(duration=20.0)
    t0 = monotonic_ns()
    r = _run_with(setup, {"supervisor": _BrokenSupervisor})
    assert (monotonic_ns() - t0) * 1e-9 < 60
    assert r.state == "faulted" and r.exit_code == 1
    assert r.reason == ("supervisor: fault: AttributeError: 'Supervisor' object has no "
                        "attribute 'bogus'"), r.reason
    fault, = _faults(r.mcap)
    assert fault.node == "supervisor" and "Traceback (most recent call last)" in fault.text
    assert "in tick" in fault.text                        # where it happened
    assert "Traceback (most recent call last)" in capfd.readouterr().err
    log = list(read_log(r.mcap))
    assert any(s == "rpoemu.EStop" for _, s, _, _, _ in log)  # the motors were told
    assert max(lt for _, s, lt, _, _ in log if s == "rpoemu.BaseState") < 19e9


class _DyingReference(ReferenceNode):
    def tick(self):
        if self.k > 2000:
            raise ZeroDivisionError("division by zero")
        super().tick()


def test_a_node_thread_that_dies_faults_the_session_naming_node_and_exception(make_setup,
                                                                             capfd):
    setup = make_setup(duration=20.0)
    r = _run_with(setup, {"reference": _DyingReference})
    assert r.state == "faulted"
    assert r.reason == "reference: fault: ZeroDivisionError: division by zero", r.reason
    fault, = _faults(r.mcap)
    assert "in tick" in fault.text and "Traceback" in fault.text
    err = capfd.readouterr().err
    assert "rpoemu: node reference failed:" in err and "ZeroDivisionError" in err


class _BuggyRecorder(RecorderNode):
    """A recorder with a bug that hits on its 3000th message from this process: in the
    local delivery itself, or inside its write path."""

    where = "deliver"

    def record_local(self, key, msg, data):
        self.n = getattr(self, "n", 0) + 1
        if self.n == 3000 and self.where == "deliver":
            raise TypeError("unsupported operand")
        if self.n == 3000:
            self._types = None                   # TypeError on the next write
        super().record_local(key, msg, data)


class _BuggyWriter(_BuggyRecorder):
    where = "write"


@pytest.mark.parametrize(("recorder", "reason"), [
    (_BuggyRecorder, r"\w+: fault: DeliveryError: a reader of rpoemu/tamu-asoc/\S+ in this "
                     r"process failed: TypeError: unsupported operand"),
    (_BuggyWriter, r"recorder: fault: RecordingError: recording rpoemu/tamu-asoc/\S+ failed: "
                   r"TypeError: 'NoneType' object is not subscriptable"),
], ids=["in-delivery", "in-write"])
def test_a_recorder_bug_faults_the_session_instead_of_dropping_messages(make_setup, recorder,
                                                                        reason):
    """It runs inside the publishers' puts: a reader's error there used to be printed and the
    message dropped while the session carried on. Now the publisher's node faults (a bug in
    the delivery) or the recorder itself (a bug in its write path), naming the cause."""
    import re

    r = _run_with(make_setup(duration=20.0), {"recorder": recorder})
    assert r.state == "faulted" and re.fullmatch(reason, r.reason), r.reason


class _FaultingReference(ReferenceNode):
    """Faults before the session is armed (its very first tick)."""

    def tick(self):
        raise ValueError("bad plan window")


def test_a_fault_before_arming_stays_faulted_and_nothing_moves(make_setup):
    """The supervisor used to arm and run a session that had faulted already (the log read
    faulted -> armed -> running)."""
    r = _run_with(make_setup(), {"reference": _FaultingReference})
    assert r.state == "faulted" and "ValueError: bad plan window" in r.reason
    statuses = _statuses(r.mcap)          # the fault may be heard just before or after arming
    assert statuses in (["faulted"], ["armed", "faulted"]), statuses
    assert not [s for _, s, _, _, _ in read_log(r.mcap) if s == "rpoemu.BaseState"]


def _run_with_estop(setup, at_ns: int, on_bus=None):
    """The session, with an operator's e-stop put on the bus at ``at_ns`` of session time;
    ``on_bus(setup, bus)`` first (e.g. to subscribe)."""
    from rpoemu.runtime import session as sess
    from rpoemu.runtime.messages import EStop

    made: dict = {}

    def press():
        _until_session_time(made, at_ns)
        bus = made["supervisor"][1]
        if on_bus is not None:
            on_bus(setup, bus)
        bus.publisher(setup.keys.estop).put(lambda seq: EStop(stamp_ns=0, seq=seq,
                                                              source="test", reason="drill"))

    original = sess.node_class
    sess.node_class = _keeping_nodes(original, made)
    try:
        threading.Thread(target=press, daemon=True).start()
        return sess.run_embedded(setup, progress=False)
    finally:
        sess.node_class = original


def test_realtime_braking_lasts_its_duration_paced_at_the_control_period(make_setup):
    """After an e-stop the backend brakes stop_duration_s on the wall clock, one period per
    step (it used to run the braking steps back to back: on CAN a burst of SYNCs)."""
    from rpoemu.runtime.messages import BaseState

    setup = make_setup(duration=3.0, realtime=True)
    setup.watchdog_periods = 200        # a scheduling hiccup on a loaded host is no fault here
    arrivals: list[tuple[int, int]] = []

    def listen(setup_, bus):
        bus.subscribe(setup_.keys.base_state, BaseState,
                      lambda m: arrivals.append((m.stamp_ns, monotonic_ns())))

    r = _run_with_estop(setup, 500_000_000, listen)
    assert r.state == "stopped", r.reason
    estop = next(m for _, s, _, _, m in read_log(r.mcap) if s == "rpoemu.SessionEvent"
                 and m.kind == "estop")
    braking = [(stamp, wall) for stamp, wall in arrivals if stamp > estop.stamp_ns]
    n = round(setup.stop_duration_s * 1e9 / setup.period_ns)
    assert len(braking) == n
    walls = np.array([w for _, w in braking])
    lasted_s = (walls[-1] - walls[0]) * 1e-9
    period_s = setup.period_ns * 1e-9
    # not a burst (back to back it took ~0.05 s); the first steps may catch up a late loop
    assert lasted_s >= 0.9 * setup.stop_duration_s
    assert np.median(np.diff(walls)) * 1e-9 > 0.5 * period_s   # one step per period
    assert lasted_s < setup.stop_duration_s + 2.0              # and not stalled for ever


def test_the_real_time_factor_of_a_stopped_session_uses_the_time_it_ran(make_setup):
    """An e-stop at 1 s of a 20 s plan: the factor is the session time run (1 s and the
    braking) over the wall time, not the plan's 20 s."""
    from rpoemu.runtime.run import session_summary

    r = _run_with_estop(make_setup(duration=20.0), 1_000_000_000)
    s = session_summary(r)
    last = max(lt for _, sc, lt, _, _ in read_log(r.mcap) if sc == "rpoemu.BaseState")
    assert s["session_s"] == last * 1e-9 < 5.0
    assert s["real_time_factor"] == s["session_s"] / r.wall_s
    assert s["exit"] == 1 and s["state"] == "stopped"


class _SlowStopBackend(BackendNode):
    """A backend whose drives take 0.3 s to confirm their stop (an SDO timeout on CAN)."""

    def _stop_drives(self):
        from rpoemu.runtime.clock import sleep_s

        sleep_s(0.3)
        return super()._stop_drives()


def test_a_realtime_session_that_completes_ends_done_however_long_its_drives_take_to_stop(
        make_setup):
    """After the last state the controllers get no more (20 periods: 20 ms): their watchdog
    must rest while the backend stops its drives, or a completed run ends faulted."""
    setup = make_setup(duration=1.0, realtime=True)
    setup.watchdog_periods = 200                 # a hiccup of the loaded host is no fault here
    r = _run_with(setup, {"backend": _SlowStopBackend})
    assert r.state == "done" and r.exit_code == 0, r.reason


def test_an_estop_before_the_session_starts_ends_it_stopped_and_nothing_moves(make_setup):
    from rpoemu.runtime.messages import EStop

    def press(setup_, made):
        sup = made["supervisor"][0]
        sup.inbox.put(("estop", EStop(stamp_ns=0, seq=0, source="operator", reason="not yet")))

    r = _run_with_nodes(make_setup(), press)
    assert r.state == "stopped" and r.exit_code == 1
    assert r.reason == "e-stop from operator before the session started: not yet; nothing moved"
    assert not [s for _, s, _, _, _ in read_log(r.mcap) if s == "rpoemu.BaseState"]


class _StuckSupervisor(Supervisor):
    """Its thread hangs (a deadlock) 1 s of session time into the run."""

    def tick(self):
        from rpoemu.runtime.clock import sleep_s

        if self.sim_progress_ns > 1_000_000_000:
            while True:
                sleep_s(1.0)
        super().tick()


def test_a_stuck_supervisor_is_given_up_on_and_the_backend_gets_the_estop(make_setup,
                                                                         monkeypatch):
    from rpoemu.runtime import ending

    monkeypatch.setattr(ending, "SUPERVISOR_STUCK_S", 1.0)
    setup = make_setup(duration=60.0)
    r = _run_with(setup, {"supervisor": _StuckSupervisor})
    assert r.state == "faulted" and r.exit_code == 1
    assert "the supervisor's thread is stuck (no tick for 1 s)" in r.reason, r.reason
    log = list(read_log(r.mcap))
    estop = [m for _, s, _, _, m in log if s == "rpoemu.SessionEvent" and m.kind == "estop"]
    assert estop and "the supervisor's thread is stuck" in estop[0].text
    assert max(lt for _, s, lt, _, _ in log if s == "rpoemu.BaseState") < 50e9   # it braked


def _run_with_nodes(setup, during):
    """The session with ``during(setup, made)`` run once every node is built."""
    from rpoemu.runtime import session as sess

    made: dict = {}
    original = sess.node_class

    def spy(name):
        cls = original(name)

        def build(setup_, bus):
            made[name] = (cls(setup_, bus), bus)
            if len(made) == 6:
                during(setup_, made)
            return made[name][0]
        return build

    sess.node_class = spy
    try:
        return sess.run_embedded(setup, progress=False)
    finally:
        sess.node_class = original


def test_ctrl_c_with_stderr_gone_still_stops_the_session_the_normal_way(tmp_path):
    """``rpoemu run ... 2>&1 | tee log`` and Ctrl-C kills tee too: the stop's message to a
    closed stderr must not turn into an exception that skips the normal stop."""
    import signal
    import subprocess
    import sys
    import time

    from tests.runtime.conftest import REPO

    out = tmp_path / "gone.mcap"
    p = subprocess.Popen([sys.executable, "-m", "rpoemu.cli", "run",
                          str(REPO / "examples" / "flyaround.csv"), "--duration", "60",
                          "--plant-rate", "1000", "--out", str(out)],
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and (not out.exists() or out.stat().st_size < 300_000):
            time.sleep(0.05)
        p.stderr.close()                           # its reader is gone
        p.send_signal(signal.SIGINT)
        stdout, _ = p.communicate(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    assert p.returncode == 130, stdout
    assert stdout.splitlines()[0].startswith("preflight: feasible")
    assert "session stopped: interrupted: SIGINT" in stdout
    statuses = [m.state for _, s, _, _, m in read_log(out) if s == "rpoemu.SessionStatus"]
    assert statuses[-1] == "stopped"
