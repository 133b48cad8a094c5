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


@njit(cache=True)
def matmul(A, B):
    """A @ B by loops (small matrices)."""
    out = np.zeros((A.shape[0], B.shape[1]))
    for r in range(A.shape[0]):
        for k in range(A.shape[1]):
            a = A[r, k]
            for c in range(B.shape[1]):
                out[r, c] += a * B[k, c]
    return out


@njit(cache=True)
def matTmul(A, B):
    """A.T @ B by loops (small matrices)."""
    return matmul(A.T, B)


@njit(cache=True)
def solve_spd(A, b):
    """Solve A x = b for symmetric positive-definite A by Cholesky, in loops (n <= ~20)."""
    n = A.shape[0]
    Lc = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= Lc[i, k] * Lc[j, k]
            if i == j:
                Lc[i, i] = np.sqrt(s)
            else:
                Lc[i, j] = s / Lc[j, j]
    y = np.empty(n)
    for i in range(n):
        s = b[i]
        for k in range(i):
            s -= Lc[i, k] * y[k]
        y[i] = s / Lc[i, i]
    x = np.empty(n)
    for i in range(n - 1, -1, -1):
        s = y[i]
        for k in range(i + 1, n):
            s -= Lc[k, i] * x[k]
        x[i] = s / Lc[i, i]
    return x
