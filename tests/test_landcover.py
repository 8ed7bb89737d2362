"""Land cover: [landcover] validated, its classes imprinted into the terrain as their own patches."""
import os
import re
import sys

import numpy as np
import pytest
import shapely

from cityseam import config as config_mod
from cityseam.config import ConfigError
from cityseam.core.geometry import triangle_areas
from cityseam.core.tolerances import Tolerances
from cityseam.ingest.dem import FlatGround, flat_report
from cityseam.landcover import LandClass, LandCover
from cityseam.surface import build_surface

sys.path.insert(0, os.path.dirname(__file__))
from test_domain import box_building  # noqa: E402

TOL = Tolerances.from_precision(0.001)
BOUNDARY = np.array([[-40, -40], [50, -40], [50, 50], [-40, 50]], float)
TERRAIN = {"near_edge": 1.0, "max_edge": 8.0}


def landcover(*classes, snap=0.0):
    """A LandCover of (name, z0, [(id, polygon)]) classes, records as read_landcover makes them."""
    lc = LandCover([LandClass(n, z0, polys=polys) for n, z0, polys in classes], "grass", snap)
    lc.records = [{"class": n, "id": fid, "status": "used", "reasons": [], "_geom": g}
                  for n, _, polys in classes for fid, g in polys]
    return lc


def patch_areas(surf):
    a = triangle_areas(surf.vertices, surf.faces)
    return {n: float(a[surf.patch == i].sum()) for i, n in enumerate(surf.patch_names)}


def test_landcover_classes_are_validated_with_every_problem_named(tmp_path):
    dem = tmp_path / "d.asc"
    dem.write_text("ncols 2\nnrows 2\nxllcorner 0\nyllcorner 0\ncellsize 1\n0 0\n0 0\n")
    raw = {"terrain": {"dem": str(dem)}, "landcover": {"path": str(dem), "default_class": "water", "classes": [
        {"name": "bad name", "z0": -1.0, "colour": "blue"},
        {"name": "water", "z0": 0.0002},
        {"name": "trees", "z0": 0.5, "canopy": {"height": 2.0, "base": 3.0, "leaf_area_density": 1.0}}]}}
    with pytest.raises(ConfigError) as e:
        config_mod.from_dict(raw)
    text = str(e.value)
    assert "[landcover.classes[0]] name = 'bad name': must be a word" in text
    assert "[landcover.classes[0]] z0 = -1.0: must be > 0" in text
    assert "[landcover.classes[0]] colour: unknown key" in text
    raw["landcover"]["classes"] = raw["landcover"]["classes"][1:]
    with pytest.raises(ConfigError) as e:
        config_mod.from_dict(raw)
    assert "default_class = 'water': also the name of a class" in str(e.value)
    assert "canopy: base = 3 must be below height = 2" in str(e.value)
    raw["landcover"]["default_class"] = "grass"
    raw["landcover"]["classes"][1]["canopy"]["base"] = 1.0
    cfg = config_mod.from_dict(raw)
    assert cfg["landcover"]["classes"][1]["canopy"] == {"height": 2.0, "base": 1.0, "leaf_area_density": 1.0,
                                                        "drag": 0.2}
    assert cfg["landcover"]["classes"][0]["flatten"] is False


@pytest.fixture(scope="module")
def water_next_to_building():
    """A 10 x 10 m building; a 6 x 6 m water square against its east wall (sharing 6 m of it); a paved
    strip partly under the building (40 m2 of its 230 m2)."""
    b = box_building("b1", 0, 0, 10, 10, 8.0)
    lc = landcover(("water", 0.0002, [("w:1", shapely.box(10, 2, 16, 8))]),
                   ("paved", 0.005, [("p:1", shapely.box(-6, -3, 4, 20))]))
    ground = FlatGround(0.0, flat_report(0.0))
    return build_surface([b], ground, BOUNDARY, TERRAIN, {}, TOL, landcover=lc)


def test_a_water_square_next_to_a_building_is_its_own_patch_with_its_exact_area(water_next_to_building):
    surf, rep = water_next_to_building
    assert surf.patch_names == ["terrain", "building_b1", "terrain_water", "terrain_paved"]
    areas = patch_areas(surf)
    assert areas["terrain_water"] == pytest.approx(36.0, abs=1e-6)
    assert areas["terrain_paved"] == pytest.approx(230.0 - 40.0, abs=1e-6)  # the part under the building dropped
    assert areas["terrain"] == pytest.approx(90.0 * 90.0 - 100.0 - 36.0 - 190.0, abs=1e-6)


def test_the_class_curves_are_shared_and_the_surface_has_one_loop(water_next_to_building):
    surf, rep = water_next_to_building
    assert rep["boundary_loops"] == 1 and rep["non_manifold_edges"] == 0 and rep["inconsistent_edges"] == 0
    # the two wall points where the water's edge meets the building became building vertices
    assert rep["landcover"]["outline_vertices_inserted"] >= 2
    # every edge between two patches is used by exactly one triangle of each (no T-junction, no gap)
    F = np.asarray(surf.faces)
    e = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
    _, inv, cnt = np.unique(e, axis=0, return_inverse=True, return_counts=True)
    p = np.tile(np.asarray(surf.patch), 3)
    water = surf.patch_names.index("terrain_water")
    on_water = np.unique(inv[p == water])
    assert set(cnt[on_water].tolist()) == {2}


def test_every_class_patch_is_meshed_as_well_as_the_terrain_without_t_junction_repairs(water_next_to_building):
    _, rep = water_next_to_building
    qt = rep["landcover"]["qt"]
    assert set(qt) == {"terrain", "terrain_water", "terrain_paved"}
    for name, st in qt.items():
        assert st["triangles"] > 0, name
        assert st["mean"] >= 0.85 and st["min"] >= 0.1 and st["below_0.1"] == 0, (name, st)
    assert rep["seam"]["t_junctions_repaired"] == 0


def test_a_polygon_partly_under_a_building_is_reported_clipped(water_next_to_building):
    _, rep = water_next_to_building
    feats = {f["id"]: f for f in rep["landcover"]["features"]}
    assert feats["w:1"]["status"] == "used"
    assert feats["p:1"]["status"] == "clipped" and "under a building (dropped)" in feats["p:1"]["reasons"]
    assert rep["landcover"]["qt"]["terrain_water"]["triangles"] > 0


def test_two_classes_one_millimetre_apart_are_snapped_together():
    lc = landcover(("water", 0.0002, [("w:1", shapely.box(20, 20, 30, 30))]),
                   ("grass2", 0.03, [("g:1", shapely.box(30.001, 20, 36, 30))]), snap=0.25)
    ground = FlatGround(0.0, flat_report(0.0))
    surf, rep = build_surface([box_building("b1", -30, -30, -20, -20, 5.0)], ground, BOUNDARY, TERRAIN, {}, TOL,
                              landcover=lc)
    assert rep["boundary_loops"] == 1 and rep["non_manifold_edges"] == 0
    areas = patch_areas(surf)
    # the 1 mm strip between them is not a sliver of terrain: it went to a class (snapped or merged)
    assert areas["terrain_water"] + areas["terrain_grass2"] == pytest.approx(160.0, abs=1e-6)
    assert areas["terrain"] == pytest.approx(90.0 * 90.0 - 100.0 - 160.0, abs=1e-6)
    assert {f["status"] for f in rep["landcover"]["features"]} <= {"used", "merged", "clipped"}


def test_each_class_patch_gets_its_own_z0_in_nut(tmp_path):
    from test_openfoam import CASE
    from test_volume_mesh import two_box_domain

    from cityseam.export.openfoam_case import write_case

    spec, closed = two_box_domain()
    # rename the terrain patch of this fixture's mesh to a class patch: the case writer names it
    from test_volume_mesh import MESH

    from cityseam.volume.mesh import mesh_volume

    closed.patch_names = ["terrain_water" if n == "terrain" else n for n in closed.patch_names]
    vm = mesh_volume(closed, dict(MESH, optimize_steps=0))
    case = write_case(vm, spec, dict(CASE, patch_z0={"terrain_water": 0.0002}), str(tmp_path / "of"))
    nut = open(os.path.join(case, "0", "nut")).read()
    assert re.search(r"terrain_water\s*\{\s*type\s+nutkAtmRoughWallFunction;\s*z0\s+uniform 0.0002;", nut)
    assert re.search(r"buildings\s*\{\s*type\s+nutkAtmRoughWallFunction;\s*z0\s+uniform 0.01;", nut)
