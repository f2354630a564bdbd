"""Running resistance, Davis form ``R = A + B v + C v^2`` per vehicle, opposing its motion.

Coefficients per vehicle type (N, N s/m, N s^2/m^2; docs/data-sources.md §2.3, e.g. FCalc 2.0 or the
Chinese 牵规 formula converted to SI). The direction fades out smoothly below ~1 cm/s
(:func:`common.soft_sign`): resistance never holds a standing car, brakes do.
"""
from __future__ import annotations

import numpy as np

from drawbar.buffers.jit import njit
from drawbar.consists.system import ExternalForce

from .common import per_body, soft_sign


@njit(cache=True, inline="always")
def running_resistance(A, B, C, v):
    """Davis resistance of one vehicle at speed ``v``: ``-(A sgn(v) + (B + C |v|) v)``, the sign soft."""
    return -soft_sign(v) * A - (B + C * abs(v)) * v


@njit(cache=True, error_model="numpy")
def _forces(A, B, C, v):
    out = np.empty(v.size)
    for i in range(v.size):
        out[i] = running_resistance(A[i], B[i], C[i], v[i])
    return out


class RunningResistance(ExternalForce):
    name = "resistance"

    def __init__(self, A_N: np.ndarray, B_N_per_mps: np.ndarray, C_N_per_mps2: np.ndarray):
        self.A, self.B, self.C = (np.asarray(a, dtype=float) for a in (A_N, B_N_per_mps, C_N_per_mps2))
        self.schedule_s = ()

    def force(self, t, x, v):
        n = v.size
        return _forces(per_body(self.A, n), per_body(self.B, n), per_body(self.C, n),
                       np.ascontiguousarray(v, dtype=float))
