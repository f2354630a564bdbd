"""Compiled element code: the decorator every model's one implementation of its force and guards uses,
and the mixin that runs that implementation over all instances of a family.

A model's force and guards are written once, as a scalar function of one instance that numba compiles
(``@njit``, from here). The compiled kernel of a whole train (:mod:`consists.kernel`) calls it for that
model's instances inside its evaluation; the model's own ``force`` and ``guards`` (the element protocol,
:mod:`buffers.base`) call it through :class:`KernelFamily`, a loop over the instances. Without numba the
decorator leaves the functions as they are, so the same source runs as plain Python (also the way to
debug it: ``NUMBA_DISABLE_JIT=1``).

numba keys a cached function on its own file only, not on the functions it calls in other files, so
the cache lives in a folder named after a digest of every file with compiled code (:func:`cache_dir`):
an edit anywhere gives a new folder, never a stale function.
"""
from __future__ import annotations

import hashlib
import logging
import os
import tempfile
from functools import lru_cache
from pathlib import Path

import numpy as np

_ROOT = Path(__file__).resolve().parents[1]


def compiled_sources() -> list[Path]:
    """Every source file that holds compiled code or constants it freezes (the models, the train kernel,
    the external forces, the integrator)."""
    return [*sorted((_ROOT / "buffers").glob("*.py")), *sorted((_ROOT / "crash").glob("*.py")),
            *sorted((_ROOT / "consists" / "kernel").glob("*.py")), *sorted((_ROOT / "consists" / "forces").glob("*.py")),
            _ROOT / "consists" / "constraints.py",  # the rigid links' banded factor and solve
            _ROOT / "consists" / "integrator.py"]  # its coefficients and constants, frozen into the kernel


@lru_cache(maxsize=1)
def cache_dir() -> str:
    """numba's cache folder for this version of the sources: under ``NUMBA_CACHE_DIR`` if set, else beside
    the package (``buffers/__pycache__``) when writable, else ``~/.cache/drawbar``, else (a read-only
    install without a home) a temporary folder, with one logged line."""

    def writable(path: Path) -> bool:
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:
            return False
        return os.access(path, os.W_OK | os.X_OK)

    digest = hashlib.sha256(b"".join(p.read_bytes() for p in compiled_sources())).hexdigest()[:16]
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
    return str(base / f"numba-{digest}")


try:
    import numba
    from numba.core import config as _config
except ImportError:  # no numba: the same functions run as plain Python
    numba = None


def njit(*args, **kwargs):
    """``numba.njit`` with its cache in :func:`cache_dir`; the function unchanged without numba."""
    if numba is None:
        return args[0] if args and callable(args[0]) else (lambda f: f)

    def deco(f):
        before = _config.CACHE_DIR
        _config.CACHE_DIR = cache_dir()  # read when caching is enabled, at decoration
        try:
            return numba.njit(**kwargs)(f)
        finally:
            _config.CACHE_DIR = before

    return deco(args[0]) if args and callable(args[0]) else deco


@njit(cache=True, inline="always")
def rest_only(R):
    """``_limits`` of a family whose only limit is a rest stroke ``R``: never rigid, no bounds."""
    n = R.size
    return R, np.zeros(n, dtype=np.bool_), np.zeros(n), np.full(n, np.inf)


class FlatTables:
    """Curves concatenated for compiled code: a curve's points in ``x``, its forces and then (shifted by
    its length) its segment slopes in ``y``, found by ``(start, length)`` (the layout of
    :func:`buffers.curves.table`)."""

    def __init__(self):
        self.x: list[float] = []
        self.y: list[float] = []

    def add(self, x, y, slope) -> tuple[int, int]:
        """Append one curve (its points and the slopes of its segments); returns ``(start, length)``."""
        x, y, slope = np.asarray(x, float), np.asarray(y, float), np.asarray(slope, float)
        start = len(self.x)
        self.x.extend(x.tolist() + [0.0] * len(x))
        self.y.extend(y.tolist() + slope.tolist() + [0.0] * (len(x) - len(slope)))
        return start, len(x)

    def arrays(self) -> tuple[np.ndarray, np.ndarray]:
        """``(tx, ty)``, never empty (compiled code needs one array type)."""
        return np.array(self.x + [0.0, 1.0]), np.array(self.y + [0.0, 0.0])


class KernelFamily:
    """Mixin (put it before ``Element``): ``force`` and ``guards`` of a family from its one compiled
    implementation. The family gives

    * ``block(i, tabs)``: instance ``i``'s parameters as the flat row its kernel reads (its curves
      added to ``tabs``, a :class:`FlatTables`); the train kernel lowers it the same way;
    * ``_instances``: a ``staticmethod`` of a compiled loop ``(u, w, f, z, pf, tx, ty) -> (F, G)`` that
      calls the kernel for every instance (``f``: the force the guards see, the constraint force of a
      rigid instance);
    * ``_limits`` (a family with a permanent set or a rigid mode only): a compiled loop ``(u, z, pf) ->
      (rest stroke, rigid mask, lower bound, upper bound)`` over the instances, from the same inline
      functions the train kernel's tree calls (:mod:`buffers.tree`); ``rest_stroke``, ``rigid`` and
      ``bounds`` read it. Without it the protocol's defaults stand (no set, never rigid)."""

    _arrays: tuple | None = None
    _limits = None

    def blocks(self, tabs: FlatTables) -> np.ndarray:
        """Every instance's block, one padded row each, their curves added to ``tabs`` (the family's own
        tables, or the whole train's when the kernel lowers it)."""
        rows = [self.block(i, tabs) for i in range(self.n)]
        pf = np.zeros((self.n, max([len(r) for r in rows] + [1])))
        for i, r in enumerate(rows):
            pf[i, : len(r)] = r
        return pf

    def kernel_arrays(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(pf, tx, ty)``: one row of parameters per instance and the curve tables they point into."""
        if self._arrays is None:
            tabs = FlatTables()
            self._arrays = (self.blocks(tabs), *tabs.arrays())
        return self._arrays

    @staticmethod
    def _zc(z):
        """``z`` as the compiled loops take it (C-contiguous floats)."""
        return z if z.dtype == np.float64 and z.flags.c_contiguous else np.ascontiguousarray(z, dtype=float)

    def _run(self, u, w, f, z):
        return self._instances(self._vec(u), self._vec(w), self._vec(0.0 if f is None else f), self._zc(z),
                               *self.kernel_arrays())

    def _vec(self, a):  # (a writable C array always: a read-only one would compile the loop once more)
        n = self.n
        if (isinstance(a, np.ndarray) and a.shape == (n,) and a.dtype == np.float64 and a.flags.c_contiguous
                and a.flags.writeable):
            return a
        return np.array(np.broadcast_to(np.asarray(a, dtype=float), (n,)))

    def _limits_of(self, u, z):
        if self._limits is None:
            return None
        return self._limits(self._vec(u), self._zc(z), *self.kernel_arrays())

    def rest_stroke(self, z):
        lim = self._limits_of(0.0, z)
        return np.zeros(self.n) if lim is None else lim[0]

    def rigid(self, z):
        lim = self._limits_of(0.0, z)
        return np.zeros(self.n, dtype=bool) if lim is None else lim[1]

    def bounds(self, u, z):
        lim = self._limits_of(u, z)
        return (np.zeros(self.n), np.full(self.n, np.inf)) if lim is None else (lim[2], lim[3])

    def force(self, u, w, z):
        return self._run(u, w, None, z)[0]

    def guards(self, u, w, f, z):
        return self._run(u, w, f, z)[1]
