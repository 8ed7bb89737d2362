"""Qt statistics per group, histograms, report.html, and the surface writers (STL/OBJ/VTU round trips)."""
import math
import os

import numpy as np
import pytest

from cityseam.model import Surface
from cityseam.quality import qt_statistics, render_surface, triangle_kinds, write_histograms, write_report_html
from cityseam.surface_io import read_stl_ascii, write_obj, write_stl, write_surface, write_vtu


def tiny_surface():
    """Terrain: one equilateral and one right isosceles triangle; building: a wall and a roof triangle."""
    s3 = math.sqrt(3.0)
    V = np.array([
        [0, 0, 0], [2, 0, 0], [1, s3, 0],          # equilateral (Qt 1), terrain
        [3, 0, 0], [4, 0, 0], [3, 1, 0],            # right isosceles (Qt 2(sqrt2 - 1)), terrain
        [5, 0, 0], [6, 0, 0], [5, 0, 1],            # vertical wall, right isosceles
        [5, 2, 3], [7, 2, 3], [6, 2 + s3, 3],       # roof, equilateral
    ], dtype=float)
    F = np.arange(12).reshape(4, 3)
    return Surface(vertices=V, faces=F, patch=np.array([0, 0, 1, 1]), patch_names=["terrain", "building_x"])


def test_qt_statistics_by_group_match_hand_values():
    s = tiny_surface()
    right = 2 * (math.sqrt(2) - 1)
    assert list(triangle_kinds(s)) == [0, 0, 1, 2]
    st = qt_statistics(s)
    assert st["count"] == 4
    assert st["mean"] == pytest.approx((1 + right + right + 1) / 4)
    assert st["min"] == pytest.approx(right)
    assert st["terrain"]["mean"] == pytest.approx((1 + right) / 2)
    assert st["walls"]["count"] == 1 and st["walls"]["mean"] == pytest.approx(right)
    assert st["roofs"]["count"] == 1 and st["roofs"]["mean"] == pytest.approx(1.0)
    assert st["buildings"]["count"] == 2 and st["below_0_3"] == 0


def test_histograms_picture_and_report_html(outdir):
    import matplotlib.image as mpimg

    s = tiny_surface()
    paths = write_histograms(s, outdir)
    assert [os.path.basename(p) for p in paths] == ["qt_histogram.png", "qt_histogram_groups.png"]
    for p in paths:
        img = mpimg.imread(p)
        assert img.shape[0] > 100 and img.shape[1] > 100
    pic = render_surface(s, os.path.join(outdir, "surface.png"))
    assert mpimg.imread(pic).std() > 0  # not a blank image
    rep = {"triangles": 4, "boundary_loops": 1, "self_intersections": 0, "degenerate": 0, "qt": qt_statistics(s)}
    html_path = write_report_html(outdir, s, rep, {"features": 7, "used": 5, "rejected": 2, "reasons": {"no height": 2}})
    text = open(html_path, encoding="utf-8").read()
    for needle in ("qt_histogram.png", "qt_histogram_groups.png", "surface.png", "Footprint accounting",
                   "reasons.no height", "boundary_loops"):
        assert needle in text
    assert not [f for f in os.listdir(outdir) if ".part" in f]  # atomic writes left nothing behind


def test_stl_one_solid_per_group_round_trip(outdir):
    s = tiny_surface()
    p = write_stl(s, os.path.join(outdir, "s.stl"))
    solids = read_stl_ascii(p)
    assert list(solids) == ["terrain", "buildings"]
    assert solids["terrain"].shape == (2, 3, 3) and solids["buildings"].shape == (2, 3, 3)
    assert np.allclose(solids["buildings"][1], s.vertices[9:12], atol=1e-6)
    p2 = write_stl(s, os.path.join(outdir, "p.stl"), groups="patch")
    assert list(read_stl_ascii(p2)) == ["terrain", "building_x"]
    # facet normals follow the vertex order (right-hand rule)
    first = open(p).read().splitlines()[1].split()
    assert [float(x) for x in first[2:5]] == pytest.approx([0, 0, 1])


def test_obj_groups_and_vtu_cell_data(outdir):
    import meshio

    s = tiny_surface()
    p = write_obj(s, os.path.join(outdir, "s.obj"))
    lines = open(p).read().splitlines()
    assert sum(l.startswith("v ") for l in lines) == 12
    assert [l for l in lines if l.startswith("g ")] == ["g terrain", "g building_x"]
    assert lines[-1] == "f 10 11 12"
    p = write_vtu(s, os.path.join(outdir, "s.vtu"))
    m = meshio.read(p)
    assert m.cells[0].data.shape == (4, 3)
    assert list(m.cell_data["patch"][0]) == [0, 0, 1, 1]
    assert m.cell_data["qt"][0][0] == pytest.approx(1.0)
    assert open(os.path.join(outdir, "s.patches.txt")).read().split() == ["0", "terrain", "1", "building_x"]


def test_write_surface_all_formats_with_offset(outdir):
    s = tiny_surface()
    paths = write_surface(s, outdir, offset=np.array([1000.0, 2000.0, 0.0]))
    assert [os.path.basename(p) for p in paths] == ["surface.stl", "surface.obj", "surface.vtu"]
    solids = read_stl_ascii(paths[0])
    assert solids["terrain"][0][0] == pytest.approx([1000.0, 2000.0, 0.0])
    with pytest.raises(KeyError):
        write_surface(s, outdir, formats=["ply"])
