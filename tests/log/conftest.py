"""Logs made by real sessions for the analysis tests (module-scoped: a session costs
seconds)."""

from __future__ import annotations

import pytest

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
