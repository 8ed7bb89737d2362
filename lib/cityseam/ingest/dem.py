"""Ground elevation: a DEM raster read through GDAL, or flat ground.

:func:`load_ground` reads any GDAL raster (ESRI ARC Grid binary folders and ASCII ``.asc``,
GeoTIFF, EHdr, ...), picks a band, fills nodata cells by interpolation from their neighbours
(``gdal.FillNodata``, inverse-distance weighting; counted in the report, never left as spikes),
assigns or reads the CRS, warps to the project CRS when it differs, and clips to the extent the
terrain needs. The result is a :class:`Ground` sampled bilinearly in the local frame.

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
    (the outer half cell) the nearest edge value is used.
    """

    z: np.ndarray
    x0: float
    y0: float
    dx: float
    dy: float
    report: dict = field(default_factory=dict)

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


def load_ground(cfg_terrain: dict, frame: Frame, extent: tuple[float, float, float, float],
                tol: Tolerances):
    """The ground under ``extent`` = (xmin, ymin, xmax, ymax) in the local frame.

    cfg_terrain: the validated [terrain] section ("dem", "band", "crs", "flat_elevation").
    Without a DEM: :class:`FlatGround` at flat_elevation. Raises CitySeamError naming the file
    when it cannot be read, has no CRS (and none is configured), has no such band, or does not
    cover ``extent`` (the message names the uncovered part in the project CRS), and (with or
    without a DEM) when the extent needs more than MAX_TERRAIN_TRIANGLES at [terrain] max_edge.
    """
    _check_extent_size(extent, cfg_terrain.get("max_edge"))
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
        z, x0, y0, dx, dy, resolution, n_filled, n_undeclared = _read_own_grid(path, src, band_no, nodata, need,
                                                                               (ox, oy), tol, whole)
    else:
        z, x0, y0, dx, dy, resolution, n_filled, n_undeclared = _read_warped(path, src, band_no, nodata, src_srs,
                                                                             dst_srs, need, (ox, oy), tol)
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
    }
    if n_undeclared:
        msg = (f"{path}: {n_undeclared} cell(s) with |z| >= {UNDECLARED_NODATA:g} m (nodata the raster does not "
               f"declare) filled from their neighbours like nodata")
        log.warning("%s", msg)
        report["warnings"] = [msg]
    return Ground(z=z, x0=x0 - ox, y0=y0 - oy, dx=dx, dy=dy, report=report)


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


def _read_own_grid(path, src, band_no, nodata, need, origin, tol: Tolerances, whole=None):
    """The window of the raster's own grid around ``need`` (project CRS = the raster's CRS), padded
    by two cells for bilinear sampling, nodata filled; coverage is checked against the cell edges.
    whole: the band already read whole (rows, cols) (a text grid), else None (the window is read).

    Returns (z (ny, nx) row 0 south, x0, y0 of cell [0, 0] (project CRS), dx, dy, resolution, cells filled,
    of which undeclared nodata).
    """
    gt = src.GetGeoTransform()
    x_edge0, y_edge0 = gt[0], gt[3]
    px, py = gt[1], gt[5]
    cols = src.RasterXSize
    rows = src.RasterYSize
    rx = sorted([x_edge0, x_edge0 + cols * px])
    ry = sorted([y_edge0, y_edge0 + rows * py])
    _check_cover(path, need, (rx[0], ry[0], rx[1], ry[1]), origin[0], origin[1], tol)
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
    filled, n_filled = _fill_nodata(path, arr, nodata)
    z, x0, y0, dx, dy = _to_south_up(filled, win_gt)
    return z, x0, y0, dx, dy, abs(px), n_filled, n_undeclared


def _read_warped(path, src, band_no, nodata, src_srs, dst_srs, need, origin, tol: Tolerances):
    """The raster around ``need`` warped to the project CRS: clipped generously in the source CRS,
    nodata filled there, then resampled bilinearly at the source resolution measured in the project CRS.

    Returns (z (ny, nx) row 0 south, x0, y0 of cell [0, 0] (project CRS), dx, dy, resolution, cells filled,
    of which undeclared nodata).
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
    _check_cover(path, need, (xs_c[1], ys_c[1], xs_c[2], ys_c[2]), origin[0], origin[1], tol)
    resolution = _estimated_resolution(mem_f, back)
    out_bounds = (need[0] - 2 * resolution, need[1] - 2 * resolution,
                  need[2] + 2 * resolution, need[3] + 2 * resolution)
    _refuse_large(path, f"the DEM warped to the project CRS at {resolution:.3g} m",
                  (out_bounds[2] - out_bounds[0]) / resolution, (out_bounds[3] - out_bounds[1]) / resolution)
    w = gdal.Warp("", mem_f, format="MEM", dstSRS=dst_srs.ExportToWkt(), outputBounds=out_bounds,
                  xRes=resolution, yRes=resolution, resampleAlg="bilinear",
                  srcNodata=None, dstNodata=np.nan, outputType=gdal.GDT_Float64)
    warr = w.GetRasterBand(1).ReadAsArray().astype(np.float64)
    if not np.all(np.isfinite(warr)):
        # the padding ring may fall outside the source; fill it from the neighbours
        warr, _ = _fill_nodata(path, warr, None)
    z, x0, y0, dx, dy = _to_south_up(warr, w.GetGeoTransform())
    return z, x0, y0, dx, dy, resolution, n_filled, n_undeclared


def _check_cover(path, need, have, ox, oy, tol: Tolerances) -> None:
    """CitySeamError when ``have`` (raster bounds, project CRS) does not contain ``need``."""
    eps = max(tol.precision, 1e-9)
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

