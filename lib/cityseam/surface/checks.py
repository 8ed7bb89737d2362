"""The surface's every-run checks (step 5 of :mod:`cityseam.surface.build`).

Edge tables (boundary loops, non-manifold and inconsistently oriented edges), self-intersections
between triangles of different patches (found through a uniform grid), the terrain's fit to the
ground, degenerate triangles, and where the surface is broken.

Shapes: vertices (n,3) float64 in the local frame (m); faces (m,3) int64; patch (m,) int64.
"""
from __future__ import annotations

import numpy as np

from cityseam import native
from cityseam.core.geometry import triangle_areas, triangle_corners, triangle_quality
from cityseam.core.model import Surface
from cityseam.core.tolerances import Tolerances


def edge_use(faces: np.ndarray):
    """Undirected edges (k,2) sorted and how many triangles use each (k,); like
    cityseam.core.geometry.edge_use, counted in a sparse matrix (several times faster on big meshes)."""
    m, counts, _ = _edge_matrix(faces)
    rows = np.repeat(np.arange(m.shape[0]), np.diff(m.indptr))
    return np.stack([rows, m.indices.astype(np.int64)], axis=1), counts


def edge_table(faces: np.ndarray, engine: str = "auto"):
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


def merge_coincident(V: np.ndarray, F: np.ndarray, precision: float):
    """The triangles with coincident vertices merged: vertices (n,3) m that round to the same point
    of the snap grid (``precision``, m) become one, so that two copies of a point (two sheets of
    the surface meeting only there) are seen as what they are geometrically.

    Returns (faces (m',3) int64 on the merged vertex ids (the triangles that collapse under the
    merge left out), rep (n,) int64: each vertex's merged id, the smallest original vertex id of
    its point, dup (d,) int64: the merged ids of the points held by more than one vertex, kept
    (m,) bool: the triangles in faces), or None when no two vertices coincide (the usual case:
    nothing to recount)."""
    V = np.asarray(V, np.float64).reshape(-1, 3)
    F = np.asarray(F, np.int64).reshape(-1, 3)
    if len(V) < 2:
        return None
    g = np.round(V / precision)
    if not np.all(np.isfinite(g)):
        return None
    g = g.astype(np.int64)
    g -= g.min(axis=0)
    span = g.max(axis=0) + 1
    if float(span[0]) * float(span[1]) * float(span[2]) < 2.0 ** 62:  # one int64 key per point
        key = (g[:, 0] * span[1] + g[:, 1]) * span[2] + g[:, 2]
        order = np.argsort(key, kind="stable")
        ks = key[order]
        new = np.concatenate([[True], ks[1:] != ks[:-1]])
    else:
        order = np.lexsort((g[:, 2], g[:, 1], g[:, 0]))
        gs = g[order]
        new = np.concatenate([[True], np.any(gs[1:] != gs[:-1], axis=1)])
    if new.all():
        return None
    group = np.cumsum(new) - 1
    first = np.full(int(group[-1]) + 1, len(V), np.int64)
    np.minimum.at(first, group, order)
    rep = np.empty(len(V), np.int64)
    rep[order] = first[group]
    counts = np.bincount(group)
    dup = np.sort(first[counts > 1])
    M = rep[F]
    keep = (M[:, 0] != M[:, 1]) & (M[:, 1] != M[:, 2]) & (M[:, 2] != M[:, 0])
    return M[keep], rep, dup, keep


def pinched_points(V: np.ndarray, M: np.ndarray, dup: np.ndarray, patch: np.ndarray = None,
                   patch_names: list = None, limit: int = 20):
    """Pinches: the points held by several vertices (dup, merged ids, from :func:`merge_coincident`;
    M the merged triangles (m,3)) around which the triangles form more than one fan, i.e. sheets
    of the surface (two buildings, two parts) meet only there. Fans are the groups of triangles
    around the point joined across its edges that exactly two triangles use; two copies of a
    point within one sheet (a face's hole touching its outer loop) form one fan and are no pinch.

    Returns (the number of pinched points, up to ``limit`` places: {"at_local_xyz": [x, y, z] m,
    "fans": k, "patches": the patch names of the triangles there (building_<id> before
    close_domain)} when patch (m,) and patch_names are given)."""
    if not len(dup) or not len(M):
        return 0, []
    on = np.flatnonzero(np.isin(M, dup).any(axis=1))
    a, b = M.ravel(), M[:, [1, 2, 0]].ravel()
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    ek, ecnt = np.unique(lo * (int(M.max()) + 1) + hi, return_counts=True)
    n = int(M.max()) + 1
    dset = set(dup.tolist())
    around: dict = {}
    for t in on.tolist():
        for v in M[t].tolist():
            if v in dset:
                around.setdefault(v, []).append(t)
    count, places = 0, []
    for v in sorted(around):
        tris = around[v]
        parent = list(range(len(tris)))
        by_edge: dict = {}
        for i, t in enumerate(tris):
            for w in M[t].tolist():
                if w != v:
                    by_edge.setdefault(w, []).append(i)
        for w, ts in by_edge.items():
            k = np.searchsorted(ek, min(v, w) * n + max(v, w))
            if len(ts) == 2 and ecnt[k] == 2:
                parent[_find(parent, ts[0])] = _find(parent, ts[1])
        fans = len({_find(parent, i) for i in range(len(tris))})
        if fans < 2:
            continue
        count += 1
        if len(places) < limit:
            pl = {"at_local_xyz": [round(float(x), 3) for x in V[v]], "fans": fans}
            if patch is not None and patch_names is not None:
                pl["patches"] = sorted({patch_names[int(patch[t])] for t in tris})
            places.append(pl)
    return count, places


def _find(parent: list, i: int) -> int:
    """The root of i in the union-find forest parent (halving the path)."""
    while parent[i] != i:
        parent[i] = parent[parent[i]]
        i = parent[i]
    return i


def broken_edges(surface: Surface, limit: int = 20, tol: Tolerances = None) -> list[dict]:
    """Where the surface is not a manifold (users and developers look there): up to ``limit`` edges
    shared by more than two triangles, then up to ``limit`` directed edges two triangles run the
    same way (inconsistent orientation), each with its midpoint (local frame) and the patches of
    the triangles on it. Coincident vertices are merged first (:func:`merge_coincident`, on the
    grid of tol, default Tolerances()), so that a pinched edge (two copies of it) is listed."""
    V, F, patch = surface.vertices, np.asarray(surface.faces, np.int64), np.asarray(surface.patch)
    merged = merge_coincident(V, F, (tol or Tolerances()).precision)
    if merged is not None:
        F, _, _, keep = merged
        patch = patch[keep]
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
    if isinstance(ground, Ground | FlatGround) and (engine == "native" or (engine == "auto" and native.available())):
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
    return _components(edge_table(faces)[0])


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
        hits += crossing_pairs(V, F, tri[ra], tri[rc], eps)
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


def crossing_pairs(V, F, a, b, eps) -> int:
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
    (geometry.triangle_quality), edges: edge_table(surface.faces), area: their areas, when the
    caller has them already; crossings: a Future of their self_intersections (with any grid cell:
    the count is the same) when the caller started it already.

    The edge counts (boundary_loops, boundary_edges, non_manifold_edges, inconsistent_edges) are
    taken after merging the vertices that coincide on the snap grid (:func:`merge_coincident`):
    two sheets of the surface that share only points (buildings touching along an edge or at a
    corner, kept as separate shells) are one geometric surface that no mesher accepts, and the
    counts say so. pinched_vertices: the points where sheets meet only at the point
    (:func:`pinched_points`); "pinched_at" lists up to 20 of them when there are any."""
    V, F = surface.vertices, surface.faces
    merged = merge_coincident(V, F, tol.precision)
    if merged is None:
        once, many, inconsistent = edge_table(F) if edges is None else edges
        pinched, pinched_at = 0, []
    else:  # the edges counted on the merged vertices: a pinch is a non-manifold edge or vertex
        once, many, inconsistent = edge_table(merged[0])
        pinched, pinched_at = pinched_points(V, merged[0], merged[2], np.asarray(surface.patch)[merged[3]],
                                             surface.patch_names)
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
        "pinched_vertices": int(pinched),
    }
    if pinched_at:
        report["pinched_at"] = pinched_at
    report["self_intersections"] = (crossings.result() if crossings is not None else
                                    self_intersections(V, F, surface.patch, grid_cell(area)))
    report["degenerate"] = degenerate
    return report


def grid_cell(area: np.ndarray) -> float:
    """The self-intersection check's grid cell (any size gives the same count): 4 x the square root
    of the median of (up to about a million of) these triangle areas, at least 1 m."""
    if not len(area):
        return 1.0
    return max(4.0 * float(np.sqrt(np.median(area[::max(1, len(area) // 1_000_000)]))), 1.0)


def poor_triangles(surface: Surface, q: np.ndarray, limit: int = 20) -> list[dict]:
    """Where the worst triangles are (users fix those places in their data): up to ``limit`` of
    those with Qt q (m,) below 0.1, worst first, each with its patch and centroid (local frame, m);
    typically a terrain triangle between boundary points at a corner sharper than ~6 degrees in an
    outline."""
    bad = np.flatnonzero(q < 0.1)
    bad = bad[np.argsort(q[bad])][:limit]
    c = surface.vertices[surface.faces[bad]].mean(axis=1)
    return [{"patch": surface.patch_names[int(surface.patch[i])], "qt": round(float(q[i]), 4),
             "at_local_xy": [round(float(x), 3), round(float(y), 3)]}
            for i, (x, y) in zip(bad.tolist(), c[:, :2].tolist())]
