"""Compiled fast path of the engine (numba): the same train, evaluated below the interpreter.

The numpy families of :mod:`buffers`, :mod:`crash` and :mod:`consists.forces` are the reference
implementation and support everything. For a train whose every part has a compiled twin (see
:mod:`consists.kernel.lower`), :func:`attach` lowers it into flat arrays and the integrator then calls
compiled code for each evaluation, each Dormand-Prince step and each event location. Resets (the mode
switches at events) stay in the reference Python code: they are rare next to evaluations, and one
implementation of each mode machine is enough. ``tests/engine/test_kernel.py`` runs both paths.
"""
from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from drawbar.consists.system import TrainSystem

MODES = ("auto", "compiled", "reference")
_SOURCES = [*sorted(Path(__file__).parent.glob("*.py")),
            *(Path(__file__).parents[1] / "forces" / f for f in ("common.py", "brake_pipe.py"))]


def _import_compiled():
    """Import the compiled modules with numba's cache in a folder named after a digest of their sources.

    numba keys a cached function on its own file only, not on the functions it calls in other files nor
    the constants it captured, so an edit of ``composites.py`` would leave a stale ``rhs.evaluate`` in
    the cache. A folder per version of the sources avoids that. The folder is under ``NUMBA_CACHE_DIR``
    if set, else beside this package (``__pycache__``) when writable, else ``~/.cache/drawbar``, else
    (neither writable: a read-only install, no home) a temporary folder, with one logged line."""
    import logging
    import sys
    import tempfile

    loaded = sys.modules.get(f"{__name__}.compiled"), sys.modules.get(f"{__name__}.lower")
    if all(loaded):  # imported before (the warm-up): its cache folder was chosen then
        return loaded[0].CompiledSystem, loaded[1].lower

    from numba.core import config

    def writable(path: Path) -> bool:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:
            return False
        return os.access(path, os.W_OK | os.X_OK)

    digest = hashlib.sha256(b"".join(p.read_bytes() for p in _SOURCES)).hexdigest()[:16]
    here = Path(__file__).parent / "__pycache__"
    if os.environ.get("NUMBA_CACHE_DIR"):
        base = Path(os.environ["NUMBA_CACHE_DIR"])
    elif os.access(here if here.exists() else here.parent, os.W_OK):
        base = here
    else:
        base = Path.home() / ".cache" / "drawbar"
    if not writable(base / f"numba-{digest}"):
        tmp = Path(tempfile.gettempdir()) / f"drawbar-numba-{os.getuid() if hasattr(os, 'getuid') else 'user'}"
        logging.getLogger("drawbar").warning(
            "drawbar: the numba cache folder %s is not writable; caching the compiled kernel in %s instead",
            base, tmp)
        base = tmp
    before = config.CACHE_DIR
    config.CACHE_DIR = str(base / f"numba-{digest}")  # read when the jitted functions are defined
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
    tiny two-car impact on the compiled path; returns the seconds it took. Every train lowers to the
    same argument types, so this covers every later run of the process."""
    import time

    from drawbar.consists.builder import build
    from drawbar.consists.integrator import Integrator, SolverOptions
    from drawbar.consists.scenario import validate

    t0 = time.perf_counter()
    doc = {
        "run": {"t_end_s": 0.05},
        "vehicles": {"car": {"kind": "wagon", "mass_kg": 50e3, "length_m": 14.0, "gear": "aar-standard-friction"}},
        "consists": [{"name": "a", "vehicles": ["car"]}, {"name": "b", "vehicles": ["car"], "speed_kmh": 5.0, "gap_m": 0.01}],
        "forces": {"resistance": {"car": {"A_N": 500.0, "B_N_per_mps": 10.0, "C_N_per_mps2": 1.0}}},
    }
    system, _ = build(validate(doc))
    attach(system, "compiled")
    Integrator(system, SolverOptions()).run(doc["run"]["t_end_s"])
    # the helpers a short run may not reach (called from Python with these argument types)
    k = system.kernel
    y = system.initial_y()
    K = np.zeros((7, y.size))
    k.dense(y, K, 1e-3, 0.5)
    k.flip_thetas(np.zeros(2), np.zeros((2, 4)), 1e-3, np.ones(1), 1.0, 1)
    k.forces_at(y, K, 1e-3, np.full(1, 0.5), np.zeros(1, dtype=np.int64))
    return time.perf_counter() - t0
