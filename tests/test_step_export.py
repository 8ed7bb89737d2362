"""STEP B-rep from planar regions with shared edges: the fluid domain and surface.step re-import in FreeCAD."""
import re
from types import SimpleNamespace

import numpy as np
import pytest
from test_volume_mesh import BOXES, two_box_domain

from cityseam.core.geometry import signed_volume
from cityseam.core.model import CitySeamError, Frame, Surface
from cityseam.export.mesh.step import write_step
from cityseam.export.step_brep import planar_regions, region_loops, write_surface_step_in_child

FRAME = Frame(crs_wkt="", crs_name="EPSG:26914", origin=(634000.0, 3925000.0), epsg=26914)


@pytest.fixture(scope="module")
def domain():
    spec, closed = two_box_domain()
    lo, hi = spec.boundary.min(axis=0), spec.boundary.max(axis=0)
    volume = (hi[0] - lo[0]) * (hi[1] - lo[1]) * spec.z_top - sum((b[2] - b[0]) * (b[3] - b[1]) * b[4] for b in BOXES)
    return closed, volume


def as_mesh(surface, volume):
    """The parts of a VolumeMesh that the STEP writer reads, from a closed surface of known volume."""
    return SimpleNamespace(points=surface.vertices, bfaces=surface.faces, bpatch=surface.patch,
                           patch_names=surface.patch_names, volumes=lambda: np.array([volume]))


def test_the_box_domain_groups_into_one_region_per_wall_roof_side_top_and_the_flat_ground(domain):
    closed, _ = domain
    region = planar_regions(closed.vertices, closed.faces, closed.patch)
    region, loops = region_loops(closed.vertices, closed.faces, region)
    # flat ground (1, two holes) + 4 sides + top + 2 boxes x (4 walls + roof)
    assert region.max() + 1 == 1 + 4 + 1 + 2 * 5 == len(loops)
    ground = region[closed.patch == closed.patch_names.index("terrain")]
    assert len(np.unique(ground)) == 1
    assert len(loops[ground[0]]) == 3  # outer + one hole per box


def test_fluid_step_reimports_as_one_closed_solid_with_the_domain_volume(domain, tmp_path, Part):
    closed, volume = domain
    assert signed_volume(closed.vertices, closed.faces) == pytest.approx(volume, rel=1e-9)
    path = write_step(as_mesh(closed, volume), str(tmp_path), FRAME, "city")[0]
    shape = Part.Shape()
    shape.read(path)
    assert len(shape.Solids) == 1 and shape.isValid()
    assert shape.Shells[0].isClosed()
    assert shape.Volume == pytest.approx(volume, rel=1e-6)
    assert len(shape.Faces) == 16


def test_a_wrong_volume_fails_naming_the_file_and_leaves_nothing(domain, tmp_path):
    closed, volume = domain
    with pytest.raises(CitySeamError, match=r"(?s)city_fluid\.step.*volume"):
        write_step(as_mesh(closed, 1.01 * volume), str(tmp_path), FRAME, "city")
    assert list(tmp_path.iterdir()) == []


def test_an_open_surface_fails_naming_the_file(domain, tmp_path):
    closed, volume = domain
    keep = np.ones(len(closed.faces), bool)
    keep[0] = False
    holed = SimpleNamespace(vertices=closed.vertices, faces=closed.faces[keep], patch=closed.patch[keep],
                            patch_names=closed.patch_names)
    with pytest.raises(CitySeamError, match=r"(?s)city_fluid\.step.*not closed"):
        write_step(as_mesh(holed, volume), str(tmp_path), FRAME, "city")


@pytest.fixture(scope="module")
def surface_step(tmp_path_factory):
    from test_domain import city_surface

    surf, _ = city_surface(np.array([[-30.0, -30.0], [40.0, -30.0], [40.0, 40.0], [-30.0, 40.0]]), BOXES,
                           h_terrain=8.0, h_building=2.0)
    path = str(tmp_path_factory.mktemp("surface") / "city_surface.step")
    write_surface_step_in_child(surf, path, FRAME, "city")
    return surf, path


def test_surface_step_names_a_terrain_shell_and_one_solid_per_building(surface_step, Part):
    _, path = surface_step
    text = open(path, encoding="latin-1").read()
    assert re.findall(r"PRODUCT\('([^']*)'", text) == ["city_surface", "terrain", "b0", "b1"]
    assert "SI_UNIT($,.METRE.)" in text and "SI_UNIT(.MILLI.,.METRE.)" not in text
    assert "FILE_NAME('city_surface'" in text
    shape = Part.read(path)  # FreeCAD converts metres to its millimetres
    assert shape.isValid()
    assert len(shape.Solids) == 2
    assert sorted(s.Volume / 1e9 for s in shape.Solids) == pytest.approx(
        sorted((b[2] - b[0]) * (b[3] - b[1]) * b[4] for b in BOXES), rel=1e-9)
    # every building: 4 walls + roof + bottom; the terrain: flat, one face with two holes
    assert [len(s.Faces) for s in shape.Solids] == [6, 6]
    free = [sh for sh in shape.Shells if not sh.isClosed()]
    assert len(free) == 1 and len(free[0].Faces) == 1
    assert len(free[0].Faces[0].Wires) == 3


def test_surface_step_without_terrain_or_buildings_fails_and_writes_nothing(tmp_path):
    surf = Surface(np.eye(3), np.array([[0, 1, 2]]), np.array([0]), ["top"])
    path = str(tmp_path / "x.step")
    with pytest.raises(CitySeamError, match=r"(?s)x\.step.*neither"):
        write_surface_step_in_child(surf, path, FRAME, "x")
    assert list(tmp_path.iterdir()) == []


def test_triangles_off_plane_by_more_than_a_tenth_of_occ_confusion_stay_separate_faces():
    def pair(dz):
        p = np.array([[1000.0, 1000.0, 0.0], [1005.0, 1000.0, 0.0], [1005.0, 1005.0, 0.0], [1000.0, 1005.0, dz]])
        return planar_regions(p, np.array([[0, 1, 2], [0, 2, 3]]), np.zeros(2, np.int64))

    assert pair(0.0).tolist() == [0, 0]
    assert pair(5e-8).tolist() == [0, 1]  # a gently sloped terrain seen by OCC's 1e-7 checker
