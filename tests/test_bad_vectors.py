"""A user's own footprint files, as messy as they come: each fault is a correct result or a clear error.

Every input here is built by the test itself (pyshp for shapefiles, plain JSON for GeoJSON); the
numbers in the docstrings are the FAULTS.md items they cover.
"""
import json
import os
import struct

import numpy as np
import pytest
import shapefile

from cityseam import config
from cityseam.core.model import REJECTED, CitySeamError
from cityseam.core.tolerances import Tolerances
from cityseam.footprints.load import load_footprints, reason_code, write_rejected_geojson
from cityseam.ingest.vector import read_features, source_fields

TOL = Tolerances.from_precision(0.001)
PROJECT = {"crs": "", "precision": 0.001}
X0, Y0 = 500000.0, 5000000.0
UTM33 = ('PROJCS["WGS 84 / UTM zone 33N",GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563]],'
         'PRIMEM["Greenwich",0],UNIT["degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],'
         'PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",15],PARAMETER["scale_factor",0.9996],'
         'PARAMETER["false_easting",500000],PARAMETER["false_northing",0],UNIT["metre",1]]')


def fp(path, **kw):
    d = config.defaults()["footprints"]
    d.update(kw)
    d["path"] = str(path)
    return d


def load(path, **kw):
    return load_footprints(fp(path, **kw), PROJECT, TOL)


def square(i, size=10.0):
    x = X0 + 50.0 * i
    return [[(x, Y0), (x, Y0 + size), (x + size, Y0 + size), (x + size, Y0), (x, Y0)]]  # clockwise: shapefile outer


def make_shp(tmp_path, name="site", names=None, heights=None, encoding="utf-8", cpg=True):
    """A polygon shapefile of squares 50 m apart with fields NAME (C) and H (N); returns the .shp path."""
    names = names or ["a", "b", "c", "d"]
    heights = heights or [10.0 + k for k in range(len(names))]
    base = str(tmp_path / name)
    with shapefile.Writer(base, shapeType=shapefile.POLYGON, encoding=encoding) as w:
        w.field("NAME", "C", 20)
        w.field("H", "N", 10, 2)
        for k, (n, h) in enumerate(zip(names, heights)):
            w.poly(square(k))
            w.record(n, h)
    with open(base + ".prj", "w") as fh:
        fh.write(UTM33)
    if not cpg and os.path.exists(base + ".cpg"):
        os.remove(base + ".cpg")
    return base + ".shp"


def dbf_layout(dbf):
    data = open(dbf, "rb").read()
    n, header_len, record_len = struct.unpack("<4xLHH", data[:12])
    return data, n, header_len, record_len


def poke(path, offset, value: bytes):
    data = bytearray(open(path, "rb").read())
    data[offset:offset + len(value)] = value
    open(path, "wb").write(bytes(data))


def by_id(fs):
    return {r.fid: r for r in fs.records}


def tops(fs):
    return {f.fid: f.top for f in fs.footprints}


# ---------------------------------------------------------------- FAULTS 2: the dBase deleted flag

def test_a_record_deleted_in_the_dbf_is_rejected_and_keeps_later_heights_on_their_shapes(tmp_path):
    shp = make_shp(tmp_path, heights=[10.0, 11.0, 12.0, 13.0])
    dbf = shp[:-4] + ".dbf"
    _, n, header_len, record_len = dbf_layout(dbf)
    poke(dbf, header_len + record_len * 1, b"*")  # QGIS / dBase delete of record 1
    fs = load(shp, height_field="H", id_field="NAME")
    recs = by_id(fs)
    # shape i keeps record i: the squares' heights by their x position, the last shape not dropped
    got = {round(f.shell[:, 0].min() + fs.frame.origin[0] - X0): f.top for f in fs.footprints}
    assert got == {0: 10.0, 100: 12.0, 150: 13.0}
    assert set(tops(fs)) == {"a", "c", "d"}
    assert recs["1"].status == REJECTED and recs["1"].reasons == ["deleted in the .dbf"]
    s = fs.summary()
    assert (s["input"], s["used"], s["rejected"]) == (4, 3, 1)
    assert s["by_reason"] == {"deleted in the .dbf": 1}
    # the deleted record's shape is still written to rejected.geojson, at its place
    out = tmp_path / "rejected.geojson"
    write_rejected_geojson(fs.records, str(out))
    (feat,) = json.loads(out.read_text())["features"]
    xs = [p[0] for p in feat["geometry"]["coordinates"][0]]
    assert min(xs) == X0 + 50.0 and feat["properties"]["cityseam_reason_codes"] == "deleted in the .dbf"


def test_a_corrupt_record_flag_in_the_dbf_is_an_error_naming_the_file_and_record(tmp_path):
    shp = make_shp(tmp_path)
    dbf = shp[:-4] + ".dbf"
    _, n, header_len, record_len = dbf_layout(dbf)
    poke(dbf, header_len + record_len * 2, b"\xb7")
    with pytest.raises(CitySeamError) as e:
        load(shp, height_field="H")
    assert dbf in str(e.value) and "record 2" in str(e.value) and "0xB7" in str(e.value)


def test_random_bytes_over_the_dbf_records_are_an_error_not_lost_features(tmp_path):
    shp = make_shp(tmp_path, names=[f"n{k}" for k in range(30)])
    dbf = shp[:-4] + ".dbf"
    _, n, header_len, record_len = dbf_layout(dbf)
    rng = np.random.default_rng(7)
    poke(dbf, header_len + 3 * record_len + 5, rng.integers(0, 256, 400, dtype=np.uint8).tobytes())
    with pytest.raises(CitySeamError, match="corrupt: record"):
        load(shp, height_field="H")


def test_bytes_appended_to_the_dbf_change_nothing_and_are_reported(tmp_path):
    shp = make_shp(tmp_path)
    clean = load(shp, height_field="H", id_field="NAME")
    with open(shp[:-4] + ".dbf", "ab") as fh:
        fh.write(np.random.default_rng(3).integers(0, 256, 400, dtype=np.uint8).tobytes())
    fs = load(shp, height_field="H", id_field="NAME")
    assert tops(fs) == tops(clean) == {"a": 10.0, "b": 11.0, "c": 12.0, "d": 13.0}
    assert any("400 bytes after the last of its 4 records ignored" in w for w in fs.summary()["warnings"])


def test_a_dbf_cut_short_is_an_error_naming_the_counts(tmp_path):
    shp = make_shp(tmp_path)
    dbf = shp[:-4] + ".dbf"
    data, n, header_len, record_len = dbf_layout(dbf)
    open(dbf, "wb").write(data[:header_len + 2 * record_len + 3])
    with pytest.raises(CitySeamError) as e:
        load(shp, height_field="H")
    assert dbf in str(e.value) and "4 records but the file holds only 2" in str(e.value)


def test_more_shapes_than_records_is_an_error(tmp_path):
    shp = make_shp(tmp_path)
    dbf = shp[:-4] + ".dbf"
    data, n, header_len, record_len = dbf_layout(dbf)
    poke(dbf, 4, struct.pack("<L", 3))  # the header now claims 3 records for 4 shapes
    with pytest.raises(CitySeamError, match="more shapes than the 3 records of its .dbf"):
        load(shp, height_field="H")


# ---------------------------------------------------------------- FAULTS 9: text encoding of the .dbf

def test_a_latin1_dbf_without_cpg_is_read_as_windows_1252_with_a_warning(tmp_path):
    shp = make_shp(tmp_path, names=["Bâtiment", "Bétiment", "Übergang", "d"], encoding="latin-1", cpg=False)
    assert not os.path.exists(shp[:-4] + ".cpg")
    fs = load(shp, height_field="H", building_id_field="NAME")
    assert sorted({f.building_id for f in fs.footprints}) == ["Bâtiment", "Bétiment", "d", "Übergang"]
    (warning,) = fs.summary()["warnings"]
    assert "not valid UTF-8" in warning and "cp1252" in warning and "site.dbf" in warning


def test_a_utf8_dbf_without_cpg_is_read_as_utf8_without_warning(tmp_path):
    shp = make_shp(tmp_path, names=["Bâtiment", "Bétiment", "東京", "d"], cpg=False)
    fs = load(shp, height_field="H", building_id_field="NAME")
    assert sorted({f.building_id for f in fs.footprints}) == sorted(["Bâtiment", "Bétiment", "東京", "d"])
    assert "warnings" not in fs.summary()


def test_a_cpg_that_names_the_wrong_code_page_is_followed_but_warned_about(tmp_path):
    shp = make_shp(tmp_path, names=["Bâtiment", "b", "c", "d"], encoding="latin-1", cpg=False)
    with open(shp[:-4] + ".cpg", "w") as fh:
        fh.write("UTF-8")
    fs = load(shp, height_field="H", building_id_field="NAME")
    assert "B\ufffdtiment" in {f.building_id for f in fs.footprints}
    assert any("not valid utf-8" in w for w in fs.summary()["warnings"])


# ---------------------------------------------------------------- FAULTS 15: not a regular file

def test_a_fifo_as_the_footprint_path_is_refused_without_blocking(tmp_path):
    fifo = tmp_path / "buildings.geojson"
    os.mkfifo(fifo)
    with pytest.raises(CitySeamError, match="buildings.geojson: is a FIFO"):
        load(fifo, height_field="H")
    with pytest.raises(CitySeamError, match="is a FIFO"):
        source_fields(str(fifo))


def test_a_fifo_as_the_dbf_of_a_shapefile_is_refused(tmp_path):
    shp = make_shp(tmp_path)
    os.remove(shp[:-4] + ".dbf")
    os.mkfifo(shp[:-4] + ".dbf")
    with pytest.raises(CitySeamError, match=r"site\.dbf: is a FIFO"):
        load(shp, height_field="H")


# ---------------------------------------------------------------- FAULTS 21, 25: the real cause

def test_a_missing_dbf_is_named_as_the_cause(tmp_path):
    shp = make_shp(tmp_path)
    os.remove(shp[:-4] + ".dbf")
    with pytest.raises(CitySeamError) as e:
        load(shp, height_field="H")
    assert "site.dbf is missing" in str(e.value) and "no such field" not in str(e.value)


def test_random_bytes_named_shp_are_not_a_shapefile(tmp_path):
    rng = np.random.default_rng(1)
    for ext in (".shp", ".shx", ".dbf"):
        (tmp_path / f"junk{ext}").write_bytes(rng.integers(0, 256, 400, dtype=np.uint8).tobytes())
    with pytest.raises(CitySeamError) as e:
        load(tmp_path / "junk.shp", height_field="H")
    assert "junk.shp: not a shapefile" in str(e.value)


def test_random_bytes_named_dbf_beside_a_good_shp_are_not_a_dbase_file(tmp_path):
    shp = make_shp(tmp_path)
    (tmp_path / "site.dbf").write_bytes(np.random.default_rng(2).integers(0, 256, 400, dtype=np.uint8).tobytes())
    with pytest.raises(CitySeamError, match=r"site\.dbf: not a readable dBase file"):
        load(shp, height_field="H")


def test_an_empty_geojson_says_no_features_not_no_such_field(tmp_path):
    path = tmp_path / "empty.geojson"
    path.write_text('{"type": "FeatureCollection", "features": []}')
    with pytest.raises(CitySeamError) as e:
        load(path, height_field="H")
    assert "empty.geojson: no features" in str(e.value)


def test_an_empty_shapefile_says_no_features(tmp_path):
    shp = make_shp(tmp_path, names=["a"])
    with shapefile.Writer(shp[:-4], shapeType=shapefile.POLYGON) as w:
        w.field("H", "N", 10, 2)
    with pytest.raises(CitySeamError, match="site.shp: no features"):
        load(shp, height_field="H")


def test_a_layer_that_is_not_the_shapefiles_own_is_an_error(tmp_path):
    shp = make_shp(tmp_path)
    with pytest.raises(CitySeamError) as e:
        load(shp, height_field="H", layer="roads")
    assert "layer = 'roads'" in str(e.value) and "one layer, 'site'" in str(e.value)
    assert len(load(shp, height_field="H", layer="site").footprints) == 4  # its own name is fine


# ---------------------------------------------------------------- FAULTS 16: NaN / inf vertices

@pytest.mark.parametrize("bad", ["NaN", "Infinity", "-Infinity"])
def test_a_non_finite_vertex_is_rejected_and_rejected_geojson_stays_valid_json(tmp_path, bad):
    ring = [[X0, Y0], [X0 + 10, Y0], [X0 + 10, Y0 + 10], [X0, Y0 + 10], [X0, Y0]]
    feats = [{"type": "Feature", "properties": {"H": 5, "name": "good"},
              "geometry": {"type": "Polygon", "coordinates": [ring]}},
             {"type": "Feature", "properties": {"H": 5, "name": "bad"},
              "geometry": {"type": "Polygon", "coordinates": [[[X0 + 50, Y0], [X0 + 60, Y0], "@", [X0 + 50, Y0 + 10],
                                                              [X0 + 50, Y0]]]}}]
    text = json.dumps({"type": "FeatureCollection", "features": feats,
                       "crs": {"type": "name", "properties": {"name": "EPSG:32633"}}})
    path = tmp_path / "nan.geojson"
    path.write_text(text.replace('"@"', f"[{X0 + 60}, {bad}]"))
    fs = load(path, height_field="H")
    assert [r.status for r in fs.records] == ["used", REJECTED]
    assert fs.records[1].reasons == ["non-finite coordinates"]
    out = tmp_path / "rejected.geojson"
    write_rejected_geojson(fs.records, str(out))
    text = out.read_text()
    doc = json.loads(text, parse_constant=lambda c: pytest.fail(f"{c} in rejected.geojson"))
    (feat,) = doc["features"]
    assert feat["properties"]["name"] == "bad" and feat["properties"]["cityseam_reasons"] == "non-finite coordinates"
    assert feat["geometry"] is None


# ---------------------------------------------------------------- FAULTS 8: used but absent

def thin_geojson(tmp_path, rows):
    """rows: (name, width m, length m, height m); one rectangle each, 100 m apart, UTM 33N."""
    feats = []
    for k, (name, w, length, h) in enumerate(rows):
        x = X0 + 100.0 * k
        ring = [[x, Y0], [x + length, Y0], [x + length, Y0 + w], [x, Y0 + w], [x, Y0]]
        feats.append({"type": "Feature", "properties": {"name": name, "H": h},
                      "geometry": {"type": "Polygon", "coordinates": [ring]}})
    path = tmp_path / "thin.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": feats,
                                "crs": {"type": "name", "properties": {"name": "EPSG:32633"}}}))
    return path


def test_buildings_too_narrow_or_too_low_for_the_surface_are_rejected_naming_the_limit(tmp_path):
    rows = [("ok", 5.0, 20.0, 10.0), ("sliver", 0.02, 50.0, 10.0), ("strip", 0.04, 20.0, 10.0),
            ("flat", 5.0, 20.0, 0.0004), ("low", 5.0, 20.0, 0.005), ("narrow_ok", 0.06, 20.0, 10.0)]
    fs = load(thin_geojson(tmp_path, rows), height_field="H", id_field="name")
    recs = by_id(fs)
    assert set(tops(fs)) == {"ok", "narrow_ok"}
    for name in ("sliver", "strip"):
        assert recs[name].status == REJECTED
        assert reason_code(recs[name].reasons[-1]) == "narrower than min_width", recs[name].reasons
    for name in ("flat", "low"):
        assert recs[name].status == REJECTED
        assert reason_code(recs[name].reasons[-1]) == "height below min_height", recs[name].reasons
    # every footprint that is used can be built: wide and tall enough
    s = fs.summary()
    assert s["used"] + s["repaired"] == 2 and s["rejected"] == 4


def test_a_tiny_height_scale_rejects_every_building_by_height(tmp_path):
    fs = load(thin_geojson(tmp_path, [("a", 5.0, 20.0, 10.0), ("b", 5.0, 20.0, 30.0)]), height_field="H",
              height_scale=1e-9)
    assert not fs.footprints
    assert all(reason_code(r.reasons[-1]) == "height below min_height" for r in fs.records)


def test_read_features_reports_the_deleted_record_as_a_note(tmp_path):
    shp = make_shp(tmp_path)
    _, n, header_len, record_len = dbf_layout(shp[:-4] + ".dbf")
    poke(shp[:-4] + ".dbf", header_len, b"*")
    rr = read_features(fp(shp, height_field="H"), PROJECT, TOL)
    assert len(rr.raw) == 4 and rr.notes["0"] == ["deleted in the .dbf"] and rr.raw[0].attributes == {}
    assert rr.raw[1].attributes == {"NAME": "b", "H": 11.0}
