"""The operator's e-stop is answered whatever one node does: a node's process frozen
(SIGSTOP; its token stays up, behind a router for ever), six nodes as clients of a router,
lockstep with the default deadlines. With the supervisor frozen, `rpoemu estop` of the code
before issue 29 heard "no session answered" (the backend did brake, but nobody said so),
and the session went on unsupervised."""

from __future__ import annotations

import signal
import subprocess
import time

from rpoemu.runtime.launch import cli, start_nodes, stop_all
from tests.faults.campaign import SIX, _until_size
from tests.runtime.conftest import node_cli_args


def test_an_operator_estop_is_answered_while_the_recorder_is_frozen(tmp_path):
    """The supervisor answers (its status) while the recorder's link is full: its puts drop
    for that link, they never block it."""
    out = tmp_path / "frozen.mcap"
    others = ",".join(n for n in SIX if n != "recorder")
    procs = start_nodes(("recorder", others), lambda g: node_cli_args(60.0, "sim", "--out", out),
                        peers=False)
    try:
        _until_size(out, 1_000_000, procs["recorder"].popen)
        procs["recorder"].signal(signal.SIGSTOP)
        t0 = time.monotonic()
        estop = subprocess.run(cli("estop", "--rig", "tamu-asoc", "--connect",
                                   procs["router"].endpoint, "--reason", "frozen-test",
                                   "--timeout", "10"),
                               capture_output=True, text=True, timeout=60)
        answered_s = time.monotonic() - t0
        code = procs[others].wait(60)
        procs["recorder"].signal(signal.SIGCONT)
    finally:
        stop_all(procs)
    assert estop.returncode == 0, (estop.stdout, estop.stderr)
    assert "e-stop confirmed" in estop.stdout, estop.stdout
    assert answered_s < 30, answered_s
    # the session ended: stopped by the operator, or faulted on the recorder's silence first
    summary = procs[others].output
    assert code == 1, summary
    assert ("session stopped: e-stop from operator@" in summary and "frozen-test" in summary) \
        or "session faulted: recorder silent: no heartbeat for 2 s" in summary, summary


def test_a_frozen_supervisor_is_stopped_around_and_the_estop_still_answered(tmp_path):
    """The supervisor's process frozen, the nodes clients of a router (which keeps a frozen
    client's token for ever): the operator's e-stop is answered by the backend's own braking
    event (exit 0), or, if the nodes already ended the session on the supervisor's silence
    (2 s), by "no session" (exit 3); never "unconfirmed". The others end within a deadline.
    Before issue 29 the session went on unsupervised and the e-stop went unconfirmed."""
    out = tmp_path / "frozen-sup.mcap"
    others = ",".join(n for n in SIX if n != "supervisor")
    procs = start_nodes(("supervisor", others),
                        lambda g: node_cli_args(60.0, "sim", "--out", out), peers=False)
    try:
        _until_size(out, 1_000_000, procs[others].popen)
        procs["supervisor"].signal(signal.SIGSTOP)
        estop = subprocess.run(cli("estop", "--rig", "tamu-asoc", "--connect",
                                   procs["router"].endpoint, "--reason", "frozen-test",
                                   "--timeout", "5"),
                               capture_output=True, text=True, timeout=60)
        code = procs[others].wait(60)
        procs["supervisor"].signal(signal.SIGCONT)
    finally:
        stop_all(procs)
    assert estop.returncode in (0, 3), (estop.returncode, estop.stdout, estop.stderr)
    if estop.returncode == 0:
        assert "confirmed" in estop.stdout and "the backend: e-stop from operator@" in \
            estop.stdout, estop.stdout
    summary = procs[others].output
    assert code == 1, summary
    assert "session faulted: supervisor lost (supervisor silent: no heartbeat for 2 s" in \
        summary or "e-stop from operator@" in summary, summary
