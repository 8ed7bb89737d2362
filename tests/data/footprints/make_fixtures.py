"""Regenerate the hand-made footprint fixtures in this folder.

    cd /work/main && .venv/bin/python tests/data/footprints/make_fixtures.py

rules.geojson  one feature per validation rule, in EPSG:32633 (metres), each 10 m x 10 m-ish and
               100 m apart from the next (feature k at x = X0 + 100 k); property ``name`` says which
               rule it exercises, ``expect`` the status, ``reason`` the expected reason code, ``h`` the
               height, ``base`` the base. Areas are exact on paper (see tests/test_footprints.py).
lonlat.geojson three squares in WGS 84 lon/lat (RFC 7946, no crs member) in Cape Town (UTM 34S);
               the third is clockwise (against RFC 7946).
shp_*.shp      shapefiles written with pyshp: rings in the shapefile convention and against it.
parts.osm      an OSM XML city block: a building outline with two building:part ways (one starting
               at level 2), a free-standing building, an unclosed building way, and two areas that
               are not buildings (building=no, a park).
"""
from __future__ import annotations

import json
import os

import shapefile

HERE = os.path.dirname(os.path.abspath(__file__))
X0, Y0 = 500000.0, 5000000.0
UTM33 = ('PROJCS["WGS_1984_UTM_Zone_33N",GEOGCS["GCS_WGS_1984",DATUM["D_WGS_1984",SPHEROID["WGS_1984",6378137.0,'
         '298.257223563]],PRIMEM["Greenwich",0.0],UNIT["Degree",0.0174532925199433]],PROJECTION["Transverse_Mercator"],'
         'PARAMETER["False_Easting",500000.0],PARAMETER["False_Northing",0.0],PARAMETER["Central_Meridian",15.0],'
         'PARAMETER["Scale_Factor",0.9996],PARAMETER["Latitude_Of_Origin",0.0],UNIT["Meter",1.0]]')


def sq(x, y, s=10.0, ccw=True):
    """Closed square ring with lower-left (x, y), side s."""
    r = [[x, y], [x + s, y], [x + s, y + s], [x, y + s], [x, y]]
    return r if ccw else r[::-1]


def shift(ring, k):
    return [[X0 + 100.0 * k + p[0], Y0 + p[1]] for p in ring]


def rules():
    """(name, expect, reason, props, geometry in local metres) for each rule."""
    R = []

    def add(name, expect, reason, geom, h=10.0, **props):
        R.append((name, expect, reason, dict(h=h, **props), geom))

    add("ok_square", "used", "", {"type": "Polygon", "coordinates": [sq(0, 0)]})
    add("courtyard", "used", "", {"type": "Polygon", "coordinates": [sq(0, 0, 30), sq(10, 10, 10, ccw=False)]})
    add("two_parts", "used", "", {"type": "MultiPolygon", "coordinates": [[sq(0, 0)], [sq(20, 0)]]})
    add("unclosed_ring", "repaired", "ring closed", {"type": "Polygon", "coordinates": [sq(0, 0)[:-1]]})
    add("repeated_vertex", "repaired", "repeated vertices removed",
        {"type": "Polygon", "coordinates": [[[0, 0], [10, 0], [10, 0], [10, 10], [0, 10], [0, 0]]]})
    add("short_edge", "repaired", "short edges collapsed",
        {"type": "Polygon", "coordinates": [[[0, 0], [10, 0], [10, 0.004], [10, 10], [0, 10], [0, 0]]]})
    add("spike", "repaired", "spikes removed",
        {"type": "Polygon", "coordinates": [[[0, 0], [10, 0], [10, 4.99], [20, 5], [10, 5.01], [10, 10], [0, 10],
                                              [0, 0]]]})
    add("bowtie", "repaired", "self-intersection repaired",
        {"type": "Polygon", "coordinates": [[[0, 0], [10, 10], [10, 0], [0, 10], [0, 0]]]})
    # GeoJSON 2008 with a projected crs has no orientation rule: a CW shell is re-oriented silently
    # (RFC 7946 lon/lat GeoJSON has one: see lonlat.geojson)
    add("cw_shell", "used", "", {"type": "Polygon", "coordinates": [sq(0, 0, ccw=False)]})
    add("hole_outside", "repaired", "hole outside shell removed",
        {"type": "Polygon", "coordinates": [sq(0, 0), sq(20, 0, 2, ccw=False)]})
    add("small_hole", "repaired", "small hole removed",
        {"type": "Polygon", "coordinates": [sq(0, 0), sq(5, 5, 0.05, ccw=False)]})
    add("closed_line", "repaired", "closed polyline read as polygon", {"type": "LineString", "coordinates": sq(0, 0)})
    add("open_line", "rejected", "open polychain bounds no area",
        {"type": "LineString", "coordinates": sq(0, 0)[:-1]})
    add("point", "rejected", "not a polygon", {"type": "Point", "coordinates": [5, 5]})
    add("null_geometry", "rejected", "null geometry", None)
    add("empty_geometry", "rejected", "empty geometry", {"type": "Polygon", "coordinates": [[]]})
    add("degenerate", "rejected", "degenerate polygon",
        {"type": "Polygon", "coordinates": [[[0, 0], [10, 0], [20, 0], [0, 0]]]})
    add("tiny", "rejected", "area below min_area", {"type": "Polygon", "coordinates": [sq(0, 0, 0.05)]})
    add("no_height", "rejected", "no height", {"type": "Polygon", "coordinates": [sq(0, 0)]}, h=None)
    add("text_height", "rejected", "height not numeric", {"type": "Polygon", "coordinates": [sq(0, 0)]}, h="tall")
    add("negative_height", "rejected", "negative height", {"type": "Polygon", "coordinates": [sq(0, 0)]}, h=-5)
    add("absurd_height", "rejected", "absurd height", {"type": "Polygon", "coordinates": [sq(0, 0)]}, h=5000)
    add("base_above_top", "rejected", "base at or above top", {"type": "Polygon", "coordinates": [sq(0, 0)]},
        h=10, base=20)
    add("metres_text", "used", "", {"type": "Polygon", "coordinates": [sq(0, 0)]}, h="12.5 m", base="2,5")
    add("feet_text", "used", "", {"type": "Polygon", "coordinates": [sq(0, 0)]}, h="40 ft")
    add("floors_only", "used", "", {"type": "Polygon", "coordinates": [sq(0, 0)]}, h=None, floors=4)
    add("zero_height_floors", "used", "", {"type": "Polygon", "coordinates": [sq(0, 0)]}, h=0, floors=2)
    # the duplicate of ok_square: same square, other start vertex, other orientation -> same polygon
    add("duplicate", "rejected", "duplicate of",
        {"type": "Polygon", "coordinates": [[[10, 10], [10, 0], [0, 0], [0, 10], [10, 10]]]})
    return R


def write_rules():
    feats = []
    for k, (name, expect, reason, props, geom) in enumerate(rules()):
        kk = 0 if name == "duplicate" else k  # the duplicate sits on ok_square
        if geom is not None and geom["type"] == "Polygon":
            geom = {"type": "Polygon", "coordinates": [shift(r, kk) for r in geom["coordinates"]]}
        elif geom is not None and geom["type"] == "MultiPolygon":
            geom = {"type": "MultiPolygon", "coordinates": [[shift(r, kk) for r in p] for p in geom["coordinates"]]}
        elif geom is not None and geom["type"] == "LineString":
            geom = {"type": "LineString", "coordinates": shift(geom["coordinates"], kk)}
        elif geom is not None and geom["type"] == "Point":
            geom = {"type": "Point", "coordinates": shift([geom["coordinates"]], kk)[0]}
        p = {"name": name, "expect": expect, "reason": reason, "h": props.get("h"), "base": props.get("base"),
             "floors": props.get("floors"), "bid": "block" if name in ("ok_square", "courtyard") else None}
        feats.append({"type": "Feature", "id": k, "properties": p, "geometry": geom})
    doc = {"type": "FeatureCollection", "name": "rules",
           "crs": {"type": "name", "properties": {"name": "urn:ogc:def:crs:EPSG::32633"}}, "features": feats}
    with open(os.path.join(HERE, "rules.geojson"), "w") as fh:
        fh.write('{"type": "FeatureCollection", "name": "rules",\n"crs": ' + json.dumps(doc["crs"])
                 + ',\n"features": [\n' + ",\n".join(json.dumps(f) for f in feats) + "\n]}\n")


def write_lonlat():
    # two 0.0001 deg squares in Cape Town (lon 18.42, lat -33.92): UTM zone 34 south
    def ll(x, y, s=0.0001):
        return [[x, y], [x + s, y], [x + s, y + s], [x, y + s], [x, y]]

    feats = [{"type": "Feature", "properties": {"h": 9}, "geometry": {"type": "Polygon", "coordinates": [ll(18.42, -33.92)]}},
             {"type": "Feature", "properties": {"h": 6},
              "geometry": {"type": "Polygon", "coordinates": [ll(18.4203, -33.92)]}},
             {"type": "Feature", "properties": {"h": 4},  # clockwise: against RFC 7946
              "geometry": {"type": "Polygon", "coordinates": [ll(18.4206, -33.92)[::-1]]}}]
    with open(os.path.join(HERE, "lonlat.geojson"), "w") as fh:
        json.dump({"type": "FeatureCollection", "features": feats}, fh)


def write_shapefiles():
    def writer(name, shape_type=shapefile.POLYGON, prj=True):
        w = shapefile.Writer(os.path.join(HERE, name), shapeType=shape_type)
        w.field("HEIGHT", "N", 10, 2)
        w.field("NAME", "C", 20)
        if prj:
            with open(os.path.join(HERE, name + ".prj"), "w") as fh:
                fh.write(UTM33)
        return w

    def at(ring, k):
        return [(X0 + 100.0 * k + x, Y0 + y) for x, y in ring]

    # shp_rings: shapefile convention (outer CW, hole CCW), a record with two outer rings,
    # an all-CCW record (orientation against the convention), an unclosed ring, a null shape
    w = writer("shp_rings")
    w.poly([at(sq(0, 0, 30, ccw=False), 0), at(sq(10, 10, 10, ccw=True), 0)])
    w.record(12.0, "courtyard")
    w.poly([at(sq(0, 0, ccw=False), 1), at(sq(20, 0, ccw=False), 1)])
    w.record(8.0, "two_outer")
    w.poly([at(sq(0, 0, ccw=True), 2)])
    w.record(8.0, "ccw_outer")
    s = shapefile.Shape(shapefile.POLYGON)
    s.points = [list(p) for p in at(sq(0, 0, ccw=False)[:-1], 3)]  # 4 vertices, not closed
    s.parts = [0]
    w.shape(s)
    w.record(8.0, "unclosed")
    w.null()
    w.record(8.0, "null")
    w.poly([at(sq(0, 0, 30, ccw=True), 5), at(sq(10, 10, 10, ccw=False), 5)])  # all reversed: flip as a whole
    w.record(5.0, "reversed_courtyard")
    w.close()

    w = writer("shp_lines", shapefile.POLYLINE)
    w.line([at(sq(0, 0)[:-1], 0)])
    w.record(8.0, "open")
    w.line([at(sq(0, 0), 1)])
    w.record(8.0, "closed")
    w.close()

    w = writer("shp_noprj", prj=False)
    w.poly([at(sq(0, 0, ccw=False), 0)])
    w.record(8.0, "a")
    w.close()


def write_osm():
    # nodes on a 0.0001 deg grid near Helsinki (lon 24.94, lat 60.17): ~5.5 m x 11 m cells
    lon0, lat0, d = 24.94, 60.17, 0.0001
    nodes, ways = {}, []

    def node(i, j):
        nid = 1000 + 100 * i + j
        nodes[nid] = (lon0 + i * d, lat0 + j * d)
        return nid

    def way(wid, ij, tags):
        ways.append((wid, [node(i, j) for i, j in ij], tags))

    # building 1: 4 x 2 cells; parts: left half (levels 3), right half starts at level 2 (levels 5)
    way(1, [(0, 0), (4, 0), (4, 2), (0, 2), (0, 0)], {"building": "yes", "height": "12"})
    way(2, [(0, 0), (2, 0), (2, 2), (0, 2), (0, 0)], {"building:part": "yes", "building:levels": "3"})
    way(3, [(2, 0), (4, 0), (4, 2), (2, 2), (2, 0)],
        {"building:part": "yes", "building:levels": "5", "building:min_level": "2"})
    # building 4: free-standing, height in metres
    way(4, [(6, 0), (8, 0), (8, 2), (6, 2), (6, 0)], {"building": "yes", "height": "15 m"})
    # way 5: a building outline that does not close
    way(5, [(10, 0), (12, 0), (12, 2), (10, 2)], {"building": "yes", "height": "9"})
    # way 6: building=no (not a building) and way 7: a park: neither is a footprint
    way(6, [(14, 0), (16, 0), (16, 2), (14, 2), (14, 0)], {"building": "no", "amenity": "shelter"})
    way(7, [(0, 4), (16, 4), (16, 8), (0, 8), (0, 4)], {"leisure": "park"})
    lines = ["<?xml version='1.0' encoding='UTF-8'?>", "<osm version='0.6' generator='make_fixtures.py'>"]
    for nid, (lon, lat) in sorted(nodes.items()):
        lines.append(f"  <node id='{nid}' version='1' lat='{lat:.7f}' lon='{lon:.7f}'/>")
    for wid, nds, tags in ways:
        lines.append(f"  <way id='{wid}' version='1'>")
        lines += [f"    <nd ref='{n}'/>" for n in nds]
        lines += [f"    <tag k='{k}' v='{v}'/>" for k, v in tags.items()]
        lines.append("  </way>")
    lines.append("</osm>")
    with open(os.path.join(HERE, "parts.osm"), "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    write_rules()
    write_lonlat()
    write_shapefiles()
    write_osm()
