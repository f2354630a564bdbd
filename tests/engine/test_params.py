"""The train's constants and reset-changed arrays as compiled objects (consists/kernel/params.py): the calls
from Python leave them counted as before, and a train that is dropped frees them."""
from __future__ import annotations

import gc
import weakref

import numpy as np
import pytest

from drawbar.consists.builder import build
from drawbar.consists.integrator import Integrator, SolverOptions
from drawbar.consists.kernel import attach, compiled_available
from drawbar.consists.scenario import validate

pytestmark = pytest.mark.skipif(not compiled_available(), reason="numba is not available")

DOC = {
    "run": {"t_end_s": 0.3},
    "vehicles": {"car": {"kind": "wagon", "mass_kg": 50e3, "length_m": 14.0, "gear": "aar-standard-friction"}},
    "consists": [{"name": "a", "vehicles": ["car", "car"]},
                 {"name": "b", "vehicles": ["car"], "speed_kmh": 5.0, "gap_m": 0.01}],
}


def _compiled_system():
    system, _ = build(validate(DOC))
    assert attach(system, "compiled") == "compiled"
    return system


def test_calls_from_python_leave_the_objects_counted_as_before():
    """The entries Python uses give back the references they took (evaluate and step: both objects; a whole
    run through the compiled loop: the constants, the state being remade at each sync): a function compiled
    without the runtime, called from Python with these objects, would count them up once per call and never
    free them."""
    system = _compiled_system()
    k = system.kernel
    y = system.initial_y()
    k.evaluate(0.0, y)  # (sync: the state object of this mode)
    before = k.P._meminfo.refcount, k.D._meminfo.refcount
    for _ in range(20):
        dy, aux = k.evaluate(0.0, y)
        k.step(0.0, y, dy, 1e-4, np.full(y.size, 1e-6), 1e-6)
    assert (k.P._meminfo.refcount, k.D._meminfo.refcount) == before
    Integrator(system, SolverOptions()).run(DOC["run"]["t_end_s"])
    assert k.P._meminfo.refcount == before[0]


def test_a_dropped_train_frees_its_constants():
    """The record holds its own reference to each array and drops it when the last reference to the record
    goes: an array of a dropped train is freed."""
    system = _compiled_system()
    Integrator(system, SolverOptions()).run(DOC["run"]["t_end_s"])
    ik = weakref.ref(system.kernel.constants.ik)
    del system
    gc.collect()
    assert ik() is None
