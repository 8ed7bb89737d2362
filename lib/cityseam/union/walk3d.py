"""The 3D boundary walk for unions of vertical prisms (building parts), exact on the snap grid.

Input: footprints (a polygon with holes, extruded from ``base`` to ``top``), the parts of one or
many building clusters. Output: the closed, outward-oriented boundary shells of their union, with
coplanar adjacent faces merged into planar polygons with holes, and the ground outlines.

How (paper section 3.1.2, specialised to the facets city parts have: every facet is vertical or
horizontal). All facets' traces on the ground are cut against each other once, in one exact 2D
arrangement (:mod:`.walk2d`): every wall of the result stands on a piece of it and every roof or
floor is a union of its faces, so one snap rounding serves every facet and the facets meet
exactly. Each face of the arrangement knows the parts over it, hence the set of heights it is
solid at (a union of z-intervals). Then:

* a wall stands on a piece wherever exactly one side is solid (the solid side's interval set
  minus the other's), facing the empty side;
* a roof lies at the upper end, a floor at the lower end, of each interval of a face; the roof
  (floor) polygons at one level are the boundaries of those faces, walked with the 2D rule;
* walls in one plane facing one way are merged by a second 2D walk in the plane's (p, z)
  coordinates (all planes at once, side by side);
* vertices where another facet's corner lies on an edge are inserted (T-junctions closed), and
  vertices where the surface runs straight on are removed;
* shells are collected by walking from facet to facet across edges; where more than two facets
  meet at an edge (parts touching along an edge), the walk continues on the facet with the
  smallest dihedral angle through the solid, which keeps the touching parts separate shells
  (non_manifold = "separate"); vertices shared that way are split per shell;
* shells with negative volume bound enclosed voids (never reached from outside): left out, the
  void counts as solid. Open courtyards are not enclosed and stay.

non_manifold = "bridge" closes each edge or vertex contact with a bridge prism one grid step wide
and runs the walk again. Every such place is reported in the notes.

Cost. Every step works on flat arrays for all parts at once (the loops of all faces laid end to
end, with lengths and owners; sorts and packed keys instead of per-face dicts), so a city costs a
few dozen array passes over its corners; Python loops run only over the rare cases (pinched loops,
holes, non-manifold edges, self-touching shells). The output is the same, byte for byte, as the
per-face formulation it replaced (bench/README.md has the timings).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import gcd

import numpy as np

from cityseam.core.geometry import is_consistently_oriented, is_watertight, signed_volume, triangulate_faces
from cityseam.core.model import Footprint, Polyhedron, paused_gc
from cityseam.core.tolerances import Tolerances
from .walk2d import (Segments, WalkError, _contains_doubled, _expand, boundary_loops_flat, build_arrangement,
                     components, from_grid, loop_area2, perm_cycles, split_pinched, to_grid, unique_rows)

__all__ = ["PrismUnion", "unite_prisms", "GridPrism", "WalkPolyhedron", "triangulate_checked"]


def _face_ok(tri: np.ndarray, face) -> bool:
    """True when the triangles of one face have exactly the face's loop edges as their boundary."""
    if len(tri) == 0:
        return False
    d = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    loops = np.concatenate([np.column_stack([lp, np.roll(lp, -1)]) for lp in face])
    # interior edges come in opposite pairs; what is left must be the loops' directed edges
    key = d[:, 0] * (1 << 32) + d[:, 1]
    rkey = d[:, 1] * (1 << 32) + d[:, 0]
    uk, cnt = np.unique(key, return_counts=True)
    if np.any(cnt > 1):
        return False
    left = np.setdiff1d(uk, rkey, assume_unique=False)
    lk = np.unique(loops[:, 0] * (1 << 32) + loops[:, 1])
    return len(lk) == len(loops) and np.array_equal(np.sort(left), lk)


def _flat(vertices: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(m,) True for triangles whose height is below 1e-10 of their longest edge (collinear corners)."""
    a, b, c = vertices[tri[:, 0]], vertices[tri[:, 1]], vertices[tri[:, 2]]
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    longest = np.max([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1),
                      np.linalg.norm(a - c, axis=1)], axis=0)
    return area2 <= 1e-10 * longest ** 2


def _cdt_face(vertices: np.ndarray, face) -> np.ndarray:
    """Outward triangles of one planar face by a constrained Delaunay triangulation of its loops
    (cityseam.mesh2d.tri2d's CDT) in the face's plane; an empty array when the CDT refuses the loops."""
    from cityseam.core.geometry import _plane_basis, face_normal
    from cityseam.mesh2d.tri2d import MeshError, cdt, inside

    loops = [np.asarray(lp, np.int64) for lp in face]
    idx = np.concatenate(loops)
    u, v = _plane_basis(face_normal(vertices[loops[0]]))
    pts = vertices[idx]
    uv = np.stack([pts @ u, pts @ v], axis=1)
    uv -= uv.mean(axis=0)
    starts = np.cumsum([0] + [len(lp) for lp in loops])
    local = np.arange(len(idx))
    edges = np.concatenate([np.column_stack([local[s0:s1], np.roll(local[s0:s1], -1)])
                            for s0, s1 in zip(starts[:-1], starts[1:])])
    try:
        t = cdt(uv, edges)
    except MeshError:
        return np.zeros((0, 3), np.int64)
    if t.vertices_count() != len(idx) + 3:  # duplicate points were merged
        return np.zeros((0, 3), np.int64)
    tri = inside(t)
    a, b, c = uv[tri[:, 0]], uv[tri[:, 1]], uv[tri[:, 2]]
    cr = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    tri = np.where((cr < 0)[:, None], tri[:, [0, 2, 1]], tri)  # counter-clockwise about the normal
    return idx[tri]


def triangulate_checked(vertices: np.ndarray, faces) -> np.ndarray:
    """(m,3) int64 outward triangles of planar faces with holes, conforming to every face vertex.

    Uses cityseam.core.geometry.triangulate_faces (earcut) and checks each face: earcut drops a vertex
    that falls in line with a hole bridge (a hole edge collinear with an outer edge, common on
    city roofs), leaving a T-junction. Such a face is triangulated again with its vertices moved
    by a tiny deterministic jitter (1e-7 of its size) so that nothing is exactly collinear; the
    triangles then use every vertex. Raises WalkError if a face still fails.
    """
    import mapbox_earcut as earcut

    from cityseam.core.geometry import _plane_basis, face_normal

    out = []
    for face in faces:
        if len(face) == 1 and len(face[0]) == 4:
            q = np.asarray(face[0], np.int64)
            p = vertices[q]
            c1 = np.cross(p[1] - p[0], p[2] - p[1])
            c2 = np.cross(p[2] - p[1], p[3] - p[2])
            c3 = np.cross(p[3] - p[2], p[0] - p[3])
            c4 = np.cross(p[0] - p[3], p[1] - p[0])
            if min(c1 @ c2, c1 @ c3, c1 @ c4) > 0:  # strictly convex: a fan is conforming
                # |c1|, |c3|: twice the areas of the fan's triangles (0,1,2), (2,3,0); not flat
                # (as _flat: height above 1e-10 of the longest edge; a corner merely rounded off
                # its neighbours' line is convex but flat)
                d = p[[1, 2, 3, 0, 2]] - p[[0, 1, 2, 3, 0]]
                l2 = float(np.einsum("ij,ij->i", d, d).max())
                if min(c1 @ c1, c3 @ c3) > 1e-20 * l2 * l2:
                    out.append(np.array([[q[0], q[1], q[2]], [q[0], q[2], q[3]]], np.int64))
                    continue
        tri = triangulate_faces(vertices, [face])
        if _face_ok(tri, face) and _flat(vertices, tri).any():
            # earcut cut an ear through a vertex lying on the line of its neighbours (a kept
            # straight vertex): a zero-area triangle; a CDT never makes one
            tri = _cdt_face(vertices, face)
        if not _face_ok(tri, face):
            loops = [np.asarray(lp, np.int64) for lp in face]
            idx = np.concatenate(loops)
            normal = face_normal(vertices[loops[0]])
            u, v = _plane_basis(normal)
            pts = vertices[idx]
            uv = np.stack([pts @ u, pts @ v], axis=1)
            size = float(np.ptp(uv, axis=0).max()) or 1.0
            rng = np.random.default_rng(len(idx))
            ok = False
            for _ in range(5):
                jit = uv + rng.uniform(-1e-7, 1e-7, uv.shape) * size
                ends = np.cumsum([len(lp) for lp in loops]).astype(np.uint32)
                t = np.asarray(earcut.triangulate_float64(jit, ends), dtype=np.int64).reshape(-1, 3)
                if len(t) == 0:
                    continue
                a, b, c = jit[t[:, 0]], jit[t[:, 1]], jit[t[:, 2]]
                cr = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
                t = np.where((cr < 0)[:, None], t[:, [0, 2, 1]], t)
                tri = idx[t]
                if _face_ok(tri, face):
                    ok = True
                    break
            if not ok:
                raise WalkError("a face could not be triangulated conformingly")
        out.append(tri)
    return np.concatenate(out) if out else np.zeros((0, 3), np.int64)


class WalkPolyhedron(Polyhedron):
    """A Polyhedron whose :meth:`triangles` always use every face vertex (see triangulate_checked)."""

    def triangles(self) -> np.ndarray:
        return triangulate_checked(self.vertices, self.faces)


@dataclass
class GridPrism:
    """A prism: rings on the grid (list of (n,2) int64: shell CCW first, holes CW), base < top (metres).

    Heights need no grid: the walk only compares them (they become ranks among the distinct levels).
    """

    rings: list[np.ndarray]
    base: float
    top: float


@dataclass
class PrismUnion:
    """The union's boundary in metres.

    polyhedra: closed shells (one per manifold piece). shell_labels: per shell, the indices of the
    input prisms whose solid it bounds. volume (m^3, enclosed voids counted as solid), area (m^2).
    bottom_outlines: ground loops (n,3) at z = 0, outer CCW, holes CW (seen from above).
    notes: non-manifold places, voids, bridges.
    """

    polyhedra: list[Polyhedron]
    shell_labels: list[list[int]]
    volume: float
    area: float
    bottom_outlines: list[np.ndarray]
    notes: list[str] = field(default_factory=list)
    nonmanifold: list[tuple] = field(default_factory=list)  # grid places: ("edge", a, b) / ("vertex", p)
    shell_volumes: list[float] = field(default_factory=list)
    shell_areas: list[float] = field(default_factory=list)
    shell_outlines: list[list[np.ndarray]] = field(default_factory=list)
    shell_notes: list[list[str]] = field(default_factory=list)
    rounded: int = 0  # crossings of part outlines snap-rounded to the grid
    rounded_labels: np.ndarray = field(default=None)  # per such crossing: the index of one of its prisms


def grid_prisms(footprints: list[Footprint], tol: Tolerances) -> list[GridPrism]:
    """Footprints to grid prisms (rings snapped, repeated closing vertex dropped)."""
    rings_m = [np.asarray(r, float)[:, :2] for fp in footprints for r in [fp.shell, *fp.holes]]
    if not rings_m:
        return []
    lens = np.array([len(r) for r in rings_m], np.int64)
    g = to_grid(np.concatenate(rings_m), tol)
    starts = np.cumsum(lens) - lens
    ends = starts + lens
    closed = np.zeros(len(lens), bool)
    two = np.flatnonzero(lens > 1)
    closed[two] = np.all(g[starts[two]] == g[ends[two] - 1], axis=1)
    ends = ends - closed
    rs = [g[a:b] for a, b in zip(starts.tolist(), ends.tolist())]
    out = []
    k = 0
    for fp in footprints:
        n = 1 + len(fp.holes)
        out.append(GridPrism(rs[k:k + n], float(fp.base), float(fp.top)))
        k += n
    return out


def unite_prisms(prisms: list[GridPrism], tol: Tolerances, non_manifold: str = "separate",
                 check: bool = True) -> PrismUnion:
    """Boundary of the union of grid prisms (see the module docstring). Raises WalkError."""
    with paused_gc():
        return _unite_prisms(prisms, tol, non_manifold, check)


def _cross_rows(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """Row-wise cross products A x B of (n,3) arrays: np.cross's arithmetic, without its
    per-call checks (which cost more than the maths on the walk's arrays)."""
    cr = np.empty_like(A)
    cr[:, 0] = A[:, 1] * B[:, 2] - A[:, 2] * B[:, 1]
    cr[:, 1] = A[:, 2] * B[:, 0] - A[:, 0] * B[:, 2]
    cr[:, 2] = A[:, 0] * B[:, 1] - A[:, 1] * B[:, 0]
    return cr


def _unite_prisms(prisms, tol, non_manifold, check):
    res = _unite(prisms, tol, check)
    if non_manifold == "bridge" and res.nonmanifold:
        bridges = _bridges(res.nonmanifold, tol.precision)
        res2 = _unite(list(prisms) + bridges, tol, check)
        n_in = len(prisms)
        res2.shell_labels = [[k for k in lab if k < n_in] for lab in res2.shell_labels]
        res2.notes = [n.replace("non-manifold", "bridged non-manifold") for n in res.notes] + [
            n for n in res2.notes if "non-manifold" in n and "bridged" not in n]
        res2.notes += [n for n in res.notes if "non-manifold" not in n]
        return res2
    return res


def _bridges(places, step: float) -> list[GridPrism]:
    """Bridge prisms one grid step wide over each non-manifold edge / vertex (places: xy grid, z metres)."""
    out = []
    for place in places:
        if place[0] == "edge":
            a, b = np.asarray(place[1]), np.asarray(place[2])
            if a[0] == b[0] and a[1] == b[1]:  # vertical edge
                x, y = int(a[0]), int(a[1])
                sq = np.array([[x - 1, y - 1], [x + 1, y - 1], [x + 1, y + 1], [x - 1, y + 1]], np.int64)
                out.append(GridPrism([sq], float(min(a[2], b[2])), float(max(a[2], b[2]))))
            else:  # horizontal edge at z
                d = (b - a)[:2].astype(float)
                n = np.array([-d[1], d[0]]) / np.hypot(*d)
                o = np.round(n).astype(np.int64)
                if not o.any():
                    o = np.sign(np.round(n * 2)).astype(np.int64)
                e = np.round(d / np.hypot(*d)).astype(np.int64)
                p0, p1 = a[:2] - e, b[:2] + e
                ring = np.array([p0 - o, p1 - o, p1 + o, p0 + o], np.int64)
                if loop_area2(ring) < 0:
                    ring = ring[::-1].copy()
                z = float(a[2])
                out.append(GridPrism([ring], max(0.0, z - step), z + step))
        else:
            p = np.asarray(place[1])
            x, y, z = int(p[0]), int(p[1]), float(p[2])
            sq = np.array([[x - 1, y - 1], [x + 1, y - 1], [x + 1, y + 1], [x - 1, y + 1]], np.int64)
            out.append(GridPrism([sq], max(0.0, z - step), z + step))
    return out


def _unite(prisms: list[GridPrism], tol: Tolerances, check: bool) -> PrismUnion:
    notes: list[str] = []
    rings, labels = [], []
    for k, pr in enumerate(prisms):
        if pr.top <= pr.base:
            notes.append(f"prism {k}: no height on the {tol.precision} m grid, left out")
            continue
        for r in pr.rings:
            rings.append(r)
            labels.append(k)
    arr = build_arrangement(Segments.from_rings(rings, labels))
    if arr.n_pieces == 0:
        return PrismUnion([], [], 0.0, 0.0, [], notes)
    zf = np.array([[p.base, p.top] for p in prisms], np.float64).reshape(-1, 2)
    zl, zr = np.unique(zf, return_inverse=True)  # the distinct levels (m); heights as ranks from here on
    zr = zr.reshape(-1, 2)
    base, top = zr[:, 0].astype(np.int64), zr[:, 1].astype(np.int64)
    ground = int(np.searchsorted(zl, 0.0)) if np.any(zl == 0.0) else -1
    nc, ne = arr.n_cycles, arr.n_pieces
    nz = len(zl) + 1
    n_prisms = len(prisms)
    # z-interval set of every face (cycle) of the arrangement, from the prisms over it:
    # iv_c, iv_a, iv_b sorted by (cycle, a), disjoint, touching intervals merged
    iv_c, iv_a, iv_b = _merge_intervals_flat(np.repeat(np.arange(nc), np.diff(arr.cl_start)),
                                             base[arr.cl_label], top[arr.cl_label], nz)
    iv_start = np.searchsorted(iv_c, np.arange(nc + 1))
    origin, target = arr.origin(), arr.target()
    pts = arr.points
    cyc = arr.cycle
    # exact volume: sum over cycles of (twice the signed area) x (solid height), in cycle order
    area2 = _cycle_area2(pts, origin, target, cyc, nc)
    hgt = zl[iv_b] - zl[iv_a]
    hsum = np.zeros(nc)
    rank_in = np.arange(len(iv_c)) - iv_start[iv_c]
    for j in range(int(rank_in.max()) + 1 if len(rank_in) else 0):
        m = rank_in == j
        hsum[iv_c[m]] += hgt[m]
    has = np.flatnonzero(np.diff(iv_start) > 0)
    if len(has) == 0:
        vol2 = 0
    elif area2.dtype == object:
        vol2 = sum(int(a) * float(h) for a, h in zip(area2[has], hsum[has]))
    else:
        vol2 = float(np.cumsum(area2[has].astype(np.float64) * hsum[has])[-1])
    # ---- roofs (kind 0) and floors (kind 1): per level, the boundary of the faces ending there
    h_all = np.arange(2 * ne)
    twin_c = cyc[h_all ^ 1]
    ow, pos = _expand(iv_start[cyc], iv_start[cyc + 1])
    zt, zb = iv_b[pos], iv_a[pos]
    keep_t = ~_member(twin_c[ow] * nz + zt, iv_c * nz + iv_b)
    keep_b = ~_member(twin_c[ow] * nz + zb, iv_c * nz + iv_a)
    H = np.concatenate([ow[keep_t], ow[keep_b]])
    K = np.concatenate([np.zeros(int(keep_t.sum()), np.int64), np.ones(int(keep_b.sum()), np.int64)])
    Z = np.concatenate([zt[keep_t], zb[keep_b]])
    o = np.lexsort((Z, K, H))
    H, K, Z = H[o], K[o], Z[o]
    zk = Z * 2 + K
    uzk, first, inv = np.unique(zk, return_index=True, return_inverse=True)
    by_first = np.argsort(first, kind="stable")
    g_of = np.empty(len(uzk), np.int64)
    g_of[by_first] = np.arange(len(uzk))
    G = g_of[inv.reshape(-1)]
    level_zk = uzk[by_first]  # per group g: z * 2 + kind
    lsel, lstart, lhs = boundary_loops_flat(arr, H, G)
    nL = len(lsel)
    lzk = level_zk[lsel]
    lz, lkind = lzk // 2, lzk % 2
    lown = np.repeat(np.arange(nL), np.diff(lstart))
    # labels of each loop: the prisms over its faces that end at the level
    cw, cpos = _expand(arr.cl_start[cyc[lhs]], arr.cl_start[cyc[lhs] + 1])
    ll, lk = lown[cw], arr.cl_label[cpos]
    okl = np.where(lkind[ll] == 0, top[lk] == lz[ll], base[lk] == lz[ll])
    loop_labs = np.unique(ll[okl] * n_prisms + lk[okl])
    # simple loops (a loop through a vertex twice is split), then polygons per level
    P, plen, psrc = _split_pinched_flat(pts[origin[lhs]], np.diff(lstart), origin[lhs], len(pts))
    outer, f_loops, f_n = _assemble_flat(P, plen, lzk[psrc])
    f_zk = lzk[psrc[outer]]
    f_kind = f_zk % 2
    nf_r = len(outer)
    loop_face_r = np.repeat(np.arange(nf_r), f_n)
    rev = (lzk[psrc[f_loops]] % 2) == 1
    gi_, glen = _gather(plen, f_loops, rev)
    fv_r = np.column_stack([P[gi_], np.repeat(lzk[psrc[f_loops]] // 2, glen)])
    normals_r = np.zeros((nf_r, 3), np.int64)
    normals_r[:, 2] = np.where(f_kind == 0, 1, -1)
    bottom = np.zeros(nf_r, bool)
    bottom[(f_kind == 1) & (f_zk // 2 == ground)] = True
    # face labels: (face, prism) pairs from the outer loop's source loop
    src_o = psrc[outer]
    s0 = np.searchsorted(loop_labs, src_o * n_prisms)
    s1 = np.searchsorted(loop_labs, (src_o + 1) * n_prisms)
    fo, fpos = _expand(s0, s1)
    face_lab_f, face_lab_k = fo, loop_labs[fpos] % n_prisms
    # ---- walls: per half-edge, the heights where the face on its left is solid and the right one not
    wall_h, wall_z0, wall_z1 = _wall_intervals(cyc, iv_start, iv_a, iv_b, ne)
    fv_w, len_w, lf_w, normals_w = _merge_walls(arr, wall_h, wall_z0, wall_z1)
    fv = np.concatenate([fv_r, fv_w]) if len(fv_w) else fv_r
    lens = np.concatenate([glen, len_w])
    loop_face = np.concatenate([loop_face_r, lf_w + nf_r])
    normals = np.concatenate([normals_r, normals_w]) if len(normals_w) else normals_r
    nf = nf_r + len(normals_w)
    bottom = np.concatenate([bottom, np.zeros(len(normals_w), bool)])
    # ---- conformity: corners lying on vertical edges inserted; straight-on vertices dropped
    fv, lens, vv = _insert_vertical(fv, lens)
    fv, lens, vv = _drop_straight(fv, lens, vv)
    # ---- shells: walk facet to facet, smallest dihedral angle through the solid at shared edges
    sh = _shells(fv, lens, loop_face, nf, normals, vv)
    places = sh.places
    n_sh = sh.n_shells
    Vm = np.empty(sh.V.shape, np.float64)
    Vm[:, :2] = from_grid(sh.V[:, :2], tol)
    Vm[:, 2] = zl[sh.V[:, 2]]
    # shells touching themselves along an edge get a vertex per face pair (rare: done per shell)
    flagged = _self_touching_shells(sh)
    override = {}
    for s in flagged.tolist():
        vm, sf = _split_multi_edges(Vm[sh.v_start[s]:sh.v_start[s + 1]], sh.shell_faces(s))
        override[s] = (vm, sf)
    closed_all, vols, areas = _measures_flat(Vm, sh, flagged)
    if override:
        ks = sorted(override)
        c2, v2, a2 = _shells_measures([override[s] for s in ks])
        closed_all = closed_all and c2
        vols[ks], areas[ks] = v2, a2
    if check and not closed_all:
        raise WalkError("a shell is not closed after the walk (internal error)")
    # ground outlines: bottom faces' loops reversed (seen from above), per shell in face order
    bl = np.flatnonzero(bottom[sh.loop_face])  # loops (shell-major order) of bottom faces
    bidx, blen = _gather(sh.loop_len, bl, np.ones(len(bl), bool))
    bottom_by_shell: list[list[np.ndarray]] = [[] for _ in range(n_sh)]
    if len(bl):
        gc = sh.loc_global[bidx]
        bv = Vm[gc]
        be = np.cumsum(blen).tolist()
        bsplit = [bv[x - n:x] for x, n in zip(be, blen.tolist())]
        for s, lp in zip(sh.loop_shell[bl].tolist(), bsplit):
            bottom_by_shell[s].append(lp)
    for s, (vm, sf) in override.items():  # their loops may have gained vertices
        fids = sh.face_order[sh.face_start[s]:sh.face_start[s + 1]]
        bottom_by_shell[s] = [vm[lp[::-1]] for f, floops in zip(fids.tolist(), sf) if bottom[f] for lp in floops]
    # shell labels: prisms of the roof and floor faces of each shell
    sl = np.unique(sh.shell_of[face_lab_f] * n_prisms + face_lab_k)
    sl_start = np.searchsorted(sl // n_prisms, np.arange(n_sh + 1))
    sl_k = (sl % n_prisms).tolist()
    loc = sh.loc
    lst = sh.loop_start.tolist()
    loop_arrs = [loc[x:y] for x, y in zip(lst[:-1], lst[1:])]
    fls = sh.face_loop_start
    faces_all = [[loop_arrs[i]] for i in fls[:-1].tolist()]
    for f in np.flatnonzero(np.diff(fls) > 1).tolist():  # faces with holes
        faces_all[f] = loop_arrs[fls[f]:fls[f + 1]]
    polyhedra, shell_labels, shell_vol, shell_area, shell_out, shell_notes = [], [], [], [], [], []
    voids = []
    volume_voids = 0.0
    keep_sh = []
    fs = sh.face_start.tolist()
    vs = sh.v_start.tolist()
    for s, (vol, area) in enumerate(zip(vols.tolist(), areas.tolist())):
        if vol < 0:
            vg = sh.V[vs[s]:vs[s + 1]]
            voids.append((vg.min(axis=0), vg.max(axis=0), -vol))
            volume_voids += vol
            continue
        if s in override:
            verts_m, sfaces = override[s]
        else:
            verts_m, sfaces = Vm[vs[s]:vs[s + 1]], faces_all[fs[s]:fs[s + 1]]
        polyhedra.append(WalkPolyhedron(vertices=verts_m, faces=sfaces))
        shell_labels.append(sl_k[sl_start[s]:sl_start[s + 1]])
        shell_vol.append(vol)
        shell_area.append(area)
        shell_out.append(bottom_by_shell[s])
        shell_notes.append([])
        keep_sh.append(s)

    def metres(vg):
        vg = np.asarray(vg)
        m = np.empty(vg.shape, np.float64)
        m[..., :2] = from_grid(vg[..., :2], tol)
        m[..., 2] = zl[vg[..., 2].astype(np.int64)]
        return m

    if polyhedra:
        ks = np.asarray(keep_sh, np.int64)
        blo = np.minimum.reduceat(Vm, sh.v_start[:-1], axis=0)[ks]
        bhi = np.maximum.reduceat(Vm, sh.v_start[:-1], axis=0)[ks]
        for i, s in enumerate(keep_sh):
            if s in override:
                blo[i], bhi[i] = polyhedra[i].vertices.min(axis=0), polyhedra[i].vertices.max(axis=0)
    else:
        blo = bhi = np.zeros((0, 3))

    def owners(pts_m):
        """Per point (q,3) m: the first kept shell whose box holds it (or None)."""
        out = []
        for c0 in range(0, len(pts_m), 256):
            q = pts_m[c0:c0 + 256]
            inb = (np.all(q[:, None, :] >= blo[None] - 1e-9, axis=2)
                   & np.all(q[:, None, :] <= bhi[None] + 1e-9, axis=2))
            first = np.argmax(inb, axis=1) if inb.shape[1] else np.zeros(len(q), np.int64)
            has = inb.any(axis=1) if inb.shape[1] else np.zeros(len(q), bool)
            out += [int(f) if h else None for f, h in zip(first.tolist(), has.tolist())]
        return out

    msgs, where = [], []
    for lo, hi, v in voids:
        c = (metres(lo) + metres(hi)) / 2.0
        msgs.append(f"enclosed void of {v:.3f} m^3 near ({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m left out "
                    "(counted as solid)")
        where.append(c)
    for place in places:
        xyz = metres(place[1])
        if place[0] == "edge":
            xyz2 = metres(place[2])
            msg = ("non-manifold edge (parts touch along an edge) from ({:.3f}, {:.3f}, {:.3f}) to "
                   "({:.3f}, {:.3f}, {:.3f}) m: kept as separate shells".format(*xyz, *xyz2))
        else:
            msg = ("non-manifold vertex (parts touch at a point) at ({:.3f}, {:.3f}, {:.3f}) m: "
                   "kept as separate shells".format(*xyz))
        msgs.append(msg)
        where.append(xyz)
    if msgs:
        for msg, k in zip(msgs, owners(np.array(where, np.float64).reshape(-1, 3))):
            notes.append(msg)
            if k is not None:
                shell_notes[k].append(msg)
    volume = vol2 / 2.0 * tol.precision ** 2 - volume_voids
    places = [(p[0], *[[int(q[0]), int(q[1]), float(zl[q[2]])] for q in p[1:]]) for p in places]
    bottom_outlines = [lp for so in shell_out for lp in so]
    return PrismUnion(polyhedra, shell_labels, float(volume), float(sum(shell_area)), bottom_outlines, notes,
                      places, shell_vol, shell_area, shell_out, shell_notes, arr.rounded, arr.rounded_labels)


def _next_index(lens: np.ndarray) -> np.ndarray:
    """For loops of the given lengths laid end to end: the index of each corner's successor."""
    total = int(lens.sum())
    nxt = np.arange(1, total + 1)
    ends = np.cumsum(lens)
    nxt[ends - 1] = ends - lens
    return nxt


def _split_multi_edges(verts: np.ndarray, sfaces):
    """Give each face pair of an edge used by more than two faces of one shell its own copy.

    Where a shell touches itself along an edge whose ends are ordinary (manifold) vertices, the
    two face pairs would share one edge; a midpoint vertex per pair (same position, own index)
    makes the shell a 2-manifold by index. Pairs are the faces running the edge in opposite
    directions, matched in face order.
    """
    flat = np.concatenate([lp for f in sfaces for lp in f])
    lens = np.array([len(lp) for f in sfaces for lp in f])
    nb = flat[_next_index(lens)]
    ek = np.minimum(flat, nb) * len(verts) + np.maximum(flat, nb)
    ek.sort()
    if len(ek) < 3 or not np.any(ek[2:] == ek[:-2]):
        return verts, sfaces
    uses: dict = {}
    for fi, face in enumerate(sfaces):
        for li, lp in enumerate(face):
            for k in range(len(lp)):
                a, b = int(lp[k]), int(lp[(k + 1) % len(lp)])
                uses.setdefault((min(a, b), max(a, b)), []).append((fi, li, a, b))
    multi = {e: u for e, u in uses.items() if len(u) > 2}
    if not multi:
        return verts, sfaces
    extra = []
    inserts: dict = {}  # (fi, li) -> {(a, b): new index}
    n = len(verts)
    for (i, j), us in sorted(multi.items()):
        fwd = [u for u in us if u[2] == i]
        bwd = [u for u in us if u[2] == j]
        for uf, ub in zip(fwd, bwd):
            m = n + len(extra)
            extra.append((verts[i] + verts[j]) / 2.0)
            for fi, li, a, b in (uf, ub):
                inserts.setdefault((fi, li), {})[(a, b)] = m
    out = []
    for fi, face in enumerate(sfaces):
        nf = []
        for li, lp in enumerate(face):
            ins = inserts.get((fi, li))
            if not ins:
                nf.append(lp)
                continue
            seq = []
            for k in range(len(lp)):
                a, b = int(lp[k]), int(lp[(k + 1) % len(lp)])
                seq.append(a)
                if (a, b) in ins:
                    seq.append(ins[(a, b)])
            nf.append(np.asarray(seq, np.int64))
        out.append(nf)
    return np.vstack([verts, np.asarray(extra)]), out


def _shells_measures(shells) -> tuple[bool, np.ndarray, np.ndarray]:
    """(all closed, signed volumes (k,), areas (k,)) of polygon shells [(vertices, faces)], at once."""
    if not shells:
        return True, np.zeros(0), np.zeros(0)
    loops, face_sh, loop_face = [], [], []
    off = 0
    nfaces = 0
    for sh, (verts, faces) in enumerate(shells):
        for f in faces:
            for lp in f:
                loops.append(np.asarray(lp, np.int64) + off)
                loop_face.append(nfaces)
            face_sh.append(sh)
            nfaces += 1
        off += len(verts)
    V = np.concatenate([v for v, _ in shells])
    lens = np.array([len(lp) for lp in loops])
    a = np.concatenate(loops)
    b = a[_next_index(lens)]
    starts = np.cumsum(lens) - lens
    lid = np.repeat(np.arange(len(loops)), lens)
    n = len(V)
    k = a * n + b
    uk, cnt = np.unique(k, return_counts=True)
    closed = bool(np.all(cnt == 1)) and bool(np.all(np.isin(b * n + a, uk)))
    cr = _cross_rows(V[a], V[b])
    p0 = V[a[starts]][lid]
    loop_face = np.asarray(loop_face, np.int64)
    face_sh = np.asarray(face_sh, np.int64)
    vols = np.zeros(len(shells))
    np.add.at(vols, face_sh[loop_face[lid]], np.einsum("ij,ij->i", p0, cr) / 6.0)
    nf = np.zeros((nfaces, 3))
    np.add.at(nf, loop_face[lid], cr)
    areas = np.zeros(len(shells))
    np.add.at(areas, face_sh, 0.5 * np.linalg.norm(nf, axis=1))
    return closed, vols, areas


def _shell_measures(vertices: np.ndarray, faces) -> tuple[bool, float, float]:
    """(closed, signed volume m^3, area m^2) of a polygon shell.

    closed: every directed loop edge occurs once and its reverse once (by vertex index).
    Volume by the divergence theorem over the loops, area by Newell normals per face.
    """
    loops = [np.asarray(lp, np.int64) for f in faces for lp in f]
    face_of = np.repeat(np.arange(len(faces)), [len(f) for f in faces])
    lens = np.array([len(lp) for lp in loops])
    a = np.concatenate(loops)
    starts = np.cumsum(lens) - lens
    lid = np.repeat(np.arange(len(loops)), lens)
    b = a[_next_index(lens)]
    n = len(vertices)
    k = a * n + b
    rk = b * n + a
    uk, cnt = np.unique(k, return_counts=True)
    closed = bool(np.all(cnt == 1)) and len(uk) == len(k) and bool(np.all(np.isin(rk, uk)))
    P, Q = vertices[a], vertices[b]
    cr = np.cross(P, Q)
    p0 = vertices[a[starts]][lid]
    vol = float(np.einsum("ij,ij->", p0, cr)) / 6.0
    nf = np.zeros((len(faces), 3))
    np.add.at(nf, face_of[lid], cr)
    area = 0.5 * float(np.linalg.norm(nf, axis=1).sum())
    return closed, vol, area


def _faces_area(vertices: np.ndarray, faces) -> float:
    total = 0.0
    for face in faces:
        n = np.zeros(3)
        for lp in face:
            p = vertices[lp]
            n += np.cross(p, np.roll(p, -1, axis=0)).sum(axis=0)
        total += 0.5 * float(np.linalg.norm(n))
    return total


def _member(q: np.ndarray, keys: np.ndarray) -> np.ndarray:
    """(n,) bool: q[i] occurs in the sorted int64 array keys."""
    if len(keys) == 0:
        return np.zeros(len(q), bool)
    i = np.searchsorted(keys, q)
    return keys[np.minimum(i, len(keys) - 1)] == q


def _merge_intervals_flat(c: np.ndarray, a: np.ndarray, b: np.ndarray, nz: int):
    """Per group c, the union of closed intervals [a, b] (ranks < nz): touching ones merged.

    Returns (group, a, b) of the merged intervals sorted by (group, a)."""
    if len(c) == 0:
        z = np.zeros(0, np.int64)
        return z, z.copy(), z.copy()
    A = c * nz + a
    B = c * nz + b
    o = np.lexsort((B, A))
    A, B = A[o], B[o]
    M = np.maximum.accumulate(B)
    new = np.ones(len(A), bool)
    new[1:] = A[1:] > M[:-1]
    s = np.flatnonzero(new)
    e = np.concatenate([s[1:] - 1, [len(A) - 1]])
    ra, rb = A[s], M[e]
    cc = ra // nz
    return cc, ra - cc * nz, rb - cc * nz


def _cycle_area2(pts, origin, target, cyc, nc):
    """(nc,) twice the signed area of every cycle, exact (int64, or object for huge extents)."""
    q = pts - pts.min(axis=0)
    if len(q) and int(q.max()) < (1 << 31):
        cr = q[origin, 0] * q[target, 1] - q[target, 0] * q[origin, 1]
        a2 = np.zeros(nc, np.int64)
        np.add.at(a2, cyc, cr)  # int64 wraps; the per-cycle sums fit, so they are exact
        return a2
    cr = (pts[origin, 0].astype(object) * pts[target, 1].astype(object)
          - pts[target, 0].astype(object) * pts[origin, 1].astype(object))
    a2 = np.array([0] * nc, dtype=object)
    for c, v in zip(cyc.tolist(), cr.tolist()):
        a2[c] += v
    return a2


def _gather(lens: np.ndarray, sel: np.ndarray, rev: np.ndarray):
    """Corner indices of loops ``sel`` (loops laid end to end with lengths ``lens``), each loop
    reversed where ``rev``; returns (indices, lengths of the selected loops)."""
    starts = np.cumsum(lens) - lens
    L = lens[sel]
    own = np.repeat(np.arange(len(sel)), L)
    j = np.arange(int(L.sum())) - np.repeat(np.cumsum(L) - L, L)
    j = np.where(rev[own], L[own] - 1 - j, j)
    return starts[sel][own] + j, L


def _split_pinched_flat(P: np.ndarray, lens: np.ndarray, vidx: np.ndarray, nv: int):
    """split_pinched over loops laid end to end: (corners, lengths, source loop per loop).

    vidx: (n,) vertex index of each corner (equal points, equal index)."""
    L = len(lens)
    lid = np.repeat(np.arange(L), lens)
    key = np.sort(lid * nv + vidx)
    dup = key[1:][key[1:] == key[:-1]]
    bad = np.unique(dup // nv)
    if len(bad) == 0:
        return P, lens, np.arange(L)
    starts = np.concatenate([[0], np.cumsum(lens)])
    cp, cl, cs = [], [], []
    prev = 0
    for f in bad.tolist():
        if f > prev:
            cp.append(P[starts[prev]:starts[f]])
            cl.append(lens[prev:f])
            cs.append(np.arange(prev, f))
        pieces = split_pinched(P[starts[f]:starts[f + 1]])
        for q in pieces:
            cp.append(q)
        cl.append(np.array([len(q) for q in pieces], np.int64))
        cs.append(np.full(len(pieces), f, np.int64))
        prev = f + 1
    if prev < L:
        cp.append(P[starts[prev]:])
        cl.append(lens[prev:])
        cs.append(np.arange(prev, L))
    return (np.concatenate(cp).reshape(-1, 2), np.concatenate(cl).astype(np.int64),
            np.concatenate(cs).astype(np.int64))


def _loops_area2(P: np.ndarray, lens: np.ndarray) -> np.ndarray:
    """Twice the signed area of every loop (loops laid end to end, each of length >= 1), exact."""
    L = len(lens)
    if L == 0:
        return np.zeros(0, np.int64)
    starts = np.cumsum(lens) - lens
    lid = np.repeat(np.arange(L), lens)
    mn = np.minimum.reduceat(P, starts, axis=0)
    q = P - mn[lid]
    ext = np.maximum.reduceat(q, starts, axis=0).max(axis=1)
    nxt = _next_index(lens)
    cr = q[:, 0] * q[nxt, 1] - q[nxt, 0] * q[:, 1]
    a2 = np.add.reduceat(cr, starts)
    big = np.flatnonzero(ext >= (1 << 31))
    if len(big):
        a2 = a2.astype(object)
        for i in big.tolist():
            a2[i] = loop_area2(P[starts[i]:starts[i] + lens[i]])
    return a2


def _assemble_flat(P: np.ndarray, lens: np.ndarray, gkey: np.ndarray):
    """assemble_indices for loops laid end to end, per group, all groups at once.

    P (n,2) int64 corners of simple loops (region on the left), lens (L,), gkey (L,): group key;
    groups are taken in ascending key, loops of a group in their order. Returns (outer (m,) loop
    index per polygon, loops (k,) of the polygons in order, outer first then holes, count (m,)).
    """
    a2 = _loops_area2(P, lens)
    order = np.argsort(gkey, kind="stable")
    pos_a = a2[order] > 0
    neg_a = a2[order] < 0
    outers = order[pos_a]
    holes = order[neg_a]
    if len(holes) == 0:
        return outers, outers, np.ones(len(outers), np.int64)
    starts = np.cumsum(lens) - lens
    olo = np.minimum.reduceat(P, starts, axis=0)[outers] if len(outers) else np.zeros((0, 2), np.int64)
    ohi = np.maximum.reduceat(P, starts, axis=0)[outers] if len(outers) else np.zeros((0, 2), np.int64)
    og = gkey[outers]
    oa = a2[outers]
    best_of = np.empty(len(holes), np.int64)
    for i, hk in enumerate(holes.tolist()):
        s = int(starts[hk])
        px2, py2 = int(P[s, 0] + P[s + 1, 0]), int(P[s, 1] + P[s + 1, 1])  # an edge midpoint, doubled
        r0 = int(np.searchsorted(og, gkey[hk], side="left"))
        r1 = int(np.searchsorted(og, gkey[hk], side="right"))
        lo_, hi_ = olo[r0:r1], ohi[r0:r1]
        cand = r0 + np.flatnonzero((2 * lo_[:, 0] <= px2) & (px2 <= 2 * hi_[:, 0])
                                   & (2 * lo_[:, 1] <= py2) & (py2 <= 2 * hi_[:, 1]))
        best, best_area = -1, None
        for j in cand.tolist():
            k = int(outers[j])
            if (best_area is None or oa[j] < best_area) and _contains_doubled(
                    P[starts[k]:starts[k] + lens[k]], px2, py2) != 0:
                best, best_area = j, oa[j]
        if best < 0:
            raise WalkError("a hole loop lies in no outer loop")
        best_of[i] = best
    # interleave: each outer, then its holes in their order
    key_pos = np.concatenate([np.arange(len(outers)), best_of])
    key_kind = np.concatenate([np.zeros(len(outers), np.int64), np.ones(len(holes), np.int64)])
    key_seq = np.concatenate([np.zeros(len(outers), np.int64), np.arange(len(holes))])
    o = np.lexsort((key_seq, key_kind, key_pos))
    loops = np.concatenate([outers, holes])[o]
    count = 1 + np.bincount(best_of, minlength=len(outers))
    return outers, loops, count


def _wall_intervals(cyc, iv_start, iv_a, iv_b, ne):
    """Per half-edge h, the maximal z-intervals where the face on its left is solid and the face
    on its right is not. Returns (half-edge, z0, z1) sorted by (h, z0)."""
    z = np.zeros(0, np.int64)
    h_all = np.arange(2 * ne)
    ca, cb = cyc, cyc[h_all ^ 1]
    ha, pa = _expand(iv_start[ca], iv_start[ca + 1])
    hb, pb = _expand(iv_start[cb], iv_start[cb + 1])
    if len(ha) == 0:
        return z, z, z
    nz = int(max(iv_b.max(), 0)) + 2
    ev_h = np.concatenate([ha, ha, hb, hb])
    ev_z = np.concatenate([iv_a[pa], iv_b[pa], iv_a[pb], iv_b[pb]])
    na, nb = len(ha), len(hb)
    dA = np.concatenate([np.ones(na, np.int64), -np.ones(na, np.int64), np.zeros(2 * nb, np.int64)])
    dB = np.concatenate([np.zeros(2 * na, np.int64), np.ones(nb, np.int64), -np.ones(nb, np.int64)])
    key = ev_h * nz + ev_z
    o = np.argsort(key, kind="stable")
    key = key[o]
    brk = np.flatnonzero(np.diff(key)) + 1
    st = np.concatenate([[0], brk])
    uk = key[st]
    SA = np.cumsum(np.add.reduceat(dA[o], st))
    SB = np.cumsum(np.add.reduceat(dB[o], st))
    wall = (SA > 0) & (SB == 0)
    wall[-1] = False
    prev = np.concatenate([[False], wall[:-1]])
    nxt = np.concatenate([wall[1:], [False]])
    s = np.flatnonzero(wall & ~prev)
    e = np.flatnonzero(wall & ~nxt) + 1
    hh = uk[s] // nz
    return hh, uk[s] - hh * nz, uk[e] - hh * nz


def _merge_walls(arr, wall_h, z0, z1):
    """Merge the wall rectangles of each plane (line and facing) by a 2D walk in (p, z).

    wall_h: (k,) half-edges, z0, z1: (k,) level ranks. A plane with a single rectangle is that
    rectangle; the others are merged all at once, each plane in its own tile of one (p, z) plane.
    Returns (corners (n,3) int64, loop lengths, loop -> face, normals (f,3) int64): faces' loops
    CCW seen from outside, outer loop first.
    """
    z = np.zeros(0, np.int64)
    if len(wall_h) == 0:
        return np.zeros((0, 3), np.int64), z, z, np.zeros((0, 3), np.int64)
    origin, target = arr.origin(), arr.target()
    P = arr.points
    o, t = origin[wall_h], target[wall_h]
    d = P[t] - P[o]
    g = np.gcd(np.abs(d[:, 0]), np.abs(d[:, 1]))
    dr = d // g[:, None]
    c = dr[:, 0] * P[o, 1] - dr[:, 1] * P[o, 0]
    keys, gi = unique_rows(np.column_stack([dr, c]))
    G = len(keys)
    count = np.bincount(gi, minlength=G)
    # planes with one rectangle: (o, z0), (t, z0), (t, z1), (o, z1) faces right of o -> t: outward
    single = np.flatnonzero(count[gi] == 1)
    A, B = P[o[single]], P[t[single]]
    za, zb = z0[single], z1[single]
    ks = len(single)
    fv_s = np.empty((ks, 4, 3), np.int64)
    fv_s[:, 0, :2], fv_s[:, 0, 2] = A, za
    fv_s[:, 1, :2], fv_s[:, 1, 2] = B, za
    fv_s[:, 2, :2], fv_s[:, 2, 2] = B, zb
    fv_s[:, 3, :2], fv_s[:, 3, 2] = A, zb
    n_s = np.column_stack([dr[single, 1], -dr[single, 0], np.zeros(ks, np.int64)])
    multi = np.flatnonzero(count[gi] > 1)
    if len(multi) == 0:
        return fv_s.reshape(-1, 3), np.full(ks, 4, np.int64), np.arange(ks), n_s
    groups, gl = np.unique(gi[multi], return_inverse=True)
    gl = gl.reshape(-1)
    keys_m = keys[groups]
    o, t, z0, z1 = o[multi], t[multi], z0[multi], z1[multi]
    Gm = len(groups)
    axis_g = np.where(np.abs(keys_m[:, 0]) >= np.abs(keys_m[:, 1]), 0, 1)
    ax = axis_g[gl]
    po, pt = P[o, ax], P[t, ax]
    plo, phi = np.minimum(po, pt), np.maximum(po, pt)
    pmin = np.full(Gm, np.iinfo(np.int64).max)
    np.minimum.at(pmin, gl, plo)
    pmax = np.full(Gm, np.iinfo(np.int64).min)
    np.maximum.at(pmax, gl, phi)
    # level ranks are scaled so that rectangles are not needle-thin for the grid index
    zs = int(max(1, np.median(phi - plo) // max(1, int(np.median(z1 - z0)))))
    W = int((pmax - pmin).max()) + 3
    H = (int(z1.max()) + 3) * zs
    ncols = int(np.ceil(np.sqrt(Gm)))
    col, row = np.arange(Gm) % ncols, np.arange(Gm) // ncols
    X0 = col[gl] * W + (plo - pmin[gl]) + 1
    X1 = col[gl] * W + (phi - pmin[gl]) + 1
    Z0 = row[gl] * H + z0 * zs + zs
    Z1 = row[gl] * H + z1 * zs + zs
    a = np.concatenate([np.column_stack([X0, Z0]), np.column_stack([X1, Z0]),
                        np.column_stack([X1, Z1]), np.column_stack([X0, Z1])])
    b = np.concatenate([np.column_stack([X1, Z0]), np.column_stack([X1, Z1]),
                        np.column_stack([X0, Z1]), np.column_stack([X0, Z0])])
    m = len(a)
    arr2 = build_arrangement(Segments(a, b, np.zeros(m, np.int64), np.ones(m, np.int64)))
    inside = arr2.covered()
    h2 = np.arange(2 * arr2.n_pieces)
    hs = np.flatnonzero(inside[arr2.cycle] & ~inside[arr2.cycle[h2 ^ 1]])
    _, lst, lhs = boundary_loops_flat(arr2, hs, np.zeros(len(hs), np.int64))
    o2 = arr2.origin()
    Q, qlen, _ = _split_pinched_flat(arr2.points[o2[lhs]], np.diff(lst), o2[lhs], len(arr2.points))
    outer, f_loops, f_n = _assemble_flat(Q, qlen, np.zeros(len(qlen), np.int64))
    # (group, p) -> (x, y) from the wall ends
    key_xy = np.concatenate([gl * W + (po - pmin[gl]), gl * W + (pt - pmin[gl])])
    xy = np.concatenate([P[o], P[t]])
    uk, ui = np.unique(key_xy, return_index=True)
    uxy = xy[ui]
    qstart = np.cumsum(qlen) - qlen
    first = Q[qstart[outer]]
    cg = (first[:, 0] - 1) // W
    rg = (first[:, 1] - zs) // H
    grp = rg * ncols + cg
    keep = ((axis_g[grp] == 0) & (keys_m[grp, 0] > 0)) | ((axis_g[grp] == 1) & (keys_m[grp, 1] > 0))
    nfm = len(outer)
    loop_face_m = np.repeat(np.arange(nfm), f_n)
    idx, llen = _gather(qlen, f_loops, ~keep[loop_face_m])
    cf = np.repeat(loop_face_m, llen)
    lp = Q[idx]
    p = lp[:, 0] - 1 - cg[cf] * W  # p - pmin
    zq = lp[:, 1] - zs - rg[cf] * H
    if np.any(zq % zs):
        raise WalkError("a merged wall corner is off its levels (internal error)")
    kq = grp[cf] * W + p
    q = np.searchsorted(uk, kq)
    if np.any(q >= len(uk)) or np.any(uk[np.minimum(q, len(uk) - 1)] != kq):
        raise WalkError("a merged wall corner has no ground point (internal error)")
    fv_m = np.column_stack([uxy[q], zq // zs])
    n_m = np.column_stack([keys_m[grp, 1], -keys_m[grp, 0], np.zeros(nfm, np.int64)])
    return (np.concatenate([fv_s.reshape(-1, 3), fv_m]), np.concatenate([np.full(ks, 4, np.int64), llen]),
            np.concatenate([np.arange(ks), loop_face_m + ks]), np.concatenate([n_s, n_m]))


def _insert_vertical(fv: np.ndarray, lens: np.ndarray):
    """Insert into every vertical edge the corners of other faces lying on it (closes T-junctions).

    fv: (n,3) int64 corners of loops laid end to end with lengths lens. Returns (fv, lens, vv) with
    vv = unique_rows(fv) of the result when it was cheap to keep (points packed into one key), else None.
    """
    nxt = _next_index(lens)
    z, zn = fv[:, 2], fv[nxt, 2]
    lo, hi = np.minimum(z, zn), np.maximum(z, zn)
    lo3 = fv.min(axis=0)
    span = fv.max(axis=0) - lo3 + 1
    if float(np.prod(span.astype(float))) < 2.0 ** 62:
        # one key per point, lexicographic (x, y, z): the unique keys are unique_rows(fv)
        s1, s2 = int(span[1]), int(span[2])
        q = fv - lo3
        key = (q[:, 0] * s1 + q[:, 1]) * s2 + q[:, 2]
        keys, vid = np.unique(key, return_inverse=True)
        vid = vid.reshape(-1)
        xyk = key - q[:, 2]
        zoff = int(lo3[2])
    else:
        _, xyi = unique_rows(fv[:, :2])
        ZB = int(fv[:, 2].max()) + 2
        keys, vid = np.unique(xyi * ZB + fv[:, 2]), None
        xyk = xyi * ZB
        zoff = 0
    vi = np.flatnonzero((xyk == xyk[nxt]) & (z != zn))  # vertical edges
    k0 = np.zeros(len(fv), np.int64)
    k1 = np.zeros(len(fv), np.int64)
    k0[vi] = np.searchsorted(keys, xyk[vi] + (lo[vi] - zoff), side="right")
    k1[vi] = np.searchsorted(keys, xyk[vi] + (hi[vi] - zoff), side="left")
    cnt = k1 - k0

    def table(vid_):
        if vid_ is None:
            return None
        V = np.empty((len(keys), 3), np.int64)
        V[:, 2] = keys % s2
        rest = keys // s2
        V[:, 1] = rest % s1
        V[:, 0] = rest // s1
        return V + lo3, vid_

    if not cnt.any():
        return fv, lens, table(vid)
    tot = 1 + cnt
    own = np.repeat(np.arange(len(fv)), tot)
    j = np.arange(int(tot.sum())) - np.repeat(np.cumsum(tot) - tot, tot)
    out = fv[own]
    ins = j > 0
    oi, ji = own[ins], j[ins] - 1
    kk = np.where(z[oi] > zn[oi], k1[oi] - 1 - ji, k0[oi] + ji)
    out[ins, 2] = keys[kk] - xyk[oi] + zoff
    lid = np.repeat(np.arange(len(lens)), lens)
    new_lens = lens + np.bincount(lid, cnt, minlength=len(lens)).astype(np.int64)
    if vid is None:
        return out, new_lens, None
    vid_new = vid[own]
    vid_new[ins] = kk
    return out, new_lens, table(vid_new)


def _drop_straight(fv: np.ndarray, lens: np.ndarray, vv=None):
    """Remove vertices with exactly two neighbours in line with them (the surface goes straight on).

    vv: unique_rows(fv) when known. Returns (fv, lens, (V, vid)): the corners left and unique_rows of them."""
    V, vid = vv if vv is not None else unique_rows(fv)
    nxt = vid[_next_index(lens)]
    nV = len(V)
    ek = np.unique(np.minimum(vid, nxt) * nV + np.maximum(vid, nxt))
    e0, e1 = ek // nV, ek % nV
    deg = np.bincount(e0, minlength=nV) + np.bincount(e1, minlength=nV)
    cand = np.flatnonzero(deg == 2)
    removable = np.zeros(len(V), bool)
    if len(cand):
        # the two neighbours of a degree-2 vertex: the smaller and the larger one
        n1 = np.full(nV, nV, np.int64)
        np.minimum.at(n1, e0, e1)
        np.minimum.at(n1, e1, e0)
        n2 = np.full(nV, -1, np.int64)
        np.maximum.at(n2, e0, e1)
        np.maximum.at(n2, e1, e0)
        n1, n2 = n1[cand], n2[cand]
        u = V[cand] - V[n1]
        w = V[n2] - V[cand]
        cr = np.cross(u, w)
        straight = ~cr.any(axis=1) & (np.einsum("ij,ij->i", u, w) > 0)
        removable[cand[straight]] = True
    if not removable.any():
        return fv, lens, (V, vid)
    keep = ~removable[vid]
    lid = np.repeat(np.arange(len(lens)), lens)
    nl = np.bincount(lid, keep, minlength=len(lens)).astype(np.int64)
    if np.any(nl < 3):
        raise WalkError("a face collapsed while removing straight vertices (internal error)")
    # the vertices left keep their (lexicographic) order: unique_rows of the new corners
    rank = np.cumsum(~removable) - 1
    return fv[keep], nl, (V[~removable], rank[vid[keep]])


def _icross(a, b):
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _idot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _pair_around_edge(uses, d, normals_of):
    """Pair the face uses of one edge: each with its neighbour across the solid (smallest dihedral).

    uses: list of (use id, direction sign +1 along d / -1, face id). Returns list of (use, use).
    """
    import functools

    ws = []
    for u, sgn, f in uses:
        n = normals_of[f]
        t = (sgn * d[0], sgn * d[1], sgn * d[2])
        ws.append(_icross(n, t))  # into the face, perpendicular to the edge
    r = ws[0]

    def half(w):
        s = _idot(_icross(r, w), d)
        return 0 if (s > 0 or (s == 0 and _idot(r, w) > 0)) else 1

    def cmp(i, j):
        hi_, hj = half(ws[i]), half(ws[j])
        if hi_ != hj:
            return -1 if hi_ < hj else 1
        s = _idot(_icross(ws[i], ws[j]), d)
        return -1 if s > 0 else (1 if s < 0 else 0)

    order = sorted(range(len(uses)), key=functools.cmp_to_key(cmp))
    inside = [_idot(_icross(d, ws[i]), normals_of[uses[i][2]]) < 0 for i in order]
    if inside.count(True) * 2 != len(order):
        raise WalkError("faces around a non-manifold edge do not alternate (internal error)")
    s0 = inside.index(True)
    pairs = []
    k = len(order)
    for j in range(0, k, 2):
        a_, b_ = order[(s0 + j) % k], order[(s0 + j + 1) % k]
        if not inside[(s0 + j) % k] or uses[a_][1] == uses[b_][1]:
            raise WalkError("faces around a non-manifold edge do not alternate (internal error)")
        pairs.append((uses[a_][0], uses[b_][0]))
    return pairs


@dataclass
class _Shells:
    """Faces split into shells, each shell with its own vertices (see :func:`_shells`).

    Faces, loops and corners in shell-major order (within a shell: the input order).
    V (nv,3) int64: the shells' vertices one after the other, shell s owning V[v_start[s]:v_start[s+1]].
    face_order (nf,): input face ids; face_start (n_shells+1,) into it; face_loop_start (nf+1,):
    each face's loops. loop_len, loop_start (into loc), loop_face (input face id), loop_shell.
    loc (n,): each corner's vertex index within its shell; loc_global = loc + its shell's v_start.
    shell_of (nf,): per input face. places: non-manifold places (grid).
    """

    V: np.ndarray
    v_start: np.ndarray
    face_order: np.ndarray
    face_start: np.ndarray
    face_loop_start: np.ndarray
    loop_len: np.ndarray
    loop_start: np.ndarray
    loop_face: np.ndarray
    loop_shell: np.ndarray
    loc: np.ndarray
    loc_global: np.ndarray
    shell_of: np.ndarray
    places: list

    @property
    def n_shells(self) -> int:
        return len(self.v_start) - 1

    def shell_faces(self, s: int) -> list:
        """Faces of shell s as lists of local index loops."""
        out = []
        ls, fls = self.loop_start, self.face_loop_start
        for f in range(int(self.face_start[s]), int(self.face_start[s + 1])):
            out.append([self.loc[ls[k]:ls[k + 1]] for k in range(int(fls[f]), int(fls[f + 1]))])
        return out


def _shells(fv: np.ndarray, loop_len: np.ndarray, loop_face: np.ndarray, nf: int, normals: np.ndarray,
            vv=None) -> _Shells:
    """Split the faces into shells and give every shell its own vertices.

    fv (n,3) int64: corners of the loops laid end to end, loop_len (L,), loop_face (L,)
    non-decreasing, normals (nf,3) int64; vv: unique_rows(fv) when known.
    """
    loop_len = np.asarray(loop_len, np.int64)
    V, vid = vv if vv is not None else unique_rows(fv)
    nco = len(vid)
    lstart = np.cumsum(loop_len) - loop_len
    loop_of = np.repeat(np.arange(len(loop_len)), loop_len)
    local = np.arange(nco) - lstart[loop_of]
    nxt_corner = lstart[loop_of] + (local + 1) % loop_len[loop_of]
    face_of = np.asarray(loop_face, np.int64)[loop_of]
    a, b = vid, vid[nxt_corner]  # use u = corner u -> next corner
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    ekey = lo * len(V) + hi
    order = np.argsort(ekey, kind="stable")
    ek = ekey[order]
    brk = np.flatnonzero(np.diff(ek)) + 1
    starts = np.concatenate([[0], brk])
    ends = np.concatenate([brk, [len(ek)]])
    cnt = ends - starts
    partner = np.full(nco, -1, np.int64)
    two = cnt == 2
    u1, u2 = order[starts[two]], order[starts[two] + 1]
    if np.any(a[u1] == a[u2]):
        raise WalkError("two faces run along an edge the same way (internal error)")
    partner[u1], partner[u2] = u2, u1
    places = []
    for s, e_ in zip(starts[~two].tolist(), ends[~two].tolist()):
        us = order[s:e_].tolist()
        if len(us) % 2:
            raise WalkError("an edge of the boundary is used by an odd number of faces (internal error)")
        ua, ub = int(lo[us[0]]), int(hi[us[0]])
        d = tuple(int(x) for x in (V[ub] - V[ua]))
        uses = [(u, 1 if a[u] == ua else -1, int(face_of[u])) for u in us]
        normals_of = {f: tuple(int(x) for x in normals[f]) for _, _, f in uses}
        for p, q in _pair_around_edge(uses, d, normals_of):
            partner[p], partner[q] = q, p
        places.append(("edge", V[ua].tolist(), V[ub].tolist()))
    _, shell_of = components(nf, face_of, face_of[partner])
    # corners: the start of use u is the end of its partner
    # (corner k and the corner after its partner's are one point: the corners around a vertex are
    # the cycles of that permutation)
    sigma = nxt_corner[partner]
    if np.all(partner >= 0) and np.all(np.bincount(sigma, minlength=nco) == 1):
        n_cc, corner_comp = perm_cycles(sigma)
    else:
        rows = np.concatenate([np.arange(nco), nxt_corner])
        cols = np.concatenate([nxt_corner[partner], partner])
        n_cc, corner_comp = components(nco, rows, cols)
    # non-manifold vertices: one point, several corner groups in one shell or across shells
    comp_vertex = np.empty(n_cc, np.int64)
    comp_vertex[corner_comp] = vid  # the corners of a group are one point
    multi = np.flatnonzero(np.bincount(comp_vertex, minlength=len(V)) > 1)
    if len(multi):
        on_edge = set()
        for pl in places:
            on_edge.add(tuple(pl[1]))
            on_edge.add(tuple(pl[2]))
        for v in multi.tolist():
            if tuple(V[v].tolist()) not in on_edge:
                places.append(("vertex", V[v].tolist()))
    n_sh = int(shell_of.max()) + 1
    # shell-major order of faces, loops and corners
    face_order = np.argsort(shell_of, kind="stable")
    face_start = np.searchsorted(shell_of[face_order], np.arange(n_sh + 1))
    fl0 = np.searchsorted(loop_face, np.arange(nf), side="left")
    fl1 = np.searchsorted(loop_face, np.arange(nf), side="right")
    _, loop_order = _expand(fl0[face_order], fl1[face_order])
    face_loop_start = np.concatenate([[0], np.cumsum((fl1 - fl0)[face_order])])
    ll = loop_len[loop_order]
    _, corder = _expand(lstart[loop_order], lstart[loop_order] + ll)
    # each shell's vertices: corner groups numbered by first use in the shell's corner order
    comp_o = corner_comp[corder]
    firstpos = np.full(n_cc, nco, np.int64)
    np.minimum.at(firstpos, comp_o, np.arange(nco))
    at = np.full(nco, -1, np.int64)
    at[firstpos] = np.arange(n_cc)
    by_first = at[at >= 0]  # groups by first use
    newidx = np.empty(n_cc, np.int64)
    newidx[by_first] = np.arange(n_cc)
    first_corner = corder[firstpos[by_first]]
    Vs = V[vid[first_corner]]
    v_start = np.searchsorted(shell_of[face_of[first_corner]], np.arange(n_sh + 1))
    loc_global = newidx[comp_o]
    corner_shell = shell_of[face_of[corder]]
    loc = loc_global - v_start[corner_shell]
    loop_start = np.concatenate([[0], np.cumsum(ll)])
    lf = np.asarray(loop_face, np.int64)[loop_order]
    return _Shells(Vs, v_start, face_order, face_start, face_loop_start, ll, loop_start, lf, shell_of[lf],
                   loc, loc_global, shell_of, places)


def _self_touching_shells(sh: _Shells) -> np.ndarray:
    """Shells with an edge used by more than two of their faces (ascending)."""
    a = sh.loc_global
    if len(a) == 0:
        return np.zeros(0, np.int64)
    b = a[_next_index(sh.loop_len)]
    n = len(sh.V)
    ek = np.minimum(a, b) * n + np.maximum(a, b)
    o = np.argsort(ek, kind="stable")
    eks = ek[o]
    if len(eks) < 3:
        return np.zeros(0, np.int64)
    hit = np.flatnonzero(eks[2:] == eks[:-2])
    if len(hit) == 0:
        return np.zeros(0, np.int64)
    corner_loop = np.repeat(np.arange(len(sh.loop_len)), sh.loop_len)
    return np.unique(sh.loop_shell[corner_loop[o[hit]]])


def _measures_flat(Vm: np.ndarray, sh: _Shells, skip: np.ndarray):
    """(closed, signed volumes (n_shells,), areas (n_shells,)) as _shells_measures computes them,
    for every shell but those in ``skip`` (their entries are left 0)."""
    n_sh = sh.n_shells
    vols = np.zeros(n_sh)
    areas = np.zeros(n_sh)
    skipm = np.zeros(n_sh, bool)
    skipm[skip] = True
    lsel = np.flatnonzero(~skipm[sh.loop_shell])
    if len(lsel) == 0:
        return True, vols, areas
    if len(skip):
        idx, lens = _gather(sh.loop_len, lsel, np.zeros(len(lsel), bool))
        a = sh.loc_global[idx]
        lf = sh.loop_face[lsel]
    else:
        a, lens, lf = sh.loc_global, sh.loop_len, sh.loop_face
    # faces numbered in order of appearance (loops of a face are contiguous)
    newf = np.concatenate([[True], lf[1:] != lf[:-1]])
    loop_face = np.cumsum(newf) - 1
    face_sh = sh.shell_of[lf[newf]]
    nfaces = int(newf.sum())
    V = Vm
    b = a[_next_index(lens)]
    starts = np.cumsum(lens) - lens
    lid = np.repeat(np.arange(len(lens)), lens)
    n = len(V)
    ks = np.sort(a * n + b)
    closed = not bool(np.any(ks[1:] == ks[:-1])) and bool(np.all(_member(b * n + a, ks)))
    cr = _cross_rows(V[a], V[b])
    p0 = V[a[starts]][lid]
    # bincount adds in index order, as np.add.at does: the same floating-point sums, faster
    vols += np.bincount(face_sh[loop_face[lid]], np.einsum("ij,ij->i", p0, cr) / 6.0, minlength=n_sh)
    nfv = np.empty((nfaces, 3))
    fl = loop_face[lid]
    for c in range(3):
        nfv[:, c] = np.bincount(fl, cr[:, c], minlength=nfaces)
    areas += np.bincount(face_sh, 0.5 * np.linalg.norm(nfv, axis=1), minlength=n_sh)
    return closed, vols, areas
