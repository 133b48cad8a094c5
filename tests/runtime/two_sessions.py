"""Two sessions on one rig, with real processes and real Zenoh: session A running and B
started on its router, both started at once, two ``rpoemu run`` on one host, two peer
meshes on one host. Shared by tests/runtime/test_two_sessions.py and the fault campaign.

A "host" is a run directory (``RPOEMU_RUN_DIR``, the host locks): sessions on one host
share one; two hosts on one router get one each, so that the bus alone must tell them
apart."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

from rpoemu.runtime.launch import Proc, cli, start_nodes, start_router, stop_all
from rpoemu.runtime.session_claim import RUN_DIR_ENV
from tests.runtime.conftest import REPO, node_cli_args

CONTROL = "supervisor,reference,base_controller,stewart_controller"
DEVICES = "recorder,backend"
GROUPS = (CONTROL, DEVICES)
BUSY = "another session ("


@dataclass
class Sessions:
    a: dict[str, Proc]
    b: dict[str, Proc]
    codes_a: dict[str, int] = field(default_factory=dict)
    codes_b: dict[str, int] = field(default_factory=dict)
    a_running_when_b_ended: bool = False
    logs: tuple[Path, Path] = (Path(), Path())
    router: Proc | None = None


_RAN: dict[str, Sessions] = {}


def once(scenario):
    """Each scenario runs once per test session, whichever asks first (the tests or the fault
    campaign; its logs stay in that first caller's tmp directory): ~30-60 s of real
    processes each, and the same facts to check."""
    def run(tmp: Path) -> Sessions:
        if scenario.__name__ not in _RAN:
            _RAN[scenario.__name__] = scenario(tmp)
        return _RAN[scenario.__name__]
    run.__name__ = run.__qualname__ = scenario.__name__
    run.__doc__ = scenario.__doc__
    return run


def host(tmp: Path, name: str) -> dict:
    d = tmp / f"host-{name}"
    d.mkdir(exist_ok=True)
    return {"env": {**os.environ, RUN_DIR_ENV: str(d)}}


def until_size(path: Path, size: int, procs, timeout_s: float = 180) -> None:
    """Until the log has ``size`` bytes (the session runs); a process of it that ended
    first is an error."""
    deadline = time.monotonic() + timeout_s
    while not (path.exists() and path.stat().st_size >= size):
        ended = {g: p.popen.poll() for g, p in procs.items() if p.popen.poll() is not None}
        assert not ended and time.monotonic() < deadline, \
            (ended, {g: p.output[-1500:] for g, p in procs.items()})
        time.sleep(0.05)


def _nodes(endpoint: str, args: list[str], popen: dict) -> dict[str, Proc]:
    return {g: Proc(subprocess.Popen(cli("node", g, *args(g), "--connect", endpoint),
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, **popen)) for g in GROUPS}


def _args(duration: float, out: Path, *extra):
    return lambda g: node_cli_args(duration, "sim", *extra,
                                   *(["--out", out] if "recorder" in g else []))


def _wait_all(procs: dict[str, Proc], timeout_s: float) -> dict[str, int]:
    return {g: p.wait(timeout_s) for g, p in procs.items() if g != "router"}


@once
def busy_router(tmp: Path, duration: float = 30.0) -> Sessions:
    """A (two processes, host A) runs through a router; once its log grows, B (the same
    two processes, host B) starts on that router."""
    router, endpoint = start_router()
    logs = (tmp / "router-a.mcap", tmp / "router-b.mcap")
    a = _nodes(endpoint, _args(duration, logs[0]), host(tmp, "a"))
    b: dict[str, Proc] = {}
    try:
        until_size(logs[0], 300_000, a)
        b = _nodes(endpoint, _args(duration, logs[1]), host(tmp, "b"))
        s = Sessions(a, b, logs=logs, router=router)
        s.codes_b = _wait_all(b, 120)
        s.a_running_when_b_ended = all(p.popen.poll() is None for p in a.values())
        s.codes_a = _wait_all(a, 240)
        return s
    finally:
        stop_all({**{f"a {g}": p for g, p in a.items()}, **{f"b {g}": p for g, p in b.items()},
                  "router": router})


@once
def together(tmp: Path, duration: float = 3.0) -> Sessions:
    """A and B (hosts A and B) started at the same moment on one router."""
    router, endpoint = start_router()
    logs = (tmp / "together-a.mcap", tmp / "together-b.mcap")
    a = _nodes(endpoint, _args(duration, logs[0]), host(tmp, "a"))
    b = _nodes(endpoint, _args(duration, logs[1]), host(tmp, "b"))
    try:
        s = Sessions(a, b, logs=logs, router=router)
        s.codes_a, s.codes_b = _wait_all(a, 240), _wait_all(b, 240)
        return s
    finally:
        stop_all({**{f"a {g}": p for g, p in a.items()}, **{f"b {g}": p for g, p in b.items()},
                  "router": router})


def _run(out: Path, duration: float, popen: dict, *extra: str) -> Proc:
    return Proc(subprocess.Popen(
        [sys.executable, "-m", "rpoemu.cli", "run", str(REPO / "examples" / "flyaround.csv"),
         "--duration", str(duration), "--plant-rate", "1000", "--out", str(out),
         "--no-progress", *extra], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        **popen))


@once
def two_runs(tmp: Path, duration: float = 40.0) -> Sessions:
    """Two embedded ``rpoemu run`` of the example rig on one host, B once A's log grows."""
    logs = (tmp / "run-a.mcap", tmp / "run-b.mcap")
    a = {"run": _run(logs[0], duration, host(tmp, "one"))}
    b: dict[str, Proc] = {}
    try:
        until_size(logs[0], 300_000, a)
        b = {"run": _run(logs[1], duration, host(tmp, "one"))}
        s = Sessions(a, b, logs=logs)
        s.codes_b = _wait_all(b, 120)
        s.a_running_when_b_ended = a["run"].popen.poll() is None
        s.codes_a = _wait_all(a, 240)
        return s
    finally:
        stop_all({"a": a["run"], **{f"b {g}": p for g, p in b.items()}})


@once
def two_meshes(tmp: Path, duration: float = 30.0) -> Sessions:
    """Two router-less meshes of peers on one host: A of node processes, B, once A's log
    grows, ``rpoemu run --bus mesh`` (every node its own peer session)."""
    logs = (tmp / "mesh-a.mcap", tmp / "mesh-b.mcap")
    a = start_nodes(GROUPS, _args(duration, logs[0]), peers=True,
                    popen_of=lambda g: host(tmp, "one"))
    b: dict[str, Proc] = {}
    try:
        until_size(logs[0], 300_000, a)
        b = {"run": _run(logs[1], duration, host(tmp, "one"), "--bus", "mesh")}
        s = Sessions(a, b, logs=logs)
        s.codes_b = _wait_all(b, 120)
        s.a_running_when_b_ended = all(p.popen.poll() is None for p in a.values())
        s.codes_a = _wait_all(a, 240)
        return s
    finally:
        stop_all({**{f"a {g}": p for g, p in a.items()}, **{f"b {g}": p for g, p in b.items()}})
