"""Compiled Dormand-Prince step, dense output and event location over the compiled right-hand side.

The same algorithms as :class:`consists.integrator.Integrator` (its ``_step``, ``_dense`` and ``_locate``,
coefficients from Hairer, Norsett & Wanner, *Solving ODEs I*, §II.5), moved below the interpreter so that
one call does the six stage evaluations, or a whole event location, of a step.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from drawbar.consists import integrator as _ref

from drawbar.buffers.friction_real import FRICTION_REAL, friction_real_kink, friction_real_reset
from drawbar.buffers.friction_theoretical import FRICTION_THEORETICAL, LOCK as FT_LOCK, LOCKED as FT_LOCKED
from drawbar.buffers.friction_theoretical import LOADING as FT_LOADING, UNLOADING as FT_UNLOADING, locked_guards
from drawbar.buffers.tree import SHEAR_EVENTS, tree_engage, tree_reset
from drawbar.consists.constraints import (MAX_ITER, PROX, band_cholesky, chain_rows, free_accelerations, link_band,
                                         link_selection, project_speeds, rigid_group, select_modes_diagonal)
from drawbar.consists.forces.common import V_EPS_MPS
from drawbar.consists.forces.pneumatic import STOP_BAND_MPS, brake_capacity, brake_level, shoe_friction

from .params import fields, make_state
from .rhs import connection_force, evaluate_into, guard_values, outputs, outputs_or_none, scratch, scratch_or_none

A = np.zeros((6, 6))
for _i, _row in enumerate(_ref._A):
    A[_i, : len(_row)] = _row
C = np.asarray(_ref._C, dtype=float)
B = np.asarray(_ref._B, dtype=float)
E = np.asarray(_ref._E, dtype=float)
PD = np.asarray(_ref._P, dtype=float)


@njit(cache=True, inline="always")
def dense_weights(h, theta, PD, c):
    """The weights ``c`` (7) of the stages in the dense output at ``theta``: ``y0 + sum_s c[s] K[s]``."""
    for s in range(7):
        c[s] = h * (PD[s, 0] * theta + PD[s, 1] * theta**2 + PD[s, 2] * theta**3 + PD[s, 3] * theta**4)


@njit(cache=True)
def dense(y0, K, h, theta, PD):
    """4th-order dense output at ``theta`` in [0, 1] of the step."""
    c = np.empty(7)
    dense_weights(h, theta, PD, c)
    out = y0.copy()
    for s in range(7):
        if c[s] != 0.0:
            out += c[s] * K[s]
    return out


@njit(cache=True, _nrt=False)
def dense_rows(y0, K, h, theta, PD, rows, c, out):
    """:func:`dense` at ``theta`` for the rows ``rows`` of the state only, into ``out`` (its other rows
    untouched; ``c``: 7 floats of scratch): the same arithmetic, so the same values, as :func:`dense`."""
    dense_weights(h, theta, PD, c)
    for r in range(rows.size):
        row = rows[r]
        acc = y0[row]
        for s in range(7):
            if c[s] != 0.0:
                acc += c[s] * K[s, row]
        out[row] = acc


@njit(cache=True)
def _guard_rows(cand, P):
    """The rows of the state that :func:`~consists.kernel.rhs.guard_values` reads for the guards ``cand``:
    the positions and speeds of a connection's two bodies, a braked body's speed."""
    n, n_conn_g, ik, front, rear, br_body, gmap = P.n, P.n_conn_guards, P.ik, P.front, P.rear, P.br_body, P.gmap
    rows = np.empty(4 * cand.size, dtype=np.int64)
    nr = 0
    for q in range(cand.size):
        flat = cand[q]
        if flat >= n_conn_g:
            b = flat - n_conn_g
            if b < br_body.size:
                rows[nr] = n + br_body[b]
                nr += 1
            continue
        j = _connection_of(flat, gmap, ik)
        rows[nr], rows[nr + 1], rows[nr + 2], rows[nr + 3] = front[j], rear[j], n + front[j], n + rear[j]
        nr += 4
    return rows[:nr].copy()


@njit(cache=True, error_model="numpy", _nrt=False)
def step_into(t, y, dy, h, sc, rtol, n, P, D, A, B, C, E, K, yi, y1, stage, out1, tmp):
    """One DOPRI5 step into given arrays, allocating nothing: the stages into ``K`` (7, ny), the new
    state into ``y1``, the evaluation there into ``out1`` (``yi``, ``stage`` and ``tmp``: scratch; ``stage`` and
    ``out1`` from :func:`~consists.kernel.rhs.outputs`, ``tmp`` from :func:`~consists.kernel.rhs.scratch`). Returns
    the error norm. No reference counting (``_nrt=False``, as :func:`~consists.kernel.rhs.evaluate_into`)."""
    ny = y.size
    for q in range(ny):
        K[0, q] = dy[q]
    # each sum is taken stage by stage over the whole state (the same terms in the same order for every
    # state as one sum per state: the same values), so that the inner loops run over contiguous rows
    for i in range(1, 6):
        for q in range(ny):
            yi[q] = y[q]
        for j in range(i):
            c = h * A[i, j]
            for q in range(ny):
                yi[q] += c * K[j, q]
        evaluate_into(t + C[i] * h, yi, P, D, stage, tmp)
        dyi = stage[0]
        for q in range(ny):
            K[i, q] = dyi[q]
    for q in range(ny):
        y1[q] = y[q]
    for j in range(6):
        if B[j] != 0.0:
            c = h * B[j]
            for q in range(ny):
                y1[q] += c * K[j, q]
    evaluate_into(t + h, y1, P, D, out1, tmp)
    dy1 = out1[0]
    for q in range(ny):
        K[6, q] = dy1[q]
    e = yi  # (scratch from here on)
    for q in range(ny):
        e[q] = 0.0
    for s in range(7):
        c = E[s]
        for q in range(ny):
            e[q] += c * K[s, q]
    err = 0.0
    for q in range(ny):  # positions, speeds and the external forces' states (the work integrals: sc = inf)
        scale = sc[q] + (rtol * abs(y[q]) if q >= n else 0.0)
        r = abs(h * e[q]) / scale
        if r > err or r != r:
            err = r
    return err


@njit(cache=True, error_model="numpy")
def step_from_python(t, y, dy, h, sc, rtol, n, P, D, A, B, C, E, K, yi, y1, stage, out1, tmp):
    """:func:`step_into` for a caller in Python (as :func:`~consists.kernel.rhs.evaluate_from_python`)."""
    return step_into(t, y, dy, h, sc, rtol, n, P, D, A, B, C, E, K, yi, y1, stage, out1, tmp)


@njit(cache=True, inline="always")
def _evaluate(t, y, P, D, tmp):
    """One evaluation into new output arrays, with the scratch ``tmp`` (for the evaluations outside a step;
    inlined: no function of its own to compile)."""
    out = outputs(P)
    evaluate_into(t, y, P, D, out, tmp)
    return out


@njit(cache=True, inline="always")
def _trial(t0, y0, K, h, th, PD, cand, P, D, local, rows, c7, yw, scratch_g, gbuf, full, full_tmp):
    """One trial point of :func:`bracket` at ``th``: the state there and the candidate guards (new array).
    ``local``: from the state alone, the dense output of the rows they read into ``yw`` (``rows``, ``c7``:
    :func:`dense_rows`); else the whole dense output and a full evaluation into ``full`` (with the scratch
    ``full_tmp``: both made once per bracket, not per trial point). Returns ``(state, values, full
    evaluations made: 0 or 1)``."""
    gm = np.empty(cand.size)
    if local:
        dense_rows(y0, K, h, th, PD, rows, c7, yw)
        guard_values(yw, cand, P, D, gm, scratch_g, gbuf)
        return yw, gm, 0
    ym = dense(y0, K, h, th, PD)
    evaluate_into(t0 + th * h, ym, P, D, full, full_tmp)  # (a held brake or a locked gear among them)
    g = full[7]
    for q in range(cand.size):
        gm[q] = g[cand[q]]
    return ym, gm, 1


@njit(cache=True, inline="always")
def _locate(t0, y0, K, h, g0, g1, cand, tol, P, D, PD, tmp, out_b):
    """Earliest upward crossing among the candidate guards on theta in (0, 1]: :func:`bracket`, then one
    full evaluation at the crossing into ``out_b`` (from :func:`~consists.kernel.rhs.outputs`;
    ``CompiledSystem.locate`` from Python). Returns ``(theta, y, evaluation, fired mask, full evaluations)``."""
    b, yb, n_eval = bracket(t0, y0, K, h, g0, g1, cand, tol, P, D, PD, 1.0)
    evaluate_into(t0 + b * h, yb, P, D, out_b, tmp)
    return b, yb, out_b, out_b[7][cand] > 0, n_eval + 1


@njit(cache=True, error_model="numpy")
def bracket(t0, y0, K, h, g0, g1, cand, tol, P, D, PD, b_end=1.0):
    """The earliest upward crossing among the candidate guards on theta in (0, b_end] (``g1``: the guards at
    ``b_end``), without an evaluation there: the vector Illinois iteration of
    ``Integrator._locate``, with the guards of each trial point computed alone where they can be.
    Where those guards come from the state alone (``guard_values``: no held brake, no locked gear among
    them), each trial point is the dense output of the rows they read only (:func:`dense_rows`), and the
    state at the crossing is the whole dense output there. Returns ``(theta, y there, full evaluations
    made)``."""
    nc = cand.size
    a, b = 0.0, b_end
    ga = np.empty(nc)
    gb = np.empty(nc)
    for q in range(nc):
        ga[q] = g0[cand[q]]
        gb[q] = g1[cand[q]]
    fa = ga.copy()
    fb = gb.copy()
    scratch_g, gbuf = np.empty(4), np.empty(64)  # guard_values' scratch
    n_eval = 0
    yb = y0
    last = 0
    w_prev2, w_prev = 1.0, 1.0
    # from the state alone or not depends on the modes only, not on the state
    local = guard_values(y0, cand, P, D, np.empty(nc), scratch_g, gbuf)
    full, full_tmp = outputs_or_none(P, not local), scratch_or_none(P, not local)
    rows = _guard_rows(cand, P)
    c7 = np.empty(7)
    yw = y0.copy()  # the trial points' rows (the others stay those of y0, which no guard here reads)
    if np.any(ga >= 0):
        mth = min(tol, 0.5 * b_end)
        ym, gm, ne = _trial(t0, y0, K, h, mth, PD, cand, P, D, local, rows, c7, yw, scratch_g, gbuf, full, full_tmp)
        n_eval += ne
        if np.any(gm > 0):
            return mth, dense(y0, K, h, mth, PD) if local else ym, n_eval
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
        ym, gm, ne = _trial(t0, y0, K, h, mth, PD, cand, P, D, local, rows, c7, yw, scratch_g, gbuf, full, full_tmp)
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
    if local or not have_b:
        yb = dense(y0, K, h, b, PD)
    return b, yb, n_eval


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
    front, rear = P.front, P.rear
    scratch = np.empty(4)
    gbuf = np.empty(64)
    c = np.empty(7)
    rows = np.empty(4, dtype=np.int64)  # positions and speeds of the two bodies
    yq = y0.copy()
    for q in range(nj):
        j = J[q]
        rows[0], rows[1], rows[2], rows[3] = front[j], rear[j], n + front[j], n + rear[j]
        dense_rows(y0, K, h, thetas[q], PD, rows, c, yq)
        S[q], d[q], _ = connection_force(j, yq[rows[0]], yq[rows[1]], yq[rows[2]], yq[rows[3]], P, D, scratch, gbuf)
    return S, d


@njit(cache=True, inline="always")
def _raise_peak(j, S, d, t, side, off_c, off_t, peak_c, t_c, peak_t, t_t, stroke):
    """Connection ``j`` at force ``S`` and stroke ``d`` at time ``t``: its largest compression and tension
    with their times, and its largest gear travel (``ConnectionSet.gear_stroke``); True if a peak rose."""
    up_c, up_t = S > peak_c[j], -S > peak_t[j]
    if up_c:
        peak_c[j], t_c[j] = S, t
    if up_t:
        peak_t[j], t_t[j] = -S, t
    s = side[j]
    if s != 0:
        off = off_c[j] if s > 0 else -off_t[j]
        u = max(s * (d - off), 0.0)
        if u > stroke[j]:
            stroke[j] = u
    return up_c or up_t


@njit(cache=True, _nrt=False)
def track_peaks(t, S, d, side, off_c, off_t, peak_c, t_c, peak_t, t_t, stroke):
    """The peaks and gear travels of every connection, updated in place from one sample. Without reference
    counting (it allocates nothing): with it, each inlined :func:`_raise_peak` counted its seven arrays up
    and down, 17 us per call for PB1's 151 connections against 0.23 us without (measured)."""
    for j in range(S.size):
        _raise_peak(j, S[j], d[j], t, side, off_c, off_t, peak_c, t_c, peak_t, t_t, stroke)


NO_SIDE = 2  # an event's side after it (``delta``): unchanged


@njit(cache=True, inline="always")
def _row(rec, t, y, out, n_ev):
    """A sample for a recorder (``Integrator._sample``) into the next row of ``rec`` (from
    ``CompiledSystem``): the state and its evaluation at ``t``, and how many events were logged before it
    (the caller replays them first, with the modes they set, so that each sample sees its own modes)."""
    r = rec[7][0]
    rec[0][r] = t
    for q in range(y.size):
        rec[1][r, q] = y[q]
    a, S, d, dd = out[4], out[1], out[2], out[3]
    for q in range(a.size):
        rec[2][r, q] = a[q]
    for q in range(S.size):
        rec[3][r, q] = S[q]
        rec[4][r, q] = d[q]
        rec[5][r, q] = dd[q]
    rec[6][r] = n_ev
    rec[7][0] = r + 1


@njit(cache=True, inline="always")
def _delta(rec, q, inst, z, side_after):
    """What event ``q`` changed, for the replay of a recorder's samples: the mode state of element instance
    ``inst`` after it (none when -1) and its connection's side after it (``NO_SIDE``: unchanged)."""
    rec[8][q] = inst
    if inst >= 0:
        for c in range(z.shape[1]):
            rec[9][q, c] = z[inst, c]
    rec[10][q] = side_after


@njit(cache=True)
def flip_rows(raised, t0, y0, K, h, P, D, PD, tmp, rec, n_ev):
    """The recorder's whole samples where a flip raised a peak (``Integrator._peak_samples``: a train
    evaluation at each distinct fraction ``raised`` of the step, in time order)."""
    if raised.size == 0:
        return 0
    th = np.unique(raised)
    for u in th:
        ym = dense(y0, K, h, u, PD)
        _row(rec, t0 + u * h, ym, _evaluate(t0 + u * h, ym, P, D, tmp), n_ev)
    return th.size


PEAK_NEAR = _ref.Integrator.PEAK_NEAR
STOP, YIELD, HANDOVER, CASCADE = _ref.STOP, _ref.YIELD, _ref.HANDOVER, _ref.CASCADE  # why advance returned
NO_TRANSITION = 4
LOCK_SPEED = _ref.LOCK_SPEED  # a theoretical gear would lock at a stroke rate beyond the tolerance (a model error)
SLACK_CLOSED_BUFF, SLACK_CLOSED_DRAFT, SLACK_OPENED = 101, 102, 103  # advance's event codes of the wrapper
SCHEDULE_PASSED = 104  # a passive scheduled time stepped through (ev_j: the external force's index)
BRAKE_HOLD, BRAKE_SLIP, BRAKE_REVERSAL = 105, 106, 107  # a braked vehicle's event (ev_j: its brake)


@njit(cache=True)
def flip_peaks(y0, K, h, S0, dd0, rigid0, S1, dd1, rigid1, theta_end, n, P, D, PD,
               peak_c, t_c, peak_t, t_t, stroke, t0):
    """The compliant connections near their peak (within ``1 - PEAK_NEAR`` of it) whose stroke rate
    changes sign inside the step (``Integrator._peak_samples``), each evaluated alone at its flip
    (bisection on the dense output of its speeds, rounded to 1e-6 of the step): their peaks and gear
    travels updated in place. Returns the fractions of the step where a peak rose."""
    front, rear = P.front, P.rear
    off_c = P.off_c
    side, off_t = D.side, D.off_t
    m = S0.size
    nj = np.int64(0)  # (typed: a literal 0 would compile flip_thetas once more)
    J = np.empty(m, dtype=np.int64)
    for j in range(m):
        if dd0[j] * dd1[j] < 0 and not rigid0[j] and not rigid1[j]:
            if max(abs(S0[j]), abs(S1[j])) >= PEAK_NEAR * max(peak_c[j], peak_t[j]):
                J[nj] = j
                nj += 1
    raised = np.zeros(0)
    if nj == 0:
        return raised
    J = J[:nj]
    y0r = np.empty(2 * nj)
    Q = np.zeros((2 * nj, 4))
    fa = np.empty(nj)
    for q in range(nj):
        j = J[q]
        for r, row in ((q, n + rear[j]), (q + nj, n + front[j])):
            y0r[r] = y0[row]
            for p in range(4):
                acc = 0.0
                for s in range(7):
                    acc += K[s, row] * PD[s, p]
                Q[r, p] = acc
        fa[q] = dd0[j]
    th = np.round(flip_thetas(y0r, Q, h, fa, theta_end, nj), 6)
    keep = 0
    for q in range(nj):
        if th[q] > 0 and th[q] < theta_end:
            J[keep], th[keep] = J[q], th[q]
            keep += 1
    if keep == 0:
        return raised
    J, th = J[:keep], th[:keep]
    S, d = forces_at(y0, K, h, th, J, n, P, D, PD)
    rose = np.zeros(keep, dtype=np.bool_)
    for q in range(keep):
        tq = t0 + th[q] * h
        rose[q] = _raise_peak(J[q], S[q], d[q], tq, side, off_c, off_t, peak_c, t_c, peak_t, t_t, stroke)
    return th[rose]


KINK_FORCE_RTOL = _ref.KINK_FORCE_RTOL
# kinks_before's two uses, as typed booleans (a literal True or False compiles it once for each)
WHOLE, BEFORE_EVENT = np.bool_(True), np.bool_(False)


@njit(cache=True, inline="always")
def _any_positive(g):
    """Some guard is positive (a cascade: the caller settles there)."""
    for q in range(g.size):
        if g[q] > 0:
            return True
    return False


@njit(cache=True, inline="always")
def _connection_of(q, gmap, ik):
    """The connection of connection guard ``q`` (a wrapper's slack guard or one of its element's)."""
    return q // 2 if gmap[q, 0] < 0 else ik[gmap[q, 0], 1]


@njit(cache=True, inline="always")
def _is_kink(q, gmap, ik, pf, z):
    """Guard ``q`` is a kink of a real friction gear in its present mode (``friction_real_kink``; an external
    force's guard never is)."""
    if q >= gmap.shape[0]:
        return False
    inst = gmap[q, 0]
    return inst >= 0 and ik[inst, 0] == FRICTION_REAL and friction_real_kink(pf, inst, 0, z, 0, gmap[q, 1])


@njit(cache=True, inline="always")
def _is_exit(q, gmap, ik, rigid):
    """Guard ``q`` is a link exit (``TrainSystem.is_link_exit``): an element's guard on a locked connection."""
    return q < gmap.shape[0] and gmap[q, 0] >= 0 and rigid[ik[gmap[q, 0], 1]]


@njit(cache=True, error_model="numpy")
def kinks_before(t, y, K, h, g, out, cand, th_end, y_end, out_end, whole, event_tol, refine, gmap, n, P, D, PD, tmp,
                 peak_c, t_c, peak_t, t_t, stroke, ev_t, ev_j, ev_code, ev_v, n_ev, record, rec):
    """The kinks of real friction gears among the events ``cand`` of an accepted step that cross before
    ``th_end`` (the step's end when ``whole``, else the earliest other event, located by the caller;
    ``out_end``: the evaluation there), kept inside the step (``Integrator._kinks_before``): each
    located alone on the dense output, the resets (relabels) applied in time order, kept when, evaluated
    again at ``th_end``, the forces are unchanged and no guard of a relabelled connection (when
    ``whole``: no guard at all) is positive. At most one kink per connection, and none on a connection
    with another event before ``th_end``. Otherwise the modes are put back and the caller restarts at
    the earliest event. Returns ``(kept, evaluation at th_end in the new modes, evaluations made, events
    logged so far)``; a kept set's flip peaks up to ``th_end`` are tracked (and, when ``record``, sampled
    into ``rec``) in the old modes, which held there."""
    ik, pf, tx, ty = P.ik, P.pf, P.tx, P.ty
    z, side, off_c, off_t = D.z, D.side, P.off_c, D.off_t
    nc = cand.size
    m = out_end[1].size
    n_conn_g = gmap.shape[0]
    relabel = np.zeros(m, dtype=np.bool_)
    other = np.zeros(m, dtype=np.bool_)
    sel = np.empty(nc, dtype=np.int64)
    conn = np.empty(nc, dtype=np.int64)
    nk = 0
    for q in range(nc):
        c = cand[q]
        if out_end[7][c] <= 0:
            continue  # crosses after th_end: the restart there sees it
        j = _connection_of(c, gmap, ik) if c < n_conn_g else -1
        if c < n_conn_g and _is_kink(c, gmap, ik, pf, z):
            if relabel[j] or other[j]:
                return False, out_end, 0, n_ev
            relabel[j] = True
            sel[nk], conn[nk] = c, j
            nk += 1
        else:
            if whole:
                return False, out_end, 0, n_ev
            if j >= 0:
                if relabel[j]:
                    return False, out_end, 0, n_ev
                other[j] = True
    if nk == 0 or n_ev + nk > ev_t.size:
        return False, out_end, 0, n_ev
    th = np.empty(nk)
    ue = np.empty(nk)
    vals = np.empty((nk, 3))
    one = np.empty(1, dtype=np.int64)
    g1 = out_end[7]
    front, rear = P.front, P.rear
    scratch = np.empty(4)
    gbuf = np.empty(64)
    n_eval = 0
    for q in range(nk):  # each kink's instant, and its connection's values there from its two bodies alone
        one[0] = sel[q]
        th[q], yq, ne = bracket(t, y, K, h, g, g1, one, event_tol / h, P, D, PD, th_end)
        n_eval += ne
        j = conn[q]
        vals[q, 0], vals[q, 1], ue[q] = connection_force(j, yq[front[j]], yq[rear[j]], yq[n + front[j]],
                                                         yq[n + rear[j]], P, D, scratch, gbuf)
        vals[q, 2] = yq[n + rear[j]] - yq[n + front[j]]
    order = np.argsort(th, kind="mergesort")  # equal times in guard order, as Python's stable sort
    z_old = z.copy()
    codes = np.empty(nk, dtype=np.int64)
    kept = True
    for r in range(nk):
        q = order[r]
        codes[q] = friction_real_reset(pf, gmap[sel[q], 0], 0, z, 0, gmap[sel[q], 1], ue[q], tx, ty)
        kept = kept and codes[q] != 0
    on = _evaluate(t + th_end * h, y_end, P, D, tmp)
    n_eval += 1
    gn = on[7]
    for q in range(gn.size):
        if gn[q] > 0:
            if whole:
                kept = False
            elif q < n_conn_g and relabel[_connection_of(q, gmap, ik)]:
                kept = False
    S0, S1 = out_end[1], on[1]
    for j in range(m):
        kept = kept and abs(S1[j] - S0[j]) <= KINK_FORCE_RTOL * max(abs(S0[j]), 1.0)
    if not kept:
        z[:] = z_old
        return False, out_end, n_eval, n_ev
    if refine:
        z_new = z.copy()
        z[:] = z_old
        raised = flip_peaks(y, K, h, out[1], out[3], out[13], out_end[1], out_end[3], out_end[13], th_end, n, P, D,
                            PD, peak_c, t_c, peak_t, t_t, stroke, t)
        if record:
            n_eval += flip_rows(raised, t, y, K, h, P, D, PD, tmp, rec, n_ev)
        z[:] = z_new
    for r in range(nk):  # (no peak at a kink: the force goes on rising or falling through it)
        q = order[r]
        te = t + th[q] * h
        ev_t[n_ev], ev_j[n_ev], ev_code[n_ev] = te, conn[q], codes[q]
        ev_v[n_ev, 0], ev_v[n_ev, 1], ev_v[n_ev, 2] = vals[q, 0], vals[q, 1], vals[q, 2]
        _delta(rec, n_ev, gmap[sel[q], 0], z, NO_SIDE)
        n_ev += 1
    return True, on, n_eval, n_ev


@njit(cache=True)
def relink(z, side, ik, front, rear, minv, held_bodies):
    """The rigid links after the compiled loop changed them (a theoretical gear locked or unlocked, a braked
    vehicle held or let go): the locked connections and the held vehicles' ground links in chain order, the
    band of ``A = T_R M^-1 T_R^T`` and its factor, as ``TrainSystem._rigid_solver`` builds them with
    ``consists.constraints.chain_rows``, ``Links`` (``link_band``) and ``band_cholesky`` where no locked
    group is held to the ground (the only case the loop takes: it locks nothing while a vehicle is held, and
    holds none beside a locked connection). Returns ``(kinds, indices, factor, rows, bodies, signs, ok)``:
    the last three are ``T_R``'s triplets (``link_band``)."""
    m = side.size
    rigid = np.zeros(m, dtype=np.bool_)
    for i in range(ik.shape[0]):
        if ik[i, 0] == FRICTION_THEORETICAL and z[i, 0] == FT_LOCKED:
            j, role = ik[i, 1], ik[i, 2]
            if side[j] != 0 and (role == 0 or role == side[j]):
                rigid[j] = True
    rk, ri = chain_rows(front, rear, np.flatnonzero(rigid), held_bodies)
    rows, bod, sgn, ab = link_band(rk, ri, front, rear, minv)
    cb, ok = band_cholesky(ab)  # (not ok where a locked connection joins two fixed bodies)
    return rk, ri, cb, rows, bod, sgn, ok


@njit(cache=True)
def _relinked(y, n, P, D):
    """After the rigid links changed: the mode arrays ``D`` with the new links (:func:`relink`; the held
    vehicles' ground links from ``D``'s held flags, as ``TrainSystem._stuck``), the relative speeds across
    them removed from ``y`` in place (``project_speeds``). Returns ``(D, ok)``."""
    n_, minv, br_body, held = P.n, P.minv, P.br_body, D.held
    stuck = np.zeros(n_, dtype=np.bool_)
    for b in range(br_body.size):
        if held[b] and minv[br_body[b]] > 0.0:
            stuck[br_body[b]] = True
    rk, ri, cb, rows, bod, sgn, ok = relink(D.z, D.side, P.ik, P.front, P.rear, minv, np.flatnonzero(stuck))
    if ok:
        project_speeds(y[n:2 * n], rows, bod, sgn, cb, P.minv)
    return make_state((D.z, D.side, D.off_t, D.has_draft, D.held, D.bdir, rk, ri, cb, D.fz_j, D.fz_f, D.tr_seg,
                       D.db_seg, D.a_vseg, D.a_vmode, D.a_vent, D.a_dist)), ok


MAX_CASCADE = 16  # cascade passes at one instant the compiled loop takes before it hands the rest over


@njit(cache=True)
def _reset_guard(q, te, ev, gmap, ik, pf, tx, ty, z, side, buff_inst, draft_inst, tree_tmp, ev_t, ev_j, ev_code, ev_v,
                 n_ev, rec):
    """Guard ``q``'s reset at ``te`` (``ev``: the evaluation there), as ``ConnectionSet.reset``: the
    element's own compiled reset (a tree's at the force the instance carries), or the connection
    wrapper's slack closing (that side's gear engaged) or opening. Logs event ``n_ev`` (and its mode change
    for the replay, :func:`_delta`). Returns ``(code, the rigid links change, a coupler sheared off)``."""
    inst, col = gmap[q, 0], gmap[q, 1]
    j = _connection_of(q, gmap, ik)
    relock = False
    sheared = False
    if inst >= 0:  # every element's own compiled reset, through the tree (a leaf root is a lone leaf)
        code = tree_reset(pf, inst, z, col, ev[8][inst], ev[9][inst], ev[11][inst] * ev[1][j], tx, ty, tree_tmp)
        relock = code == FT_LOCK
        sheared = code == SHEAR_EVENTS[0] or code == SHEAR_EVENTS[1]
        _delta(rec, n_ev, inst, z, NO_SIDE)
    elif side[j] == 0:  # the slack closes: that side's gear engages from its initial state (its own engage)
        side[j] = 1 if col == 0 else -1
        engaged = buff_inst[j] if col == 0 else draft_inst[j]
        tree_engage(pf, engaged, z)
        code = SLACK_CLOSED_BUFF if col == 0 else SLACK_CLOSED_DRAFT
        _delta(rec, n_ev, engaged, z, side[j])
    else:
        was = buff_inst[j] if side[j] > 0 else draft_inst[j]
        # a locked gear going slack leaves the rigid links (a locked stroke should not open its slack)
        relock = was >= 0 and ik[was, 0] == FRICTION_THEORETICAL and z[was, 0] == FT_LOCKED
        side[j] = 0
        code = SLACK_OPENED
        _delta(rec, n_ev, -1, z, 0)
    ev_t[n_ev], ev_j[n_ev], ev_code[n_ev] = te, j, code
    ev_v[n_ev, 0], ev_v[n_ev, 1], ev_v[n_ev, 2] = ev[1][j], ev[2][j], ev[3][j]
    return code, relock, sheared


@njit(cache=True)
def _cascade_takes(g, gmap, ik, slack_ok, reset_ok, buff_inst, draft_inst, ft_ok, z, rigid):
    """Some guard is positive, and every positive one is a reset the compiled loop takes in a cascade: a real
    friction gear's, a spring's or a tree's without a part that locks (``reset_ok``), the slack of a
    coupling (``slack_ok``) without a theoretical gear (whose locks need the rigid links anew), or, when
    ``ft_ok``, a locked theoretical gear's leaving its bounds (an unlock: the mode selection)."""
    any_pos = False
    for q in range(g.size):
        if g[q] <= 0:
            continue
        any_pos = True
        if q >= gmap.shape[0]:
            return False  # an external force's (a brake holds: the mode selection)
        inst = gmap[q, 0]
        if inst < 0:
            j = q // 2
            if not slack_ok[j]:
                return False
            for e in (buff_inst[j], draft_inst[j]):
                if e >= 0 and ik[e, 0] == FRICTION_THEORETICAL:
                    return False
        elif ik[inst, 0] == FRICTION_THEORETICAL:
            if not (ft_ok and z[inst, 0] == FT_LOCKED and rigid[ik[inst, 1]]):
                return False
        elif not reset_ok[inst]:
            return False
    return any_pos


NO_EXIT, SELECTED, NOT_HERE = 0, 1, 2  # unlock_selection: no locked gear leaves its bounds; chosen; the caller's


@njit(cache=True)
def unlock_selection(cand, fired, gmap, ik, ev, P, D):
    """The mode selection at an instant where locked theoretical gears leave their bounds (the fired
    element guards of rigid connections among ``cand``), as ``TrainSystem.select_links`` makes it for
    ``Integrator._select_modes``: over the groups of bodies joined by locked connections that hold the
    exits' bodies (``consists.constraints.rigid_group``, as ``TrainSystem._rigid_group``), the box LCP of
    ``consists.constraints`` for those locked connections (:func:`~drawbar.consists.constraints.link_selection`,
    the same compiled code). Returns ``(status, connections, their side, lo, hi)`` in chain order: ``NO_EXIT``,
    ``SELECTED``, or ``NOT_HERE`` where the Python loop's selection differs from this one (a braked body
    in a group is held or stands at zero speed: a ground link; or the active set cycles: its bounded least
    squares)."""
    front, rear, minv, br_body = P.front, P.rear, P.minv, P.br_body
    held = D.held
    rigid = ev[13]
    seeds = np.zeros(minv.size, dtype=np.bool_)
    for q in range(cand.size):
        if fired[q] and _is_exit(cand[q], gmap, ik, rigid):
            j = ik[gmap[cand[q], 0], 1]
            seeds[front[j]] = seeds[rear[j]] = True
    none_i, none_f = np.zeros(0, dtype=np.int64), np.zeros(0)
    if not seeds.any():
        return NO_EXIT, none_i, none_i, none_f, none_f
    scope = rigid_group(rigid, seeds, front, rear, minv)
    v = ev[0]  # (dy: its first half the speeds)
    for k in range(br_body.size):
        if scope[br_body[k]] and (held[k] or abs(v[br_body[k]]) <= V_EPS_MPS):
            return NOT_HERE, none_i, none_i, none_f, none_f
    conns = np.flatnonzero(rigid & scope[front] & scope[rear])
    kind, idx = chain_rows(front, rear, conns, none_i)
    a_free = free_accelerations(ev[5], np.where(rigid, 0.0, ev[1]), front, rear, minv)
    lo, hi = ev[14][idx], ev[15][idx]
    lam, side, acc, ok = link_selection(kind, idx, front, rear, minv, a_free, lo, hi, ev[1][idx], PROX, MAX_ITER)
    if not ok:
        return NOT_HERE, none_i, none_i, none_f, none_f
    return SELECTED, idx, side, lo, hi


@njit(cache=True)
def apply_unlocks(idx, sel_side, lo, hi, te, ev, gmap, ik, pf, tx, ty, z, side, buff_inst, draft_inst, tree_tmp,
                  ev_t, ev_j, ev_code, ev_v, n_ev, rec):
    """Put the selection of :func:`unlock_selection` into the gears, as ``TrainSystem.apply_selection``: each
    locked connection the selection moved to a bound (``sel_side``) is reset by its gear's guard that is
    positive at a force just past that bound (``1e-9 |bound| + 1e-6`` N), in guard order, each logged
    (:func:`_reset_guard`, with the forces at the instant). Returns ``(events logged so far, any reset, a
    reset without a transition)``."""
    nrel = 0
    flats = np.empty(idx.size, dtype=np.int64)
    gq = np.empty(2)
    for q in range(idx.size):
        if sel_side[q] == 0:
            continue
        j = idx[q]
        bound = hi[q] if sel_side[q] > 0 else lo[q]
        S_mod = bound + (1.0 if sel_side[q] > 0 else -1.0) * (1e-9 * abs(bound) + 1e-6)
        inst = buff_inst[j] if side[j] > 0 else draft_inst[j]
        # its guards at the force it carries there (a draft gear: the tension); the first positive fires
        locked_guards(pf, inst, 0, ev[8][inst], ev[11][inst] * S_mod, gq, 0)
        for col in range(2):
            if gq[col] > 0:
                flats[nrel] = ik[inst, 3] + col
                nrel += 1
                break
    flats = np.sort(flats[:nrel])
    for r in range(nrel):
        code, _, _ = _reset_guard(flats[r], te, ev, gmap, ik, pf, tx, ty, z, side, buff_inst, draft_inst, tree_tmp,
                                  ev_t, ev_j, ev_code, ev_v, n_ev, rec)
        n_ev += 1
        if code == 0:
            return n_ev, True, True
    return n_ev, nrel > 0, False


@njit(cache=True)
def brake_selection(cand, fired, te, ye, ev, P, D):
    """The mode selection at an instant where braked vehicles come to zero speed or held ones slip (the fired
    brake guards among ``cand``), as ``Integrator._select_modes`` makes it (``TrainSystem.select_links``,
    ``apply_selection``, ``PneumaticBrakes.set_static``) where no connection is locked: each such vehicle is
    a ground link of its own, at its brake force at rest (a stopping one's plus its slip margin), against its
    acceleration free of the link (``consists.constraints.select_modes_diagonal``, the same compiled code).
    Returns ``(status, brakes in the selection's order, held after, direction after, event code or 0)``:
    ``NO_EXIT`` without a fired brake guard, ``SELECTED``, or ``NOT_HERE`` where the Python loop's settle
    differs from this one (a locked connection anywhere, a brake pipe's valve, a vehicle with two brakes or a
    fixed one, a speed that jumped across zero, a stop that the selection leaves sliding on), before anything
    changes."""
    (n, m, ny, n_conn_g, ik, pf, tx, ty, front, rear, x0d, scale, off_c, has_buff, minv,
     ext_pos, res, br_body, br_par, br_mu, mu_x, mu_y, ra, rd, rT,
     gr, gr_off, gr_starts, gr_vals, cu, cu_off, cu_starts, cu_vals, gmap, buff_inst, draft_inst,
     tr_body, tr_par, tr_tab, db_body, db_tab, cx, cy,
     a_vol, a_jc, a_jp, a_vc, a_vp, a_tc, a_tp, a_dc, a_dp, a_lc, a_la, a_rt, br_air, q0) = fields(P)
    held, bdir = D.held, D.bdir
    nb = br_body.size
    none_i = np.zeros(0, dtype=np.int64)
    pick = np.zeros(nb, dtype=np.bool_)
    stop = np.zeros(nb, dtype=np.bool_)
    any_brake = False
    for q in range(cand.size):
        if not fired[q] or cand[q] < n_conn_g:
            continue
        any_brake = True
        b = cand[q] - n_conn_g
        if b >= nb:
            return NOT_HERE, none_i, none_i, none_i, none_i  # a valve or distributor of the brake pipe
        i = br_body[b]
        if minv[i] == 0.0:
            return NOT_HERE, none_i, none_i, none_i, none_i
        if not held[b]:
            if abs(ye[n + i]) > STOP_BAND_MPS:
                return NOT_HERE, none_i, none_i, none_i, none_i  # the speed jumped across zero: a reset there
            stop[b] = True
        pick[b] = True
    if not any_brake:
        return NO_EXIT, none_i, none_i, none_i, none_i
    for q in range(cand.size):  # a theoretical gear's event beside it may lock: the links then need the Python loop
        if fired[q] and cand[q] < n_conn_g and gmap[cand[q], 0] >= 0 and ik[gmap[cand[q], 0], 0] == FRICTION_THEORETICAL:
            return NOT_HERE, none_i, none_i, none_i, none_i
    if ev[13].any():
        return NOT_HERE, none_i, none_i, none_i, none_i  # a locked connection (groups: the box LCP over their links)
    count = np.zeros(n, dtype=np.int64)  # (a vehicle with two brakes: Python's selection is not diagonal there)
    for b in range(nb):
        count[br_body[b]] += 1
    for b in range(nb):
        if pick[b] and count[br_body[b]] > 1:
            return NOT_HERE, none_i, none_i, none_i, none_i
    ks = np.flatnonzero(pick)
    nk = ks.size
    cyl0 = q0 + a_vol.size + a_jc.shape[0]
    p_cyl = ye[cyl0:]
    l0 = br_par[:, 1]
    F = ev[5].copy()  # the sliding brake force becomes the link's force
    cap, ref, bodies = np.empty(nk), np.empty(nk), np.empty(nk, dtype=np.int64)
    reaction = ev[6]
    for r in range(nk):
        b = ks[r]
        i = br_body[b]
        c = brake_capacity(brake_level(b, te, l0, ra, rd, rT, br_air, p_cyl, a_dp), br_par[b, 0],
                           shoe_friction(b, br_mu, mu_x, mu_y, 0.0))
        F[i] += bdir[b] * c
        if stop[b]:  # a vehicle coming to rest holds up to its slip guard's margin, as a held one
            c = c + br_par[b, 2]
        cap[r] = c
        ref[r] = -reaction[i] if held[b] else bdir[b] * c
        bodies[r] = i
    a_free = free_accelerations(F, ev[1], front, rear, minv)
    order = np.argsort(bodies, kind="mergesort")
    idx = bodies[order]
    dg, bf = minv[idx], a_free[idx]
    lam, side = select_modes_diagonal(dg, bf, -cap[order], cap[order], ref[order])
    brakes = ks[order]
    held_after = np.zeros(nk, dtype=np.int64)
    dir_after = np.zeros(nk, dtype=np.int64)
    code = np.zeros(nk, dtype=np.int64)
    for r in range(nk):
        b = brakes[r]
        acc = bf[r] - dg[r] * lam[r]
        direction = int(np.sign(acc))
        if direction == 0:
            direction = side[r]
        hold = side[r] == 0
        d_new = 0 if hold else (direction if direction != 0 else 1)
        d0 = int(bdir[b])
        if stop[b] and not hold and d_new == d0:
            return NOT_HERE, none_i, none_i, none_i, none_i  # it slides on: reset one by one there
        held_after[r] = 1 if hold else 0
        dir_after[r] = d_new
        if hold and not held[b]:
            code[r] = BRAKE_HOLD
        elif not hold and (held[b] or d0 != d_new):
            code[r] = BRAKE_REVERSAL if stop[b] else BRAKE_SLIP  # (a stop that turns: its speed went through zero)
    return SELECTED, brakes, held_after, dir_after, code


@njit(cache=True)
def apply_brakes(brakes, held_after, dir_after, code, te, y, P, D, ev_t, ev_j, ev_code, ev_v, n_ev, rec):
    """Put the selection of :func:`brake_selection` into the brakes (``D``'s held and direction arrays, as
    ``PneumaticBrakes.set_static``) and log its events (a vehicle whose stop turns into a slide back stops at
    the instant: its speed in ``y`` set to zero, as ``Integrator._settle_modes`` does). Returns ``(events
    logged so far, the held set changed)``: then the caller rebuilds the links (:func:`_relinked`)."""
    n, br_body = P.n, P.br_body
    held, bdir = D.held, D.bdir
    changed = False
    for r in range(brakes.size):
        b = brakes[r]
        changed = changed or held[b] != (held_after[r] == 1)
        held[b] = held_after[r] == 1
        bdir[b] = dir_after[r]
        if code[r] == BRAKE_REVERSAL:
            y[n + br_body[b]] = 0.0
        if code[r] != 0:
            ev_t[n_ev], ev_j[n_ev], ev_code[n_ev] = te, b, code[r]
            ev_v[n_ev, 0], ev_v[n_ev, 1], ev_v[n_ev, 2] = 0.0, 0.0, 0.0
            _delta(rec, n_ev, -1, D.z, NO_SIDE)
            n_ev += 1
    return n_ev, changed


@njit(cache=True, error_model="numpy")
def advance(t, y, dy, out, h, t_stop, t_end, passes, pass_owner, max_step, max_steps, sc, rtol, event_tol, refine,
            kinks_whole, locate_once,
            gmap, slack_ok, buff_inst, draft_inst, n, P, D, A, B, C, E, PD, peak_c, t_c, peak_t, t_t, stroke,
            ev_t, ev_j, ev_code, ev_v, record, rec, ft_ok, lock_tol, reset_ok, cascade_passes, brakes_ok, hold_yields):
    """Steps of ``Integrator.run`` without returning to Python, while every event is a kink of a real
    friction gear (continuous force: ``friction_real`` reversals and returns onto a curve, bottoming),
    the slack of a coupling whose gears are real friction gears (``slack_ok``) closing or opening, or,
    when ``ft_ok`` (no body held or fixed, nothing frozen, every part that locks a theoretical gear of
    its own), a theoretical gear's reversal (it locks), bottoming or release from solid. After a lock
    the rigid links are rebuilt (:func:`relink`), the relative speeds across them removed
    (``consists.constraints.project_speeds``) and the train evaluated there, as ``Integrator._settle_modes`` does; a
    gear locking faster than ``lock_tol`` returns ``LOCK_SPEED`` (``h``: that stroke rate, the last
    value: the connection). A locked gear leaving its bounds (an unlock) is the mode selection over its
    locked group (:func:`unlock_selection`, :func:`apply_unlocks`), made here too unless a braked body of
    the group stands (a ground link) or the active set cycles: that step is handed over (or, after kinks
    kept inside it, the caller settles at the event, ``CASCADE``). It also takes the events of
    springs and of trees without a part that locks (``reset_ok``) and the slack of couplings of such gears;
    a shear-off returns ``CASCADE`` at once (the connection set changes). With ``brakes_ok``, braked vehicles'
    stops and slips where nothing is locked are the mode selection of :func:`brake_selection`, applied by
    :func:`apply_brakes` before the instant's other resets; with ``hold_yields`` (parts that may lock), the
    call returns (``YIELD``) after the held set changed.
    Each step: Dormand-Prince step and error control, flip peaks, peak tracking; at an event: location,
    the reset (:func:`_reset_guard`: the element's own compiled reset through ``buffers.tree.tree_reset``;
    the connection wrapper's side, the gear engaged from its initial state), one evaluation at the event,
    then the cascade there, pass by pass, while :func:`_cascade_takes` (``cascade_passes``: counted).

    ``passes``: the passive scheduled times before ``t_stop`` (``ExternalForce.schedule_is_passive``, of
    the external force ``pass_owner``), in order: a step ends exactly at each, which is then logged
    (``SCHEDULE_PASSED``) and evaluated afresh, as the Python loop's ``_scheduled`` does.

    ``record``: a recorder listens. Every sample the Python loop would send it (each step's end, an event's
    instant before and after its reset, the flips where a peak rose) is written into the rows of ``rec``,
    stamped with the number of events logged before it, and each event's change of mode into ``rec``
    (``_delta``), so that the caller replays both in order; the call yields before the rows run out.

    ``out``: the evaluation at ``(t, y)``. Returns ``(why, t, y, dy, evaluation at (t, y), h, events,
    steps, rejected, evaluations, y1, K, err, evaluation at y1, kinks kept inside steps, passes
    taken)``: ``why`` is ``STOP`` at ``t_stop`` (a
    step that ends at a scheduled input change before ``t_end`` is not tracked: the caller applies the
    change, settles and samples), ``YIELD`` after ``max_steps`` steps or with a full event buffer,
    ``HANDOVER`` when the step just taken (``y1, K, err``) has an event of another kind or a non-finite
    state (the caller goes on with it as with its own step), ``CASCADE`` when a guard is positive after
    a reset that the loop does not settle itself, or after a shear-off (the caller settles at ``t``, then
    samples), ``NO_TRANSITION`` (a guard fired that its mode
    has no transition for: a model error)."""
    ik, pf, tx, ty = P.ik, P.pf, P.tx, P.ty
    z, side = D.z, D.side
    track_side, off_c, off_t = D.side, P.off_c, D.off_t
    cap = ev_t.size
    rows_left = rec[0].size - side.size - 3  # (a step writes at most a row per connection and two more)
    n_ev = np.int64(0)  # (typed: a literal 0 would compile kinks_before once more)
    steps = 0
    rejected = 0
    n_eval = 0
    straddled = 0
    g = out[7]
    # the loop's own arrays: a step writes into the pair (ys, ws)[nxt], never into the state or the
    # evaluation it starts from (those of the caller stay untouched)
    ny = y.size
    K = np.zeros((7, ny))
    yi = np.empty(ny)
    stage, tmp = outputs(P), scratch(P)
    ws0, ws1 = outputs(P), outputs(P)
    # an event's two evaluations, at the crossing (before its resets) and after them: written anew at each
    # event, when the previous event's are no longer read (the caller's own evaluation is never written)
    at_event, after_event = outputs(P), outputs(P)
    ys0, ys1 = np.empty(ny), np.empty(ny)
    nxt = 0
    y1, err, out1 = y, 0.0, out
    why = YIELD
    tree_tmp = np.empty(4)  # (tree_reset's scratch)
    p = np.int64(0)  # passes taken
    n_conn_g = gmap.shape[0]
    nb = P.br_body.size
    yield_now = False
    while True:
        if t >= t_stop - 1e-12:
            why = STOP
            break
        if yield_now:  # a vehicle held or let go with parts that may lock: the caller decides their loop anew
            why = YIELD
            break
        if steps >= max_steps or n_ev + 8 > cap or (record and rec[7][0] > rows_left):
            why = YIELD
            break
        h = min(h, max_step, (passes[p] if p < passes.size else t_stop) - t)
        y1 = ys0 if nxt == 0 else ys1
        out1 = ws0 if nxt == 0 else ws1
        err = step_into(t, y, dy, h, sc, rtol, n, P, D, A, B, C, E, K, yi, y1, stage, out1, tmp)
        n_eval += 6
        finite = True
        for q in range(y1.size):
            if not np.isfinite(y1[q]):
                finite = False
                break
        if not finite:
            return HANDOVER, t, y, dy, out, h, n_ev, steps, rejected, n_eval, y1, K, err, out1, straddled, p
        if err > 1.0:
            rejected += 1
            h *= max(0.2, 0.9 * err ** -0.2)
            continue
        g1 = out1[7]
        nc = 0
        kinks = True
        for q in range(g.size):
            if g[q] <= 0 and g1[q] > 0:
                nc += 1
                if q >= n_conn_g:  # an external force's guard: a brake's stop or slip (brake_selection, which
                    # declines beside any locked connection: such a step goes to Python before it is located)
                    kinks = kinks and brakes_ok and q - n_conn_g < nb and not out[13].any()
                elif gmap[q, 0] < 0:  # the connection wrapper's (slack) guard
                    kinks = kinks and slack_ok[q // 2]
                elif ik[gmap[q, 0], 0] == FRICTION_THEORETICAL:  # its resets, its unlocks (the mode selection)
                    kinks = kinks and ft_ok
                elif ik[gmap[q, 0], 0] != FRICTION_REAL:  # a tree's or a spring's: where its reset is the loop's
                    kinks = kinks and reset_ok[gmap[q, 0]]
        if nc > 0 and not kinks:
            return HANDOVER, t, y, dy, out, h, n_ev, steps, rejected, n_eval, y1, K, err, out1, straddled, p
        grow = min(5.0, 0.9 * max(err, 1e-10) ** -0.2)
        kept = False
        if nc > 0:
            cand = np.empty(nc, dtype=np.int64)
            c = 0
            for q in range(g.size):
                if g[q] <= 0 and g1[q] > 0:
                    cand[c] = q
                    c += 1
            if kinks_whole:
                kept, on, ne, n_ev1 = kinks_before(t, y, K, h, g, out, cand, 1.0, y1, out1, WHOLE, event_tol, refine,
                                                   gmap, n, P, D, PD, tmp, peak_c, t_c, peak_t, t_t, stroke, ev_t, ev_j,
                                                   ev_code, ev_v, n_ev, record, rec)
                n_eval += ne
                if kept:
                    straddled += n_ev1 - n_ev
                    n_ev = n_ev1
                    t, y, dy, out, g = t + h, y1, on[0], on, on[7]
                    nxt = 1 - nxt  # y is now that buffer
                    steps += 1
                    h *= grow
        if nc > 0 and not kept:
            if n_ev + nc > cap:
                return HANDOVER, t, y, dy, out, h, n_ev, steps, rejected, n_eval, y1, K, err, out1, straddled, p
            mixed = False
            st, sel_idx, sel_side, sel_lo, sel_hi = NO_EXIT, np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), \
                np.zeros(0), np.zeros(0)
            bst, b_idx, b_held, b_dir, b_code = NO_EXIT, sel_idx, sel_idx, sel_idx, sel_idx
            located = False  # the earliest event is the one located among the other events
            if kinks_whole:  # kinks before the earliest other event: relabelled, the step ends at that event
                nj = 0
                jumps = np.empty(nc, dtype=np.int64)
                for q in range(nc):
                    if not _is_kink(cand[q], gmap, ik, pf, z):
                        jumps[nj] = cand[q]
                        nj += 1
                if 0 < nj < nc:
                    jumps = jumps[:nj].copy()
                    th, ye, oute, fired, ne = _locate(t, y, K, h, g, g1, jumps, event_tol / h, P, D, PD, tmp,
                                                       at_event)
                    n_eval += ne
                    # locked gears leaving their bounds there: a selection this loop makes, or hand the step over
                    # before anything changes (the Python loop makes the same choice)
                    st, sel_idx, sel_side, sel_lo, sel_hi = unlock_selection(jumps, fired, gmap, ik, oute, P, D)
                    bst, b_idx, b_held, b_dir, b_code = brake_selection(jumps, fired, t + th * h, ye, oute, P, D)
                    if st == NOT_HERE or bst == NOT_HERE or n_ev + nc + sel_idx.size > cap:  # (a brake: one of nc)
                        return HANDOVER, t, y, dy, out, h, n_ev, steps, rejected, n_eval, y1, K, err, out1, straddled, p
                    # no kink crossed before it (its guard positive there): it is the step's earliest event, as a
                    # location over all of them finds it (the Python loop makes the same test, Integrator.run)
                    located = locate_once
                    for q in range(nc):
                        if oute[7][cand[q]] > 0 and _is_kink(cand[q], gmap, ik, pf, z):
                            located = False
                            break
                    if not located:
                        mixed, on, ne, n_ev1 = kinks_before(t, y, K, h, g, out, cand, th, ye, oute, BEFORE_EVENT,
                                                            event_tol, refine, gmap, n, P, D, PD, tmp, peak_c, t_c,
                                                            peak_t, t_t, stroke, ev_t, ev_j, ev_code, ev_v, n_ev,
                                                            record, rec)
                        n_eval += ne
                    if located or mixed:  # the step ends at the event of the first location
                        cand = jumps
                        nc = nj
                    if mixed:
                        straddled += n_ev1 - n_ev
                        n_ev = n_ev1
                        oute = on
                        if st == SELECTED:  # in the new modes (NOT_HERE, rare: an active set that cycles, the
                            # caller settles at the event)
                            st, sel_idx, sel_side, sel_lo, sel_hi = unlock_selection(cand, fired, gmap, ik, oute, P, D)
                        if bst == SELECTED:  # (NOT_HERE: the forces the kinks changed turn a stop another way)
                            bst, b_idx, b_held, b_dir, b_code = brake_selection(cand, fired, t + th * h, ye, oute, P, D)
            if not mixed:
                if not located:
                    th, ye, oute, fired, ne = _locate(t, y, K, h, g, g1, cand, event_tol / h, P, D, PD, tmp,
                                                           at_event)
                    n_eval += ne
                    st, sel_idx, sel_side, sel_lo, sel_hi = unlock_selection(cand, fired, gmap, ik, oute, P, D)
                    bst, b_idx, b_held, b_dir, b_code = brake_selection(cand, fired, t + th * h, ye, oute, P, D)
                    if st == NOT_HERE or bst == NOT_HERE or n_ev + nc + sel_idx.size > cap:
                        return HANDOVER, t, y, dy, out, h, n_ev, steps, rejected, n_eval, y1, K, err, out1, straddled, p
                if refine:
                    raised = flip_peaks(y, K, h, out[1], out[3], out[13], oute[1], oute[3], oute[13], th, n, P, D, PD,
                                        peak_c, t_c, peak_t, t_t, stroke, t)
                    if record:
                        n_eval += flip_rows(raised, t, y, K, h, P, D, PD, tmp, rec, n_ev)
            te = t + th * h
            track_peaks(te, oute[1], oute[2], track_side, off_c, off_t, peak_c, t_c, peak_t, t_t, stroke)
            if record:
                _row(rec, te, ye, oute, n_ev)
            for q in range(nc):  # a lock needs zero stroke rate (Integrator._check_lock_entry)
                if cand[q] >= n_conn_g:
                    continue  # (a brake's guard)
                inst, col = gmap[cand[q], 0], gmap[cand[q], 1]
                if fired[q] and inst >= 0 and ik[inst, 0] == FRICTION_THEORETICAL:
                    j = _connection_of(cand[q], gmap, ik)
                    locks = col == 0 and (z[inst, 0] == FT_LOADING or z[inst, 0] == FT_UNLOADING)
                    if locks and abs(oute[3][j]) > lock_tol:
                        return (LOCK_SPEED, te, ye, dy, oute, oute[3][j], n_ev, steps, rejected, n_eval, y1, K, err,
                                out1, straddled, j)
            if st == NOT_HERE or bst == NOT_HERE:  # (after kinks kept in the step) the caller settles at the event
                t, y, out, dy, g = te, ye.copy(), oute, oute[0], oute[7]
                steps += 1
                h *= min(grow, 1.0)
                why = CASCADE
                break
            done = np.zeros(side.size, dtype=np.bool_)
            relock = False
            sheared = False  # a coupler left the load path: the connection set changes (handed over)
            yn = ye.copy()  # the state after the event (a vehicle that stops and turns: its speed zero)
            if st == SELECTED:  # the unlocks first, as Integrator._settle_modes applies the selection
                n_ev, relock, bad = apply_unlocks(sel_idx, sel_side, sel_lo, sel_hi, te, oute, gmap, ik, pf, tx, ty, z,
                                                  side, buff_inst, draft_inst, tree_tmp, ev_t, ev_j, ev_code, ev_v,
                                                  n_ev, rec)
                if bad:
                    return (NO_TRANSITION, te, ye, dy, oute, h, n_ev, steps, rejected, n_eval, y1, K, err, out1,
                            straddled, p)
            if bst == SELECTED:  # the braked vehicles' selection, as the unlocks before the other resets
                n_ev, held_changed = apply_brakes(b_idx, b_held, b_dir, b_code, te, yn, P, D, ev_t, ev_j, ev_code,
                                                  ev_v, n_ev, rec)
                relock = relock or held_changed  # (their ground links anew, below)
                if held_changed and hold_yields:
                    ft_ok = False  # (no lock with a vehicle held here; the caller's next call chooses)
                    yield_now = True
            for q in range(nc):
                if not fired[q] or cand[q] >= n_conn_g:  # (a brake's guard: the selection took it)
                    continue
                if st == SELECTED and _is_exit(cand[q], gmap, ik, oute[13]):
                    continue  # a link exit: the selection took it
                j = _connection_of(cand[q], gmap, ik)
                if done[j]:
                    continue  # one reset per connection per pass (Integrator._settle_modes), the cascade sees the rest
                done[j] = True
                code, rl, sh = _reset_guard(cand[q], te, oute, gmap, ik, pf, tx, ty, z, side, buff_inst, draft_inst,
                                            tree_tmp, ev_t, ev_j, ev_code, ev_v, n_ev, rec)
                relock, sheared = relock or rl, sheared or sh
                n_ev += 1
                if code == 0:
                    return (NO_TRANSITION, te, ye, dy, oute, h, n_ev, steps, rejected, n_eval, y1, K, err, out1,
                            straddled, p)
            t, y = te, yn
            if relock:  # the rigid links anew, and the speeds across them made equal
                D, ok = _relinked(y, n, P, D)
                if not ok:
                    return (NO_TRANSITION, te, ye, dy, oute, h, n_ev, steps, rejected, n_eval, y1, K, err, out1,
                            straddled, p)
            evaluate_into(t, y, P, D, after_event, tmp)  # (the evaluation it replaces, at the step's start, is done)
            out = after_event
            n_eval += 1
            g = out[7]
            steps += 1
            h *= min(grow, 1.0)  # the error estimate was of a step that ran past the event in the old mode
            # the cascade at this instant, pass by pass as Integrator._settle_modes, while every positive guard is
            # one it resets in a cascade (no lock, no mode selection) and the events fit
            passes_left = MAX_CASCADE
            while (not sheared and passes_left > 0 and n_ev + g.size <= cap
                   and _cascade_takes(g, gmap, ik, slack_ok, reset_ok, buff_inst, draft_inst, ft_ok, z, out[13])):
                pos = np.flatnonzero(g > 0)
                st, sel_idx, sel_side, sel_lo, sel_hi = unlock_selection(pos, np.ones(pos.size, dtype=np.bool_), gmap,
                                                                          ik, out, P, D)
                if st == NOT_HERE or n_ev + g.size + sel_idx.size > cap:
                    break  # (nothing changed in this pass: the caller settles)
                done[:] = False
                relock = False
                if st == SELECTED:  # the unlocks first, then the other resets of the pass
                    n_ev, relock, bad = apply_unlocks(sel_idx, sel_side, sel_lo, sel_hi, t, out, gmap, ik, pf, tx, ty,
                                                      z, side, buff_inst, draft_inst, tree_tmp, ev_t, ev_j, ev_code,
                                                      ev_v, n_ev, rec)
                    if bad:
                        return (NO_TRANSITION, t, y, dy, out, h, n_ev, steps, rejected, n_eval, y1, K, err, out1,
                                straddled, p)
                for q in range(g.size):
                    if g[q] <= 0:
                        continue
                    if st == SELECTED and _is_exit(q, gmap, ik, out[13]):
                        continue  # a link exit: the selection took it
                    j = _connection_of(q, gmap, ik)
                    if done[j]:
                        continue
                    done[j] = True
                    code, rl, sh = _reset_guard(q, t, out, gmap, ik, pf, tx, ty, z, side, buff_inst, draft_inst,
                                                tree_tmp, ev_t, ev_j, ev_code, ev_v, n_ev, rec)
                    sheared = sheared or sh
                    n_ev += 1
                    if code == 0:
                        return (NO_TRANSITION, t, y, dy, out, h, n_ev, steps, rejected, n_eval, y1, K, err, out1,
                                straddled, p)
                if relock:  # (as after the event's resets)
                    D, ok = _relinked(y, n, P, D)
                    if not ok:
                        return (NO_TRANSITION, t, y, dy, out, h, n_ev, steps, rejected, n_eval, y1, K, err, out1,
                                straddled, p)
                out = _evaluate(t, y, P, D, tmp)
                n_eval += 1
                g = out[7]
                passes_left -= 1
                cascade_passes[0] += 1
            if sheared or _any_positive(g):  # (the caller applies a shear-off to the connection, then settles)
                why = CASCADE
                break
            dy = out[0]
        elif nc == 0:
            if refine:
                raised = flip_peaks(y, K, h, out[1], out[3], out[13], out1[1], out1[3], out1[13], 1.0, n, P, D, PD,
                                    peak_c, t_c, peak_t, t_t, stroke, t)
                if record:
                    n_eval += flip_rows(raised, t, y, K, h, P, D, PD, tmp, rec, n_ev)
            t, y, dy, out, g = t + h, y1, out1[0], out1, g1  # (not K[6]: K is rewritten by the next step)
            nxt = 1 - nxt
            steps += 1
            h *= grow
        if abs(t - t_stop) < 1e-12 and t_stop < t_end:
            why = STOP  # a scheduled input changes here: the caller applies it, settles and samples
            break
        if p < passes.size and abs(t - passes[p]) < 1e-12:  # a passive one: logged, then settled as there
            if n_ev >= cap:
                why = STOP  # no room to log it: the caller applies it as any scheduled change
                break
            t = passes[p]
            ev_t[n_ev], ev_j[n_ev], ev_code[n_ev] = t, pass_owner[p], SCHEDULE_PASSED
            ev_v[n_ev, 0], ev_v[n_ev, 1], ev_v[n_ev, 2] = 0.0, 0.0, 0.0
            _delta(rec, n_ev, -1, z, NO_SIDE)
            n_ev += 1
            p += 1
            while p < passes.size and passes[p] <= t + 1e-12:
                p += 1  # times closer than that are one (the Python loop's next stop is past t + 1e-12)
            out = _evaluate(t, y, P, D, tmp)
            n_eval += 1
            g = out[7]
            dy = out[0]
            if _any_positive(g):
                why = CASCADE
                break
        track_peaks(t, out[1], out[2], track_side, off_c, off_t, peak_c, t_c, peak_t, t_t, stroke)
        if record:
            _row(rec, t, y, out, n_ev)
    return why, t, y, dy, out, h, n_ev, steps, rejected, n_eval, y1, K, err, out1, straddled, p
