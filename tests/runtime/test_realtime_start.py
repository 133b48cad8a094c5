"""A realtime session's clock starts only once period 0's commands are in: the first round
trip (each link's first message, each decoder's and controller's first call, a reference
window that came late) took longer than the first periods allowed, and the loop never caught
up (every multi-process realtime start tried faulted within 0.02-0.06 s, "no command for 20
periods").

Then, a command that comes late is still the newest: the backend applies it in the next
period (as a drive applies the newest command it has) instead of holding an older one, and
its watchdog judges the age of the newest command applied, not the periods in a row whose
own command was late: a loop whose round trip is a little longer than a period (a loaded or
slower host) kept every command flowing and still tripped "no command for 20 periods" after
20 periods. And the reference windows go 0.5 s ahead of the wall clock instead of 20
periods. Repeated starts across processes are tested here and measured, longer, in
bench/bench_realtime_multiprocess.py (docs/benchmarks.md)."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest

from rpoemu.runtime.analysis import summarize
from rpoemu.runtime.launch import cli, start_nodes, stop_all
from rpoemu.runtime.nodes.controllers import StewartControllerNode
from tests.runtime.conftest import REPO, node_cli_args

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


class _OnePeriodLateStewartController(StewartControllerNode):
    """From period 1 on, its command for period k goes out when state k + 1 comes (just
    before that state's own is computed): every command one period late, none missing."""

    def declare(self) -> None:
        super().declare()
        real, held = self.cmd_pub, []
        node = self

        class _Late:
            def put(self, make) -> None:
                held.append((node.sim_ns, make))
                if node.sim_ns == 0 or len(held) > 1:
                    stamp, first = held.pop(0)
                    now, node.sim_ns = node.sim_ns, stamp    # the command reads its stamp
                    try:
                        real.put(first)
                    finally:
                        node.sim_ns = now

        self.cmd_pub = _Late()


def test_commands_a_period_late_every_period_are_applied_and_the_session_runs(make_setup):
    """Every LegCommand from period 1 on comes in the period after its own: each of those
    periods is a missed command period (exactly steps - 1: period 0 is waited for), but the
    newest command is never more than a period or two old, so the command watchdog (200
    periods here, wide for a loaded host's thread stalls; counting late periods in a row, it
    tripped after 200) never fires and the session ends done."""
    from tests.runtime.test_session import _run_with

    setup = make_setup(duration=1.0, realtime=True)
    setup.watchdog_periods = 200
    r = _run_with(setup, {"stewart_controller": _OnePeriodLateStewartController}, bus="mesh")
    assert r.state == "done" and r.exit_code == 0, r.reason
    assert not [e for e in r.events if "watchdog" in e["kind"]], r.events
    s = summarize(r.mcap)
    assert s["steps"] == setup.steps
    assert s["missed_command_periods"] == setup.steps - 1


def _fifo_permitted() -> bool:
    """Whether this host lets a process take SCHED_FIFO (root, CAP_SYS_NICE, RLIMIT_RTPRIO),
    found by trying it in a child process (sched(7))."""
    code = ("import os; os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10))")
    return subprocess.run(["python3", "-c", code], capture_output=True).returncode == 0


FOUR = ("supervisor,reference", "recorder,backend", "base_controller", "stewart_controller")
STARTS = 2
SECONDS = 2.0


@pytest.mark.parametrize("peers", [False, True], ids=["router", "peers"])
def test_realtime_sessions_across_processes_start_and_end_done_every_time(tmp_path, peers):
    """Realtime at 1 kHz in four processes (the recorder beside the backend, the controllers
    alone), through a router and as a peer mesh, started again and again with the default
    watchdogs: every start ends done, every process exit 0, every period stepped, and the
    command watchdog never trips. Where the host grants it, at SCHED_FIFO (``--rt-priority``,
    the router too), as a lab deploys a realtime session."""
    rt = ["--rt-priority", "50"] if _fifo_permitted() else []
    for i in range(STARTS):
        out = tmp_path / f"rt{i}.mcap"

        def args_of(group: str, out=out) -> list[str]:
            mine = ["--out", str(out)] if "recorder" in group.split(",") else []
            return node_cli_args(SECONDS, "sim", "--realtime", *rt, *mine)

        procs = start_nodes(FOUR, args_of, peers, router_args=rt)
        try:
            codes = {g: procs[g].wait(240) for g in FOUR}
        finally:
            stop_all(procs)
        assert codes == dict.fromkeys(FOUR, 0), {g: procs[g].output[-3000:] for g in FOUR}
        s = summarize(out)
        kinds = [e["kind"] for e in s["events"]]
        assert "finished" in kinds and not [k for k in kinds if "watchdog" in k], s["events"]
        assert s["steps"] == round(SECONDS * 1000)
        assert 0 <= s["missed_command_periods"] <= s["steps"]


def _policies(pid: int) -> dict[int, tuple[int, int]]:
    """(policy, rt_priority) of each thread of a process by its id: fields 41 and 40 of
    /proc/PID/task/TID/stat (proc(5)); the command name in parentheses may hold spaces."""
    out = {}
    for tid in os.listdir(f"/proc/{pid}/task"):
        try:
            stat = Path(f"/proc/{pid}/task/{tid}/stat").read_text()
        except OSError:                       # a thread that ended meanwhile
            continue
        fields = stat.rsplit(")", 1)[1].split()   # from field 3 (state) on
        out[int(tid)] = (int(fields[38]), int(fields[37]))
    return out


def test_rt_priority_runs_the_control_loop_s_threads_at_sched_fifo(tmp_path):
    """``rpoemu run --realtime --rt-priority 10``: while it runs, the control loop's threads
    (the backend's, Zenoh's that the controllers compute in) are SCHED_FIFO (policy 1) at
    priority 10, as /proc says, and no thread at another realtime priority; the main thread
    and the other nodes' stay SCHED_OTHER (0); it ends done. On a host that grants no
    SCHED_FIFO it exits 2 before anything runs, naming the option and what would grant it."""
    args = cli("run", REPO / "examples/flyaround.csv", "--duration", "4", "--realtime",
               "--rt-priority", "10", "--out", tmp_path / "s.mcap")
    if not _fifo_permitted():
        r = subprocess.run(args, capture_output=True, text=True, timeout=300)
        assert r.returncode == 2 and "--rt-priority" in r.stderr and "CAP_SYS_NICE" in r.stderr
        return
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    seen: dict[int, tuple[int, int]] = {}
    try:
        deadline = time.monotonic() + 240
        while p.poll() is None and time.monotonic() < deadline:
            now = _policies(p.pid)
            if any(pol == 1 for pol, _ in now.values()):
                time.sleep(0.5)                   # every loop node has taken it by now
                seen = _policies(p.pid)
                break
            time.sleep(0.05)
        out, _ = p.communicate(timeout=240)
    finally:
        p.kill()
    fifo = [tid for tid, pol in seen.items() if pol == (1, 10)]
    assert len(fifo) >= 2, seen                   # the backend's thread and Zenoh's at least
    assert set(seen.values()) == {(1, 10), (0, 0)}, seen
    assert seen[p.pid] == (0, 0), seen            # the main thread: not on the loop
    assert p.returncode == 0, out[-3000:]


@pytest.mark.parametrize("extra", [[], ["--realtime", "--rt-priority", "0"],
                                   ["--realtime", "--rt-priority", "100"]],
                         ids=["lockstep", "zero", "past-99"])
def test_rt_priority_out_of_place_exits_2_and_runs_nothing(tmp_path, extra):
    """Lockstep at a realtime priority, or a priority outside 1-99 (sched(7)): exit 2 naming
    the option, and no log is written."""
    out = tmp_path / "s.mcap"
    args = cli("run", REPO / "examples/flyaround.csv", "--duration", "1", "--out", out,
               *(extra or ["--rt-priority", "10"]))
    r = subprocess.run(args, capture_output=True, text=True, timeout=300)
    assert r.returncode == 2 and "--rt-priority" in r.stderr, r.stderr
    assert not out.exists()
