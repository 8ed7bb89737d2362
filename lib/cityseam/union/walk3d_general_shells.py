"""The general walk's (:mod:`.walk3d_general`) post-processing: from the faces the walk emitted to
closed, outward 2-manifold shells (:class:`GeneralUnion`).

Duplicate sliver faces are merged or dropped; the faces around every edge are paired through the
solid (smallest dihedral angle), so parts touching only along an edge or at a vertex become
separate shells (each place noted); coplanar faces paired across an edge are merged into one face
with holes; points where the surface goes straight on are removed; each shell gets its own
vertices (one per fan of faces around a point); shells of negative volume (voids) are left out.
Units: metres.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np

from cityseam.core.model import Polyhedron
from cityseam.core.tolerances import Tolerances

from . import UnionFailed
from .walk3d_planes import ANG, TWO_PI, area2, cross3, inside2
from .walk_faces import WalkPolyhedron

if TYPE_CHECKING:
    from .walk3d_general import Walker


@dataclass
class GeneralUnion:
    """The union's boundary (metres).

    polyhedra: closed outward 2-manifold shells. shell_labels: per shell, the input polyhedra with
    a face on it. volume (m^3, enclosed voids counted as solid), area (m^2). bottom_outlines:
    loops (n,3) of downward faces at z = 0, outer counter-clockwise and holes clockwise seen from
    above. places: non-manifold contacts, ("edge", p, q) or ("vertex", p) in metres.
    """

    polyhedra: list[Polyhedron]
    shell_labels: list[list[int]]
    volume: float
    area: float
    bottom_outlines: list[np.ndarray]
    notes: list[str] = field(default_factory=list)
    places: list[tuple] = field(default_factory=list)
    shell_volumes: list[float] = field(default_factory=list)
    shell_areas: list[float] = field(default_factory=list)
    steps: int = 0


class _UF:
    """Union-find over 0..n-1; a union keeps the smaller root."""

    def __init__(self, n):
        self.p = list(range(n))

    def find(self, x):
        p = self.p
        while p[x] != x:
            p[x] = p[p[x]]
            x = p[x]
        return x

    def union(self, a, b):
        a, b = self.find(a), self.find(b)
        if a != b:
            if a < b:
                self.p[b] = a
            else:
                self.p[a] = b


def _pair_uses(faces, normals, X):
    """Pair the directed edge uses of the faces through the solid.

    faces: list of lists of loops (point ids); normals: (nf,3). Returns (uses, partner, places):
    uses a list of (face, loop, position, a, b), partner[i] the use paired with use i, places the
    undirected edges used by more than two faces.
    """
    uses = []
    by_edge: dict = {}
    for fi, face in enumerate(faces):
        for li, lp in enumerate(face):
            n = len(lp)
            for j in range(n):
                a, b = lp[j], lp[(j + 1) % n]
                by_edge.setdefault((min(a, b), max(a, b)), []).append(len(uses))
                uses.append((fi, li, j, a, b))
    partner = [-1] * len(uses)
    places = []
    for (lo, hi), us in by_edge.items():
        if len(us) == 2:
            u1, u2 = us
            if uses[u1][3] == uses[u2][3]:
                raise UnionFailed("two faces of the walk run along an edge the same way (internal error)")
            partner[u1], partner[u2] = u2, u1
            continue
        if len(us) % 2:
            p = X[lo]
            raise UnionFailed(f"an edge of the walk's boundary at ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m is used "
                              f"by {len(us)} faces (not closed)")
        d = X[hi] - X[lo]
        d = d / np.linalg.norm(d)
        ws = []
        for u in us:
            sgn = 1.0 if uses[u][3] == lo else -1.0
            ws.append(cross3(normals[uses[u][0]], sgn * d))
        for i, u in enumerate(us):
            e1, e2 = ws[i], -normals[uses[u][0]]
            best, bj = None, None
            for j, v in enumerate(us):
                if j == i or uses[v][3] == uses[u][3]:
                    continue
                th = math.atan2(float(ws[j] @ e2), float(ws[j] @ e1))
                if th < 0:
                    th += TWO_PI
                if th < ANG:
                    th = TWO_PI
                if best is None or th < best - ANG:
                    best, bj = th, v
            partner[u] = bj
        for u in us:
            if partner[u] is None or partner[partner[u]] != u:
                raise UnionFailed("faces around a non-manifold edge do not pair up (internal error)")
        places.append((lo, hi))
    return uses, partner, places


def _chain_loops(edges, xy):
    """Directed edges (a, b) of one planar face group -> loops, split at pinch vertices.

    xy: id -> (2,) in the face plane; interior on the left of every edge.
    """
    out: dict = {}
    for a, b in edges:
        out.setdefault(a, []).append(b)
    used: set = set()
    loops = []
    for a0, b0 in edges:
        if (a0, b0) in used:
            continue
        lp = [a0]
        used.add((a0, b0))
        prev, cur = a0, b0
        guard = 0
        while cur != a0 or len(lp) == 0:
            lp.append(cur)
            cand = [t for t in out.get(cur, []) if (cur, t) not in used]
            if not cand:
                raise UnionFailed("a merged face does not close (internal error)")
            if len(cand) > 1:
                r = xy[prev] - xy[cur]
                ar = math.atan2(r[1], r[0])

                def cw(t, cur=cur, ar=ar):
                    q = xy[t] - xy[cur]
                    x = (ar - math.atan2(q[1], q[0])) % TWO_PI
                    return x if x > 1e-12 else TWO_PI
                cand.sort(key=cw)
            nxt = cand[0]
            used.add((cur, nxt))
            prev, cur = cur, nxt
            guard += 1
            if guard > len(edges) + 1:
                raise UnionFailed("a merged face loop does not close (internal error)")
        loops.append(lp)
    return loops


def finish(W: Walker, emitted, tol: Tolerances) -> GeneralUnion:
    """Shells from the walked faces (see :mod:`.walk3d_general`'s docstring). Returns a GeneralUnion."""
    eps = W.eps
    X = np.array(W.pts.xyz, np.float64).reshape(-1, 3)
    emitted = _dedupe(W, emitted)
    faces = [[list(c) for c in W.face_cycles(h, fi)] for h, fi in emitted]
    fac = [h for h, _ in emitted]
    normals = W.N[fac] if fac else np.zeros((0, 3))
    if not faces:
        return GeneralUnion([], [], 0.0, 0.0, [], list(W.notes))
    uses, partner, nm_edges = _pair_uses(faces, normals, X)
    merged, mnorm, mfac = _merge_coplanar(W, faces, fac, uses, partner, X)
    # vertices where the surface goes straight on
    merged = _drop_straight(merged, X, eps)
    mnorm = np.array(mnorm).reshape(-1, 3)
    uses, partner, _ = _pair_uses(merged, mnorm, X)
    nm = len(merged)
    sh = _UF(nm)
    for u, p in enumerate(partner):
        sh.union(uses[u][0], uses[p][0])
    corners = _corners(merged, uses, partner)
    by_shell: dict = {}
    for fi in range(nm):
        by_shell.setdefault(sh.find(fi), []).append(fi)
    # non-manifold places
    fans: dict = {}
    fan_shells: dict = {}
    for u, (fi, _li, _j, a, _b) in enumerate(uses):
        fans.setdefault(a, set()).add(corners.find(u))
        fan_shells.setdefault(a, set()).add(sh.find(fi))
    nm_pts = {i for e in nm_edges for i in e}
    places = [("edge", X[a].tolist(), X[b].tolist()) for a, b in sorted(nm_edges)]
    # a point with several fans within one shell (a face's hole touching its outer loop there) is
    # no contact between parts: no note, nothing to bridge
    places += [("vertex", X[v].tolist()) for v in sorted(fans)
               if len(fans[v]) > 1 and v not in nm_pts and len(fan_shells[v]) > 1]
    labels_of_face = [W.facets[fac[mfac[fi]]].poly for fi in range(nm)]
    polyhedra, labels, vols, areas, outlines, voids = _shell_polyhedra(merged, mnorm, uses, corners, by_shell,
                                                                       labels_of_face, X, eps)
    notes = list(W.notes)
    for v in voids:
        notes.append(f"a shell of volume {-v:.6g} m^3 was left out (inside out: internal error or void)")
    for pl in places:
        if pl[0] == "edge":
            notes.append("non-manifold edge (parts touch along an edge) from ({:.3f}, {:.3f}, {:.3f}) to "
                         "({:.3f}, {:.3f}, {:.3f}) m: kept as separate shells".format(*pl[1], *pl[2]))
        else:
            notes.append("non-manifold vertex (parts touch at a point) at ({:.3f}, {:.3f}, {:.3f}) m: "
                         "kept as separate shells".format(*pl[1]))
    return GeneralUnion(polyhedra, labels, float(sum(vols)), float(sum(areas)), outlines, notes, places,
                        vols, areas)


def _merge_coplanar(W: Walker, faces, fac, uses, partner, X):
    """Merge the faces paired across an edge with a coplanar face (same facet, or facets with the
    same plane within eps) into one face per group: the group's edges whose partner lies in another
    group, chained into loops, outer loops with their holes (a group with several outer loops gives
    a face per outer loop). Returns (merged faces (loops of point ids), their normals, per merged
    face its group's first input face)."""
    eps = W.eps
    nf = len(faces)
    groups = _UF(nf)
    for u, p in enumerate(partner):
        fa, fb = uses[u][0], uses[p][0]
        ha, hb = fac[fa], fac[fb]
        if fa != fb and (ha == hb or (float(W.N[ha] @ W.N[hb]) > 1 - 1e-12 and abs(W.C[ha] - W.C[hb]) <= eps)):
            groups.union(fa, fb)
    # merge coplanar groups: keep the edges whose partner lies in another group
    members: dict = {}
    for fi in range(nf):
        members.setdefault(groups.find(fi), []).append(fi)
    merged, mnorm, mfac = [], [], []
    face_uses: dict = {}
    for u, (fi, _li, _j, _a, _b) in enumerate(uses):
        face_uses.setdefault(fi, []).append(u)
    for g in sorted(members):
        fis = members[g]
        h0 = fac[fis[0]]
        if len(fis) == 1:
            merged.append(faces[fis[0]])
        else:
            gid = groups.find(fis[0])
            edges = [(uses[u][3], uses[u][4]) for fi in fis for u in face_uses[fi]
                     if groups.find(uses[partner[u]][0]) != gid]
            f = W.facets[h0]
            ids = {i for e in edges for i in e}
            xy = {i: np.array([X[i] @ f.u, X[i] @ f.v]) for i in ids}
            loops = _chain_loops(edges, xy)
            outs, hls = [], []
            for lp in loops:
                ar = area2(np.array([xy[i] for i in lp]))
                (outs if ar > 0 else hls).append((ar, lp))
            if not outs:
                raise UnionFailed("a merged face has no outer loop (internal error)")
            if len(outs) == 1:
                merged.append([outs[0][1]] + [lp for _, lp in hls])
            else:
                fl = [[lp] for _, lp in outs]
                for _, hl in hls:
                    pt = xy[hl[0]]
                    best = None
                    for k, (ar, lp) in enumerate(outs):
                        q = np.array([xy[i] for i in lp])
                        if (inside2(pt, q, np.roll(q, -1, axis=0), 0.1 * eps) == 1
                                and (best is None or ar < outs[best][0])):
                            best = k
                    fl[best if best is not None else 0].append(hl)
                for x in fl:
                    merged.append(x)
                    mnorm.append(W.N[h0])
                    mfac.append(fis[0])
                continue
        mnorm.append(W.N[h0])
        mfac.append(fis[0])
    return merged, mnorm, mfac


def _corners(merged, uses, partner) -> _UF:
    """The corners around each point: the corner starting use u shares its point with the corner
    after u's partner; returns the union-find over the uses (one group per fan of faces)."""
    lstart: dict = {}
    for u, (fi, li, j, _a, _b) in enumerate(uses):
        if j == 0:
            lstart[(fi, li)] = u
    nxt = [0] * len(uses)
    for u, (fi, li, j, _a, _b) in enumerate(uses):
        s = lstart[(fi, li)]
        n = len(merged[fi][li])
        nxt[u] = s + (j + 1) % n
    corners = _UF(len(uses))
    for u in range(len(uses)):
        corners.union(u, nxt[partner[u]])
    return corners


def _shell_polyhedra(merged, mnorm, uses, corners, by_shell, labels_of_face, X, eps):
    """Per shell (in order of its first face): its own vertices (one per corner group), faces,
    signed volume (m^3) and area (m^2); shells of positive volume become WalkPolyhedra with their
    labels and ground outlines (downward faces at z = 0, loops reversed), the others are voids.
    Returns (polyhedra, labels, volumes, areas, outlines, void volumes)."""
    polyhedra, labels, vols, areas, outlines, voids = [], [], [], [], [], []
    use_at: dict = {(fi, li, j): u for u, (fi, li, j, a, b) in enumerate(uses)}
    for s in sorted(by_shell, key=lambda s: by_shell[s][0]):
        fis = by_shell[s]
        newid: dict = {}
        verts = []
        sfaces = []
        for fi in fis:
            fl = []
            for li, lp in enumerate(merged[fi]):
                q = []
                for j, a in enumerate(lp):
                    c = corners.find(use_at[(fi, li, j)])
                    k = newid.get(c)
                    if k is None:
                        k = newid[c] = len(verts)
                        verts.append(X[a])
                    q.append(k)
                fl.append(np.asarray(q, np.int64))
            sfaces.append(fl)
        V = np.array(verts, np.float64).reshape(-1, 3)
        vol, area = 0.0, 0.0
        for fl in sfaces:
            nv = np.zeros(3)
            for lp in fl:
                p = V[lp]
                cr = np.cross(p, np.roll(p, -1, axis=0))
                vol += float(np.einsum("j,ij->", p[0], cr)) / 6.0
                nv += cr.sum(axis=0)
            area += 0.5 * float(np.linalg.norm(nv))
        if vol <= 0:
            voids.append(-vol)
            continue
        polyhedra.append(WalkPolyhedron(vertices=V, faces=sfaces))
        labels.append(sorted({labels_of_face[fi] for fi in fis}))
        vols.append(vol)
        areas.append(area)
        for fi, fl in zip(fis, sfaces):
            n = mnorm[fi]
            if n[2] < -1 + 1e-12 and np.all(np.abs(V[np.concatenate(fl), 2]) <= eps):
                outlines += [V[lp[::-1]] for lp in fl]
    return polyhedra, labels, vols, areas, outlines, voids


def _cycle_key(cyc) -> tuple:
    j = cyc.index(min(cyc))
    return tuple(cyc[j:] + cyc[:j])


def _dedupe(W: Walker, emitted):
    """Faces of different facets with the same point cycles (nearly coplanar facets crossing
    within eps make such slivers): one kept where they run the same way, both dropped where
    they run opposite ways (back to back, bounding nothing)."""
    seen: dict = {}
    drop: set = set()
    for i, (h, fi) in enumerate(emitted):
        loops = W.face_cycles(h, fi)
        key = tuple(sorted(_cycle_key(c) for c in loops))
        rkey = tuple(sorted(_cycle_key(c[::-1]) for c in loops))
        if key in seen:
            drop.add(i)
        elif rkey in seen:
            drop.add(i)
            drop.add(seen.pop(rkey))
        else:
            seen[key] = i
    if drop:
        W.notes.append(f"{len(drop)} sliver face(s) where nearly coplanar facets cross within "
                       f"{W.eps:g} m were merged or dropped")
    return [e for i, e in enumerate(emitted) if i not in drop]


def _drop_straight(faces, X, eps):
    """Remove points with exactly two neighbours in line with them (the surface goes straight on).

    In line within eps (the distance from the line through the neighbours), as points on a segment
    are cut into it within eps: where nearly coplanar facets (merged as coplanar) meet a third, the
    edge between them bends by less than eps at the point where their common edge crosses it, and
    the two faces on either side would each get a sliver triangle on the same three points (the
    chord of the bend in four triangles). A point is kept where it would leave a loop with fewer
    than three points.
    """
    nb: dict = {}
    for face in faces:
        for lp in face:
            n = len(lp)
            for j in range(n):
                a, b = lp[j], lp[(j + 1) % n]
                nb.setdefault(a, set()).add(b)
                nb.setdefault(b, set()).add(a)
    drop = set()
    for v, s in nb.items():
        if len(s) != 2:
            continue
        p, q = sorted(s)
        u, w = X[v] - X[p], X[q] - X[v]
        L = float(np.linalg.norm(X[q] - X[p]))
        # |u x w| = distance of v from the line pq x L
        if float(u @ w) > 0 and float(np.linalg.norm(cross3(u, w))) <= eps * L:
            drop.add(v)
    changed = bool(drop)
    while changed:
        changed = False
        for face in faces:
            for lp in face:
                if sum(1 for i in lp if i not in drop) < 3:
                    keep = drop.intersection(lp)
                    if keep:
                        drop -= keep
                        changed = True
    if not drop:
        return faces
    return [[[i for i in lp if i not in drop] for lp in face] for face in faces]
