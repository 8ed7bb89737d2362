"""Terrain wedges: the tip of a sharp wedge of terrain between ground-standing parts is filled.

Hand cases whose fill can be computed: two parts touching at a point with a 4 deg wedge between
them, a 3.7 deg slot in one part, a 15 deg wedge (left alone), a floating part (ignored), a 0.23 deg
wedge whose tip is a crossing of two walls (Boston), a 0.43 deg wedge of a lower part's roof outside
a taller part's wall (Boston; cut off), a 1.55 deg tip of a lower roof along a taller wall (Boston;
raised); then the
whole pipeline on two touching parts (surface Qt) and the real case, Cape Town's 2.0 deg wedge.
"""
import math
import os

import numpy as np
import pytest
import shapely
from conftest import ROOT

from cityseam import config
from cityseam.core.model import REPAIRED, USED, Frame, RawFeature
from cityseam.core.tolerances import Tolerances
from cityseam.footprints.load import REASONS, reason_code, validate
from cityseam.footprints.wedges import R_ROOF_TIP, R_ROOF_WEDGE, R_WEDGE
from cityseam.ingest.vector import ReadResult

TOL = Tolerances()
FRAME = Frame("", "EPSG:32633", (0.0, 0.0), 32633)


def run(polys, **kw):
    """validate() on features {fid: (ring, top, base)} with the config defaults (+ kw)."""
    cfg = config.defaults()["footprints"]
    cfg.update(path="mem", height_field="h", base_field="b", **kw)
    raw = [RawFeature(fid, [[np.asarray(r + r[:1], float)]], {"h": top, "b": base}, "Polygon")
           for fid, (r, top, base) in polys.items()]
    return validate(ReadResult(frame=FRAME, raw=raw, source_crs="EPSG:32633", source="mem"), cfg, TOL)


def wedge_pair(deg):
    """A below the x axis, B above the ray at ``deg`` from the origin: a wedge of deg between them."""
    t = math.tan(math.radians(deg))
    a = [[0, 0], [10, -5], [10, 0]]
    b = [[0, 0], [10, round(10 * t, 3)], [0, 10]]
    return {"A": (a, 10.0, 0.0), "B": (b, 20.0, 0.0)}


def union(fs):
    return shapely.union_all([shapely.Polygon(f.shell, f.holes) for f in fs.footprints], grid_size=TOL.precision)


def test_a_4_degree_wedge_between_touching_parts_is_filled_at_its_tip():
    fs = run(wedge_pair(4.0))
    by = {r.fid: r for r in fs.records}
    # the fill belongs to the lower part (A, top 10), stands on the ground, ends 0.5 m wide
    assert by["A"].status == REPAIRED and by["B"].status == USED
    (reason,) = by["A"].reasons
    assert reason_code(reason) == R_WEDGE and R_WEDGE in REASONS
    assert "between it and feature B at (0.000, 0.000)" in reason and "4.0 deg" in reason
    fills = [f for f in fs.footprints if f.part == 1]
    assert len(fills) == 1 and fills[0].fid == "A" and fills[0].base == 0.0 and fills[0].top == 10.0
    # depth L = w / (2 sin(a/2)) = 0.5 / (2 sin 2 deg) = 7.17 m; the terrain it takes is the
    # wedge triangle up to L: L^2 sin(4 deg) / 2 = 1.79 m2 (the fill's own corners lie 5 mm inside A and B)
    alpha = math.atan2(0.699, 10)  # B's corner is on the grid: 3.998 deg
    L = 0.5 / (2 * math.sin(alpha / 2))
    added = union(fs).area - 25.0 - 50.0  # A and B are triangles of 25 and 50 m2
    assert added == pytest.approx(0.5 * L * L * math.sin(alpha), abs=0.01)
    assert f"{L:.2f} m deep" in reason
    # no terrain corner sharper than 10 deg is left anywhere
    assert min_terrain_angle(union(fs)) > 10.0


def min_terrain_angle(geom):
    """The smallest terrain angle (deg) at any vertex of a union (rays sorted around each vertex)."""
    from collections import defaultdict

    rays = defaultdict(list)
    for g in getattr(geom, "geoms", [geom]):
        g = shapely.geometry.polygon.orient(g, 1.0)
        for ring in [g.exterior, *g.interiors]:
            c = np.asarray(ring.coords)[:-1]
            for i in range(len(c)):
                p, n = c[i - 1] - c[i], c[(i + 1) % len(c)] - c[i]
                rays[tuple(c[i])] += [(math.atan2(p[1], p[0]), 0), (math.atan2(n[1], n[0]), 1)]
    best = 360.0
    for r in rays.values():
        r.sort()
        for k, (a, kind) in enumerate(r):
            a2, kind2 = r[(k + 1) % len(r)]
            if kind == 0 and kind2 == 1:
                best = min(best, math.degrees((a2 - a) % (2 * math.pi)))
    return best


def test_a_wedge_wider_than_the_angle_is_left_alone():
    fs = run(wedge_pair(15.0))
    assert [r.status for r in fs.records] == [USED, USED]
    assert len(fs.footprints) == 2
    assert 14.9 < min_terrain_angle(union(fs)) < 15.1


def test_fill_wedge_angle_0_turns_it_off():
    fs = run(wedge_pair(4.0), fill_wedge_angle=0.0)
    assert [r.status for r in fs.records] == [USED, USED] and len(fs.footprints) == 2


def test_a_narrow_slot_in_one_part_is_filled_at_its_tip():
    # a 10 x 10 block with a slot from its north side down to a tip at (5, 2): 3.7 deg at the tip
    ring = [[0, 0], [10, 0], [10, 10], [5.26, 10], [5, 2], [4.74, 10], [0, 10]]
    fs = run({"S": (ring, 6.0, 0.0)})
    (r,) = fs.records
    assert r.status == REPAIRED and "a slot of its own outline" in r.reasons[0] and "at (5.000, 2.000)" in r.reasons[0]
    alpha = 2 * math.atan(0.26 / 8)
    L = min(0.5 / (2 * math.sin(alpha / 2)), 0.9 * math.hypot(0.26, 8))  # 7.7 m, capped at 0.9 x the side: 7.2 m
    added = union(fs).area - shapely.Polygon(ring).area
    assert added == pytest.approx(0.5 * L * L * math.sin(alpha), abs=0.01)
    assert min_terrain_angle(union(fs)) > 10.0


def test_a_floating_part_makes_no_wedge():
    p = wedge_pair(4.0)
    p["B"] = (p["B"][0], 20.0, 3.0)  # B starts 3 m above the ground: no terrain wedge at the ground
    fs = run(p)
    assert [r.status for r in fs.records] == [USED, USED]


def stitched_on_flat(fs, xmax, near=1.0):
    """The walk union of fs's footprints stitched into flat ground over [-30, xmax] x [-30, 40]
    (near_edge 1 m unless given): (buildings, surface report), checked closed, manifold, free of crossings."""
    from cityseam.ingest.dem import FlatGround
    from cityseam.surface import build_surface
    from cityseam.union.cluster import cluster_footprints
    from cityseam.union.runner import unite

    box = np.array([[-30.0, -30.0], [xmax, -30.0], [xmax, 40.0], [-30.0, 40.0]])
    bs, urep = unite(cluster_footprints(fs.footprints, TOL), "walk", TOL, {"bridge_width": 0.5 * near})
    assert not urep["failed_clusters"]
    _, rep = build_surface(bs, FlatGround(0.0), box, {"near_edge": near, "max_edge": 10.0, "grading": 0.3},
                           {"ground_reference": "min"}, TOL)
    assert rep["boundary_loops"] == 1 and rep["non_manifold_edges"] == 0 and rep["self_intersections"] == 0
    return bs, rep


def test_the_filled_pair_gives_a_surface_without_poor_triangles():
    """Whole chain on a 2 deg pair: walk union, stitched surface; without the fill the wedge's
    triangles have Qt < 0.1 (checked), with it none does."""
    qmin = {angle: stitched_on_flat(run(wedge_pair(2.0), fill_wedge_angle=angle), 40.0)[1]["qt"]["min"]
            for angle in (0.0, 10.0)}
    assert qmin[0.0] < 0.1 < 0.2 < qmin[10.0]



def test_a_wedge_whose_tip_is_a_crossing_of_two_walls_is_filled():
    """Boston 376/390 by hand: B's east wall crosses A's west wall at 0.23 deg, B's south-east corner
    24 mm inside A, its north-east corner 58 mm outside (beyond snap_gap): a terrain wedge 14 m long
    whose tip is no vertex. Its triangles were needles (2 degenerate, 16 below Qt 0.1, min 0.0007).
    The fill runs from behind the crossing (inside both) to B's north-east corner, so it adds exactly
    the wedge: the triangle of the crossing, that corner and its foot on A's wall."""
    A = [[0, 0], [20, 0], [20, 30], [0, 30]]
    B = [[-15, 5], [0.024, 5], [-0.058, 25], [-15, 25]]
    fs = run({"A": (A, 52.5, 0.0), "B": (B, 28.0, 0.0)})
    by = {r.fid: r for r in fs.records}
    assert by["A"].status == USED and by["B"].status == REPAIRED
    (reason,) = by["B"].reasons
    assert reason_code(reason) == R_WEDGE and "0.2 deg of terrain between it and feature A at (0.000, 10.854)" in reason
    assert "where their edges cross, filled 14.15 m deep" in reason
    fill = [f for f in fs.footprints if f.part == 1]
    assert len(fill) == 1 and fill[0].fid == "B" and fill[0].top == 28.0 and fill[0].base == 0.0
    a, b = shapely.Polygon(A), shapely.Polygon(B)
    x = 5 + 20 * 0.024 / 0.082  # the crossing on x = 0
    wedge = 0.5 * 0.058 * (25 - x)
    rest = shapely.union_all([shapely.Polygon(f.shell) for f in fs.footprints if f.fid == "B"])
    assert rest.difference(a).area - b.difference(a).area == pytest.approx(wedge, abs=1e-6)
    bs, rep = stitched_on_flat(fs, 60.0, near=2.0)  # Boston's near_edge
    assert len(bs) == 1 and len(bs[0].polyhedra) == 1
    assert bs[0].volume == pytest.approx(a.area * 52.5 + rest.difference(a).area * 28.0, abs=1e-6)
    assert rep["inconsistent_edges"] == 0 and rep["degenerate"] == 0 and rep["excluded"] == []
    assert rep["qt"]["min"] > 0.2 and rep["qt"]["below_0_1"] == 0
    assert min_terrain_angle(union(fs)) > 10.0


def test_a_wedge_of_a_lower_roof_outside_a_taller_parts_wall_is_cut_off():
    """Boston 6928 along 343 (c00227) by hand: the lower part B overlaps the taller A, and B's west
    wall runs outside A's at 0.43 deg, from 1 mm off it at V (36 m north) to 264 mm at W, where B's
    next edge crosses back into A: a wedge of B's 3.5 m roof 35 m long against A's 17.5 m wall
    (19 triangles below Qt 0.1, min 0.007). The hairline snap pushes V 25 mm into A (the wedge's
    tip is then a crossing); the wedge is cut off: V and W go onto A's wall, which gets the two
    points too."""
    A = [[0, 0], [20, 0], [20, 37], [0, 37]]
    B = [[-0.001, 36], [-0.264, 1], [15, -4], [15, 36.5]]
    fs = run({"A": (A, 17.5, 0.0), "B": (B, 3.5, 0.0)})
    by = {r.fid: r for r in fs.records}
    assert by["A"].status == REPAIRED and by["B"].status == REPAIRED
    assert [reason_code(x) for x in by["A"].reasons] == [R_ROOF_WEDGE] and R_ROOF_WEDGE in REASONS
    assert [reason_code(x) for x in by["B"].reasons] == ["snapped to a neighbour", R_ROOF_WEDGE]
    assert "0.4 deg of its roof outside feature A's wall at (0.025, 36.000)" in by["B"].reasons[1]
    assert "35.00 m long and 264 mm wide at its end (4.23 m2)" in by["B"].reasons[1]
    fa, fb = ({f.fid: f for f in fs.footprints}[k] for k in "AB")
    assert fb.shell.tolist()[:2] == [[0.0, 36.0], [0.0, 0.914]]  # on A's wall (C on the grid)
    assert [0.0, 36.0] in fa.shell.tolist() and [0.0, 0.914] in fa.shell.tolist()
    wedge = shapely.Polygon([B[0], B[1], [0, 1 - 5 * 0.264 / 15.264], [0, 36]]).area  # B west of A's wall
    assert shapely.Polygon(B).area - shapely.Polygon(fb.shell).area == pytest.approx(wedge, rel=1e-3)
    bs, rep = stitched_on_flat(fs, 60.0, near=2.0)  # Boston's near_edge
    a, b = shapely.Polygon(fa.shell), shapely.Polygon(fb.shell)
    assert len(bs) == 1 and len(bs[0].polyhedra) == 1
    # the exact union of the two prisms, up to the rounding of B's crossing with A's south wall to the grid
    assert bs[0].volume == pytest.approx(a.area * 17.5 + b.difference(a).area * 3.5, abs=1e-3)
    assert rep["inconsistent_edges"] == 0 and rep["degenerate"] == 0 and rep["excluded"] == []
    assert rep["qt"]["min"] > 0.2 and rep["qt"]["below_0_1"] == 0
    assert min_terrain_angle(union(fs)) > 10.0


def test_a_sharp_tip_of_a_lower_roof_along_a_taller_parts_wall_is_raised():
    """Boston 11892/4312 (c00350) as drawn: L (14 m) shares a wall with T (17.5 m) and ends in a
    1.55 deg tip along it, 2.44 m long and 66 mm wide at its base (beyond snap_gap): 4 roof triangles
    below Qt 0.1 (min 0.033). The tip is given to T at T's top, from L's own two vertices to a point
    5 mm inside T; merged with T's roof it has no sharp corner."""
    T = [[16.892, 7.019], [16.876, 6.353], [23.719, 6.52], [23.624, 19.522], [16.865, 19.464], [16.857, 19.131]]
    L = [[10.383, 7.067], [16.892, 7.019], [16.857, 19.131], [16.798, 16.688], [10.371, 16.733]]
    fs = run({"L": (L, 14.0, 0.0), "T": (T, 17.5, 0.0)})
    by = {r.fid: r for r in fs.records}
    assert by["T"].status == REPAIRED and by["L"].status == REPAIRED
    assert [reason_code(x) for x in by["T"].reasons + by["L"].reasons] == [R_ROOF_TIP] * 2 and R_ROOF_TIP in REASONS
    assert "1.55 deg tip of its roof along feature T's wall at (16.857, 19.131)" in by["L"].reasons[0]
    assert "2.44 m long and 66 mm wide, raised to 17.5 m as a part of feature T" in by["L"].reasons[0]
    (fill,) = [f for f in fs.footprints if f.part == 1]
    assert fill.fid == "T" and fill.top == 17.5 and fill.base == 0.0
    assert [16.857, 19.131] in np.round(fill.shell, 6).tolist() and [16.798, 16.688] in np.round(fill.shell, 6).tolist()
    bs, rep = stitched_on_flat(fs, 60.0, near=2.0)  # Boston's near_edge
    t = shapely.union_all([shapely.Polygon(f.shell) for f in fs.footprints if f.fid == "T"])
    lo = shapely.Polygon(L)
    assert len(bs) == 1 and len(bs[0].polyhedra) == 1
    # the exact union, up to the rounding to the grid of the step's crossing with T's wall (0.5 mm)
    assert bs[0].volume == pytest.approx(t.area * 17.5 + lo.difference(t).area * 14.0, abs=5e-3)
    assert rep["inconsistent_edges"] == 0 and rep["degenerate"] == 0 and rep["excluded"] == []
    assert rep["qt"]["min"] > 0.2 and rep["qt"]["below_0_1"] == 0

@pytest.mark.slow
def test_capetown_whole_site_meets_the_quality_targets():
    """Cape Town Salt River (1,377 OSM buildings, real 25 m DEM): the 2.0 deg wedge between two row
    houses at (519.461, 1081.043) is filled, the two buildings 1.4 mm apart are snapped together, and
    the surface holds every building and meets issue 4's Qt targets."""
    from cityseam import pipeline
    from cityseam.ingest.dem import load_ground
    from cityseam.surface import build_surface
    from cityseam.union.cluster import cluster_footprints
    from cityseam.union.runner import unite

    base = os.path.join(ROOT, "samples", "capetown")
    cfg = config.load(os.path.join(base, "capetown.toml"))
    tol = pipeline.tolerances(cfg)
    fs = pipeline.stage_footprints(cfg, tol)
    wedges = [x for r in fs.records for x in r.reasons if reason_code(x) == R_WEDGE]
    assert len(wedges) == 1 and "(519.461, 1081.043)" in wedges[0] and "2.0 deg" in wedges[0]
    bs, urep = unite(cluster_footprints(fs.footprints, tol), "walk", tol,
                     {"bridge_width": 0.5 * cfg["terrain"]["near_edge"]})  # as the pipeline asks
    ext = pipeline.footprint_extent(fs)
    ext = (ext[0] - 100, ext[1] - 100, ext[2] + 100, ext[3] + 100)
    g = load_ground(cfg["terrain"], fs.frame, ext, tol)
    box = np.array([[ext[0], ext[1]], [ext[2], ext[1]], [ext[2], ext[3]], [ext[0], ext[3]]])
    S, rep = build_surface(bs, g, box, cfg["terrain"], cfg["footprints"], tol)
    assert rep["boundary_loops"] == 1 and rep["non_manifold_edges"] == 0 and rep["inconsistent_edges"] == 0
    assert rep["self_intersections"] == 0 and rep["degenerate"] == 0
    qt = rep["qt"]
    assert qt["mean"] >= 0.85 and qt["buildings"]["mean"] >= 0.80
    assert qt["min"] >= 0.1 and qt["below_0_1"] == 0, rep.get("poor_triangles")
    # and every building is in it: the pair 1.4 mm apart (c00040 was left out before) is snapped
    assert rep["excluded"] == [] and len(bs) == 723 - 1
    snapped = [r.fid for r in fs.records if any(reason_code(x) == "snapped to a neighbour" for x in r.reasons)]
    # one side moves: its corner goes 25 mm into the neighbour (half the snap distance), which also
    # closes the 4.4 mm slot next to the contact that a move of 3 grid steps left for a second round
    assert snapped == ["739905537"]
