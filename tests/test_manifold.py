"""Geometrically manifold surfaces: the checks merge coincident vertices, corner-touching buildings
are bridged by default, and a village of them on a slope meshes with Gmsh and with Netgen."""
import json

import numpy as np
import pytest

from cityseam import config, pipeline
from cityseam.core.model import CitySeamError, Cluster, Footprint, Surface
from cityseam.core.tolerances import Tolerances
from cityseam.domain import verify_closed
from cityseam.surface.checks import broken_edges, check_surface
from cityseam.union.walk import WalkEngine
from cityseam.volume.mesh import tet_volumes

TOL = Tolerances()
W = 0.5  # bridge width (m) asked for below: 250 grid steps


def box(fid, x0, y0, x1, y1, base=0.0, top=1.0):
    shell = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], float)
    return Footprint(fid, fid, shell, [], base, top)


def as_surface(building) -> Surface:
    """The building's shells as one triangle surface (each shell its own vertices, as the walk gives
    them), patch building_<part of the shell>."""
    V, F, P = [], [], []
    n = 0
    for k, p in enumerate(building.polyhedra):
        t = p.triangles()
        V.append(p.vertices)
        F.append(t + n)
        P.append(np.full(len(t), k))
        n += len(p.vertices)
    return Surface(vertices=np.vstack(V), faces=np.vstack(F).astype(np.int64), patch=np.concatenate(P),
                   patch_names=[f"building_s{k}" for k in range(len(building.polyhedra))])


def unite(parts, **options):
    return WalkEngine().unite_cluster(Cluster("c", parts), TOL, options)


EDGE = [box("a", 0, 0, 10, 10, 0, 6), box("b", 10, 10, 20, 20, 0, 9)]  # touch along x = y = 10, z 0..6
POINT = [box("a", 0, 0, 10, 10, 0, 5), box("b", 10, 10, 20, 20, 5, 8)]  # corner to corner at (10, 10, 5)


def test_separate_boxes_along_a_vertical_edge_have_one_pinched_edge_once_merged():
    b = unite(EDGE, non_manifold="separate")
    assert len(b.polyhedra) == 2
    s = as_surface(b)
    rep = check_surface(s, TOL)
    # index-wise two closed shells; geometrically the edge (10, 10, 0)-(10, 10, 6) has 4 triangles
    assert rep["non_manifold_edges"] == 1 and rep["boundary_edges"] == 0
    assert rep["pinched_vertices"] == 2  # both ends of the edge: two sheets meet there
    assert sorted(p["at_local_xyz"][2] for p in rep["pinched_at"]) == [0.0, 6.0]
    assert all(p["patches"] == ["building_s0", "building_s1"] for p in rep["pinched_at"])
    (edge,) = [e for e in broken_edges(s) if e["kind"] == "non-manifold"]
    assert edge["triangles"] == 4 and edge["at_local_xyz"] == [10.0, 10.0, 3.0]


def test_separate_boxes_at_a_point_have_one_pinched_vertex_and_no_pinched_edge():
    s = as_surface(unite(POINT, non_manifold="separate"))
    rep = check_surface(s, TOL)
    assert rep["non_manifold_edges"] == 0 and rep["pinched_vertices"] == 1
    assert rep["pinched_at"][0]["at_local_xyz"] == [10.0, 10.0, 5.0] and rep["pinched_at"][0]["fans"] == 2


def test_a_surface_without_coincident_vertices_reports_no_pinch():
    s = as_surface(unite([box("a", 0, 0, 10, 10, 0, 6)]))
    rep = check_surface(s, TOL)
    assert rep["non_manifold_edges"] == 0 and rep["pinched_vertices"] == 0 and "pinched_at" not in rep


@pytest.mark.parametrize("parts, added", [
    (EDGE, W * W / 2 * 6),  # a column W x W x 6 m less its two quarters inside the boxes
    (POINT, W ** 3 - 2 * (W / 2) ** 3),  # a cube W wide centred on the corner less its two eighths
])
def test_the_default_bridges_the_contact_with_a_bridge_of_the_asked_width(parts, added):
    b = unite(parts, bridge_width=W)
    assert len(b.polyhedra) == 1
    exact = sum((fp.top - fp.base) * 100.0 for fp in parts)
    assert b.volume == pytest.approx(exact + added, rel=1e-12)
    rep = check_surface(as_surface(b), TOL)
    assert rep["non_manifold_edges"] == 0 and rep["pinched_vertices"] == 0 and rep["boundary_edges"] == 0
    (note,) = [n for n in b.notes if "bridged" in n]
    assert "bridge 0.500 m wide" in note and "between parts a, b" in note


def test_the_bridge_is_at_least_20_grid_steps_wide():
    b = unite(EDGE, bridge_width=0.001)
    assert b.volume == pytest.approx(6 * 100 + 9 * 100 + 0.02 ** 2 / 2 * 6, rel=1e-12)


def test_a_tower_touching_its_roof_outline_at_a_point_is_not_noted_as_a_contact():
    """okc_osm_c00416 cluster c00001 in miniature: a tower on a lower building, its corner on the
    building's outline at (5, 0) (the roof's hole touches the roof's outer loop there): one shell."""
    low = Footprint("low", "low", np.array([[0, 0], [10, 0], [10, 10], [0, 10]], float), [], 0.0, 4.0)
    tower = Footprint("tower", "tower", np.array([[5, 0], [8, 3], [5, 6], [2, 3]], float), [], 0.0, 12.0)
    for nm in ("separate", "bridge"):
        b = unite([low, tower], non_manifold=nm)
        assert len(b.polyhedra) == 1 and not [n for n in b.notes if "non-manifold" in n]
        assert b.volume == pytest.approx(400.0 + 18.0 * 8.0, rel=1e-12)  # no bridge added


def test_verify_closed_names_the_pinch_of_a_closed_surface():
    s = as_surface(unite(POINT, non_manifold="separate"))
    with pytest.raises(CitySeamError, match=r"pinched at 1 point.*10\.000, 10\.000, 5\.000\) \(patches building_s0, "
                                            r"building_s1\)"):
        verify_closed(s, "[mesh]")
    assert verify_closed(as_surface(unite(POINT)), "[mesh]") > 0


# ---- a village on a slope ----------------------------------------------------------------------

X0, Y0 = 500_000.0, 5_000_000.0
HOUSES = [  # x0, y0, x1, y1 (m from X0, Y0), height (m): 1 and 2 touch at the corner (112, 110)
    (100, 100, 112, 110, 8.0), (112, 110, 122, 118, 10.0), (130, 100, 140, 112, 7.0),
    (100, 125, 110, 135, 9.0), (125, 125, 138, 133, 6.0)]


def village(tmp_path, non_manifold, engine):
    feats = [{"type": "Feature", "properties": {"H": h, "name": f"h{k}"},
              "geometry": {"type": "Polygon", "coordinates": [[[X0 + x0, Y0 + y0], [X0 + x1, Y0 + y0],
                                                               [X0 + x1, Y0 + y1], [X0 + x0, Y0 + y1],
                                                               [X0 + x0, Y0 + y0]]]}}
             for k, (x0, y0, x1, y1, h) in enumerate(HOUSES)]
    (tmp_path / "v.geojson").write_text(json.dumps({"type": "FeatureCollection", "features": feats,
                                                    "crs": {"type": "name", "properties": {"name": "EPSG:32633"}}}))
    # a hill sloping up 0.1 m per m towards +x and 0.05 towards +y, 25 m cells, far beyond the domain
    n, c = 21, 25.0
    rows = [" ".join(f"{100 + 0.1 * c * i + 0.05 * c * (n - 1 - j):.3f}" for i in range(n)) for j in range(n)]
    (tmp_path / "dem.asc").write_text(f"ncols {n}\nnrows {n}\nxllcorner {X0 - 140}\nyllcorner {Y0 - 140}\n"
                                      f"cellsize {c}\nNODATA_value -9999\n" + "\n".join(rows) + "\n")
    raw = {"project": {"name": "village"},
           "footprints": {"path": str(tmp_path / "v.geojson"), "height_field": "H", "id_field": "name"},
           "buildings": {"non_manifold": non_manifold},
           "terrain": {"dem": str(tmp_path / "dem.asc"), "crs": "EPSG:32633", "near_edge": 3.0, "max_edge": 30.0},
           "domain": {"guideline": "manual", "inlet": 2.0, "outlet": 3.0, "lateral": 2.0, "top": 2.0},
           "mesh": {"engine": engine, "building_size": 3.0, "terrain_size": 10.0, "max_size": 30.0,
                    "optimize_steps": 1}}
    cfg = config.from_dict(raw, source="village", base_dir=str(tmp_path))
    tol = pipeline.tolerances(cfg)
    fs = pipeline.stage_footprints(cfg, tol)
    buildings, _ = pipeline.stage_buildings(cfg, fs, tol)
    spec = pipeline.stage_domain(cfg, buildings)
    _, surface, rep = pipeline.stage_surface(cfg, fs, buildings, spec, tol)
    return cfg, tol, buildings, spec, surface, rep


def test_separate_corner_touching_houses_stop_the_surface_stage_naming_the_place(tmp_path):
    # the houses touch along their shared corner's vertical edge (local frame: the footprints' first
    # corner is the origin): kept apart, that edge is non-manifold, and the surface stage stops there
    with pytest.raises(CitySeamError, match=r"non-manifold edges.*non-manifold edge of building_c00000 at local "
                                            r"\(12\.000, 10\.000, ") as err:
        village(tmp_path, "separate", "gmsh")
    rep, surface = err.value.report, err.value.surface
    assert rep["non_manifold_edges"] >= 1 and rep["pinched_vertices"] >= 1
    assert all(p["at_local_xyz"][:2] == [12.0, 10.0] for p in rep["pinched_at"])
    assert {n for p in rep["pinched_at"] for n in p["patches"]} == {"building_c00000"}  # the two houses, one cluster
    assert {int(v) for v in np.unique(surface.patch)} == set(range(len(surface.patch_names)))


@pytest.fixture(scope="module")
def bridged_village(tmp_path_factory):
    cfg, tol, buildings, spec, surface, rep = village(tmp_path_factory.mktemp("village"), "bridge", "gmsh")
    closed = pipeline.stage_close(cfg, surface, spec, tol)
    return cfg, buildings, rep, closed


def test_the_bridged_village_is_manifold_and_the_bridge_is_reported_on_its_building(bridged_village):
    cfg, buildings, rep, closed = bridged_village
    assert rep["non_manifold_edges"] == 0 and rep["pinched_vertices"] == 0 and rep["boundary_loops"] == 1
    notes = [(b.members, n) for b in buildings for n in b.notes if "bridged" in n]
    assert len(notes) == 1
    members, note = notes[0]
    assert sorted(members) == ["h0", "h1"] and "bridge 1.500 m wide between parts h0, h1" in note


@pytest.mark.parametrize("engine", ["gmsh", "netgen"])
def test_the_bridged_village_meshes_with_each_engine_to_the_closed_volume(bridged_village, engine):
    cfg, _, _, closed = bridged_village
    domain_volume = verify_closed(closed)
    mesh_cfg = dict(cfg["mesh"], engine=engine)
    from cityseam.volume.mesh import mesh_volume

    vm = mesh_volume(closed, mesh_cfg)
    assert vm.report().get("engine", engine) == engine
    vol = tet_volumes(vm.points, vm.tets)
    assert vol.min() > 0
    assert vol.sum() == pytest.approx(domain_volume, rel=1e-9)
