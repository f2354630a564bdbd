"""Every element family's force, guards, rest stroke, rigid mask and bounds come from its one compiled
implementation (``buffers/jit.py: KernelFamily``, the composites' ``buffers/tree.py``): no family defines
them again in Python, where a second copy could drift from the one the compiled train runs (issue 13).
Resets and stored energy are written once, in Python (a real friction gear's reset calls its compiled
one)."""
from drawbar.buffers.jit import KernelFamily
from drawbar.buffers.tree import TreeFamily
from drawbar.consists.registry import models

COMPILED = ("force", "guards", "rest_stroke", "rigid", "bounds")
COMPOSITES = {"series", "side_buffers", "anticlimber", "parallel"}


def test_every_family_takes_its_mechanics_from_the_compiled_implementation():
    for name, cls in models().items():
        assert issubclass(cls, KernelFamily), name
        for method in COMPILED:
            owner = next(c for c in cls.__mro__ if method in vars(c))
            assert owner is KernelFamily, (name, method, owner.__name__)
        assert issubclass(cls, TreeFamily) == (name in COMPOSITES), name
