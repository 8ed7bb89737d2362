"""Qt statistics per group, histograms, report.html, and the surface writers (STL/OBJ/VTU round trips)."""
import math
import os

import numpy as np
import pytest

from cityseam.core.model import Surface
from cityseam.export.quality_report import render_surface, write_histograms, write_report_html
from cityseam.export.surface import read_stl_ascii, write_obj, write_stl, write_surface, write_vtu
from cityseam.surface.quality import qt_statistics, triangle_kinds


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
    html_path = write_report_html(outdir, s, rep,
                                  {"features": 7, "used": 5, "rejected": 2, "reasons": {"no height": 2}})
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
    assert sum(line.startswith("v ") for line in lines) == 12
    assert [line for line in lines if line.startswith("g ")] == ["g terrain", "g building_x"]
    assert lines[-1] == "f 10 11 12"
    p = write_vtu(s, os.path.join(outdir, "s.vtu"))
    m = meshio.read(p)
    assert m.cells[0].data.shape == (4, 3)
    assert list(m.cell_data["patch"][0]) == [0, 0, 1, 1]
    assert m.cell_data["qt"][0][0] == pytest.approx(1.0)
    assert open(os.path.join(outdir, "s.patches.txt")).read().split() == ["0", "terrain", "1", "building_x"]


def test_write_surface_all_formats_with_offset(outdir):
    s = tiny_surface()
    paths = write_surface(s, outdir, formats=["stl", "obj", "vtu"], offset=np.array([1000.0, 2000.0, 0.0]))
    assert [os.path.basename(p) for p in paths] == ["surface.stl", "surface.obj", "surface.vtu"]
    solids = read_stl_ascii(paths[0])
    assert solids["terrain"][0][0] == pytest.approx([1000.0, 2000.0, 0.0])
    with pytest.raises(KeyError):
        write_surface(s, outdir, formats=["ply"])


def test_the_default_surface_formats_are_binary_stl_and_vtu_with_progress_sizes(outdir):
    s = tiny_surface()
    calls = []
    paths = write_surface(s, outdir, progress=lambda m, f: calls.append((m, f)))
    assert [os.path.basename(p) for p in paths] == ["surface_binary.stl", "surface.vtu"]
    assert os.path.getsize(paths[0]) == 84 + 50 * 4
    assert [f for _, f in calls] == [0.0, 0.5, 0.5, 1.0]
    assert calls[1][0].startswith("export: surface_binary.stl 0.0 MB in ") and "MB/s" in calls[1][0]


def many_patch_surface(k=7):
    """A strip of 2k triangles over 2k + 2 vertices, patch i on triangles i and k + i (each patch in
    two separate runs), and a patch with no triangles: the grouping writers' hard case."""
    x = np.arange(k + 1, dtype=float) * 1.25
    V = np.concatenate([np.stack([x, np.zeros_like(x), x * 0.5], 1), np.stack([x, np.ones_like(x), x * 0.5 + 0.1], 1)])
    F = np.array([[i, i + 1, k + 1 + i] for i in range(k)] + [[i + 1, k + 2 + i, k + 1 + i] for i in range(k)])
    patch = np.concatenate([np.arange(k), np.arange(k)])
    names = ["terrain"] + [f"b{i}" for i in range(1, k)] + ["empty"]
    return Surface(vertices=V, faces=F, patch=patch, patch_names=names)


def test_binary_stl_holds_every_triangle_in_order_as_float32_with_its_kind(outdir):
    from cityseam.core.model import Frame
    from cityseam.export.surface import read_stl_binary, write_stl_binary

    s = many_patch_surface()
    off = np.array([100.0, 200.0, 3.0])
    p = write_stl_binary(s, os.path.join(outdir, "b.stl"), offset=off, frame=Frame("x", "EPSG:32619", (5.0, 6.0)),
                         chunk=3)
    header, rec = read_stl_binary(p)
    assert os.path.getsize(p) == 84 + 50 * len(s.faces) and len(rec) == len(s.faces)
    assert header.startswith(b"CitySeam surface m, local x=X-5.0 y=Y-6.0") and len(header) == 80
    assert np.array_equal(rec["v"], (s.vertices[s.faces] + off).astype(np.float32))
    assert list(rec["attr"]) == [int(p != 0) for p in s.patch]
    a, b, c = (s.vertices[s.faces[:, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    assert np.allclose(rec["normal"], n / np.linalg.norm(n, axis=1)[:, None], atol=1e-7)


def test_obj_writes_one_group_per_patch_with_its_triangles_in_surface_order(outdir):
    s = many_patch_surface()
    p = write_obj(s, os.path.join(outdir, "m.obj"), chunk=2)
    groups, cur, verts = {}, None, []
    for line in open(p).read().splitlines():
        w = line.split()
        if w[0] == "v":
            verts.append([float(x) for x in w[1:]])
        elif w[0] == "g":
            cur = groups.setdefault(w[1], [])
        elif w[0] == "f":
            cur.append([int(x) - 1 for x in w[1:]])
    assert np.array_equal(np.array(verts), s.vertices)
    assert list(groups) == [n for n in s.patch_names if n != "empty"]
    for i, name in enumerate(s.patch_names[:-1]):
        assert groups[name] == s.faces[s.patch == i].tolist()


def test_ascii_stl_by_patch_groups_every_patch_however_the_chunks_fall(outdir):
    s = many_patch_surface()
    solids = read_stl_ascii(write_stl(s, os.path.join(outdir, "m.stl"), groups="patch", chunk=2))
    assert list(solids) == [n for n in s.patch_names if n != "empty"]
    for i, name in enumerate(s.patch_names[:-1]):
        assert np.allclose(solids[name], s.vertices[s.faces[s.patch == i]], rtol=1e-9, atol=0)


def test_vtu_reads_back_in_meshio_with_exact_points_cells_and_cell_data(outdir):
    import meshio

    from cityseam.core.geometry import triangle_quality

    s = many_patch_surface()
    off = np.array([0.5, -1.0, 2.0])
    m = meshio.read(write_vtu(s, os.path.join(outdir, "m.vtu"), offset=off, chunk=4))
    assert np.array_equal(m.points, s.vertices + off)
    assert np.array_equal(m.cells_dict["triangle"], s.faces)
    assert np.array_equal(m.cell_data["patch"][0], s.patch) and m.cell_data["patch"][0].dtype == np.int32
    assert np.array_equal(m.cell_data["qt"][0], triangle_quality(s.vertices, s.faces))


# ---- the picture of the surface (render_surface): both engines, hand cases whose answer is known

ENGINES = ["native", "matplotlib"]
LIGHT = np.array([-0.4, 0.5, 0.77]) / math.sqrt(0.4 ** 2 + 0.5 ** 2 + 0.77 ** 2)
UP_SHADE = 0.35 + 0.65 * LIGHT[2]  # a triangle facing straight up
TERRAIN, WALL, ROOF = np.array([0.55, 0.62, 0.36]), np.array([0.78, 0.78, 0.80]), np.array([0.80, 0.45, 0.35])


def coverage(img):
    """Pixels covered by black triangles on white, partly covered pixels in part."""
    return float((255.0 - img.astype(float)).mean(axis=2).sum() / 255.0)


def read_png(path):
    import matplotlib.image as mpimg

    return np.rint(mpimg.imread(path)[..., :3] * 255).astype(int)


@pytest.mark.parametrize("engine", ENGINES)
def test_one_triangle_covers_its_projected_area(engine):
    from cityseam.export.quality_report import draw_triangles

    # legs 80 and 60 px along the axes: 2400 px^2
    img = draw_triangles(np.array([10.0, 90, 10]), np.array([10.0, 10, 70]), np.zeros(3), [[0, 1, 2]], [[0, 0, 0]],
                         100, 80, engine=engine)
    assert img.shape == (80, 100, 3) and img.dtype == np.uint8
    assert coverage(img) == pytest.approx(2400, rel=0.01)
    assert (img[12:20, 12:60] == 0).all()  # inside, clear of the edges
    assert (img[:9] == 255).all() and (img[:, :9] == 255).all() and (img[71:] == 255).all()
    assert (img[60:70, 60:90] == 255).all()  # beyond the hypotenuse
    # triangles at odd positions and angles (either winding): the area of each, to 2 %
    rng = np.random.default_rng(5)
    for _ in range(5):
        p = rng.uniform(5, 95, size=(3, 2))
        area = 0.5 * abs(np.cross(p[1] - p[0], p[2] - p[0]))
        if area < 500:
            continue
        img = draw_triangles(p[:, 0], p[:, 1], np.zeros(3), [[0, 1, 2]], [[0, 0, 0]], 100, 100, engine=engine)
        assert coverage(img) == pytest.approx(area, rel=0.02)


def test_triangles_sharing_edges_leave_no_crack_and_no_overlap():
    from cityseam.export.quality_report import draw_triangles

    # a fan of 12 triangles around (50.3, 49.7), radius 40 (no mesh lines): a regular 12-gon of area 3 r^2
    a = np.linspace(0, 2 * np.pi, 13)[:-1]
    px, py = np.r_[50.3, 50.3 + 40 * np.cos(a)], np.r_[49.7, 49.7 + 40 * np.sin(a)]
    F = [[0, 1 + k, 1 + (k + 1) % 12] for k in range(12)]
    grey = np.full((12, 3), 0.5)
    img = draw_triangles(px, py, np.zeros(13), F, grey, 100, 100, engine="native", edge_px=0.0)
    inner = (np.hypot(np.arange(100)[None, :] + 0.5 - 50.3, np.arange(100)[:, None] + 0.5 - 49.7) < 37)
    assert (img[inner] == 128).all()  # every sample of a pixel drawn once: not lighter (a crack), not darker
    black = draw_triangles(px, py, np.zeros(13), F, np.zeros((12, 3)), 100, 100, engine="native", edge_px=0.0)
    assert coverage(black) == pytest.approx(3 * 40 ** 2, rel=0.005)
    # a square split along its diagonal at whole pixels: the diagonal runs through sample centres,
    # which the tie rule gives to exactly one of the two triangles
    sq_x, sq_y = np.array([10.0, 40, 40, 10]), np.array([10.0, 10, 40, 40])
    for F2 in ([[0, 1, 2], [0, 2, 3]], [[2, 1, 0], [3, 2, 0]]):  # either winding
        img = draw_triangles(sq_x, sq_y, np.zeros(4), F2, np.full((2, 3), 0.5), 50, 50, engine="native", edge_px=0.0)
        assert (img[10:40, 10:40] == 128).all() and (img[:10] == 255).all() and (img[40:] == 255).all()


def test_mesh_lines_darken_the_edges_only():
    from cityseam.export.quality_report import EDGE_SHADE, draw_triangles

    sq_x, sq_y = np.array([10.0, 40, 40, 10]), np.array([10.0, 10, 40, 40])
    img = draw_triangles(sq_x, sq_y, np.zeros(4), [[0, 1, 2], [0, 2, 3]], np.full((2, 3), 0.8), 50, 50,
                         engine="native", edge_px=0.5).astype(int)
    diagonal = np.array([img[k, k, 0] for k in range(12, 38)])
    assert (diagonal == round(204 * EDGE_SHADE)).all()  # every sample of a diagonal pixel is within 0.5 px
    assert img[30, 15, 0] == 204 and img[15, 30, 0] == 204  # away from every edge
    assert img[10, 25, 0] < 204 and img[25, 39, 0] < 204  # the outline too


@pytest.mark.parametrize("engine", ENGINES)
@pytest.mark.parametrize("near_first", [True, False])
def test_the_nearer_triangle_hides_the_farther(engine, near_first):
    from cityseam.export.quality_report import draw_triangles

    # A (red, depth 1): x, y >= 10, x + y <= 70; B (blue, depth 5): x, y >= 20, x + y <= 110
    px = np.array([10.0, 60, 10, 20, 90, 20])
    py = np.array([10.0, 10, 60, 20, 20, 90])
    depth = np.array([1.0, 1, 1, 5, 5, 5])
    F, col = np.array([[0, 1, 2], [3, 4, 5]]), np.array([[1.0, 0, 0], [0, 0, 1.0]])
    if not near_first:
        F, col = F[::-1], col[::-1]
    img = draw_triangles(px, py, depth, F, col, 100, 100, engine=engine).astype(int)
    red, blue = [255, 0, 0], [0, 0, 255]
    assert (img[25:32, 25:32] == red).all()   # both: the nearer
    assert (img[22:28, 60:75] == blue).all()  # B alone
    assert (img[12:18, 12:18] == red).all()   # A alone


def test_crossing_triangles_are_resolved_per_sample():
    from cityseam.export.quality_report import draw_triangles

    # two squares over x, y in [10, 90]: A (red) tilted in depth from 0 at x = 10 to 10 at x = 90,
    # B (blue) at depth 5: they cross at x = 50; no order of whole triangles can draw this
    px = np.array([10.0, 90, 90, 10] * 2)
    py = np.array([10.0, 10, 90, 90] * 2)
    depth = np.array([0.0, 10, 10, 0, 5, 5, 5, 5])
    F = [[0, 1, 2], [0, 2, 3], [4, 5, 6], [4, 6, 7]]
    col = [[1.0, 0, 0]] * 2 + [[0, 0, 1.0]] * 2
    img = draw_triangles(px, py, depth, F, col, 100, 100, engine="native", edge_px=0.0).astype(int)
    assert (img[15:85, 12:49] == [255, 0, 0]).all()
    assert (img[15:85, 51:88] == [0, 0, 255]).all()


def stacked(roof_up: bool):
    """Terrain triangle facing up at z = 0 under a building triangle of the same footprint at z = 10,
    facing up (roof_up) or down."""
    V = np.array([[0, 0, 0], [10, 0, 0], [0, 10, 0], [0, 0, 10], [10, 0, 10], [0, 10, 10]], dtype=float)
    F = np.array([[0, 1, 2], [3, 4, 5] if roof_up else [3, 5, 4]])
    return Surface(vertices=V, faces=F, patch=np.array([0, 1]), patch_names=["terrain", "building_x"])


def main_colour(img):
    """The median colour of the pixels that are not white (a uniform triangle: its colour)."""
    return np.median(img[(img < 250).any(axis=2)], axis=0)


@pytest.mark.parametrize("engine", ENGINES)
def test_back_faces_are_culled_and_colours_are_shaded(engine, outdir):
    from cityseam.export.quality_report import view_projection

    # seen from straight above: the building triangle facing up hides the terrain; facing down it is culled
    for roof_up, expect in ((True, ROOF), (False, TERRAIN)):
        s = stacked(roof_up)
        assert len(view_projection(s, elevation=90.0)[3]) == (2 if roof_up else 1)
        p = render_surface(s, os.path.join(outdir, f"stack{roof_up}.png"), elevation=90.0, size=(2, 2), dpi=50,
                           engine=engine)
        img = read_png(p)
        assert img.shape == (100, 100, 3)
        assert main_colour(img) == pytest.approx(255 * expect * UP_SHADE, abs=2)
    # a wall facing south seen from the south, away from the light (shade 0.35), and a roof facing
    # the light (shade 1)
    wall = Surface(vertices=np.array([[0, 0, 0], [10, 0, 0], [0, 0, 10]], float), faces=np.array([[0, 1, 2]]),
                   patch=np.array([1]), patch_names=["terrain", "b"])
    u = np.cross(LIGHT, [1, 0, 0])
    v = np.cross(LIGHT, u)
    tilted = Surface(vertices=np.array([[0, 0, 5], 10 * u + [0, 0, 5], 10 * v + [0, 0, 5]]),
                     faces=np.array([[0, 1, 2]]), patch=np.array([1]), patch_names=["terrain", "b"])
    for s, az, el, expect in ((wall, 180.0, 0.0, 255 * WALL * 0.35), (tilted, 225.0, 60.0, 255 * ROOF)):
        assert np.cross(*(s.vertices[1:] - s.vertices[0])) @ (LIGHT if s is tilted else [0, -1, 0]) > 0
        p = render_surface(s, os.path.join(outdir, "one.png"), azimuth=az, elevation=el, size=(2, 2), dpi=50,
                           engine=engine)
        assert main_colour(read_png(p)) == pytest.approx(expect, abs=2)


@pytest.fixture(scope="module")
def small_city():
    """A real surface: build_surface with two prism buildings on a slope."""
    from cityseam.core.model import Building, Footprint
    from cityseam.core.tolerances import Tolerances
    from cityseam.surface import build_surface
    from cityseam.union.solids import prism, prism_volume

    class Slope:
        report = {"resolution_m": 5.0}

        def sample(self, xy):
            return 50.0 - 0.02 * np.asarray(xy, float).reshape(-1, 2)[:, 0]

    bs = []
    for bid, shell, top in (("a", [[0, 0], [20, 0], [20, 10], [0, 10]], 30.0),
                            ("b", [[40, 0], [70, 0], [70, 30], [40, 30]], 12.0)):
        fp = Footprint(fid=bid, building_id=bid, shell=np.array(shell, float), holes=[], base=0.0, top=top)
        bs.append(Building(bid=bid, members=[bid], polyhedra=[prism(fp)], volume=prism_volume(fp), area=0.0,
                           engine="hand", bottom_outlines=[np.c_[fp.shell, np.zeros(len(fp.shell))]]))
    box = np.array([[-60.0, -60.0], [130.0, -60.0], [130.0, 90.0], [-60.0, 90.0]])
    S, _ = build_surface(bs, Slope(), box, {"near_edge": 2.0, "max_edge": 20.0, "grading": 0.3},
                         {"ground_reference": "min"}, Tolerances())
    return S


def test_render_surface_on_a_real_surface_both_engines_agree(small_city, outdir):
    imgs = {}
    for engine in ENGINES:
        p = render_surface(small_city, os.path.join(outdir, f"{engine}.png"), engine=engine)
        img = read_png(p)
        assert img.shape == (770, 1100, 3)  # 10 x 7 in at 110 dpi
        assert (img[:5] == 255).all() and (img[:, :5] == 255).all()  # a white margin
        ys, xs = np.nonzero((img < 250).any(axis=2))
        # fitted: the surface spans the width or the height inside the 22 px margin
        assert (xs.min() <= 23 and xs.max() >= 1076) or (ys.min() <= 23 and ys.max() >= 746)
        imgs[engine] = img
    a, b = imgs["native"], imgs["matplotlib"]
    assert (np.abs(a - b).max(axis=2) <= 24).mean() > 0.97  # the same picture, up to edges and seams
    assert not [f for f in os.listdir(outdir) if ".part" in f]


def test_the_pictures_uint8_colours_are_the_bytes_the_rasteriser_makes_of_the_float_ones():
    from cityseam.export.quality_report import view_projection

    s = many_patch_surface()
    *_, F, col = view_projection(s, chunk=3)
    *_, F8, col8 = view_projection(s, chunk=3, rgb8=True)
    assert np.array_equal(F, F8) and len(F) > 0 and col8.dtype == np.uint8
    assert np.array_equal(col8, np.rint(np.clip(col.astype(np.float64), 0, 1) * 255).astype(np.uint8))
