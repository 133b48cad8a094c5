"""Nodes as separate OS processes through a Zenoh router on 127.0.0.1."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest
from mcap.exceptions import McapError

from rpoemu.runtime.bus import free_ports, mesh_args
from rpoemu.runtime.mcap_log import read_log, recover
from rpoemu.runtime.session import run_embedded
from rpoemu.runtime.setup import NODE_NAMES
from tests.runtime.conftest import REPO, physics_messages


def _cli(*args):
    return [sys.executable, "-m", "rpoemu.cli", *map(str, args)]


SIX = NODE_NAMES
RIG_AND_CONTROL_HOSTS = ("supervisor,reference", "recorder,backend", "base_controller",
                         "stewart_controller")
"""Four processes: the recorder beside the backend, the controllers each alone."""


def _zenoh_args(peers: bool, count: int):
    """Per process: the router's client (and the router), or a router-less mesh of peers."""
    if peers:
        return {}, mesh_args(count)
    endpoint = f"tcp/127.0.0.1:{free_ports(1)[0]}"
    router = subprocess.Popen(_cli("router", "--listen", endpoint), stdout=subprocess.PIPE,
                              text=True)
    assert "listening" in router.stdout.readline()
    return {"router": router}, [["--connect", endpoint]] * count


def _start_session(tmp_path, duration: float, out, backend: str = "sim", peers: bool = False,
                   groups: tuple[str, ...] = SIX):
    """One process per group of nodes; ``procs`` keyed by node name (a group's process under
    each of its names) and "router"."""
    procs, zargs = _zenoh_args(peers, len(groups))
    session = "session.toml" if backend == "sim" else "session_can.toml"
    common = ["--duration", duration, "--backend", backend,
              "--rig", REPO / "examples/rig.toml", "--session", REPO / "examples" / session]
    if backend == "sim":
        common += ["--plant-rate", 1000]
    for group, za in zip(groups, zargs, strict=True):
        # the recorder writes the MCAP, a CAN backend its raw frames beside it
        names = group.split(",")
        extra = [*za, *(["--out", out] if {"recorder", "backend"} & set(names) else [])]
        p = subprocess.Popen(_cli("node", group, REPO / "examples/flyaround.csv", *common, *extra),
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        procs.update(dict.fromkeys(names, p))
    return procs


def _finish(procs, timeout=240):
    try:
        sup = procs["supervisor"].communicate(timeout=timeout)[0]
        for p in set(procs.values()) - {procs["supervisor"], procs.get("router")}:
            p.wait(timeout=30)
    finally:
        for p in set(procs.values()):
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in set(procs.values()):
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
    return sup


@pytest.mark.parametrize(("peers", "groups"), [(False, SIX), (True, SIX),
                                               (True, RIG_AND_CONTROL_HOSTS)],
                         ids=["router", "peers", "grouped-peers"])
def test_separate_processes_log_the_same_messages_as_one(tmp_path, make_setup, peers, groups):
    one = run_embedded(make_setup("one.mcap"), progress=False)
    assert one.state == "done"
    out = tmp_path / "many.mcap"
    procs = _start_session(tmp_path, 1.5, out, peers=peers, groups=groups)
    sup = _finish(procs)
    assert "session done" in sup, sup
    assert physics_messages(out) == physics_messages(one.mcap)
    assert {procs[n].returncode for n in NODE_NAMES} == {0}


def test_the_can_backend_runs_as_its_own_process_with_the_same_messages(tmp_path, make_setup):
    """The deployment with the CAN bus on its own machine: the backend process owns the
    master and the (virtual) drives; the rest reaches it through the router."""
    setup = make_setup("one.mcap", backend="can", plant_rate=None,
                       session=str(REPO / "examples" / "session_can.toml"), duration=1.0)
    one = run_embedded(setup, progress=False)
    assert one.state == "done"
    out = tmp_path / "many.mcap"
    sup = _finish(_start_session(tmp_path, 1.0, out, backend="can"))
    assert "session done" in sup, sup
    assert physics_messages(out) == physics_messages(one.mcap)
    assert (tmp_path / "many.can-base.log").stat().st_size > 0


def test_a_killed_recorder_loses_at_most_about_a_second(tmp_path):
    out = tmp_path / "killed.mcap"
    procs = _start_session(tmp_path, 60.0, out)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and (not out.exists() or out.stat().st_size < 300_000):
            time.sleep(0.1)
        assert out.exists(), "recorder never wrote"
        time.sleep(1.0)
        kill_ns = time.time_ns()
        os.kill(procs["recorder"].pid, signal.SIGKILL)
        sup = _finish(procs)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.kill()
    assert "faulted" in sup and "recorder lost" in sup, sup       # its token vanished
    with pytest.raises(McapError):                                 # no footer: unreadable as is
        list(read_log(out))
    fixed = tmp_path / "recovered.mcap"
    n = recover(out, fixed)
    assert n > 1000
    log = list(read_log(fixed))
    beats = [m.wall_ns for _, s, _, _, m in log if s == "rpoemu.Heartbeat"]
    assert kill_ns - max(beats) < 1.5e9                            # lost <= ~1 s (+ margin)
    stamps = sorted(lt for _, s, lt, _, _ in log if s == "rpoemu.BaseState")
    period = 1_000_000
    assert stamps[0] == 0 and all(b - a == period for a, b in zip(stamps, stamps[1:], strict=False))


def test_a_killed_supervisor_brakes_the_backend_and_ends_every_process(tmp_path):
    """Nobody would end or fault a session whose supervisor died: each node ends it for
    itself when the supervisor's token vanishes, the backend braking first."""
    out = tmp_path / "orphan.mcap"
    procs = _start_session(tmp_path, 60.0, out, peers=True, groups=RIG_AND_CONTROL_HOSTS)
    try:
        deadline = time.time() + 120
        # ~0.7 MB per second of session time, the first 2000 periods' references ~0.3 MB
        while time.time() < deadline and (not out.exists() or out.stat().st_size < 2_000_000):
            time.sleep(0.1)
        assert out.exists(), "recorder never wrote"
        procs["supervisor"].kill()                     # with the reference in its process
        for name in NODE_NAMES:
            if name not in ("supervisor", "reference"):
                procs[name].wait(timeout=60)           # ended by themselves, not by a signal
                assert procs[name].returncode == 0
    finally:
        for p in set(procs.values()):
            if p.poll() is None:
                p.kill()
    log = list(read_log(out))                          # closed properly: readable as is
    events = [m for _, s, _, _, m in log if s == "rpoemu.SessionEvent" and m.node == "backend"]
    kinds = [e.kind for e in events]
    assert "estop" in kinds and "stopped" in kinds and "finished" not in kinds, kinds
    estop = events[kinds.index("estop")]
    assert "supervisor lost" in estop.text
    assert estop.stamp_ns > 1e9                        # mid-session, not at its start
    last_state_ns = max(lt for _, s, lt, _, _ in log if s == "rpoemu.BaseState")
    # braking lasts stop_duration_s (0.5 s) of session time past the e-stop, then it ends
    assert estop.stamp_ns < last_state_ns <= estop.stamp_ns + 0.5e9 + 2e6
    assert last_state_ns < 30e9                        # long before the plan's 60 s
