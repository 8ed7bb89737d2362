"""The seamless surface: watertight with one boundary loop, oriented, no self-intersection, conforming seams.

Hand cases use Buildings made from prisms of disjoint footprints (a Building is then the prism and its
bottom outline the footprint ring at z = 0); OKC uses all 155 footprints on the constructed terrain.
"""
import os

import numpy as np
import pytest
from conftest import OKC_SHP, SAMPLES

from cityseam.core.geometry import edge_use, is_consistently_oriented, ring_area, signed_volume, triangle_quality
from cityseam.core.model import Building, Footprint
from cityseam.core.tolerances import Tolerances
from cityseam.ingest.dem import FlatGround
from cityseam.surface import build_surface, ground_references, patch_word
from cityseam.union.solids import prism, prism_volume

TOL = Tolerances()
TCFG = {"near_edge": 2.0, "max_edge": 50.0, "grading": 0.3}


def building(bid, shell, top, holes=(), base=0.0):
    fp = Footprint(fid=bid, building_id=bid, shell=np.array(shell, float),
                   holes=[np.array(h, float) for h in holes], base=base, top=top)
    outl = [np.c_[fp.shell, np.zeros(len(fp.shell))]] + [np.c_[h, np.zeros(len(h))] for h in fp.holes]
    return Building(bid=bid, members=[bid], polyhedra=[prism(fp)], volume=prism_volume(fp), area=0.0,
                    engine="hand", bottom_outlines=outl if base == 0 else []), fp


class Slope:
    """A 2 % slope falling to the east with a 3 m ridge along y = 20 (analytic, bilinear-free)."""

    report = {"resolution_m": 5.0}

    def sample(self, xy):
        xy = np.asarray(xy, float).reshape(-1, 2)
        return 50.0 - 0.02 * xy[:, 0] + 3.0 * np.exp(-((xy[:, 1] - 20.0) / 15.0) ** 2)


def hand_buildings():
    a, fa = building("a", [[0, 0], [20, 0], [20, 10], [0, 10]], 30.0)
    b, fb = building("b/2", [[40, 0], [80, 0], [80, 40], [40, 40]], 12.0,
                     holes=[[[50, 10], [50, 30], [70, 30], [70, 10]]])  # a courtyard
    c, fc = building("c", [[0, 30], [10, 30], [10.2, 40], [0, 40]], 5.0)  # a 0.2 m offset edge
    return [a, b, c], [fa, fb, fc]


BOX = np.array([[-100.0, -100.0], [200.0, -100.0], [200.0, 150.0], [-100.0, 150.0]])


def check_basic(S, rep):
    F = S.faces
    edges, counts = edge_use(F)
    assert rep["boundary_loops"] == 1
    assert rep["non_manifold_edges"] == 0 and np.all(counts <= 2)
    assert rep["inconsistent_edges"] == 0 and is_consistently_oriented(F)
    assert rep["self_intersections"] == 0
    assert rep["degenerate"] == 0
    assert triangle_quality(S.vertices, F).min() > 0.1
    # terrain normals point up
    t = F[S.patch == 0]
    n = np.cross(S.vertices[t[:, 1]] - S.vertices[t[:, 0]], S.vertices[t[:, 2]] - S.vertices[t[:, 0]])
    assert np.all(n[:, 2] > 0)
    return edges, counts


@pytest.fixture(scope="module")
def flat():
    bs, fps = hand_buildings()
    S, rep = build_surface(bs, FlatGround(0.0), BOX, TCFG, {"ground_reference": "min"}, TOL)
    return bs, fps, S, rep


def test_flat_watertight_one_boundary_loop_along_the_boundary(flat):
    bs, fps, S, rep = flat
    edges, counts = check_basic(S, rep)
    # the open edges are exactly the terrain's outer edge, and its corners are kept
    be = edges[counts == 1]
    p = S.vertices[np.unique(be)][:, :2]
    on_edge = (np.isclose(p[:, 0], -100) | np.isclose(p[:, 0], 200) |
               np.isclose(p[:, 1], -100) | np.isclose(p[:, 1], 150))
    assert on_edge.all()
    for corner in BOX:
        assert np.min(np.linalg.norm(p - corner, axis=1)) < 1e-9
    assert S.patch_names == ["terrain", "building_a", "building_b_2", "building_c"]
    assert rep["triangles"] == len(S.faces)


def test_flat_building_volume_equals_the_prisms(flat):
    bs, fps, S, rep = flat
    for i, fp in enumerate(fps, start=1):
        tri = S.faces[S.patch == i]
        # open at the bottom (the terrain closes it); with the ground at z = 0 the bottom adds no volume
        assert signed_volume(S.vertices, tri) == pytest.approx(prism_volume(fp), rel=1e-9)
    assert prism_volume(fps[1]) == pytest.approx((1600 - 400) * 12.0)


def test_every_bottom_loop_is_in_the_terrain_as_constraint_edges(flat):
    bs, fps, S, rep = flat
    V = S.vertices
    terrain_edges = {tuple(e) for e in edge_use(S.faces[S.patch == 0])[0].tolist()}
    for fp in fps:
        for ring in [fp.shell] + fp.holes:
            for i in range(len(ring)):
                a, b = ring[i], ring[(i + 1) % len(ring)]
                # the terrain vertices on segment a-b, in order, must be joined by terrain edges
                d = b - a
                rel = V[:, :2] - a
                t = rel @ d / (d @ d)
                off = np.abs(rel[:, 0] * d[1] - rel[:, 1] * d[0]) / np.linalg.norm(d)
                on = np.flatnonzero((off < 1e-6) & (t > -1e-9) & (t < 1 + 1e-9) & (np.abs(V[:, 2]) < 1e-9))
                on = on[np.argsort(t[on])]
                assert t[on[0]] == pytest.approx(0, abs=1e-9) and t[on[-1]] == pytest.approx(1, abs=1e-9)
                assert len(on) >= max(2, int(np.ceil(np.linalg.norm(d) / 2.0 * 0.7)))
                for u, v in zip(on[:-1], on[1:]):
                    assert (min(u, v), max(u, v)) in terrain_edges


class Tilted:  # z = x
    def sample(self, xy):
        return np.asarray(xy, float).reshape(-1, 2)[:, 0].copy()


def test_ground_references_of_many_footprints_by_hand():
    import shapely

    # squares [x0, x0 + 10] x [0, 10] on the ground z = x: min x0, max x0 + 10, centroid x0 + 5,
    # mean near x0 + 5 (the ring's first point is sampled twice); a footprint too thin for any
    # grid point still has its boundary samples. All at once = one at a time (no footprint's
    # samples counted for another), and flat ground gives its elevation whatever the mode
    geoms = [shapely.box(x0, 0, x0 + 10, 10) for x0 in (0.0, 30.0, -20.0)] + [shapely.box(50, 0, 50.01, 10)]
    want = {"min": [0, 30, -20, 50], "max": [10, 40, -10, 50.01], "centroid": [5, 35, -15, 50.005],
            "mean": [5, 35, -15, 50.005]}
    for how, w in want.items():
        z = ground_references(geoms, Tilted(), how, 1.0)
        assert np.allclose(z, w, atol=0.05 if how == "mean" else 1e-9), how
        assert np.array_equal(z, [ground_references([g], Tilted(), how, 1.0)[0] for g in geoms]), how
    for how in want:
        assert np.array_equal(ground_references(geoms, FlatGround(7.5), how, 1.0), np.full(4, 7.5))


@pytest.mark.parametrize("how", ["min", "mean", "max", "centroid"])
def test_slope_and_ridge_seam_follows_the_ground(how):
    bs, fps = hand_buildings()
    g = Slope()
    S, rep = build_surface(bs, g, BOX, TCFG, {"ground_reference": how}, TOL)
    check_basic(S, rep)
    V, F = S.vertices, S.faces
    tv = np.unique(F[S.patch == 0])
    bv = np.unique(F[S.patch > 0])
    seam = np.intersect1d(tv, bv)
    assert len(seam) > 100
    # seam vertices (shared by terrain and walls) sit exactly on the ground; so does every terrain vertex
    assert np.allclose(V[seam, 2], g.sample(V[seam, :2]), atol=1e-9)
    assert np.allclose(V[tv, 2], g.sample(V[tv, :2]), atol=1e-9)
    for i, fp in enumerate(fps, start=1):
        top = V[np.unique(F[S.patch == i]), 2].max()
        ring = np.asarray(fp.shell)
        s = np.linspace(0, 1, 201)[:, None]
        dense = np.concatenate([ring[k] * (1 - s) + ring[(k + 1) % len(ring)] * s for k in range(len(ring))])
        zs = g.sample(dense)
        ref = {"min": zs.min(), "max": zs.max(), "mean": None, "centroid": None}[how]
        if ref is not None and not rep["lifted"]:
            # the footprint's extreme ground lies on its boundary for this ground (monotone in x, ridge across)
            assert top == pytest.approx(ref + fp.top, abs=0.02)
        assert top > zs.max()  # walls never end below the ground


def test_floating_part_stays_closed_and_separate():
    a, fa = building("tower", [[0, 0], [20, 0], [20, 20], [0, 20]], 40.0)
    canopy_fp = Footprint(fid="canopy", building_id="canopy", shell=np.array([[30.0, 0], [50, 0], [50, 10], [30, 10]]),
                          holes=[], base=4.0, top=5.0)
    canopy = Building(bid="canopy", members=["canopy"], polyhedra=[prism(canopy_fp)], volume=200.0, area=0.0,
                      engine="hand", bottom_outlines=[])
    S, rep = build_surface([a, canopy], FlatGround(10.0), BOX, TCFG, {"ground_reference": "min"}, TOL)
    check_basic(S, rep)
    tri = S.faces[S.patch == 2]
    _, counts = edge_use(tri)
    assert np.all(counts == 2)  # closed on its own
    assert not np.intersect1d(np.unique(tri), np.unique(S.faces[S.patch != 2])).size
    assert signed_volume(S.vertices, tri) == pytest.approx(200.0, rel=1e-9)
    assert S.vertices[np.unique(tri), 2].min() == pytest.approx(14.0)


def test_low_building_on_a_steep_slope_is_lifted_not_buried():
    class Steep:
        report = {"resolution_m": 1.0}

        def sample(self, xy):
            return 0.2 * np.asarray(xy, float).reshape(-1, 2)[:, 0]

    b, fp = building("shed", [[0, 0], [20, 0], [20, 5], [0, 5]], 2.0)  # 4 m of drop under a 2 m shed
    S, rep = build_surface([b], Steep(), BOX, TCFG, {"ground_reference": "min"}, TOL)
    check_basic(S, rep)
    assert rep["lifted"] and rep["lifted"][0]["building"] == "shed"
    assert rep["lifted"][0]["lift_m"] == pytest.approx(4.0 - 2.0 + 0.5, abs=1e-6)


def test_touching_separate_buildings_are_left_out_and_reported():
    a, _ = building("big", [[0, 0], [20, 0], [20, 20], [0, 20]], 10.0)
    b, _ = building("small", [[20, 0], [30, 0], [30, 10], [20, 10]], 5.0)
    S, rep = build_surface([a, b], FlatGround(0.0), BOX, TCFG, {"ground_reference": "min"}, TOL)
    check_basic(S, rep)
    assert [e["building"] for e in rep["excluded"]] == ["small"]
    assert S.patch_names == ["terrain", "building_big"]


def test_round_boundary_keeps_its_vertices():
    ang = np.linspace(0, 2 * np.pi, 48, endpoint=False)
    ring = np.c_[40 + 150 * np.cos(ang), 20 + 150 * np.sin(ang)]
    bs, _ = hand_buildings()
    S, rep = build_surface(bs, Slope(), ring, TCFG, {"ground_reference": "min"}, TOL)
    edges, counts = check_basic(S, rep)
    p = S.vertices[np.unique(edges[counts == 1])][:, :2]
    for q in ring:
        assert np.min(np.linalg.norm(p - q, axis=1)) < 1e-9


def test_patch_word_is_an_openfoam_word():
    assert patch_word("osm 12/3-a") == "building_osm_12_3_a"


def okc_buildings():
    """All 155 OKC footprints as prisms (none of them touch: 155 clusters of one)."""
    import shapefile

    r = shapefile.Reader(OKC_SHP)
    origin = np.array([634173.26, 3925360.47])
    out = []
    for k, (shp, rec) in enumerate(zip(r.shapes(), r.records())):
        pts = np.array(shp.points, float)[:-1] - origin
        if ring_area(pts) < 0:
            pts = pts[::-1]
        out.append(building(f"okc{k}", np.round(pts, 3), float(rec[0]))[0])
    return out, origin


@pytest.mark.slow
def test_okc_on_the_constructed_terrain_meets_the_quality_targets():
    from osgeo import osr

    from cityseam.core.model import Frame
    from cityseam.ingest.dem import load_ground

    bs, origin = okc_buildings()
    assert len(bs) == 155
    s = osr.SpatialReference()
    s.ImportFromEPSG(26914)
    frame = Frame(s.ExportToWkt(), "NAD83 / UTM zone 14N", tuple(origin), 26914)
    ext = (-150.0, -150.0, 1094.0 + 150.0, 1139.6 + 150.0)
    g = load_ground({"dem": os.path.join(SAMPLES, "okc", "okc_terrain.asc"), "band": 1, "crs": ""}, frame, ext, TOL)
    box = np.array([[ext[0], ext[1]], [ext[2], ext[1]], [ext[2], ext[3]], [ext[0], ext[3]]])
    S, rep = build_surface(bs, g, box, TCFG, {"ground_reference": "min"}, TOL)
    check_basic(S, rep)
    qt = rep["qt"]
    assert qt["mean"] >= 0.85
    assert qt["buildings"]["mean"] >= 0.80
    assert qt["min"] >= 0.1
    assert qt["terrain"]["count"] + qt["walls"]["count"] + qt["roofs"]["count"] == len(S.faces)
    assert len(S.patch_names) == 156 and not rep["excluded"]


def test_broken_edges_are_located():
    """Three triangles on the edge (0,0,0)-(2,0,0) (a fin): one non-manifold edge at (1,0,0); two of
    them run it the same way, (0 -> 1): one inconsistent directed edge there too. A clean pair of
    triangles has none."""
    from cityseam.core.model import Surface
    from cityseam.surface.checks import broken_edges

    V = np.array([[0, 0, 0], [2, 0, 0], [1, 1, 0], [1, -1, 0], [1, 0, 1]], dtype=float)
    F = np.array([[0, 1, 2], [1, 0, 3], [0, 1, 4]])
    S = Surface(vertices=V, faces=F, patch=np.array([0, 0, 1]), patch_names=["terrain", "building_a"])
    out = broken_edges(S)
    assert [(e["kind"], e["triangles"], e["at_local_xyz"]) for e in out] == [
        ("non-manifold", 3, [1.0, 0.0, 0.0]), ("inconsistent", 2, [1.0, 0.0, 0.0])]
    assert out[0]["patches"] == ["building_a", "terrain"] and out[1]["patches"] == ["building_a", "terrain"]
    assert broken_edges(Surface(vertices=V, faces=F[:2], patch=np.array([0, 0]), patch_names=["terrain"])) == []


@pytest.mark.parametrize("engine", ["python", "native"])
def test_self_intersection_check_finds_a_crossing_and_ignores_clear_triangles(engine):
    from cityseam.surface.checks import self_intersections

    V = np.array([[0, 0, 0], [10, 0, 0], [10, 10, 0], [0, 10, 0],      # terrain: two triangles
                  [3, 6, -1], [4, 6, 3], [3, 7, 3],                     # a building triangle piercing one
                  [6, 2, 5], [7, 2, 5], [6, 3, 5]], dtype=float)        # one floating well above
    F = np.array([[0, 1, 2], [0, 2, 3], [4, 5, 6], [7, 8, 9]])
    assert self_intersections(V, F, np.array([0, 0, 1, 2]), 2.0, engine=engine) == 1
    V2 = V.copy()
    V2[4, 2] = 0.5  # lifted clear of the terrain
    assert self_intersections(V2, F, np.array([0, 0, 1, 2]), 2.0, engine=engine) == 0
    # two upright building triangles, A in the plane y = 2 and B in x = 3, crossing each other at
    # (3, 2, 0) and each pierced by the terrain's diagonal edge (at (2, 2, 0) and (3, 3, 0)), which
    # both terrain triangles share: 2 + 2 + 1 more pairs
    V3 = np.vstack([V, [[1, 2, -1], [4, 2, -1], [2.5, 2, 3]], [[3, 1, -1], [3, 4, -1], [3, 2.5, 5]]])
    F3 = np.vstack([F, [[10, 11, 12], [13, 14, 15]]])
    assert self_intersections(V3, F3, np.array([0, 0, 1, 2, 3, 4]), 2.0, engine=engine) == 6
    # the same two building triangles lifted 10 m clear of the terrain are not checked
    V4 = V3.copy()
    V4[10:, 2] += 10.0
    assert self_intersections(V4, F3, np.array([0, 0, 1, 2, 3, 4]), 2.0, engine=engine) == 1


@pytest.mark.slow
def test_capetown_window_on_the_real_dem():
    """Cape Town Salt River (OSM buildings, 25 m DEM), a 600 m x 600 m window, united with OCC."""
    import shapely

    from cityseam import config, pipeline
    from cityseam.ingest.dem import load_ground
    from cityseam.union.cluster import cluster_footprints
    from cityseam.union.runner import unite

    base = os.path.join(SAMPLES, "capetown")
    cfg = config.from_dict({"footprints": {"path": "saltriver_buildings_utm34s.gpkg", "layer": "buildings",
                                           "height_field": "building_height", "id_field": "osm_id",
                                           "clip": [265427.0, 6242498.0, 266027.0, 6243098.0]},
                            "terrain": {"dem": "dem_3318CDclip_utm34s_25m.tif"}}, source="capetown", base_dir=base)
    tol = pipeline.tolerances(cfg)
    fs = pipeline.stage_footprints(cfg, tol)
    bs, _ = unite(cluster_footprints(fs.footprints, tol), "occ", tol, {"non_manifold": "separate"})
    assert len(bs) > 50
    x0, y0, x1, y1 = pipeline.footprint_extent(fs)
    ext = (x0 - 60, y0 - 60, x1 + 60, y1 + 60)
    g = load_ground(cfg["terrain"], fs.frame, ext, tol)
    assert g.report["max"] - g.report["min"] > 10  # real relief
    box = np.array([[ext[0], ext[1]], [ext[2], ext[1]], [ext[2], ext[3]], [ext[0], ext[3]]])
    # cluster c00503 of the sample has a courtyard (feature 1055338209's) touching its outline at a point:
    # OCC, which does not bridge, kept its walls there as a vertical edge used by 4 walls (non-manifold),
    # which stops the surface stage; the footprint stage now bridges that courtyard, 1 m wide
    bridged = [x for r in fs.records for x in r.reasons if x.startswith("hole touching at a point bridged")]
    assert len(bridged) == 1 and "(157.148, 313.883)" in bridged[0]
    S, rep = build_surface(bs, g, box, cfg["terrain"], cfg["footprints"], tol)
    assert rep["boundary_loops"] == 1 and rep["non_manifold_edges"] == 0 and rep["inconsistent_edges"] == 0
    assert rep["pinched_vertices"] == 0
    assert rep["self_intersections"] == 0
    assert rep["qt"]["mean"] >= 0.85 and rep["qt"]["buildings"]["mean"] >= 0.80
    # triangles below 0.1 only where two buildings are a hair apart (the terrain strip between them)
    q = triangle_quality(S.vertices, S.faces)
    bad = np.flatnonzero(q < 0.1)
    if len(bad):
        assert rep["hairline_gaps"]
        polys = [shapely.Polygon(o[:, :2]) for b in bs for o in b.bottom_outlines if ring_area(o[:, :2]) > 0]
        tree = shapely.STRtree(polys)
        for t in bad:
            c = shapely.Point(S.vertices[S.faces[t]].mean(axis=0)[:2])
            assert len(tree.query(c, predicate="dwithin", distance=0.1)) >= 2


def test_a_slot_narrower_than_the_threshold_is_collapsed_and_the_surface_stays_closed():
    # a 20 x 10 block with a 4 mm wide, 5 m deep slot cut in from its north side
    shell = [[0, 0], [20, 0], [20, 10], [10.004, 10], [10.004, 5], [10, 5], [10, 10], [0, 10]]
    b, fp = building("slot", shell, 8.0)
    S, rep = build_surface([b], FlatGround(0.0), BOX, TCFG, {"ground_reference": "min"}, TOL)
    check_basic(S, rep)
    assert rep["seam"]["collapsed_short_edges"] >= 1 and not rep["excluded"]
    tri = S.faces[S.patch == 1]
    # the slot is gone: the volume is the full block to within the slot's 4 mm x 5 m x 8 m
    assert signed_volume(S.vertices, tri) == pytest.approx(20 * 10 * 8.0, abs=0.004 * 5 * 8 + 1e-6)
    assert triangle_quality(S.vertices, tri).min() > 0.1


def test_a_narrow_gap_between_two_buildings_gets_sizes_down_to_its_width():
    # two blocks 0.3 m apart along a 20 m wall, near_edge 8 m: without grading down to the gap the
    # terrain strip between them is meshed with slivers between the two seams (Qt < 0.05)
    a, _ = building("west", [[0, 0], [20, 0], [20, 20], [0, 20]], 10.0)
    b, _ = building("east", [[20.3, 0], [40, 0], [40, 20], [20.3, 20]], 10.0)
    cfg = {"near_edge": 8.0, "max_edge": 50.0, "grading": 0.3}
    S, rep = build_surface([a, b], FlatGround(0.0), BOX, cfg, {"ground_reference": "min"}, TOL)
    check_basic(S, rep)
    assert not rep["excluded"]
    strip = S.faces[S.patch == 0]
    c = S.vertices[strip].mean(axis=1)
    inside = (c[:, 0] > 20) & (c[:, 0] < 20.3) & (c[:, 1] > 0) & (c[:, 1] < 20)
    assert inside.sum() > 0.9 * 2 * 20 / 0.3  # boundary points about one gap width apart
    assert triangle_quality(S.vertices, strip[inside]).min() > 0.3
    assert rep["qt"]["min"] > 0.25


def test_a_hairline_gap_is_treated_as_touching_and_reported_with_its_place():
    a, _ = building("big", [[0, 0], [20, 0], [20, 20], [0, 20]], 10.0)
    b, _ = building("small", [[20.002, 0], [30, 0], [30, 10], [20.002, 10]], 5.0)  # 2 mm apart
    S, rep = build_surface([a, b], FlatGround(0.0), BOX, TCFG, {"ground_reference": "min"}, TOL)
    check_basic(S, rep)
    (gap,) = rep["hairline_gaps"]
    assert gap["buildings"] == ["big", "small"] and gap["gap_m"] == pytest.approx(0.002)
    assert gap["at_local_xy"] == pytest.approx([20.001, 5.0], abs=5.1)
    assert gap["at_local_xy"][0] == pytest.approx(20.001, abs=1e-6)
    assert "touching" in gap["treated_as"]
    assert [e["building"] for e in rep["excluded"]] == ["small"]
    assert S.patch_names == ["terrain", "building_big"]


def test_netgen_triangulator_still_available(flat):
    bs, fps, S_cdt, rep_cdt = flat
    cfg = dict(TCFG, triangulator="netgen")
    S, rep = build_surface(bs, FlatGround(0.0), BOX, cfg, {"ground_reference": "min"}, TOL)
    check_basic(S, rep)
    assert rep["triangulator"] == "netgen.geom2d" and rep_cdt["triangulator"].startswith("cityseam.native")
    for i, fp in enumerate(fps, start=1):
        assert signed_volume(S.vertices, S.faces[S.patch == i]) == pytest.approx(prism_volume(fp), rel=1e-9)
    with pytest.raises(Exception, match="triangulator"):
        build_surface(bs, FlatGround(0.0), BOX, dict(TCFG, triangulator="bogus"), {"ground_reference": "min"}, TOL)


def test_narrow_wall_panels_of_a_round_building_are_meshed_without_needles():
    # a round tower drawn with 0.15 m edges: 200 wall panels 0.15 m wide and 12 m tall; the
    # vertical edges must be divided at about the panel width (they share no vertex across a panel)
    ang = np.linspace(0, 2 * np.pi, 200, endpoint=False)
    r = 0.15 / (2 * np.sin(np.pi / 200))
    b, fp = building("round", np.round(np.c_[r * np.cos(ang), r * np.sin(ang)], 3), 12.0)
    S, rep = build_surface([b], FlatGround(0.0), BOX, TCFG, {"ground_reference": "min"}, TOL)
    check_basic(S, rep)
    tri = S.faces[S.patch == 1]
    assert signed_volume(S.vertices, tri) == pytest.approx(prism_volume(fp), rel=1e-9)
    assert rep["qt"]["walls"]["min"] > 0.3 and rep["qt"]["walls"]["mean"] > 0.8


def test_a_corner_poking_a_few_mm_into_a_wall_does_not_pinch_the_outline():
    """Boston: a part's corner 3 mm inside its neighbour's wall. The union's outline crosses that
    wall at two points 6 mm apart with building between them; the short-wall collapse used to
    merge them (they are closer than its 1 cm threshold) and pinched the outline into a vertical
    edge of four walls. Columns whose merge makes an edge of more than two faces now stay apart."""
    from test_wedges import run, stitched_on_flat

    a = [[0, 0], [20, 0], [20, 10], [0, 10]]
    b = [[10, 9.997], [15, 14.997], [10, 19.997], [5, 14.997]]  # 45 deg edges: crossings at x = 10 -+ 0.003
    fs = run({"A": (a, 10.0, 0.0), "B": (b, 14.0, 0.0)})
    bs, rep = stitched_on_flat(fs, 40.0)  # asserts one boundary loop, no non-manifold edge
    assert len(bs) == 1 and len(bs[0].polyhedra) == 1
    assert rep["inconsistent_edges"] == 0
    assert bs[0].volume == pytest.approx(200 * 10 + 50 * 14 - 0.003 ** 2 * 10, rel=1e-9)


def test_self_intersections_count_every_crossing_pair_of_a_random_soup():
    """The grid search finds exactly the crossing pairs a test of all pairs finds (no terrain:
    every triangle is checked), and the edge counts agree with a plain count."""
    from cityseam.surface.checks import crossing_pairs, edge_table, self_intersections
    from cityseam.surface.checks import edge_use as fast_edge_use

    rng = np.random.default_rng(7)
    V = rng.uniform(0, 20, size=(120, 3))
    F = np.array([rng.choice(120, 3, replace=False) for _ in range(150)])
    patch = rng.integers(1, 4, size=len(F))
    a, b = np.triu_indices(len(F), 1)
    a, b = a[patch[a] != patch[b]], b[patch[a] != patch[b]]
    expected = crossing_pairs(V, F, a, b, 1e-9)
    assert expected > 0
    for cell in (0.5, 3.0, 50.0):
        assert self_intersections(V, F, patch, cell, engine="python") == expected
        assert self_intersections(V, F, patch, cell, engine="native") == expected
    # with terrain: the compiled check skips the same building triangles the numpy one does
    patch0 = patch.copy()
    patch0[:40] = 0
    counts = {self_intersections(V, F, patch0, cell, engine=e) for cell in (0.5, 3.0) for e in ("python", "native")}
    assert len(counts) == 1 and counts.pop() > 0
    F = np.concatenate([F, [[0, 1, 2], [0, 1, 3], [1, 0, 4], [0, 1, 5]]])  # edge 0-1 in four more triangles
    e0, cnt0 = edge_use(F)
    d = np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]])
    _, dcnt = np.unique(d[:, 0] * 1000 + d[:, 1], return_counts=True)
    assert np.sum(cnt0 == 1) > 0 and np.sum(cnt0 > 2) > 0 and np.sum(dcnt > 1) > 0  # the soup has all three
    for engine in ("python", "native"):
        once, many, inconsistent = edge_table(F, engine=engine)
        assert np.array_equal(once, e0[cnt0 == 1]) and many == int(np.sum(cnt0 > 2))
        assert inconsistent == int(np.sum(dcnt > 1))
    assert all(np.array_equal(x, y) for x, y in zip(fast_edge_use(F), (e0, cnt0)))


def test_self_intersections_of_a_large_soup_are_the_same_on_one_or_two_threads_and_in_numpy():
    """20,000 small random triangles in 5 patches (about half a million grid entries, enough for the
    compiled check to sort its entries in two halves on two threads and merge them): the same count
    on 1 and 2 threads as in numpy, and some pairs do cross."""
    from cityseam import native
    from cityseam.surface.checks import self_intersections

    rng = np.random.default_rng(9)
    c = rng.uniform(0, 60, size=(20000, 1, 3))
    V = (c + rng.normal(scale=1.0, size=(20000, 3, 3))).reshape(-1, 3)
    F = np.arange(len(V)).reshape(-1, 3)
    patch = rng.integers(1, 6, size=len(F))
    counts = [native.self_intersections(V, F, patch, 0.5, 1e-9, threads=t) for t in (1, 2)]
    assert counts[0] == counts[1] == self_intersections(V, F, patch, 0.5, engine="python") > 0


def test_the_compiled_checks_split_in_parts_give_the_numpy_counts():
    """A 250 x 250 grid of terrain (patch 0, 124,500 triangles) under 20,000 small random building
    triangles (patches 1-5) near the ground: enough for the compiled checks to work in parts on
    threads (the near-terrain filter and its float boxes, the edge table's vertex ranges). The
    self-intersection count and the edge table are the same on 1, 2 and 3 threads as in numpy."""
    from cityseam import native
    from cityseam.surface.checks import edge_table, self_intersections

    if not native.available():
        pytest.skip("the compiled library is not built")
    rng = np.random.default_rng(11)
    n = 250
    x, y = np.meshgrid(np.arange(n + 1, dtype=float), np.arange(n + 1, dtype=float))
    Vt = np.c_[x.ravel(), y.ravel(), rng.uniform(-0.05, 0.05, (n + 1) ** 2)]
    i = (np.arange(n)[:, None] * (n + 1) + np.arange(n)[None, :]).ravel()
    Ft = np.concatenate([np.c_[i, i + 1, i + n + 2], np.c_[i, i + n + 2, i + n + 1]])
    c = np.c_[rng.uniform(0, n, (20000, 2)), rng.uniform(-0.3, 1.0, 20000)][:, None, :]
    Vb = (c + rng.normal(scale=0.6, size=(20000, 3, 3))).reshape(-1, 3)
    V = np.concatenate([Vt, Vb])
    F = np.concatenate([Ft, len(Vt) + np.arange(len(Vb)).reshape(-1, 3)])
    patch = np.concatenate([np.zeros(len(Ft), dtype=np.int64), rng.integers(1, 6, size=20000)])
    counts = [native.self_intersections(V, F, patch, 1.0, 1e-9, threads=t) for t in (1, 2, 3)]
    assert counts[0] == counts[1] == counts[2] == self_intersections(V, F, patch, 1.0, engine="python") > 1000
    once, many, inconsistent = edge_table(F, engine="python")
    assert len(once) == 4 * n + 3 * 20000 and many == 0 and inconsistent == 0
    for t in (1, 2, 3):
        o, _, m, inc = native.edge_table(F, len(V), threads=t)
        assert np.array_equal(o, once) and (m, inc) == (many, inconsistent)


def test_a_wall_panel_between_the_collapse_and_the_seam_gap_thresholds_is_meshed_without_needles():
    """A 10 m block with a 30 mm step in its north wall: the step is a wall panel 30 mm wide and 10 m
    high, wider than the short-edge collapse (20 mm at near_edge 2) and narrower than the seams' gap
    floor (40 mm). Its vertical edges used to be divided by the size field of the wall (~1 m pieces):
    needles of Qt 0.03 (Boston: 25 mm panels where a snapped corner's walls cross its neighbour's).
    Narrow faces now grade down to their width from the collapse threshold up."""
    shell = [[0, 0], [20, 0], [20, 10], [10, 10], [10, 10.03], [0, 10.03]]
    b, fp = building("step", shell, 10.0)
    S, rep = build_surface([b], FlatGround(0.0), BOX, TCFG, {"ground_reference": "min"}, TOL)
    check_basic(S, rep)  # watertight, oriented, no crossings, no degenerate triangle, Qt > 0.1
    assert rep["seam"]["collapsed_short_edges"] == 0 and not rep["excluded"]
    tri = S.faces[S.patch == 1]
    assert signed_volume(S.vertices, tri) == pytest.approx(prism_volume(fp), rel=1e-9)
    assert rep["qt"]["walls"]["min"] > 0.3


def test_a_tall_tower_s_narrow_panels_and_small_roof_are_sized_by_their_widths_not_their_height(monkeypatch):
    """A 120 m tower whose footprint has a 2.5 m wide, 4 m deep bay: the bay's walls are panels
    2.5-4 m wide (wider than near_edge, so no narrow-gap term) and its roof edges are 2.5-12 m long.
    Graded from the ground, the size at 60-120 m is 20-38 m: the bay's vertical edges were divided
    every ~20 m, needles of Qt ~0.1 (Boston: a 2.43 m panel of a 161 m tower, Qt 0.098). Wide
    features bound the size to 2 x their width where it would exceed that, and nowhere else."""
    shell = [[0, 0], [12, 0], [12, 8], [7.25, 8], [7.25, 12], [4.75, 12], [4.75, 8], [0, 8]]
    b, fp = building("tower", shell, 120.0)
    S, rep = build_surface([b], FlatGround(0.0), BOX, TCFG, {"ground_reference": "min"}, TOL)
    check_basic(S, rep)
    tri = S.faces[S.patch == 1]
    assert signed_volume(S.vertices, tri) == pytest.approx(prism_volume(fp), rel=1e-9)
    assert rep["qt"]["walls"]["min"] > 0.5 and rep["qt"]["roofs"]["min"] > 0.5
    # the bay's 2.5 m front wall (y = 12) at every height: no edge much longer than 2 x 2.5 m
    V = S.vertices
    front = tri[np.all(np.abs(V[tri][:, :, 1] - 12.0) < 1e-9, axis=1)]
    assert len(front)
    e = np.linalg.norm(V[front] - V[np.roll(front, 1, axis=1)], axis=2)
    assert e.max() < 2 * 2.0 * 2.5
    # a low building of the same footprint gets no such term: the same triangles as without them
    low, _ = building("low", shell, 6.0)
    S2, rep2 = build_surface([low], FlatGround(0.0), BOX, TCFG, {"ground_reference": "min"}, TOL)
    monkeypatch.setattr("cityseam.surface.sizing.WIDE_SPACING", 1e9)  # wmax <= near_edge: no wide terms at all
    S3, _ = build_surface([low], FlatGround(0.0), BOX, TCFG, {"ground_reference": "min"}, TOL)
    assert np.array_equal(S2.vertices, S3.vertices) and np.array_equal(S2.faces, S3.faces)


def test_the_compiled_orientation_turns_the_triangles_numpy_turns():
    """orient: terrain triangles end up facing up, face triangles along their face's normal, and the
    compiled pass turns exactly the triangles the numpy one turns (random triangles, both ways)."""
    from cityseam.surface.assembling import orient
    from cityseam.surface.meshing import Domain

    rng = np.random.default_rng(11)
    V = rng.uniform(-50, 50, size=(400, 3))
    normals = rng.normal(size=(6, 3))
    domains = [Domain(kind="terrain", patch=0, loops=[])] + [
        Domain(kind="face", patch=k, loops=[], normal=n / np.linalg.norm(n)) for k, n in enumerate(normals, 1)]
    counts = [300] + [100] * 6
    F = np.array([rng.choice(400, 3, replace=False) for _ in range(sum(counts))])
    out = {engine: orient(V, F, domains, counts, engine=engine) for engine in ("python", "native")}
    assert np.array_equal(out["python"], out["native"])
    G = out["native"]
    assert not np.array_equal(G, F) and np.array_equal(np.sort(G, axis=1), np.sort(F, axis=1))
    p0, p1, p2 = V[G[:, 0]], V[G[:, 1]], V[G[:, 2]]
    n = np.cross(p1 - p0, p2 - p0)
    want = np.repeat([[0, 0, 1]] + [d.normal for d in domains[1:]], counts, axis=0)
    assert np.all(np.einsum("ij,ij->i", n, want) >= 0)


def test_lift_puts_face_points_on_their_planes_and_terrain_points_on_the_ground_the_same_compiled_or_not():
    """lift: a face point (a, b) becomes origin + a u + b v (hand case: the face x = 5 with u = y,
    v = z takes (2, 3) to (5, 2, 3)); a terrain point gets the ground's height. Random faces: the
    compiled and numpy engines give the same bits."""
    from cityseam.surface.assembling import lift
    from cityseam.surface.meshing import Domain

    ground = FlatGround(1.5)
    wall = Domain(kind="face", patch=1, loops=[], origin=np.array([5.0, 0, 0]), u=np.array([0.0, 1, 0]),
                   v=np.array([0.0, 0, 1]))
    domains = [Domain(kind="terrain", patch=0, loops=[]), wall]
    for engine in ("python", "native"):
        out = lift(domains, np.array([1, 0]), np.array([[2.0, 3.0], [7.0, 8.0]]), ground, engine=engine)
        assert out.tolist() == [[5.0, 2.0, 3.0], [7.0, 8.0, 1.5]]
    rng = np.random.default_rng(3)
    domains = [Domain(kind="terrain", patch=0, loops=[])] + [
        Domain(kind="face", patch=k, loops=[], origin=rng.normal(size=3) * 100, u=rng.normal(size=3),
                v=rng.normal(size=3)) for k in range(1, 30)]
    d = rng.integers(0, 30, size=5000)
    uv = rng.normal(size=(5000, 2)) * 40
    a, b = (lift(domains, d, uv, ground, engine=e) for e in ("python", "native"))
    assert np.array_equal(a, b) and np.all(a[d == 0, 2] == 1.5)


def test_global_faces_maps_local_indices_and_encoded_curve_points():
    """native.global_faces (the compiled step of assemble): domain 0 has points with global ids
    [10, 11, 12] and one triangle (0, 1, 2); domain 1 has [20, 21] and a triangle (1, 0, -8), whose
    -8 is the inserted curve point 7: F = [[10, 11, 12], [21, 20, 7]]. An index past its domain's
    points is an error. Random domains: the numpy expression gives the same array."""
    from cityseam import native

    F = native.global_faces(np.array([[0, 1, 2], [1, 0, -8]]), [1, 1], [3, 2], np.array([10, 11, 12, 20, 21]))
    assert F.tolist() == [[10, 11, 12], [21, 20, 7]]
    with pytest.raises(ValueError):
        native.global_faces(np.array([[0, 1, 2], [1, 2, 0]]), [1, 1], [3, 2], np.array([10, 11, 12, 20, 21]))
    rng = np.random.default_rng(2)
    n_pts = rng.integers(3, 40, size=4000)  # ~120k rows: 3 threads split them mid-domain
    counts = rng.integers(0, 60, size=4000)
    tri = np.concatenate([rng.integers(-50, k, size=(c, 3)) for k, c in zip(n_pts, counts)])
    gid = rng.integers(0, 10**6, size=int(n_pts.sum()))
    first = np.repeat(np.cumsum(n_pts) - n_pts, counts)[:, None]
    want = np.where(tri >= 0, gid[np.clip(tri, 0, None) + first], -tri - 1)
    for threads in (1, 2, 3):
        assert np.array_equal(native.global_faces(tri, counts, n_pts, gid, threads=threads), want)


def test_lacking_curve_points_skips_only_exact_meshes_of_unchanged_curves():
    """lacking_curve_points with the changed curves gives the full check's answer: two domains share
    curve 0, which got a point (id 9) after both were meshed; the one whose mesh holds it lacks
    nothing, the other lacks it; an exact mesh of an unchanged curve lacks nothing; a mesh that is
    not exact (matched by position) is checked even when its curves did not change."""
    from cityseam.surface.assembling import lacking_curve_points
    from cityseam.surface.curves import Curves
    from cityseam.surface.meshing import Domain

    curves = Curves([0, 1, 2], [1, 2, 3], [False] * 3)
    curves[0].t, curves[0].ids = np.array([0.5]), np.array([9])
    curves[2].t, curves[2].ids = np.array([0.5]), np.array([8])
    doms = []
    for loops, gid, exact in (([[(0, 1)]], [0, 1, 9], True), ([[(0, 0)]], [0, 1], True),
                              ([[(1, 1)]], [1, 2], True), ([[(2, 1)]], [2, 3], False)):
        dom = Domain(kind="face", patch=1, loops=loops, exact=exact)
        dom.result = (np.zeros((len(gid), 2)), np.zeros((0, 3), dtype=np.int64), np.array(gid))
        doms.append(dom)
    want = [False, True, False, True]
    assert lacking_curve_points(doms, curves, 10).tolist() == want
    assert lacking_curve_points(doms, curves, 10, changed={0}).tolist() == want


def test_terrain_fit_measures_the_ground_between_the_vertices_the_same_compiled_or_not():
    """One terrain triangle (1,1)-(4,1)-(1,4) on a flat grid with one 1 m cell at (2,2): its plane is
    z = 0, the ground is 1 at its centroid (2,2), 0.25 at the midpoint (2.5,2.5) and 0 at the other
    two midpoints: max 1, mean 0.3125. A random terrain on a random grid: both engines agree."""
    from cityseam.core.model import Surface
    from cityseam.ingest.dem import Ground
    from cityseam.surface.checks import terrain_fit

    z = np.zeros((5, 5))
    z[2, 2] = 1.0
    ground = Ground(z=z, x0=0.0, y0=0.0, dx=1.0, dy=1.0)
    tri = Surface(vertices=np.array([[1.0, 1, 0], [4, 1, 0], [1, 4, 0], [9, 9, 9]]),
                  faces=np.array([[0, 1, 2], [0, 1, 3]]), patch=np.array([0, 1]), patch_names=["terrain", "b"])
    for engine in ("python", "native"):
        assert terrain_fit(tri, ground, engine=engine) == {"max_dev_m": 1.0, "mean_dev_m": 0.3125}
    rng = np.random.default_rng(5)
    ground = Ground(z=rng.normal(size=(40, 50)) * 3, x0=-2.0, y0=1.0, dx=2.5, dy=2.0)
    V = np.c_[rng.uniform(-10, 130, size=(300, 2)), rng.normal(size=300)]
    S = Surface(vertices=V, faces=rng.integers(0, 300, size=(4000, 3)), patch=rng.integers(0, 2, size=4000),
                patch_names=["terrain", "b"])
    assert terrain_fit(S, ground, engine="python") == terrain_fit(S, ground, engine="native")
    # flat ground at 7 m: the triangle (7, 7, 10 m corners) deviates by 1 m at its centroid, by
    # 1.5 m at the two midpoints next to the 10 m corner and 0 at the third: max 1.5, mean 1
    tri.vertices[:, 2] = [7.0, 7.0, 10.0, 0.0]
    for engine in ("python", "native"):
        assert terrain_fit(tri, FlatGround(7.0), engine=engine) == {"max_dev_m": 1.5, "mean_dev_m": 1.0}
    assert terrain_fit(S, FlatGround(0.25), engine="python") == terrain_fit(S, FlatGround(0.25), engine="native")


def test_the_assembly_is_told_every_curve_any_meshing_round_gave_points(monkeypatch):
    """The curves that got points in every meshing round reach assemble (its T-junction pass skips
    the exact domains none of whose curves changed). The rounds are driven by hand: each harvest
    also reports a curve of the first wall (so that wall is re-meshed, up to the third round) and a
    made-up curve index of its own, and every face counts as missing points."""
    from cityseam.surface import build

    harvest, assemble, rounds, seen = build.harvest, build.assemble, [], {}

    def fake_harvest(domains, *args, **kw):
        out = dict(harvest(domains, *args, **kw))
        rounds.append(len(rounds))
        wall = next(d for d in domains if d.kind == "face")
        out.setdefault(wall.loops[0][0][0], 0)
        out[10_000 + len(rounds)] = 1  # no curve has that index: only the bookkeeping sees it
        return out

    def record(domains, curves, X, ground, stats, changed=None, *rest):
        seen["changed"] = set(changed)
        return assemble(domains, curves, X, ground, stats, {c for c in changed if c < len(curves)}, *rest)

    monkeypatch.setattr(build, "harvest", fake_harvest)
    monkeypatch.setattr(build, "misses", lambda dom, curves: True)
    monkeypatch.setattr(build, "assemble", record)
    a, _ = building("a", [[0, 0], [20, 0], [20, 10], [0, 10]], 10.0)
    S, rep = build_surface([a], FlatGround(0.0), BOX, TCFG, {"ground_reference": "min"}, TOL)
    assert rounds == [0, 1, 2]
    assert {10_001, 10_002, 10_003} <= seen["changed"]
    assert rep["boundary_loops"] == 1 and rep["non_manifold_edges"] == 0


class _Cones:
    """A size field by hand: h(p) = min(hmax, min_i(w_i + grading |p - p_i|)), what SizeField is."""

    def __init__(self, pts, w, grading=0.3, hmax=1e9):
        self.p, self.w = np.asarray(pts, float).reshape(-1, 3), np.asarray(w, float)
        self.grading, self.hmax, self.hfloor, self.near = grading, hmax, float(self.w.min()), 2.0

    def __call__(self, q):
        d = np.linalg.norm(np.asarray(q, float)[:, None, :] - self.p[None], axis=2)
        return np.minimum(self.hmax, (self.w + self.grading * d).min(axis=1))


def _discretised(size, X):
    from cityseam.surface.curves import Curves, Points, discretise
    P = Points()
    P.add(X)
    curves = Curves([0], [1], [False])
    h_end, h_new = discretise(curves, X, P, FlatGround(0.0), size)
    assert np.array_equal(h_end, size(X)) and len(h_new) == len(curves[0].ids)
    return curves[0], P.array(), h_new


def test_a_curve_along_a_linear_size_gets_the_exact_integral_of_its_pieces():
    """Along a 100 m curve from the field's only weighted point (w = 1, grading 0.3), h(s) = 1 + 0.3 s:
    the pieces number round(ln(31) / 0.3) = round(11.45) = 11, and the i-th point is where the
    integral of 1/h reaches i/11 of it: s_i = (31^(i/11) - 1) / 0.3."""
    from cityseam.surface.curves import curve_samples
    X = np.array([[0.0, 0, 0], [100.0, 0, 0]])
    size = _Cones([[0, 0, 0]], [1.0])
    curve, pts, h_new = _discretised(size, X)
    assert len(curve.ids) == 10
    expect = (31.0 ** (np.arange(1, 11) / 11) - 1) / 0.3
    assert np.allclose(pts[curve.ids, 0], expect, rtol=1e-9, atol=1e-9)
    assert np.allclose(pts[curve.ids, 1:], 0.0)
    assert np.allclose(h_new, 1 + 0.3 * expect, rtol=1e-9)  # the new points' sizes come along
    # the samples: far fewer than one per metre, each interval within `fine` x h at its smaller end
    for fine in (1.0, 2.0):
        s, h, off, cid = curve_samples(np.array([100.0]), np.array([1.0]), np.array([31.0]), X[:1], X[1:], size,
                                        fine=fine)
        assert s[0] == 0 and s[-1] == 1 and np.all(np.diff(s) > 0) and off.tolist() == [0, len(s)]
        assert np.allclose(h, 1 + 30 * s)
        assert np.all(100 * np.diff(s) <= fine * np.minimum(h[:-1], h[1:]))
        assert len(s) < 30


def test_a_size_dip_between_coarse_curve_ends_is_sampled_and_counted():
    """hmax 10 at both ends of a 100 m curve, but a weighted point 5 m off its middle (w = 0.5) makes h
    dip to 2 there: the samples must find the dip (every interval within `fine` (2) x the true
    minimum of h on it, from a dense evaluation) and the pieces match the integral of 1/h (dense
    trapezoids)."""
    from cityseam.surface.curves import curve_samples
    X = np.array([[0.0, 0, 0], [100.0, 0, 0]])
    size = _Cones([[50, 5, 0]], [0.5], hmax=10.0)
    s, h, off, cid = curve_samples(np.array([100.0]), np.array([10.0]), np.array([10.0]), X[:1], X[1:], size)
    dense = np.linspace(0, 1, 200001)
    hd = size(np.c_[100 * dense, np.zeros((len(dense), 2))])
    lo = np.minimum.reduceat(hd, np.searchsorted(dense, s[:-1]))  # the true minimum on each interval
    assert np.all(100 * np.diff(s) <= 2.0 * lo * (1 + 1e-9))
    assert h.min() == pytest.approx(2.0, abs=0.05)
    curve, pts, h_new = _discretised(size, X)
    assert np.allclose(h_new, size(pts[curve.ids]), rtol=0.1)  # linear between samples: near h
    exact = np.trapz(100 / hd, dense)
    assert len(curve.ids) + 1 == round(exact)
    # consecutive points about h apart near the dip: 2 m, and up to 10 m at the ends
    gaps = np.diff(np.r_[0, np.sort(pts[curve.ids, 0]), 100])
    assert gaps.min() == pytest.approx(2.0, rel=0.1) and gaps.max() <= 10.0 * 1.05


def test_flat_ground_lifts_only_low_parts_and_gives_what_the_sampled_ground_gives():
    """On flat ground only a building with a vertex off the ground lower than the clearance (0.5 m
    here: max(0.25 near_edge, 10 min_edge)) is lifted: a 0.3 m high box by 0.2 m, a canopy 0.2 m up
    by 0.3 m, a 10 m block not at all. The shortcut gives the bits of the general sampling."""
    from cityseam.surface.placing import needed_lifts, prepare

    class Level:  # flat, but not a FlatGround: the general path
        report = {"resolution_m": 5.0}

        def sample(self, xy):
            return np.zeros(len(np.asarray(xy, float).reshape(-1, 2)))

    blds = [building("box", [[0, 0], [10, 0], [10, 10], [0, 10]], 0.3)[0],
            building("canopy", [[20, 0], [30, 0], [30, 10], [20, 10]], 3.0, base=0.2)[0],
            building("block", [[40, 0], [50, 0], [50, 10], [40, 10]], 10.0)[0]]
    per = [p[0] for p in prepare(blds, TOL)]
    z0 = [0.0, 0.0, 0.0]
    fast = needed_lifts(per, z0, FlatGround(0.0), 5.0, 0.5, TOL)
    slow = needed_lifts(per, z0, Level(), 5.0, 0.5, TOL)
    assert np.array_equal(fast, slow)
    assert fast == pytest.approx([0.2, 0.3, 0.0], abs=1e-12)


def test_the_curve_tables_give_what_the_curves_hold_before_and_after_points_are_set():
    """Curves: three curves, two given points by set_points (ids from 10 up, consecutive): the
    tables and the lazily made Curve objects agree; a curve whose points are then set (as
    harvest sets them), or one never given any, is read from its own arrays (dirty)."""
    from cityseam.surface.curves import Curves, curve_ends, inner_ids

    cs = Curves([0, 1, 2], [1, 2, 0], [True, False, False])
    cs.set_points(np.array([0, 2]), np.array([2, 1]), np.array([0.25, 0.5, 0.75]), 10)
    n, ids = inner_ids(cs, np.arange(3))
    assert n.tolist() == [2, 0, 1] and ids.tolist() == [10, 11, 12]
    assert [a.tolist() for a in curve_ends(cs, [2, 0])] == [[2, 0], [0, 1]]
    assert cs[0] is cs[0] and cs[0].on_ground is True and cs[1].on_ground is False
    assert cs[0].ids.tolist() == [10, 11] and cs[0].t.tolist() == [0.25, 0.5] and cs.dirty[0]
    assert cs[2].t.tolist() == [0.75] and cs[2].ids.tolist() == [12]
    cs[2].t, cs[2].ids = np.array([0.5, 0.75]), np.array([40, 12])
    cs[1].ids, cs[1].t = np.array([7]), np.array([0.5])
    n, ids = inner_ids(cs, np.array([2, 1, 0]))
    assert n.tolist() == [2, 1, 2] and ids.tolist() == [40, 12, 7, 10, 11]
    with pytest.raises(IndexError):
        cs[3]


def test_the_compiled_projection_gives_numpys_plane_coordinates():
    """project: a wall with origin (1, 2, 3), u = x, v = z takes (4, 5, 9) to (3, 6); the terrain
    keeps x, y; on random faces the compiled pass and numpy's agree (to rounding: BLAS' dot may
    fuse its multiply-adds on another CPU)."""
    from cityseam.core.geometry import plane_bases
    from cityseam.surface.meshing import Domain, project

    X = np.array([[4.0, 5.0, 9.0], [7.0, -1.0, 2.0]])
    doms = [Domain(kind="terrain", patch=0, loops=[]),
            Domain(kind="face", patch=1, loops=[], origin=np.array([1.0, 2.0, 3.0]), u=np.array([1.0, 0, 0]),
                    v=np.array([0, 0, 1.0]))]
    for engine in ("python", "native"):
        out = project(doms, np.array([1, 0, 1]), np.array([0, 1, 3]), X, engine=engine)
        assert out.tolist() == [[7.0, -1.0], [3.0, 6.0], [6.0, -1.0]]
    rng = np.random.default_rng(4)
    n = rng.normal(size=(300, 3))
    us, vs = plane_bases(n / np.linalg.norm(n, axis=1)[:, None])
    doms = [Domain(kind="terrain", patch=0, loops=[])] + [
        Domain(kind="face", patch=1, loops=[], origin=o, u=u, v=v)
        for o, u, v in zip(rng.uniform(-900, 900, size=(300, 3)), us, vs)]
    X = rng.uniform(-1000, 1000, size=(5000, 3))
    pt_off = np.concatenate([[0], np.cumsum(rng.integers(3, 30, size=len(doms)))])
    gids = rng.integers(0, len(X), size=int(pt_off[-1]))
    a, b = (project(doms, gids, pt_off, X, engine=e) for e in ("python", "native"))
    assert np.allclose(a, b, rtol=0, atol=1e-9) and np.array_equal(a[:pt_off[1]], X[gids[:pt_off[1]], :2])


def test_first_ids_numbers_each_domains_points_by_first_appearance():
    """native.first_ids: domain 0 = [5, 3, 5, 7] -> local [0, 1, 0, 2], ids [5, 3, 7]; an empty domain;
    domain 2 = [3, 3] -> [0, 0], ids [3]; on random domains it matches numpy's unique-based numbering."""
    from cityseam import native

    local, ids, off = native.first_ids(np.array([5, 3, 5, 7, 3, 3]), np.array([0, 4, 4, 6]), 8)
    assert local.tolist() == [0, 1, 0, 2, 0, 0] and ids.tolist() == [5, 3, 7, 3] and off.tolist() == [0, 3, 3, 4]
    with pytest.raises(ValueError):
        native.first_ids(np.array([8]), np.array([0, 1]), 8)
    rng = np.random.default_rng(8)
    sizes = rng.integers(0, 40, size=3000)
    g = rng.integers(0, 500, size=int(sizes.sum()))
    g_off = np.concatenate([[0], np.cumsum(sizes)])
    local, ids, off = native.first_ids(g, g_off, 500)
    for d in range(0, 3000, 97):
        part = g[g_off[d]:g_off[d + 1]]
        _, first = np.unique(part, return_index=True)
        want = part[np.sort(first)]
        assert ids[off[d]:off[d + 1]].tolist() == want.tolist()
        assert np.array_equal(want[local[g_off[d]:g_off[d + 1]]], part)
