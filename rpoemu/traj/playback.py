"""What a session plays back of a checked plan, and only that: the base's path (position,
velocity, acceleration, from ruckig) and the plate's inertial pose q_m (N,6). The plate's rate
and acceleration are made per window from q_m, equal bit for bit to ``np.gradient`` over the
whole plan (interior samples are central differences of their neighbours, the two ends
one-sided; a window takes two samples of q_m either side, so it computes each of its values
with exactly the operands the whole-plan gradient uses).

Holding 15 float64 a period instead of the plan (28: the lab poses with their rotation
matrices, the platform poses, which only the preflight reads) plus the plate's rate and
acceleration for the whole session (12 more, once per node that asked) is what bounds a
session's memory to ~120 B per period (docs/benchmarks.md, "Session memory").
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from rpoemu.model.rotations import matrix_to_euler_zyx

if TYPE_CHECKING:        # the planner (ruckig, scipy) only where a plan is made
    from rpoemu.traj.preflight import Plan

EULER_CHUNK = 65_536
"""Samples converted to Euler angles at once: the conversion's temporaries stay bounded."""


@dataclass(frozen=True)
class Playback:
    period_s: float
    base_pos: np.ndarray     # (N,3) [x_m, y_m, yaw_rad]
    base_vel: np.ndarray
    base_acc: np.ndarray
    plate_q: np.ndarray      # (N,6) inertial plate pose [x, y, z, roll, pitch, yaw (unwrapped)]

    @classmethod
    def of_plan(cls, plan: Plan, mount_height_m: float, period_s: float) -> Playback:
        """The plate's pose: the lab pose lifted by the platform's mount height, its yaw
        unwrapped over the whole plan."""
        p, R = plan.lab.p_lab_m, plan.lab.R_lab
        q = np.empty((p.shape[0], 6))
        q[:, :2] = p[:, :2]
        q[:, 2] = p[:, 2] + mount_height_m
        for a in range(0, p.shape[0], EULER_CHUNK):     # elementwise: chunks change nothing
            q[a:a + EULER_CHUNK, 3:] = matrix_to_euler_zyx(R[a:a + EULER_CHUNK])
        q[:, 5] = np.unwrap(q[:, 5])
        b = plan.base
        return cls(period_s, b.pos, b.vel, b.acc, q)

    @property
    def samples(self) -> int:
        """Periods of the plan (at least 2: the settling tail follows the last sample)."""
        return self.base_pos.shape[0]

    def base_window(self, k: int, end: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Base position, velocity, acceleration of periods ``k`` to ``end - 1`` (views)."""
        return self.base_pos[k:end], self.base_vel[k:end], self.base_acc[k:end]

    def plate_window(self, k: int, end: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_m, its rate and its acceleration for periods ``k`` to ``end - 1``."""
        n = self.samples
        lo, hi = max(k - 2, 0), min(end + 2, n)
        qd = np.gradient(self.plate_q[lo:hi], self.period_s, axis=0)
        # exact on [lo1, hi1): a one-sided end of the slice inside the plan is dropped
        lo1, hi1 = max(k - 1, 0), min(end + 1, n)
        qd = qd[lo1 - lo:hi1 - lo]
        qdd = np.gradient(qd, self.period_s, axis=0)
        return self.plate_q[k:end], qd[k - lo1:end - lo1], qdd[k - lo1:end - lo1]
