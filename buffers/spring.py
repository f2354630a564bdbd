"""Spring buffer (弹簧缓冲器): ``F = F0 + k u`` on loading and unloading alike (docs/physics.md §3.1).

The preload ``F0`` is reached over a short initial segment of the solid stiffness (``F = k_solid u``
until it meets ``F0 + k u``), so that closing the slack onto a preloaded gear gives a steep but
continuous force instead of an impulse. An optional viscous term ``c w`` adds a little damping; the
force never pulls (a buffer only pushes). Beyond ``travel_m`` the gear goes solid, continuous in force.
"""
from __future__ import annotations

import numpy as np
from pydantic import Field

from .base import NEVER, Element, ElementParams, SolidStopModes, Num, NumOrInf, typical
from .jit import KernelFamily, njit

ELASTIC, SOLID = 0, 1
SPRING = 2  # its kind code in a parameter block (consists.kernel)


@njit(cache=True, inline="always")
def spring(pf, i, o, z, zo, u, w, g, go, active):
    """``F = F0 + k u`` with its preload ramp and solid stop, clamped at 0; its guard (bottoming, or
    back below the travel when solid) into ``g[go]``. Parameters in the block ``pf[i, o:o+8]``
    (:meth:`Spring.block`), mode in ``z[i, zo]``."""
    k, f0, c, T = pf[i, o + 1], pf[i, o + 2], pf[i, o + 3], pf[i, o + 4]
    ks, u_pre, f_travel = pf[i, o + 5], pf[i, o + 6], pf[i, o + 7]
    solid = z[i, zo] == SOLID
    if solid:
        f_el = f_travel + ks * max(u - T, 0.0)
    elif u < u_pre:
        f_el = ks * u
    else:
        f_el = f0 + k * u
    if active:
        g[go] = T - u if solid else u - T
    else:
        g[go] = NEVER
    return max(f_el + c * w, 0.0)


@njit(cache=True)
def _instances(u, w, f, z, pf, tx, ty):
    F = np.empty(u.size)
    G = np.empty((u.size, 1))
    for i in range(u.size):
        F[i] = spring(pf, i, 0, z, 0, u[i], w[i], G[i], 0, True)
    return F, G


class SpringParams(ElementParams):
    model: str = "spring"
    k_N_per_m: Num = Field(ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="spring rate")
    preload_N: Num = Field(0.0, ge=0, le=1e7, json_schema_extra=typical(0, 2e6), description="initial force F0")
    c_Ns_per_m: Num = Field(0.0, ge=0, le=1e8, json_schema_extra=typical(0, 1e6), description="optional viscous damping")
    travel_m: NumOrInf(5) = Field(float("inf"), gt=0, allow_inf_nan=True, json_schema_extra=typical(0.005, 0.5), description="stroke at which the gear goes solid")
    k_solid_N_per_m: Num = Field(200e6, ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="stiffness once solid (coupler/carbody)")


class Spring(KernelFamily, SolidStopModes, Element):
    model = "spring"
    Params = SpringParams
    mode_names = {ELASTIC: "elastic", SOLID: "solid"}
    linear = True

    @classmethod
    def examples(cls):
        return [SpringParams(k_N_per_m=20e6), SpringParams(k_N_per_m=10e6, preload_N=50e3, c_Ns_per_m=2e4, travel_m=0.06)]

    def __init__(self, params):
        super().__init__(params)
        self.k = self.col("k_N_per_m")
        self.f0 = self.col("preload_N")
        self.c = self.col("c_Ns_per_m")
        self.travel = self.T = np.minimum(self.col("travel_m"), 1e6)  # finite for arithmetic
        self.ks = self.col("k_solid_N_per_m")
        # end of the preload ramp: ks u = F0 + k u
        self.u_pre = np.where(self.f0 > 0, self.f0 / np.maximum(self.ks - self.k, 1e-9), 0.0)
        if np.any((self.f0 > 0) & (self.ks <= self.k)):
            raise ValueError("spring: k_solid_N_per_m must exceed k_N_per_m when a preload is given")
        self.f_travel = self._elastic(self.travel)
        self.e_travel = self._elastic_energy(self.travel)

    def _elastic(self, u):
        return np.where(u < self.u_pre, self.ks * u, self.f0 + self.k * u)

    def _elastic_energy(self, u):
        up = self.u_pre
        ramp = 0.5 * self.ks * np.minimum(u, up) ** 2
        beyond = np.maximum(u - up, 0.0)
        e = ramp + (self.f0 + self.k * up) * beyond + 0.5 * self.k * beyond**2
        return np.where(np.isfinite(u), e, np.inf)

    def block(self, i: int, tabs=None) -> list[float]:
        """Kernel parameters of instance ``i``: kind, ``k, F0, c, travel, k_solid``, end of the ramp, force
        at the travel."""
        return [float(SPRING), self.k[i], self.f0[i], self.c[i], self.travel[i], self.ks[i], self.u_pre[i],
                self.f_travel[i]]

    _instances = staticmethod(_instances)

    def stored(self, u, z):
        solid = z[:, 0] == SOLID
        delta = np.where(solid, np.maximum(u - self.travel, 0.0), 0.0)
        e_solid = np.where(solid, self.e_travel, 0.0) + self.f_travel * delta + 0.5 * self.ks * delta**2
        return np.where(solid, e_solid, self._elastic_energy(np.where(solid, 0.0, u)))

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return p.c_Ns_per_m == 0

    def describe(self, u, z):
        """Stored energy; an undamped spring dissipates nothing (a damped one: not known here)."""
        st = self.stored(u, z)
        return [[{"part": self.model, "kind": self.model, "stored_J": float(st[i]),
                  "dissipated_J": 0.0 if self.c[i] == 0 else None}] for i in range(self.n)]

    def damping_Ns_per_m(self):
        return self.c.copy()

    def stiffness_N_per_m(self):
        if np.any(self.f0 > 0):
            raise NotImplementedError("a preloaded spring is not linear")
        return self.k.copy()
