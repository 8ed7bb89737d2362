"""The class regions imprinted into the terrain: their boundaries become curves shared by the
domains on both sides (the default terrain, another class, a building's walls), each region its own
terrain domain with its own patch.

The regions' vertices on a building outline are made vertices of the building first
(:func:`split_outlines`: a vertex inserted into the bottom edge of the wall and of the bottom face
it lies on, so the polyhedron stays closed), so that every class edge along a building is a seam
curve itself and no seam has a class vertex in its middle (no T-junction).
"""
from __future__ import annotations

import copy

import numpy as np


def _ring_coords(reg) -> list[np.ndarray]:
    """Every ring of a (Multi)Polygon as (n,2) open arrays, exteriors CCW and holes CW (the region on
    the left of each edge)."""
    import shapely

    out = []
    for p in getattr(reg, "geoms", [reg]):
        if p.is_empty:
            continue
        p = shapely.geometry.polygon.orient(p, 1.0)
        for ring in [p.exterior, *p.interiors]:
            out.append(np.asarray(ring.coords, float)[:-1, :2])
    return out


def split_outlines(buildings: list, regions: list, eps: float) -> tuple[list, int]:
    """The buildings with every region vertex that lies within ``eps`` (m) of a bottom edge's inside
    (farther than eps from its ends) inserted into that edge of every face that has it; the
    buildings that get none are the same objects. Returns (buildings, the number of vertices
    inserted)."""
    pts = [xy for _, reg in regions for xy in _ring_coords(reg)]
    if not pts:
        return buildings, 0
    P = np.concatenate(pts)
    out, n_ins = [], 0
    for b in buildings:
        new_polys, changed = [], False
        for poly in b.polyhedra:
            V = np.asarray(poly.vertices, float)
            faces = poly.faces
            lo, hi = V[:, :2].min(axis=0) - eps, V[:, :2].max(axis=0) + eps
            cand = P[np.all((P >= lo) & (P <= hi), axis=1)]
            if not len(cand):
                new_polys.append(poly)
                continue
            for p in cand:
                hit = _bottom_edge_at(V, faces, p, eps)
                if hit is None:
                    continue
                i, j = hit
                if not changed:
                    faces = [[np.asarray(lp).copy() for lp in f] for f in faces]
                    changed = True
                V = np.vstack([V, [p[0], p[1], 0.0]])
                n = len(V) - 1
                faces = [[_insert(lp, i, j, n) for lp in f] for f in faces]
                n_ins += 1
            new_polys.append(type(poly)(vertices=V, faces=faces) if changed else poly)
        if changed:
            b = copy.copy(b)
            b.polyhedra = new_polys
        out.append(b)
    return out, n_ins


def _bottom_edge_at(V, faces, p, eps):
    """(i, j): a bottom edge (both ends at z = 0) of the polyhedron with p (2,) within eps of its
    inside and farther than eps from both ends, or None (p at a vertex, or on no bottom edge)."""
    bottom = np.abs(V[:, 2]) <= 1e-9
    if np.any(bottom & (np.linalg.norm(V[:, :2] - p, axis=1) <= eps)):
        return None
    for f in faces:
        for lp in f:
            lp = np.asarray(lp)
            a, b = lp, np.roll(lp, -1)
            ok = bottom[a] & bottom[b]
            if not ok.any():
                continue
            A, B = V[a[ok], :2], V[b[ok], :2]
            d = B - A
            L2 = np.einsum("ij,ij->i", d, d)
            t = np.einsum("ij,ij->i", p - A, d) / np.maximum(L2, 1e-300)
            dist = np.linalg.norm(A + t[:, None] * d - p, axis=1)
            k = np.flatnonzero((t > 0) & (t < 1) & (dist <= eps))
            if len(k):
                return int(a[ok][k[0]]), int(b[ok][k[0]])
    return None


def _insert(loop, i: int, j: int, n: int) -> np.ndarray:
    """The loop with vertex n inserted between i and j wherever they follow each other (either way)."""
    loop = np.asarray(loop)
    nxt = np.roll(loop, -1)
    at = np.flatnonzero(((loop == i) & (nxt == j)) | ((loop == j) & (nxt == i)))
    if not len(at):
        return loop
    return np.insert(loop, at + 1, n)


def imprint(site, regions: list, ground, tol, seams_range: list) -> dict:
    """Replace the placement's terrain domain (site.domains[0]) by the default terrain and one
    terrain domain per class region (appended to site.domains, patches terrain_<name> appended to
    site.patch_names). The regions' vertices take the ids of the seam or boundary vertices within
    2 x precision of them, the others are new ground points; every region edge is split at the
    region vertices that lie on it (so two regions' shared edges are the same curves). Returns
    {"patches": {name: patch id}, "class_vertices", "class_edges"}."""
    from scipy.spatial import cKDTree

    from cityseam.surface.meshing import Domain

    P, E, doms = site.points, site.edges, site.domains
    X = P.array()
    terr = doms[0]
    outer_r, seam_rs = terr.loops[0], terr.loops[1]
    ea, eb = np.asarray(E.a, np.int64), np.asarray(E.b, np.int64)
    known = np.unique(np.concatenate([np.concatenate([ea[r.start:r.stop], eb[r.start:r.stop]])
                                      for r in list(outer_r) + list(seam_rs)] + [np.zeros(0, np.int64)]))
    eps = 2 * tol.precision
    rings_of = [(c, _ring_coords(reg)) for c, reg in regions]
    allxy = np.concatenate([xy for _, rings in rings_of for xy in rings] + [np.zeros((0, 2))])
    # the nodes: known vertices, then the regions' own vertices merged within eps
    node_xy = [X[known, :2]]
    node_id = [known]
    tree_known = cKDTree(X[known, :2]) if len(known) else None
    d, k = (tree_known.query(allxy) if tree_known is not None and len(allxy) else (np.full(len(allxy), np.inf), None))
    fresh = allxy[d > eps]
    if len(fresh):
        key = np.round(fresh / eps).astype(np.int64)
        _, first = np.unique(key, axis=0, return_index=True)
        fresh = fresh[np.sort(first)]
        ids = P.add(np.c_[fresh, ground.sample(fresh)])
        node_xy.append(fresh)
        node_id.append(ids)
    NXY, NID = np.concatenate(node_xy), np.concatenate(node_id)
    tree = cKDTree(NXY)
    patches = {}
    class_edges = 0
    # the default terrain's directed edges: its outer loop and the seams, then with each class's
    # edges taken out (along a seam) or added reversed (an edge between the default and the class)
    default = {}
    for r in seam_rs:
        for a, b in zip(ea[r.start:r.stop].tolist(), eb[r.start:r.stop].tolist()):
            default[(a, b)] = default.get((a, b), 0) + 1
    for c, rings in rings_of:
        pid = len(site.patch_names)
        site.patch_names.append(c.patch)
        patches[c.patch] = pid
        ca, cb = [], []
        for xy in rings:
            ids = NID[tree.query(xy)[1]]
            for u, v, pu, pv in zip(ids, np.roll(ids, -1), xy, np.roll(xy, -1, axis=0)):
                chain = _split(u, v, pu, pv, tree, NXY, NID, eps)
                for s, t in zip(chain[:-1], chain[1:]):
                    if s == t:
                        continue
                    ca.append(s)
                    cb.append(t)
        for s, t in zip(ca, cb):
            if default.get((s, t)):
                default[(s, t)] -= 1  # a seam: the class owns it now
            else:
                default[(t, s)] = default.get((t, s), 0) + 1
        class_edges += len(ca)
        doms.append(Domain(kind="terrain", patch=pid, loops=[[E.add(ca, cb, True)]], maxh=terr.maxh))
    da = [a for (a, b), n in default.items() for _ in range(n)]
    db = [b for (a, b), n in default.items() for _ in range(n)]
    terr.loops = [outer_r, [E.add(da, db, True)]]
    for a, t in site.tables.items():  # the new domains' frames: zeros, as the terrain's
        site.tables[a] = np.ascontiguousarray(np.vstack([t, np.zeros((len(regions), t.shape[1]))]))
    return {"patches": patches, "class_vertices": int(len(NXY) - len(known)), "class_edges": class_edges}


def _split(u, v, pu, pv, tree, NXY, NID, eps) -> list:
    """The node ids from u to v along the segment pu-pv: u, the nodes within eps of its inside in
    order, v."""
    d = pv - pu
    L = float(np.hypot(*d))
    if L <= eps:
        return [int(u), int(v)]
    near = tree.query_ball_point(0.5 * (pu + pv), 0.5 * L + eps)
    if len(near) <= 2:
        return [int(u), int(v)]
    Q = NXY[near]
    t = (Q - pu) @ d / (L * L)
    off = np.abs((Q - pu) @ np.array([-d[1], d[0]]) / L)
    inside = (t > eps / L) & (t < 1 - eps / L) & (off <= eps)
    mids = np.asarray(near)[inside][np.argsort(t[inside])]
    return [int(u)] + [int(NID[m]) for m in mids] + [int(v)]
