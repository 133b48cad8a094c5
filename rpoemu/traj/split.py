"""Split the desired plate motion into a coarse base path (ruckig) and a fine platform pose.

Base: x, y of the plate and the yaw of its attitude, followed by a jerk-limited receding
horizon: every replan period ruckig (Community version, state to state only, never
``intermediate_positions``: that would send the problem to a cloud service) plans from the
base's current state to the desired state ``lookahead`` ahead, with ``minimum_duration`` =
lookahead, and the plan is sampled at the control rate until the next replan. ruckig ignores
position limits here, so the floor is checked by the preflight, not trusted to ruckig.
Platform: the desired plate pose relative to the moving base frame, around its home height.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory

from rpoemu.errors import RpoemuError
from rpoemu.session_config import Split
from rpoemu.traj.lab_map import LabPoses
from rpoemu.traj.rotations import matrix_to_euler_zyx


class PlanningError(RpoemuError):
    """ruckig could not plan the base path."""


@dataclass
class BasePath:
    t_s: np.ndarray
    pos: np.ndarray    # (N,3) [x_m, y_m, yaw_rad]
    vel: np.ndarray
    acc: np.ndarray

    @property
    def jerk(self) -> np.ndarray:
        return np.diff(self.acc, axis=0) / np.diff(self.t_s)[:, None]


def base_targets(poses: LabPoses) -> np.ndarray:
    """(N,3) [x, y, yaw] the base should follow: under the plate, heading with its yaw."""
    yaw = np.unwrap(matrix_to_euler_zyx(poses.R_lab)[:, 2])
    return np.column_stack([poses.p_lab_m[:, 0], poses.p_lab_m[:, 1], yaw])


def _limits(split: Split) -> tuple[list[float], list[float], list[float]]:
    return ([split.base_max_velocity_m_s] * 2 + [split.base_max_yaw_rate_rad_s],
            [split.base_max_acceleration_m_s2] * 2 + [split.base_max_yaw_acceleration_rad_s2],
            [split.base_max_jerk_m_s3] * 2 + [split.base_max_yaw_jerk_rad_s3])


def plan_base(t_s: np.ndarray, target: np.ndarray, split: Split) -> BasePath:
    """Receding-horizon ruckig path through ``target`` (N,3), sampled on ``t_s``.

    :raises PlanningError: when ruckig rejects the input or fails to calculate
    """
    dt = 1.0 / split.control_rate_Hz
    every = round(split.control_rate_Hz / split.replan_rate_Hz)
    ahead = round(split.lookahead_s / dt)
    vmax, amax, jmax = _limits(split)
    tv = np.gradient(target, dt, axis=0)
    ta = np.gradient(tv, dt, axis=0)
    vcap, acap = 0.99 * np.array(vmax), 0.99 * np.array(amax)
    n = t_s.size
    pos, vel, acc = np.empty((n, 3)), np.empty((n, 3)), np.empty((n, 3))
    pos[0], vel[0], acc[0] = target[0], 0.0, 0.0          # the rig starts at rest
    otg, inp, traj = Ruckig(3), InputParameter(3), Trajectory(3)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = vmax, amax, jmax
    inp.minimum_duration = split.lookahead_s
    i = 0
    while i < n - 1:
        j = min(i + ahead, n - 1)
        inp.current_position = pos[i].tolist()
        inp.current_velocity = vel[i].tolist()
        inp.current_acceleration = acc[i].tolist()
        inp.target_position = target[j].tolist()
        inp.target_velocity = np.clip(tv[j], -vcap, vcap).tolist() if j < n - 1 else [0.0] * 3
        inp.target_acceleration = np.clip(ta[j], -acap, acap).tolist() if j < n - 1 \
            else [0.0] * 3
        try:
            result = otg.calculate(inp, traj)
        except RuckigError as err:
            raise PlanningError(f"ruckig rejected the base plan at t = {t_s[i]:.3f} s: "
                                f"{err}") from err
        if result not in (Result.Working, Result.Finished):
            raise PlanningError(f"ruckig failed at t = {t_s[i]:.3f} s: {result}")
        for k in range(1, min(every, n - 1 - i) + 1):
            p, v, a = traj.at_time(k * dt)
            pos[i + k], vel[i + k], acc[i + k] = p, v, a
        i += every
    return BasePath(t_s, pos, vel, acc)


def platform_poses(poses: LabPoses, base: BasePath) -> np.ndarray:
    """(N,6) plate pose in the platform base frame [X, Y, Z, roll, pitch, yaw]."""
    c, s = np.cos(base.pos[:, 2]), np.sin(base.pos[:, 2])
    RzT = np.zeros((c.size, 3, 3))
    RzT[:, 0, 0], RzT[:, 0, 1], RzT[:, 1, 0], RzT[:, 1, 1], RzT[:, 2, 2] = c, s, -s, c, 1.0
    d = poses.p_lab_m.copy()
    d[:, :2] -= base.pos[:, :2]
    p_rel = np.einsum("nij,nj->ni", RzT, d)
    R_rel = RzT @ poses.R_lab
    return np.column_stack([p_rel, matrix_to_euler_zyx(R_rel)])
