"""Gmsh (HXT) volume meshing that runs in a child process (see :func:`cityseam.core.child.run_in_child`).

The second volume-mesh engine beside :mod:`cityseam.volume.netgen_job`, with the same contract. Gmsh keeps
global state (one model, options, a logger) and must never be imported in the FreeCAD process:
only this child job imports it. The parent side is :mod:`cityseam.volume.mesh`.

:func:`mesh_job`
    in:  vertices (n,3) float64 m, faces (m,3) int64 (outward from the fluid), patch (m,) int64;
         params: patch_names, sizes {patch name: h (m)}, max_size, grading, threads,
         optimize_threshold (HXT quality threshold, default 0.3), relocate (bool, Gmsh's
         Relocate3D pass), repair_below (deg; tets below it are re-tetrahedralised locally by
         :func:`repair_slivers`, 0 = off), size_factor (Gmsh's Mesh.MeshSizeFactor, default 1).
    out: points (p,3) float64 (the first n are the input vertices, unchanged), tets (k,4) int64
         positive volume, bfaces (m,3) int64 = the input faces, bpatch (m,) int64 = the input patch;
         info: patch_names, element_kinds, notes, seconds, repaired (the sliver repair's report).

How the boundary is kept: each patch is one discrete surface holding its triangles as they are
(no remeshing); the fluid is a volume bounded by their surface loop. After meshing the job checks
that Gmsh's boundary triangles per patch are the input ones and that the faces used by one tet only
are exactly the input triangles, so the exports' patches are the closed surface's.

The size field: Gmsh's HXT sizes grow from the boundary triangles (MeshSizeExtendFromBoundary),
bounded by ``max_size``, and a background field limits them near the walls: for each patch with a
size h (buildings, terrain) a Threshold on the distance d to that patch gives h + grading * d up to
``max_size`` (the growth rule Netgen's grading follows). HXT's edges come out longer than
Netgen's for the same sizes, so it makes fewer tets (bench/README.md compares the two on OKC).

Quality: HXT optimises the tets below ``optimize_threshold`` (Gmsh's quality measure), Relocate3D
moves interior nodes, and :func:`repair_slivers` removes what is left below ``repair_below`` where
it can. A tet whose four vertices are all on the (fixed) boundary and whose cavity has no room for
a good Steiner point stays: those sit where the surface has a very short edge among long ones.
"""
from __future__ import annotations

import time

import numpy as np

from cityseam.core.child import report_progress
from cityseam.core.geometry import TET_FACES


def _volumes6(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    a, b, c, d = (points[tets[:, i]] for i in range(4))
    return np.einsum("ij,ij->i", np.cross(b - a, c - a), d - a)


def face_keys(faces: np.ndarray, n_points: int) -> np.ndarray:
    """One sortable key per unoriented triangle of faces (k,3) with vertex ids < n_points.

    int64 (three 21-bit ids) below 2^21 points, else a structured (i8, i8, i8) record; equal keys
    mean the same three vertices.
    """
    s = np.sort(np.asarray(faces, np.int64).reshape(-1, 3), axis=1)
    if n_points < 2 ** 21:
        return (s[:, 0] << 42) | (s[:, 1] << 21) | s[:, 2]
    return np.ascontiguousarray(s).view([("a", "i8"), ("b", "i8"), ("c", "i8")]).ravel()


def free_faces(tets: np.ndarray, n_points: int) -> np.ndarray:
    """Keys (see :func:`face_keys`) of the faces used by exactly one tet of tets (k,4), sorted."""
    keys = face_keys(tets[:, TET_FACES].reshape(-1, 3), n_points)
    keys.sort()
    first = np.ones(len(keys), bool)
    first[1:] = keys[1:] != keys[:-1]
    starts = np.flatnonzero(first)
    counts = np.diff(np.append(starts, len(keys)))
    if counts.max(initial=1) > 2:
        raise RuntimeError(f"the volume mesh is not conforming: a face is shared by {counts.max()} tetrahedra")
    return keys[starts[counts == 1]]


def _min_dihedral_xyz(p0, p1, p2, p3) -> np.ndarray:
    """Smallest dihedral angle (deg) of tets given by corner coordinates (..., 3); 0 if not positive."""
    p = (p0, p1, p2, p3)
    normals = []
    for f in TET_FACES:
        nrm = np.cross(p[f[1]] - p[f[0]], p[f[2]] - p[f[0]])
        normals.append(nrm / np.maximum(np.linalg.norm(nrm, axis=-1, keepdims=True), 1e-300))
    worst = np.full(p0.shape[:-1], 180.0)
    for i in range(4):
        for j in range(i + 1, 4):
            cosang = np.clip(np.einsum("...j,...j->...", normals[i], normals[j]), -1.0, 1.0)
            worst = np.minimum(worst, 180.0 - np.degrees(np.arccos(cosang)))
    vol6 = np.einsum("...j,...j->...", np.cross(p1 - p0, p2 - p0), p3 - p0)
    return np.where(vol6 > 0, worst, 0.0)


def min_dihedral(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Smallest dihedral angle (k,) in degrees of each tet (k,4); 0 for flat or inverted ones."""
    return _min_dihedral_xyz(*(points[tets[:, i]] for i in range(4)))


def _star_quality(pts: np.ndarray, faces: np.ndarray, cand: np.ndarray) -> np.ndarray:
    """Min dihedral (c,) of the star joining each candidate point cand (c,3) to the outward faces (f,3)."""
    a, b, c = (pts[faces[:, i]][None, :, :] for i in (0, 2, 1))  # (x, z, y, p) is positive inside
    return _min_dihedral_xyz(a, b, c, np.broadcast_to(cand[:, None, :], (len(cand), len(faces), 3))).min(axis=1)


def _kernel_centre(pts: np.ndarray, faces: np.ndarray):
    """(x (3,), r): the point deepest inside all outward faces (f,3) of a cavity (Chebyshev centre
    of its kernel: every face plane at least r away); r <= 0 when the cavity is not star-shaped."""
    from scipy.optimize import linprog

    a, b, c = (pts[faces[:, i]] for i in range(3))
    n = np.cross(b - a, c - a)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    scale = np.abs(a).max() or 1.0
    origin = a.mean(axis=0)
    # max r  s.t.  n.(x - origin) + r <= n.(a - origin); the cap keeps the LP bounded
    res = linprog(c=[0, 0, 0, -1], A_ub=np.column_stack([n, np.ones(len(n))]),
                  b_ub=np.einsum("ij,ij->i", n, a - origin), bounds=[(None, None)] * 3 + [(None, scale)],
                  method="highs")
    if res.status != 0:
        return origin, 0.0
    return origin + res.x[:3], float(res.x[3])


class _Adjacency:
    """Face neighbours of the tets (k,4): nb[t, i] = the tet across the face opposite vertex i, or -1."""

    def __init__(self, tets: np.ndarray, n_points: int):
        keys = face_keys(tets[:, TET_FACES].reshape(-1, 3), n_points)
        order = np.argsort(keys, kind="stable")
        ks = keys[order]
        same = ks[1:] == ks[:-1]
        nb = np.full(len(keys), -1, np.int64)
        i = np.flatnonzero(same)
        nb[order[i]] = order[i + 1] // 4
        nb[order[i + 1]] = order[i] // 4
        self.nb = nb.reshape(-1, 4)


def _cavity_faces(tets: np.ndarray, cav: np.ndarray, n_points: int, may_lose=()):
    """Outward boundary faces (f,3) of the tets cav, or None if the cavity would lose a vertex not in may_lose."""
    fa = tets[cav][:, TET_FACES].reshape(-1, 3)
    keys = face_keys(fa, n_points)
    _, inv, cnt = np.unique(keys, return_inverse=True, return_counts=True)
    bf = fa[cnt[inv] == 1]
    lost = np.setdiff1d(tets[cav], bf)
    if len(np.setdiff1d(lost, may_lose)):
        return None
    return bf


def _best_point(pts, bf, start, rng, seeds):
    """The point (3,) in the kernel of the cavity faces bf (f,3) maximising the star's smallest
    dihedral, and that angle (deg); (None, 0) if the cavity is not star-shaped."""
    centre, r = _kernel_centre(pts, bf)
    if r <= 0:
        return None, 0.0
    cand = np.vstack([centre, seeds, centre + rng.normal(size=(64, 3)) * r] + ([start] if start is not None else []))
    q = _star_quality(pts, bf, cand)
    k = int(q.argmax())
    x, qx = cand[k], float(q[k])
    r = 2.0 * r
    for _ in range(12):
        trial = x + rng.normal(size=(64, 3)) * r
        qt = _star_quality(pts, bf, trial)
        k = int(qt.argmax())
        if qt[k] > qx:
            x, qx = trial[k], float(qt[k])
        else:
            r *= 0.5
    return x, qx


def repair_slivers(points: np.ndarray, tets: np.ndarray, n_fixed: int, below: float, rounds: int = 3,
                   seed: int = 0):
    """Improve the tets with a dihedral angle below ``below`` (deg) by local re-tetrahedralisation.

    points (p,3) m, tets (k,4) positive; the first n_fixed points (the boundary) never move. For
    each bad tet, worst first, two kinds of cavity are tried, each re-filled as a star from one
    point placed where the star's smallest dihedral is largest (kernel centre by LP, then a random
    search): (1) the ball of one of its interior vertices (that vertex moves: optimisation-based
    smoothing), (2) the tet with its face neighbours, then two rings of them (a new Steiner point:
    the slivers whose four vertices are all on the fixed boundary). A cavity's outer faces stay as
    they are, so the boundary triangles and the volume do not change; a cavity is replaced only if
    its worst angle gets better. Returns (points (p',3), tets (k',4), report dict).
    """
    rng = np.random.default_rng(seed)
    pts = np.array(points, float)
    tets = np.asarray(tets, np.int64)
    md = min_dihedral(pts, tets)
    report = {"below_deg": below, "found": int((md < below).sum()), "moved_points": 0, "new_points": 0,
              "before_min_deg": float(md.min()) if len(md) else None}
    for _ in range(rounds):
        bad = np.flatnonzero(md < below)
        if len(bad) == 0:
            break
        adj = _Adjacency(tets, len(pts) + len(bad))
        order = np.argsort(tets.ravel(), kind="stable")
        starts = np.searchsorted(tets.ravel()[order], np.arange(len(pts) + 1))
        taken = np.zeros(len(tets), bool)
        new_pts, new_tets, dead, moved = [], [], [], 0
        for t in bad[np.argsort(md[bad])]:
            if taken[t]:
                continue
            tries = [(cav, int(v)) for v in tets[t] if v >= n_fixed
                     for cav in [order[starts[v]:starts[v + 1]] // 4]]
            ring1 = np.unique(np.append(adj.nb[t][adj.nb[t] >= 0], t))
            ring2 = np.unique(np.append(adj.nb[ring1].ravel(), ring1))
            tries += [(ring1, -1), (ring2[ring2 >= 0], -1)]
            best = None
            for cav, v in tries:
                if taken[cav].any():
                    continue
                bf = _cavity_faces(tets, cav, len(pts), may_lose=[v] if v >= 0 else [])
                if bf is None or (v >= 0 and (bf == v).any()):
                    continue
                old = md[cav].min()
                x, qx = _best_point(pts, bf, pts[v] if v >= 0 else None, rng,
                                    rng.dirichlet(np.ones(4), 64) @ pts[tets[t]])
                if x is not None and qx > old and (best is None or qx > best[0]):
                    best = (qx, cav, bf, x, v)
                if best is not None and best[0] >= below:
                    break
            if best is None:
                continue
            qx, cav, bf, x, v = best
            if v >= 0:
                pts[v] = x
                pid = v
                moved += 1
            else:
                pid = len(pts) + len(new_pts)
                new_pts.append(x)
            new_tets.append(np.column_stack([bf[:, 0], bf[:, 2], bf[:, 1], np.full(len(bf), pid)]))
            dead.append(cav)
            taken[cav] = True
        if not new_tets:
            break
        keep = np.ones(len(tets), bool)
        keep[np.concatenate(dead)] = False
        add = np.vstack(new_tets)
        if new_pts:
            pts = np.vstack([pts, np.array(new_pts)])
        tets = np.vstack([tets[keep], add])
        md = np.concatenate([md[keep], min_dihedral(pts, add)])
        report["new_points"] += len(new_pts)
        report["moved_points"] += moved
    report["after_min_deg"] = float(md.min()) if len(md) else None
    report["left"] = int((md < below).sum())
    return pts, tets, report


def _build(gmsh, V, F, P, names):
    """One discrete surface per patch (tags 1..K) with the given triangles; volume 1 inside them."""
    n = len(V)
    # each node belongs to one entity in Gmsh: the first patch that uses it
    owner = np.full(n, -1, np.int64)
    for k in range(len(names)):
        ids = np.unique(F[P == k])
        ids = ids[owner[ids] < 0]
        owner[ids] = k
    if (owner < 0).any():
        raise RuntimeError(f"{int((owner < 0).sum())} vertices are used by no triangle")
    for k in range(len(names)):
        gmsh.model.addDiscreteEntity(2, k + 1)
        gmsh.model.setEntityName(2, k + 1, names[k])
        ids = np.flatnonzero(owner == k)
        gmsh.model.mesh.addNodes(2, k + 1, ids + 1, V[ids].ravel())
    for k in range(len(names)):
        fk = F[P == k]
        if len(fk):
            gmsh.model.mesh.addElementsByType(k + 1, 2, [], (fk + 1).ravel())
    loop = gmsh.model.geo.addSurfaceLoop([k + 1 for k in range(len(names)) if (P == k).any()])
    gmsh.model.geo.addVolume([loop], 1)
    gmsh.model.geo.synchronize()


def _size_field(gmsh, names, sizes, maxh, grading):
    """Background field min over size classes of (h + grading * distance to those patches); field count."""
    by_size: dict[float, list[int]] = {}
    for k, name in enumerate(names):
        h = sizes.get(name)
        if h is not None and float(h) < maxh:
            by_size.setdefault(float(h), []).append(k + 1)
    fields = []
    for h, surfs in sorted(by_size.items()):
        d = gmsh.model.mesh.field.add("Distance")
        gmsh.model.mesh.field.setNumbers(d, "SurfacesList", surfs)
        t = gmsh.model.mesh.field.add("Threshold")
        gmsh.model.mesh.field.setNumber(t, "InField", d)
        gmsh.model.mesh.field.setNumber(t, "SizeMin", h)
        gmsh.model.mesh.field.setNumber(t, "SizeMax", maxh)
        gmsh.model.mesh.field.setNumber(t, "DistMin", 0.0)
        gmsh.model.mesh.field.setNumber(t, "DistMax", (maxh - h) / max(grading, 1e-3))
        fields.append(t)
    if not fields:
        return 0
    m = gmsh.model.mesh.field.add("Min")
    gmsh.model.mesh.field.setNumbers(m, "FieldsList", fields)
    gmsh.model.mesh.field.setAsBackgroundMesh(m)
    return len(fields)


def _extract(gmsh, n_in):
    """(points (p,3), tets (k,4) int64 0-based, {patch tag: triangles (t,3) 0-based})."""
    tags, coords, _ = gmsh.model.mesh.getNodes()
    tags = np.asarray(tags, np.int64)
    order = np.argsort(tags)
    tags = tags[order]
    pts = np.asarray(coords, float).reshape(-1, 3)[order]
    if len(tags) < n_in or not np.array_equal(tags[:n_in], np.arange(1, n_in + 1)):
        raise RuntimeError("Gmsh renumbered the boundary nodes")
    index = np.full(int(tags[-1]) + 1, -1, np.int64)
    index[tags] = np.arange(len(tags))
    types, _, enodes = gmsh.model.mesh.getElements(3)
    kinds = {}
    tets = np.zeros((0, 4), np.int64)
    for t, nodes in zip(types, enodes):
        _, _, _, nn, _, _ = gmsh.model.mesh.getElementProperties(t)
        kinds[int(nn)] = kinds.get(int(nn), 0) + len(nodes) // nn
        if t == 4:
            tets = index[np.asarray(nodes, np.int64).reshape(-1, 4)]
    if set(kinds) - {4}:
        raise RuntimeError(f"Gmsh produced volume elements other than 4-node tetrahedra: {kinds}")
    tris = {}
    for _, tag in gmsh.model.getEntities(2):
        _, tn = gmsh.model.mesh.getElementsByType(2, tag)
        tris[tag] = index[np.asarray(tn, np.int64).reshape(-1, 3)]
    return pts, tets, tris, kinds


def mesh_job(arrays: dict, params: dict) -> dict:
    """Volume-mesh a closed, outward-oriented triangle surface with Gmsh's HXT (runs in a child process)."""
    import gmsh

    t0 = time.perf_counter()
    V = np.asarray(arrays["vertices"], float)
    F = np.asarray(arrays["faces"], np.int64)
    P = np.asarray(arrays["patch"], np.int64)
    names = list(params["patch_names"])
    maxh = float(params["max_size"])
    grading = float(params["grading"])
    threads = int(params.get("threads", 1))
    notes: list[str] = []
    gmsh.initialize(["cityseam"], readConfigFiles=False, run=False, interruptible=False)
    try:
        gmsh.option.setNumber("General.Terminal", 0)
        gmsh.option.setNumber("General.Verbosity", 2)  # errors and warnings into the logger
        gmsh.logger.start()
        gmsh.option.setNumber("General.NumThreads", threads)
        gmsh.option.setNumber("Mesh.MaxNumThreads3D", threads)
        gmsh.option.setNumber("Mesh.Algorithm3D", 10)  # HXT
        gmsh.option.setNumber("Mesh.MeshSizeMax", maxh)
        gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
        gmsh.option.setNumber("Mesh.Renumber", 0)  # keep node tags 1..n = the input vertices
        gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 1)
        gmsh.option.setNumber("Mesh.MeshSizeFactor", float(params.get("size_factor", 1.0)))
        gmsh.option.setNumber("Mesh.Optimize", 1)
        gmsh.option.setNumber("Mesh.OptimizeThreshold", float(params.get("optimize_threshold", 0.3)))
        gmsh.model.add("cityseam")
        report_progress(0.02, f"Gmsh: building the surface ({len(F)} triangles)")
        _build(gmsh, V, F, P, names)
        nfields = _size_field(gmsh, names, params.get("sizes", {}), maxh, grading)
        t_build = time.perf_counter() - t0
        report_progress(0.1, f"Gmsh: size field set ({nfields} size classes), meshing the volume with HXT "
                             f"({threads} thread{'s' if threads > 1 else ''})")
        t1 = time.perf_counter()
        try:
            gmsh.model.mesh.generate(3)
        except Exception as exc:  # gmsh raises Exception(last error)
            raise RuntimeError(f"Gmsh HXT volume meshing failed: {exc}; log: "
                               + " | ".join(gmsh.logger.get()[-10:])) from exc
        t_volume = time.perf_counter() - t1
        t_relocate = 0.0
        if params.get("relocate", True):
            report_progress(0.8, "Gmsh: relocating interior nodes (Relocate3D)")
            t2 = time.perf_counter()
            gmsh.model.mesh.optimize("Relocate3D")
            t_relocate = time.perf_counter() - t2
        pts, tets, tris, kinds = _extract(gmsh, len(V))
        log = [ln for ln in gmsh.logger.get() if ln.startswith(("Warning", "Error"))]
        notes += log[-5:]
    finally:
        gmsh.logger.stop()
        gmsh.finalize()
    report_progress(0.9, f"Gmsh: {len(tets)} tetrahedra, checking them")
    if len(tets) == 0:
        raise RuntimeError("Gmsh produced no tetrahedra (is the surface closed and outward oriented?)")
    moved = np.abs(pts[:len(V)] - V).max(axis=1)
    if moved.max() > 0:
        i = int(moved.argmax())
        raise RuntimeError(f"Gmsh moved {int((moved > 0).sum())} boundary nodes (e.g. {i} by {moved[i]:.3g} m)")
    vol6 = _volumes6(pts, tets)
    if (vol6 < 0).all():
        tets = tets[:, [0, 2, 1, 3]]
        vol6 = -vol6
    if (vol6 <= 0).any():
        raise RuntimeError(f"Gmsh returned {int((vol6 <= 0).sum())} inverted or flat tetrahedra")
    # the boundary: Gmsh's triangles per patch are the input ones, and they are the mesh's free faces
    n = len(pts)
    for k, name in enumerate(names):
        got = np.sort(face_keys(tris.get(k + 1, np.zeros((0, 3), np.int64)), n))
        want = np.sort(face_keys(F[P == k], n))
        if not np.array_equal(got, want):
            raise RuntimeError(f"Gmsh changed the boundary triangles of patch {name!r} "
                               f"({len(got)} triangles, {len(want)} given)")
    want_faces = np.sort(face_keys(F, n))
    if not np.array_equal(free_faces(tets, n), want_faces):
        raise RuntimeError("the tetrahedra's boundary is not the given closed surface")
    below = float(params.get("repair_below", 0.0))
    repaired = None
    t_repair = 0.0
    if below > 0:
        report_progress(0.95, f"Gmsh: repairing tetrahedra below {below:g} deg")
        t3 = time.perf_counter()
        pts, tets, repaired = repair_slivers(pts, tets, len(V), below)
        t_repair = time.perf_counter() - t3
        if repaired["found"]:
            notes.append(f"{repaired['found']} tetrahedra below {below:g} deg: {repaired['moved_points']} nodes moved, "
                         f"{repaired['new_points']} added, {repaired['left']} left (smallest angle "
                         f"{repaired['before_min_deg']:.1f} -> {repaired['after_min_deg']:.1f} deg)")
        n = len(pts)
        if (_volumes6(pts, tets) <= 0).any() or not np.array_equal(free_faces(tets, n), np.sort(face_keys(F, n))):
            raise RuntimeError("the sliver repair broke the mesh (a bug): set repair_below = 0")
    return {
        "points": pts, "tets": tets, "bfaces": F, "bpatch": P,
        "info": {"patch_names": names, "element_kinds": {4: int(len(tets))}, "notes": notes,
                 **({"repaired": repaired} if repaired is not None else {}),
                 "seconds": {"build": t_build, "volume": t_volume, "relocate": t_relocate, "repair": t_repair,
                             "total": time.perf_counter() - t0}},
    }
