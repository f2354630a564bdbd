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
