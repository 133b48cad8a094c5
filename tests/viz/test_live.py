"""The live view: a Foxglove WebSocket client connected to a running session receives frame
transforms whose poses are the log's states at the same stamps: from ``rpoemu run --live``,
and from ``rpoemu view`` beside a multi-process session (listening on the bus only)."""

from __future__ import annotations

import re
import subprocess
import time

import numpy as np
import pytest

from rpoemu.runtime.launch import Proc, cli, start_router, stop_all
from rpoemu.runtime.mcap_log import read_log
from tests.runtime.conftest import REPO, node_cli_args
from tests.viz.ws_client import collect

FLY = REPO / "examples" / "flyaround.csv"
URL = re.compile(r"ws://127\.0\.0\.1:\d+")


def _states(path):
    base, plate = {}, {}
    for _, schema, _, _, m in read_log(path):
        if schema == "rpoemu.BaseState":
            base[m.stamp_ns] = m
        elif schema == "rpoemu.PlatformState":
            plate[m.stamp_ns] = m
    return base, plate


def _check(got, log, least: int):
    """Every received frame is the log's state at its stamp; most of the run arrived."""
    base, plate = _states(log)
    assert {"/tf", "/plots", "/scene/legs"} <= set(got), {k: len(v) for k, v in got.items()}
    tfs = got["/tf"]
    assert len(tfs) >= least, len(tfs)
    # a frame's /plots (same log time) names its session stamp; the log time is the real date
    stamp_of = {log_ns: doc["stamp_ns"] for log_ns, doc in got["/plots"]}
    offsets = {log_ns - s for log_ns, s in stamp_of.items()}
    assert len(offsets) == 1 and abs(offsets.pop() - time.time_ns()) < 3600e9
    for log_ns, doc in tfs:
        tf = {x["child_frame_id"]: x for x in doc["transforms"]}
        assert all(x["timestamp"]["sec"] * 10**9 + x["timestamp"]["nsec"] == log_ns
                   for x in doc["transforms"])
        b, p = base[stamp_of[log_ns]], plate[stamp_of[log_ns]]
        t = tf["base"]["translation"]
        np.testing.assert_allclose([t["x"], t["y"]], b.pose_m_rad[:2])
        t = tf["plate"]["translation"]
        np.testing.assert_allclose([t["x"], t["y"], t["z"]], p.pose_m_rad[:3])
    for topic in ("/scene/rig", "/scene/paths"):   # sent again to a late subscriber
        assert got.get(topic), topic
    assert len(got["/scene/legs"]) >= least and len(got["/plots"]) >= least


@pytest.mark.timeout(300)
def test_run_live_serves_the_logs_frames_to_a_websocket_client(tmp_path):
    log = tmp_path / "live.mcap"
    p = Proc(subprocess.Popen(cli("run", FLY, "--realtime", "--duration", "4", "--live",
                                  "--live-port", "0", "--out", log, "--no-progress"),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
    try:
        url = URL.search(p.wait_line("live:", 120)).group(0)
        got = collect(url, deadline_s=60)
        assert p.wait(60) == 0, p.lines[-20:]
    finally:
        stop_all({"run": p})
    _check(got, log, least=100)                    # of 201 frames in 4 s at 50 Hz


@pytest.mark.timeout(400)
def test_view_serves_a_multiprocess_session_without_being_part_of_it(tmp_path):
    """Lockstep (a loaded host slows it, never faults it); the view links first."""
    router, endpoint = start_router()
    log = tmp_path / "mp.mcap"
    procs = {"router": router}
    try:
        view = procs["view"] = Proc(subprocess.Popen(
            cli("view", FLY, "--rig", REPO / "examples/rig.toml", "--session",
                REPO / "examples/session.toml", "--connect", endpoint, "--live-port", "0",
                "--timeout", "200"),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
        url = URL.search(view.wait_line("rpoemu view: the scene", 120)).group(0)
        group = "supervisor,recorder,reference,base_controller,stewart_controller,backend"
        procs["session"] = Proc(subprocess.Popen(
            cli("node", group, *node_cli_args(4.0, "sim", "--out", log, "--connect", endpoint)),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
        got = collect(url, deadline_s=150)
        assert procs["session"].wait(60) == 0, procs["session"].lines[-20:]
        assert view.wait(60) == 0, view.lines[-20:]
        assert any("the session ended done" in line for line in view.lines)
    finally:
        stop_all(procs)
    _check(got, log, least=100)


@pytest.mark.timeout(400)
def test_view_ends_with_a_session_that_dies_and_leaves_alone_on_a_signal(tmp_path):
    """Two views beside a lockstep multi-process session. SIGTERM to one ends that view only
    (143, and it says it leaves, not that it stops the session); SIGKILL to the session's
    process (no last status ever comes) ends the other within a few seconds, exit 1, naming
    the supervisor's lost token: it does not wait for its --timeout."""
    import signal

    router, endpoint = start_router()
    procs = {"router": router}
    try:
        views = {}
        for name in ("kept", "left"):
            views[name] = procs[name] = Proc(subprocess.Popen(
                cli("view", FLY, "--rig", REPO / "examples/rig.toml", "--session",
                    REPO / "examples/session.toml", "--connect", endpoint, "--live-port", "0",
                    "--timeout", "300"),
                stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
        for v in views.values():
            v.wait_line("rpoemu view: the scene", 120)
        group = "supervisor,recorder,reference,base_controller,stewart_controller,backend"
        session = procs["session"] = Proc(subprocess.Popen(
            cli("node", group, *node_cli_args(300.0, "sim", "--out", tmp_path / "s.mcap",
                                              "--connect", endpoint)),
            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True))
        for v in views.values():
            v.wait_line("the session's supervisor is up", 120)
        views["left"].signal(signal.SIGTERM)
        assert views["left"].wait(30) == 143
        said = "".join(views["left"].lines)
        assert "leaving the view" in said and "stopping the session" not in said
        assert session.popen.poll() is None          # the session goes on
        time.sleep(1.0)
        session.popen.kill()
        t0 = time.monotonic()
        assert views["kept"].wait(30) == 1, views["kept"].lines[-10:]
        assert time.monotonic() - t0 < 20
        assert any("supervisor is gone" in line for line in views["kept"].lines)
    finally:
        stop_all(procs)
