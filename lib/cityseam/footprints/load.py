"""Footprint validation and repair, with an account of every input feature.

:func:`load_footprints` reads the source (:mod:`cityseam.ingest.vector`), shifts it into the local frame,
snaps it to the project grid and turns each input feature into zero or more valid
:class:`~cityseam.core.model.Footprint` polygons. Every input feature ends with exactly one status:

* ``used``      - taken as it is (a ``used`` feature may carry an informational reason, e.g. an
  OSM building outline ``represented by its building:part features``);
* ``repaired``  - taken after changes; the reasons say what was changed;
* ``rejected``  - not taken; the reasons say why (repairs tried before are listed too).

Reasons are short stable strings, optionally followed by ``": detail"`` (or, for
``duplicate of``, the other feature's id). :data:`REASONS` is the vocabulary;
:func:`reason_code` maps a reason to its vocabulary entry, which the report counts.

Rules, in the order they are applied:

0. A shapefile record flagged deleted in its .dbf is rejected (``deleted in the .dbf``) and
   nothing else is checked; its shape goes to rejected.geojson.
1. Geometry type. Polygons and multipolygons are taken; a closed line (polyline whose ends meet)
   is read as a polygon (repaired); an open line is rejected (``open polychain bounds no area``);
   points, null and empty geometries are rejected; the polygons of a geometry collection are
   taken and its other members dropped (repaired).
2. Coordinates must be finite (a failed reprojection gives non-finite ones); a feature with a
   NaN/infinite source coordinate goes to rejected.geojson without geometry (JSON has no NaN).
3. Each ring, after the local shift and snapping to ``tol.precision``: an unclosed ring is
   closed; repeated vertices are removed; edges shorter than ``tol.min_edge`` are collapsed;
   spikes (interior angle below ``tol.spike_angle_deg``) are removed; rings left with fewer than
   3 vertices are degenerate (a degenerate outer ring drops its polygon, a degenerate hole is
   removed). Rings are oriented CCW (outer) / CW (holes); a file that broke its format's own
   convention (shapefile, GeoJSON) gets ``ring orientation fixed`` from the reader.
4. Holes with area below ``tol.min_area`` are removed.
5. Invalid polygons (GEOS): holes outside their outer ring are removed; what is still invalid
   (self-intersections, holes crossing the outer ring, ...) is repaired with ``make_valid`` of the
   outer ring minus the holes, snapped again to the grid; the reason tells the GEOS diagnosis
   and how many polygons came out (a bow-tie gives 2 triangles = 2 parts).
6. Polygons (parts) with area below ``tol.min_area`` are dropped; a feature left with none is
   rejected (``area below min_area``).
7. Heights (top, metres above ground): ``height_field`` x ``height_scale``, else ``floors_field``
   x ``floor_height``, else ``default_height`` if > 0 (repaired: ``default height used``), else
   rejected (``no height``). A value that is missing, empty or 0 counts as unknown and falls
   through to the next source (Boston's ``stories`` = 0 means unknown); a non-numeric, negative or
   absurd (> ``tol.max_height``) value rejects the feature. Strings with units are understood
   (``"12 m"``, ``"40 ft"``, ``"12,5"``); a value with an explicit unit ignores ``height_scale``.
   Base: ``base_field`` x ``height_scale``, else ``base_floors_field`` x ``floor_height``, else 0;
   base >= top is rejected, and so is top - base below :func:`min_height` (``tol.min_edge``):
   ``height below min_height`` (e.g. a 0.4 mm height, or height_scale = 1e-9).
   With ``heights = "lidar"`` or ``"raster"`` a measured height (:mod:`cityseam.footprints.heights`)
   comes first (used: ``height from LiDAR``); a footprint it cannot measure falls back to the sources
   above (repaired: ``too few LiDAR points: height_field used``, and the like).
8. Clip (``[footprints] clip``, target CRS): a feature entirely outside is rejected
   (``outside clip``); one that straddles the box is clipped to it (repaired: ``clipped to clip
   box``), so the model ends exactly at the box. Then a feature every part of which is narrower
   than :func:`min_width` (5 ``tol.min_edge``: the diameter of the largest circle inside) is rejected
   (``narrower than min_width``): it could not appear in the surface.
9. OSM convention (Simple 3D Buildings): a ``building`` outline that contains ``building:part``
   features is not extruded itself; it is ``used`` with the reason ``represented by its
   building:part features`` and its id becomes the parts' ``building_id``. (When all its parts are
   rejected the outline is extruded itself, with the reason ``building:part features all
   rejected``.)
10. Exact duplicates (same snapped geometry, same base and top): the later one is rejected
    (``duplicate of <id>``).
11. Simplification (``simplify``, default 0.1 m; 0 turns it off): each ring is simplified by
    Douglas-Peucker within that distance, vertices whose edges come within 2 simplify + snap_gap of
    another part staying (repaired: ``outline simplified``, with the number of vertices dropped); see
    :mod:`cityseam.footprints.simplify`.
12. Hairline gaps (``snap_gap``, default 0.05 m; 0 turns it off): a vertex of a ground-standing
    part closer than that to another one it does not touch is moved onto it, a few grid steps in
    (onto its outline exactly, added to that outline too, when the mover is the taller one; and a
    taller part's vertex inside a lower one that close to its outline is moved out onto it; a
    taller part's tip along a wall it shares with a lower one, sharper than ``fill_wedge_angle``
    and narrower than that, is cut off) (repaired: ``snapped to a neighbour``, with the gap and the
    place); see :mod:`cityseam.footprints.gaps`.
13. Terrain wedges (``fill_wedge_angle``, default 10 deg; 0 turns it off): where ground-standing parts
    touch at a point, or a slot cuts into one, or two walls facing each other cross, and leave a wedge
    of terrain sharper than that angle, its tip is filled up to where it is ``fill_wedge_width`` wide
    with a new triangular part of the lower neighbour's feature (repaired: ``terrain wedge filled``,
    with the place); see :mod:`cityseam.footprints.wedges`. Before that, a wedge of a lower part's roof
    as sharp, outside a taller part's wall it overlaps (its edge leaving that wall at the angle and
    crossing back into it within ``fill_wedge_width``), is cut off: its outline goes onto the wall,
    whose outline gets the points too (repaired: ``roof wedge cut``, on both); after it, a lower part's
    tip as sharp along a taller part's wall is raised to the taller one's top, a new part of its feature
    (repaired: ``roof tip raised``, on both).
14. Pinching courtyards: a hole of the ground-standing parts' union that touches its outline (or another
    hole) at a point is bridged there, ``bridge_width`` wide (repaired: ``hole touching at a point
    bridged``), and one narrower than ``snap_gap`` is filled (repaired: ``narrow courtyard filled``), each
    with a new part of the lowest neighbour's feature; see :mod:`cityseam.footprints.courtyards`.
    ``bridge_width`` is no [footprints] key: the pipeline adds [buildings] bridge_width (0 = 0.5 x
    [terrain] near_edge; 0 with [buildings] non_manifold = "separate": no bridges) to the dict it
    passes; without it, 1 m.
"""
from __future__ import annotations

import json
import math
import re
from collections import Counter
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cityseam.core.geometry import vertex_angles_deg
from cityseam.core.model import (
    REJECTED,
    REPAIRED,
    USED,
    FeatureRecord,
    Footprint,
    Frame,
    RawFeature,
    no_progress,
)
from cityseam.core.tolerances import Tolerances
from cityseam.ingest.vector import (
    NOTE_COLLECTION,
    NOTE_CURVES,
    NOTE_DELETED,
    NOTE_ORIENTATION,
    ReadResult,
    read_features,
    signed_area,
)

from .courtyards import R_BRIDGED, R_NARROW_HOLE, fill_pinching_courtyards
from .gaps import R_SNAP, close_hairline_gaps
from .heights import HEIGHT_REASONS, measure_features
from .simplify import R_SIMPLIFIED, simplify_outlines
from .wedges import R_ROOF_TIP, R_ROOF_WEDGE, R_WEDGE, cut_roof_wedges, fill_terrain_wedges, raise_roof_tips

# ---------------------------------------------------------------------------------------------
# the reason vocabulary (code -> what it means); reasons are "<code>" or "<code>: <detail>"

R_CLOSED = "ring closed"
R_REPEATED = "repeated vertices removed"
R_SHORT = "short edges collapsed"
R_SPIKE = "spikes removed"
R_ORIENT = NOTE_ORIENTATION
R_CURVES = NOTE_CURVES
R_COLLECTION = NOTE_COLLECTION
R_POLYLINE = "closed polyline read as polygon"
R_OPEN_PART = "open polychain part dropped"
R_DEGEN_HOLE = "degenerate hole removed"
R_DEGEN_PART = "degenerate part removed"
R_SMALL_HOLE = "small hole removed"
R_SMALL_PART = "small part removed"
R_HOLE_OUTSIDE = "hole outside shell removed"
R_SELF_X = "self-intersection repaired"
R_INVALID = "invalid geometry repaired"
R_CLIPPED = "clipped to clip box"
R_DEFAULT_HEIGHT = "default height used"
R_PARTS = "represented by its building:part features"
R_PARTS_REJECTED = "building:part features all rejected"

X_DELETED = NOTE_DELETED
X_NULL = "null geometry"
X_EMPTY = "empty geometry"
X_NOT_POLYGON = "not a polygon"
X_OPEN = "open polychain bounds no area"
X_NONFINITE = "non-finite coordinates"
X_DEGENERATE = "degenerate polygon"
X_AREA = "area below min_area"
X_NO_HEIGHT = "no height"
X_HEIGHT_NAN = "height not numeric"
X_HEIGHT_NEG = "negative height"
X_HEIGHT_ABSURD = "absurd height"
X_BASE_NAN = "base not numeric"
X_BASE_NEG = "negative base"
X_BASE_TOP = "base at or above top"
X_LOW = "height below min_height"
X_NARROW = "narrower than min_width"
X_DUPLICATE = "duplicate of"
X_CLIP = "outside clip"

REASONS: dict[str, str] = {
    R_CLOSED: "a ring whose last vertex differs from its first was closed",
    R_REPEATED: "consecutive identical vertices (after snapping) were removed",
    R_SHORT: "edges shorter than min_edge were collapsed",
    R_SPIKE: "vertices with an interior angle below spike_angle_deg were removed",
    R_ORIENT: "rings broke the format's orientation convention and were re-oriented",
    R_CURVES: "curved segments were replaced by line segments",
    R_COLLECTION: "points/lines in a geometry collection were dropped, its polygons kept",
    R_POLYLINE: "a closed line was read as the outline of a polygon",
    R_OPEN_PART: "an open line among closed ones was dropped",
    R_DEGEN_HOLE: "a hole with fewer than 3 distinct vertices was removed",
    R_DEGEN_PART: "a polygon with fewer than 3 distinct vertices was removed from a multipolygon",
    R_SMALL_HOLE: "a hole smaller than min_area was removed",
    R_SMALL_PART: "a polygon smaller than min_area was removed from a multipolygon",
    R_HOLE_OUTSIDE: "a hole lying outside its outer ring was removed",
    R_SELF_X: "a self-intersecting polygon was rebuilt with make_valid (detail: GEOS diagnosis, parts)",
    R_INVALID: "an otherwise invalid polygon was rebuilt with make_valid (detail: GEOS diagnosis, parts)",
    R_CLIPPED: "the polygon straddled the clip box and was cut to it",
    R_DEFAULT_HEIGHT: "no height attribute: default_height was used",
    R_PARTS: "an OSM building outline whose building:part features are extruded instead",
    R_PARTS_REJECTED: "an OSM building outline extruded itself because all of its parts were rejected",
    R_SIMPLIFIED: "outline vertices within simplify (m) of the outline without them were dropped (Douglas-Peucker; "
                  "vertices near other parts kept)",
    R_SNAP: "vertices within snap_gap of another ground-standing part it did not touch were moved onto it "
            "(a hairline gap closed)",
    R_WEDGE: "a terrain wedge sharper than fill_wedge_angle at a contact with another part (or in a slot) "
             "was filled at its tip with a new triangular part of this feature",
    R_ROOF_TIP: "a tip of a lower part's roof sharper than fill_wedge_angle along a taller part's wall was raised "
                "to the taller part's top (a new part of the taller feature)",
    R_ROOF_WEDGE: "a wedge of this part's roof sharper than fill_wedge_angle outside a taller part's wall was cut "
                  "off (or: the points of such a cut were added to the taller part's outline)",
    R_BRIDGED: "a courtyard (hole of the ground-standing parts' union) touching the outline or another courtyard at "
               "a point was filled bridge_width wide there with a new part of this feature",
    R_NARROW_HOLE: "a courtyard narrower than snap_gap was filled whole with a new part of this feature",
    X_DELETED: "the shapefile record is flagged deleted ('*') in the .dbf; its shape is not used",
    X_NULL: "the feature has no geometry",
    X_EMPTY: "the geometry is empty",
    X_NOT_POLYGON: "points or other non-areal geometry",
    X_OPEN: "an open line does not enclose an area",
    X_NONFINITE: "coordinates are NaN/infinite (e.g. outside the reprojection's domain)",
    X_DEGENERATE: "fewer than 3 distinct vertices remain after cleaning",
    X_AREA: "the polygon area is below min_area",
    X_NO_HEIGHT: "no height attribute, no floors and default_height = 0",
    X_HEIGHT_NAN: "the height or floors value is not a number",
    X_HEIGHT_NEG: "the height or floors value is negative",
    X_HEIGHT_ABSURD: "the height is above max_height",
    X_BASE_NAN: "the base (min height / min level) is not a number",
    X_BASE_NEG: "the base is negative",
    X_BASE_TOP: "the base is at or above the top",
    X_LOW: "top - base is below min_height (= min_edge): the walls would be shorter than an edge the repair keeps",
    X_NARROW: "every part is narrower than min_width (= 5 min_edge; no circle that wide fits inside): too thin "
              "to appear in the surface",
    X_DUPLICATE: "same geometry and heights as an earlier feature",
    X_CLIP: "entirely outside the clip box",
    **HEIGHT_REASONS,
}

_CODES_LONGEST_FIRST = sorted(REASONS, key=len, reverse=True)


def reason_code(reason: str) -> str:
    """The vocabulary entry of a reason string (the longest code it starts with), else the reason."""
    for code in _CODES_LONGEST_FIRST:
        if reason.startswith(code):
            return code
    return reason


# ---------------------------------------------------------------------------------------------
# results

@dataclass
class FootprintSet:
    """The validated footprints of one source and the account of every input feature.

    frame: target CRS + local origin. footprints: valid polygons in the local frame.
    records: one FeatureRecord per input feature, in source order.
    """

    frame: Frame
    footprints: list[Footprint]
    records: list[FeatureRecord]
    source: str
    source_crs: str
    source_crs_wkt: str = ""
    driver: str = ""
    warnings: list[str] = field(default_factory=list)
    absent_fields: list[str] = field(default_factory=list)

    def summary(self) -> dict:
        """The report.json ``footprints`` section.

        {"input", "used", "repaired", "rejected", "by_reason": {code: features}, "features":
        [{source, id, status, reasons}], "polygons", "buildings", "area_m2", "source",
        "source_crs", "frame"}.
        """
        status = Counter(r.status for r in self.records)
        by_reason: Counter = Counter()
        for r in self.records:
            by_reason.update({reason_code(x) for x in r.reasons})
        out = {
            "input": len(self.records),
            "used": status.get(USED, 0),
            "repaired": status.get(REPAIRED, 0),
            "rejected": status.get(REJECTED, 0),
            "by_reason": dict(sorted(by_reason.items(), key=lambda kv: (-kv[1], kv[0]))),
            "polygons": len(self.footprints),
            "buildings": len({f.building_id for f in self.footprints}),
            "area_m2": float(sum(_fp_area(f) for f in self.footprints)),
            "source": self.source,
            "source_crs": self.source_crs,
            "frame": self.frame.to_dict(),
            "features": [r.to_dict() for r in self.records],
        }
        if self.absent_fields:
            out["absent_fields"] = list(self.absent_fields)
        if self.warnings:
            out["warnings"] = sorted(set(self.warnings))
        return out


def _fp_area(f: Footprint) -> float:
    return abs(signed_area(f.shell)) - sum(abs(signed_area(h)) for h in f.holes)


# ---------------------------------------------------------------------------------------------
# heights

_NUMBER = re.compile(
    r"^\s*([+-]?(?:\d+(?:[.,]\d*)?|[.,]\d+)(?:[eE][+-]?\d+)?)\s*"
    r"(m|meters?|metres?|ft|feet|foot|'|)\s*"
    r"(?:([+-]?\d+(?:\.\d*)?)\s*(?:\"|in|inch|inches))?\s*$")


class _Bad(Exception):
    """A value that is present but not a number."""


def parse_length(value, scale: float) -> Optional[float]:
    """A length in metres from an attribute value, or None when missing/empty.

    Numbers are multiplied by ``scale``; strings may carry a unit ("12 m", "40 ft", "10'6\\"");
    with an explicit unit ``scale`` is ignored. A decimal comma is accepted. Raises _Bad for
    anything else (including NaN and infinities).
    """
    if value is None:
        return None
    if isinstance(value, bool):
        raise _Bad(value)
    if isinstance(value, int | float | np.integer | np.floating):
        v = float(value)
        if not math.isfinite(v):
            raise _Bad(value)
        return v * scale
    text = str(value).strip()
    if not text:
        return None
    m = _NUMBER.match(text)
    if not m:
        raise _Bad(value)
    v = float(m.group(1).replace(",", "."))
    unit = m.group(2)
    if m.group(3) is not None:  # feet and inches
        if unit != "'":
            raise _Bad(value)
        return (v * 12.0 + float(m.group(3))) * 0.0254
    if unit in ("ft", "feet", "foot", "'"):
        return v * 0.3048
    if unit:
        return v
    return v * scale


_TOP_REL, _BASE_REL = "top_absolute_field - ground_field", "base_absolute_field - ground_field"


def _with_relative_heights(attrs: dict, cfg: dict, reasons: list) -> dict:
    """attrs plus the heights above ground derived from absolute elevations (m a.s.l.).

    With ground_field set, top_absolute_field - ground_field becomes a height source after
    height_field and floors_field, base_absolute_field - ground_field one after base_field and
    base_floors_field (e.g. OSM-derived canopies that only carry absolute roof heights).
    """
    ground_key = cfg.get("ground_field")
    pairs = ((cfg.get("top_absolute_field"), _TOP_REL), (cfg.get("base_absolute_field"), _BASE_REL))
    if not ground_key or not any(k for k, _ in pairs):
        return attrs
    out = dict(attrs)
    scale = cfg.get("height_scale", 1.0)
    for key, rel in pairs:
        if not key or attrs.get(key) is None:
            continue
        try:
            value, ground = parse_length(attrs.get(key), scale), parse_length(attrs.get(ground_key), scale)
        except _Bad:
            reasons.append(f"{X_HEIGHT_NAN}: {key} = {attrs.get(key)!r}, {ground_key} = {attrs.get(ground_key)!r}")
            continue
        if value is not None and ground is not None:
            out[rel] = value - ground
    return out


def _heights(attrs: dict, cfg: dict, tol: Tolerances, rec: FeatureRecord,
             measured=None) -> Optional[tuple[float, float]]:
    """(base, top) in metres, or None after recording the rejection reasons on ``rec``.

    measured: a :class:`cityseam.footprints.heights.Measured` (heights = "lidar" / "raster"), whose
    height, when it has one, is the top; else its reason is recorded with the fallback source used.
    """
    top = None
    reasons = []
    unknown = []
    attrs = _with_relative_heights(attrs, cfg, reasons)
    sources = ((cfg.get("height_field"), cfg.get("height_scale", 1.0)),
               (cfg.get("floors_field"), cfg.get("floor_height", 3.0)),
               (_TOP_REL if cfg.get("top_absolute_field") else "", 1.0))
    used = "default_height"
    if measured is not None and measured.height is not None:
        top, sources = measured.height, ()
        rec.reasons.append(measured.reason)  # informational: the feature stays "used"
    for key, scale in sources:
        if not key:
            continue
        raw = attrs.get(key)
        try:
            v = parse_length(raw, scale)
        except _Bad:
            reasons.append(f"{X_HEIGHT_NAN}: {key} = {raw!r}")
            break
        if v is None or v == 0:
            unknown.append(f"{key} = {raw!r}" + (" (unknown)" if v == 0 else ""))
            continue
        if v < 0:
            reasons.append(f"{X_HEIGHT_NEG}: {key} = {raw!r}")
        elif v > tol.max_height:
            reasons.append(f"{X_HEIGHT_ABSURD}: {key} = {raw!r} gives {v:g} m > max_height {tol.max_height:g} m")
        else:
            top = v
            used = key if key == _TOP_REL else ("height_field " if key == cfg.get("height_field") else
                                               "floors_field ") + repr(key)
        break
    else:
        if top is not None:
            pass  # measured
        elif cfg.get("default_height", 0.0) > 0:
            top = float(cfg["default_height"])
            if top > tol.max_height:
                reasons.append(f"{X_HEIGHT_ABSURD}: default_height {top:g} m > max_height {tol.max_height:g} m")
                top = None
            else:
                rec.repair(f"{R_DEFAULT_HEIGHT}: {top:g} m" + (f" ({', '.join(unknown)})" if unknown else ""))
        else:
            what = ", ".join(unknown) if unknown else "no height_field or floors_field configured"
            reasons.append(f"{X_NO_HEIGHT}: {what} and default_height = 0")
    base = 0.0
    for key, scale in ((cfg.get("base_field"), cfg.get("height_scale", 1.0)),
                       (cfg.get("base_floors_field"), cfg.get("floor_height", 3.0)),
                       (_BASE_REL if cfg.get("base_absolute_field") else "", 1.0)):
        if not key:
            continue
        raw = attrs.get(key)
        try:
            v = parse_length(raw, scale)
        except _Bad:
            reasons.append(f"{X_BASE_NAN}: {key} = {raw!r}")
            break
        if v is None:
            continue
        if v < 0:
            reasons.append(f"{X_BASE_NEG}: {key} = {raw!r}")
        else:
            base = v
        break
    if top is not None and not reasons and base >= top:
        reasons.append(f"{X_BASE_TOP}: base {base:g} m, top {top:g} m")
    elif top is not None and not reasons and top - base < min_height(tol):
        reasons.append(f"{X_LOW}: top - base = {top - base:.3g} m < {min_height(tol):g} m")
    if measured is not None and measured.height is None:
        rec.repair(f"{measured.reason}; {used} used" if top is not None and not reasons else measured.reason)
    if reasons or top is None:
        for r in reasons:
            rec.reject(r)
        return None
    return base, top


def min_height(tol: Tolerances) -> float:
    """The least top - base (m) of a building: ``tol.min_edge``, the shortest edge the ring repair keeps.

    A lower building would have walls shorter than any footprint edge CitySeam keeps (at or below
    the grid: zero-height solids), so it could not appear in the surface.
    """
    return tol.min_edge


def min_width(tol: Tolerances) -> float:
    """The least width (m) of a building: 5 ``tol.min_edge`` (0.05 m for the default 1 mm grid).

    Width is the diameter of the largest circle inside a polygon part. A feature all of whose
    parts are narrower is rejected: such slivers vanish from the surface or fill it with tiny
    triangles. (A narrow part of a feature with a wider one is kept: it usually joins a neighbour.)
    """
    return 5.0 * tol.min_edge


def _reject_narrow(works: list[_Work], tol: Tolerances) -> None:
    """Reject the features every part of which is narrower than :func:`min_width`.

    A part is narrower when its inward buffer by min_width / 2 is empty (no circle of that
    diameter fits inside). Only parts with 2 area / perimeter below 2 min_width are buffered (a
    thin part has it about its width, a compact one about half its width).
    """
    import shapely

    limit = min_width(tol)
    live = [w for w in works if w.rec.status != REJECTED and w.polys]
    if not live:
        return
    polys = np.asarray([p for w in live for p in w.polys], dtype=object)
    owner = np.repeat(np.arange(len(live)), [len(w.polys) for w in live])
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = 2.0 * shapely.area(polys) / shapely.length(polys)
    narrow = np.zeros(len(polys), bool)
    cand = np.flatnonzero(ratio < 2.0 * limit)
    if len(cand):
        narrow[cand] = shapely.is_empty(shapely.buffer(polys[cand], -limit / 2.0, quad_segs=2))
    wide = np.bincount(owner, weights=~narrow, minlength=len(live))
    for w, n in zip(live, wide):
        if n == 0:
            w.rec.reject(f"{X_NARROW}: no circle of {limit:g} m diameter fits inside")
            w.polys = []


# ---------------------------------------------------------------------------------------------
# rings

def clean_ring(ring: np.ndarray, tol: Tolerances, notes: set) -> Optional[np.ndarray]:
    """Clean one ring (n,2), already shifted and snapped: returns an open ring (k,2), k >= 3, or None.

    Adds to ``notes`` what was done: ring closed, repeated vertices removed, short edges
    collapsed (< tol.min_edge), spikes removed (< tol.spike_angle_deg).
    """
    r = ring
    if len(r) >= 2 and np.array_equal(r[0], r[-1]):
        r = r[:-1]
    elif len(r) >= 3:
        notes.add(R_CLOSED)
    for _ in range(4 * len(r) + 4):
        n = len(r)
        if n < 3:
            return None
        keep = np.any(r != np.roll(r, -1, axis=0), axis=1)
        if not keep.all():
            r = r[keep]
            notes.add(R_REPEATED)
            continue
        e = np.linalg.norm(np.roll(r, -1, axis=0) - r, axis=1)
        if (e < tol.min_edge).any():
            r = _collapse_short(r, tol.min_edge)
            notes.add(R_SHORT)
            continue
        spikes = vertex_angles_deg(r) < tol.spike_angle_deg
        if spikes.any():
            # remove non-adjacent spikes at once; adjacent ones on the next pass
            first = spikes & ~np.roll(spikes, 1)
            if not first.any():
                first = np.zeros(n, bool)
                first[np.flatnonzero(spikes)[0]] = True
            r = r[~first]
            notes.add(R_SPIKE)
            continue
        return r
    return r if len(r) >= 3 else None


def _collapse_short(r: np.ndarray, min_edge: float) -> np.ndarray:
    """Drop vertices closer than ``min_edge`` to the previous kept vertex (open ring (n,2))."""
    kept = [0]
    for i in range(1, len(r)):
        if math.dist(r[i], r[kept[-1]]) >= min_edge:
            kept.append(i)
    while len(kept) > 1 and math.dist(r[kept[-1]], r[kept[0]]) < min_edge:
        kept.pop()
    return r[kept]


def _oriented(r: np.ndarray, ccw: bool) -> np.ndarray:
    return r if (signed_area(r) > 0) == ccw else r[::-1].copy()


# ---------------------------------------------------------------------------------------------
# polygons

def _polygonal(geom) -> list:
    """The polygons (shapely) contained in a geometry; lower-dimensional pieces are ignored."""
    import shapely

    if geom is None or geom.is_empty:
        return []
    t = geom.geom_type
    if t == "Polygon":
        return [geom]
    if t in ("MultiPolygon", "GeometryCollection"):
        out = []
        for g in shapely.get_parts(geom):
            out.extend(_polygonal(g))
        return out
    return []


_GEOS_XY = re.compile(r"\[([-+0-9.eE]+) ([-+0-9.eE]+)\]")


def _repair_polygon(shell: np.ndarray, holes: list[np.ndarray], tol: Tolerances, notes: set,
                    origin=(0.0, 0.0)):
    """Valid polygons (shapely, local frame, snapped) from one invalid outer ring + holes.

    The GEOS diagnosis in the reason gives its location in the target CRS (local + origin).
    """
    import shapely

    poly = shapely.Polygon(shell, holes)
    diagnosis = shapely.is_valid_reason(poly)
    outer = shapely.Polygon(shell)
    outer_valid = outer.is_valid
    s = shapely.union_all(_polygonal(shapely.make_valid(outer))) if not outer_valid else outer
    kept, kept_rings = [], []
    for h in holes:
        hp = shapely.Polygon(h)
        hv = hp if hp.is_valid else shapely.union_all(_polygonal(shapely.make_valid(hp)))
        if s.intersection(hv).area < tol.min_area:
            notes.add(R_HOLE_OUTSIDE)
            continue
        kept.append(hv)
        kept_rings.append(h)
    if len(kept) < len(holes):
        candidate = shapely.Polygon(shell, kept_rings)
        if candidate.is_valid:
            return [candidate]
        diagnosis = shapely.is_valid_reason(candidate)
    result = s.difference(shapely.union_all(kept)) if kept else s
    result = shapely.set_precision(result, tol.precision)
    parts = [p for p in _polygonal(result) if p.area > 0]
    code = R_SELF_X if "elf-intersection" in diagnosis else R_INVALID
    diagnosis = _GEOS_XY.sub(lambda m: f"[{float(m.group(1)) + origin[0]:.3f} {float(m.group(2)) + origin[1]:.3f}]",
                             diagnosis)
    notes.add(f"{code}: {diagnosis} -> {len(parts)} polygon{'s' if len(parts) != 1 else ''}")
    return parts


def polygon_rings(polys, tol: Optional[Tolerances] = None) -> list[tuple[np.ndarray, list[np.ndarray]]]:
    """(shell (n,2) open CCW, [holes (k,2) open CW]) of each shapely polygon (vectorized).

    With ``tol`` the coordinates are snapped to its grid.
    """
    import shapely

    polys = np.asarray(polys, dtype=object)
    if len(polys) == 0:
        return []
    ext = shapely.get_exterior_ring(polys)
    xy, idx = shapely.get_coordinates(ext, return_index=True)
    if tol is not None:
        xy = tol.snap(xy)
    cuts = np.flatnonzero(np.diff(idx)) + 1
    shells = np.split(xy, cuts)
    ccw = shapely.is_ccw(ext)
    nint = shapely.get_num_interior_rings(polys)
    out = []
    for j, sh in enumerate(shells):
        sh = sh[:-1]
        if not ccw[j]:
            sh = sh[::-1].copy()
        holes = []
        for i in range(int(nint[j])):
            ring = shapely.get_interior_ring(polys[j], i)
            h = shapely.get_coordinates(ring)[:-1]
            if tol is not None:
                h = tol.snap(h)
            holes.append(h[::-1].copy() if shapely.is_ccw(ring) else h)
        out.append((sh, holes))
    return out


@dataclass
class _Work:
    """One feature during validation."""

    raw: RawFeature
    rec: FeatureRecord
    polys: list = field(default_factory=list)  # shapely polygons, local frame
    base: float = 0.0
    top: float = 0.0
    building_id: str = ""
    represented: bool = False
    deleted: bool = False  # a shapefile record flagged deleted: rejected with X_DELETED and nothing else


def _polygon_rings(w: _Work) -> Optional[list[list[np.ndarray]]]:
    """The polygon ring lists of a raw feature after the geometry-type rules, or None (rejected)."""
    raw, rec = w.raw, w.rec
    gt = raw.geom_type
    if w.deleted:
        return None
    if gt == "None":
        rec.reject(X_NULL)
        return None
    if gt == "Empty" or (not raw.rings and gt in ("Polygon", "MultiPolygon", "LineString", "MultiLineString")):
        rec.reject(X_EMPTY)
        return None
    rings_in = raw.rings
    if gt in ("LineString", "MultiLineString"):
        closed = [p for p in rings_in if len(p[0]) >= 4 and np.array_equal(p[0][0], p[0][-1])]
        if not closed:
            rec.reject(X_OPEN)
            return None
        if len(closed) < len(rings_in):
            rec.repair(R_OPEN_PART)
        rec.repair(R_POLYLINE)
        return closed
    if gt not in ("Polygon", "MultiPolygon"):
        rec.reject(f"{X_NOT_POLYGON}: {gt}")
        return None
    return rings_in


def _ring_flags(coords: np.ndarray, starts: np.ndarray, lens: np.ndarray, tol: Tolerances):
    """Vectorized ring checks over all rings at once.

    coords (N,2) all ring vertices (shifted, snapped) with rings at ``starts`` of ``lens`` (each
    >= 4). Returns (clean (R,) bool: closed, no repeated vertex, no short edge, no spike;
    signed area (R,) of the open ring).
    """
    first = coords[starts]
    last = coords[starts + lens - 1]
    closed = np.all(first == last, axis=1)
    m = lens - closed  # open ring lengths
    offs = np.zeros(len(m), dtype=np.int64)
    offs[1:] = np.cumsum(m)[:-1]
    total = int(m.sum())
    ring_of = np.repeat(np.arange(len(m)), m)
    local = np.arange(total) - offs[ring_of]
    idx = starts[ring_of] + local
    p = coords[idx]
    nxt = np.where(local + 1 < m[ring_of], np.arange(total) + 1, offs[ring_of])
    prv = np.where(local > 0, np.arange(total) - 1, offs[ring_of] + m[ring_of] - 1)
    e = p[nxt] - p
    el = np.hypot(e[:, 0], e[:, 1])
    u = p[prv] - p
    ul = np.hypot(u[:, 0], u[:, 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.einsum("ij,ij->i", u, e) / (ul * el)
    ang = np.degrees(np.arccos(np.clip(np.nan_to_num(c, nan=1.0), -1.0, 1.0)))
    bad = (el < tol.min_edge) | (ang < tol.spike_angle_deg)
    bad_ring = np.add.reduceat(bad.astype(np.int64), offs) > 0 if total else np.zeros(len(m), bool)
    cross = p[:, 0] * p[nxt, 1] - p[nxt, 0] * p[:, 1]
    area = 0.5 * np.add.reduceat(cross, offs) if total else np.zeros(len(m))
    return closed & ~bad_ring & (m >= 3), area


def _geometries(works: list[_Work], origin: np.ndarray, tol: Tolerances) -> None:
    """Fill each work's ``polys`` with valid shapely polygons (local frame), or reject its record."""
    import shapely

    # A: geometry types; collect the rings
    arrays: list[np.ndarray] = []
    meta: list[tuple[int, int, int]] = []  # (work, part, ring)
    for wi, w in enumerate(works):
        rings_in = _polygon_rings(w)
        if rings_in is None:
            continue
        for pi, rings in enumerate(rings_in):
            for ri, r in enumerate(rings):
                arrays.append(r)
                meta.append((wi, pi, ri))
    if not arrays:
        return
    # B: shift + snap all at once, vectorized checks
    lens = np.fromiter((len(a) for a in arrays), dtype=np.int64, count=len(arrays))
    starts = np.zeros(len(lens), dtype=np.int64)
    starts[1:] = np.cumsum(lens)[:-1]
    coords = tol.snap(np.concatenate(arrays) - origin)
    finite = np.isfinite(coords).all(axis=1)
    if not finite.all():  # reject the features with a non-finite vertex, drop their rings
        bad_ring = np.bincount(np.repeat(np.arange(len(lens)), lens)[~finite], minlength=len(lens)) > 0
        bad_works = {meta[k][0] for k in np.flatnonzero(bad_ring)}
        for wi in sorted(bad_works):
            works[wi].rec.reject(X_NONFINITE)
        keep = [k for k, m in enumerate(meta) if m[0] not in bad_works]
        if not keep:
            return
        arrays = [arrays[k] for k in keep]
        meta = [meta[k] for k in keep]
        lens = lens[keep]
        starts = np.zeros(len(lens), dtype=np.int64)
        starts[1:] = np.cumsum(lens)[:-1]
        coords = tol.snap(np.concatenate(arrays) - origin)
    big = lens >= 4
    clean = np.zeros(len(lens), bool)
    area = np.zeros(len(lens))
    if big.any():
        c, a = _ring_flags(coords, starts[big], lens[big], tol)
        clean[big], area[big] = c, a
    # C: clean the flagged rings one by one; orient
    notes: dict[int, set] = {}
    parts: dict[tuple[int, int], list] = {}  # (work, part) -> [shell or None, holes...]
    for k, (wi, pi, ri) in enumerate(meta):
        s, n = starts[k], lens[k]
        if clean[k]:
            r, a = coords[s:s + n - 1], area[k]
        else:
            r = clean_ring(coords[s:s + n], tol, notes.setdefault(wi, set()))
            a = signed_area(r) if r is not None else 0.0
        entry = parts.setdefault((wi, pi), [])
        if ri == 0:
            if r is None:
                entry.append(None)
                continue
            entry.append(r if a > 0 else r[::-1])
        elif entry and entry[0] is not None:
            if r is None:
                notes.setdefault(wi, set()).add(R_DEGEN_HOLE)
            elif abs(a) < tol.min_area:
                notes.setdefault(wi, set()).add(R_SMALL_HOLE)
            else:
                entry.append(r if a < 0 else r[::-1])
    # D: build all polygons at once and test validity
    keys, ring_list, ring_poly = [], [], []
    degenerate: dict[int, int] = {}
    for (wi, pi), entry in parts.items():
        if not entry or entry[0] is None:
            degenerate[wi] = degenerate.get(wi, 0) + 1
            continue
        for r in entry:
            ring_list.append(r)
            ring_poly.append(len(keys))
        keys.append((wi, pi))
    polys = np.empty(0, dtype=object)
    if keys:
        closed_rings = [np.concatenate([r, r[:1]]) for r in ring_list]
        rlen = np.fromiter((len(r) for r in closed_rings), dtype=np.int64, count=len(closed_rings))
        lr = shapely.linearrings(np.concatenate(closed_rings), indices=np.repeat(np.arange(len(rlen)), rlen))
        polys = shapely.polygons(lr, indices=np.asarray(ring_poly))
    valid = shapely.is_valid(polys)
    out: dict[int, list] = {}
    ring_at = np.zeros(len(keys) + 1, dtype=np.int64)
    if keys:
        ring_at[1:] = np.cumsum(np.bincount(np.asarray(ring_poly), minlength=len(keys)))
    for j, (wi, _pi) in enumerate(keys):
        if valid[j]:
            out.setdefault(wi, []).append(polys[j])
        else:
            shell, holes = ring_list[ring_at[j]], ring_list[ring_at[j] + 1:ring_at[j + 1]]
            out.setdefault(wi, []).extend(_repair_polygon(shell, holes, tol, notes.setdefault(wi, set()), origin))
    # E: areas, reasons
    touched = set(notes) | set(out) | set(degenerate)
    for wi in sorted(touched):
        w = works[wi]
        rec = w.rec
        got = out.get(wi, [])
        if degenerate.get(wi) and got:
            notes.setdefault(wi, set()).add(R_DEGEN_PART)
        for n in sorted(notes.get(wi, ())):
            rec.repair(n)
        if not got:
            if degenerate.get(wi):
                read = max((len(p[0]) for p in w.raw.rings if p), default=0)
                rec.reject(f"{X_DEGENERATE}: fewer than 3 distinct vertices ({read} read)")
            else:
                rec.reject(f"{X_AREA}: 0 m2 < {tol.min_area:g} m2")
            continue
        areas = shapely.area(np.asarray(got, dtype=object))
        keep = areas >= tol.min_area
        if not keep.any():
            rec.reject(f"{X_AREA}: {areas.sum():.4g} m2 < {tol.min_area:g} m2")
            continue
        if not keep.all():
            rec.repair(f"{R_SMALL_PART}: {int((~keep).sum())}")
        w.polys = [g for g, ok in zip(got, keep) if ok]


def _clip(works: list[_Work], box_local, tol: Tolerances) -> None:
    import shapely

    box = shapely.box(*box_local)
    for w in works:
        if w.rec.status == REJECTED:
            continue
        inside = shapely.within(np.asarray(w.polys, dtype=object), box)
        if inside.all():
            continue
        out = []
        for p, ok in zip(w.polys, inside):
            if ok:
                out.append(p)
            else:
                cut = shapely.set_precision(p.intersection(box), tol.precision)
                out.extend(q for q in _polygonal(cut) if q.area >= tol.min_area)
        if not out:
            w.rec.reject(X_CLIP)
            w.polys = []
        else:
            w.rec.repair(R_CLIPPED)
            w.polys = out


def _is_tag(v) -> bool:
    return v is not None and str(v).strip() not in ("", "no")


def _osm_parts(works: list[_Work], origin: np.ndarray, assign_ids: bool) -> None:
    """OSM convention: outlines containing building:part features are represented by them.

    A part belongs to the smallest non-rejected ``building`` outline containing a point on its
    surface (for rejected parts: the mean of their outer ring). With ``assign_ids`` the part's
    building_id becomes the outline's.
    """
    import shapely

    parts = [w for w in works if _is_tag(w.raw.attributes.get("building:part"))]
    if not parts:
        return
    outlines = [w for w in works if w.rec.status != REJECTED and w.polys
                and _is_tag(w.raw.attributes.get("building")) and not _is_tag(w.raw.attributes.get("building:part"))]
    if not outlines:
        return
    geoms = [shapely.union_all(w.polys) if len(w.polys) > 1 else w.polys[0] for w in outlines]
    areas = shapely.area(np.asarray(geoms, dtype=object))
    tree = shapely.STRtree(geoms)
    live = [False] * len(outlines)
    has_parts = [False] * len(outlines)
    for w in parts:
        if w.polys:
            pt = shapely.point_on_surface(max(w.polys, key=lambda p: p.area))
        elif w.raw.rings and w.raw.rings[0] and len(w.raw.rings[0][0]) and np.isfinite(w.raw.rings[0][0]).all():
            pt = shapely.Point(*(w.raw.rings[0][0].mean(axis=0) - origin))
        else:
            continue
        hits = tree.query(pt, predicate="within")
        if len(hits) == 0:
            continue
        k = int(hits[np.argmin(areas[hits])])
        if assign_ids:
            w.building_id = outlines[k].building_id
        has_parts[k] = True
        if w.rec.status != REJECTED:
            live[k] = True
    for k, w in enumerate(outlines):
        if live[k]:
            w.represented = True
            w.rec.reasons.append(R_PARTS)
        elif has_parts[k]:
            w.rec.reasons.append(R_PARTS_REJECTED)


def _duplicates(works: list[_Work]) -> None:
    """Reject the later of two features with the same snapped geometry, base and top."""
    import shapely

    live = [w for w in works if w.rec.status != REJECTED and not w.represented and w.polys]
    if not live:
        return
    geoms = np.asarray([w.polys[0] if len(w.polys) == 1 else shapely.multipolygons(w.polys) for w in live],
                       dtype=object)
    wkb = shapely.to_wkb(shapely.normalize(geoms))
    seen: dict[tuple, str] = {}
    for w, g in zip(live, wkb):
        key = (g, round(w.base, 6), round(w.top, 6))
        other = seen.get(key)
        if other is None:
            seen[key] = w.rec.fid
        else:
            w.rec.reject(f"{X_DUPLICATE} {other}")
            w.polys = []


def _jsonable_geometry(geom: Optional[dict]) -> Optional[dict]:
    """The geometry with lists for arrays, or None when it has a NaN or infinite coordinate.

    JSON (RFC 8259) has no NaN or Infinity, so such a feature goes to rejected.geojson without
    geometry; its reason (``non-finite coordinates``) says why.
    """
    if geom is None:
        return None
    finite = True

    def conv(c):
        nonlocal finite
        if isinstance(c, np.ndarray):
            finite = finite and bool(np.isfinite(c).all())
            return c.tolist()
        return [conv(x) for x in c]

    coordinates = conv(geom["coordinates"])
    return {"type": geom["type"], "coordinates": coordinates} if finite else None


# ---------------------------------------------------------------------------------------------
# the public entry points

def validate(rr: ReadResult, cfg_fp: dict, tol: Tolerances, progress=no_progress, lidar: Optional[dict] = None,
             raster: Optional[dict] = None) -> FootprintSet:
    """Validate and repair the raw features of a :class:`ReadResult` (see the module doc for the rules).

    lidar, raster: the ``[lidar]`` / ``[raster]`` sections, read when ``cfg_fp["heights"]`` asks for them.
    """
    origin = np.asarray(rr.frame.origin, dtype=float)
    mode = cfg_fp.get("heights", "field") or "field"
    measured = [None] * len(rr.raw)
    if mode != "field":
        progress("measuring heights", 0.0)
        measured = measure_features(rr.raw, mode, lidar, raster, rr.frame.crs_wkt, min_height(tol), tol.max_height)
    works: list[_Work] = []
    n = len(rr.raw)
    bid_field = cfg_fp.get("building_id_field") or ""
    for i, raw in enumerate(rr.raw):
        rec = FeatureRecord(source=rr.source, fid=raw.fid, attributes=raw.attributes)
        w = _Work(raw=raw, rec=rec)
        if NOTE_DELETED in rr.notes.get(raw.fid, ()):
            rec.reject(X_DELETED)
            w.deleted = True
            works.append(w)
            continue
        for note in rr.notes.get(raw.fid, []):
            rec.repair(note)
        bid = raw.attributes.get(bid_field) if bid_field else None
        w.building_id = str(bid).strip() if bid is not None and str(bid).strip() else raw.fid
        hb = _heights(raw.attributes, cfg_fp, tol, rec, measured[i])
        if hb is not None:
            w.base, w.top = hb
        works.append(w)
        if i % 5000 == 0:
            progress("validating footprints", 0.5 * i / max(n, 1))
    _geometries(works, origin, tol)
    for w in works:
        if w.rec.status == REJECTED:
            w.polys = []
    progress("validating footprints", 0.8)
    clip = cfg_fp.get("clip") or []
    if clip:
        _clip(works, (clip[0] - origin[0], clip[1] - origin[1], clip[2] - origin[0], clip[3] - origin[1]), tol)
    _reject_narrow(works, tol)
    _osm_parts(works, origin, assign_ids=not bid_field)
    _duplicates(works)
    footprints: list[Footprint] = []
    crs_member = {"type": "name", "properties": {"name": rr.source_crs if rr.source_crs.startswith("EPSG:")
                                                  else rr.source_crs_wkt}}
    taken = []
    for w in works:
        if w.rec.status == REJECTED:
            g = _jsonable_geometry(w.raw.geometry)
            if g is not None:
                g["crs"] = crs_member
            w.rec.geometry = g
        elif not w.represented:
            for k, p in enumerate(w.polys):
                taken.append((w, k, p))
    rings = polygon_rings([p for _, _, p in taken], tol)
    for (w, k, _), (shell, holes) in zip(taken, rings):
        footprints.append(Footprint(fid=w.rec.fid, building_id=w.building_id, shell=shell, holes=holes,
                                    base=float(w.base), top=float(w.top), part=k))
    records = {w.rec.fid: w.rec for w in works}
    snap = float(cfg_fp.get("snap_gap", 0.05) or 0.0)
    angle = float(cfg_fp.get("fill_wedge_angle", 10.0) or 0.0)
    simplify = float(cfg_fp.get("simplify", 0.1) or 0.0)
    if simplify > 0:
        footprints = simplify_outlines(footprints, records, simplify, 2.0 * simplify + snap + tol.precision, tol)
    if snap > 0:
        footprints = close_hairline_gaps(footprints, records, snap, tol, tip_angle=angle)
    if angle > 0:
        width = float(cfg_fp.get("fill_wedge_width", 0.5))
        footprints = cut_roof_wedges(footprints, records, angle, width, tol)
        footprints = fill_terrain_wedges(footprints, records, angle, width, tol)
        footprints = raise_roof_tips(footprints, records, angle, width, tol)
    footprints = fill_pinching_courtyards(footprints, records, float(cfg_fp.get("bridge_width", 1.0) or 0.0), snap, tol)
    progress("validating footprints", 1.0)
    return FootprintSet(frame=rr.frame, footprints=footprints, records=[w.rec for w in works], source=rr.source,
                        source_crs=rr.source_crs, source_crs_wkt=rr.source_crs_wkt, driver=rr.driver,
                        warnings=list(rr.warnings), absent_fields=list(rr.absent_fields))


def load_footprints(cfg_fp: dict, project: dict, tol: Tolerances, progress=no_progress, lidar: Optional[dict] = None,
                    raster: Optional[dict] = None) -> FootprintSet:
    """Read, validate and repair the configured footprints (``[footprints]`` and ``[project]`` dicts).

    lidar, raster: the ``[lidar]`` / ``[raster]`` sections for ``[footprints] heights = "lidar"`` / "raster".

    Returns a :class:`FootprintSet`: valid polygons in the local frame (shell CCW, holes CW, open,
    snapped to ``tol.precision``; base/top in metres above ground) and one record per input feature.
    Raises CitySeamError for unreadable sources, unknown fields or a missing CRS.
    """
    rr = read_features(cfg_fp, project, tol, progress)
    return validate(rr, cfg_fp, tol, progress, lidar=lidar, raster=raster)


def write_rejected_geojson(records: list[FeatureRecord], path: str) -> None:
    """Write the rejected features to ``path`` (GeoJSON FeatureCollection), atomically.

    Geometry is in the *source* CRS, named by a top-level GeoJSON-2008 ``crs`` member
    (``{"type": "name", "properties": {"name": "EPSG:nnnn" or WKT}}``), which GDAL and QGIS read;
    features without geometry have ``"geometry": null``. Properties: ``cityseam_id``,
    ``cityseam_status``, ``cityseam_reasons`` (the reasons joined by ``"; "``),
    ``cityseam_reason_codes`` (vocabulary codes, ``"; "``-joined), then the source attributes.
    """
    from cityseam.core.io_util import atomic_open

    feats = []
    crs = None
    for r in records:
        if r.status != REJECTED:
            continue
        geom = dict(r.geometry) if r.geometry else None
        if geom is not None:
            crs = crs or geom.pop("crs", None)
            geom.pop("crs", None)
        props = {"cityseam_id": r.fid, "cityseam_status": r.status, "cityseam_reasons": "; ".join(r.reasons),
                 "cityseam_reason_codes": "; ".join(dict.fromkeys(reason_code(x) for x in r.reasons))}
        for k, v in r.attributes.items():
            if k not in props:
                props[k] = None if isinstance(v, float) and not math.isfinite(v) else v
        feats.append({"type": "Feature", "properties": props, "geometry": geom})
    doc = {"type": "FeatureCollection", "name": "rejected"}
    if crs:
        doc["crs"] = crs
    doc["features"] = feats
    with atomic_open(path, "w", encoding="utf-8") as fh:
        json.dump(doc, fh, default=_json_default, allow_nan=False)


def _json_default(v):
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.floating):
        return float(v) if math.isfinite(v) else None
    if isinstance(v, bytes):
        return v.decode("utf-8", "replace")
    return str(v)
