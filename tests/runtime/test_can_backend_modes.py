"""CanBackend on its own (no session): the velocity mode end to end, against the sim backend."""

from __future__ import annotations

import numpy as np
import pytest

from rpoemu.backend import backend_class
from rpoemu.signals import LegCommand, LegMode, WheelCommand, WheelMode
from tests.runtime.conftest import REPO, rig_with_wheel_mode

TOL_IP = 2e-5         # set points quantised to whole encoder counts


@pytest.mark.parametrize(("mode", "pose_tol"), [("profile_velocity", 1e-6),
                                               ("interpolated_position", TOL_IP)])
def test_wheel_speeds_over_can_move_the_base_like_the_sim_backend(tmp_path, make_setup, mode,
                                                                  pose_tol):
    """Profile velocity sends the speeds (0x60FF, VT units); interpolated position streams
    their integral as set points (0x60C1:01, counts) that the drive reaches each period."""
    rig = tmp_path / "pv.toml"
    rig.write_text(rig_with_wheel_mode(mode))
    session = str(REPO / "examples" / "session_can.toml")
    wheel = WheelCommand(WheelMode.VELOCITY, np.array([0.8, 0.8, -0.4, -0.4, 0.2, 0.2]))
    runs = {}
    # a session refuses these modes (its controller commands voltages): the backend API here
    setup = make_setup(backend="sim", session=session, plant_rate=None, rig=str(rig))
    for name in ("sim", "can"):
        with backend_class(name).from_setup(setup) as be:
            be.start(*setup.initial_state())
            runs[name] = [be.step(wheel, be.safe_command()[1])             # legs on brakes
                          for _ in range(250)]                         # 0.5 s
    sim, can = runs["sim"][-1], runs["can"][-1]
    assert np.hypot(*sim.q_b[:2] - runs["sim"][0].q_b[:2]) > 5e-3      # it really moved
    assert np.abs(can.q_b[:6] - sim.q_b[:6]).max() < pose_tol          # pose and castors
    # (six speed targets over-constrain three DOF: the servos fight, as in the paper; the point
    # here is that 0x60FF in VT units reaches them the same as the sim's float targets)
    assert np.abs(can.qd_b[6:] - sim.qd_b[6:]).max() < 1e3 * pose_tol


def test_encoder_metrology_follows_the_plant_from_drive_readings_alone(make_setup):
    """Odometry of the wheel counts (Eqs. 17-18) and forward kinematics of the leg lengths
    against the truth of the plant behind the virtual drives: the base drives 9 cm and turns
    0.37 rad in 2 s; the plate is pushed up, then braked."""
    setup = make_setup(backend="can", session=str(REPO / "examples" / "session_can.toml"),
                       plant_rate=None, metrology="encoders")
    wheel = WheelCommand(WheelMode.VOLTAGE, np.array([3.0, 3.5, -2.0, -2.5, 1.0, 1.2]))
    push = LegCommand(LegMode.CURRENT, np.full(6, 0.95))
    with backend_class("can").from_setup(setup) as be:
        q_b0 = be.start(*setup.initial_state()).q_b
        err_b, err_m = [], []
        for k in range(1000):
            s = be.step(wheel, push if k < 100 else be.safe_command()[1])
            truth = be.sim.state
            err_b.append(np.abs(s.q_b[:6] - truth.q_b[:6]))
            err_m.append(np.abs(s.q_m - truth.q_m))
    assert np.hypot(*truth.q_b[:2] - q_b0[:2]) > 0.05 and abs(truth.q_b[2] - q_b0[2]) > 0.3
    err_b, err_m = np.max(err_b, axis=0), np.max(err_m, axis=0)
    assert err_b[:2].max() < 2e-5 and err_b[2] < 5e-5          # m, rad: no drift to speak of
    assert err_b[3:].max() < 5e-4                                # castor angles, rad
    assert err_m[:3].max() < 2e-5 and err_m[3:].max() < 5e-5     # plate: um-level legs
