"""Netgen volume mesh of a closed domain: positive tets, exact volume, preserved patches, quality bound."""
import numpy as np
import pytest

from cityseam.domain import close_domain, size_domain
from cityseam.core.geometry import triangle_areas
from cityseam.core.model import CitySeamError, Surface
from cityseam.volume.netgen_job import orient_tets, split_prisms
from cityseam.core.geometry import TET_FACES
from cityseam.volume.mesh import mesh_volume, tet_dihedrals, tet_quality, tet_volumes

from test_domain import COST, box_building, city_surface

MESH = {"engine": "netgen", "building_size": 2.0, "terrain_size": 8.0, "max_size": 20.0, "grading": 0.3,
        "boundary_layers": 0, "first_layer": 0.2, "optimize_steps": 3, "threads": 1}
BOXES = [(0, 0, 10, 20, 12), (16, 4, 24, 12, 6)]


def two_box_domain():
    b = [box_building(f"b{i}", *x[:4], x[4]) for i, x in enumerate(BOXES)]
    spec = size_domain(b, dict(COST, guideline="manual", inlet=3.0, outlet=5.0, lateral=5.0, top=5.0))
    surf, _ = city_surface(spec.boundary, BOXES, h_terrain=8.0, h_building=2.0)
    return spec, close_domain(surf, spec, COST, max_size=20.0)


@pytest.fixture(scope="module")
def meshed():
    spec, closed = two_box_domain()
    return spec, closed, mesh_volume(closed, MESH)


def test_tets_positive_and_volume_exact(meshed):
    spec, closed, vm = meshed
    vol = tet_volumes(vm.points, vm.tets)
    assert vol.min() > 0
    lo, hi = spec.boundary.min(axis=0), spec.boundary.max(axis=0)
    box = (hi[0] - lo[0]) * (hi[1] - lo[1]) * spec.z_top
    buildings = 10 * 20 * 12 + 8 * 8 * 6
    assert vol.sum() == pytest.approx(box - buildings, rel=1e-9)


def test_boundary_is_the_closed_surface_with_its_patches(meshed):
    _, closed, vm = meshed
    # the faces used by one tet only are exactly the boundary triangles
    f = np.sort(vm.tets[:, TET_FACES].reshape(-1, 3), axis=1)
    u, c = np.unique(f, axis=0, return_counts=True)
    outer = u[c == 1]
    assert np.array_equal(outer, np.unique(np.sort(vm.bfaces, axis=1), axis=0))
    assert len(outer) == len(closed.faces)
    rep = vm.report()
    want = {n: int((closed.patch == i).sum()) for i, n in enumerate(closed.patch_names)}
    assert rep["patches"] == want
    assert rep["patch_types"]["terrain"] == "wall" and rep["patch_types"]["inlet"] == "patch"
    assert rep["patch_types"]["top"] == "symmetry"
    # patch areas carried through: top = domain footprint
    areas = np.bincount(vm.bpatch, weights=triangle_areas(vm.points, vm.bfaces))
    assert areas[vm.patch_names.index("top")] == pytest.approx(closed_area(closed, "top"), rel=1e-12)


def closed_area(s: Surface, name: str) -> float:
    return float(triangle_areas(s.vertices, s.faces[s.patch == s.patch_names.index(name)]).sum())


def test_quality_and_size_field(meshed):
    _, _, vm = meshed
    q = vm.report()["quality"]
    assert q["min_dihedral_deg"] > 5.0
    assert 60 < q["mean_dihedral_deg"] < 75
    assert sum(q["histogram"].values()) == len(vm.tets)
    # cells near the buildings are finer than far away (graded size field)
    cen = vm.points[vm.tets].mean(axis=1)
    edge = np.linalg.norm(vm.points[vm.tets[:, 0]] - vm.points[vm.tets[:, 1]], axis=1)
    near = np.linalg.norm(cen[:, :2] - [5, 10], axis=1) < 15
    far = np.linalg.norm(cen[:, :2] - [5, 10], axis=1) > 50
    assert np.median(edge[near]) * 2 < np.median(edge[far])
    assert np.median(edge[near]) < 2 * MESH["building_size"]


def test_dihedral_of_the_regular_and_right_tet():
    p = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float)
    d = np.sort(tet_dihedrals(p, np.array([[0, 1, 2, 3]]))[0])
    assert np.allclose(d, [54.7356103, 54.7356103, 54.7356103, 90, 90, 90])
    reg = np.array([[1, 1, 1], [1, -1, -1], [-1, 1, -1], [-1, -1, 1]], float)
    t = orient_tets(reg, np.array([[0, 1, 2, 3]]))
    assert tet_volumes(reg, t)[0] > 0
    q = tet_quality(reg, t)
    assert q["min_dihedral_deg"] == pytest.approx(70.528779, abs=1e-5)
    assert q["max_aspect"] == pytest.approx(1.0)


def test_prism_split_is_conforming():
    # two prisms sharing the quad 1-2-5-4 (bottom triangles 0-1-2 and 1-6-2)
    pts = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [0, 1, 1], [1, 1, 0], [1, 1, 1]], float)
    prisms = np.array([[0, 1, 2, 3, 4, 5], [1, 6, 2, 4, 7, 5]])
    tets = orient_tets(pts, split_prisms(prisms))
    vol = tet_volumes(pts, tets)
    assert vol.min() > 0 and vol.sum() == pytest.approx(1.0)
    f = np.sort(tets[:, TET_FACES].reshape(-1, 3), axis=1)
    u, c = np.unique(f, axis=0, return_counts=True)
    # the shared quad is split the same way from both sides: every face is used once or twice,
    # and the outer boundary is 2 x 2 end triangles + 4 outer quads x 2 = 12 triangles
    assert c.max() == 2 and (c == 1).sum() == 12


def test_open_surface_is_rejected_before_netgen():
    spec, closed = two_box_domain()
    keep = np.ones(len(closed.faces), bool)
    keep[0] = False
    holed = Surface(closed.vertices, closed.faces[keep], closed.patch[keep], closed.patch_names)
    with pytest.raises(CitySeamError, match="not watertight"):
        mesh_volume(holed, MESH)

