"""How the campaign injects each fault into a real session: nodes replaced in an embedded
session, ``rpoemu run`` and ``rpoemu node`` processes signalled or killed, a rogue publisher
on the bus, a log disk made full by RLIMIT_FSIZE, the CAN fault drills."""

from __future__ import annotations

import resource
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

from rpoemu.runtime.launch import start_nodes, stop_all
from rpoemu.runtime.nodes import NODES
from rpoemu.runtime.nodes.backend import BackendNode
from rpoemu.runtime.session import run_embedded
from tests.faults.evidence import Row, detected, lost_states, motors_told, readable
from tests.runtime.conftest import node_cli_args
from tests.runtime.test_session import _keeping_nodes, _until_session_time

REPO = Path(__file__).resolve().parents[2]
TRAJ = REPO / "examples" / "flyaround.csv"
RIG = REPO / "examples" / "rig.toml"
SESSION = REPO / "examples" / "session.toml"
SESSION_CAN = REPO / "examples" / "session_can.toml"


class StallingBackend(BackendNode):
    """Alive, but stops for 3 s of wall time at 0.3 s of session time (a loop that hangs,
    then goes on: the session has faulted meanwhile, so it brakes)."""

    def publish(self, k, s):
        if k * self.setup.period_ns == 300_000_000:
            time.sleep(3.0)
        super().publish(k, s)


def embedded(make_setup, name: str, replace: dict | None = None, during=None, **kw):
    """An embedded session with nodes replaced and ``during(setup, made)`` run beside it
    (``made``: role -> (node, bus), filled as the session builds them)."""
    from rpoemu.runtime import session as sess

    liveness = kw.pop("liveness_s", 1.0)
    setup = make_setup(f"{name}.mcap", **kw)
    setup.liveness_s = liveness
    saved, original, made = dict(NODES), sess.node_class, {}
    try:
        for role, cls in (replace or {}).items():
            NODES[role] = (cls.__module__, cls.__name__)
        sess.node_class = _keeping_nodes(original, made)
        if during is not None:
            threading.Thread(target=during, args=(setup, made), daemon=True).start()
        return setup, run_embedded(setup, progress=False)
    finally:
        sess.node_class = original
        NODES.clear()
        NODES.update(saved)


def rogue_put(payload_of, at_ns: int = 1_000_000_000):
    """``during`` for ``embedded``: at ``at_ns`` of session time, a raw put of
    ``payload_of(setup, now_ns)`` (key, bytes) on the session's Zenoh session: a publisher
    that is none of the session's nodes."""
    def during(setup, made) -> None:
        _until_session_time(made, at_ns)
        key, data = payload_of(setup, made["backend"][0].sim_ns)
        made["supervisor"][1].session.put(key, data)
    return during


def foreign_statuses(setup, made) -> None:
    """``during`` for ``embedded``: at 1 s of session time, two "faulted" statuses on
    session/status that no node of the session put: one with another session's id, one
    with none (as an older supervisor's)."""
    import json

    _until_session_time(made, 1_000_000_000)
    now = made["backend"][0].sim_ns
    for other in ({"session_id": "0123456789ab"}, {}):
        made["supervisor"][1].session.put(setup.keys.status, json.dumps(
            {"stamp_ns": now, "seq": 0, "state": "faulted", "reason": "another session's",
             **other}).encode())


def row_of_result(fault: str, injected: str, result, can_prefix: Path | None = None) -> Row:
    log, how = readable(result.mcap)
    motors, held = motors_told(log, can_prefix)
    return Row(fault, injected, detected(log, state=result.state), motors, held,
               lost_states(log, _published(result.stats)) + f" ({how})", result.state,
               result.exit_code, result.reason)


def _published(stats: str) -> int | None:
    import json

    return json.loads(stats).get("states_published") if stats else None


def cli_run(tmp: Path, name: str, *args, signals=(), limit_file_bytes: int | None = None,
            timeout_s: float = 180):
    """``rpoemu run`` as a process; ``signals``: (seconds after the log has its first 300 KB,
    signal) pairs. Returns (exit code, stdout, stderr, log path)."""
    out = fresh(tmp / f"{name}.mcap")
    preexec = None
    if limit_file_bytes is not None:
        def preexec():   # SIGXFSZ is ignored by Python: a write past the limit fails, EFBIG
            resource.setrlimit(resource.RLIMIT_FSIZE, (limit_file_bytes, limit_file_bytes))
    p = subprocess.Popen([sys.executable, "-m", "rpoemu.cli", "run", str(TRAJ), "--out",
                          str(out), "--no-progress", *map(str, args)], stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True, preexec_fn=preexec)
    try:
        if signals:
            _until_size(out, 300_000, p)
            t0 = time.monotonic()
            for after_s, sig in signals:
                time.sleep(max(0.0, t0 + after_s - time.monotonic()))
                p.send_signal(sig)
        stdout, stderr = p.communicate(timeout=timeout_s)
    finally:
        if p.poll() is None:
            p.kill()
            p.communicate()
    return p.returncode, stdout, stderr, out


def fresh(log: Path) -> Path:
    """The log's path with nothing left there by an earlier run of the same fault (a log
    already 2 MB long would be taken for this session's progress)."""
    for old in log.parent.glob(f"{log.stem}.*"):
        old.unlink()
    return log


def fresh_dir(d: Path) -> Path:
    """An empty directory at ``d`` (nothing left by an earlier run of the same fault)."""
    import shutil

    shutil.rmtree(d, ignore_errors=True)
    d.mkdir(parents=True)
    return d


def _until_size(path: Path, size: int, p, timeout_s: float = 120) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and (not path.exists() or path.stat().st_size < size):
        if p.poll() is not None:
            raise AssertionError(f"{p.args} ended early: {p.communicate()}")
        time.sleep(0.05)
    assert path.exists() and path.stat().st_size >= size, f"{path} never reached {size} B"


def reason_line(stdout: str) -> tuple[str, str]:
    """(state, reason) from a summary's first line ``session STATE: REASON``."""
    for line in stdout.splitlines():
        if line.startswith("session "):
            head, _, reason = line[len("session "):].partition(": ")
            return head, reason
    return "?", stdout[-300:]


def row_of_cli(fault: str, injected: str, code: int, stdout: str, out: Path,
               can_prefix: Path | None = None, backend_alive: bool = True,
               status_logged: bool = True, absent: str = "killed") -> Row:
    """A row from a log and what a process printed (its summary: the cause, the events the
    supervisor heard, the states the backend published). ``status_logged``: the final status
    reached the recorder (not when the supervisor or the bus itself died)."""
    log, how = readable(out)
    motors, held = motors_told(log, can_prefix, backend_alive, absent)
    if held is None and "event backend: estop: " in stdout and "braking" in stdout:
        motors = "braked (the backend's events as the supervisor heard them; not in the log)"
    state, reason = reason_line(stdout)
    statuses = [m.state for _, s, _, _, m in log if s == "rpoemu.SessionStatus"]
    if how == "closed" and status_logged:     # the log's last status says what was printed
        assert statuses[-1] == state, (fault, statuses, state)
    published = _number_after(stdout, "states published")
    return Row(fault, injected, detected(log, stdout, state), motors, held,
               lost_states(log, published) + f" ({how})", state, code, reason)


def _number_after(text: str, label: str) -> int | None:
    for line in text.splitlines():
        if line.strip().startswith(label):
            return int(line.split()[-1])
    return None


SIX = ("supervisor", "recorder", "reference", "base_controller", "stewart_controller",
       "backend")


def kill_role(tmp: Path, role: str, sig: int = signal.SIGKILL, router: bool = False,
              duration: float = 60.0):
    """The role in a process of its own, the other five sharing one, as peers (or clients
    of a router, which is then the victim when ``role`` is "router"). Once the log has 2 MB
    (a few seconds into the session), ``sig`` goes to the victim. Returns the processes, the
    log, and the victim's session time at the signal (from the backend's heartbeats)."""
    out = fresh(tmp / f"kill-{role}.mcap")
    others = ",".join(n for n in SIX if n != role)
    groups = (role, others) if role in SIX else (others,)
    by_group = start_nodes(groups, lambda g: node_cli_args(duration, "sim", "--out", out),
                           peers=not router)
    try:
        victim = by_group["router"] if role == "router" else by_group[role]
        _until_size(out, 2_000_000, victim.popen)
        signalled_ns = time.time_ns()
        victim.signal(sig)
        ends = {g: p.wait(90) for g, p in by_group.items() if p is not victim}
    finally:
        stop_all(by_group)
    return by_group, ends, out, signalled_ns


def session_time_at(log, wall_ns: int) -> float | None:
    """The backend's session time at a wall-clock instant, from its heartbeats."""
    beats = sorted((m.wall_ns, m.stamp_ns) for _, s, _, _, m in log
                   if s == "rpoemu.Heartbeat" and m.node == "backend")
    before = [b for b in beats if b[0] <= wall_ns]
    return before[-1][1] * 1e-9 if before else None


def freeze_role(tmp: Path, role: str, limit_s: float = 90.0):
    """The role in a process of its own, the other five sharing one, as peers, lockstep with
    the default deadlines. Once the log has 2 MB, SIGSTOP to the victim (a frozen process:
    its token stays up); it resumes (SIGCONT) once the other process has ended, or after
    ``limit_s``. Returns the processes, their exit codes, the log, the wall time of the
    freeze and how long after it the other process ended (None: it did not)."""
    out = fresh(tmp / f"freeze-{role}.mcap")
    others = ",".join(n for n in SIX if n != role)
    by_group = start_nodes((role, others), lambda g: node_cli_args(60.0, "sim", "--out", out),
                           peers=True)
    try:
        victim, rest = by_group[role], by_group[others]
        _until_size(out, 2_000_000, victim.popen)
        frozen_ns, t0 = time.time_ns(), time.monotonic()
        victim.signal(signal.SIGSTOP)
        try:
            rest.popen.wait(limit_s)
            ended_after_s = time.monotonic() - t0
        except subprocess.TimeoutExpired:
            ended_after_s = None
        victim.signal(signal.SIGCONT)
        ends = {g: p.wait(90) for g, p in by_group.items()}
    finally:
        stop_all(by_group)
    return by_group, ends, out, frozen_ns, ended_after_s
