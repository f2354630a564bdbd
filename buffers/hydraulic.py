"""Hydraulic buffer / end-of-car cushioning unit (液压缓冲器), docs/physics.md §3.5.

Orifice force ``F_o = c w|w|`` on the compression stroke only (``w > 0``; on the return stroke the
check valve opens and only the return spring acts), with ``c`` given or from the orifice law
``c = rho A_p^3 / (2 Cd^2 A_o^2)`` (piston area ``A_p``, orifice area ``A_o``, discharge coefficient
``Cd``). A metering pin makes ``A_o`` a function of stroke (table), hence ``c(u)``. Return spring with
preload ``F0``: mechanical ``F0 + k u`` or gas ``F0 (L / (L - u))^n`` (polytropic gas column of
equivalent length ``L``), reached over a ramp of the solid stiffness. Beyond ``travel_m`` the unit is
solid: the solid spring adds to the force the unit has at the end of its travel, so the force is
continuous both at bottoming and on release.

Closed form (verification V9): pure orifice, one car of mass ``m`` into a wall: ``v(s) = v0 exp(-c s/m)``;
with a variable ``c(u)``: ``v(s) = v0 exp(-∫_0^s c/m)``.
"""
from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator, model_validator

from .base import Element, ElementParams, SolidStopModes, Num, typical
from .curves import Tables, check_strokes, table
from .jit import KernelFamily, njit

ACTIVE, SOLID = 0, 1
HYDRAULIC = 17  # its kind code in a parameter block (consists.kernel)


@njit(cache=True, inline="always")
def hydraulic_force(pf, i, o, z, zo, u, w, tx, ty):
    """Force of instance ``i`` (block ``pf[i, o:]``, :meth:`Hydraulic.block`): the spring (its preload
    ramp, linear or polytropic gas) plus the orifice ``q / A_o(u)^2 w^2`` on compression, solid beyond
    the travel."""
    T, ks, f0, k, gas, L, n, q, u_pre = (pf[i, o + 1], pf[i, o + 2], pf[i, o + 3], pf[i, o + 4], pf[i, o + 5],
                                         pf[i, o + 6], pf[i, o + 7], pf[i, o + 8], pf[i, o + 9])
    ue = max(min(u, T), 0.0)
    if ue < u_pre:
        f_el = ks * ue
    elif gas > 0:
        f_el = f0 * (L / max(L - ue, 1e-9 * L)) ** n
    else:
        f_el = f0 + k * ue
    # the orifice area is held at its last table value beyond the metering table
    ao = table(tx, ty, int(pf[i, o + 10]), int(pf[i, o + 11]), min(ue, pf[i, o + 12]))
    wp = max(w, 0.0)
    return f_el + q / ao**2 * wp * wp + ks * max(u - T, 0.0)


@njit(cache=True, inline="always")
def hydraulic_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty):
    """Its guard into ``g[go]``: bottoming at the travel, or back below it when solid."""
    g[go] = pf[i, o + 1] - u if z[i, zo] == SOLID else u - pf[i, o + 1]


@njit(cache=True)
def _instances(u, w, f, z, pf, tx, ty):
    F = np.empty(u.size)
    G = np.empty((u.size, 1))
    for i in range(u.size):
        F[i] = hydraulic_force(pf, i, 0, z, 0, u[i], w[i], tx, ty)
        hydraulic_guards(pf, i, 0, z, 0, u[i], w[i], f[i], G[i], 0, tx, ty)
    return F, G


class HydraulicParams(ElementParams):
    model: str = "hydraulic"
    c_Ns2_per_m2: Num | None = Field(None, gt=0, le=1e10, json_schema_extra=typical(1e3, 1e9), description="orifice coefficient c of F = c w|w|")
    piston_area_m2: Num | None = Field(None, gt=0, le=1, json_schema_extra=typical(1e-4, 0.05), description="piston area A_p")
    orifice_area_m2: Num | None = Field(None, gt=0, le=0.1, json_schema_extra=typical(1e-7, 1e-3), description="orifice area A_o (constant)")
    metering_stroke_m: list[Annotated[Num, Field(ge=0, le=5)]] | None = Field(None, description="metering pin: stroke points")
    metering_area_m2: list[Annotated[Num, Field(ge=0, le=0.1)]] | None = Field(None, description="metering pin: orifice area at each point")
    discharge_coefficient: Num = Field(0.65, gt=0, le=1, description="Cd of the orifice")
    oil_density_kg_per_m3: Num = Field(870.0, ge=500, le=2000, description="hydraulic oil density")
    spring: Literal["mechanical", "gas"] = "mechanical"
    preload_N: Num = Field(0.0, ge=0, le=1e7, json_schema_extra=typical(0, 2e6), description="return spring preload F0")
    spring_k_N_per_m: Num = Field(0.0, ge=0, le=1e11, description="mechanical return spring rate")
    gas_column_m: Num | None = Field(None, gt=0, le=10, description="gas spring: equivalent gas column length L")
    polytropic_index: Num = Field(1.3, ge=1, le=1.67, description="gas spring exponent n")
    travel_m: Num = Field(gt=0, le=5, json_schema_extra=typical(0.005, 1.0), description="stroke at which the unit goes solid")
    k_solid_N_per_m: Num = Field(200e6, ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="stiffness once solid")

    @field_validator("metering_stroke_m")
    @classmethod
    def _mstrokes(cls, v):
        return None if v is None else check_strokes(v)

    @field_validator("metering_area_m2")
    @classmethod
    def _mareas(cls, v, info: ValidationInfo):
        if v is None:
            return v
        x = info.data.get("metering_stroke_m")
        if x is None:
            raise ValueError("give metering_stroke_m with metering_area_m2")
        if len(v) != len(x):
            raise ValueError(f"needs one area per metering_stroke_m point: {len(x)} strokes, got {len(v)} areas")
        bad = [a for a in v if not (a > 0 and np.isfinite(a))]
        if bad:
            raise ValueError(f"orifice areas must be > 0, got {bad}")
        return [float(a) for a in v]

    @model_validator(mode="after")
    def _one_law(self):
        given = [self.c_Ns2_per_m2 is not None, self.orifice_area_m2 is not None, self.metering_area_m2 is not None]
        if sum(given) != 1:
            raise ValueError("give exactly one of c_Ns2_per_m2, orifice_area_m2 or metering_stroke_m/metering_area_m2")
        if (self.orifice_area_m2 is not None or self.metering_area_m2 is not None) and self.piston_area_m2 is None:
            raise ValueError("piston_area_m2 is required with an orifice area")
        if self.metering_stroke_m is not None and self.metering_area_m2 is None:
            raise ValueError("give metering_area_m2 with metering_stroke_m")
        if self.spring == "gas":
            if self.gas_column_m is None:
                raise ValueError("a gas spring needs gas_column_m")
            if self.gas_column_m <= self.travel_m:
                raise ValueError(f"gas_column_m ({self.gas_column_m}) must exceed travel_m ({self.travel_m})")
            if self.preload_N <= 0:
                raise ValueError("a gas spring needs preload_N > 0 (the gas pressure at full extension)")
            if self.spring_k_N_per_m != 0:
                raise ValueError("spring_k_N_per_m is for a mechanical spring; a gas spring takes gas_column_m")
        return self


class Hydraulic(KernelFamily, SolidStopModes, Element):
    model = "hydraulic"
    Params = HydraulicParams
    mode_names = {ACTIVE: "active", SOLID: "solid"}

    @classmethod
    def examples(cls):
        return [
            HydraulicParams(c_Ns2_per_m2=2e5, spring_k_N_per_m=2e6, travel_m=0.2),
            HydraulicParams(piston_area_m2=0.0127, orifice_area_m2=1.5e-4, spring="gas", preload_N=10e3,
                            gas_column_m=0.6, travel_m=0.254),
            HydraulicParams(piston_area_m2=0.0127, metering_stroke_m=[0, 0.05, 0.1], metering_area_m2=[4e-4, 2e-4, 1e-4],
                            preload_N=20e3, spring_k_N_per_m=1e6, travel_m=0.1),
        ]

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return False

    def __init__(self, params):
        super().__init__(params)
        self.T = self.col("travel_m")
        self.ks = self.col("k_solid_N_per_m")
        self.f0 = self.col("preload_N")
        self.k = self.col("spring_k_N_per_m")
        self.gas = np.array([p.spring == "gas" for p in self.params])
        self.L = np.array([p.gas_column_m or 1.0 for p in self.params])
        self.nexp = self.col("polytropic_index")
        # c(u) = q / A_o(u)^2 with A_o piecewise linear in stroke (a constant c: q = c, A_o = 1)
        xs, ao, q = [], [], []
        for p in self.params:
            if p.c_Ns2_per_m2 is not None:
                xs.append(np.array([0.0, 1.0])), ao.append(np.ones(2)), q.append(p.c_Ns2_per_m2)
                continue
            if p.metering_stroke_m is not None:
                xs.append(np.array(p.metering_stroke_m)), ao.append(np.array(p.metering_area_m2))
            else:
                xs.append(np.array([0.0, 1.0])), ao.append(np.full(2, p.orifice_area_m2))
            q.append(p.oil_density_kg_per_m3 * p.piston_area_m2**3 / (2 * p.discharge_coefficient**2))
        self.Ao = Tables(xs, ao)
        self.q = np.array(q)
        # end of the preload ramp ks u = spring(u), by Newton (spring slope << ks)
        up = np.where(self.f0 > 0, self.f0 / self.ks, 0.0)
        for _ in range(30):
            up = np.where(self.f0 > 0, self._spring(up) / self.ks, 0.0)
        self.u_pre = up
        self.e_pre = 0.5 * self.ks * up**2 - self._spring_energy(up)
        self.f_T = self.force(self.T, 0.0, self.initial_state())  # the elastic force at the travel

    def _spring(self, u):
        """Return spring force without the ramp."""
        r = np.where(self.gas, self.L / np.maximum(self.L - u, 1e-9 * self.L), 1.0)
        return np.where(self.gas, self.f0 * r**self.nexp, self.f0 + self.k * u)

    def _spring_energy(self, u):
        """∫_0^u of :meth:`_spring`."""
        n = self.nexp
        r = np.where(self.gas, self.L / np.maximum(self.L - u, 1e-9 * self.L), 1.0)
        iso = np.abs(n - 1.0) < 1e-9
        pn = np.where(iso, 1.0, n - 1.0)
        e_gas = np.where(iso, self.f0 * self.L * np.log(r), self.f0 * self.L / pn * (r ** (n - 1.0) - 1.0))
        return np.where(self.gas, e_gas, self.f0 * u + 0.5 * self.k * u**2)

    def _elastic_energy(self, u):
        u = np.maximum(u, 0.0)
        return np.where(u < self.u_pre, 0.5 * self.ks * u**2, self._spring_energy(u) + self.e_pre)

    def block(self, i: int, tabs) -> list[float]:
        """Kernel parameters of instance ``i``: kind, ``T, k_solid, F0, k``, gas spring, ``L, n, q``, end
        of the preload ramp, the orifice-area table ``(start, length)`` and its last stroke."""
        start, n = self.Ao.flat(i, tabs)
        return [float(HYDRAULIC), self.T[i], self.ks[i], self.f0[i], self.k[i], float(self.gas[i]), self.L[i],
                self.nexp[i], self.q[i], self.u_pre[i], float(start), float(n), float(self.Ao.x[i, self.Ao.last[i] + 1])]

    _instances = staticmethod(_instances)

    def stored(self, u, z):
        beyond = np.maximum(u - self.T, 0.0)
        return self._elastic_energy(np.minimum(u, self.T)) + (self.f_T + 0.5 * self.ks * beyond) * beyond
