"""Triangle quality of a surface: the Qt statistics per group of triangles.

Qt = 2 r_in / R_circ (1 equilateral, 0 degenerate; cityseam.core.geometry.triangle_quality).
Groups: terrain (patch 0), walls (building triangles with |n_z| < 0.1), roofs (the other
building triangles: roofs, steps, floating undersides), buildings (walls + roofs). The histograms,
the picture and report.html that show them are written by :mod:`cityseam.export.quality_report`.
"""
from __future__ import annotations

import numpy as np

from cityseam.core.geometry import norm3, quality_summary, triangle_cross, triangle_quality
from cityseam.core.model import Surface

GROUPS = ("terrain", "walls", "roofs")
COLORS = {"terrain": "#8c9f5b", "walls": "#9a9a9a", "roofs": "#c46a4a"}


def triangle_kinds(surface: Surface, nz: np.ndarray = None) -> np.ndarray:
    """(m,) int: 0 terrain, 1 wall (|n_z| < 0.1), 2 roof / other building triangle. nz: the unit
    normals' |z| (geometry.triangle_measures) when the caller has them."""
    if nz is None:
        nx, ny, nz = triangle_cross(surface.vertices, surface.faces)
        nz = np.abs(nz) / np.maximum(norm3(nx, ny, nz), 1e-300)
    kind = np.where(nz < 0.1, 1, 2)
    kind[np.asarray(surface.patch) == 0] = 0
    return kind


def qt_statistics(surface: Surface, q: np.ndarray = None, nz: np.ndarray = None) -> dict:
    """{mean, min, p5, below_0_3, below_0_1, count} overall and under terrain/walls/roofs/buildings.

    q: the triangles' Qt (triangle_quality), nz: their unit normals' |z|, when the caller has them."""
    q = triangle_quality(surface.vertices, surface.faces) if q is None else q
    kind = triangle_kinds(surface, nz)
    out = quality_summary(q)
    for i, g in enumerate(GROUPS):
        out[g] = quality_summary(q[kind == i])
    out["buildings"] = quality_summary(q[kind > 0])
    return out
