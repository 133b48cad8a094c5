"""Every registered backend meets the same contract (the back-to-back pattern)."""

from __future__ import annotations

import numpy as np
import pytest

from rpoemu.errors import BackendNotAvailableError
from rpoemu.runtime.backend import BACKENDS, Backend, backend_class
from rpoemu.runtime.signals import LegCommand, LegMode, WheelMode
from tests.runtime.conftest import REPO

# one session both backends can run: the CAN backend's SYNC rate is 500 Hz
SESSION = str(REPO / "examples" / "session_can.toml")


def _backend(name, make_setup):
    setup = make_setup(backend=name, session=SESSION, plant_rate=None)
    return setup, backend_class(name).from_setup(setup)


@pytest.mark.parametrize("name", sorted(BACKENDS))
def test_backend_contract(name, make_setup):
    setup, be = _backend(name, make_setup)
    with be:
        assert isinstance(be, Backend)
        s0 = be.start(*setup.initial_state())
        assert s0.q_b.shape == (12,) and s0.q_m.shape == (6,) and s0.leg_forces_N.shape == (6,)
        wheel, leg = be.safe_command()
        assert wheel.mode in (WheelMode.VOLTAGE, WheelMode.DISABLED)
        assert np.allclose(wheel.values, 0.0) and leg.mode == LegMode.LOCKED
        s1 = be.step(wheel, leg)
        assert np.all(np.isfinite(s1.q_b)) and np.all(np.isfinite(s1.q_m))
        assert np.abs(s1.q_m - s0.q_m).max() < 1e-3          # holding: the plate barely moves


@pytest.mark.parametrize("name", sorted(BACKENDS))
def test_locking_holds_the_legs_where_they_are_when_locked(name, make_setup):
    """Brakes engaged mid-run grip at the current lengths, not at the start pose's."""
    setup, be = _backend(name, make_setup)
    with be:
        s0 = be.start(*setup.initial_state())
        wheel, _ = be.safe_command()
        push = LegCommand(LegMode.CURRENT, np.full(6, 1.0))      # ~15 % more than the weight
        per_s = round(1e9 / setup.period_ns)
        for _ in range(per_s // 10):                            # 0.1 s
            s = be.step(wheel, push)
        moved = s.leg_lengths_m.copy()
        assert np.abs(moved - s0.leg_lengths_m).max() > 1e-3
        _, lock = be.safe_command()
        for _ in range(per_s // 5):
            s = be.step(wheel, lock)
        assert np.abs(s.leg_lengths_m - moved).max() < 2e-3           # rings about the lock
        assert np.abs(s.leg_lengths_m - s0.leg_lengths_m).max() > 1e-3  # not pulled back


def test_unknown_backend_lists_the_known_ones():
    with pytest.raises(BackendNotAvailableError, match="known: can, sim"):
        backend_class("ethercat")


def test_importing_the_runtime_pulls_in_no_can_stack():
    import subprocess
    import sys

    code = ("import sys, rpoemu.runtime.session, rpoemu.runtime.nodes.backend; "
            "sys.exit(1 if {'can', 'canopen'} & set(sys.modules) else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
