"""Every registered backend meets the same contract (the back-to-back pattern)."""

from __future__ import annotations

import numpy as np
import pytest

from rpoemu.backend import Backend, backend_class, backend_names
from rpoemu.errors import BackendNotAvailableError
from rpoemu.signals import LegCommand, LegMode, WheelMode
from tests.runtime.conftest import REPO

# one session both backends can run: the CAN backend's SYNC rate is 500 Hz
SESSION = str(REPO / "examples" / "session_can.toml")
# the legs' brakes (rpoemu.plant_sim.backend.BRAKE_STIFFNESS_N_PER_M), written out so that a
# softer brake cannot loosen the holding bound along with itself
BRAKE_N_PER_M = 1.0e5


def _backend(name, make_setup):
    setup = make_setup(backend=name, session=SESSION, plant_rate=None)
    return setup, backend_class(name).from_setup(setup)


@pytest.mark.parametrize("name", backend_names())
def test_backend_contract(name, make_setup):
    """Start, the state's shapes, and the safe command: wheels unpowered, legs on their brakes,
    which hold the plate for 0.5 s within the sag brakes of that stiffness allow."""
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
        sag, tilt = 0.0, 0.0
        for _ in range(round(0.5e9 / setup.period_ns)):          # 0.5 s on the safe command
            s = be.step(wheel, leg)
            sag = max(sag, np.abs(s.q_m[:3] - s0.q_m[:3]).max())
            tilt = max(tilt, np.abs(s.q_m[3:] - s0.q_m[3:]).max())
        bound = _brake_sag_bound_m(setup.rig)
        assert sag < bound, (sag, bound)                 # holding: the brakes carry the plate
        assert tilt < bound / 0.2       # rad: joints 0.2 m from the centre moving that far


def _brake_sag_bound_m(rig) -> float:
    """How far a plate held by the brakes can sink: brakes engaged at the start lengths carry
    no load yet, so the plate drops onto them and, undamped, swings down to twice the static
    sag W / K_z. K_z = sum k cos^2(a_i): six legs of brake stiffness k at a_i from the vertical
    at home; W is at most the plate's and every leg's whole weight. The example rig: 2 x 314 N
    / 4.6e5 N/m = 1.4 mm (its static sag is 0.5 mm). Unheld, a plate falls 1.2 m in 0.5 s."""
    geo = rig.platform.geometry
    top = np.array(geo.top_joints_m) + [0.0, 0.0, geo.nominal_height_m]
    legs = top - np.array(geo.base_joints_m)
    cos_a = legs[:, 2] / np.linalg.norm(legs, axis=1)
    k_z = float(np.sum(BRAKE_N_PER_M * cos_a ** 2))
    leg = rig.platform.leg
    weight = 9.81 * (rig.platform.top_plate.mass_kg
                     + 6 * (leg.cylinder_mass_kg + leg.piston_mass_kg))
    return 2.0 * weight / k_z


@pytest.mark.parametrize("name", backend_names())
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
    with pytest.raises(BackendNotAvailableError, match="known: can, .*sim"):
        backend_class("ethercat")


def test_importing_the_runtime_pulls_in_no_can_stack():
    import subprocess
    import sys

    code = ("import sys, rpoemu.runtime.session, rpoemu.runtime.nodes.backend; "
            "sys.exit(1 if {'can', 'canopen'} & set(sys.modules) else 0)")
    assert subprocess.run([sys.executable, "-c", code]).returncode == 0
