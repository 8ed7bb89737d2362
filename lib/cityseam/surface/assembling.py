"""Assembling the domains' meshes into one surface (step 4 of :mod:`cityseam.surface.build`).

Mesh points are mapped back to global ids (points a mesher inserted on a boundary become curve
points, for the next meshing round), triangles along curves with points a mesh lacks are split,
inner points are lifted to 3D, triangles oriented (terrain up, faces outward), unused vertices
dropped and any T-junction left is repaired.

Shapes: vertices (n,3) float64 in the local frame (m); faces (m,3) int64; patch (m,) int64.
"""
from __future__ import annotations

from itertools import chain

import numpy as np

from cityseam import native
from cityseam.core.geometry import triangle_corners, triangle_cross
from cityseam.core.tolerances import Tolerances
from cityseam.surface.checks import edge_table, edge_use
from cityseam.surface.curves import Points, curves_xyz, inner_ids, runs
from cityseam.surface.meshing import Domain, Pack, curves_of, face_table, result_of


def harvest(domains, todo, curves, P: Points, ground, tol: Tolerances) -> dict:
    """Map mesh points to global ids; boundary points the mesher inserted become curve points.

    Sets dom.result = (uv (q,2), tri (t,3), gid (q,)) with gid = -1 for interior points (the
    exact meshes kept in a pack: its ids; result_of). Points inserted on the same curve from its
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
        ids = P.add(curves_xyz([c], X, [new_t], ground))
        for grp, g in zip(groups, ids.tolist()):
            for _, d, pidx in grp:
                domains[d].result[2][pidx] = g
        tt = np.concatenate([c.t, new_t])
        ii = np.concatenate([c.ids, ids]).astype(np.int64)
        order = np.argsort(tt)
        c.t, c.ids = tt[order], ii[order]
        added[ci] = len(new_t)
    return added


def misses(dom: Domain, curves) -> bool:
    """True when a curve of the domain has points its current mesh does not contain."""
    result = result_of(dom)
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


def repair_t_junctions(V, F, Pt, tol: Tolerances, rounds: int = 3):
    """Split triangles whose open edge (u, w) has other open-edge vertices lying on it.

    A safety net after assembly: open edges other than the terrain's outer edge come in collinear
    chains (a T-junction); the triangle on the long side is split at the chain's vertices.
    Returns (faces, patch, number of splits, edge_table(faces) or None).
    """
    total = 0
    for _ in range(rounds):
        table = edge_table(F)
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


def assemble(domains, curves, X, ground, stats, changed=None, tables=None):
    """Every domain's mesh in one surface: (vertices (n,3), faces (m,3), patch (m,), triangles per
    domain). Interior mesh points are appended to X, domain after domain, lifted to 3D; triangles
    along a curve with points the domain's mesh lacks are split first (_split_t_junctions).
    changed: the curves that got points after meshing began (None: any may have); tables: the
    domains' frames, as lift takes them."""
    lacking = lacking_curve_points(domains, curves, len(X), changed)
    packs = _whole_packs(domains) if not lacking.any() else None
    if packs is None:  # the meshes as one pack
        results = [result_of(dom) for dom in domains]
        tris = [_split_t_junctions(r[1], r[2], curves, dom, stats) if lacks else r[1]
                for dom, r, lacks in zip(domains, results, lacking)]
        # (a dtype given: numpy then skips promoting the types of 185,000 arrays, a third of the time)
        packs = [Pack(range(len(domains)), np.concatenate([r[0] for r in results], dtype=float).reshape(-1, 2),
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
    V = np.concatenate([X, lift(domains, np.concatenate(dom_of), np.concatenate(uv), ground, tables=tables)])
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


def lacking_curve_points(domains, curves, n_points: int, changed=None) -> np.ndarray:
    """Per domain (bool): its mesh lacks a point of one of its curves (a point the mesher inserted
    on the other side), all domains at once. changed: the curves that got points after meshing
    began; an exact mesh (dom.exact) none of whose curves changed lacks nothing and is skipped."""
    out = np.zeros(len(domains), dtype=bool)
    sel = np.arange(len(domains))  # the domains checked
    cs_all = None  # every domain's curves, when the selection needed them
    if changed is not None:
        take = ~np.fromiter((dom.exact for dom in domains), dtype=bool, count=len(domains))
        if changed:  # and those with a changed curve
            cs_all = [curves_of(dom) for dom in domains]
            flat = np.fromiter(chain.from_iterable(cs_all), dtype=np.int64, count=sum(map(len, cs_all)))
            hit = np.isin(flat, np.fromiter(changed, dtype=np.int64, count=len(changed)))
            take[np.repeat(np.arange(len(domains)), [len(cl) for cl in cs_all])[hit]] = True
        sel = np.flatnonzero(take)
        if not len(sel):
            return out
    doms = [domains[k] for k in sel.tolist()]
    cs = [cs_all[k] for k in sel.tolist()] if cs_all is not None else [curves_of(dom) for dom in doms]
    n_ids, ids = inner_ids(curves, np.arange(len(curves)))
    ci = np.array([c for cl in cs for c in cl], dtype=np.int64)
    k = n_ids[ci]
    need_dom = np.repeat(np.repeat(np.arange(len(doms)), [len(cl) for cl in cs]), k)
    need = ids[runs(np.cumsum(n_ids)[ci] - k, k)]
    results = [result_of(dom) for dom in doms]
    have_dom = np.repeat(np.arange(len(doms)), [len(r[2]) for r in results])
    have = np.concatenate([r[2] for r in results], dtype=np.int64)
    have_dom, have = have_dom[have >= 0], have[have >= 0]  # interior points (-1) are no curve point
    missing = ~np.isin(need_dom * n_points + need, have_dom * n_points + have)
    out[sel[need_dom[missing]]] = True
    return out


def lift(domains, d, uv, ground, engine: str = "auto", tables=None) -> np.ndarray:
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
        o, u, v = (face_table([domains[i] for i in fi.tolist()], a) for a in ("origin", "u", "v"))
    if engine == "native" or (engine == "auto" and native.available()):
        out[face] = native.lift(uv[face], df, o, u, v)
    else:
        out[face] = o[df] + uv[face, :1] * u[df] + uv[face, 1:2] * v[df]
    return out


def orient(V, F, domains, counts, engine: str = "auto", normal=None):
    """Flip triangles so terrain normals point up and face triangles along the face normal.
    engine: "auto" (compiled, cityseam.native, when it is built), "native" or "python"; normal:
    the domains' normals (len(domains),3) (zeros for the terrain), when the caller has them.
    Returns F itself when no triangle turns (Boston's 17 million: none), else a new array."""
    if engine == "native" or (engine == "auto" and native.available()):
        up = np.array([dom.kind != "face" for dom in domains], dtype=bool)
        want = face_table(domains, "normal") if normal is None else normal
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


def compact(V, F):
    """Drop unused vertices; returns (V', F')."""
    used = np.zeros(len(V), dtype=bool)
    used[F] = True
    if used.all():
        return V, F
    remap = np.cumsum(used) - 1
    return V[used], np.take(remap, F)  # (take: several times faster than remap[F] on 19M triangles)
