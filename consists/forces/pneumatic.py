"""Pneumatic (air) brakes: a command at the head end propagates along the brake pipe, each vehicle's
brake force then builds up linearly over its own build-up time (docs/physics.md §4.5; propagation
~152 m/s service, ~274 m/s emergency, docs/data-sources.md §2.4). ECP brakes: every vehicle at once.

Level of vehicle ``i``: ``l_i(t) = l_0 + sum_k D_k clip((t - t_ik) / T_ik, 0, 1)`` with the signal
arrival ``t_ik = t_k + s_i / c`` (``s_i`` the vehicle's distance from the head vehicle), the change
``D_k`` of the commanded level and ``T_ik = |D_k|`` times the vehicle's build-up (or release) time.
Brake force ``l_i(t) F_i(v)``: ``F_i`` the full-application force, constant or
``net braking ratio x shoe friction(v) x m g``.

With a pneumatic brake pipe (``consists/forces/brake_pipe.py``) the level of a vehicle on it is its
brake cylinder's pressure over its full-application pressure, ``l_i = p_cyl,i / p_max,i``, from the
pipe's states; the pipe's vent valves and distributors add their guards after the vehicles' own.

Static friction (Modelica ``MassWithStopAndFriction``-like mode machine, per vehicle): *sliding*
forward or backward (force ``-l F dir``, smooth within the mode), or *held* at rest (a rigid link to
the ground; the integrator solves the reaction). A sliding vehicle whose speed reaches zero is held;
a held vehicle slips when the reaction it needs exceeds its brake force, in the direction of the
net force. So a stopped, braked vehicle stays stopped and is never pushed backwards by its brake.
"""
from __future__ import annotations

import numpy as np

from drawbar.buffers.curves import interp
from drawbar.buffers.jit import njit
from drawbar.consists.system import ExternalForce

from .brake_pipe import D_PMAX, P_ATM_PA, BrakePipeAir
from .common import G_MPS2, V_EPS_MPS

_EPS_REL = 1e-7  # slip threshold above the brake force, relative to the vehicle's weight
# a sliding vehicle whose stop guard fired has come to rest within this band of zero speed (beyond it, its
# speed jumped across zero at an event instant): the Python settle and the compiled loop's brake selection
STOP_BAND_MPS = 1e3 * V_EPS_MPS


# --- one braked vehicle ``b``: its level, brake force and guard (the train kernel calls these too) ------
@njit(cache=True, inline="always")
def brake_level(b, t, l0, ra, rd, rT, dist, p_cyl, dp):
    """Level of braked vehicle ``b`` in [0, 1]: ``l_0 + sum_k D_k clip((t - t_k) / T_k, 0, 1)`` over the
    applications (rows of ``ra, rd, rT``), or, on distributor ``dist[b] >= 0`` of a pneumatic pipe, its
    cylinder's pressure over its full-application pressure (``p_cyl``, ``dp``: ``BrakePipeAir``)."""
    lv = l0[b]
    for r in range(ra.shape[0]):
        lv += rd[r, b] * min(max((t - ra[r, b]) / rT[r, b], 0.0), 1.0)
    d = dist[b]
    if d >= 0:
        lv = p_cyl[d] / dp[d, D_PMAX]
    return min(max(lv, 0.0), 1.0)


@njit(cache=True, inline="always")
def shoe_friction(b, mu_tab, mu_x, mu_y, v_abs):
    """Shoe friction ``mu(|v|)`` of braked vehicle ``b``, the factor on its full force: its curve
    ``mu_tab[b] = (start, length)`` in ``mu_x, mu_y``, or 1 (a constant friction is in the full force)."""
    if mu_tab[b, 1] > 0:
        return interp(mu_x, mu_y, mu_tab[b, 0], mu_tab[b, 1], v_abs)
    return 1.0


@njit(cache=True, inline="always")
def brake_capacity(level, full, mu):
    """Brake force ``l F mu``: level, full-application force, shoe friction."""
    return level * (full * mu)


@njit(cache=True, inline="always")
def brake_force(direction, capacity):
    """Force of a sliding braked vehicle, against its direction of motion."""
    return -direction * capacity


@njit(cache=True, inline="always")
def brake_guard(held, reaction, capacity0, eps, v, direction):
    """Held: slip, the reaction beyond the brake force at rest ``capacity0`` by ``eps``; sliding: stop,
    the speed reaching zero (``V_EPS_MPS`` dead band)."""
    if held:
        return abs(reaction) - capacity0 - eps
    return -v * direction - V_EPS_MPS


@njit(cache=True, error_model="numpy")
def _brakes(t, vb, rb, l0, ra, rd, rT, dist, p_cyl, dp, full, mu0, mu_tab, mu_x, mu_y, held, bdir, eps):
    """Per braked vehicle at speeds ``vb`` and reactions ``rb``: level, brake force at ``|vb|``, force, guard."""
    nb = l0.size
    lv, cap, f, g = np.empty(nb), np.empty(nb), np.zeros(nb), np.empty(nb)
    for b in range(nb):
        lv[b] = brake_level(b, t, l0, ra, rd, rT, dist, p_cyl, dp)
        cap[b] = brake_capacity(lv[b], full[b], shoe_friction(b, mu_tab, mu_x, mu_y, abs(vb[b])))
        if not held[b]:
            f[b] = brake_force(bdir[b], cap[b])
        g[b] = brake_guard(held[b], rb[b], brake_capacity(lv[b], full[b], mu0[b]), eps[b], vb[b], bdir[b])
    return lv, cap, f, g


class PneumaticBrakes(ExternalForce):
    name = "brakes"

    def __init__(self, n: int, bodies: np.ndarray, mass_kg: np.ndarray, v0: np.ndarray,
                 full_force_N: np.ndarray, friction_curves: list[tuple[np.ndarray, np.ndarray] | None],
                 initial_level: np.ndarray, ramps: list[tuple[np.ndarray, np.ndarray, np.ndarray]],
                 air: BrakePipeAir | None = None, air_dist: np.ndarray | None = None):
        """``bodies``: indices of the braked vehicles; per braked vehicle ``full_force_N`` (or the
        weight x net braking ratio when ``friction_curves[i]`` gives mu(v)), ``initial_level``;
        ``ramps``: per application ``(arrival t_i, change D_i, duration T_i)`` arrays over the
        braked vehicles (change 0 for a vehicle on a pneumatic pipe); ``air``: the pneumatic brake
        pipes, ``air_dist``: per braked vehicle its distributor in ``air`` (-1: fixed-speed pipe)."""
        self.n = n
        self.bodies = np.asarray(bodies, dtype=int)
        self.nb = self.bodies.size
        self.air = air
        self.air_dist = (np.full(self.nb, -1, dtype=np.int64) if air_dist is None
                         else np.asarray(air_dist, dtype=np.int64))
        self._no_air = np.full(self.nb, -1, dtype=np.int64)
        self._no_cyl, self._no_dp = np.zeros(0), np.zeros((0, 8))
        self._on_air = np.flatnonzero(self.air_dist >= 0)
        self.n_state = air.n_state if air is not None else 0
        self.n_guards = self.nb + (air.n_guards if air is not None else 0)
        self.full = np.asarray(full_force_N, dtype=float)
        # shoe friction curves, one per distinct curve, concatenated after a dummy (never empty):
        # mu_tab[b] = (start, length) of vehicle b's curve, length 0 without one
        self.mu_x, self.mu_y = [0.0, 1.0], [1.0, 1.0]
        self.mu_tab = np.zeros((self.nb, 2), dtype=np.int64)
        starts: dict = {}
        for i, c in enumerate(friction_curves):
            if c is not None:
                key = (tuple(c[0]), tuple(c[1]))
                if key not in starts:
                    starts[key] = len(self.mu_x)
                    self.mu_x.extend(np.asarray(c[0], float).tolist())
                    self.mu_y.extend(np.asarray(c[1], float).tolist())
                self.mu_tab[i] = starts[key], len(c[0])
        self.mu_x, self.mu_y = np.array(self.mu_x), np.array(self.mu_y)
        self.mu0 = np.array([shoe_friction(b, self.mu_tab, self.mu_x, self.mu_y, 0.0) for b in range(self.nb)],
                            dtype=float)  # at rest: a held vehicle's brake force
        self.l0 = np.asarray(initial_level, dtype=float)
        self.ramps = [(np.asarray(a), np.asarray(d), np.asarray(T)) for a, d, T in ramps]
        if self.ramps:  # the applications stacked, one row each: arrival, change, duration
            self.ra, self.rd, self.rT = (np.stack([r[k] for r in self.ramps]).astype(float) for k in range(3))
        else:
            self.ra, self.rd, self.rT = np.zeros((0, self.nb)), np.zeros((0, self.nb)), np.ones((0, self.nb))
        self.eps = _EPS_REL * np.asarray(mass_kg, dtype=float)[self.bodies] * G_MPS2
        vb = np.asarray(v0, dtype=float)[self.bodies]
        self.dir = np.sign(vb).astype(int)
        self.held = vb == 0.0
        self.dir[self.held] = 0
        times = set()
        for a, d, T in self.ramps:
            fin = np.isfinite(a)
            times.update(a[fin].tolist())
            times.update((a + T)[fin].tolist())
        if air is not None:
            times.update(air.schedule_s)
        self.schedule_s = sorted(times)

    # --- the commanded level and the force -------------------------------------------------
    def _eval(self, t: float, vb: np.ndarray, q: np.ndarray | None, rb: np.ndarray | None = None):
        """``(level, brake force at |vb|, force, guard)`` of every braked vehicle (:func:`_brakes`)."""
        if self.air is not None and q is not None:
            dist, p_cyl, dp = self.air_dist, np.ascontiguousarray(self.air.cylinder_Pa(q)), self.air.dp
        else:
            dist, p_cyl, dp = self._no_air, self._no_cyl, self._no_dp
        vb = np.ascontiguousarray(vb, dtype=float)
        rb = vb if rb is None else np.ascontiguousarray(rb, dtype=float)
        return _brakes(float(t), vb, rb, self.l0, self.ra, self.rd, self.rT, dist, p_cyl, dp, self.full, self.mu0,
                       self.mu_tab, self.mu_x, self.mu_y, self.held, self.dir, self.eps)

    def level(self, t: float, q: np.ndarray | None = None) -> np.ndarray:
        """Brake level of every braked vehicle; ``q`` the pipe's states when there is a pneumatic pipe."""
        return self._eval(t, np.zeros(self.nb), q)[0]

    def capacity_N(self, t: float, v_abs: np.ndarray, q: np.ndarray | None = None) -> np.ndarray:
        """Brake force of every braked vehicle at time ``t`` and speeds ``v_abs``."""
        return self._eval(t, v_abs, q)[1]

    def force(self, t, x, v, q=None):
        out = np.zeros(self.n)
        out[self.bodies] = self._eval(t, v[self.bodies], q)[2]
        return out

    def schedule_is_passive(self) -> bool:
        return self.air is None  # the ramps are functions of time; a pipe's valve commands change its state

    def on_schedule(self, t):
        if self.air is not None and self.air.on_schedule(t):
            return "brake_valve"
        return "brake_signal"

    # --- the pneumatic pipe's states (none on a fixed-speed pipe) ------------------------------
    def initial_state(self) -> np.ndarray:
        return self.air.initial_state() if self.air is not None else np.zeros(0)

    def state_scale(self) -> np.ndarray:
        return self.air.state_scale() if self.air is not None else np.zeros(0)

    def rates(self, t, x, v, q) -> np.ndarray:
        return self.air.rates(t, q) if self.air is not None else np.zeros(0)

    def channels(self, t, q) -> dict[str, np.ndarray]:
        """Brake-pipe gauge pressure (at each vehicle's middle), cylinder pressure and brake level of
        every vehicle on a pneumatic pipe, NaN elsewhere."""
        if self.air is None or q is None:
            return {}
        a = self.air
        pipe = np.full(self.n, np.nan)
        mid = a.mid_cells()
        pipe[a.cell_body[mid]] = a.pressure_Pa(q)[mid] - P_ATM_PA
        cyl = np.full(self.n, np.nan)
        cyl[a.dist_body] = a.cylinder_Pa(q)
        level = np.full(self.n, np.nan)
        level[self.bodies[self._on_air]] = self.level(t, q)[self._on_air]
        return {"brake_pipe_Pa": pipe, "brake_cylinder_Pa": cyl, "brake_level": level}

    # --- static friction ---------------------------------------------------------------------
    def stuck(self):
        m = np.zeros(self.n, dtype=bool)
        m[self.bodies[self.held]] = True
        return m

    def guards(self, t, x, v, reaction, q=None, dq=None):
        g = self._eval(t, v[self.bodies], q, reaction[self.bodies])[3]
        if self.air is not None:
            return np.concatenate([g, self.air.guards(q)])
        return g

    def reset(self, k, t, x, v, reaction):
        if k >= self.nb:  # a vent valve or a distributor of the pneumatic pipe
            return self.air.reset(k - self.nb)
        body = int(self.bodies[k])
        if self.held[k]:
            self.held[k] = False
            self.dir[k] = -int(np.sign(reaction[body])) or 1
            return body, "brake_slip"
        if not self.stopping(k, v):
            # not a stop: the speed jumped across zero at an event instant (the velocity projection of a
            # link locking to a moving neighbour); the brake turns to oppose the new motion
            self.dir[k] = int(np.sign(v[body]))
            return body, "brake_slip"
        self.held[k] = True
        self.dir[k] = 0
        return body, "brake_hold"

    # --- mode selection at an event instant (consists/constraints.py) -------------------------------
    def stopping(self, k: int, v: np.ndarray) -> bool:
        """Sliding braked vehicle ``k``, whose stop guard fired, has come to zero speed (rather than
        jumped across it): whether it stays held or slides back is the mode selection's choice."""
        return not self.held[k] and abs(v[int(self.bodies[k])]) <= STOP_BAND_MPS

    def standing(self, v: np.ndarray) -> np.ndarray:
        """Braked vehicles (indices into ``bodies``) that may be held now: held, or at zero speed."""
        return np.flatnonzero(self.held | (np.abs(v[self.bodies]) <= V_EPS_MPS))

    def set_static(self, k: int, held: bool, direction: int) -> str | None:
        """Put braked vehicle ``k`` into the state the mode selection chose; the event kind, or None."""
        was_held, was_dir = bool(self.held[k]), int(self.dir[k])
        self.held[k] = held
        self.dir[k] = 0 if held else (direction or 1)
        if held and not was_held:
            return "brake_hold"
        if not held and (was_held or was_dir != self.dir[k]):
            return "brake_slip"
        return None
