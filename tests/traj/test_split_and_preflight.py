"""Lab mapping, ruckig split and the preflight (`rpoemu check`)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import msgspec
import numpy as np
import pytest

from rpoemu.errors import ConfigError
from rpoemu.model.rotations import euler_zyx_to_quat
from rpoemu.session_config import (
    default_session_path,
    load_session,
    parse_session,
    with_control_rate,
)
from rpoemu.traj.lab_map import axis_matrix, map_to_lab
from rpoemu.traj.load import load_trajectory
from rpoemu.traj.preflight import make_plan, preflight
from rpoemu.traj.split import plan_base

EXAMPLES = Path(__file__).resolve().parents[2] / "examples"


@pytest.fixture(scope="module")
def session():
    return with_control_rate(load_session(default_session_path()), 1000.0)   # the rig's


def test_lab_map_scales_turns_and_places(session):
    lab = session.lab
    t = np.array([0.0, 10.0])
    r = np.array([[0.0, -20.0, 0.0], [1.0, -19.0, 0.5]])
    q = np.tile([1.0, 0, 0, 0], (2, 1))
    p = map_to_lab(lab, t, r, q)
    A = axis_matrix(lab.axes)
    assert np.allclose(p.p_lab_m, np.asarray(lab.origin_m) + lab.distance_scale * r @ A.T)
    assert np.allclose(p.R_lab, np.eye(3))                  # aligned chaser: home attitude
    assert np.allclose(p.t_s, lab.time_scale * t)
    # similitude: lab velocity = lambda / tau x orbit velocity
    fast = msgspec.structs.replace(lab, time_scale=0.5)
    p2 = map_to_lab(fast, t, r, q)
    v_orbit = (r[1] - r[0]) / 10.0
    v_lab = (p2.p_lab_m[1] - p2.p_lab_m[0]) / (p2.t_s[1] - p2.t_s[0])
    assert np.allclose(np.abs(v_lab), np.abs(A @ v_orbit) * lab.distance_scale / 0.5)


def test_attitude_maps_by_conjugation(session):
    q = euler_zyx_to_quat(0.0, 0.0, 0.3)            # yaw about the orbit normal N
    p = map_to_lab(session.lab, np.zeros(1), np.zeros((1, 3)), q)
    # lab z = -N, so a +0.3 rad turn about N is a -0.3 rad turn about lab z
    assert np.isclose(np.arctan2(p.R_lab[0, 1, 0], p.R_lab[0, 0, 0]), -0.3)


def test_left_handed_axes_and_bad_keys_are_config_errors():
    text = default_session_path().read_text()
    with pytest.raises(ConfigError, match="left-handed"):
        parse_session(text.replace('["+T", "+R", "-N"]', '["+T", "+R", "+N"]'))
    with pytest.raises(ConfigError) as info:
        parse_session(text.replace("lookahead_s = 0.5", "lookahead_s = 0.5\nlook_ahead = 1"))
    assert info.value.key == "split.look_ahead" and info.value.reason == "unknown key"
    odd = text.replace("replan_rate_Hz = 100.0", "replan_rate_Hz = 300.0")
    with pytest.raises(ConfigError, match=r"the rig's rate \(1000 Hz\) must be an integer "
                       "multiple"):                     # the rate left to the rig: when known
        with_control_rate(parse_session(odd), 1000.0, whose="the rig's rate")
    with pytest.raises(ConfigError, match="integer multiple"):   # its own: at once
        parse_session(odd.replace("[split]\n", "[split]\ncontrol_rate_Hz = 1000.0\n"))


def _limits_of(split):
    return (np.array([split.base_max_velocity_m_s] * 2 + [split.base_max_yaw_rate_rad_s]),
            np.array([split.base_max_acceleration_m_s2] * 2
                     + [split.base_max_yaw_acceleration_rad_s2]),
            np.array([split.base_max_jerk_m_s3] * 2 + [split.base_max_yaw_jerk_rad_s3]))


def test_base_path_respects_limits_and_catches_up_with_a_ramp(session):
    split = session.split
    t = np.arange(0, 20.0, 1e-3)
    target = np.column_stack([0.1 * t, 0.05 * t, 0.02 * t])
    base = plan_base(t, target, split)
    v, a, j = _limits_of(split)
    assert np.all(np.abs(base.vel) <= v + 1e-9)
    assert np.all(np.abs(base.acc) <= a + 1e-9)
    assert np.all(np.abs(base.jerk) <= j + 1e-6)
    late = (t > 10.0) & (t < 18.0)      # caught up; before the end, where the base stops
    assert np.abs(base.pos[late] - target[late]).max() < 1e-5     # no lag (10 um; 5 cm if
    #                                                                 it lagged by lookahead)
    assert np.abs(base.vel[late] - [0.1, 0.05, 0.02]).max() < 2e-4   # ruckig re-plans: 0.1 mm/s
    tail = np.arange(t.size + 4000) * 1e-3                         # target held for 4 s
    held = np.vstack([target, np.repeat(target[-1:], 4000, axis=0)])
    stop = plan_base(tail, held, split, held_from=t.size - 1)
    assert np.abs(stop.vel[-1]).max() < 1e-9                       # the base ends at rest
    assert np.abs(stop.pos[-1] - target[-1]).max() < 1e-9


def test_fine_motion_stays_on_the_platform(session):
    """A 2 mm, 2 Hz wiggle on a slow approach: the jerk-limited base cannot follow it, the
    platform residual carries it."""
    split = session.split
    from rpoemu.traj.lab_map import LabPoses
    from rpoemu.traj.split import base_targets

    t = np.arange(0, 10.0, 1e-3)
    x = 0.02 * t + 0.002 * np.sin(2 * np.pi * 2 * t)
    poses = LabPoses(t, np.column_stack([x, 0 * t, 0 * t]), np.tile(np.eye(3), (t.size, 1, 1)))
    target = base_targets(poses, split.base_smoothing_s, 1e-3)
    assert np.abs(target[2000:8000, 0] - 0.02 * t[2000:8000]).max() < 2e-5   # wiggle removed
    base = plan_base(t, target, split)
    residual = x - base.pos[:, 0]
    window = (t > 3) & (t < 9)                 # after start-up, before the end
    assert 0.001 < np.abs(residual[window]).max() < 0.004


def test_no_ruckig_waypoints_anywhere():
    """The community ruckig sends intermediate waypoints to a cloud service: never used."""
    pkg = Path(__file__).resolve().parents[2] / "rpoemu"
    for path in pkg.rglob("*.py"):
        code = "\n".join(line.split("#")[0] for line in path.read_text().splitlines())
        code = re.sub(r'"""[\s\S]*?"""', "", code)
        assert "intermediate_positions" not in code, path


def _check(*args):
    return subprocess.run([sys.executable, "-m", "rpoemu.cli", "check", *map(str, args)],
                          capture_output=True, text=True)


@pytest.mark.parametrize("args", [("vbar_final_approach.oem", "--attitude",
                                   "vbar_final_approach.aem"),
                                  ("rbar_approach.csv",), ("flyaround.csv",)])
def test_examples_pass_the_preflight(args):
    r = _check(*[EXAMPLES / a if a.endswith((".oem", ".aem", ".csv")) else a for a in args],
               "--json")
    assert r.returncode == 0, r.stdout + r.stderr
    out = json.loads(r.stdout)
    assert out["feasible"] is True and out["first_violation"] is None
    assert out["duration_s"] > 200
    assert out["samples"] == round(out["duration_s"] * 1000) + 1
    assert min(out["margins"].values()) > -1e-9
    assert {"floor_m", "base_velocity_m_s", "base_jerk_m_s3", "platform_stroke_max_m",
            "platform_base_joint_angle_rad", "platform_leg_speed_m_s",
            "platform_singularity"} <= set(out["margins"])


def test_an_infeasible_plan_exits_1_and_names_the_first_violation(tmp_path, session):
    text = default_session_path().read_text().replace("distance_scale = 0.2",
                                                      "distance_scale = 0.5")
    s = tmp_path / "big.toml"
    s.write_text(text)
    r = _check(EXAMPLES / "vbar_final_approach.oem", "--session", s, "--json")
    assert r.returncode == 1, r.stderr
    fv = json.loads(r.stdout)["first_violation"]
    assert fv["constraint"] == "floor_m" and fv["by"] > 0 and fv["t_s"] == 0.0
    r = _check(EXAMPLES / "vbar_final_approach.oem", "--session", s)
    assert r.returncode == 1 and "first violation: t = 0.000 s, floor_m by" in r.stdout


def test_a_wiggle_too_big_for_the_platform_is_caught(tmp_path):
    rows = ["t_s,x_m,y_m,z_m"]
    rows += [f"{k * 0.01:.2f},0,{-20 + 0.002 * k:.6f},{0.4 * np.sin(2 * np.pi * k * 0.01):.6f}"
             for k in range(1000)]                      # 0.4 m orbit-normal at 1 Hz
    (tmp_path / "w.csv").write_text("\n".join(rows) + "\n")
    r = _check(tmp_path / "w.csv", "--json")
    assert r.returncode == 1
    fv = json.loads(r.stdout)["first_violation"]
    assert fv["constraint"].startswith("platform_")


def test_plan_is_deterministic(session, rig):
    traj = load_trajectory(EXAMPLES / "flyaround.csv")
    a, b = make_plan(traj, session), make_plan(traj, session)
    assert np.array_equal(a.base.pos, b.base.pos)
    assert np.array_equal(a.platform_pose, b.platform_pose)
    report, plan = preflight(traj, rig, session)
    assert report.feasible
    assert np.abs(plan.base.vel[-1]).max() < 1e-9          # the plan leaves the base at rest
    assert plan.base.t_s[-1] >= traj.duration_s
