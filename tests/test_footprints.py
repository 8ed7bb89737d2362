"""Footprint validation and repair: one fixture per rule, exact areas and heights, real data accounting."""
import json
import os

import numpy as np
import pytest
import shapefile
import shapely

from conftest import DATA, OKC_SHP, ROOT
from cityseam import config
from cityseam.footprints.load import (REASONS, FootprintSet, load_footprints, reason_code, validate,
                                 write_rejected_geojson)
from cityseam.core.geometry import ring_area
from cityseam.core.model import REJECTED, REPAIRED, USED, CitySeamError, Frame, RawFeature
from cityseam.ingest.vector import ReadResult, read_features
from cityseam.core.tolerances import Tolerances

FIX = os.path.join(DATA, "footprints")
RULES = os.path.join(FIX, "rules.geojson")
HELSINKI = os.path.join(DATA, "helsinki", "Helsinki.osm.pbf")
BOSTON = os.path.join(DATA, "boston", "boston_buildings_utm19n.gpkg")
TOL = Tolerances()
PROJECT = {"crs": "", "precision": 0.001}


def fp(path, **kw):
    d = config.defaults()["footprints"]
    d.update(kw)
    d["path"] = path
    return d


def load(path, **kw) -> FootprintSet:
    return load_footprints(fp(path, **kw), PROJECT, TOL)


def rules(**kw):
    kw.setdefault("height_field", "h")
    return load(RULES, base_field="base", floors_field="floors", building_id_field="bid", **kw)


def rec_by_name(fs):
    return {r.attributes["name"]: r for r in fs.records}


def area(f):
    return ring_area(f.shell) + sum(ring_area(h) for h in f.holes)


def check_invariants(fs: FootprintSet, tol=TOL):
    """Shell CCW open, holes CW open, on the snap grid, valid, inside; base < top."""
    for f in fs.footprints:
        assert f.shell.shape[1] == 2 and len(f.shell) >= 3
        assert ring_area(f.shell) > 0, f.key
        assert not np.array_equal(f.shell[0], f.shell[-1])
        for h in f.holes:
            assert ring_area(h) < 0 and not np.array_equal(h[0], h[-1])
        for r in [f.shell] + f.holes:
            k = r / tol.precision
            assert np.abs(k - np.round(k)).max() < 1e-6, f.key
        assert shapely.Polygon(f.shell, f.holes).is_valid, f.key
        assert 0 <= f.base < f.top <= tol.max_height


# ---------------------------------------------------------------- one fixture per rule

RULE_NAMES = [json.loads(line.rstrip(",\n"))["properties"]["name"]
              for line in open(RULES) if line.startswith('{"type": "Feature"')]


@pytest.fixture(scope="module")
def rules_set():
    return rules()


@pytest.mark.parametrize("name", RULE_NAMES)
def test_rule_status_and_reason(rules_set, name):
    r = rec_by_name(rules_set)[name]
    assert r.status == r.attributes["expect"], (name, r.reasons)
    if r.attributes["reason"]:
        assert r.attributes["reason"] in [reason_code(x) for x in r.reasons], (name, r.reasons)
    else:
        assert r.reasons == []
    if r.status == REJECTED:
        assert not any(f.fid == r.fid for f in rules_set.footprints)
    else:
        assert any(f.fid == r.fid for f in rules_set.footprints)


def test_rules_exact_geometry(rules_set):
    fs = rules_set
    check_invariants(fs)
    by = {}
    for f in fs.footprints:
        by.setdefault(rec_by_name(fs) and next(r.attributes["name"] for r in fs.records if r.fid == f.fid), []).append(f)
    assert [area(f) for f in by["ok_square"]] == [100.0]
    cy = by["courtyard"]
    assert len(cy) == 1 and len(cy[0].holes) == 1 and area(cy[0]) == pytest.approx(800.0, abs=1e-9)
    assert sorted(f.part for f in by["two_parts"]) == [0, 1]
    assert {f.building_id for f in by["two_parts"]} == {by["two_parts"][0].fid}
    # a bow-tie becomes two triangles of 25 m2 each, parts 0 and 1 of one building
    bt = by["bowtie"]
    assert sorted(f.part for f in bt) == [0, 1]
    assert [len(f.shell) for f in bt] == [3, 3]
    assert [area(f) for f in bt] == [pytest.approx(25.0, abs=1e-9)] * 2
    assert "-> 2 polygons" in rec_by_name(fs)["bowtie"].reasons[0]
    # spike tip removed; the two spike roots stay on the edge x = 10: area unchanged
    sp = by["spike"][0]
    k = RULE_NAMES.index("spike")
    assert area(sp) == pytest.approx(100.0, abs=1e-9) and sp.shell[:, 0].max() == pytest.approx(100.0 * k + 10.0)
    assert area(by["hole_outside"][0]) == pytest.approx(100.0, abs=1e-9) and by["hole_outside"][0].holes == []
    assert area(by["small_hole"][0]) == pytest.approx(100.0, abs=1e-9) and by["small_hole"][0].holes == []
    assert len(by["short_edge"][0].shell) == 4 and len(by["repeated_vertex"][0].shell) == 4
    assert len(by["unclosed_ring"][0].shell) == 4 and area(by["unclosed_ring"][0]) == 100.0
    assert area(by["cw_shell"][0]) == 100.0 and area(by["closed_line"][0]) == 100.0  # re-oriented CCW
    # local frame: origin (500000, 5000000); feature k sits at x = 100 k
    assert sp.shell[:, 0].min() == pytest.approx(100.0 * k)
    # building_id_field groups polygons
    assert by["ok_square"][0].building_id == "block" and cy[0].building_id == "block"


def test_rules_heights(rules_set):
    fs = rules_set
    names = {r.fid: r.attributes["name"] for r in fs.records}
    h = {names[f.fid]: (f.base, f.top) for f in fs.footprints}
    assert h["ok_square"] == (0.0, 10.0)
    assert h["metres_text"] == (2.5, 12.5)                        # "12.5 m", base "2,5"
    assert h["feet_text"] == (0.0, pytest.approx(40 * 0.3048))    # "40 ft"
    assert h["floors_only"] == (0.0, 12.0)                        # 4 floors x 3 m
    assert h["zero_height_floors"] == (0.0, 6.0)                  # height 0 = unknown -> 2 floors


def test_duplicate_names_the_first(rules_set):
    r = rec_by_name(rules_set)["duplicate"]
    first = rec_by_name(rules_set)["ok_square"]
    assert f"duplicate of {first.fid}" in r.reasons


def test_default_height_repairs_missing_heights():
    fs = rules(default_height=7.0)
    r = rec_by_name(fs)["no_height"]
    assert r.status == REPAIRED and reason_code(r.reasons[0]) == "default height used"
    assert [f.top for f in fs.footprints if f.fid == r.fid] == [7.0]
    assert rec_by_name(fs)["text_height"].status == REJECTED  # bad values are not papered over


def test_height_scale_applies_to_plain_numbers_only():
    fs = rules(height_scale=0.3048)
    names = {r.fid: r.attributes["name"] for r in fs.records}
    h = {names[f.fid]: f.top for f in fs.footprints}
    assert h["ok_square"] == pytest.approx(3.048) and h["metres_text"] == 12.5
    assert h["floors_only"] == 12.0  # floors x floor_height, not scaled


def test_clip_rejects_outside_and_cuts_straddlers():
    x0, y0 = 500000.0, 5000000.0
    fs = rules(clip=[x0 - 50, y0 - 50, x0 + 105, y0 + 50])
    assert fs.frame.origin == (x0 - 100, y0 - 100)  # the clip box's corner, rounded down to 100 m
    by = rec_by_name(fs)
    assert by["ok_square"].status == USED
    assert by["courtyard"].status == REPAIRED and by["courtyard"].reasons == ["clipped to clip box"]
    cy = [f for f in fs.footprints if f.fid == by["courtyard"].fid]
    assert len(cy) == 1 and area(cy[0]) == pytest.approx(150.0, abs=1e-9)  # 5 m x 30 m; the courtyard is cut off
    assert cy[0].shell[:, 0].max() == pytest.approx(205.0)  # x0 + 105 in the local frame
    for name in ("spike", "floors_only", "cw_shell"):
        assert by[name].status == REJECTED and by[name].reasons[-1] == "outside clip"
    check_invariants(fs)


def test_nonfinite_coordinates_rejected():
    frame = Frame("", "EPSG:32633", (0.0, 0.0), 32633)
    sq = np.array([[0, 0], [10, 0], [10, 10], [0, 10], [0, 0]], float)
    bad = sq.copy()
    bad[2] = np.nan
    raw = [RawFeature("a", [[sq]], {"h": 5}, "Polygon"), RawFeature("b", [[bad]], {"h": 5}, "Polygon")]
    rr = ReadResult(frame=frame, raw=raw, source_crs="EPSG:32633", source="mem")
    fs = validate(rr, fp("mem", height_field="h"), TOL)
    assert [r.status for r in fs.records] == [USED, REJECTED]
    assert fs.records[1].reasons == ["non-finite coordinates"]


def test_summary_accounts_for_every_feature(rules_set):
    s = rules_set.summary()
    assert s["input"] == len(RULE_NAMES) == len(s["features"])
    assert s["used"] + s["repaired"] + s["rejected"] == s["input"]
    assert s["rejected"] == sum(1 for n in RULE_NAMES if rec_by_name(rules_set)[n].attributes["expect"] == "rejected")
    assert set(s["by_reason"]) <= set(REASONS)  # every reason belongs to the vocabulary
    assert s["by_reason"]["duplicate of"] == 1
    assert s["polygons"] == len(rules_set.footprints)
    assert s["frame"]["epsg"] == 32633 and s["frame"]["origin"] == [500000.0, 5000000.0]
    assert {f["status"] for f in s["features"]} == {USED, REPAIRED, REJECTED}
    json.dumps(s)  # report-ready


def test_rejected_geojson_round_trip(rules_set, tmp_path):
    from osgeo import ogr

    path = str(tmp_path / "rejected.geojson")
    write_rejected_geojson(rules_set.records, path)
    assert os.listdir(tmp_path) == ["rejected.geojson"]  # atomic: no temporary left over
    rejected = [r for r in rules_set.records if r.status == REJECTED]
    doc = json.load(open(path))
    assert doc["crs"]["properties"]["name"] == "EPSG:32633"
    assert len(doc["features"]) == len(rejected)
    ds = ogr.Open(path)
    lyr = ds.GetLayer(0)
    assert lyr.GetSpatialRef().GetAuthorityCode(None) == "32633"
    got = {f["cityseam_id"]: f for f in lyr}
    assert set(got) == {r.fid for r in rejected}
    for r in rejected:
        f = got[r.fid]
        assert f["cityseam_reasons"] == "; ".join(r.reasons)
        assert f["name"] == r.attributes["name"] and f["cityseam_status"] == "rejected"
    # geometry in the source CRS, as read
    tiny = got[rec_by_name(rules_set)["tiny"].fid].GetGeometryRef()
    k = RULE_NAMES.index("tiny")
    assert tiny.GetEnvelope() == pytest.approx((500000 + 100 * k, 500000 + 100 * k + 0.05, 5e6, 5e6 + 0.05))
    assert got[rec_by_name(rules_set)["null_geometry"].fid].GetGeometryRef() is None
    assert got[rec_by_name(rules_set)["open_line"].fid].GetGeometryRef().GetGeometryName() == "LINESTRING"


def test_rfc7946_orientation_is_checked():
    fs = load(os.path.join(FIX, "lonlat.geojson"), height_field="h")
    assert [(r.status, r.reasons) for r in fs.records] == [
        (USED, []), (USED, []), (REPAIRED, ["ring orientation fixed"])]
    check_invariants(fs)
    # same true size whatever the orientation: 0.0001 deg squares at the same latitude
    areas = [area(f) for f in fs.footprints]
    assert areas[0] == pytest.approx(areas[2], rel=1e-4) and 95 < areas[0] < 110


def test_rejected_geojson_from_lonlat_keeps_source_crs(tmp_path):
    fs = load(os.path.join(FIX, "lonlat.geojson"), height_field="h", clip=[0, 0, 1, 1])
    assert [r.status for r in fs.records] == [REJECTED] * 3
    path = str(tmp_path / "rejected.geojson")
    write_rejected_geojson(fs.records, path)
    doc = json.load(open(path))
    assert doc["crs"]["properties"]["name"] == "EPSG:4326"
    assert doc["features"][0]["geometry"]["coordinates"][0][0] == [18.42, -33.92]


# ---------------------------------------------------------------- shapefiles and OSM fixtures

def test_shapefile_fixtures():
    fs = load(os.path.join(FIX, "shp_rings.shp"), height_field="HEIGHT")
    by = {r.attributes["NAME"]: r for r in fs.records}
    assert by["courtyard"].status == USED and by["two_outer"].status == USED
    assert by["ccw_outer"].reasons == ["ring orientation fixed"] and by["ccw_outer"].status == REPAIRED
    assert by["reversed_courtyard"].reasons == ["ring orientation fixed"]
    assert by["unclosed"].reasons == ["ring closed"]
    assert by["null"].status == REJECTED and by["null"].reasons == ["null geometry"]
    a = {r.attributes["NAME"]: sum(area(f) for f in fs.footprints if f.fid == r.fid) for r in fs.records}
    assert a == {"courtyard": 800.0, "two_outer": 200.0, "ccw_outer": 100.0, "unclosed": 100.0, "null": 0,
                 "reversed_courtyard": 800.0}
    check_invariants(fs)
    fs = load(os.path.join(FIX, "shp_lines.shp"), height_field="HEIGHT")
    assert [(r.status, r.reasons) for r in fs.records] == [
        (REJECTED, ["open polychain bounds no area"]), (REPAIRED, ["closed polyline read as polygon"])]


def test_osm_building_parts_convention():
    fs = load(os.path.join(FIX, "parts.osm"), height_field="height", floors_field="building:levels",
              base_floors_field="building:min_level")
    by = {r.fid: r for r in fs.records}
    assert by["way/1"].status == USED and by["way/1"].reasons == ["represented by its building:part features"]
    assert by["way/5"].status == REJECTED and by["way/5"].reasons == ["open polychain bounds no area"]
    fps = {f.fid: f for f in fs.footprints}
    assert sorted(fps) == ["way/2", "way/3", "way/4"]  # the outline is not extruded itself
    assert fps["way/2"].building_id == fps["way/3"].building_id == "way/1"
    assert (fps["way/2"].base, fps["way/2"].top) == (0.0, 9.0)
    assert (fps["way/3"].base, fps["way/3"].top) == (6.0, 15.0)   # starts at level 2
    assert (fps["way/4"].base, fps["way/4"].top) == (0.0, 15.0)   # height "15 m"
    assert fs.frame.epsg == 32635
    s = fs.summary()
    assert (s["input"], s["used"], s["repaired"], s["rejected"]) == (5, 4, 0, 1)
    # the two halves share the edge in the middle of the outline (the same two OSM nodes)
    shared = {tuple(p) for p in fps["way/2"].shell} & {tuple(p) for p in fps["way/3"].shell}
    assert len(shared) == 2


def test_osm_outline_extruded_when_all_parts_rejected():
    fs = load(os.path.join(FIX, "parts.osm"), height_field="height", floors_field="building:levels",
              base_floors_field="building:levels")
    # base from building:levels makes every part's base equal its top -> parts rejected; the
    # outline (height 12, no levels) stands
    by = {r.fid: r for r in fs.records}
    assert by["way/2"].status == REJECTED and by["way/3"].status == REJECTED
    assert by["way/1"].status == USED and "building:part features all rejected" in by["way/1"].reasons
    assert [(f.base, f.top) for f in fs.footprints if f.fid == "way/1"] == [(0.0, 12.0)]


# ---------------------------------------------------------------- real data

def test_okc_all_used_and_areas_equal_pyshp():
    fs = load(OKC_SHP, height_field="AVGHT_M")
    s = fs.summary()
    assert (s["input"], s["used"], s["repaired"], s["rejected"]) == (155, 155, 0, 0)
    assert fs.frame.epsg == 26914
    assert len(fs.footprints) == 155 and all(f.part == 0 and f.base == 0 for f in fs.footprints)
    check_invariants(fs)
    total = 0.0
    perimeter = 0.0
    heights = {}
    with shapefile.Reader(OKC_SHP) as r:
        for i, sr in enumerate(r.iterShapeRecords()):
            pts = np.asarray(sr.shape.points)
            total += abs(ring_area(pts[:-1]))
            perimeter += np.linalg.norm(np.diff(pts, axis=0), axis=1).sum()
            heights[str(i)] = sr.record["AVGHT_M"]
    got = sum(area(f) for f in fs.footprints)
    # snapping to 1 mm moves each vertex by <= 0.5 mm * sqrt(2): area change <= perimeter * 0.71 mm
    assert abs(got - total) <= perimeter * 0.00071
    assert abs(got - total) / total < 1e-6
    assert {f.fid: f.top for f in fs.footprints} == heights
    assert s["area_m2"] == pytest.approx(got)


def test_helsinki_parts_above_ground_have_base():
    fs = load(HELSINKI, height_field="height", floors_field="building:levels", base_field="min_height",
              base_floors_field="building:min_level", default_height=9.0)
    s = fs.summary()
    assert s["used"] + s["repaired"] + s["rejected"] == s["input"] == len(fs.records)
    assert fs.frame.epsg == 32635
    check_invariants(fs)
    recs = {r.fid: r for r in fs.records}

    def num(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return 0.0

    raised = [r for r in fs.records if r.attributes.get("building:part")
              and (num(r.attributes.get("building:min_level")) > 0 or num(r.attributes.get("min_height")) > 0)]
    assert len(raised) >= 73
    taken = [r for r in raised if r.status != REJECTED]
    assert len(taken) >= 70
    bases = {}
    for f in fs.footprints:
        bases.setdefault(f.fid, []).append(f.base)
    for r in taken:
        assert min(bases[r.fid]) > 0, r.fid
    # what floats is exactly what starts above ground (parts, and canopies tagged building=roof)
    floating = {r.fid for r in fs.records if r.status != REJECTED and "represented by its building:part features"
                not in r.reasons and (num(r.attributes.get("building:min_level")) > 0
                                      or num(r.attributes.get("min_height")) > 0)}
    assert {f.fid for f in fs.footprints if f.base > 0} == floating
    # outlines with parts are represented by them; their parts carry the outline's id
    represented = [r for r in fs.records if "represented by its building:part features" in r.reasons]
    assert len(represented) > 20
    assert not any(f.fid in {r.fid for r in represented} for f in fs.footprints)
    part_bids = {f.building_id for f in fs.footprints if recs[f.fid].attributes.get("building:part")}
    assert {r.fid for r in represented} <= part_bids
    # every reason is in the vocabulary
    assert set(s["by_reason"]) <= set(REASONS)
    # the 23 GEOS-invalid polygons of the extract (self-intersections, ways cut by the extract's
    # boundary) are each repaired or rejected with a geometric reason
    assert_invalid_accounted(read_features(fp(HELSINKI, height_field="height"), PROJECT, TOL), fs, 23)


GEOMETRIC = set(REASONS) - {"no height", "default height used", "duplicate of", "represented by its building:part features"}


def assert_invalid_accounted(rr, fs, expected):
    recs = {r.fid: r for r in fs.records}
    invalid = [f.fid for f in rr.raw if any(len(p[0]) < 4 or not shapely.Polygon(p[0], p[1:]).is_valid
                                            for p in f.rings)]
    assert len(invalid) == expected
    for fid in invalid:
        r = recs[fid]
        assert r.status in (REPAIRED, REJECTED), fid
        assert any(reason_code(x) in GEOMETRIC for x in r.reasons), (fid, r.reasons)


@pytest.fixture(scope="module")
def boston_raw():
    return read_features(fp(BOSTON, floors_field="stories", floor_height=3.5), PROJECT, TOL)


def test_boston_accounting_and_invalid_polygons(boston_raw):
    cfg = fp(BOSTON, height_field="", floors_field="stories", floor_height=3.5, default_height=0.0)
    fs = validate(boston_raw, cfg, TOL)
    s = fs.summary()
    assert s["input"] == 22188
    assert s["used"] + s["repaired"] + s["rejected"] == 22188
    assert fs.frame.epsg == 32619
    # stories = 0 means unknown: rejected with a clear reason when there is no default height
    no_height = [r for r in fs.records if any(reason_code(x) == "no height" for x in r.reasons)]
    assert len(no_height) == 3996
    assert all(r.status == REJECTED and r.attributes["stories"] == 0 for r in no_height)
    assert "stories = 0 (unknown)" in no_height[0].reasons[0]
    # the 12 GDAL-invalid polygons are repaired or rejected, each with a geometric reason
    assert_invalid_accounted(boston_raw, fs, 12)
    assert set(s["by_reason"]) <= set(REASONS)
    check_invariants(fs)


def test_boston_with_default_height(boston_raw):
    cfg = fp(BOSTON, floors_field="stories", floor_height=3.5, default_height=3.5)
    fs = validate(boston_raw, cfg, TOL)
    s = fs.summary()
    assert s["used"] + s["repaired"] + s["rejected"] == 22188
    assert s["by_reason"]["default height used"] == 3996
    assert s["by_reason"].get("no height", 0) == 0
    # rejections are geometric or duplicates only: a small fraction
    assert s["rejected"] < 200
    tops = {f.top for f in fs.footprints}
    assert 3.5 in tops and max(tops) == pytest.approx(62 * 3.5)


def test_bad_source_errors_name_the_file(tmp_path):
    with pytest.raises(CitySeamError) as e:
        load(str(tmp_path / "missing.gpkg"), height_field="h")
    assert "missing.gpkg" in str(e.value)
    with pytest.raises(CitySeamError) as e:
        load(RULES, height_field="height_m")
    assert RULES in str(e.value) and "height_m" in str(e.value) and "available fields" in str(e.value)


# ---------------------------------------------------------------- robustness

from hypothesis import given, settings, strategies as st  # noqa: E402

_coord = st.integers(min_value=0, max_value=40).map(lambda v: v * 0.5)
_ring = st.lists(st.tuples(_coord, _coord), min_size=1, max_size=12)


@settings(max_examples=150, deadline=None, derandomize=True)
@given(rings=st.lists(_ring, min_size=1, max_size=3), closed=st.booleans())
def test_any_ring_soup_ends_valid_or_rejected(rings, closed):
    """Random rings (self-intersecting, repeated, collinear, holes anywhere) never crash the
    validator; every feature gets exactly one status and every output polygon is valid."""
    frame = Frame("", "EPSG:32633", (0.0, 0.0), 32633)
    arrs = []
    for r in rings:
        a = np.asarray(r, float) + 1000.0
        if closed and len(a) > 1:
            a = np.vstack([a, a[:1]])
        arrs.append(a)
    raw = [RawFeature("f", [arrs], {"h": 5}, "Polygon")]
    fs = validate(ReadResult(frame=frame, raw=raw, source_crs="EPSG:32633", source="mem"),
                  fp("mem", height_field="h"), TOL)
    (r,) = fs.records
    assert r.status in (USED, REPAIRED, REJECTED)
    assert all(reason_code(x) in REASONS for x in r.reasons), r.reasons
    if r.status == REJECTED:
        assert fs.footprints == [] and r.reasons
    else:
        assert fs.footprints
        check_invariants(fs)
        # the result covers no more than the outer ring's valid area, plus the slivers of removed
        # spikes: removing a vertex with angle < a between edges u, w adds < |u| |w| sin(a) / 2
        a = arrs[0]
        if len(a) >= 3:
            outer = shapely.make_valid(shapely.Polygon(a))
            got = shapely.union_all([shapely.Polygon(f.shell, f.holes) for f in fs.footprints])
            e = np.linalg.norm(np.diff(np.vstack([a, a[:1]]), axis=0), axis=1)
            slivers = 0.5 * np.sin(np.radians(TOL.spike_angle_deg)) * float(np.sum(e * np.roll(e, 1)))
            assert got.difference(shapely.buffer(outer, 0.01)).area <= slivers + 1e-6


def test_progress_reports_both_stages():
    calls = []
    load_footprints(fp(RULES, height_field="h"), PROJECT, TOL, progress=lambda m, f: calls.append((m, f)))
    stages = [m for m, _ in calls]
    assert "reading footprints" in stages and "validating footprints" in stages
    assert all(0.0 <= f <= 1.0 for _, f in calls)
    assert calls[-1] == ("validating footprints", 1.0)


def test_capetown_canopies_float_from_absolute_heights():
    """The 4 OSM canopies carry only absolute elevations: top/base = roof/bottom_roof - ground."""
    from cityseam import pipeline

    cfg = config.load(os.path.join(ROOT, "samples", "capetown", "capetown.toml"))
    fs = pipeline.stage_footprints(cfg, pipeline.tolerances(cfg))
    s = fs.summary()
    assert (s["input"], s["rejected"]) == (1377, 0)
    floating = sorted((f.fid, round(f.base, 3), round(f.top, 3)) for f in fs.footprints if f.base > 0)
    assert [f[0] for f in floating] == ["1070083442", "1198261687", "739881958", "911132710"]
    assert all(b == 2.8 and t == 4.1 for _, b, t in floating)
