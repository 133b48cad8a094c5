"""Quaternions (scalar first) and rotation matrices, vectorised over the first axis."""

from __future__ import annotations

import numpy as np


def quat_to_matrix(q: np.ndarray) -> np.ndarray:
    """R (N,3,3) with v' = R v for unit quaternions (N,4) [w, x, y, z]."""
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - w * z)
    R[:, 0, 2] = 2 * (x * z + w * y)
    R[:, 1, 0] = 2 * (x * y + w * z)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - w * x)
    R[:, 2, 0] = 2 * (x * z - w * y)
    R[:, 2, 1] = 2 * (y * z + w * x)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def matrix_to_quat(R: np.ndarray) -> np.ndarray:
    """Unit quaternions (N,4), w >= 0, from rotation matrices (N,3,3) (Shepperd's method)."""
    n = R.shape[0]
    q = np.empty((n, 4))
    tr = R[:, 0, 0] + R[:, 1, 1] + R[:, 2, 2]
    cases = np.stack([tr, R[:, 0, 0], R[:, 1, 1], R[:, 2, 2]], axis=1).argmax(axis=1)
    for c in range(4):
        m = cases == c
        if not m.any():
            continue
        Rm = R[m]
        if c == 0:
            s = 2 * np.sqrt(1 + tr[m])
            q[m] = np.column_stack([s / 4, (Rm[:, 2, 1] - Rm[:, 1, 2]) / s,
                                    (Rm[:, 0, 2] - Rm[:, 2, 0]) / s,
                                    (Rm[:, 1, 0] - Rm[:, 0, 1]) / s])
        else:
            i = c - 1
            j, k = (i + 1) % 3, (i + 2) % 3
            s = 2 * np.sqrt(1 + Rm[:, i, i] - Rm[:, j, j] - Rm[:, k, k])
            qi = np.empty((m.sum(), 4))
            qi[:, 0] = (Rm[:, k, j] - Rm[:, j, k]) / s
            qi[:, 1 + i] = s / 4
            qi[:, 1 + j] = (Rm[:, j, i] + Rm[:, i, j]) / s
            qi[:, 1 + k] = (Rm[:, k, i] + Rm[:, i, k]) / s
            q[m] = qi
    q[q[:, 0] < 0] *= -1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def euler_zyx_to_matrix(roll, pitch, yaw) -> np.ndarray:
    """R = Rz(yaw) Ry(pitch) Rx(roll), the platform's convention too."""
    roll, pitch, yaw = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (roll, pitch, yaw))
    c1, s1 = np.cos(roll), np.sin(roll)
    c2, s2 = np.cos(pitch), np.sin(pitch)
    c3, s3 = np.cos(yaw), np.sin(yaw)
    R = np.empty((roll.size, 3, 3))
    R[:, 0, 0] = c3 * c2
    R[:, 0, 1] = c3 * s2 * s1 - s3 * c1
    R[:, 0, 2] = c3 * s2 * c1 + s3 * s1
    R[:, 1, 0] = s3 * c2
    R[:, 1, 1] = s3 * s2 * s1 + c3 * c1
    R[:, 1, 2] = s3 * s2 * c1 - c3 * s1
    R[:, 2, 0] = -s2
    R[:, 2, 1] = c2 * s1
    R[:, 2, 2] = c2 * c1
    return R


def matrix_to_euler_zyx(R: np.ndarray) -> np.ndarray:
    """(N,3) [roll, pitch, yaw] with R = Rz(yaw) Ry(pitch) Rx(roll)."""
    roll = np.arctan2(R[:, 2, 1], R[:, 2, 2])
    pitch = -np.arcsin(np.clip(R[:, 2, 0], -1.0, 1.0))
    yaw = np.arctan2(R[:, 1, 0], R[:, 0, 0])
    return np.column_stack([roll, pitch, yaw])


def euler_zyx_to_quat(roll, pitch, yaw) -> np.ndarray:
    return matrix_to_quat(euler_zyx_to_matrix(roll, pitch, yaw))


def quat_conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])
