"""Compiled Dormand-Prince step, dense output and event location over the compiled right-hand side.

The same algorithms as :class:`consists.integrator.Integrator` (its ``_step``, ``_dense`` and ``_locate``,
coefficients from Hairer, Norsett & Wanner, *Solving ODEs I*, §II.5), moved below the interpreter so that
one call does the six stage evaluations, or a whole event location, of a step.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from drawbar.consists import integrator as _ref

from .rhs import connection_force, evaluate, guard_values

A = np.zeros((6, 6))
for _i, _row in enumerate(_ref._A):
    A[_i, : len(_row)] = _row
C = np.asarray(_ref._C, dtype=float)
B = np.asarray(_ref._B, dtype=float)
E = np.asarray(_ref._E, dtype=float)
PD = np.asarray(_ref._P, dtype=float)


@njit(cache=True)
def dense(y0, K, h, theta, PD):
    """4th-order dense output at ``theta`` in [0, 1] of the step."""
    c = np.empty(7)
    for s in range(7):
        c[s] = h * (PD[s, 0] * theta + PD[s, 1] * theta**2 + PD[s, 2] * theta**3 + PD[s, 3] * theta**4)
    out = y0.copy()
    for s in range(7):
        if c[s] != 0.0:
            out += c[s] * K[s]
    return out


@njit(cache=True, error_model="numpy")
def step(t, y, dy, h, sc, rtol, n, P, D, A, B, C, E):
    """One DOPRI5 step: ``(y1, K, err, evaluation at y1)``."""
    ny = y.size
    K = np.empty((7, ny))
    K[0] = dy
    for i in range(1, 6):
        yi = y.copy()
        for j in range(i):
            yi += (h * A[i, j]) * K[j]
        K[i] = evaluate(t + C[i] * h, yi, P, D)[0]
    y1 = y.copy()
    for j in range(6):
        if B[j] != 0.0:
            y1 += (h * B[j]) * K[j]
    out = evaluate(t + h, y1, P, D)
    K[6] = out[0]
    err = 0.0
    for q in range(ny):  # positions, speeds and the external forces' states (the work integrals: sc = inf)
        e = 0.0
        for s in range(7):
            e += E[s] * K[s, q]
        e = abs(h * e)
        scale = sc[q] + (rtol * abs(y[q]) if q >= n else 0.0)
        r = e / scale
        if r > err or r != r:
            err = r
    return y1, K, err, out


@njit(cache=True, error_model="numpy")
def _guards_at(t, y, cand, P, D):
    """Candidate guards at ``(t, y)``: from the state alone when they allow it, else from a full
    evaluation. Returns the values and the number of full evaluations made (0 or 1)."""
    gm, ok = guard_values(y, cand, P, D)
    if ok:
        return gm, 0
    g = evaluate(t, y, P, D)[7]
    for q in range(cand.size):
        gm[q] = g[cand[q]]
    return gm, 1


@njit(cache=True, error_model="numpy")
def locate(t0, y0, K, h, g0, g1, cand, tol, P, D, PD):
    """Earliest upward crossing among the candidate guards, on theta in (0, 1]: the vector Illinois
    iteration of ``Integrator._locate``, with the guards of each trial point computed alone where they
    can be, and one full evaluation at the crossing. Returns ``(theta, y, evaluation, fired mask,
    full evaluations)``."""
    nc = cand.size
    a, b = 0.0, 1.0
    ga = np.empty(nc)
    gb = np.empty(nc)
    for q in range(nc):
        ga[q] = g0[cand[q]]
        gb[q] = g1[cand[q]]
    fa = ga.copy()
    fb = gb.copy()
    n_eval = 0
    yb = y0
    last = 0
    w_prev2, w_prev = 1.0, 1.0
    if np.any(ga >= 0):
        mth = min(tol, 0.5)
        ym = dense(y0, K, h, mth, PD)
        gm, ne = _guards_at(t0 + mth * h, ym, cand, P, D)
        n_eval += ne
        if np.any(gm > 0):
            b, yb = mth, ym
            out_b = evaluate(t0 + b * h, yb, P, D)
            return b, yb, out_b, out_b[7][cand] > 0, n_eval + 1
        a = mth
        ga = gm
        fa = gm.copy()
    have_b = False
    while b - a > tol:
        pos = gb > 0
        stalled = (b - a) > 0.5 * w_prev2
        w_prev2, w_prev = w_prev, b - a
        use_secant = not stalled and pos.any() and np.any(pos & (fa < 0))
        if not use_secant:
            mth = 0.5 * (a + b)
        else:
            mth = b
            for q in range(nc):
                if pos[q]:
                    den = fb[q] - fa[q]
                    if den > 0:
                        th = a + (b - a) * min(max(-fa[q] / den, 0.0), 1.0)
                    else:
                        th = b
                    if th < mth:
                        mth = th
            mth = min(max(mth, a + 0.25 * tol), b - 0.25 * tol)
        ym = dense(y0, K, h, mth, PD)
        gm, ne = _guards_at(t0 + mth * h, ym, cand, P, D)
        n_eval += ne
        if np.any(gm > 0):
            b, gb, fb, yb, have_b = mth, gm, gm.copy(), ym, True
            if last == 1:
                fa = 0.5 * fa
            last = 1
        else:
            a, ga, fa = mth, gm, gm.copy()
            if last == -1:
                fb = 0.5 * fb
            last = -1
    if not have_b:
        yb = dense(y0, K, h, b, PD)
    out_b = evaluate(t0 + b * h, yb, P, D)
    return b, yb, out_b, out_b[7][cand] > 0, n_eval + 1


@njit(cache=True)
def flip_thetas(y0r, Q, h, fa, theta_end, nj):
    """Where the relative speeds of ``nj`` connections change sign inside the step: bisection on the
    dense output of the speeds involved (``Integrator._peak_samples``), 20 halvings."""
    a = np.zeros(nj)
    b = np.full(nj, theta_end)
    fa = fa.copy()
    vr = np.empty(2 * nj)
    for _ in range(20):
        for q in range(nj):
            m = 0.5 * (a[q] + b[q])
            for r in (q, q + nj):
                vr[r] = y0r[r] + h * (Q[r, 0] * m + Q[r, 1] * m**2 + Q[r, 2] * m**3 + Q[r, 3] * m**4)
            fm = vr[q] - vr[q + nj]
            if fm * fa[q] > 0:
                a[q] = m
                fa[q] = fm
            else:
                b[q] = m
    return 0.5 * (a + b)


@njit(cache=True)
def forces_at(y0, K, h, thetas, J, n, P, D, PD):
    """Force and stroke of compliant connections ``J[q]``, each at its own fraction ``thetas[q]`` of the
    step, from the dense output of its two bodies only (O(1) per connection, not a train evaluation)."""
    nj = J.size
    S = np.empty(nj)
    d = np.empty(nj)
    front, rear = P[8], P[9]
    scratch = np.empty(4)
    gbuf = np.empty(64)
    c = np.empty(7)
    yv = np.empty(4)  # positions and speeds of the two bodies
    for q in range(nj):
        th = thetas[q]
        for s in range(7):
            c[s] = h * (PD[s, 0] * th + PD[s, 1] * th**2 + PD[s, 2] * th**3 + PD[s, 3] * th**4)
        j = J[q]
        for r, row in enumerate((front[j], rear[j], n + front[j], n + rear[j])):
            acc = y0[row]
            for s in range(7):
                if c[s] != 0.0:
                    acc += c[s] * K[s, row]
            yv[r] = acc
        S[q], d[q] = connection_force(j, yv[0], yv[1], yv[2], yv[3], P, D, scratch, gbuf)
    return S, d


@njit(cache=True)
def track_peaks(t, S, d, side, off_c, off_t, peak_c, t_c, peak_t, t_t, stroke):
    """Largest compression and tension of every connection with their times, and the largest gear
    travel (``ConnectionSet.gear_stroke``), updated in place from one sample."""
    for j in range(S.size):
        if S[j] > peak_c[j]:
            peak_c[j], t_c[j] = S[j], t
        if -S[j] > peak_t[j]:
            peak_t[j], t_t[j] = -S[j], t
        s = side[j]
        if s != 0:
            off = off_c[j] if s > 0 else -off_t[j]
            u = max(s * (d[j] - off), 0.0)
            if u > stroke[j]:
                stroke[j] = u
