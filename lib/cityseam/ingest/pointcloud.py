"""Measured surfaces as points: LAS/LAZ point clouds (laspy + lazrs) and DSM/DTM rasters (GDAL).

:func:`read_las_points` reads classified airborne LiDAR (LAS 1.0-1.4, LAZ through laspy's lazrs backend)
chunk by chunk (:data:`CHUNK` points at a time, so a tile of tens of millions of points never sits in
memory whole), keeps the points of the wanted classes inside a bounding box, and returns them in the
target CRS. :func:`read_raster_points` reads the cells of a GDAL raster inside a bounding box as
points at the cell centres (nodata cells dropped), so that a DSM/DTM pair is measured by the same
per-footprint statistics as a point cloud (:mod:`cityseam.footprints.heights`).

CRS: a LAS file's own (an OGC WKT VLR, else the GeoTIFF keys' projected CS code), else the
configured ``crs`` (``[lidar] crs`` / ``[raster] crs``: assigned only where the file declares none);
neither is a CitySeamError, never an assumption. Points in another CRS than the target are
transformed (osr, traditional x/y order).

Units: metres. Arrays: xyz (n,3) float64 in the target CRS (not shifted into the local frame),
classes (n,) uint8 (ASPRS codes; all 0 for raster cells).
"""
from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cityseam.core.model import CitySeamError

CHUNK = 1_000_000
"""Points decompressed at a time from a LAS/LAZ file (about 30 MB of float64 coordinates)."""

NOISE_CLASSES = (7, 18)
"""ASPRS low noise (7) and high noise (18): never roof points, also with ``classes = []``."""

MAX_RASTER_CELLS = 50_000_000
"""The most raster cells read as points at once (1.2 GB as float64 xyz): a larger window comes from a
wrong CRS or a far too fine raster; resample it first (``gdalwarp -tr``)."""


@dataclass
class Points:
    """Points of one or more files in the target CRS.

    xyz: (n,3) float64 metres; classes: (n,) uint8 ASPRS classes; sources: the files read;
    crs: the name of the CRS they were read in (before any transform); read: points read in total.
    """

    xyz: np.ndarray
    classes: np.ndarray
    sources: list[str] = field(default_factory=list)
    crs: str = ""
    read: int = 0

    def of_classes(self, classes: Sequence[int]) -> np.ndarray:
        """The (k,3) points whose class is in ``classes``."""
        return self.xyz[np.isin(self.classes, np.asarray(list(classes), dtype=np.uint8))]

    def not_of_classes(self, classes: Sequence[int]) -> np.ndarray:
        """The (k,3) points whose class is not in ``classes`` (nor a noise class)."""
        drop = np.asarray(list(classes) + list(NOISE_CLASSES), dtype=np.uint8)
        return self.xyz[~np.isin(self.classes, drop)]


def _srs(text: str, where: str):
    from osgeo import osr

    srs = osr.SpatialReference()
    srs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    if srs.SetFromUserInput(text) != 0:
        raise CitySeamError(f"{where}: cannot understand the CRS {text!r}")
    return srs


def _las_crs_text(header) -> Optional[str]:
    """The CRS a LAS header declares, as text osr reads (WKT or "EPSG:n"), or None.

    Read from the VLRs directly (laspy's parse_crs needs pyproj, which CitySeam does not use): an OGC
    coordinate-system WKT record (LASF_Projection 2112), else the GeoKeyDirectory's ProjectedCSTypeGeoKey
    (3072) or GeographicTypeGeoKey (2048) EPSG code.
    """
    vlrs = list(getattr(header, "vlrs", []) or []) + list(getattr(header, "evlrs", []) or [])
    for v in vlrs:
        text = getattr(v, "string", None)
        if getattr(v, "record_id", None) == 2112 and text:
            return text.strip("\0 ")
    for v in vlrs:
        if getattr(v, "record_id", None) == 34735:
            for key in getattr(v, "geo_keys", []) or []:
                if key.id in (3072, 2048) and 0 < key.value_offset < 32767:
                    return f"EPSG:{key.value_offset}"
    return None


def _transform(xyz: np.ndarray, ct) -> np.ndarray:
    if ct is None or len(xyz) == 0:
        return xyz
    out = np.asarray(ct.TransformPoints(xyz), dtype=float)
    return out[:, :3]


def _in_box(xyz: np.ndarray, bbox) -> np.ndarray:
    x, y = xyz[:, 0], xyz[:, 1]
    return (x >= bbox[0]) & (x <= bbox[2]) & (y >= bbox[1]) & (y <= bbox[3])


def _transformer(src, dst):
    from osgeo import osr

    if dst is None or src.IsSame(dst):
        return None
    return osr.CoordinateTransformation(src, dst)


def _crs_name(srs) -> str:
    probe = srs.Clone()
    if probe.AutoIdentifyEPSG() == 0 and probe.GetAuthorityCode(None):
        return f"EPSG:{probe.GetAuthorityCode(None)}"
    return srs.GetName() or "unnamed"


def read_las_points(paths: Sequence[str], target_wkt: str, bbox, keep_classes: Optional[Sequence[int]] = None,
                    crs: str = "", chunk: int = CHUNK) -> Points:
    """The points of LAS/LAZ ``paths`` inside ``bbox`` (xmin, ymin, xmax, ymax; target CRS).

    keep_classes: ASPRS classes to keep (None keeps all but the noise classes). crs: the CRS to assign
    to files whose header declares none. Returns :class:`Points` in the target CRS (``target_wkt``;
    "" keeps the files' CRS). CitySeamError naming the file when it is missing, not LAS/LAZ, damaged
    or has no CRS and none is configured.
    """
    try:
        import laspy
    except ImportError:
        raise CitySeamError("reading LAS/LAZ needs laspy and lazrs: pip install -r requirements.txt") from None
    dst = _srs(target_wkt, "target CRS") if target_wkt else None
    keep = None if keep_classes is None else np.asarray(list(keep_classes), dtype=np.uint8)
    noise = np.asarray(NOISE_CLASSES, dtype=np.uint8)
    parts_xyz, parts_cls = [], []
    total = 0
    names = []
    for path in paths:
        if not os.path.isfile(path):
            raise CitySeamError(f"{path}: [lidar] path: file not found")
        try:
            fh = laspy.open(path)
        except Exception as exc:  # laspy raises LaspyException, OSError, ValueError...
            raise CitySeamError(f"{path}: cannot read as LAS/LAZ: {exc}") from None
        with fh:
            text, where = _las_crs_text(fh.header), f"{path}: the CRS in the LAS header"
            if not text and crs:
                text, where = crs, f"{path}: [lidar] crs"
            if not text:
                raise CitySeamError(f"{path}: the LAS header declares no CRS; set [lidar] crs "
                                    "(e.g. \"EPSG:28992\" for AHN)")
            src = _srs(text, where)
            names.append(_crs_name(src))
            ct = _transformer(src, dst)
            if ct is None and bbox is not None:
                lo, hi = fh.header.mins, fh.header.maxs
                if lo[0] > bbox[2] or hi[0] < bbox[0] or lo[1] > bbox[3] or hi[1] < bbox[1]:
                    continue  # the whole file is outside the box
            try:
                for ch in fh.chunk_iterator(chunk):
                    total += len(ch)
                    cls = np.asarray(ch.classification, dtype=np.uint8)
                    sel = ~np.isin(cls, noise) if keep is None else np.isin(cls, keep)
                    if not sel.any():
                        continue
                    xyz = np.column_stack([np.asarray(ch.x, dtype=float)[sel], np.asarray(ch.y, dtype=float)[sel],
                                           np.asarray(ch.z, dtype=float)[sel]])
                    xyz = _transform(xyz, ct)
                    if bbox is not None:
                        inside = _in_box(xyz, bbox)
                        xyz, c = xyz[inside], cls[sel][inside]
                    else:
                        c = cls[sel]
                    parts_xyz.append(xyz)
                    parts_cls.append(c)
            except CitySeamError:
                raise
            except Exception as exc:
                raise CitySeamError(f"{path}: cannot read the points (cut short or damaged?): {exc}") from None
    xyz = np.concatenate(parts_xyz) if parts_xyz else np.zeros((0, 3))
    cls = np.concatenate(parts_cls) if parts_cls else np.zeros(0, dtype=np.uint8)
    if not np.isfinite(xyz).all():
        xyz, cls = xyz[np.isfinite(xyz).all(axis=1)], cls[np.isfinite(xyz).all(axis=1)]
    return Points(xyz=xyz, classes=cls, sources=list(paths), crs=", ".join(dict.fromkeys(names)), read=total)


def read_raster_points(path: str, target_wkt: str, bbox, crs: str = "", band: int = 1, key: str = "[raster]") -> Points:
    """The cells of raster ``path`` inside ``bbox`` (target CRS) as points at their centres (nodata dropped).

    crs: the CRS to assign when the raster has none (the raster's own wins, as for a LAS header).
    key: the config key named in errors. CitySeamError naming the file when it cannot be read, is
    rotated, has no CRS or the window exceeds MAX_RASTER_CELLS.
    """
    from osgeo import gdal, osr

    if not os.path.isfile(path):
        raise CitySeamError(f"{path}: {key}: file not found")
    try:
        ds = gdal.Open(path)
    except RuntimeError as exc:
        raise CitySeamError(f"{path}: {key}: cannot read the raster: {exc}") from None
    if ds is None:
        raise CitySeamError(f"{path}: {key}: cannot read the raster")
    if band < 1 or band > ds.RasterCount:
        raise CitySeamError(f"{path}: {key}: band {band} but the raster has {ds.RasterCount}")
    gt = ds.GetGeoTransform()
    if gt[2] != 0 or gt[4] != 0 or gt[1] == 0 or gt[5] == 0:
        raise CitySeamError(f"{path}: {key}: only north-up rasters are read (geotransform {tuple(gt)}); "
                            f"resample it first, e.g. `gdalwarp {path} north_up.tif`")
    src = ds.GetSpatialRef()
    if src is None and crs:
        src = _srs(crs, f"{path}: {key} crs")
    if src is None:
        raise CitySeamError(f"{path}: the raster has no CRS; set {key} crs")
    src.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    dst = _srs(target_wkt, "target CRS") if target_wkt else None
    ct = _transformer(src, dst)
    cols, rows = ds.RasterXSize, ds.RasterYSize
    c0, r0, c1, r1 = 0, 0, cols, rows
    if bbox is not None:
        box = np.array([[bbox[0], bbox[1], 0], [bbox[2], bbox[1], 0], [bbox[2], bbox[3], 0], [bbox[0], bbox[3], 0]])
        if ct is not None:
            box = _transform(box, osr.CoordinateTransformation(dst, src))
        cx = (box[:, 0] - gt[0]) / gt[1]
        cy = (box[:, 1] - gt[3]) / gt[5]
        c0, c1 = max(0, int(np.floor(cx.min())) - 1), min(cols, int(np.ceil(cx.max())) + 1)
        r0, r1 = max(0, int(np.floor(cy.min())) - 1), min(rows, int(np.ceil(cy.max())) + 1)
    if c1 <= c0 or r1 <= r0:
        return Points(xyz=np.zeros((0, 3)), classes=np.zeros(0, dtype=np.uint8), sources=[path], crs=_crs_name(src))
    if (c1 - c0) * (r1 - r0) > MAX_RASTER_CELLS:
        raise CitySeamError(f"{path}: {key}: {c1 - c0} x {r1 - r0} cells under the footprints, more than "
                            f"{MAX_RASTER_CELLS}; resample the raster (gdalwarp -tr)")
    b = ds.GetRasterBand(band)
    try:
        arr = b.ReadAsArray(c0, r0, c1 - c0, r1 - r0)
    except RuntimeError as exc:
        raise CitySeamError(f"{path}: {key}: cannot read the raster (cut short or damaged?): {exc}") from None
    if arr is None:
        raise CitySeamError(f"{path}: {key}: cannot read the raster (cut short or damaged?)")
    arr = arr.astype(float)
    ok = np.isfinite(arr) & (np.abs(arr) < 1e20)
    nodata = b.GetNoDataValue()
    if nodata is not None:
        ok &= arr != nodata
    rr, cc = np.nonzero(ok)
    x = gt[0] + (c0 + cc + 0.5) * gt[1]
    y = gt[3] + (r0 + rr + 0.5) * gt[5]
    xyz = _transform(np.column_stack([x, y, arr[rr, cc]]), ct)
    if bbox is not None:
        xyz = xyz[_in_box(xyz, bbox)]
    return Points(xyz=xyz, classes=np.zeros(len(xyz), dtype=np.uint8), sources=[path], crs=_crs_name(src),
                  read=int(arr.size))
