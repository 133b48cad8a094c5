"""Realtime sessions across processes start, again and again: real node processes on
loopback, as a peer mesh and as clients of a router, each session short (2 s at 1 kHz) and
each one must end ``done`` with exit code 0 in every process.

Before the backend's realtime clock waited for period 0's commands, every such start faulted
within its first 0.02-0.06 s ("no command for 20 periods"): the first round trip (each link's
first message, each decoder's and controller's first call, a reference window that came late)
took longer than the first periods allowed, and the loop never caught up.

Two processes carry the control loop across a process boundary in both directions: the
backend (with the recorder beside it) in one, the supervisor, reference and both controllers
in the other; a process costs seconds of start-up (it plans the trajectory itself), so more
of them would buy fewer starts for the same time."""

from __future__ import annotations

import time

import pytest

from rpoemu.runtime.launch import start_nodes, stop_all
from rpoemu.runtime.nodes.controllers import StewartControllerNode
from tests.runtime.conftest import node_cli_args

GROUPS = ("supervisor,reference,base_controller,stewart_controller", "recorder,backend")
STARTS = 4
DURATION_S = 2.0
END_S = 120.0
"""How long one session's processes may take to end (start-up and planning included)."""


def _one_session(tmp_path, i: int, peers: bool) -> tuple[dict[str, int], str]:
    out = tmp_path / f"rt{i}.mcap"

    def args_of(group: str) -> list[str]:
        return [*node_cli_args(DURATION_S), "--realtime",
                *(["--out", str(out)] if "recorder" in group.split(",") else [])]

    procs = start_nodes(GROUPS, args_of, peers)
    try:
        codes = {g: procs[g].wait(END_S) for g in GROUPS}
    finally:
        stop_all(procs)
    return codes, procs[GROUPS[0]].output


@pytest.mark.parametrize("peers", [True, False], ids=["peer-mesh", "router-clients"])
def test_realtime_multiprocess_sessions_start_every_time(tmp_path, peers):
    ends = []
    for i in range(STARTS):
        codes, output = _one_session(tmp_path, i, peers)
        ends.append((codes, next((line for line in output.splitlines()
                                  if line.startswith("session ")), output[-1500:])))
    bad = [(i, codes, end) for i, (codes, end) in enumerate(ends)
           if set(codes.values()) != {0} or not end.startswith("session done")]
    assert not bad, f"{len(bad)} of {STARTS} realtime starts did not end done: {bad}"


FIRST_COMPUTE_S = 0.5


class _SlowFirstStewartController(StewartControllerNode):
    """Its first command takes half a second (as a first call that loads or compiles
    something would), every later one as usual."""

    def compute(self, ref, state):
        if self.sim_ns == 0:
            time.sleep(FIRST_COMPUTE_S)
        super().compute(ref, state)


def test_a_slow_first_round_trip_does_not_count_against_the_realtime_clock(make_setup):
    """Own sessions per node (``mesh``), so the Stewart controller's first command comes
    half a second after state 0, in its own thread. The watchdogs are widened to 200
    periods (as in test_session's realtime test: a loaded 2-core machine can stall a thread
    20 ms), still far below that half second: the backend's clock starts only with period
    0's commands, and the base controller, whose first command came at once, waits for
    state 1 without tripping its state watchdog."""
    from tests.runtime.test_session import _run_with

    setup = make_setup(duration=1.0, realtime=True)
    setup.watchdog_periods = 200
    r = _run_with(setup, {"stewart_controller": _SlowFirstStewartController}, bus="mesh")
    assert r.state == "done" and r.exit_code == 0, r.reason
    assert not [e for e in r.events if "watchdog" in e["kind"]], r.events
