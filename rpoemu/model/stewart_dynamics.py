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
from numba import njit

from rpoemu.model.small_linalg import matmul, matTmul, matvec
from rpoemu.model.stewart_kinematics import omega_map, rotation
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
    rad_per_m = 2.0 * math.pi * a.gear_ratio / a.screw_lead_m
    inert = np.array([t.mass_kg, *t.principal_inertia_kgm2, leg.cylinder_mass_kg,
                      leg.cylinder_transverse_inertia_kgm2, leg.cylinder_com_from_base_joint_m,
                      leg.piston_mass_kg, leg.piston_transverse_inertia_kgm2,
                      leg.piston_com_from_top_joint_m, a.rotor_inertia_kgm2 * rad_per_m**2])
    force_per_A = a.efficiency * a.torque_constant_Nm_per_A * rad_per_m
    act = np.array([force_per_A, a.current_limit_A, a.supply_voltage_V, a.winding_resistance_ohm,
                    a.back_emf_V_s_per_rad, rad_per_m, a.force_limit_N, a.speed_limit_m_s])
    return PackedPlatform(bj, np.array(g.top_joints_m, dtype=float), inert, act,
                          g.mount_height_m + g.nominal_height_m)


@njit(cache=True)
def _cross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


@njit(cache=True)
def _acc_quad(M, r0, c0, A, X, B, upper):
    """M[r0:, c0:] += A^T X B for 3-row A and B, column by column as A^T (X b_c): 3 products
    per entry instead of 9. ``upper``: the block is symmetric (A = B, X symmetric), so only
    its upper triangle is summed here (the caller mirrors it)."""
    for c in range(B.shape[1]):
        b0, b1, b2 = B[0, c], B[1, c], B[2, c]
        x0 = X[0, 0] * b0 + X[0, 1] * b1 + X[0, 2] * b2
        x1 = X[1, 0] * b0 + X[1, 1] * b1 + X[1, 2] * b2
        x2 = X[2, 0] * b0 + X[2, 1] * b1 + X[2, 2] * b2
        for r in range(c + 1 if upper else A.shape[1]):
            M[r0 + r, c0 + c] += A[0, r] * x0 + A[1, r] * x1 + A[2, r] * x2


@njit(cache=True)
def platform_terms(Q, Qd, base_joints, top_joints, inert, g):
    """M (9x9), h (9,), J_L (6x9), L (6,), Ldot (6,) of Eq. 29 at (Q, Qdot).

    Leg bodies in closed form: with d = P - B, every leg Jacobian is A J_P + C J_B for
    3x3 A, C in the span of the projectors N = I - n n^T and P = n n^T (NP = 0):
    cylinder A = s1 N, C = (1 - s1) N + P (s1 = e1/L); piston A = (1 - s2) N + P, C = s2 N;
    leg rotation (n_dot = N d_dot / L) A = N/L, C = -N/L; rotor (L_dot = n . d_dot)
    A = P, C = -P. So sum m J^T J = J_P^T X J_P + J_P^T Y J_B + J_B^T Y J_P + J_B^T Z J_B with
    X, Y, Z = (coefficient on N) N + (coefficient on P) P, and sum m J^T a0 likewise.
    """
    M = np.zeros((NQP, NQP))
    h = np.zeros(NQP)
    JL = np.zeros((6, NQP))
    L = np.empty(6)
    Ld = np.empty(6)
    mp, m1, It, e1, m2, e2, mref = (inert[0], inert[4], inert[5] + inert[8], inert[6], inert[7],
                                    inert[9], inert[10])
    th, thd = Q[3:6], Qd[3:6]
    R = rotation(th)
    E = omega_map(th)
    w = matvec(E, thd)
    # velocity-product part of the plate's angular acceleration, Edot thdot
    c2, s2 = np.cos(th[1]), np.sin(th[1])
    c3, s3 = np.cos(th[2]), np.sin(th[2])
    al0 = np.empty(3)
    al0[0] = (-thd[2] * s3 * c2 - thd[1] * c3 * s2) * thd[0] - thd[2] * c3 * thd[1]
    al0[1] = (thd[2] * c3 * c2 - thd[1] * s3 * s2) * thd[0] - thd[2] * s3 * thd[1]
    al0[2] = -thd[1] * c2 * thd[0]
    # plate: translation, gravity, rotation (M += E^T Iw E, h += E^T (Iw al0 + w x Iw w))
    for k in range(3):
        M[k, k] += mp
    h[2] += mp * g
    Iw = matmul(R * inert[1:4], R.T)                # R diag(I) R^T
    M[3:6, 3:6] += matTmul(E, matmul(Iw, E))
    cw = _cross(w, matvec(Iw, w))
    tw = matvec(Iw, al0)
    for r in range(3):
        h[3 + r] += E[0, r] * (tw[0] + cw[0]) + E[1, r] * (tw[1] + cw[1]) \
            + E[2, r] * (tw[2] + cw[2])
    cps, sps = np.cos(Q[8]), np.sin(Q[8])
    JP = np.zeros((3, 6))       # dP/dq_m = [I, (E e_c) x r]
    JB = np.zeros((3, 3))       # dB/dq_b = [e_x, e_y, z x (Rz b)]
    for k in range(3):
        JP[k, k] = 1.0
    JB[0, 0] = 1.0
    JB[1, 1] = 1.0
    X = np.empty((3, 3))
    Y = np.empty((3, 3))
    Z = np.empty((3, 3))
    u = np.empty(3)
    v = np.empty(3)
    n = np.empty(3)
    nd = np.empty(3)
    ndd0 = np.empty(3)
    a_cyl = np.empty(3)
    a_pis = np.empty(3)
    psid2 = Qd[8] * Qd[8]
    for i in range(6):
        b = base_joints[i]
        bw0, bw1 = cps * b[0] - sps * b[1], sps * b[0] + cps * b[1]
        JB[0, 2], JB[1, 2] = -bw1, bw0
        t = top_joints[i]
        r = (R[0, 0] * t[0] + R[0, 1] * t[1] + R[0, 2] * t[2],
             R[1, 0] * t[0] + R[1, 1] * t[1] + R[1, 2] * t[2],
             R[2, 0] * t[0] + R[2, 1] * t[1] + R[2, 2] * t[2])
        for c in range(3):
            ex = _cross(E[:, c], r)
            JP[0, 3 + c], JP[1, 3 + c], JP[2, 3 + c] = ex[0], ex[1], ex[2]
        wr = _cross(w, r)
        wwr = _cross(w, wr)
        ar = _cross(al0, r)
        d = (Q[0] + r[0] - Q[6] - bw0, Q[1] + r[1] - Q[7] - bw1, Q[2] + r[2] - b[2])
        dd = (Qd[0] + wr[0] - (Qd[6] - Qd[8] * bw1), Qd[1] + wr[1] - (Qd[7] + Qd[8] * bw0),
              Qd[2] + wr[2])
        aB0 = (-psid2 * bw0, -psid2 * bw1, 0.0)
        aP0 = (ar[0] + wwr[0], ar[1] + wwr[1], ar[2] + wwr[2])
        Li = math.sqrt(d[0] ** 2 + d[1] ** 2 + d[2] ** 2)
        for k in range(3):
            n[k] = d[k] / Li
        Ldi = n[0] * dd[0] + n[1] * dd[1] + n[2] * dd[2]
        nd2 = 0.0
        for k in range(3):
            nd[k] = (dd[k] - Ldi * n[k]) / Li
            nd2 += nd[k] * nd[k]
        Ldd0 = Li * nd2
        for k in range(3):
            Ldd0 += n[k] * (aP0[k] - aB0[k])
        for k in range(3):
            ndd0[k] = (aP0[k] - aB0[k] - Ldd0 * n[k] - 2.0 * Ldi * nd[k]) / Li
        L[i], Ld[i] = Li, Ldi
        s1, s2 = e1 / Li, e2 / Li
        xN = m1 * s1 * s1 + m2 * (1 - s2) ** 2 + It / Li**2
        xP = m2 + mref
        yN = m1 * s1 * (1 - s1) + m2 * (1 - s2) * s2 - It / Li**2
        yP = -mref
        zN = m1 * (1 - s1) ** 2 + m2 * s2 * s2 + It / Li**2
        zP = m1 + mref
        for k in range(3):
            a_cyl[k] = aB0[k] + e1 * ndd0[k]
            a_pis[k] = aP0[k] - e2 * ndd0[k]
        a_cyl[2] += g
        a_pis[2] += g
        # u = N uN + P uP and v = N vN + P vP, the leg's share of sum m J^T a0
        nuN = nuP = nvN = nvP = 0.0
        for k in range(3):
            uN = m1 * s1 * a_cyl[k] + m2 * (1 - s2) * a_pis[k] + (It / Li) * ndd0[k]
            uP = m2 * a_pis[k] + mref * Ldd0 * n[k]
            vN = m1 * (1 - s1) * a_cyl[k] + m2 * s2 * a_pis[k] - (It / Li) * ndd0[k]
            vP = m1 * a_cyl[k] - mref * Ldd0 * n[k]
            u[k], v[k] = uN, vN
            nuN += n[k] * uN
            nuP += n[k] * uP
            nvN += n[k] * vN
            nvP += n[k] * vP
        for a in range(3):
            u[a] += n[a] * (nuP - nuN)
            v[a] += n[a] * (nvP - nvN)
            for c in range(3):
                nn = n[a] * n[c]
                idn = 1.0 if a == c else 0.0
                X[a, c] = xN * (idn - nn) + xP * nn
                Y[a, c] = yN * (idn - nn) + yP * nn
                Z[a, c] = zN * (idn - nn) + zP * nn
        _acc_quad(M, 0, 0, JP, X, JP, True)
        _acc_quad(M, 0, 6, JP, Y, JB, False)
        _acc_quad(M, 6, 6, JB, Z, JB, True)
        for r_ in range(6):
            acc = 0.0
            accL = 0.0
            for k in range(3):
                acc += JP[k, r_] * u[k]
                accL += JP[k, r_] * n[k]
            h[r_] += acc
            JL[i, r_] = accL
        for r_ in range(3):
            acc = 0.0
            accL = 0.0
            for k in range(3):
                acc += JB[k, r_] * v[k]
                accL += JB[k, r_] * n[k]
            h[6 + r_] += acc
            JL[i, 6 + r_] = -accL
    for r_ in range(NQP):          # the lower triangle (and the J_B^T Y J_P block) by symmetry
        for c in range(r_ + 1, NQP):
            M[c, r_] = M[r_, c]
    return M, h, JL, L, Ld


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
    for i in range(6):
        w = act[5] * Ld[i]                      # motor speed, rad/s
        lo = max(-act[1], (-act[2] - act[4] * w) / act[3])
        hi = min(act[1], (act[2] - act[4] * w) / act[3])
        c = min(max(currents[i], lo), hi)
        f[i] = act[0] * c
    return f
