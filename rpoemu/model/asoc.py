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

from rpoemu.kernel_cache import njit

# Packed geometry: GEO = [R, rho, d, R_w, phi_1..3, cos phi_1..3, sin phi_1..3]
G_R, G_RHO, G_D, G_RW, G_PHI, G_CPHI, G_SPHI = 0, 1, 2, 3, 4, 7, 10
# Packed inertia: INERT = [m_base, I_base_yaw, I_castor_assembly_yaw, I_wheel_spin_eff]
I_MB, I_IB, I_IYAW, I_ISPIN = 0, 1, 2, 3
# Castor-attached points: PTS[k] = [a_m, s_m, mass_kg]
NQ, NV, NC, NU = 12, 3, 9, 6


@njit(cache=True)
def castor_trig(q, geo):
    """Trigonometry of the three castors from 8 sin/cos, one row per castor.

    Row i = [sin beta, cos beta, sin gamma, cos gamma, sin(th-phi), cos(th-phi)] with
    beta = psi + phi_i (pivot direction, Eq. 1) and gamma = psi + theta_i (castor heading,
    Eq. 4); the sums come from angle-addition formulas on precomputed cos/sin phi_i.
    """
    T = np.empty((3, 6))
    castor_trig_into(q, geo, T)
    return T


@njit(cache=True, inline='always')
def castor_trig_into(q, geo, T):
    """:func:`castor_trig` written into T (3, 6)."""
    sp, cp = np.sin(q[2]), np.cos(q[2])
    for i in range(3):
        st, ct = np.sin(q[3 + i]), np.cos(q[3 + i])
        cf, sf = geo[G_CPHI + i], geo[G_SPHI + i]
        T[i, 0] = sp * cf + cp * sf
        T[i, 1] = cp * cf - sp * sf
        T[i, 2] = sp * ct + cp * st
        T[i, 3] = cp * ct - sp * st
        T[i, 4] = st * cf - ct * sf
        T[i, 5] = ct * cf + st * sf


@njit(cache=True)
def pivot_velocity(T, qd, geo, i):
    """Eq. 1: inertial velocity of pivot i, v_p = v_b + BI [-psid R sin phi, psid R cos phi]."""
    R = geo[G_R]
    return qd[0] - R * qd[2] * T[i, 0], qd[1] + R * qd[2] * T[i, 1]


@njit(cache=True)
def castor_velocities(q, qd, geo):
    """Eqs. 1-8 for all castors: rows [v_c1, v_c2, omega_i, v_w1, v_w2] (m/s, rad/s).

    omega_i is Eq. 5 (theta_i_dot + psi_dot); the wheel speeds use it as Eqs. 7-8 do.
    """
    T = castor_trig(q, geo)
    out = np.empty((3, 5))
    d = geo[G_D]
    for i in range(3):
        sg, cg = T[i, 2], T[i, 3]
        vpx, vpy = pivot_velocity(T, qd, geo, i)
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
    T = castor_trig(q, geo)
    R, rho, d, Rw = geo[G_R], geo[G_RHO], geo[G_D], geo[G_RW]
    C = np.zeros((NC, NQ))
    for i in range(3):
        sg, cg, s_tp, c_tp = T[i, 2], T[i, 3], T[i, 4], T[i, 5]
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
    T = castor_trig(q, geo)
    R, rho = geo[G_R], geo[G_RHO]
    out = np.zeros(NC)
    for i in range(3):
        sg, cg, s_tp, c_tp = T[i, 2], T[i, 3], T[i, 4], T[i, 5]
        vpx, vpy = pivot_velocity(T, qd, geo, i)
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
    """S(q); see :func:`null_space_T`."""
    return null_space_T(castor_trig(q, geo), geo)


@njit(cache=True)
def null_space_T(T, geo):
    """S(q), 12x3, with qdot = S v and v = [xd, yd, psid] (Eqs. 17-18); C S = 0.

    The top block is the identity, so J S = I (Eq. 23): the decoupling matrix phi has
    determinant 1, as the paper notes.
    """
    S = np.empty((NQ, NV))
    null_space_T_into(T, geo, S)
    return S


@njit(cache=True, inline='always')
def null_space_T_into(T, geo, S):
    """:func:`null_space_T` written into S (12, 3)."""
    R, rho, d, Rw = geo[G_R], geo[G_RHO], geo[G_D], geo[G_RW]
    S[:3] = 0.0
    S[0, 0] = 1.0
    S[1, 1] = 1.0
    S[2, 2] = 1.0
    for i in range(3):
        sg, cg, s_tp, c_tp = T[i, 2], T[i, 3], T[i, 4], T[i, 5]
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


@njit(cache=True)
def null_space_bias(q, v, geo):
    """Sdot v; see :func:`null_space_bias_T`."""
    return null_space_bias_T(castor_trig(q, geo), v, geo)


@njit(cache=True)
def null_space_bias_T(T, v, geo):
    """Sdot(q, qdot) v with qdot = S v: the velocity-product part of qddot (Eq. 19)."""
    out = np.empty(NQ)
    null_space_bias_T_into(T, v, geo, out)
    return out


@njit(cache=True, inline='always')
def null_space_bias_T_into(T, v, geo, out):
    """:func:`null_space_bias_T` written into out (12,)."""
    R, rho, d, Rw = geo[G_R], geo[G_RHO], geo[G_D], geo[G_RW]
    out[:6] = 0.0
    psid = v[2]
    for i in range(3):
        sb, cb, sg, cg, s_tp, c_tp = T[i, 0], T[i, 1], T[i, 2], T[i, 3], T[i, 4], T[i, 5]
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


@njit(cache=True)
def mass_matrix(q, geo, pts, inert):
    """M(q), 12x12 symmetric positive definite, from the kinetic energy (Eq. 15)."""
    T = castor_trig(q, geo)
    R = geo[G_R]
    M = np.zeros((NQ, NQ))
    M[0, 0] = inert[I_MB]
    M[1, 1] = inert[I_MB]
    M[2, 2] = inert[I_IB]
    J = np.zeros((2, 4))  # columns x, y, psi, theta_i
    for i in range(3):
        sb, cb, sg, cg = T[i, 0], T[i, 1], T[i, 2], T[i, 3]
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
    T = castor_trig(q, geo)
    R = geo[G_R]
    out = np.zeros(NQ)
    psid2 = qd[2] * qd[2]
    for i in range(3):
        sb, cb, sg, cg = T[i, 0], T[i, 1], T[i, 2], T[i, 3]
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
