"""Land cover: the [landcover] classes read from any OGR source and imprinted into the terrain.

:func:`read_landcover` reads each class's polygons (layer + OGR SQL attribute filter) into the
local frame; :func:`class_regions` turns them into disjoint regions of the terrain (clipped to the
terrain, the parts under buildings dropped, overlaps resolved by priority: the first class listed
wins, edges within [landcover] snap of a building outline or another class snapped onto it, parts
narrower than snap merged into their surroundings), every polygon accounted for;
:func:`cityseam.landcover.imprint.imprint` makes the regions' boundaries curves of the terrain mesh
and each region its own terrain domain (patch terrain_<name>; the rest stays the patch terrain).

Shapes: xy (n,2) float64, local frame (m).
"""
from __future__ import annotations

from .read import LandClass, LandCover, read_landcover
from .regions import class_regions

__all__ = ["LandCover", "LandClass", "class_regions", "read_landcover"]
