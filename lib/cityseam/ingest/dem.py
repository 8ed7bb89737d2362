"""Ground elevation: a DEM raster read through GDAL, or flat ground.

:func:`load_ground` reads any GDAL raster (ESRI ARC Grid binary folders and ASCII ``.asc``,
GeoTIFF, EHdr, ...), picks a band, fills nodata cells by interpolation from their neighbours
(``gdal.FillNodata``, inverse-distance weighting; counted in the report, never left as spikes),
assigns or reads the CRS, warps to the project CRS when it differs, and clips to the extent the
terrain needs. The result is a :class:`Ground` sampled bilinearly in the local frame.

A DEM smaller than the terrain extent (``[terrain] outside = "extend"``, the default; "error" refuses
it): the grid holds only the DEM's cells under the extent, at the DEM's resolution (so never more
cells than a covering DEM would give), and beyond its outermost cells the ground continues with the
value of the nearest edge cell (:meth:`Ground.sample` clamps). Nearest-edge continuation was chosen
over a harmonic or diffusion fill because it needs no cells and no solve for the extended area
(which can be many times the DEM: COST 732 asks for a 15 H outlet), and because it has no cliffs
(the nearest point of the rectangular grid moves continuously with the sampled point, so the height
does too) and no overshoot (every extended height is a height of the edge). Its one kink, the slope
normal to the DEM edge dropping to zero there, is smoothed away by the domain's flat ring
(:class:`cityseam.domain.EasedGround`), whose height is sampled from this extended ground. The
report gives the fraction of the extent the DEM's valid cells cover ("covered_extent_fraction") and,
from :func:`building_coverage`, of the buildings' footprint area, with a warning naming the buildings
that stand on extended (or nodata-filled) ground.

Units: metres. Arrays: xy (n,2) local coordinates (projected CRS minus ``Frame.origin``).
"""
from __future__ import annotations

import logging
import math
import os
from dataclasses import dataclass, field

import numpy as np

from cityseam import native
from cityseam.core.model import CitySeamError, Frame
from cityseam.core.tolerances import Tolerances

log = logging.getLogger(__name__)

UNDECLARED_NODATA = 1e20
"""|z| >= this (m) is nodata whether or not the raster declares it: the float32 lowest
(-3.4028235e38, the usual nodata written without a NoData tag), 1e30 and the like. Such cells are
filled like declared nodata and counted in the ground report ("nodata_undeclared", a warning)."""

ELEVATION_RANGE = (-12_000.0, 9_000.0)
"""Plausible elevations on Earth (m): below the deepest ocean trench (-10,935 m) and above the
highest summit (8,849 m). Any other value (after nodata) is an error naming the cell: a wrong unit,
scale or an undeclared nodata value, which would otherwise reach the surface as a spike."""

MAX_CELLS = 100_000_000
"""The most DEM cells read into memory at once (800 MB as float64 (rows, cols) arrays, several of
which exist while filling and warping). A window, a warp or a text grid (read whole) of more cells
is refused before anything is allocated: such a grid comes from a wrong header or a terrain extent
far larger than meant, and a coarser DEM (``gdalwarp -tr``) is the way to a larger site."""

OUTSIDE = ("extend", "error")
"""[terrain] outside: what a DEM that does not cover the terrain extent gives: "extend" (the ground
continues from the DEM's edge values) or "error" (a CitySeamError naming the uncovered part)."""

MAX_WARNED_BUILDINGS = 20
"""The most building ids the warning about buildings on extended ground lists."""

MAX_TERRAIN_TRIANGLES = 50_000_000
"""The most terrain triangles a terrain extent may need at [terrain] max_edge (the fewest it can
have: equilateral triangles of that edge, 2.31 extent area / max_edge^2, however coarse the rest).
A larger extent (e.g. [terrain] margin = 1e9) is refused up front instead of failing for memory
after minutes."""

TEXT_GRIDS = ("AAIGrid", "GRASSASCIIGrid")
"""GDAL drivers of text grids. They are read whole (a short file is found wherever rows are
missing, and GDAL 3.6 spins when a window starts beyond the rows a short file holds) after a size
check: a text grid holds at least 2 bytes a cell (a digit and a separator)."""


@dataclass
class FlatGround:
    """Ground at one elevation (m) everywhere."""

    elevation: float
    report: dict = field(default_factory=dict)

    def sample(self, xy: np.ndarray) -> np.ndarray:
        """(n,2) local xy -> (n,) heights (m)."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        return np.full(len(xy), float(self.elevation))


@dataclass
class Ground:
    """A regular height grid in the local frame, sampled bilinearly between cell centres.

    z: (ny, nx) heights (m), row 0 at the south (smallest y); x0, y0: local coordinates of
    the centre of cell [0, 0]; dx, dy: cell sizes (m, > 0). Outside the outermost cell centres
    (the outer half cell, and beyond the grid: a DEM smaller than the terrain extent) the value of
    the nearest edge cell is used. valid: (ny, nx) bool, the cells the DEM measured (False where
    nodata was filled), or None when all are.
    """

    z: np.ndarray
    x0: float
    y0: float
    dx: float
    dy: float
    report: dict = field(default_factory=dict)
    valid: np.ndarray | None = field(default=None, repr=False, compare=False)

    def sample(self, xy: np.ndarray, engine: str = "auto") -> np.ndarray:
        """(n,2) local xy -> (n,) heights (m), bilinear. engine: "auto" (compiled for many points
        when cityseam.native is built), "native" or "numpy": the same bits."""
        xy = np.asarray(xy, dtype=float).reshape(-1, 2)
        if engine == "native" or (engine == "auto" and len(xy) > 2000 and native.available()):
            return native.bilinear(self.z, self.x0, self.y0, self.dx, self.dy, xy)
        ny, nx = self.z.shape
        fx = np.clip((xy[:, 0] - self.x0) / self.dx, 0.0, nx - 1.0)
        fy = np.clip((xy[:, 1] - self.y0) / self.dy, 0.0, ny - 1.0)
        i0 = np.minimum(np.floor(fx).astype(np.int64), max(nx - 2, 0))
        j0 = np.minimum(np.floor(fy).astype(np.int64), max(ny - 2, 0))
        tx = fx - i0
        ty = fy - j0
        sx, sy = 1 - tx, 1 - ty
        # the four cells around each point, as flat indices into z (take is faster than z[j, i])
        z = np.ascontiguousarray(self.z).ravel()
        k = j0 * nx + i0
        di, dj = (1 if nx > 1 else 0), (nx if ny > 1 else 0)
        return (sx * sy * z.take(k) + tx * sy * z.take(k + di)
                + sx * ty * z.take(k + dj) + tx * ty * z.take(k + dj + di))

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) of the raster cells (edges, not centres), local frame."""
        ny, nx = self.z.shape
        return (self.x0 - self.dx / 2, self.y0 - self.dy / 2,
                self.x0 + (nx - 0.5) * self.dx, self.y0 + (ny - 0.5) * self.dy)

    def covered_fraction(self, box: tuple[float, float, float, float]) -> float:
        """The fraction (0..1) of ``box`` = (xmin, ymin, xmax, ymax) (local, m) covered by valid cells:
        exact, from each cell's overlap with the box; 1.0 for a box of no area inside the grid."""
        ny, nx = self.z.shape
        xe = self.x0 - self.dx / 2 + self.dx * np.arange(nx + 1)
        ye = self.y0 - self.dy / 2 + self.dy * np.arange(ny + 1)
        fx = np.clip(np.minimum(xe[1:], box[2]) - np.maximum(xe[:-1], box[0]), 0.0, None)  # (nx,) m
        fy = np.clip(np.minimum(ye[1:], box[3]) - np.maximum(ye[:-1], box[1]), 0.0, None)  # (ny,) m
        area = (box[2] - box[0]) * (box[3] - box[1])
        if self.valid is None:
            covered = float(fy.sum() * fx.sum())
        else:  # in bands of rows: a float copy of a whole large mask would need 8 bytes a cell
            step = max(1, (1 << 22) // max(nx, 1))
            covered = float(sum(fy[r:r + step] @ (self.valid[r:r + step].astype(float) @ fx)
                                for r in range(0, ny, step)))
        if area <= 0:
            return 1.0 if covered > 0 or (fx.any() and fy.any()) else 0.0
        return min(covered / area, 1.0)

    def covered_region(self):
        """The ground the DEM measured, as a shapely (Multi)Polygon in the local frame: the union of
        the valid cells (the whole grid when all are). Computed once."""
        cached = getattr(self, "_covered", None)
        if cached is not None:
            return cached
        import shapely

        if self.valid is None or self.valid.all():
            region = shapely.box(*self.extent)
        elif not self.valid.any():
            region = shapely.Polygon()
        else:
            region = _polygonize(self.valid, self.extent[0], self.extent[3], self.dx, self.dy)
        self._covered = region
        return region


def flat_report(elevation: float) -> dict:
    return {"source": "flat", "crs": None, "resolution_m": None, "nodata_filled": 0, "nodata_undeclared": 0,
            "min": float(elevation), "max": float(elevation)}


def _srs_from(text: str, where: str):
    from osgeo import osr

    srs = osr.SpatialReference()
    srs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    if srs.SetFromUserInput(text) != 0:
        raise CitySeamError(f"{where}: cannot understand the CRS {text!r}")
    return srs


def _fmt_extent(e) -> str:
    return f"[{e[0]:.1f}, {e[1]:.1f}, {e[2]:.1f}, {e[3]:.1f}]"


def _fraction(f: float) -> float:
    """A covered fraction for the report: 10 significant digits (1 - 1e-15 from summed cell areas is 1)."""
    return float(f"{min(max(f, 0.0), 1.0):.10g}")


def _polygonize(valid: np.ndarray, west: float, north: float, dx: float, dy: float):
    """The union of the True cells of valid (ny, nx) bool, row 0 south, as a shapely geometry whose
    grid's west and north edges are at ``west``, ``north`` (m) with cells dx x dy (m)."""
    import shapely
    from osgeo import gdal, ogr

    ny, nx = valid.shape
    ds = gdal.GetDriverByName("MEM").Create("", nx, ny, 1, gdal.GDT_Byte)
    ds.SetGeoTransform((west, dx, 0.0, north, 0.0, -dy))
    band = ds.GetRasterBand(1)
    band.WriteArray(np.ascontiguousarray(valid[::-1]).astype(np.uint8))
    out = ogr.GetDriverByName("Memory").CreateDataSource("")
    layer = out.CreateLayer("covered", geom_type=ogr.wkbPolygon)
    layer.CreateField(ogr.FieldDefn("v", ogr.OFTInteger))
    gdal.Polygonize(band, band, layer, 0, [])  # the band as its own mask: only the valid cells
    parts = [shapely.from_wkb(bytes(f.GetGeometryRef().ExportToWkb())) for f in layer]
    return shapely.union_all(parts)


def building_coverage(ground, footprints, tol: Tolerances) -> dict:
    """The share of the buildings' footprint area that stands on ground the DEM measured.

    ground: what :func:`load_ground` returned (a :class:`FlatGround` gives {}: no DEM, nothing
    extended); footprints: the used core.model.Footprint (local frame). Returns the report keys
    "covered_buildings_fraction" (0..1, of the union of the footprints' area),
    "buildings_on_extended_ground" (how many buildings, by building_id, have more than
    precision x perimeter of their area on extended or nodata-filled ground) and
    "buildings_on_extended_ground_ids" (the first MAX_WARNED_BUILDINGS of them), and, when there are
    any, "warnings" (also logged) naming them.
    """
    if not isinstance(ground, Ground) or not footprints:
        return {}
    import shapely

    region = ground.covered_region()
    polys = [shapely.Polygon(fp.shell, fp.holes) for fp in footprints]
    every = shapely.union_all(polys)
    out = {"covered_buildings_fraction": 1.0, "buildings_on_extended_ground": 0,
           "buildings_on_extended_ground_ids": []}
    if region.contains(shapely.box(*every.bounds)):
        return out
    total = every.area
    out["covered_buildings_fraction"] = _fraction(every.intersection(region).area / total) if total > 0 else 1.0
    eps = max(tol.precision, 1e-9)
    by_building: dict[str, list] = {}
    for fp, poly in zip(footprints, polys):
        by_building.setdefault(fp.building_id or fp.fid, []).append(poly)
    off = []
    for bid, parts in by_building.items():
        shape = shapely.union_all(parts)
        if shape.difference(region).area > eps * shape.length:
            off.append(bid)
    out["buildings_on_extended_ground"] = len(off)
    out["buildings_on_extended_ground_ids"] = off[:MAX_WARNED_BUILDINGS]
    if off:
        src = ground.report.get("source", "the DEM")
        more = f" and {len(off) - MAX_WARNED_BUILDINGS} more" if len(off) > MAX_WARNED_BUILDINGS else ""
        msg = (f"{src}: {len(off)} building(s) stand partly or wholly where the DEM has no data, on ground "
               f"continued from its edge ({out['covered_buildings_fraction']:.1%} of the footprint area is "
               f"covered): {', '.join(off[:MAX_WARNED_BUILDINGS])}{more}; a DEM covering them gives their true "
               "ground")
        log.warning("%s", msg)
        out["warnings"] = [msg]
    return out


def load_ground(cfg_terrain: dict, frame: Frame, extent: tuple[float, float, float, float],
                tol: Tolerances):
    """The ground under ``extent`` = (xmin, ymin, xmax, ymax) in the local frame.

    cfg_terrain: the validated [terrain] section ("dem", "band", "crs", "flat_elevation", "outside";
    a missing "outside" is "extend"). Without a DEM: :class:`FlatGround` at flat_elevation. With
    outside = "extend", a DEM that covers only part of ``extent`` gives the ground continued from its
    edge values beyond it (see the module's docstring); with "error" it raises. Raises CitySeamError
    naming the file when it cannot be read, has no CRS (and none is configured), has no such band,
    does not overlap ``extent`` at all, or ("error") does not cover it (the message names the
    uncovered part in the project CRS), and (with or without a DEM) when the extent needs more than
    MAX_TERRAIN_TRIANGLES at [terrain] max_edge.
    """
    _check_extent_size(extent, cfg_terrain.get("max_edge"))
    outside = cfg_terrain.get("outside") or "extend"
    if outside not in OUTSIDE:
        raise CitySeamError(f"[terrain] outside = {outside!r}: must be one of {', '.join(OUTSIDE)}")
    extend = outside == "extend"
    path = cfg_terrain.get("dem") or ""
    if not path:
        elev = float(cfg_terrain.get("flat_elevation", 0.0))
        return FlatGround(elev, flat_report(elev))

    src, band_no, whole = _open_dem(path, cfg_terrain)
    src_srs = _dem_srs(path, src, cfg_terrain)
    dst_srs = _srs_from(frame.crs_wkt, "project CRS")
    same = bool(src_srs.IsSame(dst_srs))
    ox, oy = frame.origin
    need = (extent[0] + ox, extent[1] + oy, extent[2] + ox, extent[3] + oy)
    nodata = src.GetRasterBand(band_no).GetNoDataValue()
    if same:
        z, x0, y0, dx, dy, resolution, n_filled, n_undeclared, valid = _read_own_grid(
            path, src, band_no, nodata, need, (ox, oy), tol, whole, extend)
    else:
        z, x0, y0, dx, dy, resolution, n_filled, n_undeclared, valid = _read_warped(
            path, src, band_no, nodata, src_srs, dst_srs, need, (ox, oy), tol, extend)
    ground = Ground(z=z, x0=x0 - ox, y0=y0 - oy, dx=dx, dy=dy, valid=None if valid.all() else valid)
    covered = _fraction(ground.covered_fraction(extent))
    report = {
        "source": path,
        "crs": _crs_name(src_srs),
        "resolution_m": float(resolution),
        "nodata_filled": int(n_filled),
        "nodata_undeclared": int(n_undeclared),
        "min": float(np.min(z)),
        "max": float(np.max(z)),
        "warped": not same,
        "grid": [int(z.shape[1]), int(z.shape[0])],
        "outside": outside,
        "covered_extent_fraction": covered,
    }
    if n_undeclared:
        msg = (f"{path}: {n_undeclared} cell(s) with |z| >= {UNDECLARED_NODATA:g} m (nodata the raster does not "
               f"declare) filled from their neighbours like nodata")
        log.warning("%s", msg)
        report["warnings"] = [msg]
    if covered < 1.0:
        log.info("%s: the DEM's data covers %.1f%% of the terrain extent %s (local); the ground continues from "
                 "its edge values beyond it", path, 100 * covered, _fmt_extent(extent))
    ground.report = report
    return ground


def _check_extent_size(extent, max_edge) -> None:
    """CitySeamError naming the keys when the terrain extent (local, m) is not finite or needs more than
    MAX_TERRAIN_TRIANGLES triangles of edge max_edge (m; None: not checked)."""
    w, h = extent[2] - extent[0], extent[3] - extent[1]
    if not (math.isfinite(w) and math.isfinite(h)):
        raise CitySeamError(f"the terrain extent {_fmt_extent(extent)} is not finite")
    if not max_edge:
        return
    n = 2.31 * w * h / (max_edge * max_edge)
    if n > MAX_TERRAIN_TRIANGLES:
        raise CitySeamError(
            f"the terrain extent {w:.6g} x {h:.6g} m would need at least {n:.3g} triangles at [terrain] max_edge = "
            f"{max_edge:g} m, more than {MAX_TERRAIN_TRIANGLES:.3g}: raise max_edge or make the extent smaller "
            "([terrain] margin without a domain, the [domain] distances with one, or [footprints] clip)")


def _open_dem(path: str, cfg_terrain: dict):
    """(the opened GDAL dataset, the [terrain] band number, the whole band (rows, cols) float32 for a
    text grid, else None). CitySeamError naming the file when it cannot be opened, has no such band,
    a rotated geotransform, more than MAX_CELLS cells of text, or fewer rows or bytes than its header
    says (a text grid is read whole to find that)."""
    from osgeo import gdal

    gdal.UseExceptions()
    try:
        src = gdal.Open(path)
    except RuntimeError as exc:
        raise CitySeamError(f"{path}: cannot read the DEM raster: {exc}") from None
    if src is None:
        raise CitySeamError(f"{path}: cannot read the DEM raster")
    band_no = int(cfg_terrain.get("band", 1))
    if band_no < 1 or band_no > src.RasterCount:
        raise CitySeamError(f"{path}: [terrain] band = {band_no} but the raster has {src.RasterCount} band(s)")
    gt = src.GetGeoTransform()
    if gt[2] != 0 or gt[4] != 0:
        raise CitySeamError(f"{path}: the DEM's geotransform is rotated (terms {gt[2]:g}, {gt[4]:g}); only north-up "
                            f"grids are read: resample it first, e.g. `gdalwarp {path} north_up.tif`")
    if gt[1] == 0 or gt[5] == 0:
        raise CitySeamError(f"{path}: the DEM's cell size is 0 (geotransform {tuple(gt)})")
    cols, rows = src.RasterXSize, src.RasterYSize
    whole = None
    if src.GetDriver().ShortName in TEXT_GRIDS:
        cells = cols * rows
        size = os.path.getsize(path) if os.path.isfile(path) else None
        if size is not None and size < 2 * cells:
            raise CitySeamError(f"{path}: the header says {cols} x {rows} = {cells} cells but the file has only "
                                f"{size} bytes (a text grid needs at least 2 a cell): cut short, or a wrong header")
        whole = _read_band(path, src.GetRasterBand(band_no), 0, 0, cols, rows)
    return src, band_no, whole


def _read_band(path: str, band, c0: int, r0: int, w: int, h: int) -> np.ndarray:
    """band.ReadAsArray of the window (c0, r0, w cols, h rows); CitySeamError naming the file when it
    has more than MAX_CELLS cells (refused before reading) or GDAL cannot read it."""
    if w * h > MAX_CELLS:
        raise CitySeamError(f"{path}: reading {w} x {h} = {w * h} DEM cells is refused (more than {MAX_CELLS}); "
                            "use a coarser DEM (gdalwarp -tr) or a smaller terrain extent")
    try:
        arr = band.ReadAsArray(c0, r0, w, h)
    except RuntimeError as exc:
        raise CitySeamError(f"{path}: cannot read the DEM raster (cut short or damaged?): {exc}") from None
    if arr is None:
        raise CitySeamError(f"{path}: cannot read the DEM raster (cut short or damaged?)")
    return arr


def _refuse_large(path: str, what: str, nx: float, ny: float) -> None:
    """CitySeamError when a grid of nx x ny cells (what: which one) has more than MAX_CELLS, before it is made."""
    if not (nx * ny <= MAX_CELLS):  # also NaN
        raise CitySeamError(f"{path}: {what} would have {nx:.0f} x {ny:.0f} = {nx * ny:.3g} cells, more than "
                            f"{MAX_CELLS}; use a coarser DEM (gdalwarp -tr) or a smaller terrain extent")


def _dem_srs(path: str, src, cfg_terrain: dict):
    """The DEM's CRS: [terrain] crs when set, else the raster's own; CitySeamError when neither."""
    from osgeo import osr

    src_srs = src.GetSpatialRef()
    assigned = (cfg_terrain.get("crs") or "").strip()
    if assigned:
        src_srs = _srs_from(assigned, f"{path}: [terrain] crs")
    if src_srs is None:
        raise CitySeamError(f"{path}: the DEM has no CRS; set [terrain] crs (e.g. \"EPSG:26914\")")
    src_srs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    return src_srs


def _crs_name(srs) -> str:
    """The CRS's name for the report; an unnamed one (e.g. an old-style ESRI prj.adf) by its EPSG code when known."""
    name = srs.GetName() or "unnamed"
    if name == "unnamed":
        probe = srs.Clone()
        if probe.AutoIdentifyEPSG() == 0 and probe.GetAuthorityCode(None):
            name = f"EPSG:{probe.GetAuthorityCode(None)}"
    return name


def _read_own_grid(path, src, band_no, nodata, need, origin, tol: Tolerances, whole=None, extend=False):
    """The window of the raster's own grid around ``need`` (project CRS = the raster's CRS), padded
    by two cells for bilinear sampling, nodata filled; coverage is checked against the cell edges
    (extend: only that the raster overlaps ``need``; the window is then the raster's part of it).
    whole: the band already read whole (rows, cols) (a text grid), else None (the window is read).

    Returns (z (ny, nx) row 0 south, x0, y0 of cell [0, 0] (project CRS), dx, dy, resolution, cells filled,
    of which undeclared nodata, valid (ny, nx) bool: the cells that were not nodata).
    """
    gt = src.GetGeoTransform()
    x_edge0, y_edge0 = gt[0], gt[3]
    px, py = gt[1], gt[5]
    cols = src.RasterXSize
    rows = src.RasterYSize
    rx = sorted([x_edge0, x_edge0 + cols * px])
    ry = sorted([y_edge0, y_edge0 + rows * py])
    _check_cover(path, need, (rx[0], ry[0], rx[1], ry[1]), origin[0], origin[1], tol, extend)
    c0 = int(math.floor((need[0] - x_edge0) / px)) - 2 if px > 0 else int(math.floor((need[2] - x_edge0) / px)) - 2
    c1 = int(math.ceil((need[2] - x_edge0) / px)) + 2 if px > 0 else int(math.ceil((need[0] - x_edge0) / px)) + 2
    r0 = int(math.floor((need[3] - y_edge0) / py)) - 2 if py < 0 else int(math.floor((need[1] - y_edge0) / py)) - 2
    r1 = int(math.ceil((need[1] - y_edge0) / py)) + 2 if py < 0 else int(math.ceil((need[3] - y_edge0) / py)) + 2
    c0, r0 = max(c0, 0), max(r0, 0)
    c1, r1 = min(c1, cols), min(r1, rows)
    if whole is not None:
        arr = whole[r0:r1, c0:c1].astype(np.float64)
    else:
        arr = _read_band(path, src.GetRasterBand(band_no), c0, r0, c1 - c0, r1 - r0).astype(np.float64)
    win_gt = (x_edge0 + c0 * px, px, 0.0, y_edge0 + r0 * py, 0.0, py)
    n_undeclared = _screen_values(path, arr, nodata, win_gt, gt)
    valid = _to_south_up(~_nodata_mask(arr, nodata), win_gt)[0]
    filled, n_filled = _fill_nodata(path, arr, nodata)
    z, x0, y0, dx, dy = _to_south_up(filled, win_gt)
    return z, x0, y0, dx, dy, abs(px), n_filled, n_undeclared, valid


def _read_warped(path, src, band_no, nodata, src_srs, dst_srs, need, origin, tol: Tolerances, extend=False):
    """The raster around ``need`` warped to the project CRS: clipped generously in the source CRS,
    nodata filled there, then resampled bilinearly at the source resolution measured in the project CRS.
    extend: the raster may cover only part of ``need``; the window and the warped grid are then
    clipped to the raster's footprint (its box in each CRS, plus the padding).

    Returns (z (ny, nx) row 0 south, x0, y0 of cell [0, 0] (project CRS), dx, dy, resolution, cells filled,
    of which undeclared nodata, valid (ny, nx) bool: the cells inside the raster and not nodata).
    """
    from osgeo import gdal, osr

    gt = src.GetGeoTransform()
    ct = osr.CoordinateTransformation(dst_srs, src_srs)
    pad = 3 * abs(gt[1])
    xs = np.linspace(need[0], need[2], 21)
    ys = np.linspace(need[1], need[3], 21)
    ring = np.array([(x, need[1]) for x in xs] + [(x, need[3]) for x in xs]
                    + [(need[0], y) for y in ys] + [(need[2], y) for y in ys])
    try:
        pts = np.array(ct.TransformPoints(ring.tolist()))[:, :2]
    except RuntimeError as exc:
        raise CitySeamError(f"{path}: cannot transform the extent into the DEM's CRS: {exc}") from None
    sx0, sy0 = pts.min(axis=0) - pad
    sx1, sy1 = pts.max(axis=0) + pad
    if extend:  # the window's part on the raster (a projWin beyond it would read zeros there)
        bx = sorted([gt[0], gt[0] + src.RasterXSize * gt[1]])
        by = sorted([gt[3], gt[3] + src.RasterYSize * gt[5]])
        sx0, sy0, sx1, sy1 = max(sx0, bx[0]), max(sy0, by[0]), min(sx1, bx[1]), min(sy1, by[1])
        if not (sx0 < sx1 and sy0 < sy1):
            _no_overlap(path, need, _footprint_box(src, src_srs, dst_srs, gt), origin[0], origin[1])
    _refuse_large(path, "the DEM window under the terrain extent", (sx1 - sx0) / abs(gt[1]), (sy1 - sy0) / abs(gt[5]))
    try:
        mem = gdal.Translate("", src, format="MEM", bandList=[band_no],
                             projWin=[sx0, sy1, sx1, sy0], outputSRS=src_srs.ExportToWkt())
        arr = mem.GetRasterBand(1).ReadAsArray().astype(np.float64)
    except RuntimeError as exc:
        raise CitySeamError(f"{path}: cannot read the DEM raster (cut short or damaged?): {exc}") from None
    n_undeclared = _screen_values(path, arr, nodata, mem.GetGeoTransform(), gt)
    filled, n_filled = _fill_nodata(path, arr, nodata)
    mem_f = gdal.GetDriverByName("MEM").Create("", arr.shape[1], arr.shape[0], 1, gdal.GDT_Float64)
    mem_f.SetGeoTransform(mem.GetGeoTransform())
    mem_f.SetProjection(src_srs.ExportToWkt())
    mem_f.GetRasterBand(1).WriteArray(filled)
    # the source raster's footprint in the project CRS, for the coverage check
    corners = [(gt[0] + i * src.RasterXSize * gt[1] + j * src.RasterYSize * gt[2],
                gt[3] + i * src.RasterXSize * gt[4] + j * src.RasterYSize * gt[5])
               for i in (0, 1) for j in (0, 1)]
    back = osr.CoordinateTransformation(src_srs, dst_srs)
    cpts = np.array(back.TransformPoints([list(c) for c in corners]))[:, :2]
    # the inscribed box of the transformed corners (conservative)
    xs_c = np.sort(cpts[:, 0])
    ys_c = np.sort(cpts[:, 1])
    if extend:  # the part of need under the raster's outer box (= need when the raster covers it)
        _check_cover(path, need, (xs_c[0], ys_c[0], xs_c[3], ys_c[3]), origin[0], origin[1], tol, True)
        have = (max(need[0], xs_c[0]), max(need[1], ys_c[0]), min(need[2], xs_c[3]), min(need[3], ys_c[3]))
    else:
        _check_cover(path, need, (xs_c[1], ys_c[1], xs_c[2], ys_c[2]), origin[0], origin[1], tol)
        have = need
    resolution = _estimated_resolution(mem_f, back)
    out_bounds = (have[0] - 2 * resolution, have[1] - 2 * resolution,
                  have[2] + 2 * resolution, have[3] + 2 * resolution)
    _refuse_large(path, f"the DEM warped to the project CRS at {resolution:.3g} m",
                  (out_bounds[2] - out_bounds[0]) / resolution, (out_bounds[3] - out_bounds[1]) / resolution)
    w = gdal.Warp("", mem_f, format="MEM", dstSRS=dst_srs.ExportToWkt(), outputBounds=out_bounds,
                  xRes=resolution, yRes=resolution, resampleAlg="bilinear",
                  srcNodata=None, dstNodata=np.nan, outputType=gdal.GDT_Float64)
    warr = w.GetRasterBand(1).ReadAsArray().astype(np.float64)
    valid = np.isfinite(warr)
    if n_filled:  # the source's nodata cells, warped like the heights: measured where mostly measured
        mem_f.GetRasterBand(1).WriteArray((~_nodata_mask(arr, nodata)).astype(np.float64))
        wm = gdal.Warp("", mem_f, format="MEM", dstSRS=dst_srs.ExportToWkt(), outputBounds=out_bounds,
                       xRes=resolution, yRes=resolution, resampleAlg="bilinear",
                       srcNodata=None, dstNodata=np.nan, outputType=gdal.GDT_Float64)
        with np.errstate(invalid="ignore"):
            valid &= wm.GetRasterBand(1).ReadAsArray() >= 0.5
    if not np.all(np.isfinite(warr)):
        # the padding ring may fall outside the source; fill it from the neighbours
        warr, _ = _fill_nodata(path, warr, None)
    z, x0, y0, dx, dy = _to_south_up(warr, w.GetGeoTransform())
    valid = _to_south_up(valid, w.GetGeoTransform())[0]
    return z, x0, y0, dx, dy, resolution, n_filled, n_undeclared, valid


def _footprint_box(src, src_srs, dst_srs, gt) -> tuple[float, float, float, float]:
    """The outer box (project CRS) of the raster's corners, for messages."""
    from osgeo import osr

    corners = [[gt[0] + i * src.RasterXSize * gt[1], gt[3] + j * src.RasterYSize * gt[5]] for i in (0, 1)
               for j in (0, 1)]
    p = np.array(osr.CoordinateTransformation(src_srs, dst_srs).TransformPoints(corners))[:, :2]
    return (float(p[:, 0].min()), float(p[:, 1].min()), float(p[:, 0].max()), float(p[:, 1].max()))


def _check_cover(path, need, have, ox, oy, tol: Tolerances, extend=False) -> None:
    """CitySeamError when ``have`` (raster bounds, project CRS) does not contain ``need`` ([terrain]
    outside = "error"), or (extend) does not overlap it."""
    eps = max(tol.precision, 1e-9)
    if extend:
        if not (have[0] < need[2] - eps and have[2] > need[0] + eps
                and have[1] < need[3] - eps and have[3] > need[1] + eps):
            _no_overlap(path, need, have, ox, oy)
        return
    missing = []
    if have[0] > need[0] + eps:
        missing.append(f"west of x = {have[0]:.1f}")
    if have[1] > need[1] + eps:
        missing.append(f"south of y = {have[1]:.1f}")
    if have[2] < need[2] - eps:
        missing.append(f"east of x = {have[2]:.1f}")
    if have[3] < need[3] - eps:
        missing.append(f"north of y = {have[3]:.1f}")
    if missing:
        raise CitySeamError(
            f"{path}: the DEM does not cover the terrain extent {_fmt_extent(need)} (project CRS; local "
            f"{_fmt_extent((need[0] - ox, need[1] - oy, need[2] - ox, need[3] - oy))}); it covers "
            f"{_fmt_extent(have)}; uncovered: {', '.join(missing)}")


def _no_overlap(path, need, have, ox, oy) -> None:
    """The CitySeamError of a DEM (bounds ``have``, project CRS) that does not overlap ``need`` at all."""
    raise CitySeamError(
        f"{path}: the DEM does not overlap the terrain extent {_fmt_extent(need)} (project CRS; local "
        f"{_fmt_extent((need[0] - ox, need[1] - oy, need[2] - ox, need[3] - oy))}) at all, so there are no "
        f"edge values to continue the ground from; it covers {_fmt_extent(have)}: check the DEM's CRS "
        "([terrain] crs) or give a DEM of this site")


def _declared_mask(arr: np.ndarray, nodata) -> np.ndarray:
    """(rows, cols) bool: the cells of arr that are NaN, +-inf or the declared nodata value."""
    bad = ~np.isfinite(arr)
    if nodata is not None and np.isfinite(nodata):
        bad |= np.isclose(arr, nodata, rtol=1e-6, atol=0.0) | (arr == nodata)
    return bad


def _nodata_mask(arr: np.ndarray, nodata) -> np.ndarray:
    """(rows, cols) bool: the cells of arr that are nodata, declared or not (|z| >= UNDECLARED_NODATA)."""
    with np.errstate(invalid="ignore"):
        return _declared_mask(arr, nodata) | (np.abs(arr) >= UNDECLARED_NODATA)


def _screen_values(path: str, arr: np.ndarray, nodata, win_gt, src_gt) -> int:
    """The number of undeclared nodata cells in arr (rows, cols), a window with geotransform win_gt of
    the raster with geotransform src_gt (both north-up). CitySeamError naming the file, the first
    cell (row, col of the raster; x, y of its centre in the raster's CRS) and its value when a value
    that is not nodata lies outside ELEVATION_RANGE."""
    declared = _declared_mask(arr, nodata)
    with np.errstate(invalid="ignore"):
        undeclared = ~declared & (np.abs(arr) >= UNDECLARED_NODATA)
        lo, hi = ELEVATION_RANGE
        odd = ~declared & ~undeclared & ((arr < lo) | (arr > hi))
    if odd.any():
        i, j = (int(k[0]) for k in np.nonzero(odd))
        x = win_gt[0] + (j + 0.5) * win_gt[1]
        y = win_gt[3] + (i + 0.5) * win_gt[5]
        col = int(math.floor((x - src_gt[0]) / src_gt[1]))
        row = int(math.floor((y - src_gt[3]) / src_gt[5]))
        raise CitySeamError(
            f"{path}: cell row {row}, col {col} (x = {x:.2f}, y = {y:.2f} in the DEM's CRS) holds {arr[i, j]:g} m, "
            f"outside the plausible elevations {lo:g} .. {hi:g} m ({int(odd.sum())} such cell(s) under the terrain "
            f"extent); if it marks missing data, declare it as nodata (gdal_edit.py -a_nodata VALUE), else check "
            f"the DEM's unit and scale")
    return int(undeclared.sum())


def _fill_nodata(path: str, arr: np.ndarray, nodata) -> tuple[np.ndarray, int]:
    """Fill nodata cells (:func:`_nodata_mask`) by inverse-distance interpolation from valid neighbours.

    arr: (rows, cols). Returns the filled array and the number of cells filled.
    """
    from osgeo import gdal

    bad = _nodata_mask(arr, nodata)
    n_bad = int(bad.sum())
    if n_bad == 0:
        return arr, 0
    if n_bad == arr.size:
        raise CitySeamError(f"{path}: every DEM cell under the terrain extent is nodata")
    rows, cols = arr.shape
    drv = gdal.GetDriverByName("MEM")
    ds = drv.Create("", cols, rows, 1, gdal.GDT_Float64)
    b = ds.GetRasterBand(1)
    work = np.where(bad, 0.0, arr)
    b.WriteArray(work)
    mask = drv.Create("", cols, rows, 1, gdal.GDT_Byte)
    mask.GetRasterBand(1).WriteArray((~bad).astype(np.uint8))
    # work files in memory: GDAL 3.6 otherwise writes temporary GTiffs into the current folder
    gdal.FillNodata(b, mask.GetRasterBand(1), float(max(rows, cols) + 1), 0, ["TEMP_FILE_DRIVER=MEM"])
    out = b.ReadAsArray().astype(np.float64)
    return out, n_bad


def _to_south_up(arr: np.ndarray, gt) -> tuple[np.ndarray, float, float, float, float]:
    """A north-up (or south-up) window -> (z with row 0 south, x0, y0 of cell centre [0,0], dx, dy)."""
    px, py = gt[1], gt[5]
    rows, cols = arr.shape
    z = arr
    x0 = gt[0] + 0.5 * px
    y0 = gt[3] + 0.5 * py
    if px < 0:
        z = z[:, ::-1]
        x0 = gt[0] + (cols - 0.5) * px
    if py < 0:
        z = z[::-1, :]
        y0 = gt[3] + (rows - 0.5) * py
    return np.ascontiguousarray(z), float(x0), float(y0), abs(float(px)), abs(float(py))


def _estimated_resolution(ds, ct) -> float:
    """The source cell size (m) measured in the project CRS at the raster centre."""
    gt = ds.GetGeoTransform()
    cx = gt[0] + 0.5 * ds.RasterXSize * gt[1]
    cy = gt[3] + 0.5 * ds.RasterYSize * gt[5]
    p = np.array(ct.TransformPoints([[cx, cy], [cx + gt[1], cy], [cx, cy + gt[5]]]))[:, :2]
    return float(max(np.linalg.norm(p[1] - p[0]), np.linalg.norm(p[2] - p[0]), 1e-6))

