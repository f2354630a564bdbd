"""The one helper of elements built from other elements (side-buffer pairs, unlike gears in series, the
crash composites: coupler stack, anticlimber, parallel load paths).

A composite family holds N instances; its member ``p`` of instance ``i`` is any element (or none).
:class:`Member` groups the N members by model, keeps one vectorised element object per model (each
model is still evaluated as one family) and keeps their states in the columns
``[offset, offset + width)`` of the ``z`` it is handed (the protocol lets an element change ``z`` only
in ``reset``, so the members' states must live there too, and a snapshot of ``z`` covers them). An empty
member is a null object: no force, no guards, never at rest (:data:`BIG`).
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .base import ElementParams, family_of

BIG = 1e6  # a stroke 'never reached' (m): finite, so no inf * 0 arithmetic


class _Part:
    """The instances of one model inside a member: their indices and their vectorised element."""

    def __init__(self, params: list[ElementParams], idx):
        self.idx = np.asarray(idx, dtype=int)
        self.elem = family_of(params[0])(params)
        self.ns = self.elem.n_state


class Member:
    """One member of every instance of a composite (``None``: that instance has none)."""

    def __init__(self, params: Sequence[ElementParams | None], offset: int = 0):
        self.n = len(params)
        self.offset = offset
        by: dict[str, list[int]] = {}
        for i, p in enumerate(params):
            if p is not None:
                by.setdefault(p.model, []).append(i)
        self.parts = [_Part([params[i] for i in idx], idx) for idx in by.values()]
        self.part_of = np.full(self.n, -1, dtype=int)
        self.local = np.zeros(self.n, dtype=int)
        for k, part in enumerate(self.parts):
            self.part_of[part.idx] = k
            self.local[part.idx] = np.arange(part.idx.size)
        self.present = self.part_of >= 0
        # one model in every instance, in order: evaluate on views of z, without gathering
        self.whole = len(self.parts) == 1 and bool(self.present.all())
        self.width = max([p.ns for p in self.parts], default=1)
        self.n_guards = max([p.elem.n_guards for p in self.parts], default=0)

    def _cols(self, part):
        return slice(self.offset, self.offset + part.ns)

    def _z(self, z, part):
        """The member's state block of ``part`` (a view when ``whole``, else a gathered copy)."""
        return z[:, self._cols(part)] if self.whole else z[part.idx, self._cols(part)]

    def _args(self, part, arrays):
        return arrays if self.whole else [a[part.idx] for a in arrays]

    # --- state ------------------------------------------------------------------------------
    def initial_state(self, z):
        for part in self.parts:
            z[part.idx, self._cols(part)] = part.elem.initial_state()

    def rest_stroke(self, z):
        out = np.full(self.n, BIG)
        for part in self.parts:
            out[part.idx] = part.elem.rest_stroke(self._z(z, part))
        return out

    def block(self, i: int, tabs) -> list[float]:
        """Instance ``i``'s member as a block of the composite's tree (``buffers.tree``): its element's own
        block, or an empty slot."""
        if not self.present[i]:
            return [0.0]  # buffers.tree.EMPTY
        part = self.parts[self.part_of[i]]
        return part.elem.block(int(self.local[i]), tabs)

    def mode(self, z):
        return np.where(self.present, z[:, self.offset], 0.0)

    # --- mechanics (force, guards and bounds: the composite's tree, buffers.tree) ------------------
    def stored(self, u, z):
        out = np.zeros(self.n)
        for part in self.parts:
            out[part.idx] = part.elem.stored(*self._args(part, (u,)), self._z(z, part))
        return out

    def rigid(self, z):
        out = np.zeros(self.n, dtype=bool)
        for part in self.parts:
            out[part.idx] = part.elem.rigid(self._z(z, part))
        return out

    def can_lock(self) -> np.ndarray:
        out = np.zeros(self.n, dtype=bool)
        for part in self.parts:
            out[part.idx] = part.elem.can_lock()
        return out

    def describe(self, u, z) -> list[list[dict]]:
        out: list[list[dict]] = [[] for _ in range(self.n)]
        for part in self.parts:
            rep = part.elem.describe(*self._args(part, (u,)), self._z(z, part))
            for loc, i in enumerate(part.idx):
                out[i] = rep[loc]
        return out

    def mode_names(self) -> dict[int, str]:
        """The mode names of every model in the member (codes of different models may coincide)."""
        out: dict[int, str] = {}
        for part in self.parts:
            out.update(part.elem.mode_names)
        return out
