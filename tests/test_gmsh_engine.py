"""The gmsh (HXT) volume-mesh engine: same contract as Netgen, the boundary kept triangle for triangle."""
import os
import re
import sys

import numpy as np
import pytest

from cityseam.domain import close_domain, size_domain
from cityseam.volume.gmsh_job import free_faces, face_keys, min_dihedral, repair_slivers
from cityseam.export.mesh import write_mesh
from cityseam.core.model import CitySeamError
from cityseam.export.openfoam_case import foam_bashrc, foam_run
from cityseam.core.geometry import TET_FACES
from cityseam.volume.mesh import mesh_volume, tet_volumes

from test_domain import COST, box_building, city_surface
from test_mesh_export import FRAME, PATCHES, TYPES, needs_foam
from test_volume_mesh import MESH

GMSH = dict(MESH, engine="gmsh")
CUBE = (0.0, 0.0, 10.0, 10.0, 10.0)  # x0, y0, x1, y1, height (m)


def cube_domain():
    """A rectangular COST-like domain around one 10 m cube on flat ground: (spec, closed surface)."""
    b = [box_building("cube", *CUBE[:4], CUBE[4])]
    spec = size_domain(b, dict(COST, guideline="manual", inlet=3.0, outlet=5.0, lateral=3.0, top=3.0))
    surf, _ = city_surface(spec.boundary, [CUBE], h_terrain=6.0, h_building=2.0)
    return spec, close_domain(surf, spec, COST, max_size=20.0)


@pytest.fixture(scope="module")
def cube():
    spec, closed = cube_domain()
    return spec, closed, mesh_volume(closed, GMSH)


def test_volume_is_box_minus_cube_and_every_tet_positive(cube):
    spec, closed, vm = cube
    vol = tet_volumes(vm.points, vm.tets)
    assert vol.min() > 0
    lo, hi = spec.boundary.min(axis=0), spec.boundary.max(axis=0)
    box = (hi[0] - lo[0]) * (hi[1] - lo[1]) * spec.z_top
    assert vol.sum() == pytest.approx(box - 10 * 10 * 10, rel=1e-9)
    assert vm.info["engine"] == "gmsh" and vm.report()["engine"] == "gmsh"
    assert vm.info["element_kinds"] == {"4": len(vm.tets)}


def test_boundary_faces_per_patch_are_the_input_triangles(cube):
    _, closed, vm = cube
    # the boundary points are the input vertices, unmoved, in the same order
    assert np.array_equal(vm.points[:len(closed.vertices)], closed.vertices)
    # the faces used by one tet only are exactly the input triangles ...
    f = np.sort(vm.tets[:, TET_FACES].reshape(-1, 3), axis=1)
    u, c = np.unique(f, axis=0, return_counts=True)
    assert c.max() == 2
    assert np.array_equal(u[c == 1], np.unique(np.sort(closed.faces, axis=1), axis=0))
    # ... and each patch keeps its own triangles, with the names the exports need
    assert vm.patch_names == closed.patch_names == PATCHES
    for k, name in enumerate(PATCHES):
        got = np.unique(np.sort(vm.bfaces[vm.bpatch == k], axis=1), axis=0)
        want = np.unique(np.sort(closed.faces[closed.patch == k], axis=1), axis=0)
        assert np.array_equal(got, want), name
    assert vm.report()["patches"] == {n: int((closed.patch == i).sum()) for i, n in enumerate(PATCHES)}
    assert vm.patch_types == TYPES


def test_quality_and_graded_size_field(cube):
    _, _, vm = cube
    q = vm.report()["quality"]
    assert q["min_dihedral_deg"] >= 10.0
    assert 60 < q["mean_dihedral_deg"] < 75
    cen = vm.points[vm.tets].mean(axis=1)
    edge = np.linalg.norm(vm.points[vm.tets[:, 0]] - vm.points[vm.tets[:, 1]], axis=1)
    # distance of each tet centre to the cube: h = building_size + grading * d up to max_size
    lo, hi = np.array([CUBE[0], CUBE[1], 0.0]), np.array([CUBE[2], CUBE[3], CUBE[4]])
    d = np.linalg.norm(np.maximum(np.maximum(lo - cen, cen - hi), 0.0), axis=1)
    assert np.median(edge[d < 2]) < 2 * GMSH["building_size"]
    assert np.median(edge[d > 40]) > 2.5 * np.median(edge[d < 2])
    assert edge.max() < 2 * GMSH["max_size"]


def test_gmsh_is_never_imported_in_the_calling_process(cube):
    # the fixture ran the engine: gmsh lived in the child only
    assert "gmsh" not in sys.modules


@needs_foam
def test_openfoam_checkmesh_accepts_the_gmsh_mesh(cube, tmp_path):
    _, _, vm = cube
    write_mesh(vm, str(tmp_path), ["openfoam"], FRAME, "cube")
    r = foam_run("checkMesh", os.path.join(str(tmp_path), "cube_openfoam"), timeout=300)
    assert "Mesh OK." in r.stdout, r.stdout[-3000:]
    counts = vm.report()["patches"]
    for name in PATCHES:
        m = re.search(rf"^\s+{name}\s+(\d+)\s+\d+\s+ok", r.stdout, re.M)
        assert m and int(m.group(1)) == counts[name], name


def test_gmsh_refuses_boundary_layers_and_unknown_engines():
    _, closed = cube_domain()
    with pytest.raises(CitySeamError, match="boundary_layers"):
        mesh_volume(closed, dict(GMSH, boundary_layers=2))
    with pytest.raises(CitySeamError, match="allowed are"):
        mesh_volume(closed, dict(GMSH, engine="tetgen"))


def _fan(apex):
    """The unit cube as 12 tets: a star from ``apex`` to its 12 outward boundary triangles."""
    corners = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], float)
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]  # outward
    tris = np.array([t for q in quads for t in ([q[0], q[1], q[2]], [q[0], q[2], q[3]])])
    pts = np.vstack([corners, apex])
    tets = np.column_stack([tris[:, 0], tris[:, 2], tris[:, 1], np.full(len(tris), 8)])
    return pts, tets, tris


def test_sliver_repair_moves_a_bad_interior_node_and_keeps_the_boundary():
    # an interior node 1 mm under the top face: the 2 top tets are flat (dihedral < 1 deg)
    pts, tets, tris = _fan([0.3, 0.6, 0.999])
    assert tet_volumes(pts, tets).min() > 0
    assert min_dihedral(pts, tets).min() < 1.0
    p2, t2, rep = repair_slivers(pts, tets, n_fixed=8, below=10.0)
    assert rep["found"] == 2 and rep["moved_points"] == 1 and rep["left"] == 0
    assert np.array_equal(p2[:8], pts[:8])  # the boundary never moves
    assert min_dihedral(p2, t2).min() > 30.0  # near the centre: the best star has ~35 deg
    assert tet_volumes(p2, t2).min() > 0 and tet_volumes(p2, t2).sum() == pytest.approx(1.0)
    assert np.array_equal(free_faces(t2, len(p2)), np.sort(face_keys(tris, len(p2))))
    # the record keys used above 2^21 points give the same boundary
    big = 2 ** 21 + 1
    assert np.array_equal(free_faces(t2, big), np.sort(face_keys(tris, big)))
    assert len(free_faces(t2, big)) == 12


def test_sliver_repair_leaves_good_meshes_alone():
    pts, tets, _ = _fan([0.5, 0.5, 0.5])
    p2, t2, rep = repair_slivers(pts, tets, n_fixed=8, below=10.0)
    assert rep["found"] == 0 and np.array_equal(p2, pts) and np.array_equal(t2, tets)


@pytest.mark.slow
def test_okc_coarse_domain_through_gmsh(tmp_path):
    """The real OKC pipeline on the coarse setting of test_openfoam: engine gmsh meshes it, checkMesh accepts it."""
    from conftest import SAMPLES

    from cityseam import config as config_mod
    from cityseam import pipeline

    okc = os.path.join(SAMPLES, "okc")
    raw = {"project": {"name": "okc"},
           "footprints": {"path": "OKCSmallDomainJU2003.shp", "height_field": "AVGHT_M"},
           "buildings": {"engine": "occ"},
           "terrain": {"dem": "okc_terrain.asc", "near_edge": 10.0, "max_edge": 120.0},
           "domain": {"guideline": "cost732", "wind_from": 180.0},
           "mesh": {"engine": "gmsh", "building_size": 10.0, "terrain_size": 25.0, "max_size": 150.0,
                    "threads": 1}}
    cfg = config_mod.from_dict(raw, source="okc-test", base_dir=okc)
    tol = pipeline.tolerances(cfg)
    fset = pipeline.stage_footprints(cfg, tol)
    buildings, _ = pipeline.stage_buildings(cfg, fset, tol)
    spec = pipeline.stage_domain(cfg, buildings)
    _, surface, _ = pipeline.stage_surface(cfg, fset, buildings, spec, tol)
    closed = pipeline.stage_close(cfg, surface, spec, tol)
    vm = mesh_volume(closed, cfg["mesh"])
    rep = vm.report()
    assert rep["engine"] == "gmsh"
    assert vm.volumes().min() > 0
    assert vm.volumes().sum() == pytest.approx(rep["mesher"]["domain_volume_m3"], rel=1e-9)
    assert rep["patches"] == {n: int((closed.patch == i).sum()) for i, n in enumerate(closed.patch_names)}
    f = np.sort(vm.tets[:, TET_FACES].reshape(-1, 3), axis=1)
    u, c = np.unique(f, axis=0, return_counts=True)
    assert np.array_equal(u[c == 1], np.unique(np.sort(closed.faces, axis=1), axis=0))
    q = rep["quality"]
    below10 = q["histogram"]["0-5"] + q["histogram"]["5-10"]
    assert q["min_dihedral_deg"] > 3.0 and below10 < 1e-4 * rep["tetrahedra"]
    if foam_bashrc() is not None:
        write_mesh(vm, str(tmp_path), ["openfoam"], fset.frame, "okc")
        r = foam_run("checkMesh", os.path.join(str(tmp_path), "okc_openfoam"), timeout=600)
        assert "Mesh OK." in r.stdout, r.stdout[-3000:]
