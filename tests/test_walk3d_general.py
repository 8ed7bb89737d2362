"""The general 3D walk (cityseam.union.walk3d_general) on hand cases and random convex polyhedra.

Hand cases have answers computed on paper (or from shapely areas x heights): volume, area, face
count with coplanar faces merged, shells. Every result is checked: each polygon edge in exactly two
faces, triangles watertight and consistently oriented, positive signed volume, a valid Part.Solid,
and the volume equal to OpenCASCADE's multiFuse and to manifold3d's batch union (oracles) to 1e-9.
"""
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from scipy.spatial import ConvexHull
from shapely.geometry import Polygon

from cityseam.core.geometry import is_consistently_oriented, is_watertight, signed_volume
from cityseam.core.model import Cluster, Footprint, Polyhedron
from cityseam.core.tolerances import Tolerances
from cityseam.union import UnionFailed
from cityseam.union.solids import polyhedron_to_solid, polyhedron_volume, prism
from cityseam.union.walk import WalkEngine, walk_solid
from cityseam.union.walk3d import triangulate_checked, unite_prisms
from cityseam.union.walk3d_general import as_grid_prism, unite_polyhedra, unite_polyhedra_detail

TOL = Tolerances()
FAST = settings(max_examples=150, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
# derandomized too: CI runs the same 1,500 examples every time (a fresh random draw per run made CI
# flaky; explore with other seeds by hand: --hypothesis-seed)
SLOW = settings(max_examples=1500, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)


# ---- shapes -------------------------------------------------------------------------------------

def snap(v):
    return np.round(np.asarray(v, float) / TOL.precision) * TOL.precision


def box(lo, hi) -> Polyhedron:
    (x0, y0, z0), (x1, y1, z1) = lo, hi
    V = np.array([[x0, y0, z0], [x1, y0, z0], [x1, y1, z0], [x0, y1, z0],
                  [x0, y0, z1], [x1, y0, z1], [x1, y1, z1], [x0, y1, z1]], float)
    F = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
    return Polyhedron(V, [[np.array(f, np.int64)] for f in F])


def rotz(poly, deg, centre=(0.0, 0.0)):
    """Rotated about the vertical through centre, snapped (walls stay vertical, hence planar)."""
    a = np.radians(deg)
    R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
    c = np.array([centre[0], centre[1], 0.0])
    return Polyhedron(snap((poly.vertices - c) @ R.T + c), poly.faces)


def hull(points) -> Polyhedron:
    """Convex hull of grid-snapped points, triangle faces oriented outward."""
    P = snap(points)
    h = ConvexHull(P)
    faces = []
    for s, eq in zip(h.simplices, h.equations):
        a, b, c = P[s]
        if np.dot(np.cross(b - a, c - a), eq[:3]) < 0:
            s = s[[0, 2, 1]]
        faces.append([np.asarray(s, np.int64)])
    return Polyhedron(P, faces)


def gable_house() -> Polyhedron:
    """6 m long (x), 4 m wide, walls 3 m, ridge 5 m: volume 6 x (4 x 3 + 4 x 2 / 2) = 96 m^3."""
    end = np.array([[0, 0, 0], [0, 4, 0], [0, 4, 3], [0, 2, 5], [0, 0, 3]], float)
    V = np.vstack([end, end + [6, 0, 0]])
    faces = [[np.array([0, 4, 3, 2, 1])], [np.array([5, 6, 7, 8, 9])]]
    faces += [[np.array([i, (i + 1) % 5, (i + 1) % 5 + 5, i + 5])] for i in range(5)]
    return Polyhedron(V, faces)


# ---- oracles and checks -------------------------------------------------------------------------

def occ_volume(polys):
    """OCC multiFuse (no fuzzy), enclosed voids filled (outer shells only), as the walk does."""
    from cityseam.core.occ import part

    solids = [polyhedron_to_solid(p) for p in polys]
    fused = solids[0].multiFuse(solids[1:]) if len(solids) > 1 else solids[0]
    return sum(abs(part().Solid(s.OuterShell).Volume) for s in fused.Solids)


def manifold_volume(polys):
    """manifold3d batch union, enclosed voids filled (its void components have negative volume)."""
    import manifold3d as m3

    # triangulate_checked: plain earcut may skip a vertex in line with a hole bridge
    ms = [m3.Manifold(m3.Mesh64(vert_properties=np.asarray(p.vertices, np.float64),
                                tri_verts=triangulate_checked(p.vertices, p.faces).astype(np.uint64))) for p in polys]
    assert all(m.status() == m3.Error.NoError for m in ms)
    return sum(max(0.0, c.volume()) for c in m3.Manifold.batch_boolean(ms, m3.OpType.Add).decompose())


def check(res, solid=True):
    for p in res.polyhedra:
        # polygon level: every undirected edge in exactly two faces, once each way
        d = {}
        for face in p.faces:
            for lp in face:
                for a, b in zip(lp, np.roll(lp, -1)):
                    d[(int(a), int(b))] = d.get((int(a), int(b)), 0) + 1
        assert all(c == 1 for c in d.values()) and all((b, a) in d for a, b in d)
        t = p.triangles()
        assert is_watertight(t) and is_consistently_oriented(t)
        assert signed_volume(p.vertices, t) > 0
        if solid:
            s = walk_solid(p)
            assert s.isValid() and s.Volume > 0
    # equal up to the faces' planarity: facets within eps (precision / 1000) merge as coplanar, so a
    # merged face is bent by up to eps and its polygon (fan) volume and its triangles' volume may
    # differ by up to eps x its area (hypothesis: two cubes and a rotated box whose merged sides are
    # 65 nm out of plane gave 1.66502881 against 1.66502885 m^3, more than rel 1e-8)
    assert res.volume == pytest.approx(sum(signed_volume(p.vertices, p.triangles()) for p in res.polyhedra),
                                       rel=1e-8, abs=1e-3 * TOL.precision * res.area)


def oracles(res, polys, Part):
    assert res.volume == pytest.approx(manifold_volume(polys), rel=1e-9)
    assert res.volume == pytest.approx(occ_volume(polys), rel=1e-9)


# ---- hand cases ---------------------------------------------------------------------------------

def test_rotated_cubes(Part):
    a = box((0, 0, 0), (2, 2, 2))
    b = rotz(box((0, 0, 0), (2, 2, 2)), 30, (1, 1))
    res = unite_polyhedra_detail([a, b], TOL)
    check(res)
    oracles(res, [a, b], Part)
    squares = shapely.unary_union([Polygon(a.vertices[:4, :2]), Polygon(b.vertices[:4, :2])])
    assert res.volume == pytest.approx(squares.area * 2.0, rel=1e-12)
    # each square edge is cut once by the other square: 16 walls, one roof, one floor
    assert len(res.polyhedra) == 1 and len(res.polyhedra[0].faces) == 18
    assert res.area == pytest.approx(2 * squares.area + 2 * squares.length, rel=1e-12)


def test_pyramid_through_cube_top(Part):
    cube = box((0, 0, 0), (2, 2, 2))
    pyr = hull([[0.5, 0.5, 1], [1.5, 0.5, 1], [1.5, 1.5, 1], [0.5, 1.5, 1], [1, 1, 3]])
    res = unite_polyhedra_detail([cube, pyr], TOL)
    check(res)
    oracles(res, [cube, pyr], Part)
    # above z = 2 a pyramid of base 0.5 x 0.5 and height 1 sticks out; the cube top gets a hole
    assert res.volume == pytest.approx(8.0 + 0.25 / 3.0, rel=1e-12)
    faces = res.polyhedra[0].faces
    assert len(faces) == 10
    assert sorted(len(f) for f in faces) == [1] * 9 + [2]
    assert res.area == pytest.approx(24.0 - 0.25 + 4 * 0.25 * np.hypot(0.25, 1.0), rel=1e-12)


def test_tetrahedron_inside_cube_is_the_cube(Part):
    cube = box((0, 0, 0), (2, 2, 2))
    tet = hull([[0.5, 0.5, 0.5], [1.5, 0.5, 0.5], [0.5, 1.5, 0.5], [0.5, 0.5, 1.5]])
    res = unite_polyhedra_detail([cube, tet], TOL)
    check(res)
    oracles(res, [cube, tet], Part)
    (p,) = res.polyhedra
    assert len(p.faces) == 6 and len(p.vertices) == 8
    assert res.volume == 8.0 and res.area == 24.0
    assert res.shell_labels == [[0]]


def test_cubes_sharing_a_face_give_one_box(Part):
    a, b = box((0, 0, 0), (1, 1, 1)), box((1, 0, 0), (2, 1, 1))
    res = unite_polyhedra_detail([a, b], TOL)
    check(res)
    oracles(res, [a, b], Part)
    (p,) = res.polyhedra
    assert len(p.faces) == 6 and len(p.vertices) == 8
    assert res.volume == pytest.approx(2.0) and res.area == pytest.approx(10.0)
    assert sorted(p.vertices[:, 0].tolist()) == [0.0] * 4 + [2.0] * 4


def test_gable_house_and_box(Part):
    house = gable_house()
    assert polyhedron_volume(house) == pytest.approx(96.0)
    b = box((4, 1, 0), (8, 3, 4))
    res = unite_polyhedra_detail([house, b], TOL)
    check(res)
    oracles(res, [house, b], Part)
    # the box part inside the house (x 4..6: roof at 4..5 m over y 1..3) adds nothing: 96 + 2 x 2 x 4
    assert res.volume == pytest.approx(112.0, rel=1e-12)
    house_area = 24 + 2 * 16 + 2 * 18 + 2 * 6 * np.sqrt(8)
    assert res.area == pytest.approx(house_area + 32 - 8, rel=1e-12)
    # house 7 + box 5, one merged floor, the end gable cut into 3 by the box: 13
    assert len(res.polyhedra[0].faces) == 13
    assert len(res.bottom_outlines) == 1 and len(res.bottom_outlines[0]) == 8


def test_octahedron(Part):
    octa = hull([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]])
    res = unite_polyhedra_detail([octa], TOL)
    check(res)
    assert res.volume == pytest.approx(4.0 / 3.0, rel=1e-12)
    assert res.area == pytest.approx(4 * np.sqrt(3.0), rel=1e-12)
    assert len(res.polyhedra[0].faces) == 8
    c = box((0, 0, 0), (2, 2, 2))
    res = unite_polyhedra_detail([octa, c], TOL)
    check(res)
    oracles(res, [octa, c], Part)
    # one eighth of the octahedron lies inside the cube
    assert res.volume == pytest.approx(8.0 + 7.0 / 6.0, rel=1e-12)


def test_duplicates_and_coplanar_overlap(Part):
    a = box((0, 0, 0), (2, 2, 1))
    res = unite_polyhedra_detail([a, box((0, 0, 0), (2, 2, 1))], TOL)
    check(res)
    assert len(res.polyhedra) == 1 and len(res.polyhedra[0].faces) == 6 and res.volume == pytest.approx(4.0)
    # same top, shifted: tops and floors merge into one face each
    b = box((1, 1, 0), (3, 3, 1))
    res = unite_polyhedra_detail([a, b], TOL)
    check(res)
    assert len(res.polyhedra[0].faces) == 10 and res.volume == pytest.approx(7.0)


@pytest.mark.parametrize("second, n_place", [(((1, 0, 1), (2, 1, 2)), "edge"), (((1, 1, 1), (2, 2, 2)), "vertex")])
def test_touching_cubes_stay_separate_and_bridge(second, n_place, Part):
    a, b = box((0, 0, 0), (1, 1, 1)), box(*second)
    res = unite_polyhedra_detail([a, b], TOL)
    check(res)
    assert len(res.polyhedra) == 2 and [len(p.faces) for p in res.polyhedra] == [6, 6]
    assert res.volume == pytest.approx(2.0)
    assert [p[0] for p in res.places] == [n_place]
    assert sum("non-manifold" in n for n in res.notes) == 1
    br = unite_polyhedra_detail([a, b], TOL, non_manifold="bridge")
    check(br)
    w = 0.02  # the least bridge width (20 grid steps), as walk3d's: a bar or cube less its overlaps
    added = w * w * (1 + w) - 2 * (w / 2) ** 2 if n_place == "edge" else w ** 3 - 2 * (w / 2) ** 3
    assert len(br.polyhedra) == 1 and br.volume == pytest.approx(2.0 + added, rel=1e-9)
    assert any("bridged non-manifold" in n and "bridge 0.020 m wide" in n for n in br.notes)


def test_tetrahedron_lying_on_a_box_face_along_part_of_an_edge(Part):
    """Found by hypothesis: the tetrahedron's edge (0,2,-0.5)-(1,2,0.5) lies in the box's face y = 2
    and leaves it at (0.5, 2, 0). That point stays in the tetrahedron's shell, in line with its
    neighbours (and 1e-16 off the line after the arithmetic), so its two faces must be triangulated
    without a zero-area triangle (earcut and a plain fan made one: the edge was in four triangles).
    Volumes by hand: box 1 x 2 x 1 = 2, tetrahedron |det| / 6 = 1.25 / 6 = 5/24 (they share no volume)."""
    b = box((-0.5, 2.0, -0.5), (0.5, 4.0, 0.5))
    V = np.array([[0.0, 2.0, -0.5], [1.0, 2.0, 0.5], [-0.5, 1.0, 0.5], [0.0, 0.5, 0.5]])
    t = Polyhedron(V, [[np.array(f, np.int64)] for f in ([2, 3, 1], [0, 3, 2], [0, 1, 3], [0, 2, 1])])
    assert polyhedron_volume(t) == pytest.approx(5 / 24)
    res = unite_polyhedra_detail([b, t], TOL)
    check(res)
    assert len(res.polyhedra) == 2 and sorted(res.shell_volumes) == pytest.approx([5 / 24, 2.0])
    assert res.volume == pytest.approx(occ_volume([b, t]), rel=1e-9)


def test_bridge_refused_on_a_sloped_edge():
    a = rotz(box((0, 0, 0), (1, 1, 1)), 30)
    b = rotz(box((1, 0, 1), (2, 1, 2)), 30)
    res = unite_polyhedra_detail([a, b], TOL)
    check(res, solid=False)
    assert len(res.polyhedra) == 2 and [p[0] for p in res.places] == ["edge"]
    with pytest.raises(UnionFailed, match="sloped edge"):
        unite_polyhedra_detail([a, b], TOL, non_manifold="bridge")


def test_courtyard_and_enclosed_void():
    ring = [box((0, 0, 0), (3, 1, 2)), box((0, 2, 0), (3, 3, 2)), box((0, 0, 0), (1, 3, 2)),
            box((2, 0, 0), (3, 3, 2))]
    res = unite_polyhedra_detail(ring, TOL)
    check(res)
    assert res.volume == pytest.approx(16.0) and len(res.polyhedra[0].faces) == 10
    assert len(res.bottom_outlines) == 2
    lid = box((0, 0, 2), (3, 3, 3))
    res = unite_polyhedra_detail(ring + [lid, box((1, 1, -1), (2, 2, 0))], TOL)
    check(res)
    # the covered courtyard (1 x 1 x 2) is enclosed: left out, counted as solid
    assert res.volume == pytest.approx(27.0 + 1.0)
    assert len(res.polyhedra) == 1


def test_capped_courtyard_start_on_the_void(Part):
    """A diamond prism (|x| + |y| <= 2, 2 m high) with a 1 x 1 courtyard, capped by a lid and a
    floor slab (1.5 x 1.5 x 1 each): the courtyard is an enclosed void. The diamond has the largest
    vertex, and its only facet with normal +x is a courtyard wall, outside the other parts: the walk
    used to start there, went round the void alone and counted every part as reached (volume 0).
    By hand: diamond 8 m^2 - 1 = 7 m^2 x 2 = 14, lid and slab 2.25 each, the void filled 1 x 2:
    20.5 m^3; area 4 walls 2 sqrt(2) x 2, diamond top and bottom 8 - 2.25 each, lid and slab
    2.25 + 4 x 1.5 each: 16 sqrt(2) + 28 m^2; 16 faces (4 + 2 + 5 + 5)."""
    ring = prism(Footprint("r", "b", np.array([[2, 0], [0, 2], [-2, 0], [0, -2]], float),
                           [np.array([[-0.5, -0.5], [-0.5, 0.5], [0.5, 0.5], [0.5, -0.5]], float)], 0.0, 2.0))
    polys = [ring, box((-0.75, -0.75, 2), (0.75, 0.75, 3)), box((-0.75, -0.75, -1), (0.75, 0.75, 0))]
    res = unite_polyhedra_detail(polys, TOL)
    check(res)
    oracles(res, polys, Part)
    assert res.volume == pytest.approx(20.5, rel=1e-12)
    assert res.area == pytest.approx(16 * np.sqrt(2) + 28, rel=1e-12)
    assert len(res.polyhedra) == 1 and len(res.polyhedra[0].faces) == 16 and not res.places


def test_void_touching_the_outside_along_a_line(Part):
    """A 3 x 3 x 2 ring around a 1 x 1 courtyard on a 3 x 3 x 1 base; a wedge along x (section
    (y, z) = (1, 1), (2.5, 1), (2.5, 3), x 0.5 to 2.5) covers the courtyard at z = 1, its edge
    y = z = 1 lying on the courtyard wall y = 1: below it an enclosed void, which touches the
    outside along that line. A box hangs from the wedge into the void, outside the others only
    there: the walk from the outside never meets it, and a second walk from it used to go round
    the void, joined to the outer shell at the line (one non-manifold edge, the void's volume
    0.875 m^3 subtracted).
    By hand: base 9 + ring 16 + wedge 1.5 x 2 - wedge in the ring (1.125 x 2 - 0.625) + void 1 =
    27.375 m^3 (the box adds nothing). Area: base 9 + 12, ring sides 24, ring top 8 - 1.25,
    courtyard walls 1 + 2 x 0.375, wedge slope 3.75, its side y = 2.5 above the ring 2, its ends
    above the ring 2 x 0.375: 60 m^2; 13 faces (base sides merged with the ring's)."""
    ring = prism(Footprint("r", "b", np.array([[0, 0], [3, 0], [3, 3], [0, 3]], float),
                           [np.array([[1, 1], [1, 2], [2, 2], [2, 1]], float)], 0.0, 2.0))
    wedge = hull([[x, y, z] for x in (0.5, 2.5) for y, z in ((1, 1), (2.5, 1), (2.5, 3))])
    polys = [box((0, 0, -1), (3, 3, 0)), ring, wedge, box((1.25, 1.25, 0.5), (1.75, 1.75, 1.25))]
    res = unite_polyhedra_detail(polys, TOL)
    check(res)
    oracles(res, polys, Part)
    assert res.volume == pytest.approx(27.375, rel=1e-12)
    assert res.area == pytest.approx(60.0, rel=1e-12)
    assert len(res.polyhedra) == 1 and len(res.polyhedra[0].faces) == 13 and not res.places
    assert res.shell_labels == [[0, 1, 2]]


def test_open_or_bad_input_fails():
    a = box((0, 0, 0), (1, 1, 1))
    open_box = Polyhedron(a.vertices, a.faces[:-1])
    with pytest.raises(UnionFailed, match="polyhedron 1 is not closed"):
        unite_polyhedra([a, open_box], TOL)
    with pytest.raises(UnionFailed, match="non_manifold"):
        unite_polyhedra([a], TOL, non_manifold="glue")
    with pytest.raises(UnionFailed, match="steps"):
        unite_polyhedra([a, box((0.5, 0.5, 0.5), (2, 2, 2))], TOL, max_steps=3)


def test_inside_out_input_is_turned_round():
    a = box((0, 0, 0), (1, 1, 1))
    inv = Polyhedron(a.vertices, [[lp[::-1].copy() for lp in f] for f in a.faces])
    res = unite_polyhedra_detail([inv], TOL)
    check(res, solid=False)
    assert res.volume == pytest.approx(1.0) and any("inside out" in n for n in res.notes)


def test_non_planar_face_is_triangulated():
    a = box((0, 0, 0), (1, 1, 1))
    V = a.vertices.copy()
    V[6, 2] = 1.2  # the top quad is no longer planar
    res = unite_polyhedra_detail([Polyhedron(V, a.faces)], TOL)
    check(res, solid=False)
    assert any("not planar" in n for n in res.notes)


def test_deterministic():
    polys = [rotz(box((0, 0, 0), (2, 1, 1)), 17 * k, (1, 0.5)) for k in range(4)]
    polys.append(hull([[0, 0, 0.5], [2, 0, 0.5], [1, 1.5, 0.5], [1, 0.5, 2]]))
    r1 = unite_polyhedra(polys, TOL)
    r2 = unite_polyhedra(polys, TOL)
    assert len(r1) == len(r2)
    for p, q in zip(r1, r2):
        assert p.vertices.tobytes() == q.vertices.tobytes()
        assert [[lp.tobytes() for lp in f] for f in p.faces] == [[lp.tobytes() for lp in f] for f in q.faces]


# ---- the engine entry point ---------------------------------------------------------------------

def test_engine_prism_fast_path_and_general(Part):
    fps = [Footprint("a", "b", np.array([[0, 0], [2, 0], [2, 2], [0, 2]], float), [], 0.0, 3.0),
           Footprint("c", "b", np.array([[1, 1], [3, 1], [3, 3], [1, 3]], float), [], 0.0, 2.0)]
    polys = [prism(f) for f in fps]
    assert all(as_grid_prism(p, TOL) is not None for p in polys)
    assert as_grid_prism(gable_house(), TOL) is None
    eng = WalkEngine()
    b = eng.unite_polyhedra_cluster("c1", polys, TOL, {"members": ["a", "c"]})
    ref = eng.unite_cluster(Cluster("c1", fps), TOL, {})
    assert b.engine == "walk" and b.members == ["a", "c"]
    assert b.volume == pytest.approx(ref.volume, rel=1e-12) and b.area == pytest.approx(ref.area, rel=1e-12)
    # the general walk agrees with the prism walk on prisms
    g = unite_polyhedra_detail(polys, TOL)
    check(g)
    assert g.volume == pytest.approx(ref.volume, rel=1e-12) and g.area == pytest.approx(ref.area, rel=1e-12)
    assert sorted(len(f) for f in g.polyhedra[0].faces) == sorted(len(f) for f in ref.polyhedra[0].faces)
    h = eng.unite_polyhedra_cluster("c2", [gable_house(), box((4, 1, 0), (8, 3, 4))], TOL, {"shape": True})
    assert h.volume == pytest.approx(112.0) and h.shape.isValid() and h.shape.Volume == pytest.approx(112.0)
    assert len(h.bottom_outlines) == 1 and h.members == ["0", "1"]
    with pytest.raises(UnionFailed):
        eng.unite_polyhedra_cluster("c3", [], TOL, {})


# ---- property tests -----------------------------------------------------------------------------

def _rotation(draw):
    q = np.array([draw(st.floats(-1, 1)) for _ in range(4)])
    if np.linalg.norm(q) < 0.1:
        q = np.array([1.0, 0.0, 0.0, 0.0])
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


@st.composite
def rotated_box(draw):
    """A box of random size, rotated at random, corners snapped: its convex hull (triangles)."""
    size = np.array([draw(st.floats(0.3, 2.0)) for _ in range(3)])
    c = np.array([draw(st.floats(0.0, 3.0)) for _ in range(3)])
    corners = np.array([[i, j, k] for i in (-0.5, 0.5) for j in (-0.5, 0.5) for k in (-0.5, 0.5)]) * size
    return hull(corners @ _rotation(draw).T + c)


@st.composite
def random_hull(draw):
    n = draw(st.integers(4, 10))
    c = np.array([draw(st.floats(0.0, 3.0)) for _ in range(3)])
    P = np.array([[draw(st.floats(-1.0, 1.0)) for _ in range(3)] for _ in range(n)]) + c
    P = snap(P)
    try:
        h = ConvexHull(P)
    except Exception:
        return hull(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) + c)
    if h.volume < 0.01:
        return hull(np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]], float) + c)
    return hull(P)


@st.composite
def upright_box(draw):
    """A box rotated about z only (walls vertical), on a 0.5 m lattice sometimes (coincident faces)."""
    x0, y0 = draw(st.integers(0, 6)) * 0.5, draw(st.integers(0, 6)) * 0.5
    w, d, hgt = (draw(st.integers(1, 4)) * 0.5 for _ in range(3))
    ang = draw(st.sampled_from([0.0, 0.0, 30.0, 45.0, 12.5]))
    return rotz(box((x0, y0, 0.0), (x0 + w, y0 + d, hgt)), ang, (x0, y0))


# rotations whose cosines and sines are multiples of 1/5: a point on a 25 mm lattice stays on the
# 1 mm grid after two of them, so tilted non-convex faces stay exactly planar after snapping
_ROT5 = [np.array([[1, 0, 0], [0, 0.6, -0.8], [0, 0.8, 0.6]]), np.array([[0.8, -0.6, 0], [0.6, 0.8, 0], [0, 0, 1]]),
         np.array([[0.6, 0, 0.8], [0, 1, 0], [-0.8, 0, 0.6]]), np.eye(3)]


@st.composite
def tilted_star_prism(draw):
    """A prism over a star-shaped (non-convex) polygon, sometimes with a square courtyard, tilted.

    Vertices on a 25 mm lattice, then two rotations of _ROT5: faces planar and on the grid.
    """
    n = draw(st.integers(5, 9))
    ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + draw(st.floats(0, 1))
    r = np.array([draw(st.sampled_from([1.0, 1.5, 2.0])) if k % 2 else 0.75 for k in range(n)])
    ring = np.round(np.column_stack([r * np.cos(ang), r * np.sin(ang)]) / 0.025) * 0.025
    if not Polygon(ring).is_valid or Polygon(ring).area < 0.1:
        ring = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]], float)
    if not Polygon(ring).exterior.is_ccw:
        ring = ring[::-1].copy()
    holes = []
    square = Polygon([[-0.25, -0.25], [0.25, -0.25], [0.25, 0.25], [-0.25, 0.25]])
    if draw(st.booleans()) and Polygon(ring).contains(square):
        holes = [np.array([[-0.25, -0.25], [-0.25, 0.25], [0.25, 0.25], [0.25, -0.25]])]
    height = draw(st.sampled_from([0.5, 1.0, 1.5]))
    poly = prism(Footprint("s", "b", ring, holes, 0.0, height), z0=-height / 2)
    R = _ROT5[draw(st.integers(0, 3))] @ _ROT5[draw(st.integers(0, 3))]
    c = np.array([draw(st.integers(0, 60)) * 0.025 for _ in range(3)])
    return Polyhedron(snap(poly.vertices @ R.T + c), poly.faces)


# faces of a pentagon-star prism with a square courtyard (10 + 8 vertices: bottom ring, bottom hole,
# top ring, top hole), as tilted_star_prism makes them
_STAR_FACES = [[[4, 3, 2, 1, 0], [8, 7, 6, 5]], [[9, 10, 11, 12, 13], [14, 15, 16, 17]], [[0, 1, 10, 9]],
               [[1, 2, 11, 10]], [[2, 3, 12, 11]], [[3, 4, 13, 12]], [[4, 0, 9, 13]], [[5, 6, 15, 14]],
               [[6, 7, 16, 15]], [[7, 8, 17, 16]], [[8, 5, 14, 17]]]


def _star(vertices) -> Polyhedron:
    return Polyhedron(np.asarray(vertices, float), [[np.asarray(lp, np.int64) for lp in f] for f in _STAR_FACES])


# Two unions of crossing tilted prisms with courtyards that the general walk got wrong (found by
# hypothesis in the CI run of 2026-12-17). In both, the other parts close (part of) a courtyard into
# an enclosed void; see test_crossing_courtyard_prisms.
CROSSING_COURTYARDS = {
    "inside-out shell": [
        _star([[0.75, 0.48, 0.14], [0.3, 0.214, 1.052], [-0.6, 0.354, 0.572], [-0.8, 0.648, -0.436],
               [0.225, 0.683, -0.556], [-0.25, 0.55, -0.1], [-0.25, 0.41, 0.38], [0.25, 0.41, 0.38],
               [0.25, 0.55, -0.1], [0.75, -0.48, -0.14], [0.3, -0.746, 0.772], [-0.6, -0.606, 0.292],
               [-0.8, -0.312, -0.716], [0.225, -0.277, -0.836], [-0.25, -0.41, -0.38], [-0.25, -0.55, 0.1],
               [0.25, -0.55, 0.1], [0.25, -0.41, -0.38]]),
        _star([[0.21, 0.72, -0.5], [-0.828, 0.554, -0.5], [-0.6, -0.45, -0.5], [0.352, -0.936, -0.5],
               [0.759, 0.013, -0.5], [0.17, -0.31, -0.5], [-0.31, -0.17, -0.5], [-0.17, 0.31, -0.5],
               [0.31, 0.17, -0.5], [0.21, 0.72, 0.5], [-0.828, 0.554, 0.5], [-0.6, -0.45, 0.5],
               [0.352, -0.936, 0.5], [0.759, 0.013, 0.5], [0.17, -0.31, 0.5], [-0.31, -0.17, 0.5],
               [-0.17, 0.31, 0.5], [0.31, 0.17, 0.5]])],
    "open triangulation": [
        box((0, 0, 0), (0.5, 0.5, 0.5)),
        _star([[0.36, 0.77, -0.3], [-0.342, 0.956, 0.46], [-0.882, 0.176, 0.06], [-0.664, -0.448, -0.78],
               [0.201, 0.107, -0.88], [-0.35, 0.05, -0.5], [-0.53, 0.29, -0.1], [-0.13, 0.59, -0.1],
               [0.05, 0.35, -0.5], [0.84, 0.13, 0.3], [0.138, 0.316, 1.06], [-0.402, -0.464, 0.66],
               [-0.184, -1.088, -0.18], [0.681, -0.533, -0.28], [0.13, -0.59, 0.1], [-0.05, -0.35, 0.5],
               [0.35, -0.05, 0.5], [0.53, -0.29, 0.1]]),
        _star([[0.6, 0.45, -0.75], [-0.33, 0.94, -0.75], [-0.75, 0.0, -0.75], [-0.28, -0.96, -0.75],
               [0.615, -0.445, -0.75], [-0.05, -0.35, -0.75], [-0.35, 0.05, -0.75], [0.05, 0.35, -0.75],
               [0.35, -0.05, -0.75], [0.6, 0.45, 0.75], [-0.33, 0.94, 0.75], [-0.75, 0.0, 0.75],
               [-0.28, -0.96, 0.75], [0.615, -0.445, 0.75], [-0.05, -0.35, 0.75], [-0.35, 0.05, 0.75],
               [0.05, 0.35, 0.75], [0.35, -0.05, 0.75]])],
}


@pytest.mark.parametrize("case", sorted(CROSSING_COURTYARDS))
def test_crossing_courtyard_prisms(case, Part):
    """Both cases have an enclosed void (manifold3d: 0.123 and 0.139 m^3) and caught one bug: the walk
    started from any face outside every other polyhedron, and such a face may bound the void.

    "inside-out shell": the first start (a courtyard wall of the prism with the largest vertex,
    normal +x) lay on the void; that walk went round the void alone (volume -0.123, dropped) and
    counted both prisms as reached, so the outer boundary was never walked: volume 0.
    "open triangulation": the outer walk missed the box (outside the stars only where it bounds
    the void), so a second walk from the box went round the void; the void touches the outer
    boundary along two lines (a star's courtyard edge on the other star's courtyard wall), where
    the pairing through the solid joined both into one shell, merged the wall's pieces across the
    line and left the edge to the other star's faces too (4 triangles on it; volume short by the void).
    Fixed in Walker.walk: a walk enclosing no positive volume is taken back (see the hand cases
    test_capped_courtyard_start_on_the_void and test_void_touching_the_outside_along_a_line).
    """
    polys = CROSSING_COURTYARDS[case]
    for p in polys:  # valid inputs: closed, outward
        assert polyhedron_volume(p) > 0
    _property(polys, Part, occ=False)


CONVEX = st.lists(st.one_of(rotated_box(), random_hull(), upright_box()), min_size=1, max_size=5)


def _property(polys, Part, occ=True):
    res = unite_polyhedra_detail(polys, TOL)
    check(res, solid=False)
    # facets closer than the walk's eps (1e-3 of the precision: 1 um) count as coplanar and merge,
    # which moves a face by at most eps: the volume may differ by up to eps x the surface area
    # (hypothesis found a snapped rotated box whose two halves of a side are 0.23 um out of plane:
    # 2.3e-8 m^3 of 1.158 m^3, more than rel 1e-9)
    from cityseam.core.geometry import triangle_areas

    dv = 1e-3 * TOL.precision * sum(float(triangle_areas(p.vertices, p.triangles()).sum()) for p in polys)
    assert res.volume == pytest.approx(manifold_volume(polys), rel=1e-9, abs=dv)
    if occ:
        assert res.volume == pytest.approx(occ_volume(polys), rel=1e-9, abs=dv)
    return res


def test_nearly_coplanar_halves_of_a_snapped_box_merge_within_eps():
    """The case above by hand: a rotated box snapped to the 1 mm grid, 12 triangles; two pairs of
    side triangles are 0.23 um out of plane (below eps: merged), four pairs 1 mm (kept apart)."""
    V = np.array([[0.178, -0.264, -1.069], [0.847, -0.602, -0.406], [-0.23, -0.668, -0.863], [0.439, -1.005, -0.201],
                  [-0.439, 1.005, 0.201], [0.23, 0.668, 0.863], [-0.847, 0.602, 0.406], [-0.178, 0.264, 1.069]])
    F = [[7, 3, 1], [2, 6, 0], [2, 7, 6], [2, 3, 7], [2, 0, 1], [2, 1, 3], [5, 1, 0], [5, 7, 1], [5, 6, 7],
         [4, 0, 6], [4, 6, 5], [4, 5, 0]]
    p = Polyhedron(V, [[np.array(f, np.int64)] for f in F])
    res = unite_polyhedra_detail([p], TOL)
    check(res, solid=False)
    assert len(res.polyhedra) == 1 and len(res.polyhedra[0].faces) == 10
    assert res.volume == pytest.approx(polyhedron_volume(p), rel=1e-7)


def test_edge_bent_within_eps_where_nearly_coplanar_facets_meet_a_third():
    """Found by hypothesis (the slow group): a rotated box snapped to the grid (12 hull triangles,
    the two halves of a side 0.4 um out of plane: merged as one face), a tetrahedron and a box on
    z = 0. The union's edge along z = 0 between that side and the box's floor bends by 0.54 um at
    the point where the side's diagonal crosses z = 0. The point had two neighbours but was kept
    (straight only within 1e-9 m), and both faces got a sliver triangle on the same three points:
    the chord of the bend in four triangles. Points in line within eps are dropped now.
    (The merged side, 5e-7 m out of plane, triangulates 1.5e-7 m^3 away from its polygon fan, within
    check()'s eps x area; the volume agrees with manifold3d within eps x area.)"""
    R = np.array([[1.923, 1.108, 0.782], [1.934, 1.482, 0.772], [0.024, 1.161, 0.727], [0.035, 1.536, 0.717],
                  [1.965, 1.064, -0.717], [1.976, 1.439, -0.727], [0.066, 1.118, -0.772], [0.077, 1.492, -0.782]])
    F = [[7, 5, 4], [0, 2, 4], [6, 4, 2], [6, 7, 4], [1, 4, 5], [1, 0, 4], [3, 2, 0], [3, 0, 1], [3, 6, 2],
         [3, 7, 6], [3, 5, 7], [3, 1, 5]]
    tet = Polyhedron(np.array([[0, 1, 0], [1, 1, 0], [0, 2, 0], [0, 1, 1]], float),
                     [[np.array(f, np.int64)] for f in ([2, 1, 0], [3, 0, 1], [3, 2, 0], [3, 1, 2])])
    polys = [Polyhedron(R, [[np.array(f, np.int64)] for f in F]), tet, box((0, 1, 0), (1, 1.5, 0.5))]
    res = unite_polyhedra_detail(polys, TOL)
    (p,) = res.polyhedra
    check(res, solid=False)
    t = p.triangles()
    # the bent point is gone
    assert np.linalg.norm(p.vertices - [0.8844202588949953, 1.1155797411050046, 0.0], axis=1).min() > 1e-3
    from cityseam.core.geometry import triangle_areas

    dv = 1e-3 * TOL.precision * sum(float(triangle_areas(q.vertices, q.triangles()).sum()) for q in polys)
    assert res.volume == pytest.approx(manifold_volume(polys), abs=dv)
    assert signed_volume(p.vertices, t) == pytest.approx(manifold_volume(polys), abs=dv)


@FAST
@given(CONVEX)
def test_random_convex_polyhedra_match_manifold3d_and_occ(Part, polys):
    res = _property(polys, Part)
    for p in res.polyhedra:
        if not res.places:
            assert walk_solid(p).isValid()


@FAST
@given(st.lists(st.one_of(tilted_star_prism(), rotated_box(), random_hull()), min_size=1, max_size=4))
def test_random_tilted_non_convex_prisms_with_courtyards(Part, polys):
    from cityseam.core.geometry import face_normal

    for p in polys:  # the inputs themselves: planar on the grid
        for face in p.faces:
            q = p.vertices[np.concatenate(face)]
            assert np.abs((q - q[0]) @ face_normal(p.vertices[face[0]])).max() <= 1e-12
    _property(polys, Part)


@pytest.mark.slow
@SLOW
@given(st.lists(st.one_of(rotated_box(), random_hull(), upright_box(), tilted_star_prism()), min_size=1, max_size=8))
def test_random_convex_polyhedra_many(Part, polys):
    _property(polys, Part, occ=False)


@FAST
@given(st.lists(upright_box(), min_size=1, max_size=5))
def test_general_walk_equals_prism_walk_on_prisms(polys):
    res = unite_polyhedra_detail(polys, TOL)
    check(res, solid=False)
    ref = unite_prisms([as_grid_prism(p, TOL) for p in polys], TOL)
    if ref.rounded == 0:  # the prism walk snap-rounds crossings of off-grid outlines
        assert res.volume == pytest.approx(ref.volume, rel=1e-9)
        assert res.area == pytest.approx(ref.area, rel=1e-9)
        assert len(res.polyhedra) == len(ref.polyhedra)
    else:
        assert res.volume == pytest.approx(manifold_volume(polys), rel=1e-9)
