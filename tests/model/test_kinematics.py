"""Eqs. 1-8: special cases and agreement with the null-space map (Eq. 18)."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rpoemu.model.asoc import castor_velocities, null_space
from tests.conftest import random_state


def _state_with_pivot_velocity(geo, i, v_c1, v_c2, theta_i=0.4, psi=0.3):
    """q and v such that pivot i moves with (v_c1, v_c2) in its castor frame, psi_dot = 0."""
    q = np.zeros(12)
    q[2] = psi
    q[3 + i] = theta_i
    g = psi + theta_i
    c1 = np.array([math.cos(g), math.sin(g)])
    c2 = np.array([-math.sin(g), math.cos(g)])
    v = np.zeros(3)
    v[:2] = v_c1 * c1 + v_c2 * c2
    return q, v


def test_motion_along_castor_heading_gives_equal_wheel_speeds(packed):
    geo = packed.geo
    for i in range(3):
        q, v = _state_with_pivot_velocity(geo, i, 0.2, 0.0)
        wheel = (null_space(q, geo) @ v)[6 + 2 * i: 8 + 2 * i]
        assert abs(wheel[0] - wheel[1]) < 1e-14
        assert abs(wheel[0] - 0.2 / geo[3]) < 1e-12           # R_w Pi_dot = v_c1


def test_pure_lateral_motion_gives_opposite_wheel_speeds(packed):
    geo = packed.geo
    rho, d, Rw = geo[1], geo[2], geo[3]
    for i in range(3):
        q, v = _state_with_pivot_velocity(geo, i, 0.0, 0.15)
        qd = null_space(q, geo) @ v
        w1, w2 = qd[6 + 2 * i], qd[7 + 2 * i]
        assert abs(w1 + w2) < 1e-12
        assert abs(w1 - (-d * 0.15 / rho / Rw)) < 1e-12       # Eq. 7 with omega = v_c2/rho
        assert abs(qd[3 + i] - 0.15 / rho) < 1e-12            # theta_dot = omega (psi_dot = 0)


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_eqs_1_to_8_agree_with_null_space(seed, packed):
    geo = packed.geo
    q, v = random_state(seed)
    qd = null_space(q, geo) @ v
    cv = castor_velocities(q, qd, geo)
    for i in range(3):
        vc1, vc2, om, vw1, vw2 = cv[i]
        assert abs(om - vc2 / geo[1]) < 1e-12                 # Eq. 6 holds on S v
        assert abs(geo[3] * qd[6 + 2 * i] - vw1) < 1e-12      # Eq. 13
        assert abs(geo[3] * qd[7 + 2 * i] - vw2) < 1e-12      # Eq. 14


def test_isotropic_castor_when_d_equals_rho(packed):
    """Yu's isotropy (b = 2d, i.e. the paper's d = rho): wheel-speed norm is direction-free."""
    geo = packed.geo
    assert abs(geo[1] - geo[2]) < 1e-15
    norms = []
    for ang in np.linspace(0, 2 * np.pi, 13):
        q, v = _state_with_pivot_velocity(geo, 0, 0.1 * math.cos(ang), 0.1 * math.sin(ang))
        norms.append(np.linalg.norm((null_space(q, geo) @ v)[6:8]))
    assert max(norms) - min(norms) < 1e-12
