"""Screw coupling with its draw gear (UIC / EN 15566 practice), acting in tension.

One car end: the draw gear spring (preload ``F0``, rate ``k_d``, travel ``T_d``) in series with this end's
share of the screw link (stiffness ``k_l``; two ends in series give the whole link). Equal force,
strokes add (docs/physics.md §2), so the end's characteristic is piecewise linear and elastic:

* ``F <= F0``: only the link stretches, ``u = F / k_l``;
* ``F0 < F <= F0 + k_d T_d``: ``u = F / k_l + (F - F0) / k_d``;
* beyond, the draw gear is solid and the link alone stretches further (slope ``k_l``).

The screw coupling's free play or tightening is the consist's ``slack_m``. When the force exceeds the
breaking load an ``overload`` event is logged (the coupling is not removed).
"""
from __future__ import annotations

import numpy as np
from pydantic import Field

from .base import Element, ElementParams, Num, NumOrInf, typical
from .curves import Tables, table
from .jit import KernelFamily, njit

ELASTIC, OVERLOAD = 0, 1
SCREW_COUPLING = 15  # its kind code in a parameter block (consists.kernel)


@njit(cache=True, inline="always")
def screw_force(pf, i, o, z, zo, u, w, tx, ty):
    """Force of instance ``i`` (block ``pf[i, o:]``, :meth:`ScrewCoupling.block`): its elastic curve."""
    return table(tx, ty, int(pf[i, o + 1]), int(pf[i, o + 2]), max(u, 0.0))


@njit(cache=True, inline="always")
def screw_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty):
    """Its guard into ``g[go]``: the elastic force reaches the breaking load (or falls back below it)."""
    fe = screw_force(pf, i, o, z, zo, u, w, tx, ty)
    g[go] = pf[i, o + 3] - fe if z[i, zo] == OVERLOAD else fe - pf[i, o + 3]


OVERLOAD_START, OVERLOAD_END = 8, 9  # event codes of screw_reset
EVENT_KINDS = {OVERLOAD_START: "overload", OVERLOAD_END: "overload_end"}


@njit(cache=True, inline="always")
def screw_reset(z, i, zo):
    """Its guard fired: the breaking load is reached (overload) or the force fell back below it (edits
    ``z[i, zo]``); returns the event's code (:data:`EVENT_KINDS`)."""
    if z[i, zo] == OVERLOAD:
        z[i, zo] = ELASTIC
        return OVERLOAD_END
    z[i, zo] = OVERLOAD
    return OVERLOAD_START


@njit(cache=True)
def _instances(u, w, f, z, pf, tx, ty):
    F = np.empty(u.size)
    G = np.empty((u.size, 1))
    for i in range(u.size):
        F[i] = screw_force(pf, i, 0, z, 0, u[i], w[i], tx, ty)
        screw_guards(pf, i, 0, z, 0, u[i], w[i], f[i], G[i], 0, tx, ty)
    return F, G


class ScrewCouplingParams(ElementParams):
    model: str = "screw_coupling"
    draw_gear_k_N_per_m: Num = Field(ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="draw gear spring rate")
    draw_gear_preload_N: Num = Field(0.0, ge=0, le=1e7, json_schema_extra=typical(0, 2e6), description="draw gear spring preload")
    draw_gear_travel_m: Num = Field(gt=0, le=5, json_schema_extra=typical(0.005, 0.5), description="draw gear spring travel")
    link_k_N_per_m: Num = Field(ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="this end's share of the screw link stiffness")
    breaking_load_N: NumOrInf(1e8) = Field(float("inf"), gt=0, allow_inf_nan=True, json_schema_extra=typical(1e3, 2e7), description="force at which an overload is logged")

    def curve(self):
        kl, kd, f0, td = self.link_k_N_per_m, self.draw_gear_k_N_per_m, self.draw_gear_preload_N, self.draw_gear_travel_m
        ft = f0 + kd * td
        u1 = f0 / kl
        u2 = ft / kl + td
        x, f = [0.0, u1, u2, u2 + 1.0], [0.0, f0, ft, ft + kl]
        if u1 == 0.0:
            x, f = x[1:], f[1:]
        return np.array(x), np.array(f)


class ScrewCoupling(KernelFamily, Element):
    model = "screw_coupling"
    Params = ScrewCouplingParams
    mode_names = {ELASTIC: "elastic", OVERLOAD: "overload"}
    n_guards = 1

    @classmethod
    def examples(cls):
        return [ScrewCouplingParams(draw_gear_k_N_per_m=8e6, draw_gear_preload_N=30e3, draw_gear_travel_m=0.06,
                                    link_k_N_per_m=150e6, breaking_load_N=850e3)]

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return True

    def __init__(self, params):
        super().__init__(params)
        cur = [p.curve() for p in self.params]
        self.F = Tables([c[0] for c in cur], [c[1] for c in cur])
        self.fb = np.minimum(self.col("breaking_load_N"), 1e15)

    def block(self, i: int, tabs) -> list[float]:
        """Kernel parameters of instance ``i``: kind, its curve's ``(start, length)``, the breaking load."""
        start, n = self.F.flat(i, tabs)
        return [float(SCREW_COUPLING), float(start), float(n), self.fb[i]]

    _instances = staticmethod(_instances)

    def reset(self, i, k, u, w, f, z):
        return EVENT_KINDS[screw_reset(z, int(i), 0)]

    def stored(self, u, z):
        return self.F.energy(np.maximum(u, 0.0))
