"""C(q) (Eqs. 12-14), its null space S (Eqs. 17-18) and their time derivatives."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from rpoemu.model.asoc import constraint_bias, constraint_matrix, null_space, null_space_bias
from tests.conftest import random_state

SEEDS = st.integers(0, 2**31 - 1)


@settings(max_examples=200, deadline=None)
@given(seed=SEEDS)
def test_C_S_is_zero_and_S_has_full_rank(seed, packed):
    q, _ = random_state(seed)
    C, S = constraint_matrix(q, packed.geo), null_space(q, packed.geo)
    assert C.shape == (9, 12) and S.shape == (12, 3)
    assert np.abs(C @ S).max() < 1e-13
    assert np.linalg.matrix_rank(C) == 9
    assert np.allclose(S[:3], np.eye(3))       # J S = I: decoupling matrix of Eq. 23


@settings(max_examples=60, deadline=None)
@given(seed=SEEDS)
def test_time_derivatives_match_central_differences(seed, packed):
    geo = packed.geo
    q, v = random_state(seed)
    qd = null_space(q, geo) @ v
    h = 1e-6
    Cdot = (constraint_matrix(q + h * qd, geo) - constraint_matrix(q - h * qd, geo)) / (2 * h)
    Sdot = (null_space(q + h * qd, geo) - null_space(q - h * qd, geo)) / (2 * h)
    scale = 1.0 + np.abs(qd).max() ** 2
    assert np.abs(Cdot @ qd - constraint_bias(q, qd, geo)).max() < 1e-6 * scale
    assert np.abs(Sdot @ v - null_space_bias(q, v, geo)).max() < 1e-6 * scale


def test_rolling_rows_have_an_integrable_difference(packed):
    """Rows 13 - 14 of each castor: psi + theta_i - (R_w/2d)(Pi_2i - Pi_2i-1) is constant."""
    geo = packed.geo
    q, _ = random_state(7)
    C = constraint_matrix(q, geo)
    for i in range(3):
        diff = (C[3 * i + 2] - C[3 * i + 1]) / (2 * geo[2])
        expected = np.zeros(12)
        expected[2] = expected[3 + i] = -1.0
        expected[6 + 2 * i] = -geo[3] / (2 * geo[2])
        expected[7 + 2 * i] = geo[3] / (2 * geo[2])
        assert np.allclose(diff, expected, atol=1e-14)
