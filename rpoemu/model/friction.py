"""Disturbances on the base: bearing friction (Eq. 41) and scrubbing torque (Eq. 42)."""

from __future__ import annotations

import numpy as np

from rpoemu.kernel_cache import njit
from rpoemu.model.asoc import NQ, castor_trig, pivot_velocity

# Packed friction: [enabled, c_wheel, c_pivot, k, b, r_cut, eps]
F_ON, F_CW, F_CP, F_K, F_B, F_RCUT, F_EPS = 0, 1, 2, 3, 4, 5, 6


@njit(cache=True)
def scrub_torque(vc1, omega, d, fric):
    """Eq. 42 for one castor: M_s = k r + b per wheel, zero beyond the radius cut-off.

    The castor turns about its instantaneous centre on the axle line, vc1/omega from the
    axle centre; r is each wheel's distance to it. The torque opposes the castor's yaw rate
    (tanh(omega/eps) smooths the sign).
    """
    if abs(omega) < 1e-12:
        return 0.0
    centre = vc1 / omega
    total = 0.0
    for s in (d, -d):
        r = abs(centre - s)
        if r < fric[F_RCUT]:
            total += max(0.0, fric[F_K] * r + fric[F_B])
    return -total * np.tanh(omega / fric[F_EPS])


@njit(cache=True)
def friction_forces(q, qd, geo, fric):
    """Friction forces at q; see :func:`friction_forces_T`."""
    return friction_forces_T(castor_trig(q, geo), qd, geo, fric)


@njit(cache=True)
def friction_forces_T(T, qd, geo, fric):
    """Generalised friction forces on q (12,): Eq. 41 on wheels and pivots, Eq. 42 on castors.

    Bearing friction acts on relative rotations, so it enters only the wheel (Pi) and castor
    (theta) coordinates. The scrubbing torque acts on the castor's absolute yaw
    psi + theta_i, so by virtual work it enters both Q_psi and Q_theta_i.
    """
    Q = np.empty(NQ)
    friction_forces_T_into(T, qd, geo, fric, Q)
    return Q


@njit(cache=True, inline='always')
def friction_forces_T_into(T, qd, geo, fric, Q):
    """:func:`friction_forces_T` written into Q (12,)."""
    Q[:] = 0.0
    if fric[F_ON] == 0.0:
        return
    for k in range(6):
        Q[6 + k] = -fric[F_CW] * qd[6 + k]
    d = geo[2]
    for i in range(3):
        Q[3 + i] -= fric[F_CP] * qd[3 + i]
        sg, cg = T[i, 2], T[i, 3]
        vpx, vpy = pivot_velocity(T, qd, geo, i)
        vc1 = cg * vpx + sg * vpy
        ms = scrub_torque(vc1, qd[2] + qd[3 + i], d, fric)
        Q[2] += ms
        Q[3 + i] += ms
