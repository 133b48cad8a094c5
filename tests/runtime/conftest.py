"""Session fixtures: a short checked plan of the fly-around example, real Zenoh sessions."""

from __future__ import annotations

import socket
from contextlib import contextmanager
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def session_args(out: Path, duration: float = 1.5, **kw):
    """A request for a short run of the fly-around on the example rig (the sim plant at 1 kHz
    unless told otherwise); a keyword that is no field of the request is an option of the
    backend (``metrology="encoders"``)."""
    from rpoemu.runtime.request import RunRequest

    base = dict(rig=REPO / "examples" / "rig.toml", session=REPO / "examples" / "session.toml",
                duration=duration, out=out, plant_rate=1000.0)
    base.update(kw)
    return RunRequest.of(REPO / "examples" / "flyaround.csv", **base)


def rig_with_wheel_mode(mode: str) -> str:
    """The example rig's text with every wheel drive pinned to ``mode`` (the example leaves
    it to the base controller)."""
    text = (REPO / "examples" / "rig.toml").read_text()
    out = text.replace('kind = "smartmotor"\n', f'kind = "smartmotor"\nmode = "{mode}"\n')
    assert out.count(f'mode = "{mode}"') >= 6
    return out


def node_cli_args(duration: float, backend: str = "sim", *extra) -> list[str]:
    """``rpoemu node GROUP`` arguments after the group's name, for every process of one
    session (the fly-around, the example rig; the sim plant at 1 kHz)."""
    session = "session.toml" if backend == "sim" else "session_can.toml"
    args = [REPO / "examples/flyaround.csv", "--duration", duration, "--backend", backend,
            "--rig", REPO / "examples/rig.toml", "--session", REPO / "examples" / session,
            *(["--plant-rate", 1000] if backend == "sim" else []), *extra]
    return [str(a) for a in args]


def completed_session(out: Path, duration: float, **kw) -> Path:
    """A lockstep session of :func:`session_args` run to its end (``done``); its log."""
    from rpoemu.runtime.run import build_setup
    from rpoemu.runtime.session import run_embedded

    setup, report = build_setup(session_args(out, duration=duration, **kw))
    assert report.feasible
    r = run_embedded(setup, progress=False)
    assert r.state == "done", r.reason
    return out


@pytest.fixture
def make_setup(tmp_path):
    from rpoemu.runtime.run import build_setup

    def make(name: str = "s.mcap", **kw):
        setup, report = build_setup(session_args(tmp_path / name, **kw))
        assert report.feasible
        return setup
    return make


PHYSICS = ("rpoemu.BaseReference", "rpoemu.PlatformReference", "rpoemu.BaseState",
           "rpoemu.PlatformState", "rpoemu.WheelCommand", "rpoemu.LegCommand")


def physics_messages(path) -> list[tuple[str, int, bytes]]:
    """(topic, log_time, bytes) of every control-loop message, sorted: the part of a log that
    must not depend on wall-clock timing."""
    from rpoemu.runtime.mcap_log import read_log

    return sorted((t, lt, d) for t, s, lt, d, _ in read_log(path) if s in PHYSICS)


@contextmanager
def unused_endpoint():
    """A loopback endpoint nothing listens on: its port stays bound (never listening) by this
    test meanwhile, so no other program can take it, and a connect there is refused."""
    s = socket.socket()
    try:
        s.bind(("127.0.0.1", 0))
        yield f"tcp/127.0.0.1:{s.getsockname()[1]}"
    finally:
        s.close()
