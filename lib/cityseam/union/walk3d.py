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
"""
from __future__ import annotations

from dataclasses import dataclass, field
from math import gcd

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from ..geometry import is_consistently_oriented, is_watertight, signed_volume, triangulate_faces
from ..model import Footprint, Polyhedron
from ..tolerances import Tolerances
from .walk2d import (Segments, WalkError, assemble_indices, boundary_loops, build_arrangement, from_grid,
                     loop_area2, split_pinched, to_grid, unique_rows)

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


def triangulate_checked(vertices: np.ndarray, faces) -> np.ndarray:
    """(m,3) int64 outward triangles of planar faces with holes, conforming to every face vertex.

    Uses cityseam.geometry.triangulate_faces (earcut) and checks each face: earcut drops a vertex
    that falls in line with a hole bridge (a hole edge collinear with an outer edge, common on
    city roofs), leaving a T-junction. Such a face is triangulated again with its vertices moved
    by a tiny deterministic jitter (1e-7 of its size) so that nothing is exactly collinear; the
    triangles then use every vertex. Raises WalkError if a face still fails.
    """
    import mapbox_earcut as earcut

    from ..geometry import _plane_basis, face_normal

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
                out.append(np.array([[q[0], q[1], q[2]], [q[0], q[2], q[3]]], np.int64))
                continue
        tri = triangulate_faces(vertices, [face])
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


def grid_prisms(footprints: list[Footprint], tol: Tolerances) -> list[GridPrism]:
    """Footprints to grid prisms (rings snapped, repeated closing vertex dropped)."""
    out = []
    for fp in footprints:
        rings = []
        for r in [fp.shell, *fp.holes]:
            g = to_grid(np.asarray(r, float)[:, :2], tol)
            if len(g) > 1 and np.array_equal(g[0], g[-1]):
                g = g[:-1]
            rings.append(g)
        out.append(GridPrism(rings, float(fp.base), float(fp.top)))
    return out


def _merge_intervals(ivs):
    ivs = sorted(ivs)
    out = []
    for a, b in ivs:
        if out and a <= out[-1][1]:
            if b > out[-1][1]:
                out[-1][1] = b
        else:
            out.append([a, b])
    return [(a, b) for a, b in out]


def _minus(A, B):
    """Interval set difference A \\ B (sorted disjoint closed intervals; measure-zero parts dropped)."""
    out = []
    for a, b in A:
        cur = a
        for c, d in B:
            if d <= cur or c >= b:
                continue
            if c > cur:
                out.append((cur, c))
            cur = max(cur, d)
            if cur >= b:
                break
        if cur < b:
            out.append((cur, b))
    return out


def unite_prisms(prisms: list[GridPrism], tol: Tolerances, non_manifold: str = "separate",
                 check: bool = True) -> PrismUnion:
    """Boundary of the union of grid prisms (see the module docstring). Raises WalkError."""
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
    nc = arr.n_cycles
    # z-interval set of every face (cycle) of the arrangement, from the prisms over it
    cyc_labels = [arr.cycle_label_dict(c) for c in range(arr.n_cycles)]
    iv = [_merge_intervals([(int(base[k]), int(top[k])) for k in w]) if w else [] for w in cyc_labels]
    origin, target = arr.origin(), arr.target()
    pts = arr.points
    cyc_l = arr.cycle.tolist()
    # exact volume: sum over cycles of (twice the signed area) x (solid height)
    cr = (pts[origin, 0].astype(object) * pts[target, 1].astype(object)
          - pts[target, 0].astype(object) * pts[origin, 1].astype(object))
    area2 = [0] * nc
    for c, v in zip(cyc_l, cr.tolist()):
        area2[c] += v
    vol2 = sum(area2[c] * sum(float(zl[b] - zl[a]) for a, b in iv[c]) for c in range(nc) if iv[c])
    # ---- roofs (kind 0) and floors (kind 1): per level, the boundary of the faces ending there
    levels: dict = {}
    hsel, gsel = [], []
    tops = [set(b for _, b in ivc) for ivc in iv]
    bots = [set(a for a, _ in ivc) for ivc in iv]
    for h in range(2 * arr.n_pieces):
        c, ct = cyc_l[h], cyc_l[h ^ 1]
        for kind, sets in ((0, tops), (1, bots)):
            for z in sorted(sets[c] - sets[ct]):
                g = levels.get((z, kind))
                if g is None:
                    g = levels[(z, kind)] = len(levels)
                hsel.append(h)
                gsel.append(g)
    loops = boundary_loops(arr, np.asarray(hsel, np.int64), np.asarray(gsel, np.int64))
    level_of = {g: zk for zk, g in levels.items()}
    by_group: dict = {}
    for g, hs in loops:
        z, kind = level_of[g]
        labs = set()
        for h in hs.tolist():
            for k in cyc_labels[cyc_l[h]]:
                if (top[k] == z) if kind == 0 else (base[k] == z):
                    labs.add(k)
        for q in split_pinched(pts[origin[hs]]):
            by_group.setdefault(g, []).append((q, labs))
    faces: list[list[np.ndarray]] = []  # each: list of (n,3) int64 loops, outer first, CCW from outside
    normals: list[tuple] = []
    face_labels: list[set] = []
    bottom0: set = set()
    for g in sorted(by_group, key=lambda g: level_of[g]):
        z, kind = level_of[g]
        lps = [lp for lp, _ in by_group[g]]
        for o, hs in assemble_indices(lps):
            loops3 = []
            for k in [o, *hs]:
                l3 = np.column_stack([lps[k], np.full(len(lps[k]), z, np.int64)])
                loops3.append(l3 if kind == 0 else l3[::-1].copy())
            if kind == 1 and z == ground:
                bottom0.add(len(faces))
            faces.append(loops3)
            normals.append((0, 0, 1) if kind == 0 else (0, 0, -1))
            face_labels.append(by_group[g][o][1])
    # ---- walls: per half-edge, the heights where the face on its left is solid and the right one not
    wall_h, wall_z0, wall_z1 = [], [], []
    for e in range(arr.n_pieces):
        L, R = iv[cyc_l[2 * e]], iv[cyc_l[2 * e + 1]]
        if L == R:
            continue
        for h, A, B in ((2 * e, L, R), (2 * e + 1, R, L)):
            for z0, z1 in _minus(A, B):
                wall_h.append(h)
                wall_z0.append(z0)
                wall_z1.append(z1)
    wall_faces, wall_normals = _merge_walls(arr, np.asarray(wall_h, np.int64), np.asarray(wall_z0, np.int64),
                                            np.asarray(wall_z1, np.int64))
    faces += wall_faces
    normals += wall_normals
    face_labels += [set() for _ in wall_faces]
    # ---- conformity: corners lying on vertical edges inserted; straight-on vertices dropped
    faces = _insert_vertical(faces)
    faces = _drop_straight(faces)
    # ---- shells: walk facet to facet, smallest dihedral angle through the solid at shared edges
    shells, places = _shells(faces, normals)
    polyhedra, shell_labels, shell_vol, shell_area, shell_out, shell_notes = [], [], [], [], [], []
    voids = []
    volume_voids = 0.0
    def metres(vg):
        vg = np.asarray(vg)
        m = np.empty(vg.shape, np.float64)
        m[..., :2] = from_grid(vg[..., :2], tol)
        m[..., 2] = zl[vg[..., 2].astype(np.int64)]
        return m

    prepared = []
    for verts_g, sfaces, fidx in shells:
        verts_m, sfaces = _split_multi_edges(metres(verts_g), sfaces)
        prepared.append((verts_g, verts_m, sfaces, fidx))
    closed_all, vols, areas = _shells_measures([(vm, sf) for _, vm, sf, _ in prepared])
    if check and not closed_all:
        raise WalkError("a shell is not closed after the walk (internal error)")
    for (verts_g, verts_m, sfaces, fidx), vol, area in zip(prepared, vols.tolist(), areas.tolist()):
        bottom_loops = [verts_m[lp[::-1]] for f, floops in zip(fidx, sfaces) if f in bottom0 for lp in floops]
        if vol < 0:
            voids.append((verts_g.min(axis=0), verts_g.max(axis=0), -vol))
            volume_voids += vol
            continue
        polyhedra.append(WalkPolyhedron(vertices=verts_m, faces=sfaces))
        labs = set()
        for f in fidx:
            labs |= face_labels[f]
        shell_labels.append(sorted(labs))
        shell_vol.append(vol)
        shell_area.append(area)
        shell_out.append(bottom_loops)
        shell_notes.append([])
    boxes = [(p.vertices.min(axis=0), p.vertices.max(axis=0)) for p in polyhedra]

    blo = np.array([b[0] for b in boxes]).reshape(-1, 3)
    bhi = np.array([b[1] for b in boxes]).reshape(-1, 3)

    def owner(pt_m):
        k = np.flatnonzero(np.all(pt_m >= blo - 1e-9, axis=1) & np.all(pt_m <= bhi + 1e-9, axis=1))
        return int(k[0]) if len(k) else None

    for lo, hi, v in voids:
        c = (metres(lo) + metres(hi)) / 2.0
        k = owner(c)
        msg = (f"enclosed void of {v:.3f} m^3 near ({c[0]:.3f}, {c[1]:.3f}, {c[2]:.3f}) m left out "
               "(counted as solid)")
        notes.append(msg)
        if k is not None:
            shell_notes[k].append(msg)
    for place in places:
        xyz = metres(place[1])
        if place[0] == "edge":
            xyz2 = metres(place[2])
            msg = ("non-manifold edge (parts touch along an edge) from ({:.3f}, {:.3f}, {:.3f}) to "
                   "({:.3f}, {:.3f}, {:.3f}) m: kept as separate shells".format(*xyz, *xyz2))
        else:
            msg = ("non-manifold vertex (parts touch at a point) at ({:.3f}, {:.3f}, {:.3f}) m: "
                   "kept as separate shells".format(*xyz))
        notes.append(msg)
        k = owner(xyz)
        if k is not None:
            shell_notes[k].append(msg)
    volume = vol2 / 2.0 * tol.precision ** 2 - volume_voids
    places = [(p[0], *[[int(q[0]), int(q[1]), float(zl[q[2]])] for q in p[1:]]) for p in places]
    bottom_outlines = [lp for so in shell_out for lp in so]
    return PrismUnion(polyhedra, shell_labels, float(volume), float(sum(shell_area)), bottom_outlines, notes,
                      places, shell_vol, shell_area, shell_out, shell_notes, arr.rounded)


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
    cr = np.cross(V[a], V[b])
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


def _merge_walls(arr, wall_h, z0, z1):
    """Merge the wall rectangles of each plane (line and facing) by a 2D walk in (p, z).

    wall_h: (k,) half-edges, z0, z1: (k,) level ranks. A plane with a single rectangle is that
    rectangle; the others are merged all at once, each plane in its own tile of one (p, z) plane.
    Returns (faces, normals): faces as lists of (n,3) int64 loops CCW seen from outside.
    """
    if len(wall_h) == 0:
        return [], []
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
    faces, normals = [], []
    # planes with one rectangle: (o, z0), (t, z0), (t, z1), (o, z1) faces right of o -> t: outward
    single = np.flatnonzero(count[gi] == 1)
    for k in single.tolist():
        a, b = P[o[k]], P[t[k]]
        za, zb = int(z0[k]), int(z1[k])
        faces.append([np.array([[a[0], a[1], za], [b[0], b[1], za], [b[0], b[1], zb], [a[0], a[1], zb]], np.int64)])
        normals.append((int(dr[k, 1]), int(-dr[k, 0]), 0))
    multi = np.flatnonzero(count[gi] > 1)
    if len(multi) == 0:
        return faces, normals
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
    loops = boundary_loops(arr2, hs, np.zeros(len(hs), np.int64))
    o2 = arr2.origin()
    lps = [q for _, hh in loops for q in split_pinched(arr2.points[o2[hh]])]
    # (group, p) -> (x, y) from the wall ends
    key_xy = np.concatenate([gl * W + (po - pmin[gl]), gl * W + (pt - pmin[gl])])
    xy = np.concatenate([P[o], P[t]])
    uk, ui = np.unique(key_xy, return_index=True)
    uxy = xy[ui]
    for oi, his in assemble_indices(lps):
        first = lps[oi][0]
        cg = (int(first[0]) - 1) // W
        rg = (int(first[1]) - zs) // H
        grp = rg * ncols + cg
        keep = (axis_g[grp] == 0 and keys_m[grp, 0] > 0) or (axis_g[grp] == 1 and keys_m[grp, 1] > 0)
        loops3 = []
        for k in [oi, *his]:
            lp = lps[k]
            p = lp[:, 0] - 1 - cg * W  # p - pmin
            zq = lp[:, 1] - zs - rg * H
            if np.any(zq % zs):
                raise WalkError("a merged wall corner is off its levels (internal error)")
            q = np.searchsorted(uk, grp * W + p)
            if np.any(q >= len(uk)) or np.any(uk[np.minimum(q, len(uk) - 1)] != grp * W + p):
                raise WalkError("a merged wall corner has no ground point (internal error)")
            l3 = np.column_stack([uxy[q], zq // zs])
            loops3.append(l3 if keep else l3[::-1].copy())
        faces.append(loops3)
        normals.append((int(keys_m[grp, 1]), int(-keys_m[grp, 0]), 0))
    return faces, normals


def _insert_vertical(faces):
    """Insert into every vertical edge the corners of other faces lying on it (closes T-junctions)."""
    loops = [lp for f in faces for lp in f]
    lens = np.array([len(lp) for lp in loops])
    allv = np.concatenate(loops)
    xyu, xyi = unique_rows(allv[:, :2])
    ZB = int(allv[:, 2].max()) + 2
    keys = np.unique(xyi * ZB + allv[:, 2])
    nxt = _next_index(lens)
    z, zn = allv[:, 2], allv[nxt, 2]
    vert = (xyi == xyi[nxt]) & (z != zn)
    lo, hi = np.minimum(z, zn), np.maximum(z, zn)
    k0 = np.searchsorted(keys, xyi * ZB + lo, side="right")
    k1 = np.searchsorted(keys, xyi * ZB + hi, side="left")
    cnt = np.where(vert, k1 - k0, 0)
    if not cnt.any():
        return faces
    lid = np.repeat(np.arange(len(loops)), lens)
    need = np.zeros(len(loops), bool)
    need[lid[cnt > 0]] = True
    starts = np.cumsum(lens) - lens
    new_loops = list(loops)
    for li in np.flatnonzero(need).tolist():
        s0, n = int(starts[li]), int(lens[li])
        lp = loops[li]
        rows = []
        for i in range(n):
            g = s0 + i
            rows.append(lp[i:i + 1])
            if cnt[g] > 0:
                zs = keys[k0[g]:k1[g]] - xyi[g] * ZB
                if z[g] > zn[g]:
                    zs = zs[::-1]
                ins = np.empty((len(zs), 3), np.int64)
                ins[:, 0], ins[:, 1], ins[:, 2] = lp[i, 0], lp[i, 1], zs
                rows.append(ins)
        new_loops[li] = np.concatenate(rows)
    out, k = [], 0
    for f in faces:
        out.append(new_loops[k:k + len(f)])
        k += len(f)
    return out


def _drop_straight(faces):
    """Remove vertices with exactly two neighbours in line with them (the surface goes straight on)."""
    allv = np.concatenate([lp for f in faces for lp in f])
    V, vid = unique_rows(allv)
    starts, pos = [], 0
    for f in faces:
        for lp in f:
            starts.append((pos, len(lp)))
            pos += len(lp)
    nxt = vid[_next_index(np.array([n for _, n in starts]))]
    e = unique_rows(np.sort(np.column_stack([vid, nxt]), axis=1))[0]
    nb = np.concatenate([e, e[:, ::-1]])
    nb = nb[np.lexsort((nb[:, 1], nb[:, 0]))]
    deg = np.bincount(nb[:, 0], minlength=len(V))
    cand = np.flatnonzero(deg == 2)
    removable = np.zeros(len(V), bool)
    if len(cand):
        first = np.searchsorted(nb[:, 0], cand)
        n1, n2 = nb[first, 1], nb[first + 1, 1]
        u = V[cand] - V[n1]
        w = V[n2] - V[cand]
        cr = np.cross(u, w)
        straight = ~cr.any(axis=1) & (np.einsum("ij,ij->i", u, w) > 0)
        removable[cand[straight]] = True
    if not removable.any():
        return faces
    out, k = [], 0
    for f in faces:
        nf = []
        for lp in f:
            s, n = starts[k]
            k += 1
            keep = ~removable[vid[s:s + n]]
            if keep.sum() < 3:
                raise WalkError("a face collapsed while removing straight vertices (internal error)")
            nf.append(lp[keep])
        out.append(nf)
    return out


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


def _shells(faces, normals):
    """Split the faces into shells and give every shell its own vertices.

    Returns ([(vertices (n,3) int64, faces as index loops, face ids)], non-manifold places).
    """
    loop_face, loop_len = [], []
    for fi, f in enumerate(faces):
        for lp in f:
            loop_face.append(fi)
            loop_len.append(len(lp))
    loop_len = np.asarray(loop_len, np.int64)
    allv = np.concatenate([lp for f in faces for lp in f])
    V, vid = unique_rows(allv)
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
    normals_of = [tuple(int(x) for x in n) for n in normals]
    for s, e_ in zip(starts[~two], ends[~two]):
        us = order[s:e_].tolist()
        if len(us) % 2:
            raise WalkError("an edge of the boundary is used by an odd number of faces (internal error)")
        ua, ub = int(lo[us[0]]), int(hi[us[0]])
        d = tuple(int(x) for x in (V[ub] - V[ua]))
        uses = [(u, 1 if a[u] == ua else -1, int(face_of[u])) for u in us]
        for p, q in _pair_around_edge(uses, d, normals_of):
            partner[p], partner[q] = q, p
        places.append(("edge", V[ua].tolist(), V[ub].tolist()))
    nf = len(faces)
    _, shell_of = connected_components(coo_matrix((np.ones(nco), (face_of, face_of[partner])), shape=(nf, nf)),
                                       directed=False)
    # corners: the start of use u is the end of its partner
    rows = np.concatenate([np.arange(nco), nxt_corner])
    cols = np.concatenate([nxt_corner[partner], partner])
    _, corner_comp = connected_components(coo_matrix((np.ones(2 * nco), (rows, cols)), shape=(nco, nco)),
                                          directed=False)
    # non-manifold vertices: one point, several corner groups in one shell or across shells
    pairs = unique_rows(np.column_stack([vid, corner_comp]))[0]
    multi = np.flatnonzero(np.bincount(pairs[:, 0], minlength=len(V)) > 1)
    on_edge = set()
    for pl in places:
        on_edge.add(tuple(pl[1]))
        on_edge.add(tuple(pl[2]))
    for v in multi.tolist():
        if tuple(V[v].tolist()) not in on_edge:
            places.append(("vertex", V[v].tolist()))
    out = []
    n_sh = int(shell_of.max()) + 1
    loops_by_face: list[list[int]] = [[] for _ in range(nf)]
    for li, fi in enumerate(loop_face):
        loops_by_face[fi].append(li)
    faces_of_shell: list[list[int]] = [[] for _ in range(n_sh)]
    for fi in range(nf):
        faces_of_shell[shell_of[fi]].append(fi)
    for sh in range(n_sh):
        fids = faces_of_shell[sh]
        comp_ids = {}
        sfaces = []
        for fi in fids:
            fl = []
            for li in loops_by_face[fi]:
                cc = corner_comp[lstart[li]:lstart[li] + loop_len[li]].tolist()
                fl.append(np.asarray([comp_ids.setdefault(c, len(comp_ids)) for c in cc], np.int64))
            sfaces.append(fl)
        inv = np.empty(len(comp_ids), np.int64)
        first_corner = {}
        for li_ in (li for fi in fids for li in loops_by_face[fi] for li_ in [li]):
            for k in range(lstart[li_], lstart[li_] + loop_len[li_]):
                first_corner.setdefault(int(corner_comp[k]), k)
        for c, i in comp_ids.items():
            inv[i] = vid[first_corner[c]]
        out.append((V[inv], sfaces, fids))
    return out, places
