"""Compiled twins of the crash elements (``crash/``): coupler stack, crumple zone, anticlimber, parallel
load paths, with springs as parts.

A composite instance is a small tree of parts, encoded by :mod:`consists.kernel.lower` as a parameter
block in its row of ``pf`` (a kind code first, then the part's numbers and, for a composite, the offsets
of its parts' blocks), a column range of its ``z`` row laid out exactly as the reference composite lays
out its state, and a range of its guards. Depth is fixed (parallel -> anticlimber -> leaf), so every
function below is plain and non-recursive. Only compliant parts are lowered: a tree with a part that
can lock (deformation tube, shear-off, theoretical friction gear) runs on the reference path.

Block layouts (offsets from the block start ``o``):

* spring (2): see :func:`consists.kernel.elements.spring`;
* coupler stack (10): ``cg, cgs, fgb, ct, cts, fp, smax, fs, has_gear, x(fp)``, then the inverse law's
  knots ``fa, fb, xa, xb, s0, s1, s2`` for the tube intact and exhausted (``crash/coupler_stack.py``);
* crumple zone (11): envelope table start and length, ``s1, s_end, ku, kus`` (``crash/crumple_zone.py``);
* screw coupling (15): its table start and length, the breaking load (``buffers/screw_coupling.py``);
* rubber (16): curve form (0 polynomial, 1 power, 2 table), ``T, k_solid, psi, v_t, lambda``, power law
  ``F_ref, u_ref, n``, table start and length, polynomial degree and coefficients (``buffers/rubber.py``);
* hydraulic (17): ``T, k_solid, F0, k, gas, L, n, q, u_pre``, orifice-area table start, length and last
  stroke (``buffers/hydraulic.py``);
* side-buffer pair (14): ``n_parallel``, then one buffer's block (``buffers/side_buffers.py``);
* empty slot (0);
* anticlimber (12): ``gap``, the structure's guard count, the structure's block (``crash/anticlimber.py``);
* parallel (13): number of paths, per path ``(block offset, z offset, guard offset)``, then the blocks
  (``crash/parallel.py``).
"""
from __future__ import annotations

from numba import njit

from .elements import NEVER, SPRING, spring, table

EMPTY, COUPLER_STACK, CRUMPLE_ZONE, ANTICLIMBER, PARALLEL, SIDE_BUFFERS, SCREW_COUPLING, RUBBER = 0, 10, 11, 12, 13, 14, 15, 16
HYDRAULIC = 17
BIG = 1e6  # buffers.composite.BIG
CS_ELASTIC, CS_CRUSHING, CS_EXHAUSTED, CS_SHEARED = 0, 1, 2, 3
CS_EPS = 1e-10  # crash.coupler_stack._EPS
CS_CAP = 1e12  # crash.coupler_stack._CAP
CZ_RAMP, CZ_CRUSH, CZ_SURVIVAL, CZ_UNLOAD = 0, 1, 2, 3
CZ_EPS = 1e-12  # crash.crumple_zone._EPS
AC_OPEN, AC_CONTACT = 0, 1


# --- coupler stack -----------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _stack_force(pf, i, o, z, zo, u):
    m = z[i, zo]
    if m == CS_CRUSHING:
        return pf[i, o + 6]
    if m == CS_SHEARED:
        return 0.0
    xe = max(u - z[i, zo + 1], 0.0)
    k = o + 18 if m == CS_EXHAUSTED else o + 11
    fa, fb, xa, xb, s0, s1, s2 = pf[i, k], pf[i, k + 1], pf[i, k + 2], pf[i, k + 3], pf[i, k + 4], pf[i, k + 5], pf[i, k + 6]
    if xe <= xa:
        return xe * s0
    if xe <= xb:
        return fa + (xe - xa) * s1
    return fb + (xe - xb) * s2


@njit(cache=True, inline="always")
def _stack_guards(pf, i, o, z, zo, u, w, f, g, go):
    m = z[i, zo]
    fgb, fp, smax, fs, has_gear, x_fp = pf[i, o + 3], pf[i, o + 6], pf[i, o + 7], pf[i, o + 8], pf[i, o + 9], pf[i, o + 10]
    g0 = g1 = g2 = g3 = NEVER
    if m == CS_ELASTIC:
        g0 = f - fp * (1 + CS_EPS)
    elif m == CS_CRUSHING:
        g0 = -w
        g1 = (u - x_fp) - smax
    elif m == CS_EXHAUSTED:
        g0 = f - fs
    if has_gear > 0 and m != CS_SHEARED and fgb < CS_CAP:
        g2 = fgb * (1 - CS_EPS) - f if z[i, zo + 2] > 0 else f - fgb * (1 + CS_EPS)
    if z[i, zo + 4] > 0:
        g3 = 1.0
    g[go], g[go + 1], g[go + 2], g[go + 3] = g0, g1, g2, g3


# --- crumple zone ------------------------------------------------------------------------------
@njit(cache=True, inline="always")
def _zone_force(pf, i, o, z, zo, u, tx, ty):
    s_end, ku, kus = pf[i, o + 4], pf[i, o + 5], pf[i, o + 6]
    if z[i, zo] == CZ_UNLOAD:
        smax = z[i, zo + 1]
        k = kus if smax > s_end else ku
        return max(z[i, zo + 2] - k * (smax - u), 0.0)
    return table(tx, ty, int(pf[i, o + 1]), int(pf[i, o + 2]), max(u, 0.0))


@njit(cache=True, inline="always")
def _zone_guards(pf, i, o, z, zo, u, w, g, go):
    m = z[i, zo]
    g[go] = u - z[i, zo + 1] - CZ_EPS if m == CZ_UNLOAD else -w
    if m == CZ_RAMP:
        g[go + 1] = u - pf[i, o + 3]
    elif m == CZ_CRUSH:
        g[go + 1] = u - pf[i, o + 4]
    else:
        g[go + 1] = NEVER


# --- screw coupling, rubber ---------------------------------------------------------------------
@njit(cache=True, inline="always")
def _rubber_loading(pf, i, o, u, tx, ty):
    u = max(u, 0.0)
    kind = pf[i, o + 1]
    if kind == 0:
        f = 0.0
        for q in range(int(pf[i, o + 12])):
            f += pf[i, o + 13 + q] * u ** (q + 1)
        return f
    if kind == 1:
        return pf[i, o + 7] * (u / pf[i, o + 8]) ** pf[i, o + 9]
    return table(tx, ty, int(pf[i, o + 10]), int(pf[i, o + 11]), u)


@njit(cache=True, inline="always")
def _rubber_force(pf, i, o, u, w, tx, ty):
    T, ks, psi, vt, lam = pf[i, o + 2], pf[i, o + 3], pf[i, o + 4], pf[i, o + 5], pf[i, o + 6]
    s = min(max((w + vt) / (2 * vt), 0.0), 1.0)
    beta = s * s * (3.0 - 2.0 * s)
    fl = _rubber_loading(pf, i, o, min(u, T), tx, ty)
    return fl * (1 - psi * (1 - beta) + lam * w) + ks * max(u - T, 0.0)


@njit(cache=True, inline="always")
def _hydraulic_force(pf, i, o, u, w, tx, ty):
    T, ks, f0, k, gas, L, n, q, u_pre = (pf[i, o + 1], pf[i, o + 2], pf[i, o + 3], pf[i, o + 4], pf[i, o + 5],
                                         pf[i, o + 6], pf[i, o + 7], pf[i, o + 8], pf[i, o + 9])
    ue = max(min(u, T), 0.0)
    if ue < u_pre:
        f_el = ks * ue
    elif gas > 0:
        f_el = f0 * (L / max(L - ue, 1e-9 * L)) ** n
    else:
        f_el = f0 + k * ue
    ao = table(tx, ty, int(pf[i, o + 10]), int(pf[i, o + 11]), min(max(min(u, T), 0.0), pf[i, o + 12]))
    wp = max(w, 0.0)
    return f_el + q / ao**2 * wp * wp + ks * max(u - T, 0.0)


# --- leaves: spring, stack, zone, screw coupling, rubber, hydraulic, empty -------------------------
@njit(cache=True)
def leaf_force(pf, i, o, z, zo, u, w, tx, ty, scratch):
    kind = pf[i, o]
    if kind == COUPLER_STACK:
        return _stack_force(pf, i, o, z, zo, u)
    if kind == CRUMPLE_ZONE:
        return _zone_force(pf, i, o, z, zo, u, tx, ty)
    if kind == SPRING:
        return spring(pf, i, o, z, zo, u, w, scratch, 0, False)
    if kind == SCREW_COUPLING:
        return table(tx, ty, int(pf[i, o + 1]), int(pf[i, o + 2]), max(u, 0.0))
    if kind == RUBBER:
        return _rubber_force(pf, i, o, u, w, tx, ty)
    if kind == HYDRAULIC:
        return _hydraulic_force(pf, i, o, u, w, tx, ty)
    return 0.0


@njit(cache=True)
def leaf_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty):
    kind = pf[i, o]
    if kind == COUPLER_STACK:
        _stack_guards(pf, i, o, z, zo, u, w, f, g, go)
    elif kind == CRUMPLE_ZONE:
        _zone_guards(pf, i, o, z, zo, u, w, g, go)
    elif kind == SPRING:
        g[go] = pf[i, o + 4] - u if z[i, zo] == 1 else u - pf[i, o + 4]
    elif kind == RUBBER:  # SolidStopModes at the travel
        g[go] = pf[i, o + 2] - u if z[i, zo] == 1 else u - pf[i, o + 2]
    elif kind == HYDRAULIC:
        g[go] = pf[i, o + 1] - u if z[i, zo] == 1 else u - pf[i, o + 1]
    elif kind == SCREW_COUPLING:  # overload: the elastic force against the breaking load
        fe = table(tx, ty, int(pf[i, o + 1]), int(pf[i, o + 2]), max(u, 0.0))
        g[go] = pf[i, o + 3] - fe if z[i, zo] == 1 else fe - pf[i, o + 3]


@njit(cache=True)
def leaf_rest(pf, i, o, z, zo):
    kind = pf[i, o]
    if kind == COUPLER_STACK:
        return BIG if z[i, zo] == CS_SHEARED else z[i, zo + 1]
    if kind == CRUMPLE_ZONE:
        return z[i, zo + 3]
    if kind == SPRING or kind == SCREW_COUPLING or kind == RUBBER or kind == HYDRAULIC:
        return 0.0
    return BIG  # an empty slot


# --- anticlimber, then any part (anticlimber or leaf) ------------------------------------------
@njit(cache=True)
def part_force(pf, i, o, z, zo, u, w, tx, ty, scratch):
    """Force of a part, clamped at 0 as a composite's slot clamps it."""
    if pf[i, o] == ANTICLIMBER:
        if z[i, zo] != AC_CONTACT:
            return 0.0
        return max(leaf_force(pf, i, o + 3, z, zo + 1, u - pf[i, o + 1], w, tx, ty, scratch), 0.0)
    if pf[i, o] == SIDE_BUFFERS:  # n buffers side by side: n times one buffer's force
        return max(pf[i, o + 1] * leaf_force(pf, i, o + 2, z, zo, u, w, tx, ty, scratch), 0.0)
    return max(leaf_force(pf, i, o, z, zo, u, w, tx, ty, scratch), 0.0)


@njit(cache=True)
def part_rest(pf, i, o, z, zo):
    if pf[i, o] == ANTICLIMBER:
        return pf[i, o + 1] + leaf_rest(pf, i, o + 3, z, zo + 1)
    if pf[i, o] == SIDE_BUFFERS:
        return leaf_rest(pf, i, o + 2, z, zo)
    return leaf_rest(pf, i, o, z, zo)


@njit(cache=True)
def part_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty):
    if pf[i, o] == ANTICLIMBER:
        us = u - pf[i, o + 1]
        rest = leaf_rest(pf, i, o + 3, z, zo + 1)
        con = z[i, zo] == AC_CONTACT
        g[go] = rest - us if con else us - rest
        ng = int(pf[i, o + 2])
        for c in range(ng):
            g[go + 1 + c] = NEVER
        if con:
            leaf_guards(pf, i, o + 3, z, zo + 1, us, w, f, g, go + 1, tx, ty)
        return
    if pf[i, o] == SIDE_BUFFERS:
        leaf_guards(pf, i, o + 2, z, zo, u, w, f / pf[i, o + 1], g, go, tx, ty)
        return
    leaf_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty)


# --- the instance: a parallel of parts, or one part --------------------------------------------
@njit(cache=True)
def tree_force(pf, i, z, u, w, tx, ty, scratch):
    if pf[i, 0] == PARALLEL:
        f = 0.0
        for k in range(int(pf[i, 1])):
            b = 2 + 3 * k
            f = f + part_force(pf, i, int(pf[i, b]), z, int(pf[i, b + 1]), u, w, tx, ty, scratch)
        return f
    return part_force(pf, i, 0, z, 0, u, w, tx, ty, scratch)


@njit(cache=True)
def tree_rest(pf, i, z):
    if pf[i, 0] == PARALLEL:
        r = BIG
        for k in range(int(pf[i, 1])):
            b = 2 + 3 * k
            r = min(r, part_rest(pf, i, int(pf[i, b]), z, int(pf[i, b + 1])))
        return r
    return part_rest(pf, i, 0, z, 0)


@njit(cache=True)
def tree_guards(pf, i, z, u, w, f, g, go, ng, active, tx, ty, scratch):
    """All ``ng`` guards of the instance into ``g[go:go+ng]`` (``f``: its force, for a lone part)."""
    for c in range(ng):
        g[go + c] = NEVER
    if not active:
        return
    if pf[i, 0] == PARALLEL:
        if z[i, 1] > 0:
            g[go] = 1.0  # pending free-motion event
        for k in range(int(pf[i, 1])):
            b = 2 + 3 * k
            o, zo, gk = int(pf[i, b]), int(pf[i, b + 1]), int(pf[i, b + 2])
            fk = part_force(pf, i, o, z, zo, u, 0.0, tx, ty, scratch)  # the path's share (no locked paths)
            part_guards(pf, i, o, z, zo, u, w, fk, g, go + gk, tx, ty)
        return
    part_guards(pf, i, 0, z, 0, u, w, f, g, go, tx, ty)
