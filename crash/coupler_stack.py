"""Coupler energy-absorber stack: reversible gear + deformation tube + shear-off, in series (docs/physics.md §6,
stages 2 and 3; Lu 2011 ch. 6 §6).

The three parts carry the same force and their strokes add (docs/physics.md §2: units in series). The gear
is a linear spring with a travel after which it goes solid; the tube is elastic-perfectly-plastic
(``deformation_tube``) with a crush stroke; the shear-off device is rigid until the force reaches its
shear force and from then on the coupler is pushed back out of the load path and carries nothing.

Because every part is piecewise linear, the stroke as a function of force ``x(F) = x_gear(F) + p +
x_tube(F)`` (``p``: the tube's plastic set) is piecewise linear and monotone, and the force is its exact
inverse: no internal node, no iteration. Order of events on a monotone push: gear compresses (and may
bottom), ``tube_crush_start`` at ``Fp``, ``tube_exhausted`` when the crush stroke is used up, the force
rises on the solid line, ``shear_off`` at ``Fs``. Hence ``Fs > Fp`` is required (else the tube never acts).
Unloading is elastic through gear and tube from the current plastic set.
"""
from __future__ import annotations

import numpy as np
from pydantic import Field, field_validator, model_validator

from drawbar.buffers.base import NEVER, Element, ElementParams, Num, typical
from drawbar.buffers.composite import BIG
from drawbar.buffers.jit import KernelFamily, njit, rest_only
from drawbar.buffers.spring import SpringParams

from .deformation_tube import DeformationTubeParams

ELASTIC, CRUSHING, EXHAUSTED, SHEARED = 0, 1, 2, 3
_CAP = 1e12  # N: a force level 'never reached'
_EPS = 1e-10  # relative hysteresis of re-entry guards (no chattering at a mode boundary)
COUPLER_STACK = 10  # its kind code in a parameter block (consists.kernel)


@njit(cache=True, inline="always")
def stack_force(pf, i, o, z, zo, u, w, tx, ty):
    """Force of instance ``i`` (block ``pf[i, o:]``, :meth:`CouplerStack.block`; state ``z[i, zo:]``): the
    exact inverse of the piecewise-linear series law from the plastic set."""
    m = z[i, zo]
    if m == CRUSHING:
        return pf[i, o + 6]
    if m == SHEARED:
        return 0.0
    xe = max(u - z[i, zo + 1], 0.0)
    k = o + 18 if m == EXHAUSTED else o + 11
    fa, fb, xa, xb, s0, s1, s2 = pf[i, k], pf[i, k + 1], pf[i, k + 2], pf[i, k + 3], pf[i, k + 4], pf[i, k + 5], pf[i, k + 6]
    if xe <= xa:
        return xe * s0
    if xe <= xb:
        return fa + (xe - xa) * s1
    return fb + (xe - xb) * s2


@njit(cache=True, inline="always")
def stack_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty):
    """Its 4 guards into ``g[go:go+4]``: 0 crush start (elastic), crush stop (crushing) or shear-off
    (exhausted); 1 tube exhausted; 2 gear bottoming or released; 3 the pending ``gear_compress``."""
    m = z[i, zo]
    fgb, fp, smax, fs, has_gear, x_fp = pf[i, o + 3], pf[i, o + 6], pf[i, o + 7], pf[i, o + 8], pf[i, o + 9], pf[i, o + 10]
    g0 = g1 = g2 = g3 = NEVER
    if m == ELASTIC:
        g0 = f - fp * (1 + _EPS)
    elif m == CRUSHING:
        g0 = -w
        g1 = (u - x_fp) - smax
    elif m == EXHAUSTED:
        g0 = f - fs
    if has_gear > 0 and m != SHEARED and fgb < _CAP:
        g2 = fgb * (1 - _EPS) - f if z[i, zo + 2] > 0 else f - fgb * (1 + _EPS)
    if z[i, zo + 4] > 0:
        g3 = 1.0
    g[go], g[go + 1], g[go + 2], g[go + 3] = g0, g1, g2, g3


@njit(cache=True, inline="always")
def stack_rest(z, i, zo):
    """Stroke at which the force is back to zero: the plastic set; once sheared, never."""
    return BIG if z[i, zo] == SHEARED else z[i, zo + 1]


GEAR_COMPRESS, GEAR_BOTTOMING, GEAR_RELEASED, TUBE_EXHAUSTED = 21, 22, 23, 24  # event codes of stack_reset
TUBE_CRUSH_START, TUBE_CRUSH_STOP, SHEAR_OFF = 25, 26, 27
EVENT_KINDS = {GEAR_COMPRESS: "gear_compress", GEAR_BOTTOMING: "gear_bottoming", GEAR_RELEASED: "gear_released",
               TUBE_EXHAUSTED: "tube_exhausted", TUBE_CRUSH_START: "tube_crush_start",
               TUBE_CRUSH_STOP: "tube_crush_stop", SHEAR_OFF: "shear_off"}


@njit(cache=True, inline="always")
def stack_engage(z, i, zo):
    """A fresh contact: the gear not solid, a crushing tube back to elastic, and ``gear_compress`` pending
    (logged at the contact instant) unless it has sheared off."""
    z[i, zo + 2] = 0.0
    if z[i, zo] == CRUSHING:
        z[i, zo] = ELASTIC
    z[i, zo + 4] = 1.0 if z[i, zo] != SHEARED else 0.0


@njit(cache=True, inline="always")
def stack_held(pf, i, o, F, exhausted):
    """Elastic energy held in gear and tube at force ``F`` (J): each part's compliance up to its knee, the
    solid compliance beyond (the tube's only once exhausted)."""
    cg, cgs, fgb, ct, cts, fp = pf[i, o + 1], pf[i, o + 2], pf[i, o + 3], pf[i, o + 4], pf[i, o + 5], pf[i, o + 6]
    fg = min(F, fgb)
    eg = 0.5 * cg * fg**2 + 0.5 * cgs * (F**2 - fg**2)
    ft = min(F, fp) if exhausted else F
    return eg + 0.5 * ct * ft**2 + 0.5 * cts * (F**2 - ft**2)


@njit(cache=True, inline="always")
def stack_reset(pf, i, o, z, zo, k, u, tx, ty):
    """The mode switch after guard ``k`` fired at stroke ``u`` (edits ``z[i, zo:zo+5]``, the guards of
    :func:`stack_guards`); returns the event's code (:data:`EVENT_KINDS`). At shear-off the elastic energy
    held in gear and tube is lost with the coupler (kept in ``z[i, zo + 3]``)."""
    m = z[i, zo]
    if k == 3:
        z[i, zo + 4] = 0.0
        return GEAR_COMPRESS
    if k == 2:
        z[i, zo + 2] = 1.0 - z[i, zo + 2]
        return GEAR_BOTTOMING if z[i, zo + 2] > 0 else GEAR_RELEASED
    if k == 1:
        z[i, zo], z[i, zo + 1] = EXHAUSTED, pf[i, o + 7]
        return TUBE_EXHAUSTED
    if m == ELASTIC:
        z[i, zo] = CRUSHING
        return TUBE_CRUSH_START
    if m == CRUSHING:
        z[i, zo + 1] = u - pf[i, o + 10]  # the plastic set while crushing at F_p: u - x(F_p)
        z[i, zo] = ELASTIC
        return TUBE_CRUSH_STOP
    F = stack_force(pf, i, o, z, zo, u, 0.0, tx, ty)  # (exhausted)
    z[i, zo + 3] = stack_held(pf, i, o, F, True)
    z[i, zo] = SHEARED
    return SHEAR_OFF


@njit(cache=True)
def _stored(pf, F, z):
    """Elastic energy held by every instance at its force ``F`` (:func:`stack_held`; none once sheared)."""
    out = np.zeros(F.size)
    for i in range(F.size):
        if z[i, 0] != SHEARED:
            out[i] = stack_held(pf, i, 0, F[i], z[i, 0] == EXHAUSTED)
    return out


@njit(cache=True)
def _limits(u, z, pf, tx, ty):
    n = z.shape[0]
    R = np.empty(n)
    for i in range(n):
        R[i] = stack_rest(z, i, 0)
    return rest_only(R)


@njit(cache=True)
def _instances(u, w, f, z, pf, tx, ty):
    F = np.empty(u.size)
    G = np.empty((u.size, 4))
    for i in range(u.size):
        F[i] = stack_force(pf, i, 0, z, 0, u[i], w[i], tx, ty)
        stack_guards(pf, i, 0, z, 0, u[i], w[i], f[i], G[i], 0, tx, ty)
    return F, G


class CouplerStackParams(ElementParams):
    model: str = "coupler_stack"
    gear: SpringParams | None = Field(None, description="reversible gear (linear spring with travel), or none")
    tube: DeformationTubeParams = Field(description="deformation tube behind the gear")
    shear_force_N: Num = Field(gt=0, le=1e8, json_schema_extra=typical(1e3, 2e7), description="release force of the shear-off device")

    @field_validator("gear")
    @classmethod
    def _gear_plain(cls, g):
        if g is not None and (g.preload_N != 0 or g.c_Ns_per_m != 0):
            raise ValueError("gear: only a linear spring without preload and damping is supported "
                             f"(preload_N = 0, c_Ns_per_m = 0), got preload_N={g.preload_N}, c_Ns_per_m={g.c_Ns_per_m}")
        return g

    @model_validator(mode="after")
    def _order(self):
        fp = self.tube.crush_force_N
        if self.shear_force_N <= fp:
            raise ValueError(f"shear_force_N ({self.shear_force_N:g}) must exceed tube.crush_force_N ({fp:g}): "
                             "the shear-off would release before the tube could ever crush")
        if self.gear is None and not np.isfinite(self.tube.elastic_stiffness_N_per_m):
            raise ValueError("a stack without a gear needs a finite tube.elastic_stiffness_N_per_m")
        return self


class CouplerStack(KernelFamily, Element):
    model = "coupler_stack"
    Params = CouplerStackParams
    mode_names = {ELASTIC: "elastic", CRUSHING: "tube_crushing", EXHAUSTED: "tube_exhausted", SHEARED: "sheared"}
    n_guards = 4
    n_state = 5  # mode, plastic set p (m), gear-solid flag, energy released at shear-off (J), pending flag

    @classmethod
    def examples(cls):
        return [CouplerStackParams(
            gear=SpringParams(k_N_per_m=5e6, travel_m=0.06, k_solid_N_per_m=150e6),
            tube=DeformationTubeParams(crush_force_N=500e3, elastic_stiffness_N_per_m=100e6, crush_stroke_m=0.02),
            shear_force_N=700e3)]

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return True

    def __init__(self, params):
        super().__init__(params)
        has_g = np.array([p.gear is not None for p in self.params])
        kg = np.array([p.gear.k_N_per_m if p.gear else 1.0 for p in self.params])
        tg = np.array([min(p.gear.travel_m, BIG) if p.gear else BIG for p in self.params])
        ksg = np.array([p.gear.k_solid_N_per_m if p.gear else 1.0 for p in self.params])
        self.has_gear = has_g
        self.cg = np.where(has_g, 1.0 / kg, 0.0)  # gear compliance (m/N)
        self.cgs = np.where(has_g, 1.0 / ksg, 0.0)  # gear compliance once solid
        self.fgb = np.where(has_g, np.minimum(kg * tg, _CAP), _CAP)  # force at gear bottoming
        ke = np.array([p.tube.elastic_stiffness_N_per_m for p in self.params])
        self.ct = np.where(np.isfinite(ke), 1.0 / np.where(np.isfinite(ke), ke, 1.0), 0.0)
        self.fp = np.array([p.tube.crush_force_N for p in self.params])
        self.smax = np.array([min(p.tube.crush_stroke_m, BIG) for p in self.params])
        self.cts = np.array([1.0 / p.tube.k_solid_N_per_m for p in self.params])
        self.fs = self.col("shear_force_N")
        # the inverse law's knots and segment compliances, for the tube intact (0) and exhausted (1)
        self._knots = [self._prepare(np.full(self.n, ex)) for ex in (False, True)]
        self._zero = np.zeros(self.n, dtype=bool)

    def _prepare(self, exhausted):
        k2 = np.where(exhausted, self.fp, _CAP)
        fa, fb = np.minimum(self.fgb, k2), np.maximum(self.fgb, k2)
        xa, xb = self._x(fa, exhausted), self._x(fb, exhausted)
        dfb = fb - fa
        c1 = np.divide(xb - xa, dfb, out=np.ones_like(dfb), where=dfb > 0)
        c2 = self.cgs + np.where(exhausted, self.cts, self.ct)
        return fa, fb, xa, xb, 1.0 / (xa / fa), 1.0 / c1, 1.0 / c2

    # --- the piecewise-linear series law ---------------------------------------------------
    def _xg(self, F):
        return self.cg * F + (self.cgs - self.cg) * np.maximum(F - self.fgb, 0.0)

    def _xt(self, F, exhausted):
        return self.ct * F + np.where(exhausted, (self.cts - self.ct) * np.maximum(F - self.fp, 0.0), 0.0)

    def _x(self, F, exhausted):
        """Elastic stroke (beyond the plastic set) at force F."""
        return self._xg(F) + self._xt(F, exhausted)

    def _p_crush(self, u):
        """Plastic set while the tube crushes at Fp: ``u - x(F_p)`` (the block's ``x(F_p)``, as
        :func:`stack_reset`)."""
        return u - self.kernel_arrays()[0][:, 10]

    def _plastic(self, u, z):
        return np.where(z[:, 0] == CRUSHING, self._p_crush(u), z[:, 1])

    # --- protocol ------------------------------------------------------------------------------
    def engage(self, i, z):
        stack_engage(z, int(i), 0)

    def block(self, i: int, tabs=None) -> list[float]:
        """Kernel parameters of instance ``i``: kind, ``c_g, c_gs, F_gb, c_t, c_ts, F_p, s_max, F_s``,
        has a gear, ``x(F_p)``, then the inverse law's knots ``fa, fb, xa, xb, s0, s1, s2`` for the tube
        intact and exhausted."""
        x_fp = self._x(self.fp, np.zeros(self.n, dtype=bool))
        knots = [float(a[i]) for a in self._knots[0]] + [float(a[i]) for a in self._knots[1]]
        return [float(COUPLER_STACK), self.cg[i], self.cgs[i], self.fgb[i], self.ct[i], self.cts[i], self.fp[i],
                self.smax[i], self.fs[i], float(self.has_gear[i]), x_fp[i], *knots]

    _instances = staticmethod(_instances)
    _limits = staticmethod(_limits)

    def reset(self, i, k, u, w, f, z):
        pf, tx, ty = self.kernel_arrays()
        return EVENT_KINDS[stack_reset(pf, int(i), 0, z, 0, int(k), float(u), tx, ty)]

    def stored(self, u, z):
        F = self.force(u, np.zeros(self.n), z)
        return _stored(self.kernel_arrays()[0], F, self._zc(z))

    def dissipated(self, u, z):
        """Plastic work of the tube plus the elastic energy lost at shear-off (state function, J)."""
        return self.fp * self._plastic(u, z) + z[:, 3]

    def describe(self, u, z):
        st, di = self.stored(u, z), self.dissipated(u, z)
        p = self._plastic(u, z)
        out = []
        for i in range(self.n):
            out.append([{
                "part": "coupler_stack", "kind": "coupler_stack", "stored_J": float(st[i]),
                "dissipated_J": float(di[i]), "crush_m": float(p[i]), "available_m": float(self.smax[i]),
                "beyond_m": 0.0, "sheared": bool(z[i, 0] == SHEARED),
            }])
        return out
