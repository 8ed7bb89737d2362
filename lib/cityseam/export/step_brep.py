"""A B-rep (OpenCASCADE faces, shells, solids) from a triangulated surface, without sewing.

The triangles are grouped into planar regions (edge-connected, same patch, coplanar within a
tolerance derived from the coordinates' scale); each region becomes one planar face bounded by
its outer loop and its holes. Every B-rep vertex and edge is built once (keyed by its mesh vertex
ids) and the same objects are reused by every face that shares them, so a closed triangulated
surface gives a closed shell directly: no sewing, no ``removeSplitter``.

The numpy part (:func:`planar_regions`, :func:`region_loops`) needs no FreeCAD; the builders
take FreeCAD's ``Part`` module and must run in a process that never imports Netgen
(cityseam.core.child.run_in_child).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from cityseam.core.model import CitySeamError

PLANE_TOL = 1e-11
"""Coplanarity tolerance relative to the coordinates' scale (largest coordinate or extent, >= 1 m):
well above the rounding of coordinates that are coplanar by construction (walls, roofs, sides)."""
OCC_CONFUSION = 1e-7
"""OpenCASCADE's Precision::Confusion (model units): a face's vertices must lie on its plane within it."""


def plane_tolerance(points: np.ndarray) -> float:
    """Distance (m) within which two triangles count as coplanar, from the points' (n,3) scale.

    Capped at a tenth of OpenCASCADE's confusion distance, so that a merged face's vertices lie on
    its plane as OpenCASCADE's checker sees it (a gently sloped terrain must stay faceted).
    """
    p = np.asarray(points, float)
    scale = max(float(np.ptp(p, axis=0).max()) if len(p) else 1.0, float(np.abs(p).max()) if len(p) else 1.0, 1.0)
    return min(PLANE_TOL * scale, 0.1 * OCC_CONFUSION)


def _unit_normals(points, faces):
    t = points[faces]
    n = np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0])
    ln = np.linalg.norm(n, axis=1)
    if np.any(ln <= 0):
        raise CitySeamError(f"STEP B-rep: {int(np.sum(ln <= 0))} degenerate (zero-area) triangle(s)")
    return n / ln[:, None], ln


def planar_regions(points: np.ndarray, faces: np.ndarray, patch: np.ndarray, tol: float | None = None) -> np.ndarray:
    """Region id (m,) int64 per triangle: edge-connected, same patch, coplanar within ``tol`` (m).

    points (n,3) m, faces (m,3) vertex ids, patch (m,) patch ids. A curved surface such as the
    terrain comes out faceted (one region per coplanar group, often per triangle). A component
    whose vertices do not all lie within ``tol`` of its mean plane (slow drift along a gently
    curved surface) is split back into single triangles.
    Region ids are numbered in order of each region's first triangle.
    """
    p = np.asarray(points, float)
    f = np.asarray(faces, np.int64)
    pa = np.asarray(patch, np.int64)
    m = len(f)
    tol = plane_tolerance(p) if tol is None else float(tol)
    n, _ = _unit_normals(p, f)
    d = np.einsum("ij,ij->i", n, p[f[:, 0]])
    # undirected edges shared by exactly two triangles
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    tid = np.tile(np.arange(m), 3)
    key = e[:, 0] * (len(p) + 1) + e[:, 1]
    order = np.argsort(key, kind="stable")
    ks = key[order]
    same = ks[1:] == ks[:-1]
    t1, t2 = tid[order][:-1][same], tid[order][1:][same]
    # the vertices of t2 off t1's plane, and normals nearly equal (same orientation)
    off = np.abs(np.einsum("ij,ikj->ik", n[t1], p[f[t2]]) - d[t1][:, None]).max(axis=1)
    ok = (pa[t1] == pa[t2]) & (off <= tol) & (np.einsum("ij,ij->i", n[t1], n[t2]) > 0.5)
    g = coo_matrix((np.ones(int(ok.sum())), (t1[ok], t2[ok])), shape=(m, m))
    _, comp = connected_components(g, directed=False)
    # verify each component against its mean plane; split the ones that drift
    cnt = np.bincount(comp, minlength=comp.max() + 1)
    multi = cnt[comp] > 1
    if np.any(multi):
        nsum = np.zeros((len(cnt), 3))
        np.add.at(nsum, comp, n)
        nc = nsum / np.linalg.norm(nsum, axis=1)[:, None]
        vert_comp = np.repeat(comp, 3)
        vp = p[f.ravel()]
        dv = np.einsum("ij,ij->i", nc[vert_comp], vp)
        dmean = np.zeros(len(cnt))
        np.add.at(dmean, vert_comp, dv)
        dmean /= 3 * cnt
        dev = np.zeros(len(cnt))
        np.maximum.at(dev, vert_comp, np.abs(dv - dmean[vert_comp]))
        bad = (dev > tol)[comp] & multi
        comp = comp.copy()
        comp[bad] = comp.max() + 1 + np.arange(int(bad.sum()))
    _, first, inv = np.unique(comp, return_index=True, return_inverse=True)
    rank = np.empty(len(first), np.int64)
    rank[np.argsort(first, kind="stable")] = np.arange(len(first))
    return rank[inv.ravel()]


def region_loops(points: np.ndarray, faces: np.ndarray,
                 region: np.ndarray) -> tuple[np.ndarray, list[list[np.ndarray]]]:
    """Boundary loops of every region: (region (m,) possibly refined, loops).

    loops[r] is a list of vertex-id arrays, the outer loop first (counter-clockwise about the
    triangles' normal), then the holes (clockwise). A region whose boundary touches itself at a
    vertex (two loops sharing a vertex) or whose loops cannot be told apart is split into single
    triangles, so the returned ``region`` may have more ids than the one passed in.
    """
    p = np.asarray(points, float)
    f = np.asarray(faces, np.int64)
    region = np.asarray(region, np.int64).copy()
    for _attempt in range(2):
        loops, bad = _loops_once(p, f, region)
        if not bad:
            return region, loops
        split = np.isin(region, np.array(sorted(bad), np.int64))
        region[split] = region.max() + 1 + np.arange(int(split.sum()))
        _, first, inv = np.unique(region, return_index=True, return_inverse=True)
        rank = np.empty(len(first), np.int64)
        rank[np.argsort(first, kind="stable")] = np.arange(len(first))
        region = rank[inv.ravel()]
    raise CitySeamError("STEP B-rep: could not find the boundary loops of single triangles (non-manifold input)")


def _loops_once(p, f, region):
    nv = len(p) + 1
    nreg = int(region.max()) + 1 if len(region) else 0
    a = f.ravel()
    b = f[:, [1, 2, 0]].ravel()
    r = np.repeat(region, 3)
    fwd = (r * nv + a) * nv + b
    rev = (r * nv + b) * nv + a
    boundary = ~np.isin(fwd, rev)
    a, b, r = a[boundary], b[boundary], r[boundary]
    bad: set[int] = set()
    # a vertex starting two boundary half-edges of one region: the boundary touches itself
    start = r * nv + a
    u, c = np.unique(start, return_counts=True)
    bad.update(int(x) for x in np.unique(u[c > 1] // nv))
    n, _ = _unit_normals(p, f)
    nsum = np.zeros((nreg, 3))
    np.add.at(nsum, region, n)
    order = np.lexsort((a, r))
    a, b, r = a[order], b[order], r[order]
    bounds = np.searchsorted(r, np.arange(nreg + 1))
    loops: list[list[np.ndarray]] = [[] for _ in range(nreg)]
    for k in range(nreg):
        if k in bad:
            continue
        ak, bk = a[bounds[k]:bounds[k + 1]].tolist(), b[bounds[k]:bounds[k + 1]].tolist()
        nxt = dict(zip(ak, bk))
        seen: set[int] = set()
        found = []
        for s in ak:
            if s in seen:
                continue
            lp = [s]
            seen.add(s)
            v = nxt[s]
            while v != s:
                if v in seen or v not in nxt:
                    bad.add(k)
                    break
                lp.append(v)
                seen.add(v)
                v = nxt[v]
            if k in bad:
                break
            found.append(np.array(lp, np.int64))
        if k in bad:
            continue
        q = [p[lp] for lp in found]
        area = [float(np.dot(np.cross(x, np.roll(x, -1, axis=0)).sum(axis=0), nsum[k])) for x in q]
        pos = [i for i, s in enumerate(area) if s > 0]
        if len(pos) != 1:
            bad.add(k)
            continue
        loops[k] = [found[pos[0]]] + [found[i] for i in range(len(found)) if i != pos[0]]
    return loops, bad


class BrepBuilder:
    """Builds planar B-rep faces over one vertex array, sharing every vertex and edge between faces."""

    def __init__(self, Part, points: np.ndarray):
        import FreeCAD

        self.Part = Part
        self.V = FreeCAD.Vector
        self.points = np.asarray(points, float)
        self._vertices: dict[int, object] = {}
        self._edges: dict[tuple[int, int], object] = {}

    def vertex(self, i: int):
        v = self._vertices.get(i)
        if v is None:
            v = self._vertices[i] = self.Part.Vertex(self.V(*self.points[i]))
        return v

    def edge(self, i: int, j: int):
        """The edge i -> j: built once as min -> max, reversed when walked the other way."""
        key = (i, j) if i < j else (j, i)
        e = self._edges.get(key)
        if e is None:
            e = self._edges[key] = self.Part.Edge(self.vertex(key[0]), self.vertex(key[1]))
        return e if i < j else e.reversed()

    def wire(self, loop: np.ndarray):
        ids = loop.tolist()
        return self.Part.Wire([self.edge(ids[k], ids[(k + 1) % len(ids)]) for k in range(len(ids))])

    def face(self, loops: list[np.ndarray], normal: np.ndarray):
        """One planar face: outer loop (counter-clockwise about ``normal`` (3,)) then holes."""
        origin = self.points[loops[0][0]]
        plane = self.Part.Plane(self.V(*origin), self.V(*normal))
        return self.Part.Face(plane, [self.wire(lp) for lp in loops])

    def faces(self, faces: np.ndarray, patch: np.ndarray, progress=None) -> tuple[list, np.ndarray]:
        """Planar faces of the triangles ``faces`` (k,3) grouped by :func:`planar_regions`.

        Returns (B-rep faces in region order, region (k,) per triangle).
        """
        f = np.asarray(faces, np.int64)
        region = planar_regions(self.points, f, patch)
        region, loops = region_loops(self.points, f, region)
        n, ln = _unit_normals(self.points, f)
        nsum = np.zeros((len(loops), 3))
        np.add.at(nsum, region, n * ln[:, None])
        nsum /= np.linalg.norm(nsum, axis=1)[:, None]
        out = []
        for k, lp in enumerate(loops):
            out.append(self.face(lp, nsum[k]))
            if progress is not None and k % 2000 == 0:
                progress(k / max(len(loops), 1))
        return out, region


def closed_solid(Part, points: np.ndarray, faces: np.ndarray, patch: np.ndarray, progress=None):
    """A solid (positive volume) from a closed, consistently oriented triangulated surface.

    Returns (solid, number of planar faces). Raises CitySeamError when the shell is not closed or
    the solid not valid.
    """
    bb = BrepBuilder(Part, points)
    fl, _ = bb.faces(faces, patch, progress)
    shell = Part.Shell(fl)
    if not shell.isClosed():
        raise CitySeamError(f"STEP B-rep: the shell of {len(fl)} faces is not closed (open or non-manifold surface)")
    solid = Part.Solid(shell)
    if solid.Volume < 0:
        solid.reverse()
    return solid, len(fl)


def open_edges(faces: np.ndarray) -> np.ndarray:
    """Directed half-edges (k,2) of the triangles ``faces`` (m,3) whose reverse is not among them."""
    f = np.asarray(faces, np.int64)
    he = np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]])
    nv = int(f.max()) + 1 if len(f) else 1
    fwd = he[:, 0] * nv + he[:, 1]
    rev = he[:, 1] * nv + he[:, 0]
    return he[~np.isin(fwd, rev)]


def bottom_cap(points: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Triangles (k,3) closing a building's open walls-and-roof surface along its bottom loops.

    points (n,3) m, faces (m,3) the building's triangles (its patch of the seamless surface, open
    where it stands on the terrain). The bottom loops (outer footprint and courtyards) are
    triangulated in plan (constrained Delaunay, loop vertices only) and oriented so that every loop
    edge is walked once each way: the cap faces out of the building. Raises CitySeamError when the
    loops cannot be triangulated in plan (overlapping in x, y).
    """
    from cityseam.mesh2d.tri2d import cdt, inside

    he = open_edges(faces)
    if not len(he):
        return np.zeros((0, 3), np.int64)
    ids, local = np.unique(he, return_inverse=True)
    local = local.reshape(-1, 2)
    try:
        t = cdt(np.asarray(points, float)[ids, :2], local.astype(np.uintc))
        tri = inside(t)
    except Exception as exc:
        raise CitySeamError(f"the bottom loops of {len(he)} edges cannot be triangulated in plan: {exc}") from None
    cap = ids[tri]
    open_set = {(int(a), int(b)) for a, b in he}
    ce = cap[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 3, 2)
    same = any((int(a), int(b)) in open_set for a, b in ce.reshape(-1, 2))
    return cap[:, ::-1] if same else cap


def surface_bodies(Part, surface) -> tuple[object, list[tuple[str, object]]]:
    """(terrain shell or None, [(building id, solid)]) of a seamless surface (model.Surface).

    Patch "terrain" becomes one open shell of planar (faceted) faces; every patch "building_<id>"
    becomes a solid closed by :func:`bottom_cap`, with positive volume. Other patches are left out.
    Raises CitySeamError naming the building whose solid is not valid.
    """
    v = np.asarray(surface.vertices, float)
    f = np.asarray(surface.faces, np.int64)
    pa = np.asarray(surface.patch, np.int64)
    terrain = None
    if "terrain" in surface.patch_names:
        sel = pa == surface.patch_names.index("terrain")
        if np.any(sel):
            fl, _ = BrepBuilder(Part, v).faces(f[sel], pa[sel])
            terrain = Part.Shell(fl)
    solids = []
    for k, pname in enumerate(surface.patch_names):
        if not pname.startswith("building_") or not np.any(pa == k):
            continue
        bid = pname[len("building_"):]
        bf = f[pa == k]
        try:
            cap = bottom_cap(v, bf)
        except CitySeamError as exc:
            raise CitySeamError(f"building {bid}: {exc}") from None
        allf = np.vstack([bf, cap])
        tag = np.concatenate([np.zeros(len(bf), np.int64), np.ones(len(cap), np.int64)])
        try:
            solid, _ = closed_solid(Part, v, allf, tag)
        except CitySeamError as exc:
            raise CitySeamError(f"building {bid}: {exc}") from None
        if not solid.isValid():
            raise CitySeamError(f"building {bid}: its solid is not valid")
        solids.append((bid, solid))
    return terrain, solids


def write_surface_step(surface, path: str, frame, name: str) -> None:
    """STEP AP214 of the seamless surface: the terrain as a shell "terrain", each building a solid.

    surface: model.Surface with per-building patches "building_<id>" (before close_domain merges
    them). Products are named by the building ids and the root "<name>_surface"; metres, frame and
    time stamp as in cityseam.export.buildings (same post-processing). Needs FreeCAD's Part: call it
    in a process without Netgen (or use :func:`write_surface_step_in_child`). Raises CitySeamError when the
    surface has neither terrain nor buildings; writes nothing then.
    """
    from cityseam.core.occ import part
    from cityseam.export.buildings import write_named_step

    Part = part()
    terrain, solids = surface_bodies(Part, surface)
    if terrain is None and not solids:
        raise CitySeamError(f"{path}: the surface has neither a terrain patch nor building_<id> patches")
    bodies = ([("terrain", terrain)] if terrain is not None else []) + solids
    write_named_step(bodies, path, frame, name, "surface")


def surface_step_job(arrays: dict, params: dict) -> dict:
    """Child side of :func:`write_surface_step` (cityseam.core.child.run_in_child target).

    arrays: vertices (n,3), faces (m,3), patch (m,); params: path, name, patch_names, frame
    (crs_wkt, crs_name, origin, epsg).
    """
    from cityseam.core.model import Frame, Surface

    fr = params["frame"]
    frame = Frame(crs_wkt=fr["crs_wkt"], crs_name=fr["crs_name"], origin=tuple(fr["origin"]), epsg=fr["epsg"])
    surface = Surface(np.asarray(arrays["vertices"], float), np.asarray(arrays["faces"], np.int64),
                      np.asarray(arrays["patch"], np.int64), list(params["patch_names"]))
    write_surface_step(surface, params["path"], frame, params["name"])
    return {"info": {"path": params["path"]}}


def write_surface_step_in_child(surface, path: str, frame, name: str) -> None:
    """:func:`write_surface_step` in a child process, so FreeCAD's OpenCASCADE never meets Netgen's."""
    from cityseam.core.child import run_in_child

    run_in_child("cityseam.export.step_brep:surface_step_job",
                 {"vertices": np.asarray(surface.vertices, float), "faces": np.asarray(surface.faces, np.int64),
                  "patch": np.asarray(surface.patch, np.int64)},
                 {"path": path, "name": name, "patch_names": list(surface.patch_names),
                  "frame": {"crs_wkt": frame.crs_wkt, "crs_name": frame.crs_name, "origin": list(frame.origin),
                            "epsg": frame.epsg}})
