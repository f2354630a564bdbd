"""Crumple zone (carbody end structure): tabulated force-crush curve, irreversible, elastic unloading
(docs/physics.md §6, stage 6).

Loading follows the envelope ``F_env(s)`` given as points ``(crush_m, force_N)`` (piecewise linear, from
``(0, 0)``; typically an initial peak, then a plateau). Any reversal unloads elastically at
``unloading_stiffness_N_per_m`` from the furthest point reached ``(s_max, F_max)``, leaving the permanent
set ``s_max - F_max/k_u``; reloading retraces that line up to the envelope. When the tabulated crush is
used up the **survival space** is loaded: the force rises from the last point at
``survival_stiffness_N_per_m`` (continuous), the event ``survival_space_loaded`` is logged and the crush
beyond the zone is reported, never hidden. From the survival line the structure unloads at the larger of
the two stiffnesses (so the unloading line is never flatter than the loading one: no energy created).

Energy: stored ``F^2/(2 k_u)``; dissipated ``A(s_max) - F_max^2/(2 k_u)`` with ``A`` the area under the
envelope, so ``stored + dissipated`` is the work done on the zone.
"""
from __future__ import annotations

from typing import Annotated

import numpy as np
from pydantic import Field, model_validator

from drawbar.buffers.base import NEVER, Element, ElementParams, Num, typical
from drawbar.buffers.curves import table
from drawbar.buffers.jit import KernelFamily, njit, rest_only

RAMP, CRUSH, SURVIVAL, UNLOAD = 0, 1, 2, 3
_EPS = 1e-12
CRUMPLE_ZONE = 11  # its kind code in a parameter block (consists.kernel)


@njit(cache=True, inline="always")
def zone_force(pf, i, o, z, zo, u, w, tx, ty):
    """Force of instance ``i`` (block ``pf[i, o:]``, :meth:`CrumpleZone.block`; state ``z[i, zo:]``): the
    envelope, or the unloading line from the largest crush."""
    s_end, ku, kus = pf[i, o + 4], pf[i, o + 5], pf[i, o + 6]
    if z[i, zo] == UNLOAD:
        smax = z[i, zo + 1]
        k = kus if smax > s_end else ku
        return max(z[i, zo + 2] - k * (smax - u), 0.0)
    return table(tx, ty, int(pf[i, o + 1]), int(pf[i, o + 2]), max(u, 0.0))


@njit(cache=True, inline="always")
def zone_guards(pf, i, o, z, zo, u, w, f, g, go, tx, ty):
    """Its 2 guards into ``g[go:go+2]``: 0 unloading starts (or reloading reaches the envelope again),
    1 crush starts (ramp) or the survival space is reached (crushing)."""
    m = z[i, zo]
    g[go] = u - z[i, zo + 1] - _EPS if m == UNLOAD else -w
    if m == RAMP:
        g[go + 1] = u - pf[i, o + 3]
    elif m == CRUSH:
        g[go + 1] = u - pf[i, o + 4]
    else:
        g[go + 1] = NEVER


@njit(cache=True, inline="always")
def zone_rest(z, i, zo):
    """Stroke at which the force is back to zero on the unloading line (the permanent set)."""
    return z[i, zo + 3]


CRUSH_START, SURVIVAL_LOADED, RELOAD, UNLOAD_START = 31, 32, 33, 34  # event codes of zone_reset
EVENT_KINDS = {CRUSH_START: "crumple_crush_start", SURVIVAL_LOADED: "survival_space_loaded",
               RELOAD: "crumple_reload", UNLOAD_START: "crumple_unload"}


@njit(cache=True, inline="always")
def zone_reset(pf, i, o, z, zo, k, u, tx, ty):
    """The mode switch after guard ``k`` fired at stroke ``u`` (edits ``z[i, zo:zo+4]``): the crush starts
    or the survival space is reached (guard 1); reloading meets the envelope again; or a reversal, which
    unloads from ``(u, F_env(u))`` and leaves the set ``u - F/k``. Returns the event's code
    (:data:`EVENT_KINDS`)."""
    s1, s_end, ku, kus = pf[i, o + 3], pf[i, o + 4], pf[i, o + 5], pf[i, o + 6]
    m = z[i, zo]
    if k == 1:
        z[i, zo] = CRUSH if m == RAMP else SURVIVAL
        return CRUSH_START if m == RAMP else SURVIVAL_LOADED
    if m == UNLOAD:  # reload reaches the envelope again
        s = z[i, zo + 1]
        z[i, zo] = RAMP if s < s1 else (CRUSH if s < s_end else SURVIVAL)
        return RELOAD
    fm = table(tx, ty, int(pf[i, o + 1]), int(pf[i, o + 2]), max(u, 0.0))
    z[i, zo + 1], z[i, zo + 2] = u, fm
    kk = kus if u > s_end else ku
    z[i, zo + 3] = max(u - fm / kk, 0.0)
    z[i, zo] = UNLOAD
    return UNLOAD_START


@njit(cache=True)
def _limits(u, z, pf, tx, ty):
    n = z.shape[0]
    R = np.empty(n)
    for i in range(n):
        R[i] = zone_rest(z, i, 0)
    return rest_only(R)


@njit(cache=True)
def _instances(u, w, f, z, pf, tx, ty):
    F = np.empty(u.size)
    G = np.empty((u.size, 2))
    for i in range(u.size):
        F[i] = zone_force(pf, i, 0, z, 0, u[i], w[i], tx, ty)
        zone_guards(pf, i, 0, z, 0, u[i], w[i], f[i], G[i], 0, tx, ty)
    return F, G


class CrumpleZoneParams(ElementParams):
    model: str = "crumple_zone"
    crush_m: tuple[Annotated[Num, Field(ge=0, le=10)], ...] = Field(min_length=1, description="crush of the curve points (increasing), m")
    force_N: tuple[Annotated[Num, Field(ge=0, le=1e8)], ...] = Field(min_length=1, description="force at each crush point, N")
    unloading_stiffness_N_per_m: Num | None = Field(None, ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="elastic unloading (default: steepest secant)")
    survival_stiffness_N_per_m: Num = Field(300e6, ge=1, le=1e11, json_schema_extra=typical(1e4, 5e9), description="stiffness of the survival space beyond the zone")

    @model_validator(mode="after")
    def _curve(self):
        s, f = self.crush_m, self.force_N
        if len(s) != len(f):
            raise ValueError(f"crush_m and force_N need the same length, got {len(s)} and {len(f)}")
        pts = ([0.0] + list(s)) if s[0] > 0 else list(s)
        if pts[0] < 0:
            raise ValueError(f"crush_m must start at 0 or above, got crush_m[0] = {s[0]}")
        for k in range(1, len(s)):
            if s[k] <= s[k - 1]:
                raise ValueError(f"crush_m must increase strictly (a force-crush curve cannot go back in stroke): "
                                 f"crush_m[{k}] = {s[k]} after crush_m[{k - 1}] = {s[k - 1]}")
        for k, v in enumerate(f):
            if v < 0:
                raise ValueError(f"force_N must be >= 0, got force_N[{k}] = {v}")
        if s[0] == 0 and f[0] != 0:
            raise ValueError(f"the curve starts at zero crush with zero force, got force_N[0] = {f[0]}")
        if len(pts) < 2 or max(f) <= 0:
            raise ValueError("the curve needs at least one point with crush > 0 and force > 0")
        ku = self.unloading_stiffness_N_per_m
        if ku is not None and ku < self.max_secant:
            raise ValueError(f"unloading_stiffness_N_per_m ({ku:g}) must be >= the steepest secant and slope of "
                             f"the curve ({self.max_secant:g}): a flatter unloading line would create energy")
        return self

    @property
    def points(self) -> tuple[np.ndarray, np.ndarray]:
        s, f = list(self.crush_m), list(self.force_N)
        if s[0] > 0:
            s, f = [0.0] + s, [0.0] + f
        return np.array(s, dtype=float), np.array(f, dtype=float)

    @property
    def max_secant(self) -> float:
        """Steepest secant from the origin or segment slope of the curve (the least unloading stiffness)."""
        s, f = self.points
        return float(max(np.max(f[1:] / s[1:]), np.max(np.diff(f) / np.diff(s))))


class CrumpleZone(KernelFamily, Element):
    model = "crumple_zone"
    Params = CrumpleZoneParams
    mode_names = {RAMP: "ramp", CRUSH: "crushing", SURVIVAL: "survival_space", UNLOAD: "unloading"}
    n_guards = 2
    n_state = 4  # mode, s_max, F_max, permanent set

    @classmethod
    def examples(cls):
        return [CrumpleZoneParams(crush_m=(0.01, 0.03, 0.3), force_N=(600e3, 450e3, 500e3)),
                CrumpleZoneParams(crush_m=(0.005, 0.02), force_N=(300e3, 300e3), survival_stiffness_N_per_m=100e6)]

    @classmethod
    def is_rate_independent(cls, p) -> bool:
        return True

    def __init__(self, params):
        super().__init__(params)
        pts = [p.points for p in self.params]
        K = max(len(s) for s, _ in pts) + 1
        # pad every table to K knots along its survival line (last knot far away): one vectorised law
        S = np.zeros((self.n, K))
        F = np.zeros((self.n, K))
        ks = self.col("survival_stiffness_N_per_m")
        for i, (s, f) in enumerate(pts):
            extra = K - len(s)
            far = s[-1] + np.arange(1, extra + 1) * 10.0
            S[i] = np.concatenate([s, far])
            F[i] = np.concatenate([f, f[-1] + ks[i] * (far - s[-1])])
        self.S, self.F, self.ks = S, F, ks
        self.s1 = S[:, 1]
        self.s_end = np.array([s[-1] for s, _ in pts])
        self.slope = np.diff(F, axis=1) / np.diff(S, axis=1)
        seg = 0.5 * (F[:, 1:] + F[:, :-1]) * np.diff(S, axis=1)
        self.A = np.concatenate([np.zeros((self.n, 1)), np.cumsum(seg, axis=1)], axis=1)
        self.ku = np.array([p.unloading_stiffness_N_per_m or p.max_secant for p in self.params])
        self.kus = np.maximum(self.ku, ks)  # unloading from the survival line
        self._rows = np.arange(self.n)

    def _seg(self, s):
        k = np.sum(s[:, None] >= self.S[:, 1:-1], axis=1)
        return np.clip(k, 0, self.S.shape[1] - 2)

    def envelope(self, s):
        s = np.maximum(s, 0.0)
        k = self._seg(s)
        r = self._rows
        return self.F[r, k] + self.slope[r, k] * (s - self.S[r, k])

    def area(self, s):
        s = np.maximum(s, 0.0)
        k = self._seg(s)
        r = self._rows
        ds = s - self.S[r, k]
        return self.A[r, k] + self.F[r, k] * ds + 0.5 * self.slope[r, k] * ds**2

    def engage(self, i, z):
        pass  # fresh contact: the crush history stays

    def _k(self, smax):
        return np.where(smax > self.s_end, self.kus, self.ku)

    def block(self, i: int, tabs) -> list[float]:
        """Kernel parameters of instance ``i``: kind, its envelope's ``(start, length)`` in ``tabs``,
        ``s1, s_end, k_u, k_u`` from the survival line."""
        start, n = tabs.add(self.S[i], self.F[i], self.slope[i])
        return [float(CRUMPLE_ZONE), float(start), float(n), self.s1[i], self.s_end[i], self.ku[i], self.kus[i]]

    _instances = staticmethod(_instances)
    _limits = staticmethod(_limits)

    def reset(self, i, k, u, w, f, z):
        pf, tx, ty = self.kernel_arrays()
        return EVENT_KINDS[zone_reset(pf, int(i), 0, z, 0, int(k), float(u), tx, ty)]

    def _smax(self, u, z):
        return np.where(z[:, 0] == UNLOAD, z[:, 1], np.maximum(u, z[:, 1]))

    def stored(self, u, z):
        f = self.force(u, np.zeros(self.n), z)
        return f**2 / (2 * self._k(self._smax(u, z)))

    def dissipated(self, u, z):
        smax = self._smax(u, z)
        fmax = np.where(z[:, 0] == UNLOAD, z[:, 2], self.envelope(smax))
        return self.area(smax) - fmax**2 / (2 * self._k(smax))

    def describe(self, u, z):
        st, di, smax = self.stored(u, z), self.dissipated(u, z), self._smax(u, z)
        return [[{"part": "crumple_zone", "kind": "crumple_zone", "stored_J": float(st[i]),
                  "dissipated_J": float(di[i]), "crush_m": float(min(smax[i], self.s_end[i])),
                  "available_m": float(self.s_end[i]), "beyond_m": float(max(smax[i] - self.s_end[i], 0.0)),
                  "survival_space_loaded": bool(smax[i] > self.s_end[i])}] for i in range(self.n)]
