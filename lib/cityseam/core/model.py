"""Plain data passed between the pipeline stages.

read -> footprints -> union -> terrain -> stitch -> domain -> volume mesh -> export/report.
Every stage is a function of these objects; none of them holds FreeCAD or GUI state
except :attr:`Building.shape`, an optional OpenCASCADE solid made only by the OCC paths.

Conventions: coordinates are metres in the *local frame* (projected CRS shifted by
:attr:`Frame.origin`); arrays are float64 for coordinates and int64 for indices.
"""
from __future__ import annotations

import gc
from collections.abc import Callable
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import Any, Optional

import numpy as np

USED, REPAIRED, REJECTED = "used", "repaired", "rejected"


class CitySeamError(Exception):
    """Bad input or configuration. The message names the file, the feature and the problem."""


class Cancelled(Exception):
    """Raised by a stage when its cancel token was set."""


@dataclass
class Frame:
    """The projected CRS and the local origin shift (x_local = x_crs - origin[0])."""

    crs_wkt: str
    crs_name: str
    origin: tuple[float, float]
    epsg: Optional[int] = None

    def to_dict(self) -> dict:
        return {"crs": self.crs_name, "epsg": self.epsg, "origin": list(self.origin)}


@dataclass
class FeatureRecord:
    """What happened to one input feature (the run report's accounting line)."""

    source: str  # file path (as given in the config)
    fid: str  # source feature id (e.g. shapefile record number, OGR FID, OSM id)
    status: str = USED  # USED | REPAIRED | REJECTED
    reasons: list[str] = field(default_factory=list)  # repairs done, or why rejected
    geometry: Optional[dict] = None  # GeoJSON geometry in the source CRS (kept for rejected.geojson)
    attributes: dict = field(default_factory=dict)

    def repair(self, what: str) -> None:
        if self.status != REJECTED:
            self.status = REPAIRED
        self.reasons.append(what)

    def reject(self, why: str) -> None:
        self.status = REJECTED
        self.reasons.append(why)

    def to_dict(self) -> dict:
        return {"source": self.source, "id": self.fid, "status": self.status, "reasons": list(self.reasons)}


@dataclass
class RawFeature:
    """A feature as read, before validation: rings in the target CRS (not shifted yet)."""

    fid: str
    rings: list[list[np.ndarray]]  # polygons -> rings -> (n,2) arrays; may be anything (unclosed, bad)
    attributes: dict
    geom_type: str  # "Polygon", "MultiPolygon", "LineString", "Point", "None", ...
    geometry: Optional[dict] = None  # GeoJSON geometry in the source CRS, for the rejected file


@dataclass
class Footprint:
    """One valid polygon part: an outer ring with holes, extruded from base to top.

    shell: (n,2) counter-clockwise, open (first vertex not repeated), local frame, snapped.
    holes: list of (k,2) clockwise open rings, strictly inside the shell.
    base, top: metres above the ground reference (top > base >= 0).
    """

    fid: str
    building_id: str
    shell: np.ndarray
    holes: list[np.ndarray]
    base: float
    top: float
    part: int = 0  # index of the part within its source feature (multipolygons)

    @property
    def key(self) -> str:
        return f"{self.fid}" if self.part == 0 else f"{self.fid}#{self.part}"


@dataclass
class Polyhedron:
    """A closed polyhedron with planar polygonal faces (faces may have holes).

    vertices: (n,3) float64.
    faces: list of faces; a face is a list of loops (int64 arrays of vertex indices), the
           first the outer loop counter-clockwise seen from outside, the rest holes (clockwise).
    """

    vertices: np.ndarray
    faces: list[list[np.ndarray]]

    def triangles(self) -> np.ndarray:
        """(m,3) int64 outward triangles without zero-area ones (see cityseam.union.solids.polyhedron_triangles)."""
        from cityseam.union.solids import polyhedron_triangles

        return polyhedron_triangles(self)


@dataclass
class Cluster:
    """Footprints whose prisms overlap or touch: they are united together."""

    cid: str
    footprints: list[Footprint]


@dataclass
class Building:
    """The union of one cluster.

    polyhedra: the closed boundary shells (one per manifold piece); arrays, no FreeCAD.
    shape: an OpenCASCADE Part.Solid / Part.Compound when an OCC path made one (else None).
    bottom_outlines: ground outlines (outer CCW loops and CW holes) as (n,3) arrays at z = base 0.
    """

    bid: str
    members: list[str]  # Footprint.key of the members
    polyhedra: list[Polyhedron]
    volume: float
    area: float
    engine: str
    shape: Any = None
    bottom_outlines: list[np.ndarray] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)


@dataclass
class Surface:
    """A triangulated surface with a patch id per triangle.

    vertices (n,3) float64, faces (m,3) int64 outward oriented, patch (m,) int64 into patch_names.
    """

    vertices: np.ndarray
    faces: np.ndarray
    patch: np.ndarray
    patch_names: list[str]


Progress = Callable[[str, float], None]
"""progress(stage_message, fraction in [0, 1]); called by long stages."""


class CancelToken:
    """Set by the caller (GUI Cancel button); polled by long stages through :meth:`check`."""

    def __init__(self) -> None:
        self._cancelled = False

    def cancel(self) -> None:
        self._cancelled = True

    @property
    def cancelled(self) -> bool:
        return self._cancelled

    def check(self) -> None:
        if self._cancelled:
            raise Cancelled("cancelled by the user")


def no_progress(message: str, fraction: float) -> None:
    """The default progress callback: does nothing."""


def count_rate(done: int, total: int, elapsed: float, noun: str) -> str:
    """Progress text with the rate and the time left at that rate: "1,234/5,678 clusters, 410/s,
    about 11 s left" (elapsed: seconds since the count began; no rate before anything is done)."""
    text = f"{done:,}/{total:,} {noun}"
    if done <= 0 or elapsed <= 0:
        return text
    rate = done / elapsed
    left = max(total - done, 0) / rate
    when = f"{left:.0f} s" if left < 90 else f"{left / 60:.1f} min" if left < 5400 else f"{left / 3600:.1f} h"
    return f"{text}, {rate:,.0f}/s" + (f", about {when} left" if done < total else f" in {elapsed:.1f} s")


@contextmanager
def paused_gc():
    """Python's cyclic garbage collector paused, and restored as it was. For stages that make
    hundreds of thousands of lists, tuples and small objects and no reference cycles: each
    collection they trigger scans every live object, the caller's too, so with the collector on the
    time to make those objects grows with everything else alive (the walk and the surface stage use
    it; bench/README.md has the figures)."""
    was = gc.isenabled()
    gc.disable()
    try:
        yield
    finally:
        if was:
            gc.enable()
