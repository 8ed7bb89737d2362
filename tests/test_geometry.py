"""Array geometry on hand cases with exact answers."""
import numpy as np

from cityseam.core import geometry as g


def unit_cube():
    v = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    faces = [[[0, 3, 2, 1]], [[4, 5, 6, 7]], [[0, 1, 5, 4]], [[1, 2, 6, 5]], [[2, 3, 7, 6]], [[3, 0, 4, 7]]]
    return v, faces


def test_ring_area_sign():
    sq = np.array([[0, 0], [2, 0], [2, 3], [0, 3]], float)
    assert g.ring_area(sq) == 6.0
    assert g.ring_area(sq[::-1]) == -6.0
    assert g.polygon_area(sq, [np.array([[1, 1], [1, 2], [1.5, 2], [1.5, 1]], float)]) == 5.5


def test_cube_triangulation_is_closed_oriented_unit_volume():
    v, faces = unit_cube()
    tri = g.triangulate_faces(v, faces)
    assert tri.shape == (12, 3)
    assert g.is_watertight(tri)
    assert g.is_consistently_oriented(tri)
    assert abs(g.signed_volume(v, tri) - 1.0) < 1e-12
    assert abs(g.triangle_areas(v, tri).sum() - 6.0) < 1e-12


def test_face_with_hole_triangulates_to_its_area():
    # a 4x4 square top face with a 2x2 hole, at z = 1
    outer = [[0, 0], [4, 0], [4, 4], [0, 4]]
    hole = [[1, 1], [1, 3], [3, 3], [3, 1]]  # clockwise
    v = np.array([[x, y, 1.0] for x, y in outer + hole])
    tri = g.triangulate_faces(v, [[np.arange(4), np.arange(4, 8)]])
    assert abs(g.triangle_areas(v, tri).sum() - 12.0) < 1e-12
    n = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
    assert np.all(n[:, 2] > 0)  # oriented like the outer loop (up)


def test_open_mesh_is_not_watertight():
    v, faces = unit_cube()
    tri = g.triangulate_faces(v, faces[1:])
    assert not g.is_watertight(tri)
    assert len(g.boundary_edges(tri)) == 4


def test_triangle_quality_hand_values():
    v = np.array([[0, 0, 0], [1, 0, 0], [0.5, np.sqrt(3) / 2, 0], [0, 1, 0], [2, 0, 0]], float)
    q = g.triangle_quality(v, np.array([[0, 1, 2], [0, 1, 3], [0, 1, 4]]))
    assert abs(q[0] - 1.0) < 1e-12           # equilateral
    # right isosceles: r = (2 - sqrt 2)/2, R = sqrt(2)/2 -> Qt = 2r/R = 2(sqrt 2 - 1)
    assert abs(q[1] - 2 * (np.sqrt(2) - 1)) < 1e-12
    assert q[2] == 0.0                        # collinear
    s = g.quality_summary(q)
    assert s["count"] == 3 and s["below_0_1"] == 1 and s["min"] == 0.0


def test_batched_measures_have_the_bits_of_the_per_item_ones():
    """face_normals, plane_bases and the per-axis triangle measures reproduce face_normal,
    _plane_basis and the (m,3) formulas bit for bit (the stitch relies on it: same surface)."""
    rng = np.random.default_rng(3)
    V = rng.normal(size=(300, 3)) * 50 + rng.uniform(-1e4, 1e4, 3)
    loops = [rng.choice(300, int(rng.integers(3, 30)), replace=False) for _ in range(200)]
    normals = g.face_normals(V, loops)
    assert all(np.array_equal(n, g.face_normal(V[loop])) for n, loop in zip(normals, loops))
    u, v = g.plane_bases(normals)
    assert all(np.array_equal(a, b) for k, n in enumerate(normals) for a, b in zip((u[k], v[k]), g._plane_basis(n)))
    F = rng.integers(0, 300, size=(5000, 3))
    p0, p1, p2 = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    assert np.array_equal(np.stack(g.triangle_cross(V, F), axis=1), np.cross(p1 - p0, p2 - p0))
    assert np.array_equal(g.triangle_areas(V, F), 0.5 * np.linalg.norm(np.cross(p1 - p0, p2 - p0), axis=1))
    a, b, c = (np.linalg.norm(x - y, axis=1) for x, y in ((p1, p2), (p2, p0), (p0, p1)))
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.clip(np.where(a * b * c > 0, (b + c - a) * (c + a - b) * (a + b - c) / (a * b * c), 0.0), 0.0, 1.0)
    assert np.array_equal(g.triangle_quality(V, F), q)
    n = np.cross(p1 - p0, p2 - p0)
    assert np.sum(np.ptp(F, axis=1) == 0) + np.sum(q == 0) > 0  # degenerate ones too
    for engine in ("python", "native"):  # the three from one gather (or the compiled loop): the same bits
        area, q2, nz = g.triangle_measures(V, F, engine=engine)
        assert np.array_equal(area, g.triangle_areas(V, F)) and np.array_equal(q2, q)
        assert np.array_equal(nz, np.abs(n[:, 2]) / np.maximum(np.linalg.norm(n, axis=1), 1e-300))


def test_low_percentile_has_the_bits_of_numpys():
    """geometry.low_percentile (the report's p5 without partitioning all of Qt) gives np.percentile's
    value bit for bit: large arrays with and without ties, constant ones, a NaN, small ones."""
    rng = np.random.default_rng(3)
    cases = [rng.random(200_000), np.round(rng.random(150_000), 2), rng.beta(5, 1, 100_000),
             np.full(70_000, 0.7), rng.random(1000), np.r_[rng.random(80_000), np.nan]]
    for x in cases:
        for pct in (0.0, 1.0, 5.0, 5.5, 20.0, 50.0):
            want = float(np.percentile(x, pct))
            got = g.low_percentile(x, pct)
            assert got == want or (np.isnan(got) and np.isnan(want)), (len(x), pct)


def test_face_normals_of_flat_loops_are_those_of_the_loop_list():
    """face_normals takes its loops as a list or as (indices concatenated, lengths): the same bits;
    a unit square in the xy plane, counter-clockwise, has the normal +z."""
    from cityseam.core.geometry import face_normals

    rng = np.random.default_rng(3)
    V = rng.uniform(-100, 100, size=(500, 3))
    loops = [rng.choice(500, k, replace=False) for k in rng.integers(3, 12, size=400)]
    flat = (np.concatenate(loops), np.array([len(lp) for lp in loops]))
    assert np.array_equal(face_normals(V, loops), face_normals(V, flat))
    sq = np.array([[0.0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]])
    assert face_normals(sq, (np.arange(4), np.array([4]))).tolist() == [[0.0, 0.0, 1.0]]
