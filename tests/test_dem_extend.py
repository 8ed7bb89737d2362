"""DEMs smaller than the terrain extent: [terrain] outside = "extend" (default) or "error".

Hand case: an ESRI ASCII grid of 8 x 6 cells of 5 m (EPSG:26914) whose cell centres hold the plane
z = 100 + 0.5 x + 0.25 y (local x, y from X0, Y0; every value a binary fraction, so exact in float32),
covering local [40, 80] x [30, 60] (1200 m2) in the middle of the extent [0, 120] x [0, 90] (10800 m2).
Its cell centres span [42.5, 77.5] x [32.5, 57.5]; beyond them the ground is the nearest edge cell's.
"""
import logging
import textwrap

import numpy as np
import pytest
from conftest import OKC_SHP

from cityseam import config, pipeline
from cityseam.core.model import CitySeamError, Footprint, Frame
from cityseam.core.tolerances import Tolerances
from cityseam.domain import EasedGround
from cityseam.ingest.dem import building_coverage, load_ground

X0, Y0 = 634000.0, 3925000.0
TOL = Tolerances()
A, B = 0.5, 0.25  # the plane's slopes (m/m)
EXTENT = (0.0, 0.0, 120.0, 90.0)
CX, CY = (42.5, 77.5), (32.5, 57.5)  # the DEM's outermost cell centres (local)


def plane(x, y):
    return 100.0 + A * np.asarray(x) + B * np.asarray(y)


def utm():
    from osgeo import osr

    s = osr.SpatialReference()
    s.ImportFromEPSG(26914)
    return s


def frame():
    return Frame(crs_wkt=utm().ExportToWkt(), crs_name="NAD83 / UTM zone 14N", origin=(X0, Y0), epsg=26914)


def write_asc(path, x_ll, y_ll, nx, ny, cell, z_of, nodata_cells=()):
    """An ESRI ASCII grid (+ .prj) whose lower-left corner is local (x_ll, y_ll); z_of(x, y) at the centres."""
    rows = []
    for r in range(ny):  # row 0 is the north row
        y = y_ll + (ny - 0.5 - r) * cell
        vals = []
        for c in range(nx):
            x = x_ll + (c + 0.5) * cell
            vals.append("-9999" if (r, c) in nodata_cells else repr(float(z_of(x, y))))
        rows.append(" ".join(vals))
    path.write_text(f"ncols {nx}\nnrows {ny}\nxllcorner {X0 + x_ll!r}\nyllcorner {Y0 + y_ll!r}\ncellsize {cell!r}\n"
                    "NODATA_value -9999\n" + "\n".join(rows) + "\n")
    path.with_suffix(".prj").write_text(utm().ExportToWkt())
    return str(path)


@pytest.fixture
def small_dem(tmp_path):
    return write_asc(tmp_path / "middle.asc", 40.0, 30.0, 8, 6, 5.0, plane)


def terrain(dem, **kw):
    return {"dem": dem, "band": 1, "crs": "", **kw}


def square(fid, x0, y0, size=10.0):
    shell = np.array([[x0, y0], [x0 + size, y0], [x0 + size, y0 + size], [x0, y0 + size]])
    return Footprint(fid=fid, building_id=fid, shell=shell, holes=[], base=0.0, top=10.0)


def test_inside_the_dem_the_ground_is_the_plane_exactly(small_dem):
    g = load_ground(terrain(small_dem), frame(), EXTENT, TOL)
    rng = np.random.default_rng(5)
    xy = np.c_[rng.uniform(*CX, 500), rng.uniform(*CY, 500)]
    assert np.allclose(g.sample(xy), plane(xy[:, 0], xy[:, 1]), rtol=0.0, atol=1e-9)
    assert g.report["outside"] == "extend"


def test_outside_the_dem_the_ground_is_the_nearest_edge_value_without_a_jump(small_dem):
    """Beyond the outermost centres the height is the plane at the nearest point of the centres' box; along a
    line from the DEM's middle to the extent's corner, consecutive samples h apart differ by at most
    h (A + B) (the plane's steepest change over h along any direction is h sqrt(A^2 + B^2) <= h (A + B))."""
    g = load_ground(terrain(small_dem), frame(), EXTENT, TOL)
    xy = np.array([[100.0, 45.0], [0.0, 45.0], [60.0, 90.0], [60.0, 0.0], [120.0, 90.0], [0.0, 0.0], [-500, 7e3]])
    near = np.c_[np.clip(xy[:, 0], *CX), np.clip(xy[:, 1], *CY)]
    assert np.allclose(g.sample(xy), plane(near[:, 0], near[:, 1]), rtol=0.0, atol=1e-9)
    h = 0.05
    t = np.arange(0.0, 1.0 + 1e-12, h / np.hypot(60.0, 45.0))
    line = np.c_[60.0 + 60.0 * t, 45.0 + 45.0 * t]
    steps = np.abs(np.diff(g.sample(line)))
    assert steps.max() <= h * (A + B) + 1e-9
    # the grid is the DEM's 8 x 6 cells, however far the extent reaches: nothing is allocated for the rest
    assert g.z.shape == (6, 8)
    far = load_ground(terrain(small_dem), frame(), (-1e5, -1e5, 1e5, 1e5), TOL)
    assert far.z.shape == (6, 8)
    assert far.report["covered_extent_fraction"] == pytest.approx(1200.0 / 4e10, rel=1e-6)


def test_the_domains_flat_ring_is_flat_and_meets_the_extended_ground_without_a_step(small_dem):
    """Domain = the extent, flat_margin 10 m: within 10 m of the edge the height is z_flat, the mean of the
    extended ground along the ring 20 m in; from the DEM to the edge the eased ground changes over a step h
    by at most h (A + B + 1.5 / margin x (zmax - zmin)): the smoothstep's steepest slope is 1.5 / margin,
    times the largest |z - z_flat|, at most the range of the DEM's values (A 35 + B 25 = 23.75 m)."""
    from types import SimpleNamespace

    g = load_ground(terrain(small_dem), frame(), EXTENT, TOL)
    boundary = np.array([[0.0, 0.0], [120.0, 0.0], [120.0, 90.0], [0.0, 90.0]])
    spec = SimpleNamespace(boundary=boundary, flat_margin=10.0, z_flat=None)
    eased = EasedGround(g, spec)
    ring = np.array([[20.0 + 80.0 * s, 20.0] for s in np.linspace(0, 1, 161)]
                    + [[100.0, 20.0 + 50.0 * s] for s in np.linspace(0, 1, 101)])
    zr = g.sample(ring)
    zmin, zmax = plane(CX[0], CY[0]), plane(CX[1], CY[1])
    assert zmin <= eased.z_flat <= zmax and spec.z_flat == eased.z_flat
    assert zr.min() - 1e-9 <= eased.z_flat <= zr.max() + 1e-9  # from the extended ground, not from the DEM alone
    rng = np.random.default_rng(2)
    edge = np.r_[np.c_[rng.uniform(0, 120, 300), rng.uniform(0, 10, 300)],
                 np.c_[rng.uniform(110, 120, 300), rng.uniform(0, 90, 300)]]
    assert np.all(eased.sample(edge) == eased.z_flat)
    h = 0.05
    for end in ([120.0, 45.0], [0.0, 90.0], [60.0, 0.0]):
        n = int(np.hypot(end[0] - 60.0, end[1] - 45.0) / h) + 1
        line = np.c_[np.linspace(60.0, end[0], n), np.linspace(45.0, end[1], n)]
        step = np.hypot(*(line[1] - line[0]))
        z = eased.sample(line)
        assert np.abs(np.diff(z)).max() <= step * (A + B + 1.5 / 10.0 * (zmax - zmin)) + 1e-9
        assert z[-1] == eased.z_flat


def test_the_covered_fraction_of_the_extent_counts_the_dems_valid_cells(tmp_path, small_dem):
    """1200 / 10800 = 1/9 of the extent; with one nodata cell (25 m2, filled) 1175 / 10800; an extent the DEM
    covers whole: 1."""
    g = load_ground(terrain(small_dem), frame(), EXTENT, TOL)
    assert g.report["covered_extent_fraction"] == pytest.approx(1.0 / 9.0, abs=1e-6)
    holed = write_asc(tmp_path / "holed.asc", 40.0, 30.0, 8, 6, 5.0, plane, nodata_cells={(2, 3)})
    g2 = load_ground(terrain(holed), frame(), EXTENT, TOL)
    assert g2.report["nodata_filled"] == 1
    assert g2.report["covered_extent_fraction"] == pytest.approx(1175.0 / 10800.0, abs=1e-6)
    inner = load_ground(terrain(small_dem), frame(), (45.0, 35.0, 75.0, 55.0), TOL)
    assert inner.report["covered_extent_fraction"] == 1.0
    # the half of the extent [40, 100] x [30, 60] west of x = 80 (a third of each cell row at the edge)
    half = load_ground(terrain(small_dem), frame(), (40.0, 30.0, 100.0, 60.0), TOL)
    assert half.report["covered_extent_fraction"] == pytest.approx(40.0 / 60.0, abs=1e-9)


def test_the_covered_fraction_of_the_buildings_and_who_stands_on_extended_ground(tmp_path, small_dem, caplog):
    """Three 10 x 10 m buildings: inside the DEM, across its east edge (x 75..85: half on it), outside it:
    (100 + 50) / 300 = 0.5 of the area is covered; the second and third are named in the warning."""
    g = load_ground(terrain(small_dem), frame(), EXTENT, TOL)
    fps = [square("inside", 50.0, 40.0), square("across", 75.0, 40.0), square("outside", 100.0, 70.0)]
    with caplog.at_level(logging.WARNING, logger="cityseam.ingest.dem"):
        cov = building_coverage(g, fps, TOL)
    assert cov["covered_buildings_fraction"] == pytest.approx(0.5, abs=1e-9)
    assert cov["buildings_on_extended_ground"] == 2
    assert cov["buildings_on_extended_ground_ids"] == ["across", "outside"]
    assert len(cov["warnings"]) == 1 and "across, outside" in cov["warnings"][0]
    assert "across, outside" in caplog.text
    # all on the DEM: fraction 1, no warning
    ok = building_coverage(g, [square("a", 45.0, 35.0), square("b", 60.0, 45.0, 15.0)], TOL)
    assert ok == {"covered_buildings_fraction": 1.0, "buildings_on_extended_ground": 0,
                  "buildings_on_extended_ground_ids": []}
    # a building on a nodata cell (filled, not measured) stands on extended ground too: row 2, col 3 of the
    # grid is x 55..60, y 45..50; the building 55..65 x 45..55 has a quarter on it
    holed = write_asc(tmp_path / "holed.asc", 40.0, 30.0, 8, 6, 5.0, plane, nodata_cells={(2, 3)})
    gh = load_ground(terrain(holed), frame(), EXTENT, TOL)
    cov = building_coverage(gh, [square("hole", 55.0, 45.0)], TOL)
    assert cov["buildings_on_extended_ground_ids"] == ["hole"]
    assert cov["covered_buildings_fraction"] == pytest.approx(0.75, abs=1e-9)


def test_the_warning_lists_at_most_20_buildings(small_dem):
    g = load_ground(terrain(small_dem), frame(), EXTENT, TOL)
    fps = [square(f"b{k:02d}", 90.0 + (k % 5) * 5.0, 5.0 * (k // 5), 4.0) for k in range(25)]
    cov = building_coverage(g, fps, TOL)
    assert cov["buildings_on_extended_ground"] == 25
    assert cov["buildings_on_extended_ground_ids"] == [f"b{k:02d}" for k in range(20)]
    assert "and 5 more" in cov["warnings"][0] and "b20" not in cov["warnings"][0]


def test_flat_ground_reports_no_coverage():
    g = load_ground({"dem": "", "flat_elevation": 3.0}, frame(), EXTENT, TOL)
    assert building_coverage(g, [square("a", 0.0, 0.0)], TOL) == {}
    assert "covered_extent_fraction" not in g.report


def test_outside_error_still_refuses_an_uncovered_extent(small_dem):
    with pytest.raises(CitySeamError) as e:
        load_ground(terrain(small_dem, outside="error"), frame(), EXTENT, TOL)
    msg = str(e.value)
    assert "middle.asc" in msg and "does not cover the terrain extent" in msg
    assert "west of x = 634040.0" in msg and "east of x = 634080.0" in msg and "north of y = 3925060.0" in msg
    g = load_ground(terrain(small_dem, outside="error"), frame(), (45.0, 35.0, 75.0, 55.0), TOL)
    assert g.report["covered_extent_fraction"] == 1.0 and g.report["outside"] == "error"


def test_a_dem_that_misses_the_extent_entirely_and_a_bad_value_are_errors(small_dem):
    with pytest.raises(CitySeamError, match="middle.asc: the DEM does not overlap the terrain extent"):
        load_ground(terrain(small_dem), frame(), (500.0, 500.0, 600.0, 600.0), TOL)
    with pytest.raises(CitySeamError, match=r"\[terrain\] outside = 'clamp'"):
        load_ground(terrain(small_dem, outside="clamp"), frame(), EXTENT, TOL)
    with pytest.raises(CitySeamError, match="outside"):
        config.from_dict({"footprints": {"path": OKC_SHP}, "terrain": {"outside": "clamp"}}, source="t.toml")


def test_a_warped_dem_smaller_than_the_extent_extends_too():
    """tests/data/terrain/plane_4326.tif: the fixture plane on a lon/lat grid over about local [-30, 90] x
    [-30, 80] (the plane z = 100 + 0.5 x + 0.25 y); the extent [-100, 160] x [-100, 150] is five times larger."""
    import os

    from conftest import DATA

    dem = os.path.join(DATA, "terrain", "plane_4326.tif")
    g = load_ground(terrain(dem), frame(), (-100.0, -100.0, 160.0, 150.0), TOL)
    assert g.report["warped"] is True
    assert g.report["covered_extent_fraction"] == pytest.approx(120.0 * 110.0 / (260.0 * 250.0), rel=0.03)
    assert g.z.size < 1.2 * (120 + 4 * g.dx) * (110 + 4 * g.dy) / (g.dx * g.dy)  # the DEM's part only
    xy = np.array([[0.0, 0.0], [50.0, 40.0]])
    assert np.allclose(g.sample(xy), plane(xy[:, 0], xy[:, 1]), atol=0.1)
    line = np.c_[np.linspace(30.0, 160.0, 2601), np.full(2601, 25.0)]
    assert np.abs(np.diff(g.sample(line))).max() <= 0.05 * (A + B) + 0.02
    with pytest.raises(CitySeamError, match="does not cover"):
        load_ground(terrain(dem, outside="error"), frame(), (-100.0, -100.0, 160.0, 150.0), TOL)


# --- through the pipeline: OKC footprints clipped small, a DEM of their box only, the COST 732 domain ---

CLIP = [634200, 3925700, 634400, 3925900]


def _okc_cfg(tmp_path, dem):
    p = tmp_path / "okcsmall.toml"
    p.write_text(textwrap.dedent(f"""
        [footprints]
        path = "{OKC_SHP}"
        height_field = "AVGHT_M"
        clip = {CLIP}
        [terrain]
        dem = "{dem}"
        near_edge = 8.0
        max_edge = 60.0
        [domain]
        enabled = true
        [mesh]
        building_size = 16.0
        terrain_size = 40.0
        max_size = 150.0
        formats = ["vtu"]
        [case]
        enabled = false
        [output]
        formats = ["stl"]
    """))
    return config.load(str(p))


def _slope(x, y):  # a gentle slope (local frame of the DEM writer: X0, Y0)
    return 350.0 + 0.02 * np.asarray(x) - 0.01 * np.asarray(y)


def _footprints(tmp_path):
    cfg = _okc_cfg(tmp_path, "")
    return pipeline.stage_footprints(cfg, pipeline.tolerances(cfg))


def test_a_run_on_a_dem_covering_only_the_buildings_succeeds_without_the_warning(tmp_path, caplog):
    fset = _footprints(tmp_path)
    pts = np.concatenate([fp.shell for fp in fset.footprints]) + np.asarray(fset.frame.origin)[:2]
    x_ll, y_ll = np.floor(pts.min(axis=0) - 20.0 - np.array([X0, Y0]))
    nx, ny = (np.ceil((pts.max(axis=0) + 20.0 - np.array([X0, Y0]) - [x_ll, y_ll]) / 10.0)).astype(int)
    dem = write_asc(tmp_path / "buildings_only.asc", x_ll, y_ll, nx, ny, 10.0, _slope)
    with caplog.at_level(logging.WARNING):
        res = pipeline.run(_okc_cfg(tmp_path, dem), str(tmp_path / "out"))
    ground = res.report["surface"]["ground"]
    assert res.report["status"] == "ok"
    assert ground["outside"] == "extend"
    assert 0.0 < ground["covered_extent_fraction"] < 0.2  # the domain is far larger than the buildings' box
    assert ground["covered_buildings_fraction"] == 1.0 and ground["buildings_on_extended_ground"] == 0
    assert "warnings" not in ground and "no data" not in caplog.text
    assert res.report["mesh"]["tetrahedra"] > 0
    # the terrain within flat_margin of the domain's edge lies at z_flat, which is a height of the DEM's edge
    import shapely

    spec, surf = res.site.spec, res.site.surface
    d = shapely.distance(shapely.Polygon(spec.boundary).exterior, shapely.points(surf.vertices[:, :2]))
    ring = d < spec.flat_margin - 1e-6
    assert spec.flat_margin > 0 and ring.sum() > 10
    assert np.allclose(surf.vertices[ring, 2], spec.z_flat, rtol=0.0, atol=1e-6)
    assert ground["min"] <= spec.z_flat <= ground["max"]
    with pytest.raises(CitySeamError, match="does not cover the terrain extent"):
        cfg = _okc_cfg(tmp_path, dem)
        cfg.data["terrain"]["outside"] = "error"
        pipeline.run(cfg, str(tmp_path / "out2"))


def test_a_run_on_a_dem_cut_through_a_building_warns_and_names_it(tmp_path, caplog):
    """The DEM ends at the centre of the largest building: that building and every one east of the cut stand
    on extended ground, every one west of it does not."""
    import shapely

    fset = _footprints(tmp_path)
    origin = np.asarray(fset.frame.origin)[:2]
    polys = {}
    for fp in fset.footprints:
        polys.setdefault(fp.building_id, []).append(shapely.Polygon(fp.shell + origin - [X0, Y0], fp.holes))
    shapes = {bid: shapely.union_all(p) for bid, p in polys.items()}
    big = max(shapes, key=lambda b: shapes[b].area)
    cut = round(shapes[big].centroid.x / 10.0) * 10.0  # a cell edge through the building
    assert shapes[big].bounds[0] < cut - 1.0 and shapes[big].bounds[2] > cut + 1.0
    lo = np.floor(np.min([s.bounds[:2] for s in shapes.values()], axis=0) / 10.0) * 10.0 - 20.0
    hi = np.max([s.bounds[3] for s in shapes.values()]) + 20.0
    nx, ny = int((cut - lo[0]) / 10.0), int(np.ceil((hi - lo[1]) / 10.0))
    dem = write_asc(tmp_path / "cut.asc", lo[0], lo[1], nx, ny, 10.0, _slope)
    with caplog.at_level(logging.WARNING):
        res = pipeline.run(_okc_cfg(tmp_path, dem), str(tmp_path / "out"))
    ground = res.report["surface"]["ground"]
    east = sorted(b for b, s in shapes.items() if s.bounds[2] > cut + 1e-3)
    assert res.report["status"] == "ok"
    assert big in ground["buildings_on_extended_ground_ids"]
    assert ground["buildings_on_extended_ground"] == len(east)
    assert set(ground["buildings_on_extended_ground_ids"]) <= set(east)
    covered = sum(s.intersection(shapely.box(-1e9, -1e9, cut, 1e9)).area for s in shapes.values())
    total = shapely.union_all(list(shapes.values())).area
    assert ground["covered_buildings_fraction"] == pytest.approx(covered / total, abs=1e-6)
    assert any(big in w and "no data" in w for w in ground["warnings"])
    assert big in caplog.text and "no data" in caplog.text
