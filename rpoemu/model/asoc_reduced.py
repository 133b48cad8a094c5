"""Reduced (null-space) dynamics of the ASOC base, assembled body by body (Eqs. 19-21).

The plant integrates these and the dynamic controller inverts them; :mod:`rpoemu.model.asoc`
holds the 12-coordinate forms (M, C, N) they are tested against.
"""

from __future__ import annotations

import numpy as np

from rpoemu.kernel_cache import njit
from rpoemu.model.asoc import (
    G_R,
    I_IB,
    I_ISPIN,
    I_IYAW,
    I_MB,
    castor_trig,
    null_space_bias_T_into,
    null_space_T_into,
)
from rpoemu.model.small_linalg import matvec, solve3


@njit(cache=True)
def reduced_dynamics(q, v, geo, pts, inert):
    """(Mv, nv, S, Sdot v); see :func:`reduced_dynamics_T`."""
    return reduced_dynamics_T(castor_trig(q, geo), v, geo, pts, inert)


@njit(cache=True)
def reduced_dynamics_T(T, v, geo, pts, inert):
    """S^T M S and S^T (M Sdot v + N S v) of Eq. 19, castor assemblies as rigid bodies.

    Same quantities as the 12x12 route of :func:`rpoemu.model.asoc.reduced_accel`, without
    forming M. Each castor assembly (body, shafts, wheels) moves rigidly with its pivot P and
    yaw rate Omega, so its energy needs only its mass m, first moments (A, B) = sum m (a, s)
    and polar inertia I_P about the pivot:
    T_i = 1/2 m |v_P|^2 + Omega v_P . g + 1/2 I_P Omega^2 with g = A c2 - B c1.
    With v_P = G v and Omega = w . v, the reduced mass is m G^T G + G^T g w^T + w g^T G
    + I_P w w^T; at vdot = 0 the pivot accelerates by a0 = -R psid^2 [cos beta, sin beta]
    and the assembly by Omega_dot0 = Sdot v (theta row), giving the velocity-product term
    G^T (m a0 + Omega_dot0 g - Omega^2 r) + w (g . a0 + Omega_dot0 I_P), r = A c1 + B c2.
    Returns (Mv (3,3), nv (3,), S (12,3), Sdot v (12,)).
    """
    Mv, nv, S, Sdv = np.empty((3, 3)), np.empty(3), np.empty((12, 3)), np.empty(12)
    reduced_dynamics_T_into(T, v, geo, pts, inert, Mv, nv, S, Sdv)
    return Mv, nv, S, Sdv


@njit(cache=True, inline='always')
def reduced_dynamics_T_into(T, v, geo, pts, inert, Mv, nv, S, Sdv):
    """:func:`reduced_dynamics_T` written into Mv, nv, S and Sdv."""
    R = geo[G_R]
    null_space_T_into(T, geo, S)
    null_space_bias_T_into(T, v, geo, Sdv)
    m = A = B = J = 0.0
    for k in range(pts.shape[0]):
        m += pts[k, 2]
        A += pts[k, 2] * pts[k, 0]
        B += pts[k, 2] * pts[k, 1]
        J += pts[k, 2] * (pts[k, 0] ** 2 + pts[k, 1] ** 2)
    IP = J + inert[I_IYAW]
    Mv[:] = 0.0
    nv[:] = 0.0
    Mv[0, 0] = inert[I_MB]
    Mv[1, 1] = inert[I_MB]
    Mv[2, 2] = inert[I_IB]
    psid2 = v[2] * v[2]
    Is = inert[I_ISPIN]
    for i in range(3):
        sb, cb, sg, cg = T[i, 0], T[i, 1], T[i, 2], T[i, 3]
        w0, w1, w2 = S[3 + i, 0], S[3 + i, 1], S[3 + i, 2] + 1.0   # omega_i = w . v (Eq. 5)
        om = w0 * v[0] + w1 * v[1] + w2 * v[2]
        omd0 = Sdv[3 + i]
        gx, gy = -A * sg - B * cg, A * cg - B * sg               # g = A c2 - B c1
        rx, ry = A * cg - B * sg, A * sg + B * cg                # r = A c1 + B c2
        G2x, G2y = -R * sb, R * cb                               # third column of G
        a0x, a0y = -R * psid2 * cb, -R * psid2 * sb
        # G^T g and G^T (m a0 + omd0 g - om^2 r)
        Gg = (gx, gy, G2x * gx + G2y * gy)
        fx = m * a0x + omd0 * gx - om * om * rx
        fy = m * a0y + omd0 * gy - om * om * ry
        Gf = (fx, fy, G2x * fx + G2y * fy)
        w = (w0, w1, w2)
        wscal = gx * a0x + gy * a0y + omd0 * IP
        GtG = ((1.0, 0.0, G2x), (0.0, 1.0, G2y), (G2x, G2y, G2x * G2x + G2y * G2y))
        for r in range(3):
            nv[r] += Gf[r] + w[r] * wscal
            for c in range(3):
                Mv[r, c] += m * GtG[r][c] + Gg[r] * w[c] + w[r] * Gg[c] + IP * w[r] * w[c]
        for j in (6 + 2 * i, 7 + 2 * i):                          # wheel + shaft + rotor spin
            for r in range(3):
                nv[r] += Is * S[j, r] * Sdv[j]
                for c in range(3):
                    Mv[r, c] += Is * S[j, r] * S[j, c]


@njit(cache=True)
def min_norm_wheel_torques(q, v, vdot_des, geo, pts, inert):
    """Eq. 21 solved for the six motor torques with the pseudoinverse of S^T B.

    S^T B u = S^T M S vdot + S^T (M Sdot v + N S v); S^T B is 3x6, so the Moore-Penrose
    solution (S^T B)^T ((S^T B)(S^T B)^T)^-1 (.) is the one of least ||u||_2.
    """
    Mv, nv, S, _ = reduced_dynamics(q, v, geo, pts, inert)
    rhs = matvec(Mv, vdot_des)
    AAt = np.zeros((3, 3))                # (S^T B)(S^T B)^T; S^T B = S[6:]^T
    for r in range(3):
        rhs[r] += nv[r]
        for c in range(3):
            for k in range(6, 12):
                AAt[r, c] += S[k, r] * S[k, c]
    y = solve3(AAt, rhs)
    return matvec(S[6:], y)               # (S^T B)^T y
