"""Dynamic (electric) brake: ``F = c(t) F_db(|v|)`` opposing motion, from a braking-effort curve.

E.g. HXD1 461 kN up to 75 km/h falling to 288 kN at 120 km/h; SD70ACe 472 kN (docs/data-sources.md
§2.2). The curve should fall to zero at standstill (a dynamic brake cannot hold a train); the
direction fades out below ~1 cm/s as for the resistances.
"""
from __future__ import annotations

import numpy as np

from drawbar.buffers.curves import interp
from drawbar.buffers.jit import FlatTables, njit
from drawbar.consists.system import ExternalForce

from .common import Schedule, soft_sign, speed_curves


@njit(cache=True, inline="always")
def dynamic_brake_force(c, v, tx, ty, start, length):
    """``-c F_db(|v|) sgn(v)`` of one locomotive at level ``c`` (sign soft): its braking-effort curve
    ``(start, length)`` in the flat tables ``tx, ty`` (:func:`common.speed_curves`)."""
    return -c * interp(tx, ty, start, length, abs(v)) * soft_sign(v)


@njit(cache=True, error_model="numpy")
def _forces(c, v, tab, tx, ty):
    out = np.empty(c.size)
    for q in range(c.size):
        out[q] = dynamic_brake_force(c[q], v[q], tx, ty, tab[q, 0], tab[q, 1])
    return out


class DynamicBrake(ExternalForce):
    name = "dynamic_brake"

    def __init__(self, n: int, bodies: list[int], curves: list[tuple[np.ndarray, np.ndarray]],
                 schedules: list[Schedule]):
        self.n = n
        self.bodies = np.asarray(bodies, dtype=int)
        self.curves = curves
        self.schedules = schedules
        self.schedule_s = sorted({t for s in schedules for t in s.times})
        tabs = FlatTables()
        self._tab = speed_curves(curves, tabs)
        self._tx, self._ty = tabs.arrays()

    def force(self, t, x, v):
        out = np.zeros(self.n)
        c = np.array([s.value(t) for s in self.schedules], dtype=float)
        out[self.bodies] = _forces(c, np.ascontiguousarray(v[self.bodies], dtype=float), self._tab, self._tx, self._ty)
        return out

    def on_schedule(self, t):
        for s in self.schedules:
            s.advance(t)
        return "dynamic_brake"
