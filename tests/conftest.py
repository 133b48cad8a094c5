"""Shared fixtures: the example rig, its packed parameters, seeded random states."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rpoemu.model.params import PackedBase, pack_base
from rpoemu.rig import RigConfig, load_rig

REPO = Path(__file__).resolve().parent.parent
EXAMPLE_RIG = REPO / "examples" / "rig.toml"


@pytest.fixture(scope="session", autouse=True)
def run_dir(tmp_path_factory) -> Path:
    """This test run's host locks (``rpoemu/runtime/session_claim.py``): other test runs on
    this machine use the example rig too, and must not refuse ours (or ours theirs). A test
    of two sessions on one host gives both this directory, or each one of its own for two
    hosts."""
    from rpoemu.runtime.session_claim import RUN_DIR_ENV

    d = tmp_path_factory.mktemp("run")
    mp = pytest.MonkeyPatch()
    mp.setenv(RUN_DIR_ENV, str(d))
    yield d
    mp.undo()


@pytest.fixture(scope="session")
def rig() -> RigConfig:
    return load_rig(EXAMPLE_RIG)


@pytest.fixture(scope="session")
def packed(rig: RigConfig) -> PackedBase:
    return pack_base(rig.base)


def random_state(seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A random configuration q (angles anywhere) and base velocity v."""
    rng = np.random.default_rng(seed)
    q = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 4),
                        rng.uniform(-50, 50, 6)])
    v = np.concatenate([rng.uniform(-0.5, 0.5, 2), rng.uniform(-1, 1, 1)])
    return q, v


# -- full-length logs of real sessions, made once per test run: verdicts are tested on these,
# not only on short fixtures (a bug of length hides in a 3 s log)
DEMO = (REPO / "examples" / "vbar_demo.oem", REPO / "examples" / "vbar_demo.aem")
HOUR_RATE_HZ = 100.0
"""The hour-long session's control rate: 360 000 periods (2 M messages, 0.5 GB of log) in
about two minutes here, where the rig's 1 kHz would take nine."""


def run_demo(out: Path) -> Path:
    """``make demo``'s session (102.1 s of the V-bar approach, lockstep), its log at ``out``."""
    from rpoemu.cli import main

    assert main(["run", str(DEMO[0]), "--attitude", str(DEMO[1]), "--out", str(out),
                 "--no-progress"]) == 0
    return out


@pytest.fixture(scope="session")
def demo_log(tmp_path_factory) -> Path:
    return run_demo(tmp_path_factory.mktemp("demo") / "session.mcap")


@pytest.fixture(scope="session")
def hour_log(tmp_path_factory) -> Path:
    """An hour of a generated fly-around (``rpoemu gen flyaround --duration-s 3600``) run in
    lockstep at :data:`HOUR_RATE_HZ`: its log."""
    from rpoemu.cli import main

    d = tmp_path_factory.mktemp("hour")
    assert main(["gen", "flyaround", "--duration-s", "3600", "--out", str(d / "fly.oem")]) == 0
    text = (REPO / "examples" / "session.toml").read_text()
    session = text.replace("replan_rate_Hz = 100.0",
                           f"replan_rate_Hz = 50.0\ncontrol_rate_Hz = {HOUR_RATE_HZ}")
    assert session != text
    (d / "session.toml").write_text(session)
    out = d / "hour.mcap"
    assert main(["run", str(d / "fly.oem"), "--session", str(d / "session.toml"),
                 "--out", str(out), "--no-progress"]) == 0
    return out
