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
from drawbar.buffers.jit import KernelFamily, njit

ELASTIC, PLASTIC, RIGID, FREE, SOLID = 0, 1, 2, 3, 4
DEFORMATION_TUBE = 22  # its kind code in a parameter block (consists.kernel, buffers.tree)
_HYST = 1e-10  # relative hysteresis of re-entering the crush from elastic (below)


@njit(cache=True, inline="always")
def tube_force(pf, i, o, z, zo, u):
    """Force of instance ``i`` (block ``pf[i, o:o+7]``, :meth:`DeformationTube.block`: kind, ``Fp, ke,
    s_max, k_solid, ue = Fp/ke``, rigid-plastic; state ``z[i, zo:zo+2]``: mode, plastic set): elastic from the set,
    ``Fp`` while crushing, solid beyond the crush stroke; 0 rigid (a constraint force) or free."""
    m = z[i, zo]
    if m == ELASTIC:
        return pf[i, o + 2] * (u - z[i, zo + 1])
    if m == PLASTIC:
        return pf[i, o + 1]
    if m == SOLID:
        return pf[i, o + 1] + pf[i, o + 4] * max(u - (pf[i, o + 3] + pf[i, o + 5]), 0.0)
    return 0.0


@njit(cache=True, inline="always")
def tube_guards(pf, i, o, z, zo, u, w, f, g, go):
    """Its 2 guards into ``g[go:go+2]`` (``f``: the force it carries, the constraint force when rigid):
    0 crush starts (elastic, rigid, free) / stops (crushing) / solid released, 1 crush stroke used up
    (crushing) or the rigid element pulled (``-f``)."""
    fp, ke, smax, ue = pf[i, o + 1], pf[i, o + 2], pf[i, o + 3], pf[i, o + 5]
    m = z[i, zo]
    up = z[i, zo + 1]
    g1 = NEVER
    if m == ELASTIC:
        # at a reversal the set is chosen so that the force is exactly Fp: round-off must not restart the crush
        g0 = ke * (u - up) - fp * (1 + _HYST)
    elif m == PLASTIC:
        g0 = -w
        g1 = u - (smax + ue)
    elif m == RIGID:
        g0 = f - fp
        g1 = -f
    elif m == FREE:
        g0 = u - up
    else:
        g0 = (smax + ue) - u
    g[go], g[go + 1] = g0, g1


@njit(cache=True, inline="always")
def tube_rest(z, i, zo):
    """Stroke at which the force is back to zero: the plastic set."""
    return z[i, zo + 1]


@njit(cache=True, inline="always")
def tube_bounds(pf, i, o):
    """Admissible force of a rigid (rigid-plastic, not crushing) tube: 0 to ``Fp``."""
    return 0.0, pf[i, o + 1]


CRUSH_START, CRUSH_EXHAUSTED, CRUSH_STOP, RELEASE, SOLID_RELEASED = 41, 42, 43, 44, 45  # codes of tube_reset
EVENT_KINDS = {CRUSH_START: "crush_start", CRUSH_EXHAUSTED: "crush_exhausted", CRUSH_STOP: "crush_stop",
               RELEASE: "release", SOLID_RELEASED: "solid_released"}


@njit(cache=True, inline="always")
def tube_engage(pf, i, o, z, zo):
    """A fresh contact: crushing at once when rigid-plastic, else elastic; the plastic set stays."""
    z[i, zo] = PLASTIC if pf[i, o + 6] > 0 else ELASTIC


@njit(cache=True, inline="always")
def tube_reset(pf, i, o, z, zo, k, u):
    """The mode switch after guard ``k`` fired at stroke ``u`` (edits ``z[i, zo:zo+2]``); returns the
    event's code (:data:`EVENT_KINDS`). The family's ``reset`` and the compiled tree both call it."""
    smax, ue, rigid_plastic = pf[i, o + 3], pf[i, o + 5], pf[i, o + 6] > 0
    m = z[i, zo]
    if m == ELASTIC:
        z[i, zo] = PLASTIC
        return CRUSH_START
    if m == PLASTIC:
        if k == 1:
            z[i, zo], z[i, zo + 1] = SOLID, smax
            return CRUSH_EXHAUSTED
        z[i, zo + 1] = u - ue
        z[i, zo] = RIGID if rigid_plastic else ELASTIC
        return CRUSH_STOP
    if m == RIGID:
        if k == 0:
            z[i, zo] = PLASTIC
            return CRUSH_START
        z[i, zo] = FREE
        return RELEASE
    if m == FREE:
        z[i, zo] = PLASTIC
        return CRUSH_START
    z[i, zo] = RIGID if rigid_plastic else ELASTIC  # leaving solid on unloading
    z[i, zo + 1] = smax
    return SOLID_RELEASED


@njit(cache=True)
def _instances(u, w, f, z, pf, tx, ty):
    F = np.empty(u.size)
    G = np.empty((u.size, 2))
    for i in range(u.size):
        F[i] = tube_force(pf, i, 0, z, 0, u[i])
        tube_guards(pf, i, 0, z, 0, u[i], w[i], f[i], G[i], 0)
    return F, G


@njit(cache=True)
def _limits(u, z, pf, tx, ty):
    n = z.shape[0]
    R, RG, LO, HI = np.empty(n), np.empty(n, dtype=np.bool_), np.empty(n), np.empty(n)
    for i in range(n):
        R[i] = tube_rest(z, i, 0)
        RG[i] = z[i, 0] == RIGID
        LO[i], HI[i] = tube_bounds(pf, i, 0)
    return R, RG, LO, HI


class DeformationTubeParams(ElementParams):
    model: str = "deformation_tube"
    crush_force_N: Num = Field(gt=0, le=1e8, json_schema_extra=typical(1e3, 2e7), description="near-constant crush force Fp")
    elastic_stiffness_N_per_m: NumOrInf(1e11) = Field(float("inf"), ge=1, allow_inf_nan=True, json_schema_extra=typical(1e4, 5e9), description="ke; inf for rigid-plastic")
    crush_stroke_m: NumOrInf(10) = Field(float("inf"), gt=0, allow_inf_nan=True, json_schema_extra=typical(0.01, 2.0), description="plastic stroke available")
    k_solid_N_per_m: Num = Field(300e6, ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="stiffness once the stroke is used up")


class DeformationTube(KernelFamily, Element):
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

    def can_lock(self):
        return self.rigid_plastic.copy()  # rigid below the crush force, a locked mode

    def initial_state(self):
        z = np.zeros((self.n, self.n_state))
        z[:, 0] = np.where(self.rigid_plastic, PLASTIC, ELASTIC)
        return z

    def engage(self, i, z):
        tube_engage(self.kernel_arrays()[0], int(i), 0, z, 0)

    def block(self, i: int, tabs=None) -> list[float]:
        """Kernel parameters of instance ``i``: kind, ``Fp, ke, s_max, k_solid``, elastic deflection at ``Fp``,
        rigid-plastic (1) or not (0)."""
        return [float(DEFORMATION_TUBE), self.fp[i], self.ke[i], self.smax[i], self.ks[i], self.ue[i],
                float(self.rigid_plastic[i])]

    _instances = staticmethod(_instances)
    _limits = staticmethod(_limits)

    def reset(self, i, k, u, w, f, z):
        return EVENT_KINDS[tube_reset(self.kernel_arrays()[0], int(i), 0, z, 0, int(k), float(u))]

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
