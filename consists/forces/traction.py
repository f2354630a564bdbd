"""Locomotive traction: ``F = min(c(t) min(F_curve(|v|), P / |v|), mu_a m g)`` in the travel direction.

``F_curve`` is the tractive-effort curve (linear between points), ``P`` the power at the rail, ``mu_a``
the adhesion coefficient (docs/physics.md §4.4; e.g. HXD1 700 kN starting at mu = 0.39, 9.6 MW,
docs/data-sources.md §2.2). The throttle ``c(t)`` follows a notch schedule; with ``ramp_N_per_s`` it
moves between notches at that rate of effort (related to the curve's maximum), as a driver or
the traction control would (e.g. 20 kN/s in the open LTD code, data-sources §2.2).
"""
from __future__ import annotations

import numpy as np

from drawbar.buffers.curves import interp
from drawbar.buffers.jit import FlatTables, njit
from drawbar.consists.system import ExternalForce

from .common import G_MPS2, Schedule, per_body, speed_curves


@njit(cache=True, inline="always")
def tractive_effort(c, v_abs, power, cap, tx, ty, start, length):
    """``min(c min(F_curve(|v|), P / |v|), mu_a m g)`` of one locomotive at throttle ``c``: its curve
    ``(start, length)`` in the flat tables ``tx, ty`` (:func:`common.speed_curves`), ``power`` or inf,
    ``cap`` the adhesion limit or inf."""
    f = interp(tx, ty, start, length, v_abs)
    p_lim = power / max(v_abs, 1e-9) if np.isfinite(power) else np.inf
    return min(c * min(f, p_lim), cap)


@njit(cache=True, error_model="numpy")
def _efforts(c, v_abs, power, cap, tab, tx, ty):
    out = np.empty(c.size)
    for q in range(c.size):
        out[q] = tractive_effort(c[q], v_abs[q], power[q], cap[q], tx, ty, tab[q, 0], tab[q, 1])
    return out


class Traction(ExternalForce):
    name = "traction"

    def __init__(self, n: int, bodies: list[int], curves: list[tuple[np.ndarray, np.ndarray]],
                 power_W: list[float | None], adhesion_N: list[float | None], schedules: list[Schedule]):
        self.n = n
        self.bodies = np.asarray(bodies, dtype=int)
        self.curves = curves
        self.power = np.array([np.inf if p is None else p for p in power_W], dtype=float)
        self.cap = np.array([np.inf if a is None else a for a in adhesion_N], dtype=float)
        self.schedules = schedules
        self.schedule_s = sorted({t for s in schedules for t in s.times})
        tabs = FlatTables()
        self._tab = speed_curves(curves, tabs)
        self._tx, self._ty = tabs.arrays()

    def effort_N(self, c: np.ndarray, v_abs: np.ndarray) -> np.ndarray:
        """Effort of each locomotive at throttle ``c`` and speeds ``v_abs``."""
        k = self.bodies.size
        return _efforts(per_body(c, k), per_body(v_abs, k), self.power, self.cap, self._tab, self._tx, self._ty)

    def force(self, t, x, v):
        out = np.zeros(self.n)
        c = np.array([s.value(t) for s in self.schedules])
        out[self.bodies] = self.effort_N(c, np.abs(v[self.bodies]))
        return out

    def on_schedule(self, t):
        for s in self.schedules:
            s.advance(t)
        return "throttle"


def adhesion_limit_N(mu: float | None, mass_kg: float) -> float | None:
    return None if mu is None else mu * mass_kg * G_MPS2
