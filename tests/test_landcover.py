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


def sloped_ground(slope: float = 0.1):
    """A DEM rising ``slope`` m per m eastwards over the whole BOUNDARY (1 m cells)."""
    from cityseam.ingest.dem import Ground

    x = np.arange(-45.0, 56.0)
    z = np.tile(slope * x, (len(x), 1))
    return Ground(z=z, x0=-45.0, y0=-45.0, dx=1.0, dy=1.0, report={"resolution_m": 1.0})


@pytest.mark.parametrize("level, expected", [([], 1.0), ([0.25], 0.25)])
def test_a_flattened_water_class_is_level_at_its_lowest_ground_or_its_given_level(level, expected):
    lc = landcover(("water", 0.0002, [("w:1", shapely.box(10, 2, 16, 8))]))
    lc.classes[0].flatten, lc.classes[0].level = True, level
    surf, rep = build_surface([box_building("b1", -30, -30, -20, -20, 5.0)], sloped_ground(), BOUNDARY, TERRAIN,
                              {}, TOL, landcover=lc)
    assert rep["boundary_loops"] == 1 and rep["non_manifold_edges"] == 0 and rep["inconsistent_edges"] == 0
    assert rep["landcover"]["flattened"] == {"terrain_water": pytest.approx(expected)}
    water = surf.patch_names.index("terrain_water")
    zw = surf.vertices[np.unique(surf.faces[surf.patch == water]), 2]
    assert np.allclose(zw, expected, atol=1e-9)
    # the terrain away from the water still follows the slope
    far = surf.vertices[:, 0] > 30
    assert np.allclose(surf.vertices[far, 2], 0.1 * surf.vertices[far, 0], atol=1e-6)
    assert rep["landcover"]["qt"]["terrain_water"]["min"] >= 0.1


def hill_with_landcover(folder):
    """test_terrain_only's hill (wind from the west) with a 40 x 50 m wood on the plain north-west of
    the hill (a canopy 0-10 m, LAD 1, Cd 0.2) and a flattened 40 x 40 m pond south-east of it."""
    import json

    from test_terrain_only import hill_config

    def square(kind, x0, y0, x1, y1):  # local frame -> EPSG:32631 (the hill's origin 500000, 4000000)
        x0, x1, y0, y1 = x0 + 5e5, x1 + 5e5, y0 + 4e6, y1 + 4e6
        return {"type": "Feature", "properties": {"kind": kind},
                "geometry": {"type": "Polygon", "coordinates": [[[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]}}

    path = folder / "cover.geojson"
    path.write_text(json.dumps({"type": "FeatureCollection", "features": [square("wood", 10, 150, 50, 200),
                                                                        square("pond", 150, 10, 190, 50)]}))
    cfg = hill_config(folder)
    raw = cfg.to_dict()
    raw["landcover"] = {"path": str(path), "crs": "EPSG:32631", "default_class": "grass", "classes": [
        {"name": "wood", "where": "kind = 'wood'", "z0": 0.5,
         "canopy": {"height": 10.0, "base": 0.0, "leaf_area_density": 1.0, "drag": 0.2}},
        {"name": "pond", "where": "kind = 'pond'", "z0": 0.0002, "flatten": True}]}
    raw["case"]["z0"] = 0.03
    raw = {s: {k: v for k, v in t.items() if v not in ("", [], None) or k in ("classes",)} for s, t in raw.items()}
    return config_mod.from_dict(raw, source=str(folder / "hill.toml"), base_dir=str(folder))


@pytest.fixture(scope="module")
def wood_run(tmp_path_factory):
    from cityseam.pipeline import run

    return run(hill_with_landcover(tmp_path_factory.mktemp("wood")))


def test_a_canopy_class_becomes_a_cell_zone_with_a_darcy_forchheimer_source(wood_run):
    from cityseam.export.openfoam_case import canopy_zones

    case = os.path.join(wood_run.outdir, "openfoam")
    zones = open(os.path.join(case, "constant", "polyMesh", "cellZones")).read()
    opts = open(os.path.join(case, "constant", "fvOptions")).read()
    cells = canopy_zones(wood_run.site.vmesh, {"terrain_wood": {"height": 10.0, "base": 0.0}})["canopy_wood"]
    assert len(cells) > 10 and f"List<label> {len(cells)}" in zones
    assert re.search(r"type\s+explicitPorositySource;", opts) and re.search(r"cellZone\s+canopy_wood;", opts)
    assert re.search(r"f\s+f \[0 -1 0 0 0 0 0\] \(0\.4 0\.4 0\.4\);", opts)  # f = 2 Cd LAD = 2 x 0.2 x 1
    vm = wood_run.site.vmesh
    C = vm.points[vm.tets[cells]].mean(axis=1)
    assert np.all((C[:, 0] > 10) & (C[:, 0] < 50) & (C[:, 1] > 150) & (C[:, 1] < 200))
    assert np.all(C[:, 2] < 10.2 + 10.0)


def test_the_inlet_z0_is_the_log_mean_of_the_land_cover_upwind_and_nut_has_each_patch_z0(wood_run):
    case = os.path.join(wood_run.outdir, "openfoam")
    nut = open(os.path.join(case, "0", "nut")).read()
    for patch, z0 in (("terrain", 0.03), ("terrain_wood", 0.5), ("terrain_pond", 0.0002)):
        assert re.search(rf"{patch}\s*\{{\s*type\s+nutkAtmRoughWallFunction;\s*z0\s+uniform {z0:g};", nut), patch
    U = open(os.path.join(case, "0", "U")).read()
    z0_in = float(re.search(r"inlet\s*\{[^}]*?z0\s+uniform ([0-9.e+-]+);", U).group(1))
    # the wood lies in the upwind third (wind from the west), the pond does not: between grass and wood
    assert 0.03 < z0_in < 0.5 and "terrain_wood" in U


def test_the_pond_is_level(wood_run):
    surf = wood_run.site.surface
    pond = surf.patch_names.index("terrain_pond")
    z = surf.vertices[np.unique(surf.faces[surf.patch == pond]), 2]
    level = wood_run.report["surface"]["landcover"]["flattened"]["terrain_pond"]
    assert np.ptp(z) < 1e-9 and z[0] == pytest.approx(level)


def foam_field(path: str, n: int) -> np.ndarray:
    """The internalField (n,) or (n,3) of an ascii OpenFOAM field file."""
    text = open(path).read()
    m = re.search(r"internalField\s+nonuniform\s+List<(\w+)>\s*(\d+)\s*\(", text)
    assert m and int(m.group(2)) == n
    body = text[m.end():text.index(")\n;", m.end())]
    vals = np.array(body.replace("(", " ").replace(")", " ").split(), float)
    return vals.reshape(n, 3) if m.group(1) == "vector" else vals


@pytest.mark.skipif(not __import__("cityseam.export.openfoam_case", fromlist=["x"]).foam_bashrc(),
                    reason="OpenFOAM not installed")
def test_the_canopy_case_runs_and_the_wind_in_the_wood_is_slower_than_beside_it(wood_run):
    from cityseam.export.openfoam_case import canopy_zones, foam_run

    case = os.path.join(wood_run.outdir, "openfoam")
    r = foam_run("./Allrun", case, timeout=600)
    log = open(os.path.join(case, "log.simpleFoam")).read()
    assert r.returncode == 0 and "End" in log and "FOAM FATAL" not in log, log[-3000:]
    assert "canopy_wood" in log  # the porosity source was read and selected its zone
    vm = wood_run.site.vmesh
    inside = canopy_zones(vm, {"terrain_wood": {"height": 10.0, "base": 0.0}})["canopy_wood"]
    U = np.linalg.norm(foam_field(os.path.join(case, "20", "U"), len(vm.tets)), axis=1)
    C = vm.points[vm.tets].mean(axis=1)
    # beside it: the same heights over the plain, north of the hill, outside the wood
    beside = np.flatnonzero((C[:, 2] > 10.0) & (C[:, 2] < 20.0) & (C[:, 1] > 150) & (C[:, 1] < 200)
                            & (C[:, 0] > 60) & (C[:, 0] < 100))
    beside = np.setdiff1d(beside, inside)
    assert len(beside) > 10
    assert U[inside].mean() < 0.8 * U[beside].mean()
