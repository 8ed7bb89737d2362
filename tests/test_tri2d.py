"""cityseam.mesh2d.tri2d: both engines (the compiled mesher, cityseam.native, and the numpy rounds) keep
their boundary exactly, fill each domain (areas by hand), grade their sizes and reach the quality the
surface needs."""
import numpy as np
import pytest
from hypothesis import given, settings, strategies as st

from cityseam import native
from cityseam.mesh2d import tri2d
from cityseam.core.geometry import edge_use, ring_area, triangle_quality

ENGINES = ["native", "python"]


def ring(corners, h):
    """Points every ~h (m) along a closed polygon, corners included."""
    out = []
    for i in range(len(corners)):
        a, b = np.array(corners[i], float), np.array(corners[(i + 1) % len(corners)], float)
        n = max(1, int(round(np.linalg.norm(b - a) / h)))
        out += [a + (b - a) * k / n for k in range(n)]
    return np.array(out)


def domain(loops, sizes):
    """(uv, maxh, seg) of one domain from loops (outer CCW first, holes CW) with a size per loop."""
    uv, h, seg = [], [], []
    n = 0
    for loop, s in zip(loops, sizes):
        k = len(loop)
        uv.append(loop)
        h.append(np.full(k, s))
        seg.append(n + np.c_[np.arange(k), (np.arange(k) + 1) % k])
        n += k
    return np.concatenate(uv), np.concatenate(h), np.concatenate(seg)


def packed(domains):
    """(uv, maxh, pt_off, seg, seg_off) of domains [(uv, maxh, seg)], as mesh_domains takes them."""
    uv = np.concatenate([d[0] for d in domains])
    maxh = np.concatenate([d[1] for d in domains])
    seg = np.concatenate([d[2] for d in domains])
    pt_off = np.cumsum([0] + [len(d[0]) for d in domains])
    seg_off = np.cumsum([0] + [len(d[2]) for d in domains])
    return uv, maxh, pt_off, seg, seg_off


def run(domains, dom_maxh, grading=0.3, engine="auto", **kw):
    out = tri2d.mesh_domains(*packed(domains), np.asarray(dom_maxh, float), grading, engine=engine, **kw)
    res = []
    for d in range(len(domains)):
        q = out["out_uv"][out["out_pt_off"][d]:out["out_pt_off"][d + 1]]
        t = out["out_tri"][out["out_tri_off"][d]:out["out_tri_off"][d + 1]]
        res.append((q, t))
    return res, out["info"]


def area(q, t):
    a, b, c = q[t[:, 0]], q[t[:, 1]], q[t[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))


def assert_boundary_is_the_segments(t, seg, what=""):
    """Every boundary segment is a triangle edge used once; every other edge is used twice."""
    e, cnt = edge_use(t)
    b = {tuple(sorted(x)) for x in seg.tolist()}
    assert {tuple(x) for x in e[cnt == 1].tolist()} == b and np.all(cnt <= 2), what


def qt(q, t):
    return triangle_quality(np.c_[q, np.zeros(len(q))], t)


@pytest.fixture(scope="module", params=ENGINES)
def engine(request):
    return request.param


@pytest.fixture(scope="module")
def square_with_hole(engine):
    outer = ring([[-100, -100], [100, -100], [100, 100], [-100, 100]], 25.0)
    hole = ring([[0, 0], [0, 20], [30, 20], [30, 0]], 2.0)  # clockwise: the domain stays on the left
    assert ring_area(outer) > 0 > ring_area(hole)
    d = domain([outer, hole], [25.0, 2.0])
    (res,), info = run([d], [25.0], engine=engine)
    return d, res, info


def test_the_compiled_mesher_is_built():
    # make setup builds it (make native); without it the pipeline falls back to the numpy rounds
    assert native.available(), f"{native.LIBRARY} is missing or older than its source: run make native"


def test_boundary_points_kept_exactly_and_the_area_is_the_square_minus_the_hole(square_with_hole):
    (uv, _, seg), (q, t), info = square_with_hole
    assert not info["failed"]
    assert np.array_equal(q[:len(uv)], uv)  # the input points come first, bit for bit
    a = area(q, t)
    assert np.all(a > 0)  # counter-clockwise, none flat
    assert a.sum() == pytest.approx(200 * 200 - 30 * 20, rel=1e-12)
    assert_boundary_is_the_segments(t, seg)


def test_quality_and_grading(square_with_hole):
    (uv, _, _), (q, t), _ = square_with_hole
    Q = qt(q, t)
    assert Q.mean() >= 0.9 and Q.min() > 0.4
    # small triangles at the hole (near 2 m), large far from it (towards 25 m)
    c = q[t].mean(axis=1)
    d = np.linalg.norm(c - [15, 10], axis=1)
    a = area(q, t)
    assert np.median(a[d < 25]) < 5.0 < 100.0 < np.median(a[d > 90])


def test_many_domains_in_one_call_are_independent(engine):
    sq = domain([ring([[0, 0], [10, 0], [10, 10], [0, 10]], 1.0)], [1.0])
    tri_ = domain([ring([[5, 5], [45, 5], [5, 35]], 3.0)], [3.0])  # a right triangle, overlapping sq's place
    ring_dom = domain([ring([[0, 0], [8, 0], [8, 8], [0, 8]], 1.0), ring([[2, 2], [2, 6], [6, 6], [6, 2]], 1.0)],
                      [1.0, 1.0])
    res, info = run([sq, tri_, ring_dom], [1.0, 3.0, 1.0], engine=engine)
    assert not info["failed"]
    for (q, t), want, d in zip(res, [100.0, 600.0, 64.0 - 16.0], [sq, tri_, ring_dom]):
        assert t.min() >= 0 and t.max() < len(q)
        assert np.array_equal(q[:len(d[0])], d[0])
        assert area(q, t).sum() == pytest.approx(want, rel=1e-12)
        assert qt(q, t).min() > 0.3


def test_a_domain_the_cdt_rejects_is_reported_and_the_others_are_meshed(engine):
    good = domain([ring([[0, 0], [10, 0], [10, 10], [0, 10]], 2.0)], [2.0])
    bow = np.array([[0, 0], [10, 10], [10, 0], [0, 10]], float)  # a bow tie: its segments cross
    bad = (bow, np.full(4, 5.0), np.c_[np.arange(4), (np.arange(4) + 1) % 4])
    res, info = run([good, bad], [2.0, 5.0], engine=engine)
    assert [d for d, _ in info["failed"]] == [1]
    assert len(res[1][1]) == 0
    assert area(*res[0]).sum() == pytest.approx(100.0, rel=1e-12)


def test_a_narrow_channel_is_filled_without_slivers_when_its_sides_are_fine_enough(engine):
    # a 40 m x 0.5 m channel with boundary points every 0.5 m: only boundary points fit across it
    outer = ring([[0, 0], [40, 0], [40, 0.5], [0, 0.5]], 0.5)
    (res,), info = run([domain([outer], [0.5])], [0.5], engine=engine)
    q, t = res
    assert area(q, t).sum() == pytest.approx(20.0, rel=1e-12)
    assert qt(q, t).min() > 0.5


def test_a_segment_that_is_no_delaunay_edge_of_the_points_is_kept(engine):
    # a shallow V: its lowest inner corner (5, 0.01) lies in every circle through (0, 0) and (10, 0)
    # that leaves out the far corners, so the bottom side is no edge of the points' Delaunay
    # triangulation (the compiled mesher's own triangulation of small domains gives way to the CDT
    # library's); it must still be a segment of the mesh, the domain filled exactly
    pts = np.array([[0, 0], [10, 0], [10, 1], [5, 0.01], [0, 1]], float)
    seg = np.c_[np.arange(5), (np.arange(5) + 1) % 5]
    (res,), info = run([(pts, np.full(5, 2.0), seg)], [2.0], engine=engine)
    assert not info["failed"]
    q, t = res
    assert np.array_equal(q[:5], pts) and np.all(area(q, t) > 0)
    assert area(q, t).sum() == pytest.approx(ring_area(pts), rel=1e-12)
    assert_boundary_is_the_segments(t, seg)


def test_a_point_on_another_domain_segment_is_rejected_alone(engine):
    # a loop whose point (5, 0) lies on its own segment (0,0)-(10,0): the CDT would split the segment
    pts = np.array([[0, 0], [10, 0], [10, 10], [5, 0.0], [0, 10]], float)
    bad = (pts, np.full(5, 2.0), np.array([[0, 1], [1, 2], [2, 3], [3, 4], [4, 0]]))
    good = domain([ring([[0, 0], [4, 0], [4, 4], [0, 4]], 1.0)], [1.0])
    res, info = run([bad, good], [2.0, 1.0], engine=engine)
    assert [d for d, _ in info["failed"]] == [0]
    assert area(*res[1]).sum() == pytest.approx(16.0, rel=1e-12)


def test_native_output_does_not_depend_on_the_thread_count():
    doms = [domain([ring([[0, 0], [30 + k, 0], [30 + k, 20], [0, 20]], 1.0 + 0.1 * k)], [1.0 + 0.1 * k])
            for k in range(12)]
    outs = [native.mesh_domains(*packed(doms), np.full(12, 5.0), 0.3, threads=k) for k in (1, 2, 5)]
    for o in outs[1:]:
        for key in ("out_uv", "out_pt_off", "out_tri", "out_tri_off"):
            assert np.array_equal(o[key], outs[0][key])


def test_a_large_domain_meshed_on_several_threads_gives_the_same_bits_and_quality():
    """Above 20,000 inner points a domain finds its seeds and smooths on several threads (two
    halves, then their interface): the output must not depend on the thread count, and the mesh
    must stay what the serial rules give (area, boundary, quality)."""
    outer = ring([[0, 0], [400, 0], [400, 300], [0, 300]], 2.0)
    hole = ring([[150, 100], [150, 200], [250, 200], [250, 100]], 1.0)  # clockwise
    uv, h, seg = domain([outer, hole], [2.0, 1.0])
    args = (uv, h, np.array([0, len(uv)]), seg, np.array([0, len(seg)]), np.array([2.0]), 0.3)
    outs = [native.mesh_domains(*args, threads=k) for k in (1, 2, 3)]
    for o in outs[1:]:
        for key in ("out_uv", "out_pt_off", "out_tri", "out_tri_off"):
            assert np.array_equal(o[key], outs[0][key])
    P, T = outs[0]["out_uv"], outs[0]["out_tri"]
    assert len(P) - len(uv) > 20000  # the parallel path ran
    assert np.array_equal(P[:len(uv)], uv)
    assert area(P, T).sum() == pytest.approx(400 * 300 - 100 * 100, rel=1e-12)
    q = triangle_quality(np.c_[P, np.zeros(len(P))], T)
    assert q.mean() > 0.9 and q.min() > 0.3
    # its inner points and triangles come out renumbered along a Hilbert curve (for the cache):
    # consecutive ones about an edge apart (h = 2 here), not scattered over the 400 x 300 m domain
    step = np.linalg.norm(np.diff(P[len(uv):], axis=0), axis=1)
    assert step.mean() < 3.0
    assert np.linalg.norm(np.diff(P[T].mean(axis=1), axis=0), axis=1).mean() < 3.0


def _star(vals, r0, r1, clockwise=False):
    """A polygon with one vertex in each of len(vals)//2 equal sectors around the origin (so every
    angular gap is below pi and the origin is inside), radius between r0 and r1."""
    n = len(vals) // 2
    ang = (np.arange(n) + 0.8 * np.asarray(vals[:n])) * 2 * np.pi / n
    rad = r0 + (r1 - r0) * np.asarray(vals[n:2 * n])
    p = np.c_[rad * np.cos(ang), rad * np.sin(ang)]
    return p[::-1] if clockwise else p


@settings(max_examples=60, deadline=None)
@given(vals=st.lists(st.floats(0.0, 1.0), min_size=48, max_size=48),
       outer_h=st.floats(0.3, 6.0), hole_h=st.floats(0.2, 3.0), grading=st.sampled_from([0.1, 0.3, 1.0]),
       with_hole=st.booleans())
def test_random_star_domains_are_filled_exactly_with_valid_triangles(vals, outer_h, hole_h, grading, with_hole):
    # star-shaped outer loops (radius 20-40 m) with an optional star-shaped hole (radius 3-8 m)
    outer = _star(vals[:24], 20.0, 40.0)
    loops, sizes = [ring(outer, outer_h)], [outer_h]
    if with_hole:
        loops.append(ring(_star(vals[24:], 3.0, 8.0, clockwise=True), hole_h))
        sizes.append(hole_h)
    want = sum(ring_area(lp) for lp in loops)
    d = domain(loops, sizes)
    for engine in ENGINES:
        (res,), info = run([d], [12.0], grading=grading, engine=engine)
        q, t = res
        assert not info["failed"], (engine, info["failed"])
        assert np.array_equal(q[:len(d[0])], d[0])
        a = area(q, t)
        assert np.all(a > 0), engine
        assert a.sum() == pytest.approx(want, rel=1e-9), engine
        assert_boundary_is_the_segments(t, d[2], engine)


def weighted_points(seed, n, span, w_max, n_query, n_near):
    """n random weighted points in a cube of side 2 span, and n_query query points in a larger one
    plus n_near points 1 mm from the first of them."""
    rng = np.random.default_rng(seed)
    P = rng.uniform(-span, span, size=(n, 3))
    w = rng.uniform(0.05, w_max, size=n)
    Q = np.concatenate([rng.uniform(-1.6 * span, 1.6 * span, size=(n_query, 3)), P[:n_near] + 1e-3])
    return P, w, Q


def test_the_compiled_size_field_is_the_exact_minimum_over_all_weighted_points():
    P, w, Q = weighted_points(3, 3000, 50.0, 8.0, 500, 50)
    field = native.SizeField(P, w)
    for grading, hmax in ((0.3, 20.0), (1.0, 5.0), (0.05, 50.0)):
        want = np.minimum(hmax, np.min(w[None, :] + grading * np.linalg.norm(Q[:, None] - P[None], axis=2), axis=1))
        assert np.allclose(field(Q, grading, hmax), want, rtol=0, atol=1e-12)
    assert np.array_equal(field(Q, 0.3, 20.0, threads=1), field(Q, 0.3, 20.0, threads=3))


def test_points_added_to_a_size_field_give_the_bits_of_one_field_of_all_the_points():
    P, w, Q = weighted_points(7, 1500, 30.0, 4.0, 800, 40)
    one = native.SizeField(P, w)
    two = native.SizeField(P[:1000], w[:1000])
    two.add(P[1000:], w[1000:])
    for grading, hmax in ((0.3, 50.0), (1.0, 3.0)):
        assert np.array_equal(one(Q, grading, hmax), two(Q, grading, hmax))
    # an add replaces the earlier one
    two.add(P[1000:1001], w[1000:1001])
    three = native.SizeField(P[:1001], w[:1001])
    assert np.array_equal(two(Q, 0.3, 50.0), three(Q, 0.3, 50.0))
    assert not np.array_equal(two(Q, 0.3, 50.0), one(Q, 0.3, 50.0))


def test_size_queries_along_a_curve_start_from_the_previous_answer_and_give_the_same_bits():
    # consecutive samples along lines (how _discretise asks): each search starts from the previous
    # answer + grading x the step; the answers must be the exact minimum, and the same bits as
    # when the same points are asked in a shuffled order (where that bound rarely helps)
    rng = np.random.default_rng(5)
    P = rng.uniform(-30, 30, size=(2000, 3))
    w = np.where(rng.random(2000) < 0.5, 2.0, rng.uniform(0.02, 2.0, size=2000))
    field = native.SizeField(P, w)
    s = np.linspace(0.0, 1.0, 400)[:, None]
    Q = np.concatenate([a * (1 - s) + b * s for a, b in rng.uniform(-40, 40, size=(20, 2, 3))])
    perm = rng.permutation(len(Q))
    for grading, hmax in ((0.3, 50.0), (0.3, 1.0), (2.0, 5.0)):
        along = field(Q, grading, hmax, threads=1)
        shuffled = np.empty(len(Q))
        shuffled[perm] = field(Q[perm], grading, hmax, threads=1)
        assert np.array_equal(along, shuffled)
        want = np.minimum(hmax, np.min(w[None, :] + grading * np.linalg.norm(Q[:, None] - P[None], axis=2), axis=1))
        assert np.allclose(along, want, rtol=0, atol=1e-12)
