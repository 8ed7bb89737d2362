"""Conforming triangles of the union walks' planar faces, and the polyhedron type the walks return.

The walks (:mod:`.walk3d` for vertical prisms, :mod:`.walk3d_general` for any planar facets) return
shells whose faces are planar polygons with holes, merged across coplanar neighbours; their loops
keep every vertex where another face's corner meets an edge. A triangulation that skipped such a
vertex would leave a T-junction in the shell's triangles: :func:`triangulate_checked` uses every
face vertex (earcut, checked per face; a constrained Delaunay triangulation where earcut makes a
zero-area triangle, a tiny jitter where it drops a vertex), and :class:`WalkPolyhedron` is a
Polyhedron whose triangles come from it. Units: the vertices' own (metres).
"""
from __future__ import annotations

import numpy as np

from cityseam.core.geometry import triangulate_faces
from cityseam.core.model import Polyhedron

from .walk2d import WalkError

__all__ = ["WalkPolyhedron", "triangulate_checked"]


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


def _flat(vertices: np.ndarray, tri: np.ndarray) -> np.ndarray:
    """(m,) True for triangles whose height is below 1e-10 of their longest edge (collinear corners)."""
    a, b, c = vertices[tri[:, 0]], vertices[tri[:, 1]], vertices[tri[:, 2]]
    area2 = np.linalg.norm(np.cross(b - a, c - a), axis=1)
    longest = np.max([np.linalg.norm(b - a, axis=1), np.linalg.norm(c - b, axis=1),
                      np.linalg.norm(a - c, axis=1)], axis=0)
    return area2 <= 1e-10 * longest ** 2


def _cdt_face(vertices: np.ndarray, face) -> np.ndarray:
    """Outward triangles of one planar face by a constrained Delaunay triangulation of its loops
    (cityseam.mesh2d.tri2d's CDT) in the face's plane; an empty array when the CDT refuses the loops."""
    from cityseam.core.geometry import _plane_basis, face_normal
    from cityseam.mesh2d.tri2d import MeshError, cdt, inside

    loops = [np.asarray(lp, np.int64) for lp in face]
    idx = np.concatenate(loops)
    u, v = _plane_basis(face_normal(vertices[loops[0]]))
    pts = vertices[idx]
    uv = np.stack([pts @ u, pts @ v], axis=1)
    uv -= uv.mean(axis=0)
    starts = np.cumsum([0] + [len(lp) for lp in loops])
    local = np.arange(len(idx))
    edges = np.concatenate([np.column_stack([local[s0:s1], np.roll(local[s0:s1], -1)])
                            for s0, s1 in zip(starts[:-1], starts[1:])])
    try:
        t = cdt(uv, edges)
    except MeshError:
        return np.zeros((0, 3), np.int64)
    if t.vertices_count() != len(idx) + 3:  # duplicate points were merged
        return np.zeros((0, 3), np.int64)
    tri = inside(t)
    a, b, c = uv[tri[:, 0]], uv[tri[:, 1]], uv[tri[:, 2]]
    cr = (b[:, 0] - a[:, 0]) * (c[:, 1] - a[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - a[:, 0])
    tri = np.where((cr < 0)[:, None], tri[:, [0, 2, 1]], tri)  # counter-clockwise about the normal
    return idx[tri]


def triangulate_checked(vertices: np.ndarray, faces) -> np.ndarray:
    """(m,3) int64 outward triangles of planar faces with holes, conforming to every face vertex.

    Uses cityseam.core.geometry.triangulate_faces (earcut) and checks each face: earcut drops a vertex
    that falls in line with a hole bridge (a hole edge collinear with an outer edge, common on
    city roofs), leaving a T-junction. Such a face is triangulated again with its vertices moved
    by a tiny deterministic jitter (1e-7 of its size) so that nothing is exactly collinear; the
    triangles then use every vertex. Raises WalkError if a face still fails.
    """
    import mapbox_earcut as earcut

    from cityseam.core.geometry import _plane_basis, face_normal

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
                # |c1|, |c3|: twice the areas of the fan's triangles (0,1,2), (2,3,0); not flat
                # (as _flat: height above 1e-10 of the longest edge; a corner merely rounded off
                # its neighbours' line is convex but flat)
                d = p[[1, 2, 3, 0, 2]] - p[[0, 1, 2, 3, 0]]
                l2 = float(np.einsum("ij,ij->i", d, d).max())
                if min(c1 @ c1, c3 @ c3) > 1e-20 * l2 * l2:
                    out.append(np.array([[q[0], q[1], q[2]], [q[0], q[2], q[3]]], np.int64))
                    continue
        tri = triangulate_faces(vertices, [face])
        if _face_ok(tri, face) and _flat(vertices, tri).any():
            # earcut cut an ear through a vertex lying on the line of its neighbours (a kept
            # straight vertex): a zero-area triangle; a CDT never makes one
            tri = _cdt_face(vertices, face)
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
