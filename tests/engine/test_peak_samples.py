"""Peak samples at stroke-rate flips (``Integrator._flip_peaks``): a connection evaluated from its two
bodies alone, at its own instant inside the step, must give what a whole-train evaluation gives there.
Both sides of the comparison are the compiled path: this is not a twin comparison."""
from __future__ import annotations

import numpy as np
import pytest

from drawbar.consists.builder import build
from drawbar.consists.history import HistoryRecorder
from drawbar.consists.kernel import attach
from drawbar.consists.run import simulate, summary
from drawbar.consists.scenario import validate

from .test_kernel import example, _randomise, _systems


def _cases():
    yield from _systems()
    for name in ("two_car_impact.toml", "en15227_s1_identical_units.toml", "en15227_s2_80t_wagon.toml",
                 "en15227_s3_15t_obstacle.toml"):  # series, parallels, crash parts; one unit in series
        yield name, example(name)


@pytest.mark.parametrize("name,doc", list(_cases()), ids=[n for n, _ in _cases()])
def test_one_connection_alone_equals_the_train_evaluation(name, doc):
    """The peak samples at stroke-rate flips evaluate a connection from its two bodies alone, each at its
    own instant of the step: force and stroke equal those of a whole-train evaluation of the dense
    output there, for every compliant connection, in random states and modes, connections asked for
    in a random order and subset."""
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
        J = rng.permutation(system.m)[: max(1, (3 * system.m) // 4)]
        th = rng.uniform(0.0, 1.0, J.size)
        S, d = kern.forces_at(y0, K, h, th, J)
        for q, j in enumerate(J):
            _, aux = kern.evaluate(t0 + th[q] * h, kern.dense(y0, K, h, th[q]))
            if aux.rigid[j]:
                continue
            assert S[q] == pytest.approx(aux.S[j], rel=1e-14, abs=1e-9), f"{name}, trial {trial}, connection {j}"
            assert d[q] == pytest.approx(aux.d[j], rel=1e-14, abs=1e-15)
            checked += 1
    assert checked > 20 * len(J) // 2


@pytest.mark.parametrize("name", ["shunting_impact.toml", "freight_emergency_braking.toml",
                                  "en15227_s1_identical_units.toml"])
def test_peaks_do_not_depend_on_a_recorder(name):
    """What the summary reports (peaks, their times, gear travels) is the same, to the bit, whether or not
    a recorder listens: a recorder gets extra whole samples where a flip raised a peak, which must not
    feed back into the peaks."""
    doc = example(name)
    sc = validate(doc)
    runs = []
    for rec in (None, HistoryRecorder()):
        result, system, _ = simulate(sc, "", rec)
        assert result.status == "complete"
        runs.append(summary(result, system, sc)["connections"])
    keys = ("max_compression_N", "t_max_compression_s", "max_tension_N", "t_max_tension_s", "max_gear_travel_m")
    for a, b in zip(*runs):
        assert [a[k] for k in keys] == [b[k] for k in keys], a["name"]
