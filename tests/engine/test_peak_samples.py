"""Peak samples at stroke-rate flips (``Integrator._flip_peaks``): a connection evaluated from its two
bodies alone, at its own instant inside the step, must give what a whole-train evaluation gives there.
Both sides of the comparison are the compiled path: this is not a twin comparison."""
from __future__ import annotations

import numpy as np
import pytest

from drawbar.consists.builder import build
from drawbar.consists.kernel import attach
from drawbar.consists.scenario import validate

from .test_kernel import _randomise, _systems


@pytest.mark.parametrize("name,doc", list(_systems()), ids=[n for n, _ in _systems()])
def test_one_connection_alone_equals_the_train_evaluation(name, doc):
    """The peak samples at stroke-rate flips evaluate a connection from its two bodies alone, each at its
    own instant of the step: force and stroke equal those of a whole-train evaluation of the dense
    output there, for every compliant connection, in random states and modes."""
    system, _ = build(validate(doc))
    assert attach(system, "compiled") == "compiled"
    kern = system.kernel
    rng = np.random.default_rng(11)
    checked = 0
    for trial in range(20):
        y0 = _randomise(system, rng)
        K = rng.normal(0.0, 1.0, (7, y0.size))
        h = rng.uniform(1e-4, 1e-2)
        t0 = rng.uniform(0, 20)
        J = np.arange(system.m)
        th = rng.uniform(0.0, 1.0, J.size)
        S, d = kern.forces_at(y0, K, h, th, J)
        for q, j in enumerate(J):
            _, aux = kern.evaluate(t0 + th[q] * h, kern.dense(y0, K, h, th[q]))
            if aux.rigid[j]:
                continue
            assert S[q] == pytest.approx(aux.S[j], rel=1e-12, abs=1e-9), f"{name}, trial {trial}, connection {j}"
            assert d[q] == pytest.approx(aux.d[j], rel=1e-12, abs=1e-15)
            checked += 1
    assert checked > 20 * system.m // 2
