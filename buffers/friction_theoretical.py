"""Friction buffer, theoretical characteristic (摩擦缓冲器理论特性), docs/physics.md §3.2.

Loading ``F = kL u`` while the stroke grows, unloading ``F = kU u`` while it shrinks. At a reversal the
wedges stick: the gear is *locked* (a rigid mode, not a stiff spring) and carries whatever force the
train imposes until that force reaches the other line; so the transition is exactly vertical.
Absorption ratio ``eta = 1 - kU/kL``. Beyond ``travel_m`` the gear goes solid, continuous in force.
"""
from __future__ import annotations

import numpy as np
from pydantic import Field, model_validator

from .base import NEVER, Element, ElementParams, Num, NumOrInf, typical
from .jit import KernelFamily, njit

LOADING, UNLOADING, LOCKED, SOLID = 0, 1, 2, 3
# Stroke-rate dead band of the reversal guards: a gear that has just unlocked starts at w = 0, and
# round-off (~1e-15 m/s) must not lock it again at once (lock/unlock ping-pong under a steady load).
W_EPS_MPS = 1e-9


FRICTION_THEORETICAL = 3  # its kind code in a parameter block (consists.kernel, buffers.tree)


@njit(cache=True, inline="always")
def friction_theoretical(pf, i, o, z, zo, u, w, g, go, active):
    """Force of instance ``i`` (its block ``pf[i, o:o+6]``, :meth:`FrictionTheoretical.block`: kind, ``kL,
    kU, travel, k_solid, force at the travel``; its mode ``z[i, zo]``) and, if ``active``, its 2 guards
    into ``g[go:go+2]``: 0 the reversal (or, solid, back below the travel while unloading), 1 bottoming.
    A locked gear's guards need its constraint force: :func:`locked_guards`."""
    kL, kU, T, ks, f_bottom = pf[i, o + 1], pf[i, o + 2], pf[i, o + 3], pf[i, o + 4], pf[i, o + 5]
    m = z[i, zo]
    g0 = g1 = NEVER
    if m == SOLID:
        f = f_bottom + ks * max(u - T, 0.0)
        # released when back below the travel *and* unloading (a stroke that only grazes below the
        # travel while still compressing stays solid: releasing it would need a lock at once, at a
        # non-zero stroke rate)
        g0 = min(T - u, -w - W_EPS_MPS)
    else:
        f = (kU if m == UNLOADING else kL) * u
        if m == LOADING:
            g0, g1 = -w - W_EPS_MPS, u - T
        else:
            g0 = w - W_EPS_MPS
    if active:
        g[go], g[go + 1] = g0, g1
    else:
        g[go], g[go + 1] = NEVER, NEVER
    return f


@njit(cache=True, inline="always")
def bounds(pf, i, o, u):
    """Admissible force interval of a locked gear: between the unloading and the loading line."""
    return pf[i, o + 2] * u, pf[i, o + 1] * min(u, pf[i, o + 3])


@njit(cache=True, inline="always")
def locked_guards(pf, i, o, u, f, g, go):
    """The guards of a locked gear carrying the constraint force ``f``: 0 it reaches the loading line
    (unlocks loading), 1 the unloading line."""
    lo, hi = bounds(pf, i, o, u)
    g[go], g[go + 1] = f - hi, lo - f


@njit(cache=True, inline="always")
def carried_guards(pf, i, o, z, zo, u, w, f, g, go):
    """Its 2 guards into ``g[go:go+2]`` given the force it carries ``f`` (a locked gear's constraint force);
    returns its force."""
    force = friction_theoretical(pf, i, o, z, zo, u, w, g, go, True)
    if z[i, zo] == LOCKED:
        locked_guards(pf, i, o, u, f, g, go)
    return force


LOCK, UNLOCK_LOADING, UNLOCK_UNLOADING, BOTTOMING, SOLID_RELEASED = 11, 12, 13, 14, 15  # reset codes
EVENT_KINDS = {LOCK: "lock", UNLOCK_LOADING: "unlock_loading", UNLOCK_UNLOADING: "unlock_unloading",
               BOTTOMING: "bottoming", SOLID_RELEASED: "solid_released"}


@njit(cache=True, inline="always")
def friction_theoretical_reset(z, i, zo, k):
    """The mode switch of instance ``i`` after its guard ``k`` fired (edits ``z[i, zo]``); returns the
    event's code (:data:`EVENT_KINDS`). The family's ``reset`` and the compiled loop both call it."""
    m = z[i, zo]
    if m == LOCKED:
        z[i, zo] = LOADING if k == 0 else UNLOADING
        return UNLOCK_LOADING if k == 0 else UNLOCK_UNLOADING
    if m == LOADING and k == 1:
        z[i, zo] = SOLID
        return BOTTOMING
    if m == SOLID:
        # back at the travel limit while unloading (w < 0): the wedges slip at once onto the unloading
        # line, the theoretical model's vertical transition at this stroke. A rigid lock here would need
        # an impulse, since the stroke rate is not zero.
        z[i, zo] = UNLOADING
        return SOLID_RELEASED
    z[i, zo] = LOCKED  # reversal in loading or unloading
    return LOCK


@njit(cache=True)
def _instances(u, w, f, z, pf, tx, ty):
    F = np.empty(u.size)
    G = np.empty((u.size, 2))
    for i in range(u.size):
        F[i] = carried_guards(pf, i, 0, z, 0, u[i], w[i], f[i], G[i], 0)
    return F, G


@njit(cache=True)
def _limits(u, z, pf, tx, ty):
    n = z.shape[0]
    RG, LO, HI = np.empty(n, dtype=np.bool_), np.empty(n), np.empty(n)
    for i in range(n):
        RG[i] = z[i, 0] == LOCKED
        LO[i], HI[i] = bounds(pf, i, 0, u[i])
    return np.zeros(n), RG, LO, HI


class FrictionTheoreticalParams(ElementParams):
    model: str = "friction_theoretical"
    kL_N_per_m: Num = Field(ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="loading stiffness")
    kU_N_per_m: Num | None = Field(None, ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="unloading stiffness (or give eta)")
    eta: Num | None = Field(None, gt=0, lt=1, description="absorption ratio 1 - kU/kL")
    travel_m: NumOrInf(5) = Field(float("inf"), gt=0, allow_inf_nan=True, json_schema_extra=typical(0.005, 0.5), description="stroke at which the gear goes solid")
    k_solid_N_per_m: Num = Field(200e6, ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="stiffness once solid")

    @model_validator(mode="after")
    def _one_of(self):
        if (self.kU_N_per_m is None) == (self.eta is None):
            raise ValueError("give exactly one of kU_N_per_m or eta")
        if self.kU_N_per_m is not None and self.kU_N_per_m >= self.kL_N_per_m:
            raise ValueError(
                f"kU_N_per_m must be < kL_N_per_m (unloading below loading), got {self.kU_N_per_m}"
            )
        return self

    @property
    def kU(self) -> float:
        return self.kU_N_per_m if self.kU_N_per_m is not None else self.kL_N_per_m * (1 - self.eta)


class FrictionTheoretical(KernelFamily, Element):
    model = "friction_theoretical"
    Params = FrictionTheoreticalParams
    mode_names = {LOADING: "loading", UNLOADING: "unloading", LOCKED: "locked", SOLID: "solid"}
    n_guards = 2

    @classmethod
    def examples(cls):
        return [FrictionTheoreticalParams(kL_N_per_m=20e6, kU_N_per_m=5e6),
                FrictionTheoreticalParams(kL_N_per_m=25.7e6, eta=0.89, travel_m=0.05)]

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return True

    def __init__(self, params):
        super().__init__(params)
        self.kL = self.col("kL_N_per_m")
        self.kU = np.array([p.kU for p in self.params])
        self.travel = np.minimum(self.col("travel_m"), 1e6)  # finite for arithmetic
        self.ks = self.col("k_solid_N_per_m")
        self.f_bottom = self.kL * self.travel

    def can_lock(self):
        return np.ones(self.n, dtype=bool)

    def locked_stiffness_N_per_m(self):
        return np.full(self.n, np.inf)  # locks rigidly

    def block(self, i: int, tabs=None) -> list[float]:
        return [float(FRICTION_THEORETICAL), self.kL[i], self.kU[i], self.travel[i], self.ks[i], self.f_bottom[i]]

    _instances = staticmethod(_instances)
    _limits = staticmethod(_limits)

    def reset(self, i, k, u, w, f, z):
        return EVENT_KINDS[friction_theoretical_reset(z, int(i), 0, int(k))]

    def stored(self, u, z):
        solid = z[:, 0] == SOLID
        delta = np.where(solid, np.maximum(u - self.travel, 0.0), 0.0)
        ue = np.where(solid, self.travel, u)
        return 0.5 * self.kU * ue**2 + np.where(solid, self.f_bottom * delta + 0.5 * self.ks * delta**2, 0.0)
