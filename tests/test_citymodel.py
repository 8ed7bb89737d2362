"""3D city models in: CityJSON read, solids checked and repaired, united by the general walk, stitched.

Hand cases are tiny CityJSON documents written here; the Den Haag case is a clipped part of the
CityJSON 0.8 tile in tests/data/denhaag/ (PROVENANCE.md there).
"""
from __future__ import annotations

import json
import os

import numpy as np
import pytest

from cityseam.core.geometry import triangle_areas
from cityseam.core.model import REPAIRED, USED
from cityseam.core.tolerances import Tolerances
from cityseam.models import FELL_BACK, load_model, unite_model

TOL = Tolerances.from_precision(0.001)
DENHAAG = os.path.join(os.path.dirname(__file__), "data", "denhaag", "denhaag_clip.city.json")


def gable(x0=0.0, y0=0.0, L=10.0, W=6.0, eaves=5.0, ridge=8.0, split_gable=False):
    """(vertices, surfaces, semantics) of a gable house: L along x, W along y, ridge along x."""
    V = [[x0, y0, 0], [x0 + L, y0, 0], [x0 + L, y0 + W, 0], [x0, y0 + W, 0],
         [x0, y0, eaves], [x0 + L, y0, eaves], [x0 + L, y0 + W, eaves], [x0, y0 + W, eaves],
         [x0, y0 + W / 2, ridge], [x0 + L, y0 + W / 2, ridge]]
    S = [[[0, 3, 2, 1]],  # ground
         [[0, 1, 5, 4]], [[2, 3, 7, 6]],  # long walls
         [[4, 5, 9, 8]], [[6, 7, 8, 9]]]  # roof slopes
    sem = [2, 0, 0, 1, 1]
    if split_gable:  # gable walls as a rectangle and a triangle each
        S += [[[1, 2, 6, 5]], [[5, 6, 9]], [[3, 0, 4, 7]], [[7, 4, 8]]]
        sem += [0, 0, 0, 0]
    else:
        S += [[[1, 2, 6, 9, 5]], [[3, 0, 4, 8, 7]]]
        sem += [0, 0]
    return V, S, sem


def box(x0, y0, z0, x1, y1, z1):
    V = [[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0], [x0, y0, z1], [x1, y0, z1], [x1, y1, z1],
         [x0, y1, z1]]
    S = [[[0, 3, 2, 1]], [[4, 5, 6, 7]], [[0, 1, 5, 4]], [[1, 2, 6, 5]], [[2, 3, 7, 6]], [[3, 0, 4, 7]]]
    return V, S, [2, 1, 0, 0, 0, 0]


def cityjson(tmp_path, buildings: dict, name="m.city.json", version="2.0"):
    """A CityJSON file of {building id: [parts as (V, S, sem)]} (the first part the building's own)."""
    verts, objects = [], {}
    names = [{"type": "WallSurface"}, {"type": "RoofSurface"}, {"type": "GroundSurface"}]
    for bid, parts in buildings.items():
        children = []
        for k, (V, S, sem) in enumerate(parts):
            off = len(verts)
            verts += [[round(c * 1000) for c in v] for v in V]
            geom = {"type": "Solid", "lod": "2.2", "boundaries": [[[[i + off for i in r] for r in s] for s in S]],
                    "semantics": {"surfaces": names, "values": [sem]}}
            if k == 0 and len(parts) == 1:
                objects[bid] = {"type": "Building", "geometry": [geom]}
            else:
                pid = f"{bid}-p{k}"
                children.append(pid)
                objects[pid] = {"type": "BuildingPart", "parents": [bid], "geometry": [geom]}
        if children:
            objects[bid] = {"type": "Building", "children": children}
    doc = {"type": "CityJSON", "version": version, "metadata": {"referenceSystem":
                                                                "https://www.opengis.net/def/crs/EPSG/0/7415"},
           "transform": {"scale": [0.001, 0.001, 0.001], "translate": [80000.0, 450000.0, 1.0]},
           "CityObjects": objects, "vertices": verts}
    p = tmp_path / name
    p.write_text(json.dumps(doc))
    return str(p)


def load(path):
    return load_model({"path": path, "lod": "", "crs": ""}, {"crs": ""}, TOL)


def unite(ms):
    return unite_model(ms, TOL, {"non_manifold": "bridge", "bridge_width": 1.0})


def sloped_area(polys) -> float:
    """Area (m^2) of the faces that are neither vertical nor horizontal."""
    total = 0.0
    for p in polys:
        T = p.triangles()
        V = p.vertices
        n = np.cross(V[T[:, 1]] - V[T[:, 0]], V[T[:, 2]] - V[T[:, 0]])
        nz = np.abs(n[:, 2]) / np.linalg.norm(n, axis=1)
        a = triangle_areas(V, T)
        total += float(a[(nz > 0.05) & (nz < 0.99)].sum())
    return total


def test_a_gable_house_keeps_its_exact_volume_and_roof_area(tmp_path):
    ms = load(cityjson(tmp_path, {"house": [gable()]}))
    assert [r.status for r in ms.records] == [USED]
    (b,), rep = unite(ms)
    assert b.volume == pytest.approx(10 * 6 * 5 + 0.5 * 6 * 3 * 10, abs=1e-6)
    assert sloped_area(b.polyhedra) == pytest.approx(2 * 10 * np.hypot(3, 3), abs=1e-6)
    assert np.isclose(min(p.vertices[:, 2].min() for p in b.polyhedra), 0.0)  # placed with its ground at 0
    assert rep["failures"] == []


def test_a_house_with_a_dormer_is_one_shell_larger_than_the_house(tmp_path):
    # a box dormer through the south slope (y from 1 to 4, its top at 7 m)
    ms = load(cityjson(tmp_path, {"house": [gable(), box(3, 1, 4, 6, 4, 7)]}))
    (b,), _ = unite(ms)
    assert len(b.polyhedra) == 1
    assert b.volume > 390.0 + 1e-6
    # the dormer adds the part of the box above the roof slope: 3 m wide, its prism over y in [1, 3]
    # with the slope z = 5 + (y) ... from 5 at y = 0 to 8 at y = 3: above it between z = slope and 7
    extra = 3 * (sum(max(0.0, 7 - (5 + y)) for y in np.linspace(1, 3, 20001)) * 2 / 20001)
    assert b.volume == pytest.approx(390.0 + extra, abs=1e-3)


def test_two_row_houses_with_a_shared_wall_and_different_pitches_unite(tmp_path):
    path = cityjson(tmp_path, {"a": [gable(0, 0, 10, 6, 5, 8)], "b": [gable(10, 0, 8, 6, 5, 9)]})
    ms = load(path)
    buildings, rep = unite(ms)
    assert len(buildings) == 1 and sorted(buildings[0].members) == ["a", "b"]
    assert len(buildings[0].polyhedra) == 1
    assert buildings[0].volume == pytest.approx(390.0 + 8 * 6 * 5 + 0.5 * 6 * 4 * 8, abs=1e-6)
    assert sloped_area(buildings[0].polyhedra) == pytest.approx(2 * 10 * np.hypot(3, 3) + 2 * 8 * np.hypot(3, 4),
                                                                abs=1e-6)


def test_an_open_solid_gets_its_hole_closed_and_is_recorded_as_repaired(tmp_path):
    V, S, sem = gable(split_gable=True)
    del S[6], sem[6]  # one gable triangle missing
    ms = load(cityjson(tmp_path, {"open": [(V, S, sem)]}))
    (rec,) = ms.records
    assert rec.status == REPAIRED
    assert any("302 SHELL_NOT_CLOSED: 1 holes closed" in r for r in rec.reasons)
    (b,), _ = unite(ms)
    assert b.volume == pytest.approx(390.0, abs=1e-6)


def test_inside_out_faces_are_turned_and_recorded(tmp_path):
    V, S, sem = gable()
    S[3] = [S[3][0][::-1]]
    ms = load(cityjson(tmp_path, {"h": [(V, S, sem)]}))
    assert ms.records[0].status == REPAIRED
    assert any(r.endswith("307 POLYGON_WRONG_ORIENTATION: 1 of 7 faces turned") for r in ms.records[0].reasons)
    (b,), _ = unite(ms)
    assert b.volume == pytest.approx(390.0, abs=1e-6)


def test_a_solid_with_a_self_intersecting_ring_falls_back_to_its_lod1_prism(tmp_path):
    V, S, sem = gable()
    S[3] = [[4, 5, 8, 9]]  # a bow-tie roof slope
    ms = load(cityjson(tmp_path, {"bad": [(V, S, sem)]}))
    (rec,) = ms.records
    assert rec.status == FELL_BACK
    assert "104 RING_SELF_INTERSECTION" in rec.reasons[0] and "LoD1 prism" in rec.reasons[0]
    (b,), _ = unite(ms)
    assert b.volume == pytest.approx(10 * 6 * 8, abs=1e-6)  # the footprint up to the highest point
    assert sloped_area(b.polyhedra) == 0.0
    assert ms.summary()["fell_back"] == 1


def test_cityjson_0_8_is_upgraded_on_read_and_needs_a_crs(tmp_path):
    from cityseam.core.model import CitySeamError

    path = cityjson(tmp_path, {"h": [gable()]}, version="0.8")
    doc = json.loads(open(path).read())
    del doc["metadata"]
    open(path, "w").write(json.dumps(doc))
    with pytest.raises(CitySeamError, match=r"\[model\] crs"):
        load(path)
    ms = load_model({"path": path, "lod": "2", "crs": "EPSG:7415"}, {"crs": ""}, TOL)
    assert ms.frame.epsg in (7415, 28992) or "Amersfoort" in ms.frame.crs_name
    assert any("upgraded on read" in w for w in ms.warnings)


def test_a_gable_house_stitches_into_a_watertight_surface_with_sloped_roof_triangles(tmp_path):
    from cityseam.ingest.dem import FlatGround
    from cityseam.surface import build_surface
    from cityseam.surface.checks import check_surface

    ms = load(cityjson(tmp_path, {"house": [gable()]}))
    buildings, _ = unite(ms)
    o = buildings[0].polyhedra[0].vertices[:, :2].min(axis=0)
    boundary = np.array([[o[0] - 30, o[1] - 30], [o[0] + 40, o[1] - 30], [o[0] + 40, o[1] + 36], [o[0] - 30,
                                                                                                 o[1] + 36]])
    S, rep = build_surface(buildings, FlatGround(2.0), boundary, {"near_edge": 1.0, "max_edge": 8.0, "grading": 0.3},
                           {"ground_reference": "min"}, TOL)
    chk = check_surface(S, TOL)
    assert chk["non_manifold_edges"] == 0 and chk["inconsistent_edges"] == 0 and chk["boundary_loops"] == 1
    F, V = S.faces, S.vertices
    n = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])
    nz = n[:, 2] / np.linalg.norm(n, axis=1)
    roof = (nz > 0.5) & (nz < 0.9)  # the 45 degree slopes, facing up and out
    assert roof.any()
    assert triangle_areas(V, F[roof]).sum() == pytest.approx(2 * 10 * np.hypot(3, 3), rel=1e-6)
    assert V[:, 2].max() == pytest.approx(2.0 + 8.0)


@pytest.mark.skipif(not os.path.exists(DENHAAG), reason="tests/data/denhaag not present")
def test_every_den_haag_building_is_accounted_for_with_reasons():
    ms = load_model({"path": DENHAAG, "lod": "", "crs": "EPSG:7415"}, {"crs": ""}, TOL)
    doc = json.load(open(DENHAAG))
    n_buildings = sum(1 for o in doc["CityObjects"].values() if o["type"] == "Building")
    assert len(ms.records) == n_buildings
    for r in ms.records:
        assert r.status in (USED, REPAIRED, FELL_BACK) or r.reasons
        if r.status != USED:
            assert r.reasons, r.fid
    buildings, rep = unite(ms)
    members = {m for b in buildings for m in b.members}
    rejected = {r.fid for r in ms.records if r.status == "rejected"}
    assert members | rejected == {r.fid for r in ms.records}
    assert sloped_area([p for b in buildings for p in b.polyhedra]) > 0


# three Den Haag parts (local frame, m) whose shared walls miss each other by 8 to 46 micrometres: C's corner
# (18.833, 133.537) lies 8 um inside A's wall, A's corner (18.893, 133.484) 46 um off B's wall
ROW_A = ([[18.157, 134.134, 0], [18.157, 134.134, 4.025], [18.893, 133.484, 0], [18.893, 133.484, 4.025],
          [21.16, 137.599, 0], [21.16, 137.599, 4.025], [21.907, 136.944, 0], [21.907, 136.944, 4.025]],
         [[3, 1, 0, 2], [1, 5, 4, 0], [5, 7, 6, 4], [7, 3, 2, 6], [7, 5, 1, 3], [2, 0, 4, 6]])
ROW_B = ([[15.74, 130.02, 0], [15.74, 130.02, 7.048], [18.833, 133.537, 0], [18.833, 133.537, 7.048],
          [19.017, 127.175, 10.229], [22.07, 130.68, 10.229], [22.293, 124.33, 0], [22.293, 124.33, 7.048],
          [25.308, 127.824, 0], [25.308, 127.824, 7.048]],
         [[1, 3, 2, 0], [3, 9, 8, 2], [9, 7, 6, 8], [7, 1, 0, 6], [9, 3, 5], [1, 7, 4], [3, 1, 4, 5], [7, 9, 5, 4],
          [0, 2, 8, 6]])
ROW_C = ([[16.494, 132.212, 0], [16.494, 132.212, 5.025], [17.149, 131.623, 0], [17.149, 131.623, 5.025],
          [18.157, 134.134, 0], [18.157, 134.134, 5.025], [18.833, 133.537, 0], [18.833, 133.537, 5.025]],
         [[3, 1, 0, 2], [1, 5, 4, 0], [5, 7, 6, 4], [7, 3, 2, 6], [7, 5, 1, 3], [2, 0, 4, 6]])


def test_parts_whose_shared_walls_miss_by_micrometres_are_conformed_and_unite_into_one_shell():
    from cityseam.core.model import Polyhedron
    from cityseam.models.conform import conform_parts
    from cityseam.union.walk3d_general import unite_polyhedra_detail

    polys = [Polyhedron(np.array(V, float), [[np.array(f, np.int64)] for f in F]) for V, F in (ROW_A, ROW_B, ROW_C)]
    conformed, counts = conform_parts(polys, TOL)
    vols = [unite_polyhedra_detail([p], TOL).volume for p in conformed]
    # conforming moves faces by at most CONFORM (1 cm) at their new vertices: the parts' volumes barely change
    assert sum(vols) == pytest.approx(sum(unite_polyhedra_detail([p], TOL).volume for p in polys), abs=0.01)
    assert counts["t_junctions"] >= 2 and counts["wall_cuts"] >= 2 and counts["reverted"] == 0
    # every vertex stays where it was or lies within CONFORM of the input's edges: nothing moved
    for p, q in zip(polys, conformed):
        assert {tuple(v) for v in p.vertices.round(6)} <= {tuple(v) for v in q.vertices.round(6)}
    res = unite_polyhedra_detail(conformed, TOL, "bridge", bridge_width=1.0)
    assert len(res.polyhedra) == 1
    # the parts meet face to face now, without overlap: the union is their sum (manifold3d's union of the
    # conformed parts: 377.314516 m^3)
    assert res.volume == pytest.approx(sum(vols), abs=1e-6)
    assert res.volume == pytest.approx(377.314516, abs=1e-6)


@pytest.mark.skipif(not os.path.exists(DENHAAG), reason="tests/data/denhaag not present")
def test_den_haag_city_blocks_unite_whole_without_the_per_building_retry():
    ms = load_model({"path": DENHAAG, "lod": "", "crs": "EPSG:7415"}, {"crs": ""}, TOL)
    buildings, rep = unite(ms)
    assert rep["failures"] == [] and rep["fallbacks"] == []
    assert not any("united on its own" in x for r in ms.records for x in r.reasons)
    assert sorted(len(b.members) for b in buildings) == [1, 2, 11, 26]
