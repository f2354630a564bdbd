"""The one implementation of the composite elements' composition: side-buffer pairs, anticlimbers,
parallel load paths and two unlike gears in series, over any of the leaf models.

A composite instance is a small tree of parts, encoded by the composites' own ``block(i, tabs)`` as a
parameter block in its row of ``pf`` (a kind code first, then the part's numbers and, for a composite,
the offsets of its parts' blocks), a column range of its ``z`` row and a range of its guards. Depth is
fixed, so every function below is plain and non-recursive (the schemas refuse deeper nesting,
:attr:`buffers.base.Element.level`):

* an instance is a series of two nodes, or a node;
* a node is a parallel of parts, or one part;
* a part is an anticlimber over a leaf, a side-buffer pair of a leaf, or a leaf.

The composite families (``buffers/series.py``, ``buffers/side_buffers.py``, ``crash/anticlimber.py``,
``crash/parallel.py``) evaluate their instances through the loops at the end of this file, and the
compiled train (:mod:`consists.kernel.rhs`) calls :func:`tree_force`, :func:`tree_guards`,
:func:`tree_rest`, :func:`tree_rigid` and :func:`tree_bounds` inside its evaluation: the same code.
Every leaf model's force, guards, rest stroke and bounds are its own inline functions, in its own file.

Block layouts (offsets from the block start ``o``):

* a leaf: its own block (``block`` of its family, kind code first);
* empty slot (0);
* anticlimber (12): ``gap``, the structure's guard count, the structure's block;
* side-buffer pair (14): ``n_parallel``, then one buffer's block;
* parallel (13): number of paths, per path ``(block offset, z offset, guard offset)``, then the blocks;
  the offsets are relative to the parallel's own block, state and guards;
* series (18), only as the whole instance: per member ``(block offset, z offset, guard offset)``, then
  the two members' blocks, each a parallel or a part.

Rigid parts (a locked theoretical friction gear, a rigid-plastic tube that is not crushing) follow the
element protocol (:mod:`buffers.base`): a parallel with a rigid path is rigid, its admissible interval
the rigid paths' bounds plus the others' forces; a series member that is rigid keeps its stroke (frozen
in the series' ``z``) and the other member takes all the motion; both rigid make the series rigid, with
the intersection of their bounds.
"""
from __future__ import annotations

import numpy as np

from drawbar.crash import coupler_stack, crumple_zone, deformation_tube, shear_off
from drawbar.crash.coupler_stack import COUPLER_STACK, stack_engage, stack_force, stack_guards, stack_reset, stack_rest
from drawbar.crash.crumple_zone import CRUMPLE_ZONE, zone_force, zone_guards, zone_reset, zone_rest
from drawbar.crash.deformation_tube import DEFORMATION_TUBE, tube_bounds, tube_engage, tube_force, tube_guards
from drawbar.crash.deformation_tube import RIGID as TUBE_RIGID
from drawbar.crash.deformation_tube import tube_reset, tube_rest
from drawbar.crash.shear_off import SHEAR_OFF, shear_force, shear_guards, shear_reset, shear_rest

from . import friction_real as _friction_real
from . import friction_theoretical as _friction_theoretical
from . import screw_coupling as _screw_coupling
from .base import NEVER, SOLID_STOP_EVENTS, solid_stop_reset
from .composite import BIG
from .friction_real import FRICTION_REAL, friction_real, friction_real_engage, friction_real_reset
from .friction_theoretical import FRICTION_THEORETICAL, friction_theoretical, friction_theoretical_reset
from .friction_theoretical import carried_guards as ft_guards
from .friction_theoretical import LOCKED as FT_LOCKED
from .friction_theoretical import bounds as ft_bounds
from .hydraulic import HYDRAULIC, hydraulic_force, hydraulic_guards
from .jit import KernelFamily, njit
from .rubber import RUBBER, rubber_force, rubber_guards
from .screw_coupling import SCREW_COUPLING, screw_force, screw_guards, screw_reset
from .spring import SPRING, spring

EMPTY, ANTICLIMBER, PARALLEL, SIDE_BUFFERS = 0, 12, 13, 14
SERIES = 18
SERIES_EPS = 1e-7  # the stroke step of the series members' stiffness (the split of the stroke rate)
# a locked series member within this of a bound is at it: the split is solved to ~1e-13, and a member
# locked on its loading line must not unlock on that round-off. Below the 1e-9 by which a mode selection
# pushes a released link past its bound (consists.system.apply_selection), or the release would be
# snapped back and never applied (the cascade of two locked theoretical gears in series did not settle)
SNAP_RTOL = 1e-10
AC_OPEN, AC_CONTACT = 0, 1  # an anticlimber's modes (crash/anticlimber.py)
SERIES_CODE = 100  # a series' mode code (for logs) = mode_A * SERIES_CODE + mode_B
# the composites' own event codes (tree_reset)
AC_CONTACT_EVENT, AC_SEPARATION_EVENT, FREE_MOTION = 61, 62, 63
# every event code a tree's reset returns, with its event kind: the leaves' own and the composites'
EVENT_KINDS = {}
for _kinds in (_friction_real.EVENT_KINDS, SOLID_STOP_EVENTS, _screw_coupling.EVENT_KINDS,
               _friction_theoretical.EVENT_KINDS, coupler_stack.EVENT_KINDS, crumple_zone.EVENT_KINDS,
               deformation_tube.EVENT_KINDS, shear_off.EVENT_KINDS,
               {AC_CONTACT_EVENT: "anticlimber_contact", AC_SEPARATION_EVENT: "anticlimber_separation",
                FREE_MOTION: "free_motion"}):
    if set(_kinds) & set(EVENT_KINDS):
        raise ValueError(f"two models share the event codes {sorted(set(_kinds) & set(EVENT_KINDS))}")
    EVENT_KINDS.update(_kinds)
SHEAR_EVENTS = (coupler_stack.SHEAR_OFF, shear_off.SHEARED_OFF)  # a coupler leaves the load path
# offsets and member numbers passed as typed integers, not literals: numba compiles a function once more
# for every literal argument it is called with (a literal 0 and an int64 are two specialisations)
ROOT = np.int64(0)  # the instance's own block and state start at column 0
MEMBER_A, MEMBER_B = np.int64(0), np.int64(1)
ACTIVE = np.bool_(True)  # (a literal True would compile tree_guards once more)


# --- leaves ----------------------------------------------------------------------------------------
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
    if kind == FRICTION_THEORETICAL:
        return friction_theoretical(pf, i, o, z, zo, u, w, scratch, 0, False)
    if kind == DEFORMATION_TUBE:
        return tube_force(pf, i, o, z, zo, u)
    if kind == SHEAR_OFF:
        return shear_force(pf, i, o, z, zo, u)
    return 0.0


@njit(cache=True)
def leaf_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty):
    """The leaf's guards into ``g[go:]`` (``f``: the force it carries, a constraint force when rigid)."""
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
    elif kind == FRICTION_THEORETICAL:
        ft_guards(pf, i, o, z, zo, u, w, f, g, go)
    elif kind == DEFORMATION_TUBE:
        tube_guards(pf, i, o, z, zo, u, w, f, g, go)
    elif kind == SHEAR_OFF:
        shear_guards(pf, i, o, z, zo, f, g, go)


@njit(cache=True)
def leaf_rest(pf, i, o, z, zo):
    kind = pf[i, o]
    if kind == COUPLER_STACK:
        return stack_rest(z, i, zo)
    if kind == CRUMPLE_ZONE:
        return zone_rest(z, i, zo)
    if kind == DEFORMATION_TUBE:
        return tube_rest(z, i, zo)
    if kind == SHEAR_OFF:
        return shear_rest(z, i, zo)
    if kind == EMPTY:
        return BIG  # an empty slot: never at rest
    return 0.0


@njit(cache=True, inline="always")
def leaf_rigid(pf, i, o, z, zo):
    kind = pf[i, o]
    if kind == FRICTION_THEORETICAL:
        return z[i, zo] == FT_LOCKED
    if kind == DEFORMATION_TUBE:
        return z[i, zo] == TUBE_RIGID
    return False


@njit(cache=True, inline="always")
def leaf_bounds(pf, i, o, z, zo, u):
    """Admissible force interval of a rigid leaf."""
    kind = pf[i, o]
    if kind == FRICTION_THEORETICAL:
        return ft_bounds(pf, i, o, u)
    if kind == DEFORMATION_TUBE:
        return tube_bounds(pf, i, o)
    return 0.0, np.inf


@njit(cache=True)
def leaf_reset(pf, i, o, z, zo, k, u, w, f, tx, ty):
    """The leaf's own mode switch after its guard ``k`` fired at stroke ``u`` (its model's compiled reset);
    returns the event code (:data:`EVENT_KINDS`), 0 when the guard has no transition."""
    kind = pf[i, o]
    if kind == COUPLER_STACK:
        return stack_reset(pf, i, o, z, zo, k, u, tx, ty)
    if kind == CRUMPLE_ZONE:
        return zone_reset(pf, i, o, z, zo, k, u, tx, ty)
    if kind == SPRING or kind == RUBBER or kind == HYDRAULIC:
        return solid_stop_reset(z, i, zo)
    if kind == SCREW_COUPLING:
        return screw_reset(z, i, zo)
    if kind == FRICTION_REAL:
        return friction_real_reset(pf, i, o, z, zo, k, u, tx, ty)
    if kind == FRICTION_THEORETICAL:
        return friction_theoretical_reset(z, i, zo, k)
    if kind == DEFORMATION_TUBE:
        return tube_reset(pf, i, o, z, zo, k, u)
    if kind == SHEAR_OFF:
        return shear_reset(pf, i, o, z, zo, u)
    return 0


@njit(cache=True)
def leaf_engage(pf, i, o, z, zo):
    """The leaf starts to be loaded from rest (a fresh contact): its model's own engage; the one-column
    models (springs, rubber, hydraulic, screw coupling, theoretical friction) go back to their initial
    mode 0. Crumple zones and shear-off devices keep their history."""
    kind = pf[i, o]
    if kind == COUPLER_STACK:
        stack_engage(z, i, zo)
    elif kind == DEFORMATION_TUBE:
        tube_engage(pf, i, o, z, zo)
    elif kind == FRICTION_REAL:
        friction_real_engage(pf, i, o, z, zo)
    elif (kind == SPRING or kind == RUBBER or kind == HYDRAULIC or kind == SCREW_COUPLING
          or kind == FRICTION_THEORETICAL):
        z[i, zo] = 0.0


# --- a part: an anticlimber over a leaf, a side-buffer pair, or a leaf --------------------------------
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
def part_rigid(pf, i, o, z, zo):
    if pf[i, o] == ANTICLIMBER:
        return z[i, zo] == AC_CONTACT and leaf_rigid(pf, i, o + 3, z, zo + 1)
    if pf[i, o] == SIDE_BUFFERS:
        return leaf_rigid(pf, i, o + 2, z, zo)
    return leaf_rigid(pf, i, o, z, zo)


@njit(cache=True)
def part_bounds(pf, i, o, z, zo, u):
    if pf[i, o] == ANTICLIMBER:
        return leaf_bounds(pf, i, o + 3, z, zo + 1, u - pf[i, o + 1])
    if pf[i, o] == SIDE_BUFFERS:
        lo, hi = leaf_bounds(pf, i, o + 2, z, zo, u)
        return pf[i, o + 1] * lo, pf[i, o + 1] * hi
    return leaf_bounds(pf, i, o, z, zo, u)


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


@njit(cache=True)
def part_reset(pf, i, o, z, zo, k, u, w, f, tx, ty):
    """An anticlimber's gap closing (contact, its structure engaged) or opening (separation), or its
    structure's guard at the structure's stroke; one buffer of a side-buffer pair at its share of the force;
    else the leaf's."""
    if pf[i, o] == ANTICLIMBER:
        if k == 0:
            if z[i, zo] == AC_OPEN:
                z[i, zo] = AC_CONTACT
                leaf_engage(pf, i, o + 3, z, zo + 1)
                return AC_CONTACT_EVENT
            z[i, zo] = AC_OPEN
            return AC_SEPARATION_EVENT
        return leaf_reset(pf, i, o + 3, z, zo + 1, k - 1, u - pf[i, o + 1], w, f, tx, ty)
    if pf[i, o] == SIDE_BUFFERS:
        return leaf_reset(pf, i, o + 2, z, zo, k, u, w, f / pf[i, o + 1], tx, ty)
    return leaf_reset(pf, i, o, z, zo, k, u, w, f, tx, ty)


@njit(cache=True)
def part_engage(pf, i, o, z, zo):
    """A fresh contact: an anticlimber is open (its structure engages when the gap closes)."""
    if pf[i, o] == ANTICLIMBER:
        z[i, zo] = AC_OPEN
    elif pf[i, o] == SIDE_BUFFERS:
        leaf_engage(pf, i, o + 2, z, zo)
    else:
        leaf_engage(pf, i, o, z, zo)


# --- a node: a parallel of parts, or one part, its block at ``o`` and its state at ``zo`` ------------
@njit(cache=True, inline="always")
def _path(pf, i, o, zo, k):
    """Block and state offsets of path ``k`` of the parallel at ``o``."""
    b = o + 2 + 3 * k
    return o + int(pf[i, b]), zo + int(pf[i, b + 1])


@njit(cache=True)
def node_force(pf, i, o, z, zo, u, w, tx, ty, scratch):
    if pf[i, o] == PARALLEL:
        f = 0.0
        for k in range(int(pf[i, o + 1])):
            ob, zb = _path(pf, i, o, zo, k)
            f = f + part_force(pf, i, ob, z, zb, u, w, tx, ty, scratch)
        return f
    return part_force(pf, i, o, z, zo, u, w, tx, ty, scratch)


@njit(cache=True)
def node_rest(pf, i, o, z, zo):
    if pf[i, o] == PARALLEL:
        r = BIG
        for k in range(int(pf[i, o + 1])):
            ob, zb = _path(pf, i, o, zo, k)
            r = min(r, part_rest(pf, i, ob, z, zb))
        return r
    return part_rest(pf, i, o, z, zo)


@njit(cache=True)
def node_rigid(pf, i, o, z, zo):
    """A parallel is rigid when one of its paths is."""
    if pf[i, o] == PARALLEL:
        for k in range(int(pf[i, o + 1])):
            ob, zb = _path(pf, i, o, zo, k)
            if part_rigid(pf, i, ob, z, zb):
                return True
        return False
    return part_rigid(pf, i, o, z, zo)


@njit(cache=True)
def node_bounds(pf, i, o, z, zo, u, tx, ty, scratch):
    """A rigid parallel's interval: the rigid paths' bounds plus the compliant paths' forces."""
    if pf[i, o] == PARALLEL:
        lo = hi = 0.0
        for k in range(int(pf[i, o + 1])):
            ob, zb = _path(pf, i, o, zo, k)
            if part_rigid(pf, i, ob, z, zb):
                blo, bhi = part_bounds(pf, i, ob, z, zb, u)
                lo, hi = lo + blo, hi + bhi
            else:
                fk = part_force(pf, i, ob, z, zb, u, 0.0, tx, ty, scratch)
                lo, hi = lo + fk, hi + fk
        return lo, hi
    return part_bounds(pf, i, o, z, zo, u)


@njit(cache=True, inline="always")
def _compliant_remainder(pf, i, o, z, zo, u, f, tx, ty, scratch):
    """``(any path rigid, f minus the compliant paths' forces)`` of the parallel at ``o``: what its rigid
    paths carry between them (only computed when there is one)."""
    rigid = False
    for k in range(int(pf[i, o + 1])):
        ob, zb = _path(pf, i, o, zo, k)
        if part_rigid(pf, i, ob, z, zb):
            rigid = True
    rem = f
    if rigid:
        for k in range(int(pf[i, o + 1])):
            ob, zb = _path(pf, i, o, zo, k)
            if not part_rigid(pf, i, ob, z, zb):
                rem -= part_force(pf, i, ob, z, zb, u, 0.0, tx, ty, scratch)
    return rigid, rem


@njit(cache=True, inline="always")
def _share(pf, i, ob, z, zb, u, any_rigid, rem, tx, ty, scratch):
    """``(force of the path at ob, remainder left)``: a compliant path its own force, the rigid ones in
    turn the remainder up to their upper bounds."""
    if any_rigid and part_rigid(pf, i, ob, z, zb):
        take = min(rem, part_bounds(pf, i, ob, z, zb, u)[1])
        return take, rem - take
    return part_force(pf, i, ob, z, zb, u, 0.0, tx, ty, scratch), rem


@njit(cache=True)
def path_share(pf, i, o, z, zo, u, f, k, tx, ty, scratch):
    """The force path ``k`` of the parallel at ``o`` carries when the whole carries ``f``."""
    any_rigid, rem = _compliant_remainder(pf, i, o, z, zo, u, f, tx, ty, scratch)
    take = 0.0
    for q in range(k + 1):
        ob, zb = _path(pf, i, o, zo, q)
        take, rem = _share(pf, i, ob, z, zb, u, any_rigid, rem, tx, ty, scratch)
    return take


@njit(cache=True)
def node_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty, scratch):
    if pf[i, o] == PARALLEL:
        if z[i, zo + 1] > 0:
            g[go] = 1.0  # pending free-motion event
        any_rigid, rem = _compliant_remainder(pf, i, o, z, zo, u, f, tx, ty, scratch)
        for k in range(int(pf[i, o + 1])):
            b = o + 2 + 3 * k
            ob, zb, gk = o + int(pf[i, b]), zo + int(pf[i, b + 1]), int(pf[i, b + 2])
            fk, rem = _share(pf, i, ob, z, zb, u, any_rigid, rem, tx, ty, scratch)
            part_guards(pf, i, ob, z, zb, u, w, fk, g, go + gk, tx, ty)
        return
    part_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty)


@njit(cache=True, inline="always")
def _mode_of(pf, i, o, z, zo):
    """The mode code of the part or node at ``o`` (0 for an empty slot), as its composite logs it."""
    return 0.0 if pf[i, o] == EMPTY else z[i, zo]


@njit(cache=True)
def parallel_code(pf, i, o, z, zo):
    """The parallel's mode code for logs, ``z[i, zo]``: its paths' modes as the digits of
    ``sum mode_k 10^k``."""
    code = 0.0
    for k in range(int(pf[i, o + 1])):
        ob, zb = _path(pf, i, o, zo, k)
        code += _mode_of(pf, i, ob, z, zb) * 10.0**k
    z[i, zo] = code


@njit(cache=True)
def node_reset(pf, i, o, z, zo, k, u, w, f, tx, ty, scratch):
    """Guard ``k`` of the node at ``o``: a parallel's pending free motion (0), else the guard of the path it
    belongs to, at the share of the force that path carries. When a coupler shears off and no other path
    carries force, the free motion is flagged (its guard fires next)."""
    if pf[i, o] != PARALLEL:
        return part_reset(pf, i, o, z, zo, k, u, w, f, tx, ty)
    if k == 0:
        z[i, zo + 1] = 0.0
        return FREE_MOTION
    p = 0
    for q in range(int(pf[i, o + 1])):  # the last path whose guards start at or before k
        if int(pf[i, o + 4 + 3 * q]) <= k:
            p = q
    ob, zb = _path(pf, i, o, zo, p)
    fk = path_share(pf, i, o, z, zo, u, f, p, tx, ty, scratch)
    code = part_reset(pf, i, ob, z, zb, k - int(pf[i, o + 4 + 3 * p]), u, w, fk, tx, ty)
    if code == SHEAR_EVENTS[0] or code == SHEAR_EVENTS[1]:
        if node_force(pf, i, o, z, zo, u, 0.0, tx, ty, scratch) <= 0.0:
            z[i, zo + 1] = 1.0  # nothing else carries: the bodies move freely
    parallel_code(pf, i, o, z, zo)
    return code


@njit(cache=True)
def node_engage(pf, i, o, z, zo):
    if pf[i, o] != PARALLEL:
        part_engage(pf, i, o, z, zo)
        return
    for k in range(int(pf[i, o + 1])):
        ob, zb = _path(pf, i, o, zo, k)
        part_engage(pf, i, ob, z, zb)
    parallel_code(pf, i, o, z, zo)


# --- two members in series (buffers/series.py) -----------------------------------------------------
@njit(cache=True, inline="always")
def _member(pf, i, m):
    """Block and state offsets of member ``m`` (0: A, 1: B) of the series."""
    b = 1 + 3 * m
    return int(pf[i, b]), int(pf[i, b + 1])


@njit(cache=True)
def _member_force(pf, i, m, z, u, tx, ty, scratch):
    """Member ``m`` of a series at stroke ``u``, rate independent, clamped at 0."""
    ob, zb = _member(pf, i, m)
    return max(node_force(pf, i, ob, z, zb, u, 0.0, tx, ty, scratch), 0.0)


@njit(cache=True)
def series_split(pf, i, z, u, tx, ty, scratch):
    """``u_A`` with ``f_A(u_A) = f_B(u - u_A)`` on ``[0, u]`` (both members compliant): a bracketed
    Illinois (regula falsi) iteration of the non-decreasing ``f_A(x) - f_B(u - x)``."""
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
                h_hi *= 0.5  # Illinois: halve the retained end's value when the same end is kept twice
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


@njit(cache=True, inline="always")
def _series_force(pf, i, z, u, ua, ra, tx, ty, scratch):
    """The series' force at the split ``ua``: the compliant member's (both carry it)."""
    if ra:
        return _member_force(pf, i, MEMBER_B, z, u - ua, tx, ty, scratch)
    return _member_force(pf, i, MEMBER_A, z, ua, tx, ty, scratch)


@njit(cache=True)
def series_stroke(pf, i, z, u, tx, ty, scratch):
    """``(u_A, rigid_A, rigid_B)``: member A's stroke. A rigid member keeps its stroke (``z[i, 1]``,
    ``z[i, 2]``) and the other takes all the motion; else the split."""
    oa, za = _member(pf, i, MEMBER_A)
    ob, zb = _member(pf, i, MEMBER_B)
    ra = node_rigid(pf, i, oa, z, za)
    rb = node_rigid(pf, i, ob, z, zb)
    if ra:
        return z[i, 1], ra, rb
    if rb:
        return u - z[i, 2], ra, rb
    return series_split(pf, i, z, u, tx, ty, scratch), ra, rb


@njit(cache=True)
def series_strokes(pf, i, z, u, w, tx, ty, scratch):
    """``(u_A, w_A, rigid_A, rigid_B)``: member A's stroke (:func:`series_stroke`) and rate: all of it or
    none when a member is rigid, else split in the ratio of the compliances (``w_A k_A = w_B k_B``)."""
    ua, ra, rb = series_stroke(pf, i, z, u, tx, ty, scratch)
    return ua, series_rate(pf, i, z, u, w, ua, ra, rb, tx, ty, scratch), ra, rb


@njit(cache=True)
def series_rate(pf, i, z, u, w, ua, ra, rb, tx, ty, scratch):
    """Member A's stroke rate, given the split ``ua`` (:func:`series_strokes`)."""
    if ra:
        return 0.0
    if rb:
        return w
    ka = _series_stiffness(pf, i, MEMBER_A, z, ua, tx, ty, scratch)
    kb = _series_stiffness(pf, i, MEMBER_B, z, u - ua, tx, ty, scratch)
    ks = ka + kb
    return w * (kb / ks if ks > 0 else 0.5)


@njit(cache=True, inline="always")
def _snap(f, lo, hi):
    """The force a locked member sees: within round-off of a bound it is at the bound (a locked member
    must not unlock on the split's round-off)."""
    tol = SNAP_RTOL * max(abs(f), 1.0)
    if f > hi and f - hi < tol:
        return hi
    if f < lo and lo - f < tol:
        return lo
    return f


@njit(cache=True)
def series_guards(pf, i, z, u, w, f, g, go, tx, ty, scratch):
    """The members' guards at their strokes and rates of the split."""
    ua, ra, rb = series_stroke(pf, i, z, u, tx, ty, scratch)
    series_guards_at(pf, i, z, u, w, f, g, go, ua, ra, rb, tx, ty, scratch)


@njit(cache=True)
def series_guards_at(pf, i, z, u, w, f, g, go, ua, ra, rb, tx, ty, scratch):
    """:func:`series_guards` given the split (``ua, ra, rb`` of :func:`series_stroke`)."""
    wa = series_rate(pf, i, z, u, w, ua, ra, rb, tx, ty, scratch)
    ub = u - ua
    oa, za = _member(pf, i, MEMBER_A)
    ob, zb = _member(pf, i, MEMBER_B)
    fa = fb = f
    if ra:
        lo, hi = node_bounds(pf, i, oa, z, za, ua, tx, ty, scratch)
        fa = _snap(f, lo, hi)
    if rb:
        lo, hi = node_bounds(pf, i, ob, z, zb, ub, tx, ty, scratch)
        fb = _snap(f, lo, hi)
    node_guards(pf, i, oa, z, za, ua, wa, fa, g, go + int(pf[i, 3]), tx, ty, scratch)
    node_guards(pf, i, ob, z, zb, ub, w - wa, fb, g, go + int(pf[i, 6]), tx, ty, scratch)


# --- the instance: a series of two nodes, or a node ------------------------------------------------
@njit(cache=True)
def tree_force(pf, i, z, u, w, tx, ty, scratch):
    if pf[i, 0] == SERIES:
        ua, ra, rb = series_stroke(pf, i, z, u, tx, ty, scratch)
        return _series_force(pf, i, z, u, ua, ra, tx, ty, scratch)
    return node_force(pf, i, ROOT, z, ROOT, u, w, tx, ty, scratch)


@njit(cache=True)
def tree_rest(pf, i, z):
    if pf[i, 0] == SERIES:
        oa, za = _member(pf, i, MEMBER_A)
        ob, zb = _member(pf, i, MEMBER_B)
        return node_rest(pf, i, oa, z, za) + node_rest(pf, i, ob, z, zb)
    return node_rest(pf, i, ROOT, z, ROOT)


@njit(cache=True)
def tree_rigid(pf, i, z):
    if pf[i, 0] == SERIES:
        oa, za = _member(pf, i, MEMBER_A)
        ob, zb = _member(pf, i, MEMBER_B)
        return node_rigid(pf, i, oa, z, za) and node_rigid(pf, i, ob, z, zb)
    return node_rigid(pf, i, ROOT, z, ROOT)


@njit(cache=True)
def tree_bounds(pf, i, z, u, tx, ty, scratch):
    """Admissible force interval of a rigid instance (a series: both members' intervals at their frozen
    strokes, intersected)."""
    if pf[i, 0] == SERIES:
        oa, za = _member(pf, i, MEMBER_A)
        ob, zb = _member(pf, i, MEMBER_B)
        ua = z[i, 1]
        lo_a, hi_a = node_bounds(pf, i, oa, z, za, ua, tx, ty, scratch)
        lo_b, hi_b = node_bounds(pf, i, ob, z, zb, u - ua, tx, ty, scratch)
        return max(lo_a, lo_b), min(hi_a, hi_b)
    return node_bounds(pf, i, ROOT, z, ROOT, u, tx, ty, scratch)


@njit(cache=True)
def tree_guards(pf, i, z, u, w, f, g, go, ng, active, tx, ty, scratch):
    """All ``ng`` guards of the instance into ``g[go:go+ng]`` (``f``: the force it carries, the
    constraint force when rigid)."""
    for c in range(ng):
        g[go + c] = NEVER
    if not active:
        return
    if pf[i, 0] == SERIES:
        series_guards(pf, i, z, u, w, f, g, go, tx, ty, scratch)
        return
    node_guards(pf, i, ROOT, z, ROOT, u, w, f, g, go, tx, ty, scratch)


@njit(cache=True)
def tree_force_guards(pf, i, z, u, w, g, go, ng, active, tx, ty, scratch):
    """:func:`tree_force` (clamped at 0) and :func:`tree_guards` of an instance that is never rigid and whose
    force does not depend on the stroke rate, each path's force computed once for both (not a series: its
    split: the two calls). The same numbers: without a rigid path a parallel's share of a path is that path's
    force."""
    if pf[i, 0] == SERIES:  # the split once, for the force and the guards
        ua, ra, rb = series_stroke(pf, i, z, u, tx, ty, scratch)
        f = max(_series_force(pf, i, z, u, ua, ra, tx, ty, scratch), 0.0)
        for c in range(ng):
            g[go + c] = NEVER
        if active:
            series_guards_at(pf, i, z, u, w, f, g, go, ua, ra, rb, tx, ty, scratch)
        return f
    for c in range(ng):
        g[go + c] = NEVER
    if pf[i, 0] != PARALLEL:
        f = max(part_force(pf, i, ROOT, z, ROOT, u, w, tx, ty, scratch), 0.0)
        if active:
            part_guards(pf, i, ROOT, z, ROOT, u, w, f, g, go, tx, ty)
        return f
    if active and z[i, 1] > 0:
        g[go] = 1.0  # pending free-motion event
    f = 0.0
    for k in range(int(pf[i, 1])):
        b = 2 + 3 * k
        ob, zb, gk = int(pf[i, b]), int(pf[i, b + 1]), int(pf[i, b + 2])
        fk = part_force(pf, i, ob, z, zb, u, w, tx, ty, scratch)
        f = f + fk
        if active:
            part_guards(pf, i, ob, z, zb, u, w, fk, g, go + gk, tx, ty)
    return max(f, 0.0)


@njit(cache=True)
def series_code(pf, i, z):
    """A series' mode code for logs, ``z[i, 0]``."""
    oa, za = _member(pf, i, MEMBER_A)
    ob, zb = _member(pf, i, MEMBER_B)
    z[i, 0] = _mode_of(pf, i, oa, z, za) * SERIES_CODE + _mode_of(pf, i, ob, z, zb)


@njit(cache=True)
def tree_reset(pf, i, z, k, u, w, f, tx, ty, scratch):
    """The mode switch of instance ``i`` after its guard ``k`` fired at stroke ``u``, rate ``w`` and force
    ``f`` (edits ``z[i]``); returns the event code (:data:`EVENT_KINDS`), 0 for a guard without a
    transition. A series resets the member the guard belongs to at its stroke and rate of the split; a
    member that has just become rigid keeps that stroke. The composite families' ``reset`` and the compiled
    loop (``consists.kernel.solver.advance``) both call it."""
    if pf[i, 0] != SERIES:
        return node_reset(pf, i, ROOT, z, ROOT, k, u, w, f, tx, ty, scratch)
    ua, wa, ra, rb = series_strokes(pf, i, z, u, w, tx, ty, scratch)
    oa, za = _member(pf, i, MEMBER_A)
    ob, zb = _member(pf, i, MEMBER_B)
    kb = int(pf[i, 6])  # member B's first guard
    if k < kb:
        code = node_reset(pf, i, oa, z, za, k, ua, wa, f, tx, ty, scratch)
    else:
        code = node_reset(pf, i, ob, z, zb, k - kb, u - ua, w - wa, f, tx, ty, scratch)
    if node_rigid(pf, i, oa, z, za) and not ra:
        z[i, 1] = ua
    if node_rigid(pf, i, ob, z, zb) and not rb:
        z[i, 2] = u - ua
    series_code(pf, i, z)
    return code


@njit(cache=True)
def tree_engage(pf, i, z):
    """Instance ``i`` starts to be loaded from rest (its connection closed the slack): every part's own
    engage; a series forgets its members' frozen strokes."""
    if pf[i, 0] != SERIES:
        node_engage(pf, i, ROOT, z, ROOT)
        return
    oa, za = _member(pf, i, MEMBER_A)
    ob, zb = _member(pf, i, MEMBER_B)
    node_engage(pf, i, oa, z, za)
    node_engage(pf, i, ob, z, zb)
    z[i, 1] = z[i, 2] = 0.0
    series_code(pf, i, z)


# --- the composite families' loops over their instances (buffers.jit.KernelFamily) -----------------
@njit(cache=True)
def tree_instances(u, w, f, z, pf, tx, ty, ng):
    """Force and guards of every instance, ``(F, G)``."""
    n = u.size
    F, G, scratch = np.empty(n), np.empty((n, max(ng, 1))), np.empty(4)
    for i in range(n):
        F[i] = tree_force(pf, i, z, u[i], w[i], tx, ty, scratch)
        tree_guards(pf, i, z, u[i], w[i], f[i], G[i], ROOT, ng, ACTIVE, tx, ty, scratch)
    return F, G[:, :ng]


@njit(cache=True)
def tree_limits(u, z, pf, tx, ty):
    """Rest stroke, rigid mask and admissible interval of every instance."""
    n = u.size
    R, RG, LO, HI, scratch = np.empty(n), np.empty(n, dtype=np.bool_), np.empty(n), np.empty(n), np.empty(4)
    for i in range(n):
        R[i] = tree_rest(pf, i, z)
        RG[i] = tree_rigid(pf, i, z)
        LO[i], HI[i] = tree_bounds(pf, i, z, u[i], tx, ty, scratch)
    return R, RG, LO, HI


@njit(cache=True)
def tree_codes(pf, z):
    """Every instance's mode code for logs (:func:`parallel_code`, :func:`series_code`)."""
    for i in range(z.shape[0]):
        if pf[i, 0] == SERIES:
            series_code(pf, i, z)
        elif pf[i, 0] == PARALLEL:
            parallel_code(pf, i, ROOT, z, ROOT)


@njit(cache=True)
def series_members(u, w, z, pf, tx, ty):
    """Member A's stroke and rate of every series instance, ``(u_A, w_A)`` (:func:`series_strokes`)."""
    n = u.size
    ua, wa, scratch = np.empty(n), np.empty(n), np.empty(4)
    for i in range(n):
        ua[i], wa[i], _, _ = series_strokes(pf, i, z, u[i], w[i], tx, ty, scratch)
    return ua, wa


@njit(cache=True)
def path_shares(u, f, z, pf, tx, ty, k):
    """The force path ``k`` carries in every parallel instance (:func:`path_share`)."""
    n = u.size
    out, scratch = np.empty(n), np.empty(4)
    for i in range(n):
        out[i] = path_share(pf, i, ROOT, z, ROOT, u[i], f[i], k, tx, ty, scratch)
    return out


class TreeFamily(KernelFamily):
    """Mixin of the composite families (before ``Element``): force, guards, rest stroke, rigid mask and
    bounds of their instances from the tree above, the instances' blocks from the family's ``block``."""

    def _instances(self, u, w, f, z, pf, tx, ty):
        return tree_instances(u, w, f, z, pf, tx, ty, self.n_guards)

    _limits = staticmethod(tree_limits)

    def _with_codes(self, z):
        """``z`` with every instance's mode code for logs (a parallel's or a series', else left as it is)."""
        tree_codes(self.kernel_arrays()[0], z)
        return z

    def reset(self, i, k, u, w, f, z):
        pf, tx, ty = self.kernel_arrays()
        zc = self._zc(z)
        code = tree_reset(pf, int(i), zc, int(k), float(u), float(w), float(f), tx, ty, np.empty(4))
        if zc is not z:
            z[i] = zc[i]
        if code == 0:
            raise RuntimeError(f"{self.model}: no transition for guard {k} of instance {i}")
        return EVENT_KINDS[code]

    def engage(self, i, z):
        pf = self.kernel_arrays()[0]
        zc = self._zc(z)
        tree_engage(pf, int(i), zc)
        if zc is not z:
            z[i] = zc[i]

    def _arrays_for(self, u, w, z):
        """Arguments of the loops above for all instances (``u``, ``w`` broadcast, ``z`` contiguous)."""
        return self._vec(u), self._vec(w), self._zc(z), *self.kernel_arrays()
