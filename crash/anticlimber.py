"""Anticlimber: a gap that must close, then contact in compression, loading the structure behind it
(docs/physics.md §6, stage 5: after the coupler has been pushed back, the anticlimbers engage so that one car
cannot override the other, and the end structure / crumple zone takes the force).

``gap_m`` is this end's share of the distance between the anticlimber faces when the couplers touch.
While open the anticlimber carries nothing; at ``anticlimber_contact`` its structure (any element,
typically a ``crumple_zone``) is engaged at the structure's own rest stroke (its permanent set), so the
force is continuous; ``anticlimber_separation`` when it opens again (rebound).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from drawbar.buffers.base import Element, ElementParams, Num, check_level, family_of, parse_member, typical
from drawbar.buffers.composite import Member
from drawbar.buffers.tree import AC_CONTACT as CONTACT
from drawbar.buffers.tree import AC_OPEN as OPEN
from drawbar.buffers.tree import ANTICLIMBER, TreeFamily


class AnticlimberParams(ElementParams):
    model: str = "anticlimber"
    gap_m: Num = Field(ge=0, le=5, json_schema_extra=typical(0, 0.5), description="gap to close before contact (this end's share), m")
    structure: Any = Field(description="element behind the anticlimber (table or catalog name)")

    @field_validator("gap_m", mode="before")
    @classmethod
    def _gap(cls, v):
        if isinstance(v, (int, float)) and v < 0:
            raise ValueError(f"gap_m must be >= 0 (a negative gap would mean the faces overlap), got {v}")
        return v

    @field_validator("structure", mode="before")
    @classmethod
    def _structure(cls, v, info: ValidationInfo):
        return check_level(parse_member(v, "structure", info), "structure", 1,
                           "the structure behind an anticlimber is a plain element (a crumple zone, ...), "
                           "not a composite")


class Anticlimber(TreeFamily, Element):
    """Force, guards (the gap's contact and separation, then the structure's), rest stroke, reset and engage:
    ``buffers.tree``."""

    model = "anticlimber"
    Params = AnticlimberParams
    level = 1
    mode_names = {OPEN: "open", CONTACT: "contact"}

    @classmethod
    def examples(cls):
        from .crumple_zone import CrumpleZoneParams

        return [AnticlimberParams(gap_m=0.01, structure=CrumpleZoneParams(crush_m=(0.01, 0.3), force_N=(500e3, 500e3)))]

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return family_of(p.structure).is_rate_independent(p.structure)

    def __init__(self, params):
        super().__init__(params)
        self.gap = self.col("gap_m")
        self.sub = Member([p.structure for p in self.params])
        self.n_guards = 1 + self.sub.n_guards
        self.n_state = 1 + self.sub.width
        self.c0 = 1

    def _Z(self, z):
        return z[:, self.c0 : self.c0 + self.sub.width]

    def initial_state(self):
        z = np.zeros((self.n, self.n_state))
        self.sub.initial_state(self._Z(z))
        return z

    def block(self, i: int, tabs) -> list[float]:
        """Instance ``i`` as a part of a tree (``buffers.tree``): gap, the structure's guard count, its block."""
        return [float(ANTICLIMBER), self.gap[i], float(self.sub.n_guards), *self.sub.block(i, tabs)]

    def can_lock(self):
        return self.sub.can_lock()

    def stored(self, u, z):
        s = self.sub.stored(u - self.gap, self._Z(z))
        return np.where(z[:, 0] == CONTACT, s, 0.0)

    def describe(self, u, z):
        Z = self._Z(z)
        # an open anticlimber keeps its structure's state (permanent set): report it as it is
        us = np.where(z[:, 0] == CONTACT, u - self.gap, self.sub.rest_stroke(Z))
        rep = self.sub.describe(us, Z)
        out = []
        for i in range(self.n):
            out.append([{"part": "anticlimber", "kind": "anticlimber", "gap_m": float(self.gap[i]),
                         "contact": bool(z[i, 0] == CONTACT), "stored_J": 0.0, "dissipated_J": 0.0}]
                       + [dict(d, part="anticlimber." + d["part"]) for d in rep[i]])
        return out
