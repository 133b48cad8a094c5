"""Second, independent formulation of Eq. 29: a Lagrangian from position-level kinematics.

Every kinetic-energy term of the platform is written as 1/2 w |d/dt p(Q)|^2 for a
position-level function p(Q): plate centre of mass (w = m), the plate's three body axes R e_j
(w = (tr I)/2 - I_jj: the rotational energy 1/2 tr(Rdot J Rdot^T) of a body with second-moment
tensor J), each leg body's centre of mass, each leg direction n_i (w = I_t, the spin
convention), each leg length L_i (w = reflected rotor mass). Lagrange's equations for such a
sum are M = sum w J^T J and h = sum w J^T (d^2/ds^2 p(Q + s Qdot)) + dV/dQ, so only position
functions are written by hand. J comes from complex-step differentiation, the second
directional derivative from the 45-degree complex step (Lai & Crassidis, 2008), both free of
subtractive cancellation: this is the route of the paper's refs [3], [4] with complex steps
in place of their automatic differentiation. Slow (numpy, complex); used to check
:mod:`rpoemu.model.stewart_dynamics`.
"""

from __future__ import annotations

import numpy as np

from rpoemu.model.stewart_dynamics import PackedPlatform

_H1 = 1e-30                       # first-derivative complex step
_W45 = np.exp(1j * np.pi / 4)


def _rotation(th):
    c1, s1 = np.cos(th[0]), np.sin(th[0])
    c2, s2 = np.cos(th[1]), np.sin(th[1])
    c3, s3 = np.cos(th[2]), np.sin(th[2])
    Rz = np.array([[c3, -s3, 0], [s3, c3, 0], [0, 0, 1]])
    Ry = np.array([[c2, 0, s2], [0, 1, 0], [-s2, 0, c2]])
    Rx = np.array([[1, 0, 0], [0, c1, -s1], [0, s1, c1]])
    return Rz @ Ry @ Rx


def weighted_points(Q, pp: PackedPlatform):
    """Positions (K,3) of every weighted point at Q (complex-analytic in Q), their weights
    (K,) and gravity masses (K,), the mass whose height is a potential-energy term."""
    i = pp.inert
    R = _rotation(Q[3:6])
    c, s = np.cos(Q[8]), np.sin(Q[8])
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    pts = [Q[0:3], R[:, 0], R[:, 1], R[:, 2]]
    tr = i[1] + i[2] + i[3]
    w = [i[0], tr / 2 - i[1], tr / 2 - i[2], tr / 2 - i[3]]
    gm = [i[0], 0.0, 0.0, 0.0]
    for k in range(6):
        B = np.array([Q[6], Q[7], 0.0]) + Rz @ pp.base_joints[k]
        P = Q[0:3] + R @ pp.top_joints[k]
        d = P - B
        L = np.sqrt(d @ d)                 # d . d, not |d|^2 with conj: stays analytic
        n = d / L
        pts += [B + i[6] * n, P - i[9] * n, n, np.array([L, 0.0, 0.0])]
        w += [i[4], i[7], i[5] + i[8], i[10]]
        gm += [i[4], i[7], 0.0, 0.0]
    return np.array(pts), np.array(w), np.array(gm)


def lagrange_terms(Q, Qd, pp: PackedPlatform, g: float):
    """M (9x9) and h (9,) of M Qddot + h = generalised forces, by the Lagrangian route."""
    Q = np.asarray(Q, dtype=complex)
    Qd = np.asarray(Qd, dtype=float)
    n = Q.size
    _, w, gm = weighted_points(Q.real, pp)
    J = np.empty((w.size, 3, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = _H1
        J[:, :, j] = weighted_points(Q + 1j * e, pp)[0].imag / _H1
    speed = float(np.abs(Qd).max())
    if speed > 0.0:
        hs = 1e-3 / speed
        a0 = (weighted_points(Q + hs * _W45 * Qd, pp)[0]
              + weighted_points(Q - hs * _W45 * Qd, pp)[0]).imag / hs**2
    else:
        a0 = np.zeros((w.size, 3))
    M = np.einsum("k,kai,kaj->ij", w, J, J)
    h = np.einsum("k,kai,ka->i", w, J, a0) + g * np.einsum("k,ki->i", gm, J[:, 2, :])
    return M, h
