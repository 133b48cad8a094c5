"""Where the CAN backend gets what no drive measures: the base pose and castor angles, the plate
pose, and their rates.

``plant``: on a virtual bus, the plant simulation behind the simulated drives (a perfect
motion-capture stand-in). ``encoders``: only what the drives report, as on a rig without motion
capture: wheel odometry for the base (Eqs. 17-18: the six wheel increments give v dt by least
squares through the wheel rows of S(q), then q advances by S(q) v dt at the midpoint) and
forward kinematics of the leg lengths for the plate (Newton on the coupled leg-length function,
whose Jacobian J_L is Eq. 29's). Rates are differences over one period of those estimates
(encoder quanta make them noisy; measured in docs/benchmarks.md). Odometry starts from the plan's
initial pose: the rig must be homed there before a session.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from rpoemu.errors import BackendOperationError
from rpoemu.model.asoc import null_space
from rpoemu.model.params import pack_base
from rpoemu.model.stewart_dynamics import pack_platform, platform_terms
from rpoemu.rig import RigConfig


@dataclass
class Pose:
    q_b: np.ndarray          # (12,) with the measured wheel angles in 6:12
    qd_b: np.ndarray
    q_m: np.ndarray          # (6,) plate, inertial
    qd_m: np.ndarray
    leg_speeds_m_s: np.ndarray


class Metrology(ABC):
    @abstractmethod
    def reset(self, q_b: np.ndarray, q_m: np.ndarray, wheel_rad: np.ndarray,
              legs_m: np.ndarray) -> Pose:
        """The session's first sample: the initial pose and the drives' first readings."""

    @abstractmethod
    def update(self, wheel_rad: np.ndarray, legs_m: np.ndarray) -> Pose:
        """One period later: the drives' new readings."""


class PlantMetrology(Metrology):
    def __init__(self, source) -> None:
        self.source = source                   # the virtual rig: its plant's latest state

    def _pose(self, wheel_rad) -> Pose:
        s = self.source.state
        q_b = s.q_b.copy()
        q_b[6:] = wheel_rad
        return Pose(q_b, s.qd_b, s.q_m, s.qd_m, s.leg_speeds_m_s)

    def reset(self, q_b, q_m, wheel_rad, legs_m) -> Pose:
        return self._pose(wheel_rad)

    def update(self, wheel_rad, legs_m) -> Pose:
        return self._pose(wheel_rad)


class EncoderMetrology(Metrology):
    def __init__(self, rig: RigConfig, period_s: float) -> None:
        self.geo = pack_base(rig.base).geo
        pp = pack_platform(rig.platform)
        self.bj, self.tj, self.inert = pp.base_joints, pp.top_joints, pp.inert
        self.dt = period_s

    def _legs(self, q_m, q_b):
        Q = np.concatenate((q_m, q_b[:3]))
        _, _, JL, L, _ = platform_terms(Q, np.zeros(9), self.bj, self.tj, self.inert, 0.0)
        return L, JL

    def _forward(self, legs_m, q_b, guess) -> tuple[np.ndarray, np.ndarray]:
        q_m = guess.copy()
        for _ in range(20):
            L, JL = self._legs(q_m, q_b)
            r = L - legs_m
            if np.abs(r).max() < 1e-12:
                return q_m, JL
            q_m -= np.linalg.solve(JL[:, :6], r)
        raise BackendOperationError(f"plate forward kinematics did not converge for leg lengths "
                                    f"{np.round(legs_m, 6).tolist()} m")

    def reset(self, q_b, q_m, wheel_rad, legs_m) -> Pose:
        self.q_b = np.array(q_b, dtype=float)
        self.q_b[6:] = wheel_rad
        self.q_m, _ = self._forward(legs_m, self.q_b, np.asarray(q_m, dtype=float))
        self.legs = np.array(legs_m, dtype=float)
        return Pose(self.q_b.copy(), np.zeros(12), self.q_m.copy(), np.zeros(6), np.zeros(6))

    def update(self, wheel_rad, legs_m) -> Pose:
        d_wheel = np.asarray(wheel_rad) - self.q_b[6:]
        q_mid = self.q_b.copy()
        for _ in range(2):                      # predict at q_k, correct at the midpoint
            S = null_space(q_mid, self.geo)
            v_dt = np.linalg.lstsq(S[6:], d_wheel, rcond=None)[0]
            dq = S @ v_dt
            q_mid = self.q_b + 0.5 * dq
        q_b = self.q_b + dq
        q_b[6:] = wheel_rad                     # the encoders themselves, not the model's sum
        q_m, JL = self._forward(legs_m, q_b, self.q_m)
        qd_b = dq / self.dt
        qd_b[6:] = d_wheel / self.dt
        Ld = (np.asarray(legs_m) - self.legs) / self.dt
        qd_m = np.linalg.solve(JL[:, :6], Ld - JL[:, 6:] @ qd_b[:3])
        self.q_b, self.q_m, self.legs = q_b, q_m, np.array(legs_m, dtype=float)
        return Pose(q_b.copy(), qd_b, q_m.copy(), qd_m, Ld)


METROLOGY = ("plant", "encoders")
