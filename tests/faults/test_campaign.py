"""The fault campaign: each fault injected into a real session (Zenoh sessions, processes,
MCAP files, CANopen frames on python-can's virtual buses), measured from what the session
left: when it was detected (session time), what the motors were told, what the log lost,
the exit code and the cause as printed. Nothing may end ``done`` or exit 0 unless the
trajectory completed.

Each test asserts its fault's outcome as the safety rules say it must be (the EXPECTED
table). The last test writes ``out/faults.md`` and compares the outcome columns (not the
timings) with the committed ``docs/faults.md``; ``RPOEMU_WRITE_FAULTS=1`` rewrites the
committed one from this run."""

from __future__ import annotations

import math
import os
import re
import signal
import struct

import pytest

from rpoemu.runtime.codec import encode
from rpoemu.runtime.messages import Heartbeat, SessionEvent, WheelCommand
from tests.faults import campaign as c
from tests.faults import session_rows
from tests.faults.evidence import Row, readable
from tests.runtime.conftest import node_cli_args
from tests.runtime.test_session import _SilentBaseController

EXPECTED = {
    # fault: (state, exit code, motors (regex), cause (regex))
    "stale command (lockstep)": ("faulted", 1, "braked at 0 V",
                                 r"backend: command_watchdog: lockstep: no WheelCommand for "
                                 r"t = 0\.300 s within the liveness deadline of 1 s"),
    "stale command (realtime)": ("faulted", 1, "braked at 0 V",
                                 r"backend: command_watchdog: no command newer than 20 "
                                 r"periods at t = 0\.319 s"),
    "a stalled backend loop (hangs 3 s, its token up)": (
        "faulted", 1, "braked at 0 V", r"^backend silent: no heartbeat for 2 s \(its process "
        r"or thread is stuck\)$"),
    "NaN on base/cmd": ("faulted", 1, "braked at 0 V",
                        r"backend: malformed_command: a malformed command: .*base/cmd: "
                        r"WheelCommand: a value that is not finite"),
    "malformed bytes on base/cmd": ("faulted", 1, "braked at 0 V",
                                    r"backend: malformed_command: a malformed command: "
                                    r".*WheelCommand: 9 bytes, not its 76 of CDR"),
    "a second publisher on base/cmd": ("faulted", 1, "braked at 0 V",
                                       r"backend: command_conflict: two WheelCommands for "
                                       r"t = .* a second publisher on a command key"),
    "a forged end (the recorder's event key names the backend)": (
        "faulted", 1, "braked at 0 V", r"^forged event: rpoemu/tamu-asoc/session/event/recorder "
        r"carries a 'finished' that names node 'backend'$"),
    "a forged heartbeat (base_controller's key names the backend)": (
        "faulted", 1, "braked at 0 V", r"^forged heartbeat: a heartbeat on rpoemu/tamu-asoc/"
        r"heartbeat/base_controller names node 'backend'$"),
    "log disk full (RLIMIT_FSIZE 3 MB)": ("faulted", 1, r"braked \(the backend's events as the "
                                          r"supervisor heard them; not in the log\)",
                                          r"recorder: fault: RecordingError: .*File too large"),
    "SIGINT (rpoemu run)": ("stopped", 130, "braked at 0 V", r"interrupted: SIGINT"),
    "SIGTERM (rpoemu run)": ("stopped", 143, "braked at 0 V", r"interrupted: SIGTERM"),
    "SIGINT twice while braking (CAN, realtime)": (
        "stopped", 130, "braked at 0 V; quick stop to 12 of 12 drives, 12 confirmed",
        r"interrupted: SIGINT"),
    "CAN emcy:wheel3@0.4": ("faulted", 1, "quick stop to 12 of 12 drives, 12 confirmed",
                            r"backend: fault: DriveFaultError: base node 3 \(wheel3\): EMCY "
                            r"0x2310 -> quick stop confirmed by 12 of 12 drives"),
    "CAN heartbeat:leg2@0.4 (realtime)": (
        "faulted", 1, "quick stop to 12 of 12 drives, 12 confirmed",
        r"backend: fault: HeartbeatLostError: platform node 2 \(leg2\): no heartbeat for "),
    "CAN buserror:platform@0.4": ("faulted", 1, "quick stop to 12 of 12 drives, 12 confirmed",
                                  r"backend: fault: CanBusError: platform: bus error frame"),
    "CAN sdo:wheel2 (silent from boot)": (
        "faulted", 1, "quick stop to 12 of 12 drives, 11 confirmed",
        r"backend: fault: BackendInitError: base node 2 \(wheel2\) did not boot"),
    "CAN sdo:wheel1@1 (silent mid-session)": (
        "faulted", 1, "quick stop to 12 of 12 drives, 11 confirmed",
        r"backend: fault: the drives' stop is not confirmed: quick stop confirmed by 11 of 12 "
        r"drives; FAILED: base node 1 \(wheel1\)"),
    "CAN noboot:leg4": ("faulted", 1, "quick stop to 12 of 12 drives, 11 confirmed",
                        r"backend: fault: BackendInitError: platform node 4 \(leg4\) did not "
                        r"boot"),
    "CAN stalefault:wheel4": ("done", 0, "quick stop to 12 of 12 drives, 12 confirmed",
                              r"trajectory complete"),
    "SIGKILL supervisor": ("faulted", 1, "braked at 0 V",
                           r"supervisor lost \(liveliness token gone\) \(as recorder, "),
    "SIGKILL recorder": ("faulted", 1, r"braked \(the backend's events as the supervisor "
                                       r"heard them; not in the log\)",
                         r"node recorder lost \(liveliness token gone\)"),
    "SIGKILL reference": ("faulted", 1, "braked at 0 V",
                          r"node reference lost \(liveliness token gone\)"),
    "SIGKILL base_controller": ("faulted", 1, "braked at 0 V",
                                r"node base_controller lost \(liveliness token gone\)"),
    "SIGKILL stewart_controller": ("faulted", 1, "braked at 0 V",
                                   r"node stewart_controller lost \(liveliness token gone\)"),
    "SIGKILL backend": ("faulted", 1, "none: the backend's process was killed",
                        r"node backend lost \(liveliness token gone\)"),
    "SIGKILL router": ("faulted", 1, "braked at 0 V", r"supervisor lost|node \w+ lost"),
    "SIGINT (rpoemu node backend)": ("stopped", 1, "braked at 0 V",
                                     r"e-stop from backend: interrupted: SIGINT \(process of "
                                     r"backend\)"),
    "an unauthorised publisher on base/cmd (secured bus)": ("done", 0, "none",
                                                            r"trajectory complete"),
    "SIGSTOP supervisor": ("faulted", 1, "braked at 0 V",
                           r"supervisor lost \(supervisor silent: no heartbeat for 2 s "),
    "SIGSTOP recorder": ("faulted", 1, r"braked \(the backend's events as the supervisor "
                                       r"heard them; not in the log\)",
                         r"^recorder silent: no heartbeat for 2 s \(its process or thread "
                         r"is stuck\)$"),
    "SIGSTOP backend": ("faulted", 1, "none: the backend's process was frozen",
                        r"^backend silent: no heartbeat for 2 s \(its process or thread is "
                        r"stuck\)$"),
    **session_rows.EXPECTED,
}
UNORDERED = {"SIGKILL router": (r"node \w+ lost|supervisor lost", "<a node> lost")}
"""Causes whose detail depends on an order nothing fixes: with the router gone, every
node's token vanishes at once, and whichever the supervisor hears first is named."""
ROWS: dict[str, Row] = {}


def _stable(outcome: tuple) -> tuple:
    fault, *rest, cause = outcome
    if fault in UNORDERED:
        cause = re.sub(*UNORDERED[fault], cause)
    return (fault, *rest, cause)


def _embedded(name: str, stem: str, injected: str, replace: dict, **kw):
    def run(tmp, make_setup):
        _, r = c.embedded(make_setup, stem, replace, **kw)
        return c.row_of_result(name, injected, r)
    return run


def _rogue(name: str, payload):
    def run(tmp, make_setup):
        stem = re.sub(r"\W+", "-", name).strip("-").lower()
        _, r = c.embedded(make_setup, stem, during=c.rogue_put(payload),
                          duration=3.0)
        return c.row_of_result(name, "a raw put at 1 s", r)
    return run


def _nan(setup, now_ns):
    """A WheelCommand in CDR (XCDR1: header, int64 stamp_ns, int64 seq, uint8 mode, padding
    to 8, double values[6]) whose first voltage is NaN."""
    bad = b"\x00\x01\x00\x00" + struct.pack("<qqB7x6d", now_ns + 10 * setup.period_ns, 0, 0,
                                             math.nan, 0, 0, 0, 0, 0)
    return setup.keys.base_cmd, bad


def _garbage(setup, now_ns):
    return setup.keys.base_cmd, b"\x00not json"


def _second(setup, now_ns):
    stamp = now_ns - 10 * setup.period_ns      # a period whose command was applied already
    return setup.keys.base_cmd, encode(WheelCommand(stamp_ns=stamp, seq=0, mode="voltage",
                                                    values=[12.0] * 6))


def _forged_end(setup, now_ns):
    """The recorder's own event key, a payload that says the backend finished (before issue
    29 the supervisor took the payload's word and the session ended "done")."""
    return setup.keys.event("recorder"), encode(SessionEvent(
        stamp_ns=now_ns, seq=0, node="backend", kind="finished", text="{}"))


def _forged_beat(setup, now_ns):
    """The base controller's heartbeat key, a payload that names the backend at 1000 s (the
    summary read "ended at (the backend clock) 1000000.000 s")."""
    return setup.keys.heartbeat("base_controller"), encode(Heartbeat(
        stamp_ns=1_000_000 * 10**9, seq=0, node="backend", wall_ns=0))


def _disk_full(tmp, make_setup):
    code, out, _, log = c.cli_run(tmp, "disk", "--duration", 20, "--plant-rate", 1000,
                                  limit_file_bytes=3_000_000)
    return c.row_of_cli("log disk full (RLIMIT_FSIZE 3 MB)", "file size limit 3 MB", code,
                        out, log)


def _signal(name, sigs, *args, can=False):
    def run(tmp, make_setup):
        stem = re.sub(r"\W+", "-", name).strip("-").lower()
        code, out, err, log = c.cli_run(tmp, stem, "--duration", 30, *args, signals=sigs)
        assert "Traceback" not in err, err
        if len(sigs) > 1:                  # the second came while the first stop was under way
            assert "SIGINT again: the stop is under way" in err, err
        return c.row_of_cli(name, f"{', '.join(signal.Signals(s).name for _, s in sigs)} "
                            "mid-session", code, out, log,
                            log.with_suffix("") if can else None)
    return run


def _can(name, drill, *extra, duration=1.5):
    def run(tmp, make_setup):
        stem = re.sub(r"\W+", "-", name).strip("-").lower()
        code, out, _, log = c.cli_run(tmp, stem, "--session", c.SESSION_CAN, "--backend", "can",
                                      "--duration", duration, "--can-fault", drill, *extra)
        return c.row_of_cli(name, f"--can-fault {drill}", code, out, log, log.with_suffix(""))
    return run


def _kill(role, router=False):
    def run(tmp, make_setup):
        procs, ends, out, signalled_ns = c.kill_role(tmp, role, router=router)
        # the supervisor's process reports; when it is the victim, the other nodes' one
        told = next(g for g in procs if "supervisor" in g.split(",") and role != "supervisor"
                    or role == "supervisor" and "recorder" in g.split(","))
        log, _ = readable(out)
        at = c.session_time_at(log, signalled_ns)
        r = c.row_of_cli(f"SIGKILL {role}", f"SIGKILL at t = {at:.2f} s" if at else
                         "SIGKILL", ends[told], procs[told].output, out,
                         backend_alive=role != "backend",
                         status_logged=role not in ("supervisor", "router"))
        if role == "recorder":         # what a killed recorder loses: since its last flush
            last_ns = max(m.wall_ns for _, s, _, _, m in log if s == "rpoemu.Heartbeat")
            r.lost += f"; the log ends {(signalled_ns - last_ns) * 1e-9:.2f} s before the kill"
        return r
    return run


def _interrupt_node(tmp, make_setup):
    """SIGINT to the backend's own node process: it sends the e-stop; the supervisor's
    process reports the stop (exit 1: the trajectory did not complete)."""
    from rpoemu.runtime.launch import start_nodes, stop_all

    out = c.fresh(tmp / "node-sigint.mcap")
    others = ",".join(n for n in c.SIX if n != "backend")
    procs = start_nodes(("backend", others),
                        lambda g: node_cli_args(60.0, "sim", "--out", out), peers=True)
    try:
        c._until_size(out, 2_000_000, procs["backend"].popen)
        procs["backend"].signal(signal.SIGINT)
        backend_code = procs["backend"].wait(90)
        code = procs[others].wait(90)
    finally:
        stop_all(procs)
    assert backend_code == 130, procs["backend"].output       # the process signalled
    assert "Traceback" not in procs["backend"].output
    return c.row_of_cli("SIGINT (rpoemu node backend)", "SIGINT to the backend's process",
                        code, procs[others].output, out)


def _freeze(role):
    """SIGSTOP to one node's process (default deadlines, lockstep peers): the others end the
    session on its silence within the beat deadline, brake and exit, without waiting for it;
    it resumes after that, and ends too."""
    def run(tmp, make_setup):
        procs, ends, out, frozen_ns, ended_after_s = c.freeze_role(tmp, role)
        told = next(g for g in procs if "supervisor" in g.split(",") and role != "supervisor"
                    or role == "supervisor" and "recorder" in g.split(","))
        assert ended_after_s is not None and ended_after_s < FROZEN_END_S, \
            (ended_after_s, procs[told].output)
        log, _ = readable(out)
        at = c.session_time_at(log, frozen_ns)
        return c.row_of_cli(f"SIGSTOP {role}", (f"SIGSTOP at t = {at:.2f} s" if at else
                            "SIGSTOP") + f"; the others ended {ended_after_s:.1f} s later "
                            "(wall), then SIGCONT", ends[told],
                            procs[told].output, out, backend_alive=role != "backend",
                            status_logged=role not in ("supervisor", "recorder"),
                            absent="frozen")
    return run


FROZEN_END_S = 20.0
"""How soon after a freeze the other process must have ended: the beat deadline (2 s in
lockstep), the braking (0.5 s), the recorder's quiet time, the teardown; and on a slow,
loaded host some margin. Today's code: the recorder's freeze ended it after 25-34 s, by the
supervisor's own stuck thread; the backend's after ~21 s (the peer's lease)."""
UNAUTHORISED = "an unauthorised publisher on base/cmd (secured bus)"
STALLED = "a stalled backend loop (hangs 3 s, its token up)"


def _unauthorised(tmp, make_setup):
    """Six node processes on the secured bus; mid-session a process with the operator's
    certificate (the e-stop is all it may put) puts well-formed WheelCommands for every
    period of the session on base/cmd and on wildcards: one that reached the backend would
    be a second command for its period (a fault), so "done" says the router dropped all."""
    import shutil

    import zenoh

    from rpoemu.runtime.keys import Keys
    from rpoemu.runtime.launch import start_nodes, stop_all
    from rpoemu.secure import pki
    from rpoemu.secure.tls import client_config

    shutil.rmtree(tmp / "pki", ignore_errors=True)
    lab = pki.init(tmp / "pki", "tamu-asoc")
    out = c.fresh(tmp / "unauthorised.mcap")
    keys = Keys("tamu-asoc")
    procs = start_nodes(c.SIX, lambda g: node_cli_args(
        3.0, "sim", *(["--out", out] if g in ("recorder", "backend") else [])), peers=False,
        secure=str(lab.dir))
    try:
        c._until_size(out, 300_000, procs["backend"].popen)
        rogue = zenoh.open(client_config(lab, "operator", [procs["router"].endpoint]))
        try:
            for k in range(0, 3000, 10):
                data = encode(WheelCommand(stamp_ns=k * 1_000_000, seq=k, mode="voltage",
                                           values=[7.75] * 6))
                for key in (keys.base_cmd, "rpoemu/**", f"{keys.prefix}/base/*"):
                    rogue.put(key, data)
        finally:
            rogue.close()
        code = procs["supervisor"].wait(240)
        for g, p in procs.items():
            if g not in ("supervisor", "router"):
                p.wait(60)
    finally:
        stop_all(procs)
    log, _ = readable(out)
    assert not [m for _, s, _, _, m in log if s == "rpoemu.WheelCommand"
                and list(m.values) == [7.75] * 6], "a rogue command reached the bus"
    return c.row_of_cli(UNAUTHORISED, "operator's certificate: 900 WheelCommands on "
                        "base/cmd, rpoemu/** and base/*", code, procs["supervisor"].output, out)


RUNS = {
    "stale command (lockstep)": _embedded(
        "stale command (lockstep)", "stale-cmd", "controller stops at 0.3 s",
        {"base_controller": _SilentBaseController}, duration=3.0),
    "stale command (realtime)": _embedded(
        "stale command (realtime)", "stale-cmd-rt", "controller stops at 0.3 s",
        {"base_controller": _SilentBaseController}, duration=1.5, realtime=True),
    # liveness 1.5 s: the controllers' state watchdog (2 liveness deadlines, 3 s) comes after
    # the supervisor's beat deadline (2 s), which names the node that hangs
    STALLED: _embedded(STALLED, "stale-state", "backend hangs at 0.3 s",
                        {"backend": c.StallingBackend}, duration=3.0, liveness_s=1.5),
    "NaN on base/cmd": _rogue("NaN on base/cmd", _nan),
    "malformed bytes on base/cmd": _rogue("malformed bytes on base/cmd", _garbage),
    "a second publisher on base/cmd": _rogue("a second publisher on base/cmd", _second),
    "a forged end (the recorder's event key names the backend)": _rogue(
        "a forged end (the recorder's event key names the backend)", _forged_end),
    "a forged heartbeat (base_controller's key names the backend)": _rogue(
        "a forged heartbeat (base_controller's key names the backend)", _forged_beat),
    "log disk full (RLIMIT_FSIZE 3 MB)": _disk_full,
    "SIGINT (rpoemu run)": _signal("SIGINT (rpoemu run)", [(0.5, signal.SIGINT)],
                                   "--plant-rate", 1000),
    "SIGTERM (rpoemu run)": _signal("SIGTERM (rpoemu run)", [(0.5, signal.SIGTERM)],
                                    "--plant-rate", 1000),
    "SIGINT twice while braking (CAN, realtime)": _signal(
        "SIGINT twice while braking (CAN, realtime)",
        [(0.5, signal.SIGINT), (0.7, signal.SIGINT)], "--session", c.SESSION_CAN,
        "--backend", "can", "--realtime", can=True),
    "CAN emcy:wheel3@0.4": _can("CAN emcy:wheel3@0.4", "emcy:wheel3@0.4"),
    "CAN heartbeat:leg2@0.4 (realtime)": _can("CAN heartbeat:leg2@0.4 (realtime)",
                                             "heartbeat:leg2@0.4", "--realtime"),
    "CAN buserror:platform@0.4": _can("CAN buserror:platform@0.4", "buserror:platform@0.4"),
    "CAN sdo:wheel2 (silent from boot)": _can("CAN sdo:wheel2 (silent from boot)", "sdo:wheel2"),
    "CAN sdo:wheel1@1 (silent mid-session)": _can("CAN sdo:wheel1@1 (silent mid-session)",
                                                  "sdo:wheel1@1"),
    "CAN noboot:leg4": _can("CAN noboot:leg4", "noboot:leg4"),
    "CAN stalefault:wheel4": _can("CAN stalefault:wheel4", "stalefault:wheel4", duration=0.3),
    **{f"SIGKILL {role}": _kill(role) for role in c.SIX},
    "SIGKILL router": _kill("router", router=True),
    "SIGINT (rpoemu node backend)": _interrupt_node,
    **{f"SIGSTOP {role}": _freeze(role) for role in ("supervisor", "recorder", "backend")},
    UNAUTHORISED: _unauthorised,
    **session_rows.RUNS,
}


@pytest.fixture(scope="module")
def tmp(tmp_path_factory):
    return tmp_path_factory.mktemp("faults")


def row(name: str, tmp, make_setup) -> Row:
    if name not in ROWS:
        ROWS[name] = RUNS[name](tmp, make_setup)
    return ROWS[name]


@pytest.fixture(scope="module")
def make_setup(tmp_path_factory):
    from rpoemu.runtime.run import build_setup
    from tests.runtime.conftest import session_args

    where = tmp_path_factory.mktemp("embedded")

    def make(name: str = "s.mcap", **kw):
        setup, report = build_setup(session_args(where / name, **kw))
        assert report.feasible
        return setup
    return make


def test_every_fault_has_its_expected_outcome():
    assert set(RUNS) == set(EXPECTED)


@pytest.mark.timeout(300)
@pytest.mark.parametrize("name", list(RUNS))
def test_fault(name, tmp, make_setup):
    r = row(name, tmp, make_setup)
    state, code, motors, cause = EXPECTED[name]
    assert (r.state, r.exit_code) == (state, code), r
    assert re.fullmatch(motors, r.motors), r
    assert re.search(cause, r.cause), r
    if state != "done":
        assert r.detected != "-", r
    if motors.startswith("braked at"):              # the safe command for the braking time
        assert r.braking_s is not None and r.braking_s >= 0.5 - 1e-9 - 0.002, r
    if name in ("CAN emcy:wheel3@0.4", "CAN buserror:platform@0.4"):   # in its own cycle
        assert abs(float(r.detected) - 0.4) <= 2 / 500, r
    if name == "SIGKILL recorder":     # its promise: a crash loses about 0.5 s (one flush)
        lost_s = float(re.search(r"the log ends ([\d.]+) s before the kill", r.lost).group(1))
        assert lost_s < 0.5 + 0.25, r
    if name.startswith("CAN heartbeat"):        # never before three heartbeat periods
        from rpoemu.rig import load_rig

        silent_ms = int(re.search(r"no heartbeat for (\d+) ms", r.cause).group(1))
        assert silent_ms >= 3 * load_rig(c.RIG).can.heartbeat_ms, r
        assert float(r.detected) >= 0.4 - 2 / 500, r


@pytest.mark.timeout(3600)
def test_the_committed_table_is_this_run_s(tmp, make_setup):
    """Every fault's outcome as ``docs/faults.md`` records it (numbers masked)."""
    from tests.faults.table import committed_outcomes, write_table

    rows = [row(name, tmp, make_setup) for name in RUNS]
    fresh = write_table(rows, c.REPO / "out" / "faults.md")
    if os.environ.get("RPOEMU_WRITE_FAULTS") == "1":
        (c.REPO / "docs" / "faults.md").write_text(fresh)
    assert [_stable(o) for o in committed_outcomes(c.REPO / "docs" / "faults.md")] == \
        [_stable(r.outcome()) for r in rows]
