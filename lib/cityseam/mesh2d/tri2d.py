"""A fast graded 2D quality mesher with fixed boundary points: constrained Delaunay (CDT) +
batched Delaunay refinement + density-weighted ODT smoothing.

Two engines share the rules below: the compiled one (:mod:`cityseam.native`, csmesh.cpp: each domain
on its own, incremental refinement worst triangle first, Gauss-Seidel smoothing with edge flips and
a final polish of poor triangles; ~10x faster and used whenever ``make native`` has built it) and
this module's numpy rounds (the fallback where no compiler is at hand, e.g. a FreeCAD Addon
Manager install). The numpy engine is described here.

Why this exists: Netgen's 2D mesher makes ~8k triangles per CPU second plus ~2 ms per face;
the seamless surface of a city has 10^5-10^6 triangles on 10^3-10^4 faces. Here every domain
of a call (the terrain, or all building faces) is packed side by side into one plane and meshed
together, so the cost is a handful of vectorised numpy passes and C++ CDT builds, whatever the
number of faces.

Method, per call:

1. Pack: each domain's points are translated into its own slot (shelf packing, gaps between the
   slots), so that one constrained Delaunay triangulation (the ``pythoncdt`` package: the CDT C++
   library, MPL-2.0, robust predicates) holds every domain; triangles inside a domain are those of
   odd depth (even-odd rule over the constraint loops, holes and islands included).
2. Refine in rounds: every inside triangle whose circumradius exceeds 0.62 h (h: the size field at
   its centroid; h(p) = min(domain max, min_i(h_i + grading |p - p_i|)) over the domain's boundary
   points) or whose quality Qt is below 0.6 while its circumradius exceeds 0.35 h proposes its
   circumcentre. A proposal that would encroach a boundary segment (sees it under more than 80
   degrees) or lie across it is replaced by that segment's frontal point (the apex of the
   equilateral triangle on it, inside the domain): boundary segments are never split, so the
   boundary points and segments come back exactly as given. Proposals closer than 0.5 h to each
   other or to existing points are thinned (the worst triangle wins), then inserted at once.
3. Smooth: a few passes of density-weighted optimal-Delaunay (ODT) smoothing of the inner points
   (each moves to the weighted mean of its triangles' circumcentres, weights area / h^2, moves
   limited to a third of the shortest incident edge and never across a boundary segment),
   re-triangulating after each pass. This lifts the mean Qt from ~0.8 to ~0.9.

Inputs and outputs are the arrays of :func:`cityseam.surface.stitch.mesh_domains_job`.
Units: the domains' own (metres). Shapes: uv (P,2) float64, segments (S,2) int64.

:func:`cdt` and :func:`inside` (one CDT of points and constraint edges, and its triangles of odd
depth) are public: the union walks triangulate their shells' planar faces with them
(cityseam.union.walk_faces).
"""
from __future__ import annotations

import numpy as np

from cityseam import native

TRIANGULATOR = "cityseam.mesh2d.tri2d (CDT + Delaunay refinement + ODT smoothing)"
NATIVE_TRIANGULATOR = "cityseam.native (compiled: CDT + incremental Delaunay refinement + ODT smoothing)"


def name() -> str:
    """The engine mesh_domains(engine="auto") uses, for reports."""
    return NATIVE_TRIANGULATOR if native.available() else TRIANGULATOR

_R_SIZE = 0.85  # refine when R > _R_SIZE * h  (an equilateral triangle of edge h has R = 0.577 h)
_SEED_CELL = 0.75  # a seed cell of side s splits while h < _SEED_CELL * s (as the compiled mesher)
_R_QUAL = 0.35  # quality refinement only while R > _R_QUAL * h
_Q_REFINE = 0.6
_ENCROACH_COS = 0.17  # a point sees a segment under more than ~80 degrees: too close to it


class MeshError(RuntimeError):
    """The CDT rejected the input (crossing or touching segments, duplicate points)."""


def available() -> bool:
    try:
        import pythoncdt  # noqa: F401
    except ImportError:
        return False
    return True


def mesh_domains(uv: np.ndarray, maxh: np.ndarray, pt_off: np.ndarray, seg: np.ndarray,
                 seg_off: np.ndarray, dom_maxh: np.ndarray, grading: float, smooth: int = 4,
                 max_rounds: int = 40, engine: str = "auto") -> dict:
    """Mesh D 2D domains whose boundary points are kept exactly.

    uv (P,2) boundary points of all domains; maxh (P,) size at each; pt_off (D+1,) offsets of each
    domain's points; seg (S,2) segments in domain-local indices, domain on the left; seg_off (D+1,);
    dom_maxh (D,) largest size per domain; grading: size growth per unit distance.
    Returns out_uv (Q,2) (each domain's input points first, unchanged, then its inner points),
    out_pt_off (D+1,), out_tri (T,3) domain-local, out_tri_off (D+1,), info {"failed": [[d, msg]],
    "rounds": n, "points": n}. Domains the CDT rejects are reported in "failed" (empty output).
    engine: "native" (the compiled mesher, :mod:`cityseam.native`), "python" (this module's numpy
    rounds) or "auto" (native when it is built).
    """
    if engine not in ("auto", "native", "python"):
        raise ValueError(f"engine must be 'auto', 'native' or 'python', not {engine!r}")
    if engine == "native" or (engine == "auto" and native.available()):
        return native.mesh_domains(uv, maxh, pt_off, seg, seg_off, dom_maxh, grading, smooth)
    uv = np.asarray(uv, float).reshape(-1, 2)
    maxh = np.asarray(maxh, float).reshape(-1)
    pt_off = np.asarray(pt_off, np.int64)
    seg_off = np.asarray(seg_off, np.int64)
    seg = np.asarray(seg, np.int64).reshape(-1, 2)
    dom_maxh = np.asarray(dom_maxh, float)
    n_dom = len(pt_off) - 1
    failed: list[list] = []
    good = np.ones(n_dom, dtype=bool)
    info = {"rounds": 0, "points": 0}
    try:
        res = _mesh_packed(uv, maxh, pt_off, seg, seg_off, dom_maxh, good, grading, smooth, max_rounds, info)
    except MeshError:
        # find the domains the CDT rejects one by one, then mesh the others together
        for d in range(n_dom):
            sl = slice(pt_off[d], pt_off[d + 1])
            ss = slice(seg_off[d], seg_off[d + 1])
            try:
                cdt(uv[sl], seg[ss].astype(np.uintc))
            except MeshError as exc:
                failed.append([d, str(exc)[:200]])
                good[d] = False
        try:
            res = _mesh_packed(uv, maxh, pt_off, seg, seg_off, dom_maxh, good, grading, smooth, max_rounds, info)
        except MeshError as exc:  # not one domain's fault: give them all up (the caller falls back)
            failed = [[d, str(exc)[:200]] for d in range(n_dom)]
            z = np.zeros(n_dom + 1, dtype=np.int64)
            res = (np.zeros((0, 2)), np.zeros((0, 3), dtype=np.int64), z, z.copy())
    out_uv, out_tri, out_pt_off, out_tri_off = res
    info["failed"] = failed
    return {"out_uv": out_uv, "out_pt_off": out_pt_off, "out_tri": out_tri, "out_tri_off": out_tri_off,
            "info": info}


def mesh_domains_job(arrays: dict, params: dict) -> dict:
    """:func:`mesh_domains` with the child-job signature of cityseam.surface.stitch.mesh_domains_job."""
    return mesh_domains(arrays["uv"], arrays["maxh"], arrays["pt_off"], arrays["seg"], arrays["seg_off"],
                        arrays["dom_maxh"], float(params["grading"]), int(params.get("smooth", 3)))


# ----------------------------------------------------------------------------------------------

def cdt(points: np.ndarray, edges: np.ndarray):
    """A CDT of points (n,2) with constraint edges (s,2) uint32; raises MeshError."""
    import pythoncdt

    t = pythoncdt.Triangulation(pythoncdt.VertexInsertionOrder.AUTO,
                                pythoncdt.IntersectingConstraintEdges.NOT_ALLOWED, 0.0)
    try:
        t.insert_vertices(np.ascontiguousarray(points, dtype=float))
        if len(edges):
            t.insert_edges(np.ascontiguousarray(edges, dtype=np.uintc))
    except Exception as exc:  # the CDT raises plain RuntimeErrors
        raise MeshError(str(exc)) from None
    if t.fixed_edges_count() != len(edges):  # a point on a segment split it
        raise MeshError("a point lies on a boundary segment")
    return t


def inside(t) -> np.ndarray:
    """(T,3) vertex indices (input numbering) of the triangles inside the domains (odd depth) of a
    triangulation made by :func:`cdt`."""
    tri = t.triangles_array()["vertices"].astype(np.int64)
    depth = np.asarray(t.calculate_triangle_depths(), dtype=np.int64)
    tri = tri[(depth % 2) == 1] - 3  # the super triangle's 3 vertices come first
    return tri[np.all(tri >= 0, axis=1)]


def _pack(uv, pt_off, good):
    """Translations (D,2) that put every domain into its own slot of one plane."""
    n_dom = len(pt_off) - 1
    lo = np.full((n_dom, 2), 0.0)
    hi = np.full((n_dom, 2), 0.0)
    idx = np.flatnonzero(good & (np.diff(pt_off) > 0))
    if len(idx):
        dom = np.repeat(np.arange(n_dom), np.diff(pt_off))
        lo[:] = np.inf
        hi[:] = -np.inf
        np.minimum.at(lo, dom, uv)
        np.maximum.at(hi, dom, uv)
        lo[~np.isfinite(lo)] = 0.0
        hi[~np.isfinite(hi)] = 0.0
    ext = hi - lo
    gap = 0.25 * ext.max(axis=1) + 1.0
    w = ext[:, 0] + gap
    hgt = ext[:, 1] + gap
    row_w = max(float(np.sqrt(np.sum(w[idx] * hgt[idx]))) * 1.2, float(w[idx].max()) if len(idx) else 1.0)
    shift = np.zeros((n_dom, 2))
    order = idx[np.argsort(-hgt[idx], kind="stable")]
    x = y = row_h = 0.0
    for d in order.tolist():
        if x > 0 and x + w[d] > row_w:
            x, y, row_h = 0.0, y + row_h, 0.0
        shift[d] = (x - lo[d, 0], y - lo[d, 1])
        x += w[d]
        row_h = max(row_h, hgt[d])
    return shift


def _geometry(P, tri):
    """Circumcentres (T,2), circumradii (T,), areas (T,), Qt (T,) of 2D triangles."""
    a, b, c = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    ab, ac = b - a, c - a
    cross = ab[:, 0] * ac[:, 1] - ab[:, 1] * ac[:, 0]
    area = 0.5 * np.abs(cross)
    d = np.where(np.abs(cross) > 1e-300, 2.0 * cross, 1e-300)
    b2 = np.einsum("ij,ij->i", ab, ab)
    c2 = np.einsum("ij,ij->i", ac, ac)
    u = np.stack([(ac[:, 1] * b2 - ab[:, 1] * c2) / d, (ab[:, 0] * c2 - ac[:, 0] * b2) / d], axis=1)
    R = np.linalg.norm(u, axis=1)
    la = np.sqrt(b2)
    lb = np.sqrt(c2)
    lc = np.linalg.norm(c - b, axis=1)
    s = 0.5 * (la + lb + lc)
    r_in = area / np.maximum(s, 1e-300)
    qt = np.where(R > 0, 2.0 * r_in / np.maximum(R, 1e-300), 0.0)
    return a + u, R, area, qt


class _Boundary:
    """Boundary segments of all domains (packed coordinates) with a search tree over midpoints."""

    def __init__(self, P, seg_g, seg_dom, bpts, bh, bdom, dom_maxh, grading):
        from scipy.spatial import cKDTree

        self.A, self.B = P[seg_g[:, 0]], P[seg_g[:, 1]]
        self.dom = seg_dom
        self.mid = 0.5 * (self.A + self.B)
        d = self.B - self.A
        self.L = np.linalg.norm(d, axis=1)
        self.n = np.stack([-d[:, 1], d[:, 0]], axis=1) / np.maximum(self.L, 1e-300)[:, None]  # inward (left)
        self.tree = cKDTree(self.mid)
        self.k = min(8, len(self.mid))
        self.ptree = cKDTree(bpts)
        self.bh, self.bdom = bh, bdom
        self.kp = min(4, len(bpts))
        self.dom_maxh = dom_maxh
        self.grading = grading
        n_dom = len(dom_maxh)
        self.lo = np.full((n_dom, 2), np.inf)
        self.hi = np.full((n_dom, 2), -np.inf)
        np.minimum.at(self.lo, bdom, bpts)
        np.maximum.at(self.hi, bdom, bpts)

    def size(self, p, dom):
        """h (n,) at packed points p (n,2) of domains dom (n,)."""
        if not len(p):
            return np.zeros(0)
        dist, j = self.ptree.query(p, k=self.kp, workers=-1)
        dist, j = dist.reshape(len(p), -1), j.reshape(len(p), -1)
        cand = self.bh[j] + self.grading * dist
        cand[self.bdom[j] != dom[:, None]] = np.inf
        h = np.minimum(cand.min(axis=1), self.dom_maxh[dom])
        return np.where(np.isfinite(h), h, self.dom_maxh[dom])

    def near(self, p):
        """Indices (n,k) of the k segments nearest to points p (n,2)."""
        _, j = self.tree.query(p, k=self.k, workers=-1)
        return np.asarray(j).reshape(len(p), -1)

    def crosses(self, p, q, j):
        """(n,k) bool: segment p->q (n,2) crosses boundary segment j (n,k) (or touches it)."""
        A, B = self.A[j], self.B[j]
        p, q = p[:, None, :], q[:, None, :]

        def orient(a, b, c):
            return (b[..., 0] - a[..., 0]) * (c[..., 1] - a[..., 1]) - (b[..., 1] - a[..., 1]) * (c[..., 0] - a[..., 0])

        o1, o2 = orient(p, q, A), orient(p, q, B)
        o3, o4 = orient(A, B, p), orient(A, B, q)
        return (o1 * o2 <= 0) & (o3 * o4 <= 0)

    def encroaches(self, c, j):
        """(n,k) bool: point c (n,2) sees segment j under more than ~80 degrees."""
        ca = self.A[j] - c[:, None, :]
        cb = self.B[j] - c[:, None, :]
        dot = np.einsum("ijk,ijk->ij", ca, cb)
        return dot < _ENCROACH_COS * np.linalg.norm(ca, axis=2) * np.linalg.norm(cb, axis=2)


def _mesh_packed(uv, maxh, pt_off, seg, seg_off, dom_maxh, good, grading, smooth, max_rounds, info):
    """mesh_domains' numpy engine over the good domains packed into one plane (see the module
    docstring): CDT of the boundaries, seeds, refinement rounds, smoothing, then unpacked per domain.
    Returns (out_uv (Q,2), out_tri (T,3) domain-local, out_pt_off (D+1,), out_tri_off (D+1,))."""
    n_dom = len(pt_off) - 1
    npts = np.diff(pt_off)
    nseg = np.diff(seg_off)
    pdom = np.repeat(np.arange(n_dom), npts)
    sdom = np.repeat(np.arange(n_dom), nseg)
    keep_p = good[pdom]
    keep_s = good[sdom]
    shift = _pack(uv, pt_off, good)
    # global numbering of the kept boundary points
    gmap = np.full(len(uv), -1, dtype=np.int64)
    gmap[keep_p] = np.arange(int(keep_p.sum()))
    Pb = uv[keep_p] + shift[pdom[keep_p]]
    bdom = pdom[keep_p]
    bh = maxh[keep_p]
    seg_g = gmap[seg[keep_s] + pt_off[sdom[keep_s]][:, None]]
    seg_dom = sdom[keep_s]
    nb = len(Pb)
    out_pt_off = np.zeros(n_dom + 1, dtype=np.int64)
    out_tri_off = np.zeros(n_dom + 1, dtype=np.int64)
    if nb == 0 or len(seg_g) == 0:
        return np.zeros((0, 2)), np.zeros((0, 3), np.int64), out_pt_off, out_tri_off
    bnd = _Boundary(Pb, seg_g, seg_dom, Pb, bh, bdom, dom_maxh, grading)
    edges = seg_g.astype(np.uintc)

    t = cdt(Pb, edges)
    seeds, sdom_, sh = _seed(Pb, pt_off, good, shift, uv, dom_maxh, bnd)
    P = np.concatenate([Pb, seeds])
    dom = np.concatenate([bdom, sdom_])
    hp = np.concatenate([bh, sh])  # the size at every point
    if len(seeds):
        try:
            t.insert_vertices(np.ascontiguousarray(seeds))
        except Exception as exc:
            raise MeshError(str(exc)) from None
        if t.fixed_edges_count() != len(edges):
            raise MeshError("a seed point fell on a boundary segment")
    P, dom, hp = _refine(t, P, dom, hp, edges, bnd, max_rounds, info)
    P, dom, hp, tri = _drop_unused(P, dom, hp, inside(t), nb)
    P, tri = _smooth(P, tri, dom, hp, nb, bnd, edges, smooth)
    info["points"] = int(len(P))
    return _unpack(uv, P, dom, tri, nb, good, npts, pt_off, pdom, keep_p, shift, out_pt_off, out_tri_off)


def _refine(t, P, dom, hp, edges, bnd, max_rounds, info):
    """Refinement rounds on the CDT t (points inserted into it): per round, the proposals of the
    bad triangles, thinned, inserted at once. P (n,2), dom (n,), hp (n,) (the size at each point)
    grow by the inserted points and are returned; info gets "trace" and "rounds"."""
    from scipy.spatial import cKDTree

    rounds = tail = 0
    for rounds in range(1, max_rounds + 1):  # noqa: B007 (the count of rounds is reported below)
        tri = inside(t)
        cc, R, area, qt = _geometry(P, tri)
        tdom = dom[tri[:, 0]]
        cen = P[tri].mean(axis=1)
        h = hp[tri].mean(axis=1)
        bad = (R > _R_SIZE * h) | ((qt < _Q_REFINE) & (R > _R_QUAL * h))
        if not bad.any():
            break
        new, prio, ndom = _proposals(P, tri[bad], cc[bad], R[bad] / h[bad], cen[bad], tdom[bad], h[bad], bnd)
        inbox = np.all((new > bnd.lo[ndom]) & (new < bnd.hi[ndom]), axis=1)
        new, prio, ndom = new[inbox], prio[inbox], ndom[inbox]
        if not len(new):
            break
        hn = bnd.size(new, ndom)
        # thin: keep a proposal unless a better one is within 0.5 h, or an existing point is
        keep = np.ones(len(new), dtype=bool)
        if len(new) > 1:
            kq = min(8, len(new))
            dd, jj = cKDTree(new).query(new, k=kq)
            dd, jj = dd.reshape(len(new), -1), jj.reshape(len(new), -1)
            r = 0.5 * np.minimum(hn[:, None], hn[jj])
            better = (prio[jj] > prio[:, None]) | ((prio[jj] == prio[:, None]) & (jj < np.arange(len(new))[:, None]))
            keep &= ~np.any((dd < r) & better & (jj != np.arange(len(new))[:, None]), axis=1)
        dmin, _ = cKDTree(P).query(new, workers=-1)
        keep &= dmin > 0.45 * hn
        if not keep.any():
            break
        new, ndom, hn = new[keep], ndom[keep], hn[keep]
        try:
            t.insert_vertices(np.ascontiguousarray(new))
        except Exception as exc:
            raise MeshError(str(exc)) from None
        if t.fixed_edges_count() != len(edges):
            raise MeshError("a refinement point fell on a boundary segment")
        P = np.concatenate([P, new])
        dom = np.concatenate([dom, ndom])
        hp = np.concatenate([hp, hn])
        info.setdefault("trace", []).append([int(bad.sum()), int(len(new))])
        if len(new) < 0.002 * len(P):  # a tail of a few points: the smoothing takes over ...
            tail += 1
            if tail > 2 or not np.any(qt[bad] < 0.3):  # ... unless slivers are left
                break
    info["rounds"] = int(rounds)
    return P, dom, hp


def _drop_unused(P, dom, hp, tri, nb):
    """Drop the points outside every domain (proposals that landed in a gap or a hole); the nb
    boundary points always stay. Returns (P, dom, hp, tri) renumbered."""
    used = np.zeros(len(P), dtype=bool)
    used[tri.ravel()] = True
    used[:nb] = True
    if not used.all():
        remap = np.cumsum(used) - 1
        P, dom, hp = P[used], dom[used], hp[used]
        tri = remap[tri]
    return P, dom, hp, tri


def _smooth(P, tri, dom, hp, nb, bnd, edges, smooth):
    """Up to ``smooth`` passes: each moves the inner points (after the nb boundary points), then
    re-triangulates (keeps the Delaunay property); a pass that fails or lets a point leave its
    domain is dropped and ends the smoothing. Returns (P (n,2), tri (T,3))."""
    for _ in range(smooth):
        P2 = _smooth_once(P, tri, dom, hp, nb, bnd)
        if P2 is None:
            break
        try:
            tri2 = inside(cdt(P2, edges))
        except MeshError:
            break
        used = np.zeros(len(P2), dtype=bool)
        used[tri2.ravel()] = True
        if not used[nb:].all():  # a point left its domain: keep the previous pass
            break
        P, tri = P2, tri2
    return P, tri


def _unpack(uv, P, dom, tri, nb, good, npts, pt_off, pdom, keep_p, shift, out_pt_off, out_tri_off):
    """Unpack per domain: the input points first (exactly as given), then the inner points (moved
    back from their slot); triangles in domain-local numbering, sorted by domain. Fills the offset
    arrays out_pt_off, out_tri_off (D+1,) and returns (out_uv, out_tri, out_pt_off, out_tri_off)."""
    n_dom = len(pt_off) - 1
    order = np.argsort(dom[nb:], kind="stable") + nb
    inner_dom = dom[order]
    n_inner = np.bincount(inner_dom, minlength=n_dom)
    out_n = np.where(good, npts, 0) + n_inner
    out_pt_off[1:] = np.cumsum(out_n)
    local = np.empty(len(P), dtype=np.int64)
    bpos = np.arange(len(uv)) - pt_off[pdom]
    local[:nb] = bpos[keep_p]
    start_inner = np.where(good, npts, 0)
    first = np.concatenate([[0], np.cumsum(n_inner)[:-1]])
    local[order] = start_inner[inner_dom] + (np.arange(len(order)) - first[inner_dom])
    out_uv = np.zeros((out_pt_off[-1], 2))
    gpos = out_pt_off[dom] + local
    out_uv[gpos[:nb]] = uv[keep_p]
    out_uv[gpos[nb:]] = P[nb:] - shift[dom[nb:]]
    tdom = dom[tri[:, 0]]
    if np.any(dom[tri[:, 1]] != tdom) or np.any(dom[tri[:, 2]] != tdom):
        raise MeshError("a triangle joins two domains")
    torder = np.argsort(tdom, kind="stable")
    tri, tdom = tri[torder], tdom[torder]
    out_tri_off[1:] = np.cumsum(np.bincount(tdom, minlength=n_dom))
    return out_uv, local[tri], out_pt_off, out_tri_off


def _seed(Pb, pt_off, good, shift, uv, dom_maxh, bnd: _Boundary):
    """Graded seed points from a quadtree per domain: a cell larger than the size field at its
    centre is split, the others give their centre. Points near the boundary (closer than 0.7 h to
    a boundary point, or encroaching a segment) are left out; points outside the domains (in holes)
    are dropped after the triangulation. Returns (points (n,2), domain (n,), size (n,))."""
    from scipy.spatial import cKDTree

    n_dom = len(pt_off) - 1
    pdom = np.repeat(np.arange(n_dom), np.diff(pt_off))
    lo = np.full((n_dom, 2), np.inf)
    hi = np.full((n_dom, 2), -np.inf)
    sel = good[pdom]
    np.minimum.at(lo, pdom[sel], uv[sel] + shift[pdom[sel]])
    np.maximum.at(hi, pdom[sel], uv[sel] + shift[pdom[sel]])
    ds = np.flatnonzero(good & np.isfinite(lo[:, 0]))
    if not len(ds):
        return np.zeros((0, 2)), np.zeros(0, np.int64), np.zeros(0)
    s0 = dom_maxh[ds]
    nx = np.maximum(np.ceil((hi[ds, 0] - lo[ds, 0]) / s0).astype(np.int64), 1)
    ny = np.maximum(np.ceil((hi[ds, 1] - lo[ds, 1]) / s0).astype(np.int64), 1)
    cnt = nx * ny
    cd = np.repeat(ds, cnt)
    k = np.arange(int(cnt.sum())) - np.repeat(np.cumsum(cnt) - cnt, cnt)
    cs = np.repeat(s0, cnt)
    cx = lo[cd, 0] + (k % np.repeat(nx, cnt) + 0.5) * cs
    cy = lo[cd, 1] + (k // np.repeat(nx, cnt) + 0.5) * cs
    c = np.stack([cx, cy], axis=1)
    hmin = float(bnd.bh.min())
    out_p, out_d, out_h = [], [], []
    for _ in range(40):
        if not len(c):
            break
        h = bnd.size(c, cd)
        split = (h < _SEED_CELL * cs) & (cs > 0.6 * hmin)
        emit = ~split
        out_p.append(c[emit])
        out_d.append(cd[emit])
        out_h.append(h[emit])
        c, cd, cs = c[split], cd[split], cs[split] / 2.0
        q = cs[:, None] / 2.0
        c = np.concatenate([c + q * [-1, -1], c + q * [1, -1], c + q * [-1, 1], c + q * [1, 1]])
        cd = np.tile(cd, 4)
        cs = np.tile(cs, 4)
    p = np.concatenate(out_p)
    d = np.concatenate(out_d)
    h = np.concatenate(out_h)
    ok = np.all((p > lo[d]) & (p < hi[d]), axis=1)  # root cells overhang the domain's box
    p, d, h = p[ok], d[ok], h[ok]
    dist, j = cKDTree(Pb).query(p, workers=-1)
    ok = dist > 0.7 * h
    p, d, h = p[ok], d[ok], h[ok]
    if len(p):
        jj = bnd.near(p)
        ok = ~np.any(bnd.encroaches(p, jj) & (bnd.dom[jj] == d[:, None]), axis=1)
        p, d, h = p[ok], d[ok], h[ok]
    return p, d, h


def _proposals(P, tri, cc, prio, cen, tdom, h, bnd: _Boundary):
    """Points to insert for bad triangles: circumcentres, or frontal points of the segments they
    would encroach. Returns (points (n,2), priority (n,), domain (n,))."""
    # off-centres (Ungor): beyond the longest edge, no further from its midpoint than the apex of
    # the equilateral triangle on it -- fewer points and no slivers from far circumcentres
    a, b, c = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    E = np.stack([np.linalg.norm(b - c, axis=1), np.linalg.norm(c - a, axis=1), np.linalg.norm(a - b, axis=1)], axis=1)
    k = np.argmax(E, axis=1)
    corners = np.stack([a, b, c], axis=1)
    r = np.arange(len(tri))
    m = 0.5 * (corners[r, (k + 1) % 3] + corners[r, (k + 2) % 3])
    d = cc - m
    dl = np.linalg.norm(d, axis=1)
    lim = 0.866 * E[r, k]
    cc = np.where((dl > lim)[:, None], m + d * (lim / np.maximum(dl, 1e-300))[:, None], cc)
    j = bnd.near(cc)
    same = bnd.dom[j] == tdom[:, None]
    hit = (bnd.crosses(cen, cc, j) | bnd.encroaches(cc, j)) & same
    ok = ~hit.any(axis=1)
    pts = [cc[ok]]
    pr = [prio[ok]]
    dm = [tdom[ok]]
    if (~ok).any():
        # the nearest offending segment (first hit in distance order) gives its frontal point
        first = np.argmax(hit[~ok], axis=1)
        s = np.unique(j[~ok][np.arange(len(first)), first])
        apex = bnd.mid[s] + bnd.n[s] * (0.866 * bnd.L[s])[:, None]
        # the apex must stay inside: not across another segment of its domain
        jj = bnd.near(apex)
        bad = (bnd.crosses(bnd.mid[s] + 1e-6 * bnd.n[s] * bnd.L[s][:, None], apex, jj) |
               bnd.encroaches(apex, jj)) & (bnd.dom[jj] == bnd.dom[s][:, None]) & (jj != s[:, None])
        good = ~bad.any(axis=1)
        pts.append(apex[good])
        pr.append(np.full(int(good.sum()), np.inf))  # boundary layers first
        dm.append(bnd.dom[s][good])
    return np.concatenate(pts), np.concatenate(pr), np.concatenate(dm)


def _smooth_once(P, tri, dom, hp, nb, bnd: _Boundary):
    """One density-weighted ODT pass over the inner points; None when nothing moves."""
    n = len(P)
    if n <= nb or not len(tri):
        return None
    cc, R, area, qt = _geometry(P, tri)
    cen = P[tri].mean(axis=1)
    h = hp[tri].mean(axis=1)
    target = np.where((qt > 0.3)[:, None], cc, cen)
    w = area / np.maximum(h, 1e-12) ** 2
    acc = np.zeros((n, 2))
    wsum = np.zeros(n)
    for k in range(3):
        np.add.at(acc, tri[:, k], w[:, None] * target)
        np.add.at(wsum, tri[:, k], w)
    # shortest incident edge
    emin = np.full(n, np.inf)
    for k in range(3):
        a, b = tri[:, k], tri[:, (k + 1) % 3]
        L = np.linalg.norm(P[a] - P[b], axis=1)
        np.minimum.at(emin, a, L)
        np.minimum.at(emin, b, L)
    inner = np.arange(n) >= nb
    inner &= wsum > 0
    newp = P.copy()
    idx = np.flatnonzero(inner)
    x = acc[idx] / wsum[idx, None]
    mv = x - P[idx]
    ml = np.linalg.norm(mv, axis=1)
    lim = emin[idx] / 3.0
    scale = np.where(ml > lim, lim / np.maximum(ml, 1e-300), 1.0)
    x = P[idx] + mv * scale[:, None]
    # never across (or onto) a boundary segment of the domain
    j = bnd.near(x)
    bad = (bnd.crosses(P[idx], x, j) | bnd.encroaches(x, j)) & (bnd.dom[j] == dom[idx][:, None])
    ok = ~bad.any(axis=1)
    if not ok.any():
        return None
    newp[idx[ok]] = x[ok]
    # undo moves that fold or flatten a triangle (repeat: undoing one can expose another)
    a0 = _signed_area(P, tri)
    for _ in range(10):
        a1 = _signed_area(newp, tri)
        fold = (a1 * np.sign(a0) <= 1e-3 * np.abs(a0))
        if not fold.any():
            break
        v = np.unique(tri[fold])
        v = v[v >= nb]
        if not len(v):
            break
        newp[v] = P[v]
    return newp


def _signed_area(P, tri):
    a, b, c = P[tri[:, 0]], P[tri[:, 1]], P[tri[:, 2]]
    return 0.5 * ((b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0]))
