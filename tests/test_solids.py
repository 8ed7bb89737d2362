"""Prisms as arrays and as B-rep solids: hand cases with exact volumes, areas and face counts."""
import numpy as np
import pytest

from cityseam.core.geometry import is_consistently_oriented, is_watertight, polygon_area, signed_volume
from cityseam.core.model import CitySeamError, Footprint, Polyhedron
from cityseam.union.solids import (
    polyhedron_area,
    polyhedron_to_solid,
    polyhedron_volume,
    prism,
    prism_solid,
    prism_volume,
    shape_to_polyhedra,
)


def square(x0, y0, s):
    return np.array([[x0, y0], [x0 + s, y0], [x0 + s, y0 + s], [x0, y0 + s]], dtype=float)


def fp(shell, base=0.0, top=10.0, holes=(), fid="a"):
    return Footprint(fid=fid, building_id=fid, shell=np.asarray(shell, float),
                     holes=[np.asarray(h, float) for h in holes], base=base, top=top)


COURTYARD = fp(square(0, 0, 10), 0.0, 5.0, holes=[square(3, 3, 4)[::-1]])  # 100 - 16 = 84 m^2
L_SHAPE = fp([[0, 0], [6, 0], [6, 2], [2, 2], [2, 5], [0, 5]], 0.0, 3.0)  # 6*2 + 2*3 = 18 m^2


def test_prism_cube_arrays_exact():
    p = prism(fp(square(0, 0, 2), 1.0, 3.0))
    assert p.vertices.shape == (8, 3)
    assert len(p.faces) == 6  # bottom, top, 4 walls
    assert np.allclose(p.vertices[:4, 2], 1.0) and np.allclose(p.vertices[4:, 2], 3.0)
    tri = p.triangles()
    assert len(tri) == 12
    assert is_watertight(tri) and is_consistently_oriented(tri)
    assert signed_volume(p.vertices, tri) == pytest.approx(8.0, abs=1e-12)
    assert polyhedron_volume(p) == pytest.approx(8.0, abs=1e-12)
    assert polyhedron_area(p) == pytest.approx(24.0, abs=1e-12)
    # bottom faces down, top up
    from cityseam.core.geometry import face_normal
    assert np.allclose(face_normal(p.vertices[p.faces[0][0]]), [0, 0, -1])
    assert np.allclose(face_normal(p.vertices[p.faces[1][0]]), [0, 0, 1])
    # first wall: edge (0,0)->(2,0), outward -y
    assert np.allclose(face_normal(p.vertices[p.faces[2][0]]), [0, -1, 0])


def test_prism_z0_shift():
    p = prism(fp(square(0, 0, 1), 0.0, 2.0), z0=100.0)
    assert p.vertices[:, 2].min() == 100.0 and p.vertices[:, 2].max() == 102.0


def test_prism_courtyard_arrays():
    p = prism(COURTYARD)
    assert len(p.faces) == 2 + 4 + 4
    assert len(p.faces[0]) == 2 and len(p.faces[1]) == 2  # bottom and top carry the hole loop
    tri = p.triangles()
    assert is_watertight(tri) and is_consistently_oriented(tri)
    assert signed_volume(p.vertices, tri) == pytest.approx(84.0 * 5.0, abs=1e-9)
    assert prism_volume(COURTYARD) == pytest.approx(420.0, abs=1e-12)
    # area: 2 * 84 (caps) + 40 * 5 (outer walls) + 16 * 5 (courtyard walls)
    assert polyhedron_area(p) == pytest.approx(168.0 + 200.0 + 80.0, abs=1e-9)


@pytest.mark.parametrize("f, volume, nfaces, area", [
    (fp(square(0, 0, 2), 1.0, 3.0), 8.0, 6, 24.0),
    (L_SHAPE, 54.0, 8, 2 * 18.0 + 22.0 * 3.0),
    (COURTYARD, 420.0, 10, 448.0),
    (fp([[0, 0], [4, 0], [0, 3]], 5.0, 6.0), 6.0, 5, 2 * 6.0 + 12.0 * 1.0),
])
def test_prism_solid_exact(Part, f, volume, nfaces, area):
    s = prism_solid(f)
    assert s.ShapeType == "Solid" and s.isValid()
    assert s.Volume == pytest.approx(volume, rel=1e-12)
    assert s.Area == pytest.approx(area, rel=1e-12)
    assert len(s.Faces) == nfaces == len(prism(f).faces)
    bb = s.BoundBox
    assert (bb.ZMin, bb.ZMax) == pytest.approx((f.base, f.top))


@pytest.mark.parametrize("f", [fp(square(0, 0, 2), 1.0, 3.0), L_SHAPE, COURTYARD])
def test_polyhedron_to_solid_round_trip(Part, f):
    p = prism(f)
    s = polyhedron_to_solid(p)
    assert s.isValid() and s.Volume == pytest.approx(prism_volume(f), rel=1e-12)
    assert len(s.Faces) == len(p.faces)
    assert len(s.Edges) == len(p.vertices) // 2 * 3  # ring edges at bottom, top, and the verticals
    back = shape_to_polyhedra(s)
    assert len(back) == 1
    q = back[0]
    assert len(q.vertices) == len(p.vertices) and len(q.faces) == len(p.faces)
    tri = q.triangles()
    assert is_watertight(tri) and is_consistently_oriented(tri)
    assert signed_volume(q.vertices, tri) == pytest.approx(prism_volume(f), rel=1e-12)
    assert polyhedron_area(q) == pytest.approx(s.Area, rel=1e-12)


def test_shape_to_polyhedra_holes_are_clockwise(Part):
    q = shape_to_polyhedra(prism_solid(COURTYARD))[0]
    from cityseam.core.geometry import face_normal
    caps = [f for f in q.faces if len(f) == 2]
    assert len(caps) == 2
    for face in caps:
        n_outer = face_normal(q.vertices[face[0]])
        n_hole = face_normal(q.vertices[face[1]])
        assert np.dot(n_outer, n_hole) == pytest.approx(-1.0)


def test_inverted_polyhedron_is_oriented(Part):
    p = prism(L_SHAPE)
    inverted = Polyhedron(p.vertices, [[loop[::-1] for loop in face] for face in p.faces])
    assert polyhedron_volume(inverted) == pytest.approx(-54.0)
    s = polyhedron_to_solid(inverted)
    assert s.isValid() and s.Volume == pytest.approx(54.0)


def test_open_polyhedron_is_rejected(Part):
    p = prism(fp(square(0, 0, 1)))
    with pytest.raises(CitySeamError):
        polyhedron_to_solid(Polyhedron(p.vertices, p.faces[:-1]))


def test_bad_footprints_are_rejected():
    with pytest.raises(CitySeamError, match="not above"):
        prism(fp(square(0, 0, 1), 5.0, 5.0))
    with pytest.raises(CitySeamError, match="vertices"):
        prism(fp([[0, 0], [1, 0]]))


@pytest.mark.parametrize("f", [fp(square(0, 0, 2), 1.0, 3.0), L_SHAPE, COURTYARD, fp(square(0, 0, 1), 0.0005, 2.0)])
def test_closed_forms_agree_with_the_arrays(f):
    from cityseam.union.solids import ground_outlines, prism_area, prism_ground_outlines
    p = prism(f)
    assert prism_area(f) == pytest.approx(polyhedron_area(p), rel=1e-12)
    a = prism_ground_outlines(f, 0.0, 0.001)
    b = ground_outlines([p], 0.0, 0.001)
    assert len(a) == len(b) == (1 + len(f.holes) if f.base <= 0.001 else 0)
    for x, y in zip(a, b):
        assert np.array_equal(x, y)
    assert prism_ground_outlines(fp(square(0, 0, 1), 0.5, 2.0), 0.0, 0.001) == []


def test_prism_solid_checks(Part):
    s = prism_solid(COURTYARD, check=True)
    assert s.isValid() and s.Volume == pytest.approx(420.0)
    # a clockwise shell still gives an upward face and a positive volume
    cw = fp(square(0, 0, 2)[::-1], 0.0, 1.0)
    assert prism_solid(cw, check=True).Volume == pytest.approx(4.0)
    # a "hole" outside the shell: the face is not the polygon the footprint claims
    with pytest.raises(CitySeamError, match="invalid"):
        prism_solid(fp(square(0, 0, 10), 0.0, 1.0, holes=[square(20, 0, 2)[::-1]]), check=True)
    # without the full checks the same courtyard prism comes out the same
    assert prism_solid(COURTYARD).Volume == pytest.approx(420.0)


def test_zero_area_triangles_are_split_away():
    from cityseam.union.solids import _flip_degenerate
    V = np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0], [2, 1, 0], [0, 1, 0]], dtype=float)
    # an ear clipper's answer with the zero-area ear (0, 1, 2) over the collinear vertex 1
    t = np.array([[0, 1, 2], [0, 2, 3], [0, 3, 4]])
    out = _flip_degenerate(V, t, 1e-9)
    assert sorted(map(tuple, out.tolist())) == [(0, 1, 3), (0, 3, 4), (1, 2, 3)]
    assert is_consistently_oriented(out)
    # the degenerate triangle's own (meaningless) orientation does not matter
    out2 = _flip_degenerate(V, np.array([[0, 2, 1], [0, 2, 3], [0, 3, 4]]), 1e-9)
    assert sorted(map(tuple, out2.tolist())) == [(0, 1, 3), (0, 3, 4), (1, 2, 3)]


def test_polyhedron_triangles_quads():
    from cityseam.union.solids import polyhedron_triangles
    V = np.array([[0, 0, 0], [4, 0, 0], [4, 4, 0], [3, 1, 0], [0, 0, 1], [1, 0, 1], [2, 0, 1], [2, 1, 1]], float)
    dart = np.array([0, 1, 2, 3])        # concave at vertex 3: the (0, 2) split would fold outside
    collinear = np.array([4, 5, 6, 7])   # vertex 5 on the edge 4-6: a zero-area split must not appear
    t = polyhedron_triangles(Polyhedron(V, [[dart], [collinear]]))
    a, b, c = V[t[:, 0]], V[t[:, 1]], V[t[:, 2]]
    z = np.cross(b - a, c - a)[:, 2] / 2
    assert np.all(z > 0)
    assert z.sum() == pytest.approx(4.0 + 1.0)
    assert set(t[:2].ravel()) <= set(dart) and set(t[2:].ravel()) <= set(collinear)  # face order kept
    # every prism: walls are convex quads, and the whole prism stays watertight
    for f in (L_SHAPE, COURTYARD):
        tt = polyhedron_triangles(prism(f))
        assert is_watertight(tt) and signed_volume(prism(f).vertices, tt) == pytest.approx(prism_volume(f))


# ---- faces meeting themselves at a point: a hole touching the outer loop at one vertex ----------

def _low_and_tall(low, tall, form):
    """The union of a low prism (0..1 m) and a tall one (1..2 m) standing on its roof, as a Polyhedron
    whose roof face at 1 m has the tall footprint as a hole touching the roof's outer loop at one point.

    form "two vertices": the roof's outer loop and hole each have their own vertex at that point (as
    the walk writes it); "one vertex": both loops use one index; "one loop": the hole is written into
    the outer loop, which passes the point twice.
    """
    a, b = prism(fp(low, 0.0, 1.0)), prism(fp(tall, 1.0, 2.0))
    na = len(a.vertices)
    V = np.concatenate([a.vertices, b.vertices])
    hole = b.faces[0][0] + na  # the tall prism's bottom loop: clockwise seen from above
    roof = a.faces[1][0]
    faces = [a.faces[0]] + [f for f in a.faces[2:]] + [[lp + na for lp in f] for f in b.faces[1:]]
    i = next(k for k, v in enumerate(roof.tolist()) if any(np.array_equal(V[v], V[h]) for h in hole))
    j = next(k for k, h in enumerate(hole.tolist()) if np.array_equal(V[h], V[roof[i]]))
    if form == "two vertices":
        faces.append([roof, hole])
        return Polyhedron(V, faces)
    same = int(hole[j])
    faces = [[np.where(lp == same, roof[i], lp) for lp in f] for f in faces]
    hole = np.where(hole == same, roof[i], hole)
    if form == "one vertex":
        faces.append([roof, hole])
    else:
        h = np.roll(hole, -j)  # starts at the shared vertex
        faces.append([np.concatenate([roof[:i + 1], h[1:], roof[i:i + 1], roof[i + 1:]])])
    return Polyhedron(V, faces)


L_LOW = [[0, 0], [4, 0], [4, 2], [2, 2], [2, 4], [0, 4]]   # 12 m^2, reflex corner (2, 2)
BOX_IN_CORNER = square(1, 1, 1)                           # 1 m^2, its corner (2, 2) on L_LOW's corner
SQUARE_LOW = [[0, 0], [2, 0], [4, 0], [4, 4], [0, 4]]      # 16 m^2, (2, 0) on its bottom edge
DIAMOND = [[2, 0], [3, 1], [2, 2], [1, 1]]                 # 2 m^2, apex (2, 0) on SQUARE_LOW's edge


@pytest.mark.parametrize("form", ["two vertices", "one vertex", "one loop"])
@pytest.mark.parametrize("low, tall, volume, area, nverts", [
    # 12 x 1 + 1 x 1; bottom 12 + roof 11 + top 1 + L walls 16 x 1 + box walls 4 x 1
    (L_LOW, BOX_IN_CORNER, 13.0, 44.0, 19),
    # 16 x 1 + 2 x 1; bottom 16 + roof 14 + top 2 + square walls 16 x 1 + diamond walls 4 sqrt(2) x 1
    (SQUARE_LOW, DIAMOND, 18.0, 48.0 + 4.0 * np.sqrt(2.0), 17),
])
def test_a_roof_whose_hole_touches_its_outline_at_a_vertex_gives_a_valid_solid(Part, form, low, tall, volume, area,
                                                                                 nverts):
    p = _low_and_tall(low, tall, form)
    assert polyhedron_volume(p) == pytest.approx(volume, rel=1e-12)
    assert polyhedron_area(p) == pytest.approx(area, rel=1e-12)
    s = polyhedron_to_solid(p)
    assert s.isValid() and s.Shells[0].isClosed()
    assert s.Volume == pytest.approx(volume, rel=1e-12)
    assert s.Area == pytest.approx(area, rel=1e-12)
    assert len(s.Vertexes) == nverts  # the touching point is one OCC vertex
    assert len(s.Faces) == len(p.faces)
    low_area, tall_area = polygon_area(np.asarray(low, float)), polygon_area(np.asarray(tall, float))
    roofs = [f for f in s.Faces if len(f.Wires) == 2]
    assert len(roofs) == 1 and roofs[0].Area == pytest.approx(low_area - tall_area, rel=1e-12)


def test_vertices_are_merged_only_within_one_face():
    from cityseam.union.solids import coincident_face_vertices
    p = _low_and_tall(L_LOW, BOX_IN_CORNER, "two vertices")
    canon = coincident_face_vertices(p)
    moved = np.flatnonzero(canon != np.arange(len(p.vertices)))
    assert len(moved) == 1 and np.array_equal(p.vertices[moved[0]], p.vertices[canon[moved[0]]])
    # two cubes touching at a corner (no face holds both copies of (1, 1, 1)): nothing is merged
    a, b = prism(fp(square(0, 0, 1), 0.0, 1.0)), prism(fp(square(1, 1, 1), 1.0, 2.0))
    two = Polyhedron(np.concatenate([a.vertices, b.vertices]),
                     a.faces + [[lp + len(a.vertices) for lp in f] for f in b.faces])
    assert np.array_equal(coincident_face_vertices(two), np.arange(16))


def test_a_loop_through_a_point_twice_is_cut_into_simple_loops():
    from cityseam.union.solids import simple_face_loops
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 1, 0], [2, 2, 0], [1, 2, 0]], float)
    n = np.array([0.0, 0.0, 1.0])
    # two unit squares meeting at (1, 1): two lobes, two faces
    lobes = simple_face_loops(V, [np.array([0, 1, 2, 4, 5, 6, 2, 3])], n)
    assert sorted(sorted(g[0].tolist()) for g in lobes) == [[0, 1, 2, 3], [2, 4, 5, 6]]
    assert all(len(g) == 1 for g in lobes)
    # simple loops are returned as they are
    loops = [np.array([0, 1, 2, 3])]
    assert simple_face_loops(V, loops, n) == [loops]
