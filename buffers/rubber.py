"""Rubber pad buffer / elastomer draft gear (橡胶垫式缓冲器), docs/physics.md §3.4.

Progressive elastic loading curve ``F_L(u)``: a polynomial ``sum a_i u^i``, a power law
``F_ref (u/u_ref)^n`` or a table. Hysteresis: the unloading curve is ``F_U = (1 - psi) F_L`` with the
absorption ratio ``psi`` (0.25..0.45 typical), so the energy absorbed in a cycle from rest is ``psi``
times the work done on loading. No locked branch: the force moves between the curves smoothly with the
stroke rate, a C1 cubic over ``-v_t <= w <= +v_t``. Rate dependence in the Hunt-Crossley form
(Hunt & Crossley 1975): a damping force ``lambda F_L(u) w`` proportional to the elastic force, which
vanishes with the stroke, so the force stays continuous at first contact (a plain ``c w`` would step).

Energy: the stored energy is the integral of the zero-rate force ``(1 - psi/2) F_L``; the loss rate is
then ``(F(u, w) - F(u, 0)) w + lambda F_L w^2 >= 0``. Beyond ``travel_m`` the solid spring adds to the force the
pad has at its travel (continuous at bottoming and on release).
"""
from __future__ import annotations

from typing import Annotated, Literal

import numpy as np
from pydantic import Field, ValidationInfo, field_validator, model_validator

from .base import Element, ElementParams, SolidStopModes, Num, typical
from .curves import Tables, check_forces, check_strokes, smooth, table
from .jit import KernelFamily, njit

ACTIVE, SOLID = 0, 1
RUBBER = 16  # its kind code in a parameter block (consists.kernel)


@njit(cache=True, inline="always")
def _loading(pf, i, o, u, tx, ty):
    """The loading curve ``F_L(u)``: polynomial, power law or table (``pf[i, o + 1]`` 0, 1, 2)."""
    u = max(u, 0.0)
    kind = pf[i, o + 1]
    if kind == 0:
        f = 0.0
        for q in range(int(pf[i, o + 12])):
            f += pf[i, o + 13 + q] * u ** (q + 1)
        return f
    if kind == 1:
        return pf[i, o + 7] * (u / pf[i, o + 8]) ** pf[i, o + 9]
    return table(tx, ty, int(pf[i, o + 10]), int(pf[i, o + 11]), u)


@njit(cache=True, inline="always")
def rubber_force(pf, i, o, z, zo, u, w, tx, ty):
    """Force of instance ``i`` (block ``pf[i, o:]``, :meth:`Rubber.block`): ``F_L`` scaled by the
    rate-blended hysteresis factor and the damping term, solid beyond the travel."""
    T, ks, psi, vt, lam = pf[i, o + 2], pf[i, o + 3], pf[i, o + 4], pf[i, o + 5], pf[i, o + 6]
    beta = smooth((w + vt) / (2 * vt))
    fl = _loading(pf, i, o, min(u, T), tx, ty)
    return fl * (1 - psi * (1 - beta) + lam * w) + ks * max(u - T, 0.0)


@njit(cache=True, inline="always")
def rubber_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty):
    """Its guard into ``g[go]``: bottoming at the travel, or back below it when solid."""
    g[go] = pf[i, o + 2] - u if z[i, zo] == SOLID else u - pf[i, o + 2]


@njit(cache=True)
def _instances(u, w, f, z, pf, tx, ty):
    F = np.empty(u.size)
    G = np.empty((u.size, 1))
    for i in range(u.size):
        F[i] = rubber_force(pf, i, 0, z, 0, u[i], w[i], tx, ty)
        rubber_guards(pf, i, 0, z, 0, u[i], w[i], f[i], G[i], 0, tx, ty)
    return F, G


class RubberParams(ElementParams):
    model: str = "rubber"
    travel_m: Num = Field(gt=0, le=5, json_schema_extra=typical(0.005, 0.5), description="stroke at which the pad goes solid")
    curve: Literal["polynomial", "power", "table"] = Field(description="form of the loading curve")
    poly_N_per_m_i: list[Annotated[Num, Field(ge=-1e20, le=1e20)]] | None = Field(None, description="a_i (N/m^i) of F = sum a_i u^i, i = 1, 2, ...")
    power_force_N: Num | None = Field(None, gt=0, le=1e8, json_schema_extra=typical(1e3, 2e7), description="power law: force F_ref at u_ref")
    power_stroke_m: Num | None = Field(None, gt=0, le=5, description="power law: reference stroke u_ref")
    power_exponent: Num | None = Field(None, ge=1, le=6, description="power law: exponent n")
    loading_stroke_m: list[Annotated[Num, Field(ge=0, le=5)]] | None = Field(None, description="table: stroke points (from 0, increasing)")
    loading_force_N: list[Annotated[Num, Field(ge=0, le=1e8)]] | None = Field(None, description="table: loading force at each point")
    absorption_ratio: Num = Field(gt=0, lt=1, description="psi: unloading = (1 - psi) x loading")
    transition_speed_mps: Num = Field(0.02, gt=0, le=1, description="v_t of the loading/unloading blend")
    damping_s_per_m: Num = Field(0.0, ge=0, le=10, description="lambda: rate force lambda F_L(u) w")
    k_solid_N_per_m: Num = Field(200e6, ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="stiffness once solid")

    @field_validator("poly_N_per_m_i")
    @classmethod
    def _poly(cls, v, info: ValidationInfo):
        if v is None:
            return v
        T = info.data.get("travel_m")
        if not v or not all(np.isfinite(v)):
            raise ValueError(f"give finite coefficients a_1, a_2, ..., got {v}")
        if T is not None:
            u = np.linspace(0.0, T, 401)
            d = sum(i * a * u ** (i - 1) for i, a in enumerate(v, start=1))
            if np.any(d < 0):
                raise ValueError(f"the polynomial force must not decrease on [0, travel_m]: slope {d.min():.6g} N/m "
                                 f"at {u[np.argmin(d)]:.4g} m")
            if sum(a * T**i for i, a in enumerate(v, start=1)) <= 0:
                raise ValueError("the polynomial force at travel_m must be > 0")
        return [float(a) for a in v]

    @field_validator("loading_stroke_m")
    @classmethod
    def _strokes(cls, v):
        return None if v is None else check_strokes(v)

    @field_validator("loading_force_N")
    @classmethod
    def _forces(cls, v, info: ValidationInfo):
        if v is None:
            return v
        f = check_forces(v, info.data.get("loading_stroke_m"), "loading_stroke_m")
        if f[0] != 0.0:
            raise ValueError(f"a rubber curve starts at zero force, got {f[0]}")
        return f

    @model_validator(mode="after")
    def _complete(self):
        need = {"polynomial": ["poly_N_per_m_i"], "power": ["power_force_N", "power_stroke_m", "power_exponent"],
                "table": ["loading_stroke_m", "loading_force_N"]}
        for k in need[self.curve]:
            if getattr(self, k) is None:
                raise ValueError(f"curve = {self.curve!r} needs {k}")
        for kind, keys in need.items():
            if kind != self.curve and any(getattr(self, k) is not None for k in keys):
                raise ValueError(f"curve = {self.curve!r}: do not give {', '.join(keys)}")
        if self.curve == "table" and self.loading_stroke_m[-1] < self.travel_m:
            raise ValueError(f"the table must reach travel_m ({self.travel_m}), ends at {self.loading_stroke_m[-1]}")
        return self


class Rubber(KernelFamily, SolidStopModes, Element):
    model = "rubber"
    Params = RubberParams
    mode_names = {ACTIVE: "active", SOLID: "solid"}

    @classmethod
    def examples(cls):
        return [
            RubberParams(curve="power", power_force_N=1.5e6, power_stroke_m=0.07, power_exponent=2.5,
                         absorption_ratio=0.35, travel_m=0.07),
            RubberParams(curve="polynomial", poly_N_per_m_i=[5e6, 0.0, 2e9], absorption_ratio=0.3, travel_m=0.08,
                         damping_s_per_m=0.2),
            RubberParams(curve="table", loading_stroke_m=[0, 0.02, 0.04, 0.06], loading_force_N=[0, 100e3, 350e3, 900e3],
                         absorption_ratio=0.4, travel_m=0.05, transition_speed_mps=0.05),
        ]

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return False

    def __init__(self, params):
        super().__init__(params)
        P = self.params
        self.T = self.col("travel_m")
        self.ks = self.col("k_solid_N_per_m")
        self.psi = self.col("absorption_ratio")
        self.vt = self.col("transition_speed_mps")
        self.lam = self.col("damping_s_per_m")
        self.kind = np.array([{"polynomial": 0, "power": 1, "table": 2}[p.curve] for p in P])
        deg = max([len(p.poly_N_per_m_i or []) for p in P] + [1])
        self.a = np.zeros((self.n, deg))
        for i, p in enumerate(P):
            if p.poly_N_per_m_i:
                self.a[i, : len(p.poly_N_per_m_i)] = p.poly_N_per_m_i
        self.pf = np.array([p.power_force_N or 0.0 for p in P])
        self.pu = np.array([p.power_stroke_m or 1.0 for p in P])
        self.pn = np.array([p.power_exponent or 1.0 for p in P])
        self.tab = Tables([np.array(p.loading_stroke_m or [0.0, 1.0]) for p in P],
                          [np.array(p.loading_force_N or [0.0, 0.0]) for p in P])
        self.f0_T = self.force(self.T, 0.0, self.initial_state())  # (1 - psi/2) F_L(T), the zero-rate force

    def block(self, i: int, tabs) -> list[float]:
        """Kernel parameters of instance ``i``: kind, curve form (0 polynomial, 1 power, 2 table),
        ``T, k_solid, psi, v_t, lambda``, power law ``F_ref, u_ref, n``, table ``(start, length)``,
        polynomial degree and coefficients."""
        start, n = self.tab.flat(i, tabs)
        return [float(RUBBER), float(self.kind[i]), self.T[i], self.ks[i], self.psi[i], self.vt[i], self.lam[i],
                self.pf[i], self.pu[i], self.pn[i], float(start), float(n), float(self.a.shape[1]),
                *[float(a) for a in self.a[i]]]

    _instances = staticmethod(_instances)

    def _loading_energy(self, u):
        u = np.maximum(u, 0.0)
        i = np.arange(1, self.a.shape[1] + 1)
        poly = np.sum(self.a * u[:, None] ** (i + 1) / (i + 1), axis=1)
        power = self.pf * self.pu / (self.pn + 1) * (u / self.pu) ** (self.pn + 1)
        return np.select([self.kind == 0, self.kind == 1], [poly, power], self.tab.energy(u))

    def stored(self, u, z):
        beyond = np.maximum(u - self.T, 0.0)
        e = (1 - 0.5 * self.psi) * self._loading_energy(np.minimum(u, self.T))
        return e + (self.f0_T + 0.5 * self.ks * beyond) * beyond
