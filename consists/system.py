"""The assembled train: bodies, incidence matrix, connections and external forces.

Equation of motion (docs/physics.md §1, Lu 2011 ch. 6): ``M x'' = F_ext(t, x, x') - T^T S``, with the
incidence matrix ``T`` (row j: ``-1`` at the front body, ``+1`` at the rear body) so that connection
strokes are ``d = T (x - x0)``, compression positive. Rigid (locked) connections are constraints
``T_R x'' = 0`` whose forces ``lam`` solve ``(T_R M^-1 T_R^T) lam = T_R M^-1 (F_ext - T_C^T S_C)``.

The state vector is ``y = [x (n), v (n), W (m), W_ext (k)]``: positions, speeds, work done on each
connection and by each external force, so the energy account is integrated with the motion.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

import numpy as np
import scipy.linalg as sla

from drawbar.buffers.connection import ConnectionSet, ConnectionSpec

from .constraints import (BODY, CONN, RigidSolve, body_forces, chain_rows, free_accelerations, project_speeds,
                          rigid_group, select_modes, select_modes_diagonal, spanning_links)


class ExternalForce:
    """Base of external forces (traction, brakes, resistance, grade...): a force on every body.

    Subclasses give ``force(t, x, v) -> (n,) N`` and may list ``schedule_s`` (times at which their
    input changes discontinuously; the integrator stops exactly there and logs an event).

    A force with static friction (a brake that holds a stopped car) also declares which bodies it
    holds at rest (``stuck()``, a rigid link to the ground whose reaction the integrator solves),
    guards (``guards``: fire upwards, e.g. a moving braked car's speed reaching zero, or a held car's
    reaction exceeding the brake force) and ``reset(k, t, x, v, reaction) -> (body, kind)``.

    A force with continuous states of its own (the air of a pneumatic brake pipe) declares
    ``n_state`` and gives ``initial_state()``, ``state_scale()`` (absolute error scale per unit
    tolerance), ``rates(t, x, v, q)``; its ``force`` then takes the states ``q`` and its ``guards``
    the states and their rates (``q``, ``dq``).
    """

    name = "external"
    schedule_s: Sequence[float] = ()
    n_guards = 0
    n_state = 0

    def force(self, t: float, x: np.ndarray, v: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def on_schedule(self, t: float) -> str:
        return "schedule"

    def schedule_is_passive(self) -> bool:
        """True when ``on_schedule`` changes nothing: its times only mark where the force's course in time
        has a kink (a brake signal's ramp starting or ending). The compiled loop then steps to such a
        time, logs its event and goes on, without returning to Python."""
        return False

    def stuck(self) -> np.ndarray | None:
        """Mask of bodies this force holds at rest, or None."""
        return None

    def guards(self, t: float, x: np.ndarray, v: np.ndarray, reaction: np.ndarray) -> np.ndarray:
        return np.zeros(0)

    def reset(self, k: int, t: float, x: np.ndarray, v: np.ndarray, reaction: np.ndarray) -> tuple[int, str]:
        raise NotImplementedError

    def channels(self, t: float, q: np.ndarray | None) -> dict[str, np.ndarray]:
        """Per-body series this force adds to the recorded samples (name with its unit -> (n,) array,
        NaN where a body has none), e.g. a brake pipe's pressures; none by default."""
        return {}


@dataclass
class LinkSelection:
    """The outcome of a mode selection: per candidate link (chain order) its force, side (-1 at its
    lower bound, 0 holding, +1 at its upper bound) and acceleration; ``S`` the connection forces."""

    kind: np.ndarray
    idx: np.ndarray
    lam: np.ndarray
    side: np.ndarray
    acc: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    S: np.ndarray
    static: dict


@dataclass
class Aux:
    """Everything one evaluation computed, reused for guards, samples and events."""

    t: float
    d: np.ndarray
    dd: np.ndarray
    S: np.ndarray
    rigid: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    cache: dict
    a: np.ndarray
    F_ext: np.ndarray
    x: np.ndarray
    v: np.ndarray
    reaction: np.ndarray  # ground reaction at bodies held at rest (static friction), N
    stuck: np.ndarray
    g: np.ndarray | None = None  # the guard vector, when the evaluation computed it (compiled path)
    q: np.ndarray | None = None  # the external forces' own states (a brake pipe's air), and their rates
    dq: np.ndarray | None = None


class TrainSystem:
    """Bodies chained by connections; evaluates ``dy/dt`` and the connection guards."""

    def __init__(
        self,
        body_names: Sequence[str],
        mass_kg: np.ndarray,
        inertial_mass_kg: np.ndarray,
        x0: np.ndarray,
        v0: np.ndarray,
        connections: list[ConnectionSpec],
        external: Sequence[ExternalForce] = (),
    ):
        self.body_names = list(body_names)
        self.n = len(self.body_names)
        self.mass = np.asarray(mass_kg, dtype=float)  # static mass (gravity, brakes); inf = fixed
        self.m_inertial = np.asarray(inertial_mass_kg, dtype=float)
        self.fixed = ~np.isfinite(self.m_inertial)
        self.minv = np.where(self.fixed, 0.0, 1.0 / np.where(self.fixed, 1.0, self.m_inertial))
        self._m_moving = np.where(self.fixed, 0.0, self.m_inertial)  # for the kinetic energy
        self.x0 = np.asarray(x0, dtype=float)
        self.v0 = np.where(self.fixed, 0.0, np.asarray(v0, dtype=float))
        self.conns = ConnectionSet(connections)
        self.m = self.conns.m
        self.front = np.array([c.front for c in connections], dtype=int)
        self.rear = np.array([c.rear for c in connections], dtype=int)
        self.T = np.zeros((self.m, self.n))
        self.T[np.arange(self.m), self.front] = -1.0
        self.T[np.arange(self.m), self.rear] = 1.0
        self.external = list(external)
        self.k_ext = len(self.external)
        self.q0 = 2 * self.n + self.m + self.k_ext  # the external forces' own states start here
        self._q_slices, start = [], 0
        for fe in self.external:
            self._q_slices.append(slice(start, start + fe.n_state))
            start += fe.n_state
        self.nq = start
        self.ny = self.q0 + self.nq
        self._rigid_cache_key = None
        self._rigid_cache = None
        self.frozen: dict[int, float] = {}  # locked connections closing a cycle through the ground: force, N
        self.freeze_ref: np.ndarray | None = None  # forces a connection is frozen at when its cycle closes
        self.n_ext_guards = sum(fe.n_guards for fe in self.external)
        self.state_version = 0  # counts resets of external forces (a compiled kernel re-reads them)
        self.kernel = None  # a consists.kernel.CompiledSystem, attached by consists.kernel.attach

    # --- state vector ------------------------------------------------------------------------
    def initial_y(self) -> np.ndarray:
        y = np.zeros(self.ny)
        y[: self.n] = self.x0
        y[self.n : 2 * self.n] = self.v0
        for fe, sl in zip(self.external, self._q_slices):
            if fe.n_state:
                y[self.q0 + sl.start : self.q0 + sl.stop] = fe.initial_state()
        return y

    def split(self, y):
        """Positions, speeds, connection work, external work (the external forces' states apart)."""
        n, m = self.n, self.m
        return y[:n], y[n : 2 * n], y[2 * n : 2 * n + m], y[2 * n + m : self.q0]

    def error_scale(self, rtol: float, stroke_m: float, speed_mps: float) -> np.ndarray:
        """Absolute error scale of every state (the integrator adds ``rtol |y|`` past the positions):
        positions and speeds, the external forces' states; the work integrals are not controlled."""
        sc = np.full(self.ny, np.inf)
        sc[: self.n] = rtol * stroke_m
        sc[self.n : 2 * self.n] = rtol * speed_mps
        for fe, sl in zip(self.external, self._q_slices):
            if fe.n_state:
                sc[self.q0 + sl.start : self.q0 + sl.stop] = rtol * fe.state_scale()
        return sc

    def state_of(self, fe: ExternalForce, q: np.ndarray | None) -> np.ndarray | None:
        """External force ``fe``'s own states within the block ``q`` (None without states)."""
        if not fe.n_state or q is None:
            return None
        return q[self._q_slices[self.external.index(fe)]]

    def strokes(self, x, v):
        d = (x[self.rear] - x[self.front]) - (self.x0[self.rear] - self.x0[self.front])
        dd = v[self.rear] - v[self.front]
        return d, dd

    # --- dynamics ----------------------------------------------------------------------------
    def _stuck(self) -> np.ndarray:
        st = np.zeros(self.n, dtype=bool)
        for fe in self.external:
            m = fe.stuck()
            if m is not None:
                st |= m
        return st & ~self.fixed

    def _rigid_solver(self, rigid: np.ndarray, stuck: np.ndarray) -> RigidSolve:
        """The tree links of the current mode state (locked connections that do not close a cycle
        through the ground, ground links of held bodies), in chain order, with their banded factor
        (consists/constraints.py). A connection that closes such a cycle is frozen at its force in
        ``freeze_ref`` (the forces just before the mode change); one frozen before keeps its force."""
        key = rigid.tobytes() + stuck.tobytes()
        if key != self._rigid_cache_key:
            conns = np.flatnonzero(rigid)
            if conns.size and (stuck.any() or self.fixed.any()):
                conns, cycle = spanning_links(self.n, self.fixed, conns, np.flatnonzero(stuck),
                                              self.front, self.rear, prefer_frozen=self.frozen)
                ref = self.freeze_ref if self.freeze_ref is not None else np.zeros(self.m)
                self.frozen = {int(j): float(self.frozen.get(int(j), ref[j])) for j in cycle}
            else:
                self.frozen = {}
            kind, idx = chain_rows(self.front, self.rear, conns, np.flatnonzero(stuck))
            self._rigid_cache = RigidSolve(kind, idx, self.front, self.rear, self.minv, self.n)
            self._rigid_cache_key = key
        return self._rigid_cache

    def refreeze(self, S: np.ndarray) -> None:
        """After a mode selection: frozen connections take the forces it chose (``S``)."""
        self.freeze_ref = S
        self.frozen = {}
        self._rigid_cache_key = None

    def body_forces(self, S: np.ndarray) -> np.ndarray:
        """``-T^T S``: the force of the connections on each body (``consists.constraints.body_forces``)."""
        return body_forces(np.asarray(S, dtype=float), self.front, self.rear, self.n)

    def evaluate(self, t: float, y: np.ndarray) -> tuple[np.ndarray, Aux]:
        if self.kernel is not None:
            return self.kernel.evaluate(t, y)
        x, v, _, _ = self.split(y)
        d, dd = self.strokes(x, v)
        S, rigid, lo, hi, cache = self.conns.forces(d, dd)
        F_ext = np.zeros(self.n)
        P_ext = np.zeros(self.k_ext)
        q = y[self.q0 :]
        dq = np.zeros(self.nq)
        for k, fe in enumerate(self.external):
            if fe.n_state:
                sl = self._q_slices[k]
                f = fe.force(t, x, v, q[sl])
                dq[sl] = fe.rates(t, x, v, q[sl])
            else:
                f = fe.force(t, x, v)
            F_ext += f
            P_ext[k] = f @ v
        for j, f in self.frozen.items():
            S[j] = f
        Fb = F_ext + self.body_forces(S)
        a = self.minv * Fb
        stuck = self._stuck() if self.n_ext_guards else np.zeros(self.n, dtype=bool)
        reaction = np.zeros(self.n)
        if rigid.any() or stuck.any():
            rs = self._rigid_solver(rigid, stuck)
            lam = rs.solve(rs.apply(a))
            a -= self.minv * rs.apply_T(lam)
            c = rs.kind == CONN
            S[rs.idx[c]] = lam[c]
            reaction[rs.idx[~c]] = -lam[~c]
            a[stuck] = 0.0
        dy = np.concatenate([v, a, S * dd, P_ext, dq])
        return dy, Aux(t, d, dd, S, rigid, lo, hi, cache, a, F_ext, x, v, reaction, stuck, q=q.copy(), dq=dq)

    def guards(self, aux: Aux) -> np.ndarray:
        if aux.g is not None:
            return aux.g
        g = self.conns.guards(aux.d, aux.dd, aux.S, aux.cache)
        if self.n_ext_guards:
            g = np.concatenate([g] + [self._ext_guards(fe, k, aux) for k, fe in enumerate(self.external) if fe.n_guards])
        return g

    def _ext_guards(self, fe: ExternalForce, k: int, aux: Aux) -> np.ndarray:
        if not fe.n_state:
            return fe.guards(aux.t, aux.x, aux.v, aux.reaction)
        sl = self._q_slices[k]
        return fe.guards(aux.t, aux.x, aux.v, aux.reaction, aux.q[sl], aux.dq[sl])

    def guard_owner(self, flat: int):
        """The connection (or external-force guard) that guard ``flat`` belongs to."""
        nc = self.conns.n_guards
        if flat < nc:
            return ("conn", self.conns.connection_of(flat))
        return ("ext", flat - nc)

    def _external_guard(self, flat: int) -> tuple[ExternalForce, int]:
        """The external force that guard ``flat`` (past the connections' guards) belongs to, and its
        own guard index."""
        k = int(flat) - self.conns.n_guards
        for fe in self.external:
            if k < fe.n_guards:
                return fe, k
            k -= fe.n_guards
        raise IndexError(flat)

    def is_kink(self, flat: int) -> bool:
        """Guard ``flat`` is a kink of a connection's element (external forces' events restart)."""
        return flat < self.conns.n_guards and self.conns.is_kink(flat)

    def reset(self, flat: int, aux: Aux) -> tuple[str, int, str]:
        """Apply the event of guard ``flat``: (element name, connection index or -1, kind)."""
        if flat < self.conns.n_guards:
            j, kind = self.conns.reset(flat, aux.d, aux.dd, aux.S, aux.cache)
            return self.conns.names[j], j, kind
        fe, k = self._external_guard(flat)
        body, kind = fe.reset(k, aux.t, aux.x, aux.v, aux.reaction)
        self.state_version += 1
        return f"{fe.name}:{self.body_names[body]}", -1, kind

    def channels(self, t: float, q: np.ndarray) -> dict[str, np.ndarray]:
        """The external forces' per-body series at time ``t`` with their states ``q`` (for the samples)."""
        out: dict[str, np.ndarray] = {}
        for k, fe in enumerate(self.external):
            if fe.n_state:
                out.update(fe.channels(t, q[self._q_slices[k]]))
        return out

    # --- mode selection at an event instant (consists/constraints.py) ------------------------------
    def _static(self):
        return [fe for fe in self.external if hasattr(fe, "standing")]

    def is_link_exit(self, flat: int, aux: Aux) -> bool:
        """Guard ``flat`` is a rigid link leaving its bounds: a locked connection's element guard, or
        the slip guard of a held body."""
        nc = self.conns.n_guards
        if flat < nc:
            key, _, _ = self.conns.owner(flat)
            return key != "" and bool(aux.rigid[self.conns.connection_of(flat)])
        fe, k = self._external_guard(flat)
        return hasattr(fe, "standing") and k < fe.nb and bool(fe.held[k])

    def is_brake_stop(self, flat: int, aux: Aux) -> bool:
        """Guard ``flat`` is the stop guard of a sliding braked body that has come to zero speed: it
        joins the mode selection (held, or sliding back) with the links around it."""
        if flat < self.conns.n_guards:
            return False
        fe, k = self._external_guard(flat)
        return hasattr(fe, "stopping") and k < fe.nb and fe.stopping(k, aux.v)

    def exit_bodies(self, flats: Sequence[int]) -> np.ndarray:
        """The bodies that the link exits ``flats`` (guard indices, :meth:`is_link_exit`) act on."""
        nc = self.conns.n_guards
        out = []
        for flat in flats:
            if flat < nc:
                j = self.conns.connection_of(int(flat))
                out += [int(self.front[j]), int(self.rear[j])]
                continue
            fe, k = self._external_guard(flat)
            out.append(int(fe.bodies[k]))
        return np.array(out, dtype=np.int64)

    def _rigid_group(self, rigid: np.ndarray, seeds: np.ndarray) -> np.ndarray:
        """Mask of the bodies joined to ``seeds`` by locked connections (a walk over those groups only;
        a wall, of infinite mass, does not join what lies on its two sides)."""
        mask = np.zeros(self.n, dtype=bool)
        mask[np.asarray(seeds, dtype=np.int64)] = True
        return rigid_group(np.asarray(rigid, dtype=np.bool_), mask, self.front, self.rear, self.minv)

    def select_links(self, aux: Aux, near: np.ndarray | None = None, stops: Sequence[int] = ()) -> "LinkSelection":
        """The box LCP over every link that may hold now (locked connections, braked bodies that are
        held or stand at zero speed), solved for all of them at once. With ``near`` (bodies), only
        over the groups of bodies joined by locked connections that contain them: at an event
        instant the other groups' forces do not change (every other connection is compliant), so
        their links stay within bounds, and the selection costs what the groups hold, not the train.
        ``stops``: stop guards (:meth:`is_brake_stop`) whose bodies join the selection as standing."""
        conns = np.flatnonzero(aux.rigid)
        in_scope = np.ones(self.n, dtype=bool)
        if near is not None and near.size:
            in_scope = self._rigid_group(aux.rigid, near)
            conns = conns[in_scope[self.front[conns]] & in_scope[self.rear[conns]]]
        S_comp = np.where(aux.rigid, 0.0, aux.S)
        F = aux.F_ext.copy()
        stand, cap, bref = [], [], []
        stopping: dict[int, list[int]] = {}
        for flat in stops:
            fe, k = self._external_guard(int(flat))
            stopping.setdefault(id(fe), []).append(k)
        for fe in self._static():
            ks = fe.standing(aux.v)
            stops_here = np.array(stopping.get(id(fe), []), dtype=np.int64)
            if stops_here.size:
                ks = np.union1d(ks, stops_here).astype(np.int64)
            ks = ks[in_scope[fe.bodies[ks]]]
            c = fe.capacity_N(aux.t, np.zeros(fe.nb), self.state_of(fe, aux.q))[ks]
            body = fe.bodies[ks]
            keep = ~self.fixed[body]
            ks, c, body = ks[keep], c[keep], body[keep]
            F[body] += fe.dir[ks] * c  # the sliding brake force becomes the link's force
            if stops_here.size:  # a car coming to rest holds up to its slip guard's margin, as a held one
                c = c + np.where(np.isin(ks, stops_here), fe.eps[ks], 0.0)
            ref = np.where(fe.held[ks], -aux.reaction[body], fe.dir[ks] * c)
            stand += [(fe, int(k), int(b)) for k, b in zip(ks, body)]
            cap.append(c)
            bref.append(ref)
        bodies = np.array([b for _, _, b in stand], dtype=np.int64)
        cap = np.concatenate(cap) if cap else np.zeros(0)
        bref = np.concatenate(bref) if bref else np.zeros(0)
        static = {body: (fe, k) for fe, k, body in stand}
        a_free = free_accelerations(F, S_comp, self.front, self.rear, self.minv)
        if conns.size == 0 and np.unique(bodies).size == bodies.size:  # ground links, one per body: diagonal
            order = np.argsort(bodies, kind="stable")
            idx = bodies[order]
            d, b = self.minv[idx], a_free[idx]
            lo, hi = -cap[order], cap[order]
            lam, side = select_modes_diagonal(d, b, lo, hi, bref[order])
            kind = np.full(idx.size, BODY, dtype=np.int64)
            return LinkSelection(kind, idx, lam, side, b - d * lam, lo, hi, aux.S.copy(), static)
        kind, idx = chain_rows(self.front, self.rear, conns, bodies)
        is_c = kind == CONN
        pos = {int(bd): q for q, bd in enumerate(bodies)}
        lo, hi, ref = np.empty(kind.size), np.empty(kind.size), np.empty(kind.size)
        c_idx = idx[is_c]
        lo[is_c], hi[is_c], ref[is_c] = aux.lo[c_idx], aux.hi[c_idx], aux.S[c_idx]
        bq = np.array([pos[int(i)] for i in idx[~is_c]], dtype=np.int64)
        lo[~is_c], hi[~is_c], ref[~is_c] = -cap[bq], cap[bq], bref[bq]
        lam, side, acc = select_modes(kind, idx, self.front, self.rear, self.minv, a_free, lo, hi, ref)
        S = aux.S.copy()
        S[idx[is_c]] = lam[is_c]
        return LinkSelection(kind, idx, lam, side, acc, lo, hi, S, static)

    def apply_selection(self, sel: "LinkSelection", aux: Aux) -> list[tuple[str, int, str]]:
        """Put every link into the state the selection chose; the events ``(name, conn or -1, kind)``."""
        events = []
        released = [q for q in range(sel.kind.size) if sel.kind[q] == CONN and sel.side[q] != 0]
        if released:
            S_mod = aux.S.copy()
            for q in released:
                bound = sel.hi[q] if sel.side[q] > 0 else sel.lo[q]
                S_mod[sel.idx[q]] = bound + np.sign(sel.side[q]) * (1e-9 * abs(bound) + 1e-6)
            g = self.conns.guards(aux.d, aux.dd, S_mod, aux.cache)
            want = {int(sel.idx[q]) for q in released}
            done = set()
            for flat in np.flatnonzero(g > 0):
                key, _, _ = self.conns.owner(int(flat))
                j = self.conns.connection_of(int(flat))
                if key == "" or j not in want or j in done:
                    continue
                done.add(j)
                jj, kind = self.conns.reset(int(flat), aux.d, aux.dd, S_mod, aux.cache)
                events.append((self.conns.names[jj], jj, kind))
        changed = False
        for q in range(sel.kind.size):
            if sel.kind[q] != BODY:
                continue
            fe, k = sel.static[int(sel.idx[q])]
            held = sel.side[q] == 0
            direction = int(np.sign(sel.acc[q])) or int(sel.side[q])
            kind = fe.set_static(k, held, direction)
            if kind is not None:
                changed = True
                events.append((f"{fe.name}:{self.body_names[int(sel.idx[q])]}", -1, kind))
        if changed:
            self.state_version += 1
        return events

    def project_velocities(self, y: np.ndarray, aux: Aux) -> None:
        """Remove the (round-off) relative speed across locked links, momentum-conserving."""
        if not (aux.rigid.any() or aux.stuck.any()):
            return
        rs = self._rigid_solver(aux.rigid, aux.stuck)
        if rs.nr:
            project_speeds(y[self.n : 2 * self.n], rs.rows, rs.bod, rs.sgn, rs.cb, self.minv)

    # --- energy -------------------------------------------------------------------------------
    def kinetic(self, v: np.ndarray) -> float:
        return float(0.5 * np.dot(self._m_moving, v * v))  # fixed bodies do not move

    def momentum(self, v: np.ndarray) -> float:
        finite = ~self.fixed
        return float(np.sum(self.m_inertial[finite] * v[finite]))

    # --- modal analysis -----------------------------------------------------------------------
    def stiffness_matrix(self) -> np.ndarray:
        """``K = T^T k T`` of the linear connections (seed ch. 1 §1, combined-matrix method)."""
        k = self.conns.linear_stiffness()
        return self.T.T @ (k[:, None] * self.T)

    def damping_matrix(self) -> np.ndarray:
        """``C = T^T c T`` of the connections' linear viscous terms."""
        c = self.conns.linear_damping()
        return self.T.T @ (c[:, None] * self.T)

    def natural_modes(self):
        """Natural frequencies (Hz, ascending) and mass-normalised mode shapes of the free bodies."""
        free = ~self.fixed
        K = self.stiffness_matrix()[np.ix_(free, free)]
        M = np.diag(self.m_inertial[free])
        w2, phi = sla.eigh(K, M)
        w2 = np.clip(w2, 0.0, None)
        return np.sqrt(w2) / (2 * np.pi), phi
