"""Stitching: terrain TIN + building shells -> one seamless, watertight, oriented surface.

Method (Camelli, Lien et al. 2012, §3.2, with quality meshing instead of the paper's plain
retriangulation):

1. Every building is placed on the ground: z0 = the ground reference (min/mean/max/centroid of
   the ground under its footprint); its bottom faces (z = 0) are dropped, the vertices of its
   bottom outlines move to the ground height, so every wall reaches exactly down to the terrain.
2. Every polyhedron edge and every terrain-boundary edge becomes a *curve*, discretised once
   (graded by the size field h = min(max_edge, near_edge + grading * distance to the nearest
   bottom outline)) and shared by the two surfaces on its sides: the seam curves (bottom
   outlines) are shared by the terrain and the walls, so the seam is conforming by construction
   (no T-junctions, gaps or overlaps), on slopes and ridges alike, because seam points get their
   height from the ground in both.
3. The terrain (boundary polygon minus the bottom outlines, courtyards kept) and every remaining
   building face (in its own plane: a wall is a 2D domain whose bottom edge follows the terrain)
   are meshed as 2D domains with their boundary points fixed. Where the mesher still inserts a
   boundary point (it refines near very short edges), the point is added to the shared curve and
   the face on the other side is re-meshed (or, for the terrain, its boundary triangle is split).
4. The surface is checked every run: one boundary loop, every other edge in exactly two
   triangles, consistent orientation, no degenerate triangles, no self-intersection between
   triangles of different patches (terrain/buildings, floating parts) found through a spatial grid.

Triangulator ([terrain] triangulator, default "cdt"): :mod:`cityseam.mesh2d.tri2d`, in this process: every
domain (the terrain and each building face) gets a constrained Delaunay triangulation (the CDT
library, MPL-2.0: results and the library itself may be shipped commercially), graded quadtree
seeds, Delaunay refinement with off-centres and frontal points (boundary segments are never split,
so no boundary point is ever inserted and the seam needs no re-meshing rounds), then
density-weighted ODT smoothing. The compiled engine (:mod:`cityseam.native`, built by make setup)
meshes the domains one by one on all cores; without it tri2d's numpy rounds pack them into one
plane. Measured on OKC (near_edge 2, bench/bench_surface.py): 217k triangles, mean Qt 0.93
(buildings 0.92), minimum 0.26; the compiled mesher takes ~0.3 s of it, the numpy one ~2.5 s, and
Netgen (155k triangles, 0.93, 0.28) ~16 CPU s. "netgen" keeps Netgen's 2D mesher
(netgen.geom2d, LGPL) in two child processes (cityseam.core.child; the pipeline process may hold
FreeCAD's OpenCASCADE); the CDT's rejects (touching or crossing boundary segments) also go there.
Shewchuk's Triangle is not used: its licence forbids commercial use without the author's permission.
Sizes: the size field grades from near_edge at the seams, down to short edges and down to the width
of narrow gaps between seams that share no vertex (so a 0.5 m strip between two buildings is meshed
at ~0.5 m instead of with slivers); gaps narrower than max(min_edge, 0.02 near_edge) are treated
as touching (the smaller building is left out and the place is reported). The footprint stage
snaps parts closer than [footprints] snap_gap (5 cm) together (:mod:`cityseam.footprints.gaps`), so such gaps
reach this stage only when that is turned off. It also simplifies outlines ([footprints] simplify,
0.1 m, :mod:`cityseam.footprints.simplify`): a round facade digitised every 0.2 m would otherwise be 0.2 m wall
panels, each meshed with triangles that small up its whole height. A wedge of terrain with a
sharp angle where two buildings touch at a point has no good triangulation at its tip (an angle of
2 deg caps Qt at 0.07): the footprint stage fills such tips ([footprints] fill_wedge_angle,
:mod:`cityseam.footprints.wedges`), so they do not reach this stage.

Shapes: xy (n,2), points (n,3) float64 in the local frame (m); faces (m,3) int64.
"""
from __future__ import annotations

import re
import time
from itertools import chain, repeat
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from cityseam.core.geometry import (face_normal, face_normals, plane_bases, ring_table, row_dots, stacked_matvec,
                       triangle_areas, triangle_corners, triangle_cross, triangle_measures, triangle_quality)
from cityseam import native
from cityseam.core.heap import retained_heap
from cityseam.core.model import Building, Cancelled, CitySeamError, Polyhedron, Surface, no_progress, paused_gc
from cityseam.core.tolerances import Tolerances

TRIANGULATOR = "netgen.geom2d"
GAP_SPACING = 1.0  # boundary spacing along a narrow gap or face, in gap widths
WIDE_SPACING = 2.0  # the largest size across a panel or along an edge wider than near_edge, in widths


# ----------------------------------------------------------------------------------------------
# the Netgen job (runs in a child process)
# ----------------------------------------------------------------------------------------------

def mesh_domains_job(arrays: dict, params: dict) -> dict:
    """Child-process entry: mesh several 2D domains with fixed boundary points (Netgen).

    arrays: uv (P,2) points of all domains; maxh (P,) local size at each point; pt_off (D+1,)
    offsets of each domain's points; seg (S,2) segments in domain-local point indices, domain
    on the left; seg_off (D+1,); dom_maxh (D,) largest size per domain.
    params: {"grading": float, "optsteps": int}.
    Returns out_uv (Q,2), out_pt_off (D+1,), out_tri (T,3) domain-local, out_tri_off (D+1,) and
    info {"failed": [[domain, message], ...]}.
    """
    from netgen.geom2d import SplineGeometry
    import netgen.meshing as nm

    from cityseam.core.child import report_progress

    nm.SetMessageImportance(0)
    uv, maxh = arrays["uv"], arrays["maxh"]
    pt_off, seg, seg_off, dom_maxh = arrays["pt_off"], arrays["seg"], arrays["seg_off"], arrays["dom_maxh"]
    grading = float(params["grading"])
    optsteps = int(params.get("optsteps", 3))
    n_dom = len(pt_off) - 1
    out_uv, out_tri, out_pt_off, out_tri_off, failed = [], [], [0], [0], []
    for d in range(n_dom):
        if d % 200 == 0:
            report_progress(d / max(n_dom, 1), f"meshing {n_dom} domains")
        p = uv[pt_off[d]:pt_off[d + 1]]
        h = maxh[pt_off[d]:pt_off[d + 1]]
        s = seg[seg_off[d]:seg_off[d + 1]]
        try:
            geo = SplineGeometry()
            ids = [geo.AppendPoint(float(x), float(y), maxh=float(hh)) for (x, y), hh in zip(p, h)]
            for a, b in s:
                geo.Append(["line", ids[a], ids[b]], leftdomain=1, rightdomain=0)
            mesh = geo.GenerateMesh(maxh=float(dom_maxh[d]), grading=grading, optsteps2d=optsteps)
            q = np.array([pt.p for pt in mesh.Points()], dtype=float)[:, :2]
            t = np.array([[v.nr for v in el.vertices] for el in mesh.Elements2D()], dtype=np.int64) - 1
            if t.size == 0:
                raise RuntimeError("no triangles")
        except Exception as exc:  # Netgen raises its own exception types
            failed.append([d, str(exc)[:200]])
            q = np.zeros((0, 2))
            t = np.zeros((0, 3), dtype=np.int64)
        out_uv.append(q)
        out_tri.append(t.reshape(-1, 3))
        out_pt_off.append(out_pt_off[-1] + len(q))
        out_tri_off.append(out_tri_off[-1] + len(t))
    report_progress(1.0, "meshed")
    return {
        "out_uv": np.concatenate(out_uv) if out_uv else np.zeros((0, 2)),
        "out_pt_off": np.array(out_pt_off, dtype=np.int64),
        "out_tri": np.concatenate(out_tri) if out_tri else np.zeros((0, 3), dtype=np.int64),
        "out_tri_off": np.array(out_tri_off, dtype=np.int64),
        "info": {"failed": failed},
    }


def _tri2d_name() -> str:
    from cityseam.mesh2d import tri2d

    return tri2d.name()


def edge_use(faces: np.ndarray):
    """Undirected edges (k,2) sorted and how many triangles use each (k,); like
    cityseam.core.geometry.edge_use, counted in a sparse matrix (several times faster on big meshes)."""
    m, counts, _ = _edge_matrix(faces)
    rows = np.repeat(np.arange(m.shape[0]), np.diff(m.indptr))
    return np.stack([rows, m.indices.astype(np.int64)], axis=1), counts


def _edge_table(faces: np.ndarray, engine: str = "auto"):
    """What the checks need of :func:`edge_use`: (the edges used by one triangle (b,2) sorted, the
    number of edges used by more than two, the number of directed edges used more than once).
    engine: "auto" (compiled, cityseam.native, when it is built), "native" or "python" (scipy)."""
    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    if engine == "native" or (engine == "auto" and native.available()):
        once, _, many, inconsistent = native.edge_table(faces, int(faces.max()) + 1 if len(faces) else 0)
        return once, many, inconsistent
    m, counts, inconsistent = _edge_matrix(faces)
    once = np.flatnonzero(counts == 1)
    rows = np.searchsorted(m.indptr, once, side="right") - 1
    return np.stack([rows, m.indices[once].astype(np.int64)], axis=1), int(np.sum(counts > 2)), inconsistent


def _edge_matrix(faces: np.ndarray):
    """The undirected edges of the triangles as an (n,n) CSR matrix in canonical form (rows and
    the columns within each row sorted; sorting by counting, in scipy's C++), how many triangles
    use each (k,) and the number of directed edges used more than once (inconsistently oriented
    neighbours), from one count: each use adds 1, plus 2**32 when the edge is traversed from the
    larger vertex id to the smaller."""
    from scipy.sparse import csr_matrix

    faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    a, b = faces.ravel(), faces[:, [1, 2, 0]].ravel()
    n = int(faces.max()) + 1 if len(faces) else 0
    m = csr_matrix((1 + (a > b).astype(np.int64) * 2 ** 32, (np.minimum(a, b), np.maximum(a, b))), shape=(n, n))
    m.sum_duplicates()
    backward = m.data >> 32
    counts = m.data & (2 ** 32 - 1)
    return m, counts, int(np.sum(counts - backward > 1) + np.sum(backward > 1))


# ----------------------------------------------------------------------------------------------
# data structures
# ----------------------------------------------------------------------------------------------

_NO_T = np.zeros(0)
_NO_IDS = np.zeros(0, dtype=np.int64)
_NO_T.flags.writeable = _NO_IDS.flags.writeable = False  # shared by every curve without inner points


class _Curve:
    """A straight edge shared by one or two domains, discretised by parameters t in [0, 1].

    a, b: global vertex ids of the ends; on_ground: a seam or the terrain boundary (z of inner
    points = ground(xy)); t: inner parameters, sorted; ids: their global ids. (A plain class with
    slots: a city makes one per outline and face edge, and their construction showed in profiles.)
    A curve of a :class:`_Curves` set that _discretise gave points reads t and ids from the set's
    tables when they are first asked for (Boston: 370,000 curves, whose pairs of slices the
    common path never needs); setting them detaches it from the tables."""

    __slots__ = ("a", "b", "on_ground", "_t", "_ids", "_set", "_k")

    def __init__(self, a: int, b: int, on_ground: bool, t: np.ndarray = _NO_T, ids: np.ndarray = _NO_IDS):
        self.a, self.b, self.on_ground, self._t, self._ids, self._set = a, b, on_ground, t, ids, None

    def _take(self) -> None:  # detached: its own arrays hold its points from now on
        cs, k, self._set = self._set, self._k, None
        self._t, self._ids = cs.points_of(k)
        cs.dirty[k] = True

    def _tabled(slot: str) -> property:  # an attribute read from the tables until it is detached
        def get(self) -> np.ndarray:
            if self._set is not None:
                self._take()
            return getattr(self, slot)

        def put(self, value) -> None:
            if self._set is not None:
                self._take()
            setattr(self, slot, value)

        return property(get, put)

    t, ids = _tabled("_t"), _tabled("_ids")
    del _tabled


class _Curves:
    """The curves as arrays: ends a, b and ground flags (k,) each, and the points _discretise gave
    them as tables: curve k's inner points are the ids first[k] .. first[k] + n_ids[k] - 1 at
    parameters t_flat[chunk[k]][t_at[k]:][:n_ids[k]], unless dirty[k] (not given by set_points,
    or its t or ids asked for or set since: its _Curve's own arrays hold them). curves[k] is curve
    k as a :class:`_Curve`, made when first asked for (Boston has 515,000 curves; the common path
    asks for none of them)."""

    def __init__(self, a, b, on_ground):
        self.a = np.asarray(a, dtype=np.int64)
        self.b = np.asarray(b, dtype=np.int64)
        self.on_ground = np.asarray(on_ground, dtype=bool)
        n = len(self.a)
        self.n_ids = np.zeros(n, dtype=np.int64)
        self.first = np.zeros(n, dtype=np.int64)
        self.t_at = np.zeros(n, dtype=np.int64)
        self.chunk = np.zeros(n, dtype=np.int64)
        self.dirty = np.ones(n, dtype=bool)  # until set_points: the curves' own (empty) arrays
        self.t_flat: list[np.ndarray] = []
        self._made: dict[int, _Curve] = {}

    def __len__(self) -> int:
        return len(self.a)

    def __getitem__(self, k) -> _Curve:
        k = int(k)
        c = self._made.get(k)
        if c is None:
            if not -len(self.a) <= k < len(self.a):
                raise IndexError(f"curve {k} of {len(self.a)}")
            k %= len(self.a)
            c = self._made[k] = _Curve(int(self.a[k]), int(self.b[k]), bool(self.on_ground[k]))
            if not self.dirty[k]:
                c._set, c._k = self, k
        return c

    def __iter__(self):
        return (self[k] for k in range(len(self)))

    def set_points(self, idx: np.ndarray, n: np.ndarray, t: np.ndarray, first: int) -> None:
        """Curves idx get n[i] inner points each, at the parameters t (concatenated, curve after
        curve), numbered consecutively from first (_Points.add)."""
        self.t_flat.append(t)
        self.n_ids[idx] = n
        self.t_at[idx] = np.cumsum(n) - n
        self.first[idx] = first + self.t_at[idx]
        self.chunk[idx] = len(self.t_flat) - 1
        self.dirty[idx] = False
        for k in set(self._made).intersection(idx.tolist()):  # curves made already read the tables
            self._made[k]._set, self._made[k]._k = self, k

    def points_of(self, k: int) -> tuple[np.ndarray, np.ndarray]:
        """(t, ids) of curve k from the tables."""
        n, at = int(self.n_ids[k]), int(self.t_at[k])
        return self.t_flat[int(self.chunk[k])][at:at + n], np.arange(self.first[k], self.first[k] + n, dtype=np.int64)


def _runs(start: np.ndarray, n: np.ndarray) -> np.ndarray:
    """The positions start[i], start[i] + 1, ..., start[i] + n[i] - 1 of every run i, concatenated."""
    n = np.asarray(n, dtype=np.int64)
    return np.repeat(np.asarray(start, dtype=np.int64) - (np.cumsum(n) - n), n) + np.arange(int(n.sum()))


def _inner_ids(curves: _Curves, sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(number of inner points (k,), their ids, concatenated curve after curve) of the curves sel:
    from the set's tables (each curve's ids consecutive) and the own arrays of its dirty curves."""
    sel = np.asarray(sel, dtype=np.int64)
    n_ids, id0 = curves.n_ids[sel], curves.first[sel]
    own = np.flatnonzero(curves.dirty[sel])  # positions in sel
    objs = [curves[c] for c in sel[own].tolist()]
    if len(own):
        n_ids = n_ids.copy()
        n_ids[own] = [len(c.ids) for c in objs]
    ids = _runs(id0, n_ids)
    if len(own):
        ids[_runs((np.cumsum(n_ids) - n_ids)[own], n_ids[own])] = \
            np.concatenate([c.ids for c in objs] + [np.zeros(0, dtype=np.int64)], dtype=np.int64)
    return n_ids, ids


@dataclass(slots=True)
class _Domain:
    """A 2D domain: the terrain (xy) or one planar building face (its own u,v basis)."""

    kind: str  # "terrain" | "face"
    patch: int
    loops: list  # list of loops; a loop is a list of (curve index, forward: bool)
    origin: np.ndarray = None  # (3,) point of the plane (faces)
    u: np.ndarray = None
    v: np.ndarray = None
    normal: np.ndarray = None
    maxh: float = 50.0
    result: tuple = None  # (uv (q,2), tri (t,3), gid (q,) global ids or -1); see _result_of
    exact: bool = False  # its mesh holds every point its curves had when it was meshed (_harvest)
    pack: tuple = None  # (_Pack, k): its exact mesh is the k-th of a pack's, and result is None


class _Pack:
    """The exact meshes (each beginning with its input points, unchanged) of one mesher call's
    domains, kept in the mesher's arrays: domain doms[k]'s points are uv[p_off[k]:p_off[k + 1]], its
    triangles tri[t_off[k]:t_off[k + 1]] (local indices), the global ids of its input points
    gids[g_off[k]:g_off[k + 1]]; ids (after _harvest) the global id of every point (-1: inner).
    Boston's 185,000 faces are assembled from these arrays, not from 185,000 tuples of slices."""

    __slots__ = ("doms", "uv", "tri", "p_off", "t_off", "gids", "g_off", "ids")

    def __init__(self, doms, uv, tri, p_off, t_off, gids, g_off):
        self.doms, self.uv, self.tri, self.gids = np.asarray(doms, dtype=np.int64), uv, tri, gids
        self.p_off, self.t_off = np.asarray(p_off, dtype=np.int64), np.asarray(t_off, dtype=np.int64)
        self.g_off = None if g_off is None else np.asarray(g_off, dtype=np.int64)
        self.ids = None

    def set_ids(self, ks: np.ndarray) -> None:
        """The ids of the points of meshes ks: their input points' global ids, then -1."""
        if self.ids is None:
            self.ids = np.full(len(self.uv), -1, dtype=np.int64)
        n_in = self.g_off[ks + 1] - self.g_off[ks]
        self.ids[_runs(self.p_off[ks], n_in)] = self.gids[_runs(self.g_off[ks], n_in)]

    def result(self, k: int) -> tuple:
        """Mesh k as a domain's result (uv, tri, gid): views of the pack's arrays."""
        a, b = int(self.p_off[k]), int(self.p_off[k + 1])
        return self.uv[a:b], self.tri[int(self.t_off[k]):int(self.t_off[k + 1])], self.ids[a:b]


def _result_of(dom: _Domain) -> tuple:
    """The domain's mesh (uv, tri, gid), taken out of its pack when it is in one."""
    if dom.result is None and dom.pack is not None:
        dom.result = dom.pack[0].result(dom.pack[1])
        dom.pack = None
    return dom.result


def _curve_ends(curves: _Curves, idx=None) -> tuple[np.ndarray, np.ndarray]:
    """(a, b) (k,) of the curves idx (all when None)."""
    return (curves.a, curves.b) if idx is None else (curves.a[idx], curves.b[idx])


def _face_table(doms: list, attr: str) -> np.ndarray:
    """(len(doms), 3): each face domain's origin, u, v or normal (attr), zeros for the terrain. One
    concatenate with a dtype: several times faster than np.array of 185,000 rows (Boston)."""
    zero = np.zeros(3)
    return np.concatenate([getattr(dom, attr) if dom.kind == "face" else zero for dom in doms] + [np.zeros(0)],
                          dtype=float).reshape(-1, 3)


def _curves_of(dom: _Domain) -> list:
    """The curves of a domain's loops, in loop order."""
    return [ci for loop in dom.loops for ci, _ in loop]


class _Points:
    """The growing global vertex table."""

    def __init__(self):
        self.chunks: list[np.ndarray] = []
        self.n = 0

    def add(self, p: np.ndarray) -> np.ndarray:
        p = np.asarray(p, dtype=float).reshape(-1, 3)
        ids = np.arange(self.n, self.n + len(p), dtype=np.int64)
        self.chunks.append(p)
        self.n += len(p)
        return ids

    def array(self) -> np.ndarray:
        return np.concatenate(self.chunks) if self.chunks else np.zeros((0, 3))


class _Edges:
    """The edges named by the placement's loops, in order. Each undirected edge becomes one curve,
    numbered by first appearance; a curve is on the ground when any of its edges is."""

    def __init__(self):
        self.a: list[int] = []
        self.b: list[int] = []
        self.ground: list[range] = []  # the positions of the edges on the ground
        self.curve_of: np.ndarray = None  # each edge's curve (to_curves)

    def add(self, a: list, b: list, on_ground: bool) -> range:
        """Edges a[i] -> b[i]; returns their positions (a loop is a list of such ranges)."""
        start = len(self.a)
        self.a += a
        self.b += b
        if on_ground:
            self.ground.append(range(start, len(self.a)))
        return range(start, len(self.a))

    def add_loops(self, loops: list) -> list:
        """Closed loops of vertex ids, off the ground: their edges' ranges, a list per loop."""
        a, b, out = self.a, self.b, []
        for g in loops:
            start = len(a)
            a += g
            b += g[1:] + g[:1]
            out.append([range(start, len(a))])
        return out

    def to_curves(self, n_points: int, domains: list) -> "_Curves":
        """The curves; replaces the domains' loops (lists of edge ranges) by lists of (curve, forward)."""
        a, b = np.array(self.a, dtype=np.int64), np.array(self.b, dtype=np.int64)
        lo, hi = np.minimum(a, b), np.maximum(a, b)
        _, first, inv = np.unique(lo * n_points + hi, return_index=True, return_inverse=True)
        order = np.argsort(first)
        rank = np.zeros(len(first), dtype=np.int64)
        rank[order] = np.arange(len(first))
        ci = rank[inv.reshape(-1)]
        self.curve_of = ci  # each edge's curve
        ground = np.zeros(len(first), dtype=bool)
        on = np.zeros(len(a), dtype=bool)
        for r in self.ground:
            on[r.start:r.stop] = True
        ground[ci[on]] = True
        refs = list(zip(ci.tolist(), (a == lo).tolist()))
        for dom in domains:  # most loops are one range (a face's loop): one list slice
            dom.loops = [refs[loop[0].start:loop[0].stop] if len(loop) == 1 else
                         list(chain.from_iterable(refs[r.start:r.stop] for r in loop)) for loop in dom.loops]
        return _Curves(lo[first[order]], hi[first[order]], ground)


def patch_word(bid: str) -> str:
    """'building_<bid>' as an OpenFOAM word (letters, digits, underscores)."""
    w = re.sub(r"[^A-Za-z0-9_]", "_", str(bid))
    return f"building_{w}"


# ----------------------------------------------------------------------------------------------
# placement: the ground reference
# ----------------------------------------------------------------------------------------------

def _footprint_polygons(buildings: list[Building], bottoms: list[list[list[np.ndarray]]]) -> list:
    """Each building's ground footprint as a shapely geometry: the valid union of its bottom faces
    (bottoms[k]: per face, its 3D loops, outer first), else the hull of its vertices. The same
    GEOS calls per building as one at a time, made for all buildings at once."""
    import shapely

    coords, ring_of, poly_of, bld_of = [], [], [], []
    n_rings = n_polys = 0
    for k, faces in enumerate(bottoms):
        for loops in faces:
            for loop in loops:
                coords.append(np.asarray(loop)[:, :2])
                ring_of.append(np.full(len(loop), n_rings))
                poly_of.append(n_polys)
                n_rings += 1
            bld_of.append(k)
            n_polys += 1
    out = [None] * len(buildings)
    if n_polys:
        rings = shapely.linearrings(np.concatenate(coords), indices=np.concatenate(ring_of))
        polys = shapely.polygons(rings, indices=np.array(poly_of))
        bld_of = np.array(bld_of)
        count = np.bincount(bld_of, minlength=len(buildings))
        grid = np.full((len(buildings), int(count.max())), None, dtype=object)  # one row per building
        col = np.arange(n_polys) - (np.cumsum(count) - count)[bld_of]
        grid[bld_of, col] = polys
        has = np.flatnonzero(count)
        for k, geom in zip(has.tolist(), shapely.make_valid(shapely.union_all(grid[has], axis=1)).tolist()):
            out[k] = geom
    for k in np.flatnonzero([g is None for g in out]).tolist():
        pts = np.concatenate([p.vertices[:, :2] for p in buildings[k].polyhedra])
        out[k] = shapely.MultiPoint(pts).convex_hull
    return out


def ground_reference(geom, ground, how: str, spacing: float) -> float:
    """Reference ground height (m) under a footprint: "min" | "mean" | "max" | "centroid".

    Samples the footprint's boundary every spacing/4 and a grid of interior points ``spacing`` (m) apart.
    """
    return float(ground_references([geom], ground, how, spacing)[0])


def ground_references(geoms: list, ground, how: str, spacing: float) -> np.ndarray:
    """:func:`ground_reference` of many footprints (n,): the same values, with one ground sample
    and one point-in-polygon call for all of them."""
    import shapely

    from cityseam.ingest.dem import FlatGround

    if isinstance(ground, FlatGround):  # one height everywhere
        return np.full(len(geoms), float(ground.elevation))
    if how == "centroid":
        xy = []
        for geom in geoms:
            c = geom.centroid
            if not geom.covers(c):
                c = geom.representative_point()
            xy.append([c.x, c.y])
        return ground.sample(np.array(xy).reshape(-1, 2))
    geoms = np.array(geoms, dtype=object)
    bounds = shapely.bounds(geoms)
    spacing = np.maximum(np.maximum(spacing, np.max(bounds[:, 2:] - bounds[:, :2], axis=1) / 200.0), 1e-3)
    # the boundaries, every spacing/4
    line = np.flatnonzero(shapely.get_type_id(geoms) != shapely.GeometryType.POINT)
    b_xy, b_of = shapely.get_coordinates(shapely.segmentize(shapely.boundary(geoms[line]), spacing[line] / 4),
                                         return_index=True)
    b_of = line[b_of]
    # a grid of interior points, spacing apart
    grid, g_of = [], []
    for k, ((xmin, ymin, xmax, ymax), h) in enumerate(zip(bounds.tolist(), spacing.tolist())):
        gx = np.arange(xmin + h / 2, xmax, h)
        gy = np.arange(ymin + h / 2, ymax, h)
        if len(gx) and len(gy):
            X, Y = np.meshgrid(gx, gy)
            grid.append(np.stack([X.ravel(), Y.ravel()], axis=1))
            g_of.append(np.full(grid[-1].shape[0], k))
    if grid:
        grid, g_of = np.concatenate(grid), np.concatenate(g_of)
        shapely.prepare(geoms)
        inside = shapely.contains_xy(geoms[g_of], grid[:, 0], grid[:, 1])
        grid, g_of = grid[inside], g_of[inside]
    else:
        grid, g_of = np.zeros((0, 2)), np.zeros(0, dtype=np.int64)
    # each footprint's heights: its boundary's, then its grid's (both grouped by footprint), or
    # its centroid's when it has no point
    # (all at once: the samples sorted by footprint, boundary ones first, then reduced per footprint)
    z = np.concatenate([ground.sample(b_xy), ground.sample(grid)])
    of = np.concatenate([b_of, g_of]).astype(np.int64)
    order = np.argsort(of, kind="stable")
    z, of = z[order], of[order]
    count = np.bincount(of, minlength=len(geoms))
    out = np.zeros(len(geoms))
    has = np.flatnonzero(count)
    if len(has):
        at = np.searchsorted(of, has)
        if how == "mean":
            out[has] = np.add.reduceat(z, at) / count[has]
        else:
            out[has] = (np.minimum if how == "min" else np.maximum).reduceat(z, at)
    for k in np.flatnonzero(count == 0).tolist():  # no sample inside: its centroid's height
        c = geoms[k].centroid
        out[k] = float(ground.sample(np.array([[c.x, c.y]]))[0])
    return out


# ----------------------------------------------------------------------------------------------
# the surface
# ----------------------------------------------------------------------------------------------

def build_surface(buildings: list[Building], ground, boundary: np.ndarray, cfg_terrain: dict,
                  cfg_fp: dict, tol: Tolerances, progress=no_progress, cancel=None) -> tuple[Surface, dict]:
    """The seamless surface of terrain and buildings, and the report's "surface" section.

    buildings: united buildings at base 0 (polyhedra + bottom outlines); ground: anything with
    ``sample((n,2)) -> (n,)``; boundary: (k,2) CCW polygon (local frame), the terrain's outer
    edge, whose vertices are kept; cfg_terrain: near_edge, max_edge, grading; cfg_fp:
    ground_reference. Raises CitySeamError when a building lies outside the boundary or the
    result fails its checks badly (the report still lists every count).
    """
    # it makes a million small objects and no cycles, and large arrays by the thousand
    with paused_gc(), retained_heap():
        return _build_surface(buildings, ground, boundary, cfg_terrain, cfg_fp, tol, progress, cancel)


def _build_surface(buildings, ground, boundary, cfg_terrain, cfg_fp, tol, progress, cancel):
    t_start = time.perf_counter()
    timings: dict[str, float] = {}
    near = float(cfg_terrain.get("near_edge", 2.0))
    hmax = float(cfg_terrain.get("max_edge", 50.0))
    grading = float(cfg_terrain.get("grading", 0.3))
    how = cfg_fp.get("ground_reference", "min")
    res = (getattr(ground, "report", {}) or {}).get("resolution_m") or near
    boundary = np.asarray(boundary, dtype=float).reshape(-1, 2)
    if len(boundary) < 3:
        raise CitySeamError("terrain boundary: needs at least 3 vertices")
    from cityseam.core.geometry import ring_area
    if ring_area(boundary) <= 0:
        boundary = boundary[::-1]
    notes: list[str] = []

    def check_cancel():
        if cancel is not None and cancel.cancelled:
            raise Cancelled("cancelled by the user")

    # ---------------- 1. placement -----------------------------------------------------------
    progress("placing buildings on the ground", 0.0)
    import shapely

    bpoly = shapely.Polygon(boundary)
    P = _Points()
    edges = _Edges()  # every loop's edges; they become the curves when the placement is done
    ground_vid: dict[tuple[int, int], int] = {}  # snapped (x, y) of bottom vertices -> global id
    domains: list[_Domain] = []
    seams: list[range] = []  # terrain loops: edges with the terrain on the left
    patch_names = ["terrain"]
    used_names = {"terrain"}
    lifted = []
    building_info = []
    on_ground = []  # the bottom vertices' (k,3) rows in P, whose z the ground gives
    q = tol.precision

    thr = max(tol.min_edge, 0.01 * near)
    prepared = _prepare(buildings, tol, thr)
    collapsed = sum(p[3] for p in prepared)
    # the three searches at once (shapely's array calls release the GIL), each over all buildings:
    # slivers are within one building and gaps between two, so those of buildings left out by an
    # earlier search are dropped afterwards (the same results as searching only the others)
    with ThreadPoolExecutor(max_workers=3) as ex:
        jobs = [ex.submit(_touching, buildings, prepared, tol),
                ex.submit(_slivers, buildings, prepared, {}, tol.min_edge),
                ex.submit(_hairline_gaps, buildings, prepared, {}, max(tol.min_edge, 0.05 * near))]
        excluded = jobs[0].result()
        excluded.update({k: v for k, v in jobs[1].result().items() if k not in excluded})
        gaps = [g for g in jobs[2].result() if not any(bid in excluded for bid in g["buildings"])]
    # the narrowest gaps are treated as touching: a terrain strip a few mm wide between two
    # near-parallel walls can only be meshed with slivers (Cape Town: 1.35 mm between two OSM
    # outlines gave 8 triangles below Qt 0.1 and 4 degenerate ones); wider gaps get sizes graded
    # down to their width (_SizeField)
    hair = max(tol.min_edge, 0.02 * near)
    area_of = {b.bid: p[2].area for b, p in zip(buildings, prepared)}
    for g in gaps:
        g["treated_as"] = "gap (sizes graded down to its width)"
        if g["gap_m"] < hair:
            small = min(g["buildings"], key=lambda bid: area_of[bid])
            other = [x for x in g["buildings"] if x != small][0]
            g["treated_as"] = f"touching (narrower than {hair:g} m): building {small} left out"
            excluded.setdefault(small, f"its footprint is {g['gap_m']} m from building {other}, narrower than "
                                       f"{hair:g} m (max(min_edge, 0.02 near_edge)): treated as touching, and "
                                       f"touching separate buildings cannot be stitched (unite them, or snap "
                                       f"them together in the footprints); left out of the seamless surface")
    placed = [k for k, b in enumerate(buildings) if b.bid not in excluded]
    z0 = ground_references([prepared[k][2] for k in placed], ground, how, max(res / 2.0, near)) if placed else []
    lift = _needed_lifts([prepared[k][0] for k in placed], z0, ground, res, max(0.25 * near, 10 * tol.min_edge), tol)
    z0s, lifts = dict(zip(placed, np.asarray(z0).tolist())), dict(zip(placed, lift.tolist()))
    frames = _face_frames([prepared[k][0] for k in placed])
    shapely.prepare(bpoly)
    inside = dict(zip(placed, shapely.contains(bpoly, [prepared[k][2] for k in placed]).tolist()))
    later = []  # per polyhedron: (its seam edges (a, b), (gid, faces, patch, normals, us, vs, origins) or None)
    for kb, (b, (per_poly, bottoms, fp_geom, _)) in enumerate(zip(buildings, prepared)):
        check_cancel()
        if b.bid in excluded:
            continue
        name = patch_word(b.bid)
        k = 1
        while name in used_names:
            k += 1
            name = f"{patch_word(b.bid)}_{k}"
        used_names.add(name)
        patch_id = len(patch_names)
        patch_names.append(name)
        if not inside[kb]:
            raise CitySeamError(f"building {b.bid}: its footprint is not inside the terrain boundary "
                                f"(bounds {tuple(round(v, 1) for v in fp_geom.bounds)})")
        z0, lift = z0s[kb], lifts[kb]
        if lift > 0:
            z0 += lift
            lifted.append({"building": b.bid, "lift_m": round(float(lift), 3)})
        building_info.append({"building": b.bid, "patch": name, "z0": float(z0)})

        # ---------------- 2. vertices, curves and face domains --------------------------------
        for poly, V, is_bottom, normals in per_poly:
            bottom_v = np.abs(V[:, 2]) <= tol.precision
            gid = np.full(len(V), -1, dtype=np.int64)
            # bottom vertices: merged by snapped xy (shared with the terrain), height from the ground
            bi = np.nonzero(bottom_v)[0]
            if len(bi):
                keys = list(map(tuple, np.round(V[bi, :2] / q).astype(np.int64).tolist()))
                fresh = {}
                for j, kk in zip(bi, keys):
                    if kk not in ground_vid and kk not in fresh:
                        fresh[kk] = j
                if fresh:
                    js = np.array(list(fresh.values()))
                    fresh_xyz = np.zeros((len(js), 3))  # z from the ground after the loop
                    fresh_xyz[:, :2] = V[js, :2]
                    ids = P.add(fresh_xyz)
                    on_ground.append(fresh_xyz)
                    for kk, g in zip(fresh, ids.tolist()):
                        ground_vid[kk] = g
                gid[bi] = [ground_vid[kk] for kk in keys]
            oi = np.nonzero(~bottom_v)[0]
            if len(oi):
                gid[oi] = P.add(V[oi] + np.array([0.0, 0.0, z0]))
            # seam curves: directed edges of the bottom faces not shared by two bottom faces
            directed = {}
            for face, bot in zip(poly.faces, is_bottom):
                if not bot:
                    continue
                for loop in face:
                    loop = gid[np.asarray(loop)].tolist()
                    for a_, b_ in zip(loop, loop[1:] + loop[:1]):
                        if a_ == b_:
                            continue
                        if (b_, a_) in directed:
                            del directed[(b_, a_)]
                        else:
                            directed[(a_, b_)] = True
            # the bottom face is seen from below: the terrain lies to the left seen from above
            seam_ab = ([a_ for a_, _ in directed], [b_ for _, b_ in directed])
            faces, skipped, us, vs = next(frames)
            notes += [f"building {b.bid}: a face without area was skipped"] * skipped
            if not faces:
                later.append((seam_ab, None))
                continue
            origins = V[[poly.faces[f][0][0] for f in faces]] + np.array([0, 0, z0])
            later.append((seam_ab, (gid, [poly.faces[f] for f in faces], patch_id, normals[faces], us, vs, origins)))
        n_given = len(b.bottom_outlines)
        n_found = sum(len(l) for l in bottoms)
        if n_given and n_given != n_found:
            notes.append(f"building {b.bid}: {n_found} bottom loop(s) in the polyhedra, "
                         f"{n_given} bottom outline loop(s) given")

    # every polyhedron's seam edges, then its faces' loops and domains, in the placement's order
    # (which numbers the curves); the faces' loops of all polyhedra in one call
    loops_of = iter(_face_loops([rest[:2] for _, rest in later if rest is not None]))
    frame_rows = [np.zeros((1, 4, 3))]  # each domain's (origin, u, v, normal), the terrain's zeros
    face_edges = []  # each face domain's edges: (first, end), in the domains' order
    for seam_ab, rest in later:
        seams.append(edges.add(*seam_ab, True))
        if rest is None:
            continue
        _, _, patch_id, normals, us, vs, origins = rest
        kept = []
        for f, (loops, n, u, v, origin) in enumerate(zip(next(loops_of), normals, us, vs, origins)):
            e0 = len(edges.a)
            loops = edges.add_loops(loops)
            if loops:
                face_edges.append((e0, len(edges.a)))
                domains.append(_Domain(kind="face", patch=patch_id, loops=loops, origin=origin, u=u, v=v,
                                       normal=n, maxh=hmax))
                kept.append(f)
        if kept:
            frame_rows.append(np.stack([origins, us, vs, normals], axis=1)[kept])
    del later
    frames = np.concatenate(frame_rows, dtype=float)
    tables = {a: np.ascontiguousarray(frames[:, k]) for k, a in enumerate(("origin", "u", "v", "normal"))}
    del frames, frame_rows

    if on_ground:  # the bottom vertices' heights, in one call (P holds these arrays)
        z = ground.sample(np.concatenate([xyz[:, :2] for xyz in on_ground]))
        for xyz, zk in zip(on_ground, np.split(z, np.cumsum([len(xyz) for xyz in on_ground])[:-1])):
            xyz[:, 2] = zk

    # terrain boundary: vertices kept, curves on the ground
    bids = P.add(np.c_[boundary, ground.sample(boundary)])
    bids = bids.tolist()
    terrain_loop = [edges.add(bids, bids[1:] + bids[:1], True)]
    domains.insert(0, _Domain(kind="terrain", patch=0, loops=[terrain_loop, seams], maxh=hmax))
    curves = edges.to_curves(P.n, domains)
    seam_curves = [c for c, _ in domains[0].loops[1]]
    timings["place"] = time.perf_counter() - t_start

    # ---------------- 3. size field and curve discretisation ----------------------------------
    t0 = time.perf_counter()
    X = P.array()
    # each face's curves in loop order (its edges are consecutive): one flat array and the counts
    e0, e1 = np.array(face_edges, dtype=np.int64).reshape(-1, 2).T
    face_loops = (edges.curve_of[_runs(e0, e1 - e0)], e1 - e0)
    size = _SizeField(X, curves, seam_curves, near, hmax, grading, floor=hair, face_curves=face_loops, face_floor=thr)
    # the terrain's curves first: its mesh (the largest domain) starts while the faces' other
    # curves are discretised and their inputs prepared (_mesh); the curves come out the same
    in_terrain = np.zeros(len(curves), dtype=bool)
    in_terrain[_curves_of(domains[0])] = True
    h_known = np.concatenate(_discretise(curves, X, P, ground, size, idx=np.flatnonzero(in_terrain)))
    rest = [np.flatnonzero(~in_terrain)]  # emptied once they are discretised
    timings["discretise"] = time.perf_counter() - t0
    check_cancel()

    def discretise_rest():  # their ends are points of X, whose sizes h_known holds
        t1 = time.perf_counter()
        _, h_new = _discretise(curves, X, P, ground, size, h_known[:len(X)], idx=rest.pop())
        timings["discretise"] += time.perf_counter() - t1
        return h_new

    # ---------------- 4. meshing rounds -----------------------------------------------------
    t0, t_disc = time.perf_counter(), timings["discretise"]
    stats = {"collapsed_short_edges": collapsed, "inserted_boundary_points": 0, "remeshed_faces": 0, "split_triangles": 0, "fallback_faces": 0}
    todo = list(range(len(domains)))
    optsteps = int(cfg_terrain.get("netgen_optsteps", 3))  # not a schema key: benchmarks only
    triangulator = str(cfg_terrain.get("triangulator", "cdt"))
    if triangulator == "cdt":
        from cityseam.mesh2d import tri2d
        if not tri2d.available():
            notes.append("the pythoncdt package is missing: Netgen meshes the surface (slower)")
            triangulator = "netgen"
        elif not tri2d.native.available():
            notes.append("the compiled mesher is not built (make native): the numpy mesher ran (slower)")
    if triangulator not in ("cdt", "netgen"):
        raise CitySeamError(f"[terrain] triangulator = {triangulator!r}: allowed are 'cdt' and 'netgen'")
    changed: set[int] = set()  # the curves that got points from the meshes (_harvest)
    for rnd in range(3):
        if not todo:
            break
        X = P.array()
        _mesh(domains, todo, curves, X, size, h_known, grading, optsteps, ground, progress, cancel, stats, notes,
              triangulator, before_faces=discretise_rest if rest else None, points=P, tables=tables)
        inserted = _harvest(domains, todo, curves, P, ground, tol)
        changed.update(inserted)
        stats["inserted_boundary_points"] += sum(inserted.values())
        if rnd == 2 or not inserted:
            break
        todo = [d for d, dom in enumerate(domains) if dom.kind == "face" and
                any(ci in inserted for loop in dom.loops for ci, _ in loop) and _misses(dom, curves)]
        stats["remeshed_faces"] += len(todo)
    timings["mesh"] = time.perf_counter() - t0 - (timings["discretise"] - t_disc)

    # ---------------- 5. assembly ------------------------------------------------------------
    t0 = time.perf_counter()
    V, F, Pt, counts = _assemble(domains, curves, P.array(), ground, stats, changed, tables)
    # the self-intersection check (compiled, the GIL released) on a thread from here on, its grid
    # cell from about 100,000 of the triangles: the count depends on neither the orientation nor
    # the vertex numbering, so it runs while those are settled and the other checks are taken
    ex = ThreadPoolExecutor(max_workers=1)
    try:
        sample = F[::max(1, len(F) // 100_000)]
        crossings = ex.submit(self_intersections, V, F, Pt, _grid_cell(triangle_areas(V, sample)))
        # orient: terrain up, faces along their outward normal
        F = _orient(V, F, domains, counts, normal=tables["normal"])
        V, F = _compact(V, F)
        F, Pt, repaired, edges = _repair_t_junctions(V, F, Pt, tol)
        stats["t_junctions_repaired"] = repaired
        if repaired:  # triangles split: the check again, on the surface as it now is
            crossings.cancel()
            crossings = ex.submit(self_intersections, V, F, Pt, _grid_cell(triangle_areas(V, sample)))
        surface = Surface(vertices=V, faces=F, patch=Pt, patch_names=patch_names)
        timings["assemble"] = time.perf_counter() - t0

        # ---------------- 6. checks and report -------------------------------------------------
        t0 = time.perf_counter()
        from .quality import qt_statistics

        # the triangles' measures, the other checks, the Qt statistics and the terrain fit are
        # taken here meanwhile
        area, q, nz = triangle_measures(surface.vertices, surface.faces)
        qt = qt_statistics(surface, q, nz)
        fit = terrain_fit(surface, ground)
        report = check_surface(surface, tol, q, edges, area, crossings)
    finally:
        ex.shutdown(wait=True, cancel_futures=True)
    report["terrain_fit"] = fit
    timings["check"] = time.perf_counter() - t0
    timings["total"] = time.perf_counter() - t_start
    report.update({
        "triangulator": TRIANGULATOR if triangulator == "netgen" else _tri2d_name(),
        "buildings": len(buildings),
        "ground_reference": how,
        "lifted": lifted,
        "excluded": [{"building": k, "reason": v} for k, v in excluded.items()],
        "hairline_gaps": gaps,
        "seam": stats,
        "notes": notes,
        "timings": {k: round(v, 3) for k, v in timings.items()},
    })
    report["qt"] = qt
    # where the worst triangles are (users fix those places in their data): typically a terrain
    # triangle between boundary points at a corner sharper than ~6 degrees in an outline
    bad = np.flatnonzero(q < 0.1)
    bad = bad[np.argsort(q[bad])][:20]
    c = surface.vertices[surface.faces[bad]].mean(axis=1)
    report["poor_triangles"] = [{"patch": patch_names[int(surface.patch[i])], "qt": round(float(q[i]), 4),
                                 "at_local_xy": [round(float(x), 3), round(float(y), 3)]}
                                for i, (x, y) in zip(bad.tolist(), c[:, :2].tolist())]
    if report["non_manifold_edges"] or report["inconsistent_edges"]:
        report["broken_edges"] = broken_edges(surface)
    progress("surface done", 1.0)
    return surface, report


def broken_edges(surface: Surface, limit: int = 20) -> list[dict]:
    """Where the surface is not a manifold (users and developers look there): up to ``limit`` edges
    shared by more than two triangles, then up to ``limit`` directed edges two triangles run the
    same way (inconsistent orientation), each with its midpoint (local frame) and the patches of
    the triangles on it."""
    V, F, patch = surface.vertices, np.asarray(surface.faces, np.int64), np.asarray(surface.patch)
    a, b = F.ravel(), F[:, [1, 2, 0]].ravel()
    tri = np.repeat(np.arange(len(F)), 3)
    n = len(V)
    out = []
    for kind, key in (("non-manifold", np.minimum(a, b) * n + np.maximum(a, b)), ("inconsistent", a * n + b)):
        uniq, inv, cnt = np.unique(key, return_inverse=True, return_counts=True)
        for k in np.flatnonzero(cnt > (2 if kind == "non-manifold" else 1))[:limit].tolist():
            u, w = divmod(int(uniq[k]), n)
            on = tri[inv.reshape(-1) == k]
            m = 0.5 * (V[u] + V[w])
            out.append({"kind": kind, "triangles": int(len(on)),
                        "patches": sorted({surface.patch_names[int(p)] for p in patch[on]}),
                        "at_local_xyz": [round(float(x), 3) for x in m]})
    return out


class _SizeField:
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
        from scipy.spatial import cKDTree

        self.near, self.hmax, self.grading = near, hmax, grading
        seam = sorted(set(seam_curves))
        if seam:  # points every near/2 along every seam curve, ends included
            ea, eb = _curve_ends(curves, seam)
            A, B = X[ea], X[eb]
            n = np.maximum(2, np.ceil(np.linalg.norm(B - A, axis=1) / (near / 2)).astype(np.int64) + 1)
            k = np.repeat(np.arange(len(seam)), n)
            s = ((np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)) / np.repeat(n - 1, n))[:, None]
            seam_pts = A[k] * (1 - s) + B[k] * s
        else:
            seam_pts = np.zeros((0, 3))
        ends = _curve_ends(curves)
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
            jobs = [ex.submit(_seam_gaps, X, curves, seam, near, floor),
                    ex.submit(_face_gaps, X, curves, face_curves, near, face_floor, 64, pairs, ends)]
            gaps = [j.result() for j in jobs]
        self.gaps = _Gaps(*(np.concatenate(v) for v in zip(*gaps)))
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


class _Gaps(NamedTuple):
    """Narrow places between pairs of curves: curves ci, cj (g,), narrowest gap (g,) (m), and
    points along both curves where the other one is near, (k,3), with their local gap widths (k,)
    (gap after gap, the points along ci first)."""

    ci: np.ndarray
    cj: np.ndarray
    gap: np.ndarray
    pts: np.ndarray
    wid: np.ndarray


def _no_gaps() -> _Gaps:
    return _Gaps(np.zeros(0, dtype=np.int64), np.zeros(0, dtype=np.int64), np.zeros(0), np.zeros((0, 3)), np.zeros(0))


def _seam_gaps(X, curves, seam_ids, near, floor) -> _Gaps:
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
    ea, eb = _curve_ends(curves, seam_ids)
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
    return _Gaps(seam_ids[i], seam_ids[j], gap, pts, wid)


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


def _face_gaps(X, curves, face_curves, near, floor, max_curves=64, pairs=None, ends=None) -> _Gaps:
    """Narrow places inside building faces: pairs of a face's curves that share no vertex and come
    closer than ``near`` (3D). Same output as :func:`_seam_gaps`. Faces with more than
    ``max_curves`` curves are checked only between curves whose boxes come within ``near``.
    pairs: :func:`_face_curve_pairs` of these arguments, and ends: the curves' end vertices (ea,
    eb), when the caller has them."""
    ci, cj, _ = _face_curve_pairs(X, curves, face_curves, near, max_curves) if pairs is None else pairs
    if not len(ci):
        return _no_gaps()
    ea, eb = _curve_ends(curves) if ends is None else ends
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
    return _Gaps(ci, cj, gap, pts, wid)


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
        ea, eb = _curve_ends(curves, cl)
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


def _curves_xyz(cs: list[_Curve], X: np.ndarray, ts: list[np.ndarray], ground) -> np.ndarray:
    """(k,3) points at parameters ts[i] on curves cs[i], concatenated (on ground curves: xy
    interpolated, z from the ground, sampled once for all of them)."""
    cnt = [len(t) for t in ts]
    t = np.concatenate([np.asarray(t, float) for t in ts]) if ts else np.zeros(0)
    a, b = (np.repeat([getattr(c, end) for c in cs], cnt).astype(np.int64) for end in ("a", "b"))
    return _points_on(X, a, b, np.repeat([c.on_ground for c in cs], cnt).astype(bool), t, ground)


def _points_on(X, a, b, on_ground, t, ground) -> np.ndarray:
    """Points (k,3) at parameters t (k,) on the segments X[a]-X[b] (z from the ground where on_ground)."""
    t = t[:, None]
    p = X[a] * (1 - t) + X[b] * t
    if on_ground.any():
        p[on_ground, 2] = ground.sample(p[on_ground, :2])
    return p


def _discretise(curves: "_Curves", X, P: _Points, ground, size: _SizeField, h_end: np.ndarray = None, idx=None):
    """Graded inner points on every curve: ~ one piece per h(s) of arc, equidistributed. Returns
    (h at the points X (the curves' ends), h at the points added, in the order of their ids), which
    _mesh then needs not ask for again; h_end: the first when known (from an earlier call on other
    curves with the same X). The added points' sizes are the samples' h, linear between them (the
    model the pieces were counted with, within the samples' fineness of the field). idx: the
    curves of the :class:`_Curves` set ``curves`` to discretise (None: all); its tables get the
    points."""
    if h_end is None:
        h_end = size(X)  # every curve end is a point of X: h once per point, not once per curve end
    idx = np.arange(len(curves)) if idx is None else np.asarray(idx, dtype=np.int64)
    if not len(idx):
        return h_end, np.zeros(0)
    a, b, on_ground = curves.a[idx], curves.b[idx], curves.on_ground[idx]
    A, B = X[a], X[b]
    L = np.linalg.norm(B - A, axis=1)
    s, h, off, cid = _curve_samples(L, h_end[a], h_end[b], A, B, size)
    # pieces per curve = the integral of L/h over t, with h linear between samples (exact for
    # a cone of the field), all curves at once: one running integral over the concatenated
    # samples, restarted at each curve's first sample
    h = np.maximum(h, 1e-9)
    h0, h1 = h[:-1], h[1:]
    dh = h1 - h0
    curved = np.abs(dh) > 1e-6 * h0
    inc = np.zeros(len(s))
    inc[1:] = L[cid[1:]] * np.diff(s) * np.where(curved, np.log(h1 / h0) / np.where(curved, dh, 1.0), 2.0 / (h0 + h1))
    inc[off[:-1]] = 0.0
    cum = np.cumsum(inc)
    base = cum[off[:-1]]
    total = cum[off[1:] - 1] - base
    n = np.maximum(1, np.round(total)).astype(np.int64)
    k_of = np.repeat(np.arange(len(a)), n - 1)
    j = np.arange(int((n - 1).sum())) - np.repeat(np.cumsum(n - 1) - (n - 1), n - 1) + 1
    target = base[k_of] + j * total[k_of] / n[k_of]
    # cum is non-decreasing over the concatenation (each curve starts at its predecessor's end)
    pos = np.searchsorted(cum, target, side="right") - 1
    pos = np.clip(pos, off[k_of], off[k_of + 1] - 2)
    # within its interval, where the integral of L/h (h linear) reaches the target: exact
    ds, ha, dh, Lk = s[pos + 1] - s[pos], h[pos], h[pos + 1] - h[pos], L[k_of]
    r = np.maximum(target - cum[pos], 0.0)
    bent = np.abs(dh) > 1e-6 * ha
    x = np.where(bent, ds * ha / np.where(bent, dh, 1.0) * np.expm1(r * dh / (Lk * np.maximum(ds, 1e-300))), r * ha / Lk)
    x = np.clip(x, 0.0, ds)
    tt = s[pos] + x
    h_new = ha + dh * (x / np.maximum(ds, 1e-300))
    ids = P.add(_points_on(X, a[k_of], b[k_of], on_ground[k_of], tt, ground))
    curves.set_points(idx, n - 1, tt, int(ids[0]) if len(ids) else P.n)  # consecutive ids, curve after curve
    return h_end, h_new


def _curve_samples(L, h_a, h_b, A, B, size, fine=2.0, max_split=16, rounds=64):
    """Samples along every curve A[c]-B[c] (length L[c]) at which h is known, fine enough that
    each interval is at most ``fine`` x a lower bound of h on it: since h is grading-Lipschitz,
    min(h_j, h_j+1) - grading x half the interval (never below the field's smallest weight) is one.
    Within an interval h then varies by at most 2 gradings (60 %), and the integral of 1/h, h linear
    between samples (a cone of the field is nearly linear along a line a few sizes from its apex),
    is within 0.7 % on average: on Boston's building faces, against samples 10 x finer, 1.8 % of
    the curves get one piece more or less (1.7 % with fine = 1, which takes 60 % more samples).
    From the ends (s = 0, 1: the ends' points, bit for bit, with their sizes h_a, h_b), rounds split
    the intervals that are not fine enough into up to ``max_split`` pieces, each about ``fine`` x
    the smaller of their end sizes: samples only where h is small or dips, about one per piece of
    the discretisation. Returns (s, h, off (C+1,), curve), sorted by curve, then s."""
    C = len(L)
    g, floor = size.grading, size.hfloor
    cur = np.arange(C)
    s0, s1, h0, h1 = np.zeros(C), np.ones(C), np.asarray(h_a, float), np.asarray(h_b, float)
    S, H, K = [s0, s1], [h0, h1], [cur, cur]
    for _ in range(rounds):
        gap = L[cur] * (s1 - s0)
        hm = np.minimum(h0, h1)
        split = gap > fine * np.maximum(hm - 0.5 * g * gap, floor)
        split &= gap > 1e-9 * np.maximum(L[cur], 1.0)  # never below rounding
        if not split.any():
            break
        cur, s0, s1, h0, h1, gap, hm = (x[split] for x in (cur, s0, s1, h0, h1, gap, hm))
        # pieces short enough to pass the test if h is no lower inside than at their ends
        want = fine * np.maximum(hm, floor) / (1.0 + 0.5 * g * fine)
        k = np.clip(np.ceil(gap / want), 2, max_split).astype(np.int64)
        # the k - 1 new samples of each interval split
        rep = np.repeat(np.arange(len(k)), k - 1)
        j = np.arange(len(rep)) - np.repeat(np.cumsum(k - 1) - (k - 1), k - 1) + 1
        s_new = s0[rep] + (s1[rep] - s0[rep]) * j / k[rep]
        c_new = cur[rep]
        h_new = size(A[c_new] * (1 - s_new[:, None]) + B[c_new] * s_new[:, None])
        S.append(s_new), H.append(h_new), K.append(c_new)
        # its k pieces: from the interval's start or a new sample to the next new sample or its end
        first = np.cumsum(k - 1) - (k - 1)  # each interval's first new sample in s_new
        piece = np.repeat(np.arange(len(k)), k)
        q = np.arange(len(piece)) - np.repeat(np.cumsum(k) - k, k)  # 0 .. k-1
        lo_new, hi_new = first[piece] + q - 1, first[piece] + q
        is_first, is_last = q == 0, q == k[piece] - 1
        cur = cur[piece]
        s0 = np.where(is_first, s0[piece], s_new[np.maximum(lo_new, 0)])
        h0 = np.where(is_first, h0[piece], h_new[np.maximum(lo_new, 0)])
        s1 = np.where(is_last, s1[piece], s_new[np.minimum(hi_new, len(s_new) - 1)])
        h1 = np.where(is_last, h1[piece], h_new[np.minimum(hi_new, len(s_new) - 1)])
    s, h, cid = np.concatenate(S), np.concatenate(H), np.concatenate(K)
    order = np.lexsort((s, cid))
    s, h, cid = s[order], h[order], cid[order]
    off = np.concatenate([[0], np.cumsum(np.bincount(cid, minlength=C))])
    return s, h, off, cid


def _project(doms: list, gids: np.ndarray, pt_off: np.ndarray, X: np.ndarray, frames=None,
             engine: str = "auto") -> np.ndarray:
    """The points X[gids] (N,3), domain k's at [pt_off[k], pt_off[k + 1]), in the 2D coordinates of
    their domains doms[k] -> (N,2): the terrain's x, y; a face's (p - origin) . u, . v (row_dots).
    frames: (origin, u, v), each (len(doms),3), when the caller has them (else from doms).
    engine: "auto" (compiled, cityseam.native, when it is built), "native" or "python"."""
    dom_of = np.repeat(np.arange(len(doms)), np.diff(pt_off))
    face = np.array([dom.kind == "face" for dom in doms], dtype=bool)
    if not face.any():
        return X[gids, :2].copy()
    o, u, v = frames if frames is not None else (_face_table(doms, a) for a in ("origin", "u", "v"))
    if engine == "native" or (engine == "auto" and native.available()):
        return native.project(X, gids, np.where(face[dom_of], dom_of, -1), o, u, v)
    P = X[gids]
    out = P[:, :2].copy()
    on = face[dom_of]
    k = dom_of[on]
    d = P[on] - o[k]
    out[on] = np.stack([row_dots(d, u[k]), row_dots(d, v[k])], axis=1)
    return out


def _domain_inputs(domains, todo, curves):
    """The boundaries of the domains todo, all at once, concatenated: (global ids (N,), domain k's
    at [pt_off[k], pt_off[k + 1]) in the order its loops first reach them; segments (S,2) in those
    local indices, domain k's at [seg_off[k], seg_off[k + 1]); segment owners (S,3): curve,
    forward (0/1), piece j along the loop's direction) = (gids, pt_off, segs, seg_off, owner)."""
    # (np.fromiter and flat iterators: half a million curves and a million loop entries on Boston,
    # where lists of tuples made into arrays took twice as long)
    # every (domain, curve, direction) of the loops
    loops = [domains[d].loops for d in todo]
    n_refs = np.fromiter((sum(map(len, ls)) for ls in loops), dtype=np.int64, count=len(loops))
    flat = chain.from_iterable  # domains -> loops -> (curve, forward) -> numbers
    ci, fwd = np.fromiter(flat(flat(flat(loops))), dtype=np.int64, count=2 * int(n_refs.sum())).reshape(-1, 2).T
    dom = np.repeat(np.arange(len(loops), dtype=np.int64), n_refs)
    # the chains (a, its points, b) of the curves they use (the terrain alone: a fraction of them),
    # numbered as ci then is
    cg = ci  # the curves' own numbers, for the owners
    sel = np.arange(len(curves))  # the curves used (all, or the fraction used)
    if 2 * len(ci) < len(curves):
        sel, ci = np.unique(ci, return_inverse=True)
    a, b = _curve_ends(curves, sel)
    n_ids, inner_ids = _inner_ids(curves, sel)
    size = n_ids + 2  # every curve's chain: a, its points, b
    start = np.cumsum(size) - size
    ids_chain = np.zeros(int(size.sum()), dtype=np.int64)
    inner = np.ones(len(ids_chain), dtype=bool)
    inner[start] = inner[start + size - 1] = False
    ids_chain[start] = a
    ids_chain[start + size - 1] = b
    ids_chain[inner] = inner_ids
    L = size[ci]
    step = np.arange(int(L.sum())) - np.repeat(np.cumsum(L) - L, L)
    pos = np.repeat(start[ci], L) + np.where(np.repeat(fwd, L) == 1, step, np.repeat(L - 1, L) - step)
    g, g_dom = ids_chain[pos], np.repeat(dom, L)
    # local ids: first appearance within the domain
    n = int(ids_chain.max()) + 1 if len(ids_chain) else 1
    if native.available():
        local, gids, dom_start = native.first_ids(g, np.searchsorted(g_dom, np.arange(len(todo) + 1)), n)
    else:
        key, first, inv = np.unique(g_dom * n + g, return_index=True, return_inverse=True)
        order = np.argsort(first)
        rank = np.zeros(len(key), dtype=np.int64)
        rank[order] = np.arange(len(key))
        dom_start = np.searchsorted(key // n, np.arange(len(todo) + 1))
        local = rank[inv.reshape(-1)] - dom_start[g_dom]
        gids = (key % n)[order]
    # the pieces between consecutive chain points
    # (every chain entry but each chain's last starts one; their owners repeat per chain)
    seg = np.flatnonzero(step < np.repeat(L - 1, L))
    segs = np.empty((len(seg), 2), dtype=np.int64)
    segs[:, 0], segs[:, 1] = local[seg], local[seg + 1]
    owner = np.empty((len(seg), 3), dtype=np.int64)
    owner[:, 0], owner[:, 1], owner[:, 2] = np.repeat(cg, L - 1), np.repeat(fwd, L - 1), step[seg]
    seg_start = np.searchsorted(np.repeat(dom, L - 1), np.arange(len(todo) + 1))
    return gids, dom_start, segs, seg_start, owner


def _mesh(domains, todo, curves, X, size, h_known, grading, optsteps, ground, progress, cancel, stats, notes,
          triangulator="cdt", before_faces=None, points=None, tables=None):
    """Mesh the domains ``todo``: all at once with cityseam.mesh2d.tri2d ("cdt", in this process), or with
    Netgen in two child processes (terrain | faces); domains the CDT rejects go to Netgen. h_known:
    the size field at X's first points (only the points added since are sized here).
    before_faces: called once the terrain's mesh has started (cdt) and before the faces' inputs
    are prepared (it may add points to ``points``, the _Points X came from: the faces' curves, and
    returns their sizes). tables: the domains' frames ("origin", "u", "v": (D,3) each, a row per
    domain), when the caller has them."""
    known = h_known[:len(X)]
    h_all = np.concatenate([known, size(X[len(known):])])
    inputs = {}

    def faces_ready():
        nonlocal X, h_all, before_faces
        if before_faces is None:
            return
        h_new = before_faces()
        before_faces = None
        X = points.array()
        h_all = np.concatenate([h_all, h_new])
        h_all = np.concatenate([h_all, size(X[len(h_all):])])  # nothing left, unless added elsewhere

    def prepare(group):
        """Each domain's mesher input (the same whichever domains are prepared with it), kept in
        ``inputs``; returns the mesher's arrays of the group (arrays_of(group), without copies)."""
        gids, pt_off, segs, seg_off, owner = _domain_inputs(domains, group, curves)
        doms = [domains[d] for d in group]
        frames = None if tables is None else tuple(tables[a][group] for a in ("origin", "u", "v"))
        uv = _project(doms, gids, pt_off, X, frames)
        # local size: the size field (and for Netgen never below 1.25 x the adjacent boundary pieces)
        at = pt_off[:-1]
        h = h_all[gids]
        if triangulator == "netgen":  # Netgen splits boundary pieces longer than its local size
            seg_dom = np.repeat(np.arange(len(group)), np.diff(seg_off))
            a, b = segs[:, 0] + at[seg_dom], segs[:, 1] + at[seg_dom]
            seglen = np.linalg.norm(uv[a] - uv[b], axis=1)
            adj = np.zeros(len(gids))
            np.maximum.at(adj, a, seglen)
            np.maximum.at(adj, b, seglen)
            h = np.maximum(h, 1.25 * adj)
        h_max = np.maximum.reduceat(h, at)
        span = np.max(np.maximum.reduceat(uv, at) - np.minimum.reduceat(uv, at), axis=1)
        face = np.array([dom.kind == "face" for dom in doms], dtype=bool)
        dmax = np.where(face, np.minimum(size.hmax, np.minimum(np.maximum(h_max, 1e-3), np.maximum(span, 1e-3))),
                        size.hmax).astype(float)
        # each domain's rows are sliced from the group's arrays when needed (input_of): np.split
        # into 185,000 pieces per array (Boston) cost more than the slicing of the results loop
        part = (gids, segs, owner, uv, h, dmax, pt_off.tolist(), seg_off.tolist())
        inputs.update(zip(group, zip(repeat(part), range(len(group)))))
        return {"uv": uv, "maxh": h, "pt_off": pt_off.astype(np.int64), "seg": segs,
                "seg_off": seg_off.astype(np.int64), "dom_maxh": dmax}

    def input_of(d):  # (global ids, segments, owners, uv, sizes, largest size) of domain d
        (gids, segs, owner, uv, h, dmax, po, so), k = inputs[d]
        a, b, sa, sb = po[k], po[k + 1], so[k], so[k + 1]
        return gids[a:b], segs[sa:sb], owner[sa:sb], uv[a:b], h[a:b], float(dmax[k])

    def arrays_of(group):  # of domains prepared (in any groups)
        rows = [input_of(d) for d in group]
        return {"uv": np.concatenate([r[3] for r in rows]),
                "maxh": np.concatenate([r[4] for r in rows]),
                "pt_off": np.cumsum([0] + [len(r[3]) for r in rows]).astype(np.int64),
                "seg": np.concatenate([r[1] for r in rows]),
                "seg_off": np.cumsum([0] + [len(r[1]) for r in rows]).astype(np.int64),
                "dom_maxh": np.array([r[5] for r in rows], dtype=float)}

    results = []  # (group, out arrays, {local index: failure message})
    netgen_todo = list(todo)
    n_cdt = 0
    if triangulator == "cdt" and todo:
        from cityseam.mesh2d import tri2d

        progress(f"meshing {len(todo)} domains (CDT)", 0.0)
        # the terrain and the faces in two threads (the compiled mesher, the CDT and numpy release
        # the GIL): the terrain is meshed while the faces' inputs are prepared
        parts = [[d for d in todo if domains[d].kind == "terrain"], [d for d in todo if domains[d].kind == "face"]]
        parts = [g for g in parts if g]
        given = []  # the mesher's input arrays of each part
        with ThreadPoolExecutor(max_workers=len(parts)) as ex:
            jobs = []
            for g in parts:
                if domains[g[0]].kind == "face":
                    faces_ready()
                given.append(prepare(g))
                jobs.append(ex.submit(tri2d.mesh_domains_job, given[-1], {"grading": grading}))
            outs = [j.result() for j in jobs]
        netgen_todo = []
        for group, out in zip(parts, outs):
            info = out.pop("info")
            rejected = {int(k): msg for k, msg in info.get("failed", [])}
            results.append((group, out, {}))
            netgen_todo += [group[k] for k in sorted(rejected)]
            for k in sorted(rejected):
                notes.append(f"domain of patch {domains[group[k]].patch}: the CDT rejected it ({rejected[k]}); "
                             f"meshed with Netgen instead")
        n_cdt = len(results)
        if cancel is not None and cancel.cancelled:
            raise Cancelled("cancelled by the user")

    if triangulator != "cdt":
        faces_ready()
        if todo:
            prepare(todo)
    groups = [[d for d in netgen_todo if domains[d].kind == "terrain"],
              [d for d in netgen_todo if domains[d].kind == "face"]]
    groups = [g for g in groups if g]

    def run(group):
        from cityseam.core.child import run_in_child

        frac_name = "terrain" if domains[group[0]].kind == "terrain" else f"{len(group)} building faces"
        out, info = run_in_child("cityseam.surface.stitch:mesh_domains_job", arrays_of(group),
                                 {"grading": grading, "optsteps": optsteps},
                                 progress=lambda m, f: progress(f"meshing {frac_name}", f), cancel=cancel)
        return group, out, {int(d): msg for d, msg in info.get("failed", [])}

    if groups:
        with ThreadPoolExecutor(max_workers=len(groups)) as ex:
            results += list(ex.map(run, groups))
    redo = set(netgen_todo) if triangulator == "cdt" else set()
    for r, (group, out, failed) in enumerate(results):
        # (the offsets as lists, the arrays in locals: this loop runs once per domain, 185,000 on Boston)
        same = _same_first_points(out, given[r]).tolist() if r < n_cdt else None
        out_uv, out_tri = out["out_uv"], out["out_tri"]
        p_off, t_off = out["out_pt_off"].tolist(), out["out_tri_off"].tolist()
        skip = redo if r < n_cdt else ()
        pack = None
        if r < n_cdt:  # the CDT's exact meshes stay in its arrays (the group's inputs: one part)
            part = inputs[group[0]][0]
            pack = _Pack(group, out_uv, out_tri, out["out_pt_off"], out["out_tri_off"], part[0], part[6])
        for k, d in enumerate(group):
            if d in skip:
                continue  # the CDT rejected it; Netgen's result follows
            dom = domains[d]
            if pack is not None and same[k]:
                # the CDT returns the input points first, unchanged, and never splits a boundary
                # segment (tri2d raises if a point falls on one): no point to look up
                dom.result, dom.pack = None, (pack, k)
                continue
            dom.pack = None
            gids, segs, owner, uv_in, _, _ = input_of(d)
            uv = out_uv[p_off[k]:p_off[k + 1]]
            tri = out_tri[t_off[k]:t_off[k + 1]]
            if failed and k in failed:
                if dom.kind == "terrain":
                    raise CitySeamError(f"terrain meshing failed (Netgen): {failed[k]}")
                # fallback: ear clipping of the boundary points (watertight, lower quality)
                uv, tri = _earcut(uv_in, segs, dom)
                stats["fallback_faces"] += 1
                notes.append(f"face of patch {dom.patch}: Netgen failed ({failed[k]}); ear clipping used")
                exact = len(uv) >= len(uv_in) and np.array_equal(uv[:len(uv_in)], uv_in)
            else:
                exact = False  # matched by position (_harvest)
            dom.result = (uv, tri, exact, gids, segs, owner, uv_in)


def _same_first_points(out: dict, given: dict) -> np.ndarray:
    """Per domain of a mesher's output (bool): its points start with the domain's input points (the
    mesher's input arrays ``given``: uv, pt_off)."""
    n_in = np.diff(given["pt_off"])
    off = out["out_pt_off"]
    ok = np.diff(off) >= n_in
    pos = _runs(off[:-1], n_in)
    if not len(pos) or not len(out["out_uv"]):
        return ok
    differ = np.any(out["out_uv"][np.minimum(pos, len(out["out_uv"]) - 1)] != given["uv"], axis=1)
    return ok & (np.bincount(np.repeat(np.arange(len(n_in)), n_in), differ, minlength=len(n_in)) == 0)


def _earcut(uv_in, segs, dom):
    """Ear-clipping triangulation of a domain's boundary loops (k,2) -> (uv, tri)."""
    import mapbox_earcut as earcut

    nxt = dict(zip(segs[:, 0].tolist(), segs[:, 1].tolist()))
    seen, loops = set(), []
    for s in segs[:, 0]:
        if s in seen:
            continue
        loop, cur = [], int(s)
        while cur not in seen:
            seen.add(cur)
            loop.append(cur)
            cur = nxt[cur]
        loops.append(loop)
    from cityseam.core.geometry import ring_area
    loops.sort(key=lambda l: -abs(ring_area(uv_in[l])))
    idx = np.concatenate([np.array(l) for l in loops])
    ends = np.cumsum([len(l) for l in loops]).astype(np.uint32)
    tri = np.asarray(earcut.triangulate_float64(uv_in[idx], ends), dtype=np.int64).reshape(-1, 3)
    return uv_in.copy(), idx[tri]


def collapse_short_edges(poly: Polyhedron, thr: float) -> tuple[Polyhedron, int]:
    """Remove walls narrower and steps lower than ``thr`` (m) from a prism-union polyhedron.

    Vertex columns (same xy) closer than thr are merged, and z levels closer than thr are
    merged (the higher moves down); loops lose repeats and back-and-forth spikes, faces that
    collapse vanish and faces squeezed onto each other (a closed slot or fin) cancel out.
    Such slivers (a few mm, from input noise or union intersections) otherwise force needle
    triangles. Columns whose merge would make an edge of more than two faces (a pinch) are kept
    apart. Returns (polyhedron, number of merged columns + levels).
    """
    from scipy.spatial import cKDTree

    V = np.asarray(poly.vertices, float).copy()
    zs = np.unique(V[:, 2])
    n_merged = 0
    # z levels
    if len(zs) > 1:
        level = zs.copy()
        for i in range(1, len(zs)):
            if zs[i] - level[i - 1] < thr:
                level[i] = level[i - 1]
                n_merged += 1
        V[:, 2] = level[np.searchsorted(zs, V[:, 2])]
    # xy columns closer than thr, merged unless that pinches a loop
    cols = np.unique(V[:, :2], axis=0, return_inverse=True)
    xy, col = cols[0], cols[1].reshape(-1)
    pairs = sorted(cKDTree(xy).query_pairs(thr))
    blocked = np.zeros(len(xy), dtype=bool)
    for _ in range(8):
        rep, n_cols = _merge_columns(len(xy), pairs, blocked)
        if n_merged + n_cols == 0:
            return poly, 0
        W = V.copy()
        W[:, :2] = xy[rep[col]]
        uniq, inv = np.unique(W, axis=0, return_inverse=True)
        inv = inv.reshape(-1)
        faces, pinched = _collapsed_faces(poly, uniq, inv)
        if not pinched:
            break
        # a merge made an edge of four faces (two crossings a few mm apart with building between
        # them become one column: a vertical edge of four walls): keep those columns apart
        vert_rep = np.zeros(len(uniq), dtype=np.int64)
        vert_rep[inv] = rep[col]
        block = np.isin(rep, vert_rep[sorted(pinched)]) & (np.bincount(rep, minlength=len(xy))[rep] > 1)
        if not np.any(block & ~blocked):
            break  # the pinch was in the input, not made by a merge
        blocked |= block
    n_merged += n_cols
    # the vertices no face uses any more (of collapsed faces) dropped: they would be surface
    # vertices no triangle has
    used = np.zeros(len(uniq), dtype=bool)
    for face in faces:
        for loop in face:
            used[np.asarray(loop, dtype=np.int64)] = True
    if not used.all():
        remap = np.cumsum(used) - 1
        uniq = uniq[used]
        faces = [[remap[np.asarray(loop, dtype=np.int64)] for loop in face] for face in faces]
    return Polyhedron(vertices=uniq, faces=faces), n_merged


def _merge_columns(n: int, pairs: list, blocked: np.ndarray) -> tuple[np.ndarray, int]:
    """Union-find over n columns joined by pairs (blocked columns stay alone): (representative
    per column (n,), number of merges)."""
    parent = np.arange(n)

    def find(a):
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    merges = 0
    for ca, cb in pairs:
        if blocked[ca] or blocked[cb]:
            continue
        ra, rb = find(ca), find(cb)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
            merges += 1
    return np.array([find(c) for c in range(n)], dtype=np.int64), merges


def _collapsed_faces(poly: Polyhedron, uniq: np.ndarray, inv: np.ndarray) -> tuple[list, set]:
    """poly's faces renumbered by inv (vertex -> merged vertex): loops lose repeats and
    back-and-forth spikes (a, b, a), faces whose outer loop collapses vanish, faces squeezed onto
    each other cancel out. Returns (faces, ends of edges that more than two faces share: pinches)."""
    faces, pinched = [], set()
    for face in poly.faces:
        loops = []
        for k, loop in enumerate(face):
            g = list(inv[np.asarray(loop)])
            changed = True
            while changed and len(g) >= 3:  # drop repeats and back-and-forth spikes (a, b, a)
                changed = False
                for i in range(len(g)):
                    if g[i] == g[i - 1]:
                        del g[i]
                        changed = True
                        break
                    if len(g) >= 3 and g[i - 2] == g[i]:
                        del g[i - 1]
                        changed = True
                        break
            g = np.asarray(g, dtype=np.int64)
            if len(g) >= 3:
                loops.append(g.astype(np.int64))
            elif k == 0:
                break  # the outer loop collapsed: the face vanished
        else:
            if loops and np.linalg.norm(face_normal(uniq[loops[0]])) > 0.5:
                faces.append(loops)
    # faces squeezed onto each other (the two sides of a collapsed slot or fin) cancel out
    keys = {}
    for i, f in enumerate(faces):
        if len(f) == 1:
            keys.setdefault(tuple(sorted(f[0].tolist())), []).append(i)
    drop = set()
    for idx in keys.values():
        if len(idx) == 2:
            a, b = faces[idx[0]][0], faces[idx[1]][0]
            na, nb = face_normal(uniq[a]), face_normal(uniq[b])
            if float(np.dot(na, nb)) < -0.99:
                drop.update(idx)
    faces = [f for i, f in enumerate(faces) if i not in drop]
    # an edge of more than two faces: its ends are pinches
    if faces:
        e = np.concatenate([np.c_[lp, np.roll(lp, -1)] for f in faces for lp in f])
        e.sort(axis=1)
        key, cnt = np.unique(e[:, 0] * len(uniq) + e[:, 1], return_counts=True)
        over = key[cnt > 2]
        pinched = set((over // len(uniq)).tolist()) | set((over % len(uniq)).tolist())
    return faces, pinched


def _may_collapse(polys: list[Polyhedron], thr: float) -> np.ndarray:
    """Per polyhedron (bool): collapse_short_edges may merge something, i.e. two z levels or two
    vertex columns come within thr (with a margin over rounding); one search for all of them."""
    from scipy.spatial import cKDTree

    r = thr * (1 + 1e-9) + 1e-12
    out = np.zeros(len(polys), dtype=bool)
    if polys:
        V = np.concatenate([np.asarray(poly.vertices, float) for poly in polys])
        of = np.repeat(np.arange(len(polys)), [len(poly.vertices) for poly in polys])
        # two distinct z levels of a polyhedron closer than r: its heights sorted, neighbours compared
        o = np.lexsort((V[:, 2], of))
        z, oz = V[o, 2], of[o]
        dz = np.diff(z)
        out[oz[1:][(oz[1:] == oz[:-1]) & (dz > 0) & (dz < r)]] = True
        i, j = cKDTree(V[:, :2]).query_pairs(r, output_type="ndarray").T
        distinct = (of[i] == of[j]) & np.any(V[i, :2] != V[j, :2], axis=1)
        out[of[i[distinct]]] = True
    return out


def _prepare(buildings: list[Building], tol: Tolerances, thr: float = 0.0) -> list:
    """Per building: (per polyhedron (poly, vertices, is_bottom per face, normals of the outer
    loops (f,3)), bottom faces as 3D loops, footprint, merged). Short edges are collapsed first
    (thr > 0); the normals of all faces are computed together."""
    polys, merged = [], []
    short = _may_collapse([poly for b in buildings for poly in b.polyhedra], thr) if thr > 0 else []
    for b in buildings:
        merged.append(0)
        for poly in b.polyhedra:
            if thr > 0 and short[len(polys)]:
                poly, m = collapse_short_edges(poly, thr)
                merged[-1] += m
            polys.append((poly, np.asarray(poly.vertices, float)))
    # every loop of every face of every polyhedron in one flat index array into all vertices
    faces = [face for poly, _ in polys for face in poly.faces]
    loops = list(chain.from_iterable(faces))
    loop_len = np.fromiter(map(len, loops), dtype=np.int64, count=len(loops))
    face_nl = np.fromiter(map(len, faces), dtype=np.int64, count=len(faces))
    poly_nf = [len(poly.faces) for poly, _ in polys]
    offset = np.cumsum([0] + [len(V) for _, V in polys])[:-1].astype(np.int64)
    face_of_loop = np.repeat(np.arange(len(faces)), face_nl)
    idx = np.concatenate(loops + [np.zeros(0, dtype=np.int64)], dtype=np.int64, casting="same_kind")
    idx += np.repeat(np.repeat(offset, poly_nf)[face_of_loop], loop_len)
    V_all = np.concatenate([V for _, V in polys]) if polys else np.zeros((0, 3))
    at = np.cumsum(loop_len) - loop_len
    first = np.cumsum(face_nl) - face_nl  # each face's outer loop
    j = first[face_nl > 0]
    normals = face_normals(V_all, (idx[_runs(at[j], loop_len[j])], loop_len[j]))
    # bottom faces: all their vertices at z = 0, looking down
    above = ~(np.abs(V_all[idx, 2]) <= tol.precision)
    n_above = np.bincount(np.repeat(face_of_loop, loop_len), above, minlength=len(faces))
    bottom = (n_above == 0) & (normals[:, 2] < -0.5)
    out, k, f = [], 0, 0
    for b, m in zip(buildings, merged):
        per_poly, bottoms = [], []
        for poly, V in polys[k:k + len(b.polyhedra)]:
            nf = normals[f:f + len(poly.faces)]
            is_bottom = bottom[f:f + len(poly.faces)].tolist()
            for i in np.flatnonzero(bottom[f:f + len(poly.faces)]).tolist():
                j = first[f + i]
                bottoms.append([V_all[idx[at[j + r]:at[j + r] + loop_len[j + r]]] for r in range(face_nl[f + i])])
            f += len(poly.faces)
            per_poly.append((poly, V, is_bottom, nf))
        k += len(b.polyhedra)
        out.append((per_poly, bottoms, m))
    geoms = _footprint_polygons(buildings, [bottoms for _, bottoms, _ in out])
    return [(per_poly, bottoms, geom, m) for (per_poly, bottoms, m), geom in zip(out, geoms)]


def _touching(buildings, prepared, tol: Tolerances) -> dict[str, str]:
    """Buildings whose ground footprints share more than a point with another building's.

    Separate buildings must not touch (touching prisms are one cluster, united); when a union
    failed, the runner keeps the members as separate touching solids, which cannot be stitched
    into one manifold surface. Greedily keeps the largest of each touching group and returns
    {excluded building id: reason}.
    """
    import shapely

    geoms = [p[2] if p[1] else None for p in prepared]
    idx = [i for i, g in enumerate(geoms) if g is not None and not g.is_empty]
    if len(idx) < 2:
        return {}
    tree = shapely.STRtree([geoms[i] for i in idx])
    pairs = tree.query([geoms[i] for i in idx], predicate="intersects")
    touch: dict[int, set] = {}
    for a, b in zip(*pairs):
        if a >= b:
            continue
        ia, ib = idx[a], idx[b]
        inter = geoms[ia].intersection(geoms[ib])
        if inter.area > 0 or inter.length > tol.min_edge:
            touch.setdefault(ia, set()).add(ib)
            touch.setdefault(ib, set()).add(ia)
    out: dict[str, str] = {}
    kept: set[int] = set()
    for i in sorted(touch, key=lambda i: -geoms[i].area):
        hit = touch[i] & kept
        if hit:
            other = buildings[min(hit)].bid
            out[buildings[i].bid] = (f"its footprint touches or overlaps building {other} (their union failed); "
                                     f"left out of the seamless surface")
        else:
            kept.add(i)
    return out


def _slivers(buildings, prepared, excluded, width: float) -> dict[str, str]:
    """Buildings whose ground outline has a fin or slot narrower than ``width`` (m).

    Two outline edges that share no vertex but come closer than ``width`` (typically a sliver
    left by uniting nearly-collinear footprints) leave a terrain strip (or a wall fin) no mesher
    can fill. Returns {building id: reason naming the place}.
    """
    import shapely

    rings = [(i, loop) for i, (b, p) in enumerate(zip(buildings, prepared)) if b.bid not in excluded
             for loops in p[1] for loop in loops]
    if not rings:
        return {}
    # every outline edge (its start, its end: the next vertex of its ring) and its building
    xy, ring, _, nxt, _ = ring_table([np.asarray(loop)[:, :2] for _, loop in rings])
    S = np.stack([xy, xy[nxt]], axis=1)
    own = np.array([i for i, _ in rings], dtype=np.int64)[ring]
    lines = shapely.linestrings(S)
    tree = shapely.STRtree(lines)
    # candidates: the edges whose boxes come within width (a little more: every pair dwithin is
    # one), of one building and sharing no end; then GEOS' dwithin on those alone (most boxes that
    # meet are of neighbouring edges of a ring, whose distance is 0)
    lo, hi = S.min(axis=1), S.max(axis=1)
    pad = width * (1 + 1e-9) + 1e-12
    i, j = tree.query(shapely.box(lo[:, 0] - pad, lo[:, 1] - pad, hi[:, 0] + pad, hi[:, 1] + pad))
    k = (i < j) & (own[i] == own[j])
    i, j = i[k], j[k]
    adjacent = np.all(S[i][:, :, None, :] == S[j][:, None, :, :], axis=-1).any(axis=(1, 2))  # a shared end
    i, j = i[~adjacent], j[~adjacent]
    k = shapely.dwithin(lines[i], lines[j], width)
    i, j = i[k], j[k]
    o = np.lexsort((j, i))
    i, j = i[o], j[o]
    _, first = np.unique(own[i], return_index=True)  # the first such pair of each building
    out: dict[str, str] = {}
    for k in np.sort(first).tolist():
        x, y = (0.25 * (S[i[k]][0] + S[i[k]][1] + S[j[k]][0] + S[j[k]][1])).tolist()
        out[buildings[own[i[k]]].bid] = (f"its ground outline has a fin or slot narrower than {width} m near "
                                         f"({x:.3f}, {y:.3f}) (local frame); left out of the seamless surface")
    return out


def _hairline_gaps(buildings, prepared, excluded, width: float) -> list[dict]:
    """Pairs of buildings whose footprints are closer than ``width`` (m) without touching.

    The terrain strip between them can only be meshed with sliver triangles; these pairs are
    reported (the footprint clustering should snap them together).
    """
    import shapely

    idx = [i for i, p in enumerate(prepared) if p[1] and buildings[i].bid not in excluded]
    if len(idx) < 2:
        return []
    geoms = [prepared[i][2] for i in idx]
    tree = shapely.STRtree(geoms)
    a, b = tree.query(geoms, predicate="dwithin", distance=width)
    o = np.lexsort((b, a))  # in the buildings' order
    out = []
    for i, j in zip(a[o].tolist(), b[o].tolist()):
        if i < j:
            d = float(geoms[i].distance(geoms[j]))
            if d > 0:
                c = shapely.get_coordinates(shapely.shortest_line(geoms[i], geoms[j])).mean(axis=0)
                out.append({"buildings": [buildings[idx[i]].bid, buildings[idx[j]].bid], "gap_m": round(d, 4),
                            "at_local_xy": [round(float(c[0]), 3), round(float(c[1]), 3)]})
    return out


def _needed_lifts(per_polys, z0s, ground, res, clear, tol: Tolerances) -> np.ndarray:
    """Metres to raise each building (per_poly of :func:`_prepare`, ground reference z0) so no
    wall's bottom (on the ground) reaches the wall's top and no floating downward face is closer
    than ``clear`` to the ground below it (n,). The side faces of all buildings are taken as one
    table, and the ground is sampled once for all of them. On flat ground a building at the
    ground's elevation can need a lift only if one of its vertices off the ground is lower than
    ``clear`` (a low wall, a low floating face): only those buildings are looked at."""
    from cityseam.ingest.dem import FlatGround

    if isinstance(ground, FlatGround) and len(z0s):
        def lowest_off_ground(per_poly):  # of the building's vertices not on the ground
            z = np.concatenate([V[:, 2] for _, V, _, _ in per_poly] + [np.zeros(0)])
            z = z[np.abs(z) > tol.precision]
            return float(z.min()) if len(z) else np.inf

        e = float(ground.elevation)
        look = [k for k, (per_poly, z0) in enumerate(zip(per_polys, z0s))
                if float(z0) != e or lowest_off_ground(per_poly) <= clear + 1e-6]
        if len(look) < len(z0s):
            lift = np.zeros(len(z0s))
            if look:
                lift[look] = _needed_lifts([per_polys[k] for k in look], [z0s[k] for k in look], ground, res, clear,
                                           tol)
            return lift
    lift = np.zeros(len(z0s))
    Vs, v_parts, f_parts, outer, floating = [], [], [], [], []
    face_bld, face_z0, n_v, n_f = [], [], 0, 0
    for k, (per_poly, z0) in enumerate(zip(per_polys, z0s)):
        for poly, V, is_bottom, normals in per_poly:
            faces = [f for f, bot in enumerate(is_bottom) if not bot]
            if not faces:
                continue
            Vs.append(V)
            loops = [np.asarray(loop) for f in faces for loop in poly.faces[f]]
            v_parts.append(np.concatenate(loops) + n_v)
            f_parts.append(np.repeat(np.repeat(np.arange(n_f, n_f + len(faces)), [len(poly.faces[f]) for f in faces]),
                                     [len(loop) for loop in loops]))
            outer += [np.asarray(poly.faces[f][0]) + n_v for f in faces]  # one per face, in face order
            floating += [(k, z0, V[np.asarray(poly.faces[f][0])], n_f + j) for j, f in enumerate(faces)
                         if normals[f, 2] < -0.5]
            face_bld += [k] * len(faces)
            face_z0 += [z0] * len(faces)
            n_v += len(V)
            n_f += len(faces)
    if not n_f:
        return lift
    V = np.concatenate(Vs)
    v, face = np.concatenate(v_parts), np.concatenate(f_parts)
    on = np.abs(V[:, 2]) <= tol.precision
    n_on = np.bincount(face, on[v], minlength=n_f)
    wall = (n_on > 0) & (n_on < np.bincount(face, minlength=n_f))  # partly on the ground
    top = np.full(n_f, np.inf)
    np.minimum.at(top, face[~on[v]], V[v[~on[v]], 2])
    top = np.array(face_z0) + top - clear
    bld = np.array(face_bld, dtype=np.int64)
    sel = on[v] & wall[face]
    pts, limit, owner = [V[v[sel], :2]], [top[face[sel]]], [bld[face[sel]]]
    # the outer loops' ground edges (both ends on the ground), sampled every res/2
    o, o_next, o_face = _loop_edges(outer)
    sel = on[o] & on[o_next] & wall[o_face]
    pa, pb = V[o[sel], :2], V[o_next[sel], :2]
    L = np.hypot(*(pb - pa).T)
    n = np.maximum(2, np.ceil(L / max(res / 2, 0.5)).astype(np.int64) + 1)
    s = _linspaces(n)[:, None]
    pts.append(np.repeat(pa, n, axis=0) * (1 - s) + np.repeat(pb, n, axis=0) * s)
    limit.append(np.repeat(top[o_face[sel]], n))
    owner.append(np.repeat(bld[o_face[sel]], n))
    for k, z0, P3, f in floating:  # floating, looking down
        if n_on[f] == 0:
            pts.append(np.vstack([P3[:, :2], P3[:, :2].mean(axis=0)]))
            limit.append(np.full(len(P3) + 1, z0 + P3[:, 2].min() - clear))
            owner.append(np.full(len(P3) + 1, k, dtype=np.int64))
    over = ground.sample(np.concatenate(pts)) - np.concatenate(limit)  # one call for all buildings
    np.maximum.at(lift, np.concatenate(owner), over)
    return lift


def _face_frames(per_polys) -> "iter":
    """Per polyhedron of per_polys (lists of :func:`_prepare`'s per-polyhedron tuples), in order:
    (its side faces with an area, the number of side faces without one, their plane bases u (f,3)
    and v (f,3)); the bases of all faces from one :func:`plane_bases` call (the same bits)."""
    sel, skipped, normals = [], [], []
    for per_poly in per_polys:
        for _, _, is_bottom, n in per_poly:
            no_area = np.linalg.norm(n, axis=1) < 0.5  # unit or zero normals
            side = ~np.array(is_bottom, dtype=bool)
            skipped.append(int(np.sum(no_area & side)))
            sel.append(np.flatnonzero(~no_area & side))
            normals.append(n[sel[-1]])
    if not sel:
        return iter(())
    us, vs = plane_bases(np.concatenate(normals).reshape(-1, 3))
    ends = np.cumsum([len(f) for f in sel])
    return ((f.tolist(), k, us[e - len(f):e], vs[e - len(f):e]) for f, k, e in zip(sel, skipped, ends.tolist()))


def _face_loops(items) -> list:
    """Per (gid, faces) of items (a polyhedron's global ids of its vertices and the faces taken):
    each face's loops as lists of global ids gid[loop], without repeats of a point (a collapsed
    edge), only loops of 3 or more points left: [[[ids, ...], ...] per face] per item, all items'
    loops in a few array calls."""
    if not items:
        return []
    gids = [gid for gid, _ in items]
    base = np.cumsum([0] + [len(g) for g in gids[:-1]])
    loops = [loop for _, faces in items for face in faces for loop in face]
    n_loops = np.array([sum(map(len, faces)) for _, faces in items], dtype=np.int64)
    size = np.fromiter(map(len, loops), dtype=np.int64, count=len(loops))
    local = np.fromiter(chain.from_iterable(loops), dtype=np.int64, count=int(size.sum()))
    g = np.concatenate(gids)[local + np.repeat(np.repeat(base, n_loops), size)]
    prev = np.arange(-1, len(g) - 1)
    prev[np.cumsum(size) - size] = np.cumsum(size) - 1
    keep = g != g[prev]
    n_kept = np.bincount(np.repeat(np.arange(len(loops)), size), keep, minlength=len(loops)).astype(np.int64)
    ids = g[keep].tolist()
    ends = np.cumsum(n_kept).tolist()
    kept = [ids[e - k:e] for e, k in zip(ends, n_kept.tolist())]
    out, i = [], 0
    for _, faces in items:
        per_face = []
        for face in faces:
            per_face.append([loop for loop in kept[i:i + len(face)] if len(loop) >= 3])
            i += len(face)
        out.append(per_face)
    return out


def _loop_edges(loops):
    """The edges of closed loops (index arrays): (start (e,), end (e,), loop of each edge (e,))."""
    a, of, _, nxt, _ = ring_table([np.asarray(loop) for loop in loops])
    return a, a[nxt], of


def _linspaces(n: np.ndarray) -> np.ndarray:
    """np.linspace(0, 1, k) for every k >= 2 of n, concatenated (the same values, bit for bit)."""
    start = np.cumsum(n) - n
    t = (np.arange(int(n.sum())) - np.repeat(start, n)) * np.repeat(1.0 / (n - 1), n)
    t[start + n - 1] = 1.0
    return t


def _harvest(domains, todo, curves, P: _Points, ground, tol: Tolerances) -> dict:
    """Map mesh points to global ids; boundary points the mesher inserted become curve points.

    Sets dom.result = (uv (q,2), tri (t,3), gid (q,)) with gid = -1 for interior points (the
    exact meshes kept in a pack: its ids; _result_of). Points inserted on the same curve from its
    two sides closer than 20 % of the local spacing are merged. Returns {curve index: number of
    points added}.
    """
    from scipy.spatial import cKDTree

    X = P.array()
    pending: dict[int, list[tuple[float, int, int]]] = {}  # curve -> [(t, domain, local point)]
    # the exact meshes (their points start with the input points): the ids of each pack's points
    # in one array (the input points' ids, then -1), without numpy calls per domain
    packs: dict[int, tuple] = {}
    rest = []
    for d in todo:
        dom = domains[d]
        if dom.pack is None:
            rest.append(d)
            continue
        dom.exact = True
        pack, k = dom.pack
        packs.setdefault(id(pack), (pack, []))[1].append(k)
    for pack, ks in packs.values():
        pack.set_ids(np.array(ks, dtype=np.int64))
    for d in rest:
        dom = domains[d]
        uv, tri, _, gids, segs, owner, uv_in = dom.result
        dom.exact = False
        gid = np.full(len(uv), -1, dtype=np.int64)
        if len(uv):
            scale = max(1.0, float(np.abs(uv_in).max()))
            dist, j = cKDTree(uv_in).query(uv)
            hit = dist <= 1e-9 * scale
            gid[hit] = gids[j[hit]]
        newb = np.zeros(0, dtype=np.int64)
        if len(tri):
            e, cnt = edge_use(tri)
            bverts = np.unique(e[cnt == 1])
            newb = bverts[gid[bverts] < 0]
        if len(newb):
            A = uv_in[segs[:, 0]]
            B = uv_in[segs[:, 1]]
            kq = min(8, len(segs))
            _, cand = cKDTree(0.5 * (A + B)).query(uv[newb], k=kq)
            cand = np.asarray(cand).reshape(len(newb), kq)
            for r, pidx in enumerate(newb.tolist()):
                p = uv[pidx]
                a, b = A[cand[r]], B[cand[r]]
                ab = b - a
                sp = np.clip(np.einsum("ij,ij->i", p - a, ab) / np.maximum(np.einsum("ij,ij->i", ab, ab), 1e-30), 0, 1)
                dd = np.linalg.norm(a + sp[:, None] * ab - p, axis=1)
                k = int(np.argmin(dd))
                ci, fwd, j = owner[int(cand[r][k])].tolist()
                c = curves[ci]
                ts = np.concatenate([[0.0], c.t, [1.0]])
                if fwd:
                    t = ts[j] + sp[k] * (ts[j + 1] - ts[j])
                else:
                    m = len(ts) - 1 - j
                    t = ts[m] - sp[k] * (ts[m] - ts[m - 1])
                pending.setdefault(ci, []).append((float(t), d, pidx))
        dom.result = (uv, tri, gid)
    added: dict[int, int] = {}
    for ci, items in pending.items():
        c = curves[ci]
        L = max(float(np.linalg.norm(X[c.b] - X[c.a])), 1e-12)
        allt = np.concatenate([[0.0], c.t, [1.0]])
        items.sort()
        groups: list[list] = []
        for t, d, pidx in items:
            k = int(np.searchsorted(allt, t))
            gap = (allt[min(k, len(allt) - 1)] - allt[max(k - 1, 0)]) * L
            if groups and abs(groups[-1][-1][0] - t) * L < max(0.2 * gap, tol.min_edge) and \
                    all(g[1] != d for g in groups[-1]):
                groups[-1].append((t, d, pidx))
            else:
                groups.append([(t, d, pidx)])
        new_t = np.array([np.mean([g[0] for g in grp]) for grp in groups])
        ids = P.add(_curves_xyz([c], X, [new_t], ground))
        for grp, g in zip(groups, ids.tolist()):
            for _, d, pidx in grp:
                domains[d].result[2][pidx] = g
        tt = np.concatenate([c.t, new_t])
        ii = np.concatenate([c.ids, ids]).astype(np.int64)
        order = np.argsort(tt)
        c.t, c.ids = tt[order], ii[order]
        added[ci] = len(new_t)
    return added


def _misses(dom: _Domain, curves) -> bool:
    """True when a curve of the domain has points its current mesh does not contain."""
    result = _result_of(dom)
    if result is None or len(result) != 3:
        return True
    have = set(result[2][result[2] >= 0].tolist())
    for loop in dom.loops:
        for ci, _ in loop:
            if not set(curves[ci].ids.tolist()) <= have:
                return True
    return False


def _split_t_junctions(tri, gid, curves, dom, stats):
    """Split boundary triangles where a curve has points the domain's mesh lacks.

    tri (t,3) local indices; returns triangles whose entries are local indices (>= 0) or
    encoded global ids (-g-1) for the inserted curve points.
    """
    if not len(tri):
        return tri
    wanted = {}
    for loop in dom.loops:
        for ci, _ in loop:
            c = curves[ci]
            if len(c.ids):
                wanted[ci] = c
    if not wanted:
        return tri
    have = set(gid[gid >= 0].tolist())
    short = {ci: c for ci, c in wanted.items() if any(g not in have for g in c.ids.tolist())}
    if not short:
        return tri
    missing = {g for c in short.values() for g in c.ids.tolist() if g not in have}
    # position of every point of those curves along its curve
    where: dict[int, list] = {}
    for ci, c in short.items():
        allid = np.concatenate([[c.a], c.ids, [c.b]])
        allt = np.concatenate([[0.0], c.t, [1.0]])
        for g, t in zip(allid.tolist(), allt.tolist()):
            where.setdefault(g, []).append((ci, t))
    keys = np.fromiter(where.keys(), dtype=np.int64)
    cand = np.isin(gid[tri], keys).sum(axis=1) >= 2
    e, cnt = edge_use(tri)
    bset = {tuple(x) for x in e[cnt == 1].tolist()}  # only the domain's own boundary edges are split
    out = [tri[~cand]]
    extra = []
    changed = 0
    for t3 in tri[cand]:
        g3 = gid[t3]
        done = False
        for k in range(3):
            a, b, c_ = t3[k], t3[(k + 1) % 3], t3[(k + 2) % 3]
            ga, gb = g3[k], g3[(k + 1) % 3]
            if ga < 0 or gb < 0 or ga not in where or gb not in where or (min(a, b), max(a, b)) not in bset:
                continue
            common = {ci for ci, _ in where[ga]} & {ci for ci, _ in where[gb]}
            for ci in common:
                cc = curves[ci]
                ta = next(t for cj, t in where[ga] if cj == ci)
                tb = next(t for cj, t in where[gb] if cj == ci)
                lo, hi = min(ta, tb), max(ta, tb)
                inner = [(t, g) for t, g in zip(cc.t.tolist(), cc.ids.tolist()) if lo < t < hi and g in missing]
                if not inner:
                    continue
                inner.sort(reverse=ta > tb)
                chain = [a] + [-g - 1 for _, g in inner] + [b]
                for i in range(len(chain) - 1):
                    extra.append([chain[i], chain[i + 1], c_])
                done = True
                changed += len(inner)
                break
            if done:
                break
        if not done:
            extra.append(list(t3))
    stats["split_triangles"] += changed
    out.append(np.array(extra, dtype=np.int64).reshape(-1, 3))
    return np.concatenate(out).astype(np.int64)


def _repair_t_junctions(V, F, Pt, tol: Tolerances, rounds: int = 3):
    """Split triangles whose open edge (u, w) has other open-edge vertices lying on it.

    A safety net after assembly: open edges other than the terrain's outer edge come in collinear
    chains (a T-junction); the triangle on the long side is split at the chain's vertices.
    Returns (faces, patch, number of splits, _edge_table(faces) or None).
    """
    total = 0
    for _ in range(rounds):
        table = _edge_table(F)
        be = table[0]
        if not len(be):
            return F, Pt, total, table
        bv = np.unique(be)
        from scipy.spatial import cKDTree

        tree = cKDTree(V[bv])
        splits = {}
        for u, w in be.tolist():
            a, b = V[u], V[w]
            L = float(np.linalg.norm(b - a))
            if L <= 0:
                continue
            cand = tree.query_ball_point(0.5 * (a + b), 0.5 * L + 1e-9)
            inner = []
            for k in cand:
                v = int(bv[k])
                if v in (u, w):
                    continue
                t = float(np.dot(V[v] - a, b - a) / (L * L))
                off = float(np.linalg.norm(a + t * (b - a) - V[v]))
                if 1e-9 < t < 1 - 1e-9 and off <= max(10 * tol.precision, 1e-6 * L):
                    inner.append((t, v))
            if inner:
                splits[(u, w)] = [v for _, v in sorted(inner)]
        if not splits:
            return F, Pt, total, table
        keep = np.ones(len(F), dtype=bool)
        newF, newP = [], []
        n = len(V)
        split_keys = np.array([u * n + w for u, w in splits], dtype=np.int64)
        edge_keys = np.minimum(F, F[:, [1, 2, 0]]) * n + np.maximum(F, F[:, [1, 2, 0]])
        for i in np.flatnonzero(np.isin(edge_keys, split_keys).any(axis=1)).tolist():  # triangles on a split edge
            t3 = F[i].tolist()
            for k in range(3):
                u, w, c = t3[k], t3[(k + 1) % 3], t3[(k + 2) % 3]
                key = (min(u, w), max(u, w))
                if key in splits:
                    chain = splits.pop(key)
                    chain = chain if u < w else chain[::-1]
                    pts = [u] + chain + [w]
                    for j in range(len(pts) - 1):
                        newF.append([pts[j], pts[j + 1], c])
                        newP.append(Pt[i])
                    keep[i] = False
                    total += len(chain)
                    break
        if not newF:
            return F, Pt, total, table
        F = np.concatenate([F[keep], np.array(newF, dtype=np.int64)])
        Pt = np.concatenate([Pt[keep], np.array(newP, dtype=np.int64)])
    return F, Pt, total, None


def _assemble(domains, curves, X, ground, stats, changed=None, tables=None):
    """Every domain's mesh in one surface: (vertices (n,3), faces (m,3), patch (m,), triangles per
    domain). Interior mesh points are appended to X, domain after domain, lifted to 3D; triangles
    along a curve with points the domain's mesh lacks are split first (_split_t_junctions).
    changed: the curves that got points after meshing began (None: any may have); tables: the
    domains' frames, as _lift takes them."""
    lacking = _lacking_curve_points(domains, curves, len(X), changed)
    packs = _whole_packs(domains) if not lacking.any() else None
    if packs is None:  # the meshes as one pack
        results = [_result_of(dom) for dom in domains]
        tris = [_split_t_junctions(r[1], r[2], curves, dom, stats) if lacks else r[1]
                for dom, r, lacks in zip(domains, results, lacking)]
        # (a dtype given: numpy then skips promoting the types of 185,000 arrays, a third of the time)
        packs = [_Pack(range(len(domains)), np.concatenate([r[0] for r in results], dtype=float).reshape(-1, 2),
                       np.concatenate(tris, dtype=np.int64).reshape(-1, 3),
                       np.cumsum([0] + [len(r[2]) for r in results]), np.cumsum([0] + [len(t) for t in tris]),
                       None, None)]
        packs[0].ids = np.concatenate([r[2] for r in results], dtype=np.int64)
    # every pack's inner points (-1) numbered after X, pack after pack, and lifted to 3D
    gids, uv, dom_of, n = [], [], [], len(X)
    for p in packs:
        g = p.ids.copy()
        new = g < 0
        g[new] = np.arange(n, n + int(new.sum()))
        n += int(new.sum())
        gids.append(g)
        uv.append(p.uv[new])
        dom_of.append(np.repeat(p.doms, np.diff(p.p_off))[new])
    V = np.concatenate([X, _lift(domains, np.concatenate(dom_of), np.concatenate(uv), ground, tables=tables)])
    counts = np.concatenate([np.diff(p.t_off) for p in packs])
    F = np.empty((int(counts.sum()), 3), dtype=np.int64)
    t = 0
    for p, g in zip(packs, gids):  # local indices (>= 0) and the global ids of inserted curve points (-g-1)
        rows = F[t:t + len(p.tri)]
        t += len(p.tri)
        if native.available():
            native.global_faces(p.tri, np.diff(p.t_off), np.diff(p.p_off), g, out=rows)
        else:
            first = np.repeat(p.p_off[:-1], np.diff(p.t_off))[:, None]  # each triangle's domain's first point
            rows[:] = np.where(p.tri >= 0, g[np.clip(p.tri, 0, None) + first], -p.tri - 1)
    patch = np.fromiter((dom.patch for dom in domains), dtype=np.int64, count=len(domains))
    return V, F, np.repeat(patch, np.asarray(counts, dtype=np.int64)), counts


def _whole_packs(domains) -> list | None:
    """The packs holding every domain's mesh, in domain order, when they do (each pack's domains
    consecutive and in its order, and none taken out of it); else None."""
    packs, n = [], 0
    while n < len(domains):
        dom = domains[n]
        if dom.pack is None or dom.pack[1] != 0 or dom.pack[0].ids is None:
            return None
        pack = dom.pack[0]
        end = n + len(pack.doms)
        if end > len(domains) or not np.array_equal(pack.doms, np.arange(n, end)):
            return None
        if any(d.pack is None or d.pack[0] is not pack or d.pack[1] != k for k, d in enumerate(domains[n:end])):
            return None
        packs.append(pack)
        n = end
    return packs


def _lacking_curve_points(domains, curves, n_points: int, changed=None) -> np.ndarray:
    """Per domain (bool): its mesh lacks a point of one of its curves (a point the mesher inserted
    on the other side), all domains at once. changed: the curves that got points after meshing
    began; an exact mesh (dom.exact) none of whose curves changed lacks nothing and is skipped."""
    out = np.zeros(len(domains), dtype=bool)
    sel = np.arange(len(domains))  # the domains checked
    cs_all = None  # every domain's curves, when the selection needed them
    if changed is not None:
        take = ~np.fromiter((dom.exact for dom in domains), dtype=bool, count=len(domains))
        if changed:  # and those with a changed curve
            cs_all = [_curves_of(dom) for dom in domains]
            flat = np.fromiter(chain.from_iterable(cs_all), dtype=np.int64, count=sum(map(len, cs_all)))
            hit = np.isin(flat, np.fromiter(changed, dtype=np.int64, count=len(changed)))
            take[np.repeat(np.arange(len(domains)), [len(cl) for cl in cs_all])[hit]] = True
        sel = np.flatnonzero(take)
        if not len(sel):
            return out
    doms = [domains[k] for k in sel.tolist()]
    cs = [cs_all[k] for k in sel.tolist()] if cs_all is not None else [_curves_of(dom) for dom in doms]
    n_ids, ids = _inner_ids(curves, np.arange(len(curves)))
    ci = np.array([c for cl in cs for c in cl], dtype=np.int64)
    k = n_ids[ci]
    need_dom = np.repeat(np.repeat(np.arange(len(doms)), [len(cl) for cl in cs]), k)
    need = ids[_runs(np.cumsum(n_ids)[ci] - k, k)]
    results = [_result_of(dom) for dom in doms]
    have_dom = np.repeat(np.arange(len(doms)), [len(r[2]) for r in results])
    have = np.concatenate([r[2] for r in results], dtype=np.int64)
    have_dom, have = have_dom[have >= 0], have[have >= 0]  # interior points (-1) are no curve point
    missing = ~np.isin(need_dom * n_points + need, have_dom * n_points + have)
    out[sel[need_dom[missing]]] = True
    return out


def _lift(domains, d, uv, ground, engine: str = "auto", tables=None) -> np.ndarray:
    """2D coordinates uv (k,2) of the domains d (k,) -> 3D points (terrain: heights from the ground).
    engine: "auto" (the faces compiled, cityseam.native, when it is built), "native" or "python";
    tables: the domains' frames ("origin", "u", "v": (len(domains),3) each), when the caller has them."""
    out = np.zeros((len(uv), 3))
    is_face = np.array([dom.kind == "face" for dom in domains], dtype=bool)
    terrain = ~is_face[d]
    out[terrain] = np.c_[uv[terrain], ground.sample(uv[terrain])]
    face = ~terrain
    if tables is not None:
        o, u, v = (tables[a] for a in ("origin", "u", "v"))
        df = d[face]  # the points' rows in the tables
    else:
        fi = np.flatnonzero(is_face)
        row = np.full(len(domains), -1, dtype=np.int64)
        row[fi] = np.arange(len(fi))
        df = row[d[face]]  # the points' rows in the face tables
        o, u, v = (_face_table([domains[i] for i in fi.tolist()], a) for a in ("origin", "u", "v"))
    if engine == "native" or (engine == "auto" and native.available()):
        out[face] = native.lift(uv[face], df, o, u, v)
    else:
        out[face] = o[df] + uv[face, :1] * u[df] + uv[face, 1:2] * v[df]
    return out


def _orient(V, F, domains, counts, engine: str = "auto", normal=None):
    """Flip triangles so terrain normals point up and face triangles along the face normal.
    engine: "auto" (compiled, cityseam.native, when it is built), "native" or "python"; normal:
    the domains' normals (len(domains),3) (zeros for the terrain), when the caller has them.
    Returns F itself when no triangle turns (Boston's 17 million: none), else a new array."""
    if engine == "native" or (engine == "auto" and native.available()):
        up = np.array([dom.kind != "face" for dom in domains], dtype=bool)
        want = _face_table(domains, "normal") if normal is None else normal
        flip = native.orient(V, F, np.repeat(np.arange(len(domains)), counts), up, want)
        if flip.any():
            F = F.copy()
            F[flip] = F[flip][:, [0, 2, 1]]
        return F
    F = F.copy()
    face = np.repeat([dom.kind == "face" for dom in domains], counts).astype(bool)
    (x0, x1, x2), (y0, y1, y2) = triangle_corners(V, F[~face])[:2]
    flip = np.zeros(len(F), dtype=bool)
    flip[~face] = (x1 - x0) * (y2 - y0) - (y1 - y0) * (x2 - x0) < 0  # terrain: n . (0, 0, 1), exactly n_z
    want = np.repeat([dom.normal for dom in domains if dom.kind == "face"],
                     [k for dom, k in zip(domains, counts) if dom.kind == "face"], axis=0).reshape(-1, 3)
    flip[face] = np.einsum("ij,ij->i", np.stack(triangle_cross(V, F[face]), axis=1), want) < 0
    F[flip] = F[flip][:, [0, 2, 1]]
    return F


def _compact(V, F):
    """Drop unused vertices; returns (V', F')."""
    used = np.zeros(len(V), dtype=bool)
    used[F] = True
    if used.all():
        return V, F
    remap = np.cumsum(used) - 1
    return V[used], np.take(remap, F)  # (take: several times faster than remap[F] on 19M triangles)


# ----------------------------------------------------------------------------------------------
# checks
# ----------------------------------------------------------------------------------------------

def terrain_fit(surface: Surface, ground, engine: str = "auto") -> dict:
    """How closely the terrain triangles follow the ground between their vertices (m).

    Compares the ground at every terrain triangle's centroid and edge midpoints with the
    triangle's plane there: {"max_dev_m", "mean_dev_m"}. Vertices sit on the ground exactly.
    engine: "auto" (compiled, cityseam.native, for a gridded ground when it is built: the same
    bits), "native" or "python".
    """
    from cityseam.ingest.dem import FlatGround, Ground

    F = surface.faces[surface.patch == 0]
    if not len(F):
        return {"max_dev_m": 0.0, "mean_dev_m": 0.0}
    if isinstance(ground, (Ground, FlatGround)) and (engine == "native" or (engine == "auto" and native.available())):
        # flat ground: a one-cell grid at its elevation (the grid's weights there are exactly 1, 0)
        z, x0, y0, dx, dy = ((ground.z, ground.x0, ground.y0, ground.dx, ground.dy) if isinstance(ground, Ground)
                             else (np.full((1, 1), float(ground.elevation)), 0.0, 0.0, 1.0, 1.0))
        dev = native.terrain_dev(surface.vertices, F, z, x0, y0, dx, dy)
        return {"max_dev_m": float(dev.max()), "mean_dev_m": float(dev.mean())}
    px, py, pz = (np.concatenate([(a + b + c) / 3, (a + b) / 2, (b + c) / 2, (c + a) / 2])
                  for a, b, c in triangle_corners(surface.vertices, F))
    dev = np.abs(ground.sample(np.stack([px, py], axis=1)) - pz)
    return {"max_dev_m": float(dev.max()), "mean_dev_m": float(dev.mean())}


def boundary_loops(faces: np.ndarray) -> int:
    """Number of closed boundary loops (connected components of the edges used once)."""
    return _components(_edge_table(faces)[0])


def _components(edges: np.ndarray) -> int:
    """Number of connected components of the graph of the edges (k,2)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    if len(edges) == 0:
        return 0
    nodes, inv = np.unique(edges, return_inverse=True)
    inv = inv.reshape(-1, 2)
    g = coo_matrix((np.ones(len(inv)), (inv[:, 0], inv[:, 1])), shape=(len(nodes), len(nodes)))
    n, _ = connected_components(g, directed=False)
    return int(n)


def self_intersections(V: np.ndarray, F: np.ndarray, patch: np.ndarray, cell: float,
                       eps: float = 1e-9, max_pairs: int = 20_000_000, engine: str = "auto") -> int:
    """Pairs of triangles of different patches that cross each other (sharing no vertex).

    Checked: every building triangle that reaches down to the terrain's height nearby (below the
    highest terrain point in its neighbourhood) against the terrain and the other buildings.
    Building triangles entirely above the terrain around them cannot cross it and are skipped.
    Candidate pairs are the pairs sharing a cell of a uniform grid (cell, m) over the triangles'
    boxes, each taken once; each pair whose boxes overlap is tested exactly with 6 segment-triangle
    tests. Returns the number of crossing pairs.

    engine: "auto" (the compiled check in cityseam.native when it is built, else numpy),
    "native" or "python"; both count the same pairs with the same arithmetic.
    """
    if engine == "native" or (engine == "auto" and native.available() and native.self_intersections_fit(F, patch)):
        return native.self_intersections(V, F, patch, cell, eps)
    F = np.asarray(F)
    lo, hi = _boxes(V, F)
    terr = patch == 0
    if terr.any() and (~terr).any():
        keep = _near_terrain(lo, hi, terr, 4.0 * cell, eps)
        if not keep.all():
            return _self_intersections(V, F[keep], patch[keep], [x[keep] for x in lo], [x[keep] for x in hi],
                                       cell, eps, max_pairs)
    return _self_intersections(V, F, patch, lo, hi, cell, eps, max_pairs)


def _boxes(V, F):
    """The triangles' bounding boxes as per-axis lists [x, y, z] of (m,) arrays: (lo, hi).

    One contiguous array per axis: numpy gathers and compares them several times faster than the
    columns of (m,3) arrays."""
    lo, hi = [], []
    for k in range(3):
        x = V[:, k][F]
        lo.append(np.minimum(np.minimum(x[:, 0], x[:, 1]), x[:, 2]))
        hi.append(np.maximum(np.maximum(x[:, 0], x[:, 1]), x[:, 2]))
    return lo, hi


def _near_terrain(lo, hi, terr, c2, eps):
    """Triangles to check: the terrain's and the building triangles (~terr) reaching below the
    highest terrain point around them, on a 2D grid of cells c2 (m) dilated by one cell."""
    base = [lo[0].min(), lo[1].min()]
    ij_lo = [np.floor((lo[k] - base[k]) / c2).astype(np.int64) for k in range(2)]
    ij_hi = [np.floor((hi[k] - base[k]) / c2).astype(np.int64) for k in range(2)]
    shape = (int(ij_hi[0].max()) + 3, int(ij_hi[1].max()) + 3)

    def corners(sel):  # flat indices of the 4 grid cells at the corners of the boxes sel
        i = [np.minimum(ij_lo[0][sel], shape[0] - 1), np.minimum(ij_hi[0][sel], shape[0] - 1)]
        j = [np.minimum(ij_lo[1][sel], shape[1] - 1), np.minimum(ij_hi[1][sel], shape[1] - 1)]
        return [ii * shape[1] + jj for ii in i for jj in j]

    t = np.flatnonzero(terr)
    zmax = np.full(shape[0] * shape[1], -np.inf)
    np.maximum.at(zmax, np.concatenate(corners(t)), np.tile(hi[2][t], 4))
    pad = np.pad(zmax.reshape(shape), 1, constant_values=-np.inf)
    dil = np.max([pad[1 + a:1 + a + shape[0], 1 + b:1 + b + shape[1]] for a in (-1, 0, 1) for b in (-1, 0, 1)],
                 axis=0).ravel()
    b = np.flatnonzero(~terr)
    near = np.zeros(len(b), dtype=bool)
    for c in corners(b):
        near |= lo[2][b] <= dil[c] + eps
    keep = terr.copy()
    keep[b[near]] = True
    return keep


def _self_intersections(V, F, patch, lo, hi, cell, eps, max_pairs) -> int:
    if not (patch != 0).any():
        return 0
    base = [x.min() for x in lo]
    il = [np.floor((lo[k] - base[k]) / cell).astype(np.int64) for k in range(3)]
    ih = [np.floor((hi[k] - base[k]) / cell).astype(np.int64) for k in range(3)]
    dims = [int(x.max()) + 1 for x in ih]
    npatch = int(patch.max()) + 1
    n_entries = int(np.sum((ih[0] - il[0] + 1) * (ih[1] - il[1] + 1) * (ih[2] - il[2] + 1)))
    # cap cells per triangle (big roof/terrain triangles) and keep the cell keys in int64: coarser grid if needed
    if n_entries > max(4 * max_pairs // 10, 8 * len(F)) or float(np.prod(dims, dtype=float)) * npatch > 2.0 ** 62:
        return _self_intersections(V, F, patch, lo, hi, cell * 2, eps, max_pairs)
    tri, flat, first = _grid_entries(il, ih, dims, patch != 0)
    # entries sorted by cell, then patch: each building entry against the entries of lower patches
    # in its cell (each pair of different patches once per shared cell)
    pe = patch[tri]
    key = flat * npatch + pe
    order = np.argsort(key)
    key, tri, first, pe = key[order], tri[order], first[order], pe[order]
    pos_b = np.flatnonzero(pe > 0)
    c_start = np.searchsorted(key, key[pos_b] - pe[pos_b])
    cnt = np.searchsorted(key, key[pos_b]) - c_start
    # the boxes in entry order: a building entry's values repeat along its pairs and its partners
    # are runs of entries, so the pair tests below read memory in order instead of gathering
    elo, ehi = [x[tri] for x in lo], [x[tri] for x in hi]
    hits = 0
    # in chunks of at most max_pairs candidate pairs
    csum = np.cumsum(cnt)
    bounds = np.searchsorted(csum, np.arange(0, int(csum[-1]) if len(csum) else 0, max_pairs), side="right")
    for lo_i, hi_i in zip(bounds.tolist(), bounds[1:].tolist() + [len(cnt)]):
        pb, cs, cn = pos_b[lo_i:hi_i], c_start[lo_i:hi_i], cnt[lo_i:hi_i]
        rc = np.repeat(cs - (np.cumsum(cn) - cn), cn) + np.arange(int(cn.sum()))
        # a pair sharing several cells is taken in the first cell of their boxes' overlap: the cell
        # where, along each axis, one of the two boxes starts; then the boxes must overlap along x
        keep = (np.repeat(first[pb], cn) | first[rc]) == 7
        keep &= np.repeat(elo[0][pb], cn) <= ehi[0][rc] + eps
        keep &= elo[0][rc] <= np.repeat(ehi[0][pb], cn) + eps
        ra, rc = np.repeat(pb, cn)[keep], rc[keep]
        for k in (1, 2):
            ov = (elo[k][ra] <= ehi[k][rc] + eps) & (elo[k][rc] <= ehi[k][ra] + eps)
            ra, rc = ra[ov], rc[ov]
        hits += _crossing_pairs(V, F, tri[ra], tri[rc], eps)
    return hits


def _grid_entries(il, ih, dims, wanted):
    """Every (triangle, grid cell) of the boxes spanning cells il..ih (per-axis lists), in cells that
    hold a ``wanted`` triangle: (triangle (e,), flat cell index (e,), first (e,) uint8 bits 1/2/4
    set where the cell is the box's first along x/y/z)."""
    tri = np.arange(len(il[0]))
    if dims[0] * dims[1] * dims[2] <= 8 * len(tri) + (1 << 20):  # skip cells without a wanted triangle
        w_tri, w_cells = _grid_cells(np.flatnonzero(wanted), il, ih)
        mark = np.zeros(dims, dtype=bool)
        mark[tuple(w_cells)] = True
        # the other triangles only where their box reaches a wanted triangle's column (summed-area table)
        col = np.zeros((dims[0] + 1, dims[1] + 1), dtype=np.int64)
        col[1:, 1:] = mark.any(axis=2).cumsum(axis=0).cumsum(axis=1)
        x0, x1, y0, y1 = il[0], ih[0] + 1, il[1], ih[1] + 1
        reach = col[x1, y1] - col[x0, y1] - col[x1, y0] + col[x0, y0] > 0
        tri, cells = _grid_cells(np.flatnonzero(reach & ~wanted), il, ih)
        k = mark[tuple(cells)]
        tri = np.concatenate([w_tri, tri[k]])
        cells = [np.concatenate([w, c[k]]) for w, c in zip(w_cells, cells)]
    else:
        tri, cells = _grid_cells(tri, il, ih)
    flat = (cells[0] * dims[1] + cells[1]) * dims[2] + cells[2]
    first = np.zeros(len(tri), dtype=np.uint8)
    for k in range(3):
        first |= (cells[k] == il[k][tri]).astype(np.uint8) << k
    return tri, flat, first


def _grid_cells(tri, il, ih):
    """The cells of the boxes of triangles tri spanning il..ih (per-axis lists): (triangle (e,),
    [x, y, z] cell indices (e,) each), one entry per triangle and cell."""
    cells = []
    for k in range(3):  # expand the boxes' cell ranges one axis at a time
        span = ih[k][tri] - il[k][tri] + 1
        start = np.cumsum(span) - span
        step = np.arange(int(span.sum())) - np.repeat(start, span)
        tri = np.repeat(tri, span)
        cells = [np.repeat(c, span) for c in cells] + [il[k][tri] + step]
    return tri, cells


def _crossing_pairs(V, F, a, b, eps) -> int:
    """How many of the triangle pairs (a, b) sharing no vertex cross (6 segment-triangle tests)."""
    fa = [F[a, i] for i in range(3)]
    fb = [F[b, j] for j in range(3)]
    share = np.zeros(len(a), dtype=bool)
    for i in range(3):
        for j in range(3):
            share |= fa[i] == fb[j]
    a, b = a[~share], b[~share]
    if len(a) == 0:
        return 0
    hit = np.zeros(len(a), dtype=bool)
    for s, t in ((a, b), (b, a)):
        T0, T1, T2 = V[F[t, 0]], V[F[t, 1]], V[F[t, 2]]
        for k in range(3):
            P0 = V[F[s, k]]
            P1 = V[F[s, (k + 1) % 3]]
            hit |= _segment_hits_triangle(P0, P1, T0, T1, T2, eps)
    return int(hit.sum())


def _segment_hits_triangle(P0, P1, A, B, C, eps):
    """Vectorised Moller-Trumbore: segment P0-P1 crosses the inside of triangle ABC (strictly)."""
    d = P1 - P0
    e1 = B - A
    e2 = C - A
    h = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, h)
    scale = np.linalg.norm(e1, axis=1) * np.linalg.norm(e2, axis=1) * np.linalg.norm(d, axis=1)
    ok = np.abs(det) > 1e-12 * np.maximum(scale, 1e-300)
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = P0 - A
    u = np.einsum("ij,ij->i", s, h) * inv
    qv = np.cross(s, e1)
    v = np.einsum("ij,ij->i", d, qv) * inv
    t = np.einsum("ij,ij->i", e2, qv) * inv
    tol = 1e-7
    return ok & (u > tol) & (v > tol) & (u + v < 1 - tol) & (t > tol) & (t < 1 - tol)


def check_surface(surface: Surface, tol: Tolerances, q: np.ndarray = None, edges=None,
                  area: np.ndarray = None, crossings=None) -> dict:
    """The every-run checks: counts for the report (see module docstring). q: the triangles' Qt
    (geometry.triangle_quality), edges: _edge_table(surface.faces), area: their areas, when the
    caller has them already; crossings: a Future of their self_intersections (with any grid cell:
    the count is the same) when the caller started it already."""
    V, F = surface.vertices, surface.faces
    once, many, inconsistent = _edge_table(F) if edges is None else edges
    q = triangle_quality(V, F) if q is None else q
    area = triangle_areas(V, F) if area is None else area
    degenerate = int(np.sum((q < 1e-3) | (area <= tol.precision ** 2)))
    report = {
        "triangles": int(len(F)),
        "vertices": int(len(V)),
        "boundary_loops": _components(once),
        "boundary_edges": int(len(once)),
        "non_manifold_edges": int(many),
        "inconsistent_edges": inconsistent,
    }
    report["self_intersections"] = (crossings.result() if crossings is not None else
                                    self_intersections(V, F, surface.patch, _grid_cell(area)))
    report["degenerate"] = degenerate
    return report


def _grid_cell(area: np.ndarray) -> float:
    """The self-intersection check's grid cell (any size gives the same count): 4 x the square root
    of the median of (up to about a million of) these triangle areas, at least 1 m."""
    if not len(area):
        return 1.0
    return max(4.0 * float(np.sqrt(np.median(area[::max(1, len(area) // 1_000_000)]))), 1.0)
