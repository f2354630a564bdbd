"""Lowering a :class:`~consists.system.TrainSystem` into the flat arrays of the compiled kernel.

:func:`lower` returns ``None`` and a reason when a family cannot be lowered (not a ``KernelFamily``, or a
tree with more guards than the event location's buffer holds); the run then takes the reference path,
which calls the same models from Python. Layout:

* instances of every element group, in the connection set's group order: ``ik`` (kind, connection,
  role, first flat guard, then four columns of the kind: for a tree its guard count, whether it has a
  part that can lock and whether its force is independent of the stroke rate, else zeros), ``pf`` (each instance's own block, ``block``: kind code first, see
  :mod:`buffers.tree`), curve tables concatenated in ``tx``/``ty``;
* connections: ``front``, ``rear``, initial stroke offset ``x0d``, ``scale`` (units in series),
  ``off_c``, ``has_buff``;
* external forces, at most one of each lowered kind, with their index in the system's list
  (``ext_pos``: resistance, brakes, grade, curves, traction, dynamic brake; -1 when absent); the
  throttle schedules' current segments are dynamic (advanced at their scheduled times).

Mode states change only in the reference ``reset`` methods (Python); :class:`CompiledSystem` copies
them into the dynamic arrays ``D`` before the next evaluation (``sync``).
"""
from __future__ import annotations

import numpy as np

from drawbar.buffers.friction_real import FrictionReal
from drawbar.buffers.friction_theoretical import FrictionTheoretical
from drawbar.buffers.jit import FlatTables, KernelFamily
from drawbar.buffers.spring import Spring
from drawbar.consists.forces.common import speed_curves
from drawbar.consists.forces.curvature import CurveResistance
from drawbar.consists.forces.dynamic_brake import DynamicBrake
from drawbar.consists.forces.grade import GradeForce
from drawbar.consists.forces.pneumatic import PneumaticBrakes
from drawbar.consists.forces.resistance import RunningResistance
from drawbar.consists.forces.traction import Traction

from .elements import FRICTION_REAL, FRICTION_THEORETICAL, SPRING, TREE

_EXT_KINDS = (RunningResistance, PneumaticBrakes, GradeForce, CurveResistance, Traction, DynamicBrake)


MAX_TREE_GUARDS = 64  # the guard buffer of consists.kernel.rhs.guard_values
# the families the kernel evaluates directly (their own function in rhs); every other one as a tree
_DIRECT = {FrictionReal: FRICTION_REAL, Spring: SPRING, FrictionTheoretical: FRICTION_THEORETICAL}


def _lowered(e, tabs: FlatTables):
    """``(kind, pf rows, 4 integers per instance)`` of a family, or None: its instances' own blocks
    (``block``), evaluated directly or as trees of parts (:mod:`buffers.tree`)."""
    if not isinstance(e, KernelFamily):
        return None
    kind = _DIRECT.get(type(e), TREE)
    if kind == TREE and e.n_guards > MAX_TREE_GUARDS:
        return None
    pf = e.blocks(tabs)
    ik = np.zeros((e.n, 4), dtype=np.int64)
    if kind == TREE:  # its guard count, whether it has a part that locks (rhs asks only those), and whether
        # its force is independent of the stroke rate (rhs then computes its guards with its force)
        ik[:, 0] = e.n_guards
        ik[:, 1] = e.can_lock()
        ik[:, 2] = [type(e).is_rate_independent(p) for p in e.params]
    return kind, pf, ik


def lower(system):
    """``(P, reason)``: the static arrays of ``system``, or ``(None, why not)``."""
    conns = system.conns
    tabs = FlatTables()
    iks, pfs = [], []
    for key in conns._keys:
        g = conns.groups[key]
        lowered = _lowered(g.elem, tabs)
        if lowered is None:
            why = ("has no compiled kernel" if not isinstance(g.elem, KernelFamily)
                   else f"has more than {MAX_TREE_GUARDS} guards per instance")
            return None, f"element model {key!r} {why}"
        kind, pf, tab = lowered
        ik = np.zeros((g.elem.n, 8), dtype=np.int64)
        ik[:, 0] = kind
        ik[:, 1] = g.conn
        ik[:, 2] = g.role
        ik[:, 3] = conns.guard_slices[key].start + np.arange(g.elem.n) * g.elem.n_guards
        ik[:, 4:8] = tab
        iks.append(ik)
        pfs.append(pf)
    ni = sum(len(k) for k in iks)
    width = max((p.shape[1] for p in pfs), default=1)
    pf = np.zeros((ni, width))
    r = 0
    for p in pfs:
        pf[r : r + len(p), : p.shape[1]] = p
        r += len(p)
    ik = np.concatenate(iks) if iks else np.zeros((0, 8), dtype=np.int64)
    tx, ty = tabs.arrays()

    n, m = system.n, system.m
    ext_pos = np.full(len(_EXT_KINDS), -1, dtype=np.int64)
    found = {}
    for k, fe in enumerate(system.external):
        kinds = [q for q, cls in enumerate(_EXT_KINDS) if type(fe) is cls]
        if not kinds:
            return None, f"external force {type(fe).__name__} has no compiled kernel"
        q = kinds[0]
        if ext_pos[q] >= 0:
            return None, f"more than one {type(fe).__name__}: the kernel takes one of each"
        ext_pos[q] = k
        found[q] = fe
    res = np.zeros((n, 3))
    if 0 in found:
        fe = found[0]
        res[:] = np.stack([np.broadcast_to(fe.A, n), np.broadcast_to(fe.B, n), np.broadcast_to(fe.C, n)], axis=1)
    br_body = np.zeros(0, dtype=np.int64)
    br_par = np.zeros((0, 4))
    br_mu = np.zeros((0, 2), dtype=np.int64)
    mu_x, mu_y = np.array([0.0, 1.0]), np.array([1.0, 1.0])
    ra = np.zeros((0, 0))
    rd = np.zeros((0, 0))
    rT = np.ones((0, 0))
    if 1 in found:  # the brakes' own arrays (consists/forces/pneumatic.py)
        fe = found[1]
        br_body = fe.bodies.astype(np.int64)
        br_par = np.stack([fe.full, fe.l0, fe.eps, fe.mu0], axis=1)  # .., friction at rest
        br_mu, mu_x, mu_y = fe.mu_tab, fe.mu_x, fe.mu_y
        ra, rd, rT = fe.ra, fe.rd, fe.rT

    def profile(q, scale_attr, values_attr):
        if q not in found:
            return np.zeros((n, 2)), 0.0, np.zeros(0), np.zeros(0)
        fe = found[q]
        return (np.stack([np.broadcast_to(getattr(fe, scale_attr), n), np.broadcast_to(fe.length, n)], axis=1),
                float(fe.offset), fe.starts.astype(float), np.asarray(getattr(fe, values_attr), float))

    curves = FlatTables()  # effort curves of traction and dynamic brake, np.interp semantics

    def effort(q):
        if q not in found:
            return np.zeros(0, dtype=np.int64), np.zeros((0, 2), dtype=np.int64)
        fe = found[q]
        return fe.bodies.astype(np.int64), speed_curves(fe.curves, curves)

    tr_body, tr_tab = effort(4)
    tr_par = (np.stack([found[4].power, found[4].cap], axis=1).astype(float) if 4 in found else np.zeros((0, 2)))
    db_body, db_tab = effort(5)
    cx, cy = curves.arrays()
    gr = profile(2, "mg", "grade")
    cu = profile(3, "mgk", "curvature")
    x0d = (system.x0[system.rear] - system.x0[system.front]).astype(float)
    buff_inst, draft_inst = side_instances(conns)
    gmap = guard_map(conns)
    P = (n, m, system.ny, conns.n_guards, ik, pf, tx, ty, system.front.astype(np.int64),
         system.rear.astype(np.int64), x0d, conns.scale.astype(float), conns.off_c.astype(float),
         conns.has_buff.copy(), system.minv.astype(float), ext_pos, res, br_body, br_par, br_mu,
         mu_x, mu_y, ra, rd, rT, *gr, *cu, gmap, buff_inst, draft_inst,
         tr_body, tr_par, tr_tab, db_body, db_tab, cx, cy, *air_tables(found.get(1), system.q0))
    return P, ""


def side_instances(conns) -> tuple[np.ndarray, np.ndarray]:
    """The instance serving the buff and the draft side of each connection (-1: none)."""
    m = conns.m
    buff_inst = np.full(m, -1, dtype=np.int64)
    draft_inst = np.full(m, -1, dtype=np.int64)
    first = {}
    start = 0
    for key in conns._keys:
        first[key] = start
        start += conns.groups[key].elem.n
    for j in range(m):
        if conns.buff_ref[j] is not None:
            buff_inst[j] = first[conns.buff_ref[j][0]] + conns.buff_ref[j][1]
        if conns.draft_ref[j] is not None:
            draft_inst[j] = first[conns.draft_ref[j][0]] + conns.draft_ref[j][1]
    return buff_inst, draft_inst


def guard_map(conns) -> np.ndarray:
    """Flat guard -> ``(instance, column)``; ``(-1, 0 or 1)`` for the connection wrapper's guards."""
    m = conns.m
    gmap = np.zeros((conns.n_guards, 2), dtype=np.int64)
    gmap[: 2 * m, 0] = -1
    gmap[: 2 * m, 1] = np.tile([0, 1], m)
    start = 0
    for key in conns._keys:
        g = conns.groups[key]
        for i in range(g.elem.n):
            for c in range(g.elem.n_guards):
                gmap[conns.guard_slices[key].start + i * g.elem.n_guards + c] = (start + i, c)
        start += g.elem.n
    return gmap


def air_tables(brakes, q0: int) -> tuple:
    """The pneumatic brake pipe's static arrays (``forces.brake_pipe.BrakePipeAir.tables``), each
    braked vehicle's distributor (-1: not on a pneumatic pipe) and where the pipe's states start in
    ``y``; empty arrays of the same types without a pneumatic pipe."""
    air = brakes.air if brakes is not None else None
    if air is None:
        nb = brakes.nb if brakes is not None else 0
        i0, f0 = np.zeros(0, dtype=np.int64), np.zeros(0)
        return (f0, np.zeros((0, 2), dtype=np.int64), np.zeros((0, 4)), i0, np.zeros((0, 7)), i0, np.zeros((0, 5)),
                i0, np.zeros((0, 8)), i0, f0, 1.0, np.full(nb, -1, dtype=np.int64), q0)
    return (*air.tables(), brakes.air_dist.astype(np.int64), q0)


def air_dynamic(brakes) -> tuple:
    """The pipe's discrete states: valve segments and positions, vents, distributors."""
    air = brakes.air if brakes is not None else None
    if air is None:
        return np.zeros((0, 3)), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.bool_)
    return air.segments(), air.modes(), air.vent_open.copy(), air.dist_on.copy()


def schedule_segments(schedules) -> np.ndarray:
    """``(start, level at start, slope)`` of each schedule's current segment (``forces.common.Schedule``)."""
    out = np.zeros((len(schedules), 3))
    for i, sc in enumerate(schedules):
        k = sc.seg
        out[i] = sc.starts[k], sc.c0[k], sc.slope[k]
    return out
