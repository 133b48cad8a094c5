"""Start a session's node processes on this machine (tests, benchmarks, a one-host lab): a
router on a port the kernel picks, its clients in parallel; or a mesh of peers, each
listening on a port the kernel picks and linking to every one before it, started one after
the other (no port is handed out beforehand that another program could take meanwhile).

Each process's output (stdout and stderr) is read by a thread into its ``lines``, so a wait
for a line has a deadline and nothing blocks on a full pipe."""

from __future__ import annotations

import json
import queue
import signal
import subprocess
import sys
import threading
from collections.abc import Sequence
from dataclasses import dataclass, field

from rpoemu.errors import BusError
from rpoemu.runtime.clock import monotonic_ns

READY_S = 120.0
"""How long a process may take to say where it listens (it plans the trajectory first)."""


def cli(*args) -> list[str]:
    return [sys.executable, "-m", "rpoemu.cli", *map(str, args)]


@dataclass
class Proc:
    """One child process and what it printed."""

    popen: subprocess.Popen
    lines: list[str] = field(default_factory=list)
    endpoint: str = ""
    """Where it listens (a router), once it said."""
    _queue: queue.SimpleQueue = field(default_factory=queue.SimpleQueue)

    def __post_init__(self) -> None:
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        for line in self.popen.stdout:
            self._queue.put(line)
        self._queue.put(None)

    def wait_line(self, marker: str, timeout_s: float = READY_S) -> str:
        """The first line (from here on) that contains ``marker``.
        :raises BusError: if the process ends, or says nothing like it in time"""
        deadline = monotonic_ns() + timeout_s * 1e9
        while True:
            left = (deadline - monotonic_ns()) * 1e-9
            try:
                line = self._queue.get(timeout=max(left, 0.0)) if left > 0 else None
            except queue.Empty:
                line = None
            if line is None:
                raise BusError(f"no {marker!r} from {self.popen.args[3:5]} within "
                               f"{timeout_s:g} s: {''.join(self.lines)[-2000:]}")
            self.lines.append(line)
            if marker in line:
                return line

    def wait(self, timeout_s: float) -> int:
        """Its exit code, once ended and its output read (``lines``).
        :raises subprocess.TimeoutExpired: if it does not end in time"""
        code = self.popen.wait(timeout=timeout_s)
        try:                              # the reader thread ends with the pipe's end
            while (line := self._queue.get(timeout=5.0)) is not None:
                self.lines.append(line)
        except queue.Empty:               # a grandchild holds the pipe: what came is enough
            return code
        self._queue.put(None)             # a later call ends at once
        return code

    @property
    def output(self) -> str:
        return "".join(self.lines)

    def signal(self, sig: int) -> None:
        if self.popen.poll() is None:
            self.popen.send_signal(sig)


def _listening(proc: Proc, marker: str) -> list[str]:
    """Where a process says it listens. :raises BusError: if it says nowhere"""
    line = proc.wait_line(marker)
    where = json.loads(line.split(marker, 1)[1])
    if not where or any(e.endswith(":0") for e in where):
        raise BusError(f"{proc.popen.args[3:5]} could not tell where it listens: {line!r}")
    return where


def start_router(extra: Sequence[str] = (), secure: str | None = None, **popen
                 ) -> tuple[Proc, str]:
    """``rpoemu router`` on a free port of 127.0.0.1 (``secure``: a PKI directory, mutual
    TLS and the ACL); the process and its endpoint."""
    listen = ["--listen", "tls/127.0.0.1:0", "--secure", secure] if secure else \
        ["--listen", "tcp/127.0.0.1:0"]
    p = Proc(subprocess.Popen(cli("router", *listen, *extra),
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
                              **popen))
    p.endpoint = _listening(p, "rpoemu router listening on ")[0]
    return p, p.endpoint


def start_nodes(groups: Sequence[str], args_of, peers: bool, popen_of=lambda group: {},
                secure: str | None = None, router_args: Sequence[str] = ()
                ) -> dict[str, Proc]:
    """One ``rpoemu node GROUP`` process per group, keyed by group (and "router" through a
    router). ``args_of(group)`` gives its arguments after the group's name;
    ``popen_of(group)`` extra ``Popen`` arguments (e.g. ``preexec_fn``); ``secure`` a PKI
    directory (through a secured router, each node with its certificate); ``router_args``
    the router's own (e.g. ``--rt-priority``)."""
    procs: dict[str, Proc] = {}
    try:
        if not peers:
            procs["router"], endpoint = start_router(router_args, secure=secure)
            extra = ["--secure", secure] if secure else []
            for g in groups:
                procs[g] = _node(g, [*args_of(g), "--connect", endpoint, *extra], popen_of(g))
            return procs
        earlier: list[str] = []
        for g in groups:
            procs[g] = _node(g, [*args_of(g), "--listen", "tcp/127.0.0.1:0",
                                 *(a for ep in earlier for a in ("--connect", ep))],
                             popen_of(g))
            earlier += _listening(procs[g], "rpoemu node listening on ")
        return procs
    except BaseException:
        stop_all(procs)
        raise


def _node(group: str, args: list[str], popen: dict) -> Proc:
    return Proc(subprocess.Popen(cli("node", group, *args), stdout=subprocess.PIPE,
                                 stderr=subprocess.STDOUT, text=True, **popen))


def stop_all(procs: dict[str, Proc], grace_s: float = 10.0) -> None:
    """SIGTERM to every process still running, SIGKILL to one still there after
    ``grace_s``."""
    for p in procs.values():
        p.signal(signal.SIGTERM)
    for p in procs.values():
        try:
            p.popen.wait(timeout=grace_s)
        except subprocess.TimeoutExpired:
            p.popen.kill()
            p.popen.wait(timeout=10)
