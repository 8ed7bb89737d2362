"""The size field: the local mesh size h(p) (m) along the curves and inside the domains, and the
searches for the narrow gaps and faces it grades down to.

h grades from near_edge at the seams (bottom outlines) with the given grading, down to short edges,
to the width of narrow gaps between seams and within building faces, and bounds it by a multiple of
the width of wider panels and the length of longer edges where the grading would exceed that.

Shapes: points (n,3) float64 in the local frame (m).
"""
from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from itertools import chain
from typing import NamedTuple

import numpy as np

from cityseam import native
from cityseam.core.geometry import row_dots, stacked_matvec
from cityseam.surface.curves import curve_ends

GAP_SPACING = 1.0  # boundary spacing along a narrow gap or face, in gap widths


WIDE_SPACING = 2.0  # the largest size across a panel or along an edge wider than near_edge, in widths


class SizeField:
    """h(p) = min(max_edge, near_edge + grading * d(p), min_i(L_i + grading * |p - m_i|)).

    d = 3D distance to the nearest seam (bottom outline); (m_i, L_i) = midpoint and length of
    every edge shorter than near_edge: sizes grade down to short edges the way the mesher's own
    local size does, so the shared curves rarely need points added after meshing. Narrow gaps
    (between seams, within faces) add points weighing their local width; wider features (panels
    and edges from near_edge up) points weighing WIDE_SPACING x their width, where they bind
    (:func:`_wide_features`). Evaluated by cityseam.native.SizeField when the compiled library is
    built, else with two cKDTrees.
    """

    def __init__(self, X, curves, seam_curves, near, hmax, grading, floor=1e-3, face_curves=(), face_floor=None):

        self.near, self.hmax, self.grading = near, hmax, grading
        seam = sorted(set(seam_curves))
        if seam:  # points every near/2 along every seam curve, ends included
            ea, eb = curve_ends(curves, seam)
            A, B = X[ea], X[eb]
            n = np.maximum(2, np.ceil(np.linalg.norm(B - A, axis=1) / (near / 2)).astype(np.int64) + 1)
            k = np.repeat(np.arange(len(seam)), n)
            s = ((np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n - 1, n))[:, None]
            seam_pts = A[k] * (1 - s) + B[k] * s
        else:
            seam_pts = np.zeros((0, 3))
        ends = curve_ends(curves)
        A, B = X[ends[0]], X[ends[1]]
        L = np.linalg.norm(B - A, axis=1)
        short = (L < near) & (L > 0)
        # narrow gaps: two seams closer than near_edge that share no vertex (neighbouring buildings,
        # a slot in one outline) -- sizes grade down to the gap width at its narrowest place;
        # narrow faces (a 0.1 m wide panel of a round wall, a low step): the same within each face,
        # down to face_floor (the short-edge collapse threshold: narrower panels were collapsed; a
        # panel between that and the seams' floor, e.g. 25 mm of wall between two crossings of a
        # snapped corner, 14 m high, was otherwise meshed with 1 m needles, Qt 0.02)
        face_floor = floor if face_floor is None else face_floor
        pairs = _face_curve_pairs(X, curves, face_curves, near, 64)
        # the two searches on two threads (shapely's and numpy's array calls release the GIL)
        with ThreadPoolExecutor(max_workers=2) as ex:
            jobs = [ex.submit(seam_gaps, X, curves, seam, near, floor),
                    ex.submit(face_gaps, X, curves, face_curves, near, face_floor, 64, pairs, ends)]
            gaps = [j.result() for j in jobs]
        self.gaps = Gaps(*(np.concatenate(v) for v in zip(*gaps)))
        # boundary points one gap width apart on both sides of a strip give triangles of Qt 0.83-0.95
        # across it (aligned or staggered points); 2 widths: 0.68-0.83, 5 widths: ~0.27
        short_len = np.concatenate([np.maximum(L[short], floor), GAP_SPACING * self.gaps.wid])
        # the field's smallest value anywhere: no size is below its smallest weight
        self.hfloor = float(min(near, hmax, short_len.min() if len(short_len) else near))
        short_pts = np.concatenate([0.5 * (A[short] + B[short]), self.gaps.pts]).reshape(-1, 3)
        self._build(seam_pts, short_pts, short_len)
        # wide features: high up on a tower the size grows with the height (grading) far beyond
        # its panels' widths and its roofs' edges; a panel w wide (w >= near_edge) or an edge L long
        # bounds the size to WIDE_SPACING x w (x L) where the field above exceeds that -- a term
        # that does not bind at its own point binds nowhere (the field is grading-Lipschitz). Boston:
        # a 2.43 m panel of a 161 m tower was meshed with 22 m x 2.4 m needles (Qt 0.098)
        wide_pts, wide_w = _wide_features(X, ends, (pairs[0][:pairs[2]], pairs[1][:pairs[2]]), near, hmax,
                                          grading, self)
        if len(wide_pts) and self.exact is not None:
            self.exact.add(wide_pts, wide_w)  # a second tree: the same values as one of all the points
        elif len(wide_pts):
            self._build(seam_pts, np.concatenate([short_pts, wide_pts]), np.concatenate([short_len, wide_w]))

    def _build(self, seam_pts, short_pts, short_len):
        """The field from the seam samples (weight near_edge) and the weighted feature points."""
        from scipy.spatial import cKDTree

        # the compiled field takes both terms as one set of weighted points (a seam sample weighs
        # near_edge) and searches it exactly; the numpy one below takes the 8 nearest narrow features
        self.exact = self.tree = self.short_tree = None
        if native.available():
            if len(seam_pts) or len(short_pts):
                self.exact = native.SizeField(np.concatenate([seam_pts, short_pts]),
                                              np.concatenate([np.full(len(seam_pts), self.near), short_len]))
            return
        if len(seam_pts):
            self.tree = cKDTree(seam_pts)
        if len(short_pts):
            self.short_len, self.short_tree = short_len, cKDTree(short_pts)

    def __call__(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, float).reshape(-1, 3)
        if self.exact is not None:
            return self.exact(p, self.grading, self.hmax)
        h = np.full(len(p), float(self.hmax))
        if self.tree is not None and len(p):
            d, _ = self.tree.query(p, workers=-1)
            h = np.minimum(self.hmax, self.near + self.grading * d)
        if self.short_tree is not None and len(p):
            # the narrow features' term is no lower than the shortest feature + grading x the distance
            # to the nearest one (grading >= 0, rounding is monotonic): the 8 nearest matter only
            # where that is below h
            d1, _ = self.short_tree.query(p, workers=-1)
            close = np.flatnonzero(self.short_len.min() + self.grading * d1 < h)
            k = min(8, len(self.short_len))
            d, j = self.short_tree.query(p[close], k=k, workers=-1)
            d, j = d.reshape(len(close), k), j.reshape(len(close), k)
            h[close] = np.minimum(h[close], np.min(self.short_len[j] + self.grading * d, axis=1))
        return h


class Gaps(NamedTuple):
    """Narrow places between pairs of curves: curves ci, cj (g,), narrowest gap (g,) (m), and
    points along both curves where the other one is near, (k,3), with their local gap widths (k,)
    (gap after gap, the points along ci first)."""

    ci: np.ndarray
    cj: np.ndarray
    gap: np.ndarray
    pts: np.ndarray
    wid: np.ndarray


def _no_gaps() -> Gaps:
    return Gaps(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros(0))


def seam_gaps(X, curves, seam_ids, near, floor) -> Gaps:
    """Narrow places between seam curves that share no vertex and come closer than ``near`` (m).

    Points along both curves (about one per gap width, at most 200 per curve) where the other
    curve is closer than ``near`` (2D), each with its distance to it (a parallel strip is narrow
    all along, a wedge only at its tip). Gaps not wider than ``floor`` are skipped (placement
    treats those as touching).
    """
    import shapely

    if len(seam_ids) < 2:
        return _no_gaps()
    seam_ids = np.asarray(seam_ids)
    ea, eb = curve_ends(curves, seam_ids)
    A, B = X[ea], X[eb]
    lines = shapely.linestrings(np.stack([A[:, :2], B[:, :2]], axis=1))
    i, j = shapely.STRtree(lines).query(lines, predicate="dwithin", distance=near)
    m = (i < j) & (ea[i] != ea[j]) & (ea[i] != eb[j]) & (eb[i] != ea[j]) & (eb[i] != eb[j])
    i, j = i[m], j[m]
    if not len(i):
        return _no_gaps()
    gap = shapely.distance(lines[i], lines[j])
    k = (gap > floor) & (gap < near)
    i, j, gap = i[k], j[k], gap[k]
    c, o = np.stack([i, j], axis=1).ravel(), np.stack([j, i], axis=1).ravel()  # both sides of each gap

    def dist(s, p):  # 2D distances (g,n) from the points p (g,n,3) to the other curves of sides s
        a, d = A[o[s], :2], B[o[s], :2] - A[o[s], :2]
        u = np.clip(stacked_matvec(p[..., :2] - a[:, None], d) / np.maximum(row_dots(d, d), 1e-300)[:, None], 0.0, 1.0)
        return np.linalg.norm(a[:, None] + u[..., None] * d[:, None] - p[..., :2], axis=-1)

    L = np.sqrt(row_dots(B[c, :2] - A[c, :2], B[c, :2] - A[c, :2]))  # np.linalg.norm of each, the same bits
    pts, wid = _gap_points(A[c], B[c], L, np.repeat(gap, 2), dist, near, floor)
    return Gaps(seam_ids[i], seam_ids[j], gap, pts, wid)


def _gap_points(A, B, L, gap, dist, near, floor):
    """Sample points along the sides of narrow gaps where the other side is near.

    Side s samples its curve A[s]-B[s] (length L[s], gap width gap[s]) at about one point per gap
    width (2..200 points, ends included); dist(sides, p (g,n,3)) -> (g,n) distances of the
    points to the other side. Returns the points (k,3) whose distance lies in (floor, near) and
    those distances (k,), side after side. Sides with the same number of points are done at once.
    """
    n = np.minimum(200, np.maximum(2, np.ceil(L / np.maximum(gap, 1e-9)) + 1)).astype(np.int64)
    off = np.cumsum(n) - n
    pts, wid = np.zeros((int(n.sum()), 3)), np.zeros(int(n.sum()))
    for m in np.unique(n).tolist():
        s = np.flatnonzero(n == m)
        t = np.linspace(0.0, 1.0, m)[:, None]
        p = A[s][:, None] * (1 - t) + B[s][:, None] * t
        at = off[s][:, None] + np.arange(m)
        pts[at], wid[at] = p, dist(s, p)
    ok = (wid < near) & (wid > floor)
    return pts[ok], wid[ok]


def _point_segment_distance(p, a, b):
    """Distances (n,k) from points p (n,k,3) to segments a-b (n,1,3) (3D)."""
    d = b - a
    t = np.clip(np.einsum("ijk,ijk->ij", p - a, np.broadcast_to(d, p.shape)) /
                np.maximum(np.einsum("ijk,ijk->ij", d, d), 1e-300), 0.0, 1.0)
    return np.linalg.norm(a + t[..., None] * d - p, axis=-1)


def face_gaps(X, curves, face_curves, near, floor, max_curves=64, pairs=None, ends=None) -> Gaps:
    """Narrow places inside building faces: pairs of a face's curves that share no vertex and come
    closer than ``near`` (3D). Same output as :func:`seam_gaps`. Faces with more than
    ``max_curves`` curves are checked only between curves whose boxes come within ``near``.
    pairs: :func:`_face_curve_pairs` of these arguments, and ends: the curves' end vertices (ea,
    eb), when the caller has them."""
    ci, cj, _ = _face_curve_pairs(X, curves, face_curves, near, max_curves) if pairs is None else pairs
    if not len(ci):
        return _no_gaps()
    ea, eb = curve_ends(curves) if ends is None else ends
    ci, cj = _distinct_pairs(ea, eb, ci, cj)
    # curves whose boxes lie farther apart than near (by more than any rounding) are no gap
    k = _box_gaps(X, ea, eb, ci, cj) <= near + 1e-6
    ci, cj = ci[k], cj[k]
    if not len(ci):
        return _no_gaps()
    gap = _coarse_gaps(X, ea, eb, ci, cj)
    k = (gap > floor) & (gap < near)
    ci, cj, gap = ci[k], cj[k], gap[k]
    c, o = np.stack([ci, cj], axis=1).ravel(), np.stack([cj, ci], axis=1).ravel()  # both sides of each gap
    pts, wid = _side_points(X, ea, eb, c, o, np.repeat(gap, 2), near, floor)
    return Gaps(ci, cj, gap, pts, wid)


def _distinct_pairs(ea, eb, ci, cj):
    """The pairs of curves (ci, cj) that share no end vertex (curve ends ea, eb), each once, sorted."""
    m = (ea[ci] != ea[cj]) & (ea[ci] != eb[cj]) & (eb[ci] != ea[cj]) & (eb[ci] != eb[cj])
    key = np.unique(np.minimum(ci[m], cj[m]) * len(ea) + np.maximum(ci[m], cj[m]))
    return key // len(ea), key % len(ea)


def _box_gaps(X, ea, eb, ci, cj) -> np.ndarray:
    """The gaps between the boxes of curves ci and cj (a lower bound of the curves' distances)."""
    lo, hi = np.minimum(X[ea], X[eb]), np.maximum(X[ea], X[eb])
    return np.max(np.maximum(lo[ci] - hi[cj], lo[cj] - hi[ci]), axis=1)


def _coarse_gaps(X, ea, eb, ci, cj) -> np.ndarray:
    """The distances of curves ci and cj from 9 samples on each curve to the other one, both ways."""
    s = np.linspace(0.0, 1.0, 9)[None, :, None]
    gap = np.full(len(ci), np.inf)
    for u, w in ((ci, cj), (cj, ci)):
        p = X[ea[u]][:, None] * (1 - s) + X[eb[u]][:, None] * s
        gap = np.minimum(gap, _point_segment_distance(p, X[ea[w]][:, None], X[eb[w]][:, None]).min(axis=1))
    return gap


def _side_points(X, ea, eb, c, o, gap, near, floor):
    """:func:`_gap_points` along curves c against curves o (a gap's sides, gap widths gap)."""
    A, B = X[ea[c]], X[eb[c]]
    L = np.sqrt(row_dots(B - A, B - A))  # np.linalg.norm of each, the same bits
    return _gap_points(A, B, L, gap,
                       lambda s, p: _point_segment_distance(p, X[ea[o[s]]][:, None], X[eb[o[s]]][:, None]),
                       near, floor)


def _flat_lists(lists) -> tuple[np.ndarray, np.ndarray]:
    """Lists of curve indices as (all of them concatenated, the count of each); given as that
    pair already, or as a sequence of lists."""
    if isinstance(lists, tuple) and len(lists) == 2 and isinstance(lists[0], np.ndarray):
        return np.asarray(lists[0], dtype=np.int64), np.asarray(lists[1], dtype=np.int64)
    sizes = np.array([len(cl) for cl in lists], dtype=np.int64)
    return np.fromiter(chain.from_iterable(lists), dtype=np.int64, count=int(sizes.sum())), sizes


def _face_curve_pairs(X, curves, face_curves, near, max_curves):
    """All pairs (ci, cj) of distinct curves of the same face, for faces of 4 or more curves (faces
    with more than ``max_curves``: only pairs whose boxes come within ``near``); unordered, repeats
    possible. Returns (ci, cj, n): the first n pairs are those of the faces of up to max_curves."""
    none = np.zeros(0, dtype=np.int64)
    flat, sizes = _flat_lists(face_curves)
    if not sizes.sum():
        return none, none, 0
    face = np.repeat(np.arange(len(sizes)), sizes)
    key = np.unique(face * len(curves) + flat)
    face, cid = key // len(curves), key % len(curves)  # each face's distinct curves, sorted
    start = np.searchsorted(face, np.arange(len(sizes) + 1))
    k = np.diff(start)
    pa, pb = [], []
    for kk in np.unique(k[(k >= 4) & (k <= max_curves)]).tolist():
        cl = cid[start[:-1][k == kk][:, None] + np.arange(kk)]  # (faces, kk)
        i, j = np.triu_indices(kk, 1)
        pa.append(cl[:, i].ravel())
        pb.append(cl[:, j].ravel())
    n_small = sum(len(x) for x in pa)
    from scipy.spatial import cKDTree

    for f in np.flatnonzero(k > max_curves).tolist():
        cl = cid[start[f]:start[f + 1]]
        ea, eb = curve_ends(curves, cl)
        A, B = X[ea], X[eb]
        half = 0.5 * np.linalg.norm(B - A, axis=1)
        pairs = cKDTree(0.5 * (A + B)).query_pairs(near + 2 * float(half.max()), output_type="ndarray")
        pa.append(cl[pairs[:, 0]])
        pb.append(cl[pairs[:, 1]])
    if not pa:
        return none, none, 0
    return np.concatenate(pa), np.concatenate(pb), n_small


def _wide_features(X, ends, pairs, near, hmax, grading, field) -> tuple[np.ndarray, np.ndarray]:
    """The size terms of features at least ``near`` wide that bind the size ``field``: points (k,3)
    and weights (k,). Each edge of length L in [near, hmax / WIDE_SPACING) weighs WIDE_SPACING x L
    at its midpoint; each pair of curves of one face (up to 64 curves) sharing no vertex, with a gap
    in that range, gets points along both curves (one per gap width) weighing WIDE_SPACING x the
    local width. Kept: the terms below the field at their own points (elsewhere they cannot bind).
    A curve's field is at most (h_a + h_b + grading L) / 2 (grading-Lipschitz from its ends), which
    rules out most edges and pairs (low walls) before any sampling. ends: the curves' end vertices
    (ea, eb); pairs: (ci, cj) of :func:`_face_curve_pairs` for the faces of up to 64 curves."""
    wmax = hmax / WIDE_SPACING
    none = (np.zeros((0, 3)), np.zeros(0))
    ea, eb = ends
    if not len(ea) or wmax <= near:
        return none
    L = np.linalg.norm(X[eb] - X[ea], axis=1)
    hX = field(X)
    top = 0.5 * (hX[ea] + hX[eb] + grading * L)  # the most the field reaches along each curve
    e = np.flatnonzero((L >= near) & (L < wmax) & (top > WIDE_SPACING * L))
    pts, w = [0.5 * (X[ea[e]] + X[eb[e]])], [WIDE_SPACING * L[e]]
    ci, cj = pairs
    sel = np.flatnonzero(np.maximum(top[ci], top[cj]) > WIDE_SPACING * near)  # no term weighs less
    ci, cj = _distinct_pairs(ea, eb, ci[sel], cj[sel])
    box = _box_gaps(X, ea, eb, ci, cj)  # the gap is at least this
    k = (box < wmax) & (np.maximum(top[ci], top[cj]) > WIDE_SPACING * np.maximum(box, near))
    ci, cj = ci[k], cj[k]
    if len(ci):
        gap = _coarse_gaps(X, ea, eb, ci, cj)
        k = (gap >= near) & (gap < wmax)
        c, o = np.stack([ci[k], cj[k]], axis=1).ravel(), np.stack([cj[k], ci[k]], axis=1).ravel()
        g2 = np.repeat(gap[k], 2)
        need = top[c] > WIDE_SPACING * g2  # a side whose field stays below the term's least weight: none
        if need.any():
            gp, gw = _side_points(X, ea, eb, c[need], o[need], g2[need], wmax, near * (1.0 - 1e-12))
            pts.append(gp)
            w.append(WIDE_SPACING * gw)
    pts, w = np.concatenate(pts).reshape(-1, 3), np.concatenate(w)
    if not len(w):
        return none
    keep = field(pts) > w * (1.0 + 1e-9)
    return pts[keep], w[keep]
