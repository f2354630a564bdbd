"""Compiled fast path of the engine (numba): the same train, evaluated below the interpreter.

The reference path (:class:`consists.system.TrainSystem` over the element families) supports
everything. For a train whose every part is lowered (see :mod:`consists.kernel.lower`), :func:`attach`
lowers it into flat arrays and the integrator then calls compiled code for each evaluation, each
Dormand-Prince step and each event location; the element models' force and guards are their own
compiled functions (``buffers/jit.py``), the same on both paths. Resets (the mode switches at events)
stay in Python: they are rare next to evaluations, and one implementation of each mode machine is
enough. ``tests/engine/test_kernel.py`` runs both paths.
"""
from __future__ import annotations

import numpy as np

from drawbar.buffers.jit import cache_dir
from drawbar.consists.system import TrainSystem

MODES = ("auto", "compiled", "reference")


def _import_compiled():
    """Import the compiled modules, their numba cache in the folder of this version of the sources
    (:func:`buffers.jit.cache_dir`: a digest of every file with compiled code, since numba keys a cached
    function on its own file only)."""
    import sys

    loaded = sys.modules.get(f"{__name__}.compiled"), sys.modules.get(f"{__name__}.lower")
    if all(loaded):  # imported before (the warm-up): its cache folder was chosen then
        return loaded[0].CompiledSystem, loaded[1].lower

    from numba.core import config

    before = config.CACHE_DIR
    config.CACHE_DIR = cache_dir()  # read when the jitted functions are defined
    try:
        from . import compiled, lower
    finally:
        config.CACHE_DIR = before
    return compiled.CompiledSystem, lower.lower


class KernelUnavailable(ValueError):
    """``solver.kernel = "compiled"`` for a train with a part that has no compiled twin (the message is
    the reason; the scenario field is ``solver.kernel``)."""


def attach(system: TrainSystem, mode: str = "auto") -> str:
    """Give ``system`` its compiled evaluation when ``mode`` allows and every part has a twin.

    Returns the path the run takes, ``"compiled"`` or ``"reference: <why>"``. ``mode="compiled"``
    raises :class:`KernelUnavailable` (with the reason) instead of falling back."""
    if mode not in MODES:
        raise ValueError(f"solver.kernel: must be one of {MODES}, got {mode!r}")
    system.kernel = None
    if mode == "reference":
        return "reference: asked for"
    try:  # numba and the compiled twins load only here: without numba the reference path still runs
        CompiledSystem, lower = _import_compiled()
    except ImportError as exc:
        if mode == "compiled":
            raise KernelUnavailable(f"'compiled' asked for, but numba is not available ({exc})") from None
        return f"reference: numba is not available ({exc})"
    P, why = lower(system)
    if P is None:
        if mode == "compiled":
            raise KernelUnavailable(f"'compiled' asked for, but {why}")
        return f"reference: {why}"
    system.kernel = CompiledSystem(system, P)
    return "compiled"


def compiled_available() -> bool:
    """Whether numba and the compiled functions load here (without them runs take the reference path)."""
    try:
        _import_compiled()
    except ImportError:
        return False
    return True


def warm_up() -> float:
    """Load (or, on a machine without numba's cache yet, compile) the compiled functions by running a
    tiny two-car impact on the compiled path, both integration loops, then the element models' own
    functions (force, guards, reset) and the reference path once; returns the seconds it took. Every
    train lowers to the same argument types, so this covers every later run of the process."""
    import time

    from drawbar.buffers.jit import KernelFamily
    from drawbar.buffers.tree import path_shares
    from drawbar.consists.builder import build
    from drawbar.consists.integrator import Integrator, SolverOptions
    from drawbar.consists.registry import models
    from drawbar.consists.scenario import validate

    t0 = time.perf_counter()
    doc = {
        "run": {"t_end_s": 0.05},
        "vehicles": {"car": {"kind": "wagon", "mass_kg": 50e3, "length_m": 14.0, "gear": "aar-standard-friction"}},
        "consists": [{"name": "a", "vehicles": ["car"]}, {"name": "b", "vehicles": ["car"], "speed_kmh": 5.0, "gap_m": 0.01}],
        "forces": {"resistance": {"car": {"A_N": 500.0, "B_N_per_mps": 10.0, "C_N_per_mps2": 1.0}}},
    }
    for loop in (True, False):
        system, _ = build(validate(doc))
        attach(system, "compiled")
        integrator = Integrator(system, SolverOptions())
        integrator.compiled_loop = loop
        integrator.run(doc["run"]["t_end_s"])
    # the helpers a short run may not reach (called from Python with these argument types)
    k = system.kernel
    y = system.initial_y()
    K = np.zeros((7, y.size))
    k.dense(y, K, 1e-3, 0.5)
    k.flip_peaks(0.0, y, K, 1e-3, *(k.evaluate(0.0, y)[1],) * 2, 1.0, (np.zeros(system.m),) * 5)
    k.forces_at(y, K, 1e-3, np.full(1, 0.5), np.zeros(1, dtype=np.int64))
    system.kernel = None  # the reference path: the external forces' own loops
    system.guards(system.evaluate(0.0, y)[1])
    for cls in models().values():  # each model's own compiled loops over its instances, and its reset
        if issubclass(cls, KernelFamily):
            e = cls(cls.examples())
            z = e.initial_state()
            u = np.full(e.n, 1e-3)
            e.guards(u, u, e.force(u, u, z), z)
            e.bounds(u, z)  # (with the rest strokes and the rigid mask, where the model has them)
            e.stored(u, z)  # (a series: its split)
    par = models()["parallel"]
    e = par(par.examples())
    u = np.full(e.n, 1e-3)
    path_shares(u, u, e.initial_state(), *e.kernel_arrays(), 0)
    fr = models()["friction_real"]
    e = fr(fr.examples())
    e.reset(0, 0, 1e-3, 0.0, 0.0, e.initial_state())
    return time.perf_counter() - t0
