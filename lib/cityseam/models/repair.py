"""Check and repair the solids of a 3D city model, one building part at a time.

Every part's surfaces (rings in the local frame, metres) are checked as val3dity checks a solid,
and the error codes are val3dity's names (the reasons in the report start with them):

* 101 TOO_FEW_POINTS: a ring with fewer than 3 distinct points: dropped (a degenerate face).
* 102 CONSECUTIVE_POINTS_SAME: repeated points (on the snap grid): removed.
* 104 RING_SELF_INTERSECTION: a ring that crosses itself in its plane: not repaired (falls back).
* 203 NON_PLANAR_POLYGON_DISTANCE_PLANE: a face further than PLANARITY from its best-fit plane:
  triangulated (ear clipping in that plane).
* 302 SHELL_NOT_CLOSED: edges used by one face. First every edge is split at the vertices lying on
  it (a T-junction is closed geometrically); holes left whose area is at most MAX_HOLE_SHARE of
  the part's surface area are closed (a face, triangulated when not planar); others fall back.
* 303 NON_MANIFOLD_CASE: an edge of more than two faces: falls back.
* 307 POLYGON_WRONG_ORIENTATION / 308 ALL_POLYGONS_WRONG_ORIENTATION: faces turned so that every
  edge is run both ways, and the shell so that its volume is positive.

Shell self-intersection (306) is not tested here: the general walk that unites the parts
arranges every facet against every other and so never relies on it.

A part that cannot be repaired safely is replaced by its LoD1 prism (:func:`lod1_prism`): its
footprint (the union of its GroundSurfaces, else of its faces' projections) extruded from its
lowest to its highest point. Shapes: vertices (n,3) float64 m; loops int64 index arrays.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from cityseam.core.geometry import face_normal, triangulate_faces
from cityseam.core.model import Polyhedron
from cityseam.core.tolerances import Tolerances

PLANARITY = 0.01
"""Largest distance (m) of a face's points from its best-fit plane before it is triangulated
(val3dity's default planarity tolerance)."""

MAX_HOLE_SHARE = 0.05
"""Largest hole (as a share of the part's surface area) that is closed by a new face."""

CODES = {101: "TOO_FEW_POINTS", 102: "CONSECUTIVE_POINTS_SAME", 104: "RING_SELF_INTERSECTION",
         203: "NON_PLANAR_POLYGON_DISTANCE_PLANE", 301: "TOO_FEW_POLYGONS", 302: "SHELL_NOT_CLOSED",
         303: "NON_MANIFOLD_CASE", 307: "POLYGON_WRONG_ORIENTATION", 308: "ALL_POLYGONS_WRONG_ORIENTATION"}


def code(n: int) -> str:
    """'302 SHELL_NOT_CLOSED' for 302."""
    return f"{n} {CODES[n]}"


class Unrepairable(Exception):
    """A solid that is not repaired safely; the message starts with the val3dity code."""


@dataclass
class Checked:
    """A part checked: the solid (None when it fell back), its repairs, why it fell back, and its
    ground vertices (the indices into solid.vertices of its GroundSurface rings)."""

    solid: Optional[Polyhedron]
    repairs: list[str] = field(default_factory=list)
    failure: str = ""
    ground: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))


def check_part(surfaces: list[list[np.ndarray]], semantics: list[str], tol: Tolerances) -> Checked:
    """Check and repair one part (surfaces: per face its rings (n,3) in the local frame). Returns a
    :class:`Checked` whose solid is closed, 2-manifold and outward, or None with ``failure`` set."""
    repairs: list[str] = []
    try:
        V, faces, sem = _faces_on_grid(surfaces, semantics, tol, repairs)
        faces = _planar(V, faces, repairs)
        faces, V = _closed(V, faces, tol, repairs)
        faces = _oriented(V, faces, repairs)
    except Unrepairable as exc:
        return Checked(None, repairs, str(exc))
    solid = Polyhedron(vertices=V, faces=faces)
    ground = np.unique(np.concatenate([np.concatenate(f) for f, s in zip(faces, sem + [""] * len(faces))
                                       if s == "GroundSurface"] + [np.zeros(0, np.int64)])).astype(np.int64)
    return Checked(solid, repairs, "", ground)


# ---- the steps ----------------------------------------------------------------------------------

def _faces_on_grid(surfaces, semantics, tol: Tolerances, repairs: list):
    """Vertices merged on the snap grid, faces as index loops without repeats (102) or
    degenerate rings (101)."""
    pts = [r for surf in surfaces for r in surf if len(r)]
    if not pts:
        raise Unrepairable(f"{code(301)}: no face")
    allp = np.concatenate(pts)
    key = np.round(allp / tol.precision).astype(np.int64)
    uniq, inv = np.unique(key, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    V = uniq.astype(np.float64) * tol.precision
    faces, sem, at = [], [], 0
    n_rep = n_deg = 0
    for surf, s in zip(surfaces, semantics):
        loops = []
        for k, r in enumerate(surf):
            if not len(r):
                continue
            ids = inv[at:at + len(r)]
            at += len(r)
            keep = ids != np.roll(ids, 1)
            if not keep.all():
                n_rep += int((~keep).sum())
                ids = ids[keep]
            if len(np.unique(ids)) < 3:
                n_deg += 1
                if k == 0:
                    loops = None
                    at += sum(len(x) for x in surf[k + 1:])
                    break
                continue
            loops.append(ids.astype(np.int64))
        if loops:
            faces.append(loops)
            sem.append(s)
    if n_rep:
        repairs.append(f"{code(102)}: {n_rep} repeated points removed")
    if n_deg:
        repairs.append(f"{code(101)}: {n_deg} degenerate rings dropped")
    if len(faces) < 4:
        raise Unrepairable(f"{code(301)}: {len(faces)} faces left (a solid needs at least 4)")
    return V, faces, sem


def _plane_uv(P: np.ndarray, n: np.ndarray):
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    return np.stack([P @ u, P @ np.cross(n, u)], axis=1)


def _planar(V, faces, repairs: list) -> list:
    """Faces further than PLANARITY from their plane triangulated (203); rings that cross
    themselves in their plane are not repaired (104)."""
    import shapely

    out, n_tri = [], 0
    for face in faces:
        allp = V[np.concatenate(face)]
        c = allp.mean(axis=0)
        normal = np.linalg.svd(allp - c, full_matrices=False)[2][-1]
        for loop in face:
            if len(loop) > 3 and not shapely.LinearRing(_plane_uv(V[loop], normal)).is_simple:
                raise Unrepairable(f"{code(104)}: a ring crosses itself")
        n = face_normal(V[face[0]])
        if not np.all(np.isfinite(n)) or np.linalg.norm(n) < 0.5:
            repairs.append(f"{code(101)}: a face without area dropped")
            continue
        if np.max(np.abs((allp - c) @ normal)) > PLANARITY:
            tri = triangulate_faces(V, [face])
            out += [[t] for t in tri]
            n_tri += 1
        else:
            out.append(face)
    if n_tri:
        repairs.append(f"{code(203)}: {n_tri} non-planar faces triangulated")
    return out


def _edges(faces):
    """Directed edges (e,2) of every loop, and the face of each."""
    a, b, of = [], [], []
    for f, face in enumerate(faces):
        for loop in face:
            a.append(loop)
            b.append(np.roll(loop, -1))
            of.append(np.full(len(loop), f))
    return np.stack([np.concatenate(a), np.concatenate(b)], axis=1), np.concatenate(of)


def _split_t_junctions(V, faces, eps: float) -> tuple[list, int]:
    """Every loop's edges split at the vertices lying inside them (within eps m)."""
    from scipy.spatial import cKDTree

    tree = cKDTree(V)
    n_split = 0
    out = []
    for face in faces:
        loops = []
        for loop in face:
            g = []
            for i, a in enumerate(loop.tolist()):
                b = int(loop[(i + 1) % len(loop)])
                g.append(a)
                A, B = V[a], V[b]
                d = B - A
                L = float(np.linalg.norm(d))
                if L <= eps:
                    continue
                near = tree.query_ball_point(0.5 * (A + B), 0.5 * L + eps)
                c = np.array([j for j in near if j != a and j != b], dtype=np.int64)
                if not len(c):
                    continue
                t = (V[c] - A) @ d / (L * L)
                off = np.linalg.norm(V[c] - (A + t[:, None] * d), axis=1)
                ok = (off <= eps) & (t * L > eps) & ((1 - t) * L > eps)
                if ok.any():
                    g += c[ok][np.argsort(t[ok])].tolist()
                    n_split += int(ok.sum())
            loops.append(np.asarray(g, dtype=np.int64))
        out.append(loops)
    return out, n_split


def _closed(V, faces, tol: Tolerances, repairs: list):
    """Faces meeting edge to edge (T-junctions split), non-manifold edges refused (303), small
    holes closed (302)."""
    E, _ = _edges(faces)
    und = np.sort(E, axis=1)
    _, cnt = np.unique(und, axis=0, return_counts=True)
    if np.any(cnt == 1):
        faces, n = _split_t_junctions(V, faces, max(tol.precision, 1e-6))
        if n:
            repairs.append(f"{code(302)}: {n} vertices on neighbouring edges inserted (T-junctions)")
        E, _ = _edges(faces)
        und = np.sort(E, axis=1)
    keys, inv, cnt = np.unique(und, axis=0, return_inverse=True, return_counts=True)
    inv = inv.reshape(-1)
    if np.any(cnt > 2):
        raise Unrepairable(f"{code(303)}: {int(np.sum(cnt > 2))} edges shared by more than two faces")
    once = cnt[inv] == 1
    if not once.any():
        return faces, V
    holes = _loops_of(E[once])
    if holes is None:
        raise Unrepairable(f"{code(302)}: the shell's open edges do not form simple loops")
    total = sum(_loop_area(V, lp[0]) for lp in faces)
    for h in holes:
        if _loop_area(V, h) > MAX_HOLE_SHARE * total:
            raise Unrepairable(f"{code(302)}: a hole of {_loop_area(V, h):.2f} m^2 "
                               f"(more than {MAX_HOLE_SHARE:.0%} of the surface)")
    new = []
    for h in holes:
        face = [h[::-1].copy()]  # the open edges run one way: the new face runs them back
        P = V[h]
        c = P.mean(axis=0)
        normal = np.linalg.svd(P - c, full_matrices=False)[2][-1]
        if np.max(np.abs((P - c) @ normal)) > PLANARITY and len(h) > 3:
            new += [[t] for t in triangulate_faces(V, [face])]
        else:
            new.append(face)
    repairs.append(f"{code(302)}: {len(holes)} holes closed")
    return faces + new, V


def _loop_area(V, loop) -> float:
    n = face_normal(V[loop])
    P = V[loop]
    return 0.5 * abs(float(np.dot(np.sum(np.cross(P, np.roll(P, -1, axis=0)), axis=0), n)))


def _loops_of(E: np.ndarray) -> Optional[list]:
    """The directed edges (e,2) chained into loops (each vertex starting one edge), or None."""
    nxt = {}
    for a, b in E.tolist():
        if a in nxt:
            return None
        nxt[a] = b
    loops, seen = [], set()
    for s in list(nxt):
        if s in seen:
            continue
        lp, v = [], s
        while v not in seen:
            if v not in nxt:
                return None
            seen.add(v)
            lp.append(v)
            v = nxt[v]
        if v != s or len(lp) < 3:
            return None
        loops.append(np.asarray(lp, dtype=np.int64))
    return loops


def _oriented(V, faces, repairs: list) -> list:
    """Faces turned to run every edge both ways (307), each shell turned outward (308)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    E, of = _edges(faces)
    und = np.sort(E, axis=1)
    _, inv = np.unique(und, axis=0, return_inverse=True)
    inv = inv.reshape(-1)
    order = np.argsort(inv, kind="stable")
    pairs = order.reshape(-1, 2)  # every edge twice (checked by _closed)
    fa, fb = of[pairs[:, 0]], of[pairs[:, 1]]
    same = E[pairs[:, 0], 0] == E[pairs[:, 1], 0]  # both faces run the edge the same way
    nf = len(faces)
    adj = [[] for _ in range(nf)]
    for x, y, s in zip(fa.tolist(), fb.tolist(), same.tolist()):
        adj[x].append((y, s))
        adj[y].append((x, s))
    flip = np.full(nf, -1)
    for s0 in range(nf):
        if flip[s0] >= 0:
            continue
        flip[s0] = 0
        stack = [s0]
        while stack:
            f = stack.pop()
            for g, s in adj[f]:
                want = flip[f] ^ int(s)
                if flip[g] < 0:
                    flip[g] = want
                    stack.append(g)
                elif flip[g] != want:
                    raise Unrepairable(f"{code(307)}: the faces cannot be oriented consistently (non-orientable)")
    faces = [[lp[::-1].copy() for lp in face] if flip[f] else face for f, face in enumerate(faces)]
    _, comp = connected_components(coo_matrix((np.ones(len(fa)), (fa, fb)), shape=(nf, nf)), directed=False)
    tri = [triangulate_faces(V, [face]) for face in faces]
    vol = np.zeros(comp.max() + 1)
    for f, t in enumerate(tri):
        if len(t):
            a, b, c = V[t[:, 0]], V[t[:, 1]], V[t[:, 2]]
            vol[comp[f]] += float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum()) / 6.0
    if np.any(np.abs(vol) < 1e-9):
        raise Unrepairable(f"{code(301)}: a shell without volume")
    neg = vol < 0
    changed = flip.astype(bool) ^ neg[comp]  # faces whose orientation differs from the input's
    faces = [[lp[::-1].copy() for lp in face] if neg[comp[f]] else face for f, face in enumerate(faces)]
    if changed.all():
        repairs.append(f"{code(308)}: every face turned (the shell was inside out)")
    elif changed.any():
        repairs.append(f"{code(307)}: {int(changed.sum())} of {nf} faces turned")
    return faces


# ---- the fallback -------------------------------------------------------------------------------

def part_footprint(surfaces: list[list[np.ndarray]], semantics: list[str], tol: Tolerances):
    """The part's footprint as a shapely (Multi)Polygon: the union of its GroundSurfaces, else of
    its faces' projections; None when it has no area."""
    import shapely

    def polys(which):
        out = []
        for surf, s in zip(surfaces, semantics):
            if which(s) and surf and len(surf[0]) >= 3:
                p = shapely.Polygon(surf[0][:, :2], [h[:, :2] for h in surf[1:] if len(h) >= 3])
                out.append(shapely.make_valid(p))
        return out

    geom = None
    for which in (lambda s: s == "GroundSurface", lambda s: True):
        ps = polys(which)
        if ps:
            geom = shapely.union_all(ps).buffer(0)
            geom = shapely.set_precision(geom, tol.precision)
            if geom.area > tol.min_area:
                break
    if geom is None or geom.is_empty or geom.area <= tol.min_area:
        return None
    return geom


def lod1_prism(geom, z_lo: float, z_hi: float, tol: Tolerances) -> list[Polyhedron]:
    """The prisms of a footprint (shapely (Multi)Polygon, local frame) from z_lo to z_hi (m)."""
    import shapely

    from cityseam.core.model import Footprint
    from cityseam.union.solids import prism

    out = []
    for k, p in enumerate(getattr(geom, "geoms", [geom])):
        if p.geom_type != "Polygon" or p.area <= tol.min_area:
            continue
        p = shapely.geometry.polygon.orient(p.simplify(tol.precision), 1.0)
        shell = np.asarray(p.exterior.coords)[:-1, :2]
        holes = [np.asarray(h.coords)[:-1, :2] for h in p.interiors]
        fp = Footprint(fid=f"prism{k}", building_id="", shell=shell, holes=holes, base=0.0, top=z_hi - z_lo, part=k)
        poly = prism(fp, z_lo)
        out.append(poly)
    return out
