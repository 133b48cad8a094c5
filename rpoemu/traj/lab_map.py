"""Map a relative trajectory into the lab: scale distance and time, turn RTN into lab axes,
place the target at the lab origin (see :class:`rpoemu.session_config.Lab` for the
similitude)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rpoemu.model.rotations import quat_to_matrix
from rpoemu.session_config import Lab, axis_matrix


@dataclass(frozen=True)
class LabPoses:
    """Desired plate poses in the lab at the control rate."""

    t_s: np.ndarray        # lab time
    p_lab_m: np.ndarray    # (N,3) plate centre of mass; z above the platform base frame
    R_lab: np.ndarray      # (N,3,3) plate attitude in the lab


def map_to_lab(lab: Lab, t_orbit_s: np.ndarray, r_CT_L_m: np.ndarray, q_LB: np.ndarray
               ) -> LabPoses:
    """p_lab = origin + lambda A r; R_lab = A R_LB A^T (the mock-up is mounted so that a
    chaser aligned with RTN sits at the platform's home attitude); t_lab = tau t_orbit."""
    A = axis_matrix(lab.axes)
    p = np.asarray(lab.origin_m) + lab.distance_scale * r_CT_L_m @ A.T
    R = A[None] @ quat_to_matrix(q_LB) @ A.T[None]
    return LabPoses(lab.time_scale * t_orbit_s, p, R)
