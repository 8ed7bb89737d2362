"""Regenerate the tiny DEM fixtures of tests/test_terrain.py (deterministic).

    .venv/bin/python tests/data/terrain/make_fixtures.py

plane.asc      ESRI ASCII grid, 12 x 10 cells of 5 m, EPSG:26914 (.prj), z = 100 + 0.5 (x - X0) + 0.25 (y - Y0)
               at the cell centres: bilinear sampling reproduces the plane exactly.
holes.asc      the same grid with 4 nodata cells (-9999): one isolated, a 1 x 3 run on the edge.
noprj.asc      the same grid without a .prj (CRS must be assigned with [terrain] crs).
plane_4326.tif the same plane, sampled on a lon/lat grid (EPSG:4326, GeoTIFF, 2 bands: plane, plane + 1000):
               exercises band choice and warping to the project CRS.
plane.bil      EHdr (ESRI .hdr labelled) copy of plane.asc.
plane_aig/     the same grid as an ESRI ARC/INFO binary grid coverage (AIG folder: hdr.adf, w001001.adf, ...).
               GDAL can read AIG but not write it (`gdal_translate --formats`: "AIG (rov)"), so
               write_aig() below writes the format itself; GDAL reading it back is what the test checks.
"""
import os

import numpy as np
from osgeo import gdal, osr

HERE = os.path.dirname(os.path.abspath(__file__))
X0, Y0 = 634000.0, 3925000.0  # lower-left corner (EPSG:26914)
CELL, NX, NY = 5.0, 12, 10


def plane(x, y):
    return 100.0 + 0.5 * (x - X0) + 0.25 * (y - Y0)


def utm_grid():
    xc = X0 + (np.arange(NX) + 0.5) * CELL
    yc = Y0 + NY * CELL - (np.arange(NY) + 0.5) * CELL
    X, Y = np.meshgrid(xc, yc)
    return plane(X, Y)


def mem(arr, gt, wkt):
    d = gdal.GetDriverByName("MEM").Create("", arr.shape[-1], arr.shape[-2], 1 if arr.ndim == 2 else arr.shape[0],
                                           gdal.GDT_Float32)
    d.SetGeoTransform(gt)
    if wkt:
        d.SetProjection(wkt)
    for i, a in enumerate([arr] if arr.ndim == 2 else arr):
        b = d.GetRasterBand(i + 1)
        b.SetNoDataValue(-9999)
        b.WriteArray(a.astype(np.float32))
    return d


def main():
    utm = osr.SpatialReference()
    utm.ImportFromEPSG(26914)
    gt = (X0, CELL, 0, Y0 + NY * CELL, 0, -CELL)
    z = utm_grid()
    asc = gdal.GetDriverByName("AAIGrid")
    asc.CreateCopy(os.path.join(HERE, "plane.asc"), mem(z, gt, utm.ExportToWkt()), options=["DECIMAL_PRECISION=4"])
    h = z.copy()
    h[4, 5] = -9999
    h[0, 3:6] = -9999
    asc.CreateCopy(os.path.join(HERE, "holes.asc"), mem(h, gt, utm.ExportToWkt()), options=["DECIMAL_PRECISION=4"])
    asc.CreateCopy(os.path.join(HERE, "noprj.asc"), mem(z, gt, ""), options=["DECIMAL_PRECISION=4"])
    gdal.GetDriverByName("EHdr").CreateCopy(os.path.join(HERE, "plane.bil"), mem(z, gt, utm.ExportToWkt()))
    # lon/lat grid covering the UTM grid with a margin, sampled from the plane
    ll = osr.SpatialReference()
    ll.ImportFromEPSG(4326)
    ll.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    utm.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    to_ll = osr.CoordinateTransformation(utm, ll)
    to_utm = osr.CoordinateTransformation(ll, utm)
    c = np.array(to_ll.TransformPoints([[X0 - 30, Y0 - 30], [X0 + NX * CELL + 30, Y0 + NY * CELL + 30]]))
    lon0, lat0, lon1, lat1 = c[0, 0], c[0, 1], c[1, 0], c[1, 1]
    n = 40
    dlon, dlat = (lon1 - lon0) / n, (lat1 - lat0) / n
    lons = lon0 + (np.arange(n) + 0.5) * dlon
    lats = lat1 - (np.arange(n) + 0.5) * dlat
    LON, LAT = np.meshgrid(lons, lats)
    p = np.array(to_utm.TransformPoints(np.stack([LON.ravel(), LAT.ravel()], axis=1).tolist()))
    zz = plane(p[:, 0], p[:, 1]).reshape(n, n)
    gdal.GetDriverByName("GTiff").CreateCopy(os.path.join(HERE, "plane_4326.tif"),
                                             mem(np.stack([zz, zz + 1000]), (lon0, dlon, 0, lat1, 0, -dlat),
                                                 ll.ExportToWkt()))
    write_aig(os.path.join(HERE, "plane_aig"), z, X0, Y0, CELL)
    for f in os.listdir(HERE):
        if f.endswith(".aux.xml"):
            os.unlink(os.path.join(HERE, f))



def write_aig(folder: str, z: np.ndarray, x0: float, y0: float, cell: float) -> None:
    """A minimal ESRI ARC/INFO binary grid (AIG) coverage of float cells, one uncompressed tile.

    GDAL reads AIG but cannot write it, so the layout is written here from its documented,
    reverse-engineered structure (all numbers big-endian): hdr.adf (308 bytes: magic
    "GRID1.2", cell type 2 = float at byte 16, cell size at 256/264, tiles per row/column at
    288/292, tile size at 296/304), dblbnd.adf (LLX, LLY, URX, URY of the cell edges), sta.adf
    (min, max, mean, std), w001001x.adf (100-byte header with the file length in 16-bit words at
    byte 24, then per tile its offset and size in 16-bit words) and w001001.adf (100-byte header,
    then per tile a 2-byte size in words followed by the raw float32 cells, rows from the north).
    z: (rows, cols) with row 0 the northern row; x0, y0: lower-left corner; cell: cell size.
    """
    import struct

    os.makedirs(folder, exist_ok=True)
    rows, cols = z.shape
    data = z.astype(">f4").tobytes()

    def header(length_bytes: int) -> bytes:
        h = bytearray(100)
        h[0:8] = bytes([0x00, 0x00, 0x27, 0x0A, 0xFF, 0xFF, 0xFC, 0x14])
        h[24:28] = struct.pack(">i", length_bytes // 2)
        return bytes(h)

    tile = struct.pack(">H", len(data) // 2) + data
    with open(os.path.join(folder, "w001001.adf"), "wb") as fh:
        fh.write(header(100 + len(tile)) + tile)
    with open(os.path.join(folder, "w001001x.adf"), "wb") as fh:
        fh.write(header(108) + struct.pack(">ii", 100 // 2, len(data) // 2))
    hdr = bytearray(308)
    hdr[0:8] = b"GRID1.2\x00"
    hdr[16:20] = struct.pack(">i", 2)  # float cells
    hdr[256:272] = struct.pack(">dd", cell, cell)
    hdr[288:300] = struct.pack(">iii", 1, 1, cols)
    hdr[304:308] = struct.pack(">i", rows)
    with open(os.path.join(folder, "hdr.adf"), "wb") as fh:
        fh.write(bytes(hdr))
    with open(os.path.join(folder, "dblbnd.adf"), "wb") as fh:
        fh.write(struct.pack(">dddd", x0, y0, x0 + cols * cell, y0 + rows * cell))
    with open(os.path.join(folder, "sta.adf"), "wb") as fh:
        fh.write(struct.pack(">dddd", float(z.min()), float(z.max()), float(z.mean()), float(z.std())))
    with open(os.path.join(folder, "prj.adf"), "w") as fh:
        fh.write("Projection    UTM\nZone          14\nDatum         NAD83\nZunits        NO\nUnits         METERS\n"
                 "Spheroid      GRS1980\nXshift        0.0000000000\nYshift        0.0000000000\nParameters\n")


if __name__ == "__main__":
    main()
