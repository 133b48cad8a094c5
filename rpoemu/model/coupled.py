"""The coupled base + platform system, Eqs. 29-38, solved each step for all accelerations and
the interaction forces Q_d.

Q_d is the generalised force the mobile base exerts on the platform's base plate, on
q_b = [x, y, psi] (force F_x, F_y, moment M_z); the base feels -Q_d on its first three
coordinates. Two solvers:

* :func:`coupled_accel_eq37`: the paper's form. The base's multipliers are eliminated with
  K = C^T (C M_b^-1 C^T)^-1 C M_b^-1 - I (Eq. 33): M_b qdd_b + N_b = Q_b + K E Q_d (Eq. 31), with
  Q_b = -K Q_t and N_b = -K N_b qd - C^T (C M_b^-1 C^T)^-1 gamma (gamma: the Baumgarte-stabilised
  constraint acceleration). Note the sign: Eqs. 35-36 print Q_b = [K1 K3] Q_t; with K of Eq. 33,
  -K is the projector onto admissible forces, and -K Q_t is what reproduces the multiplier
  form (tested). Stacked with Eq. 29 this is M_t z = rhs (Eqs. 37-38), z = [qdd_m, qdd_b, Q_d].
* :func:`coupled_accel_reduced`: the same physics with the base in null-space form
  (qd_b = S v), a 9x9 SPD system; the plant integrates this one.
"""

from __future__ import annotations

import numpy as np

from rpoemu.kernel_cache import njit
from rpoemu.model.asoc import constraint_bias, constraint_matrix, coriolis, mass_matrix
from rpoemu.model.asoc_reduced import reduced_dynamics
from rpoemu.model.small_linalg import solve_spd_inplace
from rpoemu.model.stewart_dynamics import platform_terms


@njit(cache=True)
def coupled_accel_reduced(q_b, v, q_m, qd_m, Q_t, f_legs, geo, pts, inert, bj, tj, pinert, g):
    """Returns (qdd_m (6,), vdot (3,), Q_d (3,), L (6,), Ldot (6,))."""
    Q = np.concatenate((q_m, q_b[:3]))
    Qd = np.concatenate((qd_m, v))
    Mm, hm, JL, L, Ld = platform_terms(Q, Qd, bj, tj, pinert, g)      # Eq. 29
    Mv, nv, S, _ = reduced_dynamics(q_b, v, geo, pts, inert)          # Eq. 19
    qdd_m, vdot, Q_d = coupled_solve_reduced(Mm, hm, JL, f_legs, Mv, nv, S, Q_t)
    return qdd_m, vdot, Q_d, L, Ld


@njit(cache=True)
def coupled_solve_reduced(Mm, hm, JL, f_legs, Mv, nv, S, Q_t):
    """The coupled 9x9 solve from the two subsystems' terms: (qdd_m, vdot, Q_d).

    Platform rows (Eq. 29) and the base projected on its null space (Eq. 19, with -Q_d on
    x, y, psi; S^T E = I because S's top block is the identity) share qdd_b = vdot.
    """
    z, Q_d = np.empty(9), np.empty(3)
    coupled_solve_reduced_into(Mm, hm, JL, f_legs, Mv, nv, S, Q_t, np.empty((9, 9)), z, Q_d)
    return z[:6], z[6:], Q_d


@njit(cache=True, inline='always')
def coupled_solve_reduced_into(Mm, hm, JL, f_legs, Mv, nv, S, Q_t, A, z, Q_d):
    """:func:`coupled_solve_reduced` into z = [qdd_m, vdot] (9,) and Q_d (3,); A (9, 9) is
    scratch."""
    A[:] = Mm
    for r in range(3):
        for c in range(3):
            A[6 + r, 6 + c] += Mv[r, c]
    for k in range(9):
        acc = -hm[k]
        for i in range(6):
            acc += JL[i, k] * f_legs[i]                  # J_L^T f
        z[k] = acc
    for c in range(3):
        acc = -nv[c]
        for r in range(S.shape[0]):
            acc += S[r, c] * Q_t[r]                      # S^T Q_t
        z[6 + c] += acc
    solve_spd_inplace(A, z)
    for r in range(3):                                   # Eq. 29, base-plate rows
        acc = hm[6 + r]
        for k in range(9):
            acc += Mm[6 + r, k] * z[k]
        for i in range(6):
            acc -= JL[i, 6 + r] * f_legs[i]
        Q_d[r] = acc


@njit(cache=True)
def coupled_accel_eq37(q_b, qd_b, q_m, qd_m, Q_t, f_legs, alpha, geo, pts, inert, bj, tj,
                       pinert, g):
    """Eqs. 37-38. Returns (qdd_m (6,), qdd_b (12,), Q_d (3,))."""
    Q = np.concatenate((q_m, q_b[:3]))
    Qd = np.concatenate((qd_m, qd_b[:3]))
    Mm, hm, JL, _, _ = platform_terms(Q, Qd, bj, tj, pinert, g)
    Mb = mass_matrix(q_b, geo, pts, inert)
    C = constraint_matrix(q_b, geo)
    gamma = -constraint_bias(q_b, qd_b, geo) - alpha * (C @ qd_b)
    Minv = np.linalg.inv(Mb)
    Ainv = np.linalg.inv(C @ Minv @ C.T)
    K = C.T @ Ainv @ C @ Minv - np.eye(12)                                       # Eq. 33
    Nb = -K @ coriolis(q_b, qd_b, geo, pts) - C.T @ (Ainv @ gamma)
    Qb = -K @ Q_t                                                                 # Eqs. 35-36
    Mt = np.zeros((21, 21))                                                       # Eq. 38
    Mt[:9, :6] = Mm[:, :6]
    Mt[:9, 6:9] = Mm[:, 6:]
    Mt[6:9, 18:21] = -np.eye(3)
    Mt[9:21, 6:18] = Mb
    Mt[9:21, 18:21] = -K[:, :3]
    rhs = np.zeros(21)
    rhs[:9] = JL.T @ f_legs - hm
    rhs[9:] = Qb - Nb
    z = np.linalg.solve(Mt, rhs)                                                  # Eq. 37
    return z[:6], z[6:18], z[18:21]
