"""The compiled integration loop (``consists.kernel.solver.advance``) against the Python loop it replaces
for the steps it can take: the same run step for step.

Both runs use the compiled right-hand side; only who drives the steps differs (``Integrator.compiled_loop``).
The compiled loop takes the steps whose events are all kinks of real friction gears (it resets those
itself) and hands every other step back, so the events, their times, the peaks with their times, the
gear travels, the final state and the energy balance must be *identical*, not close: the same arithmetic
in the same order. The cases reach every way the loop returns (kinks only, a lock or a brake hold handed
over, a scheduled input change, a cascade after a reset).
"""
from __future__ import annotations

import copy

import numpy as np
import pytest

from drawbar.consists.builder import build
from drawbar.consists.integrator import Integrator
from drawbar.consists.kernel import attach
from drawbar.consists.run import solver_options
from drawbar.consists.scenario import validate
from tests.engine.test_kernel import aar_freight, example, traction_then_dynamic_brake, unlike_real_gears


def _run(doc, compiled_loop: bool):
    sc = validate(copy.deepcopy(doc))
    system, _ = build(sc)
    assert attach(system, "compiled") == "compiled"
    integrator = Integrator(system, solver_options(sc))
    integrator.compiled_loop = compiled_loop
    return integrator.run(sc.run.t_end_s)


def _real_gears_everywhere(doc):
    for vt in doc["vehicles"].values():
        vt.pop("buff_gear", None), vt.pop("draft_gear", None)
        vt["gear"] = "aar-standard-friction"
    return doc


CASES = {
    "aar freight to standstill": (aar_freight(), 0.5),
    "unlike real gears in series": (unlike_real_gears(), 0.0),  # a series is a tree: every kink handed over
    "theoretical gears (locks)": (example("freight_emergency_braking.toml", 8.0), 0.0),
    "real gears, traction notches": (_real_gears_everywhere(traction_then_dynamic_brake()), 0.3),
    "real gears, shunting impact": (_real_gears_everywhere(example("shunting_impact.toml", 4.0)), 0.3),
}


@pytest.mark.parametrize("name", list(CASES))
def test_the_compiled_loop_takes_the_same_steps(name):
    doc, min_share = CASES[name]
    fast, slow = _run(doc, True), _run(doc, False)
    assert fast.status == slow.status == "complete", (fast.reason, slow.reason)
    assert slow.counters["compiled_loop_steps"] == 0
    # it did take the steps it can: most of them where the events are kinks of real gears
    assert fast.counters["compiled_loop_steps"] >= min_share * fast.counters["steps"], fast.counters
    for key in ("steps", "rejected", "events"):
        assert fast.counters[key] == slow.counters[key], key
    assert [(e.t, e.element, e.kind, e.values) for e in fast.events] == \
        [(e.t, e.element, e.kind, e.values) for e in slow.events]
    for a, b in zip(fast.stats, slow.stats):
        assert a == b  # peaks, their times, gear travels: bit for bit
    np.testing.assert_array_equal(fast.y, slow.y)
    assert fast.energy == slow.energy
    kinds = {e.kind for e in fast.events}
    if min_share > 0:
        assert {"reversal", "on_loading", "on_unloading"} <= kinds, kinds
