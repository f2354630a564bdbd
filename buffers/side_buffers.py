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
from pydantic import Field, SerializeAsAny, field_validator

from .base import Element, ElementParams, Count
from .composite import Member, member_params, rate_independent


class SideBuffersParams(ElementParams):
    model: str = "side_buffers"
    buffer: SerializeAsAny[ElementParams] = Field(description="one buffer: element table or catalog name")
    n_parallel: Count = Field(2, ge=1, le=4, description="buffers side by side at one car end")

    @field_validator("buffer", mode="before")
    @classmethod
    def _buffer(cls, v):
        return member_params(v, "buffer")


class SideBuffers(Element):
    model = "side_buffers"
    Params = SideBuffersParams
    modes: dict = {}
    n_guards = 1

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
        return rate_independent(p.buffer)

    def __init__(self, params):
        super().__init__(params)
        self.one = Member([p.buffer for p in self.params], 0)
        self.n_state = self.one.width
        self.n_guards = self.one.n_guards
        self.np = self.col("n_parallel")
        self.modes = {}
        for part in self.one.parts:
            self.modes.update(part.elem.modes)

    def initial_state(self):
        z = np.zeros((self.n, self.n_state))
        self.one.initial_state(z)
        return z

    def engage(self, i, z):
        self.one.engage(i, z)

    def rest_stroke(self, z):
        return self.one.rest_stroke(z)

    def force(self, u, w, z):
        return self.np * self.one.force(u, w, z)

    def rigid(self, z):
        return self.one.rigid(z)

    def bounds(self, u, z):
        lo, hi = self.one.bounds(u, z)
        return self.np * lo, self.np * hi

    def guards(self, u, w, f, z):
        return self.one.guards(u, w, f / self.np, z)

    def reset(self, i, k, u, w, f, z):
        return self.one.reset(i, k, u, w, f / self.np[i], z)

    def stored(self, u, z):
        return self.np * self.one.stored(u, z)
