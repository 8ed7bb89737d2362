"""Every mesh export is read back by its real client (OpenFOAM, Gmsh, meshio, FreeCAD, Netgen) with the patch names intact."""
import os
import re
import shutil
import subprocess

import numpy as np
import pytest

from cityseam.core.geometry import signed_volume, triangle_areas
from cityseam.export.mesh import foam_word, patch_words, write_mesh
from cityseam.export.mesh.openfoam import face_topology
from cityseam.core.model import CitySeamError, Frame
from cityseam.export.openfoam_case import foam_bashrc, foam_run
from cityseam.volume.mesh import mesh_volume

from test_volume_mesh import MESH, two_box_domain

FRAME = Frame(crs_wkt="", crs_name="EPSG:26914", origin=(634000.0, 3925000.0), epsg=26914)
PATCHES = ["terrain", "buildings", "inlet", "outlet", "side_left", "side_right", "top"]
TYPES = {"terrain": "wall", "buildings": "wall", "inlet": "patch", "outlet": "patch",
         "side_left": "symmetry", "side_right": "symmetry", "top": "symmetry"}
needs_foam = pytest.mark.skipif(foam_bashrc() is None, reason="OpenFOAM (Debian package openfoam) not installed")
needs_gmsh = pytest.mark.skipif(shutil.which("gmsh") is None, reason="gmsh (Debian package gmsh) not installed")


@pytest.fixture(scope="module")
def vm():
    _, closed = two_box_domain()
    return mesh_volume(closed, dict(MESH, optimize_steps=1))


@pytest.fixture(scope="module")
def written(vm, tmp_path_factory):
    out = str(tmp_path_factory.mktemp("mesh"))
    paths = write_mesh(vm, out, ["openfoam", "fluent", "gmsh", "vtu", "stl", "vol"], FRAME, "city")
    return out, paths


def test_face_topology_is_upper_triangular_and_oriented(vm):
    t = face_topology(vm)
    own, nei, faces = t["owner"], t["neighbour"], t["faces"]
    ni = len(nei)
    assert np.all(own[:ni] < nei)
    key = own[:ni] * (len(vm.tets) + 1) + nei
    assert np.all(np.diff(key) > 0)
    cen = vm.points[vm.tets].mean(axis=1)
    p = vm.points[faces]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    fc = p.mean(axis=1)
    # internal: normal from owner to neighbour; boundary: out of the owner cell
    assert np.all(np.einsum("ij,ij->i", n[:ni], cen[nei] - cen[own[:ni]]) > 0)
    assert np.all(np.einsum("ij,ij->i", n[ni:], fc[ni:] - cen[own[ni:]]) > 0)
    # every cell has 4 faces
    assert np.all(np.bincount(np.concatenate([own, nei]), minlength=len(vm.tets)) == 4)
    assert t["patch_count"].sum() == len(vm.bfaces)


@needs_foam
def test_openfoam_checkmesh_accepts_the_polymesh_with_our_patches(written, vm):
    out, _ = written
    case = os.path.join(out, "city_openfoam")
    r = foam_run("checkMesh", case, timeout=300)
    assert "Mesh OK." in r.stdout, r.stdout[-3000:]
    counts = dict(zip(vm.patch_names, np.bincount(vm.bpatch, minlength=len(vm.patch_names))))
    for name in PATCHES:
        m = re.search(rf"^\s+{name}\s+(\d+)\s+\d+\s+ok", r.stdout, re.M)
        assert m and int(m.group(1)) == counts[name], name
    boundary = open(os.path.join(case, "constant", "polyMesh", "boundary")).read()
    for name, typ in TYPES.items():
        assert re.search(rf"{name}\s*\{{\s*type\s+{typ};", boundary), name


def _parse_fluent(path):
    """A small reader of the ASCII Fluent mesh: zones (id -> (type, name)) and face sections."""
    text = open(path).read()
    zones = {int(m.group(1)): (m.group(2), m.group(3)) for m in re.finditer(r"\(45 \((\d+) (\S+) (\S+)\)\(\)\)", text)}
    faces = {}
    for m in re.finditer(r"\(13 \(([0-9a-f]+) ([0-9a-f]+) ([0-9a-f]+) ([0-9a-f]+) 3\)\(\n(.*?)\)\)", text, re.S):
        zid, first, last, bc = (int(m.group(i), 16) for i in range(1, 5))
        rows = np.array([[int(v, 16) for v in line.split()] for line in m.group(5).strip().splitlines()])
        assert len(rows) == last - first + 1
        faces[zid] = (bc, rows)
    nodes = re.search(r"\(10 \(1 1 ([0-9a-f]+) 1 3\)\(\n(.*?)\)\)", text, re.S)
    pts = np.array([[float(v) for v in line.split()] for line in nodes.group(2).strip().splitlines()])
    assert len(pts) == int(nodes.group(1), 16)
    return zones, faces, pts


def test_fluent_zones_types_and_orientation(written, vm):
    out, _ = written
    zones, faces, pts = _parse_fluent(os.path.join(out, "city.msh"))
    names = {name: (typ, zid) for zid, (typ, name) in zones.items()}
    assert names["fluid"][0] == "fluid" and names["interior-fluid"][0] == "interior"
    assert names["terrain"][0] == "wall" and names["buildings"][0] == "wall"
    assert names["inlet"][0] == "velocity-inlet" and names["outlet"][0] == "pressure-outlet"
    assert names["top"][0] == "symmetry" and names["side_left"][0] == "symmetry"
    counts = dict(zip(vm.patch_names, np.bincount(vm.bpatch)))
    cen = vm.points[vm.tets].mean(axis=1)
    for name in PATCHES:
        bc, rows = faces[names[name][1]]
        assert len(rows) == counts[name]
        assert np.all(rows[:, 4] == 0)
        p = pts[rows[:, :3] - 1]
        n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
        # the right-hand normal points into c0 (the domain side for boundary faces)
        assert np.all(np.einsum("ij,ij->i", n, cen[rows[:, 3] - 1] - p.mean(axis=1)) > 0)
    bc, rows = faces[names["interior-fluid"][1]]
    assert bc == 2
    p = pts[rows[:, :3] - 1]
    n = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    assert np.all(np.einsum("ij,ij->i", n, cen[rows[:, 3] - 1] - cen[rows[:, 4] - 1]) > 0)


@needs_foam
def test_fluent_file_converts_with_fluentmeshtofoam(written, tmp_path):
    out, _ = written
    case = tmp_path / "fl"
    shutil.copytree(os.path.join(out, "city_openfoam", "system"), case / "system")
    r = foam_run(f"fluentMeshToFoam {os.path.join(out, 'city.msh')}", str(case), timeout=300)
    assert r.returncode == 0, r.stdout[-2000:]
    r = foam_run("checkMesh", str(case), timeout=300)
    assert "Mesh OK." in r.stdout
    boundary = (case / "constant" / "polyMesh" / "boundary").read_text()
    for name, typ in TYPES.items():
        assert re.search(rf"{name}\s*\{{\s*type\s+{typ};", boundary), name


@needs_gmsh
def test_gmsh_reads_the_msh_and_its_physical_names(written, vm, tmp_path):
    out, _ = written
    src = os.path.join(out, "city_gmsh22.msh")
    r = subprocess.run(["gmsh", "-check", src], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0 and f"{len(vm.tets) + len(vm.bfaces)} elements" in r.stdout
    back = str(tmp_path / "re.msh")
    r = subprocess.run(["gmsh", src, "-0", "-format", "msh22", "-o", back], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr
    txt = open(back).read()
    block = txt.split("$PhysicalNames")[1].split("$EndPhysicalNames")[0].split("\n")
    got = {line.split()[2].strip('"'): int(line.split()[0]) for line in block[2:] if line.strip()}
    assert got == {**{n: 2 for n in PATCHES}, "fluid": 3}


def test_meshio_reads_the_vtu(written, vm):
    import meshio

    out, _ = written
    m = meshio.read(os.path.join(out, "city.vtu"))
    assert np.allclose(m.points, vm.points)
    tet = [c for c in m.cells if c.type == "tetra"][0].data
    tri_i = [i for i, c in enumerate(m.cells) if c.type == "triangle"][0]
    assert len(tet) == len(vm.tets) and len(m.cells[tri_i].data) == len(vm.bfaces)
    patch = m.cell_data["patch"][tri_i]
    assert np.array_equal(patch, vm.bpatch)
    assert m.cell_data["min_dihedral_deg"][0].min() > 0


def test_stl_solids_named_per_patch_and_binary_matches(written, vm):
    out, _ = written
    text = open(os.path.join(out, "city_boundary.stl")).read()
    solids = re.findall(r"^solid (\S+)$", text, re.M)
    assert solids == PATCHES
    for name in PATCHES:
        body = text.split(f"solid {name}\n")[1].split(f"endsolid {name}")[0]
        assert body.count("facet normal") == int((vm.bpatch == vm.patch_names.index(name)).sum())
    raw = open(os.path.join(out, "city_boundary_binary.stl"), "rb").read()
    n = int(np.frombuffer(raw[80:84], np.uint32)[0])
    assert n == len(vm.bfaces) and len(raw) == 84 + 50 * n
    rec = np.frombuffer(raw[84:], dtype=[("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")])
    # the binary triangles enclose the fluid volume (outward oriented) and carry the patch ids
    v = rec["v"].astype(float).reshape(-1, 3)
    f = np.arange(3 * n).reshape(-1, 3)
    assert signed_volume(v, f) == pytest.approx(vm.volumes().sum(), rel=1e-5)
    assert np.array_equal(rec["attr"], vm.bpatch)


def test_netgen_vol_has_the_elements_and_bc_names(written, vm):
    out, _ = written
    lines = open(os.path.join(out, "city.vol")).read().split("\n")
    i = lines.index("volumeelements")
    assert int(lines[i + 1]) == len(vm.tets)
    i = lines.index("surfaceelements")
    assert int(lines[i + 1]) == len(vm.bfaces)
    i = lines.index("bcnames")
    got = [lines[i + 2 + k].split()[1] for k in range(int(lines[i + 1]))]
    assert got == PATCHES


def test_step_reimports_in_freecad_with_the_fluid_volume(vm, tmp_path, Part):
    paths = write_mesh(vm, str(tmp_path), ["step"], FRAME, "city")
    shape = Part.Shape()
    shape.read(paths[0])
    assert len(shape.Solids) == 1
    assert shape.Volume == pytest.approx(vm.volumes().sum(), rel=1e-6)
    # coplanar triangles were merged: far fewer B-rep faces than boundary triangles
    assert len(shape.Faces) < len(vm.bfaces) / 2


def test_names_are_valid_openfoam_words_and_unknown_formats_fail(vm, tmp_path):
    assert foam_word("building_12#3 a/b") == "building_12_3_a_b"
    assert foam_word("7up") == "p_7up"
    assert patch_words(["a b", "a_b"]) == ["a_b", "a_b_2"]
    with pytest.raises(CitySeamError, match="unknown"):
        write_mesh(vm, str(tmp_path), ["nastran"], FRAME, "x")


def test_frame_sidecar_names_the_frame_and_patches(written):
    import json

    out, paths = written
    side = os.path.join(out, "city_mesh.frame.json")
    assert side in paths
    d = json.load(open(side))
    assert d["frame"]["origin"] == [634000.0, 3925000.0] and d["frame"]["epsg"] == 26914
    assert [p["name"] for p in d["patches"]] == PATCHES
    assert {p["name"]: p["type"] for p in d["patches"]} == TYPES


@pytest.mark.parametrize("shape, fmt", [((1001, 3), "3(%d %d %d)"), ((700, 3), "(%.10g %.10g %.10g)"), ((300, 5), "%x"),
                                        ((300, 3), "%.10e"), ((5, 4), ["%d", "%.10g", "%.10g", "%.10g"]), ((9, 1), "%d")])
def test_rows_text_is_what_savetxt_writes(shape, fmt):
    """The writers' fast row formatting gives np.savetxt's text exactly (chunk boundaries included)."""
    import io

    from cityseam.export.mesh import rows_text

    rng = np.random.default_rng(len(str(fmt)))
    rows = rng.integers(0, 10 ** 6, shape) if "%d" in str(fmt) or "%x" in str(fmt) else rng.normal(size=shape) * 1e3
    if isinstance(fmt, list):
        rows = np.column_stack([np.arange(shape[0]), rng.normal(size=(shape[0], 3))])
    buf = io.StringIO()
    np.savetxt(buf, rows, fmt=fmt)
    assert rows_text(rows, fmt) == buf.getvalue()
    from cityseam.export.mesh import format_rows
    assert "".join(format_rows(rows, fmt, chunk=7)) == buf.getvalue()
