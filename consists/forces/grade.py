"""Grade force ``-m g i / 1000`` (per-mille grade ``i``, rising in the travel direction; small-angle
form of ``m g sin(theta)``, docs/physics.md §4.2), each vehicle on its own stretch of the profile.

The grade a vehicle sees is the mean of the piecewise-constant profile over its length, so the force
changes continuously while it runs over a change of grade (its mass is spread along it).
"""
from __future__ import annotations

import numpy as np

from drawbar.buffers.jit import njit
from drawbar.consists.system import ExternalForce

from .common import G_MPS2, mean_over_length, means_over_length, per_body


@njit(cache=True, inline="always")
def grade_force(mg, length, front, starts, grade):
    """``-m g i`` of one vehicle, ``i`` the mean grade (rise/run) over its length, front end at ``front``
    (train coordinate plus the head's position on the track)."""
    return -mg * mean_over_length(front, length, starts, grade)


@njit(cache=True, error_model="numpy")
def _forces(mg, length, offset, starts, grade, x):
    out = np.empty(x.size)
    for i in range(x.size):
        out[i] = grade_force(mg[i], length[i], offset + x[i], starts, grade)
    return out


class GradeForce(ExternalForce):
    name = "grade"

    def __init__(self, mass_kg: np.ndarray, length_m: np.ndarray, head_position_m: float,
                 starts_m: np.ndarray, grade_permille: np.ndarray):
        self.mg = np.asarray(mass_kg, dtype=float) * G_MPS2
        self.length = np.asarray(length_m, dtype=float)
        self.offset = float(head_position_m)
        self.starts = np.ascontiguousarray(starts_m, dtype=float)
        self.grade = np.ascontiguousarray(grade_permille, dtype=float) / 1000.0
        self.schedule_s = ()

    def grade_at(self, x: np.ndarray) -> np.ndarray:
        """Mean grade (rise/run) over each vehicle whose front end is at train coordinate ``x``."""
        x = np.ascontiguousarray(x, dtype=float)
        return means_over_length(self.offset, x, per_body(self.length, x.size), self.starts, self.grade)

    def force(self, t, x, v):
        n = x.size
        return _forces(per_body(self.mg, n), per_body(self.length, n), self.offset, self.starts, self.grade,
                       np.ascontiguousarray(x, dtype=float))
