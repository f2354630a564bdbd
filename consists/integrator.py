"""Event-driven integrator: smooth Dormand-Prince 5(4) steps between events, events located on the
step's dense output, the element's reset applied, integration restarted.

The solver knows nothing of element types: it sees a vector of guards (an event fires when one
crosses zero upwards), rigid connections as constraints, and a reset callback. Coefficients of the
Dormand-Prince pair and its 4th-order dense output: Dormand & Prince (1980), Shampine (1986), as in
Hairer, Norsett & Wanner, *Solving ODEs I*, §II.5.

Event location is a bracketing Illinois (regula falsi) iteration on the earliest crossing of all
guards at once, to ``event_tol_s`` (default 1e-8 s, the issue asks for better than 1e-5 s).
Simultaneous events and cascades (a lock that is released at once, slack that closes the instant it
opens) are applied at the same instant until every guard is negative. A system with a compiled
kernel (:mod:`consists.kernel`) does the step and the location in compiled code.
"""
from __future__ import annotations

import bisect
import collections
import time
from dataclasses import dataclass, field

import numpy as np

from .recorder import Event, LazySample, MultiRecorder, NullRecorder, Recorder, Sample
from .system import Aux, TrainSystem

_C = np.array([0, 1 / 5, 3 / 10, 4 / 5, 8 / 9, 1])
_A = [
    [],
    [1 / 5],
    [3 / 40, 9 / 40],
    [44 / 45, -56 / 15, 32 / 9],
    [19372 / 6561, -25360 / 2187, 64448 / 6561, -212 / 729],
    [9017 / 3168, -355 / 33, 46732 / 5247, 49 / 176, -5103 / 18656],
]
_B = np.array([35 / 384, 0, 500 / 1113, 125 / 192, -2187 / 6784, 11 / 84])
_E = np.array([-71 / 57600, 0, 71 / 16695, -71 / 1920, 17253 / 339200, -22 / 525, 1 / 40])
_P = np.array(
    [
        [1, -8048581381 / 2820520608, 8663915743 / 2820520608, -12715105075 / 11282082432],
        [0, 0, 0, 0],
        [0, 131558114200 / 32700410799, -68118460800 / 10900136933, 87487479700 / 32700410799],
        [0, -1754552775 / 470086768, 14199869525 / 1410260304, -10690763975 / 1880347072],
        [0, 127303824393 / 49829197408, -318862633887 / 49829197408, 701980252875 / 199316789632],
        [0, -282668133 / 205662961, 2019193451 / 616988883, -1453857185 / 822651844],
        [0, 40617522 / 29380423, -110615467 / 29380423, 69997945 / 29380423],
    ]
)


# why the compiled loop (consists.kernel.solver.advance) returned: at a stop, to yield, with a step handed
# over, for a cascade to settle
STOP, YIELD, HANDOVER, CASCADE = 0, 1, 2, 3
LOCK_SPEED = 5  # (why the compiled loop returned: a theoretical gear would lock at a stroke rate, a model error)
# a step is kept whole across kinks only if no connection's force at its end moved by more than this
# (relative, floor 1 N) when the modes were relabelled: a relabel must not change the force
KINK_FORCE_RTOL = 1e-9


class SimulationError(RuntimeError):
    """The run failed numerically (non-finite state, event cascade, energy balance broken)."""


def lock_speed_error(connection: str, rate_mps: float, t: float) -> SimulationError:
    """A locked mode would begin at a stroke rate beyond the tolerance (``Integrator._check_lock_entry``, and
    the compiled loop's ``LOCK_SPEED``)."""
    return SimulationError(f"{connection} locked at stroke rate {rate_mps:.3g} m/s at t = {t:.6f} s "
                           "(a model error: locking needs zero stroke rate)")


@dataclass
class SolverOptions:
    rtol: float = 1e-7
    stroke_scale_m: float = 0.01  # absolute position tolerance = rtol * this
    speed_scale_mps: float = 0.1  # absolute speed tolerance = rtol * this
    max_step_s: float = 1e-2
    first_step_s: float = 1e-5
    event_tol_s: float = 1e-8
    max_events: int = 2_000_000
    max_cascade: int = 200
    lock_speed_tol_mps: float = 1e-4
    storm_window_s: float = 1e-3  # event-storm guard: at most storm_events_per_element events per
    storm_events_per_element: int = 20  # element (or for any one element) in this much simulated time
    refine_peaks: bool = True


@dataclass
class ConnectionStats:
    max_compression_N: float = 0.0
    t_max_compression_s: float = 0.0
    max_tension_N: float = 0.0  # magnitude
    t_max_tension_s: float = 0.0
    max_gear_travel_m: float = 0.0


@dataclass
class RunResult:
    status: str  # 'complete' | 'incomplete'
    reason: str
    t_end_s: float
    wall_s: float
    y: np.ndarray
    stats: list[ConnectionStats]
    events: list[Event]
    energy: dict
    counters: dict = field(default_factory=dict)
    stored_J: np.ndarray | None = None
    dissipated_J: np.ndarray | None = None
    external_work_J: np.ndarray | None = None
    kernel: str = "reference"  # evaluation path taken: 'compiled' or 'reference: <why>'


class Integrator:
    PEAK_NEAR = 0.7  # extra samples inside a step only where a force is within 30 % of its peak so far
    compiled_loop = True  # False: every step through Python even where the compiled loop could take it
    kinks_whole = True  # False: a kink ends its step like any event (for comparisons)
    # False: a step's earliest event is located again over every candidate even where the location among
    # its other events already found it (no kink crossed before it): the old way, for comparisons
    locate_once = True

    def __init__(self, system: TrainSystem, options: SolverOptions | None = None,
                 recorder: Recorder | None = None, progress=None):
        self.sys = system
        self.opt = options or SolverOptions()
        self.rec = recorder or NullRecorder()
        # samples are built only for a recorder that keeps them (peaks are tracked regardless)
        self._listening = not (isinstance(self.rec, NullRecorder)
                               or (isinstance(self.rec, MultiRecorder) and not self.rec.recorders))
        self.progress = progress
        self._lazy = bool(getattr(self.rec, "reads_energies_on_receipt", False))
        n = system.n
        self.err_scale = system.error_scale(self.opt.rtol, self.opt.stroke_scale_m, self.opt.speed_scale_mps)
        self._rel = np.arange(system.ny) >= n  # the relative part of the error scale: all but positions
        self.events: list[Event] = []
        self.stats = [ConnectionStats() for _ in range(system.m)]
        self._peak_c = np.zeros(system.m)
        self._peak_t = np.zeros(system.m)
        self._t_c = np.zeros(system.m)
        self._t_t = np.zeros(system.m)
        self._stroke = np.zeros(system.m)
        self.n_eval = 0
        self.n_steps = 0
        self.n_rejected = 0
        self.n_compiled_steps = 0  # of n_steps, those the compiled loop took
        self.n_kinks_in_step = 0  # events that were kinks located inside a step kept whole
        self.n_passed_in_loop = 0  # passive scheduled times the compiled loop stepped through itself
        self.n_locks_in_loop = 0  # theoretical gears' locks the compiled loop applied itself
        self.n_brakes_in_loop = 0  # braked vehicles' holds, slips and reversals it selected itself
        self.n_unlocks_in_loop = 0  # and their unlocks (the mode selection over their locked groups)
        self._storm_t0, self._storm_i0 = 0.0, 0
        self._deferred: list[Event] | None = None  # the events of the settle under way
        self._t_sent = -np.inf  # the time of the last sample sent to the recorder
        self._rate_dep = system.conns.rate_dependent()
        self._n_elements = system.m + sum(fe.n_guards for fe in system.external)

    # --- helpers ------------------------------------------------------------------------------
    def _eval(self, t, y) -> tuple[np.ndarray, Aux]:
        self.n_eval += 1
        return self.sys.evaluate(t, y)

    def _dense(self, y0, K, h, theta):
        if self.sys.kernel is not None:
            return self.sys.kernel.dense(y0, K, h, theta)
        p = np.cumprod(np.full(4, theta))
        return y0 + h * (K.T @ (_P @ p))

    def _track_peaks(self, aux: Aux) -> None:
        """Largest compression and tension of every connection with their times, and gear travels."""
        s = self.sys
        if s.kernel is not None:
            s.kernel.track_peaks(aux, self._peak_c, self._t_c, self._peak_t, self._t_t, self._stroke)
            return
        S = aux.S
        c = S > self._peak_c
        self._peak_c = np.where(c, S, self._peak_c)
        self._t_c = np.where(c, aux.t, self._t_c)
        tt = -S > self._peak_t
        self._peak_t = np.where(tt, -S, self._peak_t)
        self._t_t = np.where(tt, aux.t, self._t_t)
        self._stroke = np.maximum(self._stroke, s.conns.gear_stroke(aux.d))

    def _sample(self, y, aux: Aux, track: bool = True):
        """Track the peaks (unless ``track`` is False) and send a recorder the sample."""
        if track:
            self._track_peaks(aux)
        if self._listening:
            self._send(aux.t, y.copy(), aux.a.copy(), aux.S.copy(), aux.d.copy(), aux.dd.copy())

    def _send(self, t, y, a, S, d, dd):
        """Send a recorder the sample of state ``y`` at ``t`` (arrays it may keep), with acceleration ``a``
        and connection forces, strokes and stroke rates ``S, d, dd`` of its evaluation; the modes and
        energies are those of the connection set now."""
        s = self.sys
        self._t_sent = t
        x, v, W, Wext = s.split(y)
        work, version = W, s.conns.version

        def energy():
            if s.conns.version != version:  # read too late (only the last record of an interrupted run)
                unknown = np.full(s.m, np.nan)
                return unknown, unknown
            stored = s.conns.stored(d, dd)
            return stored, work - stored

        fields = dict(t=t, x=x, v=v, a=a, force=S, stroke=d, stroke_rate=dd,
                      mode=s.conns.mode_codes(), kinetic_J=s.kinetic(v), external_work_J=float(np.sum(Wext)), work_J=work,
                      channels=s.channels(t, y[s.q0:]) if s.nq else {})
        if self._lazy:
            self.rec.sample(LazySample(energy, **fields))
        else:
            stored, dissipated = energy()
            self.rec.sample(Sample(stored=stored, dissipated=dissipated, **fields))

    def _event(self, t, j, kind, aux: Aux, name=None):
        vals = {"force_N": float(aux.S[j]), "stroke_m": float(aux.d[j]), "stroke_rate_mps": float(aux.dd[j])} if j >= 0 else {}
        e = Event(t=t, element=name or self.sys.conns.names[j], kind=kind, values=vals)
        if self._deferred is not None:  # inside a settle (at most max_cascade passes): logged when it ends
            self._deferred.append(e)
            return
        self._log(e)

    def _log(self, e: Event) -> None:
        t = e.t
        self.events.append(e)
        self.rec.event(e)
        if len(self.events) > self.opt.max_events:
            raise SimulationError(f"more than {self.opt.max_events} events: chattering or Zeno behaviour")
        self._storm_check(t)

    def _storm_check(self, t: float) -> None:
        """Stop an event storm: more than ``storm_events_per_element`` events per element (of the
        train's connections and braked bodies) within ``storm_window_s`` of simulated time, or more
        than that many for any single element. The run ends incomplete, naming what cycles."""
        opt = self.opt
        if t - self._storm_t0 > opt.storm_window_s:
            self._storm_t0, self._storm_i0 = t, len(self.events) - 1
            return
        n_win = len(self.events) - self._storm_i0
        if n_win <= opt.storm_events_per_element:
            return
        window = self.events[self._storm_i0:]
        per_element = collections.Counter(e.element for e in window)
        worst, worst_n = per_element.most_common(1)[0]
        if n_win > opt.storm_events_per_element * self._n_elements or worst_n > opt.storm_events_per_element:
            kinds = collections.Counter(e.kind for e in window).most_common(4)
            names = ", ".join(f"{el} ({c})" for el, c in per_element.most_common(6))
            raise SimulationError(
                f"event storm: {n_win} events within {t - self._storm_t0:.3g} s of simulated time from "
                f"t = {self._storm_t0:.9f} s (bound {opt.storm_events_per_element} per element per "
                f"{opt.storm_window_s:g} s); cycling elements: {names}; event kinds: "
                + ", ".join(f"{k} ({c})" for k, c in kinds))

    def _flush_settle(self) -> None:
        """Log the events of one settle. A braked vehicle that was held and then slipped at the same
        instant never stood still: its speed went through zero and the brake force turned, one
        ``brake_reversal`` instead of a ``brake_hold`` and a ``brake_slip``."""
        pending, self._deferred = self._deferred, None
        holds: dict[str, int] = {}
        out: list[Event | None] = []
        for e in pending:
            if e.kind == "brake_hold":
                holds[e.element] = len(out)
            elif e.kind == "brake_slip" and e.element in holds:
                k = holds.pop(e.element)
                out[k] = Event(t=e.t, element=e.element, kind="brake_reversal", values=e.values)
                continue
            out.append(e)
        for e in out:
            if e is not None:
                self._log(e)

    def _settle(self, t, y, fired_first=(), aux=None):
        self._deferred = []
        try:
            return self._settle_modes(t, y, fired_first, aux)
        finally:
            self._flush_settle()

    def _settle_modes(self, t, y, fired_first=(), aux=None):
        """Apply resets for the given guards, then cascade until every guard is <= 0. ``aux``: an
        evaluation at exactly ``(t, y)`` already made (by the event location), reused.

        When a held body or a locked connection leaves its admissible bounds, the links that hold are
        chosen for all of them at once (:meth:`_select_modes`), not toggled one by one."""
        s = self.sys
        dy = None
        if aux is None:
            dy, aux = self._eval(t, y)
        pending = list(fired_first)
        locked_before = (aux.rigid.copy(), aux.stuck.copy())
        for _ in range(self.opt.max_cascade):
            if not pending:
                g = s.guards(aux)
                pending = list(np.flatnonzero(g > 0))
                if not pending:
                    if dy is None:
                        dy, aux = self._eval(t, y)
                    return dy, aux, g
            s.freeze_ref = aux.S.copy()  # a connection whose cycle closes now keeps this force
            exits = [f for f in pending if s.is_link_exit(int(f), aux)]
            stops = [f for f in pending if s.is_brake_stop(int(f), aux)]
            if exits or stops:
                left, turned = self._select_modes(t, aux, exits, stops)
                if turned.size:  # they stop at this instant (with what is locked to them), then slide back
                    y[s.n + np.flatnonzero(s._rigid_group(aux.rigid, turned))] = 0.0
                pending = [f for f in pending if f not in exits and f not in stops] + left
            touched = set()
            for flat in pending:
                owner = s.guard_owner(int(flat))
                if owner in touched:
                    continue  # one reset per element per pass; the next pass re-checks its guards
                touched.add(owner)
                name, j, kind = s.reset(int(flat), aux)
                self._event(t, j, kind, aux, name=name)
            pending = []
            dy, aux = self._eval(t, y)
            locked = (aux.rigid, aux.stuck)
            if not (np.array_equal(locked[0], locked_before[0]) and np.array_equal(locked[1], locked_before[1])):
                self._check_lock_entry(aux, locked_before)
                s.project_velocities(y, aux)
                dy, aux = self._eval(t, y)
            locked_before = (aux.rigid.copy(), aux.stuck.copy())
        raise SimulationError(f"event cascade did not settle at t = {t:.9f} s")

    def _select_modes(self, t, aux: Aux, exits=(), stops=()) -> tuple[list, np.ndarray]:
        """Choose at once which held bodies stay held and which locked connections stay locked
        (the box LCP of consists/constraints.py), apply that choice and log its events.

        ``stops``: sliding braked bodies come to zero speed. Each is held or slides back, chosen with
        the links around it; one that slides back logs a ``brake_reversal``. Returned: the stop guards
        the selection left sliding on (a marginal case), to be reset one by one as before, and the
        bodies that slide back."""
        s = self.sys
        before = {}
        for flat in stops:
            fe, k = s._external_guard(int(flat))
            before[int(flat)] = (fe, k, int(fe.dir[k]), f"{fe.name}:{s.body_names[int(fe.bodies[k])]}")
        sel = s.select_links(aux, s.exit_bodies(list(exits) + list(stops)), stops)
        s.refreeze(sel.S)
        events = s.apply_selection(sel, aux)
        reversed_ = {name for fe, k, d0, name in before.values() if not fe.held[k] and int(fe.dir[k]) == -d0}
        for name, j, kind in events:
            if kind == "brake_slip" and name in reversed_:
                kind = "brake_reversal"  # its speed went through zero and the brake force turned
            self._event(t, j, kind, aux, name=name)
        left = [flat for flat, (fe, k, d0, _) in before.items() if not fe.held[k] and int(fe.dir[k]) == d0]
        turned = [int(fe.bodies[k]) for fe, k, d0, name in before.values() if name in reversed_]
        return left, np.array(turned, dtype=np.int64)

    def _check_lock_entry(self, aux: Aux, before) -> None:
        """A locked mode may only begin at (numerically) zero relative speed: anything else would
        need an impulse that the model does not have, and would silently destroy kinetic energy."""
        new_r = aux.rigid & ~before[0]
        new_s = aux.stuck & ~before[1]
        tol = self.opt.lock_speed_tol_mps
        bad = np.flatnonzero(new_r & (np.abs(aux.dd) > tol))
        if bad.size:
            j = int(bad[0])
            raise lock_speed_error(self.sys.conns.names[j], aux.dd[j], aux.t)
        bad = np.flatnonzero(new_s & (np.abs(aux.v) > tol))
        if bad.size:
            i = int(bad[0])
            raise SimulationError(f"{self.sys.body_names[i]} held at rest while moving at {aux.v[i]:.3g} m/s "
                                  f"at t = {aux.t:.6f} s (a model error)")

    def _locate(self, t0, y0, K, h, g0, g1, cand, b_end=1.0):
        """Earliest crossing among candidate guards on theta in (0, b_end] (``g1``: the guards at
        ``b_end``, the step's end unless told).

        A vector Illinois (regula falsi) iteration: the trial point is the earliest secant root of the
        candidates that are positive at the right end; the bracket keeps 'no candidate crossed' at the
        left and 'some candidate crossed' at the right; a bisection whenever two trials did not halve it.
        """
        s = self.sys
        if s.kernel is not None:
            th, yb, aux_b, fired, n_eval = s.kernel.locate(t0, y0, K, h, g0, g1, cand, self.opt.event_tol_s / h, b_end)
            self.n_eval += n_eval
            return th, yb, aux_b, fired
        a, b = 0.0, b_end
        ga, gb = g0[cand].astype(float), g1[cand].astype(float)
        fa, fb = ga.copy(), gb.copy()  # Illinois-weighted end values
        tol = self.opt.event_tol_s / h
        yb = aux_b = None
        last = 0
        widths = [1.0, 1.0]
        if np.any(ga >= 0):
            # a guard that sits on its boundary at the start of the step (a mode entered exactly there)
            # and rises: the crossing is at the start, probe just after it instead of iterating
            m = min(tol, 0.5 * b_end)
            ym = self._dense(y0, K, h, m)
            _, aux_m = self._eval(t0 + m * h, ym)
            gm = s.guards(aux_m)[cand]
            if np.any(gm > 0):
                return m, ym, aux_m, cand[gm > 0]
            a, ga, fa = m, gm, gm.copy()
        while b - a > tol:
            pos = gb > 0
            # bisect when the secant steps stall (one end creeping, as for a guard with a kink or jump)
            stalled = (b - a) > 0.5 * widths[-2]
            widths.append(b - a)
            if stalled or not pos.any() or not np.any(pos & (fa < 0)):
                m = 0.5 * (a + b)  # bisection (also for guards that are flat at zero: no secant)
            else:
                den = np.where(pos, fb - fa, 1.0)
                th = np.where(pos & (den > 0), a + (b - a) * np.clip(-fa / den, 0.0, 1.0), b)
                m = float(np.min(th))
                m = min(max(m, a + 0.25 * tol), b - 0.25 * tol)
            ym = self._dense(y0, K, h, m)
            _, aux_m = self._eval(t0 + m * h, ym)
            gm = s.guards(aux_m)[cand]
            if np.any(gm > 0):
                b, gb, fb, yb, aux_b = m, gm, gm.copy(), ym, aux_m
                if last == 1:
                    fa = 0.5 * fa
                last = 1
            else:
                a, ga, fa = m, gm, gm.copy()
                if last == -1:
                    fb = 0.5 * fb
                last = -1
        if yb is None:
            yb = self._dense(y0, K, h, b)
            _, aux_b = self._eval(t0 + b * h, yb)
            gb = s.guards(aux_b)[cand]
        return b, yb, aux_b, cand[gb > 0]

    def _rate_peak_samples(self, t0, y0, K, h, aux0: Aux, aux1: Aux, theta_end):
        """For rate-dependent connections (``k u + c u'``, hydraulic units) the force extremum is not at
        the stroke-rate reversal: where a force near its peak may have an extremum inside the step (the
        mid-step force beyond both ends), sample at the vertex of the parabola through the three.
        Returns the step fractions to sample (in any order: the caller samples them in time order)."""
        rd = self._rate_dep & ~aux0.rigid & ~aux1.rigid
        if not rd.any():
            return []
        near = np.maximum(np.abs(aux0.S), np.abs(aux1.S)) >= self.PEAK_NEAR * np.maximum(self._peak_c, self._peak_t)
        J = np.flatnonzero(rd & near & (aux0.S * aux1.S > 0))
        if J.size == 0:
            return []
        ym = self._dense(y0, K, h, 0.5 * theta_end)
        _, aux_m = self._eval(t0 + 0.5 * theta_end * h, ym)
        S0, Sm, S1 = aux0.S[J], aux_m.S[J], aux1.S[J]
        sgn = np.sign(Sm)
        inside = sgn * Sm > np.maximum(sgn * S0, sgn * S1)
        if not inside.any():
            return [0.5 * theta_end]
        S0, Sm, S1 = S0[inside], Sm[inside], S1[inside]
        a = 2.0 * (S1 - 2.0 * Sm + S0)
        b = S1 - S0 - a
        x = np.clip(-b / np.where(a != 0, 2.0 * a, 1.0), 0.0, 1.0)
        return [0.5 * theta_end, *(x * theta_end)]

    def _peak_samples(self, t0, y0, K, h, aux0: Aux, aux1: Aux, theta_end):
        """Extra samples where a stroke rate changes sign inside the step (a force extremum), for the
        connections where that extremum could be a new peak (within 30 % of the largest so far), and at
        the force extrema of rate-dependent connections. A flip is a property of one connection: its
        peak is updated from that connection alone at its own instant, and a recorder is sent a whole
        sample only where a peak rose (so the recorded series holds every peak)."""
        thetas = list(self._rate_peak_samples(t0, y0, K, h, aux0, aux1, theta_end))
        if self.sys.kernel is not None:  # the compiled loop's own flip peaks
            peaks = (self._peak_c, self._t_c, self._peak_t, self._t_t, self._stroke)
            raised = self.sys.kernel.flip_peaks(t0, y0, K, h, aux0, aux1, theta_end, peaks)
        else:
            J, th = self._flip_thetas(y0, K, h, aux0, aux1, theta_end)
            raised = self._flip_peaks(t0, y0, K, h, J, th, theta_end) if J.size else []
        record = raised if self._listening else []  # for the recorder only: peaks do not depend on one
        if len(thetas) or len(record):
            self._sample_at(t0, y0, K, h, thetas, theta_end, record)

    def _flip_thetas(self, y0, K, h, aux0: Aux, aux1: Aux, theta_end):
        """The compliant connections near their peak whose stroke rate changes sign inside the step, and
        the fraction of the step at which it does (bisection on the dense output of their speeds). The
        reference path's; a compiled kernel has its own (``solver.flip_peaks``)."""
        s = self.sys
        none = np.zeros(0, dtype=np.int64), np.zeros(0)
        flip = (aux0.dd * aux1.dd < 0) & ~aux0.rigid & ~aux1.rigid
        if not flip.any():
            return none
        near = np.maximum(np.abs(aux0.S), np.abs(aux1.S)) >= self.PEAK_NEAR * np.maximum(self._peak_c, self._peak_t)
        J = np.flatnonzero(flip & near)
        if J.size == 0:
            return none
        n = s.n
        rows = np.concatenate([n + s.rear[J], n + s.front[J]])
        Q = K[:, rows].T @ _P  # dense output of the speeds involved only
        y0r = y0[rows]

        def rate(theta):
            p = np.stack([theta, theta**2, theta**3, theta**4], axis=1)
            vr = y0r + h * np.sum(Q * np.concatenate([p, p]), axis=1)
            return vr[: J.size] - vr[J.size :]

        a = np.zeros(J.size)
        b = np.full(J.size, theta_end)
        fa = aux0.dd[J]
        for _ in range(20):  # bisection on all of them at once, to 1e-6 of the step
            m = 0.5 * (a + b)
            fm = rate(m)
            left = fm * fa > 0
            a = np.where(left, m, a)
            fa = np.where(left, fm, fa)
            b = np.where(left, b, m)
        return J, 0.5 * (a + b)

    def _flip_peaks(self, t0, y0, K, h, J, th, theta_end) -> np.ndarray:
        """Update the peaks (and gear travels) of connections ``J`` with their force at their own flip
        ``th`` (rounded as :meth:`_sample_at` rounds, so a whole sample there gives the same numbers);
        returns the fractions of the step where a peak rose."""
        s = self.sys
        th = np.round(th, 6)
        keep = (th > 0) & (th < theta_end)
        J, th = J[keep], th[keep]
        if J.size == 0:
            return th
        S, d = np.empty(J.size), np.empty(J.size)  # a train evaluation per distinct instant
        for u in np.unique(th):
            at = th == u
            _, aux_m = self._eval(t0 + u * h, self._dense(y0, K, h, u))
            S[at], d[at] = aux_m.S[J[at]], aux_m.d[J[at]]
        t = t0 + th * h
        up_c, up_t = S > self._peak_c[J], -S > self._peak_t[J]
        self._peak_c[J[up_c]], self._t_c[J[up_c]] = S[up_c], t[up_c]
        self._peak_t[J[up_t]], self._t_t[J[up_t]] = -S[up_t], t[up_t]
        c = s.conns
        side = c.side[J]
        off = np.where(side > 0, c.off_c[J], -c.off_t[J])
        travel = np.where(side != 0, np.maximum(side * (d - off), 0.0), 0.0)
        self._stroke[J] = np.maximum(self._stroke[J], travel)
        return th[up_c | up_t]

    def _sample_at(self, t0, y0, K, h, thetas, theta_end, record_only=()):
        """Whole samples at fractions of the step, in time order: at ``thetas`` they also update the
        peaks, at ``record_only`` they go to the recorder only."""
        tracked = np.round(np.asarray(thetas, dtype=float), 6)
        extra = np.round(np.asarray(record_only, dtype=float), 6)
        for th in np.unique(np.concatenate([tracked, extra])):
            if 0 < th < theta_end:
                ym = self._dense(y0, K, h, th)
                _, aux_m = self._eval(t0 + th * h, ym)
                self._sample(ym, aux_m, track=bool(np.any(tracked == th)))

    # --- main loop ----------------------------------------------------------------------------
    def run(self, t_end: float) -> RunResult:
        s, opt = self.sys, self.opt
        wall0 = time.perf_counter()
        t = 0.0
        y = s.initial_y()
        status, reason = "complete", ""
        schedule = sorted({float(ts) for fe in s.external for ts in fe.schedule_s if 0 < ts < t_end})
        self._schedules = [np.asarray(fe.schedule_s, dtype=float) for fe in s.external]
        ke0 = s.kinetic(y[s.n : 2 * s.n])
        if s.kernel is not None:
            s.kernel.cascade_passes[0] = 0
        try:
            dy, aux, g = self._settle(t, y)
            self._sample(y, aux)
            h = opt.first_step_s
            last_progress = wall0
            # the compiled loop takes the steps whose events are all kinks it can reset itself (with the samples
            # for a recorder; no rate-dependent peak sampling there yet)
            fast = (self.compiled_loop and s.kernel is not None
                    and not (opt.refine_peaks and bool(self._rate_dep.any())))
            passive = self._passive_times(schedule) if fast else {}
            while t < t_end - 1e-12:
                k = bisect.bisect_right(schedule, t + 1e-12)  # the next scheduled input change
                t_stop = min(schedule[k], t_end) if k < len(schedule) else t_end
                h = min(h, opt.max_step_s, t_stop - t)
                if fast:
                    # passive scheduled times (nothing to apply) are stepped through by the compiled loop
                    q = k
                    while q < len(schedule) and schedule[q] < t_end and schedule[q] in passive:
                        q += 1
                    t_lim = min(schedule[q], t_end) if q < len(schedule) else t_end
                    passes = schedule[k:q]
                    why, t, y, dy, aux, h, taken, n_pass = self._advance(
                        t, y, dy, aux, h, t_lim, t_end, passes, [passive[ts] for ts in passes])
                    if why == LOCK_SPEED:  # (t, y: the event's, as the Python loop's settle below fails there)
                        raise lock_speed_error(s.conns.names[n_pass], h, t)
                    t_stop = passes[n_pass] if n_pass < len(passes) else t_lim  # the next one not taken
                    g = s.guards(aux)
                    if taken is None:  # its steps are done, tracked and sampled
                        if why == CASCADE or (why == STOP and t < t_end - 1e-12):  # a reset or a scheduled change
                            if why == CASCADE:
                                dy, aux, g = self._settle(t, y)
                            t, dy, aux, g = self._scheduled(t, y, dy, aux, g, t_stop, t_end)
                            self._sample(y, aux)
                        last_progress = self._report(t, t_end, last_progress)
                        continue
                    y1, K, err, aux1 = taken  # a step with another kind of event: on as below
                else:
                    y1, K, err, aux1 = self._step(t, y, dy, h)
                if not np.all(np.isfinite(y1)):
                    if h > 1e-12:
                        h *= 0.25
                        self.n_rejected += 1
                        continue
                    raise SimulationError(f"non-finite state at t = {t:.6f} s")
                if err > 1.0:
                    self.n_rejected += 1
                    h *= max(0.2, 0.9 * err ** -0.2)
                    continue
                dy1 = K[6]
                g1 = s.guards(aux1)
                cand = np.flatnonzero((g <= 0) & (g1 > 0))
                kept = (self._kinks_before(t, y, K, h, g, cand, 1.0, y1, aux1, True, aux)
                        if cand.size and self.kinks_whole else None)
                if kept is not None:
                    t, y, (dy, aux, g) = t + h, y1, kept
                elif cand.size:
                    mixed = None
                    located = False  # the earliest event is the one located among the other events
                    if self.kinks_whole:  # kinks before the earliest other event: relabelled, the step ends there
                        jumps = np.array([c for c in cand if not s.is_kink(int(c))], dtype=np.int64)
                        if 0 < jumps.size < cand.size:
                            th, ye, aux_e, fired = self._locate(t, y, K, h, g, g1, jumps)
                            g_e = s.guards(aux_e)
                            # no kink crossed before it: it is the step's earliest event, as a location over all
                            # of them finds it (the compiled loop makes the same test, solver.advance)
                            located = self.locate_once and not any(g_e[c] > 0 and s.is_kink(int(c)) for c in cand)
                            if not located:
                                mixed = self._kinks_before(t, y, K, h, g, cand, th, ye, aux_e, False, aux)
                                if mixed is not None:
                                    aux_e = mixed[1]
                    if mixed is None:
                        if not located:
                            th, ye, aux_e, fired = self._locate(t, y, K, h, g, g1, cand)
                        if opt.refine_peaks:
                            self._peak_samples(t, y, K, h, aux, aux_e, th)
                    te = t + th * h
                    self._sample(ye, aux_e)
                    y = ye.copy()
                    t = te  # (before the settle: a run that fails in it ends at the event)
                    dy, aux, g = self._settle(te, y, fired, aux_e)
                else:
                    if opt.refine_peaks:
                        self._peak_samples(t, y, K, h, aux, aux1, 1.0)
                    t, y, dy, aux, g = t + h, y1, dy1, aux1, g1
                t, dy, aux, g = self._scheduled(t, y, dy, aux, g, t_stop, t_end)
                self._sample(y, aux)
                self.n_steps += 1
                grow = min(5.0, 0.9 * max(err, 1e-10) ** -0.2)
                # after an event the error estimate was of a step that ran past it in the old mode:
                # it may shrink the next step, never grow it
                h *= min(grow, 1.0) if cand.size and kept is None else grow
                last_progress = self._report(t, t_end, last_progress)
            if self.progress is not None:  # the end is always reported, however short the run's wall time
                self.progress(t, t_end)
        except SimulationError as exc:
            status, reason = "incomplete", str(exc)
            # the state the run ended in (modes may have changed since the last sample), unless the compiled
            # loop's samples, handed over when an event of its call stopped the run, went past it
            if self._listening and t >= self._t_sent:
                _, aux = self._eval(t, y)
                self._sample(y, aux)
        result = self._result(t, y, ke0, wall0, status, reason)
        return result

    def _kinks_before(self, t, y, K, h, g0, cand, th_end, y_end, aux_end: Aux, whole: bool, aux0: Aux):
        """The kinks (``Element.kink``) among the events ``cand`` of an accepted step that cross before
        ``th_end`` (the step's end when ``whole``, else the earliest other event; ``aux_end``: the
        evaluation there), kept inside the step: each located alone on the dense output, its reset (a
        relabel) applied in time order. They stand if, evaluated again at ``th_end``, the forces are
        unchanged (``KINK_FORCE_RTOL``) and no guard of a relabelled connection (when ``whole``: no guard
        at all) is positive; at most one kink per connection, none on a connection with another event
        before ``th_end``. Returns the new evaluation at ``th_end`` ``(dy, aux, g)``, or None with the
        modes put back (the caller restarts at the earliest event). The compiled loop does the same
        (``consists.kernel.solver.kinks_before``)."""
        s = self.sys
        g_end = s.guards(aux_end)
        relabel, other, sel = set(), set(), []
        for c in (int(c) for c in cand):
            if g_end[c] <= 0:
                continue  # crosses after th_end: the restart there sees it
            owner = s.guard_owner(c)
            if s.is_kink(c):
                if owner in relabel or owner in other:
                    return None
                relabel.add(owner)
                sel.append(c)
            else:
                if whole:
                    return None
                if owner[0] == "conn":
                    if owner in relabel:
                        return None
                    other.add(owner)
        if not sel:
            return None
        located = []
        for c in sel:
            th, _, aux_e, _ = self._locate(t, y, K, h, g0, g_end, np.array([c]), th_end)
            located.append((th, c, aux_e))
        located.sort(key=lambda r: r[0])  # stable: equal times in guard order
        before = s.conns.snapshot()
        done = [(t + th * h, *s.reset(c, aux_e), aux_e) for th, c, aux_e in located]
        dy, aux = self._eval(t + th_end * h, y_end)
        g = s.guards(aux)
        positive = [int(q) for q in np.flatnonzero(g > 0)]
        bad = [q for q in positive if whole or s.guard_owner(q) in relabel]
        same = np.abs(aux.S - aux_end.S) <= KINK_FORCE_RTOL * np.maximum(np.abs(aux_end.S), 1.0)
        if bad or not np.all(same):
            s.conns.restore(before)
            return None
        if self.opt.refine_peaks:  # the flips up to th_end, in the modes that held there
            after = s.conns.snapshot()
            s.conns.restore(before)
            self._peak_samples(t, y, K, h, aux0, aux_end, th_end)
            s.conns.restore(after)
        for te, name, j, kind, aux_e in done:  # (no peak at a kink: the force goes on rising or falling)
            self._event(te, j, kind, aux_e, name=name)
        self.n_kinks_in_step += len(done)
        return dy, aux, g

    def _scheduled(self, t, y, dy, aux, g, t_stop, t_end):
        """A scheduled input change at ``t`` (the end of a step, also when an event was located there):
        apply it and settle. Returns ``(t, dy, aux, g)``, unchanged elsewhere."""
        s = self.sys
        if not (abs(t - t_stop) < 1e-12 and t_stop < t_end):
            return t, dy, aux, g
        t = t_stop
        for k in self._schedule_owners(t):
            fe = s.external[k]
            self._event(t, -1, fe.on_schedule(t), aux, name=fe.name)
            s.state_version += 1  # its input changed (a compiled kernel re-reads it)
        dy, aux, g = self._settle(t, y)
        return t, dy, aux, g

    def _report(self, t, t_end, last):
        """Call the progress callback at most every 0.5 s of wall time (and once at the end of the run, in
        ``run``); returns when it last did."""
        if self.progress is not None and time.perf_counter() - last > 0.5:
            self.progress(t, t_end)
            return time.perf_counter()
        return last

    def _schedule_owners(self, t: float) -> list[int]:
        """The external forces (their indices) with a scheduled time within 1e-12 s of ``t``."""
        return [k for k, times in enumerate(self._schedules) if times.size and np.min(np.abs(times - t)) < 1e-12]

    def _passive_times(self, schedule) -> dict[float, int]:
        """The scheduled times that only one external force has and that change nothing there
        (``ExternalForce.schedule_is_passive``), each with that force's index: the compiled loop steps
        through them itself."""
        out = {}
        for ts in schedule:
            owners = self._schedule_owners(ts)
            if len(owners) == 1 and self.sys.external[owners[0]].schedule_is_passive():
                out[ts] = owners[0]
        return out

    def _advance(self, t, y, dy, aux, h, t_stop, t_end, passes=(), owners=()):
        """Steps in the compiled loop (``consists.kernel.solver.advance``) up to ``t_stop``, through the
        passive scheduled times ``passes`` (of the external forces ``owners``): its events logged, its
        counters added. Returns ``(why, t, y, dy, aux, h, taken, passes taken)``."""
        peaks = (self._peak_c, self._t_c, self._peak_t, self._t_t, self._stroke)
        why, t, y, dy, aux, h, steps, rejected, n_eval, taken, inside, n_pass, locks = self.sys.kernel.advance(
            t, y, dy, aux, h, t_stop, t_end, self.opt, self.err_scale, peaks, self.kinks_whole, self.locate_once,
            passes=passes,
            pass_owner=owners, log=self._log, sample=self._send if self._listening else None)
        self.n_kinks_in_step += inside
        self.n_passed_in_loop += n_pass
        self.n_locks_in_loop += locks[0]
        self.n_unlocks_in_loop += locks[1]
        self.n_brakes_in_loop += locks[2]
        self.n_steps += steps
        self.n_compiled_steps += steps
        self.n_rejected += rejected
        self.n_eval += n_eval
        return why, t, y, dy, aux, h, taken, n_pass

    def _step(self, t, y, dy, h):
        if self.sys.kernel is not None:
            self.n_eval += 6
            return self.sys.kernel.step(t, y, dy, h, self.err_scale, self.opt.rtol)
        K = np.empty((7, y.size))
        K[0] = dy
        for i in range(1, 6):
            yi = y + h * (np.asarray(_A[i]) @ K[:i])
            K[i], _ = self._eval(t + _C[i] * h, yi)
        y1 = y + h * (_B @ K[:6])
        K[6], aux1 = self._eval(t + h, y1)
        e = h * (_E @ K)
        err = float(np.max(np.abs(e) / (self.err_scale + self.opt.rtol * np.abs(np.where(self._rel, y, 0.0)))))
        return y1, K, err, aux1

    def _result(self, t, y, ke0, wall0, status, reason) -> RunResult:
        s = self.sys
        x, v, W, Wext = s.split(y)
        d, dd = s.strokes(x, v)
        stored = s.conns.stored(d, dd)
        dissipated = W - stored
        ke = s.kinetic(v)
        w_ext = float(np.sum(Wext))
        balance = ke0 + w_ext - (ke + float(np.sum(stored)) + float(np.sum(dissipated)))
        if status == "complete" and abs(balance) > 1e-3 * max(ke0 + abs(w_ext), 1e-9):
            status, reason = "incomplete", f"energy balance broken: error {balance:.6g} J"
        stats = []
        for j in range(s.m):
            stats.append(
                ConnectionStats(
                    max_compression_N=float(self._peak_c[j]), t_max_compression_s=float(self._t_c[j]),
                    max_tension_N=float(self._peak_t[j]), t_max_tension_s=float(self._t_t[j]),
                    max_gear_travel_m=float(self._stroke[j]),
                )
            )
        energy = {
            "initial_kinetic_J": ke0,
            "final_kinetic_J": ke,
            "stored_J": float(np.sum(stored)),
            "dissipated_J": float(np.sum(dissipated)),
            "external_work_J": w_ext,
            "balance_error_J": balance,
        }
        return RunResult(
            status=status, reason=reason, t_end_s=t, wall_s=time.perf_counter() - wall0, y=y.copy(),
            stats=stats, events=self.events, energy=energy,
            counters={"steps": self.n_steps, "rejected": self.n_rejected, "evaluations": self.n_eval,
                      "events": len(self.events), "compiled_loop_steps": self.n_compiled_steps,
                      "kinks_inside_steps": self.n_kinks_in_step,
                      "scheduled_passed_in_compiled_loop": self.n_passed_in_loop,
                      "locks_in_compiled_loop": self.n_locks_in_loop,
                      "unlocks_in_compiled_loop": self.n_unlocks_in_loop,
                      "brake_events_in_compiled_loop": self.n_brakes_in_loop,
                      "cascade_passes_in_compiled_loop": (int(s.kernel.cascade_passes[0]) if s.kernel is not None
                                                          else 0)},
            stored_J=stored, dissipated_J=dissipated, external_work_J=Wext.copy(),
        )
