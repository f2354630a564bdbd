"""The banded Cholesky factor and solve of the rigid links (``consists.constraints.band_cholesky``,
``band_solve``), which the reference path and the compiled loop share: against numpy's dense Cholesky
and a dense solve."""
from __future__ import annotations

import numpy as np
import pytest

from drawbar.consists.constraints import band_cholesky, band_solve


def _banded(n: int, bw: int, seed: int):
    rng = np.random.default_rng(seed)
    M = rng.normal(size=(n, n))
    A = M @ M.T + n * np.eye(n)
    A[np.abs(np.subtract.outer(np.arange(n), np.arange(n))) > bw] = 0.0
    A += 2 * n * np.eye(n)  # still positive definite once cut to the band
    ab = np.zeros((bw + 1, n))
    for k in range(bw + 1):
        ab[k, : n - k] = np.diagonal(A, -k)
    return A, ab


@pytest.mark.parametrize("bw", [0, 1, 2, 4])
def test_factor_and_solve_against_dense(bw):
    n = 37
    A, ab = _banded(n, bw, seed=bw)
    cb, ok = band_cholesky(ab)
    assert ok
    L = np.linalg.cholesky(A)
    for k in range(bw + 1):
        np.testing.assert_allclose(cb[k, : n - k], np.diagonal(L, -k), rtol=1e-12, atol=1e-12 * np.abs(L).max())
    r = np.random.default_rng(99).normal(size=n)
    x = r.copy()
    band_solve(cb, x)
    np.testing.assert_allclose(x, np.linalg.solve(A, r), rtol=1e-10)


def test_not_positive_definite_is_reported():
    ab = np.array([[1.0, -1.0, 1.0]])
    _, ok = band_cholesky(ab)
    assert not ok


def test_link_band_is_the_dense_product():
    """``link_band``'s band of ``A = T_R M^-1 T_R^T`` against the dense product, for a chain with locked
    connections and bodies held to the ground, rows in chain order (``chain_rows``)."""
    from drawbar.consists.constraints import CONN, chain_rows, link_band

    n = 9
    front, rear = np.arange(n - 1), np.arange(1, n)
    minv = 1.0 / np.linspace(40e3, 90e3, n)
    conns, bodies = np.array([0, 1, 2, 5, 6]), np.array([2, 4, 8])
    kind, idx = chain_rows(front, rear, conns, bodies)
    rows, bod, sgn, ab = link_band(kind, idx, front, rear, minv)
    T = np.zeros((kind.size, n))
    for r, (k, i) in enumerate(zip(kind, idx)):
        if k == CONN:
            T[r, front[i]], T[r, rear[i]] = -1.0, 1.0
        else:
            T[r, i] = 1.0
    A = T @ np.diag(minv) @ T.T
    bw = ab.shape[0] - 1
    assert bw == max(abs(q - r) for q in range(kind.size) for r in range(kind.size) if A[q, r] != 0)
    for k in range(bw + 1):
        np.testing.assert_array_equal(ab[k, : kind.size - k], np.diagonal(A, -k))
    dense = np.zeros_like(T)
    np.add.at(dense, (rows, bod), sgn)
    np.testing.assert_array_equal(dense, T)
