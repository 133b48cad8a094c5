"""Preflight: parse, map, split and check every sample before anything moves.

Constraints (margin = limit minus use; negative means violated; units in the names):
floor (base footprint inside the floor area), base velocity / acceleration / jerk per axis and
in yaw (from the sampled ruckig path), and the platform's leg strokes (inverse kinematics),
joint angles, leg speeds and distance to singularity.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from rpoemu.model.stewart_kinematics import PlatformKinematics, batch_margins
from rpoemu.rig import RigConfig
from rpoemu.session_config import SessionConfig
from rpoemu.traj.lab_map import LabPoses, map_to_lab
from rpoemu.traj.load import sample_attitude, sample_positions
from rpoemu.traj.memory import PLAN_BYTES_PER_SAMPLE, count, refuse_above
from rpoemu.traj.split import BasePath, base_targets, plan_base, platform_poses
from rpoemu.traj.types import RelativeTrajectory

TOLERANCE = 1e-9     # numerical slack on limits ruckig meets exactly
CHUNK = 200_000


@dataclass
class Plan:
    """Everything the runtime needs to play the trajectory back, all at the control rate."""

    lab: LabPoses
    base: BasePath
    platform_pose: np.ndarray      # (N,6) in the platform base frame


@dataclass
class PreflightReport:
    feasible: bool
    duration_s: float
    samples: int
    margins: dict[str, float]
    first_violation: dict | None
    defaults: list[str] = field(default_factory=list)
    """The defaults that change what is emulated (:mod:`rpoemu.traj.defaults`), in words."""

    def to_dict(self) -> dict:
        return {"feasible": self.feasible, "duration_s": self.duration_s,
                "samples": self.samples, "margins": self.margins,
                "first_violation": self.first_violation, "defaults": self.defaults}


def settle_time_s(split) -> float:
    """Tail held at the final pose so the base comes to rest: the lookahead plus a full
    jerk-limited stop from maximum speed, in the slowest of the three axes."""
    worst = 0.0
    for v, a, j in ((split.base_max_velocity_m_s, split.base_max_acceleration_m_s2,
                     split.base_max_jerk_m_s3),
                    (split.base_max_yaw_rate_rad_s, split.base_max_yaw_acceleration_rad_s2,
                     split.base_max_yaw_jerk_rad_s3)):
        worst = max(worst, v / a + a / j)
    return split.lookahead_s + 2.0 * worst


def plan_samples(traj: RelativeTrajectory, session: SessionConfig) -> tuple[float, float]:
    """(samples of the trajectory, of the settling tail) at the control rate, as floats: a
    duration of 1e300 s is counted, not converted."""
    dt = 1.0 / session.split.control_rate_Hz
    return (np.floor(traj.duration_s * session.lab.time_scale / dt + 1e-9) + 1,
            np.ceil(settle_time_s(session.split) / dt))


def check_plan_size(traj: RelativeTrajectory, session: SessionConfig) -> None:
    """:raises TrajectoryError: the plan's arrays would take more memory than allowed
    (:mod:`rpoemu.traj.memory`), said with the duration, the rate and the bytes"""
    n, n_tail = plan_samples(traj, session)
    lab_s = traj.duration_s * session.lab.time_scale
    refuse_above(traj.states.source or "the trajectory",
                 (n + n_tail) * PLAN_BYTES_PER_SAMPLE,
                 f"the plan of {count(lab_s)} s (lab time) at "
                 f"{session.split.control_rate_Hz:g} Hz ({count(n + n_tail)} samples with the "
                 f"settling tail, {PLAN_BYTES_PER_SAMPLE} B each)",
                 key="duration")


def make_plan(traj: RelativeTrajectory, session: SessionConfig) -> Plan:
    """Sample, map and split at the control rate; a settling tail holds the final pose. Its
    size is checked first (:func:`check_plan_size`)."""
    check_plan_size(traj, session)
    split, lab = session.split, session.lab
    dt = 1.0 / split.control_rate_Hz
    n, n_tail = (int(x) for x in plan_samples(traj, session))
    t_lab = np.arange(n + n_tail) * dt
    t_orbit = traj.states.t_s[0] + np.minimum(t_lab, (n - 1) * dt) / lab.time_scale
    r = sample_positions(traj.states, t_orbit)
    q = sample_attitude(traj.attitude, t_orbit)
    poses = replace(map_to_lab(lab, t_orbit - traj.states.t_s[0], r, q), t_s=t_lab)
    target = base_targets(poses, split.base_smoothing_s, dt)
    base = plan_base(t_lab, target, split, held_from=n - 1)
    return Plan(poses, base, platform_poses(poses, base))


def _base_margins(plan: Plan, rig: RigConfig, session: SessionConfig) -> dict[str, np.ndarray]:
    s, lab, g = session.split, session.lab, rig.base.geometry
    footprint = g.R_m + g.rho_m + g.R_w_m
    x, y = plan.base.pos[:, 0], plan.base.pos[:, 1]
    floor = np.minimum.reduce([x - lab.floor_x_m[0], lab.floor_x_m[1] - x,
                               y - lab.floor_y_m[0], lab.floor_y_m[1] - y]) - footprint
    v, a = np.abs(plan.base.vel), np.abs(plan.base.acc)
    j = np.vstack([np.zeros((1, 3)), np.abs(plan.base.jerk)])
    return {
        "floor_m": floor,
        "base_velocity_m_s": s.base_max_velocity_m_s - v[:, :2].max(axis=1),
        "base_yaw_rate_rad_s": s.base_max_yaw_rate_rad_s - v[:, 2],
        "base_acceleration_m_s2": s.base_max_acceleration_m_s2 - a[:, :2].max(axis=1),
        "base_yaw_acceleration_rad_s2": s.base_max_yaw_acceleration_rad_s2 - a[:, 2],
        "base_jerk_m_s3": s.base_max_jerk_m_s3 - j[:, :2].max(axis=1),
        "base_yaw_jerk_rad_s3": s.base_max_yaw_jerk_rad_s3 - j[:, 2],
    }


def check_plan(plan: Plan, rig: RigConfig, session: SessionConfig) -> PreflightReport:
    """Smallest margin per constraint and the first violation (time, constraint, by how much)."""
    arrays = _base_margins(plan, rig, session)
    if rig.platform is not None:
        kin = PlatformKinematics.from_params(rig.platform)
        dt = 1.0 / session.split.control_rate_Hz
        every = session.split.singularity_check_every
        parts: dict[str, list[np.ndarray]] = {}
        n = plan.platform_pose.shape[0]
        for a in range(0, n, CHUNK):
            lo = max(0, a - 1)                        # one sample of overlap for leg speed
            m = batch_margins(kin, plan.platform_pose[lo:a + CHUNK], dt,
                              rig.platform.actuator.speed_limit_m_s, every)
            for k, val in m.items():
                parts.setdefault(k, []).append(val[a - lo:])
        arrays.update({f"platform_{k}": np.concatenate(v) for k, v in parts.items()})
    t = plan.base.t_s
    margins = {k: float(v.min()) for k, v in arrays.items()}
    first = None
    for k, v in arrays.items():
        bad = np.flatnonzero(v < -TOLERANCE)
        if bad.size and (first is None or t[bad[0]] < first["t_s"]):
            first = {"t_s": float(t[bad[0]]), "constraint": k, "by": float(-v[bad[0]])}
    return PreflightReport(first is None, float(t[-1]), int(t.size), margins, first)


def preflight(traj: RelativeTrajectory, rig: RigConfig, session: SessionConfig
              ) -> tuple[PreflightReport, Plan]:
    plan = make_plan(traj, session)
    return check_plan(plan, rig, session), plan
