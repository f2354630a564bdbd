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
from .curves import Tables, check_forces, check_strokes, extend_to, interp_table, max_slope, smoothstep, with_ramp

LOADING, UNLOADING, TRANSITION, SOLID, BLEND = 0, 1, 2, 3, 4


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


class FrictionReal(Element):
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
        self._last_quasi = None  # (u, w, quasi-static forces) of the last force call, for its guards

    def initial_state(self):
        z = np.zeros((self.n, self.n_state))
        z[:, 0] = np.where(self.blend, BLEND, LOADING)
        return z

    # --- the quasi-static (rate-free) part ----------------------------------------------------
    def _quasi(self, u, w, z):
        """Rate-free force, and the two curves at the stroke (held at the travel beyond it)."""
        m = z[:, 0]
        ue = np.minimum(np.maximum(u, 0.0), self.T)
        fl, fu = self.FL(ue), self.FU(ue)
        beyond = np.maximum(u - self.T, 0.0)
        if self.any_blend:
            fq = fu + (fl - fu) * smoothstep((w + self.vu) / (self.vl + self.vu)) + self.ks * beyond
        else:
            fq = fl
        fq = np.where(m == LOADING, fl, fq)
        fq = np.where(m == UNLOADING, fu, fq)
        fq = np.where(m == TRANSITION, z[:, 2] + self.K * (u - z[:, 1]), fq)
        # solid: locked at the travel, elastic on both sides of it (k_solid beyond, k_lock below)
        fq = np.where((m == SOLID) & ~self.blend, z[:, 3] + self.ks * beyond + self.K * np.minimum(u - self.T, 0.0), fq)
        return fq, fl, fu

    def _rate(self, u, w, fl, fu):
        if not self.any_rate:
            return 0.0
        wp = np.maximum(w, 0.0)
        return self.c * w + self.gain * (fl - fu) * wp / (wp + self.vref)

    def force(self, u, w, z):
        fq, fl, fu = self._quasi(u, w, z)
        self._last_quasi = (u, w, (fq, fl, fu))  # guards of the same evaluation reuse it
        return fq + self._rate(u, w, fl, fu)

    def guards(self, u, w, f, z):
        m = z[:, 0]
        last = self._last_quasi
        # the same arrays as the force call of this evaluation (z changes only in reset, after guards)
        fq, fl, fu = last[2] if last is not None and last[0] is u and last[1] is w else self._quasi(u, w, z)
        Kw = self.K * w
        over = u - self.T
        g0 = np.select(
            [m == LOADING, m == UNLOADING, m == TRANSITION, m == SOLID],
            [-Kw, Kw, np.minimum(fq - fl, Kw), np.where(self.blend, -over, np.minimum(fu - fq, -Kw))],
            NEVER,
        )
        g1 = np.select([m == LOADING, m == TRANSITION, m == BLEND], [over, np.minimum(fu - fq, -Kw), over], NEVER)
        g2 = np.where(m == TRANSITION, over, NEVER)
        return np.stack([g0, g1, g2], axis=1)

    def reset(self, i, k, u, w, f, z):
        m = z[i, 0]
        r = np.array([i])
        ua = np.array([u])
        if self.blend[i]:
            if m == BLEND:
                z[i, 0] = SOLID
                return "bottoming"
            z[i, 0] = BLEND
            return "solid_released"
        if m in (LOADING, UNLOADING) and k == 0:  # stroke reversal: onto the locked line
            z[i, 1] = u
            z[i, 2] = (self.FL if m == LOADING else self.FU)(ua, r)[0]
            z[i, 0] = TRANSITION
            return "reversal"
        if m == LOADING and k == 1:
            z[i, 3] = self.fL_T[i]
            z[i, 0] = SOLID
            return "bottoming"
        if m == TRANSITION:
            if k == 2:
                z[i, 3] = z[i, 2] + self.K[i] * (self.T[i] - z[i, 1])
                z[i, 0] = SOLID
                return "bottoming"
            z[i, 0] = LOADING if k == 0 else UNLOADING
            return "on_loading" if k == 0 else "on_unloading"
        if m == SOLID:  # unloaded from the travel down to F_U: friction slides again
            z[i, 0] = UNLOADING
            return "solid_released"
        raise RuntimeError(f"friction_real: no transition for mode {m} guard {k}")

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
        # locked stiffness: back along the K line to F_U, then along F_U
        solid = m == SOLID
        us = np.where(solid, np.minimum(np.maximum(u, 0.0), self.T), np.maximum(u, 0.0))
        fq = np.select(
            [m == LOADING, m == UNLOADING, m == TRANSITION, solid],
            [self.FL(us), self.FU(us), z[:, 2] + self.K * (us - z[:, 1]), z[:, 3] + self.K * (us - self.T)],
            0.0,
        )
        s = self.FU.meet_line(us, fq, self.K)
        e_line = self.FU.energy(s) + 0.5 * (fq + self.FU(s)) * (us - s)
        e_line = e_line + np.where(solid, z[:, 3] * beyond + 0.5 * self.ks * beyond**2, 0.0)
        return np.where(self.blend, e_blend, e_line)
