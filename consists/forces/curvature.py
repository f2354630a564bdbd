"""Curve resistance ``m g k / R`` opposing motion (k ~ 0.6 m: 600/R N/kN, Chinese practice; the AAR
0.8 lb/ton per degree of curve gives about 0.7 m — typical values, verify for a given railway).

Each vehicle sees the mean curvature ``1/R`` of the profile over its length, so the force is
continuous when it enters or leaves a curve.
"""
from __future__ import annotations

import numpy as np

from drawbar.buffers.jit import njit
from drawbar.consists.system import ExternalForce

from .common import G_MPS2, mean_over_length, means_over_length, per_body, soft_sign


@njit(cache=True, inline="always")
def curve_resistance(mgk, length, front, starts, curvature, v):
    """``-m g k / R`` of one vehicle at speed ``v`` (sign soft), ``1/R`` the mean curvature over its
    length, front end at ``front`` (train coordinate plus the head's position on the track)."""
    return -mgk * mean_over_length(front, length, starts, curvature) * soft_sign(v)


@njit(cache=True, error_model="numpy")
def _forces(mgk, length, offset, starts, curvature, x, v):
    out = np.empty(x.size)
    for i in range(x.size):
        out[i] = curve_resistance(mgk[i], length[i], offset + x[i], starts, curvature, v[i])
    return out


class CurveResistance(ExternalForce):
    name = "curves"

    def __init__(self, mass_kg: np.ndarray, length_m: np.ndarray, head_position_m: float,
                 starts_m: np.ndarray, radius_m: np.ndarray, k_m: float):
        self.mgk = np.asarray(mass_kg, dtype=float) * G_MPS2 * float(k_m)
        self.length = np.asarray(length_m, dtype=float)
        self.offset = float(head_position_m)
        self.starts = np.ascontiguousarray(starts_m, dtype=float)
        r = np.asarray(radius_m, dtype=float)
        self.curvature = np.where(np.isfinite(r), 1.0 / np.where(np.isfinite(r), r, 1.0), 0.0)
        self.schedule_s = ()

    def curvature_at(self, x: np.ndarray) -> np.ndarray:
        x = np.ascontiguousarray(x, dtype=float)
        return means_over_length(self.offset, x, per_body(self.length, x.size), self.starts, self.curvature)

    def force(self, t, x, v):
        n = x.size
        return _forces(per_body(self.mgk, n), per_body(self.length, n), self.offset, self.starts, self.curvature,
                       np.ascontiguousarray(x, dtype=float), np.ascontiguousarray(v, dtype=float))
