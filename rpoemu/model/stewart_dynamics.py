"""Stewart platform dynamics on the moving base, Eqs. 29-30 (virtual work / Kane form).

Generalised coordinates (Eq. 29): Q = [q_m, q_b] with q_m = [X, Y, Z, th1, th2, th3] of the
top plate's centre of mass in the inertial frame (R = Rz(th3) Ry(th2) Rx(th1)) and
q_b = [x, y, psi] of the base plate, rigidly the mobile base's first three coordinates. Base
joints: B_i = [x, y, 0] + Rz(psi) b_i (b_i includes the mount height).

Bodies: the plate; per leg a cylinder (centre of mass e1 above B_i along n_i), a piston
(e2 below P_i), and the actuator rotor, whose inertia reflects into the leg axis as
m_ref = J_rotor (2 pi N / lead)^2. Leg spin convention: a leg does not spin about its own
axis (omega_leg = n x n_dot), so its kinetic energy is 1/2 I_t |n_dot|^2 per body and the
axial inertia drops out.

Each body contributes M += J^T m J and h += J^T (m a0 - m g) where J maps Qdot to its velocity
and a0 is its acceleration at Qddot = 0 (Kane's form of virtual work); the plate's rotation adds
E^T (I a0_w + w x I w).
The equation is M(Q) Qddot + h(Q, Qdot) = J_L^T f + [0; Q_d] (Eq. 29), with J_L = dL/dQ,
f the six leg forces (positive extends) and Q_d the base's force on the base plate.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from rpoemu.kernel_cache import njit
from rpoemu.model.stewart_kinematics import rotation
from rpoemu.rig import PlatformParams

# Packed inertia: [m_plate, Ixx, Iyy, Izz, m1, I1t, e1, m2, I2t, e2, m_ref]
NQP = 9


@dataclass(frozen=True)
class PackedPlatform:
    base_joints: np.ndarray   # (6,3) in the mobile base frame: joints + mount height
    top_joints: np.ndarray    # (6,3) in the plate frame
    inert: np.ndarray         # see the index comment above
    act: np.ndarray           # [N per A, i_max, V_bus, R, Ke, rad per m, f_max, v_max]
    home_height_m: float      # plate centre of mass above the base CoM plane at home

    @property
    def total_mass_kg(self) -> float:
        i = self.inert
        return float(i[0] + 6 * (i[4] + i[7]))


def pack_platform(p: PlatformParams) -> PackedPlatform:
    g, t, leg, a = p.geometry, p.top_plate, p.leg, p.actuator
    bj = np.array(g.base_joints_m, dtype=float)
    bj[:, 2] += g.mount_height_m
    rad_per_m = a.rad_per_m
    inert = np.array([t.mass_kg, *t.principal_inertia_kgm2, leg.cylinder_mass_kg,
                      leg.cylinder_transverse_inertia_kgm2, leg.cylinder_com_from_base_joint_m,
                      leg.piston_mass_kg, leg.piston_transverse_inertia_kgm2,
                      leg.piston_com_from_top_joint_m, a.rotor_inertia_kgm2 * rad_per_m**2])
    act = np.array([a.force_per_A, a.current_limit_A, a.supply_voltage_V, a.winding_resistance_ohm,
                    a.back_emf_V_s_per_rad, rad_per_m, a.force_limit_N, a.speed_limit_m_s])
    return PackedPlatform(bj, np.array(g.top_joints_m, dtype=float), inert, act,
                          g.mount_height_m + g.nominal_height_m)


@njit(cache=True, inline='always')
def _acc_proj(M, r0, c0, A, cN, cP, n, B, upper):
    """M[r0:, c0:] += A^T X B for 3-row A and B and X = cN N + cP P = cN I + (cP - cN) n n^T,
    column by column as A^T (X b_c) with X b_c = cN b_c + (cP - cN) (n . b_c) n. ``upper``:
    the block is symmetric (A = B), so only its upper triangle is summed here (the caller
    mirrors it)."""
    dc = cP - cN
    for c in range(B.shape[1]):
        b0, b1, b2 = B[0, c], B[1, c], B[2, c]
        s = dc * (n[0] * b0 + n[1] * b1 + n[2] * b2)
        x0, x1, x2 = cN * b0 + s * n[0], cN * b1 + s * n[1], cN * b2 + s * n[2]
        for r in range(c + 1 if upper else A.shape[1]):
            M[r0 + r, c0 + c] += A[0, r] * x0 + A[1, r] * x1 + A[2, r] * x2


@njit(cache=True)
def _cross3(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(cache=True)
def _plate_rotation_terms(M, h, th, thd, inert):
    """The plate's rotation: M[3:6, 3:6] += E^T Iw E, h[3:6] += E^T (Iw al0 + w x Iw w), with
    Iw = R diag(I) R^T, w = E thdot and al0 = Edot thdot. In scalars: at this size the
    temporaries of array helpers cost as much as the arithmetic. Returns R and E as row
    tuples, w and al0."""
    c1, s1 = math.cos(th[0]), math.sin(th[0])
    c2, s2 = math.cos(th[1]), math.sin(th[1])
    c3, s3 = math.cos(th[2]), math.sin(th[2])
    R = ((c3 * c2, c3 * s2 * s1 - s3 * c1, c3 * s2 * c1 + s3 * s1),      # Rz Ry Rx
         (s3 * c2, s3 * s2 * s1 + c3 * c1, s3 * s2 * c1 - c3 * s1),
         (-s2, c2 * s1, c2 * c1))
    E = ((c3 * c2, -s3, 0.0), (s3 * c2, c3, 0.0), (-s2, 0.0, 1.0))        # omega = E thdot
    w = (E[0][0] * thd[0] + E[0][1] * thd[1], E[1][0] * thd[0] + E[1][1] * thd[1],
         E[2][0] * thd[0] + thd[2])
    al0 = ((-thd[2] * s3 * c2 - thd[1] * c3 * s2) * thd[0] - thd[2] * c3 * thd[1],
           (thd[2] * c3 * c2 - thd[1] * s3 * s2) * thd[0] - thd[2] * s3 * thd[1],
           -thd[1] * c2 * thd[0])
    Ip = (inert[1], inert[2], inert[3])
    Iw = np.empty((3, 3))
    for a in range(3):
        for b in range(3):
            Iw[a, b] = Ip[0] * R[a][0] * R[b][0] + Ip[1] * R[a][1] * R[b][1] \
                + Ip[2] * R[a][2] * R[b][2]
    IwE = np.empty((3, 3))
    for a in range(3):
        for c in range(3):
            IwE[a, c] = Iw[a, 0] * E[0][c] + Iw[a, 1] * E[1][c] + Iw[a, 2] * E[2][c]
    for r in range(3):
        for c in range(3):
            M[3 + r, 3 + c] += E[0][r] * IwE[0, c] + E[1][r] * IwE[1, c] + E[2][r] * IwE[2, c]
    Iww = (Iw[0, 0] * w[0] + Iw[0, 1] * w[1] + Iw[0, 2] * w[2],
           Iw[1, 0] * w[0] + Iw[1, 1] * w[1] + Iw[1, 2] * w[2],
           Iw[2, 0] * w[0] + Iw[2, 1] * w[1] + Iw[2, 2] * w[2])
    cw = _cross3(w[0], w[1], w[2], Iww[0], Iww[1], Iww[2])
    t = (Iw[0, 0] * al0[0] + Iw[0, 1] * al0[1] + Iw[0, 2] * al0[2] + cw[0],
         Iw[1, 0] * al0[0] + Iw[1, 1] * al0[1] + Iw[1, 2] * al0[2] + cw[1],
         Iw[2, 0] * al0[0] + Iw[2, 1] * al0[1] + Iw[2, 2] * al0[2] + cw[2])
    for r in range(3):
        h[3 + r] += E[0][r] * t[0] + E[1][r] * t[1] + E[2][r] * t[2]
    return R, E, w, al0


@njit(cache=True)
def platform_terms(Q, Qd, base_joints, top_joints, inert, g):
    """M (9x9), h (9,), J_L (6x9), L (6,), Ldot (6,) of Eq. 29 at (Q, Qdot); see
    :func:`platform_terms_into`."""
    M = np.empty((NQP, NQP))
    h = np.empty(NQP)
    JL = np.empty((6, NQP))
    L = np.empty(6)
    Ld = np.empty(6)
    platform_terms_into(Q, Qd, base_joints, top_joints, inert, g, M, h, JL, L, Ld,
                        np.empty((3, 6)), np.empty((3, 3)))
    return M, h, JL, L, Ld


@njit(cache=True, inline='always')
def platform_terms_into(Q, Qd, base_joints, top_joints, inert, g, M, h, JL, L, Ld, JP, JB):
    """Eq. 29's M, h, J_L, L, Ldot written into the given arrays; JP (3x6) and JB (3x3) are
    scratch for the joints' Jacobians (the plant passes its own, allocating nothing).

    Leg bodies in closed form: with d = P - B, every leg Jacobian is A J_P + C J_B for
    3x3 A, C in the span of the projectors N = I - n n^T and P = n n^T (NP = 0):
    cylinder A = s1 N, C = (1 - s1) N + P (s1 = e1/L); piston A = (1 - s2) N + P, C = s2 N;
    leg rotation (n_dot = N d_dot / L) A = N/L, C = -N/L; rotor (L_dot = n . d_dot)
    A = P, C = -P. So sum m J^T J = J_P^T X J_P + J_P^T Y J_B + J_B^T Y J_P + J_B^T Z J_B with
    X, Y, Z = (coefficient on N) N + (coefficient on P) P, and sum m J^T a0 likewise.
    3-vectors are scalar tuples: 1.73 -> 0.80 us per call against arrays (docs/benchmarks.md).
    """
    M[:] = 0.0
    h[:] = 0.0
    mp, m1, It, e1, m2, e2, mref = (inert[0], inert[4], inert[5] + inert[8], inert[6], inert[7],
                                    inert[9], inert[10])
    for k in range(3):
        M[k, k] += mp
    h[2] += mp * g
    R, E, w, al0 = _plate_rotation_terms(M, h, Q[3:6], Qd[3:6], inert)
    cps, sps = math.cos(Q[8]), math.sin(Q[8])
    JP[:] = 0.0                 # dP/dq_m = [I, (E e_c) x r]
    JB[:] = 0.0                 # dB/dq_b = [e_x, e_y, z x (Rz b)]
    for k in range(3):
        JP[k, k] = 1.0
    JB[0, 0] = 1.0
    JB[1, 1] = 1.0
    psid2 = Qd[8] * Qd[8]
    for i in range(6):
        b = base_joints[i]
        bw0, bw1 = cps * b[0] - sps * b[1], sps * b[0] + cps * b[1]
        JB[0, 2], JB[1, 2] = -bw1, bw0
        t = top_joints[i]
        r = (R[0][0] * t[0] + R[0][1] * t[1] + R[0][2] * t[2],
             R[1][0] * t[0] + R[1][1] * t[1] + R[1][2] * t[2],
             R[2][0] * t[0] + R[2][1] * t[1] + R[2][2] * t[2])
        for c in range(3):
            JP[0, 3 + c], JP[1, 3 + c], JP[2, 3 + c] = _cross3(E[0][c], E[1][c], E[2][c],
                                                               r[0], r[1], r[2])
        wr = _cross3(w[0], w[1], w[2], r[0], r[1], r[2])
        wwr = _cross3(w[0], w[1], w[2], wr[0], wr[1], wr[2])
        ar = _cross3(al0[0], al0[1], al0[2], r[0], r[1], r[2])
        d = (Q[0] + r[0] - Q[6] - bw0, Q[1] + r[1] - Q[7] - bw1, Q[2] + r[2] - b[2])
        dd = (Qd[0] + wr[0] - (Qd[6] - Qd[8] * bw1), Qd[1] + wr[1] - (Qd[7] + Qd[8] * bw0),
              Qd[2] + wr[2])
        aB0 = (-psid2 * bw0, -psid2 * bw1, 0.0)
        aP0 = (ar[0] + wwr[0], ar[1] + wwr[1], ar[2] + wwr[2])
        Li = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        n = (d[0] / Li, d[1] / Li, d[2] / Li)
        Ldi = n[0] * dd[0] + n[1] * dd[1] + n[2] * dd[2]
        nd = ((dd[0] - Ldi * n[0]) / Li, (dd[1] - Ldi * n[1]) / Li, (dd[2] - Ldi * n[2]) / Li)
        dA = (aP0[0] - aB0[0], aP0[1] - aB0[1], aP0[2] - aB0[2])
        Ldd0 = Li * (nd[0] ** 2 + nd[1] ** 2 + nd[2] ** 2) + n[0] * dA[0] + n[1] * dA[1] \
            + n[2] * dA[2]
        ndd0 = ((dA[0] - Ldd0 * n[0] - 2.0 * Ldi * nd[0]) / Li,
                (dA[1] - Ldd0 * n[1] - 2.0 * Ldi * nd[1]) / Li,
                (dA[2] - Ldd0 * n[2] - 2.0 * Ldi * nd[2]) / Li)
        L[i], Ld[i] = Li, Ldi
        s1, s2 = e1 / Li, e2 / Li
        xN = m1 * s1 * s1 + m2 * (1 - s2) ** 2 + It / Li**2
        yN = m1 * s1 * (1 - s1) + m2 * (1 - s2) * s2 - It / Li**2
        zN = m1 * (1 - s1) ** 2 + m2 * s2 * s2 + It / Li**2
        a_cyl = (aB0[0] + e1 * ndd0[0], aB0[1] + e1 * ndd0[1], aB0[2] + e1 * ndd0[2] + g)
        a_pis = (aP0[0] - e2 * ndd0[0], aP0[1] - e2 * ndd0[1], aP0[2] - e2 * ndd0[2] + g)
        # u = N uN + P uP and v = N vN + P vP, the leg's share of sum m J^T a0
        cu1, cu2, cv1, cv2, cI = m1 * s1, m2 * (1 - s2), m1 * (1 - s1), m2 * s2, It / Li
        uN = (cu1 * a_cyl[0] + cu2 * a_pis[0] + cI * ndd0[0],
              cu1 * a_cyl[1] + cu2 * a_pis[1] + cI * ndd0[1],
              cu1 * a_cyl[2] + cu2 * a_pis[2] + cI * ndd0[2])
        vN = (cv1 * a_cyl[0] + cv2 * a_pis[0] - cI * ndd0[0],
              cv1 * a_cyl[1] + cv2 * a_pis[1] - cI * ndd0[1],
              cv1 * a_cyl[2] + cv2 * a_pis[2] - cI * ndd0[2])
        nuN = n[0] * uN[0] + n[1] * uN[1] + n[2] * uN[2]
        nvN = n[0] * vN[0] + n[1] * vN[1] + n[2] * vN[2]
        nuP = m2 * (n[0] * a_pis[0] + n[1] * a_pis[1] + n[2] * a_pis[2]) + mref * Ldd0
        nvP = m1 * (n[0] * a_cyl[0] + n[1] * a_cyl[1] + n[2] * a_cyl[2]) - mref * Ldd0
        du, dv = nuP - nuN, nvP - nvN
        u = (uN[0] + n[0] * du, uN[1] + n[1] * du, uN[2] + n[2] * du)
        v = (vN[0] + n[0] * dv, vN[1] + n[1] * dv, vN[2] + n[2] * dv)
        _acc_proj(M, 0, 0, JP, xN, m2 + mref, n, JP, True)     # X: cylinder, piston, rotor
        _acc_proj(M, 0, 6, JP, yN, -mref, n, JB, False)        # Y
        _acc_proj(M, 6, 6, JB, zN, m1 + mref, n, JB, True)     # Z
        for r_ in range(6):
            h[r_] += JP[0, r_] * u[0] + JP[1, r_] * u[1] + JP[2, r_] * u[2]
            JL[i, r_] = JP[0, r_] * n[0] + JP[1, r_] * n[1] + JP[2, r_] * n[2]
        for r_ in range(3):
            h[6 + r_] += JB[0, r_] * v[0] + JB[1, r_] * v[1] + JB[2, r_] * v[2]
            JL[i, 6 + r_] = -(JB[0, r_] * n[0] + JB[1, r_] * n[1] + JB[2, r_] * n[2])
    for r_ in range(NQP):          # the lower triangle (and the J_B^T Y J_P block) by symmetry
        for c in range(r_ + 1, NQP):
            M[c, r_] = M[r_, c]


@njit(cache=True)
def potential_energy(Q, base_joints, top_joints, inert, g):
    """Gravity potential of plate and legs (base plate height fixed)."""
    R = rotation(Q[3:6])
    V = inert[0] * g * Q[2]
    cps, sps = np.cos(Q[8]), np.sin(Q[8])
    for i in range(6):
        b = base_joints[i]
        B = np.array([Q[6] + cps * b[0] - sps * b[1], Q[7] + sps * b[0] + cps * b[1], b[2]])
        P = Q[:3] + R @ top_joints[i]
        d = P - B
        n = d / math.sqrt(d @ d)
        V += g * (inert[4] * (B[2] + inert[6] * n[2]) + inert[7] * (P[2] - inert[9] * n[2]))
    return V


@njit(cache=True)
def actuator_forces(currents, Ld, act):
    """Leg forces from commanded drive currents: limited by the drive's current limit and
    by the supply voltage at the present leg speed (back-EMF), then f = K_f i."""
    f = np.empty(6)
    actuator_forces_into(currents, Ld, act, f)
    return f


@njit(cache=True, inline='always')
def actuator_forces_into(currents, Ld, act, f):
    """:func:`actuator_forces` written into f (6,)."""
    for i in range(6):
        w = act[5] * Ld[i]                      # motor speed, rad/s
        lo = max(-act[1], (-act[2] - act[4] * w) / act[3])
        hi = min(act[1], (act[2] - act[4] * w) / act[3])
        c = min(max(currents[i], lo), hi)
        f[i] = act[0] * c
