"""The one place where CitySeam's geometric tolerances are defined.

Every algorithm takes a :class:`Tolerances` argument; nothing reads a global.
All lengths are metres in the local (origin-shifted) projected frame.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Tolerances:
    """Geometric tolerances, all derived from the project snap grid.

    precision:   snap grid (m). Every input coordinate is rounded to a multiple of it
                 after the local origin shift; exact predicates work on that grid.
    min_edge:    edges shorter than this (m) are collapsed during repair.
    min_area:    polygons (or rings) with less area (m^2) are rejected / dropped.
    spike_angle_deg: a vertex whose interior angle is below this is a spike and removed.
    max_height:  heights above this (m) are "absurd" and rejected.
    fuzzy:       fuzzy value (m) handed to OpenCASCADE booleans.
    """

    precision: float = 0.001
    min_edge: float = 0.01
    min_area: float = 0.01
    spike_angle_deg: float = 1.0
    max_height: float = 1000.0
    fuzzy: float = 0.0001

    @classmethod
    def from_precision(cls, precision: float) -> Tolerances:
        """Tolerances scaled to a snap grid: min_edge = 10 grid steps, min_area = (10 steps)^2."""
        return cls(
            precision=precision,
            min_edge=10.0 * precision,
            min_area=(10.0 * precision) ** 2 * 100.0,
            fuzzy=precision / 10.0,
        )

    def snap(self, value):
        """Round a float or numpy array to the snap grid."""
        import numpy as np

        return np.round(np.asarray(value, dtype=float) / self.precision) * self.precision
