"""The kernels' small linear algebra (`core.small_linalg`) against numpy: the Cholesky solve against
`numpy.linalg.solve`, the loop products against `@`."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from flexdrake.core.small_linalg import cholesky_factor, cholesky_solve, damped_gram_solve, matmul, matvec, spd_solve


def _spd(seed: int, n: int, condition: float) -> np.ndarray:
    """A random symmetric positive definite n×n matrix of the given condition number."""
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.standard_normal((n, n)))
    return (Q * np.geomspace(1.0, 1.0 / condition, n)) @ Q.T


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), n=st.integers(1, 8), log_condition=st.floats(0.0, 8.0))
def test_the_cholesky_solve_is_numpys_solve(seed, n, log_condition):
    A = _spd(seed, n, 10.0**log_condition)
    b = np.random.default_rng(seed + 1).standard_normal(n)
    L = np.full((n, n), np.nan)
    assert cholesky_factor(A, L)
    np.testing.assert_allclose(np.tril(L) @ np.tril(L).T, A, rtol=0, atol=1e-13)
    x = np.empty(n)
    cholesky_solve(L, b, x)
    expected = np.linalg.solve(A, b)
    # Both solves are backward stable, so each is within ~n ε κ ‖x‖ of the exact solution (κ up to 1e8 here) and
    # they differ by at most twice that; 4 n ε κ ‖x‖ leaves a factor 13 over the largest seen in 3000 random cases
    # (0.30 n ε κ ‖x‖).
    tolerance = 4 * n * np.finfo(float).eps * 10.0**log_condition * np.linalg.norm(expected)
    assert np.linalg.norm(x - expected) <= tolerance
    np.testing.assert_array_equal(spd_solve(A, b), x)  # the same path
    in_place = b.copy()
    cholesky_solve(L, in_place, in_place)  # x may be b (documented)
    np.testing.assert_array_equal(in_place, x)


def test_a_matrix_that_is_not_positive_definite_goes_to_numpys_solve():
    A = np.array([[1.0, 2.0], [2.0, 1.0]])  # symmetric, eigenvalues 3 and −1
    assert not cholesky_factor(A, np.empty((2, 2)))
    b = np.array([1.0, -1.0])
    np.testing.assert_array_equal(spd_solve(A, b), np.linalg.solve(A, b))
    assert not cholesky_factor(np.array([[np.nan]]), np.empty((1, 1)))  # a non-finite pivot is refused too
    with pytest.raises(np.linalg.LinAlgError):  # singular: numpy's error, not a silent number
        spd_solve(np.zeros((2, 2)), b)


def test_the_loop_products_are_numpys():
    # Sums of 3–5 products of O(1) numbers in another order than BLAS's: ~4 ε ≈ 1e-15 apart; 1e-14 is 10 × that.
    rng = np.random.default_rng(4)
    A, B, x = rng.standard_normal((3, 4)), rng.standard_normal((4, 5)), rng.standard_normal(4)
    np.testing.assert_allclose(matmul(A, B), A @ B, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(matvec(A, x), A @ x, rtol=1e-14, atol=1e-14)
    np.testing.assert_allclose(matmul(B.T, A.T), B.T @ A.T, rtol=1e-14, atol=1e-14)  # transposed views
    np.testing.assert_allclose(matvec(A.T, x[:3]), A.T @ x[:3], rtol=1e-14, atol=1e-14)


def test_the_damped_least_squares_system():
    rng = np.random.default_rng(5)
    J, b = rng.standard_normal((6, 7)), rng.standard_normal(6)
    for damping in (1e-6, 1e-4, 1.0):
        G = J @ J.T + damping * np.eye(6)
        expected = np.linalg.solve(G, b)
        # As above: within 4 n ε κ ‖x‖ (κ(G) 5–8 here; 0.05 n ε κ ‖x‖ measured).
        tolerance = 4 * 6 * np.finfo(float).eps * np.linalg.cond(G) * np.linalg.norm(expected)
        assert np.linalg.norm(damped_gram_solve(J, damping, b) - expected) <= tolerance
