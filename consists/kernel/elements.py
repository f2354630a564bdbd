"""The element families the compiled kernel evaluates directly (not as a tree of parts): their kind
codes and their one implementation, which lives in the model's own file (``buffers/friction_real.py``,
``buffers/spring.py``, ``buffers/friction_theoretical.py``). Registering another one means its kind code
here, its lowering in :mod:`consists.kernel.lower` (``_ELEMENTS``) and a branch of
:func:`consists.kernel.rhs.evaluate_into`'s dispatch."""
from __future__ import annotations

from drawbar.buffers.base import NEVER
from drawbar.buffers.curves import interp, table
from drawbar.buffers.friction_real import FRICTION_REAL, friction_real
from drawbar.buffers.friction_theoretical import FRICTION_THEORETICAL, friction_theoretical
from drawbar.buffers.friction_theoretical import LOCKED as FT_LOCKED
from drawbar.buffers.friction_theoretical import bounds as friction_theoretical_bounds
from drawbar.buffers.spring import SPRING, spring

TREE = 20  # any other family: a tree of parts (buffers.tree), a lone leaf being the smallest

__all__ = ["NEVER", "FRICTION_REAL", "FRICTION_THEORETICAL", "FT_LOCKED", "SPRING", "TREE", "friction_real",
           "friction_theoretical", "friction_theoretical_bounds", "interp", "spring", "table"]
