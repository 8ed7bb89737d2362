"""Building heights measured from LiDAR points and from a DSM/DTM pair ([footprints] heights = "lidar" / "raster")."""
import json
import os

import laspy
import numpy as np
import pytest
from conftest import DATA, ROOT
from osgeo import gdal, osr

from cityseam import config
from cityseam.core.model import REPAIRED, USED, CitySeamError
from cityseam.core.tolerances import Tolerances
from cityseam.footprints.heights import GROUND_RING, GridIndex
from cityseam.footprints.load import REASONS, load_footprints, reason_code

TOL = Tolerances()
PROJECT = {"crs": "EPSG:28992", "precision": 0.001}
SAMPLE = os.path.join(ROOT, "samples", "delft")
DELFT = os.path.join(DATA, "delft")
LAZ = [os.path.join(SAMPLE, "ahn3_cropped_1.laz"), os.path.join(SAMPLE, "ahn3_cropped_2.laz")]
X0, Y0 = 85000.0, 447000.0  # RD New, so the test files carry a real CRS


def square(x, y, w, **props):
    ring = [[X0 + x, Y0 + y], [X0 + x + w, Y0 + y], [X0 + x + w, Y0 + y + w], [X0 + x, Y0 + y + w], [X0 + x, Y0 + y]]
    return {"type": "Feature", "properties": props, "geometry": {"type": "Polygon", "coordinates": [ring]}}


def write_geojson(path, feats):
    doc = {"type": "FeatureCollection", "crs": {"type": "name", "properties": {"name": "EPSG:28992"}},
           "features": feats}
    with open(path, "w") as fh:
        json.dump(doc, fh)
    return path


def fp_cfg(path, **kw):
    d = config.defaults()["footprints"]
    d.update(kw)
    d["path"] = path
    return d


def grid_points(x0, y0, w, step):
    """Points on a step grid strictly inside the square [x0, x0+w]^2 (local metres)."""
    xx, yy = np.meshgrid(np.arange(x0 + step / 2, x0 + w, step), np.arange(y0 + step / 2, y0 + w, step))
    return xx.ravel(), yy.ravel()


@pytest.fixture
def two_houses(tmp_path):
    """Two 10 m squares on a ground plane at z = 1: A's 101 roof points at z = 1 + 10.0 .. 1 + 20.0 (0.1 m apart),
    B's roof flat at z = 1 + 6, a 1 m square C with 3 roof points, ground points on a 0.5 m grid outside them."""
    xa, ya = grid_points(0, 0, 10, 1.0)  # 100 points: take the first 101 z values below over 101 points
    xa, ya = np.append(xa, 5.05), np.append(ya, 5.05)
    za = 1.0 + 10.0 + 0.1 * np.random.default_rng(1).permutation(101)
    xb, yb = grid_points(20, 0, 10, 1.0)
    zb = np.full(len(xb), 7.0)
    xc, yc = np.array([40.2, 40.5, 40.8]), np.array([0.5, 0.5, 0.5])
    zc = np.full(3, 5.0)
    gx, gy = np.meshgrid(np.arange(-10, 55, 0.5), np.arange(-10, 20, 0.5))
    gx, gy = gx.ravel(), gy.ravel()
    off = ~(((gx > -0.5) & (gx < 10.5) & (gy > -0.5) & (gy < 10.5)) |
            ((gx > 19.5) & (gx < 30.5) & (gy > -0.5) & (gy < 10.5)) |
            ((gx > 39.5) & (gx < 41.5) & (gy > -0.5) & (gy < 1.5)))
    gx, gy = gx[off], gy[off]
    gz = np.ones(len(gx))
    x = np.concatenate([xa, xb, xc, gx])
    y = np.concatenate([ya, yb, yc, gy])
    z = np.concatenate([za, zb, zc, gz])
    cls = np.concatenate([np.full(len(xa) + len(xb) + len(xc), 6), np.full(len(gx), 2)])
    path = str(tmp_path / "houses.las")
    header = laspy.LasHeader(point_format=1, version="1.2")
    header.scales, header.offsets = [0.001, 0.001, 0.001], [X0, Y0, 0.0]
    las = laspy.LasData(header)
    las.x, las.y, las.z = x + X0, y + Y0, z
    las.classification = cls.astype(np.uint8)
    las.write(path)
    feats = [square(0, 0, 10, id="A", h=3.0), square(20, 0, 10, id="B", h=3.0), square(40, 0, 1, id="C", h=4.5)]
    return path, write_geojson(str(tmp_path / "houses.geojson"), feats)


def by_id(fs):
    return {f.fid: f for f in fs.footprints}, {r.fid: r for r in fs.records}


def test_lidar_heights_are_the_roof_percentile_minus_the_ground_median(two_houses):
    las, geo = two_houses
    lidar = {**config.defaults()["lidar"], "path": [las], "crs": "EPSG:28992"}
    fs = load_footprints(fp_cfg(geo, id_field="id", heights="lidar", height_field="h", simplify=0), PROJECT, TOL,
                         lidar=lidar)
    fps, recs = by_id(fs)
    # A: z = 11.0 + 0.1 k, k = 0..100: P70 = 11.0 + 7.0 = 18.0, ground 1.0 -> 17.0 m
    assert fps["A"].top == pytest.approx(17.0, abs=1e-9)
    assert fps["B"].top == pytest.approx(6.0, abs=1e-9)
    assert recs["A"].status == USED and recs["A"].reasons == ["height from LiDAR: 17.00 m (101 points, P70)"]
    lidar["percentile"] = 50.0
    fs = load_footprints(fp_cfg(geo, id_field="id", heights="lidar", height_field="h", simplify=0), PROJECT, TOL,
                         lidar=lidar)
    assert by_id(fs)[0]["A"].top == pytest.approx(15.0, abs=1e-9)  # P50 = 16.0, minus the ground's 1.0


def test_a_footprint_with_too_few_points_falls_back_to_its_height_field_and_says_why(two_houses):
    las, geo = two_houses
    lidar = {**config.defaults()["lidar"], "path": [las], "crs": "EPSG:28992"}
    fs = load_footprints(fp_cfg(geo, id_field="id", heights="lidar", height_field="h", simplify=0), PROJECT, TOL,
                         lidar=lidar)
    fps, recs = by_id(fs)
    assert fps["C"].top == 4.5
    assert recs["C"].status == REPAIRED
    assert recs["C"].reasons == ["too few LiDAR points: 3 points inside (< [lidar] min_points 10); "
                                 "height_field 'h' used"]
    assert reason_code(recs["C"].reasons[0]) in REASONS
    fs = load_footprints(fp_cfg(geo, id_field="id", heights="lidar", default_height=2.5, simplify=0), PROJECT, TOL,
                         lidar=lidar)
    fps, recs = by_id(fs)
    assert fps["C"].top == 2.5 and "too few LiDAR points" in recs["C"].reasons[-1]
    assert any(r.startswith("default height used") for r in recs["C"].reasons)
    # no fallback at all: rejected, both reasons kept
    fs = load_footprints(fp_cfg(geo, id_field="id", heights="lidar", simplify=0), PROJECT, TOL, lidar=lidar)
    assert "C" not in by_id(fs)[0] and [reason_code(r) for r in by_id(fs)[1]["C"].reasons] == [
        "too few LiDAR points", "no height"]


def test_a_las_file_without_a_crs_needs_one_assigned_and_one_with_a_wkt_record_is_transformed(two_houses, tmp_path):
    las, geo = two_houses
    lidar = {**config.defaults()["lidar"], "path": [las]}
    with pytest.raises(CitySeamError, match="declares no CRS; set \\[lidar\\] crs"):
        load_footprints(fp_cfg(geo, id_field="id", heights="lidar", height_field="h"), PROJECT, TOL, lidar=lidar)
    # the same points declared in RD New by a WKT record, footprints in UTM 31N: moved, then measured
    data = laspy.read(las)
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(28992)
    data.header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(srs.ExportToWkt()))
    data.write(str(tmp_path / "wkt.las"))
    fs = load_footprints(fp_cfg(geo, id_field="id", heights="lidar", height_field="h", simplify=0),
                         {"crs": "EPSG:32631", "precision": 0.001}, TOL,
                         lidar={**lidar, "path": [str(tmp_path / "wkt.las")]})
    fps, recs = by_id(fs)
    assert fps["A"].top == pytest.approx(17.0, abs=0.2) and fps["B"].top == pytest.approx(6.0, abs=1e-6)


def write_tif(path, arr, x0, y0, cell, nodata=-9999.0):
    """A north-up Float32 GeoTIFF in RD New: arr[row, col], row 0 at the top (y0 is the top edge)."""
    ds = gdal.GetDriverByName("GTiff").Create(path, arr.shape[1], arr.shape[0], 1, gdal.GDT_Float32)
    ds.SetGeoTransform((x0, cell, 0, y0, 0, -cell))
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(28992)
    ds.SetProjection(srs.ExportToWkt())
    b = ds.GetRasterBand(1)
    b.SetNoDataValue(nodata)
    b.WriteArray(arr.astype(np.float32))
    ds = None
    return path


def test_raster_heights_are_the_dsm_percentile_inside_minus_the_dtm_median_around(tmp_path):
    # 1 m cells over [-10, 30] x [-10, 10] local; DTM 2.0 everywhere, DSM 2.0 + a 10 m square whose cells
    # hold 10 .. 19.9 (0.1 m steps) and a 0.5 m square (one cell centre inside: falls back)
    n = 40
    dtm = np.full((20, n), 2.0)
    dsm = dtm.copy()
    rows, cols = np.meshgrid(np.arange(5, 15), np.arange(10, 20), indexing="ij")  # x 0..10, y -5..5
    dsm[rows, cols] = 2.0 + 10.0 + 0.1 * np.arange(100).reshape(10, 10)
    dsm[0, 0] = -9999.0  # a nodata cell away from the houses
    top = Y0 + 10.0
    dsm_p = write_tif(str(tmp_path / "dsm.tif"), dsm, X0 - 10.0, top, 1.0)
    dtm_p = write_tif(str(tmp_path / "dtm.tif"), dtm, X0 - 10.0, top, 1.0)
    feats = [square(0, -5, 10, id="A"), square(15.2, 0.2, 0.5, id="S")]
    geo = write_geojson(str(tmp_path / "r.geojson"), feats)
    raster = {**config.defaults()["raster"], "dsm": dsm_p, "dtm": dtm_p}
    fs = load_footprints(fp_cfg(geo, id_field="id", heights="raster", default_height=3.0, simplify=0), PROJECT, TOL,
                         raster=raster)
    fps, recs = by_id(fs)
    # 100 cells 12.0 .. 21.9: P70 = 12.0 + 0.1 * 69.3 = 18.93, minus the DTM's 2.0
    assert fps["A"].top == pytest.approx(16.93, abs=1e-5)
    assert recs["A"].reasons == ["height from DSM/DTM: 16.93 m (100 cells, P70)"]
    assert fps["S"].top == 3.0 and recs["S"].reasons[-1] == (
        "too few DSM cells: 1 cells inside (< [raster] min_cells 10); default_height used")


def test_the_grid_index_finds_exactly_the_points_a_brute_force_finds():
    import shapely

    rng = np.random.default_rng(7)
    xy = rng.uniform(0, 100, (20000, 2))
    ix = GridIndex(xy, cell=7.0)
    poly = shapely.Polygon([(13, 9), (61, 20), (40, 77), (18, 50)]).difference(shapely.box(30, 30, 40, 40))
    shapely.prepare(poly)
    got = np.sort(ix.inside(poly))
    want = np.nonzero(shapely.contains_xy(poly, xy[:, 0], xy[:, 1]))[0]
    assert len(want) > 1000 and np.array_equal(got, want)
    assert len(ix.inside(shapely.box(200, 200, 210, 210))) == 0


def test_the_config_validates_the_lidar_and_raster_keys(tmp_path):
    geo = write_geojson(str(tmp_path / "a.geojson"), [square(0, 0, 10)])
    ok = config.from_dict({"footprints": {"path": geo, "heights": "lidar"},
                           "lidar": {"path": LAZ, "crs": "EPSG:28992"}})
    assert ok["lidar"]["path"] == LAZ and ok["lidar"]["classes"] == [6] and ok["lidar"]["percentile"] == 70.0
    with pytest.raises(config.ConfigError) as e:
        config.from_dict({"footprints": {"path": geo, "heights": "lidar"},
                          "lidar": {"path": ["nope.laz"], "percentile": 170, "classes": [6.5], "ground_classes": []},
                          "raster": {"min_cells": 0}})
    text = str(e.value)
    for msg in ("[lidar] path: 'nope.laz': file not found", "[lidar] percentile = 170: must be a percentile",
                "[lidar] classes = [6.5]: must be a list of whole numbers", "[lidar] ground_classes = []: must name",
                "[raster] min_cells = 0: must be > 0"):
        assert msg in text, msg
    with pytest.raises(config.ConfigError, match="heights = \"raster\": give \\[raster\\] dsm"):
        config.from_dict({"footprints": {"path": geo, "heights": "raster"}})
    with pytest.raises(config.ConfigError, match="give height_field"):
        config.from_dict({"footprints": {"path": geo}})


# ---------------------------------------------------------------------------------------------
# Delft: AHN3 LiDAR and BGT footprints, against 3dfier's LoD1 CityJSON of the same area

def reference_lod1():
    """{gml_id: (base z, top z)} of the Building solids of the 3dfier LoD1 CityJSON."""
    with open(os.path.join(DELFT, "delft_3dfier_lod1.city.json")) as fh:
        cj = json.load(fh)
    v = np.asarray(cj["vertices"], dtype=float) * cj["transform"]["scale"] + cj["transform"]["translate"]
    out = {}
    for oid, obj in cj["CityObjects"].items():
        if obj["type"] != "Building":
            continue
        (geom,) = [g for g in obj["geometry"] if g["type"] == "Solid"]
        idx = [i for shell in geom["boundaries"] for face in shell for ring in face for i in ring]
        out[oid] = (v[idx, 2].min(), v[idx, 2].max())
    return out


@pytest.fixture(scope="module")
def delft():
    cfg = config.load(os.path.join(SAMPLE, "delft.toml"))
    tol = Tolerances.from_precision(cfg["project"]["precision"])
    ref = reference_lod1()

    rasters = {"dsm": os.path.join(DELFT, "delft_dsm_0p5m_max_allpoints.tif"),
               "dtm": cfg["terrain"]["dem"]}

    def run(mode, **kw):
        section = {**cfg[mode], **(rasters if mode == "raster" else {}), **kw}
        fs = load_footprints({**cfg["footprints"], "heights": mode}, cfg["project"], tol,
                             **{mode: section})
        return fs, ref
    return run


def compare(fs, ref):
    """(our heights, reference heights, our grounds-from-reasons) for the footprints matched by gml_id."""
    tops = {f.fid: f.top for f in fs.footprints}
    ids = sorted(set(tops) & set(ref))
    return np.array([tops[i] for i in ids]), np.array([ref[i][1] - ref[i][0] for i in ids]), ids


def test_delft_lidar_heights_match_the_lod1_cityjson_at_its_own_statistic(delft):
    # 3dfier lifted these roofs from the points within 3 m of the outline's vertices (walls, eaves,
    # class 1 included), which sits near the 10th percentile of the roof points inside; at P10 the
    # per-footprint heights agree within 1 m (median); at the default P70 the roofs are higher for almost all
    fs, ref = delft("lidar", percentile=10.0)
    ours, theirs, ids = compare(fs, ref)
    assert len(ids) == 160
    assert all(r.status != "rejected" and reason_code(r.reasons[0]) == "height from LiDAR" for r in fs.records)
    assert np.median(np.abs(ours - theirs)) < 1.0
    assert np.corrcoef(ours, theirs)[0, 1] > 0.7
    fs70, _ = delft("lidar")
    ours70, _, _ = compare(fs70, ref)
    assert np.mean(ours70 > theirs) > 0.95 and np.median(ours70 - theirs) > 2.0


def test_delft_dsm_dtm_heights_match_the_lod1_cityjson_and_the_lidar_ones(delft):
    fs, ref = delft("raster", percentile=10.0)
    ours, theirs, ids = compare(fs, ref)
    assert len(ids) == 160
    assert np.median(np.abs(ours - theirs)) < 1.0
    lid, _, lid_ids = compare(delft("lidar")[0], ref)
    ras, _, ras_ids = compare(delft("raster")[0], ref)
    assert lid_ids == ras_ids
    assert np.median(np.abs(lid - ras)) < 0.5  # P70 from the 0.5 m grid vs from the points


def test_delft_ground_ring_matches_the_lod1_bases(delft):
    from cityseam.footprints.heights import measure_features
    from cityseam.ingest.vector import read_features

    cfg = config.load(os.path.join(SAMPLE, "delft.toml"))
    tol = Tolerances.from_precision(cfg["project"]["precision"])
    rr = read_features(cfg["footprints"], cfg["project"], tol)
    ms = measure_features(rr.raw, "lidar", cfg["lidar"], None, rr.frame.crs_wkt, tol.min_edge, tol.max_height)
    ref = reference_lod1()
    d = [m.ground - ref[f.fid][0] for f, m in zip(rr.raw, ms)]
    assert len(d) == 160 and np.median(np.abs(d)) < 0.25  # both: class 2/9 points around the footprint
    assert GROUND_RING == (1.0, 3.0)
