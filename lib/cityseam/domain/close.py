"""Closing the city surface with side walls and a top into the boundary of the fluid domain.

:func:`close_domain` adds side walls and a top, meshed to conform with the terrain's outer edge,
names the patches and verifies the closed boundary (watertight, outward oriented) before meshing.
Frame: local metres, x east, y north, z up.
"""
from __future__ import annotations

import math
from typing import Optional

import numpy as np

from cityseam.core.geometry import (
    boundary_edges,
    is_consistently_oriented,
    is_watertight,
    ring_area,
    signed_volume,
    triangle_areas,
)
from cityseam.core.model import CitySeamError, Surface
from cityseam.core.tolerances import Tolerances

from .sizing import DomainSpec


def _boundary_loop(faces: np.ndarray, source: str) -> np.ndarray:
    """The vertex indices (k,) of the single open boundary loop of a surface, in edge order."""
    # directed boundary edges, in the faces' own orientation
    d = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    und = np.sort(d, axis=1)
    _, inv, counts = np.unique(und, axis=0, return_inverse=True, return_counts=True)
    bd = d[counts[inv.ravel()] == 1]
    if len(bd) == 0:
        raise CitySeamError(f"{source}: the surface has no open boundary along the domain edge")
    nxt = {}
    for a, b in bd:
        if a in nxt:
            raise CitySeamError(f"{source}: the surface boundary is not a simple loop (vertex {a} is pinched)")
        nxt[int(a)] = int(b)
    start = int(bd[0, 0])
    loop = [start]
    while True:
        v = nxt.get(loop[-1])
        if v is None:
            raise CitySeamError(f"{source}: the surface boundary is not closed at vertex {loop[-1]}")
        if v == start:
            break
        loop.append(v)
        if len(loop) > len(bd):
            raise CitySeamError(f"{source}: the surface boundary is not a simple loop")
    if len(loop) != len(bd):
        raise CitySeamError(f"{source}: the surface has more than one open boundary loop ({len(bd)} boundary "
                            f"edges, one loop has {len(loop)}); holes or gaps in the surface must be closed first")
    return np.asarray(loop, dtype=np.int64)


def _ladder(row_a: np.ndarray, sa: np.ndarray, row_b: np.ndarray, sb: np.ndarray) -> list:
    """Triangles between two rows of vertex ids with increasing abscissae (both start and end together)."""
    tris = []
    i = j = 0
    na, nb = len(row_a), len(row_b)
    while i < na - 1 or j < nb - 1:
        if j == nb - 1 or (i < na - 1 and sa[i + 1] <= sb[j + 1]):
            tris.append((row_a[i], row_a[i + 1], row_b[j]))
            i += 1
        else:
            tris.append((row_a[i], row_b[j + 1], row_b[j]))
            j += 1
    return tris


def hex_grid(poly: np.ndarray, h: float) -> np.ndarray:
    """Points (n,2) of a triangular lattice of spacing h strictly inside a convex polygon, >= 0.6 h from its edges."""
    import shapely

    shp = shapely.Polygon(poly)
    lo, hi = poly.min(axis=0), poly.max(axis=0)
    dy = h * math.sqrt(3) / 2
    ys = np.arange(lo[1] + dy / 2, hi[1], dy)
    pts = []
    for k, y in enumerate(ys):
        xs = np.arange(lo[0] + (h / 2 if k % 2 else 0.0), hi[0], h)
        pts.append(np.stack([xs, np.full_like(xs, y)], axis=1))
    if not pts:
        return np.zeros((0, 2))
    p = np.concatenate(pts)
    inside = shapely.contains_xy(shp, p[:, 0], p[:, 1])
    p = p[inside]
    keep = shapely.distance(shp.exterior, shapely.points(p)) > 0.6 * h
    return p[keep]


def close_domain(surface: Surface, spec: DomainSpec, cfg_domain: dict, *, max_size: Optional[float] = None,
                 grading: float = 0.3, tol: Optional[Tolerances] = None, source: str = "[domain]") -> Surface:
    """Close a city surface into the boundary of the fluid domain.

    surface: the seamless surface (terrain + buildings), one open boundary loop along
    ``spec.boundary``; every polygon corner must be a loop vertex. Its faces may face either way.
    Adds the side walls (one panel per polygon edge, rows graded from the terrain edge spacing
    by ``1 + grading`` per row up to ``max_size``) and the top at ``spec.z_top`` (set from the surface
    if not yet set), meshed with spacing ``max_size`` (default: the largest edge along the terrain
    edge). Patches: terrain, buildings (or building_<bid> with cfg_domain["patch_per_building"]),
    other surface patches as they are, then the side patches and top.

    Returns a Surface whose faces point out of the fluid (positive signed volume). Raises
    CitySeamError when the surface does not meet the domain edge or the result is not closed.
    """
    tol = tol or Tolerances()
    V = np.asarray(surface.vertices, float)
    F = np.asarray(surface.faces, np.int64)
    P = np.asarray(surface.patch, np.int64)
    names = list(surface.patch_names)
    if len(F) == 0:
        raise CitySeamError(f"{source}: the surface is empty")
    F = _fluid_outward(V, F, P, names)
    P, out_names = _merged_patches(P, names, bool(cfg_domain.get("patch_per_building", False)))
    poly = np.asarray(spec.boundary, float)
    scale = float(np.max(np.ptp(poly, axis=0)))
    eps = max(10 * tol.precision, 1e-9 * scale)
    loop, pos, lengths = _edge_on_polygon(V, F, poly, eps, source)
    lp = V[loop, :2]
    zb = V[loop, 2]
    z_top = spec.z_top if spec.z_top is not None else spec.set_z_top(float(V[:, 2].max()))
    if z_top <= zb.max() + eps:
        raise CitySeamError(f"{source}: the domain top z = {z_top:.2f} is not above the terrain edge")
    t_levels, row_h = _row_levels(lp, zb, z_top, max_size, grading)
    new_pts: list[np.ndarray] = []
    n0 = len(V)

    def add(p: np.ndarray) -> np.ndarray:
        base = n0 + sum(len(q) for q in new_pts)
        new_pts.append(p)
        return np.arange(base, base + len(p), dtype=np.int64)

    side_faces, top_loop = _side_panels(loop, lp, zb, pos, poly, lengths, z_top, t_levels, row_h, add)
    allV = np.vstack([V] + new_pts)
    _orient_sides(side_faces, poly, allV)
    ttri, allV = _top(V, new_pts, add, np.concatenate(top_loop), poly, z_top, float(row_h[-1]), scale, source)
    for pname in spec.patch_names:
        if pname not in out_names:
            out_names.append(pname)
    k = len(poly)
    sp = [np.full(len(side_faces[e]), out_names.index(spec.edge_patch[e])) for e in range(k)]
    faces = np.vstack([F] + side_faces + [ttri])
    patch = np.concatenate([P] + sp + [np.full(len(ttri), out_names.index("top"))])
    closed = Surface(vertices=allV, faces=faces.astype(np.int64), patch=patch.astype(np.int64), patch_names=out_names)
    verify_closed(closed, source)
    return closed


def _fluid_outward(V: np.ndarray, F: np.ndarray, P: np.ndarray, names: list) -> np.ndarray:
    """F (m,3) turned, if needed, so that the terrain's normals point down (out of the fluid above it)."""
    if "terrain" in names:
        sel = P == names.index("terrain")
    else:
        sel = np.ones(len(F), bool)
    a, b, c = V[F[sel, 0]], V[F[sel, 1]], V[F[sel, 2]]
    if np.cross(b - a, c - a)[:, 2].sum() > 0:
        F = F[:, ::-1].copy()
    return F


def _merged_patches(P: np.ndarray, names: list, per_building: bool) -> tuple[np.ndarray, list]:
    """(patch ids (m,), names): building_* patches merged into "buildings" unless one per building is wanted."""
    out_names: list[str] = []
    remap = np.zeros(len(names), np.int64)
    for k, nm in enumerate(names):
        target = "buildings" if (nm.startswith("building") and not per_building) else nm
        if target not in out_names:
            out_names.append(target)
        remap[k] = out_names.index(target)
    return remap[P], out_names


def _edge_on_polygon(V: np.ndarray, F: np.ndarray, poly: np.ndarray, eps: float, source: str):
    """The surface's boundary loop located on the domain polygon (k,2) CCW.

    Returns (loop (n,) vertex ids CCW starting at corner 0, pos: the loop positions of the k
    corners followed by n, lengths (k,) of the polygon edges in m). Raises CitySeamError when a
    loop vertex is farther than eps from the polygon or a corner is not a loop vertex.
    """
    loop = _boundary_loop(F, source)
    # the fluid-outward faces traverse the boundary loop clockwise seen from above; we want CCW
    if ring_area(V[loop, :2]) < 0:
        loop = loop[::-1]
    k = len(poly)
    # locate every loop vertex on the polygon: edge index and abscissa
    lp = V[loop, :2]
    best_d = np.full(len(loop), np.inf)
    best_e = np.zeros(len(loop), np.int64)
    best_s = np.zeros(len(loop))
    lengths = np.zeros(k)
    for e in range(k):
        p0, p1 = poly[e], poly[(e + 1) % k]
        dv = p1 - p0
        L = float(np.linalg.norm(dv))
        lengths[e] = L
        s = np.clip((lp - p0) @ dv / L, 0, L)
        d = np.linalg.norm(lp - (p0 + np.outer(s / L, dv)), axis=1)
        better = d < best_d - 1e-12
        best_d[better], best_e[better], best_s[better] = d[better], e, s[better]
    if best_d.max() > eps:
        i = int(np.argmax(best_d))
        raise CitySeamError(f"{source}: the surface edge does not follow the domain boundary: vertex "
                            f"{V[loop[i]].round(3).tolist()} is {best_d[i]:.3f} m away from it")
    corner_ids = []
    for e in range(k):
        d = np.linalg.norm(lp - poly[e], axis=1)
        i = int(np.argmin(d))
        if d[i] > eps:
            raise CitySeamError(f"{source}: the domain corner {poly[e].round(3).tolist()} is not a vertex of "
                                "the surface edge (the terrain must be meshed up to the domain corners)")
        corner_ids.append(i)
    # rotate the loop to start at corner 0; corners must then appear in order
    loop = np.roll(loop, -corner_ids[0])
    pos = [(ci - corner_ids[0]) % len(loop) for ci in corner_ids]
    if any(pos[i] >= pos[i + 1] for i in range(k - 1)):
        raise CitySeamError(f"{source}: the surface edge does not run along the domain boundary in order")
    pos.append(len(loop))
    return loop, pos, lengths


def _row_levels(lp: np.ndarray, zb: np.ndarray, z_top: float, max_size, grading: float):
    """(t_levels (r,), row_h (r,)): the side rows' heights as fractions of the way from the terrain edge
    to the top, graded by 1 + grading from the edge's median spacing up to max_size, and the spacing
    along each row (m). Global levels, so that neighbouring panels share their corner columns."""
    edge_len = np.linalg.norm(np.diff(np.vstack([lp, lp[:1]]), axis=0), axis=1)
    h0 = float(np.median(edge_len))
    hmax = float(max_size) if max_size else float(edge_len.max())
    hmax = max(hmax, h0)
    depth = float(z_top - zb.min())
    steps, h = [], h0
    while sum(steps) < depth:
        steps.append(h)
        h = min(h * (1 + grading), hmax)
    t_levels = np.cumsum(steps) / sum(steps)
    t_levels[-1] = 1.0
    row_h = np.array(steps[1:] + [h])  # spacing along row r (r >= 1) ~ its height step
    return t_levels, row_h


def _side_panels(loop, lp, zb, pos, poly, lengths, z_top, t_levels, row_h, add):
    """The side walls: per polygon edge, triangles (t,3) between graded rows of points from the terrain
    edge up to the top; ``add(points (n,3)) -> ids`` takes the new points. Returns (faces per edge,
    the top row of each edge without its last point)."""
    k = len(poly)
    corner_cols: dict[int, np.ndarray] = {}
    for e in range(k):  # corner columns: the corner's loop vertex, then one point per row
        vid = loop[pos[e]]
        z = zb[pos[e]] + (z_top - zb[pos[e]]) * t_levels
        corner_cols[e] = np.concatenate([[vid], add(np.column_stack([np.repeat(poly[e][None], len(z), 0), z]))])
    side_faces, top_loop = [], []
    for e in range(k):
        p0, p1 = poly[e], poly[(e + 1) % k]
        L = lengths[e]
        dv = (p1 - p0) / L
        idx = np.arange(pos[e], pos[e + 1] + 1) % len(loop)
        row = loop[idx]
        s = (lp[idx] - p0) @ dv
        s[0], s[-1] = 0.0, L
        zrow = zb[idx]
        rows, ss = [row], [s]
        for r, t in enumerate(t_levels):
            m = max(1, int(math.ceil(L / row_h[r] - 0.3)))
            sr = np.linspace(0.0, L, m + 1)
            zr = np.interp(sr, s, zrow)
            zr = zr + (z_top - zr) * t
            ids = np.empty(m + 1, np.int64)
            ids[0], ids[-1] = corner_cols[e][r + 1], corner_cols[(e + 1) % k][r + 1]
            if m > 1:
                ids[1:-1] = add(np.column_stack([p0 + np.outer(sr[1:-1], dv), zr[1:-1]]))
            rows.append(ids)
            ss.append(sr)
        tris = []
        for r in range(len(rows) - 1):
            tris += _ladder(rows[r], ss[r], rows[r + 1], ss[r + 1])
        side_faces.append(np.asarray(tris, np.int64))
        top_loop.append(rows[-1][:-1])
    return side_faces, top_loop


def _orient_sides(side_faces: list, poly: np.ndarray, allV: np.ndarray) -> None:
    """Turn each side panel's triangles (in place) to face out: normal (dv_y, -dv_x) for a CCW polygon."""
    k = len(poly)
    for e in range(k):
        p0, p1 = poly[e], poly[(e + 1) % k]
        out = np.array([p1[1] - p0[1], -(p1[0] - p0[0]), 0.0])
        t = side_faces[e]
        nrm = np.cross(allV[t[:, 1]] - allV[t[:, 0]], allV[t[:, 2]] - allV[t[:, 0]])
        flip = nrm @ out < 0
        t[flip] = t[flip][:, ::-1]


def _top(V, new_pts, add, tl, poly, z_top, h, scale, source):
    """The top: boundary = the side walls' top rows ``tl``, interior = a triangular lattice of spacing h,
    Delaunay (the polygon is convex). Returns (triangles (t,3) facing up, all vertices (n,3))."""
    from scipy.spatial import Delaunay

    inner = hex_grid(poly, h)
    top_ids = np.concatenate([tl, add(np.column_stack([inner, np.full(len(inner), z_top)]))])
    allV = np.vstack([V] + new_pts)
    tri = Delaunay(allV[top_ids, :2], qhull_options="Qbb Qc Qz Q12").simplices
    ttri = top_ids[tri]
    ar = triangle_areas(allV, ttri)
    ttri = ttri[ar > 1e-9 * scale * scale]
    nrm = np.cross(allV[ttri[:, 1]] - allV[ttri[:, 0]], allV[ttri[:, 2]] - allV[ttri[:, 0]])
    flip = nrm[:, 2] < 0
    ttri[flip] = ttri[flip][:, ::-1]
    tb = boundary_edges(ttri)
    want = np.sort(np.column_stack([tl, np.roll(tl, -1)]), axis=1)
    if len(tb) != len(want) or not np.array_equal(np.unique(tb, axis=0), np.unique(want, axis=0)):
        raise CitySeamError(f"{source}: meshing the domain top failed (its edge does not match the side walls)")
    return ttri, allV


def verify_closed(closed: Surface, source: str = "[domain]", tol: Optional[Tolerances] = None) -> float:
    """Check that a closed boundary is watertight and outward oriented; return its volume (m^3).

    Checked geometrically: vertices that coincide on the snap grid (tol, default Tolerances())
    are merged first (cityseam.surface.checks.merge_coincident), so two buildings touching only
    along an edge or at a corner (two copies of the same points) fail here, with the places and
    the patches there, before any mesher is given a boundary it cannot fill."""
    from cityseam.surface.checks import merge_coincident, pinched_points

    F = closed.faces
    merged = merge_coincident(closed.vertices, F, (tol or Tolerances()).precision)
    if merged is not None:
        M, _, dup, keep = merged
        n, places = pinched_points(closed.vertices, M, dup, np.asarray(closed.patch)[keep], closed.patch_names, 5)
        if n:
            where = "; ".join("({}) (patches {})".format(", ".join(f"{x:.3f}" for x in p["at_local_xyz"]),
                                                       ", ".join(p["patches"])) for p in places)
            raise CitySeamError(f"{source}: the closed domain boundary is pinched at {n} point(s) where surfaces "
                                f"meet only at the point or along an edge (no mesher can fill that), e.g. at {where} "
                                "(local frame, m); [buildings] non_manifold = \"bridge\" joins buildings that touch "
                                "that way")
        F = M
    if not is_watertight(F):
        bad = boundary_edges(F)
        detail = f", e.g. at {closed.vertices[bad[0, 0]].round(3).tolist()}" if len(bad) else \
            " (an edge used by more than two triangles)"
        raise CitySeamError(f"{source}: the closed domain boundary is not watertight "
                            f"({len(bad)} open edges{detail})")
    if not is_consistently_oriented(F):
        raise CitySeamError(f"{source}: the closed domain boundary is not consistently oriented")
    vol = signed_volume(closed.vertices, closed.faces)
    if vol <= 0:
        raise CitySeamError(f"{source}: the closed domain boundary is oriented inwards (volume {vol:.1f} m^3)")
    return vol


def patch_areas(surface: Surface) -> dict[str, float]:
    """Area (m^2) of each patch of a surface."""
    a = triangle_areas(surface.vertices, surface.faces)
    sums = np.bincount(surface.patch, weights=a, minlength=len(surface.patch_names))
    return {nm: float(sums[i]) for i, nm in enumerate(surface.patch_names)}
