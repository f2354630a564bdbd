"""Deformation tube / crush element: elastic-perfectly-plastic (docs/physics.md §6, stage 2).

Elastic at ``ke`` up to the crush force ``Fp``, then crushes at constant ``Fp`` (irreversible plastic
set), unloads elastically at ``ke`` from wherever it stopped. ``ke = inf`` gives a rigid-plastic
element (perfectly plastic interface, verification V4): rigid below ``Fp``, a locked mode. When the
crush stroke is used up the element goes solid, continuous in force, and logs ``crush_exhausted``.
Closed form (V3): one car into a wall, crush ``m v^2/(2Fp) + Fp/(2ke)``, dissipated ``m v^2/2 - Fp^2/(2ke)``.
"""
from __future__ import annotations

import numpy as np
from pydantic import Field

from drawbar.buffers.base import NEVER, Element, ElementParams, Num, NumOrInf, typical

ELASTIC, PLASTIC, RIGID, FREE, SOLID = 0, 1, 2, 3, 4


class DeformationTubeParams(ElementParams):
    model: str = "deformation_tube"
    crush_force_N: Num = Field(gt=0, le=1e8, json_schema_extra=typical(1e3, 2e7), description="near-constant crush force Fp")
    elastic_stiffness_N_per_m: NumOrInf(1e11) = Field(float("inf"), ge=1, allow_inf_nan=True, json_schema_extra=typical(1e4, 5e9), description="ke; inf for rigid-plastic")
    crush_stroke_m: NumOrInf(10) = Field(float("inf"), gt=0, allow_inf_nan=True, json_schema_extra=typical(0.01, 2.0), description="plastic stroke available")
    k_solid_N_per_m: Num = Field(300e6, ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="stiffness once the stroke is used up")


class DeformationTube(Element):
    model = "deformation_tube"
    Params = DeformationTubeParams
    mode_names = {ELASTIC: "elastic", PLASTIC: "crushing", RIGID: "rigid", FREE: "free", SOLID: "exhausted"}
    n_guards = 2
    n_state = 2  # mode, plastic set (m)

    @classmethod
    def examples(cls):
        return [DeformationTubeParams(crush_force_N=300e3, elastic_stiffness_N_per_m=30e6, crush_stroke_m=0.5)]

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return True

    def __init__(self, params):
        super().__init__(params)
        self.fp = self.col("crush_force_N")
        ke = self.col("elastic_stiffness_N_per_m")
        self.rigid_plastic = ~np.isfinite(ke)
        self.ke = np.where(self.rigid_plastic, 1.0, ke)
        self.smax = np.minimum(self.col("crush_stroke_m"), 1e6)
        self.ks = self.col("k_solid_N_per_m")
        # elastic deflection at Fp (0 for rigid-plastic)
        self.ue = np.where(self.rigid_plastic, 0.0, self.fp / self.ke)

    def initial_state(self):
        z = np.zeros((self.n, self.n_state))
        z[:, 0] = np.where(self.rigid_plastic, PLASTIC, ELASTIC)
        return z

    def engage(self, i, z):
        z[i, 0] = PLASTIC if self.rigid_plastic[i] else ELASTIC  # the plastic set z[i, 1] stays

    def rest_stroke(self, z):
        return z[:, 1]

    def force(self, u, w, z):
        m, up = z[:, 0], z[:, 1]
        delta = np.maximum(u - (self.smax + self.ue), 0.0)
        return np.select(
            [m == ELASTIC, m == PLASTIC, m == SOLID],
            [self.ke * (u - up), self.fp, self.fp + self.ks * delta],
            0.0,
        )

    def rigid(self, z):
        return z[:, 0] == RIGID

    def bounds(self, u, z):
        return np.zeros(self.n), self.fp.copy()

    def guards(self, u, w, f, z):
        m, up = z[:, 0], z[:, 1]
        g0 = np.select(
            [m == ELASTIC, m == PLASTIC, m == RIGID, m == FREE, m == SOLID],
            # a relative 1e-10 of hysteresis on re-entering the crush from elastic: at a reversal the
            # set is chosen so that the force is exactly Fp, and round-off must not restart the crush
            [self.ke * (u - up) - self.fp * (1 + 1e-10), -w, f - self.fp, u - up, (self.smax + self.ue) - u],
        )
        g1 = np.select([m == PLASTIC, m == RIGID], [u - (self.smax + self.ue), -f], NEVER)
        return np.stack([g0, g1], axis=1)

    def reset(self, i, k, u, w, f, z):
        m = z[i, 0]
        if m == ELASTIC:
            z[i, 0] = PLASTIC
            return "crush_start"
        if m == PLASTIC:
            if k == 1:
                z[i, 0], z[i, 1] = SOLID, self.smax[i]
                return "crush_exhausted"
            z[i, 1] = u - self.ue[i]
            z[i, 0] = RIGID if self.rigid_plastic[i] else ELASTIC
            return "crush_stop"
        if m == RIGID:
            if k == 0:
                z[i, 0] = PLASTIC
                return "crush_start"
            z[i, 0] = FREE
            return "release"
        if m == FREE:
            z[i, 0] = PLASTIC
            return "crush_start"
        z[i, 0] = RIGID if self.rigid_plastic[i] else ELASTIC  # leaving solid on unloading
        z[i, 1] = self.smax[i]
        return "solid_released"

    def stored(self, u, z):
        m, up = z[:, 0], z[:, 1]
        el = 0.5 * self.ke * (u - up) ** 2
        pl = np.where(self.rigid_plastic, 0.0, 0.5 * self.fp * self.ue)
        delta = np.maximum(u - (self.smax + self.ue), 0.0)
        return np.select(
            [m == ELASTIC, m == PLASTIC, m == SOLID],
            [el, pl, pl + self.fp * delta + 0.5 * self.ks * delta**2],
            0.0,
        )
