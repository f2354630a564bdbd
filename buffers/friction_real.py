"""Friction draft gear, real (measured) characteristic (摩擦缓冲器实际特性), docs/physics.md §3.3.

Tabulated loading ``F_L(u)`` and unloading ``F_U(u)`` curves (piecewise linear, ``F_U <= F_L``), a
preload ``F0`` added to both and reached over a ramp of stiffness ``k_lock`` (no impulse when the slack
closes), a travel limit beyond which the gear is solid (continuous in force), and the transition
between the curves in one of the two published formulations:

* ``locked_stiffness`` (GE/Wabtec FastSim): the force moves with the locked stiffness ``K_lock`` along
  a line ``f = f0 + K_lock (u - u0)`` from where the stroke reversed, clamped between ``F_U(u)`` and
  ``F_L(u)``. The transition is a *compliant* mode (an elastic line, not a rigid lock). The recoverable
  energy of a state ``(u, f)`` is the work returned by unloading along that line down to ``F_U`` and
  then along ``F_U`` to zero, so all friction loss happens on the loading curve (rate
  ``δ (K_lock - F_L') w >= 0``, δ = distance back to ``F_U`` along the line).
* ``velocity_blend`` (TrainDy, UIC): ``F = F_L`` for stroke rates above ``+v_l``, ``F_U`` below
  ``-v_u``, a C1 cubic blend in between. Its stored energy is the integral of the force at zero rate,
  which makes the loss rate ``(F(u, w) - F(u, 0)) w >= 0``.

Optional rate effects, both dissipative: a viscous term ``c w`` and velocity-dependent friction — on
compression the friction part ``F_L - F_U`` grows by ``gain * w / (w + v_ref)`` (higher force at higher
stroke rate, docs/physics.md §3.3: friction rises with impact speed).
"""
from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator, model_validator

from .base import NEVER, Element, ElementParams, Num, typical
from .curves import (Tables, check_forces, check_strokes, extend_to, interp_table, max_slope, smooth, smoothstep,
                     table, with_ramp)
from .jit import KernelFamily, njit

LOADING, UNLOADING, TRANSITION, SOLID, BLEND = 0, 1, 2, 3, 4
FRICTION_REAL = 1  # its kind code in a parameter block (consists.kernel)


@njit(cache=True, inline="always")
def friction_real(pf, i, o, z, zo, u, w, tx, ty, g, go, active):
    """Force of instance ``i`` (its block ``pf[i, o:]``, :meth:`FrictionReal.block`; its state
    ``z[i, zo:]``), before the connection's ``max(., 0)``, and, if ``active``, its 3 guards into
    ``g[go:go+3]`` (else ``NEVER``): 0 the stroke reversal (loading/unloading) or the return onto the
    loading curve (transition), 1 bottoming (loading) or the return onto the unloading curve
    (transition), 2 bottoming from the transition."""
    T, K, ks = pf[i, o + 1], pf[i, o + 2], pf[i, o + 3]
    blend = pf[i, o + 4] > 0
    vl, vu, c, gain, vref = pf[i, o + 5], pf[i, o + 6], pf[i, o + 7], pf[i, o + 8], pf[i, o + 9]
    m = z[i, zo]
    ue = min(max(u, 0.0), T)
    fl = table(tx, ty, int(pf[i, o + 10]), int(pf[i, o + 11]), ue)
    fu = table(tx, ty, int(pf[i, o + 12]), int(pf[i, o + 13]), ue)
    beyond = max(u - T, 0.0)
    # locked stiffness: every mode is the K line of its anchor clamped between F_U and F_L (+ k_solid
    # beyond the travel), so the returns onto a curve and bottoming only relabel the mode (kinks: the
    # force is the same function on both sides, friction_real_kink); only a reversal moves the anchor
    ln = 0.0
    if m == LOADING:
        fq = fl + ks * beyond
    elif m == UNLOADING:
        fq = fu
    elif m == TRANSITION:
        ln = z[i, zo + 2] + K * (min(u, T) - z[i, zo + 1]) + ks * beyond
        fq = max(fu, min(fl + ks * beyond, ln))
    elif m == SOLID and not blend:  # locked at the travel, elastic on both sides (k_solid beyond, K below)
        ln = z[i, zo + 3] + ks * beyond + K * min(u - T, 0.0)
        fq = max(fu, ln)
    elif blend:
        fq = fu + (fl - fu) * smooth((w + vu) / (vl + vu)) + ks * beyond
    else:
        fq = fl
    wp = max(w, 0.0)
    f = fq + (c * w + gain * (fl - fu) * wp / (wp + vref))
    g0 = g1 = g2 = NEVER
    if active:
        Kw = K * w
        over = u - T
        if m == LOADING:
            g0, g1 = -Kw, over
        elif m == UNLOADING:
            g0 = Kw
        elif m == TRANSITION:
            g0, g1, g2 = min(ln - fl, Kw), min(fu - ln, -Kw), over
        elif m == SOLID:
            g0 = -over if blend else min(fu - ln, -Kw)
        elif m == BLEND:
            g1 = over
    g[go], g[go + 1], g[go + 2] = g0, g1, g2
    return f


REVERSAL, BOTTOMING, ON_LOADING, ON_UNLOADING, SOLID_RELEASED = 1, 2, 3, 4, 5  # event codes of the reset
EVENT_KINDS = {REVERSAL: "reversal", BOTTOMING: "bottoming", ON_LOADING: "on_loading",
               ON_UNLOADING: "on_unloading", SOLID_RELEASED: "solid_released"}


@njit(cache=True, inline="always")
def friction_real_reset(pf, i, o, z, zo, k, u, tx, ty):
    """The mode switch of instance ``i`` after its guard ``k`` fired at stroke ``u`` (edits ``z[i, zo:]``);
    returns the event's code (:data:`EVENT_KINDS`), 0 for a guard that cannot fire in this mode."""
    T, K = pf[i, o + 1], pf[i, o + 2]
    m = z[i, zo]
    if pf[i, o + 4] > 0:  # velocity blend: bottoming and its release only
        if m == BLEND:
            z[i, zo] = SOLID
            return BOTTOMING
        z[i, zo] = BLEND
        return SOLID_RELEASED
    if (m == LOADING or m == UNLOADING) and k == 0:  # stroke reversal: onto the locked line from here
        z[i, zo + 1] = u
        if m == LOADING:
            z[i, zo + 2] = table(tx, ty, int(pf[i, o + 10]), int(pf[i, o + 11]), u)
        else:
            z[i, zo + 2] = table(tx, ty, int(pf[i, o + 12]), int(pf[i, o + 13]), u)
        z[i, zo] = TRANSITION
        return REVERSAL
    if m == LOADING and k == 1:
        z[i, zo + 3] = table(tx, ty, int(pf[i, o + 10]), int(pf[i, o + 11]), T)
        z[i, zo] = SOLID
        return BOTTOMING
    if m == TRANSITION:
        if k == 2:
            z[i, zo + 3] = z[i, zo + 2] + K * (T - z[i, zo + 1])
            z[i, zo] = SOLID
            return BOTTOMING
        z[i, zo] = LOADING if k == 0 else UNLOADING
        return ON_LOADING if k == 0 else ON_UNLOADING
    if m == SOLID:  # unloaded from the travel down to F_U: friction slides again
        z[i, zo] = UNLOADING
        return SOLID_RELEASED
    return 0


@njit(cache=True, inline="always")
def friction_real_kink(pf, i, o, z, zo, k):
    """Guard ``k`` of instance ``i`` in its present mode is a kink: its reset only relabels the mode and
    the force on the far side is the same function of the state (:func:`friction_real`). Only a stroke
    reversal on a curve (guard 0 of loading or unloading, locked stiffness) moves the anchor."""
    m = z[i, zo]
    return not (pf[i, o + 4] <= 0 and (m == LOADING or m == UNLOADING) and k == 0)


@njit(cache=True, inline="always")
def friction_real_engage(pf, i, o, z, zo):
    """Instance ``i`` unloaded at rest (its initial state, and a fresh contact): loading, or the
    velocity blend, with no anchor and no bottoming force."""
    z[i, zo] = BLEND if pf[i, o + 4] > 0 else LOADING
    z[i, zo + 1] = z[i, zo + 2] = z[i, zo + 3] = 0.0


@njit(cache=True)
def _initial(pf, n):
    z = np.empty((n, 4))
    for i in range(n):
        friction_real_engage(pf, i, 0, z, 0)
    return z


@njit(cache=True)
def _reset(pf, i, z, k, u, tx, ty):
    return friction_real_reset(pf, i, 0, z, 0, k, u, tx, ty)


@njit(cache=True)
def _kink(pf, i, z, k):
    return friction_real_kink(pf, i, 0, z, 0, k)


@njit(cache=True)
def _instances(u, w, f, z, pf, tx, ty):
    F = np.empty(u.size)
    G = np.empty((u.size, 3))
    for i in range(u.size):
        F[i] = friction_real(pf, i, 0, z, 0, u[i], w[i], tx, ty, G[i], 0, True)
    return F, G


class FrictionRealParams(ElementParams):
    model: str = "friction_real"
    loading_stroke_m: list[Annotated[Num, Field(ge=0, le=5)]] = Field(description="stroke points of the loading curve (from 0, increasing)")
    loading_force_N: list[Annotated[Num, Field(ge=0, le=1e8)]] = Field(description="loading force at each stroke point")
    unloading_stroke_m: list[Annotated[Num, Field(ge=0, le=5)]] = Field(description="stroke points of the unloading curve")
    unloading_force_N: list[Annotated[Num, Field(ge=0, le=1e8)]] = Field(description="unloading force at each stroke point (<= loading)")
    preload_N: Num = Field(0.0, ge=0, le=1e7, json_schema_extra=typical(0, 2e6), description="initial force F0 added to both curves")
    travel_m: Num | None = Field(None, gt=0, le=5, json_schema_extra=typical(0.005, 0.5), description="travel limit (default: last loading stroke)")
    k_solid_N_per_m: Num = Field(200e6, ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="stiffness once solid (coupler/carbody)")
    transition: Literal["locked_stiffness", "velocity_blend"] = "locked_stiffness"
    k_lock_N_per_m: Num = Field(100e6, ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="locked stiffness (and the preload ramp)")
    v_load_mps: Num = Field(0.01, gt=0, le=1, description="velocity blend: rate above which F = F_L")
    v_unload_mps: Num = Field(0.01, gt=0, le=1, description="velocity blend: rate below -v at which F = F_U")
    c_Ns_per_m: Num = Field(0.0, ge=0, le=1e8, json_schema_extra=typical(0, 1e6), description="viscous term")
    friction_rate_gain: Num = Field(0.0, ge=0, le=5, description="velocity-dependent friction: relative rise")
    friction_rate_speed_mps: Num = Field(0.5, gt=0, le=10, description="stroke rate at half the rise")

    @field_validator("loading_stroke_m", "unloading_stroke_m")
    @classmethod
    def _strokes(cls, v):
        return check_strokes(v)

    @field_validator("loading_force_N")
    @classmethod
    def _loading_forces(cls, v, info: ValidationInfo):
        return check_forces(v, info.data.get("loading_stroke_m"), "loading_stroke_m")

    @field_validator("unloading_force_N")
    @classmethod
    def _unloading_forces(cls, v, info: ValidationInfo):
        v = check_forces(v, info.data.get("unloading_stroke_m"), "unloading_stroke_m")
        xl, fl, xu = (info.data.get(k) for k in ("loading_stroke_m", "loading_force_N", "unloading_stroke_m"))
        if xl is None or fl is None or xu is None:
            return v
        pts = sorted({p for p in xl + xu if p <= xl[-1]})
        for p in pts:
            a, b = interp_table(xu, v, p), interp_table(xl, fl, p)
            if a > b * (1 + 1e-12) + 1e-9:
                raise ValueError(f"unloading curve above loading curve at stroke {p} m: "
                                 f"unloading {a:.6g} N > loading {b:.6g} N")
        return v

    @field_validator("travel_m")
    @classmethod
    def _travel(cls, v, info: ValidationInfo):
        xl = info.data.get("loading_stroke_m")
        if v is not None and xl is not None and v > xl[-1]:
            raise ValueError(f"travel must not exceed the last loading stroke {xl[-1]} m, got {v}")
        return v

    @field_validator("k_lock_N_per_m")
    @classmethod
    def _klock(cls, v, info: ValidationInfo):
        for name in ("loading", "unloading"):
            x, f = info.data.get(f"{name}_stroke_m"), info.data.get(f"{name}_force_N")
            if x is not None and f is not None and len(x) == len(f):
                s = max_slope(x, f)
                if s >= v:
                    raise ValueError(f"must exceed the steepest slope of the {name} curve ({s:.6g} N/m), got {v}")
        return v

    @model_validator(mode="after")
    def _gain_slope(self):
        s = max_slope(self.loading_stroke_m, self.loading_force_N) * (1 + self.friction_rate_gain)
        if s >= self.k_lock_N_per_m:
            raise ValueError(f"k_lock_N_per_m ({self.k_lock_N_per_m}) must exceed the steepest loading slope "
                             f"including the friction rate gain ({s:.6g} N/m)")
        return self

    @property
    def travel(self) -> float:
        return self.travel_m if self.travel_m is not None else self.loading_stroke_m[-1]

    def curves(self):
        """(loading, unloading) tables with preload ramp, unloading extended to the travel."""
        T = self.travel
        xl, fl = with_ramp(self.loading_stroke_m, self.loading_force_N, self.preload_N, self.k_lock_N_per_m)
        xu, fu = with_ramp(self.unloading_stroke_m, self.unloading_force_N, self.preload_N, self.k_lock_N_per_m)
        xu, fu = extend_to(xu, fu, T)
        return (xl, fl), (xu, fu)


class FrictionReal(KernelFamily, Element):
    model = "friction_real"
    Params = FrictionRealParams
    mode_names = {LOADING: "loading", UNLOADING: "unloading", TRANSITION: "transition", SOLID: "solid", BLEND: "blend"}
    n_guards = 3
    n_state = 4  # mode, anchor stroke u0, anchor force f0, force at bottoming

    @classmethod
    def examples(cls):
        aar = dict(loading_stroke_m=[0, 0.00345, 0.0188, 0.0568], loading_force_N=[0, 120e3, 681e3, 1352e3],
                   unloading_stroke_m=[0, 0.00345, 0.05375], unloading_force_N=[0, 120e3, 284e3])
        return [
            FrictionRealParams(**aar, k_lock_N_per_m=99.2e6),
            FrictionRealParams(**aar, transition="velocity_blend", v_load_mps=0.02, v_unload_mps=0.01,
                               preload_N=50e3, friction_rate_gain=0.3),
            FrictionRealParams(**aar, travel_m=0.03, preload_N=100e3, c_Ns_per_m=2e4, friction_rate_gain=0.5),
        ]

    @classmethod
    def is_rate_independent(cls, p: FrictionRealParams) -> bool:
        return p.transition == "locked_stiffness" and p.c_Ns_per_m == 0 and p.friction_rate_gain == 0

    def __init__(self, params):
        super().__init__(params)
        cur = [p.curves() for p in self.params]
        self.FL = Tables([c[0][0] for c in cur], [c[0][1] for c in cur])
        self.FU = Tables([c[1][0] for c in cur], [c[1][1] for c in cur])
        self.T = np.array([p.travel for p in self.params])
        self.K = self.col("k_lock_N_per_m")
        self.ks = self.col("k_solid_N_per_m")
        self.blend = np.array([p.transition == "velocity_blend" for p in self.params], dtype=bool)
        self.any_blend = bool(self.blend.any())
        self.vl = self.col("v_load_mps")
        self.vu = self.col("v_unload_mps")
        self.beta0 = smoothstep(self.vu / (self.vl + self.vu))
        self.c = self.col("c_Ns_per_m")
        self.gain = self.col("friction_rate_gain")
        self.vref = self.col("friction_rate_speed_mps")
        self.any_rate = bool(np.any(self.c > 0) or np.any(self.gain > 0))
        self.fL_T = self.FL(self.T)

    def initial_state(self):
        return _initial(self.kernel_arrays()[0], self.n)

    def block(self, i: int, tabs) -> list[float]:
        """Kernel parameters of instance ``i``: kind, ``T, K_lock, k_solid, blend, v_l, v_u, c, gain,
        v_ref``, then the loading and unloading curves' ``(start, length)`` in ``tabs``."""
        return [float(FRICTION_REAL), self.T[i], self.K[i], self.ks[i], float(self.blend[i]), self.vl[i], self.vu[i], self.c[i],
                self.gain[i], self.vref[i], *self.FL.flat(i, tabs), *self.FU.flat(i, tabs)]

    _instances = staticmethod(_instances)

    def reset(self, i, k, u, w, f, z):
        pf, tx, ty = self.kernel_arrays()
        code = _reset(pf, int(i), z, int(k), float(u), tx, ty)
        if code == 0:
            raise RuntimeError(f"friction_real: no transition for mode {z[i, 0]} guard {k}")
        return EVENT_KINDS[code]

    def kink(self, i, k, z):
        return bool(_kink(self.kernel_arrays()[0], int(i), z, int(k)))

    def locked_stiffness_N_per_m(self):
        return self.K.copy()

    def stored(self, u, z):
        m = z[:, 0]
        ue = np.minimum(np.maximum(u, 0.0), self.T)
        beyond = np.maximum(u - self.T, 0.0)
        # velocity blend: integral of the zero-rate force
        f0_T = (1 - self.beta0) * self.FU(self.T) + self.beta0 * self.fL_T  # zero-rate force at the travel
        e_blend = ((1 - self.beta0) * self.FU.energy(ue) + self.beta0 * self.FL.energy(ue)
                   + (f0_T + 0.5 * self.ks * beyond) * beyond)
        # locked stiffness: back along the K line to F_U, then along F_U; beyond the travel first back
        # along k_solid to it (the force of friction_real at zero rate, clamped as it clamps)
        us = np.minimum(np.maximum(u, 0.0), self.T)
        fl, fu = self.FL(us), self.FU(us)
        line = np.where(m == SOLID, z[:, 3] + self.K * (us - self.T), z[:, 2] + self.K * (us - z[:, 1]))
        fq = np.select([m == LOADING, m == UNLOADING, m == TRANSITION, m == SOLID],
                       [fl, fu, np.maximum(fu, np.minimum(fl, line)), np.maximum(fu, line)], 0.0)
        s = self.FU.meet_line(us, fq, self.K)
        e_line = self.FU.energy(s) + 0.5 * (fq + self.FU(s)) * (us - s)
        e_line = e_line + np.where(m == UNLOADING, 0.0, fq * beyond + 0.5 * self.ks * beyond**2)
        return np.where(self.blend, e_blend, e_line)
