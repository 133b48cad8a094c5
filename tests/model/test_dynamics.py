"""Mass matrix, velocity-product terms and the two forms of the EOM (Eqs. 15-21)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rpoemu.model.asoc import (
    coriolis,
    full_accel,
    kinetic_energy,
    mass_matrix,
    null_space,
    null_space_bias,
    reduced_accel,
)
from rpoemu.model.asoc_reduced import min_norm_wheel_torques, reduced_dynamics
from tests.conftest import random_state

SEEDS = st.integers(0, 2**31 - 1)


def body_positions(q, packed):
    """Position-level model, written independently of the kernels: every point mass."""
    R, rho, d = packed.geo[:3]
    phi = packed.geo[4:7]
    out = [(np.array(q[:2]), packed.inert[0])]
    for i in range(3):
        b, g = q[2] + phi[i], q[2] + q[3 + i]
        P = q[:2] + R * np.array([math.cos(b), math.sin(b)])
        c1 = np.array([math.cos(g), math.sin(g)])
        c2 = np.array([-math.sin(g), math.cos(g)])
        for a, s, m in packed.pts:
            out.append((P + a * c1 + s * c2, m))
    return out


def energy_from_positions(q, qd, packed, h=1e-6):
    """T from finite-differenced point velocities plus the rotational terms."""
    plus, minus = body_positions(q + h * qd, packed), body_positions(q - h * qd, packed)
    T = sum(0.5 * m * np.sum(((p1 - p0) / (2 * h)) ** 2)
            for (p1, m), (p0, _) in zip(plus, minus, strict=True))
    T += 0.5 * packed.inert[1] * qd[2] ** 2
    T += sum(0.5 * packed.inert[2] * (qd[2] + qd[3 + i]) ** 2 for i in range(3))
    T += 0.5 * packed.inert[3] * np.sum(qd[6:] ** 2)
    return T


@settings(max_examples=40, deadline=None)
@given(seed=SEEDS)
def test_mass_matrix_is_spd_and_matches_body_energies(seed, packed):
    q, v = random_state(seed)
    qd = np.random.default_rng(seed).normal(size=12)       # any velocity, constrained or not
    M = mass_matrix(q, packed.geo, packed.pts, packed.inert)
    assert np.abs(M - M.T).max() == 0.0
    assert np.linalg.eigvalsh(M).min() > 0.0
    T = kinetic_energy(q, qd, packed.geo, packed.pts, packed.inert)
    assert abs(T - energy_from_positions(q, qd, packed)) < 1e-7 * T


@settings(max_examples=25, deadline=None)
@given(seed=SEEDS)
def test_velocity_products_equal_lagrange_terms(seed, packed):
    """N qdot = Mdot qdot - dT/dq (the Lagrangian definition), by central differences."""
    q, _ = random_state(seed)
    qd = np.random.default_rng(seed + 1).normal(size=12)
    g, p, i = packed.geo, packed.pts, packed.inert
    h = 1e-6
    Mdot = (mass_matrix(q + h * qd, g, p, i) - mass_matrix(q - h * qd, g, p, i)) / (2 * h)
    dTdq = np.array([(kinetic_energy(q + h * e, qd, g, p, i)
                      - kinetic_energy(q - h * e, qd, g, p, i)) / (2 * h) for e in np.eye(12)])
    N = coriolis(q, qd, g, p)
    assert np.abs(Mdot @ qd - dTdq - N).max() < 1e-6 * (1 + np.abs(N).max())


@settings(max_examples=200, deadline=None)
@given(seed=SEEDS)
def test_reduced_and_full_forms_agree(seed, packed):
    """Eq. 19 (null space) and Eqs. 15-16 (multipliers): same accelerations to 1e-10."""
    q, v = random_state(seed)
    rng = np.random.default_rng(seed + 2)
    Q = rng.normal(scale=5.0, size=12)
    g, p, i = packed.geo, packed.pts, packed.inert
    S = null_space(q, g)
    qdd_reduced = S @ reduced_accel(q, v, Q, g, p, i) + null_space_bias(q, v, g)
    qdd_full, _ = full_accel(q, S @ v, Q, 10.0, g, p, i)
    scale = np.abs(qdd_full).max()
    assert np.abs(qdd_reduced - qdd_full).max() <= 1e-10 * scale


@settings(max_examples=100, deadline=None)
@given(seed=SEEDS)
def test_body_by_body_projection_equals_matrix_route(seed, packed):
    q, v = random_state(seed)
    g, p, i = packed.geo, packed.pts, packed.inert
    Mv, nv, S, Sdv = reduced_dynamics(q, v, g, p, i)
    M = mass_matrix(q, g, p, i)
    assert np.allclose(Mv, S.T @ M @ S, rtol=1e-12, atol=1e-12)
    assert np.allclose(nv, S.T @ (M @ Sdv + coriolis(q, S @ v, g, p)), rtol=1e-11, atol=1e-11)


@settings(max_examples=50, deadline=None)
@given(seed=SEEDS)
def test_wheel_torques_are_the_minimum_norm_solution_of_eq_21(seed, packed):
    q, v = random_state(seed)
    vdot = np.random.default_rng(seed).normal(size=3)
    g, p, i = packed.geo, packed.pts, packed.inert
    u = min_norm_wheel_torques(q, v, vdot, g, p, i)
    Q = np.zeros(12)
    Q[6:] = u
    assert np.allclose(reduced_accel(q, v, Q, g, p, i), vdot, atol=1e-9)   # realises vdot
    A = null_space(q, g)[6:].T                                             # S^T B
    null = np.linalg.svd(A)[2][3:]                                         # internal fighting
    assert np.abs(null @ u).max() < 1e-9 * (1 + np.abs(u).max())            # none of it
