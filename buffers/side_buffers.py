"""Side-buffer pair (European practice): two identical buffers side by side, acting in compression.

The two buffers of one car end work in parallel: equal stroke, forces add, so the pair gives
``n_parallel`` times one buffer's force and stored energy (docs/physics.md §2: a car end with side
buffers has the pair in compression and a screw coupling in tension). One buffer is any element
model (spring, rubber, hydraulic, a catalog name); the pair is the vehicle's ``buff_gear`` and a screw
coupling (``screw_coupling``) its ``draft_gear``. Curved-track effects (unequal buffer strokes) are
outside a longitudinal model.
"""
from __future__ import annotations

import numpy as np
from pydantic import Field, SerializeAsAny, ValidationInfo, field_validator

from .base import Count, Element, ElementParams, check_level, family_of, parse_member
from .composite import Member
from .tree import SIDE_BUFFERS, TreeFamily


class SideBuffersParams(ElementParams):
    model: str = "side_buffers"
    buffer: SerializeAsAny[ElementParams] = Field(description="one buffer: element table or catalog name")
    n_parallel: Count = Field(2, ge=1, le=4, description="buffers side by side at one car end")

    @field_validator("buffer", mode="before")
    @classmethod
    def _buffer(cls, v, info: ValidationInfo):
        return check_level(parse_member(v, "buffer", info), "buffer", 1,
                           "one buffer is a plain element (spring, rubber, hydraulic, ...), not a composite")


class SideBuffers(TreeFamily, Element):
    """The pair's force, guards, rest stroke and reset: ``buffers.tree`` (``n_parallel`` times one buffer)."""

    model = "side_buffers"
    Params = SideBuffersParams
    level = 1

    @classmethod
    def examples(cls):
        from .rubber import RubberParams
        from .spring import SpringParams

        return [
            SideBuffersParams(buffer=RubberParams(curve="power", power_force_N=0.6e6, power_stroke_m=0.105,
                                                  power_exponent=2.0, absorption_ratio=0.4, travel_m=0.105)),
            SideBuffersParams(buffer=SpringParams(k_N_per_m=5e6, preload_N=20e3, travel_m=0.105)),
        ]

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return family_of(p.buffer).is_rate_independent(p.buffer)

    def __init__(self, params):
        super().__init__(params)
        self.one = Member([p.buffer for p in self.params])
        self.n_state = self.one.width
        self.n_guards = self.one.n_guards
        self.mode_names = self.one.mode_names()
        self.n_parallel = self.col("n_parallel")

    def initial_state(self):
        z = np.zeros((self.n, self.n_state))
        self.one.initial_state(z)
        return z

    def block(self, i: int, tabs) -> list[float]:
        """Instance ``i`` as a part of a tree (``buffers.tree``): ``n_parallel``, then one buffer's block."""
        return [float(SIDE_BUFFERS), self.n_parallel[i], *self.one.block(i, tabs)]

    def can_lock(self):
        return self.one.can_lock()

    def stored(self, u, z):
        return self.n_parallel * self.one.stored(u, z)
