"""Shear-off device on its own: a stiff elastic link (the coupler's bracket) that releases for good when
its force reaches the shear force (docs/physics.md §6, stage 3). After release it carries nothing, whatever the
stroke: the coupler is pushed back out of the load path. The elastic energy held at release,
``Fs^2/(2k)``, is lost with the fracture (counted as dissipated). In a coupler the full stack
``coupler_stack`` (gear + tube + shear-off) is usually what is wanted.
"""
from __future__ import annotations

import numpy as np
from pydantic import Field

from drawbar.buffers.base import NEVER, Element, ElementParams, Num, typical
from drawbar.buffers.composite import BIG
from drawbar.buffers.jit import KernelFamily, njit, rest_only

HOLDING, SHEARED = 0, 1
SHEAR_OFF = 23  # its kind code in a parameter block (consists.kernel, buffers.tree)


@njit(cache=True, inline="always")
def shear_force(pf, i, o, z, zo, u):
    """Force of instance ``i`` (block ``pf[i, o:o+3]``: kind, ``F_s``, ``k``; mode ``z[i, zo]``): ``k u``
    until it shears, then nothing."""
    return 0.0 if z[i, zo] == SHEARED else pf[i, o + 2] * u


@njit(cache=True, inline="always")
def shear_guards(pf, i, o, z, zo, f, g, go):
    """Its guard into ``g[go]``: the force it carries reaches ``F_s`` (never again once sheared)."""
    g[go] = NEVER if z[i, zo] == SHEARED else f - pf[i, o + 1]


@njit(cache=True, inline="always")
def shear_rest(z, i, zo):
    """Back at zero force at no stroke; once sheared, never (it carries nothing)."""
    return BIG if z[i, zo] == SHEARED else 0.0


SHEARED_OFF = 51  # the event code of shear_reset
EVENT_KINDS = {SHEARED_OFF: "shear_off"}


@njit(cache=True, inline="always")
def shear_reset(pf, i, o, z, zo, u):
    """It shears at stroke ``u``: the elastic energy it held is released (kept in ``z[i, zo + 1]``, J)."""
    z[i, zo + 1] = 0.5 * pf[i, o + 2] * u**2
    z[i, zo] = SHEARED
    return SHEARED_OFF


@njit(cache=True)
def _instances(u, w, f, z, pf, tx, ty):
    F = np.empty(u.size)
    G = np.empty((u.size, 1))
    for i in range(u.size):
        F[i] = shear_force(pf, i, 0, z, 0, u[i])
        shear_guards(pf, i, 0, z, 0, f[i], G[i], 0)
    return F, G


@njit(cache=True)
def _limits(u, z, pf, tx, ty):
    n = z.shape[0]
    R = np.empty(n)
    for i in range(n):
        R[i] = shear_rest(z, i, 0)
    return rest_only(R)


class ShearOffParams(ElementParams):
    model: str = "shear_off"
    shear_force_N: Num = Field(gt=0, le=1e8, json_schema_extra=typical(1e3, 2e7), description="release force")
    stiffness_N_per_m: Num = Field(500e6, ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="elastic stiffness until release")


class ShearOff(KernelFamily, Element):
    model = "shear_off"
    Params = ShearOffParams
    mode_names = {HOLDING: "holding", SHEARED: "sheared"}
    n_guards = 1
    n_state = 2  # mode, energy released (J)

    @classmethod
    def examples(cls):
        return [ShearOffParams(shear_force_N=400e3, stiffness_N_per_m=50e6)]

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return True

    def __init__(self, params):
        super().__init__(params)
        self.fs = self.col("shear_force_N")
        self.k = self.col("stiffness_N_per_m")

    def engage(self, i, z):
        pass  # a sheared device stays sheared

    def block(self, i: int, tabs=None) -> list[float]:
        """Kernel parameters of instance ``i``: kind, shear force, stiffness."""
        return [float(SHEAR_OFF), self.fs[i], self.k[i]]

    _instances = staticmethod(_instances)
    _limits = staticmethod(_limits)

    def reset(self, i, k, u, w, f, z):
        return EVENT_KINDS[shear_reset(self.kernel_arrays()[0], int(i), 0, z, 0, float(u))]

    def stored(self, u, z):
        return np.where(z[:, 0] == SHEARED, 0.0, 0.5 * self.k * u**2)

    def describe(self, u, z):
        st = self.stored(u, z)
        return [[{"part": "shear_off", "kind": "shear_off", "stored_J": float(st[i]), "dissipated_J": float(z[i, 1]),
                  "sheared": bool(z[i, 0] == SHEARED)}] for i in range(self.n)]
