"""Preflight: parse, map, split and check every sample before anything moves.

Constraints (margin = limit minus use; negative means violated; units in the names):
floor (base footprint inside the floor area), base velocity / acceleration / jerk per axis and
in yaw (from the sampled ruckig path), and the platform's leg strokes (inverse kinematics),
joint angles, leg speeds and distance to singularity.
"""

from __future__ import annotations

from dataclasses import dataclass, field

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
    N = t_lab.size
    p, R = np.empty((N, 3)), np.empty((N, 3, 3))
    # sampling, mapping and the platform's poses are elementwise: made CHUNK samples at a
    # time (the same values) so that their temporaries never span the plan
    for a in range(0, N, CHUNK):
        t_orbit = traj.states.t_s[0] + np.minimum(t_lab[a:a + CHUNK], (n - 1) * dt) / \
            lab.time_scale
        part = map_to_lab(lab, t_orbit - traj.states.t_s[0],
                          sample_positions(traj.states, t_orbit),
                          sample_attitude(traj.attitude, t_orbit))
        p[a:a + CHUNK], R[a:a + CHUNK] = part.p_lab_m, part.R_lab
    poses = LabPoses(t_lab, p, R)
    base = plan_base(t_lab, base_targets(poses, split.base_smoothing_s, dt), split,
                     held_from=n - 1)
    platform = np.empty((N, 6))
    for a in range(0, N, CHUNK):
        s = slice(a, a + CHUNK)
        platform[s] = platform_poses(LabPoses(t_lab[s], p[s], R[s]),
                                     BasePath(t_lab[s], base.pos[s], base.vel[s], base.acc[s]))
    return Plan(poses, base, platform)


def _base_margins(plan: Plan, rig: RigConfig, session: SessionConfig, a: int, b: int
                  ) -> dict[str, np.ndarray]:
    """The base's margins of samples ``a`` to ``b - 1`` (the jerk of sample a from a - 1)."""
    s, lab, g = session.split, session.lab, rig.base.geometry
    footprint = g.R_m + g.rho_m + g.R_w_m
    x, y = plan.base.pos[a:b, 0], plan.base.pos[a:b, 1]
    floor = np.minimum.reduce([x - lab.floor_x_m[0], lab.floor_x_m[1] - x,
                               y - lab.floor_y_m[0], lab.floor_y_m[1] - y]) - footprint
    v, a_ = np.abs(plan.base.vel[a:b]), np.abs(plan.base.acc[a:b])
    lo = max(a - 1, 0)
    acc, t = plan.base.acc[lo:b], plan.base.t_s[lo:b]
    j = np.abs(np.diff(acc, axis=0) / np.diff(t)[:, None])
    if a == 0:
        j = np.vstack([np.zeros((1, 3)), j])
    return {
        "floor_m": floor,
        "base_velocity_m_s": s.base_max_velocity_m_s - v[:, :2].max(axis=1),
        "base_yaw_rate_rad_s": s.base_max_yaw_rate_rad_s - v[:, 2],
        "base_acceleration_m_s2": s.base_max_acceleration_m_s2 - a_[:, :2].max(axis=1),
        "base_yaw_acceleration_rad_s2": s.base_max_yaw_acceleration_rad_s2 - a_[:, 2],
        "base_jerk_m_s3": s.base_max_jerk_m_s3 - j[:, :2].max(axis=1),
        "base_yaw_jerk_rad_s3": s.base_max_yaw_jerk_rad_s3 - j[:, 2],
    }


def check_plan(plan: Plan, rig: RigConfig, session: SessionConfig) -> PreflightReport:
    """Smallest margin per constraint and the first violation (time, constraint, by how much).
    ``CHUNK`` samples at a time: each margin is reduced to its minimum and its first
    violation as it goes, so no array of a margin per sample outlives its chunk."""
    kin = PlatformKinematics.from_params(rig.platform) if rig.platform is not None else None
    dt = 1.0 / session.split.control_rate_Hz
    every = session.split.singularity_check_every
    t = plan.base.t_s
    n = t.size
    margins: dict[str, float] = {}
    bad_at: dict[str, tuple[int, float]] = {}   # each constraint's first violation, by
    for a in range(0, n, CHUNK):
        arrays = _base_margins(plan, rig, session, a, a + CHUNK)
        if kin is not None:
            lo = max(0, a - 1)                        # one sample of overlap for leg speed
            m = batch_margins(kin, plan.platform_pose[lo:a + CHUNK], dt,
                              rig.platform.actuator.speed_limit_m_s, every)
            arrays.update({f"platform_{k}": val[a - lo:] for k, val in m.items()})
        for k, v in arrays.items():
            low = float(v.min())
            margins[k] = min(margins[k], low) if k in margins else low
            if k not in bad_at and low < -TOLERANCE:
                i = int(np.flatnonzero(v < -TOLERANCE)[0])
                bad_at[k] = (a + i, float(-v[i]))
        del arrays
    first = None
    for k in margins:                    # in the constraints' order: the earlier wins a tie
        if k in bad_at:
            i, by = bad_at[k]
            if first is None or t[i] < first["t_s"]:
                first = {"t_s": float(t[i]), "constraint": k, "by": by}
    return PreflightReport(first is None, float(t[-1]), int(t.size), margins, first)


def preflight(traj: RelativeTrajectory, rig: RigConfig, session: SessionConfig
              ) -> tuple[PreflightReport, Plan]:
    plan = make_plan(traj, session)
    return check_plan(plan, rig, session), plan
