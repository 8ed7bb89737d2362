"""Building heights measured per footprint: from LiDAR points or from a DSM/DTM raster pair.

``[footprints] heights = "lidar"``: the roof is the ``[lidar] percentile`` (default 70, as 3DBAG's
LoD1.2) of the z of the roof points inside the footprint (``classes``, default [6] = ASPRS building;
``classes = []`` takes every point that is neither ground nor noise), the ground the median z of the
``ground_classes`` points (default [2, 9]: ground and water) in a ring :data:`GROUND_RING` around it;
height = roof - ground. ``heights = "raster"``: the same statistics with the DSM's cell centres as roof
points and the DTM's as ground points (``[raster] percentile``, ``min_cells``).

The ring: from 1 m outside the outline (points on walls, eaves and the footprint's own edge error stay
out) to 3 m (close enough that the ground of a sloping street is the one at the building's foot); when
it holds fewer than :data:`MIN_GROUND` ground points (courtyards, buildings wall to wall) it widens to
:data:`GROUND_RING_WIDE`. Points are found by a uniform grid index (:class:`GridIndex`, cells of
:data:`GRID_CELL`) and shapely's vectorised ``contains_xy`` on the candidates, so the cost is about
the points near footprints, not points x footprints.

A footprint without ``min_points`` roof points, without ground points in either ring, or whose
measured height is outside (min_height, max_height], is not measured: :func:`measure_features` says
why and :func:`cityseam.footprints.load.validate` falls back to the height attributes or
``default_height``, recording both. Reasons (codes in :data:`HEIGHT_REASONS`): ``height from LiDAR
(N points, P70)``, ``height from DSM/DTM (N cells, P70)``; fallbacks ``too few LiDAR points``, ``no
LiDAR ground points around``, ``implausible LiDAR height`` (and the DSM/DTM forms).

Units: metres; xy in the target CRS (not shifted); z in the points' vertical datum (only differences are
used, so the datum cancels).
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
import shapely

from cityseam.core.model import CitySeamError

GROUND_RING = (1.0, 3.0)
"""Inner and outer distance (m) from the outline of the ring whose ground points give the ground height."""
GROUND_RING_WIDE = (1.0, 10.0)
"""The ring used when :data:`GROUND_RING` holds fewer than :data:`MIN_GROUND` ground points."""
MIN_GROUND = 3
"""The fewest ground points (or DTM cells) whose median is taken as the ground."""
GRID_CELL = 10.0
"""Cell size (m) of the point index."""

R_LIDAR = "height from LiDAR"
R_RASTER = "height from DSM/DTM"
R_FEW_LIDAR = "too few LiDAR points"
R_FEW_RASTER = "too few DSM cells"
R_NO_GROUND_LIDAR = "no LiDAR ground points around"
R_NO_GROUND_RASTER = "no DTM cells around"
R_ODD_LIDAR = "implausible LiDAR height"
R_ODD_RASTER = "implausible DSM/DTM height"

HEIGHT_REASONS: dict[str, str] = {
    R_LIDAR: "the height is the roof points' percentile inside the footprint minus the median of the ground "
             "points around it (detail: points, percentile)",
    R_RASTER: "the height is the DSM's percentile inside the footprint minus the DTM's median around it "
              "(detail: cells, percentile)",
    R_FEW_LIDAR: "fewer than [lidar] min_points roof points inside the footprint: the height attributes or "
                 "default_height were used",
    R_FEW_RASTER: "fewer than [raster] min_cells DSM cell centres inside the footprint: the height attributes or "
                  "default_height were used",
    R_NO_GROUND_LIDAR: "no ground points within 10 m of the footprint: the height attributes or default_height "
                       "were used",
    R_NO_GROUND_RASTER: "no DTM cells within 10 m of the footprint: the height attributes or default_height were used",
    R_ODD_LIDAR: "the LiDAR height was not above min_height or above max_height: the height attributes or "
                 "default_height were used",
    R_ODD_RASTER: "the DSM/DTM height was not above min_height or above max_height: the height attributes or "
                  "default_height were used",
}


@dataclass
class Measured:
    """One footprint's measurement: ``height`` (m, roof - ground) or None, and the reason to record.

    roof, ground: the statistics (m, NaN when not found); n_roof, n_ground: the points they came from.
    """

    height: Optional[float]
    reason: str
    roof: float = math.nan
    ground: float = math.nan
    n_roof: int = 0
    n_ground: int = 0


class GridIndex:
    """A uniform grid over (n,2) points: the points in a box by binary search, one search per cell row."""

    def __init__(self, xy: np.ndarray, cell: float = GRID_CELL):
        self.xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        self.cell = float(cell)
        if len(self.xy) == 0:
            self.x0 = self.y0 = 0.0
            self.nx = self.ny = 1
            self.keys = np.zeros(0, dtype=np.int64)
            self.order = np.zeros(0, dtype=np.int64)
            return
        self.x0, self.y0 = self.xy.min(axis=0)
        ix = ((self.xy[:, 0] - self.x0) // self.cell).astype(np.int64)
        iy = ((self.xy[:, 1] - self.y0) // self.cell).astype(np.int64)
        self.nx, self.ny = int(ix.max()) + 1, int(iy.max()) + 1
        keys = iy * self.nx + ix
        self.order = np.argsort(keys, kind="stable")
        self.keys = keys[self.order]

    def in_box(self, xmin: float, ymin: float, xmax: float, ymax: float) -> np.ndarray:
        """Indices of the points in the cells the box touches (a superset of the points in the box)."""
        if len(self.keys) == 0:
            return self.order
        ix0 = int(max(0, (xmin - self.x0) // self.cell))
        ix1 = int(min(self.nx - 1, (xmax - self.x0) // self.cell))
        iy0 = int(max(0, (ymin - self.y0) // self.cell))
        iy1 = int(min(self.ny - 1, (ymax - self.y0) // self.cell))
        if ix0 > ix1 or iy0 > iy1:
            return self.order[:0]
        rows = np.arange(iy0, iy1 + 1, dtype=np.int64) * self.nx
        lo = np.searchsorted(self.keys, rows + ix0, side="left")
        hi = np.searchsorted(self.keys, rows + ix1, side="right")
        return np.concatenate([self.order[a:b] for a, b in zip(lo, hi)])

    def inside(self, geom) -> np.ndarray:
        """Indices of the points strictly inside the (prepared) shapely polygon ``geom``."""
        cand = self.in_box(*geom.bounds)
        if len(cand) == 0:
            return cand
        return cand[shapely.contains_xy(geom, self.xy[cand, 0], self.xy[cand, 1])]


def feature_geometry(rings: list) -> Optional[object]:
    """A valid shapely (multi)polygon from a RawFeature's rings (polygons -> rings -> (n,2)), or None.

    The rings are as read (maybe unclosed or self-intersecting): make_valid repairs them for measuring
    only; the footprint repair of :mod:`cityseam.footprints.load` is independent of this.
    """
    polys = []
    for poly in rings or []:
        rs = [np.asarray(r, dtype=float)[:, :2] for r in poly if len(r) >= 3]
        if not rs:
            continue
        try:
            p = shapely.Polygon(rs[0], rs[1:])
        except (ValueError, shapely.errors.GEOSException):
            continue
        polys.append(p)
    if not polys:
        return None
    g = shapely.make_valid(shapely.MultiPolygon(polys) if len(polys) > 1 else polys[0])
    g = shapely.union_all([p for p in shapely.get_parts(g) if isinstance(p, shapely.Polygon)]) \
        if g.geom_type == "GeometryCollection" else g
    if g is None or g.is_empty or g.area <= 0:
        return None
    return g


def measure(geoms: list, roof: np.ndarray, ground: np.ndarray, percentile: float, min_points: int,
            lo: float, hi: float, raster: bool = False) -> list[Measured]:
    """Measured heights of footprints ``geoms`` (shapely polygons or None) from roof and ground points.

    roof, ground: (n,3), (m,3) points (target CRS xy, z in m). percentile: 0-100 of the roof z
    (numpy's linear interpolation). min_points: the fewest roof points. lo, hi: a height must be
    > lo (min_height) and <= hi (max_height) to be used. raster: word the reasons for DSM/DTM cells.
    """
    roof_ix, ground_ix = GridIndex(roof[:, :2]), GridIndex(ground[:, :2])
    unit = "cells" if raster else "points"
    r_ok, r_few, r_nog, r_odd = ((R_RASTER, R_FEW_RASTER, R_NO_GROUND_RASTER, R_ODD_RASTER) if raster else
                                 (R_LIDAR, R_FEW_LIDAR, R_NO_GROUND_LIDAR, R_ODD_LIDAR))
    key = "[raster] min_cells" if raster else "[lidar] min_points"
    out = []
    for g in geoms:
        if g is None:
            out.append(Measured(None, f"{r_few}: no polygon to measure"))
            continue
        shapely.prepare(g)
        inside = roof_ix.inside(g)
        n = len(inside)
        if n < min_points:
            out.append(Measured(None, f"{r_few}: {n} {unit} inside (< {key} {min_points})", n_roof=n))
            continue
        z_roof = float(np.percentile(roof[inside, 2], percentile))
        z_ground, m, ring = math.nan, 0, GROUND_RING
        for ring in (GROUND_RING, GROUND_RING_WIDE):
            band = g.buffer(ring[1]).difference(g.buffer(ring[0]))
            shapely.prepare(band)
            near = ground_ix.inside(band)
            m = len(near)
            if m >= MIN_GROUND:
                z_ground = float(np.median(ground[near, 2]))
                break
        if not math.isfinite(z_ground):
            out.append(Measured(None, f"{r_nog}: {m} {unit} within {GROUND_RING_WIDE[1]:g} m", roof=z_roof,
                                n_roof=n, n_ground=m))
            continue
        h = z_roof - z_ground
        p = f"P{percentile:g}"
        if not (lo < h <= hi):
            out.append(Measured(None, f"{r_odd}: {p} roof {z_roof:.2f} m - ground {z_ground:.2f} m = {h:.2f} m",
                                roof=z_roof, ground=z_ground, n_roof=n, n_ground=m))
            continue
        wide = "" if ring == GROUND_RING else f", ground within {ring[1]:g} m"
        out.append(Measured(h, f"{r_ok}: {h:.2f} m ({n} {unit}, {p}{wide})", roof=z_roof, ground=z_ground,
                            n_roof=n, n_ground=m))
    return out


def _bbox(geoms: list, margin: float):
    bounds = np.array([g.bounds for g in geoms if g is not None])
    if len(bounds) == 0:
        return None
    return (bounds[:, 0].min() - margin, bounds[:, 1].min() - margin, bounds[:, 2].max() + margin,
            bounds[:, 3].max() + margin)


def measure_features(raw_features: list, mode: str, lidar: Optional[dict], raster: Optional[dict], target_wkt: str,
                     lo: float, hi: float) -> list[Measured]:
    """One :class:`Measured` per RawFeature (rings in the target CRS), for ``mode`` "lidar" or "raster".

    lidar: the ``[lidar]`` section (path list, crs, percentile, classes, ground_classes, min_points);
    raster: the ``[raster]`` section (dsm, dtm, crs, percentile, min_cells). target_wkt: the target CRS.
    lo, hi: min_height and max_height (m). CitySeamError when the section names no files.
    """
    from cityseam.ingest.pointcloud import read_las_points, read_raster_points

    geoms = [feature_geometry(f.rings) for f in raw_features]
    box = _bbox(geoms, GROUND_RING_WIDE[1] + GRID_CELL)
    if box is None:
        return [Measured(None, f"{R_FEW_RASTER if mode == 'raster' else R_FEW_LIDAR}: no polygon to measure")
                for _ in geoms]
    if mode == "lidar":
        cfg = lidar or {}
        if not cfg.get("path"):
            raise CitySeamError("[footprints] heights = \"lidar\" needs [lidar] path (LAS/LAZ files)")
        ground_classes = list(cfg.get("ground_classes", [2, 9]))
        classes = list(cfg.get("classes", [6]))
        keep = None if not classes else sorted(set(classes) | set(ground_classes))
        pts = read_las_points(cfg["path"], target_wkt, box, keep, crs=cfg.get("crs", ""))
        roof = pts.of_classes(classes) if classes else pts.not_of_classes(ground_classes)
        ground = pts.of_classes(ground_classes)
        return measure(geoms, roof, ground, float(cfg.get("percentile", 70.0)), int(cfg.get("min_points", 10)),
                       lo, hi)
    if mode == "raster":
        cfg = raster or {}
        if not cfg.get("dsm") or not cfg.get("dtm"):
            raise CitySeamError("[footprints] heights = \"raster\" needs [raster] dsm and dtm")
        dsm = read_raster_points(cfg["dsm"], target_wkt, box, crs=cfg.get("crs", ""), key="[raster] dsm")
        dtm = read_raster_points(cfg["dtm"], target_wkt, box, crs=cfg.get("crs", ""), key="[raster] dtm")
        return measure(geoms, dsm.xyz, dtm.xyz, float(cfg.get("percentile", 70.0)), int(cfg.get("min_cells", 10)),
                       lo, hi, raster=True)
    raise CitySeamError(f"[footprints] heights = {mode!r}: allowed values are 'field', 'lidar', 'raster'")
