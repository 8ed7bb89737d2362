"""Make the parts of one cluster of touching buildings meet face to face before the union.

LoD2 building parts that share a wall rarely share it exactly: a corner of one part lies a few
micrometres to millimetres off the neighbour's wall (the model's coordinates are rounded to the
millimetre, and the neighbour's wall has no vertex there). On the snap grid such walls are two
different planes crossing at a tiny angle, and the general walk (which merges points only within
precision / 1000) sees slivers micrometres wide between them, where its arrangements disagree
("an edge of the walk's boundary is used by 3 faces", "faces around a non-manifold edge do not
pair up"). :func:`conform_parts` makes such walls coincide exactly, moving nothing by more than
CONFORM (m):

1. Collapsed faces: vertices that placing the parts on the ground (z = 0) made equal are merged,
   repeated points removed and faces left with fewer than 3 points dropped (zero area).
2. T-junctions between parts: a vertex of another part within CONFORM of an edge (and further
   than CONFORM from its ends) is inserted into that edge, in every face using it.
3. Vertical walls are cut at those vertices: a vertical face with such a vertex on its boundary is
   split by the vertical line through it (the new vertex where the line leaves the face, at the
   same x, y, its height rounded to the grid, is inserted into the neighbouring face's edge too).
   The pieces of a wall then have the same corners in x, y as the neighbour's wall, so both lie
   in one vertical plane exactly. Faces the insertions make non-planar (a sloped roof edge given a
   vertex slightly off its line) are split into triangles by the walk.

Vertices: (n,3) float64 metres in the local frame; loops int64 index arrays.
"""
from __future__ import annotations

import math

import numpy as np

from cityseam.core.model import Polyhedron
from cityseam.core.tolerances import Tolerances

CONFORM = 0.01
"""Largest distance (m) of a vertex from a neighbouring part's edge at which it is inserted into
that edge (the parts are taken to share the wall there)."""

__all__ = ["CONFORM", "conform_parts"]


def _key(p, tol: Tolerances) -> tuple:
    return tuple(np.round(np.asarray(p, float) / tol.precision).astype(np.int64).tolist())


class _Part:
    """One polyhedron being edited: vertex list, key -> id, faces as lists of lists of ids."""

    def __init__(self, poly: Polyhedron, tol: Tolerances) -> None:
        self.tol = tol
        self.V: list = []
        self.at: dict = {}
        V = np.asarray(poly.vertices, float).reshape(-1, 3)
        ids = [self.add(p) for p in V]
        self.faces = []
        self.dropped = 0
        for face in poly.faces:
            loops = []
            for k, lp in enumerate(face):
                q = [ids[int(i)] for i in np.asarray(lp, np.int64)]
                q = [a for j, a in enumerate(q) if a != q[j - 1]]
                if len(set(q)) >= 3:
                    loops.append(q)
                elif k == 0:
                    loops = []
                    break
            if loops:
                self.faces.append(loops)
            else:
                self.dropped += 1
        self.cleaned = [[list(lp) for lp in f] for f in self.faces]

    def add(self, p) -> int:
        k = _key(p, self.tol)
        i = self.at.get(k)
        if i is None:
            i = self.at[k] = len(self.V)
            self.V.append(np.asarray(p, float))
        return i

    def edges(self) -> set:
        out = set()
        for face in self.faces:
            for lp in face:
                for j in range(len(lp)):
                    a, b = lp[j], lp[(j + 1) % len(lp)]
                    out.add((min(a, b), max(a, b)))
        return out

    def insert(self, extra: dict) -> None:
        """Insert extra[(a, b)] (ids ordered from a to b, a < b) into every loop's edge a-b, and
        recursively the points inserted into the pieces (a wall cut twice along one edge)."""

        def between(a, b, depth=0):
            mid = extra.get((min(a, b), max(a, b)))
            if not mid or depth > 64:
                return []
            seq = [a] + (mid if a < b else mid[::-1]) + [b]
            out = []
            for x, y in zip(seq[:-1], seq[1:]):
                out += between(x, y, depth + 1)
                if y != b:
                    out.append(y)
            return out

        for face in self.faces:
            for li, lp in enumerate(face):
                out = []
                for j in range(len(lp)):
                    a, b = lp[j], lp[(j + 1) % len(lp)]
                    out.append(a)
                    out += between(a, b)
                face[li] = out

    def polyhedron(self) -> Polyhedron:
        V = np.array(self.V, float).reshape(-1, 3)
        return Polyhedron(vertices=V, faces=[[np.asarray(lp, np.int64) for lp in f] for f in self.faces])


def conform_parts(polys: list[Polyhedron], tol: Tolerances, snap: float = CONFORM) -> tuple[list[Polyhedron], dict]:
    """The cluster's polyhedra (closed, outward, placed) made to meet face to face (see the module
    docstring). Returns (polyhedra, counts: "collapsed_faces", "t_junctions", "wall_cuts")."""
    from scipy.spatial import cKDTree

    parts = [_Part(p, tol) for p in polys]
    counts = {"collapsed_faces": sum(p.dropped for p in parts), "t_junctions": 0, "wall_cuts": 0}
    if len(parts) < 2:
        return [p.polyhedron() for p in parts], counts
    allV = np.concatenate([np.array(p.V).reshape(-1, 3) for p in parts])
    owner = np.concatenate([np.full(len(p.V), k) for k, p in enumerate(parts)])
    tree = cKDTree(allV)
    new_of: list = []
    for k, part in enumerate(parts):
        extra: dict = {}
        new: set = set()
        for a, b in sorted(part.edges()):
            A, B = part.V[a], part.V[b]
            d = B - A
            L = float(np.linalg.norm(d))
            if L <= 2 * snap:
                continue
            near = np.asarray(tree.query_ball_point(0.5 * (A + B), 0.5 * L + snap), np.int64)
            near = near[owner[near] != k]
            if not len(near):
                continue
            Q = allV[near]
            t = (Q - A) @ d / (L * L)
            off = np.linalg.norm(Q - (A + t[:, None] * d), axis=1)
            ok = (off <= snap) & (t * L > snap) & ((1 - t) * L > snap)
            if not ok.any():
                continue
            got = []
            for _t, q in sorted(zip(t[ok].tolist(), Q[ok].tolist())):
                i = part.add(q)
                if i != a and i != b and i not in got:
                    got.append(i)
                    new.add(i)
            if got:
                extra[(a, b)] = got
                counts["t_junctions"] += len(got)
        if extra:
            part.insert(extra)
        new_of.append(new)
    out = []
    counts["reverted"] = 0
    counts["faces_triangulated"] = 0
    for poly, part, new in zip(polys, parts, new_of):
        if new:
            counts["wall_cuts"] += _cut_walls(part, new, tol, snap)
            counts["faces_triangulated"] += _triangulate_bent(part, new)
        if _valid(part, tol):
            out.append(part.polyhedron())
            continue
        counts["reverted"] += 1  # an edit the rules above do not cover: the part without the insertions
        part.faces = part.cleaned
        out.append(part.polyhedron() if _valid(part, tol) else poly)
    return out, counts


def _wall_direction(xy: np.ndarray, snap: float):
    """The unit direction (2,) of a vertical face seen from above (its points (n,2) within snap
    of one line and spread along it), else None."""
    d = xy[:, None, :] - xy[None, :, :]
    L2 = np.einsum("ijk,ijk->ij", d, d)
    i, j = np.unravel_index(int(np.argmax(L2)), L2.shape)
    L = float(np.sqrt(L2[i, j]))
    if L <= 2 * snap:
        return None
    w = (xy[j] - xy[i]) / L
    off = (xy - xy[i]) @ np.array([-w[1], w[0]])
    return w if float(np.abs(off).max()) <= snap else None


def _cut_walls(part: _Part, new: set, tol: Tolerances, snap: float) -> int:
    """Split the part's vertical one-loop faces by the vertical line through each new vertex on
    their boundary; the far end of each cut is inserted at once into every other loop using the
    edge it lies on (a wall split into a rectangle and a gable triangle shares that edge with
    itself). Returns the cuts made."""
    cuts = 0
    faces = part.faces
    k = 0
    while k < len(faces):
        face = faces[k]
        got = _cut_one(part, face, new, tol, snap) if len(face) == 1 else None
        if got is None:
            k += 1
            continue
        pieces, edge, c = got
        faces[k:k + 1] = [[p] for p in pieces]
        cuts += 1
        new.add(c)  # the faces across the cut edge get it too: _triangulate_bent looks at them
        if edge is not None:
            a, b = edge
            for f2 in faces:
                for li, lp in enumerate(f2):
                    n = len(lp)
                    for j in range(n):
                        x, y = lp[j], lp[(j + 1) % n]
                        if (x, y) in ((a, b), (b, a)):
                            f2[li] = lp[:j + 1] + [c] + lp[j + 1:]
                            break
    return cuts


def _cut_one(part: _Part, face, new: set, tol: Tolerances, snap: float):
    """The first cut of a vertical face at a new vertex: (two loops, the cut edge (a, b) or None,
    the far end's id), or None."""
    lp = face[0]
    P = np.array([part.V[i] for i in lp])
    w = _wall_direction(P[:, :2], snap)
    if w is None:
        return None
    s = P[:, :2] @ w
    n = len(lp)
    half = 0.5 * tol.precision
    for j, m in enumerate(lp):
        if m not in new:
            continue
        s0 = s[j]
        # the loop's other crossings of s = s0 (vertices within half a grid step of it count as on it)
        on = [i for i in range(n) if i != j and abs(s[i] - s0) <= half]
        cross = [i for i in range(n) if i != j and (i + 1) % n != j and abs(s[i] - s0) > half
                 and abs(s[(i + 1) % n] - s0) > half and (s[i] - s0) * (s[(i + 1) % n] - s0) < 0]
        if len(on) + len(cross) != 1:
            continue
        edge, c = None, None
        if on:
            jc = on[0]
            if (jc - j) % n in (1, n - 1):
                continue  # already an edge: nothing to cut
            loop = list(lp)
            c = lp[jc]
        else:
            i = cross[0]
            i2 = (i + 1) % n
            r = (s0 - s[i]) / (s[i2] - s[i])
            z = float(np.round((P[i, 2] + r * (P[i2, 2] - P[i, 2])) / tol.precision) * tol.precision)
            c = part.add(np.array([part.V[m][0], part.V[m][1], z]))
            if c in lp:
                continue
            edge = (lp[i], lp[i2])
            loop = lp[:i + 1] + [c] + lp[i + 1:]
            jc = i + 1
            if jc <= j:
                j += 1
        n2 = len(loop)
        l1 = [loop[(j + t) % n2] for t in range((jc - j) % n2 + 1)]
        l2 = [loop[(jc + t) % n2] for t in range((j - jc) % n2 + 1)]
        if len(l1) >= 3 and len(l2) >= 3:
            return [l1, l2], edge, c
    return None


PLANE_EPS = 1e-7
"""A face further than this (m) from its plane is split into triangles here (the walk would split it
too, with ears that may be needles along a row of nearly collinear points)."""


def _triangulate_bent(part: _Part, new: set) -> int:
    """Split the part's one-loop faces with a new vertex that are no longer planar into triangles,
    the fattest ear first (largest smallest angle), so that a row of nearly collinear points on an
    eaves line is fanned to the far side of the face instead of clipped into needles. Returns the
    faces split."""
    out, n_split = [], 0
    for face in part.faces:
        lp = face[0]
        if len(face) != 1 or len(lp) < 4 or not new.intersection(lp):
            out.append(face)
            continue
        P = np.array([part.V[i] for i in lp])
        nv = np.cross(P, np.roll(P, -1, axis=0)).sum(axis=0)
        ln = float(np.linalg.norm(nv))
        if ln == 0:
            out.append(face)
            continue
        n = nv / ln
        d = P @ n
        if float(np.ptp(d)) <= PLANE_EPS:
            out.append(face)
            continue
        tris = _fat_ears(P, n)
        if tris is None:
            out.append(face)
            continue
        out += [[[lp[a], lp[b], lp[c]]] for a, b, c in tris]
        n_split += 1
    part.faces = out
    return n_split


def _fat_ears(P: np.ndarray, n: np.ndarray):
    """Ear clipping of the loop P (k,3) seen along n, the ear with the largest smallest angle
    first; index triples, or None when no ear is found (a loop too bent to project)."""
    a = np.array([1.0, 0, 0]) if abs(n[0]) < 0.9 else np.array([0, 1.0, 0])
    u = np.cross(n, a)
    u /= np.linalg.norm(u)
    v = np.cross(n, u)
    Q = np.stack([P @ u, P @ v], axis=1)
    idx = list(range(len(P)))
    tris = []

    def cross(o, p, q):
        return (p[0] - o[0]) * (q[1] - o[1]) - (p[1] - o[1]) * (q[0] - o[0])

    def min_angle(i, j, k):
        A, B, C = Q[i], Q[j], Q[k]
        out = math.pi
        for x, y, z in ((A, B, C), (B, C, A), (C, A, B)):
            e1, e2 = y - x, z - x
            c = float(e1 @ e2) / max(float(np.linalg.norm(e1) * np.linalg.norm(e2)), 1e-300)
            out = min(out, math.acos(max(-1.0, min(1.0, c))))
        return out

    while len(idx) > 3:
        best = None
        m = len(idx)
        for t in range(m):
            i, j, k = idx[t - 1], idx[t], idx[(t + 1) % m]
            if cross(Q[i], Q[j], Q[k]) <= 0:
                continue  # reflex or flat: not an ear
            tri = (Q[i], Q[j], Q[k])
            if any(cross(tri[0], tri[1], Q[x]) >= 0 and cross(tri[1], tri[2], Q[x]) >= 0
                   and cross(tri[2], tri[0], Q[x]) >= 0 for x in idx if x not in (i, j, k)):
                continue
            ang = min_angle(i, j, k)
            if best is None or ang > best[0]:
                best = (ang, t)
        if best is None:
            return None
        t = best[1]
        tris.append((idx[t - 1], idx[t], idx[(t + 1) % m]))
        del idx[t]
    tris.append(tuple(idx))
    return tris


def _valid(part: _Part, tol: Tolerances) -> bool:
    """Every directed edge used once and its reverse once, no loop with a repeated point, every face
    with an area above precision^2 (m^2)."""
    use: dict = {}
    for face in part.faces:
        nv = np.zeros(3)
        for lp in face:
            if len(set(lp)) != len(lp) or len(lp) < 3:
                return False
            P = np.array([part.V[i] for i in lp])
            nv += np.cross(P, np.roll(P, -1, axis=0)).sum(axis=0)
        if 0.5 * float(np.linalg.norm(nv)) <= tol.precision ** 2:
            return False
        for lp in face:
            for j in range(len(lp)):
                e = (lp[j], lp[(j + 1) % len(lp)])
                use[e] = use.get(e, 0) + 1
    return all(c == 1 and use.get((e[1], e[0])) == 1 for e, c in use.items())
