"""DEMs as users have them: cut short, damaged, rotated, with wrong headers or undeclared nodata.

Each test writes its own tiny grid (40 x 40 cells of 5 m, EPSG:26914, lower-left corner X0, Y0)
and asserts a clear CitySeamError naming the file and the problem, or a correct ground. Reads
that used to hang inside GDAL run in a child process with a timeout.
"""
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import LIB
from osgeo import gdal, osr

from cityseam.core.model import CitySeamError, Frame
from cityseam.core.tolerances import Tolerances
from cityseam.ingest import dem
from cityseam.ingest.dem import load_ground

gdal.UseExceptions()
X0, Y0, CELL, N = 634000.0, 3925000.0, 5.0, 40
TOL = Tolerances()
EXTENT = (20.0, 20.0, 150.0, 150.0)  # local frame (origin X0, Y0): inside the grid, away from its edges


def utm():
    s = osr.SpatialReference()
    s.ImportFromEPSG(26914)
    return s


def frame():
    return Frame(crs_wkt=utm().ExportToWkt(), crs_name="NAD83 / UTM zone 14N", origin=(X0, Y0), epsg=26914)


def plane_grid():
    """(N, N) float32 heights, row 0 north: 100 m + a gentle slope."""
    return (100 + np.arange(N)[None, :] * 0.5 + np.arange(N)[::-1, None] * 0.25).astype(np.float32)


def write(path, arr=None, driver="GTiff", gt=(X0, CELL, 0.0, Y0 + N * CELL, 0.0, -CELL), nodata=None):
    arr = plane_grid() if arr is None else arr
    m = gdal.GetDriverByName("MEM").Create("", arr.shape[1], arr.shape[0], 1, gdal.GDT_Float32)
    m.SetGeoTransform(gt)
    m.SetProjection(utm().ExportToWkt())
    if nodata is not None:
        m.GetRasterBand(1).SetNoDataValue(nodata)
    m.GetRasterBand(1).WriteArray(arr)
    gdal.GetDriverByName(driver).CreateCopy(str(path), m)
    return str(path)


def ground(path, extent=EXTENT):
    return load_ground({"dem": str(path), "band": 1, "crs": ""}, frame(), extent, TOL)


def load_in_child(path, extent=EXTENT, timeout=60):
    """load_ground in a child process: (exit code, the message or the report); a hang fails the test."""
    code = (f"import sys; sys.path[:0] = [{LIB!r}, {os.path.dirname(__file__)!r}]\n"
            "from test_bad_dems import ground\n"
            "from cityseam.core.model import CitySeamError\n"
            f"try:\n    print(ground({str(path)!r}, {extent!r}).report)\n"
            "except CitySeamError as exc:\n    print(exc); sys.exit(1)\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=timeout)
    return r.returncode, r.stdout + r.stderr


def test_an_intact_tiny_grid_loads_in_both_formats(tmp_path):
    for name, driver in (("g.tif", "GTiff"), ("g.asc", "AAIGrid")):
        g = ground(write(tmp_path / name, driver=driver))
        assert g.report["warped"] is False and g.report["nodata_filled"] == 0
        assert 100.0 <= g.report["min"] < g.report["max"] <= 130.0


def test_an_ascii_grid_cut_short_is_refused_at_load_without_hanging(tmp_path):
    """The first lines of a grid (the window asked for starts beyond them: GDAL used to spin)."""
    lines = open(write(tmp_path / "g.asc", driver="AAIGrid")).read().splitlines(True)
    cut = tmp_path / "cut.asc"
    cut.write_text("".join(lines[:14]))
    os.replace(tmp_path / "g.prj", tmp_path / "cut.prj")
    rc, out = load_in_child(cut)
    assert rc == 1, out
    assert "cut.asc" in out and "40 x 40 = 1600 cells" in out and "cut short" in out


def test_an_ascii_grid_missing_rows_in_the_middle_is_refused(tmp_path):
    """Three rows left out: the size is plausible, the full read finds the file short."""
    lines = open(write(tmp_path / "g.asc", driver="AAIGrid")).read().splitlines(True)
    miss = tmp_path / "miss.asc"
    miss.write_text("".join(lines[:20] + lines[23:]))
    rc, out = load_in_child(miss)
    assert rc == 1, out
    assert "miss.asc" in out and "cannot read the DEM raster" in out and "File short" in out


def test_a_header_claiming_ten_billion_cells_is_refused_before_allocating(tmp_path):
    lines = open(write(tmp_path / "g.asc", driver="AAIGrid")).read().splitlines(True)
    huge = tmp_path / "huge.asc"
    huge.write_text("ncols 100000\nnrows 100000\n" + "".join(lines[2:]))
    rc, out = load_in_child(huge)
    assert rc == 1, out
    assert "huge.asc" in out and "100000 x 100000 = 10000000000 cells" in out


def test_a_window_of_more_than_the_cell_limit_is_refused(tmp_path, monkeypatch):
    """The limit applies to the window read (the extent asked for), whatever the raster's size."""
    path = write(tmp_path / "g.tif")
    monkeypatch.setattr(dem, "MAX_CELLS", 100)
    with pytest.raises(CitySeamError, match=r"(?s)g\.tif: reading \d+ x \d+ = \d+ DEM cells is refused"):
        ground(path)
    assert ground(path, (20.0, 20.0, 30.0, 30.0)).z.size <= 100  # a small window still loads


def test_a_geotiff_cut_in_half_names_the_file(tmp_path):
    data = open(write(tmp_path / "g.tif"), "rb").read()
    half = tmp_path / "half.tif"
    half.write_bytes(data[:len(data) // 2])
    with pytest.raises(CitySeamError, match="half.tif: cannot read the DEM raster"):
        ground(half)


def test_a_rotated_geotransform_is_an_error_naming_the_rotation(tmp_path):
    path = write(tmp_path / "rot.tif", gt=(X0, CELL, 0.5, Y0 + N * CELL, 0.5, -CELL))
    with pytest.raises(CitySeamError, match=r"rot.tif: the DEM's geotransform is rotated \(terms 0.5, 0.5\)"):
        ground(path)


@pytest.mark.parametrize("value", [np.finfo(np.float32).min, 1e30, 1e20, -1e25])
def test_an_undeclared_extreme_value_is_filled_as_nodata_and_reported(tmp_path, value):
    """-3.4e38 (float32 lowest, written without a NoData tag), 1e30, 1e20: nodata, not ground."""
    a = plane_grid()
    a[15, 12] = value
    g = ground(write(tmp_path / "x.tif", a))
    ref = ground(write(tmp_path / "ref.tif"))
    assert g.report["nodata_undeclared"] == 1 and g.report["nodata_filled"] == 1
    assert "1 cell(s)" in g.report["warnings"][0] and "x.tif" in g.report["warnings"][0]
    assert np.all(np.isfinite(g.z)) and g.report["max"] <= ref.report["max"] and g.report["min"] >= ref.report["min"]
    assert np.count_nonzero(g.z != ref.z) == 1  # only that cell changed, filled between its neighbours


def test_a_declared_float32_lowest_nodata_is_not_counted_as_undeclared(tmp_path):
    low = float(np.finfo(np.float32).min)
    a = plane_grid()
    a[15, 12] = low
    g = ground(write(tmp_path / "x.tif", a, nodata=low))
    assert g.report["nodata_filled"] == 1 and g.report["nodata_undeclared"] == 0 and "warnings" not in g.report


@pytest.mark.parametrize("value", [1e6, 9001.0, -12001.0, 5e19])
def test_an_implausible_elevation_is_an_error_naming_the_cell(tmp_path, value):
    """A 1e6 m cell used to lift the surface to z = 257,504 m with status ok."""
    a = plane_grid()
    a[15, 12] = value  # row 15 from the north, col 12: centre x = X0 + 62.5, y = Y0 + 200 - 77.5
    with pytest.raises(CitySeamError) as e:
        ground(write(tmp_path / "x.tif", a))
    msg = str(e.value)
    assert "x.tif: cell row 15, col 12" in msg and f"x = {X0 + 62.5:.2f}, y = {Y0 + 122.5:.2f}" in msg
    assert f"holds {np.float32(value):g} m" in msg and "-12000 .. 9000 m" in msg


def test_an_implausible_cell_outside_the_extent_read_is_not_an_error(tmp_path):
    """Only the window under the terrain extent is screened (a far-away bad cell is not used)."""
    a = plane_grid()
    a[0, 0] = 1e6
    assert ground(write(tmp_path / "x.tif", a)).report["max"] < 200.0


@pytest.mark.parametrize("bad", [np.nan, np.inf, -1e30, 2e9])
def test_the_native_binding_refuses_non_finite_or_absurd_coordinates(bad):
    from cityseam import native

    if not native.available():
        pytest.skip("libcsmesh.so is not built (make native)")
    z = np.zeros((3, 3))
    xy = np.array([[0.5, 0.5], [1.0, bad]])
    with pytest.raises(CitySeamError, match=r"native.bilinear: xy\[1\] holds"):
        native.bilinear(z, 0.0, 0.0, 1.0, 1.0, xy)
    zb = z.copy()
    zb[2, 1] = bad
    with pytest.raises(CitySeamError, match=r"native.bilinear: z\[2\] holds"):
        native.bilinear(zb, 0.0, 0.0, 1.0, 1.0, xy[:1])
    uv = np.array([[0.0, 0.0], [1.0, 0.0], [bad, 1.0]])
    with pytest.raises(CitySeamError, match=r"native.mesh_domains: uv\[2\] holds"):
        native.mesh_domains(uv, np.ones(3), np.array([0, 3]), np.array([[0, 1], [1, 2], [2, 0]]), np.array([0, 3]),
                            np.array([1.0]), 0.3)
    with pytest.raises(CitySeamError, match="native.SizeField: points"):
        native.SizeField(np.array([[0.0, 0.0, bad]]), np.array([1.0]))
    assert native.bilinear(z, 0.0, 0.0, 1.0, 1.0, xy[:1]).tolist() == [0.0]  # finite input still goes through


def footprint_shp(folder):
    """one.shp in folder: one 20 m x 20 m building of 10 m (field H) at local (60..80, 60..80)."""
    from osgeo import ogr

    shp = str(folder / "one.shp")
    ds = ogr.GetDriverByName("ESRI Shapefile").CreateDataSource(shp)
    lyr = ds.CreateLayer("one", utm(), ogr.wkbPolygon)
    lyr.CreateField(ogr.FieldDefn("H", ogr.OFTReal))
    f = ogr.Feature(lyr.GetLayerDefn())
    x, y = X0 + 60, Y0 + 60
    f.SetGeometry(ogr.CreateGeometryFromWkt(f"POLYGON (({x} {y}, {x + 20} {y}, {x + 20} {y + 20}, {x} {y + 20}, "
                                            f"{x} {y}))"))
    f.SetField("H", 10.0)
    lyr.CreateFeature(f)
    ds = None
    return shp


def site(tmp_path, dem_path, **terrain):
    """A config: the building of :func:`footprint_shp` on dem_path ([terrain] margin 30 m)."""
    from cityseam import config

    shp = footprint_shp(tmp_path)
    t = {"dem": str(dem_path), "margin": 30.0}
    t.update(terrain)
    return config.from_dict({"footprints": {"path": shp, "height_field": "H"}, "terrain": t},
                            source=str(tmp_path / "site.toml"), base_dir=str(tmp_path))


def test_check_reads_a_good_dem_and_reports_the_ground(tmp_path):
    from cityseam import pipeline

    summary = pipeline.check(site(tmp_path, write(tmp_path / "g.tif")))
    assert summary["used"] == 1
    g = summary["ground"]
    assert g["source"].endswith("g.tif") and g["warped"] is False and g["resolution_m"] == 5.0
    assert 100.0 <= g["min"] < g["max"] <= 130.0


def _bad_dem(tmp_path, kind):
    if kind == "folder":
        (tmp_path / "dem_dir").mkdir()
        return tmp_path / "dem_dir"
    if kind == "random bytes":
        p = tmp_path / "random.tif"
        p.write_bytes(np.random.default_rng(5).integers(0, 256, 4000, dtype=np.uint8).tobytes())
        return p
    if kind == "shapefile":
        (tmp_path / "vec").mkdir()
        return footprint_shp(tmp_path / "vec")
    if kind == "no CRS":
        p = write(tmp_path / "nocrs.asc", driver="AAIGrid")
        os.remove(tmp_path / "nocrs.prj")
        return p
    if kind == "too small":  # covers the building but not the 30 m margin west of it
        return write(tmp_path / "small.tif", plane_grid()[:, 10:], gt=(X0 + 50.0, CELL, 0.0, Y0 + N * CELL, 0.0, -CELL))
    raise AssertionError(kind)


@pytest.mark.parametrize("kind,expect", [
    ("folder", "cannot read the DEM raster"), ("random bytes", "cannot read the DEM raster"),
    ("shapefile", "cannot read the DEM raster"), ("no CRS", "has no CRS"), ("too small", "does not cover")])
def test_check_refuses_a_dem_that_run_would_refuse(tmp_path, kind, expect):
    """FAULTS 22: check said "config OK" for all of these; run failed after writing the building exports."""
    from cityseam import pipeline

    work = tmp_path / "w"
    work.mkdir()
    dem_path = _bad_dem(work, kind)
    cfg = site(work, dem_path, **({"outside": "error"} if kind == "too small" else {}))  # "extend" continues it
    with pytest.raises(CitySeamError) as e:
        pipeline.check(cfg)
    assert expect in str(e.value) and os.path.basename(str(dem_path)) in str(e.value)


def test_check_refuses_a_band_the_dem_lacks(tmp_path):
    from cityseam import pipeline

    with pytest.raises(CitySeamError, match=r"g.tif: \[terrain\] band = 2 but the raster has 1 band"):
        pipeline.check(site(tmp_path, write(tmp_path / "g.tif"), band=2))


def test_a_terrain_extent_needing_too_many_triangles_is_refused_before_meshing(tmp_path):
    """FAULTS 18: margin = 1e9 ran out of memory after 14 s; flat ground, so no DEM coverage stops it."""
    from cityseam import pipeline

    cfg = site(tmp_path, "", margin=1e9)
    with pytest.raises(CitySeamError, match=r"would need at least 3.7e\+15 triangles at \[terrain\] max_edge = 50 m"):
        pipeline.check(cfg)
    assert pipeline.check(site(tmp_path, "", margin=1e3))["ground"]["source"] == "flat"
