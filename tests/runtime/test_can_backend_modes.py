"""CanBackend on its own (no session): the velocity mode end to end, against the sim backend."""

from __future__ import annotations

import numpy as np

from rpoemu.runtime.backend import backend_class
from rpoemu.runtime.signals import WheelCommand, WheelMode
from tests.runtime.conftest import REPO


def test_profile_velocity_over_can_moves_the_base_like_the_sim_backend(tmp_path, make_setup):
    rig = tmp_path / "pv.toml"
    rig.write_text((REPO / "examples" / "rig.toml").read_text().replace(
        'mode = "profile_torque"', 'mode = "profile_velocity"'))
    session = str(REPO / "examples" / "session_can.toml")
    wheel = WheelCommand(WheelMode.VELOCITY, np.array([0.8, 0.8, -0.4, -0.4, 0.2, 0.2]))
    runs = {}
    for name in ("sim", "can"):
        setup = make_setup(f"{name}.mcap", backend=name, session=session, plant_rate=None,
                           rig=str(rig))
        with backend_class(name).from_setup(setup) as be:
            be.start(*setup.initial_state())
            runs[name] = [be.step(wheel, be.safe_command()[1])             # legs on brakes
                          for _ in range(250)]                         # 0.5 s
    sim, can = runs["sim"][-1], runs["can"][-1]
    assert np.hypot(*sim.q_b[:2] - runs["sim"][0].q_b[:2]) > 5e-3      # it really moved
    assert np.abs(can.q_b[:6] - sim.q_b[:6]).max() < 1e-6              # pose and castors
    # (six speed targets over-constrain three DOF: the servos fight, as in the paper; the point
    # here is that 0x60FF in VT units reaches them the same as the sim's float targets)
    assert np.abs(can.qd_b[6:] - sim.qd_b[6:]).max() < 1e-3
