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


def _zenoh_args(peers: bool):
    """Per node: the router's client (and the router), or a router-less mesh of peers."""
    if peers:
        return {}, mesh_args(len(NODE_NAMES))
    endpoint = f"tcp/127.0.0.1:{free_ports(1)[0]}"
    router = subprocess.Popen(_cli("router", "--listen", endpoint), stdout=subprocess.PIPE,
                              text=True)
    assert "listening" in router.stdout.readline()
    return {"router": router}, [["--connect", endpoint]] * len(NODE_NAMES)


def _start_session(tmp_path, duration: float, out, backend: str = "sim", peers: bool = False):
    procs, zargs = _zenoh_args(peers)
    session = "session.toml" if backend == "sim" else "session_can.toml"
    common = ["--duration", duration, "--backend", backend,
              "--rig", REPO / "examples/rig.toml", "--session", REPO / "examples" / session]
    if backend == "sim":
        common += ["--plant-rate", 1000]
    for name, za in zip(NODE_NAMES, zargs, strict=True):
        # the recorder writes the MCAP, a CAN backend its raw frames beside it
        extra = [*za, *(["--out", out] if name in ("recorder", "backend") else [])]
        procs[name] = subprocess.Popen(
            _cli("node", name, REPO / "examples/flyaround.csv", *common, *extra),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    return procs


def _finish(procs, timeout=240):
    try:
        sup = procs["supervisor"].communicate(timeout=timeout)[0]
        for name in NODE_NAMES:
            if name != "supervisor":
                procs[name].wait(timeout=30)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.send_signal(signal.SIGTERM)
        for p in procs.values():
            try:
                p.wait(timeout=10)
            except subprocess.TimeoutExpired:
                p.kill()
    return sup


@pytest.mark.parametrize("peers", [False, True], ids=["router", "peers"])
def test_separate_processes_log_the_same_messages_as_one(tmp_path, make_setup, peers):
    one = run_embedded(make_setup("one.mcap"), progress=False)
    assert one.state == "done"
    out = tmp_path / "many.mcap"
    sup = _finish(_start_session(tmp_path, 1.5, out, peers=peers))
    assert "session done" in sup, sup
    assert physics_messages(out) == physics_messages(one.mcap)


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
