"""A realtime session's clock starts only once period 0's commands are in: the first round
trip (each link's first message, each decoder's and controller's first call, a reference
window that came late) took longer than the first periods allowed, and the loop never caught
up (every multi-process realtime start tried faulted within 0.02-0.06 s, "no command for 20
periods").

Starting realtime sessions across processes again and again is measured, not tested, in
bench/bench_realtime_multiprocess.py: after this fix, on a 2-core VM at load ~1.5, 1 to 4 of
4 starts (peer mesh or router clients, two processes) still faulted at t = 0.02-0.04 s, by a
stall later in the first 100 ms that is not found yet (issue 31's row)."""

from __future__ import annotations

import time

from rpoemu.runtime.nodes.controllers import StewartControllerNode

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
