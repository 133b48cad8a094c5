"""Allocation-light linear algebra for the 3- and 12-sized systems of the hot path."""

from __future__ import annotations

import numpy as np
from numba import njit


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


@njit(cache=True)
def matvec(A, x):
    """A @ x by loops: numba's ``@`` calls BLAS, whose overhead dominates at these sizes."""
    out = np.zeros(A.shape[0])
    for r in range(A.shape[0]):
        acc = 0.0
        for c in range(A.shape[1]):
            acc += A[r, c] * x[c]
        out[r] = acc
    return out


@njit(cache=True)
def matTvec(A, x):
    """A.T @ x by loops (see :func:`matvec`)."""
    out = np.zeros(A.shape[1])
    for r in range(A.shape[0]):
        for c in range(A.shape[1]):
            out[c] += A[r, c] * x[r]
    return out
