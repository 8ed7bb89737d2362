"""Outline simplification ([footprints] simplify): Douglas-Peucker within d, vertices near other parts kept.

Hand cases: a vertex 5 cm off a square's edge is dropped, one 20 cm off stays; a 64-gon of radius
10 m keeps the vertices a chord of sagitta <= d needs; a wall shared with a neighbour keeps its
vertices while the far side loses its own; a chord that would cut a hole leaves the footprint as it
was; simplify = 0 turns it off. Then the stitched round building: far fewer wall triangles than the
64 panels give, and better ones.
"""
import math

import numpy as np
import pytest
import shapely

from cityseam.footprints.load import REASONS, reason_code
from cityseam.core.model import REPAIRED, USED, FeatureRecord, Footprint
from cityseam.footprints.simplify import R_SIMPLIFIED, simplify_outlines
from cityseam.core.tolerances import Tolerances
from test_wedges import run, stitched_on_flat

TOL = Tolerances()


def square_with(dy):
    """A 10 x 10 square whose bottom edge has a vertex at (5, -dy)."""
    return [[0, 0], [5, -dy], [10, 0], [10, 10], [0, 10]]


def round_ring(radius=10.0, n=64):
    """A regular n-gon of the radius (m) around the origin, on the 1 mm grid."""
    return [[round(radius * math.cos(2 * math.pi * k / n), 3), round(radius * math.sin(2 * math.pi * k / n), 3)]
            for k in range(n)]


def polygon(ring):
    return {"A": (ring, 9.0, 0.0)}


def test_a_vertex_5_cm_off_an_edge_is_dropped_and_one_20_cm_off_stays():
    fs = run(polygon(square_with(0.05)))
    (f,) = fs.footprints
    assert sorted(map(tuple, f.shell.tolist())) == [(0, 0), (0, 10), (10, 0), (10, 10)]
    (rec,) = fs.records
    assert rec.status == REPAIRED
    (reason,) = rec.reasons
    assert reason_code(reason) == R_SIMPLIFIED and R_SIMPLIFIED in REASONS
    assert reason == f"{R_SIMPLIFIED}: 1 vertex(es) within 0.1 m of the new outline dropped"
    fs = run(polygon(square_with(0.2)))
    assert len(fs.footprints[0].shell) == 5 and fs.records[0].status == USED


def test_simplify_0_turns_it_off():
    fs = run(polygon(square_with(0.05)), simplify=0.0)
    assert len(fs.footprints[0].shell) == 5 and fs.records[0].status == USED


def test_a_round_building_keeps_the_vertices_its_chords_need():
    """A 64-gon of radius 10 m: a chord c has sagitta c^2 / (8 R) <= 0.1 m, so c <= 2.83 m, and the
    64 vertices (0.98 m apart) become 22 to 32; every dropped vertex lies within 0.1 m of the new
    outline, and the new vertices are old ones."""
    ring = round_ring()
    fs = run(polygon(ring))
    (f,) = fs.footprints
    assert 22 <= len(f.shell) <= 32
    old = shapely.Polygon(ring)
    new = shapely.Polygon(f.shell)
    assert shapely.hausdorff_distance(old.exterior, new.exterior) <= 0.1 + 1e-9
    assert {tuple(p) for p in f.shell.tolist()} <= {tuple(p) for p in ring}
    assert new.is_valid and 0 < old.area - new.area < 0.1 * old.length
    assert f"{64 - len(f.shell)} vertex(es)" in fs.records[0].reasons[0]


def test_a_shared_wall_keeps_its_vertices_and_the_far_side_loses_its_own():
    """A (x 0..10) and B (x 10..18) share the wall x = 10, both with a vertex at (10, 3.02) on it
    (2 cm off the straight wall); A's west wall has one 3 cm off. A's west vertex goes, the shared
    wall's stay (within 2 d + snap_gap of the other part)."""
    a = [[0, 0], [10, 0], [10.02, 3], [10, 6], [0, 6], [-0.03, 3]]
    b = [[10, 0], [18, 0], [18, 6], [10, 6], [10.02, 3]]
    fs = run({"A": (a, 9.0, 0.0), "B": (b, 12.0, 0.0)})
    by = {f.fid: f for f in fs.footprints}
    assert [10.02, 3] in by["A"].shell.tolist() and [10.02, 3] in by["B"].shell.tolist()
    assert [-0.03, 3] not in by["A"].shell.tolist() and len(by["A"].shell) == 5
    assert {r.fid: r.status for r in fs.records} == {"A": REPAIRED, "B": USED}


def test_a_chord_that_would_cut_a_hole_leaves_the_footprint_as_it_was():
    """The bottom edge bulges 8 cm out at (5, -0.08); a hole reaches 3 cm below y = 0, inside the
    bulge: the chord (0, 0)-(10, 0) would cross it, so nothing is dropped."""
    shell = np.array(square_with(0.08), float)
    hole = np.array([[4, -0.03], [5, 1], [6, -0.03]], float)  # clockwise
    fp = Footprint(fid="A", building_id="A", shell=shell, holes=[hole], base=0.0, top=9.0)
    rec = FeatureRecord(source="mem", fid="A")
    (out,) = simplify_outlines([fp], {"A": rec}, 0.1, 0.25, TOL)
    assert out is fp and rec.status == USED
    # a flat hole 9 cm thick (both its side vertices within 0.1 m of the chord between its ends)
    # would collapse to a line: the footprint stays as it was
    flat = np.array([[2, 2], [3, 1.955], [4, 2], [3, 2.045]], float)[::-1].copy()  # clockwise
    fp3 = Footprint(fid="A", building_id="A", shell=np.array(square_with(0.2), float), holes=[flat], base=0.0, top=9.0)
    rec3 = FeatureRecord(source="mem", fid="A")
    (out,) = simplify_outlines([fp3], {"A": rec3}, 0.1, 0.25, TOL)
    assert out is fp3 and rec3.status == USED
    # without the hole, the same vertex goes
    fp2 = Footprint(fid="A", building_id="A", shell=shell, holes=[], base=0.0, top=9.0)
    (out,) = simplify_outlines([fp2], {"A": rec}, 0.1, 0.25, TOL)
    assert len(out.shell) == 4 and rec.status == REPAIRED


def test_the_simplified_round_building_is_stitched_with_fewer_and_better_wall_triangles():
    """The 64-gon, 20 m high, a 0.98 m panel per edge: stitched with near_edge 2 m, simplified (d =
    0.1 m) it needs fewer than half the triangles, with a mean Qt no lower."""
    ring = round_ring()
    reps = {d: stitched_on_flat(run({"A": (ring, 20.0, 0.0)}, simplify=d), 30.0, near=2.0)[1] for d in (0.0, 0.1)}
    assert reps[0.1]["triangles"] < 0.5 * reps[0.0]["triangles"]
    assert reps[0.1]["qt"]["mean"] >= reps[0.0]["qt"]["mean"] - 0.005
    assert reps[0.1]["qt"]["min"] > 0.3


def test_a_corner_that_dropping_a_vertex_would_sharpen_stays_as_it_was():
    """The tip at (0, 0) is 7.97 deg (its edge to (1, 0.14)); (1, 0.14) lies 0.09 m from the chord
    (0, 0)-(10, 0.5), but dropping it would make the tip 2.86 deg: nothing is dropped. Moved 0.2 m
    along, the tip's edge runs to (1.2, 0.14), and the same chord leaves the same 2.86 deg tip,
    which is still sharper than the old 6.7 deg one."""
    for u in ([1, 0.14], [1.2, 0.14]):
        fp = Footprint(fid="A", building_id="A", shell=np.array([[0, 0], [10, 0], [10, 0.5], u], float), holes=[],
                       base=0.0, top=9.0)
        rec = FeatureRecord(source="mem", fid="A")
        (out,) = simplify_outlines([fp], {"A": rec}, 0.1, 0.25, TOL)
        assert out is fp and rec.status == USED
    # a blunt corner (the square's) may lose its neighbour: 1 vertex 5 cm off its edge goes
    fp = Footprint(fid="A", building_id="A", shell=np.array(square_with(0.05), float), holes=[], base=0.0, top=9.0)
    (out,) = simplify_outlines([fp], {"A": FeatureRecord(source="mem", fid="A")}, 0.1, 0.25, TOL)
    assert len(out.shell) == 4


def test_a_negative_simplify_is_a_config_error_naming_the_key(tmp_path):
    from cityseam import config
    from conftest import OKC_SHP

    raw = {"footprints": {"path": OKC_SHP, "height_field": "AVGHT_M", "simplify": -0.1}}
    with pytest.raises(config.ConfigError) as err:
        config.from_dict(raw, source="bad.toml", base_dir=str(tmp_path))
    assert err.value.problems == ["[footprints] simplify = -0.1: must be >= 0"]
    assert config.defaults()["footprints"]["simplify"] == 0.1
