"""Property tests of the walk (hypothesis): random rectilinear and general parts, 2D and 3D.

Oracles: shapely/GEOS unary_union (2D), OpenCASCADE multiFuse (the occ engine) and manifold3d's
batch union (3D). Properties: equal area / volume (exactly for rectilinear input on the grid,
within the snap-rounding bound where outlines cross off the grid), watertight (every triangle edge
in exactly two triangles), consistently and outward oriented (positive signed volume), valid
Part.Solid. The normal run checks a few hundred cases; ``-m slow`` runs many more.
"""
import numpy as np
import pytest
import shapely
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from cityseam.core.geometry import is_consistently_oriented, is_watertight, signed_volume
from cityseam.core.model import Cluster, Footprint
from cityseam.core.tolerances import Tolerances
from cityseam.union.crosscheck import snap_bounds
from cityseam.union.walk import WalkEngine, walk_solid
from cityseam.union.walk2d import union_polygons
from cityseam.union.walk3d import grid_prisms, unite_prisms

TOL = Tolerances()
FAST = settings(max_examples=120, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
FAST3D = settings(max_examples=80, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)
SLOW = settings(max_examples=2000, deadline=None, suppress_health_check=list(HealthCheck), derandomize=True)  # same examples every CI run


# ---- strategies ---------------------------------------------------------------------------------

@st.composite
def rect_ring(draw):
    """An axis-aligned rectangle on a 0.5 m lattice (many shared edges, corners, T-junctions)."""
    x0 = draw(st.integers(0, 8)) * 0.5
    y0 = draw(st.integers(0, 8)) * 0.5
    w = draw(st.integers(1, 5)) * 0.5
    h = draw(st.integers(1, 5)) * 0.5
    return np.array([[x0, y0], [x0 + w, y0], [x0 + w, y0 + h], [x0, y0 + h]])


@st.composite
def star_ring(draw):
    """A simple star-shaped polygon (3-9 vertices) on the 1 mm grid, any orientation of edges."""
    n = draw(st.integers(3, 9))
    cx = draw(st.floats(0, 6))
    cy = draw(st.floats(0, 6))
    ang = np.sort(np.array(draw(st.lists(st.floats(0, 2 * np.pi), min_size=n, max_size=n, unique=True))))
    if np.min(np.diff(np.concatenate([ang, [ang[0] + 2 * np.pi]]))) < 0.2:
        ang = np.linspace(0, 2 * np.pi, n, endpoint=False) + ang[0]
    r = np.array(draw(st.lists(st.floats(1.0, 3.0), min_size=n, max_size=n)))
    ring = np.round(np.column_stack([cx + r * np.cos(ang), cy + r * np.sin(ang)]), 3)
    poly = Polygon(ring)
    assume(poly.is_valid and poly.area > 0.01)
    return ring if poly.exterior.is_ccw else ring[::-1].copy()


def _parts(ring_strategy, max_parts):
    @st.composite
    def parts(draw):
        k = draw(st.integers(1, max_parts))
        out = []
        for i in range(k):
            ring = draw(ring_strategy)
            base = draw(st.sampled_from([0.0, 0.0, 0.0, 1.0, 2.5]))
            top = base + draw(st.sampled_from([1.0, 2.0, 3.0, 4.5]))
            out.append(Footprint(f"p{i}", "b", ring, [], base, top))
        return out
    return parts()


RECT_PARTS = _parts(rect_ring(), 6)
STAR_PARTS = _parts(star_ring(), 4)


# ---- oracles ------------------------------------------------------------------------------------

def manifold_volume(fps):
    import manifold3d as m3

    ms = []
    for f in fps:
        cs = m3.CrossSection([np.asarray(f.shell, float)], m3.FillRule.Positive)
        ms.append(cs.extrude(f.top - f.base).translate((0.0, 0.0, f.base)))
    return m3.Manifold.batch_boolean(ms, m3.OpType.Add).volume()


def occ_or_none(cl):
    from cityseam.union import UnionFailed
    from cityseam.union.occ import OccEngine

    try:
        return OccEngine().unite_cluster(cl, TOL, {})
    except UnionFailed:
        return None


def pinched(poly):
    """A face whose hole touches its outer loop at a vertex (OCC rejects that B-rep; known limit)."""
    for face in poly.faces:
        if len(face) > 1:
            outer = set(face[0].tolist())
            if any(outer & set(h.tolist()) for h in face[1:]):
                return True
    return False


def check_shells(res):
    for p in res.polyhedra:
        t = p.triangles()
        assert is_watertight(t), "a shell is not watertight"
        assert is_consistently_oriented(t), "a shell is not consistently oriented"
        assert signed_volume(p.vertices, t) > 0, "a shell is inside out"


# ---- 2D -----------------------------------------------------------------------------------------

def check_2d(rings):
    u = union_polygons(rings, TOL)
    geos = shapely.unary_union([Polygon(r) for r in rings])
    mine = shapely.MultiPolygon([Polygon(o, h) for o, h in u.polygons]) if u.polygons else Polygon()
    perim = sum(Polygon(r).length for r in rings)
    bound = perim * TOL.precision  # snap rounding of crossings moves edges by < 1 grid step
    assert u.area == pytest.approx(geos.area, abs=bound + 1e-9)
    assert mine.symmetric_difference(geos).area <= bound + 1e-9
    assert mine.boundary.length == pytest.approx(geos.boundary.length, abs=4 * bound + 1e-9)
    for o, hs in u.polygons:
        assert Polygon(o).exterior.is_ccw
        assert all(not Polygon(h).exterior.is_ccw for h in hs)
    return u, geos


@FAST
@given(st.lists(rect_ring(), min_size=1, max_size=8))
def test_2d_rectilinear_equals_geos(rings):
    u, geos = check_2d(rings)
    # on the grid with axis-aligned edges nothing is rounded: exactly the same region
    mine = shapely.MultiPolygon([Polygon(o, h) for o, h in u.polygons])
    assert mine.symmetric_difference(geos).area == pytest.approx(0.0, abs=1e-12)
    assert u.area == pytest.approx(geos.area, rel=1e-12)


@FAST
@given(st.lists(star_ring(), min_size=1, max_size=5))
def test_2d_general_equals_geos(rings):
    check_2d(rings)


# ---- 3D -----------------------------------------------------------------------------------------

# the exact union, compared with the oracles: contacts kept as they are, not bridged (the engine's default)
EXACT = {"non_manifold": "separate"}

@FAST3D
@given(RECT_PARTS)
def test_3d_rectilinear_volume_matches_oracles(Part, fps):
    cl = Cluster("h", fps)
    b, res = WalkEngine().unite_cluster_detail(cl, TOL, EXACT)
    check_shells(res)
    assert res.rounded == 0
    assert b.volume == pytest.approx(manifold_volume(fps), rel=1e-9)
    occ = occ_or_none(cl)
    if occ is not None:  # OCC itself fails on some touching configurations: then manifold3d decides
        assert b.volume == pytest.approx(occ.volume, rel=1e-9)
        assert b.area == pytest.approx(occ.area, rel=1e-9)
    for p in b.polyhedra:
        if not pinched(p):
            assert walk_solid(p).isValid()


@FAST3D
@given(STAR_PARTS)
def test_3d_general_volume_matches_oracles(Part, fps):
    cl = Cluster("g", fps)
    b, res = WalkEngine().unite_cluster_detail(cl, TOL, EXACT)
    check_shells(res)
    dv, da = snap_bounds(cl, res.rounded, TOL)
    assert b.volume == pytest.approx(manifold_volume(fps), rel=1e-9, abs=dv + 1e-6)
    occ = occ_or_none(cl)
    if occ is not None:
        assert b.volume == pytest.approx(occ.volume, rel=1e-9, abs=dv + 1e-9)
        assert b.area == pytest.approx(occ.area, rel=1e-9, abs=da + 1e-9)


@FAST
@given(RECT_PARTS)
def test_3d_deterministic_and_bridge_closes_contacts(fps):
    prisms = grid_prisms(fps, TOL)
    a = unite_prisms(prisms, TOL)
    b = unite_prisms(prisms, TOL)
    assert len(a.polyhedra) == len(b.polyhedra)
    for p, q in zip(a.polyhedra, b.polyhedra):
        assert np.array_equal(p.vertices, q.vertices)
        assert all(np.array_equal(x, y) for f, g in zip(p.faces, q.faces) for x, y in zip(f, g))
    br = unite_prisms(prisms, TOL, non_manifold="bridge")
    check_shells(br)
    assert not br.nonmanifold  # every edge or point contact is closed
    if a.nonmanifold:
        assert len(br.polyhedra) <= len(a.polyhedra)
        assert br.volume >= a.volume - 1e-9


# ---- slow: many more cases ----------------------------------------------------------------------

@pytest.mark.slow
@SLOW
@given(st.lists(star_ring(), min_size=1, max_size=8))
def test_2d_general_equals_geos_many(rings):
    check_2d(rings)


@pytest.mark.slow
@SLOW
@given(st.one_of(RECT_PARTS, STAR_PARTS))
def test_3d_volume_matches_manifold3d_many(fps):
    cl = Cluster("s", fps)
    b, res = WalkEngine().unite_cluster_detail(cl, TOL, EXACT)
    check_shells(res)
    dv, _ = snap_bounds(cl, res.rounded, TOL)
    assert b.volume == pytest.approx(manifold_volume(fps), rel=1e-9, abs=dv + 1e-6)
