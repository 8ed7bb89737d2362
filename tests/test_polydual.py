"""[mesh] cells = "poly": the polyhedral dual of the tetrahedra, made by OpenFOAM's polyDualMesh."""
import json
import os
import re

import numpy as np
import pytest
from test_openfoam import CASE, skip_on_foam_sha1_bug
from test_pipeline import _okc_config
from test_volume_mesh import MESH, two_box_domain

from cityseam import config, pipeline
from cityseam.core.model import CitySeamError
from cityseam.export.mesh.openfoam import write_openfoam, write_polymesh
from cityseam.export.openfoam_case import foam_bashrc, foam_run, log_law, write_case
from cityseam.export.polydual import attach_dual, one_line_faces
from cityseam.volume.mesh import mesh_volume
from cityseam.volume.snappy import parse_checkmesh, read_boundary

needs_foam = pytest.mark.skipif(foam_bashrc() is None, reason="OpenFOAM (Debian package openfoam) not installed")
WALL_CHECKS = ("Error in face pyramids", "Max skewness")


def _flagged_faces(case: str) -> dict:
    """checkMesh in ``case``; {set name: face labels} of the faces it flags, and its figures under "check"."""
    r = foam_run("checkMesh -noFunctionObjects > log.checkMesh.test 2>&1", case)
    assert r.returncode == 0
    out = {"check": parse_checkmesh(open(os.path.join(case, "log.checkMesh.test")).read())}
    sets = os.path.join(case, "constant", "polyMesh", "sets")
    for name in (os.listdir(sets) if os.path.isdir(sets) else []):
        text = re.sub(r"//[^\n]*", "", open(os.path.join(sets, name)).read())
        body = text[text.index("}", text.index("FoamFile")) + 1:]
        m = re.search(r"(\d+)\s*\(([^)]*)\)", body, re.S)
        out[name] = np.array(m.group(2).split(), np.int64)
    return out


def _patch_of(case: str, faces: np.ndarray) -> set:
    """The patch names of boundary faces ``faces`` ("internal" for internal ones)."""
    names = set()
    patches = read_boundary(os.path.join(case, "constant", "polyMesh"))
    for f in faces:
        hit = [p["name"] for p in patches if p["startFace"] <= f < p["startFace"] + p["nFaces"]]
        names.add(hit[0] if hit else "internal")
    return names


def _cells_in_owner_note(polymesh: str) -> int:
    return int(re.search(r"nCells:\s*(\d+)", open(os.path.join(polymesh, "owner")).read()).group(1))


def test_config_refuses_poly_cells_it_cannot_make_or_would_not_write():
    okc = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "samples", "okc")
    base = {"footprints": {"path": os.path.join(okc, "OKCSmallDomainJU2003.shp"), "height_field": "AVGHT_M"}}
    with pytest.raises(config.ConfigError, match="hex-dominant"):
        config.from_dict(dict(base, mesh={"cells": "poly", "engine": "snappy"}))
    with pytest.raises(config.ConfigError, match="written only in the openfoam format"):
        config.from_dict(dict(base, mesh={"cells": "poly", "formats": ["vtu"]}, case={"enabled": False}))
    with pytest.raises(config.ConfigError, match="cells"):
        config.from_dict(dict(base, mesh={"cells": "hex"}))
    assert config.from_dict(base)["mesh"]["cells"] == "tet"


def test_one_line_faces_joins_the_faces_openfoam_splits_over_lines(tmp_path):
    path = tmp_path / "faces"
    big = list(range(100, 112))
    path.write_text("FoamFile\n{\n    class faceList;\n    object faces;\n}\n\n3\n(\n3(0 1 2)\n12\n(\n"
                    + "\n".join(map(str, big)) + "\n)\n4(5 6 7 8)\n)\n")
    assert one_line_faces(str(path)) == 3
    lines = [ln for ln in path.read_text().splitlines() if re.match(r"^\d+\(", ln)]
    assert lines == ["3(0 1 2)", "12(" + " ".join(map(str, big)) + ")", "4(5 6 7 8)"]


def test_a_mesh_without_tetrahedra_is_refused():
    class NotTets:
        polymesh_dir = "/nowhere"

    with pytest.raises(CitySeamError, match="made from tetrahedra"):
        attach_dual(NotTets(), {"cells": "poly"})


@pytest.fixture(scope="module")
def box():
    spec, closed = two_box_domain()
    vm = mesh_volume(closed, dict(MESH, engine="gmsh", optimize_steps=1))
    pm = attach_dual(vm, {"cells": "poly"})
    return spec, vm, pm


@needs_foam
def test_the_box_dual_has_one_cell_per_point_and_the_same_patches(box, tmp_path):
    spec, vm, pm = box
    assert vm.poly is pm
    assert pm.check["cells"] == len(vm.points) < len(vm.tets) / 3
    assert pm.check["cell_types"]["polyhedra"] > 0.9 * pm.check["cells"]
    write_polymesh(vm, str(tmp_path / "tet"))
    tet = [(p["name"], p["type"]) for p in read_boundary(str(tmp_path / "tet"))]
    assert [(p["name"], p["type"]) for p in read_boundary(pm.polymesh_dir)] == tet
    assert {n for n, _ in tet} == {"terrain", "buildings", "inlet", "outlet", "side_left", "side_right", "top"}
    assert pm.check["volume_m3"] == pytest.approx(float(vm.volumes().sum()), rel=1e-3)
    rep = pm.report()
    assert rep["cells_before"] == len(vm.tets) and rep["cells_after"] == pm.check["cells"]


@needs_foam
def test_checkmesh_finds_the_box_dual_sound_but_for_wall_faces(box, tmp_path):
    spec, vm, pm = box
    case = write_openfoam(vm, str(tmp_path), None, "box")[0]
    assert os.path.exists(os.path.join(case, "log.polyDualMesh"))
    got = _flagged_faces(case)
    check = got.pop("check")
    assert check["cells"] == pm.check["cells"]
    assert all(f.startswith(WALL_CHECKS) for f in check["failed_checks"]), check["failed_checks"]
    assert check["max_non_orthogonality_deg"] < 80
    for name in ("wrongOrientedFaces", "skewFaces"):
        if name in got:
            assert _patch_of(case, got[name]) <= {"buildings", "terrain"}, name


@needs_foam
def test_simplefoam_runs_on_the_box_polyhedra(box, tmp_path):
    spec, vm, pm = box
    case = write_case(vm, spec, dict(CASE, iterations=5), str(tmp_path / "openfoam"))
    assert _cells_in_owner_note(os.path.join(case, "constant", "polyMesh")) == pm.check["cells"]
    r = foam_run("./Allrun", case, timeout=600)
    log = open(os.path.join(case, "log.simpleFoam")).read()
    if r.returncode != 0:
        skip_on_foam_sha1_bug(log)
    assert r.returncode == 0, r.stdout + log[-2000:]
    assert "End" in log and "FOAM FATAL" not in log
    assert len(re.findall(r"^Time = \d+", log, re.M)) == 5


@needs_foam
def test_okc_poly_run_writes_polyhedra_for_openfoam_and_tetrahedra_elsewhere(tmp_path):
    text = open(_okc_config(tmp_path)).read()
    text = text.replace('formats = ["openfoam", "gmsh", "vtu", "stl"]', 'cells = "poly"\nformats = ["openfoam", "vtu"]')
    text = text.replace("iterations = 50", "iterations = 5")
    cfg_path = tmp_path / "okc_poly.toml"
    cfg_path.write_text(text)
    out = tmp_path / "out"
    res = pipeline.run(config.load(str(cfg_path)), str(out))
    rep = json.loads((out / "report.json").read_text())
    assert rep["status"] == "ok"
    m = rep["mesh"]
    poly = m["poly"]
    assert poly["cells_before"] == m["tetrahedra"]
    assert poly["cells_after"] < m["tetrahedra"] / 3
    assert set(poly["patches"]) == {n for n, k in m["patches"].items() if k > 0}
    assert poly["quality"]["max_non_orthogonality_deg"] < 80
    assert all(f.startswith(WALL_CHECKS) for f in poly["quality"]["failed_checks"])
    tet_names = [n for n in res.site.vmesh.patch_names if m["patches"][n] > 0]
    for case in (out / "openfoam", out / "okc_openfoam"):
        poly_dir = str(case / "constant" / "polyMesh")
        assert [p["name"] for p in read_boundary(poly_dir)] == tet_names
        assert _cells_in_owner_note(poly_dir) == poly["cells_after"]
    vtu = (out / "okc.vtu").read_text(errors="replace")[:4000]
    # the VTU keeps the tetrahedra (and the boundary triangles, as cells of their own)
    assert int(re.search(r'NumberOfCells="(\d+)"', vtu).group(1)) == m["tetrahedra"] + sum(m["patches"].values())
    got = _flagged_faces(str(out / "openfoam"))
    assert got.pop("check")["cells"] == poly["cells_after"]
    for name in ("wrongOrientedFaces", "skewFaces"):
        if name in got:
            assert _patch_of(str(out / "openfoam"), got[name]) <= {"buildings", "terrain"}, name
    r = foam_run("./Allrun", str(out / "openfoam"), timeout=900)
    if r.returncode != 0:
        skip_on_foam_sha1_bug(open(out / "openfoam" / "log.simpleFoam").read())
    assert r.returncode == 0, r.stdout


@needs_foam
def test_a_round_poly_study_gives_the_duals_side_faces_their_freestream_values(tmp_path):
    text = open(_okc_config(tmp_path)).read()
    text = text.replace("wind_from = 180.0", 'wind_from = 180.0\nshape = "round"')
    text = text.replace('formats = ["openfoam", "gmsh", "vtu", "stl"]', 'cells = "poly"\nformats = ["openfoam"]')
    text = text.replace("iterations = 50", "iterations = 5") + "[study]\nsectors = 2\n"
    cfg_path = tmp_path / "okc_round_poly.toml"
    cfg_path.write_text(text)
    out = tmp_path / "out"
    res = pipeline.run(config.load(str(cfg_path)), str(out))
    sides = {p["name"]: p["nFaces"] for p in read_boundary(str(out / "openfoam" / "constant" / "polyMesh"))}["sides"]
    assert sides == res.report["mesh"]["poly"]["patches"]["sides"] > 0
    pm, spec = res.site.vmesh.poly, res.site.spec
    topo, i = pm.face_topology(), pm.patch_names.index("sides")
    centres = topo["centres"][topo["patch_start"][i]:topo["patch_start"][i] + topo["patch_count"][i]]
    terrain = np.unique(pm.bfaces[pm.bpatch == pm.patch_names.index("terrain")])
    z_ground = spec.z_flat if spec.z_flat is not None else float(pm.points[terrain, 2].min())
    expected = log_law(centres[:, 2] - z_ground, 2.0, 10.0, 0.1)[0]
    tet = res.site.vmesh
    tet_centres = tet.points[tet.bfaces[tet.bpatch == tet.patch_names.index("sides")]].mean(axis=1)
    assert not np.allclose(np.sort(centres[:, 2]), np.sort(tet_centres[:, 2]))  # the check below can tell them apart
    for case in ("dir_000", "dir_180"):
        poly = out / "study" / case / "constant" / "polyMesh"
        assert os.path.realpath(poly) == os.path.realpath(out / "openfoam" / "constant" / "polyMesh")
        U = (out / "study" / case / "0" / "U").read_text()
        block = U[U.index("    sides\n"):]
        m = re.search(r"freestreamValue nonuniform List<vector>\s*(\d+)\s*\(([^;]*)\)\s*;", block)
        assert int(m.group(1)) == sides
        values = np.array([v.split() for v in re.findall(r"\(([^()]+)\)", m.group(2))], float)
        speeds = np.linalg.norm(values, axis=1)
        # the log law at the dual's side-face centres (not at the tetrahedra's side triangles)
        np.testing.assert_allclose(speeds, expected, rtol=1e-4, atol=1e-6)
