"""Parallel composite: load paths side by side at one vehicle end, e.g. the coupler stack in parallel
with the anticlimber and crumple zone (docs/physics.md §6, stages 2 to 6).

All paths see the same stroke and their forces add. Each path keeps its own gap and modes (an
``anticlimber`` is open until its gap closes; a sheared ``coupler_stack`` carries nothing). A rigid
path makes the whole end rigid, its admissible force interval shifted by the forces of the others.
When the coupler is sheared off and no other path carries force, ``free_motion`` is logged: the
bodies move freely over the remaining gap (stage 4). Force, guards, rest stroke and bounds are the
compiled tree's (``buffers.tree``: ``node_force``, ``path_share``, ``node_bounds``), and so are its
reset and engage (``node_reset``, ``node_engage``).
"""
from __future__ import annotations

from typing import Any

import numpy as np
from pydantic import Field, ValidationInfo, field_validator

from drawbar.buffers.base import Element, ElementParams, check_level, family_of, parse_member
from drawbar.buffers.composite import Member
from drawbar.buffers.tree import PARALLEL, TreeFamily


class ParallelParams(ElementParams):
    model: str = "parallel"
    parts: tuple[Any, ...] = Field(min_length=1, description="load paths (element tables or catalog names)")

    @field_validator("parts", mode="before")
    @classmethod
    def _parts(cls, v, info: ValidationInfo):
        if not isinstance(v, (list, tuple)):
            raise ValueError(f"parts must be a list of element tables, got {v!r}")
        return tuple(check_level(parse_member(p, f"parts[{k}]", info), f"parts[{k}]", 2,
                                 "a load path is an element, an anticlimber or a side-buffer pair, not a parallel "
                                 "or a series") for k, p in enumerate(v))


class Parallel(TreeFamily, Element):
    model = "parallel"
    Params = ParallelParams
    level = 2
    mode_names = {0: "paths"}

    @classmethod
    def examples(cls):
        from drawbar.buffers.spring import SpringParams

        from .anticlimber import AnticlimberParams
        from .coupler_stack import CouplerStackParams
        from .crumple_zone import CrumpleZoneParams
        from .deformation_tube import DeformationTubeParams

        return [ParallelParams(parts=(
            CouplerStackParams(gear=SpringParams(k_N_per_m=5e6, travel_m=0.04, k_solid_N_per_m=150e6),
                               tube=DeformationTubeParams(crush_force_N=300e3, elastic_stiffness_N_per_m=100e6,
                                                          crush_stroke_m=0.02),
                               shear_force_N=450e3),
            AnticlimberParams(gap_m=0.01, structure=CrumpleZoneParams(crush_m=(0.005, 0.3), force_N=(600e3, 600e3))),
        ))]

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return all(family_of(q).is_rate_independent(q) for q in p.parts)

    def __init__(self, params):
        super().__init__(params)
        P = max(len(p.parts) for p in self.params)
        self.slots = [Member([p.parts[k] if k < len(p.parts) else None for p in self.params]) for k in range(P)]
        self.cols = []
        c = 2  # z[:, 0] mode code (for logs), z[:, 1] pending free-motion flag
        for s in self.slots:
            self.cols.append(slice(c, c + s.width))
            c += s.width
        self.n_state = c
        self.gcols = []
        g = 1
        for s in self.slots:
            self.gcols.append(slice(g, g + s.n_guards))
            g += s.n_guards
        self.n_guards = g

    def _Z(self, z, k):
        return z[:, self.cols[k]]

    def initial_state(self):
        z = np.zeros((self.n, self.n_state))
        for k, s in enumerate(self.slots):
            s.initial_state(self._Z(z, k))
        return self._with_codes(z)

    def block(self, i: int, tabs) -> list[float]:
        """Instance ``i`` as a node of a tree (``buffers.tree``): the number of paths, per path ``(block
        offset, z offset, guard offset)``, then the paths' blocks."""
        head, blocks = [float(PARALLEL), float(len(self.slots))], []
        at = 2 + 3 * len(self.slots)
        for k, slot in enumerate(self.slots):
            head += [float(at + len(blocks)), float(self.cols[k].start), float(self.gcols[k].start)]
            blocks += slot.block(i, tabs)
        return head + blocks

    def can_lock(self):
        out = np.zeros(self.n, dtype=bool)
        for s in self.slots:
            out |= s.can_lock()
        return out

    def stored(self, u, z):
        return np.sum([s.stored(u, self._Z(z, k)) for k, s in enumerate(self.slots)], axis=0)

    def describe(self, u, z):
        out = [[] for _ in range(self.n)]
        for k, s in enumerate(self.slots):
            rep = s.describe(u, self._Z(z, k))
            for i in range(self.n):
                out[i].extend(rep[i])
        return out
