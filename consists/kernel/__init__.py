"""Compiled fast path of the engine (numba): the same train, evaluated below the interpreter.

The numpy families of :mod:`buffers`, :mod:`crash` and :mod:`consists.forces` are the reference
implementation and support everything. For a train whose every part has a compiled twin (see
:mod:`consists.kernel.lower`), :func:`attach` lowers it into flat arrays and the integrator then calls
compiled code for each evaluation, each Dormand-Prince step and each event location. Resets (the mode
switches at events) stay in the reference Python code: they are rare next to evaluations, and one
implementation of each mode machine is enough. ``tests/engine/test_kernel.py`` runs both paths.
"""
from __future__ import annotations

import numpy as np

from consists.system import Aux, TrainSystem

from .lower import lower, schedule_segments
from .rhs import evaluate as _evaluate
from .solver import A, B, C, E, PD, dense, flip_thetas, locate, step, track_peaks

MODES = ("auto", "compiled", "reference")


class KernelUnavailable(ValueError):
    """``solver.kernel = "compiled"`` for a train with a part that has no compiled twin."""


class _Cache(dict):
    """``Aux.cache`` of the reference path, ``{group key: (sgn, active, u, w, f)}``, cut on demand from
    the kernel's per-instance outputs (only the resets of an event read it)."""

    def __init__(self, ranges, out):
        super().__init__()
        self._ranges, self._out = ranges, out

    def __missing__(self, key):
        a, b = self._ranges[key]
        out = self._out
        val = (out[11][a:b], out[12][a:b], out[8][a:b], out[9][a:b], out[10][a:b])
        self[key] = val
        return val


class CompiledSystem:
    """The compiled evaluation of one :class:`TrainSystem` (built by :func:`attach`)."""

    def __init__(self, system: TrainSystem, P: tuple):
        self.sys, self.P = system, P
        conns = system.conns
        self.ranges, start = {}, 0
        for key in conns._keys:
            n = conns.groups[key].elem.n
            self.ranges[key] = (start, start + n)
            start += n
        width = max([4] + [g.elem.n_state for g in conns.groups.values()])
        self.z = np.zeros((start, width))
        kinds = {type(fe).__name__: fe for fe in system.external}
        self.brakes = kinds.get("PneumaticBrakes")
        self.traction, self.dynamic_brake = kinds.get("Traction"), kinds.get("DynamicBrake")
        self._synced = None
        self.sync()

    def sync(self) -> None:
        """Copy the mode states (changed by the reference resets) into the kernel's arrays."""
        s = self.sys
        key = (s.conns.version, s.state_version)
        if key == self._synced:
            return
        for k, (a, b) in self.ranges.items():
            z = s.conns.groups[k].z
            self.z[a:b, : z.shape[1]] = z
        c = s.conns
        if self.brakes is not None:
            held = self.brakes.held.copy()
            bdir = self.brakes.dir.astype(float)
        else:
            held, bdir = np.zeros(0, dtype=bool), np.zeros(0)
        self.stuck = s._stuck() if s.n_ext_guards else np.zeros(s.n, dtype=bool)
        rigid = np.zeros(s.m, dtype=bool)
        for g in c.groups.values():
            sgn = c.side[g.conn]
            rg = g.elem.rigid(g.z) & (sgn != 0) & ((g.role == 0) | (g.role == sgn))
            rigid[g.conn[rg]] = True
        R, Bs, inv = np.zeros(0, dtype=np.int64), np.flatnonzero(self.stuck), np.zeros((0, 0))
        if rigid.any():
            R, Bs, _, inv = s._rigid_solver(rigid, self.stuck)
        segs = [schedule_segments(fe.schedules) if fe is not None else np.zeros((0, 3))
                for fe in (self.traction, self.dynamic_brake)]
        self.D = (self.z, c.side.astype(np.int64), c.off_t.astype(float), c.has_draft.copy(), held, bdir,
                  R.astype(np.int64), Bs.astype(np.int64), np.ascontiguousarray(inv, dtype=float), *segs)
        self._synced = key

    def _aux(self, t, y, out) -> Aux:
        n = self.sys.n
        return Aux(t, out[2], out[3], out[1], out[13], out[14], out[15], _Cache(self.ranges, out), out[4],
                   out[5], y[:n], y[n : 2 * n], out[6], self.stuck, g=out[7])

    # --- what the integrator calls ----------------------------------------------------------------
    def evaluate(self, t: float, y: np.ndarray):
        self.sync()
        out = _evaluate(t, y, self.P, self.D)
        return out[0], self._aux(t, y, out)

    def step(self, t, y, dy, h, sc, rtol):
        self.sync()
        y1, K, err, out = step(t, y, dy, h, sc, rtol, self.sys.n, self.P, self.D, A, B, C, E)
        return y1, K, err, self._aux(t + h, y1, out)

    def locate(self, t0, y0, K, h, g0, g1, cand, tol):
        self.sync()
        th, yb, out, fired, n_eval = locate(t0, y0, K, h, g0, g1, cand.astype(np.int64), tol, self.P, self.D, PD)
        return th, yb, self._aux(t0 + th * h, yb, out), cand[fired], n_eval

    def dense(self, y0, K, h, theta):
        return dense(y0, K, h, theta, PD)

    flip_thetas = staticmethod(flip_thetas)

    def track_peaks(self, aux, peak_c, t_c, peak_t, t_t, stroke):
        c = self.sys.conns
        track_peaks(aux.t, aux.S, aux.d, c.side, c.off_c, c.off_t, peak_c, t_c, peak_t, t_t, stroke)


def attach(system: TrainSystem, mode: str = "auto") -> str:
    """Give ``system`` its compiled evaluation when ``mode`` allows and every part has a twin.

    Returns the path the run takes, ``"compiled"`` or ``"reference: <why>"``. ``mode="compiled"``
    raises :class:`KernelUnavailable` (with the reason) instead of falling back."""
    if mode not in MODES:
        raise ValueError(f"solver.kernel: must be one of {MODES}, got {mode!r}")
    system.kernel = None
    if mode == "reference":
        return "reference: asked for"
    P, why = lower(system)
    if P is None:
        if mode == "compiled":
            raise KernelUnavailable(f"solver.kernel: 'compiled' asked for, but {why}")
        return f"reference: {why}"
    system.kernel = CompiledSystem(system, P)
    return "compiled"


def warm_up() -> float:
    """Load (or, on a machine without numba's cache yet, compile) the compiled functions by running a
    tiny two-car impact on the compiled path; returns the seconds it took. Every train lowers to the
    same argument types, so this covers every later run of the process."""
    import time

    from consists.builder import build
    from consists.integrator import Integrator, SolverOptions
    from consists.scenario import validate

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
    return time.perf_counter() - t0
