"""Logs made by real sessions for the analysis tests (module-scoped: a session costs
seconds)."""

from __future__ import annotations

import pytest

from tests.conftest import REPO
from tests.log.rewrite import decoded
from tests.runtime.conftest import session_args


@pytest.fixture(scope="session")
def session_log(tmp_path_factory):
    """A 3 s lockstep session of the fly-around on the sim backend: its log's path."""
    from rpoemu.runtime.run import build_setup
    from rpoemu.runtime.session import run_embedded

    out = tmp_path_factory.mktemp("logs") / "flyaround.mcap"
    setup, report = build_setup(session_args(out, duration=3.0))
    assert report.feasible
    r = run_embedded(setup, progress=False)
    assert r.state == "done", r.reason
    return out


@pytest.fixture(scope="session")
def faulted_log(tmp_path_factory):
    """A real session on the virtual CAN bus faulted by an EMCY drill on wheel 3 at 0.5 s."""
    from rpoemu.cli import main

    out = tmp_path_factory.mktemp("faulted") / "emcy.mcap"
    assert main(["run", str(REPO / "examples" / "flyaround.csv"), "--backend", "can",
                 "--can-interface", "virtual", "--session",
                 str(REPO / "examples" / "session_can.toml"), "--can-fault", "emcy:wheel3@0.5",
                 "--duration", "2", "--out", str(out), "--no-progress"]) == 1
    return out


def last_status(path) -> dict:
    """The log's last SessionStatus, read by the mcap package (apart from rpoemu's reader)."""
    return [m for _, name, _, _, m in decoded(path) if name == "rpoemu.SessionStatus"][-1]
