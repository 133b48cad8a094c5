"""From the lab back to the target's orbital frame (RTN), undoing the session's lab mapping
(``traj/lab_map.py``: p_lab = origin + lambda A r_CT_L, R_lab = A R_LB A^T, t_lab =
tau t_orbit), so that an emulation error reads in the units of the mission.

The plate's pose in a log is [X, Y, Z, roll, pitch, yaw] with Z the height above the floor
frame (the platform's mount height added) and R_lab = Rz(yaw) Ry(pitch) Rx(roll)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rpoemu.model.rotations import euler_zyx_to_matrix
from rpoemu.session_config import axis_matrix


@dataclass(frozen=True)
class LabMap:
    A: np.ndarray              # v_lab = A v_RTN
    origin_m: np.ndarray       # the target's lab position (z above the platform base frame)
    distance_scale: float      # lab length per orbit length
    time_scale: float          # lab time per orbit time
    mount_height_m: float      # the plate's Z over the platform base frame's z

    @classmethod
    def of(cls, session, rig) -> LabMap:
        lab = session.lab
        return cls(axis_matrix(lab.axes), np.asarray(lab.origin_m, float), lab.distance_scale,
                   lab.time_scale, rig.platform.geometry.mount_height_m)

    def position(self, pose: np.ndarray) -> np.ndarray:
        """r_CT_L (N,3) in orbit metres from plate poses (N,6)."""
        p = pose[:, :3] - np.array([0.0, 0.0, self.mount_height_m])
        return (p - self.origin_m) @ self.A / self.distance_scale

    def velocity(self, rate: np.ndarray) -> np.ndarray:
        """v (N,3) in orbit m/s from plate rates (N,6): lengths / lambda, times / tau."""
        return rate[:, :3] @ self.A * (self.time_scale / self.distance_scale)

    def vector(self, v_lab: np.ndarray) -> np.ndarray:
        """A lab length (N,3) as an orbit one in RTN."""
        return v_lab @ self.A / self.distance_scale

    def attitude(self, pose: np.ndarray) -> np.ndarray:
        """R_LB (N,3,3): the chaser body in RTN, from plate poses."""
        R = euler_zyx_to_matrix(pose[:, 3], pose[:, 4], pose[:, 5])
        return self.A.T[None] @ R @ self.A[None]

    def body_rate(self, pose: np.ndarray, rate: np.ndarray) -> np.ndarray:
        """omega (N,3) rad/s of the chaser body relative to RTN, in body axes, in orbit
        time (the plate's Euler rates through the ZYX kinematics, the axes undone,
        times tau)."""
        return body_rate_zyx(pose[:, 3:6], rate[:, 3:6]) @ self.A * self.time_scale


def body_rate_zyx(euler: np.ndarray, euler_rate: np.ndarray) -> np.ndarray:
    """Body-axis angular velocity from ZYX Euler angles and their rates (N,3) each:
    omega = [phi' - psi' s(theta), theta' c(phi) + psi' s(phi) c(theta),
    -theta' s(phi) + psi' c(phi) c(theta)]."""
    phi, theta = euler[:, 0], euler[:, 1]
    dphi, dtheta, dpsi = euler_rate[:, 0], euler_rate[:, 1], euler_rate[:, 2]
    sp, cp, st, ct = np.sin(phi), np.cos(phi), np.sin(theta), np.cos(theta)
    return np.column_stack([dphi - dpsi * st, dtheta * cp + dpsi * sp * ct,
                            -dtheta * sp + dpsi * cp * ct])


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The axis-angle vector (N,3) of rotations (N,3,3): angle in [0, pi]."""
    cos = np.clip((np.trace(R, axis1=1, axis2=2) - 1.0) / 2.0, -1.0, 1.0)
    angle = np.arccos(cos)
    w = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]],
                 axis=1)
    s = np.sin(angle)
    small = s < 1e-9
    scale = np.where(small, 0.5, angle / np.where(small, 1.0, 2.0 * s))
    return w * scale[:, None]


def attitude_error(ref_pose: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """The rotation vector (N,3) of R_ref^T R, in the plate's (body) axes."""
    R_ref = euler_zyx_to_matrix(ref_pose[:, 3], ref_pose[:, 4], ref_pose[:, 5])
    R = euler_zyx_to_matrix(pose[:, 3], pose[:, 4], pose[:, 5])
    return rotation_vector(np.transpose(R_ref, (0, 2, 1)) @ R)
