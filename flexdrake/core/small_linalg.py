"""Small dense linear algebra for the compiled kernels (numba, `cache=True`): a Cholesky factor and solve for the
symmetric positive definite systems of a few unknowns that the kernels solve per sample (the wrench's 6×6 normal
equations, the controller's damped least squares). numba's `np.linalg.solve` calls LAPACK through copies and a
workspace: ~0.94 µs for a 6×6 system against ~0.24 µs here (docs/architecture.md). The reference is
`numpy.linalg.solve` (tests/core/test_small_linalg.py)."""

from __future__ import annotations

import math

import numba
import numpy as np

__all__ = ["cholesky_factor", "cholesky_solve", "damped_gram_solve", "matmul", "matvec", "spd_solve"]


@numba.njit(cache=True)
def cholesky_factor(A: np.ndarray, L: np.ndarray) -> bool:
    """L (n, n) ← the lower Cholesky factor of the symmetric A (n, n), A = L Lᵀ (A's lower triangle read, A not
    modified; L's upper triangle left as it was). False if A is not numerically positive definite (a pivot ≤ 0 or
    not finite), L then unusable. For the small normal equations of the kernels: at n = 6 ~0.24 µs against ~0.94 µs
    for numba's `np.linalg.solve` (LAPACK, with its copies), measured in docs/architecture.md."""
    n = A.shape[0]
    for j in range(n):
        d = A[j, j]
        for k in range(j):
            d -= L[j, k] * L[j, k]
        if not d > 0.0 or not math.isfinite(d):
            return False
        d = math.sqrt(d)
        L[j, j] = d
        for i in range(j + 1, n):
            v = A[i, j]
            for k in range(j):
                v -= L[i, k] * L[j, k]
            L[i, j] = v / d
    return True


@numba.njit(cache=True)
def cholesky_solve(L: np.ndarray, b: np.ndarray, x: np.ndarray) -> None:
    """x (n,) ← A⁻¹ b for A = L Lᵀ (`cholesky_factor`'s L): forward, then back substitution (x may be b)."""
    n = L.shape[0]
    for i in range(n):
        v = b[i]
        for k in range(i):
            v -= L[i, k] * x[k]
        x[i] = v / L[i, i]
    for i in range(n - 1, -1, -1):
        v = x[i]
        for k in range(i + 1, n):
            v -= L[k, i] * x[k]
        x[i] = v / L[i, i]


@numba.njit(cache=True)
def spd_solve(A: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A⁻¹ b (n,) for a symmetric A (n, n) (only its lower triangle is read for the factor): by `cholesky_factor`
    and `cholesky_solve` when A is positive definite, else `np.linalg.solve` (LU with pivoting: the same answer,
    or its error, as numpy's)."""
    L = np.empty(A.shape)
    x = np.empty(b.shape[0])
    if cholesky_factor(A, L):
        cholesky_solve(L, b, x)
        return x
    return np.linalg.solve(A, b)


@numba.njit(cache=True)
def matmul(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """A (m, k) · B (k, n), a new (m, n) array, by plain loops (numba's `@` calls BLAS at every size: ~0.1–0.3 µs of
    call overhead for each 3×3 product, docs/architecture.md)."""
    m, k = A.shape
    n = B.shape[1]
    C = np.empty((m, n))
    for i in range(m):
        for j in range(n):
            s = 0.0
            for p in range(k):
                s += A[i, p] * B[p, j]
            C[i, j] = s
    return C


@numba.njit(cache=True)
def matvec(A: np.ndarray, x: np.ndarray) -> np.ndarray:
    """A (m, k) · x (k,), a new (m,) array, by plain loops (`matmul`'s reason)."""
    m, k = A.shape
    y = np.empty(m)
    for i in range(m):
        s = 0.0
        for p in range(k):
            s += A[i, p] * x[p]
        y[i] = s
    return y


@numba.njit(cache=True)
def damped_gram_solve(J: np.ndarray, damping: float, b: np.ndarray) -> np.ndarray:
    """(J Jᵀ + damping I)⁻¹ b (m,) for J (m, n), damping > 0 and b (m,): the damped least squares' system (symmetric
    positive definite) by `cholesky_factor` of the m×m Gram matrix and `cholesky_solve`."""
    m, n = J.shape
    G = np.empty((m, m))
    for i in range(m):
        for j in range(i + 1):
            s = 0.0
            for p in range(n):
                s += J[i, p] * J[j, p]
            G[i, j] = s
            G[j, i] = s
        G[i, i] += damping
    return spd_solve(G, b)
