"""The mode selection's box LCP (``consists.constraints.select_modes``, written once and compiled: the
Python loop's selection and the compiled loop's unlocks call the same code) against scipy's bounded
least squares on the same proximal quadratic programme, and its optimality conditions checked densely."""
from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import lsq_linear

from drawbar.consists.constraints import BODY, CONN, PROX, chain_rows, select_modes


def _case(seed: int, n: int = 12):
    rng = np.random.default_rng(seed)
    front, rear = np.arange(n - 1), np.arange(1, n)
    minv = 1.0 / rng.uniform(20e3, 90e3, n)
    conns = np.sort(rng.choice(n - 1, size=rng.integers(3, n - 1), replace=False))
    bodies = np.sort(rng.choice(n, size=rng.integers(0, 4), replace=False))
    kind, idx = chain_rows(front, rear, conns, bodies)
    nr = kind.size
    a_free = rng.normal(scale=2.0, size=n)
    centre = rng.normal(scale=3e5, size=nr)
    width = rng.uniform(1e4, 4e5, nr)
    lo, hi = centre - width, centre + width
    lo[rng.random(nr) < 0.2] = -np.inf
    hi[rng.random(nr) < 0.2] = np.inf
    ref = np.clip(centre + rng.normal(scale=1e5, size=nr), lo, hi)
    return kind, idx, front, rear, minv, a_free, lo, hi, ref


def _dense(kind, idx, front, rear, minv, a_free):
    n = minv.size
    T = np.zeros((kind.size, n))
    for r, (k, i) in enumerate(zip(kind, idx)):
        if k == CONN:
            T[r, front[i]], T[r, rear[i]] = -1.0, 1.0
        else:
            assert k == BODY
            T[r, i] = 1.0
    return T @ np.diag(minv) @ T.T, T @ a_free


@pytest.mark.parametrize("seed", range(12))
def test_selection_solves_the_proximal_box_qp(seed):
    kind, idx, front, rear, minv, a_free, lo, hi, ref = _case(seed)
    lam, side, acc = select_modes(kind, idx, front, rear, minv, a_free, lo, hi, ref)
    A, b = _dense(kind, idx, front, rear, minv, a_free)
    eps = PROX * np.diag(A)
    Q, c = A + np.diag(eps), b + eps * ref
    # scipy's bounded-variable least squares on min 1/2 x'Qx - c'x  ==  min 1/2 |L^T x - L^-1 c|^2
    L = np.linalg.cholesky(Q)
    big = 1e12
    ref_lam = lsq_linear(L.T, np.linalg.solve(L, c), bounds=(np.maximum(lo, -big), np.minimum(hi, big)),
                         method="bvls", tol=1e-14).x
    scale = np.maximum(np.abs(ref_lam), 1e3)
    np.testing.assert_allclose(lam, ref_lam, rtol=0, atol=1e-6 * scale.max())
    np.testing.assert_allclose(acc, b - A @ lam, rtol=1e-9, atol=1e-9 * np.abs(b).max())
    # the optimality conditions: inside the box no relative acceleration (but the proximal pull), at the
    # upper bound it loads on (acc >= 0), at the lower one it unloads (acc <= 0)
    grad = Q @ lam - c
    tol = 1e-8 * np.abs(c).max()
    assert np.all(lam >= lo) and np.all(lam <= hi)
    assert np.all(np.abs(grad[side == 0]) <= tol)
    assert np.all(grad[side > 0] <= tol)
    assert np.all(grad[side < 0] >= -tol)
    np.testing.assert_array_equal(lam[side > 0], hi[side > 0])
    np.testing.assert_array_equal(lam[side < 0], lo[side < 0])


def test_an_empty_interval_is_at_its_bound():
    """A brake not applied has ``lo == hi == 0``: that link is at its bound whatever the load."""
    kind, idx, front, rear, minv, a_free, lo, hi, ref = _case(3)
    q = int(np.flatnonzero(kind == CONN)[0])
    lo[q] = hi[q] = ref[q] = 0.0
    lam, side, _ = select_modes(kind, idx, front, rear, minv, a_free, lo, hi, ref)
    assert side[q] == 1 and lam[q] == 0.0
