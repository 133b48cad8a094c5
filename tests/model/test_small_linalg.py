"""The loop solvers of the hot path against numpy's LAPACK."""

import numpy as np
import pytest

from rpoemu.model.small_linalg import solve_inplace, solve_spd


@pytest.mark.parametrize("seed", range(5))
def test_solve_inplace_matches_lapack(seed):
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(6, 6))
    b = rng.normal(size=6)
    x = b.copy()
    solve_inplace(A.copy(), x)
    np.testing.assert_allclose(x, np.linalg.solve(A, b), rtol=1e-10, atol=1e-12)


def test_solve_inplace_pivots_past_a_zero_leading_entry():
    # without row exchanges the first pivot is 0 and the elimination divides by it
    A = np.array([[0.0, 2.0, 1.0], [1.0, 1.0, 0.0], [3.0, 0.0, 1.0]])
    b = np.array([3.0, 2.0, 4.0])
    x = b.copy()
    solve_inplace(A.copy(), x)
    np.testing.assert_allclose(A @ x, b, rtol=1e-12)


def test_solve_spd_matches_lapack_and_leaves_its_inputs():
    rng = np.random.default_rng(9)
    B = rng.normal(size=(9, 9))
    A = B @ B.T + 9 * np.eye(9)
    b = rng.normal(size=9)
    A0, b0 = A.copy(), b.copy()
    np.testing.assert_allclose(solve_spd(A, b), np.linalg.solve(A, b), rtol=1e-10)
    assert np.array_equal(A, A0) and np.array_equal(b, b0)
