"""Water flattening: the ground of a [landcover] class with ``flatten = true`` made level.

A canal or a pond in a DEM is rarely flat (the LiDAR's water returns are sparse and noisy, the
filled gaps interpolated from the banks); a CFD ground should be. The level is the class's
``level = [z]`` when given, else the lowest ground over the class's region (the DEM sampled at the
region's boundary, densified to the DEM's resolution, and on a grid of that spacing inside it).
Every height the surface takes from the ground (curve points, mesh points, building seams) comes
from one ``sample``, so the level region and its banks stay one conforming surface: the bank is the
ring of triangles between the level and the DEM outside.

Shapes: xy (n,2) float64, local frame (m); heights (n,) m.
"""
from __future__ import annotations

import numpy as np


class _Levelled:
    """Mixed into the ground's own class (so isinstance checks on it still hold): sample() is the
    ground's, with the points within ``_eps`` of a flattened region at that region's level."""

    _levels: list  # [(shapely (Multi)Polygon buffered by eps, prepared; level (m))]

    def sample(self, xy, *args, **kwargs):
        import shapely

        z = np.array(super().sample(xy, *args, **kwargs), dtype=float)
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        for reg, level in self._levels:
            if not len(xy):
                break
            z[shapely.contains_xy(reg, xy[:, 0], xy[:, 1])] = level
        return z


def lowest_ground(ground, region, spacing: float) -> float:
    """The lowest height (m) of ``ground`` over ``region`` (shapely (Multi)Polygon, local frame):
    sampled at its boundary (densified to ``spacing``, m) and at a grid of that spacing inside it."""
    import shapely

    b = shapely.segmentize(region.boundary, max(spacing, 1e-3))
    pts = [shapely.get_coordinates(b)[:, :2]]
    x0, y0, x1, y1 = region.bounds
    n = (x1 - x0) / spacing * (y1 - y0) / spacing
    s = spacing if n <= 4e6 else spacing * np.sqrt(n / 4e6)  # at most ~4 million points
    gx, gy = np.meshgrid(np.arange(x0 + s / 2, x1, s), np.arange(y0 + s / 2, y1, s))
    gx, gy = gx.ravel(), gy.ravel()
    inside = shapely.contains_xy(region, gx, gy)
    pts.append(np.c_[gx[inside], gy[inside]])
    return float(np.min(ground.sample(np.concatenate(pts))))


def levelled(ground, regions: list, eps: float, spacing: float) -> tuple:
    """The ground with each flattened class's region level: (ground', {patch: level (m)}).

    regions: [(LandClass, shapely region)] as :func:`cityseam.landcover.class_regions` makes them;
    the classes with ``flatten`` are levelled at ``level[0]`` when given, else at
    :func:`lowest_ground` (``spacing``: the DEM's resolution, m). Points within ``eps`` (m) of a
    region (its boundary) take the level. Without a flattened class the ground itself is returned."""
    import shapely

    levels, out = [], {}
    for c, reg in regions:
        if not c.flatten or reg.is_empty:
            continue
        lv = float(c.level[0]) if c.level else lowest_ground(ground, reg, spacing)
        grown = reg.buffer(eps, join_style="mitre")
        shapely.prepare(grown)
        levels.append((grown, lv))
        out[c.patch] = lv
    if not levels:
        return ground, out
    base = type(ground)
    cls = type(f"Levelled{base.__name__}", (_Levelled, base), {})
    g = cls.__new__(cls)
    g.__dict__.update(ground.__dict__)
    g._levels = levels
    return g, out
