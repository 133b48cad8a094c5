"""Stewart IK/FK round trips, FK failure, Jacobian by finite differences, workspace margins."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rpoemu.model.stewart_kinematics import ForwardKinematicsError, PlatformKinematics


@pytest.fixture(scope="module")
def kin(rig):
    return PlatformKinematics.from_params(rig.platform)


def _pose(seed, kin, scale=1.0):
    rng = np.random.default_rng(seed)
    d = np.concatenate([rng.uniform(-0.03, 0.03, 3), rng.uniform(-0.08, 0.08, 3)]) * scale
    return kin.home_pose + d


@settings(max_examples=100, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_ik_fk_round_trip_over_the_workspace(seed, kin):
    pose = _pose(seed, kin)
    if min(kin.margins(pose).values()) < 0:
        return                                   # outside the workspace: not this test
    lengths = kin.inverse(pose)
    found = kin.forward(lengths)
    assert np.abs(found - pose).max() < 1e-9
    assert np.abs(kin.inverse(found) - lengths).max() < 1e-12


def test_round_trips_cover_the_workspace(kin):
    """Guard for the property test: most sampled poses are inside the workspace."""
    inside = sum(min(kin.margins(_pose(s, kin)).values()) >= 0 for s in range(200))
    assert inside > 100


def test_forward_kinematics_failure_is_reported(kin):
    impossible = np.array([0.05, 2.0, 0.05, 2.0, 0.05, 2.0])
    with pytest.raises(ForwardKinematicsError, match="did not converge|singular") as info:
        kin.forward(impossible, max_iter=20)
    assert "lengths" in str(info.value)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_jacobian_matches_finite_differences(seed, kin):
    pose = _pose(seed, kin)
    J = kin.jacobian(pose)
    h = 1e-7
    fd = np.column_stack([(kin.inverse(pose + h * e) - kin.inverse(pose - h * e)) / (2 * h)
                          for e in np.eye(6)])
    assert np.abs(J - fd).max() < 1e-7


def test_home_pose_is_inside_and_limits_are_detected(kin):
    home = kin.margins(kin.home_pose)
    assert all(v > 0 for v in home.values()), home
    up = kin.home_pose + np.array([0, 0, 0.06, 0, 0, 0])          # legs past 0.45 m
    assert kin.margins(up)["stroke_max_m"] < 0
    down = kin.home_pose - np.array([0, 0, 0.06, 0, 0, 0])
    assert kin.margins(down)["stroke_min_m"] < 0
    tilted = kin.home_pose + np.array([0, 0, 0, 0.0, 0.0, 1.2])  # big yaw: legs lean over
    assert kin.margins(tilted)["base_joint_angle_rad"] < 0


def test_batch_margins_equal_the_single_pose_ones(kin):
    from rpoemu.model.stewart_kinematics import batch_margins

    poses = np.array([_pose(s, kin, scale=1.5) for s in range(40)])
    batch = batch_margins(kin, poses, 1e-3, 0.25, singularity_every=1)
    for k, pose in enumerate(poses):
        single = kin.margins(pose)
        for name, value in single.items():
            assert batch[name][k] == pytest.approx(value, abs=1e-12), name
    L = np.array([kin.inverse(p) for p in poses])
    speed = np.abs(np.diff(L, axis=0)).max(axis=1) / 1e-3
    assert np.allclose(batch["leg_speed_m_s"][1:], 0.25 - speed)
