"""Eq. 29: two formulations agree; static forces against a hand calculation; coupled forms."""

from __future__ import annotations

import msgspec
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rpoemu.model.asoc import null_space, null_space_bias
from rpoemu.model.coupled import coupled_accel_eq37, coupled_accel_reduced
from rpoemu.model.params import pack_base
from rpoemu.model.stewart_dynamics import actuator_forces, pack_platform, platform_terms
from rpoemu.model.stewart_kinematics import leg_vectors
from rpoemu.model.stewart_lagrange import lagrange_terms, weighted_points
from rpoemu.validation.stewart_report import random_coupled_states

G = 9.80665


@pytest.fixture(scope="module")
def pp(rig):
    return pack_platform(rig.platform)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_kane_and_lagrangian_formulations_agree(seed, rig, pp):
    q_b, v, q_m, qd_m, _, _ = next(random_coupled_states(rig, 1, seed))
    Q, Qd = np.concatenate((q_m, q_b[:3])), np.concatenate((qd_m, v))
    M, h, *_ = platform_terms(Q, Qd, pp.base_joints, pp.top_joints, pp.inert, G)
    M2, h2 = lagrange_terms(Q, Qd, pp, G)
    assert np.abs(M - M2).max() <= 1e-9 * np.abs(M).max()
    assert np.abs(h - h2).max() <= 1e-9 * np.abs(h).max()
    assert np.abs(M - M.T).max() <= 1e-14 * np.abs(M).max()
    assert np.linalg.eigvalsh(M).min() > 0


def test_velocity_terms_are_not_trivially_zero(rig, pp):
    """Guard: at speed, h differs from its static (gravity-only) value."""
    q_b, v, q_m, qd_m, _, _ = next(random_coupled_states(rig, 1, 3))
    Q, Qd = np.concatenate((q_m, q_b[:3])), np.concatenate((qd_m, v))
    h = platform_terms(Q, Qd, pp.base_joints, pp.top_joints, pp.inert, G)[1]
    h0 = platform_terms(Q, 0 * Qd, pp.base_joints, pp.top_joints, pp.inert, G)[1]
    assert np.abs(h - h0).max() > 1e-3 * np.abs(h0).max()


def test_static_leg_forces_balance_the_plate_weight(rig):
    """Massless legs, plate at home at rest: by symmetry every leg carries m g / (6 n_z)."""
    leg = msgspec.structs.replace(rig.platform.leg, cylinder_mass_kg=1e-12, piston_mass_kg=1e-12,
                                  cylinder_transverse_inertia_kgm2=1e-12,
                                  piston_transverse_inertia_kgm2=1e-12)
    p = pack_platform(msgspec.structs.replace(rig.platform, leg=leg))
    Q = np.array([0, 0, p.home_height_m, 0, 0, 0, 0, 0, 0.0])
    _, h, JL, L, _ = platform_terms(Q, np.zeros(9), p.base_joints, p.top_joints, p.inert, G)
    f = np.linalg.solve(JL[:, :6].T, h[:6])
    nz = (p.home_height_m + rig.platform.geometry.top_joints_m[0][2]
          - rig.platform.geometry.mount_height_m) / L[0]
    hand = rig.platform.top_plate.mass_kg * G / (6 * nz)
    assert np.allclose(f, hand, rtol=1e-5)      # the joints in the TOML are rounded to 1 um
    # and exactly: the six leg forces along their legs carry the weight and no moment
    pose = np.array([0, 0, p.home_height_m - rig.platform.geometry.mount_height_m, 0, 0, 0.0])
    _, n, r = leg_vectors(pose, np.array(rig.platform.geometry.base_joints_m),
                          np.array(rig.platform.geometry.top_joints_m))
    force = (f[:, None] * n).sum(axis=0)
    moment = np.cross(r, f[:, None] * n).sum(axis=0)
    assert np.allclose(force, [0, 0, rig.platform.top_plate.mass_kg * G], atol=1e-9)
    assert np.allclose(moment, 0, atol=1e-9)


def test_reflected_rotor_inertia_adds_to_the_leg_axis(rig, pp):
    heavy = msgspec.structs.replace(rig.platform.actuator,
                                    rotor_inertia_kgm2=2 * rig.platform.actuator.rotor_inertia_kgm2)
    p2 = pack_platform(msgspec.structs.replace(rig.platform, actuator=heavy))
    Q = np.array([0, 0, pp.home_height_m, 0, 0, 0, 0, 0, 0.0])
    M1, _, JL, *_ = platform_terms(Q, np.zeros(9), pp.base_joints, pp.top_joints, pp.inert, G)
    M2 = platform_terms(Q, np.zeros(9), p2.base_joints, p2.top_joints, p2.inert, G)[0]
    assert np.allclose(M2 - M1, pp.inert[10] * JL.T @ JL, atol=1e-12)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_paper_eq37_and_null_space_coupled_forms_agree(seed, rig, pp):
    pb = pack_base(rig.base)
    q_b, v, q_m, qd_m, Q_t, f = next(random_coupled_states(rig, 1, seed))
    a = coupled_accel_reduced(q_b, v, q_m, qd_m, Q_t, f, pb.geo, pb.pts, pb.inert,
                              pp.base_joints, pp.top_joints, pp.inert, G)
    S = null_space(q_b, pb.geo)
    b = coupled_accel_eq37(q_b, S @ v, q_m, qd_m, Q_t, f, 10.0, pb.geo, pb.pts, pb.inert,
                           pp.base_joints, pp.top_joints, pp.inert, G)
    qdd_b = S @ a[1] + null_space_bias(q_b, v, pb.geo)
    for x, y in ((a[0], b[0]), (qdd_b, b[1]), (a[2], b[2])):
        assert np.abs(x - y).max() <= 1e-10 * np.abs(y).max()


def test_interaction_force_is_the_platforms_momentum_rate(rig, pp):
    """Base pushed along x by its wheels, legs holding static forces, all at rest: Q_d_x and
    Q_d_y equal sum m a of the platform's bodies (plate, cylinders, pistons), whose
    accelerations come from the position-level model (Newton's second law, independently)."""
    pb = pack_base(rig.base)
    q_b = np.zeros(12)
    q_m = np.array([0, 0, pp.home_height_m, 0, 0, 0.0])
    Q = np.concatenate((q_m, q_b[:3]))
    _, h, JL, *_ = platform_terms(Q, np.zeros(9), pp.base_joints, pp.top_joints, pp.inert, G)
    f_static = np.linalg.solve(JL[:, :6].T, h[:6])
    Q_t = np.zeros(12)
    Q_t[6:] = 2.0                                   # all six wheels push forward (castors at 0)
    qdd_m, vdot, Q_d, _, _ = coupled_accel_reduced(q_b, np.zeros(3), q_m, np.zeros(6), Q_t,
                                                   f_static, pb.geo, pb.pts, pb.inert,
                                                   pp.base_joints, pp.top_joints, pp.inert, G)
    Qdd = np.concatenate((qdd_m, vdot))
    _, _, gm = weighted_points(Q, pp)                 # gm: translational masses of the points
    hstep = 1e-30
    J = np.stack([weighted_points(Q + 1j * hstep * e, pp)[0].imag / hstep for e in np.eye(9)],
                 axis=-1)
    momentum_rate = np.einsum("k,kaj,j->a", gm, J, Qdd)
    assert vdot[0] > 0.01
    assert Q_d[:2] == pytest.approx(momentum_rate[:2], rel=1e-10, abs=1e-10)


def test_leg_drive_limits(pp):
    act = pp.act
    f = actuator_forces(np.full(6, 1.0), np.zeros(6), act)
    assert np.allclose(f, act[0])                                   # K_f per ampere
    f = actuator_forces(np.full(6, 1e3), np.zeros(6), act)
    assert np.allclose(f, act[0] * act[1])                          # drive current limit
    v_fast = 0.9 * act[2] / (act[4] * act[5])                       # 90 % of no-load speed
    f = actuator_forces(np.full(6, act[1]), np.full(6, v_fast), act)
    i_left = (act[2] - act[4] * act[5] * v_fast) / act[3]          # (V_bus - Ke w) / R
    assert i_left < act[1]
    assert np.allclose(f, act[0] * i_left)                          # back-EMF caps the force
