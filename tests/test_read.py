"""Footprint ingest: readers, CRS handling, the local frame, errors that name the file and field."""
import math
import os

import numpy as np
import pytest
import shapefile

from conftest import DATA, OKC_SHP
from cityseam import config
from cityseam.core.model import CitySeamError
from cityseam.ingest.vector import group_rings, parse_hstore, read_features, signed_area, source_fields, utm_epsg
from cityseam.core.tolerances import Tolerances

FIX = os.path.join(DATA, "footprints")
HELSINKI = os.path.join(DATA, "helsinki", "Helsinki.osm.pbf")
TOL = Tolerances()


def fp(path, **kw):
    d = config.defaults()["footprints"]
    d.update(kw)
    d["path"] = path
    return d


def read(path, project_crs="", **kw):
    return read_features(fp(path, **kw), {"crs": project_crs, "precision": 0.001}, TOL)


# ---------------------------------------------------------------- shapefiles (pyshp)

def test_okc_shapefile_frame_and_coordinates():
    rr = read(OKC_SHP, height_field="AVGHT_M")
    assert len(rr.raw) == 155
    assert rr.driver == "ESRI Shapefile"
    assert rr.frame.epsg == 26914 and rr.source_crs == "EPSG:26914"
    assert not rr.reprojected
    # the origin: lower-left of the data rounded down to 100 m
    xy = np.concatenate([r for f in rr.raw for p in f.rings for r in p])
    assert rr.frame.origin == (math.floor(xy[:, 0].min() / 100) * 100, math.floor(xy[:, 1].min() / 100) * 100)
    assert rr.frame.origin == (634100.0, 3925300.0)
    # coordinates untouched (same CRS): equal to pyshp's
    with shapefile.Reader(OKC_SHP) as r:
        pts = np.asarray(r.shape(17).points)
        height = r.record(17)["AVGHT_M"]
    assert np.array_equal(rr.raw[17].rings[0][0], pts)
    assert rr.raw[17].attributes["AVGHT_M"] == height


def test_shapefile_ring_grouping_by_convention():
    rr = read(os.path.join(FIX, "shp_rings.shp"), height_field="HEIGHT")
    by = {f.attributes["NAME"]: f for f in rr.raw}
    assert [len(p) for p in by["courtyard"].rings] == [2]           # one polygon, one hole
    assert [len(p) for p in by["two_outer"].rings] == [1, 1]        # two polygons
    assert [len(p) for p in by["reversed_courtyard"].rings] == [2]  # flipped as a whole, hole kept
    assert by["null"].geom_type == "None"
    assert rr.notes.get(by["ccw_outer"].fid) == ["ring orientation fixed"]
    assert rr.notes.get(by["reversed_courtyard"].fid) == ["ring orientation fixed"]
    assert by["courtyard"].fid not in rr.notes


def test_group_rings_nesting_decides_over_orientation():
    big_ccw = np.array([[0, 0], [30, 0], [30, 30], [0, 30], [0, 0]], float)
    hole_cw = np.array([[10, 10], [10, 20], [20, 20], [20, 10], [10, 10]], float)
    island_ccw = np.array([[12, 12], [18, 12], [18, 18], [12, 18], [12, 12]], float)
    # both rings against the shapefile convention (outer CW): one polygon with a hole
    polys, fixed = group_rings([big_ccw, hole_cw], outer_cw=True)
    assert fixed and len(polys) == 1 and len(polys[0]) == 2
    # the same rings by the GeoJSON convention: as they should be
    polys, fixed = group_rings([big_ccw, hole_cw], outer_cw=False)
    assert not fixed and len(polys) == 1 and len(polys[0]) == 2
    # an island in the courtyard is a second polygon
    polys, fixed = group_rings([big_ccw, hole_cw, island_ccw], outer_cw=False)
    assert not fixed and sorted(len(p) for p in polys) == [1, 2]


def test_group_rings_hole_outside_any_shell_becomes_shell():
    cw = np.array([[0, 0], [0, 10], [10, 10], [10, 0], [0, 0]], float)
    inner_ccw = np.array([[2, 2], [4, 2], [4, 4], [2, 4], [2, 2]], float)
    far_ccw = inner_ccw + 100
    polys, fixed = group_rings([cw, inner_ccw, far_ccw], outer_cw=True)
    assert fixed
    assert sorted(len(p) for p in polys) == [1, 2]
    polys, fixed = group_rings([cw, inner_ccw], outer_cw=True)
    assert not fixed and len(polys) == 1 and len(polys[0]) == 2
    assert signed_area(cw) == -100.0


def test_shapefile_without_prj_needs_a_crs():
    path = os.path.join(FIX, "shp_noprj.shp")
    with pytest.raises(CitySeamError) as e:
        read(path, height_field="HEIGHT")
    assert path in str(e.value) and "no CRS" in str(e.value) and "[footprints] crs" in str(e.value)
    rr = read(path, height_field="HEIGHT", crs="EPSG:32633")
    assert rr.frame.epsg == 32633 and rr.source_crs == "EPSG:32633"


def test_assigned_crs_contradicting_the_file_is_an_error():
    with pytest.raises(CitySeamError) as e:
        read(OKC_SHP, height_field="AVGHT_M", crs="EPSG:4326")
    assert OKC_SHP in str(e.value) and "EPSG:26914" in str(e.value)
    # an equivalent assignment is fine
    assert read(OKC_SHP, height_field="AVGHT_M", crs="EPSG:26914").frame.epsg == 26914


def test_missing_field_names_the_file_field_and_available_fields():
    with pytest.raises(CitySeamError) as e:
        read(OKC_SHP, height_field="avght_m")
    msg = str(e.value)
    assert OKC_SHP in msg and "'avght_m'" in msg and "AVGHT_M" in msg and "height_field" in msg
    with pytest.raises(CitySeamError) as e:
        read(os.path.join(FIX, "rules.geojson"), height_field="h", building_id_field="block_id")
    assert "building_id_field" in str(e.value) and "name, expect, reason" in str(e.value)


def test_missing_and_unreadable_files(tmp_path):
    missing = str(tmp_path / "nope.shp")
    with pytest.raises(CitySeamError, match="nope.shp: footprint file not found"):
        read(missing, height_field="h")
    bad = tmp_path / "bad.geojson"
    bad.write_text("{ this is not json")
    with pytest.raises(CitySeamError) as e:
        read(str(bad), height_field="h")
    assert str(bad) in str(e.value)
    badshp = tmp_path / "bad.shp"
    badshp.write_bytes(b"\x00" * 50)
    with pytest.raises(CitySeamError) as e:
        read(str(badshp), height_field="h")
    assert str(badshp) in str(e.value)


# ---------------------------------------------------------------- OGR sources

def test_geojson_in_projected_crs():
    rr = read(os.path.join(FIX, "rules.geojson"), height_field="h")
    assert rr.driver == "GeoJSON" and rr.frame.epsg == 32633
    assert rr.frame.origin == (500000.0, 5000000.0)
    kinds = {f.attributes["name"]: f.geom_type for f in rr.raw}
    assert kinds["point"] == "Point" and kinds["open_line"] == "LineString"
    assert kinds["null_geometry"] == "None" and kinds["empty_geometry"] == "Empty"
    unclosed = next(f for f in rr.raw if f.attributes["name"] == "unclosed_ring")
    assert len(unclosed.rings[0][0]) == 4  # kept as read: the validator closes it


def test_lonlat_goes_to_the_local_utm_zone_south():
    rr = read(os.path.join(FIX, "lonlat.geojson"), height_field="h")
    assert rr.source_crs == "EPSG:4326" and rr.reprojected
    assert rr.frame.epsg == 32734  # lon 18.42 -> zone 34, south
    ring = rr.raw[0].rings[0][0]
    # a 0.0001 deg square at lat -33.92: ~9.25 m east-west, ~11.09 m north-south (WGS 84)
    w = np.linalg.norm(ring[1] - ring[0])
    h = np.linalg.norm(ring[2] - ring[1])
    assert 9.1 < w < 9.4 and 10.9 < h < 11.3
    assert 200000 < ring[0, 0] < 800000 and ring[0, 1] > 6_000_000  # easting, northing (GIS axis order)


def test_project_crs_overrides_and_must_be_metric_projected():
    rr = read(os.path.join(FIX, "lonlat.geojson"), project_crs="EPSG:32634", height_field="h")
    assert rr.frame.epsg == 32634 and rr.frame.crs_name == "EPSG:32634"
    with pytest.raises(CitySeamError, match="projected CRS in metres"):
        read(os.path.join(FIX, "lonlat.geojson"), project_crs="EPSG:4326", height_field="h")
    with pytest.raises(CitySeamError, match="projected CRS in metres"):
        read(os.path.join(FIX, "lonlat.geojson"), project_crs="EPSG:2249", height_field="h")  # US feet
    with pytest.raises(CitySeamError, match="not a CRS"):
        read(os.path.join(FIX, "lonlat.geojson"), project_crs="EPSG:999999", height_field="h")


@pytest.mark.parametrize("epsg, scale", [(3857, 1.0), (2249, 0.3048006096)])
def test_mercator_and_feet_sources_go_to_utm(tmp_path, epsg, scale):
    """Web Mercator metres are 1/cos(lat) too long and feet are not metres: both go to UTM."""
    from osgeo import ogr, osr

    srs = osr.SpatialReference()
    srs.ImportFromEPSG(epsg)
    srs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    wgs = osr.SpatialReference()
    wgs.ImportFromEPSG(4326)
    wgs.SetAxisMappingStrategy(osr.OAMS_TRADITIONAL_GIS_ORDER)
    x, y, _ = osr.CoordinateTransformation(wgs, srs).TransformPoint(-71.06, 42.36)  # Boston
    path = str(tmp_path / "f.gpkg")
    ds = ogr.GetDriverByName("GPKG").CreateDataSource(path)
    lyr = ds.CreateLayer("b", srs, ogr.wkbPolygon)
    f = ogr.Feature(lyr.GetLayerDefn())
    d = 100.0
    f.SetGeometry(ogr.CreateGeometryFromWkt(f"POLYGON (({x} {y},{x + d} {y},{x + d} {y + d},{x} {y + d},{x} {y}))"))
    lyr.CreateFeature(f)
    ds = None
    rr = read(path, default_height=5.0)
    assert rr.frame.epsg == 32619 and rr.reprojected
    ring = rr.raw[0].rings[0][0]
    side = np.linalg.norm(ring[1] - ring[0])
    if epsg == 3857:
        assert side == pytest.approx(d * math.cos(math.radians(42.36)), rel=2e-3)
    else:
        assert side == pytest.approx(d * scale, rel=2e-3)


def test_utm_zone_numbers():
    assert utm_epsg(24.94, 60.17) == 32635
    assert utm_epsg(18.42, -33.92) == 32734
    assert utm_epsg(-97.5, 35.47) == 32614
    assert utm_epsg(-180.0, 0.0) == 32601 and utm_epsg(180.0, 1.0) == 32601
    assert utm_epsg(179.9, -1.0) == 32760


def test_geopackage_layers(tmp_path):
    from osgeo import ogr, osr

    path = str(tmp_path / "two.gpkg")
    ds = ogr.GetDriverByName("GPKG").CreateDataSource(path)
    srs = osr.SpatialReference()
    srs.ImportFromEPSG(32633)
    for name in ("roads", "houses"):
        lyr = ds.CreateLayer(name, srs, ogr.wkbLineString if name == "roads" else ogr.wkbPolygon)
        lyr.CreateField(ogr.FieldDefn("hgt", ogr.OFTReal))
        f = ogr.Feature(lyr.GetLayerDefn())
        f["hgt"] = 7.5
        wkt = "LINESTRING (0 0,1 1)" if name == "roads" else "POLYGON ((500000 5000000,500010 5000000,500010 5000010,500000 5000000))"
        f.SetGeometry(ogr.CreateGeometryFromWkt(wkt))
        lyr.CreateFeature(f)
    ds = None
    rr = read(path, height_field="hgt")  # the only polygon layer is chosen
    assert rr.layers == ["houses"] and rr.raw[0].geom_type == "Polygon" and rr.raw[0].attributes["hgt"] == 7.5
    rr = read(path, height_field="hgt", layer="roads")
    assert rr.raw[0].geom_type == "LineString"
    with pytest.raises(CitySeamError) as e:
        read(path, height_field="hgt", layer="buildings")
    assert "buildings" in str(e.value) and "roads" in str(e.value) and "houses" in str(e.value)


# ---------------------------------------------------------------- OSM

def test_hstore_parsing_is_robust():
    s = r'"building:levels"=>"3","name"=>"A \"quoted\", with => inside","x"=>NULL,"back\\slash"=>"a\\b"'
    d = parse_hstore(s)
    assert d == {"building:levels": "3", "name": 'A "quoted", with => inside', "x": None, "back\\slash": "a\\b"}
    assert parse_hstore(None) == {} and parse_hstore("") == {}


def test_helsinki_buildings_and_parts_reprojected():
    from osgeo import gdal

    before = gdal.GetThreadLocalConfigOption("OSM_CONFIG_FILE", None)
    rr = read(HELSINKI, height_field="height", floors_field="building:levels", base_field="min_height",
              base_floors_field="building:min_level")
    assert gdal.GetThreadLocalConfigOption("OSM_CONFIG_FILE", None) == before  # restored
    assert rr.driver == "OSM" and rr.source_crs == "EPSG:4326" and rr.reprojected
    assert rr.frame.epsg == 32635
    parts = [f for f in rr.raw if f.attributes.get("building:part")]
    outlines = [f for f in rr.raw if f.attributes.get("building") and not f.attributes.get("building:part")]
    assert len(parts) > 100 and len(outlines) > 400  # closed building:part ways are read thanks to osmconf.ini
    assert all(f.fid.startswith(("way/", "relation/")) for f in rr.raw)
    # other_tags keys are attributes
    assert sum(1 for f in parts if f.attributes.get("building:levels")) > 90

    def num(v):
        try:
            return float(v)
        except (TypeError, ValueError):
            return 0.0

    assert sum(1 for f in parts if num(f.attributes.get("building:min_level")) > 0) >= 73
    xy = np.concatenate([r for f in rr.raw for p in f.rings for r in p])
    assert 380000 < xy[:, 0].min() and xy[:, 0].max() < 392000          # UTM 35N eastings
    assert 6_670_000 < xy[:, 1].min() and xy[:, 1].max() < 6_675_000    # northings
    assert "building:levels" in rr.fields and "other_tags" not in rr.fields
    assert rr.absent_fields == []


def test_osm_fixture_reads_the_unclosed_way_too():
    rr = read(os.path.join(FIX, "parts.osm"), height_field="height", floors_field="building:levels")
    ids = sorted(f.fid for f in rr.raw)
    assert ids == ["way/1", "way/2", "way/3", "way/4", "way/5"]
    w5 = next(f for f in rr.raw if f.fid == "way/5")
    assert w5.geom_type == "LineString"
    w3 = next(f for f in rr.raw if f.fid == "way/3")
    assert w3.attributes["building:part"] == "yes" and w3.attributes["building:min_level"] == "2"


def test_source_fields_include_osm_tags():
    names = source_fields(os.path.join(FIX, "parts.osm"))
    assert {"building", "building:part", "building:levels", "building:min_level", "height"} <= set(names)
    assert "other_tags" not in names
    assert source_fields(OKC_SHP) == ["AVGHT_M"]


def test_empty_source_is_an_error(tmp_path):
    path = tmp_path / "empty.geojson"
    path.write_text('{"type": "FeatureCollection", "features": []}')
    with pytest.raises(CitySeamError, match="empty.geojson: no features"):
        read(str(path), height_field="")


def test_osm_tag_absent_everywhere(tmp_path):
    rr = read(os.path.join(FIX, "parts.osm"), height_field="height", base_field="min_height")
    assert rr.absent_fields == ["min_height"]
    with pytest.raises(CitySeamError, match="building:level"):
        read(os.path.join(FIX, "parts.osm"), floors_field="building:level")
