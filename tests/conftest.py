"""Shared fixtures: the example rig, its packed parameters, seeded random states."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from rpoemu.model.params import PackedBase, pack_base
from rpoemu.rig import RigConfig, load_rig

REPO = Path(__file__).resolve().parent.parent
EXAMPLE_RIG = REPO / "examples" / "rig.toml"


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


def run_demo(out: Path) -> Path:
    """``make demo``'s session (102.1 s of the V-bar approach, lockstep), its log at ``out``."""
    from rpoemu.cli import main

    assert main(["run", str(DEMO[0]), "--attitude", str(DEMO[1]), "--out", str(out),
                 "--no-progress"]) == 0
    return out


@pytest.fixture(scope="session")
def demo_log(tmp_path_factory) -> Path:
    return run_demo(tmp_path_factory.mktemp("demo") / "session.mcap")
