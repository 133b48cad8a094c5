"""ASOC mobile base: kinematics, constraints, null space and equations of motion (paper §2).

Coordinates (paper §2.2): q = [x, y, psi, theta_1..3, Pi_1..6], Pi_{2i-1} and Pi_{2i} the two
wheels of castor i. Castor i has heading gamma_i = psi + theta_i, rolling axis
c1 = [cos gamma, sin gamma] and axle (lateral) axis c2 = [-sin gamma, cos gamma] (Eq. 4).
The axle centre trails the pivot by rho along -c1 (so no side slip is Eq. 6,
omega_i = v_c2 / rho); wheel 1 sits at +d c2 and wheel 2 at -d c2 from the axle centre, which
gives v_w1 = v_c1 - d omega and v_w2 = v_c1 + d omega (Eqs. 7-8).

Every body attached to a castor is a point mass at (a, s) in castor coordinates from the pivot
(position P + a c1 + s c2) plus a yaw inertia; wheels and shafts also spin about the axle.
The kinetic energy of base, castors, shafts and wheels gives M(q) (Eq. 15); with
positions known in closed form the velocity-product term is N(q, qdot) qdot =
sum_k m_k J_k^T (Jdot_k qdot), which equals Mdot qdot - dT/dq (tested against finite
differences). Planar motion: no potential, G = 0.

Kernels take packed parameter arrays (see :mod:`rpoemu.model.params`) so numba can compile
them; the arrays are built once from the typed rig configuration.
"""

from __future__ import annotations

import numpy as np
from numba import njit

# Packed geometry: GEO = [R, rho, d, R_w, phi_1, phi_2, phi_3]
G_R, G_RHO, G_D, G_RW, G_PHI = 0, 1, 2, 3, 4
# Packed inertia: INERT = [m_base, I_base_yaw, I_castor_assembly_yaw, I_wheel_spin_eff]
I_MB, I_IB, I_IYAW, I_ISPIN = 0, 1, 2, 3
# Castor-attached points: PTS[k] = [a_m, s_m, mass_kg]
NQ, NV, NC, NU = 12, 3, 9, 6


@njit(cache=True)
def _castor(q, geo, i):
    """Trigonometry of castor i.

    Returns (sin beta, cos beta, sin gamma, cos gamma, sin(th-phi), cos(th-phi)) with
    beta = psi + phi_i (pivot direction, Eq. 1) and gamma = psi + theta_i (castor heading, Eq. 4).
    """
    beta = q[2] + geo[G_PHI + i]
    gam = q[2] + q[3 + i]
    dth = q[3 + i] - geo[G_PHI + i]
    return np.sin(beta), np.cos(beta), np.sin(gam), np.cos(gam), np.sin(dth), np.cos(dth)


@njit(cache=True)
def pivot_velocity(q, qd, geo, i):
    """Eq. 1: inertial velocity of pivot i, v_p = v_b + BI [-psid R sin phi, psid R cos phi]."""
    sb, cb = np.sin(q[2] + geo[G_PHI + i]), np.cos(q[2] + geo[G_PHI + i])
    R = geo[G_R]
    return qd[0] - R * qd[2] * sb, qd[1] + R * qd[2] * cb


@njit(cache=True)
def castor_velocities(q, qd, geo):
    """Eqs. 1-8 for all castors: rows [v_c1, v_c2, omega_i, v_w1, v_w2] (m/s, rad/s).

    omega_i is Eq. 5 (theta_i_dot + psi_dot); the wheel speeds use it as Eqs. 7-8 do.
    """
    out = np.empty((3, 5))
    d = geo[G_D]
    for i in range(3):
        sb, cb, sg, cg, s_tp, c_tp = _castor(q, geo, i)
        vpx, vpy = pivot_velocity(q, qd, geo, i)
        vc1 = cg * vpx + sg * vpy           # Eq. 3-4: IC v_p
        vc2 = -sg * vpx + cg * vpy
        om = qd[3 + i] + qd[2]              # Eq. 5
        out[i, 0] = vc1
        out[i, 1] = vc2
        out[i, 2] = om
        out[i, 3] = vc1 - d * om            # Eq. 7
        out[i, 4] = vc1 + d * om            # Eq. 8
    return out


@njit(cache=True)
def constraint_matrix(q, geo):
    """The 9x12 constraint matrix C(q) of Eq. 16, rows per castor: Eq. 12, Eq. 13, Eq. 14."""
    R, rho, d, Rw = geo[G_R], geo[G_RHO], geo[G_D], geo[G_RW]
    C = np.zeros((NC, NQ))
    for i in range(3):
        sb, cb, sg, cg, s_tp, c_tp = _castor(q, geo, i)
        r = 3 * i
        # Eq. 12: omega_i - v_c2 / rho = 0, with v_c2 = -sg xd + cg yd + R cos(th-phi) psid
        C[r, 0] = sg / rho
        C[r, 1] = -cg / rho
        C[r, 2] = 1.0 - R * c_tp / rho
        C[r, 3 + i] = 1.0
        # Eqs. 13-14: R_w Pi_dot - (v_c1 -+ d omega) = 0, v_c1 = cg xd + sg yd + R sin(th-phi) psid
        for w in range(2):
            sgn = -1.0 if w == 0 else 1.0
            C[r + 1 + w, 0] = -cg
            C[r + 1 + w, 1] = -sg
            C[r + 1 + w, 2] = -R * s_tp - sgn * d
            C[r + 1 + w, 3 + i] = -sgn * d
            C[r + 1 + w, 6 + 2 * i + w] = Rw
    return C


@njit(cache=True)
def constraint_bias(q, qd, geo):
    """Cdot(q, qdot) qdot: the velocity-product part of d/dt (C qdot)."""
    R, rho = geo[G_R], geo[G_RHO]
    out = np.zeros(NC)
    for i in range(3):
        sb, cb, sg, cg, s_tp, c_tp = _castor(q, geo, i)
        vpx, vpy = pivot_velocity(q, qd, geo, i)
        vc1 = cg * vpx + sg * vpy
        vc2 = -sg * vpx + cg * vpy
        om = qd[2] + qd[3 + i]
        psid2 = qd[2] * qd[2]
        # d/dt v_c2 = -omega v_c1 + c2 . a_p, a_p's velocity part -R psid^2 [cos beta, sin beta]
        out[3 * i] = (om * vc1 - R * psid2 * s_tp) / rho
        # d/dt v_c1 = omega v_c2 + c1 . a_p
        bias = -(om * vc2 - R * psid2 * c_tp)
        out[3 * i + 1] = bias
        out[3 * i + 2] = bias
    return out


@njit(cache=True)
def null_space(q, geo):
    """S(q), 12x3, with qdot = S v and v = [xd, yd, psid] (Eqs. 17-18); C S = 0.

    The top block is the identity, so J S = I (Eq. 23): the decoupling matrix phi has
    determinant 1, as the paper notes.
    """
    R, rho, d, Rw = geo[G_R], geo[G_RHO], geo[G_D], geo[G_RW]
    S = np.zeros((NQ, NV))
    S[0, 0] = 1.0
    S[1, 1] = 1.0
    S[2, 2] = 1.0
    for i in range(3):
        sb, cb, sg, cg, s_tp, c_tp = _castor(q, geo, i)
        # c2 . v_p and c1 . v_p as rows acting on v
        c2x, c2y, c2p = -sg, cg, R * c_tp
        c1x, c1y, c1p = cg, sg, R * s_tp
        S[3 + i, 0] = c2x / rho              # theta_dot = v_c2/rho - psid (Eqs. 5-6)
        S[3 + i, 1] = c2y / rho
        S[3 + i, 2] = c2p / rho - 1.0
        k = d / rho
        S[6 + 2 * i, 0] = (c1x - k * c2x) / Rw   # Eqs. 7, 13
        S[6 + 2 * i, 1] = (c1y - k * c2y) / Rw
        S[6 + 2 * i, 2] = (c1p - k * c2p) / Rw
        S[7 + 2 * i, 0] = (c1x + k * c2x) / Rw   # Eqs. 8, 14
        S[7 + 2 * i, 1] = (c1y + k * c2y) / Rw
        S[7 + 2 * i, 2] = (c1p + k * c2p) / Rw
    return S


@njit(cache=True)
def null_space_bias(q, v, geo):
    """Sdot(q, qdot) v with qdot = S v: the velocity-product part of qddot (Eq. 19)."""
    R, rho, d, Rw = geo[G_R], geo[G_RHO], geo[G_D], geo[G_RW]
    out = np.zeros(NQ)
    psid = v[2]
    for i in range(3):
        sb, cb, sg, cg, s_tp, c_tp = _castor(q, geo, i)
        vpx = v[0] - R * psid * sb
        vpy = v[1] + R * psid * cb
        vc1 = cg * vpx + sg * vpy
        vc2 = -sg * vpx + cg * vpy
        om = vc2 / rho
        thdd = (-om * vc1 + R * psid * psid * s_tp) / rho
        vc1d = om * vc2 - R * psid * psid * c_tp
        out[3 + i] = thdd
        out[6 + 2 * i] = (vc1d - d * thdd) / Rw
        out[7 + 2 * i] = (vc1d + d * thdd) / Rw
    return out


@njit(cache=True)
def mass_matrix(q, geo, pts, inert):
    """M(q), 12x12 symmetric positive definite, from the kinetic energy (Eq. 15)."""
    R = geo[G_R]
    M = np.zeros((NQ, NQ))
    M[0, 0] = inert[I_MB]
    M[1, 1] = inert[I_MB]
    M[2, 2] = inert[I_IB]
    J = np.zeros((2, 4))  # columns x, y, psi, theta_i
    for i in range(3):
        sb, cb, sg, cg, s_tp, c_tp = _castor(q, geo, i)
        cols = (0, 1, 2, 3 + i)
        for k in range(pts.shape[0]):
            a, s, m = pts[k, 0], pts[k, 1], pts[k, 2]
            # d/dgamma (a c1 + s c2) = a c2 - s c1
            gx = a * (-sg) - s * cg
            gy = a * cg - s * sg
            J[0, 0], J[1, 0] = 1.0, 0.0
            J[0, 1], J[1, 1] = 0.0, 1.0
            J[0, 2], J[1, 2] = -R * sb + gx, R * cb + gy
            J[0, 3], J[1, 3] = gx, gy
            for r in range(4):
                for c in range(4):
                    M[cols[r], cols[c]] += m * (J[0, r] * J[0, c] + J[1, r] * J[1, c])
        Iy = inert[I_IYAW]            # yaw rate of the castor assembly is psid + theta_dot (Eq. 5)
        M[2, 2] += Iy
        M[2, 3 + i] += Iy
        M[3 + i, 2] += Iy
        M[3 + i, 3 + i] += Iy
        M[6 + 2 * i, 6 + 2 * i] += inert[I_ISPIN]
        M[7 + 2 * i, 7 + 2 * i] += inert[I_ISPIN]
    return M


@njit(cache=True)
def coriolis(q, qd, geo, pts):
    """N(q, qdot) qdot of Eq. 15: sum_k m_k J_k^T (Jdot_k qdot)."""
    R = geo[G_R]
    out = np.zeros(NQ)
    psid2 = qd[2] * qd[2]
    for i in range(3):
        sb, cb, sg, cg, s_tp, c_tp = _castor(q, geo, i)
        om2 = (qd[2] + qd[3 + i]) ** 2
        for k in range(pts.shape[0]):
            a, s, m = pts[k, 0], pts[k, 1], pts[k, 2]
            ox = a * cg - s * sg               # a c1 + s c2
            oy = a * sg + s * cg
            ax = -R * psid2 * cb - om2 * ox    # Jdot qdot of the point
            ay = -R * psid2 * sb - om2 * oy
            gx = a * (-sg) - s * cg
            gy = a * cg - s * sg
            out[0] += m * ax
            out[1] += m * ay
            out[2] += m * ((-R * sb + gx) * ax + (R * cb + gy) * ay)
            out[3 + i] += m * (gx * ax + gy * ay)
    return out


@njit(cache=True)
def kinetic_energy(q, qd, geo, pts, inert):
    """T = 1/2 qdot^T M qdot (the system energy E of Eq. 26; planar, no potential)."""
    M = mass_matrix(q, geo, pts, inert)
    return 0.5 * qd @ (M @ qd)


@njit(cache=True)
def input_matrix():
    """B (12x6): wheel torques act on the six wheel coordinates (Eq. 15)."""
    B = np.zeros((NQ, NU))
    for k in range(NU):
        B[6 + k, k] = 1.0
    return B


@njit(cache=True)
def reduced_accel(q, v, Q, geo, pts, inert):
    """Reduced form, Eq. 19: S^T M S vdot = S^T (Q - M Sdot v - N S v); returns vdot."""
    S = null_space(q, geo)
    qd = S @ v
    M = mass_matrix(q, geo, pts, inert)
    rhs = S.T @ (Q - M @ null_space_bias(q, v, geo) - coriolis(q, qd, geo, pts))
    return np.linalg.solve(S.T @ M @ S, rhs)


@njit(cache=True)
def full_accel(q, qd, Q, alpha, geo, pts, inert):
    """Full form with multipliers, Eqs. 15-16, Baumgarte-stabilised (ref [11]).

    Solves M qdd + N qd = Q + C^T lambda with C qdd = -Cdot qd - alpha C qd; returns
    (qdd, lambda).
    """
    M = mass_matrix(q, geo, pts, inert)
    C = constraint_matrix(q, geo)
    n = NQ + NC
    A = np.zeros((n, n))
    b = np.zeros(n)
    A[:NQ, :NQ] = M
    A[:NQ, NQ:] = -C.T
    A[NQ:, :NQ] = C
    b[:NQ] = Q - coriolis(q, qd, geo, pts)
    b[NQ:] = -constraint_bias(q, qd, geo) - alpha * (C @ qd)
    x = np.linalg.solve(A, b)
    return x[:NQ], x[NQ:]


@njit(cache=True)
def min_norm_wheel_torques(q, v, vdot_des, geo, pts, inert):
    """Eq. 21 solved for the six motor torques with the pseudoinverse of S^T B.

    S^T B u = S^T M S vdot + S^T (M Sdot v + N S v); S^T B is 3x6, so the Moore-Penrose
    solution (S^T B)^T ((S^T B)(S^T B)^T)^-1 (.) is the one of least ||u||_2.
    """
    Mv, nv, S, _ = reduced_dynamics(q, v, geo, pts, inert)
    rhs = Mv @ vdot_des + nv
    A = np.ascontiguousarray(S[6:, :].T)  # S^T B
    return A.T @ np.linalg.solve(A @ A.T, rhs)


@njit(cache=True)
def reduced_dynamics(q, v, geo, pts, inert):
    """S^T M S and S^T (M Sdot v + N S v) of Eq. 19, assembled body by body.

    Same quantities as the 12x12 route of :func:`reduced_accel`, without forming M: each
    point mass contributes m G^T G and m G^T a0, where G = J S maps v to the point's velocity
    and a0 is its acceleration at vdot = 0. Returns (Mv (3,3), nv (3,), S (12,3), Sdot v (12,)).
    """
    R = geo[G_R]
    S = null_space(q, geo)
    Sdv = null_space_bias(q, v, geo)
    Mv = np.zeros((3, 3))
    nv = np.zeros(3)
    Mv[0, 0] = inert[I_MB]
    Mv[1, 1] = inert[I_MB]
    Mv[2, 2] = inert[I_IB]
    psid = v[2]
    G = np.zeros((2, 3))
    for i in range(3):
        sb, cb, sg, cg, s_tp, c_tp = _castor(q, geo, i)
        om = psid + S[3 + i, 0] * v[0] + S[3 + i, 1] * v[1] + S[3 + i, 2] * v[2]
        thdd = Sdv[3 + i]
        for k in range(pts.shape[0]):
            a, s, m = pts[k, 0], pts[k, 1], pts[k, 2]
            gx = -a * sg - s * cg
            gy = a * cg - s * sg
            for c in range(3):                        # G = J[:, :3] + J[:, theta] S_theta
                G[0, c] = gx * S[3 + i, c]
                G[1, c] = gy * S[3 + i, c]
            G[0, 0] += 1.0
            G[1, 1] += 1.0
            G[0, 2] += -R * sb + gx
            G[1, 2] += R * cb + gy
            ox = a * cg - s * sg
            oy = a * sg + s * cg
            ax = -R * psid * psid * cb - om * om * ox + gx * thdd   # J Sdot v + Jdot S v
            ay = -R * psid * psid * sb - om * om * oy + gy * thdd
            for r in range(3):
                nv[r] += m * (G[0, r] * ax + G[1, r] * ay)
                for c in range(3):
                    Mv[r, c] += m * (G[0, r] * G[0, c] + G[1, r] * G[1, c])
        Iy = inert[I_IYAW]
        for r in range(3):
            wr = S[3 + i, r] + (1.0 if r == 2 else 0.0)        # omega_i = (e3 + S_theta) v
            nv[r] += Iy * wr * thdd
            for c in range(3):
                wc = S[3 + i, c] + (1.0 if c == 2 else 0.0)
                Mv[r, c] += Iy * wr * wc
        Is = inert[I_ISPIN]
        for j in (6 + 2 * i, 7 + 2 * i):
            for r in range(3):
                nv[r] += Is * S[j, r] * Sdv[j]
                for c in range(3):
                    Mv[r, c] += Is * S[j, r] * S[j, c]
    return Mv, nv, S, Sdv


@njit(cache=True)
def solve3(A, b):
    """Solve a 3x3 system by the adjugate (fast for the reduced mass matrix, which is SPD)."""
    c00 = A[1, 1] * A[2, 2] - A[1, 2] * A[2, 1]
    c01 = A[1, 2] * A[2, 0] - A[1, 0] * A[2, 2]
    c02 = A[1, 0] * A[2, 1] - A[1, 1] * A[2, 0]
    det = A[0, 0] * c00 + A[0, 1] * c01 + A[0, 2] * c02
    x = np.empty(3)
    x[0] = (b[0] * c00 + b[1] * (A[0, 2] * A[2, 1] - A[0, 1] * A[2, 2])
            + b[2] * (A[0, 1] * A[1, 2] - A[0, 2] * A[1, 1])) / det
    x[1] = (b[0] * c01 + b[1] * (A[0, 0] * A[2, 2] - A[0, 2] * A[2, 0])
            + b[2] * (A[0, 2] * A[1, 0] - A[0, 0] * A[1, 2])) / det
    x[2] = (b[0] * c02 + b[1] * (A[0, 1] * A[2, 0] - A[0, 0] * A[2, 1])
            + b[2] * (A[0, 0] * A[1, 1] - A[0, 1] * A[1, 0])) / det
    return x
