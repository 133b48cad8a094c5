"""Reference frames: local orbital frames as rotations into L = RTN, inertial frames, and
the relative state of a chaser from two absolute ephemerides (Vallado, Fundamentals of
Astrodynamics, ch. 3 and 6; CCSDS 502.0-B OEM frames: docs/sources.md)."""

from __future__ import annotations

import numpy as np

# v_RTN = M @ v_frame for the local orbital frames accepted for relative states and attitude.
LOCAL_ORBITAL = {
    "RTN": np.eye(3), "RSW": np.eye(3), "RIC": np.eye(3), "QSW": np.eye(3),
    # CCSDS / Fehse LVLH: X along-track, Y = -orbit normal, Z = nadir (-R)
    "LVLH": np.array([[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0]]),
}
INERTIAL = {"EME2000", "GCRF", "ICRF", "J2000"}
TIME_SYSTEMS = {"UTC", "TAI", "TT", "GPS", "TDB", "TCB", "TCG", "UT1"}


def lof_rotation(r_I: np.ndarray, v_I: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """C (N,3,3) with v_L = C v_I for the target's RTN frame, and its angular velocity
    omega_I (N,3) = (r x v)/|r|^2."""
    x = r_I / np.linalg.norm(r_I, axis=1, keepdims=True)
    h = np.cross(r_I, v_I)
    z = h / np.linalg.norm(h, axis=1, keepdims=True)
    y = np.cross(z, x)
    C = np.stack([x, y, z], axis=1)
    omega = h / np.sum(r_I * r_I, axis=1, keepdims=True)
    return C, omega


def relative_state(r_t: np.ndarray, v_t: np.ndarray, r_c: np.ndarray, v_c: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Chaser relative to target in the target's RTN: rho = C dr, rho_dot = C (dv - w x dr).

    Returns (rho (N,3), rho_dot (N,3), C (N,3,3)).
    """
    C, omega = lof_rotation(r_t, v_t)
    dr, dv = r_c - r_t, v_c - v_t
    rho = np.einsum("nij,nj->ni", C, dr)
    rho_dot = np.einsum("nij,nj->ni", C, dv - np.cross(omega, dr))
    return rho, rho_dot, C
