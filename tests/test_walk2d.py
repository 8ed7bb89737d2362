"""The 2D walk on hand cases whose answers are computed on paper (areas, loop counts, orientation)."""
import numpy as np
import pytest
import shapely
from shapely.geometry import Polygon

from cityseam.core.geometry import ring_area
from cityseam.core.tolerances import Tolerances
from cityseam.union.walk2d import (Segments, WalkError, build_arrangement, split_pinched, to_grid,
                                   union_polygons)

TOL = Tolerances()


def sq(x, y, s=1.0):
    return np.array([[x, y], [x + s, y], [x + s, y + s], [x, y + s]], float)


def shape(u):
    """(polygon count, [(outer vertices, hole count)], area)."""
    return len(u.polygons), sorted((len(o), len(h)) for o, h in u.polygons), round(u.area, 9)


CASES = {
    # name: (input, polygons, [(outer vertex count, holes)], area)
    "two overlapping squares": ([sq(0, 0, 2), sq(1, 1, 2)], 1, [(8, 0)], 7.0),
    "shared edge": ([sq(0, 0), sq(1, 0)], 1, [(4, 0)], 2.0),
    "partly shared edge": ([sq(0, 0, 2), sq(2, 1)], 1, [(6, 0)], 5.0),
    "corner touch": ([sq(0, 0), sq(1, 1)], 2, [(4, 0), (4, 0)], 2.0),
    "duplicate": ([sq(0, 0), sq(0, 0)], 1, [(4, 0)], 1.0),
    "inside": ([sq(0, 0, 3), sq(1, 1)], 1, [(4, 0)], 9.0),
    "vertex on edge (T)": ([sq(0, 0, 2), np.array([[2, 1], [3, 0], [3, 2]], float)], 2, [(3, 0), (4, 0)], 5.0),
    "edge on edge (T)": ([sq(0, 0, 2), np.array([[2, 0.5], [3, 0], [3, 2], [2, 1.5]], float)], 1, [(8, 0)], 5.5),
    "bow-tie": ([np.array([[0, 0], [2, 2], [2, 0], [0, 2]], float)], 2, [(3, 0), (3, 0)], 2.0),
    "courtyard": ([(sq(0, 0, 3), [sq(1, 1)[::-1]])], 1, [(4, 1)], 8.0),
    "ring of four": ([np.array([[0, 0], [3, 0], [3, 1], [0, 1]], float), np.array([[0, 2], [3, 2], [3, 3], [0, 3]], float),
                      np.array([[0, 0], [1, 0], [1, 3], [0, 3]], float), np.array([[2, 0], [3, 0], [3, 3], [2, 3]], float)],
                     1, [(4, 1)], 8.0),
    "L": ([np.array([[0, 0], [2, 0], [2, 1], [0, 1]], float), np.array([[0, 0], [1, 0], [1, 2], [0, 2]], float)],
          1, [(6, 0)], 3.0),
    "collinear overlap": ([np.array([[0, 0], [3, 0], [3, 1], [0, 1]], float), np.array([[1, 0], [4, 0], [4, -1], [1, -1]], float)[::-1]],
                          1, [(8, 0)], 6.0),
}


@pytest.mark.parametrize("name", list(CASES))
def test_hand_cases(name):
    polys, n, loops, area = CASES[name]
    u = union_polygons(polys, TOL)
    assert shape(u) == (n, loops, area)
    for o, hs in u.polygons:
        assert ring_area(o) > 0  # outer counter-clockwise
        assert all(ring_area(h) < 0 for h in hs)  # holes clockwise


def test_agrees_with_geos_on_hand_cases():
    for name, (polys, *_rest) in CASES.items():
        if name == "bow-tie":
            continue
        u = union_polygons(polys, TOL)
        geos = shapely.unary_union([Polygon(p[0], p[1]) if isinstance(p, tuple) else Polygon(p) for p in polys])
        mine = shapely.MultiPolygon([Polygon(o, h) for o, h in u.polygons])
        assert mine.symmetric_difference(geos).area == pytest.approx(0.0, abs=1e-12), name


def test_outer_only_on_request():
    u = union_polygons([(sq(0, 0, 3), [sq(1, 1)[::-1]])], TOL, with_holes=False)
    assert [len(h) for _, h in u.polygons] == [0]


def test_open_chains_reported_and_excluded():
    chain = np.array([[0.5, -1], [0.5, 5], [9, 9]], float)
    u = union_polygons([sq(0, 0), chain], TOL, closed=[True, False])
    assert u.open_chains == [1]
    assert shape(u) == (1, [(4, 0)], 1.0)
    # a zero-area ring (there and back) bounds nothing: no loops, no hang
    u = union_polygons([np.array([[0, 0], [1, 0], [2, 0], [1, 0]], float)], TOL)
    assert u.polygons == []


def test_many_disjoint_groups_and_determinism():
    polys = [sq(3 * i, 3 * j) for i in range(12) for j in range(12)]
    polys += [sq(3 * i + 0.5, 3 * j + 0.5) for i in range(12) for j in range(12)]
    u = union_polygons(polys, TOL)
    assert len(u.polygons) == 144 and u.area == pytest.approx(144 * 1.75, rel=1e-12)
    v = union_polygons(polys, TOL)
    assert all(np.array_equal(a[0], b[0]) for a, b in zip(u.polygons, v.polygons))


def test_rightmost_start_and_ccw_outer():
    """The first polygon is the one with the rightmost vertex (the walk's start)."""
    u = union_polygons([sq(0, 0), sq(5, 0), sq(2, 0)], TOL)
    assert u.polygons[0][0][:, 0].max() == 6.0


def test_snap_rounding_of_crossings_is_consistent():
    """Crossing diagonals: the crossing is rounded to the grid once and shared by both pieces."""
    a = np.array([[0, 0], [1.0, 0.3337], [1.0, 1.0], [0.0, 1.0]], float)
    b = np.array([[0.3, -0.5], [0.7001, -0.5], [0.7001, 2.0], [0.3, 2.0]], float)
    segs = Segments.from_rings([to_grid(a, TOL), to_grid(b, TOL)], [0, 1])
    arr = build_arrangement(segs)
    assert arr.rounded >= 1
    # all vertices on the grid, and pieces meet only at vertices: the boundary walk closes
    u = union_polygons([a, b], TOL)
    geos = shapely.unary_union([Polygon(a), Polygon(b)])
    assert u.area == pytest.approx(geos.area, abs=10 * TOL.precision)
    assert len(u.polygons) == 1


def test_slivers_at_the_tolerance():
    """Parts one grid step apart stay apart; parts overlapping by one step merge."""
    apart = union_polygons([sq(0, 0), sq(1.001, 0)], TOL)
    assert len(apart.polygons) == 2 and apart.area == pytest.approx(2.0)
    overlap = union_polygons([sq(0, 0), sq(0.999, 0)], TOL)
    assert len(overlap.polygons) == 1 and overlap.area == pytest.approx(1.999)
    below = union_polygons([sq(0, 0), sq(1.0004, 0)], TOL)  # snaps onto the shared edge
    assert len(below.polygons) == 1 and below.area == pytest.approx(2.0)


def test_split_pinched():
    loop = np.array([[0, 0], [4, 0], [4, 4], [2, 4], [3, 2], [1, 2], [2, 4], [0, 4]])
    parts = split_pinched(loop)
    assert sorted(len(p) for p in parts) == [3, 5]


def test_grid_overflow_is_an_error():
    with pytest.raises(WalkError):
        to_grid(np.array([[1e13, 0.0]]), TOL)


def test_components_label_like_scipy():
    """walk2d.components gives scipy's labels (components numbered by their smallest node) on random
    graphs, chains (the most rounds), self-loops, isolated nodes and no edges."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    from cityseam.union.walk2d import components

    rng = np.random.default_rng(3)
    cases = [(1, [], []), (4, [], []), (3, [1], [1]), (5, [4, 3], [0, 4])]
    for trial in range(200):
        n = int(rng.integers(1, 300))
        if trial % 3 == 0:
            perm = rng.permutation(n)
            cases.append((n, perm[:-1], perm[1:]))
        else:
            m = int(rng.integers(0, 2 * n))
            cases.append((n, rng.integers(0, n, m), rng.integers(0, n, m)))
    for n, u, v in cases:
        u, v = np.asarray(u, np.int64), np.asarray(v, np.int64)
        k1, l1 = connected_components(coo_matrix((np.ones(len(u)), (u, v)), shape=(n, n)), directed=False)
        k2, l2 = components(n, u, v)
        assert k1 == k2 and np.array_equal(l1, l2)
    assert components(5, [4, 3], [0, 4])[1].tolist() == [0, 1, 2, 0, 0]
