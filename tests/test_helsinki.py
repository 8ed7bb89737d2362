"""Helsinki's OSM extract, footprints only (issue 22: a user's own site, first try), and the courtyard repairs.

The end-to-end run is coarser than the defaults ([mesh] sizes, building STL only): at the defaults it takes
about 3 minutes on 2 cores (2.4 M tetrahedra).
"""
from __future__ import annotations

import json
import os

import numpy as np
import pytest
import shapely
from conftest import DATA

from cityseam.core.model import FeatureRecord, Footprint
from cityseam.core.tolerances import Tolerances
from cityseam.footprints.courtyards import R_BRIDGED, R_NARROW_HOLE, fill_pinching_courtyards

TOL = Tolerances()
PBF = os.path.join(DATA, "helsinki", "Helsinki.osm.pbf")


def _square(x0, y0, x1, y1):
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)


def _union(fps):
    return shapely.unary_union([shapely.Polygon(f.shell, f.holes) for f in fps])


def _repaired(holes, **kw):
    fp = Footprint(fid="a", building_id="a", shell=_square(0, 0, 10, 10), holes=[h[::-1] for h in holes],
                   base=0.0, top=6.0)
    rec = FeatureRecord(source="t", fid="a")
    out = fill_pinching_courtyards([fp], {"a": rec}, kw.get("bridge_width", 1.0), kw.get("snap", 0.05), TOL)
    return out, rec


def test_a_hole_touching_the_outline_at_a_corner_is_bridged_with_the_exact_area():
    # a 10 m square with a diamond hole (diagonals 4 m: 8 m2) whose corner touches the outline at (5, 0);
    # the bridge fills the hole within the 1 m square around (5, 0): the triangle |x - 5| <= y <= 0.5
    # (0.25 m2), so 100 - 8 + 0.25 = 92.25 m2 remain
    diamond = np.array([[5, 0], [7, 2], [5, 4], [3, 2]], float)
    out, rec = _repaired([diamond])
    assert len(out) == 2 and out[1].fid == "a" and out[1].part == 1 and out[1].base == 0 and out[1].top == 6
    u = _union(out)
    assert u.geom_type == "Polygon" and len(u.interiors) == 1
    assert u.area == pytest.approx(92.25, abs=1e-9)
    assert u.exterior.intersection(u.interiors[0]).is_empty  # the courtyard no longer reaches the outside
    assert shapely.Polygon(u.exterior).equals(shapely.Polygon(_square(0, 0, 10, 10)))  # the outline as it was
    assert rec.status == "repaired" and rec.reasons[0].startswith(R_BRIDGED + ": a courtyard touching the outline "
                                                                  "at (5.000, 0.000)")


def test_two_holes_touching_at_a_point_are_bridged_there():
    # two diamonds (8 m2 each) touching at (5, 5): each loses the triangle within 0.5 m of it (0.25 m2)
    a = np.array([[1, 5], [3, 3], [5, 5], [3, 7]], float)
    b = np.array([[5, 5], [7, 3], [9, 5], [7, 7]], float)
    out, rec = _repaired([a, b])
    u = _union(out)
    assert len(u.interiors) == 2 and u.area == pytest.approx(100 - 16 + 0.5, abs=1e-9)
    assert u.interiors[0].intersection(u.interiors[1]).is_empty
    assert "touching another courtyard at (5.000, 5.000)" in rec.reasons[0]


def test_a_courtyard_narrower_than_snap_gap_is_filled_and_a_wide_one_kept():
    sliver = _square(2, 5, 8, 5.003)  # 3 mm wide: a hairline gap
    court = _square(2, 1, 4, 3)  # 2 m wide: a courtyard
    out, rec = _repaired([sliver, court])
    u = _union(out)
    assert len(u.interiors) == 1 and u.area == pytest.approx(100 - 4, abs=1e-9)
    assert [r.split(":")[0] for r in rec.reasons] == [R_NARROW_HOLE]
    out, rec = _repaired([sliver, court], snap=0.0)  # snap_gap = 0: nothing filled
    assert len(out) == 1 and not rec.reasons


def test_courtyards_that_touch_nothing_are_left_as_they_are():
    out, rec = _repaired([_square(2, 2, 4, 4), _square(6, 6, 8, 8)])
    assert len(out) == 1 and rec.status == "used"


@pytest.mark.slow
def test_helsinki_footprints_only_runs_end_to_end_watertight(tmp_path):
    from cityseam import config, pipeline

    cfg = config.from_dict({"project": {"name": "hel"},
                            "footprints": {"path": PBF, "floors_field": "building:levels", "default_height": 12.0},
                            "mesh": {"building_size": 6.0, "terrain_size": 15.0, "max_size": 120.0,
                                     "formats": ["openfoam"]},
                            "output": {"formats": ["stl"], "surface_formats": ["stl_binary"]}},
                           source="hel", base_dir=str(tmp_path))
    out = str(tmp_path / "out")
    pipeline.run(cfg, out)
    rep = json.load(open(os.path.join(out, "report.json")))
    assert rep["status"] == "ok"
    fp = rep["footprints"]
    # every feature accounted for, each with one status (624 features: 494 buildings and 130 parts / other)
    assert fp["input"] == len(fp["features"]) == 624
    assert fp["used"] + fp["repaired"] + fp["rejected"] == fp["input"]
    assert {f["status"] for f in fp["features"]} <= {"used", "repaired", "rejected"}
    assert all(f["reasons"] for f in fp["features"] if f["status"] != "used")
    # the repairs that make it run: the 3 mm sliver of c00001, the courtyards touching at a point
    reasons = {f["id"]: f["reasons"] for f in fp["features"]}
    assert any(r.startswith("narrow courtyard filled") for r in reasons["way/88777728"])
    assert fp["by_reason"].get("hole touching at a point bridged", 0) >= 3
    s = rep["surface"]
    assert s["boundary_loops"] == 1 and s["non_manifold_edges"] == 0 and s["inconsistent_edges"] == 0
    assert s["pinched_vertices"] == 0 and s["degenerate"] == 0 and s["self_intersections"] == 0
    m = rep["mesh"]
    assert m["tetrahedra"] > 100_000 and m["volume_m3"] > 0
    assert set(m["patches"]) == {"terrain", "buildings", "inlet", "outlet", "side_left", "side_right", "top"}
    assert all(n > 0 for n in m["patches"].values())
    assert os.path.isfile(os.path.join(out, "hel_openfoam", "constant", "polyMesh", "boundary"))
