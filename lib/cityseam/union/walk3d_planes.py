"""The general walk's (:mod:`.walk3d_general`) shared geometry of points and planes: the one
registry of points (points closer than eps are one), the facet record and a facet's arrangement,
plane frames, Newell normals, signed areas and point-in-polygon tests in a facet's plane.

Units: metres (the local frame). Split from walk3d_general.py, where the walk and the
post-processing both use these.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

ANG = 1e-9  # angles (rad) closer than this are one direction (coplanar facets)
TWO_PI = 2.0 * math.pi


class Points:
    """The one registry of points: a point closer than eps to a known one is that one."""

    def __init__(self, eps: float) -> None:
        self.eps2 = eps * eps
        self.cell = 4.0 * eps
        self.xyz: list[tuple] = []
        self.grid: dict = {}

    def add(self, p) -> int:
        x, y, z = float(p[0]), float(p[1]), float(p[2])
        c = self.cell
        i, j, k = math.floor(x / c), math.floor(y / c), math.floor(z / c)
        xyz, grid, e2 = self.xyz, self.grid, self.eps2
        for di in (0, -1, 1):
            for dj in (0, -1, 1):
                for dk in (0, -1, 1):
                    lst = grid.get((i + di, j + dj, k + dk))
                    if lst:
                        for q in lst:
                            a = xyz[q]
                            if (a[0] - x) ** 2 + (a[1] - y) ** 2 + (a[2] - z) ** 2 <= e2:
                                return q
        q = len(xyz)
        xyz.append((x, y, z))
        grid.setdefault((i, j, k), []).append(q)
        return q

    def get(self, i: int) -> np.ndarray:
        return np.array(self.xyz[i])

    def many(self, ids) -> np.ndarray:
        return np.array([self.xyz[i] for i in ids], np.float64).reshape(-1, 3)


def basis(n: np.ndarray):
    a = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    u = np.cross(a, n)
    u /= np.linalg.norm(u)
    return u, np.cross(n, u)


def cross3(a, b) -> np.ndarray:
    """Cross product of two 3-vectors (np.cross is slow on single vectors)."""
    return np.array([a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]])


def newell(p: np.ndarray) -> np.ndarray:
    q = np.roll(p, -1, axis=0)
    return 0.5 * np.cross(p, q).sum(axis=0)


def inside2(q, A: np.ndarray, B: np.ndarray, eps: float) -> int:
    """1 inside, 0 on the boundary (within eps), -1 outside: point q (2,) and polygon edges A->B (m,2)."""
    d = B - A
    L2 = np.einsum("ij,ij->i", d, d)
    t = np.clip(np.einsum("ij,ij->i", q - A, d) / np.where(L2 > 0, L2, 1.0), 0.0, 1.0)
    c = A + t[:, None] * d - q
    if np.einsum("ij,ij->i", c, c).min() <= eps * eps:
        return 0
    ay, by = A[:, 1], B[:, 1]
    s = (ay > q[1]) != (by > q[1])
    if not s.any():
        return -1
    xs = A[s, 0] + (q[1] - ay[s]) * d[s, 0] / d[s, 1]
    return 1 if int(np.count_nonzero(q[0] < xs)) % 2 else -1


def inside_py(qx: float, qy: float, E: list, eps: float) -> int:
    """inside2 in plain Python for small polygons: E = [(ax, ay, bx, by)]."""
    e2 = eps * eps
    ins = False
    for ax, ay, bx, by in E:
        dx, dy = bx - ax, by - ay
        L2 = dx * dx + dy * dy
        t = ((qx - ax) * dx + (qy - ay) * dy) / L2 if L2 > 0 else 0.0
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        cx, cy = ax + t * dx - qx, ay + t * dy - qy
        if cx * cx + cy * cy <= e2:
            return 0
        if (ay > qy) != (by > qy) and qx < ax + (qy - ay) * dx / dy:
            ins = not ins
    return 1 if ins else -1


def area2(p) -> float:
    """Signed area of a 2D loop (n,2) (array or list of pairs)."""
    if isinstance(p, np.ndarray):
        x, y = p[:, 0], p[:, 1]
        return 0.5 * float(np.dot(x[:-1], y[1:]) - np.dot(x[1:], y[:-1]) + x[-1] * y[0] - x[0] * y[-1])
    s = 0.0
    x0, y0 = p[-1]
    for x1, y1 in p:
        s += x0 * y1 - x1 * y0
        x0, y0 = x1, y1
    return 0.5 * s


@dataclass
class Facet:
    """One planar facet of an input polyhedron: its loops, plane (unit normal n, offset c: n . x = c),
    in-plane frame (u, v) and edges in that frame."""

    poly: int
    loops: list  # lists of point ids: outer counter-clockwise seen from outside, holes clockwise
    n: np.ndarray
    c: float
    u: np.ndarray
    v: np.ndarray
    A2: np.ndarray  # (m,2) edge starts in (u, v)
    B2: np.ndarray
    E: Optional[list] = None  # [(ax, ay, bx, by)] for small facets (plain-Python tests)
    ids: Optional[list] = None  # the loops' point ids laid end to end
    P: Optional[np.ndarray] = None  # (k,3) their coordinates
    nxt: Optional[np.ndarray] = None  # (k,) index of each corner's successor in its loop


class Arrangement:
    """A facet's arrangement: its faces (cycles of point ids, outer first), the face of each
    directed half-edge, and the dangling segments (spurs) dropped from the cycles."""

    __slots__ = ("faces", "he_face", "spurs")

    def __init__(self):
        self.faces: list[list[list[int]]] = []  # per face: cycles (outer first), point ids
        self.he_face: dict = {}  # (a, b) -> face index
        self.spurs: set = set()
