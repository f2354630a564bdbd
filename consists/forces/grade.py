"""Grade force ``-m g i / 1000`` (per-mille grade ``i``, rising in the travel direction; small-angle
form of ``m g sin(theta)``, docs/physics.md §4.2), each vehicle on its own stretch of the profile.

The grade a vehicle sees is the mean of the piecewise-constant profile over its length, so the force
changes continuously while it runs over a change of grade (its mass is spread along it).
"""
from __future__ import annotations

import numpy as np

from drawbar.consists.system import ExternalForce

from .common import G_MPS2, mean_over_length


class GradeForce(ExternalForce):
    name = "grade"

    def __init__(self, mass_kg: np.ndarray, length_m: np.ndarray, head_position_m: float,
                 starts_m: np.ndarray, grade_permille: np.ndarray):
        self.mg = np.asarray(mass_kg, dtype=float) * G_MPS2
        self.length = np.asarray(length_m, dtype=float)
        self.offset = float(head_position_m)
        self.starts = np.asarray(starts_m, dtype=float)
        self.grade = np.asarray(grade_permille, dtype=float) / 1000.0
        self.schedule_s = ()

    def grade_at(self, x: np.ndarray) -> np.ndarray:
        """Mean grade (rise/run) over each vehicle whose front end is at train coordinate ``x``."""
        return mean_over_length(self.offset + x, self.length, self.starts, self.grade)

    def force(self, t, x, v):
        return -self.mg * self.grade_at(x)
