"""The compiled evaluation of one train: the integrator's calls into the numba functions of
:mod:`consists.kernel.rhs` and :mod:`consists.kernel.solver`, and the copy of mode states into the
kernel's arrays after every reset (``sync``)."""
from __future__ import annotations

import functools

import numpy as np

from drawbar.consists.system import Aux, TrainSystem

from drawbar.buffers.friction_theoretical import LOCK as FT_LOCK, UNLOCK_LOADING as FT_UNLOCK_LOADING
from drawbar.buffers.friction_theoretical import UNLOCK_UNLOADING as FT_UNLOCK_UNLOADING
from drawbar.buffers.tree import EVENT_KINDS as TREE_EVENTS
from drawbar.buffers.tree import SHEAR_EVENTS
from drawbar.consists.recorder import Event

from .elements import FRICTION_REAL, FRICTION_THEORETICAL, SPRING, TREE
from .lower import air_dynamic, guard_map, schedule_segments, side_instances
from .params import make_params, make_state, plain, plain_state
from .rhs import evaluate_from_python, outputs, scratch
from .solver import A, B, C, E, PD, advance, bracket, dense, flip_peaks, forces_at, step_from_python, track_peaks
from .solver import CASCADE, HANDOVER, LOCK_SPEED, NO_TRANSITION, STOP, YIELD  # noqa: F401  (why advance returned)
from .solver import NO_SIDE, SCHEDULE_PASSED, SLACK_CLOSED_BUFF, SLACK_CLOSED_DRAFT, SLACK_OPENED
from .solver import BRAKE_HOLD, BRAKE_REVERSAL, BRAKE_SLIP

# the event kinds advance logs by code: every model's and composite's (buffers.tree), the connection wrapper's
_EVENT_KINDS = {**TREE_EVENTS, SLACK_CLOSED_BUFF: "slack_closed_buff", SLACK_CLOSED_DRAFT: "slack_closed_draft",
                SLACK_OPENED: "slack_opened"}
_BRAKE_EVENTS = {BRAKE_HOLD: "brake_hold", BRAKE_SLIP: "brake_slip", BRAKE_REVERSAL: "brake_reversal"}  # ev_j: the brake


def _interruptible(method):
    """Ctrl-C while numba boxes a compiled function's results surfaces as a ``SystemError`` caused by
    the ``KeyboardInterrupt``; turn it back into the interrupt, which callers handle (exit 130, logs
    closed and marked incomplete)."""

    @functools.wraps(method)
    def call(*args, **kwargs):
        try:
            return method(*args, **kwargs)
        except SystemError as exc:
            cause = exc
            while cause is not None:
                if isinstance(cause, KeyboardInterrupt):
                    raise KeyboardInterrupt(*cause.args) from exc  # keeps which signal it was
                cause = cause.__cause__ or cause.__context__
            raise

    return call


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

    EVENT_CAPACITY = 4096  # events of one advance call (it returns, YIELD, before the buffer could overflow)

    def __init__(self, system: TrainSystem, P: tuple):
        self.sys = system
        self.constants = plain(P)  # the tuple of lower.lower by name, for Python to read (self.constants.ik)
        self.P = make_params(self.constants)  # the same for compiled code (consists.kernel.params)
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
        # the dynamic arrays, refilled in place at every sync
        self._zs = [(a, b, conns.groups[k]) for k, (a, b) in self.ranges.items()]
        self._family_of = np.zeros(start, dtype=np.int64)  # each instance's entry in _zs
        for f, (a, b, _) in enumerate(self._zs):
            self._family_of[a:b] = f
        # the families with a rigid mode (theoretical friction gears, trees with parts that lock)
        self._lockable = [g for g in conns.groups.values() if g.elem.can_lock().any()]
        self._side = np.zeros(system.m, dtype=np.int64)
        self._off_t = np.zeros(system.m)
        self._has_draft = np.zeros(system.m, dtype=bool)
        nb = self.brakes.nb if self.brakes is not None else 0
        self._held, self._bdir = np.zeros(nb, dtype=bool), np.zeros(nb)
        self._no_stuck = np.zeros(system.n, dtype=bool)
        self._no_R, self._no_cb = np.zeros(0, dtype=np.int64), np.zeros((1, 0))
        self._synced = None
        self.sync()
        self.gmap = guard_map(conns)
        self.buff_inst, self.draft_inst = side_instances(conns)
        ik = self.constants.ik
        # every part that can lock is a theoretical friction gear evaluated directly (no tree): the compiled
        # loop may lock it itself (solver.relink)
        lockable = {id(g) for g in self._lockable}
        self._locks_direct = all(bool(np.all(ik[a:b, 0] == FRICTION_THEORETICAL)) for a, b, g in self._zs
                                 if id(g) in lockable)
        self._in_consist = np.array([k != "contact" for k in conns.contact_kind], dtype=bool)
        # the instances whose resets advance applies itself (with the theoretical gears where it may lock
        # them): real friction gears, springs, and trees with no part that locks (solver.advance)
        kind = ik[:, 0]
        self._reset_ok = (kind == FRICTION_REAL) | (kind == SPRING) | ((kind == TREE) & (ik[:, 5] == 0))
        # the couplings whose slack it applies: every gear such, or a theoretical one where it may lock them
        self._slack_gears = {False: self._gears_of(self._reset_ok),
                             True: self._gears_of(self._reset_ok | (kind == FRICTION_THEORETICAL))}
        # scratch of the evaluations and steps called from Python (their results are always new arrays)
        self._tmp, self._stage = scratch(self.P), outputs(self.P)
        self._yi = np.empty(self.constants.ny)
        cap = self.EVENT_CAPACITY
        self._ev = (np.zeros(cap), np.zeros(cap, dtype=np.int64), np.zeros(cap, dtype=np.int64), np.zeros((cap, 3)))
        self._rec = {}  # the recorder's rows of one advance call, by whether a recorder listens (solver._row)
        self._deltas = (np.zeros(cap, dtype=np.int64), np.zeros((cap, width)), np.zeros(cap, dtype=np.int64))
        self.cascade_passes = np.zeros(1, dtype=np.int64)  # cascade passes taken in advance, over the run

    def _gears_of(self, ok: np.ndarray) -> np.ndarray:
        """The connections whose every gear is an instance in ``ok``."""
        ok = np.append(ok, True)  # (index -1: no gear on that side)
        return ok[self.buff_inst] & ok[self.draft_inst]

    def sync(self) -> None:
        """Copy the mode states (changed by the reference resets) into the kernel's arrays."""
        s = self.sys
        key = (s.conns.version, s.state_version, tuple(sorted(s.frozen.items())))
        if key == self._synced:
            return
        for a, b, g in self._zs:
            self.z[a:b, : g.z.shape[1]] = g.z
        c = s.conns
        np.copyto(self._side, c.side)
        np.copyto(self._off_t, c.off_t)
        np.copyto(self._has_draft, c.has_draft)
        if self.brakes is not None:
            np.copyto(self._held, self.brakes.held)
            np.copyto(self._bdir, self.brakes.dir)
        # a new array each time: the Aux of earlier evaluations keep theirs (compared across resets)
        self.stuck = s._stuck() if s.n_ext_guards else self._no_stuck
        rigid = np.zeros(s.m, dtype=bool)
        for g in self._lockable:
            sgn = c.side[g.conn]
            rg = g.elem.rigid(g.z) & (sgn != 0) & ((g.role == 0) | (g.role == sgn))
            rigid[g.conn[rg]] = True
        if rigid.any() or self.stuck.any():
            rs = s._rigid_solver(rigid, self.stuck)
            rk, ri, cb = rs.kind, rs.idx, np.ascontiguousarray(rs.cb, dtype=float)
        else:
            rk, ri, cb = self._no_R, self._no_R, self._no_cb
        fz = [j for j in sorted(s.frozen) if rigid[j]]
        fz_j = np.array(fz, dtype=np.int64)
        fz_f = np.array([s.frozen[j] for j in fz], dtype=float)
        segs = [schedule_segments(fe.schedules) if fe is not None else np.zeros((0, 3))
                for fe in (self.traction, self.dynamic_brake)]
        state = (self.z, self._side, self._off_t, self._has_draft, self._held, self._bdir, rk, ri, cb, fz_j, fz_f,
                 *segs, *air_dynamic(self.brakes))
        self.state = plain_state(state)  # for Python to read (self.state.side)
        self.D = make_state(state)  # (consists.kernel.params)
        self._synced = key

    def _aux(self, t, y, out) -> Aux:
        n, q0 = self.sys.n, self.sys.q0
        aux = Aux(t, out[2], out[3], out[1], out[13], out[14], out[15], _Cache(self.ranges, out), out[4],
                  out[5], y[:n], y[n : 2 * n], out[6], self.stuck, g=out[7], q=y[q0:], dq=out[0][q0:])
        aux.kernel_out = out  # the compiled evaluation itself, for advance
        return aux

    # --- what the integrator calls (each a call into compiled code) -------------------------------
    def _evaluate(self, t, y):
        out = outputs(self.P)
        evaluate_from_python(t, y, self.P, self.D, out, self._tmp)
        return out

    @_interruptible
    def evaluate(self, t: float, y: np.ndarray):
        self.sync()
        out = self._evaluate(t, y)
        return out[0], self._aux(t, y, out)

    @_interruptible
    def step(self, t, y, dy, h, sc, rtol):
        self.sync()
        K, y1, out = np.empty((7, y.size)), np.empty(y.size), outputs(self.P)
        err = step_from_python(t, y, dy, h, sc, rtol, self.sys.n, self.P, self.D, A, B, C, E, K, self._yi, y1,
                               self._stage, out, self._tmp)
        return y1, K, err, self._aux(t + h, y1, out)

    @_interruptible
    def locate(self, t0, y0, K, h, g0, g1, cand, tol, b_end=1.0):
        """``solver.bracket``, then one evaluation at the crossing."""
        self.sync()
        th, yb, n_eval = bracket(t0, y0, K, h, g0, g1, cand.astype(np.int64), tol, self.P, self.D, PD, float(b_end))
        out = self._evaluate(t0 + th * h, yb)
        return th, yb, self._aux(t0 + th * h, yb, out), cand[out[7][cand] > 0], n_eval + 1

    @_interruptible
    def dense(self, y0, K, h, theta):
        return dense(y0, K, h, theta, PD)

    @_interruptible
    def flip_peaks(self, t0, y0, K, h, aux0, aux1, theta_end, peaks):
        """The peaks at the stroke-rate flips inside a step (``solver.flip_peaks``), updated in place;
        returns the fractions of the step where one rose."""
        self.sync()
        return flip_peaks(y0, K, h, aux0.S, aux0.dd, aux0.rigid, aux1.S, aux1.dd, aux1.rigid, theta_end,
                          self.sys.n, self.P, self.D, PD, *peaks, t0)

    @_interruptible
    def forces_at(self, y0, K, h, thetas, J):
        self.sync()
        return forces_at(y0, K, h, thetas, J, self.sys.n, self.P, self.D, PD)

    def _rows(self, record: bool) -> tuple:
        """The arrays ``solver.advance`` writes a recorder's samples into (``solver._row``) and the modes
        its events set (``solver._delta``): 256 rows and room for one step's, or none."""
        if record not in self._rec:
            s = self.sys
            rows = 256 + s.m + 3 if record else 0
            self._rec[record] = (np.zeros(rows), np.zeros((rows, s.ny)), np.zeros((rows, s.n)), np.zeros((rows, s.m)),
                                 np.zeros((rows, s.m)), np.zeros((rows, s.m)), np.zeros(rows, dtype=np.int64),
                                 np.zeros(1, dtype=np.int64), *self._deltas)
        return self._rec[record]

    def _replay(self, rec, events, sample, log):
        """Hand a recorder the rows of one ``advance`` call and log its events, in the order the Python loop
        would: the events stamped before a row first, each event's change of mode applied to the connection
        set before it is logged (so a sample's modes and energies are those at its instant)."""
        conns = self.sys.conns
        inst, zr, side_after = rec[8], rec[9], rec[10]
        k = 0

        def upto(n_ev):
            nonlocal k
            while k < n_ev:
                q, e = events[k]
                i = int(inst[q])
                if i >= 0:
                    a, _, g = self._zs[self._family_of[i]]
                    g.z[i - a] = zr[q, : g.z.shape[1]]
                if side_after[q] != NO_SIDE:
                    conns.side[int(self._ev[1][q])] = side_after[q]
                conns.version += 1
                if e is not None:
                    log(e)
                k += 1

        for r in range(int(rec[7][0])):
            upto(int(rec[6][r]))
            sample(float(rec[0][r]), rec[1][r].copy(), rec[2][r].copy(), rec[3][r].copy(), rec[4][r].copy(), rec[5][r].copy())
        upto(len(events))

    @_interruptible
    def advance(self, t, y, dy, aux, h, t_stop, t_end, opt, err_scale, peaks, kinks_whole=True, locate_once=True,
                max_steps=2000,
                passes=(), pass_owner=(), log=None, sample=None):
        """Steps in compiled code while every event is one it applies itself (``solver.advance``: real friction
        gears' kinks, theoretical gears' locks and unlocks, springs' and trees' events where no part locks, the slack of
        couplings of such gears, the cascades of these, passive scheduled times):
        ``(why, t, y, dy, aux, h, steps, rejected, evaluations, step, kinks kept inside steps, passes, (locks, unlocks,
        brake events))`` with
        ``step`` the ``(y1, K, err, aux1)`` of a step handed over to the caller (``why == HANDOVER``), else
        None. Its events go to ``log`` (one call each, in order); with ``sample`` (a recorder listens), the
        samples of its steps go to ``sample(t, y, a, S, d, dd)``, interleaved with the events as the Python
        loop sends them. The gears' modes changed by the compiled resets are copied back into their families.
        ``why == LOCK_SPEED``: a theoretical gear would lock at the stroke rate ``h`` on connection ``passes``,
        at ``t`` (the caller raises ``integrator.lock_speed_error``, the state there kept)."""
        self.sync()
        ev_t, ev_j, ev_code, ev_v = self._ev
        rec = self._rows(sample is not None)
        rec[7][0] = 0
        conns = self.sys.conns
        # the locks it may apply itself: none while a body is held or fixed or a force frozen (the rigid links
        # would then need a spanning forest, consists.constraints.spanning_links)
        s = self.sys
        ft_ok = self._locks_direct and not (self._held.any() or self.stuck.any() or s.fixed.any() or s.frozen)
        # the slack events advance may apply itself: a coupling (not faces that have not coupled yet) whose
        # gears are real friction gears, or theoretical ones where it may lock them
        slack_ok = self._slack_gears[bool(ft_ok)] & (self._in_consist | conns.coupled)
        # the braked vehicles' stops and slips it may select itself (solver.brake_selection): none while a force
        # is frozen; with parts that may lock, it returns after a vehicle is held or let go (YIELD), so that the
        # next call decides anew what it locks
        brakes_ok = self.brakes is not None and not s.frozen
        passes = np.asarray(passes, dtype=float)
        pass_owner = np.asarray(pass_owner, dtype=np.int64)
        r = advance(t, y, dy, aux.kernel_out, h, t_stop, t_end, passes, pass_owner, opt.max_step_s, max_steps,
                    err_scale, opt.rtol,
                    opt.event_tol_s, opt.refine_peaks, kinks_whole, locate_once, self.gmap, slack_ok, self.buff_inst,
                    self.draft_inst,
                    self.sys.n, self.P, self.D, A, B, C, E, PD, *peaks, ev_t, ev_j, ev_code, ev_v, sample is not None, rec,
                    ft_ok, opt.lock_speed_tol_mps, self._reset_ok, self.cascade_passes, brakes_ok, bool(self._lockable))
        why, t, y, dy, out, h, n_ev, steps, rejected, n_eval, y1, K, err, out1, inside, n_pass = r
        events = [(q, self._event(q)) for q in range(n_ev)]
        # the modes and sides it ended with (a recorder that evaluates the train while the replay hands it a
        # sample re-syncs the kernel's arrays to that sample's modes)
        z_end, side_end = (self.z.copy(), self._side.copy()) if n_ev else (None, None)
        held_end, dir_end = (self._held.copy(), self._bdir.copy()) if n_ev else (None, None)
        n_brake = int(np.count_nonzero(np.isin(ev_code[:n_ev], tuple(_BRAKE_EVENTS))))
        if n_ev:
            self._synced = None  # the connection set is behind them until the events are applied: sync anew
        try:
            if sample is not None:
                self._replay(rec, events, sample, log)
            else:
                for _, e in events:
                    if e is not None:
                        log(e)
        finally:
            if n_ev:  # the modes and sides it changed, back into the connection set (all of them, also when a
                # logged event stopped the run)
                for a, b, g in self._zs:
                    g.z[:] = z_end[a:b, : g.z.shape[1]]
                np.copyto(conns.side, side_end)
                for q in np.flatnonzero(np.isin(ev_code[:n_ev], SHEAR_EVENTS)):
                    conns.sheared_off(int(ev_j[q]))  # (advance returned at once: CASCADE)
                conns.version += 1
                if n_brake:  # held and directions, back into the brakes
                    np.copyto(self.brakes.held, held_end)
                    np.copyto(self.brakes.dir, dir_end, casting="unsafe")
                    s.state_version += 1
                self.sync()  # (the held bodies' links, for the evaluations handed back)
        if why == NO_TRANSITION:
            j = int(ev_j[n_ev - 1]) if n_ev else -1
            raise RuntimeError(f"{conns.names[j] if j >= 0 else 'an element'}: a guard fired that its mode has no "
                               f"transition for (or a lock joined two fixed bodies), at t = {t:.9f} s")
        taken = (y1, K, err, self._aux(t + h, y1, out1)) if why == HANDOVER else None
        codes = ev_code[:n_ev]
        locks = (int(np.count_nonzero(codes == FT_LOCK)),
                 int(np.count_nonzero((codes == FT_UNLOCK_LOADING) | (codes == FT_UNLOCK_UNLOADING))), n_brake)
        return why, t, y, dy, self._aux(t, y, out), h, steps, rejected, n_eval, taken, inside, n_pass, locks

    def _event(self, q: int) -> Event | None:
        """Event ``q`` of the last ``advance`` call (None for a code 0: a guard without a transition)."""
        ev_t, ev_j, ev_code, ev_v = self._ev
        code, j, t = int(ev_code[q]), int(ev_j[q]), float(ev_t[q])
        if code == 0:
            return None
        if code == SCHEDULE_PASSED:  # the external force names its own event (it changes nothing)
            fe = self.sys.external[j]
            return Event(t=t, element=fe.name, kind=fe.on_schedule(t), values={})
        if code in _BRAKE_EVENTS:
            fe = self.brakes
            return Event(t=t, element=f"{fe.name}:{self.sys.body_names[int(fe.bodies[j])]}", kind=_BRAKE_EVENTS[code],
                         values={})
        return Event(t=t, element=self.sys.conns.names[j], kind=_EVENT_KINDS[code],
                     values={"force_N": float(ev_v[q, 0]), "stroke_m": float(ev_v[q, 1]),
                             "stroke_rate_mps": float(ev_v[q, 2])})

    @_interruptible
    def track_peaks(self, aux, peak_c, t_c, peak_t, t_t, stroke):
        c = self.sys.conns
        track_peaks(aux.t, aux.S, aux.d, c.side, c.off_c, c.off_t, peak_c, t_c, peak_t, t_t, stroke)
