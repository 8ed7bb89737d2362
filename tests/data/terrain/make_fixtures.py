"""Regenerate the tiny DEM fixtures of tests/test_terrain.py (deterministic).

    .venv/bin/python tests/data/terrain/make_fixtures.py

plane.asc      ESRI ASCII grid, 12 x 10 cells of 5 m, EPSG:26914 (.prj), z = 100 + 0.5 (x - X0) + 0.25 (y - Y0)
               at the cell centres: bilinear sampling reproduces the plane exactly.
holes.asc      the same grid with 4 nodata cells (-9999): one isolated, a 1 x 3 run on the edge.
noprj.asc      the same grid without a .prj (CRS must be assigned with [terrain] crs).
plane_4326.tif the same plane, sampled on a lon/lat grid (EPSG:4326, GeoTIFF, 2 bands: plane, plane + 1000):
               exercises band choice and warping to the project CRS.
plane.bil      EHdr (ESRI .hdr labelled) copy of plane.asc (GDAL cannot write the binary ARC Grid AIG format).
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
    for f in os.listdir(HERE):
        if f.endswith(".aux.xml"):
            os.unlink(os.path.join(HERE, f))


if __name__ == "__main__":
    main()
