"""Easing the ground into a flat ring at the domain edge, so that inflow and outflow boundaries are flat."""
from __future__ import annotations

import numpy as np

from .sizing import DomainSpec


class EasedGround:
    """A ground whose heights blend into a flat ring at the domain edge.

    Within ``flat_margin`` of the edge the height is ``z_flat`` (the mean ground height along the
    inner edge of the blend zone); over the next ``flat_margin`` it blends smoothly (C1) into the
    original ground. ``sample(xy (n,2)) -> z (n,)``.

    ``ground`` may be a DEM smaller than the domain ([terrain] outside = "extend": beyond its cells
    it continues with its nearest edge value): ``z_flat`` is then sampled from that extended
    ground, and as the ground is continuous and the blend weight is C1 in the distance to the edge,
    the DEM, its extension, the blend zone and the flat ring meet without a step.
    """

    def __init__(self, ground, spec: DomainSpec):
        from shapely import Polygon

        self.ground = ground
        self.margin = float(spec.flat_margin)
        self.ring = Polygon(spec.boundary).exterior
        inner = Polygon(spec.boundary).buffer(-2 * self.margin, join_style="mitre")
        probe = np.asarray(inner.exterior.segmentize(max(self.margin, 1.0) / 2).coords)[:-1]
        self.z_flat = float(np.mean(ground.sample(probe))) if len(probe) else float(ground.sample(spec.boundary).mean())
        spec.z_flat = self.z_flat

    def sample(self, xy: np.ndarray) -> np.ndarray:
        import shapely

        xy = np.asarray(xy, float).reshape(-1, 2)
        z = np.asarray(self.ground.sample(xy), float)
        if self.margin <= 0:
            return z
        d = shapely.distance(self.ring, shapely.points(xy))
        t = np.clip((d - self.margin) / self.margin, 0.0, 1.0)
        wgt = t * t * (3 - 2 * t)
        return self.z_flat + wgt * (z - self.z_flat)


def ease_ground(ground, spec: DomainSpec) -> EasedGround:
    """Wrap ``ground`` (anything with ``sample(xy (n,2)) -> z (n,)``) with the flat edge ring of ``spec``."""
    return EasedGround(ground, spec)
