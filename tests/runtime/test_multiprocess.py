"""Nodes as separate OS processes through a Zenoh router on 127.0.0.1."""

from __future__ import annotations

import time

import pytest

from rpoemu.runtime.analysis import summarize
from rpoemu.runtime.launch import start_nodes, stop_all
from rpoemu.runtime.mcap_log import read_log
from rpoemu.runtime.session import run_embedded
from rpoemu.runtime.setup import NODE_NAMES
from tests.runtime.conftest import REPO, node_cli_args, physics_messages

SIX = NODE_NAMES
RIG_AND_CONTROL_HOSTS = ("supervisor,reference", "recorder,backend", "base_controller",
                         "stewart_controller")
"""Four processes: the recorder beside the backend, the controllers each alone."""


def _start_session(tmp_path, duration: float, out, backend: str = "sim", peers: bool = False,
                   groups: tuple[str, ...] = SIX):
    """One process per group of nodes; ``procs`` keyed by node name (a group's process under
    each of its names) and "router"."""
    def args_of(group: str) -> list[str]:
        # the recorder writes the MCAP, a CAN backend its raw frames beside it
        names = set(group.split(","))
        return node_cli_args(duration, backend,
                             *(["--out", out] if {"recorder", "backend"} & names else []))

    by_group = start_nodes(groups, args_of, peers)
    procs = {name: p for g, p in by_group.items() for name in g.split(",")}
    return procs


def _finish(procs, timeout=240) -> str:
    """The supervisor's output, once every process ended (each gets ``timeout``)."""
    unique = {id(p): p for p in procs.values()}
    try:
        procs["supervisor"].wait(timeout)
        for p in unique.values():
            if p is not procs.get("router"):
                p.wait(60)
    finally:
        stop_all({str(k): p for k, p in unique.items()})
    return procs["supervisor"].output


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
    assert summarize(out)["missed_command_periods"] == 0          # nothing substituted
    assert {procs[n].popen.returncode for n in NODE_NAMES} == {0}
    # the supervisor's process prints the summary it can make without the log
    assert "deadline misses" in sup and "missed command periods" in sup and "exit code 0" in sup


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


def test_a_missing_node_is_reported_at_the_start_timeout_and_nothing_runs(tmp_path):
    """The supervisor waits --start-timeout for every node's token, then faults naming the
    missing ones; the nodes that came end with it."""
    from rpoemu.runtime.clock import monotonic_ns

    out = tmp_path / "missing.mcap"
    t0 = monotonic_ns()
    by_group = start_nodes(("supervisor,reference,base_controller,stewart_controller",
                            "recorder"),
                           lambda g: node_cli_args(1.0, "sim", "--out", out,
                                                   "--start-timeout", "15"), peers=True)
    try:
        sup = next(p for g, p in by_group.items() if g.startswith("supervisor"))
        assert sup.wait(60) == 1
        rec = by_group["recorder"]
        assert rec.wait(60) == 1
    finally:
        stop_all(by_group)
    assert "session faulted: nodes did not come up within 15 s: backend" in sup.output
    assert (monotonic_ns() - t0) * 1e-9 < 90
    assert "session faulted" in rec.output
    log = list(read_log(out))
    assert not [s for _, s, _, _, _ in log if s == "rpoemu.BaseState"]     # nothing moved


def test_a_node_without_a_session_gives_up_at_its_start_timeout(tmp_path):
    """A node started when no session is there (none yet, or it ended before this process
    came up) waits --start-timeout (+ as much again, at most 10 s), then says so: exit 1."""
    p = start_nodes(("backend",), lambda g: node_cli_args(1.0, "sim", "--out",
                                                          tmp_path / "x.mcap",
                                                          "--start-timeout", "1"),
                    peers=True)["backend"]
    try:
        assert p.wait(60) == 1
    finally:
        stop_all({"backend": p})
    assert "session faulted: no session started within 2 s" in p.output, p.output


def test_a_node_interrupted_while_linking_ends_at_once_with_the_signal_s_code(tmp_path):
    """A peer whose endpoint never answers waits up to 30 s for its link; Ctrl-C ends that
    wait (nothing was started): exit 130, no traceback."""
    import signal
    import subprocess
    import sys

    from tests.runtime.conftest import unused_endpoint

    with unused_endpoint() as ep:
        p = subprocess.Popen([sys.executable, "-m", "rpoemu.cli", "node", "backend",
                              *node_cli_args(1.0, "sim", "--out", tmp_path / "l.mcap"),
                              "--listen", "tcp/127.0.0.1:0", "--connect", ep],
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        try:
            line = p.stderr.readline()             # planned, options checked: now linking
            assert line.startswith(f"rpoemu node: linking to {ep}"), line
            p.send_signal(signal.SIGINT)
            t0 = time.monotonic()
            _, err = p.communicate(timeout=30)
        finally:
            if p.poll() is None:
                p.kill()
    assert p.returncode == 130, err
    assert time.monotonic() - t0 < 10 and "Traceback" not in err
    assert "interrupted: SIGINT while linking to" in err
