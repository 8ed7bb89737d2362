"""DEM ingest: ASCII grid, EHdr, GeoTIFF; band choice, nodata filling, CRS assign/warp, coverage errors.

Fixtures: tests/data/terrain (regenerate with tests/data/terrain/make_fixtures.py). Every grid
holds the plane z = 100 + 0.5 (x - X0) + 0.25 (y - Y0) (EPSG:26914), so bilinear samples are exact.
"""
import os

import numpy as np
import pytest
from conftest import DATA, SAMPLES

from cityseam.core.model import CitySeamError, Frame
from cityseam.core.tolerances import Tolerances
from cityseam.ingest.dem import FlatGround, Ground, load_ground

T = os.path.join(DATA, "terrain")
X0, Y0 = 634000.0, 3925000.0
TOL = Tolerances()


def plane(x, y):
    return 100.0 + 0.5 * (x - X0) + 0.25 * (y - Y0)


def utm_frame(origin=(634000.0, 3925000.0)):
    from osgeo import osr

    s = osr.SpatialReference()
    s.ImportFromEPSG(26914)
    return Frame(crs_wkt=s.ExportToWkt(), crs_name="NAD83 / UTM zone 14N", origin=origin, epsg=26914)


def cfg(dem="", **kw):
    c = {"dem": os.path.join(T, dem) if dem else "", "band": 1, "crs": "", "flat_elevation": 0.0}
    c.update(kw)
    return c


def test_flat_ground_when_no_dem():
    g = load_ground(cfg(flat_elevation=12.5), utm_frame(), (0, 0, 10, 10), TOL)
    assert isinstance(g, FlatGround)
    assert np.all(g.sample(np.array([[0.0, 0.0], [5.0, 7.0]])) == 12.5)
    assert g.report["source"] == "flat" and g.report["nodata_filled"] == 0


@pytest.mark.parametrize("shape", [(37, 53), (1, 9), (8, 1), (1, 1)])
def test_the_compiled_sampler_gives_the_numpy_samplers_bits(shape):
    """Inside, outside (clamped to the edge values) and on cell centres; single-row and
    single-column grids included. The plane's corners are checked by hand."""
    rng = np.random.default_rng(3)
    g = Ground(z=rng.normal(0.0, 10.0, shape), x0=3.0, y0=-2.0, dx=10.0, dy=7.5)
    xy = np.r_[rng.uniform(-50.0, 600.0, (5000, 2)), [[3.0, -2.0], [13.0, 5.5], [-1e6, 1e6]]]
    assert np.array_equal(g.sample(xy, engine="native"), g.sample(xy, engine="numpy"))
    p = Ground(z=np.array([[0.0, 1.0], [2.0, 3.0]]), x0=0.0, y0=0.0, dx=1.0, dy=1.0)
    q = np.array([[0.5, 0.5], [0.0, 1.0], [1.0, 0.0], [0.25, 0.0], [9.0, 9.0]])
    assert p.sample(q, engine="native").tolist() == [1.5, 2.0, 1.0, 0.25, 3.0]


@pytest.mark.parametrize("name", ["plane.asc", "plane.bil", "plane_aig"])
def test_plane_sampled_exactly_in_local_frame(name):
    frame = utm_frame(origin=(634010.0, 3925005.0))
    g = load_ground(cfg(name), frame, (0.0, 0.0, 40.0, 30.0), TOL)
    assert isinstance(g, Ground)
    rng = np.random.default_rng(1)
    # bilinear interpolation of a plane is exact
    xy = np.c_[rng.uniform(0.0, 40.0, 200), rng.uniform(0.0, 30.0, 200)]  # inside the extent asked for
    z = g.sample(xy)
    assert np.allclose(z, plane(xy[:, 0] + 634010.0, xy[:, 1] + 3925005.0), atol=1e-3)
    assert g.report["resolution_m"] == 5.0
    assert g.report["crs"].startswith("NAD83") or g.report["crs"] == "EPSG:26914"
    assert g.report["nodata_filled"] == 0
    assert g.report["min"] <= g.report["max"]


def test_binary_arc_grid_folder_is_read_through_gdal():
    """The AIG coverage folder (ESRI binary ARC Grid) opens as a folder, with its prj.adf CRS."""
    from osgeo import gdal

    ds = gdal.Open(os.path.join(T, "plane_aig"))
    assert ds.GetDriver().ShortName == "AIG"
    g = load_ground(cfg("plane_aig"), utm_frame(), (0.0, 0.0, 60.0, 50.0), TOL)
    assert g.report["warped"] is False and g.report["resolution_m"] == 5.0
    assert np.isclose(g.sample(np.array([[32.5, 12.5]]))[0], plane(X0 + 32.5, Y0 + 12.5), atol=1e-4)


def test_clipped_to_the_extent():
    g = load_ground(cfg("plane.asc"), utm_frame(), (10.0, 10.0, 20.0, 20.0), TOL)
    ny, nx = g.z.shape
    assert nx < 12 and ny < 10  # a window, not the whole raster
    x0, y0, x1, y1 = g.extent
    assert x0 <= 10.0 and y0 <= 10.0 and x1 >= 20.0 and y1 >= 20.0


def test_uncovered_extent_is_an_error_naming_file_and_extent():
    """With [terrain] outside = "error"; the default "extend" is tested in test_dem_extend.py."""
    with pytest.raises(CitySeamError) as e:
        load_ground(cfg("plane.asc", outside="error"), utm_frame(), (-100.0, 0.0, 40.0, 30.0), TOL)
    msg = str(e.value)
    assert "plane.asc" in msg and "does not cover" in msg and "west of x = 634000.0" in msg


def test_nodata_filled_from_neighbours_and_counted():
    g = load_ground(cfg("holes.asc"), utm_frame(), (0.0, 0.0, 60.0, 50.0), TOL)
    assert g.report["nodata_filled"] == 4
    assert np.all(np.isfinite(g.z)) and g.z.min() > 90.0  # never a -9999 spike
    # the filled cells lie between their neighbours' values (interpolation, not extrapolation)
    ref = load_ground(cfg("plane.asc"), utm_frame(), (0.0, 0.0, 60.0, 50.0), TOL)
    assert np.max(np.abs(g.z - ref.z)) < 4.0
    assert np.count_nonzero(np.abs(g.z - ref.z) > 1e-4) <= 4


def test_missing_crs_is_an_error_unless_assigned():
    with pytest.raises(CitySeamError, match="has no CRS"):
        load_ground(cfg("noprj.asc"), utm_frame(), (0.0, 0.0, 40.0, 30.0), TOL)
    g = load_ground(cfg("noprj.asc", crs="EPSG:26914"), utm_frame(), (0.0, 0.0, 40.0, 30.0), TOL)
    assert np.isclose(g.sample(np.array([[20.0, 20.0]]))[0], plane(X0 + 20, Y0 + 20), atol=1e-3)
    assert g.report["warped"] is False


def test_crs_mismatch_is_warped_to_the_project_crs():
    g = load_ground(cfg("plane_4326.tif"), utm_frame(), (0.0, 0.0, 60.0, 50.0), TOL)
    assert g.report["warped"] is True
    xy = np.array([[5.0, 5.0], [30.0, 25.0], [55.0, 45.0]])
    # lon/lat grid (~0.2 m cells) resampled bilinearly twice: the plane within a few cm
    assert np.allclose(g.sample(xy), plane(xy[:, 0] + X0, xy[:, 1] + Y0), atol=0.1)


def test_band_choice_and_bad_band():
    g = load_ground(cfg("plane_4326.tif", band=2), utm_frame(), (0.0, 0.0, 60.0, 50.0), TOL)
    assert np.isclose(g.sample(np.array([[30.0, 25.0]]))[0], plane(X0 + 30, Y0 + 25) + 1000, atol=0.1)
    with pytest.raises(CitySeamError, match="band = 3"):
        load_ground(cfg("plane_4326.tif", band=3), utm_frame(), (0.0, 0.0, 60.0, 50.0), TOL)


def test_unreadable_dem_names_the_file(tmp_path):
    p = tmp_path / "broken.asc"
    p.write_text("not a grid\n")
    with pytest.raises(CitySeamError, match="broken.asc"):
        load_ground({"dem": str(p), "band": 1, "crs": ""}, utm_frame(), (0, 0, 1, 1), TOL)


def test_okc_constructed_terrain_covers_the_site_with_margin():
    """The OKC sample grid: 10 m, EPSG:26914, 29 m NW-SE drop over the buildings, >= 2 km margin."""
    dem = os.path.join(SAMPLES, "okc", "okc_terrain.asc")
    frame = utm_frame(origin=(634173.26, 3925360.47))
    w, h = 635267.26 - 634173.26, 3926500.04 - 3925360.47
    g = load_ground({"dem": dem, "band": 1, "crs": ""}, frame, (-2000.0, -2000.0, w + 2000.0, h + 2000.0), TOL)
    assert g.report["resolution_m"] == 10.0
    nw, se = g.sample(np.array([[0.0, h], [w, 0.0]]))
    assert abs((nw - se) - 29.0) < 0.3
