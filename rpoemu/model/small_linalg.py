"""Allocation-light linear algebra for the 3- and 12-sized systems of the hot path."""

from __future__ import annotations

import numpy as np

from rpoemu.kernel_cache import njit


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
    x = b.copy()
    solve_spd_inplace(A.copy(), x)
    return x


@njit(cache=True, inline='always')
def solve_spd_inplace(A, b):
    """:func:`solve_spd` with no allocation: A's lower triangle becomes its Cholesky factor
    (the upper is not read) and b the solution."""
    n = A.shape[0]
    for i in range(n):
        for j in range(i + 1):
            s = A[i, j]
            for k in range(j):
                s -= A[i, k] * A[j, k]
            A[i, j] = np.sqrt(s) if i == j else s / A[j, j]
    for i in range(n):              # L y = b
        s = b[i]
        for k in range(i):
            s -= A[i, k] * b[k]
        b[i] = s / A[i, i]
    for i in range(n - 1, -1, -1):  # L^T x = y
        s = b[i]
        for k in range(i + 1, n):
            s -= A[k, i] * b[k]
        b[i] = s / A[i, i]


@njit(cache=True)
def solve_inplace(A, b):
    """Solve A x = b by Gaussian elimination with partial pivoting, in loops: A is destroyed,
    b becomes x. For the 6x6 systems of the hot path, where numba's ``np.linalg.solve``
    (LAPACK, with its copies) costs more than the arithmetic."""
    n = A.shape[0]
    for c in range(n):
        p = c
        for r in range(c + 1, n):
            if abs(A[r, c]) > abs(A[p, c]):
                p = r
        if p != c:
            for k in range(c, n):
                A[c, k], A[p, k] = A[p, k], A[c, k]
            b[c], b[p] = b[p], b[c]
        inv = 1.0 / A[c, c]
        for r in range(c + 1, n):
            m = A[r, c] * inv
            if m != 0.0:
                for k in range(c + 1, n):
                    A[r, k] -= m * A[c, k]
                b[r] -= m * b[c]
    for r in range(n - 1, -1, -1):
        acc = b[r]
        for k in range(r + 1, n):
            acc -= A[r, k] * b[k]
        b[r] = acc / A[r, r]
