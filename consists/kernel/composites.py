"""Compiled twins of the crash elements (``crash/``): coupler stack, crumple zone, anticlimber, parallel
load paths, with springs as parts.

A composite instance is a small tree of parts, encoded by :mod:`consists.kernel.lower` as a parameter
block in its row of ``pf`` (a kind code first, then the part's numbers and, for a composite, the offsets
of its parts' blocks), a column range of its ``z`` row laid out exactly as the reference composite lays
out its state, and a range of its guards. Depth is fixed (parallel -> anticlimber -> leaf), so every
function below is plain and non-recursive. Only compliant parts are lowered: a tree with a part that
can lock (deformation tube, shear-off, theoretical friction gear) runs on the reference path.

Block layouts (offsets from the block start ``o``):

* spring (2): see :func:`buffers.spring.spring`;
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
  (``crash/parallel.py``); the offsets are relative to the parallel's own block, state and guards;
* series (18), only as the whole instance: per member ``(block offset, z offset, guard offset)``, then
  the two members' blocks, each a parallel or a part (``buffers/series.py``: equal force, strokes
  add; the split solved by the same bracketed Illinois iteration, rate independent members only).
"""
from __future__ import annotations

import numpy as np
from numba import njit

from drawbar.buffers.hydraulic import HYDRAULIC, hydraulic_force, hydraulic_guards
from drawbar.buffers.rubber import RUBBER, rubber_force, rubber_guards
from drawbar.buffers.screw_coupling import SCREW_COUPLING, screw_force, screw_guards
from drawbar.crash.coupler_stack import COUPLER_STACK, stack_force, stack_guards
from drawbar.crash.coupler_stack import SHEARED as CS_SHEARED
from drawbar.crash.crumple_zone import CRUMPLE_ZONE, zone_force, zone_guards

from .elements import FRICTION_REAL, NEVER, SPRING, friction_real, spring

EMPTY, ANTICLIMBER, PARALLEL, SIDE_BUFFERS = 0, 12, 13, 14
SERIES = 18
SERIES_EPS = 1e-7  # buffers.series: the stroke step of the members' stiffness (the rate split)
BIG = 1e6  # buffers.composite.BIG
AC_OPEN, AC_CONTACT = 0, 1
# offsets and member numbers passed as typed integers, not literals: numba compiles a function once more
# for every literal argument it is called with (a literal 0 and an int64 are two specialisations)
ROOT = np.int64(0)  # the instance's own block and state start at column 0
MEMBER_A, MEMBER_B = np.int64(0), np.int64(1)


# --- leaves: spring, stack, zone, screw coupling, rubber, hydraulic, empty -------------------------
@njit(cache=True)
def leaf_force(pf, i, o, z, zo, u, w, tx, ty, scratch):
    kind = pf[i, o]
    if kind == COUPLER_STACK:
        return stack_force(pf, i, o, z, zo, u, w, tx, ty)
    if kind == CRUMPLE_ZONE:
        return zone_force(pf, i, o, z, zo, u, w, tx, ty)
    if kind == SPRING:
        return spring(pf, i, o, z, zo, u, w, scratch, 0, False)
    if kind == SCREW_COUPLING:
        return screw_force(pf, i, o, z, zo, u, w, tx, ty)
    if kind == RUBBER:
        return rubber_force(pf, i, o, z, zo, u, w, tx, ty)
    if kind == HYDRAULIC:
        return hydraulic_force(pf, i, o, z, zo, u, w, tx, ty)
    if kind == FRICTION_REAL:
        return friction_real(pf, i, o, z, zo, u, w, tx, ty, scratch, 0, False)
    return 0.0


@njit(cache=True)
def leaf_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty):
    kind = pf[i, o]
    if kind == COUPLER_STACK:
        stack_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty)
    elif kind == CRUMPLE_ZONE:
        zone_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty)
    elif kind == SPRING:
        spring(pf, i, o, z, zo, u, w, g, go, True)
    elif kind == RUBBER:
        rubber_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty)
    elif kind == HYDRAULIC:
        hydraulic_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty)
    elif kind == SCREW_COUPLING:
        screw_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty)
    elif kind == FRICTION_REAL:
        friction_real(pf, i, o, z, zo, u, w, tx, ty, g, go, True)


@njit(cache=True)
def leaf_rest(pf, i, o, z, zo):
    kind = pf[i, o]
    if kind == COUPLER_STACK:
        return BIG if z[i, zo] == CS_SHEARED else z[i, zo + 1]
    if kind == CRUMPLE_ZONE:
        return z[i, zo + 3]
    if kind == SPRING or kind == SCREW_COUPLING or kind == RUBBER or kind == HYDRAULIC or kind == FRICTION_REAL:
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


# --- a node: a parallel of parts, or one part, its block at ``o`` and its state at ``zo`` ------------
@njit(cache=True)
def node_force(pf, i, o, z, zo, u, w, tx, ty, scratch):
    if pf[i, o] == PARALLEL:
        f = 0.0
        for k in range(int(pf[i, o + 1])):
            b = o + 2 + 3 * k
            f = f + part_force(pf, i, o + int(pf[i, b]), z, zo + int(pf[i, b + 1]), u, w, tx, ty, scratch)
        return f
    return part_force(pf, i, o, z, zo, u, w, tx, ty, scratch)


@njit(cache=True)
def node_rest(pf, i, o, z, zo):
    if pf[i, o] == PARALLEL:
        r = BIG
        for k in range(int(pf[i, o + 1])):
            b = o + 2 + 3 * k
            r = min(r, part_rest(pf, i, o + int(pf[i, b]), z, zo + int(pf[i, b + 1])))
        return r
    return part_rest(pf, i, o, z, zo)


@njit(cache=True)
def node_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty, scratch):
    if pf[i, o] == PARALLEL:
        if z[i, zo + 1] > 0:
            g[go] = 1.0  # pending free-motion event
        for k in range(int(pf[i, o + 1])):
            b = o + 2 + 3 * k
            ob, zb, gk = o + int(pf[i, b]), zo + int(pf[i, b + 1]), int(pf[i, b + 2])
            fk = part_force(pf, i, ob, z, zb, u, 0.0, tx, ty, scratch)  # the path's share (no locked paths)
            part_guards(pf, i, ob, z, zb, u, w, fk, g, go + gk, tx, ty)
        return
    part_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty)


# --- two members in series (buffers/series.py) -----------------------------------------------------
@njit(cache=True)
def _member_force(pf, i, m, z, u, tx, ty, scratch):
    """Member ``m`` (0: A, 1: B) of a series at stroke ``u``, rate independent, clamped at 0."""
    b = 1 + 3 * m
    return max(node_force(pf, i, int(pf[i, b]), z, int(pf[i, b + 1]), u, 0.0, tx, ty, scratch), 0.0)


@njit(cache=True)
def series_split(pf, i, z, u, tx, ty, scratch):
    """``u_A`` with ``f_A(u_A) = f_B(u - u_A)`` on ``[0, u]``: the bracketed Illinois (regula falsi)
    iteration of ``buffers.series.Series._illinois``, to the same tolerances."""
    top = max(u, 0.0)
    h_lo = (_member_force(pf, i, MEMBER_A, z, 0.0, tx, ty, scratch)
            - _member_force(pf, i, MEMBER_B, z, u, tx, ty, scratch))
    if h_lo >= 0.0:
        return 0.0
    h_hi = (_member_force(pf, i, MEMBER_A, z, top, tx, ty, scratch)
            - _member_force(pf, i, MEMBER_B, z, u - top, tx, ty, scratch))
    if h_hi <= 0.0:
        return top
    lo, hi = 0.0, top
    scale = max(abs(h_lo), abs(h_hi)) + 1.0
    x = 0.5 * (lo + hi)
    side = 0
    for _ in range(200):
        den = h_hi - h_lo
        x = lo - h_lo * (hi - lo) / den if den > 0 else 0.5 * (lo + hi)
        if not (lo < x < hi):
            x = 0.5 * (lo + hi)
        fa = _member_force(pf, i, MEMBER_A, z, x, tx, ty, scratch)
        hx = fa - _member_force(pf, i, MEMBER_B, z, u - x, tx, ty, scratch)
        if hx < 0:
            if side == -1:
                h_hi *= 0.5
            lo, h_lo, side = x, hx, -1
        elif hx > 0:
            if side == 1:
                h_lo *= 0.5
            hi, h_hi, side = x, hx, 1
        if hx == 0.0 or hi - lo <= 1e-15 * (1.0 + top) or abs(hx) <= 1e-13 * scale:
            break
    return x


@njit(cache=True)
def _series_stiffness(pf, i, m, z, um, tx, ty, scratch):
    lo = max(um - SERIES_EPS, 0.0)
    return (_member_force(pf, i, m, z, um + SERIES_EPS, tx, ty, scratch)
            - _member_force(pf, i, m, z, lo, tx, ty, scratch)) / (um + SERIES_EPS - lo)


@njit(cache=True)
def series_guards(pf, i, z, u, w, f, g, go, tx, ty, scratch):
    """The members' guards at their strokes of the split, the stroke rate split in the ratio of
    their compliances (``buffers.series.Series._state``)."""
    ua = series_split(pf, i, z, u, tx, ty, scratch)
    ub = u - ua
    ka = _series_stiffness(pf, i, MEMBER_A, z, ua, tx, ty, scratch)
    kb = _series_stiffness(pf, i, MEMBER_B, z, ub, tx, ty, scratch)
    ks = ka + kb
    wa = w * (kb / ks if ks > 0 else 0.5)
    node_guards(pf, i, int(pf[i, 1]), z, int(pf[i, 2]), ua, wa, f, g, go + int(pf[i, 3]), tx, ty, scratch)
    node_guards(pf, i, int(pf[i, 4]), z, int(pf[i, 5]), ub, w - wa, f, g, go + int(pf[i, 6]), tx, ty, scratch)


# --- the instance: a series of two nodes, or a node ------------------------------------------------
@njit(cache=True)
def tree_force(pf, i, z, u, w, tx, ty, scratch):
    if pf[i, 0] == SERIES:
        return _member_force(pf, i, MEMBER_A, z, series_split(pf, i, z, u, tx, ty, scratch), tx, ty, scratch)
    return node_force(pf, i, ROOT, z, ROOT, u, w, tx, ty, scratch)


@njit(cache=True)
def tree_rest(pf, i, z):
    if pf[i, 0] == SERIES:
        return (node_rest(pf, i, int(pf[i, 1]), z, int(pf[i, 2]))
                + node_rest(pf, i, int(pf[i, 4]), z, int(pf[i, 5])))
    return node_rest(pf, i, ROOT, z, ROOT)


@njit(cache=True)
def tree_guards(pf, i, z, u, w, f, g, go, ng, active, tx, ty, scratch):
    """All ``ng`` guards of the instance into ``g[go:go+ng]`` (``f``: its force, for a lone part)."""
    for c in range(ng):
        g[go + c] = NEVER
    if not active:
        return
    if pf[i, 0] == SERIES:
        series_guards(pf, i, z, u, w, f, g, go, tx, ty, scratch)
        return
    node_guards(pf, i, ROOT, z, ROOT, u, w, f, g, go, tx, ty, scratch)
