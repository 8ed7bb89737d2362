"""The snappy engine: blockMesh + snappyHexMesh on box buildings and the OKC sample, and locationInMesh."""
import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import ROOT, SAMPLES
from test_domain import COST, box_building, city_surface

from cityseam.core.model import CitySeamError
from cityseam.domain import close_domain, size_domain, verify_closed
from cityseam.volume import snappy
from cityseam.volume.mesh import mesh_volume

needs_foam = pytest.mark.skipif(snappy.foam_available() is not None, reason="OpenFOAM is not installed")
TWO_BLOCKS = [(0, 0, 10, 20, 12), (25, 0, 35, 20, 8)]


def _closed(boxes, wind_from=250.0, max_size=16.0):
    cfg = dict(COST, guideline="manual", inlet=3.0, outlet=5.0, lateral=3.0, top=3.0, wind_from=wind_from)
    spec = size_domain([box_building(f"b{i}", *b[:4], b[4]) for i, b in enumerate(boxes)], cfg)
    surf, _ = city_surface(spec.boundary, boxes, h_terrain=8.0, h_building=2.0)
    spec.set_z_top(float(surf.vertices[:, 2].max()))
    return close_domain(surf, spec, cfg, max_size=max_size)


def _cfg(**kw):
    return {"engine": "snappy", "max_size": 16.0, "building_size": 2.0, "terrain_size": 8.0, "grading": 0.3,
            "boundary_layers": 0, "first_layer": 0.3, "processors": 1, **kw}


@needs_foam
def test_two_blocks_mesh_passes_checkmesh_with_cityseam_patches_and_layers_on_the_blocks():
    closed = _closed(TWO_BLOCKS)
    vol = verify_closed(closed)
    fm = mesh_volume(closed, _cfg(boundary_layers=2), source="[mesh]")
    rep = fm.report()
    assert rep["quality"]["checkmesh_ok"], rep["quality"]
    assert set(fm.patch_names) == {"terrain", "buildings", "inlet", "outlet", "side_left", "side_right", "top"}
    assert fm.patch_types["side_left"] == "symmetry" and fm.patch_types["buildings"] == "wall"
    assert rep["cell_types"]["hexahedra"] > 0.5 * rep["cells"]
    # the buildings' volume is excluded and the domain filled: within 1 % on this flat box domain
    assert rep["volume_m3"] == pytest.approx(vol, rel=0.01)
    assert rep["layers"]["buildings"]["layers"] > 0 and rep["layers"]["terrain"]["layers"] > 0
    assert set(rep["mesher"]["seconds"]) >= {"blockMesh", "surfaceFeatureExtract", "snappyHexMesh", "checkMesh"}
    assert os.path.exists(os.path.join(fm.case_dir, "log.snappyHexMesh"))


@needs_foam
def test_snappy_mesh_exports_openfoam_and_vtu_and_refuses_gmsh(tmp_path):
    from cityseam.export.mesh import write_mesh
    from cityseam.export.openfoam_case import foam_bashrc, write_case

    closed = _closed(TWO_BLOCKS)
    fm = mesh_volume(closed, _cfg(), source="[mesh]")
    with pytest.raises(CitySeamError, match="'gmsh' is not available for snappy meshes"):
        write_mesh(fm, str(tmp_path), ["openfoam", "gmsh"], None, "box")
    assert not os.listdir(tmp_path)  # refused before anything was written
    paths = write_mesh(fm, str(tmp_path), ["openfoam", "vtu"], None, "box")
    assert os.path.exists(tmp_path / "box_openfoam" / "constant" / "polyMesh" / "faces")
    assert os.path.exists(tmp_path / "box_openfoam" / "Allmesh") and os.path.getsize(tmp_path / "box.vtu") > 0
    assert str(tmp_path / "box.vtu") in paths
    spec = size_domain([box_building(f"b{i}", *b[:4], b[4]) for i, b in enumerate(TWO_BLOCKS)],
                       dict(COST, guideline="manual", inlet=3.0, outlet=5.0, lateral=3.0, top=3.0, wind_from=250.0))
    case = write_case(fm, spec, {"u_ref": 2.0, "z_ref": 10.0, "z0": 0.1, "source": [], "iterations": 5},
                      str(tmp_path / "case"))
    r = subprocess.run(["bash", "-c", f"source {foam_bashrc()} >/dev/null 2>&1; cd {case} && checkMesh > log 2>&1 "
                        "&& foamDictionary -entry boundaryField -keywords 0/U"], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert set(r.stdout.split()) == set(fm.patch_names)


def test_location_avoids_a_courtyard_closed_by_buildings():
    # four blocks around a 10 m x 10 m courtyard, 1 m apart: a background cell (16 m) closes the courtyard
    ring = [(0, 0, 30, 9, 10), (0, 21, 30, 30, 10), (0, 10, 9, 20, 10), (21, 10, 30, 20, 10)]
    closed = _closed(ring, wind_from=270.0)
    block = snappy.background_block(closed, 16.0, 3)
    p = snappy.location_in_mesh(closed, block, 3)
    assert snappy.point_in_fluid(closed, p)
    assert p[2] > 10 + 16.0 * 0.99  # above the roofs by a background cell: never in the courtyard
    # a point in the courtyard is fluid (the parity test says so) but not connected after coarse castellation
    assert snappy.point_in_fluid(closed, [15.123, 15.321, 3.0])


def test_location_inside_a_building_or_on_a_face_is_refused():
    closed = _closed(TWO_BLOCKS)
    block = snappy.background_block(closed, 16.0, 3)
    assert not snappy.point_in_fluid(closed, [5.123, 10.321, 6.0])  # inside block b0
    with pytest.raises(CitySeamError, match="outside the fluid"):
        snappy.check_location(closed, [5.123, 10.321, 6.0], block, 3, 1.0)
    with pytest.raises(CitySeamError, match="from the surface"):  # on the roof of b0
        snappy.check_location(closed, [5.123, 10.321, 12.0 + 1e-4], block, 3, 1.0)
    good = snappy.location_in_mesh(closed, block, 3)
    on_face = block.origin + (np.floor(block.to_cells(good)) + [0.5, 0.61803, 0.61803]) * block.cell @ block.axes
    with pytest.raises(CitySeamError, match="background mesh"):  # on a level-1 cell face
        snappy.check_location(closed, on_face, block, 3, 1.0)


def test_refinement_levels_follow_log2_of_the_size_ratio():
    assert snappy.refinement_level(200.0, 8.0) == 5  # log2(25) = 4.64
    assert snappy.refinement_level(200.0, 30.0) == 3  # log2(6.67) = 2.74
    assert snappy.refinement_level(16.0, 16.0) == 0


def test_processors_below_one_is_a_config_error(tmp_path):
    from cityseam.config import ConfigError, from_dict

    with pytest.raises(ConfigError, match="processors"):
        from_dict({"footprints": {"path": "x.shp"}, "mesh": {"engine": "snappy", "processors": 0}}, "t.toml",
                  str(tmp_path))


@needs_foam
@pytest.mark.slow
def test_okc_on_two_mpi_ranks_is_hex_dominant_and_excludes_the_buildings(tmp_path):
    okc = os.path.join(SAMPLES, "okc")
    p = tmp_path / "okc.toml"
    p.write_text(f"""
[project]
name = "okc"
[footprints]
path = "{okc}/OKCSmallDomainJU2003.shp"
height_field = "AVGHT_M"
[buildings]
engine = "walk"
[terrain]
dem = "{okc}/okc_terrain.asc"
near_edge = 12.0
max_edge = 120.0
[domain]
wind_from = 180.0
[mesh]
engine = "snappy"
processors = 2
building_size = 12.0
terrain_size = 30.0
max_size = 200.0
formats = ["openfoam"]
[case]
iterations = 5
""")
    out = tmp_path / "out"
    env = dict(os.environ, PYTHONPATH=os.path.join(ROOT, "lib"))
    r = subprocess.run([sys.executable, "-m", "cityseam", "run", str(p), "--out", str(out)], capture_output=True,
                       text=True, env=env, timeout=1500)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-3000:]
    rep = json.loads((out / "report.json").read_text())
    m = rep["volume_mesh"] if "volume_mesh" in rep else rep["mesh"]
    assert m["engine"] == "snappy" and m["mesher"]["processors"] == 2
    assert m["quality"]["checkmesh_ok"], m["quality"]
    assert {"terrain", "buildings", "inlet", "outlet", "side_left", "side_right", "top"} == set(m["patches"])
    assert m["hex_fraction"] > 0.6
    domain = m["mesher"]["domain_volume_m3"]  # the closed boundary's volume: the domain minus the buildings
    assert m["volume_m3"] == pytest.approx(domain, rel=0.03)
    # and the buildings are not meshed: the volume error is a small part of the buildings' volume
    assert abs(m["volume_m3"] - domain) < 0.25 * rep["buildings"]["volume_m3"]
    assert (out / "openfoam" / "constant" / "polyMesh" / "owner").exists()
