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

import gc
from dataclasses import dataclass

import numpy as np
from ruckig import InputParameter, Result, Ruckig, RuckigError, Trajectory
from scipy.ndimage import uniform_filter1d

from rpoemu.errors import RpoemuError
from rpoemu.model.rotations import matrix_to_euler_zyx
from rpoemu.session_config import Split
from rpoemu.traj.lab_map import LabPoses

EULER_CHUNK = 65_536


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


def base_targets(poses: LabPoses, smoothing_s: float, dt_s: float) -> np.ndarray:
    """(N,3) [x, y, yaw] the base should follow: under the plate, heading with its yaw,
    low-passed by a zero-phase triangular moving average ``smoothing_s`` wide.

    The filter keeps ramps and constant-velocity legs exactly and removes fast, small
    motion (which the platform then carries); without it the receding horizon chases the
    fine motion's velocity and acceleration and amplifies it.
    """
    yaw = np.empty(poses.R_lab.shape[0])
    for a in range(0, yaw.size, EULER_CHUNK):         # elementwise: bounded temporaries
        yaw[a:a + EULER_CHUNK] = matrix_to_euler_zyx(poses.R_lab[a:a + EULER_CHUNK])[:, 2]
    yaw = np.unwrap(yaw)
    raw = np.column_stack([poses.p_lab_m[:, 0], poses.p_lab_m[:, 1], yaw])
    width = 2 * round(smoothing_s / dt_s / 4) + 1          # odd: centred, no time shift
    if width == 1:
        return raw
    once = uniform_filter1d(raw, width, axis=0, mode="nearest")
    return uniform_filter1d(once, width, axis=0, mode="nearest")


def _limits(split: Split) -> tuple[list[float], list[float], list[float]]:
    return ([split.base_max_velocity_m_s] * 2 + [split.base_max_yaw_rate_rad_s],
            [split.base_max_acceleration_m_s2] * 2 + [split.base_max_yaw_acceleration_rad_s2],
            [split.base_max_jerk_m_s3] * 2 + [split.base_max_yaw_jerk_rad_s3])


def plan_base(t_s: np.ndarray, target: np.ndarray, split: Split, held_from: int | None = None
              ) -> BasePath:
    """Receding-horizon ruckig path through ``target`` (N,3), sampled on ``t_s``.

    From sample ``held_from`` on the target is the final pose, held: the base then stops on it
    time-optimally (a minimum duration would only approach it asymptotically).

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
    held_from = n - 1 if held_from is None else held_from
    starts = np.arange(0, n - 1, every)
    ends = np.minimum(starts + ahead, n - 1)
    goal_p = target[ends].tolist()                    # ruckig takes lists: convert once
    goal_v = np.clip(tv[ends], -vcap, vcap).tolist()
    goal_a = np.clip(ta[ends], -acap, acap).tolist()
    out = np.empty((n, 9))                            # [pos, vel, acc] per sample
    out[0, :3], out[0, 3:] = target[0], 0.0           # the rig starts at rest
    state = (target[0].tolist(), [0.0] * 3, [0.0] * 3)
    otg, inp, traj = Ruckig(3), InputParameter(3), Trajectory(3)
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = vmax, amax, jmax
    block = [[0.0] * 9 for _ in range(every)]
    gc_was_on = gc.isenabled()
    gc.disable()                  # millions of short-lived lists: collection would dominate
    try:
        for m, i in enumerate(starts.tolist()):
            inp.current_position, inp.current_velocity, inp.current_acceleration = state
            if ends[m] == n - 1:
                inp.target_position, inp.target_velocity, inp.target_acceleration = \
                    goal_p[m], [0.0] * 3, [0.0] * 3
            else:
                inp.target_position, inp.target_velocity, inp.target_acceleration = \
                    goal_p[m], goal_v[m], goal_a[m]
            inp.minimum_duration = split.lookahead_s if i < held_from else None
            try:
                result = otg.calculate(inp, traj)
            except RuckigError as err:
                raise PlanningError(f"ruckig rejected the base plan at t = {t_s[i]:.3f} s: "
                                    f"{err}") from err
            if result not in (Result.Working, Result.Finished):
                raise PlanningError(f"ruckig failed at t = {t_s[i]:.3f} s: {result}")
            k_max = min(every, n - 1 - i)
            at = traj.at_time
            for k in range(k_max):
                state = at((k + 1) * dt)
                block[k] = state[0] + state[1] + state[2]
            out[i + 1:i + 1 + k_max] = block[:k_max]
    finally:
        if gc_was_on:
            gc.enable()
    pos, vel, acc = out[:, :3], out[:, 3:6], out[:, 6:]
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
