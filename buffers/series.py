"""Two unlike gears in series at one interface (the draft gears of two different cars).

Equal force, strokes add (docs/physics.md §2): for a total stroke ``u`` the split ``u = u_A + u_B`` solves
``f_A(u_A) = f_B(u_B)`` — a scalar root of an increasing function, found by a bracketed Illinois
(regula falsi) iteration each evaluation, so that the composition gives exactly
``x(F) = x_A(F) + x_B(F)`` (no averaging of forces or stiffnesses). Each member keeps its own modes
(state columns of ``z``) and guards; a member in a rigid (locked) mode keeps its stroke, the other
takes all the motion; both rigid make the composite rigid, with the intersection of their bounds.

Members must be rate independent (force a function of stroke and mode only): with a stroke-rate
dependent member the split would be a dynamic state of the massless node between the gears, which
the element protocol does not integrate. Stroke rates are split in the ratio of the compliances
(``w_A k_A = w_B k_B``), which is what the members' reversal guards need.
"""
from __future__ import annotations

import numpy as np
from pydantic import Field, SerializeAsAny, ValidationInfo, field_validator, model_validator

from .base import Element, ElementParams, family_of, parse_member
from .composite import Member

_CODE = 100  # composite mode code = mode_A * _CODE + mode_B


class SeriesParams(ElementParams):
    model: str = "series"
    a: SerializeAsAny[ElementParams] = Field(description="first member (front car's gear)")
    b: SerializeAsAny[ElementParams] = Field(description="second member (rear car's gear)")

    @field_validator("a", "b", mode="before")
    @classmethod
    def _member(cls, v, info: ValidationInfo):
        return parse_member(v, info.field_name, info)

    @model_validator(mode="after")
    def _rate_free(self):
        for name in ("a", "b"):
            p = getattr(self, name)
            if not family_of(p).is_rate_independent(p):
                raise ValueError(
                    f"member {name} ({p.model!r}) depends on the stroke rate: two gears in series need rate-"
                    "independent members (the split between them would be a dynamic state); use the same "
                    "gear on both cars or a rate-independent model")
        return self


class Series(Element):
    model = "series"
    Params = SeriesParams

    @classmethod
    def examples(cls):
        from .friction_real import FrictionRealParams
        from .friction_theoretical import FrictionTheoreticalParams
        from .screw_coupling import ScrewCouplingParams
        from .spring import SpringParams

        aar = FrictionRealParams(loading_stroke_m=[0, 0.00345, 0.0188, 0.0568], loading_force_N=[0, 120e3, 681e3, 1352e3],
                                 unloading_stroke_m=[0, 0.00345, 0.05375], unloading_force_N=[0, 120e3, 284e3],
                                 k_lock_N_per_m=99.2e6)
        return [
            SeriesParams(a=aar, b=SpringParams(k_N_per_m=15e6, travel_m=0.06)),
            SeriesParams(a=aar, b=ScrewCouplingParams(draw_gear_k_N_per_m=8e6, draw_gear_preload_N=30e3,
                                                      draw_gear_travel_m=0.06, link_k_N_per_m=150e6)),
            SeriesParams(a=FrictionTheoreticalParams(kL_N_per_m=20e6, kU_N_per_m=5e6, travel_m=0.08),
                         b=SpringParams(k_N_per_m=15e6, travel_m=0.06)),
        ]

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return all(family_of(q).is_rate_independent(q) for q in (p.a, p.b))

    def __init__(self, params):
        super().__init__(params)
        self.A = Member([p.a for p in self.params], 3)
        self.B = Member([p.b for p in self.params], 3 + self.A.width)
        self.n_state = 3 + self.A.width + self.B.width  # code, frozen u_A, frozen u_B, members
        self.n_guards = self.A.n_guards + self.B.n_guards
        self._ratio = np.full(self.n, 0.5)  # last split u_A / u: the next solve starts there
        self._slope = np.full(self.n, 1e7)  # last d(f_A - f_B)/du_A (N/m)
        self.mode_names = {ca * _CODE + cb: f"{na}+{nb}" for ca, na in self.A.mode_names().items()
                           for cb, nb in self.B.mode_names().items()}

    # --- state ------------------------------------------------------------------------------
    def _code(self, z):
        z[:, 0] = self.A.mode(z) * _CODE + self.B.mode(z)

    def initial_state(self):
        z = np.zeros((self.n, self.n_state))
        self.A.initial_state(z)
        self.B.initial_state(z)
        self._code(z)
        return z

    def engage(self, i, z):
        self.A.engage(i, z)
        self.B.engage(i, z)
        z[i, 1:3] = 0.0
        self._code(z)

    def rest_stroke(self, z):
        return self.A.rest_stroke(z) + self.B.rest_stroke(z)

    # --- the split ----------------------------------------------------------------------------
    def _fa(self, x, z):
        return np.maximum(self.A.force(x, np.zeros_like(x), z), 0.0)

    def _fb(self, x, z):
        return np.maximum(self.B.force(x, np.zeros_like(x), z), 0.0)

    def _solve(self, u, z):
        """``u_A`` with ``f_A(u_A) = f_B(u - u_A)`` on [0, u].

        Two Newton steps from the previous split (the members are piecewise smooth, so this usually
        lands on the root); where that does not converge, a bracketed Illinois regula falsi on [0, u].
        """
        hi_u = np.maximum(u, 0.0)
        h = lambda x: self._fa(x, z) - self._fb(u - x, z)  # noqa: E731  non-decreasing in x

        x0 = np.clip(self._ratio * hi_u, 0.0, hi_u)
        h0 = h(x0)
        x1 = np.clip(x0 - h0 / self._slope, 0.0, hi_u)
        h1 = h(x1)
        ftol = 1e-12 * (np.abs(self._fa(x1, z)) + 1.0)
        ok = np.abs(h1) <= ftol
        if not ok.all():
            dx = x1 - x0
            sec = np.where(np.abs(dx) > 0, (h1 - h0) / np.where(np.abs(dx) > 0, dx, 1.0), self._slope)
            sec = np.where(sec > 0, sec, self._slope)
            self._slope = sec
            x2 = np.clip(x1 - h1 / sec, 0.0, hi_u)
            h2 = h(x2)
            ok2 = np.abs(h2) <= 1e-12 * (np.abs(self._fa(x2, z)) + 1.0)
            x1 = np.where(ok, x1, np.where(ok2, x2, x1))
            ok = ok | ok2
            if not ok.all():
                x1 = np.where(ok, x1, self._illinois(u, hi_u, h))
        pos = hi_u > 0
        self._ratio = np.where(pos, x1 / np.where(pos, hi_u, 1.0), self._ratio)
        return x1

    def _illinois(self, u, hi_u, h):
        lo, hi = np.zeros(self.n), hi_u.copy()
        hlo, hhi = h(lo), h(hi)
        x = np.where(hlo >= 0, lo, np.where(hhi <= 0, hi, 0.5 * (lo + hi)))
        act = (hlo < 0) & (hhi > 0)
        side = np.zeros(self.n, dtype=int)
        scale = np.maximum(np.abs(hlo), np.abs(hhi)) + 1.0
        for _ in range(200):
            if not act.any():
                break
            den = hhi - hlo
            xr = np.where(den > 0, lo - hlo * (hi - lo) / np.where(den > 0, den, 1.0), 0.5 * (lo + hi))
            xr = np.where((xr > lo) & (xr < hi), xr, 0.5 * (lo + hi))
            x = np.where(act, xr, x)
            hx = h(x)
            left = act & (hx < 0)
            right = act & (hx > 0)
            # Illinois: halve the retained end's value when the same end is kept twice
            hhi = np.where(left & (side == -1), 0.5 * hhi, hhi)
            hlo = np.where(right & (side == 1), 0.5 * hlo, hlo)
            lo, hlo = np.where(left, x, lo), np.where(left, hx, hlo)
            hi, hhi = np.where(right, x, hi), np.where(right, hx, hhi)
            side = np.where(left, -1, np.where(right, 1, side))
            act &= (hx != 0) & (hi - lo > 1e-15 * (1.0 + hi_u)) & (np.abs(hx) > 1e-13 * scale)
        return x

    def _strokes(self, u, z):
        rA, rB = self.A.rigid(z), self.B.rigid(z)
        uA = np.where(rA, z[:, 1], np.where(rB, u - z[:, 2], self._solve(u, z)))
        return uA, u - uA, rA, rB

    def _state(self, u, w, z):
        uA, uB, rA, rB = self._strokes(u, z)
        eps = 1e-7
        kA = (self._fa(uA + eps, z) - self._fa(np.maximum(uA - eps, 0.0), z)) / (uA + eps - np.maximum(uA - eps, 0.0))
        kB = (self._fb(uB + eps, z) - self._fb(np.maximum(uB - eps, 0.0), z)) / (uB + eps - np.maximum(uB - eps, 0.0))
        ksum = kA + kB
        self._slope = np.where(ksum > 0, ksum, self._slope)  # Newton slope of the next split
        share = np.where(ksum > 0, kB / np.where(ksum > 0, ksum, 1.0), 0.5)
        wA = np.where(rA, 0.0, np.where(rB, w, w * share))
        return uA, uB, wA, w - wA, rA, rB

    # --- mechanics ------------------------------------------------------------------------------
    def force(self, u, w, z):
        uA, uB, rA, rB = self._strokes(u, z)
        return np.where(rA, self._fb(uB, z), self._fa(uA, z))

    def rigid(self, z):
        return self.A.rigid(z) & self.B.rigid(z)

    def bounds(self, u, z):
        uA = z[:, 1]
        loA, hiA = self.A.bounds(uA, z)
        loB, hiB = self.B.bounds(u - uA, z)
        return np.maximum(loA, loB), np.minimum(hiA, hiB)

    @staticmethod
    def _snap(f, rigid, lo, hi):
        """The force a locked member sees: within round-off of a bound it is at the bound (the split
        is solved to ~1e-13, and a locked member must not unlock on that)."""
        tol = 1e-8 * np.maximum(np.abs(f), 1.0)
        f = np.where(rigid & (f > hi) & (f - hi < tol), hi, f)
        return np.where(rigid & (f < lo) & (lo - f < tol), lo, f)

    def guards(self, u, w, f, z):
        uA, uB, wA, wB, rA, rB = self._state(u, w, z)
        fA = self._snap(f, rA, *self.A.bounds(uA, z)) if rA.any() else f
        fB = self._snap(f, rB, *self.B.bounds(uB, z)) if rB.any() else f
        return np.concatenate([self.A.guards(uA, wA, fA, z), self.B.guards(uB, wB, fB, z)], axis=1)

    def reset(self, i, k, u, w, f, z):
        uu, ww = np.full(self.n, u), np.full(self.n, w)
        uA, uB, wA, wB, rA, rB = (a[i] for a in self._state(uu, ww, z))
        if k < self.A.n_guards:
            kind = self.A.reset(i, k, float(uA), float(wA), f, z)
        else:
            kind = self.B.reset(i, k - self.A.n_guards, float(uB), float(wB), f, z)
        if self.A.rigid(z)[i] and not rA:
            z[i, 1] = uA
        if self.B.rigid(z)[i] and not rB:
            z[i, 2] = uB
        self._code(z)
        return kind

    def stored(self, u, z):
        uA, uB, *_ = self._strokes(u, z)
        return self.A.stored(uA, z) + self.B.stored(uB, z)

    def describe(self, u, z):
        """The members' own parts, tagged ``A.`` and ``B.``, at their strokes of the split."""
        uA, uB, *_ = self._strokes(u, z)
        out: list[list[dict]] = [[] for _ in range(self.n)]
        for tag, member, um in (("A", self.A, uA), ("B", self.B, uB)):
            for i, rep in enumerate(member.describe(um, z)):
                out[i].extend(dict(d, part=f"{tag}.{d['part']}") for d in rep)
        return out
