"""Make samples/okc/okc_terrain.asc: a CONSTRUCTED terrain for the Oklahoma City sample.

No DEM of downtown Oklahoma City is available to this project. The paper (Camelli, Lien et al.
2012) reports a 10 m DEM with about 29 m of drop from the north-west to the south-east corner of
the downtown site; this script builds a grid with exactly that: 10 m cells in NAD83 / UTM 14N
(EPSG:26914), a plane falling 29 m from the north-west to the south-east corner of the building
extent, a low (2.5 m) ridge running south-west to north-east through downtown (so seams cross
a ridge), and beyond the building extent the slope halves (the grid covers the buildings plus
2.2 km each way for CFD domains of 5H-15H, H = 113.5 m).

Run:  .venv/bin/python samples/okc/make_terrain.py   (deterministic; rewrites the .asc and .prj)
"""
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "..", "lib"))

# building extent of OKCSmallDomainJU2003.shp (EPSG:26914), see PROVENANCE.md
XMIN, YMIN, XMAX, YMAX = 634173.26, 3925360.47, 635267.26, 3926500.04
MARGIN = 2200.0
CELL = 10.0
Z_MID = 365.5  # m a.s.l., about downtown Oklahoma City
DROP = 29.0


def elevation(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    nw = np.array([XMIN, YMAX])
    se = np.array([XMAX, YMIN])
    mid = 0.5 * (nw + se)
    d = (se - nw) / np.linalg.norm(se - nw)
    half = 0.5 * np.linalg.norm(se - nw)
    s = ((x - mid[0]) * d[0] + (y - mid[1]) * d[1]) / half  # -1 at the NW corner, +1 at SE
    s_eff = np.where(np.abs(s) <= 1, s, np.sign(s) * (1 + 0.5 * (np.abs(s) - 1)))
    z = Z_MID - 0.5 * DROP * s_eff
    # a low ridge perpendicular to the slope, through the centre of downtown
    ridge = 2.5 * np.exp(-(((x - mid[0]) * d[0] + (y - mid[1]) * d[1]) / 150.0) ** 2)
    return z + ridge


def main() -> None:
    from osgeo import gdal, osr

    from cityseam.core.io_util import atomic_path

    x0 = np.floor((XMIN - MARGIN) / CELL) * CELL
    y1 = np.ceil((YMAX + MARGIN) / CELL) * CELL
    nx = int(np.ceil((XMAX + MARGIN - x0) / CELL))
    ny = int(np.ceil((y1 - (YMIN - MARGIN)) / CELL))
    xc = x0 + (np.arange(nx) + 0.5) * CELL
    yc = y1 - (np.arange(ny) + 0.5) * CELL
    X, Y = np.meshgrid(xc, yc)
    Z = np.round(elevation(X, Y), 2)
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(26914)
    mem = gdal.GetDriverByName("MEM").Create("", nx, ny, 1, gdal.GDT_Float32)
    mem.SetGeoTransform((x0, CELL, 0, y1, 0, -CELL))
    mem.SetProjection(srs.ExportToWkt())
    band = mem.GetRasterBand(1)
    band.SetNoDataValue(-9999)
    band.WriteArray(Z.astype(np.float32))
    out = os.path.join(HERE, "okc_terrain.asc")
    with atomic_path(out) as tmp:
        gdal.GetDriverByName("AAIGrid").CreateCopy(tmp, mem, options=["DECIMAL_PRECISION=2"])
        prj = os.path.splitext(tmp)[0] + ".prj"
        os.replace(prj, os.path.join(HERE, "okc_terrain.prj"))
        aux = tmp + ".aux.xml"
        if os.path.exists(aux):
            os.unlink(aux)
    os.chmod(out, 0o644)
    os.chmod(os.path.join(HERE, "okc_terrain.prj"), 0o644)
    print(f"{out}: {nx} x {ny} cells of {CELL} m, {Z.min():.2f} .. {Z.max():.2f} m")


if __name__ == "__main__":
    main()
