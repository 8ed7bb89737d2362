"""Netgen work that runs in a child process (see :func:`cityseam.core.child.run_in_child`).

Only plain arrays go in and out, so that a Netgen crash (or its OpenCASCADE) never reaches the
caller. The parent side is :mod:`cityseam.volume.mesh`.

:func:`mesh_job`
    in:  vertices (n,3) float64 m, faces (m,3) int64 (outward from the fluid), patch (m,) int64;
         params: patch_names, sizes {patch name: h (m)}, max_size, grading, optimize_steps,
         threads, boundary_layers, first_layer (m), layer_growth, layer_patches; optional
         layer_smooth_patches (default ["terrain"]), layer_feature_angle (deg, 30), limit_growth (True).
    out: points (p,3) float64, tets (k,4) int64 positive volume, bfaces (b,3) int64,
         bpatch (b,) int64 into info["patch_names"], prisms (q,6) int64 (the layer prisms, bottom
         0-1-2 counter-clockwise seen from the top 3-4-5; their tets are the last 3q rows of tets);
         info: timings, counts, notes, "layers" (see :func:`check_layers`).
:func:`save_vol_job`
    in: points, tets, bfaces, bpatch; params: patch_names, path. Writes a Netgen .vol file.

Boundary layers (``boundary_layers`` = N > 0): N prism layers of heights first_layer * growth**i
grow from the ``layer_patches`` into the fluid, through Netgen's ``BoundaryLayerParameters``
before the tets are made. Netgen closes the layers against the neighbouring faces (the side
walls: their triangles are lifted onto the top layer and each layer gets a quad there) only
along its *edges*; a bare triangle mesh has none, which is why Netgen left open quads before. So
:func:`face_groups` cuts the surface into Netgen faces (building walls and roofs apart at sharp
edges, the terrain one face) and :func:`feature_chains` gives Netgen the edges between them as
segments (open chains, edge numbers 1..). The prisms are split into 3 tets each
(:func:`split_prisms`, conforming across shared quads; the side quads are split the same way) since
the exporters write tetrahedra; ``prisms`` is returned too for a writer that can keep them.
"""
from __future__ import annotations

import re
import time

import numpy as np

from cityseam.core.child import report_progress

# prism -> 3 tetrahedra so that neighbouring prisms split their shared quads the same way
# (Dompierre et al. 1999): rotate the smallest vertex to position 0, then choose by the diagonals
_PRISM_ROT = np.array([[0, 1, 2, 3, 4, 5], [1, 2, 0, 4, 5, 3], [2, 0, 1, 5, 3, 4],
                       [3, 5, 4, 0, 2, 1], [4, 3, 5, 1, 0, 2], [5, 4, 3, 2, 1, 0]])
_PRISM_A = np.array([[0, 1, 2, 5], [0, 1, 5, 4], [0, 4, 5, 3]])
_PRISM_B = np.array([[0, 1, 2, 4], [0, 4, 2, 5], [0, 4, 5, 3]])


def split_prisms(prisms: np.ndarray) -> np.ndarray:
    """Conforming split of prisms (k,6) (bottom triangle 0-1-2 under 3-4-5) into tets (3k,4), unoriented."""
    if len(prisms) == 0:
        return np.zeros((0, 4), np.int64)
    p = np.asarray(prisms, np.int64)
    rot = _PRISM_ROT[np.argmin(p, axis=1)]
    q = np.take_along_axis(p, rot, axis=1)
    use_a = np.minimum(q[:, 1], q[:, 5]) < np.minimum(q[:, 2], q[:, 4])
    tets = np.where(use_a[:, None, None], q[:, _PRISM_A], q[:, _PRISM_B])
    return tets.reshape(-1, 4)


def orient_prisms(points: np.ndarray, prisms: np.ndarray) -> np.ndarray:
    """Prisms (k,6) reordered so that the bottom triangle 0-1-2 turns counter-clockwise seen from the top 3-4-5."""
    p = np.asarray(prisms, np.int64).copy()
    if len(p) == 0:
        return p.reshape(0, 6)
    a, b, c = (points[p[:, i]] for i in range(3))
    up = points[p[:, 3:]].mean(axis=1) - (a + b + c) / 3.0
    neg = np.einsum("ij,ij->i", np.cross(b - a, c - a), up) < 0
    p[neg] = p[neg][:, [0, 2, 1, 3, 5, 4]]
    return p


def _volumes(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    a, b, c, d = (points[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) / 6.0


def orient_tets(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Tets (k,4) reordered so that det(b-a, c-a, d-a) > 0."""
    t = np.asarray(tets, np.int64).copy()
    a, b, c, d = (points[t[:, i]] for i in range(4))
    neg = np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a) < 0
    t[neg] = t[neg][:, [0, 2, 1, 3]]
    return t


def _edge_pairs(faces: np.ndarray):
    """The interior edges of a closed triangle surface: (edges (e,2) sorted, tri_a (e,), tri_b (e,))."""
    e = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1)
    t = np.tile(np.arange(len(faces), dtype=np.int64), 3)
    order = np.lexsort((e[:, 1], e[:, 0]))
    e, t = e[order], t[order]
    same = np.all(e[1:] == e[:-1], axis=1)
    return e[:-1][same], t[:-1][same], t[1:][same]


def face_groups(vertices: np.ndarray, faces: np.ndarray, patch: np.ndarray, split: set,
                feature_angle: float) -> tuple[np.ndarray, np.ndarray]:
    """Netgen face descriptors for a patched surface: (fd (m,) int64 per triangle, fd_patch (f,) int64).

    A patch in ``split`` (indices) is cut along its sharp edges (normals more than ``feature_angle``
    degrees apart) into one face descriptor per smooth piece, as a CAD model would have one face per
    building wall and roof: the boundary-layer growth vector at a corner then combines the normals
    of the faces that meet there (an offset of the full layer height from each face) instead of one
    averaged normal. Other patches stay one face descriptor each.
    """
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    faces = np.asarray(faces, np.int64)
    patch = np.asarray(patch, np.int64)
    n = np.cross(vertices[faces[:, 1]] - vertices[faces[:, 0]], vertices[faces[:, 2]] - vertices[faces[:, 0]])
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    _, a, b = _edge_pairs(faces)
    smooth = np.einsum("ij,ij->i", n[a], n[b]) > np.cos(np.radians(feature_angle))
    keep = (patch[a] == patch[b]) & (smooth | ~np.isin(patch[a], sorted(split)))
    g = coo_matrix((np.ones(int(keep.sum())), (a[keep], b[keep])), shape=(len(faces), len(faces)))
    _, comp = connected_components(g, directed=False)
    # one face descriptor per (patch, piece); unsplit patches are one piece whatever their shape
    piece = np.where(np.isin(patch, sorted(split)), comp, -1)
    keys, fd = np.unique(np.column_stack([patch, piece]), axis=0, return_inverse=True)
    return fd.reshape(-1).astype(np.int64), keys[:, 0].astype(np.int64)


def feature_chains(faces: np.ndarray, fd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The edges between face descriptors as Netgen edges: (segments (s,2) int64, edge number (s,) 1-based).

    Each edge number is an open chain of segments between two corners (vertices where other than
    two such edges meet); a closed loop is cut in two, since Netgen's boundary layer walks every
    edge from an end point.
    """
    e, a, b = _edge_pairs(np.asarray(faces, np.int64))
    seg = e[fd[a] != fd[b]]
    if len(seg) == 0:
        return np.zeros((0, 2), np.int64), np.zeros(0, np.int64)
    nv = int(seg.max()) + 1
    deg = np.bincount(seg.ravel(), minlength=nv)
    inc = np.argsort(seg.ravel(), kind="stable") // 2  # segments incident to each vertex, grouped
    start = np.concatenate([[0], np.cumsum(deg)])
    used = np.zeros(len(seg), bool)
    chains = []

    def walk(v, s):
        chain = [s]
        used[s] = True
        v = int(seg[s, 0] + seg[s, 1] - v)
        while deg[v] == 2:
            nxt = [int(j) for j in inc[start[v]:start[v + 1]] if not used[j]]
            if not nxt:
                break
            used[nxt[0]] = True
            chain.append(nxt[0])
            v = int(seg[nxt[0], 0] + seg[nxt[0], 1] - v)
        return chain, v

    corners = np.where((deg != 2) & (deg > 0))[0]
    firsts = [(int(v), int(s)) for v in corners for s in inc[start[v]:start[v + 1]]]
    for v, s in firsts + [(int(seg[s, 0]), s) for s in range(len(seg))]:
        if used[s]:
            continue
        chain, end = walk(v, s)
        if end == v:  # closed loop: two open chains
            chains += [chain[:len(chain) // 2], chain[len(chain) // 2:]]
        else:
            chains.append(chain)
    order = np.concatenate([np.asarray(c, np.int64) for c in chains])
    edgenr = np.repeat(np.arange(1, len(chains) + 1, dtype=np.int64), [len(c) for c in chains])
    return seg[order], edgenr


def _build(vertices, faces, patch, names, fd=None, fd_patch=None, segments=None):
    """A Netgen surface mesh with bc names; returns (mesh, point ids).

    One face descriptor per patch, or per group when ``fd`` (m,) / ``fd_patch`` (f,) are given (see
    :func:`face_groups`); ``segments`` = (segments (s,2), edge numbers (s,)) adds Netgen's edges.
    """
    from netgen.meshing import Element1D, Element2D, FaceDescriptor, Mesh, MeshPoint, Pnt

    if fd is None:
        fd, fd_patch = np.asarray(patch, np.int64), np.arange(len(names))
    mesh = Mesh(dim=3)
    pids = [mesh.Add(MeshPoint(Pnt(float(x), float(y), float(z)))) for x, y, z in vertices]
    fds = []
    for k, pk in enumerate(fd_patch):
        fds.append(mesh.Add(FaceDescriptor(surfnr=k + 1, domin=1, domout=0, bc=k + 1)))
        mesh.SetBCName(k, names[int(pk)])
    for tri, k in zip(faces, fd):
        mesh.Add(Element2D(fds[int(k)], [pids[int(i)] for i in tri]))
    if segments is not None:
        # Element1D's index is what Netgen keeps as the edge number
        for (i, j), k in zip(*segments):
            mesh.Add(Element1D([pids[int(i)], pids[int(j)]], index=int(k), edgenr=int(k)))
    return mesh, pids


def _extract(mesh, names):
    # copy everything at once, keeping the element arrays alive while their NumPy views are read
    # (the views point into Netgen's memory)
    pts = np.array(mesh.Coordinates(), dtype=float, copy=True)
    els3 = mesh.Elements3D()
    el = els3.NumPy()
    nodes = np.array(el["nodes"], dtype=np.int64, copy=True) - 1  # (k, 4..) zero padded -> -1
    del el, els3
    npv = (nodes >= 0).sum(axis=1)
    kinds = {int(n): int(c) for n, c in zip(*np.unique(npv, return_counts=True))}
    unknown = set(kinds) - {4, 6}
    if unknown:
        raise RuntimeError(f"Netgen produced elements with {sorted(unknown)} nodes "
                           "(only tets and prisms are supported)")
    tets = nodes[npv == 4][:, :4]
    # Netgen's tets are negatively oriented in our convention: swap two nodes of all of them (one
    # rule for all, so that an inverted element stays visible as a negative volume)
    tets = tets[:, [0, 2, 1, 3]]
    prisms = orient_prisms(pts, nodes[npv == 6][:, :6])
    tets = np.vstack([tets, orient_tets(pts, split_prisms(prisms))])
    els2 = mesh.Elements2D()
    s = els2.NumPy()
    snodes = np.array(s["nodes"], dtype=np.int64, copy=True) - 1
    sidx = np.array(s["index"], dtype=np.int64, copy=True)  # face descriptor number (1-based)
    del s, els2
    # faces between two volume domains (the boundary layers' top faces, "mapped_<patch>") are interior
    inner = {int(f) for f in np.unique(sidx)
             if mesh.FaceDescriptor(int(f)).domin > 0 and mesh.FaceDescriptor(int(f)).domout > 0}
    if inner:
        outer = ~np.isin(sidx, sorted(inner))
        snodes, sidx = snodes[outer], sidx[outer]
    out_names = list(names)
    fd_patch = {}
    for fdn in np.unique(sidx):
        bc = mesh.GetBCName(int(fdn) - 1)
        if bc not in out_names:
            out_names.append(bc)
        fd_patch[int(fdn)] = out_names.index(bc)
    bpatch = np.array([fd_patch[int(i)] for i in sidx], np.int64) if len(sidx) else np.zeros(0, np.int64)
    sn = (snodes >= 0).sum(axis=1)
    if np.any(sn == 4):  # quads of the boundary layers on the side walls: two triangles each
        q = snodes[sn == 4][:, :4]
        qp = bpatch[sn == 4]
        # split along the diagonal through the smallest vertex (matches split_prisms)
        first = np.argmin(q, axis=1)
        q = np.take_along_axis(q, (first[:, None] + np.arange(4)) % 4, axis=1)
        tri = np.vstack([q[:, [0, 1, 2]], q[:, [0, 2, 3]]])
        snodes = np.vstack([snodes[sn == 3][:, :3], tri])
        bpatch = np.concatenate([bpatch[sn == 3], qp, qp])
    else:
        snodes = snodes[:, :3]
    return pts, tets, snodes, bpatch, out_names, kinds, prisms


def boundary_of(tets: np.ndarray) -> np.ndarray:
    """The faces (b,3) used by exactly one of the tets (k,4), each sorted ascending (rows sorted)."""
    f = np.sort(np.asarray(tets, np.int64)[:, [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]]].reshape(-1, 3), axis=1)
    if len(f) and f.max() < 2 ** 21:  # three 21-bit indices in one int64 key: a 1-D unique is much faster
        key = (f[:, 0] << 42) | (f[:, 1] << 21) | f[:, 2]
        u, c = np.unique(key, return_counts=True)
        u = u[c == 1]
        return np.column_stack([u >> 42, (u >> 21) & (2 ** 21 - 1), u & (2 ** 21 - 1)])
    u, c = np.unique(f, axis=0, return_counts=True)
    return u[c == 1]


def _rows_in(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a),) bool: whether each row of int array a (n,k) is a row of b (m,k)."""
    a = np.ascontiguousarray(a, np.int64)
    b = np.ascontiguousarray(b, np.int64)
    if len(a) == 0 or len(b) == 0:
        return np.zeros(len(a), bool)
    dt = np.dtype((np.void, a.dtype.itemsize * a.shape[1]))
    return np.isin(a.view(dt).ravel(), b.view(dt).ravel())


def closest_on_triangles(points: np.ndarray, tri: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """For each point (n,3): (distance (n,) m, the closest point (n,3)) on the triangles tri (t,3,3)."""
    from scipy.spatial import cKDTree

    points = np.asarray(points, float)
    dist, best = np.full(len(points), np.inf), points.copy()
    if len(points) == 0 or len(tri) == 0:
        return dist, best
    cen = tri.mean(axis=1)
    reach = float(np.linalg.norm(tri - cen[:, None, :], axis=2).max())
    near = cKDTree(cen).query_ball_point(points, reach * (1 + 1e-9) + 1e-12)
    pi = np.repeat(np.arange(len(points)), [len(c) for c in near])
    ti = np.concatenate([np.asarray(c, np.int64) for c in near]) if len(pi) else np.zeros(0, np.int64)
    p, a, b, c = points[pi], tri[ti, 0], tri[ti, 1], tri[ti, 2]
    n = np.cross(b - a, c - a)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    inside = np.ones(len(p), bool)
    q = p - np.einsum("ij,ij->i", p - a, n)[:, None] * n  # onto the plane
    edge_q, edge_d = p.copy(), np.full(len(p), np.inf)
    for u, v in ((a, b), (b, c), (c, a)):
        inside &= np.einsum("ij,ij->i", np.cross(v - u, p - u), n) >= 0
        e = v - u
        t = np.clip(np.einsum("ij,ij->i", p - u, e) / np.maximum(np.einsum("ij,ij->i", e, e), 1e-300), 0.0, 1.0)
        on = u + t[:, None] * e
        d = np.linalg.norm(p - on, axis=1)
        closer = d < edge_d
        edge_q[closer], edge_d[closer] = on[closer], d[closer]
    q = np.where(inside[:, None], q, edge_q)
    d = np.linalg.norm(p - q, axis=1)
    order = np.lexsort((d, pi))
    first = order[np.r_[True, pi[order][1:] != pi[order][:-1]]]
    dist[pi[first]], best[pi[first]] = d[first], q[first]
    return dist, best


def snap_to_patches(pts, bfaces, bpatch, out_names, V, F, P, names, skip, tol) -> float:
    """Put boundary points back onto their input patch (in place); returns the largest move (m).

    Netgen's layer growth vector at an edge where the terrain meets a side wall at other than a
    right angle, and its smoothing of the side wall points above, leave the side wall slightly;
    each boundary point of a patch not in ``skip`` that is more than ``tol`` off the patch's input
    triangles moves to the closest point on them. pts (p,3) is changed in place.
    """
    moved = 0.0
    for k, n in enumerate(names):
        if n in skip or n not in out_names:
            continue
        q = np.unique(bfaces[bpatch == out_names.index(n)])
        d, c = closest_on_triangles(pts[q], V[F[P == k]])
        off = d > tol
        pts[q[off]] = c[off]
        moved = max(moved, float(d.max()) if len(d) else 0.0)
    return moved


def drop_flat_caps(pts, tets, n_core, bfaces, bpatch, tol):
    """Remove flat tets lying on a patch (left by :func:`snap_to_patches`); returns (tets, bfaces, bpatch, count).

    A core tet (among the first ``n_core``) whose height is under ``tol`` and whose faces on the
    boundary (two or three) are of one patch is dropped; its other faces, in the same plane, become
    boundary faces of that patch, turned like the faces they replace. The mesh stays closed.
    """
    core = np.asarray(tets[:n_core], np.int64)
    a, b, c, d = (pts[core[:, i]] for i in range(4))
    vol6 = np.abs(np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a))
    faces = core[:, [[1, 2, 3], [0, 3, 2], [0, 1, 3], [0, 2, 1]]]  # (k,4,3)
    fa = np.linalg.norm(np.cross(pts[faces[:, :, 1]] - pts[faces[:, :, 0]], pts[faces[:, :, 2]] - pts[faces[:, :, 0]]),
                        axis=2).max(axis=1)
    flat = np.where(vol6 <= tol * np.maximum(fa, 1e-300))[0]  # height (m) = vol6 / fa
    if len(flat) == 0:
        return tets, bfaces, bpatch, 0
    bkey = {tuple(sorted(f)): i for i, f in enumerate(np.asarray(bfaces, np.int64).tolist())}
    drop, gone, add, add_patch = [], set(), [], []
    for t in flat:
        on = [bkey.get(tuple(sorted(f))) for f in faces[t].tolist()]
        hit = [i for i in on if i is not None]
        if len(hit) < 2 or len({int(bpatch[i]) for i in hit}) != 1 or gone.intersection(hit):
            continue
        ref = bfaces[hit[0]]
        nref = np.cross(pts[ref[1]] - pts[ref[0]], pts[ref[2]] - pts[ref[0]])
        for f, i in zip(faces[t], on):
            if i is not None:
                continue
            nf = np.cross(pts[f[1]] - pts[f[0]], pts[f[2]] - pts[f[0]])
            add.append(f if nf @ nref > 0 else f[[0, 2, 1]])
            add_patch.append(int(bpatch[hit[0]]))
        drop.append(t)
        gone.update(hit)
    if not drop:
        return tets, bfaces, bpatch, 0
    keep_t = np.ones(len(tets), bool)
    keep_t[drop] = False
    keep_f = np.ones(len(bfaces), bool)
    keep_f[sorted(gone)] = False
    bf = np.vstack([bfaces[keep_f]] + ([np.asarray(add, np.int64)] if add else []))
    bp = np.concatenate([bpatch[keep_f], np.asarray(add_patch, np.int64)])
    return tets[keep_t], bf, bp, len(drop)


def check_layers(pts, tets, bfaces, bpatch, prisms, names, out_names, bl_names, V, F, P, tol) -> dict:
    """Check a mesh with boundary layers; returns the layers' figures, raises RuntimeError on a defect.

    pts (p,3) m, tets (k,4) positive (prisms already split), bfaces (b,3) with bpatch (b,) into
    out_names, prisms (q,6) oriented; V (n,3), F (m,3), P (m,) the input surface, its patches
    ``names``, the layer patches ``bl_names``; tol (m) the distance a boundary point may be off its
    patch. Checked: the tets fill the domain; the faces used by one tet only are exactly the
    boundary faces (closed, nothing left open where the layers meet the side walls); every boundary
    face carries one of ``names``; the layer walls are the input's triangles unmoved; every point
    of another patch (the side walls with the layers' quads, lifted rows) lies on that patch.
    The first-layer height is the wall-normal distance from each wall vertex to its first layer point.
    """
    want = float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6.0)
    extra = [n for n in out_names if n not in names]
    if extra:
        raise RuntimeError(f"Netgen boundary layers left boundary faces without a patch of ours: {extra}")
    outer = boundary_of(tets)
    bsorted = np.unique(np.sort(bfaces, axis=1), axis=0)
    if len(outer) != len(bfaces) or len(bsorted) != len(bfaces) or not np.array_equal(outer, bsorted):
        raise RuntimeError(f"Netgen boundary layers: the mesh's outer faces ({len(outer)}) are not its boundary "
                           f"faces ({len(bfaces)}): the boundary is open or doubled where the layers end")
    wall_in = np.isin(P, [names.index(n) for n in bl_names])
    wall_out = np.isin(bpatch, [out_names.index(n) for n in bl_names])
    ids = np.unique(F[wall_in])
    same = (len(pts) >= len(V) and np.abs(pts[ids] - V[ids]).max() <= tol
            and np.array_equal(np.unique(np.sort(F[wall_in], axis=1), axis=0),
                               np.unique(np.sort(bfaces[wall_out], axis=1), axis=0)))
    if not same:
        raise RuntimeError(f"Netgen boundary layers changed the wall patches {bl_names} themselves")
    off = 0.0
    for k, n in enumerate(names):
        if n in bl_names:
            continue
        q = np.unique(bfaces[bpatch == out_names.index(n)])
        d, _ = closest_on_triangles(pts[q], V[F[P == k]])
        if len(d) and d.max() > tol:
            worst = pts[q[int(np.argmax(d))]]
            raise RuntimeError(f"Netgen boundary layers moved points of the patch {n!r} off it by up to "
                               f"{d.max():.3g} m (at {worst.round(3).tolist()}): the layers can only end on a side "
                               "wall the terrain meets at a right angle (the flat margin ring at the domain edge)")
        off = max(off, float(d.max()) if len(d) else 0.0)
    vol = _volumes(pts, tets)
    filled = float(vol.sum())
    if abs(filled - want) > 1e-6 * want:
        raise RuntimeError(f"Netgen boundary layers failed: the layers were made ({len(prisms)} prisms) but "
                           f"the mesh fills {filled:.9g} of {want:.9g} m^3")
    # first-layer prisms: bottom triangle (0-2) or top (3-5) on a layer wall
    walls = np.sort(bfaces[np.isin(bpatch, [out_names.index(n) for n in bl_names])], axis=1)
    heights = []
    for lo, hi in ((slice(0, 3), slice(3, 6)), (slice(3, 6), slice(0, 3))):
        on = _rows_in(np.sort(prisms[:, lo], axis=1), walls)
        if not on.any():
            continue
        b, t = pts[prisms[on][:, lo]], pts[prisms[on][:, hi]]
        n = np.cross(b[:, 1] - b[:, 0], b[:, 2] - b[:, 0])
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
        heights.append(np.abs(np.einsum("ijk,ik->ij", t - b, n)).ravel())
    h = np.concatenate(heights) if heights else np.zeros(0)
    if len(h) == 0:
        raise RuntimeError("Netgen boundary layers: no prism stands on a layer wall")
    from .mesh import tet_dihedrals

    core = tets[:len(tets) - 3 * len(prisms)]
    b, t = pts[prisms[:, :3]], pts[prisms[:, 3:]]
    base = np.linalg.norm(b - b[:, [1, 2, 0]], axis=2).max(axis=1)
    rise = np.linalg.norm(t - b, axis=2).min(axis=1)
    return {"prisms": int(len(prisms)), "first_layer_prisms": int(len(h) // 3), "core_tets": int(len(core)),
            "side_max_off_m": off,
            "first_height_m": {"min": float(h.min()), "median": float(np.median(h)), "max": float(h.max())},
            "core_min_dihedral_deg": float(tet_dihedrals(pts, core).min()) if len(core) else None,
            "prism_max_aspect": float((base / np.maximum(rise, 1e-300)).max())}


def mesh_job(arrays: dict, params: dict) -> dict:
    """Volume-mesh a closed, outward-oriented triangle surface with Netgen (runs in a child process)."""
    import netgen.meshing as nm
    import pyngcore

    t0 = time.perf_counter()
    nm.SetMessageImportance(int(params.get("verbosity", 0)))
    pyngcore.SetNumThreads(int(params.get("threads", 1)))
    V = np.asarray(arrays["vertices"], float)
    F = np.asarray(arrays["faces"], np.int64)
    P = np.asarray(arrays["patch"], np.int64)
    names = list(params["patch_names"])
    layers = int(params.get("boundary_layers", 0))
    wall_set = set(params.get("layer_patches", [])) if layers > 0 else set()
    bl_names = [n for n in names if n in wall_set]
    report_progress(0.02, f"Netgen: building the surface ({len(F)} triangles)")
    if bl_names:
        # the layers need Netgen's edges: where a layer patch meets a side wall its growth vector is
        # projected onto the side and the side gets the layers' quads; building walls and roofs
        # are separate faces so that corners get the full layer height from each face
        smooth = set(params.get("layer_smooth_patches", ["terrain"]))
        split = {k for k, n in enumerate(names) if n in wall_set and n not in smooth}
        fd, fd_patch = face_groups(V, F, P, split, float(params.get("layer_feature_angle", 30.0)))
        segments = feature_chains(F, fd)
        mesh, _ = _build(V, F, P, names, fd, fd_patch, segments)
    else:
        mesh, _ = _build(V, F, P, names)
    mesh.SetMaterial(1, "fluid")
    t_build = time.perf_counter() - t0

    grading = float(params["grading"])
    maxh = float(params["max_size"])
    mesh.CalcLocalH(grading, 1)
    sizes = params.get("sizes", {})
    hv = np.full(len(V), maxh)
    for k, name in enumerate(names):
        h = sizes.get(name)
        if h is None:
            continue
        ids = np.unique(F[P == k])
        hv[ids] = np.minimum(hv[ids], float(h))
    restricted = np.where(hv < maxh)[0]
    for i in restricted:
        x, y, z = V[i]
        mesh.RestrictLocalH(nm.Pnt(float(x), float(y), float(z)), float(hv[i]))
    report_progress(0.1, f"Netgen: size field set ({len(restricted)} points), meshing the volume")
    t1 = time.perf_counter()
    notes = []
    kwargs = {}
    thick = []
    if bl_names:
        first = float(params["first_layer"])
        growth = float(params.get("layer_growth", 1.2))
        thick = [first * growth ** i for i in range(layers)]
        side = [n for n in names if n not in wall_set]
        blp = nm.BoundaryLayerParameters(
            boundary="|".join(re.escape(n) for n in bl_names), thickness=thick,
            new_material=params.get("layer_material", "fluid_layer"), domain="fluid", outside=False,
            project_boundaries="|".join(re.escape(n) for n in side) or None,
            grow_edges=True, limit_growth_vectors=bool(params.get("limit_growth", True)))
        kwargs["boundary_layers"] = [blp]
        notes.append(f"{layers} boundary layers ({sum(thick):.3f} m: {', '.join(f'{h:.4g}' for h in thick)}) "
                     f"on {bl_names}; {len(fd_patch)} Netgen faces, {len(segments[0])} edge segments")
    mp = nm.MeshingParameters(maxh=maxh, grading=grading, optsteps3d=int(params["optimize_steps"]), **kwargs)
    try:
        with pyngcore.TaskManager():
            mesh.GenerateVolumeMesh(mp)
    except Exception as exc:  # Netgen raises NgException
        what = "with boundary layers " if layers else ""
        raise RuntimeError(f"Netgen volume meshing {what}failed: {exc}") from exc
    t_volume = time.perf_counter() - t1
    if mesh.ne == 0:
        raise RuntimeError("Netgen produced no volume elements (is the surface closed and outward oriented?)")
    report_progress(0.9, f"Netgen: {mesh.ne} volume elements")
    report_progress(0.95, "Netgen: reading the mesh back")
    pts, tets, bfaces, bpatch, out_names, kinds, prisms = _extract(mesh, names)
    vol = _volumes(pts, tets[:len(tets) - 3 * len(prisms)])  # Netgen's own tets (the layers' are thin by design)
    if len(vol) and vol.min() <= 1e-9 * np.abs(vol).max():
        # without optimisation Netgen's Delaunay can leave flat slivers: one optimisation pass removes them
        flat = int((vol <= 1e-9 * np.abs(vol).max()).sum())
        with pyngcore.TaskManager():
            mesh.OptimizeVolumeMesh(nm.MeshingParameters(maxh=maxh, grading=grading, optsteps3d=1))
        pts, tets, bfaces, bpatch, out_names, kinds, prisms = _extract(mesh, names)
        notes.append(f"{flat} flat tetrahedra removed by one extra optimisation pass")
    layer_info = {}
    if bl_names:
        diag = float(np.linalg.norm(V.max(axis=0) - V.min(axis=0)))
        tol = float(params.get("length_tol", 1e-9 * diag))
        snapped = snap_to_patches(pts, bfaces, bpatch, out_names, V, F, P, names, set(bl_names), tol)
        if snapped > tol:
            n_core = len(tets) - 3 * len(prisms)
            tets, bfaces, bpatch, capped = drop_flat_caps(pts, tets, n_core, bfaces, bpatch, tol)
            notes.append(f"side wall points put back onto their patch (Netgen's layer growth had moved them "
                         f"off by up to {snapped:.3g} m: the terrain does not meet the side walls at a right angle)"
                         + (f"; {capped} tetrahedra left flat on a side wall by that removed" if capped else ""))
        try:
            layer_info = check_layers(pts, tets, bfaces, bpatch, prisms, names, out_names, bl_names, V, F, P, tol)
        except RuntimeError as exc:
            if snapped > tol:
                hint = "where the terrain meets the side walls it should be flat, see [domain] flat_margin"
                raise RuntimeError(f"{exc} (after putting side wall points back by up to {snapped:.3g} m: "
                                   f"{hint})") from None
            raise
        layer_info.update(side_snap_m=snapped, count=layers, heights_m=thick, total_m=float(sum(thick)),
                          faces=int(len(fd_patch)), edge_segments=int(len(segments[0])))
        hf = layer_info["first_height_m"]
        notes.append(f"{kinds.get(6, 0)} prisms in the layers, split into {3 * kinds.get(6, 0)} tetrahedra; "
                     f"first layer {hf['min']:.4g}..{hf['max']:.4g} m (median {hf['median']:.4g}) from the wall")
    return {
        "points": pts, "tets": tets, "bfaces": bfaces, "bpatch": bpatch, "prisms": prisms,
        "info": {"patch_names": out_names, "element_kinds": kinds, "notes": notes, "layers": layer_info,
                 "seconds": {"build": t_build, "volume": t_volume,
                             "total": time.perf_counter() - t0}},
    }


def save_vol_job(arrays: dict, params: dict) -> dict:
    """Write points/tets/bfaces/bpatch as a Netgen .vol file at params["path"] (runs in a child)."""
    from netgen.meshing import Element3D

    names = list(params["patch_names"])
    pts = np.asarray(arrays["points"], float)
    mesh, pids = _build(pts, np.asarray(arrays["bfaces"], np.int64), np.asarray(arrays["bpatch"], np.int64), names)
    # Netgen's tets are negatively oriented in our convention: swap two nodes
    for t in np.asarray(arrays["tets"], np.int64):
        mesh.Add(Element3D(1, [pids[int(t[0])], pids[int(t[2])], pids[int(t[1])], pids[int(t[3])]]))
    mesh.SetMaterial(1, "fluid")
    mesh.Save(params["path"])
    return {"info": {"points": len(pts), "tets": int(len(arrays["tets"]))}}
