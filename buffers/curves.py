"""Helpers shared by the tabulated and composite draft-gear models (no element model lives here).

* :class:`Tables` — N piecewise-linear force curves ``F(u)`` stacked in padded arrays, evaluated for
  all instances at once, with their exact integral (the elastic energy under a curve) and slopes.
* :func:`check_curve` — validation of a (stroke, force) table for pydantic field validators, so a
  bad curve is reported at its field path (``gears.NAME.loading_force_N``).
* :func:`smoothstep` — the C1 cubic ``3s^2 - 2s^3`` of the velocity-blend transition (TrainDy/UIC
  formulation, docs/physics.md §3.3).
* :func:`with_ramp` — a preloaded curve reached over a steep initial ramp, so that closing the slack
  onto a preloaded gear gives a continuous force (like ``spring.py``).
* :func:`table`, :func:`interp`, :func:`smooth` — compiled, one value at a time, for the models'
  kernels: a curve of a :class:`~buffers.jit.FlatTables` continued with its end segments (as
  :class:`Tables`), ``np.interp`` (constant beyond the ends), and :func:`smoothstep`.
"""
from __future__ import annotations

from typing import Sequence

import numpy as np

from .jit import njit


def check_strokes(x: Sequence[float], what: str = "stroke") -> list[float]:
    """A stroke column: at least two points, starting at 0, strictly increasing, finite."""
    x = [float(v) for v in x]
    if len(x) < 2:
        raise ValueError(f"a curve needs at least 2 points, got {len(x)}")
    if not all(np.isfinite(x)):
        raise ValueError(f"{what} values must be finite, got {x}")
    if x[0] != 0.0:
        raise ValueError(f"the first {what} must be 0, got {x[0]}")
    for k in range(1, len(x)):
        if x[k] <= x[k - 1]:
            raise ValueError(f"{what} must increase strictly: point {k} ({x[k]}) is not above point {k - 1} ({x[k - 1]})")
    return x


def check_forces(f: Sequence[float], strokes: Sequence[float] | None, stroke_field: str) -> list[float]:
    """A force column: same length as its strokes, non-negative, non-decreasing, finite."""
    f = [float(v) for v in f]
    if strokes is not None and len(f) != len(strokes):
        raise ValueError(f"needs one force per {stroke_field} point: {len(strokes)} strokes, got {len(f)} forces")
    if not all(np.isfinite(f)):
        raise ValueError(f"forces must be finite, got {f}")
    if any(v < 0 for v in f):
        raise ValueError(f"forces must be >= 0 (compression magnitude), got {f}")
    for k in range(1, len(f)):
        if f[k] < f[k - 1]:
            raise ValueError(f"force must not decrease along the curve: point {k} ({f[k]}) is below point {k - 1} ({f[k - 1]})")
    return f


def interp_table(x, y, u):
    """Piecewise-linear ``F(u)`` of one table (constant beyond the last point)."""
    return np.interp(u, x, y)


def max_slope(x, y) -> float:
    x, y = np.asarray(x, float), np.asarray(y, float)
    return float(np.max(np.diff(y) / np.diff(x)))


def with_ramp(x, y, preload: float, k_ramp: float):
    """Table of ``min(k_ramp u, F(u) + preload)`` (needs every slope of F below ``k_ramp``)."""
    x, y = np.asarray(x, float), np.asarray(y, float) + preload
    if y[0] <= 0.0:
        return x, y
    # first crossing of k_ramp*u with the (shifted) curve: on the segment where k x - y changes sign
    h = k_ramp * x - y
    k = int(np.flatnonzero(h >= 0)[0]) if np.any(h >= 0) else len(x)
    if k == len(x):
        raise ValueError("the preload ramp never meets the curve: k_lock too small for the preload")
    # the crossing lies in segment (k-1, k)
    x0, x1, y0, y1 = x[k - 1], x[k], y[k - 1], y[k]
    s = (y1 - y0) / (x1 - x0)
    up = (y0 - s * x0) / (k_ramp - s)
    xs = np.concatenate([[0.0, up], x[k:]])
    ys = np.concatenate([[0.0, k_ramp * up], y[k:]])
    if xs[2:].size and np.isclose(xs[2], up):
        xs, ys = np.delete(xs, 2), np.delete(ys, 2)
    return xs, ys


def extend_to(x, y, x_end: float):
    """Extend a table with a constant force up to ``x_end`` (if it ends before)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    if x[-1] < x_end:
        return np.append(x, x_end), np.append(y, y[-1])
    return x, y


def smoothstep(s):
    """C1 cubic ``3s^2 - 2s^3`` on [0, 1], 0 below, 1 above."""
    s = np.clip(s, 0.0, 1.0)
    return s * s * (3.0 - 2.0 * s)


@njit(cache=True, inline="always")
def table(tx, ty, start, length, u):
    """One curve of a ``FlatTables`` at ``u``, continued with its first/last segment (:class:`Tables`)."""
    last = length - 2
    k = 0
    while k < last and tx[start + k + 1] <= u:
        k += 1
    return ty[start + k] + ty[start + length + k] * (u - tx[start + k])


@njit(cache=True)
def interp(tx, ty, start, length, u):
    """``np.interp`` on one curve of a ``FlatTables``: linear inside, constant beyond the end points."""
    if u <= tx[start]:
        return ty[start]
    last = start + length - 1
    if u >= tx[last]:
        return ty[last]
    k = start
    while tx[k + 1] <= u:
        k += 1
    return ty[k] + (u - tx[k]) * (ty[k + 1] - ty[k]) / (tx[k + 1] - tx[k])


@njit(cache=True, inline="always")
def smooth(s):
    """:func:`smoothstep` of one value."""
    s = min(max(s, 0.0), 1.0)
    return s * s * (3.0 - 2.0 * s)


class Tables:
    """N piecewise-linear curves padded to a common length.

    Beyond its last point a curve continues with its last slope; below 0 with its first slope.
    ``energy(u)`` is the exact integral ``∫_0^u F``.
    """

    def __init__(self, xs: Sequence[np.ndarray], ys: Sequence[np.ndarray]):
        n = len(xs)
        p = max((len(x) for x in xs), default=2)
        self.x = np.zeros((n, p))
        self.y = np.zeros((n, p))
        self.last = np.zeros(n, dtype=int)  # index of the last real segment
        for i, (x, y) in enumerate(zip(xs, ys)):
            m = len(x)
            self.x[i, :m], self.y[i, :m] = x, y
            self.x[i, m:], self.y[i, m:] = x[-1], y[-1]
            self.last[i] = m - 2
        dx = np.diff(self.x, axis=1)
        safe = np.where(dx > 0, dx, 1.0)
        self.slope = np.where(dx > 0, np.diff(self.y, axis=1) / safe, 0.0)  # (n, p-1)
        seg_e = 0.5 * (self.y[:, 1:] + self.y[:, :-1]) * dx
        self.cum = np.concatenate([np.zeros((n, 1)), np.cumsum(seg_e, axis=1)], axis=1)
        self.rows = np.arange(n)
        # every instance with the same curve (a train of one wagon type): one searchsorted, not a
        # comparison against every row
        self.uniform = n > 0 and bool(np.all(self.x == self.x[0]) and np.all(self.y == self.y[0]))
        self._x0 = self.x[0, 1:].copy() if n else None

    def flat(self, i: int, tabs) -> tuple[int, int]:
        """Add curve ``i`` to a ``FlatTables`` (its points and slopes, the same numbers); ``(start, length)``."""
        m = self.last[i] + 2
        return tabs.add(self.x[i, :m], self.y[i, :m], self.slope[i, : m - 1])

    def _seg(self, u, rows):
        if self.uniform:
            k = np.minimum(np.searchsorted(self._x0, u, side="right"), self.last[0])
            return (self.rows if rows is None else rows), k
        if rows is None:
            k = np.count_nonzero(self.x[:, 1:] <= u[:, None], axis=1)
            return self.rows, np.minimum(k, self.last)
        k = np.count_nonzero(self.x[rows, 1:] <= u[:, None], axis=1)
        return rows, np.minimum(k, self.last[rows])

    def __call__(self, u, rows=None):
        r, k = self._seg(u, rows)
        return self.y[r, k] + self.slope[r, k] * (u - self.x[r, k])

    def energy(self, u, rows=None):
        r, k = self._seg(u, rows)
        du = u - self.x[r, k]
        return self.cum[r, k] + self.y[r, k] * du + 0.5 * self.slope[r, k] * du * du

    def meet_line(self, u, f, K, rows=None):
        """Stroke ``s`` in [0, u] where the line of slope ``K`` through ``(u, f)`` meets the curve.

        ``h(s) = F(s) + K (u - s) - f`` is non-increasing when every slope of F is below K, so the root
        is on the last breakpoint interval where ``h`` is still positive; 0 if ``h(0) <= 0``.
        """
        rows = self.rows if rows is None else rows
        x = self.x[rows]
        h = self.y[rows] + K[:, None] * (u[:, None] - x) - f[:, None]
        pos = (h > 0) & (x < u[:, None])
        pos[:, 1:] &= np.arange(1, x.shape[1])[None, :] <= (self.last[rows] + 1)[:, None]
        anyp = pos.any(axis=1)
        k = np.where(anyp, x.shape[1] - 1 - np.argmax(pos[:, ::-1], axis=1), 0)
        k = np.minimum(k, self.last[rows])
        sl = self.slope[rows, k]
        hk = h[np.arange(len(rows)), k]
        steep = K - sl > 1e-9 * K
        s = np.where(steep, self.x[rows, k] + hk / np.where(steep, K - sl, 1.0), self.x[rows, np.minimum(k + 1, x.shape[1] - 1)])
        return np.where(anyp, np.clip(s, 0.0, np.maximum(u, 0.0)), 0.0)
