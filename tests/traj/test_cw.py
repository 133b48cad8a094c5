"""Clohessy-Wiltshire: closed-form transition against numerical integration; forced motion."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.integrate import solve_ivp

from rpoemu.traj import cw

N = cw.mean_motion(400e3)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_closed_form_stm_matches_numerical_integration(seed):
    rng = np.random.default_rng(seed)
    X0 = np.concatenate([rng.normal(scale=50, size=3), rng.normal(scale=0.1, size=3)])
    T = float(rng.uniform(100, 6000))
    sol = solve_ivp(lambda t, X: cw.cw_rhs(N, X), (0, T), X0, rtol=1e-12, atol=1e-12)
    assert np.allclose(cw.stm(N, T) @ X0, sol.y[:, -1], rtol=1e-7, atol=1e-7)


def test_stm_composes_and_starts_at_identity():
    assert np.allclose(cw.stm(N, 0.0), np.eye(6))
    assert np.allclose(cw.stm(N, 700.0) @ cw.stm(N, 300.0), cw.stm(N, 1000.0), atol=1e-12)


def test_holding_on_v_bar_needs_no_thrust_and_moving_on_it_needs_2n_ydot():
    t = np.linspace(0, 100, 101)
    hold = cw.straight_line(N, "vbar", t, np.full(t.size, 20.0))
    assert np.abs(hold.f_m_s2).max() < 1e-15
    s = 20.0 - 0.1 * t
    move = cw.straight_line(N, "vbar", t, s)
    assert np.allclose(move.f_m_s2[5:-5, 0], -2 * N * 0.1, rtol=1e-9)   # f_x = -2 n ydot


def test_r_bar_hover_needs_3_n2_x():
    t = np.linspace(0, 100, 101)
    hover = cw.straight_line(N, "rbar", t, np.full(t.size, 10.0))
    assert np.allclose(hover.f_m_s2[:, 0], -3 * N**2 * -10.0)


def test_free_drift_follows_the_dynamics_without_thrust():
    ap = cw.free_drift(N, np.array([0, -20, 0, 0, 0.01, 0.0]), 600.0, 1.0)
    assert np.abs(ap.f_m_s2[2:-2]).max() < 1e-8        # central differences of the STM path


def test_range_profile_stops_at_holds_and_respects_the_schedule():
    t, s = cw.range_profile([(10, 0.1), (3, 0.05), (0, 0.03)], {11: 60.0, 3: 30.0}, 20.0,
                            0.5, 0.005, 0.5)
    v = -np.gradient(s, t)
    assert s[0] == 20.0 and abs(s[-1] - 0.5) < 1e-9
    assert v.max() <= 0.1 + 1e-9
    at_hold = np.abs(s - 11.0) < 1e-9
    assert at_hold.sum() * 0.5 >= 59.0                  # a minute at 11 m
    assert v[(s < 3.0) & (s > 0.6)].max() <= 0.03 + 1e-6


def test_target_pointing_attitude_looks_at_the_target():
    from rpoemu.model.rotations import quat_to_matrix

    r = np.array([[0.0, -20.0, 0.0], [-10.0, 0.0, 0.0], [-3.0, -4.0, 0.0]])
    R = quat_to_matrix(cw.target_pointing(r))
    assert np.allclose(R[:, :, 1], -r / np.linalg.norm(r, axis=1, keepdims=True))
    assert np.allclose(np.linalg.det(R), 1.0)


def test_a_contact_profile_holds_its_speed_to_the_port_and_ends_there_on_a_sample():
    """end 0 with contact: no braking; from rest at 2 m, +0.01 m/s^2 to 0.08 m/s (8 s,
    0.32 m), then 0.08 m/s for the 1.68 m left: 29 s in all, the port on the last sample."""
    t, s = cw.range_profile([(0, 0.08)], {}, 2.0, 0.0, 0.01, 1.0, contact=True)
    assert s[0] == 2.0 and s[-1] == 0.0 and t[-1] == 29.0
    assert np.allclose(np.diff(t), 1.0)
    steps = -np.diff(s)
    assert np.all(steps > 0)                                       # never stops, never backs
    assert np.allclose(steps[-20:], 0.08, rtol=0, atol=1e-9)       # held to contact
    assert np.all(np.diff(steps) >= -1e-9)                         # no braking anywhere
    assert steps.max() <= 0.08 + 1e-9


def test_gen_end_0_writes_an_approach_ending_at_the_port_at_speed(tmp_path):
    """Read back by rpoemu's own reader: the last state at the target, moving at the closing
    speed; the attitude there the approach's (body +y at the target), not a NaN."""
    from rpoemu.cli import main
    from rpoemu.model.rotations import quat_to_matrix
    from rpoemu.traj.load import load_trajectory

    for profile, axis in (("vbar", 1), ("rbar", 0)):
        oem = tmp_path / f"{profile}.oem"
        assert main(["gen", profile, "--start-m", "1", "--end-m", "0", "--schedule", "0:0.07",
                     "--accel-m-s2", "0.02", "--out", str(oem)]) == 0
        traj = load_trajectory(oem, oem.with_suffix(".aem"))
        r, v = traj.states.r_CT_L_m, traj.states.v_CT_L_m_s
        assert np.array_equal(r[-1], [0.0, 0.0, 0.0])
        want = np.zeros(3)
        want[axis] = 0.07
        assert np.allclose(v[-1], want, atol=1e-9)
        R = quat_to_matrix(traj.attitude.q_LB)
        assert np.all(np.isfinite(R))
        assert np.allclose(R[:, :, 1], want / 0.07, atol=1e-12)       # at the target all along



def test_gen_refuses_an_epoch_whose_profile_ends_past_2262_and_writes_nothing(tmp_path, capsys):
    """The last epoch int64 nanoseconds since 1970 hold is 2262-04-11T23:47:16.854775807
    (2**63 - 1 ns): a drift of two hours from 22:00 that day would end past it, so a file it
    wrote could not be read back; one that ends before it reads back (its last epoch there)."""
    from rpoemu.cli import main
    from rpoemu.traj.load import load_trajectory

    out = tmp_path / "late.oem"
    assert main(["gen", "drift", "--epoch", "2262-04-11T22:00:00", "--duration-s", "7200",
                 "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "`--epoch`" in err or "--epoch" in err
    assert "past 2262-04-11T23:47:16" in err and not out.exists()
    assert not out.with_suffix(".aem").exists()
    assert main(["gen", "drift", "--epoch", "2262-04-11T22:00:00", "--duration-s", "3600",
                 "--out", str(out)]) == 0
    traj = load_trajectory(out, attitude=out.with_suffix(".aem"))
    assert traj is not None
