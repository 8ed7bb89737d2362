"""Building exports read back: names, volumes, watertightness, units, determinism, atomicity."""
import os
import re
import struct

import numpy as np
import pytest
from test_union_occ import HAND, TOL, fp, okc_footprints, rect

from cityseam.core.geometry import is_consistently_oriented, is_watertight, signed_volume
from cityseam.core.model import Building, CitySeamError, Frame, Polyhedron
from cityseam.export.buildings import BUILDING_FORMATS, building_triangles, write_buildings
from cityseam.union.cluster import cluster_footprints
from cityseam.union.runner import unite
from cityseam.union.solids import polyhedron_area, prism, prism_volume

FRAME = Frame(crs_wkt="", crs_name="NAD83 / UTM zone 14N", origin=(634173.0, 3925360.0), epsg=26914)
ALL = ["step", "stl", "stl_binary", "obj", "brep"]


def hand_buildings():
    """Three buildings: a skybridge cluster (c00000), two cubes at a corner (c00001, 2 solids), a
    courtyard prism given as arrays only (shape None, as the walk engine makes them)."""
    sky = HAND["skybridge"][0]
    corner = [fp(f"k{i}", f.shell + [100.0, 0.0], f.base, f.top) for i, f in enumerate(HAND["corner"][0])]
    buildings, rep = unite(cluster_footprints(sky + corner, TOL), "occ", TOL, {})
    yard = fp("yard", rect(200, 0, 210, 10), 0, 5, holes=[rect(203, 3, 207, 7)[::-1]])
    p = prism(yard)
    buildings.append(Building(bid="court yard", members=["yard"], polyhedra=[p], volume=prism_volume(yard),
                              area=polyhedron_area(p), engine="walk"))
    return buildings


VOLUMES = {"c00000": 6300.0, "c00001": 2000.0, "court_yard": 420.0}


def read_ascii_stl(path):
    """{solid name: (vertices (n,3), triangles (m,3))}, vertices merged by their exact text."""
    out, name, index, verts, tris, cur = {}, None, {}, [], [], []
    with open(path, encoding="ascii") as fh:
        for line in fh:
            w = line.split()
            if not w:
                continue
            if w[0] == "solid":
                name, index, verts, tris = w[1], {}, [], []
            elif w[0] == "vertex":
                key = tuple(w[1:4])
                if key not in index:
                    index[key] = len(verts)
                    verts.append([float(x) for x in key])
                cur.append(index[key])
            elif w[0] == "endloop":
                tris.append(cur)
                cur = []
            elif w[0] == "endsolid":
                assert w[1] == name
                out[name] = (np.array(verts), np.array(tris, dtype=np.int64))
    return out


def read_obj(path):
    groups, order, verts, cur = {}, [], [], None
    with open(path, encoding="ascii") as fh:
        for line in fh:
            w = line.split()
            if not w or w[0] == "#":
                continue
            if w[0] == "g":
                cur = w[1]
                order.append(cur)
                groups[cur] = []
            elif w[0] == "v":
                verts.append([float(x) for x in w[1:4]])
            elif w[0] == "f":
                groups[cur].append([int(x) - 1 for x in w[1:4]])
    return np.array(verts), {g: np.array(t, dtype=np.int64) for g, t in groups.items()}, order


def read_binary_stl(path):
    with open(path, "rb") as fh:
        header = fh.read(80)
        (n,) = struct.unpack("<I", fh.read(4))
        data = np.frombuffer(fh.read(), dtype=np.dtype([("n", "<f4", (3,)), ("v", "<f4", (3, 3)), ("a", "<u2")]))
    assert len(data) == n
    return header, data


@pytest.fixture(scope="module")
def hand_out(tmp_path_factory, Part):
    d = str(tmp_path_factory.mktemp("hand"))
    buildings = hand_buildings()
    return buildings, d, write_buildings(buildings, d, ALL, FRAME, "demo")


def test_written_files(hand_out):
    _, d, paths = hand_out
    names = sorted(os.path.basename(p) for p in paths)
    assert names == ["demo_buildings.brep", "demo_buildings.frame.json", "demo_buildings.obj", "demo_buildings.step",
                     "demo_buildings.stl", "demo_buildings_binary.stl"]
    assert sorted(os.listdir(d)) == names  # no temporary files left behind


def test_ascii_stl_named_watertight_solids(hand_out):
    _, d, _ = hand_out
    solids = read_ascii_stl(os.path.join(d, "demo_buildings.stl"))
    assert list(solids) == ["c00000", "c00001", "court_yard"]
    for name, (v, t) in solids.items():
        assert signed_volume(v, t) == pytest.approx(VOLUMES[name], rel=1e-12)
    # c00000 (one solid) and the courtyard are watertight; c00001 is two cubes sharing a vertical
    # edge, so that edge is used by four triangles: each of its two shells is watertight on its own
    for name in ("c00000", "court_yard"):
        assert is_watertight(solids[name][1]) and is_consistently_oriented(solids[name][1])
    assert not is_watertight(solids["c00001"][1])


def test_per_shell_watertight(hand_out):
    buildings, _, _ = hand_out
    for b in buildings:
        for p in b.polyhedra:
            assert is_watertight(p.triangles())


def test_binary_stl(hand_out):
    buildings, d, _ = hand_out
    header, data = read_binary_stl(os.path.join(d, "demo_buildings_binary.stl"))
    assert not header.startswith(b"solid") and b"EPSG:26914" in header and b"634173.0" in header
    assert len(data) == sum(len(building_triangles(b)[1]) for b in buildings)
    v = data["v"].astype(np.float64)
    vol = np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2])).sum() / 6.0
    assert vol == pytest.approx(sum(VOLUMES.values()), rel=1e-6)


def test_obj_groups(hand_out):
    _, d, _ = hand_out
    path = os.path.join(d, "demo_buildings.obj")
    first = open(path, encoding="ascii").readline()
    assert first.startswith("# ") and "metres" in first and "634173.0" in first and "EPSG:26914" in first
    v, groups, order = read_obj(path)
    assert order == ["c00000", "c00001", "court_yard"]
    for name, t in groups.items():
        assert signed_volume(v, t) == pytest.approx(VOLUMES[name], rel=1e-12)
        assert is_consistently_oriented(t)


def test_step_names_units_and_volume(Part, hand_out):
    buildings, d, _ = hand_out
    path = os.path.join(d, "demo_buildings.step")
    text = open(path, encoding="latin-1").read()
    products = re.findall(r"PRODUCT\('([^']*)'", text)
    assert products == ["demo_buildings", "c00000", "c00001", "court yard"]
    assert "SI_UNIT(.MILLI.,.METRE.)" not in text and "SI_UNIT($,.METRE.)" in text
    assert "1970-01-01T00:00:00" in text and "634173.0" in text
    # each building is one MANIFOLD_SOLID_BREP, except c00001 (two solids touching along an edge)
    assert text.count("MANIFOLD_SOLID_BREP") == 4
    shape = Part.read(path)  # FreeCAD converts metres to its millimetres
    assert shape.isValid()
    assert len(shape.Solids) == 4
    assert shape.Volume / 1e9 == pytest.approx(sum(VOLUMES.values()), rel=1e-9)


def test_brep_round_trip(Part, hand_out):
    _, d, _ = hand_out
    shape = Part.read(os.path.join(d, "demo_buildings.brep"))
    assert shape.isValid() and len(shape.Solids) == 4
    assert shape.Volume == pytest.approx(sum(VOLUMES.values()), rel=1e-12)


def test_deterministic_bytes(Part, tmp_path):
    a, b = str(tmp_path / "a"), str(tmp_path / "b")
    write_buildings(hand_buildings(), a, ALL, FRAME, "demo")
    write_buildings(hand_buildings(), b, ALL, FRAME, "demo")
    for name in sorted(os.listdir(a)):
        with open(os.path.join(a, name), "rb") as fa, open(os.path.join(b, name), "rb") as fb:
            assert fa.read() == fb.read(), name


def test_failed_export_leaves_nothing(outdir):
    bad = Building(bid="bad", members=[], polyhedra=[Polyhedron(np.zeros((3, 3)), [[np.array([0, 1, 7])]])],
                   volume=0.0, area=0.0, engine="walk")
    with pytest.raises(IndexError):
        write_buildings([bad], outdir, ["stl"], FRAME, "demo")
    assert os.listdir(outdir) == []
    with pytest.raises(CitySeamError, match="unknown building export format"):
        write_buildings([], outdir, ["stl", "dwg"], FRAME, "demo")
    with pytest.raises(CitySeamError, match="no buildings"):
        write_buildings([], outdir, ["step"], FRAME, "demo")
    assert os.listdir(outdir) == []


def test_every_building_format_writes_its_own_file_name():
    files = [BUILDING_FORMATS.meta(f)["file_name"].format(name="demo", fmt=f) for f in BUILDING_FORMATS.names()]
    assert len(set(files)) == len(files) == 5 and "demo_buildings.frame.json" not in files


def test_okc_exports(Part, outdir):
    fps, frame = okc_footprints()
    buildings, rep = unite(cluster_footprints(fps, TOL), "occ", TOL, {})
    paths = write_buildings(buildings, outdir, ["step", "stl"], frame, "okc")
    step = [p for p in paths if p.endswith(".step")][0]
    text = open(step, encoding="latin-1").read()
    assert re.findall(r"PRODUCT\('([^']*)'", text)[1:] == [b.bid for b in buildings]
    shape = Part.read(step)
    assert len(shape.Solids) == 155 and shape.isValid()
    assert shape.Volume / 1e9 == pytest.approx(rep["volume_m3"], rel=1e-9)
    solids = read_ascii_stl([p for p in paths if p.endswith(".stl")][0])
    assert list(solids) == [b.bid for b in buildings]
    total = 0.0
    for v, t in solids.values():
        assert is_watertight(t) and is_consistently_oriented(t)
        total += signed_volume(v, t)
    assert total == pytest.approx(rep["volume_m3"], rel=1e-9)


def test_open_shell_is_exported_as_faces(Part, outdir, caplog):
    p = prism(fp("box", rect(0, 0, 1, 1), 0, 1))
    open_box = Building(bid="open", members=["box"], polyhedra=[Polyhedron(p.vertices, p.faces[:-1])],
                        volume=0.0, area=5.0, engine="walk")
    with caplog.at_level("WARNING", logger="cityseam.export.buildings"):
        paths = write_buildings([open_box], outdir, ["step"], FRAME, "demo")
    assert "exported as faces" in caplog.text
    shape = Part.read(paths[0])
    assert len(shape.Solids) == 0 and len(shape.Faces) == 5
    # a single building is written as the only product (FreeCAD makes no assembly for one object)
    assert re.findall(r"PRODUCT\('([^']*)'", open(paths[0], encoding="latin-1").read()) == ["open"]
