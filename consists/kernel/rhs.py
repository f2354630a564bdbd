"""Compiled right-hand side of the train: connection forces and guards, external forces, held bodies.

Mirrors :meth:`consists.system.TrainSystem.evaluate` and :meth:`~consists.system.TrainSystem.guards`
for the lowered families (see :mod:`consists.kernel.lower` for the array layout). Locked connections
and bodies held by their brakes are constraints, solved with the banded Cholesky factor of
``T_R M^-1 T_R^T`` (rows in chain order) that :mod:`consists.constraints` computes when the locked set
changes (at events only); locked connections that close a cycle through the ground carry their frozen
force.
"""
from __future__ import annotations

import numpy as np
from numba import njit

# the external forces' one implementation, in their own files (consists/forces/)
from drawbar.consists.constraints import band_solve
from drawbar.consists.forces.brake_pipe import air_guards, air_rates
from drawbar.consists.forces.common import schedule_value
from drawbar.consists.forces.curvature import curve_resistance
from drawbar.consists.forces.dynamic_brake import dynamic_brake_force
from drawbar.consists.forces.grade import grade_force
from drawbar.consists.forces.pneumatic import (brake_capacity, brake_force, brake_guard, brake_level,
                                               shoe_friction)
from drawbar.consists.forces.resistance import running_resistance
from drawbar.consists.forces.traction import tractive_effort

from drawbar.buffers.tree import tree_bounds, tree_force, tree_force_guards, tree_guards, tree_rest, tree_rigid

from .params import fields, state_fields
from .elements import (FRICTION_REAL, FRICTION_THEORETICAL, FT_LOCKED, NEVER, SPRING, TREE, friction_real,
                       friction_theoretical, friction_theoretical_bounds, spring)

OPEN = 0
# typed constants for arguments, not literals: a literal 0 or False compiles the callee once more
AT_START = np.int64(0)  # guards written from the start of a scratch buffer
INACTIVE = np.bool_(False)


@njit(cache=True, inline="always")
def _instance(kind, i, u, w, z, pf, ik, tx, ty, g, go, active, scratch):
    """Force of instance ``i`` (clamped at 0, as the connection wrapper clamps it) and its guards into
    ``g[go:]`` (those of a locked gear are completed after the constraint solve)."""
    if kind == TREE:
        f = max(tree_force(pf, i, z, u, w, tx, ty, scratch), 0.0)
        tree_guards(pf, i, z, u, w, f, g, go, ik[i, 4], active, tx, ty, scratch)
        return f
    if kind == FRICTION_REAL:
        return max(friction_real(pf, i, 0, z, 0, u, w, tx, ty, g, go, active), 0.0)
    if kind == SPRING:
        return max(spring(pf, i, 0, z, 0, u, w, g, go, active), 0.0)
    return max(friction_theoretical(pf, i, 0, z, 0, u, w, g, go, active), 0.0)


@njit(cache=True, inline="always")
def _is_rigid(kind, i, ik, pf, z):
    """Instance ``i`` is in a rigid mode now: a locked theoretical gear, or a tree with a part that can lock
    (``ik[i, 5]``) and is rigid as a whole."""
    if kind == FRICTION_THEORETICAL:
        return z[i, 0] == FT_LOCKED
    return kind == TREE and ik[i, 5] != 0 and tree_rigid(pf, i, z)


@njit(cache=True, inline="always")
def _rest(i, ik, pf, z):
    """Rest stroke of instance ``i`` (0 when absent or for a family without a permanent set)."""
    if i < 0 or ik[i, 0] != TREE:
        return 0.0
    return tree_rest(pf, i, z)


@njit(cache=True, inline="always")
def _slack_guards(s, d, u, rest_b, rest_d, rest_act, has_buff, has_draft, off_c, off_t, scale):
    """The connection wrapper's two guards: slack closing on the buff and draft sides while open, slack
    opening (the engaged element back at its rest stroke) while engaged."""
    if s == OPEN:
        return (d - off_c - scale * rest_b if has_buff else NEVER,
                -d - off_t - scale * rest_d if has_draft else NEVER)
    return rest_act - u, NEVER


@njit(cache=True, inline="always")
def _sizes(P):
    """``(n, m, ny, q0, n_inst, n_guards, n_brakes, n_air_volumes)`` of a lowered train."""
    return (P.n, P.m, P.ny, P.q0, P.ik.shape[0], P.n_conn_guards + P.br_body.size + P.a_tc.size + P.a_dc.size,
            P.br_body.size, P.a_vol.size)


@njit(cache=True)
def outputs(P):
    """The arrays one evaluation writes (``(dy, S, d, dd, a, F_ext, reaction, g, u, w, f, sgn, active, rigid, lo,
    hi)``, the last three per connection, the five before per element instance), allocated."""
    return outputs_or_none(P, True)


@njit(cache=True)
def outputs_or_none(P, full):
    """:func:`outputs`, or (``full`` False) arrays of the same types and length 0: a placeholder that costs
    next to nothing where an evaluation may not be needed."""
    n, m, ny, q0, ni, ng, nb, na = _sizes(P)
    k = 1 if full else 0
    n, m, ny, ni, ng = k * n, k * m, k * ny, k * ni, k * ng
    return (np.empty(ny), np.empty(m), np.empty(m), np.empty(m), np.empty(n), np.empty(n), np.empty(n), np.empty(ng),
            np.empty(ni), np.empty(ni), np.empty(ni), np.empty(ni, dtype=np.int64), np.empty(ni, dtype=np.bool_),
            np.empty(m, dtype=np.bool_), np.empty(m), np.empty(m))


@njit(cache=True)
def scratch(P):
    """The scratch arrays of one evaluation (any number of evaluations in turn may share them)."""
    return scratch_or_none(P, True)


@njit(cache=True)
def scratch_or_none(P, full):
    """:func:`scratch`, or (``full`` False) arrays of the same types and length 0 (:func:`outputs_or_none`)."""
    n, m, ny, q0, ni, ng, nb, na = _sizes(P)
    if not full:
        n = m = ny = q0 = na = nb = 0
    return (np.empty(4), np.empty(m), np.empty(m), np.empty(m), np.empty(m), np.empty(q0 - 2 * n - m),
            np.empty(ny - q0), np.empty(na), np.empty(nb), np.empty(n + m))


@njit(cache=True, error_model="numpy", _nrt=False)
def evaluate_into(t, y, P, D, out, tmp):
    """One evaluation into ``out`` (from :func:`outputs`) with the scratch ``tmp`` (from :func:`scratch`):
    allocates nothing. The wrapper of a call from Python is ``CompiledSystem.evaluate``.

    Compiled without numba's reference counting (``_nrt=False``, numba's flag for a function that allocates
    nothing): with it, every array taken out of the argument tuples and passed into the models' inlined code
    was counted up and down, about half of the evaluation's time (PB1: 15.1 -> 7.6 us). So no array is made
    here, and arrays are copied element by element (a slice assignment needs the runtime)."""
    (n, m, ny, n_conn_guards, ik, pf, tx, ty, front, rear, x0d, scale, off_c, has_buff, minv,
     ext_pos, res, br_body, br_par, br_mu, mu_x, mu_y, ra, rd, rT,
     gr, gr_off, gr_starts, gr_vals, cu, cu_off, cu_starts, cu_vals, gmap, buff_inst, draft_inst,
     tr_body, tr_par, tr_tab, db_body, db_tab, cx, cy,
     a_vol, a_jc, a_jp, a_vc, a_vp, a_tc, a_tp, a_dc, a_dp, a_lc, a_la, a_rt, br_air, q0) = fields(P)
    z, side, off_t, has_draft, held, bdir, rk, ri, cb, fz_j, fz_f, tr_seg, db_seg, a_vseg, a_vmode, a_vent, a_dist = \
        state_fields(D)
    dy, S, d, dd, a, Fext, reaction, g, iu, iw, fi, sg, act, rigid, lo, hi = out
    scratch, u_act, rest_act, rest_b, rest_d, Pext, dqa, dpdt, cap0, lam_all = tmp
    ni = ik.shape[0]
    x = y[:n]
    v = y[n:2 * n]
    for j in range(m):
        d[j] = (x[rear[j]] - x[front[j]]) - x0d[j]
        dd[j] = v[rear[j]] - v[front[j]]
    S[:] = 0.0
    nb = br_body.size
    g[:] = NEVER
    iu[:] = 0.0
    iw[:] = 0.0
    fi[:] = 0.0
    sg[:] = 0
    act[:] = False
    u_act[:] = 0.0
    rest_act[:] = 0.0
    rest_b[:] = 0.0
    rest_d[:] = 0.0
    rigid[:] = False
    lo[:] = -np.inf
    hi[:] = np.inf
    for i in range(ni):
        j = ik[i, 1]
        role = ik[i, 2]
        s = side[j]
        a_ = s != OPEN and (role == 0 or role == s)
        off = off_c[j] if s > 0 else -off_t[j]
        kind = ik[i, 0]
        rest = tree_rest(pf, i, z) if kind == TREE else 0.0
        if a_:
            u = s / scale[j] * (d[j] - off)
            w = s / scale[j] * dd[j]
            rest_act[j] = rest
        else:
            u = rest
            w = 0.0
        if role >= 0:
            rest_b[j] = rest
        if role <= 0:
            rest_d[j] = rest
        # _instance and _rest written out: calling them here makes this loop about 2x slower (measured,
        # PB1: 11 -> 23 us per evaluation)
        if kind == TREE and not a_:  # disengaged: no force, no guards (g is NEVER); a series' split at its rest
            f = 0.0              # stroke alone cost 6 us (the en15227_s3 obstacle before contact)
        elif kind == TREE and ik[i, 5] == 0 and ik[i, 6] != 0:  # never rigid, rate independent: its guards now
            f = tree_force_guards(pf, i, z, u, w, g, ik[i, 3], ik[i, 4], a_, tx, ty, scratch)
        elif kind == TREE:  # (its guards after the constraint solve, below: a rigid tree's need its force)
            f = max(tree_force(pf, i, z, u, w, tx, ty, scratch), 0.0)
        elif kind == FRICTION_REAL:
            f = max(friction_real(pf, i, 0, z, 0, u, w, tx, ty, g, ik[i, 3], a_), 0.0)
        elif kind == SPRING:
            f = max(spring(pf, i, 0, z, 0, u, w, g, ik[i, 3], a_), 0.0)
        else:
            f = max(friction_theoretical(pf, i, 0, z, 0, u, w, g, ik[i, 3], a_), 0.0)
        if a_ and _is_rigid(kind, i, ik, pf, z):
            if kind == TREE:
                blo, bhi = tree_bounds(pf, i, z, u, tx, ty, scratch)
            else:
                blo, bhi = friction_theoretical_bounds(pf, i, 0, u)
            rigid[j] = True
            lo[j] = blo if s > 0 else -bhi
            hi[j] = bhi if s > 0 else -blo
        iu[i], iw[i], fi[i], sg[i], act[i] = u, w, f, s, a_
        if a_:
            u_act[j] = u
            if not rigid[j]:
                S[j] = s * f
    for j in range(m):
        g[2 * j], g[2 * j + 1] = _slack_guards(side[j], d[j], u_act[j], rest_b[j], rest_d[j], rest_act[j], has_buff[j],
                                               has_draft[j], off_c[j], off_t[j], scale[j])
    # external forces, each with its power for the energy account
    Pext[:] = 0.0
    nq = ny - q0
    if nq > 0:  # the pneumatic brake pipe's air (consists/forces/brake_pipe.py, the one implementation)
        air_rates(t, y[q0:], a_vol, a_jc, a_jp, a_vc, a_vp, a_tc, a_tp, a_dc, a_dp, a_lc, a_la, a_rt,
                  a_vseg, a_vmode, a_vent, a_dist, dqa, dpdt)
        air_guards(y[q0:], a_vol, a_jc.shape[0], a_tc, a_tp, a_dc, a_dp, a_rt, a_vent, a_dist, g, n_conn_guards + nb)
    cyl0 = q0 + a_vol.size + a_jc.shape[0]
    for i in range(n):
        fb = 0.0
        if ext_pos[0] >= 0:  # running resistance (consists/forces/resistance.py)
            f = running_resistance(res[i, 0], res[i, 1], res[i, 2], v[i])
            Pext[ext_pos[0]] += f * v[i]
            fb += f
        if ext_pos[2] >= 0:  # grade (consists/forces/grade.py)
            f = grade_force(gr[i, 0], gr[i, 1], gr_off + x[i], gr_starts, gr_vals)
            Pext[ext_pos[2]] += f * v[i]
            fb += f
        if ext_pos[3] >= 0:  # curve resistance (consists/forces/curvature.py)
            f = curve_resistance(cu[i, 0], cu[i, 1], cu_off + x[i], cu_starts, cu_vals, v[i])
            Pext[ext_pos[3]] += f * v[i]
            fb += f
        Fext[i] = fb
    cap0[:] = 0.0
    l0 = br_par[:, 1]
    p_cyl = y[cyl0:]  # the brake cylinders' pressures (none without a pneumatic pipe)
    for b in range(nb):  # pneumatic brakes (consists/forces/pneumatic.py)
        i = br_body[b]
        lv = brake_level(b, t, l0, ra, rd, rT, br_air, p_cyl, a_dp)
        cap0[b] = brake_capacity(lv, br_par[b, 0], br_par[b, 3])
        if not held[b]:
            f = brake_force(bdir[b], brake_capacity(lv, br_par[b, 0], shoe_friction(b, br_mu, mu_x, mu_y, abs(v[i]))))
            Fext[i] += f
            Pext[ext_pos[1]] += f * v[i]
    for q in range(tr_body.size):  # traction (consists/forces/traction.py)
        i = tr_body[q]
        c = schedule_value(tr_seg[q, 0], tr_seg[q, 1], tr_seg[q, 2], t)
        f = tractive_effort(c, abs(v[i]), tr_par[q, 0], tr_par[q, 1], cx, cy, tr_tab[q, 0], tr_tab[q, 1])
        Fext[i] += f
        Pext[ext_pos[4]] += f * v[i]
    for q in range(db_body.size):  # dynamic brake (consists/forces/dynamic_brake.py)
        i = db_body[q]
        c = schedule_value(db_seg[q, 0], db_seg[q, 1], db_seg[q, 2], t)
        f = dynamic_brake_force(c, v[i], cx, cy, db_tab[q, 0], db_tab[q, 1])
        Fext[i] += f
        Pext[ext_pos[5]] += f * v[i]
    for q in range(fz_j.size):  # locked connections closing a cycle through the ground: frozen force
        S[fz_j[q]] = fz_f[q]
    for i in range(n):
        a[i] = Fext[i]
    for j in range(m):
        a[front[j]] += S[j]
        a[rear[j]] -= S[j]
    for i in range(n):
        a[i] *= minv[i]
    reaction[:] = 0.0
    nc = rk.size
    if nc > 0:  # rigid links in chain order, banded Cholesky factor (consists/constraints.py): O(N)
        lam = lam_all[:nc]
        for q in range(nc):
            i = ri[q]
            lam[q] = a[rear[i]] - a[front[i]] if rk[q] == 0 else a[i]
        band_solve(cb, lam)
        for q in range(nc):
            i = ri[q]
            if rk[q] == 0:
                S[i] = lam[q]
                a[front[i]] += minv[front[i]] * lam[q]
                a[rear[i]] -= minv[rear[i]] * lam[q]
            else:
                reaction[i] = -lam[q]
                a[i] -= minv[i] * lam[q]
        for q in range(nc):
            if rk[q] == 1:
                a[ri[q]] = 0.0
    # the trees' guards (one call site: LLVM then inlines it, about 10 % of PB2's evaluation), and the
    # guards of locked gears: their constraint force against their bounds
    for i in range(ni):
        j = ik[i, 1]
        locked = act[i] and rigid[j]
        if ik[i, 0] == TREE and (ik[i, 5] != 0 or ik[i, 6] == 0):  # (the others' with their force, above)
            tree_guards(pf, i, z, iu[i], iw[i], sg[i] * S[j] if locked else fi[i], g, ik[i, 3], ik[i, 4], act[i], tx, ty,
                        scratch)
        elif locked:
            fm = sg[i] * S[j]
            blo, bhi = friction_theoretical_bounds(pf, i, 0, iu[i])
            g[ik[i, 3]] = fm - bhi
            g[ik[i, 3] + 1] = blo - fm
    for b in range(nb):  # the brakes' slip and stop guards (consists/forces/pneumatic.py)
        i = br_body[b]
        g[n_conn_guards + b] = brake_guard(held[b], reaction[i], cap0[b], br_par[b, 2], v[i], bdir[b])
    for i in range(n):
        dy[i] = v[i]
        dy[n + i] = a[i]
    for j in range(m):
        dy[2 * n + j] = S[j] * dd[j]
    for q in range(q0 - 2 * n - m):
        dy[2 * n + m + q] = Pext[q]
    for q in range(nq):
        dy[q0 + q] = dqa[q]


@njit(cache=True)
def evaluate_from_python(t, y, P, D, out, tmp):
    """:func:`evaluate_into` for a caller in Python: a function compiled without the runtime is never called
    from Python with the train's constants (:mod:`consists.kernel.params`)."""
    evaluate_into(t, y, P, D, out, tmp)


@njit(cache=True, _nrt=False)
def guard_values(y, cand, P, D, out, scratch, gbuf):
    """The guards ``cand`` only, from the state alone, into ``out``: True, or False when one of them needs
    the whole train (a held brake's reaction, a locked gear's constraint force). Same arithmetic as
    :func:`evaluate_into`, so the values are those the full evaluation would give (``scratch``: 4 floats,
    ``gbuf``: 64). Allocates nothing, without reference counting (as :func:`evaluate_into`)."""
    (n, m, ny, n_conn_guards, ik, pf, tx, ty, front, rear, x0d, scale, off_c, has_buff, minv,
     ext_pos, res, br_body, br_par, br_mu, mu_x, mu_y, ra, rd, rT,
     gr, gr_off, gr_starts, gr_vals, cu, cu_off, cu_starts, cu_vals, gmap, buff_inst, draft_inst,
     tr_body, tr_par, tr_tab, db_body, db_tab, cx, cy,
     a_vol, a_jc, a_jp, a_vc, a_vp, a_tc, a_tp, a_dc, a_dp, a_lc, a_la, a_rt, br_air, q0) = fields(P)
    z, side, off_t, has_draft, held, bdir, rk, ri, cb, fz_j, fz_f, tr_seg, db_seg, a_vseg, a_vmode, a_vent, a_dist = \
        state_fields(D)
    for q in range(cand.size):
        flat = cand[q]
        if flat >= n_conn_guards:  # a brake: sliding -v dir is local, held needs the reaction
            b = flat - n_conn_guards
            if b >= br_body.size or held[b]:  # (a brake pipe's valve: from the full evaluation)
                return False
            out[q] = brake_guard(False, 0.0, 0.0, 0.0, y[n + br_body[b]], bdir[b])
            continue
        i, c = gmap[flat, 0], gmap[flat, 1]
        j = ik[i, 1] if i >= 0 else flat // 2
        d = (y[rear[j]] - y[front[j]]) - x0d[j]
        s = side[j]
        if i < 0:  # the wrapper's slack guards
            u = rest_act = 0.0
            if s != OPEN:
                u = s / scale[j] * (d - (off_c[j] if s > 0 else -off_t[j]))
                rest_act = _rest(buff_inst[j] if s > 0 else draft_inst[j], ik, pf, z)
            gw = _slack_guards(s, d, u, _rest(buff_inst[j], ik, pf, z), _rest(draft_inst[j], ik, pf, z), rest_act,
                               has_buff[j], has_draft[j], off_c[j], off_t[j], scale[j])
            out[q] = gw[c]
            continue
        role = ik[i, 2]
        a_ = s != OPEN and (role == 0 or role == s)
        if not a_:
            out[q] = NEVER
            continue
        kind = ik[i, 0]
        if _is_rigid(kind, i, ik, pf, z):
            return False
        off = off_c[j] if s > 0 else -off_t[j]
        u = s / scale[j] * (d - off)
        w = s / scale[j] * (y[n + rear[j]] - y[n + front[j]])
        _instance(kind, i, u, w, z, pf, ik, tx, ty, gbuf, AT_START, a_, scratch)
        out[q] = gbuf[c]
    return True


@njit(cache=True, _nrt=False)
def connection_force(j, x_f, x_r, v_f, v_r, P, D, scratch, gbuf):
    """Force ``S``, stroke ``d`` and the engaged element's own stroke ``u`` (0 while open) of compliant
    connection ``j`` from the positions and speeds of its two bodies alone: the same arithmetic as
    :func:`evaluate_into` for it (a locked or frozen connection needs the whole train, which callers
    exclude). Allocates nothing, without reference counting (as :func:`evaluate_into`)."""
    (n, m, ny, n_conn_guards, ik, pf, tx, ty, front, rear, x0d, scale, off_c, has_buff, minv,
     ext_pos, res, br_body, br_par, br_mu, mu_x, mu_y, ra, rd, rT,
     gr, gr_off, gr_starts, gr_vals, cu, cu_off, cu_starts, cu_vals, gmap, buff_inst, draft_inst,
     tr_body, tr_par, tr_tab, db_body, db_tab, cx, cy,
     a_vol, a_jc, a_jp, a_vc, a_vp, a_tc, a_tp, a_dc, a_dp, a_lc, a_la, a_rt, br_air, q0) = fields(P)
    z, side, off_t = D.z, D.side, D.off_t
    d = (x_r - x_f) - x0d[j]
    s = side[j]
    if s == OPEN:
        return 0.0, d, 0.0
    i = buff_inst[j] if s > 0 else draft_inst[j]
    off = off_c[j] if s > 0 else -off_t[j]
    u = s / scale[j] * (d - off)
    if i < 0:
        return 0.0, d, u
    w = s / scale[j] * (v_r - v_f)
    return s * _instance(ik[i, 0], i, u, w, z, pf, ik, tx, ty, gbuf, AT_START, INACTIVE, scratch), d, u

