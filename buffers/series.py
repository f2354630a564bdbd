"""Two unlike gears in series at one interface (the draft gears of two different cars).

Equal force, strokes add (docs/physics.md §2): for a total stroke ``u`` the split ``u = u_A + u_B`` solves
``f_A(u_A) = f_B(u_B)`` — a scalar root of an increasing function, found by a bracketed Illinois
(regula falsi) iteration each evaluation, so that the composition gives exactly
``x(F) = x_A(F) + x_B(F)`` (no averaging of forces or stiffnesses). Each member keeps its own modes
(state columns of ``z``) and guards; a member in a rigid (locked) mode keeps its stroke, the other
takes all the motion; both rigid make the composite rigid, with the intersection of their bounds.
The composition is written once, compiled, in :mod:`buffers.tree` (``series_strokes``, ``tree_force``,
``series_guards``, and its reset ``tree_reset``: the member a guard belongs to, at its stroke of the split);
this file holds the schema, the states and the energy.

Members must be rate independent (force a function of stroke and mode only): with a stroke-rate
dependent member the split would be a dynamic state of the massless node between the gears, which
the element protocol does not integrate. Stroke rates are split in the ratio of the compliances
(``w_A k_A = w_B k_B``), which is what the members' reversal guards need.
"""
from __future__ import annotations

import numpy as np
from pydantic import Field, SerializeAsAny, ValidationInfo, field_validator, model_validator

from .base import Element, ElementParams, check_level, family_of, parse_member
from .composite import Member
from .tree import SERIES, SERIES_CODE, TreeFamily, series_members


class SeriesParams(ElementParams):
    model: str = "series"
    a: SerializeAsAny[ElementParams] = Field(description="first member (front car's gear)")
    b: SerializeAsAny[ElementParams] = Field(description="second member (rear car's gear)")

    @field_validator("a", "b", mode="before")
    @classmethod
    def _member(cls, v, info: ValidationInfo):
        return check_level(parse_member(v, info.field_name, info), info.field_name, 3,
                           "a member of a series is a gear, a parallel of load paths or a part, not another series")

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


class Series(TreeFamily, Element):
    model = "series"
    Params = SeriesParams
    level = 3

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
        self.mode_names = {ca * SERIES_CODE + cb: f"{na}+{nb}" for ca, na in self.A.mode_names().items()
                           for cb, nb in self.B.mode_names().items()}

    # --- state ------------------------------------------------------------------------------
    def initial_state(self):
        z = np.zeros((self.n, self.n_state))
        self.A.initial_state(z)
        self.B.initial_state(z)
        return self._with_codes(z)

    def block(self, i: int, tabs) -> list[float]:
        """Instance ``i`` as a tree (``buffers.tree``): per member ``(block offset, z offset, guard
        offset)``, then the two members' blocks."""
        a, b = self.A.block(i, tabs), self.B.block(i, tabs)
        return [float(SERIES), 7.0, float(self.A.offset), 0.0, 7.0 + len(a), float(self.B.offset),
                float(self.A.n_guards), *a, *b]

    def _strokes(self, u, w, z):
        """Each member's stroke and rate, ``(u_A, u_B, w_A, w_B)``, from the compiled split."""
        ua, wa = series_members(*self._arrays_for(u, w, z))
        return ua, u - ua, wa, w - wa

    def can_lock(self):
        return self.A.can_lock() & self.B.can_lock()  # rigid as a whole only when both members are

    def stored(self, u, z):
        uA, uB, *_ = self._strokes(u, 0.0, z)
        return self.A.stored(uA, z) + self.B.stored(uB, z)

    def describe(self, u, z):
        """The members' own parts, tagged ``A.`` and ``B.``, at their strokes of the split."""
        uA, uB, *_ = self._strokes(u, 0.0, z)
        out: list[list[dict]] = [[] for _ in range(self.n)]
        for tag, member, um in (("A", self.A, uA), ("B", self.B, uB)):
            for i, rep in enumerate(member.describe(um, z)):
                out[i].extend(dict(d, part=f"{tag}.{d['part']}") for d in rep)
        return out
