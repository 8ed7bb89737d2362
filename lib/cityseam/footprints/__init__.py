"""Footprints: load, validate and repair the source's polygons (:mod:`.load`), every feature accounted
for; simplify outlines (:mod:`.simplify`), snap hairline gaps (:mod:`.gaps`) and fill sharp terrain
wedges (:mod:`.wedges`) so that the surface can be meshed with good triangles."""
from .load import FootprintSet, load_footprints, validate, write_rejected_geojson

__all__ = ["FootprintSet", "load_footprints", "validate", "write_rejected_geojson"]
