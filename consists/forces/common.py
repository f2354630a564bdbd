"""Small helpers shared by the external forces, compiled (``@njit``, :mod:`buffers.jit`) where a force's
one implementation calls them: the numpy classes and the train kernel (``consists/kernel/rhs.py``)."""
from __future__ import annotations

import numpy as np

from drawbar.buffers.jit import FlatTables, njit

G_MPS2 = 9.80665  # standard gravity
# Speed dead band of a braked vehicle's stop guard (forces/pneumatic.py): a vehicle sliding at zero
# speed with its brake saturated drifts by round-off only (~1e-16 m/s); that is not a new stop.
V_EPS_MPS = 1e-9
V_REG_MPS = 0.01  # speed below which Coulomb-like resistances fade out smoothly (tanh)


@njit(cache=True, inline="always")
def soft_sign(v):
    """``tanh(v / V_REG_MPS)``: the direction of a resistance that opposes motion, smooth through rest.

    Running and curve resistance do not hold a standing car (brakes do, with static friction): the
    regularisation keeps their force continuous without an event at every reversal.
    """
    return np.tanh(v / V_REG_MPS)


@njit(cache=True, inline="always")
def segment_level(start, c0, slope, t):
    """Level at ``t`` of a schedule's segment ``(start, level at start, slope)``, not clipped."""
    return c0 + (slope * (t - start) if slope != 0.0 else 0.0)


@njit(cache=True, inline="always")
def schedule_value(start, c0, slope, t):
    """:meth:`Schedule.value`: the segment's level at ``t``, within [0, 1]."""
    return min(max(segment_level(start, c0, slope, t), 0.0), 1.0)


class Schedule:
    """A command ``c(t)`` in [0, 1] from notches ``(t_k, level_k)``, optionally ramped at ``rate_per_s``.

    Piecewise linear between breakpoints, with steps allowed at a breakpoint (no ramp). The current
    segment is a state advanced by :meth:`advance` when the integrator stops at a breakpoint
    (``times``), so the value on either side of a breakpoint is exact.
    """

    def __init__(self, notches: list[tuple[float, float]], rate_per_s: float | None):
        self.starts, self.c0, self.slope = [-np.inf], [0.0], [0.0]
        pts = sorted(notches)
        for k, (tk, target) in enumerate(pts):
            t_next = pts[k + 1][0] if k + 1 < len(pts) else np.inf
            c = self._at(len(self.starts) - 1, tk)
            if rate_per_s is None or target == c:
                self._push(tk, target, 0.0)
                continue
            self._push(tk, c, float(np.sign(target - c)) * rate_per_s)
            t_reach = tk + abs(target - c) / rate_per_s
            if t_reach < t_next:
                self._push(t_reach, target, 0.0)
        self.starts = np.array(self.starts)
        self.c0 = np.array(self.c0)
        self.slope = np.array(self.slope)
        self.times = [float(t) for t in self.starts if t > 0]
        self.seg = self._segment(0.0)

    def _at(self, k: int, t: float) -> float:
        return float(segment_level(float(self.starts[k]), float(self.c0[k]), float(self.slope[k]), float(t)))

    def _push(self, t, c, s):
        if t == self.starts[-1]:
            self.c0[-1], self.slope[-1] = c, s
        else:
            self.starts.append(t)
            self.c0.append(c)
            self.slope.append(s)

    def _segment(self, t: float) -> int:
        return int(np.searchsorted(self.starts, t + 1e-12, side="right") - 1)

    def value(self, t: float) -> float:
        k = self.seg
        return float(schedule_value(float(self.starts[k]), float(self.c0[k]), float(self.slope[k]), float(t)))

    def advance(self, t: float) -> bool:
        """Enter the segment that starts at ``t``; True when the segment changed."""
        k = self._segment(t)
        changed = k != self.seg
        self.seg = k
        return changed


def speed_curves(curves, tabs: FlatTables) -> np.ndarray:
    """Add tabulated curves of speed ``(speeds, values)`` to ``tabs`` (read with ``buffers.curves.interp``:
    linear between points, constant beyond the ends); their ``(start, length)`` rows."""
    rows = [tabs.add(sp, val, np.zeros(max(len(sp) - 1, 0))) for sp, val in curves]
    return np.array(rows, dtype=np.int64).reshape(-1, 2)


@njit(cache=True, inline="always")
def mean_over_length(front, length, starts, values):
    """Mean of a piecewise-constant track profile (``values`` from each of ``starts`` on, 0 before the
    first) over one vehicle, ``[front - length, front]``.

    Averaging over the length (the vehicle's mass spread along it) makes the force continuous in
    position as a vehicle runs over a change of grade or curvature.
    """
    ns = starts.size
    if ns == 0:
        return 0.0
    acc = 0.0
    for k in range(ns):
        span = np.inf if k == ns - 1 else starts[k + 1] - starts[k]
        a = min(max(front - starts[k], 0.0), span)
        b = min(max(front - length - starts[k], 0.0), span)
        acc += (a - b) * values[k]
    return acc / length


@njit(cache=True, error_model="numpy")
def means_over_length(offset, x, length, starts, values):
    """:func:`mean_over_length` of every vehicle, front ends at ``offset + x``."""
    out = np.empty(x.size)
    for i in range(x.size):
        out[i] = mean_over_length(offset + x[i], length[i], starts, values)
    return out


def per_body(a, n: int) -> np.ndarray:
    """A coefficient (one per body, or one for all) as a contiguous float array of ``n``."""
    a = np.asarray(a, dtype=float)
    return np.ascontiguousarray(a) if a.shape == (n,) else np.array(np.broadcast_to(a, (n,)))
